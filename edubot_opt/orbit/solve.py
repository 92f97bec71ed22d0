"""Solve a gait BVP with IPOPT and check the result independently.

:class:`GaitSolver` builds the NLP of a :class:`~edubot_opt.orbit.transcription.ShootingBVP`
once (model parameters are NLP parameters) and solves it for any parameter
value. Every :class:`GaitSolution` carries

* the IPOPT status and the largest constraint violation (``residual``),
* an error estimate: the distance between the BVP's end state and an
  independent adaptive high-precision simulation of the found orbit,
* an admissibility verdict: each segment re-simulated adaptively must fire its
  scheduled event first, at the scheduled time, with no other guard (or
  terminal condition) crossing and the mode's domain (grounded legs compressed,
  airborne legs not) respected on a dense grid; durations must be positive.

A solution that fails any check has ``success = False`` and a message naming
the segment and the condition; it is never reported as a gait.
"""

from __future__ import annotations

import copy
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from edubot_opt.core import kernels, signals
from edubot_opt.core.cache import FunctionCache
from edubot_opt.core.errors import ModelError, OptionError
from edubot_opt.core.jsonio import to_jsonable
from edubot_opt.core.validate import check_choice, check_number, check_range, check_vector
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.orbit.transcription import ShootingBVP, TranscriptionOptions
from edubot_opt.orbit.verify import guard_firing, segment_states, verify_orbit
from edubot_opt.sim.simulate import SimOptions, compiled, simulate

__all__ = [
    "SolveOptions", "GaitSolver", "GaitSolution", "GaitStatus", "Admissibility",
    "AdmissibilityStatus", "IPOPT_CONVERGED", "ipopt_converged",
]

#: IPOPT return statuses of a converged run: the residual and admissibility
#: checks (or a design's verification) decide from there
IPOPT_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def ipopt_converged(status: str) -> bool:
    """Whether an IPOPT ``return_status`` is one of :data:`IPOPT_CONVERGED`."""
    return str(status) in IPOPT_CONVERGED


class GaitStatus(str, Enum):
    """How a gait solve ended (:attr:`GaitSolution.status`)."""

    SUCCESS = "success"  #: converged, residual within tolerance, admissible
    #: converged, residual within tolerance, admissibility not checked (``verify=False``)
    NOT_VERIFIED = "not_verified"
    IPOPT_FAILED = "ipopt_failed"  #: IPOPT did not converge
    RESIDUAL_TOO_LARGE = "residual_too_large"  #: converged, but the residual exceeds ``tol``
    INADMISSIBLE = "inadmissible"  #: a solved orbit that violates an admissibility condition
    #: declared a failure by its user (e.g. a gait search rejecting the orbit; see ``message``)
    FAILED = "failed"
    #: no BVP posed: the simulation from the seed does not return to the section (the model
    #: falls, or the time limit), so there is no event sequence
    NO_RETURN = "no_return"
    #: no BVP posed: no guess for the sequence from the seed (a scheduled guard never fires,
    #: or the simulated return does not close into a period-one word)
    NO_GUESS = "no_guess"


_GAIT_FOUND = (GaitStatus.SUCCESS, GaitStatus.NOT_VERIFIED)


class AdmissibilityStatus(str, Enum):
    """Outcome of an admissibility check: which condition failed, if any."""

    ADMISSIBLE = "admissible"
    NOT_CHECKED = "not_checked"
    DURATION = "duration"  #: a segment duration at or below ``min_duration``
    GUARD = "guard"  #: an unscheduled guard or terminal condition fires inside a segment
    EARLY_EVENT = "early_event"  #: the scheduled guard fires before the segment's end
    DIRECTION = "direction"  #: a scheduled event crosses its guard against its direction
    DOMAIN = "domain"  #: a domain condition of a mode is violated
    SEQUENCE = "sequence"  #: the adaptive simulation follows another event sequence
    UNFOLDING = "unfolding"  #: the unfolding parameter of a fixed-energy BVP is not zero


