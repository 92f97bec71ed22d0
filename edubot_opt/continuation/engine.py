"""Pseudo-arclength continuation of gait BVPs, with bifurcation and sequence-change events.

:func:`continue_gait` follows a solved :class:`~edubot_opt.orbit.solve.GaitSolution`
in one named parameter ``mu``. The corrector is the gait BVP plus the
arclength condition

    t_w . (w - w_pred) + t_mu (mu - mu_pred) / scale = 0,

solved by IPOPT (built once per sequence and parameter, everything else NLP
parameters). The tangent is the null vector of ``[G_w, G_mu]`` oriented by the
previous tangent. Steps shrink on failure and grow on easy convergence.
Natural-parameter continuation (``method='natural'``) is the fallback.

Only converged, admissible points enter a branch. Between accepted points the
test functions of :mod:`edubot_opt.continuation.detection` are monitored; a sign change is
located by secant/bisection in the arclength to ``locate_tol`` in ``mu``.
When a step fails because the schedule stops being admissible (a duration
reaching zero, an unscheduled guard grazing, two events swapping), the point
where that happens is located, the BVP is re-posed in the new sequence found
by simulating just beyond it, and the branch goes on.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from edubot_opt.continuation.detection import TEST_FUNCTIONS, classify_change
from edubot_opt.core.errors import ModelError, NoReturnError
from edubot_opt.core.options import check_choice, check_range
from edubot_opt.orbit.gaits import discover, forced_guess
from edubot_opt.orbit.solve import GaitSolution, GaitSolver, segment_margins
from edubot_opt.orbit.transcription import (
    Schedule,
    choose_nodes,
    closing_word,
    guess_from_simulation,
)
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

__all__ = ["ContinuationOptions", "BranchPoint", "SpecialPoint", "Branch", "continue_gait",
           "reposed_words"]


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
    grow, shrink
        Step factors after an easy step (``<= easy_iterations`` IPOPT iterations) / a failure.
    max_points
        Largest number of branch points.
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
    ds_max: float = 0.1
    grow: float = 1.5
    shrink: float = 0.5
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
        check_range(o, "grow", self.grow, 1.0)
        check_range(o, "shrink", self.shrink, 0.0, 1.0, lower_strict=True, upper_strict=True)
        check_range(o, "easy_iterations", self.easy_iterations, 0, integer=True)
        check_range(o, "max_points", self.max_points, 2, 10**6, integer=True)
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
            "multipliers": [{"re": float(m.real), "im": float(m.imag)} for m in self.multipliers],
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
    ``end``."""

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
    """A continued branch: its points, special points and how it ended."""

    model: str
    param: str
    params: dict[str, float]
    options: ContinuationOptions
    points: list[BranchPoint] = field(default_factory=list)
    special_points: list[SpecialPoint] = field(default_factory=list)
    status: str = "running"
    message: str = ""
    target: float | None = None
    energy: float | None = None
    transcription: dict = field(default_factory=dict)

    @property
    def values(self) -> np.ndarray:
        return np.array([p.param for p in self.points])

    def to_dict(self) -> dict:
        from dataclasses import asdict

        return {
            "model": self.model,
            "param": self.param,
            "params": dict(self.params),
            "options": asdict(self.options),
            "target": self.target,
            "energy": self.energy,
            "status": self.status,
            "message": self.message,
            "transcription": dict(self.transcription),
            "points": [p.to_dict() for p in self.points],
            "special_points": [s.to_dict() for s in self.special_points],
        }


