"""Vector fields of the touchdown return map (the paper's section 3.3.2, Figs. 4 and 5).

A mesh of touchdown states in ``(thd, th)`` is mapped by the mirrored
half-stride return map ``z -> S P(z)`` (one :class:`~edubot_opt.sim.batch.BatchReturnMap`
call for the whole mesh); each grid point gets an arrow toward its image,
coloured by the image's ``hd``. The third section coordinate ``hd`` is fixed by

* ``energy``: the conservative model at a fixed energy (``hd < 0`` from the
  energy, as the paper: "hd_k is determined up to a sign by thd_k"), with
  :func:`edubot_opt_problems.edubot.hd_at_energy`; or
* ``hd_slice``: an ``hd`` slice of the damped model (Fig. 5 uses ``hd = -0.59``;
  the slice through the dominant fixed point is ``hd = hd*``).

As in the paper, arrows are drawn at a fraction of their length (1/20
conservative, 1/10 damped) and the figure says so; maps without a next
touchdown (roll-over, no return within ``t_max``) are left out. The figures
are built on :class:`matplotlib.figure.Figure` (no ``pyplot``), so they work
under any backend.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from edubot_opt.core.errors import ModelError, OptionError
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.sim.batch import BatchReturnMap, BatchStatus

__all__ = ["VectorField", "vector_field", "plot_vector_field", "FixedPointMark"]

_COORDS = ("hd", "th", "thd")


@dataclass(frozen=True)
class VectorField:
    """Mirrored return map on a ``(thd, th)`` mesh of touchdown states.

    Arrays have shape ``(n_th, n_thd)``: row ``i`` is ``th[i]``, column ``j`` is ``thd[j]``.

    Attributes
    ----------
    TH, THD, HD
        Start states (``HD`` from the energy or the slice; ``nan`` where the
        energy level has no touchdown state).
    TH_next, THD_next, HD_next
        Chart coordinates of the mirrored next touchdown (``nan`` where not ``ok``).
    ok
        The start state exists and returned to the section.
    status
        :class:`~edubot_opt.sim.batch.BatchStatus` codes (``-1`` where there is no start state).
    time
        Return times (s).
    kind, value
        ``'energy'`` (``value`` in J) or ``'hd_slice'`` (``value`` in m/s).
    model, params
        Model name and parameter vector.
    eval_time
        Wall time of the batched evaluation (s).
    """

    TH: np.ndarray
    THD: np.ndarray
    HD: np.ndarray
    TH_next: np.ndarray
    THD_next: np.ndarray
    HD_next: np.ndarray
    ok: np.ndarray
    status: np.ndarray
    time: np.ndarray
    kind: str
    value: float
    model: str
    params: np.ndarray
    eval_time: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.TH.shape  # type: ignore[return-value]

    @property
    def start(self) -> np.ndarray:
        """``(n_th, n_thd, 3)`` start chart coordinates ``(hd, th, thd)``."""
        return np.stack([self.HD, self.TH, self.THD], axis=-1)

    @property
    def image(self) -> np.ndarray:
        """``(n_th, n_thd, 3)`` mirrored images ``(hd, th, thd)``."""
        return np.stack([self.HD_next, self.TH_next, self.THD_next], axis=-1)

    @property
    def displacement(self) -> np.ndarray:
        """``(n_th, n_thd, 3)`` image minus start (``nan`` where not ok)."""
        return self.image - self.start

    @property
    def length(self) -> np.ndarray:
        """Largest component of the full displacement (``hd, th, thd``), per grid point."""
        return np.max(np.abs(self.displacement), axis=-1)

    @property
    def rolled_over(self) -> np.ndarray:
        """Grid points whose run ended by a terminal condition (roll-over, body down)."""
        return self.status == BatchStatus.TERMINAL

    @property
    def no_return(self) -> np.ndarray:
        """Grid points with no touchdown within the time limit (or the step budget)."""
        return np.isin(self.status, (BatchStatus.TIME_LIMIT, BatchStatus.RUNNING))


def _grid_axis(rng: Sequence[float], n: int, name: str) -> np.ndarray:
    lo, hi = (float(v) for v in rng)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise OptionError(
            f"{name} = {tuple(rng)!r} is invalid: must be finite (low, high) with low < high"
        )
    return np.linspace(lo, hi, n)


def vector_field(
    system: HybridSystem,
    params: Sequence[float] | Mapping[str, float],
    hd_slice: float | None = None,
    energy: float | None = None,
    th_range: Sequence[float] = (-0.2, 0.2),
    thd_range: Sequence[float] = (-3.0, 3.0),
    n: int | tuple[int, int] = 30,
    *,
    batch: BatchReturnMap | None = None,
    **batch_options,
) -> VectorField:
    """Evaluate the mirrored touchdown return map on an ``n x n`` ``(thd, th)`` mesh.

    Parameters
    ----------
    system
        The EduBot model (its section chart must be ``(hd, th, thd)``).
    params
        Parameter vector or mapping.
    hd_slice
        Touchdown ``hd`` of every grid point (damped model; Fig. 5: ``-0.59``).
    energy
        Total energy (J) of every grid point (conservative model; ``hd < 0``
        from the energy). Exactly one of ``hd_slice`` and ``energy`` is given.
    th_range, thd_range
        Mesh ranges (rad, rad/s), end points included.
    n
        Mesh size: ``n`` or ``(n_th, n_thd)``; the paper uses 30 x 30.
    batch
        A :class:`~edubot_opt.sim.batch.BatchReturnMap` of ``system`` to reuse
        (mirrored); otherwise one is built with ``batch_options`` (``h``,
        ``t_max``, ``compile``, ...).

    Returns
    -------
    VectorField
    """
    sec = system.require_section()
    if tuple(sec.chart_names) != _COORDS:
        raise ModelError(f"vector_field needs the touchdown chart {_COORDS}, model "
                         f"{system.name} has {sec.chart_names}")
    if (hd_slice is None) == (energy is None):
        raise OptionError("vector_field needs exactly one of hd_slice (damped model: an hd "
                          "slice) and energy (conservative model: an energy level)")
    n_th, n_thd = (n, n) if isinstance(n, (int, np.integer)) else (int(n[0]), int(n[1]))
    if n_th < 1 or n_thd < 1:
        raise OptionError(f"n = {n!r} is invalid: the mesh needs at least one point per axis")
    p = system.param_vector(params) if isinstance(params, Mapping) else np.asarray(params, float)
    if batch is None:
        batch = BatchReturnMap(system, p, mirrored=True, **batch_options)
    elif batch.system is not system or not batch.mirrored or not np.array_equal(batch.p, p):
        raise ModelError("batch must be a mirrored BatchReturnMap of the same system and params")
    elif batch_options:
        raise OptionError("give either batch or batch options, not both")

    th = _grid_axis(th_range, n_th, "th_range") if n_th > 1 else np.array([np.mean(th_range)])
    thd = _grid_axis(thd_range, n_thd, "thd_range") if n_thd > 1 else np.array(
        [np.mean(thd_range)])
    THD, TH = np.meshgrid(thd, th)
    if energy is not None:
        from edubot_opt_problems.edubot import hd_at_energy

        pd = system.param_dict(p)
        HD = np.full(TH.shape, np.nan)
        for idx in np.ndindex(TH.shape):
            try:
                HD[idx] = hd_at_energy(system, pd, TH[idx], THD[idx], float(energy))
            except ValueError:  # the energy level has no touchdown state here
                pass
        kind, value = "energy", float(energy)
    else:
        HD = np.full(TH.shape, float(hd_slice))
        kind, value = "hd_slice", float(hd_slice)

    exists = np.isfinite(HD)
    Q = np.column_stack([HD[exists], TH[exists], THD[exists]])
    t0 = time.perf_counter()
    r = batch.evaluate(Q)
    elapsed = time.perf_counter() - t0

    def scatter(vals, fill, dtype=float):
        out = np.full(TH.shape, fill, dtype=dtype)
        out[exists] = vals
        return out

    ok = scatter(r.ok, False, bool)
    status = scatter(r.status, -1, int)
    return VectorField(
        TH=TH, THD=THD, HD=HD,
        TH_next=scatter(r.q[:, 1], np.nan), THD_next=scatter(r.q[:, 2], np.nan),
        HD_next=scatter(r.q[:, 0], np.nan), ok=ok, status=status,
        time=scatter(r.time, np.nan), kind=kind, value=value, model=system.name,
        params=p, eval_time=elapsed,
    )


@dataclass(frozen=True)
class FixedPointMark:
    """A fixed point to highlight: chart coordinates ``(hd, th, thd)`` and its multipliers."""

    q: np.ndarray
    spectral_radius: float
    label: str = "fixed point"


def _as_mark(fp) -> FixedPointMark:
    if isinstance(fp, FixedPointMark):
        return fp
    if hasattr(fp, "q0") and hasattr(fp, "floquet"):  # a GaitSolution
        fl = fp.floquet()
        first = "soft" if fp.q0[1] > 0 else "stiff"
        return FixedPointMark(np.asarray(fp.q0, float), fl.spectral_radius,
                              f"BVP gait ({first} leg first)")
    q, rho, *rest = fp
    return FixedPointMark(np.asarray(q, float), float(rho), rest[0] if rest else "fixed point")


def _scale_text(scale: float) -> str:
    inv = 1.0 / scale
    return f"1/{inv:.0f}" if abs(inv - round(inv)) < 1e-9 else f"{scale:g}"


def plot_vector_field(
    vf: VectorField,
    scale: float | None = None,
    fixed_points: Sequence = (),
    ax=None,
    cmap: str = "viridis",
    title: str | None = None,
):
    """Arrows from each grid point toward its mirrored image (Figs. 4 and 5 of the paper).

    Parameters
    ----------
    vf
        A :class:`VectorField`.
    scale
        Arrow length as a fraction of the true displacement; default 1/20 for an
        energy level (Fig. 4), 1/10 for an ``hd`` slice (Fig. 5). The figure states it.
    fixed_points
        Fixed points to highlight: :class:`~edubot_opt.orbit.solve.GaitSolution` objects
        (stability from their Floquet multipliers), :class:`FixedPointMark`, or
        ``(q, spectral_radius[, label])`` tuples. Filled marker: stable
        (spectral radius < 1); hollow: not stable. The legend gives the spectral radius.
    ax
        Axes to draw into; a new figure otherwise.
    cmap
        Colour map of the image's ``hd``.
    title
        Title (a default names the model and the slice).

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
        fig = Figure(figsize=(7.0, 5.6), layout="constrained")
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    ok = vf.ok
    X, Y = vf.THD[ok], vf.TH[ok]
    U, V = scale * (vf.THD_next[ok] - X), scale * (vf.TH_next[ok] - Y)
    C = vf.HD_next[ok]
    if ok.any():
        qv = ax.quiver(X, Y, U, V, C, cmap=cmap, angles="xy", scale_units="xy", scale=1.0,
                       width=0.003, headwidth=3.5, headlength=4.0)
        cb = fig.colorbar(qv, ax=ax)
        cb.set_label("hd of the image (m/s)")
    if (~ok).any():
        ax.plot(vf.THD[~ok], vf.TH[~ok], "x", color="0.6", ms=3,
                label=f"no touchdown: {int((~ok).sum())} maps omitted")
    for k, fp in enumerate(fixed_points):
        mk = _as_mark(fp)
        stable = mk.spectral_radius < 1.0
        color = f"C{(k + 3) % 10}"
        off = ""
        if vf.kind == "hd_slice" and abs(mk.q[0] - vf.value) > 1e-6:
            off = f", hd* = {mk.q[0]:.4g} off this slice"
        ax.plot(mk.q[2], mk.q[1], "o", ms=10, mew=2, color=color,
                mfc=color if stable else "none", ls="none",
                label=f"{mk.label}: {'stable' if stable else 'unstable'}, "
                      f"spectral radius {mk.spectral_radius:.4g}{off}")
    ax.set_xlabel("thd at touchdown (rad/s)")
    ax.set_ylabel("th at touchdown (rad)")
    st = _scale_text(scale)
    if title is None:
        where = (f"energy E = {vf.value:.4g} J" if vf.kind == "energy"
                 else f"slice hd = {vf.value:.4g} m/s")
        title = f"{vf.model}: mirrored return map, {where}; arrows scaled by {st}"
    elif "scaled" not in title:
        title = f"{title} (arrows scaled by {st})"
    ax.set_title(title, fontsize=9)
    ax.text(0.01, 0.99, f"arrows scaled by {st}", transform=ax.transAxes, va="top",
            ha="left", fontsize=8, bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
    ax.legend(loc="lower right", fontsize=7)
    return fig
