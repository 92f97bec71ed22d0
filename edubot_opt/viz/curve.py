"""Two-parameter curves (folds, period doublings, Neimark-Sacker points, sequence boundaries).

:func:`plot_curves` draws curves of :func:`~edubot_opt.continuation.curve.continue_curve`
in their parameter plane, ``param`` on the x axis and ``param2`` on the y axis
(``x=``, ``y=`` choose), one colour per kind of curve, the codimension-two and
end points marked. Given a two-parameter sweep (``sweep=``, the dataset of
:func:`~edubot_opt.study.sweep.load_sweep`) that sweeps the same two parameters,
the curves are drawn over its stability map
(:func:`~edubot_opt.viz.sweep.plot_stability_map`): a boundary curve should run
along the border of the map's stable region. :func:`save_curve_figure` writes the
figure as PNG and PDF atomically. Figures are built without ``pyplot``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from edubot_opt.viz.branch import save_figure

__all__ = ["plot_curves", "save_curve_figure", "CURVE_STYLES", "CURVE_POINT_MARKERS"]

#: colour and legend text of each kind of curve (``Curve.kind`` values)
CURVE_STYLES: dict[str, tuple[str, str]] = {
    "fold": ("tab:blue", "fold curve"),
    "pd": ("tab:red", "period-doubling curve"),
    "ns": ("tab:green", "Neimark-Sacker curve"),
    "sequence": ("tab:orange", "event-sequence boundary"),
}

#: marker and legend text of the special points of a curve (other types: a plain dot)
CURVE_POINT_MARKERS: dict[str, tuple[str, str]] = {
    "fold_flip": ("P", "fold-flip"),
    "resonance_1_1": ("s", "1:1 resonance"),
    "resonance_1_2": ("D", "1:2 resonance"),
    "resonance_1_3": ("^", "1:3 resonance"),
    "resonance_1_4": ("v", "1:4 resonance"),
    "sequence_boundary": ("X", "meets an event-sequence boundary"),
    "end": ("o", "end of the curve"),
    "user": ("*", "point at a requested value (--values)"),
}


def _kind(curve) -> str:
    kind = curve.kind
    return str(getattr(kind, "value", kind))


def _values(curve, x: str, y: str) -> tuple[np.ndarray, np.ndarray]:
    """The points of ``curve`` as ``(x values, y values)``."""
    first = np.array([float(p.param) for p in curve.points])
    second = np.array([float(p.param2) for p in curve.points])
    if (x, y) == (curve.param, curve.param2):
        return first, second
    if (x, y) == (curve.param2, curve.param):
        return second, first
    raise ValueError(f"a curve in ({curve.param}, {curve.param2}) cannot be drawn on axes "
                     f"({x}, {y})")


def _special_xy(curve, sp, x: str) -> tuple[float, float] | None:
    """Where special point ``sp`` lies in the plane, or ``None`` if it does not say."""
    first = float(sp.param)
    if sp.point is not None and hasattr(sp.point, "param2"):
        second = float(sp.point.param2)
    else:
        second = sp.info.get("param2") if isinstance(sp.info, dict) else None
        if second is None:
            return None
        second = float(second)
    if not (math.isfinite(first) and math.isfinite(second)):
        return None
    return (first, second) if x == curve.param else (second, first)


def plot_curves(curves, labels: Sequence[str] | None = None, sweep=None, x: str | None = None,
                y: str | None = None, ax: Axes | None = None,
                units: Mapping[str, str] | None = None) -> Figure:
    """Curves in their parameter plane, over a sweep's stability map if one is given.

    Parameters
    ----------
    curves
        A :class:`~edubot_opt.continuation.curve.Curve` or a sequence of them, all
        in the same two parameters (either order).
    labels
        Legend label of each curve (default: its kind and status).
    sweep
        A two-parameter sweep dataset of the same two parameters, drawn below.
    x, y
        Parameters on the axes (default: the first curve's ``param`` and
        ``param2``, or the sweep's order when a sweep is given).
    ax
        Axes to draw into (default: a new figure).
    units
        Units of the parameters for the axis labels without a sweep (a sweep's
        own units label its axes).

    Returns
    -------
    Figure

    Raises
    ------
    ValueError
        No curves, curves in other parameters than each other or the sweep, or
        a number of labels that is not the number of curves.
    """
    curves = list(curves) if isinstance(curves, (list, tuple)) else [curves]
    if not curves:
        raise ValueError("plot_curves needs at least one curve")
    if labels is not None and len(labels) != len(curves):
        raise ValueError(f"{len(labels)} labels for {len(curves)} curves")
    pair = {curves[0].param, curves[0].param2}
    for k, c in enumerate(curves):
        if {c.param, c.param2} != pair:
            raise ValueError(f"curve {k} is in ({c.param}, {c.param2}), curve 0 in "
                             f"({curves[0].param}, {curves[0].param2})")
    own = ax is None
    if sweep is not None:
        from edubot_opt.viz.sweep import plot_stability_map

        dims = [str(d) for d in sweep["status"].dims]
        if set(dims) != pair:
            raise ValueError(f"the sweep is over ({', '.join(dims)}), the curves in "
                             f"({curves[0].param}, {curves[0].param2})")
        x = x or dims[0]
        y = y or (dims[1] if dims[1] != x else dims[0])
        if own:
            fig = Figure(figsize=(6.4, 5.6), layout="constrained")
            ax = fig.add_subplot(1, 1, 1)
        fig = plot_stability_map(sweep, x=x, y=y, ax=ax)
        old = ax.get_legend()
        handles = list(old.legend_handles) if old is not None else []
        if old is not None:
            old.remove()
    else:
        x = x or curves[0].param
        y = y or (curves[0].param2 if x == curves[0].param else curves[0].param)
        if own:
            fig = Figure(figsize=(6.4, 5.0), layout="constrained")
            ax = fig.add_subplot(1, 1, 1)
        else:
            fig = ax.figure
        handles = []
        units = dict(units or {})
        ax.set_xlabel(f"{x} [{units[x]}]" if units.get(x) else x)
        ax.set_ylabel(f"{y} [{units[y]}]" if units.get(y) else y)
        ax.grid(True, alpha=0.3)
    seen: set[str] = set()
    used_colours: dict[str, int] = {}
    for k, c in enumerate(curves):
        kind = _kind(c)
        colour, text = CURVE_STYLES.get(kind, (f"C{k % 10}", f"{kind} curve"))
        n = used_colours.get(colour, 0)
        used_colours[colour] = n + 1
        xs, ys = _values(c, x, y)
        style = ("-", "--", ":", "-.")[n % 4]
        ax.plot(xs, ys, color=colour, linestyle=style, linewidth=2.0, marker="." if
                len(xs) < 40 else None, markersize=4, zorder=6)
        label = labels[k] if labels is not None else (
            f"{text} ({len(xs)} points, {getattr(c.status, 'value', c.status)})")
        handles.append(Line2D([], [], color=colour, linestyle=style, linewidth=2.0,
                              label=label))
        for sp in c.special_points:
            at = _special_xy(c, sp, x)
            if at is None:
                continue
            marker, what = CURVE_POINT_MARKERS.get(sp.type, (".", sp.type.replace("_", " ")))
            ax.plot([at[0]], [at[1]], linestyle="none", marker=marker, markersize=9,
                    markerfacecolor="white", markeredgecolor=colour, markeredgewidth=1.6,
                    zorder=7)
            if sp.type not in seen:
                seen.add(sp.type)
                handles.append(Line2D([], [], linestyle="none", marker=marker,
                                      markerfacecolor="white", markeredgecolor="k",
                                      label=what))
    if sweep is not None:  # the map's frame, widened to show the whole of every curve
        allx = np.concatenate([_values(c, x, y)[0] for c in curves] + [np.array(ax.get_xlim())])
        ally = np.concatenate([_values(c, x, y)[1] for c in curves] + [np.array(ax.get_ylim())])
        for v, setter in ((allx, ax.set_xlim), (ally, ax.set_ylim)):
            lo, hi = float(np.nanmin(v)), float(np.nanmax(v))
            pad = 0.02 * (hi - lo)  # the markers at the ends are not cut in half
            setter(lo - pad, hi + pad)
    else:
        ax.set_title(f"Two-parameter curves: {curves[0].model}", fontsize=10)
        ax.margins(0.05)
    if own:
        fig.legend(handles=handles, fontsize=7, loc="outside lower center", ncols=2,
                   frameon=False)
    else:
        ax.legend(handles=handles, fontsize=7, loc="best", framealpha=0.85)
    return fig


def save_curve_figure(curves, path_stem: str | os.PathLike, labels: Sequence[str] | None = None,
                      sweep=None, units: Mapping[str, str] | None = None) -> list[Path]:
    """Write :func:`plot_curves` to ``STEM_curve.png`` and ``STEM_curve.pdf``; returns the paths."""
    fig = plot_curves(curves, labels=labels, sweep=sweep, units=units)
    return save_figure(fig, f"{path_stem}_curve")
