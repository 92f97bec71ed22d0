"""Independent verification of a solved gait by an adaptive integrator that runs in C.

The BVP's orbit is integrated again from its start state ``z0`` through the
scheduled resets, segment after segment over the BVP's durations, by SUNDIALS
CVODES (variable-order Adams-Moulton with its own error control, through
``casadi.integrator``), on the model's own vector field (without the unfolding
term of a fixed-energy BVP). The method shares nothing with the BVP's
fixed-step Runge-Kutta flow but the model: its error estimate (the distance
between the integrated segment ends and the BVP's) measures the BVP's
discretisation error, and its dense output shows every guard and domain
condition of the true flow. :func:`edubot_opt.orbit.solve.check_admissibility`
turns the samples into a verdict (:func:`verify_orbit`).

Why CVODES Adams: the gait flows are smooth and non-stiff, where a
high-order multistep method takes few steps (1.5 ms for the EduBot
half-stride at ``reltol`` 1e-15, against 17 ms for the event-driven SciPy
DOP853 simulation it replaces); BDF (CVODES' default, or IDAS) needs four
times the steps at ``reltol`` 1e-13 and is less accurate there. Multistep methods keep a
global error of 10-100 times their ``reltol`` (measured on the EduBot
segments against DOP853 at ``rtol`` 2.3e-14), so CVODES runs at
:data:`RTOL_FACTOR` times ``SolveOptions.verify_rtol``: at least as accurate as
the DOP853 re-simulation at ``verify_rtol`` was.

Everything is built once per model, mode, grid and tolerance and kept in
``system.cache``, shared by every BVP of the model: the integrators under
``('verify_flow', mode, n, reltol)``, the guard and domain functions under
``('verify_checks', mode, n)``, their buffered evaluators under
``('verify_tools', mode, n, reltol)``. An orbit is integrated segment by segment
from Python through those buffers: as fast as one CasADi function over the
whole orbit (2.0 ms for the EduBot half-stride either way), without building
one per BVP.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.sim.simulate import SimOptions

if TYPE_CHECKING:  # pragma: no cover
    from edubot_opt.orbit.solve import Admissibility, SolveOptions
    from edubot_opt.orbit.transcription import ShootingBVP

__all__ = ["RTOL_FACTOR", "MIN_RTOL", "OrbitSamples", "cvodes_rtol", "mode_flow", "mode_checks",
           "integrate_orbit", "segment_states", "guard_firing", "verify_orbit",
           "ScheduledReturn", "scheduled_return"]

#: CVODES' ``reltol`` per unit ``verify_rtol`` (its global error is 10-100x its tolerance)
RTOL_FACTOR = 1e-2
#: smallest ``reltol`` CVODES accepts on these flows: below it stops at once with
#: "too much accuracy requested" (the tolerance is within a few ulps of the states)
MIN_RTOL = 1e-15


def cvodes_rtol(verify_rtol: float) -> float:
    """CVODES' relative tolerance for ``SolveOptions.verify_rtol`` (see :data:`RTOL_FACTOR`)."""
    return max(float(verify_rtol) * RTOL_FACTOR, MIN_RTOL)


