"""The diagram: branch collection, duplicate merging, the file, resuming, the command.

References: the closed-form period-one orbits of the ball on the vibrating
table and of the rimless wheel (:mod:`edubot_opt_problems.bouncing_ball`,
:mod:`edubot_opt_problems.rimless_wheel`); every branch point must match them
to 1e-9 (the BVP solves to 1e-12, the order-8 RK flows are exact to rounding
for the ball's polynomial flight and accurate to ~1e-12 for the wheel).
"""

import contextlib
import io
import json
import math

import numpy as np
import pytest
from cli_helpers import assert_usage_error, run
from edubot_opt_problems.bouncing_ball import (
    BOUNCING_BALL,
    bouncing_ball_model,
    fold_amplitude,
    period_one_orbit,
)
from edubot_opt_problems.rimless_wheel import RIMLESS_WHEEL, fixed_point_pre, rimless_wheel_model

from edubot_opt.continuation import BranchStatus, ContinuationOptions
from edubot_opt.core.errors import PersistenceError
from edubot_opt.io.diagram_file import diagram_summary, load_diagram, save_diagram
from edubot_opt.io.persistence import resume_branch
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.transcription import TranscriptionOptions
from edubot_opt.study.diagram import (
    DiagramOptions,
    DiagramStatus,
    SeedProvider,
    collect_diagram,
    orbit_period,
    stability_segments,
)
from edubot_opt.viz.diagram import plot_diagram, plot_diagram_max_roll

SYM = TranscriptionOptions(closing="symmetry")
PER = TranscriptionOptions(closing="periodic")
BB = BOUNCING_BALL.resolve()
RW = RIMLESS_WHEEL.resolve()
OPT = DiagramOptions(continuation=ContinuationOptions(max_points=80))


def resume(branch, to, opt, on_point):
    return resume_branch(branch, to=to, options=opt, on_point=on_point)


def ball_seeds(calls=None):
    """Both period-one orbits and the stable one shifted by one table period (S^-1 z)."""
    m = bouncing_ball_model()

    def seeds(p):
        if calls is not None:
            calls.append(p["A"])
        q = period_one_orbit(p, 1)
        return [solve_gait(m, p, q, transcription=SYM),
                solve_gait(m, p, period_one_orbit(p, -1), transcription=SYM),
                solve_gait(m, p, q + [2 * math.pi, 0.0], transcription=SYM)]

    return seeds


@pytest.fixture(scope="module")
def ball():
    """A in [0.25, 0.39] from seeds at A = 0.3: round the fold A_f = 0.2602, past A = 0.39."""
    d = collect_diagram(bouncing_ball_model(), BB, "A", 0.25, 0.39,
                        [SeedProvider("p1", ball_seeds(), values=(0.3,))], OPT)
    return d


def test_one_orbit_from_three_seeds_is_one_branch(ball):
    d = ball
    assert d.success and d.status is DiagramStatus.COMPLETED, d.message
    assert len(d.branches) == 1
    fam = d.branches[0]
    # the stable seed starts the family; the saddle (reached round the fold) and the
    # mirrored copy (phi + 2 pi, S z = z of the first) are merged into it
    outcomes = {s["key"]: s["outcome"] for s in d.seeds if s["key"].startswith("p1")}
    assert outcomes == {"p1@0.3#1": "branch", "p1@0.3#2": "duplicate",
                        "p1@0.3#3": "duplicate"}
    assert [m["key"] for m in fam.merged] == ["p1@0.3#2", "p1@0.3#3"]
    # re-solved at the same A and compared: both solves converge to 1e-12 on one orbit
    assert all(m["how"] == "re-solved" and m["distance"] < 1e-9 for m in fam.merged)
    assert fam.period == 1 and fam.words == [("impact", "impact")]


