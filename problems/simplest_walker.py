r"""The simplest walking model (Garcia, Chatterjee, Ruina and Coleman 1998).

Two rigid massless legs hinged at a point-mass hip, with infinitesimal point
masses at the feet, walk passively down a slope of angle ``gamma`` (McGeer's
passive dynamic walking reduced to one parameter). Time is scaled by
``sqrt(l/g)``. State ``(th, thd, ph, phd)``: the stance-leg angle from the slope
normal (positive with the hip uphill of the stance foot, as at the start of a
step; the walker moves downhill as ``th`` decreases) and the angle between the
legs, with their rates. Equations (Garcia et al. eq. 3-4):

    th'' = sin(th - gamma),
    ph'' = sin(ph) (th'^2 - cos(th - gamma)) + sin(th - gamma).

Heelstrike: the swing foot is on the slope when ``ph - 2 th = 0``; the
heelstrike is its crossing from negative to positive late in the step. The
feet swap and angular momentum about the new contact gives

    th+ = -th-,  ph+ = -2 th-,  th'+ = cos(2 th-) th'-,
    ph'+ = cos(2 th-) (1 - cos(2 th-)) th'-.

**Foot scuffing.** ``ph - 2 th`` also vanishes early in the step, when the
swing leg passes the stance leg and its foot dips through the slope (which the
model ignores, as Garcia et al. do). The step is therefore split into two modes
with the same vector field: ``'early'`` from heelstrike until the stance leg
passes the slope normal (``midstance``: ``th`` crossing 0 downward, identity
reset), then ``'late'``, the only mode where heelstrike is armed. For the
long-period gait the scuffing crossing lies at ``th ~ 1.5 gamma > 0``, before
midstance, so ``ph - 2 th < 0`` on the whole late mode until heelstrike.

The section is heelstrike, chart ``(th, thd)`` on the pre-impact state (the
impact law does not use ``ph'-``, so the lift sets ``ph = 2 th``,
``ph' = 0``); the event word of a period-one gait is
``heelstrike midstance heelstrike``, closed with plain periodicity. Garcia et
al. report states *after* heelstrike: :func:`post_impact` and
:func:`pre_impact_chart` convert.

Terminal conditions: ``fall_back`` (the stance leg stops, ``thd`` crossing 0
upward, and the walker falls back uphill) and ``fall_forward`` (the stance leg
reaches the slope, ``th = -pi/2``).
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from edubot_opt.core.errors import StateError
from edubot_opt.core.validate import check_number
from edubot_opt.model.hybrid import HybridSystem, Parameter, StateVar
from edubot_opt.model.presets import Preset, register_preset
from edubot_opt.model.registry import register_model_factory

__all__ = [
    "simplest_walker_model", "post_impact", "pre_impact_chart", "GARCIA_1998", "SIMPLEST_WALKER",
    "EARLY", "LATE",
]

EARLY, LATE = "early", "late"

#: Garcia et al. 1998, the stable (long-period) period-one gait at ``gamma = 0.009``:
#: the state just after heelstrike ``(th, thd, ph, phd)``
GARCIA_1998 = {
    "gamma": 0.009,
    "state": (0.200310900544287, -0.199832473004977, 0.400621801088574, -0.0158229999483185),
}


@functools.cache
def simplest_walker_model() -> HybridSystem:
    """Build the simplest walking model.

    Returns
    -------
    HybridSystem
        States ``th, thd, ph, phd``; parameter ``gamma`` in ``[0, pi/4)``; modes
        ``'early'`` and ``'late'`` with the transitions ``midstance`` (early to
        late) and ``heelstrike`` (late to early, the section, chart ``(th, thd)``
        before the impact); outputs ``clearance`` (swing-foot height above the
        slope, in leg lengths) and ``hip`` (hip height above the slope).
    """
    sysm = HybridSystem(
        "simplest-walker",
        [
            StateVar("th", "rad", "stance-leg angle from the slope normal"),
            StateVar("thd", "1", "stance-leg rate (time in units of sqrt(l/g))"),
            StateVar("ph", "rad", "angle between the legs"),
            StateVar("phd", "1", "rate of the angle between the legs"),
        ],
        [
            Parameter("gamma", GARCIA_1998["gamma"], "rad", lower=0.0, upper=math.pi / 4,
                      upper_strict=True, description="slope angle"),
        ],
        description="simplest walking model of Garcia et al. 1998 (point-mass hip, "
                    "infinitesimal feet) on a slope",
    )
    th, thd, ph, phd = (sysm.sym(n) for n in ("th", "thd", "ph", "phd"))
    gamma = sysm.sym("gamma")
    rhs = ca.vertcat(thd, ca.sin(th - gamma), phd,
                     ca.sin(ph) * (thd**2 - ca.cos(th - gamma)) + ca.sin(th - gamma))
    outputs = {"clearance": ca.cos(th) - ca.cos(ph - th), "hip": ca.cos(th)}
    sysm.add_mode(EARLY, rhs, outputs=outputs)
    sysm.add_mode(LATE, rhs, outputs=outputs)
    sysm.add_transition("midstance", EARLY, LATE, th, -1, info={"kind": "midstance"})
    c = ca.cos(2 * th)
    sysm.add_transition("heelstrike", LATE, EARLY, ph - 2 * th, +1,
                        reset=ca.vertcat(-th, c * thd, -2 * th, c * (1 - c) * thd),
                        info={"kind": "heelstrike"})
    sysm.add_terminal("fall_back", thd, +1, "fell backwards (the stance leg stopped)")
    sysm.add_terminal("fall_forward", th + math.pi / 2, -1,
                      "fell forwards (the stance leg reached the slope)")
    sysm.set_section([(LATE, "heelstrike")], pre_mode=LATE, chart=ca.vertcat(th, thd),
                     chart_names=("th", "thd"),
                     lift=lambda q: ca.vertcat(q[0], q[1], 2 * q[0], 0))
    sysm.info.update({"family": "simplest_walker"})
    return sysm


def post_impact(th: float, thd: float) -> np.ndarray:
    """State just after a heelstrike (the model's reset).

    Parameters
    ----------
    th, thd
        Stance-leg angle and rate just before the heelstrike.

    Returns
    -------
    numpy.ndarray
        ``(th+, thd+, ph+, phd+)``.
    """
    th = check_number("post_impact", "th", th, -math.pi / 2, math.pi / 2, True, True,
                      error=StateError)
    thd = check_number("post_impact", "thd", thd, error=StateError)
    c = math.cos(2 * th)
    return np.array([-th, c * thd, -2 * th, c * (1 - c) * thd])


def pre_impact_chart(th_plus: float, thd_plus: float) -> np.ndarray:
    """Chart point ``(th-, thd-)`` of the heelstrike that leads to ``(th+, thd+)``.

    Inverts :func:`post_impact` (``th- = -th+``, ``thd- = thd+ / cos(2 th+)``),
    e.g. to start from a state reported by Garcia et al.

    Parameters
    ----------
    th_plus, thd_plus
        Stance-leg angle and rate just after the heelstrike.

    Returns
    -------
    numpy.ndarray
        The section chart point ``(th-, thd-)``.
    """
    th_plus = check_number("pre_impact_chart", "th_plus", th_plus, -math.pi / 4, math.pi / 4,
                           True, True, error=StateError)
    thd_plus = check_number("pre_impact_chart", "thd_plus", thd_plus, error=StateError)
    return np.array([-th_plus, thd_plus / math.cos(2 * th_plus)])


SIMPLEST_WALKER = register_preset(
    Preset(
        "simplest-walker",
        {"gamma": GARCIA_1998["gamma"]},
        {"gamma": "paper: Garcia et al. 1998, J. Biomech. Eng. 120:281 (stable period-one gait)"},
        description="simplest walking model on the 0.009 rad slope of Garcia et al. 1998",
    )
)

# ----------------------------------------------------------------- persistence

register_model_factory("simplest_walker", lambda info: simplest_walker_model())

from edubot_opt.model.registry import ModelEntry, NamedGait, register_model  # noqa: E402

register_model(ModelEntry(
    "simplest_walker", "simplest_walker", simplest_walker_model, preset="simplest-walker",
    gaits={"period_one": NamedGait(tuple(pre_impact_chart(*GARCIA_1998["state"][:2])),
                                   "heelstrike midstance heelstrike",
                                   description="the long-period gait of Garcia et al. 1998")},
    description="simplest walking model (Garcia et al. 1998) on a slope gamma",
))
