"""Dataflow sweeps: a point is solved as soon as its seeds are final, with the same results.

* the rimless-wheel map is bit-identical serially, on a pool of 2 workers, on a
  pool of 3 workers with one task per batch and worker, and on Dask; its fronts and seeds
  are those of the front-by-front order, checked on the map itself: every point
  seeded by a neighbour is one front after the earliest of its converged
  neighbours, and its seed is a converged neighbour of the front before;
* a point whose seeding neighbour failed (its solver raises, in every process) is
  still solved, from its other seed, the same way on every backend and worker
  count, and the failed point is ``failed``, not ``no_gait``;
* the progress bar's total (``new + reachable``) drops the points no region
  reaches as soon as the border is known, and ends at the points really solved.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os

import numpy as np
import pytest
from test_sweep import assert_same, passes_vertical, rw_grid, rw_problem

from edubot_opt.study import sweep as sweep_mod
from edubot_opt.study.sweep import SEED_SCRATCH, Status, SweepOptions, parse_grid, run_sweep


@pytest.fixture(scope="module")
def rw_serial():
    return run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"))


def neighbours(shape, i):
    idx = np.unravel_index(i, shape)
    for ax in range(len(shape)):
        for d in (-1, 1):
            k = list(idx)
            k[ax] += d
            if 0 <= k[ax] < shape[ax]:
                yield int(np.ravel_multi_index(k, shape))


def assert_front_order(ds, n_seeds: int = 2):
    """The fronts and seeds of ``ds`` are those of a breadth-first walk over converged points."""
    shape = ds.status.shape
    st, wave = ds.status.values.ravel(), ds.wave.values.ravel()
    seed = ds.seed_from.values.ravel()
    conv = st == Status.CONVERGED
    for i in range(st.size):
        if wave[i] <= 0 or seed[i] == SEED_SCRATCH:
            continue  # a start point, or never tried
        earlier = [wave[j] for j in neighbours(shape, i) if conv[j] and wave[j] < wave[i]]
        # one front after the earliest converged neighbour, none of them two fronts before
        assert earlier and min(earlier) == wave[i] - 1, i
        if seed[i] >= 0:
            firsts = sorted(j for j in neighbours(shape, i) if conv[j] and wave[j] == wave[i] - 1)
            assert seed[i] in firsts[:n_seeds], i


def _pool_with(monkeypatch, initializer=None, initargs=()):
    """Workers of the pool backend started with ``initializer`` (spawned: they import this)."""
    def new(self):
        return cf.ProcessPoolExecutor(max_workers=1,
                                      mp_context=multiprocessing.get_context("spawn"),
                                      initializer=initializer, initargs=initargs)

    monkeypatch.setattr(sweep_mod._PoolBackend, "_new", new)


def test_dataflow_map_is_the_same_on_every_backend_and_worker_count(rw_serial):
    ref = rw_serial.dataset
    assert rw_serial.complete
    assert_front_order(ref)
    assert int(ref.wave.values.max()) >= 4  # fronts overlap: a real dataflow, not one front
    for opt in (SweepOptions(backend="processes", workers=2),
                SweepOptions(backend="processes", workers=3, chunks_per_worker=1)):
        res = run_sweep(rw_problem(), rw_grid(), options=opt)
        assert res.complete and res.workers == opt.workers
        # bit for bit: the same solves from the same seeds in another process on this
        # machine (the same operations, not another code path)
        assert_same(res.dataset, ref)


def test_dataflow_map_is_the_same_on_dask(rw_serial):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        res = run_sweep(rw_problem(), rw_grid(),
                        options=SweepOptions(scheduler=cluster.scheduler_address))
    assert res.backend == "dask" and res.complete
    assert_same(res.dataset, rw_serial.dataset)  # bit for bit, as on the pool


# ================================================================== a failed seed
FAIL_AT: dict = {}


def _raise_at(ia: int, ig: int, alpha: float, gamma: float) -> None:
    """Make the BVP solver raise at ``(alpha, gamma)`` in this process."""
    from edubot_opt.orbit.solve import GaitSolver

    real = GaitSolver.solve

    def solve(self, params, guess, **kw):
        if abs(params[ia] - alpha) < 1e-12 and abs(params[ig] - gamma) < 1e-12:
            raise RuntimeError("linear solver crashed (injected)")
        return real(self, params, guess, **kw)

    GaitSolver.solve = solve


def _raising_worker(parent: int, *where) -> None:
    sweep_mod._die_with_parent(parent)
    _raise_at(*where)


def test_a_point_whose_seed_failed_is_solved_from_its_other_seed(rw_serial, monkeypatch):
    from edubot_opt.orbit.solve import GaitSolver

    ds = rw_serial.dataset
    shape = ds.status.shape
    st, wave = ds.status.values.ravel(), ds.wave.values.ravel()
    seed = ds.seed_from.values.ravel()
    conv = st == Status.CONVERGED
    # a converged point j that seeds a point i which has another converged neighbour in
    # j's front (its other seed)
    pairs = [(j, i) for i in range(st.size) for j in [int(seed[i])]
             if j >= 0 and wave[j] > 0 and conv[i]
             and any(m != j and conv[m] and wave[m] == wave[j] for m in neighbours(shape, i))]
    assert pairs
    j, i = pairs[0]
    names = rw_problem().system.parameter_names
    ia, ig = names.index("alpha"), names.index("gamma")
    ja, jg = np.unravel_index(j, shape)
    where = (ia, ig, float(ds.alpha.values[ja]), float(ds.gamma.values[jg]))

    real = GaitSolver.solve
    _raise_at(*where)
    try:
        serial = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"))
    finally:
        GaitSolver.solve = real
    _pool_with(monkeypatch, _raising_worker, (os.getpid(), *where))
    pools = [run_sweep(rw_problem(), rw_grid(), options=opt) for opt in (
        SweepOptions(backend="processes", workers=2),
        SweepOptions(backend="processes", workers=3, chunks_per_worker=1))]

    out = serial.dataset
    st2, seed2 = out.status.values.ravel(), out.seed_from.values.ravel()
    assert Status(int(st2[j])) is Status.FAILED
    assert "linear solver crashed (injected)" in str(out.message.values.ravel()[j])
    # the point j seeded is still solved, from its other seed, to the same gait: the
    # same fixed point as from j (one Newton solve to IPOPT's tolerance from either
    # seed: 1e-9 is three orders above it and far below the grid's variation)
    assert Status(int(st2[i])) is Status.CONVERGED
    assert seed2[i] != j and conv[seed2[i]]
    np.testing.assert_allclose(out.z0.values.reshape(st.size, -1)[i],
                               ds.z0.values.reshape(st.size, -1)[i], rtol=0, atol=1e-9)
    assert_front_order(out)
    # nothing else changed status but the failed point and those only it could reach
    other = np.arange(st.size) != j
    assert np.all((st2[other] == st[other]) | (st2[other] == Status.NOT_REACHED))
    assert not np.any(st2 == Status.NO_GAIT) or np.all(st2[st2 == Status.NO_GAIT]
                                                       == st[st2 == Status.NO_GAIT])
    for res in pools:
        assert_same(res.dataset, out)


def test_progress_counts_only_what_can_still_be_solved():
    # along alpha the wheel stops passing the vertical (closed form: alpha >= 0.425 at
    # gamma = 0.08): past the first point without a gait nothing is reached (no restarts)
    grid = [parse_grid("gamma=0.08,0.09"), parse_grid("alpha=0.2:0.5:13")]
    seen = []
    res = run_sweep(rw_problem(), grid, options=SweepOptions(backend="serial",
                                                             restart_stride=0),
                    progress=seen.append)
    st = res.dataset.status.values
    alpha = res.dataset.alpha.values
    border = [int(np.argmax(st[k] == Status.NO_GAIT)) for k in range(2)]
    assert passes_vertical(alpha[border[0] - 1], 0.08) > 0 > passes_vertical(
        alpha[border[0]], 0.08)
    for k in range(2):
        assert np.all(st[k, border[k] + 1:] == Status.NOT_REACHED)
    solved = res.computed
    assert solved == int(np.sum(st != Status.NOT_REACHED)) < st.size
    totals = [pr.new + pr.reachable for pr in seen]
    # the bar's total: never below what is solved in the end, never growing (no region
    # is found later without restarts), and once the borders are known exactly that,
    # while the points without a result (pending) still count the unreached ones
    assert min(totals) >= solved and totals == sorted(totals, reverse=True)
    assert totals[-1] == solved and seen[-1].reachable == 0
    assert seen[-1].new + seen[-1].pending > solved
    assert all(pr.reachable <= pr.pending for pr in seen)
