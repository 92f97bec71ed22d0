"""Floquet multipliers of BVP gaits against finite differences of the simulator.

The reference Jacobians are central differences of the simulator's return map
(adaptive DOP853 at rtol 1e-12): step h = 1e-5 balances the map's noise
(~1e-14 / h = 1e-9; measured 8e-9 at h = 1e-6) against the truncation error
(~h^2 |P'''|: measured 6.5e-9 at h = 1e-5, 6.6e-7 at h = 1e-4 for the damped
gait's eigenvalues). Tolerance 1e-7: 15x the measured error at h = 1e-5.
"""

import math

import numpy as np
import pytest
import scipy.optimize
from edubot_opt_problems.edubot import EDUBOT, default_energy, edubot_model

from edubot_opt.orbit.floquet import ift_jacobian
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

P = EDUBOT.resolve()
HI = SimOptions(rtol=1e-12, atol=1e-14)
Q_DAMPED = [-0.32, 0.02, -0.77]
CONSERVATIVE_WORD = "TD1 TD2 LO1 LO2 TD2"
Q_CONSERVATIVE = [-0.4235, 0.105, -1.366]
H = 1e-5


def central_fd(fun, q, h=H):
    q = np.asarray(q, float)
    cols = []
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = h
        cols.append((fun(q + dq) - fun(q - dq)) / (2 * h))
    return np.column_stack(cols)


