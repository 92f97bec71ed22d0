"""Event-driven simulation of a :class:`~edubot_opt.model.hybrid.HybridSystem`.

Each mode is integrated with :func:`scipy.integrate.solve_ivp` (DOP853 by
default) on a CasADi-generated right-hand side evaluated through
:class:`~edubot_opt.sim.fast.FastFunction`. The guards of the current mode are the
solver's terminal events (brentq on the dense output, so the event state lies
on its guard to rounding); at an event the reset is applied, the mode switched,
and guards that are zero in the new mode with the right rate fire at the same
instant (simultaneous touchdowns); each transition fires at most once per
instant, so a self-transition with the identity reset does not fire again.
A guard that is zero without a rate in its direction (a touchdown guard after
the liftoff, or a state lifted onto the section but leaving it) waits for its
genuine crossing: the rounding zeros of the guard just after the start are no
crossing.
Physical outcomes are statuses, not exceptions, and so are the work bounds:
a simulation stops with ``STEP_LIMIT`` when its budget of right-hand-side
evaluations is used up (a stiff parameter set; the message names the model's
fastest time scale and its parameters) and with ``WALL_TIME`` after
``max_wall_time`` seconds, so no simulation runs unbounded.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from scipy.integrate import solve_ivp

from edubot_opt.core.errors import ModelError, OptionError, StateError
from edubot_opt.core.validate import (
    check_choice,
    check_count,
    check_number,
    check_range,
    check_vector,
)
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.sim.fast import FastFunction

__all__ = ["SimOptions", "SimStatus", "Event", "SimulationResult", "simulate", "WorkBoundError",
           "bounded_rhs"]


@dataclass(frozen=True)
class SimOptions:
    """Options of :func:`simulate`.

    Attributes
    ----------
    rtol, atol
        Tolerances of the ODE solver (per mode segment).
    method
        ``solve_ivp`` method: ``'DOP853'``, ``'RK45'`` or ``'Radau'``.
    max_step
        Largest integrator step (s); smaller values give denser trajectories.
    t_max
        Simulated-time limit (s).
    max_events
        Largest number of events before stopping with ``MAX_EVENTS``.
    zeno_events, zeno_window
        Stop with ``ZENO`` when ``zeno_events`` events happen within ``zeno_window`` s.
    guard_tol
        A guard with ``|g| <= guard_tol`` at the start of a segment and a rate in
        its direction fires at once (simultaneous events).
    max_evaluations
        Work bound: right-hand-side evaluations per simulation before stopping
        with ``STEP_LIMIT``. DOP853 takes 12 per step; the EduBot preset needs
        about 2.5e3 per second of motion at ``rtol = 1e-10`` (2.2e5 for the 400
        half-strides of a settling run), a ``max_step = 2e-4`` run 6e4, so the
        default 5e6 is some 20x the longest runs of the package and ends a stiff
        parameter set in about a minute instead of hours.
    max_wall_time
        Work bound: wall-clock seconds before stopping with ``WALL_TIME``
        (default: none; the evaluation budget is the deterministic bound).
    """

    rtol: float = 1e-10
    atol: float = 1e-12
    method: str = "DOP853"
    max_step: float = math.inf
    t_max: float = 10.0
    max_events: int = 100_000
    zeno_events: int = 12
    zeno_window: float = 1e-6
    guard_tol: float = 1e-11
    max_evaluations: int = 5_000_000
    max_wall_time: float = math.inf

    def __post_init__(self) -> None:
        o = "SimOptions"
        check_range(o, "rtol", self.rtol, 1e-15, 1e-2)
        check_range(o, "atol", self.atol, 1e-18, 1e-2)
        check_choice(o, "method", self.method, ("DOP853", "RK45", "Radau", "LSODA"))
        check_range(o, "max_step", self.max_step, 0.0, lower_strict=True)
        check_range(o, "t_max", self.t_max, 0.0, 1e9, lower_strict=True)
        check_range(o, "max_events", self.max_events, 1, integer=True)
        check_range(o, "zeno_events", self.zeno_events, 2, integer=True)
        check_range(o, "zeno_window", self.zeno_window, 0.0, lower_strict=True)
        check_range(o, "guard_tol", self.guard_tol, 0.0, 1e-3)
        check_range(o, "max_evaluations", self.max_evaluations, 100, integer=True)
        check_range(o, "max_wall_time", self.max_wall_time, 0.0, lower_strict=True)


class SimStatus(str, Enum):
    """Why a simulation stopped."""

    COMPLETED = "completed"  #: the requested number of section crossings was reached
    TIME_LIMIT = "time_limit"  #: ``t_max`` was reached first
    TERMINAL = "terminal"  #: a terminal condition of the model (e.g. roll-over)
    ZENO = "zeno"  #: too many events in too little time
    MAX_EVENTS = "max_events"  #: the event budget ran out
    #: the budget of right-hand-side evaluations ran out (``max_evaluations``): the
    #: integrator's steps shrank, the parameters make the model stiff
    STEP_LIMIT = "step_limit"
    WALL_TIME = "wall_time"  #: ``max_wall_time`` seconds passed
    FAILED = "failed"  #: the ODE solver failed, or the flow became NaN or infinite


@dataclass(frozen=True)
class Event:
    """One fired transition (or terminal condition) of a simulation."""

    name: str
    time: float
    mode_before: str
    mode_after: str | None
    state_before: np.ndarray
    state_after: np.ndarray
    info: Mapping[str, object]
    section: bool = False
    terminal: bool = False

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "time": self.time,
            "mode_before": self.mode_before,
            "mode_after": self.mode_after,
            "state_before": self.state_before.tolist(),
            "state_after": self.state_after.tolist(),
            "info": dict(self.info),
            "section": self.section,
        }


@dataclass
class SimulationResult:
    """Trajectory, events and status of one simulation.

    Attributes
    ----------
    success
        Whether the run ended as a simulation should: ``COMPLETED`` (the
        requested section crossings), ``TERMINAL`` (a terminal condition of the
        model, e.g. a fall: a physical outcome, computed faithfully) or, when no
        crossing count was requested, ``TIME_LIMIT``. ``ZENO``, ``MAX_EVENTS``,
        ``STEP_LIMIT``, ``WALL_TIME``, ``FAILED`` and a time limit before the
        requested crossings are not.
    status, message
        Why it stopped, in words.
    t, x, mode_index
        Trajectory samples (``x`` has one row per sample); ``modes[mode_index[i]]``
        is the mode of sample ``i``. Event instants appear twice (before and after).
    modes
        Mode names indexed by ``mode_index``.
    outputs
        Model outputs (e.g. leg forces, energy) along the trajectory.
    events
        Every fired event in order; ``section_events`` are those on the section.
    terminal
        Name of the terminal condition, if one stopped the run.
    section_crossings
        The requested number of section crossings (``None``: run to ``t_max``).
    evaluations
        Right-hand-side evaluations used (the work bound ``max_evaluations``).
    """

    system: HybridSystem
    params: np.ndarray
    status: SimStatus
    message: str
    t: np.ndarray
    x: np.ndarray
    mode_index: np.ndarray
    modes: list[str]
    outputs: dict[str, np.ndarray]
    events: list[Event]
    terminal: str | None = None
    final_mode: str = ""
    state_names: tuple[str, ...] = field(default=())
    section_crossings: int | None = None
    evaluations: int = 0

    @property
    def success(self) -> bool:
        """See the class attributes: completed, terminal, or the time limit if it was the goal."""
        if self.status is SimStatus.TIME_LIMIT:
            return self.section_crossings is None
        return self.status in (SimStatus.COMPLETED, SimStatus.TERMINAL)

    @property
    def ok(self) -> bool:
        """``status is COMPLETED`` (all requested crossings; stricter than :attr:`success`)."""
        return self.status is SimStatus.COMPLETED

    @property
    def section_events(self) -> list[Event]:
        return [e for e in self.events if e.section]

    @property
    def section_states(self) -> np.ndarray:
        """Pre-event states at the section crossings, one row each."""
        ev = self.section_events
        return np.array([e.state_before for e in ev]).reshape(len(ev), self.system.nx)

    @property
    def final_state(self) -> np.ndarray:
        return self.x[-1].copy()

    def events_between(self, t0: float, t1: float) -> list[Event]:
        """Events with ``t0 <= time < t1`` (e.g. one half-stride)."""
        return [e for e in self.events if t0 <= e.time < t1]

    def state(self, name: str) -> np.ndarray:
        """Samples of one named state."""
        return self.x[:, self.system.state_index(name)]


class _Compiled:
    """Per-(system, mode) fast evaluators, cached on the system."""

    def __init__(self, system: HybridSystem, mode: str) -> None:
        self.rhs = FastFunction(system.function("rhs", mode))
        self.guards = FastFunction(system.function("guards", mode))
        self.rates = FastFunction(system.function("guard_rates", mode))
        self.transitions = system.transitions_from(mode)
        self.terminals = system.terminals
        self.outputs = system.function("outputs", mode)
        # per-sample evaluation through buffers: a mapped CasADi call per segment
        # (DM conversion, Function.map) cost more than the integration of short segments
        self.outputs_fast = FastFunction(self.outputs) if self.outputs.nnz_out(0) else None
        self.resets = {
            t.name: FastFunction(system.function("reset", mode, t.name)) for t in self.transitions
        }
        self.directions = [t.direction for t in self.transitions] + [
            t.direction for t in self.terminals
        ]


def compiled(system: HybridSystem, mode: str) -> _Compiled:
    """Cached fast evaluators of ``mode`` (shared by simulations of the same system)."""
    return system.cache.get(("compiled", mode), lambda: _Compiled(system, mode))


def _event_functions(
    c: _Compiled, t_start: float, masked: frozenset[int], waiting: frozenset[int] = frozenset(),
    band: float = 0.0,
) -> list[Callable]:
    """Terminal event functions of mode ``c``.

    Guards in ``masked`` have just fired and still sit on zero, moving in their
    direction (e.g. a self-transition with the identity reset). At ``t_start``
    they report a value strictly on the side they move to, so the solver does
    not detect the same crossing again at the start of the segment.

    Guards in ``waiting`` are on zero at ``t_start`` (``|g| <= band``) without a
    rate in their direction (e.g. a touchdown guard just after the liftoff).
    While they stay within ``band`` of zero and their rate is still not in
    their direction they report a value strictly on the side they come from:
    just after the start ``g`` rounds to exactly 0 (the state has not changed
    to rounding), which the solver's root finder would take for a crossing. A
    genuine crossing has its rate in the guard's direction and is unaffected.
    """
    fns = []
    evaluate = c.guards.unary()
    rates = c.rates.unary()
    cache: list = [None, None, None]  # t, y, guard values

    def guards(t, y):
        # the solver asks every event function at the same (t, y) after each step
        if y is cache[1] and t == cache[0]:
            return cache[2]
        cache[0], cache[1], cache[2] = t, y, evaluate(y).copy()
        return cache[2]

    for i, d in enumerate(c.directions):

        def ev(t, y, i=i, d=d, skip=i in masked, wait=i in waiting):
            g = guards(t, y)[i]
            if skip and t == t_start:
                return d * max(abs(g), np.finfo(float).tiny)
            # on zero, not yet crossed: keep brentq off t_start and off the rounding zeros
            # next to it (rates only evaluated there)
            if wait and abs(g) <= band and (t == t_start or d * rates(y)[i] <= 0):
                return -d * max(abs(g), np.finfo(float).tiny)
            return g

        ev.terminal = True
        ev.direction = d
        fns.append(ev)
    return fns


class WorkBoundError(ArithmeticError):
    """A direct ``solve_ivp`` integration used up its evaluation budget (:func:`bounded_rhs`)."""


def bounded_rhs(rhs: Callable[[np.ndarray], np.ndarray], what: str,
                budget: int | None = None) -> Callable:
    """``fun(t, y)`` for :func:`scipy.integrate.solve_ivp` with a work bound.

    For the integrations outside :func:`simulate` (guesses, re-simulations of a
    segment): after ``budget`` evaluations (default ``SimOptions().max_evaluations``)
    it raises :class:`WorkBoundError` naming ``what``; a non-finite vector field
    raises it too. Wrap the solver call in ``np.errstate(all="ignore")``: the
    checks here report a diverging flow once.
    """
    limit = SimOptions().max_evaluations if budget is None else budget
    count = [0]

    def fun(t, y):
        if count[0] >= limit:
            raise WorkBoundError(f"{what}: step limit of {limit} right-hand-side evaluations "
                                 f"used up at t = {t:.6g} s (a stiff flow)")
        count[0] += 1
        out = rhs(y)
        if not math.isfinite(out.sum()):
            raise WorkBoundError(f"{what}: the vector field is not finite at t = {t:.6g} s")
        return out.copy()

    return fun


class _WorkBound(Exception):
    """Raised from the right-hand side to stop ``solve_ivp`` (a work bound or a NaN flow)."""

    def __init__(self, status: SimStatus, t: float, why: str) -> None:
        super().__init__(why)
        self.status, self.t, self.why = status, t, why


class _Run:
    """State of one simulation between its steps.

    Holds the trajectory pieces recorded so far, the current time, state and
    mode, the fired events and, once set, the stop reason (``status``,
    ``message``, ``terminal``). :func:`simulate` starts it with :meth:`start`,
    calls :meth:`integrate_segment` until ``status`` is set and reads
    :meth:`result`.
    """

    def __init__(
        self,
        system: HybridSystem,
        p: np.ndarray,
        opt: SimOptions,
        t0: float,
        section_crossings: int | None,
        progress: Callable[[int], None] | None,
    ) -> None:
        self.system, self.p, self.opt = system, p, opt
        self.t0, self.section_crossings, self.progress = t0, section_crossings, progress
        self.section = system.section.transitions if system.section else frozenset()
        self.modes: list[str] = []
        self.ts: list[np.ndarray] = []
        self.xs: list[np.ndarray] = []
        self.mis: list[np.ndarray] = []
        self.outs: list[np.ndarray] = []
        self.events: list[Event] = []
        self.t = t0
        self.x = np.zeros(system.nx)
        self.mode = ""
        self.n_cross = 0
        self.status: SimStatus | None = None
        self.message = ""
        self.terminal: str | None = None
        self.evaluations = 0
        self.deadline = time.monotonic() + opt.max_wall_time

    # ------------------------------------------------------------ recording
    def mode_id(self, m: str) -> int:
        if m not in self.modes:
            self.modes.append(m)
        return self.modes.index(m)

    def record(self, tt: np.ndarray, xx: np.ndarray, m: str) -> None:
        """Append samples ``(tt, xx)`` in mode ``m`` with their outputs."""
        c = compiled(self.system, m)
        self.ts.append(tt)
        self.xs.append(xx)
        self.mis.append(np.full(len(tt), self.mode_id(m)))
        if c.outputs_fast is not None:
            c.outputs_fast.set(1, self.p)
            out = c.outputs_fast.unary()
            y = np.empty((len(tt), c.outputs_fast.f.nnz_out(0)))
            for i, row in enumerate(xx):
                y[i] = out(row)
        else:
            y = np.zeros((len(tt), 0))
        self.outs.append(y)

    def stop(self, status: SimStatus, message: str) -> None:
        self.status, self.message = status, message

    # --------------------------------------------------------------- events
    def fire(self, c: _Compiled, k: int, m: str, xm: np.ndarray, tt: float):
        """Apply event k of compiled mode c; return (new_mode, new_state, Event)."""
        if k >= len(c.transitions):
            term = c.terminals[k - len(c.transitions)]
            return None, xm, Event(term.name, tt, m, None, xm.copy(), xm.copy(), {}, False, True)
        tr = c.transitions[k]
        xp = c.resets[tr.name](xm, self.p).copy()
        is_sec = (m, tr.name) in self.section
        ev = Event(tr.name, tt, m, tr.target, xm.copy(), xp.copy(), tr.info, is_sec)
        return tr.target, xp, ev

    def after_event(self, ev: Event) -> SimStatus | None:
        """Book-keeping after an event; returns a stop status or None."""
        opt, events = self.opt, self.events
        events.append(ev)
        if ev.terminal:
            self.terminal = ev.name
            term = next(tm for tm in self.system.terminals if tm.name == ev.name)
            self.stop(SimStatus.TERMINAL, f"{term.message} at t = {ev.time:.6g} s")
            return self.status
        if ev.section and ev.time > self.t0:
            self.n_cross += 1
            if self.progress is not None:
                self.progress(self.n_cross)
        if len(events) >= opt.max_events:
            self.stop(SimStatus.MAX_EVENTS, f"event budget of {opt.max_events} used up")
            return self.status
        if len(events) >= opt.zeno_events:
            span = ev.time - events[-opt.zeno_events].time
            if span <= opt.zeno_window:
                self.stop(SimStatus.ZENO, (
                    f"Zeno behaviour: {opt.zeno_events} events within {span:.3g} s "
                    f"(<= {opt.zeno_window:g} s) ending with {ev.name} at t = {ev.time:.6g} s"))
                return self.status
        if self.section_crossings is not None and self.n_cross >= self.section_crossings:
            self.stop(SimStatus.COMPLETED, f"{self.n_cross} section crossings")
            return self.status
        return None

    def hot_guards(self, c: _Compiled, xx: np.ndarray) -> list[int]:
        """Indices of guards that are zero at ``xx`` with a rate in their direction."""
        g = c.guards(xx, self.p)
        if not len(g):
            return []
        r = c.rates(xx, self.p)
        tol = self.opt.guard_tol * max(1.0, np.max(np.abs(xx)))
        return [k for k, d in enumerate(c.directions) if abs(g[k]) <= tol and d * r[k] > 0]

    def settle(self, m: str, xx: np.ndarray, tt: float, fired: set[tuple[str, str]]):
        """Fire guards that are zero with the right rate at the current instant.

        ``fired`` holds the ``(mode, transition)`` pairs already fired at this
        instant; each fires at most once per instant (a self-transition with the
        identity reset leaves its guard on zero). Returns ``(mode, state, status)``.
        """
        for _ in range(self.opt.zeno_events + 1):
            c = compiled(self.system, m)
            n_tr = len(c.transitions)
            hot = [
                k for k in self.hot_guards(c, xx)
                if k >= n_tr or (m, c.transitions[k].name) not in fired
            ]
            if not hot:
                return m, xx, None
            if hot[0] < n_tr:
                fired.add((m, c.transitions[hot[0]].name))
            new_m, new_x, ev = self.fire(c, hot[0], m, xx, tt)
            st = self.after_event(ev)
            if st is not None:
                return m if new_m is None else new_m, new_x, st
            m, xx = new_m, new_x
        return m, xx, SimStatus.ZENO

    def settle_instant(self, fired: set[tuple[str, str]]) -> None:
        """:meth:`settle` at the current instant; stops with ``ZENO`` if events keep firing."""
        self.mode, self.x, st = self.settle(self.mode, self.x, self.t, fired)
        if st is SimStatus.ZENO and self.status is None:
            self.stop(SimStatus.ZENO, f"events keep firing at t = {self.t:.6g} s")

    # ---------------------------------------------------------------- steps
    def start(self, x: np.ndarray, mode: str) -> None:
        """Place the run at ``(x, mode)`` and fire the guards that are hot there."""
        self.x, self.mode = x, mode
        self.settle_instant(set())

    def integrate_segment(self) -> None:
        """Integrate the current mode to its first event (or ``t_max``) and handle it."""
        opt, p, m, x = self.opt, self.p, self.mode, self.x
        c = compiled(self.system, m)
        c.rhs.set(1, p)
        c.guards.set(1, p)
        c.rates.set(1, p)
        masked = frozenset(self.hot_guards(c, x))  # fired at this instant and still on zero
        g0 = c.guards(x, p)
        tol0 = opt.guard_tol * max(1.0, np.max(np.abs(x)))
        waiting = frozenset(k for k in range(len(g0)) if abs(g0[k]) <= tol0) - masked

        rhs = c.rhs.unary()
        budget = opt.max_evaluations

        def fun(tt, y, rhs=rhs):
            if self.evaluations >= budget:
                raise _WorkBound(SimStatus.STEP_LIMIT, tt, "")
            self.evaluations += 1
            # the clock is read every 4096 evaluations (a few ms): cheap, still prompt
            if not self.evaluations & 4095 and time.monotonic() > self.deadline:
                raise _WorkBound(SimStatus.WALL_TIME, tt, "")
            out = rhs(y)
            if not math.isfinite(out.sum()):
                raise _WorkBound(SimStatus.FAILED, tt, f"the vector field is not finite at "
                                 f"t = {tt:.6g} s, state {np.asarray(y).tolist()}")
            return out.copy()

        try:
            # a diverging trial step overflows inside the solver: the NaN check above
            # reports it once instead of NumPy warnings on every step
            with np.errstate(all="ignore"):
                sol = solve_ivp(
                    fun,
                    (self.t, self.t0 + opt.t_max),
                    x,
                    method=opt.method,
                    rtol=opt.rtol,
                    atol=opt.atol,
                    max_step=opt.max_step,
                    events=_event_functions(c, self.t, masked, waiting, tol0),
                )
        except _WorkBound as wb:
            self.stop_on_bound(wb, m)
            return
        except (ValueError, ArithmeticError) as exc:  # solver blew up numerically
            self.stop(SimStatus.FAILED, f"integration failed in mode {m}: {exc}")
            return
        if sol.status == 1:
            # a waiting guard with rate 0 at the start (grazing) that crosses within the root
            # finder's resolution (brentq xtol = 4 eps) of the start crosses at the start
            # instant (in the first segment not counted as a section crossing)
            res = 4 * np.finfo(float).eps * max(1.0, abs(self.t))
            for k in waiting:
                if len(sol.t_events[k]) and sol.t_events[k][0] - self.t <= res:
                    sol.t_events[k][0] = self.t
            if sol.t[-1] - self.t <= res:
                sol.t[-1] = self.t
        self.record(sol.t, sol.y.T, m)
        if sol.status == -1:
            self.stop(SimStatus.FAILED, f"integration failed in mode {m}: {sol.message}")
            return
        if sol.status == 0:
            self.stop(SimStatus.TIME_LIMIT,
                      f"time limit t_max = {opt.t_max:g} s reached in mode {m}")
            return
        self.handle_event(c, sol)

    def stop_on_bound(self, wb: _WorkBound, m: str) -> None:
        """Stop at a work bound (or a non-finite flow) raised inside a segment of mode ``m``.

        The trajectory keeps the segment's start (the last state the run vouches
        for); the message says how far the integration got.
        """
        opt = self.opt
        reached = (f"at t = {wb.t:.6g} s of t_max = {opt.t_max:g} s in mode {m}, "
                   f"segment from t = {self.t:.6g} s")
        if wb.status is SimStatus.STEP_LIMIT:
            fast = self.system.fastest_time_scale(self.p)
            self.stop(wb.status, f"step limit: max_evaluations = {opt.max_evaluations} "
                      f"right-hand-side evaluations used up {reached}: the integrator's steps "
                      f"shrank, the model is stiff here" + (f" ({fast})" if fast else ""))
        elif wb.status is SimStatus.WALL_TIME:
            self.stop(wb.status, f"wall-clock limit max_wall_time = {opt.max_wall_time:g} s "
                      f"reached {reached}")
        else:
            self.stop(SimStatus.FAILED, f"integration failed in mode {m}: {wb.why}")

    def handle_event(self, c: _Compiled, sol) -> None:
        """Fire the earliest event of segment ``sol`` and the ones it makes hot."""
        # earliest fired event (ties: definition order)
        fired = [(te[0], k) for k, te in enumerate(sol.t_events) if len(te)]
        te, k = min(fired)
        xm = sol.y_events[k][0].copy()
        self.t = float(te)
        new_m, self.x, ev = self.fire(c, k, self.mode, xm, self.t)
        if self.after_event(ev) is not None:
            if new_m is not None:
                self.mode = new_m
            return
        fired_now = {(self.mode, c.transitions[k].name)}
        self.mode = new_m
        self.record(np.array([self.t]), self.x[None, :], self.mode)
        self.settle_instant(fired_now)

    def result(self) -> SimulationResult:
        if not self.ts:
            self.record(np.array([self.t]), self.x[None, :], self.mode)
        outputs_all = np.vstack(self.outs) if self.outs else np.zeros((0, 0))
        return SimulationResult(
            system=self.system,
            params=self.p,
            status=self.status,
            message=self.message,
            t=np.concatenate(self.ts),
            x=np.vstack(self.xs),
            mode_index=np.concatenate(self.mis),
            modes=self.modes,
            outputs={n: outputs_all[:, i] for i, n in enumerate(self.system.output_names)},
            events=self.events,
            terminal=self.terminal,
            final_mode=self.mode,
            state_names=self.system.state_names,
            section_crossings=self.section_crossings,
            evaluations=self.evaluations,
        )


def simulate(
    system: HybridSystem,
    x0: Sequence[float],
    mode: str,
    params: Sequence[float] | Mapping[str, float],
    *,
    section_crossings: int | None = None,
    options: SimOptions | None = None,
    t0: float = 0.0,
    progress: Callable[[int], None] | None = None,
) -> SimulationResult:
    """Simulate ``system`` from ``(x0, mode)``.

    Parameters
    ----------
    system
        The hybrid system.
    x0
        Initial continuous state.
    mode
        Initial mode. Guards that are zero at ``x0`` with a rate in their
        direction fire at once (so a state lifted onto the section starts with
        its section event, recorded at ``t0`` but not counted), as do guards
        with rate 0 that cross at once (grazing). A state on a guard but leaving
        it (e.g. a body at touchdown height moving up) is integrated to the
        guard's next genuine crossing.
    params
        Parameter vector or mapping of every parameter's name (validated: see
        :meth:`~edubot_opt.model.hybrid.HybridSystem.param_vector`).
    section_crossings
        Stop with ``COMPLETED`` after this many section crossings after ``t0``;
        ``None`` runs until ``t_max`` (status ``TIME_LIMIT``, which is then the
        expected outcome).
    options
        :class:`SimOptions`.
    progress
        Called with the number of section crossings so far, after each one.

    Returns
    -------
    SimulationResult

    Raises
    ------
    StateError
        ``x0`` is not ``nx`` finite numbers, or it is already past a terminal
        condition of the model (e.g. rolled over); ``section_crossings < 0``.
    ParameterError, ModelError, OptionError
        Invalid parameters, unknown mode, ``section_crossings`` not an integer.
    """
    opt = options or SimOptions()
    p = system.param_vector(params)
    x = check_vector("simulate", "initial state", x0, system.nx, system.state_names)
    if mode not in system.modes:
        raise ModelError(f"unknown mode {mode!r}; modes are {list(system.modes)}")
    if section_crossings is not None:
        if isinstance(section_crossings, (int, np.integer)) and section_crossings < 0:
            raise StateError(f"section_crossings must be >= 0, got {section_crossings}")
        section_crossings = check_count("simulate", "section_crossings", section_crossings)
    check_number("simulate", "t0", t0)
    if progress is not None and not callable(progress):
        raise OptionError(f"simulate.progress = {progress!r} is invalid: must be a callable "
                          "taking the number of crossings, or None")
    system.check_terminals(x, p, "simulate: the initial state")
    run = _Run(system, p, opt, float(t0), section_crossings, progress)
    run.start(x, mode)
    while run.status is None:
        run.integrate_segment()
    return run.result()