# ----------------------------------------------------------------- corrector
class _Corrector:
    """Arclength-augmented gait BVP for one solver (sequence) and parameter."""

    def __init__(self, solver: GaitSolver, index: int, scale: float) -> None:
        self.solver, self.index, self.scale = solver, index, scale
        bvp = solver.bvp
        n = bvp.layout.size
        w, P = bvp._w, bvp._P
        mu = ca.MX.sym("mu")  # scaled parameter
        Pm = ca.vertcat(P[:index], mu * scale, P[index + 1:])
        g_mu = ca.substitute([bvp.g], [P], [Pm])[0]
        wp, mup, tw, tmu = ca.MX.sym("wp", n), ca.MX.sym("mup"), ca.MX.sym("tw", n), ca.MX.sym("tm")
        arc = ca.dot(tw, w - wp) + tmu * (mu - mup)
        x = ca.vertcat(w, mu)
        pp = ca.vertcat(P, wp, mup, tw, tmu)
        nlp = {"x": x, "p": pp, "f": 0, "g": ca.vertcat(g_mu, arc)}
        self.nlp = ca.nlpsol("arclength", "ipopt", nlp, solver._ipopt_opts)
        self.jac = ca.Function("arc_jac", [x, P], [ca.jacobian(g_mu, x), g_mu])
        lb, ub = bvp.bounds()
        self.lbx, self.ubx = np.append(lb, -np.inf), np.append(ub, np.inf)
        self.n = n

    def P(self, base_P: np.ndarray, mu_s: float) -> np.ndarray:
        P = np.array(base_P, float)
        P[self.index] = mu_s * self.scale
        return P

    def tangent(self, w, mu_s, base_P, prev=None) -> np.ndarray:
        """Unit null vector of ``[G_w, G_mu]``, oriented along ``prev``."""
        J = np.asarray(self.jac(np.append(w, mu_s), self.P(base_P, mu_s))[0])
        if prev is None:
            _, _, vt = np.linalg.svd(J)
            t = vt[-1]
        else:
            A = np.vstack([J, prev])
            rhs = np.zeros(self.n + 1)
            rhs[-1] = 1.0
            t = np.linalg.solve(A, rhs)
        t = t / np.linalg.norm(t)
        if prev is not None and t @ prev < 0:
            t = -t
        return t

    def correct(self, base_P, w_pred, mu_pred, t, relax_durations=False):
        lbx = self.lbx.copy()
        if relax_durations:
            lbx[self.solver.bvp.layout.i_T] = -np.inf
        pp = np.concatenate([base_P, w_pred, [mu_pred], t[:-1], [t[-1]]])
        x0 = np.append(w_pred, mu_pred)
        sol = self.nlp(x0=x0, p=pp, lbx=lbx, ubx=self.ubx, lbg=0, ubg=0)
        x = np.asarray(sol["x"]).ravel()
        g = np.asarray(sol["g"]).ravel()[:-1]
        return x[:-1], float(x[-1]), g, self.nlp.stats()


# ---------------------------------------------------------------- helpers
def orbit_measures(sol: GaitSolution) -> dict[str, float]:
    """Maxima of ``|state|`` and of each output over the orbit (fine RK grid)."""
    bvp = sol.bvp
    P = bvp.nlp_params(sol.params, sol.energy if bvp.energy else None)
    out = bvp.samples()(sol.w, P)
    X = np.hstack([np.asarray(out[4 * j]) for j in range(bvp.n_segments)])
    Y = np.hstack([np.asarray(out[4 * j + 3]) for j in range(bvp.n_segments)])
    res = {f"max_abs_{n}": float(np.max(np.abs(X[i])))
           for i, n in enumerate(sol.system.state_names)}
    for i, n in enumerate(sol.system.output_names):
        res[f"max_{n}"] = float(np.max(Y[i]))
    return res


class _State:
    """Continuation state for one sequence: solver, corrector, base parameters."""

    def __init__(self, solver, index, scale, base_P, energy):
        self.solver = solver
        cache = solver.__dict__.setdefault("_correctors", {})
        if (index, scale) not in cache:  # built once per solver and parameter
            cache[(index, scale)] = _Corrector(solver, index, scale)
        self.corr = cache[(index, scale)]
        self.base_P = base_P
        self.energy = energy


def _point(st: _State, w, mu_s, g, stats, tangent, opt, verify=True) -> GaitSolution:
    if verify is True and opt is not None and opt.full_check_every != 0:
        verify = "fast"
    P = st.corr.P(st.base_P, mu_s)
    p = P[: st.solver.system.np]
    return st.solver.finish(p, P, w, g, stats, 0.0, st.energy, verify)


