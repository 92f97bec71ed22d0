"""Named parameter presets with provenance.

A :class:`Preset` stores values together with where each value comes from
(``"paper: ..."`` or ``"assumed: ..."``), so every report can say which numbers
are measured and which are guesses. Derived values (``J = M w^2 / 3``) are
recomputed from overridden inputs unless they are overridden themselves.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from edubot_opt.core.errors import ParameterError

__all__ = ["Preset", "register_preset", "get_preset", "preset_names"]


@dataclass(frozen=True)
class Preset:
    """A named set of parameter values with their sources.

    Attributes
    ----------
    name
        Preset name (``--preset NAME``).
    values
        Parameter values.
    sources
        For each parameter, its provenance (``"paper: ..."`` or ``"assumed: ..."``).
    derived
        Parameters recomputed from the others after overrides, unless overridden.
    description
        One line for listings.
    """

    name: str
    values: Mapping[str, float]
    sources: Mapping[str, str]
    derived: Mapping[str, Callable[[Mapping[str, float]], float]] = field(default_factory=dict)
    description: str = ""

    def __post_init__(self) -> None:
        missing = set(self.values) - set(self.sources)
        if missing:
            raise ParameterError(f"preset {self.name!r} gives no source for {sorted(missing)}")
        object.__setattr__(self, "values", MappingProxyType(dict(self.values)))
        object.__setattr__(self, "sources", MappingProxyType(dict(self.sources)))
        object.__setattr__(self, "derived", MappingProxyType(dict(self.derived)))

    def resolve(self, overrides: Mapping[str, float] | None = None) -> dict[str, float]:
        """Values with ``overrides`` applied and derived values recomputed."""
        overrides = dict(overrides or {})
        unknown = set(overrides) - set(self.values)
        if unknown:
            raise ParameterError(
                f"unknown parameter {sorted(unknown)[0]!r}; valid names: {', '.join(self.values)}"
            )
        vals = {**self.values, **overrides}
        for name, fn in self.derived.items():
            if name not in overrides:
                vals[name] = fn(vals)
        return vals

    def source(self, name: str, overrides: Mapping[str, float] | None = None) -> str:
        """Provenance of ``name`` after ``overrides`` (``'set by user'`` if overridden)."""
        if overrides and name in overrides:
            return "set by user"
        return self.sources.get(name, "unknown")


_PRESETS: dict[str, Preset] = {}


def register_preset(preset: Preset) -> Preset:
    """Make ``preset`` available by name (re-registering replaces it)."""
    _PRESETS[preset.name] = preset
    return preset


def get_preset(name: str) -> Preset:
    """Registered preset called ``name``."""
    try:
        return _PRESETS[name]
    except KeyError:
        raise ParameterError(
            f"unknown preset {name!r}; valid presets: {', '.join(sorted(_PRESETS)) or 'none'}"
        ) from None


def preset_names() -> list[str]:
    return sorted(_PRESETS)
