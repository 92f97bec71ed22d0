"""What every ``edubot-opt`` command shares: parser, argument types, model options, output.

A command module registers its subparser with ``add_parser(sub)``, adds the model
options with :func:`add_common_options` and turns them into a model and a
validated parameter set with :func:`model_from_args`. Models come from the
registry (:func:`edubot_opt.model.registry.register_model`); the built-in ones
are registered by importing :mod:`edubot_opt_problems` (:func:`load_models`).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import pkgutil
import re
import sys
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from edubot_opt.core.errors import OptionError, ParameterError
from edubot_opt.core.jsonio import dumps
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.model.presets import Preset, get_preset
from edubot_opt.model.registry import ModelEntry, get_model, model_names

__all__ = [
    "PROG", "EXIT_OK", "EXIT_USAGE", "EXIT_STOPPED", "EXIT_FAILED", "EXIT_INCOMPLETE",
    "EXIT_INTERRUPTED", "EXIT_TERMINATED", "COMMON_EXIT_CODES_TEXT", "Parser", "add_common_options",
    "model_from_args", "ModelSetup", "load_models", "print_json", "units_json", "model_json",
    "positive_int", "positive_float", "finite_float", "set_item", "check_writable",
    "check_report_path", "require_edubot",
]

PROG = "edubot-opt"
EXIT_OK, EXIT_USAGE, EXIT_STOPPED, EXIT_FAILED = 0, 2, 3, 4
#: ``figures``: something it promises (a figure, the Table 1 comparison, a verdict) is missing
EXIT_INCOMPLETE = 4
#: Ctrl-C (128 + SIGINT)
EXIT_INTERRUPTED = 130
#: SIGTERM (128 + 15)
EXIT_TERMINATED = 143

#: exit codes every command shares (each command's --help adds its own)
COMMON_EXIT_CODES_TEXT = """\
exit codes (every command; see 'edubot-opt COMMAND --help' for the others):
  0    success
  2    usage error: bad option, parameter value, model or start state (one line on stderr)
  130  interrupted (Ctrl-C, SIGINT); what was computed is saved where the command saves
  143  terminated (SIGTERM); as for 130"""

#: version of the ``--json`` objects (``"schema": "edubot_opt.<command>"``)
SCHEMA_VERSION = 1

#: touchdown rate of the paper's Fig. 5 slice, the default EduBot start
DEFAULT_HD = -0.59


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (no usage block) and exit 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{PROG}: error: {one_line(message)} (see '{self.prog} --help')\n")


def one_line(text: object) -> str:
    """``text`` with every run of white space (newlines too) as one blank."""
    return " ".join(str(text).split())


def error_line(text: object) -> None:
    """Print ``edubot-opt: error: TEXT`` (one line) on stderr."""
    print(f"{PROG}: error: {one_line(text)}", file=sys.stderr)


# ------------------------------------------------------------ argument types
def set_item(text: str) -> tuple[str, str]:
    """``NAME=VALUE``; the value is validated later against the model's parameter."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip() or not value.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name.strip(), value.strip()


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {n}")
    return n


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def finite_float(text: str) -> float:
    """A finite number."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


# Options whose value may start with '-' (a negative number): argparse would
# take '--init -0.05,-0.59,0' for two options, so such pairs are glued with '='.
_NEGATIVE_OK = ("--init", "--seed")
_NUMBERISH = re.compile(r"^-[0-9.]")


def glue_negative_values(argv: Sequence[str]) -> list[str]:
    """``argv`` with ``--init -0.1,...`` written as ``--init=-0.1,...``."""
    out: list[str] = []
    it = iter(argv)
    for a in it:
        if a in _NEGATIVE_OK:
            nxt = next(it, None)
            if nxt is not None and _NUMBERISH.match(nxt):
                out.append(f"{a}={nxt}")
                continue
            out.append(a)
            if nxt is not None:
                out.append(nxt)
            continue
        out.append(a)
    return out


# ------------------------------------------------------------ models
_LOADED = [False]


def load_models() -> list[str]:
    """Import every module of :mod:`edubot_opt_problems` (their imports register the models).

    EduBot first, so its variants lead the ``--model`` choices. Returns the
    registered model names (models registered at run time included).
    """
    if not _LOADED[0]:
        import edubot_opt_problems

        importlib.import_module("edubot_opt_problems.edubot")
        for mod in pkgutil.iter_modules(edubot_opt_problems.__path__):
            importlib.import_module(f"edubot_opt_problems.{mod.name}")
        _LOADED[0] = True
    return model_names()


def add_common_options(parser: argparse.ArgumentParser, preset_default: str | None = None,
                       model_help: str | None = None) -> None:
    """Add the model options shared by every subcommand to ``parser``.

    ``preset_default`` replaces the model's default preset; ``model_help``
    the help of ``--model``.
    """
    names = load_models()
    g = parser.add_argument_group("model and parameters")
    g.add_argument(
        "--model", choices=names, default="damped", metavar="MODEL",
        help=model_help or "model (default: damped): " + ", ".join(names) + ". damped and "
        "conservative are the EduBot roll model with dampers B1, B2 and stiffness gamma*k "
        "after maximum compression, or springs only (eq. 7)",
    )
    g.add_argument(
        "--preset", default=preset_default, metavar="NAME",
        help="parameter preset (default: "
        + (preset_default or "the model's own; edubot for EduBot, k1 and k2 from the paper")
        + ")",
    )
    g.add_argument(
        "--set", dest="overrides", action="append", default=[], type=set_item,
        metavar="NAME=VALUE",
        help="override one parameter of the model (repeatable); EduBot: M J w l0 g k1 k2 B1 "
        "B2 gamma (B1, B2, gamma only in the damped model); J follows M w^2/3 unless set",
    )
    g.add_argument(
        "--small-angle", action="store_true",
        help="EduBot: use sin th = th, cos th = 1 (the linear regimes of corrected eq. 14-16)",
    )
    g.add_argument(
        "--liftoff", choices=("rest_length", "unilateral"), default="rest_length",
        help="EduBot: a leg lifts off at rest length (default) or when its force reaches 0",
    )
    g.add_argument(
        "--json", action="store_true",
        help="print one JSON object on stdout instead of text (no progress bar); it carries "
        "'schema', 'schema_version' and the 'units' of its quantities (angles in rad)",
    )


class ModelSetup(NamedTuple):
    """What :func:`model_from_args` builds from the common options."""

    system: HybridSystem
    params: dict[str, float]  #: validated values of the model's parameters
    preset: Preset
    overrides: dict[str, float]  #: validated ``--set`` values
    entry: ModelEntry | None = None  #: the registered model

    @property
    def p(self) -> np.ndarray:
        """Parameter vector in the model's order."""
        return np.array([self.params[n] for n in self.system.parameter_names])

    @property
    def is_edubot(self) -> bool:
        """Whether the model is the EduBot roll model (the paper's commands need it)."""
        return self.system.info.get("family") == "edubot"


