"""Defects of issue 15: one-parameter continuation, section starts, failing gait seeds.

* ``continue_gait`` on a model with a single parameter (the simplest walker in
  ``gamma``) locates the period doubling Garcia et al. (1998) report.
* A state lifted onto the section but leaving it (EduBot with ``hd > 0`` at
  touchdown) is integrated to its next genuine crossing; the simulator no longer
  takes the rounding zero of the guard just after the start for a crossing.
* ``solve_gait`` from a seed without a return gives a failed solution, not an
  exception.
"""

import json
import math

import numpy as np
import pytest
from cli_helpers import run
from edubot_opt_problems.edubot import EDUBOT, edubot_model
from edubot_opt_problems.simplest_walker import (
    GARCIA_1998,
    SIMPLEST_WALKER,
    pre_impact_chart,
    simplest_walker_model,
)

from edubot_opt.cli.common import EXIT_STOPPED
from edubot_opt.continuation import ContinuationOptions, continue_gait
from edubot_opt.core.errors import GaitNotFoundError, ModelError
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.solve import GaitStatus
from edubot_opt.orbit.transcription import TranscriptionOptions
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import simulate

EPS = np.finfo(float).eps

#: Garcia et al. 1998: the period-one gait period-doubles at gamma = 0.0150884 (7 digits)
GARCIA_PD_GAMMA = 0.0150884


# ----------------------------------------------- one-parameter continuation
def test_walker_period_doubling_located_by_continuation_in_gamma():
    m, p = simplest_walker_model(), SIMPLEST_WALKER.resolve()
    sol = solve_gait(m, p, pre_impact_chart(*GARCIA_1998["state"][:2]),
                     transcription=TranscriptionOptions(closing="periodic"))
    assert sol.success, sol.message
    opt = ContinuationOptions()
    br = continue_gait(sol, "gamma", to=0.016, options=opt)
    assert br.success, br.message
    assert br.points[-1].param == pytest.approx(0.016, abs=1e-15)
    pd = [s for s in br.special_points if s.type == "period_doubling"]
    assert len(pd) == 1
    # the published 7 digits are +-5e-8; the location is held to locate_tol (1e-8) in gamma:
    # 1e-6 leaves a wide margin (measured 3.7e-8, i.e. the published rounding)
    assert opt.locate_tol <= 1e-8
    assert abs(pd[0].param - GARCIA_PD_GAMMA) <= 1e-6
    assert pd[0].info["critical"] == pytest.approx(-1.0, abs=1e-5)
    assert pd[0].info["unstable_before"] == 0 and pd[0].info["unstable_after"] == 1


# --------------------------------------------------- starts on the section
@pytest.fixture(scope="module")
def edubot():
    m, p = edubot_model("damped"), EDUBOT.resolve()
    return m, p, ReturnMap(m, p)


def _td_rate(p, x, leg):
    """Compression rate of ``leg`` (the touchdown guard's rate; touchdown: > 0), by hand."""
    _, hd, th, thd = x
    return -hd + (1 if leg == 1 else -1) * p["w"] * math.cos(th) * thd


def test_leaving_the_section_is_not_a_return(edubot):
    # on the touchdown section moving up (hd > 0): the touchdown guard sits on zero moving
    # against its direction; it used to fire at t = 4e-16 s, a return q -> q (a spurious
    # fixed point). The flow leaves the section and comes back in a ballistic flight.
    m, p, P = edubot
    for hd, th in ((0.002, 0.0), (0.002, 0.05), (1e-3, 0.0), (1e-5, 0.0), (1e-5, -0.05)):
        r = P.evaluate([hd, th, 0.0])
        assert r.success, r.message
        leg = 2 if th < 0 else 1
        assert r.events == [f"TD{leg}"]
        t_flight = 2 * hd / p["g"]
        # free flight is quadratic in t (DOP853 exact to rounding); the guard l0 - h is resolved
        # to ~eps l0, so the crossing time to ~eps l0 / hd (measured <= 0.3x this bound)
        assert abs(r.time - t_flight) <= 10 * EPS * p["l0"] / hd
        # the next crossing enters (hd < 0): mirrored th -> -th, hd -> -hd to g |dt|
        np.testing.assert_allclose(r.q, [-hd, -th, 0.0], rtol=0,
                                   atol=10 * EPS * p["l0"] * p["g"] / hd)
        ev = r.simulation.section_events[-1]
        assert _td_rate(p, ev.state_before, leg) > 0
        assert np.linalg.norm(r.q - [hd, th, 0.0]) > hd  # not a fixed point


def test_plain_simulation_from_a_leaving_state_counts_the_genuine_crossing(edubot):
    m, p, P = edubot
    hd = 0.002
    sim = simulate(m, P.lift([hd, 0.0, 0.0]), P.section.pre_mode, p, section_crossings=1)
    assert [e.name for e in sim.events] == ["TD1"]
    assert abs(sim.events[0].time - 2 * hd / p["g"]) <= 10 * EPS * p["l0"] / hd
    assert np.all(np.diff(sim.t) >= 0)


def test_grazing_start_fires_at_the_start_instant(edubot):
    # hd = 0 at th = thd = 0: both guards zero with rate 0, gravity pulls the body in. The
    # crossing is at the start (not counted), the return is the stance half-stride; it used
    # to be counted at t = 4e-16 s, a 'return' to (0, 0, 0)
    m, p, P = edubot
    r = P.evaluate([0.0, 0.0, 0.0])
    assert r.success, r.message
    assert [(e.name, e.time) for e in r.simulation.events[:2]] == [("TD1", 0.0), ("TD2", 0.0)]
    assert r.time > 0.1  # a half-stride (measured 0.2225 s)
    assert np.all(np.diff(r.simulation.t) >= 0)
    # the map is continuous from the entering side: P(-1e-12, 0, 0) within |dP/dhd| 1e-12
    r1 = P.evaluate([-1e-12, 0.0, 0.0])
    assert np.max(np.abs(r.q - r1.q)) < 1e-9