def _make_point(sol: GaitSolution, mu: float, tangent, opt: ContinuationOptions) -> BranchPoint:
    fl = sol.floquet()
    meas = orbit_measures(sol) if opt.measures else {}
    return BranchPoint(
        param=mu, sequence=sol.sequence, z0=sol.z0.copy(), q0=sol.q0.copy(),
        durations=sol.durations.copy(), period=sol.period, multipliers=fl.multipliers.copy(),
        stable=fl.stable, spectral_radius=fl.spectral_radius,
        error_estimate=sol.error_estimate, residual=sol.residual, measures=meas,
        w=sol.w.copy(), tangent=None if tangent is None else np.array(tangent),
        nodes=sol.bvp.layout.nodes, solution=sol,
    )


def _secant_locate(f: Callable[[float], tuple[float, object]], a: float, fa: float, b: float,
                   fb: float, mu_of: Callable[[object], float], tol: float, maxit: int = 60):
    """Illinois false position on ``s`` in ``[a, b]`` for a sign change of ``f``.

    ``f(s)`` returns ``(value, payload)``; stops when the parameter values of the
    bracket ends differ by less than ``tol``. Returns the payload nearest the root.
    """
    pa = pb = None
    side = 0
    best = None
    for _ in range(maxit):
        s = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (min(a, b) < s < max(a, b)):
            s = 0.5 * (a + b)
        fs, ps = f(s)
        if ps is None:
            s = 0.5 * (a + b)
            fs, ps = f(s)
            if ps is None:
                return best
        best = ps
        if fs * fb < 0:
            a, fa, pa = b, fb, pb
            b, fb, pb = s, fs, ps
            side = 0
        else:
            b, fb, pb = s, fs, ps
            if side == -1:
                fa *= 0.5
            side = -1
        if fs == 0.0:
            return ps
        if pa is not None and abs(mu_of(pa) - mu_of(pb)) < tol:
            return pb
    return best


