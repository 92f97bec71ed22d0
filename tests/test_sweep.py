"""Parameter sweeps (:mod:`edubot_opt.study.sweep`) against closed forms and across backends.

* rimless wheel over (alpha, gamma): at every grid point the status agrees with
  the closed-form existence condition (the wheel passes the vertical), and the
  fixed point and multiplier of every converged point agree with the closed
  forms to 1e-9;
* a small EduBot sweep gives bit-identical results through the process pool and
  a Dask ``LocalCluster`` (two worker processes on loopback), and agrees with
  gaits solved from scratch at its points;
* a sweep stopped after some points (``max_points``, Ctrl-C) resumes without
  recomputing any stored point and ends with the uninterrupted sweep's numbers;
* a point where the solver raises is recorded with its reason and the sweep goes on.
"""

import math

import numpy as np
import pytest
from edubot_opt_problems.edubot import EDUBOT, edubot_gait, edubot_model
from edubot_opt_problems.rimless_wheel import (
    fixed_point_pre,
    rimless_multiplier,
    rimless_wheel_model,
)

from edubot_opt.core.errors import OptionError, ParameterError, PersistenceError
from edubot_opt.sim.simulate import SimOptions
from edubot_opt.study.sweep import (
    GaitSpec,
    GridAxis,
    Status,
    SweepMismatchError,
    SweepOptions,
    SweepProblem,
    SweepStatus,
    Tie,
    load_sweep,
    parse_grid,
    parse_tie,
    run_sweep,
)

RW_GRID = ("alpha=0.2:0.4:5", "gamma=0.02:0.2:5")
#: variables that depend on the clock, not on the numbers
TIMING = ("solve_time", "computed_at")


def rw_problem():
    # the seed is a rough pre-collision rate, not the closed form
    return SweepProblem(rimless_wheel_model(),
                        GaitSpec("rolling", q=(1.5,), sequence=("collision", "collision")),
                        preset="rimless-wheel")


def rw_grid():
    return [parse_grid(g) for g in RW_GRID]


def passes_vertical(alpha: float, gamma: float) -> float:
    """Closed-form margin: post-collision kinetic energy minus the climb to the vertical."""
    p = {"alpha": alpha, "gamma": gamma}
    w_post = fixed_point_pre(p) * math.cos(2 * alpha)
    return w_post**2 / 2 - 9.81 * (1 - math.cos(alpha - gamma))


def assert_same(a, b, skip=TIMING):
    assert set(a.data_vars) == set(b.data_vars)
    for k in a.data_vars:
        if k in skip:
            continue
        x, y = np.asarray(a[k].values), np.asarray(b[k].values)
        if x.dtype.kind == "f":
            # bit for bit: stored values, or the same solves from the same seeds in one process
            # or another on this machine (the same operations, not another code path)
            assert np.array_equal(x, y, equal_nan=True), k
        else:
            assert np.array_equal(x, y), k


@pytest.fixture(scope="module")
def rw_full(tmp_path_factory):
    path = tmp_path_factory.mktemp("rw") / "full.nc"
    res = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"), out=path)
    return res, path


