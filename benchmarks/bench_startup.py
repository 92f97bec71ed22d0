"""Benchmark: ``edubot-opt fixed-point --gait dominant --json`` in a fresh process, against
a fresh-process scipy script doing the same job.

Run with ``python benchmarks/bench_startup.py [--runs N]``.

Timed from outside, start to exit, imports included (the wall clock of the parent
around ``subprocess.run``):

* ours: ``python -m edubot_opt fixed-point --gait dominant --json`` (model, event
  sequence from a simulation, shooting BVP and IPOPT set up, solved, verified, the
  multipliers, the simulated confirmation, the JSON);
* baseline: a fresh Python process that imports numpy/scipy and the hand-written
  return map of ``plain_edubot.py``, solves ``P(q) = q`` with ``scipy.optimize.root``
  (``hybr``, rtol 1e-11, atol 1e-13, xtol 1e-12: the settings of
  ``bench_fixed_point.py``) from the seed ``(-0.32, 0.02, -0.77)`` and prints the
  eigenvalues of a central finite-difference Jacobian (step 1e-5): import, map,
  root, multipliers.

The one thing kept across processes is the compiled IPOPT kernel of the gait's NLP
(:mod:`edubot_opt.core.kernels`, built in the background by the first run that needs
it); every run is otherwise a cold start. The first run is a warm-up (file-system
caches, and the kernel build it starts is awaited) and is not counted; run with
``EDUBOT_OPT_CACHE=off`` to time the command without compiled kernels.

Our command does more than the baseline (it verifies the orbit by an independent
adaptive simulation and an admissibility check, computes the multipliers from exact
sensitivities and confirms them by a simulated perturbation); that is the job a user
gets. Both answers are compared (fixed point and multipliers). The runs alternate
(ours, baseline, ours, ...) so drift of the machine's speed hits both; medians are
quoted, min and max show the spread. The issue's target: the fresh-process command
in <= 1.5 s wall, imports included.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
COMMAND = [sys.executable, "-m", "edubot_opt", "fixed-point", "--gait", "dominant", "--json"]
BASELINE = [sys.executable, str(Path(__file__).resolve()), "--baseline-child"]
TARGET_S = 1.5
Q_SEED = (-0.32, 0.02, -0.77)
PARAMS = {"M": 3.3, "J": 3.3 * 0.08**2 / 3, "w": 0.08, "l0": 0.10, "g": 9.81, "k1": 1000.0,
          "k2": 2000.0, "B1": 8.0, "B2": 8.0, "gamma": 1.5}


def baseline_child() -> int:
    """The scipy script: imports, return map, root, multipliers (one JSON line)."""
    import numpy as np
    from scipy.optimize import root

    sys.path.insert(0, str(HERE))
    from plain_edubot import PlainReturnMap

    P = PlainReturnMap(PARAMS, 1e-11, 1e-13)
    res = root(lambda q: P(q) - q, np.asarray(Q_SEED), method="hybr", tol=1e-12)
    step, cols = 1e-5, []
    for i in range(3):
        dq = np.zeros(3)
        dq[i] = step
        cols.append((P(res.x + dq) - P(res.x - dq)) / (2 * step))
    ev = np.linalg.eigvals(np.column_stack(cols))
    print(json.dumps({"success": bool(res.success), "q": [float(x) for x in res.x],
                      "multipliers": sorted([[float(z.real), float(z.imag)] for z in ev])}))
    return 0


def timed(cmd, env=None) -> tuple[float, str]:
    """Wall time of one fresh process and its stdout (a failure stops the benchmark)."""
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {out.returncode}: {out.stderr[-2000:]}")
    return wall, out.stdout


def stats(xs) -> str:
    return f"{statistics.median(xs):6.2f} s  (min {min(xs):.2f}, max {max(xs):.2f})"


def answers_agree(ours: str, base: str) -> str:
    d, b = json.loads(ours), json.loads(base)
    q = [d["section"][k] for k in ("hd", "th", "thd")]
    m = sorted([z["re"], z["im"]] for z in d["multipliers"])
    dq = max(abs(x - y) for x, y in zip(q, b["q"], strict=True))
    dm = max(abs(x - y) for u, v in zip(m, b["multipliers"], strict=True)
             for x, y in zip(u, v, strict=True))
    return (f"fixed point agrees to {dq:.1e}, multipliers to {dm:.1e} (baseline: "
            f"success={b['success']}; ours: success={d['success']})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="timed runs of each command (median)")
    ap.add_argument("--baseline-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.baseline_child:
        return baseline_child()

    env = {**os.environ, "MPLBACKEND": "Agg"}
    timed(COMMAND, env)  # warm-up (file-system caches), not counted
    # the warm-up may have started the background build of the gait's compiled kernel:
    # wait for it (a kernel being built is a '.lock' file in the cache folder)
    from edubot_opt.core import kernels

    folder, t_wait = kernels.cache_dir(), time.perf_counter()
    while folder is not None and any(folder.glob("*.lock")) and \
            time.perf_counter() - t_wait < 300:
        time.sleep(0.5)
    print(f"kernel cache: {folder or 'off'} (waited {time.perf_counter() - t_wait:.1f} s "
          f"for builds)")
    timed(BASELINE)
    ours, base = [], []
    for _ in range(args.runs):
        t, ours_out = timed(COMMAND, env)
        ours.append(t)
        t, base_out = timed(BASELINE)
        base.append(t)

    o, b = statistics.median(ours), statistics.median(base)
    print(f"fresh process, start to exit, {args.runs} runs each, alternating; medians")
    print(f"  ours (edubot-opt fixed-point --gait dominant --json) {stats(ours)}")
    print(f"  baseline (scipy script)                              {stats(base)}")
    print("  " + answers_agree(ours_out, base_out))
    print()
    print("| what | ours | scipy baseline | ours / baseline | target | met |")
    print("|---|---|---|---|---|---|")
    print(f"| `edubot-opt fixed-point --gait dominant --json`, fresh process | {o:.2f} s "
          f"| {b:.2f} s | {o / b:.2f} | <= {TARGET_S} s wall, imports included "
          f"| {'met' if o <= TARGET_S else 'not met'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
