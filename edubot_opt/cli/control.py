"""``edubot-opt control``: stride-to-stride stiffness control of an EduBot gait.

The pipeline (:func:`run_control`): solve the gait of the control model
(:mod:`edubot_opt_problems.edubot_control`) from its seed
(:func:`edubot_opt_problems.edubot.gait_seed`), linearise its return map
(:func:`edubot_opt.study.control.linearize`), design the feedback and confirm it
in the nonlinear simulation, open and closed loop.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from edubot_opt.cli.common import (
    EXIT_FAILED,
    EXIT_OK,
    add_common_options,
    finite_float,
    model_from_args,
    model_json,
    one_line,
    positive_float,
    print_json,
    require_edubot,
    units_json,
)
from edubot_opt.core.errors import ModelError, OptionError, ParameterError
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.study.control import (
    ClosedLoopResult,
    Controller,
    Linearization,
    closed_loop_simulation,
    design_controller,
    input_jacobian_fd,
    linearize,
)

__all__ = ["add_parser", "add_control_parser", "control_main", "ControlReport", "run_control",
           "seeded_gait", "EXIT_CODES_TEXT"]

EXIT_CODES_TEXT = """\
exit codes:
  0  the closed loop is stable and converged in the simulation
  2  usage error (one line on stderr)
  4  the gait was not found, or the closed loop did not converge
  130  interrupted (Ctrl-C, SIGINT)
  143  terminated (SIGTERM)"""

#: units of the control quantities in ``--json`` (beside states and parameters)
UNITS = {"u1": "", "u2": "", "energy_value": "J", "period": "s", "timings": "s"}


def seeded_gait(system: HybridSystem, params: Sequence[float], variant: str, gait: str,
                energy: float | None = None):
    """Solve an EduBot gait of the control model from its seed (:func:`gait_seed`)."""
    from edubot_opt_problems.edubot import GAIT_SEEDS, gait_seed

    from edubot_opt.orbit.gaits import solve_gait

    if (variant, gait) not in GAIT_SEEDS:
        raise OptionError(f"gait {gait!r} is not known for the {variant} model; known: "
                          f"{sorted(g for v, g in GAIT_SEEDS if v == variant)}")
    seed = gait_seed(variant, gait)
    # the damped word is read off the simulation (as before the seeds had one source), so
    # a --set that changes the word still finds the gait; the unstable conservative gait
    # is not followed by the simulation and needs its word
    word = seed.sequence if variant == "conservative" else None
    return solve_gait(system, params, q=seed.q, sequence=word, energy=energy)



def _poles_arg(text: str) -> tuple[complex, ...]:
    try:
        vals = tuple(complex(s.strip().replace("i", "j")) for s in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated poles such as 0.5,0.3 or 0.2+0.1j,0.2-0.1j, got {text!r}"
        ) from None
    return vals


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``edubot-opt control`` on the subparsers object ``subparsers``."""
    return add_control_parser(subparsers, add_common_options)


