"""Stride-to-stride control of the conservative EduBot gait (edubot_opt.study.control).

The gait: TD1 TD2 LO1 LO2 TD2 at E0 = default_energy, fixed point
(hd, th, thd) = (-0.42350134, 0.10516731, -1.36589942), half-stride multipliers
-1.337 and -0.748 (unstable). Inputs u1, u2 multiply k1, k2 for one half-stride.

Tolerances (measured values in the comments):

* ``A`` of :func:`linearize` and the saltation Jacobian of ``floquet()``
  differentiate the same discretised orbit (measured 3e-13);
* ``B`` against central differences of the simulator's return map (adaptive
  DOP853 at rtol 1e-12, step 1e-5): noise ~1e-14 / 1e-5 = 1e-9 plus truncation
  ~h^2 |P'''| ~ 1e-10; measured 4.9e-9, tolerance 1e-6 as asked;
* the closed-loop simulation converges to the simulator's fixed point, which is
  the BVP's to the BVP's error estimate (~1e-11): measured floor 2.4e-11, so
  ``tol = 1e-9``.
"""

import argparse
import json

import numpy as np
import pytest
from edubot_opt_problems.edubot import EDUBOT, default_energy, edubot_model
from edubot_opt_problems.edubot_control import edubot_control_model

from edubot_opt.cli.common import add_common_options
from edubot_opt.cli.control import add_control_parser
from edubot_opt.core.errors import OptionError, ParameterError
from edubot_opt.orbit.floquet import ift_jacobian
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.study.control import (
    ClosedLoopStatus,
    closed_loop_simulation,
    design_controller,
    input_jacobian_fd,
    linearize,
    with_parameter_factors,
)

P = EDUBOT.resolve()
WORD = "TD1 TD2 LO1 LO2 TD2"
Q_SEED = [-0.4235, 0.105, -1.366]


@pytest.fixture(scope="module")
def gait():
    system = edubot_control_model("conservative")
    p = system.param_vector(P)
    sol = solve_gait(system, p, q=Q_SEED, sequence=WORD, energy=default_energy(P))
    assert sol.success, sol.message
    lin = linearize(sol, ("u1", "u2"))
    return system, sol, lin


@pytest.fixture(scope="module")
def lqr(gait):
    return design_controller(gait[2], "lqr", Q=1.0, R=1.0)


def unstable_start(lin, size=1e-3):
    """``q* + size v`` on the energy level, ``v`` the unstable eigenvector (unit norm)."""
    ev, vec = np.linalg.eig(lin.A_reduced)
    v = lin.basis @ np.real(vec[:, int(np.argmax(np.abs(ev)))])
    return lin.perturb(size * v / np.linalg.norm(v))


# ---------------------------------------------------------------- the model
def test_control_model_is_the_plain_model_with_scaled_springs():
    plain = edubot_model("conservative")
    ctl = edubot_control_model("conservative")
    assert ctl.parameter_names == (*plain.parameter_names, "u1", "u2")
    assert ctl.info["inputs"] == ("u1", "u2") and ctl.info["family"] == "edubot_control"
    rng = np.random.default_rng(3)
    pc = ctl.param_vector({**P, "u1": 1.3, "u2": 0.8})
    pp = plain.param_vector({**P, "k1": 1.3 * P["k1"], "k2": 0.8 * P["k2"]})
    for mode in plain.modes:
        for _ in range(3):
            x = np.array([0.09, -0.4, 0.1, -1.0]) + 0.01 * rng.normal(size=4)
            for kind in ("rhs", "outputs", "guards"):
                a = np.asarray(ctl.function(kind, mode)(x, pc))
                b = np.asarray(plain.function(kind, mode)(x, pp))
                # the same expressions with k1 u1 for 1.3 k1: a few ulp of entries <= ~100
                np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)


def test_parameter_factor_errors():
    plain = edubot_model("conservative")
    with pytest.raises(ParameterError, match="unknown parameter 'kk'"):
        with_parameter_factors(plain, {"kk": "u"})
    with pytest.raises(ParameterError, match="already a state or parameter"):
        with_parameter_factors(plain, {"k1": "k2"})
    with pytest.raises(ParameterError, match="at least one"):
        with_parameter_factors(plain, {})


