"""One conversion to JSON-ready Python values, for every file and feed the
module writes (mission results, replay outputs, bench reports, JSON lines,
the monitor). JSON has no infinity or NaN: non-finite floats become None.
"""
from __future__ import annotations

import math

import numpy as np


def to_jsonable(value):
    """numpy scalars/arrays, tuples and nested dicts -> plain JSON values.

    Dict keys become strings; non-finite floats become None (RFC 8259 has
    no NaN/Infinity); bytes are decoded as UTF-8 with replacement.
    """
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (bytes, bytearray)):
        return bytes(value).decode("utf-8", "replace")
    return value
