"""Stability report, its simulation check, named gaits, and ``edubot-opt fixed-point``."""

from __future__ import annotations

import io
import json
import math
import os

import numpy as np
import pytest
from cli_helpers import assert_usage_error, run
from edubot_opt_problems.edubot import (
    EDUBOT,
    default_energy,
    edubot_gait,
    edubot_model,
)

from edubot_opt.cli.main import EXIT_OK, EXIT_STOPPED
from edubot_opt.core.errors import GaitError
from edubot_opt.io.report import confirm_by_simulation, stability_report

# 8-digit constants: not all are the rounding of the converged values (th of Q_CONSERVATIVE
# is 7e-9 off the BVP's 0.1051673270), so they are checked to 1e-8 (2e-8 as arrays); the
# BVP values are accurate to ~1e-11 on any machine, well inside that.
#: damped edubot preset, dominant gait (A frame, just before touchdown)
Q_DAMPED = (-0.32151403, 0.01986953, -0.77409563)
RHO_DAMPED = 0.79641178
#: conservative edubot preset at E0, dominant gait and its leading multiplier
Q_CONSERVATIVE = (-0.42350133, 0.10516732, -1.36589942)
LEAD_CONSERVATIVE = -1.33687441
#: damped edubot preset, suppressed gait (first touchdown on k2)
Q_SUPPRESSED_DAMPED = (-0.14630227, -0.25684926, -1.92221829)
#: conservative edubot preset at E0, suppressed gait (first touchdown on k2)
Q_SUPPRESSED_CONSERVATIVE = (-0.49741313, -0.06214233, -1.22557341)


def _conservative_params():
    system = edubot_model("conservative")
    return system, {k: v for k, v in EDUBOT.resolve().items() if k in system.parameter_names}


@pytest.fixture(scope="module")
def damped():
    system = edubot_model("damped")
    sol = edubot_gait(system, EDUBOT.resolve(), "dominant")
    assert sol.success, sol.message
    return sol, confirm_by_simulation(sol)


@pytest.fixture(scope="module")
def conservative():
    system, p = _conservative_params()
    sol = edubot_gait(system, p, "dominant")
    assert sol.success, sol.message
    return sol


# ------------------------------------------------------------ named gaits
def test_dominant_gait_of_the_damped_preset(damped):
    sol, _ = damped
    np.testing.assert_allclose(sol.q0, Q_DAMPED, atol=2e-8)
    assert " ".join(sol.sequence) == "TD1 TD2 MC2 MC1 LO1 LO2 TD2"
    assert sol.touchdown()["th"] > 0  # lands first on leg 1, the k1 spring
    assert sol.floquet().spectral_radius == pytest.approx(RHO_DAMPED, abs=1e-7)


def test_dominant_gait_of_the_conservative_preset_is_unstable(conservative):
    np.testing.assert_allclose(conservative.q0, Q_CONSERVATIVE, atol=2e-8)
    fl = conservative.floquet()
    assert fl.leading.real == pytest.approx(LEAD_CONSERVATIVE, abs=1e-6)
    assert not fl.stable
    # area preservation on the energy level
    assert abs(np.prod(fl.multipliers) - 1) < 1e-6


def test_suppressed_gait_of_the_conservative_preset():
    system, p = _conservative_params()
    sol = edubot_gait(system, p, "suppressed")
    assert sol.success, sol.message
    np.testing.assert_allclose(sol.q0, Q_SUPPRESSED_CONSERVATIVE, atol=2e-8)
    assert sol.sequence[0] == "TD2" and sol.touchdown()["th"] < 0  # the k2 spring first
    assert sol.energy == pytest.approx(default_energy(p))
    fl = sol.floquet()
    assert not fl.stable
    assert fl.spectral_radius == pytest.approx(4.6162028, abs=1e-5)


@pytest.mark.slow  # the command-line test of both gaits checks the same gait
def test_suppressed_gait_of_the_damped_preset_is_unstable():
    sol = edubot_gait(edubot_model("damped"), EDUBOT.resolve(), "suppressed")
    assert sol.success, sol.message
    np.testing.assert_allclose(sol.q0, Q_SUPPRESSED_DAMPED, atol=2e-8)
    # the stiff leg lands first, lifts off and lands again during the soft leg's stance
    assert " ".join(sol.sequence) == "TD2 MC2 TD1 LO2 TD2 MC1 MC2 LO2 LO1 TD1"
    fl = sol.floquet()
    assert fl.leading.real == pytest.approx(-2.1877805, abs=1e-6)
    assert not fl.stable


