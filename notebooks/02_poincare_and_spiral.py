# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 2. Poincaré maps with closed forms: the spiral of Appendix A and a rimless wheel
#
# Before the EduBot model, the toolkit is checked where the answer is known in
# closed form.
#
# * **Appendix A** of the paper: the linear spiral `xdot = (sigma I + omega J) x`
#   with the section `theta = 0` (the half-line `x1 = 0, x2 > 0`) has the return
#   map `rho -> exp(2 pi sigma / omega) rho` (eq. 35), reached after the period
#   `2 pi / omega`, and `P^n(rho) = exp(2 pi sigma n / omega) rho` (eq. 36).
# * A **rimless wheel** rolling down a slope (not in the paper, a standard
#   hybrid gait with an impact): its period-one gait and multiplier are known
#   in closed form, so the whole chain *guess -> boundary-value problem (BVP)
#   -> Floquet multiplier -> continuation* can be checked against them.
#
# Run as a script: `python notebooks/02_poincare_and_spiral.py` (`QUICK=1`:
# shorter branches; figures go to `$NOTEBOOK_OUT`, default a temporary folder).

# %%
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from edubot_opt_problems.rimless_wheel import (
    RIMLESS_WHEEL,
    fixed_point_post,
    fixed_point_pre,
    rimless_multiplier,
    rimless_wheel_model,
)
from edubot_opt_problems.spiral import MODE, spiral_model, spiral_multiplier
from matplotlib.figure import Figure
from scipy.optimize import brentq

from edubot_opt import EdubotOptError, SimOptions, simulate
from edubot_opt.sim.batch import BatchReturnMap
from edubot_opt.continuation.engine import continue_gait
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.viz.branch import save_figure
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.orbit.transcription import TranscriptionOptions

QUICK = os.environ.get("QUICK", "") not in ("", "0")
OUT = Path(os.environ.get("NOTEBOOK_OUT") or tempfile.mkdtemp(prefix="edubot_nb02_"))
OUT.mkdir(parents=True, exist_ok=True)
WALL0 = time.perf_counter()
np.set_printoptions(precision=6, linewidth=100)


def show(fig, stem):
    """Save ``fig`` as PNG under ``OUT`` (and display it inside Jupyter)."""
    path = save_figure(fig, OUT / f"02_{stem}", formats=("png",), dpi=110)[0]
    print(f"figure written: {path}")
    if "ipykernel" in sys.modules:
        from IPython.display import Image, display

        display(Image(filename=str(path)))


print(f"quick mode: {QUICK}; figures in {OUT}")

# %% [markdown]
# ## The spiral as a hybrid system
#
# `spiral_model()` has one mode and one self-transition `theta0`: the upward
# zero crossing of `x1`, which happens exactly on the half-line `x2 > 0`
# (there `x1' = omega x2 > 0`; the downward crossings lie on `x2 < 0`). The
# chart is `rho = x2`.

# %%
spiral = spiral_model()
print(spiral)
OPTS = SimOptions(rtol=1e-12, atol=1e-14, t_max=100.0)
CASES = [(-0.3, 1.0), (-0.05, 3.0), (0.0, 2.0), (0.2, 1.5), (0.05, 7.0)]
print(" sigma  omega   exp(2 pi s/w)   P(1)/rho - closed   return time - 2 pi/w   events")
for sigma, omega in CASES:
    rm = ReturnMap(spiral, {"sigma": sigma, "omega": omega}, options=OPTS)
    lam = spiral_multiplier(sigma, omega)
    r = rm.evaluate([1.0])
    print(f"{sigma:6.2f} {omega:6.2f}   {lam:13.10f}   {r.q[0] - lam:+.2e}            "
          f"{r.time - 2 * math.pi / omega:+.2e}             {' '.join(r.events)}")
    assert abs(r.q[0] / lam - 1) < 1e-10 and abs(r.time * omega / (2 * math.pi) - 1) < 1e-10

