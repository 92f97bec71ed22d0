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
# # Calibrating `edubot-paper`: a preset for the paper's claims, searched with the toolkit
#
# The paper gives `k1 = 1000`, `k2 = 2000` N/m and nothing else. The starting
# preset `edubot` (the starting values of `docs/model.md`: `B1 = B2 = 8`, `gamma = 1.5`) fails claim
# (ii): its suppressed (stiff-leg-first) gait exists but is unstable. This
# notebook looks for physically plausible values for which the claims hold,
# using only the toolkit: the BVP solver (which finds unstable gaits too),
# natural continuation in `gamma`, the paper pipeline of `edubot_opt.paper.analysis`
# (the same code as `edubot-opt figures` and its claims table), and never a
# change of the model's equations.
#
# 1. which parameters can matter (an exact similarity law);
# 2. stage 1: where, in `(B1, gamma)` with `B2 = 2 B1`, a stable dominant and a
#    stable suppressed gait coexist at `k1 = 1000` (claim ii);
# 3. stage 2: the full claims table at points of that band (claims iii-v);
# 4. the choice of the preset by a stated rule, and its claims table.
#
# `QUICK=1` (what CI runs) re-does one row of stage 1 and stage 2 at the preset
# only and checks them against the stored scan `data/calibration_scan.csv`;
# `QUICK=0` redoes the whole search (about 20 minutes on two cores) and writes
# that file.

# %%
import csv
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

if "ipykernel" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from edubot_opt_problems.edubot import EDUBOT, edubot_gait, edubot_model  # noqa: E402
from edubot_opt_problems.edubot_presets import EDUBOT_PAPER  # noqa: E402

import edubot_opt  # noqa: E402
from edubot_opt.core.files import write_text_atomic  # noqa: E402
from edubot_opt.orbit.gaits import solve_gait  # noqa: E402
from edubot_opt.paper.analysis import (  # noqa: E402
    PAPER_K,
    GaitFinder,
    compute_results,
    evaluate_claims,
    find_gait,
    sweep_roll,
)

QUICK = os.environ.get("QUICK", "") not in ("", "0")
OUT = Path(os.environ.get("NOTEBOOK_OUT", "."))
SCAN = Path(edubot_opt.__file__).resolve().parents[1] / "data" / "calibration_scan.csv"
damped = edubot_model("damped")
T0 = time.perf_counter()

# %% [markdown]
# ## 0. The starting preset fails claim (ii)

# %%
P0 = {**EDUBOT.resolve(), **PAPER_K}
for gait in ("dominant", "suppressed"):
    sol = edubot_gait(damped, P0, gait)
    fl = sol.floquet()
    print(f"edubot {gait:10s}: {' '.join(sol.sequence)}; spectral radius "
          f"{fl.spectral_radius:.4f} ({'stable' if fl.stable else 'UNSTABLE'})")

# %% [markdown]
# ## 1. Which parameters can matter
#
# With `J = M w^2 / 3` (mass spread evenly) the equations of motion are
# invariant under `(M, w, l0) -> a (M, w, l0)`, `(B1, B2) -> sqrt(a) (B1, B2)`,
# `t -> sqrt(a) t` with `k1, k2, g, gamma` fixed: lengths scale by `a`,
# velocities by `sqrt(a)`, angles not at all. The rest length `l0` only moves
# the ground (the dynamics see `h - l0`). So of the body values only the ratio
# `M g / (k2 w)` (how far the springs compress relative to the leg spacing)
# is left, and it mainly scales the roll amplitude. We check the law exactly
# and then see how little `w` alone changes the stability.

# %%
ref = edubot_gait(damped, P0, "dominant")
m_ref = np.sort_complex(ref.floquet().multipliers)
a = 2.0
hd, th, thd = ref.q0
big = {**P0, "M": a * P0["M"], "w": a * P0["w"], "l0": a * P0["l0"],
       "B1": math.sqrt(a) * P0["B1"], "B2": math.sqrt(a) * P0["B2"]}
big["J"] = big["M"] * big["w"] ** 2 / 3
sol_big = solve_gait(damped, big, [hd * math.sqrt(a), th, thd / math.sqrt(a)],
                     sequence=ref.sequence)