# ---------------------------------------------------------------- main loop
def continue_gait(
    solution: GaitSolution,
    param: str,
    to: float | None = None,
    options: ContinuationOptions | None = None,
    progress: Callable[[float], None] | None = None,
    branch: Branch | None = None,
    on_point: Callable[[Branch], None] | None = None,
) -> Branch:
    """Continue a solved gait in parameter ``param`` towards ``to``.

    Parameters
    ----------
    solution
        A successful :class:`~edubot_opt.orbit.solve.GaitSolution` (the start point).
    param
        Name of a model parameter (or ``'E'``-like energy target is not supported here:
        continue in energy with ``param='energy'`` for a fixed-energy BVP).
    to
        Stop when the parameter reaches this value (the last point is placed on it).
    options
        :class:`ContinuationOptions`.
    progress
        Called with the current parameter value after every accepted point.
    branch
        A branch to append to (resume); its last point must be ``solution``'s.
    on_point
        Called with the branch after every accepted point (e.g. to save it).

    Returns
    -------
    Branch
    """
    opt = options or ContinuationOptions()
    if not solution.success:
        raise ModelError(f"continuation needs a successful start point: {solution.message}")
    system, bvp = solution.system, solution.bvp
    if param == "energy":
        if bvp.energy is None:
            raise ModelError("param='energy' needs a gait posed at fixed energy")
        index = system.np
    else:
        system.parameter(param)  # raises ParameterError for unknown names
        index = system.parameter_names.index(param)
    base_P = bvp.nlp_params(solution.params, solution.energy if bvp.energy else None)
    mu0 = float(base_P[index])
    if branch is not None and branch.points:
        if abs(branch.points[-1].param - mu0) > 1e-9 * max(1.0, abs(mu0)) or np.max(
                np.abs(branch.points[-1].z0 - solution.z0)) > 1e-8:
            raise ModelError("to resume a branch, start from (a re-solve of) its last point")
        # keep the arclength metric of the original run
        scale = opt.scale or max(abs(branch.points[0].param), 1e-12)
    else:
        scale = opt.scale or max(abs(mu0), 1e-12)
    solver = solution.solver or GaitSolver(system, bvp.schedule.events, bvp.options,
                                           bvp.energy, nodes=bvp.layout.nodes)
    st = _State(solver, index, scale, base_P, solution.energy)

    if branch is None:
        branch = Branch(system.name, param, system.param_dict(solution.params), opt, target=to,
                        energy=solution.energy,
                        transcription={"steps_per_node": bvp.options.steps_per_node,
                                       "closing": bvp.options.closing})
    else:
        branch.target = to
        branch.options = opt
        branch.special_points = [s for s in branch.special_points if s.type != "end"]
    direction = 1.0 if to is None or to >= mu0 else -1.0
    prev_t = np.zeros(bvp.layout.size + 1)
    prev_t[-1] = direction
    last = branch.points[-1] if branch.points else None
    resumed_dir = False
    if last is not None and last.tangent is not None and last.tangent.shape == prev_t.shape:
        prev_t = np.asarray(last.tangent, float)  # resume in the direction of travel
        resumed_dir = True
    w, mu_s = solution.w.copy(), mu0 / scale
    t = st.corr.tangent(w, mu_s, base_P, prev_t)
    if not resumed_dir and t[-1] * direction < 0:
        t = -t
    if not branch.points:
        branch.points.append(_make_point(solution, mu0, t, opt))
    else:
        branch.points[-1].solution = solution
    pt = branch.points[-1]
    ds = opt.ds
    n_changes = sum(1 for s in branch.special_points
                    if s.type == "sequence_change" and s.info.get("continued"))
    reached = False
    remeshed_at = None  # parameter value of the last refinement after a stall

    def accept(sol: GaitSolution, mu_val: float, tan) -> BranchPoint:
        newp = _make_point(sol, mu_val, tan, opt)
        prevp = branch.points[-1]
        if opt.detect:
            _detect(branch, st, prevp, newp, opt)
        branch.points.append(newp)
        if progress is not None:
            progress(mu_val)
        if on_point is not None:
            on_point(branch)
        return newp

    while len(branch.points) < opt.max_points:
        mu_cur = pt.param
        if to is not None and (to - mu_cur) * direction <= opt.locate_tol:
            reached = True
            break
        # predictor
        if opt.method == "natural":
            dmu = direction * ds * scale
            if to is not None and (mu_cur + dmu - to) * direction > 0:
                dmu = to - mu_cur
            w_pred = w
            mu_pred = (mu_cur + dmu) / scale
            res = _natural(st, w_pred, mu_pred)
        else:
            step = ds
            clipped = False
            if to is not None and t[-1] != 0:
                s_to = (to / scale - mu_s) / t[-1]
                if 0 < s_to < step:
                    step, clipped = s_to, True
            w_pred, mu_pred = w + step * t[:-1], mu_s + step * t[-1]
            if clipped:  # last step: pin the parameter on the target
                t_arc = np.append(np.zeros(len(w)), 1.0)
                res = st.corr.correct(st.base_P, w_pred, to / scale, t_arc)
            else:
                res = st.corr.correct(st.base_P, w_pred, mu_pred, t)
        w_new, mu_new, g, stats = res
        full = opt.full_check_every == 0 or len(branch.points) % opt.full_check_every == 0 or (
            to is not None and abs(mu_new * scale - to) <= opt.locate_tol)
        sol = _point(st, w_new, mu_new, g, stats, t, None if full else opt)
        if sol.success and not _accurate(sol, opt):
            # the mesh chosen at the start no longer resolves the orbit: refine it at the
            # current point and redo the step
            fine = _remesh(st, pt.solution)
            if fine is None:
                branch.status, branch.message = "inaccurate", (
                    f"at {param} = {mu_new * scale:.10g} the orbit is not resolved to "
                    f"max_error = {opt.max_error:g} / jacobian_tol = {opt.jacobian_tol:g} "
                    f"with at most {bvp.options.max_nodes} shooting intervals per segment")
                return branch
            st, psol = fine
            w = psol.w.copy()
            t = st.corr.tangent(w, mu_s, st.base_P, None)
            if t[-1] * pt.tangent[-1] < 0:
                t = -t
            pt.w, pt.tangent, pt.solution, pt.nodes = w, t, psol, psol.bvp.layout.nodes
            continue
        if sol.success:
            t_new = st.corr.tangent(w_new, mu_new, st.base_P, t)
            if t_new @ t < 0.5 and ds > opt.ds_min:  # sharp turn: a jump between branches?
                ds = max(ds * opt.shrink, opt.ds_min)
                continue
            pt = accept(sol, mu_new * scale, t_new)
            w, mu_s, t = w_new, mu_new, t_new
            if int(stats.get("iter_count", 99)) <= opt.easy_iterations:
                ds = min(ds * opt.grow, opt.ds_max)
            continue
        seq_fail = sol.ipopt_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level") and (
            sol.admissibility.kind in ("duration", "guard", "early_event", "domain", "sequence"))
        if seq_fail and opt.sequence_changes and n_changes < opt.max_sequence_changes:
            new = _sequence_change(branch, st, pt, w, mu_s, t, ds, opt)
            if new is not None:
                n_changes += 1
                st, sol_new, mu_val = new
                w, mu_s = sol_new.w.copy(), mu_val / st.corr.scale
                t = st.corr.tangent(w, mu_s, st.base_P, None)
                if t[-1] * direction < 0:
                    t = -t
                pt = accept(sol_new, mu_val, t)
                ds = opt.ds
                continue
            last = branch.special_points[-1] if branch.special_points else None
            where = last.param if last is not None and last.type == "sequence_change" else pt.param
            branch.status, branch.message = "ended", (
                f"the schedule {' '.join(pt.sequence)} stops being admissible at "
                f"{param} = {where:.10g} ({sol.admissibility.message}) and no periodic orbit "
                f"continues in a new sequence there")
            return branch
        if ds <= opt.ds_min and remeshed_at != pt.param and pt.solution is not None:
            # the corrector fails even for the smallest step: the mesh chosen where this
            # sequence started may no longer resolve the orbit; refine it once and retry
            remeshed_at = pt.param
            fine = _remesh(st, pt.solution)
            if fine is not None:
                st, psol = fine
                w = psol.w.copy()
                t = st.corr.tangent(w, mu_s, st.base_P, None)
                if t[-1] * pt.tangent[-1] < 0:
                    t = -t
                pt.w, pt.tangent, pt.solution, pt.nodes = w, t, psol, psol.bvp.layout.nodes
                ds = opt.ds
                continue
        if ds <= opt.ds_min:
            branch.status = "stalled"
            branch.message = (f"step size below ds_min = {opt.ds_min:g} at {param} = "
                              f"{pt.param:.10g}: {sol.message}")
            return branch
        ds = max(ds * opt.shrink, opt.ds_min)

    if to is not None and (to - branch.points[-1].param) * direction <= opt.locate_tol:
        reached = True  # also when the last allowed point lands on the target
    if reached:
        branch.status, branch.message = "completed", f"reached {param} = {to:g}"
        branch.special_points.append(SpecialPoint("end", branch.points[-1].param,
                                                  branch.points[-1], {"reason": "target"}))
    else:
        branch.status, branch.message = "max_points", f"{opt.max_points} points"
    return branch


