"""Location of special points between two accepted branch points.

A sign change of a test function (:mod:`edubot_opt.continuation.detection`)
or of the tangent's parameter component (a fold) between two points is
located by secant/bisection in the arclength to ``locate_tol`` in ``mu``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from edubot_opt.continuation.branch import Branch, BranchPoint, ContinuationOptions, SpecialPoint
from edubot_opt.continuation.detection import TEST_FUNCTIONS, classify_change
from edubot_opt.continuation.step import State, eval_at, make_point

__all__ = ["secant_locate", "detect"]


def secant_locate(f: Callable[[float], tuple[float, object]], a: float, fa: float, b: float,
                  fb: float, mu_of: Callable[[object], float], tol: float, maxit: int = 60,
                  s_tol: float = math.inf):
    """Illinois false position on ``s`` in ``[a, b]`` for a sign change of ``f``.

    ``f(s)`` returns ``(value, payload)``; stops when the parameter values of the
    bracket ends differ by less than ``tol`` and the ends by at most ``s_tol`` in
    ``s`` (at a fold the parameter is quadratic in ``s``: ends far apart in ``s``
    have close parameter values). Returns the payload nearest the root.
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
        if pa is not None and abs(mu_of(pa) - mu_of(pb)) < tol and abs(a - b) <= s_tol:
            return pb
    return best


def detect(branch: Branch, st: State, a: BranchPoint, b: BranchPoint,
           opt: ContinuationOptions) -> None:
    """Locate sign changes of the test functions between accepted points ``a`` and ``b``.

    Appends the located points (and a ``stability_change`` where the stability
    differs) to ``branch.special_points``.
    """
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
            sol, mu_new = eval_at(st, a.w, a.param / scale, ta, s, verify=False)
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
        # a fold also to locate_tol in the scaled arclength (the orbit moves linearly in s)
        found = secant_locate(f, 0.0, fa, s_total, fb, lambda pl: pl[1], opt.locate_tol,
                              s_tol=opt.locate_tol / scale if fn is None else math.inf)
        if found is None:
            continue
        sol, mu_val = found
        sp_point = make_point(sol, mu_val, None, replace(opt, measures=False))
        info = classify_change(name, a, b, sol)
        if name == "neimark_sacker" and not info.get("complex_pair"):
            continue  # a neutral saddle, not a bifurcation
        branch.special_points.append(SpecialPoint(name, mu_val, sp_point, info))
        if a.stable != b.stable:
            branch.special_points.append(
                SpecialPoint("stability_change", mu_val, sp_point,
                             {"cause": name, "stable_before": a.stable, "stable_after": b.stable}))
