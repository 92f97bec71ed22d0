r"""Spring-loaded inverted pendulum (SLIP) of the paper's section 2.1.

A point mass ``M`` on a massless spring leg (stiffness ``k``, rest length
``l0``) runs in the plane. State ``(x, y, xd, yd)``: the mass's position
relative to the *last* foot point and its velocity (``y`` is the height).

* flight (eq. 1): ballistic, ``x'' = 0``, ``y'' = -g``; the leg is held at the
  attack angle ``alpha`` from the vertical (the paper's "angle from the y-axis";
  ``alpha = 22 deg`` is the "68 deg" of Seyfarth et al. 2002, measured from the
  ground)
* touchdown: the foot reaches the ground, ``y - l0 cos(alpha)`` crossing zero
  downward; the foot becomes the new origin, so the reset is
  ``x -> -l0 sin(alpha)`` (the mass is behind the foot), the rest unchanged
* stance (eq. 3): ``x'' = x (k/M)(l0/r - 1)``, ``y'' = y (k/M)(l0/r - 1) - g``
  with ``r = sqrt(x^2 + y^2)``
* liftoff: the leg is back at rest length, ``r - l0`` crossing zero upward
  (identity reset)

Carrying ``x`` relative to the last foot keeps the state bounded: the stride
length never appears, and a gait closes with plain periodicity
(``closing='periodic'``). ``x`` does not enter the flight dynamics and the next
touchdown resets it, so it is not a section coordinate and the section lifts
put ``x = 0`` (the BVP solves for its value on the orbit).

The model is conservative: the output ``E = M (xd^2 + yd^2)/2 + M g y +
k (l0 - r)^2/2`` (the spring term only in stance; eq. 2 with the spring
constant of the erratum in ``docs/model.md``) is constant, so gaits come in
families indexed by energy: pose them with ``solve_gait(..., energy=E)``. The
multipliers are then ``1`` (energy) and one non-trivial multiplier.

Sections (``slip_model(section)``):

* ``'apex'`` (default): the self-transition ``apex`` in flight, ``yd``
  crossing zero downward; chart ``(y, xd)``; event word
  ``apex touchdown liftoff apex``
* ``'touchdown'``: chart ``(xd, yd)`` just before touchdown (``y = l0 cos
  alpha`` there); event word ``touchdown liftoff touchdown``

Terminal conditions: ``fall`` (the mass reaches the ground, ``y = 0``) and
``reversed`` (the horizontal velocity reaches zero: the runner stops and falls
back).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping

import casadi as ca

from edubot_opt.core.errors import ModelError
from edubot_opt.model.hybrid import HybridSystem, Parameter, StateVar
from edubot_opt.model.presets import Preset, register_preset
from edubot_opt.model.registry import register_model_factory

__all__ = [
    "slip_model", "apex_energy", "apex_speed", "SLIP", "SEYFARTH_ENERGY", "SECTIONS", "FLIGHT",
    "STANCE",
]

FLIGHT, STANCE = "flight", "stance"
SECTIONS = ("apex", "touchdown")


def slip_model(section: str = "apex") -> HybridSystem:
    """Build the SLIP runner.

    Parameters
    ----------
    section
        ``'apex'`` (chart ``(y, xd)`` at the flight apex) or ``'touchdown'``
        (chart ``(xd, yd)`` just before touchdown).

    Returns
    -------
    HybridSystem
        States ``x, y, xd, yd``; parameters ``M, k, l0, g > 0`` and ``alpha`` in
        ``(0, pi/2)``; modes ``'flight'`` and ``'stance'`` with the transitions
        ``touchdown``, ``liftoff`` (and ``apex`` for the apex section); output
        ``E`` (conserved energy) and ``F`` (leg force, 0 in flight).

    Raises
    ------
    ModelError
        For an unknown ``section``.
    """
    if section not in SECTIONS:
        raise ModelError(f"section must be one of {SECTIONS}, got {section!r}")
    return _build(section)


@functools.cache
def _build(section: str) -> HybridSystem:
    sysm = HybridSystem(
        "slip" if section == "apex" else f"slip-{section}",
        [
            StateVar("x", "m", "horizontal position relative to the last foot point"),
            StateVar("y", "m", "height"),
            StateVar("xd", "m/s", "horizontal velocity"),
            StateVar("yd", "m/s", "vertical velocity"),
        ],
        [
            Parameter("M", 80.0, "kg", lower=0.0, lower_strict=True, description="mass"),
            Parameter("k", 20e3, "N/m", lower=0.0, lower_strict=True,
                      description="leg stiffness"),
            Parameter("l0", 1.0, "m", lower=0.0, lower_strict=True,
                      description="leg rest length"),
            Parameter("g", 9.81, "m/s^2", lower=0.0, lower_strict=True, description="gravity"),
            Parameter("alpha", math.radians(22.0), "rad", lower=0.0, upper=math.pi / 2,
                      lower_strict=True, upper_strict=True,
                      description="attack angle of the leg from the vertical"),
        ],
        description="spring-loaded inverted pendulum runner (point mass on a spring leg)",
    )
    x, y, xd, yd = (sysm.sym(n) for n in ("x", "y", "xd", "yd"))
    M, k, l0, g, alpha = (sysm.sym(n) for n in ("M", "k", "l0", "g", "alpha"))
    r = ca.sqrt(x**2 + y**2)
    kinetic = M * (xd**2 + yd**2) / 2 + M * g * y
    spring = k * (l0 - r) ** 2 / 2
    s = (k / M) * (l0 / r - 1)
    sysm.add_mode(FLIGHT, ca.vertcat(xd, yd, 0, -g), outputs={"E": kinetic, "F": ca.SX(0)})
    sysm.add_mode(STANCE, ca.vertcat(xd, yd, x * s, y * s - g),
                  outputs={"E": kinetic + spring, "F": k * (l0 - r)})
    y_td = l0 * ca.cos(alpha)
    sysm.add_transition("touchdown", FLIGHT, STANCE, y - y_td, -1,
                        reset=ca.vertcat(-l0 * ca.sin(alpha), y, xd, yd),
                        info={"kind": "touchdown"})
    sysm.add_transition("liftoff", STANCE, FLIGHT, r - l0, +1, info={"kind": "liftoff"})
    sysm.add_terminal("fall", y, -1, "fell (the mass reached the ground)")
    sysm.add_terminal("reversed", xd, -1, "stopped (the horizontal velocity reached zero)")
    if section == "apex":
        sysm.add_transition("apex", FLIGHT, FLIGHT, yd, -1, info={"kind": "section"})
        sysm.set_section([(FLIGHT, "apex")], pre_mode=FLIGHT, chart=ca.vertcat(y, xd),
                         chart_names=("y", "xd"), lift=lambda q: ca.vertcat(0, q[0], q[1], 0))
    else:
        sysm.set_section([(FLIGHT, "touchdown")], pre_mode=FLIGHT, chart=ca.vertcat(xd, yd),
                         chart_names=("xd", "yd"),
                         lift=lambda q: ca.vertcat(0, y_td, q[0], q[1]))
    sysm.info.update({"family": "slip", "section": section})
    return sysm


def _values(params: Mapping[str, float]) -> dict[str, float]:
    m = slip_model()
    return m.param_dict(m.param_vector(params, defaults=True))


def apex_energy(params: Mapping[str, float], y: float, xd: float) -> float:
    """Energy ``M (xd^2/2 + g y)`` of a flight apex at height ``y`` and speed ``xd``.

    Parameters
    ----------
    params
        Parameter values (validated; defaults fill the rest).
    y, xd
        Apex height (m) and horizontal speed (m/s).

    Returns
    -------
    float
        The energy (J), the model's output ``E`` at that apex.
    """
    v = _values(params)
    return v["M"] * (xd**2 / 2 + v["g"] * y)


def apex_speed(params: Mapping[str, float], y: float, energy: float) -> float:
    """Horizontal speed of the apex at height ``y`` on the energy level ``energy``.

    Parameters
    ----------
    params
        Parameter values (validated; defaults fill the rest).
    y, energy
        Apex height (m) and energy (J).

    Returns
    -------
    float
        ``sqrt(2 (E/M - g y))``: with ``y`` the apex chart point ``(y, xd)``.

    Raises
    ------
    ValueError
        If the apex height is above what the energy allows.
    """
    v = _values(params)
    kin = 2 * (energy / v["M"] - v["g"] * y)
    if kin < 0:
        raise ValueError(f"apex height y = {y:g} m needs more energy than E = {energy:g} J")
    return math.sqrt(kin)


_SEYFARTH = "paper: Seyfarth et al. 2002, J. Biomech. 35:649 (human running)"
SLIP = register_preset(
    Preset(
        "slip",
        {"M": 80.0, "k": 20e3, "l0": 1.0, "g": 9.81, "alpha": math.radians(22.0)},
        {"M": _SEYFARTH, "k": _SEYFARTH, "l0": _SEYFARTH, "g": "assumed: standard gravity",
         "alpha": _SEYFARTH + ": 68 deg from the ground, inside the self-stable band at "
                  "5 m/s"},
        description="SLIP with human-like values of Seyfarth et al. 2002 (self-stable running "
                    "at E = M (5^2/2 + g l0))",
    )
)

#: energy of Seyfarth et al.'s initial condition: apex at ``y = l0`` with ``xd = 5 m/s``
SEYFARTH_ENERGY = apex_energy(SLIP.resolve(), 1.0, 5.0)

# ----------------------------------------------------------------- persistence

register_model_factory("slip", lambda info: slip_model(info.get("section", "apex")))

from edubot_opt.model.registry import ModelEntry, NamedGait, register_model  # noqa: E402

register_model(ModelEntry(
    "slip", "slip", slip_model, preset="slip",
    gaits={"running": NamedGait(lambda p: (0.94, apex_speed(p, 0.94, apex_energy(p, 1.0, 5.0))),
                                "apex touchdown liftoff apex",
                                energy=lambda p: apex_energy(p, 1.0, 5.0),
                                description="running at the energy of an apex at y = l0 with "
                                            "xd = 5 m/s (Seyfarth et al. 2002)")},
    description="spring-loaded inverted pendulum, apex section",
))