def _accurate(sol: GaitSolution, opt: ContinuationOptions) -> bool:
    """Orbit error within ``max_error`` and the two return-map Jacobians consistent."""
    from edubot_opt.orbit.floquet import ift_jacobian

    if math.isfinite(sol.error_estimate) and sol.error_estimate > opt.max_error:
        return False
    J = sol.floquet().jacobian
    return float(np.max(np.abs(J - ift_jacobian(sol)))) <= opt.jacobian_tol * max(
        1.0, float(np.max(np.abs(J))))


def _remesh(st: _State, sol: GaitSolution):
    """``sol`` re-solved with twice the shooting intervals; ``None`` at ``max_nodes``."""
    bvp = sol.bvp
    nodes = tuple(min(2 * k, bvp.options.max_nodes) for k in bvp.layout.nodes)
    if nodes == bvp.layout.nodes:
        return None
    guess = guess_from_simulation(bvp.schedule, sol.simulate(1))
    solver = GaitSolver(sol.system, bvp.schedule.events, bvp.options, bvp.energy,
                        st.solver.options, nodes=nodes)
    new = solver.solve(sol.params, solver.bvp.pack_guess(guess), energy=st.energy)
    if not new.success:
        return None
    return _State(solver, st.corr.index, st.corr.scale, st.base_P.copy(), st.energy), new


def _natural(st: _State, w_pred, mu_s):
    P = st.corr.P(st.base_P, mu_s)
    s = st.solver.solver(x0=w_pred, p=P, lbx=st.solver.lbx, ubx=st.solver.ubx, lbg=0, ubg=0)
    return (np.asarray(s["x"]).ravel(), mu_s, np.asarray(s["g"]).ravel(),
            st.solver.solver.stats())


