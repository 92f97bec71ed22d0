# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Stride-to-stride control of the conservative EduBot gait
#
# The conservative period-one gait of the EduBot roll model (event sequence
# `TD1 TD2 LO1 LO2 TD2` at the energy `E0 = M g l0 + M 0.59^2 / 2`) is unstable:
# its half-stride multipliers are about -1.337 and -0.748. Here the robot may
# change the stiffness of its springs once per half-stride: factors `u1`, `u2`
# on `k1`, `k2` for the whole next stance (model
# `edubot_opt_problems.edubot_control`). We
#
# 1. linearise the return map in the section state *and* the inputs from the
#    gait BVP (implicit-function theorem): `A`, `B`;
# 2. check `B` against finite differences of the event-driven simulator;
# 3. design an LQR gain with python-control on the energy level;
# 4. confirm in the nonlinear simulation that the closed loop converges from
#    perturbations that diverge open loop.
#
# Run as a script with `python notebooks/stride_control.py` (`QUICK=1` for a short run).

# %%
import os
import sys
import time

import control as ct  # python-control
import matplotlib

if "ipykernel" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from edubot_opt_problems.edubot import EDUBOT, default_energy  # noqa: E402
from edubot_opt_problems.edubot_control import edubot_control_model  # noqa: E402

from edubot_opt.study.control import (  # noqa: E402
    closed_loop_simulation,
    design_controller,
    input_jacobian_fd,
    linearize,
)
from edubot_opt.orbit.gaits import solve_gait  # noqa: E402

QUICK = os.environ.get("QUICK", "") not in ("", "0")
np.set_printoptions(precision=6, suppress=False, linewidth=100)

# %% [markdown]
# ## The gait
#
# The control model has the parameters of the plain model plus `u1`, `u2`
# (default 1, where it *is* the plain model). The gait is solved at `E0` with
# the fixed-energy BVP.

# %%
system = edubot_control_model("conservative")
P = EDUBOT.resolve()
p = system.param_vector(P)
E0 = default_energy(P)
t0 = time.perf_counter()
sol = solve_gait(system, p, q=[-0.4235, 0.105, -1.366], sequence="TD1 TD2 LO1 LO2 TD2",
                 energy=E0)
print(f"{sol.message} in {time.perf_counter() - t0:.1f} s; E0 = {E0:.10g} J")
print("fixed point (hd, th, thd):", sol.q0)
print("half-stride multipliers:", sol.floquet().multipliers)

# %% [markdown]
# ## Linearisation: `A` and `B` from the BVP
#
# `linearize` differentiates the open shooting problem (all equations but the
# closing condition) with respect to the start state and the NLP parameters;
# `A` is the Floquet Jacobian, `B` the effect of the stiffness factors on the
# next touchdown. Because the factors are held over whole stances, the energy is
# still conserved: `grad E . B = 0`, and the design uses the two coordinates of
# the energy level (`A_r = V^T A V`, `B_r = V^T B`).

# %%
t0 = time.perf_counter()
lin = linearize(sol, ("u1", "u2"))
print(f"linearised in {time.perf_counter() - t0:.2f} s")
print("A =\n", lin.A)
print("B =\n", lin.B)
print("|A - floquet jacobian| =", np.max(np.abs(lin.A - sol.floquet().jacobian)))
t0 = time.perf_counter()
B_fd = input_jacobian_fd(lin, step=1e-5)
print(f"|B - finite differences of the simulator| = {np.max(np.abs(lin.B - B_fd)):.2e} "
      f"({time.perf_counter() - t0:.2f} s)")
print(f"energy leak |grad E . B| / (|grad E| |B|) = {lin.energy_leak:.1e}")
print("open-loop multipliers on the energy level:", lin.open_loop_multipliers)

# %% [markdown]
# ## Discrete-time model and LQR design (python-control)

# %%
sysd = lin.ss()  # control.ss(A_r, B_r, I, 0, dt=True)
print(sysd)
print("controllable:", np.linalg.matrix_rank(ct.ctrb(sysd.A, sysd.B)) == sysd.nstates)
lqr = design_controller(lin, "lqr", Q=1.0, R=1.0)
print("gain K (u = u* - K (q - q*), q = (hd, th, thd)):\n", lqr.K)
print("closed-loop multipliers:", lqr.closed_loop_multipliers)
place = design_controller(lin, "place", poles=[0.2, 0.1])
print("pole placement gain:\n", place.K)

