"""Rimless wheel on a slope: a one-mode hybrid system with a closed-form gait.

A point mass on massless spokes of length ``l`` with half-angle ``alpha`` between
neighbouring spokes rolls down a slope of angle ``gamma``. State ``(th, thd)``:
the angle of the stance spoke from the vertical, positive downhill, and its rate.

* stance: inverted pendulum ``th'' = (g / l) sin th``, starting at
  ``th = gamma - alpha`` after a collision
* collision: when ``th`` reaches ``gamma + alpha`` (upward crossing) the next
  spoke lands; angular momentum about the new contact gives
  ``th -> th - 2 alpha``, ``thd -> cos(2 alpha) thd``

Energy conservation over a stance and the collision law give the fixed point
(post-collision rate) ``omega* = cot(2 alpha) sqrt(4 (g/l) sin alpha sin gamma)``
and the multiplier ``cos^2(2 alpha)`` of the return map on the pre-collision
rate. The section is the collision, chart ``thd`` on the pre-collision state.

Valid ranges: ``0 < alpha < pi/4`` (for ``alpha >= pi/4``, ``cos 2 alpha <= 0``
and the collision law would reverse or stop the wheel) and
``0 <= gamma < pi/4`` (so ``gamma + alpha < pi/2``: the collision happens before
the spoke is horizontal).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping

import casadi as ca

from edubot_opt.model.hybrid import HybridSystem, Parameter, StateVar
from edubot_opt.model.presets import Preset, register_preset
from edubot_opt.model.registry import register_model_factory

__all__ = [
    "rimless_wheel_model",
    "fixed_point_post",
    "fixed_point_pre",
    "rimless_multiplier",
    "RIMLESS_WHEEL",
    "MODE",
]

MODE = "stance"
#: the wheel "falls backwards" when the stance spoke rolls back this far past
#: the post-collision angle ``gamma - alpha`` (the margin keeps the terminal off
#: the post-collision state, which lies exactly on ``gamma - alpha``)
BACK_MARGIN = 1e-9

_QUARTER = math.pi / 4


@functools.cache
def rimless_wheel_model() -> HybridSystem:
    """Build the rimless wheel on a slope.

    Returns
    -------
    HybridSystem
        States ``th, thd``; parameters ``g, l > 0``, ``alpha`` in ``(0, pi/4)``,
        ``gamma`` in ``[0, pi/4)``; one mode ``'stance'`` with the self-transition
        ``collision`` (the section, chart ``thd`` before the collision) and the
        terminals ``fall_back`` and ``fall_forward``.
    """
    sysm = HybridSystem(
        "rimless-wheel",
        [
            StateVar("th", "rad", "stance spoke angle from the vertical, positive downhill"),
            StateVar("thd", "rad/s", "stance spoke rate"),
        ],
        [
            Parameter("g", 9.81, "m/s^2", lower=0.0, lower_strict=True, description="gravity"),
            Parameter("l", 1.0, "m", lower=0.0, lower_strict=True, description="spoke length"),
            Parameter("alpha", math.pi / 8, "rad", lower=0.0, upper=_QUARTER, lower_strict=True,
                      upper_strict=True, description="half the angle between spokes"),
            Parameter("gamma", 0.08, "rad", lower=0.0, upper=_QUARTER, upper_strict=True,
                      description="slope angle"),
        ],
        description="rimless wheel rolling down a slope (inverted pendulum with spoke impacts)",
    )
    th, thd = sysm.sym("th"), sysm.sym("thd")
    g, length, alpha, gamma = (sysm.sym(n) for n in ("g", "l", "alpha", "gamma"))
    # energy per unit m l^2, conserved in stance
    energy = thd**2 / 2 + (g / length) * ca.cos(th)
    sysm.add_mode(MODE, ca.vertcat(thd, (g / length) * ca.sin(th)), outputs={"E": energy})
    sysm.add_transition(
        "collision", MODE, MODE, th - (gamma + alpha), +1,
        reset=ca.vertcat(th - 2 * alpha, ca.cos(2 * alpha) * thd),
        info={"kind": "collision"},
    )
    sysm.add_terminal("fall_back", th - (gamma - alpha - BACK_MARGIN), -1,
                      "fell backwards (rolled back onto the previous spoke)")
    sysm.add_terminal("fall_forward", th - math.pi / 2, +1,
                      "fell forwards (stance spoke reached the horizontal)")
    sysm.set_section(
        [(MODE, "collision")],
        pre_mode=MODE,
        chart=ca.vertcat(thd),
        chart_names=("thd",),
        lift=lambda q: ca.vertcat(gamma + alpha, q[0]),
    )
    sysm.info.update({"family": "rimless_wheel"})
    return sysm


def _values(params: Mapping[str, float]) -> tuple[float, float, float]:
    v = rimless_wheel_model().param_dict(rimless_wheel_model().param_vector(params, defaults=True))
    return v["g"] / v["l"], v["alpha"], v["gamma"]


def fixed_point_post(params: Mapping[str, float]) -> float:
    """Post-collision rate of the period-one gait.

    Parameters
    ----------
    params
        Parameter values (validated; defaults fill the rest).

    Returns
    -------
    float
        ``omega* = cot(2 alpha) sqrt(4 (g/l) sin alpha sin gamma)``. Whether the
        wheel actually passes the vertical at this rate is not checked.
    """
    gl, alpha, gamma = _values(params)
    return math.sqrt(4 * gl * math.sin(alpha) * math.sin(gamma)) / math.tan(2 * alpha)


def fixed_point_pre(params: Mapping[str, float]) -> float:
    """Pre-collision rate of the period-one gait, ``omega* / cos(2 alpha)`` (the chart value)."""
    return fixed_point_post(params) / math.cos(2 * _values(params)[1])


def rimless_multiplier(params: Mapping[str, float]) -> float:
    """Multiplier ``cos^2(2 alpha)`` of the return map at the fixed point."""
    return math.cos(2 * _values(params)[1]) ** 2


_SOURCE = "assumed: textbook values"
RIMLESS_WHEEL = register_preset(
    Preset(
        "rimless-wheel",
        {"g": 9.81, "l": 1.0, "alpha": math.pi / 8, "gamma": 0.08},
        {"g": _SOURCE + " (standard gravity)", "l": _SOURCE, "alpha": _SOURCE, "gamma": _SOURCE},
        description="rimless wheel with 8 spokes on a 0.08 rad slope (textbook values)",
    )
)


# ----------------------------------------------------------------- persistence

register_model_factory("rimless_wheel", lambda info: rimless_wheel_model())

from edubot_opt.model.registry import ModelEntry, NamedGait, register_model  # noqa: E402

register_model(ModelEntry(
    "rimless_wheel", "rimless_wheel", rimless_wheel_model, preset="rimless-wheel",
    gaits={"period_one": NamedGait(lambda p: (fixed_point_pre(p),), "collision collision",
                                   description="the closed-form rolling gait")},
    description="rimless wheel rolling down a slope gamma",
))
