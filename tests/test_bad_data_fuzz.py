"""Seeded fuzz of the bad-data input classes of issue 24 (tests/test_bad_data.py
has one regression test per defect): scenario keys and values, SigMF
metadata fields, tlog mutations, pulse_detector parameters.

Every input must give either a result or the module's own one-line error
naming the file, key or parameter (ScenarioError, RecordingError,
TelemetryError, ValueError from the detector): never another exception, a
traceback, a crash or a hang. Fixed seeds, so a failure reproduces; sizes
keep the whole file within seconds on the CI machine. ``FUZZ_SEEDS=7,8,9``
runs other seeds by hand (the CI keeps the defaults).
"""
import copy
import json
import math
import os
import random
import shutil
import subprocess
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))
from test_bad_data import SCENARIO, recording  # noqa: E402,F401  (the module fixture)
from tlog_edit import keep, rewrite_tlog  # noqa: E402

from gnuradio.gyrocopter.core.scenario import (RANGES, TAG_RANGES, ScenarioError,  # noqa: E402
                                               check_cost, scenario_from_dict)
from gnuradio.gyrocopter.recordings.recording import RecordingError, open_recording  # noqa: E402
from gnuradio.gyrocopter.recordings.telemetry_scan import TelemetryError, scan_tlog  # noqa: E402

NASTY = [0, -1, 1, 0.5, -1e-300, 1e-300, 1e300, -1e300, 1e12, -1e12, 2 ** 63, float("nan"),
         float("inf"), "abc", "", None, True, [], {}, [1, 2], "1e3", "\x00", "=cmd"]


def one_line(exc):
    text = str(exc)
    return text and "\n" not in text.strip() and "Traceback" not in text


# -- scenario keys and values --------------------------------------------------------

SCENARIO_KEYS = ([k for k, _, _ in RANGES] + [f"tags.{i}.{k}" for i in (0, 1) for k, _, _ in TAG_RANGES]
                 + ["tags.0.freq_hz", "tags.1.freq_hz", "tags.0.name", "start_time", "seed",
                    "terrain.type", "receiver.sample_format", "vehicle.telemetry_rate_hz",
                    "impairments.missed_pulse_prob", "tags", "area", "receiver"])


def set_path(data, path, value):
    node = data
    parts = path.split(".")
    for p in parts[:-1]:
        if isinstance(node, list):
            node = node[int(p)]
        else:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                return
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


@pytest.mark.parametrize("seed", [int(s) for s in os.environ.get("FUZZ_SEEDS", "1,2,3").split(",")])
def test_fuzzed_scenarios_validate_or_name_the_key(seed):
    rng = random.Random(seed)
    n_refused = 0
    for _ in range(120):
        data = copy.deepcopy(SCENARIO)
        data["terrain"] = {"type": rng.choice(["flat", "synthetic"])}
        if rng.random() < 0.3:
            data["impairments"] = {"impulsive": {"rate_hz": 10.0, "power_dbm": -40.0}}
        for _ in range(rng.randint(1, 3)):
            key = rng.choice(SCENARIO_KEYS)
            value = rng.choice(NASTY) if rng.random() < 0.7 else rng.uniform(-1e4, 1e4)
            set_path(data, key, copy.deepcopy(value))
        try:
            sc = scenario_from_dict(data, source="fuzz.yaml")
            check_cost(sc, iq=True)
        except ScenarioError as exc:
            n_refused += 1
            assert str(exc).startswith("fuzz.yaml: "), exc
            assert one_line(exc), exc
            continue
        # accepted: its numbers are usable
        assert math.isfinite(sc.start_epoch) and sc.duration_s > 0
        assert all(math.isfinite(f) for f in sc.tag_freqs)
    assert n_refused > 30          # the fuzz does reach the checks


# -- SigMF metadata fields -------------------------------------------------------------