def add_control_parser(subparsers, add_common=add_common_options) -> argparse.ArgumentParser:
    """Register ``edubot-opt control`` on ``subparsers`` (``add_common``: the model options).

    Returns the new subparser; its handler is :func:`control_main`.
    """
    cp = subparsers.add_parser(
        "control",
        help="stride-to-stride stiffness control of a gait (LQR on the return map)",
        description="Solve a period-one gait of the EduBot model with per-stride inputs\n"
        "u1, u2 (factors on k1, k2 for the next half-stride), linearise its return map in\n"
        "the section state and the inputs (A, B by the implicit-function theorem on the\n"
        "gait BVP), design a feedback u = u* - K (q - q*) with python-control on the\n"
        "energy level (conservative model) or the full section (damped model), and\n"
        "confirm it in the nonlinear simulation: from the same perturbation the open\n"
        "loop diverges (for an unstable gait) and the closed loop converges.\n"
        "Prints the open- and closed-loop multipliers, B, the gain K and the\n"
        "distances to the gait return by return. EduBot models only (damped, conservative).",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    cp.add_argument("--gait", choices=("dominant",), default="dominant",
                    help="gait to control: dominant (the soft k1 leg lands first; default)")
    cp.add_argument("--energy", type=finite_float, default=None, metavar="E",
                    help="conservative model: energy of the gait in J, above M g l0 (the "
                    "potential energy at a level touchdown; default E0 = M g l0 + M 0.59^2/2)")
    cp.add_argument("--method", choices=("lqr", "place"), default="lqr",
                    help="lqr: control.dlqr with Q = q I, R = r I (default); place: "
                    "control.place with --poles")
    cp.add_argument("--q", dest="q_weight", type=positive_float, default=1.0, metavar="Q",
                    help="LQR state weight (Q = q I on the design coordinates; default 1)")
    cp.add_argument("--r", dest="r_weight", type=positive_float, default=1.0, metavar="R",
                    help="LQR input weight (R = r I; default 1)")
    cp.add_argument("--poles", type=_poles_arg, default=None, metavar="P1,P2",
                    help="closed-loop poles for --method place, which needs them (one per "
                    "design coordinate; negative values need '=', e.g. --poles=-0.2,0.1); "
                    "refused with --method lqr")
    cp.add_argument("--returns", type=int, default=40, metavar="N",
                    help="half-strides simulated open and closed loop (default 40)")
    cp.add_argument("--perturbation", type=positive_float, default=1e-3, metavar="D",
                    help="size of the start perturbation along the least stable open-loop "
                    "eigenvector (default 1e-3)")
    add_common(cp)
    cp.set_defaults(handler=control_main)
    return cp


@dataclass(frozen=True)
class ControlReport:
    """Everything ``edubot-opt control`` computes (one object, also for ``--json``)."""

    linearization: Linearization
    controller: Controller
    open_loop: ClosedLoopResult
    closed_loop: ClosedLoopResult
    b_fd_error: float
    q0: np.ndarray
    timings: dict

    @property
    def success(self) -> bool:
        return self.controller.stable and self.closed_loop.converged

    def to_dict(self) -> dict:
        return {
            "success": self.success,
            "linearization": self.linearization.to_dict(),
            "controller": self.controller.to_dict(),
            "start": self.q0.tolist(),
            "open_loop_simulation": self.open_loop.to_dict(),
            "closed_loop_simulation": self.closed_loop.to_dict(),
            "B_finite_difference_error": self.b_fd_error,
            "timings": self.timings,
        }


def run_control(
    system: HybridSystem,
    params: Sequence[float],
    variant: str,
    gait: str = "dominant",
    energy: float | None = None,
    method: str = "lqr",
    q_weight: float = 1.0,
    r_weight: float = 1.0,
    poles: Sequence[complex] | None = None,
    returns: int = 40,
    perturbation: float = 1e-3,
) -> ControlReport:
    """Gait, linearisation, design and nonlinear confirmation (the CLI's pipeline).

    Raises
    ------
    ModelError
        If the gait is not found.
    """
    from edubot_opt_problems.edubot import default_energy

    timings = {}
    t = time.perf_counter()
    p = np.asarray(params, float)
    if variant == "conservative" and energy is None:
        energy = default_energy(system.param_dict(p))
    sol = seeded_gait(system, p, variant, gait, energy)
    timings["gait"] = time.perf_counter() - t
    if not sol.success:
        raise ModelError(f"the {gait} gait was not found: {sol.message}")
    t = time.perf_counter()
    lin = linearize(sol, ("u1", "u2"))
    timings["linearize"] = time.perf_counter() - t
    t = time.perf_counter()
    Bfd = input_jacobian_fd(lin)
    timings["B_finite_differences"] = time.perf_counter() - t
    ctl = design_controller(lin, method, q_weight, r_weight, poles)
    # least stable open-loop direction in chart coordinates
    ev, vec = np.linalg.eig(lin.A_reduced)
    v = lin.basis @ np.real(vec[:, int(np.argmax(np.abs(ev)))])
    q0 = lin.perturb(perturbation * v / np.linalg.norm(v))
    t = time.perf_counter()
    ol = closed_loop_simulation(lin, None, q0, returns)
    cl = closed_loop_simulation(lin, ctl, q0, returns)
    timings["simulations"] = time.perf_counter() - t
    return ControlReport(lin, ctl, ol, cl, float(np.max(np.abs(Bfd - lin.B))), q0, timings)


def _fmt_mults(m) -> str:
    return ", ".join(f"{v.real:.6g}{v.imag:+.6g}i (|.| {abs(v):.6g})" if abs(v.imag) > 1e-12
                     else f"{v.real:.6g}" for v in m)


def control_main(args: argparse.Namespace) -> int:
    """Handler of ``edubot-opt control`` (see :func:`add_control_parser`); returns the exit code."""
    from edubot_opt_problems.edubot_control import edubot_control_model

    if args.returns < 1:
        raise OptionError(f"--returns {args.returns} is invalid: must be an integer >= 1")
    if args.method == "place" and args.poles is None:
        raise OptionError("--method place needs --poles P1,P2")
    if args.poles is not None and args.method != "place":
        raise OptionError("--poles is for --method place; --method lqr (the default) designs "
                          "the gain from --q and --r")
    if args.energy is not None and args.model != "conservative":
        raise ParameterError("--energy needs --model conservative")
    setup = model_from_args(args)
    require_edubot(setup, "control")
    if args.energy is not None:
        v = setup.params
        lowest = v["M"] * v["g"] * v["l0"]  # a touchdown has h >= l0 and a falling body
        if not args.energy > lowest:
            raise ParameterError(f"--energy {args.energy:g} J is invalid: a gait needs an "
                                 f"energy above M g l0 = {lowest:.6g} J (the potential energy "
                                 "at a level touchdown)")
    system = edubot_control_model(args.model, args.small_angle, args.liftoff)
    p = system.param_vector(setup.params)
    try:
        rep = run_control(system, p, args.model, args.gait, args.energy, args.method,
                          args.q_weight, args.r_weight, args.poles, args.returns,
                          args.perturbation)
    except ModelError as exc:
        msg = one_line(exc)
        if args.json:
            print_json("control", {"success": False, "message": msg, "model": model_json(setup)},
                       units_json(system, UNITS), indent=2)
        else:
            print(f"gait    not found: {msg}")
        return EXIT_FAILED
    if args.json:
        d = rep.to_dict()
        d["model"] = {**model_json(setup), "name": system.name}
        d["parameters"] = system.param_dict(p)
        print_json("control", d, units_json(system, UNITS), indent=2)
        return EXIT_OK if rep.success else EXIT_FAILED
    lin, ctl, ol, cl = rep.linearization, rep.controller, rep.open_loop, rep.closed_loop
    names = ", ".join(lin.chart_names)
    print(f"gait    {args.gait} ({' '.join(lin.sequence)}), q* = ({names}) = "
          f"({', '.join(f'{v:.8f}' for v in lin.q_star)}), u* = {lin.u_star.tolist()}")
    if lin.on_energy_level:
        print(f"        designed on the energy level E = {lin.energy_value:.10g} J "
              f"(input energy leak {lin.energy_leak:.2g})")
    print(f"open    multipliers {_fmt_mults(lin.open_loop_multipliers)}")
    print(f"B       {np.array2string(lin.B, precision=6)}  (vs finite differences "
          f"{rep.b_fd_error:.2g})".replace("\n", "\n        "))
    label = (f"LQR Q = {args.q_weight:g} I, R = {args.r_weight:g} I" if ctl.method == "lqr"
             else "pole placement")
    print(f"gain K  ({label}; u = u* - K (q - q*), q = ({names}))")
    for name, row in zip(lin.inputs, ctl.K, strict=True):
        print(f"        {name}: {'  '.join(f'{v:+.6g}' for v in row)}")
    print(f"closed  multipliers {_fmt_mults(ctl.closed_loop_multipliers)} "
          f"({'stable' if ctl.stable else 'UNSTABLE'})")
    print(f"start   q0 = q* + {args.perturbation:g} * (least stable eigenvector)")
    for tag, res in (("open", ol), ("closed", cl)):
        d = res.distances
        print(f"{tag:<7} {res.status.value}: distance {d[0]:.3g} -> {d[-1]:.3g} in "
              f"{res.returns} returns (rate {res.rate:.4g} per return)")
    print("result  " + ("closed loop confirmed in the nonlinear simulation" if rep.success
                        else f"closed loop NOT confirmed: {cl.message}"))
    return EXIT_OK if rep.success else EXIT_FAILED
