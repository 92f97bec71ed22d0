"""``edubot-opt curve``: usage errors, and short runs on the bouncing ball against its closed forms.

The ball on a vibrating table (:mod:`edubot_opt_problems.bouncing_ball`) has its
fold ``A_f(e)``, period doubling ``A_pd(e)`` and, under a ceiling ``H``, the
grazing amplitude ``A_g(e, H)`` in closed form: every point of a curve in
(A, e) must lie on them. The curves are continued by Newton on the augmented
BVP to a residual of ``CurveOptions.tol = 1e-12``; the conditions are simple
roots (``d/dA (1 + tr J + det J) != 0``), so the points are exact to about
1e-12 in A and the issue's 1e-8 holds with a wide margin. Kept fast: a branch
of a dozen points (0.2 s) and curves of a few points.
"""

from __future__ import annotations

import json
import os
import signal

import pytest
from cli_helpers import assert_usage_error, run
from edubot_opt_problems.bouncing_ball import (
    bouncing_ball_model,
    fold_amplitude,
    graze_amplitude,
    pd_amplitude,
    period_one_orbit,
)

from edubot_opt.cli import curve as cli
from edubot_opt.cli.main import EXIT_OK, EXIT_STOPPED
from edubot_opt.io.persistence import load_curve

BALL = ["--model", "bouncing_ball"]
#: accuracy of every curve point against the closed forms (see the module docstring)
TOL = 1e-8


@pytest.fixture(scope="module")
def ball_branch(tmp_path_factory):
    """``continue`` of the ball in A from 0.3 to 0.45: its PD at A_pd(0.5) = 0.3794."""
    from edubot_opt.cli.main import main

    d = tmp_path_factory.mktemp("curve")
    assert main(["continue", *BALL, "--param", "A", "--to", "0.45", "--out",
                 str(d / "pd.json")]) == EXIT_OK
    assert main(["continue", *BALL, "--param", "A", "--max-points", "2", "--out",
                 str(d / "short.json")]) == EXIT_OK
    return d


