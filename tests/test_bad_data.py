"""Bad data, round three (issue 24): the wrong vehicle in a tlog, GPS glitches,
an autopilot reboot, telemetry that ends early, coinciding carriers, absurd
detector parameters, malformed recordings and scenarios, injections.

Each test reproduces one defect on a 2-tag, 10 s flat-terrain recording (as
the issue did) and asserts the correct result with the defect reported, or
the one-line error naming the file, key or parameter.
"""
import copy
import json
import math
import os
import shutil
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from tlog_edit import keep, rewrite_tlog  # noqa: E402

from gnuradio.gyrocopter.core.scenario import load_scenario  # noqa: E402
from gnuradio.gyrocopter.mavlink.codec import PoseAssembler, TelemetryEncoder  # noqa: E402
from gnuradio.gyrocopter.recordings.recording import open_recording  # noqa: E402
from gnuradio.gyrocopter.recordings.telemetry_scan import TelemetryError, scan_tlog  # noqa: E402
from gnuradio.gyrocopter.sim.recording import generate_recording  # noqa: E402

SCENARIO = {
    "name": "two", "seed": 3, "duration_s": 10.0, "start_time": "2026-03-01T22:00:00Z",
    "origin": {"lat_deg": -34.44, "lon_deg": 148.72, "alt_m": 480.0},
    "area": {"xmin": 0.0, "xmax": 400.0, "ymin": 0.0, "ymax": 400.0},
    "terrain": {"type": "flat"},
    "tags": [{"name": "tag0", "freq_hz": 150.020e6, "x": 100.0, "y": 200.0},
             {"name": "tag1", "freq_hz": 150.080e6, "x": 300.0, "y": 150.0}],
    "receiver": {"samp_rate": 250000.0, "center_freq": 150.05e6},
    "vehicle": {"x": 150.0, "y": 100.0, "altitude_m": 50.0},
}


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    import yaml
    out = str(tmp_path_factory.mktemp("rec"))
    path = os.path.join(str(tmp_path_factory.mktemp("scenario")), "two.yaml")
    with open(path, "w") as f:
        yaml.safe_dump(SCENARIO, f)
    generate_recording(load_scenario(path), out)
    return out


@pytest.fixture(scope="module")
def rec(recording):
    return open_recording(recording)


@pytest.fixture(scope="module")
def clean_scan(rec):
    return scan_tlog(rec.tlog_path, rec.start_epoch, rec.origin, rec.duration_s)


def edited(recording, tmp_path, edit, name="edited"):
    """A copy of the recording whose tlog is rewritten by ``edit`` (tlog_edit)."""
    d = str(tmp_path / name)
    shutil.copytree(recording, d)
    rewrite_tlog(os.path.join(recording, "recording.tlog"), os.path.join(d, "recording.tlog"),
                 edit)
    return d


def scan_of(d):
    r = open_recording(d)
    return scan_tlog(r.tlog_path, r.start_epoch, r.origin, r.duration_s)


def since_start(rec, stamp):
    return stamp - rec.start_epoch


# -- 1, 2: which vehicle ---------------------------------------------------------

def test_stray_heartbeat_of_another_system_does_not_hide_the_vehicle(recording, rec, clean_scan,
                                                                     tmp_path):
    first = []

    def edit(stamp, msg):
        out = []
        if not first and msg.get_type() == "HEARTBEAT":
            first.append(1)
            out.append((stamp - 0.01, msg, 2, 1))        # system 2 speaks first
        return out + keep(stamp, msg)

    scan = scan_of(edited(recording, tmp_path, edit))
    assert scan.n_poses == clean_scan.n_poses
    np.testing.assert_allclose(scan.poses["x"], clean_scan.poses["x"])
    assert scan.vehicle == (1, 1)
    assert scan.others == {"2/1": 1}
    assert any("other MAVLink senders" in i and "2/1: 1 messages" in i for i in scan.issues)


def _other_vehicle(offset_east_m, every=2):
    """Edit: system 2 also sends telemetry, ``offset_east_m`` east of the vehicle,
    every ``every``-th position (fewer position messages than the vehicle)."""
    n = [0]

    def edit(stamp, msg):
        out = keep(stamp, msg)
        kind = msg.get_type()
        if kind in ("GLOBAL_POSITION_INT", "ATTITUDE", "HEARTBEAT"):
            n[0] += kind == "GLOBAL_POSITION_INT"
            if kind != "GLOBAL_POSITION_INT" or n[0] % every == 0:
                m = copy.copy(msg)
                if kind == "GLOBAL_POSITION_INT":
                    m.lon = int(msg.lon + offset_east_m / (111320.0 * math.cos(math.radians(
                        msg.lat / 1e7))) * 1e7)
                out.append((stamp + 0.001, m, 2, 1))
        return out
    return edit


