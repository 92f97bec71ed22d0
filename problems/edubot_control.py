"""EduBot roll model with per-stride inputs: stiffness factors of the two springs.

The model of :mod:`edubot_opt_problems.edubot` with two more parameters, the
control inputs

* ``u1``: factor on the ``k1`` spring (the soft, middle leg),
* ``u2``: factor on the ``k2`` spring (front and back legs),

so that every spring force, the energy and (in the damped model) the stiffness
``gamma k`` after maximum compression use ``u1 k1`` and ``u2 k2``. Both default
to 1, where the model is the plain EduBot model.

A stride-to-stride controller sets them once per half-stride, at the
touchdown section (both legs are in the air just before it): the factors
hold for the whole following stance of each spring. In the mirrored frame of
the half-stride map the ``k1`` spring is always on leg 1, so ``u1`` is "the
factor of the leg that lands first" for the dominant gait. In the
conservative model a factor changed in flight does not change the energy
(no spring is compressed) and a factor held over a stance keeps it
conserved, so the controlled map keeps the energy level.

The model is built with the public API by
:func:`edubot_opt.study.control.with_parameter_factors` (every expression of the
plain model with ``k_i -> u_i k_i`` substituted), so it is the plain model by
construction.
"""

from __future__ import annotations

import functools

from edubot_opt_problems.edubot import edubot_model

from edubot_opt.model.hybrid import HybridSystem, Parameter
from edubot_opt.model.registry import register_model_factory
from edubot_opt.study.control import with_parameter_factors

__all__ = ["INPUTS", "edubot_control_model"]

#: the control inputs, in order
INPUTS = ("u1", "u2")

_INPUT_PARAMETERS = (
    Parameter("u1", 1.0, "", lower=0.0, lower_strict=True,
              description="stiffness factor of the k1 spring for the current half-stride "
              "(control input)", optional=True),
    Parameter("u2", 1.0, "", lower=0.0, lower_strict=True,
              description="stiffness factor of the k2 spring for the current half-stride "
              "(control input)", optional=True),
)


@functools.cache
def edubot_control_model(
    variant: str = "conservative", small_angle: bool = False, liftoff: str = "rest_length"
) -> HybridSystem:
    """EduBot model with the stiffness factors ``u1``, ``u2`` as parameters.

    Parameters
    ----------
    variant, small_angle, liftoff
        As for :func:`edubot_opt_problems.edubot.edubot_model`.

    Returns
    -------
    HybridSystem
        Parameters: those of the plain model, then ``u1``, ``u2`` (default 1);
        ``info['inputs'] == ('u1', 'u2')``.
    """
    base = edubot_model(variant, small_angle, liftoff)
    system = with_parameter_factors(
        base, {"k1": _INPUT_PARAMETERS[0], "k2": _INPUT_PARAMETERS[1]},
        name=base.name.replace("edubot-", "edubot-control-", 1),
        family="edubot_control",
    )
    system.description = (base.description + " Control inputs u1, u2 multiply the spring "
                          "constants k1, k2 (one value per half-stride).")
    return system


def _model_from_info(info) -> HybridSystem:
    """Rebuild the model from its ``system.info`` (saved branch files)."""
    return edubot_control_model(str(info.get("variant", "conservative")),
                                bool(info.get("small_angle", False)),
                                str(info.get("liftoff", "rest_length")))


register_model_factory("edubot_control", _model_from_info)
