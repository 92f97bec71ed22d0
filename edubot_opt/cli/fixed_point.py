"""``edubot-opt fixed-point``: solve a named gait (or a period-n orbit) and report its stability.

Named gaits are period-one gaits found by the model's own search (``--seed``
starts it from a state). ``--settle`` simulates from ``--init``, detects the
period ``n`` (in half-strides) of the orbit the simulation settles onto and
solves the ``n``-half-stride BVP over the observed word; ``--period N``
(optionally with ``--sequence WORD``) poses one directly
(:mod:`edubot_opt.orbit.periodic`).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import NamedTuple

import numpy as np

from edubot_opt.cli.common import (
    EXIT_OK,
    EXIT_STOPPED,
    EXIT_USAGE,
    PROG,
    ModelSetup,
    add_common_options,
    add_mkdir_option,
    check_report_path,
    error_line,
    model_from_args,
    model_json,
    one_line,
    params_lines,
    positive_float,
    positive_int,
    print_json,
    units_json,
)
from edubot_opt.cli.simulate import _init_state, _start, spring_role
from edubot_opt.core import signals
from edubot_opt.core.errors import (
    GaitError,
    GaitNotFoundError,
    ModelError,
    NoReturnError,
    OptionError,
    ParameterError,
    StateError,
)
from edubot_opt.core.files import write_text_atomic
from edubot_opt.core.jsonio import multiplier_record, multipliers_json

__all__ = ["add_parser", "cmd_fixed_point", "solve_named_gait", "gait_names", "EXIT_CODES_TEXT",
           "UNITS"]

EXIT_CODES_TEXT = """\
exit codes:
  0  every requested gait was found: converged, within tolerance and admissible
  2  usage error: bad option, parameter value, gait name or event sequence, or a
     --sequence whose half-strides differ from --period (one line on stderr)
  3  a requested gait was not found or is inadmissible, or --settle found no period
     (the failure and its evidence are still printed, and written to --report)
  130  interrupted (Ctrl-C, SIGINT), whichever solver ran; no --report is
       written (a report of part of the request would look complete)
  143  terminated (SIGTERM); as for 130"""

#: --settle: half-strides simulated, and the largest period tried
SETTLE_TOUCHDOWNS, MAX_PERIOD = 400, 8

#: units of the gait quantities in the ``--json`` outputs (beside states and parameters)
UNITS = {"period": "s", "durations": "s", "energy": "J", "multipliers": "",
         "spectral_radius": "", "half_strides": ""}


def gait_names(setup: ModelSetup) -> list[str]:
    """Named gaits of the model (registered with it)."""
    return list(setup.entry.gaits) if setup.entry is not None else []


def check_gait(setup: ModelSetup, gait: str | None, extra: tuple[str, ...] = ()) -> str:
    """``gait`` (or the model's default) after checking the model has it; OptionError if not."""
    names = gait_names(setup)
    if not names:
        raise OptionError(f"the {setup.entry.name} model has no named gaits (a gait command "
                          "needs one registered with the model)")
    if gait is None:
        return names[0]
    if gait not in (*names, *extra):
        raise OptionError(f"argument --gait: invalid choice: {gait!r} (the {setup.entry.name} "
                          f"model's gaits: {', '.join((*names, *extra))})")
    return gait


def gait_energy(setup: ModelSetup, gait: str, energy: float | None) -> float | None:
    """The energy a gait is posed at: ``--energy`` or the gait's default; None when isolated."""
    default = setup.entry.gaits[gait].energy_at(setup.params)
    if default is None:
        if energy is not None:
            what = ("--model conservative (the damped model's gaits are isolated: dampers and "
                    "energy addition fix their energy)" if setup.is_edubot
                    else f"a conservative model (the {setup.entry.name} gaits are isolated)")
            raise ParameterError(f"--energy needs {what}")
        return None
    return default if energy is None else energy


def add_period_options(parser: argparse.ArgumentParser, sequence: bool = False) -> None:
    """The ``--settle``/``--period`` group of options (``fixed-point``, ``continue``).

    With ``sequence`` the group also holds ``--sequence`` (``fixed-point`` has its own,
    shared with the named gaits).
    """
    per = parser.add_argument_group(
        "period-n orbits",
        "orbits that repeat after N half-strides (section crossings): closing with the mirror "
        "S^N (S x_end = z0 for odd N, x_end = z0 for even N); their period is the whole "
        "N-half-stride orbit and their multipliers those of the N-half-stride map")
    per.add_argument(
        "--settle", action="store_true",
        help="simulate from --init, detect the period N of the orbit the simulation settles "
        "onto (with or without the mirror) and solve the N-half-stride BVP over the observed "
        "word",
    )
    per.add_argument(
        "--period", type=positive_int, default=None, metavar="N",
        help="pose the N-half-stride BVP from --init directly, over --sequence or the word "
        "the simulation from --init follows",
    )
    per.add_argument(
        "--init", type=_init_state, default=None, metavar="TH,HD,THD",
        help="start of --settle and --period: EduBot roll angle (rad), vertical rate (m/s), "
        "roll rate (rad/s) of a touchdown, as in 'simulate' (default: the static tilt th0, "
        "hd = -0.59 m/s, thd = 0); other models the section chart coordinates",
    )
    per.add_argument(
        "--touchdowns", type=positive_int, default=None, metavar="N",
        help="--settle: half-strides simulated before the period is read off (default "
        f"{SETTLE_TOUCHDOWNS})",
    )
    per.add_argument(
        "--max-period", type=positive_int, default=None, metavar="N",
        help=f"--settle: largest period tried, in half-strides (default {MAX_PERIOD})",
    )
    if sequence:
        per.add_argument(
            "--sequence", default=None, metavar="WORD",
            help="--period: event word of the N half-strides, quoted (default: the word the "
            "simulation from --init follows)",
        )


def period_energy(setup: ModelSetup, args: argparse.Namespace) -> float | None:
    """The energy a period-n orbit is posed at: ``--energy``, else that of ``--init``.

    None for a model whose gaits are isolated (no energy constraint).
    """
    names = gait_names(setup)
    energy = gait_energy(setup, names[0], args.energy) if names else args.energy
    if energy is not None and args.energy is None:
        # a conservative orbit keeps the energy of its start, not the named gaits' default
        _, x0 = _start(setup, args.init)
        pre = setup.system.require_section().pre_mode
        energy = float(setup.system.output(pre, "E")(x0, setup.p))
    return energy


def check_period_word(setup: ModelSetup, sequence: str, period: int, error=GaitError) -> None:
    """Raise ``error`` unless ``--sequence`` has ``--period`` half-strides and closes.

    A ``ModelError`` names an event the model does not have.
    """
    from edubot_opt.orbit.periodic import period_closing, word_half_strides
    from edubot_opt.orbit.transcription import Schedule

    n = word_half_strides(setup.system, sequence)
    if n != period:
        raise error(f"--sequence {sequence!r} has {n} half-stride{'s' if n != 1 else ''} "
                    f"(section events after its first), --period says {period}")
    Schedule.from_sequence(setup.system, sequence, period_closing(setup.system, period))



#: seconds of named-gait search beyond the seeds (``--time-limit``): the full EduBot
#: search (a preset continuation and 120 settled runs) takes about 30-60 s on one core
SEARCH_TIME_LIMIT = 300.0


def solve_named_gait(setup: ModelSetup, gait: str, energy: float | None = None,
                     sequence=None, time_limit: float | None = None):
    """Solve a named gait of the model: the model's own finder, or its registered seed.

    ``time_limit`` (seconds) bounds the finder's search beyond its seeds.

    Raises
    ------
    GaitNotFoundError, ModelError, NoReturnError
        When no BVP solution could be produced at all.
    """
    entry = setup.entry
    if entry.gait_finder is not None:
        extra = {} if time_limit is None else {"time_limit": time_limit}
        return entry.gait_finder(setup.system, setup.params, gait, energy=energy,
                                 sequence=sequence, **extra)
    from edubot_opt.orbit.gaits import solve_gait

    named = entry.gaits[gait]
    return solve_gait(setup.system, setup.params, named.chart_state(setup.params),
                      sequence=sequence if sequence is not None else named.sequence,
                      energy=energy)


def add_parser(sub) -> None:
    """Register ``edubot-opt fixed-point`` on the subparsers object ``sub``."""
    fp = sub.add_parser(
        "fixed-point",
        help="solve a named gait (dominant, suppressed) and report its stability",
        description="Solve a named period-one gait as a boundary-value problem, check it\n"
        "(residual, discretisation error, admissibility), compute its Floquet multipliers\n"
        "and confirm the leading one by forward simulation. Prints a summary; --report\n"
        "writes the Markdown stability report. A gait that does not exist is reported as\n"
        "not found, with the evidence (exit 3). EduBot gaits: dominant (first touchdown on\n"
        "the k1 spring), suppressed (on the k2 spring), both; other models: the gaits\n"
        "registered with the model (default: its first). --settle and --period solve\n"
        "period-n orbits instead: orbits that repeat after n half-strides.",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    fp.add_argument(
        "--gait", default=None, metavar="NAME",
        help="EduBot: dominant (default), suppressed, or both (one after the other, one "
        "report); other models: one of their named gaits (default: the first)",
    )
    fp.add_argument(
        "--time-limit", type=positive_float, default=SEARCH_TIME_LIMIT, metavar="SECONDS",
        help="a named gait not found from its seeds is searched further (continuation from "
        "the nearest preset, settling from a grid of touchdowns) for at most this long; "
        f"each solve and simulation has its own work bound (default {SEARCH_TIME_LIMIT:g})",
    )
    fp.add_argument(
        "--energy", type=positive_float, default=None, metavar="E",
        help="conservative models: energy of the gait in J (EduBot default E0 = M g l0 + "
        "M 0.59^2/2; with --settle or --period the energy of the --init state)",
    )
    fp.add_argument(
        "--sequence", default=None, metavar="WORD",
        help="event word to impose, quoted, e.g. 'TD1 TD2 MC2 MC1 LO1 LO2 TD2'; a dominant "
        "word runs TD1 ... TD2, a suppressed one TD2 ... TD1",
    )
    fp.add_argument(
        "--seed", type=_init_state, default=None, metavar="HD,TH,THD",
        help="start the named gait's search from this section state instead of the model's "
        "seeds: EduBot vertical rate (m/s), roll angle (rad), roll rate (rad/s) of a "
        "touchdown (the chart order; note --init's TH,HD,THD); other models the section "
        "chart coordinates. The word is --sequence, else the one the simulation follows, "
        "else the gait's registered one",
    )
    add_period_options(fp)
    fp.add_argument(
        "--report", default=None, metavar="FILE.md",
        help="write the Markdown stability report to FILE.md (atomically; checked before "
        "any work: its folder must exist and take files, an existing FILE.md must be text)",
    )
    add_mkdir_option(fp)
    add_common_options(fp)
    fp.set_defaults(handler=cmd_fixed_point)


class _GaitRun(NamedTuple):
    """One requested gait: its solution (None if no BVP was solved) and checks."""

    gait: str
    sol: object
    message: str
    confirmation: object
    detection: object = None  #: the :class:`PeriodDetection` of ``--settle``

    @property
    def found(self) -> bool:
        return self.sol is not None and bool(self.sol.success)


def _chart_state(setup: ModelSetup, values, option: str) -> np.ndarray:
    """Chart coordinates given on the command line, after checking their number."""
    names = setup.system.require_section().chart_names
    if len(values) != len(names):
        raise StateError(f"{option}: expected {len(names)} comma-separated finite numbers "
                         f"{','.join(n.upper() for n in names)}, got {len(values)}")
    return np.asarray(values, float)


def solve_seeded_gait(setup: ModelSetup, gait: str, seed, energy: float | None = None,
                      sequence=None):
    """Solve a named gait from the section state ``seed`` (chart coordinates).

    The words tried: ``sequence``; else the one the simulation from ``seed``
    follows, then the gait's registered word. A solution counts when its first
    event is the registered word's (EduBot: the gait lands first on its spring).

    Raises
    ------
    GaitNotFoundError
        When no attempt produced a BVP solution at all.
    """
    from dataclasses import replace

    from edubot_opt.orbit.gaits import solve_gait

    named = setup.entry.gaits[gait]
    registered = named.sequence.split() if named.sequence else None
    words = [sequence] if sequence is not None else [None, named.sequence]
    tried, failed = [], []
    for word in dict.fromkeys(words):
        what = f"from the seed {np.asarray(seed).tolist()} with {word or 'the simulated word'}"
        try:
            sol = solve_gait(setup.system, setup.p, seed, sequence=word, energy=energy)
        except (ModelError, NoReturnError) as exc:
            tried.append(f"{what}: {one_line(exc)}")
            continue
        if sol.success and (registered is None or sol.sequence[0] == registered[0]):
            return sol
        if sol.success:
            tried.append(f"{what}: a gait {' '.join(sol.sequence)} whose first event "
                         f"{sol.sequence[0]} is not the {gait} gait's {registered[0]}")
            sol = replace(sol, success=False)
        else:
            tried.append(f"{what}: {sol.message}")
        failed.append(sol)
    msg = f"no {gait} gait found " + "; ".join(tried)
    if not failed:
        raise GaitNotFoundError(msg)
    return replace(failed[0], success=False, message=msg)


def _solve(setup: ModelSetup, gait: str, energy, sequence, tell, seed=None,
           time_limit: float | None = None) -> _GaitRun:
    from edubot_opt.io.report import confirm_by_simulation

    tell(f"solving the {gait} gait ...")
    try:
        if seed is not None:
            sol = solve_seeded_gait(setup, gait, seed, energy, sequence)
        else:
            sol = solve_named_gait(setup, gait, energy, sequence, time_limit)
    except GaitNotFoundError as exc:
        return _GaitRun(gait, None, one_line(exc), None)
    except (ModelError, NoReturnError) as exc:
        if setup.entry.gait_finder is not None:
            raise
        # a seed that does not return is a search that found nothing (exit 3)
        return _GaitRun(gait, None, one_line(exc), None)
    if sol.bvp is None:  # no BVP posed from the seed (no return, no guess): as above
        return _GaitRun(gait, None, one_line(sol.message), None)
    conf = None
    if sol.success:
        tell(f"confirming the {gait} gait by simulation ...")
        conf = confirm_by_simulation(sol)
    return _GaitRun(gait, sol, sol.message, conf)


def check_period_options(setup: ModelSetup, args: argparse.Namespace) -> None:
    """Usage errors of --settle / --period (one line, exit 2) before anything is solved."""

    if args.settle and args.period is not None:
        raise OptionError("--settle detects the period and --period N imposes it: give one of "
                          "them")
    seed = getattr(args, "seed", None)  # continue has no --seed
    if args.gait is not None or seed is not None:
        raise OptionError(f"{'--gait' if args.gait is not None else '--seed'} belongs to the "
                          "named-gait search; --settle and --period pose a period-n orbit from "
                          "--init instead: give one or the other")
    for opt, given in (("--touchdowns", args.touchdowns), ("--max-period", args.max_period)):
        if given is not None and not args.settle:
            raise OptionError(f"{opt} belongs to --settle (--period N takes its word from one "
                              "simulated orbit or --sequence)")
    if args.sequence is not None and args.period is None:
        raise OptionError("--settle reads the word off the simulation; to impose --sequence, "
                          "give its period with --period N")
    if args.sequence is not None:
        check_period_word(setup, args.sequence, args.period, GaitError)


def solve_period_gait(setup: ModelSetup, args: argparse.Namespace, energy, tell) -> _GaitRun:
    """The run of ``--settle`` or ``--period``: detect or take ``n``, then solve the BVP."""
    from edubot_opt.io.report import confirm_by_simulation
    from edubot_opt.orbit.periodic import detect_period, solve_period_n

    _, x0 = _start(setup, args.init)
    q = np.asarray(setup.system.function("chart")(x0, setup.p)).ravel()
    det, closing, sequence = None, None, args.sequence
    n = args.period
    if args.settle:
        touchdowns = args.touchdowns or SETTLE_TOUCHDOWNS
        tell(f"settling: simulating {touchdowns} half-strides ...")
        det = detect_period(setup.system, setup.p, q, touchdowns=touchdowns,
                            max_period=args.max_period or MAX_PERIOD)
        if not det.success:
            return _GaitRun("settled", None, det.message, None, det)
        n, q, sequence, closing = det.half_strides, det.q, det.sequence, det.closing
    label = f"period-{n}"
    tell(f"solving the {n}-half-stride BVP ...")
    try:
        sol = solve_period_n(setup.system, setup.p, q, n, sequence=sequence, closing=closing,
                             energy=energy)
    except (ModelError, NoReturnError) as exc:
        return _GaitRun(label, None, one_line(exc), None, det)
    conf = None
    if sol.success:
        tell(f"confirming the {label} orbit by simulation ...")
        conf = confirm_by_simulation(sol)
    return _GaitRun(label, sol, sol.message, conf, det)


def _gait_json(setup: ModelSetup, run: _GaitRun) -> dict:
    """The ``--json`` object of one gait."""
    sol = run.sol
    keys = ("touchdown", "sequence", "durations", "period", "half_strides", "touchdowns",
            "multipliers", "spectral_radius", "stable", "residual", "error_estimate",
            "admissible", "success", "message")
    out: dict = dict.fromkeys(keys)
    if sol is not None:
        d = sol.to_dict()
        out.update(d)
        if not sol.success:  # an inadmissible or unconverged orbit is no gait: no stability
            for k in ("multipliers", "full_stride_multipliers", "trivial_multipliers"):
                out.pop(k, None)
            out.update({"multipliers": [], "spectral_radius": None, "stable": None})
        else:  # the one multiplier shape of core.jsonio: {"re", "im", "abs"}
            fl = sol.floquet()
            out["multipliers"] = multipliers_json(fl.multipliers)
            out["full_stride_multipliers"] = multipliers_json(fl.full_stride)
            out["trivial_multipliers"] = [{"name": n, **multiplier_record(v)}
                                          for n, v in fl.trivial]
    out.update({
        "gait": run.gait,
        "success": run.found,
        "message": run.message,
        "admissible": bool(sol.admissible) if sol is not None else False,
        "confirmation": None if run.confirmation is None else run.confirmation.to_dict(),
        "preset": setup.preset.name,
        "overrides": setup.overrides,
        "model": model_json(setup),
    })
    if sol is not None:
        out["closing"] = sol.bvp.options.closing
    det = run.detection
    if det is not None:
        out["settling"] = {"success": bool(det.success), "status": det.status.value,
                           "message": det.message, "half_strides": det.half_strides,
                           "closing": det.closing, "distance": det.distance,
                           "touchdowns_simulated": max(len(det.touchdowns) - 1, 0)}
    if sol is None:
        out["multipliers"] = []
        out["touchdowns"] = []
        out["parameters"] = setup.params
    return out


def _print_gait(run: _GaitRun, params: dict[str, float]) -> None:
    sol = run.sol
    if not run.found:
        print(f"{run.gait} gait: NOT FOUND")
        if run.detection is not None and not run.detection.success:
            print(f"  settling  {run.detection.message}")
        if sol is not None:
            print(f"  closest attempt  {' '.join(sol.sequence)}: IPOPT {sol.ipopt_status}, "
                  f"residual {sol.residual:.3g}, admissibility: {sol.admissibility.message}")
        print(f"  evidence  {run.message}")
        return
    fl = sol.floquet()
    system = sol.system
    units = {s.name: s.unit for s in system.states}
    z = ", ".join(f"{n} = {v:.8f} {units[n]}".rstrip() for n, v in sol.touchdown().items())
    first = system.transition(system.require_section().pre_mode, sol.sequence[0]).info
    spring = str(first.get("spring", ""))
    role = spring_role(spring, params)
    leg = (f"leg {first['leg']}, spring {spring}{' (' + role + ')' if role else ''}"
           if "leg" in first else sol.sequence[0])
    n = sol.half_strides
    per = "half-stride" if fl.mirrored and n == 1 else "period"
    whole = f"period, {n} half-strides" if n > 1 else per
    mults = ", ".join(
        f"{m.real:.8f}" if abs(m.imag) < 1e-14 else f"{m.real:.8f}{m.imag:+.8f}i"
        for m in map(complex, fl.multipliers)
    )
    mods = ", ".join(f"{abs(m):.6f}" for m in fl.multipliers)
    first_what = "first touchdown" if "leg" in first else "first event"
    print(f"{run.gait} gait: found ({sol.message})")
    print(f"  touchdown    {z}")
    print(f"  sequence     {' '.join(sol.sequence)} ({first_what}: {leg})")
    print(f"  period       {sol.period:.10f} s ({whole})")
    if n > 1 or run.detection is not None:
        how = ("with the mirror, S x_end = z0" if fl.mirrored else "x_end = z0")
        print(f"  half-strides {n} (closing {how})")
        for k, td in enumerate(sol.touchdowns()):
            zk = ", ".join(f"{nm} = {td[nm]:.8f}" for nm in system.state_names)
            print(f"  touchdown {k:<2} t = {td['time']:.6f} s, {td['event']}: {zk}")
    if run.detection is not None:
        print(f"  settling     {run.detection.message}")
    print(f"  multipliers  {mults} (moduli {mods}; per {whole})")
    print(f"  stability    spectral radius {fl.spectral_radius:.8f}: "
          f"{'stable' if fl.stable else 'UNSTABLE'}")
    print(f"  accuracy     residual {sol.residual:.3g}, error estimate {sol.error_estimate:.3g}, "
          f"{'admissible' if sol.admissible else 'inadmissible'}")
    c = run.confirmation
    if c is not None and not math.isfinite(c.observed):
        print(f"  simulation   {c.message}")
    elif c is not None:
        print(f"  simulation   growth {c.observed:.6f} per return vs |leading multiplier| "
              f"{c.predicted:.6f}: {'confirmed' if c.agree else 'NOT confirmed'}")


def _failure_report(setup: ModelSetup, run: _GaitRun, title: str) -> str:
    """Markdown for a gait search that produced no BVP solution at all."""
    pars = "\n".join(
        f"| `{n}` | {v:.10g} | {setup.preset.source(n, setup.overrides)} |"
        for n, v in setup.params.items()
    )
    return (f"# {title}\n\n**No gait:** the search produced no boundary-value problem "
            f"solution to report.\n\nEvidence: {run.message}\n\n## Model\n\n"
            f"- name: `{setup.system.name}`\n\n## Parameters\n\n"
            f"| parameter | value | source |\n| --- | --- | --- |\n{pars}\n")


def _gait_report(setup: ModelSetup, run: _GaitRun, title: str) -> str:
    from edubot_opt.io.report import stability_report

    if run.sol is None:
        return _failure_report(setup, run, title)
    origin = None
    if run.detection is not None:  # --settle: the run the period was read off
        origin = f"settling from --init: {run.detection.message}"
    return stability_report(run.sol, preset=setup.preset, overrides=setup.overrides,
                            confirm=run.confirmation if run.confirmation is not None else False,
                            title=title, origin=origin)


def cmd_fixed_point(args: argparse.Namespace) -> int:
    """``edubot-opt fixed-point``: solve a named gait and report its stability."""
    setup = model_from_args(args)
    edubot = setup.is_edubot
    periodic = args.settle or args.period is not None
    if periodic:
        check_period_options(setup, args)
        gaits: tuple[str, ...] = ()
        energy = period_energy(setup, args)
    else:
        for opt, given in (("--init", args.init is not None),
                           ("--touchdowns", args.touchdowns is not None),
                           ("--max-period", args.max_period is not None)):
            if given:
                raise OptionError(f"{opt} belongs to --settle or --period (the named-gait "
                                  "search starts from the model's seeds or --seed)")
        gait = check_gait(setup, args.gait, ("both",) if edubot else ())
        gaits = tuple(gait_names(setup)) if gait == "both" else (gait,)
        energy = gait_energy(setup, gaits[0], args.energy)
    seed = None
    if args.seed is not None:
        if len(gaits) != 1:
            raise OptionError("--seed starts one gait's search (--gait dominant or --gait "
                              "suppressed), not --gait both")
        seed = _chart_state(setup, args.seed, "--seed")
    if args.sequence is not None and not periodic:
        if len(gaits) != 1:
            raise GaitError("--sequence needs one gait (--gait dominant or --gait suppressed), "
                            "not --gait both")
        if edubot:
            from edubot_opt_problems.edubot import check_gait_word

            check_gait_word(setup.system, gaits[0], args.sequence)  # GaitError: exit 2
    if args.report is not None:
        check_report_path(args.report, create=args.mkdir)

    verbose = not args.json and sys.stderr.isatty()

    def tell(text: str) -> None:
        if verbose:
            print(f"{PROG}: {text}", file=sys.stderr, flush=True)

    if periodic:
        runs = [solve_period_gait(setup, args, energy, tell)]
        gaits = (runs[0].gait,)
    else:
        runs = [_solve(setup, g, energy, args.sequence, tell, seed, args.time_limit)
                for g in gaits]

    problems: list[str] = []
    if args.report is not None:
        name = setup.system.name
        if len(runs) == 1:
            text = _gait_report(setup, runs[0], f"Stability report: {runs[0].gait} gait, {name}")
        else:
            parts = [f"# Stability reports: {' and '.join(gaits)} gaits, {name}", ""]
            for run in runs:
                sub = _gait_report(setup, run, f"{run.gait.capitalize()} gait")
                parts += [("#" + ln) if ln.startswith("#") else ln for ln in sub.splitlines()]
                parts.append("")
            text = "\n".join(parts)
        try:
            with signals.shielded():
                write_text_atomic(args.report, text if text.endswith("\n") else text + "\n")
        except OSError as exc:  # the summary below is printed all the same
            problems.append(f"cannot write --report {args.report}: {exc}")

    if args.json:
        objs = [_gait_json(setup, r) for r in runs]
        if len(objs) == 1:
            out = objs[0]
        else:
            out = {"gaits": objs, "success": all(o["success"] for o in objs),
                   "message": "; ".join(f"{o['gait']}: {o['message']}" for o in objs)}
        out["report"] = None if problems else args.report
        print_json("fixed_point", out, units_json(setup.system, UNITS))
    else:
        for line in params_lines(setup):
            print(line)
        if energy is not None:
            default = (" (of the start state)" if periodic else
                       " (default E0 = M g l0 + M 0.59^2/2)" if edubot else " (default)")
            print(f"energy  {energy:.10g} J" + ("" if args.energy is not None else default))
        for run in runs:
            _print_gait(run, setup.params)
        if args.report is not None and not problems:
            print(f"report  {args.report}")
    for problem in problems:
        error_line(problem)
    if problems:
        return EXIT_USAGE
    return EXIT_OK if all(r.found for r in runs) else EXIT_STOPPED
