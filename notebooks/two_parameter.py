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
# # Two-parameter study: where the EduBot gaits are stable in (k1, gamma) and (k1, B1)
#
# The dominant and suppressed gaits of the damped EduBot, for the presets
# `edubot` (`B1 = B2 = 8` N s/m, `gamma = 1.5`) and `edubot-paper` (`B1 = 8`,
# `B2 = 16`, `gamma = 1.56`), from `k1 = 1000` to `k1 = k2 = 2000` N/m.
#
# For each gait:
#
# 1. the gait is solved at `k1 = 1000` and continued in `k1` towards `k2`
#    (`continue_gait`); the first special point at which it stops being
#    stable (or the branch end, where the event word stops being admissible
#    while the gait is still stable) is the boundary of its stable region at
#    the preset;
# 2. that point is continued as a curve (`continue_curve`) in `(k1, gamma)`
#    and in `(k1, B1)`, both ways from the preset, inside the box `k1` in
#    `[1000, k2]`, `gamma` / `B1` within +-25 % of the preset: a `pd` /
#    `ns` / `fold` curve for a bifurcation, a `sequence` curve (the grazing
#    guard or the vanishing segment, posed exactly) for the end of the word;
#    the end of the word is continued too when a bifurcation comes first (it
#    bounds the region beyond the bifurcation curve's ends);
# 3. a gait unstable at `k1 = 1000` is continued in `gamma` / `B1` at
#    `k1 = 1000` to look for a bifurcation in the box, and where the orbits
#    along its word-end curve become stable, the bifurcation curve that meets
#    it there is continued;
# 4. a word end that no curve can pose is said so, with the evidence (the
#    boundaries tried, the rates of the scheduled events), and located by
#    one-parameter continuation at a few values of the second parameter.
#
# **Which parameter is varied.** The model has independent dampers `B1`
# (the `k1` leg) and `B2` (the `k2` leg). The curves vary `B1` alone, `B2`
# held at its preset value: 8 for `edubot`, 16 for `edubot-paper` (whose
# preset ties `B2 = 2 B1` only at `B1 = 8`; the curve core continues in single
# model parameters, so along a `(k1, B1)` curve of `edubot-paper` the ratio
# `B2 / B1` is not 2).
#
# Run as a script: `python notebooks/two_parameter.py`. `QUICK=1`: one short
# PD curve (a few points) of the `edubot` dominant gait, nothing saved in the
# repository; the full run (about 5 minutes on two shared cores) writes
# `summary.json`, `summary.csv` and `curve_points.csv` into `data/two_parameter/`
# and the curve files (`save_curve`) into `data/two_parameter/curves/`.
# Figures go to `$NOTEBOOK_OUT` (default a temporary folder).

# %%
import csv
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from edubot_opt_problems.edubot import EDUBOT, edubot_gait, edubot_model
from edubot_opt_problems.edubot_presets import EDUBOT_PAPER
from matplotlib.figure import Figure

import edubot_opt
from edubot_opt.continuation import (
    ContinuationOptions,
    CurveOptions,
    continue_curve,
    continue_gait,
    curve_start,
)
from edubot_opt.core.errors import ModelError
from edubot_opt.core.jsonio import to_jsonable
from edubot_opt.io.persistence import save_curve
from edubot_opt.orbit.solve import segment_margins
from edubot_opt.viz.branch import save_figure

QUICK = os.environ.get("QUICK", "") not in ("", "0")
OUT = Path(os.environ.get("NOTEBOOK_OUT") or tempfile.mkdtemp(prefix="edubot_2p_"))
OUT.mkdir(parents=True, exist_ok=True)
DATA = Path(edubot_opt.__file__).resolve().parents[1] / "data" / "two_parameter"
#: the curve files (save_curve: every point's decision vector; ~1.5 MB in all, not committed)
CURVE_DIR = DATA / "curves"
WALL0 = time.perf_counter()
PRESETS = {"edubot": EDUBOT, "edubot-paper": EDUBOT_PAPER}
GAITS = ("dominant", "suppressed")
PLANES = ("gamma", "B1")
BOX = 0.25  # param2 within +-25 % of the preset
#: factors of the preset's param2 where a word end that no curve poses is located
LOCATE_AT = (0.9, 0.95, 1.0, 1.05, 1.1)
SYSTEM = edubot_model("damped")
print(f"quick mode: {QUICK}; figures in {OUT}")


