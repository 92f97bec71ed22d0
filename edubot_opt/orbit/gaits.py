"""From a rough section state to a solved gait: sequence discovery and guesses.

* :func:`discover` simulates one (mirrored) return from a section state and
  reads off the event sequence, optionally after letting a stable gait settle.
* :func:`forced_guess` builds a full BVP guess for *any* given sequence by
  integrating each scheduled mode until its scheduled guard fires, ignoring the
  other guards; it serves sequences the free simulation does not follow
  (unstable gaits, deliberately wrong sequences that admissibility must reject).
* :func:`solve_gait` chains them with a :class:`~edubot_opt.orbit.solve.GaitSolver`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from edubot_opt.core.errors import ModelError, NoReturnError
from edubot_opt.core.validate import check_count, check_number, check_vector
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.orbit.solve import (
    Admissibility,
    AdmissibilityStatus,
    GaitSolution,
    GaitSolver,
    GaitStatus,
    SolveOptions,
)
from edubot_opt.orbit.transcription import (
    GuessTrajectory,
    Schedule,
    TranscriptionOptions,
    choose_nodes,
    closing_word,
    guess_from_simulation,
)
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import (
    SimOptions,
    SimulationResult,
    WorkBoundError,
    bounded_rhs,
    compiled,
)

__all__ = ["GaitGuess", "discover", "forced_guess", "solve_gait"]


@dataclass(frozen=True)
class GaitGuess:
    """A section state, its simulated return and the event sequence it follows."""

    q: np.ndarray
    sequence: tuple[str, ...]
    simulation: SimulationResult


def _pvec(system: HybridSystem, params) -> np.ndarray:
    return system.param_vector(params)


def discover(
    system: HybridSystem,
    params: Sequence[float] | Mapping[str, float],
    q: Sequence[float],
    settle: int = 0,
    mirrored: bool | None = None,
    options: SimOptions | None = None,
) -> GaitGuess:
    """Event sequence of the return from ``q`` (after ``settle`` returns).

    Raises
    ------
    NoReturnError
        If the trajectory does not come back to the section.
    """
    # a guess needs the event sequence and a rough orbit, not 12 digits
    P = ReturnMap(system, _pvec(system, params), mirrored=mirrored,
                  options=options or SimOptions(rtol=1e-9, atol=1e-11, t_max=5.0))
    q = check_vector("discover", "section state q", q, P.dim, P.section.chart_names)
    for _ in range(check_count("discover", "settle", settle)):
        q = P(q)
    r = P.evaluate(q)
    if not r.success:
        raise NoReturnError(f"no return from q = {q.tolist()}: {r.message} (simulation status "
                            f"{r.simulation.status.value})")
    return GaitGuess(q, tuple(r.events), r.simulation)


def forced_guess(
    system: HybridSystem,
    schedule: Schedule,
    params: Sequence[float] | Mapping[str, float],
    q: Sequence[float],
    t_max: float = 5.0,
) -> GuessTrajectory:
    """Guess for ``schedule`` from section state ``q``, forcing the scheduled events.

    Each segment is integrated in its scheduled mode until its scheduled guard
    crosses in its direction; other guards are ignored.
    """
    p = _pvec(system, params)
    z0 = np.asarray(system.function("lift")(np.asarray(q, float), p)).ravel()
    T = np.zeros(schedule.n_segments)
    sols = []
    tr0 = schedule.transitions[0]
    x = np.asarray(system.function("reset", tr0.source, tr0.name)(z0, p)).ravel()
    for j, m in enumerate(schedule.modes):
        tr = schedule.transitions[j + 1]
        c = compiled(system, m)
        c.rhs.set(1, p)
        k = [t.name for t in c.transitions].index(tr.name)
        on_zero = abs(float(np.asarray(system.function("guards", m)(x, p)).ravel()[k])) < 1e-12
        rate0 = float(np.asarray(system.function("guard_rates", m)(x, p)).ravel()[k])
        # a guard on zero at the start moving in its direction fires at once (simultaneous
        # events), unless it is the transition that just fired (a self-loop, like a
        # section of a one-mode system): then it counts as crossed, as in the simulator
        prev = schedule.transitions[j]
        just_fired = (prev.source, prev.name) == (tr.source, tr.name)
        side = 1.0 if tr.direction * rate0 > 0 and just_fired else -1.0

        def ev(t, y, c=c, k=k, d=tr.direction, on_zero=on_zero, side=side):
            g = c.guards(y, p)[k]
            return side * d * max(abs(g), 1e-300) if on_zero and t == 0.0 else g

        ev.terminal, ev.direction = True, tr.direction
        rhs = bounded_rhs(lambda y, c=c: c.rhs(y, None), f"segment {j} ({m}) of {schedule.word}")
        try:
            with np.errstate(all="ignore"):  # bounded_rhs reports a diverging flow once
                sol = solve_ivp(rhs, (0.0, t_max), x, method="DOP853", rtol=1e-10, atol=1e-12,
                                events=ev, dense_output=True)
        except WorkBoundError as exc:
            fast = system.fastest_time_scale(p)
            raise ModelError(f"no guess: {exc}" + (f"; {fast}" if fast else "")) from None
        if sol.status != 1:
            raise ModelError(
                f"segment {j} ({m}) of {schedule.word}: the scheduled guard {tr.name} does not "
                f"fire within {t_max:g} s from the guess"
            )
        T[j] = sol.t_events[0][0]
        sols.append(sol.sol)
        x = np.asarray(system.function("reset", tr.source, tr.name)(sol.y_events[0][0], p)).ravel()
    return GuessTrajectory(z0, T, lambda j, t: sols[j](t))


def _no_gait(system: HybridSystem, p: np.ndarray, seed: np.ndarray, status: GaitStatus,
             message: str, solver: GaitSolver | None, energy: float | None) -> GaitSolution:
    """The failed solution of a seed from which no BVP could be posed or guessed."""
    z0 = np.asarray(system.function("lift")(seed, p)).ravel()
    return GaitSolution(
        success=False, status=status, message=message, system=system, bvp=None, params=p,
        w=np.zeros(0), z0=z0, q0=seed.copy(), durations=np.zeros(0), period=math.nan,
        residual=math.nan, error_estimate=math.nan,
        admissibility=Admissibility(False, f"not checked: {status.value}",
                                    status=AdmissibilityStatus.NOT_CHECKED),
        ipopt_status="not_run", iterations=0, solve_time=0.0, energy=energy, solver=solver)


def solve_gait(
    system: HybridSystem,
    params: Sequence[float] | Mapping[str, float],
    q: Sequence[float],
    *,
    sequence: Sequence[str] | str | None = None,
    energy: float | None = None,
    energy_output: str = "E",
    settle: int = 0,
    transcription: TranscriptionOptions | None = None,
    options: SolveOptions | None = None,
    solver: GaitSolver | None = None,
    solver_cache: dict | None = None,
) -> GaitSolution:
    """Solve the periodic gait near section state ``q``.

    Parameters
    ----------
    system, params
        Model and parameters.
    q
        Chart coordinates of a section state near the gait.
    sequence
        Event word; by default the one the simulation from ``q`` follows.
    energy
        Pose the gait at this energy (conservative models; ``energy_output``
        names the conserved output).
    settle
        Mirrored returns to apply to ``q`` first (helps for stable gaits).
    transcription, options
        Discretisation and solver options. Step control
        (``transcription.segment_tol``) picks the shooting intervals per segment
        from the guess.
    solver
        A :class:`GaitSolver` to reuse (built for the same sequence).
    solver_cache
        A dict in which solvers are kept by ``(events, nodes)`` and looked up
        before a new one is built (sweeps reuse them from point to point; the
        caller keeps the transcription and solver options fixed per cache).

    Returns
    -------
    GaitSolution
        ``success`` is False (with the reason) when IPOPT fails or the orbit is
        inadmissible, and when the seed gives no BVP: status ``NO_RETURN`` (the
        simulation from it does not return, e.g. the model falls, and no
        ``sequence`` was given) or ``NO_GUESS`` (the scheduled events cannot be
        forced from it, or its simulated return poses no period-one word); the
        message names the seed and the simulation's status.

    Raises
    ------
    ModelError
        If a given ``sequence`` is impossible or ``solver`` was built for another.
    """
    p = _pvec(system, params)
    q = check_vector("solve_gait", "section state q", q, len(system.require_section().chart_names),
                     system.require_section().chart_names)
    settle = check_count("solve_gait", "settle", settle)
    if energy is not None:
        energy = check_number("solve_gait", "energy", energy)
    seed = q.copy()
    where = f"seed q = {seed.tolist()} of {system.name}"
    no_return = ""  # why the simulation from the seed does not return, if it does not
    if solver is not None:
        closing = solver.bvp.options.closing
    else:
        default = "symmetry" if system.require_section().symmetry is not None else "periodic"
        transcription = transcription or TranscriptionOptions(closing=default)
        closing = transcription.closing
    found = None
    if settle or sequence is None:
        try:
            found = discover(system, p, q, settle=settle, mirrored=closing == "symmetry")
            q = found.q
        except NoReturnError as exc:
            if sequence is None:
                return _no_gait(system, p, seed, GaitStatus.NO_RETURN, f"{where}: {exc}",
                                solver, energy)
            no_return = str(exc)
    discovered = sequence is None
    if discovered:
        sequence = found.sequence
        try:
            Schedule.from_sequence(system, sequence, closing)
        except ModelError:
            # the simulated return need not close (e.g. it lands on the other leg): try the
            # word ending with the closing event
            sequence = closing_word(system, sequence, closing) or sequence
    try:
        schedule = Schedule.from_sequence(system, sequence, closing)
    except ModelError as exc:
        if not discovered:  # the caller's word: a usage error
            raise
        return _no_gait(system, p, seed, GaitStatus.NO_GUESS,
                        f"{where}: the simulated return {' '.join(found.sequence)} poses no "
                        f"period-one BVP: {exc}", solver, energy)
    if solver is not None and solver.bvp.schedule.events != schedule.events:
        raise ModelError(f"solver was built for {solver.bvp.schedule.word}, not {schedule.word}")
    if found is None:
        try:
            found = discover(system, p, q, mirrored=closing == "symmetry")
        except NoReturnError as exc:
            found, no_return = None, str(exc)
    if found is not None and found.sequence[: len(schedule.events)] == schedule.events:
        guess = guess_from_simulation(schedule, found.simulation)
    else:
        try:
            guess = forced_guess(system, schedule, p, q)
        except ModelError as exc:
            why = f" (the simulation does not return: {no_return})" if no_return else ""
            return _no_gait(system, p, seed, GaitStatus.NO_GUESS,
                            f"{where}: no guess for {schedule.word}{why}: {exc}", solver, energy)
    if solver is None:
        energy_name = energy_output if energy is not None else None
        nodes = choose_nodes(system, schedule.modes, guess, p, transcription, energy_name)
        key = (schedule.events, tuple(nodes))
        if solver_cache is not None and key in solver_cache:
            solver = solver_cache[key]
        else:
            solver = GaitSolver(system, schedule.events, transcription, energy_name, options,
                                nodes=nodes)
            if solver_cache is not None:
                solver_cache[key] = solver
    return solver.solve(p, solver.bvp.pack_guess(guess), energy=energy)
