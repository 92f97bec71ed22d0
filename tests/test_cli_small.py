"""Smaller command-line cases of issue 12 (case 11): control, optimize, continue --max-points."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import assert_usage_error, run

from edubot_opt.core.errors import OptionError
from edubot_opt.study.control import (
    ClosedLoopStatus,
    closed_loop_simulation,
    design_controller,
    linearize,
)


# ------------------------------------------------------------------ usage errors, before work
@pytest.mark.parametrize("argv, fragments", [
    (["control", "--model", "conservative", "--energy", "nan"], ["--energy", "finite"]),
    (["control", "--model", "conservative", "--energy", "3.2"], ["--energy", "M g l0",
                                                                 "3.2373"]),
    (["control", "--model", "conservative", "--energy", "-5"], ["--energy", "M g l0"]),
    (["control", "--poles", "0.5,0.3"], ["--poles", "--method place"]),
    (["optimize", "--free", "k1", "--bounds", "k1=-5:2000"], ["--bounds", "k1=-5:2000",
                                                              "lower bound -5",
                                                              "valid range of k1"]),
    (["optimize", "--free", "B1", "--bounds", "B1=-1:30"], ["--bounds", "B1 must be"]),
])
def test_bad_values_are_refused_with_one_line(capsys, argv, fragments):
    code, out, err = run(capsys, *argv)
    assert_usage_error(code, out, err, *fragments)


def test_continue_max_points_1_gives_the_start_point_alone(capsys):
    code, out, err = run(capsys, "continue", "--model", "bouncing_ball", "--param", "A",
                         "--max-points", "1", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert len(doc["points"]) == 1 and doc["status"] == "max_points"
    assert doc["message"] == "1 point"
    code, out, err = run(capsys, "continue", "--model", "bouncing_ball", "--param", "A",
                         "--max-points", "2", "--json")
    assert len(json.loads(out)["points"]) == 2


def test_resume_needs_a_matching_out(capsys, tmp_path):
    f = tmp_path / "b.json"
    code, out, err = run(capsys, "continue", "--resume")
    assert_usage_error(code, out, err, "--resume", "--out")
    code, out, err = run(capsys, "continue", "--resume", "--out", str(f))
    assert_usage_error(code, out, err, "--resume", "does not exist")
    ball = ["continue", "--model", "bouncing_ball", "--param", "A", "--max-points", "2"]
    assert run(capsys, *ball, "--out", str(f))[0] == 0
    code, out, err = run(capsys, *ball, "--out", str(f), "--resume", "--set", "e=0.6")
    assert_usage_error(code, out, err, "--resume", "e = 0.5, not 0.6")
    code, out, err = run(capsys, "continue", "--model", "bouncing_ball", "--param", "omega",
                         "--out", str(f), "--resume")
    assert_usage_error(code, out, err, "--resume", "in A, not", "in omega")


# ------------------------------------------------------------------ the control confirmation
@pytest.fixture(scope="module")
def damped():
    """The damped control model's gait (stable open loop, spectral radius 0.796) and LQR."""
    from edubot_opt_problems.edubot import GAIT_SEEDS  # noqa: F401  (registers the models)
    from edubot_opt_problems.edubot_control import edubot_control_model

    from edubot_opt.cli.control import seeded_gait
    from edubot_opt.model.presets import get_preset

    system = edubot_control_model("damped")
    values = get_preset("edubot").resolve({})
    p = system.param_vector({k: v for k, v in values.items() if k in system.parameter_names})
    sol = seeded_gait(system, p, "damped", "dominant")
    assert sol.success, sol.message
    lin = linearize(sol, ("u1", "u2"))
    ctl = design_controller(lin, "lqr")
    ev, vec = np.linalg.eig(lin.A_reduced)
    v = np.real(vec[:, int(np.argmax(np.abs(ev)))])
    return lin, ctl, lin.perturb(1e-3 * v / np.linalg.norm(v))


def test_plain_control_confirms_a_stable_closed_loop(capsys):
    """It used to exit 4: 4.83e-09 > 1e-9 after 40 returns (a fixed threshold)."""
    code, out, err = run(capsys, "control")
    assert code == 0, out + err
    assert "result  closed loop confirmed" in out
    assert "closed  converged" in out


def test_confirmation_follows_the_predicted_contraction(damped):
    lin, ctl, q0 = damped
    cl = closed_loop_simulation(lin, ctl, q0, returns=40)
    assert cl.status is ClosedLoopStatus.CONVERGED, cl.message
    assert cl.distances[-1] > 1e-9  # the old fixed threshold would have refused it
    # the simulated distances track the linearised closed loop (measured within 2 %)
    np.testing.assert_allclose(cl.distances, cl.predicted, rtol=0.05)
    np.testing.assert_allclose(cl.predicted_rate, ctl.spectral_radius, rtol=1e-12)
    assert cl.to_dict()["predicted_rate"] == pytest.approx(ctl.spectral_radius)


def test_a_loop_slower_than_predicted_is_not_confirmed(damped):
    """The inputs held at u* (open loop, rate 0.796) judged against the LQR's 0.725."""
    lin, ctl, q0 = damped
    res = closed_loop_simulation(lin, ctl, q0, returns=40, policy=lambda q: lin.u_star.copy())
    assert res.status is ClosedLoopStatus.NOT_CONVERGED
    assert "contracts more slowly than its multipliers" in res.message
    # over a few returns the difference is within the slack: no false alarm either way
    short = closed_loop_simulation(lin, ctl, q0, returns=3, policy=lambda q: lin.u_star.copy())
    assert short.status is ClosedLoopStatus.CONVERGED, short.message


def test_an_unstable_loop_is_not_confirmed():
    """The conservative gait's open loop (multiplier -1.337): too few returns to diverge."""
    from edubot_opt_problems.edubot import gait_seed
    from edubot_opt_problems.edubot_control import edubot_control_model

    from edubot_opt.model.presets import get_preset
    from edubot_opt.orbit.gaits import solve_gait

    system = edubot_control_model("conservative")
    values = get_preset("edubot").resolve({})
    p = system.param_vector({k: v for k, v in values.items() if k in system.parameter_names})
    from edubot_opt_problems.edubot import default_energy

    seed = gait_seed("conservative", "dominant")
    sol = solve_gait(system, p, q=seed.q, sequence=seed.sequence,
                     energy=default_energy(system.param_dict(p)))
    assert sol.success, sol.message
    lin = linearize(sol, ("u1", "u2"))
    ev, vec = np.linalg.eig(lin.A_reduced)
    v = lin.basis @ np.real(vec[:, int(np.argmax(np.abs(ev)))])
    q0 = lin.perturb(1e-3 * v / np.linalg.norm(v))
    res = closed_loop_simulation(lin, None, q0, returns=5)
    assert res.status is ClosedLoopStatus.NOT_CONVERGED, res.message
    assert "does not contract" in res.message and res.predicted_rate > 1.3
    with pytest.raises(OptionError, match="slack"):
        closed_loop_simulation(lin, None, q0, returns=5, slack=0.5)