def show(fig, stem):
    """Save ``fig`` as PNG under ``OUT`` (and display it inside Jupyter)."""
    path = save_figure(fig, OUT / f"2p_{stem}", formats=("png",), dpi=110)[0]
    print(f"figure written: {path}")
    if "ipykernel" in sys.modules:
        from IPython.display import Image, display

        display(Image(filename=str(path)))


def box(P, param2):
    """The curve's box: ``k1`` in ``[1000, k2]``, ``param2`` within ``BOX`` of the preset."""
    return {"k1": (1000.0, P["k2"]), param2: ((1 - BOX) * P[param2], (1 + BOX) * P[param2])}


# %% [markdown]
# ## Where the stable region ends at the preset
#
# `stability_end` walks the branch from `k1 = 1000` upwards and returns the
# first special point where the gait stops being stable: a period doubling,
# Neimark-Sacker point or fold, or the branch's sequence change (its end) if
# the gait is still stable there. A sequence change is posed as a curve by the
# condition that holds at the located point: a segment of zero duration, or
# the guard whose margin (`segment_margins`: the largest value of the guard
# inside the segment, the scheduled one without its final crossing) is closest
# to zero, i.e. grazes.

# %%
BIFURCATIONS = {"period_doubling": "pd", "neimark_sacker": "ns", "fold": "fold"}


def stability_end(branch):
    """``(special point, kind)`` ending the stable region of ``branch``, or ``(None, why)``."""
    if not branch.points[0].stable:
        return None, "unstable at the start"
    for sp in sorted(branch.special_points, key=lambda s: s.param):
        if sp.type in BIFURCATIONS:
            return sp, BIFURCATIONS[sp.type]
        if sp.type == "sequence_change":
            return sp, "sequence"
    return None, "stable to the end of the branch"


def boundary_candidates(sp):
    """``continue_curve`` boundaries that may pose a sequence change, most likely first.

    A zero duration (the cause names it); an unscheduled guard firing in segment
    ``j``: it grazes there, or, when it is the next segment's scheduled event, the
    two events swap (segment ``j + 1`` of zero duration); no cause named (the
    simulator follows another word): the guard whose margin is closest to zero.
    """
    info = sp.info or {}
    cause, seg, guard = info.get("cause"), info.get("segment"), info.get("guard")
    sol = sp.point.solution
    events = sol.bvp.schedule.events
    if cause == "duration" and seg is not None:
        return [{"boundary": "duration", "segment": int(seg)}]
    if cause in ("guard", "early_event") and seg is not None:
        out = [{"boundary": "graze", "segment": int(seg), "guard": guard}]
        if int(seg) + 2 < len(events) and events[int(seg) + 2] == guard:
            out.append({"boundary": "duration", "segment": int(seg) + 1})
        return out
    best = []
    for j in range(len(sol.bvp.schedule.modes)):
        _, margins, _ = segment_margins(sol.system, sol.bvp, sol.w, sol.params, j,
                                        sol.solver.options)
        best += [(abs(m), j, g) for g, m in margins.items() if math.isfinite(m)]
    return [{"boundary": "graze", "segment": j, "guard": g} for _, j, g in sorted(best)[:3]]


def pose_sequence(start, sp, P, param2):
    """The first candidate boundary whose curve starts at the located change (k1 within 0.5)."""
    tried = []
    for b in boundary_candidates(sp):
        try:
            c = continue_curve(start, "sequence", "k1", param2, bounds=box(P, param2),
                               boundary=b, options=CurveOptions(max_points=1))
        except ModelError as exc:
            tried.append({**b, "error": str(exc)[:300]})
            continue
        gap = abs(c.points[0].param - sp.param)
        tried.append({**b, "start_k1": c.points[0].param, "gap": gap})
        if gap <= 0.5:
            return b, tried
    return None, tried