META_KEYS = [("global", k) for k in (
    "core:sample_rate", "core:datatype", "gyrocopter:tag_freqs", "gyrocopter:tag_names",
    "gyrocopter:rssi_offset_db", "gyrocopter:mount_offset_deg", "gyrocopter:antenna_pattern",
    "gyrocopter:origin", "gyrocopter:time_jumps", "gyrocopter:clock_offset_s",
    "core:geolocation")] + [("capture", k) for k in (
        "core:frequency", "core:datetime", "core:sample_start", "core:sample_count")]


def light_copy(src, dst):
    """The recording's small files copied, its data and tlog linked."""
    os.makedirs(dst)
    for name in os.listdir(src):
        s, d = os.path.join(src, name), os.path.join(dst, name)
        if name.endswith((".sigmf-data", ".tlog")):
            os.symlink(s, d)
        elif os.path.isfile(s):
            shutil.copy(s, d)


@pytest.mark.parametrize("seed", [int(s) for s in os.environ.get("FUZZ_SEEDS", "24,25").split(",")])
def test_fuzzed_metadata_opens_or_names_the_file_and_key(recording, tmp_path, seed):   # noqa: F811
    rng = random.Random(seed)
    with open(os.path.join(recording, "recording.sigmf-meta")) as f:
        meta0 = json.load(f)
    extra = [[150.02e6, 150.02e6], [150.02e6, float("nan")], ["x"], [[1, 2]],
             {"lat_deg": 1e30, "lon_deg": 0}, {"type": "Point", "coordinates": [1e3, 0]},
             "2026-13-45T99:00:00Z", "/dev/zero", "omni", ["a\x1b"], [[100, 1e300]]]
    n_refused = 0
    for k in range(80):
        meta = copy.deepcopy(meta0)
        for _ in range(rng.randint(1, 2)):
            where, key = rng.choice(META_KEYS)
            value = copy.deepcopy(rng.choice(NASTY + extra))
            (meta["global"] if where == "global" else meta["captures"][0])[key] = value
        d = str(tmp_path / f"m{k}")
        light_copy(recording, d)
        os.remove(os.path.join(d, "recording.sigmf-meta"))
        with open(os.path.join(d, "recording.sigmf-meta"), "w") as f:
            f.write(json.dumps(meta, allow_nan=True))
        try:
            rec = open_recording(d)
        except RecordingError as exc:
            n_refused += 1
            assert one_line(exc) and ("sigmf-meta" in str(exc) or "tag_freqs" in str(exc)), exc
            continue
        assert 0 < rec.samp_rate <= 2e8 and math.isfinite(rec.center_freq)
        assert all(math.isfinite(f) for f in rec.tag_freqs or [])
    assert n_refused > 20


# -- tlog mutations -------------------------------------------------------------------------

def mutate_bytes(data, rng):
    b = bytearray(data)
    kind = rng.choice(["flip", "garbage", "truncate", "duplicate", "zero"])
    if kind == "flip":
        for _ in range(rng.randint(1, 200)):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
    elif kind == "garbage":
        i = rng.randrange(len(b))
        b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 2000)))
    elif kind == "truncate":
        del b[rng.randrange(len(b)):]
    elif kind == "duplicate":
        i, n = rng.randrange(len(b)), rng.randint(1, 5000)
        b[i:i] = b[i:i + n]
    else:
        i = rng.randrange(len(b))
        b[i:i + rng.randint(1, 3000)] = bytes(min(3000, len(b) - i))
    return bytes(b)


FIELD_VALUES = [0, -1, 2 ** 31 - 1, -2 ** 31, 2 ** 32 - 1, 1e30, -1e30, float("nan"), float("inf")]


