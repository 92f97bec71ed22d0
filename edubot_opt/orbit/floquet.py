"""Floquet multipliers of a solved gait from sensitivity matrices.

The monodromy is the product, in event order, of each segment's
state-transition matrix (CasADi Jacobians of the shooting flows) and the
saltation matrix of each event,

    Xi = R_x + (f+ - R_x f-) grad(g)^T / (grad(g) . f-),

closed with the symmetry ``S`` (or the identity for plain periodicity). Two
matrices come out of it:

* ``monodromy`` (``n x n``, pre-event state at ``z0`` to the same): its
  eigenvalues are the section multipliers plus the trivial flow-direction
  multiplier 1 (eigenvector ``f(z0)``), which is removed explicitly;
* ``jacobian`` (``d x d``): the return map in chart coordinates, the flow
  projected onto the section at the end. Its eigenvalues are the half-stride
  multipliers; a full stride (two mirrored half-strides) has their squares.

For conservative models the energy is a left eigenvector of ``jacobian`` with
eigenvalue 1 (the energy multiplier); the non-trivial multipliers are those
of the map restricted to the energy level.

Independent cross-check: :func:`ift_jacobian` differentiates the BVP itself
(the open shooting problem with ``z0 = lift(q)``) by the implicit-function
theorem, without saltation matrices.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from edubot_opt.core.errors import GaitError
from edubot_opt.core.jsonio import multipliers_json

__all__ = [
    "Floquet", "floquet_from_solution", "ift_jacobian", "saltation_matrix", "SaltationProduct",
    "saltation_product", "return_map_sensitivities", "guard_lift_jacobian",
]


#: multipliers within this distance of the unit circle count as on it
STABILITY_TOL = 1e-9


@dataclass(frozen=True)
class Floquet:
    """Multipliers of a periodic orbit.

    Attributes
    ----------
    multipliers
        Non-trivial half-stride multipliers (sorted by decreasing modulus).
    trivial
        ``(name, value)`` of removed trivial multipliers (flow direction, energy).
    jacobian
        Return-map Jacobian in chart coordinates.
    monodromy
        Full-state monodromy at the section state.
    full_stride
        Multipliers of two half-strides (``multipliers**2`` for a mirrored gait).
    """

    multipliers: np.ndarray
    trivial: tuple[tuple[str, complex], ...]
    jacobian: np.ndarray
    monodromy: np.ndarray
    monodromy_eigenvalues: np.ndarray
    full_stride: np.ndarray
    mirrored: bool
    #: the map whose eigenvalues are ``multipliers`` (``jacobian``, or its
    #: restriction to the energy level for conservative models)
    reduced: np.ndarray | None = None

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.multipliers))) if len(self.multipliers) else 0.0

    @property
    def stable(self) -> bool:
        """All non-trivial multipliers inside the unit circle by more than ``STABILITY_TOL``.

        An elliptic orbit of a conservative map (``|m| = 1`` up to rounding) is
        neutrally, not asymptotically, stable and must not flip with rounding.
        """
        return self.spectral_radius < 1.0 - STABILITY_TOL

    @property
    def leading(self) -> complex:
        return complex(self.multipliers[0])

    def to_dict(self) -> dict:
        """JSON-ready multipliers (each ``{"re", "im", "abs"}``), radius and verdict."""
        return {
            "multipliers": multipliers_json(self.multipliers),
            "full_stride_multipliers": multipliers_json(self.full_stride),
            "trivial_multipliers": [{"name": n, **multipliers_json([v])[0]}
                                    for n, v in self.trivial],
            "spectral_radius": self.spectral_radius,
            "stable": bool(self.stable),
        }


def _sorted(ev: np.ndarray) -> np.ndarray:
    ev = np.asarray(ev, complex)
    return ev[np.lexsort((-ev.imag, -np.abs(ev)))]


def saltation_matrix(Rx, f_minus, f_plus, dg) -> np.ndarray:
    """Saltation matrix ``Xi = R_x + (f+ - R_x f-) dg^T / (dg . f-)`` (numeric)."""
    Rx = np.asarray(Rx, float)
    f_minus, f_plus, dg = (np.asarray(v, float).ravel() for v in (f_minus, f_plus, dg))
    rate = float(dg @ f_minus)
    if abs(rate) < 1e-14:
        raise ValueError("grazing event: the guard's rate along the flow is zero")
    return Rx + np.outer(f_plus - Rx @ f_minus, dg) / rate


@dataclass(frozen=True)
class SaltationProduct:
    """The pieces of the return-map Jacobian of a BVP orbit (see :func:`saltation_product`).

    All entries are CasADi matrices: ``DM`` for a numeric orbit, ``MX`` for a
    symbolic one.

    Attributes
    ----------
    M
        ``Phi_{m-1} Xi_{m-1} ... Xi_1 Phi_0 Xi_0``: the section state to the end
        state (pre last event).
    S
        Jacobian of the closing map (the symmetry, or the identity).
    Pi
        Projection along the flow onto the last guard at the end state.
    Dlift, Dchart
        Jacobians of the lift at ``chart(z0)`` and of the chart at ``z0``.
    """

    M: object
    S: object
    Pi: object
    Dlift: object
    Dchart: object

    @property
    def monodromy(self):
        """``S M``: full-state monodromy at the section state."""
        return ca.mtimes(self.S, self.M)

    @property
    def jacobian(self):
        """``Dchart S Pi M Dlift``: the return map in chart coordinates."""
        return ca.mtimes([self.Dchart, self.S, self.Pi, self.M, self.Dlift])


def saltation_product(bvp, w, P, flow_jacobian: Callable) -> SaltationProduct:
    """The saltation-matrix product of a BVP orbit, numeric or symbolic.

    ``J = Dchart S Pi Phi_{m-1} Xi_{m-1} ... Xi_1 Phi_0 Xi_0 Dlift`` with
    ``Phi_j`` the products of the flow Jacobians over the shooting intervals of
    segment ``j``, ``Xi`` the saltation matrices
    ``R_x + (f+ - R_x f-) dg^T / (dg . f-)`` of the events, ``Pi`` the projection
    along the flow onto the last guard and ``S`` the closing map's Jacobian.

    Parameters
    ----------
    bvp
        The :class:`~edubot_opt.orbit.transcription.ShootingBVP`.
    w, P
        Decision vector and NLP parameters: numbers (the product is a ``DM``)
        or CasADi ``MX`` expressions (an ``MX``, with exact derivatives).
    flow_jacobian
        ``(mode, x0, dt) -> d flow / d x0`` of one shooting interval (the
        caller decides which parameters, and which unfolding value, it uses).

    Returns
    -------
    SaltationProduct
    """
    sys_, sch, L = bvp.system, bvp.schedule, bvp.layout
    pm = P[: sys_.np]
    rhs = {m: sys_.vector_field(m) for m in sys_.modes}

    def xi(tr, xm):
        Rx, dg, xp = sys_.function("event_jacobians", tr.source, tr.name)(xm, pm)
        fm = rhs[tr.source](xm, pm)
        fp = rhs[tr.target](xp, pm)
        return Rx + ca.mtimes(fp - ca.mtimes(Rx, fm), dg.T) / ca.dot(dg, fm)

    z0, T = L.z0(w), L.T(w)
    ends = bvp.ends(w, P)
    M = xi(sch.transitions[0], z0)
    for j, m in enumerate(sch.modes):
        K = L.nodes[j]
        for k in range(K):
            M = ca.mtimes(flow_jacobian(m, L.X(w, j, k), T[j] / K), M)
        if j + 1 < sch.n_segments:
            M = ca.mtimes(xi(sch.transitions[j + 1], ends[:, j]), M)
    last = sch.transitions[-1]
    x_end = ends[:, -1]
    if bvp.options.closing == "symmetry":
        S = sys_.function("symmetry_jacobian")(x_end, pm)[0]
    else:
        S = ca.DM.eye(sys_.nx)
    _, dg, _ = sys_.function("event_jacobians", last.source, last.name)(x_end, pm)
    f_end = rhs[last.source](x_end, pm)
    Pi = ca.DM.eye(sys_.nx) - ca.mtimes(f_end, dg.T) / ca.dot(dg, f_end)
    Dlift = sys_.function("lift_jacobian")(sys_.function("chart")(z0, pm), pm)[0]
    Dchart = sys_.function("chart_jacobian")(z0, pm)
    return SaltationProduct(M, S, Pi, Dlift, Dchart)


def _flow_jacobians(bvp) -> dict:
    """``{mode: (x0, T, p) -> d flow / d x0}`` at zero unfolding (cached on the BVP)."""

    def build() -> dict:
        sys_ = bvp.system
        x0, T, p = ca.SX.sym("x0", sys_.nx), ca.SX.sym("T"), sys_.p
        pl = ca.vertcat(p, 0)  # the unfolding parameter is zero on the orbit
        return {m: ca.Function(f"phi{i}", [x0, T, p], [ca.jacobian(F(x0, T, pl), x0)])
                for i, (m, F) in enumerate(bvp.flows.items())}

    return bvp.cache.get(("floquet", "flow_jacobians"), build)


def floquet_from_solution(sol) -> Floquet:
    """Multipliers of a converged :class:`~edubot_opt.orbit.solve.GaitSolution`.

    Raises
    ------
    GaitError
        ``sol`` has no BVP (no orbit was posed: its seed did not return or gave
        no guess), so there is nothing to linearise.
    """
    if getattr(sol, "bvp", None) is None:
        raise GaitError(f"no Floquet multipliers: the solution has no BVP (status "
                        f"{getattr(getattr(sol, 'status', None), 'value', None)}: "
                        f"{getattr(sol, 'message', '')})")
    bvp, sys, p = sol.bvp, sol.system, sol.params
    phi = _flow_jacobians(bvp)
    P = bvp.nlp_params(p, sol.energy if bvp.energy else None)
    prod = saltation_product(bvp, np.asarray(sol.w, float), P,
                             lambda m, x0, dt: phi[m](x0, dt, p))
    z0 = bvp.unpack(sol.w)["z0"]
    monodromy = np.asarray(prod.monodromy)
    jac = np.asarray(prod.jacobian)
    return _classify(sys, bvp, sol, jac, monodromy, z0, p)


def return_map_sensitivities(sol, inputs: Sequence[int] = ()) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)``: the return map's Jacobians in the chart and in parameters, by the IFT.

    The open shooting equations ``G(z0, v, P) = 0`` (every row of the BVP
    except the closing condition; ``v`` = durations and nodes) define
    ``v(z0, P)``; with ``z0 = lift(q, p)`` and ``q+ = chart(S x_end(z0, v, P), p)``
    (:meth:`~edubot_opt.orbit.transcription.ShootingBVP.open_sensitivities`),

        dv = -G_v^{-1} (G_z0 dz0 + G_P dP),
        A = q+_z0 lift_q + q+_v dv/dq,
        B = q+_z0 lift_u + q+_v dv/du + q+_u.

    Parameters
    ----------
    sol
        A converged :class:`~edubot_opt.orbit.solve.GaitSolution`.
    inputs
        Indices of the model parameters ``u`` of ``B`` (empty: ``B`` has no columns).

    Returns
    -------
    tuple of numpy.ndarray
        ``A`` (``d x d``) and ``B`` (``d x len(inputs)``).
    """
    bvp, sys_ = sol.bvp, sol.system
    L, p = bvp.layout, np.asarray(sol.params, float)
    idx = list(inputs)
    P = bvp.nlp_params(p, sol.energy if bvp.energy else None)
    Gw, GP, Qw, QP = (np.asarray(m) for m in bvp.open_sensitivities()(sol.w, P))
    cols_z0 = np.arange(L.i_z0.start, L.i_z0.stop)
    cols_v = np.arange(L.i_T.start, L.i_X.stop)
    q0 = np.asarray(sys_.function("chart")(bvp.unpack(sol.w)["z0"], p)).ravel()
    Lq, Lp = (np.asarray(m) for m in sys_.function("lift_jacobian")(q0, p))
    Lu = Lp[:, idx]
    Gv, Gz = Gw[:, cols_v], Gw[:, cols_z0]
    dv = -np.linalg.solve(Gv, np.hstack([Gz @ Lq, Gz @ Lu + GP[:, idx]]))
    d = len(q0)
    Qz, Qv = Qw[:, cols_z0], Qw[:, cols_v]
    A = Qz @ Lq + Qv @ dv[:, :d]
    B = Qz @ Lu + Qv @ dv[:, d:] + QP[:, idx]
    return A, B


