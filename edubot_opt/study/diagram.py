"""The diagram: every gait family found over a parameter range, continued and merged.

:func:`collect_diagram` takes a model, its parameters, one parameter name and
a range ``[lo, hi]`` and a list of :class:`SeedProvider` objects (callables
returning solved :class:`~edubot_opt.orbit.solve.GaitSolution` seeds at given
parameters; nothing here is specific to a model). It

1. calls each provider at its parameter values (by default ``samples`` values
   spread over the range) and takes the ``extra`` seeds (e.g. a symmetric hop
   found elsewhere);
2. drops a seed that is an orbit already found (:func:`orbit_distance`: the
   touchdown states ``z`` and their mirrors ``S z`` compared at the same
   parameter value, to ``merge_tol``);
3. continues every new seed in both directions from its (interior) value,
   through every sequence change (:func:`~edubot_opt.continuation.continue_gait`),
   stopping a direction when it leaves the range or runs onto a family already
   found;
4. switches to the period-two branch at every located period doubling
   (:func:`~edubot_opt.continuation.switch_period_doubling`) and treats the
   result as a new seed;
5. runs every :class:`PointSearch` (an orbit that exists at one value only,
   such as EduBot's symmetric hop at ``k1 = k2``) and records its outcome with
   the families it meets (:attr:`Diagram.searches`).

:func:`settling_provider` is the generic provider of orbits a simulation
settles onto, of any period up to :data:`SETTLE_MAX_PERIOD` half-strides.

The result is a :class:`Diagram` of :class:`DiagramBranch` families, each with
its two halves (plain :class:`~edubot_opt.continuation.Branch` objects, so
they save, load and resume like ``continue`` branches), its words, its period
in half-strides and its stability segments.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from edubot_opt.continuation import (
    Branch,
    BranchPoint,
    BranchStatus,
    ContinuationOptions,
    SpecialPoint,
    continue_gait,
    switch_period_doubling,
)
from edubot_opt.core.errors import EdubotOptError, ModelError
from edubot_opt.core.options import check_range
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.orbit.solve import GaitSolution

__all__ = ["SeedProvider", "settling_provider", "settled_start", "SETTLED_TOL",
           "SETTLE_MAX_PERIOD", "SearchStatus", "PointOrbit", "PointSearch", "meeting_families",
           "DiagramOptions",
           "DiagramStatus", "DiagramBranch", "Diagram",
           "collect_diagram", "orbit_period", "orbit_distance", "touchdowns",
           "stability_segments"]

#: a touchdown state that moves more than this across a located sequence change marks a jump
#: to another orbit: between the located point and the first point in the new word the
#: parameter moves by a fraction of one step, over which a continuous family's touchdown
#: moves by orders of magnitude less (EduBot: |dz/dk1| ~ 1e-4 per N/m, steps < 10 N/m)
JUMP_TOL = 1e-3

#: branch statuses after which a half is not continued again
# the typed ends of a sequence change are final too: resuming one would re-solve a last
# point that is no longer admissible beyond the change
_FINISHED = (BranchStatus.COMPLETED, BranchStatus.MAX_POINTS, BranchStatus.ENDED,
             BranchStatus.FOLD, BranchStatus.STALLED, BranchStatus.INACCURATE,
             BranchStatus.NONSMOOTH_FOLD, BranchStatus.RETURN_MAP_DISCONTINUITY,
             BranchStatus.NO_ORBIT_BEYOND)


@dataclass(frozen=True)
class SeedProvider:
    """A source of gait seeds.

    Attributes
    ----------
    name
        Short name, part of every seed's key (``name@value#index``); keys are how
        a resumed diagram knows which seeds it already used, so a provider must
        be deterministic.
    seeds
        ``seeds(params) -> iterable of GaitSolution`` at the parameter mapping
        ``params``; failed solutions are skipped, exceptions of
        :class:`~edubot_opt.core.errors.EdubotOptError` are logged and skipped.
    values
        Parameter values to call it at; ``None``: the diagram's sample values.
    """

    name: str
    seeds: Callable[[dict[str, float]], Iterable[GaitSolution]]
    values: tuple[float, ...] | None = None


class SearchStatus(str, Enum):
    """Outcome of a :class:`PointSearch` (:attr:`PointOrbit.status`)."""

    FOUND = "found"  #: the orbit exists at the search's value
    NOT_FOUND = "not_found"  #: the search ran and says why no such orbit exists there
    FAILED = "failed"  #: the search raised an error (its message is recorded)
    SKIPPED = "skipped"  #: the value lies outside the diagram's range

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class PointOrbit:
    """What a :class:`PointSearch` found at its value: the orbit, or why there is none.

    Attributes
    ----------
    status, message
        :class:`SearchStatus` and the outcome in words (for ``not_found``: why
        none exists, the evidence of the search).
    record
        JSON-ready details: the orbit (word, section state, period, multipliers
        or one-sided analysis, stability) or what was tried.
    touchdowns
        The orbit's section states (physical frame, like ``BranchPoint.z0``), to
        compare it with the families at its value; empty when not found.
    stable
        Its stability verdict, ``None`` if not found or not decided.
    """

    status: SearchStatus
    message: str
    record: dict = field(default_factory=dict)
    touchdowns: tuple[np.ndarray, ...] = ()
    stable: bool | None = None

    @property
    def success(self) -> bool:
        return self.status is SearchStatus.FOUND


@dataclass(frozen=True)
class PointSearch:
    """A search for an orbit that exists at one parameter value only, not as a family.

    EduBot's symmetric vertical hop needs ``k1 = k2`` (the vertical motion is
    invariant only there) and has coincident events: it is searched at that
    value and recorded in the diagram with the families it meets, or with the
    evidence why none exists; it is not continued.

    Attributes
    ----------
    name
        Short name, part of its key (``name@value``: a resumed diagram does not search again).
    value
        The parameter value it is searched at.
    search
        ``search(params) -> PointOrbit``.
    what
        What is searched for, in words (recorded with the outcome).
    """

    name: str
    value: float
    search: Callable[[dict[str, float]], PointOrbit]
    what: str = ""


#: settled iterates count as a fixed point of ``(S P)^n`` when this close (max norm); the
#: BVP solve converges onto the orbit from there
SETTLED_TOL = 1e-4
#: longest period (half-strides) a settled simulation is tested for: EduBot's rocking gait
#: at k1 = k2 repeats after three; eight allows one more period doubling of a period-four
#: orbit and stays well inside the default 40 settling returns (each period needs one
#: more iterate than its length)
SETTLE_MAX_PERIOD = 8


def settled_start(iterates: np.ndarray, tol: float,
                  max_period: int) -> tuple[int, np.ndarray] | None:
    """The period ``n`` of settled (mirrored) return-map iterates and the orbit's start.

    ``n`` is the smallest ``n <= max_period`` with ``|z_N - z_{N-n}| < tol`` (max
    norm) for the last iterate ``z_N``; the start is the largest (lexicographic)
    of the last ``n`` iterates, so it does not depend on how many returns were
    simulated or where on the orbit the grid state entered it. ``None`` when
    no period is found.
    """
    z = np.asarray(iterates, float)
    for n in range(1, max_period + 1):
        if len(z) <= n:
            return None
        if float(np.max(np.abs(z[-1] - z[-1 - n]))) < tol:
            last = z[len(z) - n:]
            return n, max(last, key=lambda c: tuple(c))
    return None


def settling_provider(system: HybridSystem,
                      grid: Sequence[Sequence[float]] | Callable[[Mapping[str, float]],
                                                                  Sequence[Sequence[float]]],
                      settle: int,
                      energy_of: Callable[[Mapping[str, float]], float | None] | None = None,
                      tol: float = SETTLED_TOL,
                      max_period: int = SETTLE_MAX_PERIOD) -> SeedProvider:
    """Seeds of the orbits that a grid of section states settles onto (period 1 to ``max_period``).

    At each parameter value every state of ``grid`` is iterated ``settle`` times by
    the (mirrored) return map ``S P``; a state that settled onto a fixed point of
    ``(S P)^n`` (to ``tol``, :func:`settled_start`) is solved as a period-one gait
    (``n = 1``), a two-half-stride orbit without the mirror over the word of its
    two returns (``n = 2``), or the ``n``-half-stride orbit of
    :func:`~edubot_opt.orbit.periodic.solve_period_n` (``n >= 3``: closing with
    ``S^n``, the symmetry for odd ``n``). States that settle onto an orbit already
    found at this value (any of its ``n`` touchdowns within 1e-3) are not solved
    again.

    Parameters
    ----------
    system
        A model with a section.
    grid
        Section chart states to start from, or ``grid(params)`` giving them.
    settle
        Returns simulated before the test.
    energy_of
        ``energy_of(params)``: the energy of a gait posed at fixed energy (conservative
        models), else ``None``.
    tol
        Max-norm distance of settled iterates.
    max_period
        Longest period (half-strides) tested for.
    """
    from edubot_opt.core.errors import NoReturnError
    from edubot_opt.orbit.gaits import solve_gait
    from edubot_opt.orbit.periodic import solve_period_n
    from edubot_opt.orbit.transcription import TranscriptionOptions
    from edubot_opt.sim.returnmap import ReturnMap
    from edubot_opt.sim.simulate import SimOptions

    check_range("settling_provider", "max_period", max_period, 1, 64, integer=True)
    sim = SimOptions(rtol=1e-9, atol=1e-11, t_max=5.0)

    def seeds(params):
        energy = energy_of(params) if energy_of is not None else None
        starts = grid(params) if callable(grid) else grid
        rm = ReturnMap(system, params, options=sim)
        # (period, start, the touchdowns of the last period)
        found: list[tuple[int, np.ndarray, np.ndarray]] = []
        for q in (np.asarray(s, float) for s in starts):
            it = rm.iterate(q, settle)
            if len(it) < settle + 1 or not np.all(np.isfinite(it[-1])):
                continue  # no return: fell, rolled over or came to rest
            got = settled_start(it, tol, max_period)
            if got is None:
                continue
            period, start = got
            if any(k == period and np.min(np.max(np.abs(zs - it[-1]), axis=1)) < 1e-3
                   for k, _, zs in found):
                continue
            found.append((period, start if period > 2 else it[-1], it[len(it) - period:]))
        out = []
        for period, q, _ in found:
            try:
                if period == 1:
                    out.append(solve_gait(system, params, q, energy=energy))
                    continue
                if period > 2:
                    out.append(solve_period_n(system, params, q, period, energy=energy))
                    continue
                # over two half-strides without the mirror: the word of two returns
                plain = ReturnMap(system, params, mirrored=False, options=sim)
                word = plain.evaluate(q, crossings=2).events
                out.append(solve_gait(system, params, q, sequence=word, energy=energy,
                                      transcription=TranscriptionOptions(closing="periodic")))
            except (ModelError, NoReturnError):
                continue
        return out

    # the longest period is part of the name: a diagram file resumed with a longer one calls
    # the provider again (its seeded calls name the old one)
    return SeedProvider(f"settle{settle}" if max_period <= 2 else f"settle{settle}p{max_period}",
                        seeds)


@dataclass(frozen=True)
class DiagramOptions:
    """Settings of :func:`collect_diagram`.

    Attributes
    ----------
    samples
        Number of parameter values (evenly spread over the range, ends included;
        the end ``hi`` for 1) at which providers without their own values are called.
    continuation
        Options of every continued half.
    switch
        Switch to the period-two branch at every period doubling.
    max_period
        Largest period (half-strides) of a branch born at a period doubling: the
        doublings of a family of period ``n`` are switched while ``2 n <= max_period``.
    max_branches
        Largest number of families.
    merge_tol
        Two orbits at the same parameter value are the same when their touchdown
        states (or mirrors) differ by at most ``merge_tol`` (max norm). Points are
        solved to ``max_error = 1e-9`` (their distance from an adaptive
        simulation), so two solutions of one orbit agree to ~1e-9 divided by the
        distance ``1 - |multiplier|`` of the map from singular; 1e-6 leaves three
        digits of margin and stays far below the distance between distinct orbits
        anywhere but within (1e-6)^2 in the parameter of a fold.
    """

    samples: int = 3
    continuation: ContinuationOptions = field(default_factory=ContinuationOptions)
    switch: bool = True
    max_period: int = 2
    max_branches: int = 20
    merge_tol: float = 1e-6

    def __post_init__(self) -> None:
        o = "DiagramOptions"
        check_range(o, "samples", self.samples, 1, 1000, integer=True)
        check_range(o, "max_period", self.max_period, 1, 64, integer=True)
        check_range(o, "max_branches", self.max_branches, 1, 10**4, integer=True)
        check_range(o, "merge_tol", self.merge_tol, 0.0, lower_strict=True)


class DiagramStatus(str, Enum):
    """How :func:`collect_diagram` ended."""

    RUNNING = "running"  #: being collected (a file written mid-run says so)
    COMPLETED = "completed"  #: every family was followed to a regular end
    INCOMPLETE = "incomplete"  #: some half stalled or is not resolved (see its message)
    NO_GAIT = "no_gait"  #: no provider gave a gait
    MAX_BRANCHES = "max_branches"  #: ``max_branches`` families; seeds were left over
    INTERRUPTED = "interrupted"  #: stopped by the user

    def __str__(self) -> str:
        return self.value


@dataclass
class DiagramBranch:
    """One gait family: the two halves continued from its seed.

    ``halves`` are the half towards ``lo`` and the one towards ``hi`` (either
    may be absent when the seed sits on that end); both start at the seed.
    ``origin`` says where the seed came from, ``merged`` lists the seeds found
    to be this orbit (with their distance), ``parent`` the family whose period
    doubling gave it.
    """

    id: int
    seed_key: str
    seed_param: float
    period: int
    origin: str
    halves: dict[str, Branch] = field(default_factory=dict)
    parent: int | None = None
    merged: list[dict] = field(default_factory=list)

    @property
    def points(self) -> list[BranchPoint]:
        """Points along the family from its ``lo`` end to its ``hi`` end (the seed once)."""
        down = self.halves.get("down")
        up = self.halves.get("up")
        pts = list(reversed(down.points)) if down is not None else []
        if up is not None:
            pts += up.points[1:] if pts else up.points
        return pts

    @property
    def special_points(self) -> list[SpecialPoint]:
        return [s for h in self.halves.values() for s in h.special_points]

    @property
    def words(self) -> list[tuple[str, ...]]:
        """The event words along the family, in order, each once per run."""
        out: list[tuple[str, ...]] = []
        for p in self.points:
            if not out or out[-1] != tuple(p.sequence):
                out.append(tuple(p.sequence))
        return out

    @property
    def stability(self) -> list[dict]:
        return stability_segments(self.points)

    def jumps(self, tol: float = JUMP_TOL) -> list[dict]:
        """Sequence changes where the touchdown state jumps (the re-posed orbit is another one).

        At a sequence change of one family the orbit, and so its touchdown, is
        continuous: the first point in the new word lies a fraction of a step
        beyond the located point. A difference above ``tol`` (max norm) flags
        that the re-posing landed on a different orbit; the family is then two
        families joined there.
        """
        out = []
        for half in self.halves.values():
            for sp in half.special_points:
                new = sp.info.get("new_sequence")
                if sp.type != "sequence_change" or not sp.info.get("continued") or \
                        sp.point is None:
                    continue
                after = [p for p in half.points if list(p.sequence) == list(new)]
                if not after:
                    continue
                nxt = min(after, key=lambda p, mu=sp.param: abs(p.param - mu))
                d = float(np.max(np.abs(nxt.z0 - sp.point.z0)))
                if d > tol:
                    out.append({"param": float(sp.param), "distance": d,
                                "old_sequence": list(sp.info.get("old_sequence") or []),
                                "new_sequence": list(new), "next_param": float(nxt.param)})
        return out

    @property
    def finished(self) -> bool:
        return all(h.status in _FINISHED for h in self.halves.values())

    @property
    def success(self) -> bool:
        return all(h.success for h in self.halves.values())

    @property
    def status(self) -> BranchStatus:
        """The first irregular end of a half, else that of the ``up`` half."""
        for h in self.halves.values():
            if not h.success:
                return h.status
        return (self.halves.get("up") or self.halves["down"]).status

    @property
    def message(self) -> str:
        return "; ".join(f"{d}: {h.message}" for d, h in self.halves.items())

    @property
    def label(self) -> str:
        """Word (the first one, ``+`` when it changes) and period, for plots."""
        words = self.words
        head = " ".join(words[0]) if words else "?"
        more = f" (+{len(words) - 1} words)" if len(words) > 1 else ""
        return f"#{self.id} P{self.period}: {head}{more}"


@dataclass
class Diagram:
    """Every family found over ``[lo, hi]`` in ``param``.

    ``seeds`` logs every seed (key, parameter value, outcome: the family it
    started or joined, or why it was skipped); ``seeded`` lists the
    ``provider@value`` calls whose seeds were all used (a resumed diagram does
    not call them again); ``searches`` the outcome of every :class:`PointSearch`.
    """

    model: str
    param: str
    lo: float
    hi: float
    params: dict[str, float]
    options: DiagramOptions
    branches: list[DiagramBranch] = field(default_factory=list)
    seeds: list[dict] = field(default_factory=list)
    seeded: list[str] = field(default_factory=list)
    #: the outcome of every :class:`PointSearch` (found orbits with the families they meet,
    #: or the evidence why none exists)
    searches: list[dict] = field(default_factory=list)
    status: DiagramStatus = DiagramStatus.RUNNING
    message: str = ""
    elapsed: float = 0.0
    #: what a diagram read from a file keeps of it (the model record)
    stored: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def success(self) -> bool:
        return self.status in (DiagramStatus.COMPLETED, DiagramStatus.MAX_BRANCHES)

    def seed_log(self, key: str) -> dict | None:
        return next((s for s in self.seeds if s["key"] == key), None)

    def branch(self, id: int) -> DiagramBranch:
        """The family with id ``id``."""
        return next(f for f in self.branches if f.id == id)


# ------------------------------------------------------------ orbit geometry
def orbit_period(sol: GaitSolution) -> int:
    """Period of an orbit in half-strides: its section crossings (the closing one included)."""
    sec = sol.system.require_section()
    return max(1, sum(1 for tr in sol.bvp.schedule.transitions[1:]
                      if (tr.source, tr.name) in sec.transitions))


def touchdowns(sol: GaitSolution) -> list[np.ndarray]:
    """Touchdown states of the orbit in the section frame: ``z0`` and every mid-orbit
    crossing mapped by the symmetry (a period-two orbit can start at either)."""
    system = sol.system
    sec = system.require_section()
    out = [np.asarray(sol.z0, float)]
    sch = sol.bvp.schedule
    mids = [j for j, tr in enumerate(sch.transitions[1:-1], start=1)
            if (tr.source, tr.name) in sec.transitions]
    if not mids:
        return out
    P = sol.bvp.nlp_params(sol.params, sol.energy if sol.bvp.energy else None)
    ends = np.asarray(sol.bvp.ends(sol.w, P)).T
    sym = system.function("symmetry") if sec.symmetry is not None else None
    for j in mids:
        x = ends[j - 1]
        if sym is not None and sec.symmetry.mode_map.get(sch.transitions[j].source) == \
                sec.pre_mode and sch.transitions[j].source != sec.pre_mode:
            x = np.asarray(sym(x, sol.params)).ravel()
        out.append(np.asarray(x, float).ravel())
    return out


def orbit_distance(a: Sequence[np.ndarray], b: Sequence[np.ndarray], system: HybridSystem,
                   params) -> float:
    """Smallest max-norm distance between touchdowns ``a`` and ``b``, each also mirrored.

    ``S z`` is compared both ways (``|S a - b|`` and ``|a - S b|``): for EduBot
    ``S`` is an involution, for the ball on the table it shifts the phase by
    one period, so either representative of the same orbit matches.
    """
    sec = system.require_section()
    sym = system.function("symmetry") if sec.symmetry is not None else None

    def mirrored(z):
        return np.asarray(sym(z, params)).ravel() if sym is not None else z

    best = math.inf
    for za in a:
        for zb in b:
            best = min(best, float(np.max(np.abs(za - zb))),
                       float(np.max(np.abs(mirrored(za) - zb))),
                       float(np.max(np.abs(za - mirrored(zb)))))
    return best


def stability_segments(points: Sequence[BranchPoint]) -> list[dict]:
    """Runs of consecutive points of equal stability: ``{"from", "to", "stable", "points"}``."""
    out: list[dict] = []
    for p in points:
        if out and out[-1]["stable"] == bool(p.stable):
            out[-1]["to"] = float(p.param)
            out[-1]["points"] += 1
        else:
            out.append({"from": float(p.param), "to": float(p.param), "stable": bool(p.stable),
                        "points": 1})
    return out


# ------------------------------------------------------------ the collection
class _Stop(Exception):
    """Raised from ``on_point`` to end a half (left the range, joined a family)."""

    def __init__(self, reason: str, info: dict, message: str) -> None:
        super().__init__(message)
        self.reason, self.info, self.message = reason, info, message


@dataclass
class _Context:
    system: HybridSystem
    param: str
    index: int
    lo: float
    hi: float
    options: DiagramOptions
    diagram: Diagram
    progress: Callable[[str], None] | None
    on_change: Callable[[Diagram], None] | None


def _params_at(ctx: _Context, base: Mapping[str, float], value: float) -> dict[str, float]:
    out = dict(base)
    if ctx.param != "energy":
        out[ctx.param] = float(value)
    return out


def _solve_at(ctx: _Context, pt: BranchPoint, mu: float) -> GaitSolution | None:
    """The family of ``pt`` re-solved at ``mu`` from ``pt``'s decision vector."""
    sol = pt.solution
    if sol is None or sol.solver is None or pt.w is None:
        return None
    p = np.array(sol.params, float)
    energy = sol.energy
    if ctx.param == "energy":
        energy = mu
    else:
        p[ctx.index] = mu
    try:
        new = sol.solver.solve(p, pt.w, energy=energy, verify=False)
    except EdubotOptError:
        return None
    return new if new.converged else None


