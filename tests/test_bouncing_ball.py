"""Ball on a vibrating table: closed forms against the simulator and the BVP.

References: the hand derivation in :mod:`edubot_opt_problems.bouncing_ball`
(period-one orbit, impact-map Jacobian, fold and period-doubling amplitudes)
checked here against the simulator's return map (adaptive DOP853 at rtol 1e-13)
and its central finite differences.
"""

import math

import numpy as np
import pytest
from edubot_opt_problems.bouncing_ball import (
    BOUNCING_BALL,
    MODE,
    bouncing_ball_model,
    fold_amplitude,
    impact_jacobian,
    pd_amplitude,
    period_one_jacobian,
    period_one_multipliers,
    period_one_orbit,
)

from edubot_opt.core.errors import ParameterError
from edubot_opt.model.presets import get_preset
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.transcription import TranscriptionOptions
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

P = BOUNCING_BALL.resolve()
HI = SimOptions(rtol=1e-13, atol=1e-15, t_max=5.0)
#: below the fold, just above it (complex pair), near the period doubling (real, negative)
AMPLITUDES = [0.27, 0.3, 0.37, 0.39]


def test_model_and_preset():
    m = bouncing_ball_model()
    assert m.state_names == ("y", "v", "phi")
    assert m.parameter_names == ("g", "A", "omega", "e")
    assert m.info["family"] == "bouncing_ball"
    assert list(m.modes) == [MODE]
    assert m.require_section().chart_names == ("phi", "v")
    assert get_preset("bouncing-ball") is BOUNCING_BALL
    for bad in ({"e": 1.0}, {"e": 0.0}, {"A": -0.1}, {"omega": 0.0}):
        with pytest.raises(ParameterError):
            m.param_vector(bad)
    with pytest.raises(ValueError, match="below the fold"):
        period_one_orbit({**P, "A": 0.99 * fold_amplitude(P)})


def test_closed_forms_by_hand():
    g, omega, e = P["g"], P["omega"], P["e"]
    T = 2 * math.pi / omega
    for A in AMPLITUDES:
        p = {**P, "A": A}
        for branch in (1, -1):
            phi, v = period_one_orbit(p, branch)
            # the ball leaves with u = -e v + (1 + e) A omega cos(phi) and after exactly T is
            # back at the table height A sin(phi + 2 pi), arriving with velocity v (closed
            # forms: rounding of terms up to g T^2 / 2 = 4.9, a few ulp = ~3e-15)
            u = -e * v + (1 + e) * A * omega * math.cos(phi)
            assert A * math.sin(phi) + u * T - g * T**2 / 2 == pytest.approx(
                A * math.sin(phi + 2 * math.pi), abs=1e-14)
            assert u - g * T == pytest.approx(v, abs=1e-14)
            J = period_one_jacobian(p, branch)
            # the general implicit-time Jacobian reduces to the fixed-point one at tau = T;
            # closed forms and 2x2 eigenvalues of entries <= ~5: rounding, ~1e-15
            np.testing.assert_allclose(impact_jacobian(p, phi, v, T), J, rtol=0, atol=1e-13)
            assert np.linalg.det(J) == pytest.approx(e**2, abs=1e-13)
            m = period_one_multipliers(p, branch)
            assert np.sum(m).real == pytest.approx(np.trace(J), abs=1e-13)
            assert np.prod(m).real == pytest.approx(e**2, abs=1e-13)
    # the fold: cos(phi*) = 1, a multiplier +1; the period doubling: a multiplier -1
    A_f, A_pd = fold_amplitude(P), pd_amplitude(P)
    assert period_one_orbit({**P, "A": A_f})[0] == 0.0
    # np.roots: eigenvalues of the companion matrix, backward stable; the root 1 moves by
    # ~eps |coefficients| / |p'(1)| = eps 2.5 / 0.75 times LAPACK's small constant
    assert period_one_multipliers({**P, "A": A_f})[0] == pytest.approx(1.0, abs=1e-14)
    assert A_pd == pytest.approx(pd_amplitude(P, method="brentq"), rel=1e-14)
    assert period_one_multipliers({**P, "A": A_pd})[0] == pytest.approx(-1.0, abs=1e-13)
    # hand values for the preset (g = 9.81, omega = 2 pi, e = 1/2)
    assert A_f == pytest.approx(9.81 / (12 * math.pi), rel=1e-15)
    assert A_pd == pytest.approx(math.hypot(9.81 / (12 * math.pi),
                                            2 * 9.81 * 1.25 / (4 * math.pi**2 * 2.25)), rel=1e-15)


@pytest.mark.parametrize("A", AMPLITUDES)
@pytest.mark.parametrize("branch", [1, -1], ids=["plus", "minus"])
def test_simulated_return_map_has_the_closed_form_fixed_point_and_jacobian(A, branch):
    p = {**P, "A": A}
    rm = ReturnMap(bouncing_ball_model(), p, options=HI)
    q = period_one_orbit(p, branch)
    r = rm.evaluate(q)
    assert r.success, r.message
    assert r.events == ["impact", "impact"]  # one impact per table period
    # map error at rtol 1e-13 over one period (polynomial flight: DOP853 exact to rounding,
    # the impact by brentq to 4 eps in t): measured <= 1.6e-14
    np.testing.assert_allclose(r.q, q, rtol=0, atol=1e-12)
    assert r.time == pytest.approx(2 * math.pi / p["omega"], abs=1e-12)
    # central differences at h = 1e-5: truncation h^2 |P'''| / 6 ~ 1e-10, rounding
    # 1e-14 / h = 1e-9; measured <= 1.3e-9
    J_fd = rm.jacobian_fd(q, step=1e-5)
    np.testing.assert_allclose(J_fd, period_one_jacobian(p, branch), rtol=0, atol=1e-8)


def test_impact_jacobian_away_from_the_orbit():
    p = {**P, "A": 0.3}
    rm = ReturnMap(bouncing_ball_model(), p, options=HI)
    q = np.array([0.4, -4.0])  # not a fixed point: the impact times differ from T
    r = rm.evaluate(q)
    assert r.success and abs(r.time - 1.0) > 1e-2
    J_fd = rm.jacobian_fd(q, step=1e-5)
    # same finite-difference error budget as above; measured 5.8e-10
    np.testing.assert_allclose(J_fd, impact_jacobian(p, q[0], q[1], r.time), rtol=0, atol=1e-8)


@pytest.mark.parametrize("branch", [1, -1], ids=["plus", "minus"])
def test_bvp_orbit_and_multipliers_are_closed_form(branch):
    p = {**P, "A": 0.3}
    q = period_one_orbit(p, branch)
    sol = solve_gait(bouncing_ball_model(), p, q + [0.02, 0.1],
                     transcription=TranscriptionOptions(closing="symmetry"))
    assert sol.success, sol.message
    assert sol.sequence == ("impact", "impact")
    # flight is a polynomial: the order-8 RK flow is exact, so the error is the BVP residual
    # (<= 1e-12) through the inverse BVP Jacobian: ||G^-1|| <= 4.6 on the chart rows, 2 / omega
    # on the period (measured 9e-15 and 9e-16: IPOPT happened to stop near rounding)
    np.testing.assert_allclose(sol.q0, q, rtol=0, atol=5e-12)
    assert sol.period == pytest.approx(1.0, abs=1e-12)
    # saltation products of an exact flow at that orbit: |dJ/dw G^-1| x 1e-12 = 9.4e-12
    # (measured 1.2e-14)
    np.testing.assert_allclose(sol.floquet().jacobian, period_one_jacobian(p, branch),
                               rtol=0, atol=1e-11)
