"""Validation helpers for the frozen option dataclasses."""

from __future__ import annotations

import math

from edubot_opt.core.errors import OptionError


def check_range(
    owner: str,
    name: str,
    value: float,
    lower: float = -math.inf,
    upper: float = math.inf,
    lower_strict: bool = False,
    upper_strict: bool = False,
    integer: bool = False,
) -> None:
    """Raise :class:`OptionError` unless ``lower <= value <= upper`` (strict if asked)."""
    kind = "an integer" if integer else "a number"
    valid = []
    if lower > -math.inf:
        valid.append(f"{'>' if lower_strict else '>='} {lower:g}")
    if upper < math.inf:
        valid.append(f"{'<' if upper_strict else '<='} {upper:g}")
    text = " and ".join(valid) or "finite"
    if integer:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if ok and not integer:
        ok = not math.isnan(value)
    if ok:
        ok = (value > lower if lower_strict else value >= lower) and (
            value < upper if upper_strict else value <= upper
        )
    if not ok:
        raise OptionError(f"{owner}.{name} = {value!r} is invalid: must be {kind} {text}")


def check_choice(owner: str, name: str, value: object, choices: tuple) -> None:
    """Raise :class:`OptionError` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise OptionError(f"{owner}.{name} = {value!r} is invalid: must be one of {choices}")