def _match(ctx: _Context, sol: GaitSolution, mu: float, skip: Branch | None) -> dict | None:
    """The family (other than the half ``skip``) that ``sol`` at ``mu`` belongs to, if any.

    Each half is bracketed at ``mu``; a linear interpolation between the
    bracketing points pre-selects (its error is below the change between them),
    then the family is re-solved at ``mu`` from the nearer point and compared to
    ``merge_tol``. A half loaded from a file carries no solutions: there the
    interpolation decides (``how = 'interpolated'``).
    """
    tol = ctx.options.merge_tol
    mine = touchdowns(sol)
    p = sol.params
    for fam in ctx.diagram.branches:
        for half in fam.halves.values():
            if half is skip:
                continue
            pts = half.points
            for i in range(len(pts) - 1):
                a, b = pts[i], pts[i + 1]
                if (a.param - mu) * (b.param - mu) > 0:
                    continue
                span = b.param - a.param
                f = 0.5 if span == 0 else (mu - a.param) / span
                z = (1 - f) * a.z0 + f * b.z0
                bound = float(np.max(np.abs(b.z0 - a.z0)))
                d0 = orbit_distance(mine, [z], sol.system, p)
                if d0 > bound + tol:
                    continue
                near = a if abs(a.param - mu) <= abs(b.param - mu) else b
                other = _solve_at(ctx, near, mu)
                if other is None:
                    if near.solution is None and d0 <= tol + 0.5 * bound:
                        return {"branch": fam.id, "distance": d0, "how": "interpolated"}
                    continue
                d = orbit_distance(mine, touchdowns(other), sol.system, p)
                if d <= tol:
                    return {"branch": fam.id, "distance": d, "how": "re-solved"}
    return None


