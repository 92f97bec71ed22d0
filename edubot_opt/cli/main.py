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
import importlib
import os
import sys
import textwrap
from collections.abc import Sequence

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

#: command name -> its module (in the order of the help); a command imports only its
#: own module, so ``fixed-point`` does not pay for the optimiser or the sweep stack
COMMAND_MODULES = {
    "simulate": "edubot_opt.cli.simulate",
    "fixed-point": "edubot_opt.cli.fixed_point",
    "continue": "edubot_opt.cli.continue_",
    "curve": "edubot_opt.cli.curve",
    "diagram": "edubot_opt.cli.diagram",
    "figures": "edubot_opt.cli.figures",
    "sweep": "edubot_opt.cli.sweep",
    "control": "edubot_opt.cli.control",
    "optimize": "edubot_opt.cli.design",
}


def version() -> str:
    """The installed distribution's version (``edubot_opt.__version__`` when not installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("edubot_opt")
    except PackageNotFoundError:
        from edubot_opt import __version__

        return __version__


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``edubot-opt`` argument parser (one subparser per command).

    With ``command`` (a name of :data:`COMMAND_MODULES`) only that command's
    subparser is built and only its module imported (what :func:`main` does when
    the first argument names a command; the top-level help needs them all).
    """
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
    names = [command] if command in COMMAND_MODULES else list(COMMAND_MODULES)
    for name in names:
        importlib.import_module(COMMAND_MODULES[name]).add_parser(sub)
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
        parser = build_parser(argv[0] if argv else None)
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
