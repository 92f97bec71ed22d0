"""EduBot analyses behind the paper's figures and claims (Burden 2006, sections 3-5).

Everything here takes parameter values as a plain ``dict`` (a resolved preset,
:func:`preset_params`), so it works unchanged for any EduBot preset. The pieces:

* :class:`GaitFinder` solves period-one gaits of one model with a cache of BVP
  solvers (one per event sequence), from seeds or after letting a stable gait
  settle; :func:`find_gait` looks for the *dominant* gait (lands first on the
  softer spring) or the *suppressed* one (lands first on the stiffer spring),
  preferring ``edubot_gait`` of :mod:`edubot_opt_problems.edubot` when the model
  module has it.
* :func:`gait_trajectory` simulates a solved gait densely and attributes the leg
  forces as a force plate would record them (Fig. 3, 8, 9): the middle leg
  carries the ``k1`` spring, front and back share the ``k2`` spring equally.
* :func:`perturbation_experiment` repeats the impulsive perturbations of Fig. 6
  and :func:`classify_settling` (pure) names the gait the system settles to.
* :func:`sweep_roll` and :func:`roll_trend` give the largest roll against
  ``k1`` (Fig. 8, Table 1).
* :func:`compute_results` runs all of it for a preset and
  :func:`evaluate_claims` turns the numbers into the paper's claims, each
  ``holds``, ``fails`` or ``undetermined`` with its evidence.

Frames. Simulations run in the *physical* frame, where the springs swap sides
in every flight (mode assignment ``A``: leg 1 carries ``k1``; ``B``: leg 1
carries ``k2``). Fixed points live on the *canonical* chart ``(hd, th, thd)``
of the mirrored half-stride map: a touchdown in assignment ``B`` is brought to
it by the mirror ``S = diag(1, 1, -1, -1)``.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum

import edubot_opt_problems.edubot as edubot
import numpy as np
from edubot_opt_problems.edubot import SETTLE_GRID, default_energy, edubot_model, static_equilibrium

from edubot_opt.core.errors import EdubotOptError, ModelError, NoReturnError
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.model.presets import get_preset
from edubot_opt.orbit.gaits import discover, solve_gait
from edubot_opt.orbit.periodic import settled_period
from edubot_opt.orbit.solve import GaitSolution, GaitSolver
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions, SimStatus, simulate

__all__ = [
    "PAPER_K", "PERTURBATION_K1", "PAPER_KICKS", "PAPER_KICK_AT", "TILT_LIMIT_DEG", "TILT_LIMIT",
    "CONSERVATIVE_SEED", "CONSERVATIVE_WORD", "DOMINANT_SEED", "GAITS",
    "preset_params", "gait_kind", "GaitRecord", "GaitFinder", "find_gait",
    "GaitTrajectory", "gait_trajectory", "Settling", "classify_settling", "settled_period",
    "canonical_chart", "PerturbationResult", "perturbation_experiment", "RollSweep",
    "sweep_roll", "RollTrend", "roll_trend", "PaperResults", "compute_results", "Claim",
    "evaluate_claims", "VERDICTS", "diagram_providers", "compute_diagram", "FateStatus",
    "GaitFate", "gait_fate", "family_lines", "fate_lines", "named_families", "roll_chain",
    "symmetric_hop_search", "orbit_name", "stretch_family",
]

#: spring constants of the paper's simulations (Figs. 5-7), N/m
PAPER_K: dict[str, float] = {"k1": 1000.0, "k2": 2000.0}
#: ``k1`` values of the two runs of Fig. 6, N/m
PERTURBATION_K1: tuple[float, float] = (1000.0, 1500.0)
#: Fig. 6 perturbations ``(delta hd [m/s], delta thd [rad/s])``, physical frame
PAPER_KICKS: tuple[tuple[float, float], ...] = ((0.2, -2.0), (-0.4, -4.0))
#: touchdowns at which they are applied
PAPER_KICK_AT: tuple[int, ...] = (20, 40)
#: the paper's bound on the roll angle as the paper words it, degrees
TILT_LIMIT_DEG = 15.0
#: the same bound in the unit of every result here, rad (0.262 rad)
TILT_LIMIT = math.radians(TILT_LIMIT_DEG)
#: section state and word of the conservative F -> L -> S -> R gait of the edubot preset:
#: the first seed of ``edubot_gait`` (:data:`edubot_opt_problems.edubot.GAIT_SEEDS`)
CONSERVATIVE_SEED = edubot.GAIT_SEEDS[("conservative", "dominant")][0].q
CONSERVATIVE_WORD = edubot.GAIT_SEEDS[("conservative", "dominant")][0].sequence
#: section state near the dominant damped gait of the edubot preset (the same source)
DOMINANT_SEED = edubot.GAIT_SEEDS[("damped", "dominant")][0].q
#: vertical touchdown rate of the paper's Fig. 5 slice, m/s
SLICE_HD = -0.59
GAITS = ("dominant", "suppressed")
VERDICTS = ("holds", "fails", "undetermined")

#: physical leg that carries the k1 spring in each mode assignment (problems/edubot.py)
_K1_LEG = {"A": 1, "B": 2}


# ------------------------------------------------------------------ parameters
def preset_params(preset: str | Mapping[str, float] = "edubot",
                  overrides: Mapping[str, float] | None = None) -> dict[str, float]:
    """Parameter values of a preset (by name) or of a mapping, with ``overrides``.

    A named preset recomputes its derived values (``J = M w^2 / 3``) after the
    overrides; a mapping is copied as is (its ``J`` is kept).
    """
    if isinstance(preset, Mapping):
        return {**{k: float(v) for k, v in preset.items()}, **dict(overrides or {})}
    return dict(get_preset(preset).resolve(overrides))


def _model_params(system: HybridSystem, params: Mapping[str, float]) -> dict[str, float]:
    return {n: float(params[n]) for n in system.parameter_names if n in params}


def gait_kind(system: HybridSystem, sequence: Sequence[str]) -> str:
    """``'dominant'`` if the gait lands first on the ``k1`` spring, else ``'suppressed'``.

    The first event of a gait fires in the section's pre-event mode (assignment
    ``A``); its transition's ``spring`` info says which spring lands first. With
    ``k1 < k2`` (the paper) that is the soft leg, as in ``docs/model.md`` and
    ``edubot_gait``.
    """
    sec = system.require_section()
    spring = system.transition(sec.pre_mode, sequence[0]).info.get("spring")
    return "dominant" if spring == "k1" else "suppressed"


# ------------------------------------------------------------------ gait records
@dataclass
class GaitRecord:
    """A period-one gait that was looked for: found or not, and its key numbers.

    Attributes
    ----------
    name
        ``'dominant'``, ``'suppressed'`` or ``'conservative'``.
    params
        Parameter values it was sought at.
    found, message
        Whether a converged, admissible gait of that kind was found, and how.
    q0, sequence
        Touchdown chart state ``(hd, th, thd)`` and event sequence.
    multipliers, spectral_radius, stable
        Non-trivial half-stride multipliers and stability.
    max_abs_th
        Largest ``|th|`` over the orbit (rad), from a dense simulation.
    solution
        The :class:`~edubot_opt.orbit.solve.GaitSolution` (``None`` for records built by hand).
    """

    name: str
    params: dict[str, float]
    found: bool
    message: str
    q0: np.ndarray | None = None
    sequence: tuple[str, ...] = ()
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    spectral_radius: float = math.nan
    stable: bool = False
    max_abs_th: float = math.nan
    solution: GaitSolution | None = field(default=None, repr=False)

    @property
    def max_roll_deg(self) -> float:
        """Largest roll over the orbit in degrees."""
        return math.degrees(self.max_abs_th)

    @classmethod
    def from_solution(cls, name: str, solution: GaitSolution, params: Mapping[str, float],
                      message: str = "converged and admissible") -> GaitRecord:
        """Record of a successful solution (multipliers and largest roll computed here)."""
        fl = solution.floquet()
        traj = gait_trajectory(solution, half_strides=1, params=params)
        return cls(name, dict(params), True, message, solution.q0.copy(),
                   tuple(solution.sequence), fl.multipliers.copy(), fl.spectral_radius,
                   fl.stable, float(np.max(np.abs(traj.th))), solution)

    @classmethod
    def missing(cls, name: str, params: Mapping[str, float], message: str) -> GaitRecord:
        """Record of a gait that was not found."""
        return cls(name, dict(params), False, message)

    def describe(self) -> str:
        """One line: touchdown state, multipliers, stability, largest roll (or the failure)."""
        if not self.found:
            return f"{self.name}: not found ({self.message})"
        q = ", ".join(f"{v:.6g}" for v in self.q0)
        mults = ", ".join(_fmt_complex(m) for m in self.multipliers)
        return (f"{self.name}: (hd, th, thd) = ({q}), multipliers {mults} "
                f"(|max| {self.spectral_radius:.4g}, {'stable' if self.stable else 'unstable'}), "
                f"max |th| {self.max_abs_th:.3g} rad")


def _fmt_complex(z: complex) -> str:
    z = complex(z)
    if abs(z.imag) < 1e-12:
        return f"{z.real:.3g}"
    return f"{z.real:.3g}{'+' if z.imag >= 0 else '-'}{abs(z.imag):.3g}i"


# ------------------------------------------------------------------ gait finding
def _closed(sequence: Sequence[str]) -> tuple[str, ...]:
    """A simulated EduBot word closed as a mirrored period-one orbit.

    The last event must be the mirror image of the first (``TD1`` first, from
    assignment ``A``, is mirrored onto ``TD2`` from assignment ``B``); a word
    read off a period-two orbit may end on the other leg.
    """
    seq = list(sequence)
    first = seq[0]
    if first[:2] == "TD" and first[-1] in "12":
        seq[-1] = "TD" + ("2" if first[-1] == "1" else "1")
    return tuple(seq)


class GaitFinder:
    """Solve period-one gaits of one model, reusing a BVP solver per event sequence.

    Building a solver (CasADi ``nlpsol``) costs about a second; a solve with a
    cached one a tenth of that, which is what makes parameter sweeps cheap.

    Parameters
    ----------
    system
        The (damped or conservative) EduBot model.
    settle_options
        Simulation options of the settling returns and sequence discovery.
    """

    def __init__(self, system: HybridSystem, settle_options: SimOptions | None = None) -> None:
        self.system = system
        self.settle_options = settle_options or SimOptions(rtol=1e-10, atol=1e-12, t_max=5.0)
        self._solvers: dict[tuple[str, ...], GaitSolver] = {}

    def solve(self, params: Mapping[str, float], q: Sequence[float],
              sequence: Sequence[str] | str | None = None, settle: int = 0,
              energy: float | None = None) -> GaitSolution | None:
        """Solve near ``q``; ``None`` when there is no return or the sequence cannot be posed.

        With ``sequence=None`` the sequence is the one the simulation follows
        from ``q`` after ``settle`` mirrored returns (closed as a period-one word).
        A failed IPOPT solve or an inadmissible orbit is returned (``success`` False).
        """
        system = self.system
        p = system.param_vector(_model_params(system, params))
        q = np.asarray(q, float)
        try:
            if sequence is None:
                g = discover(system, p, q, settle=settle, options=self.settle_options)
                q, sequence = g.q, _closed(g.sequence)
            elif isinstance(sequence, str):
                sequence = sequence.split()
            key = tuple(sequence)
            sol = solve_gait(system, p, q, sequence=key, energy=energy,
                             solver=self._solvers.get(key))
        except (NoReturnError, ModelError, ArithmeticError):
            return None
        if sol.solver is not None:
            self._solvers.setdefault(key, sol.solver)
        return sol

    def settle(self, params: Mapping[str, float], q: Sequence[float], returns: int) -> np.ndarray:
        """Chart state after ``returns`` mirrored returns from ``q`` (``nan`` on no return)."""
        P = ReturnMap(self.system, _model_params(self.system, params),
                      options=self.settle_options)
        it = P.iterate(q, returns)
        return it[-1] if len(it) == returns + 1 else np.full(P.dim, np.nan)


def _headline(text) -> str:
    """First clause of a long search message (``edubot_gait`` lists every attempt)."""
    text = " ".join(str(text).split())
    head, _, rest = text.partition(": attempt ")
    n = text.count("attempt ")
    return f"{head} ({n} attempts)" if rest else text[:160]


def readme_start(params: Mapping[str, float]) -> np.ndarray:
    """The README's start touchdown ``(hd, th, thd) = (-0.59, th0, 0)``, ``th0`` of eq. 8."""
    return np.array([SLICE_HD, static_equilibrium(params)[2], 0.0])


