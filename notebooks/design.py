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
# # Gait design: the orbit and the parameters optimised together
#
# `edubot_opt.study.design.optimize_design` hands IPOPT the gait BVP's decision
# vector *and* chosen model parameters. The periodic gait (BVP residual), a
# prescribed touchdown rate and a smooth stability constraint (the Jury
# conditions on the characteristic polynomial of `J / rho_max`, with the
# return-map Jacobian `J` built symbolically from saltation matrices and flow
# Jacobians) are constraints; the objective is the maximum roll over the orbit
# or a least-squares fit to measured touchdown states. Every optimum is then
# verified independently: the gait is re-solved at the optimal parameters, its
# Floquet multipliers recomputed, and a forward simulation must return to the
# touchdown state.
#
# Run as a script with `python notebooks/design.py` (`QUICK=1` for a short run).

# %%
import os
import sys
import time

import matplotlib

if "ipykernel" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from edubot_opt_problems.edubot import EDUBOT, edubot_model  # noqa: E402

from edubot_opt.study.design import (  # noqa: E402
    DesignProblem,
    optimize_design,
    symbolic_return_jacobian,
)
from edubot_opt.orbit.gaits import solve_gait  # noqa: E402

QUICK = os.environ.get("QUICK", "") not in ("", "0")

# %% [markdown]
# ## The start: the damped dominant gait at the preset

# %%
system = edubot_model("damped")
P = EDUBOT.resolve()
t0 = time.perf_counter()
start = solve_gait(system, P, q=[-0.32, 0.02, -0.77])
print(f"{start.message} in {time.perf_counter() - t0:.1f} s: {' '.join(start.sequence)}")
print("touchdown (hd, th, thd):", start.q0)
print("multipliers:", start.floquet().multipliers.round(6),
      "spectral radius", round(start.floquet().spectral_radius, 6))

# the symbolic Jacobian the stability constraint uses is the Floquet Jacobian
J = np.asarray(symbolic_return_jacobian(start.bvp)(start.w, start.params))
print("|J_symbolic - J_floquet| =", np.max(np.abs(J - start.floquet().jacobian)))

# %% [markdown]
# ## (a) Least roll at a faster touchdown, with a stability margin
#
# Free: `k1` in [500, 1900] N/m and `gamma` in [1, 3]; constraints: a periodic
# gait with the same event sequence, touchdown rate `hd = -0.35` m/s (the preset
# gait lands at -0.3215) and spectral radius `<= 0.8`; objective: the maximum of
# `|th|` over the orbit.

# %%
free = {"k1": (500.0, 1900.0), "gamma": (1.0, 3.0)}
problem = DesignProblem(free, "max-roll", rho_max=0.8, section={"hd": -0.35})
res = optimize_design(start, problem)
print(res.message)
print(f"IPOPT {res.ipopt_status}: {res.iterations} iterations, build {res.build_time:.1f} s, "
      f"solve {res.solve_time:.1f} s")
print("optimum:", {k: round(v, 6) for k, v in res.free.items()},
      f"max roll {res.objective:.6f} rad ({np.degrees(res.objective):.3f} deg)")
print("active bounds:", res.active_bounds)
ver = res.verification
print(f"verified: spectral radius {ver.spectral_radius:.8f}, hd error "
      f"{ver.section_errors['hd']:.1e}, return error {ver.return_error:.1e}, "
      f"max roll on a 4x finer grid {ver.max_roll:.6f} rad")

# %% [markdown]
# The roll falls as the two legs land closer together: at the optimum the
# touchdown gap of the legs (segment 0) sits at its lower bound (1 ms; the
# event sequence must stay strict), and the radius bound is not active.
# Tightening `rho_max` makes it active and costs roll; from about 0.77 down no
# design near the start meets it together with `hd = -0.35` (reported
# infeasible by the feasibility phase, which minimises an elastic slack on the
# design constraints while keeping the gait exact).
# The NLP is built once; the other bounds reuse it.

# %%
rhos = [0.8, 0.79, 0.78, 0.77, 0.75, 0.01] if not QUICK else [0.8, 0.01]
rows = []
for rho in rhos:
    t0 = time.perf_counter()
    r = optimize_design(start, DesignProblem(free, "max-roll", rho, {"hd": -0.35}))
    rows.append((rho, r, time.perf_counter() - t0))
    if r.success:
        print(f"rho_max {rho:5.2f}: optimum    k1 {r.free['k1']:8.3f}  gamma "
              f"{r.free['gamma']:.5f}  max roll {r.objective:.5f}  radius "
              f"{r.verification.spectral_radius:.5f}  ({time.perf_counter() - t0:.1f} s)")
    else:
        print(f"rho_max {rho:5.2f}: {'infeasible' if r.infeasible else 'failed'}; spectral "
              f"radius {r.spectral_radius:.5f} at the least-violation point "
              f"({time.perf_counter() - t0:.1f} s)")
print(rows[-1][1].message)

# %%
fig, ax = plt.subplots(figsize=(6, 3.4))
for label, sol in (("start (preset)", start), ("optimum, rho_max 0.8", res.solution)):
    sim = sol.simulate(2)
    ax.plot(sim.t - sim.t[0], np.degrees(sim.x[:, 2]), label=label)
ax.set(xlabel="t (s)", ylabel="roll th (deg)", title="two half-strides")
ax.legend()
fig.tight_layout()

# %% [markdown]
# ## (b) Fitting parameters to measured touchdown states
#
# "Measurements": touchdown states of the gait at `k1 = 1020`, `gamma = 1.48`
# (hidden from the fit), exact and with noise of 1e-4. The fit starts from the
# preset (`k1 = 1000`, `gamma = 1.5`).

# %%
truth = start.solver.solve(system.param_vector({**P, "k1": 1020.0, "gamma": 1.48}), start.w)
print("true touchdown:", truth.q0)
fit = optimize_design(start, DesignProblem(free, "fit", rho_max=None, data=truth.q0[None, :]))
print(fit.message, {k: round(v, 9) for k, v in fit.free.items()},
      f"({fit.build_time:.1f} + {fit.solve_time:.1f} s)")
if not QUICK:
    rng = np.random.default_rng(1)
    data = truth.q0 + 1e-4 * rng.normal(size=(8, 3))
    noisy = optimize_design(start, DesignProblem(free, "fit", rho_max=None, data=data))
    print("8 noisy touchdowns:", noisy.message, {k: round(v, 4) for k, v in noisy.free.items()},
          f"residual {noisy.objective:.3g}")

# %%
if "ipykernel" not in sys.modules:
    plt.close("all")
print("done")
