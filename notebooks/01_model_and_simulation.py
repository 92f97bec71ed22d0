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
# # 1. The conservative roll model and its simulation (paper, section 3)
#
# The EduBot roll model of *Leg differentiation in hexapedal running* (Burden
# 2006): a rigid rod of mass `M` and roll inertia `J = M w^2 / 3` on two
# vertical, massless leg springs at lateral offsets `-w` (leg 1) and `+w`
# (leg 2). The state is `z = (h, hd, th, thd)`: height, its rate, roll angle
# (counter-clockwise positive), roll rate. This notebook covers section 3 of
# the paper:
#
# 1. the model as a hybrid system: the regimes F, L, R, S and the alternating
#    tripod (the springs swap sides in every flight);
# 2. the paper's errata and how the toolkit handles them (everything is derived
#    from the Lagrangian, eq. 6-7);
# 3. a simulation from a touchdown, with the energy conservation check;
# 4. the static equilibrium of eq. 8 (and the corrected eq. 9), and the
#    argument of section 3.2 that no stance motion keeps `thd = 0`;
# 5. a trajectory like the model half of Fig. 3.
#
# Run as a script: `python notebooks/01_model_and_simulation.py` (set `QUICK=1`
# for a shorter run; figures go to `$NOTEBOOK_OUT`, default a temporary folder).

# %%
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
from edubot_opt_problems.edubot import (
    EDUBOT,
    default_energy,
    edubot_model,
    hd_at_energy,
    static_equilibrium,
    touchdown_state,
)
from matplotlib.figure import Figure

from edubot_opt import SimOptions, simulate
from edubot_opt.viz.branch import save_figure

QUICK = os.environ.get("QUICK", "") not in ("", "0")
OUT = Path(os.environ.get("NOTEBOOK_OUT") or tempfile.mkdtemp(prefix="edubot_nb01_"))
OUT.mkdir(parents=True, exist_ok=True)
WALL0 = time.perf_counter()
np.set_printoptions(precision=6, linewidth=100)


def show(fig, stem):
    """Save ``fig`` as PNG under ``OUT`` (and display it inside Jupyter)."""
    path = save_figure(fig, OUT / f"01_{stem}", formats=("png",), dpi=110)[0]
    print(f"figure written: {path}")
    if "ipykernel" in sys.modules:
        from IPython.display import Image, display

        display(Image(filename=str(path)))


print(f"quick mode: {QUICK}; figures in {OUT}")

# %% [markdown]
# ## The model as a hybrid system
#
# `edubot_model("conservative")` is the model of section 3 (no dampers, no
# energy addition). Its parameters come from the preset `edubot`: `k1 = 1000`,
# `k2 = 2000` N/m are the paper's; mass, width, leg length are assumed
# (no source gives them), and the preset says so for every value.

# %%
cons = edubot_model("conservative")
params = EDUBOT.resolve()
print(cons)
for name in cons.parameter_names:
    print(f"  {name:6s} = {params[name]:<10.6g} {EDUBOT.source(name)}")

# %% [markdown]
# A mode is the pair of leg phases plus the *spring assignment*: in `A`
# physical leg 1 carries the soft spring `k1` (the middle leg of the tripod),
# in `B` it carries `k2` (front and back legs together). The paper's four
# regimes are the leg phases:

# %%
REGIME = {("air", "air"): "F (flight)", ("stance", "air"): "L (leg 1 only)",
          ("air", "stance"): "R (leg 2 only)", ("stance", "stance"): "S (both legs)"}
for name, mode in cons.modes.items():
    a = mode.info["assignment"]
    springs = "leg 1: k1, leg 2: k2" if a == "A" else "leg 1: k2, leg 2: k1"
    events = ", ".join(f"{t.name} -> {t.target}" for t in cons.transitions_from(name))
    print(f"{name:16s} {REGIME[mode.info['phases']]:15s} [{springs}]  {events}")

# %% [markdown]
# Touchdown and liftoff are per-leg events on the sign of the compression
# `x_i = l0 - (h -+ w sin th)`: `TD_i` when `x_i` crosses 0 upwards, `LO_i`
# downwards. Only the liftoff into flight changes the assignment (`A -> B` or
# `B -> A`): that is the alternating tripod.