def test_named_gait_input_errors():
    system = edubot_model("damped")
    p = EDUBOT.resolve()
    with pytest.raises(GaitError, match="gait = 'fast' is invalid; valid gaits: dominant"):
        edubot_gait(system, p, "fast")
    with pytest.raises(GaitError, match="only for the conservative model"):
        edubot_gait(system, p, "dominant", energy=4.0)
    with pytest.raises(GaitError, match="must start with TD1"):
        edubot_gait(system, p, "dominant", sequence="TD2 TD1 MC1 MC2 LO2 LO1 TD1")
    with pytest.raises(GaitError, match=r"event 1 \(XX1\) is impossible in mode A:comp/air"):
        edubot_gait(system, p, "dominant", sequence="TD1 XX1 TD2")


# ------------------------------------------------------------ confirmation
def test_confirmation_agrees_with_the_leading_multiplier(damped):
    _, c = damped
    assert c.agree, c.message
    assert c.predicted == pytest.approx(RHO_DAMPED, abs=1e-7)
    # the measurement is independent of the Floquet computation and much closer than the
    # tolerance: the leading multiplier is real and well separated from |0.534|
    assert c.observed == pytest.approx(RHO_DAMPED, rel=1e-3)
    assert len(c.fit) >= 20


@pytest.mark.parametrize("wrong", [0.3, 0.5338, 1.0])
def test_confirmation_disagrees_with_a_wrong_multiplier(damped, wrong):
    sol, c = damped
    bad = confirm_by_simulation(sol, multiplier=wrong, half_strides=12)
    assert not bad.agree
    assert "DISAGREES" in bad.message
    assert bad.predicted == pytest.approx(wrong)
    assert bad.observed == pytest.approx(c.observed, rel=1e-3)  # same measurement


def test_confirmation_of_an_unstable_gait_stops_in_the_linear_range(conservative):
    c = confirm_by_simulation(conservative)
    assert c.agree, c.message
    assert c.observed == pytest.approx(abs(LEAD_CONSERVATIVE), rel=1e-2)
    assert max(c.distances) > 1e-2  # it grew out of the linear range and stopped
    assert len(c.distances) < 31
    assert all(c.distances[i] <= 1e-2 for i in c.fit)


def test_confirmation_handles_a_complex_leading_pair():
    # an elliptic gait of the conservative model at E0 (leg 1 lands twice): multipliers
    # -0.496 +- 0.868i on the unit circle; the distance to the fixed point oscillates
    # with period ~3 (argument ~120 degrees) instead of shrinking or growing
    from edubot_opt.orbit.gaits import solve_gait

    system, p = _conservative_params()
    sol = solve_gait(system, p, (-0.51511068, 0.05144546, 0.97975047),
                     sequence="TD1 TD2 LO1 TD1 LO2 LO1 TD2", energy=default_energy(p))
    assert sol.success, sol.message
    fl = sol.floquet()
    assert abs(fl.leading.imag) > 0.8 and abs(abs(fl.leading) - 1) < 1e-6
    c = confirm_by_simulation(sol)
    d = np.array(c.distances)
    assert d.min() < 0.6 * d.max()  # it oscillates
    assert c.agree and c.observed == pytest.approx(1.0, abs=5e-3)
    assert not confirm_by_simulation(sol, multiplier=0.9).agree


def test_confirmation_of_a_failed_solution_says_so(damped):
    sol, _ = damped
    from dataclasses import replace

    failed = replace(sol, success=False, message="IPOPT did not converge (test)")
    c = confirm_by_simulation(failed)
    assert not c.agree and math.isnan(c.observed)
    assert "no gait to confirm" in c.message


