"""Fault injection for the command-line tests: signals and kills at chosen moments.

:func:`run_cli` starts ``edubot-opt ARGV`` in a subprocess, waits until a
:class:`Marker` says the moment has come (a file appears, a line is printed, a
patched function is entered for the n-th time), sends a signal (or SIGKILL)
and returns a :class:`FaultRun` with the exit code and the output. Every wait
has a timeout, and a process still alive at the end is killed, so a test that
hangs fails instead.

A *hook* marks a moment inside the process without touching the package: the
subprocess starts through a small bootstrap that wraps the named function (for
example ``"edubot_opt.orbit.solve:GaitSolver.solve"``) so that every call
appends a line to a file in the run's folder before it runs; :class:`HookCalled`
waits for the n-th line. A signal sent then arrives while the function (an
IPOPT solve, a simulation, a save) is running. ``"module:qualname@0.2"`` also
pauses 0.2 s in every call before the function runs, which makes a tiny
problem last long enough to be hit at a chosen point (the pause runs inside
whatever the caller holds, e.g. a save's signal shield).
"""

from __future__ import annotations

import os
import signal as _signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

#: seconds between polls of a marker
POLL = 0.01

_BOOT = r"""
import functools, importlib, os, sys
hooks = [h for h in os.environ.get("EDUBOT_FAULT_HOOKS", "").split(";") if h]
folder = os.environ.get("EDUBOT_FAULT_DIR", ".")
for i, spec in enumerate(hooks):
    spec, _, pause = spec.partition("@")
    mod_name, _, qual = spec.partition(":")
    owner = importlib.import_module(mod_name)
    *path, attr = qual.split(".")
    for part in path:
        owner = getattr(owner, part)
    original = getattr(owner, attr)
    log = os.path.join(folder, f"hook{i}.log")

    def wrapped(*a, __f=original, __log=log, __pause=float(pause or 0), **k):
        with open(__log, "a") as fh:
            fh.write("call\n")
        if __pause:
            import time
            time.sleep(__pause)
        return __f(*a, **k)

    functools.update_wrapper(wrapped, original)
    if isinstance(owner, type) and isinstance(owner.__dict__.get(attr), staticmethod):
        wrapped = staticmethod(wrapped)
    setattr(owner, attr, wrapped)
from edubot_opt.cli.main import main
sys.argv[0] = "edubot-opt"
sys.exit(main())  # as the installed script calls it
"""


class Marker:
    """A moment in the subprocess: :meth:`reached` is polled until it returns True."""

    def reached(self, run: _Running) -> bool:  # pragma: no cover - interface
        raise NotImplementedError

    def describe(self) -> str:
        return type(self).__name__


@dataclass
class FileAppears(Marker):
    """``path`` exists (and, with ``predicate``, ``predicate(path)`` is true)."""

    path: str | os.PathLike
    predicate: Callable[[Path], bool] | None = None

    def reached(self, run: _Running) -> bool:
        p = Path(self.path)
        if not p.exists():
            return False
        try:
            return self.predicate is None or bool(self.predicate(p))
        except Exception:  # a file being replaced: try again
            return False

    def describe(self) -> str:
        return f"file {self.path}"


@dataclass
class OutputContains(Marker):
    """``text`` appeared on ``stream`` ('stdout' or 'stderr')."""

    text: str
    stream: str = "stderr"

    def reached(self, run: _Running) -> bool:
        return self.text in run.read(self.stream)

    def describe(self) -> str:
        return f"{self.text!r} on {self.stream}"


@dataclass
class HookCalled(Marker):
    """The ``index``-th hook was entered at least ``times`` times."""

    index: int = 0
    times: int = 1

    def reached(self, run: _Running) -> bool:
        log = run.folder / f"hook{self.index}.log"
        try:
            return log.read_text().count("call") >= self.times
        except FileNotFoundError:
            return False

    def describe(self) -> str:
        return f"hook {self.index} called {self.times} times"