def test_replay_follows_the_vehicle_with_most_positions_and_reports_the_other(
        recording, rec, clean_scan, tmp_path):
    d = edited(recording, tmp_path, _other_vehicle(400.0))
    scan = scan_of(d)
    assert scan.vehicle == (1, 1)
    np.testing.assert_allclose(scan.poses["x"], clean_scan.poses["x"])
    text = " ".join(scan.issues)
    assert "following 1/1" in text and "2/1" in text
    # the option chooses the other one, as the live link's target_system does
    r = open_recording(d)
    other = scan_tlog(r.tlog_path, r.start_epoch, r.origin, r.duration_s, target_system=2,
                      target_component=1)
    assert other.vehicle == (2, 1) and other.n_poses > 0
    assert np.median(other.poses["x"]) - np.median(clean_scan.poses["x"]) == pytest.approx(
        400.0, abs=30.0)
    with pytest.raises(TelemetryError, match="target_system/target_component 7/1"):
        scan_tlog(r.tlog_path, r.start_epoch, r.origin, r.duration_s, target_system=7)


def test_replay_end_to_end_uses_the_vehicle_not_the_other_system(recording, tmp_path):
    from gnuradio.gyrocopter.replay.session import replay
    clean = replay(recording, particles=1000)
    d = edited(recording, tmp_path, _other_vehicle(400.0))
    res = replay(d, particles=1000)
    assert res.summary["telemetry"]["vehicle"] == [1, 1]
    assert [t["error_m"] for t in res.summary["per_tag"]] == pytest.approx(
        [t["error_m"] for t in clean.summary["per_tag"]], abs=1e-6)
    assert res.summary["telemetry"]["other_senders"]["2/1"] > 0


def test_attitude_of_another_component_is_not_used(recording, clean_scan, tmp_path):
    def edit(stamp, msg):
        out = keep(stamp, msg)
        if msg.get_type() == "ATTITUDE":
            m = copy.copy(msg)
            m.yaw = float(msg.yaw + math.pi / 2)
            out.append((stamp, m, 1, 191))               # the companion computer's
        return out

    scan = scan_of(edited(recording, tmp_path, edit))
    assert scan.n_poses == clean_scan.n_poses
    np.testing.assert_allclose(scan.poses["yaw"], clean_scan.poses["yaw"])
    assert scan.others["1/191"] == clean_scan.n_poses
    assert any("1/191" in i for i in scan.issues)


# -- 3: the motion gate -------------------------------------------------------------

def test_gps_jump_is_dropped_and_counted_in_replay(recording, rec, clean_scan, tmp_path):
    def edit(stamp, msg):
        t = since_start(rec, stamp)
        if msg.get_type() == "GLOBAL_POSITION_INT" and 4.0 <= t < 6.0:
            m = copy.copy(msg)
            m.lat = int(msg.lat + 1000.0 / 111320.0 * 1e7)        # 1 km north, same velocity
            return [(stamp, m, 1, 1)]
        return keep(stamp, msg)

    scan = scan_of(edited(recording, tmp_path, edit))
    assert scan.glitches > 0
    # every pose still lies on the vehicle's true path (where there is one)
    for k, t in enumerate(scan.poses["time"]):
        j = int(np.argmin(abs(clean_scan.poses["time"] - t)))
        assert abs(scan.poses["y"][k] - clean_scan.poses["y"][j]) < 20.0, t
    assert any("motion gate" in i for i in scan.issues)


def test_live_local_position_teleport_never_becomes_a_pose():
    enc = TelemetryEncoder((-34.44, 148.72, 480.0))
    asm = PoseAssembler(None, "local", system_id=1, component_id=1)
    ys = []
    for k in range(100):                 # 10 s at 10 Hz, flying north at 5 m/s
        t = k * 0.1
        y = 5.0 * t + (900e3 if 3.0 <= t < 3.8 else 0.0)     # 900 km for 0.8 s
        f = enc.fields(int(t * 1e3) + 30000, 0.0, y, 50.0, 0.0, 0.0, 5.0, 0.0, 0.0)
        for msg in enc.messages(f):
            msg.pack(enc.mavlink.MAVLink(None, 1, 1))
            pose = asm.feed(_decoded(msg), 1.7e9 + t)
            if pose is not None:
                ys.append(pose["y"])
    assert ys and max(ys) < 60.0
    assert asm.gate.n_glitches == 8
    assert len(ys) >= 90              # the poses of the glitch's 0.8 s extrapolate, then go stale


