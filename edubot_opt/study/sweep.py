"""Parameter sweeps: a gait solved at every point of a grid of model parameters.

:func:`run_sweep` answers "where in ``(a, b)`` does this gait exist, and where is
it stable?" for any model whose workers can rebuild it (``system.info['family']``
with a factory registered by :func:`~edubot_opt.io.persistence.register_model_factory`).
Each grid point gets the gait's touchdown state, its multipliers, admissibility,
spectral radius, orbit maxima (``max |state|``, the largest roll with
``roll_state``) and a status with its reason (:class:`Status`).

How the grid is explored
------------------------
Gaits are found along their connected regions, in *fronts*:

* the start point (the grid point nearest the base parameters, and any
  ``starts``) is solved from scratch by the problem's :class:`GaitSpec`
  (a named gait finder such as ``edubot_gait``, or a section state);
* every later point is warm-started from the decision vector of an already
  converged neighbour (one grid step along one axis), with the neighbour's
  cached :class:`~edubot_opt.orbit.solve.GaitSolver`; if Newton does not converge
  in one grid step, the neighbour's parameters are walked to the point's in
  ``substeps`` natural-parameter steps; if that fails too, the BVP is re-posed
  in the event words the gait may have changed to (simulated from the nearest
  section state, or the old word with the offending events reordered, as at a
  sequence change of a continuation), and the next neighbour is tried;
* a point belongs to front ``k + 1`` when its nearest converged neighbours are
  of front ``k``; only those seed it, in order of their flat grid index. The
  seeds therefore never depend on which worker finished first: every backend
  and every worker count give the same numbers, and a resumed sweep continues
  exactly as the uninterrupted one would have;
* a point that was only tried from scratch (a start or restart point) and
  failed stays open to seeds from converged neighbours: the named seed's
  failure is not the last word where a region reaches the point;
* when no front is left and nothing has converged yet (the start failed), the
  points of a coarse lattice (every ``restart_stride``-th index along each
  axis) are solved from scratch; with ``islands`` this is done whenever the
  found regions are exhausted, which finds regions not connected to the first.
  Points still unreached at the end were never tried: they are recorded as
  ``not_reached`` (not ``no_gait``) with that reason.

A point whose solver raised, or whose worker process died every time it was
given the point (a lost task is first solved again in a fresh pool), is
``failed`` with the reason; a sweep is complete only when no point is pending
or failed, and a later run with the same file tries failed and unreached
points again.

The points are dispatched as data flows, not front by front: a point goes to a
worker the moment its front and seeds are final, i.e. when no neighbour still
being solved, or still open, can converge in an earlier front (a bound on that
front is the shortest path from a converged or running point through open
points). No worker waits for the slowest point of a front (a border point
trying sub-steps and re-posed words can take a hundred times a converged
one), yet every point gets the seeds the front-by-front order gives it. The
workers are in-process (``serial``), a local pool (``processes``, the default,
one process per core) or a Dask distributed cluster (``dask``,
``dask.distributed.Client(address)``). Tasks carry only parameter vectors and
seeds (decision vectors, event words, shooting nodes); a worker rebuilds the
model from its description once and caches one solver per event word and mesh,
and a point goes to the worker that solved its seed when that worker is free
(the solvers of the seed's word and of the words re-posed near it are built
there: a solver takes longer to build than most points take to solve).

Output
------
The result is an :class:`xarray.Dataset` (dimensions: the swept parameters),
saved as netCDF3 (``engine='scipy'``, no binary dependency) and written
atomically at checkpoints and at the end. A sweep writing to an existing file
skips every point the file already holds (and refuses a file of another
model, gait, grid or settings), so an interrupted sweep resumes where it
stopped and recomputes nothing. The file carries the SHA-256 of its content,
verified on load with its structure and values (an edited or damaged file is
refused, naming the variable), and ``OUT.lock`` stops a second process from
writing the same file while a sweep runs. SIGINT and SIGTERM (through
:mod:`edubot_opt.core.signals`) save every finished point before the sweep
stops; pool workers ignore Ctrl-C (their parent handles it) and die with it.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import inspect
import io
import json
import math
import os
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from enum import Enum, IntEnum
from pathlib import Path

import numpy as np

from edubot_opt.core import kernels, signals
from edubot_opt.core.errors import (
    GaitNotFoundError,
    ModelError,
    NoReturnError,
    OptionError,
    ParameterError,
    PersistenceError,
)
from edubot_opt.core.files import write_atomic
from edubot_opt.core.jsonio import to_jsonable
from edubot_opt.core.options import check_choice, check_range
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.model.presets import get_preset
from edubot_opt.orbit.solve import GaitSolution, SolveOptions
from edubot_opt.orbit.transcription import TranscriptionOptions

__all__ = [
    "Status", "SweepStatus", "GridAxis", "Tie", "GaitSpec", "SweepProblem", "SweepOptions",
    "SweepProgress", "PointOutcome", "SweepResult", "SweepMismatchError", "run_sweep", "load_sweep",
    "save_sweep", "parse_grid", "parse_tie", "SweepLockedError", "SCHEMA", "SCHEMA_VERSION",
]

SCHEMA = "edubot_opt.study.sweep"
SCHEMA_VERSION = 2
#: longest reason stored per point (netCDF3 stores strings as fixed-width characters)
MESSAGE_CHARS = 600
#: ``seed_from`` of points solved from scratch / never seeded
SEED_SCRATCH, SEED_NONE = -1, -2


class Status(IntEnum):
    """Outcome of one grid point (stored as an integer, ``status`` in the dataset)."""

    #: not computed yet (an interrupted or limited sweep)
    PENDING = 0
    #: converged and admissible: the gait exists here
    CONVERGED = 1
    #: a BVP solution was found but the orbit is inadmissible (the reason says why)
    INADMISSIBLE = 2
    #: no attempt converged, or no converged region reaches the point
    NO_GAIT = 3
    #: the solver raised an error or the worker solving the point was lost (the reason
    #: names it); not a finding: a later run with the same file tries the point again
    FAILED = 4
    #: never attempted: no converged neighbour reaches the point and no restart was tried
    #: there (the found regions do not extend here); reconsidered by a later run
    NOT_REACHED = 5

    @property
    def label(self) -> str:
        return self.name.lower()

    @property
    def definitive(self) -> bool:
        """Whether the point has its final result (``pending`` and ``failed`` have not)."""
        return self not in (Status.PENDING, Status.FAILED)


class SweepStatus(str, Enum):
    """How a :func:`run_sweep` call ended."""

    COMPLETE = "complete"  #: every grid point has a definitive result
    PARTIAL = "partial"  #: stopped at ``max_points`` (run again with the same file to go on)
    #: every point was tried but some failed (solver errors, lost workers): run again with
    #: the same file to re-attempt them
    FAILED = "failed"


class SweepMismatchError(PersistenceError):
    """An existing sweep file belongs to another model, gait, grid or settings."""


# ====================================================================== grid
@dataclass(frozen=True)
class GridAxis:
    """One swept parameter and its values.

    Attributes
    ----------
    name
        A model parameter (or ``'energy'`` for a BVP posed at fixed energy).
    values
        Strictly monotonic, finite values.
    """

    name: str
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or self.name != self.name.strip():
            raise OptionError(f"GridAxis.name = {self.name!r} is invalid: must be a parameter "
                              "name")
        try:
            vals = tuple(float(v) for v in self.values)
        except (TypeError, ValueError):
            raise OptionError(f"GridAxis {self.name}: values {self.values!r} are not numbers"
                              ) from None
        if not vals:
            raise OptionError(f"GridAxis {self.name}: no values")
        if not all(math.isfinite(v) for v in vals):
            raise OptionError(f"GridAxis {self.name}: values must be finite, got {vals}")
        d = np.diff(vals)
        if len(vals) > 1 and not (np.all(d > 0) or np.all(d < 0)):
            raise OptionError(f"GridAxis {self.name}: values must be strictly increasing or "
                              f"decreasing (no repeats), got {vals}")
        object.__setattr__(self, "values", vals)

    @classmethod
    def linspace(cls, name: str, start: float, stop: float, num: int) -> GridAxis:
        """``num`` evenly spaced values from ``start`` to ``stop`` (both included)."""
        check_range("GridAxis", "num", num, 1, 10**7, integer=True)
        for what, v in (("start", start), ("stop", stop)):
            check_range("GridAxis", what, v)
        if num == 1 and start != stop:
            raise OptionError(f"GridAxis {name}: num = 1 needs start == stop, got "
                              f"{start:g}:{stop:g}")
        if num > 1 and start == stop:
            raise OptionError(f"GridAxis {name}: start == stop = {start:g} with num = {num} > 1")
        return cls(name, tuple(np.linspace(float(start), float(stop), num).tolist()))

    @property
    def size(self) -> int:
        return len(self.values)

    def to_dict(self) -> dict:
        return {"name": self.name, "values": list(self.values)}


def parse_grid(text: str) -> GridAxis:
    """Parse ``NAME=START:STOP:N`` (``N`` values, ends included) or ``NAME=V1,V2,...``.

    Raises
    ------
    OptionError
        With the offending text and the expected form.
    """
    form = "NAME=START:STOP:N (e.g. gamma=1.1:1.8:36) or NAME=V1,V2,..."
    name, sep, spec = str(text).partition("=")
    name, spec = name.strip(), spec.strip()
    if not sep or not name or not spec:
        raise OptionError(f"grid {text!r} is invalid: expected {form}")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise OptionError(f"grid {text!r} is invalid: expected {form}")
        try:
            start, stop = float(parts[0]), float(parts[1])
        except ValueError:
            raise OptionError(f"grid {text!r}: START and STOP must be numbers") from None
        try:
            num = int(parts[2])
        except ValueError:
            raise OptionError(f"grid {text!r}: N = {parts[2]!r} must be an integer >= 1"
                              ) from None
        if num < 1:
            raise OptionError(f"grid {text!r}: N = {num} must be an integer >= 1")
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise OptionError(f"grid {text!r}: START and STOP must be finite")
        return GridAxis.linspace(name, start, stop, num)
    try:
        vals = tuple(float(v) for v in spec.split(","))
    except ValueError:
        raise OptionError(f"grid {text!r} is invalid: expected {form}") from None
    return GridAxis(name, vals)


@dataclass(frozen=True)
class Tie:
    """A parameter that follows a swept one: ``name = factor * source``."""

    name: str
    source: str
    factor: float = 1.0

    def __post_init__(self) -> None:
        check_range("Tie", "factor", self.factor)
        if self.name == self.source:
            raise OptionError(f"tie {self.name}={self.source} ties a parameter to itself")

    def to_dict(self) -> dict:
        return {"name": self.name, "source": self.source, "factor": self.factor}

    def __str__(self) -> str:
        return f"{self.name}={'' if self.factor == 1 else f'{self.factor:g}*'}{self.source}"


def parse_tie(text: str) -> Tie:
    """Parse ``NAME=SOURCE`` or ``NAME=FACTOR*SOURCE`` (e.g. ``B2=B1``, ``B2=2*B1``)."""
    form = "NAME=SOURCE or NAME=FACTOR*SOURCE (e.g. B2=B1, B2=2*B1)"
    name, sep, rhs = str(text).partition("=")
    name, rhs = name.strip(), rhs.strip()
    if not sep or not name or not rhs:
        raise OptionError(f"tie {text!r} is invalid: expected {form}")
    factor = 1.0
    if "*" in rhs:
        a, _, b = rhs.partition("*")
        try:
            factor, source = float(a), b.strip()
        except ValueError:
            raise OptionError(f"tie {text!r}: FACTOR {a.strip()!r} is not a number; expected "
                              f"{form}") from None
    else:
        source = rhs
    if not source or not source.replace("_", "").isalnum():
        raise OptionError(f"tie {text!r} is invalid: expected {form}")
    return Tie(name, source, factor)


# ================================================================== problem
@dataclass(frozen=True)
class GaitSpec:
    """How a gait is found from scratch (start points and restarts of a sweep).

    Give either ``finder`` or ``q``.

    Attributes
    ----------
    name
        The gait's name, stored in the output (e.g. ``'dominant'``).
    finder
        ``'module:function'`` of a named-gait finder called as
        ``function(system, params, name, energy=energy, **kw)`` and returning a
        :class:`~edubot_opt.orbit.solve.GaitSolution` (e.g.
        ``'edubot_opt_problems.edubot:edubot_gait'``); workers import it.
    q, sequence, settle
        Or: a section state near the gait, the event word (``None``: the
        simulated one) and mirrored returns to apply first, for
        :func:`~edubot_opt.orbit.gaits.solve_gait`.
    first_event
        If set, a solution counts as this gait only if its word starts with this
        event (a re-discovered sequence must still land on the same leg).
    half_strides
        The period ``n`` of the gait in half-strides (section crossings): with
        ``n > 1`` the gait is solved from scratch by
        :func:`~edubot_opt.orbit.periodic.solve_period_n` from ``q`` (over
        ``sequence``, else the simulated ``n``-half-stride word), the BVP closes
        with ``S^n`` and the multipliers are those of the ``n``-half-stride map.
        Event words are not re-discovered for ``n > 1`` (those re-posings are
        period-one words).
    """

    name: str
    finder: str | None = None
    q: tuple[float, ...] | None = None
    sequence: tuple[str, ...] | None = None
    settle: int = 0
    first_event: str | None = None
    half_strides: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise OptionError(f"GaitSpec.name = {self.name!r} is invalid: must be a non-empty "
                              "string")
        if (self.finder is None) == (self.q is None):
            raise OptionError("GaitSpec needs exactly one of finder ('module:function') and q "
                              "(a section state)")
        if self.finder is not None:
            _import_finder(self.finder)
        if self.q is not None:
            try:
                q = tuple(float(v) for v in self.q)
            except (TypeError, ValueError):
                raise OptionError(f"GaitSpec.q = {self.q!r} is invalid: must be numbers"
                                  ) from None
            if not all(math.isfinite(v) for v in q):
                raise OptionError(f"GaitSpec.q = {self.q!r} is invalid: must be finite")
            object.__setattr__(self, "q", q)
        if self.sequence is not None:
            seq = self.sequence
            object.__setattr__(self, "sequence",
                               tuple(seq.split()) if isinstance(seq, str) else tuple(seq))
        check_range("GaitSpec", "settle", self.settle, 0, 10**6, integer=True)
        check_range("GaitSpec", "half_strides", self.half_strides, 1, 10_000, integer=True)
        if self.half_strides > 1 and (self.q is None or self.settle):
            raise OptionError(f"GaitSpec.half_strides = {self.half_strides} needs a section "
                              "state q (and settle = 0): a period-n gait is posed from a state "
                              "on its orbit")

    def to_dict(self) -> dict:
        return {"name": self.name, "finder": self.finder,
                "q": None if self.q is None else list(self.q),
                "sequence": None if self.sequence is None else list(self.sequence),
                "settle": self.settle, "first_event": self.first_event,
                "half_strides": self.half_strides}


def _import_finder(ref: str) -> Callable:
    mod, sep, fn = str(ref).partition(":")
    if not sep or not mod or not fn:
        raise OptionError(f"GaitSpec.finder = {ref!r} is invalid: must be 'module:function'")
    try:
        obj = getattr(importlib.import_module(mod), fn)
    except (ImportError, AttributeError) as exc:
        raise OptionError(f"GaitSpec.finder = {ref!r} cannot be imported: {exc}") from None
    if not callable(obj):
        raise OptionError(f"GaitSpec.finder = {ref!r} is not callable")
    return obj


@dataclass(frozen=True)
class SweepProblem:
    """What is solved at every grid point: model, gait and fixed parameters.

    Attributes
    ----------
    system
        The model; workers rebuild it from ``system.info`` (needs
        ``info['family']`` with a registered model factory).
    gait
        :class:`GaitSpec`: how the gait is found from scratch.
    params
        Fixed parameter values; with ``preset``, overrides of the preset (its
        derived values, e.g. ``J = M w^2 / 3``, then follow the swept ones).
    preset
        Name of a registered :class:`~edubot_opt.model.presets.Preset`, or ``None``
        (``params`` and the model's defaults give every value).
    energy, energy_output
        Pose the gait at this energy (conservative models; or sweep ``'energy'``).
    transcription, solve_options
        BVP discretisation and solver options (defaults as in ``solve_gait``).
    roll_state
        State whose largest ``|value|`` over the orbit is stored as ``max_roll``
        (``'th'`` for the EduBot), or ``None``.
    """

    system: HybridSystem
    gait: GaitSpec
    params: Mapping[str, float] = field(default_factory=dict)
    preset: str | None = None
    energy: float | None = None
    energy_output: str = "E"
    transcription: TranscriptionOptions | None = None
    solve_options: SolveOptions | None = None
    roll_state: str | None = None

    def __post_init__(self) -> None:
        from edubot_opt.model.registry import model_from_info

        if not isinstance(self.system, HybridSystem):
            raise OptionError(f"SweepProblem.system must be a HybridSystem, got "
                              f"{type(self.system).__name__}")
        if not isinstance(self.gait, GaitSpec):
            raise OptionError("SweepProblem.gait must be a GaitSpec")
        sec = self.system.require_section()
        object.__setattr__(self, "params", dict(self.params))
        if self.preset is not None:
            get_preset(self.preset)  # ParameterError names the registered presets
        for name in self.params:
            if name not in self.system.parameter_names and (
                    self.preset is None or name not in get_preset(self.preset).values):
                raise ParameterError(f"SweepProblem.params: {self.system.name} has no parameter "
                                     f"{name!r}; valid names: "
                                     f"{', '.join(self.system.parameter_names)}")
        # the workers must be able to rebuild the model: fail here, not in every task
        model_from_info(self.system.info, self.system.name)
        n = self.gait.half_strides
        if self.transcription is None:
            closing = "symmetry" if sec.symmetry is not None else "periodic"
            if n > 1:
                from edubot_opt.orbit.periodic import period_closing

                closing = period_closing(self.system, n)
            object.__setattr__(self, "transcription", TranscriptionOptions(closing=closing))
        if n > 1 and self.gait.sequence is not None:
            from edubot_opt.orbit.periodic import word_half_strides

            k = word_half_strides(self.system, self.gait.sequence)
            if k != n:
                raise OptionError(f"GaitSpec.sequence {' '.join(self.gait.sequence)!r} has {k} "
                                  f"half-strides, GaitSpec.half_strides is {n}")
        if self.solve_options is None:
            object.__setattr__(self, "solve_options", SolveOptions())
        if self.gait.q is not None and len(self.gait.q) != len(sec.chart_names):
            raise OptionError(f"GaitSpec.q has {len(self.gait.q)} values; the section chart is "
                              f"({', '.join(sec.chart_names)})")
        if self.roll_state is not None and self.roll_state not in self.system.state_names:
            raise OptionError(f"SweepProblem.roll_state = {self.roll_state!r} is not a state of "
                              f"{self.system.name}: {', '.join(self.system.state_names)}")
        if self.energy is not None:
            check_range("SweepProblem", "energy", self.energy)
            self._check_energy_output()

    def _check_energy_output(self) -> None:
        if self.energy_output not in self.system.output_names:
            raise OptionError(f"SweepProblem.energy_output = {self.energy_output!r} is not an "
                              f"output of {self.system.name}: "
                              f"{', '.join(self.system.output_names) or 'none'}")

    def values(self, point: Mapping[str, float]) -> np.ndarray:
        """Validated parameter vector at ``point`` (swept and tied values)."""
        overrides = {**self.params, **{k: v for k, v in point.items() if k != "energy"}}
        if self.preset is not None:
            pre = get_preset(self.preset)
            vals = {**pre.resolve({k: v for k, v in overrides.items() if k in pre.values}),
                    **overrides}
        else:
            vals = overrides
        return self.system.param_vector(vals)

    def document(self) -> dict:
        """Plain-data description a worker rebuilds the problem from (and the file records)."""
        return {
            "model": {"name": self.system.name, "info": to_jsonable(self.system.info)},
            "gait": self.gait.to_dict(),
            "params": dict(self.params),
            "preset": self.preset,
            "energy": self.energy,
            "energy_output": self.energy_output,
            "transcription": asdict(self.transcription),
            "solve_options": asdict(self.solve_options),
            "roll_state": self.roll_state,
        }


# ================================================================== options
@dataclass(frozen=True)
class SweepOptions:
    """How a sweep is run.

    Attributes
    ----------
    backend
        ``'auto'`` (``'dask'`` with a ``scheduler``, else ``'processes'``, or
        ``'serial'`` for one worker), ``'serial'`` (this process), ``'processes'``
        (a local process pool) or ``'dask'`` (a Dask distributed cluster).
    workers
        Processes of the local pool; 0: one per available core.
    scheduler
        Address of a Dask scheduler (``tcp://host:8786``) for ``'dask'``.
    neighbours
        Converged neighbours tried as seeds per point (in order of grid index).
    substeps
        When a warm start does not converge, walk from the neighbour's parameters
        in this many natural-parameter steps (0: never).
    rediscover
        When a warm start fails, re-pose the BVP in the event words the gait may
        have changed to: the one simulated from the nearest section state at the
        new parameters, or the old word with the offending events reordered.
    fallback
        When every neighbour seed fails, also try the gait from scratch (costly:
        a named search at every point beyond a region's border).
    restart_stride
        Lattice of from-scratch restarts in unreached parts of the grid (every
        ``restart_stride``-th index along each axis; 1: every unreached point;
        0: none, only the start points). Without ``islands`` they are tried only
        while no gait has been found (the start points failed).
    islands
        Also look for regions not connected to the ones found: restart on the
        lattice whenever the found regions are exhausted (costly: a search from
        scratch at every unreached lattice point).
    verify
        Admissibility check of every point: ``'full'`` (fine grid plus an
        independent adaptive simulation) or ``'fast'`` (fine grid only).
    checkpoint_seconds
        Save the output file after a finished task at most this often (0: after
        every task); it is always saved at the end and on an interrupt.
    chunks_per_worker
        The points made ready at once (a front from scratch, or the points one
        result releases) are split into at most about this many tasks per worker
        (load balance against per-task overhead).
    max_points
        Solve at most this many points in this call, then stop (0: no limit);
        a later call with the same file carries on.
    connect_timeout
        Seconds to wait for the Dask scheduler.
    worker_retries
        A task lost with its worker process (killed, out of memory, a crash in
        native code) is tried again in a fresh pool this many times, the last
        time alone; then its points are ``failed`` (tried again by the next run).
    """

    backend: str = "auto"
    workers: int = 0
    scheduler: str | None = None
    neighbours: int = 2
    substeps: int = 4
    rediscover: bool = True
    fallback: bool = False
    restart_stride: int = 4
    islands: bool = False
    verify: str = "full"
    checkpoint_seconds: float = 30.0
    chunks_per_worker: int = 4
    max_points: int = 0
    connect_timeout: float = 30.0
    worker_retries: int = 2

    def __post_init__(self) -> None:
        o = "SweepOptions"
        check_choice(o, "backend", self.backend, ("auto", "serial", "processes", "dask"))
        check_range(o, "workers", self.workers, 0, 4096, integer=True)
        check_range(o, "neighbours", self.neighbours, 1, 64, integer=True)
        check_range(o, "substeps", self.substeps, 0, 1000, integer=True)
        check_range(o, "restart_stride", self.restart_stride, 0, 10**6, integer=True)
        check_choice(o, "verify", self.verify, ("full", "fast"))
        check_range(o, "checkpoint_seconds", self.checkpoint_seconds, 0.0)
        check_range(o, "chunks_per_worker", self.chunks_per_worker, 1, 10**4, integer=True)
        check_range(o, "max_points", self.max_points, 0, integer=True)
        check_range(o, "connect_timeout", self.connect_timeout, 0.0, lower_strict=True)
        check_range(o, "worker_retries", self.worker_retries, 0, 100, integer=True)
        check_choice(o, "rediscover", self.rediscover, (True, False))
        check_choice(o, "fallback", self.fallback, (True, False))
        check_choice(o, "islands", self.islands, (True, False))
        if self.scheduler is not None and (not isinstance(self.scheduler, str)
                                           or not self.scheduler.strip()):
            raise OptionError(f"SweepOptions.scheduler = {self.scheduler!r} is invalid: must be "
                              "a scheduler address such as tcp://127.0.0.1:8786")
        if self.backend == "dask" and self.scheduler is None:
            raise OptionError("SweepOptions.backend = 'dask' needs a scheduler address "
                              "(SweepOptions.scheduler) or a client passed to run_sweep")
        if self.scheduler is not None and self.backend in ("serial", "processes"):
            raise OptionError(f"SweepOptions.scheduler is set but backend = {self.backend!r}; "
                              "use backend 'dask' or 'auto'")

    def resolved_backend(self, client=None) -> str:
        if self.backend != "auto":
            return self.backend
        if self.scheduler is not None or client is not None:
            return "dask"
        return "serial" if self.n_workers() == 1 else "processes"

    def n_workers(self) -> int:
        if self.workers:
            return self.workers
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except AttributeError:  # pragma: no cover - not on Linux
            return max(1, os.cpu_count() or 1)


# ================================================================== worker
@dataclass(frozen=True)
class _Seed:
    """A start for one point: a neighbour's solution or the gait from scratch."""

    kind: str  # 'neighbour' or 'scratch'
    index: int = SEED_SCRATCH
    sequence: tuple[str, ...] = ()
    nodes: tuple[int, ...] = ()
    w: np.ndarray | None = None
    q0: np.ndarray | None = None
    p: np.ndarray | None = None  #: the neighbour's parameters
    energy: float | None = None


@dataclass(frozen=True)
class _Task:
    index: int
    p: np.ndarray
    energy: float | None
    seeds: tuple[_Seed, ...]
    fallback: bool


@dataclass(frozen=True)
class PointOutcome:
    """What a worker found at one grid point (plain data, no CasADi objects)."""

    index: int
    status: Status
    message: str
    seed_from: int = SEED_NONE
    sequence: tuple[str, ...] = ()
    nodes: tuple[int, ...] = ()
    w: np.ndarray | None = None
    z0: np.ndarray | None = None
    q0: np.ndarray | None = None
    multipliers: np.ndarray | None = None
    spectral_radius: float = math.nan
    stable: bool = False
    admissible: bool = False
    period: float = math.nan
    residual: float = math.nan
    error_estimate: float = math.nan
    iterations: int = -1
    attempts: int = 0
    measures: Mapping[str, float] = field(default_factory=dict)
    solve_time: float = math.nan
    half_strides: int = 0  #: the orbit's period in half-strides (0: no orbit)

    @property
    def success(self) -> bool:
        """The gait was found here (``status`` is ``CONVERGED``)."""
        return self.status == Status.CONVERGED


class _Attempts:
    """The solves tried at one grid point: their notes, errors and the best failure."""

    def __init__(self, accept: Callable[[GaitSolution], str | None]) -> None:
        self.accept = accept
        self.notes: list[str] = []
        self.errors: list[str] = []
        self.best: tuple[int, GaitSolution, int] | None = None  # (rank, solution, seed index)
        self.count = 0

    def best_from(self, seed_index: int) -> GaitSolution | None:
        """The best failed solution so far if it came from seed ``seed_index``."""
        return self.best[1] if self.best is not None and self.best[2] == seed_index else None

    def consider(self, sol: GaitSolution, seed_index: int, what: str) -> GaitSolution | None:
        """``sol`` if it is the gait, else ``None`` (noted, and kept if the best failure)."""
        why = self.accept(sol)
        if why is None:
            return sol
        self.notes.append(f"{what}: {why}")
        rank = 0 if sol.converged else 1  # converged-but-inadmissible beats unconverged
        if self.best is None or rank < self.best[0]:
            self.best = (rank, sol, seed_index)
        return None

    def attempt(self, fn: Callable[[], GaitSolution], seed_index: int,
                what: str) -> GaitSolution | None:
        """Run one solve; exceptions are notes (and errors), not failures of the sweep."""
        self.count += 1
        try:
            return self.consider(fn(), seed_index, what)
        except (GaitNotFoundError, ModelError, NoReturnError) as exc:
            # a seed that gives no guess (the orbit does not return, a scheduled guard
            # never fires) is an ordinary failure of that attempt
            self.notes.append(f"{what}: {' '.join(str(exc).split())}")
        except Exception as exc:  # noqa: BLE001 - recorded, the sweep goes on
            signals.check()  # a Ctrl-C CasADi turned into an error is an interrupt
            text = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
            self.notes.append(f"{what}: {text}")
            self.errors.append(text)
        return None


class _Worker:
    """A rebuilt problem with its solvers (one per worker process and problem)."""

    def __init__(self, doc: dict) -> None:
        from edubot_opt.model.registry import model_from_info

        self.doc = doc
        self.system = model_from_info(doc["model"]["info"], doc["model"]["name"])
        self.gait = GaitSpec(**{k: (tuple(v) if isinstance(v, list) else v)
                                for k, v in doc["gait"].items()})
        self.transcription = TranscriptionOptions(**doc["transcription"])
        self.solve_options = SolveOptions(**doc["solve_options"])
        self.energy_output = doc["energy_output"]
        self.roll_state = doc["roll_state"]
        self.verify = doc["verify"]
        self.rediscover = doc["rediscover"]
        self.substeps = int(doc["substeps"])
        if self.gait.half_strides > 1:
            self.rediscover = False  # re-posings are period-one words
        self.solvers: dict = {}  # (events, nodes) -> GaitSolver
        self.finder = _import_finder(self.gait.finder) if self.gait.finder else None

    def solver(self, sequence, nodes, energy):
        from edubot_opt.orbit.solve import GaitSolver

        key = (tuple(sequence), tuple(nodes))
        if key not in self.solvers:
            self.solvers[key] = GaitSolver(
                self.system, sequence, self.transcription,
                self.energy_output if energy is not None else None, self.solve_options,
                nodes=nodes)
        return self.solvers[key]

    # ------------------------------------------------------------ attempts
    def _accept(self, sol: GaitSolution) -> str | None:
        """``None`` if ``sol`` is this gait, else why not."""
        if not sol.success:
            return sol.message
        fe = self.gait.first_event
        if fe is not None and sol.sequence[0] != fe:
            return (f"the solution follows {' '.join(sol.sequence)}, which does not start with "
                    f"{fe} (another gait)")
        return None

    def _reposed(self, p, q, energy, old, failed: GaitSolution | None):
        """``(how, thunk)`` of solves in the event words the gait may have changed to.

        As at a sequence change of a continuation
        (:func:`~edubot_opt.continuation.sequence.reposings`): the word simulated
        from ``q`` (the failed solution's section state if it converged, else the
        neighbour's) and its closed form, and, after an admissibility failure,
        the old word with two events swapped or the unscheduled event moved forward.
        """
        from edubot_opt.continuation.sequence import reposings

        adm = failed.admissibility if failed is not None and failed.converged else None
        found = reposings(self.system, p, q, tuple(old), self.transcription.closing,
                          adm.kind if adm else "", adm.segment if adm else None,
                          adm.guard if adm else None)
        fe = self.gait.first_event
        energy_name = self.energy_output if energy is not None else None
        verify = True if self.verify == "full" else "fast"

        def solver_for(events, nodes):
            return self.solver(events, nodes, energy)

        out = []
        for rp in found:
            if fe is not None and rp.word[0] != fe:
                continue

            def run(rp=rp):
                return rp.solve(self.system, p, q, self.transcription, energy_name, energy,
                                solver_for, verify)

            out.append((f"{rp.how} {' '.join(rp.word)}", run))
        return out

    def _scratch(self, p, energy) -> GaitSolution:
        from edubot_opt.orbit.gaits import solve_gait

        g = self.gait
        if g.half_strides > 1:
            from edubot_opt.orbit.periodic import solve_period_n

            return solve_period_n(self.system, p, g.q, g.half_strides, sequence=g.sequence,
                                  closing=self.transcription.closing, energy=energy,
                                  energy_output=self.energy_output,
                                  transcription=self.transcription, options=self.solve_options)
        if self.finder is not None:
            kw = {"transcription": self.transcription, "options": self.solve_options}
            try:
                params = inspect.signature(self.finder).parameters
                if "solver_cache" in params or any(
                        v.kind is inspect.Parameter.VAR_KEYWORD for v in params.values()):
                    kw["solver_cache"] = self.solvers
            except (TypeError, ValueError):  # pragma: no cover - builtins
                pass
            if energy is not None:
                kw["energy"] = energy
            return self.finder(self.system, self.system.param_dict(p), g.name, **kw)
        return solve_gait(self.system, p, g.q, sequence=g.sequence, settle=g.settle,
                          energy=energy, energy_output=self.energy_output,
                          transcription=self.transcription, options=self.solve_options,
                          solver_cache=self.solvers)

    def _walk(self, solver, seed: _Seed, task: _Task, verify) -> GaitSolution:
        """Solve at ``task.p`` by natural-parameter steps from the neighbour's parameters."""
        w = seed.w
        e0 = seed.energy if seed.energy is not None else task.energy
        n = self.substeps
        for k in range(1, n + 1):
            s = k / n
            p = (1 - s) * seed.p + s * task.p
            e = None if task.energy is None else (1 - s) * e0 + s * task.energy
            sol = solver.solve(p, w, energy=e, verify=verify if k == n else False)
            if not sol.converged:
                return sol
            w = sol.w
        return sol

    def solve(self, task: _Task) -> PointOutcome:
        """Try the task's seeds in order (then the fallback); the first accepted solve wins."""
        t0 = time.perf_counter()
        tries = _Attempts(self._accept)
        found, seed_used = None, SEED_NONE
        for seed in task.seeds:
            if seed.kind == "scratch":
                found = tries.attempt(lambda: self._scratch(task.p, task.energy), SEED_SCRATCH,
                                      f"from scratch ({self.gait.name})")
            else:
                found = self._from_neighbour(seed, task, tries)
            if found is not None:
                seed_used = seed.index if seed.kind != "scratch" else SEED_SCRATCH
                break
        if found is None and task.fallback and not any(s.kind == "scratch" for s in task.seeds):
            found = tries.attempt(lambda: self._scratch(task.p, task.energy), SEED_SCRATCH,
                                  f"fallback from scratch ({self.gait.name})")
            if found is not None:
                seed_used = SEED_SCRATCH
        if found is not None:
            return self._converged(task, found, seed_used, tries.count, t0)
        return self._not_found(task, tries, t0)

    def _from_neighbour(self, seed: _Seed, task: _Task, tries: _Attempts) -> GaitSolution | None:
        """Solve from a neighbour: directly, in sub-steps, then re-posed in a new word."""
        verify = True if self.verify == "full" else "fast"
        what = f"from neighbour {seed.index}"
        solver = self.solver(seed.sequence, seed.nodes, task.energy)
        found = tries.attempt(lambda: solver.solve(task.p, seed.w, energy=task.energy,
                                                   verify=verify), seed.index, what)
        direct = tries.best_from(seed.index)
        if found is None and self.substeps and seed.p is not None and not (
                direct is not None and direct.converged):
            # one grid step may be too far for Newton near a border: walk there in
            # sub-steps (natural-parameter continuation), each from the last
            found = tries.attempt(lambda: self._walk(solver, seed, task, verify), seed.index,
                                  f"{what} in {self.substeps} sub-steps")
        if found is None and self.rediscover:
            # the gait may have changed its event sequence here
            failed = tries.best_from(seed.index)
            q = failed.q0 if failed is not None and failed.converged else seed.q0
            try:
                reposed = self._reposed(task.p, q, task.energy, seed.sequence, failed)
            except Exception as exc:  # noqa: BLE001 - recorded, the sweep goes on
                reposed = []
                tries.notes.append(f"{what}, re-posing: {type(exc).__name__}: {exc}")
            for how, run in reposed:
                found = tries.attempt(run, seed.index, f"{what}, re-posed as {how}")
                if found is not None:
                    break
        return found

    def _converged(self, task: _Task, found: GaitSolution, seed_used: int, attempts: int,
                   t0: float) -> PointOutcome:
        elapsed = time.perf_counter() - t0
        try:
            return self._outcome(task, found, Status.CONVERGED, found.message, seed_used,
                                 attempts, t0)
        except Exception as exc:  # noqa: BLE001 - e.g. a grazing event in the multipliers
            text = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
            return PointOutcome(task.index, Status.FAILED,
                                f"converged, but its analysis failed: {text}",
                                seed_from=seed_used, attempts=attempts, solve_time=elapsed)

    def _not_found(self, task: _Task, tries: _Attempts, t0: float) -> PointOutcome:
        elapsed = time.perf_counter() - t0
        reason = "; ".join(tries.notes) or "no seed"
        if tries.best is not None and tries.best[1].converged:
            return self._outcome(task, tries.best[1], Status.INADMISSIBLE, reason,
                                 tries.best[2], tries.count, t0)
        status = Status.FAILED if tries.errors else Status.NO_GAIT
        # a point only tried from scratch stays open to seeds from converged neighbours
        scratch = bool(task.seeds) and all(s.kind == "scratch" for s in task.seeds)
        return PointOutcome(task.index, status, reason,
                            seed_from=SEED_SCRATCH if scratch else SEED_NONE,
                            attempts=tries.count, solve_time=elapsed)

    def _outcome(self, task, sol: GaitSolution, status, message, seed_from, attempts, t0):
        from edubot_opt.continuation.step import orbit_measures

        kw = {}
        if status is Status.CONVERGED:
            fl = sol.floquet()
            kw = {"multipliers": np.asarray(fl.multipliers, complex).copy(),
                  "spectral_radius": float(fl.spectral_radius), "stable": bool(fl.stable)}
        meas = orbit_measures(sol)
        if self.roll_state is not None:
            meas["max_roll"] = meas[f"max_abs_{self.roll_state}"]
        return PointOutcome(
            task.index, status, message, seed_from=seed_from, sequence=tuple(sol.sequence),
            nodes=tuple(int(k) for k in sol.bvp.layout.nodes), w=np.asarray(sol.w).copy(),
            z0=np.asarray(sol.z0).copy(), q0=np.asarray(sol.q0).copy(),
            admissible=bool(sol.admissible), period=float(sol.period),
            residual=float(sol.residual), error_estimate=float(sol.error_estimate),
            iterations=int(sol.iterations), attempts=attempts, measures=meas,
            solve_time=time.perf_counter() - t0, half_strides=int(sol.half_strides), **kw)


#: per-process workers, by the digest of their problem document
_WORKERS: dict[str, _Worker] = {}


def _digest(doc: dict) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def warm_up(doc: dict) -> int:
    """Import the solver stack and rebuild the problem in this process (pool start-up)."""
    key = _digest(doc)
    if key not in _WORKERS:
        with kernels.vm_only():
            _WORKERS[key] = _Worker(doc)
    return os.getpid()


def solve_chunk(doc: dict, tasks: Sequence[_Task]) -> list[PointOutcome]:
    """Solve a list of points in this process (the task function of every backend).

    The problem is rebuilt from ``doc`` once per process and cached with its solvers.
    Solvers run in the CasADi VM (:func:`edubot_opt.core.kernels.vm_only`): a compiled
    kernel that becomes ready in one process and not yet in another would make the
    results depend on timing, and they must be the same on every backend.
    """
    with kernels.vm_only():
        return _solve_chunk(doc, tasks)


def _solve_chunk(doc: dict, tasks: Sequence[_Task]) -> list[PointOutcome]:
    key = _digest(doc)
    worker = _WORKERS.get(key)
    if worker is None:
        worker = _WORKERS[key] = _Worker(doc)
    out = []
    for task in tasks:
        try:
            out.append(worker.solve(task))
        except Exception as exc:  # noqa: BLE001 - a broken point must not stop the sweep
            signals.check()
            out.append(PointOutcome(task.index, Status.FAILED,
                                    f"{type(exc).__name__}: {' '.join(str(exc).split())} "
                                    f"({traceback.format_exc(limit=-1).splitlines()[-2].strip()})"))
    return out


def _solve_chunk_where(doc: dict, tasks: Sequence[_Task]) -> tuple[str | None, list]:
    """:func:`solve_chunk` on a Dask worker, with the worker's address (for affinity)."""
    try:
        from distributed import get_worker

        where = get_worker().address
    except (ImportError, ValueError):  # pragma: no cover - not on a Dask worker
        where = None
    return where, solve_chunk(doc, tasks)


# ================================================================= backends
class _Feed:
    """The chunks of tasks a backend is to solve, added to while it runs (dataflow).

    A backend takes chunks from the feed whenever it can start them and yields
    each finished chunk; the sweep adds the chunks that finish made ready before
    the backend resumes. The backend is done when the feed is empty and nothing
    it started is running.
    """

    def __init__(self, chunks: Iterable[list[_Task]] = ()) -> None:
        self._queue: list[list[_Task]] = [list(c) for c in chunks]

    def put(self, chunk: Sequence[_Task]) -> None:
        self._queue.append(list(chunk))

    def take(self, n: int | None = None) -> list[list[_Task]]:
        """The first ``n`` queued chunks (all with ``None``), removed from the feed."""
        k = len(self._queue) if n is None else max(0, n)
        out, self._queue = self._queue[:k], self._queue[k:]
        return out

    def __len__(self) -> int:
        return len(self._queue)


class _SerialBackend:
    name = "serial"
    workers = 1

    def run(self, doc, feed: _Feed
            ) -> Iterator[tuple[list[_Task], list[PointOutcome] | Exception]]:
        while len(feed):
            for chunk in feed.take(1):
                yield chunk, solve_chunk(doc, chunk)

    def close(self, abandon: bool = False) -> None:
        pass


def _die_with_parent(parent: int) -> None:
    """Pool initializer: end this worker when the sweep's process ends, ignore Ctrl-C.

    Ctrl-C reaches the whole process group; the parent handles it (it saves and
    ends the pool), so a worker must not die of it half-way through a point. The
    worker gets SIGKILL when its parent dies (Linux ``PR_SET_PDEATHSIG``; elsewhere
    a thread watching the parent's PID), so no worker outlives a killed sweep.
    """
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if os.getppid() != parent:  # the sweep (PID ``parent``) died while this worker started
        os._exit(1)
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0:
            if os.getppid() != parent:  # the parent died before the call
                os._exit(1)
            return
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass

    def watch() -> None:  # pragma: no cover - not Linux
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="edubot-sweep-parent-watch").start()


def _assign(queue: list, slots: Sequence, load: Mapping, full: Callable[[object], bool],
            preferred: Callable[[list], object],
            allowed: Callable[[list, object], bool] = lambda c, s: True
            ) -> Iterator[tuple[object, list]]:
    """``(worker, chunk)`` to submit now, taken from ``queue`` (the caller updates ``load``).

    A worker with room takes its own chunk first (seeded by a point it solved: it
    holds that seed's solvers), or one no worker holds, or one whose worker is
    full; only when no worker can take anything more that way does an idle
    worker take the first chunk left (it may build a solver again, but it does
    not stand idle).
    """
    progress, steal = True, False
    while queue and (progress or not steal):
        steal = steal or not progress  # nothing left to take of its own
        progress = False
        for s in sorted(slots, key=lambda s: load[s]):
            if full(s):
                continue
            k = None
            for j, c in enumerate(queue):
                if not allowed(c, s):
                    continue
                pref = preferred(c)
                if pref == s or pref is None or pref not in slots or full(pref):
                    k = j
                    break
            if k is None and steal and not load[s]:
                k = next((j for j, c in enumerate(queue) if allowed(c, s)), None)
            if k is None:
                continue
            yield s, queue.pop(k)
            progress = True
            if not queue:
                return


def _preferred_worker(owner: Mapping[int, object], chunk) -> object:
    """The worker that solved the chunk's first seed, if known."""
    seeds = chunk[0].seeds
    if seeds and seeds[0].kind == "neighbour":
        return owner.get(seeds[0].index)
    return None


class _PoolBackend:
    """Local worker processes; a worker lost with its process is replaced, its tasks retried.

    Each worker is a pool of one process of its own, so a task can be sent to the
    worker that solved its seed: that worker holds the solvers of the seed's
    event word and of the words re-posed near it, built once per worker (a
    solver takes longer to build than a point takes to solve), and a task goes
    to another worker only when that one would otherwise stand idle. A task lost
    with a worker (killed, out of memory, a crash in native code) is resubmitted
    to a fresh worker on its own, up to ``retries`` times, the last time with no
    task queued beside it; only then are its points recorded as ``failed`` with
    the reason (and tried again by a later run with the same file). Results
    never depend on which worker ran a task.
    """

    name = "processes"
    #: tasks in flight per worker: the one it runs (a task queued behind a long one could
    #: not go to a worker that becomes idle meanwhile)
    DEPTH = 1

    def __init__(self, workers: int, executor=None, retries: int = 2) -> None:
        self.workers = workers
        self.retries = retries
        self._own = executor is None
        self.executors = [self._new() for _ in range(workers)] if self._own else [executor]
        self.depth = self.DEPTH if self._own else self.DEPTH * workers
        self.replaced = 0  #: workers replaced after a lost process
        self.owner: dict[int, int] = {}  #: grid point -> the worker that solved it

    @property
    def executor(self):
        return self.executors[0]

    def _new(self):
        import concurrent.futures as cf
        import multiprocessing

        # spawn: no fork of a process holding solver threads, tqdm's monitor or a Dask loop
        return cf.ProcessPoolExecutor(max_workers=1,
                                      mp_context=multiprocessing.get_context("spawn"),
                                      initializer=_die_with_parent, initargs=(os.getpid(),))

    def warm(self, doc) -> None:
        """Start the worker processes now (they import while this process works)."""
        self._doc = doc
        per = 1 if self._own else self.workers
        self._warming = [ex.submit(warm_up, doc) for ex in self.executors for _ in range(per)]

    def _renew(self, slot: int, doc) -> None:
        self._kill(self.executors[slot])
        self.executors[slot] = self._new()
        self.replaced += 1
        self._warming.append(self.executors[slot].submit(warm_up, doc))

    def _solo(self, chunk, losses) -> bool:
        """A chunk with a task on its last try runs alone (its loss is then its own)."""
        return any(0 < losses.get(t.index, 0) >= self.retries for t in chunk)

    def run(self, doc, feed: _Feed):
        """Solve the feed's chunks as they come; a chunk lost with a worker is retried.

        A worker whose process died takes no more tasks: the tasks in flight in it
        are lost with it, it is replaced once they are all collected, and each
        lost task is resubmitted on its own. A task lost more than ``retries``
        times is yielded with a :class:`_LostWorker`.
        """
        import concurrent.futures as cf
        from concurrent.futures.process import BrokenProcessPool

        n = len(self.executors)
        queue: list[list[_Task]] = []  # chunks taken from the feed, not yet submitted
        losses: dict[int, int] = {}  # task index -> times lost with a worker
        futs: dict = {}  # future in flight -> (worker, chunk)
        load = [0] * n
        solo = [False] * n  # the worker runs a chunk on its last try: nothing beside it
        broken = [False] * n
        lost: list[list] = [[] for _ in range(n)]

        def full(slot: int) -> bool:
            return broken[slot] or solo[slot] or load[slot] >= self.depth

        try:
            while True:
                queue.extend(feed.take())
                for s, c in _assign(queue, range(n), load, full,
                                    lambda c: _preferred_worker(self.owner, c),
                                    # a chunk on its last try goes to an idle worker only
                                    lambda c, s: not (load[s] and self._solo(c, losses))):
                    try:
                        futs[self.executors[s].submit(solve_chunk, doc, c)] = (s, c)
                    except BrokenProcessPool:  # its process died between two tasks
                        lost[s].append(c)
                        broken[s] = True
                        continue
                    load[s] += 1
                    solo[s] = self._solo(c, losses)
                for s in range(n):
                    if not (broken[s] and load[s] == 0):
                        continue
                    # every task in flight in the dead worker is collected: replace it
                    chunks, lost[s], broken[s], solo[s] = lost[s], [], False, False
                    if not self._own:  # not ours to replace: its tasks fail
                        for c in chunks:
                            yield c, BrokenProcessPool("a worker process of the given "
                                                       "executor died")
                        continue
                    self._renew(s, doc)
                    retry = []
                    for c in chunks:
                        for t in c:
                            losses[t.index] = losses.get(t.index, 0) + 1
                            if losses[t.index] > self.retries:
                                yield [t], _LostWorker(
                                    f"the worker process solving this point died "
                                    f"{losses[t.index]} times (killed, out of memory or a "
                                    "crash in native code); the point is tried again when "
                                    "the sweep is run again")
                            else:
                                retry.append([t])  # alone: a point that kills its worker
                                # takes fewer others with it
                    queue[:0] = retry
                if not futs:
                    if not queue and not len(feed) and not any(lost):
                        return
                    continue
                done, _ = cf.wait(list(futs), return_when=cf.FIRST_COMPLETED)
                for f in done:
                    s, c = futs.pop(f)
                    load[s] -= 1
                    if load[s] == 0:
                        solo[s] = False
                    try:
                        res = f.result()
                    except BrokenProcessPool:
                        lost[s].append(c)
                        broken[s] = True
                        continue
                    except Exception as exc:  # noqa: BLE001 - recorded on the chunk's points
                        res = exc
                    else:
                        for t in c:
                            self.owner[t.index] = s
                    yield c, res
        finally:
            for f in futs:
                f.cancel()

    @staticmethod
    def _kill(executor) -> None:
        """End a pool now: running tasks are abandoned (an interrupt, a broken pool)."""
        procs = list((getattr(executor, "_processes", None) or {}).values())
        executor.shutdown(wait=False, cancel_futures=True)
        for pr in procs:
            with contextlib.suppress(Exception):
                pr.kill()
        for pr in procs:
            with contextlib.suppress(Exception):
                pr.join(5.0)

    def close(self, abandon: bool = False) -> None:
        if not self._own:
            return
        for ex in self.executors:
            if abandon:
                self._kill(ex)
            else:
                ex.shutdown(wait=True, cancel_futures=True)


class _LostWorker(RuntimeError):
    """A task whose worker process died every time it was tried."""


def _probe_scheduler(address: str, timeout: float) -> None:
    """Raise :class:`OptionError` unless a Dask scheduler answers at ``address`` in time.

    ``distributed.Client`` waits without bound for a peer that accepts and stays
    silent, and may read a reply of another protocol (an HTTP server, junk) as a
    frame length (a ``MemoryError``), leaving a client whose ``__del__`` prints a
    traceback later. So the scheduler is asked for its identity first, over
    Dask's own comm layer, on a loop of its own with a deadline.
    """
    import asyncio
    import threading

    from distributed.comm.addressing import parse_address, parse_host_port

    head = f"cannot connect to the Dask scheduler at {address!r}"
    try:
        scheme, loc = parse_address(address)
        if scheme in ("tcp", "tls"):
            parse_host_port(loc)
    except (ValueError, TypeError) as exc:
        raise OptionError(f"{head}: {' '.join(str(exc).split())} (expected an address such as "
                          "tcp://10.0.0.5:8786)") from None

    async def identity():
        from distributed.comm import connect

        comm = await connect(address, timeout=timeout)
        try:
            await asyncio.wait_for(comm.write({"op": "identity", "reply": True}), timeout)
            return await asyncio.wait_for(comm.read(), timeout)
        finally:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(comm.close(), 1.0)

    out: list = []

    def run() -> None:
        try:
            out.append(asyncio.run(asyncio.wait_for(identity(), timeout)))
        except BaseException as exc:  # noqa: BLE001 - reported by the caller in one line
            out.append(exc)

    th = threading.Thread(target=run, daemon=True, name="edubot-sweep-dask-probe")
    th.start()
    th.join(timeout + 3.0)
    if not out or isinstance(out[0], (asyncio.TimeoutError, TimeoutError)):
        raise OptionError(f"{head}: no answer within {timeout:g} s (--connect-timeout)")
    got = out[0]
    if isinstance(got, (MemoryError, ValueError, TypeError, KeyError, EOFError)) or (
            isinstance(got, OSError) and "handshake" in str(got)):
        raise OptionError(f"{head}: it does not speak the Dask protocol ({type(got).__name__}: "
                          f"{' '.join(str(got).split())[:120]})")
    if isinstance(got, BaseException):
        raise OptionError(f"{head}: {type(got).__name__}: {' '.join(str(got).split())[:200]}")
    if not isinstance(got, dict) or got.get("type") != "Scheduler":
        raise OptionError(f"{head}: the server there is not a Dask scheduler (it answered "
                          f"{str(got)[:80]!r})")


class _DaskBackend:
    name = "dask"

    def __init__(self, scheduler: str | None, client=None, timeout: float = 30.0) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise OptionError("the Dask backend needs dask.distributed: pip install "
                              "'dask[distributed]' (or edubot_opt[dask])") from None
        self._own = client is None
        if client is None:
            _probe_scheduler(scheduler, timeout)
            try:
                client = Client(scheduler, timeout=timeout, set_as_default=False)
            except Exception as exc:  # noqa: BLE001 - any failure to connect is one line
                raise OptionError(f"cannot connect to the Dask scheduler at {scheduler!r}: "
                                  f"{type(exc).__name__}: {' '.join(str(exc).split())}"
                                  ) from None
        self.client = client
        self.workers = max(1, sum(w.get("nthreads", 1) for w in
                                  client.scheduler_info().get("workers", {}).values()))
        self._token = os.urandom(4).hex()
        self._n = 0
        self.owner: dict[int, str] = {}  #: grid point -> address of the worker that solved it

    def run(self, doc, feed: _Feed):
        """Submit the feed's chunks to workers with a free thread, each to the worker
        that solved its seed if that one is free (Dask reschedules the tasks of a
        lost worker itself)."""
        from distributed import as_completed

        futs: dict = {}
        queue: list[list[_Task]] = []
        load: dict = {}
        threads: dict = {}
        ac = as_completed(loop=self.client.loop)

        def full(w) -> bool:
            return load.get(w, 0) >= threads.get(w, 0)

        def submit() -> None:
            queue.extend(feed.take())
            if not queue:
                return
            info = self.client.scheduler_info().get("workers", {})
            threads.clear()
            threads.update({w: int(v.get("nthreads", 1)) for w, v in info.items()})
            for w in threads:
                load.setdefault(w, 0)
            if threads:
                todo = _assign(queue, list(threads), load, full,
                               lambda c: _preferred_worker(self.owner, c))
            else:  # no worker has joined yet: Dask places the tasks when one does
                todo = iter([(None, c) for c in queue])
                queue.clear()
            for w, c in todo:  # lazily: each submission counts in the next choice
                self._n += 1
                f = self.client.submit(_solve_chunk_where, doc, c, pure=False,
                                       key=f"edubot-sweep-{self._token}-{self._n}",
                                       workers=None if w is None else [w],
                                       allow_other_workers=True)
                futs[f.key] = (f, c, w)
                load[w] = load.get(w, 0) + 1
                ac.add(f)

        submit()
        try:
            for f in ac:
                _, c, w = futs.pop(f.key)
                load[w] -= 1
                try:
                    where, res = f.result()
                except Exception as exc:  # noqa: BLE001 - e.g. a killed worker
                    res = exc
                else:
                    for t in c:
                        self.owner[t.index] = where
                yield c, res
                submit()  # what the finished chunk made ready
        finally:
            for f, _, _ in futs.values():
                f.cancel()

    def close(self, abandon: bool = False) -> None:
        if self._own:
            with contextlib.suppress(Exception):
                if abandon:
                    self.client.close(timeout=5)
                else:
                    self.client.close()


# ==================================================================== store
_FLOAT_VARS = ("spectral_radius", "period", "residual", "error_estimate", "solve_time",
               "computed_at")


class _Store:
    """The sweep's arrays in memory (flat over the grid), to and from an xarray Dataset."""

    def __init__(self, problem: SweepProblem, axes: tuple[GridAxis, ...], ties: tuple[Tie, ...]):
        sys = problem.system
        self.problem, self.axes, self.ties = problem, axes, ties
        self.shape = tuple(a.size for a in axes)
        n = self.n = int(np.prod(self.shape))
        nx, d = sys.nx, len(sys.require_section().chart_names)
        self.nmult = d - (1 if self._energy_posed() else 0)
        self.status = np.zeros(n, np.int8)
        self.message = np.array([""] * n, dtype=object)
        self.wave = np.full(n, -1, np.int32)
        self.seed_from = np.full(n, SEED_NONE, np.int32)
        self.sequence_id = np.full(n, -1, np.int32)
        self.words: list[tuple[str, ...]] = []
        self.nodes: list[tuple[int, ...]] = [()] * n
        self.w: list[np.ndarray | None] = [None] * n
        self.z0 = np.full((n, nx), np.nan)
        self.q0 = np.full((n, d), np.nan)
        self.mult = np.full((n, self.nmult), np.nan + 0j)
        self.stable = np.zeros(n, bool)
        self.admissible = np.zeros(n, bool)
        self.iterations = np.full(n, -1, np.int32)
        self.attempts = np.zeros(n, np.int32)
        self.half_strides = np.zeros(n, np.int32)
        self.floats = {k: np.full(n, np.nan) for k in _FLOAT_VARS}
        names = [f"max_abs_{s}" for s in sys.state_names] + [f"max_{o}" for o in sys.output_names]
        if problem.roll_state is not None:
            names.insert(0, "max_roll")
        self.measures = {k: np.full(n, np.nan) for k in names}
        self.front: dict | None = None

    def _energy_posed(self) -> bool:
        return self.problem.energy is not None or any(a.name == "energy" for a in self.axes)

    # ------------------------------------------------------------ updates
    def word_id(self, seq: tuple[str, ...]) -> int:
        if not seq:
            return -1
        if seq not in self.words:
            self.words.append(seq)
        return self.words.index(seq)

    def record(self, r: PointOutcome, wave: int) -> None:
        i = r.index
        self.status[i] = int(r.status)
        self.message[i] = r.message if len(r.message) <= MESSAGE_CHARS else (
            r.message[: MESSAGE_CHARS - 3] + "...")
        self.wave[i] = wave
        self.seed_from[i] = r.seed_from
        self.sequence_id[i] = self.word_id(tuple(r.sequence))
        self.nodes[i] = tuple(r.nodes)
        self.w[i] = None if r.w is None else np.asarray(r.w, float)
        for arr, v in ((self.z0, r.z0), (self.q0, r.q0)):
            arr[i] = np.nan if v is None else v
        self.mult[i] = np.nan + 0j
        if r.multipliers is not None:
            m = np.asarray(r.multipliers, complex)[: self.nmult]
            self.mult[i, : len(m)] = m
        self.stable[i] = r.stable
        self.admissible[i] = r.admissible
        self.iterations[i] = r.iterations
        self.attempts[i] = r.attempts
        self.half_strides[i] = r.half_strides
        for k in ("spectral_radius", "period", "residual", "error_estimate", "solve_time"):
            self.floats[k][i] = getattr(r, k)
        self.floats["computed_at"][i] = time.time()
        for k, arr in self.measures.items():
            arr[i] = r.measures.get(k, np.nan)

    # ------------------------------------------------------------ dataset
    def attrs(self) -> dict:
        doc = self.problem.document()
        return {
            "schema": SCHEMA,
            "schema_version": SCHEMA_VERSION,
            "title": f"{doc['gait']['name']} gait of {doc['model']['name']} over "
                     + " x ".join(a.name for a in self.axes),
            "model": doc["model"]["name"],
            "gait": doc["gait"]["name"],
            "half_strides": int(self.problem.gait.half_strides),
            "problem": json.dumps(doc, sort_keys=True),
            "parameters": json.dumps(self.problem.system.param_dict(
                self.problem.values({})), sort_keys=True),
            "grid": json.dumps([a.to_dict() for a in self.axes]),
            "ties": json.dumps([t.to_dict() for t in self.ties]),
            "written_by": f"edubot_opt {_version()}",
        }

    def to_dataset(self, complete: bool):
        import xarray as xr

        sys = self.problem.system
        dims = tuple(a.name for a in self.axes)
        sh = self.shape

        def grid(a, extra=()):
            return a.reshape(sh + tuple(extra))

        coords: dict = {a.name: (a.name, np.asarray(a.values), _axis_attrs(sys, a.name))
                        for a in self.axes}
        for t in self.ties:
            j = dims.index(t.source)
            coords[t.name] = (t.source, t.factor * np.asarray(self.axes[j].values),
                              {**_axis_attrs(sys, t.name),
                               "long_name": f"{t.name} = {t.factor:g} * {t.source} (tied)"})
        coords["state"] = ("state", np.array(sys.state_names, dtype=object))
        coords["chart"] = ("chart", np.array(sys.require_section().chart_names, dtype=object))
        # at least one entry per dimension: netCDF3 takes a zero-length dimension for the
        # record (unlimited) dimension and cannot read it back (a sweep with no converged
        # point, or saved before the first one); w_size and nodes > 0 say what is real
        nw = max([len(w) for w in self.w if w is not None] + [1])
        ns = max([len(s) for s in self.nodes] + [1])
        nm = max(self.nmult, 1)
        M = np.full((self.n, nm), np.nan + 0j)
        M[:, : self.nmult] = self.mult
        W = np.full((self.n, nw), np.nan)
        w_size = np.zeros(self.n, np.int32)
        N = np.zeros((self.n, ns), np.int16)
        for i in range(self.n):
            if self.w[i] is not None:
                W[i, : len(self.w[i])] = self.w[i]
                w_size[i] = len(self.w[i])
            N[i, : len(self.nodes[i])] = self.nodes[i]
        status_attrs = {"long_name": "outcome of the point",
                        "flag_values": np.array([int(s) for s in Status], np.int8),
                        "flag_meanings": " ".join(s.label for s in Status)}
        v = {
            "status": (dims, grid(self.status), status_attrs),
            "message": (dims, grid(self.message.astype(str).astype(object)),
                        {"long_name": "what happened (the reason when no gait was found)"}),
            "sequence_id": (dims, grid(self.sequence_id),
                            {"long_name": "event word: index into sequence_words (-1: none)"}),
            "sequence_words": (("sequence",), np.array([" ".join(s) for s in self.words]
                                                       or [""], dtype=object)),
            "z0": (dims + ("state",), grid(self.z0, (sys.nx,)),
                   {"long_name": "section state (pre-event) of the orbit"}),
            "q0": (dims + ("chart",), grid(self.q0, (self.q0.shape[1],)),
                   {"long_name": "chart coordinates of the section state"}),
            "multiplier_re": (dims + ("multiplier",), grid(M.real, (nm,))),
            "multiplier_im": (dims + ("multiplier",), grid(M.imag, (nm,))),
            "stable": (dims, grid(self.stable), {"long_name": "spectral radius < 1"}),
            "admissible": (dims, grid(self.admissible)),
            "iterations": (dims, grid(self.iterations)),
            "attempts": (dims, grid(self.attempts), {"long_name": "BVP solves tried"}),
            "half_strides": (dims, grid(self.half_strides),
                             {"long_name": "period of the orbit in half-strides (section "
                                           "crossings; 0: no orbit)"}),
            "wave": (dims, grid(self.wave), {"long_name": "front in which the point was solved"}),
            "seed_from": (dims, grid(self.seed_from),
                          {"long_name": "flat grid index of the neighbour that seeded the "
                                        "point (-1: from scratch, -2: none)"}),
            "w": (dims + ("decision",), grid(W, (nw,)), {"long_name": "BVP decision vector"}),
            "w_size": (dims, grid(w_size)),
            "nodes": (dims + ("segment",), grid(N, (ns,)),
                      {"long_name": "shooting intervals per segment"}),
        }
        for k, arr in self.floats.items():
            v[k] = (dims, grid(arr))
        v["solve_time"] = (dims, grid(self.floats["solve_time"]), {"units": "s"})
        v["computed_at"] = (dims, grid(self.floats["computed_at"]),
                            {"units": "s", "long_name": "Unix time (UTC) the point was solved"})
        units = {s.name: s.unit for s in sys.states}
        for k, arr in self.measures.items():
            attrs = {}
            state = self.problem.roll_state if k == "max_roll" else (
                k[len("max_abs_"):] if k.startswith("max_abs_") else None)
            if state is not None:
                attrs = {"long_name": f"largest |{state}| over the orbit",
                         "units": units.get(state, "")}
            v[k] = (dims, grid(arr), attrs)
        attrs = self.attrs()
        attrs["complete"] = int(complete)
        attrs["front"] = json.dumps(self.front)
        return xr.Dataset(v, coords=coords, attrs=attrs)

    def load(self, ds) -> None:
        """Take over the points of a dataset written by :meth:`to_dataset`."""
        words = [tuple(str(s).split()) for s in np.asarray(ds["sequence_words"].values)]
        flat = {k: np.asarray(ds[k].values).reshape(self.n, *ds[k].shape[len(self.shape):])
                for k in ds.data_vars if ds[k].dims[: len(self.shape)] == tuple(
                    a.name for a in self.axes)}
        self.status[:] = flat["status"]
        # a failed point (a solver error, a lost worker) and one nothing reached are not
        # findings: this run tries them again (a point a region now reaches is solved)
        self.status[np.isin(self.status, (Status.FAILED, Status.NOT_REACHED))] = Status.PENDING
        self.message[:] = [str(m) for m in flat["message"]]
        self.wave[:] = flat["wave"]
        self.seed_from[:] = flat["seed_from"]
        self.words = []
        sid = flat["sequence_id"]
        for i in range(self.n):
            self.sequence_id[i] = self.word_id(words[sid[i]]) if sid[i] >= 0 else -1
            k = int(flat["w_size"][i])
            self.w[i] = flat["w"][i, :k].astype(float).copy() if k else None
            self.nodes[i] = tuple(int(x) for x in flat["nodes"][i] if x > 0)
        self.z0[:] = flat["z0"]
        self.q0[:] = flat["q0"]
        m = self.nmult
        self.mult[:] = flat["multiplier_re"][:, :m] + 1j * flat["multiplier_im"][:, :m]
        self.stable[:] = flat["stable"].astype(bool)
        self.admissible[:] = flat["admissible"].astype(bool)
        self.iterations[:] = flat["iterations"]
        self.attempts[:] = flat["attempts"]
        self.half_strides[:] = flat["half_strides"]
        for k in self.floats:
            self.floats[k][:] = flat[k]
        for k in self.measures:
            if k in flat:
                self.measures[k][:] = flat[k]
        front = ds.attrs.get("front", "null")
        self.front = json.loads(front) if isinstance(front, str) else None


def _axis_attrs(system: HybridSystem, name: str) -> dict:
    if name == "energy":
        return {"long_name": "energy of the gait", "units": "J"}
    p = system.parameter(name)
    return {"long_name": p.description or name, "units": p.unit}


def _version() -> str:
    from edubot_opt import __version__

    return __version__


# =================================================================== files
#: per-point variables every sweep file holds (leading dimensions: the grid's)
_POINT_VARS = ("status", "message", "sequence_id", "z0", "q0", "multiplier_re",
               "multiplier_im", "stable", "admissible", "iterations", "attempts", "wave",
               "seed_from", "w", "w_size", "nodes", "half_strides", *_FLOAT_VARS)
#: attributes not covered by the checksum (they hold it)
_CHECKSUM_ATTRS = ("sha256", "checksums")


def _plain(value):
    """An attribute value as plain JSON data (netCDF returns NumPy scalars and arrays)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _variable_digest(name: str, var) -> str:
    """SHA-256 of a variable's name, dimensions, values and attributes.

    The values are hashed in a canonical form (integers and flags as int64,
    floats as float64 with one NaN, strings as UTF-8), so the digest of a dataset
    and of its netCDF3 round trip are the same.
    """
    a = np.asarray(var.values)
    if a.dtype.kind in "OUS":
        data = "\x1f".join(v.decode() if isinstance(v, bytes) else str(v)
                            for v in a.ravel()).encode("utf-8")
    elif a.dtype.kind in "biu":
        data = np.ascontiguousarray(a, dtype="<i8").tobytes()
    else:
        f = np.ascontiguousarray(a, dtype="<f8")
        data = np.where(np.isnan(f), np.nan, f).tobytes()
    head = json.dumps([name, list(var.dims), list(a.shape), a.dtype.kind in "OUS",
                       {k: _plain(v) for k, v in var.attrs.items()}],
                      sort_keys=True, default=str)
    return hashlib.sha256(head.encode("utf-8") + b"\0" + data).hexdigest()


def _dataset_digests(ds) -> tuple[dict[str, str], str]:
    """Per-variable digests and the digest of the whole (attributes and variable digests)."""
    per = {str(k): _variable_digest(str(k), ds[k]) for k in sorted(ds.variables, key=str)}
    attrs = {k: _plain(v) for k, v in ds.attrs.items() if k not in _CHECKSUM_ATTRS}
    whole = json.dumps({"attrs": attrs, "variables": per}, sort_keys=True, default=str)
    return per, hashlib.sha256(whole.encode("utf-8")).hexdigest()


def save_sweep(ds, path: str | os.PathLike) -> Path:
    """Write a sweep dataset to ``path`` as netCDF3, atomically (temporary file, rename).

    The file carries the SHA-256 of its content (attributes ``sha256`` and, per
    variable, ``checksums``), verified by :func:`load_sweep`.
    """
    ds = ds.copy()
    ds.attrs = {k: v for k, v in ds.attrs.items() if k not in _CHECKSUM_ATTRS}
    per, whole = _dataset_digests(ds)
    ds.attrs["checksums"] = json.dumps(per, sort_keys=True)
    ds.attrs["sha256"] = whole
    data = ds.to_netcdf(None, engine="scipy")
    data = bytes(data) if not isinstance(data, bytes) else data
    path = Path(path)
    if str(path.parent) and not path.parent.is_dir():
        raise PersistenceError(f"cannot write {str(path)!r}: the directory "
                               f"{str(path.parent)!r} does not exist")
    return write_atomic(path, lambda fh: fh.write(data), binary=True)


def load_sweep(path: str | os.PathLike):
    """Load a sweep file written by :func:`run_sweep` (fully into memory), verified.

    Raises
    ------
    PersistenceError
        When the file is missing, unreadable or not a sweep of this schema
        version, lacks a variable, holds an unknown status code or a non-finite
        value where a converged point needs a number, or fails its checksum
        (edited or damaged); the message names the variable.
    """
    import xarray as xr

    path = Path(path)
    src = repr(str(path))
    if not path.is_file():
        raise PersistenceError(f"sweep file {src} does not exist")
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
        with xr.open_dataset(io.BytesIO(raw), engine="scipy", decode_times=False) as ds:
            ds = ds.load()
    except (OSError, ValueError, TypeError, KeyError, IndexError, MemoryError) as exc:
        raise PersistenceError(f"{src} is not a readable netCDF sweep file: "
                               f"{' '.join(str(exc).split())}") from None
    if ds.attrs.get("schema") != SCHEMA:
        raise PersistenceError(f"{src} is not an edubot_opt sweep (schema "
                               f"{ds.attrs.get('schema')!r}, expected {SCHEMA!r})")
    version = _plain(ds.attrs.get("schema_version"))
    if version != SCHEMA_VERSION:
        newer = (" (written by a newer edubot_opt?)" if isinstance(version, int)
                 and version > SCHEMA_VERSION else
                 " (written before sweep files carried a checksum: run the sweep again)")
        raise PersistenceError(f"{src} has sweep schema version {version}; this version "
                               f"reads {SCHEMA_VERSION}{newer}")
    _check_content(ds, src)
    return ds


def _check_content(ds, src: str) -> None:
    """Structure, values and checksum of a loaded sweep (``PersistenceError`` naming what)."""
    attr = "grid"
    try:
        dims = tuple(str(a["name"]) for a in json.loads(ds.attrs[attr]))
        attr = "checksums"
        stored = json.loads(ds.attrs[attr])
        if not isinstance(stored, dict):
            raise TypeError(attr)
        attr = "sha256"
        digest = str(ds.attrs[attr])
    except (KeyError, TypeError, ValueError):
        raise PersistenceError(f"{src}: attribute {attr!r} is missing or malformed (not a "
                               "complete sweep file)") from None
    for k in (*_POINT_VARS, "sequence_words", *stored):
        if k not in ds.variables:
            raise PersistenceError(f"{src}: variable {k!r} is missing")
    for k in _POINT_VARS:
        if tuple(ds[k].dims[: len(dims)]) != dims:
            raise PersistenceError(f"{src}: variable {k!r} has dimensions {ds[k].dims}, "
                                   f"expected the grid's {dims} first")
    st = np.asarray(ds["status"].values)
    codes = [int(c) for c in Status]
    bad = ~np.isin(st, codes)
    if np.any(bad):
        i = int(np.flatnonzero(bad.ravel())[0])
        raise PersistenceError(f"{src}: variable 'status' holds {_plain(st.ravel()[i])!r} at "
                               f"{_where(ds, dims, i)}, not a status code "
                               f"({', '.join(f'{int(c)} {c.label}' for c in Status)})")
    conv = (st == int(Status.CONVERGED)).ravel()
    for k in ("z0", "q0", "spectral_radius", "period"):
        try:
            a = np.asarray(ds[k].values, float).reshape(conv.size, -1)
        except (TypeError, ValueError):
            raise PersistenceError(f"{src}: variable {k!r} does not hold numbers") from None
        bad = conv & ~np.all(np.isfinite(a), axis=1)
        if np.any(bad):
            raise PersistenceError(f"{src}: variable {k!r} is not finite at the converged "
                                   f"point {_where(ds, dims, int(np.flatnonzero(bad)[0]))}")
    for k, d in stored.items():
        if _variable_digest(k, ds[k]) != d:
            raise PersistenceError(f"{src}: variable {k!r} does not match its checksum (the "
                                   "file was edited or damaged)")
    if _dataset_digests(ds)[1] != digest:
        extra = sorted(set(map(str, ds.variables)) - set(stored))
        what = (f"variable {extra[0]!r} was added" if extra else
                "its attributes were edited or damaged")
        raise PersistenceError(f"{src}: checksum mismatch: {what}")


def _where(ds, dims, i: int) -> str:
    idx = np.unravel_index(i, tuple(ds.sizes[d] for d in dims))
    return ", ".join(f"{d} = {float(ds[d].values[k]):g}" for d, k in zip(dims, idx, strict=True))


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """SIGINT/SIGTERM during the block take effect after it (a save is never cut short)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    sigs = (signal.SIGINT, signal.SIGTERM)
    old = {s: signal.getsignal(s) for s in sigs}
    for s in sigs:
        signal.signal(s, lambda signum, frame: got.append(signum))
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if got:
            signal.raise_signal(got[0])


class SweepLockedError(PersistenceError):
    """Another process is writing the same sweep file."""


class _OutputLock:
    """An exclusive lock on ``OUT.lock`` while a sweep writes ``OUT``.

    ``flock`` is released by the kernel when its holder dies, however it dies, so
    a lock left by a killed sweep is never stale; the file names the holder
    (PID, host, start time) for the message of a second writer.
    """

    def __init__(self, out) -> None:
        self.path = None if out is None else Path(str(out) + ".lock")
        self.fd: int | None = None

    def __enter__(self) -> _OutputLock:
        if self.path is None or not self.path.parent.is_dir():
            return self  # no output, or _open_output names the missing directory
        import fcntl
        import socket

        out = str(self.path)[: -len(".lock")]
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise PersistenceError(f"cannot write {out!r}: cannot create its lock file "
                                       f"{str(self.path)!r}: {exc.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = ""
                with contextlib.suppress(OSError):
                    holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
                os.close(fd)
                raise SweepLockedError(
                    f"{out!r} is being written by another sweep ({holder or 'unknown process'}"
                    f"; lock {str(self.path)!r}); wait for it to finish or give another "
                    "output file") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # its last holder removed it in between: lock the new one
        stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()} since {stamp}\n".encode(),
                  0)
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.path)
            os.close(self.fd)
            self.fd = None


