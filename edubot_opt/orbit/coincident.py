"""Periodic orbits with coincident events and their one-sided Floquet analysis.

A word such as ``"TD1+TD2 MC1+MC2 LO1+LO2 TD2"`` (see
:class:`~edubot_opt.orbit.transcription.Schedule`) has events that fire at the
same state: the segments between them have duration 0. Each coincidence is one
condition more than the shooting problem has unknowns, so such an orbit exists
only where a symmetry makes the conditions consistent (EduBot's vertical hop at
``k1 = k2``, ``B1 = B2``: on ``th = thd = 0`` both legs always move together).
:func:`solve_coincident` solves the overdetermined, consistent system by
Gauss-Newton and reports ``INCONSISTENT`` when the least-squares residual stalls
above the tolerance (no orbit with these coincidences).

Where events coincide the return map is not differentiable. Near the orbit a
perturbation ``dq`` separates each coincident group into one order, decided to
first order by the event-time shifts ``dt_k = -g_k' dx / (g_k' f)`` (the
earliest fires first; for the section's own group the state lies on the first
event's guard and the others must still lie ahead). For every order the map is
smooth and its Jacobian is the saltation product of that order (the saltation
matrix of a later event of a group evaluated at the same state, with the
vector fields of the modes before and after it), with the section lift taken
on the first event's guard (:func:`~edubot_opt.orbit.floquet.guard_lift_jacobian`)
and the final projection onto the guard of the touchdown that fires first.
Locally the return map is the continuous, piecewise-linear map
``F(dq) = J_order(dq) dq`` (:class:`OneSidedFloquet`).

Stability of a fixed point of such a map is decided by ``F``, not by any single
Jacobian: :class:`OneSidedFloquet` reports each order's Jacobian and
multipliers, the cone of directions where it occurs, and the growth exponents
of ``F`` itself (see :attr:`OneSidedFloquet.verdict`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum

import casadi as ca
import numpy as np
import scipy.optimize

from edubot_opt.core.errors import ModelError
from edubot_opt.core.jsonio import multipliers_json
from edubot_opt.core.options import check_range
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.orbit.floquet import _flow_jacobians, _sorted, guard_lift_jacobian
from edubot_opt.orbit.transcription import (
    GuessTrajectory,
    Schedule,
    ShootingBVP,
    TranscriptionOptions,
    choose_nodes,
)
from edubot_opt.sim.simulate import SimOptions, SimStatus, simulate

__all__ = [
    "CoincidentOptions", "CoincidentStatus", "CoincidentGait", "solve_coincident",
    "OneSidedJacobian", "OneSidedFloquet", "StabilityVerdict", "one_sided_floquet",
]


class CoincidentStatus(str, Enum):
    """How :func:`solve_coincident` ended."""

    SUCCESS = "success"  #: converged and confirmed by simulation
    NOT_CONVERGED = "not_converged"  #: Gauss-Newton ran out of iterations
    #: the least-squares residual stalls above the tolerance: no orbit has these coincidences
    INCONSISTENT = "inconsistent"
    NOT_CONFIRMED = "not_confirmed"  #: the simulation from the orbit does not follow it


class StabilityVerdict(str, Enum):
    """Stability of the piecewise-linear return map at a coincident fixed point."""

    STABLE = "stable"  #: every growth exponent of ``F`` below ``-neutral_tol``
    NEUTRAL = "neutral"  #: the largest exponent within ``neutral_tol`` of 0
    UNSTABLE = "unstable"  #: an exponent above ``neutral_tol``


@dataclass(frozen=True)
class CoincidentOptions:
    """Options of :func:`solve_coincident` and :func:`one_sided_floquet`.

    Attributes
    ----------
    tol
        Largest accepted residual of the BVP (every row, the coincidences included).
    max_iter
        Gauss-Newton iterations.
    verify_rtol
        Relative tolerance of the confirming simulation.
    error_tol
        Largest accepted distance between the BVP's and the simulation's section state.
    directions, iterations
        Sampled directions (uniform on the unit circle or sphere) that locate the
        cones of the orders; the growth exponents iterate the piecewise-linear
        map ``iterations`` times from 30 of them (each: the mean log growth over
        the second half).
    neutral_tol
        Exponents within this of 0 count as neutral.
    """

    tol: float = 1e-12
    max_iter: int = 40
    verify_rtol: float = 1e-12
    error_tol: float = 1e-8
    directions: int = 20000
    iterations: int = 300
    neutral_tol: float = 1e-3

    def __post_init__(self) -> None:
        o = "CoincidentOptions"
        check_range(o, "tol", self.tol, 0.0, 1e-3, lower_strict=True)
        check_range(o, "max_iter", self.max_iter, 1, 10_000, integer=True)
        check_range(o, "verify_rtol", self.verify_rtol, 1e-15, 1e-6)
        check_range(o, "error_tol", self.error_tol, 0.0, 1.0, lower_strict=True)
        check_range(o, "directions", self.directions, 4, 10**6, integer=True)
        check_range(o, "iterations", self.iterations, 10, 10**6, integer=True)
        check_range(o, "neutral_tol", self.neutral_tol, 0.0, 1.0, lower_strict=True)


@dataclass(frozen=True)
class CoincidentGait:
    """A periodic orbit whose word has coincident events (see :func:`solve_coincident`).

    Attributes
    ----------
    success, status, message
        Converged, residual within tolerance and confirmed by simulation.
    system, bvp, params, w
        The model, the shooting BVP of the word, parameters and decision vector.
    z0, q0
        Section state and its chart coordinates.
    durations, period
        Segment durations (0 on the zero segments) and their sum.
    residual
        Largest violation of any BVP row (coincidence rows included).
    iterations
        Gauss-Newton iterations.
    error_estimate
        Distance between the BVP's end state and the confirming simulation's.
    simulated_word
        Events of the confirming simulation (coincident events in the
        simulator's order).
    energy
        Energy target (conservative models) or ``None``.
    """

    success: bool
    status: CoincidentStatus
    message: str
    system: HybridSystem
    bvp: ShootingBVP
    params: np.ndarray
    w: np.ndarray
    z0: np.ndarray
    q0: np.ndarray
    durations: np.ndarray
    period: float
    residual: float
    iterations: int
    error_estimate: float = math.nan
    simulated_word: tuple[str, ...] = ()
    energy: float | None = None
    options: CoincidentOptions = field(default_factory=CoincidentOptions)

    @property
    def word(self) -> str:
        return self.bvp.schedule.word

    def one_sided(self) -> OneSidedFloquet:
        """The one-sided Floquet analysis (:func:`one_sided_floquet`)."""
        return one_sided_floquet(self)

    def to_dict(self) -> dict:
        """JSON-ready summary (with the one-sided analysis when successful)."""
        d = {
            "success": bool(self.success), "status": self.status.value, "message": self.message,
            "model": self.system.name, "parameters": self.system.param_dict(self.params),
            "sequence": self.word,
            "section": dict(zip(self.system.require_section().chart_names,
                                map(float, self.q0), strict=True)),
            "durations": [float(t) for t in self.durations], "period": float(self.period),
            "residual": float(self.residual), "error_estimate": float(self.error_estimate),
        }
        if self.energy is not None:
            d["energy"] = float(self.energy)
        if self.success:
            d["one_sided"] = self.one_sided().to_dict()
        return d


def _guess(schedule: Schedule, sim) -> GuessTrajectory:
    """Guess from a simulation whose events match ``schedule`` group by group.

    The simulator fires coincident events in its own order and may end on the
    other section event of a coincident landing, so names are compared as sets
    per group and the closing event only as a section crossing.
    """
    ev = sim.events
    n = len(schedule.events)
    groups = schedule.groups
    if len(ev) < n:
        raise ModelError(f"the simulation has {len(ev)} events, the word {schedule.word} {n}")
    for g in groups[:-1]:
        want = sorted(schedule.events[k] for k in g)
        got = sorted(ev[k].name for k in g)
        if want != got:
            raise ModelError(f"the simulation's events {' '.join(e.name for e in ev)} do not "
                             f"follow {schedule.word}")
    if not ev[n - 1].section:
        raise ModelError(f"the simulation's event {n - 1} ({ev[n - 1].name}) is not a "
                         "section crossing")
    T = np.array([0.0 if j in schedule.zero_segments else ev[j + 1].time - ev[j].time
                  for j in range(schedule.n_segments)])
    segs = []
    for j in range(schedule.n_segments):
        t0, t1 = ev[j].time, ev[j + 1].time
        inside = (sim.t > t0) & (sim.t < t1)
        segs.append((np.concatenate([[0.0], sim.t[inside] - t0, [max(t1 - t0, 0.0)]]),
                     np.vstack([ev[j].state_after, sim.x[inside], ev[j + 1].state_before])))

    def state(j: int, t: float) -> np.ndarray:
        ts, xs = segs[j]
        return np.array([np.interp(t, ts, xs[:, i]) for i in range(xs.shape[1])])

    return GuessTrajectory(ev[0].state_before.copy(), T, state)


def _gn_function(bvp: ShootingBVP) -> ca.Function:
    def build():
        w, P = bvp.unknowns, bvp.params
        return ca.Function("coincident_gn", [w, P], [bvp.g, ca.jacobian(bvp.g, w)])

    return bvp.cache.get(("coincident", "gauss_newton"), build)


def solve_coincident(
    system: HybridSystem,
    params: Sequence[float] | Mapping[str, float],
    sequence: str | Sequence[str],
    q_guess: Sequence[float],
    *,
    energy: float | None = None,
    energy_output: str = "E",
    transcription: TranscriptionOptions | None = None,
    options: CoincidentOptions | None = None,
) -> CoincidentGait:
    """Solve a periodic orbit whose word has coincident events (``a+b``).

    Parameters
    ----------
    system
        Hybrid system with a section.
    params
        Parameter vector or mapping.
    sequence
        The word, coincident events joined by ``+`` (e.g. ``"TD1+TD2 MC1+MC2 LO1+LO2 TD2"``).
    q_guess
        Chart coordinates of a nearby section state; the simulation from it
        gives the guess and must follow the word (coincident events in any order).
    energy, energy_output
        Conservative models: the energy of the orbit and the conserved output.
    transcription, options
        :class:`~edubot_opt.orbit.transcription.TranscriptionOptions`, :class:`CoincidentOptions`.

    Returns
    -------
    CoincidentGait

    Notes
    -----
    Unknowns are the BVP's decision vector without the zero durations; the
    equations are every BVP row, so there is one equation more than unknowns
    per coincidence. Gauss-Newton (least-squares steps, halved until the
    residual falls) converges quadratically to a solution of a consistent
    system with a full-rank Jacobian; on an inconsistent one it stalls at the
    least-squares residual.
    """
    opt = options or CoincidentOptions()
    tr_opt = transcription or TranscriptionOptions()
    p = system.param_vector(params) if isinstance(params, Mapping) else np.asarray(params, float)
    sch = Schedule.from_sequence(system, sequence, tr_opt.closing)
    sec = system.require_section()
    en = energy_output if energy is not None else None
    x0 = np.asarray(system.function("lift")(np.asarray(q_guess, float), p)).ravel()
    n_cross = sum((t.source, t.name) in sec.transitions for t in sch.transitions[1:])
    sim = simulate(system, x0, sec.pre_mode, p, section_crossings=n_cross,
                   options=SimOptions(rtol=1e-10, atol=1e-12, t_max=10.0))
    guess = _guess(sch, sim)
    nodes = choose_nodes(system, sch.modes, guess, p, tr_opt, en)
    bvp = ShootingBVP(system, sequence, tr_opt, en, nodes)
    P = bvp.nlp_params(p, energy)
    w = bvp.pack_guess(guess)
    L = bvp.layout
    fixed = [L.i_T.start + j for j in sch.zero_segments]
    w[fixed] = 0.0
    free = np.setdiff1d(np.arange(L.size), fixed)
    f = _gn_function(bvp)
    g, it, status = None, 0, CoincidentStatus.NOT_CONVERGED
    for it in range(opt.max_iter + 1):
        gv, Jv = (np.asarray(a) for a in f(w, P))
        g = gv.ravel()
        res = float(np.max(np.abs(g)))
        if res <= opt.tol:
            status = CoincidentStatus.SUCCESS
            break
        if it == opt.max_iter:
            break
        dx = np.linalg.lstsq(Jv[:, free], -g, rcond=None)[0]
        # a consistent system's residual falls to rounding; a stalled least-squares
        # step (no decrease of the 2-norm) means the coincidences cannot all hold
        n0, step, accepted = float(np.linalg.norm(g)), 1.0, False
        while step > 1e-6:
            wt = w.copy()
            wt[free] += step * dx
            gt = np.asarray(f(wt, P)[0]).ravel()
            with np.errstate(over="ignore"):  # a trial step far off may overflow: rejected
                smaller = bool(np.all(np.isfinite(gt)) and np.linalg.norm(gt) < n0)
            if smaller:
                w, accepted = wt, True
                break
            step /= 2
        if not accepted:
            status = CoincidentStatus.INCONSISTENT
            break
    res = float(np.max(np.abs(g)))
    parts = bvp.unpack(w)
    q0 = np.asarray(system.function("chart")(parts["z0"], p)).ravel()
    common = dict(system=system, bvp=bvp, params=p, w=w, z0=parts["z0"], q0=q0,
                  durations=parts["T"], period=float(np.sum(parts["T"])), residual=res,
                  iterations=it, energy=energy, options=opt)
    if status is not CoincidentStatus.SUCCESS:
        worst = bvp.g_labels[int(np.argmax(np.abs(g)))]
        why = ("the least-squares residual stalls" if status is CoincidentStatus.INCONSISTENT
               else f"no convergence in {opt.max_iter} iterations")
        msg = (f"{why} at {res:.3g} > {opt.tol:g} (largest in {worst}): no periodic orbit "
               f"with the word {sch.word} here")
        return CoincidentGait(False, status, msg, **common)
    # confirmation: the adaptive simulator from z0 must fire the word's events
    # (each coincident group at one instant) and return to the BVP's end state
    sim = simulate(system, parts["z0"], sec.pre_mode, p, section_crossings=n_cross,
                   options=SimOptions(rtol=opt.verify_rtol, atol=opt.verify_rtol * 1e-2,
                                      t_max=10 * max(common["period"], 1e-3)))
    names = tuple(e.name for e in sim.events)
    try:
        if sim.status is not SimStatus.COMPLETED:
            raise ModelError(sim.message)
        _guess(sch, sim)
    except ModelError as exc:
        return CoincidentGait(False, CoincidentStatus.NOT_CONFIRMED,
                              f"the simulation of the orbit does not follow {sch.word}: {exc}",
                              simulated_word=names, **common)
    x_end = np.asarray(bvp.ends(w, P))[:, -1]
    err = float(np.max(np.abs(sim.events[len(sch.events) - 1].state_before - x_end)))
    t_bvp = np.concatenate([[0.0], np.cumsum(parts["T"])])
    t_err = float(np.max(np.abs(np.array([e.time for e in sim.events[:len(t_bvp)]]) - t_bvp)))
    if max(err, t_err) > opt.error_tol:
        return CoincidentGait(False, CoincidentStatus.NOT_CONFIRMED,
                              f"the simulation ends {err:.3g} from the BVP's end state, its "
                              f"events {t_err:.3g} s from the BVP's (> {opt.error_tol:g})",
                              error_estimate=err, simulated_word=names, **common)
    return CoincidentGait(True, CoincidentStatus.SUCCESS,
                          f"converged (residual {res:.3g}) and confirmed by simulation",
                          error_estimate=max(err, t_err), simulated_word=names, **common)


# ------------------------------------------------------------- one-sided Floquet
@dataclass(frozen=True)
class OneSidedJacobian:
    """The return map's Jacobian for one order of the coincident events.

    Attributes
    ----------
    order
        The half-stride word in this order (the events a simulation from a
        perturbation in :attr:`fraction`'s cone records), closing touchdown included.
    jacobian
        ``d x d`` in chart coordinates.
    reduced
        The map on the energy level (conservative models; the chart coordinates
        other than the one the energy fixes) or ``jacobian``.
    multipliers
        Eigenvalues of :attr:`reduced` (sorted by decreasing modulus).
    fraction
        Share of the sampled directions (on the energy level for conservative
        models) where this order occurs; 0: it occurs nowhere.
    direction
        A sampled direction of its cone with the largest event-time margin (``None``
        if it does not occur).
    """

    order: str
    jacobian: np.ndarray
    reduced: np.ndarray
    multipliers: np.ndarray
    fraction: float
    direction: np.ndarray | None = None

    @property
    def occurs(self) -> bool:
        return self.fraction > 0

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.multipliers)))

    def to_dict(self) -> dict:
        return {"order": self.order, "multipliers": multipliers_json(self.multipliers),
                "spectral_radius": self.spectral_radius, "fraction": self.fraction,
                "occurs": self.occurs}


@dataclass(frozen=True)
class OneSidedFloquet:
    """One-sided Jacobians of a coincident fixed point and the stability of ``F``.

    ``F(dq) = J_order(dq) dq`` is continuous and positively homogeneous, so its
    fixed point 0 is asymptotically stable iff every invariant set of the
    direction map ``dq / |dq|`` has a negative growth exponent. Checked:

    * ``exponents``: the mean log growth of ``F`` along the sets reached by
      forward iteration (attracting sets of the direction map) and, with the
      sign reversed, of ``F^-1`` (repelling sets), from :attr:`CoincidentOptions.directions`
      directions each, plus ``log |l|`` of every eigenvector common to all
      one-sided Jacobians (an invariant line, e.g. the vertical hop's heave).
      For a two-dimensional map (the energy level of a conservative model)
      this covers every invariant set of the circle homeomorphism; with a
      common invariant line it covers the three-dimensional map too.
    * sufficient, not necessary: ``quadratic_bound`` < 1, a common quadratic
      norm contracted by every occurring Jacobian (stable under any switching).
    * necessary only for arbitrary switching, not for ``F``: ``pair_radius``,
      the largest ``rho(J_a J_b)^(1/2)`` over occurring orders.

    No single Jacobian's multipliers decide stability.
    """

    orders: tuple[OneSidedJacobian, ...]
    exponents: tuple[float, ...]
    common_multipliers: tuple[complex, ...]
    quadratic_bound: float
    pair_radius: float
    verdict: StabilityVerdict
    message: str
    energy_level: bool
    #: ``dq -> (order word, time gap)``: the order a perturbation of the section state
    #: follows to first order, and its smallest event-time gap relative to ``|dq|``
    classify: object = field(default=None, repr=False, compare=False)

    @property
    def success(self) -> bool:
        return True

    @property
    def status(self) -> StabilityVerdict:
        return self.verdict

    @property
    def stable(self) -> bool:
        return self.verdict is StabilityVerdict.STABLE

    @property
    def occurring(self) -> tuple[OneSidedJacobian, ...]:
        return tuple(o for o in self.orders if o.occurs)

    @property
    def growth_exponent(self) -> float:
        return float(max(self.exponents))

    def order(self, word: str) -> OneSidedJacobian:
        for o in self.orders:
            if o.order == word:
                return o
        raise KeyError(word)

    def to_dict(self) -> dict:
        return {"orders": [o.to_dict() for o in self.orders],
                "growth_exponents": list(self.exponents),
                "common_multipliers": multipliers_json(self.common_multipliers),
                "quadratic_bound": self.quadratic_bound, "pair_radius": self.pair_radius,
                "verdict": self.verdict.value, "stable": self.stable, "message": self.message}


class _Linearisation:
    """The orbit's pieces, evaluated once: flow Jacobians per segment, the
    saltation product of every order of every group, the first-order
    event-time shift rows ``-g_k' / (g_k' f)``, the one-sided lifts and the
    closing projections. Classifying a perturbation is then plain numpy.
    """

    def __init__(self, gait: CoincidentGait) -> None:
        sys_, bvp, p = gait.system, gait.bvp, gait.params
        self.sch = sch = bvp.schedule
        sec = sys_.require_section()
        P = bvp.nlp_params(p, gait.energy)
        L = bvp.layout
        phi = _flow_jacobians(bvp)
        ends = np.asarray(bvp.ends(gait.w, P))
        nx = sys_.nx
        self.Phi = []
        for j, m in enumerate(sch.modes):
            M = np.eye(nx)
            for k in range(L.nodes[j]):
                M = np.asarray(phi[m](L.X(gait.w, j, k), float(gait.durations[j]) / L.nodes[j],
                                      p)) @ M
            self.Phi.append(M)

        def rhs(m, x):
            return np.asarray(sys_.vector_field(m)(x, p)).ravel()

        def shift_row(m, n, x):
            _, dg, _ = sys_.function("event_jacobians", m, n)(x, p)
            dg = np.asarray(dg, float).ravel()
            return -dg / float(dg @ rhs(m, x))

        groups = sch.groups
        self.inner = groups[:-1]
        self.names, self.shift, self.product = [], [], []
        for grp in self.inner:
            k = grp[0]
            x, m = (gait.z0, sec.pre_mode) if k == 0 else (ends[:, k - 1], sch.modes[k - 1])
            names = [sch.events[i] for i in grp]
            self.names.append(names)
            self.shift.append(np.array([shift_row(m, n, x) for n in names]))
            prods = {}
            for perm in itertools.permutations(names):
                xx, mm, M = x, m, np.eye(nx)
                for n in perm:
                    tr = sys_.transition(mm, n)
                    Rx, dg, xp = (np.asarray(a) for a in
                                  sys_.function("event_jacobians", mm, n)(xx, p))
                    dg, xp = dg.ravel(), xp.ravel()
                    fm, fp = rhs(mm, xx), rhs(tr.target, xp)
                    M = (Rx + np.outer(fp - Rx @ fm, dg) / float(dg @ fm)) @ M
                    xx, mm = xp, tr.target
                prods[perm] = M
            self.product.append(prods)
        self.lift = {n: guard_lift_jacobian(sys_, gait.z0, p, sec.pre_mode, n)
                     for n in self.names[0] if (sec.pre_mode, n) in sec.transitions}
        last = sch.transitions[-1]
        x_end = ends[:, -1]
        tol = 1e-8 * max(1.0, float(np.max(np.abs(x_end))))
        # touchdowns that fire at the end state: the first of them ends the half-stride
        self.end_names = [t.name for t in sys_.transitions_from(last.source)
                          if (last.source, t.name) in sec.transitions
                          and abs(float(sys_.guard(last.source, t.name)(x_end, p))) <= tol]
        self.end_shift = np.array([shift_row(last.source, n, x_end) for n in self.end_names])
        f_end = rhs(last.source, x_end)
        S = (np.asarray(sys_.function("symmetry_jacobian")(x_end, p)[0])
             if bvp.options.closing == "symmetry" else np.eye(nx))
        C = np.asarray(sys_.function("chart_jacobian")(gait.z0, p))
        self.out = {n: C @ S @ (np.eye(nx) + np.outer(f_end, r))
                    for n, r in zip(self.end_names, self.end_shift, strict=True)}


def _orders(lin: _Linearisation):
    """Every order: a permutation per group and the first closing touchdown."""
    choices = []
    for gi, names in enumerate(lin.names):
        perms = list(itertools.permutations(names))
        if gi == 0:  # the section group starts with a section event (a piece of the lift)
            perms = [q for q in perms if q[0] in lin.lift]
        choices.append(perms)
    choices.append([(n,) for n in lin.end_names])
    return list(itertools.product(*choices))


def _jacobian(lin: _Linearisation, order) -> np.ndarray:
    X = lin.lift[order[0][0]]
    for gi, grp in enumerate(lin.inner):
        X = lin.Phi[grp[-1]] @ lin.product[gi][order[gi]] @ X
    return lin.out[order[-1][0]] @ X


def _classify(lin: _Linearisation, dq) -> tuple[tuple, float]:
    """The order a perturbation ``dq`` follows (to first order) and its smallest time gap.

    The time gap is relative to ``|dq|``; near 0 the direction is on a boundary
    between cones (where both sides' maps agree).
    """
    names0 = lin.names[0]
    best = None
    for first, Lf in lin.lift.items():
        dx = Lf @ dq
        dt = lin.shift[0] @ dx
        i = names0.index(first)
        dt[i] = 0.0  # on the first guard by construction; the others still ahead
        others = np.delete(dt, i)
        score = float(np.min(others)) if len(others) else math.inf
        if best is None or score > best[0]:
            best = (score, dx, dt)
    score, dx, dt = best
    scale = max(float(np.linalg.norm(dq)), 1e-300)
    order, gap = [], score / scale
    for gi, grp in enumerate(lin.inner):
        names = lin.names[gi]
        if gi:
            dt = lin.shift[gi] @ dx
        idx = np.argsort(dt, kind="stable")
        if len(dt) > 1:
            gap = min(gap, float(np.min(np.diff(dt[idx]))) / scale)
        perm = tuple(names[i] for i in idx)
        order.append(perm)
        dx = lin.Phi[grp[-1]] @ lin.product[gi][perm] @ dx
    dt = lin.end_shift @ dx
    idx = np.argsort(dt, kind="stable")
    if len(dt) > 1:
        gap = min(gap, float(np.min(np.diff(dt[idx]))) / scale)
    order.append((lin.end_names[idx[0]],))
    return tuple(order), gap


def _word(order) -> str:
    return " ".join(n for grp in order for n in grp)


def _quadratic_bound(mats) -> float:
    """``min_P max_i ||P^(1/2) A_i P^(-1/2)||_2`` over Cholesky factors (Nelder-Mead)."""
    d = mats[0].shape[0]
    il = np.tril_indices(d)

    def bound(v):
        Lc = np.zeros((d, d))
        Lc[il] = v
        Lc[np.diag_indices(d)] = np.exp(np.diag(Lc))
        Linv = np.linalg.inv(Lc)
        return max(np.linalg.norm(Lc.T @ A @ Linv.T, 2) for A in mats)

    v0 = np.zeros(len(il[0]))
    best = bound(v0)
    for _ in range(3):
        r = scipy.optimize.minimize(bound, v0, method="Nelder-Mead",
                                    options={"maxiter": 4000, "xatol": 1e-10, "fatol": 1e-12})
        v0 = r.x
        best = min(best, float(r.fun))
    return best


def one_sided_floquet(gait: CoincidentGait) -> OneSidedFloquet:
    """One-sided Jacobians of a coincident fixed point and the stability of ``F``.

    See :class:`OneSidedFloquet` for what is checked.
    """
    if not gait.success:
        raise ModelError(f"no one-sided analysis of a failed orbit: {gait.message}")
    opt = gait.options
    lin = _Linearisation(gait)
    sys_ = gait.system
    sec = sys_.require_section()
    d = len(gait.q0)
    orders = _orders(lin)
    J = {o: _jacobian(lin, o) for o in orders}
    # conservative: the energy level, parametrised by the chart coordinates other than
    # the one the energy gradient weighs most (one-sided: the lift differs by side)
    energy_level = gait.bvp.energy is not None
    keep = np.arange(d)
    level = {}
    if energy_level:
        out = sys_.output(sec.pre_mode, gait.bvp.energy)
        gx = np.asarray(ca.Function("gE", [sys_.x, sys_.p],
                                    [ca.gradient(out(sys_.x, sys_.p), sys_.x)])(
            gait.z0, gait.params)).ravel()
        gq = {n: lin.lift[n].T @ gx for n in lin.lift}
        # the coordinate the energy fixes must be one where every side's gradient agrees
        # (EduBot: hd; the th entry changes sign with the side of the kinked section)
        G = np.array(list(gq.values()))
        agree = np.all(np.abs(G - G[0]) <= 1e-9 * np.max(np.abs(G)), axis=0)
        i_fix = int(np.argmax(np.where(agree, np.abs(G[0]), -1.0)))
        keep = np.delete(np.arange(d), i_fix)
        for n, gv in gq.items():
            B = np.zeros((d, d - 1))
            B[keep, np.arange(d - 1)] = 1.0
            B[i_fix] = -gv[keep] / gv[i_fix]
            level[n] = B
    reduced = {o: (J[o][keep] @ level[o[0][0]] if energy_level else J[o]) for o in orders}

    # sample directions: unit vectors (on the energy level: in the kept coordinates)
    n_dir = opt.directions
    dim = d - 1 if energy_level else d
    rng = np.random.default_rng(0)
    if dim == 2:
        ang = (np.arange(n_dir) + 0.5) * 2 * np.pi / n_dir
        R = np.column_stack([np.cos(ang), np.sin(ang)])
    else:
        R = rng.normal(size=(n_dir, dim))
        R /= np.linalg.norm(R, axis=1, keepdims=True)

    def lift_dir(r):
        if not energy_level:
            return r
        best = None
        for n, B in level.items():
            dq = B @ r
            o, gap = _classify(lin, dq)
            if o[0][0] == n and (best is None or gap > best[1]):
                best = (dq, gap)
        return best[0] if best is not None else level[next(iter(level))] @ r

    def norm(dq):
        return float(np.linalg.norm(dq[keep]))

    counts = {o: 0 for o in orders}
    best_dir: dict = {}
    dirs = []
    for r in R:
        dq = lift_dir(r)
        dirs.append(dq)
        o, gap = _classify(lin, dq)
        counts[o] = counts.get(o, 0) + 1
        if o in J and (o not in best_dir or gap > best_dir[o][1]):
            best_dir[o] = (dq / norm(dq), gap)

    def step_fwd(dq):
        return J[_classify(lin, dq)[0]] @ dq

    inv = {o: np.linalg.inv(J[o]) for o in orders}

    def step_bwd(y):
        best = None
        for o in orders:
            x = inv[o] @ y
            oc, gap = _classify(lin, x)
            if oc == o:
                return x
            if best is None or gap > best[1]:
                best = (x, gap)
        return best[0]  # on a boundary between cones: both sides agree there

    def exponent(step, dq):
        logs = []
        for _ in range(opt.iterations):
            dq = step(dq)
            nrm = norm(dq)
            logs.append(math.log(nrm))
            dq = dq / nrm
        return float(np.mean(logs[len(logs) // 2:]))

    n_it = min(30, n_dir)  # exponents converge along the direction map: fewer starts
    starts = [dirs[i] / norm(dirs[i]) for i in range(0, n_dir, max(1, n_dir // n_it))]
    fwd = max(exponent(step_fwd, s) for s in starts)
    bwd = max(-exponent(step_bwd, s) for s in starts)
    exps = [fwd, bwd]
    # eigenvectors shared by every one-sided Jacobian: invariant lines of F
    common = []
    J0 = next(iter(J.values()))
    lam, V = np.linalg.eig(J0)
    for li, vi in zip(lam, V.T, strict=True):
        if abs(li.imag) > 1e-12:
            continue
        v = vi.real / np.linalg.norm(vi.real)
        if all(np.linalg.norm(Jo @ v - li.real * v) <= 1e-8 * max(1, np.linalg.norm(Jo))
               for Jo in J.values()):
            common.append(complex(li.real))
            if not energy_level:
                exps.append(math.log(abs(li.real)))
    total = sum(counts.values())
    one = []
    for o in orders:
        frac = counts.get(o, 0) / total
        mult = _sorted(np.linalg.eigvals(reduced[o]))
        one.append(OneSidedJacobian(_word(o), J[o], reduced[o], mult, frac,
                                    best_dir[o][0] if o in best_dir else None))
    occ = [reduced[o] for o in orders if counts.get(o, 0)]
    qb = _quadratic_bound(occ)
    pr = max(math.sqrt(float(np.max(np.abs(np.linalg.eigvals(A @ B)))))
             for A in occ for B in occ)
    top = max(exps)
    if top < -opt.neutral_tol:
        verdict = StabilityVerdict.STABLE
    elif top > opt.neutral_tol:
        verdict = StabilityVerdict.UNSTABLE
    else:
        verdict = StabilityVerdict.NEUTRAL
    where = "on the energy level " if energy_level else ""
    msg = (f"{len(occ)} of {len(orders)} orders occur {where}(cones of directions); "
           f"largest growth exponent of the piecewise-linear map {top:.4g} "
           f"(attracting sets {fwd:.4g}, repelling sets {bwd:.4g}"
           + (f", common invariant lines {', '.join(f'{c.real:.6g}' for c in common)}"
              if common else "") + f"): {verdict.value}; quadratic-norm bound {qb:.4g} "
           f"({'< 1: stable under any switching' if qb < 1 else '>= 1: inconclusive'}), "
           f"largest rho(J_a J_b)^(1/2) over occurring orders {pr:.4g}")
    def classify(dq):
        o, gap = _classify(lin, np.asarray(dq, float))
        return _word(o), gap

    return OneSidedFloquet(tuple(one), tuple(exps), tuple(common), qb, pr, verdict, msg,
                           energy_level, classify)