# %% [markdown]
# The map is linear, so its derivative (a central finite difference of the
# simulated map) is the multiplier itself, and `n` returns multiply by its
# `n`-th power (eq. 36).

# %%
sigma, omega = -0.05, 3.0
rm = ReturnMap(spiral, {"sigma": sigma, "omega": omega}, options=OPTS)
lam = spiral_multiplier(sigma, omega)
print(f"dP/drho at rho = 0.7 (finite differences): {rm.jacobian_fd([0.7])[0, 0]:.10f}, "
      f"exp(2 pi sigma/omega) = {lam:.10f}")
n = 10
rho_n = rm.iterate([1.0], n)[:, 0]
err = np.max(np.abs(rho_n / (lam ** np.arange(n + 1)) - 1))
print(f"P^k(1) for k = 0..{n} against exp(2 pi sigma k / omega): largest relative error {err:.1e}")
r3 = rm.evaluate([0.7], crossings=3)
print(f"three crossings at once: {r3.q[0]:.12f} vs {0.7 * lam**3:.12f}")

# %% [markdown]
# ## The first crossing from anywhere (eq. 30-34)
#
# From a state `x0 = (x1, x2)` off the section, the flow (eq. 30) first meets
# `theta = 0` at the time `tau_0` with `sin(omega tau_0) = -x1 / |x0|`,
# `cos(omega tau_0) = x2 / |x0|` (eq. 33), i.e. `omega tau_0 = atan2(-x1, x2)`
# taken in `(0, 2 pi]`, where `rho = exp(sigma tau_0) |x0|` (eq. 34).

# %%
sigma, omega = 0.1, 2.0
pars = {"sigma": sigma, "omega": omega}
rng = np.random.default_rng(1)
worst_t = worst_r = worst_x = 0.0
for x0 in rng.normal(size=(6, 2)):
    sim = simulate(spiral, x0, MODE, pars, section_crossings=1, options=OPTS)
    ev = sim.section_events[0]
    tau0 = (math.atan2(-x0[0], x0[1]) % (2 * math.pi)) / omega
    tau0 = tau0 or 2 * math.pi / omega
    rho = math.exp(sigma * tau0) * math.hypot(*x0)
    worst_t = max(worst_t, abs(ev.time - tau0))
    worst_r = max(worst_r, abs(ev.state_before[1] / rho - 1))
    # the closed-form solution (eq. 30) along the whole simulated arc
    c, s = np.cos(omega * sim.t), np.sin(omega * sim.t)
    x_cf = np.exp(sigma * sim.t)[:, None] * np.column_stack(
        [x0[0] * c + x0[1] * s, -x0[0] * s + x0[1] * c])
    worst_x = max(worst_x, float(np.max(np.abs(sim.x - x_cf) / np.exp(sigma * sim.t)[:, None])))
print(f"6 random starts: |tau_0 - eq. 33| <= {worst_t:.1e} s, |rho / eq. 34 - 1| <= "
      f"{worst_r:.1e}, |x(t) - eq. 30| <= {worst_x:.1e} (scaled by exp(sigma t))")

# %% [markdown]
# `omega = 0` is the degenerate case of the appendix (the state moves on a ray
# and never returns): the model's parameter range excludes it, with a message
# naming the valid range.

# %%
try:
    ReturnMap(spiral, {"sigma": 0.1, "omega": 0.0})
except EdubotOptError as exc:
    print(f"{type(exc).__name__}: {exc}")

# %% [markdown]
# ## The batched map
#
# The vector-field figures of the paper (Figs. 4 and 5, notebooks 03 and 04)
# need many returns at once. `BatchReturnMap` evaluates the map for a whole
# array of section states in one CasADi call (fixed-step order-8 Runge-Kutta,
# events located by Newton's method within a step). On the spiral it agrees
# with eq. 35 too.