def _check_same(ds, store: _Store, path) -> None:
    """Refuse to resume into a file of another problem, grid or settings."""
    mine = store.attrs()
    what = {"model": "model", "gait": "gait", "problem": "problem settings (model options, "
            "gait seed, fixed parameters, solver options)", "parameters": "fixed parameters",
            "grid": "grid", "ties": "ties"}
    for key, label in what.items():
        theirs = ds.attrs.get(key)
        if theirs != mine[key]:
            def short(s):
                s = str(s)
                return s if len(s) <= 160 else s[:157] + "..."
            raise SweepMismatchError(
                f"{str(path)!r} holds a sweep with another {label} ({short(theirs)}, this "
                f"sweep: {short(mine[key])}); give another output file or the same settings")


# =================================================================== driver
@dataclass(frozen=True)
class SweepProgress:
    """Passed to the ``progress`` callback after every finished task."""

    done: int  #: points with a result (stored ones included)
    total: int
    new: int  #: points computed in this call
    counts: Mapping[str, int]
    wave: int
    #: points without a result yet (those no region reaches are recorded as ``not_reached``
    #: at the end, unsolved)
    pending: int = 0
    #: points this call may still solve: those running, those a converged or running point
    #: reaches through points without a result, and restarts still to come (at most
    #: ``pending``; ``new + reachable`` is what this call solves if all of them converge)
    reachable: int = 0