def find_gait(
    finder: GaitFinder,
    params: Mapping[str, float],
    gait: str = "dominant",
    seeds: Sequence[Sequence[float]] = (),
    settle_returns: int = 40,
    use_model_finder: bool = True,
) -> GaitRecord:
    """Look for the dominant or suppressed period-one gait at ``params``.

    Tries, in order: ``edubot_gait(system, params, gait)`` of the model module
    (when it exists and ``use_model_finder``), each seed with the sequence the
    simulation follows from it, and (dominant only, when there is no
    ``edubot_gait``, which does the same) the state reached after
    ``settle_returns`` returns from the README start (static tilt, ``hd = -0.59``);
    for the suppressed gait, the state each seed settles to after
    ``settle_returns`` returns (a stable gait attracts it).
    A candidate counts only if it converged, is admissible and lands first on
    the right spring.

    Returns
    -------
    GaitRecord
        ``found`` False (with what was tried) when nothing qualified.
    """
    if gait not in GAITS:
        raise ValueError(f"gait = {gait!r} is invalid; valid: {GAITS}")
    system = finder.system
    tried: list[str] = []

    def accept(sol: GaitSolution | None, how: str) -> GaitRecord | None:
        if sol is None:
            tried.append(f"{how}: no return / sequence not posable")
            return None
        if not sol.success:
            tried.append(f"{how}: {sol.message.split(';')[0][:120]}")
            return None
        kind = gait_kind(system, sol.sequence)
        if kind != gait:
            tried.append(f"{how}: converged to the {kind} gait")
            return None
        return GaitRecord.from_solution(gait, sol, params, f"found by {how}")

    model_finder = getattr(edubot, "edubot_gait", None) if use_model_finder else None
    if model_finder is not None:
        try:
            # seeds only: the settled seeds below are this finder's own search
            sol = model_finder(system, _model_params(system, params), gait, search=False)
        except (EdubotOptError, ArithmeticError) as exc:
            sol = None
            tried.append(f"edubot_gait: {_headline(exc)}")
        if sol is not None and sol.success:
            rec = accept(sol, "edubot_gait")
            if rec is not None:
                return rec
        elif sol is not None:
            tried.append(f"edubot_gait: {_headline(sol.message)}")
    for i, q in enumerate(seeds):
        if not np.all(np.isfinite(q)):
            continue
        rec = accept(finder.solve(params, q), f"seed {i} {np.round(q, 4).tolist()}")
        if rec is not None:
            return rec
    if gait == "suppressed" and settle_returns > 0:
        # a stable suppressed gait attracts nearby states, while its seeds (the mirrored
        # dominant gait, Fig. 5 states) are often outside the BVP's convergence region
        for i, q0 in enumerate(seeds):
            if not np.all(np.isfinite(q0)):
                continue
            q = finder.settle(params, q0, settle_returns)
            if np.all(np.isfinite(q)):
                rec = accept(finder.solve(params, q), f"seed {i} settled {settle_returns} returns")
                if rec is not None:
                    return rec
    if gait == "dominant" and settle_returns > 0 and model_finder is None:
        try:
            q = finder.settle(params, readme_start(params), settle_returns)
        except (EdubotOptError, ValueError) as exc:
            q = None
            tried.append(f"settling from the README start: {exc}")
        if q is not None and np.all(np.isfinite(q)):
            rec = accept(finder.solve(params, q), f"settling {settle_returns} returns")
            if rec is not None:
                return rec
        elif q is not None:
            tried.append("settling from the README start: no return (fell or stopped flying)")
    return GaitRecord.missing(gait, params, "; ".join(tried) or "no seed")


# ------------------------------------------------------------------ trajectories
@dataclass
class GaitTrajectory:
    """A densely simulated gait with per-leg forces as a force plate would record them.

    Attributes
    ----------
    label
        E.g. ``'k1 = 1000 N/m'``.
    params
        Parameter values.
    t, h, th
        Time from the first touchdown (s), height (m), roll (rad), physical frame.
    middle, front, back
        Force of the middle leg (the ``k1`` spring, whichever physical side it
        is on in that half-stride) and of the front and back legs (each half
        of the ``k2`` spring's force), N.
    plate, plate_phases
        The force under one side of the robot as it passes a force plate: the
        front leg in the first half-stride, the middle leg in the second, the
        back leg in the third (then front again). ``plate_phases`` holds
        ``(leg name, t_start, t_end)`` of each half-stride.
    touchdown_times
        Times of the section touchdowns (start included).
    """

    label: str
    params: dict[str, float]
    t: np.ndarray
    h: np.ndarray
    th: np.ndarray
    middle: np.ndarray
    front: np.ndarray
    back: np.ndarray
    plate: np.ndarray
    plate_phases: list[tuple[str, float, float]]
    touchdown_times: np.ndarray


def gait_trajectory(solution: GaitSolution, half_strides: int = 2,
                    params: Mapping[str, float] | None = None, max_step: float = 1e-3,
                    label: str | None = None) -> GaitTrajectory:
    """Simulate ``half_strides`` half-strides of a solved gait and split the leg forces.

    In assignment ``A`` physical leg 1 carries ``k1`` (the middle leg) and leg 2
    ``k2`` (front and back); in ``B`` the other way round. The force plate sits
    under the side of physical leg 2, which carries front and back in the first
    half-stride (assignment ``A``).
    """
    system = solution.system
    params = dict(params) if params is not None else system.param_dict(solution.params)
    opt = SimOptions(rtol=1e-10, atol=1e-12, t_max=10.0 * max(1, half_strides) + 10.0,
                     max_step=max_step)
    res = solution.simulate(half_strides, options=opt)
    t = res.t - res.t[0]
    assign = np.array([str(system.modes[m].info.get("assignment", "A")) for m in res.modes])
    a = assign[res.mode_index]
    F1, F2 = res.outputs["F1"], res.outputs["F2"]
    k1_on_leg1 = a == "A"
    middle = np.where(k1_on_leg1, F1, F2)
    stiff = np.where(k1_on_leg1, F2, F1)
    tds = np.array([e.time for e in res.section_events]) - res.t[0]
    bounds = list(tds) if len(tds) and tds[0] <= 1e-12 else [0.0, *tds]
    if bounds[-1] < t[-1]:
        bounds.append(float(t[-1]))
    plate = np.zeros_like(t)
    phases: list[tuple[str, float, float]] = []
    names = ("front", "middle", "back")
    for j in range(len(bounds) - 1):
        t0, t1 = bounds[j], bounds[j + 1]
        sel = (t >= t0) & (t <= t1)
        name = names[j % 3]
        plate[sel] = F2[sel] * (1.0 if name == "middle" else 0.5)
        phases.append((name, float(t0), float(t1)))
    if label is None:
        label = f"k1 = {params.get('k1', math.nan):g} N/m"
    return GaitTrajectory(label, params, t, res.state("h"), res.state("th"), middle,
                          stiff / 2, stiff / 2, plate, phases, tds)


