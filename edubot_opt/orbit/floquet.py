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

import cmath
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

__all__ = ["Floquet", "floquet_from_solution", "ift_jacobian", "saltation_matrix"]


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
        return {
            "multipliers": [{"re": float(m.real), "im": float(m.imag), "abs": float(abs(m)),
                             "arg": float(cmath.phase(m))} for m in self.multipliers],
            "full_stride_multipliers": [{"re": float(m.real), "im": float(m.imag)}
                                        for m in self.full_stride],
            "trivial_multipliers": [{"name": n, "re": float(complex(v).real),
                                     "im": float(complex(v).imag)} for n, v in self.trivial],
            "spectral_radius": self.spectral_radius,
            "stable": bool(self.stable),
        }


def _sorted(ev: np.ndarray) -> np.ndarray:
    ev = np.asarray(ev, complex)
    return ev[np.lexsort((-ev.imag, -np.abs(ev)))]


def saltation_matrix(Rx, f_minus, f_plus, dg) -> np.ndarray:
    """Saltation matrix ``Xi = R_x + (f+ - R_x f-) dg^T / (dg . f-)``."""
    Rx = np.asarray(Rx, float)
    f_minus, f_plus, dg = (np.asarray(v, float).ravel() for v in (f_minus, f_plus, dg))
    rate = float(dg @ f_minus)
    if abs(rate) < 1e-14:
        raise ValueError("grazing event: the guard's rate along the flow is zero")
    return Rx + np.outer(f_plus - Rx @ f_minus, dg) / rate


def _sens(bvp) -> dict:
    """Cached sensitivity functions of a BVP's system (built once)."""
    if getattr(bvp, "_sens_cache", None) is not None:
        return bvp._sens_cache
    sys = bvp.system
    x, p = sys.x, sys.p
    x0, T = ca.SX.sym("x0", sys.nx), ca.SX.sym("T")
    pl = ca.vertcat(p, 0)  # the unfolding parameter is zero on the orbit
    flow_jac = {m: ca.Function(f"phi{i}", [x0, T, p], [ca.jacobian(F(x0, T, pl), x0)])
                for i, (m, F) in enumerate(bvp._flows.items())}
    ev = {}
    for tr in bvp.schedule.transitions:
        key = (tr.source, tr.name)
        if key in ev:
            continue
        r = x if tr.reset is None else tr.reset
        ev[key] = ca.Function("ev", [x, p], [ca.jacobian(r, x), ca.gradient(tr.guard, x), r])
    w, P = bvp._w, bvp._P
    cache = {
        "flow_jac": flow_jac,
        "events": ev,
        "rhs": {m: sys.function("rhs", m) for m in sys.modes},
        "jac_g": ca.Function("jg", [w, P], [ca.jacobian(bvp.g, w)]),
        "jac_end": ca.Function("je", [w, P], [ca.jacobian(bvp.ends(w, P)[:, -1], w)]),
    }
    bvp._sens_cache = cache
    return cache


def _chart_jacobians(sys, p, z0, x_end_sym):
    sec = sys.require_section()
    q = sec.q
    Dlift = np.asarray(ca.Function("dl", [q, sys.p], [ca.jacobian(sec.lift, q)])(
        np.asarray(sys.function("chart")(z0, p)).ravel(), p))
    Dchart = np.asarray(ca.Function("dc", [sys.x, sys.p], [ca.jacobian(sec.chart, sys.x)])(
        x_end_sym, p))
    return Dlift, Dchart


def _symmetry_jac(sys, bvp, p, x):
    if bvp.options.closing != "symmetry":
        return np.eye(sys.nx), x
    sm = sys.require_section().symmetry.state_map
    f = ca.Function("sj", [sys.x, sys.p], [ca.jacobian(sm, sys.x), sm])
    J, y = f(x, p)
    return np.asarray(J), np.asarray(y).ravel()


