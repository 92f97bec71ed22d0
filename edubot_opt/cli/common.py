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
    "positive_int", "nonnegative_int", "positive_float", "nonnegative_float", "finite_float",
    "set_item", "check_writable", "check_report_path", "check_output", "check_plot_stem",
    "check_folder", "file_kind", "add_mkdir_option", "require_edubot",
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


def _int_at_least(text: str, lowest: int) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= {lowest}, got {text!r}"
                                         ) from None
    if n < lowest:
        raise argparse.ArgumentTypeError(f"expected an integer >= {lowest}, got {n}")
    return n


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _int_at_least(text, 1)


def nonnegative_int(text: str) -> int:
    """An integer >= 0."""
    return _int_at_least(text, 0)


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not (v >= 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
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
#: kernel file systems: nothing of a command's output belongs there
_SPECIAL_ROOTS = ("/proc", "/sys")
#: what a file can be found to be (:func:`file_kind`), as a key and a phrase
KIND_EMPTY, KIND_TEXT = "empty", "text"


def add_mkdir_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--mkdir``: create the missing parent folders of the output files."""
    parser.add_argument(
        "--mkdir", action="store_true",
        help="create missing parent folders of the output files (default: they must exist; "
        "checked before any work)")


def file_kind(path: str | os.PathLike) -> tuple[str, str]:
    """``(key, phrase)`` of what the existing file ``path`` is, from its first bytes.

    Keys: ``'empty'``, ``'json:<schema>'`` (an edubot_opt document), ``'json'``,
    ``'netcdf:<schema>'``, ``'netcdf'``, ``'hdf5'``, ``'png'``, ``'pdf'``, ``'text'``,
    ``'binary'``. The phrase names it for an error message ("an edubot_opt.branch
    file", "a netCDF file", ...).
    """
    with open(path, "rb") as fh:
        head = fh.read(65536)
    if not head:
        return KIND_EMPTY, "an empty file"
    if head.startswith((b"CDF\x01", b"CDF\x02")):
        m = re.search(rb"edubot_opt\.[a-z_.]+", head)
        if m:
            schema = m.group().decode()
            return f"netcdf:{schema}", f"an {schema} file (netCDF; edubot-opt sweep --out)"
        return "netcdf", "a netCDF file"
    if head.startswith(b"\x89HDF"):
        return "hdf5", "an HDF5/netCDF-4 file"
    if head.startswith(b"\x89PNG"):
        return "png", "a PNG image"
    if head.startswith(b"%PDF"):
        return "pdf", "a PDF document"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return "binary", "a binary file"
    if text.lstrip().startswith("{"):
        m = re.search(r'"schema"\s*:\s*"([^"]*)"', text)
        if m:
            return f"json:{m.group(1)}", f"an {m.group(1)} file (JSON)"
        return "json", "a JSON file"
    return KIND_TEXT, "a text file"


def _special_root(target: str) -> str | None:
    real = os.path.realpath(target)
    for root in _SPECIAL_ROOTS:
        if real == root or real.startswith(root + os.sep):
            return root
    return None


def _probe_folder(folder: str, option: str, path: str, error) -> None:
    """Raise ``error`` unless a file can be created in ``folder`` (tried, not guessed:
    ``os.access`` says yes to root on a read-only file system)."""
    import tempfile

    try:
        fd, tmp = tempfile.mkstemp(prefix=".edubot-opt-probe-", dir=folder)
    except OSError as exc:
        raise error(f"{option} {path!r}: cannot write in the folder {folder!r} "
                    f"({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(tmp)


def _parent_folder(target: str, option: str, path: str, create: bool, hint: str | None,
                   error) -> str:
    """The existing (or, with ``create``, created) parent folder of ``target``."""
    folder = os.path.dirname(target)
    if os.path.isdir(folder):
        return folder
    if os.path.exists(folder):
        raise error(f"{option} {path!r}: {folder!r} is not a folder")
    if not create:
        how = f" ({hint} creates it)" if hint else ""
        raise error(f"{option} {path!r}: the folder {folder!r} does not exist{how}")
    top = folder
    while not os.path.exists(top):
        top = os.path.dirname(top)
    if not os.path.isdir(top):
        raise error(f"{option} {path!r}: {top!r} is not a folder")
    _probe_folder(top, option, path, error)
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise error(f"{option} {path!r}: cannot create the folder {folder!r} "
                    f"({exc.strerror or exc})") from None
    return folder


def check_output(path: str, option: str, *, create: bool = False,
                 kinds: Sequence[str] | None = None, what: str = "file",
                 hint: str | None = "--mkdir", error=None) -> str:
    """Check that the output file ``path`` of ``option`` can be written, before any work.

    Refused (``error``, default :class:`ParameterError`; exit 2): an empty name, a
    name ending in a folder separator, a path under ``/proc`` or ``/sys``, an
    existing folder, device, FIFO or socket, an existing file whose kind
    (:func:`file_kind`) is not in ``kinds`` (so a file of another kind is never
    overwritten), a missing parent folder (created only with ``create``) and a
    folder in which no file can be created.

    Parameters
    ----------
    kinds
        :func:`file_kind` keys an existing file may have (default: any).
    what
        What the option writes, for the messages ("branch file", "report").
    hint
        The option that creates missing folders, named in the message.

    Returns
    -------
    str
        The absolute path.
    """
    error = error or ParameterError
    if not isinstance(path, str) or not path.strip():
        raise error(f"{option} needs a {what} name, got {path!r}")
    target = os.path.abspath(path)
    if os.path.isdir(target):
        raise error(f"{option} {path!r} is a directory; give a {what} name")
    if path.endswith(("/", os.sep)):
        raise error(f"{option} {path!r} ends with a folder separator; give a {what} name")
    root = _special_root(target)
    if root is not None:
        raise error(f"{option} {path!r} is under {root} (a kernel file system); give a {what} "
                    "in an ordinary folder")
    if os.path.lexists(target):
        import stat

        mode = os.stat(target).st_mode if os.path.exists(target) else 0
        if not stat.S_ISREG(mode):
            raise error(f"{option} {path!r} exists and is not a regular file (a device, FIFO, "
                        "socket or broken link); it is not replaced")
        if kinds is not None:
            try:
                key, phrase = file_kind(target)
            except OSError as exc:
                raise error(f"{option} {path!r}: cannot read the existing file "
                            f"({exc.strerror or exc})") from None
            if key not in kinds:
                raise error(f"{option} {path!r} exists and is {phrase}, not a {what}; it is "
                            "not overwritten (remove it or give another name)")
    folder = _parent_folder(target, option, path, create, hint, error)
    _probe_folder(folder, option, path, error)
    return target


def check_writable(path: str, option: str, create: bool = False, *,
                   kinds: Sequence[str] | None = None, what: str = "file",
                   hint: str | None = None) -> None:
    """Raise :class:`ParameterError` unless ``path`` can be written (checked before solving).

    With ``create`` the missing parent folders are created now (``--plot``,
    ``--mkdir``); otherwise the parent folder must exist (``--out``). See
    :func:`check_output` for what is refused.
    """
    check_output(path, option, create=create, kinds=kinds, what=what, hint=hint)


#: kinds of an existing file that a plot of each format may replace
_PLOT_KINDS = {"png": (KIND_EMPTY, "png"), "pdf": (KIND_EMPTY, "pdf")}


def check_plot_stem(stem: str, suffixes: Sequence[str], option: str = "--plot",
                    create: bool = False, formats: Sequence[str] = ("png", "pdf")) -> None:
    """Check every figure ``STEM_SUFFIX.FORMAT`` a ``--plot STEM`` writes (before any work)."""
    if not isinstance(stem, str) or not stem.strip():
        raise ParameterError(f"{option} needs a file-name stem, got {stem!r}")
    if stem.endswith(("/", os.sep)):
        raise ParameterError(f"{option} {stem!r} ends with a folder separator; give a "
                             "file-name stem such as plots/run1")
    for suffix in suffixes:
        for fmt in formats:
            check_output(f"{stem}_{suffix}.{fmt}", option, create=create,
                         kinds=_PLOT_KINDS.get(fmt), what=f"{fmt.upper()} figure",
                         hint="--mkdir")


def check_folder(path: str, option: str, create: bool = False, hint: str | None = "--mkdir"
                 ) -> str:
    """Check an output folder: it exists and takes files, or its parent does (before any work).

    The folder itself is created by the command; its missing parents only with
    ``create``. Raises :class:`OptionError`.
    """
    if not isinstance(path, str) or not path.strip():
        raise OptionError(f"{option} needs a folder name, got {path!r}")
    target = os.path.abspath(path)
    root = _special_root(target)
    if root is not None:
        raise OptionError(f"{option} {path!r} is under {root} (a kernel file system); give an "
                          "ordinary folder")
    if os.path.exists(target):
        if not os.path.isdir(target):
            raise OptionError(f"{option} {path!r} exists and is not a directory")
        _probe_folder(target, option, path, OptionError)
        return target
    folder = _parent_folder(target, option, path, create, hint, OptionError)
    _probe_folder(folder, option, path, OptionError)
    return target


def check_report_path(path: str, create: bool = False) -> None:
    """Raise :class:`OptionError` unless the ``--report`` file can be written.

    An existing report is replaced only if it is text (never a data file or a figure).
    """
    check_output(path, "--report", create=create, kinds=(KIND_EMPTY, KIND_TEXT),
                 what="report file", hint="--mkdir", error=OptionError)


def save_interrupted(result, path, save, exc: BaseException) -> None:
    """Mark a branch or curve interrupted by the signal behind ``exc``, save it, say so.

    ``save(result, path)`` writes it (atomically); the message on standard error
    names the signal, the points kept and how to go on.
    """
    how = "SIGTERM" if getattr(exc, "exit_code", 130) == 143 else "SIGINT (Ctrl-C)"
    result.status, result.message = "interrupted", f"interrupted by {how}"
    save(result, path)
    n = len(result.points)
    print(f"{PROG}: saved {n} point{'s' if n != 1 else ''} to {path} (status "
          "interrupted; --resume continues it)", file=sys.stderr, flush=True)


def save_final(result, path, save, problems: list[str]) -> str | None:
    """Save a finished branch or curve to ``path`` (``None``: not asked).

    A write error does not lose the result, which is still reported: it is
    appended to ``problems`` (one line each, printed after the result) and
    ``None`` returned; else what ``save`` returned (the format written).
    """
    if path is None:
        return None
    try:
        return save(result, path)
    except OSError as exc:
        problems.append(f"cannot write --out {path}: {exc}")
        return None
