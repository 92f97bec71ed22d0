"""Vector fields of a section return map (the paper's section 3.3.2, Figs. 4 and 5).

A mesh of section states over the last two chart coordinates (``x``: the
last, ``y``: the one before it) is mapped by the return map of the system's
section, mirrored when the section has a symmetry (``z -> S P(z)``; one
:class:`~edubot_opt.sim.batch.BatchReturnMap` call for the whole mesh). Each
grid point gets an arrow toward its image. A three-coordinate chart has its
first coordinate ``z`` fixed by

* ``slice_value``: one value of ``z`` for every grid point (a slice); or
* ``energy`` and ``from_energy``: a caller's function that gives ``z`` on an
  energy level from ``(system, params, y, x, energy)`` (a conservative model;
  for EduBot, :func:`edubot_opt_problems.edubot.hd_at_energy`, passed in by the
  caller so that this layer knows no model).

Names and units of the axes come from the system: the chart's names
(:attr:`~edubot_opt.model.hybrid.Section.chart_names`) and the unit of the
state of the same name, if there is one. On the EduBot touchdown chart
``(hd, th, thd)``: ``x = thd``, ``y = th``, ``z = hd``.

As in the paper, arrows are drawn at a fraction of their length (1/20 on an
energy level, 1/10 otherwise) and the title says so; maps without a next
section crossing (roll-over, no return within ``t_max``) are left out. The
figures are built on :class:`matplotlib.figure.Figure` (no ``pyplot``), so
they work under any backend.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from edubot_opt.core.errors import ModelError, OptionError
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.sim.batch import BatchReturnMap, BatchStatus

__all__ = ["VectorField", "vector_field", "plot_vector_field", "FixedPointMark",
           "EnergyToCoordinate", "axis_label"]

#: ``from_energy(system, params, y, x, energy) -> z``: the first chart coordinate on an
#: energy level; raises ``ValueError`` where the level has no section state
EnergyToCoordinate = Callable[[HybridSystem, Mapping[str, float], float, float, float], float]


def axis_label(name: str, unit: str) -> str:
    """``'name [unit]'``, or ``name`` alone when it has no unit."""
    return f"{name} [{unit}]" if unit else name


@dataclass(frozen=True)
class VectorField:
    """Return map on an ``(x, y)`` mesh of section states.

    Arrays have shape ``(n_y, n_x)``: row ``i`` is ``y[i]``, column ``j`` is ``x[j]``.

    Attributes
    ----------
    X, Y, Z
        Start states: the last, the second-to-last and (three-coordinate charts)
        the first chart coordinate; ``Z`` is ``None`` on a two-coordinate chart and
        ``nan`` where the energy level has no section state.
    X_next, Y_next, Z_next
        The same coordinates of the (mirrored) image (``nan`` where not ``ok``).
    ok
        The start state exists and returned to the section.
    status
        :class:`~edubot_opt.sim.batch.BatchStatus` codes (``-1`` where there is no start state).
    time
        Return times (s).
    kind, value
        ``'energy'`` (``value`` in J), ``'slice'`` (``value`` of ``z``) or
        ``'plane'`` (two-coordinate chart, ``value`` nan).
    chart_names, chart_units
        The chart's coordinate names and units (``''`` when unknown).
    model, params
        Model name and parameter vector.
    eval_time
        Wall time of the batched evaluation (s).
    """

    X: np.ndarray
    Y: np.ndarray
    Z: np.ndarray | None
    X_next: np.ndarray
    Y_next: np.ndarray
    Z_next: np.ndarray | None
    ok: np.ndarray
    status: np.ndarray
    time: np.ndarray
    kind: str
    value: float
    chart_names: tuple[str, ...]
    chart_units: tuple[str, ...]
    model: str
    params: np.ndarray
    eval_time: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.X.shape  # type: ignore[return-value]

    @property
    def x_name(self) -> str:
        return self.chart_names[-1]

    @property
    def y_name(self) -> str:
        return self.chart_names[-2]

    @property
    def z_name(self) -> str | None:
        return self.chart_names[0] if len(self.chart_names) == 3 else None

    def label(self, name: str) -> str:
        """Axis label ``'name [unit]'`` of chart coordinate ``name``."""
        return axis_label(name, self.chart_units[self.chart_names.index(name)])

    @property
    def start(self) -> np.ndarray:
        """``(n_y, n_x, d)`` start chart coordinates, in chart order."""
        cols = [self.Y, self.X] if self.Z is None else [self.Z, self.Y, self.X]
        return np.stack(cols, axis=-1)

    @property
    def image(self) -> np.ndarray:
        """``(n_y, n_x, d)`` images, in chart order."""
        cols = [self.Y_next, self.X_next] if self.Z_next is None else \
            [self.Z_next, self.Y_next, self.X_next]
        return np.stack(cols, axis=-1)

    @property
    def displacement(self) -> np.ndarray:
        """``(n_y, n_x, d)`` image minus start (``nan`` where not ok)."""
        return self.image - self.start

    @property
    def length(self) -> np.ndarray:
        """Largest component of the full displacement (every chart coordinate), per point."""
        return np.max(np.abs(self.displacement), axis=-1)

    @property
    def rolled_over(self) -> np.ndarray:
        """Grid points whose run ended by a terminal condition (roll-over, body down)."""
        return self.status == BatchStatus.TERMINAL

    @property
    def no_return(self) -> np.ndarray:
        """Grid points with no section crossing within the time limit (or the step budget)."""
        return np.isin(self.status, (BatchStatus.TIME_LIMIT, BatchStatus.RUNNING))


def _grid_axis(rng: Sequence[float], n: int, name: str) -> np.ndarray:
    lo, hi = (float(v) for v in rng)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise OptionError(
            f"{name} = {tuple(rng)!r} is invalid: must be finite (low, high) with low < high"
        )
    if n == 1:
        return np.array([0.5 * (lo + hi)])
    return np.linspace(lo, hi, n)


def _chart_units(system: HybridSystem, names: Sequence[str]) -> tuple[str, ...]:
    """Unit of the state of each chart coordinate's name (``''``: no such state)."""
    units = {s.name: s.unit for s in system.states}
    return tuple(units.get(n, "") for n in names)


