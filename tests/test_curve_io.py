"""Curve files (:func:`edubot_opt.io.persistence.save_curve`) and the parameter-plane plot.

The curves here are built by hand from the bouncing ball's closed forms
(:mod:`edubot_opt_problems.bouncing_ball`): the period-doubling curve
``A = A_pd(e)`` and the fold curve ``A = A_f(e)`` in the (A, e) plane, each point
with the closed-form orbit and multipliers. The file must give them back bit
for bit, refuse an edited or a one-parameter branch file, and the plot must
draw exactly these points, alone and over a small sweep of the same plane.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from edubot_opt_problems.bouncing_ball import (
    bouncing_ball_model,
    fold_amplitude,
    pd_amplitude,
    period_one_multipliers,
    period_one_orbit,
)

from edubot_opt.continuation import Branch, BranchPoint, ContinuationOptions, SpecialPoint
from edubot_opt.continuation.curve import Curve, CurveKind, CurveOptions, CurvePoint
from edubot_opt.core.errors import PersistenceError
from edubot_opt.io.persistence import (
    CURVE_SCHEMA,
    curve_document,
    load_branch,
    load_curve,
    payload_digest,
    save_branch,
    save_curve,
)

BASE = {"g": 9.81, "A": 0.3, "omega": 2 * math.pi, "e": 0.5}
E_VALUES = np.linspace(0.45, 0.55, 7)


def _point(A: float, e: float, kind: str, cls=CurvePoint) -> BranchPoint:
    """A curve point at ``(A, e)`` on the ball's period-one orbit (closed forms)."""
    params = {**BASE, "A": A, "e": e}
    phi, v = period_one_orbit(params)
    mult = period_one_multipliers(params)
    period = 2 * math.pi / BASE["omega"]
    crit = {"fold": 1.0, "pd": -1.0}[kind]
    extra = {"param2": float(e), "condition": {
        "multiplier": {"re": crit, "im": 0.0, "abs": 1.0}, "residual": 1e-13}} \
        if cls is CurvePoint else {}
    return cls(param=float(A), sequence=("impact", "impact"),
               z0=np.array([A * math.sin(phi), v, phi]), q0=np.array([phi, v]),
               durations=np.array([period]), period=period, multipliers=mult,
               stable=bool(np.max(np.abs(mult)) < 1), spectral_radius=float(np.max(np.abs(mult))),
               error_estimate=float("nan") if e == E_VALUES[3] else 1e-12, residual=1e-14,
               measures={"max_y": 0.1 * A}, w=np.linspace(0.0, 1.0, 5) * A,
               tangent=np.array([0.6, 0.8]), nodes=(2,), **extra,
               **({"x": np.array([0.1, 0.2, A / 0.3, e / 0.5])} if cls is CurvePoint else {}))


def ball_curve(kind: str = "pd") -> Curve:
    """The ball's PD (or fold) curve in (A, e) from the closed forms, built by hand."""
    amp = pd_amplitude if kind == "pd" else fold_amplitude
    pts = [_point(amp({**BASE, "e": e}), e, kind) for e in E_VALUES]
    curve = Curve(model=bouncing_ball_model().name, param="A", param2="e",
                  params=dict(BASE), options=CurveOptions(), points=pts,
                  kind=CurveKind(kind), boundary={})
    curve.special_points = [
        # one on a point (stored by reference), one between points (stored in full)
        SpecialPoint("resonance_1_2", pts[2].param, pts[2], {"param2": pts[2].param2,
                                                             "test": 1.5e-9}),
        SpecialPoint("fold_flip", pts[4].param, _point(pts[4].param, pts[4].param2, kind),
                     {"located": True}),
        SpecialPoint("end", pts[-1].param, pts[-1], {"reason": "left the bounds"}),
    ]
    curve.status = "completed"
    curve.message = "left the bounds e in [0.45, 0.55]"
    curve.bounds = {"e": (0.45, 0.55)}
    curve.elapsed = 0.25
    curve.scale = (0.3, 0.5)
    curve.points[1].x = None  # a point without the curve's unknowns is stored as such
    return curve


def assert_same_point(a, b) -> None:
    assert type(a) is type(b)
    for name in ("param", "period", "spectral_radius", "residual", "stable", "sequence",
                 "nodes", "measures"):
        assert getattr(a, name) == getattr(b, name), name
    for name in ("z0", "q0", "durations", "multipliers", "w", "tangent") + (
            ("x",) if isinstance(a, CurvePoint) else ()):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    # NaN (an unverified point's error estimate) must come back as NaN
    assert a.error_estimate == b.error_estimate or (math.isnan(a.error_estimate)
                                                    and math.isnan(b.error_estimate))
    if isinstance(a, CurvePoint):
        assert a.param2 == b.param2
        assert a.condition == b.condition


