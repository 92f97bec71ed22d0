"""``edubot-opt sweep``: a small map through the command line, resume, usage errors.

Kept fast: one 2 x 2 sweep of the damped dominant gait in this process
(``--workers 1``) whose preset corner is the README's fixed point; the
usage errors fail before any solve.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from cli_helpers import assert_usage_error, run

from edubot_opt.cli.main import EXIT_FAILED, EXIT_OK, EXIT_STOPPED, main
from edubot_opt.study.sweep import Status, load_sweep

#: mirrored fixed point (hd, th, thd) of the damped edubot preset (README)
FIXED_POINT = (-0.32151403, 0.01986953, -0.77409563)
GRID = ["--grid", "gamma=1.5,1.52", "--grid", "B1=8,7.8", "--tie", "B2=B1"]


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    out = d / "map.nc"
    import contextlib
    import io

    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        code = main(["sweep", *GRID, "--workers", "1", "--out", str(out), "--json",
                     "--plot", str(d / "map")])
    return code, buf.getvalue(), err.getvalue(), d


def test_json_and_file(swept):
    code, out, err, d = swept
    assert code == EXIT_OK, err
    obj = json.loads(out)
    assert obj["complete"] is True and obj["backend"] == "serial" and obj["workers"] == 1
    assert obj["grid"] == [{"name": "gamma", "values": [1.5, 1.52]},
                           {"name": "B1", "values": [8.0, 7.8]}]
    assert obj["ties"] == [{"name": "B2", "source": "B1", "factor": 1.0}]
    assert sum(obj["counts"].values()) == 4 and obj["counts"]["pending"] == 0
    assert len(obj["points"]) == 4
    first = obj["points"][0]
    assert first["values"] == {"gamma": 1.5, "B1": 8.0}
    assert first["status"] == "converged" and first["stable"] is True
    assert first["sequence"] == "TD1 TD2 MC2 MC1 LO1 LO2 TD2".split()
    td = first["touchdown"]
    assert (td["hd"], td["th"], td["thd"]) == pytest.approx(FIXED_POINT, abs=1e-8)
    assert first["spectral_radius"] == pytest.approx(0.7964, abs=1e-4)
    assert 0.0 < first["max_roll"] < 0.5
    ds = load_sweep(d / "map.nc")
    assert ds.status.dims == ("gamma", "B1")
    np.testing.assert_array_equal(ds.B2.values, ds.B1.values)
    assert int(ds.status.values[0, 0]) == Status.CONVERGED
    assert sorted(p.name for p in d.glob("map_*.png")) == [
        "map_max_roll.png", "map_sequences.png", "map_stability.png"]
    assert obj["figures"] and all(f.endswith((".png", ".pdf")) for f in obj["figures"])


def test_rerun_resumes_and_text_output(swept, capsys):
    _, _, _, d = swept
    code, out, err = run(capsys, "sweep", *GRID, "--workers", "1", "--out", str(d / "map.nc"))
    assert code == EXIT_OK, err
    assert "0 points solved (4 taken from --out), 0 BVP solves" in out
    assert "gait    dominant:" in out and "TD1 TD2 MC2 MC1 LO1 LO2 TD2" in out
    assert "status  complete" in out


def test_max_points_stops_with_exit_3(tmp_path, capsys):
    out_file = tmp_path / "part.nc"
    code, out, err = run(capsys, "sweep", "--grid", "gamma=1.5,1.51", "--workers", "1",
                         "--max-points", "1", "--out", str(out_file))
    assert code == EXIT_STOPPED, err
    assert "incomplete" in out
    ds = load_sweep(out_file)
    assert int(np.sum(ds.status.values != Status.PENDING)) == 1


@pytest.mark.parametrize("argv, fragments", [
    (["--grid", "k3=1:2:3"], ["'k3' is not a parameter", "valid names: M, J"]),
    (["--grid", "gamma=1:2"], ["--grid", "expected NAME=START:STOP:N"]),
    (["--grid", "gamma=0.5:1.5:3"], ["grid point gamma = 0.5", "valid range"]),
    (["--grid", "gamma=1.4:1.6:3", "--tie", "B2=k1"], ["source 'k1' must be a swept"]),
    (["--grid", "gamma=1.4:1.6:3", "--tie", "B2=x*B1"], ["FACTOR 'x'"]),
    (["--grid", "gamma=1.4:1.6:3", "--set", "gamma=1.5"], ["gamma is both set"]),
    (["--grid", "gamma=1.4:1.6:3", "--workers", "2", "--scheduler", "tcp://h:1"],
     ["not allowed with argument"]),
    (["--grid", "gamma=1.4:1.6:3", "--plot", "x"], ["--plot draws maps of two"]),
    (["--grid", "gamma=1.4:1.6:3", "--energy", "1"], ["--energy needs --model conservative"]),
    (["--grid", "gamma=1.4:1.6:3", "--out", "/no/such/dir/x.nc"], ["does not exist"]),
    (["--grid", "gamma=1.4:1.6:3", "--restart-stride", "-1"], ["--restart-stride -1"]),
    (["--grid", "gamma=1.4:1.6:3", "--branch", "/no/such/branch.json"], ["branch"]),
    ([], ["--grid"]),
])
def test_usage_errors_are_one_line(capsys, argv, fragments):
    assert_usage_error(*run(capsys, "sweep", *argv), *fragments)


def test_out_file_of_another_sweep_is_refused(swept, capsys):
    _, _, _, d = swept
    code, out, err = run(capsys, "sweep", "--grid", "gamma=1.5,1.53", "--grid", "B1=8,7.8",
                         "--tie", "B2=B1", "--workers", "1", "--out", str(d / "map.nc"))
    assert_usage_error(code, out, err, "holds a sweep with another grid")


# ========================================================= issue 12: safety
def test_a_grid_over_the_size_limit_needs_yes(capsys):
    code, out, err = run(capsys, "sweep", "--grid", "gamma=1.4:1.6:101", "--grid",
                         "B1=7:8:101")
    assert_usage_error(code, out, err, "the grid has 10,201 points (101 x 101), more than "
                       "10,000", "MB", "give --yes to run it")


def test_workers_are_capped_at_the_cores(tmp_path, capsys):
    cores = len(os.sched_getaffinity(0))
    code, out, err = run(capsys, "sweep", "--grid", "gamma=1.5,1.51", "--workers", "1000",
                         "--max-points", "1", "--out", str(tmp_path / "m.nc"), "--json")
    assert code == EXIT_STOPPED, err
    assert err.strip() == (f"edubot-opt: note: --workers 1000 is more than the {cores} cores "
                           f"available; using {cores} (--force-workers to start 1000)")
    assert json.loads(out)["workers"] == cores


def test_failed_points_exit_4_and_are_tried_again(tmp_path, capsys, monkeypatch):
    from edubot_opt.orbit.solve import GaitSolver

    def broken(self, *a, **kw):
        raise RuntimeError("linear solver crashed (injected)")

    out_file = tmp_path / "f.nc"
    monkeypatch.setattr(GaitSolver, "solve", broken)
    code, out, err = run(capsys, "sweep", "--grid", "gamma=1.5", "--workers", "1",
                         "--out", str(out_file))
    assert code == EXIT_FAILED, err
    assert "1 failed" in out and "run again to re-attempt them" in out
    ds = load_sweep(out_file)
    assert int(ds.status.values[0]) == Status.FAILED and ds.attrs["complete"] == 0
    assert "linear solver crashed (injected)" in str(ds.message.values[0])
    monkeypatch.undo()
    code, out, err = run(capsys, "sweep", "--grid", "gamma=1.5", "--workers", "1",
                         "--out", str(out_file))
    assert code == EXIT_OK, err
    assert "1 points solved (0 taken from --out)" in out and "status  complete" in out


def test_an_edited_or_foreign_out_file_is_refused_untouched(swept, tmp_path, capsys):
    import xarray as xr

    _, _, _, d = swept
    with xr.open_dataset(d / "map.nc", engine="scipy", decode_times=False) as ds:
        ds = ds.load()
    ds["q0"].values = ds["q0"].values + 0.1
    edited = tmp_path / "edited.nc"
    ds.to_netcdf(edited, engine="scipy")
    before = edited.read_bytes()
    code, out, err = run(capsys, "sweep", *GRID, "--workers", "1", "--out", str(edited))
    assert_usage_error(code, out, err, "variable 'q0' does not match its checksum")
    assert edited.read_bytes() == before
    other = tmp_path / "branch.json"
    other.write_text('{"schema": "edubot_opt.branch"}')
    code, out, err = run(capsys, "sweep", *GRID, "--workers", "1", "--out", str(other))
    assert_usage_error(code, out, err, "is an edubot_opt.branch file", "not a sweep file")
    assert other.read_text() == '{"schema": "edubot_opt.branch"}'
