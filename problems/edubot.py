"""EduBot roll model (Burden 2006, corrected as in docs/model.md).

A rigid rod of mass ``M`` and inertia ``J`` on two vertical massless leg springs
at lateral offsets ``-w`` (leg 1) and ``+w`` (leg 2). State ``(h, hd, th, thd)``.

* leg lengths ``l1 = h - w sin th``, ``l2 = h + w sin th``; compressions
  ``x_i = l0 - l_i``; rates ``xd1 = -hd + w cos th thd``, ``xd2 = -hd - w cos th thd``
* force of a grounded leg ``F_i = kappa_i x_i + B_i xd_i``
* ``M hdd = -M g + F1 + F2``, ``J thdd = w cos th (F2 - F1)`` (eq. 7 for B = 0)

Alternating tripod: the spring constants swap sides in every flight phase. The
mode carries the assignment: ``A`` (leg 1 has ``k1, B1``) or ``B`` (leg 1 has
``k2, B2``); the liftoff into flight flips it. Mode names are
``"<assignment>:<phase of leg 1>/<phase of leg 2>"`` with phases ``air`` and
``stance`` (conservative) or ``air``, ``comp``, ``ext`` (damped: the stiffness
becomes ``gamma k`` at maximum compression and is reset at liftoff).

Events are named by kind and *physical* leg: ``TD1``, ``MC2``, ``LO1``, ...
The touchdown section is ``l0 = h - w sin|th|`` with chart ``(hd, th, thd)``;
the mirror ``S = diag(1, 1, -1, -1)`` maps assignment ``B`` onto ``A`` and swaps
the legs, so a period-one gait is a fixed point of ``z -> S P(z)``.
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from edubot_opt.core.errors import ModelError, ParameterError, StateError
from edubot_opt.core.validate import check_number
from edubot_opt.model.hybrid import HybridSystem, Parameter, StateVar, Symmetry
from edubot_opt.model.presets import Preset, register_preset
from edubot_opt.model.registry import register_model_factory

VARIANTS = ("damped", "conservative")
LIFTOFF_RULES = ("rest_length", "unilateral")
PARAMETER_NAMES = ("M", "J", "w", "l0", "g", "k1", "k2", "B1", "B2", "gamma")

_POS = {"lower": 0.0, "lower_strict": True}

#: smallest admissible time scale of the EduBot dynamics (s). The simulator's DOP853
#: and the BVP's fixed RK steps need tens of steps per time scale, over horizons of
#: 5-25 s (a return map's ``t_max``, ``simulate``'s ``5 + N``): at 1e-3 s a run takes a
#: few seconds (measured: 8 s of a standing robot with a roll time scale of 1e-3 s in
#: 1.6 s), at 1e-4 s it took 93 s, and a BVP segment of ~0.1 s would need more shooting
#: intervals than step control allows (64 x 12 steps). The bound still admits any leg
#: spring: with the preset's J = M w^2 / 3 the roll scale binds first, at
#: gamma k <= J / (w^2 (1e-3 s)^2) = 1.1e6 N/m, a leg compressing 15 um under the robot's
#: weight (a rigid rod, not a spring); at the preset's springs the roll inertia may go
#: down to gamma k2 w^2 (1e-3 s)^2 = 1.9e-5 kg m^2, 1/370 of the uniform rod's (a radius
#: of gyration of 2.4 mm for legs 16 cm apart).
MIN_TIME_SCALE = 1e-3


def _time_scales(sysm: HybridSystem, damped: bool) -> None:
    """Declare the fastest time scales of the model (see :data:`MIN_TIME_SCALE`)."""
    M, J, w, l0, g = (sysm.sym(n) for n in ("M", "J", "w", "l0", "g"))
    k = ca.fmax(sysm.sym("k1"), sysm.sym("k2"))
    label = "k"
    if damped:
        # after maximum compression the leg is the stiffer spring gamma k
        k, label = sysm.sym("gamma") * k, "gamma k"
    why = ("the flow then varies faster than any integrator step over the simulation "
           f"horizon (the stiffest leg spring {label} with k = max(k1, k2))")
    sysm.add_time_scale(f"heave sqrt(M / ({label}))", ca.sqrt(M / k), MIN_TIME_SCALE, why)
    sysm.add_time_scale(f"roll sqrt(J / ({label} w^2))", ca.sqrt(J / (k * w**2)),
                        MIN_TIME_SCALE, why)
    # a touchdown at rest length l0 falls from about l0: sqrt(l0 / g) is the flight's scale
    sysm.add_time_scale("fall sqrt(l0 / g)", ca.sqrt(l0 / g), MIN_TIME_SCALE,
                        "a flight shorter than this is below any integrator step")
    if damped:
        B = ca.fmax(sysm.sym("B1"), sysm.sym("B2"))
        # a damper relaxes the leg at rate B / M (heave), B w^2 / J (roll)
        sysm.add_time_scale("heave damping M / B", M / B, MIN_TIME_SCALE,
                            "a damper this strong relaxes faster than any integrator step "
                            "(B = max(B1, B2))")
        sysm.add_time_scale("roll damping J / (B w^2)", J / (B * w**2), MIN_TIME_SCALE,
                            "a damper this strong relaxes faster than any integrator step "
                            "(B = max(B1, B2))")


def _parameters(variant: str) -> list[Parameter]:
    ps = [
        Parameter("M", 3.3, "kg", description="body mass", **_POS),
        Parameter("J", 3.3 * 0.08**2 / 3, "kg m^2", description="roll inertia", **_POS),
        Parameter("w", 0.08, "m", description="half width (leg offset)", **_POS),
        Parameter("l0", 0.10, "m", description="leg rest length", **_POS),
        Parameter("g", 9.81, "m/s^2", description="gravity", **_POS),
        Parameter("k1", 1000.0, "N/m", description="stiffness of the middle (soft) leg", **_POS),
        Parameter("k2", 2000.0, "N/m", description="stiffness of front+back legs", **_POS),
    ]
    if variant == "damped":
        ps += [
            Parameter("B1", 8.0, "N s/m", lower=0.0, description="damping of the k1 leg"),
            Parameter("B2", 8.0, "N s/m", lower=0.0, description="damping of the k2 leg"),
            Parameter("gamma", 1.5, "", lower=1.0,
                      description="stiffness factor after max compression"),
        ]
    return ps


@functools.cache
def edubot_model(
    variant: str = "damped", small_angle: bool = False, liftoff: str = "rest_length"
) -> HybridSystem:
    """Build the EduBot roll model.

    Parameters
    ----------
    variant
        ``'damped'`` (dampers and energy addition at maximum compression) or
        ``'conservative'``.
    small_angle
        Use ``sin th -> th``, ``cos th -> 1`` (the linear regimes of corrected eq. 14-16).
    liftoff
        ``'rest_length'`` (a leg lifts off when its compression returns to 0) or
        ``'unilateral'`` (when its force returns to 0; differs only with dampers).

    Returns
    -------
    HybridSystem
    """
    if variant not in VARIANTS:
        raise ModelError(f"edubot_model: variant = {variant!r} is invalid; valid: {VARIANTS}")
    if liftoff not in LIFTOFF_RULES:
        raise ModelError(f"edubot_model: liftoff = {liftoff!r} is invalid; valid: "
                         f"{LIFTOFF_RULES}")
    if not isinstance(small_angle, (bool, np.bool_)):
        raise ModelError(f"edubot_model: small_angle = {small_angle!r} is invalid: must be "
                         "True or False")
    damped = variant == "damped"
    sa = "small-angle" if small_angle else "nonlinear"
    sysm = HybridSystem(
        f"edubot-{variant}-{sa}" + ("-unilateral" if liftoff == "unilateral" else ""),
        [
            StateVar("h", "m", "body height"),
            StateVar("hd", "m/s", "vertical velocity"),
            StateVar("th", "rad", "roll angle (counter-clockwise)"),
            StateVar("thd", "rad/s", "roll rate"),
        ],
        _parameters(variant),
        description=__doc__.split("\n\n")[0],
        # one preset serves both variants: the conservative model ignores the dampers
        ignored_parameters=("B1", "B2", "gamma"),
    )
    _time_scales(sysm, damped)
    h, hd, th, thd = (sysm.sym(n) for n in ("h", "hd", "th", "thd"))
    M, J, w, l0, g = (sysm.sym(n) for n in ("M", "J", "w", "l0", "g"))
    k = {1: sysm.sym("k1"), 2: sysm.sym("k2")}
    if damped:
        B = {1: sysm.sym("B1"), 2: sysm.sym("B2")}
        gam = sysm.sym("gamma")
    else:
        B, gam = {1: 0, 2: 0}, 1
    s, c = (th, 1) if small_angle else (ca.sin(th), ca.cos(th))
    x = {1: l0 - (h - w * s), 2: l0 - (h + w * s)}
    xd = {1: -hd + w * c * thd, 2: -hd - w * c * thd}

    phases = ("air", "comp", "ext") if damped else ("air", "stance")
    # (assignment, leg) -> index of the spring (1 = k1 side, 2 = k2 side) on that leg
    spring = {("A", 1): 1, ("A", 2): 2, ("B", 1): 2, ("B", 2): 1}

    def force(a: str, leg: int, phase: str):
        if phase == "air":
            return ca.SX(0)
        j = spring[(a, leg)]
        kappa = gam * k[j] if phase == "ext" else k[j]
        return kappa * x[leg] + B[j] * xd[leg]

    def energy(a: str, ph: tuple[str, str]):
        e = M * hd**2 / 2 + J * thd**2 / 2 + M * g * h
        for leg in (1, 2):
            if ph[leg - 1] != "air":
                j = spring[(a, leg)]
                kappa = gam * k[j] if ph[leg - 1] == "ext" else k[j]
                e += kappa * x[leg] ** 2 / 2
        return e

    def name(a, p1, p2):
        return f"{a}:{p1}/{p2}"

    for a, p1, p2 in itertools.product("AB", phases, phases):
        F1, F2 = force(a, 1, p1), force(a, 2, p2)
        rhs = ca.vertcat(hd, -g + (F1 + F2) / M, thd, w * c * (F2 - F1) / J)
        sysm.add_mode(
            name(a, p1, p2),
            rhs,
            outputs={"F1": F1, "F2": F2, "x1": x[1], "x2": x[2], "E": energy(a, (p1, p2))},
            info={"assignment": a, "phases": (p1, p2)},
            # grounded legs are compressed, airborne legs are not
            # (with unilateral liftoff a leg leaves the ground still compressed, at zero
            # force, so only grounded legs are constrained then)
            domain=[x[leg] if ph != "air" else -x[leg] for leg, ph in ((1, p1), (2, p2))
                    if ph != "air" or liftoff == "rest_length"],
        )

    other = {"A": "B", "B": "A"}
    stance_phase = "comp" if damped else "stance"
    lo_phase = "ext" if damped else "stance"
    for a, p1, p2 in itertools.product("AB", phases, phases):
        ph = [p1, p2]
        for leg in (1, 2):
            me = ph[leg - 1]
            soft = spring[(a, leg)] == 1

            def target(new_phase, leg=leg, ph=ph, a=a):
                q = list(ph)
                q[leg - 1] = new_phase
                if all(v == "air" for v in q):  # into flight: the tripods swap
                    return name(other[a], *q)
                return name(a, *q)

            info = {"leg": leg, "soft": soft, "spring": f"k{spring[(a, leg)]}"}
            src = name(a, p1, p2)
            if me == "air":
                sysm.add_transition(
                    f"TD{leg}", src, target(stance_phase), x[leg], +1,
                    info={**info, "kind": "touchdown"},
                )
            if damped and me == "comp":
                sysm.add_transition(
                    f"MC{leg}", src, target("ext"), xd[leg], -1,
                    info={**info, "kind": "max_compression"},
                )
            if me == lo_phase:
                if liftoff == "unilateral":
                    guard = force(a, leg, lo_phase)
                else:
                    guard = x[leg]
                sysm.add_transition(
                    f"LO{leg}", src, target("air"), guard, -1, info={**info, "kind": "liftoff"}
                )

    # (pi/2)^2 - th^2, not cos th: the same zeros inside a revolution, but a sign change
    # however far a step goes. A fast flight roll (26 rad/s at k1 = 6e5 N/m) is one DOP853
    # step from th = 0.4 to -6.25, where cos th is positive again: the roll-over was
    # missed and the next touchdown reported as a return of a robot upside down.
    sysm.add_terminal("roll_over", (math.pi / 2) ** 2 - th**2, -1,
                      "rolled over (|th| reached pi/2)")
    sysm.add_terminal("body_ground", h, -1, "the body hit the ground (h reached 0)")

    mirror = ca.vertcat(h, hd, -th, -thd)
    mode_map = {
        name(a, p1, p2): name(other[a], p2, p1)
        for a, p1, p2 in itertools.product("AB", phases, phases)
    }
    s_abs = (lambda v: ca.fabs(v)) if small_angle else (lambda v: ca.sin(ca.fabs(v)))
    sysm.set_section(
        [(name(a, "air", "air"), f"TD{leg}") for a in "AB" for leg in (1, 2)],
        pre_mode=name("A", "air", "air"),
        chart=ca.vertcat(hd, th, thd),
        chart_names=("hd", "th", "thd"),
        lift=lambda q: ca.vertcat(l0 + w * s_abs(q[1]), q[0], q[1], q[2]),
        symmetry=Symmetry(mirror, mode_map),
    )
    sysm.info.update(
        {"family": "edubot", "variant": variant, "small_angle": small_angle, "liftoff": liftoff,
         "flight_mode": name("A", "air", "air"),
         "crossing_name": "touchdown",
         "crossing_hint": "a touchdown needs the landing leg compressing: hd < 0 with no roll, "
                          "-hd + w cos th thd > 0 on the landing side"}
    )
    return sysm


# --------------------------------------------------------------------- presets
_SOURCES = {
    "M": "assumed: starting value (EduBot's mass is not published; docs/model.md)",
    "J": "assumed: M w^2 / 3, the paper's 'mass distributed evenly' (uniform rod of width 2w)",
    "w": "assumed: starting value (docs/model.md)",
    "l0": "assumed: starting value (docs/model.md)",
    "g": "standard gravity",
    "k1": "paper: k1 = 1000 N/m (Figs. 5-7)",
    "k2": "paper: k2 = 2000 N/m (Figs. 5-7)",
    "B1": "assumed: starting value (docs/model.md)",
    "B2": "assumed: starting value (docs/model.md)",
    "gamma": "assumed: starting value (docs/model.md)",
}

EDUBOT = register_preset(
    Preset(
        "edubot",
        {"M": 3.3, "J": 3.3 * 0.08**2 / 3, "w": 0.08, "l0": 0.10, "g": 9.81, "k1": 1000.0,
         "k2": 2000.0, "B1": 8.0, "B2": 8.0, "gamma": 1.5},
        _SOURCES,
        derived={"J": lambda v: v["M"] * v["w"] ** 2 / 3},
        description="starting values of docs/model.md (k1, k2 from the paper, the rest assumed)",
    )
)


# the calibrated preset edubot-paper lives in its own module; importing it registers it
from . import edubot_presets  # noqa: E402, F401


# --------------------------------------------------------------------- helpers
def static_equilibrium(params) -> np.ndarray:
    """Static rest state of eq. 8 (both legs down, in assignment A)."""
    M, g, w, l0, k1, k2 = _values(params, "static_equilibrium", ("M", "g", "w", "l0", "k1", "k2"))
    h0 = l0 - g * M / 4 * (1 / k1 + 1 / k2)
    s0 = g * M / (4 * w) * (1 / k1 - 1 / k2)
    if abs(s0) >= 1:
        raise StateError(f"no static equilibrium: sin th0 = {s0:.3g} is outside [-1, 1]")
    return np.array([h0, 0.0, math.asin(s0), 0.0])


def default_energy(params) -> float:
    """``E0 = M g l0 + M 0.59^2 / 2`` of docs/model.md (level touchdown at 0.59 m/s)."""
    M, g, l0 = _values(params, "default_energy", ("M", "g", "l0"))
    return M * g * l0 + M * 0.59**2 / 2


def _values(params, owner: str, names: tuple[str, ...]) -> list[float]:
    """The named EduBot parameters of a mapping, each a finite number > 0."""
    if not isinstance(params, dict) and not hasattr(params, "keys"):
        raise ParameterError(f"{owner}: params = {params!r} is invalid: give a mapping of the "
                             f"parameters {', '.join(names)}")
    missing = [n for n in names if n not in params]
    if missing:
        raise ParameterError(f"{owner}: missing parameter{'s' if len(missing) > 1 else ''} "
                             f"{', '.join(missing)} (needs {', '.join(names)})")
    return [check_number(owner, n, params[n], 0.0, lower_strict=True, error=ParameterError)
            for n in names]


def touchdown_state(system: HybridSystem, params, hd: float, th: float, thd: float) -> np.ndarray:
    """Pre-touchdown state on the section ``l0 = h - w sin|th|`` from ``(hd, th, thd)``.

    Raises
    ------
    StateError
        ``(hd, th, thd)`` not finite real numbers, ``|th| >= pi/2`` (rolled over)
        or no touchdown: the landing leg must be compressing
        (``-hd + w cos th thd > 0`` on the landing side; ``hd < 0`` without roll).
    ParameterError
        Invalid parameters.
    """
    pv = system.param_vector(params)
    return system.section_state([hd, th, thd], pv, "touchdown_state", crossing=True)


def hd_at_energy(system: HybridSystem, params, th: float, thd: float, energy: float) -> float:
    """Touchdown ``hd < 0`` on the section with total energy ``energy`` (conservative model).

    Raises
    ------
    OptionError
        ``energy``, ``th`` or ``thd`` not a finite real number.
    ValueError
        ``energy`` below the potential energy at ``(th, thd)``.
    """
    energy = check_number("hd_at_energy", "energy", energy)
    th = check_number("hd_at_energy", "th", th, -math.pi / 2, math.pi / 2, True, True)
    thd = check_number("hd_at_energy", "thd", thd)
    pv = system.param_vector(params)
    v = system.param_dict(pv)
    x = np.asarray(system.function("lift")([0.0, th, thd], pv)).ravel()
    pot = v["M"] * v["g"] * x[0] + v["J"] * thd**2 / 2
    kin = energy - pot
    if kin < 0:
        raise StateError(f"hd_at_energy: energy = {energy:g} J is below the potential "
                         f"{pot:g} J at th = {th:g}, thd = {thd:g}: no touchdown at that energy")
    return -math.sqrt(2 * kin / v["M"])


# ----------------------------------------------------------------- persistence


def _model_from_info(info) -> HybridSystem:
    """Rebuild the model from its ``system.info`` (saved branch files)."""
    return edubot_model(str(info.get("variant", "damped")), bool(info.get("small_angle", False)),
                        str(info.get("liftoff", "rest_length")))


register_model_factory("edubot", _model_from_info)


# ----------------------------------------------------------------- named gaits
#: named period-one gaits: ``dominant`` lands first on the ``k1`` spring (leg 1 in
#: assignment A, ``th > 0`` at touchdown), ``suppressed`` on the ``k2`` spring (leg 2,
#: ``th < 0``); with ``k1 < k2`` (the paper) that is the soft and the stiff leg
GAITS = ("dominant", "suppressed")

#: first and last event of a gait's half-stride word. The mirrored closing maps
#: assignment B onto A with the legs swapped, so the touchdown that ends the
#: half-stride (in B) is on the same spring as the first one: a dominant word
#: ``TD1 ... TD2``, a suppressed word ``TD2 ... TD1``. Any other closing forces
#: ``th = 0`` (both legs landing together) and the first segment's duration to 0.
GAIT_ENDS = {"dominant": ("TD1", "TD2"), "suppressed": ("TD2", "TD1")}


@dataclass(frozen=True)
class GaitSeed:
    """A start of the gait search.

    Attributes
    ----------
    q
        Section state ``(hd, th, thd)``; ``None``: the static tilt ``th0`` of
        eq. 8 with ``hd = -0.59`` m/s, ``thd = 0``. In the conservative model
        ``hd`` is recomputed from the requested energy.
    sequence
        Event word, or ``None`` for the one the simulation from ``q`` follows.
    settle
        Mirrored returns applied to ``q`` before reading off the sequence (a
        stable gait attracts the iterates; an unstable one repels them).
    """

    q: tuple[float, float, float] | None
    sequence: str | None = None
    settle: int = 0


#: seeds tried in order by :func:`edubot_gait`; the first success landing on the
#: right leg wins. The first seed of each found gait is its edubot-preset fixed point
#: (to ~1e-2), so at the preset the first attempt succeeds.
GAIT_SEEDS: dict[tuple[str, str], tuple[GaitSeed, ...]] = {
    ("damped", "dominant"): (
        # fixed point (-0.32151403, 0.01986953, -0.77409563), stable (|l| = 0.796)
        GaitSeed((-0.32, 0.02, -0.77), "TD1 TD2 MC2 MC1 LO1 LO2 TD2"),
        # edubot-paper: (-0.12611691, 0.04979630, -0.09683128), stable (|l| = 0.555)
        GaitSeed((-0.126, 0.050, -0.097), "TD1 TD2 MC2 MC1 LO1 LO2 TD2"),
        GaitSeed((-0.32, 0.02, -0.77), None, settle=30),
        GaitSeed(None, None, settle=40),
    ),
    ("damped", "suppressed"): (
        # fixed point (-0.14630227, -0.25684926, -1.92221829), unstable (-2.188): the
        # stiff leg lands, lifts off and lands again during the soft leg's stance
        GaitSeed((-0.1463, -0.2568, -1.9222), "TD2 MC2 TD1 LO2 TD2 MC1 MC2 LO2 LO1 TD1"),
        # edubot-paper: (-0.21838664, -0.06865537, -0.92208082), stable (|l| = 0.695),
        # one stance per leg, stiff leg first
        GaitSeed((-0.218, -0.069, -0.922), "TD2 TD1 MC1 MC2 LO2 LO1 TD1"),
        # no gait with one stance per leg lands first on k2 (see edubot_gait's notes)
        GaitSeed((-0.32, -0.02, 0.77), "TD2 TD1 MC1 MC2 LO2 LO1 TD1"),
        GaitSeed((-0.59, -0.05, 0.0), None, settle=30),
    ),
    ("conservative", "dominant"): (
        # at E0: (-0.42350133, 0.10516732, -1.36589942), unstable (-1.337, -0.748)
        GaitSeed((-0.4235, 0.105, -1.366), "TD1 TD2 LO1 LO2 TD2"),
        GaitSeed((-0.4235, 0.105, -1.366), None),
    ),
    ("conservative", "suppressed"): (
        # at E0: (-0.49741313, -0.06214233, -1.22557341), unstable (4.616, 0.2166)
        GaitSeed((-0.4974, -0.0621, -1.2256), "TD2 TD1 LO1 LO2 TD1"),
        # at E0: (-0.20745140, -0.19301828, -1.36589941): the time reversal of the
        # dominant gait (same multipliers and period), also landing first on k2
        GaitSeed((-0.2075, -0.193, -1.366), "TD2 TD1 LO2 LO1 TD1"),
    ),
}


def _seed_state(system: HybridSystem, v: dict, seed: GaitSeed, energy: float | None):
    if seed.q is None:
        th0 = float(static_equilibrium(v)[2])
        hd, th, thd = -0.59, th0, 0.0
    else:
        hd, th, thd = seed.q
    if energy is not None:
        hd = hd_at_energy(system, v, th, thd, energy)
    return np.array([hd, th, thd])


def check_gait_word(system: HybridSystem, gait: str, sequence) -> tuple[str, ...]:
    """Event names of ``sequence`` after checking it can be a ``gait`` half-stride.

    Every event must leave the mode the previous one entered (from the section's
    pre-mode), and the word must start and end as :data:`GAIT_ENDS` says.

    Raises
    ------
    GaitError
        With the first offending event, the events its mode allows, or the
        required first and last events.
    """
    from edubot_opt.core.errors import GaitError

    events = tuple(sequence.split()) if isinstance(sequence, str) else tuple(sequence)
    first, last = GAIT_ENDS[gait]
    word = " ".join(events)
    if len(events) < 2 or events[0] != first or events[-1] != last:
        raise GaitError(
            f"sequence {word!r} cannot be a {gait} gait: its word must start with {first} "
            f"(first touchdown on the {'k1' if first == 'TD1' else 'k2'} spring) and end with "
            f"{last} (the mirrored closing lands on the same spring)"
        )
    mode = system.require_section().pre_mode
    for k, name in enumerate(events):
        allowed = [t.name for t in system.transitions_from(mode)]
        if name not in allowed:
            raise GaitError(
                f"sequence {word!r}: event {k} ({name}) is impossible in mode {mode}; "
                f"possible events there: {', '.join(allowed)}"
            )
        if k == len(events) - 1:
            sec = system.require_section()
            if (mode, name) not in sec.transitions or sec.symmetry.mode_map[mode] != sec.pre_mode:
                raise GaitError(
                    f"sequence {word!r} does not close: its last event {name} (in mode {mode}) "
                    "must be a touchdown from flight ending the half-stride"
                )
        mode = system.transition(mode, name).target
    return events


def _settled_word(system: HybridSystem, v: dict, q, settle: int):
    """``(q, events, note)`` after ``settle`` mirrored returns from ``q``.

    ``events`` is the word of the next return, ``None`` if the trajectory does not
    return (``note`` says why).
    """
    from edubot_opt.sim.returnmap import ReturnMap
    from edubot_opt.sim.simulate import SimOptions

    P = ReturnMap(system, v, options=SimOptions(rtol=1e-10, atol=1e-12, t_max=5.0))
    q = np.asarray(q, float)
    for n in range(settle):
        r = P.evaluate(q)
        if not r.success:
            return q, None, f"no return after {n} of {settle} settling returns ({r.message})"
        q = r.q
    r = P.evaluate(q)
    if not r.success:
        return q, None, f"no return from the seed ({r.message})"
    note = f"after {settle} returns" if settle else "from the seed"
    return q, tuple(r.events), note


def _closeness(sol) -> tuple:
    """Sort key of failed attempts: converged first, then by residual."""
    from edubot_opt.orbit.solve import ipopt_converged

    return (not ipopt_converged(sol.ipopt_status),
            float(sol.residual) if math.isfinite(sol.residual) else math.inf)


def edubot_gait(system: HybridSystem, params, gait: str, energy: float | None = None,
                sequence=None, search: bool = True, return_closest: bool = True,
                time_limit: float | None = None, **kw):
    """Solve a named period-one gait of the EduBot model.

    Searches in order, stopping at the first solution that converged, is
    admissible and lands first on the gait's spring (:func:`~edubot_opt_problems.
    edubot_search.gait_of_word`):

    1. the seeds of :data:`GAIT_SEEDS` (with ``sequence``, if given, instead of
       theirs); at the presets the first seed succeeds;
    2. continuation of the gait of the nearest registered preset along the
       straight path in parameter space to ``params``
       (:func:`~edubot_opt_problems.edubot_search.continue_from_preset`);
    3. damped model: settling from a grid of touchdown states, each settled
       period-one run of the gait's kind solved as a BVP
       (:func:`~edubot_opt_problems.edubot_search.settle_grid`).

    Steps 2 and 3 run with ``search=True`` and no ``sequence`` (an imposed word
    is searched from the seeds only).

    Parameters
    ----------
    system
        A model built by :func:`edubot_model` (damped or conservative).
    params
        Parameter mapping or vector.
    gait
        ``'dominant'`` (first touchdown ``TD1``, spring ``k1``) or
        ``'suppressed'`` (first touchdown ``TD2``, spring ``k2``).
    energy
        Conservative model only: energy of the gait (default
        :func:`default_energy`, ``E0 = M g l0 + M 0.59^2 / 2``).
    sequence
        Event word to impose (space-separated or a sequence of names); it must
        start and end as :data:`GAIT_ENDS` says.
    search
        Run steps 2 and 3 when the seeds fail (``False``: the seeds only).
    return_closest
        When nothing is found: return the closest failed BVP attempt at
        ``params`` (``True``) or raise :class:`GaitNotFoundError` (``False``).
    time_limit
        Seconds after which steps 2 and 3 start no further solve or settled run
        (``None``: no limit; each solve and simulation has its own work bound).
        The seeds always run; a search cut short says so in its message.
    **kw
        Passed to :func:`edubot_opt.orbit.gaits.solve_gait` (``transcription=``,
        ``options=``).

    Returns
    -------
    GaitSolution
        On failure (no search gave the gait) the closest failed attempt at
        ``params``, with ``success = False`` and a message stating what was
        searched: every seed and its outcome, the preset continued from and where
        it stopped, the grid and the kinds of orbit the settled runs reached.

    Raises
    ------
    GaitError
        Unknown gait, a model not built by :func:`edubot_model`, ``energy`` with
        the damped model, or a ``sequence`` that contradicts the gait.
    GaitNotFoundError
        Not found, and no attempt at ``params`` produced a BVP solution to report
        (or ``return_closest=False``); the message states what was searched.

    Notes
    -----
    Findings for the ``edubot`` preset (nonlinear, rest-length liftoff):

    * damped, dominant: ``(hd, th, thd) = (-0.32151403, 0.01986953, -0.77409563)``,
      ``TD1 TD2 MC2 MC1 LO1 LO2 TD2``, half-stride multipliers ``0.7964`` and
      ``-0.0913 +- 0.5260i``: stable.
    * damped, suppressed: ``(-0.14630227, -0.25684926, -1.92221829)``,
      ``TD2 MC2 TD1 LO2 TD2 MC1 MC2 LO2 LO1 TD1`` (the stiff leg lands, lifts off
      and lands again during the soft leg's stance), multipliers ``-2.1878, 0.8463,
      -0.1865``: unstable, so simulations never settle onto it (405 of 512 runs
      from ``th < 0`` touchdowns settle onto the dominant gait, the rest come to
      rest standing). No suppressed gait with one stance per leg exists: BVPs for
      the nine such words ``TD2 ... TD1`` (and the one-leg hop below) from 105
      seeds each never succeed (1050 runs: 472 without a guess, the scheduled
      guard never firing; 537 IPOPT failures, mostly infeasible; 41 converged but
      inadmissible, an unscheduled event inside a segment). Root finding on ``S P(q) - q``
      from 918 seeds and from the 150 best of 4264 grid points with ``th < 0``
      finds only this gait, the dominant one and a one-leg hop ``TD2 MC2 LO2 TD1``
      at ``(-0.30694442, -0.54476532, -17.13836188)`` (roll rate 17 rad/s, roll
      up to 0.97 rad; multipliers ``1.1915, -0.6628 +- 0.6436i``, unstable).
    * conservative at ``E0``: dominant ``(-0.42350133, 0.10516732, -1.36589942)``,
      ``TD1 TD2 LO1 LO2 TD2``, multipliers ``-1.3369, -0.7480`` (unstable);
      suppressed ``(-0.49741313, -0.06214233, -1.22557341)``,
      ``TD2 TD1 LO1 LO2 TD1``, multipliers ``4.6162, 0.2166`` (unstable), and
      the time reversal of the dominant gait ``(-0.20745140, -0.19301828,
      -1.36589941)``, ``TD2 TD1 LO2 LO1 TD1``, which also lands first on ``k2``
      (ask for it with ``sequence="TD2 TD1 LO2 LO1 TD1"``).

    Away from the presets, e.g. ``w = 0.10, B1 = B2 = 4, gamma = 1.35`` (``J``
    following ``M w^2 / 3``), the seeds miss both gaits, the continuation from
    ``edubot`` stops where leg 2 grazes the ground (``s = 0.37`` for the
    dominant gait), and the touchdown grid finds both, stable: dominant
    ``(-0.11463992, 0.09623487, 5.24768959)``, ``TD1 MC1 TD2 MC2 LO2 LO1 TD2``,
    spectral radius ``0.8926``; suppressed ``(-0.23013365, -0.13275928,
    -1.32932271)``, ``TD2 MC2 TD1 MC1 LO2 LO1 TD1``, ``0.8271``.
    """
    from edubot_opt.core.errors import GaitError, GaitNotFoundError

    from .edubot_search import continue_from_preset, gait_of_word, settle_grid

    if gait not in GAITS:
        raise GaitError(f"gait = {gait!r} is invalid; valid gaits: {', '.join(GAITS)}")
    variant = system.info.get("variant")
    if system.info.get("family") != "edubot" or variant not in VARIANTS:
        raise GaitError(f"named gaits need a model built by edubot_model, got {system.name}")
    v = system.param_dict(
        system.param_vector(params)
    )
    first = GAIT_ENDS[gait][0]
    if variant == "conservative":
        energy = default_energy(v) if energy is None else check_number("edubot_gait", "energy",
                                                                       energy)
    elif energy is not None:
        raise GaitError(
            f"energy = {energy!r} is only for the conservative model: the damped model's "
            "gaits are isolated (dampers and energy addition fix their energy)"
        )
    word = None if sequence is None else " ".join(check_gait_word(system, gait, sequence))
    if time_limit is not None:
        time_limit = check_number("edubot_gait", "time_limit", time_limit, lower=0.0)
    deadline = None if time_limit is None else time.monotonic() + time_limit
    sol, attempts, failed = _seed_attempts(system, v, gait, energy, word, kw)
    if sol is not None:
        return sol
    searched = list(attempts)
    if search and word is None:
        conservative = variant == "conservative"

        def preset_gait(a):
            return _seed_attempts(system, a, gait, default_energy(a) if conservative else None,
                                  None, kw)[0]

        cont = continue_from_preset(system, v, gait, preset_gait, energy=energy,
                                    energy_of=default_energy if conservative else None,
                                    deadline=deadline)
        if cont.success and gait_of_word(system, cont.solution.sequence) == gait:
            return replace(cont.solution, message=f"{cont.solution.message}; found by "
                                                  f"{cont.message}")
        searched.append(cont.message if not cont.success else
                        f"{cont.message}, but that gait lands first on "
                        f"{cont.solution.sequence[0]}, not {first}")
        if conservative:
            searched.append("no settling: the conservative map preserves area, no gait "
                            "attracts")
        else:
            from edubot_opt.orbit.gaits import solve_gait

            grid = settle_grid(system, v, gait,
                               lambda q: solve_gait(system, v, q, energy=energy, **kw),
                               deadline=deadline)
            if grid.success:
                return replace(grid.solution, message=f"{grid.solution.message}; found by "
                                                      f"{grid.message}")
            searched.append(grid.message)
            failed += [s for s in grid.failed if s.bvp is not None]  # posed a BVP
    spring = "k1" if first == "TD1" else "k2"
    msg = (f"no {gait} gait (first touchdown {first}, spring {spring}) of {system.name} found: "
           + "; ".join(searched))
    if not failed or not return_closest:
        raise GaitNotFoundError(msg)
    best = min(failed, key=_closeness)
    return replace(best, success=False, message=msg)


#: start states (chart hd, th, thd) for settling searches of the diagram: both spring
#: assignments' sides of the roll, level and rolling touchdowns
SETTLE_GRID = {"hd": (-0.59, -0.3), "th": (-0.1, -0.03, 0.03, 0.1), "thd": (-1.0, 0.0, 1.0)}


def edubot_gait_from_seeds(system: HybridSystem, params, gait: str, energy: float | None = None,
                           **kw):
    """:func:`edubot_gait` with its seeds only (``search=False``).

    For callers with a search of their own, such as parameter sweeps (seeded from
    converged neighbours) and the paper's gait finder (its own settled seeds),
    where the full search would cost about 30 s at every point without a gait.
    """
    return edubot_gait(system, params, gait, energy=energy, search=False, **kw)


def _seed_attempts(system: HybridSystem, v: dict, gait: str, energy: float | None,
                   word: str | None, kw: dict):
    """Step 1 of :func:`edubot_gait`: ``(solution or None, attempt notes, failed solutions)``."""
    from edubot_opt.core.errors import ModelError, NoReturnError
    from edubot_opt.orbit.gaits import solve_gait

    first, last = GAIT_ENDS[gait]
    seeds = GAIT_SEEDS[(system.info["variant"], gait)]
    if word is not None:
        seen, unique = set(), []
        for s in seeds:
            if s.q not in seen:
                seen.add(s.q)
                unique.append(GaitSeed(s.q, word, 0))
        seeds = tuple(unique)
    attempts, failed = [], []
    for k, seed in enumerate(seeds, 1):
        what = (f"attempt {k} ({seed.sequence or 'sequence from simulation'}"
                + (f", settle {seed.settle}" if seed.settle else ""))
        try:
            q = _seed_state(system, v, seed, energy)
        except ValueError as exc:
            attempts.append(f"{what}): no seed: {exc}")
            continue
        what += f", seed {np.array2string(q, precision=4, separator=', ')})"
        seq = seed.sequence
        if seq is None or seed.settle:
            q, events, why = _settled_word(system, v, q, seed.settle)
            if events is None:
                attempts.append(f"{what}: {why}")
                continue
            if events[0] != first or events[-1] != last:
                attempts.append(
                    f"{what}: {why} the simulation follows {' '.join(events)} (th = "
                    f"{q[1]:.6g}), not a period-one {gait} word {first} ... {last}"
                )
                continue
            seq = seq or " ".join(events)
        try:
            sol = solve_gait(system, v, q, sequence=seq, energy=energy, **kw)
        except (ModelError, NoReturnError) as exc:
            attempts.append(f"{what}: {' '.join(str(exc).split())}")
            continue
        if sol.success and sol.sequence[0] == first:
            return sol, attempts, failed
        attempts.append(f"{what}: {sol.message}")
        if sol.bvp is not None:  # else no BVP was posed (no return, no guess): nothing to rank
            failed.append(sol)
    return None, attempts, failed


# ---------------------------------------------------------------- command line
from edubot_opt.model.registry import ModelEntry, NamedGait, register_model  # noqa: E402


def gait_seed(variant: str, gait: str) -> GaitSeed:
    """The first seed of a named gait: its fixed point at the ``edubot`` preset (to ~1e-2).

    The one source of the EduBot gait seeds for the command line, the stride
    controller and the design optimiser.
    """
    return GAIT_SEEDS[(variant, gait)][0]


for _variant in VARIANTS:
    register_model(ModelEntry(
        _variant, "edubot", functools.partial(edubot_model, _variant), preset="edubot",
        gaits={g: NamedGait(gait_seed(_variant, g).q, gait_seed(_variant, g).sequence,
                            energy=default_energy if _variant == "conservative" else None,
                            description=f"EduBot {g} gait")
               for g in GAITS},
        gait_finder=edubot_gait, options=("small_angle", "liftoff"),
        description="EduBot roll model, " + ("dampers B1, B2 and stiffness gamma*k after maximum "
                                             "compression" if _variant == "damped"
                                             else "springs only (eq. 7)"),
    ))


# ------------------------------------------------------------ symmetric hop
#: the vertical hop's words: both legs touch down, reach maximum compression and
#: lift off together (coincident events, see edubot_opt.orbit.coincident)
SYMMETRIC_HOP_WORDS = {"damped": "TD1+TD2 MC1+MC2 LO1+LO2 TD2",
                       "conservative": "TD1+TD2 LO1+LO2 TD2"}


def edubot_symmetric_hop(system: HybridSystem, params, energy: float | None = None,
                         hd: float | None = None, **kw):
    """Solve the symmetric vertical hop (``th = thd = 0``, both legs together).

    Parameters
    ----------
    system
        A model built by :func:`edubot_model`.
    params
        Parameter mapping or vector; needs ``k1 = k2`` (and ``B1 = B2`` when damped).
    energy
        Conservative model only (default :func:`default_energy`).
    hd
        Damped model: a guess of the touchdown rate; default: the sign change of
        ``hd' - hd`` of the vertical return map nearest to -0.59 m/s, found on a
        grid of touchdown rates from -0.05 to -3.5 m/s.
    **kw
        Passed to :func:`edubot_opt.orbit.coincident.solve_coincident`.

    Returns
    -------
    CoincidentGait
        Its ``one_sided()`` gives the one-sided Floquet analysis.

    Raises
    ------
    GaitError
        Not an EduBot model, ``k1 != k2`` or ``B1 != B2`` (then ``th = thd = 0``
        is not invariant: the torque ``w cos th (F2 - F1)`` is ``w (B2 - B1) xd``
        or ``w (k2 - k1) x`` in stance), or ``energy`` with the damped model.
    GaitNotFoundError
        Damped model without ``hd``: the vertical return map has no fixed point
        on the grid (the message gives ``hd' - hd`` there).

    Notes
    -----
    At ``k1 = k2 = 2000`` N/m: the ``edubot`` preset's vertical hop gains speed at
    every bounce (``hd' - hd`` from -0.044 to -0.113 m/s between -0.05 and -3.5 m/s;
    the energy added at maximum compression exceeds the dampers' loss) until the
    body hits the ground: there is no symmetric hop. ``edubot-paper`` has
    ``B2 = 2 B1``: the vertical motion is not invariant. With ``B1 = B2 = 10``
    (otherwise ``edubot``) the hop exists at ``hd = -0.85549166`` m/s (half-stride
    0.2712 s); multipliers ``4.6412, 0.9388`` (heave), ``0.2823`` in every order of
    the coincident events: unstable in roll. Conservative at ``E0``: ``hd = -0.59``,
    0.2361 s, roll multipliers ``2.7968, 0.3576`` in every order: unstable.
    """
    from edubot_opt.core.errors import GaitError, GaitNotFoundError
    from edubot_opt.orbit.coincident import solve_coincident
    from edubot_opt.sim.returnmap import ReturnMap
    from edubot_opt.sim.simulate import SimOptions

    variant = system.info.get("variant")
    if system.info.get("family") != "edubot" or variant not in VARIANTS:
        raise GaitError(f"the symmetric hop needs a model built by edubot_model, got {system.name}")
    v = system.param_dict(
        system.param_vector(params))
    pairs = [("k1", "k2")] + ([("B1", "B2")] if variant == "damped" else [])
    for a, b in pairs:
        if v[a] != v[b]:
            raise GaitError(
                f"no symmetric hop with {a} = {v[a]:g} != {b} = {v[b]:g}: on th = thd = 0 the "
                f"torque w cos th (F2 - F1) is not zero in stance, so the vertical motion is "
                "not invariant")
    word = SYMMETRIC_HOP_WORDS[variant]
    p = system.param_vector(v)
    if variant == "conservative":
        energy = (default_energy(v) if energy is None
                  else check_number("edubot_symmetric_hop", "energy", energy))
        q = [hd_at_energy(system, v, 0.0, 0.0, energy), 0.0, 0.0]
        return solve_coincident(system, p, word, q, energy=energy, **kw)
    if energy is not None:
        raise GaitError(f"energy = {energy!r} is only for the conservative model")
    if hd is None:
        P = ReturnMap(system, p, options=SimOptions(rtol=1e-10, atol=1e-12, t_max=5.0))
        grid = -np.linspace(0.05, 3.5, 70)
        gain = []
        for h in grid:
            r = P.evaluate([h, 0.0, 0.0])
            gain.append(r.q[0] - h if r.success else math.nan)
        gain = np.array(gain)
        brackets = [i for i in range(len(grid) - 1)
                    if np.isfinite(gain[i]) and np.isfinite(gain[i + 1])
                    and gain[i] * gain[i + 1] <= 0]
        if not brackets:
            ok = np.isfinite(gain)
            raise GaitNotFoundError(
                f"no symmetric hop of {system.name}: the vertical return map has no fixed point "
                f"for touchdown rates {grid[0]:g} to {grid[ok][-1]:g} m/s (hd' - hd from "
                f"{np.min(gain[ok]):.3g} to {np.max(gain[ok]):.3g} m/s"
                + ("" if ok.all() else f"; below {grid[ok][-1]:g} m/s no return") + ")")
        zs = [grid[i] - gain[i] * (grid[i + 1] - grid[i]) / (gain[i + 1] - gain[i])
              for i in brackets]
        hd = float(min(zs, key=lambda z: abs(z + 0.59)))
    return solve_coincident(system, p, word, [hd, 0.0, 0.0], **kw)