def assert_same_curve(a: Curve, b: Curve) -> None:
    assert (a.model, a.param, a.param2, a.kind, a.boundary, a.bounds) == (
        b.model, b.param, b.param2, b.kind, b.boundary, b.bounds)
    assert a.params == b.params and a.options == b.options and a.scale == b.scale
    assert (a.status, a.message) == (b.status, b.message)
    assert len(a.points) == len(b.points)
    for p, q in zip(a.points, b.points, strict=True):
        assert_same_point(p, q)
    assert [(s.type, s.param, s.info) for s in a.special_points] == \
        [(s.type, s.param, s.info) for s in b.special_points]
    for s, t in zip(a.special_points, b.special_points, strict=True):
        assert_same_point(s.point, t.point)


# ------------------------------------------------------------------ round trip
def test_curve_file_round_trips_bit_for_bit(tmp_path):
    curve = ball_curve("pd")
    path = save_curve(curve, tmp_path / "pd.json", bouncing_ball_model())
    doc = json.loads(path.read_text())
    assert doc["schema"] == CURVE_SCHEMA and doc["schema_version"] == 1
    pay = doc["payload"]
    assert (pay["kind"], pay["param"], pay["param2"]) == ("pd", "A", "e")
    assert pay["bounds"] == {"e": [0.45, 0.55]}
    assert [p["param2"] for p in pay["points"]] == [float(e) for e in E_VALUES]
    back = load_curve(path)
    assert isinstance(back, Curve)
    assert_same_curve(curve, back)
    assert back.bounds == {"e": (0.45, 0.55)} and back.elapsed == 0.25
    # the on-point special points are the same objects as the points, as computed
    assert back.special_points[0].point is back.points[2]
    assert back.special_points[2].point is back.points[-1]
    # a loaded curve saves again without the model (its stored record) to the same bytes
    again = save_curve(back, tmp_path / "again.json")
    assert again.read_text() == path.read_text()
    # the closed form survives the trip: every point on A = A_pd(e) exactly
    for p in back.points:
        assert p.param == pd_amplitude({**BASE, "e": p.param2})


def test_curve_options_and_kinds_round_trip(tmp_path):
    curve = ball_curve("fold")
    curve.options = CurveOptions(max_points=17)
    curve.boundary = {"boundary": "graze", "segment": 1, "guard": "impact"}
    back = load_curve(save_curve(curve, tmp_path / "f.json", bouncing_ball_model()))
    assert back.kind is CurveKind.FOLD
    assert back.options.max_points == 17
    assert back.boundary == {"boundary": "graze", "segment": 1, "guard": "impact"}
    assert back.options.scale == (0.0, 0.0)  # a tuple again (JSON has lists)
    assert_same_curve(curve, back)


# ------------------------------------------------------------------ refusals
def test_checksum_detects_an_edited_point(tmp_path):
    path = save_curve(ball_curve(), tmp_path / "c.json", bouncing_ball_model())
    doc = json.loads(path.read_text())
    doc["payload"]["points"][3]["param2"] += 1e-12
    path.write_text(json.dumps(doc))
    with pytest.raises(PersistenceError, match="checksum mismatch"):
        load_curve(path)


def test_a_bad_kind_is_named_even_with_a_matching_checksum(tmp_path):
    path = save_curve(ball_curve(), tmp_path / "c.json", bouncing_ball_model())
    doc = json.loads(path.read_text())
    doc["payload"]["kind"] = "cusp"
    doc["sha256"] = payload_digest(doc["payload"])
    path.write_text(json.dumps(doc))
    with pytest.raises(PersistenceError, match=r"payload\.kind: 'cusp' is not one of"):
        load_curve(path)


def test_branch_and_curve_files_refuse_each_other(tmp_path):
    curve_file = save_curve(ball_curve(), tmp_path / "c.json", bouncing_ball_model())
    pts = [_point(0.3 + 0.01 * k, 0.5, "pd", cls=BranchPoint) for k in range(3)]
    branch = Branch(bouncing_ball_model().name, "A", dict(BASE), ContinuationOptions(),
                    points=pts, status="completed", message="done")
    branch_file = save_branch(branch, tmp_path / "b.json", bouncing_ball_model())
    with pytest.raises(PersistenceError, match=r"not an edubot_opt branch file .*"
                       r"'edubot_opt\.curve'.*two-parameter curve"):
        load_branch(curve_file)
    with pytest.raises(PersistenceError, match=r"not an edubot_opt curve file .*"
                       r"'edubot_opt\.branch'.*one-parameter branch"):
        load_curve(branch_file)
    with pytest.raises(PersistenceError, match="save_curve"):
        save_branch(ball_curve(), tmp_path / "x.json", bouncing_ball_model())
    with pytest.raises(PersistenceError, match="needs a Curve"):
        save_curve(branch, tmp_path / "y.json", bouncing_ball_model())
    assert not (tmp_path / "x.json").exists() and not (tmp_path / "y.json").exists()


