"""Re-posing a gait BVP in a new event sequence, and the typed end where none continues.

When a schedule stops being admissible (a duration reaching zero, an
unscheduled guard grazing, two events swapping) the gait may go on in another
event word. :func:`reposings` lists the candidate words in order of preference
(the word simulated from the section state, its closed form, two events
swapped, a bounce whose segment shrank to zero removed, the unscheduled event
moved forward, a grazing guard inserted with the events that bring its leg
back) as :class:`Reposing` objects, and :meth:`Reposing.solve` poses and
solves the BVP in one of them. The continuation (:func:`change_sequence`) and
the parameter sweeps (:mod:`edubot_opt.study.sweep`) both re-pose through them.

:func:`change_sequence` tries the words beyond the located point (an orbit
there that meets the branch at the point continues it) and, when none does,
before it (an orbit in a new word there that stays with the branch's is its
partner: the branch folds back in the new word, a nonsmooth fold), evaluates
the simulator's return map beyond, and types the end (:class:`SequenceEnd`)
with that evidence in the special point's ``info``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
import scipy.optimize

from edubot_opt.continuation.branch import Branch, BranchPoint, ContinuationOptions, SpecialPoint
from edubot_opt.continuation.locate import secant_locate
from edubot_opt.continuation.step import State, eval_at, make_point, solution_at
from edubot_opt.core.errors import ModelError, NoReturnError, StateError
from edubot_opt.orbit.gaits import GaitGuess, discover, forced_guess
from edubot_opt.orbit.periodic import word_half_strides
from edubot_opt.orbit.solve import GaitSolution, GaitSolver, segment_margins
from edubot_opt.orbit.transcription import (
    GuessTrajectory,
    Schedule,
    TranscriptionOptions,
    choose_nodes,
    closing_word,
    guess_from_simulation,
)
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

__all__ = ["reposed_words", "Reposing", "reposings", "change_sequence", "SequenceEnd",
           "SequenceChange", "split_guess", "simulator_evidence"]


def _leg(name: str) -> str:
    """The leg an event belongs to: its trailing digits (``LO2`` -> ``2``; ``''`` if none)."""
    m = re.search(r"(\d+)$", name)
    return m.group(1) if m else ""


def _graze_words(old: tuple[str, ...], seg: int, guard: str, names: list[str],
                 limit: int = 12) -> list[tuple[str, ...]]:
    """Words with a grazing ``guard`` inserted after event ``seg`` (not yet validated).

    A grazing guard fires twice in quick succession or takes its leg through a
    short excursion (a bounce ``LO2 TD2``, then ``MC2`` for a leg with energy
    addition): the guard is inserted, followed by up to two events of the same
    leg, the last of them at every later position. Contiguous groups come first.
    """
    leg = _leg(guard)
    same = [n for n in names if _leg(n) == leg] if leg else []
    out: list[tuple[str, ...]] = []
    base = list(old)
    base.insert(seg + 1, guard)
    groups = [(a,) for a in same] + [(a, b) for a in same for b in same]
    for grp in groups:
        head = base[: seg + 2] + list(grp[:-1])
        tail = base[seg + 2:]
        # the last event of the group at every later position, contiguous first
        for k in range(len(tail)):
            w = tuple(head + tail[:k] + [grp[-1]] + tail[k:])
            if w not in out:
                out.append(w)
    return out[: 4 * limit]


def reposed_words(system, old: tuple[str, ...], kind: str, seg: int | None, guard: str | None,
                  closing: str, discovered=None) -> list[tuple[str, tuple[str, ...], object]]:
    """Candidate event words for an orbit whose schedule ``old`` stopped being admissible.

    Parameters
    ----------
    old
        The schedule's word.
    kind, seg, guard
        The failed admissibility check (:class:`~edubot_opt.orbit.solve.Admissibility`).
    closing
        The BVP's closing (``'symmetry'`` or ``'periodic'``).
    discovered
        A :class:`~edubot_opt.orbit.gaits.GaitGuess` simulated beyond the change, or ``None``.

    Returns
    -------
    list
        ``(how, word, guess)``, in order of preference: the simulated word (and
        its closed form); where a duration reached zero, the two events swapped
        (of the same or different legs) and, where the two events bounding the
        segment belong to one leg (a bounce shrinking to zero), the pair (and
        the event that closes the leg's excursion) removed; where a guard
        grazed, the unscheduled event moved forward, and the grazing guard
        inserted with the events that bring its leg back (``LO2 TD2 MC2``).
        ``guess`` is the simulation to build the BVP guess from, if it follows
        the word. Words that are no schedule of ``system`` are dropped later
        (:func:`reposings`).
    """
    candidates: list[tuple[str, tuple[str, ...], object]] = []
    if discovered is not None:
        candidates.append(("simulation", tuple(discovered.sequence), discovered))
        closed = closing_word(system, discovered.sequence, closing)
        if closed is not None and closed != discovered.sequence:
            candidates.append(("simulation, closed", tuple(closed), None))
    if kind == "duration" and seg is not None and 0 < seg + 1 < len(old) - 1:
        sw = list(old)
        sw[seg], sw[seg + 1] = sw[seg + 1], sw[seg]
        candidates.append(("swap", tuple(sw), None))
        closed = closing_word(system, tuple(sw), closing)
        if closed is not None and closed != tuple(sw):
            candidates.append(("swap, closed", tuple(closed), None))
    if kind == "duration" and seg is not None and 0 < seg < len(old) - 2 and (
            _leg(old[seg]) and _leg(old[seg]) == _leg(old[seg + 1])):
        # segment seg lies between two events of one leg: the excursion shrank to zero
        removed = old[:seg] + old[seg + 2:]
        candidates.append(("removal", removed, None))
        nxt = [k for k in range(seg + 2, len(old) - 1) if _leg(old[k]) == _leg(old[seg])]
        if nxt:
            k = nxt[0]
            candidates.append(("removal", old[:seg] + old[seg + 2:k] + old[k + 1:], None))
    if kind in ("guard", "early_event") and seg is not None and guard is not None:
        # the unscheduled event now comes first: move it forward, or insert it
        sw = list(old)
        later = [k for k in range(seg + 1, len(old) - 1) if old[k] == guard]
        if later:
            sw.insert(seg + 1, sw.pop(later[0]))
        else:
            sw.insert(seg + 1, guard)
        candidates.append(("reorder", tuple(sw), None))
        names = sorted({e for e in old} | {t.name for m in system.modes
                                           for t in system.transitions_from(m)})
        for w in _graze_words(tuple(old), seg, guard, names):
            candidates.append(("graze", w, None))
    return candidates


@dataclass(frozen=True)
class Reposing:
    """One candidate re-posing: how it was found, its word and schedule.

    ``discovered`` is the simulation the BVP guess is built from when it
    follows the schedule (else the guess is forced along the word).
    """

    how: str
    word: tuple[str, ...]
    schedule: Schedule
    discovered: GaitGuess | None = None

    def guess(self, system, p: np.ndarray, q: np.ndarray, near: GaitSolution | None = None):
        """BVP guess in this schedule from section state ``q`` (raises ModelError if none).

        With ``near`` (an orbit in the old word whose word is a subsequence of
        this one), the guess is that orbit split at the inserted events
        (:func:`split_guess`): the way to a new-word orbit that has not
        separated from the old one yet (a grazing).
        """
        disc, events = self.discovered, self.schedule.events
        if near is not None:
            return split_guess(system, self.schedule, near)
        if disc is not None and disc.sequence[: len(events)] == events:
            return guess_from_simulation(self.schedule, disc.simulation)
        return forced_guess(system, self.schedule, p, q)

    def solve(self, system, p: np.ndarray, q: np.ndarray, transcription: TranscriptionOptions,
              energy_name: str | None, energy: float | None,
              solver_for: Callable[[tuple[str, ...], tuple[int, ...]], GaitSolver],
              verify: bool | str = True, near: GaitSolution | None = None) -> GaitSolution:
        """Solve the gait in this schedule at ``p``.

        The shooting intervals are chosen from the guess; ``solver_for(events,
        nodes)`` gives the solver (built or from a cache); ``near`` as in :meth:`guess`.
        """
        guess = self.guess(system, p, q, near)
        nodes = choose_nodes(system, self.schedule.modes, guess, p, transcription, energy_name)
        solver = solver_for(self.schedule.events, nodes)
        return solver.solve(p, solver.bvp.pack_guess(guess), energy=energy, verify=verify)


def _inserted(old: tuple[str, ...], new: tuple[str, ...]) -> list[int] | None:
    """Indices of ``new`` not matched by ``old`` as a subsequence (latest match for each old
    event, so that inserted events come as early as possible); ``None`` if ``old`` is none."""
    match = [False] * len(new)
    j = len(new) - 1
    for e in reversed(old):
        while j >= 0 and new[j] != e:
            j -= 1
        if j < 0:
            return None
        match[j] = True
        j -= 1
    return [k for k, m in enumerate(match) if not m]


def split_guess(system, schedule: Schedule, near: GaitSolution):
    """Guess in ``schedule`` from the old-word orbit ``near``, split at the inserted events.

    The old events keep their times on ``near``'s orbit (``near.solver`` must
    be set); an inserted event that follows an old one is put where its guard
    comes closest to firing before the next old event (the grazing instant),
    one that follows an inserted event where its guard first crosses in its
    direction (else closest to it).
    """
    old, new = tuple(near.sequence), tuple(schedule.events)
    ins = _inserted(old, new)
    if ins is None or not ins:
        raise ModelError(f"{' '.join(new)} does not contain {' '.join(old)}")
    p = near.params
    # the old orbit on a dense grid, segment by segment (not re-simulated: beyond a grazing
    # the simulator would follow the new word)
    t_old, tl, xl, t_start = [0.0], [], [], 0.0
    for j in range(near.bvp.schedule.n_segments):
        xs_j, _, _ = segment_margins(system, near.bvp, near.w, p, j, near.solver.options)
        Tj = float(near.durations[j])
        tl.append(t_start + np.linspace(0.0, Tj, len(xs_j)))
        xl.append(xs_j)
        t_start += Tj
        t_old.append(t_start)
    ts, xs = np.concatenate(tl), np.vstack(xl)
    times, k_old = [], 0
    for k, name in enumerate(new):
        if k not in ins:
            times.append(t_old[k_old])
            k_old += 1
            continue
        t_prev = times[-1]
        t_next = t_old[k_old] if k_old < len(t_old) else ts[-1]
        src = schedule.transitions[k].source
        trs = system.transitions_from(src)
        idx = [t.name for t in trs].index(name)
        d = trs[idx].direction
        inside = (ts >= t_prev) & (ts <= t_next)
        if not np.any(inside):
            times.append(t_prev)
            continue
        tw = ts[inside]
        g = d * np.asarray(system.function("guards", src).map(int(np.sum(inside)))(
            xs[inside].T, p))[idx]
        cross = np.nonzero((g[:-1] <= 0) & (g[1:] > 0))[0]
        if k - 1 in ins and len(cross):
            times.append(float(tw[cross[0] + 1]))
        else:
            times.append(float(tw[int(np.argmax(g))]))
    times = np.maximum.accumulate(np.array(times))
    T = np.diff(times)
    t0 = times[0]

    def state(j: int, t: float) -> np.ndarray:
        tt = t0 + float(np.sum(T[:j])) + t
        return np.array([np.interp(tt, ts, xs[:, i]) for i in range(xs.shape[1])])

    return GuessTrajectory(near.z0.copy(), T, state)


def _half_strides(system, old: tuple[str, ...]) -> int:
    """Section crossings of the word ``old`` after its first event (1 if it has none)."""
    try:
        return max(1, word_half_strides(system, old))
    except ModelError:
        return 1


def _discover(system, p: np.ndarray, q: np.ndarray, closing: str, n: int) -> GaitGuess:
    """The simulated word of ``n`` half-strides from ``q`` (the orbit's whole period).

    A period-``n`` orbit (``n`` section crossings, closing with ``S`` or
    periodically) is re-posed over the word of its ``n`` returns; one return
    would give a one-half-stride word that is no re-posing of it.
    """
    if n == 1:
        return discover(system, p, q, mirrored=closing == "symmetry")
    rm = ReturnMap(system, p, mirrored=closing == "symmetry",
                   options=SimOptions(rtol=1e-9, atol=1e-11, t_max=5.0 * n))
    q = np.asarray(q, float)
    r = rm.evaluate(q, crossings=n)
    if not r.success:
        raise NoReturnError(f"no {n} returns from q = {q.tolist()}: {r.message}")
    return GaitGuess(q, tuple(r.events), r.simulation)


def reposings(system, p: np.ndarray, q: np.ndarray, old: tuple[str, ...], closing: str,
              kind: str = "", segment: int | None = None,
              guard: str | None = None) -> list[Reposing]:
    """Candidate re-posings of an orbit near section state ``q`` at parameters ``p``.

    The word simulated from ``q`` (over as many half-strides as ``old`` has: a
    period-``n`` orbit is re-posed over ``n`` returns) and the
    :func:`reposed_words` of the failed admissibility check ``(kind, segment,
    guard)``, in that order, without ``old``, repeats and words that are no
    schedule of ``system``.
    """
    try:
        found = _discover(system, p, q, closing, _half_strides(system, old))
    except NoReturnError:
        found = None
    out: list[Reposing] = []
    seen = {tuple(old)}
    for how, word, disc in reposed_words(system, tuple(old), kind, segment, guard, closing,
                                         found):
        if word in seen:
            continue
        seen.add(word)
        try:
            schedule = Schedule.from_sequence(system, word, closing)
        except ModelError:
            continue
        out.append(Reposing(how, word, schedule, disc))
    return out


def _failing_step(st: State, w, mu_s, t, ds: float, opt: ContinuationOptions):
    """A step length at which the corrector converges to an inadmissible orbit."""
    s = ds
    while s >= opt.ds_min:
        sol, _ = eval_at(st, w, mu_s, t, s, relax=True, verify=True)
        if sol.converged and not sol.success:
            return s, sol
        # unconverged, or admissible with relaxed durations (the failure was the bound)
        s *= 0.5
    return None, None


def _admissibility_test(st: State, kind: str, seg: int | None, guard: str | None):
    """A function of a solution whose sign change is where check ``kind`` starts failing."""
    system, sopt = st.solver.system, st.solver.options

    def test(sol: GaitSolution) -> float:
        if kind == "duration":
            return float(sol.durations[seg]) - sopt.min_duration
        if kind in ("guard", "early_event", "domain") and seg is not None:
            _, margins, dmin = segment_margins(system, sol.bvp, sol.w, sol.params, seg, sopt)
            if kind == "domain":
                return dmin
            return -margins[guard]
        return 1.0 if sol.success else -1.0

    return test


class SequenceEnd(str, Enum):
    """What happens at a located sequence change (:attr:`SequenceChange.status`)."""

    CONTINUED = "continued"  #: an orbit in a new word continues the branch beyond the point
    #: no orbit beyond; a new-word orbit meets the branch from the same side (a grazing
    #: bifurcation where the branch turns back in the new word), the simulator has no fixed
    #: point beyond
    NONSMOOTH_FOLD = "nonsmooth_fold"
    #: no orbit beyond, and the simulator's return map beyond follows another word than the
    #: branch and has no fixed point near it: the return map jumps at the point
    RETURN_MAP_DISCONTINUITY = "return_map_discontinuity"
    NO_ORBIT_BEYOND = "no_orbit_beyond"  #: no orbit beyond and no partner (evidence recorded)
    NOT_LOCATED = "not_located"  #: no step fails inadmissibly, or the point cannot be located

    def __str__(self) -> str:
        return self.value


@dataclass
class SequenceChange:
    """Outcome of :func:`change_sequence`.

    ``state, solution, mu``: the new sequence's state and first solution beyond
    the point (``continued``); ``partner``: a new-word orbit on the branch's
    side of the point that meets it there (``nonsmooth_fold``), to be continued
    away from it; ``info`` is the evidence also stored in the special point.
    """

    status: SequenceEnd
    message: str
    state: State | None = None
    solution: GaitSolution | None = None
    mu: float = math.nan
    partner: GaitSolution | None = None
    partner_mu: float = math.nan
    info: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """The branch goes on in a new word."""
        return self.status is SequenceEnd.CONTINUED


#: simulator settings of the return-map evidence: the BVP's accuracy (~1e-12), and steps short
#: enough not to step over a guard that dips just past zero (DOP853 takes steps of the whole
#: flight phase otherwise, which is exactly quadratic); 2e-4 s resolves dips of 1e-7 m
_SIM_EVIDENCE = SimOptions(rtol=1e-12, atol=1e-14, t_max=5.0, max_step=2e-4)
#: distance beyond the point (relative to the parameter's scale) of the simulator evidence
SIM_BEYOND = 1e-3
#: a fixed point of the simulator's map is one to this residual (its accuracy x 100)
FIXED_POINT_TOL = 1e-8
#: a new-word orbit before the point is the branch's partner if its section state is this
#: close to the branch's orbit there (the two separate like the square root of the distance
#: to the grazing; coexisting orbits of another branch are further)
PARTNER_TOL = 1e-2
#: a new-word orbit beyond continues the branch if, corrected back to the located point, its
#: touchdown state is this close to the branch's: the locating tolerance in the parameter
#: moves the orbit by |dz/dmu| locate_tol (~1e-12 here), and at a grazing the new segment's
#: length, ~sqrt(locate_tol |d margin / dmu|) ~ 1e-7, moves it by about as much
CROSSING_TOL = 1e-6


def simulator_evidence(system, p: np.ndarray, q: np.ndarray, old: tuple[str, ...],
                       mirrored: bool, q_old: np.ndarray | None = None,
                       crossings: int | None = None) -> dict:
    """The simulator's return map at parameters ``p`` near ``q``: a fixed point or not.

    Root-solves ``S P(q) - q = 0`` from ``q`` (``scipy.optimize.root``, hybr)
    and records the residual reached (``residual``), the root, the words at
    ``q`` and at the root and the residual at ``q`` itself. ``q_old`` is the
    old word's (inadmissible) orbit at ``p``: a root in the old word at it is
    that orbit with the offending guard crossing stepped over, not a fixed
    point of the hybrid map (``spurious``). ``crossings``: section crossings of
    one return, default the half-strides of ``old`` (the ``n``-fold map of a
    period-``n`` orbit, mirrored once at its end when ``mirrored``).
    """
    n = _half_strides(system, tuple(old)) if crossings is None else int(crossings)
    opts = _SIM_EVIDENCE if n == 1 else replace(_SIM_EVIDENCE, t_max=_SIM_EVIDENCE.t_max * n)
    rm = ReturnMap(system, p, mirrored=mirrored, options=opts)
    out: dict = {"old_word": list(old), "crossings": n}
    try:
        r0 = rm.evaluate(q, crossings=n)
        out["word_at_start"] = list(r0.events) if r0.success else None
        out["residual_at_start"] = (float(np.max(np.abs(r0.q - q))) if r0.success
                                    else math.inf)
    except (NoReturnError, ArithmeticError, ValueError) as exc:
        out.update(word_at_start=None, residual_at_start=math.inf, residual=math.inf,
                   fixed_point=False, error=str(exc))
        return out

    def F(x):
        try:
            r = rm.evaluate(x, crossings=n)
        except StateError:  # a trial point past a terminal condition (rolled over)
            return np.full(len(x), 1e3)
        return (r.q - x) if r.success else np.full(len(x), 1e3)

    try:
        root = scipy.optimize.root(F, np.asarray(q, float), method="hybr",
                                   options={"xtol": 1e-12})
        res = float(np.max(np.abs(F(root.x))))
        rr = rm.evaluate(root.x, crossings=n)
        word = list(rr.events) if rr.success else None
        spurious = bool(q_old is not None and word == list(old)
                        and np.max(np.abs(root.x - q_old)) <= CROSSING_TOL)
        dist = float(np.max(np.abs(root.x - q)))
        # a fixed point far from the branch belongs to another branch
        out.update(residual=res, root=[float(v) for v in root.x], word_at_root=word,
                   spurious=spurious, distance=dist,
                   fixed_point=bool(res <= FIXED_POINT_TOL and not spurious
                                    and dist <= PARTNER_TOL))
    except (NoReturnError, ArithmeticError, ValueError) as exc:
        out.update(residual=math.inf, fixed_point=False, error=str(exc))
    return out


def _root_words(sim: dict) -> str:
    """The simulator's root in words: its residual, or its distance when it is far."""
    res, dist = sim.get("residual", math.inf), sim.get("distance", math.nan)
    if res <= FIXED_POINT_TOL and dist > PARTNER_TOL:
        return (f"its root-solve reaches a fixed point {dist:.2g} away, in "
                f"{' '.join(sim.get('word_at_root') or [])}: another branch")
    return f"its root-solve stops at residual {res:.2g}"


def crossing_gap(new_st: State, new_sol: GaitSolution, sol_c: GaitSolution,
                 mu_c: float) -> float:
    """Distance between the branch's orbit at the located point and the new word's there.

    The new word's first section state against the nearest event state of the
    branch's orbit (its start or a segment end, or their mirror images with the
    symmetry closing), in the max norm.

    The new word's orbit ``new_sol`` (just beyond) is corrected back to ``mu_c``
    with the durations free of their bounds (the segment that appears may have
    a slightly negative length at the point itself); a continuation of the
    branch meets its orbit there (``inf`` when the correction fails).
    """
    corr = new_st.corr
    pin = np.append(np.zeros(len(new_sol.w)), 1.0)
    w, mu, g, stats = corr.correct(new_st.base_P, new_sol.w, mu_c / corr.scale, pin,
                                   relax_durations=True)
    sol = solution_at(new_st, w, mu, g, stats, None, verify=False)
    if not sol.converged:
        return math.inf
    # the new word may start at another event of the same orbit (a swap of the first two
    # events moves the start min_duration along the flow): compare with every event state
    bvp = sol_c.bvp
    ends = np.asarray(bvp.ends(sol_c.w, bvp.nlp_params(sol_c.params, 0.0 if bvp.energy
                                                        else None))).T
    states = np.vstack([sol_c.z0[None, :], ends])
    if bvp.options.closing == "symmetry":
        # and with their mirror images: a half-stride orbit and its image are one gait
        # (two touchdowns at once land it on either leg first)
        sym = sol_c.system.function("symmetry")
        states = np.vstack([states] + [np.asarray(sym(x, sol_c.params)).ravel()[None, :]
                                       for x in states])
    gap = float(np.min(np.max(np.abs(states - sol.z0[None, :]), axis=1)))
    return max(gap, abs(mu * corr.scale - mu_c) / max(1.0, abs(mu_c)))


def change_sequence(branch: Branch, st: State, pt: BranchPoint, w, mu_s, t, ds: float,
                    opt: ContinuationOptions) -> SequenceChange:
    """Locate where ``pt``'s schedule stops being admissible and re-pose beyond it.

    Appends a ``sequence_change`` special point whose ``info`` holds the
    evidence: the words tried beyond and before the point with their BVP
    outcome (``tried_beyond``, ``tried_before``), the simulator's return map
    beyond (``simulator_beyond``), the end type (``end``). Beyond the point the
    candidate words are solved from the simulation there and from the branch's
    orbit split at the inserted events; before it (on the branch's side) the
    same words are solved once more: an orbit in a new word there that stays
    close to the branch's is its partner, the other half of a nonsmooth fold.

    Returns
    -------
    SequenceChange
        ``continued`` with the new sequence's state, solution and parameter, or
        the typed end with its evidence.
    """
    system = st.solver.system
    sopt = st.solver.options
    scale = st.corr.scale
    s_fail, sol_fail = _failing_step(st, w, mu_s, t, ds, opt)
    if sol_fail is None:
        return SequenceChange(SequenceEnd.NOT_LOCATED, "no step fails inadmissibly")
    adm = sol_fail.admissibility
    kind, seg, guard = adm.kind, adm.segment, adm.guard
    test = _admissibility_test(st, kind, seg, guard)

    def f(s):
        sol, mu_new = eval_at(st, w, mu_s, t, s, relax=True, verify=False)
        if not sol.converged:
            return math.nan, None
        return test(sol), (sol, mu_new * scale)

    found = secant_locate(f, 0.0, test(pt.solution), s_fail, test(sol_fail), lambda pl: pl[1],
                          opt.locate_tol)
    if found is None:
        return SequenceChange(SequenceEnd.NOT_LOCATED, "the sequence change cannot be located")
    sol_c, mu_c = found
    old = st.solver.bvp.schedule.events
    transcription = st.solver.bvp.options
    energy_name = st.solver.bvp.energy
    mirrored = transcription.closing == "symmetry"
    info = {"cause": kind, "segment": seg, "guard": guard, "old_sequence": list(old)}
    solvers: dict = {}

    def solver_for(events, nodes):
        key = (tuple(events), tuple(nodes))
        if key not in solvers:
            solvers[key] = GaitSolver(system, events, transcription, energy_name, sopt,
                                      nodes=nodes)
        return solvers[key]

    def attempt(rp, p, q, near, how, record):
        try:
            sol = rp.solve(system, p, q, transcription, energy_name, st.energy, solver_for,
                           near=near)
        except (ModelError, ArithmeticError) as exc:  # no guess along this word
            record.append({"word": list(rp.word), "how": how, "success": False,
                           "param": float(p[st.corr.index]) if st.corr.index < len(p)
                           else math.nan, "message": str(exc)})
            return None
        record.append({"word": list(rp.word), "how": how, "param": float(p[st.corr.index])
                       if st.corr.index < len(p) else math.nan, "success": bool(sol.success),
                       "message": sol.message,
                       "section": [float(v) for v in sol.q0] if sol.converged else None})
        return sol if sol.success else None

    sgn = math.copysign(1.0, t[-1]) if t[-1] != 0 else 1.0  # forward along the branch in mu

    def pinned(dmu_s: float, relax: bool = True):
        """The old word's orbit at ``mu_c + sgn dmu_s`` (scaled), from the located one."""
        pin = np.append(np.zeros(len(sol_c.w)), 1.0)
        mu_target = mu_c / scale + sgn * dmu_s
        w_p, mu_p, g, stats = st.corr.correct(st.base_P, sol_c.w, mu_target, pin,
                                              relax_durations=relax)
        return solution_at(st, w_p, mu_p, g, stats, None, verify=False), mu_p

    tried_beyond: list[dict] = []
    simulated_beyond: list[dict] = []  # words the simulator follows beyond (not the old one)
    cp = make_point(sol_c, mu_c, None, replace(opt, measures=False))
    beyond_q = sol_c.q0
    mu_beyond = mu_c
    # step just beyond the located point and let the simulator tell the new sequence
    for frac in (1e-3, 1e-2, 5e-2, 0.2, 0.5):
        guess_sol, mu_b_s = pinned(frac * ds)
        if not guess_sol.converged:
            continue
        P = st.corr.P(st.base_P, mu_b_s)
        p = P[: system.np]
        if mu_beyond == mu_c:
            beyond_q, mu_beyond = guess_sol.q0, mu_b_s * scale
        for rp in reposings(system, p, guess_sol.q0, old, transcription.closing, kind, seg,
                            guard):
            if rp.how == "simulation":
                simulated_beyond.append({"param": mu_b_s * scale, "word": list(rp.word)})
            near = guess_sol if rp.how in ("graze",) else None
            new_sol = attempt(rp, p, guess_sol.q0, near, f"{rp.how}, beyond",
                              tried_beyond)
            if new_sol is None:
                continue
            new_st = State(new_sol.solver, st.corr.index, scale, P.copy(), st.energy)
            gap = crossing_gap(new_st, new_sol, sol_c, mu_c)
            tried_beyond[-1]["crossing_gap"] = gap
            if not gap <= CROSSING_TOL:
                # an orbit of another branch, not the continuation of this one
                tried_beyond[-1]["success"] = False
                tried_beyond[-1]["message"] = (f"an orbit {gap:.3g} away from the branch at the "
                                               f"point (another branch: a jump)")
                continue
            info["crossing_gap"] = gap
            info.update(new_sequence=list(rp.schedule.events), found_by=rp.how,
                        continued=True, end=SequenceEnd.CONTINUED.value,
                        message=adm.message, tried_beyond=tried_beyond)
            branch.special_points.append(SpecialPoint("sequence_change", mu_c, cp, info))
            return SequenceChange(SequenceEnd.CONTINUED, f"continued in {rp.schedule.word}",
                                  new_st, new_sol, mu_b_s * scale, info=info)
    # nothing beyond: the same words before the point, from the branch's orbit there
    tried_before: list[dict] = []
    partner, partner_mu = None, math.nan
    before_sol, mu_a_s = pinned(-1e-2 * ds, relax=False)
    if before_sol.converged:
        P = st.corr.P(st.base_P, mu_a_s)
        p = P[: system.np]
        for rp in reposings(system, p, before_sol.q0, old, transcription.closing, kind, seg,
                            guard):
            if rp.how == "simulation":
                continue  # the simulation before the point follows the old word
            near = before_sol if rp.how in ("graze",) else None
            new_sol = attempt(rp, p, before_sol.q0, near, f"{rp.how}, before", tried_before)
            if new_sol is None:
                continue
            dist = float(np.max(np.abs(new_sol.q0 - before_sol.q0)))
            tried_before[-1]["distance"] = dist
            if dist <= PARTNER_TOL:
                partner, partner_mu = new_sol, mu_a_s * scale
                break
    # the simulator's map a little further beyond, from the old word's orbit there
    sim_sol, mu_sim_s = pinned(SIM_BEYOND)
    if not sim_sol.converged:
        sim_q = q_old = beyond_q
        mu_sim_s = mu_beyond / scale
    else:
        sim_q = q_old = sim_sol.q0
    sim = simulator_evidence(system, st.corr.P(st.base_P, mu_sim_s)[: system.np], sim_q,
                             tuple(old), mirrored, q_old)
    sim["param"] = mu_sim_s * scale
    if before_sol.converged:
        # the same map on the branch's side, at the branch's orbit: the size of a jump
        n = _half_strides(system, tuple(old))
        rm = ReturnMap(system, st.corr.P(st.base_P, mu_a_s)[: system.np], mirrored=mirrored,
                       options=_SIM_EVIDENCE if n == 1 else
                       replace(_SIM_EVIDENCE, t_max=_SIM_EVIDENCE.t_max * n))
        r = rm.evaluate(before_sol.q0, crossings=n)
        sim["residual_before"] = (float(np.max(np.abs(r.q - before_sol.q0))) if r.success
                                  else math.inf)
        sim["param_before"] = mu_a_s * scale
    if partner is not None and not sim.get("fixed_point", False):
        status = SequenceEnd.NONSMOOTH_FOLD
        why = (f"a fold of the branch into {' '.join(partner.sequence)}, found on the same side "
               f"at {partner_mu:.10g}")
    elif sim.get("fixed_point", False):
        status = SequenceEnd.NO_ORBIT_BEYOND
        why = (f"the simulator has a fixed point beyond (residual {sim['residual']:.2g}, word "
               f"{' '.join(sim.get('word_at_root') or [])}) but no word tried poses it")
    elif sim.get("word_at_start") not in (None, list(old)) or simulated_beyond:
        status = SequenceEnd.RETURN_MAP_DISCONTINUITY
        other = (sim["word_at_start"] if sim.get("word_at_start") not in (None, list(old))
                 else simulated_beyond[0]["word"])
        why = (f"the simulator beyond follows {' '.join(other)} and has no fixed point near "
               f"the branch ({_root_words(sim)})")
    else:
        status = SequenceEnd.NO_ORBIT_BEYOND
        why = (f"no new word has an orbit on either side and the simulator has no fixed point "
               f"beyond ({_root_words(sim)}"
               + ("; its root in the old word is the old word's inadmissible orbit, the guard "
                  "crossing stepped over" if sim.get("spurious") else "") + ")")
    info.update(new_sequence=None, message=adm.message, continued=False, end=status.value,
                tried_beyond=tried_beyond, tried_before=tried_before, simulator_beyond=sim,
                simulated_beyond=simulated_beyond,
                tried=sorted({f"{' '.join(r['word'])} ({r['how']}): {r['message']}"
                              for r in tried_beyond + tried_before if not r["success"]}))
    if partner is not None:
        info["partner_sequence"] = list(partner.sequence)
        info["partner_param"] = partner_mu
    branch.special_points.append(SpecialPoint("sequence_change", mu_c, cp, info))
    return SequenceChange(status, why, partner=partner, partner_mu=partner_mu, info=info)
