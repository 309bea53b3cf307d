"""Checks for numbers and areas from outside (options, files, messages):
each raises ValueError naming the parameter, and returns the clean value.
"""
from __future__ import annotations

import math
import numbers


def finite(name, value):
    """A finite real number (bools refused) -> float."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v


def _finite_where(name, value, ok, what):
    """finite(name, value) that also satisfies ok(v), else ValueError saying ``what``."""
    try:
        v = finite(name, value)
    except ValueError:
        v = None
    if v is None or not ok(v):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return v


def positive(name, value):
    """A finite number > 0 -> float."""
    return _finite_where(name, value, lambda v: v > 0, "a positive number")


def non_negative(name, value):
    """A finite number >= 0 -> float."""
    return _finite_where(name, value, lambda v: v >= 0, "a non-negative number")


def integer(name, value, minimum, optional=False):
    """An integral number >= minimum -> int (None passes when ``optional``)."""
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) \
            or int(value) != value or value < minimum:
        unset = "None or " if optional else ""
        raise ValueError(f"{name} must be {unset}an integer >= {minimum}, got {value!r}")
    return int(value)


def in_range(name, value, lo, hi):
    """A finite number in [lo, hi] -> float."""
    v = finite(name, value)
    if not lo <= v <= hi:
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")
    return v


def check_area(area, name="area"):
    """(xmin, xmax, ymin, ymax) in ENU metres, finite, non-empty -> tuple of floats."""
    try:
        a = tuple(float(v) for v in area)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (xmin, xmax, ymin, ymax) in metres, got {area!r}") from None
    if len(a) != 4 or not all(math.isfinite(v) for v in a) or not (a[0] < a[1] and a[2] < a[3]):
        raise ValueError(f"{name} must be finite (xmin, xmax, ymin, ymax) with xmin < xmax and "
                         f"ymin < ymax, got {area!r}")
    return a