@dataclass
class SweepResult:
    """Outcome of :func:`run_sweep`.

    Attributes
    ----------
    dataset
        The sweep as an :class:`xarray.Dataset` (see the module docstring).
    path
        Where it was saved (``None`` without ``out``).
    complete
        Every point has a definitive result: none pending (``max_points``, an
        interrupt) and none ``failed`` (a solver error or a lost worker, tried
        again by the next run with the same file).
    computed, skipped
        Points solved by this call; points that had a result in the existing file.
    solves
        BVP solves tried by this call (every seed and re-discovery counts).
    elapsed
        Wall time of this call (s), backend start-up included.
    backend, workers
        Where the points were solved.
    success, status, message
        Whether every point has a result (:class:`SweepStatus`), and the counts in words.
    """

    dataset: object
    path: Path | None
    complete: bool
    computed: int
    skipped: int
    solves: int
    elapsed: float
    backend: str
    workers: int
    #: points left ``failed`` although every front was run (0 after ``max_points``)
    failed: int = 0

    @property
    def status(self) -> SweepStatus:
        if self.complete:
            return SweepStatus.COMPLETE
        return SweepStatus.FAILED if self.failed else SweepStatus.PARTIAL

    @property
    def success(self) -> bool:
        """Every grid point has a definitive result (whatever it is: see :meth:`counts`)."""
        return self.complete

    @property
    def message(self) -> str:
        counts = ", ".join(f"{v} {k}" for k, v in self.counts().items() if v)
        return f"{self.status.value}: {counts or 'no points'}"

    def counts(self) -> dict[str, int]:
        """Points per status label."""
        st = np.asarray(self.dataset["status"].values).ravel()
        return {s.label: int(np.sum(st == int(s))) for s in Status}

    def sequences(self) -> dict[str, int]:
        """Converged points per event word."""
        ds = self.dataset
        words = [str(s) for s in np.asarray(ds["sequence_words"].values)]
        st = np.asarray(ds["status"].values).ravel()
        sid = np.asarray(ds["sequence_id"].values).ravel()
        out: dict[str, int] = {}
        for k, word in enumerate(words):
            n = int(np.sum((sid == k) & (st == int(Status.CONVERGED))))
            if n:
                out[word] = n
        return out

    def to_dict(self) -> dict:
        ds = self.dataset
        st = np.asarray(ds["status"].values)
        return {
            "path": None if self.path is None else str(self.path),
            "complete": self.complete, "computed": self.computed, "skipped": self.skipped,
            "solves": self.solves, "elapsed": self.elapsed, "backend": self.backend,
            "workers": self.workers, "status": self.status.value, "counts": self.counts(),
            "sequences": self.sequences(),
            "stable": int(np.sum(np.asarray(ds["stable"].values)
                                 & (st == int(Status.CONVERGED)))),
        }