def vector_field(
    system: HybridSystem,
    params: Sequence[float] | Mapping[str, float],
    slice_value: float | None = None,
    energy: float | None = None,
    y_range: Sequence[float] = (-0.2, 0.2),
    x_range: Sequence[float] = (-3.0, 3.0),
    n: int | tuple[int, int] = 30,
    *,
    from_energy: EnergyToCoordinate | None = None,
    batch: BatchReturnMap | None = None,
    **batch_options,
) -> VectorField:
    """Evaluate the (mirrored) section return map on an ``n x n`` ``(x, y)`` mesh.

    Parameters
    ----------
    system
        A model with a section of two or three chart coordinates.
    params
        Parameter vector or mapping.
    slice_value
        Three-coordinate chart: the first coordinate of every grid point (EduBot
        Fig. 5: ``hd = -0.59``).
    energy
        Three-coordinate chart: the energy level of every grid point, with
        ``from_energy``. On a three-coordinate chart exactly one of
        ``slice_value`` and ``energy`` is given; on a two-coordinate chart neither.
    y_range, x_range
        Mesh ranges of the second-to-last and the last chart coordinate, end
        points included.
    n
        Mesh size: ``n`` or ``(n_y, n_x)``; the paper uses 30 x 30.
    from_energy
        ``from_energy(system, params_dict, y, x, energy)``: the first coordinate on
        the energy level (``ValueError`` where there is none). Required with ``energy``.
    batch
        A mirrored :class:`~edubot_opt.sim.batch.BatchReturnMap` of ``system`` to
        reuse; otherwise one is built with ``batch_options`` (``h``, ``t_max``, ...).

    Returns
    -------
    VectorField
    """
    sec = system.require_section()
    names = tuple(sec.chart_names)
    if len(names) not in (2, 3):
        raise ModelError(f"vector_field needs a section chart of 2 or 3 coordinates; model "
                         f"{system.name} has the chart {names}")
    if len(names) == 3 and (slice_value is None) == (energy is None):
        raise OptionError(f"vector_field needs exactly one of slice_value (a slice of "
                          f"{names[0]}) and energy (an energy level) on the chart {names}")
    if len(names) == 2 and (slice_value is not None or energy is not None):
        raise OptionError(f"the chart {names} has two coordinates, both on the mesh: give "
                          "neither slice_value nor energy")
    if energy is not None and not callable(from_energy):
        raise OptionError(f"energy = {energy!r} needs from_energy, a function giving "
                          f"{names[0]} on the energy level (the model provides it)")
    n_y, n_x = (n, n) if isinstance(n, (int, np.integer)) else (int(n[0]), int(n[1]))
    if n_y < 1 or n_x < 1:
        raise OptionError(f"n = {n!r} is invalid: the mesh needs at least one point per axis")
    p = system.param_vector(params) if isinstance(params, Mapping) else np.asarray(params, float)
    mirrored = sec.symmetry is not None
    if batch is None:
        batch = BatchReturnMap(system, p, mirrored=mirrored, **batch_options)
    elif batch.system is not system or batch.mirrored != mirrored or \
            not np.array_equal(batch.p, p):
        raise ModelError("batch must be a BatchReturnMap of the same system and params "
                         f"({'mirrored' if mirrored else 'not mirrored'})")
    elif batch_options:
        raise OptionError("give either batch or batch options, not both")

    ys = _grid_axis(y_range, n_y, "y_range")
    xs = _grid_axis(x_range, n_x, "x_range")
    X, Y = np.meshgrid(xs, ys)
    Z: np.ndarray | None = None
    if energy is not None:
        pd = system.param_dict(p)
        Z = np.full(Y.shape, np.nan)
        for idx in np.ndindex(Y.shape):
            try:
                Z[idx] = from_energy(system, pd, Y[idx], X[idx], float(energy))
            except ValueError:  # the energy level has no section state here
                pass
        kind, value = "energy", float(energy)
    elif slice_value is not None:
        Z = np.full(Y.shape, float(slice_value))
        kind, value = "slice", float(slice_value)
    else:
        kind, value = "plane", float("nan")

    exists = np.isfinite(Z) if Z is not None else np.ones(Y.shape, bool)
    cols = [Y[exists], X[exists]] if Z is None else [Z[exists], Y[exists], X[exists]]
    t0 = time.perf_counter()
    r = batch.evaluate(np.column_stack(cols))
    elapsed = time.perf_counter() - t0

    def scatter(vals, fill, dtype=float):
        out = np.full(Y.shape, fill, dtype=dtype)
        out[exists] = vals
        return out

    d = len(names)
    return VectorField(
        X=X, Y=Y, Z=Z,
        X_next=scatter(r.q[:, d - 1], np.nan), Y_next=scatter(r.q[:, d - 2], np.nan),
        Z_next=scatter(r.q[:, 0], np.nan) if d == 3 else None,
        ok=scatter(r.ok, False, bool), status=scatter(r.status, -1, int),
        time=scatter(r.time, np.nan), kind=kind, value=value, chart_names=names,
        chart_units=_chart_units(system, names), model=system.name, params=p,
        eval_time=elapsed,
    )


