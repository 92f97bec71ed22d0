"""Output paths are checked before any work, in every command (issue 12, case 10).

Each bad path is a usage error (exit 2, one line naming the option) raised
before the first solve: the solvers are replaced by functions that fail the
test if they are reached.
"""

from __future__ import annotations

import json
import os
import tempfile

import pytest
from cli_helpers import assert_usage_error, run

from edubot_opt.cli import common

BALL = ["continue", "--model", "bouncing_ball", "--param", "A"]


@pytest.fixture
def no_work(monkeypatch):
    """Fail if a command starts solving or simulating."""
    def forbidden(*a, **k):
        raise AssertionError("the command started working before checking its outputs")

    from edubot_opt.cli import continue_, diagram, fixed_point

    monkeypatch.setattr(continue_, "_start_gait", forbidden)
    monkeypatch.setattr(fixed_point, "_solve", forbidden)
    monkeypatch.setattr(fixed_point, "solve_period_gait", forbidden)
    monkeypatch.setattr(diagram, "named_provider", forbidden)
    import edubot_opt.paper.figures as pf

    monkeypatch.setattr(pf, "make_figures", forbidden)


def _sweep_file(path) -> None:
    """A netCDF file like the ones ``sweep --out`` writes (schema attribute included)."""
    import numpy as np
    import xarray as xr

    ds = xr.Dataset({"q0": ("k1", np.zeros(2))}, coords={"k1": [1.0, 2.0]},
                    attrs={"schema": "edubot_opt.study.sweep", "schema_version": 1})
    ds.to_netcdf(path, engine="scipy")


# ------------------------------------------------------------------ empty names
@pytest.mark.parametrize("argv, option", [
    (["continue", "--out", ""], "--out"),
    (["continue", "--plot", ""], "--plot"),
    (["fixed-point", "--report", ""], "--report"),
    (["diagram", "--from", "1000", "--to", "1010", "--out", ""], "--out"),
    (["diagram", "--from", "1000", "--to", "1010", "--plot", ""], "--plot"),
    (["figures", "--out", ""], "--out"),
])
def test_empty_names_are_usage_errors(capsys, no_work, argv, option):
    code, out, err = run(capsys, *argv)
    assert_usage_error(code, out, err, option, "''")


# ------------------------------------------------------------------ kernel file systems, devices
@pytest.mark.parametrize("argv, option", [
    (["fixed-point", "--report", "/proc/x.md"], "--report"),
    (["continue", "--out", "/proc/x.json"], "--out"),
    (["continue", "--plot", "/sys/x"], "--plot"),
    (["diagram", "--from", "1000", "--to", "1010", "--out", "/proc/self/x.json"], "--out"),
    (["figures", "--out", "/proc/figs"], "--out"),
])
def test_proc_and_sys_are_refused_before_the_solve(capsys, no_work, argv, option):
    code, out, err = run(capsys, *argv)
    assert_usage_error(code, out, err, option, "kernel file system")


def test_a_device_is_never_replaced(capsys, no_work):
    before = os.stat("/dev/null")
    code, out, err = run(capsys, "continue", "--out", "/dev/null")
    assert_usage_error(code, out, err, "--out", "not a regular file")
    after = os.stat("/dev/null")
    assert (after.st_ino, after.st_mode) == (before.st_ino, before.st_mode)


# ------------------------------------------------------------------ folders
def test_a_name_ending_in_a_separator_is_refused(capsys, no_work, tmp_path):
    code, out, err = run(capsys, "continue", "--out", f"{tmp_path}/new/")
    assert_usage_error(code, out, err, "--out", "folder separator")
    code, out, err = run(capsys, "continue", "--plot", f"{tmp_path}/")
    assert_usage_error(code, out, err, "--plot", "folder separator")


def test_missing_folders_are_created_only_with_mkdir(capsys, no_work, tmp_path):
    deep = tmp_path / "a" / "b"
    for argv in (["continue", "--out", f"{deep}/branch.json"],
                 ["continue", "--plot", f"{deep}/run"],
                 ["fixed-point", "--report", f"{deep}/r.md"],
                 ["figures", "--out", f"{deep}/figs"]):
        code, out, err = run(capsys, *argv)
        assert_usage_error(code, out, err, "does not exist", "--mkdir")
    assert not (tmp_path / "a").exists()


def test_mkdir_creates_the_folders(capsys, tmp_path):
    out_file = tmp_path / "a" / "b" / "branch.json"
    code, out, err = run(capsys, *BALL, "--max-points", "1", "--out", str(out_file),
                         "--plot", str(tmp_path / "p" / "run"), "--mkdir")
    assert code == 0, err
    from edubot_opt.io.persistence import load_branch

    assert len(load_branch(out_file).points) == 1
    assert (tmp_path / "p" / "run_bifurcation.png").exists()