dm = np.max(np.abs(np.sort_complex(sol_big.floquet().multipliers) - m_ref))
print(f"scaled body (a = {a:g}): period ratio {sol_big.period / ref.period:.12f} "
      f"(sqrt(a) = {math.sqrt(a):.12f}), multipliers differ by {dm:.1e}")
sol_l0 = solve_gait(damped, {**P0, "l0": 0.13}, ref.q0, sequence=ref.sequence)
print(f"l0 = 0.13 instead of 0.10: touchdown state differs by "
      f"{np.max(np.abs(sol_l0.q0 - ref.q0)):.1e}")
for w in (0.06, 0.10):
    pw = {**P0, "w": w, "J": P0["M"] * w**2 / 3}
    s = solve_gait(damped, pw, [hd, th * P0["w"] / w, thd * P0["w"] / w], sequence=ref.sequence)
    if s.success:
        print(f"w = {w:.2f}: spectral radius {s.floquet().spectral_radius:.4f} (w = 0.08: "
              f"{ref.floquet().spectral_radius:.4f}), th* = {s.q0[1]:.4f} (0.08: {th:.4f})")
    else:
        print(f"w = {w:.2f}: {s.message}")

# %% [markdown]
# So the body values stay at the `edubot` values (a 3.3 kg, 16 cm wide
# hexapod) and the levers are the dampers and the energy-addition factor
# `gamma`. The stiff "leg" of the model is the front and back legs together,
# two legs like the middle one: it has twice the stiffness (`k2 = 2 k1`) and,
# by the same token, twice the damping. We tie `B2 = 2 B1`.
#
# ## 2. Stage 1: where do both gaits coexist and stay stable? (claim ii)
#
# For each `B1` row, the dominant and the suppressed gaits are solved at a
# start `gamma` and continued up and down in steps of 0.01 with cached BVP
# solvers (`sweep_roll` with `param="gamma"`: each value is solved from the
# previous gait; if that fails or turns unstable, from the state the
# simulation settles to). Rows start from the previous row's band, moved by
# its observed drift.

# %%
#: the two gaits at B1 = 11.1, gamma = 1.81 (where the full walk starts), and at the preset
SEEDS = {"dominant": (-0.050, 0.055, 0.257), "suppressed": (-0.165, -0.075, -1.149)}
PRESET_SEEDS = {"dominant": (-0.126, 0.050, -0.097), "suppressed": (-0.218, -0.069, -0.922)}
STEP = 0.01


def base_params(B1, gamma, ratio=2.0):
    """edubot-paper values with the damping and gamma of a scan point, k1 = 1000."""
    p = EDUBOT_PAPER.resolve({"B1": B1, "B2": ratio * B1, "gamma": gamma})
    return {**p, **PAPER_K}


def scan_row(finder, B1, g_guess, seeds, ratio=2.0, span=0.4):
    """Both gaits along ``gamma`` at one ``B1``; ``{gamma: {gait: GaitRecord}}``."""
    starts, g0 = None, None
    for dg in [0.0] + [s * k * 0.02 for k in range(1, 6) for s in (1, -1)]:
        g = round(g_guess + dg, 2)
        p = base_params(B1, g, ratio)
        st = {n: find_gait(finder, p, n, seeds=[seeds[n]], settle_returns=30,
                           use_model_finder=False) for n in seeds}
        if all(r.found for r in st.values()):
            starts, g0 = st, g
            break
        if starts is None and any(r.found for r in st.values()):
            starts, g0 = st, g
    points = {}
    if starts is None:
        return points
    up = np.round(np.arange(g0 + STEP, g0 + span, STEP), 2)
    down = np.round(np.arange(g0 - STEP, g0 - span, -STEP), 2)
    for name, rec in starts.items():
        if not rec.found:
            continue
        points.setdefault(round(g0, 2), {})[name] = rec
        for vals in (up, down):
            sw = sweep_roll(finder, rec.params, vals, name, param="gamma", start=rec,
                            max_failures=2)
            for r in sw.found():
                points.setdefault(round(r.params["gamma"], 2), {})[name] = r
    return points


def both_stable(entry):
    return all(n in entry and entry[n].stable for n in SEEDS)