@pytest.mark.parametrize("hd", [-1e-3, -1e-6, -1e-9, -1e-12, 0.0, 1e-12, 1e-9, 1e-6, 1e-3])
def test_every_return_near_hd_zero_is_a_genuine_crossing(edubot, hd):
    m, p, P = edubot
    for th in (0.0, 0.05, -0.05):
        for thd in (0.0, 0.1, -0.1):
            q = [hd, th, thd]
            r = P.evaluate(q)
            assert r.success, (q, r.message)
            ev = r.simulation.section_events[-1]
            # a return is resolvably after the start (brentq resolves 4 eps) ...
            assert ev.time > 100 * 4 * EPS, q
            # ... and crosses the touchdown guard in its direction (compression rate > 0)
            assert _td_rate(p, ev.state_before, ev.info["leg"]) > 0, q
            # at t = 0 exactly the legs on the ground entering it fire (and grazing ones, rate
            # 0, that gravity pulls in), never one leaving it
            x0 = P.lift(q)
            on = [leg for leg in (1, 2)
                  if abs(x0[0] - p["l0"] - (1 if leg == 1 else -1) * p["w"] * math.sin(th))
                  < 1e-15]
            entering = {f"TD{leg}" for leg in on if _td_rate(p, x0, leg) > 0}
            not_leaving = {f"TD{leg}" for leg in on if _td_rate(p, x0, leg) >= 0}
            at_start = {e.name for e in r.simulation.events if e.time == 0.0}
            assert entering <= at_start <= not_leaving, q


# ------------------------------------------------------ seeds without a gait
@pytest.mark.parametrize(
    ("q", "status", "needles"),
    [
        # a large roll rate: EduBot rolls over in the air before the next touchdown
        ([-0.3, 0.1, 40.0], GaitStatus.NO_RETURN, ["rolled over", "status terminal"]),
        ([-3.5, 0.0, 0.0], GaitStatus.NO_RETURN, ["hit the ground", "status terminal"]),
        # leaving the section upwards: the next crossing is a bare touchdown, no gait word
        ([0.5, 0.0, 0.0], GaitStatus.NO_GUESS, ["TD1 poses no period-one BVP"]),
    ],
    ids=["roll-over", "body-ground", "no-word"],
)
def test_solve_gait_from_a_falling_seed_is_a_failed_solution(edubot, q, status, needles):
    m, p, _ = edubot
    sol = solve_gait(m, p, q)
    assert not sol.success and sol.status is status
    assert f"seed q = {q}" in sol.message and m.name in sol.message
    for needle in needles:
        assert needle in sol.message
    assert sol.bvp is None and sol.sequence == () and sol.solver is None
    np.testing.assert_array_equal(sol.q0, q)
    d = json.loads(sol.to_json())
    assert d["status"] == status.value and d["sequence"] == [] and d["period"] is None
    assert d["touchdown"]["hd"] == q[0]
    assert d["half_strides"] == 0 and d["touchdowns"] == []


def test_solve_gait_with_a_word_and_no_guess_names_the_fall():
    # the walker on a level floor: the seed's stance leg stops (falls back), so neither the
    # simulation nor the forced events give a guess for the given word
    m = simplest_walker_model()
    q = pre_impact_chart(*GARCIA_1998["state"][:2])
    word = "heelstrike midstance heelstrike"
    sol = solve_gait(m, {"gamma": 0.0}, q, sequence=word)
    assert not sol.success and sol.status is GaitStatus.NO_GUESS
    for needle in (f"seed q = {q.tolist()}", f"no guess for {word}", "fell backwards",
                   "status terminal", "midstance does not fire"):
        assert needle in sol.message
    # an impossible word stays the caller's mistake
    with pytest.raises(ModelError, match="end with a section event"):
        solve_gait(m, {"gamma": 0.0}, q, sequence="heelstrike midstance")


def test_fixed_point_cli_reports_a_falling_seed_as_not_found(capsys):
    code, out, _ = run(capsys, "fixed-point", "--model", "simplest_walker", "--set",
                       "gamma=0", "--json")
    d = json.loads(out)
    assert code == EXIT_STOPPED and d["success"] is False
    assert "fell backwards" in d["message"] and d["sequence"] is None


def test_edubot_gait_still_raises_when_no_seed_poses_a_bvp(edubot, monkeypatch):
    # every attempt without a BVP (here: no return) is evidence, not a closest attempt
    from edubot_opt_problems import edubot as model

    import edubot_opt.orbit.gaits as gaits

    real = gaits.solve_gait
    monkeypatch.setitem(model.GAIT_SEEDS, ("damped", "dominant"),
                        (model.GaitSeed((-0.3, 0.1, 40.0), "TD1 TD2 MC2 MC1 LO1 LO2 TD2"),))
    monkeypatch.setattr(gaits, "solve_gait",
                        lambda system, v, q, sequence=None, **kw: real(system, v, q, **kw))
    m, p, _ = edubot
    # seeds only: the full search would settle onto the preset's gait from its grid
    with pytest.raises(GaitNotFoundError, match="rolled over"):
        model.edubot_gait(m, p, "dominant", search=False)
