"""The independent verification of a gait (CVODES from z0) against its predecessor.

References: the event-driven simulator (:func:`edubot_opt.sim.simulate.simulate`:
SciPy DOP853 with its own event location, the check this module replaced), the
BVP's own flow for the effect of a perturbation, and the closed-form period-one
orbit of the bouncing ball for a domain violation. The verification must agree
with the simulator on correct gaits and disagree with a wrong orbit: a shifted
node, an orbit solved exactly on too coarse a mesh, an unscheduled guard
crossing, a domain violation and a failing integration.
"""

import math

import casadi as ca
import numpy as np
import pytest
from edubot_opt_problems.bouncing_ball import BOUNCING_BALL, period_one_orbit
from edubot_opt_problems.edubot import EDUBOT, default_energy, edubot_model
from scipy.integrate import solve_ivp

from edubot_opt.model.hybrid import HybridSystem, Parameter, StateVar, Symmetry
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.solve import (
    AdmissibilityStatus,
    GaitStatus,
    SolveOptions,
    check_admissibility,
    check_admissibility_fast,
    segment_margins,
)
from edubot_opt.orbit.transcription import ShootingBVP, TranscriptionOptions
from edubot_opt.orbit.verify import (
    cvodes_rtol,
    guard_firing,
    integrate_orbit,
    scheduled_return,
    verify_orbit,
)
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions, simulate

P = EDUBOT.resolve()
Q_DAMPED = [-0.32, 0.02, -0.77]
Q_CONSERVATIVE = [-0.4235, 0.105, -1.366]
CONSERVATIVE_WORD = "TD1 TD2 LO1 LO2 TD2"
#: leg 1's maximum compression scheduled before leg 2's: leg 2 reaches it inside segment 1
WRONG_WORD = "TD1 TD2 MC1 MC2 LO1 LO2 TD2"
Q_WRONG = [-0.5, 0.0, -0.3]
OPT = SolveOptions()
#: the event-driven re-simulation at ``verify_rtol`` (the check this module replaced)
SIM = SimOptions(rtol=OPT.verify_rtol, atol=OPT.verify_rtol * 1e-2, t_max=5.0)
#: Two adaptive integrations of a half-stride at relative accuracy ~1e-13 (DOP853 at rtol
#: 1e-13; CVODES at 1e-15, whose global error is 10-100x its tolerance): per-step errors
#: <= rtol |x| accumulating at most linearly over the ~100 steps of a half-stride, so their
#: event states differ by at most 100 * verify_rtol * max(1, |x|)
AGREE = 100 * OPT.verify_rtol


@pytest.fixture(scope="module")
def damped():
    sysm = edubot_model("damped")
    return sysm, solve_gait(sysm, P, q=Q_DAMPED)


@pytest.fixture(scope="module")
def conservative():
    sysm = edubot_model("conservative")
    return sysm, solve_gait(sysm, P, q=Q_CONSERVATIVE, sequence=CONSERVATIVE_WORD,
                            energy=default_energy(P))


def simulated_events(sysm, sol):
    """The event-driven simulation of ``sol``'s orbit from its ``z0``: its events after ``e_0``."""
    sim = simulate(sysm, sol.z0, sysm.require_section().pre_mode, sol.params,
                   section_crossings=sol.half_strides, options=SIM)
    assert [e.name for e in sim.events] == list(sol.sequence)
    return sim.events[1:]


def integrated_events(sol):
    """The event states of the verification's integration of ``sol`` (one per segment)."""
    P_ = sol.bvp.nlp_params(sol.params, sol.energy)
    orbit = integrate_orbit(sol.bvp, sol.w, P_, OPT.dense_points, OPT.verify_rtol)
    assert orbit.success, orbit.message
    return [X[:, -1] for X in orbit.X], orbit


def bvp_ends(sol):
    return np.asarray(sol.bvp.ends(sol.w, sol.bvp.nlp_params(sol.params, sol.energy))).T