def scan_band(rows, g_start, seeds, ratio=2.0):
    """Stage 1 over the ``B1`` rows (walked in the given order)."""
    finder = GaitFinder(damped)
    seeds, g_c, prev, band = dict(seeds), g_start, None, {}
    for B1 in rows:
        if prev is not None:
            g_c += DRIFT * (B1 - prev)
        pts = scan_row(finder, B1, g_c, seeds, ratio)
        band[B1] = pts
        window = sorted(g for g, e in pts.items() if both_stable(e))
        if window:
            g_c = float(np.mean(window))
            mid = min(window, key=lambda g: abs(g - g_c))
            seeds = {n: tuple(pts[mid][n].q0) for n in SEEDS}
        prev = B1
    return band


#: drift of the coexistence window with B1 (d gamma / d B1), seen in a first pass
DRIFT = 0.075
PRESET = EDUBOT_PAPER.resolve()
t = time.perf_counter()
if QUICK:
    rows_up, rows_down = [PRESET["B1"]], []
else:
    rows_up = [11.0, 12.0, 13.0, 14.0, 15.0]
    rows_down = [11.0, 10.0, 9.0, 8.0, 7.0, 6.0]
if QUICK:
    band = scan_band(rows_up, PRESET["gamma"], PRESET_SEEDS)
else:
    band = scan_band(rows_up, 1.80, SEEDS)
    band.update({k: v for k, v in scan_band(rows_down, 1.80, SEEDS).items() if k != 11.0})
print(f"stage 1: {sum(len(v) for v in band.values())} (B1, gamma) points in "
      f"{time.perf_counter() - t:.0f} s")
for B1 in sorted(band):
    window = sorted(g for g, e in band[B1].items() if both_stable(e))
    text = f"gamma {window[0]:.2f} .. {window[-1]:.2f}" if window else "none"
    print(f"  B1 = {B1:5.2f} (B2 = {2 * B1:5.2f}): both gaits stable for {text}")

# %% [markdown]
# The same map from a different code path: `edubot_opt.study.sweep.run_sweep` (the
# engine behind `edubot-opt sweep`) seeds every grid point from the decision
# vector of a converged neighbour instead of continuing in `gamma` row by row.
# On a small grid around the preset both must give the same gaits.

# %%
from edubot_opt.study.sweep import (  # noqa: E402
    GaitSpec,
    Status,
    SweepOptions,
    SweepProblem,
    parse_grid,
    parse_tie,
    run_sweep,
)

FINDER = "edubot_opt_problems.edubot:edubot_gait"
grid = [parse_grid("gamma=1.53:1.58:6"), parse_grid("B1=7.5,8,8.5")]
worst = 0.0
for name, first in (("dominant", "TD1"), ("suppressed", "TD2")):
    prob = SweepProblem(damped, GaitSpec(name, finder=FINDER, first_event=first),
                        preset="edubot-paper", roll_state="th")
    ds = run_sweep(prob, grid, [parse_tie("B2=2*B1")], SweepOptions(workers=1)).dataset
    for g in ds.gamma.values:
        rec = band.get(8.0, {}).get(round(float(g), 2), {}).get(name)
        pt = ds.sel(gamma=g, B1=8.0)
        if rec is None or int(pt.status) != int(Status.CONVERGED):
            continue
        d = float(np.max(np.abs(pt.q0.values - rec.q0)))
        worst = max(worst, d)
        assert bool(pt.stable) == rec.stable and d < 1e-8, (name, float(g), d)
print(f"run_sweep vs the gamma continuation at B1 = 8: largest touchdown difference {worst:.1e}")

# %% [markdown]
# ## 3. Stage 2: the claims table at points of the band
#
# At every third `gamma` of each row's coexistence window (every point of the
# preset's row in quick mode: just the preset) we run
# `edubot_opt.paper.analysis.compute_results(..., quick=True)`, the pipeline behind
# `edubot-opt figures --quick`, and its claims table.

# %%


LAST = {}  # results computed in this process, by point


