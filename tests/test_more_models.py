"""SLIP runner and simplest walker against independent references.

References, both written here from the equations and sharing no code with the
models or the toolkit:

* SLIP (paper section 2.1, eq. 1-3 with the spring energy ``k (l0 - r)^2 / 2``
  of the erratum): the apex-to-apex map at fixed energy, with the flight phases
  in closed form (eq. 1) and the stance phase integrated by ``solve_ivp``
  (DOP853, rtol 1e-12) in *polar* coordinates about the foot (the model uses
  Cartesian ones). Its fixed point comes from ``brentq`` on the apex height,
  its multiplier from Richardson-extrapolated central differences.
* Simplest walker (Garcia et al. 1998, J. Biomech. Eng. 120:281): the published
  period-one gait at ``gamma = 0.009`` and a step-to-step map on the
  post-heelstrike state (Garcia's own section) integrated by ``solve_ivp`` at
  rtol 1e-13, fixed point by ``scipy.optimize.root``, multipliers by
  Richardson-extrapolated central differences.

The BVP (multiple shooting, order-8 steps, step control 1e-12) must match the
fixed points to 1e-8 and the multipliers to 1e-6.
"""

import math

import numpy as np
import pytest
from edubot_opt_problems.simplest_walker import (
    EARLY,
    GARCIA_1998,
    LATE,
    SIMPLEST_WALKER,
    post_impact,
    pre_impact_chart,
    simplest_walker_model,
)
from edubot_opt_problems.slip import (
    FLIGHT,
    SEYFARTH_ENERGY,
    SLIP,
    apex_energy,
    apex_speed,
    slip_model,
)
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, root

from edubot_opt.core.errors import ModelError, ParameterError
from edubot_opt.model.registry import model_from_info
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.transcription import TranscriptionOptions
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions, SimStatus, simulate

PERIODIC = TranscriptionOptions(closing="periodic")
HI = SimOptions(rtol=1e-12, atol=1e-14, t_max=20.0)


def richardson_fd(F, x, h):
    """Central differences at ``h`` and ``h/2`` combined to remove the ``h^2`` error term."""
    x = np.atleast_1d(np.asarray(x, float))

    def cd(s):
        return np.column_stack([(np.atleast_1d(F(x + s * e)) - np.atleast_1d(F(x - s * e)))
                                / (2 * s) for e in np.eye(len(x))])

    return (4 * cd(h / 2) - cd(h)) / 3


# ---------------------------------------------------------------------- SLIP
def slip_reference_apex_map(params, energy, y):
    """Next apex height from an apex at height ``y`` on the energy level (hand-written)."""
    M, k, l0, g, a = (params[n] for n in ("M", "k", "l0", "g", "alpha"))
    xd = math.sqrt(2 * (energy / M - g * y))
    y_td = l0 * math.cos(a)
    yd = -math.sqrt(2 * g * (y - y_td))  # eq. 1: free fall from the apex to the touchdown height
    x = -l0 * math.sin(a)  # mass relative to the foot; polar: x = -r sin(th), y = r cos(th)
    rd, thd = (x * xd + y_td * yd) / l0, (x * yd - y_td * xd) / l0**2

    def stance(t, s):  # Lagrangian of eq. 2 in polar coordinates about the foot
        r, rd, th, thd = s
        return [rd, r * thd**2 - g * math.cos(th) + k / M * (l0 - r), thd,
                (g * math.sin(th) - 2 * rd * thd) / r]

    def liftoff(t, s):
        return s[0] - l0

    liftoff.terminal, liftoff.direction = True, 1
    sol = solve_ivp(stance, (0.0, 2.0), [l0, rd, a, thd], method="DOP853", rtol=1e-12,
                    atol=1e-14, events=liftoff)
    assert sol.status == 1
    r, rd, th, thd = sol.y_events[0][0]
    yd_lo = rd * math.cos(th) - r * thd * math.sin(th)
    return r * math.cos(th) + yd_lo**2 / (2 * g)  # eq. 1: rise to the next apex