@dataclass(frozen=True)
class SolveOptions:
    """Options of :class:`GaitSolver`.

    Attributes
    ----------
    tol
        Largest accepted constraint violation of the converged BVP.
    max_iter
        IPOPT iteration limit.
    print_level
        IPOPT verbosity (0 silent).
    verify_rtol
        Accuracy of the independent adaptive re-integration of the orbit: CVODES
        runs at ``1e-2 verify_rtol`` (at least ``1e-15``), as accurate as DOP853 at
        ``verify_rtol`` (see :mod:`edubot_opt.orbit.verify`).
    domain_tol
        Slack of the domain inequalities (m, for leg compressions).
    min_duration
        Segment durations at or below this (s) make a solution inadmissible.
    dense_points
        Samples per segment for the domain and guard checks.
    hessian
        ``'exact'``, ``'limited-memory'`` or ``'auto'``. A gait BVP is square (as
        many equations as unknowns, no objective), so the Newton step is fixed by
        the constraint Jacobian alone and the Hessian cannot change it: ``'auto'``
        uses exact second derivatives only when the NLP has degrees of freedom.
    unfolding_tol
        Largest accepted unfolding parameter of a fixed-energy BVP; it absorbs
        the integrator's energy drift, so it is of the order of the
        discretisation error, not of rounding.
    max_wall_time
        Work bound: IPOPT's wall-clock limit per solve (s). Gait solves take well
        under a second and the largest period-n BVPs a few seconds; a solve still
        iterating after a minute is lost (it ends as ``IPOPT_FAILED``, the message
        naming the limit and the model's fastest time scale).
    kernel
        How IPOPT evaluates the NLP functions (:mod:`edubot_opt.core.kernels`):
        ``'auto'`` compiled C code when it is in the kernel cache, else the CasADi
        VM while the kernel is built in a background process (later solves switch
        to it); ``'vm'`` always the VM; ``'compiled'`` builds the kernel first if
        needed (waiting for the compiler; :class:`~edubot_opt.core.kernels.KernelError`
        if there is none). Both evaluate the same functions: solutions agree to
        IPOPT's tolerance.
    """

    tol: float = 1e-12
    max_iter: int = 100
    print_level: int = 0
    verify_rtol: float = 1e-13
    domain_tol: float = 1e-9
    min_duration: float = 1e-9
    dense_points: int = 400
    hessian: str = "auto"
    unfolding_tol: float = 1e-8
    max_wall_time: float = 60.0
    kernel: str = "auto"

    def __post_init__(self) -> None:
        o = "SolveOptions"
        check_range(o, "tol", self.tol, 0.0, 1e-3, lower_strict=True)
        check_range(o, "max_iter", self.max_iter, 0, 100_000, integer=True)
        check_range(o, "print_level", self.print_level, 0, 12, integer=True)
        check_range(o, "verify_rtol", self.verify_rtol, 1e-15, 1e-6)
        check_range(o, "domain_tol", self.domain_tol, 0.0, 1.0)
        check_range(o, "min_duration", self.min_duration, 0.0, 1.0)
        check_range(o, "dense_points", self.dense_points, 2, 10**6, integer=True)
        check_range(o, "unfolding_tol", self.unfolding_tol, 0.0, 1.0)
        check_choice(o, "hessian", self.hessian, ("auto", "exact", "limited-memory"))
        check_range(o, "max_wall_time", self.max_wall_time, 0.0, 1e6, lower_strict=True)
        check_choice(o, "kernel", self.kernel, kernels.KERNEL_MODES)