def _decoded(msg):
    from gnuradio.gyrocopter.mavlink.codec import FrameDecoder
    return FrameDecoder().decode(bytes(msg.get_msgbuf()))


# -- 4: reboot, time_boot_ms going back, telemetry that ends early ----------------------

@pytest.mark.parametrize("back_s,outage_s", [(35.0, 1.0), (2.0, 0.0)])
def test_autopilot_reboot_reanchors_the_boot_clock(recording, rec, clean_scan, tmp_path,
                                                   back_s, outage_s):
    """time_boot_ms back to 0 at 5.2 s (a reboot, 1 s without messages), or back 2 s."""
    def edit(stamp, msg):
        t = since_start(rec, stamp)
        if 5.2 <= t < 5.2 + outage_s:
            return []
        if t >= 5.2 and hasattr(msg, "time_boot_ms"):
            msg = copy.copy(msg)
            msg.time_boot_ms = int(msg.time_boot_ms - back_s * 1e3)
        return keep(stamp, msg)

    scan = scan_of(edited(recording, tmp_path, edit))
    assert scan.last == pytest.approx(clean_scan.last, abs=0.05)
    assert scan.restarts == 1
    assert not any("telemetry ends" in i for i in scan.issues)
    later = scan.poses["time"] > 5.3 + outage_s
    j = np.searchsorted(clean_scan.poses["time"], scan.poses["time"][later] - 1e-6)
    np.testing.assert_allclose(scan.poses["time"][later], clean_scan.poses["time"][j], atol=0.03)
    np.testing.assert_allclose(scan.poses["y"][later], clean_scan.poses["y"][j], atol=1.0)


def test_pulses_after_the_telemetry_ends_are_kept_without_pose(recording, rec, tmp_path):
    from gnuradio.gyrocopter.replay.session import replay
    clean = replay(recording, particles=500)
    d = edited(recording, tmp_path, lambda s, m: keep(s, m) if since_start(rec, s) < 7.0 else [])
    res = replay(d, particles=500)
    s = res.summary
    assert s["pulses"] == clean.summary["pulses"]
    late = [p for p in res.pulses if p["time"] > 7.05]
    assert late and not any(p["pose_valid"] for p in late)
    assert s["pulses_after_telemetry"] == len(late)
    assert any("after the telemetry ends" in i for i in s["issues"])


# -- 5, 6: the carrier rule -------------------------------------------------------

from gnuradio.gyrocopter.core.carriers import CarrierError, check_carriers, min_spacing_hz  # noqa: E402
from gnuradio.gyrocopter.core.scenario import ScenarioError, scenario_from_dict  # noqa: E402


def scenario_with(**changes):
    data = copy.deepcopy(SCENARIO)
    for path, value in changes.items():
        node = data
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if isinstance(node, list) else node[k]
        node[int(keys[-1]) if isinstance(node, list) else keys[-1]] = value
    return data


def test_tags_whose_real_carriers_coincide_are_refused_naming_the_tag():
    data = scenario_with(tags=[{"name": "a", "freq_hz": 150.020e6, "x": 100.0, "y": 200.0},
                               {"name": "b", "freq_hz": 150.0225e6, "x": 300.0, "y": 150.0,
                                "freq_offset_hz": -2500.0}])
    with pytest.raises(ScenarioError, match=r"tags\[1\]\.freq_hz.*beyond the detector"):
        scenario_from_dict(data)
    # and 2.5 kHz apart without the offset: the search bands overlap
    data["tags"][1]["freq_offset_hz"] = 0.0
    with pytest.raises(ScenarioError, match=r"tags\[0\]\.freq_hz.*tags\[1\]\.freq_hz.*2500 Hz apart"):
        scenario_from_dict(data)
    # a drift that carries the tag out of its band over the scenario's duration
    data["tags"][1].update(freq_hz=150.080e6, drift_hz_per_s=300.0)
    with pytest.raises(ScenarioError, match=r"tags\[1\]\.freq_hz.*3000 Hz"):
        scenario_from_dict(data)


