# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 5. Stiffer middle legs: k1 -> k2 (paper, sections 4.1 and 5)
#
# The paper's design question: does making the middle legs stiffer (`k1 -> k2`)
# remove the roll? It followed the gait by re-simulating at a few `k1` values
# (Figs. 7-9) and compared with the robot (Table 1). Here the gaits are
# *continued* in `k1` as BVPs (pseudo-arclength continuation), which locates
# what happens on the way exactly:
#
# * the dominant gait loses stability in a **period doubling** (a multiplier
#   through -1), and its event sequence stops being admissible soon after
#   (a **sequence change**: an unscheduled liftoff grazes);
# * below `k1 = 1000` the first two touchdowns swap (both legs land at once at
#   the switch), and the branch goes on in the new sequence;
# * a second stable gait, in which the soft leg bounces twice per stance,
#   takes over at larger `k1`; it period-doubles too;
# * the result is drawn as the bifurcation diagram (Fig. 7), the roll against
#   `k1` (Fig. 8), the leg forces (Fig. 9) and beside the robot's Table 1.
#
# Parameters: preset `edubot` (`k2 = 2000` N/m; dampers and `gamma` assumed).
#
# Run as a script: `python notebooks/05_leg_stiffness.py` (`QUICK=1`: shorter
# branches, larger steps, no branch switching, a coarser `k1` grid for the
# simulations; figures go to `$NOTEBOOK_OUT`, default a temporary folder).

# %%
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from edubot_opt_problems.edubot import EDUBOT, edubot_gait, edubot_model
from matplotlib.figure import Figure

from edubot_opt.continuation.engine import ContinuationOptions, continue_gait, switch_period_doubling
from edubot_opt.paper.figures import load_table1, plot_leg_forces, plot_table1_comparison
from edubot_opt.paper.analysis import (
    GaitFinder,
    GaitRecord,
    RollSweep,
    canonical_chart,
    gait_trajectory,
    readme_start,
    roll_trend,
)
from edubot_opt.viz.branch import (
    plot_bifurcation,
    plot_max_roll,
    plot_spectral_radius,
    save_figure,
)
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions, simulate

QUICK = os.environ.get("QUICK", "") not in ("", "0")
OUT = Path(os.environ.get("NOTEBOOK_OUT") or tempfile.mkdtemp(prefix="edubot_nb05_"))
OUT.mkdir(parents=True, exist_ok=True)
WALL0 = time.perf_counter()
np.set_printoptions(precision=6, linewidth=100)


def show(fig, stem):
    """Save ``fig`` as PNG under ``OUT`` (and display it inside Jupyter)."""
    path = save_figure(fig, OUT / f"05_{stem}", formats=("png",), dpi=110)[0]
    print(f"figure written: {path}")
    if "ipykernel" in sys.modules:
        from IPython.display import Image, display

        display(Image(filename=str(path)))


def describe(branch):
    """One line per special point of a branch, then how it ended."""
    print(f"  {len(branch.points)} points, k1 = {branch.values.min():.2f} .. "
          f"{branch.values.max():.2f}; {branch.status}")
    for sp in branch.special_points:
        if sp.type == "end":
            continue
        extra = ""
        if sp.type == "sequence_change":
            new = sp.info.get("new_sequence")
            extra = (f" ({sp.info.get('cause')}; continued in {' '.join(new)})"
                     if sp.info.get("continued") else f" ({sp.info.get('cause')}; branch ends)")
        elif sp.type == "period_doubling":
            extra = f" (critical multiplier {sp.info.get('critical', -1):.6f})"
        print(f"  {sp.type:17s} at k1 = {sp.param:.4f}{extra}")


# continuation settings: larger steps, special points located to 1e-6 N/m, the independent
# adaptive re-simulation of every 20th point; CAREFUL keeps the default step sizes
FAST = ContinuationOptions(ds=0.05, ds_max=0.3, locate_tol=1e-6, full_check_every=20)
CAREFUL = ContinuationOptions(locate_tol=1e-6, full_check_every=20)
print(f"quick mode: {QUICK}; figures in {OUT}")

# %% [markdown]
# ## The dominant gait, continued towards k2

