"""The results and settings of a continuation: options, points, special points, branches."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import Enum

import numpy as np

from edubot_opt.core.jsonio import multipliers_json
from edubot_opt.core.options import check_choice, check_range
from edubot_opt.orbit.solve import GaitSolution

__all__ = ["BranchStatus", "ContinuationOptions", "BranchPoint", "SpecialPoint", "Branch"]


class BranchStatus(str, Enum):
    """How a branch ended (``running`` while it is continued)."""

    RUNNING = "running"  #: being continued (or resumed)
    COMPLETED = "completed"  #: the target value was reached
    MAX_POINTS = "max_points"  #: ``max_points`` points were computed
    #: the schedule stopped being admissible where the change could not be typed (files
    #: written before the end types below, or a change that could not be located)
    ENDED = "ended"
    #: at a sequence change the branch turns back in a new word: its partner (``partners``)
    #: meets it there from the same side and no orbit continues beyond
    NONSMOOTH_FOLD = "nonsmooth_fold"
    #: at a sequence change the simulator's return map jumps: beyond, it follows another
    #: word and has no fixed point near the branch
    RETURN_MAP_DISCONTINUITY = "return_map_discontinuity"
    #: at a sequence change no new word has an orbit beyond (the evidence is in the
    #: ``sequence_change`` special point)
    NO_ORBIT_BEYOND = "no_orbit_beyond"
    FOLD = "fold"  #: stopped by the caller at a fold
    STALLED = "stalled"  #: the step size fell below ``ds_min``
    INACCURATE = "inaccurate"  #: the orbit is not resolved with ``max_nodes`` intervals
    INTERRUPTED = "interrupted"  #: stopped by the user

    def __str__(self) -> str:  # f-strings print the value, as when statuses were strings
        return self.value

    @property
    def success(self) -> bool:
        """Completed, out of points, ended at a (typed) sequence change, or stopped at a fold."""
        return self in (BranchStatus.COMPLETED, BranchStatus.MAX_POINTS, BranchStatus.ENDED,
                        BranchStatus.FOLD, BranchStatus.NONSMOOTH_FOLD,
                        BranchStatus.RETURN_MAP_DISCONTINUITY, BranchStatus.NO_ORBIT_BEYOND)


@dataclass(frozen=True)
class ContinuationOptions:
    """Settings of :func:`continue_gait`.

    Attributes
    ----------
    method
        ``'arclength'`` (pseudo-arclength) or ``'natural'`` (parameter stepping).
    ds, ds_min, ds_max
        Initial, smallest and largest step in scaled arclength (``mu`` is scaled
        by ``scale``, or by ``|mu0|`` when ``scale`` is 0).
    dmu_max
        Largest change of the scaled parameter in one step (0.1: a tenth of
        ``|mu0|``; both methods): on a branch along which the orbit hardly
        changes the arclength is nearly all parameter, and this bounds how
        coarse the branch gets there.
    grow, shrink
        Largest step factor after an easy step (``<= easy_iterations`` IPOPT
        iterations) / the factor after a failure.
    max_angle
        Step control of the arclength method, in radians: the angle between the
        tangents at consecutive points measures how far the branch turns over a
        step (``angle ~ curvature x ds``, and the tangent predictor's distance
        from the corrected point ``~ ds x angle / 2``). After each accepted
        step ``ds`` is scaled by ``0.9 max_angle / angle`` (at most ``grow``,
        and no growth after a hard step), so smooth stretches are covered in
        long steps and turns in short ones; a step that turns by more than
        ``2 max_angle`` is rejected and retried shorter. 0 switches the angle
        control off (steps then grow by ``grow`` after every easy step).
    max_points
        Largest number of branch points, the start point included (1: the start alone).
    locate_tol
        Tolerance in ``mu`` when locating special points.
    detect
        Monitor bifurcation test functions.
    sequence_changes
        Re-pose the BVP when the schedule changes (else the branch ends there).
    max_sequence_changes
        Upper bound on re-posings along one branch.
    measures
        Record maxima of ``|state|`` and of the outputs over each point's orbit.
    max_error, jacobian_tol
        Accuracy control: a point whose error estimate exceeds ``max_error``, or
        whose saltation-product and implicit-function Jacobians differ by more
        than ``jacobian_tol`` (relative), makes the mesh refine (twice the
        shooting intervals) and the step repeat; the branch ends ``inaccurate``
        at ``TranscriptionOptions.max_nodes``.
    full_check_every
        Every point is checked for admissibility on a fine grid of the
        discretised orbit; every ``full_check_every``-th point, the special
        points and the last point also by the independent adaptive simulation
        (0: every point).
    """

    method: str = "arclength"
    ds: float = 0.02
    ds_min: float = 1e-7
    ds_max: float = 1.0
    dmu_max: float = 0.1
    grow: float = 1.5
    shrink: float = 0.5
    max_angle: float = 0.1
    easy_iterations: int = 4
    max_points: int = 400
    locate_tol: float = 1e-8
    scale: float = 0.0
    detect: bool = True
    sequence_changes: bool = True
    max_sequence_changes: int = 10
    measures: bool = True
    full_check_every: int = 10
    max_error: float = 1e-9
    jacobian_tol: float = 1e-8

    def __post_init__(self) -> None:
        o = "ContinuationOptions"
        check_choice(o, "method", self.method, ("arclength", "natural"))
        check_range(o, "ds_min", self.ds_min, 0.0, lower_strict=True)
        check_range(o, "ds_max", self.ds_max, self.ds_min)
        check_range(o, "ds", self.ds, self.ds_min, self.ds_max)
        check_range(o, "dmu_max", self.dmu_max, 0.0, lower_strict=True)
        check_range(o, "grow", self.grow, 1.0)
        check_range(o, "shrink", self.shrink, 0.0, 1.0, lower_strict=True, upper_strict=True)
        check_range(o, "max_angle", self.max_angle, 0.0, 0.5)
        check_range(o, "easy_iterations", self.easy_iterations, 0, integer=True)
        check_range(o, "max_points", self.max_points, 1, 10**6, integer=True)
        check_range(o, "locate_tol", self.locate_tol, 0.0, lower_strict=True)
        check_range(o, "scale", self.scale, 0.0)
        check_range(o, "max_sequence_changes", self.max_sequence_changes, 0, integer=True)
        check_range(o, "full_check_every", self.full_check_every, 0, integer=True)


@dataclass
class BranchPoint:
    """One converged, admissible point of a branch."""

    param: float
    sequence: tuple[str, ...]
    z0: np.ndarray
    q0: np.ndarray
    durations: np.ndarray
    period: float
    multipliers: np.ndarray
    stable: bool
    spectral_radius: float
    error_estimate: float
    residual: float
    measures: dict[str, float] = field(default_factory=dict)
    w: np.ndarray | None = None
    tangent: np.ndarray | None = None
    nodes: tuple[int, ...] = ()
    solution: GaitSolution | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        return {
            "param": self.param,
            "sequence": list(self.sequence),
            "touchdown": self.z0.tolist(),
            "section": self.q0.tolist(),
            "durations": self.durations.tolist(),
            "period": self.period,
            "multipliers": multipliers_json(self.multipliers),
            "stable": bool(self.stable),
            "spectral_radius": self.spectral_radius,
            "error_estimate": self.error_estimate,
            "residual": self.residual,
            "measures": dict(self.measures),
            "nodes": list(self.nodes),
            "w": None if self.w is None else self.w.tolist(),
            "tangent": None if self.tangent is None else self.tangent.tolist(),
        }


@dataclass
class SpecialPoint:
    """A located special point: ``type`` is one of ``fold``, ``period_doubling``,
    ``neimark_sacker``, ``branch_point``, ``stability_change``, ``sequence_change``,
    ``end``.

    The ``info`` of a ``sequence_change`` names the failed check (``cause``,
    ``segment``, ``guard``), ``old_sequence`` and ``new_sequence`` (``None`` at
    an end), and its evidence: ``end`` (a
    :class:`~edubot_opt.continuation.sequence.SequenceEnd` value),
    ``tried_beyond`` / ``tried_before`` (each word tried, how it was found, the
    parameter and the BVP's outcome), ``crossing_gap`` (a crossing: how far the
    new word's orbit at the point is from the branch's), ``simulator_beyond``
    (the simulator's return map beyond: residual, root, words, residual of the
    branch's orbit before), ``simulated_beyond`` and ``partner_index`` (into
    :attr:`Branch.partners`)."""

    type: str
    param: float
    point: BranchPoint | None
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"type": self.type, "param": self.param,
                "point": None if self.point is None else self.point.to_dict(),
                "info": dict(self.info)}


@dataclass
class Branch:
    """A continued branch: its points, special points and how it ended.

    ``status`` is a :class:`BranchStatus` (strings are converted on assignment),
    ``message`` says why in words, ``success`` whether the end is a regular one.
    ``stored`` is the model record and solver settings of a branch read from a
    file (:func:`edubot_opt.io.persistence.load_branch`); empty for a computed one.
    ``partners`` are branches met at this branch's special points: at a
    ``nonsmooth_fold`` end, the branch in the new word continued back from the
    point (its first point is the one nearest the fold; the special point's
    ``info['partner_index']`` indexes this list).
    """

    model: str
    param: str
    params: dict[str, float]
    options: ContinuationOptions
    points: list[BranchPoint] = field(default_factory=list)
    special_points: list[SpecialPoint] = field(default_factory=list)
    status: BranchStatus = BranchStatus.RUNNING
    message: str = ""
    target: float | None = None
    energy: float | None = None
    transcription: dict = field(default_factory=dict)
    stored: dict = field(default_factory=dict, repr=False, compare=False)
    partners: list[Branch] = field(default_factory=list, repr=False)

    def __setattr__(self, name: str, value) -> None:
        # callers (the CLI, resumed files) set the status by its string value
        if name == "status":
            value = BranchStatus(value)
        object.__setattr__(self, name, value)

    @property
    def success(self) -> bool:
        """The branch ended as a branch may: see :class:`BranchStatus`."""
        return self.status.success

    @property
    def values(self) -> np.ndarray:
        return np.array([p.param for p in self.points])

    @property
    def param_travel(self) -> float:
        """Distance travelled in the parameter: ``sum |mu_{i+1} - mu_i|`` over the points
        (the span for a monotone branch; a fold's way back counts too)."""
        v = self.values
        return float(np.sum(np.abs(np.diff(v)))) if len(v) > 1 else 0.0

    @property
    def points_per_unit(self) -> float:
        """Steps per unit of the parameter: ``(len(points) - 1) / param_travel``.

        How densely the step control placed the points (nan with fewer than two
        points or no parameter change).
        """
        travel = self.param_travel
        return (len(self.points) - 1) / travel if travel > 0 else float("nan")

    def to_dict(self) -> dict:
        return {
            "model": self.model,
            "param": self.param,
            "params": dict(self.params),
            "options": asdict(self.options),
            "target": self.target,
            "energy": self.energy,
            "status": self.status.value,
            "message": self.message,
            "transcription": dict(self.transcription),
            "points": [p.to_dict() for p in self.points],
            "special_points": [s.to_dict() for s in self.special_points],
            "partners": [b.to_dict() for b in self.partners],
        }
