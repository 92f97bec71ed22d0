"""Benchmark: a 20 x 20 EduBot existence/stability map, serial vs process pool vs Dask.

The damped dominant gait over ``gamma x B1`` (``B2 = B1``) around the preset:
the band where the period-one gait exists runs diagonally through the map
(``gamma`` and damping trade off), so the map holds converged points, borders
where the event sequence stops being admissible and points no region reaches.
The same sweep runs, in the same process and on the same grid,

* serially in this process (``backend='serial'``),
* on a local process pool of ``--workers`` processes (its start-up included),
* on a Dask ``LocalCluster`` with ``--workers`` worker processes on loopback
  (the cluster's start-up timed separately, the sweep on a running cluster),

and the three results are compared (they must be identical). The reference is
one warm solve: the gait BVP at a grid point solved with a built solver from the
decision vector of the neighbouring grid point, with the same admissibility
check a sweep point gets (median of repeats), and the same plus its
multipliers and orbit measures (what every converged sweep point also costs).

Prints times, speed-ups over serial and the per-point cost against the warm
solve; the issue's targets (>= 1.7x on 2 cores, per-point cost within 2x of a
warm solve) are reported, not asserted. Timings depend on what else the machine
is running (the load average is printed).

Run: ``python benchmarks/bench_sweep.py [--n 20] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
from edubot_opt_problems.edubot import EDUBOT, edubot_gait, edubot_model

from edubot_opt.continuation import orbit_measures
from edubot_opt.study.sweep import (
    GaitSpec,
    GridAxis,
    Status,
    SweepOptions,
    SweepProblem,
    Tie,
    run_sweep,
)

GAMMA = (1.44, 1.60)
B1 = (6.4, 9.0)
TARGET_SPEEDUP, TARGET_PER_POINT = 1.7, 2.0
TIMING = ("solve_time", "computed_at")


def problem() -> SweepProblem:
    return SweepProblem(edubot_model("damped"),
                        GaitSpec("dominant", finder="edubot_opt_problems.edubot:edubot_gait",
                                 first_event="TD1"),
                        preset="edubot", roll_state="th")


def grid(n: int):
    return [GridAxis.linspace("gamma", *GAMMA, n), GridAxis.linspace("B1", *B1, n)]


def warm_solve(n: int, repeats: int = 7) -> tuple[float, float]:
    """Median time of a warm solve one grid step away, and with multipliers and measures."""
    system = edubot_model("damped")
    p0 = EDUBOT.resolve()
    sol0 = edubot_gait(system, p0, "dominant")
    dg = (GAMMA[1] - GAMMA[0]) / (n - 1)
    p1 = EDUBOT.resolve({"gamma": p0["gamma"] + dg})
    solver = sol0.solver
    solver.solve(p1, sol0.w)  # the first call pays for lazily built functions
    t_solve, t_full = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sol = solver.solve(p1, sol0.w)
        t1 = time.perf_counter()
        sol.floquet()
        orbit_measures(sol)
        t2 = time.perf_counter()
        assert sol.success, sol.message
        t_solve.append(t1 - t0)
        t_full.append(t2 - t0)
    return statistics.median(t_solve), statistics.median(t_full)


def same(a, b) -> bool:
    for k in a.data_vars:
        if k in TIMING:
            continue
        x, y = np.asarray(a[k].values), np.asarray(b[k].values)
        ok = np.array_equal(x, y, equal_nan=True) if x.dtype.kind == "f" else np.array_equal(x, y)
        if not ok:
            print(f"  differs: {k}")
            return False
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=20, help="grid points per parameter")
    ap.add_argument("--workers", type=int, default=2, help="pool / Dask worker processes")
    args = ap.parse_args(argv)
    n, nw = args.n, args.workers
    print(f"map: dominant gait, gamma in [{GAMMA[0]}, {GAMMA[1]}] x B1 in [{B1[0]}, {B1[1]}] "
          f"(B2 = B1), {n} x {n} = {n * n} points; {os.cpu_count()} cores, load average "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")

    t_warm, t_warm_full = warm_solve(n)
    print(f"warm solve (one grid step, admissibility checked): {1e3 * t_warm:.1f} ms; with "
          f"multipliers and orbit measures: {1e3 * t_warm_full:.1f} ms")

    ties = [Tie("B2", "B1")]
    prob = problem()
    t0 = time.perf_counter()
    serial = run_sweep(prob, grid(n), ties, SweepOptions(backend="serial"))
    t_serial = time.perf_counter() - t0
    t0 = time.perf_counter()
    pool = run_sweep(prob, grid(n), ties, SweepOptions(backend="processes", workers=nw))
    t_pool = time.perf_counter() - t0

    from distributed import LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(n_workers=nw, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        t_cluster = time.perf_counter() - t0
        t0 = time.perf_counter()
        dask = run_sweep(prob, grid(n), ties, SweepOptions(scheduler=cluster.scheduler_address))
        t_dask = time.perf_counter() - t0

    c = serial.counts()
    print(f"result: {c['converged']} converged ({serial.to_dict()['stable']} stable), "
          f"{c['inadmissible']} inadmissible, {c['no_gait']} no gait, {c['failed']} failed; "
          f"{serial.computed} points solved, {serial.solves} BVP solves")
    print(f"identical results: pool {'yes' if same(serial.dataset, pool.dataset) else 'NO'}, "
          f"dask {'yes' if same(serial.dataset, dask.dataset) else 'NO'}")
    print(f"serial           {t_serial:7.2f} s")
    print(f"process pool x{nw}  {t_pool:7.2f} s  speed-up {t_serial / t_pool:.2f}x "
          f"(process start-up included)")
    print(f"dask cluster x{nw}  {t_dask:7.2f} s  speed-up {t_serial / t_dask:.2f}x "
          f"(cluster start-up {t_cluster:.2f} s not included)")

    ds = serial.dataset
    st = ds["status"].values.ravel()
    times = ds["solve_time"].values.ravel()
    conv = st == int(Status.CONVERGED)
    per_point = t_serial / max(serial.computed, 1)
    per_conv = float(np.median(times[conv]))
    print(f"per point (serial wall time / points solved): {1e3 * per_point:.1f} ms = "
          f"{per_point / t_warm:.2f}x a warm solve ({per_point / t_warm_full:.2f}x with "
          "multipliers and measures)")
    print(f"per converged point (median worker time): {1e3 * per_conv:.1f} ms = "
          f"{per_conv / t_warm:.2f}x a warm solve")
    other = ~conv & np.isfinite(times) & (times > 0)
    if np.any(other):
        print(f"per point without a gait (median worker time, {int(np.sum(other))} points): "
              f"{1e3 * float(np.median(times[other])):.1f} ms (warm start, sub-steps and "
              "re-posed event words tried)")
    sp = min(t_serial / t_pool, t_serial / t_dask)
    print("targets:")
    print(f"  >= {TARGET_SPEEDUP}x on {nw} workers: {'met' if sp >= TARGET_SPEEDUP else 'NOT met'}"
          f" (pool {t_serial / t_pool:.2f}x, dask {t_serial / t_dask:.2f}x)")
    print(f"  per converged point within {TARGET_PER_POINT:g}x a warm solve: "
          f"{'met' if per_conv <= TARGET_PER_POINT * t_warm else 'NOT met'} "
          f"({per_conv / t_warm:.2f}x)")
    print(f"  per solved point within {TARGET_PER_POINT:g}x a warm solve: "
          f"{'met' if per_point <= TARGET_PER_POINT * t_warm else 'NOT met'} "
          f"({per_point / t_warm:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
