"""Two-parameter continuation (issue 13): fold, PD and NS curves, sequence boundaries,
codimension-two points, against closed forms and one-parameter continuation."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from edubot_opt_problems.bouncing_ball import (
    bouncing_ball_model,
    fold_amplitude,
    graze_amplitude,
    pd_amplitude,
    pd_graze_restitution,
    period_one_orbit,
)
from edubot_opt_problems.edubot import EDUBOT, edubot_gait, edubot_model
from edubot_opt_problems.planar_map import planar_map_model

from edubot_opt.continuation import (
    BranchStatus,
    ContinuationOptions,
    CurveKind,
    CurveOptions,
    continue_curve,
    continue_gait,
    curve_start,
)
from edubot_opt.core.errors import ModelError, OptionError
from edubot_opt.core.jsonio import dumps
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.transcription import TranscriptionOptions

SYMMETRY = TranscriptionOptions(closing="symmetry")
PERIODIC = TranscriptionOptions(closing="periodic")
BB = {"g": 9.81, "A": 0.3, "omega": 2 * math.pi, "e": 0.5}
#: every curve point solves the augmented BVP to CurveOptions.tol = 1e-12 (Newton, exact
#: Jacobian); the ball's flight is polynomial (cubic in t at most), so the RK4 flow is exact
#: and the BVP's orbit is the true one up to rounding. The parameter then agrees with the
#: closed form to the residual times the condition of the augmented system (O(1)-O(100) here:
#: the conditions are linear in A): 1e-8 leaves a wide margin (measured 8e-16).
CLOSED_TOL = 1e-8


# ================================================================ bouncing ball
@pytest.fixture(scope="module")
def ball_branch():
    sysm = bouncing_ball_model()
    sol = solve_gait(sysm, BB, period_one_orbit(BB, -1) + [0.02, 0.1], transcription=SYMMETRY)
    assert sol.success, sol.message
    br = continue_gait(sol, "A", to=0.2, options=ContinuationOptions(max_points=40))
    assert [s.type for s in br.special_points if s.type in ("fold", "period_doubling")] == [
        "fold", "period_doubling"]
    return br


@pytest.mark.parametrize("kind, closed, crit", [("fold", fold_amplitude, 1.0),
                                                 ("pd", pd_amplitude, -1.0)])
@pytest.mark.parametrize("direction, edge", [(1, 0.85), (-1, 0.15)])
def test_ball_fold_and_pd_curves_are_the_closed_forms(ball_branch, kind, closed, crit,
                                                      direction, edge):
    start = curve_start(ball_branch, kind)
    c = continue_curve(start, kind, "A", "e", bounds={"e": (0.15, 0.85)}, direction=direction,
                       options=CurveOptions(max_points=80))
    assert c.status is BranchStatus.COMPLETED and c.success, c.message
    assert c.kind is CurveKind(kind) and c.param == "A" and c.param2 == "e"
    assert len(c.points) >= 5
    # pinned on the edge of the box by a row held to the Newton tolerance
    assert c.points[-1].param2 == pytest.approx(edge, abs=1e-12)
    assert c.special_points[-1].type == "end"
    e = c.values2
    assert np.all(np.diff(e) * direction > 0)
    for pt in c.points:
        p = {**BB, "e": pt.param2}
        assert abs(pt.param - closed(p)) <= CLOSED_TOL
        m = pt.multipliers
        # the critical multiplier is +-1 to the Newton tolerance amplified by J's
        # conditioning (O(10)); the other is det J / (+-1) = +-e^2 (det J = e^2)
        assert pt.condition["multiplier"]["re"] == pytest.approx(crit, abs=1e-9)
        other = min(m, key=lambda z: abs(z - crit * pt.param2**2))
        assert abs(other - crit * pt.param2**2) <= 1e-9
        # the orbit is the closed-form period-one orbit (stable branch at PD, phi* = 0 at fold)
        branch = 1 if kind == "pd" else 1
        np.testing.assert_allclose(pt.q0, period_one_orbit({**p, "A": pt.param}, branch),
                                   rtol=0, atol=1e-6 if kind == "fold" else 1e-9)
        assert pt.sequence == ("impact", "impact")
        assert pt.residual <= 1e-11
        # w: the gait BVP's unknowns; x: the curve's (w, v, A / s_1, e / s_2), with its tangent
        assert pt.w.shape == (start.bvp.layout.size,)
        assert pt.x.shape == pt.tangent.shape == (start.bvp.layout.size + 2 + 2,)
        np.testing.assert_array_equal(pt.x[: len(pt.w)], pt.w)
    # no multiplier of the ball's map reaches the other of +-1 (det J = e^2 < 1): no codim-2
    assert [s.type for s in c.special_points] == ["end"]
    json.loads(dumps(c.to_dict()))


# ============================================================ sequence boundaries
H = 1.6  # ceiling: above the apex g T^2 / 8 + K(e) of the PD orbit for e > 0.1696
CEIL = {**BB, "H": H}


def _ball_ceiling_gait(A):
    sysm = bouncing_ball_model(ceiling=True)
    p = {**CEIL, "A": A}
    sol = solve_gait(sysm, p, period_one_orbit(p, 1), transcription=SYMMETRY,
                     sequence="impact impact")
    assert sol.success, sol.message
    return sol


def test_ball_grazing_curve_is_the_closed_form():
    sol = _ball_ceiling_gait(graze_amplitude(CEIL) - 1e-3)  # just below grazing
    boundary = {"boundary": "graze", "segment": 0, "guard": "ceiling"}
    c = continue_curve(sol, "sequence", "A", "e", boundary=boundary,
                       bounds={"e": (0.2, 0.8)}, options=CurveOptions(max_points=60),
                       at={"e": [0.35, 0.65]})
    assert c.status is BranchStatus.COMPLETED, c.message
    # points placed on the requested values (a pinning row held to the Newton tolerance)
    user = [s.point.param2 for s in c.special_points if s.type == "user"]
    assert user == pytest.approx([0.65], abs=1e-12)  # 0.35 lies behind the start (e = 0.5)
    assert c.boundary == boundary and len(c.points) >= 5
    g, omega = CEIL["g"], CEIL["omega"]
    T = 2 * math.pi / omega
    for pt in c.points:
        # closed form A_g = sqrt(A_f^2 + (H - g T^2/8)^2); see CLOSED_TOL (measured 4e-15)
        assert abs(pt.param - graze_amplitude({**CEIL, "e": pt.param2})) <= CLOSED_TOL
        cond = pt.condition
        # the apex: at half the period (u = g T / 2), at height H, velocity 0
        assert cond["time"] == pytest.approx(T / 2, abs=1e-9)
        assert cond["state"][0] == pytest.approx(H, abs=1e-9)
        assert cond["state"][1] == pytest.approx(0.0, abs=1e-9)
        assert abs(cond["value"]) <= 1e-11
    del g


def test_pd_curve_stops_where_it_meets_the_grazing_curve():
    """The codim-2 point where the PD and grazing curves meet: closed form in e."""
    sol = _ball_ceiling_gait(pd_amplitude(CEIL))
    c = continue_curve(sol, "pd", "A", "e", direction=-1, bounds={"e": (0.05, 0.9)},
                       options=CurveOptions(max_points=80))
    assert c.status is BranchStatus.ENDED, c.message
    for pt in c.points:
        assert abs(pt.param - pd_amplitude({**CEIL, "e": pt.param2})) <= CLOSED_TOL
        assert pt.param2 > pd_graze_restitution(CEIL)
    (sp,) = c.special_points
    assert sp.type == "sequence_boundary"
    assert sp.info["cause"] == "guard" and sp.info["guard"] == "ceiling"
    assert sp.info["segment"] == 0 and sp.info["exact"] is True
    # the square system PD + grazing, solved by Newton to 1e-12 (measured 5e-15)
    e_star = pd_graze_restitution(CEIL)
    assert sp.point.param2 == pytest.approx(e_star, abs=CLOSED_TOL)
    assert sp.param == pytest.approx(pd_amplitude({**CEIL, "e": e_star}), abs=CLOSED_TOL)
    assert sp.point.condition["multiplier"]["re"] == pytest.approx(-1.0, abs=1e-9)
    # beyond, the ball hits the ceiling once per period: the re-posed word is offered
    assert {"how": "reorder", "word": ["impact", "ceiling", "impact"]} in sp.info[
        "reposed_words"]
    # asked to re-pose, the curve tries it beyond the point; its BVP converges to an orbit
    # that meets the ceiling descending (rate < 0, inadmissible), so the curve ends there
    c2 = continue_curve(sol, "pd", "A", "e", direction=-1, bounds={"e": (0.05, 0.9)},
                        options=CurveOptions(max_points=80, sequence_changes=True))
    assert c2.status is BranchStatus.ENDED and len(c2.points) == len(c.points)
    (sp2,) = c2.special_points
    assert sp2.info["continued"] is False and sp2.info["new_sequence"] is None
    (tried,) = sp2.info["tried"]
    assert tried["word"] == ["impact", "ceiling", "impact"]
    assert "against its direction" in tried["message"]


def test_zero_duration_curve_and_where_the_pd_curve_meets_it():
    """``mark`` fires T_0 = 1/2 + a + y after the tick: T_0 = 0 on a = sqrt(-b) - 1/2."""
    m = planar_map_model("fold_flip", mark=True)
    opt = CurveOptions(max_points=40, scale=(1.0, 1.0))
    b = -0.25
    sol = solve_gait(m, {"a": math.sqrt(-b) - 0.5 + 0.01, "b": b}, [0.0, -0.5],
                     transcription=PERIODIC, sequence="tick mark tick")
    assert sol.success, sol.message
    c = continue_curve(sol, "sequence", "a", "b", boundary={"boundary": "duration", "segment": 0},
                       bounds={"b": (-0.5, -0.01)}, options=opt)
    assert c.status is BranchStatus.COMPLETED, c.message
    assert len(c.points) >= 5 and c.points[0].param2 == b
    for pt in c.points:
        # the map is exact (the flow is s' = 1): the closed form to rounding (measured 1e-16)
        assert abs(pt.param - (math.sqrt(-pt.param2) - 0.5)) <= CLOSED_TOL
        assert abs(pt.durations[0]) <= 1e-12 and pt.condition["value"] == pt.durations[0]
        assert pt.q0 == pytest.approx([0.0, -math.sqrt(-pt.param2)], abs=1e-12)
    # the PD curve a = 0 runs into the boundary at b = -1/4: PD and T_0 = 0 solved together
    sol = solve_gait(m, {"a": 0.0, "b": -0.04}, [0.0, -0.2], transcription=PERIODIC,
                     sequence="tick mark tick")
    assert sol.success, sol.message
    c = continue_curve(sol, "pd", "a", "b", direction=-1, bounds={"b": (-0.5, 0.0)}, options=opt)
    assert c.status is BranchStatus.ENDED, c.message
    (sp,) = c.special_points
    assert sp.type == "sequence_boundary" and sp.info["cause"] == "duration"
    assert sp.info["exact"] is True and sp.info["segment"] == 0
    assert sp.point.param2 == pytest.approx(-0.25, abs=1e-12)
    assert abs(sp.param) <= 1e-12 and abs(sp.point.durations[0]) <= 1e-12
    assert all(pt.param2 > -0.25 for pt in c.points)


# ======================================================== codimension-two points
def test_fold_flip_on_the_pd_and_fold_curves_of_a_planar_map():
    m = planar_map_model("fold_flip")
    opt = CurveOptions(max_points=40, scale=(1.0, 1.0))
    # PD curve a = 0 from the stable node y = -1/2 (b = -1/4) through the fold-flip (0, 0)
    sol = solve_gait(m, {"a": 0.0, "b": -0.25}, [0.0, -0.5], transcription=PERIODIC,
                     sequence="tick tick")
    assert sol.success, sol.message
    c = continue_curve(sol, "pd", "a", "b", bounds={"b": (-0.5, 0.5)}, options=opt)
    assert c.status is BranchStatus.COMPLETED, c.message
    for pt in c.points:
        assert abs(pt.param) <= 1e-12  # a = 0 exactly: the flip multiplier is -(1 + a)
        assert pt.param2 == pytest.approx(-pt.q0[1] ** 2, abs=1e-12)  # b = -y^2
    (ff,) = [s for s in c.special_points if s.type == "fold_flip"]
    # the test function det(J - I) = -(2 + a) 2 y is located to locate_tol = 1e-9 in
    # arclength, i.e. in y (the curve is (y, b = -y^2)); b = -y^2 is then below 1e-17
    assert abs(ff.point.q0[1]) <= 1e-9 and abs(ff.point.param2) <= 1e-15
    crit = sorted(z.real for z in ff.point.multipliers)
    assert crit == pytest.approx([-1.0, 1.0], abs=1e-8)
    # the curve turns back in b at the fold-flip (y goes on from -sqrt(-b) to +sqrt(-b))
    assert c.points[-1].q0[1] > 0 and c.points[-1].param2 == pytest.approx(-0.5, abs=1e-12)
    # fold curve b = 0 (y = 0) in a: the flip multiplier -(1 + a) passes -1 at a = 0
    sol = solve_gait(m, {"a": -0.3, "b": 0.0}, [0.0, 0.0], transcription=PERIODIC,
                     sequence="tick tick")
    assert sol.success, sol.message
    c = continue_curve(sol, "fold", "b", "a", bounds={"a": (-0.3, 0.3)}, options=opt)
    assert c.status is BranchStatus.COMPLETED, c.message
    assert all(abs(pt.param) <= 1e-12 for pt in c.points)
    (ff,) = [s for s in c.special_points if s.type == "fold_flip"]
    # det(J + I) = -a (2 + 2 y) is linear in a: located to locate_tol (arclength ~ a)
    assert abs(ff.point.param2) <= 1e-9


def test_fold_curve_of_a_period_two_orbit():
    """The 2-cycle x = +-sqrt(-a) of the flip map with y at its fold: J is the 2-fold map."""
    m = planar_map_model("fold_flip")
    sol = solve_gait(m, {"a": -0.25, "b": 0.0}, [0.5, 0.0], transcription=PERIODIC,
                     sequence="tick tick tick")
    assert sol.success and sol.half_strides == 2, sol.message
    c = continue_curve(sol, "fold", "b", "a", bounds={"a": (-0.5, -0.05)},
                       options=CurveOptions(max_points=40, scale=(1.0, 1.0)))
    assert c.status is BranchStatus.COMPLETED, c.message
    assert len(c.points) >= 5
    for pt in c.points:
        a = pt.param2
        assert abs(pt.param) <= 1e-12  # the fold of y' = y + b + y^2 is b = 0 (y = 0)
        assert pt.q0 == pytest.approx([math.sqrt(-a), 0.0], abs=1e-12)
        # multipliers of the 2-fold map: f'(x)^2 = (2 a - 1)^2 in x, (1 + 2 y)^2 = 1 in y
        assert sorted(pt.multipliers.real) == pytest.approx([1.0, (2 * a - 1) ** 2], abs=1e-10)
    assert [s.type for s in c.special_points] == ["end"]


def test_neimark_sacker_resonances_of_a_planar_map():
    m = planar_map_model("ns")
    sol = solve_gait(m, {"a": 0.0, "b": 0.9}, [0.0, 0.0], transcription=PERIODIC,
                     sequence="tick tick")
    assert sol.success, sol.message
    c = continue_curve(sol, "ns", "a", "b", direction=-1, bounds={"b": (-1.3, 1.0)},
                       options=CurveOptions(max_points=80, scale=(1.0, 1.0)))
    assert c.status is BranchStatus.COMPLETED, c.message
    for pt in c.points:
        assert abs(pt.param) <= 1e-12  # |m| = 1 + a: a = 0 on the curve
        kap = pt.condition["kappa"]
        assert kap == pytest.approx(pt.param2, abs=1e-12)  # cos(theta) = b
        if abs(kap) < 1:
            assert pt.condition["angle"] == pytest.approx(math.acos(pt.param2), abs=1e-9)
            assert pt.condition["multiplier"]["abs"] == pytest.approx(1.0, abs=1e-12)
    found = {s.type: s.point.param2 for s in c.special_points if s.type.startswith("reson")}
    # kappa is linear in the arclength along this curve: located to locate_tol = 1e-9
    assert set(found) == {"resonance_1_4", "resonance_1_3", "resonance_1_2"}
    assert found["resonance_1_4"] == pytest.approx(0.0, abs=1e-9)
    assert found["resonance_1_3"] == pytest.approx(-0.5, abs=1e-9)
    assert found["resonance_1_2"] == pytest.approx(-1.0, abs=1e-9)


# ===================================================================== EduBot
@pytest.fixture(scope="module")
def edubot_pd():
    sysm = edubot_model("damped")
    P = EDUBOT.resolve()
    sol = edubot_gait(sysm, {**P, "k1": 1190.0}, "dominant")
    br = continue_gait(sol, "k1", to=1200.0)
    return P, sol.solver, curve_start(br, "pd")


def _check_against_one_parameter(P, solver, pt):
    assert pt.condition["multiplier"]["re"] == pytest.approx(-1.0, abs=1e-9)
    # an orbit 3 above the PD in k1 at the point's gamma, continued down across it
    start = solver.solve({**P, "k1": pt.param + 3.0, "gamma": pt.param2}, pt.w)
    assert start.success, start.message
    b1 = continue_gait(start, "k1", to=pt.param - 3.0)
    (sp,) = [s for s in b1.special_points if s.type == "period_doubling"]
    # the branch brackets the PD to locate_tol = 1e-8 in k1, and the curve point solves
    # (J + I) v = 0 to 1e-12 (k1 off by that over the critical multiplier's rate in k1);
    # both use the same BVP and J, so 1e-7 (the tolerance) holds with margin
    # (measured 4e-11 .. 8e-11 in the benchmark's 15 gammas)
    assert abs(sp.param - pt.param) <= 1e-7


def test_edubot_pd_curve_agrees_with_one_parameter_continuation(edubot_pd):
    P, solver, start = edubot_pd
    c = continue_curve(start, "pd", "k1", "gamma", bounds={"gamma": (1.4, 1.7)},
                       options=CurveOptions(max_points=4))
    assert c.status is BranchStatus.MAX_POINTS, c.message
    assert c.points[0].param2 == pytest.approx(1.5, abs=1e-12)  # corrected at fixed gamma
    _check_against_one_parameter(P, solver, c.points[2])


@pytest.mark.slow
def test_edubot_pd_curve_ends_where_leg_2_grazes_its_liftoff(edubot_pd):
    P, solver, start = edubot_pd
    c = continue_curve(start, "pd", "k1", "gamma", bounds={"gamma": (1.4, 1.7)})
    assert c.status is BranchStatus.ENDED, c.message
    # (the last points are within 3 in k1 of the grazing, where the start orbit is inadmissible)
    _check_against_one_parameter(P, solver, c.points[len(c.points) // 2])
    (sp,) = c.special_points
    assert sp.type == "sequence_boundary" and sp.info["exact"] is True
    assert sp.info["guard"] == "LO2" and sp.info["segment"] == 3
    # PD and grazing solved together to 1e-12; the grazing point is admissible (margin 0)
    assert sp.info["residual"] <= 1e-11
    assert sp.point.param2 == pytest.approx(1.52025, abs=1e-4)  # measured 1.520247614
    assert all(pt.param2 < sp.point.param2 for pt in c.points)


# ================================================================== validation
def test_options_and_arguments_are_validated(ball_branch):
    with pytest.raises(OptionError, match="CurveOptions.ds"):
        CurveOptions(ds=1.0)
    with pytest.raises(OptionError, match="scale"):
        CurveOptions(scale=(1.0,))
    start = curve_start(ball_branch, "pd")
    with pytest.raises(OptionError, match="kind"):
        continue_curve(start, "hopf", "A", "e")
    with pytest.raises(OptionError, match="param2"):
        continue_curve(start, "pd", "A", "nope")
    with pytest.raises(OptionError, match="differ"):
        continue_curve(start, "pd", "A", "A")
    with pytest.raises(OptionError, match="outside"):
        continue_curve(start, "pd", "A", "e", bounds={"e": (0.6, 0.9)})
    with pytest.raises(OptionError, match="boundary"):
        continue_curve(start, "sequence", "A", "e")
    with pytest.raises(OptionError, match="neimark_sacker"):
        curve_start(ball_branch, "ns")
    # a gait far from any fold: the fold condition has no solution near it
    with pytest.raises(ModelError, match="could not be solved"):
        continue_curve(curve_start(ball_branch, "pd"), "fold", "A", "e")


def test_a_curve_is_resumed_from_its_last_point(ball_branch):
    start = curve_start(ball_branch, "pd")
    opt = CurveOptions(max_points=12)
    whole = continue_curve(start, "pd", "A", "e", options=opt)
    part = continue_curve(start, "pd", "A", "e", options=replace(opt, max_points=6))
    assert part.status is BranchStatus.MAX_POINTS and len(part.points) == 6
    last = part.points[-1]
    again = last.solution.solver.solve({**BB, "A": last.param, "e": last.param2}, last.w)
    assert again.success, again.message
    res = continue_curve(again, "pd", "A", "e", options=opt, curve=part)
    assert res is part and len(res.points) == 12 and res.status is BranchStatus.MAX_POINTS
    # the first points kept, then on along the same curve in the same direction (the step
    # size restarts at options.ds, so the new points are others than the uninterrupted run's)
    np.testing.assert_allclose(res.values[:6], whole.values[:6], rtol=0, atol=1e-12)
    assert np.all(np.diff(res.values2) > 0)
    for pt in res.points:
        assert abs(pt.param - pd_amplitude({**BB, "e": pt.param2})) <= CLOSED_TOL
    with pytest.raises(ModelError, match="resume"):
        continue_curve(start, "pd", "A", "e", options=opt, curve=part)