def test_ball_family_points_are_the_closed_form(ball):
    fam = ball.branches[0]
    pts = fam.points
    assert len(pts) > 20
    for pt in pts:
        p = {**BB, "A": pt.param}
        b = 1 if pt.q0[0] > 0 else -1
        np.testing.assert_allclose(pt.q0, period_one_orbit(p, b), rtol=0, atol=1e-9)
    # ordered from the lo end to the hi end of the family: down half reversed, then up
    assert pts[0] is fam.halves["down"].points[-1] and pts[-1] is fam.halves["up"].points[-1]
    folds = [s for s in fam.special_points if s.type == "fold"]
    assert len(folds) == 1 and abs(folds[0].param - fold_amplitude(BB)) <= 1e-7
    # the saddle half leaves the range at its top after the fold; the stable one reaches it
    ends = {e["direction"]: e for e in diagram_summary(ball)["branches"][0]["ends"]}
    assert ends["up"]["reason"] == "target" and ends["up"]["param"] == pytest.approx(0.39)
    assert ends["down"]["reason"] == "range" and ends["down"]["param"] > 0.39
    # stable above the fold up to the period doubling, unstable (saddle) below: segments
    seg = fam.stability
    assert [s["stable"] for s in seg] == [False, True, False]
    assert sum(s["points"] for s in seg) == len(pts)


def test_seeds_at_several_values_of_one_family_merge():
    def seeds(p):
        return [solve_gait(rimless_wheel_model(), p, [fixed_point_pre(p)], transcription=PER)]

    d = collect_diagram(rimless_wheel_model(), RW, "gamma", 0.08, 0.12,
                        [SeedProvider("closed", seeds)], OPT)
    assert d.status is DiagramStatus.COMPLETED, d.message
    assert len(d.branches) == 1
    fam = d.branches[0]
    # seeded at 0.08, 0.1 and 0.12: the first seed starts it, the other two join
    assert fam.seed_param == 0.08 and len(fam.merged) == 2
    assert set(fam.halves) == {"up"}  # a seed at the range's end needs no down half
    for pt in fam.points:
        np.testing.assert_allclose(pt.q0, [fixed_point_pre({**RW, "gamma": pt.param})],
                                   rtol=0, atol=1e-9)
    assert [s["stable"] for s in fam.stability] == [True]
    assert fam.points[-1].param == pytest.approx(0.12, abs=1e-9)


def test_period_and_stability_segments(ball):
    pt = ball.branches[0].halves["up"].points[0]
    assert orbit_period(pt.solution) == 1
    seg = stability_segments(ball.branches[0].points[:3])
    assert seg[0]["from"] == ball.branches[0].points[0].param and seg[0]["points"] == 3


def test_file_round_trip_and_checksum(ball, tmp_path):
    path = save_diagram(ball, tmp_path / "d.json", bouncing_ball_model())
    d2 = load_diagram(path)
    assert [f.label for f in d2.branches] == [f.label for f in ball.branches]
    a, b = ball.branches[0], d2.branches[0]
    assert a.stability == b.stability and a.merged == b.merged
    np.testing.assert_array_equal([p.z0 for p in a.points], [p.z0 for p in b.points])
    doc = json.loads(path.read_text())
    assert doc["schema"] == "edubot_opt.diagram" and doc["schema_version"] == 1
    rec = doc["payload"]["branches"][0]
    assert rec["points"][0]["half_strides"] == 1 and "touchdown" in rec["points"][0]
    assert rec["halves"]["up"]["schema"] == "edubot_opt.branch"
    doc["payload"]["branches"][0]["period"] = 2
    path.write_text(json.dumps(doc))
    with pytest.raises(PersistenceError, match="checksum"):
        load_diagram(path)


def test_resume_keeps_finished_branches_and_finishes_an_interrupted_half(ball, tmp_path):
    path = save_diagram(ball, tmp_path / "d.json", bouncing_ball_model())
    calls: list = []
    # nothing to do: no provider call, nothing continued
    d = collect_diagram(bouncing_ball_model(), BB, "A", 0.25, 0.39,
                        [SeedProvider("p1", ball_seeds(calls), values=(0.3,))], OPT,
                        previous=load_diagram(path), resume=resume)
    assert calls == [] and d.status is DiagramStatus.COMPLETED
    assert len(d.branches[0].points) == len(ball.branches[0].points)
    # an up half cut after 4 points, as an interrupted run leaves it, is resumed to 0.39
    d = load_diagram(path)
    up = d.branches[0].halves["up"]
    del up.points[4:]
    up.special_points = [s for s in up.special_points if s.param <= up.points[-1].param]
    up.status = BranchStatus.INTERRUPTED
    d = collect_diagram(bouncing_ball_model(), BB, "A", 0.25, 0.39,
                        [SeedProvider("p1", ball_seeds(calls), values=(0.3,))], OPT,
                        previous=d, resume=resume)
    assert calls == [] and d.status is DiagramStatus.COMPLETED, d.message
    up = d.branches[0].halves["up"]
    assert up.status is BranchStatus.COMPLETED and up.points[-1].param == pytest.approx(0.39)
    for pt in up.points[4:]:
        np.testing.assert_allclose(pt.q0, period_one_orbit({**BB, "A": pt.param}, 1),
                                   rtol=0, atol=1e-9)