# %% [markdown]
# The LQR trade-off: a larger input weight `R` gives smaller gains. The
# closed-loop radius is not monotone in `R`: for `R -> infinity` the LQR keeps
# the stable multiplier (-0.748) and mirrors the unstable one to `1/l1`
# (also -0.748), so the radius tends to 0.748 from below.

# %%
R_values = [0.01, 0.1, 1.0, 10.0, 100.0] if not QUICK else [0.1, 1.0, 10.0]
for R in R_values:
    c = design_controller(lin, "lqr", Q=1.0, R=R)
    print(f"R = {R:7g}: |K| = {np.linalg.norm(c.K):8.4f}, closed-loop radius "
          f"{c.spectral_radius:.4f}")

# %% [markdown]
# ## Confirmation in the nonlinear simulation
#
# Start on the energy level, `1e-3` away from the gait along the unstable
# eigenvector. Open loop (`u = u*`) the distance grows by 1.337 per half-stride
# until the gait is lost; closed loop it falls to the accuracy of the simulator.

# %%
ev, vec = np.linalg.eig(lin.A_reduced)
v = lin.basis @ np.real(vec[:, np.argmax(np.abs(ev))])
v /= np.linalg.norm(v)
q0 = lin.perturb(1e-3 * v)
n = 40 if not QUICK else 25
t0 = time.perf_counter()
ol = closed_loop_simulation(lin, None, q0, returns=n)
cl = closed_loop_simulation(lin, lqr, q0, returns=n)
cp = closed_loop_simulation(lin, place, q0, returns=n)
print(f"simulations: {time.perf_counter() - t0:.1f} s")
for name, r in (("open loop", ol), ("LQR", cl), ("placement", cp)):
    print(f"{name:10s} {r.status.value:10s} {r.message}")
print("energy error along the LQR run:", np.max(cl.energy_error))

fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
for name, r in (("open loop", ol), ("LQR", cl), ("pole placement", cp)):
    axes[0].semilogy(r.distances, "o-", ms=3, label=name)
axes[0].set(xlabel="half-stride k", ylabel="|q_k - q*|", title="distance to the gait")
axes[0].legend()
axes[1].plot(cl.u[:, 0], "o-", ms=3, label="u1 (k1 factor)")
axes[1].plot(cl.u[:, 1], "s-", ms=3, label="u2 (k2 factor)")
axes[1].set(xlabel="half-stride k", ylabel="stiffness factor", title="LQR inputs")
axes[1].legend()
fig.tight_layout()

# %% [markdown]
# Open loop the trajectory does not escape: it leaves along the unstable
# manifold to a distance of about 0.5 and comes back close to the gait (an
# excursion near a homoclinic loop of the area-preserving map), again and
# again; it never converges.

# %%
long = closed_loop_simulation(lin, None, q0, returns=60 if not QUICK else 30, diverged=10.0)
print(long.message, "; largest distance", np.max(long.distances).round(4))
fig, ax = plt.subplots(figsize=(5, 3.4))
ax.semilogy(long.distances, "o-", ms=3)
ax.set(xlabel="half-stride k", ylabel="|q_k - q*|", title="open loop, 60 half-strides")
fig.tight_layout()

# %% [markdown]
# ## Larger perturbations
#
# The linear design holds beyond the linear range: perturbations on the energy
# level in random directions (inputs clipped to [0.2, 5]; a run counts as
# diverged beyond distance 1 here, since the first closed-loop return of a
# 3e-2 perturbation already reaches 0.19 through the large entries of `A`). A
# heavier input weight (`R = 10`) has the larger basin here.

# %%
rng = np.random.default_rng(0)
sizes = [1e-3, 1e-2, 3e-2, 6e-2] if not QUICK else [1e-2]
lqr10 = design_controller(lin, "lqr", Q=1.0, R=10.0)
for size in sizes:
    d = rng.normal(size=3)
    q = lin.perturb(size * d / np.linalg.norm(d))
    o = closed_loop_simulation(lin, None, q, returns=n, diverged=1.0)
    res = [closed_loop_simulation(lin, c, q, returns=n, diverged=1.0) for c in (lqr, lqr10)]
    print(f"|dq| = {size:6.0e}: open loop {o.status.value:13s} | "
          + " | ".join(f"R = {R:g}: {r.status.value:9s} (final {r.distances[-1]:.1e}, "
                       f"max |u - 1| {np.max(np.abs(r.u - 1)):.3f})"
                       for R, r in zip((1, 10), res, strict=True)))

# %%
if "ipykernel" not in sys.modules:
    plt.close("all")
print("done")