# ------------------------------------------------------------------ usage errors, before work
@pytest.mark.parametrize("argv, fragments", [
    (["--type", "cusp"], ["--type", "invalid choice", "'cusp'"]),
    ([*BALL, "--param", "A"], ["--param2 is required", "g, omega, e"]),
    ([*BALL, "--param2", "e"], ["--param is required", "bouncing_ball"]),
    ([*BALL, "--param", "k1", "--param2", "e"], ["--param 'k1'", "valid names: g, A, omega, e"]),
    ([*BALL, "--param", "A", "--param2", "gamma"], ["--param2 'gamma'", "valid names"]),
    ([*BALL, "--param", "A", "--param2", "A"], ["both 'A'", "two different parameters"]),
    ([*BALL, "--param", "A", "--param2", "e"], ["--from-branch FILE", "--at NAME=VALUE"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--to", "omega=1:2"],
     ["--to omega=1:2", "neither --param (A) nor --param2 (e)"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--to", "e=0.6:0.4"],
     ["--to", "LO < HI"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--to", "e=0.4:1.5"],
     ["e"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A"], ["--at", "NAME=VALUE"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "B1=3"], ["--at 'B1'", "valid names"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "e=1.5"], ["e"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--from-branch", "x.json"],
     ["not allowed with argument"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--index", "1"],
     ["--index belongs to --from-branch"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--segment", "0"],
     ["--segment and --guard belong to --type sequence"]),
    (["--type", "sequence", *BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--guard",
      "impact"], ["--guard needs --segment"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--gait", "hopping"],
     ["--gait", "'hopping'", "period_one"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--resume", "--out", "c.json"],
     ["--resume", "give one or the other"]),
    ([*BALL, "--param", "A", "--param2", "e", "--resume"], ["--resume", "give --out FILE"]),
    ([*BALL, "--param", "A", "--param2", "e", "--from-branch", "missing.json"],
     ["--from-branch 'missing.json' does not exist"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--map", "m.nc"],
     ["--map", "give --plot PREFIX"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--max-points", "0"],
     ["--max-points", "integer >= 1"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--direction", "2"],
     ["--direction", "invalid choice"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--values", "g=9,10"],
     ["--values g=", "neither --param (A) nor --param2 (e)"]),
    ([*BALL, "--param", "A", "--param2", "e", "--at", "A=0.3", "--values", "e=0.5,x"],
     ["--values", "NAME=V1,V2"]),
])
def test_usage_errors_are_one_line(capsys, argv, fragments):
    if argv[0] != "--type":
        argv = ["--type", "pd", *argv]
    code, out, err = run(capsys, "curve", *argv)
    assert_usage_error(code, out, err, *fragments)


def test_output_files_are_checked_before_work(capsys, tmp_path, ball_branch):
    base = ["curve", "--type", "pd", *BALL, "--param", "A", "--param2", "e", "--from-branch",
            str(ball_branch / "pd.json")]
    code, out, err = run(capsys, *base, "--out", str(tmp_path / "no" / "c.json"))
    assert_usage_error(code, out, err, "--out", "does not exist", "--mkdir")
    code, out, err = run(capsys, *base, "--out", "/proc/c.json")
    assert_usage_error(code, out, err, "--out", "/proc")
    # a branch file is not overwritten by a curve
    code, out, err = run(capsys, *base, "--out", str(ball_branch / "short.json"))
    assert_usage_error(code, out, err, "edubot_opt.branch", "not a curve file")
    code, out, err = run(capsys, *base, "--plot", str(tmp_path / "none" / "fig"))
    assert_usage_error(code, out, err, "--plot", "does not exist")
    code, out, err = run(capsys, *base, "--plot", str(tmp_path / "fig"), "--map",
                         str(tmp_path / "none.nc"))
    assert_usage_error(code, out, err, "none.nc", "does not exist")


def test_from_branch_needs_a_special_point_of_the_type(capsys, ball_branch):
    base = ["curve", *BALL, "--param", "A", "--param2", "e", "--from-branch"]
    code, out, err = run(capsys, *base, str(ball_branch / "short.json"), "--type", "pd")
    assert_usage_error(code, out, err, "short.json", "no period_doubling special point",
                       "--type pd", "its special points: none")
    code, out, err = run(capsys, *base, str(ball_branch / "pd.json"), "--type", "fold")
    assert_usage_error(code, out, err, "no fold special point")
    code, out, err = run(capsys, *base, str(ball_branch / "pd.json"), "--type", "pd",
                         "--index", "1")
    assert_usage_error(code, out, err, "--index 1", "has 1 period_doubling point",
                       "indices 0 to 0")
    # continued in A: a curve in (omega, e) cannot start from it
    code, out, err = run(capsys, "curve", "--type", "pd", *BALL, "--param", "omega",
                         "--param2", "e", "--from-branch", str(ball_branch / "pd.json"))
    assert_usage_error(code, out, err, "continued in A", "neither --param (omega)")


def test_a_curve_file_is_not_a_branch_and_resume_checks_it(capsys, tmp_path, ball_branch):
    curve = tmp_path / "c.json"
    base = ["curve", "--type", "pd", *BALL, "--param", "A", "--param2", "e"]
    assert run(capsys, *base, "--from-branch", str(ball_branch / "pd.json"), "--max-points",
               "2", "--out", str(curve))[0] == EXIT_OK
    code, out, err = run(capsys, *base, "--from-branch", str(curve))
    assert_usage_error(code, out, err, "not an edubot_opt branch file", "two-parameter curve")
    code, out, err = run(capsys, *base, "--resume", "--out", str(ball_branch / "short.json"))
    assert_usage_error(code, out, err, "edubot_opt.branch file", "not a curve file",
                       "not overwritten")
    code, out, err = run(capsys, "curve", "--type", "fold", *BALL, "--param", "A", "--param2",
                         "e", "--resume", "--out", str(curve))
    assert_usage_error(code, out, err, "--resume", "holds a pd curve", "not a fold curve")
    code, out, err = run(capsys, *base, "--resume", "--out", str(curve), "--set", "g=9.8")
    assert_usage_error(code, out, err, "--resume", "g = 9.81, not 9.8")
    code, out, err = run(capsys, *base, "--resume", "--out", str(tmp_path / "none.json"))
    assert_usage_error(code, out, err, "--resume", "does not exist")


# ------------------------------------------------------------------ runs against closed forms
def test_pd_curve_from_a_branch_file_is_the_closed_form(capsys, tmp_path, ball_branch):
    from edubot_opt.study.sweep import (
        GaitSpec,
        GridAxis,
        SweepOptions,
        SweepProblem,
        run_sweep,
    )

    sweep = tmp_path / "ball.nc"
    base = {"A": 0.3, "e": 0.5}
    prob = SweepProblem(bouncing_ball_model(),
                        GaitSpec("period_one", q=tuple(period_one_orbit(base)),
                                 sequence=("impact", "impact")), preset="bouncing-ball")
    assert run_sweep(prob, [GridAxis.linspace("A", 0.3, 0.42, 4),
                            GridAxis.linspace("e", 0.45, 0.55, 3)],
                     options=SweepOptions(backend="serial"), out=sweep).success
    out_file = tmp_path / "pd.json"
    code, out, err = run(capsys, "curve", "--type", "pd", *BALL, "--param", "A", "--param2",
                         "e", "--from-branch", str(ball_branch / "pd.json"), "--to",
                         "e=0.45:0.55", "--out", str(out_file), "--plot", str(tmp_path / "fig"),
                         "--map", str(sweep), "--values", "e=0.52,0.54", "--json")
    assert code == EXIT_OK, err
    assert len(out.strip().splitlines()) == 1
    doc = json.loads(out)
    assert doc["schema"] == "edubot_opt.curve"
    assert (doc["type"], doc["param"], doc["param2"]) == ("pd", "A", "e")
    assert doc["status"] == "completed" and doc["success"], doc["message"]
    assert doc["start"]["how"] == "from_branch"
    pts = doc["points"]
    assert len(pts) >= 3
    for p in pts:
        assert abs(p["param"] - pd_amplitude({"e": p["param2"]})) < TOL
        m = p["condition"]["multiplier"]
        assert set(m) == {"re", "im", "abs"}
        assert abs(m["re"] + 1) < 1e-8 and abs(m["im"]) < 1e-8
    # the start is the branch's PD (located there to its locate_tol = 1e-8) at e = 0.5
    assert pts[0]["param2"] == 0.5
    assert abs(pts[0]["param"] - doc["start"]["special_point"]["param"]) < 1e-8
    # it ends on the box: e = 0.55 (direction +1: e increasing)
    assert pts[-1]["param2"] == pytest.approx(0.55, abs=1e-12)
    # 0.54 is placed although the step that reaches it would also leave the box
    assert [s["type"] for s in doc["special_points"]] == ["user", "user", "end"]
    # --values: points placed exactly on the requested e, on the closed form
    for user, e in zip(doc["special_points"][:2], (0.52, 0.54), strict=True):
        assert user["param2"] == pytest.approx(e, abs=1e-12)
        assert abs(user["param"] - pd_amplitude({"e": e})) < TOL
    assert doc["units"]["A"] == "m"
    assert sorted(os.path.basename(f) for f in doc["figures"]) == ["fig_curve.pdf",
                                                                   "fig_curve.png"]
    assert (tmp_path / "fig_curve.png").read_bytes().startswith(b"\x89PNG")
    saved = load_curve(out_file)
    assert [p.param for p in saved.points] == [p["param"] for p in pts]
    assert [p.param2 for p in saved.points] == [p["param2"] for p in pts]
    assert saved.status == "completed" and saved.bounds == {"e": (0.45, 0.55)}


def test_fold_curve_at_a_point_interrupted_and_resumed(capsys, tmp_path, monkeypatch):
    out_file = tmp_path / "fold.json"
    base = ["curve", "--type", "fold", *BALL, "--param", "A", "--param2", "e",
            "--direction", "-1", "--out", str(out_file)]
    original = cli._checkpoint
    calls = []

    def checkpoint_then_sigint(curve, path):  # Ctrl-C right after the first checkpoint
        original(curve, path)
        calls.append(len(curve.points))
        os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(cli, "_checkpoint", checkpoint_then_sigint)
    code, out, err = run(capsys, *base, "--at", "A=0.3", "--to", "A=0.2:0.3",
                         "--checkpoint-every", "2")
    assert code == 130, err
    # the SIGINT arrived right after the checkpoint of 2 points: the run ends there
    assert calls == [2]
    assert "saved 2 points" in err and "--resume continues it" in err
    saved = load_curve(out_file)
    assert saved.status == "interrupted" and len(saved.points) == 2
    monkeypatch.undo()
    # --at found the fold by continuing down in A (A_f(0.5) = 0.2602 < 0.3)
    assert abs(saved.points[0].param - fold_amplitude({"e": 0.5})) < TOL
    code, out, err = run(capsys, *base, "--resume", "--max-points", "6", "--json")
    assert code == EXIT_OK, err
    doc = json.loads(out)
    assert doc["start"]["how"] == "resume" and doc["status"] == "max_points"
    assert doc["message"] == "6 points"
    pts = doc["points"]
    assert len(pts) == 6
    # the stored points are kept as they were, and the curve goes on the same way (e falls)
    assert pts[0]["param"] == saved.points[0].param
    # the last stored point is solved again (to the resume tolerance 1e-9) and replaced
    assert abs(pts[1]["param"] - saved.points[1].param) < 1e-9
    assert pts[1]["param2"] == saved.points[1].param2
    es = [p["param2"] for p in pts]
    assert all(b < a for a, b in zip(es, es[1:], strict=False))
    for p in pts:
        assert abs(p["param"] - fold_amplitude({"e": p["param2"]})) < TOL
        assert abs(p["condition"]["multiplier"]["re"] - 1) < 1e-8


def test_at_without_a_point_of_the_type_exits_3(capsys):
    code, out, err = run(capsys, "curve", "--type", "ns", *BALL, "--param", "A", "--param2", "e",
                         "--at", "A=0.3", "--to", "A=0.28:0.32", "--json")
    assert code == EXIT_STOPPED, err
    doc = json.loads(out)
    assert doc["status"] == "start_not_found" and not doc["success"] and doc["points"] == []
    assert "no neimark_sacker point" in doc["message"]
    assert "towards A = 0.32" in doc["message"] and "towards A = 0.28" in doc["message"]


def test_sequence_boundary_from_a_branch_is_the_grazing_closed_form(capsys, tmp_path,
                                                                    monkeypatch):
    """The ball under a ceiling H = 1.45 m grazes it at A_g(e, H) (between fold and PD)."""
    from edubot_opt.cli.common import load_models
    from edubot_opt.continuation import ContinuationOptions, SpecialPoint, continue_gait
    from edubot_opt.io.persistence import save_branch
    from edubot_opt.model import registry
    from edubot_opt.model.registry import ModelEntry, NamedGait
    from edubot_opt.orbit.gaits import solve_gait

    load_models()
    monkeypatch.setitem(registry._MODELS, "ball_ceiling", ModelEntry(
        "ball_ceiling", "bouncing_ball", lambda: bouncing_ball_model(True),
        preset="bouncing-ball", gaits={"period_one": NamedGait(period_one_orbit,
                                                               "impact impact")}))
    params = {"g": 9.81, "A": 0.3, "omega": 6.283185307179586, "e": 0.5, "H": 1.45}
    sol = solve_gait(bouncing_ball_model(True), params, period_one_orbit(params),
                     sequence=("impact", "impact"))
    # the branch up to the grazing (without the re-posing analysis beyond, which is slow),
    # marked with the sequence change continue records there
    br = continue_gait(sol, "A", to=0.36, options=ContinuationOptions(sequence_changes=False))
    last = br.points[-1]
    assert abs(last.param - graze_amplitude(params)) < 1e-6  # where it stalls: the grazing
    br.special_points.append(SpecialPoint("sequence_change", last.param, last,
                                          {"cause": "guard", "segment": 0,
                                           "guard": "ceiling"}))
    save_branch(br, tmp_path / "graze.json")
    code, out, err = run(capsys, "curve", "--type", "sequence", "--model", "ball_ceiling",
                         "--set", "H=1.45", "--param", "A", "--param2", "e", "--from-branch",
                         str(tmp_path / "graze.json"), "--to", "e=0.45:0.55")
    assert code == EXIT_OK, err
    assert "boundary guard ceiling grazes in segment 0" in out
    assert "status  completed" in out
    code, out, err = run(capsys, "curve", "--type", "sequence", "--model", "ball_ceiling",
                         "--set", "H=1.45", "--param", "A", "--param2", "e", "--from-branch",
                         str(tmp_path / "graze.json"), "--to", "e=0.45:0.55", "--json")
    doc = json.loads(out)
    assert doc["boundary"] == {"boundary": "graze", "segment": 0, "guard": "ceiling"}
    assert len(doc["points"]) >= 3
    for p in doc["points"]:
        assert abs(p["param"] - graze_amplitude({"e": p["param2"], "H": 1.45})) < TOL
    # --segment 0 alone: a zero-duration boundary, which the ball's one-second flight is
    # nowhere near; the condition cannot be solved at the start: exit 3, not a usage error
    code, out, err = run(capsys, "curve", "--type", "sequence", "--model", "ball_ceiling",
                         "--set", "H=1.45", "--param", "A", "--param2", "e", "--from-branch",
                         str(tmp_path / "graze.json"), "--segment", "0", "--json")
    assert code == EXIT_STOPPED, err
    doc = json.loads(out)
    assert doc["status"] == "start_not_found" and doc["points"] == []
    assert "the curve cannot start there" in doc["message"]


def test_special_boundary_of_each_cause():
    from edubot_opt.continuation import SpecialPoint
    from edubot_opt.core.errors import OptionError

    def sp(**info):
        return SpecialPoint("sequence_change", 1.0, None, info)

    assert cli._special_boundary(sp(cause="duration", segment=2, guard=None)) == {
        "boundary": "duration", "segment": 2}
    for cause in ("guard", "early_event"):
        assert cli._special_boundary(sp(cause=cause, segment=1, guard="TD1")) == {
            "boundary": "graze", "segment": 1, "guard": "TD1"}
    with pytest.raises(OptionError, match="'domain'.*--segment"):
        cli._special_boundary(sp(cause="domain", segment=0, guard=None))


def test_help_lists_the_command_and_its_exit_codes(capsys):
    code, out, _ = run(capsys, "curve", "--help")
    assert code == 0
    assert " ".join(cli.EXIT_CODES_TEXT.split()) in " ".join(out.split())
    for option in ("--type", "--param2", "--from-branch", "--at", "--map", "--resume"):
        assert option in out
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "curve" in out and "two parameters" in " ".join(out.split())
