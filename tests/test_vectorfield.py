"""Batched return maps and the touchdown vector fields (the paper's Figs. 4 and 5).

References: the simulator's adaptive return map (DOP853, rtol 1e-12), the
BVP fixed points (their own error estimates are ~1e-12), and closed forms (the
Appendix A spiral, the rimless wheel). Measured at the default step h = 4 ms
(``benchmarks/bench_vectorfield.py`` and the numbers in the comments):

* 300 random states near each fixed point: max |batch - adaptive| = 3.2e-11
  (damped) and 1.5e-11 (conservative); the adaptive map at rtol 1e-12 itself is
  off by ~1.4e-11 (against rtol 1e-14 and against the batch map at h = 1 ms,
  which agree to 5e-13), so the batch error at h = 4 ms is ~1.3e-11;
* the three 30 x 30 fields (damped on hd = hd* and hd = -0.59, conservative at
  E0) against the adaptive map with max_step 1 ms: no ok-mask mismatch, max
  difference 3.9e-11;
* the arrow at the BVP fixed point: 9.2e-12 (damped), 6.7e-13 (conservative).
"""

import math

import numpy as np
import pytest
from edubot_opt_problems.bouncing_ball import (
    BOUNCING_BALL,
    bouncing_ball_model,
    period_one_multipliers,
    period_one_orbit,
)
from edubot_opt_problems.edubot import EDUBOT, default_energy, edubot_model, hd_at_energy
from edubot_opt_problems.rimless_wheel import (
    RIMLESS_WHEEL,
    fixed_point_pre,
    rimless_multiplier,
    rimless_wheel_model,
)
from edubot_opt_problems.spiral import spiral_model, spiral_multiplier

from edubot_opt.core.errors import ModelError, OptionError
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.sim.batch import BatchReturnMap, BatchStatus
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions
from edubot_opt.study.vectorfield import FixedPointMark, plot_vector_field, vector_field

P = EDUBOT.resolve()
HI = SimOptions(rtol=1e-12, atol=1e-14, t_max=1.0)
Q_DAMPED = [-0.32, 0.02, -0.77]
Q_CONSERVATIVE = [-0.4235, 0.105, -1.366]
CONSERVATIVE_WORD = "TD1 TD2 LO1 LO2 TD2"
#: batch map accuracy near the gaits: 3x the measured 3.2e-11 (which includes the
#: reference's own ~1.4e-11)
MAP_TOL = 1e-10
#: "the vector-field arrow at the fixed point is shorter than the solver tolerance"
ARROW_TOL = 1e-9


@pytest.fixture(scope="module")
def damped():
    sysm = edubot_model("damped")
    gait = solve_gait(sysm, P, Q_DAMPED)
    assert gait.success, gait.message
    return sysm, gait, BatchReturnMap(sysm, P)


@pytest.fixture(scope="module")
def conservative():
    sysm = edubot_model("conservative")
    e0 = default_energy(P)
    gait = solve_gait(sysm, P, Q_CONSERVATIVE, sequence=CONSERVATIVE_WORD, energy=e0)
    assert gait.success, gait.message
    return sysm, gait, e0, BatchReturnMap(sysm, P)


def random_states(center, n, seed):
    rng = np.random.default_rng(seed)
    return np.asarray(center) + rng.uniform(-1, 1, size=(n, 3)) * [0.05, 0.03, 0.3]


@pytest.mark.parametrize("which", ["damped", "conservative"])
def test_batch_map_agrees_with_the_adaptive_return_map(which, damped, conservative):
    sysm, gait, bm = (damped if which == "damped" else conservative[:2] + conservative[3:])
    Q = random_states(gait.q0, 40, seed=7)
    r = bm.evaluate(Q)
    rm = ReturnMap(sysm, P, options=HI)
    ref = [rm.evaluate(q) for q in Q]
    assert all(e.success for e in ref)
    assert r.ok.all() and (r.status == BatchStatus.RETURNED).all()
    R = np.array([e.q for e in ref])
    assert np.max(np.abs(r.q - R)) <= MAP_TOL
    np.testing.assert_allclose(r.time, [e.time for e in ref], rtol=0, atol=1e-11)
    # same event count (the start event included) and the mirrored pre-event mode
    assert r.n_events.tolist() == [len(e.events) for e in ref]
    assert set(r.mode) == {e.mode for e in ref}
    # the (n, d) -> ((n, d), (n,)) call
    Qn, ok = bm(Q)
    assert Qn.shape == Q.shape and ok.shape == (len(Q),) and ok.dtype == bool


