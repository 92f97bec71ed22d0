"""Save, load and summarise a diagram (:class:`~edubot_opt.study.diagram.Diagram`) as JSON.

A diagram file is plain JSON with the envelope of a branch file
(:mod:`edubot_opt.io.persistence`: schema, version, the package that wrote it
and the SHA-256 of the canonical payload)::

    {
      "schema": "edubot_opt.diagram", "schema_version": 1, "written_by": {...},
      "sha256": "...",
      "payload": {
        "model": {"name", "family", "info", "state_names", "parameter_names", "chart_names"},
        "param", "range": [lo, hi], "parameters", "options", "status", "message", "elapsed",
        "seeds": [...], "seeded": [...], "searches": [...],
        "branches": [{
          "id", "seed_key", "seed_param", "period", "origin", "parent", "merged",
          "words", "stability", "jumps", "status", "success", "message",
          "points": [...], "special_points": [...], "ends": [...],
          "halves": {"down": <branch document>, "up": <branch document>}
        }]
      }
    }

``points`` are the points of the family from its ``lo`` end to its ``hi`` end
in the schema of ``edubot-opt continue --json`` (``period`` is the orbit's
time period in s) plus ``half_strides``, the family's period in half-strides.
``jumps`` lists the located sequence changes across which the touchdown state
jumps (the re-posed orbit is another one). ``ends`` says, for each half,
where and why it ended, with the evidence (the end marker's record, the last
located sequence change). ``searches`` records every search for an orbit at
one value (the symmetric hop at ``k1 = k2``): found, with the orbit and the
families it meets, or not, with what was tried and why none exists.
``halves`` are the complete branch documents of
:func:`~edubot_opt.io.persistence.branch_document` (each with its own
checksum), from which :func:`load_diagram` rebuilds the branches, so a
diagram resumes like a branch.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, fields
from pathlib import Path

from edubot_opt.continuation import ContinuationOptions
from edubot_opt.core.errors import EdubotOptError, PersistenceError
from edubot_opt.core.files import write_atomic
from edubot_opt.core.jsonio import multipliers_json, to_jsonable
from edubot_opt.io.persistence import (
    branch_document,
    branch_from_document,
    check_document,
    decode_value,
    encode_value,
    payload_digest,
    read_document,
)
from edubot_opt.model.hybrid import HybridSystem
from edubot_opt.study.diagram import Diagram, DiagramBranch, DiagramOptions, DiagramStatus

__all__ = ["SCHEMA", "SCHEMA_VERSION", "point_record", "diagram_summary", "diagram_document",
           "diagram_from_document", "save_diagram", "load_diagram"]

SCHEMA = "edubot_opt.diagram"
SCHEMA_VERSION = 1


def point_record(pt, state_names, chart_names, half_strides: int) -> dict:
    """A branch point in the ``continue --json`` schema, plus ``half_strides``."""
    return {
        "param": float(pt.param),
        "touchdown": dict(zip(state_names, (float(v) for v in pt.z0), strict=True)),
        "section": dict(zip(chart_names, (float(v) for v in pt.q0), strict=True)),
        "multipliers": multipliers_json(pt.multipliers),
        "spectral_radius": float(pt.spectral_radius),
        "stable": bool(pt.stable),
        "sequence": list(pt.sequence),
        "period": float(pt.period),
        "durations": [float(v) for v in pt.durations],
        "residual": float(pt.residual),
        "error_estimate": float(pt.error_estimate),
        "measures": {k: float(v) for k, v in pt.measures.items()},
        "half_strides": int(half_strides),
    }


def _ends(fam: DiagramBranch) -> list[dict]:
    out = []
    for direction in ("down", "up"):
        half = fam.halves.get(direction)
        if half is None or not half.points:
            continue
        end = next((s for s in reversed(half.special_points) if s.type == "end"), None)
        change = next((s for s in reversed(half.special_points)
                       if s.type == "sequence_change"), None)
        evidence: dict = {}
        if end is not None:
            evidence["end"] = dict(end.info)
        if change is not None:
            evidence["last_sequence_change"] = {"param": float(change.param), **change.info}
        last = half.points[-1]
        out.append({"direction": direction, "status": half.status.value,
                    "success": half.success, "param": float(last.param),
                    "reason": (end.info.get("reason") if end is not None else half.status.value),
                    "message": half.message, "sequence": list(last.sequence),
                    "stable": bool(last.stable), "evidence": evidence})
    return out


def _special_record(sp, state_names, chart_names, period) -> dict:
    return {"type": sp.type, "param": float(sp.param),
            "point": None if sp.point is None else point_record(sp.point, state_names,
                                                                chart_names, period),
            "info": dict(sp.info)}


def _names(model: dict) -> tuple[list[str], list[str]]:
    return list(model["state_names"]), list(model["chart_names"])


def _model_record(diagram: Diagram, system: HybridSystem | None) -> dict:
    if system is not None:
        sec = system.section
        return {"name": system.name, "family": system.info.get("family"),
                "info": encode_value(dict(system.info), "system.info"),
                "state_names": list(system.state_names),
                "parameter_names": list(system.parameter_names),
                "chart_names": list(sec.chart_names) if sec is not None else []}
    for fam in diagram.branches:
        for half in fam.halves.values():
            doc = branch_document(half)
            return doc["payload"]["model"]
    stored = diagram.stored.get("model")
    if stored is None:
        raise PersistenceError("cannot describe the model of an empty diagram: pass system=")
    return stored


def diagram_summary(diagram: Diagram, system: HybridSystem | None = None) -> dict:
    """The diagram as JSON-ready data: every family with its points, special points and ends.

    This is the ``--json`` output of ``edubot-opt diagram`` and the payload of
    the file without the branch documents.
    """
    model = _model_record(diagram, system)
    states, chart = _names(model)
    opts = asdict(diagram.options)
    branches = []
    for fam in diagram.branches:
        branches.append({
            "id": fam.id, "seed_key": fam.seed_key, "seed_param": fam.seed_param,
            "period": fam.period, "origin": fam.origin, "parent": fam.parent,
            "label": fam.label,
            "merged": [dict(m) for m in fam.merged],
            "words": [list(w) for w in fam.words],
            "stability": fam.stability,
            "jumps": fam.jumps(),
            "status": fam.status.value, "success": fam.success, "message": fam.message,
            "points": [point_record(p, states, chart, fam.period) for p in fam.points],
            "special_points": [_special_record(s, states, chart, fam.period)
                               for s in fam.special_points if s.type != "end"],
            "ends": _ends(fam),
        })
    return {
        "model": model, "param": diagram.param, "range": [diagram.lo, diagram.hi],
        "parameters": dict(diagram.params), "options": opts,
        "status": diagram.status.value, "success": diagram.success,
        "message": diagram.message, "elapsed": diagram.elapsed,
        "seeds": [dict(s) for s in diagram.seeds], "seeded": list(diagram.seeded),
        "searches": [to_jsonable(dict(s)) for s in diagram.searches],
        "branches": branches,
    }


def diagram_document(diagram: Diagram, system: HybridSystem | None = None) -> dict:
    """The file document (schema, version, checksum, payload) of ``diagram``."""
    from edubot_opt import __version__

    payload = diagram_summary(diagram, system)
    for rec, fam in zip(payload["branches"], diagram.branches, strict=True):
        rec["halves"] = {d: branch_document(h, system) for d, h in fam.halves.items()}
    payload = encode_value(payload, "diagram")
    return {"schema": SCHEMA, "schema_version": SCHEMA_VERSION,
            "written_by": {"package": "edubot_opt", "version": __version__},
            "sha256": payload_digest(payload), "payload": payload}


def _options(raw: dict, source: str) -> DiagramOptions:
    try:
        cont = dict(raw["continuation"])
        known = {f.name for f in fields(ContinuationOptions)}
        rest = {k: v for k, v in raw.items() if k != "continuation"}
        return DiagramOptions(**rest, continuation=ContinuationOptions(
            **{k: v for k, v in cont.items() if k in known}))
    except (KeyError, TypeError, EdubotOptError) as exc:
        raise PersistenceError(f"{source}: payload.options: {exc}") from exc


def diagram_from_document(doc, source: str = "<document>") -> Diagram:
    """Rebuild a :class:`~edubot_opt.study.diagram.Diagram` from its document.

    The halves are rebuilt by :func:`~edubot_opt.io.persistence.branch_from_document`
    (points without solutions, resumable with
    :func:`~edubot_opt.io.persistence.resume_branch`).

    Raises
    ------
    PersistenceError
        Wrong schema or version, checksum mismatch, missing or malformed keys.
    """
    raw = check_document(doc, source, SCHEMA, SCHEMA_VERSION, "diagram")
    p = decode_value(raw)
    try:
        lo, hi = (float(v) for v in p["range"])
        d = Diagram(p["model"]["name"], p["param"], lo, hi,
                    {k: float(v) for k, v in p["parameters"].items()},
                    _options(p["options"], source),
                    seeds=[dict(s) for s in p["seeds"]], seeded=list(p["seeded"]),
                    # files written before point searches existed have none
                    searches=[dict(s) for s in p.get("searches", [])],
                    status=DiagramStatus(p["status"]), message=p["message"],
                    elapsed=float(p["elapsed"]))
        for i, rec in enumerate(raw["branches"]):
            fam = DiagramBranch(int(rec["id"]), rec["seed_key"], float(rec["seed_param"]),
                                int(rec["period"]), rec["origin"], parent=rec["parent"],
                                merged=[decode_value(m) for m in rec["merged"]])
            for direction, bdoc in rec["halves"].items():
                fam.halves[direction] = branch_from_document(
                    bdoc, f"{source}: branches[{i}].halves.{direction}")
            d.branches.append(fam)
    except (KeyError, TypeError, ValueError) as exc:
        raise PersistenceError(f"{source}: malformed diagram payload: {exc!r}") from exc
    d.stored = {"model": raw["model"]}
    return d


def save_diagram(diagram: Diagram, path: str | os.PathLike,
                 system: HybridSystem | None = None) -> Path:
    """Write ``diagram`` to ``path`` atomically (temporary file, fsync, rename)."""
    path = Path(path)
    doc = diagram_document(diagram, system)

    def dump(fh):
        json.dump(doc, fh, ensure_ascii=True, allow_nan=False, separators=(",", ":"))
        fh.write("\n")

    write_atomic(path, dump, encoding="ascii")
    return path


def load_diagram(path: str | os.PathLike) -> Diagram:
    """Read a diagram written by :func:`save_diagram` (see :func:`diagram_from_document`)."""
    return diagram_from_document(read_document(path, "diagram"), str(path))