def match(values, ref):
    """``ref`` reordered to pair with ``values`` (minimum total distance), so complex
    pairs and equal moduli cannot be mis-sorted."""
    cost = np.abs(np.asarray(values)[:, None] - np.asarray(ref)[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    return np.asarray(ref)[cols[np.argsort(rows)]]


# ======================================================================= damped
@pytest.fixture(scope="module")
def damped():
    sysm = edubot_model("damped")
    sol = solve_gait(sysm, P, q=Q_DAMPED)
    assert sol.success, sol.message
    rm = ReturnMap(sysm, P, options=HI)
    ref = scipy.optimize.root(lambda q: rm(q) - q, Q_DAMPED, method="hybr",
                              options={"xtol": 1e-14})
    assert ref.success, ref.message
    return sysm, sol, rm, ref.x


def test_damped_multipliers_are_eigenvalues_of_the_fd_jacobian(damped):
    sysm, sol, rm, q_ref = damped
    fl = sol.floquet()
    J_fd = central_fd(rm, q_ref)
    ref = np.linalg.eigvals(J_fd)
    assert len(fl.multipliers) == 3
    # measured: 6.5e-9 (FD error; the BVP's discretisation error is ~1e-11)
    np.testing.assert_allclose(fl.multipliers, match(fl.multipliers, ref), rtol=0, atol=1e-7)
    # the Jacobian itself, entrywise (largest entry 4.8; measured error 1.5e-7)
    assert np.max(np.abs(fl.jacobian - J_fd)) <= 1e-6 * np.max(np.abs(J_fd))
    # a stable gait, a complex pair and a real multiplier (sorted by decreasing modulus)
    assert fl.stable and fl.spectral_radius == pytest.approx(np.max(np.abs(ref)), abs=1e-7)
    # sorted by -abs(m): the differences are <= 0 exactly (1e-15: slack only)
    assert np.all(np.diff(np.abs(fl.multipliers)) <= 1e-15)


def test_ift_jacobian_equals_saltation_jacobian(damped):
    sysm, sol, _, _ = damped
    fl = sol.floquet()
    J_ift = ift_jacobian(sol)
    # both differentiate the same discretised orbit; they differ only by using f(x)
    # instead of the time derivative of the RK flow at the events, i.e. by the
    # discretisation error (error estimate ~1e-11): measured 2e-10 on entries up to 4.8
    assert np.max(np.abs(J_ift - fl.jacobian)) <= 1e-9 * max(1.0, np.max(np.abs(J_ift)))


def test_monodromy_spectrum_is_one_plus_the_multipliers(damped):
    sysm, sol, _, _ = damped
    fl = sol.floquet()
    ev = np.linalg.eigvals(fl.monodromy)
    expected = np.append(fl.multipliers, 1.0)
    # simple eigenvalues (|lambda| <= 0.8, far from 1): measured 3.8e-13
    np.testing.assert_allclose(match(expected, ev), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(match(expected, fl.monodromy_eigenvalues), expected, rtol=0,
                               atol=1e-9)
    # the flow direction at z0 (flight: f = (hd, -g, thd, 0), by hand) has eigenvalue 1
    h, hd, th, thd = sol.z0
    f0 = np.array([hd, -P["g"], thd, 0.0])
    np.testing.assert_allclose(fl.monodromy @ f0, f0, rtol=0, atol=1e-9 * np.linalg.norm(f0))
    assert [n for n, _ in fl.trivial] == ["flow direction"]
    assert fl.trivial[0][1] == pytest.approx(1.0, abs=1e-9)


def test_full_stride_multipliers(damped):
    sysm, sol, _, q_ref = damped
    fl = sol.floquet()
    assert fl.mirrored
    # floquet() squares the same multipliers: equal to rounding of the sort only
    np.testing.assert_allclose(match(fl.full_stride, fl.multipliers**2), fl.full_stride,
                               rtol=1e-14, atol=0)
    # independent: the unmirrored two-crossing map (a full stride returns to the same side)
    rm2 = ReturnMap(sysm, P, mirrored=False, options=HI)

    def stride(q):
        r = rm2.evaluate(q, crossings=2)
        assert r.success, r.message
        return r.q

    np.testing.assert_allclose(stride(q_ref), q_ref, rtol=0, atol=1e-10)  # measured 6e-15
    ref = np.linalg.eigvals(central_fd(stride, q_ref))  # measured error 3.7e-9
    np.testing.assert_allclose(fl.full_stride, match(fl.full_stride, ref), rtol=0, atol=1e-7)


# ================================================================= conservative
@pytest.fixture(scope="module")
def conservative():
    sysm = edubot_model("conservative")
    e0 = default_energy(P)
    sol = solve_gait(sysm, P, q=Q_CONSERVATIVE, sequence=CONSERVATIVE_WORD, energy=e0)
    assert sol.success, sol.message
    assert sol.error_estimate <= 1e-9
    return sysm, sol


def test_conservative_gait_is_unstable_and_area_preserving(conservative):
    sysm, sol = conservative
    fl = sol.floquet()
    assert len(fl.multipliers) == 2
    # the paper: the conservative period-one gait is unstable (measured radius 1.337)
    assert fl.spectral_radius > 1 and not fl.stable
    # area preservation on the energy level: l1 l2 = 1 (measured 2e-13)
    assert abs(np.prod(fl.multipliers) - 1) <= 1e-9
    # trivial multipliers: flow direction and energy, both exactly 1 for the exact map;
    # they are Rayleigh quotients of well-conditioned vectors (measured 3e-14, 1.7e-13)
    assert [n for n, _ in fl.trivial] == ["flow direction", "energy"]
    np.testing.assert_allclose([v for _, v in fl.trivial], [1.0, 1.0], rtol=0, atol=1e-8)
    # in the monodromy they form a Jordan block (the period depends on the energy),
    # so its eigenvalues near 1 split by ~sqrt(perturbation) (measured 1.1e-7); their
    # sum and product are well conditioned (measured 1.6e-13, 1.5e-13)
    ev = np.linalg.eigvals(fl.monodromy)
    near = ev[np.abs(ev - 1) < 1e-3]
    assert len(near) == 2 and np.max(np.abs(near - 1)) < 1e-6
    assert abs(np.sum(near) - 2) < 1e-10 and abs(np.prod(near) - 1) < 1e-10
    np.testing.assert_allclose(match(fl.multipliers, ev[np.abs(ev - 1) >= 1e-3]),
                               fl.multipliers, rtol=0, atol=1e-9)


def test_conservative_multipliers_are_eigenvalues_of_the_fd_jacobian(conservative):
    sysm, sol = conservative
    fl = sol.floquet()
    rm = ReturnMap(sysm, P, options=HI)
    # the BVP's gait is a fixed point of the simulator's map (unstable, so no root
    # finder from afar is needed: the BVP point is checked directly; measured 1.4e-11)
    np.testing.assert_allclose(rm(sol.q0), sol.q0, rtol=0, atol=1e-9)
    J_fd = central_fd(rm, sol.q0)
    ref = np.linalg.eigvals(J_fd)
    # the 3x3 map keeps the energy multiplier 1; the other two are the BVP's
    # (measured: eigenvalues 3.2e-9, Jacobian entries 5.4e-8, IFT vs saltation 2.3e-12)
    expected = np.append(fl.multipliers, 1.0)
    np.testing.assert_allclose(match(expected, ref), expected, rtol=0, atol=1e-7)
    assert np.max(np.abs(fl.jacobian - J_fd)) <= 1e-6 * np.max(np.abs(J_fd))
    assert np.max(np.abs(ift_jacobian(sol) - fl.jacobian)) <= 1e-9 * np.max(np.abs(J_fd))
    # and the energy E(q) = M hd^2/2 + J thd^2/2 + M g (l0 + w sin|th|) is invariant:
    # its gradient (by hand) is a left eigenvector of the Jacobian with eigenvalue 1
    hd, th, thd = sol.q0
    gE = np.array([P["M"] * hd, P["M"] * P["g"] * P["w"] * math.cos(th) * np.sign(th),
                   P["J"] * thd])
    # (measured 1.8e-13 relative)
    np.testing.assert_allclose(gE @ fl.jacobian, gE, rtol=0, atol=1e-9 * np.linalg.norm(gE))


# ====================================================== one saltation product, one IFT
def test_saltation_product_is_the_same_code_for_numbers_and_symbols(damped):
    import casadi as ca

    from edubot_opt.orbit.floquet import (
        return_map_sensitivities,
        saltation_matrix,
        saltation_product,
    )

    _, sol, _, _ = damped
    bvp, p = sol.bvp, sol.params
    fl = sol.floquet()
    flows = bvp.flows
    x0, T = ca.SX.sym("x0", sol.system.nx), ca.SX.sym("T")
    pl = ca.SX.sym("pl", sol.system.np + 1)
    phi = {m: ca.Function("phi", [x0, T, pl], [ca.jacobian(F(x0, T, pl), x0)])
           for m, F in flows.items()}
    pl0 = np.append(p, 0.0)
    num = saltation_product(bvp, sol.w, p, lambda m, x, dt: phi[m](x, dt, pl0))
    w, P = bvp.unknowns, bvp.params
    sym = saltation_product(bvp, w, P, lambda m, x, dt: phi[m](x, dt, ca.vertcat(P, 0)))
    J = np.asarray(ca.Function("J", [w, P], [sym.jacobian])(sol.w, p))
    # same operations in the same order: equal to rounding
    np.testing.assert_allclose(J, np.asarray(num.jacobian), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(num.jacobian), fl.jacobian, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(num.monodromy), fl.monodromy, rtol=0, atol=1e-12)
    # the symbolic saltation matrix of the first event is the numeric formula
    tr = bvp.schedule.transitions[0]
    z0 = bvp.unpack(sol.w)["z0"]
    Rx, dg, xp = sol.system.function("event_jacobians", tr.source, tr.name)(z0, p)
    fm = sol.system.vector_field(tr.source)(z0, p)
    fp = sol.system.vector_field(tr.target)(xp, p)
    Xi = saltation_matrix(Rx, fm, fp, dg)
    assert Xi.shape == (sol.system.nx, sol.system.nx)
    # the IFT Jacobian is A of the shared open-BVP sensitivities
    A, B = return_map_sensitivities(sol, [sol.system.parameter_names.index("k1")])
    np.testing.assert_array_equal(A, ift_jacobian(sol))
    assert B.shape == (len(sol.q0), 1)


def test_floquet_and_confirmation_json_and_display(damped):
    from edubot_opt.io.report import ConfirmationStatus, confirm_by_simulation

    _, sol, _, _ = damped
    d = sol.floquet().to_dict()
    for key in ("multipliers", "full_stride_multipliers"):
        assert all(set(m) == {"re", "im", "abs"} for m in d[key])
    assert all(set(m) == {"name", "re", "im", "abs"} for m in d["trivial_multipliers"])
    c = confirm_by_simulation(sol)
    assert c.success and c.agree and c.status is ConfirmationStatus.CONFIRMED, c.message
    bad = confirm_by_simulation(sol, multiplier=0.5)
    assert not bad.success and bad.status is ConfirmationStatus.DISAGREES
    assert c.to_dict()["status"] == "confirmed" and set(c.to_dict()["multiplier"]) == {
        "re", "im", "abs"}
    md = c._repr_markdown_()
    assert "## Confirmation by simulation" in md and "**confirmed**" in md
    assert md.split("## Confirmation by simulation")[1].strip() in sol.report(confirm=c)
