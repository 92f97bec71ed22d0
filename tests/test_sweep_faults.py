"""Sweeps under faults: lost workers, nothing converged, two writers, edited files, signals.

Each case of issue 12 for ``sweep`` (items 1, 2, 3, 5, 7, 8 and the signals):

* a worker process killed (SIGKILL) while it solves a point: the point is solved
  again in a fresh pool and the map is the serial one; a point whose worker dies
  every time is ``failed`` with the reason (the sweep is not ``complete``) and the
  next run with the same file solves it;
* points nothing reaches are ``not_reached``, never ``no_gait``; a sweep without a
  converged point (or saved before the first one) loads back;
* a second writer of the same file stops at once with a clear error;
* an edited or damaged file is refused, naming what is wrong;
* workers die with their parent; a Dask "scheduler" that is an HTTP server, sends
  junk or stays silent is one line within the timeout;
* SIGINT and SIGTERM to ``edubot-opt sweep`` save every computed point and exit
  130 / 143, serial and with workers.

Faults are injected by a pool initializer of this module (spawned workers import
it) or by a driver script that patches the worker before running the command
(spawned workers re-import the driver as ``__mp_main__``).
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_sweep import assert_same, rw_grid, rw_problem

from edubot_opt.core.errors import OptionError, PersistenceError
from edubot_opt.study import sweep as sweep_mod
from edubot_opt.study.sweep import (
    Status,
    SweepLockedError,
    SweepOptions,
    SweepStatus,
    load_sweep,
    parse_grid,
    run_sweep,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rw_serial():
    return run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"))


# ======================================================== fault injection
def _faulty_worker(kill_at: int, marker: str, always: bool) -> None:
    """Pool initializer: the worker kills itself (SIGKILL) when it starts point ``kill_at``.

    Once (the first worker to reach it, recorded by ``marker``), or every time.
    """
    sweep_mod._die_with_parent(os.getppid())
    real = sweep_mod._Worker.solve

    def solve(self, task):
        if task.index == kill_at and (always or not os.path.exists(marker)):
            Path(marker).write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return real(self, task)

    sweep_mod._Worker.solve = solve


def faulty_pool(monkeypatch, kill_at: int, marker: Path, always: bool) -> None:
    def new(self):
        return cf.ProcessPoolExecutor(max_workers=self.workers,
                                      mp_context=multiprocessing.get_context("spawn"),
                                      initializer=_faulty_worker,
                                      initargs=(kill_at, str(marker), always))

    monkeypatch.setattr(sweep_mod._PoolBackend, "_new", new)


def flat_index(ds, **values) -> int:
    dims = list(ds.status.dims)
    idx = [int(np.argmin(np.abs(ds[d].values - values[d]))) for d in dims]
    return int(np.ravel_multi_index(idx, ds.status.shape))


# ============================================================ lost workers
def test_a_killed_worker_is_replaced_and_its_points_solved_again(rw_serial, monkeypatch,
                                                                 tmp_path):
    # the point alpha = 0.35, gamma = 0.11 is solved in a neighbour front (by a worker)
    k = flat_index(rw_serial.dataset, alpha=0.35, gamma=0.11)
    marker = tmp_path / "killed"
    faulty_pool(monkeypatch, k, marker, always=False)
    res = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="processes",
                                                                  workers=2),
                    out=tmp_path / "pool.nc")
    assert marker.exists()  # a worker really died solving that point
    assert res.complete and res.status is SweepStatus.COMPLETE
    assert res.counts()["failed"] == 0 and res.counts()["no_gait"] == 4
    # the same map as the serial sweep, bit for bit
    assert_same(res.dataset, rw_serial.dataset)
    assert_same(load_sweep(tmp_path / "pool.nc"), rw_serial.dataset)


@pytest.mark.slow
def test_a_point_that_always_kills_its_worker_is_failed_and_retried_by_the_next_run(
        rw_serial, monkeypatch, tmp_path):
    k = flat_index(rw_serial.dataset, alpha=0.35, gamma=0.11)
    faulty_pool(monkeypatch, k, tmp_path / "killed", always=True)
    path = tmp_path / "map.nc"
    res = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="processes",
                                                                  workers=2, worker_retries=1),
                    out=path)
    st = res.dataset.status.values.ravel()
    assert Status(int(st[k])) is Status.FAILED
    assert "worker process solving this point died 2 times" in str(
        res.dataset.message.values.ravel()[k])
    # not complete, and nothing turned into no_gait: the other points are as in the serial
    # sweep, or (where only the lost point would have seeded them) not reached
    assert not res.complete and res.status is SweepStatus.FAILED and res.failed == 1
    assert res.counts()["no_gait"] == 4
    ref = rw_serial.dataset.status.values.ravel()
    other = np.arange(st.size) != k
    assert np.all((st[other] == ref[other]) | (st[other] == Status.NOT_REACHED))
    ds = load_sweep(path)
    assert ds.attrs["complete"] == 0
    # the next run (the fault gone) solves the failed point: the serial map
    monkeypatch.undo()
    again = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"), out=path)
    assert again.complete and again.computed >= 1
    assert_same(again.dataset, rw_serial.dataset)


def test_a_point_whose_solver_raises_is_tried_again_by_the_next_run(rw_serial, monkeypatch,
                                                                      tmp_path):
    from edubot_opt.orbit.solve import GaitSolver

    real = GaitSolver.solve
    names = rw_problem().system.parameter_names
    ia, ig = names.index("alpha"), names.index("gamma")

    def solve(self, params, guess, **kw):
        if abs(params[ia] - 0.3) < 1e-12 and abs(params[ig] - 0.11) < 1e-12:
            raise RuntimeError("linear solver crashed (injected)")
        return real(self, params, guess, **kw)

    monkeypatch.setattr(GaitSolver, "solve", solve)
    path = tmp_path / "map.nc"
    res = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"), out=path)
    assert res.status is SweepStatus.FAILED and not res.success
    assert load_sweep(path).attrs["complete"] == 0
    monkeypatch.undo()
    again = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"), out=path)
    assert again.complete and again.computed == 1
    assert_same(again.dataset, rw_serial.dataset)


# ======================================================= nothing converged
def test_points_never_tried_are_not_reached_and_a_map_without_a_gait_loads(tmp_path):
    # the wheel does not pass the vertical anywhere here: the start point has no gait
    grid = [parse_grid("alpha=0.38,0.4"), parse_grid("gamma=0.02,0.03,0.04")]
    seen = []
    path = tmp_path / "nogait.nc"
    res = run_sweep(rw_problem(), grid, options=SweepOptions(backend="serial",
                                                             restart_stride=0),
                    out=path, progress=seen.append)
    assert res.complete
    st = res.dataset.status.values.ravel()
    assert np.sum(st == Status.NO_GAIT) == 1  # the start point, tried from scratch
    assert np.sum(st == Status.NOT_REACHED) == 5  # never tried: not "no gait"
    msg = [str(m) for m in res.dataset.message.values.ravel()[st == Status.NOT_REACHED]]
    assert all(m.startswith("not reached: no converged neighbour") for m in msg)
    # the progress counts what is solved: one point, and at most what was pending
    assert seen[-1].new == 1 and seen[-1].pending == 5
    ds = load_sweep(path)  # zero-length dimensions made this unreadable before
    assert_same(ds, res.dataset, skip=())
    assert ds.attrs["complete"] == 1
    # a second run tries nothing again (same settings) and keeps the statuses
    again = run_sweep(rw_problem(), grid, options=SweepOptions(backend="serial",
                                                               restart_stride=0), out=path)
    assert again.solves == 0 and again.complete
    np.testing.assert_array_equal(again.dataset.status.values, res.dataset.status.values)


def test_a_sweep_interrupted_before_any_point_loads(tmp_path):
    path = tmp_path / "early.nc"

    def stop(pr):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(rw_problem(), [parse_grid("alpha=0.38,0.4")],
                  options=SweepOptions(backend="serial", restart_stride=0), out=path,
                  progress=stop)
    ds = load_sweep(path)
    assert ds.attrs["complete"] == 0
    assert int(np.sum(ds.status.values != Status.PENDING)) == 1
    assert not (tmp_path / "early.nc.lock").exists()


# ============================================================= two writers
def test_a_second_writer_is_refused_and_a_dead_writers_lock_is_not_stale(rw_serial, tmp_path):
    path = tmp_path / "map.nc"
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys, time
            from edubot_opt.study.sweep import _OutputLock
            with _OutputLock({str(path)!r}):
                print("locked", flush=True)
                time.sleep(60)
        """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(SweepLockedError, match=rf"being written by another sweep \(pid "
                                                    rf"{holder.pid} on "):
            run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"),
                      out=path)
        assert not path.exists()  # refused before anything was solved or written
    finally:
        holder.kill()  # SIGKILL: the lock file stays behind, its lock dies with the holder
        holder.wait(10)
    assert (tmp_path / "map.nc.lock").exists()
    res = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"), out=path)
    assert res.complete and not (tmp_path / "map.nc.lock").exists()