def test_plots(ball):
    fig = plot_diagram(ball, "phi")
    ax = fig.axes[0]
    assert len(ax.lines) >= 3 and "A" in ax.get_xlabel()
    styles = {line.get_linestyle() for line in ax.lines}
    assert {"-", "--"} <= styles  # stable and unstable parts
    assert any(t.get_text().startswith("#1 P1") for t in ax.texts)
    with pytest.raises(ValueError, match="coordinate"):
        plot_diagram(ball, "nope")
    fig = plot_diagram_max_roll(ball)  # the ball has no roll: the figure says so
    assert any("no orbit measures" in t.get_text() for t in fig.axes[0].texts)


# ==================================================================== command line
EDU = ("diagram", "--preset", "edubot-paper", "--from", "1000", "--to", "1020",
       "--samples", "1", "--settle", "2")


@pytest.fixture(scope="module")
def edubot_run(tmp_path_factory):
    """One short EduBot diagram with --out and --json (module scope: capsys is per test)."""
    from edubot_opt.cli.main import main

    path = tmp_path_factory.mktemp("diagram") / "d.json"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([*EDU, "--out", str(path), "--json"])
    return code, out.getvalue(), err.getvalue(), path


def test_cli_json_schema_and_file(edubot_run):
    code, out, err, path = edubot_run
    assert code == 0, err
    doc = json.loads(out)
    assert doc["schema"] == "edubot_opt.diagram" and doc["schema_version"] == 1
    assert doc["units"]["k1"] == "N/m" and doc["units"]["th"] == "rad"
    assert doc["status"] == "completed" and doc["success"] is True
    assert doc["param"] == "k1" and doc["range"] == [1000.0, 1020.0]
    # the dominant and the suppressed gait of edubot-paper, both stable at k1 = 1000
    firsts = sorted(b["words"][0][0] for b in doc["branches"])
    assert firsts == ["TD1", "TD2"]
    for b in doc["branches"]:
        assert b["period"] == 1 and b["points"][-1]["param"] == pytest.approx(1020.0)
        assert {"touchdown", "section", "multipliers", "spectral_radius", "stable",
                "sequence", "period", "half_strides"} <= set(b["points"][0])
        assert b["ends"][0]["reason"] == "target"
    assert path.exists() and doc["saved"] == str(path)


def test_cli_second_run_recomputes_nothing(edubot_run, capsys, monkeypatch):
    code, _, _, path = edubot_run
    before = load_diagram(path)

    def fail(*a, **k):
        raise AssertionError("recomputed")

    import edubot_opt.cli.diagram as cli_diagram
    import edubot_opt.study.diagram as study_diagram

    monkeypatch.setattr(study_diagram, "continue_gait", fail)
    monkeypatch.setattr(cli_diagram, "solve_named_gait", fail)
    monkeypatch.setattr(cli_diagram, "settle_provider",
                        lambda *a: SeedProvider("settle2p8", fail))
    code, out, err = run(capsys, *EDU, "--out", str(path))
    assert code == 0, err
    after = load_diagram(path)
    assert [len(f.points) for f in after.branches] == [len(f.points) for f in before.branches]
    assert "2 branches" in out