def _energy_gradient(sys, bvp) -> ca.Function:
    """``(q, p) -> grad_q E(lift(q, p))`` of the conserved output on the section."""
    sec = sys.require_section()
    E_of_q = ca.substitute(sys.modes[sec.pre_mode].outputs[bvp.energy], sys.x, sec.lift)
    return ca.Function("energy_gradient", [sec.q, sys.p], [ca.gradient(E_of_q, sec.q)])


def _classify(sys, bvp, sol, jac, monodromy, z0, p) -> Floquet:
    sec = sys.require_section()
    ev_full = np.linalg.eigvals(monodromy)
    # the flow direction f(z0) is an eigenvector with eigenvalue 1: remove it by value
    f0 = np.asarray(sys.function("rhs", sec.pre_mode)(z0, p)).ravel()
    flow_mult = complex(f0 @ monodromy @ f0 / (f0 @ f0))
    trivial = [("flow direction", flow_mult)]
    if bvp.energy is not None:
        Eq = bvp.cache.get(("floquet", "energy_gradient"), lambda: _energy_gradient(sys, bvp))
        gE = np.asarray(Eq(np.asarray(sys.function("chart")(z0, p)).ravel(), p)).ravel()
        V = scipy.linalg.null_space(gE[None, :])
        reduced = np.linalg.lstsq(V, jac @ V, rcond=None)[0]  # V orthonormal: V^T jac V
        mults = _sorted(np.linalg.eigvals(reduced))
        energy_mult = complex(gE @ jac @ gE / (gE @ gE))
        trivial.append(("energy", energy_mult))
    else:
        reduced = jac
        mults = _sorted(np.linalg.eigvals(jac))
    mirrored = bvp.options.closing == "symmetry"
    full = _sorted(mults**2) if mirrored else mults
    return Floquet(mults, tuple(trivial), jac, monodromy, _sorted(ev_full), full, mirrored,
                   reduced)


