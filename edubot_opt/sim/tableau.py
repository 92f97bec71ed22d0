"""Butcher tableaux of the fixed-step explicit Runge-Kutta methods written out in CasADi.

One source for the shooting flows (:func:`edubot_opt.orbit.transcription.rk_flow`)
and the batch simulator (:mod:`edubot_opt.sim.batch`): the 12-stage, order-8
tableau of DOP853 is SciPy's, and the classical RK4 tableau is written here.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import DOP853

__all__ = ["METHODS", "tableau", "rk_step"]

#: names accepted by :func:`tableau`
METHODS = ("dop853", "rk4")


def tableau(method: str = "dop853") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of an explicit Runge-Kutta method.

    Parameters
    ----------
    method
        ``'dop853'`` (12 stages, order 8, SciPy's coefficients) or ``'rk4'``.

    Returns
    -------
    tuple of numpy.ndarray
        Stage matrix ``A`` (``s x s``, strictly lower triangular), weights ``B``
        and nodes ``C`` (``s`` each).
    """
    if method == "dop853":
        return np.asarray(DOP853.A), np.asarray(DOP853.B), np.asarray(DOP853.C)
    if method == "rk4":
        A = np.zeros((4, 4))
        A[1, 0], A[2, 1], A[3, 2] = 0.5, 0.5, 1.0
        return A, np.array([1, 2, 2, 1]) / 6.0, np.array([0, 0.5, 0.5, 1.0])
    raise ValueError(f"method = {method!r} is invalid: must be one of {METHODS}")


def rk_step(rhs, x, p, h, method: str = "dop853"):
    """One explicit RK step of length ``h`` of ``rhs(x, p)`` (symbolic or numeric).

    Zero coefficients are skipped, so the CasADi expression has no dead terms.
    """
    A, B, _ = tableau(method)
    k = []
    for i in range(len(B)):
        xi = x
        for j in range(i):
            if A[i, j] != 0.0:
                xi = xi + h * A[i, j] * k[j]
        k.append(rhs(xi, p))
    return x + h * sum(B[i] * k[i] for i in range(len(B)) if B[i] != 0.0)
