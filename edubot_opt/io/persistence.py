"""Save, load and resume continuation branches as self-describing JSON files.

A branch file is plain JSON (no pickle, nothing executable)::

    {
      "schema": "edubot_opt.branch",
      "schema_version": 1,
      "written_by": {"package": "edubot_opt", "version": "..."},
      "sha256": "<hex digest of the canonical JSON of payload>",
      "payload": {
        "model": {"name", "family", "info", "state_names", "parameter_names", "chart_names"},
        "param", "parameters", "target", "energy", "energy_output", "status", "message",
        "options", "transcription", "transcription_options", "solve_options",
        "points": [...], "special_points": [...],
        "partners": [<payload>, ...]
      }
    }

``model.info`` is the model's construction record (:attr:`HybridSystem.info`,
e.g. ``{'family': 'edubot', 'variant': 'damped', ...}``); a factory registered
with :func:`register_model_factory` for its ``family`` rebuilds the model from
it. Every point stores its parameter value, event sequence, touchdown state
``z0``, chart coordinates ``q0``, durations, period, Floquet multipliers
(``re``, ``im`` and ``abs``, which is redundant and optional on load),
stability, spectral radius, error estimate, residual, orbit measures,
shooting nodes, decision vector ``w`` and tangent. Floats are written with
:func:`repr` precision, so they load back bit for bit; the non-finite ones (a
NaN error estimate of an unverified special point) are written as
``{"$float": "NaN"}`` to keep the file strict JSON.

``partners`` are the branches met at special points (the partner of a
nonsmooth fold), each a nested payload of the same form; a file without the
key (written before partners were stored) loads with none.

The canonical JSON of the payload (sorted keys, no whitespace, ASCII) is
hashed with SHA-256: a file changed by hand or damaged on disk is rejected on
load. The checksum detects accidents and edits, it is not a signature.

:func:`save_branch` writes to a temporary file in the target's directory,
flushes and fsyncs it and renames it over the target (:func:`os.replace`), so
an interrupted save leaves the previous file intact. :func:`resume_branch`
rebuilds the model and the BVP of the last point, re-solves it from its stored
decision vector and continues the branch from there.

Two-parameter curves (:class:`~edubot_opt.continuation.curve.Curve`) use the
same format under the schema ``edubot_opt.curve`` (:func:`save_curve`,
:func:`load_curve`, :func:`resume_curve`): the payload adds the curve's
``kind``, ``param2``, ``boundary``, ``bounds``, ``scale`` and ``elapsed``, and
every point its ``param2``, ``condition`` (critical multiplier, eigenvector,
angle, or the boundary's value) and ``x`` (the curve's unknowns). Each loader
refuses the other schema with a message that names what the file holds.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import asdict, fields, replace
from pathlib import Path

import numpy as np

from edubot_opt.continuation import (
    Branch,
    BranchPoint,
    BranchStatus,
    ContinuationOptions,
    SpecialPoint,
    continue_gait,
)
from edubot_opt.continuation.curve import (
    Curve,
    CurveKind,
    CurveOptions,
    CurvePoint,
    continue_curve,
)
from edubot_opt.core.errors import EdubotOptError, PersistenceError
from edubot_opt.core.files import write_atomic
from edubot_opt.core.jsonio import multiplier_record
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.model.registry import model_from_info, register_model_factory
from edubot_opt.orbit.solve import GaitSolver, SolveOptions
from edubot_opt.orbit.transcription import TranscriptionOptions

__all__ = [
    "SCHEMA", "SCHEMA_VERSION", "register_model_factory", "model_from_info", "branch_document",
    "branch_from_document", "save_branch", "load_branch", "resume_branch", "encode_value",
    "decode_value", "payload_digest", "reject_constant", "read_document",
    "check_document", "CURVE_SCHEMA", "CURVE_SCHEMA_VERSION", "curve_document",
    "curve_from_document", "save_curve", "load_curve", "resume_curve", "point_solution",
]

SCHEMA = "edubot_opt.branch"
SCHEMA_VERSION = 1
#: largest accepted difference between a re-solved resume point and the stored one
RESUME_TOL = 1e-9
#: schema of a two-parameter curve file (:func:`save_curve`): the branch format, each point
#: with both parameters and its defining condition, and the curve's kind and boundary
CURVE_SCHEMA = "edubot_opt.curve"
CURVE_SCHEMA_VERSION = 1
#: what each schema is and what reads it, for the message that refuses the other one
_SCHEMA_READERS = {
    SCHEMA: "a one-parameter branch (edubot-opt continue --out; load_branch)",
    CURVE_SCHEMA: "a two-parameter curve (edubot-opt curve --out; load_curve)",
}





# ---------------------------------------------------------------- encoding
def encode_value(obj, where: str):
    """JSON-ready copy of ``obj``: arrays to lists, non-finite floats tagged."""
    if obj is None or isinstance(obj, (str, bool)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        if math.isfinite(v):
            return v
        return {"$float": "NaN" if math.isnan(v) else ("Infinity" if v > 0 else "-Infinity")}
    if isinstance(obj, np.ndarray):
        return encode_value(obj.tolist(), where)
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise PersistenceError(f"cannot store {where}: key {k!r} is not a string")
            out[k] = encode_value(v, f"{where}.{k}")
        return out
    if isinstance(obj, (list, tuple)):
        return [encode_value(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    raise PersistenceError(f"cannot store {where}: value of type {type(obj).__name__}")


_NONFINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def decode_value(obj):
    """Inverse of :func:`encode_value` for the tagged non-finite floats."""
    if isinstance(obj, dict):
        if len(obj) == 1 and "$float" in obj and obj["$float"] in _NONFINITE:
            return _NONFINITE[obj["$float"]]
        return {k: decode_value(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [decode_value(v) for v in obj]
    return obj


def _canonical(payload) -> bytes:
    return json.dumps(payload, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False).encode("ascii")


def payload_digest(payload) -> str:
    """SHA-256 of the canonical JSON of ``payload`` (sorted keys, no spaces, ASCII)."""
    return hashlib.sha256(_canonical(payload)).hexdigest()


def _multiplier_doc(z: complex) -> dict:
    """:func:`multiplier_record` of ``z``, with non-finite parts kept (not null).

    The reader needs ``re`` and ``im`` back bit for bit; ``encode_value`` writes the
    non-finite ones with its lossless marker. ``abs`` is for readers of the
    file and is ignored on load (files without it load the same).
    """
    exact = {"re": z.real, "im": z.imag, "abs": abs(z)}
    return {k: float(exact[k]) if v is None else v for k, v in multiplier_record(z).items()}


def _point_doc(p: BranchPoint) -> dict:
    mult = np.asarray(p.multipliers, complex)
    return {
        "param": float(p.param),
        "sequence": [str(e) for e in p.sequence],
        "touchdown": np.asarray(p.z0, float),
        "section": np.asarray(p.q0, float),
        "durations": np.asarray(p.durations, float),
        "period": float(p.period),
        "multipliers": [_multiplier_doc(complex(z)) for z in mult],
        "stable": bool(p.stable),
        "spectral_radius": float(p.spectral_radius),
        "error_estimate": float(p.error_estimate),
        "residual": float(p.residual),
        "measures": {str(k): float(v) for k, v in p.measures.items()},
        "nodes": [int(k) for k in p.nodes],
        "w": None if p.w is None else np.asarray(p.w, float),
        "tangent": None if p.tangent is None else np.asarray(p.tangent, float),
        # a curve point also carries the second parameter and its defining condition
        **({"param2": float(p.param2), "condition": dict(p.condition),
            "x": None if p.x is None else np.asarray(p.x, float)}
           if isinstance(p, CurvePoint) else {}),
    }


def _context(branch: Branch, system: HybridSystem | None) -> dict:
    """Model description and solver settings of ``branch`` (from its solutions if any)."""
    sol = next((p.solution for p in reversed(branch.points) if p.solution is not None), None)
    stored = branch.stored
    if system is None and sol is not None:
        system = sol.system
    if system is not None:
        if system.name != branch.model:
            raise PersistenceError(f"branch belongs to model {branch.model!r}, "
                                   f"not to {system.name!r}")
        sec = system.section
        model = {
            "name": system.name,
            "family": system.info.get("family"),
            "info": encode_value(dict(system.info), "system.info"),
            "state_names": list(system.state_names),
            "parameter_names": list(system.parameter_names),
            "chart_names": list(sec.chart_names) if sec is not None else [],
        }
    elif "model" in stored:
        model = stored["model"]
    else:
        raise PersistenceError(f"cannot describe the model {branch.model!r} of the branch: no "
                               "point carries a solution and the branch was not loaded from a "
                               "file (save_branch takes system=)")
    ctx = {"model": model,
           "energy_output": stored.get("energy_output"),
           "transcription_options": stored.get("transcription_options"),
           "solve_options": stored.get("solve_options")}
    if sol is not None:
        ctx["energy_output"] = sol.bvp.energy
        ctx["transcription_options"] = asdict(sol.bvp.options)
        if sol.solver is not None:
            ctx["solve_options"] = asdict(sol.solver.options)
    return ctx


def _payload(branch: Branch, system: HybridSystem | None) -> dict:
    """The (unencoded) payload of ``branch``, its partner branches nested in it."""
    ctx = _context(branch, system)
    index = {id(p): i for i, p in enumerate(branch.points)}
    specials = []
    for s in branch.special_points:
        i = index.get(id(s.point)) if s.point is not None else None
        specials.append({
            "type": str(s.type),
            "param": float(s.param),
            # a special point that *is* a branch point is stored by reference
            "point_index": i,
            "point": None if s.point is None or i is not None else _point_doc(s.point),
            "info": dict(s.info),
        })
    payload = {
        "model": ctx["model"],
        "param": branch.param,
        "parameters": {str(k): float(v) for k, v in branch.params.items()},
        "target": None if branch.target is None else float(branch.target),
        "energy": None if branch.energy is None else float(branch.energy),
        "energy_output": ctx["energy_output"],
        "status": branch.status.value,
        "message": branch.message,
        "options": asdict(branch.options),
        "transcription": dict(branch.transcription),
        "transcription_options": ctx["transcription_options"],
        "solve_options": ctx["solve_options"],
        "points": [_point_doc(p) for p in branch.points],
        "special_points": specials,
        # branches met at special points (the partner of a nonsmooth fold); files
        # written before partners were stored have none
        "partners": [_payload(b, system) for b in branch.partners],
    }
    if isinstance(branch, Curve):
        kind = branch.kind
        bounds = branch.bounds or branch.stored.get("bounds")
        payload.update({
            "kind": kind.value if isinstance(kind, CurveKind) else str(kind),
            "param2": branch.param2,
            "boundary": dict(branch.boundary or {}),
            "bounds": None if bounds is None else
            {str(k): [float(v[0]), float(v[1])] for k, v in dict(bounds).items()},
            "elapsed": float(branch.elapsed),
            "scale": [float(v) for v in branch.scale],
        })
    return payload


def branch_document(branch: Branch, system: HybridSystem | None = None) -> dict:
    """The JSON document (schema, version, checksum, payload) of ``branch``.

    Parameters
    ----------
    branch
        A branch from :func:`~edubot_opt.continuation.engine.continue_gait` or :func:`load_branch`.
    system
        The model, when no point of the branch carries a solution.

    Returns
    -------
    dict
        Strict-JSON-ready (no NaN literals).
    """
    from edubot_opt import __version__

    payload = encode_value(_payload(branch, system), "branch")
    return {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "written_by": {"package": "edubot_opt", "version": __version__},
        "sha256": payload_digest(payload),
        "payload": payload,
    }


# ---------------------------------------------------------------- decoding
class _Reader:
    """Typed access to a decoded payload; errors name the file and the key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, where: str, what: str) -> PersistenceError:
        return PersistenceError(f"{self.source}: {where}: {what}")

    def get(self, d, key: str, where: str):
        if not isinstance(d, dict):
            raise self.error(where, f"expected an object, got {type(d).__name__}")
        if key not in d:
            raise self.error(where, f"missing key {key!r}")
        return d[key]

    def num(self, d, key: str, where: str, optional: bool = False) -> float | None:
        v = self.get(d, key, where)
        if v is None and optional:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.error(f"{where}.{key}", f"expected a number, got {v!r}")
        return float(v)

    def text(self, d, key: str, where: str, optional: bool = False) -> str | None:
        v = self.get(d, key, where)
        if v is None and optional:
            return None
        if not isinstance(v, str):
            raise self.error(f"{where}.{key}", f"expected a string, got {v!r}")
        return v

    def obj(self, d, key: str, where: str, optional: bool = False) -> dict | None:
        v = self.get(d, key, where)
        if v is None and optional:
            return None
        if not isinstance(v, dict):
            raise self.error(f"{where}.{key}", f"expected an object, got {type(v).__name__}")
        return v

    def array(self, d, key: str, where: str, optional: bool = False) -> np.ndarray | None:
        v = self.get(d, key, where)
        if v is None and optional:
            return None
        if not isinstance(v, list) or any(
                isinstance(x, bool) or not isinstance(x, (int, float)) for x in v):
            raise self.error(f"{where}.{key}", "expected a list of numbers")
        return np.array(v, dtype=float)

    def strings(self, d, key: str, where: str) -> list[str]:
        v = self.get(d, key, where)
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise self.error(f"{where}.{key}", "expected a list of strings")
        return v

    def options(self, d, key: str, where: str, cls, optional: bool = False):
        v = self.obj(d, key, where, optional)
        if v is None:
            return None
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(v) - known)
        if unknown:
            raise self.error(f"{where}.{key}", f"unknown {cls.__name__} fields {unknown}")
        try:
            return cls(**v)
        except (EdubotOptError, TypeError) as exc:
            raise self.error(f"{where}.{key}", str(exc)) from exc

    def status(self, d, where: str) -> BranchStatus:
        v = self.text(d, "status", where)
        try:
            return BranchStatus(v)
        except ValueError:
            raise self.error(f"{where}.status", f"{v!r} is not one of "
                             f"{[s.value for s in BranchStatus]}") from None

    def point(self, d, where: str, nx: int | None, curve: bool = False) -> BranchPoint:
        if not isinstance(d, dict):
            raise self.error(where, "expected an object")
        mult = self.get(d, "multipliers", where)
        if not isinstance(mult, list):
            raise self.error(f"{where}.multipliers", "expected a list")
        ms = [complex(self.num(m, "re", f"{where}.multipliers[{i}]"),
                      self.num(m, "im", f"{where}.multipliers[{i}]")) for i, m in enumerate(mult)]
        z0 = self.array(d, "touchdown", where)
        if nx is not None and z0.shape != (nx,):
            raise self.error(f"{where}.touchdown", f"expected {nx} states, got {z0.size}")
        nodes = self.get(d, "nodes", where)
        if not isinstance(nodes, list) or not all(
                isinstance(k, int) and not isinstance(k, bool) for k in nodes):
            raise self.error(f"{where}.nodes", "expected a list of integers")
        stable = self.get(d, "stable", where)
        if not isinstance(stable, bool):
            raise self.error(f"{where}.stable", f"expected true or false, got {stable!r}")
        measures = self.obj(d, "measures", where)
        for k in measures:
            self.num(measures, k, f"{where}.measures")
        extra = {}
        if curve:
            extra = {"param2": self.num(d, "param2", where),
                     "condition": self.obj(d, "condition", where),
                     "x": self.array(d, "x", where, optional=True)}
        return (CurvePoint if curve else BranchPoint)(
            **extra,
            param=self.num(d, "param", where),
            sequence=tuple(self.strings(d, "sequence", where)),
            z0=z0,
            q0=self.array(d, "section", where),
            durations=self.array(d, "durations", where),
            period=self.num(d, "period", where),
            multipliers=np.array(ms, dtype=complex),
            stable=stable,
            spectral_radius=self.num(d, "spectral_radius", where),
            error_estimate=self.num(d, "error_estimate", where),
            residual=self.num(d, "residual", where),
            measures={k: float(v) for k, v in measures.items()},
            w=self.array(d, "w", where, optional=True),
            tangent=self.array(d, "tangent", where, optional=True),
            nodes=tuple(nodes),
        )