def slip_reference_gait(params, energy, bracket):
    """Apex height of the period-one gait (brentq) and its multiplier."""
    y = brentq(lambda y: slip_reference_apex_map(params, energy, y) - y, *bracket,
               xtol=1e-15, rtol=1e-15)
    # central differences: error h^2 |P'''| / 6, measured 5.5e-6 at h = 1e-4; Richardson
    # removes it, leaving ~1e-10 (h = 1e-4 and 1e-5 agree to 6e-11)
    lam = richardson_fd(lambda v: slip_reference_apex_map(params, energy, v[0]), [y], 1e-4)
    return y, float(lam[0, 0])


@pytest.fixture(scope="module")
def slip_gait():
    m, p = slip_model(), SLIP.resolve()
    y0 = 0.94
    sol = solve_gait(m, p, [y0, apex_speed(p, y0, SEYFARTH_ENERGY)], energy=SEYFARTH_ENERGY,
                     transcription=PERIODIC)
    return m, p, sol


def test_slip_model_and_preset():
    m = slip_model()
    assert m.state_names == ("x", "y", "xd", "yd")
    assert m.parameter_names == ("M", "k", "l0", "g", "alpha")
    assert m.require_section().chart_names == ("y", "xd")
    assert slip_model("touchdown").require_section().chart_names == ("xd", "yd")
    assert m.output_names == ("E", "F")
    p = SLIP.resolve()
    assert p["alpha"] == pytest.approx(math.radians(90 - 68), rel=1e-15)  # 68 deg from ground
    assert SEYFARTH_ENERGY == pytest.approx(80 * (5**2 / 2 + 9.81), rel=1e-15)
    assert apex_energy(p, 0.9, apex_speed(p, 0.9, 1500.0)) == pytest.approx(1500.0, rel=1e-14)
    for bad in ({"alpha": 0.0}, {"alpha": math.pi / 2}, {"k": 0.0}, {"M": -1.0}, {"l0": 0.0}):
        with pytest.raises(ParameterError):
            m.param_vector(bad)
    with pytest.raises(ModelError, match="section"):
        slip_model("liftoff")
    assert slip_model("apex") is m  # built and compiled once
    for sec in ("apex", "touchdown"):
        assert model_from_info(slip_model(sec).info, slip_model(sec).name) is slip_model(sec)


def test_slip_simulator_matches_reference_map():
    # the model's return map (Cartesian, event-driven simulator) against the polar reference
    m, p, E = slip_model(), SLIP.resolve(), SEYFARTH_ENERGY
    P = ReturnMap(m, p, options=HI)
    for y in (0.935, 0.95, 1.0):
        r = P.evaluate([y, apex_speed(p, y, E)])
        assert r.events == ["apex", "touchdown", "liftoff", "apex"]
        # both integrate at rtol 1e-12; measured differences <= 3e-13
        assert r.q[0] == pytest.approx(slip_reference_apex_map(p, E, y), abs=1e-11)
        # E is conserved through flight, stance and both events (measured drift <= 1e-13 E)
        assert apex_energy(p, *r.q) == pytest.approx(E, rel=1e-11)
        assert np.ptp(r.simulation.outputs["E"]) < 1e-11 * E


def test_slip_bvp_gait_matches_reference(slip_gait):
    m, p, sol = slip_gait
    E = SEYFARTH_ENERGY
    assert sol.success, sol.message
    assert sol.sequence == ("apex", "touchdown", "liftoff", "apex")
    y_ref, lam_ref = slip_reference_gait(p, E, (0.935, 0.95))
    # measured |dy| = 4e-13, |d lambda| = 5e-11
    assert abs(sol.q0[0] - y_ref) < 1e-8
    assert abs(sol.q0[1] - apex_speed(p, y_ref, E)) < 1e-8
    # apex: yd = 0 through the closing and the last guard, each held to 1e-12
    assert sol.z0[3] == 0.0 or abs(sol.z0[3]) < 2e-12
    fl = sol.floquet()
    # the one multiplier is the eigenvalue of a real 1x1 map: imaginary part exactly 0
    assert len(fl.multipliers) == 1 and abs(fl.multipliers[0].imag) < 1e-12
    assert abs(fl.multipliers[0].real - lam_ref) < 1e-6
    assert fl.stable  # Seyfarth et al.: 68 deg is in the self-stable band at 5 m/s
    # trivial multipliers: flow direction and energy
    assert dict(fl.trivial)["energy"] == pytest.approx(1.0, abs=1e-9)
    assert dict(fl.trivial)["flow direction"] == pytest.approx(1.0, abs=1e-9)
    # symmetric stance: the stance time splits evenly about midstance, flight halves agree
    assert sol.durations[0] == pytest.approx(sol.durations[2], rel=1e-10)


