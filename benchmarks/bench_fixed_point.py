"""Benchmark: time to the damped dominant EduBot gait, edubot_opt against plain scipy shooting.

Run with ``python benchmarks/bench_fixed_point.py [--repeats N] [--profile]``.

Problem: the mirrored half-stride fixed point (period-one gait) of the damped
EduBot with energy addition (``edubot_model("damped")``, preset ``edubot``), from
the seed ``q = (hd, th, thd) = (-0.32, 0.02, -0.77)`` on the touchdown section
``h = l0 + w sin|th|``; the gait is the dominant one (lands on the soft leg first).

* ours, warm: the :class:`~edubot_opt.orbit.solve.GaitSolver` is built beforehand; timed are
  ``discover`` + ``bvp.guess_from_simulation`` + ``solve`` (the full way from the seed) and
  ``solve`` alone (IPOPT plus the built-in verification), best of N after a warm-up;
  both with the NLP's compiled kernel (``SolveOptions(kernel='compiled')``: built first, and
  waited for, unless already in the kernel cache, see :mod:`edubot_opt.core.kernels`) and with
  the CasADi VM (``kernel='vm'``);
* ours, cold: the same including building the ``GaitSolver`` (CasADi/IPOPT setup), in this
  process and, separately, in a fresh Python process (model construction and first-call
  compilation of the simulator included, imports reported apart), with the kernel cached
  (``kernel='auto'``, what a user's second run gets) and with the VM;
* multipliers: ``GaitSolution.floquet()`` on a fresh solution, against one solve;
* baseline: what a user would write without the toolkit, self-contained below: a hand-written
  ``math``/NumPy right-hand side per regime, ``solve_ivp`` (DOP853, terminal events,
  rtol 1e-11, atol 1e-13) for the mirrored return map, ``scipy.optimize.root`` (``hybr``,
  finite-difference Jacobian) from the same seed; its multipliers are the eigenvalues of a
  central finite-difference Jacobian of that map.

Accuracy is the max-norm distance over ``(hd, th, thd)`` from a high-precision reference:
the baseline map at rtol 1e-13 (atol 1e-15) solved to ``xtol`` 1e-13. Its uncertainty is
bounded by its distance from the same computation at rtol 1e-12, and it is cross-checked
with edubot_opt's own simulator (an independent right-hand side) at rtol 1e-13. Reference
multipliers: Richardson-extrapolated central differences of the reference map.
Times are best-of wall and CPU (``process_time``) times; the targets use wall times.
The targets of the issue are checked and printed as met or not; nothing is tuned to meet them.
The last lines are the issue's table row. The kernel cache is the user's (``EDUBOT_OPT_CACHE``
sets another folder).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

_T_START = time.perf_counter()  # before the heavy imports (for the fresh-process cold run)

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402
from edubot_opt_problems.edubot import EDUBOT, edubot_model  # noqa: E402
from plain_edubot import PlainReturnMap  # noqa: E402
from scipy.optimize import root  # noqa: E402

from edubot_opt import SimOptions  # noqa: E402
from edubot_opt.core import kernels  # noqa: E402
from edubot_opt.orbit.gaits import discover  # noqa: E402
from edubot_opt.orbit.solve import GaitSolver, SolveOptions  # noqa: E402
from edubot_opt.orbit.transcription import TranscriptionOptions  # noqa: E402
from edubot_opt.sim.returnmap import ReturnMap  # noqa: E402

_T_IMPORTED = time.perf_counter()

#: seed on the section, (hd, th, thd)
Q_SEED = np.array([-0.32, 0.02, -0.77])
#: the fixed point, to the digits the issue quotes (sanity check only)
Q_APPROX = np.array([-0.32151403, 0.01986953, -0.77409563])
#: the edubot preset's starting values (docs/model.md); the baseline uses these, not the preset
PARAMS = {"M": 3.3, "J": 3.3 * 0.08**2 / 3, "w": 0.08, "l0": 0.10, "g": 9.81, "k1": 1000.0,
          "k2": 2000.0, "B1": 8.0, "B2": 8.0, "gamma": 1.5}

BASE_RTOL, BASE_ATOL = 1e-11, 1e-13  # baseline integration tolerances
BASE_XTOL = 1e-12  # scipy.optimize.root(method="hybr", tol=...)
REF_RTOL, REF_ATOL, REF_XTOL = 1e-13, 1e-15, 1e-13  # high-precision reference
FD_STEP = 1e-5  # central-difference step of the baseline multipliers (absolute, in q)
REF_FD_STEP = 2e-4  # reference multipliers: Richardson extrapolation of central differences
ERR_MAX = 1e-9  # required accuracy of the fixed point
T_MAX = 5.0

TARGET_SPEEDUP = 30.0  # warm: baseline / ours
TARGET_WARM_S = 0.020  # warm: discover + guess + solve


# =========================================================== baseline: plain scipy
# PlainReturnMap (benchmarks/plain_edubot.py): math, numpy and scipy only.


def baseline_fixed_point(v, q_seed, rtol=BASE_RTOL, atol=BASE_ATOL, xtol=BASE_XTOL):
    """``root(P(q) - q, hybr)`` from ``q_seed``; returns (q*, map evaluations, root result)."""
    P = PlainReturnMap(v, rtol, atol)
    res = root(lambda q: P(q) - q, np.asarray(q_seed, float), method="hybr", tol=xtol)
    return res.x, P.nfev, res


def fd_jacobian(P, q, step):
    """Central finite-difference Jacobian of the map ``P`` at ``q`` (absolute step)."""
    q = np.asarray(q, float)
    cols = []
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = step
        cols.append((P(q + dq) - P(q - dq)) / (2 * step))
    return np.column_stack(cols)


def baseline_multipliers(v, q, rtol=BASE_RTOL, atol=BASE_ATOL, step=FD_STEP):
    """Eigenvalues of a central finite-difference Jacobian of the mirrored return map at ``q``."""
    J = fd_jacobian(PlainReturnMap(v, rtol, atol), q, step)
    return sort_multipliers(np.linalg.eigvals(J))


def reference_multipliers(v, q, step=REF_FD_STEP):
    """Multipliers from Richardson-extrapolated central differences (steps ``h``, ``h/2``).

    The map is integrated at the reference tolerances. Returns the multipliers and
    their distance from the same extrapolation with steps ``2h``, ``h`` (an error bound).
    """
    P = PlainReturnMap(v, REF_RTOL, REF_ATOL)
    J4, J2, J1 = (fd_jacobian(P, q, step * f) for f in (2.0, 1.0, 0.5))
    m = sort_multipliers(np.linalg.eigvals((4 * J1 - J2) / 3))
    m_coarse = sort_multipliers(np.linalg.eigvals((4 * J2 - J4) / 3))
    return m, float(np.max(np.abs(m - m_coarse)))


def sort_multipliers(ev):
    ev = np.asarray(ev, complex)
    return ev[np.lexsort((-ev.imag, -np.abs(ev)))]


# ================================================================ timing helpers
@dataclass(frozen=True)
class Timing:
    """Best wall and best CPU time (s) of repeated calls, taken independently."""

    wall: float
    cpu: float

    def __truediv__(self, other: Timing) -> float:  # speed ratios use wall times
        return self.wall / other.wall


def clock():
    return time.perf_counter(), time.process_time()


def since(c0) -> Timing:
    w, c = clock()
    return Timing(w - c0[0], c - c0[1])


def best_of(fn, repeats, warmup=1):
    """Best times of ``fn()`` over ``repeats`` calls after ``warmup`` calls; and the last result.

    CPU time (``process_time``, all threads of this process) is shown next to wall time: on a
    loaded machine the wall time includes waiting for a core.
    """
    out = None
    for _ in range(warmup):
        out = fn()
    wall = cpu = math.inf
    for _ in range(repeats):
        c0 = clock()
        out = fn()
        t = since(c0)
        wall, cpu = min(wall, t.wall), min(cpu, t.cpu)
    return Timing(wall, cpu), out


def transcription(args):
    if args.steps_per_node is None:
        return None  # the library default
    return TranscriptionOptions(steps_per_node=args.steps_per_node)


def ours_setup():
    system = edubot_model("damped")
    p = system.param_vector(EDUBOT.resolve())
    return system, p


def cold_run(args, kernel="auto"):
    """Model + discover + GaitSolver + guess + solve; returns (solution, {stage: Timing})."""
    c0 = clock()
    system, p = ours_setup()
    g = discover(system, p, Q_SEED)
    c1 = clock()
    solver = GaitSolver(system, g.sequence, transcription(args),
                        options=SolveOptions(kernel=kernel))
    c2 = clock()
    sol = solver.solve(p, solver.bvp.guess_from_simulation(g.simulation, p))
    return sol, {"discover": Timing(c1[0] - c0[0], c1[1] - c0[1]),
                 "build": Timing(c2[0] - c1[0], c2[1] - c1[1]), "solve": since(c2),
                 "total": since(c0)}


def cold_child(args) -> int:
    """Fresh-process cold run (``--cold-child``): print its times as JSON."""
    sol, times = cold_run(args, args.kernel)
    c0 = clock()
    sol.floquet()
    times["floquet_first"] = since(c0)
    out = {k: [t.wall, t.cpu] for k, t in times.items()}
    out["imports"] = [_T_IMPORTED - _T_START, math.nan]
    out["success"] = bool(sol.success)
    out["kernel"] = sol.solver.solver.kernel
    out["q0"] = [float(x) for x in sol.q0]
    print(json.dumps(out))
    return 0


def fresh_process_cold(args, runs, kernel="auto"):
    """Best (by total wall time) of ``runs`` cold runs, each in a new Python process."""
    cmd = [sys.executable, os.path.abspath(__file__), "--cold-child", "--kernel", kernel]
    if args.steps_per_node is not None:
        cmd += ["--steps-per-node", str(args.steps_per_node)]
    results = []
    for _ in range(runs):
        out = subprocess.run(cmd, capture_output=True, text=True, check=True)
        results.append(json.loads(out.stdout.strip().splitlines()[-1]))
    best = min(results, key=lambda r: r["total"][0])
    if not best["success"]:
        raise SystemExit(f"fresh-process cold run failed: {best}")
    out = {k: Timing(*best[k]) for k in ("total", "build", "imports", "floquet_first")}
    out["kernel"] = best["kernel"]
    return out


def profile_warm(system, p, solver, n=20):
    """cProfile of the warm path and IPOPT's own timing statistics."""
    import cProfile
    import pstats

    def warm():
        g = discover(system, p, Q_SEED)
        return solver.solve(p, solver.bvp.guess_from_simulation(g.simulation, p))

    warm()
    pr = cProfile.Profile()
    pr.enable()
    for _ in range(n):
        warm()
    pr.disable()
    print(f"\ncProfile of {n} warm runs (discover + guess + solve), by cumulative time:")
    pstats.Stats(pr, stream=sys.stdout).sort_stats("cumtime").print_stats(30)
    nlp = getattr(solver, "solver", None)  # internal: the CasADi nlpsol, if still there
    if nlp is not None and hasattr(nlp, "stats"):
        st = nlp.stats()
        print("IPOPT statistics of the last solve (wall times in ms):")
        for key in sorted(st):
            if key.startswith("t_wall_") and st[key]:
                calls = st.get("n_call_" + key[len("t_wall_"):], "")
                print(f"  {key:24s} {1e3 * st[key]:9.3f}   calls {calls}")
        print(f"  iterations {st.get('iter_count')}, status {st.get('return_status')}")


