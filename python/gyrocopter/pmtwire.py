"""Decode a serialized PMT (what zeromq.pub_msg_sink sends) from untrusted bytes, safely.

GNU Radio's ``pmt.deserialize_str`` trusts its input: 20 kB of 0x09 bytes
(nested dict tags) recurse until the stack overflows (a segfault), and a
15-byte frame that claims a 4e8-element vector makes it allocate 6.3 GB.
This decoder reads the same format (GNU Radio 3.10, big-endian, tags of
``pmt/pmt_serial_tags.h``) in pure Python with bounds checked before any
allocation:

* the frame is at most ``max_bytes`` long, and must be consumed exactly;
* nesting (dicts, pairs, vectors, tuples) is at most ``MAX_DEPTH`` deep, and
  a dict's entries are read iteratively, at most ``MAX_DICT_ENTRIES``;
* a length (symbol, vector, tuple, uniform vector) never exceeds the bytes
  left in the frame (each element takes at least one byte);
* only the types the module's messages use are accepted, with the values
  ``pmtdict.from_pmt`` gives: dict -> dict (symbol keys), bool, int32/int64/
  uint64 -> int, double -> float, symbol -> str, real uniform vectors ->
  float ndarray, complex uniform vectors (c32 / c64: the pulse detector's
  ``channel_iq``) -> complex64 / complex128 ndarray, nil (the empty dict) ->
  {}, generic vectors and tuples -> list, pairs -> 2-tuples; complex
  numbers are refused.

Anything else raises ``FrameError`` (a ValueError) saying where and why, so
a subscriber counts the frame and goes on. No GNU Radio import: a client
without GNU Radio can read the module's ZMQ feed with this and pyzmq.
"""
from __future__ import annotations

import struct

import numpy as np

MAX_FRAME_BYTES = 256 * 1024   # far above any message of the module (a window is < 5 kB)
MAX_DEPTH = 8
MAX_DICT_ENTRIES = 1024

# tags (pmt/pmt_serial_tags.h)
PST_TRUE, PST_FALSE, PST_SYMBOL, PST_INT32, PST_DOUBLE, PST_COMPLEX = 0x00, 0x01, 0x02, 0x03, 0x04, 0x05
PST_NULL, PST_PAIR, PST_VECTOR, PST_DICT, PST_UNIFORM_VECTOR = 0x06, 0x07, 0x08, 0x09, 0x0A
PST_UINT64, PST_TUPLE, PST_INT64 = 0x0B, 0x0C, 0x0D
# uniform-vector subtypes -> big-endian numpy dtype; the complex ones (c32, c64: each
# element its real then imaginary part) for the detector's channel_iq
UVI_DTYPES = {0x00: ">u1", 0x01: ">i1", 0x02: ">u2", 0x03: ">i2", 0x04: ">u4", 0x05: ">i4",
              0x06: ">u8", 0x07: ">i8", 0x08: ">f4", 0x09: ">f8", 0x0A: ">c8", 0x0B: ">c16"}


class FrameError(ValueError):
    """Bytes that are not a safe, supported serialized PMT."""


class _Reader:
    __slots__ = ("buf", "pos")

    def __init__(self, buf):
        self.buf = buf
        self.pos = 0

    def left(self):
        return len(self.buf) - self.pos

    def take(self, n):
        if n > self.left():
            raise FrameError(f"truncated at byte {self.pos}: {n} bytes needed, {self.left()} left")
        out = self.buf[self.pos:self.pos + n]
        self.pos += n
        return out

    def u8(self):
        return self.take(1)[0]

    def unpack(self, fmt, size):
        return struct.unpack(fmt, self.take(size))[0]


def decode(frame, max_bytes=MAX_FRAME_BYTES):
    """One serialized PMT (bytes) -> Python value; FrameError if unsafe or unsupported."""
    if not isinstance(frame, (bytes, bytearray, memoryview)):
        raise FrameError(f"expected bytes, got {type(frame).__name__}")
    if len(frame) > max_bytes:
        raise FrameError(f"frame of {len(frame)} bytes exceeds the {max_bytes}-byte limit")
    r = _Reader(bytes(frame))
    value = _value(r, 0)
    if r.left():
        raise FrameError(f"{r.left()} trailing bytes after the PMT at byte {r.pos}")
    return value


