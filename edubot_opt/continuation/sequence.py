"""Re-posing a gait BVP in a new event sequence.

When a schedule stops being admissible (a duration reaching zero, an
unscheduled guard grazing, two events swapping) the gait may go on in another
event word. :func:`reposings` lists the candidate words in order of preference
(the word simulated from the section state, its closed form, two events
swapped, the unscheduled event moved forward) as :class:`Reposing` objects,
and :meth:`Reposing.solve` poses and solves the BVP in one of them. The
continuation (:func:`change_sequence`) and the parameter sweeps
(:mod:`edubot_opt.study.sweep`) both re-pose through them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from edubot_opt.continuation.branch import Branch, BranchPoint, ContinuationOptions, SpecialPoint
from edubot_opt.continuation.locate import secant_locate
from edubot_opt.continuation.step import State, eval_at, make_point
from edubot_opt.core.errors import ModelError, NoReturnError
from edubot_opt.orbit.gaits import GaitGuess, discover, forced_guess
from edubot_opt.orbit.solve import GaitSolution, GaitSolver, segment_margins
from edubot_opt.orbit.transcription import (
    Schedule,
    TranscriptionOptions,
    choose_nodes,
    closing_word,
    guess_from_simulation,
)

__all__ = ["reposed_words", "Reposing", "reposings", "change_sequence"]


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
        its closed form), two events swapped where a duration reached zero, the
        unscheduled event moved forward (or inserted) where a guard grazed.
        ``guess`` is the simulation to build the BVP guess from, if it follows the word.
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
    if kind == "guard" and seg is not None:
        # the unscheduled event now comes first: move it forward, or insert it
        sw = list(old)
        later = [k for k in range(seg + 1, len(old) - 1) if old[k] == guard]
        if later:
            sw.insert(seg + 1, sw.pop(later[0]))
        else:
            sw.insert(seg + 1, guard)
        candidates.append(("reorder", tuple(sw), None))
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

    def guess(self, system, p: np.ndarray, q: np.ndarray) -> dict:
        """BVP guess in this schedule from section state ``q`` (raises ModelError if none)."""
        disc, events = self.discovered, self.schedule.events
        if disc is not None and disc.sequence[: len(events)] == events:
            return guess_from_simulation(self.schedule, disc.simulation)
        return forced_guess(system, self.schedule, p, q)

    def solve(self, system, p: np.ndarray, q: np.ndarray, transcription: TranscriptionOptions,
              energy_name: str | None, energy: float | None,
              solver_for: Callable[[tuple[str, ...], tuple[int, ...]], GaitSolver],
              verify: bool | str = True) -> GaitSolution:
        """Solve the gait in this schedule at ``p``.

        The shooting intervals are chosen from the guess; ``solver_for(events,
        nodes)`` gives the solver (built or from a cache).
        """
        guess = self.guess(system, p, q)
        nodes = choose_nodes(system, self.schedule.modes, guess, p, transcription, energy_name)
        solver = solver_for(self.schedule.events, nodes)
        return solver.solve(p, solver.bvp.pack_guess(guess), energy=energy, verify=verify)


def reposings(system, p: np.ndarray, q: np.ndarray, old: tuple[str, ...], closing: str,
              kind: str = "", segment: int | None = None,
              guard: str | None = None) -> list[Reposing]:
    """Candidate re-posings of an orbit near section state ``q`` at parameters ``p``.

    The word simulated from ``q`` and the :func:`reposed_words` of the failed
    admissibility check ``(kind, segment, guard)``, in that order, without
    ``old``, repeats and words that are no schedule of ``system``.
    """
    try:
        found = discover(system, p, q, mirrored=closing == "symmetry")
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


def change_sequence(branch: Branch, st: State, pt: BranchPoint, w, mu_s, t, ds: float,
                    opt: ContinuationOptions):
    """Locate where ``pt``'s schedule stops being admissible and re-pose beyond it.

    Appends a ``sequence_change`` special point. Returns ``(state, solution,
    mu)`` in the new sequence, or ``None`` when no step fails inadmissibly, the
    point cannot be located, or no new sequence has a periodic orbit.
    """
    system = st.solver.system
    sopt = st.solver.options
    scale = st.corr.scale
    s_fail, sol_fail = _failing_step(st, w, mu_s, t, ds, opt)
    if sol_fail is None:
        return None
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
        return None
    sol_c, mu_c = found
    old = st.solver.bvp.schedule.events
    transcription = st.solver.bvp.options
    energy_name = st.solver.bvp.energy
    info = {"cause": kind, "segment": seg, "guard": guard, "old_sequence": list(old)}

    def solver_for(events, nodes):
        return GaitSolver(system, events, transcription, energy_name, sopt, nodes=nodes)

    tried: list[str] = []
    # step just beyond the located point and let the simulator tell the new sequence
    for frac in (1e-3, 1e-2, 5e-2, 0.2, 0.5):
        s_beyond = (mu_c / scale - mu_s) / t[-1] + frac * ds if t[-1] != 0 else s_fail
        guess_sol, mu_b_s = eval_at(st, w, mu_s, t, s_beyond, relax=True, verify=False)
        if not guess_sol.converged:
            continue
        P = st.corr.P(st.base_P, mu_b_s)
        p = P[: system.np]
        for rp in reposings(system, p, guess_sol.q0, old, transcription.closing, kind, seg,
                            guard):
            try:
                new_sol = rp.solve(system, p, guess_sol.q0, transcription, energy_name,
                                   st.energy, solver_for)
            except ModelError:  # no guess along this word
                continue
            if not new_sol.success:
                tried.append(f"{rp.schedule.word} ({rp.how}): {new_sol.message}")
                continue
            new_st = State(new_sol.solver, st.corr.index, scale, P.copy(), st.energy)
            cp = make_point(sol_c, mu_c, None, replace(opt, measures=False))
            branch.special_points.append(SpecialPoint("sequence_change", mu_c, cp, {
                **info, "new_sequence": list(rp.schedule.events), "found_by": rp.how,
                "continued": True, "message": adm.message}))
            return new_st, new_sol, mu_b_s * scale
    cp = make_point(sol_c, mu_c, None, replace(opt, measures=False))
    branch.special_points.append(SpecialPoint("sequence_change", mu_c, cp, {
        **info, "new_sequence": None, "message": adm.message, "continued": False,
        "tried": sorted(set(tried))}))
    return None