@pytest.mark.parametrize("gap_hz", [0.0, 50.0, 100.0, 4000.0])
def test_duplicate_and_near_duplicate_carriers_are_refused_everywhere(recording, tmp_path, gap_hz):
    freqs = [150.02e6, 150.02e6 + gap_hz]
    with pytest.raises(CarrierError, match="tag_freqs.*\\[0\\].*\\[1\\]"):
        check_carriers(freqs, 150.05e6, 250e3)
    # the CLI's --tags
    with pytest.raises(Exception, match="--tags"):
        open_recording(recording, tag_freqs=freqs)
    # the recording's gyrocopter:tag_freqs
    d = str(tmp_path / "r")
    shutil.copytree(recording, d)
    meta = os.path.join(d, "recording.sigmf-meta")
    with open(meta) as f:
        m = json.load(f)
    m["global"]["gyrocopter:tag_freqs"] = freqs
    with open(meta, "w") as f:
        json.dump(m, f)
    with pytest.raises(Exception, match="gyrocopter:tag_freqs.*\\[0\\].*\\[1\\]"):
        open_recording(d)
    # the block
    from gnuradio.gyrocopter import pulse_detector
    with pytest.raises(ValueError, match="tag_freqs.*entries 0.*and 1"):
        pulse_detector(250e3, 150.05e6, freqs)


def test_the_block_and_the_rule_agree_on_spacing_and_band():
    from gnuradio.gyrocopter import pulse_detector
    need = min_spacing_hz(2000.0, 0.018)
    for gap in (need - 1.0, need + 1.0):
        for cf_off in (0.0, 125e3 - 2000.0 - 2 / 0.018 - 1.0, 125e3 - 2000.0 - 2 / 0.018 + 1.0):
            freqs = [150.0e6 + cf_off - gap, 150.0e6 + cf_off]
            try:
                check_carriers(freqs, 150.0e6, 250e3)
                ok_py = True
            except CarrierError:
                ok_py = False
            try:
                pulse_detector(250e3, 150.0e6, freqs)
                ok_cc = True
            except ValueError:
                ok_cc = False
            assert ok_py == ok_cc, (gap, cf_off)


# -- 7, 8: detector parameters -------------------------------------------------------

