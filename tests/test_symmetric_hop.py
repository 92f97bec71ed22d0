"""Coincident events and the symmetric vertical hop at k1 = k2 (issue 15, item 2).

Independent references: the vertical hop is a one-degree-of-freedom hopper
(spring 2k, damper B1 + B2, stiffness 2 gamma k after maximum compression,
liftoff at rest length), solved here in closed form (piecewise damped
oscillator, event times by brentq); the one-sided Jacobians are compared with
one-sided finite differences of the simulator's return map.
"""

import math

import numpy as np
import pytest
from edubot_opt_problems.edubot import default_energy, edubot_model, edubot_symmetric_hop
from scipy.optimize import brentq

from edubot_opt.core.errors import GaitError, GaitNotFoundError, ModelError
from edubot_opt.model.presets import get_preset
from edubot_opt.orbit.coincident import (
    CoincidentStatus,
    StabilityVerdict,
    solve_coincident,
)
from edubot_opt.orbit.transcription import Schedule, ShootingBVP
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

K = 2000.0
DAMPED_WORD = "TD1+TD2 MC1+MC2 LO1+LO2 TD2"


def _params(preset="edubot", **over):
    v = dict(get_preset(preset).values)
    v.update(k1=K, k2=K, **over)
    return v


# ------------------------------------------------------------------ 1-DOF reference
def _phase(x0, v0, c, w2, g):
    """``x'' + c x' + w2 x = g`` from ``(x0, v0)``: closed-form ``x(t), x'(t)`` (underdamped)."""
    xe = g / w2
    wd = math.sqrt(w2 - c * c / 4)
    A = x0 - xe
    B = (v0 + c * A / 2) / wd

    def x(t):
        return xe + math.exp(-c * t / 2) * (A * math.cos(wd * t) + B * math.sin(wd * t))

    def xd(t):
        return math.exp(-c * t / 2) * ((-c * A / 2 + wd * B) * math.cos(wd * t)
                                       + (-c * B / 2 - wd * A) * math.sin(wd * t))

    return x, xd, wd


def _first_root(f, t_end, n=2000):
    ts = np.linspace(t_end / n, t_end, n)
    vals = [f(t) for t in ts]
    for a, b, fa, fb in zip(ts[:-1], ts[1:], vals[:-1], vals[1:], strict=True):
        if fa * fb <= 0:
            return brentq(f, a, b, xtol=1e-16, rtol=4 * np.finfo(float).eps)
    raise AssertionError("no root")


def hopper_stance(v, v_params, damped=True):
    """Stance of the vertical hop from touchdown speed ``v``: ``(liftoff speed, duration)``.

    Compression ``x = l0 - h``: ``M x'' = M g - 2 k x - (B1 + B2) x'``; after
    ``x' = 0`` the stiffness is ``2 gamma k``; liftoff where ``x = 0``.
    """
    M, g, k = v_params["M"], v_params["g"], v_params["k1"]
    c = (v_params["B1"] + v_params["B2"]) / M if damped else 0.0
    gam = v_params["gamma"] if damped else 1.0
    x1, xd1, wd1 = _phase(0.0, v, c, 2 * k / M, g)
    t_mc = _first_root(xd1, math.pi / wd1 * 1.01)
    x2, xd2, wd2 = _phase(x1(t_mc), 0.0, c, 2 * gam * k / M, g)
    t_lo = _first_root(x2, math.pi / wd2 * 1.01)
    return -xd2(t_lo), t_mc + t_lo


