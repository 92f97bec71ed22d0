"""EduBot roll model: conservation, equilibria, closed-form regimes, events, gaits."""

import numpy as np
import pytest
from edubot_opt_problems.edubot import (
    EDUBOT,
    default_energy,
    edubot_model,
    hd_at_energy,
    static_equilibrium,
    touchdown_state,
)
from scipy.linalg import expm
from scipy.optimize import root

from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions, SimStatus, simulate

HI = SimOptions(rtol=1e-12, atol=1e-14)
FLIGHT = "A:air/air"
P = EDUBOT.resolve()


def compressions(z, p):
    """Leg compressions and rates ``(x1, x2, xd1, xd2)`` from the state (nonlinear)."""
    h, hd, th, thd = z
    w, l0 = p["w"], p["l0"]
    s, c = np.sin(th), np.cos(th)
    return l0 - (h - w * s), l0 - (h + w * s), -hd + w * c * thd, -hd - w * c * thd


# ------------------------------------------------------------- conservative model
def test_conservative_energy_conserved():
    sysm = edubot_model("conservative")
    p = {k: v for k, v in P.items() if k in sysm.parameter_names}
    e0 = default_energy(p)
    th, thd = 0.02, -0.5
    x0 = touchdown_state(sysm, p, hd_at_energy(sysm, p, th, thd, e0), th, thd)
    res = simulate(sysm, x0, FLIGHT, p, section_crossings=20, options=HI)
    assert res.status is SimStatus.COMPLETED, res.message
    assert len(res.section_events) == 21  # the starting touchdown plus 20
    # every sample, event instants included; measured max 2e-12 at rtol 1e-12
    assert np.max(np.abs(res.outputs["E"] / e0 - 1)) < 1e-9
    # the energy output is the physical energy: check it at the start by hand
    h, hd, _, thd0 = x0
    assert res.outputs["E"][0] == pytest.approx(
        p["M"] * hd**2 / 2 + p["J"] * thd0**2 / 2 + p["M"] * p["g"] * h, rel=1e-15
    )


# ------------------------------------------------------------------ eq. 8
@pytest.mark.parametrize(("k1", "k2"), [(1000.0, 2000.0), (1500.0, 1500.0), (3000.0, 800.0),
                                        (1000.0, 1500.0)])
def test_static_equilibrium_is_rest_point(k1, k2):
    cons, damped = edubot_model("conservative"), edubot_model("damped")
    pc = {**{k: P[k] for k in cons.parameter_names}, "k1": k1, "k2": k2}
    pd = {**P, "k1": k1, "k2": k2, "gamma": 1.0}
    z0 = static_equilibrium(pc)
    # eq. 8 by hand (static_equilibrium is the closed form too: rounding, a few ulp)
    M, g, w, l0 = P["M"], P["g"], P["w"], P["l0"]
    assert z0[0] == pytest.approx(l0 - g * M / 4 * (1 / k1 + 1 / k2), rel=1e-15)
    assert np.sin(z0[2]) == pytest.approx(g * M / (4 * w) * (1 / k1 - 1 / k2), abs=1e-15)
    checks = [(cons, pc, "A:stance/stance"), (damped, pd, "A:comp/comp"),
              (damped, pd, "A:ext/ext")]
    for sysm, p, mode in checks:
        f = np.asarray(sysm.function("rhs", mode)(z0, sysm.param_vector(p))).ravel()
        # accelerations are sums of terms ~ M g / M = 10: rounding ~1e-15
        assert np.max(np.abs(f)) < 1e-12, (mode, f)
    # both legs carry load: compressions gM/(2 k_i) (eq. 8 derivation)
    x1, x2, _, _ = compressions(z0, pc)
    assert x1 == pytest.approx(g * M / (2 * k1), rel=1e-12)
    assert x2 == pytest.approx(g * M / (2 * k2), rel=1e-12)


def test_damped_settles_to_static_equilibrium():
    sysm = edubot_model("damped")
    p = {**P, "gamma": 1.0}
    z0 = static_equilibrium(p)
    # heave decays slowest, at (B1 + B2) / (2 M) = 2.4 /s: 1e-4 * exp(-12) ~ 6e-10 after 5 s
    start = z0 + np.array([1e-4, 0.0, -1e-4, 0.0])
    res = simulate(sysm, start, "A:comp/comp", p, section_crossings=None,
                   options=SimOptions(rtol=1e-12, atol=1e-14, t_max=5.0))
    assert res.status is SimStatus.TIME_LIMIT, res.message
    # it never lifts off: at most one maximum-compression event per leg
    assert {e.name for e in res.events} <= {"MC1", "MC2"}
    assert res.final_mode in ("A:comp/comp", "A:ext/comp", "A:comp/ext", "A:ext/ext")
    err = res.final_state - z0
    assert np.max(np.abs(err)) < 1e-6, err
    assert np.max(np.abs(err[[0, 2]])) < 1e-8, err