def _end(branch: Branch, stop: _Stop) -> None:
    branch.status = BranchStatus.COMPLETED
    branch.message = stop.message
    branch.special_points.append(SpecialPoint("end", branch.points[-1].param,
                                              branch.points[-1],
                                              {"reason": stop.reason, **stop.info}))


def _on_point(ctx: _Context, fam: DiagramBranch, holder: dict):
    lo, hi = ctx.lo, ctx.hi
    eps = ctx.options.continuation.locate_tol

    def check(branch: Branch) -> None:
        holder["branch"] = branch
        pt = branch.points[-1]
        if ctx.progress is not None:
            ctx.progress(f"branch {fam.id}: {ctx.param} = {pt.param:.8g}")
        if not lo - eps <= pt.param <= hi + eps:
            raise _Stop("range", {}, f"left the range [{lo:g}, {hi:g}] at {ctx.param} = "
                                     f"{pt.param:.10g}")
        if pt.solution is not None and len(branch.points) > 1:
            m = _match(ctx, pt.solution, pt.param, branch)
            if m is not None:
                # its own other half: the family is a closed loop
                whom = (f"branch {m['branch']}" if m["branch"] != fam.id
                        else "its other half (a closed loop)")
                raise _Stop("joins", m, f"joins {whom} at {ctx.param} = {pt.param:.10g} "
                                        f"(touchdowns {m['distance']:.2g} apart, {m['how']})")

    return check


