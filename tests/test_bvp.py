"""Periodic gaits from the shooting BVP against independent references.

References: the simulator's mirrored return map (adaptive DOP853, its fixed
point found by ``scipy.optimize.root``), closed forms (rimless wheel, the
Appendix A spiral) and, for the small-angle model, a return map built in this
file from matrix exponentials of the corrected eq. 14-16 typed by hand.
"""

import dataclasses
import json
import math

import casadi as ca
import numpy as np
import pytest
import scipy.optimize
from edubot_opt_problems.edubot import EDUBOT, default_energy, edubot_model
from edubot_opt_problems.rimless_wheel import (
    RIMLESS_WHEEL,
    fixed_point_post,
    fixed_point_pre,
    rimless_multiplier,
    rimless_wheel_model,
)
from edubot_opt_problems.spiral import spiral_model, spiral_multiplier
from scipy.integrate import quad, solve_ivp
from scipy.linalg import expm

from edubot_opt.core.errors import EdubotOptError, ModelError, OptionError
from edubot_opt.model.hybrid import HybridSystem, Parameter, StateVar
from edubot_opt.orbit.floquet import ift_jacobian
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.solve import GaitSolver, SolveOptions
from edubot_opt.orbit.transcription import TranscriptionOptions
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions, simulate

P = EDUBOT.resolve()
HI = SimOptions(rtol=1e-12, atol=1e-14)
Q_DAMPED = [-0.32, 0.02, -0.77]
DOMINANT = ("TD1", "TD2", "MC2", "MC1", "LO1", "LO2", "TD2")
CONSERVATIVE_WORD = "TD1 TD2 LO1 LO2 TD2"
Q_CONSERVATIVE = [-0.4235, 0.105, -1.366]
PERIODIC = TranscriptionOptions(closing="periodic")


def mirror(z):
    """``S = diag(1, 1, -1, -1)`` of eq. 23."""
    return np.array([z[0], z[1], -z[2], -z[3]])


# ======================================================================= damped
@pytest.fixture(scope="module")
def damped():
    sysm = edubot_model("damped")
    return sysm, solve_gait(sysm, P, q=Q_DAMPED)


def test_damped_gait_is_the_fixed_point_of_the_simulated_return_map(damped):
    sysm, sol = damped
    assert sol.success, sol.message
    assert sol.admissible and sol.admissibility.admissible
    assert sol.sequence == DOMINANT
    # the solver's own accuracy claims: IPOPT's tolerance is 1e-12 (measured 2.2e-14);
    # the adaptive re-simulation at rtol 1e-13 agrees with the BVP end (measured 6e-12)
    assert sol.residual <= 1e-12
    assert sol.error_estimate <= 1e-9
    # independent reference: root of q -> S P(q) - q with the adaptive simulator
    rm = ReturnMap(sysm, P, options=HI)
    ref = scipy.optimize.root(lambda q: rm(q) - q, Q_DAMPED, method="hybr",
                              options={"xtol": 1e-14})
    assert ref.success, ref.message
    # hybr stops on its step, not its residual: the map at rtol 1e-12 is defined to ~1e-12,
    # so 10x that bounds the residual it can reach (measured 3.9e-15; was < 1e-13)
    assert np.max(np.abs(ref.fun)) < 1e-11
    # the simulator is accurate to ~1e-12 at rtol 1e-12 and the BVP to its error
    # estimate; the stable map (|lambda| < 0.8) does not amplify them: measured 5.6e-12
    np.testing.assert_allclose(sol.q0, ref.x, rtol=0, atol=1e-8)
    # z0 is on the touchdown section l0 = h - w sin|th| with th > 0 (dominant: soft leg first)
    # through the last guard and the closing S x_end = z0, rows held to 1e-12: the gap is
    # <= 1e-12 (guard) + 1e-12 (h) + w 1e-12 (th) (measured 0)
    h, hd, th, thd = sol.z0
    assert th > 0 and P["l0"] - (h - P["w"] * math.sin(th)) == pytest.approx(
        0, abs=(2 + P["w"]) * 1e-12)
    # period and event times agree with the simulated half-stride from the reference point
    r = rm.evaluate(ref.x)
    assert r.events == list(DOMINANT)
    t_sim = np.array([e.time for e in r.simulation.events[1:]])
    np.testing.assert_allclose(sol.event_times, t_sim, rtol=0, atol=1e-9)
    assert sol.period == pytest.approx(r.time, abs=1e-9)