@pytest.mark.parametrize("kwargs,name", [
    *[(dict(freq_tolerance=t), "freq_tolerance") for t in (0.3, 0.2, 0.1, 0.01, 0.001, 0.0, 1e-300)],
    (dict(samp_rate=1e12), "samp_rate"),
    (dict(samp_rate=2e8, freq_tolerance=28.0), "samp_rate"),
    (dict(false_alarms_per_hour=1e12), "false_alarms_per_hour"),
    (dict(threshold_db=1e300), "threshold_db"),
    (dict(rssi_offset_db=1e308), "rssi_offset_db"),
    (dict(mount_offset_deg=1e300), "mount_offset_deg"),
    (dict(mount_offset_deg=1e20), "mount_offset_deg"),
    (dict(start_time=1e300), "start_time"),
    (dict(pose_wait=1e9), "pose_wait"),
    (dict(pulse_width=1e3), "pulse_width"),
])
def test_no_detector_parameter_crashes_or_hangs_the_constructor(kwargs, name):
    """Each ran in a child process: a segfault or a hang fails the test instead of the run."""
    import subprocess
    kw = {**dict(samp_rate=250e3, center_freq=150.05e6, tag_freqs=[150.02e6, 150.08e6]), **kwargs}
    code = ("from gnuradio.gyrocopter import pulse_detector\n"
            f"kw = {kw!r}\n"
            "try:\n"
            "    pulse_detector(kw.pop('samp_rate'), kw.pop('center_freq'), kw.pop('tag_freqs'), **kw)\n"
            "    print('ACCEPTED')\n"
            "except ValueError as e:\n"
            "    print(e)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-500:]
    assert f"parameter '{name}'" in r.stdout


def test_detector_bound_on_tolerance_still_detects_at_the_bound(recording, rec):
    """freq_tolerance at its bound 1/(2 pulse_width) builds and finds the pulses
    (the simulated carriers have no offset)."""
    from gnuradio.gyrocopter import pulse_detector
    det = pulse_detector(rec.samp_rate, rec.center_freq, rec.tag_freqs, freq_tolerance=0.5 / 0.018)
    assert det.threshold_db() > 0


def test_recording_with_absurd_sample_rate_or_offsets_is_refused_naming_the_key(recording, tmp_path):
    for key, where, value in (("core:sample_rate", "global", 1e12),
                              ("gyrocopter:rssi_offset_db", "global", 1e308),
                              ("gyrocopter:mount_offset_deg", "global", 1e20)):
        d = str(tmp_path / key.replace(":", "_"))
        shutil.copytree(recording, d)
        meta = os.path.join(d, "recording.sigmf-meta")
        with open(meta) as f:
            m = json.load(f)
        m[where][key] = value
        with open(meta, "w") as f:
            json.dump(m, f)
        with pytest.raises(Exception, match=key):
            open_recording(d)


# -- 9, 10, 11: recordings --------------------------------------------------------------

from gnuradio.gyrocopter.recordings.recording import RecordingError  # noqa: E402


def with_meta(recording, tmp_path, edit, name="m"):
    """A copy of the recording whose metadata ``edit(meta)`` changed."""
    from test_replay_recording import copy_recording, edit_meta
    d = copy_recording(recording, tmp_path / name)
    edit_meta(d, edit)
    return d


def set_global(key, value):
    return lambda m: m["global"].__setitem__(key, value)


@pytest.mark.parametrize("value,cause", [
    ("no_such_pattern", "not found"), (5, "must be a string"), ("/etc/passwd", "not an antenna"),
    ("/dev/zero", "is a device"), ("", "must be a string")])
def test_bad_antenna_pattern_is_an_error_naming_the_key(recording, tmp_path, value, cause):
    d = with_meta(recording, tmp_path, set_global("gyrocopter:antenna_pattern", value))
    with pytest.raises(RecordingError, match=f"gyrocopter:antenna_pattern.*{cause}"):
        open_recording(d)


def test_replay_uses_the_recorded_antenna_pattern(recording, tmp_path):
    from gnuradio.gyrocopter.replay.session import replay
    clean = replay(recording, particles=500)
    d = with_meta(recording, tmp_path, set_global("gyrocopter:antenna_pattern", "omni"))
    res = replay(d, particles=500)
    assert res.summary["tracker"]["pattern"] == "omni"
    assert clean.summary["tracker"]["pattern"] != "omni"
    # an omni antenna carries no bearing: the estimates are not the default pattern's
    assert [t["error_m"] for t in res.summary["per_tag"]] != pytest.approx(
        [t["error_m"] for t in clean.summary["per_tag"]], abs=1e-3)


def test_capture_gap_and_sample_count_mismatch_are_reported(recording, tmp_path):
    def gap(m):
        c0 = m["captures"][0]
        m["captures"].append({"core:sample_start": 1250000, "core:frequency": c0["core:frequency"],
                              "core:datetime": "2026-03-01T22:00:35.000000Z"})   # 5 s + 30 s
    r = open_recording(with_meta(recording, tmp_path, gap, "gap"))
    assert any("captures[1]" in i and "+30.000 s" in i for i in r.issues)
    r = open_recording(with_meta(recording, tmp_path,
                                 lambda m: m["captures"][0].__setitem__("core:sample_count", 100),
                                 "count"))
    assert any("describe 100 samples" in i and "2500000" in i for i in r.issues)


@pytest.mark.parametrize("edit,key", [
    (set_global("gyrocopter:clock_offset_s", "abc"), "gyrocopter:clock_offset_s"),
    (set_global("gyrocopter:clock_offset_s", 1e30), "gyrocopter:clock_offset_s"),
    (set_global("core:geolocation", {"type": "Point", "coordinates": [500.0, 12.0]}),
     "core:geolocation"),
    (set_global("core:geolocation", "here"), "core:geolocation"),
    (set_global("gyrocopter:origin", {"lat_deg": -34.4, "lon_deg": 148.7, "alt_m": 1e30}),
     "gyrocopter:origin.alt_m"),
])
def test_malformed_extension_fields_are_errors(recording, tmp_path, edit, key):
    with pytest.raises(RecordingError, match=key.replace(".", r"\.")):
        open_recording(with_meta(recording, tmp_path, edit))


def test_truth_origin_without_latitude_is_an_error(recording, tmp_path):
    d = str(tmp_path / "t")
    shutil.copytree(recording, d)
    path = os.path.join(d, "truth.json")
    with open(path) as f:
        truth = json.load(f)
    truth["origin"].pop("lat_deg")
    with open(path, "w") as f:
        json.dump(truth, f)
    with pytest.raises(RecordingError, match="truth.json: origin.lat_deg is missing"):
        open_recording(d)


def test_no_gps_fix_and_a_wrong_origin_are_named(recording, rec, tmp_path):
    def nofix(stamp, msg):
        if msg.get_type() == "GLOBAL_POSITION_INT" and since_start(rec, stamp) < 3.0:
            m = copy.copy(msg)
            m.lat = m.lon = 0
            return [(stamp, m, 1, 1)]
        return keep(stamp, msg)
    scan = scan_of(edited(recording, tmp_path, nofix))
    assert any("without a GPS fix" in i for i in scan.issues)
    assert not any("non-finite" in i for i in scan.issues)
    far = scan_tlog(rec.tlog_path, rec.start_epoch, (0.0, 0.0, 0.0), rec.duration_s)
    assert any("from the ENU origin (0.000000, 0.000000" in i and "wrong origin" in i
               for i in far.issues)


def test_deeply_nested_metadata_is_an_error_not_a_traceback(recording, tmp_path):
    d = str(tmp_path / "deep")
    shutil.copytree(recording, d)
    with open(os.path.join(d, "recording.sigmf-meta")) as f:
        m = json.load(f)
    text = json.dumps(m)[:-1] + ', "x": ' + "[" * 100000 + "]" * 100000 + "}"
    with open(os.path.join(d, "recording.sigmf-meta"), "w") as f:
        f.write(text)
    with pytest.raises(RecordingError, match="recording.sigmf-meta: JSON nested deeper than 64"):
        open_recording(d)


@pytest.mark.parametrize("kind,cause", [("dir", "is a directory"), ("fifo", "is a FIFO"),
                                        ("loop", "is a symlink loop"), ("zero", "is a device")])
def test_data_file_that_is_no_file_is_named_with_its_cause(recording, tmp_path, kind, cause):
    d = str(tmp_path / kind)
    shutil.copytree(recording, d)
    data = os.path.join(d, "recording.sigmf-data")
    os.remove(data)
    if kind == "dir":
        os.mkdir(data)
    elif kind == "fifo":
        os.mkfifo(data)
    elif kind == "loop":
        os.symlink(data, data)
    else:
        os.symlink("/dev/zero", data)
    with pytest.raises(RecordingError, match=f"recording.sigmf-data: {cause}"):
        open_recording(d)


# -- 12, 13: scenarios -------------------------------------------------------------------

@pytest.mark.parametrize("changes,key", [
    (dict(start_time="1900-01-01T00:00:00Z"), "start_time"),
    (dict(start_time="9999-01-01T00:00:00Z"), "start_time"),
    (dict(receiver__noise_floor_dbm=1e300), "receiver.noise_floor_dbm"),
    (dict(terrain={"type": "synthetic", "resolution_m": 0.01}), "terrain.resolution_m"),
    (dict(terrain={"type": "synthetic"}, area={"xmin": 0.0, "xmax": 1e7, "ymin": 0.0,
                                              "ymax": 1e7}), "area.xmax"),
    (dict(terrain={"type": "synthetic", "resolution_m": 1.0},
          area={"xmin": 0.0, "xmax": 5e3, "ymin": 0.0, "ymax": 5e3}), "terrain.resolution_m"),
    (dict(receiver__samp_rate=1e12), "receiver.samp_rate"),
    (dict(impairments={"impulsive": {"rate_hz": 1e6, "width_s": 1.0, "power_dbm": -30.0}}),
     "impairments.impulsive.rate_hz"),
    (dict(impairments={"impulsive": {"rate_hz": 1e3, "width_s": 0.01, "power_dbm": -30.0}}),
     "impairments.impulsive"),
    (dict(vehicle__altitude_m=-20.0), "vehicle.altitude_m"),
    (dict(receiver__full_scale_dbm=30.0, receiver__noise_floor_dbm=-150.0),
     "receiver.noise_floor_dbm"),
    (dict(tags__1__freq_hz=150.05e6 + 124e3), r"tags\[1\]\.freq_hz"),
])
def test_absurd_scenario_values_are_refused_naming_the_key(changes, key):
    with pytest.raises(ScenarioError, match=f"key '{key}'"):
        scenario_from_dict(scenario_with(**changes))


def test_iq_cost_is_estimated_before_simulating(tmp_path):
    from gnuradio.gyrocopter.core.scenario import check_cost
    sc = scenario_from_dict(scenario_with(receiver__samp_rate=5e7))   # valid at pulse level
    with pytest.raises(ScenarioError, match="key 'receiver.samp_rate'.*IQ chunk bytes"):
        check_cost(sc, iq=True)
    out = tmp_path / "never"
    with pytest.raises(ScenarioError, match="receiver.samp_rate"):
        generate_recording(sc, str(out))
    assert not out.exists()


def test_duplicate_yaml_keys_are_refused(tmp_path):
    import yaml
    path = tmp_path / "dup.yaml"
    path.write_text(yaml.safe_dump(SCENARIO) + "seed: 4\n")
    with pytest.raises(ScenarioError, match="duplicate key 'seed'"):
        load_scenario(str(path))
    nested = yaml.safe_dump(SCENARIO).replace("altitude_m: 50.0", "altitude_m: 50.0\n  altitude_m: 60.0")
    path.write_text(nested)
    with pytest.raises(ScenarioError, match="duplicate key 'altitude_m'"):
        load_scenario(str(path))


def test_cli_simulate_refuses_with_one_line_and_writes_nothing(tmp_path):
    import subprocess
    import yaml
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(scenario_with(start_time="1900-01-01T00:00:00Z")))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "gnuradio.gyrocopter.cli.main", "simulate", str(path),
                        "-o", str(out), "--quiet"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "start_time" in r.stderr
    assert not out.exists() or not os.listdir(out)