def _run_half(ctx: _Context, fam: DiagramBranch, direction: str, start: GaitSolution | None,
              resume: Callable | None) -> None:
    """Continue (or resume) one half of ``fam`` towards its end of the range."""
    to = ctx.hi if direction == "up" else ctx.lo
    holder: dict = {}
    check = _on_point(ctx, fam, holder)
    opt = ctx.options.continuation
    old = fam.halves.get(direction)
    try:
        if old is not None and old.points:
            if resume is None:
                raise ModelError("resuming a half needs a resume function")
            old.status = BranchStatus.RUNNING
            br = resume(old, to, opt, check)
        else:
            br = continue_gait(start, ctx.param, to=to, options=opt, on_point=check)
    except _Stop as stop:
        br = holder["branch"]
        _end(br, stop)
    except EdubotOptError as exc:
        # a numerical corner of one half (no guess on a finer mesh, say) ends that half, not
        # the whole collection: it is kept as stalled, with the error as its message
        br = holder.get("branch") or old
        if br is None or not br.points:
            raise
        br.status = BranchStatus.STALLED
        br.message = f"stopped by an error after {len(br.points)} points: " + " ".join(
            str(exc).split())
    except KeyboardInterrupt:
        br = holder.get("branch") or old
        if br is not None:
            br.status, br.message = BranchStatus.INTERRUPTED, "interrupted by the user"
            fam.halves[direction] = br
        raise
    fam.halves[direction] = br
    if ctx.on_change is not None:
        ctx.on_change(ctx.diagram)


