"""Benchmark: the k1 diagram of edubot-paper against a plain scipy sweep of the same study.

Ours: ``edubot-opt diagram --preset edubot-paper --param k1 --from 1000 --to 2000``
(named gaits at 1000, a grid of 24 touchdown states settled at 3 values of k1,
every family continued through its sequence changes, period doublings switched,
duplicates merged), run in-process with ``--json``.

Baseline: what a Python user would write with scipy alone: at each k1 of a grid
(every 50 N/m), the same 24 start states are settled by 40 returns of the
hand-written return map of ``plain_edubot.py`` (``solve_ivp`` DOP853, rtol
1e-10), and every state that settled is polished by ``scipy.optimize.root``
(hybr, finite-difference Jacobian) on ``P(q) - q``; distinct fixed points
(1e-6 apart) count as gaits at that k1, distinct event words over the grid as
"branches". It finds only the period-one gaits a simulation settles onto
(stable ones) and says nothing about where they end.

Prints total time, points per second and branches of both, and the ratios,
and what the diagram searched at one value (the symmetric hop at k1 = k2).
Run: ``python benchmarks/bench_diagram.py [--quick] [--out FILE]`` (``--quick``:
k1 in [1000, 1050], 1 sample, 10 settling returns; baseline on 3 values with 4
start states: about a minute; ``--out``: also write our diagram file, every
branch with its points, to FILE). The full run took 16 minutes on two shared
cores at session start and 36 minutes under a load of about five (ours 297 s
and 720 s, the baseline 659 s and 1431 s; time ratio 0.45 and 0.50, points per
second 37.6 and 35.6 times the baseline's).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from edubot_opt_problems.edubot import SETTLE_GRID as EDUBOT_GRID  # noqa: E402
from plain_edubot import PlainReturnMap  # noqa: E402
from scipy.optimize import root  # noqa: E402

from edubot_opt.cli.main import main  # noqa: E402
from edubot_opt.model.presets import get_preset  # noqa: E402


def ours(lo: float, hi: float, quick: bool, out: str | None = None) -> dict:
    argv = ["diagram", "--preset", "edubot-paper", "--param", "k1", "--from", str(lo),
            "--to", str(hi), "--json"]
    if out:
        argv += ["--out", out]
    if quick:
        argv += ["--samples", "1", "--settle", "10"]
    out = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out):
        code = main(argv)
    seconds = time.perf_counter() - t0
    doc = json.loads(out.getvalue())
    points = sum(len(b["points"]) for b in doc["branches"])
    return {"code": code, "seconds": seconds, "points": points, "doc": doc,
            "branches": len(doc["branches"])}


def baseline(values, starts, settle: int) -> dict:
    import edubot_opt_problems.edubot_presets  # noqa: F401  (registers edubot-paper)

    base = get_preset("edubot-paper").resolve()
    words: set[tuple[str, ...]] = set()
    points = 0
    t0 = time.perf_counter()
    for k1 in values:
        P = PlainReturnMap({**base, "k1": float(k1)}, rtol=1e-10, atol=1e-12)
        found: list[np.ndarray] = []
        for q in starts:
            q = np.asarray(q, float)
            ok = True
            for _ in range(settle):
                r = P.evaluate(q)
                if r.q is None:
                    ok = False
                    break
                q = r.q
            if not ok or np.max(np.abs(P.evaluate(q).q - q)) > 1e-3:
                continue  # fell, came to rest, or not (yet) a period-one gait
            sol = root(lambda x, P=P: P(x) - x, q, method="hybr", options={"xtol": 1e-12})
            if not sol.success or any(np.max(np.abs(sol.x - z)) < 1e-6 for z in found):
                continue
            found.append(sol.x)
            P(sol.x)
            words.add(tuple(P.names))
        points += len(found)
    return {"seconds": time.perf_counter() - t0, "points": points, "branches": len(words)}


def main_(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short range, about a minute")
    ap.add_argument("--out", default=None, metavar="FILE",
                    help="also write our diagram file (every branch, all points) to FILE")
    args = ap.parse_args(argv)
    lo, hi = (1000.0, 1050.0) if args.quick else (1000.0, 2000.0)
    if args.quick:
        values = [1000.0, 1025.0, 1050.0]
        starts = list(itertools.product(EDUBOT_GRID["hd"][:1], EDUBOT_GRID["th"], (0.0,)))
        settle = 10
    else:
        values = list(np.arange(lo, hi + 1, 50.0))
        starts = list(itertools.product(*(EDUBOT_GRID[c] for c in ("hd", "th", "thd"))))
        settle = 40
    o = ours(lo, hi, args.quick, args.out)
    b = baseline(values, starts, settle)
    print(f"k1 in [{lo:g}, {hi:g}], edubot-paper")
    print(f"ours (edubot-opt diagram): {o['seconds']:8.1f} s, {o['points']:5d} points "
          f"({o['points'] / o['seconds']:.2f} / s), {o['branches']} branches "
          f"(exit {o['code']})")
    for br in o["doc"]["branches"]:
        ends = "; ".join(f"{e['direction']} at {e['param']:.6g} ({e['reason']})"
                         for e in br["ends"])
        lo_b = min((p["param"] for p in br["points"]), default=float("nan"))
        hi_b = max((p["param"] for p in br["points"]), default=float("nan"))
        print(f"  {br['label']}: {len(br['points'])} points on {lo_b:.6g}..{hi_b:.6g}; {ends}")
    for rec in o["doc"].get("searches", []):
        print(f"  search {rec['name']} at k1 = {rec['param']:g}: {rec['status']}: "
              f"{rec['message']}")
    print(f"baseline (settle + scipy root on a {len(values)}-value grid, {len(starts)} "
          f"starts): {b['seconds']:8.1f} s, {b['points']:5d} points "
          f"({b['points'] / max(b['seconds'], 1e-9):.2f} / s), {b['branches']} words")
    rate_o, rate_b = o["points"] / o["seconds"], b["points"] / b["seconds"]
    print(f"ratio: time ours / baseline {o['seconds'] / b['seconds']:.2f}, points per second "
          f"ours / baseline {rate_o / max(rate_b, 1e-9):.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main_())