def _eval_at(st: _State, w0, mu0_s, t0, s, relax=False, verify=True):
    """Corrector solution at arclength ``s`` from ``(w0, mu0)`` along ``t0``."""
    w_new, mu_new, g, stats = st.corr.correct(st.base_P, w0 + s * t0[:-1], mu0_s + s * t0[-1],
                                              t0, relax_durations=relax)
    sol = _point(st, w_new, mu_new, g, stats, t0, None, verify=verify)
    return sol, mu_new


def _detect(branch: Branch, st: _State, a: BranchPoint, b: BranchPoint, opt) -> None:
    """Locate sign changes of the test functions between accepted points ``a`` and ``b``."""
    if a.sequence != b.sequence:
        return
    scale = st.corr.scale
    ta, tb = a.tangent, b.tangent
    checks = []
    if ta is not None and tb is not None and ta[-1] * tb[-1] < 0:
        checks.append(("fold", None))
    for name, fn in TEST_FUNCTIONS.items():
        va, vb = fn(a.solution), fn(b.solution)
        if np.isfinite(va) and np.isfinite(vb) and va * vb < 0:
            checks.append((name, fn))
    if not checks:
        return
    if any(n == "fold" for n, _ in checks):  # a fold also has a multiplier +1
        checks = [c for c in checks if c[0] != "branch_point"]
    s_total = float(np.linalg.norm(np.append(b.w - a.w, (b.param - a.param) / scale)))
    for name, fn in checks:

        def f(s, fn=fn):
            sol, mu_new = _eval_at(st, a.w, a.param / scale, ta, s, verify=False)
            if not sol.converged:
                return math.nan, None
            if fn is None:
                tn = st.corr.tangent(sol.w, mu_new, st.base_P, ta)
                return float(tn[-1]), (sol, mu_new * scale)
            return float(fn(sol)), (sol, mu_new * scale)

        if fn is None:
            fa, fb = float(ta[-1]), float(tb[-1])
        else:
            fa, fb = fn(a.solution), fn(b.solution)
        # the arclength from a to b along ta is approximately s_total
        found = _secant_locate(f, 0.0, fa, s_total, fb, lambda pl: pl[1], opt.locate_tol)
        if found is None:
            continue
        sol, mu_val = found
        sp_point = _make_point(sol, mu_val, None, replace(opt, measures=False))
        info = classify_change(name, a, b, sol)
        if name == "neimark_sacker" and not info.get("complex_pair"):
            continue  # a neutral saddle, not a bifurcation
        branch.special_points.append(SpecialPoint(name, mu_val, sp_point, info))
        if a.stable != b.stable:
            branch.special_points.append(
                SpecialPoint("stability_change", mu_val, sp_point,
                             {"cause": name, "stable_before": a.stable, "stable_after": b.stable}))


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