# %% [markdown]
# ## Errata: the small-angle regimes (eq. 14-16)
#
# With `sin th = th`, `cos th = 1` each regime is linear, `zdot = A z + b`.
# The paper's eq. 14 has sign errors in row 2 and drops the `1/M`, `1/J`
# factors in `b`; `docs/model.md` gives the form derived from eq. 7. We read `A`
# and `b` off the toolkit's small-angle model (CasADi Jacobian of the right-hand
# side) and compare them with the corrected formula and with the printed one.

# %%
small = edubot_model("conservative", small_angle=True)
p_small = small.param_vector(params)
M, J, w, l0, g, k1, k2 = (params[n] for n in ("M", "J", "w", "l0", "g", "k1", "k2"))


def linear_regime(system, mode, p):
    x = ca.SX.sym("x", system.nx)
    f = system.function("rhs", mode)(x, p)
    A = np.array(ca.Function("A", [x], [ca.jacobian(f, x)])(np.zeros(system.nx)))
    b = np.array(ca.Function("b", [x], [f])(np.zeros(system.nx))).ravel()
    return A, b


def corrected(ka, kb):
    """Corrected eq. 14 with spring ka on leg 1 and kb on leg 2 (H = l0)."""
    A = np.array([[0, 1, 0, 0],
                  [-(ka + kb) / M, 0, w * (ka - kb) / M, 0],
                  [0, 0, 0, 1],
                  [w * (ka - kb) / J, 0, -w**2 * (ka + kb) / J, 0]])
    b = np.array([0, (l0 * (ka + kb) - g * M) / M, 0, -w * l0 * (ka - kb) / J])
    return A, b


def printed(ka, kb):
    """Eq. 14 as printed in the paper (H = l0)."""
    A = np.array([[0, 1, 0, 0],
                  [(ka + kb) / M, 0, -w * (ka - kb) / M, 0],
                  [0, 0, 0, 1],
                  [w * (ka - kb) / J, 0, -w**2 * (ka + kb) / J, 0]])
    b = np.array([0, l0 * (ka + kb) - g * M, 0, w * l0 * (ka - kb)])
    return A, b


for regime, mode, springs in (("S", "A:stance/stance", (k1, k2)),
                              ("L", "A:stance/air", (k1, 0.0)),
                              ("R", "A:air/stance", (0.0, k2))):
    A, b = linear_regime(small, mode, p_small)
    Ac, bc = corrected(*springs)
    Ap, bp = printed(*springs)
    print(f"regime {regime}: |A - corrected| = {np.max(np.abs(A - Ac)):.1e}, "
          f"|b - corrected| = {np.max(np.abs(b - bc)):.1e}; printed eq. 14-16 differ by "
          f"{np.max(np.abs(A - Ap)):.3g} (A) and {np.max(np.abs(b - bp)):.3g} (b)")
    assert np.max(np.abs(A - Ac)) < 1e-9 and np.max(np.abs(b - bc)) < 1e-9
print("A (regime S, toolkit) =\n", linear_regime(small, "A:stance/stance", p_small)[0])

# %% [markdown]
# The other errata, and where the toolkit stands:
#
# * **eq. 9** should read "if `k1 = k2`" (checked below with the static equilibrium);
# * **eq. 13** (flight): the velocity entries are `hd_k - g t` and `thd_k`,
#   not 0 (checked below on a simulated flight);
# * **eq. 19-22**: the threshold functions' velocity side conditions do not fit
#   `x_i` as a compression; the toolkit uses the per-leg events above instead;
# * **eq. 3** (SLIP, not used here): the spring energy is `k (l0 - r)^2 / 2`.

# %% [markdown]
# ## Simulation from a touchdown
#
# A touchdown state lies on the section `l0 = h - w sin|th|` (eq. 24-25): the
# lower leg just reaches the ground. `touchdown_state` lifts `(hd, th, thd)` to
# the full state. We start at the static tilt `th0` of eq. 8, falling at
# `hd = -0.59` m/s (the speed of the paper's Fig. 5 slice), and follow 20
# touchdowns (10 strides).

