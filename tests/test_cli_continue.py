"""``edubot-opt continue`` and the branch figures of :mod:`edubot_opt.viz.branch`.

Kept fast: one short continuation of the dominant gait (k1 from 1000 to 1003,
a handful of points), usage errors that fail before any solve, and the
figures drawn from a branch built by hand.
"""

from __future__ import annotations

import contextlib
import io
import json
import math

import matplotlib
import numpy as np
import pytest
from cli_helpers import assert_usage_error, run

from edubot_opt.cli import continue_ as cli
from edubot_opt.cli.main import EXIT_OK, EXIT_STOPPED, main
from edubot_opt.continuation.engine import Branch, BranchPoint, ContinuationOptions, SpecialPoint

#: mirrored fixed point (hd, th, thd) of the damped edubot preset (see test_cli.py)
FIXED_POINT = (-0.32151403, 0.01986953, -0.77409563)
DOMINANT = ["TD1", "TD2", "MC2", "MC1", "LO1", "LO2", "TD2"]


# ------------------------------------------------------------ one short branch
@pytest.fixture(scope="module")
def short(tmp_path_factory):
    """``continue --to 1003 --json --out --plot`` run once for the module."""
    d = tmp_path_factory.mktemp("continue")
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        code = main(["continue", "--gait", "dominant", "--param", "k1", "--to", "1003",
                     "--json", "--out", str(d / "branch.json"), "--plot", str(d / "fig")])
    return code, buf.getvalue(), err.getvalue(), d


def test_json_is_one_object_with_the_documented_keys(short):
    code, out, err, _ = short
    assert code == EXIT_OK, err
    assert len(out.strip().splitlines()) == 1
    doc = json.loads(out)
    for key in ("points", "special_points", "status", "message"):
        assert key in doc
    assert doc["status"] == "completed", doc["message"]
    assert doc["param"] == "k1" and doc["gait"] == "dominant"
    pts = doc["points"]
    assert len(pts) >= 3
    for p in pts:
        assert set(p["touchdown"]) == {"h", "hd", "th", "thd"}
        assert all(set(m) == {"re", "im", "abs"} for m in p["multipliers"])
        assert len(p["multipliers"]) == 3
        assert isinstance(p["stable"], bool)
        assert p["sequence"] == DOMINANT
        # the preset gait is stable (|lambda| = 0.796 measured) on this short range
        assert p["stable"] and p["spectral_radius"] < 1
        rho = max(math.hypot(m["re"], m["im"]) for m in p["multipliers"])
        assert rho == pytest.approx(p["spectral_radius"], rel=1e-12)
    # the branch starts on the preset gait and k1 increases to the target
    first = pts[0]
    assert first["param"] == 1000.0
    td = first["touchdown"]
    np.testing.assert_allclose((td["hd"], td["th"], td["thd"]), FIXED_POINT, atol=1e-7)
    ks = [p["param"] for p in pts]
    assert all(b > a for a, b in zip(ks, ks[1:], strict=False))
    assert ks[-1] == pytest.approx(1003.0, abs=0.05)
    # as k1 grows towards k2 the touchdown roll angle grows (0.0199 -> 0.0219 rad measured)
    assert pts[-1]["touchdown"]["th"] > td["th"]
    sps = doc["special_points"]
    assert [s["type"] for s in sps] == ["end"]
    for s in sps:
        assert {"type", "param", "point"} <= set(s)
        assert set(s["point"]["touchdown"]) == {"h", "hd", "th", "thd"}


def test_out_and_plot_files(short):
    code, out, _, d = short
    assert code == EXIT_OK
    doc = json.loads(out)
    path = d / "branch.json"
    assert doc["saved"]["path"] == str(path)
    assert path.stat().st_size > 0
    try:
        from edubot_opt.io.persistence import load_branch
    except ImportError:
        saved = json.loads(path.read_text())
        assert len(saved["points"]) == len(doc["points"])
    else:
        b = load_branch(path)
        assert len(b.points) == len(doc["points"])
        assert b.param == "k1" and b.status == "completed"
    for suffix in ("bifurcation", "spectral_radius", "max_roll"):
        for ext in ("png", "pdf"):
            f = d / f"fig_{suffix}.{ext}"
            assert f.stat().st_size > 1000, f
            assert str(f) in doc["figures"]
    assert not list(d.glob(".*tmp")), "temporary files left behind"