def _log(ctx: _Context, key: str, mu: float, outcome: str, **info) -> None:
    d = ctx.diagram
    rec = d.seed_log(key)
    if rec is None:
        d.seeds.append({"key": key, "param": float(mu), "outcome": outcome, **info})
    else:
        rec.update({"outcome": outcome, **info})


def _new_family(ctx: _Context, key: str, sol: GaitSolution, mu: float, origin: str,
                parent: int | None, resume) -> DiagramBranch | None:
    """Start a family at seed ``sol`` (unless it is one already found) and continue it."""
    d = ctx.diagram
    m = _match(ctx, sol, mu, None)
    if m is not None:
        d.branch(m["branch"]).merged.append({"key": key, "param": float(mu), **m})
        _log(ctx, key, mu, "duplicate", branch=m["branch"], distance=m["distance"])
        return None
    if len(d.branches) >= ctx.options.max_branches:
        _log(ctx, key, mu, "skipped", reason="max_branches")
        d.status = DiagramStatus.MAX_BRANCHES
        return None
    new_id = max((f.id for f in d.branches), default=0) + 1
    fam = DiagramBranch(new_id, key, float(mu), orbit_period(sol), origin, parent=parent)
    d.branches.append(fam)
    _log(ctx, key, mu, "branch", branch=fam.id)
    eps = ctx.options.continuation.locate_tol
    for direction, end in (("up", ctx.hi), ("down", ctx.lo)):
        if abs(end - mu) > eps:
            _run_half(ctx, fam, direction, sol, resume)
    if not fam.halves:  # lo == hi: a family of one point
        fam.halves["up"] = continue_gait(sol, ctx.param, to=mu, options=ctx.options.continuation)
    return fam