# ================================================================= conservative
@pytest.fixture(scope="module")
def conservative():
    sysm = edubot_model("conservative")
    e0 = default_energy(P)
    sol = solve_gait(sysm, P, q=Q_CONSERVATIVE, sequence=CONSERVATIVE_WORD, energy=e0)
    return sysm, e0, sol


def test_conservative_gait_exists_at_the_default_energy(conservative):
    sysm, e0, sol = conservative
    assert sol.success, sol.message
    assert sol.sequence == tuple(CONSERVATIVE_WORD.split())
    # the default discretisation suffices (step control picks (1, 4, 2, 1) intervals):
    # residual 2.8e-14, error estimate 2.3e-13 measured
    assert sol.residual <= 1e-12
    assert sol.error_estimate <= 1e-9
    # the gait reported in the brief, to its 8 printed digits (found value differs <= 3e-8)
    np.testing.assert_allclose(sol.q0, [-0.42350133, 0.10516732, -1.36589942], atol=5e-8)
    # unfolding parameter vanishes on a periodic orbit of the conservative flow (1.5e-16); it
    # absorbs the RK energy drift (step control: <= 1e-12) over int |grad E|^2 dt >> 1
    assert abs(sol.unfolding) < 1e-12
    # the energy at touchdown, by hand (flight: no spring energy), is the target E0
    h, hd, th, thd = sol.z0
    e_hand = P["M"] * hd**2 / 2 + P["J"] * thd**2 / 2 + P["M"] * P["g"] * h
    # E(z0) = E0 is a BVP row held to 1e-12 (3e-13 relative); measured 4e-16 J of 3.81 J
    assert e_hand == pytest.approx(e0, rel=1e-12)
    assert e0 == pytest.approx(P["M"] * P["g"] * P["l0"] + P["M"] * 0.59**2 / 2, rel=1e-15)


def _energy_by_hand(sim):
    """Energy along a conservative EduBot trajectory from the states and mode names."""
    w, l0 = P["w"], P["l0"]
    out = np.empty(len(sim.t))
    for i, (z, mi) in enumerate(zip(sim.x, sim.mode_index, strict=True)):
        assignment, phases = sim.modes[mi].split(":")
        h, hd, th, thd = z
        e = P["M"] * hd**2 / 2 + P["J"] * thd**2 / 2 + P["M"] * P["g"] * h
        for leg, (phase, off) in enumerate(zip(phases.split("/"), (-w, w), strict=True), 1):
            if phase != "air":
                # assignment A: leg 1 carries k1; B: the tripods have swapped
                k = P["k1"] if (leg == 1) == (assignment == "A") else P["k2"]
                e += k * (l0 - (h + off * math.sin(th))) ** 2 / 2
        out[i] = e
    return out


def test_conservative_gait_simulates_back_onto_itself_at_constant_energy(conservative):
    sysm, e0, sol = conservative
    sim = sol.simulate()
    assert sim.ok, sim.message
    assert [e.name for e in sim.events] == CONSERVATIVE_WORD.split()
    # the simulator (rtol 1e-12) agrees with the BVP to its error estimate; one
    # half-stride of the unstable gait (|lambda| = 1.34) amplifies it little: measured 1.4e-11
    np.testing.assert_allclose(mirror(sim.section_states[-1]), sol.z0, rtol=0, atol=1e-9)
    # energy by hand along the whole half-stride: drift measured 3.7e-13 J of 3.81 J
    assert np.max(np.abs(_energy_by_hand(sim) - e0)) < 1e-9
    # the model's own energy output agrees with the hand formula to rounding
    np.testing.assert_allclose(sim.outputs["E"], _energy_by_hand(sim), rtol=1e-13)


# ================================================================ rimless wheel
RIMLESS_CASES = [RIMLESS_WHEEL.resolve(), {"g": 9.81, "l": 0.5, "alpha": 0.3, "gamma": 0.2}]