def test_two_writers_in_one_process_do_not_share_the_file(tmp_path):
    path = tmp_path / "map.nc"
    with sweep_mod._OutputLock(path), pytest.raises(SweepLockedError, match=f"pid {os.getpid()}"):
        run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"), out=path)


# ============================================================ edited files
def _edit(src: Path, dst: Path, change) -> Path:
    import xarray as xr

    with xr.open_dataset(src, engine="scipy", decode_times=False) as ds:
        ds = ds.load()
    ds = change(ds) or ds
    ds.to_netcdf(dst, engine="scipy")
    return dst


@pytest.fixture(scope="module")
def rw_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("rwf") / "map.nc"
    res = run_sweep(rw_problem(), [parse_grid("alpha=0.2,0.25"), parse_grid("gamma=0.11,0.2")],
                    options=SweepOptions(backend="serial"), out=path)
    assert np.all(res.dataset.status.values == Status.CONVERGED)
    return path


def _set(name, value, at=(0, 0)):
    def change(ds):
        a = ds[name].values.copy()
        a[at] = value(a[at]) if callable(value) else value
        ds[name].values = a
    return change


@pytest.mark.parametrize("change, match", [
    (_set("q0", lambda v: v + 0.1), "variable 'q0' does not match its checksum"),
    (_set("stable", lambda v: not v), "variable 'stable' does not match its checksum"),
    (_set("spectral_radius", math.nan), r"variable 'spectral_radius' is not finite at the "
                                        r"converged point alpha = 0\.2, gamma = 0\.11"),
    (_set("status", 77), r"'status' holds 77 at alpha = 0\.2, gamma = 0\.11, not a status code"),
    (lambda ds: ds.drop_vars("w_size"), "variable 'w_size' is missing"),
    (lambda ds: ds.drop_vars("max_abs_th"), "variable 'max_abs_th' is missing"),
    (lambda ds: ds.assign_attrs(complete=1 - int(ds.attrs["complete"])),
     "checksum mismatch: its attributes were edited"),
    (lambda ds: ds.assign_attrs(checksums="{"), "attribute 'checksums' is missing or malformed"),
    (lambda ds: ds.assign(extra=ds.status * 2), "variable 'extra' was added"),
    (lambda ds: ds.assign_attrs(schema_version=1), "schema version 1; this version reads 2"),
])
def test_an_edited_file_is_refused_naming_what_is_wrong(rw_file, tmp_path, change, match):
    assert load_sweep(rw_file).attrs["complete"] == 1
    bad = _edit(rw_file, tmp_path / "edited.nc", change)
    with pytest.raises(PersistenceError, match=match):
        load_sweep(bad)
    # and a sweep does not resume into it (nor overwrite it)
    before = bad.read_bytes()
    with pytest.raises(PersistenceError, match=match):
        run_sweep(rw_problem(), [parse_grid("alpha=0.2,0.25"), parse_grid("gamma=0.11,0.2")],
                  options=SweepOptions(backend="serial"), out=bad)
    assert bad.read_bytes() == before