# ============================================================ agreement on correct gaits
@pytest.mark.parametrize("case", ["damped", "conservative"])
def test_agrees_with_the_event_driven_simulation(case, request):
    sysm, sol = request.getfixturevalue(case)
    assert sol.status is GaitStatus.SUCCESS, sol.message
    events = simulated_events(sysm, sol)
    ours, orbit = integrated_events(sol)
    ends = bvp_ends(sol)
    for j, (ev, x) in enumerate(zip(events, ours, strict=True)):
        # the two integrators find the same events at the same states, within their accuracy
        assert np.max(np.abs(ev.state_before - x)) <= AGREE * max(1.0, np.max(np.abs(x)))
        assert orbit.times[j][-1] == pytest.approx(ev.time - ([0.0] + [e.time for e in events])[j],
                                                   abs=1e-9)
        # so their distances from the BVP's end state (the error estimates) agree too
        e_sim = float(np.max(np.abs(ev.state_before - ends[j])))
        assert sol.admissibility.segment_errors[j] == pytest.approx(
            e_sim, abs=AGREE * max(1.0, np.max(np.abs(x))))
    assert sol.error_estimate == max(sol.admissibility.segment_errors)
    assert sol.error_estimate <= 1e-9


def test_error_estimate_is_the_true_error_of_an_exactly_solved_coarse_bvp():
    """A BVP solved to its tolerance on too coarse a mesh: a small residual, a wrong orbit."""
    sysm = edubot_model("damped")
    sol = solve_gait(sysm, P, q=Q_DAMPED,
                     transcription=TranscriptionOptions(steps_per_node=3, segment_tol=0.0))
    assert sol.success and sol.residual <= 1e-12, sol.message
    # the true error: the event-driven simulation's event states against the BVP's
    events = simulated_events(sysm, sol)
    ends = bvp_ends(sol)
    true = [float(np.max(np.abs(ev.state_before - e))) for ev, e in zip(events, ends, strict=True)]
    # three order-8 steps per segment: an error of order (T / 3)^9 ~ 1e-6, far above the residual
    assert max(true) > 1e-7
    np.testing.assert_allclose(sol.admissibility.segment_errors, true, rtol=0, atol=AGREE)


@pytest.mark.parametrize(("seg", "state"), [(5, 0), (2, 1)], ids=["flight-h", "stance-hd"])
def test_a_shifted_node_shows_in_the_error_estimate(damped, seg, state):
    """The last node of a segment moved by 1e-5: the BVP's end moves, the true orbit does not."""
    sysm, sol = damped
    bvp, delta = sol.bvp, 1e-5
    parts = bvp.unpack(sol.w)
    parts["X"][seg][-1][state] += delta
    w = bvp.layout.pack(parts["z0"], parts["T"], parts["X"], parts["lam"])
    moved = float(np.max(np.abs(np.asarray(bvp.ends(w, sol.params))[:, seg]
                                - bvp_ends(sol)[seg])))
    # the shift, carried by the BVP's flow to the segment's end (in flight: unchanged)
    assert moved >= delta * (1 - 1e-9)
    adm = check_admissibility(sysm, bvp, w, sol.params, OPT)
    assert adm.success, adm.message
    # |x_true - (b + shift)| lies within the orbit's own error of |shift| (triangle inequality)
    own = sol.admissibility.segment_errors[seg]
    assert abs(adm.segment_errors[seg] - moved) <= own + AGREE
    assert adm.error_estimate >= delta * (1 - 1e-3)  # the shift, to the orbit's own error
    # the fine-grid check compares the BVP with itself: blind to the shift
    assert check_admissibility_fast(sysm, bvp, w, sol.params, OPT).error_estimate < 1e-9


