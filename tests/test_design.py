"""Gait design by IPOPT over the orbit and the parameters (edubot_opt.study.design).

Every optimum is checked here independently of the optimiser's own
verification: a *fresh* GaitSolver (not the one the design used) re-solves the
gait at the optimal parameters from the optimal decision vector, its Floquet
multipliers come from the saltation products of :mod:`edubot_opt.orbit.floquet`, and
the event-driven simulator (rtol 1e-12) must return to the touchdown state
within 1e-8 (measured 1.6e-11: the BVP's error estimate).
"""

import argparse

import numpy as np
import pytest
from edubot_opt_problems.edubot import EDUBOT, edubot_model

from edubot_opt.cli.common import add_common_options
from edubot_opt.cli.design import add_design_parser, design_main
from edubot_opt.core.errors import OptionError, ParameterError
from edubot_opt.orbit.solve import GaitSolver
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions
from edubot_opt.study.design import (
    DesignOptions,
    DesignProblem,
    DesignStatus,
    VerificationStatus,
    characteristic_polynomial,
    deflate_one,
    optimize_design,
    schur_cohn_conditions,
    symbolic_return_jacobian,
)

P = EDUBOT.resolve()
FREE = {"k1": (500.0, 1900.0), "gamma": (1.0, 3.0)}
HI = SimOptions(rtol=1e-12, atol=1e-14)


@pytest.fixture(scope="module")
def start():
    from edubot_opt.orbit.gaits import solve_gait

    sysm = edubot_model("damped")
    sol = solve_gait(sysm, P, q=[-0.32, 0.02, -0.77])
    assert sol.success, sol.message
    return sol


def independent_check(start, result):
    """Re-solve, multipliers and forward simulation without the design module."""
    solver = GaitSolver(start.system, start.sequence, start.bvp.options,
                        nodes=start.bvp.layout.nodes)
    p = start.system.param_vector(result.params)
    sol = solver.solve(p, result.w)
    assert sol.success, sol.message
    r = ReturnMap(start.system, p, options=HI).evaluate(sol.q0)
    assert r.success and r.events == list(start.sequence)
    assert np.max(np.abs(r.q - sol.q0)) <= 1e-8
    return sol


# ------------------------------------------------------------ building blocks
def test_schur_cohn_conditions_are_the_spectral_radius_test():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 4):
        for _ in range(400):
            A = rng.normal(size=(n, n)) * rng.uniform(0.1, 1.5)
            rho = rng.uniform(0.2, 1.5)
            c = characteristic_polynomial(A)
            # np.poly goes through eigenvalues (backward stable): coefficients to ~eps |A|^k,
            # covered by the default rtol 1e-7 plus atol 1e-12 for the near-zero ones
            np.testing.assert_allclose(c[::-1], np.poly(A), atol=1e-12)
            inside = max(abs(np.linalg.eigvals(A))) < rho
            assert (min(schur_cohn_conditions(c, rho)) > 0) == inside
    # a root on the circle makes a condition vanish (to the rounding of products of entries
    # <= 1: ~1e-17; deflation: products of the roots, exact to rounding)
    c = characteristic_polynomial(np.diag([0.8, 0.3, -0.5]))
    assert min(schur_cohn_conditions(c, 0.8)) == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(deflate_one(characteristic_polynomial(np.diag([1.0, 0.5, -0.3]))),
                               np.poly([0.5, -0.3])[::-1], atol=1e-15)


def test_symbolic_jacobian_is_the_floquet_jacobian(start):
    J = np.asarray(symbolic_return_jacobian(start.bvp)(start.w, start.params))
    # the same formulas, symbolic instead of numeric: measured 7e-15
    np.testing.assert_allclose(J, start.floquet().jacobian, rtol=0, atol=1e-12)


