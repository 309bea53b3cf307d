"""pmtwire: the bounded pure-Python decoder of serialized PMT dicts that the monitor uses
on untrusted ZMQ frames. It gives what GNU Radio's decoder plus pmtdict.from_pmt give on
every well-formed message, and rejects hostile bytes (the ones that segfault GNU Radio's
decoder or make it allocate gigabytes) with FrameError, quickly and without allocating."""
import time

import numpy as np
import pmt
import pytest

from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt
from gnuradio.gyrocopter.pmtwire import (MAX_DEPTH, MAX_FRAME_BYTES, FrameError, decode,
                                         decode_dict)

PULSE = {"tag": 2, "freq_hz": 150.08e6 + 151.5, "time": 12.25, "rssi_db": -71.5, "snr_db": 24.0,
         "noise_db": -79.5, "width_s": 0.0181, "pose_valid": True, "x": 101.5, "y": 99.0,
         "z": 80.0, "yaw": 1.25}
WINDOW = {"tag": 1, "time": 3.0, "m": 3, "rssi_db": [1.0, 2.0, 3.5], "diff_db": [1.0, 1.5],
          "time_s": [1.0, 2.0, 3.0], "x": [0.0, 1.0, 2.0], "y": [5.0, 5.0, 5.0],
          "z": [30.0, 30.0, 30.0], "yaw": [0.1, 0.2, 0.3]}


def same(a, b):
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, float) and np.isnan(a):
        return isinstance(b, float) and np.isnan(b)
    return a == b and type(a) is type(b)


def random_value(rng, depth=0):
    k = rng.integers(0, 7 if depth < 2 else 6)
    if k == 0:
        return bool(rng.integers(0, 2))
    if k == 1:
        return int(rng.integers(-2 ** 40, 2 ** 40)) if rng.random() < 0.5 else int(rng.integers(-9, 9))
    if k == 2:
        return float(rng.normal() * 10.0 ** int(rng.integers(-5, 300)))
    if k == 3:
        return "".join(chr(c) for c in rng.integers(32, 127, rng.integers(0, 20)))
    if k == 4:
        return rng.normal(size=rng.integers(0, 40))
    if k == 5:
        return float(rng.choice([np.nan, np.inf, -np.inf, 0.0, -0.0]))
    return {f"k{j}": random_value(rng, depth + 1) for j in range(rng.integers(0, 4))}


def test_same_dicts_as_gnu_radio_on_the_module_messages_and_random_ones():
    rng = np.random.default_rng(0)
    messages = [PULSE, WINDOW, {"tag": 3, "localized": False, "cov": [1.0, 0.0, 0.0, 1.0]},
                {"mode": "hold", "target_tag": -1}, {}]
    messages += [{f"key{j}": random_value(rng) for j in range(rng.integers(1, 10))}
                 for _ in range(1500)]
    for d in messages:
        frame = pmt.serialize_str(to_pmt(d))
        assert same(decode_dict(frame), from_pmt(pmt.deserialize_str(frame))), d
    for v in (pmt.from_uint64(2 ** 63 + 5), pmt.init_u8vector(3, [1, 2, 250]),
              pmt.init_s16vector(2, [-3, 4]), pmt.init_f32vector(2, [1.5, -2.25])):
        frame = pmt.serialize_str(pmt.dict_add(pmt.make_dict(), pmt.intern("v"), v))
        assert same(decode_dict(frame), from_pmt(pmt.deserialize_str(frame)))


