"""Gait design: optimise the orbit and model parameters together with IPOPT.

A design problem takes a solved gait (its :class:`~edubot_opt.orbit.transcription.ShootingBVP`
and decision vector) and makes some model parameters free. The NLP's variables
are the BVP's decision vector ``w``, the free parameters ``theta`` (with bounds)
and, for a min-max objective, an epigraph variable ``r``. Constraints:

* the BVP residual ``g(w, P(theta)) = 0``: ``w`` is a periodic gait of the
  model at the parameters ``theta``, with the same event sequence;
* prescribed section coordinates of the gait (e.g. the touchdown rate
  ``hd(z0) = -0.35``);
* optionally a **smooth stability constraint**, spectral radius ``<= rho_max``:
  the return-map Jacobian ``J(w, theta)`` on the section is built
  *symbolically* in CasADi from the saltation matrices and the Jacobians of
  the shooting flows (the formulas of :mod:`edubot_opt.orbit.floquet`, with
  ``ca.jacobian`` of the RK flows), its characteristic polynomial by the
  Faddeev-LeVerrier recursion, and the Schur-Cohn (Jury) conditions on the
  polynomial of ``J / rho_max`` (see :func:`schur_cohn_conditions`): polynomials
  in the entries of ``J``, so smooth, with exact derivatives;
  for fixed-energy gaits the energy multiplier 1 is divided out first;
* the domain conditions of every mode (grounded legs compressed, airborne
  legs not) at the inner RK steps and segment durations ``>= min_duration``
  (1 ms), which keep the event sequence admissible and strict.

Objectives: ``'max-roll'`` minimises ``max |th|`` over the orbit (epigraph
``r >= +-th`` at the shooting nodes and every RK step), ``'fit'`` fits the
free parameters to measured section states (least squares between the
gait's section state and the data), ``'none'`` finds any feasible design.

IPOPT runs twice on one NLP (built once per problem structure and cached):
a feasibility phase minimises an elastic slack ``s >= 0`` on the design
constraints (the BVP and the domain conditions stay exact); ``s > 0`` at its
end means the constraints cannot all hold near the start within the bounds
(reported as infeasible). Otherwise the objective is minimised with ``s = 0``.

Every optimum is verified independently: the gait is re-solved by
:class:`~edubot_opt.orbit.solve.GaitSolver` at the optimal parameters (from the
optimal ``w``), with its admissibility check; its Floquet multipliers
(:meth:`GaitSolution.floquet`, numeric saltation products) must satisfy the
radius bound; the prescribed coordinates must hold; and a forward
event-driven simulation from its section state must return to it. A design
that IPOPT reports infeasible (or that fails a check) has ``success = False``
and the reason in ``message``.

Command line (:mod:`edubot_opt.cli.design`)::

    edubot-opt optimize --free k1,gamma [--bounds k1=500:1900 ...]
                        [--objective max-roll|fit|none] [--rho-max 0.8]
                        [--hd -0.35] [--data=HD,TH,THD ...] [--json]

Exit codes: 0 the optimum passed the verification, 2 usage error, 4 infeasible
or not verified.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum

import casadi as ca
import numpy as np

from edubot_opt.core.errors import ModelError, OptionError, ParameterError
from edubot_opt.core.jsonio import multipliers_json, to_jsonable
from edubot_opt.core.options import check_choice, check_range
from edubot_opt.orbit.floquet import saltation_product
from edubot_opt.orbit.solve import GaitSolution, GaitSolver, SolveOptions, ipopt_converged
from edubot_opt.orbit.transcription import ShootingBVP, flow_function
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

__all__ = [
    "symbolic_return_jacobian", "characteristic_polynomial", "schur_cohn_conditions",
    "DesignProblem", "DesignOptions", "Verification", "VerificationStatus", "DesignResult",
    "DesignStatus", "optimize_design",
]

OBJECTIVES = ("max-roll", "fit", "none")


# ============================================================ symbolic pieces
def _flow_jacobians(bvp: ShootingBVP) -> dict:
    """``{mode: (x0, dt, [p; lam]) -> d flow / d x0}`` (symbolic in all parameters)."""
    sys_ = bvp.system
    x0s, Ts, pls = ca.SX.sym("x0", sys_.nx), ca.SX.sym("T"), ca.SX.sym("pl", sys_.np + 1)
    phi = {}
    for m in sorted(set(bvp.schedule.modes)):
        F = flow_function(sys_, m, bvp.options.steps_per_node, bvp.energy)
        phi[m] = ca.Function(f"phi_{len(phi)}", [x0s, Ts, pls],
                             [ca.jacobian(F(x0s, Ts, pls), x0s)])
    return phi


def symbolic_return_jacobian(bvp: ShootingBVP) -> ca.Function:
    """``(w, P) -> J``: the return-map Jacobian in chart coordinates, symbolically.

    The product of :func:`edubot_opt.orbit.floquet.saltation_product` (the same
    code as the numeric multipliers of
    :func:`~edubot_opt.orbit.floquet.floquet_from_solution`),

        J = Dchart S Pi Phi_{m-1} Xi_{m-1} ... Xi_1 Phi_0 Xi_0 Dlift,

    with ``Phi_j`` products of ``ca.jacobian`` of the shooting flows at the
    nodes, ``Xi`` the saltation matrices ``R_x + (f+ - R_x f-) dg^T / (dg . f-)``,
    ``Pi`` the projection along the flow onto the last guard and ``S`` the
    symmetry (identity for periodic closing). Kept in ``bvp.cache`` under
    ``('return_jacobian',)``.
    """

    def build() -> ca.Function:
        w, P = bvp.unknowns, bvp.params
        phi = _flow_jacobians(bvp)
        pl = ca.vertcat(P[: bvp.system.np], bvp.layout.lam(w))
        J = saltation_product(bvp, w, P, lambda m, x0, dt: phi[m](x0, dt, pl)).jacobian
        return ca.Function("return_jacobian", [w, P], [J], ["w", "P"], ["J"])

    return bvp.cache.get(("return_jacobian",), build)


def characteristic_polynomial(A) -> list:
    """Coefficients ``[c_0, ..., c_n]`` (``c_n = 1``) of ``det(lambda I - A)``.

    Faddeev-LeVerrier recursion, valid for CasADi symbols and numbers alike:
    ``M_k = A M_{k-1} + c_{n-k+1} I``, ``c_{n-k} = -tr(A M_k) / k``.
    """
    n = A.shape[0]
    eye = ca.DM.eye(n) if isinstance(A, (ca.MX, ca.SX, ca.DM)) else np.eye(n)
    mul = ca.mtimes if isinstance(A, (ca.MX, ca.SX, ca.DM)) else np.matmul
    tr = ca.trace if isinstance(A, (ca.MX, ca.SX, ca.DM)) else np.trace
    c = [None] * (n + 1)
    c[n] = 1.0
    Mk = 0 * eye
    for k in range(1, n + 1):
        Mk = mul(A, Mk) + c[n - k + 1] * eye
        c[n - k] = -tr(mul(A, Mk)) / k
    return c


def deflate_one(c: Sequence) -> list:
    """Coefficients of ``p(lambda) / (lambda - 1)`` (synthetic division; remainder dropped)."""
    n = len(c) - 1
    b = [None] * n
    b[n - 1] = c[n]
    for k in range(n - 1, 0, -1):
        b[k - 1] = c[k] + b[k]
    return b


def schur_cohn_conditions(c: Sequence, rho: float = 1.0) -> list:
    """Smooth conditions ``> 0`` for all roots of ``sum c_i z^i`` to lie in ``|z| < rho``.

    The roots ``z = rho mu`` of ``sum c_i z^i`` are those of ``a(mu) = sum a_i mu^i``
    with ``a_i = c_i rho^i`` (``a_n = c_n rho^n > 0``; no division, so the conditions
    keep the scale of the eigenvalues even for a small ``rho``). For ``n = 2, 3``
    these are the Jury conditions

    * ``n = 2``: ``a(1) > 0``, ``a(-1) > 0``, ``a_2 - a_0 > 0``;
    * ``n = 3``: ``a(1) > 0``, ``-a(-1) > 0``, ``a_3 -+ a_0 > 0`` and
      ``a_3^2 - a_0^2 -+ (a_0 a_2 - a_1 a_3) > 0``;

    otherwise the un-normalised Schur-Cohn reduction ``b_{i-1} = a_n a_i - a_0 a_{n-i}``
    (``i = 1..n``), each level contributing ``a_n -+ a_0 > 0``. All are
    polynomials in the coefficients; all roots lie strictly inside the disc iff
    every condition is ``> 0``, and a root on the circle makes one vanish.
    """
    n = len(c) - 1
    a = [c[i] * rho**i for i in range(n + 1)]
    if n == 1:
        return [a[1] - a[0], a[1] + a[0]]
    if n == 2:
        return [a[2] + a[1] + a[0], a[2] - a[1] + a[0], a[2] - a[0]]
    if n == 3:
        b = a[0] * a[2] - a[1] * a[3]
        return [a[3] + a[2] + a[1] + a[0], a[3] - a[2] + a[1] - a[0], a[3] - a[0],
                a[3] + a[0], a[3] ** 2 - a[0] ** 2 - b, a[3] ** 2 - a[0] ** 2 + b]
    out = []
    while len(a) > 1:
        an, a0 = a[-1], a[0]
        out += [an - a0, an + a0]
        m = len(a) - 1
        a = [an * a[i] - a0 * a[m - i] for i in range(1, m + 1)]
    return out


# ============================================================== problem data
@dataclass(frozen=True)
class DesignProblem:
    """What to optimise.

    Attributes
    ----------
    free
        ``{parameter: (lower, upper)}``: the free parameters and their bounds
        (also clipped to each parameter's valid range). Derived values (EduBot's
        ``J = M w^2/3``) keep their start values.
    objective
        ``'max-roll'`` (minimise ``max |roll_state|`` over the orbit), ``'fit'``
        (least squares to ``data``) or ``'none'`` (feasibility).
    rho_max
        Bound on the spectral radius of the non-trivial multipliers
        (``None``: no stability constraint).
    section
        ``{chart coordinate or state: value}`` prescribed at the gait's section
        state (e.g. ``{'hd': -0.35}``).
    data
        ``'fit'``: measured section states, rows in chart coordinates.
    weights
        ``'fit'``: weights of the chart coordinates (default ``1 / max(|mean|, 0.01)^2``).
    roll_state
        The state whose absolute maximum ``'max-roll'`` minimises.
    """

    free: Mapping[str, tuple[float, float]]
    objective: str = "max-roll"
    rho_max: float | None = 0.8
    section: Mapping[str, float] = field(default_factory=dict)
    data: np.ndarray | None = None
    weights: Sequence[float] | None = None
    roll_state: str = "th"

    def __post_init__(self) -> None:
        o = "DesignProblem"
        if not self.free:
            raise OptionError(f"{o}.free must name at least one parameter")
        for name, b in self.free.items():
            try:
                lo, hi = (float(v) for v in b)
            except (TypeError, ValueError):
                raise OptionError(f"{o}.free[{name!r}] = {b!r} is invalid: must be a pair "
                                  "(lower, upper)") from None
            if not lo <= hi or math.isnan(lo) or math.isnan(hi):
                raise OptionError(f"{o}.free[{name!r}] = {b!r} is invalid: need lower <= upper")
        check_choice(o, "objective", self.objective, OBJECTIVES)
        if self.rho_max is not None:
            check_range(o, "rho_max", self.rho_max, 0.0, 10.0, lower_strict=True)
        for k, v in self.section.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise OptionError(f"{o}.section[{k!r}] = {v!r} is invalid: must be finite")
        if self.objective == "fit":
            if self.data is None:
                raise OptionError(f"{o}.objective 'fit' needs data (measured section states)")
            d = np.atleast_2d(np.asarray(self.data, float))
            if not np.all(np.isfinite(d)):
                raise OptionError(f"{o}.data must be finite")


@dataclass(frozen=True)
class DesignOptions:
    """Options of :func:`optimize_design`.

    Attributes
    ----------
    max_iter, tol, print_level
        IPOPT iteration limit, tolerance and verbosity.
    hessian
        ``'auto'`` (default): ``'partial'`` with a radius bound, ``'exact'``
        without. ``'partial'``: the exact Hessian of the Lagrangian without the
        curvature of the Schur-Cohn rows, whose second derivatives are third
        derivatives of the flows (with them, ``'exact'`` takes ~30 s to build
        and 0.5 s per iteration for EduBot); it loses superlinear convergence
        only while the radius bound is active. ``'limited-memory'``: L-BFGS
        (cheap, but unreliable on these problems: it may stop at
        "acceptable" points, which the epigraph check then rejects).
    oversample
        RK samples per BVP step for the roll epigraph and the domain conditions.
    domain
        Impose the modes' domain conditions at the inner samples.
    min_duration
        Lower bound of every segment duration (s): keeps the event sequence
        strict (two events of a word cannot merge into a simultaneous one).
    feasibility_tol
        Largest elastic slack at the end of the feasibility phase for which
        the design constraints count as satisfiable.
    rho_tol
        Accepted excess of the verified spectral radius over ``rho_max``.
    section_tol, return_tol
        Accepted error of the prescribed coordinates and of the forward
        simulation's return to the section state.
    """

    max_iter: int = 300
    tol: float = 1e-10
    print_level: int = 0
    hessian: str = "auto"
    oversample: int = 1
    domain: bool = True
    min_duration: float = 1e-3
    feasibility_tol: float = 1e-7
    rho_tol: float = 1e-9
    section_tol: float = 1e-8
    return_tol: float = 1e-8

    def __post_init__(self) -> None:
        o = "DesignOptions"
        check_range(o, "max_iter", self.max_iter, 0, 100_000, integer=True)
        check_range(o, "tol", self.tol, 0.0, 1e-3, lower_strict=True)
        check_range(o, "print_level", self.print_level, 0, 12, integer=True)
        check_choice(o, "hessian", self.hessian, ("auto", "exact", "partial", "limited-memory"))
        check_range(o, "oversample", self.oversample, 1, 64, integer=True)
        check_range(o, "min_duration", self.min_duration, 0.0, 1.0)
        check_range(o, "feasibility_tol", self.feasibility_tol, 0.0, 1.0)
        check_range(o, "rho_tol", self.rho_tol, 0.0, 1.0)
        check_range(o, "section_tol", self.section_tol, 0.0, 1.0)
        check_range(o, "return_tol", self.return_tol, 0.0, 1.0)


class VerificationStatus(str, Enum):
    """Which check of :func:`verify_design` decided (:attr:`Verification.status`)."""

    VERIFIED = "verified"  #: every check passed
    NOT_SOLVED = "not_solved"  #: the gait re-solved at the optimum is no gait
    SPECTRAL_RADIUS = "spectral_radius"  #: the re-solved multipliers exceed ``rho_max``
    SECTION = "section"  #: a prescribed section coordinate is missed
    NO_RETURN = "no_return"  #: the forward simulation does not return to the section
    SEQUENCE = "sequence"  #: the forward simulation follows another event sequence
    RETURN_ERROR = "return_error"  #: the forward simulation returns too far away
    EPIGRAPH = "epigraph"  #: the epigraph variable is not the maximum roll (not a minimum)


@dataclass(frozen=True)
class Verification:
    """Independent check of a design optimum.

    Attributes
    ----------
    success, message
        All checks passed; otherwise the first failed check.
    status
        :class:`VerificationStatus`: the check that decided.
    solved
        The gait re-solved by :class:`GaitSolver` at the optimal parameters is
        converged and admissible.
    spectral_radius, multipliers
        From :meth:`GaitSolution.floquet` of the re-solved gait.
    section_errors
        ``|value - target|`` of every prescribed coordinate.
    return_error
        ``|P(q0) - q0|`` of a forward simulation (rtol 1e-12) of one return.
    max_roll
        ``max |roll_state|`` of the re-solved orbit on a grid four times finer
        than the optimiser's samples (so slightly above a ``'max-roll'`` optimum).
    objective
        The objective evaluated on the re-solved gait (``max_roll`` for
        ``'max-roll'``, the weighted squares for ``'fit'``, 0 for ``'none'``).
    """

    success: bool
    message: str
    solved: bool
    status: VerificationStatus = VerificationStatus.VERIFIED
    spectral_radius: float = math.nan
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    section_errors: Mapping[str, float] = field(default_factory=dict)
    return_error: float = math.nan
    return_events: tuple[str, ...] = ()
    max_roll: float = math.nan
    objective: float = math.nan
    solution: GaitSolution | None = field(default=None, repr=False, compare=False)

    @property
    def passed(self) -> bool:
        """Same as :attr:`success`."""
        return self.success

    def to_dict(self) -> dict:
        """JSON-ready summary (non-finite numbers as ``None``)."""
        return to_jsonable({
            "passed": self.success, "success": self.success, "status": self.status,
            "message": self.message, "solved": self.solved,
            "spectral_radius": float(self.spectral_radius),
            "multipliers": multipliers_json(self.multipliers),
            "section_errors": {k: float(v) for k, v in self.section_errors.items()},
            "return_error": float(self.return_error),
            "return_events": list(self.return_events),
            "max_roll": float(self.max_roll),
            "objective": float(self.objective),
        })


class DesignStatus(str, Enum):
    """How :func:`optimize_design` ended (:attr:`DesignResult.status`)."""

    SUCCESS = "success"  #: IPOPT converged and the optimum passed the verification
    INFEASIBLE = "infeasible"  #: the design constraints cannot all hold near the start
    NOT_SOLVED = "not_solved"  #: IPOPT stopped without a solution (iterations, restoration)
    NOT_VERIFIED = "not_verified"  #: IPOPT converged, the optimum failed a verification check


@dataclass(frozen=True)
class DesignResult:
    """Outcome of :func:`optimize_design`.

    Attributes
    ----------
    status, message
        :class:`DesignStatus` and what happened.
    success
        IPOPT converged *and* the optimum passed :class:`Verification`.
    ipopt_status, iterations, solve_time, build_time
        IPOPT return status, iterations and wall-clock seconds.
    params, free
        Optimal parameters (all, and the free ones by name).
    objective
        Objective value at the optimum (``max |th|`` in rad for ``'max-roll'``,
        the weighted sum of squares for ``'fit'``, 0 for ``'none'``).
    spectral_radius
        From the optimizer's symbolic Jacobian at the optimum.
    constraint_violation
        Largest violation of the NLP's constraints at the optimum.
    w, q0
        Optimal BVP decision vector and section state.
    active_bounds
        Variable bounds active at the optimum (free parameters, minimum durations).
    verification
        :class:`Verification` (``None`` if IPOPT did not converge).
    infeasible
        ``status is DesignStatus.INFEASIBLE``: the feasibility phase (minimum of
        an elastic slack ``s >= 0`` on the design constraints, the gait BVP and
        the domain conditions kept exact) ended with ``s > feasibility_tol`` or
        IPOPT detected infeasibility: no design within the bounds meets the
        constraints (a local statement).
    phase1
        ``(IPOPT status, iterations, slack)`` of the feasibility phase.
    """

    status: DesignStatus
    message: str
    ipopt_status: str
    iterations: int
    solve_time: float
    build_time: float
    params: dict[str, float]
    free: dict[str, float]
    objective: float
    spectral_radius: float
    constraint_violation: float
    w: np.ndarray
    q0: np.ndarray
    problem: DesignProblem
    active_bounds: tuple[str, ...] = ()
    verification: Verification | None = None
    phase1: tuple[str, int, float] = ("", 0, math.nan)

    @property
    def success(self) -> bool:
        """IPOPT converged and the optimum passed the verification."""
        return self.status is DesignStatus.SUCCESS

    @property
    def infeasible(self) -> bool:
        """No design within the bounds meets the constraints (see the class docstring)."""
        return self.status is DesignStatus.INFEASIBLE

    @property
    def solution(self) -> GaitSolution | None:
        """The verified gait at the optimal parameters."""
        return None if self.verification is None else self.verification.solution

    def to_dict(self) -> dict:
        """JSON-ready summary (non-finite numbers as ``None``)."""
        return to_jsonable({
            "success": self.success, "status": self.status, "message": self.message,
            "ipopt_status": self.ipopt_status,
            "iterations": self.iterations, "solve_time": self.solve_time,
            "build_time": self.build_time, "free": self.free, "parameters": self.params,
            "objective": self.problem.objective, "objective_value": float(self.objective),
            "rho_max": self.problem.rho_max, "spectral_radius": float(self.spectral_radius),
            "constraint_violation": float(self.constraint_violation),
            "section": [float(v) for v in self.q0],
            "active_bounds": list(self.active_bounds),
            "infeasible": self.infeasible,
            "feasibility_phase": {"ipopt_status": self.phase1[0], "iterations": self.phase1[1],
                                  "slack": float(self.phase1[2])},
            "verification": None if self.verification is None else self.verification.to_dict(),
        })


# ================================================================ the solver
def _section_index(system, name: str) -> tuple[str, int]:
    sec = system.require_section()
    if name in sec.chart_names:
        return "chart", sec.chart_names.index(name)
    if name in system.state_names:
        return "state", system.state_names.index(name)
    raise OptionError(f"section coordinate {name!r} is neither a chart coordinate "
                      f"{sec.chart_names} nor a state {system.state_names}")


def _samples(bvp: ShootingBVP, w, P, oversample: int):
    """Per segment: states at the RK steps (without the segment's last state), domain values."""
    sys_, sch, L = bvp.system, bvp.schedule, bvp.layout
    pm = P[: sys_.np]
    pl = ca.vertcat(pm, L.lam(w))
    X_all, D_all = [], []
    for j, m in enumerate(sch.modes):
        F = flow_function(sys_, m, bvp.options.steps_per_node * oversample, bvp.energy,
                          keep=True)
        K = L.nodes[j]
        cols = [F(L.X(w, j, k), L.T(w)[j] / K, pl)[:, :-1] for k in range(K)]
        X = ca.horzcat(*cols)
        X_all.append(X)
        dom = sys_.function("domain", m)
        if dom.nnz_out(0) and X.shape[1] > 1:
            n = X.shape[1] - 1  # inner samples: the segment's start lies on a guard
            D_all.append(ca.vec(dom.map(n)(X[:, 1:], ca.repmat(pm, 1, n))))
    return ca.horzcat(*X_all), (ca.vertcat(*D_all) if D_all else ca.MX(0, 1))


class _DesignNLP:
    """The IPOPT problem of one design structure, built once and solved for any values.

    Structure: the BVP, the free parameters, the objective kind, whether the
    radius bound is imposed, the prescribed coordinates (names), the number
    of data rows, the fixed parameter values and the discretisation options.
    Values (NLP parameters): ``rho_max``, the targets, the data and weights;
    bounds are IPOPT's variable bounds.
    """

    def __init__(self, start: GaitSolution, idx: Sequence[int], problem: DesignProblem,
                 n_data: int, opt: DesignOptions) -> None:
        t0 = time.perf_counter()
        system, bvp = start.system, start.bvp
        self.system, self.bvp = system, bvp
        sec = system.require_section()
        L = bvp.layout
        d = len(sec.chart_names)
        self.idx = list(idx)
        nf = len(self.idx)
        P0 = bvp.nlp_params(start.params, start.energy if bvp.energy else None)
        self.P0 = P0
        w = ca.MX.sym("w", L.size)
        theta = ca.MX.sym("theta", nf)
        E = np.zeros((len(P0), nf))
        E[self.idx, range(nf)] = 1.0
        Pexpr = ca.DM(P0) + ca.mtimes(ca.DM(E), theta - ca.DM(P0[self.idx]))
        pm = Pexpr[: system.np]
        sections = tuple(problem.section)
        n_par = 1 + len(sections) + n_data * d + d + 2
        pp = ca.MX.sym("pp", n_par)
        rho = pp[0]
        targets = pp[1: 1 + len(sections)]
        data = ca.reshape(pp[1 + len(sections): 1 + len(sections) + n_data * d], d, n_data)
        wts = pp[n_par - d - 2: n_par - 2]
        alpha, beta = pp[n_par - 2], pp[n_par - 1]

        g, lbg, ubg, labels = [bvp.residual(w, Pexpr)], [np.zeros(L.size)], [np.zeros(L.size)], \
            ["BVP residual"] * L.size
        z0 = L.z0(w)
        q0_expr = system.function("chart")(z0, pm)
        # elastic slack s >= 0 of the design constraints: phase 1 minimises it (feasibility),
        # phase 2 fixes it at 0
        s = ca.MX.sym("s")
        for k, name in enumerate(sections):
            kind, i = _section_index(system, name)
            err = (q0_expr if kind == "chart" else z0)[i] - targets[k]
            g += [err + s, err - s]
            lbg += [[0.0], [-np.inf]]
            ubg += [[np.inf], [0.0]]
            labels += [f"prescribed section coordinate {name}"] * 2
        # flow Jacobians with the fixed parameter values folded in: d/d(x0, T, theta) only
        x0s, Ts = ca.SX.sym("x0", system.nx), ca.SX.sym("T")
        ths, lams = ca.SX.sym("theta", nf), ca.SX.sym("lam")
        pl_sx = ca.SX(np.append(P0[: system.np], 0.0))
        for k, i in enumerate(self.idx):
            pl_sx[i] = ths[k]
        pl_sx[system.np] = lams
        phi = {}
        for m in sorted(set(bvp.schedule.modes)):
            F = flow_function(system, m, bvp.options.steps_per_node, bvp.energy)
            phi[m] = ca.Function(f"phi_{len(phi)}", [x0s, Ts, ths, lams],
                                 [ca.jacobian(F(x0s, Ts, pl_sx), x0s)])
        lam = L.lam(w)
        Jexpr = saltation_product(bvp, w, Pexpr,
                                  lambda m, x0, dt: phi[m](x0, dt, theta, lam)).jacobian
        self.jac = ca.Function("J", [w, theta], [Jexpr])
        self.n_schur = 0
        if problem.rho_max is not None:
            c = characteristic_polynomial(Jexpr)
            if bvp.energy is not None:
                c = deflate_one(c)  # the energy multiplier 1
            conds = schur_cohn_conditions(c, rho)
            self.n_schur = len(conds)
            sc_row = sum(int(v.shape[0]) for v in g)  # first Schur-Cohn row
            g_sc = len(g)
            g.append(ca.vertcat(*conds) + s)
            lbg.append(np.zeros(len(conds)))
            ubg.append(np.full(len(conds), np.inf))
            labels += [f"Schur-Cohn condition {k} (spectral radius bound)"
                       for k in range(len(conds))]
        Xs, Ds = _samples(bvp, w, Pexpr, opt.oversample)
        if opt.domain and Ds.shape[0]:
            g.append(Ds)
            lbg.append(np.zeros(Ds.shape[0]))
            ubg.append(np.full(Ds.shape[0], np.inf))
            labels += ["mode domain condition (inner RK sample)"] * Ds.shape[0]
        x_parts = [w, theta]
        self.roll = None
        if problem.objective == "max-roll":
            if problem.roll_state not in system.state_names:
                raise OptionError(f"roll_state {problem.roll_state!r} is not a state "
                                  f"{system.state_names}")
            roll = Xs[system.state_names.index(problem.roll_state), :].T
            self.roll = ca.Function("roll", [w, theta], [roll])
            r = ca.MX.sym("r")
            n_s = roll.shape[0]
            g += [r - roll, r + roll]
            lbg += [np.zeros(n_s), np.zeros(n_s)]
            ubg += [np.full(n_s, np.inf), np.full(n_s, np.inf)]
            labels += ["roll epigraph r >= +-roll"] * (2 * n_s)
            x_parts.append(r)
            self.roll_scale = max(float(np.max(np.abs(np.asarray(
                self.roll(start.w, P0[self.idx]))))), 1e-6)
            f = r / self.roll_scale
            obj = r
        elif problem.objective == "fit":
            f = 0
            for k in range(n_data):
                diff = q0_expr - data[:, k]
                f = f + ca.dot(wts * diff, diff)
            obj = f
        else:
            f = obj = ca.MX(0)
        x_parts.append(s)
        X = ca.vertcat(*x_parts)
        G = ca.vertcat(*g)
        f = alpha * f + beta * s
        self.obj = ca.Function("obj", [X, pp], [obj])
        self.g_fun = ca.Function("g", [X, pp], [G])
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.labels = labels
        self.n_x = X.shape[0]
        self.n_par = n_par
        hess = opt.hessian
        if hess == "auto":
            hess = "partial" if problem.rho_max is not None else "exact"
        extra = {}
        if hess == "partial" and self.n_schur:
            # exact Hessian of the Lagrangian without the Schur-Cohn rows: their curvature
            # needs third derivatives of the flows (~30 s to build for EduBot)
            lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", G.shape[0])
            keep = np.r_[0:sc_row, sc_row + self.n_schur:G.shape[0]]
            G_keep = ca.vertcat(*[v for k, v in enumerate(g) if k != g_sc])
            lag = lam_f * f + ca.dot(lam_g[list(keep)], G_keep)
            H = ca.triu(ca.hessian(lag, X)[0])
            extra["hess_lag"] = ca.Function("nlp_hess_l", [X, pp, lam_f, lam_g], [H],
                                            ["x", "p", "lam_f", "lam_g"],
                                            ["triu_hess_gamma_x_x"])
            hess = "exact"
        elif hess == "partial":
            hess = "exact"
        ipopt = {
            "print_level": opt.print_level, "sb": "yes", "tol": opt.tol,
            "constr_viol_tol": opt.tol, "max_iter": opt.max_iter, "mu_strategy": "adaptive",
            "hessian_approximation": hess, "bound_relax_factor": 0.0,
            "limited_memory_max_history": 30,
        }
        self.solver = ca.nlpsol("design", "ipopt", {"x": X, "p": pp, "f": f, "g": G}, {
            "ipopt": ipopt, "print_time": False, "error_on_fail": False,
            "show_eval_warnings": False, **extra,
        })
        self.build_time = time.perf_counter() - t0


#: weight of the (scaled) objective in the feasibility phase: small, but it keeps the
#: epigraph variable from drifting away under the barrier terms
_PHASE1_WEIGHT = 1e-6


def _free_bounds(system, problem: DesignProblem):
    idx, lb, ub = [], [], []
    for n, b in problem.free.items():
        par = system.parameter(n)  # ParameterError with the valid names
        lo, hi = (float(v) for v in b)
        lo, hi = max(lo, par.lower), min(hi, par.upper)
        if lo > hi:
            raise ParameterError(f"bounds {tuple(b)} of {n} do not meet its valid range "
                                 f"({par.range_text()})")
        if par.lower_strict and lo <= par.lower:
            lo = par.lower + 1e-9 * max(1.0, abs(par.lower))
        idx.append(system.parameter_names.index(n))
        lb.append(lo)
        ub.append(hi)
    return idx, np.array(lb), np.array(ub)


def optimize_design(
    start: GaitSolution,
    problem: DesignProblem,
    options: DesignOptions | None = None,
) -> DesignResult:
    """Optimise a gait and its free parameters; verify the optimum independently.

    Parameters
    ----------
    start
        A solved gait: its BVP (sequence, nodes), decision vector and
        parameters are the starting point (free parameters are clipped to
        their bounds).
    problem
        :class:`DesignProblem`.
    options
        :class:`DesignOptions`.

    Returns
    -------
    DesignResult
        ``success`` only if IPOPT converged and the optimum passed every
        check of :class:`Verification`; otherwise ``message`` says why (e.g.
        ``infeasible: IPOPT Infeasible_Problem_Detected``).

    Raises
    ------
    ParameterError
        Unknown free parameter, or bounds outside its valid range.
    OptionError
        Unknown section coordinate or roll state, data of the wrong width.

    Notes
    -----
    The NLP is built once per problem structure (free parameters, objective,
    radius bound on or off, prescribed coordinate names, number of data rows,
    fixed parameter values) and BVP, and kept in ``bvp.cache`` under
    ``('design_nlp', structure...)``: ``rho_max``, targets, data,
    weights and bounds are values, so related problems are solved without a
    rebuild (``build_time`` is 0 then).
    """
    opt = options or DesignOptions()
    system, bvp = start.system, start.bvp
    if not start.converged:
        raise ModelError(f"optimize_design needs a converged start gait: {start.message}")
    sec = system.require_section()
    L = bvp.layout
    d = len(sec.chart_names)
    idx, lb_t, ub_t = _free_bounds(system, problem)
    for name in problem.section:
        _section_index(system, name)
    data = np.zeros((0, d))
    if problem.objective == "fit":
        data = np.atleast_2d(np.asarray(problem.data, float))
        if data.shape[1] != d:
            raise OptionError(f"data rows must have {d} entries {sec.chart_names}, got "
                              f"{data.shape[1]}")
    wts = np.ones(d)
    if problem.objective == "fit":
        wts = (np.asarray(problem.weights, float) if problem.weights is not None
               else 1.0 / np.maximum(np.abs(data.mean(axis=0)), 1e-2) ** 2)
        if wts.shape != (d,) or np.any(wts < 0) or not np.all(np.isfinite(wts)):
            raise OptionError(f"weights must be {d} finite values >= 0, got {wts}")
    P0 = bvp.nlp_params(start.params, start.energy if bvp.energy else None)
    key = ("design_nlp", tuple(idx), problem.objective, problem.rho_max is not None,
           tuple(problem.section), len(data), problem.roll_state, P0.tobytes(), opt)
    built = key not in bvp.cache
    nlp = bvp.cache.get(key, lambda: _DesignNLP(start, idx, problem, len(data), opt))
    build_time = nlp.build_time if built else 0.0
    pp = np.concatenate([[problem.rho_max if problem.rho_max is not None else 1.0],
                         [float(v) for v in problem.section.values()], data.ravel(), wts,
                         [_PHASE1_WEIGHT, 1.0]])
    theta0 = np.clip(start.params[idx], lb_t, ub_t)
    lbw, ubw = bvp.bounds()
    lbw[L.i_T] = opt.min_duration
    x0 = [start.w, theta0]
    lbx, ubx = [lbw, lb_t], [ubw, ub_t]
    if nlp.roll is not None:
        x0.append([float(np.max(np.abs(np.asarray(nlp.roll(start.w, theta0)))))])
        lbx.append([0.0])
        ubx.append([np.inf])
    x0 = np.concatenate([np.ravel(v) for v in x0] + [[0.0]])
    lbx = np.concatenate([np.ravel(v) for v in lbx] + [[0.0]])
    ubx = np.concatenate([np.ravel(v) for v in ubx] + [[np.inf]])
    nf = len(idx)
    # phase 1: the smallest elastic slack of the design constraints (0: feasible)
    g0 = np.asarray(nlp.g_fun(x0, pp)).ravel()
    x0[-1] = float(np.max(np.maximum(np.maximum(nlp.lbg - g0, g0 - nlp.ubg), 0.0)[
        L.size:])) if len(g0) > L.size else 0.0
    t0 = time.perf_counter()
    res1 = nlp.solver(x0=x0, p=pp, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    st1 = nlp.solver.stats()
    status1 = str(st1.get("return_status", "unknown"))
    it1 = int(st1.get("iter_count", -1))
    x1 = np.asarray(res1["x"]).ravel()
    slack = float(x1[-1])
    phase1 = (status1, it1, slack)
    if ipopt_converged(status1) and slack <= opt.feasibility_tol:
        # phase 2: the objective with the slack fixed at 0, from the start gait (the local
        # optimum nearest to it); from the feasible point of phase 1 if that fails
        pp[-2:] = [1.0, 0.0]
        lbx[-1] = ubx[-1] = 0.0
        x0[-1] = x1[-1] = 0.0
        res = nlp.solver(x0=x0, p=pp, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
        stats = nlp.solver.stats()
        if not ipopt_converged(stats.get("return_status")):
            res = nlp.solver(x0=x1, p=pp, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
            stats = nlp.solver.stats()
    else:
        res, stats = res1, st1
    solve_time = time.perf_counter() - t0
    status = str(stats.get("return_status", "unknown"))
    iters = int(stats.get("iter_count", -1)) + (it1 if res is not res1 else 0)
    xo = np.asarray(res["x"]).ravel()
    gv = np.asarray(res["g"]).ravel()
    sl = float(xo[-1])
    viol_v = np.maximum(np.maximum(nlp.lbg - gv, gv - nlp.ubg), 0.0)
    viol = float(np.max(viol_v)) if len(viol_v) else 0.0
    w_opt, th_opt = xo[: L.size], xo[L.size: L.size + nf]
    p_opt = np.asarray(start.params, float).copy()
    p_opt[idx] = th_opt
    mults = np.linalg.eigvals(np.asarray(nlp.jac(w_opt, th_opt)))
    if bvp.energy is not None:  # drop the energy multiplier (closest to 1)
        mults = np.delete(mults, int(np.argmin(np.abs(mults - 1))))
    rho = float(np.max(np.abs(mults)))
    objective = float(nlp.obj(xo, pp))
    q0_opt = np.asarray(system.function("chart")(w_opt[L.i_z0], p_opt)).ravel()
    at_bound = [f"segment {j} duration" for j in range(L.n_seg)
                if w_opt[L.i_T][j] <= opt.min_duration * (1 + 1e-6)]
    at_bound += [f"{n} {'lower' if v <= lo + 1e-9 * max(1, abs(lo)) else 'upper'}"
                 for n, v, lo, hi in zip(problem.free, th_opt, lb_t, ub_t, strict=True)
                 if v <= lo + 1e-9 * max(1, abs(lo)) or v >= hi - 1e-9 * max(1, abs(hi))]
    common = dict(ipopt_status=status, iterations=iters, solve_time=solve_time,
                  build_time=build_time, params=system.param_dict(p_opt),
                  free=dict(zip(problem.free, map(float, th_opt), strict=True)),
                  objective=objective, spectral_radius=rho, constraint_violation=viol,
                  w=w_opt, q0=q0_opt, problem=problem, active_bounds=tuple(at_bound),
                  phase1=phase1)
    if res is res1:  # phase 1 decided
        if status1 == "Infeasible_Problem_Detected" or (ipopt_converged(status1)
                                                         and slack > opt.feasibility_tol):
            what = _violated(system, problem, w_opt[L.i_z0], q0_opt, rho)
            return DesignResult(DesignStatus.INFEASIBLE, f"infeasible: the design constraints "
                                f"cannot all hold near the start within the bounds (feasibility "
                                f"phase: IPOPT {status1}, smallest violation {sl:.3g}{what})",
                                **common)
        return DesignResult(DesignStatus.NOT_SOLVED, f"not solved: feasibility phase IPOPT "
                            f"{status1} after {it1} iterations (violation {sl:.3g})", **common)
    if not ipopt_converged(status) or viol > 1e3 * opt.tol:
        worst = nlp.labels[int(np.argmax(viol_v))] if viol > 0 else "-"
        infeasible = status == "Infeasible_Problem_Detected"
        verdict = "infeasible" if infeasible else "not solved"
        return DesignResult(DesignStatus.INFEASIBLE if infeasible else DesignStatus.NOT_SOLVED,
                            f"{verdict}: IPOPT {status} after {iters} iterations; "
                            f"largest violation {viol:.3g} ({worst})", **common)
    ver = verify_design(start, p_opt, w_opt, problem, opt)
    if ver.success and nlp.roll is not None:
        # the epigraph must be tight: r = max |roll| over the NLP's samples
        gap = abs(objective - float(np.max(np.abs(np.asarray(nlp.roll(w_opt, th_opt))))))
        if gap > 1e-6 * max(1.0, abs(objective)):
            ver = replace(ver, success=False, status=VerificationStatus.EPIGRAPH,
                          message=f"the epigraph variable {objective:.6g} "
                          f"is {gap:.3g} above the maximum roll: not a minimum")
    msg = ("optimum found and verified" if ver.success
           else f"optimum not verified: {ver.message}")
    return DesignResult(DesignStatus.SUCCESS if ver.success else DesignStatus.NOT_VERIFIED, msg,
                        verification=ver, **common)


def _violated(system, problem: DesignProblem, z0, q0, rho: float) -> str:
    """Which design constraints the least-violation point misses (for the message)."""
    parts = []
    if problem.rho_max is not None and rho > problem.rho_max:
        parts.append(f"spectral radius {rho:.4g} > rho_max {problem.rho_max:g}")
    for name, target in problem.section.items():
        kind, i = _section_index(system, name)
        val = float((q0 if kind == "chart" else z0)[i])
        if abs(val - target) > 1e-8:
            parts.append(f"{name} = {val:.6g} instead of {target:g}")
    return "; at that point " + ", ".join(parts) if parts else ""


def verify_design(
    start: GaitSolution, params: np.ndarray, w: np.ndarray, problem: DesignProblem,
    options: DesignOptions | None = None,
) -> Verification:
    """Check a design independently of the optimiser (see :class:`Verification`)."""
    opt = options or DesignOptions()
    system, bvp = start.system, start.bvp
    solver = start.solver
    if solver is None or solver.bvp is not bvp:
        solver = GaitSolver(system, bvp.schedule.events, bvp.options, bvp.energy,
                            SolveOptions(), nodes=bvp.layout.nodes)
    sol = solver.solve(params, w, energy=start.energy)
    if not sol.success:
        return Verification(False, f"the gait at the optimal parameters: {sol.message}", False,
                            VerificationStatus.NOT_SOLVED, solution=sol)
    fl = sol.floquet()
    rho = fl.spectral_radius
    errs = {}
    for name, target in problem.section.items():
        kind, i = _section_index(system, name)
        val = sol.q0[i] if kind == "chart" else sol.z0[i]
        errs[name] = abs(float(val) - float(target))
    P = bvp.nlp_params(sol.params, sol.energy if bvp.energy else None)
    ir = system.state_names.index(problem.roll_state) if problem.roll_state in \
        system.state_names else 0
    max_roll = float(max(np.max(np.abs(seg.X[ir])) for seg in bvp.sample(sol.w, P)))
    rm = ReturnMap(system, sol.params, mirrored=bvp.options.closing == "symmetry",
                   options=SimOptions(rtol=1e-12, atol=1e-14, t_max=10 * max(sol.period, 0.1)))
    r = rm.evaluate(sol.q0)
    ret_err = float(np.max(np.abs(r.q - sol.q0))) if r.success else math.inf
    if problem.objective == "max-roll":
        obj = max_roll
    elif problem.objective == "fit":
        data = np.atleast_2d(np.asarray(problem.data, float))
        wts = (np.asarray(problem.weights, float) if problem.weights is not None
               else 1.0 / np.maximum(np.abs(data.mean(axis=0)), 1e-2) ** 2)
        obj = float(np.sum(wts * (sol.q0 - data) ** 2))
    else:
        obj = 0.0
    kw = dict(solved=True, spectral_radius=rho, multipliers=fl.multipliers,
              section_errors=errs, return_error=ret_err, return_events=tuple(r.events),
              max_roll=max_roll, objective=obj, solution=sol)
    if problem.rho_max is not None and rho > problem.rho_max + opt.rho_tol:
        return Verification(False, f"spectral radius {rho:.10g} > rho_max {problem.rho_max:g}",
                            status=VerificationStatus.SPECTRAL_RADIUS, **kw)
    bad = {k: v for k, v in errs.items() if v > opt.section_tol}
    if bad:
        return Verification(False, f"prescribed section coordinates missed: {bad}",
                            status=VerificationStatus.SECTION, **kw)
    if not r.success:
        return Verification(False, f"the forward simulation does not return: {r.message}",
                            status=VerificationStatus.NO_RETURN, **kw)
    if tuple(r.events) != tuple(bvp.schedule.events):
        return Verification(False, f"the forward simulation follows {' '.join(r.events)}, "
                            f"not {bvp.schedule.word}",
                            status=VerificationStatus.SEQUENCE, **kw)
    if ret_err > opt.return_tol:
        return Verification(False, f"the forward simulation returns {ret_err:.3g} away from "
                            f"the section state (> {opt.return_tol:g})",
                            status=VerificationStatus.RETURN_ERROR, **kw)
    return Verification(True, "re-solved, multipliers, section coordinates and forward "
                        "simulation verified", **kw)