@pytest.mark.parametrize(
    "alpha_deg, bracket, stable",
    [(21.0, (0.935, 0.945), False), (23.0, (0.95, 0.97), True), (22.0, (1.3, 1.37), False)],
    ids=["21deg-flip-unstable", "23deg-stable", "22deg-high-saddle"],
)
def test_slip_other_gaits(slip_gait, alpha_deg, bracket, stable):
    # one built NLP serves every attack angle; unstable gaits too (no simulation to settle)
    m, p0, sol0 = slip_gait
    p = {**p0, "alpha": math.radians(alpha_deg)}
    E = SEYFARTH_ENERGY
    y_ref, lam_ref = slip_reference_gait(p, E, bracket)
    y0 = y_ref + 3e-3
    sol = solve_gait(m, p, [y0, apex_speed(p, y0, E)], energy=E, solver=sol0.solver)
    assert sol.success, sol.message
    assert abs(sol.q0[0] - y_ref) < 1e-8
    lam = sol.floquet().multipliers[0]
    assert abs(lam - lam_ref) < 1e-6
    assert sol.floquet().stable is stable


def test_slip_touchdown_section_same_gait(slip_gait):
    _, p, apex_sol = slip_gait
    E = SEYFARTH_ENERGY
    y_ref, lam_ref = slip_reference_gait(p, E, (0.935, 0.95))
    xd = apex_speed(p, y_ref, E)
    yd = -math.sqrt(2 * p["g"] * (y_ref - p["l0"] * math.cos(p["alpha"])))
    m = slip_model("touchdown")
    sol = solve_gait(m, p, [xd, 0.99 * yd], energy=E, transcription=PERIODIC)
    assert sol.success, sol.message
    assert sol.sequence == ("touchdown", "liftoff", "touchdown")
    assert np.max(np.abs(sol.q0 - [xd, yd])) < 1e-8
    # on the touchdown guard through the closing and the last guard, each held to 1e-12
    assert sol.z0[1] == pytest.approx(p["l0"] * math.cos(p["alpha"]), abs=2e-12)
    # multipliers do not depend on the section; the stance time neither
    assert abs(sol.floquet().multipliers[0] - lam_ref) < 1e-6
    assert sol.durations[0] == pytest.approx(apex_sol.durations[1], rel=1e-10)


def test_slip_simulation_settles_and_falls():
    m, p, E = slip_model(), SLIP.resolve(), SEYFARTH_ENERGY
    y_ref, lam_ref = slip_reference_gait(p, E, (0.935, 0.95))
    P = ReturnMap(m, p, options=HI)
    y0 = y_ref + 0.004
    qs = P.iterate([y0, apex_speed(p, y0, E)], 6)
    err = qs[:, 0] - y_ref
    # deviations shrink by about the multiplier (-0.16) per stride, alternating in sign
    assert np.all(np.sign(err[1:]) == -np.sign(err[:-1]))
    assert err[-1] / err[-2] == pytest.approx(lam_ref, abs=2e-3)
    # apex below the touchdown height: the foot never lands, the mass hits the ground
    y_low = 0.9 * p["l0"] * math.cos(p["alpha"])
    res = simulate(m, [0.0, y_low, 5.0, 0.0], FLIGHT, p, section_crossings=3, options=HI)
    assert res.status is SimStatus.TERMINAL and res.terminal == "fall"
    assert [e.name for e in res.events] == ["apex", "fall"]