def claims_at(point):
    """Claims table (verdicts and a few numbers) of the paper pipeline at ``(B1, gamma)``."""
    B1, gamma = point
    res = compute_results(EDUBOT_PAPER.resolve({"B1": B1, "B2": 2 * B1, "gamma": gamma}),
                          quick=True)
    if QUICK:  # section 5 reuses it; a full run's workers would hoard every result
        LAST[point] = res
    claims = {c.key: c for c in evaluate_claims(res)}
    k, roll = res.sweep.curve(True)
    roll = np.degrees(roll)  # the scan's columns are in degrees (data/calibration_scan.csv)
    kinds = {k1: run.kinds for k1, run in res.perturbations.items()}
    kinds2 = {k1: run.kinds for k1, run in res.perturbations_shifted.items()}
    return {"B1": B1, "gamma": gamma, **{f"claim_{n}": c.verdict for n, c in claims.items()},
            "kicks_1000": " ".join(kinds.get(1000.0, [])),
            "kicks_1500": " ".join(kinds.get(1500.0, [])),
            "kicks_1000_other_phase": " ".join(kinds2.get(1000.0, [])),
            "kicks_1500_other_phase": " ".join(kinds2.get(1500.0, [])),
            "dominant_k1_last": float(k[-1]) if len(k) else math.nan,
            "roll_deg_k1_1000": round(float(roll[0]), 4) if len(roll) else math.nan,
            "roll_deg_k1_last": round(float(roll[-1]), 4) if len(roll) else math.nan}


def stage2_points(band):
    pts = []
    for B1, entries in sorted(band.items()):
        window = sorted(g for g, e in entries.items() if both_stable(e))
        if QUICK:
            pts += [(B1, g) for g in window if g == PRESET["gamma"]]
        else:
            pts += [(B1, g) for g in window if round(100 * g) % 3 == 0]
    return pts


t = time.perf_counter()
todo = stage2_points(band)
if QUICK:
    table = [claims_at(p) for p in todo]
else:
    with ProcessPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        table = list(pool.map(claims_at, todo))
print(f"stage 2: {len(table)} claims tables in {time.perf_counter() - t:.0f} s")
for row in table:
    v = "".join(row[f"claim_{n}"][0] for n in ("i", "ii", "iii", "iv", "v"))
    print(f"  B1 = {row['B1']:5.2f} gamma = {row['gamma']:.2f}: i-v {v}  kicks at 1000: "
          f"{row['kicks_1000']:32s} at 1500: {row['kicks_1500']}")

# %% [markdown]
# ## 4. The choice
#
# Rule: among the stage-2 points, the most claims holding; among those, the
# point deepest inside its row's coexistence window (largest distance in
# `gamma` to the window's edges, so that a small error in `gamma` keeps both
# gaits stable); then the smaller `B1` (less damping assumed).

# %%


def window_depth(B1, gamma):
    window = sorted(g for g, e in band[B1].items() if both_stable(e))
    return min(gamma - window[0], window[-1] - gamma) if window else -1.0


def held(row):
    return sum(row[f"claim_{n}"] == "holds" for n in ("i", "ii", "iii", "iv", "v"))


best = max(table, key=lambda r: (held(r), round(window_depth(r["B1"], r["gamma"]), 6),
                                 -r["B1"]))
print(f"chosen: B1 = {best['B1']:g}, B2 = {2 * best['B1']:g}, gamma = {best['gamma']:.2f} "
      f"({held(best)} of 5 claims hold; {window_depth(best['B1'], best['gamma']):.2f} from "
      "the window's edges)")
print(f"registered edubot-paper: B1 = {PRESET['B1']:g}, B2 = {PRESET['B2']:g}, "
      f"gamma = {PRESET['gamma']:g}")

# %% [markdown]
# How sharp is the choice? The full run also computes the claims table at the
# preset's neighbours (`gamma` +- 0.01, `B1` +- 0.5 N s/m with `gamma` inside the
# band); in quick mode this cell only says so.

# %%
NEIGHBOURS = [(8.0, 1.55), (8.0, 1.57), (8.0, 1.54), (7.5, 1.53), (8.5, 1.56), (8.5, 1.58)]
if QUICK:
    print("quick mode: neighbours not computed")
else:
    with ProcessPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        for row in pool.map(claims_at, NEIGHBOURS):
            v = "".join(row[f"claim_{n}"][0] for n in ("i", "ii", "iii", "iv", "v"))
            print(f"  B1 = {row['B1']:4.1f} gamma = {row['gamma']:.2f}: i-v {v}; kicks at 1000: "
                  f"{row['kicks_1000']}; at 1500: {row['kicks_1500']}; other phase at 1500: "
                  f"{row['kicks_1500_other_phase']}")