@dataclass(frozen=True)
class Admissibility:
    """Outcome of the admissibility check of a solved orbit.

    Attributes
    ----------
    success, message
        Admissible (or accepted unchecked); otherwise the failed condition, naming
        the segment.
    segment
        Segment of the failure (``None``: the whole orbit, or none).
    error_estimate, segment_errors
        Distance of the BVP's end states from the re-simulation (overall, per segment).
    status
        :class:`AdmissibilityStatus`: the condition that failed.
    guard, margin
        The guard that fired and the violation's size (continuation locates
        grazing from it).
    """

    success: bool
    message: str
    segment: int | None = None
    error_estimate: float = math.nan
    segment_errors: tuple[float, ...] = ()
    status: AdmissibilityStatus = AdmissibilityStatus.ADMISSIBLE
    guard: str | None = None
    margin: float = math.nan

    @property
    def admissible(self) -> bool:
        """Same as :attr:`success`."""
        return self.success

    @property
    def kind(self) -> str:
        """The failed condition as a plain string (``''`` when admissible or not checked)."""
        if self.status in (AdmissibilityStatus.ADMISSIBLE, AdmissibilityStatus.NOT_CHECKED):
            return ""
        return self.status.value


@dataclass
class GaitSolution:
    """A solved (or failed) periodic-orbit BVP.

    Attributes
    ----------
    success
        Converged, residual within tolerance and admissible (or not checked:
        ``GaitStatus.NOT_VERIFIED``).
    status
        :class:`GaitStatus`; a copy made with ``success=False``
        (``dataclasses.replace``) gets ``GaitStatus.FAILED``.
    message
        What happened (names the segment and condition on failure).
    z0, q0
        Section state (pre-event) and its chart coordinates.
    durations, event_times
        Segment durations; times of the scheduled events after ``e_0``.
    period
        Sum of the durations: the whole orbit of :attr:`half_strides` half-strides
        (one half-stride for a mirrored period-one gait).
    residual
        Largest constraint violation.
    error_estimate
        Distance of the BVP end state from an adaptive simulation at ``verify_rtol``.
    bvp
        The BVP; ``None`` when none was posed for the seed (``NO_RETURN``,
        ``NO_GUESS``: then ``sequence``, ``modes``, ``w`` and ``durations`` are empty).
    """

    success: bool
    message: str
    system: HybridSystem
    bvp: ShootingBVP | None
    params: np.ndarray
    w: np.ndarray
    z0: np.ndarray
    q0: np.ndarray
    durations: np.ndarray
    period: float
    residual: float
    error_estimate: float
    admissibility: Admissibility
    ipopt_status: str
    iterations: int
    solve_time: float
    energy: float | None = None
    unfolding: float = 0.0
    _floquet: object = field(default=None, repr=False)
    solver: GaitSolver | None = field(default=None, repr=False)
    status: GaitStatus = GaitStatus.FAILED

    def __post_init__(self) -> None:
        if bool(self.success) != (self.status in _GAIT_FOUND):
            if self.success:
                raise ModelError(f"a GaitSolution with success=True needs a status in "
                                 f"{[s.value for s in _GAIT_FOUND]}, got {self.status.value}")
            self.status = GaitStatus.FAILED

    @property
    def admissible(self) -> bool:
        """The admissibility verdict (:attr:`admissibility` ``.success``)."""
        return self.admissibility.success

    @property
    def sequence(self) -> tuple[str, ...]:
        return () if self.bvp is None else self.bvp.schedule.events

    @property
    def modes(self) -> tuple[str, ...]:
        return () if self.bvp is None else self.bvp.schedule.modes

    @property
    def event_times(self) -> np.ndarray:
        return np.cumsum(self.durations)

    @property
    def half_strides(self) -> int:
        """Section crossings of the orbit after its start: the period ``n`` in half-strides.

        0 for a failure that posed no BVP (``bvp is None``).
        """
        if self.bvp is None:
            return 0
        sec = self.system.require_section()
        return sum((t.source, t.name) in sec.transitions for t in self.bvp.schedule.transitions[1:])

    def touchdowns(self) -> list[dict]:
        """Every section state of the orbit (pre-event, physical frame), the start first.

        Each entry: ``event``, ``mode`` (before the event), ``time`` and the state by name;
        empty for a failure that posed no BVP.
        """
        if self.bvp is None:
            return []
        sec = self.system.require_section()
        sch = self.bvp.schedule
        P = self.bvp.nlp_params(self.params, self.energy if self.bvp.energy else None)
        ends = np.asarray(self.bvp.ends(self.w, P)).T
        times = [0.0, *map(float, self.event_times)]
        out = []
        for j, tr in enumerate(sch.transitions[:-1]):
            if (tr.source, tr.name) in sec.transitions:
                x = self.z0 if j == 0 else ends[j - 1]
                out.append({"event": tr.name, "mode": tr.source, "time": times[j],
                            **{n: float(v) for n, v in zip(self.system.state_names, x,
                                                           strict=True)}})
        return out

    @property
    def converged(self) -> bool:
        """IPOPT converged and the residual is within tolerance (admissible or not)."""
        return ipopt_converged(self.ipopt_status) and self.residual <= self.bvp_tol

    bvp_tol: float = 1e-12

    def touchdown(self) -> dict[str, float]:
        """Section state as a name -> value mapping."""
        return {n: float(v) for n, v in zip(self.system.state_names, self.z0, strict=True)}

    def floquet(self):
        """Floquet multipliers from sensitivities (cached); see :mod:`edubot_opt.orbit.floquet`."""
        if self._floquet is None:
            from edubot_opt.orbit.floquet import floquet_from_solution

            self._floquet = floquet_from_solution(self)
        return self._floquet

    def simulate(self, half_strides: int = 1, options: SimOptions | None = None):
        """Simulate from the section state for ``half_strides`` section crossings."""
        sec = self.system.require_section()
        return simulate(self.system, self.z0, sec.pre_mode, self.params,
                        section_crossings=half_strides,
                        options=options or SimOptions(rtol=1e-12, atol=1e-14, t_max=1e3))

    def to_dict(self, multipliers: bool = True) -> dict:
        """JSON-ready summary (the ``--json`` object of ``edubot-opt fixed-point``)."""
        d = {
            "success": bool(self.success),
            "status": self.status.value,
            "message": self.message,
            "model": self.system.name,
            "parameters": self.system.param_dict(self.params),
            "touchdown": self.touchdown(),
            "section": dict(zip(self.system.require_section().chart_names,
                                map(float, self.q0), strict=True)),
            "sequence": list(self.sequence),
            "modes": list(self.modes),
            "durations": [float(t) for t in self.durations],
            "event_times": [float(t) for t in self.event_times],
            "period": float(self.period),
            "half_strides": int(self.half_strides),
            "touchdowns": self.touchdowns(),
            "residual": float(self.residual),
            "error_estimate": float(self.error_estimate),
            "admissible": bool(self.admissible),
            "ipopt_status": self.ipopt_status,
            "iterations": int(self.iterations),
            "solve_time": float(self.solve_time),
        }
        if self.energy is not None:
            d["energy"] = float(self.energy)
            d["unfolding"] = float(self.unfolding)
        if multipliers and self.success:  # an inadmissible orbit is no gait
            fl = self.floquet()
            d.update(fl.to_dict())
        return d

    def to_json(self, **kw) -> str:
        """Strict JSON (non-finite numbers become ``null``)."""
        return json.dumps(to_jsonable(self.to_dict()), indent=2, allow_nan=False, **kw)

    def report(self, **kw) -> str:
        """Markdown stability report; see :func:`edubot_opt.io.report.stability_report`."""
        from edubot_opt.io.report import stability_report

        return stability_report(self, **kw)

    def _repr_markdown_(self) -> str:
        """Jupyter display: the stability report without the (slow) simulated confirmation."""
        return self.report(confirm=False)

    def plot(self, ax=None):
        """Plot the orbit's states against time (see :mod:`edubot_opt.viz.gait`)."""
        from edubot_opt.viz.gait import plot_gait

        return plot_gait(self, ax=ax)


