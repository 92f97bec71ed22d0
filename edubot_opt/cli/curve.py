"""``edubot-opt curve``: continue a fold, period doubling, Neimark-Sacker point or event-sequence
boundary of a gait in two parameters."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace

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
    model_from_args,
    model_json,
    nonnegative_int,
    one_line,
    params_lines,
    positive_int,
    print_json,
    save_final,
    save_interrupted,
    units_json,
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

__all__ = ["add_parser", "cmd_curve", "EXIT_CODES_TEXT", "CURVE_TYPES", "SPECIAL_TYPE"]

#: --type -> the special-point type of a one-parameter branch a curve of that type starts at
SPECIAL_TYPE = {"fold": "fold", "pd": "period_doubling", "ns": "neimark_sacker",
                "sequence": "sequence_change"}
CURVE_TYPES = tuple(SPECIAL_TYPE)
_TYPE_NAMES = {"fold": "fold", "pd": "period-doubling", "ns": "Neimark-Sacker",
               "sequence": "event-sequence boundary"}
#: default of --checkpoint-every
CHECKPOINT_EVERY = 5
#: default of --search-points: the one-parameter run of --at that looks for the start point
SEARCH_POINTS = 200
#: points of each way in the first round of the --at search (then 4 times more each round)
_FIRST_ROUND = 10
_TABLE_ROWS = 30
#: the file kinds --out may replace: a curve file (or an empty file)
_OUT_KINDS = (KIND_EMPTY, "json:edubot_opt.curve")

EXIT_CODES_TEXT = """\
exit codes:
  0  the curve was followed to its end: it left the --to bounds, closed,
     ended at a codimension-two point or sequence boundary where it stops, or
     reached --max-points
  2  usage error: bad option, parameter name or value, a --from-branch file
     without a special point of the --type (one line on stderr)
  3  the start was not found: the gait at --at, no special point of the
     --type on its one-parameter branch, or the curve's defining condition
     cannot be solved at the start point
  4  the continuation stalled (step size below its minimum; numerical)
  130  interrupted (Ctrl-C, SIGINT): the curve so far is saved in --out
       (status interrupted); --resume continues it
  143  terminated (SIGTERM): as for 130