# %% [markdown]
# ## The scan file
#
# One row per stage-1 point: both gaits' stability, spectral radius, touchdown
# state, event word and largest roll; the stage-2 columns where the claims
# table was computed. The full run writes it; the quick run checks the
# preset's row against a fresh solve.

# %%
GAIT_COLS = ("stable", "rho", "hd", "th", "thd", "word", "roll_deg")
CLAIM_COLS = ("claim_i", "claim_ii", "claim_iii", "claim_iv", "claim_v", "kicks_1000",
              "kicks_1500", "kicks_1000_other_phase", "kicks_1500_other_phase",
              "dominant_k1_last", "roll_deg_k1_1000", "roll_deg_k1_last")
COLUMNS = ["B1", "B2", "gamma"] + [f"{n}_{c}" for n in SEEDS for c in GAIT_COLS] + list(CLAIM_COLS)


def gait_cells(rec):
    if rec is None:
        return ["", "", "", "", "", "", ""]
    return [str(bool(rec.stable)), f"{rec.spectral_radius:.8g}",
            *(f"{v:.8g}" for v in rec.q0), " ".join(rec.sequence), f"{rec.max_roll_deg:.6g}"]


def scan_rows(band, table):
    by_point = {(r["B1"], r["gamma"]): r for r in table}
    rows = []
    for B1, entries in sorted(band.items()):
        for g, e in sorted(entries.items()):
            claims = by_point.get((B1, g), {})
            rows.append([f"{B1:g}", f"{2 * B1:g}", f"{g:.2f}", *gait_cells(e.get("dominant")),
                         *gait_cells(e.get("suppressed")),
                         *(str(claims.get(c, "")) for c in CLAIM_COLS)])
    return rows


if not QUICK:
    lines = [",".join(COLUMNS)] + [",".join(r) for r in scan_rows(band, table)]
    write_text_atomic(SCAN, "\n".join(lines) + "\n")
    print(f"wrote {SCAN} ({len(lines) - 1} rows)")
    at_preset = [r for r in table if (r["B1"], r["gamma"]) == (PRESET["B1"], PRESET["gamma"])]
    assert at_preset and held(at_preset[0]) == held(best), \
        "the preset no longer holds the most claims: update problems/edubot_presets.py"
    if (best["B1"], best["gamma"]) != (PRESET["B1"], PRESET["gamma"]):
        # the preset was chosen when (v) was judged by the leg landing first; see the end
        print("the window-depth tie-break now picks another point; edubot-paper is kept "
              "(as many claims hold there)")
with open(SCAN, newline="") as fh:
    stored = list(csv.DictReader(fh))
mine = [r for r in stored if float(r["B1"]) == PRESET["B1"]
        and float(r["gamma"]) == PRESET["gamma"]]
assert mine, "the preset is not a point of the stored scan"
for n in SEEDS:
    rec = band[PRESET["B1"]][PRESET["gamma"]][n]
    d = np.max(np.abs(rec.q0 - [float(mine[0][f"{n}_{c}"]) for c in ("hd", "th", "thd")]))
    print(f"{n}: fresh solve vs stored scan {d:.1e} (8 digits stored)")
    assert d < 1e-7
if QUICK:  # the stored verdicts are today's verdicts
    for c in CLAIM_COLS[:5]:
        assert mine[0][c] == table[0][c], (c, mine[0][c], table[0][c])

# %% [markdown]
# ## The map

# %%
fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
for ax, name in zip(axes, SEEDS, strict=True):
    xs, ys, cs, mk = [], [], [], []
    for r in stored:
        if r[f"{name}_rho"]:
            xs.append(float(r["gamma"]))
            ys.append(float(r["B1"]))
            cs.append(float(r[f"{name}_rho"]))
            mk.append(r[f"{name}_stable"] == "True")
    xs, ys, cs, mk = map(np.asarray, (xs, ys, cs, mk))
    sc = ax.scatter(xs, ys, c=np.minimum(cs, 1.5), cmap="viridis", vmin=0, vmax=1.5, s=14)
    ax.scatter(xs[~mk], ys[~mk], facecolors="none", edgecolors="r", s=30, label="unstable")
    ax.plot(PRESET["gamma"], PRESET["B1"], "k*", ms=14, label="edubot-paper")
    ax.set_title(f"{name} gait at k1 = 1000: spectral radius")
    ax.set_xlabel("gamma")
    ax.legend(loc="lower right", fontsize=8)