def _switch(ctx: _Context, fam: DiagramBranch, resume) -> None:
    """Period-two seeds at the period doublings of ``fam``."""
    # the branch born at a period doubling has twice the period
    if not ctx.options.switch or 2 * fam.period > ctx.options.max_period:
        return
    k = 0
    for half in list(fam.halves.values()):
        for sp in half.special_points:
            if sp.type != "period_doubling":
                continue
            k += 1
            key = f"pd:{fam.seed_key}#{k}"
            if ctx.diagram.seed_log(key) is not None:
                continue
            if sp.point is None or sp.point.solution is None:
                _log(ctx, key, sp.param, "skipped", reason="the period doubling carries no "
                     "solution (loaded from a file)")
                continue
            try:
                sw = switch_period_doubling(half, sp)
            except EdubotOptError as exc:
                _log(ctx, key, sp.param, "failed", reason=" ".join(str(exc).split()))
                continue
            if not sw.success:
                _log(ctx, key, sp.param, "failed", reason=sw.message)
                continue
            if not ctx.lo <= sw.param <= ctx.hi:
                _log(ctx, key, sw.param, "skipped", reason="outside the range")
                continue
            new = _new_family(ctx, key, sw.solution, sw.param,
                              f"period doubling of branch {fam.id} at {ctx.param} = "
                              f"{sp.param:.10g}", fam.id, resume)
            if new is not None:
                _switch(ctx, new, resume)


def _seed_branch(half: Branch, to: float) -> Branch:
    """A branch holding only the seed (first point) of ``half``, to continue towards ``to``."""
    seed = replace(half.points[0], tangent=None, solution=half.points[0].solution)
    return Branch(half.model, half.param, dict(half.params), half.options, points=[seed],
                  target=to, energy=half.energy, transcription=dict(half.transcription),
                  stored=half.stored)