def mutate_fields(rng):
    """A tlog edit changing random numeric fields of random messages."""
    def edit(stamp, msg):
        if rng.random() < 0.05 and msg.get_type() in ("ATTITUDE", "GLOBAL_POSITION_INT",
                                                      "LOCAL_POSITION_NED", "SYSTEM_TIME"):
            m = copy.copy(msg)
            field = rng.choice(m.fieldnames)
            v = rng.choice(FIELD_VALUES)
            try:
                setattr(m, field, type(getattr(m, field))(v))
            except (OverflowError, ValueError):
                return keep(stamp, msg)
            sysid = rng.choice([1, 1, 1, 2])
            return [(stamp + rng.choice([0.0, 0.0, -5.0, 3600.0]), m, sysid, 1)]
        return keep(stamp, msg)
    return edit


@pytest.mark.parametrize("seed", [int(s) for s in os.environ.get("FUZZ_SEEDS", "5,6").split(",")])
def test_fuzzed_tlogs_scan_or_name_the_file(recording, tmp_path, seed):   # noqa: F811
    rng = random.Random(seed)
    rec = open_recording(recording)
    with open(rec.tlog_path, "rb") as f:
        raw = f.read()
    for k in range(12):
        path = str(tmp_path / f"t{k}.tlog")
        if k % 2:
            try:
                rewrite_tlog(rec.tlog_path, path, mutate_fields(rng))
            except Exception:  # noqa: BLE001  (a value pymavlink cannot pack: mutate bytes instead)
                with open(path, "wb") as f:
                    f.write(mutate_bytes(raw, rng))
        else:
            with open(path, "wb") as f:
                f.write(mutate_bytes(raw, rng))
        try:
            scan = scan_tlog(path, rec.start_epoch, rec.origin, rec.duration_s)
        except TelemetryError as exc:
            assert one_line(exc) and path in str(exc), exc
            continue
        for key in ("time", "x", "y", "z", "yaw"):
            assert all(math.isfinite(v) for v in scan.poses[key]), key
        assert all(abs(v) <= 1e6 for v in scan.poses["x"])


# -- block parameters ---------------------------------------------------------------------------

def test_fuzzed_detector_parameters_never_crash_or_hang():
    """300 seeded parameter sets built in one child process: each is built or
    refused with a ValueError naming a parameter; a segfault or hang fails."""
    code = r'''
import math, random
from gnuradio.gyrocopter import pulse_detector
rng = random.Random(8)
pool = {
  "samp_rate": [250e3, 1e6, 0.0, -1.0, 1e12, float("nan"), float("inf"), 1e-3],
  "center_freq": [150.05e6, 0.0, -1.0, 1e300, float("nan")],
  "pulse_width": [0.018, 0.005, 0.0, -1.0, 1e-9, 1e3, float("nan")],
  "freq_tolerance": [2000.0, 50.0, 0.0, 0.3, 1e-300, -5.0, 1e9, float("nan")],
  "threshold_db": [0.0, 12.0, -5.0, 1e300, float("nan")],
  "false_alarms_per_hour": [1.0, 0.0, -1.0, 1e12, float("inf")],
  "rssi_offset_db": [0.0, -20.0, 1e308, float("nan")],
  "mount_offset_deg": [0.0, 90.0, 1e20, -1e300],
  "start_time": [0.0, 1.7e9, 1e300, float("nan")],
  "max_pose_gap": [0.5, 0.0, 1e9],
  "pose_wait": [1.0, -1.0, 1e9],
  "fold_pulses": [1, 4, 0, 100],
}
built = refused = 0
for k in range(300):
    kw = {name: (rng.choice(v) if rng.random() < 0.12 else v[0]) for name, v in pool.items()}
    freqs = rng.choice([[150.02e6, 150.08e6], [150.02e6, 150.02e6], [150.02e6], [],
                        [150.05e6 + 124e3], [float("nan")]])
    fs, cf = kw.pop("samp_rate"), kw.pop("center_freq")
    try:
        pulse_detector(fs, cf, freqs, **kw)
        built += 1
    except ValueError as e:
        assert "parameter '" in str(e) and "\n" not in str(e), str(e)
        refused += 1
print(built, refused)
'''
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    built, refused = map(int, r.stdout.split())
    assert built > 20 and refused > 100