# ============================================================ wrong orbits
def test_an_unscheduled_guard_crossing_is_another_sequence():
    sysm = edubot_model("damped")
    sol = solve_gait(sysm, P, q=Q_WRONG, sequence=WRONG_WORD)
    assert sol.status is GaitStatus.INADMISSIBLE and sol.residual <= 1e-12
    assert sol.admissibility.status is AdmissibilityStatus.GUARD  # the fine-grid check first
    adm = verify_orbit(sysm, sol.bvp, sol.w, sol.params, OPT)
    assert not adm.success and adm.status is AdmissibilityStatus.SEQUENCE
    assert adm.segment == 1 and adm.guard == "MC2" and "MC2" in adm.message
    assert math.isnan(adm.error_estimate)
    # the event-driven simulation fires MC2 inside segment 1; the verification names the
    # first sample past that crossing: at most one grid interval later
    sim = simulate(sysm, sol.z0, sysm.require_section().pre_mode, sol.params,
                   section_crossings=1, options=SIM)
    t = {e.name: e.time for e in sim.events[:4]}
    assert [e.name for e in sim.events[:3]] == ["TD1", "TD2", "MC2"]
    t_sim = t["MC2"] - t["TD2"]
    orbit = integrate_orbit(sol.bvp, sol.w, sol.params, OPT.dense_points, OPT.verify_rtol)
    k = [tr.name for tr in sysm.transitions_from(sol.bvp.schedule.modes[1])].index("MC2")
    i, margin = guard_firing(orbit.G[1][k], False, OPT.domain_tol)
    assert margin == adm.margin
    grid = sol.durations[1] / (OPT.dense_points - 1)
    # segment 1 starts at the same TD2 in both (to the integrators' accuracy)
    assert t_sim <= orbit.times[1][i] + 1e-9 and orbit.times[1][i] <= t_sim + grid + 1e-9
    # the largest value of the fired guard: the same flow on a finer grid than the fine-grid
    # check's (K = 2 intervals of 48 RK steps): an interior maximum sampled at spacing dt is
    # low by <= |g''| dt^2 / 2, with g'' a leg's jerk, ~ k/M |v| ~ 300 m/s^3, dt ~ 1e-3 s
    assert adm.margin == pytest.approx(sol.admissibility.margin, abs=5e-4)


def ball_under_a_ceiling(ceiling: float) -> HybridSystem:
    """The bouncing ball of ``edubot_opt_problems.bouncing_ball``, its domain ``y <= ceiling``."""
    sysm = HybridSystem("ball-under-a-ceiling", [StateVar("y"), StateVar("v"), StateVar("phi")],
                        [Parameter("g", 9.81), Parameter("A", 0.3), Parameter("omega", 2 * math.pi),
                         Parameter("e", 0.5)])
    y, v, phi = (sysm.sym(n) for n in ("y", "v", "phi"))
    g, A, omega, e = (sysm.sym(n) for n in ("g", "A", "omega", "e"))
    sysm.add_mode("flight", ca.vertcat(v, -g, omega), outputs={"E": v**2 / 2 + g * y},
                  domain=[ceiling - y])
    sysm.add_transition("impact", "flight", "flight", y - A * ca.sin(phi), -1,
                        reset=ca.vertcat(y, -e * v + (1 + e) * A * omega * ca.cos(phi), phi))
    sysm.set_section([("flight", "impact")], pre_mode="flight", chart=ca.vertcat(phi, v),
                     chart_names=("phi", "v"), lift=lambda q: ca.vertcat(A * ca.sin(q[0]), q[1],
                                                                         q[0]),
                     symmetry=Symmetry(ca.vertcat(y, v, phi - 2 * math.pi), {"flight": "flight"}))
    return sysm


def test_a_domain_violation_is_found_with_its_size():
    p = BOUNCING_BALL.resolve()
    phi, v = period_one_orbit(p, +1)
    T = 2 * math.pi / p["omega"]
    # closed form: from the table at A sin(phi*) the ball leaves at u = g T / 2 and rises by
    # u^2 / (2 g) = g T^2 / 8
    apex = p["A"] * math.sin(phi) + p["g"] * T**2 / 8
    ceiling = apex - 0.01
    sysm = ball_under_a_ceiling(ceiling)
    sol = solve_gait(sysm, p, [phi, v], transcription=TranscriptionOptions(closing="symmetry"))
    assert sol.status is GaitStatus.INADMISSIBLE and sol.residual <= 1e-12
    assert sol.admissibility.status is AdmissibilityStatus.DOMAIN
    adm = verify_orbit(sysm, sol.bvp, sol.w, sol.params, OPT)
    assert not adm.success and adm.status is AdmissibilityStatus.DOMAIN and adm.segment == 0
    # the apex sampled at spacing dt = T / (n - 1) lies within dt / 2 of a sample: the
    # sampled maximum is low by <= g (dt / 2)^2 / 2 (7.7e-6 m here); the orbit itself is
    # the closed form's to the BVP's accuracy (1e-10 allows a 100x amplification of 1e-12)
    dt = T / (OPT.dense_points - 1)
    assert ceiling - apex - 1e-10 <= adm.margin
    assert adm.margin <= ceiling - apex + p["g"] * (dt / 2) ** 2 / 2 + 1e-10
    # with the ceiling above the apex the same orbit is admissible
    ok = ball_under_a_ceiling(apex + 1e-3)
    good = solve_gait(ok, p, [phi, v], transcription=TranscriptionOptions(closing="symmetry"))
    assert good.success and good.admissibility.status is AdmissibilityStatus.ADMISSIBLE