# ------------------------------------------------------------ report
def test_report_has_every_section_with_the_solution_numbers(damped):
    sol, c = damped
    text = stability_report(sol, confirm=c)
    for heading in ("## Model", "## Parameters", "## Touchdown state", "## Event sequence",
                    "## Period", "## Stability", "## Accuracy and admissibility",
                    "## Confirmation by simulation"):
        assert f"\n{heading}\n" in text, heading
    fl = sol.floquet()
    z = sol.touchdown()
    assert f"| `th` | {z['th']:.10g} | rad |" in text
    assert f"| `hd` | {z['hd']:.10g} | m/s |" in text
    assert f"Word: `{' '.join(sol.sequence)}`" in text
    for t in sol.event_times:
        assert f"| {t:.10g} |" in text
    assert f"half-stride (mirrored): {sol.period:.10g} s" in text
    assert f"full stride: {2 * sol.period:.10g} s" in text
    for m in fl.multipliers:
        assert f"| {abs(m):.10g} |" in text
    for m in fl.full_stride:
        assert f"| {abs(m):.10g} |" in text
    assert f"spectral radius: {fl.spectral_radius:.10g}" in text
    assert "verdict: **stable**" in text
    assert "| flow direction |" in text
    assert f"residual (largest constraint violation): {sol.residual:.3g}" in text
    assert f"{sol.error_estimate:.3g}" in text
    assert "admissibility: admissible" in text
    assert "verdict: **confirmed**" in text
    assert f"{c.observed:.7g}" in text
    # parameters with their provenance from the preset (inferred from the values)
    assert "Preset `edubot`" in text
    assert "| `k1` | 1000 | N/m | paper: k1 = 1000 N/m" in text
    assert "| `gamma` | 1.5 | - | assumed:" in text


def test_report_marks_parameters_set_by_the_user(damped):
    sol, _ = damped
    text = stability_report(sol, preset="edubot", overrides={"gamma": 1.5}, confirm=False)
    assert "| `gamma` | 1.5 | - | set by user |" in text
    assert "set by user: gamma" in text
    assert "## Confirmation by simulation" not in text


def test_report_of_an_unstable_conservative_gait(conservative):
    text = conservative.report(confirm=False)
    assert "verdict: **unstable**: 1 non-trivial multiplier" in text
    assert "| energy |" in text  # the named trivial multipliers
    assert "Area preservation on the energy level" in text
    assert "posed at energy E = " in text


def test_report_of_a_missing_gait_gives_the_evidence():
    # with k1 = 1500 the damped EduBot settles onto landings alternating between the
    # springs (a double bounce), not onto a period-one dominant gait
    # (the seeds alone: the report does not depend on how far the search went, and the
    # full search's evidence is tested in test_gait_search)
    system = edubot_model("damped")
    sol = edubot_gait(system, EDUBOT.resolve({"k1": 1500.0}), "dominant", search=False)
    assert not sol.success
    assert "no dominant gait (first touchdown TD1, spring k1)" in sol.message
    assert "not a period-one dominant word TD1 ... TD2" in sol.message
    text = stability_report(sol, preset="edubot", overrides={"k1": 1500.0})
    assert "**No gait:**" in text
    assert f"IPOPT status: `{sol.ipopt_status}`" in text
    assert "admissibility: NOT admissible" in text
    assert "| `k1` | 1500 | N/m | set by user |" in text
    assert "## Stability" not in text


def test_plot_gait_returns_a_figure(damped):
    sol, _ = damped
    fig = sol.plot()
    axes = fig.get_axes()
    assert len(axes) == 2
    assert axes[0].get_ylabel().startswith("h") and axes[1].get_ylabel().startswith("th")
    assert len(axes[0].lines) >= 1
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    assert buf.getvalue()[:4] == b"\x89PNG"


# ------------------------------------------------------------ command line
JSON_KEYS = {"touchdown", "sequence", "durations", "period", "multipliers", "spectral_radius",
             "stable", "residual", "error_estimate", "admissible", "success", "message"}


