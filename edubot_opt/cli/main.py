"""Command line interface ``edubot-opt`` (also ``python -m edubot_opt``).

One module per command (:mod:`~edubot_opt.cli.simulate`,
:mod:`~edubot_opt.cli.fixed_point`, :mod:`~edubot_opt.cli.continue_`,
:mod:`~edubot_opt.cli.sweep`, :mod:`~edubot_opt.cli.figures`,
:mod:`~edubot_opt.cli.control`, :mod:`~edubot_opt.cli.design`), each with its
``add_parser(sub)`` and handler; what they share is in
:mod:`~edubot_opt.cli.common`. This module builds the top-level parser and
dispatches.

Exit codes common to every command: 0 success, 2 usage error (one line on
stderr), 130 interrupted (SIGINT), 143 terminated (SIGTERM); each command's
``--help`` lists its own. A signal is handled the same way whatever library runs
when it arrives (:mod:`edubot_opt.core.signals`): the command saves what it
computed where it saves, and exits 130 or 143.
"""

from __future__ import annotations

import argparse
import os
import sys
import textwrap
from collections.abc import Sequence

from edubot_opt.cli import (
    continue_,
    control,
    design,
    diagram,
    figures,
    fixed_point,
    simulate,
    sweep,
)
from edubot_opt.cli.common import (
    COMMON_EXIT_CODES_TEXT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_STOPPED,
    EXIT_TERMINATED,
    EXIT_USAGE,
    PROG,
    ModelSetup,
    Parser,
    add_common_options,
    error_line,
    glue_negative_values,
    load_models,
    model_from_args,
)
from edubot_opt.core import signals
from edubot_opt.core.errors import EdubotOptError

#: exit code when stdout is closed by its reader (128 + SIGPIPE, as the shell reports it)
EXIT_BROKEN_PIPE = 141

__all__ = ["main", "build_parser", "add_common_options", "model_from_args", "ModelSetup",
           "version", "EXIT_OK", "EXIT_USAGE", "EXIT_STOPPED", "EXIT_FAILED"]

#: the command modules, in the order of the help
COMMANDS = (simulate, fixed_point, continue_, diagram, figures, sweep, control, design)


def version() -> str:
    """The installed distribution's version (``edubot_opt.__version__`` when not installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("edubot_opt")
    except PackageNotFoundError:
        from edubot_opt import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    """The ``edubot-opt`` argument parser (one subparser per command)."""
    models = load_models()
    parser = Parser(
        prog=PROG,
        description="Exact periodic gaits of hybrid legged-locomotion models; by default the\n"
        "EduBot roll model (hybrid, alternating tripod). Every command takes the model\n"
        "options --model, --preset, --set, --small-angle, --liftoff (EduBot) and --json;\n"
        "see 'edubot-opt COMMAND --help'.\n"
        + textwrap.fill("Models (--model): " + ", ".join(models) + ".", 79) + "\n"
        "Angles (roll) are in rad everywhere.",
        epilog=COMMON_EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMANDS:
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``edubot-opt`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code.

    Without ``argv`` this is the program (the ``edubot-opt`` script, ``python -m
    edubot_opt``): once the command has ended, SIGINT and SIGTERM are only recorded,
    so a repeated Ctrl-C cannot turn the exit into a traceback. With ``argv`` (a call
    from Python) the previous signal handlers are restored on return.
    """
    program = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    signals.clear()
    previous = signals.install()
    try:
        return _run(argv)
    finally:
        if program:
            signals.settle()
        else:
            signals.restore(previous)


def _run(argv: list[str]) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(glue_negative_values(argv))
        with signals.quiet_casadi(), signals.converting():
            return int(args.handler(args))
    except SystemExit as exc:  # argparse: --help, --version (0) or a usage error (2, printed)
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else EXIT_USAGE)
    except EdubotOptError as exc:
        error_line(exc)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        with signals.shielded():  # a second Ctrl-C must not cut the line below short
            code = exc.exit_code if isinstance(exc, signals.Interrupted) else EXIT_INTERRUPTED
            name = "terminated" if code == EXIT_TERMINATED else "interrupted"
            print(f"{PROG}: {name}", file=sys.stderr)
        return code
    except BrokenPipeError:
        # the reader of stdout went away (``edubot-opt ... | head``): no traceback, and
        # point stdout at devnull so the interpreter's final flush cannot fail again
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