# ---------------------------------------------------------- simplest walker
def walker_reference_step(gamma, u):
    """Post-heelstrike ``(th, thd)`` to the next one (Garcia et al. eq. 3-4 and the impact)."""

    def eom(t, s):
        th, thd, ph, phd = s
        return [thd, math.sin(th - gamma), phd,
                math.sin(ph) * (thd**2 - math.cos(th - gamma)) + math.sin(th - gamma)]

    def strike(t, s):  # the swing foot on the slope, ignored until the legs have passed
        return s[2] - 2 * s[0] if s[0] < 0 else -1.0

    strike.terminal, strike.direction = True, 1
    th, thd = u
    s0 = [th, thd, 2 * th, (1 - math.cos(2 * th)) * thd]
    sol = solve_ivp(eom, (0.0, 10.0), s0, method="DOP853", rtol=1e-13, atol=1e-15,
                    events=strike)
    assert sol.status == 1
    th, thd = sol.y_events[0][0][:2]
    return np.array([-th, math.cos(2 * th) * thd])


@pytest.fixture(scope="module")
def walker_reference():
    gamma = GARCIA_1998["gamma"]
    u0 = np.array(GARCIA_1998["state"][:2])
    fp = root(lambda u: walker_reference_step(gamma, u) - u, u0 + 1e-3, tol=1e-15)
    # (hybr reports "xtol too small" once it stalls at rounding level; judge the residual,
    # which the map integrated at rtol 1e-13 defines only to ~1e-13 |u|: 10x that)
    assert np.max(np.abs(walker_reference_step(gamma, fp.x) - fp.x)) < 1e-12
    # plain central differences are off by 2e-6 in the multipliers at h = 1e-4 (the map's
    # third derivatives are large); Richardson: h = 1e-4 is within 2.4e-9 of h = 3e-5 and
    # 1e-5, which agree to 2e-10
    J = richardson_fd(lambda u: walker_reference_step(gamma, u), fp.x, 1e-4)
    lam = np.linalg.eigvals(J)
    return fp.x, lam[np.argsort(-lam.imag)]


@pytest.fixture(scope="module")
def walker_gait():
    m, p = simplest_walker_model(), SIMPLEST_WALKER.resolve()
    q = pre_impact_chart(*GARCIA_1998["state"][:2]) * 1.05  # 5 % off the published gait
    return m, p, solve_gait(m, p, q, transcription=PERIODIC)


def test_walker_model_and_preset():
    m = simplest_walker_model()
    assert m.state_names == ("th", "thd", "ph", "phd")
    assert m.parameter_names == ("gamma",)
    assert list(m.modes) == [EARLY, LATE]
    assert m.require_section().pre_mode == LATE
    assert SIMPLEST_WALKER.resolve() == {"gamma": 0.009}
    for bad in (-0.01, math.pi / 4):
        with pytest.raises(ParameterError):
            m.param_vector({"gamma": bad})
    assert model_from_info(m.info, m.name) is m
    # the published post-heelstrike state lies on the impact manifold (ph = 2 th, ...); the
    # published phd differs from c (1 - c) thd by 9.5e-16 (its digits, not this machine's
    # rounding, which adds ~1e-17)
    th, thd, ph, phd = GARCIA_1998["state"]
    np.testing.assert_allclose(post_impact(*pre_impact_chart(th, thd)), GARCIA_1998["state"],
                               rtol=0, atol=2e-15)


def test_walker_reference_matches_garcia(walker_reference):
    u, lam = walker_reference
    # Garcia et al. give 15 digits; measured agreement 5e-14
    np.testing.assert_allclose(u, GARCIA_1998["state"][:2], rtol=0, atol=1e-11)
    assert np.all(np.abs(lam) < 1)  # stable (Garcia et al.: for 0 < gamma < 0.015)


