"""Figures of continued branches: bifurcation diagram, spectral radius, largest roll.

Every function takes one :class:`~edubot_opt.continuation.engine.Branch` or several
(e.g. the dominant and the suppressed gait on one figure), draws stable parts
of a branch solid and unstable parts dashed, marks the located special points
(fold, period doubling, Neimark-Sacker, branch point, sequence change) with
labelled markers, and returns a :class:`matplotlib.figure.Figure`.

Figures are built with :class:`matplotlib.figure.Figure` and never through
``pyplot``, so they work under any backend (Agg included, no display needed)
and leave no global figure state behind. :func:`save_figure` writes a figure
as PNG and PDF atomically.

Only what a branch loaded from a file still has is used: each point's
``param``, ``z0``, ``stable``, ``spectral_radius`` and ``measures``, and each
special point's ``type``, ``param`` and ``point``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from edubot_opt.core.errors import EdubotOptError
from edubot_opt.core.files import write_atomic
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.model.registry import model_from_info

__all__ = ["plot_bifurcation", "plot_spectral_radius", "plot_max_roll", "save_figure",
           "SPECIAL_MARKERS"]

#: marker, short label and legend text of each special-point type
SPECIAL_MARKERS: dict[str, tuple[str, str, str]] = {
    "fold": ("s", "F", "fold"),
    "period_doubling": ("D", "PD", "period doubling"),
    "neimark_sacker": ("^", "NS", "Neimark-Sacker"),
    "branch_point": ("v", "BP", "branch point"),
    "sequence_change": ("X", "SC", "sequence change"),
}

@dataclass(frozen=True)
class _ModelView:
    """What the plots need of a branch's model: state names and units, parameter units."""

    states: tuple[str, ...]
    state_units: dict[str, str]
    param_units: dict[str, str]

    def state_label(self, name: str) -> str:
        unit = self.state_units.get(name, "")
        return f"{name} [{unit}]" if unit else name

    def param_label(self, name: str) -> str:
        unit = self.param_units.get(name, "")
        return f"{name} [{unit}]" if unit else name


def _view_of_system(system: HybridSystem) -> _ModelView:
    return _ModelView(tuple(system.state_names), {s.name: s.unit for s in system.states},
                      {q.name: q.unit for q in system.parameters})


def _model_view(branch, system: HybridSystem | None = None) -> _ModelView:
    """Names and units of ``branch``'s model, from the best source there is.

    In order: ``system`` (given by the caller), a point's solution, the model
    record of a branch loaded from a file (the model rebuilt from it for the
    units; its stored state names if that fails), and last the state count of
    the points (names ``x1, x2, ...``, no units). Never a table of one model.
    """
    if system is None:
        for p in branch.points:
            sol = getattr(p, "solution", None)
            if sol is not None:
                system = sol.system
                break
    if system is not None:
        return _view_of_system(system)
    record = (getattr(branch, "stored", None) or {}).get("model")
    if isinstance(record, Mapping):
        try:
            return _view_of_system(model_from_info(record.get("info", {}), name=branch.model))
        except (EdubotOptError, TypeError, ValueError, KeyError):
            names = record.get("state_names")
            if isinstance(names, list) and all(isinstance(n, str) for n in names):
                return _ModelView(tuple(names), {}, {})
    nx = max((len(p.z0) for p in branch.points), default=0)
    return _ModelView(tuple(f"x{i + 1}" for i in range(nx)), {}, {})


# ----------------------------------------------------------------- helpers
def _branches(branch) -> list:
    if isinstance(branch, (list, tuple)):
        out = list(branch)
    else:
        out = [branch]
    if not out:
        raise ValueError("no branch to plot")
    return out


def _labels(branches: list, labels: Sequence[str] | None) -> list[str | None]:
    if labels is None:
        return [getattr(b, "label", None) for b in branches]
    labels = list(labels)
    if len(labels) != len(branches):
        raise ValueError(f"{len(labels)} labels for {len(branches)} branches")
    return labels


def _runs(mu: np.ndarray, y: np.ndarray, stable: np.ndarray):
    """Split a polyline into runs of equal stability; neighbouring runs share an end point.

    The shared point is the last point of the earlier run, so the curve has no
    gaps; the segment out of it is drawn in the style of the run it starts.
    """
    n = len(mu)
    if n == 0:
        return []
    runs = []
    start, style = 0, bool(stable[0])
    for i in range(1, n):
        if bool(stable[i]) != style:
            runs.append((mu[start:i], y[start:i], style))
            start, style = i - 1, bool(stable[i])
    runs.append((mu[start:], y[start:], style))
    return runs


#: special points that lie on the branch and join the curve (the end point too)
_ON_CURVE = ("fold", "period_doubling", "neimark_sacker", "branch_point", "sequence_change",
             "stability_change")