def test_a_failing_integration_is_an_inadmissible_orbit_not_an_exception(damped):
    sysm, sol = damped
    bad = sol.params.copy()
    bad[sysm.parameter_names.index("k1")] = math.nan
    adm = verify_orbit(sysm, sol.bvp, sol.w, bad, OPT)
    assert not adm.success and adm.status is AdmissibilityStatus.SEQUENCE
    assert "adaptive integration" in adm.message


# ============================================================ margins, caches
def test_segment_margins_states_are_the_adaptive_flow(damped):
    """``segment_margins`` samples the flow from the segment's first node (DOP853 reference)."""
    sysm, sol = damped
    parts = sol.bvp.unpack(sol.w)
    j = 1
    m = sol.bvp.schedule.modes[j]
    xs, margins, dmin = segment_margins(sysm, sol.bvp, sol.w, sol.params, j, OPT)
    f = sysm.vector_field(m)
    ts = np.linspace(0.0, parts["T"][j], OPT.dense_points)
    ref = solve_ivp(lambda t, x: np.asarray(f(x, sol.params)).ravel(), (0.0, parts["T"][j]),
                    parts["X"][j][0], method="DOP853", rtol=2.3e-14, atol=1e-16, t_eval=ts)
    np.testing.assert_allclose(xs, ref.y.T, rtol=0, atol=AGREE)
    assert dmin >= 0 and all(v <= 0 for v in margins.values())


def test_verification_functions_are_built_once_per_model_and_options(damped):
    sysm, sol = damped
    P_ = sol.params
    first = integrate_orbit(sol.bvp, sol.w, P_, OPT.dense_points, OPT.verify_rtol)
    built = set(sysm.cache)
    kinds = {k[0] for k in built}
    assert {"verify_flow", "verify_checks", "verify_tools"} <= kinds
    # again, and for another BVP of the same model: nothing new is built, the same orbit
    again = integrate_orbit(sol.bvp, sol.w, P_, OPT.dense_points, OPT.verify_rtol)
    other = ShootingBVP(sysm, sol.bvp.schedule.events, sol.bvp.options,
                        nodes=sol.bvp.layout.nodes)
    third = integrate_orbit(other, sol.w, P_, OPT.dense_points, OPT.verify_rtol)
    assert set(sysm.cache) == built
    for a, b in zip(first.X, (*again.X, *third.X), strict=False):
        np.testing.assert_array_equal(a, b)
    # another grid or tolerance builds its own integrators
    integrate_orbit(sol.bvp, sol.w, P_, 50, OPT.verify_rtol)
    integrate_orbit(sol.bvp, sol.w, P_, OPT.dense_points, 1e-10)
    flows = {k for k in sysm.cache if k[0] == "verify_flow"}
    modes = set(sol.bvp.schedule.modes)
    assert {(m, 50) for m in modes} <= {k[1:3] for k in flows}
    assert {(m, cvodes_rtol(1e-10)) for m in modes} <= {(k[1], k[3]) for k in flows}
    assert cvodes_rtol(1e-10) > cvodes_rtol(OPT.verify_rtol)


