"""Plots of solved gaits (matplotlib; safe with the ``Agg`` backend).

Only this module imports matplotlib, and only :mod:`matplotlib.figure` (no
``pyplot``), so plotting works headless and never opens a window.
"""

from __future__ import annotations

import numpy as np

from edubot_opt.core.errors import OptionError
from edubot_opt.sim.simulate import SimOptions

__all__ = ["plot_gait"]

#: states plotted by :func:`plot_gait`, when the model has them (else the first two)
PLOT_STATES = ("h", "th")


def plot_gait(sol, ax=None):
    """Plot one period of a gait: two states against time, events marked.

    The orbit is re-simulated adaptively from the section state
    (``sol.simulate(1)`` with a largest step of ``period / 300``: one half-stride
    for a mirrored gait); each event is a dotted vertical line labelled with its
    name.

    Parameters
    ----------
    sol
        A :class:`~edubot_opt.orbit.solve.GaitSolution`.
    ax
        Two matplotlib axes (top: ``h``, bottom: ``th``) or ``None`` for a new
        figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure holding the axes.
    """
    from matplotlib.figure import Figure

    system = sol.system
    names = system.state_names
    shown = [n for n in PLOT_STATES if n in names] or list(names[:2])
    if ax is None:
        fig = Figure(figsize=(7.0, 4.5), layout="constrained")
        axes = fig.subplots(len(shown), 1, sharex=True, squeeze=False)[:, 0]
    else:
        axes = np.atleast_1d(ax)
        if len(axes) < len(shown):
            raise OptionError(f"ax must hold {len(shown)} axes (for {', '.join(shown)}), "
                              f"got {len(axes)}")
        fig = axes[0].figure
    # a small largest step: the solver's own steps are long in flight (a parabola)
    step = max(float(sol.period), 1e-6) / 300
    res = sol.simulate(1, options=SimOptions(rtol=1e-10, atol=1e-12, max_step=step,
                                             t_max=max(10.0 * float(sol.period), 1.0)))
    t = res.t - res.t[0]
    units = {s.name: s.unit for s in system.states}
    for a, n in zip(axes, shown, strict=False):
        a.plot(t, res.state(n), color="C0", lw=1.5)
        a.set_ylabel(f"{n} [{units[n]}]" if units.get(n) else n)
        a.grid(True, alpha=0.3)
        for ev in res.events:
            te = ev.time - res.t[0]
            a.axvline(te, color="0.5", ls=":", lw=0.8)
    top = axes[0]
    for ev in res.events:
        top.annotate(ev.name, (ev.time - res.t[0], 1.0), xycoords=("data", "axes fraction"),
                     xytext=(2, -2), textcoords="offset points", va="top", fontsize=7,
                     rotation=90, color="0.3")
    axes[len(shown) - 1].set_xlabel("time since touchdown [s]")
    status = "stable" if sol.success and sol.floquet().stable else (
        "unstable" if sol.success else "not a gait")
    top.set_title(f"{system.name}: period {sol.period:.4g} s, {status}\n"
                  f"{' '.join(sol.sequence)}", fontsize=9)
    return fig
