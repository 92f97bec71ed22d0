"""Pseudo-arclength continuation of gait BVPs, with bifurcation and sequence-change events.

:func:`continue_gait` follows a solved :class:`~edubot_opt.orbit.solve.GaitSolution`
in one named parameter ``mu``. Each step is a predictor along the tangent, the
arclength corrector (:mod:`edubot_opt.continuation.step`), step control
(the next step from the angle between consecutive tangents, at most
``grow`` times longer after an easy step, the parameter change bounded by
``dmu_max``; shrink on failure, refine the mesh when the orbit is no longer
resolved) and event handling: between accepted points the test
functions are monitored and sign changes located
(:mod:`edubot_opt.continuation.locate`); when a step fails because the
schedule stops being admissible, the BVP is re-posed in the new sequence
beyond it (:mod:`edubot_opt.continuation.sequence`); where none continues,
the branch ends with the typed end (``nonsmooth_fold``, whose partner branch
is continued back from the point and stored in ``Branch.partners``,
``return_map_discontinuity`` or ``no_orbit_beyond``). Natural-parameter
continuation (``method='natural'``) is the fallback.

Only converged, admissible points enter a branch. The results and options
live in :mod:`edubot_opt.continuation.branch`; this module keeps importing
them for callers of ``edubot_opt.continuation.engine``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from edubot_opt.continuation.branch import (
    Branch,
    BranchPoint,
    BranchStatus,
    ContinuationOptions,
    SpecialPoint,
)
from edubot_opt.continuation.locate import detect
from edubot_opt.continuation.sequence import (
    SequenceChange,
    SequenceEnd,
    change_sequence,
    reposed_words,
)
from edubot_opt.continuation.step import (
    State,
    accurate,
    make_point,
    natural,
    orbit_measures,
    remesh,
    solution_at,
)
from edubot_opt.continuation.switching import SwitchResult, switch_period_doubling
from edubot_opt.core import signals
from edubot_opt.core.errors import ModelError
from edubot_opt.orbit.solve import GaitSolution, GaitSolver, ipopt_converged

__all__ = ["ContinuationOptions", "BranchPoint", "SpecialPoint", "Branch", "BranchStatus",
           "continue_gait", "new_branch", "reposed_words", "orbit_measures",
           "switch_period_doubling", "SwitchResult"]

#: branch status of each end of a sequence change
_END_STATUS = {
    SequenceEnd.NONSMOOTH_FOLD: BranchStatus.NONSMOOTH_FOLD,
    SequenceEnd.RETURN_MAP_DISCONTINUITY: BranchStatus.RETURN_MAP_DISCONTINUITY,
    SequenceEnd.NO_ORBIT_BEYOND: BranchStatus.NO_ORBIT_BEYOND,
    SequenceEnd.NOT_LOCATED: BranchStatus.ENDED,
}
#: the partner branch of a nonsmooth fold: at most this many points, over this span of the
#: scaled parameter (evidence that the branches meet, not a full branch)
PARTNER_POINTS = 12
PARTNER_SPAN = 0.02


class _Run:
    """One continuation between its steps.

    Holds the branch, the state of the current sequence (solver, corrector),
    the current point ``(w, mu_s)`` with its tangent ``t``, the step size
    ``ds`` and the counters of the step control. :meth:`step` is one
    predictor-corrector step with its step control and events; a step that
    ends the branch sets ``done`` (with the branch's status and message).
    """

    def __init__(self, solution: GaitSolution, param: str, to: float | None,
                 opt: ContinuationOptions, branch: Branch | None,
                 progress: Callable[[float], None] | None,
                 on_point: Callable[[Branch], None] | None) -> None:
        if not solution.success:
            raise ModelError(f"continuation needs a successful start point: {solution.message}")
        system, bvp = solution.system, solution.bvp
        if param == "energy":
            if bvp.energy is None:
                raise ModelError("param='energy' needs a gait posed at fixed energy")
            index = system.np
        else:
            system.parameter(param)  # raises ParameterError for unknown names
            index = system.parameter_names.index(param)
        base_P = bvp.nlp_params(solution.params, solution.energy if bvp.energy else None)
        mu0 = float(base_P[index])
        if branch is not None and branch.points:
            if abs(branch.points[-1].param - mu0) > 1e-9 * max(1.0, abs(mu0)) or np.max(
                    np.abs(branch.points[-1].z0 - solution.z0)) > 1e-8:
                raise ModelError("to resume a branch, start from (a re-solve of) its last point")
            # keep the arclength metric of the original run
            scale = opt.scale or max(abs(branch.points[0].param), 1e-12)
        else:
            scale = opt.scale or max(abs(mu0), 1e-12)
        solver = solution.solver or GaitSolver(system, bvp.schedule.events, bvp.options,
                                               bvp.energy, nodes=bvp.layout.nodes)
        self.st = State(solver, index, scale, base_P, solution.energy)
        self.param, self.to, self.opt = param, to, opt
        self.scale = scale
        self.max_nodes = bvp.options.max_nodes
        self.progress, self.on_point = progress, on_point
        self.branch = self._open_branch(solution, branch)
        self.direction = 1.0 if to is None or to >= mu0 else -1.0
        self._start_tangent(solution, mu0, bvp.layout.size)
        self.ds = opt.ds
        self.step_taken = opt.ds  # the arclength of the last predictor step
        self.n_changes = sum(1 for s in self.branch.special_points
                             if s.type == "sequence_change" and s.info.get("continued"))
        self.remeshed_at: float | None = None  # parameter value of the last refinement
        self.done = False

    # ------------------------------------------------------------- set-up
    def _open_branch(self, solution: GaitSolution, branch: Branch | None) -> Branch:
        """A new branch for ``solution``, or ``branch`` reopened for resuming."""
        opt = self.opt
        if branch is None:
            return new_branch(solution, self.param, self.to, opt)
        branch.target = self.to
        branch.options = opt
        branch.special_points = [s for s in branch.special_points if s.type != "end"]
        return branch

    def _start_tangent(self, solution: GaitSolution, mu0: float, size: int) -> None:
        """Tangent at the start, towards ``to`` (or along the resumed branch)."""
        branch = self.branch
        prev_t = np.zeros(size + 1)
        prev_t[-1] = self.direction
        last = branch.points[-1] if branch.points else None
        resumed_dir = False
        if last is not None and last.tangent is not None and last.tangent.shape == prev_t.shape:
            prev_t = np.asarray(last.tangent, float)  # resume in the direction of travel
            resumed_dir = True
        self.w, self.mu_s = solution.w.copy(), mu0 / self.scale
        self.t = self.st.corr.tangent(self.w, self.mu_s, self.st.base_P, prev_t)
        if not resumed_dir and self.t[-1] * self.direction < 0:
            self.t = -self.t
        if not branch.points:
            branch.points.append(make_point(solution, mu0, self.t, self.opt))
        else:
            branch.points[-1].solution = solution
        self.pt = branch.points[-1]

    # --------------------------------------------------------------- steps
    def target_reached(self) -> bool:
        return self.to is not None and (
            (self.to - self.branch.points[-1].param) * self.direction <= self.opt.locate_tol)

    def step(self) -> None:
        """One step: predictor, corrector, step control, events."""
        w_new, mu_new, g, stats = self.predict_correct()
        opt, to = self.opt, self.to
        full = opt.full_check_every == 0 or len(self.branch.points) % opt.full_check_every == 0 or (
            to is not None and abs(mu_new * self.scale - to) <= opt.locate_tol)
        sol = solution_at(self.st, w_new, mu_new, g, stats, None if full else opt)
        if sol.success and not accurate(sol, opt):
            self.refine(mu_new)
        elif sol.success:
            self.advance(sol, w_new, mu_new, stats)
        elif self.sequence_failure(sol):
            self.change_sequence(sol)
        else:
            self.shrink(sol)

    def predict_correct(self):
        """Predictor along the tangent (or in ``mu``) and corrector: ``(w, mu_s, g, stats)``."""
        st, opt, to, scale = self.st, self.opt, self.to, self.scale
        if opt.method == "natural":
            mu_cur = self.pt.param
            dmu = self.direction * min(self.ds, opt.dmu_max) * scale
            if to is not None and (mu_cur + dmu - to) * self.direction > 0:
                dmu = to - mu_cur
            return natural(st, self.w, (mu_cur + dmu) / scale)
        w, mu_s, t = self.w, self.mu_s, self.t
        step = self.ds
        if t[-1] != 0:  # the parameter moves by at most dmu_max (scaled)
            step = min(step, opt.dmu_max / abs(t[-1]))
        clipped = False
        if to is not None and t[-1] != 0:
            s_to = (to / scale - mu_s) / t[-1]
            if 0 < s_to < step:
                step, clipped = s_to, True
        self.step_taken = step
        w_pred, mu_pred = w + step * t[:-1], mu_s + step * t[-1]
        if clipped:  # last step: pin the parameter on the target
            t_arc = np.append(np.zeros(len(w)), 1.0)
            return st.corr.correct(st.base_P, w_pred, to / scale, t_arc)
        return st.corr.correct(st.base_P, w_pred, mu_pred, t)

    def accept(self, sol: GaitSolution, mu_val: float, tan) -> None:
        """Append ``sol`` to the branch (after locating events since the last point)."""
        branch = self.branch
        newp = make_point(sol, mu_val, tan, self.opt)
        if self.opt.detect:
            detect(branch, self.st, branch.points[-1], newp, self.opt)
        branch.points.append(newp)
        if self.progress is not None:
            self.progress(mu_val)
        if self.on_point is not None:
            self.on_point(branch)
        self.pt = newp

    def advance(self, sol: GaitSolution, w_new, mu_new: float, stats) -> None:
        """Accept a successful step unless it turns sharply; adapt the next step.

        The angle between the tangents at the two points is the turn of the branch
        over the step (``ContinuationOptions.max_angle``): the next step is scaled by
        ``0.9 max_angle / angle``, at most by ``grow`` and only after an easy step;
        a step turning by more than ``2 max_angle`` (or by 60 degrees without angle
        control: a jump between branches?) is rejected and redone shorter.
        """
        opt = self.opt
        t_new = self.st.corr.tangent(w_new, mu_new, self.st.base_P, self.t)
        cos = float(np.clip(t_new @ self.t, -1.0, 1.0))
        angle = math.acos(cos)
        too_far = cos < 0.5 or (opt.method == "arclength" and opt.max_angle > 0
                                and angle > 2 * opt.max_angle)
        if too_far and self.ds > opt.ds_min:
            ds, factor = self.ds, opt.shrink
            if opt.method == "arclength" and opt.max_angle > 0:
                # from the step taken (dmu_max or the target may have shortened it)
                ds, factor = min(ds, self.step_taken), min(factor, 0.9 * opt.max_angle / angle)
            self.ds = max(ds * factor, opt.ds_min)
            return
        self.accept(sol, mu_new * self.scale, t_new)
        self.w, self.mu_s, self.t = w_new, mu_new, t_new
        factor = opt.grow if int(stats.get("iter_count", 99)) <= opt.easy_iterations else 1.0
        if opt.method == "arclength" and opt.max_angle > 0:
            factor = min(factor, 0.9 * opt.max_angle / max(angle, 1e-12))
        ds = self.ds * factor
        if opt.method == "natural":  # no step beyond the one dmu_max allows
            ds = min(ds, opt.dmu_max)
        elif t_new[-1] != 0:
            ds = min(ds, opt.dmu_max / abs(t_new[-1]))
        self.ds = min(max(ds, opt.ds_min), opt.ds_max)

    def _remesh_current(self) -> bool:
        """Re-solve the current point on a twice finer mesh; False at ``max_nodes``."""
        fine = remesh(self.st, self.pt.solution)
        if fine is None:
            return False
        self.st, psol = fine
        pt = self.pt
        self.w = psol.w.copy()
        self.t = self.st.corr.tangent(self.w, self.mu_s, self.st.base_P, None)
        if self.t[-1] * pt.tangent[-1] < 0:
            self.t = -self.t
        pt.w, pt.tangent, pt.solution, pt.nodes = self.w, self.t, psol, psol.bvp.layout.nodes
        return True

    def refine(self, mu_new: float) -> None:
        """The mesh no longer resolves the orbit: refine it at the current point, redo the step."""
        if not self._remesh_current():
            opt = self.opt
            self.end(BranchStatus.INACCURATE, (
                f"at {self.param} = {mu_new * self.scale:.10g} the orbit is not resolved to "
                f"max_error = {opt.max_error:g} / jacobian_tol = {opt.jacobian_tol:g} "
                f"with at most {self.max_nodes} shooting intervals per segment"))

    def sequence_failure(self, sol: GaitSolution) -> bool:
        """Converged but inadmissible in the schedule, with re-posings left."""
        opt = self.opt
        seq_fail = ipopt_converged(sol.ipopt_status) and (
            sol.admissibility.kind in ("duration", "guard", "early_event", "domain", "sequence"))
        return seq_fail and opt.sequence_changes and self.n_changes < opt.max_sequence_changes

    def change_sequence(self, sol: GaitSolution) -> None:
        """Locate the sequence change and go on in the new sequence (or type the end)."""
        branch, pt = self.branch, self.pt
        res = change_sequence(branch, self.st, pt, self.w, self.mu_s, self.t, self.ds, self.opt)
        if not res.success:
            last = branch.special_points[-1] if branch.special_points else None
            where = (last.param if last is not None and last.type == "sequence_change"
                     else pt.param)
            if res.partner is not None:
                partner = self.continue_partner(res)
                branch.partners.append(partner)
                if last is not None and last.type == "sequence_change":
                    last.info["partner_index"] = len(branch.partners) - 1
            head = (f"the schedule {' '.join(pt.sequence)} stops being admissible at "
                    f"{self.param} = {where:.10g} ({sol.admissibility.message})")
            self.end(_END_STATUS[res.status], f"{head}: {res.status.value}: {res.message}")
            return
        self.n_changes += 1
        self.st, sol_new, mu_val = res.state, res.solution, res.mu
        self.w, self.mu_s = sol_new.w.copy(), mu_val / self.st.corr.scale
        self.t = self.st.corr.tangent(self.w, self.mu_s, self.st.base_P, None)
        if self.t[-1] * self.direction < 0:
            self.t = -self.t
        self.accept(sol_new, mu_val, self.t)
        self.ds = self.opt.ds

    def continue_partner(self, res: SequenceChange) -> Branch:
        """The partner branch of a nonsmooth fold, continued away from the fold point.

        It starts at the partner orbit found on the branch's side and runs in the
        opposite direction for ``PARTNER_POINTS`` points (no further re-posing).
        """
        opt = replace(self.opt, max_points=min(self.opt.max_points, PARTNER_POINTS),
                      sequence_changes=False)
        span = PARTNER_SPAN * self.scale
        return continue_gait(res.partner, self.param, to=res.partner_mu - self.direction * span,
                             options=opt)

    def shrink(self, sol: GaitSolution) -> None:
        """A failed step: halve it; at ``ds_min`` refine the mesh once, then stall."""
        opt, pt = self.opt, self.pt
        if self.ds <= opt.ds_min and self.remeshed_at != pt.param and pt.solution is not None:
            # the corrector fails even for the smallest step: the mesh chosen where this
            # sequence started may no longer resolve the orbit; refine it once and retry
            self.remeshed_at = pt.param
            if self._remesh_current():
                self.ds = opt.ds
                return
        if self.ds <= opt.ds_min:
            self.end(BranchStatus.STALLED, (
                f"step size below ds_min = {opt.ds_min:g} at {self.param} = "
                f"{pt.param:.10g}: {sol.message}"))
            return
        self.ds = max(self.ds * opt.shrink, opt.ds_min)

    def end(self, status: BranchStatus, message: str) -> None:
        self.branch.status, self.branch.message = status, message
        self.done = True

    def finish(self) -> Branch:
        """Set the end status of a branch that ran out of points or reached the target."""
        branch = self.branch
        if self.done:
            return branch
        if self.target_reached():  # also when the last allowed point lands on the target
            branch.status = BranchStatus.COMPLETED
            branch.message = f"reached {self.param} = {self.to:g}"
            branch.special_points.append(SpecialPoint("end", branch.points[-1].param,
                                                      branch.points[-1], {"reason": "target"}))
        else:
            branch.status = BranchStatus.MAX_POINTS
            n = self.opt.max_points
            branch.message = f"{n} point{'s' if n != 1 else ''}"
        return branch


def new_branch(solution: GaitSolution, param: str, to: float | None,
               options: ContinuationOptions) -> Branch:
    """The empty branch :func:`continue_gait` starts from ``solution``.

    Passed as ``branch=``, it receives the start point before the first step, so
    a caller holding it keeps what was computed even if that step is interrupted.
    """
    system, bvp = solution.system, solution.bvp
    return Branch(system.name, param, system.param_dict(solution.params), options, target=to,
                  energy=solution.energy,
                  transcription={"steps_per_node": bvp.options.steps_per_node,
                                 "closing": bvp.options.closing})


def continue_gait(
    solution: GaitSolution,
    param: str,
    to: float | None = None,
    options: ContinuationOptions | None = None,
    progress: Callable[[float], None] | None = None,
    branch: Branch | None = None,
    on_point: Callable[[Branch], None] | None = None,
) -> Branch:
    """Continue a solved gait in parameter ``param`` towards ``to``.

    Parameters
    ----------
    solution
        A successful :class:`~edubot_opt.orbit.solve.GaitSolution` (the start point).
    param
        Name of a model parameter, or ``'energy'`` for a gait posed at fixed
        energy (continues in the energy).
    to
        Stop when the parameter reaches this value (the last point is placed on it).
    options
        :class:`ContinuationOptions`.
    progress
        Called with the current parameter value after every accepted point.
    branch
        A branch to append to (resume); its last point must be ``solution``'s. An
        empty one from :func:`new_branch` receives the start point.
    on_point
        Called with the branch after every accepted point (e.g. to save it).

    Returns
    -------
    Branch
        ``status`` (:class:`BranchStatus`) and ``message`` say how it ended.
    """
    run = _Run(solution, param, to, options or ContinuationOptions(), branch, progress, on_point)
    while not run.done and len(run.branch.points) < run.opt.max_points:
        # a signal IPOPT swallowed in the last step's corrector ends the run here
        signals.check()
        if run.target_reached():
            break
        run.step()
    return run.finish()