@pytest.mark.parametrize("argv, fragment", [
    (("--from", "1020", "--to", "1000"), "must be below --to"),
    (("--from", "-5", "--to", "1000"), "k1"),
    (("--from", "1000", "--to", "1020", "--param", "nope"), "nope"),
])
def test_cli_bad_range_is_one_line_exit_2(capsys, argv, fragment):
    code, out, err = run(capsys, "diagram", "--preset", "edubot-paper", *argv)
    assert_usage_error(code, out, err, fragment)


def test_cli_out_of_another_study_is_refused(edubot_run, capsys):
    _, _, _, path = edubot_run
    code, out, err = run(capsys, "diagram", "--preset", "edubot-paper", "--from", "1000",
                         "--to", "1030", "--out", str(path))
    assert_usage_error(code, out, err, "holds a diagram")


def test_cli_help_shows_the_exit_codes(capsys):
    from edubot_opt.cli import diagram

    code, out, _ = run(capsys, "diagram", "--help")
    assert code == 0
    assert " ".join(diagram.EXIT_CODES_TEXT.split()) in " ".join(out.split())
    assert "--from" in out and "--json" in out and "--out" in out


def test_a_jump_across_a_sequence_change_is_flagged(ball):
    from dataclasses import replace

    from edubot_opt.continuation import SpecialPoint

    fam = ball.branches[0]
    assert fam.jumps() == []  # no sequence change on the ball's family
    up = fam.halves["up"]
    a = up.points[3]
    info = {"continued": True, "old_sequence": ["x"], "new_sequence": list(a.sequence)}
    # located on the family (continuous): no jump
    up.special_points.append(SpecialPoint("sequence_change", a.param, replace(a), info))
    assert fam.jumps() == []
    # located 0.1 away from the next point in the new word: a jump to another orbit
    up.special_points[-1] = SpecialPoint("sequence_change", a.param,
                                         replace(a, z0=a.z0 + [0.0, 0.1, 0.0]), info)
    try:
        (j,) = fam.jumps()
        assert j["distance"] == pytest.approx(0.1) and j["param"] == a.param
    finally:
        up.special_points.pop()


@pytest.mark.parametrize(
    ("doc", "needle"),
    [
        ({"schema": "edubot_opt.branch", "schema_version": 1}, "not an edubot_opt diagram file"),
        ({"schema": "edubot_opt.diagram", "schema_version": 99}, "newer edubot_opt"),
        ({"schema": "edubot_opt.diagram", "schema_version": 1}, "missing key 'sha256'"),
        ([1, 2], "not an object"),
    ],
    ids=["branch-file", "newer-version", "no-checksum", "not-an-object"],
)
def test_a_file_that_is_no_diagram_is_refused_by_name(tmp_path, doc, needle):
    path = tmp_path / "x.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(PersistenceError, match=needle) as info:
        load_diagram(path)
    assert str(path) in str(info.value)


def test_an_error_in_one_half_stalls_that_half_and_the_collection_goes_on(monkeypatch):
    """A numerical error inside one half (e.g. no guess for a finer mesh) keeps what was
    computed as a stalled half; the other half and the file are still made."""
    import edubot_opt.study.diagram as study_diagram
    from edubot_opt.core.errors import ModelError

    real = study_diagram.continue_gait

    def flaky(sol, param, to, options, on_point):
        if to < 0.3:
            return real(sol, param, to=to, options=options, on_point=on_point)

        def stop(branch):
            on_point(branch)
            if len(branch.points) >= 3:
                raise ModelError("no guess\n for the finer mesh")

        return real(sol, param, to=to, options=options, on_point=stop)

    monkeypatch.setattr(study_diagram, "continue_gait", flaky)
    m = bouncing_ball_model()

    def stable(p):
        return [solve_gait(m, p, period_one_orbit(p, 1), transcription=SYM)]

    d = collect_diagram(m, BB, "A", 0.25, 0.39, [SeedProvider("p1", stable, values=(0.3,))],
                        OPT)
    (fam,) = d.branches
    up, down = fam.halves["up"], fam.halves["down"]
    assert up.status is BranchStatus.STALLED and len(up.points) == 3
    assert up.message == "stopped by an error after 3 points: no guess for the finer mesh"
    assert down.success and len(down.points) > 3
    assert d.status is DiagramStatus.INCOMPLETE and "branch 1 stalled" in d.message
