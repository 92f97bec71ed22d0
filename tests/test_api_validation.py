"""Every public entry point refuses bad input with an EdubotOptError that names it (issue 12).

One table: each row is a call of the public API (``edubot_opt`` and the model
helpers of ``edubot_opt_problems``) with one bad input, the error class it must
raise and a pattern its message must contain (the input's name or value and
what would have been valid). The calls fail before any work is done, so the
whole table runs in seconds.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from edubot_opt_problems import bouncing_ball, rimless_wheel, simplest_walker, slip, spiral
from edubot_opt_problems.edubot import (
    EDUBOT,
    default_energy,
    edubot_gait,
    edubot_model,
    edubot_symmetric_hop,
    hd_at_energy,
    static_equilibrium,
    touchdown_state,
)

from edubot_opt import (
    EdubotOptError,
    GaitError,
    GaitSolver,
    ModelError,
    OptionError,
    ParameterError,
    ReturnMap,
    SimOptions,
    SolveOptions,
    StateError,
    get_preset,
    simulate,
    solve_gait,
)
from edubot_opt.orbit.gaits import discover
from edubot_opt.orbit.transcription import TranscriptionOptions

P = EDUBOT.resolve()
PV = edubot_model("damped").param_vector(P)
FLIGHT = "A:air/air"
Q = [-0.32, 0.02, -0.77]  # near the dominant gait
X0 = [0.1016, -0.59, 0.02, 0.0]  # a flight state above the touchdown height
WORD = "TD1 TD2 MC2 MC1 LO1 LO2 TD2"


@functools.cache
def damped():
    return edubot_model("damped")


@functools.cache
def conservative():
    return edubot_model("conservative")


@functools.cache
def rmap():
    return ReturnMap(damped(), P)


@functools.cache
def solver():
    # one small BVP (one interval per segment), built once for the solver rows
    return GaitSolver(damped(), WORD, TranscriptionOptions(segment_tol=0.0))


def guess():
    return np.zeros(solver().bvp.layout.size)


def sim(x0=X0, params=P, **kw):
    return simulate(damped(), x0, FLIGHT, params, **kw)


#: (id, call, error class, pattern in the message)
CASES = [
    # ------------------------------------------------------------- parameter names
    ("returnmap-unknown-K1", lambda: ReturnMap(damped(), {**P, "K1": 1500.0}),
     ParameterError, r"unknown parameter 'K1' \(did you mean 'k1'\?\)"),
    ("returnmap-missing", lambda: ReturnMap(damped(), {"k1": 1500.0}),
     ParameterError, r"missing parameters M, J"),
    ("returnmap-missing-one", lambda: ReturnMap(damped(), {k: v for k, v in P.items()
                                                            if k != "gamma"}),
     ParameterError, r"missing parameter gamma"),
    ("simulate-unknown", lambda: sim(params={**P, "stiffness": 1.0}),
     ParameterError, r"unknown parameter 'stiffness'"),
    ("simulate-missing", lambda: sim(params={"k1": 1000.0}), ParameterError, r"missing"),
    ("conservative-unknown", lambda: ReturnMap(conservative(), {**P, "Gamma": 1.5}),
     ParameterError, r"unknown parameter 'Gamma'"),
    ("conservative-strict", lambda: conservative().param_vector(P, strict=True),
     ParameterError, r"unknown parameter 'B1'"),
    ("solve-gait-unknown", lambda: solve_gait(damped(), {**P, "K2": 1.0}, Q),
     ParameterError, r"unknown parameter 'K2'"),
    ("edubot-gait-unknown", lambda: edubot_gait(damped(), {**P, "K1": 1500.0}, "dominant"),
     ParameterError, r"unknown parameter 'K1'"),
    ("touchdown-state-unknown", lambda: touchdown_state(damped(), {**P, "k3": 1.0}, -0.59, 0, 0),
     ParameterError, r"unknown parameter 'k3'"),
    ("discover-missing", lambda: discover(damped(), {"k1": 1.0}, Q), ParameterError, r"missing"),
    ("solver-solve-unknown", lambda: solver().solve({**P, "K1": 1.0}, guess()),
     ParameterError, r"unknown parameter 'K1'"),
    ("preset-unknown", lambda: EDUBOT.resolve({"K1": 1.0}), ParameterError, r"'K1'"),
    ("preset-name", lambda: get_preset("edubots"), ParameterError, r"unknown preset"),
    ("slip-unknown", lambda: slip.apex_energy({"mass": 1.0}, 1.0, 1.0),
     ParameterError, r"unknown parameter 'mass'"),
    ("rimless-unknown", lambda: rimless_wheel.fixed_point_post({"Alpha": 0.3}),
     ParameterError, r"unknown parameter 'Alpha'"),
    ("ball-unknown", lambda: bouncing_ball.fold_amplitude({"E": 0.5}),
     ParameterError, r"unknown parameter 'E'"),
    # ------------------------------------------------------------ parameter values
    ("vector-short", lambda: ReturnMap(damped(), PV[:-1]), ModelError, r"expected 10 parameters"),
    ("vector-long", lambda: sim(params=np.append(PV, 1.0)), ModelError,
     r"expected 10 parameters"),
    ("vector-nan", lambda: ReturnMap(damped(), np.where(np.arange(10) == 5, np.nan, PV)),
     ParameterError, r"entry 5 is not finite"),
    ("vector-complex", lambda: ReturnMap(damped(), PV + 0j), ParameterError, r"complex"),
    ("vector-out-of-range", lambda: sim(params=np.where(np.arange(10) == 0, -1.0, PV)),
     ParameterError, r"parameter M = -1.0 is outside its valid range"),
    ("vector-string", lambda: ReturnMap(damped(), "k1=1000"), ModelError,
     r"expected 10 parameters"),
    ("solver-solve-vector-short", lambda: solver().solve(PV[:3], guess()), ModelError,
     r"expected 10 parameters"),
    ("solver-solve-vector-gamma", lambda: solver().solve(np.where(np.arange(10) == 9, 0.5, PV),
                                                         guess()),
     ParameterError, r"gamma = 0.5 is outside"),
    ("value-complex", lambda: sim(params={**P, "k1": 1000 + 1j}), ParameterError,
     r"k1 = \(1000\+1j\) is not a real number"),
    ("value-bool", lambda: sim(params={**P, "B1": True}), ParameterError,
     r"B1 = True is not a real number"),
    ("value-nan", lambda: sim(params={**P, "w": math.nan}), ParameterError, r"w = nan"),
    # time scales: the parameter sets that hung (issue 12, item 6)
    ("stiff-J", lambda: sim(params={**P, "J": 1e-9}), ParameterError,
     r"too stiff.*roll sqrt\(J / \(gamma k w\^2\)\).*J = 1e-09"),
    ("stiff-J-1e-12", lambda: ReturnMap(damped(), {**P, "J": 1e-12}), ParameterError,
     r"too stiff.*J = 1e-12"),
    ("stiff-k1-1e12", lambda: solve_gait(damped(), {**P, "k1": 1e12}, Q), ParameterError,
     r"too stiff.*heave sqrt\(M / \(gamma k\)\).*k1 = 1e\+12"),
    ("stiff-k1-k2-1e308", lambda: edubot_gait(damped(), {**P, "k1": 1e308, "k2": 1e308},
                                              "dominant"),
     ParameterError, r"too stiff.*k2 = 1e\+308"),
    ("stiff-gamma-1e300", lambda: sim(params={**P, "gamma": 1e300}), ParameterError,
     r"too stiff.*gamma = 1e\+300"),
    ("stiff-conservative-k", lambda: ReturnMap(conservative(), {**P, "k2": 1e9}),
     ParameterError, r"too stiff.*heave sqrt\(M / \(k\)\).*k2 = 1e\+09"),
    ("stiff-damper", lambda: sim(params={**P, "B2": 1e5}), ParameterError,
     r"heave damping M / B.*B2 = 100000"),
    ("stiff-gravity", lambda: sim(params={**P, "g": 1e6}), ParameterError,
     r"fall sqrt\(l0 / g\).*g = 1e\+06"),
    ("stiff-vector", lambda: solver().solve(np.where(np.arange(10) == 1, 1e-9, PV), guess()),
     ParameterError, r"too stiff.*J = 1e-09"),
    # ----------------------------------------------------------- return-map states
    ("evaluate-rolled-over", lambda: rmap().evaluate([-0.59, 3.0, 0]), StateError,
     r"past its terminal condition roll_over"),
    ("evaluate-rolled-over-neg", lambda: rmap().evaluate([-0.59, -1.6, 0]), StateError,
     r"roll_over"),
    ("evaluate-short", lambda: rmap().evaluate([-0.59, 0.02]), StateError,
     r"section state q must be 3 finite numbers \(hd, th, thd\)"),
    ("evaluate-long", lambda: rmap().evaluate([-0.59, 0.02, 0, 0]), StateError,
     r"3 finite numbers"),
    ("evaluate-scalar", lambda: rmap().evaluate(-0.59), StateError, r"shape \(\)"),
    ("evaluate-complex", lambda: rmap().evaluate([-0.59 + 1j, 0.02, 0]), StateError,
     r"complex shape"),
    ("evaluate-nan", lambda: rmap().evaluate([math.nan, 0.02, 0]), StateError,
     r"entry 0 is not finite"),
    ("evaluate-inf", lambda: rmap().evaluate([-0.59, 0.02, math.inf]), StateError,
     r"entry 2 is not finite"),
    ("evaluate-strings", lambda: rmap().evaluate(["a", "b", "c"]), StateError,
     r"3 finite numbers"),
    ("evaluate-nested", lambda: rmap().evaluate([[-0.59, 0.02, 0]]), StateError,
     r"shape \(1, 3\)"),
    ("evaluate-bools", lambda: rmap().evaluate([True, False, True]), StateError, r"boolean"),
    ("evaluate-none", lambda: rmap().evaluate(None), StateError, r"3 finite numbers"),
    ("evaluate-crossings-float", lambda: rmap().evaluate(Q, crossings=1.5), OptionError,
     r"ReturnMap.evaluate.crossings = 1.5 is invalid: must be an integer >= 1"),
    ("evaluate-crossings-zero", lambda: rmap().evaluate(Q, crossings=0), OptionError,
     r"crossings = 0"),
    ("evaluate-crossings-neg", lambda: rmap().evaluate(Q, crossings=-2), OptionError,
     r"crossings = -2"),
    ("evaluate-crossings-bool", lambda: rmap().evaluate(Q, crossings=True), OptionError,
     r"crossings = True"),
    ("evaluate-crossings-str", lambda: rmap().evaluate(Q, crossings="2"), OptionError,
     r"crossings = '2'"),
    ("call-short", lambda: rmap()([0.1]), StateError, r"3 finite numbers"),
    ("jacobian-step-zero", lambda: rmap().jacobian_fd(Q, step=0), OptionError,
     r"jacobian_fd.step = 0 is invalid: must be a number > 0 and <= 0.1"),
    ("jacobian-step-neg", lambda: rmap().jacobian_fd(Q, step=-1e-6), OptionError, r"step"),
    ("jacobian-step-nan", lambda: rmap().jacobian_fd(Q, step=math.nan), OptionError, r"step"),
    ("jacobian-step-large", lambda: rmap().jacobian_fd(Q, step=1.0), OptionError, r"<= 0.1"),
    ("jacobian-short", lambda: rmap().jacobian_fd([0, 0]), StateError, r"3 finite numbers"),
    ("iterate-negative", lambda: rmap().iterate(Q, n=-1), OptionError,
     r"ReturnMap.iterate.n = -1 is invalid: must be an integer >= 0"),
    ("iterate-float", lambda: rmap().iterate(Q, n=2.5), OptionError, r"n = 2.5"),
    ("iterate-nan", lambda: rmap().iterate([math.nan, 0, 0], 3), StateError, r"not finite"),
    ("iterate-rolled-over", lambda: rmap().iterate([-0.59, 2.0, 0], 2), StateError,
     r"roll_over"),
    ("lift-short", lambda: rmap().lift([1.0, 2.0]), StateError, r"3 finite numbers"),
    ("chart-short", lambda: rmap().chart([1.0, 2.0, 3.0]), StateError,
     r"state x must be 4 finite numbers \(h, hd, th, thd\)"),
    ("returnmap-mirrored", lambda: ReturnMap(damped(), P, mirrored="yes"), OptionError,
     r"mirrored = 'yes'"),
    ("returnmap-options", lambda: ReturnMap(damped(), P, options={"t_max": 1.0}), OptionError,
     r"must be SimOptions"),
    # -------------------------------------------------------------- touchdown states
    ("touchdown-hd-positive", lambda: touchdown_state(damped(), P, 0.5, 0.0, 0.0), StateError,
     r"not a touchdown.*landing leg compressing"),
    ("touchdown-graze", lambda: touchdown_state(damped(), P, 0.0, 0.0, 0.0), StateError,
     r"not a touchdown"),
    ("touchdown-rolling-up", lambda: touchdown_state(damped(), P, -0.1, 0.1, -8.0), StateError,
     r"not a touchdown"),
    ("touchdown-rolled-over", lambda: touchdown_state(damped(), P, -0.59, 2.0, 0.0), StateError,
     r"roll_over"),
    ("touchdown-nan", lambda: touchdown_state(damped(), P, math.nan, 0.0, 0.0), StateError,
     r"not finite"),
    ("touchdown-complex", lambda: touchdown_state(damped(), P, -0.59j, 0.0, 0.0), StateError,
     r"complex"),
    ("touchdown-vector-hd", lambda: touchdown_state(damped(), P, [-0.59, -0.3], 0.0, 0.0),
     StateError, r"3 finite numbers"),
    ("hd-at-energy-nan", lambda: hd_at_energy(conservative(), P, 0.0, 0.0, math.nan),
     OptionError, r"hd_at_energy.energy = nan"),
    ("hd-at-energy-inf", lambda: hd_at_energy(conservative(), P, 0.0, 0.0, math.inf),
     OptionError, r"energy = inf"),
    ("hd-at-energy-complex", lambda: hd_at_energy(conservative(), P, 0.0, 0.0, 4 + 0j),
     OptionError, r"energy"),
    ("hd-at-energy-rolled", lambda: hd_at_energy(conservative(), P, 2.0, 0.0, 4.0),
     OptionError, r"hd_at_energy.th = 2.0"),
    ("hd-at-energy-low", lambda: hd_at_energy(conservative(), P, 0.0, 0.0, 0.1),
     StateError, r"below the potential"),
    ("static-equilibrium-missing", lambda: static_equilibrium({"k1": 1000.0}), ParameterError,
     r"static_equilibrium: missing parameters M, g, w, l0, k2"),
    ("static-equilibrium-nan", lambda: static_equilibrium({**P, "k2": math.nan}),
     ParameterError, r"k2 = nan"),
    ("default-energy-missing", lambda: default_energy({}), ParameterError, r"missing"),
    ("default-energy-vector", lambda: default_energy(PV), ParameterError, r"give a mapping"),
    # ----------------------------------------------------------------- simulations
    ("simulate-scalar", lambda: sim(x0=0.1), StateError, r"initial state must be 4 finite"),
    ("simulate-complex", lambda: sim(x0=[0.1 + 0j, 0, 0, 0]), StateError, r"complex"),
    ("simulate-rolled-over", lambda: sim(x0=[0.12, 0.0, 3.0, 0.0]), StateError,
     r"past its terminal condition roll_over"),
    ("simulate-below-ground", lambda: sim(x0=[-0.1, 0.0, 0.0, 0.0]), StateError,
     r"body_ground"),
    ("simulate-crossings-float", lambda: sim(section_crossings=1.5), OptionError,
     r"section_crossings = 1.5"),
    ("simulate-crossings-bool", lambda: sim(section_crossings=True), OptionError,
     r"section_crossings = True"),
    ("simulate-t0-nan", lambda: sim(t0=math.nan), OptionError, r"simulate.t0 = nan"),
    ("simoptions-evaluations", lambda: SimOptions(max_evaluations=0), OptionError,
     r"SimOptions.max_evaluations = 0"),
    ("simoptions-evaluations-float", lambda: SimOptions(max_evaluations=1e6), OptionError,
     r"must be an integer"),
    ("simoptions-wall", lambda: SimOptions(max_wall_time=0.0), OptionError,
     r"SimOptions.max_wall_time = 0.0"),
    ("simoptions-wall-nan", lambda: SimOptions(max_wall_time=math.nan), OptionError,
     r"max_wall_time = nan"),
    # ------------------------------------------------------------------ gait solves
    ("solver-nodes-float", lambda: GaitSolver(damped(), WORD, nodes=[1.5] * 6), ModelError,
     r"nodes must give an integer >= 1"),
    ("solver-nodes-length", lambda: GaitSolver(damped(), WORD, nodes=[1, 1]), ModelError,
     r"each of the 6 segments"),
    ("solver-energy-output", lambda: GaitSolver(damped(), WORD, energy="Energy"), ModelError,
     r"energy output 'Energy'"),
    ("solver-word", lambda: GaitSolver(damped(), "TD1 LO1"), ModelError, r"LO1"),
    ("simulate-progress", lambda: sim(progress=3), OptionError, r"progress = 3"),
    ("solveoptions-wall", lambda: SolveOptions(max_wall_time=0), OptionError,
     r"SolveOptions.max_wall_time = 0"),
    ("solveoptions-wall-neg", lambda: SolveOptions(max_wall_time=-1.0), OptionError,
     r"max_wall_time"),
    ("solver-guess-short", lambda: solver().solve(P, np.zeros(3)), ModelError, r"guess must be"),
    ("solver-guess-nan", lambda: solver().solve(P, np.full(solver().bvp.layout.size, np.nan)),
     ModelError, r"not finite"),
    ("solver-energy-nan", lambda: solver().solve(P, guess(), energy=math.nan), OptionError,
     r"GaitSolver.solve.energy = nan"),
    ("solver-verify", lambda: solver().solve(P, guess(), verify="yes"), OptionError,
     r"verify = 'yes'"),
    ("solve-gait-nan", lambda: solve_gait(damped(), P, [math.nan, 0, 0]), StateError,
     r"solve_gait: section state q"),
    ("solve-gait-short", lambda: solve_gait(damped(), P, [-0.3]), StateError,
     r"3 finite numbers"),
    ("solve-gait-settle-neg", lambda: solve_gait(damped(), P, Q, settle=-1), OptionError,
     r"solve_gait.settle = -1"),
    ("solve-gait-settle-float", lambda: solve_gait(damped(), P, Q, settle=1.5), OptionError,
     r"settle = 1.5"),
    ("solve-gait-energy-nan", lambda: solve_gait(conservative(), P, Q, energy=math.nan),
     OptionError, r"solve_gait.energy = nan"),
    ("discover-settle-neg", lambda: discover(damped(), P, Q, settle=-3), OptionError,
     r"discover.settle = -3"),
    ("edubot-gait-energy-nan", lambda: edubot_gait(conservative(), P, "dominant",
                                                   energy=math.nan),
     OptionError, r"edubot_gait.energy = nan"),
    ("edubot-gait-energy-complex", lambda: edubot_gait(conservative(), P, "dominant",
                                                       energy=1j),
     OptionError, r"energy = 1j"),
    ("edubot-gait-name", lambda: edubot_gait(damped(), P, "dom"), GaitError, r"gait = 'dom'"),
    ("symmetric-hop-energy-nan", lambda: edubot_symmetric_hop(conservative(),
                                                              {**P, "k2": 1000.0},
                                                              energy=math.nan),
     OptionError, r"edubot_symmetric_hop.energy = nan"),
    ("floquet-without-orbit", lambda: solve_gait(damped(), P, [-4.0, 0.0, 0.0]).floquet(),
     GaitError, r"no Floquet multipliers: the solution has no BVP \(status no_return"),
    # ------------------------------------------------------------ model builders
    ("edubot-model-variant", lambda: edubot_model("dampd"), ModelError, r"variant = 'dampd'"),
    ("edubot-model-liftoff", lambda: edubot_model("damped", liftoff="force"), ModelError,
     r"liftoff = 'force'"),
    ("edubot-model-small-angle", lambda: edubot_model("damped", small_angle="yes"), ModelError,
     r"small_angle = 'yes'"),
    ("ball-branch", lambda: bouncing_ball.period_one_orbit({}, branch=0), OptionError,
     r"branch must be \+1 or -1"),
    ("spiral-omega", lambda: spiral.spiral_multiplier(0.1, 0.0), OptionError,
     r"spiral_multiplier.omega = 0.0"),
    ("spiral-sigma-nan", lambda: spiral.spiral_multiplier(math.nan, 1.0), OptionError,
     r"sigma = nan"),
    ("walker-post-impact-nan", lambda: simplest_walker.post_impact(math.nan, 0.1), StateError,
     r"post_impact.th = nan"),
    ("walker-pre-impact-singular", lambda: simplest_walker.pre_impact_chart(math.pi / 4, 0.1),
     StateError, r"pre_impact_chart.th_plus"),
]


@pytest.mark.parametrize(("call", "error", "pattern"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_input_raises_named_error(call, error, pattern):
    with pytest.raises(error, match=pattern) as info:
        call()
    assert isinstance(info.value, EdubotOptError)


def test_table_covers_the_issue():
    # the issue's 92 bad API calls: the table has at least as many, with unique ids
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids)) and len(ids) >= 92


def test_valid_inputs_still_pass():
    # the validation does not refuse what the models accept
    r = rmap().evaluate(np.array(Q, dtype=np.float32), crossings=np.int64(1))
    assert r.success
    assert rmap().iterate(Q, 0).shape == (1, 3)
    x = touchdown_state(damped(), P, -0.59, 0.0, 0.0)
    assert x[0] == pytest.approx(P["l0"])
    # a state on the section moving away from it runs to its next genuine crossing
    assert rmap().evaluate([-0.15, 0.03, -8.0]).success
    # the conservative model ignores the damped variant's parameters of a shared preset
    assert conservative().param_vector(P).shape == (7,)
    # defaults only where asked for (or documented, as in the other models' helpers)
    assert damped().param_vector(None)[5] == 1000.0
    assert damped().param_vector({"k1": 1200.0}, defaults=True)[5] == 1200.0
    assert slip.apex_energy({}, 1.0, 1.0) > 0