# %%
sigma, omega = -0.1, 1.0
bm = BatchReturnMap(spiral, {"sigma": sigma, "omega": omega}, h=0.05, t_max=8.0)
rhos = np.linspace(0.2, 3.0, 8)
br = bm.evaluate(rhos[:, None])
lam = spiral_multiplier(sigma, omega)
print(f"batched map at {len(rhos)} states: |P(rho) / (lam rho) - 1| <= "
      f"{np.max(np.abs(br.q[:, 0] / (lam * rhos) - 1)):.1e}, all returned: {bool(br.ok.all())}")

# %% [markdown]
# Figure: the three behaviours of the appendix (`sigma < 0`, `= 0`, `> 0`) with
# the section and its crossings, and `log rho_k` against `k` (slope
# `2 pi sigma / omega`).

# %%
fig = Figure(figsize=(10.0, 3.6), layout="constrained")
axs = fig.subplots(1, 3)
for ax, (sigma, color) in zip(axs[:2], ((-0.08, "tab:blue"), (0.05, "tab:red")), strict=True):
    sim = simulate(spiral, [0.0, 1.0], MODE, {"sigma": sigma, "omega": 1.0},
                   section_crossings=4, options=SimOptions(t_max=40.0, max_step=0.05))
    # the paper draws x2 along the horizontal and x1 along the vertical axis
    ax.plot(sim.state("x2"), sim.state("x1"), color=color, lw=1)
    ax.plot(sim.section_states[:, 1], sim.section_states[:, 0], "ko", ms=4)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.plot([0, 3], [0, 0], color="k", lw=2, label="section theta = 0")
    ax.set_aspect("equal")
    ax.set_xlabel("x2")
    ax.set_ylabel("x1")
    ax.set_title(f"sigma = {sigma:g}, omega = 1", fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
ax = axs[2]
for sigma, omega in CASES:
    rm = ReturnMap(spiral, {"sigma": sigma, "omega": omega}, options=OPTS)
    rho = rm.iterate([1.0], 6)[:, 0]
    k = np.arange(len(rho))
    line = ax.plot(k, np.log(rho), "o", ms=4, label=f"sigma={sigma:g}, omega={omega:g}")[0]
    ax.plot(k, 2 * math.pi * sigma / omega * k, "-", color=line.get_color(), lw=0.8)
ax.set_xlabel("return k")
ax.set_ylabel("log rho_k")
ax.set_title("dots: simulated map; lines: eq. 36", fontsize=9)
ax.legend(fontsize=6)
ax.grid(True, alpha=0.3)
show(fig, "appendixA_spiral")

# %% [markdown]
# ## Rimless wheel: the closed form through the BVP
#
# Spokes of length `l` at half-angle `alpha` roll down a slope `gamma`. Between
# collisions the stance spoke is an inverted pendulum; at a collision the rate
# drops by `cos(2 alpha)`. Energy conservation over a stance gives the
# pre-collision rate of the period-one gait and its multiplier `cos^2(2 alpha)`
# (the chart is the rate just before the collision).

# %%
wheel = rimless_wheel_model()
RW = RIMLESS_WHEEL.resolve()
q_star, mult = fixed_point_pre(RW), rimless_multiplier(RW)
print(wheel)
print(f"preset: {RW}")
print(f"closed form: pre-collision rate {q_star:.12f} rad/s (post {fixed_point_post(RW):.6f}), "
      f"multiplier cos^2(2 alpha) = {mult:.12f}")
rmw = ReturnMap(wheel, RW, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=20.0))
q_sim = brentq(lambda q: rmw([q])[0] - q, 0.9 * q_star, 1.1 * q_star, xtol=1e-15)
print(f"simulated map: fixed point {q_sim:.12f} (error {q_sim - q_star:+.1e}), "
      f"slope {rmw.jacobian_fd([q_star], 1e-4)[0, 0]:.8f}")

