"""``edubot-opt optimize``: optimise an EduBot gait and model parameters together.

The library is :mod:`edubot_opt.study.design`; the start gait is the damped
dominant gait from its seed (:func:`edubot_opt_problems.edubot.gait_seed`).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from edubot_opt.cli.common import (
    EXIT_FAILED,
    EXIT_OK,
    add_common_options,
    finite_float,
    model_from_args,
    model_json,
    print_json,
    require_edubot,
    units_json,
)
from edubot_opt.core.errors import OptionError, ParameterError
from edubot_opt.study.design import OBJECTIVES, DesignOptions, DesignProblem, optimize_design

__all__ = ["add_parser", "add_design_parser", "design_main", "DEFAULT_BOUNDS",
           "EXIT_CODES_TEXT"]

EXIT_CODES_TEXT = """\
exit codes:
  0  optimum found and verified
  2  usage error (one line on stderr)
  4  infeasible, not converged, or the verification failed
  130  interrupted (Ctrl-C, SIGINT)
  143  terminated (SIGTERM)"""

#: units of the design quantities in ``--json`` (beside states and parameters)
UNITS = {"objective": "rad (max-roll) or the fit's squared units", "max_roll": "rad",
         "solve_time": "s", "build_time": "s", "start_gait_time": "s"}



def _bounds_item(text: str) -> tuple[str, tuple[float, float]]:
    name, sep, rng = text.partition("=")
    lo, sep2, hi = rng.partition(":")
    try:
        b = (float(lo), float(hi))
    except ValueError:
        b = None
    if not sep or not sep2 or not name.strip() or b is None or not b[0] <= b[1]:
        raise argparse.ArgumentTypeError(f"expected NAME=LOWER:UPPER with LOWER <= UPPER, "
                                         f"got {text!r}")
    return name.strip(), b


def _data_item(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers HD,TH,THD, got "
                                         f"{text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return vals


#: default bounds of the free parameters (relative to the start value when not listed)
DEFAULT_BOUNDS = {"k1": (500.0, 1900.0), "k2": (1100.0, 4000.0), "gamma": (1.0, 3.0),
                  "B1": (0.0, 30.0), "B2": (0.0, 30.0)}


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``edubot-opt optimize`` on the subparsers object ``subparsers``."""
    return add_design_parser(subparsers, add_common_options)