def check_document(doc, source: str, schema: str = SCHEMA, version: int = SCHEMA_VERSION,
                   what: str = "branch") -> dict:
    """Schema, version and checksum of a parsed ``what`` document; returns the raw payload.

    Raises
    ------
    PersistenceError
        Another schema or version, a missing key, or a payload that fails its checksum.
    """
    if not isinstance(doc, dict):
        raise PersistenceError(f"{source}: not an edubot_opt {what} file (the JSON top level is "
                               f"a {type(doc).__name__}, not an object)")
    got = doc.get("schema")
    if got != schema:
        known = _SCHEMA_READERS.get(got) if isinstance(got, str) else None
        hint = f"; it holds {known}" if known else ""
        raise PersistenceError(f"{source}: not an edubot_opt {what} file (schema {got!r}, "
                               f"expected {schema!r}){hint}")
    stored = doc.get("schema_version")
    if isinstance(stored, bool) or not isinstance(stored, int):
        raise PersistenceError(f"{source}: schema_version {stored!r} is not an integer")
    if stored != version:
        newer = " (written by a newer edubot_opt?)" if stored > version else ""
        raise PersistenceError(f"{source}: schema_version {stored} is not supported{newer}; "
                               f"this edubot_opt reads schema_version {version}")
    for key in ("sha256", "payload"):
        if key not in doc:
            raise PersistenceError(f"{source}: missing key {key!r}")
    payload = doc["payload"]
    if not isinstance(payload, dict):
        raise PersistenceError(f"{source}: payload: expected an object")
    try:
        digest = payload_digest(payload)
    except ValueError as exc:  # a NaN/Infinity literal cannot be canonicalised
        raise PersistenceError(f"{source}: payload is not strict JSON: {exc}") from exc
    if doc["sha256"] != digest:
        raise PersistenceError(f"{source}: checksum mismatch: the payload was modified or "
                               f"damaged (stored sha256 {doc['sha256']!r}, computed {digest!r})")
    return payload