def test_cli_fixed_point_json(capsys):
    code, out, err = run(capsys, "fixed-point", "--gait", "dominant", "--json")
    assert code == EXIT_OK, err
    d = json.loads(out)
    assert JSON_KEYS <= set(d)
    assert set(d["touchdown"]) == {"h", "hd", "th", "thd"}
    assert d["touchdown"]["th"] == pytest.approx(0.01986953, abs=1e-8)
    assert d["touchdown"]["hd"] == pytest.approx(Q_DAMPED[0], abs=1e-8)
    assert d["sequence"] == "TD1 TD2 MC2 MC1 LO1 LO2 TD2".split()
    assert d["period"] == pytest.approx(sum(d["durations"]))
    assert len(d["multipliers"]) == 3 and all({"re", "im"} <= set(m) for m in d["multipliers"])
    assert d["spectral_radius"] == pytest.approx(RHO_DAMPED, abs=1e-7)
    assert max(math.hypot(m["re"], m["im"]) for m in d["multipliers"]) == pytest.approx(
        d["spectral_radius"])
    assert d["stable"] is True and d["success"] is True and d["admissible"] is True
    assert d["residual"] < 1e-10 and d["error_estimate"] < 1e-8
    assert d["confirmation"]["agree"] is True


def test_cli_fixed_point_both_gaits_into_one_report(capsys, tmp_path):
    path = tmp_path / "report.md"
    code, out, err = run(capsys, "fixed-point", "--gait", "both", "--report", str(path))
    assert code == EXIT_OK, err
    assert f"report  {path}" in out
    assert "dominant gait: found" in out and "suppressed gait: found" in out
    assert "spectral radius 0.79641178: stable" in out
    assert "spectral radius 2.18778053: UNSTABLE" in out
    text = path.read_text()
    assert text.startswith("# Stability reports: dominant and suppressed gaits")
    assert "\n## Dominant gait\n" in text and "\n## Suppressed gait\n" in text
    assert text.count("\n### Stability\n") == 2
    assert text.count("\n### Confirmation by simulation\n") == 2
    assert "verdict: **stable**" in text and "verdict: **unstable**" in text
    assert os.listdir(tmp_path) == ["report.md"]  # the temporary file was renamed


def test_cli_conservative_reports_unstable(capsys):
    code, out, err = run(capsys, "fixed-point", "--model", "conservative", "--json")
    assert code == EXIT_OK, err
    d = json.loads(out)
    assert d["stable"] is False
    assert d["spectral_radius"] == pytest.approx(abs(LEAD_CONSERVATIVE), abs=1e-6)
    assert d["touchdown"]["th"] == pytest.approx(Q_CONSERVATIVE[1], abs=1e-8)
    _, p = _conservative_params()
    assert d["energy"] == pytest.approx(default_energy(p))  # E0 without --energy


def test_cli_missing_gait_exits_3_with_the_evidence(capsys, tmp_path):
    path = tmp_path / "k1500.md"
    # a tiny --time-limit: the seeds run, the search beyond them stops at once (the
    # full search is tested in test_gait_search)
    code, out, err = run(capsys, "fixed-point", "--set", "k1=1500", "--json",
                         "--report", str(path), "--time-limit", "0.001")
    assert code == EXIT_STOPPED
    assert "the search's time limit" in json.loads(out)["message"]
    d = json.loads(out)
    assert JSON_KEYS <= set(d)
    assert d["success"] is False and d["multipliers"] == [] and d["stable"] is None
    assert "no dominant gait" in d["message"]
    assert d["report"] == str(path)
    assert "**No gait:**" in path.read_text()


@pytest.mark.parametrize(
    ("argv", "fragments"),
    [
        (["--sequence", "TD1 XX TD2"], ("event 1 (XX) is impossible",)),
        (["--sequence", "TD2 TD1 MC1 MC2 LO2 LO1 TD1"], ("must start with TD1",)),
        (["--sequence", "TD1 TD2"], ("does not close",)),
        (["--gait", "both", "--sequence", "TD1 TD2 MC2 MC1 LO1 LO2 TD2"], ("one gait",)),
        (["--energy", "4.0"], ("--energy needs --model conservative",)),
        (["--energy", "-1", "--model", "conservative"], ("expected a finite number > 0",)),
        (["--gait", "fast"], ("invalid choice: 'fast'",)),
        (["--report", "/nonexistent-dir/r.md"], ("does not exist",)),
    ],
)
def test_cli_fixed_point_usage_errors(capsys, argv, fragments):
    code, out, err = run(capsys, "fixed-point", *argv)
    assert_usage_error(code, out, err, *fragments)
    assert out == ""
