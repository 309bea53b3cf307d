"""One conversion to JSON-ready Python values, for every file and feed the
module writes (mission results, replay outputs, bench reports, JSON lines,
the monitor). JSON has no infinity or NaN: non-finite floats become None.
"""
from __future__ import annotations

import json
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


MAX_JSON_DEPTH = 64     # no metadata or result file of the project nests deeper than ~6


def json_depth(value):
    """Nesting depth of a parsed JSON value (a scalar is 0), without recursion."""
    depth, stack = 0, [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            v = list(v.values())
        if isinstance(v, list):
            depth = max(depth, d)
            stack.extend((x, d + 1) for x in v if isinstance(x, (dict, list)))
    return depth


def load_json_file(path, max_depth=MAX_JSON_DEPTH):
    """Parse a JSON file; ValueError naming it when it is no JSON, no UTF-8, or
    nests deeper than ``max_depth`` (100,000 levels made the parser raise
    RecursionError)."""
    try:
        with open(path, encoding="utf-8") as f:
            value = json.load(f)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except RecursionError:
        raise ValueError(f"{path}: JSON nested deeper than {max_depth} levels") from None
    if json_depth(value) > max_depth:
        raise ValueError(f"{path}: JSON nested deeper than {max_depth} levels")
    return value
