"""Input validation (parameters, presets, options, states) and simulation statuses."""

import math
import re
import time

import casadi as ca
import numpy as np
import pytest
from edubot_opt_problems.edubot import EDUBOT, edubot_model, touchdown_state

from edubot_opt import (
    EdubotOptError,
    HybridSystem,
    ModelError,
    OptionError,
    Parameter,
    ParameterError,
    SimOptions,
    SimStatus,
    StateError,
    StateVar,
    get_preset,
    simulate,
)

P = EDUBOT.resolve()
FLIGHT = "A:air/air"
POSITIVE = ["M", "J", "w", "l0", "g", "k1", "k2"]


def test_error_hierarchy():
    for cls in (ParameterError, ModelError, StateError, OptionError):
        assert issubclass(cls, EdubotOptError) and issubclass(cls, ValueError)


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_positive_parameters(name, bad):
    sysm = edubot_model("damped")
    msg = rf"parameter {name} = {re.escape(repr(bad))} is outside its valid range: {name} .* > 0"
    with pytest.raises(ParameterError, match=msg):
        sysm.param_vector({**P, name: bad})
    # the simulator validates a mapping the same way
    with pytest.raises(ParameterError, match=msg):
        simulate(sysm, touchdown_state(sysm, P, -0.59, 0.02, -0.5), FLIGHT, {**P, name: bad})


@pytest.mark.parametrize("name", ["B1", "B2"])
def test_damping_nonnegative(name):
    sysm = edubot_model("damped")
    with pytest.raises(ParameterError, match=rf"{name} = -0.5 is outside .* >= 0"):
        sysm.param_vector({**P, name: -0.5})
    sysm.param_vector({**P, name: 0.0})  # zero damping is valid


def test_gamma_at_least_one():
    sysm = edubot_model("damped")
    with pytest.raises(ParameterError, match=r"gamma = 0.99 is outside .* >= 1"):
        sysm.param_vector({**P, "gamma": 0.99})
    sysm.param_vector({**P, "gamma": 1.0})


