"""Compiled NLP kernels: cache keys, background builds, fallbacks, results equal to the VM.

Every test has its own cache folder (``EDUBOT_OPT_CACHE``); the builds use the
bouncing ball (one mode, a ~1 s compile); the EduBot comparison is slow.

Agreement of compiled and VM solutions: both evaluate the same residual and
Jacobian (the compiled code only orders the floating-point operations
differently) and stop at a residual ``r <= tol``. Two solutions of the same
square system with residuals ``r1, r2`` differ by at most
``||G_w^-1|| (r1 + r2)`` to first order, with ``G_w`` the BVP Jacobian at the
solution; that bound (plus rounding of ``w`` itself) is what is asserted,
computed from the Jacobian rather than from a printed difference.
"""

import json
import os
import shutil
import subprocess
import sys
import time

import casadi as ca
import numpy as np
import pytest
from edubot_opt_problems.bouncing_ball import BOUNCING_BALL, bouncing_ball_model, period_one_orbit
from edubot_opt_problems.rimless_wheel import rimless_wheel_model

from edubot_opt.core import kernels
from edubot_opt.core.errors import OptionError
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.solve import GaitSolver, SolveOptions, ipopt_converged
from edubot_opt.orbit.transcription import TranscriptionOptions

P_BALL = {**BOUNCING_BALL.resolve(), "A": 0.3}
SEQ = ("impact", "impact")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A private, empty kernel cache folder."""
    monkeypatch.setenv(kernels.ENV_CACHE, str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    return tmp_path / "kernels"


@pytest.fixture(scope="module")
def ball_kernel(tmp_path_factory):
    """A folder holding the compiled kernel of the bouncing-ball gait NLP (built once)."""
    root = tmp_path_factory.mktemp("ball_kernel")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(kernels.ENV_CACHE, str(root))
        mp.delenv("CC", raising=False)
        assert ball_solver("compiled").solver.kernel == "compiled"
    return root / "kernels"


@pytest.fixture
def built(cache, ball_kernel):
    """A private cache folder that already holds the bouncing-ball kernel (copied: new files)."""
    shutil.copytree(ball_kernel, cache)
    return cache


def ball_guess(solver):
    """The decision vector of a simulation from near the period-one orbit."""
    from edubot_opt.orbit.gaits import discover

    q = np.asarray(period_one_orbit(P_BALL, 1)) + [0.02, 0.1]
    g = discover(solver.system, solver.system.param_vector(P_BALL), q)
    assert g.sequence == SEQ
    return solver.bvp.guess_from_simulation(g.simulation, solver.system.param_vector(P_BALL))


def ball_solver(kernel="auto", transcription=None, **opts):
    return GaitSolver(bouncing_ball_model(), SEQ, transcription,
                      options=SolveOptions(kernel=kernel, **opts))


def agreement_bound(a, b, residual_b=None) -> float:
    """``||G_w^-1||_inf (r_a + r_b)`` plus rounding of ``w``: how far two solutions may differ."""
    bvp = a.bvp
    P = bvp.nlp_params(a.params)
    J = ca.Function("J", [bvp.unknowns, bvp.params], [ca.jacobian(bvp.g, bvp.unknowns)])
    Ginv = np.linalg.inv(np.asarray(J(a.w, P)))
    r_b = b.residual if residual_b is None else residual_b
    return float(np.max(np.sum(np.abs(Ginv), axis=1)) * (a.residual + r_b)
                 + 1e-15 * max(1.0, float(np.max(np.abs(a.w)))))


def files(folder, suffix):
    return sorted(folder.glob(f"*.{suffix}")) if folder.exists() else []


def test_option_validation():
    with pytest.raises(OptionError, match="kernel"):
        SolveOptions(kernel="fast")
    with pytest.raises(OptionError, match="mode"):
        kernels.nlpsol("x", {"x": ca.MX.sym("x"), "f": 0, "g": ca.MX.sym("x")}, {}, (), "gcc")


def test_compiled_equals_vm_and_key_reused(built):
    cache = built
    vm = ball_solver("vm")
    guess = ball_guess(vm)
    p = vm.system.param_vector(P_BALL)
    s_vm = vm.solve(p, guess)
    assert s_vm.success and vm.solver.kernel == "vm" and vm.solver.key is None
    before = sorted(cache.iterdir())

    comp = ball_solver("compiled")
    assert comp.solver.kernel == "compiled"
    s_c = comp.solve(p, guess)
    assert s_c.success, s_c.message
    bound = agreement_bound(s_vm, s_c)
    assert bound < 1e-10  # the bound is informative (||G^-1|| ~ 5, residuals ~ 1e-13)
    assert np.max(np.abs(s_c.w - s_vm.w)) <= bound
    assert s_c.iterations == s_vm.iterations  # same iterates up to rounding
    assert sorted(cache.iterdir()) == before  # 'vm' and a cached kernel build nothing
    (so,) = files(cache, "so")
    meta = json.loads(so.with_suffix(".json").read_text())
    assert meta["sha256"] and meta["casadi"] == ca.__version__
    assert not files(cache, "lock") and not files(cache, "c") and not files(cache, "job")

    # runtime options are not in the key: a new solver reuses the library, no build
    mtime = so.stat().st_mtime_ns
    again = ball_solver("auto", tol=1e-11, max_iter=50, print_level=0, verify_rtol=1e-12)
    assert again.solver.key == comp.solver.key
    assert again.solver.kernel == "compiled" and not again.solver.pending
    assert kernels._running() == 0 and files(cache, "so") == [so]
    assert so.stat().st_mtime_ns == mtime
    # nor are the parameter values (NLP parameters)
    s_p = again.solve({**P_BALL, "e": 0.75}, guess)
    ref = ball_solver("vm").solve({**P_BALL, "e": 0.75}, guess)
    assert s_p.success and ref.success
    assert np.max(np.abs(s_p.w - ref.w)) <= agreement_bound(ref, s_p)


def test_key_changes_with_model_and_options(cache, monkeypatch):
    # keys only (no builds): the VM with a pending build we never wait for
    monkeypatch.setenv("CC", "/nonexistent/cc")  # no compiler: nothing is spawned
    base = ball_solver().solver.key
    assert ball_solver().solver.key == base  # deterministic
    assert ball_solver(transcription=TranscriptionOptions(steps_per_node=6)).solver.key != base
    assert ball_solver(transcription=TranscriptionOptions(closing="periodic")).solver.key != base
    assert ball_solver(hessian="exact").solver.key != base
    wheel = GaitSolver(rimless_wheel_model(), ("collision", "collision"),
                       TranscriptionOptions(closing="periodic"), options=SolveOptions())
    assert wheel.solver.key not in (base, None)
    monkeypatch.setenv("CC", "/nonexistent/other-cc")
    assert ball_solver().solver.key == base  # unresolvable compilers are all "none"
    f = ca.Function("f", [ca.MX.sym("x")], [0])
    assert kernels.kernel_key(f, {}, cc=["/usr/bin/cc"]) != kernels.kernel_key(
        f, {}, cc=["/usr/bin/clang"])
    assert kernels.kernel_key(f, {}, cc=["/usr/bin/cc"]) != kernels.kernel_key(
        f, {}, ("other",), cc=["/usr/bin/cc"])
    assert kernels._running() == 0


def test_changed_model_is_rebuilt(built):
    cache = built
    a = ball_solver("compiled")
    b = ball_solver("compiled", transcription=TranscriptionOptions(steps_per_node=6))
    assert a.solver.key != b.solver.key
    assert a.solver.kernel == b.solver.kernel == "compiled"
    assert len(files(cache, "so")) == 2
    guess = ball_guess(b)
    p = b.system.param_vector(P_BALL)
    s_b, s_vm = b.solve(p, guess), ball_solver(
        "vm", transcription=TranscriptionOptions(steps_per_node=6)).solve(p, guess)
    assert s_b.success and np.max(np.abs(s_b.w - s_vm.w)) <= agreement_bound(s_vm, s_b)


def test_background_build_switches_later_solves(cache):
    s = ball_solver("auto")
    assert s.solver.kernel == "vm" and s.solver.pending  # never blocks the first result
    guess = ball_guess(s)
    p = s.system.param_vector(P_BALL)
    first = s.solve(p, guess)
    assert s.solver.wait(timeout=120.0), kernels.failure_reason(cache, s.solver.key)
    second = s.solve(p, guess)
    assert s.solver.kernel == "compiled" and first.success and second.success
    assert np.max(np.abs(first.w - second.w)) <= agreement_bound(first, second)
    # the builder was reaped (no zombie) and left only the library and its checksum
    deadline = time.monotonic() + 10.0
    while kernels._running() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert kernels._running() == 0
    assert [f.suffix for f in sorted(cache.iterdir())] == [".json", ".so"]


def test_corrupt_or_missing_library_falls_back_to_vm(built):
    cache = built
    ref = ball_solver("compiled")
    key = ref.solver.key
    guess = ball_guess(ref)
    p = ref.system.param_vector(P_BALL)
    good = ref.solve(p, guess)
    so = cache / f"{key}.so"
    # a new file (writing into the loaded library would change this process's mapped code)
    so.unlink()
    so.write_bytes(b"\x7fELF not a library")
    s = ball_solver("auto")
    assert s.solver.kernel == "vm" and not s.solver.pending
    assert "checksum" in kernels.failure_reason(cache, key)
    bad = s.solve(p, guess)
    assert bad.success and np.max(np.abs(bad.w - good.w)) <= agreement_bound(good, bad)
    with pytest.raises(kernels.KernelError, match="checksum"):
        ball_solver("compiled")
    # a library missing behind its checksum: the same (recorded, not retried)
    (cache / f"{key}.failed").unlink()
    so.unlink()
    s = ball_solver("auto")
    assert s.solver.kernel == "vm" and not s.solver.pending
    assert kernels.status(cache, key) is kernels.KernelStatus.FAILED


def test_failing_or_missing_compiler_stays_in_vm(cache, monkeypatch):
    monkeypatch.setenv("CC", "/bin/false")
    s = ball_solver("auto")
    guess = ball_guess(s)
    p = s.system.param_vector(P_BALL)
    assert not s.solver.wait(timeout=120.0)  # the build ends, failed
    assert s.solver.kernel == "vm"
    assert "exited 1" in kernels.failure_reason(cache, s.solver.key)
    assert s.solve(p, guess).success
    again = ball_solver("auto")  # recorded: no new build
    assert again.solver.kernel == "vm" and not again.solver.pending
    assert kernels._running() == 0
    with pytest.raises(kernels.KernelError, match="exited 1"):
        ball_solver("compiled")
    assert not files(cache, "so") and not files(cache, "lock")

    monkeypatch.setenv("CC", "/nonexistent/cc")
    s = ball_solver("auto")
    assert s.solver.kernel == "vm" and not s.solver.pending and kernels._running() == 0
    assert "no C compiler" in kernels.failure_reason(cache, s.solver.key)
    with pytest.raises(kernels.KernelError, match="no C compiler"):
        ball_solver("compiled")


def test_cache_off(monkeypatch, tmp_path):
    monkeypatch.setenv(kernels.ENV_CACHE, "off")
    assert kernels.cache_dir() is None
    s = ball_solver("auto")
    assert s.solver.kernel == "vm" and s.solver.key is None and not s.solver.pending
    with pytest.raises(kernels.KernelError, match="off"):
        ball_solver("compiled")
    monkeypatch.setenv(kernels.ENV_CACHE, str(tmp_path / "root"))
    assert kernels.cache_dir() == tmp_path / "root" / "kernels"
    monkeypatch.delenv(kernels.ENV_CACHE)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert kernels.cache_dir() == tmp_path / "xdg" / "edubot_opt" / "kernels"


def test_concurrent_builds_of_one_key(cache):
    """Two builder processes for one key (two sweep workers): one builds, the other yields."""
    s = ball_solver("vm")
    nlp = {"x": s.bvp.unknowns, "p": s.bvp.params, "f": 0, "g": s.bvp.compact_g}
    fn = kernels._nlp_function(nlp)
    opts = s.ipopt_options
    cc = kernels.compiler()
    key = kernels.kernel_key(fn, opts, ("GaitSolver",), cc)
    cache.mkdir(parents=True, exist_ok=True)
    # a lock left by a dead process is taken over
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (cache / f"{key}.lock").write_text(json.dumps({"pid": dead.pid, "host": os.uname()[1]}))
    assert kernels.status(cache, key) is kernels.KernelStatus.ABSENT
    procs = [kernels._spawn(cache, key, fn, opts, cc) for _ in range(2)]
    for pr in procs:
        pr.wait(timeout=120)
    assert kernels.status(cache, key) is kernels.KernelStatus.READY
    assert len(files(cache, "so")) == 1 and not files(cache, "lock") and not files(cache, "job")
    auto = ball_solver("auto")
    assert auto.solver.key == key and auto.solver.kernel == "compiled"


def test_solve_gait_and_continuation_corrector_use_the_cache(built):
    sol = solve_gait(bouncing_ball_model(), P_BALL,
                     np.asarray(period_one_orbit(P_BALL, 1)) + [0.02, 0.1],
                     options=SolveOptions(kernel="compiled"))
    assert sol.success and sol.solver.solver.kernel == "compiled"
    from edubot_opt.continuation.step import Corrector

    corr = Corrector(sol.solver, sol.system.parameter_names.index("A"), 1.0)
    assert corr.nlp.kernel == "compiled" and corr.nlp.key != sol.solver.solver.key
    # the scale is an NLP parameter: every start value shares the kernel
    other = Corrector(sol.solver, sol.system.parameter_names.index("A"), 0.3)
    assert other.nlp.key == corr.nlp.key and other.nlp.kernel == "compiled"
    n = sol.bvp.layout.size
    t = np.zeros(n + 1)
    t[-1] = 1.0  # arclength along the parameter: mu fixed at the prediction
    P = sol.bvp.nlp_params(sol.params)
    for c in (corr, other):
        w, mu_s, g, stats = c.correct(P, sol.w, P_BALL["A"] / c.scale, t)
        assert ipopt_converged(stats["return_status"])
        r = float(np.max(np.abs(g)))
        # the arclength row fixes mu at A (to rounding): the same orbit
        assert r <= 1e-12 and mu_s * c.scale == pytest.approx(P_BALL["A"], abs=1e-14)
        assert np.max(np.abs(w - sol.w)) <= agreement_bound(sol, sol, r)


def test_least_recently_used_kernels_are_pruned(tmp_path):
    for i, key in enumerate(("a", "b", "c")):
        (tmp_path / f"{key}.so").write_bytes(b"x")
        (tmp_path / f"{key}.json").write_text("{}")
        os.utime(tmp_path / f"{key}.json", (1e9 + i, 1e9 + i))
    kernels._prune(tmp_path, keep=2)
    assert sorted(f.name for f in tmp_path.iterdir()) == ["b.json", "b.so", "c.json", "c.so"]
    assert kernels.status(tmp_path, "a") is kernels.KernelStatus.ABSENT


@pytest.mark.slow
def test_edubot_compiled_equals_vm(cache):
    from edubot_opt_problems.edubot import EDUBOT, edubot_model

    from edubot_opt.orbit.gaits import discover

    system = edubot_model("damped")
    p = system.param_vector(EDUBOT.resolve())
    g = discover(system, p, np.array([-0.32, 0.02, -0.77]))
    sols = []
    for kernel in ("vm", "compiled"):
        s = GaitSolver(system, g.sequence, options=SolveOptions(kernel=kernel))
        assert s.solver.kernel == kernel
        sols.append(s.solve(p, s.bvp.guess_from_simulation(g.simulation, p)))
    vm, comp = sols
    assert vm.success and comp.success
    assert np.max(np.abs(comp.w - vm.w)) <= agreement_bound(vm, comp)
    assert comp.iterations == vm.iterations


def test_vm_only_runs_the_vm_bitwise_and_builds_nothing(built, cache):
    """Inside ``vm_only()`` an 'auto' solver that loaded its kernel solves in the VM: the
    same decision vector bit for bit as a 'vm' solver (same functions, same operations);
    an 'auto' solver built inside starts no background build. Outside, it is compiled."""
    vm = ball_solver("vm")
    guess = ball_guess(vm)
    p = vm.system.param_vector(P_BALL)
    ref = vm.solve(p, guess)
    auto = ball_solver("auto")
    assert auto.solver.kernel == "compiled"
    with kernels.vm_only():
        assert auto.solver.kernel == "vm"
        inside = auto.solve(p, guess)
        other = GaitSolver(bouncing_ball_model(), SEQ, TranscriptionOptions(nodes_per_segment=3),
                           options=SolveOptions(kernel="auto"))
        assert other.solver.kernel == "vm" and not other.solver.pending
    assert np.array_equal(inside.w, ref.w) and inside.iterations == ref.iterations
    assert auto.solver.kernel == "compiled"
    outside = auto.solve(p, guess)
    assert np.max(np.abs(outside.w - ref.w)) <= agreement_bound(ref, outside)
    assert kernels._running() == 0 and not files(cache, "lock")
