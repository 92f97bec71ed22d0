"""Test functions for bifurcations of periodic orbits along a branch.

Each test function is a smooth real function of a solved gait whose sign
changes at the bifurcation; continuation brackets the sign change between two
branch points and locates its zero. ``J`` is the map whose eigenvalues are the
non-trivial multipliers (:attr:`~edubot_opt.orbit.floquet.Floquet.reduced`).

* ``period_doubling``: ``det(I + J)`` (a real multiplier crosses -1);
* ``branch_point``: ``det(J - I)`` (a real multiplier crosses +1; folds have
  it too, and are told apart by the tangent's parameter component);
* ``neimark_sacker``: the bialternate product ``prod_{i<j} (m_i m_j - 1)``,
  whose zero with a complex pair ``m, conj(m)`` is a Neimark-Sacker point (a
  zero with a real pair is a neutral saddle and is not reported). It is not
  used for conservative maps, whose multipliers come in pairs ``m, 1/m``.
"""

from __future__ import annotations

import math

import numpy as np

from edubot_opt.core.jsonio import multipliers_json

__all__ = ["TEST_FUNCTIONS", "classify_change", "unstable_count"]


def _reduced(sol) -> np.ndarray:
    fl = sol.floquet()
    return fl.reduced if fl.reduced is not None else fl.jacobian


def period_doubling(sol) -> float:
    J = _reduced(sol)
    return float(np.linalg.det(np.eye(len(J)) + J))


def branch_point(sol) -> float:
    J = _reduced(sol)
    return float(np.linalg.det(J - np.eye(len(J))))


def neimark_sacker(sol) -> float:
    if sol.bvp.energy is not None:
        return math.nan
    m = sol.floquet().multipliers
    prod = 1.0 + 0j
    for i in range(len(m)):
        for j in range(i + 1, len(m)):
            prod *= m[i] * m[j] - 1.0
    return float(prod.real)


TEST_FUNCTIONS = {
    "period_doubling": period_doubling,
    "branch_point": branch_point,
    "neimark_sacker": neimark_sacker,
}


def unstable_count(multipliers) -> int:
    """Number of multipliers outside the unit circle (by more than ``STABILITY_TOL``)."""
    from edubot_opt.orbit.floquet import STABILITY_TOL

    return int(np.sum(np.abs(np.asarray(multipliers)) > 1.0 + STABILITY_TOL))


def classify_change(name: str, a, b, sol) -> dict:
    """Information recorded with a located special point between points ``a`` and ``b``."""
    m = sol.floquet().multipliers
    info = {
        "multipliers": multipliers_json(m),
        "unstable_before": unstable_count(a.multipliers),
        "unstable_after": unstable_count(b.multipliers),
    }
    if name == "neimark_sacker":
        cpx = [z for z in m if abs(z.imag) > 1e-9]
        info["complex_pair"] = bool(cpx)
        if cpx:
            z = max(cpx, key=lambda v: abs(v))
            info["angle"] = float(np.angle(z))
    if name == "period_doubling":
        info["critical"] = float(min(m, key=lambda v: abs(v + 1)).real)
    if name == "branch_point":
        info["critical"] = float(min(m, key=lambda v: abs(v - 1)).real)
    return info