def test_arrow_at_the_damped_bvp_fixed_point_is_below_solver_tolerance(damped):
    sysm, gait, bm = damped
    q_next, ok = bm(gait.q0[None])
    assert ok[0]
    assert np.max(np.abs(q_next[0] - gait.q0)) <= ARROW_TOL  # measured 9.2e-12
    # and on a field: a 3 x 3 mesh centred on the gait, on its hd slice
    d_th, d_thd = 1e-3, 1e-2
    vf = vector_field(sysm, P, slice_value=gait.q0[0], n=3, batch=bm,
                      y_range=(gait.q0[1] - d_th, gait.q0[1] + d_th),
                      x_range=(gait.q0[2] - d_thd, gait.q0[2] + d_thd))
    assert vf.ok.all()
    assert vf.length[1, 1] <= ARROW_TOL
    # the neighbours move (the map is not the identity): their arrows are much longer
    assert np.min(np.delete(vf.length.ravel(), 4)) > 1e3 * vf.length[1, 1]


def test_arrow_at_the_conservative_bvp_fixed_point_is_below_solver_tolerance(conservative):
    sysm, gait, e0, bm = conservative
    vf = vector_field(sysm, P, energy=e0, n=3, batch=bm, from_energy=hd_at_energy,
                      y_range=(gait.q0[1] - 1e-3, gait.q0[1] + 1e-3),
                      x_range=(gait.q0[2] - 1e-2, gait.q0[2] + 1e-2))
    # the start hd of the centre comes from the energy and matches the gait's: E(z0) = E0 is
    # a BVP row held to 1e-12, so hd differs by <= 1e-12 / |dE/dhd| = 1e-12 / (M |hd|) = 7e-13
    assert vf.Z[1, 1] == pytest.approx(gait.q0[0], abs=1e-12)
    assert vf.length[1, 1] <= ARROW_TOL  # measured 6.7e-13
    # the energy level: every start state has energy E0 (hd < 0)
    assert np.all(vf.Z < 0)
    th, thd, hd = vf.Y[0, 2], vf.X[0, 2], vf.Z[0, 2]
    assert hd == hd_at_energy(sysm, P, th, thd, e0)


def test_roll_over_and_no_return_are_flagged_not_ok(damped):
    sysm, _, _ = damped
    Q = np.array([
        [-0.3, 0.1, 40.0],  # rolls over in the air
        [-3.5, 0.0, 0.0],  # the body hits the ground
        [3.0, 0.05, 0.0],  # lifts off the section upwards: no touchdown within 0.5 s
        [-0.3, 0.02, -0.77],  # returns
    ])
    bm = BatchReturnMap(sysm, P, t_max=0.5)
    r = bm.evaluate(Q)
    assert r.ok.tolist() == [False, False, False, True]
    assert r.status.tolist() == [BatchStatus.TERMINAL, BatchStatus.TERMINAL,
                                 BatchStatus.TIME_LIMIT, BatchStatus.RETURNED]
    assert r.terminal[:2] == ("roll_over", "body_ground")
    assert r.rolled_over.tolist() == [True, True, False, False]
    assert r.no_return.tolist() == [False, False, True, False]
    assert np.isnan(r.q[:3]).all() and np.isnan(r.time[:3]).all()
    # the simulator agrees on every outcome, and on the time of the terminal events
    rm = ReturnMap(sysm, P, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=0.5))
    ref = [rm.evaluate(q) for q in Q]
    assert [e.success for e in ref] == r.ok.tolist()
    assert "rolled over" in ref[0].message and "hit the ground" in ref[1].message
    assert "time limit" in ref[2].message
    for k in (0, 1):
        assert r.t_end[k] == pytest.approx(ref[k].simulation.events[-1].time, abs=1e-10)
    # a field over a range with roll-overs: those grid points are not ok
    vf = vector_field(sysm, P, slice_value=-0.3, y_range=(0.05, 0.1), x_range=(20.0, 40.0),
                      n=(2, 3), t_max=0.5)
    assert vf.shape == (2, 3)
    assert (~vf.ok).any() and vf.ok.any()
    assert np.all(vf.rolled_over | vf.no_return | vf.ok)
    assert np.isnan(vf.Y_next[~vf.ok]).all()


