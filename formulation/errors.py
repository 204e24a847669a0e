"""Errors raised at the door, with messages a user can act on."""

from __future__ import annotations

import math
import numbers

import numpy as np


class InputError(ValueError):
    """A parameter or setting is outside its allowed range.

    The message names the parameter and the range, so that a command-line front end can print it
    as one line.
    """


class ConvergenceError(RuntimeError):
    """A solve did not converge (not bad input): the command line reports it with exit 1."""


def is_real(value: object) -> bool:
    """A real number: Python's or numpy's int or float; not a bool, not a string."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def check_finite(name: str, value: float) -> float:
    if not is_real(value):
        raise InputError(f"{name} must be a finite number (got {value!r})")
    value = float(value)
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
    if not is_real(value) or not (isinstance(value, numbers.Integral) or (
            math.isfinite(float(value)) and float(value).is_integer())):
        raise InputError(f"{name} must be an integer >= {minimum} (got {value!r})")
    value = int(value)
    if value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum} (got {value})")
    return value
