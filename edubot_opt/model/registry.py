"""Model registry: how to rebuild a model from its construction record.

A model family (``system.info['family']``, e.g. ``'edubot'``) registers a factory
``factory(info) -> HybridSystem``; branch and sweep files store ``system.info``
and rebuild the model through :func:`model_from_info`, worker processes too.

A model offered on the command line (``edubot-opt ... --model NAME``) registers
a :class:`ModelEntry` with :func:`register_model`: how to build it, its default
preset and its named gaits (:class:`NamedGait`: a section chart state and
optionally an event word), so every command can find that model's gait.
"""

from __future__ import annotations

import contextlib
import importlib
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from edubot_opt.core.errors import EdubotOptError, ModelError, PersistenceError
from edubot_opt.model.hybrid import HybridSystem

__all__ = [
    "register_model_factory", "model_from_info", "registered_families",
    "NamedGait", "ModelEntry", "MODEL_OPTIONS", "register_model", "model_names", "get_model",
]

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


# ------------------------------------------------------------ named models
@dataclass(frozen=True)
class NamedGait:
    """A named periodic gait of a model: where its search starts.

    Attributes
    ----------
    q
        Section chart state near the gait, or ``q(params) -> chart state`` for a
        seed that depends on the parameter values (a closed-form fixed point).
    sequence
        Event word to impose, or ``None`` for the one the simulation from ``q``
        follows.
    energy
        Conservative models: energy at which the gait is posed (a number or
        ``energy(params)``); ``None``: the gait is isolated.
    description
        One line for the help.
    """

    q: Sequence[float] | Callable[[Mapping[str, float]], Sequence[float]]
    sequence: str | None = None
    energy: float | Callable[[Mapping[str, float]], float] | None = None
    description: str = ""

    def chart_state(self, params: Mapping[str, float]) -> np.ndarray:
        """The seed's chart state at ``params``."""
        return np.asarray(self.q(params) if callable(self.q) else self.q, float)

    def energy_at(self, params: Mapping[str, float]) -> float | None:
        """The gait's energy at ``params`` (``None`` for an isolated gait)."""
        return float(self.energy(params)) if callable(self.energy) else self.energy


@dataclass(frozen=True)
class ModelEntry:
    """What the command line needs to know about a model it offers as ``--model NAME``.

    Attributes
    ----------
    name
        The ``--model`` value (``[a-z0-9_-]``).
    family
        ``system.info['family']`` of the built models.
    build
        ``build(**options) -> HybridSystem``; ``options`` are the names in
        :attr:`options` (the command line passes ``small_angle`` and ``liftoff``).
    preset
        Name of the default parameter preset; ``None``: the parameters' defaults.
    gaits
        Named gaits, the first is the default.
    gait_finder
        Optional ``finder(system, params, gait, energy=None, sequence=None)`` that
        solves a named gait itself (several seeds, checks); without it a gait is
        solved from its :class:`NamedGait` seed. A finder that searches beyond
        its seeds takes ``time_limit=`` (seconds), which ``fixed-point
        --time-limit`` passes.
    start
        Section chart state a simulation starts from by default (or
        ``start(params)``); ``None``: the default gait's seed.
    options
        Model options ``build`` accepts (``'small_angle'``, ``'liftoff'``).
    description
        One line for the help.
    """

    name: str
    family: str
    build: Callable[..., HybridSystem]
    preset: str | None = None
    gaits: Mapping[str, NamedGait] = field(default_factory=dict)
    gait_finder: Callable[..., object] | None = None
    start: Sequence[float] | Callable[[Mapping[str, float]], Sequence[float]] | None = None
    options: tuple[str, ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise ModelError(f"model name = {self.name!r} is invalid: use lowercase letters, "
                             "digits, '_' and '-', starting with a letter")
        if not callable(self.build):
            raise ModelError(f"build of model {self.name!r} is not callable")
        bad = [o for o in self.options if o not in MODEL_OPTIONS]
        if bad:
            raise ModelError(f"options {bad} of model {self.name!r} are invalid; valid: "
                             f"{', '.join(MODEL_OPTIONS)}")

    @property
    def default_gait(self) -> str | None:
        """Name of the first registered gait (``None`` if the model has none)."""
        return next(iter(self.gaits), None)

    def start_state(self, params: Mapping[str, float]) -> np.ndarray | None:
        """Default start chart state of a simulation at ``params``."""
        if self.start is not None:
            return np.asarray(self.start(params) if callable(self.start) else self.start, float)
        gait = self.default_gait
        return None if gait is None else self.gaits[gait].chart_state(params)


#: model options a :class:`ModelEntry` may accept
MODEL_OPTIONS = ("small_angle", "liftoff")
_NAME_RE = re.compile(r"^[a-z][a-z0-9_-]*$")
_MODELS: dict[str, ModelEntry] = {}


def register_model(entry: ModelEntry) -> ModelEntry:
    """Offer a model as ``edubot-opt ... --model NAME`` (re-registering replaces it).

    Returns
    -------
    ModelEntry
        ``entry``, so a module can keep it.
    """
    if not isinstance(entry, ModelEntry):
        raise ModelError(f"register_model needs a ModelEntry, got {type(entry).__name__}")
    _MODELS[entry.name] = entry
    return entry


def model_names() -> list[str]:
    """Names of the registered models, in registration order."""
    return list(_MODELS)


def get_model(name: str) -> ModelEntry:
    """The registered :class:`ModelEntry` called ``name``.

    Raises
    ------
    ModelError
        Unknown name (the message lists the registered ones).
    """
    try:
        return _MODELS[name]
    except KeyError:
        raise ModelError(f"unknown model {name!r}; registered models: "
                         f"{', '.join(_MODELS) or 'none'}") from None