def describe_branch(name, branch):
    print(f"{name}: {len(branch.points)} points, k1 = {branch.values.min():.3f} .. "
          f"{branch.values.max():.3f}, {branch.status}; rho at 1000 = "
          f"{branch.points[0].spectral_radius:.4f}")
    for sp in branch.special_points:
        if sp.type != "end":
            print(f"   {sp.type} at k1 = {sp.param:.6f} ({sp.info.get('cause', '')})")


# %% [markdown]
# ## Curves
#
# `run_curve` continues the point both ways (`param2` increasing, then
# decreasing) and joins the halves; each half ends on the box's edge
# (`completed`), at a sequence boundary (`ended`: a codimension-two point,
# the curve stops there) or at its point budget.

# %%
CURVE_OPT = CurveOptions(ds=0.05, ds_max=0.2, max_points=4 if QUICK else 60,
                         full_check_every=10)


def run_curve(start, kind, param2, P, boundary=None, directions=(+1, -1)):
    """Both halves of a curve through ``start``: a list of ``(direction, Curve)``."""
    halves = []
    for d in directions:
        t0 = time.perf_counter()
        c = continue_curve(start, kind, "k1", param2, bounds=box(P, param2),
                           boundary=boundary, options=CURVE_OPT, direction=d)
        print(f"   {kind} in (k1, {param2}), direction {d:+d}: {len(c.points)} points, "
              f"{c.status}, {time.perf_counter() - t0:.1f} s; {c.message}")
        for sp in c.special_points:
            where = {k: sp.info.get(k) for k in ("guard", "segment", "cause")}
            print(f"      {sp.type} at k1 = {sp.point.param:.4f}, {param2} = "
                  f"{sp.point.param2:.5f} {where}")
        halves.append((d, c))
    return halves


def curve_points(halves):
    """Every point of both halves, with the located sequence boundaries (the true ends)."""
    pts = []
    for _, c in halves:
        pts += list(c.points) + [s.point for s in c.special_points
                                 if s.type == "sequence_boundary"]
    return pts


def curve_summary(halves):
    """Range covered (the located ends included) and how each half ended."""
    pts = curve_points(halves)
    k1 = np.array([p.param for p in pts])
    p2 = np.array([p.param2 for p in pts])
    ends = []
    for d, c in halves:
        sp = [s for s in c.special_points if s.type not in ("end", "user")]
        last = sp[-1].point if sp else c.points[-1]
        ends.append({"direction": d, "status": str(c.status), "points": len(c.points),
                     "k1": last.param, "param2": last.param2,
                     "codim2": [{"type": s.type, "k1": s.point.param, "param2": s.point.param2,
                                 "guard": s.info.get("guard"), "segment": s.info.get("segment"),
                                 "cause": s.info.get("cause"), "exact": s.info.get("exact")}
                                for s in sp],
                     "message": c.message, "elapsed": c.elapsed})
    return {"k1_range": [float(k1.min()), float(k1.max())],
            "param2_range": [float(p2.min()), float(p2.max())], "ends": ends,
            "stability_changes": [{k: v for k, v in ch.items() if k != "points"}
                                  for ch in stability_changes(halves)]}


def stability_changes(halves):
    """Where the spectral radius of the curve's orbits crosses 1 (between stored points).

    Along a sequence curve this is where a PD / NS / fold curve of the same word
    meets it (a codimension-two point), interpolated linearly in the radius;
    along a bifurcation curve the radius is 1 by construction (nothing reported).
    """
    out = []
    for _, c in halves:
        if c.kind.value != "sequence":
            continue
        for a, b in zip(c.points[:-1], c.points[1:], strict=True):
            ra, rb = a.spectral_radius - 1.0, b.spectral_radius - 1.0
            if ra * rb < 0:
                f = ra / (ra - rb)
                unstable = b if ra < 0 else a
                crit = unstable.multipliers[int(np.argmax(np.abs(unstable.multipliers)))]
                out.append({"k1": a.param + f * (b.param - a.param),
                            "param2": a.param2 + f * (b.param2 - a.param2),
                            "stable_towards": "start" if ra < 0 else "end",
                            "critical_multiplier": [float(crit.real), float(crit.imag)],
                            "points": (a, b)})
    return out