# %%
damped = edubot_model("damped")
params = EDUBOT.resolve()
k2 = params["k2"]
t0 = time.perf_counter()
dom = edubot_gait(damped, params, "dominant")
print(f"dominant gait at k1 = {params['k1']:g}: {dom.message}, "
      f"multipliers {np.round(dom.floquet().multipliers, 4)} ({time.perf_counter() - t0:.1f} s)")
t0 = time.perf_counter()
up = continue_gait(dom, "k1", to=1250.0 if QUICK else k2, options=FAST if QUICK else CAREFUL)
up.label = "dominant, k1 up"
print(f"dominant branch towards k2 ({time.perf_counter() - t0:.1f} s):")
describe(up)
print("  end:", up.message)

# %% [markdown]
# On the way up the spectral radius first falls, then grows: a multiplier
# leaves through -1 (period doubling, the gait becomes unstable), and just
# after that the liftoff of the stiff leg grazes inside the segment where both
# legs extend. The schedule stops being admissible and no period-one orbit
# continues from there: the dominant gait of the paper *ends* at
# `k1 ~ 1214` N/m for this parameter set.
#
# ## Below k1 = 1000: the touchdowns swap
#
# Continuing down, the time between the two touchdowns shrinks to zero (both
# legs land at once) and the branch continues in the sequence that lands on the
# stiff leg first. The small default steps are needed to step across the
# switch (with larger steps the re-posed BVP fails and the branch ends there).

# %%
t0 = time.perf_counter()
down = continue_gait(dom, "k1", to=960.0 if QUICK else 800.0, options=CAREFUL)
down.label = "dominant, k1 down"
print(f"dominant branch down ({time.perf_counter() - t0:.1f} s):")
describe(down)

# %% [markdown]
# ## A second gait: the soft leg bounces twice
#
# What does the robot do beyond the end of the dominant branch? Simulating
# from the README start at `k1 = 1200` settles onto a different stable gait:
# the soft leg lands, lifts off and lands again while the stiff leg is down
# (`... LO1 TD1 MC1 LO1 ...`). It also lands first on the soft leg (so it is
# "dominant" in the paper's sense). We solve it and continue it both ways.

# %%
P12 = {**params, "k1": 1200.0}
finder = GaitFinder(damped)
t0 = time.perf_counter()
dbl = finder.solve(P12, readme_start(P12), settle=40)
print(f"k1 = 1200: {dbl.message}; {' '.join(dbl.sequence)}; multipliers "
      f"{np.round(dbl.floquet().multipliers, 4)} ({time.perf_counter() - t0:.1f} s)")
t0 = time.perf_counter()
dbl_up = continue_gait(dbl, "k1", to=1370.0 if QUICK else k2, options=FAST)
dbl_up.label = "double bounce, k1 up"
dbl_down = continue_gait(dbl, "k1", to=1000.0, options=FAST)
dbl_down.label = "double bounce, k1 down"
print(f"double-bounce branches ({time.perf_counter() - t0:.1f} s):")
describe(dbl_up)
describe(dbl_down)
branches = [up, down, dbl_up, dbl_down]

# %% [markdown]
# The two period-one branches overlap between about `k1 = 1131` and `1214`
# N/m: both gaits are stable there (bistability) until the dominant one
# period-doubles.
#
# ## Period doubling: the period-two branch
#
# At a period doubling a period-two orbit is born. `switch_period_doubling`
# poses it over two half-strides (no mirror shortcut) with the amplitude along
# the critical eigenvector fixed, then the new branch is continued away from
# the period doubling, on the side where the orbit was found. (Full run only;
# it takes a few more seconds per branch.)

# %%
if not QUICK:
    for parent in (up, down, dbl_up):
        pd = next((sp for sp in parent.special_points if sp.type == "period_doubling"), None)
        if pd is None:
            continue
        t0 = time.perf_counter()
        sw = switch_period_doubling(parent, pd)
        print(f"{parent.label}: {sw.message} (half-strides differ by {sw.distance:.2e}; "
              f"{time.perf_counter() - t0:.1f} s)")
        if sw.success:
            # away from the PD, on the side where the period-two orbit was found (a
            # supercritical PD: beyond it, where the period-one gait is unstable)
            to = k2 if sw.param > pd.param else parent.values.min()
            two = continue_gait(sw.solution, "k1", to=to, options=FAST)
            two.label = f"period two, PD of {parent.label}"
            describe(two)
            branches.append(two)