# ================================================================ closed form
def test_rimless_wheel_sweep_is_the_closed_form_at_every_point(rw_full):
    res, path = rw_full
    ds = res.dataset
    assert res.complete and res.backend == "serial"
    assert res.skipped == 0 and res.computed == 25
    n_conv = 0
    for a in ds.alpha.values:
        for g in ds.gamma.values:
            pt = ds.sel(alpha=a, gamma=g)
            p = {"alpha": float(a), "gamma": float(g)}
            margin = passes_vertical(*p.values())
            assert abs(margin) > 0.05  # no grid point on the border of existence
            st = Status(int(pt.status))
            if margin > 0:
                assert st is Status.CONVERGED, (p, str(pt.message.values))
                n_conv += 1
                # measured errors <= 3e-11 (fixed point) and 3e-11 (multiplier)
                assert abs(float(pt.q0[0]) - fixed_point_pre(p)) <= 1e-9
                assert float(pt.multiplier_re[0]) == pytest.approx(rimless_multiplier(p),
                                                                   abs=1e-9)
                assert float(pt.multiplier_im[0]) == 0.0  # eigenvalue of a real 1x1 map
                # on the guard through the closing and the last guard (BVP rows, 1e-12 each)
                assert float(pt.z0[0]) == pytest.approx(p["alpha"] + p["gamma"], abs=2e-12)
                assert bool(pt.stable) and bool(pt.admissible)
                assert float(pt.spectral_radius) == pytest.approx(rimless_multiplier(p),
                                                                  abs=1e-9)
                words = [str(w) for w in ds.sequence_words.values]
                assert words[int(pt.sequence_id)] == "collision collision"
                assert float(pt.max_abs_th) == pytest.approx(p["alpha"] + p["gamma"], abs=1e-9)
            else:
                # the wheel does not pass the vertical: no gait, and a reason
                assert st is Status.NO_GAIT, p
                assert int(pt.sequence_id) == -1 and np.isnan(float(pt.spectral_radius))
                assert len(str(pt.message.values)) > 10
    assert n_conv == int(np.sum(ds.status.values == Status.CONVERGED)) == 21
    # every converged point but the start ones was seeded by a neighbour (warm start)
    seeds = ds.seed_from.values[ds.status.values == Status.CONVERGED]
    assert np.sum(seeds >= 0) >= 16
    assert res.counts() == {"pending": 0, "converged": 21, "inadmissible": 0, "no_gait": 4,
                            "failed": 0, "not_reached": 0}


def test_file_is_netcdf3_and_loads_back(rw_full):
    res, path = rw_full
    assert path.read_bytes()[:3] == b"CDF"  # netCDF classic, written by the scipy engine
    ds = load_sweep(path)
    assert_same(ds, res.dataset, skip=())
    assert ds.attrs["schema"] == "edubot_opt.study.sweep" and ds.attrs["complete"] == 1
    assert list(ds.status.dims) == ["alpha", "gamma"]
    assert ds.status.attrs["flag_meanings"].split() == [s.label for s in Status]
    # a user opens it with plain xarray, default decoding included
    import xarray as xr

    with xr.open_dataset(path, engine="scipy") as plain:
        np.testing.assert_array_equal(plain.status.values, ds.status.values)
        np.testing.assert_array_equal(plain.computed_at.values, ds.computed_at.values)


# ===================================================================== resume
def test_resume_after_max_points_recomputes_nothing(rw_full, tmp_path):
    full, _ = rw_full
    path = tmp_path / "part.nc"
    first = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial",
                                                                    max_points=7), out=path)
    assert not first.complete and first.computed == 7
    assert not first.success and first.status is SweepStatus.PARTIAL
    assert first.message.startswith("partial: ")
    saved = load_sweep(path)
    assert saved.attrs["complete"] == 0
    done = saved.status.values != Status.PENDING
    assert np.sum(done) == 7
    second = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"), out=path)
    assert second.complete and second.skipped == 7
    assert second.success and second.status is SweepStatus.COMPLETE
    ds = load_sweep(path)
    # no stored result was solved again: same values, same time stamps. Only a point
    # that failed from scratch (the start) stays open to a converged neighbour's seed,
    # as in the uninterrupted sweep
    final = done & ~((saved.status.values != Status.CONVERGED)
                     & (saved.seed_from.values == -1))
    assert np.sum(final) >= 5
    for k in ("computed_at", "q0", "w", "iterations", "status"):
        a, b = np.asarray(saved[k].values)[final], np.asarray(ds[k].values)[final]
        assert np.array_equal(a, b, equal_nan=True), k
    assert 25 - 7 <= second.computed <= 25 - np.sum(final)
    # and the result is the uninterrupted sweep's
    assert_same(ds, full.dataset)
    # a third run has nothing left to do
    third = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"), out=path)
    assert third.computed == 0 and third.solves == 0 and third.skipped == 25


