"""PMT dict <-> Python dict, the one place messages cross into GNU Radio.

Keys are symbols; floats become doubles, ints longs, bools PMT bools,
strings symbols and numpy/list vectors f64vectors, except complex numpy vectors
(samples: the pulse detector's channel_iq), which are c32vectors and come back
complex64 (docs/architecture.md, "Messages").
"""
from __future__ import annotations

import numbers

import numpy as np
import pmt


def to_pmt(d: dict):
    """Python dict -> PMT dict (symbol keys)."""
    out = pmt.make_dict()
    for key, value in d.items():
        out = pmt.dict_add(out, pmt.intern(key), _value_to_pmt(value))
    return out


def _value_to_pmt(value):
    if isinstance(value, (bool, np.bool_)):
        return pmt.from_bool(bool(value))
    if isinstance(value, numbers.Integral):
        return pmt.from_long(int(value))
    if isinstance(value, numbers.Real):
        return pmt.from_double(float(value))
    if isinstance(value, str):
        return pmt.intern(value)
    if isinstance(value, np.ndarray) and np.iscomplexobj(value):   # samples (channel_iq)
        return pmt.init_c32vector(value.size, np.asarray(value, dtype=np.complex64).ravel())
    if isinstance(value, (list, tuple, np.ndarray)):
        return pmt.init_f64vector(len(value), np.asarray(value, dtype=np.float64).tolist())
    if isinstance(value, dict):
        return to_pmt(value)
    raise TypeError(f"cannot convert {type(value).__name__} to PMT")


def from_pmt(msg) -> dict:
    """PMT dict -> Python dict; raises ValueError if ``msg`` is not a dict."""
    if not pmt.is_dict(msg):
        raise ValueError("message is not a PMT dict")
    out = {}
    items = pmt.dict_items(msg)
    while not pmt.is_null(items):
        kv = pmt.car(items)
        items = pmt.cdr(items)
        key = pmt.car(kv)
        if not pmt.is_symbol(key):
            raise ValueError("message key is not a symbol")
        out[pmt.symbol_to_string(key)] = _value_from_pmt(pmt.cdr(kv))
    return out


def _value_from_pmt(v):
    if pmt.is_bool(v):
        return pmt.to_bool(v)
    if pmt.is_integer(v) or pmt.is_uint64(v):
        return int(pmt.to_python(v))
    if pmt.is_real(v):
        return float(pmt.to_double(v))
    if pmt.is_symbol(v):
        return pmt.symbol_to_string(v)
    if pmt.is_c32vector(v) or pmt.is_c64vector(v):       # samples (channel_iq) stay complex
        return np.asarray(pmt.to_python(v),
                          dtype=np.complex64 if pmt.is_c32vector(v) else np.complex128)
    if pmt.is_f64vector(v) or pmt.is_f32vector(v) or pmt.is_uniform_vector(v):
        return np.asarray(pmt.to_python(v), dtype=float)
    if pmt.is_dict(v):
        return from_pmt(v)
    return pmt.to_python(v)
