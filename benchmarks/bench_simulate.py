"""Benchmark: one mirrored half-stride of the damped EduBot, edubot_opt against plain scipy.

Run with ``python benchmarks/bench_simulate.py [--repeats N]``.

The baseline is what a user would write without the toolkit: a hand-written
``math``/NumPy right-hand side per regime (damped legs, stiffness ``gamma k`` after
maximum compression, tripods swapping in flight), one ``solve_ivp`` call (DOP853)
per regime with terminal, directed events, at the same tolerances
(`benchmarks/plain_edubot.py`). Both start
from the mirrored fixed point of the edubot preset (docs/model.md) and must agree on the
next touchdown state; the script prints both times (best of N after a warm-up)
and the ratio baseline / ours (> 1 means edubot_opt is faster).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from edubot_opt_problems.edubot import EDUBOT, edubot_model
from plain_edubot import PlainReturnMap

from edubot_opt import SimOptions
from edubot_opt.sim.returnmap import ReturnMap

RTOL, ATOL, T_MAX = 1e-10, 1e-12, 5.0
#: mirrored half-stride fixed point (hd, th, thd) of the damped edubot preset, A frame
Q_STAR = np.array([-0.32151403, 0.01986953, -0.77409563])


# ----------------------------------------------------------------- plain scipy
def plain_half_stride(q, v):
    """Next touchdown from section coordinates ``q = (hd, th, thd)``, mirrored.

    Returns the pre-touchdown state ``S z`` of the next touchdown, its time and the
    event names (the baseline of benchmarks/plain_edubot.py).
    """
    r = PlainReturnMap(v, RTOL, ATOL, T_MAX).evaluate(q)
    if r.q is None:
        raise RuntimeError(f"plain scipy: no return ({r.outcome})")
    return r.state, r.time, r.names


# ------------------------------------------------------------------- timing
def best_time(fn, repeats):
    fn()  # warm-up (CasADi compilation, caches)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=30, help="timed repeats (best is kept)")
    args = ap.parse_args(argv)

    system = edubot_model("damped")
    v = EDUBOT.resolve()
    rmap = ReturnMap(system, v, options=SimOptions(rtol=RTOL, atol=ATOL, t_max=T_MAX))

    ours = rmap.evaluate(Q_STAR)
    if not ours.success:
        raise SystemExit(f"edubot_opt: {ours.message}")
    z_plain, t_plain, names_plain = plain_half_stride(Q_STAR, v)
    diff = np.max(np.abs(ours.x - z_plain))

    t_ours = best_time(lambda: rmap.evaluate(Q_STAR), args.repeats)
    t_base = best_time(lambda: plain_half_stride(Q_STAR, v), args.repeats)

    np.set_printoptions(precision=12, suppress=False)
    print("Mirrored half-stride of the damped EduBot (edubot preset)")
    print(f"  start (hd, th, thd) = {Q_STAR.tolist()}, DOP853, rtol {RTOL:g}, atol {ATOL:g}")
    print(f"  events (edubot_opt): {' '.join(ours.events)}")
    print(f"  events (plain)     : {' '.join(names_plain)}")
    print()
    w = 24
    print(f"{'':{w}s} {'edubot_opt':>22s} {'plain scipy':>22s}")
    for i, n in enumerate(system.state_names):
        print(f"{'S z_next ' + n:{w}s} {ours.x[i]:22.15g} {z_plain[i]:22.15g}")
    print(f"{'return time [s]':{w}s} {ours.time:22.15g} {t_plain:22.15g}")
    print(f"{'best time [ms]':{w}s} {1e3 * t_ours:22.3f} {1e3 * t_base:22.3f}")
    print()
    print(f"max |state difference|   {diff:.3e}  ({'OK' if diff <= 1e-9 else 'TOO LARGE'})")
    print(f"ratio baseline / ours    {t_base / t_ours:.2f}  (best of {args.repeats} after warm-up;"
          f" > 1: edubot_opt faster)")
    return 0 if diff <= 1e-9 else 1


if __name__ == "__main__":
    raise SystemExit(main())