@dataclass(frozen=True)
class FixedPointMark:
    """A fixed point to highlight: its chart coordinates and its spectral radius."""

    q: np.ndarray
    spectral_radius: float
    label: str = "fixed point"


def _as_mark(fp) -> FixedPointMark:
    if isinstance(fp, FixedPointMark):
        return fp
    if hasattr(fp, "q0") and hasattr(fp, "floquet"):  # a GaitSolution
        return FixedPointMark(np.asarray(fp.q0, float), fp.floquet().spectral_radius,
                              "BVP gait")
    q, rho, *rest = fp
    return FixedPointMark(np.asarray(q, float), float(rho), rest[0] if rest else "fixed point")


def _scale_text(scale: float) -> str:
    inv = 1.0 / scale
    return f"1/{inv:.0f}" if abs(inv - round(inv)) < 1e-9 else f"{scale:g}"


def _fmt(v: float, unit: str) -> str:
    return f"{v:.4g} {unit}".rstrip()


def plot_vector_field(
    vf: VectorField,
    scale: float | None = None,
    fixed_points: Sequence = (),
    ax=None,
    cmap: str = "viridis",
    title: str | None = None,
):
    """Arrows from each grid point toward its image (Figs. 4 and 5 of the paper).

    Parameters
    ----------
    vf
        A :class:`VectorField`.
    scale
        Arrow length as a fraction of the true displacement; default 1/20 on an
        energy level (Fig. 4), 1/10 otherwise (Fig. 5). The title states it, once.
    fixed_points
        Fixed points to highlight: :class:`~edubot_opt.orbit.solve.GaitSolution` objects
        (stability from their Floquet multipliers), :class:`FixedPointMark`, or
        ``(q, spectral_radius[, label])`` tuples. Filled marker: stable
        (spectral radius < 1); hollow: not stable. The legend gives the spectral
        radius. On a slice, a fixed point off it is drawn as its projection onto
        the mesh plane and labelled so, with its own ``z``.
    ax
        Axes to draw into; a new figure otherwise.
    cmap
        Colour map of the image's first coordinate (a two-coordinate chart: of
        the arrow length).
    title
        Title (a default names the model and the slice); the arrow scale is appended.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    if scale is None:
        scale = 1.0 / 20.0 if vf.kind == "energy" else 1.0 / 10.0
    if not (np.isfinite(scale) and scale > 0):
        raise OptionError(f"scale = {scale!r} is invalid: must be a positive number")
    if ax is None:
        fig = Figure(figsize=(7.0, 6.4), layout="constrained")
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    ok = vf.ok
    X, Y = vf.X[ok], vf.Y[ok]
    U, V = scale * (vf.X_next[ok] - X), scale * (vf.Y_next[ok] - Y)
    z = vf.z_name
    if z is not None:
        C, clabel = vf.Z_next[ok], f"image {vf.label(z)}"
    else:
        C, clabel = np.hypot(vf.X_next[ok] - X, vf.Y_next[ok] - Y), "arrow length (unscaled)"
    if ok.any():
        qv = ax.quiver(X, Y, U, V, C, cmap=cmap, angles="xy", scale_units="xy", scale=1.0,
                       width=0.003, headwidth=3.5, headlength=4.0)
        cb = fig.colorbar(qv, ax=ax)
        cb.set_label(clabel)
    if (~ok).any():
        ax.plot(vf.X[~ok], vf.Y[~ok], "x", color="0.6", ms=3,
                label=f"no return to the section: {int((~ok).sum())} maps omitted")
    zunit = vf.chart_units[0] if z is not None else ""
    for k, fp in enumerate(fixed_points):
        mk = _as_mark(fp)
        stable = mk.spectral_radius < 1.0
        color = f"C{(k + 3) % 10}"
        where = ""
        if vf.kind == "slice" and abs(mk.q[0] - vf.value) > 1e-6:
            where = (f"\nprojection, {z}* = {_fmt(mk.q[0], zunit)} "
                     f"(off this slice {z} = {_fmt(vf.value, zunit)})")
        ax.plot(mk.q[-1], mk.q[-2], "o", ms=10, mew=2, color=color,
                mfc=color if stable else "none", ls="none",
                label=f"{mk.label}: {'stable' if stable else 'unstable'}, "
                      f"spectral radius {mk.spectral_radius:.4g}{where}")
    ax.set_xlabel(vf.label(vf.x_name))
    ax.set_ylabel(vf.label(vf.y_name))
    st = _scale_text(scale)
    if title is None:
        where = {"energy": f"energy level E = {vf.value:.4g} J",
                 "slice": f"slice {z} = {_fmt(vf.value, zunit)}",
                 "plane": "section"}[vf.kind]
        title = f"{vf.model}: return map on the {where}"
    if "scaled" not in title:
        title = f"{title}\narrows scaled by {st}"
    ax.set_title(title, fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        # below the axes: the mesh fills the whole frame, so any corner hides arrows
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.11), fontsize=7, frameon=False)
    return fig
