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
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from edubot_opt.core.files import write_atomic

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

#: state order of the EduBot touchdown state, used when a branch carries no system
_DEFAULT_STATES = ("h", "hd", "th", "thd")

_UNITS = {"h": "m", "hd": "m/s", "th": "rad", "thd": "rad/s"}
_PARAM_UNITS = {"k1": "N/m", "k2": "N/m", "B1": "N s/m", "B2": "N s/m", "M": "kg",
                "J": "kg m^2", "w": "m", "l0": "m", "g": "m/s^2", "gamma": "",
                "energy": "J"}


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


def _state_names(branch) -> tuple[str, ...]:
    for p in branch.points:
        sol = getattr(p, "solution", None)
        if sol is not None:
            return tuple(sol.system.state_names)
    return _DEFAULT_STATES


def _param_label(branch) -> str:
    name = branch.param
    unit = _PARAM_UNITS.get(name, "")
    for p in branch.points:
        sol = getattr(p, "solution", None)
        if sol is not None and name != "energy":
            try:
                unit = sol.system.parameter(name).unit
            except Exception:  # noqa: BLE001 - fall back to the table
                pass
            break
    return f"{name} [{unit}]" if unit else name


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
        marker, short, text = SPECIAL_MARKERS[sp.type]
        ax.plot([sp.param], [v], linestyle="none", marker=marker, markersize=8,
                markerfacecolor="white", markeredgecolor=color, markeredgewidth=1.6, zorder=5)
        seen.add(sp.type)
        if labels is not None:
            labels.append((sp.param, v, f"{short} {sp.param:.6g}", color))


def _write_labels(ax: Axes, labels: list) -> None:
    """Write the special-point labels; labels of nearby points are stacked, not overlapped.

    Points closer than 8 % of the parameter axis and 15 % of the value axis form
    a group; its labels sit one above the other over the group's highest marker.
    """
    if not labels:
        return
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    near_x, near_y = 0.08 * abs(x1 - x0), 0.15 * abs(y1 - y0)
    groups: list[list] = []
    for lab in sorted(labels, key=lambda r: r[0]):
        for group in groups:
            if any(abs(lab[0] - g[0]) <= near_x and abs(lab[1] - g[1]) <= near_y
                   for g in group):
                group.append(lab)
                break
        else:
            groups.append([lab])
    for group in groups:
        top = max(v for _, v, _, _ in group)
        for level, (mu, _, text, color) in enumerate(group):
            ax.annotate(text, (mu, top), xytext=(-8, 9 + 12 * level), textcoords="offset points",
                        fontsize=8, color=color, ha="right", va="bottom",
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none",
                              "alpha": 0.75})


def _legend(ax: Axes, seen: set, names: list, colors: list) -> None:
    """Legend: one solid line per labelled branch, the line styles, the special points."""
    handles = [Line2D([], [], color=c, linestyle="-", linewidth=1.6)
               for n, c in zip(names, colors, strict=True) if n]
    labels = [n for n in names if n]
    handles += [Line2D([], [], color="0.3", linestyle="-"),
                Line2D([], [], color="0.3", linestyle="--")]
    labels += ["stable", "unstable"]
    for typ, (marker, short, text) in SPECIAL_MARKERS.items():
        if typ in seen:
            handles.append(Line2D([], [], linestyle="none", marker=marker, markersize=7,
                                  markerfacecolor="white", markeredgecolor="0.3"))
            labels.append(f"{short}: {text}")
    ax.legend(handles, labels, fontsize=8, loc="best", framealpha=0.85)


def _new_axes(n: int, ax, height: float = 2.8) -> tuple[Figure, list[Axes]]:
    if ax is None:
        fig = Figure(figsize=(7.0, 1.2 + height * n), layout="constrained")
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
                     annotate: bool = True) -> Figure:
    """Touchdown roll angle and roll rate against the parameter (the paper's Fig. 7).

    Parameters
    ----------
    branch
        A :class:`~edubot_opt.continuation.engine.Branch` or a sequence of them.
    ax
        Two axes (``th``, then ``thd``) to draw into; by default a new figure.
    labels
        Legend label of each branch (default: the branch's ``label`` attribute, if any).
    annotate
        Write the type and parameter value next to every special point.
    """
    branches = _branches(branch)
    names = _labels(branches, labels)
    fig, axes = _new_axes(2, ax)
    seen: set = set()
    pending: dict[str, list] = {"th": [], "thd": []}
    for b, lab, color in zip(branches, names, _colors(len(branches)), strict=True):
        states = _state_names(b)
        if not b.points:
            continue
        for a, state in zip(axes, ("th", "thd"), strict=True):
            k = states.index(state)
            mu, y, stable = _curve(b, lambda pt, k=k: pt.z0[k])
            _draw_branch(a, mu, y, stable, color, lab)
            _mark_specials(a, b, lambda pt, k=k: pt.z0[k], color, seen,
                           pending[state] if annotate else None)
    for a, state in zip(axes, ("th", "thd"), strict=True):
        a.set_ylabel(f"touchdown {state} [{_UNITS[state]}]")
        a.grid(True, alpha=0.3)
        a.margins(x=0.04, y=0.16)  # room for the special-point labels
        _write_labels(a, pending[state])
    axes[0].axhline(0.0, color="0.5", linewidth=0.8)
    axes[-1].set_xlabel(_param_label(branches[0]))
    axes[0].set_title(f"Touchdown roll state, {_title(branches)}")
    _legend(axes[0], seen, names, _colors(len(branches)))
    return fig


def plot_spectral_radius(branch, ax=None, labels: Sequence[str] | None = None,
                         annotate: bool = True) -> Figure:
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
    a.set_xlabel(_param_label(branches[0]))
    a.set_title(f"Largest |multiplier|, {_title(branches)}")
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
                  annotate: bool = True) -> Figure:
    """Largest ``|th|`` over the orbit (degrees) against the parameter.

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
        deg = np.degrees([p.measures["max_abs_th"] for p in pts])
        stable = np.array([bool(p.stable) for p in pts])
        _draw_branch(a, mu, deg, stable, color, lab)
        # special points carry no measures: place markers on the curve by interpolation
        order = np.argsort(mu)

        def interp(pt, mu=mu[order], deg=deg[order]):
            return float(np.interp(pt.param, mu, deg)) if mu[0] <= pt.param <= mu[-1] \
                else math.nan

        _mark_specials(a, b, interp, color, seen, pending if annotate else None)
    if not any_data:
        a.text(0.5, 0.5, "no orbit measures recorded (max_abs_th)", ha="center",
               va="center", transform=a.transAxes, color="0.4")
    a.set_ylabel("max |th| over the orbit [deg]")
    a.set_xlabel(_param_label(branches[0]))
    a.set_title(f"Largest roll angle, {_title(branches)}")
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
