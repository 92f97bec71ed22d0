"""Predictor-corrector machinery of a continuation in one sequence.

The corrector is the gait BVP plus the arclength condition

    t_w . (w - w_pred) + t_mu (mu - mu_pred) / scale = 0,

solved by IPOPT (built once per sequence and parameter, everything else NLP
parameters). The tangent is the null vector of ``[G_w, G_mu]`` oriented by the
previous tangent. :class:`State` is everything a step in one sequence needs;
a sequence change or a mesh refinement replaces it.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from edubot_opt.continuation.branch import BranchPoint, ContinuationOptions
from edubot_opt.core import kernels, signals
from edubot_opt.core.errors import ModelError
from edubot_opt.orbit.solve import GaitSolution, GaitSolver
from edubot_opt.orbit.transcription import guess_from_simulation

__all__ = ["Corrector", "State", "orbit_measures", "solution_at", "make_point", "eval_at",
           "natural", "remesh", "accurate"]


class Corrector:
    """Arclength-augmented gait BVP for one solver (sequence) and parameter."""

    def __init__(self, solver: GaitSolver, index: int, scale: float) -> None:
        self.solver, self.index, self.scale = solver, index, scale
        bvp = solver.bvp
        n = bvp.layout.size
        w, P = bvp.unknowns, bvp.params
        mu = ca.MX.sym("mu")  # scaled parameter
        # 2-D slices: a 1x1 MX sliced linearly to nothing is 1x0, not 0x1 (one parameter)
        Pm = ca.vertcat(P[:index, 0], mu * scale, P[index + 1:, 0])
        g_mu = ca.substitute([bvp.g], [P], [Pm])[0]
        # the NLP: compact C code, and the scale a parameter, so that one compiled kernel
        # serves every start value (the same products mu * scale as in g_mu)
        sc = ca.MX.sym("scale")
        g_nlp = ca.substitute([bvp.compact_g], [P],
                              [ca.vertcat(P[:index, 0], mu * sc, P[index + 1:, 0])])[0]
        wp, mup, tw, tmu = ca.MX.sym("wp", n), ca.MX.sym("mup"), ca.MX.sym("tw", n), ca.MX.sym("tm")
        arc = ca.dot(tw, w - wp) + tmu * (mu - mup)
        x = ca.vertcat(w, mu)
        pp = ca.vertcat(P, wp, mup, tw, tmu, sc)
        nlp = {"x": x, "p": pp, "f": 0, "g": ca.vertcat(g_nlp, arc)}
        self.nlp = kernels.nlpsol("arclength", nlp, solver.ipopt_options,
                                  ("Corrector", index), solver.options.kernel)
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
        """Corrector solve from the prediction; ``(w, mu_s, g, stats)``."""
        lbx = self.lbx.copy()
        if relax_durations:
            lbx[self.solver.bvp.layout.i_T] = -np.inf
        pp = np.concatenate([base_P, w_pred, [mu_pred], t[:-1], [t[-1], self.scale]])
        x0 = np.append(w_pred, mu_pred)
        sol = self.nlp(x0=x0, p=pp, lbx=lbx, ubx=self.ubx, lbg=0, ubg=0)
        signals.check()  # IPOPT may have swallowed a Ctrl-C
        x = np.asarray(sol["x"]).ravel()
        g = np.asarray(sol["g"]).ravel()[:-1]
        return x[:-1], float(x[-1]), g, self.nlp.stats()


class State:
    """Continuation state for one sequence: solver, corrector, base parameters."""

    def __init__(self, solver: GaitSolver, index: int, scale: float, base_P: np.ndarray,
                 energy: float | None) -> None:
        self.solver = solver
        # built once per solver and parameter
        self.corr: Corrector = solver.cache.get(("corrector", index, scale),
                                                lambda: Corrector(solver, index, scale))
        self.base_P = base_P
        self.energy = energy


def orbit_measures(sol: GaitSolution) -> dict[str, float]:
    """Maxima of ``|state|`` and of each output over the orbit (fine RK grid)."""
    bvp = sol.bvp
    P = bvp.nlp_params(sol.params, sol.energy if bvp.energy else None)
    segs = bvp.sample(sol.w, P)
    X = np.hstack([s.X for s in segs])
    Y = np.hstack([s.Y for s in segs])
    res = {f"max_abs_{n}": float(np.max(np.abs(X[i])))
           for i, n in enumerate(sol.system.state_names)}
    for i, n in enumerate(sol.system.output_names):
        res[f"max_{n}"] = float(np.max(Y[i]))
    return res


def solution_at(st: State, w, mu_s, g, stats, opt, verify=True) -> GaitSolution:
    """The gait solution of a corrector result (``opt`` given: the fast check if allowed)."""
    if verify is True and opt is not None and opt.full_check_every != 0:
        verify = "fast"
    P = st.corr.P(st.base_P, mu_s)
    p = P[: st.solver.system.np]
    return st.solver.finish(p, P, w, g, stats, 0.0, st.energy, verify)


def make_point(sol: GaitSolution, mu: float, tangent, opt: ContinuationOptions) -> BranchPoint:
    """The :class:`BranchPoint` of ``sol`` at parameter value ``mu``."""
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


def eval_at(st: State, w0, mu0_s, t0, s, relax=False, verify=True):
    """Corrector solution at arclength ``s`` from ``(w0, mu0)`` along ``t0``; ``(sol, mu_s)``."""
    w_new, mu_new, g, stats = st.corr.correct(st.base_P, w0 + s * t0[:-1], mu0_s + s * t0[-1],
                                              t0, relax_durations=relax)
    sol = solution_at(st, w_new, mu_new, g, stats, None, verify=verify)
    return sol, mu_new


def natural(st: State, w_pred, mu_s):
    """Plain BVP solve at the scaled parameter ``mu_s`` (natural-parameter step)."""
    P = st.corr.P(st.base_P, mu_s)
    s = st.solver.solver(x0=w_pred, p=P, lbx=st.solver.lbx, ubx=st.solver.ubx, lbg=0, ubg=0)
    signals.check()  # IPOPT may have swallowed a Ctrl-C
    return (np.asarray(s["x"]).ravel(), mu_s, np.asarray(s["g"]).ravel(),
            st.solver.solver.stats())


def accurate(sol: GaitSolution, opt: ContinuationOptions) -> bool:
    """Orbit error within ``max_error`` and the two return-map Jacobians consistent."""
    from edubot_opt.orbit.floquet import ift_jacobian

    if math.isfinite(sol.error_estimate) and sol.error_estimate > opt.max_error:
        return False
    J = sol.floquet().jacobian
    return float(np.max(np.abs(J - ift_jacobian(sol)))) <= opt.jacobian_tol * max(
        1.0, float(np.max(np.abs(J))))


def remesh(st: State, sol: GaitSolution):
    """``(state, sol)`` re-solved with twice the shooting intervals.

    ``None`` at ``max_nodes``, or when the simulation from the orbit does not
    follow its schedule (no guess for the finer mesh).
    """
    bvp = sol.bvp
    nodes = tuple(min(2 * k, bvp.options.max_nodes) for k in bvp.layout.nodes)
    if nodes == bvp.layout.nodes:
        return None
    try:
        # the whole orbit: a period-n schedule spans n section crossings
        guess = guess_from_simulation(bvp.schedule, sol.simulate(max(1, sol.half_strides)))
    except ModelError:
        return None
    solver = GaitSolver(sol.system, bvp.schedule.events, bvp.options, bvp.energy,
                        st.solver.options, nodes=nodes)
    new = solver.solve(sol.params, solver.bvp.pack_guess(guess), energy=st.energy)
    if not new.success:
        return None
    return State(solver, st.corr.index, st.corr.scale, st.base_P.copy(), st.energy), new
