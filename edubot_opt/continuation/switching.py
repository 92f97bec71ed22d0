"""Branch switching at a period doubling: the period-two orbit next to a located point."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

import casadi as ca
import numpy as np

from edubot_opt.continuation.branch import Branch, SpecialPoint
from edubot_opt.continuation.step import Corrector, State, solution_at
from edubot_opt.core.errors import ModelError
from edubot_opt.orbit.solve import GaitSolution, GaitSolver
from edubot_opt.orbit.transcription import Schedule, choose_nodes, guess_from_simulation
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

__all__ = ["SwitchStatus", "SwitchResult", "switch_period_doubling"]


class SwitchStatus(str, Enum):
    """Outcome of :func:`switch_period_doubling`."""

    FOUND = "found"  #: a period-two orbit distinct from the period-one orbit
    NOT_FOUND = "not_found"  #: no amplitude gave one (``message`` says the last reason)


@dataclass(frozen=True)
class SwitchResult:
    """Outcome of :func:`switch_period_doubling` (``status`` follows ``success``)."""

    success: bool
    message: str
    solution: GaitSolution | None
    param: float
    amplitude: float
    distance: float  #: distance between the two half-stride touchdowns (0 for period one)

    @property
    def status(self) -> SwitchStatus:
        return SwitchStatus.FOUND if self.success else SwitchStatus.NOT_FOUND


def switch_period_doubling(
    branch: Branch,
    special: SpecialPoint,
    amplitudes: tuple[float, ...] = (1e-3, 3e-3, 1e-2, 3e-3, 1e-4),
) -> SwitchResult:
    """Start the period-two branch at a located period doubling.

    The period-two orbit is posed without the mirror shortcut: the event words
    of two half-strides (physical frame), closing periodically. As in AUTO's
    branch switching, the parameter is freed and the component of the section
    state along the eigenvector ``v`` of the multiplier ``-1`` is fixed,
    ``v . (z0 - z0_pd) = a``, which excludes the period-one orbit (where it
    is 0 to first order); the guess is two simulated half-strides from the
    displaced state. A result counts only if its two touchdowns (mirrored)
    differ, i.e. it is not the period-one orbit traversed twice.
    """
    if special.type != "period_doubling" or special.point is None:
        raise ModelError(f"special point of type {special.type!r} is not a period doubling")
    sol = special.point.solution
    if sol is None:
        raise ModelError("the period-doubling point carries no solution (loaded from a file?)")
    system = sol.system
    fl = sol.floquet()
    ev, vecs = np.linalg.eig(fl.jacobian)
    k = int(np.argmin(np.abs(ev + 1.0)))
    v = np.real(vecs[:, k])
    v = v / np.linalg.norm(v)
    sec = system.require_section()
    Dlift = np.asarray(ca.Function("dl", [sec.q, system.p], [ca.jacobian(sec.lift, sec.q)])(
        sol.q0, sol.params))
    vx = Dlift @ v
    vx = vx / np.linalg.norm(vx)
    pname = branch.param
    index = system.np if pname == "energy" else system.parameter_names.index(pname)
    P0 = sol.bvp.nlp_params(sol.params, sol.energy if sol.bvp.energy else None)
    scale = max(abs(float(P0[index])), 1e-12)
    mirrored = sol.bvp.options.closing == "symmetry"
    best_msg = "no period-two orbit found"
    solvers: dict[tuple[str, ...], tuple[GaitSolver, Corrector]] = {}
    for amp in amplitudes:
        for sgn in (1.0, -1.0):
            a = sgn * amp * max(1.0, float(np.max(np.abs(sol.q0))))
            q = sol.q0 + a * v
            P = ReturnMap(system, sol.params, mirrored=False,
                          options=SimOptions(rtol=1e-12, atol=1e-14, t_max=10.0))
            r = P.evaluate(q, crossings=2)
            if not r.success:
                continue
            word = tuple(r.events)
            try:
                schedule = Schedule.from_sequence(system, word, "periodic")
            except ModelError:
                continue
            guess = guess_from_simulation(schedule, r.simulation)
            if word not in solvers:  # one build per word
                tr = replace(sol.bvp.options, closing="periodic")
                nodes = choose_nodes(system, schedule.modes, guess, sol.params, tr,
                                     sol.bvp.energy)
                solver = GaitSolver(system, schedule.events, tr, sol.bvp.energy,
                                    sol.solver.options if sol.solver else None, nodes=nodes)
                solvers[word] = (solver, Corrector(solver, index, scale))
            solver, corr = solvers[word]
            w0 = solver.bvp.pack_guess(guess)
            n = solver.bvp.layout.size
            t = np.zeros(n + 1)
            t[solver.bvp.layout.i_z0] = vx  # fixes vx . z0 at its guessed value
            w_c, mu_c, g, stats = corr.correct(P0, w0, P0[index] / scale, t)
            st = State(solver, index, scale, P0, sol.energy)
            s2 = solution_at(st, w_c, mu_c, g, stats, None)
            mu = mu_c * scale
            if not s2.success:
                best_msg = f"amplitude {a:.3g}: {s2.message}"
                continue
            dist = _half_stride_distance(s2) if mirrored else math.inf
            if dist < 1e-6:
                best_msg = (f"amplitude {a:.3g}: fell back onto the period-one orbit "
                            f"(touchdowns differ by {dist:.2g})")
                continue
            return SwitchResult(True, f"period-two orbit at {pname} = {mu:.10g}", s2, mu, a, dist)
    return SwitchResult(False, best_msg, None, special.param, 0.0, 0.0)


def _half_stride_distance(sol: GaitSolution) -> float:
    """Distance between the first touchdown and the mirrored mid-stride touchdown."""
    system = sol.system
    sec = system.require_section()
    sch = sol.bvp.schedule
    mids = [j for j, tr in enumerate(sch.transitions[1:-1], start=1)
            if (tr.source, tr.name) in sec.transitions]
    if not mids:
        return 0.0
    j = mids[0]
    P = sol.bvp.nlp_params(sol.params, sol.energy if sol.bvp.energy else None)
    x_mid = np.asarray(sol.bvp.ends(sol.w, P)).T[j - 1]
    xs = np.asarray(system.function("symmetry")(x_mid, sol.params)).ravel()
    return float(np.max(np.abs(xs - sol.z0)))