def hostile_frames():
    good = pmt.serialize_str(to_pmt(PULSE))
    key = b"\x07\x02\x00\x01v"       # (v . <value>) as the first dict entry
    return {
        # nested dict tags: GNU Radio's decoder recurses until it segfaults
        "dict tags": b"\x09" * 20000,
        # 15 bytes claiming 4e8 elements: 6.3 GB in GNU Radio's decoder
        "huge vector": b"\x09" + key + b"\x08" + (400_000_000).to_bytes(4, "big") + b"\x06" * 4,
        "huge f64 vector": b"\x09" + key + b"\x0a\x09" + (400_000_000).to_bytes(4, "big")
                           + b"\x01\x00" + b"\x00" * 16 + b"\x06",
        "huge symbol": b"\x09\x07\x02\xff\xff" + b"a" * 10,
        "deep vectors": b"\x09" + key + b"\x08\x00\x00\x00\x01" * 5000 + b"\x06",
        "trailing bytes": good + b"\x00",
        "not a dict": pmt.serialize_str(pmt.from_long(3)),
        "complex": b"\x09" + key + b"\x05" + b"\x00" * 16 + b"\x06",
        "key not a symbol": b"\x09\x07\x03\x00\x00\x00\x01\x06\x06",
        "bad utf-8 key": b"\x09\x07\x02\x00\x01\xff\x06\x06",
        "unknown tag": b"\x09" + key + b"\x42\x06",
        "oversize": b"\x09" + b"\x00" * MAX_FRAME_BYTES,
        "empty": b"",
    }


@pytest.mark.parametrize("name", sorted(hostile_frames()))
def test_hostile_frames_are_refused_quickly(name):
    frame = hostile_frames()[name]
    t0 = time.perf_counter()
    with pytest.raises(FrameError):
        decode_dict(frame)
    # a bounded decoder refuses at once; this only catches a hang (seconds of work on
    # one frame), not a speed: a loaded machine is far below it
    assert time.perf_counter() - t0 < 5.0


def test_every_truncation_and_random_bytes_raise_only_frame_error():
    good = pmt.serialize_str(to_pmt(PULSE))
    for n in range(len(good)):
        with pytest.raises(FrameError):
            decode(good[:n])
    rng = np.random.default_rng(1)
    outcomes = {"ok": 0, "refused": 0}
    for _ in range(5000):
        frame = bytearray(good)
        for i in rng.integers(0, len(frame), rng.integers(1, 4)):   # 1-3 corrupted bytes
            frame[i] = rng.integers(0, 256)
        if rng.random() < 0.3:
            frame = bytes(rng.integers(0, 256, rng.integers(0, 300), dtype=np.uint8))
        try:
            decode(bytes(frame))
            outcomes["ok"] += 1
        except FrameError:
            outcomes["refused"] += 1
    assert outcomes["ok"] > 100 and outcomes["refused"] > 100   # both paths exercised


def test_nesting_limit():
    key = b"\x07\x02\x00\x01v"
    nested = b"\x09" + key
    for _ in range(MAX_DEPTH + 2):
        nested += b"\x09" + key
    with pytest.raises(FrameError, match="nesting"):
        decode(nested + b"\x06" * (MAX_DEPTH + 4))
    ok = to_pmt({"a": {"b": {"c": 1.0}}})
    assert decode_dict(pmt.serialize_str(ok)) == {"a": {"b": {"c": 1.0}}}


def test_complex_vectors_decode_as_pmtdict_gives_them_and_stay_bounded():
    # the pulse detector's channel_iq: a c32vector of channel samples
    iq = (np.arange(6) + 1j * np.arange(6)[::-1]).astype(np.complex64) / 7.0
    msg = {"tag": 1, "time": 2.5, "rate": 15625.0, "carrier_offset_hz": 12.0, "iq": iq}
    frame = pmt.serialize_str(to_pmt(msg))
    got = decode_dict(frame)
    assert same(got, from_pmt(pmt.deserialize_str(frame)))
    assert got["iq"].dtype == np.complex64 and np.array_equal(got["iq"], iq)
    c64 = pmt.serialize_str(pmt.init_c64vector(2, [1 + 2j, -3j]))
    assert np.array_equal(decode(c64), np.array([1 + 2j, -3j])) and decode(c64).dtype == np.complex128
    # a cut frame, and a length claim beyond the frame, are refused before anything
    # is allocated (1e8 complex samples claimed in a 7-byte frame)
    with pytest.raises(FrameError, match="truncated"):
        decode_dict(frame[:-9])
    with pytest.raises(FrameError, match="claims 100000000 elements"):
        decode(b"\x0a\x0a" + (10 ** 8).to_bytes(4, "big") + b"\x00")