# %%
th0 = static_equilibrium(params)[2]
x0 = touchdown_state(cons, params, hd=-0.59, th=th0, thd=0.0)
n_td = 12 if QUICK else 20
opts = SimOptions(rtol=1e-10, atol=1e-12, t_max=30.0, max_step=2e-3)
res = simulate(cons, x0, cons.section.pre_mode, params, section_crossings=n_td, options=opts)
print(res.status.value, "-", res.message)
print(f"start touchdown (h, hd, th, thd) = {x0}")
print("first events:", " ".join(e.name for e in res.events[:16]))
print(" k   t [s]    leg spring   (h, hd, th, thd) before touchdown")
for k, e in enumerate(res.section_events[:8]):
    print(f"{k:2d} {e.time:7.4f}   {e.info['leg']}   {e.info['spring']}     {e.state_before}")

# %% [markdown]
# The leg that lands is the lower one, and its spring alternates with the
# assignment: after every flight the springs have swapped sides. So even a
# state that lands on physical leg 1 twice in a row lands on `k1`, then on `k2`.
#
# **Energy conservation.** With `B = 0` and no energy addition the total energy
# `E = M hd^2/2 + J thd^2/2 + M g h + sum k_i x_i^2/2` (output `E`) is
# conserved along the whole hybrid trajectory, flights, stances and events.

# %%
E = res.outputs["E"]
drift = float(np.max(np.abs(E - E[0])))
print(f"E0 = {E[0]:.12g} J (the default energy of docs/model.md: {default_energy(params):.12g} J)")
print(f"largest energy drift over {res.t[-1]:.2f} s and {len(res.events)} events: {drift:.2e} J "
      f"(relative {drift / E[0]:.1e})")
assert drift / E[0] < 1e-8

# %% [markdown]
# **Flight (corrected eq. 13).** In a flight phase `h(t) = h_k + hd_k t - g t^2/2`,
# `hd(t) = hd_k - g t`, `th(t) = th_k + thd_k t`, `thd(t) = thd_k` from the
# liftoff state `z_k`. We check it on the first simulated flight.

# %%
in_flight = np.array([res.modes[i].endswith("air/air") for i in res.mode_index])
start = int(np.argmax(in_flight))  # first sample of the first flight
stop = start + int(np.argmin(in_flight[start:]))  # first sample after it
tf, zf = res.t[start:stop], res.x[start:stop]
tau = tf - tf[0]
closed = np.column_stack([zf[0, 0] + zf[0, 1] * tau - g * tau**2 / 2, zf[0, 1] - g * tau,
                          zf[0, 2] + zf[0, 3] * tau, np.full_like(tau, zf[0, 3])])
print(f"first flight ({res.modes[res.mode_index[start]]}, {tau[-1] * 1e3:.1f} ms): "
      f"|simulated - eq. 13| = {np.max(np.abs(zf - closed)):.1e}")
assert np.max(np.abs(zf - closed)) < 1e-9

# %% [markdown]
# ## Static equilibrium (eq. 8) and the stance argument of section 3.2
#
# Standing on both legs, the springs carry the weight and cancel their torques:
# `Delta x_i = g M / (2 k_i)`, so
# `h0 = l0 - g M/4 (1/k1 + 1/k2)`, `sin th0 = g M/(4 w) (1/k1 - 1/k2)`.
# The right-hand side of the both-legs mode must vanish there, in the
# conservative and in the damped model (eq. 27).

# %%
z0 = static_equilibrium(params)
print(f"eq. 8: h0 = {z0[0]:.6f} m, th0 = {z0[2]:.6f} rad = {math.degrees(z0[2]):.3f} deg")
for system in (cons, edubot_model("damped")):
    mode = "A:stance/stance" if system is cons else "A:comp/comp"
    f = np.asarray(system.function("rhs", mode)(z0, system.param_vector(params))).ravel()
    print(f"  {system.name:28s} zdot at z0 ({mode}) = {f}")
    assert np.max(np.abs(f)) < 1e-12
# the corrected eq. 9: k1 = k2 = k gives th0 = 0 and h0 = l0 - g M / (2 k)
eq = static_equilibrium({**params, "k1": 1500.0, "k2": 1500.0})
print(f"k1 = k2 = 1500: th0 = {eq[2]:.1e}, h0 = {eq[0]:.6f} = l0 - gM/(2k) = "
      f"{l0 - g * M / (2 * 1500.0):.6f}")

