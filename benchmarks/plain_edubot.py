"""The baseline of the EduBot benchmarks: the return map a user would write with scipy alone.

Everything here is self-contained (math, numpy, scipy): a hand-written right-hand
side per regime (legs in the air, compressing, extending with stiffness
``gamma k`` after maximum compression; the springs swap sides in every flight
phase), one ``solve_ivp`` call (DOP853) per regime with terminal, directed
events. ``bench_simulate``, ``bench_fixed_point``, ``bench_continuation`` and
``bench_vectorfield`` all time this one implementation against edubot_opt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp


def _off_zero(fn, t0, z0):
    """``fn``, or, if it sits on zero at the restart ``(t0, z0)`` (a guard that has just
    fired, to round-off), a copy reported on its pre-crossing side there: solve_ivp
    would find it again at ``t0`` (a zero-length Zeno loop)."""
    g0 = fn(t0, z0)
    if abs(g0) > 1e-12:
        return fn  # the usual case: the hot path stays a plain function

    def ev(t, z):
        return -fn.direction * max(abs(g0), 1e-300) if t == t0 else fn(t, z)

    ev.terminal, ev.direction = True, fn.direction
    return ev


@dataclass
class PlainReturn:
    """One evaluation of :class:`PlainReturnMap`.

    Attributes
    ----------
    q
        Mirrored chart ``(hd, th, thd)`` of the next touchdown, or ``None``.
    outcome
        ``'returned'``, ``'roll_over'``, ``'body_ground'`` or ``'time_limit'``.
    state, time
        Mirrored pre-touchdown state ``(h, hd, -th, -thd)`` and its time (``None``
        without a return).
    names
        Events in order, the touchdown at ``t = 0`` included.
    """

    q: np.ndarray | None
    outcome: str
    state: np.ndarray | None
    time: float | None
    names: list[str]


class PlainReturnMap:
    """Mirrored half-stride return map of the EduBot, written by hand.

    ``P(q)`` maps section coordinates ``q = (hd, th, thd)`` (pre-touchdown state
    ``(l0 + w sin|th|, hd, th, thd)``, tripod assignment A: leg 1 carries ``k1, B1``) to
    the coordinates of the next touchdown after the mirror ``(h, hd, th, thd) -> (h, hd,
    -th, -thd)``. Leg ``i`` touches down when its compression ``x_i`` crosses 0 upward,
    stiffens to ``gamma k`` when ``xd_i`` crosses 0 downward (maximum compression; damped
    model only) and lifts off when ``x_i`` crosses 0 downward.

    Parameters
    ----------
    v
        Parameter values by name.
    rtol, atol
        ``solve_ivp`` tolerances.
    t_max
        Time limit of one return.
    damped
        The damped model (dampers, ``gamma``); ``False``: springs only (eq. 7).
    """

    def __init__(self, v, rtol, atol, t_max=5.0, damped=True):
        self.rtol, self.atol, self.t_max = rtol, atol, t_max
        self.nfev = 0
        self.names: list[str] = []
        M, J, w, l0, g = v["M"], v["J"], v["w"], v["l0"], v["g"]
        k = {1: v["k1"], 2: v["k2"]}
        B = {1: v["B1"], 2: v["B2"]} if damped else {1: 0.0, 2: 0.0}
        gam = v["gamma"] if damped else 1.0
        self.l0, self.w = l0, w
        # what a leg waits for in each phase: without dampers there is no stiffening
        self.watch = {"air": "TD", "comp": "MC" if damped else "LO", "ext": "LO"}
        # assignment A: leg 1 carries the k1 spring; B: leg 1 carries k2
        spring = {("A", 1): 1, ("A", 2): 2, ("B", 1): 2, ("B", 2): 1}

        def make_rhs(a, p1, p2):
            legs = []
            for leg, ph in ((1, p1), (2, p2)):
                j = spring[(a, leg)]
                if ph == "air":
                    legs.append((0.0, 0.0))
                else:
                    legs.append((gam * k[j] if ph == "ext" else k[j], B[j]))
            (ka, ba), (kb, bb) = legs

            def rhs(t, z):
                h, hd, th, thd = z
                s, c = math.sin(th), math.cos(th)
                f1 = ka * (l0 - h + w * s) + ba * (-hd + w * c * thd)
                f2 = kb * (l0 - h - w * s) + bb * (-hd - w * c * thd)
                return np.array([hd, -g + (f1 + f2) / M, thd, w * c * (f2 - f1) / J])

            return rhs

        phases = ("air", "comp", "ext")
        self.rhs = {(a, p1, p2): make_rhs(a, p1, p2)
                    for a in "AB" for p1 in phases for p2 in phases}

        def event(fn, direction):
            fn.terminal, fn.direction = True, direction
            return fn

        def compression(sgn):  # x_i = l0 - (h -+ w sin th)
            return lambda t, z: l0 - z[0] + sgn * w * math.sin(z[2])

        def compression_rate(sgn):
            return lambda t, z: -z[1] + sgn * w * math.cos(z[2]) * z[3]

        sgn = {1: 1.0, 2: -1.0}
        self._x = {leg: compression(sgn[leg]) for leg in (1, 2)}
        self._xd = {leg: compression_rate(sgn[leg]) for leg in (1, 2)}
        # one function object per event: solve_ivp reads direction off the function
        self.events = {}
        for leg in (1, 2):
            self.events[("TD", leg)] = event(compression(sgn[leg]), +1)
            self.events[("MC", leg)] = event(compression_rate(sgn[leg]), -1)
            self.events[("LO", leg)] = event(compression(sgn[leg]), -1)
        self.terminals = [event(lambda t, z: math.cos(z[2]), -1),  # rolled over
                          event(lambda t, z: z[0], -1)]  # body hit the ground
        self.terminal_names = ("roll_over", "body_ground")

    def evaluate(self, q) -> PlainReturn:
        """Follow the flow from ``q`` to the next touchdown (or a stop)."""
        self.nfev += 1
        hd, th, thd = q
        z = np.array([self.l0 + self.w * math.sin(abs(th)), hd, th, thd])
        # the start is on the section: a leg at zero compression moving down lands now
        phase = ["comp" if abs(self._x[leg](0.0, z)) <= 1e-12 and self._xd[leg](0.0, z) > 0
                 else "air" for leg in (1, 2)]
        names = [f"TD{leg}" for leg in (1, 2) if phase[leg - 1] == "comp"]
        a, t = "A", 0.0
        while True:
            kinds = [(self.watch[phase[0]], 1), (self.watch[phase[1]], 2)]
            evs = [_off_zero(self.events[kd], t, z) for kd in kinds] + self.terminals
            sol = solve_ivp(self.rhs[(a, *phase)], (t, self.t_max), z, method="DOP853",
                            rtol=self.rtol, atol=self.atol, events=evs)
            if sol.status == 0:
                return PlainReturn(None, "time_limit", None, None, names)
            if sol.status != 1:
                raise RuntimeError(f"solve_ivp failed in {a}:{phase} ({sol.message})")
            te, i = min((tt[0], i) for i, tt in enumerate(sol.t_events) if len(tt))
            if i >= len(kinds):
                return PlainReturn(None, self.terminal_names[i - len(kinds)], None, None, names)
            kind, leg = kinds[i]
            t, z = float(te), sol.y_events[i][0].copy()
            names.append(f"{kind}{leg}")
            if kind == "TD" and phase == ["air", "air"]:
                state = np.array([z[0], z[1], -z[2], -z[3]])  # next touchdown, mirrored
                return PlainReturn(state[1:], "returned", state, t, names)
            phase[leg - 1] = {"TD": "comp", "MC": "ext", "LO": "air"}[kind]
            if phase == ["air", "air"]:  # flight: the tripods swap
                a = "B" if a == "A" else "A"

    def __call__(self, q):
        """The next touchdown's mirrored chart; raises if the flow does not return."""
        r = self.evaluate(q)
        if r.q is None:
            raise RuntimeError(f"no return from {np.asarray(q).tolist()}: {r.outcome}")
        self.names = r.names
        return r.q
