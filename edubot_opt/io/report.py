"""Stability report of a solved gait, and its confirmation by forward simulation.

:func:`stability_report` turns a :class:`~edubot_opt.orbit.solve.GaitSolution` into a
Markdown document: the model, every parameter with its provenance, the
touchdown state, the event sequence with event times, the (half-stride)
period, the Floquet multipliers (half and full stride, modulus and argument),
the spectral radius and the stable/unstable verdict, the trivial multipliers by
name, the BVP residual, the discretisation error estimate, the admissibility
verdict and an independent confirmation by simulation. A failed solve (no gait)
gives a report that says so, with the evidence (IPOPT status, residual,
admissibility).

:func:`confirm_by_simulation` is that confirmation on its own: it perturbs the
fixed point along the leading eigenvector of the return-map Jacobian, iterates
the return map built on the event-driven simulator (no BVP, no sensitivities)
and compares the measured per-return growth of the perturbation with the
modulus of the leading multiplier.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum

import numpy as np

from edubot_opt.core.errors import OptionError
from edubot_opt.core.jsonio import multiplier_record, to_jsonable
from edubot_opt.model.presets import Preset, get_preset, preset_names
from edubot_opt.orbit.solve import SolveOptions
from edubot_opt.orbit.verify import scheduled_return
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

__all__ = [
    "Confirmation", "ConfirmationStatus", "confirm_by_simulation", "stability_report",
    "infer_preset",
]

#: relative and absolute agreement tolerance of :func:`confirm_by_simulation`
CONFIRM_RTOL = 0.05
CONFIRM_ATOL = 0.02


class ConfirmationStatus(str, Enum):
    """Verdict of :func:`confirm_by_simulation` (:attr:`Confirmation.status`)."""

    CONFIRMED = "confirmed"  #: the measured growth agrees with the multiplier
    DISAGREES = "disagrees"  #: the measured growth differs from the multiplier
    NOT_MEASURED = "not_measured"  #: too few distances in the linear range to fit
    NO_GAIT = "no_gait"  #: the solution is no gait: nothing to confirm


@dataclass(frozen=True)
class Confirmation:
    """Outcome of :func:`confirm_by_simulation`.

    Attributes
    ----------
    success
        Same as ``agree``: the simulation confirms the multiplier.
    status
        :class:`ConfirmationStatus`.
    observed
        Measured growth factor of the distance to the fixed point per return
        (per half-stride for a mirrored gait); ``nan`` if it could not be measured.
    predicted
        ``|multiplier|`` it is compared with.
    agree
        ``|observed - predicted| <= max(rtol * predicted, atol)``.
    message
        One sentence: what was measured and the verdict.
    multiplier
        The multiplier whose modulus was predicted.
    distances
        Distance to the fixed point (chart coordinates) after ``n = 0, 1, ...``
        returns, as long as the trajectory returned and stayed in the linear range.
    fit
        Indices ``n`` of the distances used by the fit.
    amplitude, rtol, atol
        Settings of the check.
    simulator
        What simulated the returns: ``'schedule'`` (CVODES along the gait's event
        schedule, every guard and domain condition checked:
        :func:`~edubot_opt.orbit.verify.scheduled_return`), ``'event-driven'``
        (the adaptive simulator of :class:`~edubot_opt.sim.returnmap.ReturnMap`,
        for returns that leave the schedule), or both joined by ``'+'``.
    """

    observed: float
    predicted: float
    agree: bool
    message: str
    multiplier: complex = complex("nan")
    distances: tuple[float, ...] = ()
    fit: tuple[int, ...] = ()
    amplitude: float = math.nan
    rtol: float = CONFIRM_RTOL
    atol: float = CONFIRM_ATOL
    #: set by :func:`confirm_by_simulation`; derived from ``agree`` and ``observed`` otherwise
    status: ConfirmationStatus | None = None
    simulator: str = ""

    def __post_init__(self) -> None:
        if self.status is None:
            st = (ConfirmationStatus.CONFIRMED if self.agree else
                  ConfirmationStatus.NOT_MEASURED if math.isnan(self.observed) else
                  ConfirmationStatus.DISAGREES)
            object.__setattr__(self, "status", st)

    @property
    def success(self) -> bool:
        """The simulation confirms the multiplier (same as ``agree``)."""
        return bool(self.agree)

    def to_dict(self) -> dict:
        """JSON-ready summary (non-finite numbers as ``None``)."""
        return to_jsonable({
            "success": self.success,
            "status": self.status,
            "observed": float(self.observed),
            "predicted": float(self.predicted),
            "agree": bool(self.agree),
            "message": self.message,
            "multiplier": multiplier_record(self.multiplier),
            "amplitude": float(self.amplitude),
            "distances": [float(d) for d in self.distances],
            "fit": list(self.fit),
            "simulator": self.simulator,
        })

    def _repr_markdown_(self) -> str:
        """Jupyter display: the confirmation section of the stability report."""
        return "\n".join(["## Confirmation by simulation", "", *_confirmation_lines(self), ""])


def _leading_direction(jac: np.ndarray, leading: complex) -> np.ndarray:
    """Unit real direction of the eigenvector of ``jac`` closest to ``leading``."""
    vals, vecs = np.linalg.eig(jac)
    v = vecs[:, int(np.argmin(np.abs(vals - leading)))]
    d = v.real if np.linalg.norm(v.real) >= 0.1 * np.linalg.norm(v) else v.imag
    return d / np.linalg.norm(d)


def confirm_by_simulation(
    sol,
    multiplier: complex | None = None,
    amplitude: float = 1e-4,
    half_strides: int = 30,
    *,
    rtol: float = CONFIRM_RTOL,
    atol: float = CONFIRM_ATOL,
    nonlinear: float = 1e-2,
    noise: float | None = None,
    options: SimOptions | None = None,
) -> Confirmation:
    """Confirm the leading multiplier of a gait by forward simulation.

    The fixed point ``q0`` (chart coordinates) is perturbed by ``amplitude``
    along the real part of the leading eigenvector of ``sol.floquet().jacobian``
    and the (mirrored) return map :class:`~edubot_opt.sim.returnmap.ReturnMap`,
    built on the adaptive event-driven simulator, is applied up to
    ``half_strides`` times. The per-return growth factor of the distance
    ``d_n = |q_n - q0|`` is the exponential of the least-squares slope of
    ``log d_n`` against ``n`` over the iterates with ``noise < d_n <= nonlinear``.
    Iteration stops early when ``d_n > nonlinear`` (an unstable gait has left
    the linear range) or the trajectory does not return to the section.

    Parameters
    ----------
    sol
        A :class:`~edubot_opt.orbit.solve.GaitSolution`.
    multiplier
        Multiplier whose modulus is the prediction; default: the leading one.
        The perturbation always follows the computed leading eigenvector, so a
        wrong ``multiplier`` must disagree with the measurement.
    amplitude
        Size of the initial perturbation (chart units).
    half_strides
        Largest number of returns.
    rtol, atol
        Agreement tolerance: ``|observed - predicted| <= max(rtol * predicted, atol)``.
    nonlinear
        Distance above which the iterates are no longer in the linear range.
    noise
        Distance below which the iterates are numerical noise; default
        ``max(1e-9, 100 |P(q0) - q0|)`` (the simulated map's own offset at ``q0``).
    options
        Simulation options of the return map (default ``rtol=1e-12``).

    Returns
    -------
    Confirmation

    Notes
    -----
    Why 5 % relative or 0.02 absolute: for a real leading multiplier the start
    along its eigenvector makes the other components small and they decay
    relative to it like ``(|l2| / |l1|)^n``; the nonlinear terms change the
    ratio by ``O(d_n)`` with ``d_n <= 1e-2``; so the fit is typically good to
    ``1e-4`` or better (the damped EduBot gait agrees to about 2e-5). A complex leading
    pair makes ``log d_n`` oscillate by a bounded amount (the real part of a
    rotating eigenvector), which biases a 30-point slope by up to a few percent.
    The tolerance must still separate the leading multiplier from the next one
    (``0.796`` from ``0.534`` for the damped EduBot gait) and from wrong values.
    The absolute floor ``0.02`` matters for small multipliers, whose distances
    reach the noise floor after a few returns.
    """
    if not (isinstance(amplitude, (int, float)) and 0 < amplitude < 1):
        raise OptionError(f"amplitude = {amplitude!r} is invalid: must be a number in (0, 1)")
    if not (isinstance(half_strides, int) and half_strides >= 2):
        raise OptionError(f"half_strides = {half_strides!r} is invalid: must be an integer >= 2")
    if not sol.success:
        return Confirmation(math.nan, math.nan, False,
                            f"no gait to confirm: {sol.message}", amplitude=amplitude,
                            rtol=rtol, atol=atol, status=ConfirmationStatus.NO_GAIT)
    fl = sol.floquet()
    mult = complex(fl.leading if multiplier is None else multiplier)
    predicted = abs(mult)
    direction = _leading_direction(np.asarray(fl.jacobian, float), fl.leading)
    opts = options or SimOptions(rtol=1e-12, atol=1e-14, t_max=max(5.0, 10.0 * sol.period))
    P = ReturnMap(sol.system, sol.params, mirrored=fl.mirrored, options=opts)
    q0 = np.asarray(sol.q0, float)
    n_hs = sol.half_strides  # one return of a period-n gait is its n-half-stride map
    used: set[str] = set()
    # with the default simulation, each return follows the gait's event schedule in C
    # (a perturbation inside the linear range keeps the events; any return that does
    # not, e.g. an unstable gait leaving, is simulated by the event-driven simulator)
    scheduled = (options is None and getattr(sol, "bvp", None) is not None
                 and not sol.bvp.schedule.zero_segments)
    durations = np.asarray(sol.durations, float)

    def returned(q):
        nonlocal durations
        if scheduled:
            so = getattr(getattr(sol, "solver", None), "options", None) or SolveOptions()
            r = scheduled_return(sol.bvp, sol.params, q, durations, so.dense_points,
                                 so.verify_rtol, so.domain_tol)
            if r.success:
                used.add("schedule")
                durations = r.durations
                return r.q, None
        r = P.evaluate(q, crossings=n_hs)
        used.add("event-driven")
        return (r.q, None) if r.success else (None, r.message)

    if noise is None:
        r0, _ = returned(q0)
        offset = float(np.linalg.norm(r0 - q0)) if r0 is not None else math.inf
        noise = max(1e-9, 100.0 * offset)
    q = q0 + amplitude * direction
    dist = [float(np.linalg.norm(q - q0))]
    stop = f"{half_strides} returns"
    for _ in range(half_strides):
        q_next, why = returned(q)
        if q_next is None:
            stop = f"no return after {len(dist) - 1} returns ({why})"
            break
        q = q_next
        dist.append(float(np.linalg.norm(q - q0)))
        if dist[-1] > nonlinear:
            stop = f"the distance left the linear range (> {nonlinear:g}) after {len(dist) - 1}"
            break
    simulator = "+".join(k for k in ("schedule", "event-driven") if k in used)
    d = np.array(dist)
    use = np.nonzero((d > noise) & (d <= nonlinear))[0]
    if len(use) < 3:
        return Confirmation(
            math.nan, predicted, False,
            f"could not measure the growth: only {len(use)} of {len(d)} distances lie between "
            f"the noise floor {noise:.2g} and {nonlinear:g} ({stop})",
            mult, tuple(dist), tuple(int(i) for i in use), amplitude, rtol, atol,
            simulator=simulator,
        )
    slope = np.polyfit(use.astype(float), np.log(d[use]), 1)[0]
    observed = float(math.exp(slope))
    tol = max(rtol * predicted, atol)
    agree = abs(observed - predicted) <= tol
    verdict = "agrees with" if agree else "DISAGREES with"
    per = "per return" if n_hs == 1 else f"per return (one return: {n_hs} half-strides)"
    msg = (f"perturbation {amplitude:g} along the leading eigenvector grows by {observed:.6g} "
           f"{per} (fit over n = {use[0]}..{use[-1]}, {stop}); this {verdict} "
           f"|multiplier| = {predicted:.6g} (tolerance {tol:.3g})")
    return Confirmation(observed, predicted, agree, msg, mult, tuple(dist),
                        tuple(int(i) for i in use), amplitude, rtol, atol, simulator=simulator)


# ------------------------------------------------------------------ report
def infer_preset(system, params) -> Preset | None:
    """The registered preset whose values equal ``params`` exactly, if any."""
    values = system.param_dict(params)
    for name in preset_names():
        pre = get_preset(name)
        try:
            resolved = pre.resolve()
        except ValueError:  # pragma: no cover - a preset that does not resolve
            continue
        if all(n in resolved and resolved[n] == v for n, v in values.items()):
            return pre
    return None


def _fmt(v: float, digits: int = 10) -> str:
    return f"{v:.{digits}g}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _model_lines(sol) -> list[str]:
    system = sol.system
    lines = [f"- name: `{system.name}`"]
    info = system.info
    for key in ("variant", "small_angle", "liftoff"):
        if key in info:
            lines.append(f"- {key.replace('_', ' ')}: {info[key]}")
    if system.description:
        lines.append(f"- {' '.join(system.description.split())}")
    if sol.energy is not None:
        lines.append(f"- posed at energy E = {_fmt(sol.energy)} (conserved; unfolding parameter "
                     f"{sol.unfolding:.3g})")
    return lines


def _parameter_lines(sol, preset, overrides) -> list[str]:
    system = sol.system
    values = system.param_dict(sol.params)
    lines = []
    if preset is None:
        lines.append("The parameters match no registered preset and none was given, so their "
                     "sources are not recorded.")
        lines.append("")
    else:
        lines.append(f"Preset `{preset.name}`"
                     + (f" ({preset.description})" if preset.description else "")
                     + (f"; set by user: {', '.join(sorted(overrides))}" if overrides else "")
                     + ".")
        lines.append("")
    rows = []
    for prm in system.parameters:
        src = preset.source(prm.name, overrides) if preset is not None else "not recorded"
        if preset is not None and prm.name not in preset.values and prm.name not in overrides:
            src = f"model default ({src})"
        rows.append([f"`{prm.name}`", _fmt(values[prm.name]), prm.unit or "-", src])
    return lines + _table(["parameter", "value", "unit", "source"], rows)


def _event_info(system, mode: str, name: str) -> str:
    try:
        info = system.transition(mode, name).info
    except ValueError:
        return ""
    parts = []
    if "kind" in info:
        parts.append(str(info["kind"]).replace("_", " "))
    if "leg" in info:
        parts.append(f"leg {info['leg']}")
    if "spring" in info:
        parts.append(f"spring {info['spring']}" + (" (soft)" if info.get("soft") else ""))
    return ", ".join(parts)


def _touchdown_lines(sol) -> list[str]:
    system = sol.system
    units = {s.name: s.unit for s in system.states}
    z = sol.touchdown()
    rows = [[f"`{n}`", _fmt(v), units.get(n) or "-"] for n, v in z.items()]
    sec = system.require_section()
    first = _event_info(system, sec.pre_mode, sol.sequence[0])
    lines = ["State just before the section event (start of the period):", ""]
    lines += _table(["state", "value", "unit"], rows)
    lines += ["", "Chart coordinates: " + ", ".join(
        f"{n} = {_fmt(v)}" for n, v in zip(sec.chart_names, sol.q0, strict=True))]
    if first:
        lines.append(f"First event: `{sol.sequence[0]}` ({first}).")
    n = sol.half_strides
    if n > 1:
        # a period-n orbit has n distinct touchdowns: list every one (physical frame)
        closing = sol.bvp.options.closing
        how = ("closes with the mirror, S x_end = z0" if closing == "symmetry"
               else "closes periodically, x_end = z0")
        names = list(system.state_names)
        rows = [[str(k), f"`{td['event']}`", _fmt(td["time"]), f"`{td['mode']}`",
                 *(_fmt(td[name]) for name in names)]
                for k, td in enumerate(sol.touchdowns())]
        lines += ["", f"Every touchdown of the orbit ({n} half-strides; it {how}), physical "
                  "frame, just before the event:", ""]
        lines += _table(["k", "event", "t [s]", "mode before",
                         *(f"{name} [{units.get(name) or '-'}]" for name in names)], rows)
    return lines


def _sequence_lines(sol) -> list[str]:
    system = sol.system
    sec = system.require_section()
    times = [0.0, *map(float, sol.event_times)]
    modes_before = [sec.pre_mode, *sol.modes]
    rows = []
    for k, (name, t) in enumerate(zip(sol.sequence, times, strict=True)):
        after = sol.modes[k] if k < len(sol.modes) else "(closing map)"
        dur = _fmt(float(sol.durations[k])) if k < len(sol.durations) else "-"
        rows.append([str(k), f"`{name}`", _fmt(t), f"`{modes_before[k]}` -> `{after}`", dur,
                     _event_info(system, modes_before[k], name)])
    lines = [f"Word: `{' '.join(sol.sequence)}`", ""]
    return lines + _table(["k", "event", "t [s]", "mode", "next segment [s]", "what"], rows)


def _mult_rows(mults) -> list[list[str]]:
    rows = []
    for i, m in enumerate(mults):
        m = complex(m)
        rows.append([str(i + 1), _fmt(m.real), _fmt(m.imag), _fmt(abs(m)),
                     _fmt(cmath.phase(m), 6), _fmt(math.degrees(cmath.phase(m)), 6)])
    return rows


def _stability_lines(sol, fl) -> list[str]:
    per = "half-stride" if fl.mirrored else "period"
    if sol.half_strides > 1:
        per = f"period ({sol.half_strides} half-strides)"
    hdr = ["#", "re", "im", "modulus", "argument [rad]", "argument [deg]"]
    lines = [f"Non-trivial multipliers per {per} (from saltation matrices and the BVP "
             "flow sensitivities):", ""]
    lines += _table(hdr, _mult_rows(fl.multipliers))
    if fl.mirrored:
        n2 = 2 * sol.half_strides
        what = "Full stride (two mirrored half-strides" if n2 == 2 else \
            f"Whole physical period ({n2} half-strides: twice the mirrored period"
        lines += ["", f"{what}, the squares):", ""]
        lines += _table(hdr, _mult_rows(fl.full_stride))
    n_out = int(np.sum(np.abs(fl.multipliers) >= 1.0))
    verdict = ("**stable**: every non-trivial multiplier lies strictly inside the unit circle"
               if fl.stable else
               f"**unstable**: {n_out} non-trivial multiplier{'s' if n_out != 1 else ''} on or "
               "outside the unit circle")
    lines += ["", f"- spectral radius: {_fmt(fl.spectral_radius)}", f"- verdict: {verdict}"]
    if fl.trivial:
        lines += ["", "Trivial multipliers (removed from the list above; they equal 1 by "
                  "construction):", ""]
        lines += _table(["name", "value", "distance from 1"],
                        [[n, _fmt(complex(v).real, 14) + (f" {complex(v).imag:+.3g}i"
                                                          if complex(v).imag else ""),
                          f"{abs(complex(v) - 1):.3g}"] for n, v in fl.trivial])
    if sol.energy is not None and len(fl.multipliers) == 2:
        prod = complex(np.prod(fl.multipliers))
        lines += ["", f"Area preservation on the energy level: product of the two non-trivial "
                  f"multipliers = {_fmt(prod.real)} (|product - 1| = {abs(prod - 1):.3g})."]
    return lines


def _accuracy_lines(sol) -> list[str]:
    return [
        f"- IPOPT status: `{sol.ipopt_status}` after {sol.iterations} iterations "
        f"({sol.solve_time:.3g} s)",
        f"- residual (largest constraint violation): {sol.residual:.3g}",
        f"- discretisation error estimate (BVP end state vs adaptive simulation): "
        f"{_num_text(sol.error_estimate)}",
        f"- admissibility: {'admissible' if sol.admissible else 'NOT admissible'} "
        f"({sol.admissibility.message})",
    ]


def _num_text(v: float, digits: int = 3) -> str:
    return f"{v:.{digits}g}" if math.isfinite(v) else "not available"


def _confirmation_lines(c: Confirmation) -> list[str]:
    lines = [
        f"- verdict: **{'confirmed' if c.agree else 'NOT confirmed'}**",
        f"- observed growth of the perturbation per return: {_num_text(c.observed, 7)}",
        f"- predicted: modulus of the leading multiplier {_num_text(c.predicted, 7)}",
        f"- {c.message}",
    ]
    if c.distances:
        rows = []
        for n, dn in enumerate(c.distances):
            ratio = _num_text(dn / c.distances[n - 1], 5) if n and c.distances[n - 1] > 0 else "-"
            rows.append([str(n), f"{dn:.4e}", ratio, "yes" if n in c.fit else "no"])
        lines += ["", "<details><summary>distance to the fixed point per return</summary>", ""]
        lines += _table(["n", "distance", "ratio", "in fit"], rows)
        lines += ["", "</details>"]
    return lines


def stability_report(
    sol,
    preset: Preset | str | None = None,
    overrides: Mapping[str, float] | None = None,
    confirm: bool | Confirmation = True,
    title: str | None = None,
    origin: str | None = None,
) -> str:
    """Markdown stability report of a gait (or of the failure to find one).

    Parameters
    ----------
    sol
        A :class:`~edubot_opt.orbit.solve.GaitSolution`.
    preset
        Preset (or its name) the parameters came from; sources of the values are
        taken from it (``Preset.source``). Default: the registered preset whose
        values equal the solution's parameters, if any.
    overrides
        Parameters set by the user on top of the preset (marked ``set by user``).
    confirm
        Run :func:`confirm_by_simulation` (``True``), skip it (``False``), or a
        :class:`Confirmation` computed already.
    title
        First heading (default: ``Stability report: <model>``).
    origin
        How the orbit was found (e.g. the settling run a period was read off),
        printed under the heading.

    Returns
    -------
    str
        The Markdown text.
    """
    overrides = dict(overrides or {})
    if isinstance(preset, str):
        preset = get_preset(preset)
    if preset is None:
        preset = infer_preset(sol.system, sol.params)
    name = sol.system.name
    lines = [f"# {title or f'Stability report: {name}'}", ""]
    if origin:
        lines += [f"Found by: {origin}", ""]
    if not sol.success:
        lines += ["**No gait:** the boundary-value problem did not give an admissible periodic "
                  "orbit, so there are no multipliers to report.", "",
                  f"Evidence: {sol.message}", ""]
    lines += ["## Model", "", *_model_lines(sol), ""]
    lines += ["## Parameters", "", *_parameter_lines(sol, preset, overrides), ""]
    if not sol.success:
        lines += ["## Evidence", "", *_accuracy_lines(sol), "",
                  f"Closest attempt: sequence `{' '.join(sol.sequence)}`; its last iterate "
                  "(not a gait): "
                  + ", ".join(f"{n} = {_fmt(v, 8)}" for n, v in sol.touchdown().items())
                  + "; segment durations [s]: "
                  + ", ".join(_fmt(float(t), 4) for t in sol.durations) + "."]
        if len(sol.durations) and float(sol.durations[0]) < 1e-6:
            lines += ["", f"The first segment has shrunk to {float(sol.durations[0]):.2g} s: the "
                      f"first two events (`{sol.sequence[0]}`, `{sol.sequence[1]}`) coincide, "
                      "so the solver has drifted onto the boundary where this sequence "
                      "degenerates rather than to an orbit that follows it."]
        lines.append("")
        return "\n".join(lines)
    fl = sol.floquet()
    per = "half-stride (mirrored)" if fl.mirrored else "period"
    if sol.half_strides > 1:
        per = f"period ({sol.half_strides} half-strides{', mirrored' if fl.mirrored else ''})"
    lines += ["## Touchdown state", "", *_touchdown_lines(sol), ""]
    lines += ["## Event sequence", "", *_sequence_lines(sol), ""]
    lines += ["## Period", "", f"- {per}: {_fmt(sol.period)} s",
              f"- half-strides: {sol.half_strides}"]
    if fl.mirrored:
        full = "full stride" if sol.half_strides == 1 else \
            f"whole physical period ({2 * sol.half_strides} half-strides)"
        lines.append(f"- {full}: {_fmt(2 * sol.period)} s")
    lines += ["", "## Stability", "", *_stability_lines(sol, fl), ""]
    lines += ["## Accuracy and admissibility", "", *_accuracy_lines(sol), ""]
    if confirm is not False:
        c = confirm if isinstance(confirm, Confirmation) else confirm_by_simulation(sol)
        lines += ["## Confirmation by simulation", "", *_confirmation_lines(c), ""]
    return "\n".join(lines)