else:
    print("quick mode: branch switching skipped")

# %% [markdown]
# In the full run (this parameter set): the period doubling at `k1 ~ 1196` is
# supercritical, a stable period-two orbit is born beyond it, but it lives only
# up to `k1 ~ 1197.1`, where a liftoff grazes; the one at `k1 ~ 866` is
# subcritical (an unstable period-two orbit on the stable side, up to
# `k1 ~ 874`). At the double bounce's period doubling (`k1 ~ 1361`) the switch
# falls back onto the period-one orbit for every amplitude tried.

# %% [markdown]
# ## Fig. 7: the bifurcation diagram
#
# Touchdown roll angle and roll rate of every branch against `k1` (solid:
# stable, dashed: unstable), with the special points. The paper's Fig. 7
# shows the touchdown state moving toward the origin as `k1 -> k2`.

# %%
labels = [b.label for b in branches]
show(plot_bifurcation(branches, labels=labels), "fig7_bifurcation")
show(plot_spectral_radius(branches, labels=labels), "spectral_radius")
for b in branches:
    st = [p for p in b.points if p.stable]
    if st:
        lo, hi = min(p.param for p in st), max(p.param for p in st)
        print(f"{b.label:28s}: stable for k1 in [{lo:.1f}, {hi:.1f}] of "
              f"[{b.values.min():.1f}, {b.values.max():.1f}]")
    else:
        print(f"{b.label:28s}: no stable point")

# %% [markdown]
# ## What the robot settles to, k1 = 1000 ... 2000
#
# The branches say which gaits exist; a forward simulation from one start says
# which one the model actually runs. For each `k1` we simulate from the README
# start (static tilt, `hd = -0.59` m/s) for 48 half-strides and record over the
# last 8 the largest roll per stride, the period (in half-strides, to 1e-3;
# touchdowns mirrored: period 1 is a period-one gait), the spring that lands
# first and the touchdown rate `hd` (growing: the hop is not settling).

# %%
k1_grid = np.arange(1000.0, k2 + 1, 250.0 if QUICK else 50.0)
settled = []
t0 = time.perf_counter()
for k1 in k1_grid:
    pk = {**params, "k1": float(k1)}
    x0 = ReturnMap(damped, pk).lift(readme_start(pk))
    res = simulate(damped, x0, damped.section.pre_mode, pk, section_crossings=40,
                   options=SimOptions(t_max=25.0))
    if res.status.value != "completed":
        settled.append((k1, math.nan, None, f"{res.status.value}: {res.message[:60]}"))
        continue
    # the last 8 half-strides again, densely sampled (the adaptive steps are long)
    e = res.section_events[-1]
    tail = simulate(damped, e.state_before, e.mode_before, pk, section_crossings=8,
                    options=SimOptions(t_max=10.0, max_step=1e-3), t0=e.time)
    if tail.status.value != "completed":
        settled.append((k1, math.nan, None, f"{tail.status.value}: {tail.message[:60]}"))
        continue
    tds = [e, *[ev for ev in tail.section_events if ev.time > e.time]]
    th = tail.state("th")
    strides = [np.max(np.abs(th[(tail.t >= tds[i].time) & (tail.t <= tds[i + 2].time)]))
               for i in range(0, 8, 2)]
    z = np.array([canonical_chart(damped, damped.param_vector(pk), ev) for ev in tds])
    period = next((p for p in (1, 2, 3, 4) if np.max(np.abs(z[p:] - z[:-p])) < 1e-3), None)
    springs = "".join("s" if ev.info["spring"] == "k1" else "S" for ev in tds[:8])
    hd_td = f"{tds[0].state_before[1]:.2f} .. {tds[-1].state_before[1]:.2f}"
    settled.append((k1, math.degrees(float(np.mean(strides))), period, f"{springs}  {hd_td}"))
