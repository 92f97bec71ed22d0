"""Rimless wheel: simulated gait and multiplier against the closed forms."""

import math

import numpy as np
import pytest
from edubot_opt_problems.rimless_wheel import (
    MODE,
    RIMLESS_WHEEL,
    fixed_point_post,
    fixed_point_pre,
    rimless_multiplier,
    rimless_wheel_model,
)
from scipy.optimize import brentq

from edubot_opt.core.errors import ParameterError
from edubot_opt.model.presets import get_preset
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions, SimStatus, simulate

OPTS = SimOptions(rtol=1e-12, atol=1e-14, t_max=20.0)
CASES = [
    RIMLESS_WHEEL.resolve(),
    {"g": 9.81, "l": 0.5, "alpha": 0.3, "gamma": 0.2},
]


@pytest.fixture(params=range(len(CASES)), ids=["preset", "steep"])
def case(request):
    p = CASES[request.param]
    return p, ReturnMap(rimless_wheel_model(), p, options=OPTS)


def test_closed_forms_consistent():
    p = RIMLESS_WHEEL.resolve()
    a, gam, gl = p["alpha"], p["gamma"], p["g"] / p["l"]
    w_post, w_pre = fixed_point_post(p), fixed_point_pre(p)
    assert w_post == pytest.approx(w_pre * math.cos(2 * a), rel=1e-15)
    # one stance conserves thd^2/2 + (g/l) cos th between gamma - alpha and gamma + alpha
    assert w_pre**2 - w_post**2 == pytest.approx(
        2 * gl * (math.cos(gam - a) - math.cos(gam + a)), rel=1e-13
    )
    assert rimless_multiplier(p) == pytest.approx(0.5, rel=1e-15)  # cos^2(pi/4)


def test_fixed_point_matches_closed_form(case):
    p, rm = case
    q_star = fixed_point_pre(p)
    # P(q) - q changes sign across the fixed point (multiplier < 1)
    q_fp = brentq(lambda q: rm([q])[0] - q, 0.9 * q_star, 1.1 * q_star, xtol=1e-15, rtol=1e-15)
    # map error ~2e-13 at rtol 1e-12, amplified by 1 / (1 - multiplier) <= 2; measured 2e-13
    assert abs(q_fp / q_star - 1) < 1e-10


def test_fd_multiplier(case):
    p, rm = case
    q_star = fixed_point_pre(p)
    # central difference: truncation h^2 |P'''| / 6 (measured 2.6e-8 at h = 1e-3, so
    # ~2.6e-10 at h = 1e-4) plus rounding ~ (map error 2e-13) / h = 2e-9 at h = 1e-4
    h = 1e-4
    lam = (rm([q_star + h])[0] - rm([q_star - h])[0]) / (2 * h)
    assert abs(lam - rimless_multiplier(p)) < 1e-8  # measured 3e-10 / 6e-11
    # the same difference: jacobian_fd steps (h / q*) max(1, q*), exactly h for q* > 1
    assert rm.jacobian_fd([q_star], step=h / q_star)[0, 0] == pytest.approx(lam, abs=1e-12)


def test_event_log_post_collision_state(case):
    p, rm = case
    r = rm.evaluate([fixed_point_pre(p)], crossings=3)
    assert r.success
    evs = r.simulation.events
    assert [e.name for e in evs] == ["collision"] * 4  # the starting one plus 3
    for e in evs:
        assert e.section
        # events by brentq on the dense output to 4 eps in t: on the guard to rounding
        assert e.state_before[0] == pytest.approx(p["gamma"] + p["alpha"], abs=1e-12)
        assert e.state_after[0] == pytest.approx(p["gamma"] - p["alpha"], abs=1e-12)
        assert e.state_after[1] == pytest.approx(fixed_point_post(p), rel=1e-11)
    # period: constant stride time, energy E = thd^2/2 + (g/l) cos th conserved in stance
    times = np.diff([e.time for e in evs])
    assert np.ptp(times) < 1e-10
    E, mi = r.simulation.outputs["E"], r.simulation.mode_index
    assert set(mi) == {0}
    seg = r.simulation.t < evs[1].time  # first stance only
    assert np.ptp(E[seg][1:]) < 1e-11 * abs(E[seg][1])


def test_converges_to_gait():
    p = RIMLESS_WHEEL.resolve()
    rm = ReturnMap(rimless_wheel_model(), p, options=OPTS)
    qs = rm.iterate([1.3 * fixed_point_pre(p)], 8)
    err = np.abs(qs[:, 0] - fixed_point_pre(p))
    ratios = err[1:] / err[:-1]
    # contraction approaches the multiplier 0.5
    assert ratios[-1] == pytest.approx(0.5, abs=0.01)


def test_terminals():
    sysm, p = rimless_wheel_model(), RIMLESS_WHEEL.resolve()
    # too slow to pass the vertical: rolls back onto the previous spoke
    res = simulate(sysm, [p["gamma"] + p["alpha"], 0.5], MODE, p, section_crossings=5, options=OPTS)
    assert res.status is SimStatus.TERMINAL and res.terminal == "fall_back"
    assert [e.name for e in res.events] == ["collision", "fall_back"]
    assert "fell backwards" in res.message
    fall = res.events[-1]
    assert fall.state_before[1] < 0 and fall.time < 1.0  # rolling back, at the first return
    assert fall.state_before[0] == pytest.approx(p["gamma"] - p["alpha"], abs=1e-8)
    # started past the collision angle: nothing stops it before the horizontal
    res = simulate(sysm, [0.6, 0.2], MODE, p, options=OPTS)
    assert res.status is SimStatus.TERMINAL and res.terminal == "fall_forward"
    assert res.final_state[0] == pytest.approx(math.pi / 2, abs=1e-10)
    assert res.success  # a terminal condition is a physical outcome, computed faithfully


def test_simulation_success():
    sysm, p = rimless_wheel_model(), RIMLESS_WHEEL.resolve()
    x0 = [p["gamma"] - p["alpha"], 1.2 * fixed_point_pre(p)]
    done = simulate(sysm, x0, MODE, p, section_crossings=2, options=OPTS)
    assert done.status is SimStatus.COMPLETED and done.success and done.ok
    # the time limit is the goal when no crossing count is asked for, a failure otherwise
    short = SimOptions(rtol=OPTS.rtol, atol=OPTS.atol, t_max=1e-3)
    free = simulate(sysm, x0, MODE, p, options=short)
    assert free.status is SimStatus.TIME_LIMIT and free.success and not free.ok
    cut = simulate(sysm, x0, MODE, p, section_crossings=2, options=short)
    assert cut.status is SimStatus.TIME_LIMIT and not cut.success
    assert "time limit" in cut.message


def test_preset_and_ranges():
    pre = get_preset("rimless-wheel")
    assert pre is RIMLESS_WHEEL
    assert pre.resolve() == {"g": 9.81, "l": 1.0, "alpha": math.pi / 8, "gamma": 0.08}
    assert all(s.startswith("assumed: textbook values") for s in pre.sources.values())
    sysm = rimless_wheel_model()
    for name, bad in [("alpha", 0.0), ("alpha", math.pi / 4), ("gamma", -0.01),
                      ("gamma", math.pi / 4), ("l", 0.0), ("g", -1.0)]:
        with pytest.raises(ParameterError, match=rf"{name} = .* valid range"):
            sysm.param_vector({name: bad})
