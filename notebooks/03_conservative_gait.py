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
# # 3. The conservative period-one gait (paper, section 3.3)
#
# A period-one gait of the alternating tripod is a *half-stride*: from a
# touchdown `z_k` on the section `l0 = h - w sin|th|` to the next touchdown
# `S z_k`, `S = diag(1, 1, -1, -1)` (eq. 23), i.e. a fixed point of the
# mirrored return map `z -> S P(z)` on the chart `(hd, th, thd)`. The paper
# found it by shrinking vector-field plots (to about 1 %) and judged it
# unstable from the plots. Here:
#
# 1. the gait with the regime sequence F -> L -> S -> R -> F at the energy
#    `E0 = M g l0 + M 0.59^2 / 2`, solved as a boundary-value problem (BVP) to
#    solver precision;
# 2. its Floquet multipliers: two trivial ones equal to 1 (time shift and
#    energy) and two non-trivial ones whose product is 1 (the map is area
#    preserving on the energy level): one is outside the unit circle, so the
#    gait is **unstable**, as the paper says;
# 3. independent checks: finite differences of the simulated map, and a
#    simulated perturbation growing by the predicted factor;
# 4. the other conservative gaits at `E0` and the family in the energy;
# 5. the vector field of Fig. 4, and the paper's zooming search.
#
# Run as a script: `python notebooks/03_conservative_gait.py` (`QUICK=1`: a
# 12 x 12 vector field instead of 30 x 30, shorter energy branch; figures go to
# `$NOTEBOOK_OUT`, default a temporary folder).

# %%
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from edubot_opt_problems.edubot import EDUBOT, default_energy, edubot_gait, edubot_model, hd_at_energy
from matplotlib.figure import Figure

from edubot_opt.sim.batch import BatchReturnMap
from edubot_opt.continuation.engine import ContinuationOptions, continue_gait
from edubot_opt.viz.branch import save_figure
from edubot_opt.io.report import confirm_by_simulation
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions
from edubot_opt.study.vectorfield import FixedPointMark, plot_vector_field, vector_field

QUICK = os.environ.get("QUICK", "") not in ("", "0")
OUT = Path(os.environ.get("NOTEBOOK_OUT") or tempfile.mkdtemp(prefix="edubot_nb03_"))
OUT.mkdir(parents=True, exist_ok=True)
WALL0 = time.perf_counter()
np.set_printoptions(precision=8, linewidth=100)


def show(fig, stem):
    """Save ``fig`` as PNG under ``OUT`` (and display it inside Jupyter)."""
    path = save_figure(fig, OUT / f"03_{stem}", formats=("png",), dpi=110)[0]
    print(f"figure written: {path}")
    if "ipykernel" in sys.modules:
        from IPython.display import Image, display

        display(Image(filename=str(path)))


def fmt(z):
    z = complex(z)
    return f"{z.real:.6f}" if abs(z.imag) < 1e-12 else f"{z.real:.5f}{z.imag:+.5f}i"


print(f"quick mode: {QUICK}; figures in {OUT}")

# %% [markdown]
# ## The gait as a boundary-value problem
#
# `edubot_gait(system, params, "dominant")` poses the BVP over the event word
# `TD1 TD2 LO1 LO2 TD2` (multiple shooting, one free duration per segment, the
# mirror closing `S z_end = z0`) at the energy `E0`. Conservative gaits come in
# families indexed by the energy, so the BVP fixes `E(z0) = E0` and carries an
# unfolding parameter that must come out 0 at a genuine periodic orbit.

# %%
cons = edubot_model("conservative")
params = EDUBOT.resolve()
E0 = default_energy(params)
t0 = time.perf_counter()
sol = edubot_gait(cons, params, "dominant")
print(f"{sol.message}; {time.perf_counter() - t0:.1f} s")
print(f"E0 = {E0:.10g} J; energy of the orbit {sol.energy:.10g} J; unfolding {sol.unfolding:.1e}")
print("touchdown (h, hd, th, thd) =", sol.z0)
print("chart (hd, th, thd)        =", sol.q0)
print(f"half-stride period {sol.period:.10f} s, residual {sol.residual:.1e}, "
      f"error estimate {sol.error_estimate:.1e}")
REGIME = {("air", "air"): "F", ("stance", "air"): "L", ("air", "stance"): "R",
          ("stance", "stance"): "S"}
regimes = [REGIME[cons.modes[m].info["phases"]] for m in sol.modes]
print("events :", " ".join(sol.sequence))
print("regimes:", " -> ".join(["F", *regimes]))
print("segment durations [ms]:", np.round(1e3 * sol.durations, 3))
assert sol.success and regimes == ["L", "S", "R", "F"]

# %% [markdown]
# The regime sequence is the paper's F -> L -> S -> R -> F: the soft leg (leg
# 1, spring `k1`) lands first, then the stiff one; the soft leg lifts off
# first; the flight swaps the springs.
#
# ## Multipliers