def test_text_output(capsys):
    code, out, err = run(capsys, "continue", "--to", "1001", "--max-points", "2")
    assert code == EXIT_OK, err
    assert "#" in out and "k1" in out and "sequence" in out
    assert "TD1 TD2 MC2 MC1 LO1 LO2 TD2" in out
    assert "status  max_points" in out or "status  completed" in out


# ------------------------------------------------------------ usage errors
@pytest.mark.parametrize(
    "argv, fragments",
    [
        (["--param", "stiffness"], ["'stiffness'", "valid names: M, J, w, l0, g, k1, k2"]),
        (["--param", "energy"], ["--param energy needs --model conservative"]),
        (["--param", "B1", "--model", "conservative"], ["'B1'", "k1, k2, energy"]),
        (["--to", "-5"], ["k1 = -5.0", "> 0"]),
        (["--to", "nan"], ["--to", "finite"]),
        (["--gait", "sideways"], ["--gait", "invalid choice"]),
        (["--max-points", "0"], ["--max-points"]),
        (["--set", "k1=abc"], ["k1"]),
        (["--energy", "3.8"], ["--energy needs --model conservative"]),
        # output paths are checked before the (long) continuation starts
        (["--out", "/nonexistent-dir-edubot/branch.json"], ["--out", "does not exist"]),
        (["--out", "/"], ["--out", "is a directory"]),
    ],
)
def test_bad_options_exit_2_with_one_line(capsys, argv, fragments):
    code, out, err = run(capsys, "continue", *argv)
    assert_usage_error(code, out, err, *fragments)


# ------------------------------------------------------------ exit codes without solving
class _FakeSolution:
    sequence = tuple(DOMINANT)

    def touchdown(self):
        return {"h": 0.1, "hd": -0.3, "th": 0.02, "thd": -0.7}


def test_start_gait_not_found_exits_3(capsys, monkeypatch):
    monkeypatch.setattr(cli, "_start_gait", lambda setup, gait, energy: (None, "no such gait"))
    code, out, err = run(capsys, "continue", "--to", "1010", "--json")
    assert code == EXIT_STOPPED
    doc = json.loads(out)
    assert doc["status"] == "start_not_found" and doc["message"] == "no such gait"
    assert doc["points"] == [] and doc["special_points"] == []
    code, out, err = run(capsys, "continue", "--to", "1010")
    assert code == EXIT_STOPPED and "start_not_found: no such gait" in out


def _stub_continue(special_type, status="completed"):
    def fake(sol, param, to=None, options=None, progress=None, branch=None, on_point=None):
        b = Branch("edubot-damped-nonlinear", param, {}, options or ContinuationOptions())
        b.points.append(_point(1000.0, True))
        b.points.append(_point(1001.0, True))
        b.special_points.append(SpecialPoint(special_type, 1000.5, b.points[-1]))
        if progress is not None:
            progress(1001.0)
        if on_point is not None:
            on_point(b)
        b.status, b.message = status, "stub"
        return b

    return fake


@pytest.mark.parametrize(
    "extra, special, status, expected, code_expected",
    [
        ([], "fold", "completed", "fold", EXIT_OK),  # stops at the first fold
        (["--through-folds"], "fold", "completed", "completed", EXIT_OK),
        ([], "period_doubling", "ended", "ended", EXIT_OK),
        ([], "period_doubling", "max_points", "max_points", EXIT_OK),
        ([], "period_doubling", "stalled", "stalled", cli.EXIT_FAILED),
    ],
)
def test_branch_status_and_exit_codes(capsys, monkeypatch, extra, special, status, expected,
                                      code_expected):
    import edubot_opt.continuation.engine as continuation

    monkeypatch.setattr(cli, "_start_gait", lambda setup, gait, energy: (_FakeSolution(), "ok"))
    monkeypatch.setattr(continuation, "continue_gait", _stub_continue(special, status))
    code, out, err = run(capsys, "continue", "--to", "1100", "--json", *extra)
    assert code == code_expected
    doc = json.loads(out)
    assert doc["status"] == expected
    if expected == "fold":
        assert "folds at k1 = 1000.5" in doc["message"]


