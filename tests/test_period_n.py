"""Period-n gaits: detection by settling, the n-half-stride BVP, its multipliers, the CLI.

The known case: ``edubot-paper`` with ``k1 = 2000`` settles from
``th = 0, hd = -0.59, thd = 0`` onto a rocking orbit that repeats after three
half-strides up to the mirror (``z_{k+3} = S z_k``, touchdown roll rates about
+-1.6 rad/s); its BVP is three half-strides closing with the symmetry.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import assert_usage_error, run

from edubot_opt.continuation import ContinuationOptions, continue_gait
from edubot_opt.core.errors import ModelError
from edubot_opt.io.report import confirm_by_simulation
from edubot_opt.model.presets import get_preset
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.periodic import (
    PeriodStatus,
    detect_period,
    period_closing,
    settled_period,
    solve_period_n,
    word_half_strides,
)
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

START = [-0.59, 0.0, 0.0]  # chart (hd, th, thd): the brief's --init 0,-0.59,0
#: the simulator of the checks: tighter than the BVP's own verification is not needed,
#: looser would dominate the comparison
CHECK = SimOptions(rtol=1e-12, atol=1e-14, t_max=10.0)


@pytest.fixture(scope="module")
def damped():
    from edubot_opt_problems.edubot import edubot_model

    return edubot_model("damped")


@pytest.fixture(scope="module")
def k2000(damped):
    return damped.param_vector(get_preset("edubot-paper").resolve({"k1": 2000.0}))


@pytest.fixture(scope="module")
def settled(damped, k2000):
    """The detection and the solved period-3 orbit (100 touchdowns settle it to 1e-12)."""
    det = detect_period(damped, k2000, START, touchdowns=100)
    sol = solve_period_n(damped, k2000, det.q, det.half_strides, closing=det.closing)
    return det, sol


def n_fold(system, p, n, mirrored):
    """The n-fold return map of the simulator (n mirrored returns, or n crossings)."""
    P = ReturnMap(system, p, mirrored=mirrored, options=CHECK)

    def F(q):
        if not mirrored:
            r = P.evaluate(q, crossings=n)
            assert r.success, r.message
            return r.q
        for _ in range(n):
            q = P(q)
        return q

    return F


def test_settling_detects_period_three_with_the_mirror(settled):
    det, sol = settled
    assert det.success and det.status is PeriodStatus.SETTLED
    assert (det.half_strides, det.closing, det.mirrored) == (3, "symmetry", True)
    assert det.closing == period_closing(sol.system, 3) != period_closing(sol.system, 2)
    assert det.distance < 1e-9
    # three distinct touchdowns, rocking at about +-1.6 rad/s
    rates = [td["thd"] for td in sol.touchdowns()]
    assert len(rates) == 3 and all(1.55 < abs(r) < 1.7 for r in rates)
    assert len({round(r, 3) for r in rates}) == 3
    assert sol.success, sol.message
    assert sol.half_strides == 3 and sol.sequence == det.sequence
    assert word_half_strides(sol.system, sol.sequence) == 3
    # the whole orbit: the three half-strides' durations
    assert sol.period == pytest.approx(float(np.sum(sol.durations)), abs=1e-15)
    assert [td["time"] for td in sol.touchdowns()][0] == 0.0
    assert sol.touchdowns()[-1]["time"] < sol.period
    # the start does not depend on how long the simulation settled
    det2 = detect_period(sol.system, sol.params, START, touchdowns=101)
    assert np.max(np.abs(det2.q - det.q)) < 1e-9


def test_period_three_is_a_fixed_point_of_the_three_fold_simulator_map(settled):
    """``(S P)^3 (q0) = q0`` and the multipliers match finite differences of ``(S P)^3``.

    Fixed point, 1e-9: the BVP residual is <= 1e-12 (``SolveOptions.tol``) and its
    error estimate (end state against an adaptive simulation at rtol 1e-13) about
    1e-11; the simulator at rtol 1e-12 adds about as much over the three half-strides,
    and the map contracts (multipliers < 0.01), so ``|F(q0) - q0|`` is ~1e-11 (measured
    1.3e-12): 1e-9 leaves two orders of magnitude.

    Multipliers, 1e-6: central differences with ``h = 1e-6`` err by ``h^2 |F'''| / 6``
    (``|F'''| ~ 10`` here, from the h = 1e-4 differences: ~1e-11) plus the simulator's
    non-smooth error over ``h``: its step selection changes with ``q``, so the error is
    up to ``rtol |q| / h ~ 1e-6`` in the worst case; the realised noise is ~3e-14
    (measured from h = 1e-7), i.e. ~3e-8 at h = 1e-6 (the Jacobians agree to 2e-8).
    """
    _, sol = settled
    F = n_fold(sol.system, sol.params, 3, mirrored=True)
    q0 = np.asarray(sol.q0, float)
    assert np.max(np.abs(F(q0) - q0)) < 1e-9
    fl = sol.floquet()
    h = 1e-6
    J = np.column_stack([(F(q0 + h * e) - F(q0 - h * e)) / (2 * h) for e in np.eye(3)])
    assert np.max(np.abs(J - fl.jacobian)) < 1e-6
    fd = np.sort_complex(np.linalg.eigvals(J))
    assert np.max(np.abs(fd - np.sort_complex(fl.multipliers))) < 1e-6
    # the multipliers are those of the whole three-half-stride map, not of one half-stride
    assert fl.mirrored and abs(fl.leading) < 0.01
    # the physical orbit closes after six half-strides: the squares
    assert np.array_equal(np.sort_complex(fl.full_stride), np.sort_complex(fl.multipliers**2))


def test_period_and_sequence_reproduce_it_on_the_command_line(capsys, settled, damped, k2000,
                                                              tmp_path):
    """``--period 3 --sequence WORD`` from a rounded touchdown: the same orbit, in JSON.

    Both solutions satisfy the same BVP to 1e-12 from different guesses; its Newton
    matrix is well conditioned (the orbit is strongly attracting), so they agree to
    ~1e-11; 1e-9 is the fixed-point bound above, 1e-8 for the multipliers (eigenvalues
    of products of 46 saltation and flow Jacobians, each good to ~1e-12).
    """
    _, sol = settled
    th, hd, thd = (f"{v:.4f}" for v in (sol.q0[1], sol.q0[0], sol.q0[2]))
    code, out, err = run(capsys, "fixed-point", "--preset", "edubot-paper", "--set", "k1=2000",
                         "--period", "3", "--sequence", " ".join(sol.sequence),
                         "--init", f"{th},{hd},{thd}", "--json",
                         "--report", str(tmp_path / "p3.md"))
    assert code == 0, err
    d = json.loads(out)
    # the --report path writes the period-3 report (see test_the_report_of_a_period_three_gait)
    text = (tmp_path / "p3.md").read_text()
    assert text.startswith("# Stability report: period-3 gait")
    assert "- half-strides: 3" in text and "(one return: 3 half-strides)" in text
    assert "Every touchdown of the orbit (3 half-strides" in text
    assert "Found by:" not in text  # posed by --period, not read off a settling run
    assert d["success"] and d["gait"] == "period-3" and d["closing"] == "symmetry"
    assert d["half_strides"] == 3 and "settling" not in d
    assert d["sequence"] == list(sol.sequence)
    assert d["period"] == pytest.approx(sol.period, abs=1e-9)
    assert d["units"]["half_strides"] == "" and d["units"]["period"] == "s"
    assert isinstance(d["touchdowns"], list) and len(d["touchdowns"]) == 3
    for td, ref in zip(d["touchdowns"], sol.touchdowns(), strict=True):
        assert (td["event"], td["mode"]) == (ref["event"], ref["mode"])
        assert [td[n] for n in ("h", "hd", "th", "thd")] == pytest.approx(
            [ref[n] for n in ("h", "hd", "th", "thd")], abs=1e-9)
        assert td["time"] == pytest.approx(ref["time"], abs=1e-9)
    mults = np.sort_complex([complex(m["re"], m["im"]) for m in d["multipliers"]])
    assert len(mults) == 3  # of the whole three-half-stride map
    assert np.max(np.abs(mults - np.sort_complex(sol.floquet().multipliers))) < 1e-8
    assert d["confirmation"]["predicted"] == pytest.approx(abs(mults[-1]), rel=1e-9)
    with pytest.raises(ModelError, match="has 1 half-strides"):
        solve_period_n(damped, k2000, sol.q0, 3, sequence="TD1 TD2 MC2 MC1 LO1 LO2 TD2")


def test_the_report_of_a_period_three_gait(settled):
    """The stability report of a period-n gait: every touchdown, the n-fold map's
    multipliers, the whole physical period and the confirmation on the n-fold map."""
    from edubot_opt.io.report import stability_report

    _, sol = settled
    text = stability_report(sol, preset="edubot-paper", overrides={"k1": 2000.0})
    assert "- half-strides: 3" in text
    assert "- period (3 half-strides, mirrored): " in text
    assert "- whole physical period (6 half-strides): " in text
    assert "Non-trivial multipliers per period (3 half-strides)" in text
    assert "Whole physical period (6 half-strides: twice the mirrored period, the squares)" \
        in text
    sec = text.split("Every touchdown of the orbit (3 half-strides; it closes with the "
                     "mirror, S x_end = z0)")[1].split("## Event sequence")[0]
    rows = [ln for ln in sec.splitlines() if ln.startswith("| ")][2:]  # header, rule
    tds = sol.touchdowns()
    assert len(rows) == len(tds) == 3
    for row, td in zip(rows, tds, strict=True):
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[1] == f"`{td['event']}`" and cells[3] == f"`{td['mode']}`"
        assert [float(c) for c in cells[4:]] == pytest.approx(
            [td[n] for n in ("h", "hd", "th", "thd")], rel=1e-9, abs=1e-12)
    # the simulated confirmation iterates the three-fold mirrored map: growth 0.0076
    conf = text.split("## Confirmation by simulation")[1]
    assert "- verdict: **confirmed**" in conf and "(one return: 3 half-strides)" in conf
    lead = abs(sol.floquet().leading)
    assert f"- predicted: modulus of the leading multiplier {lead:.7g}" in conf


def test_period_one_equals_the_ordinary_fixed_point_and_period_two_its_double(damped):
    """``--period 1`` is the period-one gait; posed over two half-strides (periodic
    closing, ``S^2 = I``) the same orbit comes back with the squared multipliers."""
    v = get_preset("edubot-paper").resolve()
    q = [-0.126, 0.050, -0.097]
    word = "TD1 TD2 MC2 MC1 LO1 LO2 TD2"
    ref = solve_gait(damped, v, q, sequence=word)
    one = solve_period_n(damped, v, q, 1)
    assert ref.success and one.success, (ref.message, one.message)
    assert one.sequence == ref.sequence and one.half_strides == ref.half_strides == 1
    assert np.max(np.abs(one.z0 - ref.z0)) < 1e-10
    assert one.period == pytest.approx(ref.period, abs=1e-10)
    m1, m0 = (np.sort_complex(s.floquet().multipliers) for s in (one, ref))
    assert np.max(np.abs(m1 - m0)) < 1e-9
    two = solve_period_n(damped, v, ref.q0, 2)
    assert two.success, two.message
    assert two.half_strides == 2 and two.bvp.options.closing == "periodic"
    assert not two.floquet().mirrored
    assert two.period == pytest.approx(2 * ref.period, abs=1e-9)
    assert np.max(np.abs(two.z0 - ref.z0)) < 1e-9
    sq = np.sort_complex(ref.floquet().multipliers ** 2)
    assert np.max(np.abs(np.sort_complex(two.floquet().multipliers) - sq)) < 1e-8
    # its second touchdown is the mirror image of the first (the other physical leg, which
    # carries the k1 spring after the swap)
    td = two.touchdowns()
    assert [t["event"] for t in td] == ["TD1", "TD2"] and td[1]["mode"] == "B:air/air"
    assert td[1]["th"] == pytest.approx(-td[0]["th"], abs=1e-9)
    # the two-fold simulator map (without the mirror) has it as a fixed point
    F = n_fold(damped, two.params, 2, mirrored=False)
    assert np.max(np.abs(F(two.q0) - two.q0)) < 1e-9
    # the report names the half-strides; the simulated confirmation iterates the two-fold
    # map, whose growth is the squared leading multiplier (0.308), not the half-stride's
    text = two.report(confirm=False)
    assert "- half-strides: 2" in text and "per period (2 half-strides)" in text
    conf = confirm_by_simulation(two)
    assert conf.agree, conf.message
    assert conf.observed == pytest.approx(abs(ref.floquet().leading) ** 2, rel=1e-3)


def test_a_model_without_mirror_settles_periodically():
    """The rimless wheel (no symmetry) settles onto its closed-form period-one gait."""
    from edubot_opt_problems.rimless_wheel import fixed_point_pre, rimless_wheel_model

    system = rimless_wheel_model()
    v = get_preset("rimless-wheel").resolve()
    det = detect_period(system, v, [1.7], touchdowns=50)  # chart: the pre-collision rate
    assert det.success, det.message
    assert (det.half_strides, det.closing, det.mirrored) == (1, "periodic", False)
    assert period_closing(system, 3) == "periodic"
    sol = solve_period_n(system, v, det.q, 1)
    assert sol.success, sol.message
    assert sol.q0[0] == pytest.approx(fixed_point_pre(v), abs=1e-10)


def test_a_period_two_orbit_continues(damped):
    """The BVP is generic: continue_gait follows a two-half-stride (periodic) orbit in k1."""
    v = get_preset("edubot-paper").resolve()
    two = solve_period_n(damped, v, [-0.12611691, 0.04979630, -0.09683128], 2)
    assert two.success, two.message
    opt = ContinuationOptions(method="natural", ds=0.002, ds_max=0.002, max_points=3,
                              measures=False, detect=False)
    br = continue_gait(two, "k1", to=990.0, options=opt)
    assert len(br.points) == 3, br.message
    assert [p.param for p in br.points] == pytest.approx([1000.0, 998.0, 996.0])
    assert all(p.sequence == two.sequence for p in br.points)
    assert br.points[0].z0 == pytest.approx(two.z0, abs=1e-12)


def test_a_period_two_orbit_is_remeshed_over_its_whole_period(damped):
    """Refining the mesh of a two-half-stride orbit guesses from a two-crossing simulation
    (one crossing does not follow its word: the diagram used to stop with that error)."""
    from edubot_opt.continuation.step import State, remesh

    v = get_preset("edubot-paper").resolve()
    two = solve_period_n(damped, v, [-0.12611691, 0.04979630, -0.09683128], 2)
    assert two.success, two.message
    st = State(two.solver, damped.parameter_names.index("k1"), 1000.0,
               two.bvp.nlp_params(two.params, None), None)
    fine = remesh(st, two)
    assert fine is not None
    _, new = fine
    assert new.success and new.half_strides == 2
    assert all(b == 2 * a for a, b in zip(two.bvp.layout.nodes, new.bvp.layout.nodes,
                                          strict=True))
    assert np.max(np.abs(new.z0 - two.z0)) < 1e-9


@pytest.mark.slow
def test_a_period_three_gait_continues(settled):
    """The period-3 orbit continues in k1 like any gait (about 2 min: the 46-segment NLP)."""
    _, sol = settled
    opt = ContinuationOptions(method="natural", ds=0.002, ds_max=0.002, max_points=3,
                              measures=False, detect=False)
    br = continue_gait(sol, "k1", to=1990.0, options=opt)
    assert len(br.points) == 3, br.message
    assert all(p.sequence == sol.sequence for p in br.points)
    assert br.points[-1].param < 2000.0
    assert br.points[0].z0 == pytest.approx(sol.z0, abs=1e-12)


def test_settled_period_of_a_sequence():
    z = np.array([[0.0, 1.0], [1.0, 0.0], [2.0, 2.0]] * 6)
    assert settled_period(z, 1e-12, window=5) == 3
    assert settled_period(z[:6], 1e-12, window=5) is None


def test_detection_reports_a_run_that_stops(damped):
    v = get_preset("edubot-paper").resolve()
    det = detect_period(damped, v, [-3.0, 0.6, 30.0], touchdowns=5)
    assert not det.success and det.status is PeriodStatus.STOPPED
    assert det.half_strides is None


def test_cli_settle_reports_the_period_it_found(capsys, tmp_path):
    """The calibrated preset settles onto its period-one dominant gait."""
    code, out, err = run(capsys, "fixed-point", "--preset", "edubot-paper", "--settle",
                         "--touchdowns", "60", "--json", "--report", str(tmp_path / "s.md"))
    assert code == 0, err
    d = json.loads(out)
    # the report says how the orbit was found: the settling run's own account
    text = (tmp_path / "s.md").read_text()
    assert f"Found by: settling from --init: {d['settling']['message']}" in text
    assert d["success"] and d["gait"] == "period-1" and d["half_strides"] == 1
    assert d["settling"]["status"] == "settled" and d["settling"]["half_strides"] == 1
    assert d["settling"]["touchdowns_simulated"] == 60
    assert d["touchdown"]["thd"] == pytest.approx(-0.09683128, abs=1e-7)
    assert len(d["touchdowns"]) == 1 and d["touchdowns"][0]["event"] == "TD1"
    code, out, err = run(capsys, "fixed-point", "--preset", "edubot-paper", "--settle",
                         "--touchdowns", "3")
    assert code == 3, err
    assert "NOT FOUND" in out and "too few touchdowns" in out


@pytest.mark.parametrize("argv, fragments", [
    (["--period", "2", "--sequence", "TD1 TD2 MC2 MC1 LO1 LO2 TD2"],
     ["has 1 half-stride", "--period says 2"]),
    (["--period", "1", "--sequence", "TD1 TD2 MC2 MC1 LO1 LO2 TD1"], ["does not close"]),
    (["--period", "1", "--sequence", "TD1 LO1 TD2"], ["impossible"]),
    (["--settle", "--period", "3"], ["give one of them"]),
    (["--settle", "--sequence", "TD1 TD2 MC2 MC1 LO1 LO2 TD2"], ["--period N"]),
    (["--settle", "--gait", "dominant"], ["--gait"]),
    (["--period", "1", "--seed", "-0.1,0.05,-0.1"], ["--seed"]),
    (["--init", "0,-0.59,0"], ["--init belongs to --settle or --period"]),
    (["--seed", "1,2"], ["--seed", "HD,TH,THD"]),
    (["--period", "0"], ["--period"]),
    (["--period", "2", "--touchdowns", "50"], ["--touchdowns belongs to --settle"]),
])
def test_cli_inconsistent_period_options_are_one_line_usage_errors(capsys, argv, fragments):
    assert_usage_error(*run(capsys, "fixed-point", "--preset", "edubot-paper", *argv),
                       *fragments)


def test_cli_seed_starts_the_named_gait_search(capsys):
    code, out, err = run(capsys, "fixed-point", "--preset", "edubot-paper",
                         "--seed", "-0.12,0.05,-0.1", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["gait"] == "dominant" and d["half_strides"] == 1
    assert d["touchdown"]["thd"] == pytest.approx(-0.09683128, abs=1e-7)
    # a seed near the dominant gait is no suppressed gait: not found (exit 3)
    code, out, err = run(capsys, "fixed-point", "--preset", "edubot-paper", "--gait",
                         "suppressed", "--seed", "-0.12,0.05,-0.1",
                         "--sequence", "TD2 TD1 MC1 MC2 LO2 LO1 TD1")
    assert code == 3, err
    assert "suppressed gait: NOT FOUND" in out


def test_cli_period_on_the_conservative_model_keeps_the_start_energy(capsys):
    """A conservative orbit is posed at the energy of its --init state, not at E0."""
    from edubot_opt_problems.edubot import default_energy, edubot_model, touchdown_state

    code, out, err = run(capsys, "fixed-point", "--model", "conservative", "--period", "1",
                         "--init", "0.105,-0.4235,-1.366", "--json")
    assert code == 0, err
    d = json.loads(out)
    system = edubot_model("conservative")
    p = system.param_vector(get_preset("edubot").resolve())
    x0 = touchdown_state(system, p, -0.4235, 0.105, -1.366)
    e0 = float(system.output(system.require_section().pre_mode, "E")(x0, p))
    assert d["energy"] == pytest.approx(e0, abs=1e-12)
    assert abs(e0 - default_energy(system.param_dict(p))) > 1e-4
    assert d["half_strides"] == 1 and d["sequence"][0] == "TD1"