# %% [markdown]
# Section 3.2 argues that no stance motion keeps the roll rate at zero except
# the static one. Displace the body from `z0` vertically by 5 mm (roll and
# roll rate still at their equilibrium values) and let it bounce in the
# both-legs mode: `thd` becomes nonzero at once, as eq. 12 predicts
# (`sin th` would have to follow `hdd`).

# %%
stance = "A:stance/stance"
zs = z0 + np.array([-0.005, 0.0, 0.0, 0.0])
bounce = simulate(cons, zs, stance, params, section_crossings=1,
                  options=SimOptions(t_max=0.05, max_step=1e-3))
print(f"largest |thd| over {bounce.t[-1] * 1e3:.0f} ms of stance: "
      f"{np.max(np.abs(bounce.state('thd'))):.3f} rad/s ({bounce.status.value})")

# %% [markdown]
# ## A trajectory like Fig. 3 (model part)
#
# Fig. 3 of the paper shows roll and height of the robot and of the model over
# a few strides. The start above is far from any gait (its touchdowns wander);
# here the conservative model starts instead near its period-one gait at the
# default energy `E0` (touchdown `th = 0.105`, `thd = -1.366`, `hd` from the
# energy; notebook 03 solves this gait exactly), and the damped model (section
# 4) starts from the touchdown above and has 40 half-strides to settle onto
# its stable gait. The conservative gait is unstable, so its trajectory drifts
# away slowly; the damped one repeats every stride (two half-strides).

# %%
E0 = default_energy(params)
hd_c = hd_at_energy(cons, params, 0.105, -1.366, E0)
cres = simulate(cons, touchdown_state(cons, params, hd_c, 0.105, -1.366), cons.section.pre_mode,
                params, section_crossings=6, options=SimOptions(t_max=10.0, max_step=1e-3))
damped = edubot_model("damped")
settle = simulate(damped, touchdown_state(damped, params, -0.59, th0, 0.0),
                  damped.section.pre_mode, params, section_crossings=40,
                  options=SimOptions(t_max=40.0))
last = settle.section_events[-1]
dres = simulate(damped, last.state_before, last.mode_before, params, section_crossings=6,
                options=SimOptions(t_max=10.0, max_step=1e-3), t0=last.time)
fig = Figure(figsize=(7.0, 4.6), layout="constrained")
ax_th, ax_h = fig.subplots(2, 1, sharex=True)
for r, lab, c in ((cres, f"conservative model at E0 = {E0:.4g} J", "tab:orange"),
                  (dres, "damped model, settled", "tab:blue")):
    t = r.t - r.t[0]
    ax_th.plot(t, np.degrees(r.state("th")), color=c, label=lab)
    ax_h.plot(t, 100 * r.state("h"), color=c, label=lab)
for e in dres.section_events:
    for ax in (ax_th, ax_h):
        ax.axvline(e.time - dres.t[0], color="0.8", lw=0.6, ls=":")
ax_th.set_ylabel("roll th [deg]")
ax_h.set_ylabel("height h [cm]")
ax_h.set_xlabel("time from touchdown [s]")
ax_th.axhline(0.0, color="0.5", lw=0.8)
ax_th.legend(fontsize=8)
ax_th.set_title("Roll and height over three strides (dotted: damped touchdowns)", fontsize=10)
show(fig, "fig3_roll_height")
for r, lab in ((cres, "conservative"), (dres, "damped (settled)")):
    period = (r.section_events[-1].time - r.section_events[0].time) / 3
    print(f"{lab:17s}: largest roll {np.degrees(np.max(np.abs(r.state('th')))):5.2f} deg, "
          f"height {100 * r.state('h').min():.2f}..{100 * r.state('h').max():.2f} cm, "
          f"stride {period:.4f} s")
print("the paper: roll under 15 deg")
print("damped touchdowns, mirrored into the chart (hd, th, thd) of assignment A:")
for e in dres.section_events[-3:]:
    z = e.state_before
    s = 1.0 if e.mode_before.startswith("A") else -1.0
    print(f"   {np.array([z[1], s * z[2], s * z[3]])}")

# %% [markdown]
# The damped touchdowns repeat to many digits: the stable dominant gait of
# section 4, solved exactly as a boundary-value problem in notebook 04.

# %%
print(f"notebook 01 done: {time.perf_counter() - WALL0:.1f} s wall after the imports, "
      f"{time.process_time():.1f} s CPU in all (quick = {QUICK})")
