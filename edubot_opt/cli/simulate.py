"""``edubot-opt simulate``: run from a section state and list every section crossing."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from edubot_opt.cli.common import (
    DEFAULT_HD,
    EXIT_FAILED,
    EXIT_OK,
    EXIT_STOPPED,
    ModelSetup,
    add_common_options,
    model_from_args,
    model_json,
    params_lines,
    positive_float,
    positive_int,
    print_json,
    units_json,
)
from edubot_opt.core.errors import StateError
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.sim.simulate import SimOptions, SimStatus, SimulationResult, simulate

__all__ = ["add_parser", "cmd_simulate", "check_touchdown_start", "EXIT_CODES_TEXT"]

EXIT_CODES_TEXT = """\
exit codes:
  0  completed (the requested number of touchdowns was reached)
  2  usage error: bad option, parameter value or start state (one line on stderr)
  3  the simulation stopped early: roll-over, body on the ground, Zeno behaviour,
     time limit or event budget (physical), or a work bound: step limit (the
     parameters make the model stiff) or wall-clock limit (the status is printed)
  4  the ODE solver failed (numerical, not physical)
  130  interrupted (Ctrl-C, SIGINT)
  143  terminated (SIGTERM)"""

_INIT_TEXT = ("TH,HD,THD (EduBot: roll angle in rad, vertical rate in m/s, roll rate in rad/s; "
              "other models: the section chart coordinates, comma-separated)")


def _init_state(text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers (EduBot: ``TH,HD,THD``)."""
    bad = argparse.ArgumentTypeError(f"expected comma-separated finite numbers {_INIT_TEXT}, "
                                     f"got {text!r}")
    try:
        vals = tuple(float(s) for s in text.split(","))
    except ValueError:
        raise bad from None
    if not all(math.isfinite(v) for v in vals):
        raise bad
    return vals


