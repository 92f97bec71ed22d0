"""Command line interface ``edubot-opt`` (also ``python -m edubot_opt``).

Every subcommand takes the same model options (:func:`add_common_options`) and
turns them into a model and a validated parameter set with
:func:`model_from_args`, so new subcommands (fixed point, continuation,
figures) only add their own options and a handler.

Exit codes
----------
0
    success (a simulation reached the requested number of touchdowns)
2
    usage error: a bad option, parameter value or start state (one line on stderr)
3
    the simulation stopped early for a physical reason (roll-over, body on the
    ground, Zeno behaviour, time limit, event budget); the status is printed
4
    the ODE solver failed (numerical, not physical)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from edubot_opt.core.errors import EdubotOptError, ParameterError, StateError
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.model.presets import Preset, get_preset
from edubot_opt.sim.simulate import SimOptions, SimStatus, SimulationResult, simulate

__all__ = ["main", "build_parser", "add_common_options", "model_from_args", "ModelSetup"]

PROG = "edubot-opt"
EXIT_OK, EXIT_USAGE, EXIT_STOPPED, EXIT_FAILED = 0, 2, 3, 4

EXIT_CODES_TEXT = """\
exit codes:
  0  completed (the requested number of touchdowns was reached)
  2  usage error: bad option, parameter value or start state (one line on stderr)
  3  the simulation stopped early for a physical reason: roll-over, body on the
     ground, Zeno behaviour, time limit or event budget (the status is printed)
  4  the ODE solver failed (numerical, not physical)"""

#: touchdown rate of the paper's Fig. 5 slice, the default start
DEFAULT_HD = -0.59


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (no usage block) and exit 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{PROG}: error: {_one_line(message)} (see '{self.prog} --help')\n")


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


# ------------------------------------------------------------ option types
def _set_item(text: str) -> tuple[str, str]:
    """``NAME=VALUE``; the value is validated later against the model's parameter."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip() or not value.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name.strip(), value.strip()


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {n}")
    return n


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def _init_state(text: str) -> tuple[float, float, float]:
    """``TH,HD,THD``: roll angle (rad), vertical rate (m/s), roll rate (rad/s)."""
    parts = text.split(",")
    bad = argparse.ArgumentTypeError(
        f"expected three comma-separated finite numbers TH,HD,THD (rad, m/s, rad/s), got {text!r}"
    )
    if len(parts) != 3:
        raise bad
    try:
        vals = tuple(float(s) for s in parts)
    except ValueError:
        raise bad from None
    if not all(math.isfinite(v) for v in vals):
        raise bad
    return vals  # type: ignore[return-value]


# Options whose value may start with '-' (a negative number): argparse would
# take '--init -0.05,-0.59,0' for two options, so such pairs are glued with '='.
_NEGATIVE_OK = ("--init",)
_NUMBERISH = re.compile(r"^-[0-9.]")


def _glue_negative_values(argv: Sequence[str]) -> list[str]:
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


# ------------------------------------------------------------ common options
def add_common_options(parser: argparse.ArgumentParser) -> None:
    """Add the model options shared by every subcommand to ``parser``."""
    g = parser.add_argument_group("model and parameters")
    g.add_argument(
        "--preset", default="edubot", metavar="NAME",
        help="parameter preset (default: edubot, the values of docs/model.md)",
    )
    g.add_argument(
        "--set", dest="overrides", action="append", default=[], type=_set_item,
        metavar="NAME=VALUE",
        help="override one parameter (repeatable); names: M J w l0 g k1 k2 B1 B2 gamma "
        "(B1, B2, gamma only in the damped model). J follows M w^2/3 unless set",
    )
    g.add_argument(
        "--model", choices=("damped", "conservative"), default="damped",
        help="damped: dampers B1, B2 and stiffness gamma*k after maximum compression "
        "(default); conservative: springs only (eq. 7)",
    )
    g.add_argument(
        "--small-angle", action="store_true",
        help="use sin th = th, cos th = 1 (the linear regimes of corrected eq. 14-16)",
    )
    g.add_argument(
        "--liftoff", choices=("rest_length", "unilateral"), default="rest_length",
        help="a leg lifts off at rest length (default) or when its force reaches 0",
    )
    g.add_argument(
        "--json", action="store_true",
        help="print one JSON object on stdout instead of text (no progress bar)",
    )


class ModelSetup(NamedTuple):
    """What :func:`model_from_args` builds from the common options."""

    system: HybridSystem
    params: dict[str, float]  #: validated values of the model's parameters
    preset: Preset
    overrides: dict[str, float]  #: validated ``--set`` values

    @property
    def p(self) -> np.ndarray:
        """Parameter vector in the model's order."""
        return np.array([self.params[n] for n in self.system.parameter_names])


def model_from_args(args: argparse.Namespace) -> ModelSetup:
    """Model and validated parameters from the common options.

    Raises
    ------
    ParameterError
        Unknown preset or parameter name, or a value outside its valid range.
    """
    from edubot_opt_problems.edubot import edubot_model  # registers the presets

    preset = get_preset(args.preset)
    system = edubot_model(args.model, small_angle=args.small_angle, liftoff=args.liftoff)
    names = system.parameter_names
    overrides: dict[str, float] = {}
    for name, raw in args.overrides:
        if name not in names:
            if name in preset.values:
                raise ParameterError(
                    f"the {args.model} model has no parameter {name} (only the damped model "
                    f"has dampers and energy addition); its parameters are: {', '.join(names)}"
                )
            preset.resolve({name: raw})  # raises the preset's unknown-name error
            system.parameter(name)  # a model-only name the preset lacks would pass; this raises
        overrides[name] = system.parameter(name).validate(raw)
    in_preset = {k: v for k, v in overrides.items() if k in preset.values}
    values = {**preset.resolve(in_preset), **overrides}
    p = system.param_vector(values)  # validates derived values (J) too
    return ModelSetup(system, system.param_dict(p), preset, overrides)