@pytest.mark.parametrize("p", RIMLESS_CASES, ids=["preset", "steep"])
def test_rimless_wheel_bvp_fixed_point_is_closed_form(p):
    sysm = rimless_wheel_model()
    sol = solve_gait(sysm, p, q=[1.05 * fixed_point_pre(p)], sequence=["collision", "collision"],
                     transcription=PERIODIC)
    assert sol.success, sol.message
    assert sol.residual <= 1e-12 and sol.error_estimate <= 1e-9
    # closed form omega* / cos(2 alpha) (pre-collision rate); measured error 2e-13
    assert sol.q0[0] == pytest.approx(fixed_point_pre(p), abs=1e-9)
    # on the guard through the closing x_end = z0 and the guard at x_end, each held to 1e-12
    assert sol.z0[0] == pytest.approx(p["gamma"] + p["alpha"], abs=2e-12)
    # stance time from energy conservation: dt = dth / thd(th), thd^2/2 + (g/l) cos th const.
    gl, a, gam = p["g"] / p["l"], p["alpha"], p["gamma"]
    w_post = fixed_point_post(p)
    t_ref, err = quad(lambda th: 1 / math.sqrt(w_post**2 + 2 * gl * (math.cos(gam - a)
                                                                   - math.cos(th))),
                      gam - a, gam + a, epsabs=1e-13, epsrel=1e-13)
    assert err < 1e-12
    assert sol.period == pytest.approx(t_ref, abs=1e-9)
    # multiplier cos^2(2 alpha) (the collision scales thd by cos 2 alpha and a stance
    # preserves thd^2 - thd0^2); measured error 1.1e-12 (preset), 1e-15 (steep)
    fl = sol.floquet()
    lam = rimless_multiplier(p)
    assert len(fl.multipliers) == 1 and fl.multipliers[0].imag == 0
    assert fl.multipliers[0].real == pytest.approx(lam, abs=1e-9)
    assert ift_jacobian(sol)[0, 0] == pytest.approx(lam, abs=1e-9)
    # the 2x2 monodromy adds only the flow direction
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(fl.monodromy).real), sorted([lam, 1.0]),
                               rtol=0, atol=1e-9)


# ======================================================================= spiral
def kicked_spiral() -> HybridSystem:
    """The Appendix A spiral's vector field with a kick ``x2 -> x2 + d`` at the section.

    With ``lambda = exp(2 pi sigma / omega)`` the return map on the pre-kick chart
    ``rho = x2`` is ``rho -> lambda (rho + d)``: one fixed point
    ``rho* = lambda d / (1 - lambda)`` for any ``sigma != 0`` and multiplier
    ``lambda`` (the kick is a translation). The vector field is taken from
    ``spiral_model()`` itself, so this tests the spiral's flow through the BVP.
    """
    base = spiral_model()
    sysm = HybridSystem(
        "kicked-spiral", [StateVar("x1"), StateVar("x2")],
        [*base.parameters, Parameter("d", 0.2)],
    )
    rhs = ca.substitute(base.modes["spiral"].rhs, ca.vertcat(base.x, base.p),
                        ca.vertcat(sysm.x, sysm.p[:2]))
    x1, x2, d = sysm.sym("x1"), sysm.sym("x2"), sysm.sym("d")
    sysm.add_mode("spiral", rhs)
    sysm.add_transition("kick", "spiral", "spiral", x1, +1, reset=ca.vertcat(x1, x2 + d))
    sysm.set_section([("spiral", "kick")], pre_mode="spiral", chart=ca.vertcat(x2),
                     chart_names=("rho",), lift=lambda q: ca.vertcat(0, q[0]))
    return sysm


# lambda < 1 (stable, kick outwards) and lambda > 1 (unstable, kick inwards); the
# half-periods stay below the 5 s horizon of the sequence discovery
KICKED = [(-0.1, 2.5, 0.2), (0.05, 3.0, -0.1)]