def test_an_unedited_round_trip_keeps_its_checksum(rw_file, tmp_path):
    # rewriting with xarray (same values and attributes) is not an edit
    copy = _edit(rw_file, tmp_path / "copy.nc", lambda ds: None)
    assert_same(load_sweep(copy), load_sweep(rw_file), skip=())


# ======================================================== runaway workers
def _children(pid: int) -> set[int]:
    out = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        out |= {int(c) for c in (task / "children").read_text().split()}
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_workers_and_the_resource_tracker_die_with_a_killed_parent(tmp_path):
    script = tmp_path / "driver.py"
    script.write_text(textwrap.dedent("""
        import os, sys, time
        from pathlib import Path
        sys.path.insert(0, sys.argv[1])
        from test_sweep import rw_grid, rw_problem
        from edubot_opt.study.sweep import SweepOptions, run_sweep

        def progress(pr):
            kids = set()
            for t in Path("/proc/self/task").iterdir():
                kids |= set((t / "children").read_text().split())
            print(" ".join(sorted(kids)), flush=True)
            time.sleep(120)

        if __name__ == "__main__":
            run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="processes",
                      workers=2), progress=progress)
    """))
    proc = subprocess.Popen([sys.executable, str(script), str(ROOT / "tests")],
                            stdout=subprocess.PIPE, text=True)
    try:
        kids = [int(k) for k in proc.stdout.readline().split()]
        assert len(kids) >= 2  # two workers (and the resource tracker)
    finally:
        proc.kill()
        proc.wait(10)
    deadline = time.monotonic() + 15
    while any(_alive(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [k for k in kids if _alive(k)]


# ================================================================== Dask
class _Server:
    """A TCP server on loopback that accepts and then sends junk, answers HTTP or is silent."""

    def __init__(self, mode: str) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.mode, self.conns = mode, []
        threading.Thread(target=self._loop, daemon=True).start()

    def _loop(self) -> None:
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(c)
            try:
                if self.mode == "junk":
                    c.sendall(b"\xff" * 64 + b"junk" * 100)
                elif self.mode == "http":
                    c.recv(65536)
                    c.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
            except OSError:
                pass

    def close(self) -> None:
        self.sock.close()
        for c in self.conns:
            c.close()


@pytest.mark.parametrize("mode, match", [
    ("junk", "it does not speak the Dask protocol"),
    ("http", "it does not speak the Dask protocol"),
    ("silent", r"no answer within 2 s"),
])
def test_a_scheduler_address_that_is_no_scheduler_is_one_error_in_time(mode, match):
    pytest.importorskip("distributed")
    server = _Server(mode)
    try:
        t0 = time.monotonic()
        with pytest.raises(OptionError, match=f"cannot connect to the Dask scheduler at "
                                              f"'{server.address}': {match}"):
            run_sweep(rw_problem(), rw_grid(),
                      options=SweepOptions(scheduler=server.address, connect_timeout=2.0))
        assert time.monotonic() - t0 < 2.0 + 1.5
    finally:
        server.close()


def test_a_scheduler_that_is_not_an_address_is_one_error():
    pytest.importorskip("distributed")
    with pytest.raises(OptionError, match="'notanaddress': missing port number.*tcp://"):
        run_sweep(rw_problem(), rw_grid(), options=SweepOptions(scheduler="notanaddress"))


def test_the_command_on_a_junk_scheduler_prints_one_line_and_exits_2():
    pytest.importorskip("distributed")
    server = _Server("junk")
    try:
        proc = subprocess.run([sys.executable, "-m", "edubot_opt", "sweep", "--grid",
                               "gamma=1.5,1.52", "--scheduler", server.address,
                               "--connect-timeout", "2"],
                              capture_output=True, text=True, timeout=60)
    finally:
        server.close()
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "does not speak the Dask protocol" in lines[0], proc.stderr


# =============================================================== signals
DRIVER = """
import os, sys, time
from edubot_opt.study import sweep as _sweep

_real = _sweep._Worker.solve


def _slow(self, task):
    # every point takes at least this long, so a signal meets a sweep at work
    time.sleep(float(os.environ.get("SWEEP_TEST_DELAY", "0")))
    return _real(self, task)


_sweep._Worker.solve = _slow

if __name__ == "__main__":
    from edubot_opt.cli.main import main

    sys.exit(main(sys.argv[1:]))
"""


def _computed(path: Path) -> int:
    try:
        ds = load_sweep(path)
    except PersistenceError:
        return 0
    return int(np.sum(ds.status.values != Status.PENDING))


def signal_sweep(tmp_path: Path, workers: int, sig: int, group: bool):
    """Run ``edubot-opt sweep`` on a 1 x 5 grid, signal it once a point is saved."""
    script = tmp_path / "driver.py"
    script.write_text(DRIVER)
    out = tmp_path / "map.nc"
    env = {**os.environ, "SWEEP_TEST_DELAY": "0.8"}
    proc = subprocess.Popen([sys.executable, str(script), "sweep", "--grid",
                             "gamma=1.48:1.54:5", "--workers", str(workers), "--checkpoint",
                             "0", "--out", str(out)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        seen = 0
        while seen == 0 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
            seen = _computed(out)
        assert seen >= 1, "the sweep saved no point"
        if group:  # as a terminal's Ctrl-C: the whole process group, workers included
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, err, out, seen


@pytest.mark.parametrize("workers, sig, group", [
    (1, signal.SIGTERM, False),
    (2, signal.SIGINT, True),
    pytest.param(1, signal.SIGINT, True, marks=pytest.mark.slow),
    pytest.param(2, signal.SIGTERM, False, marks=pytest.mark.slow),
])
def test_a_signalled_sweep_saves_every_computed_point(tmp_path, workers, sig, group):
    code, err, out, seen = signal_sweep(tmp_path, workers, sig, group)
    assert code == 128 + sig, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == ("edubot-opt: terminated" if sig == signal.SIGTERM
                                            else "edubot-opt: interrupted")
    ds = load_sweep(out)
    assert ds.attrs["complete"] == 0
    done = int(np.sum(ds.status.values != Status.PENDING))
    assert seen <= done < 5
    assert not out.with_name("map.nc.lock").exists()
    front = json.loads(ds.attrs["front"])
    assert front is not None  # the front it was in, so a rerun resumes there