def _curve(branch, value: Callable):
    """Parameter, value and stability along ``branch``, the located special points included.

    A special point goes between the two consecutive branch points whose
    parameter values bracket it (the pair nearest it in the plotted value when
    several do, e.g. around a fold), or before the first / after the last point
    when none does (a branch that ends at a located sequence change). It takes
    the stability of the point before it, so the style changes there.
    """
    pts = list(branch.points)
    mu = [float(p.param) for p in pts]
    y = [float(value(p)) for p in pts]
    st = [bool(p.stable) for p in pts]
    extra: list[tuple[float, float, float]] = []  # (position, mu, y)
    done: list[float] = []
    for sp in branch.special_points:
        if sp.type not in _ON_CURVE or sp.point is None:
            continue
        v = _special_value(sp, value)
        if v is None or any(abs(sp.param - d) <= 1e-9 * max(1.0, abs(d)) for d in done):
            continue
        done.append(sp.param)
        best = None
        for i in range(len(mu) - 1):
            if (mu[i] - sp.param) * (mu[i + 1] - sp.param) <= 0:
                d = min(abs(y[i] - v), abs(y[i + 1] - v))
                if best is None or d < best[0]:
                    span = mu[i + 1] - mu[i]
                    frac = 0.5 if span == 0 else (sp.param - mu[i]) / span
                    best = (d, i + min(max(frac, 1e-6), 1 - 1e-6))
        if best is not None:
            pos = best[1]
        elif mu and abs(sp.param - mu[-1]) <= abs(sp.param - mu[0]):
            pos = len(mu) - 0.5
        else:
            pos = -0.5
        extra.append((pos, sp.param, v))
    rows = [(float(i), m, v, s) for i, (m, v, s) in enumerate(zip(mu, y, st, strict=True))]
    for pos, m, v in extra:
        before = st[min(max(int(math.floor(pos)), 0), len(st) - 1)] if st else True
        rows.append((pos, m, v, before))
    rows.sort(key=lambda r: r[0])
    return (np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
            np.array([r[3] for r in rows], dtype=bool))


def _draw_branch(ax: Axes, mu, y, stable, color, label) -> None:
    first = True
    for m, v, st in _runs(np.asarray(mu), np.asarray(y), np.asarray(stable)):
        if len(m) < 2 and len(mu) > 1:
            continue  # a lone shared point: the next run draws the segment out of it
        ax.plot(m, v, color=color, linestyle="-" if st else "--", linewidth=1.6,
                marker="." if len(mu) == 1 else None, label=label if first else None)
        first = False  # the legend entry of the branch is made by _legend


def _special_value(sp, value: Callable) -> float | None:
    pt = sp.point
    if pt is None:
        return None
    try:
        v = float(value(pt))
    except (KeyError, IndexError, TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _mark_specials(ax: Axes, branch, value: Callable, color, seen: set,
                   labels: list | None) -> None:
    """Marker at every special point of ``branch``; its text label goes to ``labels``."""
    for sp in branch.special_points:
        if sp.type not in SPECIAL_MARKERS:
            continue
        v = _special_value(sp, value)
        if v is None:
            continue
        marker, _, text = SPECIAL_MARKERS[sp.type]
        ax.plot([sp.param], [v], linestyle="none", marker=marker, markersize=8,
                markerfacecolor="white", markeredgecolor=color, markeredgewidth=1.6, zorder=5)
        seen.add(sp.type)
        if labels is not None:
            labels.append((sp.param, v, f"{text} at {branch.param} = {sp.param:.6g}", color))


def _write_labels(ax: Axes, labels: list, fontsize: float = 7.5) -> None:
    """Write the special-point labels inside the axes, none on top of another.

    Each label goes beside its marker (to the right in the left half of the
    axes, to the left in the right half), above or below it, moved further up
    or down in steps of one line until it overlaps no label placed before and
    lies inside the frame; a thin leader line ties it to its marker. Sizes are
    estimated from the font size (no renderer needed).
    """
    if not labels:
        return
    ax.get_xlim(), ax.get_ylim()  # settle the autoscaled limits before transforming
    frame = ax.bbox
    to_px = ax.figure.dpi / 72.0
    h = 1.35 * fontsize * to_px
    gap = 6 * to_px
    placed: list[tuple[float, float, float, float]] = []

    def free(box) -> bool:
        x0, y0, x1, y1 = box
        inside = frame.x0 <= x0 and x1 <= frame.x1 and frame.y0 <= y0 and y1 <= frame.y1
        return inside and all(x1 <= b[0] or b[2] <= x0 or y1 <= b[1] or b[3] <= y0
                              for b in placed)

    for mu, v, text, color in sorted(labels, key=lambda r: -r[1]):
        px, py = ax.transData.transform((mu, v))
        w = 0.6 * fontsize * to_px * len(text) + 4 * to_px
        x0 = px + gap if px < 0.5 * (frame.x0 + frame.x1) else px - gap - w
        x0 = min(max(x0, frame.x0 + 1), frame.x1 - w - 1)
        tries = [py + gap, py - gap - h]
        for k in range(1, 40):
            tries += [py + gap + k * h, py - gap - h - k * h]
        y0 = next((y for y in tries if free((x0, y, x0 + w, y + h))), tries[0])
        placed.append((x0, y0, x0 + w, y0 + h))
        ax.annotate(text, (mu, v), xytext=((x0 - px) / to_px, (y0 - py) / to_px),
                    textcoords="offset points", fontsize=fontsize, color=color, ha="left",
                    va="bottom", annotation_clip=False,
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none",
                          "alpha": 0.8},
                    arrowprops={"arrowstyle": "-", "color": color, "lw": 0.6,
                                "shrinkA": 0, "shrinkB": 5})


