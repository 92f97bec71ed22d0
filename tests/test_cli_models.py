"""``edubot-opt``: --version, per-command help and exit codes, JSON schema and units,
``figures`` exit codes, and commands on other registered models (``--model``)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import pytest
from cli_helpers import assert_usage_error, run
from edubot_opt_problems.rimless_wheel import fixed_point_pre, rimless_wheel_model

from edubot_opt.cli import (
    continue_,
    control,
    design,
    figures,
    fixed_point,
    simulate,
    sweep,
)
from edubot_opt.cli.main import EXIT_OK, version
from edubot_opt.model import registry
from edubot_opt.model.registry import ModelEntry, NamedGait, register_model
from edubot_opt.paper.analysis import Claim

COMMANDS = {"simulate": simulate, "fixed-point": fixed_point, "continue": continue_,
            "figures": figures, "sweep": sweep, "control": control, "optimize": design}


# ------------------------------------------------------------ version and help
def test_version(capsys):
    code, out, err = run(capsys, "--version")
    assert code == 0 and err == ""
    assert out.strip() == f"edubot-opt {version()}"
    assert version()[0].isdigit()


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_each_command_help_shows_its_own_exit_codes(capsys, command):
    code, out, _ = run(capsys, command, "--help")
    assert code == 0
    own = COMMANDS[command].EXIT_CODES_TEXT
    assert " ".join(own.split()) in " ".join(out.split())
    for other, mod in COMMANDS.items():
        if mod.EXIT_CODES_TEXT != own:
            assert " ".join(mod.EXIT_CODES_TEXT.split()) not in " ".join(out.split()), other
    assert "--model" in out and "--json" in out


def test_top_level_help_lists_commands_and_common_codes(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0
    for command in COMMANDS:
        assert command in out
    assert "130" in out and "usage error" in out
    assert "ODE solver failed" not in out  # simulate's codes are simulate's
    assert "simplest_walker" in out and "rimless_wheel" in out


# ------------------------------------------------------------ JSON schema and units
def test_simulate_json_schema_and_units(capsys):
    code, out, _ = run(capsys, "simulate", "-n", "2", "--json")
    assert code == EXIT_OK
    d = json.loads(out)
    assert d["schema"] == "edubot_opt.simulate" and d["schema_version"] == 1
    u = d["units"]
    assert u["th"] == "rad" and u["thd"] == "rad/s" and u["h"] == "m" and u["t"] == "s"
    assert u["k1"] == "N/m" and u["M"] == "kg"


def test_fixed_point_json_schema_and_units(capsys):
    code, out, _ = run(capsys, "fixed-point", "--json")
    assert code == EXIT_OK
    d = json.loads(out)
    assert d["schema"] == "edubot_opt.fixed_point" and d["schema_version"] == 1
    u = d["units"]
    assert u["th"] == "rad" and u["period"] == "s" and u["durations"] == "s"
    assert u["B1"] == "N s/m"
    assert all(set(m) == {"re", "im", "abs"} for m in d["multipliers"])
    # roll in rad: the dominant gait's touchdown tilt is ~0.02 rad (1.1 deg)
    assert abs(d["touchdown"]["th"] - 0.01986953) < 1e-6


# ------------------------------------------------------------ other models
def test_fixed_point_simplest_walker(capsys):
    code, out, err = run(capsys, "fixed-point", "--model", "simplest_walker", "--json")
    assert code == EXIT_OK, err
    d = json.loads(out)
    assert d["success"] and d["gait"] == "period_one" and d["stable"]
    assert d["sequence"] == ["heelstrike", "midstance", "heelstrike"]
    assert d["model"]["model"] == "simplest_walker" and set(d["parameters"]) == {"gamma"}
    assert d["period"] == pytest.approx(3.8825, abs=1e-4)  # Garcia et al.: ~3.88
    assert d["spectral_radius"] == pytest.approx(0.5891, abs=1e-4)


def test_fixed_point_and_continue_rimless_wheel(capsys):
    code, out, err = run(capsys, "fixed-point", "--model", "rimless_wheel", "--json")
    assert code == EXIT_OK, err
    d = json.loads(out)
    # closed form: multiplier cos^2(2 alpha) = 0.5 at alpha = pi/8
    assert d["spectral_radius"] == pytest.approx(0.5, abs=1e-8)
    code, out, err = run(capsys, "continue", "--model", "rimless_wheel", "--param", "gamma",
                         "--to", "0.09", "--max-points", "40", "--json")
    assert code == EXIT_OK, err
    d = json.loads(out)
    assert d["schema"] == "edubot_opt.continue" and d["status"] == "completed"
    assert d["units"]["param"] == "rad" and d["units"]["thd"] == "rad/s"
    last = d["points"][-1]
    assert last["param"] == pytest.approx(0.09)
    p = {"g": 9.81, "l": 1.0, "alpha": math.pi / 8, "gamma": 0.09}
    assert last["section"]["thd"] == pytest.approx(fixed_point_pre(p), abs=1e-6)


def test_simulate_slip(capsys):
    code, out, err = run(capsys, "simulate", "--model", "slip", "-n", "3", "--json")
    assert code == EXIT_OK, err
    d = json.loads(out)
    assert len(d["touchdowns"]) == 4 and d["units"]["xd"] == "m/s"
    assert d["last_half_stride"] == ["apex", "touchdown", "liftoff", "apex"]


@pytest.mark.parametrize(
    "argv, fragments",
    [
        (["fixed-point", "--model", "spiral"], ("spiral model has no named gaits",)),
        (["fixed-point", "--model", "simplest_walker", "--gait", "dominant"],
         ("invalid choice: 'dominant'", "period_one")),
        (["figures", "--model", "slip"], ("figures", "slip")),
        (["sweep", "--model", "rimless_wheel", "--grid", "gamma=0.05:0.1:3"], ("EduBot",)),
        (["control", "--model", "slip"], ("EduBot",)),
        (["simulate", "--model", "slip", "--small-angle"], ("--small-angle", "EduBot")),
        (["simulate", "--model", "slip", "--set", "k1=3"], ("'k1'",)),
        (["simulate", "--model", "nope"], ("invalid choice: 'nope'",)),
        (["continue", "--model", "rimless_wheel"], ("--param is required",)),
    ],
)
def test_commands_that_make_no_sense_for_a_model(capsys, argv, fragments):
    assert_usage_error(*run(capsys, *argv), *fragments)


def test_runtime_registered_user_model(capsys, monkeypatch):
    # a user's model: another wheel with its own name, preset-free and a seed 5 % off
    monkeypatch.setattr(registry, "_MODELS", dict(registry._MODELS))
    register_model(ModelEntry(
        "my_wheel", "rimless_wheel", rimless_wheel_model,
        gaits={"rolling": NamedGait(lambda p: (1.05 * fixed_point_pre(p),),
                                    "collision collision")}))
    code, out, err = run(capsys, "fixed-point", "--model", "my_wheel", "--set", "gamma=0.1",
                         "--json")
    assert code == EXIT_OK, err
    d = json.loads(out)
    assert d["gait"] == "rolling" and d["model"]["model"] == "my_wheel"
    assert d["model"]["preset"] == "my_wheel-defaults" and d["parameters"]["gamma"] == 0.1
    p = {**d["parameters"]}
    assert d["touchdown"]["thd"] == pytest.approx(fixed_point_pre(p), abs=1e-8)
    code, out, _ = run(capsys, "simulate", "--model", "my_wheel", "-n", "2")
    assert code == EXIT_OK and "last return: collision collision" in out


# ------------------------------------------------------------ figures exit codes
def _fake_make_figures(seen, notes=(), claims=(), omitted=()):
    def fake(out_dir, quick=False, preset="edubot-paper", log=None, **kw):
        seen["preset"] = preset
        return SimpleNamespace(out_dir=Path(out_dir), summary=Path(out_dir) / "summary.md",
                               files={"fig3_roll_height": [Path(out_dir) / "f.png"]},
                               claims=list(claims), notes=list(notes), timings={},
                               omitted=list(omitted),
                               results=SimpleNamespace(params={"k1": 1000.0}))
    return fake


@pytest.mark.parametrize(
    "notes, claims, expected",
    [
        ((), (Claim("i", "s", "holds", "radius 1.3"),), EXIT_OK),
        # a genuine undetermined verdict is a result, not a gap
        ((), (Claim("i", "s", "undetermined", "radius 1.0000001 (neutral to 1e-6)"),), EXIT_OK),
        (("Fig. 3 skipped: no gait found at the base parameters",), (), figures.EXIT_INCOMPLETE),
        (("Table 1 comparison skipped: no file",), (), figures.EXIT_INCOMPLETE),
        ((), (Claim("v", "s", "undetermined", "the perturbation runs are missing"),),
         figures.EXIT_INCOMPLETE),
    ],
)
def test_figures_exit_code_when_incomplete(capsys, monkeypatch, tmp_path, notes, claims,
                                           expected):
    import edubot_opt.paper.figures as pf

    seen: dict = {}
    monkeypatch.setattr(pf, "make_figures", _fake_make_figures(seen, notes, claims))
    code, out, err = run(capsys, "figures", "--out", str(tmp_path), "--json")
    assert code == expected, err
    d = json.loads(out)
    assert d["schema"] == "edubot_opt.figures" and d["success"] is (expected == EXIT_OK)
    assert len(d["incomplete"]) == (0 if expected == EXIT_OK else 1)
    assert seen["preset"] == "edubot-paper"


def test_figures_left_out_by_quick_mode_is_not_missing(capsys, monkeypatch, tmp_path):
    import edubot_opt.paper.figures as pf

    # quick mode computes no continuation branch, so no bifurcation diagram: by design
    assert pf._bifurcation_figures(SimpleNamespace(branches=[], quick=True)) == ({}, [])
    _, notes = pf._bifurcation_figures(SimpleNamespace(branches=[], quick=False))
    assert notes and "skipped" in notes[0]
    seen: dict = {}
    monkeypatch.setattr(pf, "make_figures",
                        _fake_make_figures(seen, omitted=("bifurcation diagram (quick)",)))
    code, out, err = run(capsys, "figures", "--out", str(tmp_path), "--quick")
    assert code == EXIT_OK, err
    assert "omitted  bifurcation diagram" in out and "missing" not in out


def test_figures_set_and_preset(capsys, monkeypatch, tmp_path):
    import edubot_opt.paper.figures as pf

    seen: dict = {}
    monkeypatch.setattr(pf, "make_figures", _fake_make_figures(seen))
    code, out, err = run(capsys, "figures", "--out", str(tmp_path), "--preset", "edubot",
                         "--set", "M=3.6")
    assert code == EXIT_OK, err
    assert isinstance(seen["preset"], dict) and seen["preset"]["M"] == 3.6
    assert seen["preset"]["J"] == pytest.approx(3.6 * 0.08**2 / 3)  # derived from the preset
    assert_usage_error(*run(capsys, "figures", "--out", str(tmp_path), "--set", "k1=900"),
                       "--set k1")
    assert_usage_error(*run(capsys, "figures", "--out", str(tmp_path), "--small-angle"),
                       "--small-angle")
    assert_usage_error(*run(capsys, "figures", "--out", str(tmp_path), "--model",
                            "conservative"), "--model conservative")


def test_closed_stdout_is_no_traceback():
    # `edubot-opt ... | head`: the reader leaves early; exit 141 (128 + SIGPIPE), no traceback
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "edubot_opt", "simulate", "-n", "600",
                             "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.read(10)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141
    assert "Traceback" not in err
