"""Hybrid-system description in CasADi symbolics.

A :class:`HybridSystem` is data: named states and parameters, modes with vector
fields (and optional named outputs such as leg forces or energy), transitions
(a scalar guard with a crossing direction, a target mode and a reset), terminal
conditions that stop a simulation (roll-over, falling), and a Poincaré section
for return maps (optionally with a symmetry, such as the mirror map of a
half-stride). Nothing here knows about a particular model: models are written
with this API in ``problems/``.

Conventions
-----------
* A guard ``g(x, p)`` fires when it crosses zero in its ``direction``
  (``+1``: from negative to positive, ``-1``: from positive to negative).
* Section coordinates (the *chart*) are taken on the state just *before* the
  section transition fires; ``lift`` maps chart coordinates back to such a
  state, lying on the guard, in the section's ``pre_mode``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import casadi as ca
import numpy as np

from edubot_opt.core.cache import FunctionCache
from edubot_opt.core.errors import ModelError, ParameterError, StateError
from edubot_opt.core.validate import check_vector

__all__ = [
    "StateVar",
    "Parameter",
    "Mode",
    "Transition",
    "Terminal",
    "Symmetry",
    "Section",
    "TimeScale",
    "HybridSystem",
]


@dataclass(frozen=True)
class StateVar:
    """A named continuous state with a unit."""

    name: str
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class Parameter:
    """A named model parameter with a default value and a valid range.

    Parameters
    ----------
    name, default, unit, description
        Identification and default value.
    lower, upper
        Bounds of the valid range.
    lower_strict, upper_strict
        Whether the bound itself is excluded (``> lower`` rather than ``>= lower``).
    optional
        A parameter mapping may omit it (its default is used): for inputs with a
        neutral default, such as a stiffness factor 1. Any other parameter must
        be given (see :meth:`HybridSystem.param_vector`).
    """

    name: str
    default: float
    unit: str = ""
    lower: float = -math.inf
    upper: float = math.inf
    lower_strict: bool = False
    upper_strict: bool = False
    description: str = ""
    optional: bool = False

    def range_text(self) -> str:
        """Human-readable valid range, e.g. ``'> 0'`` or ``'>= 1'``."""
        parts = []
        if self.lower > -math.inf:
            parts.append(f"{'>' if self.lower_strict else '>='} {self.lower:g}")
        if self.upper < math.inf:
            parts.append(f"{'<' if self.upper_strict else '<='} {self.upper:g}")
        return " and ".join(parts) if parts else "any finite value"

    def validate(self, value: object) -> float:
        """Return ``value`` as a float or raise :class:`ParameterError`."""
        if isinstance(value, (bool, np.bool_, complex, np.complexfloating)):
            raise ParameterError(
                f"parameter {self.name} = {value!r} is not a real number; valid: "
                f"{self.range_text()}"
            )
        try:
            v = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ParameterError(
                f"parameter {self.name} = {value!r} is not a number; valid: {self.range_text()}"
            ) from None
        ok = math.isfinite(v)
        if ok and self.lower > -math.inf:
            ok = v > self.lower if self.lower_strict else v >= self.lower
        if ok and self.upper < math.inf:
            ok = v < self.upper if self.upper_strict else v <= self.upper
        if not ok:
            raise ParameterError(
                f"parameter {self.name} = {v!r} is outside its valid range: "
                f"{self.name} must be finite and {self.range_text()}"
            )
        return v


@dataclass(frozen=True)
class TimeScale:
    """A time scale of the dynamics, as a function of the parameters.

    Parameter sets whose time scale is below ``minimum`` are refused by
    :meth:`HybridSystem.param_vector`: the flow then varies faster than any
    integrator step the simulations and transcriptions take over their horizon
    (``reason`` says why in the model's terms).

    Attributes
    ----------
    name
        The formula in words, e.g. ``'roll sqrt(J / (gamma k w^2))'``.
    expr
        Expression in the model's parameter symbols (seconds).
    minimum
        Smallest admissible value (s).
    reason
        Why smaller values are refused.
    """

    name: str
    expr: ca.SX
    minimum: float
    reason: str = ""


@dataclass(frozen=True)
class Mode:
    """A discrete mode: its vector field and named outputs (symbolic in ``x, p``)."""

    name: str
    rhs: ca.SX
    outputs: Mapping[str, ca.SX]
    info: Mapping[str, object] = field(default_factory=dict)
    domain: ca.SX | None = None  #: expressions that are >= 0 wherever the mode is valid


@dataclass(frozen=True)
class Transition:
    """A guarded jump ``source -> target`` with reset ``x+ = reset(x-, p)``."""

    name: str
    source: str
    target: str
    guard: ca.SX
    direction: int
    reset: ca.SX | None = None
    info: Mapping[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class Terminal:
    """A condition that ends a simulation with a named physical outcome."""

    name: str
    guard: ca.SX
    direction: int
    message: str


@dataclass(frozen=True)
class Symmetry:
    """A discrete symmetry ``(x, mode) -> (state_map(x), mode_map[mode])``."""

    state_map: ca.SX
    mode_map: Mapping[str, str]


@dataclass(frozen=True)
class Section:
    """A Poincaré section made of one or more transitions.

    Attributes
    ----------
    transitions
        ``(source mode, transition name)`` pairs whose firing is a section crossing.
    pre_mode
        Mode from which ``lift`` states start (the section transition fires at once).
    chart, chart_names
        Section coordinates as a function of the pre-event state.
    lift
        Pre-event state as a function of the chart coordinates ``q`` and ``p``.
    symmetry
        If given, return maps are composed with it (``z -> S P(z)``).
    """

    transitions: frozenset[tuple[str, str]]
    pre_mode: str
    chart: ca.SX
    chart_names: tuple[str, ...]
    lift: ca.SX
    q: ca.SX
    symmetry: Symmetry | None = None


class HybridSystem:
    """A hybrid dynamical system described with CasADi ``SX`` expressions.

    Parameters
    ----------
    name
        Model name (used in reports and files).
    states
        Continuous states, in order.
    parameters
        Model parameters, in order.
    description
        One-paragraph description for reports.
    ignored_parameters
        Names a parameter mapping may carry without being a parameter of this
        model: those of its sibling variants (e.g. the damped EduBot's dampers
        for the conservative one), so one preset serves every variant. They are
        ignored; any other unknown name is an error.

    Notes
    -----
    The compiled functions of a model are reached by name: :meth:`vector_field`,
    :meth:`reset_map`, :meth:`guard`, :meth:`output`, :meth:`outputs`,
    :meth:`domain` (and :meth:`function` for the per-mode stacks the simulator
    uses). Each is a CasADi ``Function`` with named inputs ``x``, ``p`` and a
    named output, built once and kept in :attr:`cache`.

    Examples
    --------
    >>> sys = HybridSystem("bouncer", [StateVar("y"), StateVar("v")], [Parameter("g", 9.81)])
    >>> y, v, g = sys.sym("y"), sys.sym("v"), sys.sym("g")
    >>> sys.add_mode("fall", ca.vertcat(v, -g))
    >>> sys.add_transition("impact", "fall", "fall", y, -1, reset=ca.vertcat(y, -0.9 * v))
    >>> float(sys.reset_map("fall", "impact")(x=[0.0, -2.0], p=[9.81])["xplus"][1])
    1.8
    """

    def __init__(
        self,
        name: str,
        states: Sequence[StateVar],
        parameters: Sequence[Parameter],
        description: str = "",
        ignored_parameters: Sequence[str] = (),
    ) -> None:
        self.name = name
        self.description = description
        self.states = tuple(states)
        self.parameters = tuple(parameters)
        names = [s.name for s in self.states] + [q.name for q in self.parameters]
        if len(set(names)) != len(names):
            raise ModelError(f"state and parameter names must be unique, got {names}")
        self.ignored_parameters = frozenset(ignored_parameters) - set(names)
        self._time_scales: list[TimeScale] = []
        self.x = ca.SX.sym("x", len(self.states))
        self.p = ca.SX.sym("p", len(self.parameters))
        self._modes: dict[str, Mode] = {}
        self._transitions: dict[str, list[Transition]] = {}
        self._terminals: list[Terminal] = []
        self.section: Section | None = None
        #: compiled functions of the model, keyed ``(kind, *args)``: the kinds of
        #: :meth:`function`, ``('rk_flow', mode, steps, energy, keep)``
        #: (:func:`~edubot_opt.orbit.transcription.flow_function`) and
        #: ``('compiled', mode)`` (:func:`~edubot_opt.sim.simulate.compiled`)
        self.cache = FunctionCache(f"HybridSystem {name}")
        self.info: dict[str, object] = {}

    # ------------------------------------------------------------------ names
    @property
    def nx(self) -> int:
        return len(self.states)

    @property
    def np(self) -> int:
        return len(self.parameters)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(q.name for q in self.parameters)

    @property
    def modes(self) -> Mapping[str, Mode]:
        return MappingProxyType(self._modes)

    @property
    def terminals(self) -> tuple[Terminal, ...]:
        return tuple(self._terminals)

    @property
    def output_names(self) -> tuple[str, ...]:
        first = next(iter(self._modes.values()), None)
        return tuple(first.outputs) if first else ()

    def sym(self, name: str) -> ca.SX:
        """Symbol of the state or parameter called ``name``."""
        if name in self.state_names:
            return self.x[self.state_names.index(name)]
        if name in self.parameter_names:
            return self.p[self.parameter_names.index(name)]
        raise ModelError(
            f"{name!r} is neither a state {self.state_names} nor a parameter "
            f"{self.parameter_names} of model {self.name}"
        )

    def state_index(self, name: str) -> int:
        """Index of state ``name``."""
        if name not in self.state_names:
            raise ModelError(f"unknown state {name!r}; states are {self.state_names}")
        return self.state_names.index(name)

    # ------------------------------------------------------------- building
    def _column(self, expr: ca.SX | Sequence, n: int, what: str) -> ca.SX:
        e = ca.vertcat(*expr) if isinstance(expr, (list, tuple)) else ca.SX(expr)
        if e.shape != (n, 1):
            raise ModelError(f"{what} must have shape ({n}, 1), got {e.shape}")
        return e

    def _check_free(self, expr: ca.SX, what: str, extra: Sequence[ca.SX] = ()) -> None:
        allowed = ca.vertcat(self.x, self.p, *extra)
        f = ca.Function("check", [allowed], [expr], {"allow_free": True})
        if f.has_free():
            raise ModelError(
                f"{what} depends on symbols other than the states and parameters: {f.free_sx()}"
            )

    def add_mode(
        self,
        name: str,
        rhs: ca.SX | Sequence,
        outputs: Mapping[str, ca.SX] | None = None,
        info: Mapping[str, object] | None = None,
        domain: Sequence[ca.SX] | None = None,
    ) -> Mode:
        """Add a mode with vector field ``rhs(x, p)`` and optional named outputs.

        ``domain`` lists expressions that must stay ``>= 0`` along any admissible
        trajectory in this mode (e.g. a grounded leg is compressed); periodic-orbit
        solvers check them.
        """
        if name in self._modes:
            raise ModelError(f"mode {name!r} is already defined")
        rhs = self._column(rhs, self.nx, f"vector field of mode {name!r}")
        self._check_free(rhs, f"vector field of mode {name!r}")
        outs = {k: ca.SX(v) for k, v in (outputs or {}).items()}
        if self._modes and set(outs) != set(self.output_names):
            raise ModelError(
                f"mode {name!r} has outputs {sorted(outs)}, other modes {sorted(self.output_names)}"
            )
        if self._modes:
            outs = {k: outs[k] for k in self.output_names}
        dom = ca.vertcat(*domain) if domain else ca.SX(0, 1)
        self._check_free(dom, f"domain of mode {name!r}")
        mode = Mode(name, rhs, MappingProxyType(outs), MappingProxyType(dict(info or {})), dom)
        self._modes[name] = mode
        self._transitions[name] = []
        return mode

    def _need_mode(self, name: str) -> Mode:
        if name not in self._modes:
            raise ModelError(f"unknown mode {name!r}; modes are {list(self._modes)}")
        return self._modes[name]

    def add_transition(
        self,
        name: str,
        source: str,
        target: str,
        guard: ca.SX,
        direction: int,
        reset: ca.SX | Sequence | None = None,
        info: Mapping[str, object] | None = None,
    ) -> Transition:
        """Add a guarded transition; ``reset=None`` is the identity map."""
        self._need_mode(source)
        self._need_mode(target)
        if direction not in (-1, 1):
            raise ModelError(f"direction of transition {name!r} must be +1 or -1, got {direction}")
        guard = self._column(guard, 1, f"guard of transition {name!r}")
        self._check_free(guard, f"guard of transition {name!r}")
        if reset is not None:
            reset = self._column(reset, self.nx, f"reset of transition {name!r}")
            self._check_free(reset, f"reset of transition {name!r}")
        if any(t.name == name for t in self._transitions[source]):
            raise ModelError(f"mode {source!r} already has a transition called {name!r}")
        tr = Transition(
            name, source, target, guard, direction, reset, MappingProxyType(dict(info or {}))
        )
        self._transitions[source].append(tr)
        return tr

    def add_terminal(self, name: str, guard: ca.SX, direction: int, message: str) -> Terminal:
        """Add a condition (active in every mode) that ends simulations."""
        if direction not in (-1, 1):
            raise ModelError(f"direction of terminal {name!r} must be +1 or -1, got {direction}")
        guard = self._column(guard, 1, f"guard of terminal {name!r}")
        self._check_free(guard, f"guard of terminal {name!r}")
        term = Terminal(name, guard, direction, message)
        self._terminals.append(term)
        return term

    def add_time_scale(self, name: str, expr: ca.SX, minimum: float, reason: str = "") -> TimeScale:
        """Declare a time scale ``expr(p)`` (s) that parameter sets must keep ``>= minimum``."""
        if name in [t.name for t in self._time_scales]:
            raise ModelError(f"time scale {name!r} is already defined")
        expr = self._column(expr, 1, f"time scale {name!r}")
        f = ca.Function("check", [self.p], [expr], {"allow_free": True})
        if f.has_free():
            raise ModelError(f"time scale {name!r} depends on symbols other than the parameters")
        if not minimum > 0:
            raise ModelError(f"time scale {name!r}: minimum must be > 0, got {minimum!r}")
        ts = TimeScale(name, expr, float(minimum), reason)
        self._time_scales.append(ts)
        return ts

    @property
    def time_scales(self) -> tuple[TimeScale, ...]:
        return tuple(self._time_scales)

    def time_scale_values(self, p: Sequence[float]) -> dict[str, float]:
        """Values (s) of the declared time scales at parameter vector ``p``."""
        if not self._time_scales:
            return {}
        f = self.function("time_scales", len(self._time_scales))
        vals = np.asarray(f(np.asarray(p, float))).ravel()
        return {ts.name: float(v) for ts, v in zip(self._time_scales, vals, strict=True)}

    def set_section(
        self,
        transitions: Sequence[tuple[str, str]],
        pre_mode: str,
        chart: Sequence | ca.SX,
        chart_names: Sequence[str],
        lift: Callable[[ca.SX], ca.SX | Sequence],
        symmetry: Symmetry | None = None,
    ) -> Section:
        """Define the Poincaré section used by return maps."""
        self._need_mode(pre_mode)
        transitions = [tuple(t) for t in transitions]
        for m, name in transitions:
            self.transition(m, name)  # raises for an unknown mode or transition
        chart = self._column(chart, len(chart_names), "section chart")
        q = ca.SX.sym("q", len(chart_names))
        lifted = self._column(lift(q), self.nx, "section lift")
        self._check_free(lifted, "section lift", extra=[q])
        if symmetry is not None:
            sm = self._column(symmetry.state_map, self.nx, "symmetry state map")
            for m_from, m_to in symmetry.mode_map.items():
                self._need_mode(m_from)
                self._need_mode(m_to)
            symmetry = Symmetry(sm, MappingProxyType(dict(symmetry.mode_map)))
        self.section = Section(
            frozenset(transitions), pre_mode, chart, tuple(chart_names), lifted, q, symmetry
        )
        return self.section

    # ---------------------------------------------------------------- queries
    def transitions_from(self, mode: str) -> tuple[Transition, ...]:
        """Transitions leaving ``mode``, in definition order."""
        self._need_mode(mode)
        return tuple(self._transitions[mode])

    def transition(self, mode: str, name: str) -> Transition:
        """The transition called ``name`` leaving ``mode``."""
        for tr in self.transitions_from(mode):
            if tr.name == name:
                return tr
        raise ModelError(
            f"mode {mode!r} has no transition {name!r}; it has "
            f"{[t.name for t in self.transitions_from(mode)]}"
        )

    def parameter(self, name: str) -> Parameter:
        for q in self.parameters:
            if q.name == name:
                return q
        raise ParameterError(
            f"unknown parameter {name!r} for model {self.name}; valid names: "
            f"{', '.join(self.parameter_names)}"
        )

    def param_vector(
        self,
        values: Mapping[str, float] | Sequence[float] | np.ndarray | None = None,
        strict: bool = False,
        defaults: bool = False,
    ) -> np.ndarray:
        """Validated numeric parameter vector.

        Parameters
        ----------
        values
            A mapping of names to values, or a vector in :attr:`parameter_names`
            order; ``None``: every parameter's default.
        strict
            Also refuse the :attr:`ignored_parameters` of sibling variants.
        defaults
            Fill names missing from a mapping with their defaults (otherwise a
            missing name is an error, except an ``optional`` parameter's: a typo
            must not silently become a default).

        Raises
        ------
        ParameterError
            An unknown or missing name, a value that is not a finite real number
            inside its range, or a parameter set whose declared time scale
            (:meth:`add_time_scale`) is below its minimum.
        ModelError
            A vector of another length than :attr:`np`.
        """
        if values is None:
            p = np.array([q.default for q in self.parameters], float)
        elif isinstance(values, Mapping):
            names = self.parameter_names
            for k in values:
                if k not in names and (strict or k not in self.ignored_parameters):
                    near = [n for n in names if n.lower() == str(k).lower()]
                    hint = f" (did you mean {near[0]!r}?)" if near else ""
                    raise ParameterError(
                        f"unknown parameter {k!r}{hint} for model {self.name}; valid names: "
                        f"{', '.join(names)}"
                    )
            missing = [q.name for q in self.parameters if q.name not in values and not q.optional]
            given = [q.validate(values[q.name]) for q in self.parameters if q.name in values]
            if missing and not defaults:
                raise ParameterError(
                    f"missing parameter{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                    f"for model {self.name}: give every parameter ({', '.join(names)}), e.g. "
                    "from a preset's resolve(), or pass defaults=True to fill the defaults"
                )
            it = iter(given)
            p = np.array([next(it) if q.name in values else q.default for q in self.parameters])
        else:
            try:
                shape = None if isinstance(values, (str, bytes)) else np.shape(values)
            except ValueError:  # ragged
                shape = None
            if shape != (self.np,):
                # a vector of another length is a shape mistake (another model's vector)
                raise ModelError(
                    f"expected {self.np} parameters ({', '.join(self.parameter_names)}) or a "
                    f"mapping of them for model {self.name}, got {values!r}"
                    + (f" (shape {shape})" if shape is not None else ""))
            p = check_vector(f"model {self.name}", "the parameter vector", values, self.np,
                             self.parameter_names, error=ParameterError)
            p = np.array([q.validate(v) for q, v in zip(self.parameters, p, strict=True)])
        self._check_time_scales(p)
        return p

    def _time_scale_text(self, ts: TimeScale, value: float, p: np.ndarray) -> str:
        used = [q.name for q in self.parameters if ca.depends_on(ts.expr, self.sym(q.name))]
        vals = ", ".join(f"{n} = {p[self.parameter_names.index(n)]:g}" for n in used)
        return f"the {ts.name} time scale is {value:.3g} s ({vals})"

    def fastest_time_scale(self, p: Sequence[float]) -> str:
        """The smallest declared time scale at ``p`` and its parameters, in words ('' if none)."""
        values = self.time_scale_values(p)
        if not values:
            return ""
        k = int(np.argmin(list(values.values())))
        return self._time_scale_text(self._time_scales[k], list(values.values())[k],
                                     np.asarray(p, float))

    def check_terminals(self, x: np.ndarray, p: np.ndarray, what: str = "the state") -> None:
        """Raise :class:`StateError` if ``x`` is already past a terminal condition.

        A terminal guard with direction ``d`` fires when ``d * g`` turns positive,
        so states with ``d * g > 0`` (e.g. EduBot rolled beyond ``|th| = pi/2``,
        the body below the ground) lie beyond the model's valid region: a
        simulation from there would never see the guard cross.
        """
        if not self._terminals:
            return
        g = np.asarray(self.function("terminal_guards")(x, p)).ravel()
        tol = 1e-12 * max(1.0, float(np.max(np.abs(x))))
        for term, v in zip(self._terminals, g, strict=True):
            if term.direction * v > tol:
                raise StateError(
                    f"{what} {np.asarray(x).tolist()} ({', '.join(self.state_names)}) of model "
                    f"{self.name} is past its terminal condition {term.name} "
                    f"({term.message}; its guard is {v:.6g})"
                )

    def section_state(self, q: object, p: np.ndarray, owner: str = "lift",
                      crossing: bool = False) -> np.ndarray:
        """Validated pre-event state on the section from chart coordinates ``q``.

        Parameters
        ----------
        q
            Chart coordinates (:attr:`Section.chart_names`).
        p
            A validated parameter vector.
        owner
            The public entry point, for the messages.
        crossing
            Require a genuine crossing: a section guard on zero with a rate in its
            direction (a touchdown state). Otherwise any state on the section is
            accepted: a simulation from a state leaving it (EduBot: a leg at
            touchdown height moving up) runs to its next genuine crossing, and a
            graze (rate 0, e.g. EduBot ``q = 0``, a body at rest at touchdown
            height that gravity pulls in) crosses at the start.

        Raises
        ------
        StateError
            ``q`` is not ``len(chart_names)`` finite real numbers; the lifted state
            is past a terminal condition (e.g. EduBot rolled over, ``|th| > pi/2``);
            or, with ``crossing``, it does not cross the section (EduBot: the
            landing leg must be compressing, ``hd < 0`` without roll).
        """
        sec = self.require_section()
        qv = check_vector(owner, "section state q", q, len(sec.chart_names), sec.chart_names)
        x = np.asarray(self.function("lift")(qv, p)).ravel()
        if not np.all(np.isfinite(x)):
            raise StateError(f"{owner}: q = {qv.tolist()} lifts to a non-finite state "
                             f"{x.tolist()} of model {self.name}")
        self.check_terminals(x, p, f"{owner}: q = {qv.tolist()} lifts to a state")
        m = sec.pre_mode
        trs = [t for t in self._transitions[m] if (m, t.name) in sec.transitions]
        if not crossing or not trs:
            return x
        g = np.asarray(self.function("guards", m)(x, p)).ravel()
        r = np.asarray(self.function("guard_rates", m)(x, p)).ravel()
        names = [t.name for t in self._transitions[m]]
        scale = max(1.0, float(np.max(np.abs(x))))
        on = [(t, r[names.index(t.name)]) for t in trs
              if abs(g[names.index(t.name)]) <= 1e-9 * scale]
        if any(t.direction * rate > 0 for t, rate in on):
            return x
        rates = "; ".join(f"{t.name} rate {rate:.3g}" for t, rate in on) or (
            "no section guard on zero")
        what = self.info.get("crossing_name", "crossing of the section")
        raise StateError(
            f"{owner}: q = {qv.tolist()} ({', '.join(sec.chart_names)}) of model {self.name} is "
            f"not a {what}: no section guard is on zero with a rate in its direction ({rates})"
            + (f"; {self.info['crossing_hint']}" if "crossing_hint" in self.info else "")
        )

    def _check_time_scales(self, p: np.ndarray) -> None:
        for ts, value in zip(self._time_scales, self.time_scale_values(p).values(), strict=True):
            if not value >= ts.minimum:
                raise ParameterError(
                    f"parameters too stiff for model {self.name}: "
                    f"{self._time_scale_text(ts, value, p)}, below its minimum {ts.minimum:g} s"
                    + (f": {ts.reason}" if ts.reason else "")
                )

    def param_dict(self, p: Sequence[float]) -> dict[str, float]:
        """Parameter vector back to a name -> value mapping."""
        values = np.asarray(p, float)
        return {q.name: float(v) for q, v in zip(self.parameters, values, strict=False)}

    # ---------------------------------------------------------- compilation
    def vector_field(self, mode: str) -> ca.Function:
        """The vector field of ``mode``: ``F(x=..., p=...)['xdot']``.

        Parameters
        ----------
        mode
            Mode name (see :attr:`modes`).

        Returns
        -------
        casadi.Function
            Inputs ``x`` (``nx``), ``p`` (``np``); output ``xdot`` (``nx``).
        """
        return self.function("rhs", mode)

    def reset_map(self, mode: str, transition: str) -> ca.Function:
        """The reset of the transition ``transition`` leaving ``mode``: ``F(x=, p=)['xplus']``.

        A transition defined without a reset (e.g. a liftoff) has the identity.

        Parameters
        ----------
        mode, transition
            Source mode and transition name (see :meth:`transitions_from`).

        Returns
        -------
        casadi.Function
            Inputs ``x`` (pre-event state), ``p``; output ``xplus`` (post-event state).
        """
        return self.function("reset", mode, transition)

    def guard(self, mode: str, transition: str) -> ca.Function:
        """The scalar guard of a transition leaving ``mode``: ``F(x=, p=)['g']``.

        The transition fires where ``g`` crosses zero in its ``direction``.

        Parameters
        ----------
        mode, transition
            Source mode and transition name.

        Returns
        -------
        casadi.Function
            Inputs ``x``, ``p``; output ``g`` (``1 x 1``).
        """
        return self.function("guard", mode, transition)

    def output(self, mode: str, name: str) -> ca.Function:
        """The named output ``name`` (e.g. a leg force or the energy) of ``mode``.

        Parameters
        ----------
        mode
            Mode name.
        name
            Output name (see :attr:`output_names`).

        Returns
        -------
        casadi.Function
            Inputs ``x``, ``p``; output called ``name``.
        """
        return self.function("output", mode, name)

    def outputs(self, mode: str) -> ca.Function:
        """All outputs of ``mode`` stacked in :attr:`output_names` order: ``F(x=, p=)['y']``."""
        return self.function("outputs", mode)

    def domain(self, mode: str) -> ca.Function:
        """Domain expressions of ``mode`` (``>= 0`` where it is valid): ``F(x=, p=)['d']``."""
        return self.function("domain", mode)

    def function(self, key: str, *args) -> ca.Function:
        """Cached CasADi ``Function`` objects of the model, by kind.

        ``function('rhs', mode)`` (:meth:`vector_field`), ``function('outputs', mode)``,
        ``function('output', mode, name)``, ``function('domain', mode)``,
        ``function('guard', mode, name)``, ``function('guards', mode)`` (transitions
        then terminals), ``function('guard_rates', mode)`` (time derivative of the
        guards), ``function('reset', mode, name)`` (:meth:`reset_map`),
        ``function('chart')``, ``function('lift')``, ``function('symmetry')``;
        Jacobians for sensitivities: ``function('event_jacobians', mode, name)``
        (``x, p -> R_x, dg, xplus``: reset Jacobian, guard gradient, reset),
        ``function('chart_jacobian')`` (``x, p -> dq_dx``),
        ``function('lift_jacobian')`` (``q, p -> dx_dq, dx_dp``) and
        ``function('symmetry_jacobian')`` (``x, p -> dxs_dx, xs``);
        ``function('time_scales', n)`` (``p -> tau``: the first ``n`` declared time scales).
        Stored in :attr:`cache` under ``(key, *args)``.
        """
        return self.cache.get((key, *args), lambda: self._build_function(key, *args))

    def _build_function(self, key: str, *args) -> ca.Function:
        tag = re.sub(r"[^0-9A-Za-z]+", "_", "_".join(str(a) for a in args)).strip("_")
        x, p = self.x, self.p
        if key == "rhs":
            rhs = self._need_mode(args[0]).rhs
            return ca.Function(f"rhs_{tag}", [x, p], [rhs], ["x", "p"], ["xdot"])
        if key == "outputs":
            m = self._need_mode(args[0])
            outs = ca.vertcat(*m.outputs.values()) if m.outputs else ca.SX(0, 1)
            return ca.Function(f"out_{tag}", [x, p], [outs], ["x", "p"], ["y"])
        if key == "output":
            m = self._need_mode(args[0])
            if args[1] not in m.outputs:
                raise ModelError(f"mode {m.name!r} has no output {args[1]!r}; its outputs are "
                                 f"{list(m.outputs)}")
            return ca.Function(f"out_{tag}", [x, p], [m.outputs[args[1]]], ["x", "p"],
                               [str(args[1])])
        if key == "domain":
            m = self._need_mode(args[0])
            return ca.Function(f"domain_{tag}", [x, p], [m.domain], ["x", "p"], ["d"])
        if key == "guard":
            tr = self.transition(args[0], args[1])
            return ca.Function(f"guard_{tag}", [x, p], [tr.guard], ["x", "p"], ["g"])
        if key in ("guards", "guard_rates"):
            m = self._need_mode(args[0])
            g = ca.vertcat(
                *[t.guard for t in self._transitions[m.name]], *[t.guard for t in self._terminals]
            )
            if g.shape[0] == 0:
                g = ca.SX(0, 1)
            if key == "guard_rates":
                g = ca.jtimes(g, x, m.rhs)
            return ca.Function(f"{key}_{tag}", [x, p], [g], ["x", "p"], ["g"])
        if key == "reset":
            tr = self.transition(args[0], args[1])
            r = x if tr.reset is None else tr.reset
            return ca.Function(f"reset_{tag}", [x, p], [r], ["x", "p"], ["xplus"])
        if key == "event_jacobians":
            tr = self.transition(args[0], args[1])
            r = x if tr.reset is None else tr.reset
            return ca.Function(f"event_jac_{tag}", [x, p],
                               [ca.jacobian(r, x), ca.gradient(tr.guard, x), r], ["x", "p"],
                               ["R_x", "dg", "xplus"])
        if key in ("chart", "lift", "symmetry", "chart_jacobian", "lift_jacobian",
                   "symmetry_jacobian"):
            sec = self.require_section()
            if key == "chart_jacobian":
                return ca.Function(key, [x, p], [ca.jacobian(sec.chart, x)], ["x", "p"],
                                   ["dq_dx"])
            if key == "lift_jacobian":
                return ca.Function(key, [sec.q, p], [ca.jacobian(sec.lift, sec.q),
                                                     ca.jacobian(sec.lift, p)],
                                   ["q", "p"], ["dx_dq", "dx_dp"])
            if key == "chart":
                return ca.Function("chart", [x, p], [sec.chart], ["x", "p"], ["q"])
            if key == "lift":
                return ca.Function("lift", [sec.q, p], [sec.lift], ["q", "p"], ["x"])
            if sec.symmetry is None:
                raise ModelError(f"model {self.name} has no section symmetry")
            sm = sec.symmetry.state_map
            if key == "symmetry_jacobian":
                return ca.Function(key, [x, p], [ca.jacobian(sm, x), sm], ["x", "p"],
                                   ["dxs_dx", "xs"])
            return ca.Function("symmetry", [x, p], [sm], ["x", "p"], ["xs"])
        if key == "terminal_guards":
            g = ca.vertcat(*[t.guard for t in self._terminals])
            return ca.Function("terminal_guards", [x, p], [g], ["x", "p"], ["g"])
        if key == "time_scales":
            ex = ca.vertcat(*[ts.expr for ts in self._time_scales[: args[0]]])
            return ca.Function("time_scales", [p], [ex], ["p"], ["tau"])
        raise ModelError(f"unknown function kind {key!r}")

    def require_section(self) -> Section:
        if self.section is None:
            raise ModelError(f"model {self.name} defines no Poincaré section")
        return self.section

    def __repr__(self) -> str:
        ntr = sum(len(v) for v in self._transitions.values())
        return (
            f"HybridSystem({self.name!r}, states={self.state_names}, "
            f"{len(self._modes)} modes, {ntr} transitions)"
        )