def _legend(ax: Axes, seen: set, names: list, colors: list) -> None:
    """Legend outside the data, right of the axes: branches, line styles, special points."""
    handles = [Line2D([], [], color=c, linestyle="-", linewidth=1.6)
               for n, c in zip(names, colors, strict=True) if n]
    labels = [n for n in names if n]
    handles += [Line2D([], [], color="0.3", linestyle="-"),
                Line2D([], [], color="0.3", linestyle="--")]
    labels += ["stable", "unstable"]
    for typ, (marker, _, text) in SPECIAL_MARKERS.items():
        if typ in seen:
            handles.append(Line2D([], [], linestyle="none", marker=marker, markersize=7,
                                  markerfacecolor="white", markeredgecolor="0.3"))
            labels.append(text)
    ax.legend(handles, labels, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0, frameon=False)


def _new_axes(n: int, ax, height: float = 2.8) -> tuple[Figure, list[Axes]]:
    if ax is None:
        fig = Figure(figsize=(8.6, 1.2 + height * n), layout="constrained")
        axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0].tolist()
        return fig, axes
    axes = list(ax) if isinstance(ax, (list, tuple, np.ndarray)) else [ax]
    if len(axes) != n:
        raise ValueError(f"expected {n} axes, got {len(axes)}")
    return axes[0].figure, axes


def _colors(n: int) -> list[str]:
    return [f"C{i % 10}" for i in range(n)]


def _title(branches: list) -> str:
    params = sorted({b.param for b in branches})
    return f"continuation in {', '.join(params)}"


# ----------------------------------------------------------------- figures
def plot_bifurcation(branch, ax=None, labels: Sequence[str] | None = None,
                     annotate: bool = True, states: Sequence[str] | None = None,
                     system: HybridSystem | None = None) -> Figure:
    """Two section states against the parameter (EduBot: roll and roll rate, Fig. 7).

    Parameters
    ----------
    branch
        A :class:`~edubot_opt.continuation.engine.Branch` or a sequence of them.
    ax
        Two axes to draw into; by default a new figure.
    labels
        Legend label of each branch (default: the branch's ``label`` attribute, if any).
    annotate
        Write the type and parameter value next to every special point.
    states
        The two states plotted (default: the model's last two; EduBot ``th, thd``).
    system
        The model, for names and units, when the branch carries no solution
        and was not loaded from a file (see :func:`_model_view`).
    """
    branches = _branches(branch)
    names = _labels(branches, labels)
    fig, axes = _new_axes(2, ax)
    view = _model_view(branches[0], system)
    shown = tuple(states) if states is not None else view.states[-2:]
    if len(shown) != 2 or any(s not in view.states for s in shown):
        raise ValueError(f"states = {tuple(shown)!r}: give two of the model's states "
                         f"{view.states}")
    seen: set = set()
    pending: dict[str, list] = {s: [] for s in shown}
    for b, lab, color in zip(branches, names, _colors(len(branches)), strict=True):
        if not b.points:
            continue
        bview = view if b is branches[0] else _model_view(b, system)
        for a, state in zip(axes, shown, strict=True):
            k = bview.states.index(state)
            mu, y, stable = _curve(b, lambda pt, k=k: pt.z0[k])
            _draw_branch(a, mu, y, stable, color, lab)
            _mark_specials(a, b, lambda pt, k=k: pt.z0[k], color, seen,
                           pending[state] if annotate else None)
    for a, state in zip(axes, shown, strict=True):
        a.set_ylabel(f"section {view.state_label(state)}")
        a.grid(True, alpha=0.3)
        a.margins(x=0.04, y=0.16)  # room for the special-point labels
        _write_labels(a, pending[state])
    axes[0].axhline(0.0, color="0.5", linewidth=0.8)
    axes[-1].set_xlabel(view.param_label(branches[0].param))
    axes[0].set_title(f"Section state at each gait, {_title(branches)}", fontsize=10)
    _legend(axes[0], seen, names, _colors(len(branches)))
    return fig