def _neighbour_table(shape: tuple[int, ...]) -> np.ndarray:
    """``(n, 2 * ndim)`` flat indices of each point's neighbours along the axes (-1: none)."""
    n = int(np.prod(shape))
    idx = np.array(np.unravel_index(np.arange(n), shape)).T
    cols = []
    for ax, s in enumerate(shape):
        for d in (-1, 1):
            k = idx.copy()
            k[:, ax] += d
            ok = (k[:, ax] >= 0) & (k[:, ax] < s)
            flat = np.full(n, -1, np.int64)
            flat[ok] = np.ravel_multi_index(tuple(k[ok].T), shape)
            cols.append(flat)
    table = np.stack(cols, axis=1)
    table.sort(axis=1)  # -1 first, then by flat index: the seed order
    return table


def _validate_grid(problem: SweepProblem, axes, ties):
    sys = problem.system
    if not axes:
        raise OptionError("a sweep needs at least one grid axis")
    names = [a.name for a in axes]
    valid = ", ".join(sys.parameter_names)
    energy_ok = problem.energy is None
    for a in axes:
        if names.count(a.name) > 1:
            raise OptionError(f"grid parameter {a.name} is given twice")
        if a.name == "energy":
            if not energy_ok:
                raise OptionError("grid energy: the problem already fixes the energy "
                                  f"({problem.energy:g}); sweep energy or fix it, not both")
            problem._check_energy_output()
            continue
        if a.name not in sys.parameter_names:
            raise ParameterError(f"grid parameter {a.name!r} is not a parameter of "
                                 f"{sys.name}; valid names: {valid}")
        if a.name in problem.params:
            raise OptionError(f"{a.name} is both swept (grid) and fixed (params = "
                              f"{problem.params[a.name]:g}); give one")
    seen = set()
    for t in ties:
        if t.name not in sys.parameter_names:
            raise ParameterError(f"tie {t}: {t.name!r} is not a parameter of {sys.name}; "
                                 f"valid names: {valid}")
        if t.source not in names or t.source == "energy":
            raise OptionError(f"tie {t}: the source {t.source!r} must be a swept parameter "
                              f"({', '.join(n for n in names if n != 'energy')})")
        if t.name in names:
            raise OptionError(f"tie {t}: {t.name} is swept itself")
        if t.name in problem.params:
            raise OptionError(f"tie {t}: {t.name} is also fixed (params = "
                              f"{problem.params[t.name]:g}); give one")
        if t.name in seen:
            raise OptionError(f"{t.name} is tied twice")
        seen.add(t.name)


