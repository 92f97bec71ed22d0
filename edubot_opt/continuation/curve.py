"""Two-parameter continuation: curves of folds, period doublings, Neimark-Sacker points
and event-sequence boundaries.

A codimension-one point of a gait is posed as the gait BVP ``G(w, mu) = 0``
augmented by its defining condition on the return-map Jacobian ``J`` (the map
whose eigenvalues are the non-trivial multipliers: the half-stride map of a
mirrored gait, the ``n``-fold map of a period-``n`` BVP), built symbolically
from the saltation-matrix product of the BVP's own unknowns
(:func:`~edubot_opt.orbit.floquet.saltation_product`), so the augmented system
is differentiated exactly:

* ``fold``: ``(J - I) v = 0``, ``c . v = 1``;
* ``pd`` (period doubling): ``(J + I) v = 0``, ``c . v = 1``;
* ``ns`` (Neimark-Sacker): ``(J^2 - 2 kappa J + I) v = 0``, ``v . v = 1``,
  ``u . v = 0``, with ``kappa = cos(theta)`` of the pair ``exp(+-i theta)``;
* ``sequence``: a segment's duration is zero (``T_j = 0``: the segment
  shrinks away, or the two events that bound it coincide), or an unscheduled
  guard ``h`` of segment ``j`` grazes: an extra unknown ``t*`` with
  ``h(x(t*)) = 0`` and ``dh/dt(x(t*)) = 0``.

``c`` (``u``) are fixed border vectors (the eigenvector at the start, and its
companion in the kernel), renewed when the eigenvector turns away from them.
The unknowns ``X = (w, v [, kappa | t*], mu_1 / s_1, mu_2 / s_2)`` trace a
curve; each step is a predictor along its tangent and a Newton corrector on the
square system plus the pseudo-arclength row (the augmented system is square and
its exact Jacobian is at hand, so Newton converges quadratically; IPOPT with an
exact Hessian would need third derivatives of the flows).

Along a curve, every point is checked for admissibility in its event word
(durations, guard margins, domains); where the check fails the crossing is
located and the curve stops there with a ``sequence_boundary`` special point
(a codimension-two point). Codimension-two points are located by test
functions on ``J``'s characteristic polynomial ``p(lam) = det(lam I - J)``:

* fold curves: ``fold_flip`` (``p(-1)``: a multiplier -1), ``resonance_1_1``
  (``p'(1)``: a double multiplier +1);
* period-doubling curves: ``fold_flip`` (``p(1)``), ``resonance_1_2``
  (``p'(-1)``: a double -1);
* Neimark-Sacker curves: ``resonance_1_1`` / ``_1_2`` / ``_1_3`` / ``_1_4``
  (``kappa = 1, -1, -1/2, 0``), ``fold_ns`` / ``flip_ns`` (another multiplier
  at +1 / -1: ``p(+-1) / (2 -+ 2 kappa)``).

Fixed-energy (conservative) BVPs are refused: their multipliers are those of
the map restricted to the energy level, which this formulation does not pose.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum

import casadi as ca
import numpy as np

from edubot_opt.continuation.branch import Branch, BranchPoint, BranchStatus, SpecialPoint
from edubot_opt.continuation.locate import secant_locate
from edubot_opt.continuation.sequence import reposed_words, reposings
from edubot_opt.core import signals
from edubot_opt.core.errors import ModelError, OptionError, ParameterError
from edubot_opt.core.jsonio import multipliers_json, to_jsonable
from edubot_opt.core.validate import check_choice, check_range
from edubot_opt.orbit.floquet import _flow_jacobians, saltation_product
from edubot_opt.orbit.solve import (
    GaitSolution,
    GaitSolver,
    GaitStatus,
    check_admissibility_fast,
    segment_margins,
)
from edubot_opt.orbit.transcription import choose_nodes, flow_function

__all__ = ["CurveKind", "CurveOptions", "CurvePoint", "Curve", "continue_curve", "curve_start",
           "SPECIAL_TYPES"]


class CurveKind(str, Enum):
    """What a curve continues."""

    FOLD = "fold"  #: a fold (saddle-node): a multiplier +1
    PD = "pd"  #: a period doubling: a multiplier -1
    NS = "ns"  #: a Neimark-Sacker point: a complex pair on the unit circle
    SEQUENCE = "sequence"  #: an event-sequence boundary (zero duration, grazing)

    def __str__(self) -> str:
        return self.value


#: the special-point type of a one-parameter branch that starts each kind of curve
SPECIAL_TYPES = {CurveKind.FOLD: "fold", CurveKind.PD: "period_doubling",
                 CurveKind.NS: "neimark_sacker", CurveKind.SEQUENCE: "sequence_change"}

#: boundary kinds of ``kind='sequence'``
BOUNDARIES = ("duration", "graze")
#: re-posed words tried beyond a sequence boundary
MAX_REPOSINGS = 6


@dataclass(frozen=True)
class CurveOptions:
    """Settings of :func:`continue_curve`.

    Attributes
    ----------
    ds, ds_min, ds_max
        Initial, smallest and largest step in scaled arclength (the parameters
        divided by ``scale``, the BVP unknowns and the auxiliary unknowns as they are).
    grow, shrink
        Step factors after an easy step (``<= easy_iterations`` Newton iterations) / a failure.
    easy_iterations
        Newton iterations of an easy step.
    max_points
        Largest number of curve points, the start point included.
    tol
        Newton tolerance on the largest residual of the augmented system (the
        BVP rows are the gait BVP's, whose solutions are accepted to
        ``SolveOptions.tol``; the default equals it).
    max_iter
        Newton iterations per corrector solve.
    locate_tol
        Special points are located to this distance in scaled arclength.
    scale
        ``(s_1, s_2)``: scales of ``param`` and ``param2`` in the arclength
        (0: the parameter's value at the start, or 1 if that is 0).
    full_check_every
        Every point is checked for admissibility on the fine RK grid; every
        ``full_check_every``-th point, the special points and the last point
        also by the independent adaptive simulation (0: every point).
    detect
        Locate codimension-two points by their test functions.
    monitor
        Check admissibility along the curve and stop at a sequence boundary.
    sequence_changes
        Beyond a sequence boundary, try the re-posed words (a BVP solve each, in
        the old orbit split at the inserted events, then from the section state)
        at the failed step's parameters, and go on in the first admissible one
        that continues the old orbit (fold / pd / ns curves). Off by default: each
        new word builds a BVP (about 10 s for EduBot), and the EduBot curves end
        where no word continues (the attempts are kept in the special point's
        ``tried``).
    max_sequence_changes
        Upper bound on re-posings along one curve.
    """

    ds: float = 0.02
    ds_min: float = 1e-6
    ds_max: float = 0.1
    grow: float = 1.5
    shrink: float = 0.5
    easy_iterations: int = 3
    max_points: int = 200
    tol: float = 1e-12
    max_iter: int = 12
    locate_tol: float = 1e-9
    scale: tuple[float, float] = (0.0, 0.0)
    full_check_every: int = 10
    detect: bool = True
    monitor: bool = True
    sequence_changes: bool = False
    max_sequence_changes: int = 4

    def __post_init__(self) -> None:
        o = "CurveOptions"
        check_range(o, "ds_min", self.ds_min, 0.0, lower_strict=True)
        check_range(o, "ds_max", self.ds_max, self.ds_min)
        check_range(o, "ds", self.ds, self.ds_min, self.ds_max)
        check_range(o, "grow", self.grow, 1.0)
        check_range(o, "shrink", self.shrink, 0.0, 1.0, lower_strict=True, upper_strict=True)
        check_range(o, "easy_iterations", self.easy_iterations, 0, integer=True)
        check_range(o, "max_points", self.max_points, 1, 10**6, integer=True)
        check_range(o, "tol", self.tol, 0.0, 1e-3, lower_strict=True)
        check_range(o, "max_iter", self.max_iter, 1, 1000, integer=True)
        check_range(o, "locate_tol", self.locate_tol, 0.0, lower_strict=True)
        if not isinstance(self.scale, (tuple, list)) or len(self.scale) != 2:
            raise OptionError(f"CurveOptions.scale = {self.scale!r} is invalid: must be two "
                              "numbers (s_1, s_2) >= 0")
        for k, s in enumerate(self.scale):
            check_range(o, f"scale[{k}]", s, 0.0)
        object.__setattr__(self, "scale", tuple(float(s) for s in self.scale))
        check_range(o, "full_check_every", self.full_check_every, 0, integer=True)
        check_range(o, "max_sequence_changes", self.max_sequence_changes, 0, integer=True)


@dataclass
class CurvePoint(BranchPoint):
    """One point of a curve: a gait at ``(param, param2)`` and its defining condition.

    ``condition``: for fold / pd / ns curves ``multiplier`` (``{"re", "im",
    "abs"}`` of the critical one), ``eigenvector`` (``v``) and, for ns,
    ``kappa`` and ``angle`` (``theta``); for sequence curves ``boundary``,
    ``segment``, ``guard`` and ``value`` (the duration, or the guard at the
    grazing instant ``time``).
    """

    param2: float = math.nan
    condition: dict = field(default_factory=dict)
    #: the curve's unknowns ``(w, aux, param / s_1, param2 / s_2)`` (``tangent`` is
    #: the curve's tangent in them); ``w`` is the gait BVP's decision vector alone
    x: np.ndarray | None = None

    def to_dict(self) -> dict:
        d = super().to_dict()
        d["param2"] = self.param2
        d["condition"] = to_jsonable(self.condition)
        d["x"] = None if self.x is None else self.x.tolist()
        return d


@dataclass
class Curve(Branch):
    """A continued curve of codimension-one points in ``(param, param2)``.

    ``points`` are :class:`CurvePoint`; ``special_points`` the located
    codimension-two points (``fold_flip``, ``resonance_1_1`` ... ``_1_4``,
    ``fold_ns``, ``flip_ns``, ``sequence_boundary``) and the ``end``;
    ``status`` a :class:`~edubot_opt.continuation.branch.BranchStatus`:
    ``completed`` (left the ``bounds`` box: the last point is on its edge),
    ``max_points``, ``ended`` (stopped at a sequence boundary, or where a
    parameter leaves its valid range), ``stalled`` (the step fell below
    ``ds_min``). ``user`` special points are the values asked for with ``at``;
    ``elapsed`` is the wall-clock time of the run (s).
    """

    kind: CurveKind = CurveKind.FOLD
    param2: str = ""
    boundary: dict = field(default_factory=dict)
    bounds: dict = field(default_factory=dict)
    elapsed: float = 0.0
    #: ``(s_1, s_2)``: the parameter scales of the arclength (and of ``CurvePoint.x``)
    scale: tuple = ()

    @property
    def values2(self) -> np.ndarray:
        return np.array([p.param2 for p in self.points])

    def to_dict(self) -> dict:
        d = super().to_dict()
        d.update({"kind": self.kind.value, "param2": self.param2,
                  "boundary": to_jsonable(dict(self.boundary)),
                  "bounds": {k: list(v) for k, v in self.bounds.items()},
                  "elapsed": self.elapsed, "scale": list(self.scale)})
        return d


# ------------------------------------------------------------------ the system
def _sequence_rows(bvp, w, pm, boundary: dict):
    """``(aux, rows, x(t*))`` of a sequence boundary (``x(t*)`` ``None`` for a duration).

    ``duration``: ``T_j = 0``; ``graze``: ``h(x(t*)) = 0`` and ``dh/dt = 0`` with
    ``x(t*)`` the RK flow of segment ``j`` from its start, in as many steps as the
    BVP takes over the whole segment (so at most the BVP's step size).
    """
    sys_, L = bvp.system, bvp.layout
    j = int(boundary["segment"])
    if boundary["boundary"] == "duration":
        return ca.MX.sym("none", 0), L.T(w)[j], None
    ts = ca.MX.sym("tstar")
    m = bvp.schedule.modes[j]
    F = flow_function(sys_, m, bvp.options.steps_per_node * L.nodes[j])
    xs = F(L.X(w, j, 0), ts, ca.vertcat(pm, 0))
    names = _guard_names(sys_, m)
    g = boundary["guard"]
    if g not in names:
        raise OptionError(f"continue_curve: boundary guard {g!r} is not a guard of segment "
                          f"{j} (mode {m}): {names}")
    k = names.index(g)
    h = sys_.function("guards", m)(xs, pm)[k]
    hd = sys_.function("guard_rates", m)(xs, pm)[k]
    return ts, ca.vertcat(h, hd), xs


def _guard_names(system, mode: str) -> list[str]:
    """Guards of ``mode`` in the order of ``system.function('guards', mode)``."""
    return [t.name for t in system.transitions_from(mode)] + [t.name for t in system.terminals]


class _System:
    """The augmented system of one BVP, kind, parameter pair and boundary.

    ``X = (w, aux, mu_s)``: BVP unknowns, auxiliary unknowns (``v``, then ``kappa``
    or ``t*``), scaled parameters ``mu_s = (mu_1 / s_1, mu_2 / s_2)``. ``F(X; P, b)``
    has ``len(X) - 1`` rows; ``b`` are the border vectors (``c``; ``u`` for ns).
    """

    def __init__(self, solver: GaitSolver, kind: CurveKind, index: tuple[int, int],
                 scale: tuple[float, float], boundary: dict, extra: dict | None = None) -> None:
        bvp = solver.bvp
        sys_ = bvp.system
        L = bvp.layout
        self.solver, self.kind, self.index, self.scale = solver, kind, index, scale
        self.boundary = boundary
        self.n = L.size
        self.d = d = sys_.require_section().q.shape[0]
        w, P = bvp.unknowns, bvp.params
        mu = ca.MX.sym("mu", 2)
        i1, i2 = index
        Pm = ca.vertcat(*[mu[0] * scale[0] if k == i1 else mu[1] * scale[1] if k == i2
                          else P[k] for k in range(P.shape[0])])
        G = ca.substitute([bvp.g], [P], [Pm])[0]
        pm = Pm[: sys_.np]
        if kind in (CurveKind.FOLD, CurveKind.PD, CurveKind.NS):
            phi = _flow_jacobians(bvp)
            J = saltation_product(bvp, w, Pm, lambda m, x0, dt: phi[m](x0, dt, pm)).jacobian
            v = ca.MX.sym("v", d)
            b = ca.MX.sym("b", d)
            if kind is CurveKind.NS:
                kap = ca.MX.sym("kappa")
                aux = ca.vertcat(v, kap)
                Jv = ca.mtimes(J, v)
                C = ca.vertcat(ca.mtimes(J, Jv) - 2 * kap * Jv + v, ca.dot(v, v) - 1,
                               ca.dot(b, v))
            else:
                aux = v
                sign = -1.0 if kind is CurveKind.FOLD else 1.0
                C = ca.vertcat(ca.mtimes(J, v) + sign * v, ca.dot(b, v) - 1)
            self.J = ca.Function("curve_J", [w, mu, P], [J])
        else:
            b = ca.MX.sym("b", 0)
            aux, C, xs = _sequence_rows(bvp, w, pm, boundary)
            if xs is not None:
                self._xs = xs
        if extra is not None:
            # a sequence boundary met by the curve: the square system of the codim-2 point
            aux_e, C_e, xs_e = _sequence_rows(bvp, w, pm, extra)
            aux, C = ca.vertcat(aux, aux_e), ca.vertcat(C, C_e)
        self.na = aux.shape[0]
        X = ca.vertcat(w, aux, mu)
        self.size = X.shape[0]
        # the BVP rows' Jacobian symbolically; the condition rows' (second derivatives of
        # the flows through J) by CasADi's own Jacobian of a function: 3x faster to build
        # and 7x faster to evaluate for EduBot than one symbolic Jacobian of everything
        fG = ca.Function("curve_G", [X, P], [G, ca.jacobian(G, X)])
        fC = ca.Function("curve_C", [X, P, b], [C], ["X", "P", "b"], ["C"])
        jC = fC.factory("curve_C_jac", ["X", "P", "b"], ["C", "jac:C:X"])
        Xs, Ps, bs = ca.MX.sym("X", X.shape[0]), ca.MX.sym("P", P.shape[0]), \
            ca.MX.sym("b", b.shape[0])
        g_val, g_jac = fG(Xs, Ps)
        c_val, c_jac = jC(Xs, Ps, bs)
        self.fun = ca.Function("curve_F", [Xs, Ps, bs], [ca.vertcat(g_val, c_val),
                                                       ca.vertcat(g_jac, c_jac)])
        self.square = extra is not None
        if hasattr(self, "_xs"):
            self.graze_state = ca.Function("graze_state", [X, P], [self._xs])
        self.nb = b.shape[0]

    # ---------------------------------------------------------------- pieces
    def split(self, X):
        n, na = self.n, self.na
        return X[:n], X[n:n + na], X[n + na:]

    def params(self, base_P: np.ndarray, X) -> np.ndarray:
        P = np.array(base_P, float)
        mu = X[-2:]
        for i, s, m in zip(self.index, self.scale, mu, strict=True):
            P[i] = m * s
        return P

    def evaluate(self, X, base_P, b):
        F, DF = self.fun(X, base_P, b)
        return np.asarray(F).ravel(), np.asarray(DF)

    def tangent(self, X, base_P, b, prev=None) -> np.ndarray:
        """Unit null vector of ``F_X``, oriented along ``prev``."""
        _, DF = self.evaluate(X, base_P, b)
        if prev is None:
            t = np.linalg.svd(DF)[2][-1]
        else:
            rhs = np.zeros(self.size)
            rhs[-1] = 1.0
            t = np.linalg.solve(np.vstack([DF, prev]), rhs)
        t = t / np.linalg.norm(t)
        if prev is not None and t @ prev < 0:
            t = -t
        return t

    def newton(self, X0, base_P, b, row, target: float, tol: float, max_iter: int):
        """Newton on ``F = 0, row . X = target``: ``(X, converged, iterations, residual)``.

        ``row=None``: the system is square (a codimension-two point).
        """
        X = np.array(X0, float)
        res = math.inf
        for it in range(1, max_iter + 1):
            F, DF = self.evaluate(X, base_P, b)
            r = F if row is None else np.append(F, row @ X - target)
            res = float(np.max(np.abs(r)))
            if not np.isfinite(res):
                return X, False, it, res
            try:
                dx = np.linalg.solve(DF if row is None else np.vstack([DF, row]), -r)
            except np.linalg.LinAlgError:
                return X, False, it, res
            X = X + dx
            if res <= tol and float(np.max(np.abs(dx))) <= 1e3 * tol * max(
                    1.0, float(np.max(np.abs(X)))):
                F, _ = self.evaluate(X, base_P, b)
                return X, float(np.max(np.abs(F))) <= tol, it, float(np.max(np.abs(F)))
            signals.check()
        return X, False, max_iter, res


# ------------------------------------------------------------------ the loop
def _param_index(system, name: str, what: str) -> int:
    try:
        system.parameter(name)
    except Exception as exc:
        raise OptionError(f"continue_curve: {what} = {name!r} is not a parameter of "
                          f"{system.name}: {list(system.parameter_names)}") from exc
    return system.parameter_names.index(name)


def _char_poly(J: np.ndarray) -> np.ndarray:
    return np.real(np.poly(np.linalg.eigvals(J))) if len(J) else np.array([1.0])


def _tests(kind: CurveKind, J: np.ndarray, aux: np.ndarray) -> dict[str, float]:
    """Test functions of the codimension-two points of a curve of ``kind`` at one point."""
    if kind is CurveKind.SEQUENCE or len(J) == 0:
        return {}
    p = _char_poly(J)
    dp = np.polyder(p)
    if kind is CurveKind.PD:
        return {"fold_flip": float(np.polyval(p, 1.0)),
                **({"resonance_1_2": float(np.polyval(dp, -1.0))} if len(J) > 1 else {})}
    if kind is CurveKind.FOLD:
        return {"fold_flip": float(np.polyval(p, -1.0)),
                **({"resonance_1_1": float(np.polyval(dp, 1.0))} if len(J) > 1 else {})}
    kap = float(aux[len(J)])
    out = {"resonance_1_1": kap - 1.0, "resonance_1_2": kap + 1.0,
           "resonance_1_3": kap + 0.5, "resonance_1_4": kap}
    if len(J) > 2:
        out["fold_ns"] = float(np.polyval(p, 1.0)) / (2 - 2 * kap)
        out["flip_ns"] = float(np.polyval(p, -1.0)) / (2 + 2 * kap)
    return out


class _Run:
    """One curve continuation between its steps (see :func:`continue_curve`)."""

    def __init__(self, start: GaitSolution, kind: CurveKind, param: str, param2: str,
                 bounds, boundary, opt: CurveOptions, direction: int, callback,
                 at=None, curve: Curve | None = None, resume: bool = False) -> None:
        if not start.converged or start.bvp is None:
            raise ModelError(f"continue_curve needs a converged start gait: {start.message}")
        bvp = start.bvp
        if bvp.energy is not None:
            raise ModelError("continue_curve: fixed-energy (conservative) BVPs are not "
                             "supported: their multipliers live on the energy level; continue "
                             "the damped model, or a conservative one in energy and one parameter")
        system = start.system
        if param == param2:
            raise OptionError(f"continue_curve: param and param2 must differ, both {param!r}")
        i1 = _param_index(system, param, "param")
        i2 = _param_index(system, param2, "param2")
        self.system, self.kind, self.opt = system, kind, opt
        self.param, self.param2 = param, param2
        self.callback = callback
        self.base_P = bvp.nlp_params(start.params)
        mu0 = (float(self.base_P[i1]), float(self.base_P[i2]))
        scale = tuple(s or (abs(m) if m != 0 else 1.0) for s, m in zip(opt.scale, mu0,
                                                                      strict=True))
        if curve is not None and curve.scale:
            scale = tuple(curve.scale)  # the arclength metric (and stored x) of the curve
        self.scale = scale
        self.bounds = self._check_bounds(bounds, mu0)
        self.at = {}
        for k, values in (at or {}).items():
            if k not in (param, param2):
                raise OptionError(f"continue_curve: at names {k!r}, not param {param!r} or "
                                  f"param2 {param2!r}")
            vals = np.atleast_1d(np.asarray(values, float))
            if vals.ndim != 1 or not np.all(np.isfinite(vals)):
                raise OptionError(f"continue_curve: at[{k!r}] = {values!r} must be finite "
                                  "numbers")
            self.at[k] = tuple(float(v) for v in vals)
        self.boundary = self._check_boundary(boundary, kind, bvp)
        solver = start.solver or GaitSolver(system, bvp.schedule.events, bvp.options,
                                            nodes=bvp.layout.nodes)
        self.solver = solver
        self.sys = solver.cache.get(
            ("curve", kind.value, (i1, i2), scale, tuple(sorted(self.boundary.items()))),
            lambda: _System(solver, kind, (i1, i2), scale, self.boundary))
        self.curve = curve if curve is not None else Curve(
            system.name, param, system.param_dict(start.params), opt, kind=kind, param2=param2,
            boundary=dict(self.boundary), bounds={k: tuple(v) for k, v in self.bounds.items()},
            transcription={"steps_per_node": bvp.options.steps_per_node,
                           "closing": bvp.options.closing}, scale=scale)
        #: ``(gait, direction)`` in a new word beyond a sequence boundary, to go on from
        self.beyond: tuple[GaitSolution, int] | None = None
        self.resume = resume
        if resume:
            c = self.curve
            if (c.kind, c.param, c.param2) != (kind, param, param2) or c.boundary != dict(
                    self.boundary):
                raise OptionError(f"continue_curve: the curve to resume is a {c.kind.value} "
                                  f"curve in ({c.param}, {c.param2}), not {kind.value} in "
                                  f"({param}, {param2})")
            c.special_points = [sp for sp in c.special_points if sp.type != "end"]
            c.status, c.message, c.options = BranchStatus.RUNNING, "", opt
        self.direction = 1.0 if direction >= 0 else -1.0
        self.done = False
        self.ds = opt.ds
        self._t0 = time.perf_counter()
        self._initial(start, mu0)

    # ---------------------------------------------------------------- set-up
    def _check_bounds(self, bounds, mu0) -> dict:
        out = {}
        for k, v in (bounds or {}).items():
            if k not in (self.param, self.param2):
                raise OptionError(f"continue_curve: bounds name {k!r}, not param {self.param!r} "
                                  f"or param2 {self.param2!r}")
            lo, hi = (float(x) for x in v)
            if not lo < hi:
                raise OptionError(f"continue_curve: bounds[{k!r}] = {tuple(v)} needs lower < "
                                  "upper")
            m = mu0[0] if k == self.param else mu0[1]
            if not lo <= m <= hi:
                raise OptionError(f"continue_curve: the start {k} = {m:.10g} lies outside "
                                  f"bounds[{k!r}] = ({lo:g}, {hi:g})")
            out[k] = (lo, hi)
        return out

    @staticmethod
    def _check_boundary(boundary, kind: CurveKind, bvp) -> dict:
        if kind is not CurveKind.SEQUENCE:
            if boundary:
                raise OptionError(f"continue_curve: boundary is for kind='sequence', not "
                                  f"{kind.value!r}")
            return {}
        if not boundary:
            raise OptionError("continue_curve: kind='sequence' needs boundary={'boundary': "
                              "'duration'|'graze', 'segment': j[, 'guard': name]}")
        b = dict(boundary)
        check_choice("continue_curve", "boundary['boundary']", b.get("boundary"), BOUNDARIES)
        seg = b.get("segment")
        check_range("continue_curve", "boundary['segment']", seg, 0, bvp.n_segments - 1,
                    integer=True)
        out = {"boundary": b["boundary"], "segment": int(seg)}
        if b["boundary"] == "graze":
            if not isinstance(b.get("guard"), str):
                raise OptionError(f"continue_curve: a graze boundary needs 'guard' (a guard "
                                  f"name), got {b.get('guard')!r}")
            out["guard"] = b["guard"]
        return out

    def _initial_aux(self, start: GaitSolution):
        """Auxiliary unknowns and border vector at the (uncorrected) start."""
        kind = self.kind
        if kind is CurveKind.SEQUENCE:
            if self.boundary["boundary"] == "duration":
                return np.zeros(0), np.zeros(0)
            j = self.boundary["segment"]
            segs = start.bvp.sample(start.w, self.base_P)
            names = _guard_names(self.system, start.bvp.schedule.modes[j])
            G = segs[j].G[names.index(self.boundary["guard"])]
            k = int(np.argmax(G[1:-1])) + 1 if G.size > 2 else 0
            Tj = float(start.durations[j])
            return np.array([Tj * k / max(G.size - 1, 1)]), np.zeros(0)
        J = start.floquet().jacobian
        ev, V = np.linalg.eig(J)
        if kind is CurveKind.NS:
            cands = [i for i in range(len(ev)) if ev[i].imag > 0]
            if not cands:
                raise ModelError("continue_curve: kind='ns' needs a complex pair of multipliers "
                                 f"at the start; they are {ev}")
            i = min(cands, key=lambda i: abs(abs(ev[i]) - 1))
            q = V[:, i]
            v = np.real(q)
            u = np.imag(q)
            v = v / np.linalg.norm(v)
            u = u - (u @ v) * v
            u = u / np.linalg.norm(u)
            kap = float(np.real(ev[i]) / abs(ev[i]))
            return np.append(v, kap), u
        target = 1.0 if kind is CurveKind.FOLD else -1.0
        i = int(np.argmin(np.abs(ev - target)))
        v = np.real(V[:, i])
        v = v / np.linalg.norm(v)
        return v, v.copy()

    def _initial(self, start: GaitSolution, mu0) -> None:
        sys_, opt = self.sys, self.opt
        last = self.curve.points[-1] if self.resume and self.curve.points else None
        if last is not None and last.x is not None and last.x.shape == (sys_.size,):
            if max(abs(last.param - mu0[0]) / self.scale[0],
                   abs(last.param2 - mu0[1]) / self.scale[1]) > 1e-9 or np.max(
                    np.abs(last.z0 - start.z0)) > 1e-8:
                raise ModelError("continue_curve: to resume a curve, start from (a re-solve "
                                 "of) its last point")
            X = np.array(last.x, float)
            X[: sys_.n] = start.w
            self.b = np.zeros(sys_.nb)
            self._renew_border(X)  # the border vectors from the stored eigenvector
            b = self.b
        else:
            last = None
            aux, b = self._initial_aux(start)
            X = np.concatenate([start.w, aux, [mu0[0] / self.scale[0],
                                               mu0[1] / self.scale[1]]])
        # correct at fixed param2: the codimension-one point of the one-parameter branch
        row = np.zeros(sys_.size)
        row[-1] = 1.0
        Xc, ok, it, res = sys_.newton(X, self.base_P, b, row, X[-1], opt.tol, 4 * opt.max_iter)
        sol = self._solution(Xc, it, full=True) if ok else None
        if sol is None:
            raise ModelError(f"continue_curve: the {self.kind.value} condition could not be "
                             f"solved from the start gait at {self.param2} = {mu0[1]:.10g} "
                             f"(Newton residual {res:.3g} after {it} iterations): start nearer "
                             "the point (e.g. curve_start of a located special point)")
        self.b = b
        self._renew_border(Xc)
        t = sys_.tangent(Xc, self.base_P, self.b)
        comp = t[-1] if abs(t[-1]) > 1e-12 else t[-2]
        if last is not None and last.tangent is not None and last.tangent.shape == t.shape:
            comp = float(t @ last.tangent)  # resume in the direction of travel
        if comp * (1.0 if last is not None else self.direction) < 0:
            t = -t
        if not sol.success:
            raise ModelError(f"continue_curve: the start point is not an admissible gait: "
                             f"{sol.message}")
        self.X, self.t = Xc, t
        pt = self._point(sol, Xc, t)
        if last is not None:
            self.curve.points[-1] = pt
        else:
            self.curve.points.append(pt)
        self.pt = pt
        if self.callback is not None:
            self.callback(self.curve)

    def _renew_border(self, X) -> bool:
        """Renew the border vectors when the eigenvector turned away from them."""
        if self.kind is CurveKind.SEQUENCE:
            return False
        _, aux, _ = self.sys.split(X)
        v = aux[: self.sys.d]
        if self.kind is CurveKind.NS:
            if self.b @ self.b > 0 and abs(self.b @ v) < 1e-3:
                return False
            J = np.asarray(self.sys.J(X[: self.sys.n], X[-2:], self.base_P))
            u = J @ v
            u = u - (u @ v) * v
            self.b = u / np.linalg.norm(u)
            return True
        if np.any(self.b):
            cos = (self.b @ v) / (np.linalg.norm(self.b) * np.linalg.norm(v))
            if abs(cos) > 0.9 and abs(np.linalg.norm(v) - 1) < 0.5:
                return False
        self.b = v / (v @ v)
        return True

    # ------------------------------------------------------------- points
    def _solution(self, X, iterations: int, full: bool) -> GaitSolution | None:
        """The gait of a corrector solution (``None``: parameters outside their range)."""
        sys_ = self.sys
        w = X[: sys_.n]
        P = sys_.params(self.base_P, X)
        p = P[: self.system.np]
        try:
            self.system.param_vector(p)
        except ParameterError:
            return None
        g = np.asarray(self.solver.bvp.residual(w, P)).ravel()
        stats = {"return_status": "Solve_Succeeded", "iter_count": iterations}
        verify = True if full else ("fast" if self.opt.monitor else False)
        if self.boundary.get("boundary") == "duration":
            # on a zero-duration boundary the segment's own duration is the condition, not a
            # failure, and the simulator cannot follow two coincident events in the word's
            # order: the fine-grid check with the zero duration allowed
            sol = self.solver.finish(p, P, w, g, stats, 0.0, None, False)
            if verify and sol.converged:
                # checked as the limit of the word: the segment given a duration of 1e-15 s
                # (moving the states by that times their rate), durations > 0 required
                wc = np.array(w, float)
                k = self.solver.bvp.layout.i_T.start + int(self.boundary["segment"])
                wc[k] = max(wc[k], 1e-15)
                sopt = replace(self.solver.options, min_duration=0.0)
                adm = check_admissibility_fast(self.system, self.solver.bvp, wc, p, sopt)
                ok = adm.success and sol.residual <= self.solver.options.tol
                sol = replace(sol, admissibility=adm, success=ok,
                              error_estimate=adm.error_estimate,
                              status=GaitStatus.NOT_VERIFIED if ok else GaitStatus.INADMISSIBLE,
                              message="converged and admissible (fine-grid check, zero "
                                      "duration allowed)" if ok else f"inadmissible: "
                                      f"{adm.message}")
            return sol
        return self.solver.finish(p, P, w, g, stats, 0.0, None, verify)

    def _condition(self, sol: GaitSolution, X) -> dict:
        _, aux, _ = self.sys.split(X)
        kind = self.kind
        if kind is CurveKind.SEQUENCE:
            b = self.boundary
            j = b["segment"]
            if b["boundary"] == "duration":
                return {**b, "value": float(sol.durations[j])}
            xs = np.asarray(self.sys.graze_state(X, self.base_P)).ravel()
            m = sol.bvp.schedule.modes[j]
            k = _guard_names(self.system, m).index(b["guard"])
            h = float(np.asarray(self.system.function("guards", m)(xs, sol.params)).ravel()[k])
            return {**b, "value": h, "time": float(aux[0]), "state": xs.tolist()}
        m = sol.floquet().multipliers
        v = aux[: self.sys.d]
        if kind is CurveKind.NS:
            kap = float(aux[self.sys.d])
            theta = math.acos(max(-1.0, min(1.0, kap)))
            crit = min(m, key=lambda z: abs(z - complex(kap, math.sqrt(max(0.0, 1 - kap**2)))))
            return {"multiplier": multipliers_json([crit])[0], "kappa": kap, "angle": theta,
                    "eigenvector": v.tolist()}
        target = 1.0 if kind is CurveKind.FOLD else -1.0
        crit = min(m, key=lambda z: abs(z - target))
        return {"multiplier": multipliers_json([crit])[0], "eigenvector": v.tolist()}

    def _point(self, sol: GaitSolution, X, t) -> CurvePoint:
        fl = sol.floquet()
        mu = X[-2:] * np.array(self.scale)
        return CurvePoint(
            param=float(mu[0]), sequence=sol.sequence, z0=sol.z0.copy(), q0=sol.q0.copy(),
            durations=sol.durations.copy(), period=sol.period,
            multipliers=fl.multipliers.copy(), stable=fl.stable,
            spectral_radius=fl.spectral_radius, error_estimate=sol.error_estimate,
            residual=sol.residual, w=sol.w.copy(), tangent=None if t is None else np.array(t),
            nodes=sol.bvp.layout.nodes, solution=sol, param2=float(mu[1]),
            condition=self._condition(sol, X), x=np.array(X))

    # -------------------------------------------------------------- steps
    def step(self) -> None:
        opt, sys_ = self.opt, self.sys
        X0, t = self.X, self.t
        Xp = X0 + self.ds * t
        pinned = self._pin(X0, Xp)
        if pinned is not None:
            row, target = pinned[:2]
        else:
            row, target = t, float(t @ Xp)
        X, ok, it, res = sys_.newton(Xp, self.base_P, self.b, row, target, opt.tol, opt.max_iter)
        if ok:
            t_new = sys_.tangent(X, self.base_P, self.b, t)
            if t_new @ t < 0.5 and self.ds > opt.ds_min:  # a jump or a sharp turn
                ok = False
        if not ok:
            if self.ds <= opt.ds_min:
                self.end(BranchStatus.STALLED, (
                    f"step size below ds_min = {opt.ds_min:g} at {self.param} = "
                    f"{self.pt.param:.10g}, {self.param2} = {self.pt.param2:.10g} (Newton "
                    f"residual {res:.3g} after {it} iterations)"))
            else:
                self.ds = max(self.ds * opt.shrink, opt.ds_min)
            return
        n = len(self.curve.points)
        last = (pinned is not None and pinned[3] == "bounds") or n + 1 >= opt.max_points
        full = opt.full_check_every == 0 or n % opt.full_check_every == 0 or last
        sol = self._solution(X, it, full)
        if sol is None:
            self.end(BranchStatus.ENDED, (
                f"the curve leaves the parameters' valid range after {self.param} = "
                f"{self.pt.param:.10g}, {self.param2} = {self.pt.param2:.10g}"))
            return
        if opt.monitor and sol.converged and not sol.success:
            self._boundary(sol, X)
            return
        if not sol.success:
            self.ds = max(self.ds * opt.shrink, opt.ds_min)
            if self.ds <= opt.ds_min:
                self.end(BranchStatus.STALLED, f"no solution: {sol.message}")
            return
        if self._renew_border(X):
            t_new = sys_.tangent(X, self.base_P, self.b, t)
        pt = self._point(sol, X, t_new)
        if opt.detect:
            self._detect(self.pt, pt)
        self.curve.points.append(pt)
        self.X, self.t, self.pt = X, t_new, pt
        if self.callback is not None:
            self.callback(self.curve)
        if pinned is not None:
            name, reason = pinned[2], pinned[3]
            val = pt.param if name == self.param else pt.param2
            if reason == "at":
                self.curve.special_points.append(SpecialPoint(
                    "user", pt.param, pt, {"name": name, "value": val}))
            else:
                self.curve.special_points.append(SpecialPoint(
                    "end", pt.param, pt, {"reason": "bounds", "name": name, "value": val}))
                self.end(BranchStatus.COMPLETED, f"left the bounds box at {name} = {val:.10g}")
                return
        if it <= opt.easy_iterations:
            self.ds = min(self.ds * opt.grow, opt.ds_max)

    def _pin(self, X0, Xp):
        """``(row, target, name, reason)`` pinning a parameter where the step crosses a value.

        ``reason`` ``'bounds'``: the prediction leaves the box (the point is put on its
        edge, the last point); ``'at'``: it passes a value of ``at`` (a ``user`` point).
        """
        def pin(k, value, reason):
            col = -2 if k == self.param else -1
            row = np.zeros(self.sys.size)
            row[col] = 1.0
            return row, value / self.scale[0 if col == -2 else 1], k, reason

        # the first crossing along the step wins: a requested value before the edge of
        # the box is placed, then the edge on a later step
        best = None
        for k, (lo, hi) in self.bounds.items():
            col = -2 if k == self.param else -1
            s = self.scale[0 if col == -2 else 1]
            v0, v1 = X0[col] * s, Xp[col] * s
            if v1 < lo or v1 > hi:
                edge = lo if v1 < lo else hi
                frac = (edge - v0) / (v1 - v0) if v1 != v0 else 0.0
                if best is None or frac < best[0]:
                    best = (frac, k, edge, "bounds")
        for k, values in self.at.items():
            col = -2 if k == self.param else -1
            s = self.scale[0 if col == -2 else 1]
            v0, v1 = X0[col] * s, Xp[col] * s
            for v in values:
                if (v - v0) * (v1 - v) > 0 and abs(v - v0) > 1e-12 * max(1.0, abs(v)):
                    frac = (v - v0) / (v1 - v0)
                    if best is None or frac < best[0]:
                        best = (frac, k, v, "at")
        return None if best is None else pin(*best[1:])

    def _at(self, X0, t, s, full=False):
        """Corrector solution at arclength ``s`` from ``X0`` along ``t``: ``(X, sol)``."""
        X, ok, it, _ = self.sys.newton(X0 + s * t, self.base_P, self.b, t,
                                       float(t @ X0 + s), self.opt.tol, self.opt.max_iter)
        sol = self._solution(X, it, full) if ok else None
        if sol is None:
            return None, None
        return X, sol

    def _detect(self, a: CurvePoint, b: CurvePoint) -> None:
        """Locate sign changes of the codimension-two test functions between ``a`` and ``b``."""
        fa = _tests(self.kind, a.solution.floquet().jacobian, self.sys.split(a.x)[1])
        fb = _tests(self.kind, b.solution.floquet().jacobian, self.sys.split(b.x)[1])
        s_total = float(np.linalg.norm(b.x - a.x))
        for name, va in fa.items():
            vb = fb.get(name, math.nan)
            if not (np.isfinite(va) and np.isfinite(vb) and va * vb < 0):
                continue

            def f(s, name=name):
                X, sol = self._at(a.x, a.tangent, s)
                if X is None:
                    return math.nan, None
                return _tests(self.kind, sol.floquet().jacobian, self.sys.split(X)[1])[name], \
                    (X, s, sol)

            found = secant_locate(f, 0.0, va, s_total, vb, lambda pl: pl[1],
                                  self.opt.locate_tol)
            if found is None:
                continue
            X, s, sol = found
            X, sol = self._at(a.x, a.tangent, s, full=True)
            pt = self._point(sol, X, None)
            info = {"test": name, "multipliers": multipliers_json(pt.multipliers),
                    "param2": pt.param2}
            self.curve.special_points.append(SpecialPoint(name, pt.param, pt, info))

    def _boundary(self, sol: GaitSolution, X) -> None:
        """The step left the event word: locate the crossing, stop there (a codim-2 point)."""
        adm = sol.admissibility
        kind, seg, guard = adm.kind, adm.segment, adm.guard
        sopt = self.solver.options
        a = self.pt

        def test(s_sol: GaitSolution) -> float:
            if kind == "duration":
                return float(s_sol.durations[seg]) - sopt.min_duration
            if kind in ("guard", "early_event", "domain") and seg is not None:
                _, margins, dmin = segment_margins(self.system, s_sol.bvp, s_sol.w,
                                                   s_sol.params, seg, sopt)
                return dmin if kind == "domain" else -margins[guard]
            return 1.0 if s_sol.success else -1.0

        s_total = float(self.t @ (X - a.x))
        fa, fb = test(a.solution), test(sol)
        found = None
        if fa > 0 and fb <= 0:

            def f(s):
                Xs, ss = self._at(a.x, a.tangent, s)
                if Xs is None:
                    return math.nan, None
                return test(ss), (Xs, s, ss)

            found = secant_locate(f, 0.0, fa, s_total, fb, lambda pl: pl[1],
                                  self.opt.locate_tol)
        info = {"cause": kind, "segment": seg, "guard": guard, "message": adm.message,
                "sequence": list(a.sequence), "located": found is not None, "exact": False}
        if found is not None:
            Xs, s, ss = found
            pt = self._point(ss, Xs, None)
            info["margin"] = test(ss)
            exact = self._exact_boundary(Xs, ss, kind, seg, guard)
            if exact is not None:
                pt, extra_info = exact
                info.update(extra_info)
        else:
            pt = a
        words = reposed_words(self.system, tuple(a.sequence), kind, seg, guard,
                              self.solver.bvp.options.closing)
        info["reposed_words"] = [{"how": how, "word": list(wd)} for how, wd, _ in words]
        self.curve.special_points.append(SpecialPoint("sequence_boundary", pt.param, pt, info))
        if self.opt.sequence_changes and self.kind is not CurveKind.SEQUENCE:
            self._repose(sol, X, pt, info, kind, seg, guard)
        self.end(BranchStatus.ENDED, (
            f"the word {' '.join(a.sequence)} stops being admissible at {self.param} = "
            f"{pt.param:.10g}, {self.param2} = {pt.param2:.10g} ({adm.message})"))

    def _repose(self, sol: GaitSolution, X, pt: CurvePoint, info: dict, kind: str, seg,
                guard) -> None:
        """Find an orbit in a new word beyond the boundary, near the old word's orbit there.

        ``sol`` is the old word's (inadmissible) orbit at the failed step's parameters
        ``X``; each re-posed word (:func:`~edubot_opt.continuation.sequence.reposings`) is
        solved there, split from ``sol`` where the new word inserts events. The first
        admissible one whose section state is within ten times the step's change of
        ``sol``'s becomes ``self.beyond``; every attempt is recorded in ``info['tried']``.
        """
        system = self.system
        bvp = self.solver.bvp
        p = self.sys.params(self.base_P, X)[: system.np]
        q = sol.q0
        cands = reposings(system, p, q, tuple(sol.sequence), bvp.options.closing, kind, seg,
                          guard)[:MAX_REPOSINGS]
        gap_tol = max(1e-6, 10 * float(np.max(np.abs(q - pt.q0))))
        tried = []
        solvers: dict = {}

        def solver_for(events, nodes):
            key = (tuple(events), tuple(nodes))
            if key not in solvers:
                solvers[key] = GaitSolver(system, events, bvp.options, options=self.solver.options,
                                          nodes=nodes)
            return solvers[key]

        def attempt(rp, near):
            guess = rp.guess(system, p, q, near)
            nodes = choose_nodes(system, rp.schedule.modes, guess, p, bvp.options, None)
            solver = solver_for(rp.schedule.events, nodes)
            return solver.solve(p, solver.bvp.pack_guess(guess))

        for rp in cands:
            new, msgs = None, []
            for near in (sol, None):
                try:
                    new = attempt(rp, near)
                    msgs.append(new.message)
                except (ModelError, ArithmeticError) as exc:
                    msgs.append(f"no guess: {exc}")
                    new = None
                if new is not None and new.success:
                    break
            rec = {"how": rp.how, "word": list(rp.word), "message": "; ".join(msgs)}
            if new is not None and new.success:
                gap = float(np.max(np.abs(new.q0 - q)))
                rec["gap"] = gap
                if gap <= gap_tol:
                    tried.append(rec)
                    d = X[-1] - pt.x[-1]
                    self.beyond = (new, 1 if d >= 0 else -1)
                    info["new_sequence"] = list(rp.word)
                    break
                rec["message"] = f"not continuous: section state {gap:.3g} from the old orbit"
            tried.append(rec)
        info["tried"] = tried
        info["continued"] = False  # set by continue_curve once the curve goes on
        info.setdefault("new_sequence", None)

    def _exact_boundary(self, Xs, ss: GaitSolution, kind: str, seg, guard):
        """The curve's point on the sequence boundary as a square system: ``(point, info)``.

        A duration reaching zero adds ``T_seg = 0``, a guard firing inside the
        segment its grazing condition (unknown ``t*``); the curve's condition and
        these determine both parameters. ``None`` when the check that failed has no
        such condition or Newton does not converge from the located point.
        """
        if kind == "duration":
            extra = {"boundary": "duration", "segment": int(seg)}
        elif kind in ("guard", "early_event") and guard is not None:
            extra = {"boundary": "graze", "segment": int(seg), "guard": guard}
        else:
            return None
        if self.kind is CurveKind.SEQUENCE and extra == self.boundary:
            return None
        sys_ = self.sys
        sq = self.solver.cache.get(
            ("curve", self.kind.value, sys_.index, sys_.scale,
             tuple(sorted(self.boundary.items())), tuple(sorted(extra.items()))),
            lambda: _System(self.solver, self.kind, sys_.index, sys_.scale, self.boundary,
                            extra))
        head = Xs[: sys_.n + sys_.na]
        if extra["boundary"] == "graze":
            j = extra["segment"]
            G = ss.bvp.sample(ss.w, sys_.params(self.base_P, Xs))[j].G[
                _guard_names(self.system, ss.bvp.schedule.modes[j]).index(guard)]
            k = int(np.argmax(G))
            head = np.append(head, float(ss.durations[j]) * k / max(G.size - 1, 1))
        X0 = np.concatenate([head, Xs[-2:]])
        X, ok, it, res = sq.newton(X0, self.base_P, self.b, None, 0.0, self.opt.tol,
                                   self.opt.max_iter)
        if not ok:
            return None
        Xc = np.concatenate([X[: sys_.n + sys_.na], X[-2:]])
        w = Xc[: sys_.n]
        P = sys_.params(self.base_P, Xc)
        g = np.asarray(self.solver.bvp.residual(w, P)).ravel()
        # on the boundary the orbit grazes (or has a zero segment): report, not require, its check
        sol = self.solver.finish(P[: self.system.np], P, w, g,
                                 {"return_status": "Solve_Succeeded", "iter_count": it}, 0.0,
                                 None, True)
        pt = self._point(sol, Xc, None)
        info = {"exact": True, "boundary": extra, "residual": res,
                "admissibility": sol.admissibility.message}
        if extra["boundary"] == "graze":
            info["time"] = float(X[sys_.n + sys_.na])
        return pt, info

    def end(self, status: BranchStatus, message: str) -> None:
        self.curve.status, self.curve.message = status, message
        self.done = True

    def finish(self) -> Curve:
        c = self.curve
        c.elapsed = time.perf_counter() - self._t0
        if not self.done:
            c.status = BranchStatus.MAX_POINTS
            c.message = f"{self.opt.max_points} points"
        return c


def continue_curve(start: GaitSolution, kind: str | CurveKind, param: str, param2: str, *,
                   bounds: Mapping[str, tuple[float, float]] | None = None,
                   boundary: Mapping | None = None, options: CurveOptions | None = None,
                   direction: int = +1,
                   callback: Callable[[Curve], None] | None = None,
                   at: Mapping[str, Sequence[float]] | None = None,
                   curve: Curve | None = None) -> Curve:
    """Continue a codimension-one point of a gait in two parameters.

    Parameters
    ----------
    start
        A converged gait at or near the point (it is corrected first, at fixed
        ``param2``), e.g. :func:`curve_start` of a special point of
        :func:`~edubot_opt.continuation.engine.continue_gait`; for
        ``kind='sequence'`` a gait near the sequence boundary.
    kind
        ``'fold'``, ``'pd'``, ``'ns'`` or ``'sequence'`` (:class:`CurveKind`).
    param, param2
        The two model parameters.
    bounds
        ``{name: (lower, upper)}`` for ``param`` and/or ``param2``: the curve
        ends (``completed``) on the edge of this box.
    boundary
        For ``kind='sequence'``: ``{'boundary': 'duration', 'segment': j}``
        (segment ``j`` has zero duration) or ``{'boundary': 'graze', 'segment':
        j, 'guard': name}`` (the guard ``name`` grazes inside segment ``j``).
    options
        :class:`CurveOptions`.
    direction
        ``+1`` / ``-1``: start with ``param2`` increasing / decreasing (``param``
        where the curve is parallel to it).
    callback
        Called with the curve after every accepted point.
    at
        ``{name: values}`` for ``param`` and/or ``param2``: the curve places a point
        (and a ``user`` special point) at each value it passes.
    curve
        Resume this curve (same kind, parameters and boundary): ``start`` is (a
        re-solve of) its last point, which it replaces; the curve goes on in its
        direction of travel, up to ``options.max_points`` points in all.

    Returns
    -------
    Curve
        Points, located codimension-two points, ``status`` and ``message``.

    Raises
    ------
    ModelError
        The start is not converged, is posed at fixed energy, or its condition
        cannot be solved near it.
    OptionError
        Bad kind, parameter names, bounds or boundary.
    """
    try:
        kind = CurveKind(kind)
    except ValueError:
        raise OptionError(f"continue_curve: kind = {kind!r} is invalid: must be one of "
                          f"{[k.value for k in CurveKind]}") from None
    opt = options or CurveOptions()
    if not isinstance(opt, CurveOptions):
        raise OptionError(f"continue_curve: options must be CurveOptions, got "
                          f"{type(opt).__name__}")
    if isinstance(direction, bool) or direction not in (1, -1):
        raise OptionError(f"continue_curve: direction = {direction!r} is invalid: must be "
                          "+1 or -1")
    if curve is not None and not isinstance(curve, Curve):
        raise OptionError(f"continue_curve: curve must be a Curve, got {type(curve).__name__}")
    run = _Run(start, kind, param, param2, bounds, boundary, opt, direction, callback, at,
               curve=curve, resume=curve is not None)
    changes = 0
    t0 = time.perf_counter()
    with signals.converting():
        while True:
            while not run.done and len(run.curve.points) < opt.max_points:
                signals.check()
                run.step()
            curve = run.finish()
            if (run.beyond is None or changes >= opt.max_sequence_changes
                    or len(curve.points) >= opt.max_points):
                break
            sp = curve.special_points[-1]
            gait, d = run.beyond
            try:
                run = _Run(gait, kind, param, param2, bounds, boundary, opt, d, callback, at,
                           curve=curve)
            except (ModelError, OptionError) as exc:
                sp.info["continue_error"] = str(exc)
                break
            sp.info["continued"] = True
            changes += 1
    curve.elapsed = time.perf_counter() - t0
    return curve


def curve_start(branch: Branch, kind: str | CurveKind, index: int = 0) -> GaitSolution:
    """The gait of the ``index``-th special point of ``kind``'s type on a branch.

    ``kind`` is a :class:`CurveKind` (``fold`` -> ``fold``, ``pd`` ->
    ``period_doubling``, ``ns`` -> ``neimark_sacker``, ``sequence`` ->
    ``sequence_change``) or a special-point type itself.

    Raises
    ------
    OptionError
        The branch has no such special point, or it carries no solution (a
        branch read from a file: re-solve its point first).
    """
    try:
        typ = SPECIAL_TYPES[CurveKind(kind)]
    except ValueError:
        typ = str(kind)
    found = [s for s in branch.special_points if s.type == typ]
    check_range("curve_start", "index", index, -len(found) if found else 0,
                max(len(found) - 1, 0), integer=True)
    if not found:
        raise OptionError(f"curve_start: the branch has no special point of type {typ!r} "
                          f"(it has {sorted({s.type for s in branch.special_points})})")
    sp = found[index]
    if sp.point is None or sp.point.solution is None:
        raise OptionError(f"curve_start: the {typ} special point at {branch.param} = "
                          f"{sp.param:.10g} has no solution (a branch read from a file): "
                          "re-solve it first")
    return sp.point.solution

