"""Benchmark: the 30 x 30 touchdown vector fields (Figs. 4 and 5), batched against a scipy loop.

Run with ``python benchmarks/bench_vectorfield.py [--repeats N] [--n 30] [--accuracy 300]
[--grid-reference]``.

Each field is 900 mirrored half-stride return maps on a ``(thd, th)`` mesh:

* damped model on the ``hd`` slice through the dominant fixed point
  (``hd* = -0.32151403`` for the edubot preset; ``--slice -0.59`` for the
  paper's Fig. 5 slice);
* conservative model on the energy level ``E0 = M g l0 + M 0.59^2 / 2``.

The baseline is what a user would write without the toolkit, in the spirit of
the paper's Appendix C (MATLAB ``ode45``, tolerance 1e-8): a hand-written
``math``/NumPy right-hand side per regime, one ``scipy.integrate.solve_ivp`` call
(DOP853, ``rtol = 1e-8``, ``atol = 1e-10``) per regime with terminal, directed
events (touchdown, maximum compression, liftoff, roll-over, body on the ground),
in a plain Python loop over the 900 grid points (`benchmarks/plain_edubot.py`).

Ours: :class:`edubot_opt.sim.batch.BatchReturnMap` (fixed-step DOP853, h = 4 ms,
Newton event location, one ``Function.map(900, 'thread', 2)`` call), evaluated
by CasADi's virtual machine and as compiled C (``compile=True``: generated C
code, ``cc -O2``, cached under ``$EDUBOT_OPT_CACHE`` or ``~/.cache/edubot_opt``;
the one-off compile time is printed separately). Same run, same grid; the
script prints the times (best of N after a warm-up; the baseline is timed once
per field, it takes seconds), the ratios, the agreement of the images and
whether the targets (field <= 2 s, >= 10x the baseline) are met.

``--accuracy N`` adds the study that chose the step: the batch map at h = 2..8 ms
against the adaptive ``ReturnMap`` (rtol 1e-12) on N random states near each
fixed point. ``--grid-reference`` checks every grid point of both fields, batch
and baseline, against the adaptive map with ``max_step = 1 ms`` (so that short
phases are not stepped over); it takes minutes.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from edubot_opt_problems.edubot import EDUBOT, default_energy, edubot_model, hd_at_energy
from plain_edubot import PlainReturnMap

from edubot_opt.sim.batch import BatchReturnMap
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions
from edubot_opt.study.vectorfield import vector_field

RTOL, ATOL, T_MAX = 1e-8, 1e-10, 1.0
#: mirrored half-stride fixed point (hd, th, thd) of the damped edubot preset
Q_STAR = np.array([-0.32151403, 0.01986953, -0.77409563])
#: the conservative gait at E0 (tests/test_bvp.py)
Q_STAR_CONSERVATIVE = np.array([-0.42350133, 0.10516732, -1.36589942])
TH_RANGE, THD_RANGE = (-0.2, 0.2), (-3.0, 3.0)


# ------------------------------------------------------------------- timing
def best_time(fn, repeats):
    """Best wall time of ``repeats`` calls after a warm-up, and the CPU time of that call."""
    fn()  # warm-up
    best, cpu = math.inf, math.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall = time.perf_counter() - t0
        if wall < best:
            best, cpu = wall, time.process_time() - c0
    return best, cpu


def grid(system, v, n, hd_slice=None, energy=None):
    th = np.linspace(*TH_RANGE, n)
    thd = np.linspace(*THD_RANGE, n)
    THD, TH = np.meshgrid(thd, th)
    if energy is not None:
        HD = np.array([hd_at_energy(system, v, a, b, energy)
                       for a, b in zip(TH.ravel(), THD.ravel(), strict=True)])
    else:
        HD = np.full(TH.size, hd_slice)
    return np.column_stack([HD, TH.ravel(), THD.ravel()])


def reference(system, v, Q, max_step=math.inf):
    """Adaptive return map (edubot_opt.sim.returnmap, DOP853 rtol 1e-12) of each row of ``Q``."""
    rm = ReturnMap(system, v, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=T_MAX,
                                                 max_step=max_step))
    out = [rm.evaluate(q) for q in Q]
    return np.array([e.q for e in out]), np.array([e.success for e in out])


def compare(Qa, oka, Qb, okb):
    both = oka & okb
    diff = np.max(np.abs(Qa[both] - Qb[both]), axis=1) if both.any() else np.zeros(0)
    return int(np.sum(oka != okb)), (float(diff.max()) if len(diff) else math.nan), diff


def run_field(label, variant, v, n, repeats, hd_slice=None, energy=None, grid_reference=False):
    system = edubot_model(variant)
    Q = grid(system, v, n, hd_slice, energy)
    print(f"== {label}: {len(Q)} maps on a {n} x {n} (thd, th) mesh, "
          f"th in {TH_RANGE} rad, thd in {THD_RANGE} rad/s")

    t0, c0 = time.perf_counter(), time.process_time()
    plain = PlainReturnMap(v, RTOL, ATOL, T_MAX, damped=variant == "damped")
    base = [plain.evaluate(q).q for q in Q]
    t_base, c_base = time.perf_counter() - t0, time.process_time() - c0
    ok_b = np.array([b is not None for b in base])
    Qb = np.array([b if b is not None else np.full(3, np.nan) for b in base])

    rows = []
    for name, compile_ in (("batch, CasADi VM", False), ("batch, compiled C", True)):
        t0 = time.perf_counter()
        bm = BatchReturnMap(system, v, compile=compile_)
        t_build = time.perf_counter() - t0
        t_eval, c_eval = best_time(lambda bm=bm: bm.evaluate(Q), repeats)
        r = bm.evaluate(Q)
        rows.append((name, bm, t_build, t_eval, c_eval, r))

    # end to end through vector_field (mesh, hd from the energy, map), compiled map
    bm_c = rows[1][1]
    kw = {"slice_value": hd_slice} if energy is None else \
        {"energy": energy, "from_energy": hd_at_energy}
    t_vf, _ = best_time(lambda: vector_field(system, v, y_range=TH_RANGE, x_range=THD_RANGE,
                                             n=n, batch=bm_c, **kw), repeats)

    print(f"  baseline (plain scipy loop, DOP853 rtol {RTOL:g} atol {ATOL:g}): "
          f"{t_base:8.3f} s wall, {c_base:7.3f} s CPU ({1e3 * t_base / len(Q):.2f} ms/map, "
          f"{int(ok_b.sum())} returned)")
    for name, bm, t_build, t_eval, c_eval, r in rows:
        extra = ""
        if bm.library is not None:
            extra = (f", compile {bm.compile_time:.1f} s" if bm.compile_time > 0
                     else ", library from the cache")
        mism, diff, d = compare(r.q, r.ok, Qb, ok_b)
        print(f"  {name:18s}: {t_eval:8.3f} s wall, {c_eval:7.3f} s CPU (best of {repeats}; "
              f"build {t_build:.2f} s{extra})")
        print(f"  {'':18s}  ratio baseline/ours {t_base / t_eval:.1f}x wall, "
              f"{c_base / c_eval:.1f}x CPU; {int(r.ok.sum())} returned; vs baseline: "
              f"{mism} ok-mask mismatches, {int(np.sum(d > 1e-6))} images differ by > 1e-6, "
              f"median |diff| {np.median(d):.1e}")
    print(f"  vector_field() end to end (compiled map; mesh + hd + map): {t_vf:.3f} s")
    if grid_reference:
        t0 = time.perf_counter()
        R, okr = reference(system, v, Q, max_step=1e-3)
        t_ref = time.perf_counter() - t0
        r = rows[0][5]
        m1, d1, _ = compare(r.q, r.ok, R, okr)
        m2, d2, dd = compare(Qb, ok_b, R, okr)
        print(f"  reference (adaptive DOP853 rtol 1e-12, max_step 1 ms; {t_ref:.0f} s): batch "
              f"{m1} ok-mask mismatches, max |diff| {d1:.1e}; baseline {m2} mismatches, "
              f"{int(np.sum(dd > 1e-6))} images off by > 1e-6 (max {d2:.1e}): events in phases "
              "shorter than its steps are missed by solve_ivp's step-end sign test")
    for name, _, _, t_eval, *_ in rows:
        fast = t_eval <= 2.0
        ratio = t_base / t_eval >= 10.0
        print(f"  targets, {name}: field <= 2 s {'MET' if fast else 'NOT MET'} "
              f"({t_eval:.3f} s), >= 10x baseline {'MET' if ratio else 'NOT MET'} "
              f"({t_base / t_eval:.1f}x)")
    print()
    return rows


def accuracy_study(v, n_states):
    """Batch map against the adaptive map on random states near both fixed points, vs h."""
    print(f"== accuracy: {n_states} random states near each fixed point, against ReturnMap "
          "(adaptive DOP853, rtol 1e-12, atol 1e-14)")
    centers = {"damped": Q_STAR, "conservative": Q_STAR_CONSERVATIVE}
    rng = np.random.default_rng(1)
    for variant, c in centers.items():
        system = edubot_model(variant)
        Q = c + rng.uniform(-1, 1, size=(n_states, 3)) * [0.05, 0.03, 0.3]
        R, okr = reference(system, v, Q)
        for h in (2e-3, 3e-3, 4e-3, 5e-3, 6e-3, 8e-3):
            r = BatchReturnMap(system, v, h=h).evaluate(Q)
            mism, dmax, d = compare(r.q, r.ok, R, okr)
            print(f"  {variant:12s} h = {1e3 * h:3.0f} ms: max |batch - adaptive| {dmax:.1e}, "
                  f"median {np.median(d):.1e}, ok-mask mismatches {mism}")
    print()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed repeats (best is kept)")
    ap.add_argument("--n", type=int, default=30, help="mesh points per axis")
    ap.add_argument("--slice", type=float, default=float(Q_STAR[0]),
                    help="hd slice of the damped field (default hd* of the dominant gait)")
    ap.add_argument("--accuracy", type=int, default=0, metavar="N",
                    help="also run the accuracy study on N random states per fixed point")
    ap.add_argument("--grid-reference", action="store_true",
                    help="also check every grid point against the adaptive map (minutes)")
    args = ap.parse_args(argv)
    v = EDUBOT.resolve()
    print("Touchdown vector fields of the EduBot (edubot preset), mirrored half-stride maps\n")
    if args.accuracy:
        accuracy_study(v, args.accuracy)
    damped = run_field(f"damped, hd slice {args.slice:g} m/s", "damped", v, args.n,
                       args.repeats, hd_slice=args.slice, grid_reference=args.grid_reference)
    e0 = default_energy(v)
    run_field(f"conservative, energy E0 = {e0:.6g} J", "conservative", v, args.n, args.repeats,
              energy=e0, grid_reference=args.grid_reference)
    bm = damped[0][1]
    q_next = bm.evaluate(Q_STAR[None]).q[0]
    print(f"arrow at the 8-digit fixed point {Q_STAR.tolist()}: |S P(q) - q| = "
          f"{np.max(np.abs(q_next - Q_STAR)):.1e} (limited by the 8 printed digits; "
          "tests/test_vectorfield.py checks the BVP fixed point itself: 9e-12)")
    print("note: wall times on a shared machine; CPU times are less sensitive to other load")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
