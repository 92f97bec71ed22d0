"""Period-n gaits: orbits that repeat after ``n`` half-strides (section crossings).

A period-one gait of a mirrored model is a fixed point of ``q -> S P(q)``. A
settled simulation may instead repeat only after ``n`` half-strides. With
touchdown states ``z_k`` (physical frame, pre-event) the orbit closes

* **with the mirror**, ``z_{k+n} = S^n z_k``: for odd ``n`` the BVP over the
  ``n``-half-stride word closes with the symmetry, ``S x_end = z0``; for even
  ``n`` (``S^n = I``) it closes periodically;
* **without the mirror**, ``z_{k+n} = z_k``: periodic closing.

The modes must repeat as well (the mirror maps them by its mode map), which for
EduBot forbids a plain repetition after an odd number of flights (the springs
have swapped sides). Either way the BVP is the ordinary
:class:`~edubot_opt.orbit.transcription.ShootingBVP` over a longer word, so
:class:`~edubot_opt.orbit.solve.GaitSolution`, its Floquet multipliers (of the
whole ``n``-half-stride map) and continuation apply unchanged.

* :func:`settled_period` (pure) finds the period of a sequence of states;
* :func:`detect_period` simulates from a section state and finds the period
  ``n``, the closing and the observed ``n``-half-stride word;
* :func:`solve_period_n` poses and solves the ``n``-half-stride BVP.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from edubot_opt.core.errors import ModelError
from edubot_opt.core.options import check_range
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.orbit.gaits import forced_guess
from edubot_opt.orbit.solve import GaitSolution, GaitSolver, SolveOptions
from edubot_opt.orbit.transcription import (
    Schedule,
    TranscriptionOptions,
    choose_nodes,
    closing_word,
    guess_from_simulation,
)
from edubot_opt.sim.simulate import SimOptions, SimStatus, SimulationResult, simulate

__all__ = [
    "settled_period", "period_closing", "word_half_strides", "PeriodStatus", "PeriodDetection",
    "detect_period", "solve_period_n",
]


def settled_period(states: np.ndarray, tol: float, window: int = 5,
                   max_period: int = 4) -> int | None:
    """Smallest period ``p`` of the last ``window`` rows of ``states`` to ``tol`` (or None).

    ``p`` is the smallest ``p <= max_period`` with ``|z_k - z_{k-p}| <= tol``
    (Euclidean) for each of the last ``window`` rows ``z_k``.
    """
    z = np.asarray(states, float)
    for p in range(1, max_period + 1):
        if len(z) < window + p:
            return None
        d = np.linalg.norm(z[-window:] - z[-window - p:len(z) - p], axis=1)
        if np.all(np.isfinite(d)) and float(np.max(d)) <= tol:
            return p
    return None


def period_closing(system: HybridSystem, half_strides: int) -> str:
    """Closing of an ``n``-half-stride BVP closing with ``S^n``.

    ``'symmetry'`` for odd ``n`` on a model with a section symmetry, else
    ``'periodic'`` (``S^n = I`` for even ``n``, or no symmetry).
    """
    check_range("period_closing", "half_strides", half_strides, 1, 10_000, integer=True)
    sym = system.require_section().symmetry
    return "symmetry" if sym is not None and half_strides % 2 else "periodic"


def word_half_strides(system: HybridSystem, sequence: Sequence[str] | str) -> int:
    """Section crossings of an event word after its first event (its half-strides).

    Section events are the section's transitions from the mode they fire in
    (a touchdown from flight for EduBot; a touchdown during stance is none).
    The word must be possible from the section's pre-mode.
    """
    events = tuple(sequence.split()) if isinstance(sequence, str) else tuple(sequence)
    sec = system.require_section()
    mode, n = sec.pre_mode, 0
    for k, name in enumerate(events):
        try:
            tr = system.transition(mode, name)
        except ModelError as exc:
            raise ModelError(f"event {k} ({name}) of sequence {' '.join(events)} is "
                             f"impossible: {exc}") from None
        if k > 0 and (tr.source, tr.name) in sec.transitions:
            n += 1
        mode = tr.target
    return n


class PeriodStatus(str, Enum):
    """Outcome of :func:`detect_period`."""

    SETTLED = "settled"  #: the touchdowns repeat after ``half_strides`` to ``tol``
    NOT_SETTLED = "not_settled"  #: no period up to ``max_period`` within ``tol``
    STOPPED = "stopped"  #: the simulation ended before the requested touchdowns


@dataclass(frozen=True)
class PeriodDetection:
    """The orbit a simulation settles onto (:func:`detect_period`).

    Attributes
    ----------
    success, message
        Whether the touchdowns repeat; what was found, in words.
    half_strides
        The period ``n`` in half-strides (``None`` unless settled).
    closing
        ``'symmetry'`` (``z_{k+n} = S z_k``, odd ``n``) or ``'periodic'``
        (``z_{k+n} = z_k``); ``None`` unless settled.
    mirrored
        Whether the repetition needs the mirror (``closing == 'symmetry'``).
    distance
        Largest distance (chart coordinates) between the last ``window``
        touchdowns and their images ``n`` half-strides earlier.
    q
        Chart coordinates of the orbit's start: of the touchdowns of the last
        observed period (each mirrored into the section's pre-mode if it lies
        in the mirror mode: the mirror image is an orbit as well), the one with
        the largest first chart coordinate, so the start does not depend on
        how many touchdowns were simulated.
    sequence
        The event word of ``n`` half-strides from ``q`` (empty unless settled).
    touchdowns
        Chart coordinates of every simulated touchdown (physical frame, rows),
        the start included.
    simulation
        The settling simulation.
    """

    success: bool
    message: str
    half_strides: int | None
    closing: str | None
    distance: float
    q: np.ndarray
    sequence: tuple[str, ...]
    touchdowns: np.ndarray
    simulation: SimulationResult | None = field(default=None, repr=False)
    stopped: bool = False

    @property
    def status(self) -> PeriodStatus:
        if self.success:
            return PeriodStatus.SETTLED
        return PeriodStatus.STOPPED if self.stopped else PeriodStatus.NOT_SETTLED

    @property
    def mirrored(self) -> bool:
        return self.closing == "symmetry"


def _repeat_distance(system, p, X, modes, n: int, window: int, mirror: bool) -> float:
    """Largest chart distance of ``z_k`` from ``S^n z_{k-n}`` (or ``z_{k-n}``) over the window.

    ``inf`` when a mode does not repeat (the mirror maps modes by its mode map).
    """
    sec = system.require_section()
    chart = system.function("chart")
    sym = system.function("symmetry") if mirror else None
    flip = mirror and n % 2 == 1
    worst = 0.0
    for k in range(len(X) - window, len(X)):
        x_prev, m_prev = X[k - n], modes[k - n]
        if flip:
            x_prev = np.asarray(sym(x_prev, p)).ravel()
            m_prev = sec.symmetry.mode_map.get(m_prev)
        if m_prev != modes[k]:
            return math.inf
        d = float(np.linalg.norm(np.asarray(chart(X[k], p)).ravel()
                                 - np.asarray(chart(x_prev, p)).ravel()))
        if not math.isfinite(d):
            return math.inf
        worst = max(worst, d)
    return worst


def detect_period(
    system: HybridSystem,
    params: Sequence[float] | Mapping[str, float],
    q: Sequence[float],
    touchdowns: int = 400,
    tol: float = 1e-7,
    window: int | None = None,
    max_period: int = 8,
    options: SimOptions | None = None,
) -> PeriodDetection:
    """Simulate ``touchdowns`` half-strides from ``q`` and find the period of the settled orbit.

    Parameters
    ----------
    system, params
        Model and parameters.
    q
        Chart coordinates of the start (pre-event, in the section's pre-mode).
    touchdowns
        Section crossings to simulate.
    tol
        Largest chart distance between a touchdown and its image one period
        earlier (the BVP then polishes the orbit to its own tolerance, so this
        only has to tell periods apart).
    window
        Touchdowns compared (default ``2 * max_period``).
    max_period
        Largest period tried, in half-strides.
    options
        Simulation options (default ``rtol=1e-10``).

    Returns
    -------
    PeriodDetection
        The smallest ``n`` for which the touchdowns repeat, with the mirror
        (``z_{k+n} = S^n z_k``) or without (``z_{k+n} = z_k``); the mirror is
        used only where it is needed (odd ``n``).
    """
    o = "detect_period"
    check_range(o, "touchdowns", touchdowns, 1, 10**7, integer=True)
    check_range(o, "tol", tol, 0.0, math.inf, lower_strict=True)
    check_range(o, "max_period", max_period, 1, 10_000, integer=True)
    window = 2 * max_period if window is None else window
    check_range(o, "window", window, 1, 10**7, integer=True)
    p = system.param_vector(params) if isinstance(params, Mapping) else np.asarray(params, float)
    sec = system.require_section()
    x0 = np.asarray(system.function("lift")(np.asarray(q, float), p)).ravel()
    sim = simulate(system, x0, sec.pre_mode, p, section_crossings=touchdowns,
                   options=options or SimOptions(rtol=1e-10, atol=1e-12,
                                                 t_max=10.0 * (touchdowns + 1)))
    ev = list(sim.section_events)
    X = [e.state_before for e in ev]
    modes = [e.mode_before for e in ev]
    chart = system.function("chart")
    Q = np.array([np.asarray(chart(x, p)).ravel() for x in X]) if X else np.zeros((0, 0))
    empty = np.zeros(0)
    if sim.status is not SimStatus.COMPLETED:
        return PeriodDetection(False, f"the simulation stopped after {max(len(ev) - 1, 0)} "
                               f"half-strides: {sim.message}", None, None, math.nan, empty, (),
                               Q, sim, stopped=True)
    if len(X) < window + 1:
        return PeriodDetection(False, f"too few touchdowns to detect a period: {len(ev) - 1} "
                               f"simulated, a window of {window} needs at least {window + 1}",
                               None, None, math.nan, empty, (), Q, sim)
    best = (math.inf, None, None)
    for n in range(1, max_period + 1):
        if len(X) < window + n:
            break
        for mirror in ((False, True) if sec.symmetry is not None and n % 2 else (False,)):
            d = _repeat_distance(system, p, X, modes, n, window, mirror)
            if d < best[0]:
                best = (d, n, mirror)
            if d <= tol:
                return _settled(system, p, ev, n, mirror, d, Q, sim)
    near = (f"; nearest: period {best[1]}{' with the mirror' if best[2] else ''} at distance "
            f"{best[0]:.3g}" if best[1] is not None else "")
    return PeriodDetection(False, f"no period <= {max_period} half-strides within {tol:g} over "
                           f"the last {window} of {len(ev) - 1} touchdowns{near}", None, None,
                           best[0], empty, (), Q, sim)


def _settled(system, p, ev, n, mirror, d, Q, sim) -> PeriodDetection:
    sec = system.require_section()
    chart = system.function("chart")
    starts = []
    for e in ev[len(ev) - 1 - n:len(ev) - 1]:  # the touchdowns of the last observed period
        x = e.state_before
        if e.mode_before != sec.pre_mode:
            sym = system.function("symmetry")
            # the mirror image of an orbit is an orbit: start it in the section's pre-mode
            x = np.asarray(sym(x, p)).ravel()
        starts.append(np.asarray(chart(x, p)).ravel())
    # a start independent of how many touchdowns were simulated: the largest first chart
    # coordinate (hd for EduBot); the touchdowns of one period are distinct points
    q = max(starts, key=lambda c: tuple(c))
    closing = "symmetry" if mirror else "periodic"
    # the word from the (possibly mirrored) start, read off a fresh run of n half-strides
    again = simulate(system, system.function("lift")(q, p).full().ravel(), sec.pre_mode, p,
                     section_crossings=n, options=SimOptions(rtol=1e-10, atol=1e-12,
                                                             t_max=10.0 * n))
    word = tuple(e.name for e in again.events)
    how = "with the mirror, z_{k+n} = S z_k" if mirror else "z_{k+n} = z_k"
    return PeriodDetection(True, f"settled onto a period-{n} orbit ({n} half-stride"
                           f"{'s' if n != 1 else ''}, "
                           f"{how}; distance {d:.2g})", n, closing, d, q, word, Q, sim)


def solve_period_n(
    system: HybridSystem,
    params: Sequence[float] | Mapping[str, float],
    q: Sequence[float],
    half_strides: int,
    *,
    sequence: Sequence[str] | str | None = None,
    closing: str | None = None,
    energy: float | None = None,
    energy_output: str = "E",
    transcription: TranscriptionOptions | None = None,
    options: SolveOptions | None = None,
) -> GaitSolution:
    """Solve the gait that repeats after ``half_strides`` half-strides near ``q``.

    Parameters
    ----------
    system, params
        Model and parameters.
    q
        Chart coordinates of a section state near the orbit (pre-event, in the
        section's pre-mode).
    half_strides
        The period ``n``: section crossings of the word after its first event.
    sequence
        The ``n``-half-stride event word; by default the one the simulation
        from ``q`` follows for ``n`` half-strides (its last event replaced by
        the closing one if needed).
    closing
        ``'symmetry'`` or ``'periodic'``; default :func:`period_closing`
        (``S^n`` closing).
    energy, energy_output
        Pose the orbit at this energy (conservative models).
    transcription, options
        As in :func:`~edubot_opt.orbit.gaits.solve_gait` (``transcription.closing``
        is replaced by ``closing``).

    Returns
    -------
    GaitSolution
        Its :attr:`~edubot_opt.orbit.solve.GaitSolution.half_strides` is ``n``,
        ``period`` the duration of the whole orbit and its multipliers those
        of the ``n``-fold map.

    Raises
    ------
    ModelError
        A ``sequence`` with another number of half-strides than ``n``, or one
        that does not close; a simulation from ``q`` that does not come back
        ``n`` times when no sequence is given.
    """
    check_range("solve_period_n", "half_strides", half_strides, 1, 10_000, integer=True)
    p = system.param_vector(params) if isinstance(params, Mapping) else np.asarray(params, float)
    q = np.asarray(q, float)
    sec = system.require_section()
    closing = period_closing(system, half_strides) if closing is None else closing
    base = transcription or TranscriptionOptions(closing=closing)
    transcription = TranscriptionOptions(base.nodes_per_segment, base.steps_per_node, closing,
                                         base.segment_tol, base.max_nodes)
    if sequence is not None:
        events = tuple(sequence.split()) if isinstance(sequence, str) else tuple(sequence)
        k = word_half_strides(system, events)
        if k != half_strides:
            raise ModelError(f"sequence {' '.join(events)!r} has {k} half-strides (section "
                             f"events after the first), the period is {half_strides}")
    x0 = np.asarray(system.function("lift")(q, p)).ravel()
    sim = simulate(system, x0, sec.pre_mode, p, section_crossings=half_strides,
                   options=SimOptions(rtol=1e-10, atol=1e-12, t_max=10.0 * half_strides))
    observed = tuple(e.name for e in sim.events) if sim.status is SimStatus.COMPLETED else None
    if sequence is None:
        if observed is None:
            raise ModelError(f"no {half_strides} returns to the section from q = {q.tolist()}: "
                             f"{sim.message}")
        events = observed
        try:
            Schedule.from_sequence(system, events, closing)
        except ModelError:
            events = closing_word(system, events, closing) or events
    schedule = Schedule.from_sequence(system, events, closing)
    if observed is not None and observed[: len(schedule.events)] == schedule.events:
        guess = guess_from_simulation(schedule, sim)
    else:
        guess = forced_guess(system, schedule, p, q)
    energy_name = energy_output if energy is not None else None
    nodes = choose_nodes(system, schedule.modes, guess, p, transcription, energy_name)
    solver = GaitSolver(system, schedule.events, transcription, energy_name, options, nodes=nodes)
    return solver.solve(p, solver.bvp.pack_guess(guess), energy=energy)
