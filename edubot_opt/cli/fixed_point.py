"""``edubot-opt fixed-point``: solve a named gait and report its stability."""

from __future__ import annotations

import argparse
import sys
from typing import NamedTuple

from edubot_opt.cli.common import (
    EXIT_OK,
    EXIT_STOPPED,
    PROG,
    ModelSetup,
    add_common_options,
    check_report_path,
    model_from_args,
    model_json,
    one_line,
    params_lines,
    positive_float,
    print_json,
    units_json,
)
from edubot_opt.cli.simulate import spring_role
from edubot_opt.core.errors import (
    GaitError,
    GaitNotFoundError,
    ModelError,
    NoReturnError,
    OptionError,
    ParameterError,
)
from edubot_opt.core.files import write_text_atomic
from edubot_opt.core.jsonio import multiplier_record, multipliers_json

__all__ = ["add_parser", "cmd_fixed_point", "solve_named_gait", "gait_names", "EXIT_CODES_TEXT",
           "UNITS"]

EXIT_CODES_TEXT = """\
exit codes:
  0  every requested gait was found: converged, within tolerance and admissible
  2  usage error: bad option, parameter value, gait name or event sequence
     (one line on stderr)
  3  a requested gait was not found or is inadmissible (the failure and its evidence
     are still printed, and written to --report)
  130  interrupted (Ctrl-C)"""

#: units of the gait quantities in the ``--json`` outputs (beside states and parameters)
UNITS = {"period": "s", "durations": "s", "energy": "J", "multipliers": "",
         "spectral_radius": ""}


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


def solve_named_gait(setup: ModelSetup, gait: str, energy: float | None = None,
                     sequence=None):
    """Solve a named gait of the model: the model's own finder, or its registered seed.

    Raises
    ------
    GaitNotFoundError, ModelError, NoReturnError
        When no BVP solution could be produced at all.
    """
    entry = setup.entry
    if entry.gait_finder is not None:
        return entry.gait_finder(setup.system, setup.params, gait, energy=energy,
                                 sequence=sequence)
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
        "registered with the model (default: its first).",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    fp.add_argument(
        "--gait", default=None, metavar="NAME",
        help="EduBot: dominant (default), suppressed, or both (one after the other, one "
        "report); other models: one of their named gaits (default: the first)",
    )
    fp.add_argument(
        "--energy", type=positive_float, default=None, metavar="E",
        help="conservative models: energy of the gait in J (EduBot default E0 = M g l0 + "
        "M 0.59^2/2)",
    )
    fp.add_argument(
        "--sequence", default=None, metavar="WORD",
        help="event word to impose, quoted, e.g. 'TD1 TD2 MC2 MC1 LO1 LO2 TD2'; a dominant "
        "word runs TD1 ... TD2, a suppressed one TD2 ... TD1",
    )
    fp.add_argument(
        "--report", default=None, metavar="FILE.md",
        help="write the Markdown stability report to FILE.md (atomically)",
    )
    add_common_options(fp)
    fp.set_defaults(handler=cmd_fixed_point)


class _GaitRun(NamedTuple):
    """One requested gait: its solution (None if no BVP was solved) and checks."""

    gait: str
    sol: object
    message: str
    confirmation: object

    @property
    def found(self) -> bool:
        return self.sol is not None and bool(self.sol.success)


def _solve(setup: ModelSetup, gait: str, energy, sequence, tell) -> _GaitRun:
    from edubot_opt.io.report import confirm_by_simulation

    tell(f"solving the {gait} gait ...")
    try:
        sol = solve_named_gait(setup, gait, energy, sequence)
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


def _gait_json(setup: ModelSetup, run: _GaitRun) -> dict:
    """The ``--json`` object of one gait."""
    sol = run.sol
    keys = ("touchdown", "sequence", "durations", "period", "multipliers", "spectral_radius",
            "stable", "residual", "error_estimate", "admissible", "success", "message")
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
    if sol is None:
        out["multipliers"] = []
        out["parameters"] = setup.params
    return out


def _print_gait(run: _GaitRun, params: dict[str, float]) -> None:
    sol = run.sol
    if not run.found:
        print(f"{run.gait} gait: NOT FOUND")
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
    per = "half-stride" if fl.mirrored else "period"
    mults = ", ".join(
        f"{m.real:.8f}" if abs(m.imag) < 1e-14 else f"{m.real:.8f}{m.imag:+.8f}i"
        for m in map(complex, fl.multipliers)
    )
    mods = ", ".join(f"{abs(m):.6f}" for m in fl.multipliers)
    first_what = "first touchdown" if "leg" in first else "first event"
    print(f"{run.gait} gait: found ({sol.message})")
    print(f"  touchdown    {z}")
    print(f"  sequence     {' '.join(sol.sequence)} ({first_what}: {leg})")
    print(f"  period       {sol.period:.10f} s ({per})")
    print(f"  multipliers  {mults} (moduli {mods}; per {per})")
    print(f"  stability    spectral radius {fl.spectral_radius:.8f}: "
          f"{'stable' if fl.stable else 'UNSTABLE'}")
    print(f"  accuracy     residual {sol.residual:.3g}, error estimate {sol.error_estimate:.3g}, "
          f"{'admissible' if sol.admissible else 'inadmissible'}")
    c = run.confirmation
    if c is not None:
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
    return stability_report(run.sol, preset=setup.preset, overrides=setup.overrides,
                            confirm=run.confirmation if run.confirmation is not None else False,
                            title=title)


def cmd_fixed_point(args: argparse.Namespace) -> int:
    """``edubot-opt fixed-point``: solve a named gait and report its stability."""
    setup = model_from_args(args)
    edubot = setup.is_edubot
    gait = check_gait(setup, args.gait, ("both",) if edubot else ())
    gaits = tuple(gait_names(setup)) if gait == "both" else (gait,)
    energy = gait_energy(setup, gaits[0], args.energy)
    if args.sequence is not None:
        if len(gaits) != 1:
            raise GaitError("--sequence needs one gait (--gait dominant or --gait suppressed), "
                            "not --gait both")
        if edubot:
            from edubot_opt_problems.edubot import check_gait_word

            check_gait_word(setup.system, gaits[0], args.sequence)  # GaitError: exit 2
    if args.report:
        check_report_path(args.report)

    verbose = not args.json and sys.stderr.isatty()

    def tell(text: str) -> None:
        if verbose:
            print(f"{PROG}: {text}", file=sys.stderr, flush=True)

    runs = [_solve(setup, g, energy, args.sequence, tell) for g in gaits]

    if args.report:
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
        write_text_atomic(args.report, text if text.endswith("\n") else text + "\n")

    if args.json:
        objs = [_gait_json(setup, r) for r in runs]
        if len(objs) == 1:
            out = objs[0]
        else:
            out = {"gaits": objs, "success": all(o["success"] for o in objs),
                   "message": "; ".join(f"{o['gait']}: {o['message']}" for o in objs)}
        out["report"] = args.report
        print_json("fixed_point", out, units_json(setup.system, UNITS))
    else:
        for line in params_lines(setup):
            print(line)
        if energy is not None:
            default = (" (default E0 = M g l0 + M 0.59^2/2)" if edubot else " (default)")
            print(f"energy  {energy:.10g} J" + ("" if args.energy is not None else default))
        for run in runs:
            _print_gait(run, setup.params)
        if args.report:
            print(f"report  {args.report}")
    return EXIT_OK if all(r.found for r in runs) else EXIT_STOPPED