# ------------------------------------------------------------------ settling (pure)
@dataclass(frozen=True)
class Settling:
    """Which gait a stretch of touchdowns settles to.

    Attributes
    ----------
    label
        A name of ``fixed_points``, ``'other'`` (no fixed point within ``tol``)
        or ``'none'`` (the run stopped: fell, rolled over or stopped flying).
    distances
        For each fixed point, the largest Euclidean distance of the last
        ``window`` touchdown states from it.
    period
        Smallest ``p <= max_period`` with ``|z_k - z_{k-p}| <= tol`` over the
        window (``None``: not periodic there, or too few touchdowns).
    reason
        Why the label was given, in words.
    lands_first
        Which spring the window's touchdowns land on first, the paper's way of
        telling gaits apart: ``'soft'`` (every touchdown, the dominant kind),
        ``'stiff'`` (every touchdown, the suppressed kind), ``'alternating'``
        or ``''`` (not recorded). Set by :func:`perturbation_experiment`.
    """

    label: str
    distances: dict[str, float]
    period: int | None
    reason: str
    lands_first: str = ""


def classify_settling(touchdown_states, fixed_points: Mapping[str, Sequence[float]],
                      tol: float = 0.1, window: int = 5, stopped: bool = False,
                      max_period: int = 4) -> Settling:
    """Name the gait that touchdown states (canonical chart, one row each) settle to.

    Parameters
    ----------
    touchdown_states
        ``(n, d)`` array of mirrored touchdown chart states ``(hd, th, thd)``.
    fixed_points
        Name -> fixed point (same chart). May be empty.
    tol
        Largest distance (Euclidean, chart units) of every state of the window
        from a fixed point for it to count as reached.
    window
        Number of final touchdowns examined.
    stopped
        The run stopped early (fell, rolled over, stopped flying): label ``'none'``.

    Returns
    -------
    Settling
    """
    z = np.asarray(touchdown_states, float)
    if z.ndim != 2:
        raise ValueError(f"touchdown_states must be a 2-d array (n, d), got shape {z.shape}")
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    if stopped:
        return Settling("none", {}, None, "the run stopped before the window ended")
    if len(z) < window or not np.all(np.isfinite(z[-window:])):
        return Settling("none", {}, None,
                        f"fewer than {window} finite touchdowns ({len(z)})")
    tail = z[-window:]
    dist = {name: float(np.max(np.linalg.norm(tail - np.asarray(q, float), axis=1)))
            for name, q in fixed_points.items()}
    period = settled_period(z, tol, window, max_period)
    if dist:
        best = min(dist, key=dist.get)
        if dist[best] <= tol:
            return Settling(best, dist, period,
                            f"the last {window} touchdowns are within {dist[best]:.3g} of it")
    what = f"period-{period} orbit" if period else "no settled orbit"
    near = f"nearest fixed point {min(dist, key=dist.get)} at {min(dist.values()):.3g}" \
        if dist else "no fixed points given"
    return Settling("other", dist, period, f"{what}; {near} (tol {tol:g})")


def canonical_chart(system: HybridSystem, params: Sequence[float], event) -> np.ndarray:
    """Chart state of a section event's pre-event state, mirrored into the canonical frame."""
    sec = system.require_section()
    x = np.asarray(event.state_before, float)
    if event.mode_before != sec.pre_mode and sec.symmetry is not None and \
            sec.symmetry.mode_map.get(event.mode_before) == sec.pre_mode:
        x = np.asarray(system.function("symmetry")(x, params)).ravel()
    return np.asarray(system.function("chart")(x, params)).ravel()


def _lands_first(springs: Sequence[str], params: Mapping[str, float]) -> str:
    """``'soft'``, ``'stiff'`` or ``'alternating'``: the springs that touched down first."""
    soft = "k1" if params["k1"] <= params["k2"] else "k2"
    kinds = {"soft" if sp == soft else "stiff" for sp in springs}
    return kinds.pop() if len(kinds) == 1 else "alternating"


#: the gait a landing-spring kind belongs to (the paper names gaits by the leg landing first)
_KIND_GAIT = {"soft": "dominant", "stiff": "suppressed"}


def _kind(sgl: Settling) -> str:
    """Gait kind of a stretch: by its landing spring, else by the fixed point it reached."""
    if sgl.lands_first:
        return _KIND_GAIT.get(sgl.lands_first, sgl.lands_first)
    return sgl.label


# ------------------------------------------------------------------ Fig. 6
@dataclass
class PerturbationResult:
    """A Fig. 6 run: touchdowns, perturbations and what the system settled to.

    Attributes
    ----------
    params, start_q, fixed_points, kicks, kick_at
        The set-up: parameters, start chart state, the fixed points used to
        classify, the ``(delta hd, delta thd)`` kicks and the touchdowns they hit.
    t, x, state_names
        Trajectory (physical frame), all segments joined.
    touchdown_times, touchdown_states, touchdown_chart
        Section touchdowns (1-based touchdown ``k`` is row ``k - 1``): times,
        physical pre-event states, mirrored chart states.
    touchdown_legs, touchdown_springs
        Physical leg that landed first (1 or 2) and its spring (``'k1'``/``'k2'``).
    perturbation_times
        Times of the applied kicks.
    segments
        One :class:`Settling` per stretch: before the first kick, after each kick.
    status, message
        How the last simulation segment ended.
    notes
        Remarks of the set-up (e.g. where the start state came from).
    """

    params: dict[str, float]
    start_q: np.ndarray
    fixed_points: dict[str, np.ndarray]
    kicks: tuple[tuple[float, float], ...]
    kick_at: tuple[int, ...]
    t: np.ndarray
    x: np.ndarray
    state_names: tuple[str, ...]
    touchdown_times: np.ndarray
    touchdown_states: np.ndarray
    touchdown_chart: np.ndarray
    touchdown_legs: list[int]
    touchdown_springs: list[str]
    perturbation_times: list[float]
    segments: list[Settling]
    status: str
    message: str
    notes: list[str] = field(default_factory=list)

    @property
    def classifications(self) -> list[str]:
        """Label of each stretch (before the first kick, then after each kick)."""
        return [s.label for s in self.segments]

    @property
    def kinds(self) -> list[str]:
        """Gait kind of each stretch by the spring landing first: ``'dominant'`` (soft),
        ``'suppressed'`` (stiff), ``'alternating'``; a stretch without recorded springs
        falls back on its label."""
        return [_kind(s) for s in self.segments]

    @property
    def distances(self) -> list[dict[str, float]]:
        return [s.distances for s in self.segments]

    def state(self, name: str) -> np.ndarray:
        return self.x[:, self.state_names.index(name)]


def perturbation_experiment(
    system: HybridSystem,
    params: Mapping[str, float],
    start_q: Sequence[float],
    fixed_points: Mapping[str, Sequence[float]],
    *,
    touchdowns: int = 60,
    kick_at: Sequence[int] = PAPER_KICK_AT,
    kicks: Sequence[tuple[float, float]] = PAPER_KICKS,
    tol: float = 0.1,
    window: int = 5,
    max_step: float = 5e-3,
    seconds_per_touchdown: float = 3.0,
) -> PerturbationResult:
    """Simulate ``touchdowns`` touchdowns with impulsive kicks at ``kick_at``.

    At touchdown ``kick_at[i]`` the pre-touchdown state (physical frame) gets
    ``hd += kicks[i][0]`` and ``thd += kicks[i][1]``; ``h`` and ``th`` are kept,
    so the state stays on the section (its height is fixed by ``th``). The run
    continues from there in the same mode: if the kick turns the landing leg
    away from the ground, the flight goes on until the next touchdown. Each
    stretch between kicks is one :func:`~edubot_opt.sim.simulate.simulate` call;
    its last ``window`` touchdowns (mirrored) are classified by
    :func:`classify_settling` against ``fixed_points``.
    """
    kick_at = tuple(int(k) for k in kick_at)
    kicks = tuple((float(a), float(b)) for a, b in kicks)
    if len(kick_at) != len(kicks):
        raise ValueError(f"kick_at has {len(kick_at)} entries but kicks {len(kicks)}")
    if list(kick_at) != sorted(kick_at) or (kick_at and not 0 < kick_at[0]) or \
            (kick_at and kick_at[-1] >= touchdowns):
        raise ValueError(f"kick_at = {kick_at} must increase within 1..{touchdowns - 1}")
    sec = system.require_section()
    p = system.param_vector(_model_params(system, params))
    ihd, ithd = system.state_index("hd"), system.state_index("thd")
    x = np.asarray(system.function("lift")(np.asarray(start_q, float), p)).ravel()
    mode, t0, done = sec.pre_mode, 0.0, 0
    ts, xs, td_t, td_x, td_q, legs, springs, kick_t = [], [], [], [], [], [], [], []
    segments: list[Settling] = []
    fps = {k: np.asarray(v, float) for k, v in fixed_points.items()}
    status, message = "completed", ""
    ends = [*kick_at, touchdowns]
    for i, end in enumerate(ends):
        n = end - done
        opt = SimOptions(rtol=1e-10, atol=1e-12, t_max=seconds_per_touchdown * n,
                         max_step=max_step)
        r = simulate(system, x, mode, p, section_crossings=n, options=opt, t0=t0)
        ts.append(r.t)
        xs.append(r.x)
        evs = [e for e in r.section_events if e.time > t0]
        seg_q = []
        for e in evs:
            td_t.append(e.time)
            td_x.append(e.state_before.copy())
            q = canonical_chart(system, p, e)
            td_q.append(q)
            seg_q.append(q)
            legs.append(int(e.info.get("leg", 0)))
            springs.append(str(e.info.get("spring", "")))
        done += len(evs)
        stopped = r.status is not SimStatus.COMPLETED
        seg_q_arr = np.array(seg_q).reshape(len(seg_q), len(sec.chart_names))
        sgl = classify_settling(seg_q_arr, fps, tol, window, stopped=stopped)
        if sgl.label != "none":
            sgl = replace(sgl, lands_first=_lands_first(springs[-window:], params))
        segments.append(sgl)
        status, message = r.status.value, r.message
        if stopped:
            if r.status is SimStatus.TIME_LIMIT:
                message = (f"no touchdown for {opt.t_max:g} s after touchdown {done} "
                           f"(no flight phase any more; final mode {r.final_mode})")
            for _ in ends[i + 1:]:
                segments.append(Settling("none", {}, None, f"the run stopped earlier: {message}"))
            break
        if i < len(kick_at):
            last = evs[-1]
            x = last.state_before.copy()
            x[ihd] += kicks[i][0]
            x[ithd] += kicks[i][1]
            mode, t0 = last.mode_before, last.time
            kick_t.append(last.time)
    nq = len(sec.chart_names)
    return PerturbationResult(
        dict(params), np.asarray(start_q, float).copy(), fps, kicks, kick_at,
        np.concatenate(ts), np.vstack(xs), system.state_names, np.array(td_t),
        np.array(td_x).reshape(len(td_x), system.nx), np.array(td_q).reshape(len(td_q), nq),
        legs, springs, kick_t, segments, status, message)