@pytest.mark.parametrize(("sigma", "omega", "d"), KICKED, ids=["stable", "unstable"])
def test_kicked_spiral_bvp_fixed_point_is_closed_form(sigma, omega, d):
    lam = spiral_multiplier(sigma, omega)
    rho = lam * d / (1 - lam)
    sol = solve_gait(kicked_spiral(), {"sigma": sigma, "omega": omega, "d": d}, q=[1.1 * rho],
                     sequence=["kick", "kick"], transcription=PERIODIC)
    assert sol.success, sol.message
    # closed forms; measured errors <= 2.6e-13 (fixed point), 6.1e-14 (period)
    assert sol.q0[0] == pytest.approx(rho, abs=1e-9)
    assert sol.period == pytest.approx(2 * math.pi / omega, abs=1e-9)
    # on the guard x1 = 0 through the closing and the last guard, each held to 1e-12
    assert sol.z0[0] == pytest.approx(0, abs=2e-12)
    # multiplier exp(2 pi sigma / omega) of eq. 35, by saltation and by the IFT
    fl = sol.floquet()
    assert len(fl.multipliers) == 1
    assert fl.multipliers[0] == pytest.approx(lam, abs=1e-9)
    assert ift_jacobian(sol)[0, 0] == pytest.approx(lam, abs=1e-9)
    assert fl.stable is (sigma < 0)
    # the kick makes the vector field jump (f+ != f-): the monodromy has {1, lambda}
    # only with the saltation matrix (without it, the rotation by 2 pi gives {lambda, lambda})
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(fl.monodromy).real), sorted([lam, 1.0]),
                               rtol=0, atol=1e-9)


def test_spiral_at_sigma_zero_with_rho_fixed_by_unfolding():
    """At sigma = 0 every rho is periodic: the plain BVP is singular.

    ``rho`` is then a conserved output, so the gait is posed at fixed ``rho``
    with the unfolding ``f + lam grad rho`` (as the conservative EduBot at fixed E).
    """
    omega = 2.5
    sol = solve_gait(spiral_model(), {"sigma": 0.0, "omega": omega}, q=[0.7],
                     sequence=["theta0", "theta0"], energy=0.7, energy_output="rho",
                     transcription=PERIODIC)
    assert sol.success, sol.message
    # x1 = 0 through the closing and the last guard, rho = 0.7 through the energy row, each
    # held to 1e-12
    np.testing.assert_allclose(sol.z0, [0.0, 0.7], rtol=0, atol=2e-12)
    assert sol.period == pytest.approx(2 * math.pi / omega, abs=1e-9)
    # lam absorbs the RK drift of rho (step control: <= 1e-12) over int |grad rho|^2 dt = T
    assert abs(sol.unfolding) < 1e-12
    # one revolution of the rotation is the identity: the section map has the
    # multiplier exp(2 pi 0 / omega) = 1 and the monodromy is I (eigenvalues {1, 1})
    fl = sol.floquet()
    assert spiral_multiplier(0.0, omega) == 1.0
    np.testing.assert_allclose(fl.jacobian, [[1.0]], rtol=0, atol=1e-9)
    np.testing.assert_allclose(fl.monodromy, np.eye(2), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.eigvals(fl.monodromy), [1.0, 1.0], rtol=0, atol=1e-9)
    # both are trivial (flow direction, and rho, the conserved "energy"): none is left
    assert len(fl.multipliers) == 0
    assert [n for n, _ in fl.trivial] == ["flow direction", "energy"]
    np.testing.assert_allclose([v for _, v in fl.trivial], [1.0, 1.0], rtol=0, atol=1e-9)


# ============================================================ small-angle model
def regime(kappa, damping):
    """``zdot = A z + b`` of one small-angle regime, typed from corrected eq. 14.

    ``kappa = (K1, K2)``, ``damping = (C1, C2)``: stiffness and damping on legs 1
    and 2 (0 for a leg in the air). With C = 0 and both legs down this is exactly
    the corrected eq. 14 of docs/model.md; dropping a leg gives eq. 15 / 16. Dampers add
    ``F1 + F2 += -(C1 + C2) hd + w (C1 - C2) thd`` and
    ``F2 - F1 += (C1 - C2) hd - w (C1 + C2) thd``.
    """
    M, J, w, l0, g = P["M"], P["J"], P["w"], P["l0"], P["g"]
    K1, K2 = kappa
    C1, C2 = damping
    A = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-(K1 + K2) / M, -(C1 + C2) / M, w * (K1 - K2) / M, w * (C1 - C2) / M],
        [0.0, 0.0, 0.0, 1.0],
        [w * (K1 - K2) / J, w * (C1 - C2) / J, -(w**2) * (K1 + K2) / J, -(w**2) * (C1 + C2) / J],
    ])
    b = np.array([0.0, (l0 * (K1 + K2) - g * M) / M, 0.0, -w * l0 * (K1 - K2) / J])
    aug = np.zeros((5, 5))
    aug[:4, :4], aug[:4, 4] = A, b
    return aug


