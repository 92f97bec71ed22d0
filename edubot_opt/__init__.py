"""edubot_opt: exact periodic gaits of hybrid legged-locomotion models.

The package is layered (see the README's Layout): :mod:`edubot_opt.core` (errors,
options, files, JSON), :mod:`edubot_opt.model` (hybrid-system description, presets),
:mod:`edubot_opt.sim` (simulation, return maps), :mod:`edubot_opt.orbit` (gaits as
boundary-value problems, Floquet multipliers), :mod:`edubot_opt.continuation`,
:mod:`edubot_opt.study` (sweeps, vector fields, control, design),
:mod:`edubot_opt.io` (reports, saved branches), :mod:`edubot_opt.viz` (plots),
:mod:`edubot_opt.paper` (the paper's reproduction) and :mod:`edubot_opt.cli`
(the ``edubot-opt`` command). The models live in :mod:`edubot_opt_problems`.

The names a user needs are importable from here. The model description,
presets, errors and simulation are imported with the package; the solver stack
(CasADi/IPOPT problems, continuation, sweeps, reports) is imported on first use
of one of its names (PEP 562), so ``import edubot_opt`` (and the command line)
stays cheap and never loads matplotlib.
"""

import importlib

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
from edubot_opt.model.registry import register_model_factory
from edubot_opt.sim.simulate import Event, SimOptions, SimStatus, SimulationResult, simulate

# a plain literal: pyproject.toml reads the version from here without importing
__version__ = "0.1.0"

#: names imported on first access: name -> defining module
_LAZY = {
    "ReturnMap": "edubot_opt.sim.returnmap",
    "ReturnResult": "edubot_opt.sim.returnmap",
    "solve_gait": "edubot_opt.orbit.gaits",
    "detect_period": "edubot_opt.orbit.periodic",
    "solve_period_n": "edubot_opt.orbit.periodic",
    "GaitSolver": "edubot_opt.orbit.solve",
    "GaitSolution": "edubot_opt.orbit.solve",
    "SolveOptions": "edubot_opt.orbit.solve",
    "TranscriptionOptions": "edubot_opt.orbit.transcription",
    "Floquet": "edubot_opt.orbit.floquet",
    "continue_gait": "edubot_opt.continuation.engine",
    "switch_period_doubling": "edubot_opt.continuation.engine",
    "ContinuationOptions": "edubot_opt.continuation.engine",
    "Branch": "edubot_opt.continuation.engine",
    "continue_curve": "edubot_opt.continuation.curve",
    "curve_start": "edubot_opt.continuation.curve",
    "CurveOptions": "edubot_opt.continuation.curve",
    "Curve": "edubot_opt.continuation.curve",
    "save_branch": "edubot_opt.io.persistence",
    "load_branch": "edubot_opt.io.persistence",
    "resume_branch": "edubot_opt.io.persistence",
    "confirm_by_simulation": "edubot_opt.io.report",
    "stability_report": "edubot_opt.io.report",
    "GaitSpec": "edubot_opt.study.sweep",
    "SweepProblem": "edubot_opt.study.sweep",
    "SweepOptions": "edubot_opt.study.sweep",
    "parse_grid": "edubot_opt.study.sweep",
    "run_sweep": "edubot_opt.study.sweep",
    "load_sweep": "edubot_opt.study.sweep",
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'edubot_opt' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "__version__",
    "EdubotOptError", "GaitError", "GaitNotFoundError", "ModelError", "NoReturnError",
    "OptionError", "ParameterError", "PersistenceError", "StateError",
    "HybridSystem", "Parameter", "Section", "StateVar", "Symmetry", "Terminal", "Transition",
    "Preset", "get_preset", "preset_names", "register_preset", "register_model_factory",
    "Event", "SimOptions", "SimStatus", "SimulationResult", "simulate",
    *_LAZY,
]
