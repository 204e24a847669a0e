"""Errors raised at the door, with messages a user can act on."""

from __future__ import annotations

import math


class InputError(ValueError):
    """A parameter or setting is outside its allowed range.

    The message names the parameter and the range, so that a command-line front end can print it
    as one line.
    """


def check_finite(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a finite number (got {value!r})") from None
    if not math.isfinite(value):
        raise InputError(f"{name} must be a finite number (got {value})")
    return value


def check_positive(name: str, value: float) -> float:
    value = check_finite(name, value)
    if value <= 0.0:
        raise InputError(f"{name} must be > 0 (got {value:g})")
    return value


def check_nonnegative(name: str, value: float) -> float:
    value = check_finite(name, value)
    if value < 0.0:
        raise InputError(f"{name} must be >= 0 (got {value:g})")
    return value


def check_int(name: str, value: int, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int,)) and not (
        isinstance(value, float) and value.is_integer()
    ):
        raise InputError(f"{name} must be an integer >= {minimum} (got {value!r})")
    value = int(value)
    if value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum} (got {value})")
    return value