@pytest.mark.parametrize("name", POSITIVE + ["B1", "B2", "gamma"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nonfinite(name, bad):
    with pytest.raises(ParameterError, match=rf"{name} = {bad!r} .* must be finite"):
        edubot_model("damped").param_vector({**P, name: bad})


@pytest.mark.parametrize("name", POSITIVE + ["B1", "B2", "gamma"])
def test_non_numeric(name):
    with pytest.raises(ParameterError, match=rf"{name} = 'heavy' is not a number; valid: >"):
        edubot_model("damped").param_vector({**P, name: "heavy"})
    with pytest.raises(ParameterError, match=rf"{name} = None is not a number"):
        edubot_model("damped").param_vector({**P, name: None})


def test_numeric_strings_accepted():
    v = edubot_model("damped").param_vector({**P, "k1": "1200"})
    assert v[edubot_model("damped").parameter_names.index("k1")] == 1200.0


def test_unknown_parameter_name_strict():
    with pytest.raises(ParameterError, match=r"unknown parameter 'k3'.*valid names: M, J"):
        edubot_model("damped").param_vector({"k3": 1.0}, strict=True)


# ---------------------------------------------------------------- presets
def test_presets():
    with pytest.raises(ParameterError, match=r"unknown preset 'nope'; valid presets: .*edubot"):
        get_preset("nope")
    with pytest.raises(ParameterError, match=r"unknown parameter 'mass'; valid names: M, J"):
        EDUBOT.resolve({"mass": 3.0})
    assert get_preset("edubot") is EDUBOT
    # J = M w^2 / 3 follows M and w unless overridden
    v = EDUBOT.resolve({"M": 2.0, "w": 0.1})
    assert v["J"] == pytest.approx(2.0 * 0.1**2 / 3, rel=1e-15)
    assert EDUBOT.resolve({"M": 2.0, "J": 0.5})["J"] == 0.5
    assert EDUBOT.resolve()["J"] == pytest.approx(3.3 * 0.08**2 / 3, rel=1e-15)
    assert EDUBOT.source("J", {"J": 0.5}) == "set by user"
    assert EDUBOT.source("k1").startswith("paper:")
    assert all(s.startswith(("paper:", "assumed:", "standard")) for s in EDUBOT.sources.values())


# ---------------------------------------------------------------- options
@pytest.mark.parametrize(("field", "value", "pattern"), [
    ("rtol", 0.0, r"SimOptions.rtol = 0.0 is invalid: must be a number >= 1e-15"),
    ("rtol", math.nan, r"SimOptions.rtol = nan"),
    ("atol", 1.0, r"SimOptions.atol = 1.0 .* <= 0.01"),
    ("method", "euler", r"SimOptions.method = 'euler' .* one of"),
    ("t_max", -1.0, r"SimOptions.t_max = -1.0 .* > 0"),
    ("t_max", math.inf, r"SimOptions.t_max = inf"),
    ("max_step", 0.0, r"SimOptions.max_step = 0.0 .* > 0"),
    ("max_events", 0, r"SimOptions.max_events = 0 .* an integer >= 1"),
    ("max_events", 2.5, r"SimOptions.max_events = 2.5 .* an integer"),
    ("zeno_events", 1, r"SimOptions.zeno_events = 1"),
    ("zeno_window", 0.0, r"SimOptions.zeno_window = 0.0"),
    ("guard_tol", -1e-12, r"SimOptions.guard_tol = -1e-12"),
    ("rtol", "1e-8", r"SimOptions.rtol = '1e-08'|SimOptions.rtol = '1e-8'"),
])
def test_sim_options_invalid(field, value, pattern):
    with pytest.raises(OptionError, match=pattern):
        SimOptions(**{field: value})


# ---------------------------------------------------------------- statuses
def test_roll_over_is_a_status():
    sysm = edubot_model("damped")
    x0 = touchdown_state(sysm, P, -0.59, 0.02, 60.0)
    res = simulate(sysm, x0, FLIGHT, P, section_crossings=5)
    assert res.status is SimStatus.TERMINAL and not res.ok
    assert res.terminal == "roll_over"
    assert "rolled over" in res.message and "t = " in res.message
    assert res.events[-1].terminal and res.events[-1].name == "roll_over"
    assert abs(math.cos(res.final_state[2])) < 1e-10


def bouncing_ball(restitution):
    ball = HybridSystem("ball", [StateVar("y", "m"), StateVar("v", "m/s")],
                        [Parameter("g", 9.81), Parameter("e", restitution)])
    y, v, g, e = (ball.sym(n) for n in ("y", "v", "g", "e"))
    ball.add_mode("fall", ca.vertcat(v, -g))
    ball.add_transition("impact", "fall", "fall", y, -1, reset=ca.vertcat(y, -e * v))
    return ball


def test_zeno_bouncing_ball():
    ball = bouncing_ball(0.5)
    start = time.perf_counter()
    res = simulate(ball, [1.0, 0.0], "fall", ball.param_vector(), options=SimOptions(t_max=10.0))
    elapsed = time.perf_counter() - start
    assert res.status is SimStatus.ZENO, res.message
    assert "Zeno" in res.message
    # impacts accumulate at t = sqrt(2 h / g) (1 + 2 e / (1 - e))
    t_zeno = math.sqrt(2 / 9.81) * (1 + 2 * 0.5 / 0.5)
    assert res.events[-1].time == pytest.approx(t_zeno, abs=1e-6)
    assert res.events[-1].time < t_zeno
    assert 20 < len(res.events) < 100
    assert elapsed < 2.0


def test_elastic_ball_is_not_zeno():
    ball = bouncing_ball(1.0)
    res = simulate(ball, [1.0, 0.0], "fall", ball.param_vector(), options=SimOptions(t_max=3.0))
    assert res.status is SimStatus.TIME_LIMIT
    # impacts every 2 sqrt(2 / g) after the first
    times = np.array([e.time for e in res.events])
    np.testing.assert_allclose(np.diff(times), 2 * math.sqrt(2 / 9.81), rtol=1e-8)


def test_time_limit_and_max_events():
    sysm = edubot_model("damped")
    x0 = touchdown_state(sysm, P, -0.59, 0.02, -0.5)
    res = simulate(sysm, x0, FLIGHT, P, options=SimOptions(t_max=0.5))
    assert res.status is SimStatus.TIME_LIMIT and "t_max = 0.5" in res.message
    assert res.t[-1] == pytest.approx(0.5, rel=1e-15)
    res = simulate(sysm, x0, FLIGHT, P, options=SimOptions(max_events=3))
    assert res.status is SimStatus.MAX_EVENTS and len(res.events) == 3


@pytest.mark.parametrize("x0", [[0.1, 0.0, 0.0], [0.1, 0.0, 0.0, 0.0, 0.0],
                                [0.1, math.nan, 0.0, 0.0], [0.1, 0.0, math.inf, 0.0]])
def test_malformed_state(x0):
    with pytest.raises(StateError, match=r"initial state must be 4 finite numbers"):
        simulate(edubot_model("damped"), x0, FLIGHT, P)


def test_unknown_mode_and_bad_parameter_vector():
    sysm = edubot_model("damped")
    with pytest.raises(ModelError, match=r"unknown mode 'A:fly/fly'; modes are"):
        simulate(sysm, [0.12, 0.0, 0.0, 0.0], "A:fly/fly", P)
    with pytest.raises(ModelError, match=r"expected 10 parameters"):
        simulate(sysm, [0.12, 0.0, 0.0, 0.0], FLIGHT, [1.0, 2.0])
    with pytest.raises(StateError, match=r"section_crossings must be >= 0"):
        simulate(sysm, [0.12, 0.0, 0.0, 0.0], FLIGHT, P, section_crossings=-1)


# ------------------------------------------------------ caches and RK tableaux
def test_function_cache_builds_once_and_needs_tuple_keys():
    from edubot_opt.core.cache import FunctionCache

    calls = []
    c = FunctionCache("test")
    assert c.get(("a", 1), lambda: calls.append(1) or "A") == "A"
    assert c.get(("a", 1), lambda: calls.append(2) or "B") == "A"
    assert calls == [1] and ("a", 1) in c and len(c) == 1 and c.kinds() == {"a"}
    with pytest.raises(TypeError, match="tuples"):
        c.get("a", lambda: None)
    c.clear()
    assert len(c) == 0


def test_rk_tableaux_are_consistent_and_shared():
    from scipy.integrate import DOP853

    from edubot_opt.sim import batch
    from edubot_opt.sim.tableau import rk_step, tableau

    for method, order in (("dop853", 8), ("rk4", 4)):
        A, B, C = tableau(method)
        assert np.sum(B) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(A.sum(axis=1), C, atol=1e-15)  # row sums are the nodes
        # x' = x: one step is exp(h) to the method's order
        h = 0.1
        err = abs(rk_step(lambda x, _p: x, 1.0, None, h, method) - np.exp(h))
        assert err < 10 * h ** (order + 1) / math.factorial(order + 1)
    np.testing.assert_array_equal(tableau("dop853")[0], DOP853.A)
    assert batch.rk_step is rk_step  # the batch map steps with the shared tableau
    with pytest.raises(ValueError, match="rk4"):
        tableau("euler")