def test_walker_bvp_matches_references(walker_gait, walker_reference):
    m, p, sol = walker_gait
    u_ref, lam_ref = walker_reference
    assert sol.success, sol.message
    assert sol.sequence == ("heelstrike", "midstance", "heelstrike")
    post = post_impact(*sol.q0)
    # measured: 7e-14 from the reference fixed point, 8e-14 from Garcia et al.
    assert np.max(np.abs(post[:2] - u_ref)) < 1e-8
    np.testing.assert_allclose(post, GARCIA_1998["state"], rtol=0, atol=1e-10)
    fl = sol.floquet()
    lam = fl.multipliers[np.argsort(-fl.multipliers.imag)]
    assert np.max(np.abs(lam - lam_ref)) < 1e-6  # measured 2.4e-9
    assert fl.stable and abs(fl.multipliers[0]) == pytest.approx(0.5891, abs=1e-4)
    # the stride of the walker is one step: ~3.88 in units of sqrt(l/g)
    assert sol.period == pytest.approx(3.8825, abs=1e-4)


def test_walker_stability_range(walker_gait):
    # Garcia et al.: the period-one gait is stable for 0 < gamma < 0.015 and then period-
    # doubles (measured here: a multiplier -1 at gamma = 0.015088)
    m, _, sol0 = walker_gait
    u0 = np.array(GARCIA_1998["state"][:2])
    for gamma, stable in ((0.004, True), (0.0145, True), (0.0155, False)):
        u = u0 * (gamma / GARCIA_1998["gamma"]) ** (1 / 3)  # stance angle ~ gamma^(1/3)
        sol = solve_gait(m, {"gamma": gamma}, pre_impact_chart(*u), solver=sol0.solver)
        assert sol.success, sol.message
        fl = sol.floquet()
        assert fl.stable is stable
        if not stable:
            # real eigenvalues of a real 2x2 matrix come back from LAPACK with imag exactly 0
            assert fl.multipliers[0].real < -1 and abs(fl.multipliers[0].imag) < 1e-12


def test_walker_simulation_scuffing_and_settling(walker_gait):
    m, p, sol = walker_gait
    r = ReturnMap(m, p, options=SimOptions(rtol=1e-12, atol=1e-14, max_step=0.005)).evaluate(
        sol.q0)
    assert r.events == ["heelstrike", "midstance", "heelstrike"]
    assert np.max(np.abs(r.q - sol.q0)) < 1e-10
    sim = r.simulation
    early = sim.mode_index == sim.modes.index(EARLY)
    # the swing foot dips through the slope early in the step (scuffing, ignored): measured
    # 6.4e-5 leg lengths deep, for 0.08 time units at th ~ 0.012 (before midstance) ...
    clearance = sim.outputs["clearance"]
    assert np.min(clearance[early]) < -5e-5
    assert np.all(sim.state("th")[clearance < 0] > 0)
    # ... where the heelstrike guard ph - 2 th changes sign; only 'late' arms heelstrike
    g = sim.state("ph")[early] - 2 * sim.state("th")[early]
    assert np.any(g[1:] < 0) and np.any(g[1:] > 0)
    assert np.min(clearance[~early]) > -1e-12
    # a perturbed start settles on the gait (complex multipliers of modulus 0.59)
    qs = ReturnMap(m, p, options=HI).iterate(sol.q0 * 1.03, 25)
    assert np.max(np.abs(qs[-1] - sol.q0)) < 1e-6


def test_walker_falls_back():
    m, p = simplest_walker_model(), SIMPLEST_WALKER.resolve()
    slow = pre_impact_chart(0.2, -0.1)  # too slow to carry the hip over the stance foot
    res = ReturnMap(m, p, options=HI).evaluate(slow)
    assert not res.success
    assert res.simulation.terminal == "fall_back"
    assert "fell backwards" in res.simulation.message
    # too fast, with the swing leg held back: no heelstrike before the hip reaches the slope
    res = simulate(m, [0.1, -0.5, 0.2, 0.0], EARLY, p, options=HI)
    assert res.status is SimStatus.TERMINAL and res.terminal == "fall_forward"
    assert [e.name for e in res.events] == ["midstance", "fall_forward"]
