"""Model registry: how to rebuild a model from its construction record.

A model family (``system.info['family']``, e.g. ``'edubot'``) registers a factory
``factory(info) -> HybridSystem``; branch and sweep files store ``system.info``
and rebuild the model through :func:`model_from_info`, worker processes too.
"""

from __future__ import annotations

import contextlib
import importlib
import re
from collections.abc import Callable, Mapping

from edubot_opt.core.errors import EdubotOptError, PersistenceError
from edubot_opt.model.hybrid import HybridSystem

__all__ = ["register_model_factory", "model_from_info", "registered_families"]

_FACTORIES: dict[str, Callable[[Mapping[str, object]], HybridSystem]] = {}
_FAMILY_RE = re.compile(r"^[a-z_][a-z0-9_]*$")


def registered_families() -> list[str]:
    """Names of the model families with a registered factory, sorted."""
    return sorted(_FACTORIES)


def register_model_factory(
    family: str, factory: Callable[[Mapping[str, object]], HybridSystem]
) -> None:
    """Register how to rebuild models of ``family`` from their ``system.info``.

    Parameters
    ----------
    family
        The value of ``system.info['family']`` the factory serves.
    factory
        ``factory(info) -> HybridSystem``; ``info`` is the stored ``system.info``.
        Re-registering a family replaces its factory.
    """
    if not isinstance(family, str) or not family:
        raise PersistenceError(f"model family must be a non-empty string, got {family!r}")
    if not callable(factory):
        raise PersistenceError(f"factory for model family {family!r} is not callable")
    _FACTORIES[family] = factory


def model_from_info(info: Mapping[str, object], name: str | None = None) -> HybridSystem:
    """Rebuild a model from its construction record ``info`` (``system.info``).

    A family without a registered factory is looked up by importing
    ``edubot_opt_problems.<family>`` (whose import registers it), if such a
    module exists.

    Parameters
    ----------
    info
        The stored ``system.info``; must contain ``'family'``.
    name
        Expected model name; a factory building another model is an error.

    Returns
    -------
    HybridSystem

    Raises
    ------
    PersistenceError
        When no factory is known for the family, the factory fails, or it
        builds a model of another name.
    """
    family = info.get("family") if isinstance(info, Mapping) else None
    if not isinstance(family, str) or not family:
        raise PersistenceError(
            f"the model description {dict(info) if isinstance(info, Mapping) else info!r} "
            "names no 'family', so the model cannot be rebuilt (set system.info['family'] "
            "when building the model and register a factory with register_model_factory)")
    if family not in _FACTORIES and _FAMILY_RE.match(family):
        with contextlib.suppress(ImportError):
            importlib.import_module(f"edubot_opt_problems.{family}")
    factory = _FACTORIES.get(family)
    if factory is None:
        known = ", ".join(sorted(_FACTORIES)) or "none"
        raise PersistenceError(f"no model factory registered for family {family!r} (registered: "
                               f"{known}); call register_model_factory({family!r}, factory)")
    try:
        system = factory(dict(info))
    except (EdubotOptError, TypeError, KeyError) as exc:
        raise PersistenceError(f"the {family!r} factory cannot rebuild the model from "
                               f"{dict(info)}: {exc}") from exc
    if name is not None and system.name != name:
        raise PersistenceError(f"the {family!r} factory built model {system.name!r} from "
                               f"{dict(info)}, but the branch belongs to {name!r}")
    return system
