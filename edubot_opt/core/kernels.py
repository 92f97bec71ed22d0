"""Compiled NLP kernels: IPOPT solvers whose functions are C code, cached on disk.

IPOPT spends most of a gait solve evaluating the constraint Jacobian, and the
CasADi virtual machine evaluates it about ten times slower than the same
function generated as C and compiled. :func:`nlpsol` returns a
:class:`KernelSolver`, an IPOPT solver that

* starts in the CasADi VM (nothing is ever compiled while a caller waits,
  unless it asks for ``mode='compiled'``);
* if the compiled kernel of its NLP is not cached yet, starts a build in a
  background process (a detached, low-priority Python process that generates
  the C code of the NLP functions, compiles it with the system C compiler and
  publishes the shared library atomically);
* checks (one ``stat``) before each call whether the kernel is ready and then
  switches to it; new processes find it in the cache and use it from the start.

A missing compiler, a failed compile or a library that does not load is
recorded next to the key, and that NLP stays in the VM for good; nothing is
raised (``mode='compiled'`` raises :class:`KernelError` instead). Both ways
evaluate the same functions: the compiled code only reorders floating-point
operations, so the iterates agree to rounding and the converged solutions to
IPOPT's tolerance.

The cache is a folder of files named by the key, a SHA-256 of everything that
determines the library: the serialized NLP function, the options that decide
which functions are generated, the CasADi version, the compiler and its flags.
Runtime options (tolerances, iteration limits, verbosity) are not in the key.
Files per key: ``KEY.so`` (the library), ``KEY.json`` (its checksum, written
after it: the ready marker), ``KEY.failed`` (why it cannot be built),
``KEY.lock`` (a build is running; taken with ``O_EXCL``, so two processes
never build the same key twice; a lock whose process is gone is taken over).
A folder keeps the :data:`MAX_KERNELS` most recently used kernels. A library
is never rewritten in place (a process that loaded it would crash): it is
replaced or deleted, and deleting the whole folder is always safe.

Environment: ``EDUBOT_OPT_CACHE`` is the cache root (kernels in its
``kernels`` folder; default ``$XDG_CACHE_HOME/edubot_opt`` or
``~/.cache/edubot_opt``); ``EDUBOT_OPT_CACHE=off`` disables compiled kernels
(every solver stays in the VM). ``CC`` names the C compiler (default ``cc``,
else ``gcc``).
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import os
import shlex
import shutil
import socket
import subprocess
import sys
import threading
import time
from enum import Enum
from pathlib import Path

import casadi as ca

from edubot_opt.core.errors import EdubotOptError
from edubot_opt.core.files import write_text_atomic
from edubot_opt.core.validate import check_choice

__all__ = [
    "KERNEL_MODES", "KernelError", "KernelStatus", "KernelSolver", "nlpsol", "cache_dir",
    "compiler", "kernel_key", "status", "ENV_CACHE", "CFLAGS", "vm_only",
]

#: ``mode`` of :func:`nlpsol`: compiled when cached (else built in the background),
#: always the VM, or compiled (waiting for the build)
KERNEL_MODES = ("auto", "vm", "compiled")
#: environment variable of the cache root (``off`` disables compiled kernels)
ENV_CACHE = "EDUBOT_OPT_CACHE"
#: compiler flags of every kernel: -O1 runs within ~20 % of -O2 on this code at a
#: fraction of the compile time (the functions are long straight-line blocks)
CFLAGS = ("-O1", "-fPIC", "-shared")
#: a build still holding its lock after this many seconds is presumed dead
STALE_LOCK_S = 3600.0
#: kernels kept per cache folder (the least recently used beyond it are deleted after a
#: build; an EduBot gait kernel is about 1 MB)
MAX_KERNELS = 64
#: format of the cache entries (part of every key)
_FORMAT = "edubot_opt kernel 1"
#: top-level nlpsol options that change nothing in the generated code
_RUNTIME_OPTIONS = frozenset({"expand", "print_time", "error_on_fail", "show_eval_warnings",
                              "verbose", "verbose_init", "record_time", "ipopt"})
#: IPOPT options that decide which NLP functions exist (the Hessian of the Lagrangian)
_CODE_IPOPT_OPTIONS = ("hessian_approximation",)
#: NLP functions IPOPT can call (besides the oracle ``nlp``); those a solver has are generated
_FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "nlp_grad")


class KernelError(EdubotOptError):
    """A compiled kernel was required (``mode='compiled'``) and cannot be built or loaded."""


class KernelStatus(str, Enum):
    """State of a key in the kernel cache (:func:`status`)."""

    READY = "ready"  #: built and published
    BUILDING = "building"  #: a live process holds the build lock
    ABSENT = "absent"  #: not built, no build running
    FAILED = "failed"  #: cannot be built or loaded here (recorded): the VM for good
    OFF = "off"  #: no usable cache folder (``EDUBOT_OPT_CACHE=off`` or not writable)


# ----------------------------------------------------------------- configuration
def cache_dir() -> Path | None:
    """The kernel folder, created if needed; ``None`` when disabled or not writable."""
    root = os.environ.get(ENV_CACHE, "")
    if root.strip().lower() == "off":
        return None
    if not root:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"),
                                                                 ".cache")
        root = os.path.join(base, "edubot_opt")
    folder = Path(root) / "kernels"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return folder if os.access(folder, os.W_OK | os.X_OK) else None


def compiler() -> list[str] | None:
    """The C compiler command (``$CC``, else ``cc``, else ``gcc``), resolved; ``None`` if none."""
    cc = os.environ.get("CC", "").strip()
    for cand in ([cc] if cc else ["cc", "gcc"]):
        argv = shlex.split(cand)
        path = shutil.which(argv[0]) if argv else None
        if path:
            return [path, *argv[1:]]
    return None


def _code_options(opts: dict) -> dict:
    """The part of nlpsol options ``opts`` that changes the generated code."""
    out = {k: v for k, v in opts.items() if k not in _RUNTIME_OPTIONS}
    ip = opts.get("ipopt", {})
    out["ipopt"] = {k: ip[k] for k in _CODE_IPOPT_OPTIONS if k in ip}
    return out


def _nlp_function(nlp: dict) -> ca.Function:
    """The NLP ``{'x', 'p', 'f', 'g'}`` as one MX Function ``(x, p) -> (f, g)``."""
    def mx(v):
        return v if isinstance(v, ca.MX) else ca.MX(v)

    p = nlp.get("p", ca.MX(0, 1))
    return ca.Function("nlp", [nlp["x"], p], [mx(nlp.get("f", 0)), mx(nlp.get("g", ca.MX(0, 1)))],
                       ["x", "p"], ["f", "g"])


def kernel_key(fn: ca.Function, opts: dict, key_extra=(), cc: list[str] | None = None) -> str:
    """SHA-256 (hex) of what determines the compiled kernel of NLP function ``fn``.

    Parameters
    ----------
    fn
        The NLP as a Function ``(x, p) -> (f, g)`` (its serialization is hashed).
    opts
        The nlpsol options (only those that change the generated code count).
    key_extra
        Anything JSON-serializable the caller wants in the key.
    cc
        Compiler command (default :func:`compiler`).
    """
    cc = compiler() if cc is None else cc
    h = hashlib.sha256()
    head = {"format": _FORMAT, "casadi": ca.__version__, "cc": cc, "cflags": list(CFLAGS),
            "options": _code_options(opts), "extra": key_extra}
    h.update(json.dumps(head, sort_keys=True, default=str).encode())
    h.update(b"\0")
    h.update(fn.serialize().encode())
    return h.hexdigest()


# --------------------------------------------------------------------- cache entries
def _paths(folder: Path, key: str) -> dict[str, Path]:
    return {s: folder / f"{key}.{s}" for s in ("so", "json", "failed", "lock")}


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. EPERM: it exists
        return True
    return True


def _lock_stale(lock: Path) -> bool:
    """A lock whose process is gone (same host) or older than :data:`STALE_LOCK_S`."""
    try:
        age = time.time() - lock.stat().st_mtime
    except OSError:
        return False
    if age > STALE_LOCK_S:
        return True
    try:
        info = json.loads(lock.read_text() or "{}")
    except (OSError, ValueError):  # being written: young, so not stale
        return False
    if info.get("host") == socket.gethostname() and isinstance(info.get("pid"), int):
        return not _pid_alive(info["pid"])
    return False


def status(folder: Path | None, key: str) -> KernelStatus:
    """Where ``key`` stands in the cache ``folder`` (a few ``stat`` calls)."""
    if folder is None:
        return KernelStatus.OFF
    p = _paths(folder, key)
    if p["failed"].exists():
        return KernelStatus.FAILED
    if p["json"].exists():
        return KernelStatus.READY
    if p["lock"].exists() and not _lock_stale(p["lock"]):
        return KernelStatus.BUILDING
    return KernelStatus.ABSENT


def _record_failure(folder: Path, key: str, reason: str) -> None:
    with contextlib.suppress(OSError):
        write_text_atomic(_paths(folder, key)["failed"],
                          json.dumps({"reason": reason[-4000:], "time": time.time()}))


def failure_reason(folder: Path | None, key: str) -> str | None:
    """Why ``key`` cannot be built (``None``: no failure recorded)."""
    if folder is None:
        return None
    try:
        return str(json.loads(_paths(folder, key)["failed"].read_text()).get("reason", ""))
    except (OSError, ValueError):
        return None


def _prune(folder: Path, keep: int = MAX_KERNELS) -> None:
    """Delete the least recently used kernels beyond ``keep`` (marker first, then library)."""
    entries = []
    for meta in folder.glob("*.json"):
        with contextlib.suppress(OSError):
            entries.append((meta.stat().st_mtime, meta))
    entries.sort(reverse=True)
    for _, meta in entries[keep:]:
        # a process that loaded the library keeps its mapping; one that reads the marker
        # after this finds the key absent and builds it again
        with contextlib.suppress(OSError):
            meta.unlink()
        with contextlib.suppress(OSError):
            meta.with_suffix(".so").unlink()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _load_options(opts: dict) -> dict:
    out = copy.deepcopy(opts)
    out.pop("expand", None)  # nothing to expand in a library
    return out


# ----------------------------------------------------------------- background builds
#: builds started by this process (reaped by a waiting thread: no zombies)
_RUNNING: list[subprocess.Popen] = []
_RUNNING_LOCK = threading.Lock()


def _running() -> int:
    with _RUNNING_LOCK:
        _RUNNING[:] = [pr for pr in _RUNNING if pr.poll() is None]
        return len(_RUNNING)


def _spawn(folder: Path, key: str, fn: ca.Function, opts: dict, cc: list[str]
           ) -> subprocess.Popen | None:
    """Write the build job of ``key`` and start its builder process."""
    job = folder / f"{key}.{os.getpid()}.{threading.get_ident()}.job"
    try:
        write_text_atomic(job, json.dumps({
            "key": key, "function": fn.serialize(), "cc": cc, "cflags": list(CFLAGS),
            "build_options": {**_load_options(opts), "expand": False},
            "load_options": _load_options(opts)}))
    except OSError:
        return None
    pkg_root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [pkg_root, env.get("PYTHONPATH")]))
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "edubot_opt.core.kernels", str(job)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True, close_fds=True, env=env, cwd=pkg_root)
    except OSError as exc:
        with contextlib.suppress(OSError):
            job.unlink()
        _record_failure(folder, key, f"cannot start the builder: {exc}")
        return None
    with _RUNNING_LOCK:
        _RUNNING.append(proc)
    threading.Thread(target=proc.wait, name=f"kernel-build-{key[:8]}", daemon=True).start()
    return proc


def _acquire(lock: Path) -> bool:
    """Take the build lock (``O_EXCL``); a stale one is taken over once."""
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            if _lock_stale(lock):
                with contextlib.suppress(OSError):
                    lock.unlink()
                continue
            return False
        with os.fdopen(fd, "w") as fh:
            json.dump({"pid": os.getpid(), "host": socket.gethostname(), "time": time.time()},
                      fh)
        return True
    return False


def build(job_path: str | os.PathLike) -> int:
    """Build the kernel of a job file (the builder process's work); 0 unless interrupted.

    Generates the C code of the NLP functions, compiles it, checks that IPOPT
    loads it and publishes it (library, then checksum: the ready marker). Any
    failure is recorded as ``KEY.failed``.
    """
    job_path = Path(job_path)
    folder = job_path.parent
    try:
        job = json.loads(job_path.read_text())
    except (OSError, ValueError):
        return 0
    key = job["key"]
    p = _paths(folder, key)
    if not _acquire(p["lock"]):
        job_path.unlink(missing_ok=True)
        return 0
    c_name = f"kernel_{key[:16]}_{os.getpid()}"  # CasADi wants an identifier
    c_file, so_tmp = folder / f"{c_name}.c", folder / f".{key}.{os.getpid()}.so"
    try:
        if status(folder, key) in (KernelStatus.READY, KernelStatus.FAILED):
            return 0
        t0 = time.perf_counter()
        fn = ca.Function.deserialize(job["function"])
        solver = ca.nlpsol("kernel", "ipopt", fn, job["build_options"])
        cg = ca.CodeGenerator(c_name, {"with_header": False})
        cg.add(solver.oracle())  # "nlp": the library's entry IPOPT's interface looks up
        have = set(solver.get_function())  # e.g. no nlp_hess_l with a limited-memory Hessian
        for name in _FUNCTIONS:
            if name in have:
                cg.add(solver.get_function(name))
        cg.generate(str(folder) + os.sep)
        cmd = [*job["cc"], *job["cflags"], str(c_file), "-o", str(so_tmp)]
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=STALE_LOCK_S)
        except (OSError, subprocess.TimeoutExpired) as exc:
            _record_failure(folder, key, f"{shlex.join(cmd)}: {exc}")
            return 0
        if out.returncode != 0 or not so_tmp.exists():
            _record_failure(folder, key, f"{shlex.join(cmd)} exited {out.returncode}: "
                                         f"{out.stderr.strip()}")
            return 0
        ca.nlpsol("probe", "ipopt", str(so_tmp), job["load_options"])  # it loads
        sha = _sha256(so_tmp)
        os.replace(so_tmp, p["so"])
        write_text_atomic(p["json"], json.dumps({
            "sha256": sha, "casadi": ca.__version__, "cc": job["cc"], "cflags": job["cflags"],
            "c_bytes": c_file.stat().st_size, "build_s": time.perf_counter() - t0,
            "time": time.time()}))
        _prune(folder)
        return 0
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # any failure: recorded, the VM for good
        _record_failure(folder, key, f"{type(exc).__name__}: {exc}")
        return 0
    finally:
        for f in (c_file, so_tmp, job_path):
            with contextlib.suppress(OSError):
                f.unlink()
        with contextlib.suppress(OSError):
            p["lock"].unlink()


# -------------------------------------------------------------------------- solver
class KernelSolver:
    """An IPOPT ``nlpsol`` that runs compiled code once its kernel is built.

    Called like the CasADi solver it wraps (``solver(x0=..., p=..., ...)``,
    ``solver.stats()``). Made by :func:`nlpsol`.

    Attributes
    ----------
    name, mode
        The solver's name and its :data:`KERNEL_MODES` entry.
    key
        The cache key of its kernel (``None`` when only the VM is possible).
    folder
        The kernel cache folder (``None``: disabled).
    """

    def __init__(self, name: str, nlp: dict, opts: dict, key_extra=(), mode: str = "auto"
                 ) -> None:
        check_choice("kernels.nlpsol", "mode", mode, KERNEL_MODES)
        self.name, self.mode = name, mode
        self._opts = copy.deepcopy(opts)
        self._fn: ca.Function | None = None
        self._job: ca.Function | None = None  # the NLP while a build may still come
        self._kind = "vm"
        self._proc: subprocess.Popen | None = None  # the build this solver started
        self._nlp = nlp  # for a VM solver built on demand under vm_only()
        self._vm: ca.Function | None = None
        self.key: str | None = None
        self.folder = None if mode == "vm" else cache_dir()
        if mode == "vm" or (self.folder is None and mode == "auto") or (
                _VM_ONLY and mode == "auto"):
            self._fn = self._vm = ca.nlpsol(name, "ipopt", nlp, self._opts)
            return
        if self.folder is None:
            raise KernelError(f"kernels.nlpsol mode='compiled' for {name!r}: no kernel cache "
                              f"({ENV_CACHE}={os.environ.get(ENV_CACHE, '')!r} or the cache "
                              "folder is not writable)")
        self._cc = compiler()
        fn = _nlp_function(nlp)
        self.key = kernel_key(fn, self._opts, key_extra, self._cc or ["none"])
        st = status(self.folder, self.key)
        if st is KernelStatus.READY:
            if self._load():
                return
            st = status(self.folder, self.key)  # recorded as failed
        if mode == "compiled":
            self._build_and_wait(fn)
            return
        self._fn = self._vm = ca.nlpsol(name, "ipopt", nlp, self._opts)
        if st is not KernelStatus.FAILED:
            self._job = fn
            if st is not KernelStatus.BUILDING:
                self._start()

    # --------------------------------------------------------------- public
    @property
    def kernel(self) -> str:
        """What runs now: ``'compiled'`` or ``'vm'``."""
        return "vm" if _VM_ONLY and self.mode == "auto" else self._kind

    @property
    def pending(self) -> bool:
        """A compiled kernel may still replace the VM (its build is not finished or started)."""
        return self._job is not None

    @property
    def function(self) -> ca.Function:
        """The CasADi solver that runs now."""
        if _VM_ONLY and self.mode == "auto":
            if self._vm is None:  # a solver that loaded its kernel: its VM twin, once
                self._vm = ca.nlpsol(self.name, "ipopt", self._nlp, self._opts)
            return self._vm
        self._poll()
        return self._fn

    def __call__(self, *args, **kwargs):
        self._last = self.function
        return self._last(*args, **kwargs)

    def stats(self) -> dict:
        """``stats()`` of the last call (IPOPT's return status, iterations, timings)."""
        return getattr(self, "_last", self._fn).stats()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for a pending build (``timeout`` s); whether the compiled kernel now runs.

        A build this solver started is also waited for to exit (it removes its
        lock and temporary files after publishing).
        """
        t_end = None if timeout is None else time.monotonic() + timeout
        while self.pending and (t_end is None or time.monotonic() < t_end):
            self._poll()
            if self.pending:
                time.sleep(0.02)
        if self._proc is not None and not self.pending:
            left = None if t_end is None else max(t_end - time.monotonic(), 0.0)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._proc.wait(timeout=left)
        return self._kind == "compiled"

    def __repr__(self) -> str:
        return (f"KernelSolver({self.name!r}, mode={self.mode!r}, kernel={self._kind!r}"
                + (", pending" if self.pending else "") + ")")

    # -------------------------------------------------------------- internal
    def _start(self) -> None:
        """Start the build unless one is running here already (one at a time per process)."""
        if self._cc is None:
            _record_failure(self.folder, self.key, f"no C compiler found "
                                                   f"(CC={os.environ.get('CC', '')!r})")
            self._job = None
            return
        if _running() == 0:
            self._proc = _spawn(self.folder, self.key, self._job, self._opts, self._cc)

    def _poll(self) -> None:
        """The cheap check before a call: switch to the kernel once it is ready."""
        if self._job is None:
            return
        st = status(self.folder, self.key)
        if st is KernelStatus.READY:
            self._job = None
            self._load()
        elif st is KernelStatus.FAILED:
            self._job = None
        elif st is KernelStatus.ABSENT:
            self._start()

    def _load(self) -> bool:
        """Load the published library (checksum first); a bad one is recorded as failed."""
        p = _paths(self.folder, self.key)
        try:
            meta = json.loads(p["json"].read_text())
            if _sha256(p["so"]) != meta.get("sha256"):
                raise OSError(f"{p['so']} does not match its checksum")
            fn = ca.nlpsol(self.name, "ipopt", str(p["so"]), _load_options(self._opts))
        except (OSError, ValueError, RuntimeError) as exc:
            if isinstance(exc, FileNotFoundError) and not p["json"].exists():
                return False  # pruned meanwhile: absent, not broken
            _record_failure(self.folder, self.key, f"cannot load the kernel: {exc}")
            return False
        with contextlib.suppress(OSError):
            os.utime(p["json"])  # recently used: kept by _prune
        self._fn, self._kind = fn, "compiled"
        return True

    def _build_and_wait(self, fn: ca.Function) -> None:
        """``mode='compiled'``: build (or wait for another process's build) and load."""
        if self._cc is None:
            raise KernelError(f"kernels.nlpsol mode='compiled' for {self.name!r}: no C compiler "
                              f"found (CC={os.environ.get('CC', '')!r})")
        proc = None
        while True:
            st = status(self.folder, self.key)
            if st is KernelStatus.READY:
                if proc is not None:
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        proc.wait(timeout=60.0)  # it removes its lock and temporary files
                if self._load():
                    return
                continue  # recorded as failed: the next status says so
            if st is KernelStatus.FAILED:
                raise KernelError(f"compiled kernel of {self.name!r} unavailable: "
                                  f"{failure_reason(self.folder, self.key)}")
            if st is KernelStatus.ABSENT:
                if proc is not None and proc.poll() is not None:
                    raise KernelError(f"the kernel build of {self.name!r} ended without a "
                                      f"result (exit {proc.returncode})")
                if proc is None:
                    proc = _spawn(self.folder, self.key, fn, self._opts, self._cc)
                    if proc is None:
                        raise KernelError(f"cannot start the kernel build of {self.name!r}: "
                                          f"{failure_reason(self.folder, self.key)}")
            time.sleep(0.02)


#: set by :func:`vm_only`: every ``'auto'`` solver runs in the VM meanwhile
_VM_ONLY = False


@contextlib.contextmanager
def vm_only():
    """Run every ``'auto'`` solver in the CasADi VM inside the block (this process).

    For work whose results must not depend on timing: an ``'auto'`` solver
    switches to its kernel when a background build finishes, and compiled code
    rounds differently from the VM (by ~1e-14), so two runs of a sweep could
    differ in the last bits, or in a verdict at a tolerance's edge, depending on
    when each process's kernels became ready. Solvers built inside the block
    build no kernel; ones that already run compiled code use a VM twin (built
    once). ``'compiled'`` solvers are not affected.
    """
    global _VM_ONLY
    old, _VM_ONLY = _VM_ONLY, True
    try:
        yield
    finally:
        _VM_ONLY = old


def nlpsol(name: str, nlp: dict, opts: dict, key_extra=(), mode: str = "auto") -> KernelSolver:
    """An IPOPT solver of ``nlp`` that uses a cached compiled kernel when it can.

    Parameters
    ----------
    name
        Solver name.
    nlp
        ``{'x', 'p', 'f', 'g'}`` in MX (kept compact, e.g. ``mapaccum`` flows: its
        generated C code is what gets compiled; the VM expands it if ``opts``
        says ``expand``).
    opts
        ``nlpsol`` options (``expand`` applies to the VM only).
    key_extra
        JSON-serializable extra content of the cache key.
    mode
        ``'auto'``: compiled if cached, else the VM while a background build
        runs; ``'vm'``: never compiled; ``'compiled'``: build now and wait
        (:class:`KernelError` if impossible).
    """
    return KernelSolver(name, nlp, opts, key_extra, mode)


def _main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m edubot_opt.core.kernels JOB_FILE", file=sys.stderr)
        return 2
    with contextlib.suppress(OSError, AttributeError):
        os.nice(10)  # a background build yields to the foreground work
    return build(argv[0])


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))
