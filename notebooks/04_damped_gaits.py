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
# # 4. The damped model: dominant and suppressed gaits (paper, section 4)
#
# The conservative gait is unstable (notebook 03), so the paper adds dampers
# `B1, B2` in parallel with the springs and an energy-addition scheme: when a
# leg reaches maximum compression (`xd_i` crosses 0, eq. 28) its stiffness
# becomes `gamma k_i` until liftoff. Each leg then has three phases (air,
# compressing, extending) and the events are `TD`, `MC` (maximum compression)
# and `LO` of leg 1 or 2. The paper reports two period-one gaits:
#
# * the **dominant** gait, landing first on the soft leg (the one continuing
#   the conservative gait), stable (Fig. 5);
# * the **suppressed** gait, landing first on the stiff leg;
#
# and a perturbation experiment (Fig. 6): at `k1 = 1000` N/m kicks are
# rejected, at `k1 = 1500` N/m they switch the robot between the two gaits.
#
# Here both gaits are solved as BVPs with stability reports, the damped vector
# field of Fig. 5 is drawn, and the perturbation experiment is repeated.
# Dampers and `gamma` are assumed (`B1 = B2 = 8` N s/m, `gamma = 1.5`; no
# source gives them), so the numbers are those of this parameter set.
#
# Run as a script: `python notebooks/04_damped_gaits.py` (`QUICK=1`: 12 x 12
# vector field instead of 30 x 30; figures go to `$NOTEBOOK_OUT`, default a
# temporary folder).

# %%
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from edubot_opt_problems.edubot import EDUBOT, edubot_gait, edubot_model
from matplotlib.figure import Figure

from edubot_opt.paper.figures import plot_perturbations
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.paper.analysis import PAPER_KICK_AT, PAPER_KICKS, perturbation_experiment
from edubot_opt.viz.branch import save_figure
from edubot_opt.io.report import confirm_by_simulation
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions
from edubot_opt.orbit.transcription import TranscriptionOptions
from edubot_opt.study.vectorfield import FixedPointMark, plot_vector_field, vector_field

QUICK = os.environ.get("QUICK", "") not in ("", "0")
OUT = Path(os.environ.get("NOTEBOOK_OUT") or tempfile.mkdtemp(prefix="edubot_nb04_"))
OUT.mkdir(parents=True, exist_ok=True)
WALL0 = time.perf_counter()
np.set_printoptions(precision=8, linewidth=100)


def show(fig, stem):
    """Save ``fig`` as PNG under ``OUT`` (and display it inside Jupyter)."""
    path = save_figure(fig, OUT / f"04_{stem}", formats=("png",), dpi=110)[0]
    print(f"figure written: {path}")
    if "ipykernel" in sys.modules:
        from IPython.display import Image, display

        display(Image(filename=str(path)))


def fmt(z):
    z = complex(z)
    return f"{z.real:.4f}" if abs(z.imag) < 1e-12 else f"{z.real:.4f}{z.imag:+.4f}i"


print(f"quick mode: {QUICK}; figures in {OUT}")

# %% [markdown]
# ## The damped model

# %%
damped = edubot_model("damped")
params = EDUBOT.resolve()
print(damped)
for name in ("B1", "B2", "gamma"):
    print(f"  {name:6s} = {params[name]:<6g} {EDUBOT.source(name)}")
print("modes of assignment A:", ", ".join(m for m in damped.modes if m.startswith("A")))

# %% [markdown]
# ## The dominant gait
#
# Solved from its seed with the event word `TD1 TD2 MC2 MC1 LO1 LO2 TD2`; the
# stability report adds the parameter sources, checks (residual,
# discretisation error, admissibility: no unscheduled event fires inside a
# segment) and a forward simulation confirming the leading multiplier.

# %%
t0 = time.perf_counter()
dom = edubot_gait(damped, params, "dominant")
fl_d = dom.floquet()
print(f"dominant: {dom.message} ({time.perf_counter() - t0:.1f} s)")
print("  touchdown (hd, th, thd) =", dom.q0)
print("  events:", " ".join(dom.sequence), f"; half-stride {dom.period:.6f} s")
print("  half-stride multipliers:", ", ".join(fmt(m) for m in fl_d.multipliers),
      f"-> spectral radius {fl_d.spectral_radius:.4f},", "stable" if fl_d.stable else "UNSTABLE")
