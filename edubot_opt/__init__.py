"""edubot_opt: exact periodic gaits of hybrid legged-locomotion models.

Layers: :mod:`~edubot_opt.model.hybrid` (model description), :mod:`~edubot_opt.sim.simulate`
(event-driven simulation), :mod:`~edubot_opt.sim.returnmap` (Poincaré maps),
:mod:`~edubot_opt.model.presets` (presets), :mod:`~edubot_opt.cli.main` (command line).
"""

from edubot_opt.core.errors import (
    EdubotOptError,
    GaitError,
    GaitNotFoundError,
    ModelError,
    NoReturnError,
    OptionError,
    ParameterError,
    PersistenceError,
    StateError,
)
from edubot_opt.model.hybrid import (
    HybridSystem,
    Parameter,
    Section,
    StateVar,
    Symmetry,
    Terminal,
    Transition,
)
from edubot_opt.model.presets import Preset, get_preset, preset_names, register_preset
from edubot_opt.sim.simulate import Event, SimOptions, SimStatus, SimulationResult, simulate

__version__ = "0.1.0"

__all__ = [
    "EdubotOptError", "GaitError", "GaitNotFoundError", "ModelError", "NoReturnError",
    "OptionError", "ParameterError",
    "PersistenceError", "StateError", "HybridSystem", "Parameter", "Section", "StateVar",
    "Symmetry", "Terminal", "Transition", "Preset", "get_preset", "preset_names",
    "register_preset", "Event", "SimOptions", "SimStatus", "SimulationResult", "simulate",
]