class GaitSolver:
    """Build a gait BVP's NLP once and solve it for any parameters.

    Parameters
    ----------
    system, sequence, transcription, energy, nodes
        See :class:`~edubot_opt.orbit.transcription.ShootingBVP`.
    options
        :class:`SolveOptions`.

    Attributes
    ----------
    bvp
        The :class:`~edubot_opt.orbit.transcription.ShootingBVP`.
    solver
        The IPOPT solver of the gait NLP (a :class:`~edubot_opt.core.kernels.KernelSolver`:
        called like a CasADi ``nlpsol``; ``solver.kernel`` says whether it runs
        compiled code or the VM).
    ipopt_options
        Options the solver was built with (a copy; for related NLPs on the same BVP).
    cache
        Objects built for this solver by its users, keyed ``(kind, ...)``:
        ``('corrector', ...)`` for the arclength correctors of
        :mod:`edubot_opt.continuation.engine`.
    """

    def __init__(
        self,
        system: HybridSystem,
        sequence: Sequence[str] | str,
        transcription: TranscriptionOptions | None = None,
        energy: str | None = None,
        options: SolveOptions | None = None,
        nodes: Sequence[int] | None = None,
    ) -> None:
        self.system = system
        self.options = options or SolveOptions()
        self.bvp = bvp = ShootingBVP(system, sequence, transcription, energy, nodes)
        self.cache = FunctionCache(f"GaitSolver {bvp.schedule.word}")
        # the mapaccum form of the residual: expanded for the VM it is the same SX graph
        # as bvp.g; compiled, its C code stays small
        nlp = {"x": bvp.unknowns, "p": bvp.params, "f": 0, "g": bvp.compact_g}
        hess = self.options.hessian
        if hess == "auto":
            hess = "limited-memory" if bvp.g.shape[0] == bvp.layout.size else "exact"
        self._ipopt_opts = {
            "expand": True,
            "print_time": False,
            "error_on_fail": False,
            "show_eval_warnings": False,  # IPOPT backs off from NaN trial points by itself
            # no multipliers of the parameters: edubot_opt reads none, and they cost a
            # reverse sweep through the whole flow after every solve
            "calc_lam_p": False,
            "ipopt": {
                "print_level": self.options.print_level,
                "sb": "yes",
                "tol": 1e-12,
                "constr_viol_tol": self.options.tol,
                "hessian_approximation": hess,
                "max_iter": self.options.max_iter,
                "max_wall_time": self.options.max_wall_time,
                "mu_strategy": "adaptive",
                "bound_relax_factor": 0.0,
                # the guess (a simulated orbit, a continuation prediction) is close: the
                # default push of 1e-2 off the duration bounds moved short segments away
                # from it and cost an iteration (4 -> 3 on the dominant EduBot gait)
                "bound_push": 1e-8,
                "bound_frac": 1e-8,
                # f = 0, square: the scaling computed from the constraint Jacobian at x0 cost
                # one more Jacobian evaluation and changed no iterate count; residuals are
                # judged unscaled (constr_viol_tol, SolveOptions.tol) either way
                "nlp_scaling_method": "none",
            },
        }
        self.solver = kernels.nlpsol("gait", nlp, self._ipopt_opts, ("GaitSolver",),
                                     self.options.kernel)
        self.lbx, self.ubx = bvp.bounds()

    @property
    def ipopt_options(self) -> dict:
        """The ``nlpsol`` options of the gait NLP (a deep copy: changing it changes nothing)."""
        return copy.deepcopy(self._ipopt_opts)

    def solve(
        self,
        params: Sequence[float] | Mapping[str, float],
        guess: Sequence[float],
        energy: float | None = None,
        verify: bool | str = True,
    ) -> GaitSolution:
        """Solve from the decision-vector ``guess`` (e.g. ``bvp.guess_from_simulation``).

        ``verify``: ``True`` (independent adaptive re-simulation), ``'fast'``
        (fine-grid check, see :func:`check_admissibility_fast`) or ``False``.
        """
        p = self.system.param_vector(params)
        if energy is not None:
            energy = check_number("GaitSolver.solve", "energy", energy)
        if verify not in (True, False, "fast"):
            raise OptionError(f"GaitSolver.solve.verify = {verify!r} is invalid: must be True, "
                              "False or 'fast'")
        P = self.bvp.nlp_params(p, energy)
        guess = check_vector("GaitSolver.solve", "guess", guess, self.bvp.layout.size,
                             error=ModelError)
        t0 = time.perf_counter()
        sol = self.solver(x0=guess, p=P, lbx=self.lbx, ubx=self.ubx, lbg=0, ubg=0)
        signals.check()  # IPOPT may have swallowed a Ctrl-C
        elapsed = time.perf_counter() - t0
        stats = self.solver.stats()
        w = np.asarray(sol["x"]).ravel()
        g = np.asarray(sol["g"]).ravel()
        return self.finish(p, P, w, g, stats, elapsed, energy, verify)

    def finish(self, p, P, w, g, stats, elapsed, energy, verify) -> GaitSolution:
        """Check an IPOPT result of this BVP and make it a :class:`GaitSolution`.

        Parameters
        ----------
        p, P
            Model parameters and NLP parameters of the solve.
        w, g
            Decision vector and constraint values IPOPT returned (for another NLP
            on the same BVP, e.g. a continuation corrector, its BVP part).
        stats
            ``solver.stats()`` (``return_status``, ``iter_count``).
        elapsed
            Wall-clock seconds of the solve.
        energy
            Energy target of a fixed-energy BVP (else ``None``).
        verify
            As in :meth:`solve`.
        """
        bvp, opt = self.bvp, self.options
        parts = bvp.unpack(w)
        resid = float(np.max(np.abs(g))) if len(g) else 0.0
        status = str(stats.get("return_status", "unknown"))
        iters = int(stats.get("iter_count", -1))
        chart = self.system.function("chart")
        q0 = np.asarray(chart(parts["z0"], p)).ravel()
        unchecked = AdmissibilityStatus.NOT_CHECKED
        if not ipopt_converged(status):
            worst = int(np.argmax(np.abs(g))) if len(g) else 0
            msg = (f"IPOPT did not converge ({status}, {iters} iterations); largest violation "
                   f"{resid:.3g} in {bvp.g_labels[worst]}")
            if status == "Maximum_WallTime_Exceeded":
                fast = self.system.fastest_time_scale(p)
                msg += (f"; stopped at the work bound SolveOptions.max_wall_time = "
                        f"{opt.max_wall_time:g} s" + (f" ({fast})" if fast else ""))
            adm = Admissibility(False, "not checked: not converged", status=unchecked)
            verdict = GaitStatus.IPOPT_FAILED
        elif resid > opt.tol:
            worst = int(np.argmax(np.abs(g)))
            msg = f"constraint violation {resid:.3g} > {opt.tol:g} in {bvp.g_labels[worst]}"
            adm = Admissibility(False, "not checked: residual too large", status=unchecked)
            verdict = GaitStatus.RESIDUAL_TOO_LARGE
        else:
            if verify == "fast":
                adm = check_admissibility_fast(self.system, bvp, w, p, opt)
            elif verify:
                adm = check_admissibility(self.system, bvp, w, p, opt)
            else:
                adm = Admissibility(True, "not checked (verify=False)", status=unchecked)
            if not adm.success:
                verdict = GaitStatus.INADMISSIBLE
            elif adm.status is unchecked:
                verdict = GaitStatus.NOT_VERIFIED
            else:
                verdict = GaitStatus.SUCCESS
            msg = "converged and admissible" if adm.success else f"inadmissible: {adm.message}"
        return GaitSolution(
            success=verdict in _GAIT_FOUND, status=verdict, message=msg, system=self.system,
            bvp=bvp, params=p, w=w,
            z0=parts["z0"], q0=q0, durations=parts["T"], period=float(np.sum(parts["T"])),
            residual=resid, error_estimate=adm.error_estimate, admissibility=adm,
            ipopt_status=status, iterations=iters, solve_time=elapsed,
            energy=energy, unfolding=parts["lam"], bvp_tol=opt.tol, solver=self,
        )


