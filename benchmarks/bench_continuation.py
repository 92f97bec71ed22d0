"""Benchmark: the damped dominant EduBot gait continued in k1 from 1000 to its period doubling.

A fixed parameter range, not a fixed number of points: both methods follow the
branch of the ``edubot`` preset (k2 = 2000) from k1 = 1000 to k1 = 1197, just
beyond its period doubling at k1 = 1196.4498 (README), with the multipliers at
every point, and locate that period doubling.

* Ours: pseudo-arclength continuation of the gait BVP (``continue_gait``) with the
  library's default options (the CLI's too: nothing is tuned here), warm (the
  solver and the corrector NLP built by a first run, which is reported as cold).
  Every point is verified (fine-grid admissibility, error estimate, the two
  return-map Jacobians compared; the adaptive re-simulation at intervals and at
  the special points) and the period doubling is located to ``locate_tol``
  (1e-8 in k1). The previous default step control (``ds_max`` 0.1, ``grow`` 1.5,
  no angle control) is run over the same range for comparison.
* Baseline: what a Python user would write — natural-parameter continuation with
  the plain scipy gait finder of ``bench_fixed_point.py`` (``solve_ivp`` DOP853
  return map at rtol 1e-11, ``scipy.optimize.root`` ``hybr`` with its
  finite-difference Jacobian, tol 1e-12, seeded by the previous point) and
  central finite-difference multipliers at every point, at the same parameter
  values as ours (so the same range and the same points per unit of k1); then
  the period doubling located by ``scipy.optimize.brentq`` on ``min Re m + 1``
  between the two points where it changes sign, to ``xtol`` = ``locate_tol``.

Printed: points and points per unit of k1, time per point (wall, and CPU as the
less load-dependent measure), total time, the
ratio (per point and for the whole range), the agreement of the two, and the
issue's targets as met / not met (">= 30x the baseline per point", "1000 ->
its period doubling in <= 1 s warm").

Run: ``python benchmarks/bench_continuation.py``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fixed_point import PARAMS, PlainReturnMap, fd_jacobian  # noqa: E402
from edubot_opt_problems.edubot import EDUBOT, edubot_model  # noqa: E402
from scipy.optimize import brentq, root  # noqa: E402

from edubot_opt.continuation import ContinuationOptions, continue_gait  # noqa: E402
from edubot_opt.orbit.gaits import solve_gait  # noqa: E402

K1_START, K1_END = 1000.0, 1197.0
K1_PD = 1196.4498  # README (to the digits quoted there): a sanity check
Q_SEED = np.array([-0.32, 0.02, -0.77])
TARGET_RATIO, TARGET_SECONDS = 30.0, 1.0
#: the step control before issue 14 item 2 (for comparison in the same run)
OLD_STEPS = {"ds_max": 0.1, "grow": 1.5, "max_angle": 0.0}


def start_solution():
    system = edubot_model("damped")
    return solve_gait(system, system.param_vector(EDUBOT.resolve()), Q_SEED)


def ours(sol, **options):
    """``continue_gait`` over the range; returns (branch, wall seconds, CPU seconds)."""
    opt = ContinuationOptions(**options)
    t0, c0 = time.perf_counter(), time.process_time()
    br = continue_gait(sol, "k1", to=K1_END, options=opt)
    return br, time.perf_counter() - t0, time.process_time() - c0


def baseline_point(k1, q):
    """Plain scipy gait and FD multipliers at ``k1`` from the seed ``q``."""
    P = PlainReturnMap(dict(PARAMS, k1=float(k1)), 1e-11, 1e-13)
    res = root(lambda z: P(z) - z, q, method="hybr", tol=1e-12)
    mult = np.linalg.eigvals(fd_jacobian(P, res.x, 1e-5))
    return res.x, mult, bool(res.success)


def pd_test(mult) -> float:
    """``min Re m + 1`` over the real multipliers: changes sign where one passes -1."""
    real = [m.real for m in mult if abs(m.imag) < 1e-9]
    return (min(real) if real else 0.0) + 1.0


def baseline(k1_values, q0, locate_tol):
    """Natural-parameter continuation at ``k1_values``, then the PD by brentq.

    Returns (points, wall and CPU seconds for the points, PD value, wall seconds for the
    PD, evaluations).
    """
    q = np.asarray(q0, float)
    out = []
    t0, c0 = time.perf_counter(), time.process_time()
    for k1 in k1_values:
        q, mult, ok = baseline_point(k1, q)
        out.append((k1, q.copy(), mult, ok))
    t_points, c_points = time.perf_counter() - t0, time.process_time() - c0
    t0 = time.perf_counter()
    pd, n_eval = None, 0
    tests = [pd_test(m) for _, _, m, _ in out]
    for i in range(len(out) - 1):
        if tests[i] * tests[i + 1] < 0:
            q_a = out[i][1]

            def f(k1, q_a=q_a):
                nonlocal n_eval
                n_eval += 1
                return pd_test(baseline_point(k1, q_a)[1])

            pd = brentq(f, out[i][0], out[i + 1][0], xtol=locate_tol)
            break
    return out, (t_points, c_points), pd, time.perf_counter() - t0, n_eval


def describe(name, br, t, cpu):
    n = len(br.points)
    pds = [s.param for s in br.special_points if s.type == "period_doubling"]
    print(f"{name}: {n} points on k1 in [{br.points[0].param:.1f}, {br.points[-1].param:.1f}] "
          f"({br.points_per_unit:.3g} points per unit k1), status {br.status}")
    print(f"  {t:.3f} s = {1e3 * t / n:.1f} ms/point, CPU {1e3 * cpu / n:.1f} ms/point "
          f"(everything included: corrector, tangent, multipliers, checks, detection and "
          f"location)")
    print(f"  period doubling at k1 = {pds[0]:.10f}" if pds else "  no period doubling found")
    return pds[0] if pds else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--no-old", action="store_true",
                    help="skip the run with the previous step control")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} (2-core machine)")

    t0 = time.perf_counter()
    sol = start_solution()
    ours(sol)
    t_cold = time.perf_counter() - t0
    # warm: best of three (the solver and the corrector are cached on the start solution now)
    runs = [ours(sol) for _ in range(3)]
    br = runs[0][0]
    t_warm, c_warm = min(r[1] for r in runs), min(r[2] for r in runs)
    pd_ours = describe("ours (warm, default options)", br, t_warm, c_warm)
    print(f"  cold {t_cold:.2f} s (first solve, NLP and corrector builds included)")
    err = max(pt.error_estimate for pt in br.points)
    print(f"  largest error estimate on the branch {err:.2g}")
    if not args.no_old:
        br_old, t_old, c_old = ours(sol, **OLD_STEPS)
        describe("ours with the previous step control (ds_max 0.1, grow 1.5, no angle control)",
                 br_old, t_old, c_old)

    n = len(br.points)
    opt = br.options
    k1s = [pt.param for pt in br.points]
    base, (t_bpts, c_bpts), pd_base, t_bpd, n_pd = baseline(
        k1s, br.points[0].q0 + np.array([1e-4, 1e-4, -1e-4]), opt.locate_tol)
    t_base = t_bpts + t_bpd
    per_base, per_ours = t_bpts / n, t_warm / n
    ok = sum(b[3] for b in base)
    dq = max(float(np.max(np.abs(b[1] - pt.q0))) for b, pt in zip(base, br.points, strict=True))
    dm = max(float(np.max(np.abs(np.sort_complex(b[2]) - np.sort_complex(pt.multipliers))))
             for b, pt in zip(base, br.points, strict=True))
    print(f"baseline: the same {n} parameter values ({ok} roots converged) in {t_bpts:.2f} s = "
          f"{1e3 * per_base:.1f} ms/point, CPU {1e3 * c_bpts / n:.1f} ms/point (natural "
          f"parameter, scipy root + FD Jacobian, FD "
          f"multipliers); period doubling by brentq: {n_pd} more solves, {t_bpd:.2f} s")
    print(f"  total {t_base:.2f} s; period doubling at k1 = "
          + ("not bracketed" if pd_base is None else f"{pd_base:.10f}"))
    print(f"  agreement with ours: touchdown {dq:.2g}, multipliers {dm:.2g}"
          + ("" if pd_base is None or pd_ours is None
             else f", period doubling {abs(pd_base - pd_ours):.2g}"))
    if pd_ours is not None:
        print(f"  (README: period doubling at k1 = {K1_PD}; ours differs by "
              f"{abs(pd_ours - K1_PD):.2g})")
    ratio = per_base / per_ours
    ratio_total = t_base / t_warm
    print(f"ratio (baseline / ours, warm): per point {ratio:.1f}x "
          f"(baseline points only, ours everything; CPU {c_bpts / c_warm:.1f}x), "
          f"whole range {ratio_total:.1f}x")
    print("targets (issue 14, continuation per point):")
    print(f"  >= {TARGET_RATIO:g}x the baseline per point: "
          f"{'met' if ratio >= TARGET_RATIO else 'NOT met'} ({ratio:.1f}x)")
    reached = pd_ours is not None and br.status == "completed"
    print(f"  k1 1000 -> its period doubling in <= {TARGET_SECONDS:g} s warm: "
          f"{'met' if reached and t_warm <= TARGET_SECONDS else 'NOT met'} "
          f"({t_warm:.2f} s, {n} points, {br.points_per_unit:.3g} per unit k1)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