def plot_spectral_radius(branch, ax=None, labels: Sequence[str] | None = None,
                         annotate: bool = True, system: HybridSystem | None = None) -> Figure:
    """Spectral radius of the half-stride multipliers against the parameter (1 dotted)."""
    branches = _branches(branch)
    names = _labels(branches, labels)
    fig, (a,) = _new_axes(1, ax, height=3.4)
    seen: set = set()
    pending: list = []
    for b, lab, color in zip(branches, names, _colors(len(branches)), strict=True):
        if not b.points:
            continue
        mu, rho, stable = _curve(b, _rho_of)
        _draw_branch(a, mu, rho, stable, color, lab)
        _mark_specials(a, b, _rho_of, color, seen, pending if annotate else None)
    a.axhline(1.0, color="0.4", linewidth=0.9, linestyle=":")
    a.set_ylabel("spectral radius (half stride)")
    a.set_xlabel(_model_view(branches[0], system).param_label(branches[0].param))
    a.set_title(f"Largest |multiplier|, {_title(branches)}", fontsize=10)
    a.grid(True, alpha=0.3)
    a.margins(x=0.04, y=0.1)
    _write_labels(a, pending)
    _legend(a, seen, names, _colors(len(branches)))
    return fig


def _rho_of(pt) -> float:
    rho = getattr(pt, "spectral_radius", math.nan)
    if rho is None or not math.isfinite(rho):
        rho = float(np.max(np.abs(np.asarray(pt.multipliers))))
    return rho


def plot_max_roll(branch, ax=None, labels: Sequence[str] | None = None,
                  annotate: bool = True, system: HybridSystem | None = None) -> Figure:
    """Largest ``|th|`` over the orbit (rad) against the parameter.

    Uses ``BranchPoint.measures['max_abs_th']`` (recorded when the branch was
    continued with ``measures=True``); points without it are left out, and a
    note says so if no point has it.
    """
    branches = _branches(branch)
    names = _labels(branches, labels)
    fig, (a,) = _new_axes(1, ax, height=3.4)
    seen: set = set()
    pending: list = []
    any_data = False
    for b, lab, color in zip(branches, names, _colors(len(branches)), strict=True):
        pts = [p for p in b.points if "max_abs_th" in (p.measures or {})]
        if not pts:
            continue
        any_data = True
        mu = np.array([p.param for p in pts])
        roll = np.array([p.measures["max_abs_th"] for p in pts], float)
        stable = np.array([bool(p.stable) for p in pts])
        _draw_branch(a, mu, roll, stable, color, lab)
        # special points carry no measures: place markers on the curve by interpolation
        order = np.argsort(mu)

        def interp(pt, mu=mu[order], roll=roll[order]):
            return float(np.interp(pt.param, mu, roll)) if mu[0] <= pt.param <= mu[-1] \
                else math.nan

        _mark_specials(a, b, interp, color, seen, pending if annotate else None)
    if not any_data:
        a.text(0.5, 0.5, "no orbit measures recorded (max_abs_th)", ha="center",
               va="center", transform=a.transAxes, color="0.4")
    view = _model_view(branches[0], system)
    unit = view.state_units.get("th", "")
    a.set_ylabel(f"max |th| over the orbit [{unit}]" if unit else "max |th| over the orbit")
    a.set_xlabel(view.param_label(branches[0].param))
    a.set_title(f"Largest roll angle, {_title(branches)}", fontsize=10)
    a.grid(True, alpha=0.3)
    a.margins(x=0.04, y=0.1)
    _write_labels(a, pending)
    _legend(a, seen, names, _colors(len(branches)))
    return fig


# ----------------------------------------------------------------- output
def save_figure(fig: Figure, path_stem: str | os.PathLike, formats=("png", "pdf"),
                dpi: int = 150) -> list[Path]:
    """Write ``fig`` to ``path_stem.png`` and ``path_stem.pdf``; returns the paths.

    Each file is written to a temporary file in the same directory and moved
    into place with :func:`os.replace`, so a reader never sees a partial file.
    Missing parent directories are created.
    """
    stem = Path(path_stem)
    if stem.suffix.lower().lstrip(".") in formats:
        stem = stem.with_suffix("")
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for fmt in formats:
        target = stem.parent / f"{stem.name}.{fmt}"
        write_atomic(target, lambda fh, fmt=fmt: fig.savefig(fh, format=fmt, dpi=dpi),
                     binary=True)
        out.append(target)
    return out