def segment_margins(system: HybridSystem, bvp: ShootingBVP, w, p, j: int, opt: SolveOptions):
    """Dense re-simulation of segment ``j`` and its admissibility margins.

    Returns ``(xs, margins, domain_min)``: ``margins[name]`` is the largest value
    of ``direction * guard`` over the segment (the scheduled guard without its
    final crossing), so a guard fires inside the segment iff its margin is
    ``> 0``; ``domain_min`` is the smallest domain expression (``< 0`` violates).
    Margins are smooth in the parameters, which lets continuation locate grazing.
    """
    parts = bvp.unpack(w)
    m = bvp.schedule.modes[j]
    tr = bvp.schedule.transitions[j + 1]
    Tj = float(parts["T"][j])
    c = compiled(system, m)
    c.guards.set(1, p)
    try:
        xs = segment_states(system, m, parts["X"][j][0], max(Tj, 0.0), p, opt.dense_points,
                            opt.verify_rtol)
    except ArithmeticError as exc:
        raise ArithmeticError(f"segment {j} ({m}): re-simulation failed: {exc}") from None
    G = np.array([np.array(c.guards(x, None)) for x in xs])
    names = [t.name for t in c.transitions] + [t.name for t in c.terminals]
    margins = {}
    for k, d in enumerate(c.directions):
        vals = d * G[:, k]
        if abs(vals[0]) <= opt.domain_tol:
            # a guard starting on zero and moving in its direction (a self-transition
            # with the identity reset, e.g. the spiral's section) cannot fire before
            # it has been back on its non-firing side
            back = np.nonzero(vals[1:] <= 0)[0]
            first = back[0] + 1 if len(back) else len(vals)
            vals = np.concatenate([vals[:1], np.minimum(vals[1:first], 0.0), vals[first:]])
        if names[k] == tr.name:
            # the scheduled guard must stay on its side until the end; the values just
            # after the start are excluded when it starts on zero (it cannot fire there)
            vals = vals[1:-2] if len(vals) > 3 else vals[:0]
        else:
            # a guard starting on zero and moving away (just fired) is not a crossing
            vals = vals[1:]
        margins[names[k]] = float(np.max(vals)) if len(vals) else -math.inf
    dom = system.function("domain", m)
    dmin = math.inf
    if dom.nnz_out(0):
        dmin = float(np.min(np.asarray(dom.map(len(xs))(xs.T, p))))
    return xs, margins, dmin


