"""The disk cache of CasADi Functions: keys, corrupt entries, the off switch, exact results."""

from __future__ import annotations

import threading

import casadi as ca
import numpy as np
import pytest
from edubot_opt_problems.edubot import EDUBOT, edubot_model

from edubot_opt.core import diskcache
from edubot_opt.model.hybrid import HybridSystem, Parameter, StateVar
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.transcription import flow_function

Q_DAMPED = [-0.32, 0.02, -0.77]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A private cache folder for one test."""
    monkeypatch.setenv(diskcache.ENV_VAR, str(tmp_path))
    return tmp_path


def entries(folder):
    return sorted((folder / "functions").glob("*.casadi"))


class Builder:
    """Builds ``x -> scale * sin(x)`` and counts its calls."""

    def __init__(self, scale: float = 2.0) -> None:
        self.scale, self.calls = scale, 0

    def __call__(self) -> ca.Function:
        self.calls += 1
        x = ca.SX.sym("x", 3)
        return ca.Function("f", [x], [self.scale * ca.sin(x)], ["x"], ["y"])


def test_second_call_loads_the_stored_function(cache):
    b = Builder()
    f1 = diskcache.cached_function("demo", ("a", 1), b)
    f2 = diskcache.cached_function("demo", ("a", 1), b)
    assert b.calls == 1 and len(entries(cache)) == 1
    x = np.array([0.1, 0.2, 0.3])
    assert np.array_equal(np.asarray(f1(x)), np.asarray(f2(x)))
    assert diskcache.signature(f2) == ["f", [["x", 3, 1]], [["y", 3, 1]]]


@pytest.mark.parametrize("other", [("a", 2), ("b", 1), ("a", 1.0), ("a", 1, None)])
def test_a_different_key_builds_a_new_entry(cache, other):
    b = Builder()
    diskcache.cached_function("demo", ("a", 1), b)
    diskcache.cached_function("demo", other, b)
    assert b.calls == 2 and len(entries(cache)) == 2


def test_functions_in_the_key_enter_by_their_graph_not_their_name():
    x = ca.SX.sym("x")
    f = ca.Function("rhs", [x], [-x])
    g = ca.Function("rhs", [x], [-2 * x])
    assert diskcache.digest(f) == diskcache.digest(ca.Function("rhs", [x], [-x]))
    assert diskcache.digest(f) != diskcache.digest(g)
    assert diskcache.digest(np.eye(2)) != diskcache.digest(2 * np.eye(2))
    with pytest.raises(TypeError, match="cannot key"):
        diskcache.digest(object())


def _truncate(p):
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _flip_payload_byte(p):
    data = bytearray(p.read_bytes())
    data[-10] ^= 0xFF
    p.write_bytes(bytes(data))


def _garbage(p):
    p.write_bytes(b"not a cache entry\n" + bytes(range(256)))


def _empty(p):
    p.write_bytes(b"")


@pytest.mark.parametrize("damage", [_truncate, _flip_payload_byte, _garbage, _empty])
def test_a_corrupt_entry_is_rebuilt(cache, damage):
    b = Builder()
    diskcache.cached_function("demo", ("a",), b)
    (path,) = entries(cache)
    damage(path)
    f = diskcache.cached_function("demo", ("a",), b)
    assert b.calls == 2
    assert float(f(np.ones(3))[0]) == 2.0 * np.sin(1.0)
    # the rebuilt entry replaced the damaged one and loads again
    diskcache.cached_function("demo", ("a",), b)
    assert b.calls == 2


def test_a_foreign_entry_under_the_key_is_rebuilt(cache):
    """An entry of another key copied to this key's file is never used."""
    doubled, tripled = Builder(2.0), Builder(3.0)
    diskcache.cached_function("demo", ("two",), doubled)
    diskcache.cached_function("demo", ("three",), tripled)
    two, three = sorted(entries(cache), key=lambda p: p.stat().st_mtime_ns)
    three.write_bytes(two.read_bytes())
    f = diskcache.cached_function("demo", ("three",), tripled)
    assert tripled.calls == 2
    assert float(f(np.ones(3))[0]) == 3.0 * np.sin(1.0)


def test_an_entry_with_an_unexpected_signature_is_rebuilt(cache):
    b = Builder()
    diskcache.cached_function("demo", ("a",), b)
    diskcache.cached_function("demo", ("a",), b, expect=lambda sig: sig[0] == "g")
    assert b.calls == 2


