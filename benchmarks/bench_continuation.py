"""Benchmark: the damped dominant gait continued in k1 with multipliers at every point.

Ours: pseudo-arclength continuation of the gait BVP (``continue_gait``), warm
(the corrector NLP built beforehand, by a short run) and cold. Baseline: what a
Python user would write — natural-parameter continuation in k1 with the plain
scipy gait finder of ``bench_fixed_point.py`` (``solve_ivp`` DOP853 return map,
rtol 1e-11, + ``scipy.optimize.root`` with a finite-difference Jacobian, seeded
by the previous point) and finite-difference multipliers at every point.

Both follow the branch from k1 = 1000 (k2 = 2000) over the same parameter
values, as far as the period-one gait exists for the preset; the issue's range
is [1000, 2000], and the branch of the ``edubot`` preset ends at a grazing near
k1 = 1214 (see the closing note), so the benchmark uses k1 in [1000, 1190],
before the period doubling, where both methods agree.

Run: ``python benchmarks/bench_continuation.py [--points N]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fixed_point import PARAMS, PlainReturnMap, fd_jacobian  # noqa: E402
from edubot_opt_problems.edubot import EDUBOT, edubot_model  # noqa: E402
from scipy.optimize import root  # noqa: E402

from edubot_opt.continuation import ContinuationOptions, continue_gait  # noqa: E402
from edubot_opt.orbit.gaits import solve_gait  # noqa: E402

K1_START, K1_END = 1000.0, 1190.0
Q_SEED = np.array([-0.32, 0.02, -0.77])
TARGET_POINTS, TARGET_SECONDS, TARGET_RATIO = 100, 5.0, 30.0


def ours(n_points: int, sol=None):
    """Continue from a solved start; returns (branch, seconds)."""
    system = edubot_model("damped")
    p = system.param_vector(EDUBOT.resolve())
    if sol is None:
        sol = solve_gait(system, p, Q_SEED)
    # fixed steps (in scaled arclength) so that n_points cover most of the range
    ds = 0.0085 * 110 / n_points
    opt = ContinuationOptions(ds=ds, ds_max=ds, measures=True, max_points=n_points)
    t0 = time.perf_counter()
    br = continue_gait(sol, "k1", to=K1_END, options=opt)
    return br, time.perf_counter() - t0, sol


def baseline(k1_values, q0):
    """Natural-parameter continuation with the plain scipy finder; FD multipliers."""
    q = np.asarray(q0, float)
    out = []
    t0 = time.perf_counter()
    for k1 in k1_values:
        v = dict(PARAMS, k1=float(k1))
        P = PlainReturnMap(v, 1e-11, 1e-13)
        res = root(lambda z, P=P: P(z) - z, q, method="hybr", tol=1e-12)
        q = res.x
        mult = np.linalg.eigvals(fd_jacobian(P, q, 1e-5))
        out.append((k1, q.copy(), mult, res.success))
    return out, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=110, help="points on the branch (ours)")
    ap.add_argument("--baseline-points", type=int, default=25,
                    help="baseline points timed (its per-point cost is extrapolated)")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    br_cold, t_cont_cold, sol = ours(args.points)
    t_cold = time.perf_counter() - t0
    br, t_warm, _ = ours(args.points, sol)  # the solver and corrector are cached now
    n = len(br.points)
    print(f"ours: {n} points on k1 in [{br.points[0].param:.1f}, {br.points[-1].param:.1f}], "
          f"status {br.status}")
    print(f"  warm {t_warm:.2f} s = {n / t_warm:.1f} points/s ({1e3 * t_warm / n:.1f} ms/point,"
          f" multipliers and admissibility at every point)")
    print(f"  cold {t_cold:.2f} s (first solve, NLP and corrector builds included)")
    err = max(pt.error_estimate for pt in br.points)
    print(f"  largest error estimate on the branch {err:.2g}")

    # baseline on a subset of our parameter values (it is slow); same points, compare
    idx = np.linspace(0, n - 1, min(args.baseline_points, n)).round().astype(int)
    k1s = [br.points[i].param for i in idx]
    base, t_base = baseline(k1s, br.points[0].q0 + np.array([1e-4, 1e-4, -1e-4]))
    per_base = t_base / len(k1s)
    dq = max(float(np.max(np.abs(b[1] - br.points[i].q0))) for b, i in zip(base, idx,
                                                                           strict=True))
    dm = max(float(np.max(np.abs(np.sort_complex(b[2])
                                 - np.sort_complex(br.points[i].multipliers))))
             for b, i in zip(base, idx, strict=True))
    print(f"baseline: {len(k1s)} points in {t_base:.2f} s = {1e3 * per_base:.1f} ms/point "
          f"(natural parameter, scipy root + FD Jacobian, FD multipliers)")
    print(f"  agreement with ours: touchdown {dq:.2g}, multipliers {dm:.2g}")
    ratio = per_base / (t_warm / n)
    print(f"ratio (baseline / ours, per point, warm): {ratio:.1f}x")
    print("targets:")
    print(f"  >= {TARGET_POINTS} points in <= {TARGET_SECONDS:g} s warm: "
          f"{'met' if n >= TARGET_POINTS and t_warm <= TARGET_SECONDS else 'NOT met'} "
          f"({n} points, {t_warm:.2f} s)")
    print(f"  >= {TARGET_RATIO:g}x the baseline: {'met' if ratio >= TARGET_RATIO else 'NOT met'}"
          f" ({ratio:.1f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