def _model_json(setup: ModelSetup) -> dict:
    info = setup.system.info
    return {
        "name": setup.system.name,
        "variant": info.get("variant"),
        "small_angle": info.get("small_angle"),
        "liftoff": info.get("liftoff"),
        "preset": setup.preset.name,
    }


# ------------------------------------------------------------ simulate
def check_touchdown_start(system: HybridSystem, p: np.ndarray, x0: np.ndarray) -> None:
    """Raise :class:`StateError` unless ``x0`` starts with a touchdown on the section.

    The state must be on the safe side of every terminal condition (not rolled
    over) and a section transition of the section's ``pre_mode`` must fire at
    once (the landing leg compresses).
    """
    sec = system.require_section()
    trs = system.transitions_from(sec.pre_mode)
    g = np.asarray(system.function("guards", sec.pre_mode)(x0, p)).ravel()
    r = np.asarray(system.function("guard_rates", sec.pre_mode)(x0, p)).ravel()
    # guards are the mode's transitions, then the terminal conditions
    for term, gt in zip(system.terminals, g[len(trs):], strict=True):
        if term.direction * gt >= 0:
            raise StateError(
                f"the start state is not admissible: its terminal condition {term.name} "
                f"already holds ({term.message})"
            )
    tol = SimOptions().guard_tol * max(1.0, float(np.max(np.abs(x0))))
    landing = [
        (tr, r[k]) for k, tr in enumerate(trs)
        if (sec.pre_mode, tr.name) in sec.transitions and abs(g[k]) <= tol
    ]
    if not any(tr.direction * rate > 0 for tr, rate in landing):
        rates = ", ".join(
            f"leg {tr.info['leg']} compression rate {rate:.4g} m/s" if "leg" in tr.info
            else f"rate of the {tr.name} guard {rate:.4g}"
            for tr, rate in landing
        )
        raise StateError(
            f"the start state is not a touchdown: the landing leg does not compress "
            f"({rates or 'no leg is at its rest length'}); a touchdown needs "
            "hd < w cos(th) thd if th >= 0 (leg 1 lands), hd < -w cos(th) thd if th <= 0 (leg 2)"
        )


def _spring_role(spring: str, params: dict[str, float]) -> str:
    other = "k2" if spring == "k1" else "k1"
    k, ko = params.get(spring), params.get(other)
    if k is None or ko is None or k == ko:
        return ""
    return "soft" if k < ko else "stiff"


def _touchdown_rows(res: SimulationResult, params: dict[str, float]) -> list[dict]:
    names = res.system.state_names
    rows = []
    for i, ev in enumerate(res.section_events):
        row = {"k": i, "t": ev.time}
        row.update({n: float(v) for n, v in zip(names, ev.state_before, strict=True)})
        spring = str(ev.info.get("spring", ""))
        row.update({"leg": ev.info.get("leg"), "spring": spring,
                    "soft": _spring_role(spring, params) == "soft"})
        rows.append(row)
    return rows


def _last_half_stride(res: SimulationResult) -> list[str]:
    """Events of the last complete half-stride (touchdown to touchdown, both included).

    If the run stopped before completing one, the events since the last touchdown.
    """
    idx = [i for i, e in enumerate(res.events) if e.section]
    if res.ok and len(idx) >= 2:
        return [e.name for e in res.events[idx[-2]: idx[-1] + 1]]
    start = idx[-1] if idx else 0
    return [e.name for e in res.events[start:]]


def _exit_code(status: SimStatus) -> int:
    if status is SimStatus.COMPLETED:
        return EXIT_OK
    if status is SimStatus.FAILED:
        return EXIT_FAILED
    return EXIT_STOPPED


def cmd_simulate(args: argparse.Namespace) -> int:
    """``edubot-opt simulate``: run from a touchdown and list every touchdown."""
    from edubot_opt_problems.edubot import static_equilibrium, touchdown_state

    setup = model_from_args(args)
    system, params = setup.system, setup.params
    if args.init is None:
        try:
            th0 = float(static_equilibrium(params)[2])
        except ValueError as exc:
            raise StateError(
                f"no default start state: {exc}; give one with --init TH,HD,THD"
            ) from None
        th, hd, thd = th0, DEFAULT_HD, 0.0
    else:
        th, hd, thd = args.init
    x0 = touchdown_state(system, setup.p, hd, th, thd)
    check_touchdown_start(system, setup.p, x0)
    n = args.touchdowns
    t_max = args.t_max if args.t_max is not None else 5.0 + 1.0 * n
    options = SimOptions(t_max=t_max)

    bar = None
    if not args.json and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=n, unit="touchdown", file=sys.stderr, leave=False)

    def progress(k: int) -> None:
        bar.update(k - bar.n)

    try:
        res = simulate(
            system, x0, system.require_section().pre_mode, setup.p,
            section_crossings=n, options=options, progress=progress if bar else None,
        )
    finally:
        if bar is not None:
            bar.close()

    rows = _touchdown_rows(res, params)
    last = _last_half_stride(res)
    if args.json:
        out = {
            "model": _model_json(setup),
            "parameters": params,
            "overrides": setup.overrides,
            "start": {"th": th, "hd": hd, "thd": thd},
            "touchdowns": rows,
            "last_half_stride": last,
            "status": res.status.value,
            "terminal": res.terminal,
            "message": res.message,
        }
        print(json.dumps(out))
    else:
        _print_simulation(setup, (th, hd, thd), rows, last, res)
    return _exit_code(res.status)


