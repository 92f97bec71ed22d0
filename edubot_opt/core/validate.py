"""Validators shared by every public entry point and options dataclass.

Each raises an :class:`~edubot_opt.core.errors.EdubotOptError` subclass whose
message names the input (``owner.name``), the value received and the valid
range, so a bad call from Python fails as clearly as a bad command line.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import numpy as np

from edubot_opt.core.errors import OptionError, StateError

__all__ = ["check_range", "check_choice", "check_count", "check_number", "check_vector"]


def _range_text(lower: float, upper: float, lower_strict: bool, upper_strict: bool) -> str:
    valid = []
    if lower > -math.inf:
        valid.append(f"{'>' if lower_strict else '>='} {lower:g}")
    if upper < math.inf:
        valid.append(f"{'<' if upper_strict else '<='} {upper:g}")
    return " and ".join(valid) or "finite"


def _is_real(value: object) -> bool:
    """A real number (Python or NumPy), not a bool, complex or array."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _is_integer(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def check_range(
    owner: str,
    name: str,
    value: float,
    lower: float = -math.inf,
    upper: float = math.inf,
    lower_strict: bool = False,
    upper_strict: bool = False,
    integer: bool = False,
    error: type[Exception] = OptionError,
) -> None:
    """Raise ``error`` unless ``lower <= value <= upper`` (strict if asked).

    ``integer=True`` also requires an integer (Python or NumPy; a bool is not one).
    """
    kind = "an integer" if integer else "a number"
    text = _range_text(lower, upper, lower_strict, upper_strict)
    ok = _is_integer(value) if integer else _is_real(value)
    if ok and not integer:
        ok = not math.isnan(value)
    if ok:
        ok = (value > lower if lower_strict else value >= lower) and (
            value < upper if upper_strict else value <= upper
        )
    if not ok:
        raise error(f"{owner}.{name} = {value!r} is invalid: must be {kind} {text}")


def check_choice(owner: str, name: str, value: object, choices: tuple) -> None:
    """Raise :class:`OptionError` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise OptionError(f"{owner}.{name} = {value!r} is invalid: must be one of {choices}")


def check_count(owner: str, name: str, value: object, lower: int = 0,
                upper: float = math.inf) -> int:
    """``value`` as an ``int`` if it is an integer in ``[lower, upper]``, else :class:`OptionError`.

    ``1.5``, ``True`` and ``'3'`` are refused: a count given as something else is
    a mistake, not a request to round.
    """
    check_range(owner, name, value, lower, upper, integer=True)
    return int(value)


def check_number(owner: str, name: str, value: object, lower: float = -math.inf,
                 upper: float = math.inf, lower_strict: bool = False,
                 upper_strict: bool = False, error: type[Exception] = OptionError) -> float:
    """``value`` as a finite ``float`` in the range, else ``error``.

    Complex numbers, NaN, infinities, bools and strings are refused.
    """
    check_range(owner, name, value, lower, upper, lower_strict, upper_strict, error=error)
    v = float(value)
    if not math.isfinite(v):
        raise error(f"{owner}.{name} = {value!r} is invalid: must be a finite number "
                    f"{_range_text(lower, upper, lower_strict, upper_strict)}")
    return v


def check_vector(owner: str, name: str, value: object, n: int,
                 names: Sequence[str] = (), error: type[Exception] = StateError) -> np.ndarray:
    """``value`` as a float array of shape ``(n,)`` with finite real entries, else ``error``.

    A scalar, a nested or complex array, strings, booleans, a wrong length and
    NaN or infinite entries are refused; the message (``'owner: name must be n
    finite numbers (names), got ...'``) names the entries expected.
    """
    what = f"{owner}: {name} must be {n} finite numbers" + (f" ({', '.join(names)})"
                                                            if names else "")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.dtype.kind not in "iuf" or arr.shape != (n,):
        kind = "" if arr is None else {"c": "complex ", "b": "boolean "}.get(arr.dtype.kind, "")
        shape = "" if arr is None else f" ({kind}shape {arr.shape})"
        raise error(f"{what}, got {value!r}{shape}")
    out = arr.astype(float)
    if not np.all(np.isfinite(out)):
        raise error(f"{what}, got {value!r} (entry {int(np.argmin(np.isfinite(out)))} is "
                    "not finite)")
    return out
