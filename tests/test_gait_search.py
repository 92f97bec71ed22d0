"""Named-gait search away from the presets (issue 15 item 4).

At ``w = 0.10, B1 = B2 = 4, gamma = 1.35`` (J follows M w^2 / 3) the presets'
seeds miss both gaits, and so does the continuation from the nearest preset (a
leg grazes the ground on the way). Settling from the touchdown grid finds both:
a stable dominant gait ``(-0.1146, 0.0962, 5.2477)``, ``TD1 MC1 TD2 MC2 LO2 LO1
TD2`` (spectral radius 0.893), and a stable suppressed gait ``(-0.2301, -0.1328,
-1.3293)``, ``TD2 MC2 TD1 MC1 LO2 LO1 TD1`` (0.827).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import run
from edubot_opt_problems.edubot import EDUBOT, edubot_gait, edubot_model
from edubot_opt_problems.edubot_search import (
    SettledRun,
    SettleStatus,
    gait_of_word,
    nearest_preset,
    settle,
)

from edubot_opt.core.errors import GaitNotFoundError, OptionError
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

CASE = {"w": 0.10, "B1": 4.0, "B2": 4.0, "gamma": 1.35}
CASE_ARGV = [a for k, x in CASE.items() for a in ("--set", f"{k}={x:g}")]
#: the two gaits of CASE (section chart (hd, th, thd), word, spectral radius), to 1e-4
GAITS = {
    "dominant": ((-0.1146, 0.0962, 5.2477), "TD1 MC1 TD2 MC2 LO2 LO1 TD2", 0.8926),
    "suppressed": ((-0.2301, -0.1328, -1.3293), "TD2 MC2 TD1 MC1 LO2 LO1 TD1", 0.8271),
}
#: the independent check: the mirrored return map, simulated at rtol 1e-12 (atol 1e-14).
#: The BVP meets its shooting and closing conditions to 1e-12, and its end state agrees
#: with an adaptive re-simulation to its error estimate, asserted below 1e-10 (measured
#: 2.4e-12 and 2.6e-11); the reference map adds its own integration error over the
#: ~0.25 s half-stride, of order rtol times the flow's growth (measured |S P(q) - q| =
#: 7.9e-12 and 2.6e-11). 1e-9 bounds the sum with a factor 10 to spare.
CONFIRM_TOL = 1e-9
REF = SimOptions(rtol=1e-12, atol=1e-14, t_max=5.0)


@pytest.fixture(scope="module")
def damped():
    return edubot_model("damped")


@pytest.fixture(scope="module")
def case_params():
    return EDUBOT.resolve(CASE)


def _confirm(system, params, q0) -> float:
    P = ReturnMap(system, params, options=REF)
    r = P.evaluate(q0)
    assert r.success, r.message
    return float(np.max(np.abs(r.q - np.asarray(q0))))


@pytest.fixture(scope="module")
def case_gaits(damped, case_params):
    return {g: edubot_gait(damped, case_params, g) for g in GAITS}


@pytest.mark.parametrize("gait", list(GAITS))
def test_search_finds_both_gaits_of_the_case(damped, case_params, case_gaits, gait):
    sol = case_gaits[gait]
    q, word, rho = GAITS[gait]
    assert sol.success and sol.converged and sol.admissible, sol.message
    assert gait_of_word(damped, sol.sequence) == gait
    assert sol.sequence[0] == ("TD1" if gait == "dominant" else "TD2")
    assert " ".join(sol.sequence) == word
    np.testing.assert_allclose(sol.q0, q, atol=1e-4)
    assert sol.floquet().spectral_radius == pytest.approx(rho, abs=1e-4)
    assert sol.floquet().stable
    assert "found by settling from a grid of" in sol.message
    assert sol.error_estimate < 1e-10
    assert _confirm(damped, case_params, sol.q0) <= CONFIRM_TOL


def test_cli_finds_both_gaits_of_the_case(capsys, damped, case_params):
    code, out, err = run(capsys, "fixed-point", *CASE_ARGV, "--gait", "both", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["success"] is True
    by = {g["gait"]: g for g in d["gaits"]}
    assert set(by) == set(GAITS)
    for gait, (q, word, rho) in GAITS.items():
        g = by[gait]
        assert g["success"] and g["admissible"], g["message"]
        assert " ".join(g["sequence"]) == word
        assert gait_of_word(damped, g["sequence"]) == gait
        sec = g["section"]
        q0 = np.array([sec["hd"], sec["th"], sec["thd"]])
        np.testing.assert_allclose(q0, q, atol=1e-4)
        assert g["spectral_radius"] == pytest.approx(rho, abs=1e-4) and g["stable"]
        assert g["parameters"]["J"] == pytest.approx(3.3 * 0.10**2 / 3)
        assert _confirm(damped, case_params, q0) <= CONFIRM_TOL


def test_missing_gait_names_every_search(damped):
    # with k1 = 1500 the damped EduBot settles onto landings alternating between the
    # springs, and no search gives a period-one dominant gait
    p = EDUBOT.resolve({"k1": 1500.0})
    with pytest.raises(GaitNotFoundError) as info:
        edubot_gait(damped, p, "dominant", return_closest=False)
    msg = str(info.value)
    assert msg.startswith("no dominant gait (first touchdown TD1, spring k1)")
    assert "attempt 1 (TD1 TD2 MC2 MC1 LO1 LO2 TD2" in msg  # the seeds
    assert "continuation from preset edubot " in msg  # the nearest preset, and where it stopped
    assert "settling from a grid of 120 touchdown states" in msg
    assert " fell" in msg  # the kinds of orbit the settled runs reached


def test_a_search_time_limit_ends_the_search_and_says_so(damped):
    # limit 0: the seeds still run, then neither the continuation nor the grid takes a step
    p = EDUBOT.resolve({"k1": 1500.0})
    with pytest.raises(GaitNotFoundError) as info:
        edubot_gait(damped, p, "dominant", return_closest=False, time_limit=0.0)
    msg = str(info.value)
    assert "attempt 1 (TD1 TD2 MC2 MC1 LO1 LO2 TD2" in msg
    assert "after 0 BVP solves, 0 word change(s), the search's time limit" in msg
    assert "stopped at the search's time limit after 0 of them): no run made" in msg
    with pytest.raises(OptionError, match="time_limit"):
        edubot_gait(damped, p, "dominant", time_limit=-1.0)


def test_seeds_only_search_keeps_the_old_contract(damped, case_params):
    sol = edubot_gait(damped, case_params, "suppressed", search=False)
    assert not sol.success
    assert "continuation" not in sol.message and "settling from a grid" not in sol.message


# ------------------------------------------------------------------ classification
def test_classification_by_the_first_landing_leg(damped):
    # in the section's pre-mode (assignment A) leg 1 carries k1, leg 2 k2
    assert gait_of_word(damped, ("TD1", "TD2", "LO1", "LO2", "TD2")) == "dominant"
    assert gait_of_word(damped, ("TD2", "TD1", "LO1", "LO2", "TD1")) == "suppressed"
    assert gait_of_word(damped, ("TD2", "MC2", "LO2", "TD1")) == "suppressed"  # one-leg hop
    assert gait_of_word(damped, ()) is None
    # with k1 > k2 the k1 spring is the stiff one: the kind follows the spring, not stiffness
    assert gait_of_word(damped, ("TD1",)) == "dominant"


class _Map:
    """A synthetic mirrored return map: a contraction onto a fixed point, or a fall."""

    def __init__(self, system, fixed, factor, word, fall_after=None):
        self.system, self.fixed, self.factor = system, np.asarray(fixed, float), factor
        self.word, self.fall_after, self.calls = word, fall_after, 0

    def evaluate(self, q):
        self.calls += 1
        fell = self.fall_after is not None and self.calls > self.fall_after

        class R:
            success = not fell
            message = "rolled over" if fell else "returned"

        R.q = self.fixed + self.factor * (np.asarray(q, float) - self.fixed)
        R.events = self.word
        return R


def test_settled_runs_are_classified_by_the_first_landing_leg(damped):
    dom = settle(_Map(damped, (-0.3, 0.02, -0.8), 0.5, ["TD1", "TD2", "LO1", "LO2", "TD2"]),
                 (-0.5, 0.1, 1.0), returns=60)
    assert isinstance(dom, SettledRun) and dom.success
    assert dom.status is SettleStatus.PERIOD_ONE and dom.gait == "dominant"
    assert dom.label == "dominant gait"
    # it stops once a return moves the state by <= 1e-4 (1 + |q|); with the factor 0.5
    # the distance left to the fixed point equals that last move
    assert np.linalg.norm(dom.q - (-0.3, 0.02, -0.8)) <= 1e-4 * (1 + np.linalg.norm(dom.q))
    assert np.linalg.norm(dom.q - (-0.3, 0.02, -0.8)) > 0  # it did stop early
    sup = settle(_Map(damped, (-0.2, -0.1, -1.3), 0.3, ["TD2", "TD1", "LO1", "LO2", "TD1"]),
                 (-0.5, 0.1, 1.0))
    assert sup.gait == "suppressed" and sup.label == "suppressed gait"
    # a flip (factor -1) alternates between two states: a period-2 orbit
    two = settle(_Map(damped, (-0.2, 0.0, 0.0), -1.0, ["TD1", "TD2"]), (-0.3, 0.1, 1.0))
    assert two.status is SettleStatus.PERIOD_N and two.period == 2 and not two.success
    assert two.label == "period-2 orbit"
    fell = settle(_Map(damped, (0, 0, 0), 0.5, ["TD1"], fall_after=3), (-0.3, 0.1, 1.0))
    assert fell.status is SettleStatus.FELL and fell.label == "fell"
    slow = settle(_Map(damped, (0, 0, 0), 0.9, ["TD1"]), (-0.3, 0.1, 1.0), returns=5)
    assert slow.status is SettleStatus.UNSETTLED and slow.label == "not settled"


def test_nearest_preset_is_by_relative_distance(damped):
    name, values, dist = nearest_preset(damped, EDUBOT.resolve({"gamma": 1.56, "B2": 15.0}))
    assert name == "edubot-paper" and dist == pytest.approx(1 / 16)
    name, _, dist = nearest_preset(damped, EDUBOT.resolve())
    assert name == "edubot" and dist == 0.0
