"""Continuation of gaits in a parameter: branches, special points, sequence changes.

The public names live in :mod:`~edubot_opt.continuation.branch` (results and
options), :mod:`~edubot_opt.continuation.engine` (:func:`continue_gait`),
:mod:`~edubot_opt.continuation.sequence` (re-posing in a new event word),
:mod:`~edubot_opt.continuation.switching` (period-doubling branch switching),
:mod:`~edubot_opt.continuation.curve` (two-parameter curves: :func:`continue_curve`)
and :mod:`~edubot_opt.continuation.step` (:func:`orbit_measures`); they are
importable from here.
"""

from edubot_opt.continuation.branch import (
    Branch,
    BranchPoint,
    BranchStatus,
    ContinuationOptions,
    SpecialPoint,
)
from edubot_opt.continuation.curve import (
    Curve,
    CurveKind,
    CurveOptions,
    CurvePoint,
    continue_curve,
    curve_start,
)
from edubot_opt.continuation.engine import continue_gait
from edubot_opt.continuation.sequence import Reposing, reposed_words, reposings
from edubot_opt.continuation.step import orbit_measures
from edubot_opt.continuation.switching import SwitchResult, SwitchStatus, switch_period_doubling

__all__ = [
    "Branch", "BranchPoint", "BranchStatus", "ContinuationOptions", "SpecialPoint",
    "continue_gait", "Reposing", "reposed_words", "reposings", "orbit_measures",
    "SwitchResult", "SwitchStatus", "switch_period_doubling",
    "Curve", "CurveKind", "CurveOptions", "CurvePoint", "continue_curve", "curve_start",
]
