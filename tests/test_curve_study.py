"""The EduBot PD curve in (k1, gamma) against a sweep's stability map (issue 13).

The period-doubling curve of the damped EduBot's dominant gait
(:func:`~edubot_opt.continuation.curve.continue_curve`) is compared with a
small :func:`~edubot_opt.study.sweep.run_sweep` over a 4 x 4 grid around a
stretch of it: the sweep solves the gait at every grid point independently of
the curve (its own solves, warm-started from grid neighbours) and stores the
multipliers, from which a corner is stable when its spectral radius is < 1.

The grid lies between the PD curve's two ends on the leg-2 grazing boundary
(``(1119.78, 1.52025)`` and ``(1246.31, 1.49433)``, notebooks/two_parameter.py)
and below the grazing curve (``k1 = 1214.28`` at ``gamma = 1.5``, about
``-5600 * (gamma - 1.5)`` more at smaller gamma), so every corner is an orbit of
the one word ``TD1 TD2 MC2 MC1 LO1 LO2 TD2`` and the PD curve is the only
boundary in the grid.
"""

import numpy as np
import pytest
from edubot_opt_problems.edubot import EDUBOT, edubot_gait, edubot_model

from edubot_opt.continuation import BranchStatus, CurveOptions, continue_curve
from edubot_opt.study.sweep import GaitSpec, SweepOptions, SweepProblem, parse_grid, run_sweep

K1 = (1184.0, 1190.0, 1196.0, 1202.0)
GAMMA = (1.4985, 1.4995, 1.5005, 1.5015)
WORD = ("TD1", "TD2", "MC2", "MC1", "LO1", "LO2", "TD2")


@pytest.fixture(scope="module")
def pd_curve():
    """The PD curve across the grid's gamma range, with a point on every grid gamma."""
    system = edubot_model("damped")
    P = EDUBOT.resolve()
    # a gait near the PD (k1 = 1196.45 at gamma = 1.5), which the curve corrects onto it
    start = edubot_gait(system, {**P, "k1": 1196.0}, "dominant")
    halves = [continue_curve(start, "pd", "k1", "gamma", direction=d,
                             bounds={"gamma": (GAMMA[0], GAMMA[-1])}, at={"gamma": GAMMA},
                             options=CurveOptions(ds=0.02, ds_max=0.05))
              for d in (+1, -1)]
    for c in halves:
        assert c.status is BranchStatus.COMPLETED, c.message  # both reach the box's edge
    pts = sorted((p for c in halves for p in c.points), key=lambda p: p.param2)
    return P, np.array([p.param for p in pts]), np.array([p.param2 for p in pts]), pts


def _pd_k1(curve_k1, curve_gamma, gamma):
    """k1 of the curve at ``gamma`` (the curve is a graph over gamma here)."""
    assert np.all(np.diff(curve_gamma) >= 0)
    return float(np.interp(gamma, curve_gamma, curve_k1))


def test_pd_curve_points_are_on_the_stability_edge_of_the_gait(pd_curve):
    """Fast check: either side of a curve point, the re-solved gait is stable / unstable."""
    P, _, _, pts = pd_curve
    pt = next(p for p in pts if abs(p.param2 - 1.4995) < 1e-12)  # an `at` point
    assert pt.condition["multiplier"]["re"] == pytest.approx(-1.0, abs=1e-9)
    solver = pt.solution.solver
    rho = {}
    for dk in (-2.0, +2.0):
        s = solver.solve({**P, "k1": pt.param + dk, "gamma": pt.param2}, pt.w)
        assert s.success, s.message
        rho[dk] = s.floquet().spectral_radius
    # the critical multiplier moves through -1 at about 1.7e-3 per unit of k1 here, so 2 in
    # k1 moves it by ~3e-3, far above the curve's accuracy (its condition solved to 1e-12)
    # and the re-solves' (BVP tolerance 1e-12)
    assert rho[-2.0] < 1.0 < rho[+2.0]


# (the 16-point serial sweep: 2-11 s; the shared fixture is paid by the test above)
def test_pd_curve_follows_the_edges_of_the_sweep_stability_map(pd_curve):
    P, ck1, cg, _ = pd_curve
    problem = SweepProblem(edubot_model("damped"),
                           GaitSpec("dominant", finder="edubot_opt_problems.edubot:edubot_gait",
                                    first_event="TD1"),
                           preset="edubot")
    grid = [parse_grid("k1=" + ",".join(map(str, K1))),
            parse_grid("gamma=" + ",".join(map(str, GAMMA)))]
    ds = run_sweep(problem, grid, options=SweepOptions(backend="serial")).dataset
    words = [str(w) for w in ds.sequence_words.values]
    seq = np.array([[words[i] if i >= 0 else "" for i in row] for row in ds.sequence_id.values])
    assert np.all(seq == " ".join(WORD)), seq  # every corner is the one word's orbit
    mult = ds.multiplier_re.values + 1j * ds.multiplier_im.values
    rho = np.nanmax(np.abs(mult), axis=-1)
    stable = rho < 1.0
    # each corner on its side of the curve: stable iff k1 is below the curve's k1 at its
    # gamma. Every corner is at least 1 from the curve in k1, where the critical multiplier
    # is ~1.7e-3 from -1: far beyond the curve's and the sweep's 1e-12 solves (the curve's
    # k1 at a grid gamma is a curve point, placed there by `at`, not an interpolation)
    gap = np.array([[k - _pd_k1(ck1, cg, g) for g in GAMMA] for k in K1])
    assert np.min(np.abs(gap)) >= 1.0
    side = gap < 0
    np.testing.assert_array_equal(stable, side)
    crossed = 0
    for i in range(len(K1) - 1):
        for j in range(len(GAMMA) - 1):
            corners = stable[i:i + 2, j:j + 2]
            # the curve's k1 over the cell's gamma span: its points there (the `at` points
            # include both edges), so a polyline of them
            inside = (cg >= GAMMA[j]) & (cg <= GAMMA[j + 1])
            lo, hi = ck1[inside].min(), ck1[inside].max()
            crosses = hi >= K1[i] and lo <= K1[i + 1]
            changes = corners.any() and not corners.all()
            assert changes == crosses, (i, j, corners, lo, hi)
            crossed += crosses
    assert crossed >= 3  # the stretch is long enough to cross several cells
