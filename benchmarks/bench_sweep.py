"""Benchmark: a 20 x 20 EduBot existence/stability map, serial vs process pool vs Dask.

The damped dominant gait over ``gamma x B1`` (``B2 = B1``) around the preset:
the band where the period-one gait exists runs diagonally through the map
(``gamma`` and damping trade off), so the map holds converged points, borders
where the event sequence stops being admissible and points no region reaches.
The same sweep runs on the same grid, each in a fresh Python process as a
command would (imports and the problem set up before the clock starts; the
model functions and solvers built inside the timed run, as every sweep must),

* serially in this process (``backend='serial'``),
* on a local process pool of ``--workers`` processes (its start-up included),
* on a Dask ``LocalCluster`` with ``--workers`` worker processes on loopback
  (if ``distributed`` is installed; the cluster's start-up timed separately, the
  sweep on a running cluster),

and the results, saved by each run, are compared (they must be identical, bit
for bit). The
reference is one warm solve: the gait BVP at a grid point solved with a built
solver from the decision vector of the neighbouring grid point, with the same
admissibility check a sweep point gets (median of repeats), and the same plus
its multipliers and orbit measures (what every converged sweep point also costs).

Prints times, speed-ups over serial, the issue's table row (>= 1.7x serial on 2
workers, results unchanged: met / not met) and the per-point cost against the
warm solve; targets are reported, not asserted. Timings depend on what else the
machine is running: the load average is printed before and after every run,
with the CPU time a run used (the sweep process and its pool workers; what the
pool spends beyond the serial run is start-up and solvers built again per worker).

Run: ``python benchmarks/bench_sweep.py [--n 20] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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
    load_sweep,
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


def load() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def child(mode: str, n: int, workers: int, out: str, scheduler: str | None) -> None:
    """One timed sweep in this (fresh) process; prints its wall time as JSON."""
    if mode == "serial":
        opt = SweepOptions(backend="serial")
    elif mode == "pool":
        opt = SweepOptions(backend="processes", workers=workers)
    else:
        opt = SweepOptions(scheduler=scheduler)
    import resource

    def cpu() -> float:
        return sum(r.ru_utime + r.ru_stime for r in (
            resource.getrusage(resource.RUSAGE_SELF),
            resource.getrusage(resource.RUSAGE_CHILDREN)))

    prob, axes = problem(), grid(n)
    c0, t0 = cpu(), time.perf_counter()
    res = run_sweep(prob, axes, [Tie("B2", "B1")], opt, out=out)
    t, c = time.perf_counter() - t0, cpu() - c0
    print(json.dumps({"time": t, "cpu": c, "computed": res.computed, "solves": res.solves}))


def timed(what: str, mode: str, n: int, workers: int, out: Path, scheduler=None):
    """Sweep ``mode`` in a fresh process: its result and wall time (load printed around)."""
    before = load()
    cmd = [sys.executable, __file__, "--child", mode, "--n", str(n), "--workers",
           str(workers), "--out", str(out)] + (["--scheduler", scheduler] if scheduler else [])
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3600, check=False)
    if proc.returncode:
        raise SystemExit(f"{what} failed:\n{proc.stderr}")
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    # CPU of this process and of its pool workers (ended children); a Dask cluster's
    # workers are not its children
    print(f"  {what:<18} {info['time']:7.2f} s wall, {info['cpu']:6.1f} s CPU   (load average "
          f"before {before}; after {load()})")
    return load_sweep(out), info


SPIN = "import time\nt = time.perf_counter()\nx = 0\nfor i in range(10_000_000): x += i\n" \
       "print(time.perf_counter() - t)"


def parallelism(workers: int) -> float:
    """What ``workers`` processes get now: their throughput over one process's.

    The same CPU-bound loop alone, then in ``workers`` processes at once: on
    ``workers`` idle cores this is ``workers``; on a loaded machine less (the
    most any sweep on ``workers`` processes can gain over serial right now).
    """
    def spin(k: int) -> float:
        procs = [subprocess.Popen([sys.executable, "-c", SPIN], stdout=subprocess.PIPE,
                                  text=True) for _ in range(k)]
        return max(float(p.communicate(timeout=120)[0]) for p in procs)

    return workers * spin(1) / spin(workers)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=20, help="grid points per parameter")
    ap.add_argument("--workers", type=int, default=2, help="pool / Dask worker processes")
    ap.add_argument("--child", choices=("serial", "pool", "dask"), help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    ap.add_argument("--scheduler", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    n, nw = args.n, args.workers
    if args.child:
        child(args.child, n, nw, args.out, args.scheduler)
        return 0
    print(f"map: dominant gait, gamma in [{GAMMA[0]}, {GAMMA[1]}] x B1 in [{B1[0]}, {B1[1]}] "
          f"(B2 = B1), {n} x {n} = {n * n} points; {os.cpu_count()} cores, load average "
          f"{load()}")

    t_warm, t_warm_full = warm_solve(n)
    print(f"warm solve (one grid step, admissibility checked): {1e3 * t_warm:.1f} ms; with "
          f"multipliers and orbit measures: {1e3 * t_warm_full:.1f} ms")

    before = parallelism(nw)
    print(f"{nw} processes get {before:.2f}x the throughput of one right now (the load of "
          "other programs): the most a sweep could gain over serial")
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    print("sweeps (each in a fresh process, wall time of run_sweep):")
    serial, info = timed("serial", "serial", n, nw, tmp / "serial.nc")
    t_serial = info["time"]
    runs = {"pool": timed(f"process pool x{nw}", "pool", n, nw, tmp / "pool.nc")}
    try:
        from distributed import LocalCluster
    except ImportError:
        print("  dask: not installed (pip install 'dask[distributed]'), not measured")
    else:
        t0 = time.perf_counter()
        with LocalCluster(n_workers=nw, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None) as cluster:
            t_cluster = time.perf_counter() - t0
            runs["dask"] = timed(f"dask cluster x{nw}", "dask", n, nw, tmp / "dask.nc",
                                 cluster.scheduler_address)
        print(f"  (dask cluster start-up {t_cluster:.2f} s, not included)")
    runs = {k: (ds, i["time"]) for k, (ds, i) in runs.items()}

    st = serial["status"].values.ravel()
    c = {s.label: int(np.sum(st == int(s))) for s in Status}
    stable = int(np.sum(serial["stable"].values.ravel() & (st == int(Status.CONVERGED))))
    print(f"result: {c['converged']} converged ({stable} stable), "
          f"{c['inadmissible']} inadmissible, {c['no_gait']} no gait, {c['failed']} failed, "
          f"{c['not_reached']} not reached; {info['computed']} points solved, "
          f"{info['solves']} BVP solves")
    identical = {k: same(serial, r) for k, (r, _) in runs.items()}
    print("identical results: " + ", ".join(f"{k} {'yes' if v else 'NO'}"
                                            for k, v in identical.items()))
    for k, (_, t) in runs.items():
        print(f"  {k:<5} speed-up {t_serial / t:.2f}x over serial"
              + (" (process start-up included)" if k == "pool" else ""))

    times = serial["solve_time"].values.ravel()
    conv = st == int(Status.CONVERGED)
    per_point = t_serial / max(info["computed"], 1)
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
    after = parallelism(nw)
    print(f"{nw} processes get {after:.2f}x the throughput of one after the runs")
    speedups = {k: t_serial / t for k, (_, t) in runs.items()}
    met = min(speedups.values()) >= TARGET_SPEEDUP and all(identical.values())
    now = ", ".join(f"{k} {v:.2f}x" for k, v in speedups.items())
    verdict = "identical" if all(identical.values()) else "DIFFER"
    print("issue 14 row:")
    print(f"| {n} x {n} sweep on {nw} workers (`bench_sweep.py`) | {now} serial "
          f"({t_serial:.1f} s serial), results {verdict}"
          f" | >= {TARGET_SPEEDUP}x serial on {nw} workers, results unchanged | "
          f"{'met' if met else 'not met'} (load average {load()}; {nw} processes got "
          f"{before:.2f}x / {after:.2f}x one process's throughput before / after) |")
    print("other targets:")
    print(f"  per converged point within {TARGET_PER_POINT:g}x a warm solve: "
          f"{'met' if per_conv <= TARGET_PER_POINT * t_warm else 'not met'} "
          f"({per_conv / t_warm:.2f}x)")
    print(f"  per solved point within {TARGET_PER_POINT:g}x a warm solve: "
          f"{'met' if per_point <= TARGET_PER_POINT * t_warm else 'not met'} "
          f"({per_point / t_warm:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
