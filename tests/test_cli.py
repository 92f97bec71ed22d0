"""Command line interface: exit codes, one-line errors, JSON output, convergence."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
from cli_helpers import assert_usage_error, run

from edubot_opt.cli.main import EXIT_STOPPED, build_parser, model_from_args

#: mirrored fixed point (hd, th, thd) of the damped edubot preset, A frame
FIXED_POINT = (-0.32151403, 0.01986953, -0.77409563)


# ------------------------------------------------------------ usage errors
def test_unknown_parameter_names_the_valid_ones(capsys):
    code, out, err = run(capsys, "simulate", "-n", "2", "--set", "stiffness=3")
    assert_usage_error(code, out, err, "'stiffness'", "valid names: M, J, w, l0, g, k1, k2")


@pytest.mark.parametrize(
    ("item", "fragments"),
    [
        ("k1=-1", ("k1", "> 0")),
        ("gamma=0.5", ("gamma", ">= 1")),
        ("M=nan", ("M", "finite")),
        ("k1=abc", ("k1", "'abc'", "not a number")),
        ("B2=-3", ("B2", ">= 0")),
    ],
)
def test_bad_parameter_value(capsys, item, fragments):
    code, out, err = run(capsys, "simulate", "-n", "2", "--set", item)
    assert_usage_error(code, out, err, *fragments)
    assert out == ""


def test_malformed_set_item(capsys):
    code, out, err = run(capsys, "simulate", "--set", "k1")
    assert_usage_error(code, out, err, "NAME=VALUE")


@pytest.mark.parametrize("name", ["B1", "B2", "gamma"])
def test_conservative_model_has_no_damping_parameters(capsys, name):
    code, out, err = run(capsys, "simulate", "--model", "conservative", "--set", f"{name}=2")
    assert_usage_error(code, out, err, "conservative model has no parameter", name)


@pytest.mark.parametrize("init", ["1,2", "a,b,c", "0.1,-0.5,inf", "1,2,3,4", ""])
def test_malformed_init(capsys, init):
    code, out, err = run(capsys, "simulate", "--init", init)
    assert_usage_error(code, out, err, "TH,HD,THD")


@pytest.mark.parametrize("n", ["0", "-3", "2.5", "x"])
def test_touchdown_count_must_be_positive_integer(capsys, n):
    code, out, err = run(capsys, "simulate", "--touchdowns", n)
    assert_usage_error(code, out, err, "--touchdowns")


@pytest.mark.parametrize(
    ("init", "fragment"),
    [("0.05,0.3,0", "not a touchdown"), ("2.0,-0.59,0", "roll_over")],
)
def test_inadmissible_start_state(capsys, init, fragment):
    code, out, err = run(capsys, "simulate", "--init", init)
    assert_usage_error(code, out, err, fragment)


def test_unknown_preset_and_option(capsys):
    assert_usage_error(*run(capsys, "simulate", "--preset", "nope"), "unknown preset")
    assert_usage_error(*run(capsys, "simulate", "--bogus"), "unrecognized arguments")
    assert_usage_error(*run(capsys), "COMMAND")


def test_help_exits_zero(capsys):
    code, out, _ = run(capsys, "simulate", "--help")
    assert code == 0
    assert "exit codes" in out and "--touchdowns" in out and "--set" in out


# ------------------------------------------------------------ runs
def test_json_run(capsys):
    code, out, err = run(capsys, "simulate", "-n", "3", "--json")
    assert code == 0
    assert err == ""  # no progress bar with --json
    data = json.loads(out)
    assert data["status"] == "completed"
    assert len(data["touchdowns"]) == 4  # the start, then 3
    for row in data["touchdowns"]:
        assert {"t", "h", "hd", "th", "thd", "leg", "spring"} <= set(row)
        assert row["leg"] in (1, 2) and row["spring"] in ("k1", "k2")
    assert data["touchdowns"][0]["t"] == 0.0
    assert data["touchdowns"][0]["leg"] == 1  # default start tilts onto the k1 leg
    assert set(data["parameters"]) == {"M", "J", "w", "l0", "g", "k1", "k2", "B1", "B2", "gamma"}
    assert data["model"]["variant"] == "damped"
    half = data["last_half_stride"]
    assert half[0].startswith("TD") and half[-1].startswith("TD")


def test_damped_default_converges_to_mirrored_fixed_point(capsys):
    code, out, _ = run(capsys, "simulate", "--touchdowns", "60", "--json")
    assert code == 0
    tds = json.loads(out)["touchdowns"]
    hd, th, thd = FIXED_POINT
    last = tds[-2:]
    # in the physical frame th alternates sign; the dominant gait lands on the k1 leg
    assert last[0]["th"] * last[1]["th"] < 0
    assert {r["leg"] for r in last} == {1, 2}
    for r in last:
        assert abs(abs(r["th"]) - th) < 1e-5
        assert abs(r["hd"] - hd) < 1e-5
        assert abs(math.copysign(1, r["th"]) * r["thd"] - thd) < 1e-4
        assert r["spring"] == "k1" and r["soft"]


def test_rolling_over_is_a_status_not_an_error(capsys):
    code, out, err = run(capsys, "simulate", "--init", "0.0,-0.59,80", "--json")
    assert code == EXIT_STOPPED
    assert err == ""
    data = json.loads(out)
    assert data["status"] == "terminal" and data["terminal"] == "roll_over"
    assert data["last_half_stride"][-1] == "roll_over"


def test_text_output_and_negative_init(capsys):
    code, out, _ = run(capsys, "simulate", "-n", "2", "--init", "-0.05,-0.59,0")
    assert code == 0
    assert "status  completed" in out
    assert "last half-stride:" in out
    # th < 0: leg 2 (the k2 leg in assignment A) lands first
    row0 = next(line for line in out.splitlines() if line.split()[:1] == ["0"])
    assert row0.rstrip().endswith("2 (k2, stiff)")


def test_text_output_of_a_stopped_run(capsys):
    code, out, _ = run(capsys, "simulate", "--init", "0,-0.59,80")
    assert code == EXIT_STOPPED
    assert "status  terminal (roll_over)" in out


def test_model_options(capsys):
    code, out, _ = run(capsys, "simulate", "-n", "2", "--model", "conservative", "--json")
    data = json.loads(out)
    assert code == 0
    assert set(data["parameters"]) == {"M", "J", "w", "l0", "g", "k1", "k2"}
    assert data["touchdowns"][-1]["t"] > 0
    for opts in (["--small-angle"], ["--liftoff", "unilateral"]):
        code, out, _ = run(capsys, "simulate", "-n", "2", "--json", *opts)
        assert code == 0, out


def test_model_from_args_recomputes_derived_inertia():
    args = build_parser().parse_args(["simulate", "--set", "M=6.6", "--set", "k1=1200"])
    setup = model_from_args(args)
    assert setup.overrides == {"M": 6.6, "k1": 1200.0}
    assert setup.params["J"] == pytest.approx(6.6 * 0.08**2 / 3)
    assert setup.p.shape == (setup.system.np,)
    args = build_parser().parse_args(["simulate", "--set", "M=6.6", "--set", "J=0.01"])
    assert model_from_args(args).params["J"] == 0.01


def test_t_max_limit_is_a_physical_stop(capsys):
    code, out, _ = run(capsys, "simulate", "-n", "50", "--t-max", "0.5", "--json")
    assert code == EXIT_STOPPED
    assert json.loads(out)["status"] == "time_limit"


# ------------------------------------------------------------ subprocess
def run_module(*argv):
    return subprocess.run(
        [sys.executable, "-m", "edubot_opt", *argv],
        capture_output=True, text=True, timeout=120,
    )


@pytest.mark.parametrize(
    "argv",
    [
        ("simulate", "--set", "k1=-1"),
        ("simulate", "--set", "nope=1"),
        ("simulate", "--init", "a,b,c"),
    ],
)
def test_module_usage_errors_are_one_line(argv):
    proc = run_module(*argv)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("edubot-opt: error: ")
    assert proc.stdout == ""


def test_module_roll_over_exit_code():
    proc = run_module("simulate", "--init", "0.0,-0.59,80", "--json")
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr
    assert json.loads(proc.stdout)["terminal"] == "roll_over"