def _sequence_change(branch, st: _State, pt: BranchPoint, w, mu_s, t, ds, opt):
    """Locate where ``pt``'s schedule stops being admissible and re-pose beyond it."""
    system = st.solver.system
    sch = st.solver.bvp.schedule
    sopt = st.solver.options
    scale = st.corr.scale
    # find a failing step length: shrink until the corrector converges (inadmissibly)
    s_fail, sol_fail = None, None
    s = ds
    while s >= opt.ds_min:
        sol, _ = _eval_at(st, w, mu_s, t, s, relax=True, verify=True)
        if sol.converged:
            if not sol.success:
                s_fail, sol_fail = s, sol
                break
            # admissible with relaxed durations: fine, the failure was the bound
            s_fail = None
        s *= 0.5
    if sol_fail is None:
        return None
    adm = sol_fail.admissibility
    kind, seg, guard = adm.kind, adm.segment, adm.guard

    def test(sol: GaitSolution) -> float:
        if kind == "duration":
            return float(sol.durations[seg]) - sopt.min_duration
        if kind in ("guard", "early_event", "domain") and seg is not None:
            _, margins, dmin = segment_margins(system, sol.bvp, sol.w, sol.params, seg, sopt)
            if kind == "domain":
                return dmin
            return -margins[guard]
        return 1.0 if sol.success else -1.0

    def f(s):
        sol, mu_new = _eval_at(st, w, mu_s, t, s, relax=True, verify=False)
        if not sol.converged:
            return math.nan, None
        return test(sol), (sol, mu_new * scale)

    fa = test(pt.solution)
    fb = test(sol_fail)
    found = _secant_locate(f, 0.0, fa, s_fail, fb, lambda pl: pl[1], opt.locate_tol)
    if found is None:
        return None
    sol_c, mu_c = found
    old = sch.events
    tried: list[str] = []
    # step just beyond the located point and let the simulator tell the new sequence
    for frac in (1e-3, 1e-2, 5e-2, 0.2, 0.5):
        s_beyond = (mu_c / scale - mu_s) / t[-1] + frac * ds if t[-1] != 0 else s_fail
        guess_sol, mu_b_s = _eval_at(st, w, mu_s, t, s_beyond, relax=True, verify=False)
        if not guess_sol.converged:
            continue
        mu_b = mu_b_s * scale
        P = st.corr.P(st.base_P, mu_b_s)
        p = P[: system.np]
        try:
            found_seq = discover(system, p, guess_sol.q0,
                                 mirrored=st.solver.bvp.options.closing == "symmetry")
        except NoReturnError:
            found_seq = None
        candidates = reposed_words(system, old, kind, seg, guard,
                                   st.solver.bvp.options.closing, found_seq)
        for how, seq, disc in candidates:
            if tuple(seq) == tuple(old):
                continue
            try:
                schedule = Schedule.from_sequence(system, seq, st.solver.bvp.options.closing)
            except ModelError:
                continue
            if disc is not None and disc.sequence[: len(schedule.events)] == schedule.events:
                guess = guess_from_simulation(schedule, disc.simulation)
            else:
                try:
                    guess = forced_guess(system, schedule, p, guess_sol.q0)
                except ModelError:
                    continue
            energy_name = st.solver.bvp.energy
            nodes = choose_nodes(system, schedule.modes, guess, p, st.solver.bvp.options,
                                 energy_name)
            solver = GaitSolver(system, schedule.events, st.solver.bvp.options, energy_name,
                                sopt, nodes=nodes)
            new_sol = solver.solve(p, solver.bvp.pack_guess(guess), energy=st.energy)
            if not new_sol.success:
                tried.append(f"{schedule.word} ({how}): {new_sol.message}")
                continue
            new_st = _State(solver, st.corr.index, scale, st.base_P.copy(), st.energy)
            new_st.base_P = P.copy()
            cp = _make_point(sol_c, mu_c, None, replace(opt, measures=False))
            branch.special_points.append(SpecialPoint(
                "sequence_change", mu_c, cp,
                {"cause": kind, "segment": seg, "guard": guard, "old_sequence": list(old),
                 "new_sequence": list(schedule.events), "found_by": how, "continued": True,
                 "message": adm.message}))
            return new_st, new_sol, mu_b
    cp = _make_point(sol_c, mu_c, None, replace(opt, measures=False))
    branch.special_points.append(SpecialPoint(
        "sequence_change", mu_c, cp,
        {"cause": kind, "segment": seg, "guard": guard, "old_sequence": list(old),
         "new_sequence": None, "message": adm.message, "continued": False,
         "tried": sorted(set(tried))}))
    return None


# ------------------------------------------------------- branch switching
@dataclass(frozen=True)
class SwitchResult:
    """Outcome of :func:`switch_period_doubling`."""

    success: bool
    message: str
    solution: GaitSolution | None
    param: float
    amplitude: float
    distance: float  #: distance between the two half-stride touchdowns (0 for period one)


