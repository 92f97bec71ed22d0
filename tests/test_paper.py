"""Paper-reproduction helpers: settling classifier, perturbation runs, figures, claims table."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from edubot_opt_problems.edubot import edubot_model

from edubot_opt.paper.analysis import (
    DOMINANT_SEED,
    GaitFinder,
    GaitRecord,
    GaitTrajectory,
    PaperResults,
    PerturbationResult,
    RollSweep,
    Settling,
    canonical_chart,
    classify_settling,
    evaluate_claims,
    gait_kind,
    gait_trajectory,
    perturbation_experiment,
    preset_params,
    roll_trend,
    settled_period,
)
from edubot_opt.paper.figures import (
    load_table1,
    make_figures,
    plot_leg_forces,
    plot_perturbations,
    plot_roll_height,
    plot_roll_vs_k1,
    plot_table1_comparison,
    plot_touchdown_state,
    summary_markdown,
)
from edubot_opt.sim.simulate import SimOptions, simulate
from edubot_opt.viz.branch import save_figure

A = np.array([-0.32, 0.02, -0.77])
B = np.array([-0.30, -0.03, 0.60])
FPS = {"dominant": A, "suppressed": B}
DOMINANT_WORD = "TD1 TD2 MC2 MC1 LO1 LO2 TD2"
#: the edubot preset's dominant fixed point (BVP, to ~1e-8; problems/edubot.py's GAIT_SEEDS note)
EDUBOT_DOMINANT_Q = (-0.32151403, 0.01986953, -0.77409563)


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def damped():
    return edubot_model("damped")


@pytest.fixture(scope="module")
def params():
    return preset_params("edubot", {"k1": 1000.0, "k2": 2000.0})


@pytest.fixture(scope="module")
def dominant(damped, params):
    sol = GaitFinder(damped).solve(params, DOMINANT_SEED, sequence=DOMINANT_WORD)
    assert sol is not None and sol.success, sol.message if sol else "no return"
    return sol


# ------------------------------------------------------------------ synthetic data
def _approach(target, n=20, rate=0.5, start=None, seed=0):
    """Touchdowns ``z_k = target + rate^k d`` (converging for rate < 1)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=3) if start is None else np.asarray(start) - target
    return np.array([target + rate**k * d for k in range(n)])