# -- 14, 15: injection -------------------------------------------------------------------

FORMULA = '=HYPERLINK("http://evil","x")'


@pytest.mark.parametrize("name", [FORMULA, "+1", "-2", "@SUM(A1)", "\tx", "\rx"])
def test_tags_csv_cells_never_start_a_formula(tmp_path, name):
    import csv as csvmod
    from gnuradio.gyrocopter.export import write_exports
    from gnuradio.gyrocopter.mission.result import tag_result
    cov = [100.0, 0.0, 0.0, 100.0]
    recs = [tag_result(0, name=name, freq_hz=150.02e6,
                       estimate={"tag": 0, "time": 5.0, "x": -10.0, "y": 20.0, "cov": cov,
                                 "det_cov": 1e4, "localized": True, "n_eff": 900.0,
                                 "n_updates": 9},
                       origin=(-34.44, 148.72, 480.0), start_epoch=1.77e9)]
    out = write_exports(str(tmp_path), recs, (-34.44, 148.72, 480.0), force=True)
    with open(out["csv"], newline="") as f:
        rows = list(csvmod.DictReader(f))
    assert rows[0]["name"] == "'" + name
    assert float(rows[0]["lat_deg"]) < 0          # numbers stay numbers (no quote on -34.4)


def test_recorded_formula_name_reaches_tags_csv_quoted(recording, tmp_path):
    import csv as csvmod
    from gnuradio.gyrocopter.replay.session import replay, write_outputs
    d = with_meta(recording, tmp_path, set_global("gyrocopter:tag_names", [FORMULA, "@x"]))
    res = replay(d, particles=300)
    out = write_outputs(res, str(tmp_path / "out"), map_png=False)
    with open(out["csv"], newline="") as f:
        names = [r["name"] for r in csvmod.DictReader(f)]
    assert names == ["'" + FORMULA, "'@x"]


