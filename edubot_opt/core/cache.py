"""One cache object per owner: compiled functions keyed by tuples.

Building CasADi functions (flows, sensitivities, NLP solvers) is expensive and
their owner reuses them. Every owner (a :class:`~edubot_opt.model.hybrid.HybridSystem`,
a :class:`~edubot_opt.orbit.transcription.ShootingBVP`, a
:class:`~edubot_opt.orbit.solve.GaitSolver`) keeps its own :class:`FunctionCache`
as the public attribute ``cache`` and documents its keys; nothing is patched
onto foreign objects and nothing lives in module-level registries.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterator
from typing import Any

__all__ = ["FunctionCache"]


class FunctionCache:
    """A dict of built objects keyed by tuples whose first entry names the kind.

    Parameters
    ----------
    owner
        What the cache belongs to (for ``repr`` only).

    Examples
    --------
    >>> c = FunctionCache("demo")
    >>> c.get(("square", 3), lambda: 9)
    9
    >>> ("square", 3) in c
    True
    """

    def __init__(self, owner: str = "") -> None:
        self.owner = owner
        self._items: dict[tuple, Any] = {}

    def get(self, key: tuple[Hashable, ...], build: Callable[[], Any]) -> Any:
        """The object stored under ``key``; built by ``build()`` and stored the first time."""
        if not isinstance(key, tuple) or not key:
            raise TypeError(f"cache keys are non-empty tuples (kind, ...), got {key!r}")
        try:
            return self._items[key]
        except KeyError:
            value = self._items[key] = build()
            return value

    def __contains__(self, key: object) -> bool:
        return key in self._items

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self) -> Iterator[tuple]:
        return iter(self._items)

    def kinds(self) -> set[Hashable]:
        """The first entries of the stored keys (what kinds of object are cached)."""
        return {k[0] for k in self._items}

    def clear(self) -> None:
        """Forget every stored object."""
        self._items.clear()

    def __repr__(self) -> str:
        return f"FunctionCache({self.owner!r}, {len(self)} entries)"