# %%
fl = sol.floquet()
prod = complex(np.prod(fl.multipliers))
print("non-trivial half-stride multipliers:", ", ".join(fmt(m) for m in fl.multipliers))
print("trivial (removed):", ", ".join(f"{n} {fmt(v)}" for n, v in fl.trivial))
print(f"product of the non-trivial multipliers: {fmt(prod)} (area preserving: 1)")
print("full-stride multipliers (squares):", ", ".join(fmt(m) for m in fl.full_stride))
print(f"spectral radius {fl.spectral_radius:.6f}: {'stable' if fl.stable else 'UNSTABLE'}")
assert abs(prod - 1) < 1e-8 and not fl.stable
print("paper (section 3.3.2): the conservative period-one gait is unstable -> "
      + ("reproduced" if not fl.stable else "NOT reproduced"))

# %% [markdown]
# Both non-trivial multipliers are negative: a perturbation flips sign every
# half-stride, and the one along the leading eigenvector grows by `1.337` per
# half-stride (`1.787` per stride).
#
# **Independent check 1: finite differences.** The Jacobian of the simulated
# mirrored map at the fixed point, by central differences of the adaptive
# event-driven simulator (no saltation matrices). On the 3-dimensional chart
# it has the energy multiplier 1 as well.

# %%
rm = ReturnMap(cons, params, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=5.0))
r = rm.evaluate(sol.q0)
print(f"|S P(q0) - q0| with the simulator: {np.max(np.abs(r.q - sol.q0)):.1e}; events "
      f"{' '.join(r.events)}")
ev_fd = np.linalg.eigvals(rm.jacobian_fd(sol.q0, step=1e-6))
ev_fd = ev_fd[np.argsort(-np.abs(ev_fd))]
print("eigenvalues of the finite-difference Jacobian:", ", ".join(fmt(v) for v in ev_fd))
ev_fl = np.linalg.eigvals(fl.jacobian)
print("eigenvalues of the Floquet (saltation) Jacobian:",
      ", ".join(fmt(v) for v in ev_fl[np.argsort(-np.abs(ev_fl))]))

# %% [markdown]
# **Independent check 2: forward simulation.** Start `1e-4` off the fixed point
# along the leading eigenvector and iterate the simulated map: the distance
# grows by the leading multiplier's modulus per half-stride until it leaves the
# linear range.

# %%
conf = confirm_by_simulation(sol)
print(conf.message)
print("distances:", " ".join(f"{d:.2e}" for d in conf.distances[:10]), "...")

# %% [markdown]
# The stability report bundles all of this (parameters and their sources, the
# touchdown, events, multipliers, checks and the simulation); it is written to
# the output folder.

# %%
report = sol.report()
path = OUT / "03_conservative_gait_report.md"
path.write_text(report)
print(f"report written: {path} ({len(report.splitlines())} lines)")
print("\n".join(line for line in report.splitlines()[:12] if line.strip()))

# %% [markdown]
# ## The other conservative gaits at E0
#
# The suppressed gait lands first on the stiff leg (`TD2 TD1 LO1 LO2 TD1`); the
# time reversal of the dominant gait also lands first on the stiff leg
# (`TD2 TD1 LO2 LO1 TD1`) and has the same multipliers. All are unstable with
# products 1.

# %%
others = {"suppressed": edubot_gait(cons, params, "suppressed"),
          "time reversal": edubot_gait(cons, params, "suppressed",
                                       sequence="TD2 TD1 LO2 LO1 TD1")}
gaits = {"dominant": sol, **others}
for name, s in gaits.items():
    f = s.floquet()
    print(f"{name:14s} {' '.join(s.sequence):22s} q0 = {s.q0}, multipliers "
          f"{', '.join(fmt(m) for m in f.multipliers)}, product {fmt(np.prod(f.multipliers))}, "
          f"period {s.period:.6f} s")

# %% [markdown]
# ## The family in the energy
#
# Continuing the dominant gait in the energy (`param="energy"`: the fixed-energy
# BVP with the energy as the continuation parameter). The product of the
# multipliers stays 1 along the family; the leading one says how unstable the
# gait is at each energy.

# %%
t0 = time.perf_counter()
E_to = E0 + (0.2 if QUICK else 0.6)
fam = continue_gait(sol, "energy", to=E_to, options=ContinuationOptions(ds=0.05, ds_max=0.2))
E = fam.values
lead = np.array([np.max(np.abs(p.multipliers)) for p in fam.points])
prods = np.array([abs(np.prod(p.multipliers)) for p in fam.points])
print(f"{fam.status}: {len(E)} points from E = {E[0]:.4f} to {E[-1]:.4f} J in "
      f"{time.perf_counter() - t0:.1f} s ({fam.message})")