@dataclass
class Elapsed(Marker):
    """``seconds`` after the start."""

    seconds: float

    def reached(self, run: _Running) -> bool:
        return time.monotonic() - run.t0 >= self.seconds


@dataclass
class FaultRun:
    """What :func:`run_cli` observed."""

    code: int | None  #: exit code (negative: killed by that signal)
    stdout: str
    stderr: str
    marker_reached: bool  #: the signal was sent at the marker (False: the run ended first)
    elapsed: float  #: wall time of the whole run, s
    calls: list[int] = field(default_factory=list)  #: calls of each hook

    def __str__(self) -> str:
        return (f"exit {self.code} after {self.elapsed:.1f} s (marker reached: "
                f"{self.marker_reached})\n--- stdout\n{self.stdout}\n--- stderr\n{self.stderr}")


class _Running:
    def __init__(self, proc: subprocess.Popen, folder: Path, out: Path, err: Path) -> None:
        self.proc, self.folder, self.out, self.err = proc, folder, out, err
        self.t0 = time.monotonic()

    def read(self, stream: str) -> str:
        return (self.out if stream == "stdout" else self.err).read_text(errors="replace")


def run_cli(argv: Sequence[str], marker: Marker | None = None, sig: int | None = _signal.SIGINT,
            *, hooks: Sequence[str] = (), delay: float = 0.0, timeout: float = 60.0,
            cwd: str | os.PathLike | None = None, env: dict | None = None,
            repeat: int = 1, repeat_delay: float = 0.05) -> FaultRun:
    """Run ``edubot-opt ARGV``; at ``marker`` (plus ``delay`` s) send ``sig``; collect the result.

    Parameters
    ----------
    argv
        The command line after ``edubot-opt``.
    marker
        When to send ``sig``; None runs without a fault.
    sig
        The signal (``signal.SIGKILL`` to kill); None sends nothing.
    hooks
        ``"module:qualname"`` of functions whose calls :class:`HookCalled` counts.
    timeout
        Seconds for the whole run; a process still alive then is killed and
        :class:`TimeoutError` raised with what it printed.
    repeat
        Send ``sig`` this many times, ``repeat_delay`` s apart (a user pressing Ctrl-C again).
    """
    folder = Path(tempfile.mkdtemp(prefix="edubot-fault-"))
    out, err = folder / "stdout", folder / "stderr"
    full_env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1",
                "EDUBOT_FAULT_HOOKS": ";".join(hooks), "EDUBOT_FAULT_DIR": str(folder),
                **(env or {})}
    with open(out, "wb") as fo, open(err, "wb") as fe:
        proc = subprocess.Popen([sys.executable, "-c", _BOOT, *argv], stdout=fo, stderr=fe,
                                stdin=subprocess.DEVNULL, cwd=cwd, env=full_env)
    run = _Running(proc, folder, out, err)
    deadline = run.t0 + timeout
    reached = False
    try:
        if marker is not None:
            while proc.poll() is None and time.monotonic() < deadline:
                if marker.reached(run):
                    reached = True
                    break
                time.sleep(POLL)
            if reached and delay:
                time.sleep(delay)
            if reached and sig is not None and proc.poll() is None:
                for i in range(repeat):
                    if i:
                        time.sleep(repeat_delay)
                    if proc.poll() is None:
                        proc.send_signal(sig)
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise TimeoutError(f"edubot-opt {' '.join(argv)} still running after {timeout} s "
                               f"(waiting for {marker.describe() if marker else 'the end'})\n"
                               f"--- stdout\n{run.read('stdout')}\n--- stderr\n"
                               f"{run.read('stderr')}") from None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    calls = []
    for i in range(len(hooks)):
        log = folder / f"hook{i}.log"
        calls.append(log.read_text().count("call") if log.exists() else 0)
    return FaultRun(proc.returncode, run.read("stdout"), run.read("stderr"), reached,
                    time.monotonic() - run.t0, calls)


#: the exit code of an interrupt by each signal, as the CLI reports it
EXIT_FOR = {_signal.SIGINT: 130, _signal.SIGTERM: 143}