# %% [markdown]
# ## Quick mode: one short curve
#
# The PD point of the `edubot` dominant gait, located on a short branch from
# `k1 = 1190`, continued for a few points in `(k1, gamma)`.

# %%
if QUICK:
    P = EDUBOT.resolve()
    sol = edubot_gait(SYSTEM, {**P, "k1": 1190.0}, "dominant")
    br = continue_gait(sol, "k1", to=1200.0)
    halves = run_curve(curve_start(br, "pd"), "pd", "gamma", P, directions=(+1,))
    c = halves[0][1]
    fig = Figure(figsize=(5, 4))
    ax = fig.add_subplot()
    ax.plot(c.values, c.values2, "o-", label="period doubling")
    ax.set_xlabel("k1 (N/m)")
    ax.set_ylabel("gamma")
    ax.legend()
    show(fig, "quick_pd_gamma")

# %% [markdown]
# ## The full study

# %%
RESULTS = []
CURVES = {}


def bifurcation_on(branch, param, ref):
    """The bifurcation point of ``branch`` nearest ``param = ref`` and its curve kind."""
    bif = [s for s in branch.special_points if s.type in BIFURCATIONS]
    if not bif:
        return None, None
    sp = min(bif, key=lambda s: abs(s.param - ref))
    return sp, BIFURCATIONS[sp.type]


def curve_entries(preset, gait, P, sol, branch, rec):
    """``(role, plane, start, kind, boundary)`` of the curves to continue for one gait.

    Roles: ``stability_end`` (the point that ends the stable region at the
    preset), ``word_end`` (the branch's last sequence change, where the gait's
    word ends, if it is not that point), ``stability_onset`` (a gait unstable at
    ``k1 = 1000``: the bifurcation met by continuing it in the plane's second
    parameter at ``k1 = 1000``).
    """
    entries = []
    sp, kind = stability_end(branch)
    if sp is not None:
        rec["end_of_stable_region"] = {"type": sp.type, "kind": kind, "k1": sp.param}
        entries += [("stability_end", p2, sp, kind) for p2 in PLANES]
    else:
        rec["end_of_stable_region"] = {"type": None, "reason": kind}
    changes = [s for s in branch.special_points if s.type == "sequence_change"]
    if changes and changes[-1] is not sp:
        entries += [("word_end", p2, changes[-1], "sequence") for p2 in PLANES]
    if sp is None:
        rec["onset"] = {}
        for p2 in PLANES:
            lo, hi = box(P, p2)[p2]
            for to in (hi, lo):
                b2 = continue_gait(sol, p2, to=to, options=ContinuationOptions(max_points=200))
                describe_branch(f"{preset} {gait} in {p2} at k1 = 1000, to {to:g}", b2)
                s2, k2 = bifurcation_on(b2, p2, P[p2])
                rec["onset"][f"{p2}_to_{to:g}"] = {
                    "end": b2.points[-1].param, "status": str(b2.status),
                    "rho_end": b2.points[-1].spectral_radius,
                    "special_points": [{"type": s.type, p2: s.param, "stable_after":
                                        s.info.get("stable_after")} for s in b2.special_points]}
                if s2 is not None:
                    entries.append(("stability_onset", p2, s2, k2))
                    break
    out = []
    for role, p2, sp_, kind_ in entries:
        start = sp_.point.solution
        boundary = None
        if kind_ == "sequence":
            boundary, tried = pose_sequence(start, sp_, P, p2)
            print(f"   {role} in (k1, {p2}): boundary {boundary}; tried {tried}")
            if boundary is None:
                rec["curves"].append({"role": role, "plane": p2, "kind": kind_,
                                      "start_k1": sp_.point.param, "tried": tried,
                                      "error": "no boundary condition poses the change"})
                continue
        out.append((role, p2, sp_, start, kind_, boundary))
    return out


def _guards(mode):
    return [t.name for t in SYSTEM.transitions_from(mode)] + [t.name for t in SYSTEM.terminals]