axes[0].set_ylabel("B1 [N s/m] (B2 = 2 B1)")
fig.colorbar(sc, ax=axes, label="spectral radius (clipped at 1.5)")
fig.savefig(OUT / "calibration_map.png", dpi=110)

# %% [markdown]
# ## 5. The claims at `edubot-paper`
#
# The quick claims table of the preset, with its evidence (the same text as
# `edubot-opt figures --preset edubot-paper --quick` writes into its summary).

# %%
res = LAST.get((PRESET["B1"], PRESET["gamma"])) or compute_results("edubot-paper", quick=True)
for c in evaluate_claims(res):
    print(f"({c.key}) {c.verdict.upper()}: {c.statement}\n    {c.evidence[:900]}\n")
print(f"notebook time {time.perf_counter() - T0:.0f} s")

# %% [markdown]
# ## What the search shows
#
# From the full run (`data/calibration_scan.csv`: 387 stage-1 points, the
# claims table at 42 of them):
#
# * (i) holds everywhere: the conservative gait does not depend on the
#   dampers or `gamma` (spectral radius 1.337).
# * (ii) needs `B2 = 2 B1` and a narrow `gamma`: with `B2 = 2 B1` both gaits
#   are stable in a band of `gamma` from 0.01 wide (`B1 = 6`) to 0.18 wide
#   (`B1 = 15`) that drifts up by about 0.075 per N s/m of `B1` (`B1 = 8`:
#   1.50-1.58). The `edubot` values (`B2 = B1`) give an unstable
#   suppressed gait.
# * (iii) holds at all 42 points (largest roll of the two gaits 5.8-11.1 deg).
# * (iv) holds at 22 of the 42 points: the largest roll of the stable dominant
#   gait falls monotonically from `k1 = 1000` to where that gait ends
#   (`k1` = 1200-1700); at the other 20, deeper in the band, it rises again
#   before the end ("undetermined": negative trend, not monotone).
# * (v) is the fragile claim. Judged by the leg landing first (the reading
#   the preset was chosen by; see the next points), with the paper's kick
#   touchdowns (20 and 40)
#   the kicks are rejected at `k1 = 1000` at only 10 of 42 points (at 32 the
#   first kick switches the system to the suppressed gait) and switch gaits at
#   `k1 = 1500` at 10; both happen at one point, `B1 = 8`, `gamma = 1.56`.
#   With the kicks one touchdown later (the other phase of the stride; the
#   paper does not say which tripod its 20th touchdown was on) they are
#   rejected at `k1 = 1000` at all 42 points but switch at 1500 at only 3.
#   The chosen preset is the only point where (v) holds in both phases, and
#   at its six neighbours above (v) fails with the paper's kick touchdowns.
# * At the preset, the `k1 = 1500` run has no dominant period-one gait to
#   start from (the dominant gait ends at `k1 = 1153.41`): started from
#   the `k1 = 1000` gait it settles on the stiff-leg-first period-one gait,
#   the first kick leaves it there and the second sends it to a period-two
#   orbit landing soft leg first.
# * The verdicts above counted a stretch as the dominant gait whenever it
#   landed soft leg first, so that period-two orbit counted as the dominant
#   gait and (v) held at the preset. Judged by orbit (a stretch is the
#   dominant or suppressed gait only on that period-one fixed point, as the
#   claims table does now), (v) holds at none of the 42 points: the
#   `claim_v` column of `data/calibration_scan.csv` is recomputed so (41
#   fail, one is undetermined), and the claims (i)-(iv) reproduce.
#
# So no scanned point satisfies all five claims. `edubot-paper` (the `edubot`
# values with `B2 = 2 B1`, `gamma = 1.56`) was chosen by the rule above when
# (v) held there; with today's verdicts 22 points tie at four claims and the
# window-depth tie-break would pick `B1 = 10`, `gamma = 1.68`. The preset is
# kept, as one of those 22 (the full run asserts that it still holds the most
# claims), so that every number published for it stays valid. The model's
# equations were not changed; the paper's claim (v) is not reproduced by this
# model anywhere in the band.