# ========================================================================== main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=20, help="timed repeats of ours (best kept)")
    ap.add_argument("--base-repeats", type=int, default=10, help="timed repeats of the baseline")
    ap.add_argument("--cold-repeats", type=int, default=3, help="cold runs (best kept)")
    ap.add_argument("--no-subprocess", action="store_true", help="skip the fresh-process cold run")
    ap.add_argument("--steps-per-node", type=int, default=None,
                    help="override TranscriptionOptions.steps_per_node (default: library default)")
    ap.add_argument("--profile", action="store_true", help="also profile the warm path")
    ap.add_argument("--kernel", default="auto", choices=kernels.KERNEL_MODES,
                    help=argparse.SUPPRESS)  # of a --cold-child
    ap.add_argument("--cold-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.cold_child:
        return cold_child(args)

    system, p = ours_setup()
    v = EDUBOT.resolve()
    if set(v) != set(PARAMS) or any(not math.isclose(v[n], PARAMS[n]) for n in PARAMS):
        raise SystemExit(f"the edubot preset {v} differs from the baseline's parameters {PARAMS}")

    # ------------------------------------------------------------- reference
    q_ref, _, _ = baseline_fixed_point(PARAMS, Q_APPROX, REF_RTOL, REF_ATOL, REF_XTOL)
    q_ref12, _, _ = baseline_fixed_point(PARAMS, Q_APPROX, 1e-12, 1e-14, REF_XTOL)
    ref_unc = float(np.max(np.abs(q_ref - q_ref12)))  # conservative: rtol 1e-12 vs 1e-13
    rmap = ReturnMap(system, p, options=SimOptions(rtol=REF_RTOL, atol=REF_ATOL, t_max=T_MAX))
    ref_check = float(np.max(np.abs(rmap(q_ref) - q_ref)))  # edubot_opt's simulator
    mult_ref, mult_ref_unc = reference_multipliers(PARAMS, q_ref)

    # ------------------------------------------------------------------ ours
    g = discover(system, p, Q_SEED)
    # the compiled kernel of this NLP: built now (waiting) unless in the kernel cache
    c0 = clock()
    solver = GaitSolver(system, g.sequence, transcription(args),
                        options=SolveOptions(kernel="compiled"))
    t_kernel = since(c0)
    solver_vm = GaitSolver(system, g.sequence, transcription(args),
                           options=SolveOptions(kernel="vm"))
    guess = solver.bvp.guess_from_simulation(g.simulation, p)
    sol = solver.solve(p, guess)
    sol_vm = solver_vm.solve(p, guess)
    c0 = clock()
    fl = sol.floquet()
    t_floq_first = since(c0)  # includes building the sensitivity functions

    def warm_timings(slv):
        """Warm discover + guess + solve, and solve alone (with its IPOPT part)."""
        def warm():
            gg = discover(system, p, Q_SEED)
            return slv.solve(p, slv.bvp.guess_from_simulation(gg.simulation, p))

        ipopt_times = []

        def solve_alone():
            s = slv.solve(p, guess)
            ipopt_times.append(getattr(s, "solve_time", math.nan))
            return s

        t_w, s_w = best_of(warm, args.repeats)
        t_s, s_s = best_of(solve_alone, args.repeats)
        return t_w, s_w, t_s, s_s, min(ipopt_times)

    t_warm, sol_w, t_solve, sol_s, t_ipopt = warm_timings(solver)
    t_warm_vm, sol_w_vm, t_solve_vm, sol_s_vm, t_ipopt_vm = warm_timings(solver_vm)
    t_disc, _ = best_of(lambda: discover(system, p, Q_SEED), args.repeats)
    t_guess, _ = best_of(lambda: solver.bvp.guess_from_simulation(g.simulation, p), args.repeats)

    floq = []
    for _ in range(args.repeats + 1):  # fresh solutions: floquet() is cached per solution
        s = solver.solve(p, guess)
        c0 = clock()
        s.floquet()
        floq.append(since(c0))
    t_floq = Timing(min(t.wall for t in floq[1:]), min(t.cpu for t in floq[1:]))

    def cold_best(kernel):
        runs = [cold_run(args, kernel) for _ in range(args.cold_repeats)]
        best = min(runs, key=lambda c: c[1]["total"].wall)
        return best[1], best[0].solver.solver.kernel

    cold_c, cold_c_kernel = cold_best("auto")  # the kernel is cached by now
    cold_v, _ = cold_best("vm")
    t_cold = cold_c["total"]
    fresh = fresh_vm = None
    if not args.no_subprocess:
        fresh = fresh_process_cold(args, args.cold_repeats, "auto")
        fresh_vm = fresh_process_cold(args, args.cold_repeats, "vm")

    # -------------------------------------------------------------- baseline
    x_base, nfev_base, r_base = baseline_fixed_point(PARAMS, Q_SEED)
    t_base, _ = best_of(lambda: baseline_fixed_point(PARAMS, Q_SEED), args.base_repeats)
    P_names = PlainReturnMap(PARAMS, BASE_RTOL, BASE_ATOL)
    P_names(x_base)
    t_base_mult, mult_base = best_of(lambda: baseline_multipliers(PARAMS, x_base),
                                     args.base_repeats)

    # -------------------------------------------------------------- accuracy
    dw_kernel = float(np.max(np.abs(sol.w - sol_vm.w)))
    build_note = "kernel loaded from the cache" if t_kernel.wall < 1.0 else "kernel built now"
    err_ours = float(np.max(np.abs(sol.q0 - q_ref)))
    err_warm = float(np.max(np.abs(sol_w.q0 - q_ref)))
    err_base = float(np.max(np.abs(x_base - q_ref)))
    mult_ours = sort_multipliers(fl.multipliers)
    dm_ours = float(np.max(np.abs(mult_ours - mult_ref)))
    dm_base = float(np.max(np.abs(mult_base - mult_ref)))
    dm_ob = float(np.max(np.abs(mult_ours - mult_base)))

    # ----------------------------------------------------------------- print
    ms = 1e3
    print("Damped dominant EduBot gait (edubot preset): time to the fixed point")
    load = os.getloadavg()
    print(f"  seed (hd, th, thd) = {Q_SEED.tolist()}; best of {args.repeats} (ours) / "
          f"{args.base_repeats} (baseline) after a warm-up, cold best of {args.cold_repeats}")
    print(f"  machine: {os.cpu_count()} CPUs, load average {load[0]:.2f} / {load[1]:.2f} "
          f"(1 / 5 min): above ~1 per CPU, wall times include waiting for a core")
    print(f"  sequence (edubot_opt): {' '.join(sol.sequence)}")
    print(f"  sequence (baseline)  : {' '.join(P_names.names)}")
    print(f"  reference: baseline map at rtol {REF_RTOL:g}, atol {REF_ATOL:g}, xtol {REF_XTOL:g}:"
          f" {np.array2string(q_ref, precision=13)}")
    print(f"    uncertainty <= {ref_unc:.1e} (distance from the rtol 1e-12 run); "
          f"|P(q_ref) - q_ref| with edubot_opt's simulator at rtol 1e-13: {ref_check:.1e}")
    print()
    W = 46

    def head(title):
        print(f"{title:{W + 2}s} {'wall ms':>10s} {'cpu ms':>10s}")

    def trow(name, t: Timing):
        print(f"  {name:{W}s} {ms * t.wall:10.3f} {ms * t.cpu:10.3f}")

    def row(name, val, fmt, note=""):
        print(f"  {name:{W}s} {val:{fmt}} {note}")

    head("edubot_opt (BVP + IPOPT)")
    print(f"  {'fixed point (hd, th, thd)':{W}s} {np.array2string(sol.q0, precision=13)}")
    row("IPOPT iterations", sol.iterations, "10d", f"({sol.message})")
    row("residual (max constraint violation)", sol.residual, "10.2e")
    row("error_estimate (vs adaptive sim at 1e-13)", sol.error_estimate, "10.2e")
    row("error vs reference (max norm)", err_ours, "10.2e")
    row("compiled vs VM solution, max |w_c - w_vm|", dw_kernel, "10.2e",
        "(rounding; both residuals <= tol)")
    trow(f"compiled kernel: GaitSolver({build_note})", t_kernel)
    for label, tw, ts, ti in (("compiled kernel", t_warm, t_solve, t_ipopt),
                              ("CasADi VM", t_warm_vm, t_solve_vm, t_ipopt_vm)):
        print(f"  {label}:")
        trow("warm: discover + guess + solve", tw)
        trow("  solve (IPOPT + verification)", ts)
        row("    of which IPOPT (GaitSolution.solve_time)", ms * ti, "10.3f")
        row("    of which verification and the rest", ms * (ts.wall - ti), "10.3f")
    trow("  discover (one simulated return)", t_disc)
    trow("  guess_from_simulation", t_guess)
    for label, cb, fr in ((f"kernel {cold_c_kernel} (cached)", cold_c, fresh),
                          ("CasADi VM", cold_v, fresh_vm)):
        print(f"  cold, {label}:")
        trow("cold, in process (GaitSolver built each run)", cb["total"])
        trow("  building the GaitSolver", cb["build"])
        if fr is not None:
            trow(f"cold, fresh process (after imports; {fr['kernel']})", fr["total"])
            row("  imports (numpy, scipy, casadi, edubot_opt)", ms * fr["imports"].wall,
                "10.3f")
            trow("  building the GaitSolver", fr["build"])
            trow("  first floquet() in that process", fr["floquet_first"])
    trow("multipliers: floquet(), warm", t_floq)
    trow("multipliers: first floquet() on a new solver", t_floq_first)
    print()
    head("baseline (hand-written RHS, solve_ivp DOP853, root hybr)")
    print(f"  {'fixed point (hd, th, thd)':{W}s} {np.array2string(x_base, precision=13)}")
    row("return-map evaluations", nfev_base, "10d", f"({r_base.message})")
    row("max |P(q) - q|", float(np.max(np.abs(r_base.fun))), "10.2e")
    row("error vs reference (max norm)", err_base, "10.2e")
    trow(f"fixed point (rtol {BASE_RTOL:g}, atol {BASE_ATOL:g}, xtol {BASE_XTOL:g})", t_base)
    trow(f"  per return-map evaluation (of {nfev_base})",
         Timing(t_base.wall / nfev_base, t_base.cpu / nfev_base))
    trow("multipliers: central FD Jacobian (6 maps)", t_base_mult)
    print()
    print("multipliers (half-stride), sorted by modulus")
    for name, m in (("edubot_opt", mult_ours), ("baseline FD", mult_base),
                    ("reference (Richardson FD)", mult_ref)):
        print(f"  {name:26s} " + "  ".join(f"{z.real:+.9f}{z.imag:+.9f}j" for z in m))
    print(f"  max |ours - reference| {dm_ours:.1e}, |baseline - reference| {dm_base:.1e}, "
          f"|ours - baseline| {dm_ob:.1e}; reference uncertainty ~{mult_ref_unc:.0e}")
    print(f"  (baseline: central differences, step {FD_STEP:g}; reference: map at rtol "
          f"{REF_RTOL:g}, Richardson on steps {2 * REF_FD_STEP:g}, {REF_FD_STEP:g}, "
          f"{REF_FD_STEP / 2:g})")
    print()
    ratios = [("warm (discover + guess + solve), compiled", t_base, t_warm),
              ("warm (discover + guess + solve), VM", t_base, t_warm_vm),
              ("warm, solve alone, compiled", t_base, t_solve),
              ("warm, solve alone, VM", t_base, t_solve_vm),
              ("cold, in process (kernel cached)", t_base, t_cold)]
    if fresh is not None:
        ratios.append(("cold, fresh process (imports excluded)", t_base, fresh["total"]))
    ratios.append(("multipliers (baseline FD / floquet())", t_base_mult, t_floq))
    print(f"{'ratios baseline / ours (> 1: ours faster)':{W + 2}s} {'wall':>10s} {'cpu':>10s}")
    for name, a, b in ratios:
        print(f"  {name:{W}s} {a.wall / b.wall:9.2f}x {a.cpu / b.cpu:9.2f}x")
    print()

    ratio_warm = t_base / t_warm
    ratio_warm_vm = t_base / t_warm_vm
    acc_ok = err_ours <= err_base + ref_unc  # differences below the reference's uncertainty
    checks = [
        (f"error <= {ERR_MAX:g} (ours {err_ours:.1e}, warm run {err_warm:.1e}, "
         f"baseline {err_base:.1e})", max(err_ours, err_warm) <= ERR_MAX and err_base <= ERR_MAX),
        (f"ours converged and admissible (success = {sol.success})",
         bool(sol.success and sol_w.success and sol_s.success and sol_vm.success
              and sol_w_vm.success and sol_s_vm.success)),
        (f"warm >= {TARGET_SPEEDUP:g}x faster than the baseline (wall {ratio_warm:.1f}x, "
         f"cpu {t_base.cpu / t_warm.cpu:.1f}x)", ratio_warm >= TARGET_SPEEDUP),
        (f"  at equal or better accuracy (ours {err_ours:.1e} vs baseline {err_base:.1e}, "
         f"+-{ref_unc:.0e})", acc_ok),
        (f"warm <= {ms * TARGET_WARM_S:g} ms (wall {ms * t_warm.wall:.1f} ms, "
         f"cpu {ms * t_warm.cpu:.1f} ms)", t_warm.wall <= TARGET_WARM_S),
        (f"multipliers <= one solve (wall {ms * t_floq.wall:.1f} ms vs "
         f"{ms * t_solve.wall:.1f} ms)", t_floq.wall <= t_solve.wall),
    ]
    print("targets (judged on wall time)")
    for text, ok in checks:
        print(f"  [{'MET' if ok else 'NOT MET':7s}] {text}")

    print()
    print("issue 14, table row: damped dominant gait, warm, verified (this benchmark)")
    print(f"  {'':18s} {'ours ms':>9s} {'baseline ms':>12s} {'ratio':>8s}  target")
    for label, tw, r in (("compiled kernel", t_warm, ratio_warm),
                         ("CasADi VM", t_warm_vm, ratio_warm_vm)):
        verdict = "met" if r >= TARGET_SPEEDUP and acc_ok else "not met"
        print(f"  {label:18s} {ms * tw.wall:9.1f} {ms * t_base.wall:12.1f} {r:7.1f}x  "
              f">= {TARGET_SPEEDUP:g}x: {verdict}")
    if fresh is not None:
        print(f"  cold, fresh process (after imports): kernel cached {ms * fresh['total'].wall:.0f}"
              f" ms, VM {ms * fresh_vm['total'].wall:.0f} ms")

    if args.profile:
        profile_warm(system, p, solver)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