def _point_values(axes, ties, shape, i) -> dict[str, float]:
    idx = np.unravel_index(i, shape)
    vals = {a.name: a.values[k] for a, k in zip(axes, idx, strict=True)}
    for t in ties:
        vals[t.name] = t.factor * vals[t.source]
    return vals


def _start_points(problem, axes, shape, starts) -> list[int]:
    """Grid points nearest the base parameters (in grid steps) and the given starts."""
    base = problem.system.param_dict(problem.values({}))
    out = []
    for pt in [None, *starts]:
        idx = []
        for a in axes:
            if pt is not None and a.name in pt:
                target = float(pt[a.name])
            elif a.name == "energy":
                target = problem.energy if problem.energy is not None else a.values[0]
            else:
                target = base[a.name]
            idx.append(int(np.argmin(np.abs(np.asarray(a.values) - target))))
        i = int(np.ravel_multi_index(idx, shape))
        if i not in out:
            out.append(i)
    return out


def _chunks(items: list, n_chunks: int) -> list[list]:
    n_chunks = max(1, min(n_chunks, len(items)))
    return [list(c) for c in np.array_split(np.array(items, dtype=object), n_chunks) if len(c)]


def _grid_parameters(problem: SweepProblem, axes, ties, store: _Store):
    """Every point's parameter vector and energy, validated before any work."""
    n, shape = store.n, store.shape
    P = np.empty((n, problem.system.np))
    energies: list[float | None] = [problem.energy] * n
    for i in range(n):
        vals = _point_values(axes, ties, shape, i)
        try:
            P[i] = problem.values(vals)
        except ParameterError as exc:  # one line names the bad value
            where = ", ".join(f"{k} = {v:g}" for k, v in vals.items())
            raise ParameterError(f"grid point {where}: {exc}") from None
        if "energy" in vals:
            energies[i] = float(vals["energy"])
    return P, energies