def test_names_with_control_characters_are_refused_where_they_enter(recording, tmp_path):
    data = scenario_with(tags__0__name="bad\x00name")
    with pytest.raises(ScenarioError, match=r"tags\[0\]\.name.*control characters"):
        scenario_from_dict(data)
    d = with_meta(recording, tmp_path, set_global("gyrocopter:tag_names", ["a", "b\x1bc"]))
    with pytest.raises(RecordingError, match=r"gyrocopter:tag_names\[1\].*control characters"):
        open_recording(d)


def test_every_export_stays_valid_and_feature_ids_are_unique(tmp_path):
    import xml.etree.ElementTree as ET
    from gnuradio.gyrocopter.export import write_exports
    from gnuradio.gyrocopter.mission.result import tag_result
    cov = [100.0, 0.0, 0.0, 100.0]
    recs = [tag_result(k, name=n, freq_hz=150.02e6 + 3e4 * k,
                       estimate={"tag": k, "time": 5.0, "x": 10.0 * k, "y": 20.0, "cov": cov,
                                 "det_cov": 1e4, "localized": True, "n_eff": 900.0,
                                 "n_updates": 9},
                       origin=(-34.44, 148.72, 480.0), start_epoch=1.77e9)
            for k, n in enumerate(["same", "same", "nul\x00<&>"])]
    out = write_exports(str(tmp_path), recs, (-34.44, 148.72, 480.0), force=True)
    ET.parse(out["kml"])                                   # well-formed XML
    with open(out["geojson"]) as f:
        ids = [feat["id"] for feat in json.load(f)["features"]]
    assert len(ids) == len(set(ids)) == 6