def hopper_fixed_point(v_params, bracket):
    f = lambda v: hopper_stance(v, v_params)[0] - v  # noqa: E731
    v = brentq(f, *bracket, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return v, hopper_stance(v, v_params)[1] + 2 * v / v_params["g"]


# --------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def damped_hop():
    """The damped vertical hop where it exists: edubot with B1 = B2 = 10 (not a preset;
    at the presets' B1 = B2 = 8 the hop has no fixed point, see below)."""
    system = edubot_model("damped")
    v = _params(B1=10.0, B2=10.0)
    gait = edubot_symmetric_hop(system, v)
    assert gait.success, gait.message
    return system, v, gait, gait.one_sided()


@pytest.fixture(scope="module")
def conservative_hop():
    system = edubot_model("conservative")
    v = _params()
    gait = edubot_symmetric_hop(system, v)
    assert gait.success, gait.message
    return system, v, gait, gait.one_sided()


# ----------------------------------------------------------------- schedule words
def test_coincident_word_parses_into_zero_segments():
    system = edubot_model("damped")
    sch = Schedule.from_sequence(system, DAMPED_WORD)
    assert sch.events == ("TD1", "TD2", "MC1", "MC2", "LO1", "LO2", "TD2")
    assert sch.zero_segments == (0, 2, 4)
    assert sch.groups == ((0, 1), (2, 3), (4, 5), (6,))
    assert sch.word == DAMPED_WORD
    plain = Schedule.from_sequence(system, "TD1 TD2 MC2 MC1 LO1 LO2 TD2")
    assert plain.zero_segments == () and plain.word == "TD1 TD2 MC2 MC1 LO1 LO2 TD2"
    bvp = ShootingBVP(system, DAMPED_WORD)
    lb, ub = bvp.bounds()
    T = bvp.layout.i_T
    assert list(ub[T]) == [0.0, np.inf, 0.0, np.inf, 0.0, np.inf]
    assert list(lb[T]) == [0.0] * 6
    with pytest.raises(ModelError, match="empty event name"):
        Schedule.from_sequence(system, "TD1+ MC1 TD2")


# -------------------------------------------------------------- damped hop, B = 10
def test_damped_hop_matches_the_one_dof_hopper(damped_hop):
    system, v, gait, _ = damped_hop
    assert gait.status is CoincidentStatus.SUCCESS
    assert abs(gait.q0[1]) < 1e-14 and abs(gait.q0[2]) < 1e-14
    assert np.all(gait.durations[list(gait.bvp.schedule.zero_segments)] == 0.0)
    v_star, period = hopper_fixed_point(v, (0.6, 1.2))
    # the closed form is exact to ~1e-15 (brentq on exponentials) times the fixed
    # point's amplification 1 / (1 - a) ~ 16 (heave multiplier a = 0.939); the BVP's
    # order-8 discretisation (step control 1e-12, confirmed by the simulation to
    # gait.error_estimate ~ 2e-12) carries the same amplification: ~3e-11, so 1e-9
    assert gait.error_estimate < 1e-10
    assert abs(gait.q0[0] + v_star) < 1e-9
    assert abs(gait.period - period) < 1e-9


def test_damped_hop_one_sided_jacobians_against_finite_differences(damped_hop):
    system, v, gait, fl = damped_hop
    P = ReturnMap(system, v, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=5.0))
    q = gait.q0
    occurring = fl.occurring
    assert len(occurring) >= 2
    for o in occurring:
        d = o.direction
        assert fl.classify(d)[0] == o.order
        # one-sided differences with Richardson extrapolation: D(h) = (P(q + h d) - q) / h
        # has error c h; 2 D(h/2) - D(h) has O(h^2) ~ 1e-10, rounding ~ rtol / h ~ 1e-7
        h = 1e-5
        r = P.evaluate(q + h * d)
        assert r.events == o.order.split()  # the perturbed return follows this order
        D1 = (r.q - q) / h
        D2 = (P(q + h / 2 * d) - q) / (h / 2)
        fd = 2 * D2 - D1
        np.testing.assert_allclose(fd, o.jacobian @ d, rtol=0, atol=1e-5 * np.linalg.norm(fd))


def test_damped_hop_roll_multipliers_against_finite_differences(damped_hop):
    system, v, gait, fl = damped_hop
    P = ReturnMap(system, v, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=5.0))
    q = gait.q0
    o = max(fl.occurring, key=lambda o: o.fraction)
    # two directions of the same cone, independent in the roll plane (th, thd)
    ang0 = math.atan2(o.direction[2], o.direction[1])
    dirs = []
    for da in (-0.3, 0.3):
        d = np.array([0.0, math.cos(ang0 + da), math.sin(ang0 + da)])
        assert fl.classify(d)[0] == o.order
        dirs.append(d)
    h = 1e-5
    cols = [2 * (P(q + h / 2 * d) - q) / (h / 2) - (P(q + h * d) - q) / h for d in dirs]
    R_fd = np.column_stack(cols)[1:] @ np.linalg.inv(np.column_stack(dirs)[1:])
    fd_mult = np.sort_complex(np.linalg.eigvals(R_fd))
    roll = np.sort_complex(np.linalg.eigvals(o.jacobian[1:, 1:]))
    np.testing.assert_allclose(fd_mult, roll, rtol=1e-4)
    # heave multiplier: the 1-DOF hopper's d v_lo / d v (central differences, h = 1e-6)
    v_star = -gait.q0[0]
    a = (hopper_stance(v_star + 1e-6, v)[0] - hopper_stance(v_star - 1e-6, v)[0]) / 2e-6
    assert abs(o.jacobian[0, 0] - a) < 1e-6


def test_orders_differ_only_in_the_chart_kink(damped_hop):
    """Both legs' forces superpose, so f- + f+ = f_a + f_b at each coincidence and the two
    orders of a pair give the same saltation product; what differs between orders is the
    hd row (the section h = l0 + w |sin th| and the landing leg). The multipliers of
    every order are the same, but the one-sided Jacobians are not one matrix."""
    _, _, _, fl = damped_hop
    J = [o.jacobian for o in fl.orders]
    assert len(J) == 16
    for Jo in J:
        np.testing.assert_allclose(Jo[1:], J[0][1:], rtol=0, atol=1e-9 * np.abs(J[0]).max())
        np.testing.assert_allclose(Jo[:, 0], J[0][:, 0], rtol=0, atol=1e-12)
    assert max(np.abs(Jo[0] - J[0][0]).max() for Jo in J) > 1e-2
    mults = np.array([o.multipliers for o in fl.orders])
    np.testing.assert_allclose(mults, np.repeat(mults[:1], 16, 0), rtol=1e-9)