def switch_period_doubling(
    branch: Branch,
    special: SpecialPoint,
    amplitudes: tuple[float, ...] = (1e-3, 3e-3, 1e-2, 3e-3, 1e-4),
) -> SwitchResult:
    """Start the period-two branch at a located period doubling.

    The period-two orbit is posed without the mirror shortcut: the event words
    of two half-strides (physical frame), closing periodically. As in AUTO's
    branch switching, the parameter is freed and the component of the section
    state along the eigenvector ``v`` of the multiplier ``-1`` is fixed,
    ``v . (z0 - z0_pd) = a``, which excludes the period-one orbit (where it
    is 0 to first order); the guess is two simulated half-strides from the
    displaced state. A result counts only if its two touchdowns (mirrored)
    differ, i.e. it is not the period-one orbit traversed twice.
    """
    if special.type != "period_doubling" or special.point is None:
        raise ModelError(f"special point of type {special.type!r} is not a period doubling")
    sol = special.point.solution
    if sol is None:
        raise ModelError("the period-doubling point carries no solution (loaded from a file?)")
    system = sol.system
    fl = sol.floquet()
    ev, vecs = np.linalg.eig(fl.jacobian)
    k = int(np.argmin(np.abs(ev + 1.0)))
    v = np.real(vecs[:, k])
    v = v / np.linalg.norm(v)
    sec = system.require_section()
    Dlift = np.asarray(ca.Function("dl", [sec.q, system.p], [ca.jacobian(sec.lift, sec.q)])(
        sol.q0, sol.params))
    vx = Dlift @ v
    vx = vx / np.linalg.norm(vx)
    pname = branch.param
    index = system.np if pname == "energy" else system.parameter_names.index(pname)
    P0 = sol.bvp.nlp_params(sol.params, sol.energy if sol.bvp.energy else None)
    scale = max(abs(float(P0[index])), 1e-12)
    mirrored = sol.bvp.options.closing == "symmetry"
    best_msg = "no period-two orbit found"
    solvers: dict[tuple[str, ...], tuple[GaitSolver, _Corrector]] = {}
    for amp in amplitudes:
        for sgn in (1.0, -1.0):
            a = sgn * amp * max(1.0, float(np.max(np.abs(sol.q0))))
            q = sol.q0 + a * v
            P = ReturnMap(system, sol.params, mirrored=False,
                          options=SimOptions(rtol=1e-12, atol=1e-14, t_max=10.0))
            r = P.evaluate(q, crossings=2)
            if not r.success:
                continue
            word = tuple(r.events)
            try:
                schedule = Schedule.from_sequence(system, word, "periodic")
            except ModelError:
                continue
            guess = guess_from_simulation(schedule, r.simulation)
            if word not in solvers:  # one build per word
                tr = replace(sol.bvp.options, closing="periodic")
                nodes = choose_nodes(system, schedule.modes, guess, sol.params, tr,
                                     sol.bvp.energy)
                solver = GaitSolver(system, schedule.events, tr, sol.bvp.energy,
                                    sol.solver.options if sol.solver else None, nodes=nodes)
                solvers[word] = (solver, _Corrector(solver, index, scale))
            solver, corr = solvers[word]
            w0 = solver.bvp.pack_guess(guess)
            n = solver.bvp.layout.size
            t = np.zeros(n + 1)
            t[solver.bvp.layout.i_z0] = vx  # fixes vx . z0 at its guessed value
            w_c, mu_c, g, stats = corr.correct(P0, w0, P0[index] / scale, t)
            st = _State(solver, index, scale, P0, sol.energy)
            s2 = _point(st, w_c, mu_c, g, stats, t, None)
            mu = mu_c * scale
            if not s2.success:
                best_msg = f"amplitude {a:.3g}: {s2.message}"
                continue
            dist = _half_stride_distance(s2) if mirrored else math.inf
            if dist < 1e-6:
                best_msg = (f"amplitude {a:.3g}: fell back onto the period-one orbit "
                            f"(touchdowns differ by {dist:.2g})")
                continue
            return SwitchResult(True, f"period-two orbit at {pname} = {mu:.10g}", s2, mu, a, dist)
    return SwitchResult(False, best_msg, None, special.param, 0.0, 0.0)


def _half_stride_distance(sol: GaitSolution) -> float:
    """Distance between the first touchdown and the mirrored mid-stride touchdown."""
    system = sol.system
    sec = system.require_section()
    sch = sol.bvp.schedule
    mids = [j for j, tr in enumerate(sch.transitions[1:-1], start=1)
            if (tr.source, tr.name) in sec.transitions]
    if not mids:
        return 0.0
    j = mids[0]
    P = sol.bvp.nlp_params(sol.params, sol.energy if sol.bvp.energy else None)
    x_mid = np.asarray(sol.bvp.ends(sol.w, P)).T[j - 1]
    xs = np.asarray(system.function("symmetry")(x_mid, sol.params)).ravel()
    return float(np.max(np.abs(xs - sol.z0)))
