"""The calibrated preset ``edubot-paper`` (problems/edubot_presets.py, notebooks/calibration.py).

Checked against independent references, not against the numbers typed in the
preset module:

* both period-one gaits at ``k1 = 1000``: the BVP fixed points return to
  themselves under an adaptive simulation (rtol 1e-12) and their multipliers
  agree with a finite-difference Jacobian of that simulation;
* the similarity law that makes the body values no calibration lever: scaling
  ``(M, w, l0)`` by ``a`` and ``B1, B2`` by ``sqrt(a)`` maps every orbit onto an
  orbit with the same angles, times ``sqrt(a)`` longer, the same multipliers;
  shifting ``l0`` changes nothing at all (it only moves the ground);
* the calibration scan stored in ``data/calibration_scan.csv`` is reproduced
  by a fresh solve at one of its points.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from edubot_opt_problems.edubot import edubot_gait, edubot_model
from edubot_opt_problems.edubot_presets import EDUBOT_PAPER

from edubot_opt.model.presets import get_preset
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

SCAN = Path(__file__).resolve().parents[1] / "data" / "calibration_scan.csv"
#: reference simulation: far tighter than the BVP's 1e-12 segment tolerance
REF = SimOptions(rtol=1e-12, atol=1e-14, t_max=3.0)


@pytest.fixture(scope="module")
def damped():
    return edubot_model("damped")


@pytest.fixture(scope="module")
def gaits(damped):
    p = EDUBOT_PAPER.resolve()
    return {g: edubot_gait(damped, p, g) for g in ("dominant", "suppressed")}


def test_preset_is_registered_with_a_source_for_every_value(damped):
    preset = get_preset("edubot-paper")
    assert preset is EDUBOT_PAPER
    values = preset.resolve()
    assert set(preset.sources) >= set(values)
    assert values["k1"] == 1000.0 and values["k2"] == 2000.0
    # the stiff leg stands for two legs like the middle one: its damper too
    assert values["B2"] == pytest.approx(2 * values["B1"], rel=1e-15)
    assert values["J"] == pytest.approx(values["M"] * values["w"] ** 2 / 3, rel=1e-15)
    damped.param_vector(values)  # inside every parameter's valid range
    # physically plausible: per-leg damping ratio well under critical, gamma modest
    zeta = values["B1"] / (2 * math.sqrt(values["k1"] * values["M"]))
    assert 0.0 < zeta < 0.3
    assert 1.0 < values["gamma"] < 3.0


@pytest.mark.parametrize("gait", ["dominant", "suppressed"])
def test_both_gaits_exist_are_stable_and_match_an_adaptive_simulation(gaits, damped, gait):
    sol = gaits[gait]
    assert sol.success, sol.message
    assert sol.sequence[0] == ("TD1" if gait == "dominant" else "TD2")
    P = ReturnMap(damped, sol.params, options=REF)
    back = P.evaluate(sol.q0)
    assert back.success
    # fixed point of the independent map to 1e-9 (the BVP's own error estimate is ~1e-11)
    assert np.max(np.abs(back.q - sol.q0)) < 1e-9
    fl = sol.floquet()
    assert fl.stable and fl.spectral_radius < 0.8
    # central differences with step 1e-6 on rtol-1e-12 maps: truncation ~1e-12/1e-6
    fd = np.sort_complex(np.linalg.eigvals(P.jacobian_fd(sol.q0, 1e-6)))
    assert np.max(np.abs(fd - np.sort_complex(fl.multipliers))) < 1e-5


def _scaled(values, a):
    v = dict(values)
    for n in ("M", "w", "l0"):
        v[n] = a * values[n]
    for n in ("B1", "B2"):
        v[n] = math.sqrt(a) * values[n]
    v["J"] = v["M"] * v["w"] ** 2 / 3
    return v


def test_similarity_law_body_size_and_rest_length(gaits, damped):
    sol = gaits["dominant"]
    base = sol.floquet().multipliers
    hd, th, thd = sol.q0
    values = damped.param_dict(sol.params)
    a = 2.0
    # velocities scale with a / sqrt(a), angular rates with 1 / sqrt(a), angles not at all
    q = [hd * math.sqrt(a), th, thd / math.sqrt(a)]
    big = solve_gait(damped, _scaled(values, a), q, sequence=sol.sequence)
    assert big.success, big.message
    assert np.max(np.abs(big.q0 - q)) < 1e-9
    assert big.period == pytest.approx(math.sqrt(a) * sol.period, rel=1e-9)
    m = np.sort_complex(big.floquet().multipliers)
    assert np.max(np.abs(m - np.sort_complex(base))) < 1e-8
    shifted = solve_gait(damped, {**values, "l0": 0.13}, sol.q0, sequence=sol.sequence)
    assert shifted.success, shifted.message
    assert np.max(np.abs(shifted.q0 - sol.q0)) < 1e-9


def _scan_rows():
    with open(SCAN, newline="") as fh:
        return list(csv.DictReader(fh))


def test_scan_file_covers_the_preset_and_is_reproduced(damped):
    rows = _scan_rows()
    assert len(rows) >= 20
    v = EDUBOT_PAPER.resolve()
    at = [r for r in rows if float(r["B1"]) == v["B1"] and float(r["gamma"]) == v["gamma"]]
    assert at, "the preset's (B1, gamma) is not a point of the stored scan"
    row = at[0]
    assert row["dominant_stable"] == "True" and row["suppressed_stable"] == "True"
    for gait in ("dominant", "suppressed"):
        q = [float(row[f"{gait}_{n}"]) for n in ("hd", "th", "thd")]
        sol = solve_gait(damped, v, q, sequence=row[f"{gait}_word"].split())
        assert sol.success, sol.message
        # the stored state has 8 significant digits
        assert np.max(np.abs(sol.q0 - q)) < 1e-7
        assert sol.floquet().spectral_radius == pytest.approx(float(row[f"{gait}_rho"]),
                                                              abs=1e-6)