# ------------------------------------------------------------------ Fig. 8 / Table 1
@dataclass
class RollSweep:
    """Gaits of one kind solved at increasing values of one parameter."""

    param: str
    records: list[GaitRecord]
    stop_reason: str = ""

    @property
    def values(self) -> np.ndarray:
        return np.array([r.params[self.param] for r in self.records])

    def found(self, stable_only: bool = False) -> list[GaitRecord]:
        return [r for r in self.records if r.found and (r.stable or not stable_only)]

    def curve(self, stable_only: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Parameter values and largest roll (rad) of the found (stable) gaits."""
        recs = self.found(stable_only)
        return (np.array([r.params[self.param] for r in recs]),
                np.array([r.max_abs_th for r in recs]))


def sweep_roll(finder: GaitFinder, params: Mapping[str, float], values: Sequence[float],
               gait: str = "dominant", param: str = "k1", start: GaitRecord | None = None,
               max_failures: int = 2, settle_returns: int = 30) -> RollSweep:
    """Solve the ``gait`` at each of ``values`` of ``param`` (increasing), as far as it exists.

    Each value is first solved from the previous gait with its sequence (cached
    solver), then, if that fails or gives an unstable gait, from the state the
    simulation settles to after ``settle_returns`` returns (so a stable gait in
    a new event sequence beyond a grazing is picked up). The sweep stops after
    ``max_failures`` values in a row without a gait of that kind.
    """
    records: list[GaitRecord] = []
    prev = start
    fails = 0
    reason = "all values done"
    for v in values:
        pv = {**params, param: float(v)}
        rec = None
        if prev is not None and prev.found:
            sol = finder.solve(pv, prev.q0, sequence=prev.sequence)
            if sol is not None and sol.success and \
                    gait_kind(finder.system, sol.sequence) == gait:
                rec = GaitRecord.from_solution(gait, sol, pv, "continued from the previous value")
        if rec is None or not rec.stable:
            q0 = prev.q0 if prev is not None and prev.found else readme_start(pv)
            q = finder.settle(pv, q0, settle_returns)
            if np.all(np.isfinite(q)):
                sol = finder.solve(pv, q)
                if sol is not None and sol.success and \
                        gait_kind(finder.system, sol.sequence) == gait:
                    alt = GaitRecord.from_solution(gait, sol, pv, "found after settling")
                    if rec is None or alt.stable:
                        rec = alt
        if rec is None:
            records.append(GaitRecord.missing(gait, pv, "no period-one gait of this kind"))
            fails += 1
            if fails >= max_failures:
                reason = f"no {gait} gait at {max_failures} values in a row (last {v:g})"
                break
            continue
        fails = 0
        records.append(rec)
        prev = rec
    return RollSweep(param, records, reason)


@dataclass(frozen=True)
class RollTrend:
    """Trend of the largest roll against ``k1``.

    Attributes
    ----------
    n
        Number of gaits used.
    slope
        Least-squares slope, unit of the roll per unit of the parameter (``nan`` if ``n < 2``).
    monotone
        The roll never rises by more than ``tol`` from one value to the next.
    rises
        ``(k_a, k_b, roll_a, roll_b)`` of every rise by more than ``tol``.
    k_range
        Smallest and largest parameter value used.
    """

    n: int
    slope: float
    monotone: bool
    rises: tuple[tuple[float, float, float, float], ...]
    k_range: tuple[float, float]


#: slack of "the roll never rises" (rad): 0.05 deg, well below Table 1's spreads (0.4-0.6 deg)
ROLL_RISE_TOL = math.radians(0.05)


def roll_trend(values: Sequence[float], roll: Sequence[float],
               tol: float = ROLL_RISE_TOL) -> RollTrend:
    """Least-squares slope and monotonicity of ``roll`` (rad) against ``values``."""
    k = np.asarray(values, float)
    r = np.asarray(roll, float)
    order = np.argsort(k)
    k, r = k[order], r[order]
    n = len(k)
    if n == 0:
        return RollTrend(0, math.nan, False, (), (math.nan, math.nan))
    slope = float(np.polyfit(k, r, 1)[0]) if n >= 2 and np.ptp(k) > 0 else math.nan
    rises = tuple((float(k[i]), float(k[i + 1]), float(r[i]), float(r[i + 1]))
                  for i in range(n - 1) if r[i + 1] - r[i] > tol)
    return RollTrend(n, slope, not rises, rises, (float(k[0]), float(k[-1])))


# ------------------------------------------------------------------ the diagram (k1 -> k2)
#: settled iterates count as a fixed point of P or P^2 when this close (max norm)
DIAGRAM_SETTLED_TOL = 1e-4  # as study.diagram.SETTLED_TOL: the same test of settling
#: returns simulated at k1 = k2 to see what a gait's state settles onto, and the longest
#: period (in half-strides) looked for
FATE_RETURNS, FATE_MAX_PERIOD = 120, 8


def diagram_providers(system: HybridSystem, gaits: Mapping[str, GaitRecord], lo: float,
                      settle: int = 40) -> list:
    """Seed providers of the paper's diagram: the named gaits at ``lo``, then settling.

    The named gaits (``gaits``, solved at ``k1 = lo``) come first so the families
    they start carry the lowest ids; ``settle = 0`` leaves the settling provider out.
    The settling provider simulates ``edubot_opt_problems.edubot.SETTLE_GRID`` for
    ``settle`` returns at each sample value and solves the states that settled onto an orbit
    of period one to ``study.diagram.SETTLE_MAX_PERIOD`` half-strides (the period-three
    rocking gait at ``k1 = k2`` among them).
    """
    from edubot_opt.study.diagram import SeedProvider, settling_provider

    named = [r.solution for r in gaits.values() if r.found and r.solution is not None]
    providers = [SeedProvider("named", lambda params: list(named), values=(float(lo),))]
    if settle <= 0:
        return providers
    chart = system.require_section().chart_names
    grid = [np.array(q) for q in itertools.product(*(SETTLE_GRID[c] for c in chart))]
    providers.append(settling_provider(system, grid, settle))
    return providers


def compute_diagram(system: HybridSystem, params: Mapping[str, float],
                    gaits: Mapping[str, GaitRecord], lo: float, hi: float, samples: int = 3,
                    settle: int = 40, path: str | os.PathLike | None = None,
                    progress: Callable[[str], None] | None = None):
    """Every gait family over ``k1`` in ``[lo, hi]`` (see ``study.diagram.collect_diagram``).

    ``path``: a diagram file; an existing one of the same study is resumed (its
    finished families kept) and the file is rewritten after every finished half.
    The symmetric hop is searched at ``k1 = k2`` (:func:`symmetric_hop_search`) and
    recorded in the diagram's ``searches``, found or with why none exists.
    """
    from edubot_opt.continuation import ContinuationOptions
    from edubot_opt.io.diagram_file import load_diagram, save_diagram
    from edubot_opt.io.persistence import resume_branch
    from edubot_opt.study.diagram import DiagramOptions, collect_diagram

    options = DiagramOptions(samples=samples, continuation=ContinuationOptions(max_points=400))
    previous = None
    if path is not None and os.path.exists(path):
        old = load_diagram(path)
        same = (old.model == system.name and old.param == "k1" and (old.lo, old.hi) == (lo, hi)
                and all(abs(old.params.get(k, v) - v) == 0 for k, v in params.items()
                        if k != "k1"))
        previous = old if same else None

    def save(d) -> None:
        if path is not None:
            save_diagram(d, path, system)

    def resume(branch, to, opt, on_point):
        return resume_branch(branch, to=to, options=opt, on_point=on_point)

    hop = symmetric_hop_search(system, params, "k1")
    return collect_diagram(system, {**params, "k1": lo}, "k1", lo, hi,
                           diagram_providers(system, gaits, lo, settle), options,
                           searches=[hop] if hop is not None else [],
                           previous=previous, resume=resume, progress=progress,
                           on_change=save)


def symmetric_hop_search(system: HybridSystem, params: Mapping[str, float], param: str):
    """The search for the symmetric vertical hop at ``k1 = k2``, for a diagram in ``param``.

    The hop (``th = thd = 0``, both legs together: coincident events,
    :func:`edubot_opt_problems.edubot.edubot_symmetric_hop`) exists only where
    ``k1 = k2`` (and ``B1 = B2`` when damped), so it is no family of a diagram
    in ``k1``: it is searched at ``k1 = k2`` (``param = 'k2'``: at ``k2 = k1``)
    and recorded as found, with its one-sided Floquet analysis and stability
    verdict, or not found, with why none exists (the vertical return map's
    gain for ``edubot``, the torque of ``B1 != B2`` for ``edubot-paper``).
    The conservative model is solved at the energy ``E0`` of the named gaits.

    Returns
    -------
    PointSearch or None
        ``None`` for a parameter other than ``k1`` or ``k2``, or a model not
        built by ``edubot_model``.
    """
    from edubot_opt.core.errors import GaitError
    from edubot_opt.study.diagram import PointOrbit, PointSearch, SearchStatus

    variant = system.info.get("variant")
    if system.info.get("family") != "edubot" or variant not in edubot.VARIANTS or \
            param not in ("k1", "k2"):
        return None
    other = "k2" if param == "k1" else "k1"
    value = float(params[other])
    word = edubot.SYMMETRIC_HOP_WORDS[variant]
    what = (f"the symmetric vertical hop {word} (th = thd = 0, both legs together) at "
            f"{param} = {other} = {value:g}" + (" on the energy level E0" if variant ==
                                               "conservative" else ""))

    def search(p: dict[str, float]):
        try:
            gait = edubot.edubot_symmetric_hop(system, p)
        except GaitError as exc:  # not invariant, or no fixed point of the vertical map
            return PointOrbit(SearchStatus.NOT_FOUND, " ".join(str(exc).split()),
                              {"sequence": word})
        rec = gait.to_dict()
        if not gait.success:
            return PointOrbit(SearchStatus.NOT_FOUND, f"the hop's BVP {gait.status.value}: "
                              f"{gait.message}", rec)
        one = rec["one_sided"]
        radii = sorted({round(o["spectral_radius"], 4) for o in one["orders"] if o["occurs"]})
        msg = (f"hd = {gait.q0[0]:.8g} m/s, period {gait.period:.4g} s; "
               f"{one['verdict']} (spectral radii of the occurring orders of the coincident "
               f"events: {', '.join(f'{r:g}' for r in radii)}; {one['message']})")
        return PointOrbit(SearchStatus.FOUND, msg, rec, (np.asarray(gait.z0, float),),
                          bool(one["stable"]))

    return PointSearch("symmetric_hop", value, search, what)


class FateStatus(str, Enum):
    """How a gait's state fared when simulated at another ``k1``."""

    SETTLED = "settled"  #: onto a periodic orbit
    NOT_SETTLED = "not_settled"  #: still moving, no period found
    NO_RETURN = "no_return"  #: fell, rolled over or came to rest


@dataclass(frozen=True)
class GaitFate:
    """What the state of a gait settles onto when simulated at another ``k1``.

    Attributes
    ----------
    name
        The gait whose touchdown state is the start (``'dominant'``, ...).
    k1
        Where it is simulated.
    period
        Period in half-strides of the settled orbit (``None``: did not settle).
    returns
        Returns simulated (fewer than asked: the robot fell or came to rest).
    state
        The last touchdown state (section chart).
    max_abs_th
        Largest ``|th|`` at the touchdowns of the settled cycle (rad).
    message
        The outcome in words.
    """

    name: str
    k1: float
    status: FateStatus
    period: int | None
    returns: int
    state: np.ndarray
    max_abs_th: float
    message: str

    @property
    def success(self) -> bool:
        return self.status is FateStatus.SETTLED


def gait_fate(system: HybridSystem, params: Mapping[str, float], record: GaitRecord,
              k1: float, returns: int = FATE_RETURNS) -> GaitFate:
    """Simulate ``record``'s touchdown state at ``k1`` for ``returns`` returns; its period."""
    pk = {**params, "k1": float(k1)}
    rm = ReturnMap(system, pk, options=SimOptions(rtol=1e-9, atol=1e-11, t_max=5.0))
    it = rm.iterate(record.q0, returns)
    n = len(it) - 1
    th = list(system.require_section().chart_names).index("th")
    if n < returns:
        return GaitFate(record.name, float(k1), FateStatus.NO_RETURN, None, n, it[-1],
                        math.nan, f"no return after {n} of {returns} returns (fell or came "
                        "to rest)")
    period = settled_period(it, DIAGRAM_SETTLED_TOL, window=2 * FATE_MAX_PERIOD,
                            max_period=FATE_MAX_PERIOD)
    if period is None:
        return GaitFate(record.name, float(k1), FateStatus.NOT_SETTLED, None, n, it[-1],
                        math.nan, f"not settled after {returns} returns (no period up to "
                        f"{FATE_MAX_PERIOD} half-strides within {DIAGRAM_SETTLED_TOL:g})")
    roll = float(np.max(np.abs(it[-period:, th])))
    return GaitFate(record.name, float(k1), FateStatus.SETTLED, period, n, it[-1], roll,
                    f"settles onto a period-{period} orbit (half-strides) within "
                    f"{DIAGRAM_SETTLED_TOL:g} after {returns} returns; touchdown |th| up to "
                    f"{roll:.4g} rad")


# ------------------------------------------------------------------ everything
@dataclass
class PaperResults:
    """All numbers behind the figures and the claims table, for one preset.

    Attributes
    ----------
    preset
        Preset name (or ``'custom'``).
    params
        Base parameters: the preset with the paper's ``k1 = 1000``, ``k2 = 2000``.
    quick
        Coarse settings were used.
    conservative
        The conservative F -> L -> S -> R gait at the default energy.
    gaits
        ``'dominant'`` and ``'suppressed'`` damped gaits at the base parameters.
    sweep
        Dominant gaits at increasing ``k1`` (Fig. 8).
    trajectories
        Dense simulations of found dominant gaits, keyed by ``k1``.
    perturbations
        Fig. 6 runs keyed by ``k1``.
    gaits_at
        Gaits looked for at each perturbation ``k1``: ``{k1: {name: GaitRecord}}``.
    branches
        Continuation branches in ``k1`` (empty in quick mode).
    timings
        Seconds per stage.
    notes
        Remarks (skipped stages, fallbacks).
    conservative_trajectory
        Six half-strides of the conservative gait (Fig. 3), if it was found.
    sweep_suppressed
        Suppressed gaits at increasing ``k1`` up to the last perturbation ``k1``
        (seeds for the search there).
    perturbations_shifted
        The Fig. 6 runs with every kick one touchdown later (the other phase of
        the stride), keyed by ``k1``.
    diagram
        Every gait family over ``k1`` in ``[k1, k2]``
        (:class:`~edubot_opt.study.diagram.Diagram`; ``None`` in quick mode).
    fates
        What the state of each base gait settles onto at ``k1 = k2``
        (:class:`GaitFate` by gait name; empty in quick mode).
    """

    preset: str
    params: dict[str, float]
    quick: bool
    conservative: GaitRecord
    gaits: dict[str, GaitRecord]
    sweep: RollSweep
    trajectories: dict[float, GaitTrajectory]
    perturbations: dict[float, PerturbationResult]
    gaits_at: dict[float, dict[str, GaitRecord]]
    branches: list = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    conservative_trajectory: GaitTrajectory | None = None
    sweep_suppressed: RollSweep | None = None
    perturbations_shifted: dict[float, PerturbationResult] = field(default_factory=dict)
    diagram: object | None = None
    fates: dict[str, GaitFate] = field(default_factory=dict)


class _Timer:
    def __init__(self, timings: dict[str, float], name: str) -> None:
        self.timings, self.name = timings, name

    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.timings[self.name] = self.timings.get(self.name, 0.0) + time.perf_counter() - self.t0
        return False


def _conservative(params: Mapping[str, float]) -> GaitRecord:
    system = edubot_model("conservative")
    pc = _model_params(system, params)
    finder = GaitFinder(system)
    sol = finder.solve(pc, CONSERVATIVE_SEED, sequence=CONSERVATIVE_WORD,
                       energy=default_energy(pc))
    if sol is None or not sol.success:
        why = "no return from the seed" if sol is None else sol.message
        return GaitRecord.missing("conservative", pc, f"{CONSERVATIVE_WORD} at E0: {why}")
    return GaitRecord.from_solution("conservative", sol, pc,
                                    f"{CONSERVATIVE_WORD} at E0 = {default_energy(pc):.6g} J")


def _suppressed_seeds(dominant: GaitRecord, extra: bool) -> list[np.ndarray]:
    """Seeds for the suppressed gait: the mirrored dominant gait (``S q*`` and ``th -> -th``),
    and with ``extra`` two states of the Fig. 5 slice with ``th < 0``."""
    seeds = []
    if dominant.found:
        hd, th, thd = dominant.q0
        seeds += [np.array([hd, -th, -thd]), np.array([hd, -abs(th), thd])]
    if extra:
        seeds += [np.array([SLICE_HD, -0.05, -1.0]), np.array([SLICE_HD, -0.02, 0.5])]
    return seeds


def compute_results(preset: str | Mapping[str, float] = "edubot", quick: bool = False,
                    log: Callable[[str], None] | None = None,
                    diagram_file: str | os.PathLike | None = None) -> PaperResults:
    """Run every analysis of this module for ``preset`` (see :class:`PaperResults`).

    ``quick`` uses a coarser ``k1`` sweep (steps of 100 N/m instead of 50),
    fewer seeds for the suppressed gait, no continuation and no diagram.
    ``diagram_file``: where the diagram over ``[k1, k2]`` is kept (an existing
    file of the same study is resumed; see :func:`compute_diagram`).
    """
    say = log or (lambda s: None)
    name = preset if isinstance(preset, str) else "custom"
    params = preset_params(preset, None)
    params.update(PAPER_K)
    timings: dict[str, float] = {}
    notes: list[str] = []
    damped = edubot_model("damped")
    finder = GaitFinder(damped)

    say("conservative gait")
    with _Timer(timings, "conservative gait"):
        cons = _conservative(params)
    say("dominant and suppressed gaits")
    with _Timer(timings, "gaits at k1 = 1000"):
        dom = find_gait(finder, params, "dominant", seeds=[DOMINANT_SEED],
                        settle_returns=30 if quick else 40)
        # in quick mode edubot_gait (which tries the mirrored dominant gait) is enough
        has_finder = getattr(edubot, "edubot_gait", None) is not None
        sseeds = [] if quick and has_finder else _suppressed_seeds(dom, extra=not quick)
        sup = find_gait(finder, params, "suppressed", seeds=sseeds,
                        settle_returns=0 if quick and has_finder else 30)
    gaits = {"dominant": dom, "suppressed": sup}

    say("k1 sweep")
    with _Timer(timings, "k1 sweep"):
        step = 100.0 if quick else 50.0
        k2 = params["k2"]
        values = np.arange(params["k1"] + step, k2 + 1e-9, step)
        sweep = sweep_roll(finder, params, values, start=dom, max_failures=1 if quick else 2)
        if dom.found:
            sweep.records.insert(0, dom)
        # the suppressed gait too, up to the last perturbation k1: it seeds the search there
        upto = values[values <= max(PERTURBATION_K1) + 1e-9]
        sweep_sup = sweep_roll(finder, params, upto, "suppressed", start=sup,
                               max_failures=1 if quick else 2)
        if sup.found:
            sweep_sup.records.insert(0, sup)

    say("trajectories")
    trajectories: dict[float, GaitTrajectory] = {}
    with _Timer(timings, "trajectories"):
        for rec in sweep.found():
            trajectories[rec.params["k1"]] = gait_trajectory(rec.solution, 6, rec.params)

    say("perturbation runs")
    perturbations: dict[float, PerturbationResult] = {}
    perturbations_shifted: dict[float, PerturbationResult] = {}
    gaits_at: dict[float, dict[str, GaitRecord]] = {}
    with _Timer(timings, "perturbation runs"):
        for k1 in PERTURBATION_K1:
            pk = {**params, "k1": k1}
            if k1 == params["k1"]:
                found = dict(gaits)
            else:
                near = sorted(sweep.found(), key=lambda r: abs(r.params["k1"] - k1))
                dseeds = [r.q0 for r in near[:2]] + [np.asarray(DOMINANT_SEED)]
                # edubot_gait's seeds sit at the preset's gaits; away from them it mostly
                # fails slowly (~15 s per gait), so quick mode relies on the sweep's seeds
                d = find_gait(finder, pk, "dominant", seeds=dseeds,
                              settle_returns=30 if quick else 40, use_model_finder=not quick)
                near_s = sorted(sweep_sup.found(), key=lambda r: abs(r.params["k1"] - k1))
                sseeds_k = [r.q0 for r in near_s[:2]] + _suppressed_seeds(d, True)
                s = find_gait(finder, pk, "suppressed", seeds=sseeds_k,
                              settle_returns=30, use_model_finder=not quick)
                found = {"dominant": d, "suppressed": s}
            gaits_at[k1] = found
            fps = {n: r.q0 for n, r in found.items() if r.found}
            pnotes = []
            if found["dominant"].found:
                start = found["dominant"].q0
                pnotes.append(f"start: the dominant gait at k1 = {k1:g}")
            elif dom.found:
                start = dom.q0
                pnotes.append(f"start: the dominant gait of k1 = {params['k1']:g} (no dominant "
                              f"period-one gait found at k1 = {k1:g})")
            else:
                start = readme_start(pk)
                pnotes.append("start: the README start touchdown (no dominant gait found)")
            run = perturbation_experiment(damped, pk, start, fps)
            run.notes.extend(pnotes)
            perturbations[k1] = run
            # the paper does not say on which tripod its 20th touchdown fell: the same
            # kicks one touchdown later hit the other phase of the stride
            shifted = perturbation_experiment(damped, pk, start, fps,
                                              kick_at=tuple(k + 1 for k in PAPER_KICK_AT),
                                              touchdowns=61)
            shifted.notes.extend(pnotes)
            perturbations_shifted[k1] = shifted

    conservative_trajectory = None
    if cons.found:
        with _Timer(timings, "trajectories"):
            conservative_trajectory = gait_trajectory(
                cons.solution, 6, cons.params, label="conservative gait (at E0, unstable)")

    branches = []
    if not quick and dom.found:
        say("continuation in k1")
        from edubot_opt.continuation import continue_gait

        with _Timer(timings, "continuation"):
            for to in (params["k2"], 0.5 * params["k1"]):
                try:
                    br = continue_gait(dom.solution, "k1", to=to)
                except (EdubotOptError, ArithmeticError) as exc:
                    notes.append(f"continuation towards k1 = {to:g} failed: {exc}")
                    continue
                br.label = "up" if to > params["k1"] else "down"
                branches.append(br)
                sps = ", ".join(f"{sp.type} at k1 = {sp.param:.6g}"
                                for sp in br.special_points if sp.type != "end")
                notes.append(f"continuation {br.label} from k1 = {params['k1']:g}: "
                             f"{br.status} ({len(br.points)} points; {br.message}); "
                             f"special points: {sps or 'none'}")
    diagram = None
    fates: dict[str, GaitFate] = {}
    if not quick:
        say("diagram over k1")
        with _Timer(timings, "diagram"):
            diagram = compute_diagram(damped, params, gaits, params["k1"], params["k2"],
                                      path=diagram_file)
            notes.append(f"diagram over k1 in [{params['k1']:g}, {params['k2']:g}]: "
                         f"{diagram.status}: {diagram.message}")
        with _Timer(timings, "fates at k1 = k2"):
            fates = {n: gait_fate(damped, params, r, params["k2"])
                     for n, r in gaits.items() if r.found}
    return PaperResults(name, params, quick, cons, gaits, sweep, trajectories, perturbations,
                        gaits_at, branches, timings, notes, conservative_trajectory, sweep_sup,
                        perturbations_shifted, diagram, fates)


# ------------------------------------------------------------------ claims
@dataclass(frozen=True)
class Claim:
    """One claim of the paper checked against computed results.

    Attributes
    ----------
    key
        Short identifier (``'i'`` ... ``'v'``).
    statement
        The claim in words.
    verdict
        ``'holds'``, ``'fails'`` or ``'undetermined'``.
    evidence
        The numbers behind the verdict: one line, or several (``\\n``); a line
        indented by two more spaces than the one above it details that line.
    """

    key: str
    statement: str
    verdict: str
    evidence: str


def _claim_conservative(rec: GaitRecord) -> Claim:
    s = "the conservative F->L->S->R period-one gait is unstable"
    if not rec.found:
        return Claim("i", s, "undetermined", f"gait not found: {rec.message}")
    m = rec.multipliers
    prod = complex(np.prod(m)) if len(m) else complex("nan")
    ev = (f"spectral radius {rec.spectral_radius:.6g}; multipliers "
          f"{', '.join(_fmt_complex(v) for v in m)} (product {abs(prod):.6g}, area "
          f"preserving: 1); touchdown (hd, th, thd) = "
          f"({', '.join(f'{v:.5g}' for v in rec.q0)})")
    if rec.spectral_radius > 1 + 1e-6:
        return Claim("i", s, "holds", ev)
    if rec.spectral_radius < 1 - 1e-6:
        return Claim("i", s, "fails", ev)
    return Claim("i", s, "undetermined", ev + " (neutral to 1e-6)")


def _claim_two_gaits(gaits: Mapping[str, GaitRecord], params: Mapping[str, float]) -> Claim:
    s = (f"the damped model has a dominant and a suppressed stable gait at "
         f"k1 = {params['k1']:g}, k2 = {params['k2']:g}")
    parts = [gaits[n].describe() if n in gaits else f"{n}: not looked for" for n in GAITS]
    ev = "; ".join(parts)
    recs = [gaits.get(n) for n in GAITS]
    if any(r is not None and r.found and not r.stable for r in recs):
        return Claim("ii", s, "fails", ev)
    if all(r is not None and r.found and r.stable for r in recs):
        return Claim("ii", s, "holds", ev)
    return Claim("ii", s, "undetermined", ev + " (not found is not proof of absence)")


def _claim_tilt(gaits: Mapping[str, GaitRecord], sweep: RollSweep | None) -> Claim:
    s = (f"the tilt stays under {TILT_LIMIT:.3g} rad (the paper: \"{TILT_LIMIT_DEG:g} degrees\"; "
         "max |th| over the gait)")
    recs = [r for r in gaits.values() if r.found and r.stable]
    if not recs:
        return Claim("iii", s, "undetermined", "no stable gait found at the base parameters")
    worst = max(r.max_abs_th for r in recs)
    ev = ", ".join(f"{r.name} {r.max_abs_th:.4g} rad" for r in recs)
    others = [r for r in gaits.values() if r.found and not r.stable]
    if others:
        ev += " (not counted, unstable: " + ", ".join(
            f"{r.name} {r.max_abs_th:.4g} rad" for r in others) + ")"
    if sweep is not None and sweep.found(True):
        k, roll = sweep.curve(True)
        i = int(np.argmax(roll))
        ev += f"; over the k1 sweep at most {roll[i]:.4g} rad (k1 = {k[i]:g})"
    return Claim("iii", s, "holds" if worst < TILT_LIMIT else "fails", ev)


def _claim_trend(sweep: RollSweep, k2: float) -> Claim:
    s = "the maximum roll decreases as k1 -> k2"
    k, roll = sweep.curve(stable_only=True)
    tr = roll_trend(k, roll)
    if tr.n < 3:
        return Claim("iv", s, "undetermined",
                     f"only {tr.n} stable dominant gait(s) in the sweep ({sweep.stop_reason})")
    pts = ", ".join(f"{a:g}: {b:.3g}" for a, b in zip(k, roll, strict=True))
    ev = (f"least-squares slope {100 * tr.slope:.3g} rad per 100 N/m over k1 = "
          f"{tr.k_range[0]:g}..{tr.k_range[1]:g} ({tr.n} stable gaits; k2 = {k2:g}; "
          f"sweep: {sweep.stop_reason}); max roll [rad] by k1: {pts}")
    if tr.slope >= 0:
        return Claim("iv", s, "fails", ev)
    if tr.monotone:
        return Claim("iv", s, "holds", ev)
    rises = "; ".join(f"rises {ra:.3g} -> {rb:.3g} rad from k1 = {ka:g} to {kb:g}"
                      for ka, kb, ra, rb in tr.rises)
    return Claim("iv", s, "undetermined", f"overall slope negative but not monotone ({rises}); "
                 + ev)


def named_families(results: PaperResults) -> dict[str, object]:
    """The diagram family each found base gait lies on, by gait name (``{}`` without diagram)."""
    d = results.diagram
    if d is None:
        return {}
    out = {}
    found = [n for n, r in results.gaits.items() if r.found and r.solution is not None]
    for i, name in enumerate(found, 1):
        key = f"named@{d.lo:.12g}#{i}"
        fam = next((f for f in d.branches if f.seed_key == key
                    or any(m.get("key") == key for m in f.merged)), None)
        if fam is not None:
            out[name] = fam
    return out


def _stable_roll(fam) -> tuple[np.ndarray, np.ndarray]:
    pts = [p for p in fam.points if p.stable and "max_abs_th" in (p.measures or {})]
    return (np.array([p.param for p in pts], float),
            np.array([p.measures["max_abs_th"] for p in pts], float))


def roll_chain(results: PaperResults) -> list[tuple[object, np.ndarray, np.ndarray]]:
    """The stable gaits the robot is on from ``k1`` to ``k2``, from the diagram.

    The dominant family while it is stable, then, at every end, the stable
    family that carries on nearest above it (only its part beyond the end).
    Returns ``(family, k1 values, max roll)`` per stretch; ``[]`` without a
    diagram or a dominant family.
    """
    fam = named_families(results).get("dominant")
    if fam is None:
        return []
    k, r = _stable_roll(fam)
    if not len(k):
        return []
    chain = [(fam, k, r)]
    used = {fam.id}
    while True:
        end = chain[-1][1][-1]
        best = None
        for other in results.diagram.branches:
            if other.id in used:
                continue
            ko, ro = _stable_roll(other)
            keep = ko > end
            if not np.any(keep):
                continue
            if best is None or ko[keep][0] < best[1][0]:
                best = (other, ko[keep], ro[keep])
        if best is None:
            return chain
        chain.append(best)
        used.add(best[0].id)


def _rises(k: np.ndarray, r: np.ndarray, tol: float = ROLL_RISE_TOL
           ) -> list[tuple[float, float, float, float]]:
    """Stretches where ``r`` climbs more than ``tol`` above its lowest value so far.

    ``(k_a, k_b, r_a, r_b)``: from the lowest point before the rise to its peak.
    Branch points are close together, so a slack per step (as for the sweep)
    would let a steady climb through; the slack is against the running minimum.
    """
    out = []
    i_min, cur = 0, None
    for j in range(1, len(k)):
        if r[j] < r[i_min]:
            if cur is not None:
                out.append(cur)
                cur = None
            i_min = j
        elif r[j] - r[i_min] > tol and (cur is None or r[j] > cur[3]):
            cur = (float(k[i_min]), float(k[j]), float(r[i_min]), float(r[j]))
    if cur is not None:
        out.append(cur)
    return out


def _claim_trend_diagram(results: PaperResults) -> Claim | None:
    """Claim (iv) over the whole range from the diagram's branches (``None``: no diagram)."""
    s = "the maximum roll decreases as k1 -> k2"
    chain = roll_chain(results)
    if not chain:
        return None
    k2 = results.params["k2"]
    parts = []
    for i, (fam, k, r) in enumerate(chain):
        how = "the dominant family" if i == 0 else "then"
        parts.append(f"{how} {fam.label} (stable, k1 = {k[0]:.6g}..{k[-1]:.6g}): "
                     f"{r[0]:.4g} -> {r[-1]:.4g} rad")
    # a family taking over within the previous one's range leaves no gap
    gaps = [(a[1][-1], b[1][0]) for a, b in zip(chain, chain[1:], strict=False)
            if _stable_roll(b[0])[0][0] > a[1][-1]]
    k = np.concatenate([c[1] for c in chain])
    r = np.concatenate([c[2] for c in chain])
    tr = roll_trend(k, r)
    ev = "; ".join(parts)
    ev += (f"; least-squares slope {100 * tr.slope:.3g} rad per 100 N/m over k1 = "
           f"{tr.k_range[0]:.6g}..{tr.k_range[1]:.6g} ({tr.n} stable points of "
           f"{len(chain)} families; k2 = {k2:g})")
    if gaps:
        ev += "; no stable family on " + ", ".join(
            f"k1 = {a:.6g}..{b:.6g}" for a, b in gaps)
    if k[-1] < k2 - 1e-6 * k2:
        ev += f"; none beyond k1 = {k[-1]:.6g}"
    fate = results.fates.get("dominant")
    if fate is not None:
        ev += f"; at k1 = k2 the dominant gait's state {fate.message}"
    if tr.n < 3:
        return Claim("iv", s, "undetermined", f"only {tr.n} stable points; " + ev)
    rises = _rises(k, r)
    if not rises and tr.slope < 0:
        return Claim("iv", s, "holds", ev)
    # along continued branches a rise is the orbit's, not a sampling artefact: it fails there
    where = "; ".join(f"{ra:.4g} -> {rb:.4g} rad from k1 = {ka:.6g} to {kb:.6g}"
                      for ka, kb, ra, rb in rises)
    return Claim("iv", s, "fails", (f"the roll rises: {where}; " if where else "") + ev)


def _end_at(half) -> float:
    """Where a half ends: its located final sequence change, else its last point."""
    last = half.points[-1].param
    sp = next((x for x in reversed(half.special_points) if x.type == "sequence_change"
               and not x.info.get("continued")), None)
    return float(sp.param) if sp is not None else float(last)


def family_lines(results: PaperResults) -> list[str]:
    """One Markdown bullet per diagram family: word, period, range, stability, ends."""
    d = results.diagram
    if d is None:
        return []
    names = {fam.id: n for n, fam in named_families(results).items()}
    lines = []
    for fam in d.branches:
        pts = fam.points
        if not pts:
            continue
        who = f" (the {names[fam.id]} gait)" if fam.id in names else ""
        words = " / ".join(" ".join(w) for w in fam.words)
        stab = ", ".join(f"{'stable' if g['stable'] else 'unstable'} {g['from']:.6g}.."
                         f"{g['to']:.6g}" for g in fam.stability)
        ends = []
        for direction in ("down", "up"):
            h = fam.halves.get(direction)
            if h is None or not h.points:
                continue
            ends.append(f"{direction} at k1 = {_end_at(h):.10g}: {h.status} "
                        f"({' '.join(h.message.split())})")
        lines.append(f"family {fam.id}{who}: word {words}; {fam.period} half-stride(s); "
                     f"k1 = {min(p.param for p in pts):.6g}..{max(p.param for p in pts):.6g}; "
                     f"{stab}; origin {fam.origin}; ends: " + "; ".join(ends))
    return lines


def fate_lines(results: PaperResults) -> list[str]:
    """The fate of each base gait at ``k1 = k2``: where its family ends and what it settles onto."""
    d = results.diagram
    if d is None:
        return []
    k2 = results.params["k2"]
    fams = named_families(results)
    tol = 1e-6 * max(1.0, abs(k2))
    lines = []
    for name, rec in results.gaits.items():
        if not rec.found:
            lines.append(f"the {name} gait: not found at k1 = {results.params['k1']:g}")
            continue
        fam = fams.get(name)
        text = f"the {name} gait"
        if fam is None:
            text += ": no diagram family"
        else:
            up = fam.halves.get("up")
            top = max(p.param for p in fam.points)
            if up is not None and top >= k2 - tol:
                text += f" (family {fam.id}) reaches k1 = k2 = {k2:g}"
            elif up is not None:
                text += (f" (family {fam.id}) ends at k1 = {_end_at(up):.10g} ({up.status}: "
                         f"{' '.join(up.message.split())})")
        fate = results.fates.get(name)
        if fate is not None:
            text += f"; at k1 = k2 = {k2:g} its touchdown state {fate.message}"
        lines.append(text)
    at_k2 = [f for f in d.branches if f.points and max(p.param for p in f.points) >= k2 - tol]
    lines.append("families reaching k1 = k2: " + (", ".join(f.label for f in at_k2)
                                                  if at_k2 else "none"))
    for rec in d.searches:
        meets = [m for m in rec.get("families", []) if m["meets"]]
        text = f"the {rec['name'].replace('_', ' ')} at k1 = k2 = {rec['param']:g}: " \
            f"{rec['status'].replace('_', ' ')}: {rec['message']}"
        if meets:
            text += "; it is the k1 = k2 point of " + ", ".join(
                f"family {m['branch']} (touchdowns {m['distance']:.2g} apart)" for m in meets)
        elif rec.get("families"):
            m = rec["families"][0]
            text += (f"; no family reaches it (nearest: family {m['branch']}, touchdowns "
                     f"{m['distance']:.3g} apart)")
        lines.append(text)
    return lines


#: a settled stretch lies on a diagram family when its touchdowns come this close (max
#: norm, chart) to the family's touchdown at the run's k1: a kicked run has settled to
#: ~1e-5 after 20 touchdowns (Fig. 6 runs), distinct orbits are 1e-2 and more apart
STRETCH_FAMILY_TOL = 1e-3


def _stretch_rows(run: PerturbationResult, j: int) -> np.ndarray:
    """The canonical touchdown charts of stretch ``j`` of ``run`` (before the first kick: 0)."""
    edges = [0, *run.kick_at, len(run.touchdown_chart)]
    if j + 1 >= len(edges):
        return run.touchdown_chart[:0]
    return run.touchdown_chart[edges[j]:edges[j + 1]]


def stretch_family(run: PerturbationResult, j: int, diagram, window: int = 6):
    """The diagram family stretch ``j`` of ``run`` settled onto, or ``None``.

    The last ``window`` touchdowns of the stretch (canonical chart) are compared
    with each family's touchdown at the run's ``k1`` (interpolated between the
    bracketing points; the interpolation's error bound, the change between
    them, is added to :data:`STRETCH_FAMILY_TOL`). Returns ``(family, distance,
    point)``, ``point`` the family's point nearest to ``k1`` (its word is the
    family's word there: a family may change words along the range).
    """
    if diagram is None:
        return None
    rows = _stretch_rows(run, j)[-window:]
    if not len(rows) or not np.all(np.isfinite(rows)):
        return None
    k1 = run.params.get(diagram.param, math.nan)
    best = None
    for fam in diagram.branches:
        pts = fam.points
        for a, b in zip(pts, pts[1:], strict=False):
            if (a.param - k1) * (b.param - k1) > 0 or a.param == b.param:
                continue
            f = (k1 - a.param) / (b.param - a.param)
            q = (1 - f) * a.q0 + f * b.q0
            d = float(np.min(np.max(np.abs(rows - q[None, :]), axis=1)))
            bound = float(np.max(np.abs(b.q0 - a.q0)))
            if d <= STRETCH_FAMILY_TOL + bound and (best is None or d < best[1]):
                best = (fam, d, a if abs(a.param - k1) <= abs(b.param - k1) else b)
    return best


def orbit_name(run: PerturbationResult, j: int, diagram=None, short: bool = False) -> str:
    """The orbit stretch ``j`` settled onto, in words (never a period-n orbit as a named gait).

    A stretch is the dominant or suppressed gait only when it settled onto that
    period-one fixed point (its label); any other orbit is named by its period,
    the leg landing first and, with a diagram, the family it lies on (word and
    period; ``short``: its id and period only).
    """
    sgl = run.segments[j]
    if sgl.label == "none":
        return "no orbit (the run stopped)"
    found = stretch_family(run, j, diagram)
    on = ""
    if found is not None:
        fam, d, near = found
        on = (f"on diagram family {fam.id} (P{fam.period})" if short else
              f"on diagram family {fam.id} ({fam.period} half-stride(s), word "
              f"{' '.join(near.sequence)} at k1 = {near.param:.6g}; touchdowns {d:.2g} away)")
    if sgl.label in run.fixed_points:
        what, facts = f"the {sgl.label} gait", ["period one"]
    else:
        what, facts = (f"a period-{sgl.period} orbit" if sgl.period else "no settled orbit"), []
    if sgl.lands_first:
        facts.append(f"{sgl.lands_first} leg first")
    head = ", ".join(facts)
    inner = "; ".join(x for x in (head, on) if x)
    return f"{what} ({inner})" if inner else what


def _run_text(k1: float, run: PerturbationResult, diagram=None) -> str:
    """One line for the run, then one indented line per stretch (see :class:`Claim`)."""
    segs = []
    for j, sgl in enumerate(run.segments):
        where = "before the kicks" if j == 0 else f"after kick {j}"
        dist = ", ".join(f"d({n}) = {d:.3g}" for n, d in sgl.distances.items())
        segs.append(f"  {where}: {orbit_name(run, j, diagram)}"
                    f"{' (' + dist + ')' if dist else ''}")
    fps = ", ".join(run.fixed_points) or "none found"
    tail = f"run {run.status}" + (f" ({run.message})" if run.status != "completed" else "")
    return "\n".join([f"k1 = {k1:g} (fixed points: {fps}); {tail}", *segs])


def _indent(text: str) -> str:
    return "\n".join("  " + line for line in text.split("\n"))


def _perturbation_parts(a: PerturbationResult, b: PerturbationResult) -> tuple[str, str]:
    """Verdicts of the rejection run ``a`` and the switching run ``b``.

    Orbits are told apart by what they are, not only by the spring landing
    first: a stretch is the dominant or suppressed gait only on that
    period-one fixed point (its label). Rejection: every stretch after a kick
    is the gait the run started on (another orbit landing on the same spring,
    e.g. a period-two one, is no rejection). Switching: both named gaits among
    the stretches and a change between them; a switch onto any other orbit is
    none of the paper's (the evidence names that orbit).
    """
    la = a.classifications
    if la[0] in a.fixed_points and la[0] in GAITS:
        part_a = "holds" if all(lab == la[0] for lab in la[1:]) else "fails"
    else:
        part_a = "undetermined"
    lb = b.classifications
    named = [lab for lab in lb if lab in GAITS and lab in b.fixed_points]
    if len(set(named)) >= 2 and any(lb[j] != lb[j - 1] for j in range(1, len(lb))):
        part_b = "holds"
    elif not b.fixed_points and not any(s.lands_first for s in b.segments):
        part_b = "undetermined"
    else:
        part_b = "fails"
    return part_a, part_b


def _switches(run: PerturbationResult, diagram=None) -> str:
    """What each kick that changed the orbit switched the system from and to, in words."""
    names = [orbit_name(run, j, diagram, short=True) for j in range(len(run.segments))]
    moves = [f"kick {j}: {names[j - 1]} -> {names[j]}" for j in range(1, len(names))
             if names[j] != names[j - 1]]
    return "; ".join(moves) if moves else "no kick changes the orbit"


def _combine(part_a: str, part_b: str) -> str:
    if part_a == part_b == "holds":
        return "holds"
    return "fails" if "fails" in (part_a, part_b) else "undetermined"


def _claim_perturbations(runs: Mapping[float, PerturbationResult],
                         shifted: Mapping[float, PerturbationResult] | None = None,
                         diagram=None) -> Claim:
    k_rej, k_sw = PERTURBATION_K1
    s = (f"at k1 = {k_rej:g} the Fig. 6 perturbations are rejected (same gait again); at "
         f"k1 = {k_sw:g} they switch the system between the dominant and suppressed gaits")
    if k_rej not in runs or k_sw not in runs:
        return Claim("v", s, "undetermined", "the perturbation runs are missing")
    a, b = runs[k_rej], runs[k_sw]
    part_a, part_b = _perturbation_parts(a, b)
    verdict = _combine(part_a, part_b)
    kicks = ", ".join(map(str, a.kick_at))
    missing = [g for g in GAITS if g not in b.fixed_points]
    absent = (f"; no {' or '.join(missing)} period-one gait found at k1 = {k_sw:g}"
              if missing else "")
    head = (f"kicks at touchdowns {kicks}: rejection at {k_rej:g}: {part_a} "
            f"({_switches(a, diagram)}); switching at {k_sw:g}: {part_b} "
            f"({_switches(b, diagram)}{absent})")
    runs = [f"kicks at touchdowns {kicks}: rejection {part_a}, switching {part_b}",
            _indent(_run_text(k_rej, a, diagram)), _indent(_run_text(k_sw, b, diagram))]
    if shifted and k_rej in shifted and k_sw in shifted:
        sa, sb = shifted[k_rej], shifted[k_sw]
        pa, pb = _perturbation_parts(sa, sb)
        other = _combine(pa, pb)
        same = "the same verdict" if other == verdict else f"a different verdict ({other})"
        skicks = ", ".join(map(str, sa.kick_at))
        head += (f"; the other stride phase (kicks at touchdowns {skicks}) gives {same} "
                 f"(switching at {k_sw:g}: {_switches(sb, diagram)})")
        runs += [f"kicks at touchdowns {skicks} (the other stride phase): rejection {pa}, "
                 f"switching {pb}", _indent(_run_text(k_rej, sa, diagram)),
                 _indent(_run_text(k_sw, sb, diagram))]
    ev = "\n".join([head, *runs])
    return Claim("v", s, verdict, ev)


def evaluate_claims(results: PaperResults) -> list[Claim]:
    """The claims table, computed from ``results`` (never typed in).

    Verdict rules: (i) spectral radius above / below 1 (by 1e-6); (ii) both
    gaits found and stable holds, either found unstable fails, not found is
    undetermined; (iii) every *stable* gait found at the base parameters under
    the limit (unstable gaits are listed, not counted: they are not observed);
    (iv) holds when the largest roll of the stable dominant gaits of the sweep
    never rises (0.05 deg = 8.7e-4 rad slack) and its least-squares slope is negative, fails
    when the slope is not negative, undetermined when mixed or fewer than three
    gaits; with a diagram (full mode) it is judged over the whole range instead,
    along :func:`roll_chain` (the stable dominant family, then each stable family
    taking over): a rise along these continued branches fails, saying where; (v) holds when
    every stretch after a kick at the first ``k1`` settles back onto the gait it
    started on and the stretches at the second ``k1`` include both the dominant and the
    suppressed gait with a switch between them, for the paper's kick touchdowns (the evidence
    adds the runs with the kicks one touchdown later, the other stride phase). A
    stretch is one of these gaits only on its period-one fixed point: a kick onto
    another orbit (a period-two one landing on the same spring, say) is neither a
    rejection nor the paper's switch, and the evidence names it (:func:`orbit_name`:
    period, spring landing first and, with a diagram, its family's word and period).
    """
    return [
        _claim_conservative(results.conservative),
        _claim_two_gaits(results.gaits, results.params),
        _claim_tilt(results.gaits, results.sweep),
        _claim_trend_diagram(results) or _claim_trend(results.sweep, results.params["k2"]),
        _claim_perturbations(results.perturbations, results.perturbations_shifted,
                             results.diagram),
    ]
