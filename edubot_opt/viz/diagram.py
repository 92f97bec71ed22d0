"""Figures of a diagram (:class:`~edubot_opt.study.diagram.Diagram`): every family at once.

:func:`plot_diagram` draws one touchdown coordinate of every family against
the parameter (stable solid, unstable dashed, special points and the ends of
every half marked, each family labelled by its word and period);
:func:`plot_diagram_max_roll` the largest roll over the orbit. They are the
raw material of the paper's Fig. 7 and Fig. 8. An orbit found by a point search
(the symmetric hop at ``k1 = k2``) is a star at its value in :func:`plot_diagram`.
Figures are built without
``pyplot`` (see :mod:`edubot_opt.viz.branch`, whose drawing helpers they share).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.study.diagram import Diagram
from edubot_opt.viz.branch import (
    SPECIAL_MARKERS,
    _colors,
    _curve,
    _draw_branch,
    _mark_specials,
    _model_view,
    _new_axes,
)

__all__ = ["plot_diagram", "plot_diagram_max_roll", "plot_diagram_states"]

#: marker of the end of a half (where it left the range, joined a family or ended)
END_MARKER = "o"
#: marker of an orbit found by a point search (the symmetric hop at k1 = k2)
SEARCH_MARKER = "*"


def _halves(diagram: Diagram):
    for fam, color in zip(diagram.branches, _colors(len(diagram.branches)), strict=True):
        yield fam, color, [h for h in fam.halves.values() if h.points]


def _label_at(ax, fam, value, color) -> None:
    pts = fam.points
    if not pts:
        return
    p = pts[len(pts) // 2]
    v = value(p)
    if v is None or not math.isfinite(v):
        return
    ax.annotate(fam.label, (p.param, v), xytext=(4, 4), textcoords="offset points",
                fontsize=7, color=color)


def _wrapped(label: str, width: int = 48) -> str:
    """A family label broken between events so a long word fits beside the axes."""
    lines, cur = [], ""
    for tok in label.split(" "):
        if cur and len(cur) + 1 + len(tok) > width:
            lines.append(cur)
            cur = "    " + tok
        else:
            cur = f"{cur} {tok}" if cur else tok
    return "\n".join([*lines, cur])


def _search_label(rec: dict) -> str:
    stable = {True: "stable", False: "unstable"}.get(rec.get("stable"), "stability undecided")
    return f"{rec['name'].replace('_', ' ')} ({stable})"


def _mark_searches(ax, diagram: Diagram, value) -> list[dict]:
    """A star at every orbit a point search found (its value, its touchdown); returns them."""
    drawn = []
    for rec in diagram.searches:
        td = rec.get("touchdown")
        if not rec.get("success") or not td:
            continue
        y = value(td)
        if y is None or not math.isfinite(y):
            continue
        ax.plot([rec["param"]], [y], linestyle="none", marker=SEARCH_MARKER, markersize=11,
                markerfacecolor="gold", markeredgecolor="k", zorder=6)
        drawn.append(rec)
    return drawn


def _legend(ax, seen: set, families=(), searches=()) -> None:
    handles = [Line2D([], [], color="0.3", linestyle="-"),
               Line2D([], [], color="0.3", linestyle="--"),
               Line2D([], [], linestyle="none", marker=END_MARKER, markersize=6,
                      markerfacecolor="0.3", markeredgecolor="0.3")]
    labels = ["stable", "unstable", "end of a branch"]
    for rec in searches:
        handles.append(Line2D([], [], linestyle="none", marker=SEARCH_MARKER, markersize=10,
                              markerfacecolor="gold", markeredgecolor="k"))
        labels.append(_search_label(rec))
    for typ, (marker, _, text) in SPECIAL_MARKERS.items():
        if typ in seen:
            handles.append(Line2D([], [], linestyle="none", marker=marker, markersize=7,
                                  markerfacecolor="white", markeredgecolor="0.3"))
            labels.append(text)
    for fam, color in families:  # each family by its word and period
        handles.append(Line2D([], [], color=color, linewidth=2.0))
        labels.append(_wrapped(fam.label))
    ax.legend(handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0, frameon=False)


def _draw(ax, diagram: Diagram, value) -> set:
    seen: set = set()
    for fam, color, halves in _halves(diagram):
        for h in halves:
            mu, y, stable = _curve(h, value)
            # the lines carry the family's label (the legend entries are built by _legend)
            _draw_branch(ax, mu, y, stable, color, fam.label)
            _mark_specials(ax, h, value, color, seen, None)
            end = h.points[-1]
            v = value(end)
            if v is not None and math.isfinite(v):
                ax.plot([end.param], [v], linestyle="none", marker=END_MARKER, markersize=5,
                        color=color, zorder=5)
        _label_at(ax, fam, value, color)
    return seen


def _view(diagram: Diagram, system: HybridSystem | None):
    half = next((h for f in diagram.branches for h in f.halves.values() if h.points), None)
    if half is None:
        raise ValueError("the diagram has no branch to plot")
    return _model_view(half, system)


def plot_diagram(diagram: Diagram, coordinate: str | None = None, ax=None,
                 system: HybridSystem | None = None) -> Figure:
    """One touchdown coordinate of every family against the parameter.

    Parameters
    ----------
    diagram
        A computed or loaded diagram.
    coordinate
        A state name (default: EduBot ``th``, else the model's last state).
    ax
        An axes to draw into; by default a new figure.
    system
        The model, for names and units, when the diagram was loaded and its
        model cannot be rebuilt.
    """
    view = _view(diagram, system)
    if coordinate is None:
        coordinate = "th" if "th" in view.states else view.states[-1]
    if coordinate not in view.states:
        raise ValueError(f"coordinate = {coordinate!r}: give one of the model's states "
                         f"{view.states}")
    k = view.states.index(coordinate)
    fig, (a,) = _new_axes(1, ax, height=4.2)
    seen = _draw(a, diagram, lambda pt: float(pt.z0[k]))
    found = _mark_searches(a, diagram, lambda td: td.get(coordinate))
    a.axhline(0.0, color="0.5", linewidth=0.8)
    a.set_ylabel(f"touchdown {view.state_label(coordinate)}")
    a.set_xlabel(view.param_label(diagram.param))
    a.set_title(f"Gait families over {diagram.param} in [{diagram.lo:g}, {diagram.hi:g}] "
                f"({len(diagram.branches)} branches)", fontsize=10)
    a.grid(True, alpha=0.3)
    a.margins(x=0.04, y=0.1)
    _legend(a, seen, [(f, c) for f, c, _ in _halves(diagram)], found)
    return fig


def plot_diagram_max_roll(diagram: Diagram, ax=None, system: HybridSystem | None = None,
                          state: str = "th") -> Figure:
    """Largest ``|state|`` over the orbit (``measures['max_abs_<state>']``) of every family.

    Special points carry no measures; their markers are placed on the curve of
    their half by interpolation. Points without the measure are left out.
    """
    view = _view(diagram, system)
    key = f"max_abs_{state}"
    fig, (a,) = _new_axes(1, ax, height=4.2)
    seen: set = set()
    any_data = False
    for fam, color, halves in _halves(diagram):
        for h in halves:
            pts = [p for p in h.points if key in (p.measures or {})]
            if not pts:
                continue
            any_data = True
            mu = np.array([p.param for p in pts])
            y = np.array([p.measures[key] for p in pts])
            st = np.array([bool(p.stable) for p in pts])
            _draw_branch(a, mu, y, st, color, fam.label)
            order = np.argsort(mu)

            def interp(pt, mu=mu[order], y=y[order]):
                return float(np.interp(pt.param, mu, y)) if mu[0] <= pt.param <= mu[-1] \
                    else math.nan

            _mark_specials(a, h, interp, color, seen, None)
            a.plot([mu[-1]], [y[-1]], linestyle="none", marker=END_MARKER, markersize=5,
                   color=color, zorder=5)
        _label_at(a, fam, lambda p: p.measures.get(key, math.nan), color)
    if not any_data:
        a.text(0.5, 0.5, f"no orbit measures recorded ({key})", ha="center", va="center",
               transform=a.transAxes, color="0.4")
    unit = view.state_units.get(state, "")
    a.set_ylabel(f"max |{state}| over the orbit" + (f" [{unit}]" if unit else ""))
    a.set_xlabel(view.param_label(diagram.param))
    a.set_title(f"Largest |{state}| of every family, {diagram.param} in "
                f"[{diagram.lo:g}, {diagram.hi:g}]", fontsize=10)
    a.grid(True, alpha=0.3)
    a.margins(x=0.04, y=0.1)
    _legend(a, seen, [(f, c) for f, c, _ in _halves(diagram)])
    return fig


def plot_diagram_states(diagram: Diagram, coordinates=("th", "thd"),
                        system: HybridSystem | None = None) -> Figure:
    """Several touchdown coordinates of every family, one panel each (the paper's Fig. 7).

    Each panel is :func:`plot_diagram` of one coordinate; the title is kept on
    the first panel only.
    """
    fig, axes = _new_axes(len(coordinates), None, height=3.4)
    for i, (c, a) in enumerate(zip(coordinates, axes, strict=True)):
        plot_diagram(diagram, c, ax=a, system=system)
        if i:
            a.set_title("")
    return fig