print(f"{len(k1_grid)} simulations in {time.perf_counter() - t0:.1f} s")
print("    k1  max roll / stride [deg]  period [half-strides]  landing first (s: k1, S: k2)"
      "  hd at touchdown [m/s]")
for k1, roll, period, springs in settled:
    print(f"{k1:6.0f}  {roll:14.2f}           {period or '> 4 / none':>10}            {springs}")

# %% [markdown]
# ## Fig. 8: roll against k1
#
# Left: roll over one stride of the stable gaits at several `k1`. Right: the
# largest roll along the branches (solid: stable) and what the simulations
# settle to (squares).

# %%
stable_pts = sorted((p for b in branches[:4] for p in b.points if p.stable and p.solution),
                    key=lambda p: p.param)
picks = []
for target in (950.0, 1000.0, 1100.0, 1190.0, 1250.0, 1350.0):
    near = min(stable_pts, key=lambda p: abs(p.param - target))
    if abs(near.param - target) < 30 and near not in picks:
        picks.append(near)
trajs = [gait_trajectory(p.solution, 2, {**params, "k1": p.param},
                         label=f"k1 = {p.param:.0f} N/m") for p in picks]
fig = Figure(figsize=(12.0, 4.0), layout="constrained")
a, b = fig.subplots(1, 2)
for tr in trajs:
    a.plot(tr.t, np.degrees(tr.th), label=tr.label)
a.axhline(0.0, color="0.5", lw=0.8)
a.set_xlabel("time from touchdown [s]")
a.set_ylabel("roll th [deg]")
a.set_title("Roll over one stride, stable period-one gaits", fontsize=10)
a.legend(fontsize=7)
a.grid(True, alpha=0.3)
plot_max_roll(branches, ax=b, labels=labels)
kk = np.array([s[0] for s in settled])
rr = np.array([s[1] for s in settled])
b.plot(kk, rr, "ks", ms=4, mfc="none", label="settled simulation (mean max roll / stride)")
b.legend(fontsize=6)
show(fig, "fig8_roll_vs_k1")
for tr, p in zip(trajs, picks, strict=True):
    print(f"{tr.label}: max |th| {np.degrees(np.max(np.abs(tr.th))):.2f} deg, "
          f"{' '.join(p.sequence)}")

# %% [markdown]
# ## Fig. 9: leg forces
#
# Forces as a force plate under one side of the robot records them: the
# middle leg carries the `k1` spring, front and back share the `k2` spring's
# force equally. Shown for the dominant gait at `k1 = 1000` and the stable
# gait closest to `k2`.

# %%
near_k2 = max(stable_pts, key=lambda p: p.param)
force_trajs = [gait_trajectory(dom, 3, params, label=f"k1 = {params['k1']:g} N/m"),
               gait_trajectory(near_k2.solution, 3, {**params, "k1": near_k2.param},
                               label=f"k1 = {near_k2.param:.0f} N/m")]
show(plot_leg_forces(force_trajs), "fig9_leg_forces")
for tr in force_trajs:
    fm, ff = np.max(tr.middle), np.max(tr.front)
    print(f"{tr.label}: peak middle (k1) {fm:.1f} N, front = back (k2 / 2) {ff:.1f} N, "
          f"k1 spring / k2 spring peak {fm / (2 * ff):.3f}; least leg force "
          f"{min(tr.middle.min(), tr.front.min()):.1f} N")

# %% [markdown]
# The forces dip below zero just before each liftoff: with dampers and the
# default rest-length liftoff the damper pulls on the ground while the spring
# extends back to its rest length. `edubot_model("damped", liftoff="unilateral")`
# lifts a leg off where its force reaches zero instead.

# %% [markdown]
# ## Table 1: the robot beside the model
#
# The robot's average maximum roll at three middle-leg stiffnesses (Table 1)
# against the model's stable period-one gaits (the largest roll of stable
# branch points landing first on the soft leg, one per 25 N/m: the dominant
# gait while it is stable, then the double bounce). The robot's `k2` is not
# published: the comparison is plotted against `k1 / k2` with an *assumed*
# robot `k2 = 600` N/m (see `edubot_opt.paper.figures.plot_table1_comparison`).