def small_angle_guards(z):
    """``x1, x2, xd1, xd2`` with ``sin th -> th``, ``cos th -> 1``."""
    h, hd, th, thd = z
    w, l0 = P["w"], P["l0"]
    return np.array([l0 - h + w * th, l0 - h - w * th, -hd + w * thd, -hd - w * thd])


GRID = 1e-4  # s; the shortest segment of the gait lasts 8e-3 s, guards change on ~0.03 s


def small_angle_half_stride(z0):
    """Event-driven half-stride of the damped small-angle model by matrix exponentials.

    Starts with touchdown of leg 1 at ``z0`` (assignment A: leg i carries k_i, B_i)
    and ends at the next touchdown in flight. Each leg goes air -TD-> comp -MC-> ext
    -LO-> air (TD: x_i up through 0; MC: xd_i down through 0; LO: x_i down through 0);
    in ``ext`` the stiffness is gamma k_i. In a regime, every active guard is sampled
    on the exact flow on a grid, and the first sign change in its direction is
    refined with brentq on ``g(expm(A t) z)``.

    Returns ``(events, times, z_pre)``: event names after the first, event times
    and the pre-event state of the final touchdown.
    """
    k, B, gam = (P["k1"], P["k2"]), (P["B1"], P["B2"]), P["gamma"]
    phase = ["comp", "air"]  # TD1 fires at z0 (identity reset)
    y = np.append(np.asarray(z0, float), 1.0)
    t, events, times = 0.0, [], []
    flight_seen = False
    while True:
        kappa = tuple(0.0 if ph == "air" else (gam if ph == "ext" else 1.0) * k[i]
                      for i, ph in enumerate(phase))
        damping = tuple(0.0 if ph == "air" else B[i] for i, ph in enumerate(phase))
        aug = regime(kappa, damping)
        # active guards: (name, index into small_angle_guards, direction)
        active = []
        for i, ph in enumerate(phase):
            if ph == "air":
                active.append((f"TD{i + 1}", i, +1))
            elif ph == "comp":
                active.append((f"MC{i + 1}", 2 + i, -1))
            else:
                active.append((f"LO{i + 1}", i, -1))
        step = expm(aug * GRID)
        ys, found = y.copy(), None
        for n in range(1, 20000):
            y_next = step @ ys
            g0, g1 = small_angle_guards(ys[:4]), small_angle_guards(y_next[:4])
            hits = []
            for name, gi, d in active:
                if d * g0[gi] <= 0 < d * g1[gi]:

                    def gfun(s, gi=gi, y=y, aug=aug):
                        return small_angle_guards((expm(aug * s) @ y)[:4])[gi]

                    s = scipy.optimize.brentq(gfun, (n - 1) * GRID, n * GRID, xtol=1e-16,
                                              rtol=4 * np.finfo(float).eps, maxiter=200)
                    hits.append((s, name))
            if hits:
                found = min(hits)
                break
            ys = y_next
        assert found is not None, "no event within 2 s"
        s, name = found
        y = expm(aug * s) @ y
        t += s
        events.append(name)
        times.append(t)
        leg = int(name[2]) - 1
        if name.startswith("TD"):
            if flight_seen:
                return events, np.array(times), y[:4]
            phase[leg] = "comp"
        elif name.startswith("MC"):
            phase[leg] = "ext"
        else:
            phase[leg] = "air"
            flight_seen = phase == ["air", "air"]


def small_angle_map(q):
    """Mirrored half-stride map on the chart ``(hd, th, thd)`` (lift ``h = l0 + w |th|``)."""
    hd, th, thd = q
    z0 = np.array([P["l0"] + P["w"] * abs(th), hd, th, thd])
    return mirror(small_angle_half_stride(z0)[2])[1:]


