"""``edubot-opt continue``: follow a gait in one parameter (bifurcations, sequence changes)."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

import numpy as np

from edubot_opt.cli.common import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_STOPPED,
    EXIT_USAGE,
    KIND_EMPTY,
    ModelSetup,
    add_common_options,
    add_mkdir_option,
    check_output,
    check_plot_stem,
    error_line,
    finite_float,
    model_from_args,
    model_json,
    nonnegative_int,
    one_line,
    params_lines,
    positive_float,
    positive_int,
    print_json,
    save_final,
    save_interrupted,
    units_json,
)
from edubot_opt.cli.fixed_point import (
    UNITS,
    add_period_options,
    check_gait,
    check_period_options,
    gait_energy,
    period_energy,
    solve_named_gait,
    solve_period_gait,
)
from edubot_opt.core import signals
from edubot_opt.core.errors import (
    GaitNotFoundError,
    ModelError,
    NoReturnError,
    OptionError,
    ParameterError,
)
from edubot_opt.core.jsonio import multipliers_json, to_jsonable

__all__ = ["add_parser", "cmd_continue", "EXIT_CODES_TEXT"]

#: branch statuses that are a normal end of a continuation (exit 0)
_BRANCH_OK = ("completed", "ended", "max_points", "fold", "nonsmooth_fold",
              "return_map_discontinuity", "no_orbit_beyond")
_TABLE_ROWS = 30

EXIT_CODES_TEXT = """\
exit codes:
  0  the branch was followed to its end: it reached --to (completed), ended
     (its event sequence stops being admissible and no period-one orbit
     continues), folded (unless --through-folds) or reached --max-points
  2  usage error: bad option, parameter name or value (one line on stderr)
  3  the start gait was not found at the start parameters
  4  the continuation stalled (step size below its minimum; numerical)
  130  interrupted (Ctrl-C, SIGINT): the branch so far is saved in --out
       (status interrupted); --resume continues it
  143  terminated (SIGTERM): as for 130