# --------------------------------------------------------------- small angle
def regime_matrices(regime, p):
    """``A, b`` of the linear small-angle regime (corrected eq. 14-16, written out)."""
    M, J, w, l0, g = (p[n] for n in ("M", "J", "w", "l0", "g"))
    k1 = p["k1"] if regime in ("L", "S") else 0.0  # leg 1 (k1 in assignment A) down
    k2 = p["k2"] if regime in ("R", "S") else 0.0  # leg 2 (k2) down
    A = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-(k1 + k2) / M, 0.0, w * (k1 - k2) / M, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [w * (k1 - k2) / J, 0.0, -(w**2) * (k1 + k2) / J, 0.0],
    ])
    b = np.array([0.0, (l0 * (k1 + k2) - g * M) / M, 0.0, -w * l0 * (k1 - k2) / J])
    return A, b


REGIMES = {
    # regime: (mode, initial state, horizon); states chosen so no event fires
    "F": ("A:air/air", [0.12, 0.3, 0.05, 0.5], 0.05),
    "L": ("A:stance/air", [0.10, 0.0, 0.05, 0.3], 0.02),
    "S": ("A:stance/stance", [0.088, 0.05, 0.02, 0.3], 0.2),
    "R": ("A:air/stance", [0.10, 0.0, -0.05, -0.3], 0.02),
}


@pytest.mark.parametrize("regime", list(REGIMES))
def test_small_angle_regimes_are_linear_flows(regime):
    sysm = edubot_model("conservative", small_angle=True)
    p = {k: P[k] for k in sysm.parameter_names}
    mode, z0, horizon = REGIMES[regime]
    res = simulate(sysm, z0, mode, p, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=horizon))
    assert res.status is SimStatus.TIME_LIMIT, res.message
    assert res.events == [] and res.final_mode == mode
    assert res.t[-1] == pytest.approx(horizon, rel=1e-15)  # the integrator ends on t_max
    A, b = regime_matrices(regime, p)
    aug = np.zeros((5, 5))
    aug[:4, :4], aug[:4, 4] = A, b
    ref = (expm(aug * horizon) @ np.append(z0, 1.0))[:4]
    # measured errors ~1e-14 (states ~0.1, rates ~1)
    np.testing.assert_allclose(res.final_state, ref, rtol=0, atol=1e-10)
    # the flow is not trivial over the horizon
    assert np.max(np.abs(res.final_state - np.asarray(z0))) > 1e-3


# ------------------------------------------------------------------ events
def test_event_states_lie_on_their_guards():
    sysm = edubot_model("damped")
    x0 = touchdown_state(sysm, P, -0.59, 0.02, -0.5)
    res = simulate(sysm, x0, FLIGHT, P, section_crossings=10, options=HI)
    assert res.status is SimStatus.COMPLETED, res.message
    kinds = {"TD": 0, "MC": 0, "LO": 0}
    for ev in res.events:
        kind, leg = ev.name[:2], int(ev.name[2])
        kinds[kind] += 1
        x1, x2, xd1, xd2 = compressions(ev.state_before, P)
        x, xd = (x1, xd1) if leg == 1 else (x2, xd2)
        # events by brentq on the dense output to 4 eps in t: on the guard to rounding
        if kind in ("TD", "LO"):
            assert abs(x) < 1e-12, (ev.name, ev.time, x)
            assert (xd > 0) if kind == "TD" else (xd < 0)
        else:
            assert abs(xd) < 1e-12, (ev.name, ev.time, xd)
            assert x > 0
        # identity resets
        np.testing.assert_array_equal(ev.state_after, ev.state_before)
    assert min(kinds.values()) >= 10


# ------------------------------------------------------------------ damped gait
Q_GAIT = np.array([-0.32151403, 0.01986953, -0.77409563])


@pytest.fixture(scope="module")
def gait():
    rm = ReturnMap(edubot_model("damped"), P, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=5))
    qs = rm.iterate([-0.59, 0.02, -0.5], 100)
    assert len(qs) == 101
    sol = root(lambda q: rm(q) - q, qs[-1], method="hybr", options={"xtol": 1e-13})
    assert sol.success, sol.message
    return rm, qs, sol.x


def test_damped_preset_settles_to_period_one_gait(gait):
    rm, qs, q_fp = gait
    steps = np.max(np.abs(np.diff(qs, axis=0)), axis=1)
    # leading multiplier ~0.8: steps shrink by ~10 every 10 iterations
    assert steps[-1] < 1e-8
    assert steps[-1] < 1e-6 * steps[0]
    # the iterates approach the fixed point: |q_n - q*| <= step / (1 - 0.8)
    assert np.max(np.abs(qs[-1] - q_fp)) < 5 * steps[-1] + 1e-12
    # hybr's residual is bounded by the map's own accuracy at rtol 1e-12 (~1e-12), 10x
    assert np.max(np.abs(rm(q_fp) - q_fp)) < 1e-11
    np.testing.assert_allclose(q_fp, Q_GAIT, atol=5e-8)
    r = rm.evaluate(q_fp)
    assert r.events == ["TD1", "TD2", "MC2", "MC1", "LO1", "LO2", "TD2"]
    z = rm.lift(q_fp)
    print(f"\ndamped EduBot period-one touchdown state (h, hd, th, thd) = {z.tolist()}")
    print(f"half-stride time {r.time:.12g} s")


