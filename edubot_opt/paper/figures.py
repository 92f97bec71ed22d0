"""The paper's figures and a claims summary, regenerated from computed results.

:func:`make_figures` runs :func:`edubot_opt.paper.analysis.compute_results` for a preset,
draws every figure this module family can make and writes ``summary.md``: the
parameters, a claims table computed from the results
(:func:`edubot_opt.paper.analysis.evaluate_claims`), links to the figures, notes and
timings. Each figure is written as PNG and PDF, atomically (temporary file
and :func:`os.replace`, see :func:`edubot_opt.viz.branch.save_figure`).

The plotting functions take plain result objects of :mod:`edubot_opt.paper.analysis`
(trajectories, sweeps, perturbation runs), never solvers, so they can be
tested on hand-made data. Figures are built on :class:`matplotlib.figure.Figure`
without ``pyplot``: they work under any backend (``MPLBACKEND=Agg`` included)
and leave no global figure state behind.

Hooks: the vector-field figures (Figs. 4-5) are drawn when
:mod:`edubot_opt.study.vectorfield` provides ``vector_field`` and
``plot_vector_field``, the bifurcation diagram (Fig. 7 from a continuation)
when continuation branches were computed (not in quick mode); otherwise the
summary says what was skipped and why. A full run also draws Figs. 7 and 8
from the diagram of every gait family over ``[k1, k2]``
(:mod:`edubot_opt.viz.diagram`) and adds the section "k1 -> k2" to the summary.
"""

from __future__ import annotations

import csv
import functools
import importlib
import importlib.util
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from edubot_opt_problems.edubot import edubot_model
from matplotlib.figure import Figure

from edubot_opt.core.files import write_text_atomic
from edubot_opt.paper.analysis import (
    PAPER_KICK_AT,
    SLICE_HD,
    TILT_LIMIT,
    Claim,
    GaitTrajectory,
    PaperResults,
    PerturbationResult,
    RollSweep,
    compute_results,
    evaluate_claims,
    family_lines,
    fate_lines,
)
from edubot_opt.viz.branch import save_figure
from edubot_opt.viz.diagram import plot_diagram_max_roll, plot_diagram_states

__all__ = [
    "TABLE1_CSV", "ROBOT_K2", "Table1", "load_table1", "plot_roll_height",
    "plot_perturbations", "plot_roll_vs_k1", "plot_touchdown_state", "plot_leg_forces",
    "plot_table1_comparison", "FiguresResult", "summary_markdown", "make_figures",
]

#: Table 1 of the paper (robot measurements), shipped as package data
TABLE1_CSV = resources.files("edubot_opt.paper").joinpath("data", "table1_edubot_roll.csv")
#: assumed stiffness of the robot's front and back legs together (N/m): the stock
#: robot (middle leg 300 N/m) taken to have identical legs, so k2 = 2 x 300 N/m
ROBOT_K2 = 600.0

_GAIT_COLORS = {"dominant": "tab:blue", "suppressed": "tab:red"}
_SPRING_COLORS = {"k1": "tab:blue", "k2": "tab:red"}


# ------------------------------------------------------------------ Table 1
@dataclass(frozen=True)
class Table1:
    """Robot measurements of Table 1: middle-leg stiffness, average maximum roll.

    ``roll_deg`` and ``plus_minus_deg`` are the published numbers (degrees);
    :attr:`roll` and :attr:`plus_minus` give them in rad, the unit of every figure.
    """

    k1: np.ndarray
    roll_deg: np.ndarray
    plus_minus_deg: np.ndarray
    n_samples: np.ndarray
    source: str

    @property
    def roll(self) -> np.ndarray:
        """Average maximum roll, rad."""
        return np.radians(self.roll_deg)

    @property
    def plus_minus(self) -> np.ndarray:
        """Its spread, rad."""
        return np.radians(self.plus_minus_deg)


def load_table1(path: str | os.PathLike | None = None) -> Table1:
    """Read Table 1 (columns as in ``edubot_opt/paper/data/README.md``).

    Parameters
    ----------
    path
        A CSV file of the same columns; default: the copy shipped in the package.
    """
    path = TABLE1_CSV if path is None else Path(path)
    with path.open("r", newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"{path}: no rows")
    col = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    return Table1(col["k1_N_per_m"], col["avg_max_roll_deg"], col["plus_minus_deg"],
                  col["n_samples"].astype(int), str(path))


