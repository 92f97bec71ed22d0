"""Stride-to-stride control of a periodic gait: linearised return map and feedback.

A gait's (mirrored) return map ``q_{k+1} = P(q_k, u_k)`` on the section's chart
takes, besides the section state ``q_k``, an *input* ``u_k``: model parameters
that a controller sets once per return (for EduBot, factors ``u1, u2`` on the
spring constants, see :mod:`edubot_opt_problems.edubot_control`). Around a
gait ``(q*, u*)``

    q_{k+1} - q* = A (q_k - q*) + B (u_k - u*),

with ``A`` the return-map Jacobian (whose eigenvalues are the gait's Floquet
multipliers) and ``B = dP/du``. Both come from the same sensitivities: the
open shooting BVP (:func:`edubot_opt.orbit.floquet.ift_jacobian`: every row except
the closing condition) determines the nodes and durations as a function of
the start ``z0 = lift(q, p)`` and of the NLP parameters, and the
implicit-function theorem differentiates it with respect to both
(:func:`linearize`). Any model whose inputs are parameters works.

For conservative models the energy is an invariant of the map (``A`` has the
multiplier 1 in the energy direction) and, when the inputs keep it conserved,
``grad E . B = 0``: the design then uses the map restricted to the energy level,
``A_r = V^T A V``, ``B_r = V^T B`` with ``V`` an orthonormal basis of the null
space of ``grad E`` (as :mod:`edubot_opt.orbit.floquet` does for the multipliers).

:func:`design_controller` turns a :class:`Linearization` into a state feedback
``u_k = u* - K (q_k - q*)`` by ``control.dlqr`` or ``control.place`` on the
discrete-time model ``control.ss(A_r, B_r, I, 0, dt=True)``, and
:func:`closed_loop_simulation` applies it in the nonlinear event-driven
simulation, one return at a time with the parameters of that return set to
``u_k``.

Command line (:mod:`edubot_opt.cli.control`)::

    edubot-opt control [--model conservative] [--gait dominant] [--q Q] [--r R]
                       [--method lqr|place] [--poles P1,P2] [--returns N]
                       [--perturbation D] [--json]

prints the gait, the open- and closed-loop multipliers, ``B``, the gain ``K``
and the confirmation by simulation (open loop diverges, closed loop converges
from the same perturbation). Exit codes: 0 the closed loop is stable and
converged in the simulation, 2 usage error, 4 the gait was not found or the
closed loop did not converge.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum

import casadi as ca
import numpy as np
import scipy.linalg

from edubot_opt.core.errors import ModelError, OptionError, ParameterError
from edubot_opt.core.jsonio import multipliers_json
from edubot_opt.model.hybrid import HybridSystem, Parameter, Symmetry
from edubot_opt.orbit.floquet import return_map_sensitivities
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

__all__ = [
    "with_parameter_factors", "Linearization", "linearize", "input_jacobian_fd", "Controller",
    "design_controller", "ClosedLoopStatus", "ClosedLoopResult", "closed_loop_simulation",
]

#: simulator options of the closed-loop runs and the finite-difference checks
HI_ACCURACY = SimOptions(rtol=1e-12, atol=1e-14, t_max=5.0)


def _ct():
    """python-control; a clear error if a local ``control.py`` shadows it."""
    import control as ct

    if not hasattr(ct, "dlqr"):
        raise ModelError(
            f"'import control' found {getattr(ct, '__file__', ct)!r}, not python-control: "
            "a local file called control.py shadows the package (run from another directory)"
        )
    return ct


def _sorted(ev) -> np.ndarray:
    ev = np.asarray(ev, complex)
    return ev[np.lexsort((-ev.imag, -np.abs(ev)))]


# ===================================================================== model
def with_parameter_factors(
    system: HybridSystem,
    factors: Mapping[str, Parameter | str],
    name: str | None = None,
    family: str | None = None,
) -> HybridSystem:
    """Copy of ``system`` in which parameters are multiplied by new (input) parameters.

    Every expression of the model (vector fields, outputs, domains, guards,
    resets, terminal conditions, the section's chart, lift and symmetry) is
    rebuilt with ``p -> u p`` substituted for each ``p: u`` in ``factors``,
    through the public :class:`~edubot_opt.model.hybrid.HybridSystem` API.

    Parameters
    ----------
    system
        The model.
    factors
        ``{parameter name: factor}``; a factor is a
        :class:`~edubot_opt.model.hybrid.Parameter` or a name (then a parameter with
        default 1 and range ``> 0``).
    name, family
        Name of the new model (default ``system.name + '-inputs'``) and its
        ``info['family']`` (default: unchanged).

    Returns
    -------
    HybridSystem
        Parameters: those of ``system``, then the factors in the given order;
        ``info['inputs']`` lists the factor names and ``info['factors']`` maps
        them to the parameters they multiply.

    Raises
    ------
    ParameterError
        If a factored parameter is unknown or a factor name is already taken.
    """
    if not factors:
        raise ParameterError("factors must name at least one parameter to multiply")
    new_params = []
    for pname, fac in factors.items():
        system.parameter(pname)  # raises ParameterError for an unknown name
        if isinstance(fac, str):
            fac = Parameter(fac, 1.0, "", lower=0.0, lower_strict=True,
                            description=f"factor on {pname} (input)", optional=True)
        if not isinstance(fac, Parameter):
            raise ParameterError(f"factor for {pname} must be a Parameter or a name, got {fac!r}")
        if fac.name in system.parameter_names or fac.name in system.state_names:
            raise ParameterError(f"factor name {fac.name!r} is already a state or parameter of "
                                 f"model {system.name}")
        new_params.append(fac)
    new = HybridSystem(name or f"{system.name}-inputs", system.states,
                       (*system.parameters, *new_params), system.description,
                       system.ignored_parameters)
    pexpr = [new.p[i] for i in range(system.np)]
    for k, (pname, _) in enumerate(factors.items()):
        i = system.parameter_names.index(pname)
        pexpr[i] = pexpr[i] * new.p[system.np + k]
    old_syms = ca.vertcat(system.x, system.p)
    new_syms = ca.vertcat(new.x, *pexpr)

    def sub(e):
        return ca.substitute(ca.SX(e), old_syms, new_syms)

    for mname, mode in system.modes.items():
        dom = mode.domain
        new.add_mode(mname, sub(mode.rhs), {k: sub(v) for k, v in mode.outputs.items()},
                     dict(mode.info), [sub(dom[i]) for i in range(dom.shape[0])] or None)
    for mname in system.modes:
        for tr in system.transitions_from(mname):
            new.add_transition(tr.name, tr.source, tr.target, sub(tr.guard), tr.direction,
                               None if tr.reset is None else sub(tr.reset), dict(tr.info))
    for term in system.terminals:
        new.add_terminal(term.name, sub(term.guard), term.direction, term.message)
    for ts in system.time_scales:  # of the factored parameters (e.g. u1 k1)
        new.add_time_scale(ts.name, sub(ts.expr), ts.minimum, ts.reason)
    sec = system.section
    if sec is not None:
        old_q = ca.vertcat(sec.q, system.p)
        sym = None
        if sec.symmetry is not None:
            sym = Symmetry(sub(sec.symmetry.state_map), dict(sec.symmetry.mode_map))
        new.set_section(
            sorted(sec.transitions), sec.pre_mode, sub(sec.chart), sec.chart_names,
            lambda q: ca.substitute(sec.lift, old_q, ca.vertcat(q, *pexpr)), sym,
        )
    new.info.update(system.info)
    if family is not None:
        new.info["family"] = family
    new.info["inputs"] = tuple(f.name for f in new_params)
    new.info["factors"] = {f.name: p for f, p in zip(new_params, factors, strict=True)}
    return new


# ============================================================= linearisation
@dataclass(frozen=True)
class Linearization:
    """The return map of a gait linearised in the section state and the inputs.

    ``q_{k+1} - q* ~ A (q_k - q*) + B (u_k - u*)`` in chart coordinates.

    Attributes
    ----------
    A, B
        Return-map Jacobians with respect to the chart coordinates (``d x d``)
        and the inputs (``d x m``).
    q_star, u_star
        The gait's section state and input values.
    inputs, input_index
        Input (parameter) names and their indices in the parameter vector.
    chart_names, sequence, period
        Section coordinates, the gait's event word and its return time.
    params
        The gait's full parameter vector (inputs included).
    energy, energy_value, energy_gradient
        Name and value of the conserved output of a fixed-energy gait and the
        gradient of ``E(lift(q))`` at ``q*`` (``None`` without energy).
    basis
        Orthonormal basis ``V`` (``d x r``) of the coordinates the design uses:
        the energy level's tangent space (``r = d - 1``) or the identity.
    A_reduced, B_reduced
        ``V^T A V`` and ``V^T B``.
    energy_leak
        ``|grad E . B| / (|grad E| |B|)``: 0 when the inputs keep the energy
        conserved (only then is the reduction exact).
    """

    A: np.ndarray
    B: np.ndarray
    q_star: np.ndarray
    u_star: np.ndarray
    inputs: tuple[str, ...]
    input_index: tuple[int, ...]
    chart_names: tuple[str, ...]
    sequence: tuple[str, ...]
    period: float
    params: np.ndarray
    basis: np.ndarray
    A_reduced: np.ndarray
    B_reduced: np.ndarray
    energy: str | None = None
    energy_value: float | None = None
    energy_gradient: np.ndarray | None = None
    energy_leak: float = 0.0
    system: HybridSystem | None = field(default=None, repr=False, compare=False)
    _energy_fun: ca.Function | None = field(default=None, repr=False, compare=False)

    @property
    def on_energy_level(self) -> bool:
        """Whether the design coordinates are those of an energy level."""
        return self.energy is not None

    @property
    def open_loop_multipliers(self) -> np.ndarray:
        """Eigenvalues of ``A_reduced`` (the non-trivial multipliers), by decreasing modulus."""
        return _sorted(np.linalg.eigvals(self.A_reduced))

    @property
    def all_multipliers(self) -> np.ndarray:
        """Eigenvalues of ``A`` (including the energy multiplier 1, if any)."""
        return _sorted(np.linalg.eigvals(self.A))

    def ss(self, reduced: bool = True):
        """Discrete-time ``control.StateSpace`` (``C = I``, ``D = 0``, ``dt=True``).

        ``reduced=True`` (default): in the design coordinates ``xi = V^T (q - q*)``.
        """
        ct = _ct()
        A, B = (self.A_reduced, self.B_reduced) if reduced else (self.A, self.B)
        n, m = B.shape
        return ct.ss(A, B, np.eye(n), np.zeros((n, m)), dt=True)

    def params_with(self, u: Sequence[float]) -> np.ndarray:
        """The gait's parameter vector with the inputs set to ``u``."""
        u = np.asarray(u, float).ravel()
        if u.shape != (len(self.inputs),):
            raise OptionError(f"u must have {len(self.inputs)} entries {self.inputs}, "
                              f"got {u.shape}")
        p = self.params.copy()
        p[list(self.input_index)] = u
        return p

    def energy_at(self, q: Sequence[float]) -> float:
        """Conserved output at the section state ``q`` (nan without energy)."""
        if self._energy_fun is None:
            return math.nan
        return float(self._energy_fun(np.asarray(q, float), self.params))

    def perturb(self, delta: Sequence[float]) -> np.ndarray:
        """Section state ``q* + delta``, moved onto the gait's energy level if it has one.

        ``delta`` is projected onto the level's tangent space and the result is
        corrected along ``grad E`` (Newton) until ``E(q) = E*`` to rounding.
        """
        delta = np.asarray(delta, float).ravel()
        if delta.shape != self.q_star.shape:
            raise OptionError(f"delta must have {len(self.q_star)} entries {self.chart_names}, "
                              f"got {delta.shape}")
        if self._energy_fun is None:
            return self.q_star + delta
        V = self.basis
        q = self.q_star + V @ (V.T @ delta)
        gfun = self._energy_fun.factory("gE", ["i0", "i1"], ["grad:o0:i0"])
        for _ in range(20):
            r = self.energy_at(q) - self.energy_value
            if abs(r) <= 1e-15 * max(1.0, abs(self.energy_value)):
                break
            g = np.asarray(gfun(q, self.params)).ravel()
            q = q - r * g / float(g @ g)
        return q

    def to_dict(self) -> dict:
        d = {
            "inputs": list(self.inputs),
            "chart": list(self.chart_names),
            "q_star": self.q_star.tolist(),
            "u_star": self.u_star.tolist(),
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "sequence": list(self.sequence),
            "period": self.period,
            "open_loop_multipliers": multipliers_json(self.open_loop_multipliers),
        }
        if self.energy is not None:
            d.update({"energy": self.energy_value, "A_energy_level": self.A_reduced.tolist(),
                      "B_energy_level": self.B_reduced.tolist(),
                      "energy_leak": self.energy_leak})
        return d


def linearize(sol, inputs: Sequence[str] = ("u1", "u2")) -> Linearization:
    """Linearise the return map of a solved gait in the section state and the inputs.

    Parameters
    ----------
    sol
        A converged :class:`~edubot_opt.orbit.solve.GaitSolution`.
    inputs
        Names of the model parameters that act as per-return inputs.

    Returns
    -------
    Linearization

    Raises
    ------
    ParameterError
        If an input is not a parameter of the gait's model.
    ModelError
        If the solution did not converge.

    Notes
    -----
    The open shooting equations ``G(z0, v, P) = 0`` (all rows except the
    closing condition; ``v`` = durations and nodes, the unfolding parameter of
    a fixed-energy BVP held at its value 0) define ``v(z0, P)``; with
    ``z0 = lift(q, p)`` and ``q+ = chart(S x_end(z0, v, P), p)``,

        dv = -G_v^{-1} (G_z0 dz0 + G_P dP),
        A = q+_z0 lift_q + q+_v dv/dq,
        B = q+_z0 lift_u + q+_v dv/du + q+_u.

    Computed by :func:`edubot_opt.orbit.floquet.return_map_sensitivities`;
    ``A`` equals :func:`edubot_opt.orbit.floquet.ift_jacobian` (and the saltation
    Jacobian of :meth:`GaitSolution.floquet` to the discretisation error).
    """
    if not sol.converged:
        raise ModelError(f"linearize needs a converged gait: {sol.message}")
    system, bvp = sol.system, sol.bvp
    inputs = tuple(inputs)
    if not inputs:
        raise ParameterError("inputs must name at least one model parameter")
    idx = []
    for name in inputs:
        system.parameter(name)  # raises ParameterError with the valid names
        idx.append(system.parameter_names.index(name))
    p = np.asarray(sol.params, float)
    sec = system.require_section()
    q0 = np.asarray(sol.q0, float)
    A, B = return_map_sensitivities(sol, idx)
    d = len(q0)

    energy_fun = gE = None
    e_val = None
    leak = 0.0
    if bvp.energy is not None:
        E = system.modes[sec.pre_mode].outputs[bvp.energy]
        energy_fun = ca.Function("E_of_q", [sec.q, system.p],
                                 [ca.substitute(E, system.x, sec.lift)])
        gE = np.asarray(ca.Function("gE", [sec.q, system.p],
                                    [ca.gradient(energy_fun(sec.q, system.p), sec.q)])(q0, p)
                        ).ravel()
        V = scipy.linalg.null_space(gE[None, :])
        e_val = float(sol.energy)
        nb = np.linalg.norm(B)
        leak = float(np.linalg.norm(gE @ B) / (np.linalg.norm(gE) * nb)) if nb > 0 else 0.0
    else:
        V = np.eye(d)
    return Linearization(
        A=A, B=B, q_star=q0.copy(), u_star=p[idx].copy(), inputs=inputs, input_index=tuple(idx),
        chart_names=tuple(sec.chart_names), sequence=tuple(sol.sequence),
        period=float(sol.period), params=p.copy(), basis=V, A_reduced=V.T @ A @ V,
        B_reduced=V.T @ B, energy=bvp.energy, energy_value=e_val, energy_gradient=gE,
        energy_leak=leak, system=system, _energy_fun=energy_fun,
    )


def input_jacobian_fd(
    lin: Linearization, step: float = 1e-5, options: SimOptions | None = None
) -> np.ndarray:
    """``B`` by central differences of the simulator's return map in the inputs.

    Each input is changed by ``+-step`` (relative to ``max(1, |u*|)``) and the
    map is evaluated at ``q*`` by the event-driven simulator; independent of
    the BVP's sensitivities.
    """
    if not (math.isfinite(step) and step > 0):
        raise OptionError(f"step = {step!r} is invalid: must be a finite number > 0")
    opt = options or HI_ACCURACY
    cols = []
    for i in range(len(lin.inputs)):
        h = step * max(1.0, abs(lin.u_star[i]))
        vals = []
        for s in (1.0, -1.0):
            u = lin.u_star.copy()
            u[i] += s * h
            vals.append(ReturnMap(lin.system, lin.params_with(u), options=opt)(lin.q_star))
        cols.append((vals[0] - vals[1]) / (2 * h))
    return np.column_stack(cols)


# ================================================================= controller
@dataclass(frozen=True)
class Controller:
    """A stride-to-stride state feedback ``u_k = u* - K (q_k - q*)``.

    Attributes
    ----------
    K
        Gain on the chart coordinates (``m x d``); ``K = K_reduced V^T``.
    K_reduced
        Gain in the design coordinates ``xi = V^T (q - q*)``.
    method
        ``'lqr'`` or ``'place'``.
    Q, R
        LQR weights (design coordinates, inputs); ``None`` for ``'place'``.
    open_loop_multipliers, closed_loop_multipliers
        Eigenvalues of ``A_r`` and ``A_r - B_r K_r`` (non-trivial), by decreasing modulus.
    closed_loop_all
        Eigenvalues of ``A - B K`` (with the energy multiplier 1, if any).
    riccati
        Solution of the discrete Riccati equation (LQR only).
    """

    K: np.ndarray
    K_reduced: np.ndarray
    method: str
    open_loop_multipliers: np.ndarray
    closed_loop_multipliers: np.ndarray
    closed_loop_all: np.ndarray
    q_star: np.ndarray
    u_star: np.ndarray
    inputs: tuple[str, ...]
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    riccati: np.ndarray | None = None
    poles: np.ndarray | None = None
    linearization: Linearization | None = field(default=None, repr=False, compare=False)

    @property
    def spectral_radius(self) -> float:
        """Largest modulus of the non-trivial closed-loop multipliers."""
        return float(np.max(np.abs(self.closed_loop_multipliers)))

    @property
    def stable(self) -> bool:
        """The non-trivial closed-loop multipliers lie strictly inside the unit circle."""
        return self.spectral_radius < 1.0

    def input(self, q: Sequence[float]) -> np.ndarray:
        """Inputs for the return that starts at section state ``q``."""
        return self.u_star - self.K @ (np.asarray(q, float) - self.q_star)

    def closed_loop_ss(self):
        """Closed-loop ``control.StateSpace`` in the design coordinates."""
        lin = self.linearization
        ct = _ct()
        n = lin.A_reduced.shape[0]
        return ct.ss(lin.A_reduced - lin.B_reduced @ self.K_reduced, np.zeros((n, 1)),
                     np.eye(n), np.zeros((n, 1)), dt=True)

    def to_dict(self) -> dict:
        d = {
            "method": self.method,
            "inputs": list(self.inputs),
            "gain": self.K.tolist(),
            "gain_energy_level": self.K_reduced.tolist(),
            "open_loop_multipliers": multipliers_json(self.open_loop_multipliers),
            "closed_loop_multipliers": multipliers_json(self.closed_loop_multipliers),
            "closed_loop_spectral_radius": self.spectral_radius,
            "stable": bool(self.stable),
        }
        if self.Q is not None:
            d.update({"Q": self.Q.tolist(), "R": self.R.tolist()})
        if self.poles is not None:
            d["poles"] = multipliers_json(self.poles)
        return d


def _weight(value, n: int, what: str) -> np.ndarray:
    W = np.asarray(value, float)
    if W.ndim == 0:
        W = float(W) * np.eye(n)
    if W.shape != (n, n) or not np.all(np.isfinite(W)):
        raise OptionError(f"{what} must be a number or a finite {n}x{n} matrix, got shape "
                          f"{W.shape}")
    W = (W + W.T) / 2
    return W


def design_controller(
    lin: Linearization,
    method: str = "lqr",
    Q: float | np.ndarray = 1.0,
    R: float | np.ndarray = 1.0,
    poles: Sequence[complex] | None = None,
) -> Controller:
    """Design a state feedback for the linearised return map with python-control.

    Parameters
    ----------
    lin
        From :func:`linearize`.
    method
        ``'lqr'``: ``control.dlqr`` with weights ``Q`` (design coordinates,
        ``r x r`` or a number times the identity) and ``R`` (inputs);
        ``'place'``: ``control.place`` with the closed-loop ``poles`` (``r`` values).

    Returns
    -------
    Controller

    Raises
    ------
    OptionError
        Unknown method, weights of the wrong shape or not positive (semi)definite,
        wrong number of poles.
    """
    ct = _ct()
    Ar, Br, V = lin.A_reduced, lin.B_reduced, lin.basis
    r, m = Br.shape
    Qm = Rm = S = pl = None
    if method == "lqr":
        Qm, Rm = _weight(Q, r, "Q"), _weight(R, m, "R")
        if np.min(np.linalg.eigvalsh(Qm)) < 0:
            raise OptionError(f"Q must be positive semidefinite, eigenvalues "
                              f"{np.linalg.eigvalsh(Qm).tolist()}")
        if np.min(np.linalg.eigvalsh(Rm)) <= 0:
            raise OptionError(f"R must be positive definite, eigenvalues "
                              f"{np.linalg.eigvalsh(Rm).tolist()}")
        Kr, S, _ = ct.dlqr(lin.ss(reduced=True), Qm, Rm)
        Kr, S = np.asarray(Kr, float), np.asarray(S, float)
    elif method == "place":
        if poles is None or len(poles) != r:
            raise OptionError(f"method 'place' needs {r} poles (design coordinates), got "
                              f"{None if poles is None else len(poles)}")
        pl = np.asarray(poles, complex)
        if np.any(np.abs(pl) >= 1):
            raise OptionError(f"poles must lie inside the unit circle, got {pl.tolist()}")
        Kr = np.asarray(ct.place(Ar, Br, pl), float)
    else:
        raise OptionError(f"method = {method!r} is invalid: must be one of ('lqr', 'place')")
    K = Kr @ V.T
    return Controller(
        K=K, K_reduced=Kr, method=method, open_loop_multipliers=lin.open_loop_multipliers,
        closed_loop_multipliers=_sorted(np.linalg.eigvals(Ar - Br @ Kr)),
        closed_loop_all=_sorted(np.linalg.eigvals(lin.A - lin.B @ K)),
        q_star=lin.q_star, u_star=lin.u_star, inputs=lin.inputs, Q=Qm, R=Rm, riccati=S,
        poles=pl, linearization=lin,
    )


# ============================================================ nonlinear check
class ClosedLoopStatus(str, Enum):
    """How a closed- (or open-) loop simulation ended."""

    #: the distances shrank as the linearised loop predicts (see :func:`closed_loop_simulation`)
    CONVERGED = "converged"
    #: all returns done, but the distances did not follow a predicted contraction
    NOT_CONVERGED = "not_converged"
    DIVERGED = "diverged"            #: the distance exceeded ``diverged``
    NO_RETURN = "no_return"          #: the trajectory did not return to the section


@dataclass(frozen=True)
class ClosedLoopResult:
    """A nonlinear simulation of the gait under stride-to-stride feedback.

    Attributes
    ----------
    q
        Section states ``q_0 .. q_n`` (rows; chart coordinates, mirrored frame).
    u
        Inputs applied in returns ``0 .. n-1``.
    distances
        ``|q_k - q*|`` (Euclidean, chart coordinates), ``k = 0 .. n``.
    energy_error
        ``|E(q_k) - E*|`` for fixed-energy gaits (empty otherwise).
    sequences
        Event word of every return.
    status, message
        :class:`ClosedLoopStatus` and a sentence.
    closed_loop
        Whether the feedback was on (``False``: inputs held at ``u*``).
    saturated
        Returns in which an input was clipped to ``u_bounds``.
    rate
        Geometric mean contraction per return over the run (``nan`` if undefined).
    elapsed
        Wall-clock seconds.
    predicted
        ``|q_k - q*|`` of the linearised loop from the same start, ``k = 0 .. n``.
    predicted_rate
        Spectral radius of the linearised loop (its non-trivial multipliers).
    """

    q: np.ndarray
    u: np.ndarray
    distances: np.ndarray
    energy_error: np.ndarray
    sequences: tuple[tuple[str, ...], ...]
    status: ClosedLoopStatus
    message: str
    closed_loop: bool
    saturated: int
    rate: float
    elapsed: float
    predicted: np.ndarray = field(default_factory=lambda: np.zeros(0))
    predicted_rate: float = math.nan

    @property
    def success(self) -> bool:
        """The run converged to the gait (:attr:`status` is ``CONVERGED``)."""
        return self.status is ClosedLoopStatus.CONVERGED

    @property
    def converged(self) -> bool:
        """Same as :attr:`success`."""
        return self.success

    @property
    def returns(self) -> int:
        return len(self.u)

    def to_dict(self) -> dict:
        return {
            "closed_loop": self.closed_loop,
            "success": self.success,
            "status": self.status.value,
            "message": self.message,
            "returns": self.returns,
            "distances": [float(v) for v in self.distances],
            "inputs": self.u.tolist(),
            "rate": None if math.isnan(self.rate) else float(self.rate),
            "saturated": self.saturated,
            "max_energy_error": float(np.max(self.energy_error)) if len(self.energy_error)
            else None,
            "predicted_distances": [float(v) for v in self.predicted],
            "predicted_rate": None if math.isnan(self.predicted_rate)
            else float(self.predicted_rate),
        }


#: factor by which the simulated distances may exceed the linearised loop's prediction
#: (:func:`closed_loop_simulation`): measured within 2 % for EduBot at a perturbation of
#: 1e-3 (the quadratic terms scale with it, so 1.5 leaves room for ~25 times larger ones),
#: while a loop contracting at a rate r above the predicted one exceeds it after
#: log(1.5)/log(r/rho) returns (40 returns for 1 % slower)
PREDICTION_SLACK = 1.5


def _predicted(lin: Linearization, controller: Controller | None, q0: np.ndarray,
               returns: int) -> tuple[np.ndarray, float]:
    """Distances of the linearised loop from ``q0`` and its spectral radius.

    In the design coordinates ``xi = V^T (q - q*)`` (the energy level of a
    conservative gait), where the loop is ``A_r - B_r K_r`` (``A_r`` open loop).
    """
    V = lin.basis
    A = lin.A_reduced if controller is None else (lin.A_reduced
                                                  - lin.B_reduced @ controller.K_reduced)
    x = V.T @ (q0 - lin.q_star)
    out = [float(np.linalg.norm(V @ x))]
    for _ in range(returns):
        x = A @ x
        out.append(float(np.linalg.norm(V @ x)))
    rho = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    return np.array(out), rho


def closed_loop_simulation(
    lin: Linearization,
    controller: Controller | None,
    q0: Sequence[float],
    returns: int = 30,
    *,
    u_bounds: tuple[float, float] = (0.2, 5.0),
    tol: float = 1e-9,
    diverged: float = 0.1,
    options: SimOptions | None = None,
    policy: Callable[[np.ndarray], np.ndarray] | None = None,
    slack: float = PREDICTION_SLACK,
) -> ClosedLoopResult:
    """Simulate return after return with the inputs set from the section state.

    Each return ``k`` is one evaluation of the mirrored return map by the
    event-driven simulator with the input parameters set to
    ``u_k = u* - K (q_k - q*)`` for the whole return (``controller=None``:
    ``u_k = u*``, the open loop).

    Parameters
    ----------
    lin
        The gait's :class:`Linearization` (model, parameters, ``q*``, ``u*``).
    controller
        The feedback, or ``None`` for the open loop.
    q0
        Start section state (e.g. ``lin.perturb(delta)``).
    returns
        Number of returns (half-strides of a mirrored gait).
    u_bounds
        Inputs are clipped to this interval (the factors must stay positive).
    tol
        Accuracy floor of the distances (the gait's fixed point and the simulation
        are accurate to about 1e-10): below it a distance counts as zero.
    diverged
        Stop with ``DIVERGED`` when the distance exceeds this.
    options
        Simulator options (default: rtol 1e-12).
    policy
        Optional ``q -> u`` replacing the controller's linear law (the prediction
        stays that of ``controller``, so a policy that does worse fails).
    slack
        Factor by which a distance may exceed the prediction (:data:`PREDICTION_SLACK`).

    Returns
    -------
    ClosedLoopResult
        ``CONVERGED`` when the run confirms the linear design: the linearised loop
        contracts (spectral radius below 1), every simulated distance
        ``d_k <= slack * p_k + tol`` with ``p_k`` the linearised loop's distance from
        the same start, and ``d_n < d_0``. The criterion follows from the method:
        near the gait the return map is its linearisation up to quadratic terms,
        so the nonlinear distances track the predicted ones; a fixed threshold would
        depend on the perturbation and the number of returns instead.
    """
    if not (isinstance(returns, int) and returns >= 1):
        raise OptionError(f"returns = {returns!r} is invalid: must be an integer >= 1")
    if not (math.isfinite(slack) and slack >= 1.0):
        raise OptionError(f"slack = {slack!r} is invalid: must be a finite number >= 1")
    if not (math.isfinite(tol) and tol >= 0.0):
        raise OptionError(f"tol = {tol!r} is invalid: must be a finite number >= 0")
    lo, hi = (float(b) for b in u_bounds)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise OptionError(f"u_bounds = {u_bounds!r} is invalid: need 0 < lower < upper < inf")
    opt = options or HI_ACCURACY
    t0 = time.perf_counter()
    q = np.asarray(q0, float).ravel()
    if q.shape != lin.q_star.shape:
        raise OptionError(f"q0 must have {len(lin.q_star)} entries {lin.chart_names}")
    qs, us, seqs = [q], [], []
    sat = 0
    status, msg = None, ""
    if policy is None:
        policy = controller.input if controller is not None else (lambda _q: lin.u_star.copy())
    for k in range(returns):
        u = np.asarray(policy(q), float).ravel()
        uc = np.clip(u, lo, hi)
        sat += bool(np.any(uc != u))
        r = ReturnMap(lin.system, lin.params_with(uc), options=opt).evaluate(q)
        us.append(uc)
        if not r.success:
            status, msg = ClosedLoopStatus.NO_RETURN, f"return {k}: {r.message}"
            break
        seqs.append(tuple(r.events))
        q = r.q
        qs.append(q)
        if np.linalg.norm(q - lin.q_star) > diverged:
            status = ClosedLoopStatus.DIVERGED
            msg = (f"return {k}: distance {np.linalg.norm(q - lin.q_star):.3g} from the gait "
                   f"exceeds {diverged:g}")
            break
    Q = np.array(qs)
    dist = np.linalg.norm(Q - lin.q_star, axis=1)
    eerr = (np.abs([lin.energy_at(x) - lin.energy_value for x in Q]) if lin.on_energy_level
            else np.zeros(0))
    pred, rho = _predicted(lin, controller, np.asarray(q0, float).ravel(), len(dist) - 1)
    if status is None:
        loop = "open" if controller is None else "closed"
        excess = dist - (slack * pred + tol)
        k = int(np.argmax(excess))
        if not rho < 1.0:
            status = ClosedLoopStatus.NOT_CONVERGED
            msg = (f"the linearised {loop} loop does not contract (spectral radius {rho:.4g} "
                   f">= 1); distance {dist[0]:.3g} -> {dist[-1]:.3g} in {returns} returns")
        elif excess[k] > 0:
            status = ClosedLoopStatus.NOT_CONVERGED
            msg = (f"return {k}: distance {dist[k]:.3g} exceeds {slack:g} x the predicted "
                   f"{pred[k]:.3g} (+ {tol:g}): the {loop} loop contracts more slowly than its "
                   f"multipliers (spectral radius {rho:.4g}) predict")
        elif not dist[-1] < dist[0]:
            status = ClosedLoopStatus.NOT_CONVERGED
            msg = (f"distance {dist[0]:.3g} -> {dist[-1]:.3g} in {returns} returns: no net "
                   "contraction")
        else:
            status = ClosedLoopStatus.CONVERGED
            msg = (f"converged: distance {dist[0]:.3g} -> {dist[-1]:.3g} in {returns} returns, "
                   f"within {slack:g} x the linearised {loop} loop's {pred[-1]:.3g} (spectral "
                   f"radius {rho:.4g}; + {tol:g} accuracy floor) at every return")
    n = len(dist) - 1
    rate = (float((dist[-1] / dist[0]) ** (1.0 / n)) if n > 0 and dist[0] > 0 and dist[-1] > 0
            else math.nan)
    return ClosedLoopResult(
        q=Q, u=np.array(us).reshape(-1, len(lin.inputs)), distances=dist, energy_error=eerr,
        sequences=tuple(seqs), status=status, message=msg, closed_loop=controller is not None,
        saturated=sat, rate=rate, elapsed=time.perf_counter() - t0, predicted=pred,
        predicted_rate=rho,
    )