conf_d = confirm_by_simulation(dom)
print("  simulation:", conf_d.message)
(OUT / "04_dominant_report.md").write_text(dom.report())
assert dom.success and fl_d.stable

# %% [markdown]
# Energy bookkeeping over one half-stride: the dampers take energy out during
# every stance, the stiffness jump at maximum compression puts it back (a
# jump of `(gamma - 1) k x^2 / 2` in the stored spring energy); on the gait
# the two balance exactly.

# %%
run = dom.simulate(1, options=SimOptions(rtol=1e-11, atol=1e-13, max_step=5e-4))
E = run.outputs["E"]
jumps = []
for e in run.events:
    if e.name.startswith("MC"):
        i = int(np.searchsorted(run.t, e.time))
        jumps.append((e.name, float(E[i + 1] - E[i])))
print(f"E at the touchdowns: {E[0]:.10f} -> {E[-1]:.10f} J (difference {E[-1] - E[0]:.1e})")
print("energy added at maximum compression:", ", ".join(f"{n} {j * 1e3:.2f} mJ" for n, j in jumps),
      f"(total {sum(j for _, j in jumps) * 1e3:.2f} mJ, dissipated by the dampers as much)")
fig = dom.plot()
show(fig, "dominant_gait")

# %% [markdown]
# ## The suppressed gait
#
# It lands first on the stiff leg. For this parameter set no suppressed gait
# with one stance per leg was found (the searches are summarised in
# `edubot_gait`'s notes); the one found has the stiff leg land, lift off and
# land again during the soft leg's stance.

# %%
t0 = time.perf_counter()
sup = edubot_gait(damped, params, "suppressed")
fl_s = sup.floquet()
print(f"suppressed: {sup.message} ({time.perf_counter() - t0:.1f} s)")
print("  touchdown (hd, th, thd) =", sup.q0)
print("  events:", " ".join(sup.sequence), f"; half-stride {sup.period:.6f} s")
print("  half-stride multipliers:", ", ".join(fmt(m) for m in fl_s.multipliers),
      f"-> spectral radius {fl_s.spectral_radius:.4f},", "stable" if fl_s.stable else "UNSTABLE")
conf_s = confirm_by_simulation(sup)
print("  simulation:", conf_s.message)
(OUT / "04_suppressed_report.md").write_text(sup.report())
print(f"reports written: {OUT / '04_dominant_report.md'}, {OUT / '04_suppressed_report.md'}")
print("paper: a second fixed point landing first on the stiff leg exists -> found;",
      "it is", "stable" if fl_s.stable else "UNSTABLE here (so simulations never settle on it)")

# %% [markdown]
# ## The vector field of Fig. 5
#
# The damped map does not conserve energy, so `hd` is no longer fixed by
# `(th, thd)`: Fig. 5 shows the slice `hd = -0.59` m/s at touchdown (arrows at
# 1/10 of their length). Neither gait lies exactly on this slice (the legend
# gives their `hd`); the slice through the dominant gait's own `hd` shows the
# arrows shrinking onto it.

# %%
n = 12 if QUICK else 30
marks = [FixedPointMark(dom.q0, fl_d.spectral_radius, "dominant gait"),
         FixedPointMark(sup.q0, fl_s.spectral_radius, "suppressed gait")]
fig = Figure(figsize=(13.0, 5.4), layout="constrained")
axs = fig.subplots(1, 2)
for ax, hd in zip(axs, (-0.59, float(dom.q0[0])), strict=True):
    t0 = time.perf_counter()
    vf = vector_field(damped, params, slice_value=hd, n=n, y_range=(-0.3, 0.3),
                      x_range=(-3.0, 3.0))
    print(f"slice hd = {hd:.4f}: {n} x {n} mesh, {int(vf.ok.sum())} returns, "
          f"{int(vf.rolled_over.sum())} roll-overs, {int(vf.no_return.sum())} without a return "
          f"({time.perf_counter() - t0:.1f} s)")
    plot_vector_field(vf, fixed_points=marks, ax=ax,
                      title=f"Fig. 5: damped vector field, hd = {hd:.4g} m/s")