def _open_output(out, store: _Store) -> Path | None:
    """The output path, checked; the points of an existing file are loaded into ``store``."""
    path = None if out is None else Path(out)
    if path is not None:
        if path.is_dir():
            raise PersistenceError(f"output {str(path)!r} is a directory; give a file name")
        if str(path.parent) and not path.parent.is_dir():
            raise PersistenceError(f"output {str(path)!r}: the directory "
                                   f"{str(path.parent)!r} does not exist")
        if path.exists():
            ds_old = load_sweep(path)
            _check_same(ds_old, store, path)
            store.load(ds_old)
    return path


def _make_backend(name: str, opt: SweepOptions, doc: dict, client, executor):
    if name == "serial":
        return _SerialBackend()
    if name == "processes":
        backend = _PoolBackend(opt.n_workers(), executor, opt.worker_retries)
        backend.warm(doc)
        return backend
    return _DaskBackend(opt.scheduler, client, opt.connect_timeout)


class _Sweep:
    """The fronts of one :func:`run_sweep` call over a store, and their book-keeping."""

    def __init__(self, store: _Store, P: np.ndarray, energies: list, start_pts: list[int],
                 opt: SweepOptions, path: Path | None,
                 progress: Callable[[SweepProgress], None] | None) -> None:
        self.store, self.P, self.energies, self.start_pts = store, P, energies, start_pts
        self.opt, self.path, self.progress = opt, path, progress
        self.nbrs = _neighbour_table(store.shape)
        self.dispatched = self.solves = 0
        self.touched: set[int] = set()
        self.exhausted = False  #: no front is left: every point was tried or is unreachable
        self.last_save = time.monotonic()

    @property
    def complete(self) -> bool:
        """Every point has a definitive status (none pending, none failed)."""
        return self.exhausted and not np.any(
            np.isin(self.store.status, (Status.PENDING, Status.FAILED)))

    def counts(self) -> dict[str, int]:
        return {s.label: int(np.sum(self.store.status == int(s))) for s in Status}

    def save(self) -> None:
        if self.path is not None:
            ds = self.store.to_dataset(self.complete)
            with _signals_deferred():
                # a second Ctrl-C during the write waits for it: the file is whole
                save_sweep(ds, self.path)
            self.last_save = time.monotonic()

    def open_points(self) -> np.ndarray:
        """Points a neighbour may still seed: pending, or tried from scratch only."""
        store = self.store
        return (store.status == Status.PENDING) | (
            (store.status != Status.CONVERGED) & (store.seed_from == SEED_SCRATCH))

    def next_front(self) -> tuple[str, int, list[int]] | None:
        """``(kind, wave, points)`` of the next front, by the rules of the module docstring."""
        store, opt, nbrs = self.store, self.opt, self.nbrs
        pending = store.status == Status.PENDING
        if store.front is not None and store.front["kind"] == "scratch":
            # a restart (or start) front is solved as a whole: resume it; the points of
            # neighbour fronts are derived from the converged points (the same ones)
            pts = [i for i in store.front["points"] if pending[i]]
            if pts:
                return store.front["kind"], store.front["wave"], pts
        conv = store.status == Status.CONVERGED
        # front of a point: one after the earliest front among its converged neighbours
        nw = np.where(nbrs >= 0, np.where(conv[nbrs] & (nbrs >= 0), store.wave[nbrs],
                                          np.iinfo(np.int32).max), np.iinfo(np.int32).max)
        first = nw.min(axis=1)
        cand = self.open_points() & (first < np.iinfo(np.int32).max)
        if np.any(cand):
            k = int(first[cand].min()) + 1
            return "neighbour", k, [int(i) for i in np.nonzero(cand & (first == k - 1))[0]]
        nxt = int(store.wave.max()) + 1 if np.any(store.wave >= 0) else 0
        fresh = [i for i in self.start_pts if pending[i]]
        if fresh and nxt == 0:
            return "scratch", 0, fresh
        if opt.restart_stride and (opt.islands or not np.any(conv)):
            s = opt.restart_stride
            idx = np.array(np.unravel_index(np.arange(store.n), store.shape))
            on = pending & np.all(idx % s == 0, axis=0)
            lattice = sorted({int(i) for i in np.nonzero(on)[0]} | set(fresh))
            if lattice:
                return "scratch", nxt, lattice
        if fresh:
            return "scratch", nxt, fresh
        return None

    def tasks_for(self, kind: str, wave: int, pts: list[int]) -> list[_Task]:
        return [self.task_for(kind, wave, i) for i in pts]

    def task_for(self, kind: str, wave: int, i: int) -> _Task:
        """Point ``i`` solved in front ``wave``: from scratch, or seeded by its converged
        neighbours of front ``wave - 1`` (at most ``neighbours``, by flat index)."""
        store, P, energies = self.store, self.P, self.energies
        if kind == "scratch":
            seeds: tuple[_Seed, ...] = (_Seed("scratch"),)
        else:
            conv = store.status == Status.CONVERGED
            cand = [int(j) for j in self.nbrs[i] if j >= 0 and conv[j]
                    and store.wave[j] == wave - 1]
            seeds = tuple(_Seed("neighbour", j, store.words[store.sequence_id[j]],
                                store.nodes[j], store.w[j], store.q0[j].copy(), P[j],
                                energies[j])
                          for j in cand[: self.opt.neighbours])
        return _Task(i, P[i], energies[i], seeds, self.opt.fallback)

    def ready(self, running: Mapping[int, int]) -> list[tuple[int, int]]:
        """``(wave, point)`` of the open points whose front and seeds are final.

        An open point with a converged neighbour belongs to front ``k``, one after
        the earliest front among its converged neighbours, once no neighbour still
        being solved (``running``: point -> its front) or still open can end up
        converged in a front before ``k``: its seeds (the converged neighbours of
        front ``k - 1``) are then those the front-by-front order gives, whatever
        finished first. The bound on an open point's front is the shortest path to
        it from a converged or running point through open points (each of them
        may yet converge), cut off at the largest ``k`` asked about.
        """
        store, nbrs = self.store, self.nbrs
        big = np.iinfo(np.int32).max // 2
        n = store.n
        run = np.zeros(n, bool)
        run_wave = np.full(n, big, np.int64)
        if running:
            idx = np.fromiter(running.keys(), np.int64, len(running))
            run[idx] = True
            run_wave[idx] = np.fromiter(running.values(), np.int64, len(running))
        conv = (store.status == Status.CONVERGED) & ~run
        opened = self.open_points() & ~run
        has = nbrs >= 0
        nb = np.where(has, nbrs, 0)
        conv_wave = np.where(conv, store.wave.astype(np.int64), big)
        k = np.where(has, conv_wave[nb], big).min(axis=1) + 1
        cand = opened & (k < big)
        if not np.any(cand):
            return []
        kmax = int(k[cand].max())
        bound = np.minimum(conv_wave, run_wave)
        while True:  # relax the open points' bounds (values >= kmax block nothing)
            m = np.where(has, bound[nb], big).min(axis=1) + 1
            new = np.where(opened & (m < kmax) & (m < bound), m, bound)
            if np.array_equal(new, bound):
                break
            bound = new
        unresolved = np.where(run | opened, bound, big)
        low = np.where(has, unresolved[nb], big).min(axis=1)
        ok = cand & (low >= k)
        return sorted((int(k[i]), int(i)) for i in np.nonzero(ok)[0])

    def reachable(self, running: Mapping[int, int] | None = None) -> int:
        """Points without a result that this call may still solve.

        Those a converged or running point reaches through open points, and the
        restart lattice where restarts are still to come; the others will be
        ``not_reached``, never solved.
        """
        from scipy import ndimage

        store, nbrs = self.store, self.nbrs
        pending = store.status == Status.PENDING
        run = np.zeros(store.n, bool)
        run[list(running or ())] = True
        opened = self.open_points() & ~run
        source = (store.status == Status.CONVERGED) | run
        has = nbrs >= 0
        # the open regions (connected along the axes) that touch a converged or running point
        labels, _ = ndimage.label(opened.reshape(store.shape),
                                  ndimage.generate_binary_structure(len(store.shape), 1))
        labels = labels.ravel()
        touch = opened & np.any(has & source[np.where(has, nbrs, 0)], axis=1)
        out = np.isin(labels, np.unique(labels[touch])) & opened & pending
        opt = self.opt
        if store.front is not None and store.front.get("kind") == "scratch":
            out[[i for i in store.front["points"] if pending[i]]] = True
        if opt.restart_stride and (opt.islands or not np.any(store.status == Status.CONVERGED)):
            s = opt.restart_stride
            idx = np.array(np.unravel_index(np.arange(store.n), store.shape))
            out |= pending & np.all(idx % s == 0, axis=0)
        if not np.any(store.wave >= 0):
            out[[i for i in self.start_pts if pending[i]]] = True
        n = int(np.sum(out & ~run))
        limit = self.opt.max_points or math.inf
        return int(min(n, max(0, limit - self.dispatched)))

    def mark_unreached(self) -> None:
        """Nothing converged reaches the pending points: record why (never tried, so
        ``not_reached``, not ``no_gait``); the sweep has no front left."""
        store, opt = self.store, self.opt
        failed = bool(np.any(store.status == Status.FAILED))
        for i in np.nonzero(store.status == Status.PENDING)[0]:
            store.status[i] = Status.NOT_REACHED
            store.message[i] = (
                "not reached: no converged neighbour (the gait's regions found do not "
                "extend here)" + (f", and no gait from scratch on the restart lattice "
                                  f"(stride {opt.restart_stride})"
                                  if opt.restart_stride and opt.islands else "")
                + ("; some points failed, a region may reach this one when they are tried "
                   "again" if failed else ""))
            store.floats["computed_at"][i] = time.time()
        store.front = None
        self.exhausted = True

    def record(self, chunk, res, waves: Mapping[int, int]) -> None:
        """Record a finished chunk (its points solved in front ``waves[i]``)."""
        store = self.store
        if isinstance(res, Exception):
            text = (str(res) if isinstance(res, _LostWorker) else
                    f"task failed: {type(res).__name__}: {' '.join(str(res).split())}")
            res = [PointOutcome(t.index, Status.FAILED, text) for t in chunk]
        for r in res:
            store.record(r, waves[r.index])
            self.solves += r.attempts
            self.touched.add(r.index)

    def report(self, wave: int, running: Mapping[int, int] | None = None) -> None:
        running = running or {}
        if self.progress is not None:
            store = self.store
            pending = int(np.sum(store.status == Status.PENDING))
            self.progress(SweepProgress(store.n - pending, store.n, len(self.touched),
                                        self.counts(), wave, pending,
                                        len(running) + self.reachable(running)))

    def checkpoint(self) -> None:
        if (self.path is not None
                and time.monotonic() - self.last_save >= self.opt.checkpoint_seconds):
            self.save()

    def run_front(self, backend, doc: dict, front: tuple[str, int, list[int]],
                  limit: float) -> None:
        """Solve (up to ``limit`` dispatched points of) a front from scratch, as a whole."""
        store = self.store
        kind, wave, pts = front
        pts = pts[: int(min(len(pts), limit - self.dispatched))]
        store.front = {"kind": kind, "wave": wave, "points": front[2]}
        tasks = self.tasks_for(kind, wave, pts)
        feed = _Feed(_chunks(tasks, backend.workers * self.opt.chunks_per_worker))
        self.dispatched += len(tasks)
        # a lone start point is solved here while the workers start up (same code,
        # same numbers); everything after it goes to the backend
        runner = _SerialBackend() if kind == "scratch" and len(tasks) == 1 else backend
        waves = {t.index: wave for t in tasks}
        for chunk, res in runner.run(doc, feed):
            self.record(chunk, res, waves)
            self.report(wave)
        self.checkpoint()

    def run_dataflow(self, backend, doc: dict, limit: float) -> None:
        """Solve the points seeded by neighbours, each as soon as its seeds are final.

        A point is dispatched the moment :meth:`ready` says its front and seeds
        can no longer change, so no worker waits for a whole front to finish; the
        seeds, and so the results, are those of the front-by-front order on every
        backend and worker count. Runs until no point is ready or running, or
        ``limit`` points are dispatched.
        """
        store = self.store
        running: dict[int, int] = {}
        feed = _Feed()
        # a batch of ready points is split for load balance against per-task overhead
        n_split = backend.workers * self.opt.chunks_per_worker

        def dispatch() -> None:
            room = limit - self.dispatched
            if room <= 0:
                return
            todo = self.ready(running)
            todo = todo[: int(min(len(todo), room))]
            if not todo:
                return
            tasks = []
            for k, i in todo:
                running[i] = k
                tasks.append(self.task_for("neighbour", k, i))
            self.dispatched += len(tasks)
            for c in _chunks(tasks, n_split):
                feed.put(c)
            store.front = {"kind": "neighbour", "wave": min(running.values()),
                           "points": sorted(running)}

        dispatch()
        for chunk, res in backend.run(doc, feed):
            waves = {t.index: running.pop(t.index) for t in chunk}
            self.record(chunk, res, waves)
            dispatch()
            self.report(max(waves.values()), running)
            self.checkpoint()
        store.front = None

    def run(self, backend, doc: dict) -> None:
        """Fronts until none is left (``complete``) or ``max_points`` are dispatched."""
        limit = self.opt.max_points or math.inf
        while True:
            front = self.next_front()
            if front is None:
                self.mark_unreached()
                return
            if self.dispatched >= limit:
                return
            if front[0] == "neighbour":
                self.run_dataflow(backend, doc, limit)
            else:
                self.run_front(backend, doc, front, limit)