# ------------------------------------------------------------ figures
def _point(k1, stable, th=None, measures=True):
    th = 0.02 + 1e-4 * (k1 - 1000) if th is None else th
    rho = 0.8 if stable else 1.2
    m = np.array([-rho, 0.3 + 0.1j, 0.3 - 0.1j])
    return BranchPoint(
        param=k1, sequence=tuple(DOMINANT), z0=np.array([0.1, -0.32, th, -0.77 + 1e-4 * k1]),
        q0=np.array([-0.32, th, -0.77]), durations=np.full(6, 0.04), period=0.24,
        multipliers=m, stable=stable, spectral_radius=rho, error_estimate=1e-12,
        residual=1e-14, measures={"max_abs_th": 0.2 + 1e-5 * k1} if measures else {},
    )


def _fake_branch(offset=0.0, measures=True):
    ks = np.linspace(1000, 1250, 26)
    b = Branch("edubot-damped-nonlinear", "k1", {"k1": 1000.0}, ContinuationOptions())
    b.points = [_point(k, k < 1196.45, th=offset + 0.02 + 1e-4 * (k - 1000), measures=measures)
                for k in ks]
    b.special_points = [
        SpecialPoint("period_doubling", 1196.45, _point(1196.45, True, offset + 0.0396)),
        SpecialPoint("stability_change", 1196.45, _point(1196.45, True, offset + 0.0396)),
        SpecialPoint("fold", 1230.0, _point(1230.0, False, offset + 0.043)),
        SpecialPoint("neimark_sacker", 1100.0, _point(1100.0, True, offset + 0.03)),
        SpecialPoint("branch_point", 1150.0, _point(1150.0, True, offset + 0.035)),
        SpecialPoint("sequence_change", 1214.28, _point(1214.28, False, offset + 0.0414)),
        SpecialPoint("sequence_change", 1240.0, None),  # no point: not marked, no error
        SpecialPoint("end", 1250.0, b.points[-1]),
    ]
    b.status = "ended"
    return b


def test_plot_functions_write_png_and_pdf(tmp_path):
    from edubot_opt.viz.branch import (
        plot_bifurcation,
        plot_max_roll,
        plot_spectral_radius,
        save_figure,
    )

    dom, sup = _fake_branch(), _fake_branch(offset=-0.05)
    figs = {
        "bif": plot_bifurcation(dom),
        "bif2": plot_bifurcation([dom, sup], labels=["dominant", "suppressed"]),
        "rho": plot_spectral_radius([dom, sup]),
        "roll": plot_max_roll(dom),
        "roll_none": plot_max_roll(_fake_branch(measures=False)),
    }
    assert len(figs["bif"].axes) == 2
    # stable part solid, unstable part dashed
    styles = {ln.get_linestyle() for ln in figs["bif"].axes[0].lines}
    assert {"-", "--"} <= styles
    for name, fig in figs.items():
        paths = save_figure(fig, tmp_path / "sub" / name)
        assert [p.suffix for p in paths] == [".png", ".pdf"]
        for p in paths:
            assert p.stat().st_size > 1000
        assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert paths[1].read_bytes()[:5] == b"%PDF-"
    assert not list((tmp_path / "sub").glob(".*")), "temporary files left behind"
    # an explicit suffix on the stem is not doubled
    assert save_figure(figs["bif"], tmp_path / "x.png")[0].name == "x.png"


def test_plots_do_not_touch_pyplot_state():
    from edubot_opt.viz.branch import plot_bifurcation

    plt = pytest.importorskip("matplotlib.pyplot")
    before = plt.get_fignums()
    fig = plot_bifurcation(_fake_branch())
    assert plt.get_fignums() == before
    assert fig.canvas.get_default_filetype() == "png"
    assert matplotlib.get_backend()  # works whatever the backend


def test_plot_into_given_axes_and_errors():
    from matplotlib.figure import Figure

    from edubot_opt.viz.branch import plot_bifurcation, plot_spectral_radius

    fig = Figure()
    axes = fig.subplots(2, 1)
    assert plot_bifurcation(_fake_branch(), ax=axes) is fig
    assert plot_spectral_radius(_fake_branch(), ax=axes[0]) is fig
    with pytest.raises(ValueError, match="expected 2 axes"):
        plot_bifurcation(_fake_branch(), ax=axes[0])
    with pytest.raises(ValueError, match="labels"):
        plot_bifurcation([_fake_branch()], labels=["a", "b"])
    with pytest.raises(ValueError, match="no branch"):
        plot_bifurcation([])