print(f"largest |product - 1| along the family: {np.max(np.abs(prods - 1)):.1e}; leading "
      f"|multiplier| from {lead[0]:.4f} to {lead[-1]:.4f}; all unstable: "
      f"{not any(p.stable for p in fam.points)}")
for sp in fam.special_points:
    print(f"  special point: {sp.type} at E = {sp.param:.6f} J")

# %% [markdown]
# ## The vector field of Fig. 4
#
# A mesh of touchdowns in `(thd, th)` at the energy `E0` (`hd < 0` from the
# energy; `h` from the section), each mapped by the mirrored return map; arrows
# from each start toward its image at 1/20 of their length, coloured by the
# image's `hd`, as in the paper (30 x 30 mesh; 12 x 12 in quick mode). The BVP
# gaits are marked (hollow: unstable).

# %%
n = 12 if QUICK else 30
bm = BatchReturnMap(cons, params, mirrored=True)
t0 = time.perf_counter()
vf = vector_field(cons, params, energy=E0, n=n, y_range=(-0.25, 0.25), x_range=(-3.0, 3.0),
                  batch=bm, from_energy=hd_at_energy)
print(f"{n} x {n} mesh: {int(vf.ok.sum())} returns, {int(vf.rolled_over.sum())} roll-overs, "
      f"{int(vf.no_return.sum())} without a return, "
      f"{int((~np.isfinite(vf.Z)).sum())} below the energy level; "
      f"{time.perf_counter() - t0:.1f} s")
marks = [FixedPointMark(s.q0, s.floquet().spectral_radius, f"{name} gait")
         for name, s in gaits.items()]
fig = plot_vector_field(vf, fixed_points=marks,
                        title=f"Fig. 4: conservative vector field, E0 = {E0:.4g} J")
show(fig, "fig4_vector_field_conservative")

# %% [markdown]
# ## The paper's search: shrink the field around the smallest arrow
#
# "We iteratively produce a vector field plot over a given range, choose the
# smallest vector in the plot, and shrink the field range around that point.
# After ten iterations, we typically achieve estimates good to about 1 %." We
# start on a window around the gait's quadrant and halve it ten times around
# the shortest arrow (7 x 7 meshes), then compare with the BVP fixed point.

# %%
c_th, c_thd, half_th, half_thd = 0.1, -1.5, 0.1, 1.0
path = []
for _ in range(10):
    z = vector_field(cons, params, energy=E0, n=7, batch=bm, from_energy=hd_at_energy,
                     y_range=(c_th - half_th, c_th + half_th),
                     x_range=(c_thd - half_thd, c_thd + half_thd))
    length = np.where(z.ok, z.length, np.inf)
    i, j = np.unravel_index(np.argmin(length), length.shape)
    c_th, c_thd = z.Y[i, j], z.X[i, j]
    path.append((c_th, c_thd, length[i, j]))
    half_th, half_thd = half_th / 2, half_thd / 2
rel = np.abs(np.array([c_th, c_thd]) / sol.q0[1:] - 1)
print(f"after 10 shrinks: (th, thd) = ({c_th:.5f}, {c_thd:.5f}), shortest arrow "
      f"{path[-1][2]:.2e}; BVP ({sol.q0[1]:.5f}, {sol.q0[2]:.5f}); relative error "
      f"{100 * rel[0]:.2f} % (th), {100 * rel[1]:.2f} % (thd)")

fig = Figure(figsize=(9.0, 3.4), layout="constrained")
a, b = fig.subplots(1, 2)
a.plot([p[1] for p in path], [p[0] for p in path], "o-", ms=3, label="shortest arrow per zoom")
a.plot(sol.q0[2], sol.q0[1], "r*", ms=12, label="BVP fixed point")
a.set_xlabel("touchdown thd [rad/s]")
a.set_ylabel("touchdown th [rad]")
a.legend(fontsize=7)
a.grid(True, alpha=0.3)
b.semilogy(range(1, 11), [p[2] for p in path], "o-", ms=3, label="shortest arrow")
b.semilogy(range(1, 11), [np.max(np.abs(np.array(p[:2]) - sol.q0[1:])) for p in path], "s-",
           ms=3, label="distance to the BVP gait")
b.set_xlabel("zoom")
b.legend(fontsize=7)
b.grid(True, alpha=0.3)
b.set_title("The paper's search converges, but only to the mesh spacing", fontsize=9)
show(fig, "zoom_search")

# %% [markdown]
# The zooming search does find the gait (to about the final mesh spacing), but
# it cannot say more about stability than "the arrows grow away from it"; the
# BVP gives the gait to 1e-12 and its multipliers exactly, and the scaled
# arrows of Fig. 4 that "give the impression that the flow field has stable
# equilibria" (section 3.3.2) are settled by the multipliers: unstable.

# %%
print(f"notebook 03 done: {time.perf_counter() - WALL0:.1f} s wall after the imports, "
      f"{time.process_time():.1f} s CPU in all (quick = {QUICK})")