def test_alternating_tripod(gait):
    rm, _, q_fp = gait
    res = simulate(rm.system, rm.lift(q_fp), FLIGHT, P, section_crossings=6, options=HI)
    assert res.status is SimStatus.COMPLETED
    tds = res.section_events
    assert len(tds) == 7  # the starting touchdown plus six
    assert [e.mode_before[:2] for e in tds] == ["A:", "B:"] * 3 + ["A:"]
    # the soft (k1) spring lands first, on alternating physical legs
    assert [e.name for e in tds] == ["TD1", "TD2"] * 3 + ["TD1"]
    assert all(e.info["spring"] == "k1" for e in tds)
    # every event of a stance phase keeps the assignment of its touchdown
    for e in res.events:
        first = max((s for s in tds if s.time <= e.time), key=lambda s: s.time)
        assert e.mode_before[0] == first.mode_before[0], (e.name, e.time, e.mode_before)
    # mirrored gait: the physical roll angle at touchdown alternates in sign
    ths = np.array([e.state_before[2] for e in tds])
    np.testing.assert_allclose(ths, q_fp[1] * (-1.0) ** np.arange(7), atol=1e-10)


# ------------------------------------------------------- named model functions
def _damped_sample():
    sysm = edubot_model("damped")
    p = sysm.param_vector(P)
    pd = sysm.param_dict(p)
    z = np.array([0.27, -0.31, 0.04, 0.9])
    return sysm, p, pd, z


def test_vector_field_is_the_equations_of_motion_with_the_leg_forces():
    sysm, p, pd, z = _damped_sample()
    h, hd, th, thd = z
    x1, x2, xd1, xd2 = compressions(z, pd)
    # assignment A, leg 1 compressing on k1, leg 2 extending on gamma k2
    F1 = pd["k1"] * x1 + pd["B1"] * xd1
    F2 = pd["gamma"] * pd["k2"] * x2 + pd["B2"] * xd2
    xdot = sysm.vector_field("A:comp/ext")(x=z, p=p)["xdot"]
    expected = [hd, -pd["g"] + (F1 + F2) / pd["M"], thd,
                pd["w"] * np.cos(th) * (F2 - F1) / pd["J"]]
    np.testing.assert_allclose(np.asarray(xdot).ravel(), expected, rtol=1e-14, atol=1e-14)
    out = sysm.output("A:comp/ext", "F2")(x=z, p=p)
    assert float(out["F2"]) == pytest.approx(F2, rel=1e-14)
    # the stacked outputs in output_names order hold the same value
    y = np.asarray(sysm.outputs("A:comp/ext")(x=z, p=p)["y"]).ravel()
    assert y[sysm.output_names.index("F2")] == pytest.approx(F2, rel=1e-14)
    # in flight the vector field is the ballistic one
    xdot = np.asarray(sysm.vector_field(FLIGHT)(x=z, p=p)["xdot"]).ravel()
    np.testing.assert_allclose(xdot, [hd, -pd["g"], thd, 0.0], atol=1e-15)


def test_liftoff_reset_is_the_identity_and_guards_are_the_leg_compressions():
    sysm, p, pd, z = _damped_sample()
    xplus = sysm.reset_map("A:ext/ext", "LO1")(x=z, p=p)["xplus"]
    np.testing.assert_array_equal(np.asarray(xplus).ravel(), z)
    x1, x2, xd1, _ = compressions(z, pd)
    assert float(sysm.guard(FLIGHT, "TD2")(x=z, p=p)["g"]) == pytest.approx(x2, rel=1e-14)
    assert float(sysm.guard("A:comp/air", "MC1")(x=z, p=p)["g"]) == pytest.approx(xd1, rel=1e-14)
    # the domain of a two-leg stance: both legs compressed
    d = np.asarray(sysm.domain("A:comp/comp")(x=z, p=p)["d"]).ravel()
    np.testing.assert_allclose(d, [x1, x2], rtol=1e-14)


def test_named_functions_are_built_once_and_reject_unknown_names():
    from edubot_opt.core.errors import ModelError

    sysm = edubot_model("damped")
    assert sysm.vector_field(FLIGHT) is sysm.vector_field(FLIGHT)
    assert ("rhs", FLIGHT) in sysm.cache
    with pytest.raises(ModelError, match="no transition 'LO1'"):
        sysm.reset_map(FLIGHT, "LO1")
    with pytest.raises(ModelError, match="no output 'F3'"):
        sysm.output(FLIGHT, "F3")
    with pytest.raises(ModelError, match="unknown mode"):
        sysm.vector_field("C:air/air")
