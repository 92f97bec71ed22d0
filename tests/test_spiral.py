"""The Appendix A spiral: the simulated return map against eq. 35."""

import math

import numpy as np
import pytest
from edubot_opt_problems.spiral import MODE, spiral_model, spiral_multiplier

from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions, simulate

OPTS = SimOptions(rtol=1e-12, atol=1e-14, t_max=60.0)
# multipliers between ~0.15 and ~2.3, so every state stays far above atol
CASES = [(-0.3, 1.0), (-0.05, 3.0), (0.0, 2.0), (0.2, 1.5), (0.05, 7.0)]


@pytest.mark.parametrize(("sigma", "omega"), CASES)
def test_return_map_is_eq35(sigma, omega):
    rm = ReturnMap(spiral_model(), {"sigma": sigma, "omega": omega}, options=OPTS)
    lam = spiral_multiplier(sigma, omega)
    for rho in (1.0, 0.3):
        r = rm.evaluate([rho])
        assert r.success, r.message
        # measured relative errors are <= 7e-13 at rtol 1e-12
        assert r.q[0] / (lam * rho) - 1 == pytest.approx(0, abs=1e-10)
        assert r.time == pytest.approx(2 * math.pi / omega, rel=1e-10)
        # the starting section event plus exactly one crossing: no double firing
        assert r.events == ["theta0", "theta0"]
        # the section event by brentq to 4 eps in t: x1 = 0 to rounding
        assert abs(r.x[0]) < 1e-12 and r.x[1] > 0


def test_three_crossings_compose():
    sigma, omega = 0.1, 2.5
    rm = ReturnMap(spiral_model(), {"sigma": sigma, "omega": omega}, options=OPTS)
    r = rm.evaluate([0.7], crossings=3)
    assert r.q[0] / (0.7 * spiral_multiplier(sigma, omega) ** 3) - 1 == pytest.approx(0, abs=1e-10)
    assert r.time == pytest.approx(6 * math.pi / omega, rel=1e-10)


def test_section_is_the_positive_x2_half_line():
    """Downward crossings of x1 (on x2 < 0) are not section events."""
    sysm = spiral_model()
    sigma, omega = -0.1, 1.0
    # from (1, 0): x1 = exp(sigma t) cos(omega t) crosses 0 downwards (x2 < 0) at
    # omega t = pi/2 and upwards (x2 > 0, the section) at omega t = 3 pi/2
    res = simulate(sysm, [1.0, 0.0], MODE, {"sigma": sigma, "omega": omega},
                   section_crossings=1, options=OPTS)
    (ev,) = res.events
    assert ev.section
    assert ev.time == pytest.approx(1.5 * math.pi / omega, rel=1e-10)
    assert ev.state_before[1] == pytest.approx(math.exp(sigma * ev.time), rel=1e-10)


def test_multiplier_helper():
    assert spiral_multiplier(0.0, 3.0) == 1.0
    assert spiral_multiplier(-0.3, 1.0) == pytest.approx(np.exp(-0.6 * np.pi), rel=1e-15)