def _defaults_preset(system: HybridSystem, name: str) -> Preset:
    return Preset(f"{name}-defaults", {p.name: p.default for p in system.parameters},
                  {p.name: "model default" for p in system.parameters},
                  description=f"default parameter values of the {name} model")


def build_model(args: argparse.Namespace) -> tuple[ModelEntry, HybridSystem]:
    """The registered model ``--model`` names, built with the model options it accepts."""
    entry = get_model(args.model)
    opts = {}
    for opt, value, default in (("small_angle", getattr(args, "small_angle", False), False),
                                ("liftoff", getattr(args, "liftoff", "rest_length"),
                                 "rest_length")):
        if opt in entry.options:
            opts[opt] = value
        elif value != default:
            flag = "--" + opt.replace("_", "-")
            raise OptionError(f"{flag} is an option of the EduBot models; the {entry.name} "
                              "model does not take it")
    return entry, entry.build(**opts)


def model_from_args(args: argparse.Namespace) -> ModelSetup:
    """Model and validated parameters from the common options.

    Raises
    ------
    ParameterError
        Unknown preset or parameter name, or a value outside its valid range.
    OptionError
        A model option the model does not take.
    """
    load_models()
    entry, system = build_model(args)
    preset_name = args.preset or entry.preset
    preset = get_preset(preset_name) if preset_name else _defaults_preset(system, entry.name)
    names = system.parameter_names
    overrides: dict[str, float] = {}
    for name, raw in args.overrides:
        if name not in names:
            if name in preset.values:
                raise ParameterError(
                    f"the {args.model} model has no parameter {name} (only the damped model "
                    f"has dampers and energy addition); its parameters are: {', '.join(names)}"
                    if entry.family == "edubot" else
                    f"the {args.model} model has no parameter {name}; its parameters are: "
                    f"{', '.join(names)}"
                )
            preset.resolve({name: raw})  # raises the preset's unknown-name error
            system.parameter(name)  # a model-only name the preset lacks would pass; this raises
        overrides[name] = system.parameter(name).validate(raw)
    in_preset = {k: v for k, v in overrides.items() if k in preset.values}
    resolved = preset.resolve(in_preset)
    values = {**{k: v for k, v in resolved.items() if k in names}, **overrides}
    p = system.param_vector(values)  # validates derived values (J) too
    return ModelSetup(system, system.param_dict(p), preset, overrides, entry)