While it runs, --out holds a checkpoint (status running) rewritten atomically
every --checkpoint-every points; --resume continues from it."""


class _Found(Exception):
    """Raised from the ``on_point`` callback of the --at search at the first wanted point."""


def _bounds_item(text: str) -> tuple[str, float, float]:
    """``NAME=LO:HI`` with finite ``LO < HI``."""
    name, sep, rest = text.partition("=")
    lo, sep2, hi = rest.partition(":")
    try:
        if not (sep and sep2 and name.strip()):
            raise ValueError
        a, b = float(lo), float(hi)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=LO:HI (e.g. k1=1000:2000), got {text!r}"
                                         ) from None
    if not (math.isfinite(a) and math.isfinite(b) and a < b):
        raise argparse.ArgumentTypeError(f"{text!r}: LO and HI must be finite numbers with "
                                         "LO < HI")
    return name.strip(), a, b


def _at_item(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip() or not value.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE (e.g. k1=1200), got {text!r}")
    return name.strip(), value.strip()


def _values_item(text: str) -> tuple[str, tuple[float, ...]]:
    """``NAME=V1,V2,...`` with finite values."""
    name, sep, rest = text.partition("=")
    try:
        if not (sep and name.strip() and rest.strip()):
            raise ValueError
        values = tuple(float(v) for v in rest.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=V1,V2,... (e.g. gamma=1.5,1.6), got "
                                         f"{text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: the values must be finite numbers")
    return name.strip(), values


def add_parser(sub) -> None:
    """Register ``edubot-opt curve`` on the subparsers object ``sub``."""
    cp = sub.add_parser(
        "curve",
        help="continue a fold, period doubling, Neimark-Sacker point or sequence boundary in "
        "two parameters",
        description="Follow a codimension-one point of a gait in two parameters (--param, "
        "--param2)\nby pseudo-arclength continuation of the gait BVP augmented by its "
        "defining\ncondition: a fold (multiplier +1), a period doubling (-1), a Neimark-Sacker\n"
        "point (a complex pair on the unit circle) or an event-sequence boundary (a\n"
        "segment shrinks to zero, a guard grazes). The start is the I-th special point of\n"
        "that type of a branch saved by 'edubot-opt continue --out' (--from-branch), or\n"
        "the first one met by continuing the --gait in --param from --at NAME=VALUE.\n"
        "Codimension-two points met on the way (fold-flip, 1:1 and 1:2 resonances, a\n"
        "curve meeting a sequence boundary) are located and listed.",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    cp.add_argument("--type", dest="kind", required=True, choices=CURVE_TYPES,
                    help="the curve: fold, pd (period doubling), ns (Neimark-Sacker) or "
                    "sequence (an event-sequence boundary)")
    cp.add_argument("--param", default=None, metavar="NAME",
                    help="first parameter (x axis; EduBot default k1); a --from-branch branch "
                    "is continued in it or in --param2")
    cp.add_argument("--param2", default=None, metavar="NAME",
                    help="second parameter (y axis), e.g. gamma or B1 (required)")
    cp.add_argument("--gait", default=None, metavar="NAME",
                    help="start gait of --at: EduBot dominant (default) or suppressed; other "
                    "models: one of their named gaits")
    start = cp.add_mutually_exclusive_group()
    start.add_argument("--from-branch", default=None, metavar="FILE",
                       help="start at a special point of the --type on this branch file "
                       "(edubot-opt continue --out)")
    start.add_argument("--at", default=None, type=_at_item, metavar="NAME=VALUE",
                       help="solve the --gait with NAME at VALUE, continue it in --param to the "
                       "first special point of the --type and start there")
    cp.add_argument("--index", type=nonnegative_int, default=None, metavar="I",
                    help="--from-branch: the I-th special point of the --type (default 0)")
    cp.add_argument("--segment", type=nonnegative_int, default=None, metavar="J",
                    help="--type sequence: the boundary where segment J shrinks to zero (with "
                    "--guard: where the guard grazes in segment J); default: the cause the "
                    "branch's sequence change names")
    cp.add_argument("--guard", default=None, metavar="EVENT",
                    help="--type sequence: the grazing guard (needs --segment)")
    cp.add_argument("--to", dest="bounds", action="append", default=[], type=_bounds_item,
                    metavar="NAME=LO:HI",
                    help="stop where NAME (--param or --param2) leaves [LO, HI] (repeatable)")
    cp.add_argument("--values", dest="marks", action="append", default=[], type=_values_item,
                    metavar="NAME=V1,V2,...",
                    help="place a curve point (a 'user' special point) where NAME (--param or "
                    "--param2) passes each value, e.g. to compare with one-parameter runs "
                    "(repeatable)")
    cp.add_argument("--direction", type=int, choices=(1, -1), default=1, metavar="+1|-1",
                    help="start with --param2 increasing (+1, default) or decreasing (-1); "
                    "--param where the curve is parallel to its axis")
    cp.add_argument("--max-points", type=positive_int, default=200, metavar="N",
                    help="largest number of curve points, the start included (default 200); "
                    "with --resume the points already in --out count")
    cp.add_argument("--search-points", type=positive_int, default=SEARCH_POINTS, metavar="N",
                    help=f"--at: largest number of points of the one-parameter search, each way "
                    f"(default {SEARCH_POINTS})")
    cp.add_argument("--out", default=None, metavar="FILE",
                    help="save the curve (points with both parameters, special points, "
                    "status) to FILE (JSON); an existing FILE must be a curve file")
    cp.add_argument("--checkpoint-every", type=nonnegative_int, default=CHECKPOINT_EVERY,
                    metavar="N", help=f"rewrite --out every N new points while running (default "
                    f"{CHECKPOINT_EVERY}; 0: only at the end and on a signal)")
    cp.add_argument("--resume", action="store_true",
                    help="continue the curve saved in --out from its last point; the model, "
                    "--type and parameters must be those of the file")
    cp.add_argument("--plot", default=None, metavar="PREFIX",
                    help="write PREFIX_curve.png and .pdf: the curve in the parameter plane")
    cp.add_argument("--map", default=None, metavar="SWEEP.nc",
                    help="draw the --plot over the stability map of this sweep "
                    "(edubot-opt sweep --out) of the same two parameters")
    add_mkdir_option(cp)
    add_common_options(cp)
    cp.set_defaults(handler=cmd_curve)


# ------------------------------------------------------------------ checks
def _check_param(setup: ModelSetup, option: str, name: str) -> str:
    names = setup.system.parameter_names
    if name not in names:
        raise ParameterError(f"{option} {name!r} is not a parameter of the {setup.system.name} "
                             f"model; valid names: {', '.join(names)}")
    return name


def _params(setup: ModelSetup, args: argparse.Namespace) -> tuple[str, str]:
    names = setup.system.parameter_names
    param = args.param
    if param is None:
        if "k1" not in names:
            raise ParameterError(f"--param is required for the {setup.entry.name} model; its "
                                 f"parameters: {', '.join(names)}")
        param = "k1"
    _check_param(setup, "--param", param)
    if args.param2 is None:
        raise ParameterError(f"--param2 is required: the second parameter of the curve (one of "
                             f"{', '.join(n for n in names if n != param)})")
    _check_param(setup, "--param2", args.param2)
    if args.param2 == param:
        raise ParameterError(f"--param and --param2 are both {param!r}: a curve needs two "
                             "different parameters")
    return param, args.param2


def _bounds(setup: ModelSetup, args, param: str, param2: str) -> dict | None:
    out: dict[str, tuple[float, float]] = {}
    for name, lo, hi in args.bounds:
        if name not in (param, param2):
            raise ParameterError(f"--to {name}={lo:g}:{hi:g}: {name!r} is neither --param "
                                 f"({param}) nor --param2 ({param2})")
        if name in out:
            raise OptionError(f"--to gives bounds for {name} twice")
        par = setup.system.parameter(name)
        par.validate(lo)  # ParameterError (exit 2) names the valid range
        par.validate(hi)
        out[name] = (lo, hi)
    return out or None


def _marks(setup: ModelSetup, args, param: str, param2: str) -> dict | None:
    out: dict[str, tuple[float, ...]] = {}
    for name, values in args.marks:
        if name not in (param, param2):
            raise ParameterError(f"--values {name}=...: {name!r} is neither --param ({param}) "
                                 f"nor --param2 ({param2})")
        for v in values:
            setup.system.parameter(name).validate(v)  # ParameterError names the valid range
        out[name] = tuple(sorted(set(out.get(name, ()) + values)))
    return out or None


def _boundary(args) -> dict | None:
    """The explicit boundary of --segment/--guard (None: the branch's sequence change names it)."""
    if args.kind != "sequence":
        if args.segment is not None or args.guard is not None:
            raise OptionError("--segment and --guard belong to --type sequence")
        return None
    if args.guard is not None and args.segment is None:
        raise OptionError("--guard needs --segment (the segment in which the guard grazes)")
    if args.segment is None:
        return None
    if args.guard is None:
        return {"boundary": "duration", "segment": args.segment}
    return {"boundary": "graze", "segment": args.segment, "guard": args.guard}


def _load_start_branch(path: str, setup: ModelSetup, kind: str, index: int,
                       param: str, param2: str):
    """The branch of --from-branch and the special point the curve starts at."""
    from edubot_opt.io.persistence import load_branch

    if not os.path.isfile(path):
        raise OptionError(f"--from-branch {path!r} does not exist")
    branch = load_branch(path)  # PersistenceError (exit 2) names the file and the reason
    if branch.model != setup.system.name:
        raise OptionError(f"--from-branch {path!r} holds a branch of the {branch.model} model, "
                          f"not of {setup.system.name} (give the --model it was computed with)")
    if branch.param not in (param, param2):
        raise OptionError(f"--from-branch {path!r} is continued in {branch.param}, which is "
                          f"neither --param ({param}) nor --param2 ({param2})")
    want = SPECIAL_TYPE[kind]
    found = [s for s in branch.special_points if s.type == want]
    if not found:
        have = sorted({s.type for s in branch.special_points}) or ["none"]
        raise OptionError(f"--from-branch {path!r} has no {want} special point for --type "
                          f"{kind} (its special points: {', '.join(have)})")
    if index >= len(found):
        raise OptionError(f"--index {index}: --from-branch {path!r} has {len(found)} {want} "
                          f"point{'s' if len(found) != 1 else ''} (indices 0 to "
                          f"{len(found) - 1})")
    return branch, found[index]


def _load_resume(path: str, setup: ModelSetup, kind: str, param: str, param2: str):
    from edubot_opt.io.persistence import load_curve

    if not os.path.exists(path):
        raise OptionError(f"--resume: --out {path!r} does not exist (nothing to resume; run "
                          "without --resume to start a curve)")
    curve = load_curve(path)  # PersistenceError (exit 2) names the file and the reason
    if not curve.points:
        raise OptionError(f"--resume: --out {path!r} holds no points")
    stored_kind = getattr(curve.kind, "value", curve.kind)
    if curve.model != setup.system.name or stored_kind != kind or \
            (curve.param, curve.param2) != (param, param2):
        raise OptionError(f"--resume: --out {path!r} holds a {stored_kind} curve of "
                          f"{curve.model} in ({curve.param}, {curve.param2}), not a {kind} "
                          f"curve of {setup.system.name} in ({param}, {param2})")
    other = [k for k, v in setup.params.items()
             if k not in (param, param2) and k in curve.params and curve.params[k] != v]
    if other:
        k = other[0]
        raise OptionError(f"--resume: --out {path!r} was computed with {k} = "
                          f"{curve.params[k]:g}, not {setup.params[k]:g}; give the same "
                          "--model, --preset and --set as the run that wrote it")
    return curve


# ------------------------------------------------------------------ the start
def _at_setup(setup: ModelSetup, at: tuple[str, str]) -> ModelSetup:
    name, raw = at
    _check_param(setup, "--at", name)
    value = setup.system.parameter(name).validate(raw)  # ParameterError: exit 2
    params = dict(setup.params)
    params[name] = value
    p = setup.system.param_vector(params)  # validates derived values too
    return setup._replace(params=setup.system.param_dict(p),
                          overrides={**setup.overrides, name: value})


def _search(setup: ModelSetup, gait: str, param: str, kind: str, bounds: dict | None,
            points: int, progress):
    """Solve ``gait`` and continue it in ``param`` to the first special point of ``kind``.

    Returns ``(branch or None, message)``; the branch ends at the point found.
    """
    from edubot_opt.cli.fixed_point import solve_named_gait
    from edubot_opt.continuation import ContinuationOptions, continue_gait

    try:
        sol = solve_named_gait(setup, gait, None)
    except (GaitNotFoundError, ModelError, NoReturnError) as exc:
        return None, f"the {gait} gait was not found: {one_line(exc)}"
    if not sol.success:
        return None, f"the {gait} gait was not found: {one_line(sol.message)}"
    want = SPECIAL_TYPE[kind]
    mu0 = setup.params[param]
    par = setup.system.parameter(param)
    lo, hi = (bounds or {}).get(param, (None, None))
    if lo is None:
        lower = getattr(par, "lower", None)
        lo = lower if lower is not None and math.isfinite(lower) else mu0 - 1e3 * max(1.0,
                                                                                      abs(mu0))
    holder: dict = {}

    def on_point(branch) -> None:
        holder["branch"] = branch
        signals.check()
        progress(branch.points[-1].param)
        if any(s.type == want for s in branch.special_points):
            raise _Found

    # both ways at once, in rounds of growing length (each way's branch is extended, not
    # recomputed), so that a point just below the start is not found only after the
    # whole search upwards
    targets = []
    if hi is None or hi > mu0:
        targets.append(hi)  # upwards: to the upper bound, or without a target
    if lo < mu0:
        targets.append(lo)
    branches: dict = {}
    open_ways = list(range(len(targets)))
    n = min(_FIRST_ROUND, points)
    while open_ways:
        for k in list(open_ways):
            to = targets[k]
            b = branches.get(k)
            holder.clear()
            options = ContinuationOptions(max_points=n)
            try:
                if b is None:
                    b = continue_gait(sol, param, to=to, options=options, on_point=on_point)
                else:
                    # the round's end marker is not the end of the branch
                    if b.special_points and b.special_points[-1].type == "end":
                        b.special_points.pop()
                    b.status = "running"
                    b = continue_gait(b.points[-1].solution, param, to=to, options=options,
                                      branch=b, on_point=on_point)
            except _Found:
                return holder["branch"], (f"the {gait} gait at {param} = {mu0:.10g} continued "
                                          f"to its first {want} point")
            branches[k] = b
            if b.status != "max_points" or n >= points:
                open_ways.remove(k)
        n = min(4 * n, points)
    tried = [f"{'upwards' if to is None else f'towards {param} = {to:.6g}'}: "
             f"{branches[k].status} after {len(branches[k].points)} points"
             for k, to in enumerate(targets)]
    return None, (f"no {want} point on the {gait} gait's branch in {param} from "
                  f"{mu0:.10g} ({'; '.join(tried)})")


def _special_boundary(sp) -> dict:
    """The boundary of ``continue_curve`` that a sequence-change special point names.

    Its ``info`` names the failed check: ``cause`` ``duration`` (segment ``segment``
    shrinks to zero: two events meet) or ``guard`` / ``early_event`` (the unscheduled
    ``guard`` grazes in segment ``segment``).
    """
    info = sp.info or {}
    cause, seg, guard = info.get("cause"), info.get("segment"), info.get("guard")
    if cause == "duration" and seg is not None:
        return {"boundary": "duration", "segment": int(seg)}
    if cause in ("guard", "early_event") and seg is not None and guard is not None:
        return {"boundary": "graze", "segment": int(seg), "guard": str(guard)}
    raise OptionError(f"the sequence change at {sp.param:.10g} is caused by {cause!r} "
                      f"(segment {seg}, guard {guard}), which is not a boundary a curve "
                      "follows (a zero duration or a grazing guard); give --segment [--guard]")


# ------------------------------------------------------------------ output
def _point_json(pt, state_names, chart_names) -> dict:
    return {
        "param": pt.param,
        "param2": pt.param2,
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
        "condition": dict(pt.condition),
    }


def _special_json(sp, state_names, chart_names) -> dict:
    point = sp.point
    return {"type": sp.type, "param": sp.param,
            "param2": getattr(point, "param2", (sp.info or {}).get("param2")),
            "point": None if point is None or not hasattr(point, "param2")
            else _point_json(point, state_names, chart_names),
            "info": dict(sp.info or {})}


def _curve_json(setup: ModelSetup, curve, kind: str, param: str, param2: str, start: dict,
                bounds, elapsed: float) -> dict:
    names = setup.system.state_names
    chart = setup.system.require_section().chart_names
    return {
        "model": model_json(setup),
        "parameters": setup.params if curve is None else dict(curve.params),
        "overrides": setup.overrides,
        "type": kind,
        "param": param,
        "param2": param2,
        "bounds": None if not bounds else {k: list(v) for k, v in bounds.items()},
        "boundary": None if curve is None else dict(curve.boundary or {}) or None,
        "start": start,
        "points": [] if curve is None else [_point_json(p, names, chart) for p in curve.points],
        "special_points": [] if curve is None else [_special_json(s, names, chart)
                                                    for s in curve.special_points],
        "success": curve is not None and curve.success,
        "status": start["status"] if curve is None else str(curve.status),
        "message": start["message"] if curve is None else curve.message,
        "elapsed": elapsed,
    }


def _thin(n: int, rows: int = _TABLE_ROWS) -> list[int]:
    if n <= rows + 5:
        return list(range(n))
    step = (n - 1) / (rows - 1)
    return sorted({round(i * step) for i in range(rows)})


def _condition_text(cond: dict) -> str:
    m = cond.get("multiplier") if isinstance(cond, dict) else None
    parts = []
    if isinstance(m, dict) and "re" in m:
        im = m.get("im") or 0.0
        parts.append(f"mult {m['re']:+.6f}{'' if not im else f'{im:+.6f}j'}")
    if isinstance(cond, dict) and cond.get("angle") is not None:
        parts.append(f"angle {cond['angle']:.6f}")
    if isinstance(cond, dict) and cond.get("boundary") is not None and \
            cond.get("value") is not None:
        parts.append(f"{'duration' if cond['boundary'] == 'duration' else 'guard'} "
                     f"{cond['value']:.3g}")
    return ", ".join(parts)


def _print_curve(setup: ModelSetup, curve, kind: str, start: dict, elapsed: float) -> None:
    for line in params_lines(setup):
        print(line)
    p1, p2 = curve.param, curve.param2
    print(f"curve   {_TYPE_NAMES[kind]} curve in ({p1}, {p2}); start: {start['message']}")
    if curve.boundary:
        b = curve.boundary
        what = ("zero duration" if b.get("boundary") == "duration"
                else f"guard {b.get('guard')} grazes")
        print(f"boundary {what} in segment {b.get('segment')}")
    n = len(curve.points)
    shown = _thin(n)
    print(f"points ({n}{'' if len(shown) == n else f', {len(shown)} shown'}):")
    print(f"{'#':>4} {p1:>16} {p2:>16} {'rho':>10} {'stable':>6}  sequence; condition")
    for i in shown:
        p = curve.points[i]
        cond = _condition_text(p.condition)
        print(f"{i:>4d} {p.param:>16.10g} {p.param2:>16.10g} {p.spectral_radius:>10.6f} "
              f"{'yes' if p.stable else 'no':>6}  {' '.join(p.sequence)}"
              f"{'; ' + cond if cond else ''}")
    if curve.special_points:
        print("special points:")
        for sp in curve.special_points:
            second = getattr(sp.point, "param2", (sp.info or {}).get("param2"))
            where = f"{p1} = {sp.param:.10g}" + ("" if second is None else
                                                  f", {p2} = {second:.10g}")
            why = (sp.info or {}).get("message") or (sp.info or {}).get("reason") or ""
            print(f"  {sp.type.replace('_', ' '):<26} {where}{'; ' + str(why) if why else ''}")
    else:
        print("special points: none")
    print(f"status  {curve.status}: {curve.message} ({elapsed:.1f} s)")


def _units(setup: ModelSetup, param: str, param2: str) -> dict:
    return units_json(setup.system, {"elapsed": "s", "period": "s", "durations": "s"})


def _save(curve, path: str) -> str:
    from edubot_opt.io.persistence import save_curve

    with signals.shielded():
        save_curve(curve, path)
    return "edubot_opt.io.persistence.save_curve"


def _checkpoint(curve, path: str) -> None:
    status, message = curve.status, curve.message
    curve.status = "running"
    curve.message = (f"checkpoint: {len(curve.points)} points so far, written while the run "
                     "went on; a file that still says so was left by a run that was killed "
                     "(--resume continues it)")
    try:
        _save(curve, path)
    finally:
        curve.status, curve.message = status, message


# ------------------------------------------------------------------ the command
def cmd_curve(args: argparse.Namespace) -> int:
    """``edubot-opt curve``: continue a codimension-one point in two parameters."""
    from edubot_opt.cli.fixed_point import check_gait

    setup = model_from_args(args)
    kind = args.kind
    param, param2 = _params(setup, args)
    bounds = _bounds(setup, args, param, param2)
    boundary = _boundary(args)
    marks = _marks(setup, args, param, param2)
    if args.resume:
        if args.from_branch is not None or args.at is not None:
            raise OptionError("--resume continues the curve saved in --out from its last point; "
                              "--from-branch and --at pose a new start: give one or the other")
        if args.out is None:
            raise OptionError("--resume continues the curve in --out; give --out FILE")
    elif args.from_branch is None and args.at is None:
        raise OptionError("give the start of the curve: --from-branch FILE (a branch of "
                          "'edubot-opt continue --out') or --at NAME=VALUE")
    if args.index is not None and args.from_branch is None:
        raise OptionError("--index belongs to --from-branch")
    gait = None
    if args.at is not None:
        gait = check_gait(setup, args.gait)
        setup = _at_setup(setup, args.at)
    elif args.gait is not None and args.from_branch is not None:
        raise OptionError("--gait belongs to --at (a --from-branch curve starts on the branch's "
                          "gait)")
    from edubot_opt.continuation.curve import CurveOptions

    options = CurveOptions(max_points=args.max_points)  # OptionError (exit 2)
    # every input and output checked before any work: a bad path must not cost the run
    start_branch = start_sp = previous = sweep = None
    if args.from_branch is not None:
        start_branch, start_sp = _load_start_branch(args.from_branch, setup, kind,
                                                    args.index or 0, param, param2)
        if start_sp.point is None:
            raise OptionError(f"--from-branch {args.from_branch!r}: its {start_sp.type} point "
                              f"at {start_branch.param} = {start_sp.param:.10g} stores no orbit")
        if kind == "sequence" and boundary is None:
            boundary = _special_boundary(start_sp)
    if args.out is not None:
        check_output(args.out, "--out", create=args.mkdir, kinds=_OUT_KINDS, what="curve file")
    if args.map is not None and args.plot is None:
        raise OptionError("--map draws the --plot over a sweep's stability map; give --plot "
                          "PREFIX")
    if args.plot is not None:
        check_plot_stem(args.plot, ["curve"], create=args.mkdir)
    if args.map is not None:
        from edubot_opt.study.sweep import load_sweep

        sweep = load_sweep(args.map)  # PersistenceError (exit 2) names the file
        dims = [str(d) for d in sweep["status"].dims]
        if set(dims) != {param, param2}:
            raise OptionError(f"--map {args.map!r} sweeps ({', '.join(dims)}), not ({param}, "
                              f"{param2})")
    if args.resume:
        previous = _load_resume(args.out, setup, kind, param, param2)
        options = replace(previous.options, max_points=args.max_points)

    bar = None
    if not args.json and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=None, file=sys.stderr, leave=False, desc="curve",
                   bar_format="{desc} [{elapsed}]")

    def progress(text: str) -> None:
        if bar is not None:
            bar.set_description_str(text, refresh=True)

    t0 = time.perf_counter()
    holder: dict = {}
    since = [0]

    def callback(curve) -> None:
        holder["curve"] = curve
        since[0] += 1
        if args.out is not None and args.checkpoint_every and \
                since[0] >= args.checkpoint_every:
            _checkpoint(curve, args.out)
            since[0] = 0
        signals.check()  # a signal a library swallowed ends the run at this point
        last = curve.points[-1]
        progress(f"{len(curve.points)} points, {param} = {last.param:.8g}, "
                 f"{param2} = {last.param2:.8g}")

    try:
        with signals.converting():  # a CasADi-mangled interrupt is an interrupt
            if previous is not None:
                from edubot_opt.io.persistence import resume_curve

                start = {"found": True, "how": "resume", "status": "resumed",
                         "message": f"resumed from {args.out} ({len(previous.points)} points)"}
                curve = resume_curve(previous, options=options, bounds=bounds,
                                     callback=callback, at=marks)
            else:
                from edubot_opt.continuation.curve import continue_curve, curve_start

                if start_branch is not None:
                    from edubot_opt.io.persistence import point_solution

                    branch, sp = start_branch, start_sp
                    # a branch read from a file carries no solutions: the point is solved
                    # again from its stored unknowns (and must reproduce its state)
                    point_solution(branch, sp.point, args.from_branch,
                                   admissible=sp.type != "sequence_change")
                    index = args.index or 0
                    why = (f"{sp.type} point {index} of {args.from_branch} ({branch.param} = "
                           f"{sp.param:.10g})")
                    how = "from_branch"
                else:
                    branch, why = _search(setup, gait, param, kind, bounds, args.search_points,
                                          lambda mu: progress(f"search: {param} = {mu:.8g}"))
                    if branch is None:
                        start = {"found": False, "how": "at", "status": "start_not_found",
                                 "message": why}
                        return _report_no_start(setup, args, kind, param, param2, start, bounds,
                                                time.perf_counter() - t0)
                    index, how = 0, "at"
                    sp = [s for s in branch.special_points if s.type == SPECIAL_TYPE[kind]][0]
                if kind == "sequence" and boundary is None:
                    boundary = _special_boundary(sp)
                sol = curve_start(branch, kind, index)
                start = {"found": True, "how": how, "status": "found", "message": why,
                         "special_point": {"type": sp.type, "param": sp.param,
                                           "branch_param": branch.param}}
                try:
                    curve = continue_curve(sol, kind, param, param2, bounds=bounds,
                                           boundary=boundary, options=options,
                                           direction=args.direction, callback=callback,
                                           at=marks)
                except ModelError as exc:
                    # the defining condition cannot be solved at the start (numerical, or a
                    # start that is no such point): a physical outcome, exit 3
                    start = {**start, "found": False, "status": "start_not_found",
                             "message": f"{why}; the curve cannot start there: "
                                        f"{one_line(exc)}"}
                    return _report_no_start(setup, args, kind, param, param2, start, bounds,
                                            time.perf_counter() - t0)
    except KeyboardInterrupt as exc:
        if args.out is not None and "curve" in holder:
            save_interrupted(holder["curve"], args.out, _save, exc)
        raise
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - t0

    # the curve is reported even if a file cannot be written at the end
    problems: list[str] = []
    saved = save_final(curve, args.out, _save, problems)
    figures: list[str] = []
    if args.plot is not None:
        from edubot_opt.viz.curve import save_curve_figure

        label = f"{_TYPE_NAMES[kind]} curve ({len(curve.points)} points, {curve.status})"
        try:
            figures = [str(p) for p in save_curve_figure(
                curve, args.plot, labels=[label], sweep=sweep,
                units={p.name: p.unit for p in setup.system.parameters})]
        except OSError as exc:
            problems.append(f"cannot write --plot figures {args.plot}_curve: {exc}")
    if args.json:
        out = _curve_json(setup, curve, kind, param, param2, start, bounds, elapsed)
        out["saved"] = None if saved is None else {"path": args.out, "format": saved}
        out["figures"] = figures
        print_json("curve", to_jsonable(out), _units(setup, param, param2))
    else:
        _print_curve(setup, curve, kind, start, elapsed)
        if saved:
            print(f"saved   {args.out} ({saved})")
        if figures:
            print(f"figures {' '.join(figures)}")
    for problem in problems:
        error_line(problem)
    if problems:
        return EXIT_USAGE
    return EXIT_OK if curve.success else EXIT_FAILED


def _report_no_start(setup, args, kind, param, param2, start, bounds, elapsed) -> int:
    if args.json:
        print_json("curve", to_jsonable(_curve_json(setup, None, kind, param, param2, start,
                                                    bounds, elapsed)),
                   _units(setup, param, param2))
    else:
        print(f"status  start_not_found: {start['message']}")
    return EXIT_STOPPED