def _branch_from_payload(raw: dict, source: str, w: str, curve: bool = False) -> Branch:
    """The branch (``curve``: the :class:`Curve`) of a checked, still encoded payload
    (``w``: its place, for messages)."""
    if not isinstance(raw, dict):
        raise PersistenceError(f"{source}: {w}: expected an object")
    payload = decode_value(raw)
    r = _Reader(source)
    model = r.obj(payload, "model", w)
    r.text(model, "name", f"{w}.model")
    r.obj(model, "info", f"{w}.model")
    state_names = r.strings(model, "state_names", f"{w}.model")
    r.strings(model, "parameter_names", f"{w}.model")
    nx = len(state_names)
    params = r.obj(payload, "parameters", w)
    for k in params:
        r.num(params, k, f"{w}.parameters")
    pts = r.get(payload, "points", w)
    if not isinstance(pts, list):
        raise r.error(f"{w}.points", "expected a list")
    points = [r.point(p, f"{w}.points[{i}]", nx, curve) for i, p in enumerate(pts)]
    sps = r.get(payload, "special_points", w)
    if not isinstance(sps, list):
        raise r.error(f"{w}.special_points", "expected a list")
    specials = []
    for i, s in enumerate(sps):
        where = f"{w}.special_points[{i}]"
        idx = r.get(s, "point_index", where)
        if idx is not None:
            if isinstance(idx, bool) or not isinstance(idx, int) or not 0 <= idx < len(points):
                raise r.error(f"{where}.point_index", f"{idx!r} is not a point index")
            pt = points[idx]
        else:
            pd = r.get(s, "point", where)
            pt = None if pd is None else r.point(pd, f"{where}.point", nx, curve)
        specials.append(SpecialPoint(r.text(s, "type", where), r.num(s, "param", where), pt,
                                     r.obj(s, "info", where)))
    extra: dict = {}
    bounds = None
    if curve:
        kind = r.text(payload, "kind", w)
        try:
            extra["kind"] = CurveKind(kind)
        except ValueError:
            raise r.error(f"{w}.kind", f"{kind!r} is not one of "
                          f"{[k.value for k in CurveKind]}") from None
        extra["param2"] = r.text(payload, "param2", w)
        extra["boundary"] = r.obj(payload, "boundary", w)
        bounds = r.obj(payload, "bounds", w, optional=True)
        for k, v in (bounds or {}).items():
            if not (isinstance(v, list) and len(v) == 2 and all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
                raise r.error(f"{w}.bounds.{k}", f"expected [low, high], got {v!r}")
        bounds = {k: (float(v[0]), float(v[1])) for k, v in (bounds or {}).items()}
        extra["bounds"] = bounds
        extra["elapsed"] = r.num(payload, "elapsed", w)
        scale = r.array(payload, "scale", w) if "scale" in payload else np.zeros(0)
        if scale.size not in (0, 2) or not np.all(scale > 0):
            raise r.error(f"{w}.scale", f"expected two positive numbers, got {scale.tolist()}")
        extra["scale"] = tuple(float(v) for v in scale)
    branch = (Curve if curve else Branch)(
        **extra,
        model=r.text(model, "name", f"{w}.model"),
        param=r.text(payload, "param", w),
        params={k: float(v) for k, v in params.items()},
        options=r.options(payload, "options", w, CurveOptions if curve else ContinuationOptions),
        points=points,
        special_points=specials,
        status=r.status(payload, w),
        message=r.text(payload, "message", w),
        target=r.num(payload, "target", w, optional=True),
        energy=r.num(payload, "energy", w, optional=True),
        transcription=r.obj(payload, "transcription", w),
    )
    context = {
        "model": raw["model"],  # encoded form, written back unchanged
        "energy_output": r.text(payload, "energy_output", w, optional=True),
        "transcription_options": r.obj(payload, "transcription_options", w, optional=True),
        "solve_options": r.obj(payload, "solve_options", w, optional=True),
    }
    # validate the stored solver settings now rather than at resume time
    r.options(payload, "transcription_options", w, TranscriptionOptions, optional=True)
    r.options(payload, "solve_options", w, SolveOptions, optional=True)
    if curve:
        context["bounds"] = bounds
    branch.stored = context
    partners = payload.get("partners", [])
    if not isinstance(partners, list):
        raise r.error(f"{w}.partners", "expected a list")
    branch.partners = [_branch_from_payload(raw["partners"][i], source, f"{w}.partners[{i}]")
                       for i in range(len(partners))]
    return branch


def branch_from_document(doc, source: str = "<document>") -> Branch:
    """Rebuild a :class:`~edubot_opt.continuation.branch.Branch` from a parsed branch document.

    Parameters
    ----------
    doc
        The parsed JSON (see :func:`branch_document`).
    source
        Name used in error messages (the file name).

    Returns
    -------
    Branch
        Points and special points rebuilt, with ``solution=None``.

    Raises
    ------
    PersistenceError
        Wrong schema or version, checksum mismatch, missing or malformed keys.
    """
    return _branch_from_payload(check_document(doc, source), source, "payload")


def curve_document(curve: Curve, system: HybridSystem | None = None) -> dict:
    """The JSON document (schema ``edubot_opt.curve``, version, checksum, payload) of ``curve``.

    The payload is that of :func:`branch_document` with, in addition, the curve's
    ``kind``, ``param2``, ``boundary`` (the event-sequence boundary it follows, if
    any) and ``bounds``, and every point's ``param2`` and ``condition``.

    Parameters
    ----------
    curve
        A curve from :func:`~edubot_opt.continuation.curve.continue_curve` or
        :func:`load_curve`.
    system
        The model, when no point of the curve carries a solution.
    """
    from edubot_opt import __version__

    if not isinstance(curve, Curve):
        raise PersistenceError(f"curve_document needs a Curve, got a {type(curve).__name__} "
                               "(a one-parameter branch is saved with save_branch)")
    payload = encode_value(_payload(curve, system), "curve")
    return {
        "schema": CURVE_SCHEMA,
        "schema_version": CURVE_SCHEMA_VERSION,
        "written_by": {"package": "edubot_opt", "version": __version__},
        "sha256": payload_digest(payload),
        "payload": payload,
    }


def curve_from_document(doc, source: str = "<document>") -> Curve:
    """Rebuild a :class:`~edubot_opt.continuation.curve.Curve` from its parsed document.

    Raises
    ------
    PersistenceError
        Wrong schema (a branch file names itself) or version, checksum mismatch,
        missing or malformed keys.
    """
    raw = check_document(doc, source, CURVE_SCHEMA, CURVE_SCHEMA_VERSION, "curve")
    return _branch_from_payload(raw, source, "payload", curve=True)


# ------------------------------------------------------------- save / load
def save_branch(branch: Branch, path: str | os.PathLike, system: HybridSystem | None = None
                ) -> Path:
    """Write ``branch`` to ``path`` atomically.

    The document goes to a temporary file in the same directory, is flushed
    and fsynced, and replaces ``path`` with :func:`os.replace`; an interrupted
    save leaves the previous file (if any) untouched and removes the temporary.

    Parameters
    ----------
    branch
        The branch to save.
    path
        Target file (conventionally ``*.json``).
    system
        The model, needed only when no point of the branch carries a solution
        and the branch was not loaded from a file.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    if isinstance(branch, Curve):
        raise PersistenceError("save_branch got a two-parameter Curve; save it with save_curve")
    return _write_document(branch_document(branch, system), Path(path))


def save_curve(curve: Curve, path: str | os.PathLike, system: HybridSystem | None = None
               ) -> Path:
    """Write ``curve`` to ``path`` atomically (as :func:`save_branch` writes a branch).

    Parameters
    ----------
    curve
        The curve to save (:func:`curve_document` gives the format).
    path
        Target file (conventionally ``*.json``).
    system
        The model, needed only when no point carries a solution and the curve
        was not loaded from a file.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    return _write_document(curve_document(curve, system), Path(path))


def _write_document(doc: dict, path: Path) -> Path:
    """Write ``doc`` as strict JSON to ``path`` atomically and durably."""
    def dump(fh):
        json.dump(doc, fh, indent=1, ensure_ascii=True, allow_nan=False)
        fh.write("\n")

    write_atomic(path, dump, encoding="ascii")
    with contextlib.suppress(OSError, AttributeError):  # make the rename durable (POSIX)
        dfd = os.open(path.parent if str(path.parent) else ".", os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    return path


def reject_constant(name: str):
    """``json.load(parse_constant=...)`` hook: NaN and Infinity are not strict JSON."""
    raise ValueError(f"non-standard JSON constant {name}")


def load_branch(path: str | os.PathLike) -> Branch:
    """Read a branch saved by :func:`save_branch`.

    Parameters
    ----------
    path
        The branch file.

    Returns
    -------
    Branch
        Points and special points rebuilt (``solution=None``); the model
        description and solver settings are kept for :func:`save_branch` and
        :func:`resume_branch`.

    Raises
    ------
    PersistenceError
        The file cannot be read, is not (complete) JSON, has another schema or
        an unsupported version, fails its checksum, or lacks keys. The message
        names the file and what is wrong.
    """
    return branch_from_document(read_document(path, "branch"), str(path))


def load_curve(path: str | os.PathLike) -> Curve:
    """Read a curve saved by :func:`save_curve`.

    Returns
    -------
    Curve
        Points (:class:`~edubot_opt.continuation.curve.CurvePoint`, with
        ``solution=None``) and special points rebuilt; the model description,
        solver settings and bounds are kept for :func:`save_curve` and
        :func:`resume_curve`.

    Raises
    ------
    PersistenceError
        As :func:`load_branch`; a branch file is refused with a message that says so.
    """
    return curve_from_document(read_document(path, "curve"), str(path))


def read_document(path: str | os.PathLike, what: str):
    """The parsed strict JSON of the ``what`` file ``path`` (errors name the file).

    Raises
    ------
    PersistenceError
        The file cannot be read or is not strict JSON (truncated, damaged, NaN).
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PersistenceError(f"{source}: cannot read the {what} file: {exc}") from exc
    try:
        return json.loads(text, parse_constant=reject_constant)
    except ValueError as exc:
        raise PersistenceError(f"{source}: not a valid JSON file (truncated or damaged?): "
                               f"{exc}") from exc


# ------------------------------------------------------------------ resume
def _resume_solution(branch: Branch, ctx: dict, source: str, point: BranchPoint | None = None,
                     what: str = "the last point", admissible: bool = True):
    """Re-solve ``point`` (default the last) of a loaded branch or curve from its stored ``w``.

    ``admissible=False`` accepts a converged orbit that fails the admissibility
    check (a special point on a sequence boundary grazes it by construction).
    """
    last = branch.points[-1] if point is None else point
    if last.w is None:
        raise PersistenceError(f"{source}: {what} stores no decision vector w, so it cannot "
                               "be solved again")
    model = decode_value(ctx["model"])
    system = model_from_info(model.get("info", {}), name=branch.model)
    if list(system.parameter_names) != list(model.get("parameter_names", [])):
        raise PersistenceError(f"{source}: the rebuilt model {system.name!r} has parameters "
                               f"{system.parameter_names}, the file {model.get('parameter_names')}")
    if ctx["transcription_options"] is not None:
        tr = TranscriptionOptions(**ctx["transcription_options"])
    else:
        tr = TranscriptionOptions(**{k: branch.transcription[k] for k in
                                     ("steps_per_node", "closing") if k in branch.transcription})
    sopt = SolveOptions(**ctx["solve_options"]) if ctx["solve_options"] is not None else None
    solver = GaitSolver(system, last.sequence, tr, ctx["energy_output"], sopt,
                        nodes=last.nodes or None)
    params = dict(branch.params)
    energy = branch.energy
    if branch.param == "energy":
        energy = last.param
    else:
        params[branch.param] = last.param
    w = last.w
    if isinstance(last, CurvePoint):  # a curve point moves both parameters
        params[branch.param2] = last.param2
    sol = solver.solve(system.param_vector(params), w, energy=energy)
    if not (sol.success if admissible else sol.converged):
        raise PersistenceError(f"{source}: {what} ({branch.param} = {last.param!r}) "
                               f"does not re-solve: {sol.message}")
    dz = float(np.max(np.abs(sol.z0 - last.z0)))
    if not dz < RESUME_TOL:
        raise PersistenceError(f"{source}: {what}, solved again, differs from the stored one "
                               f"(max |dz0| = {dz:.3g} >= {RESUME_TOL:g}); the model or solver "
                               "settings are not those the branch was computed with")
    return sol


def point_solution(branch: Branch, point: BranchPoint, source: str | None = None,
                   admissible: bool = True):
    """The gait of a stored ``point`` of a loaded ``branch`` (or curve), solved again.

    The model is rebuilt from the stored description and the point's BVP from
    its sequence and shooting nodes; the solve starts from its stored decision
    vector and must reproduce its touchdown state to ``RESUME_TOL`` (e.g. to
    start a curve at a special point of a branch file:
    :func:`~edubot_opt.continuation.curve.curve_start` needs solutions). With
    ``admissible=False`` a converged orbit that fails its admissibility check is
    accepted (a sequence-change point lies on the boundary).

    Returns
    -------
    GaitSolution
        Also stored as ``point.solution``.

    Raises
    ------
    PersistenceError
        The model cannot be rebuilt, or the point does not re-solve to the stored one.
    """
    if point.solution is not None:
        return point.solution
    source = source or f"branch of {branch.model}"
    sol = _resume_solution(branch, _context(branch, None), source, point,
                           f"the point at {branch.param} = {point.param:.10g}", admissible)
    point.solution = sol
    return sol


def _resume_start(path_or_obj, cls, load, what: str):
    """``(branch or curve, solution of its last point)``: loaded from a file if need be,
    the last point re-solved from its stored unknowns when it has no solution."""
    if isinstance(path_or_obj, cls):
        obj, source = path_or_obj, f"{what} of {path_or_obj.model}"
    else:
        obj, source = load(path_or_obj), str(path_or_obj)
    if not obj.points:
        raise PersistenceError(f"{source}: the {what} has no points to resume from")
    last = obj.points[-1]
    if last.solution is None:
        # the event monitors compare the next point with this one
        last.solution = _resume_solution(obj, _context(obj, None), source)
    return obj, last.solution


def resume_branch(
    path_or_branch: str | os.PathLike | Branch,
    to: float | None = None,
    options: ContinuationOptions | None = None,
    progress: Callable[[float], None] | None = None,
    on_point: Callable[[Branch], None] | None = None,
) -> Branch:
    """Continue a saved (or loaded) branch from its last point.

    The model is rebuilt from the stored description, the BVP of the last
    point from its sequence and shooting nodes, and the last point is
    re-solved from its stored decision vector; it must reproduce the stored
    touchdown state to ``RESUME_TOL``. The branch then continues with
    :func:`~edubot_opt.continuation.engine.continue_gait`, appending its points.

    Parameters
    ----------
    path_or_branch
        A branch file, or a branch (loaded or fresh).
    to
        Target parameter value; by default the branch's stored target.
    options
        :class:`~edubot_opt.continuation.branch.ContinuationOptions`; by default the
        stored ones. With ``scale = 0`` the arclength is scaled by the branch's
        first parameter value, as in the original run; the bound on sequence
        changes counts those the branch already went through.
    progress, on_point
        As in :func:`~edubot_opt.continuation.engine.continue_gait` (``on_point`` can
        save the branch after every point: ``lambda b: save_branch(b, path)``).

    Returns
    -------
    Branch
        The same branch object, with the new points, special points and status.

    Raises
    ------
    PersistenceError
        The file is invalid, the model cannot be rebuilt, or the last point
        does not re-solve to the stored one.
    """
    branch, sol = _resume_start(path_or_branch, Branch, load_branch, "branch")
    last = branch.points[-1]
    opt = options or branch.options
    run = opt
    if opt.scale == 0:
        run = replace(run, scale=max(abs(branch.points[0].param), 1e-12))
    done = sum(1 for s in branch.special_points
               if s.type == "sequence_change" and s.info.get("continued"))
    run = replace(run, max_sequence_changes=max(0, opt.max_sequence_changes - done))
    # the old end marker is no longer the end of the branch
    if branch.special_points and branch.special_points[-1].type == "end" and (
            branch.special_points[-1].point is last):
        branch.special_points.pop()
    target = to if to is not None else branch.target
    branch.target, branch.options = target, opt
    branch.status, branch.message = BranchStatus.RUNNING, ""
    return continue_gait(sol, branch.param, to=target, options=run, progress=progress,
                         branch=branch, on_point=on_point)


# ------------------------------------------------------------- resume a curve
def resume_curve(
    path_or_curve: str | os.PathLike | Curve,
    options: CurveOptions | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    callback: Callable[[Curve], None] | None = None,
    at: Mapping[str, tuple[float, ...]] | None = None,
) -> Curve:
    """Continue a saved (or loaded) two-parameter curve from its last point.

    The model and the gait BVP of the last point are rebuilt and re-solved from
    the stored decision vector (it must reproduce the stored touchdown state to
    ``RESUME_TOL``), then :func:`~edubot_opt.continuation.curve.continue_curve`
    (``curve=``) goes on from it in its direction of travel, with the stored
    curve unknowns ``x`` (eigenvector, ...) and arclength scales.

    Parameters
    ----------
    path_or_curve
        A curve file, or a curve (loaded or fresh).
    options
        :class:`~edubot_opt.continuation.curve.CurveOptions`; by default the
        stored ones. ``max_points`` counts the stored points.
    bounds
        ``{name: (low, high)}`` of the parameters; by default the stored bounds.
    callback
        Called with the whole curve (stored and new points) after every new point.
    at
        As in :func:`~edubot_opt.continuation.curve.continue_curve`: values of the
        parameters at which the new part of the curve places points.

    Returns
    -------
    Curve
        The same curve object: the stored points (the last one solved again),
        then the new ones, with the new special points, status and message.

    Raises
    ------
    PersistenceError
        The file is invalid, the model cannot be rebuilt, or the last point does
        not re-solve to the stored one.
    """
    curve, sol = _resume_start(path_or_curve, Curve, load_curve, "curve")
    opt = options or curve.options
    if bounds is None:
        bounds = curve.bounds or curve.stored.get("bounds")
    before = curve.elapsed
    out = continue_curve(sol, curve.kind, curve.param, curve.param2, bounds=bounds,
                         boundary=dict(curve.boundary) or None, options=opt, callback=callback,
                         at=at, curve=curve)
    out.elapsed = before + out.elapsed
    return out