def floquet_from_solution(sol) -> Floquet:
    """Multipliers of a converged :class:`~edubot_opt.orbit.solve.GaitSolution`."""
    bvp, sys, p = sol.bvp, sol.system, sol.params
    sens = _sens(bvp)
    parts = bvp.unpack(sol.w)
    sch, nodes = bvp.schedule, bvp.layout.nodes
    T, X = parts["T"], parts["X"]
    P = bvp.nlp_params(p, sol.energy if bvp.energy else None)
    ends = np.asarray(bvp.ends(sol.w, P)).T

    def xi(tr, xm):
        Rx, dg, xp = (np.asarray(v) for v in sens["events"][(tr.source, tr.name)](xm, p))
        fm = np.asarray(sens["rhs"][tr.source](xm, p)).ravel()
        fp = np.asarray(sens["rhs"][tr.target](xp.ravel(), p)).ravel()
        return saltation_matrix(Rx, fm, fp, dg)

    z0 = parts["z0"]
    M = xi(sch.transitions[0], z0)
    for j, m in enumerate(sch.modes):
        K = nodes[j]
        for k in range(K):
            M = np.asarray(sens["flow_jac"][m](X[j][k], T[j] / K, p)) @ M
        if j + 1 < sch.n_segments:
            M = xi(sch.transitions[j + 1], ends[j]) @ M
    last = sch.transitions[-1]
    x_end = ends[-1]
    Sx, _ = _symmetry_jac(sys, bvp, p, x_end)
    monodromy = Sx @ M
    # projection onto the section along the flow at the end (time of the last event)
    _, dg, _ = (np.asarray(v) for v in sens["events"][(last.source, last.name)](x_end, p))
    dg = dg.ravel()
    f_end = np.asarray(sens["rhs"][last.source](x_end, p)).ravel()
    Pi = np.eye(sys.nx) - np.outer(f_end, dg) / float(dg @ f_end)
    Dlift, Dchart = _chart_jacobians(sys, p, z0, z0)
    jac = Dchart @ Sx @ Pi @ M @ Dlift
    return _classify(sys, bvp, sol, jac, monodromy, z0, p)


def _classify(sys, bvp, sol, jac, monodromy, z0, p) -> Floquet:
    sec = sys.require_section()
    ev_full = np.linalg.eigvals(monodromy)
    # the flow direction f(z0) is an eigenvector with eigenvalue 1: remove it by value
    f0 = np.asarray(sys.function("rhs", sec.pre_mode)(z0, p)).ravel()
    flow_mult = complex(f0 @ monodromy @ f0 / (f0 @ f0))
    trivial = [("flow direction", flow_mult)]
    if bvp.energy is not None:
        q = sec.q
        E_of_q = sys.modes[sec.pre_mode].outputs[bvp.energy]
        Eq = ca.Function("eq", [q, sys.p], [ca.gradient(ca.substitute(E_of_q, sys.x, sec.lift), q)])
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
    implicitly gives ``d x_end / d q`` directly from the BVP.
    """
    bvp, sys, p = sol.bvp, sol.system, sol.params
    sens = _sens(bvp)
    L = bvp.layout
    P = bvp.nlp_params(p, sol.energy if bvp.energy else None)
    Jg = np.asarray(sens["jac_g"](sol.w, P))
    Je = np.asarray(sens["jac_end"](sol.w, P))
    n_open = sum(L.nodes) * L.nx + L.n_seg  # rows before the closing condition
    cols_z0 = np.arange(L.i_z0.start, L.i_z0.stop)
    cols_u = np.arange(L.i_T.start, L.i_X.stop)
    Gu = Jg[:n_open][:, cols_u]
    Gz = Jg[:n_open][:, cols_z0]
    z0 = bvp.unpack(sol.w)["z0"]
    x_end = np.asarray(bvp.ends(sol.w, P))[:, -1]
    Sx, _ = _symmetry_jac(sys, bvp, p, x_end)
    Dlift, Dchart = _chart_jacobians(sys, p, z0, z0)
    du = -np.linalg.solve(Gu, Gz @ Dlift)
    dxe = Je[:, cols_u] @ du + Je[:, cols_z0] @ Dlift
    return Dchart @ Sx @ dxe