def test_figures_out_a_read_only_folder_fails_at_once(capsys, no_work, tmp_path, monkeypatch):
    target = tmp_path / "ro"
    target.mkdir()
    real = tempfile.mkstemp

    def mkstemp(*a, dir=None, **k):  # root ignores chmod; refuse as a read-only mount does
        if dir is not None and os.path.abspath(dir) == str(target):
            raise PermissionError(13, "Permission denied")
        return real(*a, dir=dir, **k)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    code, out, err = run(capsys, "figures", "--out", str(target))
    assert_usage_error(code, out, err, "--out", "cannot write", "Permission denied")


def test_figures_out_a_file(capsys, no_work, tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    code, out, err = run(capsys, "figures", "--out", str(f))
    assert_usage_error(code, out, err, "--out", "not a directory")


# ------------------------------------------------------------------ files of another kind
def test_continue_out_onto_a_sweep_file_is_refused(capsys, no_work, tmp_path):
    nc = tmp_path / "kw.nc"
    _sweep_file(nc)
    before = nc.read_bytes()
    code, out, err = run(capsys, "continue", "--out", str(nc))
    assert_usage_error(code, out, err, "--out", "edubot_opt.study.sweep", "netCDF",
                       "not overwritten")
    assert nc.read_bytes() == before


def test_continue_out_onto_a_diagram_file_is_refused(capsys, no_work, tmp_path):
    f = tmp_path / "d.json"
    f.write_text(json.dumps({"schema": "edubot_opt.diagram", "schema_version": 1}))
    code, out, err = run(capsys, "continue", "--out", str(f))
    assert_usage_error(code, out, err, "--out", "edubot_opt.diagram", "not a branch file")


def test_diagram_out_onto_a_branch_file_is_refused(capsys, no_work, tmp_path):
    f = tmp_path / "b.json"
    f.write_text(json.dumps({"schema": "edubot_opt.branch", "schema_version": 1}))
    code, out, err = run(capsys, "diagram", "--from", "1000", "--to", "1010", "--out", str(f))
    assert_usage_error(code, out, err, "--out", "edubot_opt.branch", "not a diagram file")


@pytest.mark.parametrize("content, kind", [
    (b"\x89PNG\r\n\x1a\n....", "PNG"),
    (b'{"schema": "edubot_opt.branch", "payload": {}}', "edubot_opt.branch"),
    (b"CDF\x01\x00\x00\x00\x00", "netCDF"),
])
def test_report_onto_a_data_file_is_refused(capsys, no_work, tmp_path, content, kind):
    f = tmp_path / "r.md"
    f.write_bytes(content)
    code, out, err = run(capsys, "fixed-point", "--report", str(f))
    assert_usage_error(code, out, err, "--report", kind, "not overwritten")
    assert f.read_bytes() == content


def test_plot_onto_a_data_file_is_refused(capsys, no_work, tmp_path):
    f = tmp_path / "run_spectral_radius.pdf"
    f.write_text('{"schema": "edubot_opt.branch"}')
    code, out, err = run(capsys, "continue", "--plot", str(tmp_path / "run"))
    assert_usage_error(code, out, err, "--plot", "edubot_opt.branch")


def test_an_existing_branch_file_is_replaced(capsys, tmp_path):
    """Same kind: --out is rewritten (the branch of this run)."""
    f = tmp_path / "b.json"
    assert run(capsys, *BALL, "--max-points", "3", "--out", str(f))[0] == 0
    code, out, err = run(capsys, *BALL, "--max-points", "1", "--out", str(f))
    assert code == 0, err
    from edubot_opt.io.persistence import load_branch

    assert len(load_branch(f).points) == 1


# ------------------------------------------------------------------ the helpers
def test_check_writable_keeps_its_signature(tmp_path):
    common.check_writable(str(tmp_path / "x.nc"), "--out", False)
    with pytest.raises(common.ParameterError, match="does not exist"):
        common.check_writable(str(tmp_path / "no" / "x.nc"), "--out", False)
    common.check_writable(str(tmp_path / "new" / "x_stability.png"), "--plot", True)
    assert (tmp_path / "new").is_dir()  # create: the folders are made now
    with pytest.raises(common.ParameterError, match="is a directory"):
        common.check_writable(str(tmp_path), "--out", False)
    with pytest.raises(common.ParameterError, match="needs a file name"):
        common.check_writable("", "--out", False)


def test_file_kind(tmp_path):
    cases = {"e": (b"", "empty"), "t": (b"# report\n", "text"), "p": (b"%PDF-1.4", "pdf"),
             "j": (b'{"a": 1}', "json"), "b": (b"\xff\xfe\x00", "binary"),
             "s": (b'{\n "schema": "edubot_opt.diagram"}', "json:edubot_opt.diagram")}
    for name, (data, key) in cases.items():
        (tmp_path / name).write_bytes(data)
        assert common.file_kind(tmp_path / name)[0] == key
    _sweep_file(tmp_path / "kw.nc")
    assert common.file_kind(tmp_path / "kw.nc")[0] == "netcdf:edubot_opt.study.sweep"