def require_edubot(setup: ModelSetup, command: str) -> None:
    """Raise :class:`OptionError` (exit 2) unless the model is an EduBot variant."""
    if not setup.is_edubot:
        raise OptionError(f"{command} works on the EduBot models (--model damped or "
                          f"conservative), not on {setup.system.name}")


# ------------------------------------------------------------ output
def model_json(setup: ModelSetup) -> dict:
    """The ``"model"`` object of every ``--json`` output."""
    info = setup.system.info
    return {
        "name": setup.system.name,
        "model": setup.entry.name if setup.entry is not None else None,
        "family": info.get("family"),
        "variant": info.get("variant"),
        "small_angle": info.get("small_angle"),
        "liftoff": info.get("liftoff"),
        "preset": setup.preset.name,
    }


def units_json(system: HybridSystem | None, extra: Mapping[str, str] | None = None) -> dict:
    """Units of the printed quantities: states and parameters of ``system``, then ``extra``."""
    units: dict[str, str] = {}
    if system is not None:
        units.update({s.name: s.unit for s in system.states})
        units.update({p.name: p.unit for p in system.parameters})
    units.update(extra or {})
    return units


def print_json(command: str, payload: Mapping, units: Mapping[str, str],
               indent: int | None = None) -> None:
    """Print the ``--json`` object of ``command`` (through :func:`edubot_opt.core.jsonio.dumps`)."""
    print(dumps({"schema": f"edubot_opt.{command}", "schema_version": SCHEMA_VERSION,
                 **payload, "units": dict(units)}, indent=indent))


def params_lines(setup: ModelSetup) -> list[str]:
    """The ``model`` and ``params`` lines of the text outputs."""
    params = setup.params
    pars = " ".join(f"{n}={params[n]:.6g}{'*' if n in setup.overrides else ''}"
                    for n in setup.system.parameter_names)
    return [f"model   {setup.system.name} (preset {setup.preset.name}; * = set by user)",
            f"params  {pars}"]


# ------------------------------------------------------------ output files
def check_writable(path: str, option: str, create: bool) -> None:
    """Raise :class:`ParameterError` unless ``path`` can be written (checked before solving).

    With ``create`` the missing parent directories may be made (``--plot``);
    otherwise the parent directory must exist (``--out``).
    """
    target = os.path.abspath(path)
    if os.path.isdir(target):
        raise ParameterError(f"{option} {path!r} is a directory; give a file name")
    folder = os.path.dirname(target)
    while create and not os.path.exists(folder):
        folder = os.path.dirname(folder)
    if not os.path.isdir(folder):
        raise ParameterError(f"{option} {path!r}: the directory {folder!r} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ParameterError(f"{option} {path!r}: the directory {folder!r} is not writable")


def check_report_path(path: str) -> None:
    """Raise :class:`OptionError` unless the ``--report`` file can be written."""
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise OptionError(f"--report {path!r} is a directory; give a file name such as report.md")
    if not os.path.isdir(folder):
        raise OptionError(f"--report {path!r}: the folder {folder!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise OptionError(f"--report {path!r}: the folder {folder!r} is not writable")