def _budget(n: int) -> int:
    """CVODES' ``max_num_steps`` (a bound per output interval) for ``n`` samples.

    The whole segment gets the work bound of a simulation
    (``SimOptions().max_evaluations`` right-hand-side evaluations; Adams takes
    one or two per step): a stiff parameter set stops with ``CV_TOO_MUCH_WORK``
    instead of running for hours.
    """
    return max(500, SimOptions.max_evaluations // max(n - 1, 1))


def mode_flow(system: HybridSystem, mode: str, n: int, reltol: float) -> ca.Function:
    """``F(x0, [p; T]) -> xf``: the flow of ``mode`` at ``n - 1`` equally spaced times.

    ``xf`` is ``nx x (n - 1)``: the states at ``T k / (n - 1)``, ``k = 1 .. n - 1``
    (the time is scaled to ``[0, 1]``, so one integrator serves every duration).
    CVODES Adams at ``reltol`` (``abstol = 1e-2 reltol``, the ratio of the SciPy
    re-simulation it replaces). Cached in ``system.cache``.
    """

    def build() -> ca.Function:
        T = ca.SX.sym("T")
        dae = {"x": system.x, "p": ca.vertcat(system.p, T), "ode": T * system.modes[mode].rhs}
        tag = re.sub(r"[^0-9A-Za-z]+", "_", mode).strip("_") or "mode"
        opts = {"reltol": reltol, "abstol": 1e-2 * reltol, "linear_multistep_method": "adams",
                "max_num_steps": _budget(n), "disable_internal_warnings": True,
                "show_eval_warnings": False}
        return ca.integrator(f"verify_{tag}", "cvodes", dae, 0.0,
                             np.linspace(0.0, 1.0, n)[1:], opts)

    return system.cache.get(("verify_flow", mode, int(n), float(reltol)), build)


def mode_checks(system: HybridSystem, mode: str, n: int = 1) -> ca.Function:
    """``(x, p) -> (direction * guard of every transition and terminal, domain)`` of ``mode``.

    Guards in the order of :meth:`HybridSystem.transitions_from`, then the
    terminals. ``n > 1``: mapped over ``n`` states (``x`` is ``nx x n``). Cached
    in ``system.cache`` under ``('verify_checks', mode, n)``.
    """

    def build() -> ca.Function:
        if n > 1:
            return mode_checks(system, mode).map(n)
        trs = system.transitions_from(mode)
        gd = [t.direction * t.guard for t in (*trs, *system.terminals)]
        dom = system.modes[mode].domain
        return ca.Function("checks", [system.x, system.p],
                           [ca.vertcat(*gd) if gd else ca.SX(0, 1),
                            dom if dom is not None and dom.numel() else ca.SX(0, 1)],
                           ["x", "p"], ["g", "d"])

    return system.cache.get(("verify_checks", mode, int(n)), build)


def _event_step(system: HybridSystem, mode: str, name: str) -> ca.Function:
    """``(x, p) -> (rate, dt, xe, ge, de, xplus)``: a Newton step to the event ``name`` from ``x``.

    ``rate = direction * d/dt guard`` and ``dt = -g / (d/dt g)`` at ``x``; the event
    state ``xe = x + dt f(x)``, the mode's guards and domain there (as
    :func:`mode_checks`) and the reset of ``xe``.
    """
    tr = system.transition(mode, name)
    x, p = system.x, system.p
    f = system.modes[mode].rhs
    gdot = ca.jtimes(tr.guard, x, f)
    dt = -tr.guard / gdot
    xe = x + dt * f
    ge, de = mode_checks(system, mode)(xe, p)
    xplus = system.reset_map(mode, name)(xe, p)
    return ca.Function("event_step", [x, p], [tr.direction * gdot, dt, xe, ge, de, xplus])


class _Buffered:
    """A CasADi ``Function`` evaluated into preallocated NumPy buffers (dense in and out).

    As :class:`~edubot_opt.sim.fast.FastFunction`, for several outputs: a plain
    call converts every output to ``DM`` and then to NumPy (about 1 ms for the
    samples of an orbit).
    """

    def __init__(self, f: ca.Function) -> None:
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        buf, self._eval = f.buffer()
        for i, a in enumerate(self.args):
            buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            buf.set_res(i, memoryview(r))
        self._buf = buf  # the buffer object must outlive its evaluator

    def __call__(self, *args) -> list[np.ndarray]:
        """Evaluate at ``args`` (inputs in order); returns copies of the outputs."""
        for a, v in zip(self.args, args, strict=False):
            a[:] = np.ravel(v, order="F")
        self._eval()
        return [r.copy() for r in self.res]


class _ModeTools:
    """The evaluators of one mode for :func:`integrate_orbit` (``n`` samples, ``reltol``)."""

    def __init__(self, system: HybridSystem, mode: str, n: int, reltol: float) -> None:
        self.system, self.mode, self.n = system, mode, n
        self.flow = _Buffered(mode_flow(system, mode, n, reltol))
        self.i_x0 = mode_flow(system, mode, n, reltol).index_in("x0")
        self.i_p = mode_flow(system, mode, n, reltol).index_in("p")
        self.checks = _Buffered(mode_checks(system, mode, n))
        self._events: dict[str, _Buffered] = {}
        self._reset0: dict[str, _Buffered] = {}

    def event(self, name: str) -> _Buffered:
        """Newton step to the event ``name``, the checks there, its reset (:func:`_event_step`)."""
        if name not in self._events:
            self._events[name] = _Buffered(_event_step(self.system, self.mode, name))
        return self._events[name]

    def reset(self, name: str) -> _Buffered:
        """The reset of the transition ``name`` (for the event at the orbit's start)."""
        if name not in self._reset0:
            self._reset0[name] = _Buffered(self.system.reset_map(self.mode, name))
        return self._reset0[name]

    def states(self, x0: np.ndarray, p: np.ndarray, T: float) -> np.ndarray:
        """``nx x n`` states from ``x0`` over ``[0, T]`` (``x0`` first).

        Raises ``RuntimeError`` with CVODES' flag when the integration fails.
        """
        f = self.flow
        f.args[self.i_x0][:] = x0
        f.args[self.i_p][:-1] = p
        f.args[self.i_p][-1] = T
        f._eval()
        nx = len(x0)
        return np.column_stack([x0, f.res[0].reshape(self.n - 1, nx).T])


def _tools(system: HybridSystem, mode: str, n: int, reltol: float) -> _ModeTools:
    return system.cache.get(("verify_tools", mode, int(n), float(reltol)),
                            lambda: _ModeTools(system, mode, int(n), float(reltol)))


@dataclass(frozen=True)
class OrbitSamples:
    """The orbit of a BVP integrated independently from ``z0`` (:func:`integrate_orbit`).

    Attributes
    ----------
    success, message
        Whether the integration reached the end of every segment (else why not).
    times
        Per segment: the sample times from the segment's start, the last one the
        scheduled event's, ``T_j + dt_j`` (the grid's times past it are left out).
    X, G, D
        Per segment, at those times: states (``nx x n_j``), ``direction * guard``
        of the mode's transitions then terminals, domain expressions. ``X[j][:, -1]``
        is the state at the event.
    rates
        Per segment: ``direction * d/dt guard`` of the scheduled event at ``T_j``. The
        samples end with the first segment where it is not positive (no event there).
    """

    success: bool
    message: str
    times: tuple[np.ndarray, ...] = ()
    X: tuple[np.ndarray, ...] = ()
    G: tuple[np.ndarray, ...] = ()
    D: tuple[np.ndarray, ...] = ()
    rates: tuple[float, ...] = ()


def integrate_orbit(bvp: ShootingBVP, w, P, n: int, verify_rtol: float) -> OrbitSamples:
    """The orbit ``w`` integrated from ``z0`` through the scheduled resets, as a simulator would.

    Segment ``j`` starts from the reset of the previous segment's event state
    (the first from the reset of ``e_0`` at ``z0``) and is integrated by CVODES
    (:func:`mode_flow`, ``n`` samples) over the BVP's duration ``T_j``; its event is
    where the scheduled guard vanishes, ``dt_j`` from ``T_j``: one Newton step on
    the event time from the state at ``T_j`` (``|dt_j|`` is of the order of the
    orbit's error, so the step's remainder is of its square). The guards and
    domain (:func:`mode_checks`) are evaluated at the samples before the event
    and at the event. A failed integration (CVODES' step budget, a non-finite
    flow) is a result with ``success = False``, not an exception.
    """
    system, sch = bvp.system, bvp.schedule
    reltol = cvodes_rtol(verify_rtol)
    p = np.asarray(P, float).ravel()[: system.np]
    parts = bvp.unpack(w)
    tr0 = sch.transitions[0]
    x = _tools(system, tr0.source, n, reltol).reset(tr0.name)(parts["z0"], p)[0]
    ts, X, G, D, rates = [], [], [], [], []
    for j, m in enumerate(sch.modes):
        tools, tr, T = _tools(system, m, n, reltol), sch.transitions[j + 1], float(parts["T"][j])
        try:
            with np.errstate(all="ignore"):
                Xj = tools.states(x, p, T)
        except RuntimeError as exc:  # CVODES' flag, e.g. CV_TOO_MUCH_WORK or a NaN flow
            why = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
            return OrbitSamples(False, f"segment {j} ({m}): the adaptive integration failed: "
                                f"{why}")
        if not np.all(np.isfinite(Xj)):
            return OrbitSamples(False, f"segment {j} ({m}): the adaptive integration gave "
                                f"non-finite states")
        Gj, Dj = tools.checks(Xj, np.tile(p, n))
        Gj, Dj = Gj.reshape(n, -1).T, Dj.reshape(n, -1).T
        rate, dt, xe, Ge, De, xplus = tools.event(tr.name)(Xj[:, -1], p)
        rate, dt = float(rate[0]), float(dt[0])
        rates.append(rate)
        grid = np.linspace(0.0, T, n)
        if rate > 0 and not math.isfinite(dt):
            return OrbitSamples(False, f"segment {j} ({m}): the guard of {tr.name} is not "
                                f"finite at the end of the integrated segment")
        if not rate > 0:
            # not crossing the scheduled guard, so no event to locate and nothing after it
            # (the verdict names this segment)
            ts.append(grid)
            X.append(Xj)
            G.append(Gj)
            D.append(Dj)
            break
        if T + dt <= 0:
            return OrbitSamples(False, f"segment {j} ({m}): the scheduled guard of {tr.name} "
                                f"is back on zero {-dt:.3g} s before the end of the integrated "
                                f"segment, at or before its start")
        # the samples before the event, then the event (as the BVP's samples end on its guard)
        keep = grid < T + dt
        ts.append(np.append(grid[keep], T + dt))
        X.append(np.column_stack([Xj[:, keep], xe]))
        G.append(np.column_stack([Gj[:, keep], Ge]))
        D.append(np.column_stack([Dj[:, keep], De]))
        x = xplus
    return OrbitSamples(True, "integrated", tuple(ts), tuple(X), tuple(G), tuple(D),
                        tuple(rates))


def segment_states(system: HybridSystem, mode: str, x0, T: float, p, n: int,
                   verify_rtol: float) -> np.ndarray:
    """States of ``mode``'s flow from ``x0`` at ``n`` equally spaced times in ``[0, T]``.

    One row per time, both ends included (CVODES, as in :func:`integrate_orbit`).

    Raises
    ------
    ArithmeticError
        The integration failed (its message says why).
    """
    tools = _tools(system, mode, n, cvodes_rtol(verify_rtol))
    try:
        with np.errstate(all="ignore"):
            xs = tools.states(np.asarray(x0, float).ravel(), np.asarray(p, float).ravel(),
                              float(T)).T
    except RuntimeError as exc:
        raise ArithmeticError(str(exc).strip().splitlines()[-1]) from None
    if not np.all(np.isfinite(xs)):
        raise ArithmeticError("non-finite states")
    return xs


def guard_firing(g: np.ndarray, scheduled: bool, tol: float) -> tuple[int, float] | None:
    """Where ``direction * guard`` samples ``g`` fire inside a segment, and by how much.

    A guard fires where its samples go from ``<= 0`` to ``> tol``. The final
    crossing of the scheduled guard is its event (its last sample is left out);
    a guard starting on zero (``|g[0]| <= tol``) and moving in its direction (a
    self-transition with the identity reset) cannot fire before it is back on
    its non-firing side. Returns ``(index, margin)``: the first sample after the
    crossing and the largest value from there, or ``None``.
    """
    g = np.asarray(g, float)
    if scheduled:
        g = g[:-1]
    if not len(g):
        return None
    if abs(g[0]) <= tol:
        back = np.nonzero(g[1:] <= 0)[0]
        first = back[0] + 1 if len(back) else len(g)
        g = np.concatenate([g[:1], np.minimum(g[1:first], 0.0), g[first:]])
    fired = np.nonzero((g[:-1] <= 0) & (g[1:] > tol))[0]
    if not len(fired):
        return None
    i = int(fired[0]) + 1
    return i, float(np.max(g[i:]))


def verify_orbit(system: HybridSystem, bvp: ShootingBVP, w, p,
                 opt: SolveOptions, prior: tuple[float, ...] = ()) -> Admissibility:
    """Admissibility of the orbit ``w`` from its independent integration (:func:`integrate_orbit`).

    The integrated orbit must follow the schedule: no guard (or terminal
    condition) of a mode fires inside its segment, the scheduled guard is
    crossed in its direction at the segment's end, and the domain holds at
    every sample (``opt.dense_points`` per segment); else it follows another
    event sequence (``SEQUENCE``) or leaves its domain (``DOMAIN``). The error
    estimate of segment ``j`` is the max-norm distance between the integrated
    end and the BVP's. ``prior``: segment errors of an earlier check, kept in a
    failure.
    """
    from edubot_opt.orbit.solve import Admissibility, AdmissibilityStatus

    sch = bvp.schedule
    P = bvp.nlp_params(p, 0.0 if bvp.energy else None)
    ends = np.asarray(bvp.ends(w, P)).T
    orbit = integrate_orbit(bvp, w, P, opt.dense_points, opt.verify_rtol)
    seq = AdmissibilityStatus.SEQUENCE
    if not orbit.success:
        return Admissibility(False, f"{orbit.message} (the orbit from z0 in {sch.word})", None,
                             math.nan, prior, status=seq)
    errs = []
    for j, m in enumerate(sch.modes):
        tr = sch.transitions[j + 1]
        names = [t.name for t in system.transitions_from(m)] + [t.name for t in system.terminals]
        Gj = orbit.G[j]
        # a guard fires only where it exceeds domain_tol after its start
        maybe = (np.max(Gj[:, 1:], axis=1) > opt.domain_tol if Gj.shape[1] > 1
                 else np.zeros(len(names), bool))
        for k in np.nonzero(maybe)[0]:
            name = names[k]
            hit = guard_firing(Gj[k], name == tr.name, opt.domain_tol)
            if hit is not None:
                i, val = hit
                t = float(orbit.times[j][i])
                what = "its scheduled event" if name == tr.name else "the guard of"
                return Admissibility(
                    False, f"segment {j} ({m}): the adaptive integration of the orbit from z0 "
                    f"fires {what} {name} {t:.6g} s into the segment (margin {val:.3g}): it "
                    f"does not follow {sch.word}", j, math.nan, prior, status=seq, guard=name,
                    margin=val)
        if not orbit.rates[j] > 0:
            return Admissibility(
                False, f"segment {j} ({m}): the adaptive integration of the orbit from z0 does "
                f"not cross the guard of {tr.name} in its direction at the segment's end (rate "
                f"{orbit.rates[j]:.3g}): it does not follow {sch.word}", j, math.nan, prior,
                status=seq, guard=tr.name, margin=orbit.rates[j])
        D = orbit.D[j]
        if D.size and float(np.min(D)) < -opt.domain_tol:
            dmin = float(np.min(D))
            return Admissibility(False, f"segment {j} ({m}): domain condition violated in the "
                                 f"adaptive integration ({dmin:.3g})", j,
                                 status=AdmissibilityStatus.DOMAIN, margin=dmin)
        errs.append(float(np.max(np.abs(orbit.X[j][:, -1] - ends[j]))))
    return Admissibility(True, "all segments admissible", None, float(max(errs)), tuple(errs))


@dataclass(frozen=True)
class ScheduledReturn:
    """One return of :func:`scheduled_return`.

    Attributes
    ----------
    success, message
        Whether the flow from ``q`` followed the schedule to its last event (else why not).
    q
        Chart coordinates of the return (after the section symmetry of a mirrored
        schedule); ``None`` on failure.
    durations
        The segment durations of this return (event to event).
    """

    success: bool
    message: str
    q: np.ndarray | None = None
    durations: np.ndarray | None = None


#: Newton iterations on an event time before :func:`scheduled_return` gives up
EVENT_NEWTON = 12


def scheduled_return(bvp: ShootingBVP, p, q, durations, n: int, verify_rtol: float,
                     domain_tol: float) -> ScheduledReturn:
    """The return map from chart point ``q`` along ``bvp``'s event schedule, by CVODES.

    A simulation that knows which events come next: ``q`` is lifted onto the
    section, the schedule's first reset applied, and each segment integrated
    (:func:`mode_flow`, ``n`` samples) over a duration estimate and then to its
    scheduled event by Newton iterations on the event time (each a short CVODES
    integration), to rounding. Every guard, terminal and domain condition of the
    mode is checked on the samples before the event and at it, with the rules of
    :func:`verify_orbit`; where the flow leaves the schedule (another guard fires,
    the scheduled one is not crossed, the domain is left, the integration fails)
    the result is a failure that says so, and the caller falls back on the
    event-driven simulator. The end state of the last segment is mirrored (a
    ``symmetry``-closed schedule) and charted, as
    :class:`~edubot_opt.sim.returnmap.ReturnMap` does.

    Parameters
    ----------
    bvp
        The BVP whose schedule is followed (its durations are not used).
    p
        Model parameters.
    q
        Chart coordinates of the start.
    durations
        Duration estimates per segment (e.g. the gait's, or the previous return's).
    n
        Samples per segment.
    verify_rtol, domain_tol
        As in :class:`~edubot_opt.orbit.solve.SolveOptions`.
    """
    system, sch = bvp.system, bvp.schedule
    reltol = cvodes_rtol(verify_rtol)
    p = np.asarray(p, float).ravel()
    T = np.asarray(durations, float).ravel().copy()
    if sch.zero_segments:
        return ScheduledReturn(False, "the schedule has zero-duration segments")
    tr0 = sch.transitions[0]
    z0 = np.asarray(system.function("lift")(q, p)).ravel()
    g0 = float(np.asarray(system.guard(tr0.source, tr0.name)(z0, p)).ravel()[0])
    if not abs(g0) <= domain_tol:
        return ScheduledReturn(False, f"the lifted start is not on the guard of {tr0.name}")
    x = _tools(system, tr0.source, n, reltol).reset(tr0.name)(z0, p)[0]
    x_end = x
    for j, m in enumerate(sch.modes):
        tools = _tools(system, m, n, reltol)
        tr = sch.transitions[j + 1]
        names = [t.name for t in system.transitions_from(m)] + [t.name for t in system.terminals]
        for _ in range(3):  # re-sampled when the event is more than a grid spacing away
            try:
                with np.errstate(all="ignore"):
                    Xj = tools.states(x, p, float(T[j]))
            except RuntimeError:
                return ScheduledReturn(False, f"segment {j} ({m}): the integration failed")
            xe, shift = Xj[:, -1], 0.0
            for _ in range(EVENT_NEWTON):
                rate, dt, _, Ge, De, xplus = tools.event(tr.name)(xe, p)
                rate, dt = float(rate[0]), float(dt[0])
                if not (rate > 0 and math.isfinite(dt)):
                    return ScheduledReturn(False, f"segment {j} ({m}): the guard of {tr.name} "
                                           "is not crossed in its direction")
                if abs(dt) <= 4 * np.finfo(float).eps * max(1.0, float(T[j])):
                    break
                try:
                    with np.errstate(all="ignore"):
                        # the segment's own integrator (nothing more to build)
                        xe = tools.states(xe, p, dt)[:, -1]
                except RuntimeError:
                    return ScheduledReturn(False, f"segment {j} ({m}): the integration failed")
                shift += dt
            else:
                return ScheduledReturn(False, f"segment {j} ({m}): the event time of "
                                       f"{tr.name} did not converge")
            if T[j] + shift <= 0:
                return ScheduledReturn(False, f"segment {j} ({m}): no event after the start")
            spacing = T[j] / (n - 1)
            T[j] += shift
            if abs(shift) <= spacing:
                break
        else:
            return ScheduledReturn(False, f"segment {j} ({m}): the event time of {tr.name} "
                                   "kept moving")
        if not np.all(np.isfinite(Xj)) or not np.all(np.isfinite(xe)):
            return ScheduledReturn(False, f"segment {j} ({m}): non-finite states")
        keep = np.linspace(0.0, T[j] - shift, n) < T[j]
        Gj, Dj = tools.checks(Xj, np.tile(p, n))
        Gj = np.column_stack([Gj.reshape(n, -1).T[:, keep], Ge])
        Dj = np.column_stack([Dj.reshape(n, -1).T[:, keep], De])
        for k, name in enumerate(names):
            if guard_firing(Gj[k], name == tr.name, domain_tol) is not None:
                return ScheduledReturn(False, f"segment {j} ({m}): {name} fires inside the "
                                       "segment")
        if Dj.size and float(np.min(Dj)) < -domain_tol:
            return ScheduledReturn(False, f"segment {j} ({m}): the domain is left")
        x_end, x = xe, xplus
    if bvp.options.closing == "symmetry":
        x_end = np.asarray(system.function("symmetry")(x_end, p)).ravel()
    q_next = np.asarray(system.function("chart")(x_end, p)).ravel()
    return ScheduledReturn(True, "returned along the schedule", q_next, T)
