"""Continuation of gaits: branches against closed forms, bifurcations, sequence changes.

References:

* rimless wheel: every branch point against the closed-form fixed point and
  multiplier (:mod:`edubot_opt_problems.rimless_wheel`);
* ball on a vibrating table: the period-one branch, its fold ``A_f`` and period
  doubling ``A_pd`` in closed form (:mod:`edubot_opt_problems.bouncing_ball`);
* EduBot (damped preset): the automatic sequence change where both legs land at
  once, checked against the simulator's fixed point at the located value.

Tolerances: the BVP solves to 1e-12 and the order-8 RK flows of these models are
accurate to ~1e-12 (polynomial flight of the ball: exact to rounding), so points
must match closed forms to 1e-9; located special points are bracketed in the
parameter to ``locate_tol``.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.optimize
from edubot_opt_problems.bouncing_ball import (
    BOUNCING_BALL,
    bouncing_ball_model,
    fold_amplitude,
    pd_amplitude,
    period_one_jacobian,
    period_one_orbit,
)
from edubot_opt_problems.edubot import EDUBOT, edubot_model
from edubot_opt_problems.rimless_wheel import (
    RIMLESS_WHEEL,
    fixed_point_pre,
    rimless_multiplier,
    rimless_wheel_model,
)

from edubot_opt.continuation import ContinuationOptions, continue_gait
from edubot_opt.continuation.detection import unstable_count
from edubot_opt.core.errors import OptionError
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.transcription import TranscriptionOptions
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

PERIODIC = TranscriptionOptions(closing="periodic")
SYMMETRY = TranscriptionOptions(closing="symmetry")
HI = SimOptions(rtol=1e-12, atol=1e-14)


def assert_admissible(pt):
    """A branch point is a verified gait: IPOPT residual and adaptive re-simulation."""
    assert pt.solution is not None and pt.solution.success, pt.solution.message
    assert pt.residual <= 1e-12
    assert pt.error_estimate <= 1e-9


# ================================================================ rimless wheel
RW = RIMLESS_WHEEL.resolve()


def rimless_start():
    sol = solve_gait(rimless_wheel_model(), RW, [1.02 * fixed_point_pre(RW)],
                     transcription=PERIODIC)
    assert sol.success, sol.message
    return sol


@pytest.mark.parametrize("param, to", [("gamma", 0.3), ("alpha", 0.3)])
def test_rimless_wheel_branch_is_the_closed_form_at_every_point(param, to):
    br = continue_gait(rimless_start(), param, to=to)
    assert br.status == "completed", br.message
    mu = br.values
    start = RW[param]
    # the branch goes monotonically from the start to the target (no fold in either)
    assert mu[0] == start and np.all(np.diff(mu) * np.sign(to - start) > 0)
    # pinned on it: the pin row (mu - to) / scale = 0 is an IPOPT constraint held to tol = 1e-12,
    # scale = |mu0| < 1 here (measured: exactly on it)
    assert mu[-1] == pytest.approx(to, abs=1e-12) and len(mu) >= 10
    for pt in br.points:
        p = {**RW, param: pt.param}
        assert pt.sequence == ("collision", "collision")
        assert_admissible(pt)
        # chart = pre-collision rate; z0 lies on the collision guard th = gamma + alpha
        # through two BVP rows (closing x_end = z0, guard at x_end), each held to 1e-12.
        # Measured errors: rate 4e-12 (gamma), 1e-13 (alpha); multiplier 9.5e-13
        assert pt.z0[0] == pytest.approx(p["gamma"] + p["alpha"], abs=2e-12)
        assert abs(pt.q0[0] - fixed_point_pre(p)) <= 1e-9
        assert len(pt.multipliers) == 1 and pt.multipliers[0].imag == 0
        assert abs(pt.multipliers[0].real - rimless_multiplier(p)) <= 1e-9
        assert pt.stable
    assert [s.type for s in br.special_points] == ["end"]


def test_rimless_wheel_natural_parameter_branch_is_the_closed_form():
    br = continue_gait(rimless_start(), "gamma", to=0.2,
                       options=ContinuationOptions(method="natural"))
    assert br.status == "completed", br.message
    # natural steps clip the last step onto the target: mu is an NLP parameter, so only the
    # IEEE rounding of (mu + (to - mu)) / scale * scale remains (a few ulp)
    assert br.points[-1].param == pytest.approx(0.2, abs=1e-15)
    for pt in br.points:
        p = {**RW, "gamma": pt.param}
        assert_admissible(pt)
        assert abs(pt.q0[0] - fixed_point_pre(p)) <= 1e-9
        assert abs(pt.multipliers[0].real - rimless_multiplier(p)) <= 1e-9


def test_arclength_places_the_last_point_on_the_target():
    # the docstring's promise; the unpinned corrector ended at alpha = 0.29989 for to = 0.3
    br = continue_gait(rimless_start(), "alpha", to=0.3)
    assert br.status == "completed"
    # the pin row is an IPOPT constraint held to tol = 1e-12 (scale |mu0| < 1)
    assert br.points[-1].param == pytest.approx(0.3, abs=1e-12)
    assert br.special_points[-1].type == "end" and br.special_points[-1].param == br.values[-1]


@pytest.mark.slow  # about 25 s: the mesh is refined five times on the way to alpha_c
def test_rimless_wheel_branch_stays_accurate_up_to_the_end_of_passing_the_vertical():
    g_l, gamma = RW["g"] / RW["l"], RW["gamma"]

    def passing(a):  # kinetic energy after the collision minus the climb to the vertical
        post = fixed_point_pre({**RW, "alpha": a}) * math.cos(2 * a)
        return post**2 / 2 - g_l * (1 - math.cos(a - gamma))

    alpha_c = scipy.optimize.brentq(passing, 0.39, 0.6, xtol=1e-15)
    # closed forms to rounding, root to xtol; the constant is printed to 12 digits (5e-13)
    assert alpha_c == pytest.approx(0.412357856847, abs=1e-11)
    br = continue_gait(rimless_start(), "alpha", to=0.5)
    # the schedule ends before the wheel stops passing the vertical, not before T ~ 3.4 s
    assert br.status != "completed" and br.values.max() < alpha_c
    assert br.values.max() > 0.41235
    # the multiplier is cos^2(2 alpha) all the way: no bifurcation on this branch
    assert not [s for s in br.special_points if s.type in ("period_doubling", "stability_change")]
    for pt in br.points:
        p = {**RW, "alpha": pt.param}
        assert pt.error_estimate <= 1e-9
        # the saltation product amplifies the flow's errors by exp(sqrt(g/l) T) near the
        # upright saddle: with 32 nodes at T = 5.1 s measured 6e-8 (2 nodes: 0.15)
        assert abs(pt.multipliers[0].real - rimless_multiplier(p)) <= 1e-6
        assert abs(pt.q0[0] - fixed_point_pre(p)) <= 1e-9


# ================================================================= bouncing ball
BB = BOUNCING_BALL.resolve()
A0 = 0.3
LOCATE_TOL = 1e-10


def ball_branch_of(q0):
    return 1 if q0[0] > 0 else -1


@pytest.fixture(scope="module")
def ball():
    """Saddle at A = 0.3 continued downwards: around the fold, up the stable branch, past PD."""
    sysm = bouncing_ball_model()
    p = {**BB, "A": A0}
    sol = solve_gait(sysm, p, period_one_orbit(p, -1) + [0.02, 0.1], transcription=SYMMETRY)
    assert sol.success, sol.message
    opt = ContinuationOptions(max_points=40, locate_tol=LOCATE_TOL)
    # the target lies below the fold, so the branch runs until max_points
    br = continue_gait(sol, "A", to=0.2, options=opt)
    return p, br


def test_ball_branch_points_are_the_closed_form(ball):
    p, br = ball
    assert br.status == "max_points", br.message
    A_f, A_pd = fold_amplitude(p), pd_amplitude(p)
    # the branch reaches round the fold and beyond the period doubling
    assert br.values.min() > A_f and br.values.max() > A_pd + 0.05
    branches = [ball_branch_of(pt.q0) for pt in br.points]
    assert branches[0] == -1 and branches[-1] == 1
    assert np.count_nonzero(np.diff(branches)) == 1  # one passage through phi = 0
    for pt in br.points:
        q = {**p, "A": pt.param}
        b = ball_branch_of(pt.q0)
        assert pt.sequence == ("impact", "impact")
        assert_admissible(pt)
        # polynomial flight: the RK flow is exact to rounding; measured <= 4e-13 in the chart
        # and <= 1.1e-12 in the Jacobian (largest next to the fold: phi* ~ sqrt(A - A_f))
        np.testing.assert_allclose(pt.q0, period_one_orbit(q, b), rtol=0, atol=1e-9)
        # the phase phi' = omega closes the period: |dT| <= (2 / omega) x residual 1e-12
        assert pt.period == pytest.approx(2 * math.pi / p["omega"], abs=1e-12)
        J = period_one_jacobian(q, b)
        np.testing.assert_allclose(pt.solution.floquet().jacobian, J, rtol=0, atol=1e-9)
        m = np.sort_complex(np.linalg.eigvals(J))
        np.testing.assert_allclose(np.sort_complex(pt.multipliers), m, rtol=0, atol=1e-9)


def test_ball_fold_is_located_at_the_closed_form(ball):
    p, br = ball
    A_f = fold_amplitude(p)
    folds = [s for s in br.special_points if s.type == "fold"]
    assert len(folds) == 1
    sp = folds[0]
    # measured error 8e-16; the tangent's mu-component is bracketed to locate_tol
    assert abs(sp.param - A_f) <= LOCATE_TOL
    # at the fold the two orbits merge at phi* = 0 with a multiplier +1 (and e^2 = det);
    # phi* ~ sqrt(2 (A - A_f) / A_f) and the tangent bracket give measured |phi| 4e-11
    assert abs(sp.point.q0[0]) < 1e-6
    crit = min(sp.point.multipliers, key=lambda z: abs(z - 1))
    assert abs(crit - 1) < 1e-6
    # det J = e^2 of the point's Jacobian, which (BVP residual 1e-12 amplified by the
    # conditioning near the fold) is only as accurate as the 1e-9 checked at every point
    assert np.prod(sp.point.multipliers).real == pytest.approx(p["e"] ** 2, abs=1e-9)
    # the saddle loses its unstable multiplier at the fold
    assert sp.info["unstable_before"] == 1 and sp.info["unstable_after"] == 0
    # the neighbouring branch points: the tangent's A-component turns at the fold
    turn = [i for i in range(len(br.points) - 1)
            if br.points[i].tangent[-1] * br.points[i + 1].tangent[-1] < 0]
    assert len(turn) == 1
    a, b = br.points[turn[0]], br.points[turn[0] + 1]
    assert a.q0[0] < 0 < b.q0[0] and a.param > A_f and b.param > A_f
    assert unstable_count(a.multipliers) == 1 and a.multipliers[0].real > 1
    assert unstable_count(b.multipliers) == 0 and b.stable
    changes = [s for s in br.special_points if s.type == "stability_change"]
    assert [s.info["cause"] for s in changes] == ["fold", "period_doubling"]
    # det(J - I) also vanishes at a fold; it must not be reported as a branch point
    assert not [s for s in br.special_points if s.type in ("branch_point", "neimark_sacker")]


def test_ball_period_doubling_is_located_at_the_closed_form(ball):
    p, br = ball
    A_pd = pd_amplitude(p)
    pds = [s for s in br.special_points if s.type == "period_doubling"]
    assert len(pds) == 1
    sp = pds[0]
    # the sign change of det(I + J) is bracketed to locate_tol in A; measured error 6e-17
    assert abs(sp.param - A_pd) <= LOCATE_TOL
    assert sp.point.q0[0] > 0  # on the stable (phi* > 0) branch
    # dm/dA ~ -16 at A_pd: the critical multiplier is -1 to 16 locate_tol (measured 0)
    assert sp.info["critical"] == pytest.approx(-1.0, abs=1e-8)
    assert sp.info["unstable_before"] == 0 and sp.info["unstable_after"] == 1
    idx = [i for i in range(len(br.points) - 1)
           if (br.points[i].param - A_pd) * (br.points[i + 1].param - A_pd) < 0
           and br.points[i].q0[0] > 0]
    assert len(idx) == 1
    a, b = br.points[idx[0]], br.points[idx[0] + 1]
    assert a.stable and -1 < min(m.real for m in a.multipliers)
    assert unstable_count(b.multipliers) == 1
    assert b.multipliers[0].imag == 0 and b.multipliers[0].real < -1


def test_ball_steps_follow_the_angle_control(ball):
    p, br = ball
    opt = br.options
    # an accepted step turns the tangent by at most 2 max_angle (a step that turns more is
    # redone shorter); the tangents are unit vectors, so acos of their dot product
    for a, b in zip(br.points, br.points[1:], strict=False):
        angle = math.acos(min(1.0, float(a.tangent @ b.tangent)))
        assert angle <= 2 * opt.max_angle * (1 + 1e-12)
    travel = float(np.sum(np.abs(np.diff(br.values))))
    assert br.param_travel == pytest.approx(travel, rel=1e-15)
    assert br.points_per_unit == pytest.approx((len(br.points) - 1) / travel, rel=1e-15)
    # a stricter angle places more points per unit of A; the special points do not depend
    # on the steps: both runs locate them to locate_tol of the closed forms
    fine = continue_gait(br.points[0].solution, "A", to=0.2,
                         options=replace(opt, max_angle=opt.max_angle / 4, max_points=150))

    def density(run):
        """Steps per unit of A from the start to the first point beyond the PD."""
        i = next(i for i, pt in enumerate(run.points)
                 if pt.q0[0] > 0 and pt.param > pd_amplitude(p))
        return i / float(np.sum(np.abs(np.diff(run.values[: i + 1]))))

    for run in (br, fine):
        for kind, ref in (("fold", fold_amplitude(p)), ("period_doubling", pd_amplitude(p))):
            found = [s.param for s in run.special_points if s.type == kind]
            assert len(found) == 1 and abs(found[0] - ref) <= LOCATE_TOL
    # the turn per step ~ curvature x ds: a quarter of the angle, about four times the points
    assert density(fine) > 2 * density(br)


@pytest.mark.parametrize("field, value", [("max_angle", -0.1), ("max_angle", 0.6),
                                          ("dmu_max", 0.0)])
def test_step_control_options_are_validated(field, value):
    with pytest.raises(OptionError, match=rf"ContinuationOptions\.{field} = .* must be"):
        ContinuationOptions(**{field: value})


def test_ball_natural_parameter_steps_give_the_arclength_points(ball):
    p, br = ball
    stable = [pt for pt in br.points if pt.q0[0] > 0.3 and pt.param < pd_amplitude(p)]
    assert len(stable) >= 4
    opt = ContinuationOptions(method="natural", measures=False)
    for a, b in zip(stable[:3], stable[1:4], strict=True):
        nat = continue_gait(a.solution, "A", to=b.param, options=opt)
        assert nat.status == "completed", nat.message
        c = nat.points[-1]
        assert c.param == pytest.approx(b.param, abs=1e-15)  # pinned (to rounding)
        assert c.sequence == b.sequence
        # two correctors (plain BVP at fixed A, arclength-augmented BVP) converge to the
        # same orbit; both solve to 1e-12, measured differences <= 2.4e-13
        np.testing.assert_allclose(c.z0, b.z0, rtol=0, atol=1e-9)
        np.testing.assert_allclose(c.durations, b.durations, rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.sort_complex(c.multipliers),
                                   np.sort_complex(b.multipliers), rtol=0, atol=1e-9)


# ======================================================================== EduBot
P = EDUBOT.resolve()
OLD = ("TD1", "TD2", "MC2", "MC1", "LO1", "LO2", "TD2")
NEW = ("TD2", "TD1", "MC2", "MC1", "LO1", "LO2", "TD1")
K1_CHANGE = 972.753  # measured 972.75319; see the simulator check below


@pytest.fixture(scope="module")
def edubot_branch():
    sysm = edubot_model("damped")
    sol = solve_gait(sysm, P, [-0.32, 0.02, -0.77])
    assert sol.success and sol.sequence == OLD, sol.message
    return sysm, continue_gait(sol, "k1", to=950.0)


def test_edubot_sequence_change_is_detected_and_continued(edubot_branch):
    _, br = edubot_branch
    assert br.status == "completed", br.message
    changes = [s for s in br.special_points if s.type == "sequence_change"]
    assert len(changes) == 1
    sp = changes[0]
    assert sp.info["continued"] is True
    assert sp.info["cause"] == "duration" and sp.info["segment"] == 0
    assert tuple(sp.info["old_sequence"]) == OLD and tuple(sp.info["new_sequence"]) == NEW
    assert sp.param == pytest.approx(K1_CHANGE, abs=1e-3)
    # every point records its sequence: the old one above the change, the new one below
    for pt in br.points:
        assert_admissible(pt)
        assert pt.sequence == (OLD if pt.param > sp.param else NEW)
        # before: the soft leg (leg 1, th > 0) lands first; after: the stiff leg (th < 0)
        assert np.sign(pt.z0[2]) == (1 if pt.sequence == OLD else -1)
    seqs = [pt.sequence for pt in br.points]
    assert seqs[0] == OLD and seqs[-1] == NEW and OLD != NEW
    assert sum(s != t for s, t in zip(seqs, seqs[1:], strict=False)) == 1
    # pinned on the target by a constraint held to 1e-12 in k1 / scale (scale = k1_0 = 1000)
    assert br.values[-1] == pytest.approx(950.0, abs=1e-9) and np.all(np.diff(br.values) < 0)


def test_edubot_sequence_change_is_where_both_legs_land_at_once(edubot_branch):
    sysm, br = edubot_branch
    sp = next(s for s in br.special_points if s.type == "sequence_change")
    pt = sp.point
    assert pt.sequence == OLD
    # located where segment 0 (TD1 -> TD2) has shrunk to min_duration = 1e-9 s. The locator
    # stops once the ends of a bracket of the sign change of durations[0] - t_min are
    # locate_tol apart in k1 and returns one end, so the duration is off by at most
    # |d durations[0] / dk1| * locate_tol (slope 2.5e-4 s: 2.5e-12 s) plus the solve error of
    # the duration at both ends, |G^-1| on its row (148 here) x the corrector residual
    # (2.5e-14 at the located end; the other is the same corrector locate_tol away).
    # Measured -7e-17 and +1.9e-12 on two machines; the old 1e-12 was one of them.
    t_min = br.points[0].solution.solver.options.min_duration
    last = [p for p in br.points if p.sequence == OLD][-1]
    slope = abs((last.durations[0] - pt.durations[0]) / (last.param - sp.param))
    assert pt.durations[0] == pytest.approx(
        t_min, abs=slope * ContinuationOptions().locate_tol + 2 * 150 * max(pt.residual, 1e-16))
    h, hd, th, thd = pt.z0
    # both legs at once: the leg-length gap 2 w sin th closes at |hd + w cos th thd| = 0.40 m/s,
    # so th = 0.40 * 1e-9 / (2 w) = 2.5e-9 at the located point (measured 2.5073e-9); the
    # bracket locate_tol = 1e-8 in k1 moves it by dth/dk1 * 1e-8 = 6e-12
    assert 0 < th < 1e-8
    th_gap = -(hd + P["w"] * math.cos(th) * thd) * t_min / (2 * P["w"] * math.cos(th))
    assert th == pytest.approx(th_gap, abs=1e-10)
    # independent check: the simulator's mirrored return map at the located k1 has its
    # fixed point there, with TD1 and TD2 1e-9 s apart (measured: 2.7e-13 and 1.6e-14,
    # 1.0001e-9 s). hybr stops on its step, not its residual: the map at rtol 1e-12 is
    # defined to ~1e-12, so the residual it reaches is only bounded by ~10x that
    rm = ReturnMap(sysm, {**P, "k1": sp.param}, options=HI)
    ref = scipy.optimize.root(lambda q: rm(q) - q, pt.q0, method="hybr",
                              options={"xtol": 1e-12})
    assert np.max(np.abs(ref.fun)) < 1e-11
    # (residual 1e-11 + map and BVP errors ~1e-12) / (1 - |lambda| ~ 0.2): < 1e-10
    np.testing.assert_allclose(ref.x, pt.q0, rtol=0, atol=1e-10)
    r = rm.evaluate(ref.x)
    assert r.events == list(OLD)
    gap = r.simulation.events[1].time - r.simulation.events[0].time
    assert 0 < gap < 2 * t_min
    # the first point in the new sequence continues the branch just beyond the change
    first_new = next(p for p in br.points if p.sequence == NEW)
    assert 0 < sp.param - first_new.param < 0.1
    np.testing.assert_allclose(first_new.z0, pt.z0, rtol=0, atol=1e-3)