def _print_simulation(setup, start, rows, last, res) -> None:
    system, params = setup.system, setup.params
    pars = " ".join(
        f"{n}={params[n]:.6g}{'*' if n in setup.overrides else ''}" for n in system.parameter_names
    )
    print(f"model   {system.name} (preset {setup.preset.name}; * = set by user)")
    print(f"params  {pars}")
    th, hd, thd = start
    print(f"start   th = {th:.6g} rad, hd = {hd:.6g} m/s, thd = {thd:.6g} rad/s (touchdown)")
    print("touchdowns (k = 0 is the start; states just before the touchdown):")
    print(f"{'k':>5} {'t [s]':>11} {'h [m]':>12} {'hd [m/s]':>12} {'th [rad]':>12} "
          f"{'thd [rad/s]':>12}  leg")
    for r in rows:
        role = _spring_role(r["spring"], params)
        leg = f"{r['leg']} ({r['spring']}{', ' + role if role else ''})"
        print(f"{r['k']:>5d} {r['t']:>11.6f} {r['h']:>12.8f} {r['hd']:>12.8f} {r['th']:>12.8f} "
              f"{r['thd']:>12.8f}  {leg}")
    what = "last half-stride" if res.ok and len(rows) >= 2 else "since the last touchdown"
    print(f"{what}: {' '.join(last)}")
    status = res.status.value + (f" ({res.terminal})" if res.terminal else "")
    print(f"status  {status}: {res.message}")


# ------------------------------------------------------------ continue
#: gaits ``edubot-opt continue`` can start from
CONTINUE_GAITS = ("dominant", "suppressed")
#: branch statuses that are a normal end of a continuation (exit 0)
_BRANCH_OK = ("completed", "ended", "max_points", "fold")
_TABLE_ROWS = 30

CONTINUE_EXIT_CODES_TEXT = """\
exit codes:
  0  the branch was followed to its end: it reached --to (completed), ended
     (its event sequence stops being admissible and no period-one orbit
     continues), folded (unless --through-folds) or reached --max-points
  2  usage error: bad option, parameter name or value (one line on stderr)
  3  the start gait was not found at the start parameters
  4  the continuation stalled (step size below its minimum; numerical)"""


class _StopBranch(Exception):
    """Raised from the ``on_point`` callback to end a continuation at a fold."""


def _finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def add_continue_parser(sub) -> None:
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
        "their start values.",
        epilog=CONTINUE_EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    cp.add_argument(
        "--gait", choices=CONTINUE_GAITS, default="dominant",
        help="start gait: dominant (the soft k1 leg lands first, default) or suppressed "
        "(the stiff k2 leg lands first)",
    )
    cp.add_argument(
        "--param", default="k1", metavar="NAME",
        help="parameter to vary (default k1): any model parameter (M J w l0 g k1 k2, and "
        "B1 B2 gamma in the damped model), or 'energy' in the conservative model "
        "(the gait BVP at fixed energy)",
    )
    cp.add_argument(
        "--to", type=_finite_float, default=None, metavar="VALUE",
        help="stop when the parameter reaches VALUE (default: no target; the branch is "
        "followed until it ends, folds or reaches --max-points)",
    )
    cp.add_argument(
        "--energy", type=_finite_float, default=None, metavar="E",
        help="conservative model: energy of the start gait in J (default E0 = M g l0 + "
        "M 0.59^2/2); a --param other than 'energy' is continued at this energy",
    )
    cp.add_argument(
        "--ds", type=_positive_float, default=None, metavar="DS",
        help="initial arclength step (parameter scaled by its start value; default 0.02)",
    )
    cp.add_argument(
        "--ds-max", type=_positive_float, default=None, metavar="DS",
        help="largest arclength step (default 0.1)",
    )
    cp.add_argument(
        "--max-points", type=_positive_int, default=400, metavar="N",
        help="largest number of branch points (default 400)",
    )
    cp.add_argument(
        "--through-folds", action="store_true",
        help="continue around folds (default: the branch stops at the first fold)",
    )
    cp.add_argument(
        "--out", default=None, metavar="FILE",
        help="save the branch (all points, tangents and special points) to FILE (JSON)",
    )
    cp.add_argument(
        "--plot", default=None, metavar="STEM",
        help="write STEM_bifurcation, STEM_spectral_radius and STEM_max_roll as PNG and PDF",
    )
    add_common_options(cp)
    cp.set_defaults(handler=cmd_continue)


def _check_writable(path: str, option: str, create: bool) -> None:
    """Raise :class:`ParameterError` unless ``path`` can be written (checked before solving).

    With ``create`` the missing parent directories may be made (``--plot``);
    otherwise the parent directory must exist (``--out``).
    """
    import os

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


def _continue_param(setup: ModelSetup, name: str) -> str:
    """Validate ``--param`` against the model; raises :class:`ParameterError`."""
    names = setup.system.parameter_names
    if name == "energy":
        if setup.system.info.get("variant") != "conservative":
            raise ParameterError(
                "--param energy needs --model conservative (the damped model has no "
                f"conserved energy); parameters of the {setup.system.name} model: "
                f"{', '.join(names)}"
            )
        return name
    if name not in names:
        extra = ", energy" if setup.system.info.get("variant") == "conservative" else ""
        raise ParameterError(
            f"--param {name!r} is not a parameter of the {setup.system.name} model; "
            f"valid names: {', '.join(names)}{extra}"
        )
    return name