# %%
grid = []
for target in np.arange(1000.0, k2, 25.0):  # one point per 25 N/m, as a sweep would have
    # the dominant gait while it is stable, then the double bounce (as a sweep following
    # the stable gait would pick in the bistable overlap)
    for b in (up, dbl_down, dbl_up):
        near = [p for p in b.points if p.stable and p.solution and p.sequence[0] == "TD1"
                and abs(p.param - target) <= 5.0]
        if near:
            grid.append(min(near, key=lambda p: abs(p.param - target)))
            break
records = [GaitRecord("dominant", {**params, "k1": p.param}, True, "stable branch point",
                      p.q0, p.sequence, p.multipliers, p.spectral_radius, True,
                      p.measures["max_abs_th"], p.solution) for p in grid]
sweep = RollSweep("k1", records, "stable branch points, one per 25 N/m")
table = load_table1()
show(plot_table1_comparison(sweep, table, k2), "table1_comparison")
k, roll = sweep.curve()  # rad
print("robot (Table 1):", ", ".join(f"k1 = {a:g}: {r:.4f} +- {e:.4f} rad ({rd:.1f} +- {ed:.1f} deg)"
                                   for a, r, e, rd, ed in zip(table.k1, table.roll,
                                                              table.plus_minus, table.roll_deg,
                                                              table.plus_minus_deg, strict=True)))
print(f"robot: roll falls by {100 * (1 - table.roll[-1] / table.roll[0]):.0f} % from "
      f"k1/k2 = {table.k1[0] / 600:.2f} to {table.k1[-1] / 600:.2f} (assumed k2 = 600 N/m)")
print(f"model: stable gaits landing first on the soft leg for k1/k2 = {k.min() / k2:.3f} .. "
      f"{k.max() / k2:.3f}; largest roll {roll.min():.4f} .. {roll.max():.4f} rad")
trend = roll_trend(k, roll)
rises = "; ".join(f"{ra:.4f} -> {rb:.4f} rad from k1 = {ka:.0f} to {kb:.0f}"
                  for ka, kb, ra, rb in trend.rises[:3])
print(f"model: least-squares slope {100 * trend.slope:.2e} rad per 100 N/m, monotone: "
      f"{trend.monotone}" + (f" (rises: {rises}{' ...' if len(trend.rises) > 3 else ''})"
                             if rises else ""))
print("paper: roll decreases as k1 -> k2 ->",
      "reproduced" if trend.slope < 0 and trend.monotone else "NOT reproduced as a monotone trend")

# %% [markdown]
# Summary for this parameter set (assumed dampers, `gamma` and geometry):
#
# * the dominant gait of the paper is stable from below `k1 = 1000` (the full
#   run finds another period doubling at `k1 ~ 866` N/m) up to a period
#   doubling at `k1 ~ 1196` N/m, and ends at `k1 ~ 1214` N/m (a grazing
#   liftoff); a second stable gait, with a double bounce of the soft leg, takes
#   over from `k1 ~ 1131` (bistable overlap) up to its own period doubling at
#   `k1 ~ 1361` N/m; its branch ends at `k1 ~ 1491` N/m, and beyond that no
#   gait landing first on the soft leg was found;
# * the roll of the stable gaits does not fall steadily as `k1 -> k2`: it drops
#   where the double bounce takes over (about 12 -> 9 degrees near
#   `k1 = 1200`), then grows again towards its period doubling;
# * what a simulation from one start settles to beyond that depends on `k1`:
#   orbits landing alternately on the soft and the stiff spring (`k1 = 1500`),
#   period-one gaits landing first on the stiff spring (about `k1 = 1650` to
#   `1750`), or the robot coming to rest; at
#   `k1 = k2` the body hops without rolling, but the energy added at maximum
#   compression outweighs the dampers and the hop grows until the body hits
#   the ground.
#
# The paper's monotone trend (Fig. 8, Table 1) is therefore not a property of
# the model alone: it depends on the dampers, `gamma` and geometry, which the
# paper does not give.

# %%
print(f"notebook 05 done: {time.perf_counter() - WALL0:.1f} s wall after the imports, "
      f"{time.process_time():.1f} s CPU in all (quick = {QUICK})")