def crossing_rates(branch, last=6):
    """Rate of each scheduled event's guard where it fires, on the branch's last points.

    A rate going to zero is a scheduled event becoming tangential: the word ends
    there, and no sequence boundary of ``continue_curve`` poses it (its ``graze``
    condition at the event's own crossing repeats the BVP's event row, so the
    augmented Jacobian is singular there).
    """
    rows = []
    for pt in branch.points[-last:]:
        sol = pt.solution
        segs = sol.bvp.sample(sol.w, sol.params)
        rates = {}
        for j, m in enumerate(sol.bvp.schedule.modes):
            ev = sol.bvp.schedule.transitions[j + 1].name
            k = _guards(m).index(ev)
            rates[f"{j}:{ev}"] = float(SYSTEM.function("guard_rates", m)(
                segs[j].X[:, -1], sol.params)[k])
        rows.append({"k1": pt.param, "rates": rates})
    return rows


def located_word_ends(sol, P, param2, values):
    """``k1`` of the branch's end at each ``param2`` value (one-parameter continuation).

    For a word end that no curve poses: the gait is continued in ``param2`` at
    ``k1 = 1000`` to each value, then in ``k1`` to its end. These are points
    located one at a time, not a curve.
    """
    out = []
    for v in values:
        t0 = time.perf_counter()
        try:
            s = sol
            if v != P[param2]:
                b = continue_gait(sol, param2, to=v, options=ContinuationOptions(max_points=100))
                if b.status != "completed":
                    out.append({param2: v, "error": f"{b.status}: {b.message[:200]}"})
                    continue
                s = b.points[-1].solution
            b = continue_gait(s, "k1", to=P["k2"], options=ContinuationOptions(max_points=400))
        except ModelError as exc:
            out.append({param2: v, "error": str(exc)[:200]})
            continue
        ch = [x for x in b.special_points if x.type == "sequence_change"]
        bif = [x for x in b.special_points if x.type in BIFURCATIONS]
        # the located change, else the branch's last point (the word's last admissible orbit)
        k1_end = ch[-1].param if ch else b.points[-1].param
        out.append({param2: v, "k1_end": k1_end, "status": str(b.status),
                    "k1_last": b.points[-1].param, "message": b.message[:400],
                    "stable_at_end": bool(b.points[-1].stable),
                    "bifurcations": [{"type": x.type, "k1": x.param} for x in bif],
                    "elapsed": time.perf_counter() - t0})
        print(f"   {param2} = {v:g}: word ends at k1 = {out[-1]['k1_end']}, {b.status}, "
              f"stable there: {out[-1]['stable_at_end']}, bifurcations "
              f"{out[-1]['bifurcations']}; {b.message[:300]}")
    return out


def onset_curves(preset, gait, P, rec):
    """Bifurcation curves from where a sequence curve's orbits change stability.

    For a gait unstable at the preset: where the radius along its word-end curve
    crosses 1, a PD / fold / NS curve of the word meets the boundary; it is
    started from the stored points on either side of the crossing.
    """
    for (pr, g, role, p2), (kind, halves) in list(CURVES.items()):
        if (pr, g) != (preset, gait) or kind != "sequence":
            continue
        for n, ch in enumerate(stability_changes(halves)):
            re, im = ch["critical_multiplier"]
            k = "ns" if abs(im) > 1e-9 else ("pd" if re < 0 else "fold")
            entry = {"role": "stability_onset", "plane": p2, "kind": k,
                     "start": {"k1": ch["k1"], p2: ch["param2"]}, "from": role}
            halves2, errors = None, []
            for pt in ch["points"]:
                try:
                    halves2 = run_curve(pt.solution, k, p2, P)
                    break
                except ModelError as exc:
                    errors.append(str(exc)[:300])
            if halves2 is None:
                print(f"   no {k} curve from the stability change at k1 = {ch['k1']:.2f}: {errors}")
                rec["curves"].append({**entry, "error": errors})
                continue
            CURVES[(preset, gait, f"stability_onset_{n}", p2)] = (k, halves2)
            rec["curves"].append({**entry, **curve_summary(halves2)})
            for d, c in halves2:
                save_curve(c, CURVE_DIR / f"{preset}_{gait}_onset{n}_{k}_{p2}_"
                                          f"{'up' if d > 0 else 'down'}.json")