def _start_energy(setup: ModelSetup, energy: float | None) -> float | None:
    from edubot_opt_problems.edubot import default_energy

    if setup.system.info.get("variant") != "conservative":
        if energy is not None:
            raise ParameterError("--energy needs --model conservative")
        return None
    return default_energy(setup.params) if energy is None else energy


def _start_gait(setup: ModelSetup, gait: str, energy: float | None):
    """Solve the start gait with ``edubot_gait``; returns ``(solution or None, message)``."""
    from edubot_opt_problems.edubot import edubot_gait

    from edubot_opt.core.errors import GaitNotFoundError, ModelError, NoReturnError

    try:
        sol = edubot_gait(setup.system, setup.params, gait, energy=energy)
    except (GaitNotFoundError, ModelError, NoReturnError) as exc:
        # a search that found nothing is a physical outcome (exit 3), not a usage error
        return None, f"the {gait} gait was not found: {_one_line(exc)}"
    if not sol.success:
        return None, f"the {gait} gait was not found: {_one_line(sol.message)}"
    return sol, "converged and admissible"


def _jsonable(obj):
    """``obj`` with numpy scalars/arrays as Python values and non-finite floats as None."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, complex):
        return {"re": obj.real, "im": obj.imag}
    return obj


def _point_json(pt, state_names, chart_names) -> dict:
    return {
        "param": float(pt.param),
        "touchdown": {n: float(v) for n, v in zip(state_names, pt.z0, strict=True)},
        "section": {n: float(v) for n, v in zip(chart_names, pt.q0, strict=True)},
        "multipliers": [{"re": float(m.real), "im": float(m.imag)} for m in pt.multipliers],
        "spectral_radius": float(pt.spectral_radius),
        "stable": bool(pt.stable),
        "sequence": list(pt.sequence),
        "period": float(pt.period),
        "durations": [float(t) for t in pt.durations],
        "residual": float(pt.residual),
        "error_estimate": float(pt.error_estimate),
        "measures": dict(pt.measures),
    }


def _branch_json(setup: ModelSetup, branch, args, start: dict, elapsed: float) -> dict:
    system = setup.system
    names = system.state_names
    chart = system.require_section().chart_names
    return _jsonable({
        "model": _model_json(setup),
        "parameters": setup.params,
        "overrides": setup.overrides,
        "gait": args.gait,
        "param": args.param,
        "target": args.to,
        "energy": None if branch is None else branch.energy,
        "start": start,
        "points": [] if branch is None else [_point_json(p, names, chart) for p in branch.points],
        "special_points": [] if branch is None else [
            {"type": s.type, "param": float(s.param),
             "point": None if s.point is None else _point_json(s.point, names, chart),
             "info": dict(s.info)}
            for s in branch.special_points
        ],
        "status": start["status"] if branch is None else branch.status,
        "message": start["message"] if branch is None else branch.message,
        "elapsed": elapsed,
    })


def _write_json_atomic(obj: dict, path: str) -> None:
    from edubot_opt.core.files import write_atomic

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    write_atomic(path, lambda fh: json.dump(obj, fh))


def _save_branch(branch, path: str) -> str:
    """Save with :mod:`edubot_opt.io.persistence` when it exists, else as JSON; returns how."""
    try:
        from edubot_opt.io.persistence import save_branch
    except ImportError:
        _write_json_atomic(_jsonable(branch.to_dict()), path)
        return "JSON (Branch.to_dict)"
    save_branch(branch, path)
    return "edubot_opt.io.persistence.save_branch"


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


def _print_branch(setup: ModelSetup, branch, args, elapsed: float) -> None:
    system, params = setup.system, setup.params
    names = system.state_names
    ix = {n: names.index(n) for n in ("h", "hd", "th", "thd") if n in names}
    pars = " ".join(
        f"{n}={params[n]:.6g}{'*' if n in setup.overrides else ''}" for n in system.parameter_names
    )
    print(f"model   {system.name} (preset {setup.preset.name}; * = set by user)")
    print(f"params  {pars}")
    target = "none" if args.to is None else f"{args.to:g}"
    extra = f", energy {branch.energy:.10g} J" if branch.energy is not None else ""
    print(f"branch  {args.gait} gait, continued in {branch.param} (target {target}{extra})")
    shown = _thin(branch)
    n = len(branch.points)
    print(f"points ({n}{'' if len(shown) == n else f', {len(shown)} shown'}; "
          "touchdown state, spectral radius of the half-stride multipliers):")
    pname = branch.param
    print(f"{'#':>4} {pname:>14} {'th [rad]':>12} {'thd [rad/s]':>12} {'hd [m/s]':>12} "
          f"{'rho':>10} {'stable':>6}  sequence")
    for i in shown:
        p = branch.points[i]
        z = p.z0
        print(f"{i:>4d} {p.param:>14.8g} {z[ix['th']]:>12.8f} {z[ix['thd']]:>12.8f} "
              f"{z[ix['hd']]:>12.8f} {p.spectral_radius:>10.6f} "
              f"{'yes' if p.stable else 'no':>6}  {' '.join(p.sequence)}")
    if branch.special_points:
        print("special points:")
        for sp in branch.special_points:
            where = ""
            if sp.point is not None:
                z = sp.point.z0
                where = f" th = {z[ix['th']]:.8f}, thd = {z[ix['thd']]:.8f};"
            print(f"  {_SPECIAL_NAMES.get(sp.type, sp.type):<24} {pname} = {sp.param:.10g};"
                  f"{where} {_special_detail(sp)}".rstrip())
    else:
        print("special points: none")
    print(f"status  {branch.status}: {branch.message} ({elapsed:.1f} s)")


def cmd_continue(args: argparse.Namespace) -> int:
    """``edubot-opt continue``: follow a gait in one parameter."""
    import time

    from edubot_opt.continuation.engine import ContinuationOptions, continue_gait

    setup = model_from_args(args)
    param = _continue_param(setup, args.param)
    energy = _start_energy(setup, args.energy)
    if args.to is not None and param != "energy":
        setup.system.parameter(param).validate(args.to)  # ParameterError: exit 2
    kw = {"max_points": max(args.max_points, 2)}
    if args.ds_max is not None:
        kw["ds_max"] = args.ds_max
    if args.ds is not None:
        kw["ds"] = args.ds
        kw.setdefault("ds_max", max(args.ds, ContinuationOptions.ds_max))
    elif "ds_max" in kw:
        kw["ds"] = min(ContinuationOptions.ds, kw["ds_max"])
    options = ContinuationOptions(**kw)  # OptionError (exit 2) names a bad combination
    if args.out:
        _check_writable(args.out, "--out", create=False)
    if args.plot:
        _check_writable(f"{args.plot}_bifurcation.png", "--plot", create=True)

    t0 = time.perf_counter()
    sol, why = _start_gait(setup, args.gait, energy)
    if sol is None:
        start = {"found": False, "status": "start_not_found", "message": why}
        if args.json:
            print(json.dumps(_branch_json(setup, None, args, start, time.perf_counter() - t0)))
        else:
            print(f"status  start_not_found: {why}")
        return EXIT_STOPPED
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

    holder: dict = {}
    n_folds = [0]

    def on_point(branch) -> None:
        holder["branch"] = branch
        folds = sum(1 for s in branch.special_points if s.type == "fold")
        if folds > n_folds[0]:
            n_folds[0] = folds
            if not args.through_folds:
                raise _StopBranch

    try:
        branch = continue_gait(sol, param, to=args.to, options=options,
                               progress=progress, on_point=on_point)
    except _StopBranch:
        branch = holder["branch"]
        fold = [s for s in branch.special_points if s.type == "fold"][-1]
        branch.status = "fold"
        branch.message = (f"the branch folds at {param} = {fold.param:.10g} (stopped there; "
                          "--through-folds continues around it)")
    except KeyboardInterrupt:
        if args.out and "branch" in holder:
            b = holder["branch"]
            b.status, b.message = "interrupted", "interrupted by the user"
            _save_branch(b, args.out)
        raise
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - t0

    # the branch is reported even if a file cannot be written at the end
    problems = []
    saved = None
    if args.out:
        try:
            saved = _save_branch(branch, args.out)
        except OSError as exc:
            problems.append(f"cannot write --out {args.out}: {exc}")
    figures: list[str] = []
    if args.plot:
        from edubot_opt.viz.branch import (
            plot_bifurcation,
            plot_max_roll,
            plot_spectral_radius,
            save_figure,
        )

        label = f"{args.gait} gait"
        try:
            for suffix, fn in (("bifurcation", plot_bifurcation),
                               ("spectral_radius", plot_spectral_radius),
                               ("max_roll", plot_max_roll)):
                figures += [str(p) for p in save_figure(fn(branch, labels=[label]),
                                                         f"{args.plot}_{suffix}")]
        except OSError as exc:
            problems.append(f"cannot write --plot figures {args.plot}_*: {exc}")
    if args.json:
        out = _branch_json(setup, branch, args, start, elapsed)
        out["saved"] = None if saved is None else {"path": args.out, "format": saved}
        out["figures"] = figures
        print(json.dumps(out))
    else:
        _print_branch(setup, branch, args, elapsed)
        if saved:
            print(f"saved   {args.out} ({saved})")
        if figures:
            print(f"figures {' '.join(figures)}")
    for problem in problems:
        print(f"{PROG}: error: {_one_line(problem)}", file=sys.stderr)
    if problems:
        return EXIT_USAGE
    if branch.status in _BRANCH_OK:
        return EXIT_OK
    return EXIT_FAILED


# ------------------------------------------------------------ fixed-point
#: ``--gait`` choices of ``edubot-opt fixed-point`` (``both``: dominant, then suppressed)
FIXED_POINT_GAITS = ("dominant", "suppressed", "both")

FIXED_POINT_EXIT_CODES_TEXT = """\
exit codes:
  0  every requested gait was found: converged, within tolerance and admissible
  2  usage error: bad option, parameter value or event sequence (one line on stderr)
  3  a requested gait was not found or is inadmissible (the failure and its evidence
     are still printed, and written to --report)"""


def _write_text_atomic(text: str, path: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and ``os.replace``."""
    from edubot_opt.core.files import write_text_atomic

    write_text_atomic(path, text)