# -------------------------------------------------- (a) minimum roll, stable
def test_minimum_roll_design_satisfies_its_constraints(start):
    problem = DesignProblem(FREE, "max-roll", rho_max=0.8, section={"hd": -0.35})
    res = optimize_design(start, problem)
    assert res.success, res.message
    assert res.verification.passed
    assert res.status is DesignStatus.SUCCESS and res.ipopt_status == "Solve_Succeeded"
    assert res.verification.success and res.verification.status is VerificationStatus.VERIFIED
    d = res.to_dict()
    assert d["status"] == "success" and d["ipopt_status"] == res.ipopt_status
    assert d["verification"]["status"] == "verified"
    assert all(set(m) == {"re", "im", "abs"} for m in d["verification"]["multipliers"])
    sol = independent_check(start, res)
    # the constraints: touchdown rate, spectral radius, same parameters elsewhere; the
    # verification that passed re-solved this same BVP (same nodes, same start) and checked
    # them to its section_tol = 1e-8 and rho_tol = 1e-9
    assert abs(sol.q0[0] + 0.35) <= 1e-8
    rho = sol.floquet().spectral_radius
    assert rho <= 0.8 + 1e-9  # measured 0.79733
    assert FREE["k1"][0] <= res.free["k1"] <= FREE["k1"][1]
    assert FREE["gamma"][0] <= res.free["gamma"] <= FREE["gamma"][1]
    for n in ("M", "J", "w", "l0", "g", "k2", "B1", "B2"):
        assert res.params[n] == P[n]
    # the objective is the roll maximum of the verified orbit (the optimiser samples the
    # RK steps, the check a 4x finer grid: measured 3.1e-4 rad apart)
    assert res.verification.max_roll >= res.objective - 1e-9
    assert res.verification.max_roll - res.objective < 2e-3
    # measured: k1 = 963.36, gamma = 1.5107, max roll 0.21765 rad; the touchdown gap of
    # the two legs is at its lower bound (the roll falls as the landings merge)
    assert res.objective < 0.2176467 + 1e-5
    assert "segment 0 duration" in res.active_bounds

    # a tighter bound (0.78) makes the radius constraint active and the roll larger
    tight = optimize_design(start, DesignProblem(FREE, "max-roll", 0.78, {"hd": -0.35}))
    assert tight.success, tight.message
    assert tight.build_time == 0.0  # the NLP was reused
    assert tight.verification.spectral_radius == pytest.approx(0.78, abs=1e-8)
    assert tight.objective > res.objective


# -------------------------------------------------------------- infeasibility
def test_infeasible_designs_are_reported(start):
    # no k1, gamma in the bounds reach a spectral radius of 0.01 (smallest near the
    # start: 0.935 at the least-violation point)
    res = optimize_design(start, DesignProblem(FREE, "max-roll", 0.01, {"hd": -0.35}))
    assert not res.success and res.infeasible
    assert res.status is DesignStatus.INFEASIBLE and res.to_dict()["status"] == "infeasible"
    assert res.message.startswith("infeasible") and "rho_max 0.01" in res.message
    assert res.verification is None
    # parameters pinned to the preset: the touchdown rate is the preset gait's (-0.3215),
    # so hd = -0.40 contradicts it
    pinned = {"k1": (1000.0, 1000.0), "gamma": (1.5, 1.5)}
    res = optimize_design(start, DesignProblem(pinned, "max-roll", 0.8, {"hd": -0.40}))
    assert not res.success and res.infeasible
    assert "hd = -0.3215" in res.message