def check_admissibility_fast(
    system: HybridSystem, bvp: ShootingBVP, w, p, opt: SolveOptions
) -> Admissibility:
    """Admissibility from one CasADi evaluation of the orbit on a fine RK grid.

    The same conditions as :func:`check_admissibility` (durations, guards,
    domains, unfolding), sampled at the steps of a flow with four times the
    BVP's steps; the error estimate is the step-doubling difference between
    that flow and the BVP's at each segment end. Used along continuation
    branches, with the full adaptive check at intervals.
    """
    sch = bvp.schedule
    parts = bvp.unpack(w)
    T = parts["T"]
    P = bvp.nlp_params(p, 0.0 if bvp.energy else None)
    samples = bvp.sample(w, P)
    ends = np.asarray(bvp.ends(w, P)).T
    errs = []
    z0 = parts["z0"]

    def wrong_direction(k: int) -> Admissibility | None:
        """Every scheduled event must cross its guard in its direction."""
        tr = sch.transitions[k]
        xm = z0 if k == 0 else ends[k - 1]
        rate = float(np.asarray(system.function("guard_rates", tr.source)(xm, p)).ravel()[
            [t.name for t in system.transitions_from(tr.source)].index(tr.name)])
        if tr.direction * rate > 0:
            return None
        return Admissibility(False, f"event {k} ({tr.name}) crosses its guard against its "
                             f"direction (rate {rate:.3g})", max(k - 1, 0),
                             status=AdmissibilityStatus.DIRECTION, guard=tr.name,
                             margin=tr.direction * rate)

    if (bad := wrong_direction(0)) is not None:
        return bad
    for j, m in enumerate(sch.modes):
        tr = sch.transitions[j + 1]
        if T[j] <= opt.min_duration:
            return Admissibility(False, f"segment {j} ({m}) has duration {T[j]:.3g} s <= "
                                 f"{opt.min_duration:g} s before {tr.name}", j,
                                 status=AdmissibilityStatus.DURATION, margin=float(T[j]))
        X, G, D = samples[j].X, samples[j].G, samples[j].D
        names = [t.name for t in system.transitions_from(m)] + [t.name for t in system.terminals]
        for k, name in enumerate(names):
            # the final crossing of the scheduled guard is its event
            hit = guard_firing(G[k], name == tr.name, opt.domain_tol)
            if hit is not None:
                val = hit[1]
                what = "its scheduled event" if name == tr.name else "unscheduled guard"
                return Admissibility(False, f"segment {j} ({m}): {what} {name} fires inside "
                                     f"the segment (margin {val:.3g})", j,
                                     status=(AdmissibilityStatus.EARLY_EVENT if name == tr.name
                                             else AdmissibilityStatus.GUARD),
                                     guard=name, margin=val)
        if D.size and np.min(D) < -opt.domain_tol:
            return Admissibility(False, f"segment {j} ({m}): domain condition violated "
                                 f"({np.min(D):.3g}; e.g. a grounded leg extended)", j,
                                 status=AdmissibilityStatus.DOMAIN, margin=float(np.min(D)))
        if (bad := wrong_direction(j + 1)) is not None:
            return bad
        errs.append(float(np.max(np.abs(X[:, -1] - ends[j]))))
    lam = parts["lam"]
    if abs(lam) > opt.unfolding_tol:
        return Admissibility(False, f"unfolding parameter {lam:.3g} is not zero "
                             f"(> {opt.unfolding_tol:g}): not an orbit of the conservative flow",
                             None, math.nan, tuple(errs), status=AdmissibilityStatus.UNFOLDING)
    return Admissibility(True, "all segments admissible (fine-grid check)", None,
                         float(max(errs)), tuple(errs))


def check_admissibility(
    system: HybridSystem, bvp: ShootingBVP, w, p, opt: SolveOptions
) -> Admissibility:
    """Admissibility and error estimate against an independent adaptive integration.

    First the fine-grid check of :func:`check_admissibility_fast` (durations,
    every guard and terminal condition, domains, unfolding parameter); then the
    orbit is integrated from ``z0`` through the scheduled resets by an adaptive
    multistep method at ``verify_rtol`` (:func:`edubot_opt.orbit.verify.verify_orbit`):
    it must follow the schedule (no other guard firing, each scheduled guard
    crossed in its direction at its segment's end) within the modes' domains,
    and the distance between its segment ends and the BVP's is the error estimate.
    """
    fast = check_admissibility_fast(system, bvp, w, p, opt)
    if not fast.success:
        return fast
    return verify_orbit(system, bvp, w, p, opt, fast.segment_errors)