def _check_report_path(path: str) -> None:
    import os

    from edubot_opt.core.errors import OptionError

    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise OptionError(f"--report {path!r} is a directory; give a file name such as report.md")
    if not os.path.isdir(folder):
        raise OptionError(f"--report {path!r}: the folder {folder!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise OptionError(f"--report {path!r}: the folder {folder!r} is not writable")


def _json_safe(obj):
    """``obj`` with numpy values as Python values, complex as ``{re, im}``, nan/inf as None."""
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, complex):
        return {"re": _json_safe(obj.real), "im": _json_safe(obj.imag)}
    return obj


class _GaitRun(NamedTuple):
    """One requested gait: its solution (None if no BVP was solved) and checks."""

    gait: str
    sol: object
    message: str
    confirmation: object

    @property
    def found(self) -> bool:
        return self.sol is not None and bool(self.sol.success)


def _solve_named_gait(setup: ModelSetup, gait: str, energy, sequence, tell) -> _GaitRun:
    from edubot_opt_problems.edubot import edubot_gait

    from edubot_opt.core.errors import GaitNotFoundError
    from edubot_opt.io.report import confirm_by_simulation

    tell(f"solving the {gait} gait ...")
    try:
        sol = edubot_gait(setup.system, setup.params, gait, energy=energy, sequence=sequence)
    except GaitNotFoundError as exc:
        return _GaitRun(gait, None, _one_line(exc), None)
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
    out.update({
        "gait": run.gait,
        "success": run.found,
        "message": run.message,
        "admissible": bool(sol.admissible) if sol is not None else False,
        "confirmation": None if run.confirmation is None else run.confirmation.to_dict(),
        "preset": setup.preset.name,
        "overrides": setup.overrides,
        "model": _model_json(setup),
    })
    if sol is None:
        out["multipliers"] = []
        out["parameters"] = setup.params
    return _json_safe(out)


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
    role = _spring_role(spring, params)
    leg = (f"leg {first['leg']}, spring {spring}{' (' + role + ')' if role else ''}"
           if "leg" in first else sol.sequence[0])
    per = "half-stride" if fl.mirrored else "period"
    mults = ", ".join(
        f"{m.real:.8f}" if abs(m.imag) < 1e-14 else f"{m.real:.8f}{m.imag:+.8f}i"
        for m in map(complex, fl.multipliers)
    )
    mods = ", ".join(f"{abs(m):.6f}" for m in fl.multipliers)
    print(f"{run.gait} gait: found ({sol.message})")
    print(f"  touchdown    {z}")
    print(f"  sequence     {' '.join(sol.sequence)} (first touchdown: {leg})")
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
    from edubot_opt_problems.edubot import GAITS, check_gait_word, default_energy

    from edubot_opt.core.errors import GaitError

    setup = model_from_args(args)
    conservative = setup.system.info.get("variant") == "conservative"
    if args.energy is not None and not conservative:
        raise ParameterError("--energy needs --model conservative (the damped model's gaits are "
                         "isolated: dampers and energy addition fix their energy)")
    energy = (args.energy if args.energy is not None else default_energy(setup.params)) \
        if conservative else None
    gaits = GAITS if args.gait == "both" else (args.gait,)
    if args.sequence is not None:
        if len(gaits) != 1:
            raise GaitError("--sequence needs one gait (--gait dominant or --gait suppressed), "
                             "not --gait both")
        check_gait_word(setup.system, gaits[0], args.sequence)  # GaitError: exit 2
    if args.report:
        _check_report_path(args.report)

    verbose = not args.json and sys.stderr.isatty()

    def tell(text: str) -> None:
        if verbose:
            print(f"{PROG}: {text}", file=sys.stderr, flush=True)

    runs = [_solve_named_gait(setup, g, energy, args.sequence, tell) for g in gaits]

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
        _write_text_atomic(text if text.endswith("\n") else text + "\n", args.report)

    if args.json:
        objs = [_gait_json(setup, r) for r in runs]
        if len(objs) == 1:
            out = objs[0]
        else:
            out = {"gaits": objs, "success": all(o["success"] for o in objs),
                   "message": "; ".join(f"{o['gait']}: {o['message']}" for o in objs)}
        out["report"] = args.report
        print(json.dumps(out))
    else:
        params = setup.params
        pars = " ".join(f"{n}={params[n]:.6g}{'*' if n in setup.overrides else ''}"
                        for n in setup.system.parameter_names)
        print(f"model   {setup.system.name} (preset {setup.preset.name}; * = set by user)")
        print(f"params  {pars}")
        if energy is not None:
            print(f"energy  {energy:.10g} J" + ("" if args.energy is not None else
                                               " (default E0 = M g l0 + M 0.59^2/2)"))
        for run in runs:
            _print_gait(run, params)
        if args.report:
            print(f"report  {args.report}")
    return EXIT_OK if all(r.found for r in runs) else EXIT_STOPPED


