"""The shooting flows built by replaying one RK step are the written-out graphs, exactly;
the accumulated (``mapaccum``) flows of the orbit samples give the same values, bit for bit."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from edubot_opt_problems.edubot import EDUBOT, edubot_model

from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.transcription import accumulated_flow, flow_function, rk_flow
from edubot_opt.sim.tableau import rk_step


def written_out(rhs: ca.Function, nx: int, npar: int, steps: int, keep: bool) -> ca.Function:
    """The flow as it was built before: every step's SX operations called from Python."""
    x0, T, p = ca.SX.sym("x0", nx), ca.SX.sym("T"), ca.SX.sym("p", npar)
    h = T / steps
    x, kept = x0, [x0]
    for _ in range(steps):
        x = rk_step(rhs, x, p, h, "dop853")
        kept.append(x)
    return ca.Function("rk_flow", [x0, T, p], [ca.horzcat(*kept) if keep else x],
                       ["x0", "T", "p"], ["xf"])


def mode_rhs(system, mode: str, energy: str | None) -> ca.Function:
    lam = ca.SX.sym("lam")
    f = system.modes[mode].rhs
    if energy is not None:
        f = f + lam * ca.gradient(system.modes[mode].outputs[energy], system.x)
    return ca.Function("rhs", [system.x, ca.vertcat(system.p, lam)], [f])


@pytest.mark.parametrize(("variant", "energy"), [("damped", None), ("conservative", "E")])
def test_replayed_flows_serialise_exactly_as_the_written_out_ones(variant, energy):
    """Same serialisation: the same operations on the same operands in the same order,
    so every value and derivative IPOPT sees is bit for bit what it was."""
    system = edubot_model(variant)
    nx, npar = system.nx, system.np + 1
    for mode in sorted(system.modes)[:4]:
        rhs = mode_rhs(system, mode, energy)
        for steps, keep in [(3, False), (12, False), (5, True)]:
            new = rk_flow(rhs, nx, npar, steps, keep)
            assert new.serialize() == written_out(rhs, nx, npar, steps, keep).serialize(), (
                mode, steps, keep)


def test_flow_function_shares_one_step_function_per_mode():
    system = edubot_model.__wrapped__("damped")  # a fresh model: its cache starts empty
    mode = sorted(system.modes)[1]
    F12 = flow_function(system, mode, 12)
    F48 = flow_function(system, mode, 48, keep=True)
    assert [k for k in system.cache if k[0] == "rk_step"] == [("rk_step", mode, None)]
    rhs = mode_rhs(system, mode, None)
    x0 = np.array([0.1, -0.3, 0.02, -0.7])
    pl = np.append(system.param_vector(), 0.0)
    ref = written_out(rhs, system.nx, system.np + 1, 12, False)
    assert np.array_equal(np.asarray(F12(x0, 0.05, pl)), np.asarray(ref(x0, 0.05, pl)))
    assert F48.size_out(0) == (system.nx, 49)
    assert np.array_equal(np.asarray(F48(x0, 0.05, pl))[:, 0], x0)


@pytest.mark.parametrize(("variant", "energy"), [("damped", None), ("conservative", "E")])
def test_accumulated_flows_give_the_kept_states_bit_for_bit(variant, energy):
    system = edubot_model(variant)
    rng = np.random.default_rng(3)
    for mode in sorted(system.modes):
        kept = flow_function(system, mode, 48, energy, keep=True)
        acc = accumulated_flow(system, mode, 48, energy)
        assert acc.size_out(0) == kept.size_out(0) == (system.nx, 49)
        for _ in range(5):
            x0 = np.array([0.1, -0.3, 0.02, -0.7]) + 0.02 * rng.normal(size=4)
            T, pl = 0.1 * rng.random(), np.append(system.param_vector(), 0.01 * rng.normal())
            assert np.array_equal(np.asarray(acc(x0, T, pl)), np.asarray(kept(x0, T, pl))), mode


def test_orbit_samples_equal_those_of_the_unrolled_kept_flows():
    """``ShootingBVP.samples`` (accumulated flows) against the same function built from
    the unrolled ``keep=True`` flows, on the dominant gait: every output equal."""
    system = edubot_model("damped")
    sol = solve_gait(system, EDUBOT.resolve(), q=[-0.32, 0.02, -0.77])
    assert sol.success, sol.message
    bvp = sol.bvp
    out = bvp.samples()(w=sol.w, P=sol.params)
    w, P, L = bvp.unknowns, bvp.params, bvp.layout
    pl = ca.vertcat(P[: system.np], L.lam(w))
    for j, m in enumerate(bvp.schedule.modes):
        F = flow_function(system, m, bvp.options.steps_per_node * 4, bvp.energy, keep=True)
        X = ca.horzcat(*[F(L.X(w, j, k), L.T(w)[j] / L.nodes[j], pl)[:, (0 if k == 0 else 1):]
                         for k in range(L.nodes[j])])
        ref = np.asarray(ca.Function("ref", [w, P], [X])(sol.w, sol.params))
        assert np.array_equal(np.asarray(out[f"X_{j}"]), ref), m