@pytest.fixture(scope="module")
def small_angle():
    sysm = edubot_model("damped", small_angle=True)
    return sysm, solve_gait(sysm, P, q=Q_DAMPED)


def test_small_angle_gait_against_matrix_exponentials(small_angle):
    sysm, sol = small_angle
    assert sol.success, sol.message
    assert sol.sequence == DOMINANT
    events, times, z_end = small_angle_half_stride(sol.z0)
    # the exact linear flows follow the same events at the same times ...
    assert tuple(events) == DOMINANT[1:]
    # (expm and brentq are exact to ~1e-14; the BVP to its error estimate, 7.6e-12
    # measured: the durations agree to 1.2e-13, the state to 7e-12)
    np.testing.assert_allclose(sol.durations, np.diff(times, prepend=0.0), rtol=0, atol=1e-9)
    # ... and return, mirrored, onto the BVP's section state
    np.testing.assert_allclose(mirror(z_end), sol.z0, rtol=0, atol=1e-9)


def test_small_angle_multipliers_against_matrix_exponentials(small_angle):
    sysm, sol = small_angle
    # central differences of the expm map: noise ~1e-14 / h = 1e-9, truncation
    # ~h^2 |P'''| ~ 6e-9 at h = 1e-5 (measured 6.6e-7 at h = 1e-4, 6.2e-9 at 1e-5,
    # 1.3e-9 at 3e-6, 8.6e-8 at 1e-7); the BVP's own error (~1e-11) is negligible
    h = 1e-5
    q = sol.q0
    cols = []
    for i in range(3):
        dq = np.zeros(3)
        dq[i] = h
        cols.append((small_angle_map(q + dq) - small_angle_map(q - dq)) / (2 * h))
    ref = np.linalg.eigvals(np.column_stack(cols))
    mult = sol.floquet().multipliers
    np.testing.assert_allclose(match(mult, ref), mult, rtol=0, atol=1e-7)


