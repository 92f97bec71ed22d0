"""Searching a named EduBot gait away from the presets.

:func:`edubot_opt_problems.edubot.edubot_gait` first tries its seeds (the
presets' fixed points). Away from the presets they miss, and two searches
follow, stopping at the first gait of the requested kind:

* :func:`continue_from_preset`: the requested gait of the nearest registered
  preset, continued along the straight path ``p(s) = (1 - s) p_preset + s p``,
  ``s`` from 0 to 1, by warm-started BVP solves (natural steps in ``s`` with
  step halving) and re-posing when the event word changes;
* :func:`settle_grid`: simulations from a grid of touchdown states, each
  settled and classified (fell, period one on the dominant or the suppressed
  gait, period ``n``, not settled); the period-one runs of the requested kind
  seed the BVP.

A gait's kind is the spring of its first landing (:func:`gait_of_word`).
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from edubot_opt.core.errors import ModelError, NoReturnError
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.model.presets import get_preset, preset_names
from edubot_opt.orbit.solve import GaitSolution, GaitSolver
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

__all__ = [
    "gait_of_word", "nearest_preset", "ContinuationStatus", "PresetContinuation",
    "continue_from_preset", "SettleStatus", "SettledRun", "settle", "GridSearch",
    "settle_grid", "GRID_HD", "GRID_TH", "GRID_THD",
]

#: touchdown grid of :func:`settle_grid`: rates ``hd`` (m/s), roll ``th`` (rad) and
#: roll rates ``thd`` (rad/s). The gaits found so far have ``|th| < 0.4`` and
#: ``|thd|`` up to 17 rad/s; a stable gait's basin can be small (the dominant gait
#: at ``w = 0.10, B1 = B2 = 4, gamma = 1.35``, ``(-0.115, 0.096, 5.25)``, attracts
#: about +-0.08 m/s, +-0.04 rad, +-0.8 rad/s around it), hence the spacing.
GRID_HD: tuple[float, ...] = (-0.15, -0.4)
GRID_TH: tuple[float, ...] = (0.2, 0.1, 0.03, -0.03, -0.1, -0.2)
GRID_THD: tuple[float, ...] = (-8.0, -5.0, -3.0, -1.5, -0.5, 0.5, 1.5, 3.0, 5.0, 8.0)


def gait_of_word(system: HybridSystem, sequence: Sequence[str]) -> str | None:
    """``'dominant'`` if the first event lands on the ``k1`` spring, ``'suppressed'`` on ``k2``.

    The first event fires in the section's pre-event mode (assignment ``A``); its
    transition's ``spring`` info names the spring that lands. ``None`` when the
    word does not start with a touchdown.
    """
    if not sequence:
        return None
    tr = system.transition(system.require_section().pre_mode, sequence[0])
    if tr.info.get("kind") != "touchdown":
        return None
    return {"k1": "dominant", "k2": "suppressed"}.get(tr.info.get("spring"))


def _distance(v: dict, a: dict) -> float:
    """Relative distance ``sqrt(sum ((v_i - a_i) / a_i)^2)`` (absolute where ``a_i = 0``)."""
    return math.sqrt(sum(((v[n] - a[n]) / (abs(a[n]) or 1.0)) ** 2 for n in v))


def nearest_preset(system: HybridSystem, v: dict) -> tuple[str, dict, float] | None:
    """The registered preset nearest to ``v`` in relative parameter distance.

    Returns ``(name, values, distance)``; ``None`` when no preset covers the
    model's parameters.
    """
    best = None
    for name in preset_names():
        vals = get_preset(name).resolve()
        if not set(system.parameter_names) <= set(vals):
            continue
        a = {n: float(vals[n]) for n in system.parameter_names}
        d = _distance(v, a)
        if best is None or d < best[2]:
            best = (name, a, d)
    return best


# ------------------------------------------------------------------ continuation
class ContinuationStatus(str, Enum):
    """How :func:`continue_from_preset` ended."""

    REACHED = "reached"  #: a converged, admissible gait at the requested parameters
    STOPPED = "stopped"  #: the step fell below its minimum before ``s = 1``
    NO_START = "no_start"  #: no preset, or its gait was not found


@dataclass(frozen=True)
class PresetContinuation:
    """Outcome of :func:`continue_from_preset`.

    Attributes
    ----------
    success, status, message
        Reached ``s = 1`` (:class:`ContinuationStatus`), and how it ended in words.
    preset, distance
        The preset continued from and its relative distance to the target.
    s
        Homotopy parameter of the last solved point (0 at the preset, 1 at the target).
    solution
        The gait at ``p(s)`` (``None`` without a start).
    steps, repostings
        BVP solves tried and event-word changes made.
    """

    success: bool
    status: ContinuationStatus
    message: str
    preset: str | None = None
    distance: float = math.nan
    s: float = 0.0
    solution: GaitSolution | None = field(default=None, repr=False)
    steps: int = 0
    repostings: int = 0


def continue_from_preset(system: HybridSystem, v: dict, gait: str, preset_gait,
                         energy: float | None = None, energy_of=None, ds: float = 0.1,
                         ds_min: float = 1e-3, ds_max: float = 0.25,
                         max_steps: int = 40, deadline: float | None = None
                         ) -> PresetContinuation:
    """Continue the ``gait`` of the nearest preset along a straight path to ``v``.

    :func:`~edubot_opt.continuation.continue_gait` continues in one named model
    parameter; the straight path ``p(s) = (1 - s) p_preset + s p``, ``s`` in
    ``[0, 1]``, changes several at once (``J`` with ``M`` and ``w``), so ``s`` is
    stepped here as the sweeps' neighbour walk does: each step warm-starts the
    BVP from the previous decision vector (natural steps, grown by 1.5 after a
    success, halved after a failure down to ``ds_min``). A step whose solution
    converged but is inadmissible (the event word changed) is re-posed through
    :func:`~edubot_opt.continuation.sequence.reposings`, keeping only an orbit
    near the previous one.

    Parameters
    ----------
    v
        Requested parameter values.
    gait
        ``'dominant'`` or ``'suppressed'``.
    preset_gait
        ``preset_gait(values) -> GaitSolution`` at the preset (``None`` or a
        failed solution: no start).
    energy, energy_of
        Conservative model: the requested energy and ``energy_of(values)``, the
        preset gait's; the energy is interpolated along the path like the
        parameters.
    deadline
        ``time.monotonic()`` value after which no further step is taken (the
        search's time limit); the result then says where it stopped.
    """
    from edubot_opt.continuation.sequence import reposings

    near = nearest_preset(system, v)
    if near is None:
        return PresetContinuation(False, ContinuationStatus.NO_START,
                                  "continuation: no registered preset covers the parameters")
    name, a, dist = near
    where = f"continuation from preset {name} (relative parameter distance {dist:.3g})"
    start = preset_gait(a)
    if start is None or not start.success:
        return PresetContinuation(False, ContinuationStatus.NO_START,
                                  f"{where}: the preset's {gait} gait was not found", name, dist)
    pa = np.asarray(start.params, float)
    pb = system.param_vector(v)
    tr = start.bvp.options
    if energy is not None:
        energy = (float(energy_of(a)), float(energy))
    energy_name = "E" if energy is not None else None
    cache: dict = {}

    def solver_for(events, nodes):
        key = (tuple(events), tuple(nodes))
        if key not in cache:
            cache[key] = GaitSolver(system, events, tr, energy_name, start.solver.options,
                                    nodes=nodes)
        return cache[key]

    s, cur, steps, repostings, why = 0.0, start, 0, 0, ""
    late = False
    while s < 1.0:
        if ds < ds_min or steps >= max_steps:
            break
        if deadline is not None and time.monotonic() > deadline:
            late = True
            break
        s1 = min(1.0, s + ds)
        p1 = (1 - s1) * pa + s1 * pb
        e1 = None if energy is None else (1 - s1) * energy[0] + s1 * energy[1]
        new = cur.solver.solve(p1, cur.w, energy=e1)
        steps += 1
        if not new.success and new.converged:
            adm = new.admissibility
            for rp in reposings(system, p1, new.q0, new.sequence, tr.closing, adm.kind,
                                adm.segment, adm.guard):
                try:
                    cand = rp.solve(system, p1, new.q0, tr, energy_name, e1, solver_for)
                except (ModelError, NoReturnError):
                    continue
                steps += 1
                # a re-posed orbit far from the old one is another gait, not its continuation
                if cand.success and np.linalg.norm(cand.q0 - cur.q0) <= 0.2 * (
                        1 + np.linalg.norm(cur.q0)):
                    new, repostings = cand, repostings + 1
                    break
        if new.success:
            s, cur, ds = s1, new, min(ds * 1.5, ds_max)
        else:
            why = " ".join(new.message.split())
            ds /= 2
    path = f"{steps} BVP solves, {repostings} word change(s)"
    if s >= 1.0:
        return PresetContinuation(True, ContinuationStatus.REACHED,
                                  f"{where}: reached the requested parameters ({path})",
                                  name, dist, 1.0, cur, steps, repostings)
    at = ", ".join(f"{n} = {x:.6g}" for n, x in zip(system.parameter_names,
                                                    (1 - s) * pa + s * pb, strict=True)
                   if abs(a[n] - v[n]) > 0)
    stop = ("the search's time limit" if late else
            f"step below {ds_min:g}" if ds < ds_min else f"{max_steps} solves")
    return PresetContinuation(
        False, ContinuationStatus.STOPPED,
        f"{where}: stopped at s = {s:.4g} ({at}; word {' '.join(cur.sequence)}) after {path}, "
        f"{stop}" + (f"; the next step: {why}" if why else ""), name, dist, s, cur, steps,
        repostings)


# ------------------------------------------------------------------ settling
class SettleStatus(str, Enum):
    """What a simulation from a touchdown state settled to (:func:`settle`)."""

    PERIOD_ONE = "period_one"  #: a fixed point of the mirrored return map
    PERIOD_N = "period_n"  #: a cycle of ``n`` (2 to 4) mirrored returns
    FELL = "fell"  #: no return: rolled over, hit the ground or stopped hopping
    UNSETTLED = "unsettled"  #: none of the above within the returns


@dataclass(frozen=True)
class SettledRun:
    """One settled simulation.

    Attributes
    ----------
    success, status, message
        Settled on a period-one orbit; :class:`SettleStatus`; what happened.
    start, q
        Start and last touchdown chart states ``(hd, th, thd)``.
    period
        Returns per cycle (1 to 4; 0 when fell or unsettled).
    gait
        :func:`gait_of_word` of the last return (``None`` when it fell).
    events
        Event word of the last return.
    """

    success: bool
    status: SettleStatus
    message: str
    start: np.ndarray
    q: np.ndarray
    period: int = 0
    gait: str | None = None
    events: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        """Short class of the outcome, for counts: ``'dominant gait'``, ``'period-2 orbit'``, ..."""
        if self.status is SettleStatus.PERIOD_ONE:
            return f"{self.gait or 'unclassified'} gait"
        if self.status is SettleStatus.PERIOD_N:
            return f"period-{self.period} orbit"
        return "fell" if self.status is SettleStatus.FELL else "not settled"


def settle(P: ReturnMap, q0, returns: int = 40, tol: float = 1e-2) -> SettledRun:
    """Iterate the mirrored return map ``P`` from ``q0`` and classify where it went.

    A run is period ``n`` when its last state is within ``tol (1 + |q|)`` of the
    state ``n`` returns before (the smallest such ``n <= 4``); it stops early
    once that distance is below ``1e-4 (1 + |q|)``. ``tol`` is loose on purpose: a
    gait with multiplier 0.9 has shrunk the distance only 0.9^40 ~ 1.5e-2 times,
    and the BVP started from the settled state does the rest.
    """
    start = np.asarray(q0, float)
    hist = [start]
    r = None
    for n in range(returns):
        r = P.evaluate(hist[-1])
        if not r.success:
            return SettledRun(False, SettleStatus.FELL, f"return {n + 1}: {r.message}", start,
                              hist[-1])
        hist.append(r.q)
        # settled closely onto a cycle of up to 4 returns: no need to go on
        close = 1e-4 * (1 + np.linalg.norm(hist[-1]))
        if any(len(hist) > k and np.linalg.norm(hist[-1] - hist[-1 - k]) <= close
               for k in range(1, 5)):
            break
    q = hist[-1]
    last = P.evaluate(q)
    if not last.success:
        return SettledRun(False, SettleStatus.FELL, f"last return: {last.message}", start, q)
    events = tuple(last.events)
    gait = gait_of_word(P.system, events)
    scale = tol * (1 + np.linalg.norm(q))
    for k in range(1, 5):
        if len(hist) > k and np.linalg.norm(hist[-1] - hist[-1 - k]) <= scale:
            if k == 1:
                return SettledRun(True, SettleStatus.PERIOD_ONE, f"period one after "
                                  f"{len(hist) - 1} returns", start, q, 1, gait, events)
            return SettledRun(False, SettleStatus.PERIOD_N, f"period {k}", start, q, k, gait,
                              events)
    return SettledRun(False, SettleStatus.UNSETTLED, f"not settled after {returns} returns",
                      start, q, 0, gait, events)


@dataclass(frozen=True)
class GridSearch:
    """Outcome of :func:`settle_grid`.

    Attributes
    ----------
    success, status, message
        A gait of the requested kind was solved; ``'found'`` or ``'not_found'``; a
        summary naming the grid and the counts of the outcomes.
    solution
        The gait (``None`` if not found).
    runs
        Every :class:`SettledRun` made (the search stops at the first gait).
    failed
        BVP solutions that were not the requested gait.
    """

    success: bool
    status: str
    message: str
    solution: GaitSolution | None
    runs: tuple[SettledRun, ...]
    failed: tuple[GaitSolution, ...] = ()


def _grid(gait: str, hd, th, thd) -> list[np.ndarray]:
    # the requested gait lands on leg 1 (th > 0) or leg 2 (th < 0) first: that half first
    sign = 1.0 if gait == "dominant" else -1.0
    ths = sorted(th, key=lambda t: (sign * t < 0, abs(t)))
    return [np.array([a, b, c]) for b in ths for c in thd for a in hd]


def settle_grid(system: HybridSystem, v: dict, gait: str, solve, returns: int = 40,
                hd: Sequence[float] = GRID_HD, th: Sequence[float] = GRID_TH,
                thd: Sequence[float] = GRID_THD, deadline: float | None = None) -> GridSearch:
    """Settle from a grid of touchdown states and solve the BVP from the requested kind.

    Parameters
    ----------
    v
        Parameter values.
    gait
        ``'dominant'`` or ``'suppressed'``.
    solve
        ``solve(q) -> GaitSolution`` (the caller's ``solve_gait`` with its options);
        called on each period-one run of the requested kind not already solved.
    returns
        Mirrored returns per run.
    hd, th, thd
        Grid values (the full product is searched, ``th`` of the gait's sign first).
    deadline
        ``time.monotonic()`` value after which no further start state is settled
        (the search's time limit); the message says how many were.
    """
    from edubot_opt.core.errors import GaitError

    P = ReturnMap(system, v, options=SimOptions(rtol=1e-8, atol=1e-10, t_max=5.0))
    runs: list[SettledRun] = []
    failed: list[GaitSolution] = []
    solved: list[np.ndarray] = []
    grid = _grid(gait, hd, th, thd)
    found = None
    late = False
    for q0 in grid:
        if deadline is not None and time.monotonic() > deadline:
            late = True
            break
        run = settle(P, q0, returns)
        runs.append(run)
        if run.status is not SettleStatus.PERIOD_ONE or run.gait != gait:
            continue
        if any(np.linalg.norm(run.q - q) < 1e-2 * (1 + np.linalg.norm(q)) for q in solved):
            continue
        solved.append(run.q)
        try:
            sol = solve(run.q)
        except (ModelError, NoReturnError, GaitError):
            continue
        if sol.success and gait_of_word(system, sol.sequence) == gait:
            found = sol
            break
        failed.append(sol)
    counts = Counter(r.label for r in runs)
    told = ", ".join(f"{c} {'settled on the ' + k if k.endswith('gait') else k}"
                     for k, c in counts.most_common())
    what = (f"settling from a grid of {len(grid)} touchdown states (hd in {list(hd)} m/s, "
            f"th in {list(th)} rad, thd in {list(thd)} rad/s; {returns} mirrored returns each"
            + (f"; stopped at the search's time limit after {len(runs)} of them" if late else "")
            + ")")
    if found is not None:
        msg = (f"{what}: run {len(runs)} settled on the {gait} gait at "
               f"{np.array2string(found.q0, precision=6, separator=', ')} ({told})")
        return GridSearch(True, "found", msg, found, tuple(runs), tuple(failed))
    bvp = (f"; the BVP from {len(solved)} settled {gait} state(s) gave no admissible gait "
           f"({'; '.join(s.message for s in failed[:3])})" if solved else "")
    msg = f"{what}: {told or 'no run made'}{bvp}"
    return GridSearch(False, "not_found", msg, None, tuple(runs), tuple(failed))
