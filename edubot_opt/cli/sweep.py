"""``edubot-opt sweep``: a named EduBot gait over a grid of one or more parameters."""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

from edubot_opt.cli.common import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_STOPPED,
    EXIT_USAGE,
    ModelSetup,
    add_common_options,
    check_writable,
    error_line,
    model_from_args,
    model_json,
    nonnegative_float,
    one_line,
    params_lines,
    positive_float,
    positive_int,
    print_json,
    require_edubot,
    units_json,
)
from edubot_opt.cli.fixed_point import UNITS, check_period_word
from edubot_opt.cli.simulate import _init_state, _start
from edubot_opt.core.errors import EdubotOptError, OptionError, ParameterError
from edubot_opt.core.jsonio import multipliers_json

__all__ = ["add_parser", "cmd_sweep", "EXIT_CODES_TEXT"]

EXIT_CODES_TEXT = """\
exit codes:
  0  every grid point has a definitive result (converged, inadmissible, no gait,
     or not reached: a point without a gait is a finding, not an error)
  2  usage error: bad option, grid, tie or parameter value; an --out file of
     another sweep, not a sweep file, damaged or edited, or being written by
     another sweep; a grid over the size limit without --yes; a Dask scheduler
     that cannot be reached (one line on stderr)
  3  stopped after --max-points new points; run the same command again to go on
  4  some points failed (a solver error or a lost worker process, the reason
     is stored per point); running the same command again re-attempts them
  130  interrupted (Ctrl-C, SIGINT): the points finished so far are saved in --out
  143  terminated (SIGTERM): as for 130"""

#: grids with more points need --yes (a 100 x 100 grid passes)
LARGE_GRID = 10_000

#: first event of each named gait's half-stride (from problems/edubot.GAIT_ENDS)
SWEEP_GAITS = ("dominant", "suppressed")


def _grid_arg(text: str):
    from edubot_opt.study.sweep import parse_grid

    try:
        return parse_grid(text)
    except EdubotOptError as exc:
        raise argparse.ArgumentTypeError(one_line(exc)) from None


def _tie_arg(text: str):
    from edubot_opt.study.sweep import parse_tie

    try:
        return parse_tie(text)
    except EdubotOptError as exc:
        raise argparse.ArgumentTypeError(one_line(exc)) from None


