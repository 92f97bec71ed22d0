"""One JSON encoding of results: numpy values, complex numbers, enums, paths.

Every JSON a command prints or a result writes goes through :func:`to_jsonable`,
so a multiplier has one shape everywhere (``{"re", "im", "abs"}``), numpy
scalars become Python numbers and non-finite floats become ``null`` (strict
JSON has no NaN). Branch files keep their own lossless encoding of non-finite
floats (:mod:`edubot_opt.io.persistence`), because they must load back bit for
bit.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping
from enum import Enum
from typing import Any

import numpy as np

__all__ = ["to_jsonable", "multiplier_record", "multipliers_json", "dumps"]


def multiplier_record(z: complex) -> dict[str, float | None]:
    """A Floquet multiplier as ``{"re", "im", "abs"}`` (non-finite parts as None)."""
    z = complex(z)
    return {"re": _float(z.real), "im": _float(z.imag), "abs": _float(abs(z))}


def multipliers_json(values: Iterable[complex]) -> list[dict[str, float | None]]:
    """:func:`multiplier_record` of each value, in the given order."""
    return [multiplier_record(z) for z in values]


def _float(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def to_jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON values.

    Mappings (keys as strings), sequences and arrays become dicts and lists;
    numpy scalars Python numbers; non-finite floats ``None``; complex numbers
    :func:`multiplier_record`; enums their value; paths strings. Anything else
    is returned unchanged (and :func:`json.dumps` decides).
    """
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, Enum):
        return to_jsonable(obj.value)
    if isinstance(obj, (str, type(None))):
        return obj
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _float(obj)
    if isinstance(obj, (complex, np.complexfloating)):
        return multiplier_record(obj)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [to_jsonable(v) for v in obj]
    return obj


def dumps(obj: Any, indent: int | None = 2) -> str:
    """Strict JSON text of :func:`to_jsonable` ``(obj)`` (no NaN, keys in given order)."""
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False)