def test_damped_hop_verdict(damped_hop):
    _, _, _, fl = damped_hop
    roll = max(abs(np.linalg.eigvals(fl.orders[0].jacobian[1:, 1:])))
    # one roll matrix for every order: the piecewise-linear map grows like its spectral radius
    assert fl.verdict is StabilityVerdict.UNSTABLE and not fl.stable
    assert abs(fl.growth_exponent - math.log(roll)) < 1e-6
    assert fl.quadratic_bound >= roll - 1e-6
    assert abs(sum(o.fraction for o in fl.orders) - 1) < 1e-12
    # four boundary planes through the heave axis (touchdown th = 0; maximum compression,
    # liftoff and the landing leg from the linearised roll): eight cones, the thinnest
    # about 0.45 deg wide in the (th, thd) plane
    assert len(fl.occurring) == 8


# ---------------------------------------------------------------- conservative, E0
def test_conservative_hop(conservative_hop):
    system, v, gait, fl = conservative_hop
    E0 = default_energy(v)
    assert gait.energy == E0
    # E0 = M g l0 + M 0.59^2 / 2 and a level touchdown: hd* = -0.59
    assert abs(gait.q0[0] + 0.59) < 1e-12
    _, t_stance = hopper_stance(0.59, v, damped=False)
    w0 = math.sqrt(2 * v["k1"] / v["M"])
    xe = v["g"] / w0**2
    assert abs(t_stance - 2 * (math.pi - math.atan(0.59 / (w0 * xe))) / w0) < 1e-12
    assert abs(gait.period - (t_stance + 2 * 0.59 / v["g"])) < 1e-9
    assert fl.energy_level
    for o in fl.orders:
        # area preservation on the energy level, one-sided Jacobian by one-sided Jacobian;
        # the BVP's integrator is not symplectic: det - 1 ~ its error (~5e-12)
        assert abs(np.linalg.det(o.reduced) - 1) < 1e-9
        l1, l2 = o.multipliers
        assert abs(l1 * l2 - 1) < 1e-9
        assert abs(o.jacobian[0, 0] - 1) < 1e-9  # the energy multiplier
    # three boundary lines on the energy level (touchdown, liftoff, landing leg): six cones
    assert len(fl.occurring) == 6
    # a real pair l, 1/l with l > 1: hyperbolic, unstable
    assert fl.verdict is StabilityVerdict.UNSTABLE
    assert abs(fl.growth_exponent - math.log(abs(fl.orders[0].multipliers[0]))) < 1e-6


def test_conservative_roll_multipliers_against_finite_differences(conservative_hop):
    system, v, gait, fl = conservative_hop
    P = ReturnMap(system, v, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=5.0))
    q = gait.q0
    o = max(fl.occurring, key=lambda o: o.fraction)
    h = 1e-5
    d = o.direction
    r = P.evaluate(q + h * d)
    assert r.events == o.order.split()
    fd = 2 * (P(q + h / 2 * d) - q) / (h / 2) - (r.q - q) / h
    np.testing.assert_allclose(fd, o.jacobian @ d, rtol=0, atol=1e-5 * np.linalg.norm(fd))


# ------------------------------------------------------------------ the presets
def test_edubot_preset_has_no_vertical_hop():
    """At B1 = B2 = 8, gamma = 1.5 every bounce is faster: the 1-DOF hopper's liftoff
    speed exceeds its touchdown speed on the whole range (independent closed form)."""
    system = edubot_model("damped")
    v = _params()
    for s in np.linspace(0.05, 3.0, 12):
        assert hopper_stance(s, v)[0] > s
    with pytest.raises(GaitNotFoundError, match="no fixed point"):
        edubot_symmetric_hop(system, v)
    gait = solve_coincident(system, system.param_vector(v), DAMPED_WORD, [-2.0, 0.0, 0.0])
    assert not gait.success and gait.status is CoincidentStatus.INCONSISTENT
    with pytest.raises(ModelError, match="failed orbit"):
        gait.one_sided()


def test_edubot_paper_vertical_motion_is_not_invariant():
    system = edubot_model("damped")
    v = _params("edubot-paper")
    assert v["B1"] != v["B2"]
    with pytest.raises(GaitError, match="B1 = 8 != B2 = 16"):
        edubot_symmetric_hop(system, v)
    # the simulator agrees: from th = thd = 0 the damper asymmetry rolls the body
    P = ReturnMap(system, v, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=5.0))
    assert abs(P([-1.0, 0.0, 0.0])[1]) > 0.05