def add_fixed_point_parser(sub) -> None:
    """Register ``edubot-opt fixed-point`` on the subparsers object ``sub``."""
    fp = sub.add_parser(
        "fixed-point",
        help="solve a named gait (dominant, suppressed) and report its stability",
        description="Solve the dominant (first touchdown on the k1 spring) or suppressed\n"
        "(first touchdown on the k2 spring) period-one gait as a boundary-value problem,\n"
        "check it (residual, discretisation error, admissibility), compute its Floquet\n"
        "multipliers and confirm the leading one by forward simulation. Prints a summary;\n"
        "--report writes the Markdown stability report. A gait that does not exist is\n"
        "reported as not found, with the evidence (exit 3).",
        epilog=FIXED_POINT_EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    fp.add_argument(
        "--gait", choices=FIXED_POINT_GAITS, default="dominant",
        help="dominant (default), suppressed, or both (one after the other, one report)",
    )
    fp.add_argument(
        "--energy", type=_positive_float, default=None, metavar="E",
        help="conservative model: energy of the gait in J (default E0 = M g l0 + M 0.59^2/2)",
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


# ------------------------------------------------------------- sweep
SWEEP_EXIT_CODES_TEXT = """\
exit codes:
  0  every grid point has a result (converged, inadmissible, no gait or failed:
     a point without a gait is a finding, not an error)
  2  usage error: bad option, grid, tie or parameter value, or an --out file of
     another sweep (one line on stderr)
  3  stopped after --max-points new points; run the same command again to go on
  130  interrupted (Ctrl-C): the points finished so far are saved in --out"""

#: first event of each named gait's half-stride (from problems/edubot.GAIT_ENDS)
SWEEP_GAITS = ("dominant", "suppressed")


def _grid_arg(text: str):
    from edubot_opt.study.sweep import parse_grid

    try:
        return parse_grid(text)
    except EdubotOptError as exc:
        raise argparse.ArgumentTypeError(_one_line(exc)) from None


def _tie_arg(text: str):
    from edubot_opt.study.sweep import parse_tie

    try:
        return parse_tie(text)
    except EdubotOptError as exc:
        raise argparse.ArgumentTypeError(_one_line(exc)) from None


def add_sweep_parser(sub) -> None:
    """Register ``edubot-opt sweep`` on the subparsers object ``sub``."""
    sp = sub.add_parser(
        "sweep",
        help="solve a gait over a grid of one or more parameters (existence/stability maps)",
        description="Solve a named period-one gait at every point of a parameter grid and\n"
        "record, per point, its touchdown state, multipliers, spectral radius, stability,\n"
        "maximum roll, event sequence and a status (converged, inadmissible, no gait,\n"
        "failed, with the reason). The point nearest the preset is solved from scratch;\n"
        "the rest are seeded from converged neighbours, front by front, so the map follows\n"
        "the gait's connected regions (coarse from-scratch restarts find other regions).\n"
        "Points already in --out are skipped, so an interrupted sweep resumes. Runs on a\n"
        "local process pool (one process per core) or on a Dask cluster (--scheduler).",
        epilog=SWEEP_EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sp.add_argument("--gait", choices=SWEEP_GAITS, default="dominant",
                    help="dominant (the k1 spring lands first, default) or suppressed")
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
    be.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                    help="local worker processes (default: one per core; 1: this process)")
    be.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run on a Dask distributed cluster, e.g. tcp://10.0.0.5:8786")
    sp.add_argument("--energy", type=_positive_float, default=None, metavar="E",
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
    sp.add_argument("--max-points", type=_positive_int, default=None, metavar="N",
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
    gait = GaitSpec(args.gait, finder="edubot_opt_problems.edubot:edubot_gait",
                    first_event=GAIT_ENDS[args.gait][0])
    return SweepProblem(setup.system, gait, params=setup.overrides, preset=setup.preset.name,
                        energy=energy, roll_state="th")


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
            "multipliers": [{"re": float(a), "im": float(b)} for a, b in
                            zip(pt["multiplier_re"].values, pt["multiplier_im"].values,
                                strict=True)] if conv else [],
            "spectral_radius": float(pt["spectral_radius"]) if conv else None,
            "stable": bool(pt["stable"]) if conv else None,
            "max_roll": float(pt["max_roll"]) if sid >= 0 else None,
        })
    return out


def cmd_sweep(args: argparse.Namespace) -> int:
    """``edubot-opt sweep``: a named gait over a parameter grid."""
    from edubot_opt.core.errors import OptionError
    from edubot_opt.study.sweep import SweepOptions, run_sweep

    setup = model_from_args(args)
    problem = _sweep_problem(setup, args)
    if args.restart_stride < 0:
        raise OptionError(f"--restart-stride {args.restart_stride} is invalid: must be >= 0")
    if args.out:
        _check_writable(args.out, "--out", create=False)
    if args.plot:
        if len(args.grid) != 2:
            raise OptionError(f"--plot draws maps of two swept parameters; the grid has "
                              f"{len(args.grid)} ({', '.join(a.name for a in args.grid)})")
        _check_writable(f"{args.plot}_stability.png", "--plot", create=True)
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
        workers=args.workers or 0, scheduler=args.scheduler,
        backend="dask" if args.scheduler else "auto", restart_stride=args.restart_stride,
        islands=args.islands,
        fallback=args.fallback, verify=args.verify, max_points=args.max_points or 0)

    bar = None
    if not args.json and sys.stderr.isatty():
        from tqdm import tqdm

        total = int(np.prod([a.size for a in args.grid]))
        bar = tqdm(total=total, unit="point", file=sys.stderr, leave=False, desc="sweep")

    def progress(pr) -> None:
        bar.n = pr.done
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
        out = {"model": _model_json(setup), "parameters": setup.params,
               "overrides": setup.overrides, "gait": args.gait,
               "grid": [a.to_dict() for a in args.grid], "ties": [t.to_dict() for t in args.ties],
               **summary, "figures": figures, "points": _sweep_points_json(res.dataset)}
        print(json.dumps(_jsonable(out)))
    else:
        _print_sweep(setup, args, res, summary, figures)
    for problem_text in problems:
        print(f"{PROG}: error: {_one_line(problem_text)}", file=sys.stderr)
    if problems:
        return EXIT_USAGE
    return EXIT_OK if res.complete else EXIT_STOPPED


def _print_sweep(setup: ModelSetup, args, res, summary: dict, figures: list[str]) -> None:
    system, params = setup.system, setup.params
    pars = " ".join(f"{n}={params[n]:.6g}{'*' if n in setup.overrides else ''}"
                    for n in system.parameter_names)
    print(f"model   {system.name} (preset {setup.preset.name}; * = set by user)")
    print(f"params  {pars}")
    grid = " x ".join(f"{a.name} [{a.values[0]:g} .. {a.values[-1]:g}, {a.size}]"
                      for a in args.grid)
    ties = f"; tied {', '.join(str(t) for t in args.ties)}" if args.ties else ""
    print(f"grid    {grid}{ties}")
    c = summary["counts"]
    total = sum(c.values())
    print(f"gait    {args.gait}: {c['converged']} of {total} points converged and admissible "
          f"({summary['stable']} stable), {c['inadmissible']} inadmissible, "
          f"{c['no_gait']} no gait, {c['failed']} failed"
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
    status = "complete" if res.complete else "incomplete (--max-points): run again to go on"
    print(f"status  {status}")
    if res.path is not None:
        print(f"saved   {res.path}")
    if figures:
        print(f"figures {' '.join(figures)}")


# ------------------------------------------------------------ parser, main
# ------------------------------------------------------------- figures
def add_figures_parser(sub) -> None:
    """Register ``edubot-opt figures`` on the subparsers object ``sub``."""
    fp = sub.add_parser(
        "figures",
        help="regenerate the paper's figures and a summary with the claims table",
        description="Regenerate every figure (PNG and PDF) of the paper reproduction (Figs. 3-9,\n"
        "the Table 1 comparison) and a one-page summary.md with the claims table computed\n"
        "from the results. --quick uses coarser grids and no continuation (for CI).",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    fp.add_argument("--out", default="figures", metavar="DIR",
                    help="output directory (default: ./figures)")
    fp.add_argument("--quick", action="store_true", help="coarser grids, no continuation")
    fp.add_argument("--preset", default="edubot-paper", metavar="NAME",
                    help="parameter preset (default: edubot-paper, calibrated to the paper's "
                    "claims; edubot: the values of docs/model.md); k1 = 1000, k2 = 2000 on top")
    fp.add_argument("--json", action="store_true",
                    help="print one JSON object (files, claims) instead of text")
    fp.set_defaults(handler=cmd_figures)


def cmd_figures(args: argparse.Namespace) -> int:
    """``edubot-opt figures``: regenerate every figure and the summary."""
    from dataclasses import asdict
    from pathlib import Path

    from edubot_opt.core.errors import OptionError
    from edubot_opt.paper.figures import make_figures

    get_preset(args.preset)  # a usage error before any work
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise OptionError(f"--out {args.out!r} exists and is not a directory")
    log = None if args.json else (lambda line: print(line, file=sys.stderr, flush=True))
    res = make_figures(out, quick=args.quick, preset=args.preset, log=log)
    claims = [asdict(c) for c in res.claims]
    if args.json:
        print(json.dumps({"out_dir": str(res.out_dir), "summary": str(res.summary),
                          "files": {k: [str(p) for p in v] for k, v in res.files.items()},
                          "claims": claims, "notes": list(res.notes)}, default=str))
    else:
        print(f"figures  {len(res.files)} written to {res.out_dir}")
        print(f"summary  {res.summary}")
        for c in claims:
            print(f"  ({c['key']}) {c['verdict']:<12} {c['statement']}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The ``edubot-opt`` argument parser (one subparser per command)."""
    parser = _Parser(
        prog=PROG,
        description="Exact periodic gaits of the EduBot roll model (hybrid, alternating tripod).\n"
        "Every command takes the model options --preset, --set, --model, --small-angle,\n"
        "--liftoff and --json; see 'edubot-opt COMMAND --help'.",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    sp = sub.add_parser(
        "simulate",
        help="simulate from a touchdown and print every touchdown",
        description="Simulate the EduBot from a touchdown on the section l0 = h - w sin|th|\n"
        "(leg 1 carries the k1 spring at the start; the springs swap sides in every flight)\n"
        "and print the state just before every touchdown, the leg that landed and its\n"
        "spring, the events of the last half-stride and the status.\n"
        "Default start: the static tilt th0 of eq. 8, hd = -0.59 m/s, thd = 0.",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sp.add_argument(
        "--touchdowns", "-n", type=_positive_int, default=20, metavar="N",
        help="stop after N touchdowns after the start (default: 20)",
    )
    sp.add_argument(
        "--init", type=_init_state, default=None, metavar="TH,HD,THD",
        help="start touchdown: roll angle (rad), vertical rate (m/s), roll rate (rad/s); "
        "negative values are fine, e.g. --init -0.05,-0.59,0",
    )
    sp.add_argument(
        "--t-max", type=_positive_float, default=None, metavar="S",
        help="simulated-time limit in s (default: 5 + N)",
    )
    add_common_options(sp)
    sp.set_defaults(handler=cmd_simulate)
    add_fixed_point_parser(sub)
    add_continue_parser(sub)
    add_figures_parser(sub)
    add_sweep_parser(sub)
    from edubot_opt.study.control import add_control_parser
    from edubot_opt.study.design import add_design_parser

    add_control_parser(sub, add_common_options)
    add_design_parser(sub, add_common_options)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``edubot-opt`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(_glue_negative_values(argv))
        return int(args.handler(args))
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2, already printed)
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else EXIT_USAGE)
    except EdubotOptError as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130

