"""Existence and stability maps of two-parameter sweeps (:mod:`edubot_opt.study.sweep`).

* :func:`plot_stability_map`: the spectral radius where the gait exists, one
  cell per grid point, the stable region outlined along the cell edges (solid;
  :func:`region_border`), points without a gait marked by their status;
* :func:`plot_sequence_map`: regions by event sequence (one colour per word);
* :func:`plot_measure_map`: an orbit measure (``max_roll``), one cell per grid point.

Every function takes the sweep's :class:`xarray.Dataset` (as returned by
:func:`~edubot_opt.study.sweep.run_sweep` or loaded by
:func:`~edubot_opt.study.sweep.load_sweep`), draws the first swept parameter on the
x axis and the second on the y axis (``x=``, ``y=`` choose), and can overlay
continuation branches in one of the two parameters: the branch is a line at
the other parameter's value, solid where stable, dashed where unstable, with
its special points marked. Figures are built without ``pyplot`` (any backend,
no global state); :func:`save_sweep_figures` writes them as PNG and PDF
atomically with :func:`~edubot_opt.viz.branch.save_figure`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from edubot_opt.study.sweep import Status
from edubot_opt.viz.branch import SPECIAL_MARKERS, _runs, save_figure

__all__ = ["plot_stability_map", "plot_sequence_map", "plot_measure_map", "save_sweep_figures",
           "region_border"]

#: marker, colour and legend text of points without a gait
_STATUS_MARKERS = {
    Status.NO_GAIT: ("x", "0.55", "no gait"),
    Status.INADMISSIBLE: ("o", "tab:orange", "inadmissible"),
    Status.FAILED: ("X", "tab:red", "failed (tried again by the next run)"),
    Status.NOT_REACHED: ("+", "0.7", "not reached"),
    Status.PENDING: (".", "0.3", "not computed"),
}


# ----------------------------------------------------------------- helpers
def _axes_names(ds, x: str | None, y: str | None) -> tuple[str, str]:
    dims = list(ds["status"].dims)
    if len(dims) != 2:
        raise ValueError(f"a map needs a sweep of two parameters; this one sweeps {len(dims)} "
                         f"({', '.join(dims)})")
    x = x or dims[0]
    y = y or (dims[1] if dims[1] != x else dims[0])
    if {x, y} != set(dims):
        raise ValueError(f"x = {x!r}, y = {y!r}: the swept parameters are {dims[0]!r} and "
                         f"{dims[1]!r}")
    return x, y


def _grid(ds, name: str, x: str, y: str) -> np.ndarray:
    """Variable ``name`` as a ``(ny, nx)`` array (rows: y values)."""
    return np.asarray(ds[name].transpose(y, x).values)


def _label(ds, name: str) -> str:
    unit = str(ds[name].attrs.get("units", "") or "")
    return f"{name} [{unit}]" if unit else name


def _cell_edges(v: np.ndarray) -> np.ndarray:
    """Cell edges of grid values ``v`` as ``pcolormesh(shading='nearest')`` draws them:
    half-way between neighbours, half a spacing beyond the end values."""
    v = np.asarray(v, float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def region_border(mask: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> list[np.ndarray]:
    """Segments on the cell edges that separate the cells of ``mask`` from the others.

    ``mask`` is ``(len(ys), len(xs))``. Each segment is a ``(2, 2)`` array of its
    end points ``(x, y)``; the frame of the grid counts as outside, so a region
    touching it is closed along the frame. The segments lie exactly on the
    edges of the cells that :func:`matplotlib.axes.Axes.pcolormesh` (``nearest``)
    draws for the same grid.
    """
    m = np.pad(np.asarray(mask, bool), 1, constant_values=False)
    ex, ey = _cell_edges(xs), _cell_edges(ys)
    segs: list[np.ndarray] = []
    # vertical edges: between columns j-1 and j of the padded mask (edge ex[j-1])
    dv = m[1:-1, 1:] != m[1:-1, :-1]
    for i, j in zip(*np.nonzero(dv), strict=True):
        segs.append(np.array([[ex[j], ey[i]], [ex[j], ey[i + 1]]]))
    dh = m[1:, 1:-1] != m[:-1, 1:-1]
    for i, j in zip(*np.nonzero(dh), strict=True):
        segs.append(np.array([[ex[j], ey[i]], [ex[j + 1], ey[i]]]))
    return segs


def _figure(ax: Axes | None) -> tuple[Figure, Axes, bool]:
    if ax is not None:
        return ax.figure, ax, False
    fig = Figure(figsize=(6.4, 5.4), layout="constrained")
    return fig, fig.add_subplot(1, 1, 1), True


def _mark_status(ax: Axes, ds, x: str, y: str, handles: list) -> None:
    st = _grid(ds, "status", x, y)
    X, Y = np.meshgrid(np.asarray(ds[x].values), np.asarray(ds[y].values))
    for status, (marker, color, text) in _STATUS_MARKERS.items():
        m = st == int(status)
        if np.any(m):
            ax.plot(X[m], Y[m], linestyle="none", marker=marker, color=color,
                    markersize=4 if marker != "." else 3, markerfacecolor="none"
                    if marker == "o" else color)
            handles.append(Line2D([], [], linestyle="none", marker=marker, color=color,
                                  markerfacecolor="none" if marker == "o" else color,
                                  label=f"{text} ({int(np.sum(m))})"))


def _overlay_branches(ax: Axes, ds, x: str, y: str, branches, labels, handles) -> None:
    if branches is None:
        return
    branches = list(branches) if isinstance(branches, (list, tuple)) else [branches]
    if labels is not None and len(labels) != len(branches):
        raise ValueError(f"{len(labels)} labels for {len(branches)} branches")
    colors = ["k", "tab:purple", "tab:brown", "tab:pink", "tab:olive"]
    seen: set[str] = set()
    for k, br in enumerate(branches):
        if br.param not in (x, y):
            raise ValueError(f"branch {k} is continued in {br.param!r}, which is not one of the "
                             f"map's parameters {x!r}, {y!r}")
        other = y if br.param == x else x
        if other not in br.params:
            raise ValueError(f"branch {k} does not record the value of {other!r}")
        fixed = float(br.params[other])
        mu = np.array([float(p.param) for p in br.points])
        st = np.array([bool(p.stable) for p in br.points])
        c = colors[k % len(colors)]
        for m, _, stable in _runs(mu, mu, st):
            if len(m) < 2 and len(mu) > 1:
                continue
            xs, ys = (m, np.full(len(m), fixed)) if br.param == x else (np.full(len(m), fixed), m)
            ax.plot(xs, ys, color=c, linestyle="-" if stable else "--", linewidth=2.0)
        for sp in br.special_points:
            if sp.type not in SPECIAL_MARKERS:
                continue
            marker, _, text = SPECIAL_MARKERS[sp.type]
            px, py = (sp.param, fixed) if br.param == x else (fixed, sp.param)
            ax.plot([px], [py], linestyle="none", marker=marker, markersize=8,
                    markerfacecolor="white", markeredgecolor=c, markeredgewidth=1.6, zorder=5)
            if sp.type not in seen:
                seen.add(sp.type)
                handles.append(Line2D([], [], linestyle="none", marker=marker,
                                      markerfacecolor="white", markeredgecolor="k", label=text))
        name = labels[k] if labels is not None else getattr(br, "label", None) or \
            f"branch in {br.param}"
        handles.append(Line2D([], [], color=c, linewidth=2.0,
                              label=f"{name} (solid stable, dashed unstable)"))


def _finish(ax: Axes, ds, x: str, y: str, handles: list, title: str, own: bool) -> None:
    ax.set_xlabel(_label(ds, x))
    ax.set_ylabel(_label(ds, y))
    xs, ys = np.asarray(ds[x].values, float), np.asarray(ds[y].values, float)
    # the cells' outer edges: the whole of every edge cell is shown
    ex, ey = _cell_edges(np.sort(xs)), _cell_edges(np.sort(ys))
    ax.set_xlim(ex[0], ex[-1])
    ax.set_ylim(ey[0], ey[-1])
    ax.set_title(title, fontsize=10)
    if not handles:
        return
    if own:  # below the map, so that it hides no point
        ax.figure.legend(handles=handles, fontsize=7, loc="outside lower center", ncols=2,
                         frameon=False)
    else:
        ax.legend(handles=handles, fontsize=7, loc="best", framealpha=0.85)


def _title(ds, what: str) -> str:
    gait = ds.attrs.get("gait", "")
    model = ds.attrs.get("model", "")
    return f"{what}: {gait} gait, {model}".strip()


# -------------------------------------------------------------------- maps
def plot_stability_map(ds, x: str | None = None, y: str | None = None, branches=None,
                       labels: Sequence[str] | None = None, ax: Axes | None = None
                       ) -> Figure:
    """Spectral radius where the gait exists (cells); stable region outlined; others marked.

    Parameters
    ----------
    ds
        A two-parameter sweep dataset.
    x, y
        Swept parameters on the axes (default: the dataset's order).
    branches, labels
        Continuation branches in ``x`` or ``y`` to draw on the map, and their legend labels.
    ax
        Axes to draw into (default: a new figure).

    Returns
    -------
    Figure
    """
    x, y = _axes_names(ds, x, y)
    fig, ax, own = _figure(ax)
    st = _grid(ds, "status", x, y)
    conv = st == int(Status.CONVERGED)
    rho = np.where(conv, _grid(ds, "spectral_radius", x, y), np.nan)
    xs, ys = np.asarray(ds[x].values), np.asarray(ds[y].values)
    handles: list = []
    if np.any(conv):
        lo, hi = float(np.nanmin(rho)), float(np.nanmax(rho))
        if hi - lo < 1e-12:
            lo, hi = lo - 0.05, hi + 0.05
        # one cell per grid point, so that the border below runs along cell edges
        mesh = ax.pcolormesh(xs, ys, np.ma.masked_invalid(rho), cmap="viridis", vmin=lo,
                             vmax=hi, shading="nearest")
        fig.colorbar(mesh, ax=ax, label="spectral radius (half-stride)", format="%.3g")
        stable = conv & _grid(ds, "stable", x, y).astype(bool)
        if 0 < np.sum(stable) < stable.size:
            ax.add_collection(LineCollection(region_border(stable, xs, ys), colors="k",
                                             linewidths=1.8, zorder=4))
            handles.append(Line2D([], [], color="k", linewidth=1.8,
                                  label="border of the stable region (cell edges)"))
    X, Y = np.meshgrid(xs, ys)
    if np.any(conv):
        sm = conv & _grid(ds, "stable", x, y).astype(bool)
        ax.plot(X[sm], Y[sm], linestyle="none", marker=".", color="w", markersize=2)
        handles.insert(0, Patch(facecolor="#35b779", label=f"gait found, filled "
                                f"({int(np.sum(conv))} points; {int(np.sum(sm))} stable: "
                                "white dots)"))
    _mark_status(ax, ds, x, y, handles)
    _overlay_branches(ax, ds, x, y, branches, labels, handles)
    _finish(ax, ds, x, y, handles, _title(ds, "Existence and stability"), own)
    return fig


def plot_sequence_map(ds, x: str | None = None, y: str | None = None, branches=None,
                      labels: Sequence[str] | None = None, ax: Axes | None = None) -> Figure:
    """Regions by event sequence: one colour per word of the converged points.

    Inadmissible points are drawn in the colour of the word they were solved
    in, hatched; points without a gait are marked as in :func:`plot_stability_map`.
    """
    x, y = _axes_names(ds, x, y)
    fig, ax, own = _figure(ax)
    st = _grid(ds, "status", x, y)
    sid = _grid(ds, "sequence_id", x, y)
    words = [str(s) for s in np.asarray(ds["sequence_words"].values)]
    conv = st == int(Status.CONVERGED)
    used = sorted({int(k) for k in np.unique(sid[conv])})
    xs, ys = np.asarray(ds[x].values), np.asarray(ds[y].values)
    handles: list = []
    if used:
        base = [f"C{k % 10}" for k in range(len(used))]
        code = np.full(sid.shape, np.nan)
        for c, k in enumerate(used):
            code[conv & (sid == k)] = c
        cmap = ListedColormap(base)
        norm = BoundaryNorm(np.arange(len(used) + 1) - 0.5, len(used))
        ax.pcolormesh(xs, ys, np.ma.masked_invalid(code), cmap=cmap, norm=norm,
                      shading="nearest", alpha=0.8)
        for c, k in enumerate(used):
            n = int(np.sum(conv & (sid == k)))
            handles.append(Patch(facecolor=base[c], alpha=0.8, label=f"{words[k]} ({n})"))
    _mark_status(ax, ds, x, y, handles)
    _overlay_branches(ax, ds, x, y, branches, labels, handles)
    _finish(ax, ds, x, y, handles, _title(ds, "Event sequences"), own)
    return fig


def plot_measure_map(ds, var: str = "max_roll", x: str | None = None, y: str | None = None,
                     branches=None, labels: Sequence[str] | None = None,
                     ax: Axes | None = None) -> Figure:
    """An orbit measure (default ``max_roll``) where the gait exists, one cell per point."""
    x, y = _axes_names(ds, x, y)
    if var not in ds:
        have = ", ".join(k for k in ds.data_vars if str(k).startswith("max_"))
        raise ValueError(f"the sweep has no variable {var!r}; measures: {have}")
    fig, ax, own = _figure(ax)
    conv = _grid(ds, "status", x, y) == int(Status.CONVERGED)
    val = np.where(conv, _grid(ds, var, x, y), np.nan)
    xs, ys = np.asarray(ds[x].values), np.asarray(ds[y].values)
    handles: list = []
    if np.any(conv):
        lo, hi = float(np.nanmin(val)), float(np.nanmax(val))
        if hi - lo < 1e-12:
            lo, hi = lo - 1e-3, hi + 1e-3
        mesh = ax.pcolormesh(xs, ys, np.ma.masked_invalid(val), cmap="magma", vmin=lo,
                             vmax=hi, shading="nearest")
        unit = ds[var].attrs.get("units", "rad" if var == "max_roll" else "")
        name = ds[var].attrs.get("long_name", var)
        fig.colorbar(mesh, ax=ax, label=f"{name} [{unit}]" if unit else name, format="%.3g")
    _mark_status(ax, ds, x, y, handles)
    _overlay_branches(ax, ds, x, y, branches, labels, handles)
    _finish(ax, ds, x, y, handles, _title(ds, var.replace("_", " ")), own)
    return fig


def save_sweep_figures(ds, path_stem: str | os.PathLike, branches=None,
                       labels: Sequence[str] | None = None) -> list[Path]:
    """Write ``STEM_stability``, ``STEM_sequences`` and ``STEM_max_roll`` (PNG and PDF).

    ``STEM_max_roll`` only when the sweep has ``max_roll``. Returns the paths.
    """
    stem = str(path_stem)
    out: list[Path] = []
    out += save_figure(plot_stability_map(ds, branches=branches, labels=labels),
                       f"{stem}_stability")
    out += save_figure(plot_sequence_map(ds, branches=branches, labels=labels),
                       f"{stem}_sequences")
    if "max_roll" in ds:
        out += save_figure(plot_measure_map(ds, "max_roll", branches=branches, labels=labels),
                           f"{stem}_max_roll")
    return out