# -------------------------------------------------------------- linearisation
def test_A_is_the_floquet_jacobian_and_the_gait_is_unstable(gait):
    _, sol, lin = gait
    fl = sol.floquet()
    # measured 3.3e-13 (saltation) and 0 (IFT). The IFT here and in floquet.ift_jacobian
    # are two code paths (other CasADi functions, right-hand sides and products), so they
    # agree to rounding amplified by cond(G_v) = 5e5 of the solve: eps cond = 1.1e-10
    assert np.max(np.abs(lin.A - fl.jacobian)) <= 1e-9 * np.max(np.abs(lin.A))
    assert np.max(np.abs(lin.A - ift_jacobian(sol))) <= 2e-10 * np.max(np.abs(lin.A))
    np.testing.assert_allclose(lin.q_star, [-0.42350134, 0.10516731, -1.36589942], atol=5e-8)
    mults = lin.open_loop_multipliers
    np.testing.assert_allclose(mults, fl.multipliers, rtol=0, atol=1e-9)
    np.testing.assert_allclose(mults.real, [-1.33687411, -0.74801359], atol=1e-7)
    assert abs(np.prod(mults) - 1) < 1e-9  # area preserving on the energy level
    # the energy multiplier 1 stays in the full 3x3 map
    assert np.min(np.abs(lin.all_multipliers - 1)) < 1e-9


def test_B_matches_finite_differences_of_the_simulator(gait):
    _, _, lin = gait
    B_fd = input_jacobian_fd(lin, step=1e-5)
    assert lin.B.shape == (3, 2)
    # measured 4.9e-9 on entries up to 4.8
    assert np.max(np.abs(lin.B - B_fd)) <= 1e-6
    # stiffness factors held over a stance conserve the energy: grad E . B = 0
    # (measured 2e-15 relative)
    assert lin.energy_leak < 1e-10
    # exact: linearize computes B_reduced as this very product
    np.testing.assert_allclose(lin.B_reduced, lin.basis.T @ lin.B, rtol=0, atol=0)


def test_state_space_model(gait):
    _, _, lin = gait
    sysd = lin.ss()
    assert sysd.dt is True and sysd.nstates == 2 and sysd.ninputs == 2
    np.testing.assert_allclose(sysd.A, lin.A_reduced)
    full = lin.ss(reduced=False)
    assert full.nstates == 3 and full.noutputs == 3


# ---------------------------------------------------------------- controllers
def test_lqr_closed_loop_multipliers_inside_the_unit_circle(gait, lqr):
    _, _, lin = gait
    assert lqr.K.shape == (2, 3) and lqr.K_reduced.shape == (2, 2)
    assert lqr.stable and lqr.spectral_radius < 0.5  # measured 0.2797, 0.0084
    # the full-section closed loop keeps the energy multiplier 1 and adds nothing
    cl_all = lqr.closed_loop_all
    assert np.min(np.abs(cl_all - 1)) < 1e-9
    rest = np.delete(cl_all, int(np.argmin(np.abs(cl_all - 1))))
    np.testing.assert_allclose(np.sort(np.abs(rest)), np.sort(np.abs(lqr.closed_loop_multipliers)),
                               atol=1e-9)
    # the gain does not act on the energy direction (K = K_r V^T with V^T grad E = 0 to
    # rounding: ~eps |K| |grad E| = 1e-14)
    np.testing.assert_allclose(lqr.K @ lin.energy_gradient, 0, atol=1e-12)