def study(preset, gait):
    """One gait of one preset: its branch in k1, what ends its stable region, the curves."""
    P = PRESETS[preset].resolve()
    t0 = time.perf_counter()
    sol = edubot_gait(SYSTEM, P, gait)
    branch = continue_gait(sol, "k1", to=P["k2"], options=ContinuationOptions(max_points=400))
    describe_branch(f"{preset} {gait}", branch)
    first = branch.points[0]
    rec = {"model": preset, "gait": gait, "sequence": list(sol.sequence),
           "params": {k: P[k] for k in ("k1", "k2", "B1", "B2", "gamma")},
           "rho_at_1000": first.spectral_radius,
           "multipliers_at_1000": [[float(np.real(m)), float(np.imag(m))]
                                   for m in first.multipliers],
           "branch_end": {"k1": branch.points[-1].param, "status": str(branch.status),
                          "message": branch.message},
           "special_points": [{"type": s.type, "k1": s.param, "cause": s.info.get("cause"),
                               "segment": s.info.get("segment"), "guard": s.info.get("guard")}
                              for s in branch.special_points],
           "curves": []}
    for role, p2, sp, start, kind, boundary in curve_entries(preset, gait, P, sol, branch, rec):
        entry = {"role": role, "plane": p2, "kind": kind, "boundary": boundary,
                 "start": {"k1": sp.point.param, p2: P[p2] if role != "stability_onset"
                           else sp.param}}
        try:
            halves = run_curve(start, kind, p2, P, boundary=boundary)
        except ModelError as exc:  # the condition cannot be posed there: say so
            print(f"   no {kind} curve in (k1, {p2}): {exc}")
            rec["curves"].append({**entry, "error": str(exc)})
            continue
        CURVES[(preset, gait, role, p2)] = (kind, halves)
        rec["curves"].append({**entry, **curve_summary(halves)})
        CURVE_DIR.mkdir(parents=True, exist_ok=True)
        for d, c in halves:
            save_curve(c, CURVE_DIR / f"{preset}_{gait}_{role}_{kind}_{p2}_"
                                      f"{'up' if d > 0 else 'down'}.json")
    if rec["end_of_stable_region"]["type"] is None:
        onset_curves(preset, gait, P, rec)
    for c in [c for c in rec["curves"] if c.get("error") and c["kind"] == "sequence"]:
        # the word end no curve poses: its evidence, and the end located at a few values
        c["crossing_rates"] = crossing_rates(branch)
        p2 = c["plane"]
        c["located_ends"] = located_word_ends(sol, P, p2, [P[p2] * f for f in LOCATE_AT])
    rec["elapsed"] = time.perf_counter() - t0
    print(f"   {preset} {gait}: {rec['elapsed']:.0f} s")
    RESULTS.append(rec)
    return rec


if not QUICK:
    for preset in PRESETS:
        for gait in GAITS:
            study(preset, gait)
    DATA.mkdir(parents=True, exist_ok=True)
    (DATA / "summary.json").write_text(json.dumps(to_jsonable(RESULTS), indent=1) + "\n")
    with open(DATA / "summary.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["model", "gait", "rho_at_1000", "end_type", "end_k1", "role", "plane",
                     "kind", "k1_min", "k1_max", "param2_min", "param2_max", "ends"])
        for r in RESULTS:
            e = r["end_of_stable_region"]
            for c in r["curves"]:
                rng = [f"{v:.6f}" if isinstance(v, float) else v
                       for v in c.get("k1_range", ["", ""]) + c.get("param2_range", ["", ""])]
                ends = "; ".join(
                    f"{x['status']} at k1={x['k1']:.4f} {c['plane']}={x['param2']:.5f}"
                    + "".join(f" [{s['type']} {s.get('guard') or ''}]" for s in x["codim2"])
                    for x in c.get("ends", [])) or c.get("error", "")
                wr.writerow([r["model"], r["gait"], f"{r['rho_at_1000']:.6f}",
                             e.get("type") or e.get("reason"), e.get("k1", ""), c["role"],
                             c["plane"], c["kind"], *rng, ends])
    # the curves' points (the curve files with every decision vector stay in curves/)
    with open(DATA / "curve_points.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["model", "gait", "role", "plane", "kind", "direction", "point", "k1",
                     "param2", "spectral_radius", "critical_re", "critical_im", "sequence"])
        for (preset, gait, role, p2), (k, halves) in CURVES.items():
            for d, c in halves:
                for n, pt in enumerate(curve_points([(d, c)])):
                    m = pt.multipliers[int(np.argmax(np.abs(pt.multipliers)))]
                    wr.writerow([preset, gait, role, p2, k, d, n, f"{pt.param:.10g}",
                                 f"{pt.param2:.10g}", f"{pt.spectral_radius:.8f}",
                                 f"{m.real:.8f}", f"{m.imag:.8f}", " ".join(pt.sequence)])

