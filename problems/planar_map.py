r"""Planar maps posed as hybrid systems: closed-form codimension-two points.

A clock ``s`` runs at unit rate while ``(x, y)`` stay constant; at ``s = 1``
the event ``tick`` applies a planar map ``f`` to ``(x, y)`` and resets the
clock. The section is the tick (chart ``(x, y)``, lift ``(x, y, 1)``), so the
return map *is* ``f`` and every multiplier, fold, flip and Neimark-Sacker
point is known in closed form. Both maps have parameters ``a`` and ``b``.

``fold_flip``
    ``f(x, y) = (-(1 + a) x - x^3, y + b + y^2)``. Fixed points ``x = 0``,
    ``y = +-sqrt(-b)`` (``b <= 0``) with multipliers ``-(1 + a)`` and ``1 + 2 y``:
    the period-doubling curve is ``a = 0``, the fold curve ``b = 0``, and they
    meet at the fold-flip point ``(a, b) = (0, 0)`` (multipliers ``-1, +1``).
``ns``
    ``f(x, y) = (1 + a) (-y, x + 2 b y) + (x^2 y, 0)``. The origin is fixed, with
    ``J = (1 + a) [[0, -1], [1, 2 b]]``, multipliers ``(1 + a) (b +- sqrt(b^2 - 1))``:
    on ``a = 0`` a pair on the unit circle with ``cos(theta) = b`` for ``|b| < 1``
    (the Neimark-Sacker curve; for ``|b| > 1`` a neutral saddle ``m, 1/m``),
    with the strong resonances 1:1 at ``b = 1``, 1:2 at ``b = -1``, 1:3 at
    ``b = -1/2`` and 1:4 at ``b = 0``.

With ``mark=True`` a second event ``mark`` (identity reset) fires at
``s = 1/2 + a + y``: the word ``tick mark tick`` has a first segment of duration
``T_0 = 1/2 + a + y``, which vanishes (a sequence boundary) at ``a = sqrt(-b) - 1/2``
on the fold-flip map's fixed point ``y = -sqrt(-b)``, and meets the
period-doubling curve ``a = 0`` at ``b = -1/4``.
"""

from __future__ import annotations

import functools

import casadi as ca

from edubot_opt.core.errors import OptionError
from edubot_opt.model.hybrid import HybridSystem, Parameter, StateVar
from edubot_opt.model.registry import register_model_factory

__all__ = ["planar_map_model", "MAPS", "MODE"]

MODE = "clock"
MAPS = ("fold_flip", "ns")


@functools.cache
def planar_map_model(kind: str, mark: bool = False) -> HybridSystem:
    """Build the hybrid system whose return map is the planar map ``kind``.

    Parameters
    ----------
    kind
        ``'fold_flip'`` or ``'ns'`` (see the module docstring).
    mark
        Add the event ``mark`` at ``s = 1/2 + a + y`` (identity reset).

    Returns
    -------
    HybridSystem
        States ``x, y, s``; parameters ``a``, ``b``; one mode ``'clock'``
        (``s' = 1``) with the self-transition ``tick`` at ``s = 1`` (the section,
        chart ``(x, y)``). Pose its orbits with ``closing='periodic'``.
    """
    if kind not in MAPS:
        raise OptionError(f"planar_map_model: kind = {kind!r} is invalid: must be one of {MAPS}")
    sysm = HybridSystem(
        f"planar-map-{kind}" + ("-mark" if mark else ""),
        [StateVar("x", "", "first coordinate"), StateVar("y", "", "second coordinate"),
         StateVar("s", "", "clock")],
        [Parameter("a", 0.0, "", description="first parameter"),
         Parameter("b", 0.0, "", description="second parameter")],
        description=f"the planar map {kind!r} applied once per unit of time",
    )
    x, y, s = (sysm.sym(n) for n in ("x", "y", "s"))
    a, b = sysm.sym("a"), sysm.sym("b")
    if kind == "fold_flip":
        fx, fy = -(1 + a) * x - x**3, y + b + y**2
    else:
        fx, fy = (1 + a) * (-y) + x**2 * y, (1 + a) * (x + 2 * b * y)
    sysm.add_mode(MODE, ca.vertcat(0, 0, 1))
    sysm.add_transition("tick", MODE, MODE, s - 1, +1, reset=ca.vertcat(fx, fy, 0),
                        info={"kind": "section"})
    if mark:
        sysm.add_transition("mark", MODE, MODE, s - (0.5 + a + y), +1,
                            reset=ca.vertcat(x, y, s), info={"kind": "mark"})
    sysm.set_section([(MODE, "tick")], pre_mode=MODE, chart=ca.vertcat(x, y),
                     chart_names=("x", "y"), lift=lambda q: ca.vertcat(q[0], q[1], 1))
    sysm.info.update({"family": "planar_map", "map": kind, "mark": bool(mark)})
    return sysm


register_model_factory("planar_map", lambda info: planar_map_model(
    str(info["map"]), bool(info.get("mark", False))))