def test_plot_writes_a_png_with_the_scale_and_the_stability(damped, conservative, tmp_path,
                                                             monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    sysm, gait, bm = damped
    vf = vector_field(sysm, P, slice_value=-0.59, n=6, batch=bm)
    fig = plot_vector_field(vf, fixed_points=[gait])
    out = tmp_path / "damped.png"
    fig.savefig(out)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    ax = fig.axes[0]
    texts = [t.get_text() for t in ax.texts] + [ax.get_title()]
    assert any("arrows scaled by 1/10" in t for t in texts)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    rho = gait.floquet().spectral_radius
    assert rho < 1
    assert any("stable" in t and f"{rho:.4g}" in t and "off this slice" in t for t in legend)
    # the fixed point is filled (stable)
    marker = [ln for ln in ax.get_lines() if ln.get_label().startswith("BVP gait")][0]
    assert marker.get_markerfacecolor() != "none"

    sysm_c, gait_c, e0, bm_c = conservative
    vfc = vector_field(sysm_c, P, energy=e0, n=5, batch=bm_c, from_energy=hd_at_energy)
    fig = plot_vector_field(vfc, fixed_points=[gait_c, FixedPointMark(gait_c.q0, 1.5, "mark")])
    fig.savefig(tmp_path / "conservative.png")
    assert (tmp_path / "conservative.png").stat().st_size > 10_000
    ax = fig.axes[0]
    assert "arrows scaled by 1/20" in ax.get_title()
    marker = [ln for ln in ax.get_lines() if ln.get_label().startswith("BVP gait")][0]
    assert marker.get_markerfacecolor() == "none"  # unstable: hollow
    assert "unstable" in marker.get_label()


def test_batch_map_on_other_models_matches_closed_forms():
    # Appendix A spiral: a self-transition with the identity reset (must not refire)
    sigma, omega = -0.1, 1.0
    bm = BatchReturnMap(spiral_model(), {"sigma": sigma, "omega": omega}, h=0.05, t_max=8.0)
    r = bm.evaluate(np.array([[0.5], [2.0]]))
    # order-8 fixed steps of h omega = 0.05: truncation ~1e-16 per step over 126 steps, the
    # event by Newton on the step to rounding (measured 1.5e-14 and 0 relative)
    np.testing.assert_allclose(r.q.ravel(), spiral_multiplier(sigma, omega) * np.array([0.5, 2]),
                               rtol=1e-12)
    np.testing.assert_allclose(r.time, 2 * math.pi / omega, rtol=1e-12)
    # rimless wheel: reset at the collision, fixed point and multiplier in closed form
    p = RIMLESS_WHEEL.resolve()
    q = fixed_point_pre(p)
    bm = BatchReturnMap(rimless_wheel_model(), p, h=0.01, t_max=5.0)
    r = bm.evaluate(np.array([[q], [q * (1 + 1e-4)], [0.3 * q]]))
    assert r.q[0, 0] == pytest.approx(q, rel=1e-11)
    assert (r.q[1, 0] - q) / (1e-4 * q) == pytest.approx(rimless_multiplier(p), rel=1e-3)
    assert not r.ok[2] and r.terminal[2] == "fall_back"


def test_options_are_validated(damped):
    sysm, _, bm = damped
    with pytest.raises(OptionError, match="h"):
        BatchReturnMap(sysm, P, h=0.0)
    with pytest.raises(OptionError, match="method"):
        BatchReturnMap(sysm, P, method="euler")
    with pytest.raises(OptionError, match="exactly one"):
        vector_field(sysm, P, batch=bm)
    with pytest.raises(OptionError, match="exactly one"):
        vector_field(sysm, P, slice_value=-0.3, energy=4.0, batch=bm)
    with pytest.raises(ModelError, match=r"\(n, 3\)"):
        bm.evaluate(np.zeros((2, 2)))
    with pytest.raises(ModelError, match="chart"):
        vector_field(spiral_model(), {}, slice_value=0.1)


def test_vector_field_of_another_model_labels_its_own_chart(monkeypatch):
    """The bouncing ball (chart (phi, v), no EduBot anywhere): the field and its labels."""
    monkeypatch.setenv("MPLBACKEND", "Agg")
    p = BOUNCING_BALL.resolve()
    q = period_one_orbit(p)  # closed form
    vf = vector_field(bouncing_ball_model(), p, n=3, y_range=(q[0] - 1e-3, q[0] + 1e-3),
                      x_range=(q[1] - 1e-3, q[1] + 1e-3))
    assert vf.kind == "plane" and vf.Z is None and vf.chart_names == ("phi", "v")
    assert vf.chart_units == ("rad", "m/s")
    assert vf.ok[1, 1] and vf.length[1, 1] <= ARROW_TOL  # measured 1.8e-15
    rho = float(np.max(np.abs(period_one_multipliers(p))))
    fig = plot_vector_field(vf, fixed_points=[(q, rho, "closed form")])
    ax = fig.axes[0]
    assert ax.get_xlabel() == "v [m/s]" and ax.get_ylabel() == "phi [rad]"
    assert "hd" not in ax.get_title() and "touchdown" not in ax.get_xlabel()
    assert ax.get_title().count("arrows scaled by 1/10") == 1
    with pytest.raises(OptionError, match="neither"):
        vector_field(bouncing_ball_model(), p, slice_value=0.1, n=2)


def test_energy_level_needs_the_callers_function(conservative):
    sysm, _, e0, bm = conservative
    with pytest.raises(OptionError, match="from_energy"):
        vector_field(sysm, P, energy=e0, n=2, batch=bm)


def test_slice_plot_marks_fixed_points_off_the_slice_as_projections(damped, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    sysm, gait, bm = damped
    vf = vector_field(sysm, P, slice_value=-0.59, n=3, batch=bm)
    ax = plot_vector_field(vf, fixed_points=[gait]).axes[0]
    (label,) = [t.get_text() for t in ax.get_legend().get_texts() if "BVP" in t.get_text()]
    assert f"projection, hd* = {gait.q0[0]:.4g} m/s" in label
    assert ax.get_xlabel() == "thd [rad/s]" and ax.get_ylabel() == "th [rad]"
    # the scale is stated once, in the title only
    assert sum("arrows scaled" in t.get_text() for t in ax.texts) == 0


@pytest.mark.slow
def test_compiled_map_equals_the_virtual_machine(damped, tmp_path, monkeypatch):
    """Generated C (``compile=True``) gives the same numbers; ~25 s to compile."""
    monkeypatch.setenv("EDUBOT_OPT_CACHE", str(tmp_path))
    sysm, gait, bm = damped
    bc = BatchReturnMap(sysm, P, compile=True)
    assert bc.library is not None and bc.library.exists()
    Q = random_states(gait.q0, 50, seed=3)
    a, b = bm.evaluate(Q), bc.evaluate(Q)
    assert np.array_equal(a.ok, b.ok)
    # the same expression graph in the same IEEE operations (cc -O2 on x86-64 emits no fused
    # multiply-adds): measured 0. Where cc contracts a*b+c (aarch64) the two differ by
    # rounding accumulated over the ~100 steps of a return
    assert np.max(np.abs(a.q - b.q)) <= 1e-13
    # a second build loads the cached library without compiling
    again = BatchReturnMap(sysm, P, compile=True)
    assert again.library == bc.library and again.compile_time == 0.0