def _resume_families(ctx: _Context, resume) -> None:
    """Finish what a previous (interrupted) run left: unfinished or unstarted halves."""
    d = ctx.diagram
    gone = [f for f in d.branches if not f.halves]  # interrupted before its first point
    for fam in gone:
        d.branches.remove(fam)
        d.seeds = [s for s in d.seeds if s["key"] != fam.seed_key]
        call = fam.seed_key.rpartition("#")[0]
        d.seeded = [c for c in d.seeded if c != call]
    eps = ctx.options.continuation.locate_tol
    for fam in list(d.branches):
        for direction, end in (("up", ctx.hi), ("down", ctx.lo)):
            half = fam.halves.get(direction)
            if half is None and abs(end - fam.seed_param) > eps:
                other = next(iter(fam.halves.values()))
                fam.halves[direction] = _seed_branch(other, end)
                half = fam.halves[direction]
                half.status = BranchStatus.RUNNING
            if half is not None and half.status not in _FINISHED:
                _run_half(ctx, fam, direction, None, resume)


def meeting_families(d: Diagram, system: HybridSystem, value: float,
                     touchdowns: Sequence[np.ndarray], tol: float) -> list[dict]:
    """The families at ``value`` and their distance from an orbit with ``touchdowns``.

    Each family whose points bracket ``value`` (or have a point within the
    locating tolerance of it) is compared at ``value`` (its touchdown
    interpolated between the bracketing points; :func:`orbit_distance`, so
    the mirror image counts too). ``meets`` is true where the distance is
    within ``tol`` plus the interpolation's error bound (the change between
    the bracketing points; zero at a point on the value). Nearest first.
    """
    eps = d.options.continuation.locate_tol
    p = system.param_vector(d.params | {d.param: float(value)})
    out = []
    for fam in d.branches:
        pts = fam.points
        best = None
        for i, a in enumerate(pts):
            if abs(a.param - value) <= eps:
                cand = (orbit_distance(touchdowns, [a.z0], system, p), 0.0, a.param)
            elif i + 1 < len(pts) and (a.param - value) * (pts[i + 1].param - value) < 0:
                b = pts[i + 1]
                f = (value - a.param) / (b.param - a.param)
                z = (1 - f) * a.z0 + f * b.z0
                cand = (orbit_distance(touchdowns, [z], system, p),
                        float(np.max(np.abs(b.z0 - a.z0))),
                        a.param if abs(a.param - value) <= abs(b.param - value) else b.param)
            else:
                continue
            if best is None or cand[0] < best[0]:
                best = cand
        if best is not None:
            out.append({"branch": fam.id, "label": fam.label, "distance": best[0],
                        "bound": best[1], "nearest_param": float(best[2]),
                        "meets": bool(best[0] <= tol + best[1])})
    return sorted(out, key=lambda r: r["distance"])


def _point_search(ctx: _Context, base: Mapping[str, float], search: PointSearch) -> None:
    """Run ``search`` once (a resumed diagram keeps its record) and record the outcome."""
    d = ctx.diagram
    key = f"{search.name}@{search.value:.12g}"
    if any(r.get("key") == key for r in d.searches):
        return
    rec: dict = {"key": key, "name": search.name, "param": float(search.value),
                 "what": search.what}
    eps = ctx.options.continuation.locate_tol
    if not ctx.lo - eps <= search.value <= ctx.hi + eps:
        orbit = PointOrbit(SearchStatus.SKIPPED, f"{ctx.param} = {search.value:g} lies outside "
                           f"the range [{ctx.lo:g}, {ctx.hi:g}]")
    else:
        try:
            orbit = search.search(_params_at(ctx, base, search.value))
        except EdubotOptError as exc:
            orbit = PointOrbit(SearchStatus.FAILED, " ".join(str(exc).split()))
    # the search's own outcome over the orbit record's (a solver's status and message)
    rec.update(orbit.record)
    rec.update(status=orbit.status.value, success=orbit.success, message=orbit.message,
               stable=orbit.stable)
    if orbit.success and orbit.touchdowns:
        rec["touchdown"] = {n: float(v) for n, v in zip(ctx.system.state_names,
                                                        orbit.touchdowns[0], strict=True)}
        rec["families"] = meeting_families(d, ctx.system, search.value, orbit.touchdowns,
                                           ctx.options.merge_tol)
    d.searches.append(rec)
    if ctx.on_change is not None:
        ctx.on_change(d)


def sample_values(lo: float, hi: float, n: int) -> list[float]:
    """``n`` values evenly spread over ``[lo, hi]``, ends included (``hi`` for ``n = 1``).

    ``hi`` is always one of them: a study towards a limit (EduBot's ``k1 -> k2``)
    asks its question there, and the gaits that exist only near it are found
    there by settling and continued back.
    """
    if n == 1:
        return [float(hi)]
    return [float(v) for v in np.linspace(lo, hi, n)]


