"""Work bounds: no simulation or solve runs unbounded (issue 12, item 6).

The parameter sets that hung the command line are refused at once by the
EduBot model's time-scale bounds (exit 2, one line naming the parameter); a
parameter set that is admissible but still stiff, and any other runaway run,
stops at a work bound (right-hand-side evaluations, wall seconds, IPOPT's wall
time) with a status saying so. The subprocess timeouts are a safety net only:
the tests assert statuses and messages, never wall time.
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import casadi as ca
import numpy as np
import pytest
from edubot_opt_problems.edubot import EDUBOT, MIN_TIME_SCALE, edubot_model, touchdown_state

from edubot_opt import (
    HybridSystem,
    Parameter,
    SimOptions,
    SimStatus,
    SolveOptions,
    StateVar,
    simulate,
    solve_gait,
)
from edubot_opt.orbit.solve import GaitStatus

P = EDUBOT.resolve()
FLIGHT = "A:air/air"
SAFETY_TIMEOUT = 300  # s: only so that a regression fails instead of hanging the suite


def _cli(*argv):
    return subprocess.run([sys.executable, "-m", "edubot_opt", *argv], capture_output=True,
                          text=True, timeout=SAFETY_TIMEOUT)


@pytest.mark.parametrize(("argv", "fragments"), [
    (("simulate", "-n", "1", "--set", "J=1e-9"), ("roll sqrt(J / (gamma k w^2))", "J = 1e-09")),
    (("fixed-point", "--set", "J=1e-12"), ("roll", "J = 1e-12")),
    (("fixed-point", "--set", "k1=1e308", "--set", "k2=1e308"),
     ("heave sqrt(M / (gamma k))", "k1 = 1e+308", "k2 = 1e+308")),
    (("fixed-point", "--set", "k1=1e12"), ("heave", "k1 = 1e+12")),
    (("simulate", "--set", "gamma=1e300"), ("heave", "gamma = 1e+300")),
], ids=["simulate-J-1e-9", "fixed-point-J-1e-12", "fixed-point-k-1e308", "fixed-point-k1-1e12",
        "simulate-gamma-1e300"])
def test_hanging_parameter_sets_are_refused_at_once(argv, fragments):
    res = _cli(*argv)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    # one line, no NumPy warnings, no traceback
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("edubot-opt: error: parameters too stiff"), lines[0]
    assert f"below its minimum {MIN_TIME_SCALE:g} s" in lines[0]
    for f in fragments:
        assert f in lines[0], lines[0]


def test_preset_time_scales_are_far_above_the_bound():
    system = edubot_model("damped")
    scales = system.time_scale_values(system.param_vector(P))
    assert len(scales) == 5 and min(scales.values()) > 10 * MIN_TIME_SCALE


def test_step_limit_names_the_stiff_parameter():
    # admissible (every time scale above the bound) but stiff: a roll inertia at 1/280 of the
    # preset's with weak dampers; a small evaluation budget stops the run with the cause named
    params = {**P, "J": 2.5e-5, "B1": 2.0, "B2": 2.0}
    system = edubot_model("damped")
    x0 = touchdown_state(system, params, -0.59, 0.02, 0.0)
    res = simulate(system, x0, FLIGHT, params, section_crossings=50,
                   options=SimOptions(t_max=60.0, max_evaluations=20_000))
    assert res.status is SimStatus.STEP_LIMIT and not res.success
    assert res.evaluations == 20_000
    assert "max_evaluations = 20000" in res.message
    assert "roll sqrt(J / (gamma k w^2)) time scale is 0.00114 s (J = 2.5e-05" in res.message
    assert np.all(np.isfinite(res.final_state))


def test_step_limit_ends_any_long_run():
    system = edubot_model("damped")
    x0 = touchdown_state(system, P, -0.59, 0.02, 0.0)
    res = simulate(system, x0, FLIGHT, P, options=SimOptions(t_max=1e6, max_evaluations=5000))
    assert res.status is SimStatus.STEP_LIMIT and res.evaluations == 5000
    assert res.t[-1] < 1e6


def test_wall_time_bound():
    system = edubot_model("damped")
    x0 = touchdown_state(system, P, -0.59, 0.02, 0.0)
    # the clock is read every 4096 evaluations: the first reading is past 1 ms
    res = simulate(system, x0, FLIGHT, P, options=SimOptions(t_max=1e6, max_wall_time=1e-3))
    assert res.status is SimStatus.WALL_TIME and not res.success
    assert "max_wall_time = 0.001 s" in res.message
    assert res.evaluations == 4096


def test_diverging_flow_fails_without_numpy_warnings():
    # x' = -a x with a = 1e300: the solver's first trial steps overflow
    system = HybridSystem("decay", [StateVar("x")], [Parameter("a", 1.0)])
    system.add_mode("m", ca.vertcat(-system.sym("a") * system.sym("x")))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = simulate(system, [1.0], "m", [1e300], options=SimOptions(t_max=10.0))
    assert res.status is SimStatus.FAILED and not res.success
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], caught


def test_non_finite_vector_field_is_a_failed_status():
    # x' = log(x) is NaN once x < 0: the run stops with the state where it happened
    system = HybridSystem("log", [StateVar("x")], [Parameter("a", 1.0)])
    system.add_mode("m", ca.vertcat(system.sym("a") * ca.log(system.sym("x"))))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = simulate(system, [-1.0], "m", [1.0], options=SimOptions(t_max=1.0))
    assert res.status is SimStatus.FAILED
    assert "the vector field is not finite at t = 0 s" in res.message
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], caught


def test_ipopt_wall_time_is_a_failed_gait_with_the_bound_named():
    system = edubot_model("damped")
    sol = solve_gait(system, P, [-0.32, 0.02, -0.77],
                     options=SolveOptions(max_wall_time=1e-6))
    assert not sol.success and sol.status is GaitStatus.IPOPT_FAILED
    assert sol.ipopt_status == "Maximum_WallTime_Exceeded"
    assert "SolveOptions.max_wall_time = 1e-06 s" in sol.message
    assert "time scale is" in sol.message  # the model's fastest, with its parameters
    assert sol.solver.ipopt_options["ipopt"]["max_wall_time"] == 1e-6


def test_bounded_rhs_of_the_direct_integrations():
    # forced guesses and segment re-simulations integrate with solve_ivp directly
    from scipy.integrate import solve_ivp

    from edubot_opt.sim.simulate import WorkBoundError, bounded_rhs

    fun = bounded_rhs(lambda y: -1e6 * y, "stiff decay", budget=500)
    with pytest.raises(WorkBoundError, match="stiff decay: step limit of 500"):
        solve_ivp(fun, (0.0, 10.0), [1.0], method="DOP853", rtol=1e-10, atol=1e-12)
    fun = bounded_rhs(lambda y: np.log(y), "log")
    with pytest.raises(WorkBoundError, match="log: the vector field is not finite"):
        with np.errstate(all="ignore"):
            solve_ivp(fun, (0.0, 1.0), [-1.0])
