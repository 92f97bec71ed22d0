"""Sweeps of period-n gaits: the n-half-stride orbit at every grid point, from the command line.

The period-two orbit of ``edubot-paper`` (the one ``test_period_n`` continues in
k1) swept over two values of k1: each point is the orbit
:func:`~edubot_opt.orbit.periodic.solve_period_n` finds there from scratch, with
the multipliers of the two-half-stride map, and the file records ``half_strides``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import assert_usage_error, run

from edubot_opt.model.presets import get_preset
from edubot_opt.orbit.periodic import solve_period_n, word_half_strides
from edubot_opt.study.sweep import Status, load_sweep

#: a touchdown (hd, th, thd) of the period-two orbit of edubot-paper at k1 = 1000
Q2 = (-0.12611691, 0.04979630, -0.09683128)
INIT = f"{Q2[1]},{Q2[0]},{Q2[2]}"  # TH,HD,THD


def test_a_period_two_gait_is_swept(tmp_path, capsys):
    from edubot_opt_problems.edubot import edubot_model

    out = tmp_path / "p2.nc"
    code, text, err = run(capsys, "sweep", "--preset", "edubot-paper", "--period", "2",
                          "--init", INIT, "--grid", "k1=1000,998", "--workers", "1",
                          "--verify", "fast", "--out", str(out), "--json")
    assert code == 0, err
    d = json.loads(text)
    assert d["gait"] == "period-2" and d["half_strides"] == 2 and d["complete"]
    assert [p["half_strides"] for p in d["points"]] == [2, 2]
    assert [p["status"] for p in d["points"]] == ["converged", "converged"]
    ds = load_sweep(out)
    assert ds.attrs["half_strides"] == 2
    np.testing.assert_array_equal(ds.half_strides.values, [2, 2])
    # the second point was seeded by the first (a warm start of the period-two BVP)
    assert list(ds.seed_from.values) == [-1, 0]
    system = edubot_model("damped")
    for i in range(2):
        word = str(ds.sequence_words.values[int(ds.sequence_id.values[i])])
        assert word_half_strides(system, word) == 2
        assert int(ds.status.values[i]) == Status.CONVERGED
    # the seeded point against the orbit solved from scratch there (the start point is
    # solved by solve_period_n itself): the same BVP solved to 1e-12 from another guess,
    # measured differences <= 6e-14
    ref = solve_period_n(system, get_preset("edubot-paper").resolve({"k1": 998.0}), Q2, 2)
    assert ref.success, ref.message
    np.testing.assert_allclose(ds.z0.values[1], ref.z0, rtol=0, atol=1e-9)
    m = ds.multiplier_re.values[1] + 1j * ds.multiplier_im.values[1]
    assert len(m) == 3  # of the whole two-half-stride map
    np.testing.assert_allclose(np.sort_complex(m), np.sort_complex(ref.floquet().multipliers),
                               atol=1e-8)
    assert float(ds.spectral_radius.values[1]) == pytest.approx(
        ref.floquet().spectral_radius, abs=1e-9)


@pytest.mark.parametrize("argv, fragments", [
    (["--period", "2"], ["--period N needs --init"]),
    (["--period", "2", "--init", INIT, "--gait", "dominant"], ["--gait names a period-one"]),
    (["--period", "2", "--init", INIT, "--sequence", "TD1 TD2 MC2 MC1 LO1 LO2 TD2"],
     ["has 1 half-stride", "--period says 2"]),
    (["--init", INIT], ["--init belongs to --period N"]),
])
def test_period_usage_errors_are_one_line(capsys, argv, fragments):
    assert_usage_error(*run(capsys, "sweep", "--preset", "edubot-paper", "--grid",
                            "k1=1000,998", *argv), *fragments)


# ------------------------------------------------------------- continue --period
def test_a_period_two_gait_is_continued(tmp_path, capsys):
    # continue --period 2 --init: the start orbit solved by solve_period_n, then the
    # n-half-stride BVP continued; each point against the orbit solved from scratch there
    from edubot_opt_problems.edubot import edubot_model

    from edubot_opt.io.persistence import load_branch

    out = tmp_path / "p2.json"
    code, text, err = run(capsys, "continue", "--preset", "edubot-paper", "--period", "2",
                          "--init", INIT, "--param", "k1", "--to", "998", "--max-points", "4",
                          "--out", str(out), "--json")
    assert code == 0, err
    d = json.loads(text)
    assert d["gait"] == "period-2"
    assert [p["param"] for p in d["points"]][0] == 1000.0
    assert d["points"][-1]["param"] == pytest.approx(998.0, abs=1e-9)
    system = edubot_model("damped")
    branch = load_branch(out)
    last = branch.points[-1]
    assert word_half_strides(system, last.sequence) == 2
    ref = solve_period_n(system, get_preset("edubot-paper").resolve({"k1": 998.0}), Q2, 2)
    assert ref.success, ref.message
    # two solves of the same BVP to IPOPT's tolerance 1e-12 from different guesses
    np.testing.assert_allclose(last.z0, ref.z0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(last.multipliers),
                               np.sort_complex(ref.floquet().multipliers), atol=1e-8)


@pytest.mark.parametrize("argv, fragments", [
    (["--period", "2", "--init", INIT, "--gait", "dominant"], ["--gait belongs to"]),
    (["--sequence", "TD1 TD2 MC2 MC1 LO1 LO2 TD2"], ["--sequence belongs to --period N"]),
    (["--period", "2", "--init", INIT, "--resume", "--out", "x.json"], ["--resume continues"]),
])
def test_continue_period_usage_errors_are_one_line(capsys, argv, fragments):
    assert_usage_error(*run(capsys, "continue", "--preset", "edubot-paper", "--param", "k1",
                            *argv), *fragments)