def test_a_segment_ending_off_its_guard_is_another_sequence():
    """The ball's flight cut at half its duration: at the apex, the impact guard moves up."""
    p = BOUNCING_BALL.resolve()
    phi, v = period_one_orbit(p, +1)
    T = 2 * math.pi / p["omega"]
    sysm = ball_under_a_ceiling(math.inf)
    sol = solve_gait(sysm, p, [phi, v], transcription=TranscriptionOptions(closing="symmetry"))
    assert sol.success, sol.message
    parts = sol.bvp.unpack(sol.w)
    w = sol.bvp.layout.pack(parts["z0"], parts["T"] / 2, parts["X"], parts["lam"])
    adm = verify_orbit(sysm, sol.bvp, w, sol.params, OPT)
    assert not adm.success and adm.status is AdmissibilityStatus.SEQUENCE
    assert adm.segment == 0 and adm.guard == "impact" and "direction" in adm.message
    # closed form at T / 2 after the impact: the ball at rest at its apex, the table at phase
    # phi* + pi moving down at A omega cos(phi*): the gap grows, against the guard's direction
    # (-1); flight and phase are polynomials, integrated to rounding
    assert adm.margin == pytest.approx(-p["A"] * p["omega"] * math.cos(phi), abs=1e-9)
    assert sol.durations[0] == pytest.approx(T, abs=1e-12)


def _scheduled(sol, q, durations=None):
    return scheduled_return(sol.bvp, sol.params, q, sol.durations if durations is None
                            else durations, OPT.dense_points, OPT.verify_rtol, OPT.domain_tol)


@pytest.mark.parametrize("amplitude", [0.0, 1e-6, 1e-3, 1e-2])
def test_scheduled_return_is_the_event_driven_return_map(damped, amplitude):
    """Returns along the gait's schedule (CVODES, events by Newton on their times) equal the
    event-driven return map's at the same accuracy: both are adaptive at ~1e-13 relative
    (AGREE above bounds two such half-strides); the start is perturbed along every
    coordinate, up to the nonlinear range of the stability confirmation (1e-2)."""
    sysm, sol = damped
    q = sol.q0 + amplitude * np.array([1.0, -0.5, 0.7])
    ref = ReturnMap(sysm, sol.params, mirrored=True, options=SIM).evaluate(q)
    got = _scheduled(sol, q)
    assert ref.success and got.success, got.message
    assert np.max(np.abs(got.q - ref.q)) < AGREE
    # the event times found are the simulator's (its events relative to the start)
    times = [e.time for e in ref.simulation.events[1:]]
    assert np.max(np.abs(np.cumsum(got.durations) - times)) < AGREE
    # a poor duration estimate (20 % off) is corrected to the same return
    again = _scheduled(sol, q, sol.durations * 1.2)
    assert again.success and np.max(np.abs(again.q - got.q)) < AGREE


@pytest.mark.parametrize(("q", "guard"), [([-0.1, 0.02, -0.77], "TD1"),
                                           ([-0.32, 0.2, -2.0], "LO2")])
def test_scheduled_return_refuses_a_start_that_leaves_the_schedule(damped, q, guard):
    """Starts from which the event-driven simulator fires another word (the other leg lands
    first at the end; leg 2 lifts off before leg 1): along the gait's schedule that guard
    fires inside a segment, and the return says so instead of giving a number. A start on
    the other spring's section piece is refused before integrating."""
    sysm, sol = damped
    sim = ReturnMap(sysm, sol.params, mirrored=True, options=SIM).evaluate(q).simulation
    assert [e.name for e in sim.events] != list(sol.sequence)
    wrong = _scheduled(sol, q)
    assert not wrong.success and wrong.q is None
    assert f"{guard} fires inside" in wrong.message
    other = _scheduled(sol, [-0.5, -0.06, -0.3])
    assert not other.success and "not on the guard of TD1" in other.message


def test_confirmation_along_the_schedule_matches_the_event_driven_one(damped):
    """The stability confirmation's default returns follow the schedule; with explicit
    simulation options it uses the event-driven simulator. Their distances agree to the
    accuracy of the returns (AGREE, absolute), so the fitted growth factors agree to
    AGREE / noise (the smallest distance fitted, >= 1e-9): 1e-3."""
    from edubot_opt.io.report import confirm_by_simulation

    sysm, sol = damped
    fast = confirm_by_simulation(sol)
    slow = confirm_by_simulation(sol, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=5.0))
    assert fast.simulator == "schedule" and slow.simulator == "event-driven"
    assert fast.agree and slow.agree
    assert abs(fast.observed - slow.observed) < 1e-3
    assert np.max(np.abs(np.subtract(fast.distances, slow.distances))) < 1e-10
    assert fast.to_dict()["simulator"] == "schedule"