def decode_dict(frame, max_bytes=MAX_FRAME_BYTES):
    """A serialized PMT dict -> dict; FrameError for anything else."""
    value = decode(frame, max_bytes)
    if not isinstance(value, dict):
        raise FrameError(f"the PMT is a {type(value).__name__}, not a dict")
    return value


def _count(r, what, min_item_bytes=1):
    n = r.unpack(">I", 4)
    if n * min_item_bytes > r.left():
        raise FrameError(f"{what} at byte {r.pos} claims {n} elements, only {r.left()} bytes left")
    return n


def _value(r, depth):
    if depth > MAX_DEPTH:
        raise FrameError(f"nesting deeper than {MAX_DEPTH} at byte {r.pos}")
    start = r.pos
    tag = r.u8()
    if tag == PST_TRUE:
        return True
    if tag == PST_FALSE:
        return False
    if tag == PST_NULL:
        return {}  # PMT's empty dict is nil (pmtdict.from_pmt gives {} too)
    if tag == PST_SYMBOL:
        return _symbol_body(r)
    if tag == PST_INT32:
        return r.unpack(">i", 4)
    if tag == PST_INT64:
        return r.unpack(">q", 8)
    if tag == PST_UINT64:
        return r.unpack(">Q", 8)
    if tag == PST_DOUBLE:
        return r.unpack(">d", 8)
    if tag == PST_DICT:
        return _dict_body(r, depth)
    if tag == PST_UNIFORM_VECTOR:
        return _uniform_vector_body(r)
    if tag in (PST_VECTOR, PST_TUPLE):
        n = _count(r, "vector" if tag == PST_VECTOR else "tuple")
        return [_value(r, depth + 1) for _ in range(n)]
    if tag == PST_PAIR:
        return (_value(r, depth + 1), _value(r, depth + 1))
    if tag == PST_COMPLEX:
        raise FrameError(f"complex number at byte {start}: not in any message schema")
    raise FrameError(f"unknown PMT tag 0x{tag:02x} at byte {start}")


def _symbol_body(r):
    n = r.unpack(">H", 2)
    raw = r.take(n)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise FrameError(f"symbol before byte {r.pos} is not UTF-8") from None


def _dict_body(r, depth):
    """Entries as written by pmt::serialize: PAIR(key, value), then DICT (more) or NULL (end)."""
    out = {}
    while True:
        if len(out) >= MAX_DICT_ENTRIES:
            raise FrameError(f"dict with more than {MAX_DICT_ENTRIES} entries")
        if r.u8() != PST_PAIR:
            raise FrameError(f"dict entry at byte {r.pos - 1} is not a (key . value) pair")
        if r.u8() != PST_SYMBOL:
            raise FrameError(f"dict key at byte {r.pos - 1} is not a symbol")
        key = _symbol_body(r)
        out[key] = _value(r, depth + 1)
        more = r.u8()
        if more == PST_NULL:
            return out
        if more != PST_DICT:
            raise FrameError(f"dict continues with tag 0x{more:02x} at byte {r.pos - 1}")


def _uniform_vector_body(r):
    subtype = r.u8()
    dtype = UVI_DTYPES.get(subtype & 0x7F)
    if dtype is None:
        raise FrameError(f"uniform vector subtype 0x{subtype:02x} not supported")
    size = np.dtype(dtype).itemsize
    n = _count(r, "uniform vector", size)
    npad = r.u8()
    r.take(npad)
    if n * size > r.left():
        raise FrameError(f"uniform vector of {n} x {size} bytes, only {r.left()} bytes left")
    values = np.frombuffer(r.take(n * size), dtype=dtype)
    if values.dtype.kind == "c":      # channel_iq's samples stay complex (as pmtdict keeps them)
        return values.astype(np.complex64 if size == 8 else np.complex128)
    return values.astype(float)