def add_parser(sub) -> None:
    """Register ``edubot-opt simulate`` on the subparsers object ``sub``."""
    sp = sub.add_parser(
        "simulate",
        help="simulate from a touchdown (section state) and print every touchdown",
        description="Simulate the model from a state on its section and print the state just\n"
        "before every section crossing, the events of the last return and the status.\n"
        "EduBot: the section is the touchdown l0 = h - w sin|th| (leg 1 carries the k1\n"
        "spring at the start; the springs swap sides in every flight); the table names\n"
        "the leg that landed and its spring. Default start: the static tilt th0 of eq. 8,\n"
        "hd = -0.59 m/s, thd = 0. Other models start from their default gait's seed.\n"
        "Angles (th) are in rad.",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sp.add_argument(
        "--touchdowns", "-n", type=positive_int, default=20, metavar="N",
        help="stop after N touchdowns (section crossings) after the start (default: 20)",
    )
    sp.add_argument(
        "--init", type=_init_state, default=None, metavar="TH,HD,THD",
        help="start state: EduBot roll angle (rad), vertical rate (m/s), roll rate (rad/s) "
        "of a touchdown; other models the section chart coordinates. Negative values are "
        "fine, e.g. --init -0.05,-0.59,0",
    )
    sp.add_argument(
        "--t-max", type=positive_float, default=None, metavar="S",
        help="simulated-time limit in s (default: 5 + N for EduBot, 10 (N + 1) for other "
        "models)",
    )
    add_common_options(sp)
    sp.set_defaults(handler=cmd_simulate)


def check_touchdown_start(system: HybridSystem, p: np.ndarray, x0: np.ndarray) -> None:
    """Raise :class:`StateError` unless ``x0`` starts with a crossing of the section.

    The state must be on the safe side of every terminal condition (not rolled
    over) and a section transition of the section's ``pre_mode`` must fire at
    once (EduBot: the landing leg compresses).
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
        if system.info.get("family") == "edubot":
            raise StateError(
                f"the start state is not a touchdown: the landing leg does not compress "
                f"({rates or 'no leg is at its rest length'}); a touchdown needs "
                "hd < w cos(th) thd if th >= 0 (leg 1 lands), hd < -w cos(th) thd if th <= 0 "
                "(leg 2)"
            )
        raise StateError(f"the start state does not cross the section "
                         f"({rates or 'no section guard is zero'})")


def spring_role(spring: str, params: dict[str, float]) -> str:
    """``'soft'``/``'stiff'`` for the EduBot spring ``k1``/``k2`` (``''`` if equal or absent)."""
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
        if "leg" in ev.info:
            spring = str(ev.info.get("spring", ""))
            row.update({"leg": ev.info.get("leg"), "spring": spring,
                        "soft": spring_role(spring, params) == "soft"})
        rows.append(row)
    return rows


def _last_half_stride(res: SimulationResult) -> list[str]:
    """Events of the last complete return (crossing to crossing, both included).

    If the run stopped before completing one, the events since the last crossing.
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


def _start(setup: ModelSetup, init) -> tuple[dict[str, float], np.ndarray]:
    """``(start as printed, pre-crossing state)`` of the run."""
    system = setup.system
    if setup.is_edubot:
        from edubot_opt_problems.edubot import static_equilibrium, touchdown_state

        if init is None:
            try:
                th0 = float(static_equilibrium(setup.params)[2])
            except ValueError as exc:
                raise StateError(
                    f"no default start state: {exc}; give one with --init TH,HD,THD"
                ) from None
            th, hd, thd = th0, DEFAULT_HD, 0.0
        else:
            if len(init) != 3:
                raise StateError(f"--init: expected three comma-separated finite numbers "
                                 f"TH,HD,THD (rad, m/s, rad/s), got {len(init)} numbers")
            th, hd, thd = init
        return {"th": th, "hd": hd, "thd": thd}, touchdown_state(system, setup.p, hd, th, thd)
    sec = system.require_section()
    names = list(sec.chart_names)
    q = setup.entry.start_state(setup.params) if init is None else np.asarray(init, float)
    if q is None:
        raise StateError(f"the {setup.entry.name} model has no default start state; give one "
                         f"with --init {','.join(n.upper() for n in names)}")
    if len(q) != len(names):
        raise StateError(f"--init: the {setup.entry.name} model's section chart has "
                         f"{len(names)} coordinates ({', '.join(names)}), got {len(q)}")
    x0 = np.asarray(system.function("lift")(q, setup.p)).ravel()
    return dict(zip(names, map(float, q), strict=True)), x0


def cmd_simulate(args: argparse.Namespace) -> int:
    """``edubot-opt simulate``: run from a touchdown and list every touchdown."""
    setup = model_from_args(args)
    system, params = setup.system, setup.params
    start, x0 = _start(setup, args.init)
    check_touchdown_start(system, setup.p, x0)
    n = args.touchdowns
    if args.t_max is not None:
        t_max = args.t_max
    else:  # EduBot returns take ~0.25 s; other models' returns are slower (spiral: 2 pi)
        t_max = 5.0 + 1.0 * n if setup.is_edubot else 10.0 * (n + 1)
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
        print_json("simulate", {
            "model": model_json(setup),
            "parameters": params,
            "overrides": setup.overrides,
            "start": start,
            "touchdowns": rows,
            "last_half_stride": last,
            "status": res.status.value,
            "success": res.status is SimStatus.COMPLETED,
            "terminal": res.terminal,
            "message": res.message,
        }, units_json(system, {"t": "s"}))
    else:
        _print_simulation(setup, start, rows, last, res)
    return _exit_code(res.status)


def _print_simulation(setup: ModelSetup, start, rows, last, res) -> None:
    system, params = setup.system, setup.params
    for line in params_lines(setup):
        print(line)
    units = {s.name: s.unit for s in system.states}
    if setup.is_edubot:
        print(f"start   th = {start['th']:.6g} rad, hd = {start['hd']:.6g} m/s, "
              f"thd = {start['thd']:.6g} rad/s (touchdown)")
        print("touchdowns (k = 0 is the start; states just before the touchdown):")
    else:
        print("start   " + ", ".join(f"{n} = {v:.6g} {units.get(n, '')}".rstrip()
                                     for n, v in start.items()) + " (on the section)")
        print("section crossings (k = 0 is the start; states just before the crossing):")
    cols = system.state_names
    head = " ".join(f"{n + (f' [{units[n]}]' if units[n] else ''):>12}" for n in cols)
    if setup.is_edubot:  # the paper's column order
        cols = ("h", "hd", "th", "thd")
        head = (f"{'h [m]':>12} {'hd [m/s]':>12} {'th [rad]':>12} {'thd [rad/s]':>12}")
    print(f"{'k':>5} {'t [s]':>11} {head}" + ("  leg" if rows and "leg" in rows[0] else ""))
    for r in rows:
        line = f"{r['k']:>5d} {r['t']:>11.6f} " + " ".join(f"{r[c]:>12.8f}" for c in cols)
        if "leg" in r:
            role = spring_role(r["spring"], params)
            line += f"  {r['leg']} ({r['spring']}{', ' + role if role else ''})"
        print(line)
    if setup.is_edubot:
        what = "last half-stride" if res.ok and len(rows) >= 2 else "since the last touchdown"
    else:
        what = "last return" if res.ok and len(rows) >= 2 else "since the last crossing"
    print(f"{what}: {' '.join(last)}")
    status = res.status.value + (f" ({res.terminal})" if res.terminal else "")
    print(f"status  {status}: {res.message}")