def test_interrupted_sweep_is_saved_and_resumes(rw_full, tmp_path):
    full, _ = rw_full
    path = tmp_path / "int.nc"

    def stop(pr):
        if pr.new >= 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial",
                                                                chunks_per_worker=25),
                  out=path, progress=stop)
    saved = load_sweep(path)
    n_saved = int(np.sum(saved.status.values != Status.PENDING))
    assert n_saved >= 5 and saved.attrs["complete"] == 0
    res = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"), out=path)
    assert res.skipped == n_saved
    assert_same(load_sweep(path), full.dataset)


def test_resume_refuses_another_sweep(rw_full, tmp_path):
    _, path = rw_full
    other = [parse_grid("alpha=0.2:0.4:4"), parse_grid("gamma=0.02:0.2:5")]
    with pytest.raises(SweepMismatchError, match="another grid"):
        run_sweep(rw_problem(), other, options=SweepOptions(backend="serial"), out=path)
    prob = SweepProblem(rimless_wheel_model(),
                        GaitSpec("rolling", q=(1.6,), sequence=("collision", "collision")),
                        preset="rimless-wheel")
    with pytest.raises(SweepMismatchError, match="problem settings"):
        run_sweep(prob, rw_grid(), options=SweepOptions(backend="serial"), out=path)
    bad = tmp_path / "junk.nc"
    bad.write_text("not netcdf")
    with pytest.raises(PersistenceError, match="not a readable netCDF"):
        run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"), out=bad)


# ==================================================================== failure
def test_a_failing_point_is_recorded_and_the_sweep_goes_on(monkeypatch, rw_full):
    from edubot_opt.orbit.solve import GaitSolver

    full, _ = rw_full
    real = GaitSolver.solve
    ia = rimless_wheel_model().parameter_names.index("alpha")
    ig = rimless_wheel_model().parameter_names.index("gamma")

    def solve(self, params, guess, **kw):
        p = np.asarray(params, float)
        if abs(p[ia] - 0.3) < 1e-12 and abs(p[ig] - 0.11) < 1e-12:
            raise RuntimeError("linear solver crashed (injected)")
        return real(self, params, guess, **kw)

    monkeypatch.setattr(GaitSolver, "solve", solve)
    res = run_sweep(rw_problem(), rw_grid(), options=SweepOptions(backend="serial"))
    ds = res.dataset
    bad = ds.sel(alpha=0.3, gamma=0.11, method="nearest")
    assert Status(int(bad.status)) is Status.FAILED
    assert "RuntimeError: linear solver crashed (injected)" in str(bad.message.values)
    # every other point is as in the sweep without the failure
    st = ds.status.values.copy()
    st[2, 2] = full.dataset.status.values[2, 2]
    assert np.array_equal(st, full.dataset.status.values)
    conv = ds.status.values == Status.CONVERGED
    np.testing.assert_allclose(ds.q0.values[conv], full.dataset.q0.values[conv], atol=1e-9)
    assert res.counts()["failed"] == 1


# =================================================================== backends
EB_GRID = ("gamma=1.48:1.54:3", "B1=7.4:8.0:3")


def eb_problem():
    return SweepProblem(edubot_model("damped"),
                        GaitSpec("dominant", finder="edubot_opt_problems.edubot:edubot_gait",
                                 first_event="TD1"),
                        preset="edubot", roll_state="th")


@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None)
    try:
        yield cluster
    finally:
        cluster.close()


