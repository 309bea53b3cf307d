"""The replay flowgraph end to end on short simulated recordings: pulses line up
with the ground truth and carry the recorded poses, estimates come out, the
run is deterministic, defects (no / late / gappy telemetry, truncated data,
cf32) are handled and reported, pacing holds, and `gyrocopter replay` writes
its outputs (and refuses to overwrite them)."""
import contextlib
import csv
import io
import json
import os
import shutil

import numpy as np
import pytest

from gnuradio.gyrocopter.cli.main import main as cli_main
from gnuradio.gyrocopter.replay.session import replay
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim import scripted_track
from gnuradio.gyrocopter.sim.recording import generate_recording
from gnuradio.gyrocopter.sim.trajectory import PoseTrack
from gnuradio.gyrocopter.recordings.tlog_io import write_tlog

DURATION = 12.0
PARTICLES = 2000


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("rec"))
    generate_recording(default_scenario(), out, duration_s=DURATION)
    return out


@pytest.fixture(scope="module")
def clean(recording):
    return replay(recording, particles=PARTICLES)


def truth_pulses(rec_dir):
    with open(os.path.join(rec_dir, "pulses.csv")) as f:
        return [r for r in csv.DictReader(f) if r["detected"] == "True"]


def test_pulses_match_truth_and_carry_the_recorded_pose(recording, clean):
    truth = truth_pulses(recording)
    got = clean.pulses
    assert clean.summary["pulses_without_pose"] == 0
    assert abs(len(got) - len(truth)) <= max(2, len(truth) // 20)
    matched = 0
    for t in truth:
        tt, tag = float(t["time"]), int(t["tag"])
        near = [p for p in got if p["tag"] == tag and abs(p["time"] - tt) < 0.005]
        if not near:
            continue
        matched += 1
        p = near[0]
        # the pose is the tlog's, interpolated at the pulse time (receiver clock)
        assert p["x"] == pytest.approx(float(t["x"]), abs=0.5)
        assert p["y"] == pytest.approx(float(t["y"]), abs=0.5)
        dyaw = (p["yaw"] - float(t["yaw"]) + np.pi) % (2 * np.pi) - np.pi
        assert abs(dyaw) < np.radians(2.0)
    assert matched >= 0.9 * len(truth)


def test_estimates_for_every_heard_tag(clean):
    s = clean.summary
    heard = {p["tag"] for p in clean.pulses}
    assert set(clean.final) == heard and len(heard) == s["n_tags"]
    assert s["estimates"] == s["windows"] > 0
    for e in clean.final.values():
        assert e["n_updates"] > 0 and e["det_cov"] > 0
        assert "error_m" in e        # ground truth beside the recording is used
    xmin, xmax, ymin, ymax = s["area"]
    for e in clean.final.values():
        assert xmin - 200 <= e["x"] <= xmax + 200 and ymin - 200 <= e["y"] <= ymax + 200


def test_replay_is_deterministic(recording, clean):
    # The same pulses with the same poses, to float rounding: FFTW_MEASURE
    # plans (gr::fft) may pick another algorithm when another process has
    # rewritten the shared wisdom file, which moves results in the last bits
    # (seen: 1.6e-12 s on a pulse time).
    again = replay(recording, particles=PARTICLES)
    assert [(p["tag"], p["pose_valid"]) for p in again.pulses] == \
           [(p["tag"], p["pose_valid"]) for p in clean.pulses]
    for a, b in zip(again.pulses, clean.pulses):
        assert a["time"] == pytest.approx(b["time"], abs=1e-9)
        assert a["rssi_db"] == pytest.approx(b["rssi_db"], abs=1e-4)
    for k, e in clean.final.items():
        assert again.final[k]["x"] == pytest.approx(e["x"], abs=1e-3)
        assert again.final[k]["det_cov"] == pytest.approx(e["det_cov"], rel=1e-3)


def test_without_telemetry_pulses_only_and_said_so(recording, clean):
    r = replay(recording, particles=PARTICLES, no_telemetry=True)
    assert r.summary["telemetry"] is None
    assert len(r.pulses) == len(clean.pulses)
    assert not any(p["pose_valid"] for p in r.pulses)
    assert r.summary["estimates"] == 0
    assert any("no telemetry" in i and "pulses only" in i for i in r.summary["issues"])


@pytest.mark.parametrize("exact_wait", [True, False])
def test_late_and_gappy_telemetry(recording, tmp_path, exact_wait):
    d = str(tmp_path / "late")
    shutil.copytree(recording, d)
    sc = default_scenario()
    tr = scripted_track(sc, DURATION)
    vx, vy, vz, wz = tr.velocity(tr.time)
    keep = (tr.time >= 3.0) & ((tr.time < 6.0) | (tr.time > 8.0))
    sub = PoseTrack(tr.time[keep], tr.x[keep], tr.y[keep], tr.z[keep], tr.yaw[keep],
                    vx=vx[keep], vy=vy[keep], vz=vz[keep], yaw_rate=wz[keep])
    write_tlog(os.path.join(d, "recording.tlog"), sub,
               (sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m), sc.start_epoch, force=True)
    r = replay(d, particles=PARTICLES, exact_wait=exact_wait)
    for p in r.pulses:
        inside = 3.0 <= p["time"] <= 6.0 or 8.0 <= p["time"] <= DURATION
        if p["time"] < 2.9 or 6.1 < p["time"] < 7.9:
            assert not p["pose_valid"], p
        elif inside and abs(p["time"] - 3.0) > 0.1 and abs(p["time"] - 8.0) > 0.1 \
                and abs(p["time"] - 6.0) > 0.1:
            assert p["pose_valid"], p
    text = " ".join(r.summary["issues"])
    assert "starts 3.0 s after the IQ" in text and "gap" in text and "have no pose" in text
    if exact_wait:
        assert r.summary["telemetry_stalls"] == 0      # exact waiting, no timeouts needed
    else:
        # the GRC way: a wall-clock stall timeout per telemetry silence, never a hang
        assert 1 <= r.summary["telemetry_stalls"] <= 4
    assert r.summary["estimates"] > 0


def test_cf32_recording_and_truncated_data(tmp_path):
    d = str(tmp_path / "cf32")
    generate_recording(default_scenario(), d, duration_s=5.0, datatype="cf32_le")
    data = os.path.join(d, "recording.sigmf-data")
    full = os.path.getsize(data) // 8
    with open(data, "r+b") as f:
        f.truncate(8 * (full * 3 // 5) + 5)     # 3 s of samples and a partial one
    r = replay(d, particles=PARTICLES)
    assert r.summary["samples"] == full * 3 // 5
    assert r.summary["duration_s"] == pytest.approx(3.0)
    assert r.pulses and all(p["time"] < 3.0 for p in r.pulses)
    assert all(p["pose_valid"] for p in r.pulses)
    text = " ".join(r.summary["issues"])
    assert "ends inside a sample" in text and "the data file is short" in text
    # the telemetry outlasting the IQ is expected when the IQ was cut: no complaint
    assert "before the end of the IQ" not in text


def test_paced_replay_is_not_faster_than_the_pace(recording):
    r = replay(recording, particles=500, pace=8.0)
    assert r.summary["wall_s"] >= 0.9 * DURATION / 8.0
    assert r.summary["pulses_without_pose"] == 0


def run_cli(argv):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = cli_main(argv)
    return rc, out.getvalue()


def test_cli_writes_outputs_and_refuses_to_overwrite(recording, tmp_path):
    out_dir = str(tmp_path / "out")
    rc, text = run_cli(["replay", recording, "-o", out_dir, "--json", "--quiet",
                        "--particles", str(PARTICLES)])
    assert rc == 0
    summary = json.loads(text.strip().splitlines()[-1])
    assert summary["replay_realtime_factor"] > 0 and summary["pulses"] > 0
    for kind in ("pulses", "estimates", "map", "geojson", "kml"):
        assert os.path.getsize(summary["outputs"][kind]) > 0
    assert "carrier (MHz)" in text             # the per-tag table
    with open(summary["outputs"]["pulses"]) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == summary["pulses"]
    est = json.load(open(summary["outputs"]["estimates"]))
    assert {e["tag"] for e in est["final"]} == {r["tag"] for r in summary["per_tag"]
                                                if r["estimate"] is not None}
    assert all("geodetic" in e for e in est["final"])
    geo = json.load(open(summary["outputs"]["geojson"]))
    assert geo["type"] == "FeatureCollection" and len(geo["features"]) >= 2
    before = os.path.getmtime(summary["outputs"]["pulses"])
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc2, _ = run_cli(["replay", recording, "-o", out_dir, "--quiet"])
    assert rc2 == 2 and "refusing to overwrite" in err.getvalue()
    assert os.path.getmtime(summary["outputs"]["pulses"]) == before


def test_cli_names_a_missing_recording(tmp_path):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc, _ = run_cli(["replay", str(tmp_path / "nope"), "--quiet"])
    assert rc == 2 and "nope" in err.getvalue()
