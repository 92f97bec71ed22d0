"""Branch files: exact round trip, atomic saves, rejected damage, and resuming.

The resume test continues the damped EduBot gait in ``k1`` from 1000 to 1060
in one go and, separately, to 1030, saves, loads and resumes to 1060. Up to
the save the two runs are the same computation, so their points agree
exactly. After it the step sizes differ (the resumed run restarts with
``ds``), so the resumed points are checked to lie on the same curve: each is
compared with an independent BVP solve at its ``k1`` started from the nearest
point of the one-go branch.
"""

import json
import math
import os

import numpy as np
import pytest
from edubot_opt_problems.edubot import EDUBOT, edubot_model

from edubot_opt.continuation import BranchStatus, ContinuationOptions, continue_gait
from edubot_opt.core.errors import EdubotOptError, PersistenceError
from edubot_opt.io.persistence import (
    SCHEMA,
    SCHEMA_VERSION,
    load_branch,
    model_from_info,
    payload_digest,
    resume_branch,
    save_branch,
)
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.transcription import TranscriptionOptions

OPT = ContinuationOptions(measures=False)
Q_DAMPED = [-0.32, 0.02, -0.77]


@pytest.fixture(scope="module")
def start():
    sysm = edubot_model("damped")
    sol = solve_gait(sysm, sysm.param_vector(EDUBOT.resolve()), Q_DAMPED)
    assert sol.success, sol.message
    return sol


@pytest.fixture(scope="module")
def half(start):
    br = continue_gait(start, "k1", to=1030, options=OPT)
    assert br.status == "completed", br.message
    return br


@pytest.fixture()
def saved(half, tmp_path):
    return save_branch(half, tmp_path / "branch.json")