def test_edubot_sweep_identical_on_pool_and_dask(dask_cluster, tmp_path):
    grid = [parse_grid(g) for g in EB_GRID]
    ties = [parse_tie("B2=B1")]
    pool = run_sweep(eb_problem(), grid, ties, SweepOptions(backend="processes", workers=2),
                     out=tmp_path / "pool.nc")
    dask = run_sweep(eb_problem(), grid, ties,
                     SweepOptions(scheduler=dask_cluster.scheduler_address),
                     out=tmp_path / "dask.nc")
    assert pool.backend == "processes" and dask.backend == "dask" and dask.workers == 2
    assert pool.complete and dask.complete
    assert_same(pool.dataset, dask.dataset)
    assert_same(load_sweep(tmp_path / "pool.nc"), load_sweep(tmp_path / "dask.nc"))
    ds = pool.dataset
    conv = ds.status.values == Status.CONVERGED
    assert np.sum(conv) >= 6
    # the tie: B2 follows B1
    np.testing.assert_array_equal(ds.B2.values, ds.B1.values)
    # independent check: the gait solved from scratch at far points of the grid
    system = edubot_model("damped")
    for ig, ib in [(0, 2), (2, 2)]:
        if not conv[ig, ib]:
            continue
        g, b = float(ds.gamma.values[ig]), float(ds.B1.values[ib])
        sol = edubot_gait(system, EDUBOT.resolve({"gamma": g, "B1": b, "B2": b}), "dominant")
        assert sol.success
        np.testing.assert_allclose(ds.z0.values[ig, ib], sol.z0, rtol=0, atol=1e-9)
        assert float(ds.spectral_radius.values[ig, ib]) == pytest.approx(
            sol.floquet().spectral_radius, abs=1e-9)
        # largest roll of an independent simulation sampled every 0.2 ms (the sweep's
        # comes from the BVP's fine RK grid); measured differences <= 2e-6
        sim = sol.simulate(options=SimOptions(rtol=1e-12, atol=1e-14, max_step=2e-4,
                                              t_max=10.0))
        assert float(ds.max_roll.values[ig, ib]) == pytest.approx(
            float(np.max(np.abs(sim.x[:, 2]))), abs=1e-5)


# ================================================================ validation
def test_grid_and_tie_parsing():
    ax = parse_grid("gamma=1.1:1.8:36")
    assert ax.name == "gamma" and ax.size == 36
    assert ax.values[0] == 1.1 and ax.values[-1] == 1.8
    assert parse_grid("B1=2,4,8").values == (2.0, 4.0, 8.0)
    assert parse_grid("k1=1000:1000:1").values == (1000.0,)
    for bad, match in [("gamma", "expected NAME=START:STOP:N"), ("gamma=1:2", "expected"),
                       ("gamma=1:2:x", "N = 'x' must be an integer"),
                       ("gamma=1:2:0", "N = 0 must be an integer >= 1"),
                       ("gamma=a:2:3", "START and STOP must be numbers"),
                       ("gamma=1:1:3", "start == stop"), ("gamma=1,1,2", "strictly"),
                       ("gamma=1:nan:3", "finite")]:
        with pytest.raises(OptionError, match=match):
            parse_grid(bad)
    assert parse_tie("B2=B1") == Tie("B2", "B1", 1.0)
    assert parse_tie("B2=2*B1") == Tie("B2", "B1", 2.0)
    assert str(parse_tie("B2=0.5*B1")) == "B2=0.5*B1"
    for bad, match in [("B2", "expected NAME=SOURCE"), ("B2=x*B1", "FACTOR 'x'"),
                       ("B2=B2", "itself"), ("B2=2*", "expected")]:
        with pytest.raises(OptionError, match=match):
            parse_tie(bad)