def add_design_parser(subparsers, add_common=add_common_options) -> argparse.ArgumentParser:
    """Register ``edubot-opt optimize`` on ``subparsers`` (``add_common``: the model options).

    Returns the new subparser; its handler is :func:`design_main`.
    """
    dp = subparsers.add_parser(
        "optimize",
        help="optimise a gait and model parameters together (IPOPT), verified afterwards",
        description="Optimise the dominant gait of the EduBot model and the --free\n"
        "parameters together with IPOPT: the periodic-gait BVP, a prescribed touchdown\n"
        "rate --hd and the spectral radius of the half-stride multipliers <= --rho-max\n"
        "(Schur-Cohn conditions on the symbolic return-map Jacobian) are constraints;\n"
        "the objective is the maximum roll over the orbit (max-roll), a least-squares fit\n"
        "of the touchdown state to --data (fit), or none. The optimum is verified by\n"
        "re-solving the gait, its Floquet multipliers and a forward simulation.\n"
        "Negative values: write --data=-0.32,0.02,-0.77. Angles (th, max roll) in rad.",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    dp.add_argument("--free", required=True, metavar="NAMES",
                    help="comma-separated free parameters, e.g. k1,gamma")
    dp.add_argument("--bounds", action="append", default=[], type=_bounds_item,
                    metavar="NAME=LO:HI",
                    help="bounds of a free parameter (repeatable); defaults: "
                    + ", ".join(f"{k} {lo:g}:{hi:g}" for k, (lo, hi) in DEFAULT_BOUNDS.items())
                    + ", others 0.5x to 2x the start value")
    dp.add_argument("--objective", choices=OBJECTIVES, default="max-roll",
                    help="max-roll (default), fit (needs --data) or none")
    dp.add_argument("--rho-max", type=finite_float, default=0.8, metavar="R",
                    help="bound on the spectral radius of the half-stride multipliers "
                    "(default 0.8); 0 or less: no stability constraint")
    dp.add_argument("--hd", type=finite_float, default=None, metavar="HD",
                    help="prescribed touchdown rate hd(z0) in m/s (e.g. -0.35)")
    dp.add_argument("--data", action="append", default=[], type=_data_item,
                    metavar="HD,TH,THD", help="measured touchdown state for --objective fit "
                    "(repeatable)")
    dp.add_argument("--gait", choices=("dominant",), default="dominant",
                    help="start gait (default dominant)")
    dp.add_argument("--max-iter", type=int, default=300, metavar="N",
                    help="IPOPT iteration limit (default 300)")
    add_common(dp)
    dp.set_defaults(handler=design_main)
    return dp


def design_main(args: argparse.Namespace) -> int:
    """Handler of ``edubot-opt optimize`` (see :func:`add_design_parser`); returns the exit code."""
    from edubot_opt_problems.edubot import gait_seed

    from edubot_opt.orbit.gaits import solve_gait

    if args.model != "damped":
        raise OptionError("optimize needs --model damped (a conservative gait has multipliers "
                          "l1 l2 = 1, so no spectral-radius bound below 1 can hold)")
    setup = model_from_args(args)
    require_edubot(setup, "optimize")
    system = setup.system
    free_names = [s.strip() for s in args.free.split(",") if s.strip()]
    if not free_names:
        raise OptionError(f"--free {args.free!r} names no parameter")
    given = dict(args.bounds)
    for n in given:
        if n not in free_names:
            raise OptionError(f"--bounds {n}=... names a parameter that is not --free "
                              f"({', '.join(free_names)})")
    free = {}
    for n in free_names:
        spec = system.parameter(n)  # ParameterError with the valid names
        v0 = setup.params[n]
        if n in given:
            # the library clips bounds to the valid range; a typed bound outside it is a
            # mistake, refused before any work
            for which, v in zip(("lower", "upper"), given[n], strict=True):
                try:
                    spec.validate(v)
                except ParameterError:
                    lo, hi = given[n]
                    raise OptionError(f"--bounds {n}={lo:g}:{hi:g}: the {which} bound {v:g} is "
                                      f"outside the valid range of {n} ({n} must be "
                                      f"{spec.range_text()})") from None
        free[n] = given.get(n, DEFAULT_BOUNDS.get(n, (0.5 * v0, 2.0 * v0)))
    section = {"hd": args.hd} if args.hd is not None else {}
    data = np.array(args.data, float) if args.data else None
    problem = DesignProblem(free, args.objective, args.rho_max if args.rho_max > 0 else None,
                            section, data)
    t = time.perf_counter()
    # the seed's state only: the word is read off the simulation at the given parameters
    start = solve_gait(system, setup.p, q=gait_seed("damped", args.gait).q)
    t_start = time.perf_counter() - t
    if not start.success:
        msg = f"the start gait was not found: {start.message}"
        if args.json:
            print_json("optimize", {"success": False, "message": msg, "model": model_json(setup)},
                       units_json(system, UNITS), indent=2)
        else:
            print(f"result  {msg}")
        return EXIT_FAILED
    res = optimize_design(start, problem, DesignOptions(max_iter=args.max_iter))
    if args.json:
        d = res.to_dict()
        d["start_gait_time"] = t_start
        d["model"] = model_json(setup)
        print_json("optimize", d, units_json(system, UNITS), indent=2)
        return EXIT_OK if res.success else EXIT_FAILED
    at = ", ".join(f"{n} = {setup.params[n]:g}" for n in free)
    print(f"start   {' '.join(start.sequence)} at {at}, hd = {start.q0[0]:.6g}, spectral "
          f"radius {start.floquet().spectral_radius:.6g}")
    rng = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, (lo, hi) in free.items())
    print(f"problem free {rng}; objective {problem.objective}; rho_max {problem.rho_max}; "
          f"section {section or '-'}")
    print(f"ipopt   {res.ipopt_status}, {res.iterations} iterations, {res.solve_time:.2f} s "
          f"(build {res.build_time:.2f} s)")
    print(f"optimum {', '.join(f'{n} = {v:.10g}' for n, v in res.free.items())}; objective "
          f"{res.objective:.10g}; spectral radius {res.spectral_radius:.10g}")
    if res.active_bounds:
        print(f"active  bounds: {', '.join(res.active_bounds)}")
    ver = res.verification
    if ver is not None:
        print(f"verify  re-solved {ver.solved}; spectral radius {ver.spectral_radius:.10g}; "
              f"return error {ver.return_error:.3g}; max roll {ver.max_roll:.10g} rad")
    print(f"result  {res.message}")
    return EXIT_OK if res.success else EXIT_FAILED