show(fig, "fig5_vector_field_damped")

# %% [markdown]
# ## Perturbations (Fig. 6)
#
# 60 touchdowns; at touchdowns 20 and 40 an instantaneous kick changes the
# velocities (physical frame): first `hd += 0.2` m/s, `thd -= 2` rad/s, then
# `hd -= 0.4` m/s, `thd -= 4` rad/s. Each stretch between kicks is classified
# by the fixed point its last five touchdowns are within 0.1 of.
#
# At `k1 = 1500` N/m the simulation does not settle onto a period-one gait (the
# dominant branch ends near `k1 = 1214`, notebook 05), but onto landings that
# alternate between the soft and the stiff spring: a period-two orbit, which we
# solve as a BVP over two half-strides closed periodically (no mirror
# shortcut).

# %%
P15 = {**params, "k1": 1500.0}
rm15 = ReturnMap(damped, P15, options=SimOptions(t_max=5.0))
q = rm15.iterate(dom.q0, 40)[-1]
r2 = ReturnMap(damped, P15, mirrored=False, options=SimOptions(t_max=5.0)).evaluate(q, 2)
t0 = time.perf_counter()
pd2 = solve_gait(damped, P15, q, sequence=r2.events,
                 transcription=TranscriptionOptions(closing="periodic"))
fl2 = pd2.floquet()
print(f"k1 = 1500: period-two orbit {pd2.message} ({time.perf_counter() - t0:.1f} s)")
print("  events:", " ".join(pd2.sequence))
print(f"  touchdowns (mirrored chart): {pd2.q0} and {rm15(pd2.q0)}; stride {pd2.period:.6f} s")
print("  stride multipliers:", ", ".join(fmt(m) for m in fl2.multipliers),
      "stable" if fl2.stable else "UNSTABLE")
springs = [e.info["spring"] for e in pd2.simulate(2).section_events[:2]]
print("  first landing of each half-stride on spring:", ", ".join(springs))

# %%
t0 = time.perf_counter()
runs = {
    1000.0: perturbation_experiment(damped, params, dom.q0,
                                    {"dominant": dom.q0, "suppressed": sup.q0}),
    1500.0: perturbation_experiment(damped, P15, dom.q0, {}),
}
print(f"perturbation runs: {time.perf_counter() - t0:.1f} s; kicks {PAPER_KICKS} at touchdowns "
      f"{PAPER_KICK_AT}")
for k1, run in runs.items():
    print(f"k1 = {k1:g}: run {run.status} {('(' + run.message + ')') if run.message else ''}")
    for j, seg in enumerate(run.segments):
        where = "before the kicks" if j == 0 else f"after kick {j}"
        per = f", period {seg.period}" if seg.period else ""
        print(f"   {where:16s}: {seg.label}{per} - {seg.reason}")
    print("   spring landing first, touchdowns 15..30:", " ".join(run.touchdown_springs[14:30]))
show(plot_perturbations(runs), "fig6_perturbations")

# %% [markdown]
# What this reproduces of section 4 (with the assumed dampers and `gamma`):
#
# * the dominant gait exists and is stable, and the first kick at `k1 = 1000`
#   is rejected (back onto the dominant gait);
# * the second, larger kick (`thd -= 4` rad/s) is not rejected here: the robot
#   stops flying and comes to rest standing (the static equilibrium of eq. 27
#   attracts too);
# * a gait landing first on the stiff leg exists, but it is unstable, so no
#   kick can switch the robot onto it; at `k1 = 1500` the robot lands
#   alternately on the soft and the stiff spring, a stable period-two orbit,
#   which is what a plot of touchdown states would show as "switching between
#   the gaits".

# %%
print(f"notebook 04 done: {time.perf_counter() - WALL0:.1f} s wall after the imports, "
      f"{time.process_time():.1f} s CPU in all (quick = {QUICK})")