def test_bad_sweeps_are_rejected_before_any_solve():
    prob = eb_problem()
    g = [parse_grid("gamma=1.4:1.6:3")]
    with pytest.raises(ParameterError, match="'k3' is not a parameter.*valid names: M, J"):
        run_sweep(prob, [parse_grid("k3=1:2:2")])
    with pytest.raises(ParameterError, match=r"grid point gamma = 0\.5.*gamma = 0\.5 is outside"):
        run_sweep(prob, [parse_grid("gamma=0.5:1.5:3")])
    with pytest.raises(OptionError, match="source 'k1' must be a swept parameter"):
        run_sweep(prob, g, [parse_tie("B2=k1")])
    with pytest.raises(OptionError, match="gamma is swept itself"):
        run_sweep(prob, g + [parse_grid("B1=7:8:2")], [parse_tie("gamma=B1")])
    with pytest.raises(OptionError, match="given twice"):
        run_sweep(prob, g + g)
    with pytest.raises(OptionError, match="grid entries must be GridAxis"):
        run_sweep(prob, ["gamma=1:2:3"])
    with pytest.raises(ParameterError, match="B2 = -1"):
        run_sweep(prob, [parse_grid("B1=1:2:2")], [parse_tie("B2=-1*B1")])
    fixed = SweepProblem(prob.system, prob.gait, params={"gamma": 1.5}, preset="edubot")
    with pytest.raises(OptionError, match="both swept .* and fixed"):
        run_sweep(fixed, g)
    for kw, match in [({"backend": "threads"}, "backend = 'threads' is invalid"),
                      ({"workers": -1}, "workers = -1 is invalid"),
                      ({"restart_stride": 1.5}, "restart_stride = 1.5"),
                      ({"verify": "none"}, "verify = 'none'"),
                      ({"backend": "dask"}, "needs a scheduler address"),
                      ({"backend": "serial", "scheduler": "tcp://x:1"}, "use backend 'dask'")]:
        with pytest.raises(OptionError, match=match):
            SweepOptions(**kw)
    with pytest.raises(OptionError, match="exactly one of finder"):
        GaitSpec("x")
    with pytest.raises(OptionError, match="cannot be imported"):
        GaitSpec("x", finder="no_such_module:f")
    with pytest.raises(OptionError, match="chart is"):
        SweepProblem(rimless_wheel_model(), GaitSpec("x", q=(1.0, 2.0)))
    with pytest.raises(OptionError, match="roll_state = 'phi'"):
        SweepProblem(prob.system, prob.gait, roll_state="phi")
    assert GridAxis("a", (3, 2, 1)).values == (3.0, 2.0, 1.0)


def test_unreachable_scheduler_is_a_clear_error():
    pytest.importorskip("distributed")
    opts = SweepOptions(scheduler="tcp://127.0.0.1:9", connect_timeout=1.0)
    with pytest.raises(OptionError, match="cannot connect to the Dask scheduler at "
                                          "'tcp://127.0.0.1:9'"):
        run_sweep(rw_problem(), rw_grid(), options=opts)


# ====================================================================== plots
def test_maps_of_a_sweep(rw_full, tmp_path):
    from edubot_opt_problems.rimless_wheel import RIMLESS_WHEEL

    from edubot_opt.continuation import continue_gait
    from edubot_opt.orbit.gaits import solve_gait
    from edubot_opt.orbit.transcription import TranscriptionOptions
    from edubot_opt.viz.sweep import (
        plot_measure_map,
        plot_sequence_map,
        plot_stability_map,
        save_sweep_figures,
    )

    ds = rw_full[0].dataset
    p = dict(RIMLESS_WHEEL.resolve(), alpha=0.3, gamma=0.15)
    sol = solve_gait(rimless_wheel_model(), p, [fixed_point_pre(p)],
                     sequence=["collision", "collision"],
                     transcription=TranscriptionOptions(closing="periodic"))
    br = continue_gait(sol, "alpha", to=0.22)
    fig = plot_stability_map(ds, branches=[br], labels=["alpha branch"])
    ax = fig.axes[0]
    assert ax.get_xlabel() == "alpha [rad]" and ax.get_ylabel() == "gamma [rad]"
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(t.startswith("no gait (4)") for t in texts)
    assert any("alpha branch" in t for t in texts)
    fig = plot_sequence_map(ds, x="gamma", y="alpha")
    assert fig.axes[0].get_xlabel() == "gamma [rad]"
    assert any("collision collision (21)" in t.get_text() for t in fig.legends[0].get_texts())
    plot_measure_map(ds, "max_abs_thd")
    with pytest.raises(ValueError, match="no variable 'max_roll'"):
        plot_measure_map(ds)
    files = save_sweep_figures(ds, tmp_path / "rw")
    assert sorted(f.name for f in files) == ["rw_sequences.pdf", "rw_sequences.png",
                                             "rw_stability.pdf", "rw_stability.png"]
    one = run_sweep(rw_problem(), [parse_grid("alpha=0.3,0.35")],
                    options=SweepOptions(backend="serial")).dataset
    with pytest.raises(ValueError, match="two parameters; this one sweeps 1"):
        plot_stability_map(one)
