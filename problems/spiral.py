"""Linear spiral of the paper's Appendix A: a closed-form check of return maps.

``xdot = (sigma I + omega J) x`` with ``J = [[0, 1], [-1, 0]]``, i.e.
``x1' = sigma x1 + omega x2``, ``x2' = -omega x1 + sigma x2``: clockwise rotation
in the ``(x1, x2)`` plane at rate ``omega`` with growth rate ``sigma``.

With the paper's angle ``theta = atan2(x1, x2)`` the section ``theta = 0`` is the
half-line ``x1 = 0, x2 > 0``; there ``x1' = omega x2 > 0``, so the section is the
*upward* zero crossing of ``x1`` (the downward one is the half-line ``x2 < 0``).
The chart is ``rho = x2`` and the return map is ``rho -> exp(2 pi sigma / omega) rho``
(eq. 35), reached after the period ``2 pi / omega``.
"""

from __future__ import annotations

import functools
import math

import casadi as ca

from edubot_opt.core.validate import check_number
from edubot_opt.model.hybrid import HybridSystem, Parameter, StateVar
from edubot_opt.model.registry import register_model_factory

__all__ = ["spiral_model", "spiral_multiplier", "MODE"]

MODE = "spiral"


@functools.cache
def spiral_model() -> HybridSystem:
    """Build the Appendix A spiral as a one-mode hybrid system.

    Returns
    -------
    HybridSystem
        States ``x1, x2``; parameters ``sigma`` (any finite value) and
        ``omega > 0``; one mode ``'spiral'`` with a self-transition ``theta0``
        (identity reset) that is the section, chart ``rho = x2``.
    """
    sysm = HybridSystem(
        "spiral",
        [StateVar("x1", "", "first coordinate"), StateVar("x2", "", "second coordinate")],
        [
            Parameter("sigma", -0.1, "1/s", description="growth rate"),
            Parameter("omega", 1.0, "rad/s", lower=0.0, lower_strict=True,
                      description="rotation rate (clockwise in the x1-x2 plane)"),
        ],
        description="linear spiral xdot = (sigma I + omega J) x of the paper's Appendix A",
    )
    x1, x2 = sysm.sym("x1"), sysm.sym("x2")
    sigma, omega = sysm.sym("sigma"), sysm.sym("omega")
    rho = ca.sqrt(x1**2 + x2**2)
    sysm.add_mode(
        MODE,
        ca.vertcat(sigma * x1 + omega * x2, -omega * x1 + sigma * x2),
        outputs={"rho": rho, "theta": ca.atan2(x1, x2)},
    )
    # x1 crosses 0 upwards exactly on the half-line x2 > 0 (theta = 0)
    sysm.add_transition("theta0", MODE, MODE, x1, +1, info={"kind": "section"})
    sysm.set_section(
        [(MODE, "theta0")],
        pre_mode=MODE,
        chart=ca.vertcat(x2),
        chart_names=("rho",),
        lift=lambda q: ca.vertcat(0, q[0]),
    )
    sysm.info.update({"family": "spiral"})
    return sysm


def spiral_multiplier(sigma: float, omega: float) -> float:
    """Closed-form return-map multiplier ``exp(2 pi sigma / omega)`` (eq. 35).

    Parameters
    ----------
    sigma, omega
        Growth and rotation rates (``omega > 0``).

    Returns
    -------
    float
    """
    sigma = check_number("spiral_multiplier", "sigma", sigma)
    omega = check_number("spiral_multiplier", "omega", omega, 0.0, lower_strict=True)
    return math.exp(2 * math.pi * sigma / omega)


# ----------------------------------------------------------------- persistence

register_model_factory("spiral", lambda info: spiral_model())

from edubot_opt.model.registry import ModelEntry, register_model  # noqa: E402

register_model(ModelEntry("spiral", "spiral", spiral_model, start=(1.0,),
                          description="linear spiral (the return-map check of Appendix A)"))
