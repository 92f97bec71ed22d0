"""``edubot-opt figures``: regenerate the paper's figures and the claims summary."""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict

from edubot_opt.cli.common import (
    EXIT_INCOMPLETE,
    EXIT_OK,
    add_common_options,
    add_mkdir_option,
    check_folder,
    model_from_args,
    model_json,
    print_json,
    units_json,
)
from edubot_opt.core.errors import OptionError

__all__ = ["add_parser", "cmd_figures", "EXIT_CODES_TEXT", "incomplete"]

EXIT_CODES_TEXT = f"""\
exit codes:
  0  every figure, the Table 1 comparison and every claim verdict were produced
  2  usage error: bad option, preset or parameter value (one line on stderr)
  {EXIT_INCOMPLETE}  incomplete: a figure or the Table 1 comparison was skipped, or a claim's
     verdict could not be computed (its input is missing); the rest is still
     written and the gaps are printed (and in the notes of summary.md)
  130  interrupted (Ctrl-C, SIGINT); the full run's diagram (DIR/diagram_k1.json)
       keeps what was computed and a re-run resumes it
  143  terminated (SIGTERM); as for 130"""

#: evidence of an ``undetermined`` claim whose input is missing (an error upstream),
#: as opposed to a genuine undetermined verdict (neutral stability, mixed trend)
_MISSING_EVIDENCE = ("gait not found", "the perturbation runs are missing")

#: the paper's spring constants, which make_figures sets on top of the preset
_PAPER_K = ("k1", "k2")


def add_parser(sub) -> None:
    """Register ``edubot-opt figures`` on the subparsers object ``sub``."""
    fp = sub.add_parser(
        "figures",
        help="regenerate the paper's figures and a summary with the claims table",
        description="Regenerate every figure (PNG and PDF) of the paper reproduction (Figs. 3-9,\n"
        "the Table 1 comparison) and a one-page summary.md with the claims table computed\n"
        "from the results. --quick uses coarser grids and no continuation (for CI).\n"
        "The reproduction uses the EduBot models (damped and conservative, nonlinear,\n"
        "rest-length liftoff) with the paper's k1 = 1000, k2 = 2000 N/m set on top of the\n"
        "preset: --model other than damped, --small-angle, --liftoff unilateral and\n"
        "--set k1/k2 are usage errors. Angles (roll) are in rad.",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    fp.add_argument("--out", default="figures", metavar="DIR",
                    help="output directory (default: ./figures), created if missing; its "
                    "parent must exist (or --mkdir) and DIR must take files, checked before "
                    "any work")
    add_mkdir_option(fp)
    fp.add_argument("--quick", action="store_true", help="coarser grids, no continuation")
    add_common_options(
        fp, preset_default="edubot-paper",
        model_help="damped only (the paper's model; the reproduction also uses its "
        "conservative counterpart)")
    fp.set_defaults(handler=cmd_figures)


def incomplete(res) -> list[str]:
    """What a :class:`~edubot_opt.paper.figures.FiguresResult` promised but lacks.

    Every note of ``make_figures`` is a skipped or failed figure (the Table 1
    comparison included); a claim counts when its verdict is ``undetermined``
    because its input is missing.
    """
    gaps = list(res.notes)
    for c in res.claims:
        if c.verdict == "undetermined" and c.evidence.startswith(_MISSING_EVIDENCE):
            gaps.append(f"claim ({c.key}) undetermined: {c.evidence}")
    return gaps


def cmd_figures(args: argparse.Namespace) -> int:
    """``edubot-opt figures``: regenerate every figure and the summary."""
    from pathlib import Path

    from edubot_opt.paper.figures import make_figures

    if args.model != "damped":
        raise OptionError(f"figures reproduces the EduBot paper (--model damped); --model "
                          f"{args.model} is not supported")
    fixed = [n for n, _ in args.overrides if n in _PAPER_K]
    if fixed:
        raise OptionError(f"--set {fixed[0]}: figures uses the paper's k1 = 1000, k2 = 2000 "
                          "N/m (its figures vary k1 themselves)")
    setup = model_from_args(args)  # a usage error before any work
    if args.small_angle or args.liftoff != "rest_length":
        raise OptionError("figures uses the nonlinear model with rest-length liftoff (the "
                          "paper's); --small-angle and --liftoff unilateral are not supported")
    check_folder(args.out, "--out", create=args.mkdir)  # OptionError before any work
    out = Path(args.out)
    # the preset's name keeps its provenance in summary.md; --set passes the resolved values
    preset = dict(setup.params) if setup.overrides else setup.preset.name
    log = None if args.json else (lambda line: print(line, file=sys.stderr, flush=True))
    res = make_figures(out, quick=args.quick, preset=preset, log=log)
    claims = [asdict(c) for c in res.claims]
    gaps = incomplete(res)
    if args.json:
        print_json("figures", {
            "model": model_json(setup), "parameters": res.results.params,
            "overrides": setup.overrides, "out_dir": res.out_dir, "summary": res.summary,
            "files": {k: [str(p) for p in v] for k, v in res.files.items()},
            "claims": claims, "notes": list(res.notes), "omitted": list(res.omitted),
            "incomplete": gaps,
            "success": not gaps, "timings": res.timings,
        }, units_json(setup.system, {"timings": "s"}))
    else:
        print(f"figures  {len(res.files)} written to {res.out_dir}")
        print(f"summary  {res.summary}")
        for c in claims:
            print(f"  ({c['key']}) {c['verdict']:<12} {c['statement']}")
        for what in res.omitted:
            print(f"omitted  {what}")
        for gap in gaps:
            print(f"missing  {gap}")
    return EXIT_INCOMPLETE if gaps else EXIT_OK