# ------------------------------------------------------------------ helpers
@functools.cache
def _param_units() -> dict[str, str]:
    """Unit of every EduBot parameter (:attr:`~edubot_opt.model.hybrid.Parameter.unit`)."""
    units: dict[str, str] = {}
    for variant in ("damped", "conservative"):
        units.update({q.name: q.unit for q in edubot_model(variant).parameters})
    return units


def _param_label(name: str) -> str:
    unit = _param_units().get(name, "")
    return f"{name} [{unit}]" if unit else name


def _axes(nrows: int, ncols: int, width: float = 6.4, height: float = 2.6, **kw):
    fig = Figure(figsize=(width, height * nrows), layout="constrained")
    axs = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axs


def _note(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4",
            wrap=True)


def _legend_outside(ax, **kw) -> None:
    """Legend right of the axes, outside the data (constrained layout makes room)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
              frameon=False, **{"fontsize": 7, **kw})


def _mark_touchdowns(ax, times) -> None:
    for t in times:
        ax.axvline(t, color="0.75", linewidth=0.6, linestyle=":")


# ------------------------------------------------------------------ Fig. 3
def plot_roll_height(traj: GaitTrajectory | Sequence[GaitTrajectory],
                     labels: Sequence[str] | None = None) -> Figure:
    """Roll and height against time over several strides (the model half of Fig. 3).

    Parameters
    ----------
    traj
        One :class:`~edubot_opt.paper.analysis.GaitTrajectory` or several overlaid (e.g.
        six half-strides of the damped dominant gait and of the conservative
        gait the paper shows); touchdowns of the first are dotted lines.
    labels
        Legend entries (default: each trajectory's ``label``).
    """
    trajs = [traj] if isinstance(traj, GaitTrajectory) else list(traj)
    labels = list(labels) if labels is not None else [tr.label for tr in trajs]
    fig, axs = _axes(2, 1, height=2.4, sharex=True)
    a, b = axs[0, 0], axs[1, 0]
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
    for i, (tr, lab) in enumerate(zip(trajs, labels, strict=True)):
        c = colors[i % len(colors)]
        a.plot(tr.t, tr.th, color=c, label=lab)
        b.plot(tr.t, tr.h, color=c, label=lab)
    a.axhline(0.0, color="0.5", linewidth=0.8)
    a.set_ylabel("roll th [rad]")
    b.set_ylabel("height h [m]")
    b.set_xlabel("time [s]")
    for ax in (a, b):
        if trajs:
            _mark_touchdowns(ax, trajs[0].touchdown_times)
        ax.grid(True, alpha=0.3)
    if trajs:
        # above the panels: the curves fill both axes from edge to edge
        fig.legend(*a.get_legend_handles_labels(), loc="outside upper center", ncols=2,
                   fontsize=7, frameon=False)
        strides = max(0, len(trajs[0].touchdown_times) - 1) / 2
        a.set_title(f"Model roll and height, {strides:g} strides (dotted: touchdowns)",
                    fontsize=10)
    else:
        _note(a, "no gait")
    return fig


# ------------------------------------------------------------------ Fig. 6
def plot_perturbations(runs: Mapping[float, PerturbationResult]) -> Figure:
    """Perturbed runs (Fig. 6): roll against time and the mirrored touchdown roll.

    One row per run (keyed by ``k1``). Left: roll angle against time, kicks as
    vertical bars, the settling label of every stretch written above it.
    Right: mirrored touchdown roll per touchdown, coloured by the spring that
    landed first, with the fixed points' touchdown roll as horizontal lines.
    """
    keys = list(runs)
    fig, axs = _axes(max(1, len(keys)), 2, width=12.5, height=2.8)
    if not keys:
        _note(axs[0, 0], "no perturbation runs")
        return fig
    for row, k1 in enumerate(keys):
        run = runs[k1]
        a, b = axs[row, 0], axs[row, 1]
        a.plot(run.t, run.state("th"), color="tab:blue", linewidth=0.8)
        for tk in run.perturbation_times:
            a.axvline(tk, color="k", linewidth=1.5)
        if len(run.touchdown_times) and len(run.t) and run.status != "completed":
            # a run that stopped flying rests until t_max: show it up to shortly after
            a.set_xlim(0.0, min(float(run.t[-1]), float(run.touchdown_times[-1]) + 3.0))
        a.set_ylabel("roll th [rad]")
        a.set_xlabel("time [s]")
        stop = {"time_limit": "stopped flying", "terminal": "fell / rolled over"}.get(
            run.status, run.status)
        a.set_title(f"k1 = {k1:g} N/m: run {stop}", fontsize=9, loc="left")
        a.grid(True, alpha=0.3)
        n = np.arange(1, len(run.touchdown_chart) + 1)
        edges = [0, *run.kick_at, max(len(n), run.kick_at[-1] if run.kick_at else 0)]
        for j, sgl in enumerate(run.segments[:len(edges) - 1]):
            mid = 0.5 * (edges[j] + edges[j + 1]) + 0.5
            extras = ([f"period {sgl.period}"] if sgl.period else []) + \
                ([f"{sgl.lands_first} first"] if sgl.lands_first else [])
            b.text(mid, 1.02, sgl.label + (f"\n({', '.join(extras)})" if extras else ""),
                   transform=b.get_xaxis_transform(), ha="center", va="bottom", fontsize=7)
        ith = 1  # chart (hd, th, thd)
        if len(n):
            for spring, color in _SPRING_COLORS.items():
                sel = np.array([s == spring for s in run.touchdown_springs])
                if sel.any():
                    b.plot(n[sel], run.touchdown_chart[sel, ith], "o", ms=3,
                           color=color, label=f"lands first on {spring}")
        for name, q in run.fixed_points.items():
            b.axhline(q[ith], color=_GAIT_COLORS.get(name, "0.3"), linestyle="--",
                      linewidth=0.9, label=f"{name} fixed point")
        for kk in run.kick_at:
            b.axvline(kk + 0.5, color="k", linewidth=1.5)
        b.set_xlabel("touchdown")
        b.set_ylabel("mirrored touchdown th [rad]")
        b.grid(True, alpha=0.3)
        _legend_outside(b)
    kick_at = runs[keys[0]].kick_at or PAPER_KICK_AT
    phase = "" if tuple(kick_at) == tuple(PAPER_KICK_AT) else \
        " (the paper's kicks one touchdown later: the other phase of the stride)"
    fig.suptitle("Impulsive perturbations at touchdowns "
                 + " and ".join(str(k) for k in kick_at) + phase, fontsize=10)
    return fig


# ------------------------------------------------------------------ Fig. 8 / Fig. 7
def _select(keys: Sequence[float], n: int) -> list[float]:
    keys = sorted(keys)
    if len(keys) <= n:
        return keys
    idx = np.unique(np.round(np.linspace(0, len(keys) - 1, n)).astype(int))
    return [keys[i] for i in idx]


def plot_roll_vs_k1(trajectories: Mapping[float, GaitTrajectory], sweep: RollSweep,
                    branches: Sequence = (), max_curves: int = 6) -> Figure:
    """Roll over one stride at several ``k1`` and the largest roll against ``k1`` (Fig. 8).

    Left: roll against time over one stride (two half-strides) for up to
    ``max_curves`` values. Right: ``max |th|`` of every gait of the sweep
    (filled: stable, hollow: unstable; one marker per event sequence), and of
    continuation branches (``BranchPoint.measures['max_abs_th']``) as lines.
    """
    fig, axs = _axes(1, 2, width=12.5, height=4.2)
    a, b = axs[0, 0], axs[0, 1]
    keys = _select(list(trajectories), max_curves)
    cmap = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
            "tab:pink", "tab:gray"]
    for i, k in enumerate(keys):
        tr = trajectories[k]
        end = tr.touchdown_times[2] if len(tr.touchdown_times) > 2 else tr.t[-1]
        sel = tr.t <= end
        a.plot(tr.t[sel], tr.th[sel], color=cmap[i % len(cmap)], label=tr.label)
    if not keys:
        _note(a, "no gait found")
    a.axhline(0.0, color="0.5", linewidth=0.8)
    a.set_xlabel("time from touchdown [s]")
    a.set_ylabel("roll th [rad]")
    a.set_title("Roll over one stride", fontsize=10)
    a.grid(True, alpha=0.3)
    if keys:
        _legend_outside(a)
    markers = ["o", "s", "^", "D", "v", "P"]
    seqs: list[tuple[str, ...]] = []
    for rec in sweep.found():
        if rec.sequence not in seqs:
            seqs.append(rec.sequence)
    for j, seq in enumerate(seqs):
        recs = [r for r in sweep.found() if r.sequence == seq]
        k = np.array([r.params[sweep.param] for r in recs])
        roll = np.array([r.max_abs_th for r in recs])
        st = np.array([r.stable for r in recs])
        m = markers[j % len(markers)]
        lab = " ".join(seq)
        b.plot(k[st], roll[st], m, color="tab:blue", label=lab)
        b.plot(k[~st], roll[~st], m, color="tab:blue", mfc="none",
               label=None if st.any() else lab)
    for br in branches:
        pts = [p for p in br.points if "max_abs_th" in (p.measures or {})]
        if pts:
            b.plot([p.param for p in pts], [p.measures["max_abs_th"] for p in pts],
                   "-", color="0.4", linewidth=1.0,
                   label="continuation" if br is branches[0] else None)
    missing = [r.params[sweep.param] for r in sweep.records if not r.found]
    for v in missing:
        b.axvline(v, color="tab:red", linewidth=0.6, linestyle=":")
    if not sweep.found():
        _note(b, "no gait found")
    b.set_xlabel(_param_label(sweep.param))
    b.set_ylabel("max |th| over the stride [rad]")
    b.set_title("Largest roll (filled: stable, hollow: unstable; red dotted: none found)",
                fontsize=9)
    b.grid(True, alpha=0.3)
    if seqs:
        b.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False,
                 title="event sequence", title_fontsize=6)
    return fig


def plot_touchdown_state(sweep: RollSweep) -> Figure:
    """Touchdown roll angle and roll rate against ``k1`` from a sweep (the paper's Fig. 7)."""
    fig, axs = _axes(2, 1, height=2.4, sharex=True)
    recs = sweep.found()
    k = np.array([r.params[sweep.param] for r in recs])
    st = np.array([r.stable for r in recs], bool)
    for ax, i, lab in ((axs[0, 0], 1, "touchdown th [rad]"),
                       (axs[1, 0], 2, "touchdown thd [rad/s]")):
        if recs:
            y = np.array([r.q0[i] for r in recs])
            ax.plot(k[st], y[st], "o", color="tab:blue", label="stable")
            ax.plot(k[~st], y[~st], "o", mfc="none", color="tab:blue", label="unstable")
        else:
            _note(ax, "no gait found")
        ax.axhline(0.0, color="0.5", linewidth=0.8)
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axs[1, 0].set_xlabel(_param_label(sweep.param))
    axs[0, 0].set_title("Dominant gait: touchdown state as k1 -> k2 (sweep)", fontsize=10)
    if recs:
        _legend_outside(axs[0, 0])
    return fig


# ------------------------------------------------------------------ Fig. 9
def plot_leg_forces(trajectories: Sequence[GaitTrajectory]) -> Figure:
    """Individual leg forces as a force plate records them (Fig. 9), one row per gait.

    Left: middle leg (the ``k1`` spring, on whichever side it is in that
    half-stride) and front = back leg (each half of the ``k2`` spring's force)
    over one stride. Right: the force under one side of the robot over three
    half-strides: front, middle and back leg striking the plate in turn (the
    first and third strikes are identical for a period-one gait).

    Forces below zero are the model's, not clipped: a leg's force is
    ``k x + B xd`` and, with the rest-length liftoff rule, the leg leaves the
    ground at ``x = 0`` while still extending (``xd < 0``), so just before liftoff
    the damper pulls on the ground. Each panel notes its most negative force.
    """
    fig, axs = _axes(max(1, len(trajectories)), 2, width=12.5, height=2.9)
    if not trajectories:
        _note(axs[0, 0], "no gait")
        return fig
    colors = {"front": "tab:orange", "middle": "tab:blue", "back": "tab:green"}
    for row, tr in enumerate(trajectories):
        a, b = axs[row, 0], axs[row, 1]
        end = tr.touchdown_times[2] if len(tr.touchdown_times) > 2 else tr.t[-1]
        sel = tr.t <= end
        a.plot(tr.t[sel], tr.middle[sel], color=colors["middle"], label="middle (k1)")
        a.plot(tr.t[sel], tr.front[sel], color=colors["front"], label="front = back (k2 / 2)")
        a.set_ylabel("leg force [N]")
        a.set_xlabel("time [s]")
        a.set_title(f"{tr.label}: per-leg forces over one stride", fontsize=9)
        a.grid(True, alpha=0.3)
        _legend_outside(a)
        _negative_note(a, min(float(np.min(tr.middle[sel])), float(np.min(tr.front[sel]))))
        low = 0.0
        for name, t0, t1 in tr.plate_phases[:3]:
            s = (tr.t >= t0) & (tr.t <= t1)
            b.plot(tr.t[s], tr.plate[s], color=colors[name], label=name)
            if s.any():
                low = min(low, float(np.min(tr.plate[s])))
                i = int(np.argmax(np.where(s, tr.plate, -np.inf)))
                b.annotate(f"{name}\n{tr.plate[i]:.0f} N", (tr.t[i], tr.plate[i]),
                           textcoords="offset points", xytext=(0, 3), ha="center", fontsize=7)
        b.axhline(0.0, color="0.5", linewidth=0.8)
        b.set_ylabel("plate force [N]")
        b.set_xlabel("time [s]")
        b.set_title(f"{tr.label}: force plate under one side", fontsize=9)
        b.grid(True, alpha=0.3)
        b.margins(y=0.25)
        _negative_note(b, low)
    return fig


def _negative_note(ax, low: float) -> None:
    """Say why a force is below zero (the damper before a rest-length liftoff)."""
    if low < 0.0:
        ax.text(0.01, 0.02, f"min {low:.1f} N: the damper pulls before rest-length liftoff",
                transform=ax.transAxes, fontsize=6.5, color="0.3", ha="left", va="bottom")


# ------------------------------------------------------------------ Table 1
def plot_table1_comparison(sweep: RollSweep, table: Table1, model_k2: float,
                           robot_k2: float = ROBOT_K2) -> Figure:
    """The model's largest roll against ``k1`` beside the robot's Table 1.

    The two stiffness scales are not comparable directly (robot middle legs
    300-600 N/m, model ``k1`` 1000-2000 N/m, and the robot's ``k2`` is not
    published). Both are plotted against ``k1 / k2``: the model with its own
    ``k2``, the robot with an **assumed** ``k2 = robot_k2`` (default 600 N/m:
    the stock robot, ``k1 = 300`` N/m, taken to have identical legs, so front
    plus back are twice the middle leg, the model's 1 : 2 ratio). Left:
    absolute roll. Right: roll divided by each data set's roll at its smallest
    ``k1``, which compares the trends only. Model points are the stable gaits
    of the sweep.
    """
    fig, axs = _axes(1, 2, width=11.0, height=4.4)
    a, b = axs[0, 0], axs[0, 1]
    k, roll = sweep.curve(stable_only=True)
    xr = table.k1 / robot_k2
    a.errorbar(xr, table.roll, yerr=table.plus_minus, fmt="s", color="tab:red",
               capsize=3, label=f"EduBot, Table 1 (assumed k2 = {robot_k2:g} N/m)")
    if len(k):
        a.plot(k / model_k2, roll, "o-", color="tab:blue",
               label=f"model, stable dominant gaits (k2 = {model_k2:g} N/m)")
        b.plot(k / model_k2, roll / roll[0], "o-", color="tab:blue", label="model")
    b.errorbar(xr, table.roll_deg / table.roll_deg[0],
               yerr=table.plus_minus_deg / table.roll_deg[0], fmt="s", color="tab:red",
               capsize=3, label="EduBot, Table 1")
    a.axhline(TILT_LIMIT, color="0.5", linestyle=":", linewidth=0.8,
              label=f"the paper's tilt bound, {TILT_LIMIT:.3g} rad (15 deg)")
    for ax in (a, b):
        ax.set_xlabel("k1 / k2")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    a.set_ylabel("average maximum roll [rad]")
    b.set_ylabel("roll / roll at the smallest k1")
    a.set_title("Absolute roll", fontsize=10)
    b.set_title("Trend (normalised)", fontsize=10)
    fig.suptitle(f"Model vs robot: assumption robot k2 = {robot_k2:g} N/m (two stock legs of "
                 f"{robot_k2 / 2:g} N/m); the robot's k2 is not published", fontsize=9)
    return fig


# ------------------------------------------------------------------ hooks
def _vector_field_figures(results: PaperResults, quick: bool) -> tuple[dict[str, Figure],
                                                                        list[str]]:
    """Figs. 4-5 through :mod:`edubot_opt.study.vectorfield`, if it exists.

    Fig. 4: the conservative map at the default energy ``E0`` with the
    conservative gait marked; Fig. 5: the damped map on the ``hd = -0.59`` m/s
    slice with the damped gaits found marked. Quick mode uses a 12 x 12 mesh
    instead of the paper's 30 x 30.
    """
    if importlib.util.find_spec("edubot_opt.study.vectorfield") is None:
        return {}, ["vector-field figures (Figs. 4-5) skipped: edubot_opt.study.vectorfield does "
                    "not exist yet"]
    mod = importlib.import_module("edubot_opt.study.vectorfield")
    vf, pvf = getattr(mod, "vector_field", None), getattr(mod, "plot_vector_field", None)
    if not (callable(vf) and callable(pvf)):
        return {}, ["vector-field figures skipped: edubot_opt.study.vectorfield has no "
                    "vector_field / plot_vector_field"]
    from edubot_opt_problems.edubot import default_energy, edubot_model, hd_at_energy

    n = 12 if quick else 30
    cons = [results.conservative] if results.conservative.found else []
    damped = [r for r in results.gaits.values() if r.found]
    jobs = (("conservative", "fig4_vector_field_conservative", cons),
            ("damped", "fig5_vector_field_damped", damped))
    figs, notes = {}, []
    for variant, stem, recs in jobs:
        system = edubot_model(variant)
        params = {k: results.params[k] for k in system.parameter_names if k in results.params}
        if variant == "conservative":
            e0 = default_energy(params)
            where = {"energy": e0, "from_energy": hd_at_energy}
            title = (f"Conservative model: mirrored touchdown return map on the energy level "
                     f"E0 = {e0:.4g} J")
        else:
            where = {"slice_value": SLICE_HD}
            title = (f"Damped model: mirrored touchdown return map on the slice "
                     f"hd = {SLICE_HD:g} m/s")
        marks = [(r.q0, r.spectral_radius, f"{r.name} gait") for r in recs]
        try:
            field_ = vf(system, params, n=n, **where)
            figs[stem] = pvf(field_, fixed_points=marks, title=title)
        except Exception as exc:  # an optional hook: report, never hide
            notes.append(f"vector field ({variant}) failed: {type(exc).__name__}: {exc}")
    return figs, notes


def _bifurcation_figures(results: PaperResults) -> tuple[dict[str, Figure], list[str]]:
    """Fig. 7 from continuation branches through :mod:`edubot_opt.viz.branch`."""
    if not results.branches:
        if results.quick:  # quick mode computes no branch by design: nothing is missing
            return {}, []
        return {}, ["bifurcation diagram skipped: no continuation branch computed"]
    from edubot_opt.viz import branch as plots_branch

    fn = getattr(plots_branch, "plot_bifurcation", None)
    if not callable(fn):
        return {}, ["bifurcation diagram skipped: plots_branch has no plot_bifurcation"]
    try:
        labels = [getattr(b, "label", None) for b in results.branches]
        return {"fig7_bifurcation": fn(results.branches, labels=labels)}, []
    except Exception as exc:  # an optional hook: report, never hide
        return {}, [f"bifurcation diagram failed: {type(exc).__name__}: {exc}"]


# ------------------------------------------------------------------ summary
@dataclass
class FiguresResult:
    """What :func:`make_figures` wrote.

    Attributes
    ----------
    out_dir
        Output directory.
    files
        Figure stem -> written paths (PNG, PDF).
    summary
        Path of ``summary.md``.
    claims
        The claims table.
    results
        The :class:`~edubot_opt.paper.analysis.PaperResults` behind it.
    notes
        Skipped or failed figures (each one is something promised and missing).
    omitted
        What the mode leaves out by design (quick mode: the bifurcation diagram,
        which needs continuation branches).
    timings
        Seconds per stage (analysis and drawing).
    """

    out_dir: Path
    files: dict[str, list[Path]]
    summary: Path
    claims: list[Claim]
    results: PaperResults
    notes: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    omitted: list[str] = field(default_factory=list)


#: the diagram of a full run, kept beside the figures (a re-run resumes it)
DIAGRAM_FILE = "diagram_k1.json"


@functools.cache
def _DAMPED():
    """The damped model, for the names and units of a diagram's figures."""
    return edubot_model("damped")


#: figure stem -> caption in the summary
CAPTIONS = {
    "fig3_roll_height": "Fig. 3 (model part): roll and height over three strides of the "
                        "damped dominant gait and of the conservative gait",
    "fig4_vector_field_conservative": "Fig. 4: conservative vector field",
    "fig5_vector_field_damped": "Fig. 5: damped vector field",
    "fig6_perturbations": "Fig. 6: perturbations at touchdowns 20 and 40",
    "fig6_perturbations_other_phase": "Fig. 6, the other stride phase: the same kicks at "
                                      "touchdowns 21 and 41",
    "fig7_touchdown_state": "Fig. 7 (sweep): touchdown state of the dominant gait against k1",
    "fig7_bifurcation": "Fig. 7 (continuation): bifurcation diagram in k1",
    "fig8_roll_vs_k1": "Fig. 8: roll over a stride at several k1 and the largest roll",
    "fig7_diagram": "Fig. 7 (diagram): touchdown th and thd of every gait family against k1 "
                    "over [k1, k2] (stable solid, unstable dashed; special points and ends "
                    "marked; each family by its word and period)",
    "fig8_diagram_max_roll": "Fig. 8 (diagram): largest roll over the orbit of every gait "
                             "family against k1 over [k1, k2]",
    "fig9_leg_forces": "Fig. 9: individual leg forces (force-plate view); the short negative "
                       "forces before each liftoff are the model's: the leg leaves the ground "
                       "at its rest length (zero spring force) while still extending, so the "
                       "damper force B xd is negative there (not clipped; a unilateral liftoff, "
                       "edubot_model(liftoff='unilateral'), would end the stance at zero force)",
    "table1_comparison": "Table 1: model trend beside the robot measurements",
}


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def summary_markdown(results: PaperResults, claims: Sequence[Claim],
                     files: Mapping[str, Sequence[Path]], out_dir: Path,
                     notes: Sequence[str] = (), timings: Mapping[str, float] | None = None,
                     sources: Mapping[str, str] | None = None) -> str:
    """The one-page Markdown summary (claims table first)."""
    mode = "quick" if results.quick else "full"
    lines = [f"# EduBot paper reproduction: preset `{results.preset}` ({mode} run)", ""]
    lines += ["Every entry below is computed from the simulations and BVP solutions of this "
              "run (`edubot_opt.paper.analysis.evaluate_claims`); nothing is typed in.", ""]
    lines += ["## Claims", "", "| # | claim | verdict | evidence |", "| --- | --- | --- | --- |"]
    detailed = []
    for c in claims:
        first, *rest = str(c.evidence).split("\n")
        ev = _cell(first) + (f" (details: [claim ({c.key})](#evidence-of-claim-{c.key}))"
                             if rest else "")
        lines.append(f"| {c.key} | {_cell(c.statement)} | **{c.verdict}** | {ev} |")
        if rest:
            detailed.append((c, rest))
    for c, rest in detailed:
        lines += ["", f"### Evidence of claim ({c.key})", ""]
        for line in rest:
            depth = (len(line) - len(line.lstrip(" "))) // 2
            lines.append(f"{'  ' * depth}- {' '.join(line.split())}")
    lines += ["", "## Figures", ""]
    for stem, paths in files.items():
        links = " · ".join(f"[{p.suffix.lstrip('.')}]({os.path.relpath(p, out_dir)})"
                           for p in paths)
        lines.append(f"- {CAPTIONS.get(stem, stem)}: {links}")
    if not files:
        lines.append("- none written")
    lines += ["", "## Parameters", "", "| name | value | unit | source |",
              "| --- | --- | --- | --- |"]
    units = _param_units()
    for name, v in results.params.items():
        src = (sources or {}).get(name, "")
        if name in ("k1", "k2"):
            src = "paper: the simulations of Figs. 5-7 (set here)"
        unit = units.get(name, "") or "1"  # a unitless ratio (gamma)
        lines.append(f"| {name} | {v:.6g} | {unit} | {_cell(src)} |")
    if results.diagram is not None:
        d = results.diagram
        lines += ["", "## k1 -> k2", "",
                  f"Every gait family over k1 in [{d.lo:g}, {d.hi:g}] (`edubot-opt diagram`; "
                  f"{d.status}: {_cell(d.message)}):", ""]
        lines += [f"- {_cell(t)}" for t in family_lines(results)]
        lines += ["", "At k1 = k2:", ""] + [f"- {_cell(t)}" for t in fate_lines(results)]
    all_notes = list(results.notes) + list(notes)
    for k1, run in results.perturbations.items():
        all_notes += [f"perturbations at k1 = {k1:g}: {n}" for n in run.notes]
    if all_notes:
        lines += ["", "## Notes", ""] + [f"- {_cell(n)}" for n in all_notes]
    if timings:
        lines += ["", "## Timings", "", "| stage | seconds |", "| --- | --- |"]
        lines += [f"| {k} | {v:.1f} |" for k, v in timings.items()]
    return "\n".join(lines) + "\n"


def _write_text_atomic(path: Path, text: str) -> None:
    write_text_atomic(path, text)


def _force_trajectories(results: PaperResults) -> list[GaitTrajectory]:
    """The gait at the base ``k1`` and the stable one closest to ``k2``."""
    stable = {r.params["k1"] for r in results.sweep.found(stable_only=True)}
    keys = sorted(k for k in results.trajectories if k in stable)
    if not keys:
        return []
    chosen = [keys[0]] if keys[-1] == keys[0] else [keys[0], keys[-1]]
    return [results.trajectories[k] for k in chosen]


def make_figures(out_dir: str | os.PathLike, quick: bool = False, preset: str = "edubot-paper",
                 results: PaperResults | None = None, log=None,
                 formats: Sequence[str] = ("png", "pdf"), dpi: int = 150) -> FiguresResult:
    """Regenerate every figure and ``summary.md`` in ``out_dir``.

    Parameters
    ----------
    out_dir
        Output directory (created if missing).
    quick
        Coarser sweep, fewer seeds, no continuation and no diagram (for CI). A
        full run also computes the diagram over ``k1`` in ``[k1, k2]``, kept in
        ``out_dir/diagram_k1.json`` (a re-run resumes it), and draws Figs. 7
        and 8 from its branches (``fig7_diagram``, ``fig8_diagram_max_roll``)
        beside the sampled ones.
    preset
        Parameter preset name (default ``edubot-paper``, calibrated to the paper's
        claims; ``edubot``: the starting values of ``docs/model.md``); ``k1 = 1000``, ``k2 = 2000``
        N/m are set on top.
    results
        Precomputed :func:`~edubot_opt.paper.analysis.compute_results` output (skips the analysis).
    log
        Called with a progress line per stage.
    formats, dpi
        File formats and resolution of every figure.

    Returns
    -------
    FiguresResult
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if results is None:
        results = compute_results(preset, quick=quick, log=log,
                                  diagram_file=None if quick else out / DIAGRAM_FILE)
        timings["analysis (total)"] = time.perf_counter() - t0
    timings = {**results.timings, **timings}
    t1 = time.perf_counter()
    figs: dict[str, Figure] = {}
    notes: list[str] = []
    base = results.trajectories.get(results.params["k1"])
    fig3 = [(t, lab) for t, lab in (
        (base, f"damped dominant gait, k1 = {results.params['k1']:g} N/m"),
        (results.conservative_trajectory, "conservative gait at E0 (unstable)"))
        if t is not None]
    if fig3:
        figs["fig3_roll_height"] = plot_roll_height([t for t, _ in fig3],
                                                    [lab for _, lab in fig3])
    else:
        notes.append("Fig. 3 skipped: no gait found at the base parameters")
    vf_figs, vf_notes = _vector_field_figures(results, quick)
    figs.update(vf_figs)
    notes += vf_notes
    figs["fig6_perturbations"] = plot_perturbations(results.perturbations)
    if results.perturbations_shifted:
        figs["fig6_perturbations_other_phase"] = plot_perturbations(
            results.perturbations_shifted)
    if results.diagram is not None and results.diagram.branches:
        # full mode: Figs. 7 and 8 from every family over the whole range
        figs["fig7_diagram"] = plot_diagram_states(results.diagram, ("th", "thd"), _DAMPED())
    figs["fig7_touchdown_state"] = plot_touchdown_state(results.sweep)
    bf_figs, bf_notes = _bifurcation_figures(results)
    figs.update(bf_figs)
    notes += bf_notes
    if results.diagram is not None and results.diagram.branches:
        figs["fig8_diagram_max_roll"] = plot_diagram_max_roll(results.diagram, system=_DAMPED())
    figs["fig8_roll_vs_k1"] = plot_roll_vs_k1(results.trajectories, results.sweep,
                                              results.branches)
    figs["fig9_leg_forces"] = plot_leg_forces(_force_trajectories(results))
    try:
        table = load_table1()
    except (OSError, ValueError, KeyError) as exc:
        notes.append(f"Table 1 comparison skipped: {exc}")
    else:
        figs["table1_comparison"] = plot_table1_comparison(results.sweep, table,
                                                           results.params["k2"])
    files = {stem: save_figure(fig, out / stem, formats=tuple(formats), dpi=dpi)
             for stem, fig in figs.items()}
    timings["figures"] = time.perf_counter() - t1
    claims = evaluate_claims(results)
    sources = {}
    if isinstance(preset, str):
        from edubot_opt.model.presets import get_preset

        pr = get_preset(preset)
        sources = {n: pr.source(n) for n in results.params}
    omitted = (["bifurcation diagram (quick mode computes no continuation branch)"]
               if results.quick and not results.branches else [])
    summary = out / "summary.md"
    _write_text_atomic(summary, summary_markdown(
        results, claims, files, out, notes + [f"left out by design: {o}" for o in omitted],
        timings, sources))
    return FiguresResult(out, files, summary, claims, results, notes, timings, omitted)
