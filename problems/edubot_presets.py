"""Calibrated EduBot preset ``edubot-paper`` (search documented in ``notebooks/calibration.py``).

The paper gives only ``k1 = 1000``, ``k2 = 2000`` N/m; the starting preset ``edubot``
(the starting values of ``docs/model.md``) fails claim (ii): its suppressed gait is unstable.
``edubot-paper`` keeps every value of ``edubot`` but two:

* ``B2 = 2 B1``: the stiff "leg" is the front and back legs together, two legs
  like the middle one, so it has twice the damping as it has twice the
  stiffness (``k2 = 2 k1``); ``B1 = 8`` N s/m as in ``edubot``;
* ``gamma = 1.56`` (``edubot``: 1.5).

The search (``data/calibration_scan.csv``): with ``B2 = 2 B1``, a stable dominant
and a stable suppressed gait coexist at ``k1 = 1000`` only in a band of ``gamma``
0.01-0.18 wide that drifts up with the damping (``B1 = 8``: 1.50-1.58). The full
claims table was computed at 42 points of that band; this one was chosen by the
notebook's stated rule (most claims holding, then deepest inside the band) when
claim (v) was judged by the leg landing first, which counted a soft-leg-first
period-two orbit as the dominant gait; all five claims held here and only here.
Judged by orbit, as the claims table does now, (v) holds at none of the 42
points and (i)-(iv) hold here and at 21 others; the preset is kept so that the
numbers published for it stay valid (the notebook says which point the rule
would pick today).

The body values are no calibration lever: with ``J = M w^2 / 3`` the model is
invariant under ``(M, w, l0) -> a (M, w, l0)``, ``B -> sqrt(a) B`` (times
``sqrt(a)`` longer), and ``l0`` only moves the ground; ``w`` alone rescales the
roll and barely changes the multipliers (see the notebook and
``tests/test_calibration.py``).

Importing this module registers the preset (``get_preset('edubot-paper')``).
"""

from __future__ import annotations

from edubot_opt.model.presets import Preset, register_preset

__all__ = ["EDUBOT_PAPER"]

_CAL = "(see notebooks/calibration.py and data/calibration_scan.csv)"

_VALUES = {
    "M": 3.3,
    "J": 3.3 * 0.08**2 / 3,
    "w": 0.08,
    "l0": 0.10,
    "g": 9.81,
    "k1": 1000.0,
    "k2": 2000.0,
    "B1": 8.0,
    "B2": 16.0,
    "gamma": 1.56,
}

_SOURCES = {
    "M": "assumed: edubot starting value, kept; with J = M w^2/3 the model is invariant "
         f"under (M, w, l0) -> a (M, w, l0), B -> sqrt(a) B, so M is no calibration lever {_CAL}",
    "J": "assumed: M w^2 / 3, the paper's 'mass distributed evenly' (uniform rod of width 2w)",
    "w": "assumed: edubot starting value, kept; w alone rescales the roll angle "
         f"(th ~ 1/w) and barely changes the multipliers {_CAL}",
    "l0": f"assumed: edubot starting value, kept; l0 only moves the ground {_CAL}",
    "g": "standard gravity",
    "k1": "paper: k1 = 1000 N/m (Figs. 5-7)",
    "k2": "paper: k2 = 2000 N/m (Figs. 5-7)",
    "B1": "assumed: edubot starting value, kept (per-leg damping ratio "
          "B1 / (2 sqrt(k1 M)) = 0.070)",
    "B2": "assumed: B2 = 2 B1, the front and back legs are two legs like the middle one (as "
          f"k2 = 2 k1); with B2 = B1 (edubot) the suppressed gait is unstable {_CAL}",
    "gamma": "calibrated: a point of the scanned (B1, gamma) band (B2 = 2 B1) where a stable "
             "dominant and a stable suppressed gait coexist at k1 = 1000 and the paper's "
             "claims (i)-(iv) hold in the quick run (claim (v) held only here when judged by "
             "the leg landing first; judged by orbit it holds nowhere in the band); band at "
             f"B1 = 8: 1.50-1.58 {_CAL}",
}

EDUBOT_PAPER = register_preset(
    Preset(
        "edubot-paper",
        _VALUES,
        _SOURCES,
        derived={"J": lambda v: v["M"] * v["w"] ** 2 / 3},
        description="calibrated to the paper's claims: k1, k2 from the paper, B1 = 8 and the "
                    "body as edubot, B2 = 2 B1, gamma = 1.56 calibrated",
    )
)