def add_parser(sub) -> None:
    """Register ``edubot-opt sweep`` on the subparsers object ``sub``."""
    sp = sub.add_parser(
        "sweep",
        help="solve an EduBot gait over a parameter grid (existence/stability maps)",
        description="Solve a named period-one EduBot gait (or, with --period N, an orbit that\n"
        "repeats after N half-strides) at every point of a parameter grid and\n"
        "record, per point, its touchdown state, multipliers, spectral radius, stability,\n"
        "maximum roll, event sequence and a status (converged, inadmissible, no gait,\n"
        "failed, with the reason). The point nearest the preset is solved from scratch;\n"
        "the rest are seeded from converged neighbours, front by front (a point starts as\n"
        "soon as its seeds are final, the same on any number of workers), so the map\n"
        "follows the gait's connected regions (coarse from-scratch restarts find others).\n"
        "Points already in --out are skipped, so an interrupted sweep resumes. Runs on a\n"
        "local process pool (one process per core) or on a Dask cluster (--scheduler).\n"
        "Maximum roll (max |th| over the orbit) is in rad.",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sp.add_argument("--gait", choices=SWEEP_GAITS, default=None,
                    help="dominant (the k1 spring lands first, default) or suppressed")
    per = sp.add_argument_group(
        "period-n gaits",
        "instead of a named gait, an orbit that repeats after N half-strides (as "
        "'fixed-point --period N'): solved from --init at the start point, then seeded from "
        "converged neighbours; its multipliers are those of the N-half-stride map")
    per.add_argument("--period", type=positive_int, default=None, metavar="N",
                     help="sweep the N-half-stride orbit through --init")
    per.add_argument("--init", type=_init_state, default=None, metavar="TH,HD,THD",
                     help="--period: a touchdown on the orbit at the start point: roll angle "
                     "(rad), vertical rate (m/s), roll rate (rad/s), as in 'simulate'")
    per.add_argument("--sequence", default=None, metavar="WORD",
                     help="--period: the N-half-stride event word, quoted (default: the one "
                     "the simulation from --init follows)")
    sp.add_argument("--grid", dest="grid", action="append", default=[], type=_grid_arg,
                    metavar="NAME=START:STOP:N", required=True,
                    help="a swept parameter with N values from START to STOP (repeatable: one "
                    "dimension each), or NAME=V1,V2,...; names as for --set, or 'energy' with "
                    "--model conservative")
    sp.add_argument("--tie", dest="ties", action="append", default=[], type=_tie_arg,
                    metavar="NAME=[F*]SOURCE",
                    help="make a parameter follow a swept one, e.g. B2=B1 or B2=2*B1 (repeatable)")
    sp.add_argument("--out", default=None, metavar="FILE.nc",
                    help="netCDF file of the results (written atomically at checkpoints and at "
                    "the end); points already in it are skipped")
    be = sp.add_mutually_exclusive_group()
    be.add_argument("--workers", type=positive_int, default=None, metavar="N",
                    help="local worker processes (default: one per core; 1: this process); "
                    "at most the cores available unless --force-workers")
    sp.add_argument("--force-workers", action="store_true",
                    help="start --workers N processes even if N exceeds the cores available")
    sp.add_argument("--yes", action="store_true",
                    help=f"run a grid of more than {LARGE_GRID} points (without it such a grid "
                    "prints its size and an estimate of the file size and exits 2)")
    sp.add_argument("--checkpoint", type=nonnegative_float, default=30.0, metavar="SECONDS",
                    help="save --out after a finished point at most this often (default 30; "
                    "0: after every point); always saved at the end and on Ctrl-C or SIGTERM")
    sp.add_argument("--connect-timeout", type=positive_float, default=30.0, metavar="SECONDS",
                    help="--scheduler: seconds to wait for the Dask scheduler (default 30)")
    be.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run on a Dask distributed cluster, e.g. tcp://10.0.0.5:8786")
    sp.add_argument("--energy", type=positive_float, default=None, metavar="E",
                    help="conservative model: energy of the gait in J (default E0 of the "
                    "preset; or sweep --grid energy=...)")
    sp.add_argument("--restart-stride", type=int, default=4, metavar="N",
                    help="if the start point has no gait, solve from scratch on every N-th "
                    "grid index until a gait is found (default 4; 1: every point; 0: never)")
    sp.add_argument("--islands", action="store_true",
                    help="also look for regions not connected to the ones found (from-scratch "
                    "restarts on the --restart-stride lattice; costly)")
    sp.add_argument("--fallback", action="store_true",
                    help="where every neighbour seed fails, also try the gait from scratch "
                    "(slower at the borders of the gait's regions)")
    sp.add_argument("--verify", choices=("full", "fast"), default="full",
                    help="admissibility check per point: fine grid plus adaptive simulation "
                    "(full, default) or fine grid only (fast)")
    sp.add_argument("--max-points", type=positive_int, default=None, metavar="N",
                    help="compute at most N new points, then stop (exit 3; resume later)")
    sp.add_argument("--plot", default=None, metavar="STEM",
                    help="write STEM_stability, STEM_sequences and STEM_max_roll maps (PNG and "
                    "PDF; needs two swept parameters)")
    sp.add_argument("--branch", dest="branches", action="append", default=[], metavar="FILE",
                    help="a branch saved by 'edubot-opt continue --out' to draw on the maps "
                    "(repeatable)")
    add_common_options(sp)
    sp.set_defaults(handler=cmd_sweep)


def _sweep_problem(setup: ModelSetup, args: argparse.Namespace):
    """The :class:`~edubot_opt.study.sweep.SweepProblem` of the CLI options."""
    from edubot_opt_problems.edubot import GAIT_ENDS, default_energy

    from edubot_opt.study.sweep import GaitSpec, SweepProblem

    conservative = setup.system.info.get("variant") == "conservative"
    swept = {a.name for a in args.grid}
    if args.energy is not None and not conservative:
        raise ParameterError("--energy needs --model conservative (the damped model's gaits "
                             "are isolated)")
    if "energy" in swept:
        if not conservative:
            raise ParameterError("--grid energy=... needs --model conservative")
        if args.energy is not None:
            raise ParameterError("--energy and --grid energy=... both fix the energy; give one")
        energy = None
    elif conservative:
        energy = args.energy if args.energy is not None else default_energy(setup.params)
    else:
        energy = None
    for name in swept | {t.name for t in args.ties}:
        if name in setup.overrides:
            raise ParameterError(f"{name} is both set (--set {name}={setup.overrides[name]:g}) "
                                 "and swept or tied; give one")
    if args.period is not None:
        q = _period_start(setup, args)
        gait = GaitSpec(f"period-{args.period}", q=q, sequence=args.sequence,
                        half_strides=args.period)
    else:
        for opt, given in (("--init", args.init), ("--sequence", args.sequence)):
            if given is not None:
                raise OptionError(f"{opt} belongs to --period N (a period-n orbit); a named "
                                  "--gait is found by the model's own seeds")
        name = args.gait or "dominant"
        gait = GaitSpec(name, finder="edubot_opt_problems.edubot:edubot_gait_from_seeds",
                        first_event=GAIT_ENDS[name][0])
    return SweepProblem(setup.system, gait, params=setup.overrides, preset=setup.preset.name,
                        energy=energy, roll_state="th")


def _period_start(setup: ModelSetup, args) -> tuple[float, ...]:
    """Chart coordinates of ``--init`` for ``--period`` (usage errors before any work)."""
    if args.gait is not None:
        raise OptionError("--gait names a period-one gait; --period N sweeps the orbit through "
                          "--init instead: give one or the other")
    if args.init is None:
        raise OptionError("--period N needs --init TH,HD,THD: a touchdown on the orbit at the "
                          "start point")
    if args.sequence is not None:
        check_period_word(setup, args.sequence, args.period, OptionError)
    _, x0 = _start(setup, args.init)
    q = np.asarray(setup.system.function("chart")(x0, setup.p)).ravel()
    return tuple(float(v) for v in q)


def _sweep_points_json(ds) -> list[dict]:
    from edubot_opt.study.sweep import Status

    dims = list(ds["status"].dims)
    st = ds["status"].values
    words = [str(s) for s in ds["sequence_words"].values]
    states = [str(s) for s in ds["state"].values]
    out = []
    for idx in np.ndindex(st.shape):
        sel = dict(zip(dims, idx, strict=True))
        pt = ds.isel(sel)
        sid = int(pt["sequence_id"])
        conv = int(pt["status"]) == Status.CONVERGED
        out.append({
            "values": {d: float(ds[d].values[i]) for d, i in sel.items()},
            "status": Status(int(pt["status"])).label,
            "message": str(pt["message"].values),
            "sequence": words[sid].split() if sid >= 0 else None,
            "touchdown": ({n: float(v) for n, v in zip(states, pt["z0"].values, strict=True)}
                          if sid >= 0 else None),
            "multipliers": multipliers_json(
                complex(a, b) for a, b in zip(pt["multiplier_re"].values,
                                              pt["multiplier_im"].values, strict=True)
            ) if conv else [],
            "spectral_radius": float(pt["spectral_radius"]) if conv else None,
            "stable": bool(pt["stable"]) if conv else None,
            "max_roll": float(pt["max_roll"]) if sid >= 0 else None,
            "half_strides": int(pt["half_strides"]) if sid >= 0 else None,
        })
    return out


def cmd_sweep(args: argparse.Namespace) -> int:
    """``edubot-opt sweep``: a named gait over a parameter grid."""
    from edubot_opt.study.sweep import SCHEMA, SweepOptions, run_sweep

    setup = model_from_args(args)
    require_edubot(setup, "sweep")
    problem = _sweep_problem(setup, args)
    if args.restart_stride < 0:
        raise OptionError(f"--restart-stride {args.restart_stride} is invalid: must be >= 0")
    if args.out is not None:
        if not args.out.strip():
            raise OptionError("--out '' is invalid: give a file name such as map.nc")
        # a branch, diagram or other file is never taken for a sweep to resume or replace
        check_writable(args.out, "--out", create=False, kinds=("empty", f"netcdf:{SCHEMA}"),
                       what="sweep file")
    _check_grid_size(setup, args)
    workers = _workers(args)
    if args.plot:
        if len(args.grid) != 2:
            raise OptionError(f"--plot draws maps of two swept parameters; the grid has "
                              f"{len(args.grid)} ({', '.join(a.name for a in args.grid)})")
        check_writable(f"{args.plot}_stability.png", "--plot", create=True)
    branches = []
    if args.branches:
        from edubot_opt.io.persistence import load_branch

        names = {a.name for a in args.grid}
        for f in args.branches:
            br = load_branch(f)  # PersistenceError (exit 2) names the file
            if br.param not in names:
                raise OptionError(f"--branch {f}: the branch is continued in {br.param}, which "
                                  f"is not swept ({', '.join(sorted(names))})")
            branches.append(br)
    options = SweepOptions(
        workers=workers, scheduler=args.scheduler,
        backend="dask" if args.scheduler else "auto", restart_stride=args.restart_stride,
        islands=args.islands, checkpoint_seconds=args.checkpoint,
        connect_timeout=args.connect_timeout,
        fallback=args.fallback, verify=args.verify, max_points=args.max_points or 0)

    bar = None
    if not args.json and sys.stderr.isatty():
        from tqdm import tqdm

        total = int(np.prod([a.size for a in args.grid]))
        bar = tqdm(total=total, unit="point", file=sys.stderr, leave=False, desc="sweep")

    def progress(pr) -> None:
        # the points this run solves: those done, running and those a region may still
        # reach (points taken from --out and points no region reaches, recorded as
        # not_reached unsolved, are not counted)
        bar.total = pr.new + pr.reachable
        bar.n = pr.new
        bar.set_postfix_str(f"front {pr.wave}, {pr.counts['converged']} converged",
                            refresh=False)
        bar.refresh()

    try:
        res = run_sweep(problem, args.grid, args.ties, options, out=args.out,
                        progress=progress if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()

    figures: list[str] = []
    problems = []
    if args.plot:
        from edubot_opt.viz.sweep import save_sweep_figures

        try:
            figures = [str(p) for p in save_sweep_figures(res.dataset, args.plot,
                                                          branches=branches or None)]
        except OSError as exc:
            problems.append(f"cannot write --plot figures {args.plot}_*: {exc}")
    summary = res.to_dict()
    if args.json:
        out = {"model": model_json(setup), "parameters": setup.params,
               "overrides": setup.overrides, "gait": problem.gait.name,
               "half_strides": problem.gait.half_strides,
               "grid": [a.to_dict() for a in args.grid], "ties": [t.to_dict() for t in args.ties],
               **summary, "figures": figures, "points": _sweep_points_json(res.dataset)}
        print_json("sweep", out, units_json(setup.system, {**UNITS, "max_roll": "rad",
                                                              "elapsed": "s"}))
    else:
        _print_sweep(setup, args, problem.gait.name, res, summary, figures)
    for problem_text in problems:
        error_line(problem_text)
    if problems:
        return EXIT_USAGE
    if res.complete:
        return EXIT_OK
    return EXIT_FAILED if res.failed else EXIT_STOPPED


def _workers(args) -> int:
    """``--workers``, capped at the cores available unless ``--force-workers``."""
    if args.workers is None:
        return 0
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        cores = os.cpu_count() or 1
    if args.workers > cores and not args.force_workers:
        print(f"edubot-opt: note: --workers {args.workers} is more than the {cores} cores "
              f"available; using {cores} (--force-workers to start {args.workers})",
              file=sys.stderr)
        return cores
    return args.workers


def _check_grid_size(setup: ModelSetup, args) -> None:
    """A grid over :data:`LARGE_GRID` points needs ``--yes``: else its size and exit 2."""
    from edubot_opt.study.sweep import MESSAGE_CHARS

    n = int(np.prod([a.size for a in args.grid], dtype=float))
    if n <= LARGE_GRID or args.yes:
        return
    sys_ = setup.system
    d = len(sys_.require_section().chart_names)
    # per point: the reason (fixed-width characters), the float and integer variables,
    # and a decision vector of about 10 values per state (38 for the EduBot gaits)
    floats = 2 * sys_.nx + 3 * d + 6 + len(sys_.output_names) + 1 + 10 * sys_.nx
    per_point = MESSAGE_CHARS + 8 * floats + 4 * 8 + 2 * 8
    size = n * per_point
    memory = n * (per_point + 200)
    grid = " x ".join(str(a.size) for a in args.grid)
    raise OptionError(f"the grid has {n:,.0f} points ({grid}), more than {LARGE_GRID:,}: its "
                      f"file would take up to about {_bytes(size)} and its book-keeping about "
                      f"{_bytes(memory)} of memory; give --yes to run it, or a coarser grid")


def _bytes(n: float) -> str:
    k = min(int(math.log10(max(n, 1.0)) // 3), 4)
    return f"{n / 1000**k:.1f} {('B', 'kB', 'MB', 'GB', 'TB')[k]}"


def _print_sweep(setup: ModelSetup, args, gait: str, res, summary: dict,
                 figures: list[str]) -> None:
    for line in params_lines(setup):
        print(line)
    grid = " x ".join(f"{a.name} [{a.values[0]:g} .. {a.values[-1]:g}, {a.size}]"
                      for a in args.grid)
    ties = f"; tied {', '.join(str(t) for t in args.ties)}" if args.ties else ""
    print(f"grid    {grid}{ties}")
    c = summary["counts"]
    total = sum(c.values())
    print(f"gait    {gait}: {c['converged']} of {total} points converged and admissible "
          f"({summary['stable']} stable), {c['inadmissible']} inadmissible, "
          f"{c['no_gait']} no gait, {c['failed']} failed"
          + (f", {c['not_reached']} not reached" if c["not_reached"] else "")
          + (f", {c['pending']} not computed yet" if c["pending"] else ""))
    if summary["sequences"]:
        print("event sequences of the converged points:")
        for word, k in sorted(summary["sequences"].items(), key=lambda kv: -kv[1]):
            print(f"  {k:>6d}  {word}")
    ds = res.dataset
    from edubot_opt.study.sweep import Status

    conv = ds["status"].values == int(Status.CONVERGED)
    if np.any(conv):
        rho = ds["spectral_radius"].values[conv]
        roll = ds["max_roll"].values[conv]
        print(f"range   spectral radius {np.min(rho):.6g} .. {np.max(rho):.6g}, max roll "
              f"{np.min(roll):.6g} .. {np.max(roll):.6g} rad")
    print(f"run     {summary['computed']} points solved ({summary['skipped']} taken from "
          f"--out), {summary['solves']} BVP solves, {res.backend} backend with "
          f"{res.workers} worker{'s' if res.workers != 1 else ''}, {res.elapsed:.1f} s")
    if res.complete:
        status = "complete"
    elif res.failed:
        status = (f"incomplete: {res.failed} point{'s' if res.failed != 1 else ''} failed (see "
                  "their reasons); run again to re-attempt them")
    else:
        status = "incomplete (--max-points): run again to go on"
    print(f"status  {status}")
    if res.path is not None:
        print(f"saved   {res.path}")
    if figures:
        print(f"figures {' '.join(figures)}")
