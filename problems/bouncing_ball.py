r"""Ball bouncing on a sinusoidally vibrating table: closed-form fold and period doubling.

States ``(y, v, phi)``: ball height, ball velocity and table phase, with
``phi' = omega``; the table height is ``A sin(phi)``. One mode (free flight,
``y'' = -g``) and one self-transition, the impact: the guard ``y - A sin(phi)``
crosses zero downwards and the reset is the restitution law in the table frame,

    v+ = -e v- + (1 + e) A omega cos(phi)        (y, phi unchanged).

The section is the impact, chart ``(phi, v)`` on the pre-impact state and lift
``y = A sin(phi)``. Since ``phi`` grows without bound, an orbit that repeats
after ``n`` table periods closes with ``phi -> phi - 2 pi n``: the section
symmetry is ``S(y, v, phi) = (y, v, phi - 2 pi)`` with the identity mode map,
so ``closing='symmetry'`` poses the period-one orbit (one impact per table
period ``T = 2 pi / omega``).

Period-one orbit
----------------
Post-impact velocity ``u``, impact phase ``phi``, next impact after exactly
``T``: the ball must come back to the same table height ``A sin(phi + 2 pi) =
A sin(phi)``, so ``u T - g T^2 / 2 = 0``, i.e. ``u = g T / 2`` and the
pre-impact velocity is ``v* = u - g T = -g T / 2``. The restitution law then
gives ``g T / 2 = e g T / 2 + (1 + e) A omega cos(phi)``:

    cos(phi*) = g T (1 - e) / (2 A omega (1 + e)),

two orbits ``phi* = +-arccos(.)`` (the table moves up at both impacts). They
exist for ``A >= A_f = g T (1 - e) / (2 omega (1 + e))`` and merge at the fold
(saddle-node) ``A = A_f``, ``phi* = 0``.

Impact-map Jacobian
-------------------
From a pre-impact state ``(phi, v)`` the post-impact velocity is
``u = -e v + (1 + e) A omega cos(phi)`` and the flight time ``tau`` to the next
impact solves the implicit equation

    F(tau, phi, u) = A sin(phi) + u tau - g tau^2 / 2 - A sin(phi + omega tau) = 0;

then ``phi' = phi + omega tau`` and ``v' = u - g tau``. With

    F_tau = u - g tau - A omega cos(phi') = v' - A omega cos(phi')
            (the relative impact velocity, < 0 for a transversal impact),
    F_phi = A (cos(phi) - cos(phi')),    F_u = tau,

the implicit-function theorem gives ``dtau = -(F_phi dphi + F_u du) / F_tau``
with ``du = -(1 + e) A omega sin(phi) dphi - e dv``, hence

    d phi' = d phi + omega dtau,    d v' = du - g dtau

(:func:`impact_jacobian`). At the period-one orbit ``tau = T``, ``phi' = phi +
2 pi`` so ``F_phi = 0``, and ``-F_tau = D = g T / 2 + A omega cos(phi*) =
g T / (1 + e)``, independent of ``A``. With ``a = omega T / D`` and
``b = 1 - g T / D = -e``:

    J = [[1 - a s, -e a], [-b s, -e b]],    s = (1 + e) A omega sin(phi*),

    det J = -e b = e^2,
    tr J  = 1 + e^2 - (1 + e)^2 omega^2 A sin(phi*) / g.

A multiplier ``+1`` (``1 - tr + det = 0``) needs ``sin(phi*) = 0``: the fold.
The orbit with ``sin(phi*) < 0`` is a saddle (``tr > 1 + e^2``, one multiplier
``> 1``); the one with ``sin(phi*) > 0`` is stable just above the fold and
loses stability at the period doubling ``1 + tr + det = 0``:

    A sin(phi*) = 2 g (1 + e^2) / (omega^2 (1 + e)^2),

i.e. ``A_pd = sqrt(A_f^2 + (2 g (1 + e^2) / (omega^2 (1 + e)^2))^2)``
(:func:`pd_amplitude` also solves ``1 + tr + det = 0`` with ``brentq`` on the
closed-form trace as a cross-check).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from edubot_opt.core.errors import GaitNotFoundError, OptionError
from edubot_opt.model.hybrid import HybridSystem, Parameter, StateVar, Symmetry
from edubot_opt.model.presets import Preset, register_preset

__all__ = [
    "bouncing_ball_model",
    "period_one_orbit",
    "fold_amplitude",
    "pd_amplitude",
    "impact_jacobian",
    "period_one_jacobian",
    "period_one_multipliers",
    "graze_amplitude",
    "pd_graze_restitution",
    "BOUNCING_BALL",
    "MODE",
]

MODE = "flight"


@functools.cache
def bouncing_ball_model(ceiling: bool = False) -> HybridSystem:
    """Build the ball on a vibrating table.

    Parameters
    ----------
    ceiling
        Add a fixed ceiling at height ``H`` (parameter, default 2 m): a second
        self-transition ``ceiling`` (guard ``y - H`` crossing upwards, reset
        ``v -> -e v``). The period-one orbit's apex is ``A sin(phi*) + g T^2 / 8``
        (:func:`graze_amplitude`): below ``H`` the ceiling is never touched, and
        where the apex reaches ``H`` the orbit grazes it (a sequence boundary).

    Returns
    -------
    HybridSystem
        States ``y, v, phi``; parameters ``g > 0``, ``A >= 0``, ``omega > 0``,
        ``e`` in ``(0, 1)`` (and ``H``); one mode ``'flight'`` with the
        self-transition ``impact`` (the section, chart ``(phi, v)`` before the
        impact) and the symmetry ``phi -> phi - 2 pi``.
    """
    params = [
        Parameter("g", 9.81, "m/s^2", lower=0.0, lower_strict=True, description="gravity"),
        Parameter("A", 0.3, "m", lower=0.0, description="table amplitude"),
        Parameter("omega", 2 * math.pi, "rad/s", lower=0.0, lower_strict=True,
                  description="table angular frequency"),
        Parameter("e", 0.5, "", lower=0.0, upper=1.0, lower_strict=True, upper_strict=True,
                  description="coefficient of restitution"),
    ]
    if ceiling:
        params.append(Parameter("H", 2.0, "m", description="ceiling height"))
    sysm = HybridSystem(
        "bouncing-ball-ceiling" if ceiling else "bouncing-ball",
        [
            StateVar("y", "m", "ball height"),
            StateVar("v", "m/s", "ball velocity"),
            StateVar("phi", "rad", "table phase (table height A sin phi)"),
        ],
        params,
        description="ball bouncing on a sinusoidally vibrating table (restitution impacts)"
                    + (", under a ceiling" if ceiling else ""),
    )
    y, v, phi = (sysm.sym(n) for n in ("y", "v", "phi"))
    g, A, omega, e = (sysm.sym(n) for n in ("g", "A", "omega", "e"))
    table = A * ca.sin(phi)
    sysm.add_mode(
        MODE, ca.vertcat(v, -g, omega),
        outputs={"gap": y - table, "E": v**2 / 2 + g * y},
    )
    sysm.add_transition(
        "impact", MODE, MODE, y - table, -1,
        reset=ca.vertcat(y, -e * v + (1 + e) * A * omega * ca.cos(phi), phi),
        info={"kind": "impact"},
    )
    if ceiling:
        sysm.add_transition("ceiling", MODE, MODE, y - sysm.sym("H"), +1,
                            reset=ca.vertcat(y, -e * v, phi), info={"kind": "impact"})
    sysm.set_section(
        [(MODE, "impact")],
        pre_mode=MODE,
        chart=ca.vertcat(phi, v),
        chart_names=("phi", "v"),
        lift=lambda q: ca.vertcat(A * ca.sin(q[0]), q[1], q[0]),
        symmetry=Symmetry(ca.vertcat(y, v, phi - 2 * math.pi), {MODE: MODE}),
    )
    sysm.info.update({"family": "bouncing_ball", **({"ceiling": True} if ceiling else {})})
    return sysm


def _values(params: Mapping[str, float]) -> tuple[float, float, float, float]:
    m = bouncing_ball_model()
    v = m.param_dict(m.param_vector({k: x for k, x in params.items() if k != "H"},
                                    defaults=True))
    return v["g"], v["A"], v["omega"], v["e"]


def fold_amplitude(params: Mapping[str, float]) -> float:
    """``A_f = g T (1 - e) / (2 omega (1 + e))``: period-one orbits exist for ``A >= A_f``."""
    g, _, omega, e = _values(params)
    T = 2 * math.pi / omega
    return g * T * (1 - e) / (2 * omega * (1 + e))


def period_one_orbit(params: Mapping[str, float], branch: int = +1) -> np.ndarray:
    """Chart point ``(phi*, v*)`` (pre-impact) of the period-one orbit.

    Parameters
    ----------
    params
        Parameter values (validated; defaults fill the rest).
    branch
        ``+1``: ``phi* = arccos(c) >= 0`` (stable above the fold up to the period
        doubling); ``-1``: ``phi* = -arccos(c)`` (a saddle).

    Returns
    -------
    numpy.ndarray
        ``(phi*, -g T / 2)`` with ``cos(phi*) = A_f / A``.

    Raises
    ------
    GaitNotFoundError
        Below the fold (``A < A_f``), where no period-one orbit exists.
    """
    if isinstance(branch, bool) or branch not in (1, -1):
        raise OptionError(f"period_one_orbit: branch must be +1 or -1, got {branch!r}")
    g, A, omega, _ = _values(params)
    c = fold_amplitude(params) / A if A > 0 else math.inf
    if c > 1:
        raise GaitNotFoundError(f"no period-one orbit: A = {A:g} is below the fold A_f = "
                         f"{fold_amplitude(params):.10g}")
    return np.array([branch * math.acos(c), -g * math.pi / omega])


def impact_jacobian(params: Mapping[str, float], phi: float, v: float, tau: float) -> np.ndarray:
    """Jacobian of the impact map ``(phi, v) -> (phi', v')`` (pre-impact to pre-impact).

    ``tau`` is the flight time to the next impact (a root of the implicit
    equation in the module docstring; it is not checked here). The map is
    unwrapped: ``phi' = phi + omega tau`` (the symmetry's ``- 2 pi`` has unit
    derivative).
    """
    g, A, omega, e = _values(params)
    u = -e * v + (1 + e) * A * omega * math.cos(phi)
    phi1 = phi + omega * tau
    F_tau = u - g * tau - A * omega * math.cos(phi1)
    F_phi = A * (math.cos(phi) - math.cos(phi1))
    F_u = tau
    du = np.array([-(1 + e) * A * omega * math.sin(phi), -e])  # d u / d (phi, v)
    dtau = -(F_phi * np.array([1.0, 0.0]) + F_u * du) / F_tau
    return np.vstack([np.array([1.0, 0.0]) + omega * dtau, du - g * dtau])


def period_one_jacobian(params: Mapping[str, float], branch: int = +1) -> np.ndarray:
    """Closed-form Jacobian ``J`` of the impact map at the period-one orbit."""
    g, A, omega, e = _values(params)
    phi, _ = period_one_orbit(params, branch)
    T = 2 * math.pi / omega
    D = g * T / (1 + e)
    a, b = omega * T / D, -e
    s = (1 + e) * A * omega * math.sin(phi)
    return np.array([[1 - a * s, -e * a], [-b * s, -e * b]])


def _trace(params: Mapping[str, float], branch: int = +1) -> float:
    """``tr J = 1 + e^2 - (1 + e)^2 omega^2 A sin(phi*) / g``."""
    g, A, omega, e = _values(params)
    phi, _ = period_one_orbit(params, branch)
    return 1 + e**2 - (1 + e) ** 2 * omega**2 * A * math.sin(phi) / g


def period_one_multipliers(params: Mapping[str, float], branch: int = +1) -> np.ndarray:
    """Multipliers (roots of ``m^2 - tr m + e^2``), sorted by decreasing modulus."""
    _, _, _, e = _values(params)
    tr = _trace(params, branch)
    m = np.roots([1.0, -tr, e**2]).astype(complex)
    return m[np.lexsort((-m.imag, -np.abs(m)))]


def pd_amplitude(params: Mapping[str, float], method: str = "closed") -> float:
    """Amplitude ``A_pd`` of the period doubling on the ``branch=+1`` orbit.

    ``method='closed'``: ``sqrt(A_f^2 + (2 g (1 + e^2) / (omega^2 (1 + e)^2))^2)``;
    ``method='brentq'``: the root of ``1 + tr J(A) + e^2`` between ``A_f`` and
    ``10 A_pd`` (the trace decreases monotonically in ``A`` on this branch).
    """
    g, _, omega, e = _values(params)
    A_f = fold_amplitude(params)
    K = 2 * g * (1 + e**2) / (omega**2 * (1 + e) ** 2)
    closed = math.hypot(A_f, K)
    if method == "closed":
        return closed
    if method != "brentq":
        raise OptionError(f"method must be 'closed' or 'brentq', got {method!r}")
    base = dict(params)

    def f(A: float) -> float:
        return 1 + _trace({**base, "A": A}) + e**2

    return brentq(f, A_f, 10 * closed, xtol=1e-15, rtol=4 * np.finfo(float).eps)


def graze_amplitude(params: Mapping[str, float]) -> float:
    """Amplitude where the period-one orbit (``branch=+1``) grazes the ceiling ``H``.

    The ball leaves the table at ``y* = A sin(phi*)`` with ``u = g T / 2`` and
    rises to ``y* + u^2 / (2 g) = A sin(phi*) + g T^2 / 8``; with ``cos(phi*) =
    A_f / A`` the apex equals ``H`` at ``A_g = sqrt(A_f^2 + (H - g T^2 / 8)^2)``
    (``H > g T^2 / 8``, so that ``sin(phi*) > 0``). Above ``A_g`` the orbit hits
    the ceiling.
    """
    g, _, omega, _ = _values(params)
    if "H" not in params:
        raise OptionError("graze_amplitude: give the ceiling height H")
    T = 2 * math.pi / omega
    Hs = float(params["H"]) - g * T**2 / 8
    if Hs <= 0:
        raise OptionError(f"graze_amplitude: H = {params['H']:g} must exceed g T^2 / 8 = "
                          f"{g * T**2 / 8:.10g} (the apex of the orbit at the fold)")
    return math.hypot(fold_amplitude(params), Hs)


def pd_graze_restitution(params: Mapping[str, float]) -> float:
    """Restitution ``e`` where the period-doubling and ceiling-grazing curves meet.

    On the period-doubling curve ``A sin(phi*) = K(e) = 2 g (1 + e^2) / (omega^2
    (1 + e)^2)`` and at grazing ``A sin(phi*) = H - g T^2 / 8``: with ``r = (H - g
    T^2 / 8) omega^2 / (2 g)``, ``(1 - r) e^2 - 2 r e + (1 - r) = 0``, whose root
    in ``(0, 1)`` is returned (``1/2 < r < 1``).
    """
    g, _, omega, _ = _values(params)
    T = 2 * math.pi / omega
    r = (float(params["H"]) - g * T**2 / 8) * omega**2 / (2 * g)
    if not 0.5 < r < 1:
        raise OptionError(f"pd_graze_restitution: the curves meet for 0 < e < 1 only if "
                          f"1/2 < r < 1, got r = {r:.10g}")
    a = 1 - r
    return (r - math.sqrt(r * r - a * a)) / a


_SOURCE = "assumed: textbook values"
BOUNCING_BALL = register_preset(
    Preset(
        "bouncing-ball",
        {"g": 9.81, "A": 0.3, "omega": 2 * math.pi, "e": 0.5},
        {"g": _SOURCE + " (standard gravity)", "A": _SOURCE, "omega": _SOURCE + " (1 Hz)",
         "e": _SOURCE},
        description="ball on a 1 Hz table, restitution 0.5, between the fold and the period "
                    "doubling (textbook values)",
    )
)


# ----------------------------------------------------------------- persistence
from edubot_opt.model.registry import register_model_factory  # noqa: E402

register_model_factory("bouncing_ball",
                       lambda info: bouncing_ball_model(bool(info.get("ceiling", False))))

from edubot_opt.model.registry import ModelEntry, NamedGait, register_model  # noqa: E402

register_model(ModelEntry(
    "bouncing_ball", "bouncing_ball", bouncing_ball_model, preset="bouncing-ball",
    gaits={"period_one": NamedGait(period_one_orbit, "impact impact",
                                   description="one impact per table period (the stable branch)")},
    description="ball bouncing on a vibrating table",
))