# %% [markdown]
# The BVP: one segment (stance, ended by the collision), closed periodically
# (the wheel has no mirror symmetry), solved by IPOPT from a guess 2 % off. The
# multiplier comes from the saltation matrix of the impact and the
# sensitivities of the shooting flow, not from finite differences.

# %%
t0 = time.perf_counter()
sol = solve_gait(wheel, RW, [1.02 * q_star], transcription=TranscriptionOptions(closing="periodic"))
fl = sol.floquet()
print(f"{sol.message} in {time.perf_counter() - t0:.2f} s ({sol.iterations} IPOPT iterations)")
print(f"sequence {' '.join(sol.sequence)}, period {sol.period:.10f} s, residual {sol.residual:.1e}")
print(f"BVP fixed point {sol.q0[0]:.12f}: error {sol.q0[0] - q_star:+.1e}")
print(f"Floquet multiplier {fl.multipliers[0].real:.12f}: error "
      f"{fl.multipliers[0].real - mult:+.1e} (trivial, removed: {fl.trivial})")
assert sol.success and abs(sol.q0[0] - q_star) < 1e-9 and abs(fl.multipliers[0] - mult) < 1e-9

# %% [markdown]
# ## Continuation: every branch point against the closed form
#
# Continuing the gait in the slope `gamma` (the multiplier stays
# `cos^2(2 alpha) = 0.5`) and in the spoke angle `alpha` (the multiplier
# follows `cos^2(2 alpha)`). Each branch point is a converged, admissible BVP
# solution.

# %%
fig = Figure(figsize=(10.0, 3.8), layout="constrained")
axs = fig.subplots(2, 2, sharex="col")
targets = {"gamma": 0.2 if QUICK else 0.3, "alpha": 0.3}
for col, (param, to) in enumerate(targets.items()):
    t0 = time.perf_counter()
    branch = continue_gait(sol, param, to=to)
    mu = branch.values
    pts = [{**RW, param: v} for v in mu]
    e_q = max(abs(pt.q0[0] - fixed_point_pre(p)) for pt, p in zip(branch.points, pts, strict=True))
    e_m = max(abs(pt.multipliers[0].real - rimless_multiplier(p))
              for pt, p in zip(branch.points, pts, strict=True))
    print(f"{param}: {RW[param]:.4g} -> {mu[-1]:.4g}, {len(mu)} points, {branch.status}, "
          f"{time.perf_counter() - t0:.1f} s; largest error: fixed point {e_q:.1e}, "
          f"multiplier {e_m:.1e}")
    fine = np.linspace(min(mu), max(mu), 200)
    axs[0, col].plot(fine, [fixed_point_pre({**RW, param: v}) for v in fine], "-", color="0.6",
                     label="closed form")
    axs[0, col].plot(mu, [pt.q0[0] for pt in branch.points], "o", ms=3, label="BVP branch")
    axs[1, col].plot(fine, [rimless_multiplier({**RW, param: v}) for v in fine], "-",
                     color="0.6", label="cos^2(2 alpha)")
    axs[1, col].plot(mu, [pt.multipliers[0].real for pt in branch.points], "o", ms=3,
                     label="Floquet")
    m_cf = [rimless_multiplier(p) for p in pts]
    axs[1, col].set_ylim(min(m_cf) - 0.05, max(m_cf) + 0.05)  # not the 1e-13 scatter
    axs[0, col].set_ylabel("pre-collision rate [rad/s]")
    axs[1, col].set_ylabel("multiplier")
    axs[1, col].set_xlabel(f"{param} [rad]")
    for ax in axs[:, col]:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    assert e_q < 1e-9 and e_m < 1e-9
show(fig, "rimless_wheel_branches")

# %%
print(f"notebook 02 done: {time.perf_counter() - WALL0:.1f} s wall after the imports, "
      f"{time.process_time():.1f} s CPU in all (quick = {QUICK})")