def ift_jacobian(sol) -> np.ndarray:
    """Return-map Jacobian in chart coordinates by the implicit-function theorem.

    The shooting equations without the closing (and energy) rows determine the
    nodes and durations as functions of ``z0 = lift(q)``; differentiating them
    implicitly gives ``d x_end / d q`` directly from the BVP, without saltation
    matrices (the ``A`` of :func:`return_map_sensitivities`).
    """
    return return_map_sensitivities(sol)[0]


def guard_lift_jacobian(system, x, p, mode: str, transition: str) -> np.ndarray:
    """Jacobian of the section lift on the smooth piece that is ``transition``'s guard.

    A section made of several guards (EduBot: ``x1 = 0`` for ``th > 0``,
    ``x2 = 0`` for ``th < 0``) has a kink where they meet, and the model's
    ``lift_jacobian`` there is neither side's. On the piece ``g = 0`` the lift
    ``L = dx/dq`` solves ``[chart_x; g_x] L = [I; 0]`` (chart and guard
    together determine the state to first order).

    Parameters
    ----------
    system
        The hybrid system (with a section).
    x, p
        Section state (on the guard) and parameters.
    mode, transition
        The section transition whose guard is the piece.

    Returns
    -------
    numpy.ndarray
        ``nx x d``.
    """
    C = np.asarray(system.function("chart_jacobian")(x, p))
    _, dg, _ = system.function("event_jacobians", mode, transition)(x, p)
    A = np.vstack([C, np.asarray(dg, float).reshape(1, -1)])
    rhs = np.vstack([np.eye(C.shape[0]), np.zeros((1, C.shape[0]))])
    return np.linalg.solve(A, rhs)
