"""Poincaré return maps on a model's section, built on the simulator.

``ReturnMap(system, params)`` maps chart coordinates ``q`` of a section state
(pre-event, in the section's ``pre_mode``) to the chart coordinates of the next
section crossing; with the section's symmetry (``mirrored=True``, the default
when the model has one) the symmetry is applied first, giving the mirrored
half-stride map ``z -> S P(z)`` whose fixed points are period-one gaits.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from edubot_opt.core.errors import ModelError, NoReturnError, OptionError
from edubot_opt.core.validate import check_count, check_number, check_vector
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.sim.simulate import SimOptions, SimStatus, SimulationResult, simulate

__all__ = ["ReturnMap", "ReturnResult", "ReturnStatus"]


class ReturnStatus(str, Enum):
    """Whether a return-map evaluation came back to the section (:attr:`ReturnResult.status`)."""

    RETURNED = "returned"
    NO_RETURN = "no_return"  #: the simulation ended otherwise (see ``simulation.status``)


@dataclass(frozen=True)
class ReturnResult:
    """One evaluation of a return map.

    Attributes
    ----------
    q, x
        Chart coordinates and full pre-event state of the next crossing (after
        the symmetry, if the map is mirrored). ``nan`` if there was no return.
    mode
        Pre-event mode of the next crossing (mapped by the symmetry).
    time
        Return time.
    success, message
        Whether the trajectory returned to the section.
    status
        :class:`ReturnStatus` (the simulator's own status is ``simulation.status``).
    simulation
        The underlying :class:`~edubot_opt.sim.simulate.SimulationResult`.
    """

    q: np.ndarray
    x: np.ndarray
    mode: str | None
    time: float
    success: bool
    message: str
    simulation: SimulationResult

    @property
    def status(self) -> ReturnStatus:
        return ReturnStatus.RETURNED if self.success else ReturnStatus.NO_RETURN

    @property
    def events(self) -> list[str]:
        """Event names of the half-stride, the starting section event included."""
        return [e.name for e in self.simulation.events]


class ReturnMap:
    """Return map on the section of ``system`` at fixed parameters.

    Parameters
    ----------
    system
        A hybrid system with a section.
    params
        Parameter vector or mapping.
    mirrored
        Compose with the section symmetry (default: when there is one).
    options
        Simulation options (tolerances, time limit per return).
    """

    def __init__(
        self,
        system: HybridSystem,
        params: Sequence[float] | Mapping[str, float],
        mirrored: bool | None = None,
        options: SimOptions | None = None,
    ) -> None:
        self.system = system
        self.section = system.require_section()
        self.p = system.param_vector(params)
        if mirrored is not None and not isinstance(mirrored, (bool, np.bool_)):
            raise OptionError(f"ReturnMap.mirrored = {mirrored!r} is invalid: must be True, "
                              "False or None")
        if mirrored is None:
            mirrored = self.section.symmetry is not None
        if mirrored and self.section.symmetry is None:
            raise ModelError(f"model {system.name} has no section symmetry to mirror with")
        if options is not None and not isinstance(options, SimOptions):
            raise OptionError(f"ReturnMap.options = {options!r} is invalid: must be SimOptions")
        self.mirrored = bool(mirrored)
        self.options = options or SimOptions(t_max=5.0)
        self._lift = system.function("lift")
        self._chart = system.function("chart")
        self._sym = system.function("symmetry") if mirrored else None

    @property
    def dim(self) -> int:
        return len(self.section.chart_names)

    def lift(self, q: Sequence[float]) -> np.ndarray:
        """Pre-event state on the section from chart coordinates (a coordinate map: ``q``
        must be ``dim`` finite numbers; whether it crosses the section is checked by
        :meth:`evaluate`)."""
        q = check_vector("ReturnMap.lift", "section state q", q, self.dim,
                         self.section.chart_names)
        return np.asarray(self._lift(q, self.p)).ravel()

    def chart(self, x: Sequence[float]) -> np.ndarray:
        """Chart coordinates of a state."""
        x = check_vector("ReturnMap.chart", "state x", x, self.system.nx, self.system.state_names)
        return np.asarray(self._chart(x, self.p)).ravel()

    def evaluate(self, q: Sequence[float], crossings: int = 1) -> ReturnResult:
        """Follow the flow from ``q`` to the ``crossings``-th next section crossing.

        Raises
        ------
        StateError
            ``q`` is not ``dim`` finite real numbers or lifts past a terminal
            condition (EduBot rolled over, ``|th| > pi/2``; see
            :meth:`~edubot_opt.model.hybrid.HybridSystem.section_state`).
        OptionError
            ``crossings`` is not an integer ``>= 1``.
        """
        crossings = check_count("ReturnMap.evaluate", "crossings", crossings, 1)
        x0 = self.system.section_state(q, self.p, "ReturnMap.evaluate")
        sim = simulate(
            self.system, x0, self.section.pre_mode, self.p,
            section_crossings=crossings, options=self.options,
        )
        nan = np.full(self.dim, np.nan)
        if sim.status is not SimStatus.COMPLETED:
            return ReturnResult(nan, np.full(self.system.nx, np.nan), None, np.nan, False,
                                f"no return to the section: {sim.message}", sim)
        ev = sim.section_events[-1]
        x, mode = ev.state_before, ev.mode_before
        if self.mirrored:
            x = np.asarray(self._sym(x, self.p)).ravel()
            mode = self.section.symmetry.mode_map[mode]
        return ReturnResult(self.chart(x), x, mode, ev.time - sim.t[0], True, "returned", sim)

    def __call__(self, q: Sequence[float]) -> np.ndarray:
        """Chart coordinates of the next crossing; raises :class:`NoReturnError`."""
        r = self.evaluate(q)
        if not r.success:
            raise NoReturnError(f"return map at q = {np.asarray(q).tolist()}: {r.message}")
        return r.q

    def jacobian_fd(self, q: Sequence[float], step: float = 1e-6) -> np.ndarray:
        """Central finite-difference Jacobian of the map at ``q``.

        ``step`` is relative (``step * max(1, |q_i|)``); it must be in
        ``(0, 0.1]``: a zero step divides by zero, a large one is no derivative.
        """
        step = check_number("ReturnMap.jacobian_fd", "step", step, 0.0, 0.1, lower_strict=True)
        q = check_vector("ReturnMap.jacobian_fd", "section state q", q, self.dim,
                         self.section.chart_names)
        self.system.section_state(q, self.p, "ReturnMap.jacobian_fd")
        cols = []
        for i in range(self.dim):
            dq = np.zeros(self.dim)
            dq[i] = step * max(1.0, abs(q[i]))
            cols.append((self(q + dq) - self(q - dq)) / (2 * dq[i]))
        return np.column_stack(cols)

    def iterate(self, q: Sequence[float], n: int) -> np.ndarray:
        """``n`` successive images of ``q`` (rows), ``q`` included; stops early on no return.

        ``n`` must be an integer ``>= 0``; ``q`` is checked as in :meth:`evaluate`.
        """
        n = check_count("ReturnMap.iterate", "n", n, 0)
        out = [check_vector("ReturnMap.iterate", "section state q", q, self.dim,
                            self.section.chart_names)]
        if n:
            self.system.section_state(out[0], self.p, "ReturnMap.iterate")
        for _ in range(n):
            r = self.evaluate(out[-1])
            if not r.success:
                break
            out.append(r.q)
        return np.array(out)