def match(values, ref):
    """``ref`` reordered to pair with ``values`` (minimum total distance)."""
    cost = np.abs(np.asarray(values)[:, None] - np.asarray(ref)[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    return np.asarray(ref)[cols[np.argsort(rows)]]


# ===================================================================== failures
WRONG_WORD = "TD1 TD2 MC1 MC2 LO1 LO2 TD2"
# from here IPOPT converges to a solution of the wrong BVP whose touchdowns are genuine;
# (from Q_DAMPED it converges to one whose "TD1" at z0 crosses the guard downwards)
Q_WRONG = [-0.5, 0.0, -0.3]


@pytest.fixture(scope="module")
def wrong():
    """Max compression of leg 1 scheduled before that of leg 2 (the dominant gait has
    MC2 first)."""
    sysm = edubot_model("damped")
    return sysm, solve_gait(sysm, P, q=Q_WRONG, sequence=WRONG_WORD)


@pytest.fixture(scope="module")
def stopped():
    return {n: solve_gait(edubot_model("damped"), P, q=Q_DAMPED,
                          options=SolveOptions(max_iter=n)) for n in (0, 1)}


def test_wrong_sequence_converges_but_is_inadmissible(wrong):
    """IPOPT solves the BVP, but leg 2 reaches maximum compression inside segment 1."""
    sysm, sol = wrong
    assert sol.ipopt_status == "Solve_Succeeded"
    assert sol.residual <= 1e-12  # a genuine solution of the (wrong) BVP
    assert not sol.success and not sol.admissible
    assert "inadmissible" in sol.message
    assert "segment 1" in sol.message and "MC2" in sol.message
    assert sol.admissibility.segment == 1
    # independent check of the diagnosis: the free simulation from the BVP's section
    # state lands on both legs as scheduled, then leg 2 reaches maximum compression
    # before the end of the BVP's segment 1 (where the BVP put MC1)
    sim = simulate(sysm, sol.z0, sysm.require_section().pre_mode, P, section_crossings=1,
                   options=HI)
    names = [e.name for e in sim.events]
    assert names[:3] == ["TD1", "TD2", "MC2"]
    t = {e.name: e.time for e in sim.events[:4]}
    # segment 0 (TD1 -> TD2) is physical: the simulated TD2 is the BVP's first event
    # (measured: TD2 agrees to 3e-15; MC2 at 0.0722 s, the BVP's segment 1 ends at 0.1049 s)
    assert t["TD2"] == pytest.approx(sol.event_times[0], abs=1e-9)
    assert t["MC2"] < sol.event_times[1] - 1e-3
    # by hand: the post-TD2 regime (both legs compressing, k1 on leg 1) has
    # xd2 = -hd - w cos(th) thd changing sign inside the BVP's segment 1
    M, J, w, l0, g = (P[n] for n in ("M", "J", "w", "l0", "g"))

    def both_legs(t, z):
        h, hd, th, thd = z
        s, c = math.sin(th), math.cos(th)
        F1 = P["k1"] * (l0 - h + w * s) + P["B1"] * (-hd + w * c * thd)
        F2 = P["k2"] * (l0 - h - w * s) + P["B2"] * (-hd - w * c * thd)
        return [hd, -g + (F1 + F2) / M, thd, w * c * (F2 - F1) / J]

    z_td2 = sim.events[1].state_after
    seg = solve_ivp(both_legs, (0, sol.durations[1]), z_td2, rtol=1e-12, atol=1e-14)
    h, hd, th, thd = seg.y
    xd2 = -hd - w * np.cos(th) * thd
    assert xd2[0] > 0 and xd2[-1] < -1e-3


def test_ipopt_stopped_early_is_a_failure(stopped):
    for n, sol in stopped.items():
        assert sol.ipopt_status == "Maximum_Iterations_Exceeded"
        assert not sol.success and not sol.admissible
        assert "IPOPT" in sol.message and "did not converge" in sol.message
        assert sol.iterations == n
        # the unconverged vector is far from periodic, and the residual says so
        assert sol.residual > 1e-6


def test_failed_solutions_are_never_admissible(wrong, stopped):
    for sol in (wrong[1], *stopped.values()):
        assert sol.success is False
        assert sol.admissible is False and sol.admissibility.admissible is False


# ===================================================================== bad input
@pytest.mark.parametrize(
    ("word", "needles"),
    [
        # leg 2 is in the air after TD1: it cannot lift off; the message names the
        # event, its position, the word, the mode and what would have been possible
        ("TD1 LO2 TD2", ["event 1 (LO2)", "TD1 LO2 TD2", "impossible", "A:comp/air", "MC1",
                         "TD2"]),
        ("TD1 TD3 LO1 LO2 TD2", ["event 1 (TD3)", "impossible"]),  # no such leg
        ("TD1 TD2 MC2", ["end with a section event", "MC2"]),
        ("TD1", ["at least two events"]),
    ],
)
def test_impossible_sequence_raises_model_error(word, needles):
    sysm = edubot_model("damped")
    assert issubclass(ModelError, ValueError)
    for build in (lambda: solve_gait(sysm, P, q=Q_DAMPED, sequence=word),
                  lambda: GaitSolver(sysm, word)):
        with pytest.raises(ModelError) as info:
            build()
        for needle in needles:
            assert needle in str(info.value)


@pytest.mark.parametrize(
    ("cls", "field", "value"),
    [
        (SolveOptions, "max_iter", -1),
        (SolveOptions, "max_iter", 2.5),
        (SolveOptions, "tol", 0.0),
        (SolveOptions, "tol", float("nan")),
        (SolveOptions, "verify_rtol", 1.0),
        (SolveOptions, "hessian", "newton"),
        (TranscriptionOptions, "nodes_per_segment", 0),
        (TranscriptionOptions, "steps_per_node", 1.5),
        (TranscriptionOptions, "closing", "mirror"),
    ],
)
def test_invalid_options_raise_option_error(cls, field, value):
    with pytest.raises(OptionError, match=rf"{cls.__name__}\.{field} = ") as info:
        cls(**{field: value})
    assert isinstance(info.value, EdubotOptError) and isinstance(info.value, ValueError)
    assert "must be" in str(info.value)


def test_symmetry_closing_needs_a_symmetry():
    with pytest.raises(ModelError, match="symmetry"):
        GaitSolver(rimless_wheel_model(), ["collision", "collision"],
                   TranscriptionOptions(closing="symmetry"))


# ============================================================ statuses and interfaces
def test_statuses_name_the_failure(damped, wrong, stopped):
    from edubot_opt.orbit.solve import AdmissibilityStatus, GaitStatus, ipopt_converged

    sol = damped[1]
    assert sol.status is GaitStatus.SUCCESS and sol.admissibility.status is \
        AdmissibilityStatus.ADMISSIBLE and sol.admissibility.kind == ""
    bad = wrong[1]
    assert bad.status is GaitStatus.INADMISSIBLE and ipopt_converged(bad.ipopt_status)
    # leg 2 reaches maximum compression inside segment 1: an unscheduled guard fires
    assert bad.admissibility.status is AdmissibilityStatus.GUARD
    assert bad.admissibility.kind == "guard" and not bad.admissibility.success
    for s in stopped.values():
        assert s.status is GaitStatus.IPOPT_FAILED and not ipopt_converged(s.ipopt_status)
        assert s.admissibility.status is AdmissibilityStatus.NOT_CHECKED
    assert json.loads(sol.to_json())["status"] == "success"
    assert json.loads(bad.to_json())["status"] == "inadmissible"
    # a copy declared failed by its user gets the generic failure status
    failed = dataclasses.replace(sol, success=False, message="rejected (test)")
    assert failed.status is GaitStatus.FAILED and not failed.success
    with pytest.raises(ModelError, match="success=True"):
        dataclasses.replace(bad, success=True)


def test_unverified_solve_is_a_gait_with_its_own_status(damped):
    from edubot_opt.orbit.solve import AdmissibilityStatus, GaitStatus

    sol = damped[1]
    again = sol.solver.solve(sol.params, sol.w, verify=False)
    assert again.success and again.status is GaitStatus.NOT_VERIFIED
    assert again.admissibility.status is AdmissibilityStatus.NOT_CHECKED


def test_bvp_public_symbols_samples_and_caches(damped):
    sysm, sol = damped
    bvp, solver = sol.bvp, sol.solver
    assert bvp.unknowns.shape == (bvp.layout.size, 1) and bvp.params.shape == (sysm.np, 1)
    assert set(bvp.flows) == set(bvp.schedule.modes)
    # the residual of the symbols at the solution is the solution's residual
    f = ca.Function("r", [bvp.unknowns, bvp.params], [bvp.g])
    assert float(np.max(np.abs(np.asarray(f(sol.w, sol.params))))) == pytest.approx(
        sol.residual, abs=1e-15)
    # named samples: per segment, the end state is the BVP's end state to the
    # discretisation error, the guards of the scheduled event end on zero
    segs = bvp.sample(sol.w, sol.params)
    out = bvp.samples()(w=sol.w, P=sol.params)
    ends = np.asarray(bvp.ends(sol.w, sol.params))
    assert [s.mode for s in segs] == list(bvp.schedule.modes)
    for j, s in enumerate(segs):
        np.testing.assert_array_equal(s.X, np.asarray(out[f"X_{j}"]))
        assert np.max(np.abs(s.X[:, -1] - ends[:, j])) < 1e-9
        k = [t.name for t in sysm.transitions_from(s.mode)].index(sol.sequence[j + 1])
        assert abs(s.G[k, -1]) < 1e-9
        assert s.Y.shape == (len(sysm.output_names), s.X.shape[1])
    assert bvp.samples() is bvp.samples() and ("samples", 4) in bvp.cache
    # the options are a copy: changing it leaves the solver's alone
    opts = solver.ipopt_options
    opts["ipopt"]["max_iter"] = 1
    assert solver.ipopt_options["ipopt"]["max_iter"] == SolveOptions().max_iter
    assert solver.cache.get(("test", 1), lambda: "built") == "built"
    assert solver.cache.get(("test", 1), lambda: "rebuilt") == "built"


def test_gait_solution_shows_its_report_in_jupyter(damped, stopped):
    sol = damped[1]
    md = sol._repr_markdown_()
    assert md == sol.report(confirm=False)
    assert md.startswith("# Stability report") and "## Stability" in md
    assert "Confirmation by simulation" not in md  # no slow simulation on display
    assert "**No gait:**" in stopped[0]._repr_markdown_()