def _trajectory(label="k1 = 1000 N/m", k1=1000.0, n_half=6, T=0.23):
    t = np.linspace(0.0, n_half * T, 60 * n_half + 1)
    th = 0.2 * np.sin(2 * np.pi * t / (2 * T))
    h = 0.09 + 0.01 * np.cos(2 * np.pi * t / T)
    middle = np.clip(60 * np.sin(2 * np.pi * t / T), 0, None)
    front = middle / 3
    tds = np.arange(n_half + 1) * T
    names = ("front", "middle", "back")
    phases = [(names[j % 3], tds[j], tds[j + 1]) for j in range(n_half)]
    plate = np.where((t // T) % 3 == 1, middle, front)
    return GaitTrajectory(label, {"k1": k1, "k2": 2000.0}, t, h, th, middle, front, front,
                          plate, phases, tds)


def _record(name, k1, roll_deg, stable=True, found=True, seq=("TD1", "TD2", "LO1", "TD2"),
            rho=0.8):
    p = {"k1": float(k1), "k2": 2000.0}
    if not found:
        return GaitRecord.missing(name, p, "not found (synthetic)")
    return GaitRecord(name, p, True, "synthetic", np.array([-0.3, 0.01 * k1 / 1000, -0.7]),
                      tuple(seq), np.array([rho, 0.1]), rho, stable, math.radians(roll_deg))


def _sweep(rolls, k0=1000.0, step=100.0, stable=True):
    recs = [_record("dominant", k0 + i * step, r, stable) for i, r in enumerate(rolls)]
    return RollSweep("k1", recs, "synthetic")


def _run(labels, fixed_points=FPS, k1=1000.0, status="completed"):
    """A perturbation result whose stretches settled as ``labels`` say."""
    n = 60
    t = np.linspace(0.0, 14.0, 600)
    x = np.column_stack([0.1 + 0 * t, 0 * t, 0.1 * np.sin(7 * t), 0 * t])
    chart = np.tile(A, (n, 1))
    segs = [Settling(lab, {k: 0.01 if k == lab else 1.0 for k in fixed_points},
                     1 if lab in fixed_points else None, "synthetic") for lab in labels]
    return PerturbationResult(
        {"k1": k1, "k2": 2000.0}, A.copy(), dict(fixed_points), ((0.2, -2.0), (-0.4, -4.0)),
        (20, 40), t, x, ("h", "hd", "th", "thd"), np.linspace(0.2, 13.8, n),
        np.zeros((n, 4)), chart, [1, 2] * (n // 2), ["k1"] * n, [4.6, 9.2], segs, status,
        "synthetic")


def _results(**changes) -> PaperResults:
    base = dict(
        preset="edubot", params=preset_params("edubot", {"k1": 1000.0, "k2": 2000.0}),
        quick=True,
        conservative=dataclasses.replace(_record("conservative", 1000, 15.5, stable=False,
                                                 rho=1.3369), multipliers=np.array([-1.3369,
                                                                                    -0.748])),
        gaits={"dominant": _record("dominant", 1000, 12.2),
               "suppressed": _record("suppressed", 1000, 0, found=False)},
        sweep=_sweep([12.2, 11.0, 9.5, 8.0]),
        trajectories={1000.0: _trajectory(), 1300.0: _trajectory("k1 = 1300 N/m", 1300.0)},
        perturbations={1000.0: _run(["dominant"] * 3),
                       1500.0: _run(["dominant", "suppressed", "dominant"], k1=1500.0)},
        gaits_at={},
    )
    base.update(changes)
    return PaperResults(**base)


# ------------------------------------------------------------------ classifier (pure)
def test_classify_converging_to_each_fixed_point():
    for name, q in FPS.items():
        s = classify_settling(_approach(q), FPS, tol=0.05)
        assert s.label == name
        assert s.period == 1
        assert s.distances[name] < 1e-4
    # the distance is the largest Euclidean distance over the window
    z = _approach(A, n=12, rate=0.7)
    s = classify_settling(z, FPS, tol=1.0, window=4)
    assert s.distances["dominant"] == pytest.approx(
        max(np.linalg.norm(z[k] - A) for k in range(8, 12)), rel=1e-12)
    assert s.distances["suppressed"] == pytest.approx(
        max(np.linalg.norm(z[k] - B) for k in range(8, 12)), rel=1e-12)


def test_classify_diverging_and_not_near_any():
    s = classify_settling(_approach(A, rate=1.3), FPS, tol=0.05)
    assert s.label == "other"
    assert s.period is None
    # converging, but to a point that is neither fixed point
    C = np.array([-0.2, 0.0, 0.0])
    s = classify_settling(_approach(C), FPS, tol=0.05)
    assert s.label == "other" and s.period == 1
    assert classify_settling(_approach(A), {}, tol=0.05).label == "other"


def test_classify_period_two_orbit():
    P, Q = np.array([-0.25, 0.011, -0.057]), np.array([-0.177, -0.053, -1.09])
    z = np.array([P if k % 2 == 0 else Q for k in range(20)])
    s = classify_settling(z, FPS, tol=0.05)
    assert s.label == "other" and s.period == 2
    assert settled_period(np.array([P, Q, A] * 5), 1e-9, window=5) == 3


def test_classify_switching_between_gaits():
    """Stretches between kicks: A, then B after the first kick, then A again."""
    stretches = [_approach(A, seed=1), _approach(B, seed=2), _approach(A, seed=3)]
    labels = [classify_settling(z, FPS, tol=0.05).label for z in stretches]
    assert labels == ["dominant", "suppressed", "dominant"]


def test_classify_stopped_runs_and_bad_input():
    assert classify_settling(_approach(A), FPS, stopped=True).label == "none"
    assert classify_settling(_approach(A)[:3], FPS, window=5).label == "none"
    z = _approach(A)
    z[-1, 1] = np.nan
    assert classify_settling(z, FPS).label == "none"
    with pytest.raises(ValueError, match="2-d array"):
        classify_settling(np.zeros(5), FPS)
    with pytest.raises(ValueError, match="window"):
        classify_settling(_approach(A), FPS, window=0)


def test_roll_trend():
    k = np.array([1000.0, 1100.0, 1200.0, 1300.0])
    tr = roll_trend(k, 20.0 - 0.01 * k)
    assert tr.slope == pytest.approx(-0.01, rel=1e-9)
    assert tr.monotone and tr.n == 4 and tr.k_range == (1000.0, 1300.0)
    tr = roll_trend(k, [12.2, 12.4, 9.1, 10.3])
    assert tr.slope < 0 and not tr.monotone
    assert [(a, b) for a, b, _, _ in tr.rises] == [(1000.0, 1100.0), (1200.0, 1300.0)]
    assert roll_trend([], []).n == 0


# ------------------------------------------------------------------ model-based (fast)
def test_gait_kind(damped):
    assert gait_kind(damped, DOMINANT_WORD.split()) == "dominant"
    assert gait_kind(damped, "TD2 TD1 MC1 MC2 LO2 LO1 TD1".split()) == "suppressed"


def test_perturbation_experiment_applies_kicks_in_the_physical_frame(damped, params, dominant):
    kicks = ((0.2, -2.0), (-0.4, -4.0))
    run = perturbation_experiment(damped, params, dominant.q0, {"dominant": dominant.q0},
                                  touchdowns=24, kick_at=(8, 16), kicks=kicks, window=4)
    assert run.status == "completed"
    assert len(run.touchdown_times) == 24
    assert run.perturbation_times == [run.touchdown_times[7], run.touchdown_times[15]]
    # before the first kick the run sits on the BVP fixed point
    assert run.segments[0].label == "dominant"
    assert run.segments[0].distances["dominant"] < 1e-7
    # mirrored touchdowns alternate physical legs on the dominant gait, always on k1
    assert run.touchdown_springs[:8] == ["k1"] * 8
    assert run.touchdown_legs[:4] == [2, 1, 2, 1]
    # independent reconstruction: kick the 8th touchdown state by hand and simulate on
    p = damped.param_vector(params)
    x = run.touchdown_states[7].copy()
    x[1] += kicks[0][0]
    x[3] += kicks[0][1]
    mode = "A:air/air" if run.touchdown_legs[7] == 1 else "B:air/air"
    r = simulate(damped, x, mode, p, section_crossings=1,
                 options=SimOptions(rtol=1e-10, atol=1e-12, t_max=10.0))
    ev = r.section_events[-1]
    assert np.allclose(ev.state_before, run.touchdown_states[8], atol=1e-7)
    assert np.allclose(canonical_chart(damped, p, ev), run.touchdown_chart[8], atol=1e-7)
    assert len(run.segments) == 3 and len(run.t) == len(run.x)
    # the stretch's kind is read off the recorded landing springs of its window
    assert run.segments[0].lands_first == "soft" and run.kinds[0] == "dominant"
    for sgl in run.segments:
        if sgl.label == "dominant":
            assert sgl.lands_first == "soft"


def _kinded(labels, lands):
    run = _run(labels)
    run.segments = [dataclasses.replace(s, lands_first=k) for s, k in zip(run.segments, lands,
                                                                           strict=True)]
    return run


def test_claim_v_names_the_orbit_a_kick_settles_onto():
    """A stretch is the dominant or suppressed gait only on its period-one fixed point.

    Until wave 4 a stretch on another orbit landing on the same spring (a period-two
    one, say) counted as that gait: issue 15 asks to name what the system switches to
    instead and never to call a period-two orbit the dominant gait, so the two cases
    below that used to hold now fail, with the orbit named in the evidence.
    """
    res = _results()
    # after the second kick an orbit that is no stored fixed point, landing soft leg first:
    # not the dominant gait again, so no rejection; the evidence names it
    other_soft = _kinded(["dominant", "dominant", "other"], ["soft"] * 3)
    other_soft.segments[2] = dataclasses.replace(other_soft.segments[2], period=2)
    claim = _claim_v(dataclasses.replace(res, perturbations={**res.perturbations,
                                                             1000.0: other_soft}))
    assert claim.verdict == "fails"
    assert "kick 2: the dominant gait (period one, soft leg first) -> a period-2 orbit (soft " \
        "leg first)" in claim.evidence
    # a period-two orbit landing stiff first at 1500 is not the suppressed gait: no switch
    # between the paper's gaits, and the verdict says what the system switched to
    stiff = _kinded(["dominant", "other", "dominant"], ["soft", "stiff", "soft"])
    stiff.segments[1] = dataclasses.replace(stiff.segments[1], period=2)
    stiff.params["k1"] = 1500.0
    claim = _claim_v(dataclasses.replace(res, perturbations={**res.perturbations,
                                                             1500.0: stiff}))
    assert claim.verdict == "fails"
    head = claim.evidence.split("\n")[0]
    assert "switching at 1500: fails (kick 1: the dominant gait (period one, soft leg first) " \
        "-> a period-2 orbit (stiff leg first)" in head
    # a switch between the two fixed points themselves holds
    both = _kinded(["dominant", "suppressed", "dominant"], ["soft", "stiff", "soft"])
    both.params["k1"] = 1500.0
    assert _verdicts(dataclasses.replace(res, perturbations={**res.perturbations,
                                                             1500.0: both}))["v"] == "holds"
    # an orbit alternating the landing spring is neither gait: no switch
    alt = _kinded(["dominant", "other", "other"], ["soft", "alternating", "alternating"])
    no_sw = {**res.perturbations, 1500.0: alt}
    assert _verdicts(dataclasses.replace(res, perturbations=no_sw))["v"] == "fails"
    # at 1000 a kick onto the stiff-first kind is no rejection
    to_stiff = {**res.perturbations,
                1000.0: _kinded(["dominant", "other", "dominant"], ["soft", "stiff", "soft"])}
    assert _verdicts(dataclasses.replace(res, perturbations=to_stiff))["v"] == "fails"
    # with only one named gait at 1500 the head says which one is missing
    one = _run(["suppressed", "suppressed", "other"], fixed_points={"suppressed": A},
               k1=1500.0)
    claim = _claim_v(dataclasses.replace(res, perturbations={**res.perturbations, 1500.0: one}))
    assert claim.verdict == "fails" and "no dominant period-one gait found at k1 = 1500" in \
        claim.evidence.split("\n")[0]


def _claim_v(results):
    return next(c for c in evaluate_claims(results) if c.key == "v")


def test_perturbation_experiment_rejects_bad_schedules(damped, params):
    with pytest.raises(ValueError, match="kick_at"):
        perturbation_experiment(damped, params, DOMINANT_SEED, {}, touchdowns=10,
                                kick_at=(5, 12))
    with pytest.raises(ValueError, match="entries"):
        perturbation_experiment(damped, params, DOMINANT_SEED, {}, kick_at=(5,),
                                kicks=((0.1, 0.1), (0.2, 0.2)))


def test_gait_trajectory_force_attribution(dominant, params):
    """The middle-leg force repeats every half-stride (the springs swap sides)."""
    tr = gait_trajectory(dominant, half_strides=3, params=params, max_step=5e-4)
    T = dominant.period
    assert np.allclose(np.diff(tr.touchdown_times), T, rtol=1e-6)
    # force balance: the three legs carry what the two model springs carry
    res = dominant.simulate(3, SimOptions(rtol=1e-10, atol=1e-12, t_max=10.0, max_step=5e-4))
    assert np.allclose(tr.middle + tr.front + tr.back, res.outputs["F1"] + res.outputs["F2"])
    # compare half-strides 0 and 1 away from the event instants
    ts = np.linspace(0.0, T, 401)[5:-5]
    ev = np.array([e.time for e in res.events if e.time <= res.t[0] + T]) - res.t[0]
    ts = ts[np.min(np.abs(ts[:, None] - ev[None, :]), axis=1) > 2e-3]

    def at(y, t):
        return np.interp(t, tr.t, y)

    assert np.max(np.abs(at(tr.middle, ts) - at(tr.middle, ts + T))) < 0.05
    assert np.max(np.abs(at(tr.front, ts) - at(tr.front, ts + T))) < 0.05
    assert np.max(tr.middle) > 1.5 * np.max(tr.front)  # the single middle leg carries more
    # the force plate: front and back strikes identical, the middle strike is the middle leg
    assert [name for name, _, _ in tr.plate_phases] == ["front", "middle", "back"]
    assert np.max(np.abs(at(tr.plate, ts) - at(tr.plate, ts + 2 * T))) < 0.05
    assert np.max(np.abs(at(tr.plate, ts + T) - at(tr.middle, ts + T))) < 1e-9


def test_record_roll_matches_orbit_measures(dominant, params):
    from edubot_opt.continuation.engine import orbit_measures

    rec = GaitRecord.from_solution("dominant", dominant, params)
    assert rec.stable and rec.spectral_radius == pytest.approx(0.7964, abs=1e-3)
    assert rec.max_abs_th == pytest.approx(orbit_measures(dominant)["max_abs_th"], abs=2e-5)
    assert rec.max_roll_deg < 15.0


# ------------------------------------------------------------------ figures
def _check_written(fig, tmp_path, stem, formats=("png",)):
    paths = save_figure(fig, tmp_path / stem, formats=formats, dpi=50)
    assert [p.suffix for p in paths] == [f".{f}" for f in formats]
    for p in paths:
        assert p.stat().st_size > 1000
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if "pdf" in formats:
        assert paths[1].read_bytes()[:5] == b"%PDF-"


def test_figure_functions_write_files(tmp_path):
    tr = _trajectory()
    res = _results()
    table = load_table1()
    _check_written(plot_roll_height([tr, _trajectory("other")], ["a", "b"]), tmp_path, "f3",
                   formats=("png", "pdf"))
    _check_written(plot_perturbations(res.perturbations), tmp_path, "f6")
    _check_written(plot_roll_vs_k1(res.trajectories, res.sweep), tmp_path, "f8")
    _check_written(plot_touchdown_state(res.sweep), tmp_path, "f7")
    _check_written(plot_leg_forces([tr, _trajectory("k1 = 1300 N/m", 1300.0)]), tmp_path, "f9")
    _check_written(plot_table1_comparison(res.sweep, table, 2000.0), tmp_path, "t1")
    # nothing found: the figures say so instead of failing
    empty = RollSweep("k1", [_record("dominant", 1000, 0, found=False)], "none")
    _check_written(plot_roll_vs_k1({}, empty), tmp_path, "e8")
    _check_written(plot_touchdown_state(empty), tmp_path, "e7")
    _check_written(plot_leg_forces([]), tmp_path, "e9")
    _check_written(plot_perturbations({}), tmp_path, "e6")
    _check_written(plot_roll_height([]), tmp_path, "e3")
    assert not list(tmp_path.glob("*.tmp"))  # atomic writes leave no temporary files


def _axis_labels(fig):
    return [t for ax in fig.axes for t in (ax.get_xlabel(), ax.get_ylabel()) if t]


def test_figures_label_axes_as_name_unit_with_roll_in_rad():
    tr = _trajectory()
    res = _results()
    figs = [plot_roll_height([tr]), plot_perturbations(res.perturbations),
            plot_roll_vs_k1(res.trajectories, res.sweep), plot_touchdown_state(res.sweep),
            plot_leg_forces([tr]), plot_table1_comparison(res.sweep, load_table1(), 2000.0)]
    labels = [lab for f in figs for lab in _axis_labels(f)]
    assert labels and not any("deg" in lab or "(" in lab for lab in labels), labels
    assert "roll th [rad]" in labels and "k1 [N/m]" in labels
    # roll is plotted in rad: the synthetic trajectory's 0.2 rad amplitude, not 11.5 deg
    (line,) = figs[0].axes[0].get_lines()[:1]
    assert max(line.get_ydata()) == pytest.approx(0.2, rel=1e-3)
    # legends of the time plots sit outside the data (right of the axes, or above)
    ax = figs[4].axes[0]
    assert ax.get_legend().get_bbox_to_anchor().x0 >= ax.bbox.x1 - 1
    assert figs[0].legends and figs[0].axes[0].get_legend() is None


def test_negative_forces_are_explained_not_hidden():
    tr = _trajectory()
    tr.middle[5] = -3.25  # a damper pull before a rest-length liftoff
    fig = plot_leg_forces([tr])
    notes = [t.get_text() for t in fig.axes[0].texts]
    assert any("min -3.2 N" in t and "rest-length liftoff" in t for t in notes)
    assert min(fig.axes[0].get_lines()[0].get_ydata()) == -3.25  # drawn as computed
    assert not [t for t in plot_leg_forces([_trajectory()]).axes[0].texts
                if "liftoff" in t.get_text()]


def test_summary_tables_have_units_and_readable_evidence(tmp_path):
    res = _results()
    claims = evaluate_claims(res)
    text = summary_markdown(res, claims, {}, tmp_path)
    assert "| name | value | unit | source |" in text
    assert "| k1 | 1000 | N/m |" in text and "| J | " in text and " | kg m^2 | " in text
    assert "| gamma | 1.5 | 1 |" in text
    # claim (v): a short table cell and its runs as a sub-list
    row = next(line for line in text.splitlines() if line.startswith("| v |"))
    assert "(details: [claim (v)](#evidence-of-claim-v))" in row and len(row) < 600
    sec = text.split("### Evidence of claim (v)")[1].split("\n## ")[0]
    items = [line for line in sec.splitlines() if line.lstrip().startswith("- ")]
    assert items[0].startswith("- kicks at touchdowns 20, 40: rejection holds")
    assert any(line.startswith("  - k1 = 1000") for line in items)
    # the stretch names its orbit (issue 15: "the dominant gait" only on its fixed point)
    assert any(line.startswith("    - before the kicks: the dominant gait (period one")
               for line in items)
    # claim (iii) in rad, with the paper's wording quoted
    assert "0.262 rad (the paper: \"15 degrees\"" in claims[2].statement
    assert "deg" not in claims[2].evidence and "deg" not in claims[3].evidence


def test_real_figures_from_a_solved_gait(tmp_path, dominant, params):
    tr = gait_trajectory(dominant, half_strides=6, params=params)
    _check_written(plot_roll_height(tr), tmp_path, "f3")
    _check_written(plot_leg_forces([tr]), tmp_path, "f9")


def test_table1_values():
    t = load_table1()
    assert t.k1.tolist() == [300.0, 450.0, 600.0]
    assert t.roll_deg.tolist() == [4.1, 2.5, 1.9]
    assert t.plus_minus_deg.tolist() == [0.4, 0.6, 0.5]
    assert t.n_samples.tolist() == [42, 42, 68]


# ------------------------------------------------------------------ claims
def _verdicts(results):
    return {c.key: c.verdict for c in evaluate_claims(results)}


def test_claims_are_computed_from_results():
    res = _results()
    v = _verdicts(res)
    assert v == {"i": "holds", "ii": "undetermined", "iii": "holds", "iv": "holds",
                 "v": "holds"}
    claims = evaluate_claims(res)
    # roll in rad: the record's 12.2 deg is 0.2129 rad
    assert "1.3369" in claims[0].evidence and f"{math.radians(12.2):.4g}" in claims[2].evidence
    # change a result: the table follows
    stable_cons = dataclasses.replace(res.conservative, spectral_radius=0.9, stable=True)
    assert _verdicts(dataclasses.replace(res, conservative=stable_cons))["i"] == "fails"
    both = {"dominant": _record("dominant", 1000, 12.2),
            "suppressed": _record("suppressed", 1000, 9.0)}
    assert _verdicts(dataclasses.replace(res, gaits=both))["ii"] == "holds"
    unstable = {**both, "suppressed": _record("suppressed", 1000, 9.0, stable=False, rho=1.2)}
    assert _verdicts(dataclasses.replace(res, gaits=unstable))["ii"] == "fails"
    tilted = {"dominant": _record("dominant", 1000, 16.0)}
    assert _verdicts(dataclasses.replace(res, gaits=tilted))["iii"] == "fails"
    assert _verdicts(dataclasses.replace(res, sweep=_sweep([9.0, 10.0, 11.0])))["iv"] == "fails"
    mixed = _verdicts(dataclasses.replace(res, sweep=_sweep([12.2, 12.4, 9.1, 10.3])))
    assert mixed["iv"] == "undetermined"
    assert _verdicts(dataclasses.replace(res, sweep=_sweep([12.0, 11.0])))["iv"] == "undetermined"
    # perturbations: not rejected at 1000, or no switch at 1500
    fell = {**res.perturbations, 1000.0: _run(["dominant", "dominant", "none"])}
    assert _verdicts(dataclasses.replace(res, perturbations=fell))["v"] == "fails"
    no_switch = {**res.perturbations, 1500.0: _run(["other"] * 3, k1=1500.0)}
    assert _verdicts(dataclasses.replace(res, perturbations=no_switch))["v"] == "fails"
    nothing = {**res.perturbations, 1500.0: _run(["other"] * 3, fixed_points={}, k1=1500.0)}
    assert _verdicts(dataclasses.replace(res, perturbations=nothing))["v"] == "undetermined"


def test_summary_lists_claims_and_figures(tmp_path):
    res = _results()
    text = summary_markdown(res, evaluate_claims(res), {}, tmp_path)
    assert "| i | the conservative" in text and "**holds**" in text
    changed = dataclasses.replace(res, conservative=dataclasses.replace(
        res.conservative, spectral_radius=0.5))
    text2 = summary_markdown(changed, evaluate_claims(changed), {}, tmp_path)
    assert text2 != text and "| i | the conservative F->L->S->R period-one gait is unstable " \
        "| **fails**" in text2


def test_make_figures_from_results(tmp_path):
    """The whole pipeline after the analysis: figures, hooks and summary."""
    res = _results()
    res.perturbations_shifted = {k: dataclasses.replace(r, kick_at=(21, 41))
                                 for k, r in res.perturbations.items()}
    fr = make_figures(tmp_path / "out", quick=True, results=res, formats=("png",), dpi=40)
    assert fr.summary.exists()
    text = fr.summary.read_text()
    for stem, paths in fr.files.items():
        for p in paths:
            assert p.exists() and p.stat().st_size > 0
            assert f"]({p.name})" in text, stem
    for stem in ("fig3_roll_height", "fig6_perturbations", "fig6_perturbations_other_phase",
                 "fig8_roll_vs_k1", "fig9_leg_forces", "table1_comparison"):
        assert stem in fr.files
    assert [c.key for c in fr.claims] == ["i", "ii", "iii", "iv", "v"]
    # quick mode computes no branch by design: listed as left out, not as skipped
    assert "left out by design: bifurcation diagram" in text
    assert "bifurcation diagram skipped" not in text
    assert fr.omitted and not any("bifurcation" in n for n in fr.notes)
    assert not list((tmp_path / "out").glob(".*tmp"))


@pytest.mark.slow
def test_make_figures_quick_end_to_end(tmp_path):
    """The full quick run for the edubot preset (about a minute)."""
    fr = make_figures(tmp_path, quick=True, preset="edubot")
    v = {c.key: c for c in fr.claims}
    assert v["i"].verdict == "holds" and "1.3368" in v["i"].evidence
    assert v["iii"].verdict == "holds"
    dom = fr.results.gaits["dominant"]
    assert dom.found and np.allclose(dom.q0, EDUBOT_DOMINANT_Q, atol=1e-7)
    assert fr.results.perturbations[1000.0].segments[0].label == "dominant"
    assert (tmp_path / "summary.md").exists()


# ------------------------------------------------------------------ the diagram (full mode)
@pytest.fixture(scope="module")
def short_diagram(damped, params, dominant):
    """The diagram machinery of full mode over a short range (named gaits only: seconds)."""
    from edubot_opt.paper.analysis import compute_diagram

    gaits = {"dominant": GaitRecord.from_solution("dominant", dominant, params)}
    d = compute_diagram(damped, params, gaits, 1000.0, 1030.0, samples=1, settle=0)
    return d, gaits


def _diagram_results(short_diagram, params, **changes):
    d, gaits = short_diagram
    from edubot_opt.paper.analysis import FateStatus, GaitFate

    fate = GaitFate("dominant", 2000.0, FateStatus.SETTLED, 3, 120, np.zeros(3), 0.018,
                    "settles onto a period-3 orbit (half-strides)")
    base = dict(quick=False, params=dict(params), diagram=d,
                gaits={**gaits, "suppressed": _record("suppressed", 1000, 0, found=False)},
                fates={"dominant": fate})
    base.update(changes)
    return _results(**base)


def _labelled_lines(fig):
    return [(ln.get_label(), ln.get_linestyle()) for ax in fig.axes for ln in ax.get_lines()
            if not ln.get_label().startswith("_")]


def _curve_styles(fig):
    """Line styles of the drawn curves (markers of special points and ends left out)."""
    return {ln.get_linestyle() for ax in fig.axes for ln in ax.get_lines()
            if len(ln.get_xdata()) > 1}


def test_diagram_of_full_mode_follows_the_dominant_family(short_diagram, params):
    d, _ = short_diagram
    assert d.success, d.message
    fam = d.branches[0]
    assert fam.seed_key == "named@1000#1" and fam.period == 1
    ks = [p.param for p in fam.points]
    assert min(ks) == pytest.approx(1000.0) and max(ks) == pytest.approx(1030.0, abs=1e-6)
    assert all("max_abs_th" in p.measures for p in fam.points)
    res = _diagram_results(short_diagram, params)
    iv = {c.key: c for c in evaluate_claims(res)}["iv"]
    # judged along the branch (its points), not from the four-gait synthetic sweep
    assert "the dominant family #1 P1: TD1 TD2" in iv.evidence
    assert "k1 = 1000..1030" in iv.evidence and "period-3" in iv.evidence
    assert "none beyond k1 = 1030" in iv.evidence
    # at the edubot preset the roll of the dominant gait grows from k1 = 1000 (0.214 rad)
    # to 1030 (0.217 rad): along a continued branch that is a failure, located
    assert iv.verdict == "fails" and "the roll rises:" in iv.evidence, iv.evidence


def test_figures_7_and_8_are_drawn_from_branches(short_diagram, params, tmp_path):
    from edubot_opt.paper.figures import plot_diagram_max_roll, plot_diagram_states

    d, _ = short_diagram
    fig7 = plot_diagram_states(d, ("th", "thd"))
    lines = _labelled_lines(fig7)
    assert len(fig7.axes) == 2
    word = " ".join(d.branches[0].words[0])
    # a branch's lines carry its word and period; the sampled sweep's would not
    assert lines and all(lab.startswith("#1 P1: ") and word in lab for lab, _ in lines)
    assert _curve_styles(fig7) == {"-"}  # stable over 1000..1030
    assert [a.get_ylabel() for a in fig7.axes] == ["touchdown th [rad]", "touchdown thd [rad/s]"]
    # unstable stretches are dashed: mark the last points of the up half unstable
    up = d.branches[0].halves["up"]
    saved = [p.stable for p in up.points]
    try:
        for p in up.points[len(up.points) // 2:]:
            p.stable = False
        assert _curve_styles(plot_diagram_max_roll(d)) == {"-", "--"}
    finally:
        for p, s in zip(up.points, saved, strict=True):
            p.stable = s
    res = _diagram_results(short_diagram, params)
    fr = make_figures(tmp_path / "out", quick=False, results=res, formats=("png",), dpi=40)
    assert "fig7_diagram" in fr.files and "fig8_diagram_max_roll" in fr.files
    text = fr.summary.read_text()
    assert "## k1 -> k2" in text
    assert "family 1 (the dominant gait): word TD1 TD2" in text
    assert "k1 = 1000..1030" in text and "stable 1000..1030" in text
    assert "the dominant gait (family 1) reaches" not in text  # 1030 is not k2 = 2000
    assert "its touchdown state settles onto a period-3 orbit" in text
    # the symmetric hop's search at k1 = k2 = 2000 is recorded (outside this short range)
    (rec,) = d.searches
    assert rec["name"] == "symmetric_hop" and rec["param"] == 2000.0
    assert rec["status"] == "skipped" and "outside the range" in rec["message"]
    assert "the symmetric hop at k1 = k2 = 2000: skipped: k1 = 2000 lies outside the range" \
        in text


def test_claim_iv_over_the_diagram_says_where_the_roll_rises(short_diagram, params):
    d, _ = short_diagram
    fam = d.branches[0]
    pts = fam.points
    saved = [dict(p.measures) for p in pts]
    def claim(roll):
        for p in pts:
            p.measures["max_abs_th"] = roll(p.param)
        return {c.key: c for c in evaluate_claims(_diagram_results(short_diagram, params))}["iv"]

    try:
        falling = claim(lambda k: 0.2 - 1e-3 * (k - 1000.0))
        # falling to 1020, then rising by 0.01 rad per N/m
        rising = claim(lambda k: 0.2 - 1e-3 * (k - 1000.0) + 0.011 * max(0.0, k - 1020.0))
    finally:
        for p, m in zip(pts, saved, strict=True):
            p.measures = m
    assert falling.verdict == "holds", falling.evidence
    assert "0.2 -> 0.17 rad" in falling.evidence
    assert rising.verdict == "fails" and "the roll rises:" in rising.evidence
    assert "to 1030" in rising.evidence and "rises" not in falling.evidence


def test_quick_results_have_no_diagram_and_keep_the_sampled_claim():
    res = _results()
    assert res.diagram is None and res.fates == {}
    iv = {c.key: c for c in evaluate_claims(res)}["iv"]
    assert "least-squares slope" in iv.evidence and "dominant family" not in iv.evidence


def test_gait_fate_finds_the_period_the_state_settles_onto(damped, params, dominant):
    from edubot_opt.paper.analysis import FateStatus, gait_fate

    rec = GaitRecord.from_solution("dominant", dominant, params)
    assert rec.stable
    fate = gait_fate(damped, params, rec, 1000.0, returns=40)
    # the stable dominant gait's own fixed point stays put: period one
    assert fate.success and fate.status is FateStatus.SETTLED and fate.period == 1
    assert fate.max_abs_th == pytest.approx(abs(rec.q0[1]), abs=1e-6)
    assert "period-1" in fate.message
    fell = gait_fate(damped, params, dataclasses.replace(rec, q0=np.array([-0.59, 0.9, 40.0])),
                     1000.0, returns=40)
    assert not fell.success and fell.period is None and fell.status is not FateStatus.SETTLED


def test_a_family_ended_by_a_typed_sequence_change_is_finished(short_diagram):
    """A full run's diagram file is resumed: its typed ends must not be continued again."""
    from edubot_opt.continuation import BranchStatus

    fam = short_diagram[0].branches[0]
    up = fam.halves["up"]
    old = up.status
    try:
        for status in (BranchStatus.RETURN_MAP_DISCONTINUITY, BranchStatus.NONSMOOTH_FOLD,
                       BranchStatus.NO_ORBIT_BEYOND):
            up.status = status
            assert fam.finished, status
        up.status = BranchStatus.RUNNING
        assert not fam.finished
    finally:
        up.status = old


def test_a_kicked_stretch_is_named_by_the_diagram_family_it_settles_onto(short_diagram):
    """Claim (v)'s evidence names the family (word, period) of an orbit that is no named gait."""
    from edubot_opt.paper.analysis import orbit_name, stretch_family

    d, _ = short_diagram
    fam = d.branches[0]
    a, b = fam.points[1], fam.points[2]
    k1 = 0.5 * (a.param + b.param)
    run = _run(["dominant", "other", "other"], fixed_points={}, k1=k1)
    run.touchdown_chart = np.tile(0.5 * (a.q0 + b.q0), (len(run.touchdown_chart), 1))
    run.segments[1] = dataclasses.replace(run.segments[1], period=1)
    found = stretch_family(run, 1, d)
    assert found is not None and found[0].id == fam.id and found[1] < 1e-12
    assert found[2] in (a, b)
    name = orbit_name(run, 1, d)
    assert name.startswith(f"a period-1 orbit (on diagram family {fam.id} (1 half-stride(s), "
                           f"word {' '.join(found[2].sequence)} at k1 = {found[2].param:.6g}")
    assert orbit_name(run, 1, d, short=True) == f"a period-1 orbit (on diagram family {fam.id} " \
        "(P1))"
    # far from every family: named by its period alone
    run.touchdown_chart = run.touchdown_chart + 0.5
    assert stretch_family(run, 1, d) is None and orbit_name(run, 1, d) == "a period-1 orbit"