# %% [markdown]
# ## The curves in the two planes

# %%
if not QUICK:
    for p2 in PLANES:
        fig = Figure(figsize=(7, 5))
        ax = fig.add_subplot()
        for (preset, gait, role, q), (k, halves) in CURVES.items():
            if q != p2:
                continue
            ls = "-" if preset == "edubot" else "--"
            color = {"dominant": "C0", "suppressed": "C3"}[gait] if k != "sequence" else (
                "C2" if gait == "dominant" else "C1")
            for n, (_, c) in enumerate(halves):
                ax.plot(c.values, c.values2, ls, color=color,
                        label=f"{preset} {gait}: {k} ({role})" if n == 0 else None)
                for s in c.special_points:
                    if s.type == "sequence_boundary":
                        ax.plot(s.point.param, s.point.param2, "k*", ms=9)
            ax.plot(1000.0, PRESETS[preset].resolve()[p2], "k.", ms=4)
        for r in RESULTS:
            for c in r["curves"]:
                pts = [x for x in c.get("located_ends", []) if x.get("k1_end")]
                if c["plane"] == p2 and pts:
                    ax.plot([x["k1_end"] for x in pts], [x[p2] for x in pts], "s", mfc="none",
                            color="C2", label=f"{r['model']} {r['gait']}: word end, located "
                                              "by continuation in k1 (no curve)")
        ax.set_xlabel("k1 (N/m)")
        ax.set_ylabel(p2)
        ax.set_title(f"stability boundaries in (k1, {p2}) (*: sequence boundary)")
        ax.legend(fontsize=7, loc="best")
        show(fig, f"curves_{p2}")

# %% [markdown]
# ## Summary

# %%
for r in RESULTS:
    e = r["end_of_stable_region"]
    print(f"{r['model']} {r['gait']} ({' '.join(r['sequence'])}): radius "
          f"{r['rho_at_1000']:.3f} at k1 = 1000; stable region ends: "
          f"{e.get('type') or e.get('reason')} {e.get('k1', '')}")
    for c in r["curves"]:
        head = f"   {c['role']} {c['kind']} in (k1, {c['plane']})"
        if "error" in c:
            print(f"{head}: not posed ({str(c['error'])[:120]})")
            for x in c.get("located_ends", []):
                print(f"      {c['plane']} = {x[c['plane']]:.4g}: word end at k1 = "
                      f"{x.get('k1_end')} ({x.get('status', x.get('error', ''))[:80]})")
            continue
        ends = "; ".join(f"({x['k1']:.2f}, {x['param2']:.5f}) {x['status']}"
                         + "".join(f" [{q['type']} {q.get('guard') or q.get('cause')}]"
                                   for q in x["codim2"]) for x in c["ends"])
        print(f"{head}: {ends}")
        for ch in c["stability_changes"]:
            print(f"      radius crosses 1 at ({ch['k1']:.2f}, {ch['param2']:.5f}), "
                  f"stable towards its {ch['stable_towards']}")

# %%
print(f"wall time {time.perf_counter() - WALL0:.1f} s (quick = {QUICK})")