While it runs, --out holds a checkpoint (status running) rewritten atomically
every --checkpoint-every points, so a run that is killed (SIGKILL, power loss)
loses at most those points; --resume continues from it."""

#: default of --checkpoint-every
CHECKPOINT_EVERY = 5
#: the file kinds --out may replace: a branch file (or an empty file)
_OUT_KINDS = (KIND_EMPTY, "json:edubot_opt.branch")


class _StopBranch(Exception):
    """Raised from the ``on_point`` callback to end a continuation at a fold."""


def add_parser(sub) -> None:
    """Register ``edubot-opt continue`` on the subparsers object ``sub``."""
    cp = sub.add_parser(
        "continue",
        help="follow a gait in one parameter (bifurcations, sequence changes)",
        description="Solve a period-one gait at the preset parameters and follow it by\n"
        "pseudo-arclength continuation in one parameter until the branch reaches --to,\n"
        "ends (its event sequence stops being admissible and no period-one orbit\n"
        "continues), folds, or reaches --max-points. Period doublings, Neimark-Sacker\n"
        "points, branch points, folds and event-sequence changes are located on the way.\n"
        "Prints a table of branch points (touchdown state, spectral radius of the\n"
        "half-stride multipliers, stability, event sequence), the special points and\n"
        "the status. The parameter is varied alone: derived values (J = M w^2/3) keep\n"
        "their start values. Angles (th) are in rad.",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    cp.add_argument(
        "--gait", default=None, metavar="NAME",
        help="start gait: EduBot dominant (the soft k1 leg lands first, default) or suppressed "
        "(the stiff k2 leg lands first); other models: one of their named gaits",
    )
    cp.add_argument(
        "--param", default=None, metavar="NAME",
        help="parameter to vary (EduBot default k1): any model parameter (EduBot: M J w l0 g "
        "k1 k2, and B1 B2 gamma in the damped model), or 'energy' for a gait posed at fixed "
        "energy (EduBot: the conservative model)",
    )
    cp.add_argument(
        "--to", type=finite_float, default=None, metavar="VALUE",
        help="stop when the parameter reaches VALUE (default: no target; the branch is "
        "followed until it ends, folds or reaches --max-points)",
    )
    cp.add_argument(
        "--energy", type=finite_float, default=None, metavar="E",
        help="conservative models: energy of the start gait in J (EduBot default E0 = M g l0 + "
        "M 0.59^2/2); a --param other than 'energy' is continued at this energy",
    )
    cp.add_argument(
        "--ds", type=positive_float, default=None, metavar="DS",
        help="initial arclength step (parameter scaled by its start value; default 0.02)",
    )
    cp.add_argument(
        "--ds-max", type=positive_float, default=None, metavar="DS",
        help="largest arclength step (default 1; the steps also adapt to how fast the "
        "branch turns and change the parameter by at most a tenth of its start value)",
    )
    cp.add_argument(
        "--max-points", type=positive_int, default=400, metavar="N",
        help="largest number of branch points, the start point included (default 400; 1 "
        "gives the start point alone); with --resume the points already in --out count",
    )
    cp.add_argument(
        "--through-folds", action="store_true",
        help="continue around folds (default: the branch stops at the first fold)",
    )
    cp.add_argument(
        "--out", default=None, metavar="FILE",
        help="save the branch (all points, tangents and special points) to FILE (JSON); an "
        "existing FILE must be a branch file (any other kind is refused, not overwritten)",
    )
    cp.add_argument(
        "--checkpoint-every", type=nonnegative_int, default=CHECKPOINT_EVERY, metavar="N",
        help=f"rewrite --out every N new points while running (default {CHECKPOINT_EVERY}; "
        "0: only at the end and on a signal)",
    )
    cp.add_argument(
        "--resume", action="store_true",
        help="continue the branch saved in --out (a finished, interrupted or checkpointed "
        "run) from its last point instead of solving the start gait; the model and "
        "parameters must be those of the file",
    )
    cp.add_argument(
        "--plot", default=None, metavar="STEM",
        help="write STEM_bifurcation, STEM_spectral_radius and (EduBot) STEM_max_roll as PNG "
        "and PDF",
    )
    add_period_options(cp, sequence=True)
    add_mkdir_option(cp)
    add_common_options(cp)
    cp.set_defaults(handler=cmd_continue)


def _continue_param(setup: ModelSetup, name: str | None, energy: float | None) -> str:
    """Validate ``--param`` against the model; raises :class:`ParameterError`."""
    names = setup.system.parameter_names
    if name is None:
        if "k1" in names:
            return "k1"
        raise ParameterError(f"--param is required for the {setup.entry.name} model; its "
                             f"parameters: {', '.join(names)}")
    conserved = energy is not None
    if name == "energy":
        if not conserved:
            what = ("--model conservative (the damped model has no conserved energy)"
                    if setup.is_edubot else "a gait posed at fixed energy")
            raise ParameterError(f"--param energy needs {what}; parameters of the "
                                 f"{setup.system.name} model: {', '.join(names)}")
        return name
    if name not in names:
        extra = ", energy" if conserved else ""
        raise ParameterError(
            f"--param {name!r} is not a parameter of the {setup.system.name} model; "
            f"valid names: {', '.join(names)}{extra}"
        )
    return name


def _start_gait(setup: ModelSetup, gait: str, energy: float | None):
    """Solve the start gait; returns ``(solution or None, message)``."""
    try:
        sol = solve_named_gait(setup, gait, energy)
    except (GaitNotFoundError, ModelError, NoReturnError) as exc:
        # a search that found nothing is a physical outcome (exit 3), not a usage error
        return None, f"the {gait} gait was not found: {one_line(exc)}"
    if not sol.success:
        return None, f"the {gait} gait was not found: {one_line(sol.message)}"
    return sol, "converged and admissible"


def _start_period_orbit(setup: ModelSetup, args: argparse.Namespace, energy: float | None):
    """Solve the period-n start orbit of ``--settle``/``--period``: ``(label, solution or
    None, message)``."""
    run = solve_period_gait(setup, args, energy, lambda text: None)
    if run.sol is None or not run.sol.success:
        return run.gait, None, f"the {run.gait} orbit was not found: {one_line(run.message)}"
    return run.gait, run.sol, "converged and admissible"


def _point_json(pt, state_names, chart_names) -> dict:
    return {
        "param": pt.param,
        "touchdown": dict(zip(state_names, pt.z0, strict=True)),
        "section": dict(zip(chart_names, pt.q0, strict=True)),
        "multipliers": multipliers_json(pt.multipliers),
        "spectral_radius": pt.spectral_radius,
        "stable": bool(pt.stable),
        "sequence": list(pt.sequence),
        "period": pt.period,
        "durations": list(pt.durations),
        "residual": pt.residual,
        "error_estimate": pt.error_estimate,
        "measures": dict(pt.measures),
    }


def _branch_json(setup: ModelSetup, branch, args, gait: str, param: str, start: dict,
                 elapsed: float) -> dict:
    system = setup.system
    names = system.state_names
    chart = system.require_section().chart_names
    return {
        "model": model_json(setup),
        "parameters": setup.params,
        "overrides": setup.overrides,
        "gait": gait,
        "param": param,
        "target": args.to,
        "energy": None if branch is None else branch.energy,
        "start": start,
        "points": [] if branch is None else [_point_json(p, names, chart) for p in branch.points],
        "special_points": [] if branch is None else [
            {"type": s.type, "param": s.param,
             "point": None if s.point is None else _point_json(s.point, names, chart),
             "info": dict(s.info)}
            for s in branch.special_points
        ],
        # how densely the step control placed the points: steps per unit of the parameter
        "points_per_unit": None if branch is None else branch.points_per_unit,
        "success": branch is not None and branch.status in _BRANCH_OK,
        "status": start["status"] if branch is None else branch.status,
        "message": start["message"] if branch is None else branch.message,
        "elapsed": elapsed,
    }


def _units(setup: ModelSetup, param: str) -> dict:
    param_unit = ("J" if param == "energy" else setup.system.parameter(param).unit)
    return units_json(setup.system, {**UNITS, "param": param_unit, "elapsed": "s",
                                     "points_per_unit": f"1/{param_unit}" if param_unit else "1",
                                     "max_abs_th": "rad"})


def _save_branch(branch, path: str) -> str:
    """Save with :func:`edubot_opt.io.persistence.save_branch`; returns how.

    Signals wait until the file is written (:func:`edubot_opt.core.signals.shielded`).
    """
    from edubot_opt.io.persistence import save_branch

    with signals.shielded():
        save_branch(branch, path)
    return "edubot_opt.io.persistence.save_branch"


def _checkpoint(branch, path: str) -> None:
    """Save the running ``branch`` to ``path``, marked as a checkpoint (status running).

    The branch's own status and message are restored afterwards.
    """
    status, message = branch.status, branch.message
    branch.status = "running"
    branch.message = (f"checkpoint: {len(branch.points)} points so far, written while the run "
                      "went on; a file that still says so was left by a run that was killed "
                      "(--resume continues it)")
    try:
        _save_branch(branch, path)
    finally:
        branch.status, branch.message = status, message


def _start_branch(engine, sol, param: str, mu0: float, to: float | None, options):
    """The one-point branch of the start gait (no tangent: a resume takes the direction
    of ``--to``)."""
    from edubot_opt.continuation.step import make_point

    branch = engine.new_branch(sol, param, to, options)
    branch.points.append(make_point(sol, mu0, None, options))
    return branch


def _load_resume(path: str, setup: ModelSetup, param: str, energy: float | None):
    """The branch in ``--out`` to resume; usage errors name the mismatch."""
    import os

    from edubot_opt.io.persistence import load_branch

    if not os.path.exists(path):
        raise OptionError(f"--resume: --out {path!r} does not exist (nothing to resume; run "
                          "without --resume to start a branch)")
    branch = load_branch(path)  # PersistenceError (exit 2) names the file and the reason
    if not branch.points:
        raise OptionError(f"--resume: --out {path!r} holds no points")
    if branch.model != setup.system.name or branch.param != param:
        raise OptionError(f"--resume: --out {path!r} holds a branch of {branch.model} in "
                          f"{branch.param}, not of {setup.system.name} in {param}")
    other = [k for k, v in setup.params.items()
             if k != param and k in branch.params and branch.params[k] != v]
    if other:
        k = other[0]
        raise OptionError(f"--resume: --out {path!r} was computed with {k} = "
                          f"{branch.params[k]:g}, not {setup.params[k]:g}; give the same "
                          "--model, --preset and --set as the run that wrote it")
    if param != "energy":
        stored = branch.energy
        same = (stored is None) == (energy is None) and (
            energy is None or abs(stored - energy) <= 1e-12 * max(1.0, abs(energy)))
        if not same:
            raise OptionError(f"--resume: --out {path!r} was computed at energy {stored}, "
                              f"not {energy}")
    return branch


def _thin(branch, rows: int = _TABLE_ROWS) -> list[int]:
    """About ``rows`` point indices: evenly spread, plus both sides of every change."""
    n = len(branch.points)
    if n <= rows + 5:
        return list(range(n))
    keep = set(np.linspace(0, n - 1, rows).round().astype(int).tolist())
    pts = branch.points
    for i in range(1, n):
        if pts[i].stable != pts[i - 1].stable or pts[i].sequence != pts[i - 1].sequence:
            keep.update((i - 1, i))
    return sorted(keep)


_SPECIAL_NAMES = {
    "fold": "fold", "period_doubling": "period doubling (PD)",
    "neimark_sacker": "Neimark-Sacker (NS)", "branch_point": "branch point (BP)",
    "stability_change": "stability change", "sequence_change": "sequence change",
    "end": "end",
}


def _special_detail(sp) -> str:
    info = sp.info or {}
    if sp.type == "sequence_change":
        old = " ".join(info.get("old_sequence") or [])
        new = info.get("new_sequence")
        tail = f"-> {' '.join(new)}" if new else "-> no period-one orbit continues"
        why = info.get("message") or info.get("cause", "")
        return f"{old} {tail} ({why})"
    if sp.type == "stability_change":
        before = "stable" if info.get("stable_before") else "unstable"
        after = "stable" if info.get("stable_after") else "unstable"
        return f"{before} -> {after} (at the {info.get('cause', '?')})"
    if sp.type in ("period_doubling", "branch_point"):
        crit = info.get("critical")
        s = f"critical multiplier {crit:.6f}" if crit is not None else ""
        if "unstable_before" in info:
            s += (f"; unstable multipliers {info['unstable_before']} -> "
                  f"{info['unstable_after']}")
        return s
    if sp.type == "neimark_sacker":
        ang = info.get("angle")
        return f"angle {ang:.6f} rad" if ang is not None else ""
    if sp.type == "end":
        return str(info.get("reason", ""))
    return ""


def _columns(setup: ModelSetup):
    """``(header, values of a point)`` of the state columns of the branch table."""
    system = setup.system
    names = system.state_names
    if setup.is_edubot:  # the touchdown state in the paper's order
        ix = {n: names.index(n) for n in ("th", "thd", "hd")}
        head = f"{'th [rad]':>12} {'thd [rad/s]':>12} {'hd [m/s]':>12}"
        return head, lambda p: [p.z0[ix["th"]], p.z0[ix["thd"]], p.z0[ix["hd"]]]
    units = {s.name: s.unit for s in system.states}
    chart = system.require_section().chart_names
    head = " ".join(f"{n + (f' [{units[n]}]' if units.get(n) else ''):>12}" for n in chart)
    return head, lambda p: list(p.q0)


def _print_branch(setup: ModelSetup, branch, args, gait: str, elapsed: float) -> None:
    for line in params_lines(setup):
        print(line)
    target = "none" if args.to is None else f"{args.to:g}"
    extra = f", energy {branch.energy:.10g} J" if branch.energy is not None else ""
    print(f"branch  {gait} gait, continued in {branch.param} (target {target}{extra})")
    shown = _thin(branch)
    n = len(branch.points)
    per = "half-stride" if setup.system.require_section().symmetry is not None else "period"
    if gait.startswith("period-"):  # a period-n orbit: the multipliers of its whole return
        per = f"{gait.removeprefix('period-')}-half-stride map"
    print(f"points ({n}{'' if len(shown) == n else f', {len(shown)} shown'}; "
          f"{'touchdown' if setup.is_edubot else 'section'} state, spectral radius of the "
          f"{per} multipliers):")
    pname = branch.param
    head, values = _columns(setup)
    print(f"{'#':>4} {pname:>14} {head} {'rho':>10} {'stable':>6}  sequence")
    for i in shown:
        p = branch.points[i]
        cols = " ".join(f"{v:>12.8f}" for v in values(p))
        print(f"{i:>4d} {p.param:>14.8g} {cols} {p.spectral_radius:>10.6f} "
              f"{'yes' if p.stable else 'no':>6}  {' '.join(p.sequence)}")
    if branch.special_points:
        print("special points:")
        names = setup.system.state_names
        for sp in branch.special_points:
            where = ""
            if sp.point is not None:
                if setup.is_edubot:
                    z = sp.point.z0
                    where = (f" th = {z[names.index('th')]:.8f}, "
                             f"thd = {z[names.index('thd')]:.8f};")
                else:
                    chart = setup.system.require_section().chart_names
                    where = " " + ", ".join(f"{c} = {v:.8f}" for c, v in
                                            zip(chart, sp.point.q0, strict=True)) + ";"
            print(f"  {_SPECIAL_NAMES.get(sp.type, sp.type):<24} {pname} = {sp.param:.10g};"
                  f"{where} {_special_detail(sp)}".rstrip())
    else:
        print("special points: none")
    density = ""
    if len(branch.points) > 1 and branch.param_travel > 0:
        density = (f"; {n - 1} steps over {branch.param_travel:.6g} in {pname}, "
                   f"{branch.points_per_unit:.3g} points per unit")
    print(f"status  {branch.status}: {branch.message} ({elapsed:.1f} s{density})")


def cmd_continue(args: argparse.Namespace) -> int:
    """``edubot-opt continue``: follow a gait in one parameter."""
    from edubot_opt.continuation import engine

    setup = model_from_args(args)
    periodic = args.settle or args.period is not None
    if args.energy is not None and setup.is_edubot and setup.system.info.get("variant") != \
            "conservative":
        raise ParameterError("--energy needs --model conservative")
    if periodic:
        if args.resume:
            raise OptionError("--resume continues the branch saved in --out from its last "
                              "point; --settle and --period pose a new start: give one or the "
                              "other")
        check_period_options(setup, args)
        gait = "period-n"  # named after the solve: settled / period-N
        energy = period_energy(setup, args)
    else:
        if args.sequence is not None:
            raise OptionError("--sequence belongs to --period N (a named gait is continued "
                              "from its own word)")
        gait = check_gait(setup, args.gait)
        energy = gait_energy(setup, gait, args.energy)
    param = _continue_param(setup, args.param, energy)
    if args.to is not None and param != "energy":
        setup.system.parameter(param).validate(args.to)  # ParameterError: exit 2
    ContinuationOptions = engine.ContinuationOptions
    kw = {"max_points": args.max_points}
    if args.ds_max is not None:
        kw["ds_max"] = args.ds_max
    if args.ds is not None:
        kw["ds"] = args.ds
        kw.setdefault("ds_max", max(args.ds, ContinuationOptions.ds_max))
    elif "ds_max" in kw:
        kw["ds"] = min(ContinuationOptions.ds, kw["ds_max"])
    options = ContinuationOptions(**kw)  # OptionError (exit 2) names a bad combination
    # every output checked before any work: a bad path must not cost the run
    if args.resume and args.out is None:
        raise OptionError("--resume continues the branch in --out; give --out FILE")
    if args.out is not None:
        check_output(args.out, "--out", create=args.mkdir, kinds=_OUT_KINDS,
                     what="branch file")
    if args.plot is not None:
        suffixes = ["bifurcation", "spectral_radius"] + (["max_roll"] if setup.is_edubot
                                                          else [])
        check_plot_stem(args.plot, suffixes, create=args.mkdir)
    previous = _load_resume(args.out, setup, param, energy) if args.resume else None
    if previous is not None:
        explicit = {k: v for k, v in kw.items() if k != "max_points"}
        options = replace(previous.options, max_points=args.max_points, **explicit)
    units = _units(setup, param)

    t0 = time.perf_counter()
    if previous is not None:
        last = previous.points[-1]
        sol, why = True, f"resumed from {args.out} ({len(previous.points)} points)"
    else:
        with signals.converting():
            if periodic:
                gait, sol, why = _start_period_orbit(setup, args, energy)
            else:
                sol, why = _start_gait(setup, gait, energy)
    if sol is None:
        start = {"found": False, "status": "start_not_found", "message": why}
        if args.json:
            print_json("continue", _branch_json(setup, None, args, gait, param, start,
                                                time.perf_counter() - t0), units)
        else:
            print(f"status  start_not_found: {why}")
        return EXIT_STOPPED
    if previous is not None:
        mu0 = last.param
        names = setup.system.state_names
        start = {"found": True, "param": mu0, "sequence": list(last.sequence),
                 "touchdown": dict(zip(names, (float(v) for v in last.z0), strict=True)),
                 "message": why}
    else:
        mu0 = energy if param == "energy" else setup.params[param]
        start = {"found": True, "param": mu0, "sequence": list(sol.sequence),
                 "touchdown": sol.touchdown(), "message": why}

    bar = None
    if not args.json and sys.stderr.isatty():
        from tqdm import tqdm

        total = abs(args.to - mu0) if args.to is not None else None
        bar = tqdm(total=total, file=sys.stderr, leave=False, desc=f"{param} = {mu0:.8g}",
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}]" if total
                   else "{desc} [{elapsed}]")

    def progress(mu: float) -> None:
        if bar is None:
            return
        if bar.total:
            bar.n = min(bar.total, abs(mu - mu0))
        bar.set_description_str(f"{param} = {mu:.8g}", refresh=True)

    holder: dict = {} if previous is None else {"branch": previous}
    n_folds = [0 if previous is None else
               sum(1 for s in previous.special_points if s.type == "fold")]
    since = [0]

    def on_point(branch) -> None:
        holder["branch"] = branch
        since[0] += 1
        if args.out is not None and args.checkpoint_every and \
                since[0] >= args.checkpoint_every:
            _checkpoint(branch, args.out)
            since[0] = 0
        signals.check()  # a signal a library swallowed ends the run at this point
        folds = sum(1 for s in branch.special_points if s.type == "fold")
        if folds > n_folds[0]:
            n_folds[0] = folds
            if not args.through_folds:
                raise _StopBranch

    try:
        with signals.converting():  # a CasADi-mangled interrupt is an interrupt
            if previous is not None:
                from edubot_opt.io.persistence import resume_branch

                branch = resume_branch(previous, to=args.to, options=options,
                                       progress=progress, on_point=on_point)
            else:
                branch = engine.continue_gait(sol, param, to=args.to, options=options,
                                              progress=progress, on_point=on_point)
    except _StopBranch:
        branch = holder["branch"]
        fold = [s for s in branch.special_points if s.type == "fold"][-1]
        branch.status = "fold"
        branch.message = (f"the branch folds at {param} = {fold.param:.10g} (stopped there; "
                          "--through-folds continues around it)")
    except KeyboardInterrupt as exc:
        if args.out is not None and "branch" not in holder:
            # interrupted in the first step: the start point is what was computed
            with signals.shielded():
                holder["branch"] = _start_branch(engine, sol, param, mu0, args.to, options)
        if args.out is not None:
            save_interrupted(holder["branch"], args.out, _save_branch, exc)
        raise
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - t0

    # the branch is reported even if a file cannot be written at the end
    problems: list[str] = []
    saved = save_final(branch, args.out, _save_branch, problems)
    figures: list[str] = []
    if args.plot:
        from edubot_opt.viz.branch import (
            plot_bifurcation,
            plot_max_roll,
            plot_spectral_radius,
            save_figure,
        )

        label = f"{gait} gait"
        plots = [("bifurcation", plot_bifurcation), ("spectral_radius", plot_spectral_radius)]
        if setup.is_edubot:
            plots.append(("max_roll", plot_max_roll))
        try:
            for suffix, fn in plots:
                figures += [str(p) for p in save_figure(fn(branch, labels=[label]),
                                                         f"{args.plot}_{suffix}")]
        except OSError as exc:
            problems.append(f"cannot write --plot figures {args.plot}_*: {exc}")
    if args.json:
        out = _branch_json(setup, branch, args, gait, param, start, elapsed)
        out["saved"] = None if saved is None else {"path": args.out, "format": saved}
        out["figures"] = figures
        print_json("continue", to_jsonable(out), units)
    else:
        _print_branch(setup, branch, args, gait, elapsed)
        if saved:
            print(f"saved   {args.out} ({saved})")
        if figures:
            print(f"figures {' '.join(figures)}")
    for problem in problems:
        error_line(problem)
    if problems:
        return EXIT_USAGE
    if branch.status in _BRANCH_OK:
        return EXIT_OK
    return EXIT_FAILED
