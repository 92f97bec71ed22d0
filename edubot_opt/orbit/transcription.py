"""Multiple-shooting transcription of a periodic orbit over a fixed event sequence.

A gait is a word of event names ``e_0 e_1 ... e_m``: ``e_0`` is the section
event at the start state ``z0`` (pre-event, on its guard, in the section's
``pre_mode``), ``e_1 .. e_m`` are the scheduled events, and ``e_m`` is again a
section event. Between consecutive events lies a segment in one mode with a
free duration ``T_j >= 0``, split into ``K`` shooting intervals; each interval
is integrated by a fixed-step explicit Runge-Kutta method (the 12-stage,
order-8 tableau of DOP853, taken from SciPy) written out in CasADi symbolics,
so IPOPT gets exact first and second derivatives of the discretised flow.

Constraints: continuity between shooting nodes, the scheduled guard ``= 0`` at
each segment end, resets between segments, and the closing condition
``S x_end = z0`` (mirror symmetry of a half-stride) or ``x_end = z0``. The
section guard at ``z0`` is implied by the closing condition and the last guard,
so it is not imposed twice.

Events joined by ``+`` in a word (``TD1+TD2``) coincide: the segment between
them is fixed at duration 0 and the second event's guard must vanish at the
same state. A coincidence is one condition more than unknowns, so such a
problem is overdetermined unless a symmetry makes it consistent; it is solved
by :func:`edubot_opt.orbit.coincident.solve_coincident` (Gauss-Newton), not by
IPOPT.

Conservative systems get the standard unfolding: the vector field becomes
``f + lam grad E`` with a free ``lam`` and the constraint ``E(z0) = E_target``;
``lam = 0`` at any periodic solution, and the problem stays square and regular.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import casadi as ca
import numpy as np

from edubot_opt.core.cache import FunctionCache
from edubot_opt.core.errors import ModelError
from edubot_opt.core.options import check_choice, check_range
from edubot_opt.model.hybrid import HybridSystem, Transition
from edubot_opt.sim.tableau import rk_step

__all__ = [
    "TranscriptionOptions", "Schedule", "ShootingBVP", "GuessTrajectory", "SegmentSamples",
    "rk_step_function", "rk_flow", "flow_function", "accumulated_flow", "end_flow",
    "choose_nodes",
]


@dataclass(frozen=True)
class TranscriptionOptions:
    """Discretisation of a shooting BVP.

    Attributes
    ----------
    nodes_per_segment
        Shooting intervals per segment (more nodes: better conditioning on unstable orbits).
    steps_per_node
        Fixed RK steps per shooting interval (order 8: the error falls as ``steps**-8``).
    closing
        ``'symmetry'`` (``S x_end = z0``; needs a section symmetry) or ``'periodic'``.
    segment_tol
        Step control: when a problem is built from a guess, each segment gets
        the fewest shooting intervals (at least ``nodes_per_segment``) whose
        step-doubling error estimate on the guess is below this (0 disables).
    max_nodes
        Upper bound of the shooting intervals per segment chosen by step control.
    """

    nodes_per_segment: int = 1
    steps_per_node: int = 12
    closing: str = "symmetry"
    segment_tol: float = 1e-12
    max_nodes: int = 64

    def __post_init__(self) -> None:
        o = "TranscriptionOptions"
        check_range(o, "nodes_per_segment", self.nodes_per_segment, 1, 1000, integer=True)
        check_range(o, "steps_per_node", self.steps_per_node, 1, 100_000, integer=True)
        check_choice(o, "closing", self.closing, ("symmetry", "periodic"))
        check_range(o, "segment_tol", self.segment_tol, 0.0, 1.0)
        check_range(o, "max_nodes", self.max_nodes, self.nodes_per_segment, 10_000, integer=True)


def rk_step_function(rhs: ca.Function, nx: int, npar: int) -> ca.Function:
    """``step(x, p, h)``: one DOP853 (order 8) step of length ``h`` of ``rhs(x, p)``."""
    x, p, h = ca.SX.sym("x", nx), ca.SX.sym("p", npar), ca.SX.sym("h")
    return ca.Function("rk_step", [x, p, h], [rk_step(rhs, x, p, h, "dop853")],
                       ["x", "p", "h"], ["xf"])


def rk_flow(rhs: ca.Function, nx: int, npar: int, steps: int, keep: bool = False,
            step: ca.Function | None = None) -> ca.Function:
    """``F(x0, T, p) -> x(T)`` by ``steps`` fixed DOP853 (order 8) steps of ``rhs(x, p)``.

    With ``keep=True`` the output is the ``nx x (steps + 1)`` matrix of all step states.
    ``step``: :func:`rk_step_function` of ``rhs`` if already built.

    The step is written out once in Python (its SX operations, called one by one from
    Python, are the slow part) and CasADi replays it symbolically ``steps`` times: the
    same graph as writing out every step (a test compares the serialisations), built
    10-20 times faster.
    """
    step = step if step is not None else rk_step_function(rhs, nx, npar)
    x0 = ca.SX.sym("x0", nx)
    T = ca.SX.sym("T")
    p = ca.SX.sym("p", npar)
    h = T / steps
    x = x0
    kept = [x0]
    for _ in range(steps):
        x = step(x, p, h)
        kept.append(x)
    out = ca.horzcat(*kept) if keep else x
    return ca.Function("rk_flow", [x0, T, p], [out], ["x0", "T", "p"], ["xf"])


def flow_function(
    system: HybridSystem, mode: str, steps: int, energy: str | None = None, keep: bool = False
):
    """``F(x0, T, [p; lam]) -> x(T)`` of ``mode`` (``lam`` unfolds ``energy``).

    Kept in ``system.cache`` under ``('rk_flow', mode, steps, energy, keep)``; the
    mode's vector field and its one-step function, shared by the flows of every
    ``steps`` and ``keep``, under ``('rk_step', mode, energy)``.
    """
    nx, npar = system.nx, system.np + 1

    def build() -> ca.Function:
        rhs, step = _rhs_and_step(system, mode, energy)
        return rk_flow(rhs, nx, npar, steps, keep, step)

    return system.cache.get(("rk_flow", mode, steps, energy, keep), build)


def _rhs_and_step(system: HybridSystem, mode: str, energy: str | None):
    """``(rhs, step)`` of ``mode``: vector field (unfolded by ``energy``) and its RK step."""

    def build() -> tuple[ca.Function, ca.Function]:
        x, p = system.x, system.p
        lam = ca.SX.sym("lam")
        f = system.modes[mode].rhs
        if energy is not None:
            f = f + lam * ca.gradient(system.modes[mode].outputs[energy], x)
        rhs = ca.Function("rhs", [x, ca.vertcat(p, lam)], [f])
        return rhs, rk_step_function(rhs, system.nx, system.np + 1)

    return system.cache.get(("rk_step", mode, energy), build)


def accumulated_flow(system: HybridSystem, mode: str, steps: int,
                     energy: str | None = None) -> ca.Function:
    """``F(x0, T, [p; lam])``: the ``nx x (steps + 1)`` states of ``steps`` RK steps of ``mode``.

    The values of ``flow_function(..., keep=True)``, bit for bit (the same step
    function evaluated step after step, by ``mapaccum``), without its unrolled graph:
    built in about a millisecond instead of ~15 ms per mode. For evaluation (the
    orbit samples); an NLP that is differentiated and expanded uses
    :func:`flow_function`. Kept in ``system.cache`` under
    ``('rk_accumulated', mode, steps, energy)``.
    """

    return system.cache.get(("rk_accumulated", mode, steps, energy),
                            lambda: _mapaccum_flow(system, mode, steps, energy, every=True))


def _mapaccum_flow(system: HybridSystem, mode: str, steps: int, energy: str | None,
                   every: bool) -> ca.Function:
    """``steps`` RK steps of ``mode`` by ``mapaccum``: every state (``x0`` first) or the last."""
    _, step = _rhs_and_step(system, mode, energy)
    x0, T = ca.MX.sym("x0", system.nx), ca.MX.sym("T")
    p = ca.MX.sym("p", system.np + 1)
    X = step.mapaccum("rk_steps", steps)(x0, p, T / steps)
    return ca.Function("rk_flow", [x0, T, p], [ca.horzcat(x0, X) if every else X[:, -1]],
                       ["x0", "T", "p"], ["xf"])


def end_flow(system: HybridSystem, mode: str, steps: int,
             energy: str | None = None) -> ca.Function:
    """``F(x0, T, [p; lam]) -> x(T)`` of ``mode`` as a ``mapaccum`` of ``steps`` RK steps.

    The values of :func:`flow_function` (the same step, evaluated step after
    step), as an ``MX`` graph of one step function: compact generated code for
    compiled kernels. Kept in ``system.cache`` under
    ``('rk_end_mapaccum', mode, steps, energy)``.
    """

    return system.cache.get(("rk_end_mapaccum", mode, steps, energy),
                            lambda: _mapaccum_flow(system, mode, steps, energy, every=False))


@dataclass(frozen=True)
class GuessTrajectory:
    """A rough orbit following a schedule: start, durations and states inside segments.

    ``state(j, t)`` is the state at time ``t`` (``0 <= t <= T[j]``) of segment ``j``.
    """

    z0: np.ndarray
    T: np.ndarray
    state: Callable[[int, float], np.ndarray]


def choose_nodes(
    system: HybridSystem,
    modes: Sequence[str],
    guess: GuessTrajectory,
    params: Sequence[float],
    options: TranscriptionOptions,
    energy: str | None = None,
) -> tuple[int, ...]:
    """Shooting intervals per segment by step doubling on the guess.

    The order-8 flow with ``K`` and ``2K`` intervals differs by about the error
    of the ``K``-interval flow; the smallest ``K`` whose difference is below
    ``options.segment_tol`` (relative to the state size) is taken.
    """
    K0 = options.nodes_per_segment
    if options.segment_tol <= 0:
        return tuple(K0 for _ in modes)
    pl = np.append(np.asarray(params, float), 0.0)
    out = []
    for j, m in enumerate(modes):
        F = flow_function(system, m, options.steps_per_node, energy)
        x0, Tj = guess.state(j, 0.0), float(guess.T[j])

        def run(K, F=F, x0=x0, Tj=Tj):
            x = x0
            for _ in range(K):
                x = F(x, Tj / K, pl)
            return np.asarray(x).ravel()

        K, xK = K0, run(K0)
        while K < options.max_nodes:
            x2 = run(2 * K)
            if np.max(np.abs(xK - x2)) <= options.segment_tol * max(1.0, np.max(np.abs(x2))):
                break
            K, xK = 2 * K, x2
        out.append(min(K, options.max_nodes))
    return tuple(out)


@dataclass(frozen=True)
class Schedule:
    """An event sequence resolved into segment modes and transitions.

    Attributes
    ----------
    events
        The word ``e_0 .. e_m``.
    transitions
        ``transitions[j]`` is event ``e_j`` (from the mode before it).
    modes
        ``modes[j]`` is the mode of segment ``j`` (after ``e_j``), ``j < m``.
    final_mode
        Mode after the closing map (must equal the section's pre-mode).
    """

    events: tuple[str, ...]
    transitions: tuple[Transition, ...]
    modes: tuple[str, ...]
    #: segments of fixed zero duration: events written ``a+b`` in the word
    #: coincide (fire at the same state, in that order)
    zero_segments: tuple[int, ...] = ()

    @property
    def n_segments(self) -> int:
        return len(self.modes)

    @property
    def groups(self) -> tuple[tuple[int, ...], ...]:
        """Event indices grouped into coincident events (runs joined by zero segments)."""
        out, cur = [], [0]
        for k in range(1, len(self.events)):
            if k - 1 in self.zero_segments:
                cur.append(k)
            else:
                out.append(tuple(cur))
                cur = [k]
        out.append(tuple(cur))
        return tuple(out)

    @classmethod
    def from_sequence(
        cls, system: HybridSystem, sequence: Sequence[str] | str, closing: str = "symmetry"
    ) -> Schedule:
        """Resolve ``sequence`` (names, or a space-separated word) against ``system``.

        Events joined by ``+`` (``"TD1+TD2 MC1+MC2 LO1+LO2 TD2"``) coincide: the
        segment between them has duration 0 (:attr:`zero_segments`).
        """
        tokens = sequence.split() if isinstance(sequence, str) else list(sequence)
        events, zero = [], []
        for tok in tokens:
            names = str(tok).split("+")
            if any(not n for n in names):
                raise ModelError(f"empty event name in {tok!r} of sequence {tokens}")
            for i, n in enumerate(names):
                if i:
                    zero.append(len(events) - 1)
                events.append(n)
        events = tuple(events)
        sec = system.require_section()
        if len(events) < 2:
            raise ModelError(f"an event sequence needs at least two events, got {events}")
        mode = sec.pre_mode
        trs, modes = [], []
        for k, name in enumerate(events):
            try:
                tr = system.transition(mode, name)
            except ModelError as exc:
                raise ModelError(
                    f"event {k} ({name}) of sequence {' '.join(events)} is impossible: {exc}"
                ) from None
            trs.append(tr)
            if k < len(events) - 1:
                modes.append(tr.target)
            mode = tr.target
        first, last = trs[0], trs[-1]
        if (first.source, first.name) not in sec.transitions:
            raise ModelError(f"sequence must start with a section event, {first.name} is not one")
        if (last.source, last.name) not in sec.transitions:
            raise ModelError(f"sequence must end with a section event, {last.name} is not one")
        end_pre = last.source
        if closing == "symmetry":
            if sec.symmetry is None:
                raise ModelError(f"model {system.name} has no section symmetry")
            end_pre = sec.symmetry.mode_map[end_pre]
        if end_pre != sec.pre_mode:
            raise ModelError(
                f"sequence {' '.join(events)} does not close: it ends in mode {end_pre} "
                f"(after the closing map), the section starts in {sec.pre_mode}"
            )
        if not closes(system, first, last, closing):
            raise ModelError(
                f"sequence {' '.join(events)} does not close: its last event {last.name} is not "
                f"the image of its first event {first.name} under the closing map"
            )
        if zero and zero[-1] >= len(modes):
            raise ModelError(f"sequence {' '.join(tokens)}: the closing event cannot be joined "
                             "to a following one")
        return cls(events, tuple(trs), tuple(modes), tuple(zero))

    @property
    def word(self) -> str:
        """The word, coincident events joined by ``+``."""
        return " ".join("+".join(self.events[k] for k in g) for g in self.groups)


def closes(system: HybridSystem, first: Transition, last: Transition, closing: str) -> bool:
    """Whether ``last`` is the image of ``first`` under the closing map.

    A periodic orbit ends with its first event; a mirrored one with the event
    whose guard, composed with the symmetry, is the first event's guard (checked
    at random states and the default parameters).
    """
    if closing == "periodic":
        return (first.source, first.name) == (last.source, last.name)
    sec = system.require_section()
    if sec.symmetry is None or sec.symmetry.mode_map.get(last.source) != first.source:
        return False
    rng = np.random.default_rng(0)
    p = system.param_vector()
    sym = system.function("symmetry")
    g_first = system.guard(first.source, first.name)
    g_last = system.guard(last.source, last.name)
    for x in rng.normal(size=(4, system.nx)):
        if abs(float(g_last(x, p)) - float(g_first(sym(x, p), p))) > 1e-9 * (
                1 + abs(float(g_last(x, p)))):
            return False
    return True


def closing_word(system: HybridSystem, word: Sequence[str], closing: str):
    """``word`` with its last event replaced by the one that closes it (or ``None``).

    A simulated half-stride may end on the other leg than a periodic orbit
    would; the closing event is the image of the first under the closing map,
    taken from the transitions of the mode the word ends in.
    """
    sec = system.require_section()
    try:
        first = system.transition(sec.pre_mode, word[0])
        mode = sec.pre_mode
        for name in word[:-1]:
            mode = system.transition(mode, name).target
    except ModelError:
        return None
    for tr in system.transitions_from(mode):
        if closes(system, first, tr, closing):
            return tuple(word[:-1]) + (tr.name,)
    return None


@dataclass(frozen=True)
class SegmentSamples:
    """One segment of an orbit sampled on a fine RK grid (see :meth:`ShootingBVP.sample`).

    Attributes
    ----------
    segment, mode
        Segment index and its mode.
    X
        States, ``nx x n`` (columns are the samples, the segment's end last).
    G
        ``direction * guard`` of every transition of the mode, then every
        terminal condition (rows), at the samples.
    D
        The mode's domain expressions at the samples (``>= 0`` where admissible).
    Y
        The model's outputs (:attr:`HybridSystem.output_names` order) at the samples.
    """

    segment: int
    mode: str
    X: np.ndarray
    G: np.ndarray
    D: np.ndarray
    Y: np.ndarray


class _Layout:
    """Named slices of the decision vector (one structure; never slice by hand).

    Order: ``z0``, durations ``T``, shooting nodes segment by segment, ``lam``.
    """

    def __init__(self, nx: int, nodes: Sequence[int], unfold: bool) -> None:
        self.nx, self.nodes, self.unfold = nx, tuple(int(k) for k in nodes), unfold
        self.n_seg = len(self.nodes)
        self.i_z0 = slice(0, nx)
        self.i_T = slice(nx, nx + self.n_seg)
        off = nx + self.n_seg
        self._seg_off = np.concatenate([[0], np.cumsum(self.nodes)]) * nx + off
        self.i_X = slice(off, int(self._seg_off[-1]))
        self.i_lam = self.i_X.stop
        self.size = self.i_lam + (1 if unfold else 0)

    def z0(self, w):
        return w[self.i_z0]

    def T(self, w):
        return w[self.i_T]

    def X(self, w, j: int, k: int):
        start = int(self._seg_off[j]) + k * self.nx
        return w[start : start + self.nx]

    def lam(self, w):
        return w[self.i_lam] if self.unfold else 0

    def pack(self, z0, T, X: Sequence[np.ndarray], lam: float = 0.0) -> np.ndarray:
        """``X[j]`` has shape ``(nodes[j], nx)``."""
        parts = [np.ravel(z0), np.ravel(T), *[np.ravel(x) for x in X]]
        if self.unfold:
            parts.append([lam])
        w = np.concatenate([np.asarray(q, float) for q in parts])
        if w.shape != (self.size,):
            raise ModelError(f"packed guess has {w.size} entries, the problem {self.size}")
        return w


class ShootingBVP:
    """Multiple-shooting boundary-value problem of a periodic orbit.

    Parameters
    ----------
    system
        Hybrid system with a section.
    sequence
        Event word (see module docstring), e.g. ``"TD1 TD2 MC2 MC1 LO1 LO2 TD2"``.
    options
        :class:`TranscriptionOptions`.
    energy
        Name of an output that the flow conserves; poses the orbit at a given
        energy with an unfolding parameter (conservative models).

    Attributes
    ----------
    unknowns, params
        The CasADi ``MX`` symbols of the decision vector ``w`` (see :attr:`layout`)
        and of the NLP parameters ``P``; :attr:`g`, :attr:`residual` and
        :attr:`ends` are expressions and functions of them.
    flows
        ``{mode: F(x0, T, [p; lam]) -> x(T)}``, the shooting flow of each mode.
    cache
        Functions derived from this BVP, keyed ``('samples', oversample)``,
        ``('open_sensitivities',)``, ``('floquet', 'flow_jacobians')`` and
        ``('floquet', 'energy_gradient')`` (:mod:`edubot_opt.orbit.floquet`),
        ``('return_jacobian',)`` and ``('design_nlp', structure...)``
        (:mod:`edubot_opt.study.design`).

    Notes
    -----
    NLP parameters are ``P = [p; E_target]`` (``E_target`` only with ``energy``),
    so one built problem serves every parameter value.
    """

    def __init__(
        self,
        system: HybridSystem,
        sequence: Sequence[str] | str,
        options: TranscriptionOptions | None = None,
        energy: str | None = None,
        nodes: Sequence[int] | None = None,
    ) -> None:
        self.system = system
        self.options = opt = options or TranscriptionOptions()
        self.schedule = sch = Schedule.from_sequence(system, sequence, opt.closing)
        self.energy = energy
        if energy is not None and energy not in system.output_names:
            raise ModelError(f"energy output {energy!r} is not an output {system.output_names}")
        nx = system.nx
        if nodes is None:
            nodes = [opt.nodes_per_segment] * sch.n_segments
        if isinstance(nodes, (str, bytes)) or len(nodes) != sch.n_segments or not all(
                isinstance(k, (int, np.integer)) and not isinstance(k, bool) and k >= 1
                for k in nodes):
            raise ModelError(f"nodes must give an integer >= 1 of intervals for each of the "
                             f"{sch.n_segments} segments, got {tuple(nodes)}")
        self.layout = L = _Layout(nx, nodes, energy is not None)
        self.n_params = system.np + (1 if energy else 0)

        self.cache = FunctionCache(f"ShootingBVP {sch.word}")
        self._flows = {m: flow_function(system, m, opt.steps_per_node, energy)
                       for m in sorted(set(sch.modes))}

        w = ca.MX.sym("w", L.size)
        P = ca.MX.sym("P", self.n_params)
        self._w, self._P = w, P
        self.g, labels, ends = self._residual(self._flows)
        self.g_labels = tuple(labels)
        if self.g.shape[0] != L.size:
            raise ModelError(
                f"internal: {self.g.shape[0]} equations for {L.size} unknowns"
            )  # pragma: no cover
        self.residual = ca.Function("residual", [w, P], [self.g], ["w", "P"], ["g"])
        self.ends = ca.Function("ends", [w, P], [ca.horzcat(*ends)], ["w", "P"], ["xe"])

    def _residual(self, flows: Mapping[str, ca.Function]):
        """``(g, labels, ends)`` of the BVP with the shooting flow ``flows[mode]``."""
        system, sch, L, opt = self.system, self.schedule, self.layout, self.options
        w, P = self._w, self._P
        nx = system.nx
        pm = P[: system.np]
        pl = ca.vertcat(pm, L.lam(w))
        sec = system.require_section()
        sym_f = system.function("symmetry") if opt.closing == "symmetry" else None

        g, labels = [], []
        z0 = L.z0(w)
        T = L.T(w)
        reset0 = system.reset_map(sch.transitions[0].source, sch.transitions[0].name)
        xplus = reset0(z0, pm)
        ends = []
        for j, m in enumerate(sch.modes):
            g.append(L.X(w, j, 0) - xplus)
            labels += [f"segment {j} ({m}): start after {sch.events[j]}"] * nx
            K = L.nodes[j]
            for k in range(K):
                xe = flows[m](L.X(w, j, k), T[j] / K, pl)
                if k < K - 1:
                    g.append(L.X(w, j, k + 1) - xe)
                    labels += [f"segment {j} ({m}): continuity at node {k + 1}"] * nx
            ends.append(xe)
            tr = sch.transitions[j + 1]
            g.append(system.guard(tr.source, tr.name)(xe, pm))
            labels.append(f"segment {j} ({m}): guard of {tr.name} at its end")
            if j + 1 < sch.n_segments:
                xplus = system.reset_map(tr.source, tr.name)(xe, pm)
        close = sym_f(ends[-1], pm) if sym_f is not None else ends[-1]
        g.append(close - z0)
        labels += [f"closing condition ({opt.closing}) on {n}" for n in system.state_names]
        if self.energy is not None:
            g.append(system.output(sec.pre_mode, self.energy)(z0, pm) - P[system.np])
            labels.append("energy at the start")
        return ca.vertcat(*g), labels, ends

    @property
    def compact_g(self) -> ca.MX:
        """:attr:`g` with each flow a ``mapaccum`` of one RK step instead of its unrolled graph.

        The same residual in the same symbols (expanded to SX it is the same graph
        as :attr:`g`, evaluated bit for bit alike), but its derivatives stay
        ``mapaccum`` calls of the step's derivatives: generated C code a few
        hundred times smaller than that of :attr:`g`, for compiled NLP kernels
        (:mod:`edubot_opt.core.kernels`). Cached.
        """
        def build() -> ca.MX:
            flows = {m: end_flow(self.system, m, self.options.steps_per_node, self.energy)
                     for m in self._flows}
            return self._residual(flows)[0]

        return self.cache.get(("compact_g",), build)

    # ------------------------------------------------------- public symbols
    @property
    def unknowns(self) -> ca.MX:
        """Symbol of the decision vector ``w`` (``layout.size`` entries)."""
        return self._w

    @property
    def params(self) -> ca.MX:
        """Symbol of the NLP parameters ``P = [p; E_target]``."""
        return self._P

    @property
    def flows(self) -> Mapping[str, ca.Function]:
        """Shooting flow ``F(x0, T, [p; lam]) -> x(T)`` of each mode of the schedule."""
        return MappingProxyType(self._flows)

    @property
    def n_open(self) -> int:
        """Rows of :attr:`g` before the closing condition (the open shooting problem)."""
        return sum(self.layout.nodes) * self.layout.nx + self.layout.n_seg

    def open_sensitivities(self) -> ca.Function:
        """``(w, P) -> (G_w, G_P, q_w, q_P)``: Jacobians of the open shooting problem.

        ``G`` are the rows of :attr:`g` before the closing condition (every
        continuity, reset and guard row: they determine durations and nodes from
        ``z0`` and ``P``), ``q`` the chart coordinates of the closing map of the
        end state (``chart(S x_end)``, or ``chart(x_end)`` for periodic closing):
        the return map, differentiated by the implicit-function theorem in
        :func:`edubot_opt.orbit.floquet.return_map_sensitivities`. Cached.
        """
        return self.cache.get(("open_sensitivities",), self._build_open_sensitivities)

    def _build_open_sensitivities(self) -> ca.Function:
        sys_, w, P = self.system, self._w, self._P
        pm = P[: sys_.np]
        g_open = self.g[: self.n_open]
        x_end = self.ends(w, P)[:, -1]
        if self.options.closing == "symmetry":
            x_end = sys_.function("symmetry")(x_end, pm)
        q_next = sys_.function("chart")(x_end, pm)
        return ca.Function("open_sensitivities", [w, P],
                           [ca.jacobian(g_open, w), ca.jacobian(g_open, P),
                            ca.jacobian(q_next, w), ca.jacobian(q_next, P)],
                           ["w", "P"], ["G_w", "G_P", "q_w", "q_P"])

    def samples(self, oversample: int = 4) -> ca.Function:
        """``(w, P) -> X_0, G_0, D_0, Y_0, X_1, ...``: the orbit on a fine grid (named outputs).

        Per segment ``j``: states ``X_j`` (``nx x n``) from a flow with ``oversample``
        times the BVP's steps (so ``X_j[:, -1]`` differs from the BVP's end
        state by about the BVP's discretisation error), ``direction * guard``
        of every transition and terminal of the mode (``G_j``), the mode's
        domain expressions (``D_j``) and outputs (``Y_j``) at the same samples.
        One CasADi call checks a whole orbit; :meth:`sample` returns the values
        by segment and name.
        """
        return self.cache.get(("samples", oversample), lambda: self._build_samples(oversample))

    def sample(self, w, P, oversample: int = 4) -> tuple[SegmentSamples, ...]:
        """The orbit ``w`` at NLP parameters ``P`` on a fine grid, segment by segment.

        Parameters
        ----------
        w, P
            Decision vector and NLP parameters (:meth:`nlp_params`).
        oversample
            RK steps of the samples per BVP step.

        Returns
        -------
        tuple of SegmentSamples
            One per segment, with ``X``, ``G``, ``D`` and ``Y`` as arrays.
        """
        out = self.samples(oversample)(w=w, P=P)
        return tuple(
            SegmentSamples(j, m, *(np.asarray(out[f"{q}_{j}"]) for q in ("X", "G", "D", "Y")))
            for j, m in enumerate(self.schedule.modes))

    def _build_samples(self, oversample: int) -> ca.Function:
        system, sch, L = self.system, self.schedule, self.layout
        w, P = self._w, self._P
        pm = P[: system.np]
        pl = ca.vertcat(pm, L.lam(w))
        outs, names = [], []
        for j, m in enumerate(sch.modes):
            F = accumulated_flow(system, m, self.options.steps_per_node * oversample,
                                 self.energy)
            K = L.nodes[j]
            cols = [F(L.X(w, j, k), L.T(w)[j] / K, pl)[:, (0 if k == 0 else 1):]
                    for k in range(K)]
            X = ca.horzcat(*cols)
            n = X.shape[1]
            mode = system.modes[m]
            trs = system.transitions_from(m)
            gd = [t.direction * t.guard for t in trs] + [t.direction * t.guard
                                                          for t in system.terminals]
            gfun = ca.Function("gd", [system.x, system.p],
                               [ca.vertcat(*gd) if gd else ca.SX(0, 1),
                                mode.domain,
                                ca.vertcat(*mode.outputs.values()) if mode.outputs
                                else ca.SX(0, 1)])
            G, D, Y = gfun.map(n)(X, ca.repmat(pm, 1, n))
            outs += [X, G, D, Y]
            names += [f"X_{j}", f"G_{j}", f"D_{j}", f"Y_{j}"]
        return ca.Function("samples", [w, P], outs, ["w", "P"], names)

    # ------------------------------------------------------------ helpers
    @property
    def n_segments(self) -> int:
        return self.schedule.n_segments

    def nlp_params(self, p: Sequence[float], energy: float | None = None) -> np.ndarray:
        """``P`` vector from model parameters (and the energy target)."""
        p = np.asarray(p, float)
        if self.energy is None:
            return p
        if energy is None:
            raise ModelError(f"this BVP is posed at fixed {self.energy}: give the energy")
        return np.append(p, float(energy))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds: durations ``>= 0`` (``= 0`` for zero segments), the rest free."""
        lb = np.full(self.layout.size, -np.inf)
        ub = np.full(self.layout.size, np.inf)
        lb[self.layout.i_T] = 0.0
        for j in self.schedule.zero_segments:
            ub[self.layout.i_T.start + j] = 0.0
        return lb, ub

    def unpack(self, w: Sequence[float]) -> dict:
        """Decision vector -> ``{'z0', 'T', 'X' (list of (nodes[j], nx)), 'lam'}``."""
        w = np.asarray(w, float).ravel()
        L = self.layout
        X = [np.array([L.X(w, j, k) for k in range(L.nodes[j])]) for j in range(L.n_seg)]
        return {"z0": w[L.i_z0].copy(), "T": w[L.i_T].copy(), "X": X,
                "lam": float(w[L.i_lam]) if L.unfold else 0.0}

    def pack_guess(self, guess: GuessTrajectory) -> np.ndarray:
        """Decision vector from a :class:`GuessTrajectory` (nodes equally spaced in time)."""
        L = self.layout
        X = [np.array([guess.state(j, guess.T[j] * k / L.nodes[j]) for k in range(L.nodes[j])])
             for j in range(L.n_seg)]
        return L.pack(guess.z0, guess.T, X)

    def guess_from_simulation(self, sim, p: Sequence[float] | None = None) -> np.ndarray:
        """Decision vector from a simulated half-stride that follows this schedule."""
        return self.pack_guess(guess_from_simulation(self.schedule, sim))


def guess_from_simulation(schedule: Schedule, sim) -> GuessTrajectory:
    """:class:`GuessTrajectory` from a simulation that follows ``schedule``.

    ``sim`` must start with the section event and contain the scheduled events
    in order (e.g. ``ReturnMap.evaluate(q).simulation``).
    """
    names = [e.name for e in sim.events]
    word = list(schedule.events)
    if names[: len(word)] != word:
        raise ModelError(
            f"the simulation's events {' '.join(names)} do not follow {' '.join(word)}"
        )
    ev = sim.events[: len(word)]
    T = np.array([ev[j + 1].time - ev[j].time for j in range(schedule.n_segments)])
    segs = []
    for j in range(schedule.n_segments):
        t0, t1 = ev[j].time, ev[j + 1].time
        inside = (sim.t > t0) & (sim.t < t1)  # the event instants appear twice
        segs.append((np.concatenate([[0.0], sim.t[inside] - t0, [t1 - t0]]),
                     np.vstack([ev[j].state_after, sim.x[inside], ev[j + 1].state_before])))

    def state(j: int, t: float) -> np.ndarray:
        ts, xs = segs[j]
        return np.array([np.interp(t, ts, xs[:, i]) for i in range(xs.shape[1])])

    return GuessTrajectory(ev[0].state_before.copy(), T, state)