def test_an_interrupted_save_leaves_the_previous_file(tmp_path, monkeypatch):
    path = save_curve(ball_curve(), tmp_path / "c.json", bouncing_ball_model())
    before = path.read_bytes()
    longer = ball_curve()
    longer.points.append(_point(0.5, 0.6, "pd"))

    def broken(obj, fh, **kw):
        fh.write('{"schema": "edubot_opt.curve", "payload": {')  # half a document
        raise OSError("disk full")

    monkeypatch.setattr("edubot_opt.io.persistence.json.dump", broken)
    with pytest.raises(OSError, match="disk full"):
        save_curve(longer, path, bouncing_ball_model())
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.json"]  # no temporary left
    assert len(load_curve(path).points) == len(E_VALUES)


def test_a_truncated_curve_file_is_refused(tmp_path):
    path = save_curve(ball_curve(), tmp_path / "c.json", bouncing_ball_model())
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(PersistenceError, match="not a valid JSON file"):
        load_curve(path)


def test_document_is_strict_json():
    doc = curve_document(ball_curve(), bouncing_ball_model())
    # NaN is tagged, not written as a literal: the strict encoder accepts the document
    json.dumps(doc, allow_nan=False)
    assert {"$float": "NaN"} in [p["error_estimate"] for p in doc["payload"]["points"]]


# ------------------------------------------------------------------ the plot
@pytest.fixture(scope="module")
def ball_sweep(tmp_path_factory):
    """A 6 x 3 sweep of the ball in (A, e) (serial, about a second)."""
    from edubot_opt.study.sweep import GaitSpec, GridAxis, SweepOptions, SweepProblem, run_sweep

    path = tmp_path_factory.mktemp("sweep") / "ball.nc"
    prob = SweepProblem(bouncing_ball_model(),
                        GaitSpec("period_one", q=tuple(period_one_orbit(BASE)),
                                 sequence=("impact", "impact")), preset="bouncing-ball")
    res = run_sweep(prob, [GridAxis.linspace("A", 0.27, 0.42, 6),
                           GridAxis.linspace("e", 0.45, 0.55, 3)],
                    options=SweepOptions(backend="serial"), out=path)
    assert res.success, res.message
    return path


def _curve_lines(fig, curve):
    ax = fig.axes[0]
    return [ln for ln in ax.get_lines()
            if len(ln.get_xdata()) == len(curve.points) and len(curve.points) > 1]


def test_plot_draws_the_curve_points(tmp_path):
    from edubot_opt.viz.curve import plot_curves, save_curve_figure

    pd, fold = ball_curve("pd"), ball_curve("fold")
    fig = plot_curves([pd, fold])
    ax = fig.axes[0]
    assert ax.get_xlabel() == "A" and ax.get_ylabel() == "e"
    lines = _curve_lines(fig, pd)
    assert len(lines) == 2
    np.testing.assert_array_equal(lines[0].get_xdata(), [p.param for p in pd.points])
    np.testing.assert_array_equal(lines[0].get_ydata(), E_VALUES)
    np.testing.assert_array_equal(lines[1].get_xdata(), [p.param for p in fold.points])
    # the special points are marked where they lie (the fold-flip off the points' list)
    marks = [(ln.get_xdata()[0], ln.get_ydata()[0]) for ln in ax.get_lines()
             if len(ln.get_xdata()) == 1]
    assert (pd.points[4].param, pd.points[4].param2) in marks
    # axes swapped: the first parameter on y
    fig = plot_curves(pd, x="e", y="A")
    np.testing.assert_array_equal(_curve_lines(fig, pd)[0].get_xdata(), E_VALUES)
    files = save_curve_figure(pd, tmp_path / "sub" / "ball")
    assert [f.name for f in files] == ["ball_curve.png", "ball_curve.pdf"]
    assert files[0].read_bytes().startswith(b"\x89PNG")
    assert files[1].read_bytes().startswith(b"%PDF")


def test_plot_over_a_sweep_map(tmp_path, ball_sweep):
    from edubot_opt.study.sweep import load_sweep
    from edubot_opt.viz.curve import plot_curves, save_curve_figure

    ds = load_sweep(ball_sweep)
    pd = ball_curve("pd")
    fig = plot_curves(pd, sweep=ds)
    ax = fig.axes[0]
    assert ax.get_xlabel().startswith("A") and ax.get_ylabel().startswith("e")
    assert len(ax.collections) >= 1  # the map's cells (and the stable region's border)
    np.testing.assert_array_equal(_curve_lines(fig, pd)[0].get_xdata(),
                                  [p.param for p in pd.points])
    # the whole curve is in the frame even where it leaves the sweep's cells
    x0, x1 = ax.get_xlim()
    assert x0 <= min(p.param for p in pd.points) and x1 >= max(p.param for p in pd.points)
    files = save_curve_figure(pd, tmp_path / "map", sweep=ds)
    assert all(f.stat().st_size > 1000 for f in files)
    other = Curve(model=pd.model, param="A", param2="omega", params=dict(BASE),
                  options=CurveOptions(), points=[], kind=CurveKind.PD, boundary={})
    with pytest.raises(ValueError, match=r"sweep is over \(A, e\)"):
        plot_curves(other, sweep=ds)
    with pytest.raises(ValueError, match="1 labels for 2 curves"):
        plot_curves([pd, pd], labels=["one"])