# ----------------------------------------------------- (b) parameter fitting
def test_fit_recovers_the_parameters_of_measured_touchdowns(start):
    truth_p = start.system.param_vector({**P, "k1": 1020.0, "gamma": 1.48})
    truth = start.solver.solve(truth_p, start.w)
    assert truth.success
    res = optimize_design(start, DesignProblem(FREE, "fit", rho_max=None,
                                               data=truth.q0[None, :]))
    assert res.success, res.message
    # the design NLP holds the BVP rows only to DesignOptions.tol = 1e-10, and the chart rows
    # of the inverse BVP Jacobian reach 1773 here: the touchdown it fits is within 1.8e-7 of
    # the re-solved one, i.e. k1 and gamma within 2.7e-7 and 1.05e-7 relative through
    # pinv(dq0/dtheta) (measured 1.2e-10, 5.6e-11 and 1.2e-10; were rel 1e-7, atol 1e-9)
    assert res.free["k1"] == pytest.approx(1020.0, rel=3e-7)
    assert res.free["gamma"] == pytest.approx(1.48, rel=2e-7)
    sol = independent_check(start, res)
    np.testing.assert_allclose(sol.q0, truth.q0, rtol=0, atol=2e-7)


# ---------------------------------------------------------------- input errors
def test_problem_errors(start):
    with pytest.raises(OptionError, match="objective"):
        DesignProblem(FREE, "min-energy")
    with pytest.raises(OptionError, match="needs data"):
        DesignProblem(FREE, "fit")
    with pytest.raises(OptionError, match="lower <= upper"):
        DesignProblem({"k1": (2.0, 1.0)})
    with pytest.raises(OptionError, match="rho_max"):
        DesignProblem(FREE, rho_max=-1.0)
    with pytest.raises(OptionError, match="hessian"):
        DesignOptions(hessian="bfgs")
    with pytest.raises(ParameterError, match="unknown parameter 'k3'"):
        optimize_design(start, DesignProblem({"k3": (1.0, 2.0)}))
    with pytest.raises(ParameterError, match="valid range"):
        optimize_design(start, DesignProblem({"gamma": (0.2, 0.5)}))
    with pytest.raises(OptionError, match="section coordinate 'x9'"):
        optimize_design(start, DesignProblem(FREE, section={"x9": 1.0}))
    with pytest.raises(OptionError, match="data rows must have 3"):
        optimize_design(start, DesignProblem(FREE, "fit", data=[[1.0, 2.0]]))


def test_cli_usage_errors():
    parser = argparse.ArgumentParser(prog="edubot-opt")
    sub = parser.add_subparsers(dest="command", required=True)
    add_design_parser(sub, add_common_options)
    args = parser.parse_args(["optimize", "--free", "k1", "--model", "conservative"])
    with pytest.raises(OptionError, match="--model damped"):
        design_main(args)
    args = parser.parse_args(["optimize", "--free", "k1", "--bounds", "gamma=1:2"])
    with pytest.raises(OptionError, match="not --free"):
        design_main(args)
    args = parser.parse_args(["optimize", "--free", "kk"])
    with pytest.raises(ParameterError, match="unknown parameter 'kk'"):
        design_main(args)
    with pytest.raises(SystemExit):
        parser.parse_args(["optimize", "--free", "k1", "--bounds", "k1=3:1"])


@pytest.mark.slow
def test_fixed_energy_design_divides_out_the_energy_multiplier():
    """Conservative gait (l1 l2 = 1, radius 1.337): the energy multiplier 1 is divided out
    of the characteristic polynomial, so a bound of 1.2 on the other two can hold."""
    from edubot_opt_problems.edubot import default_energy

    from edubot_opt.orbit.gaits import solve_gait

    sysm = edubot_model("conservative")
    sol = solve_gait(sysm, P, q=[-0.4235, 0.105, -1.366], sequence="TD1 TD2 LO1 LO2 TD2",
                     energy=default_energy(P))
    assert sol.success, sol.message
    res = optimize_design(sol, DesignProblem({"k1": (800.0, 1200.0)}, "max-roll", 1.2))
    assert res.success, res.message
    # measured: k1 = 994.16, radius 1.2 (active), product of the multipliers 1
    assert res.verification.spectral_radius == pytest.approx(1.2, abs=1e-8)
    assert abs(np.prod(res.verification.multipliers) - 1) < 1e-9
