"""Benchmark: the period-doubling curve of the damped EduBot in (k1, gamma), gamma in [1.4, 1.7].

Ours: ``continue_curve(kind='pd')`` from the PD of the dominant gait located at
the preset ``gamma = 1.5`` (``continue_gait`` in k1), both ways in gamma until
the curve leaves the box or ends (at a sequence boundary), with points placed
at the 20 values of gamma of the baseline (``at=``); the time includes building
the augmented system. Baseline, the way a user would without this feature:
at each of 20 values of gamma in the range the curve covers, locate the PD by
one-parameter continuation in k1 (``continue_gait``, default options), started
from an orbit solved near the previous PD (warm guesses, and the k1 trend of
the previous two PDs, which a user would also exploit). Both run here, in the
same process; the agreement of the located PDs is printed.

Run: ``python benchmarks/bench_curve.py``.
"""

from __future__ import annotations

import os
import time

import numpy as np
from edubot_opt_problems.edubot import EDUBOT, edubot_gait, edubot_model

from edubot_opt.continuation import (
    ContinuationOptions,
    CurveOptions,
    continue_curve,
    continue_gait,
    curve_start,
)

GAMMA = (1.4, 1.7)
N_BASE = 20
#: the issue names no number: the feature should at least beat the user's loop
TARGET_RATIO = 1.0


def located_pd(start, k1_from: float, k1_to: float):
    br = continue_gait(start, "k1", to=k1_to, options=ContinuationOptions(measures=False))
    pds = [s for s in br.special_points if s.type == "period_doubling"]
    return pds[0] if pds else None, br


def main() -> None:
    system = edubot_model("damped")
    P = EDUBOT.resolve()
    t0 = time.perf_counter()
    sol = edubot_gait(system, {**P, "k1": 1190.0}, "dominant")
    br = continue_gait(sol, "k1", to=1200.0)
    start = curve_start(br, "pd")
    t_start = time.perf_counter() - t0
    print(f"start: PD at k1 = {start.params[system.parameter_names.index('k1')]:.10g}, "
          f"gamma = 1.5 ({t_start:.2f} s, shared by both)")

    # a first ours run to find the covered range (its time is the curve's time)
    t0 = time.perf_counter()
    opt = CurveOptions(max_points=200)
    up = continue_curve(start, "pd", "k1", "gamma", bounds={"gamma": GAMMA}, options=opt)
    down = continue_curve(start, "pd", "k1", "gamma", bounds={"gamma": GAMMA}, direction=-1,
                          options=opt)
    t_ours = time.perf_counter() - t0
    g_lo = min(down.values2.min(), up.values2.min())
    g_hi = max(down.values2.max(), up.values2.max())
    n_ours = len(up.points) + len(down.points) - 1
    print(f"ours: {n_ours} points over gamma in [{g_lo:.6g}, {g_hi:.6g}] in {t_ours:.2f} s "
          f"(cold: includes building the augmented system)")
    for c, d in ((up, "up"), (down, "down")):
        print(f"  {d}: {c.status.value}: {c.message}")
        for s in c.special_points:
            print(f"    {s.type} at k1 = {s.param:.10g}, gamma = {s.point.param2:.10g}")

    gammas = np.linspace(g_lo, g_hi, N_BASE + 2)[1:-1]
    # ours at the baseline's gammas (warm: the system is built), for the comparison
    t0 = time.perf_counter()
    at_up = [g for g in gammas if g > 1.5]
    at_down = [g for g in gammas if g <= 1.5]
    cu = continue_curve(start, "pd", "k1", "gamma", bounds={"gamma": GAMMA}, options=opt,
                        at={"gamma": at_up})
    cd = continue_curve(start, "pd", "k1", "gamma", bounds={"gamma": GAMMA}, direction=-1,
                        options=opt, at={"gamma": at_down})
    t_ours_at = time.perf_counter() - t0
    ours_at = {round(s.point.param2, 12): s.param for c in (cu, cd) for s in c.special_points
               if s.type == "user"}
    print(f"ours with points at the {N_BASE} gammas (warm): {t_ours_at:.2f} s")

    # baseline: 20 one-parameter continuations, outwards from gamma = 1.5
    t0 = time.perf_counter()
    solver = sol.solver
    base = {}
    fails = 0
    for side in (at_up, at_down[::-1]):
        hist = [(1.5, start.params[system.parameter_names.index("k1")], start.w)]
        for g in side:
            if len(hist) >= 2:
                (g0, k0, _), (g1, k1v, _) = hist[-2], hist[-1]
                k_guess = k1v + (k1v - k0) / (g1 - g0) * (g - g1)
            else:
                k_guess = hist[-1][1]
            w = hist[-1][2]
            st = solver.solve({**P, "k1": k_guess + 10.0, "gamma": g}, w)
            if not st.success:
                st = solver.solve({**P, "k1": hist[-1][1] + 10.0, "gamma": g}, w)
            if not st.success:
                fails += 1
                continue
            sp, _ = located_pd(st, k_guess + 10.0, k_guess - 30.0)
            if sp is None:
                fails += 1
                continue
            base[round(float(g), 12)] = sp.param
            hist.append((g, sp.param, sp.point.w))
    t_base = time.perf_counter() - t0
    diffs = [abs(base[g] - ours_at[g]) for g in base if g in ours_at]
    print(f"baseline: {len(base)} of {N_BASE} PDs located by one-parameter continuation in "
          f"{t_base:.2f} s ({fails} failed)")
    if diffs:
        print(f"agreement ours vs baseline: max |dk1| = {max(diffs):.3g} over {len(diffs)} gammas")
    ratio = t_base / t_ours
    print(f"ratio baseline / ours (cold curve, {n_ours} points): {ratio:.2f}  "
          f"[{'met' if ratio >= TARGET_RATIO else 'not met'}: target >= {TARGET_RATIO:g}]")
    print(f"ratio baseline / ours at the same {N_BASE} gammas: {t_base / t_ours_at:.2f}")
    print(f"load: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