def test_web_page_renders_names_as_text_and_forbids_inline_styles():
    from test_web_map import ORIGIN as WEB_ORIGIN, _chrome, count, get, serving, wait_for
    from gnuradio.gyrocopter.web import Feed
    evil = ['<img src=x id=inj1><a id=inj2 href="http://evil">x</a>',
            "<style id=inj3>body{display:none}</style>"]
    feed = Feed(WEB_ORIGIN, tag_names=evil)
    cov = [60.0, 10.0, 10.0, 40.0]
    with serving(feed) as server:
        _, headers, _ = get(server.url + "state")
        csp = headers["Content-Security-Policy"]
        assert "unsafe-inline" not in csp and "style-src 'self'" in csp
        feed.publish("pose", {"time": 1.0, "x": 0.0, "y": 0.0, "z": 50.0, "yaw": 0.0})
        for tag in (0, 1):
            feed.publish("pulse", {"tag": tag, "freq_hz": 150.1e6, "time": 1.5, "rssi_db": -70.0,
                                   "snr_db": 20.0, "pose_valid": True, "x": 5.0, "y": 5.0,
                                   "z": 50.0, "yaw": 0.0})
            feed.publish("estimate", {"tag": tag, "time": 2.0, "x": 100.0 * (tag + 1), "y": 50.0,
                                      "cov": cov, "det_cov": 2300.0, "localized": False,
                                      "n_eff": 900.0, "n_updates": 5})
        driver = _chrome()
        try:
            driver.get(server.url)
            wait_for(driver, f"return window.gc && window.gc.shown[{feed.seq}] !== undefined",
                     what="the last event")
            assert driver.execute_script("return window.gc.leaflet") is True
            assert count(driver, "path.gc-estimate") == 2          # the map still draws
            for sel in ("#inj1", "#inj2", "#inj3"):
                assert count(driver, sel) == 0, sel
            labels = driver.execute_script(
                "return Array.from(document.querySelectorAll('.gc-tag-label'))"
                ".map(function (e) { return e.textContent; });")
            assert sorted(labels) == sorted(evil)
        finally:
            driver.quit()


def test_vehicle_below_the_terrain_is_refused_naming_the_altitude():
    from gnuradio.gyrocopter.sim.pulse_level import PulseLevelSimulator
    for seed in range(1, 40):
        data = scenario_with(seed=seed, terrain={"type": "synthetic", "relief_m": 400.0},
                             vehicle__altitude_m=20.0)
        sc = scenario_from_dict(data)
        try:
            sim = PulseLevelSimulator(sc)
        except ScenarioError as exc:
            assert "key 'vehicle.altitude_m'" in str(exc) and "above the terrain" in str(exc)
            return
        assert float(sim.terrain.height(sc.vehicle.x, sc.vehicle.y)) < 20.0 - 0.5
    pytest.fail("no seed put the start below the ground")


# -- the live path: the same identity and motion checks, with counts -------------------------

def _live_source(poses):
    from gnuradio.gyrocopter.mavlink.telemetry_source import TelemetrySource
    src = TelemetrySource("udpin:127.0.0.1:14550", poses.append, target_system=1,
                          target_component=1, receipt_clock=lambda: 1.7e9 + len(poses) * 0.1)
    src.open()
    return src


def _packed(msg, sysid, compid):
    from gnuradio.gyrocopter.mavlink.link import dialect
    msg.pack(dialect().MAVLink(None, sysid, compid))
    return _decoded(msg)


def test_live_link_reports_every_other_sender_with_counts_and_drops_jumps():
    enc = TelemetryEncoder((-34.44, 148.72, 480.0))
    poses = []
    src = _live_source(poses)
    for k in range(60):
        t = k * 0.1
        y = 5.0 * t + (900e3 if 2.0 <= t < 2.8 else 0.0)
        f = enc.fields(int(t * 1e3) + 30000, 0.0, y, 50.0, 0.0, 0.0, 5.0, 0.0, 0.0)
        for msg in enc.messages(f):
            src._receive(_packed(msg, 1, 1), 0.0)
        if k % 3 == 0:
            src._receive(_packed(enc.messages(f)[2], 1, 191), 0.0)     # companion's ATTITUDE
        if k % 5 == 0:
            src._receive(_packed(enc.messages(f)[1], 2, 1), 0.0)       # another vehicle
    assert src.stats["others"] == {"1/191": 20, "2/1": 12}
    assert src.stats["position_glitches"] == 8
    assert poses and max(p["y"] for p in poses) < 40.0


def test_cli_replay_with_an_absent_target_system_is_one_line_exit_2(recording, tmp_path):
    out = tmp_path / "out"
    r = subprocess_cli(["replay", recording, "--target-system", "7", "-o", str(out), "--quiet"])
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "7/1" in r.stderr
    assert not out.exists() or not os.listdir(out)


def subprocess_cli(argv):
    import subprocess
    return subprocess.run([sys.executable, "-m", "gnuradio.gyrocopter.cli.main", *argv],
                          capture_output=True, text=True, timeout=300)


def test_recording_time_beyond_2100_and_a_fifo_tlog_are_named(recording, rec, tmp_path):
    d = with_meta(recording, tmp_path, lambda m: m["captures"][0].__setitem__(
        "core:datetime", "9999-01-01T00:00:00Z"), "late")
    with pytest.raises(RecordingError, match="core:datetime.*1970..2100"):
        open_recording(d)
    fifo = str(tmp_path / "t.tlog")
    os.mkfifo(fifo)
    with pytest.raises(TelemetryError, match="is a FIFO"):
        scan_tlog(fifo, rec.start_epoch, rec.origin, rec.duration_s)