def _same(a, b, where="") -> None:
    """Exact equality of nested JSON-like data (NaN equals NaN, 1 equals 1.0)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    else:
        assert a == b and type(a) is type(b) or (
            isinstance(a, (int, float)) and isinstance(b, (int, float)) and a == b), where


def _rewrite(path, edit) -> None:
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))


# ------------------------------------------------------------------ round trip
def test_round_trip_is_exact(half, saved, tmp_path):
    loaded = load_branch(saved)
    _same(half.to_dict(), loaded.to_dict())
    for p, q in zip(half.points, loaded.points, strict=True):
        assert q.solution is None
        for name in ("z0", "q0", "durations", "multipliers", "w", "tangent"):
            assert np.array_equal(getattr(p, name), getattr(q, name)), name
        assert q.sequence == p.sequence and q.nodes == p.nodes
    assert loaded.options == half.options
    # the end marker is the last point itself, not a copy
    assert loaded.special_points[-1].type == "end"
    assert loaded.special_points[-1].point is loaded.points[-1]
    # a loaded branch saves back to the same bytes (the model description is kept)
    again = save_branch(loaded, tmp_path / "again.json")
    assert again.read_bytes() == saved.read_bytes()


def test_file_is_strict_self_describing_json(half, saved, tmp_path):
    doc = json.loads(saved.read_text(), parse_constant=lambda c: pytest.fail(c))
    assert doc["schema"] == SCHEMA and doc["schema_version"] == SCHEMA_VERSION
    pl = doc["payload"]
    assert pl["model"]["info"]["family"] == "edubot"
    assert pl["model"]["info"]["variant"] == "damped"
    assert pl["parameters"]["k2"] == 2000.0 and pl["param"] == "k1"
    assert pl["options"]["measures"] is False
    assert pl["transcription_options"]["steps_per_node"] == TranscriptionOptions().steps_per_node
    pt = pl["points"][0]
    for key in ("param", "sequence", "touchdown", "section", "durations", "multipliers",
                "stable", "spectral_radius", "error_estimate", "residual", "w", "tangent"):
        assert key in pt
    # non-finite numbers are tagged, not written as NaN literals
    nan_branch = load_branch(saved)
    nan_branch.points[1].error_estimate = math.nan
    nan_branch.points[1].measures = {"max_F1": math.inf}
    path = save_branch(nan_branch, tmp_path / "nan.json")
    assert "NaN" not in path.read_text().replace('"NaN"', "")
    back = load_branch(path)
    assert math.isnan(back.points[1].error_estimate)
    assert back.points[1].measures == {"max_F1": math.inf}


def test_model_rebuilt_from_info():
    sysm = model_from_info({"family": "edubot", "variant": "conservative",
                            "small_angle": True, "liftoff": "rest_length"})
    assert sysm.name == "edubot-conservative-small-angle"
    from edubot_opt_problems.rimless_wheel import rimless_wheel_model
    from edubot_opt_problems.spiral import spiral_model

    assert model_from_info(rimless_wheel_model().info) is rimless_wheel_model()
    assert model_from_info(spiral_model().info) is spiral_model()
    with pytest.raises(PersistenceError, match="no model factory registered for family 'nope'"):
        model_from_info({"family": "nope"})
    with pytest.raises(PersistenceError, match="names no 'family'"):
        model_from_info({})


# --------------------------------------------------------------- atomic saves
def test_interrupted_dump_leaves_old_file(half, saved, monkeypatch):
    before = saved.read_bytes()
    real_dump = json.dump

    def broken_dump(obj, fh, **kw):
        text = json.dumps(obj, **kw)
        fh.write(text[: len(text) // 2])
        fh.flush()
        raise KeyboardInterrupt

    monkeypatch.setattr(json, "dump", broken_dump)
    with pytest.raises(KeyboardInterrupt):
        save_branch(half, saved)
    monkeypatch.setattr(json, "dump", real_dump)
    assert saved.read_bytes() == before
    assert os.listdir(saved.parent) == [saved.name]  # no temporary left behind
    load_branch(saved)


def test_failed_rename_leaves_old_file(half, saved, monkeypatch):
    before = saved.read_bytes()

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        save_branch(half, saved)
    monkeypatch.undo()
    assert saved.read_bytes() == before
    assert os.listdir(saved.parent) == [saved.name]


# --------------------------------------------------------------- bad files
def test_truncated_file_rejected(saved):
    data = saved.read_bytes()
    saved.write_bytes(data[: len(data) // 2])
    with pytest.raises(PersistenceError, match=r"branch\.json: not a valid JSON file"):
        load_branch(saved)
    saved.write_bytes(b"")
    with pytest.raises(PersistenceError, match="not a valid JSON file"):
        load_branch(saved)


def test_tampered_file_rejected(saved):
    def edit(doc):
        doc["payload"]["points"][3]["touchdown"][1] += 1e-12

    _rewrite(saved, edit)
    with pytest.raises(PersistenceError, match=r"branch\.json: checksum mismatch"):
        load_branch(saved)


def test_wrong_schema_and_version_rejected(saved):
    text = saved.read_text()
    _rewrite(saved, lambda d: d.update(schema_version=2))
    with pytest.raises(PersistenceError, match="schema_version 2 is not supported"):
        load_branch(saved)
    saved.write_text(text)
    _rewrite(saved, lambda d: d.update(schema="something.else"))
    with pytest.raises(PersistenceError, match="not an edubot_opt branch file"):
        load_branch(saved)
    saved.write_text("[1, 2, 3]")
    with pytest.raises(PersistenceError, match="not an edubot_opt branch file"):
        load_branch(saved)
    with pytest.raises(PersistenceError, match="cannot read"):
        load_branch(saved.parent / "missing.json")
    assert issubclass(PersistenceError, EdubotOptError)


def test_missing_key_rejected(saved):
    def edit(doc):  # a consistent checksum: the file is complete but lacks a key
        del doc["payload"]["points"][2]["durations"]
        doc["sha256"] = payload_digest(doc["payload"])

    _rewrite(saved, edit)
    with pytest.raises(PersistenceError,
                       match=r"payload\.points\[2\]: missing key 'durations'"):
        load_branch(saved)


def test_multipliers_written_with_abs_and_read_without(half, saved):
    doc = json.loads(saved.read_text())
    m = doc["payload"]["points"][0]["multipliers"][0]
    z = complex(half.points[0].multipliers[0])
    assert m == {"re": z.real, "im": z.imag, "abs": abs(z)}

    def edit(doc):  # a file written before multipliers carried "abs"
        for pt in doc["payload"]["points"]:
            for m in pt["multipliers"]:
                del m["abs"]
        doc["sha256"] = payload_digest(doc["payload"])

    _rewrite(saved, edit)
    old = load_branch(saved)
    for p, q in zip(half.points, old.points, strict=True):
        assert np.array_equal(p.multipliers, q.multipliers)


def test_status_loaded_as_enum_and_unknown_rejected(half, saved):
    assert load_branch(saved).status is BranchStatus.COMPLETED and half.success

    def edit(doc):
        doc["payload"]["status"] = "exploded"
        doc["sha256"] = payload_digest(doc["payload"])

    _rewrite(saved, edit)
    with pytest.raises(PersistenceError, match=r"payload\.status: 'exploded' is not one of"):
        load_branch(saved)


# ------------------------------------------------------------------- resume
def test_resume_reproduces_the_branch(start, half, saved):
    full = continue_gait(start, "k1", to=1060, options=OPT)
    assert full.status == "completed", full.message
    n = len(half.points)
    # up to the save the computation is the same: identical points
    for p, q in zip(half.points[:-1], full.points, strict=False):
        assert p.param == q.param and np.array_equal(p.z0, q.z0)

    resumed = resume_branch(saved, to=1060, options=OPT,
                            on_point=lambda b: save_branch(b, saved))  # autosave
    assert resumed.status == "completed", resumed.message
    assert [s.type for s in resumed.special_points] == ["end"]
    assert resumed.special_points[-1].point is resumed.points[-1]
    for p, q in zip(half.points, resumed.points[:n], strict=True):
        assert p.param == q.param and np.array_equal(p.z0, q.z0)
    new = resumed.points[n:]
    assert len(new) >= 5
    assert abs(resumed.points[-1].param - full.points[-1].param) < 1e-2
    assert all(p.sequence == full.points[0].sequence for p in new)
    # the autosaved file holds the resumed branch up to its last accepted point
    autosaved = load_branch(saved).to_dict()
    autosaved["special_points"], autosaved["status"], autosaved["message"] = [], "", ""
    final = resumed.to_dict()
    final["special_points"], final["status"], final["message"] = [], "", ""
    _same(final, autosaved)

    # the resumed points lie on the one-go branch's curve
    solver = start.solver
    ks = full.values
    base = dict(half.params)
    for p in new:
        near = full.points[int(np.argmin(np.abs(ks - p.param)))]
        ref = solver.solve(start.system.param_vector({**base, "k1": p.param}), near.w,
                           verify=False)
        assert ref.converged, ref.message
        assert np.max(np.abs(ref.z0 - p.z0)) < 1e-9, p.param
        assert np.max(np.abs(ref.durations - p.durations)) < 1e-9, p.param


def test_interrupted_run_resumes_where_it_stopped(saved):
    class Stop(Exception):
        pass

    n0 = len(load_branch(saved).points)

    def save_then_stop(b):
        save_branch(b, saved)
        if len(b.points) == n0 + 2:
            raise Stop

    with pytest.raises(Stop):
        resume_branch(saved, to=1033, options=OPT, on_point=save_then_stop)
    stopped = load_branch(saved)
    assert stopped.status == "running" and stopped.target == 1033
    assert len(stopped.points) == n0 + 2
    kept = [p.param for p in stopped.points]
    done = resume_branch(saved)  # target and options from the file
    assert done.status == "completed", done.message
    assert [p.param for p in done.points[: n0 + 2]] == kept
    assert np.all(np.diff(done.values) > 0)
    assert abs(done.points[-1].param - 1033) < 1e-2
    assert [s.type for s in done.special_points] == ["end"]


def test_resume_rejects_a_point_that_does_not_re_solve(saved):
    br = load_branch(saved)
    br.points[-1].z0 = br.points[-1].z0 + 1e-6
    with pytest.raises(PersistenceError, match="differs from the stored one"):
        resume_branch(br, to=1031, options=OPT)