def collect_diagram(
    system: HybridSystem,
    params: Mapping[str, float],
    param: str,
    lo: float,
    hi: float,
    providers: Sequence[SeedProvider],
    options: DiagramOptions | None = None,
    extra: Sequence[tuple[str, GaitSolution]] = (),
    searches: Sequence[PointSearch] = (),
    previous: Diagram | None = None,
    resume: Callable[[Branch, float, ContinuationOptions, Callable], Branch] | None = None,
    progress: Callable[[str], None] | None = None,
    on_change: Callable[[Diagram], None] | None = None,
) -> Diagram:
    """Collect every gait family the providers lead to over ``param`` in ``[lo, hi]``.

    Parameters
    ----------
    system, params
        The model and its parameter values (``param``'s value is replaced by the
        seeds' values).
    param
        The continuation parameter (a model parameter name).
    lo, hi
        The range, ``lo < hi`` (``lo == hi`` is allowed: a diagram at one value).
    providers
        Seed providers, called in order.
    options
        :class:`DiagramOptions`.
    extra
        ``(name, solution)`` seeds given directly (the hook for orbits found by
        other searches); their value is the solution's.
    searches
        :class:`PointSearch` objects: orbits that exist at one value only (e.g.
        a symmetric hop at ``k1 = k2``), searched after the families are
        collected and recorded in :attr:`Diagram.searches` with the families
        they meet (:func:`meeting_families`).
    previous
        A diagram of the same study (loaded from a file): its finished families
        are kept, unfinished halves resumed with ``resume``, seeds already used
        and provider calls already made are not repeated.
    resume
        ``resume(branch, to, options, on_point) -> Branch`` continues a loaded
        half from its last point (the CLI passes
        :func:`edubot_opt.io.persistence.resume_branch`).
    progress
        Called with a line of text after every point.
    on_change
        Called with the diagram after every finished half (e.g. to save it).

    Returns
    -------
    Diagram
    """
    options = options or DiagramOptions()
    if param == "energy":
        raise ModelError("the diagram continues in a model parameter, not in 'energy'")
    index = system.parameter_names.index(system.parameter(param).name)
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ModelError(f"the range [{lo!r}, {hi!r}] of {param} is empty or not finite")
    t0 = time.perf_counter()
    base = system.param_dict(system.param_vector(params))
    if previous is not None:
        d = previous
        if (d.param, d.lo, d.hi) != (param, lo, hi) or d.model != system.name:
            raise ModelError(f"the stored diagram is over {d.param} in [{d.lo:g}, {d.hi:g}] of "
                             f"{d.model}, not {param} in [{lo:g}, {hi:g}] of {system.name}")
        d.options = options
        d.status, d.message = DiagramStatus.RUNNING, ""
    else:
        d = Diagram(system.name, param, float(lo), float(hi), base, options)
    ctx = _Context(system, param, index, float(lo), float(hi), options, d, progress, on_change)
    elapsed0 = d.elapsed
    try:
        _resume_families(ctx, resume)
        for fam in list(d.branches):
            _switch(ctx, fam, resume)
        values = sample_values(lo, hi, options.samples)
        for prov in providers:
            for mu in (prov.values if prov.values is not None else values):
                call = f"{prov.name}@{mu:.12g}"
                if call in d.seeded:
                    continue
                try:
                    sols = list(prov.seeds(_params_at(ctx, base, mu)))
                except EdubotOptError as exc:
                    _log(ctx, f"{call}#0", mu, "failed", reason=" ".join(str(exc).split()))
                    sols = []
                for i, sol in enumerate(sols, 1):
                    key = f"{call}#{i}"
                    if d.seed_log(key) is not None:
                        continue
                    if not sol.success:
                        _log(ctx, key, mu, "failed", reason=" ".join(sol.message.split()))
                        continue
                    fam = _new_family(ctx, key, sol, mu, f"{prov.name} at {param} = {mu:.10g}",
                                      None, resume)
                    if fam is not None:
                        _switch(ctx, fam, resume)
                d.seeded.append(call)
                if on_change is not None:
                    on_change(d)
        for i, (name, sol) in enumerate(extra, 1):
            key = f"extra:{name}#{i}"
            if d.seed_log(key) is not None or not sol.success:
                continue
            mu = float(sol.params[index])
            if not lo <= mu <= hi:
                _log(ctx, key, mu, "skipped", reason="outside the range")
                continue
            fam = _new_family(ctx, key, sol, mu, f"extra seed {name}", None, resume)
            if fam is not None:
                _switch(ctx, fam, resume)
        for search in searches:
            _point_search(ctx, base, search)
    except KeyboardInterrupt:
        d.status, d.message = DiagramStatus.INTERRUPTED, "interrupted by the user"
        d.elapsed = elapsed0 + time.perf_counter() - t0
        if on_change is not None:  # keep what was computed (the interrupted half too)
            on_change(d)
        raise
    d.elapsed = elapsed0 + time.perf_counter() - t0
    _finish(d)
    return d


def _finish(d: Diagram) -> None:
    n = len(d.branches)
    bad = [f for f in d.branches if not f.success]
    if n == 0:
        d.status = DiagramStatus.NO_GAIT
        d.message = "no provider gave a gait over the range"
    elif bad:
        d.status = DiagramStatus.INCOMPLETE
        d.message = (f"{n} branches; {len(bad)} did not end regularly: "
                     + "; ".join(f"branch {f.id} {f.status}" for f in bad))
    elif d.status is DiagramStatus.MAX_BRANCHES:
        d.message = f"{n} branches (max_branches reached; seeds left over)"
    else:
        d.status = DiagramStatus.COMPLETED
        d.message = f"{n} branches, every one followed to a regular end"