def test_closed_loop_converges_where_open_loop_diverges(gait, lqr):
    _, _, lin = gait
    q0 = unstable_start(lin)
    # on the energy level: perturb() runs Newton until |E - E*| <= 1e-15 max(1, E*)
    assert abs(lin.energy_at(q0) - lin.energy_value) < 1e-13
    ol = closed_loop_simulation(lin, None, q0, returns=40)
    cl = closed_loop_simulation(lin, lqr, q0, returns=25, tol=1e-9)
    # open loop: the distance grows by |l1| = 1.337 per return until it leaves (measured:
    # 0.1037 after 16 returns)
    assert ol.status is ClosedLoopStatus.DIVERGED and not ol.closed_loop
    assert ol.distances[-1] > 50 * ol.distances[0]
    ratios = ol.distances[2:8] / ol.distances[1:7]
    np.testing.assert_allclose(ratios, 1.33687, rtol=0.02)
    # closed loop: converged, at the predicted rate, on the gait's sequence and energy level
    assert cl.status is ClosedLoopStatus.CONVERGED and cl.closed_loop, cl.message
    assert cl.success and not ol.success and cl.to_dict()["success"] is True
    assert cl.distances[-1] <= 1e-9  # measured 2.4e-11
    rate = cl.distances[4:9] / cl.distances[3:8]
    np.testing.assert_allclose(rate, abs(lqr.closed_loop_multipliers[0]), rtol=0.05)
    assert all(" ".join(s) == WORD for s in cl.sequences)
    assert np.max(cl.energy_error) < 1e-9  # measured 1.1e-11
    assert cl.saturated == 0
    np.testing.assert_allclose(cl.u[0], lqr.input(q0))
    assert np.max(np.abs(cl.u[-1] - 1)) < 1e-8


def test_pole_placement(gait):
    _, _, lin = gait
    ctl = design_controller(lin, "place", poles=[0.2, 0.1])
    np.testing.assert_allclose(np.sort(ctl.closed_loop_multipliers.real), [0.1, 0.2], atol=1e-9)
    cl = closed_loop_simulation(lin, ctl, unstable_start(lin), returns=18)
    assert cl.converged, cl.message


def test_design_errors(gait):
    system, sol, lin = gait
    with pytest.raises(ParameterError, match="unknown parameter 'u3'"):
        linearize(sol, ("u1", "u3"))
    with pytest.raises(OptionError, match="Q must be a number or a finite 2x2"):
        design_controller(lin, "lqr", Q=np.eye(3))
    with pytest.raises(OptionError, match="R must be positive definite"):
        design_controller(lin, "lqr", R=-1.0)
    with pytest.raises(OptionError, match="needs 2 poles"):
        design_controller(lin, "place")
    with pytest.raises(OptionError, match="inside the unit circle"):
        design_controller(lin, "place", poles=[1.2, 0.1])
    with pytest.raises(OptionError, match="method = 'pid'"):
        design_controller(lin, "pid")
    with pytest.raises(OptionError, match="returns = 0"):
        closed_loop_simulation(lin, None, lin.q_star, returns=0)
    with pytest.raises(OptionError, match="u_bounds"):
        closed_loop_simulation(lin, None, lin.q_star, u_bounds=(0.0, 2.0))


# ---------------------------------------------------------------- damped model
def test_damped_gait_linearisation():
    """Without energy the design coordinates are the whole section."""
    system = edubot_control_model("damped")
    sol = solve_gait(system, system.param_vector(P), q=[-0.32, 0.02, -0.77])
    assert sol.success, sol.message
    lin = linearize(sol)
    assert not lin.on_energy_level and np.array_equal(lin.basis, np.eye(3))
    assert np.max(np.abs(lin.A - sol.floquet().jacobian)) <= 1e-9 * np.max(np.abs(lin.A))
    assert np.max(np.abs(lin.B - input_jacobian_fd(lin))) <= 1e-6  # measured ~1e-9
    ctl = design_controller(lin, "lqr")
    assert ctl.spectral_radius < sol.floquet().spectral_radius  # 0.796 open loop


# ------------------------------------------------------------------------ CLI
def _parser():
    parser = argparse.ArgumentParser(prog="edubot-opt")
    sub = parser.add_subparsers(dest="command", required=True)
    add_control_parser(sub, add_common_options)
    return parser


def test_cli_usage_errors():
    from edubot_opt.cli.control import control_main

    args = _parser().parse_args(["control", "--method", "place"])
    with pytest.raises(OptionError, match="--poles"):
        control_main(args)
    args = _parser().parse_args(["control", "--energy", "4"])
    with pytest.raises(ParameterError, match="--energy needs --model conservative"):
        control_main(args)


@pytest.mark.slow
def test_cli_json(capsys):
    args = _parser().parse_args(["control", "--model", "conservative", "--json",
                                 "--returns", "30"])
    code = args.handler(args)
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["success"]
    assert out["controller"]["stable"]
    assert out["open_loop_simulation"]["status"] == "diverged"
    assert out["closed_loop_simulation"]["status"] == "converged"
    assert out["B_finite_difference_error"] < 1e-6