def run_sweep(
    problem: SweepProblem,
    grid: Sequence[GridAxis] | GridAxis,
    ties: Sequence[Tie] = (),
    options: SweepOptions | None = None,
    out: str | os.PathLike | None = None,
    *,
    starts: Iterable[Mapping[str, float]] = (),
    progress: Callable[[SweepProgress], None] | None = None,
    client=None,
    executor=None,
) -> SweepResult:
    """Solve ``problem``'s gait at every point of ``grid``.

    Parameters
    ----------
    problem
        Model, gait and fixed parameters (:class:`SweepProblem`).
    grid
        The swept parameters (:class:`GridAxis`; see :func:`parse_grid`), the
        dataset's dimensions in this order.
    ties
        Parameters that follow swept ones (:class:`Tie`).
    options
        :class:`SweepOptions`.
    out
        netCDF file. If it exists, its points are kept and skipped (it must be a
        sweep of the same problem and grid, else :class:`SweepMismatchError`).
    starts
        Extra start points (parameter mappings; the nearest grid points are
        solved from scratch first, like the point nearest the base parameters).
    progress
        Called with a :class:`SweepProgress` after every finished task.
    client
        A ``dask.distributed.Client`` to use (the ``'dask'`` backend).
    executor
        A ``concurrent.futures`` executor to use for the ``'processes'`` backend
        (its workers must be able to import this package).

    Returns
    -------
    SweepResult

    Raises
    ------
    EdubotOptError
        Bad grid, tie, option or parameter value (before anything is solved),
        or an existing ``out`` of another sweep.
    """
    t_start = time.perf_counter()
    opt = options or SweepOptions()
    axes = (grid,) if isinstance(grid, GridAxis) else tuple(grid)
    ties = tuple(ties)
    for a in axes:
        if not isinstance(a, GridAxis):
            raise OptionError(f"grid entries must be GridAxis (see parse_grid), got {a!r}")
    _validate_grid(problem, axes, ties)
    store = _Store(problem, axes, ties)
    P, energies = _grid_parameters(problem, axes, ties, store)
    starts = list(starts)
    for s in starts:
        unknown = set(s) - {a.name for a in axes}
        if unknown:
            raise OptionError(f"start point {dict(s)}: {sorted(unknown)[0]!r} is not a swept "
                              "parameter")
    start_pts = _start_points(problem, axes, store.shape, starts)
    with _OutputLock(out):
        path = _open_output(out, store)
        skipped = int(np.sum(store.status != Status.PENDING))
        doc = {**problem.document(), "verify": opt.verify, "rediscover": opt.rediscover,
               "substeps": opt.substeps}
        backend_name = opt.resolved_backend(client)
        sweep = _Sweep(store, P, energies, start_pts, opt, path, progress)
        backend = None
        finished = False
        try:
            with signals.converting():
                backend = _make_backend(backend_name, opt, doc, client, executor)
                sweep.run(backend, doc)
            finished = True
        finally:
            try:
                if finished:
                    sweep.save()
                else:
                    # an interrupt or an error keeps everything finished so far (a failing
                    # save must not hide why the sweep stopped)
                    with contextlib.suppress(Exception):
                        sweep.save()
            finally:
                if backend is not None:
                    # interrupted: running tasks are abandoned, not waited for
                    backend.close(abandon=not finished)
    failed = int(np.sum(store.status == Status.FAILED))
    return SweepResult(store.to_dataset(sweep.complete), path, sweep.complete,
                       len(sweep.touched), skipped, sweep.solves,
                       time.perf_counter() - t_start, backend_name,
                       1 if backend is None else int(backend.workers),
                       failed=failed if sweep.exhausted else 0)