@pytest.mark.parametrize("value", ["off", "OFF", "0", "none"])
def test_the_off_switch_builds_every_time_and_writes_nothing(tmp_path, monkeypatch, value):
    monkeypatch.setenv(diskcache.ENV_VAR, value)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert diskcache.cache_folder() is None
    b = Builder()
    diskcache.cached_function("demo", ("a",), b)
    diskcache.cached_function("demo", ("a",), b)
    assert b.calls == 2
    assert list(tmp_path.iterdir()) == []


def test_the_folder_defaults_to_the_xdg_cache(tmp_path, monkeypatch):
    monkeypatch.delenv(diskcache.ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert diskcache.cache_folder() == tmp_path / "edubot_opt"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert diskcache.cache_folder() == tmp_path / "home" / ".cache" / "edubot_opt"


def test_an_unwritable_folder_only_costs_the_build(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder would be")
    monkeypatch.setenv(diskcache.ENV_VAR, str(blocker))
    b = Builder()
    f = diskcache.cached_function("demo", ("a",), b)
    assert b.calls == 1 and float(f(np.zeros(3))[0]) == 0.0


def test_concurrent_writers_leave_one_complete_entry(cache):
    b = Builder()
    errors = []

    def work():
        try:
            for _ in range(5):
                diskcache._store(diskcache._entry_path(cache, "demo", "k"), "demo", "k", b())
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert [p.name for p in (cache / "functions").iterdir()] == ["demo-k.casadi"]  # no temp file
    assert diskcache._load(diskcache._entry_path(cache, "demo", "k"), "demo", "k", None)


# ------------------------------------------------------------ shooting flows
def toy(rate: float, extra_parameter: bool = False) -> HybridSystem:
    """One mode ``m`` of ``x' = -a x`` (``rate * a`` with ``rate != 1``), a section at ``x = 1``."""
    params = [Parameter("a", 1.0)] + ([Parameter("b", 0.0)] if extra_parameter else [])
    s = HybridSystem("toy", [StateVar("x")], params)
    x, a = s.sym("x"), s.sym("a")
    s.add_mode("m", -rate * a * x)
    return s


def test_a_changed_model_equation_rebuilds_the_flow(cache):
    f1 = flow_function(toy(1.0), "m", 4)
    f2 = flow_function(toy(2.0), "m", 4)  # same model and mode names, other equation
    assert len(entries(cache)) == 2
    # each flow is its own model's: exp(-rate) to the order-8 error of 4 steps
    assert float(f1(1.0, 1.0, [1.0, 0.0])) == pytest.approx(np.exp(-1.0), abs=1e-12)
    assert float(f2(1.0, 1.0, [1.0, 0.0])) == pytest.approx(np.exp(-2.0), abs=1e-9)


def test_a_changed_parameter_structure_rebuilds_the_flow(cache):
    flow_function(toy(1.0), "m", 4)
    f = flow_function(toy(1.0, extra_parameter=True), "m", 4)
    assert len(entries(cache)) == 2
    assert f.size_in(2) == (3, 1)


def test_changed_steps_or_outputs_rebuild_the_flow_and_the_same_ones_load(cache):
    flow_function(toy(1.0), "m", 4)
    flow_function(toy(1.0), "m", 8)
    flow_function(toy(1.0), "m", 4, keep=True)
    assert len(entries(cache)) == 3
    before = {p.name: p.stat().st_mtime_ns for p in entries(cache)}
    f = flow_function(toy(1.0), "m", 8)  # a new system object: loaded, not rebuilt
    assert {p.name: p.stat().st_mtime_ns for p in entries(cache)} == before
    assert f.size_out(0) == (1, 1)


# --------------------------------------------------------- exact same gait
def _gait():
    """The damped dominant gait on a fresh model object (its in-memory cache empty)."""
    sol = solve_gait(edubot_model.__wrapped__("damped"), EDUBOT.resolve(), q=Q_DAMPED)
    assert sol.success, sol.message
    fl = sol.floquet()
    return (sol.z0, sol.durations, sol.residual, sol.error_estimate, sol.iterations,
            fl.multipliers, fl.monodromy)


def test_a_gait_is_bit_identical_without_cache_with_a_cold_and_with_a_warm_cache(
        tmp_path, monkeypatch):
    monkeypatch.setenv(diskcache.ENV_VAR, "off")
    plain = _gait()
    monkeypatch.setenv(diskcache.ENV_VAR, str(tmp_path))
    cold = _gait()
    stored = entries(tmp_path)
    assert stored
    warm = _gait()
    assert entries(tmp_path) == stored
    for a, b, c in zip(plain, cold, warm, strict=True):
        assert np.array_equal(a, b) and np.array_equal(a, c)
