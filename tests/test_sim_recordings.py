"""Recordings: SigMF IQ (valid metadata, amplitude convention), MAVLink tlog
round trip through pymavlink, ground truth, overwrite protection, the CLI."""
import json
import math
import os

import numpy as np
import pytest

from gnuradio.gyrocopter.cli.main import main as cli_main
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim import scripted_track
from gnuradio.gyrocopter.recordings.sigmf_io import from_ci16, to_ci16
from gnuradio.gyrocopter.sim.iq_level import IQSynthesizer
from gnuradio.gyrocopter.sim.recording import generate_recording
from gnuradio.gyrocopter.recordings.sigmf_io import (read_sigmf_meta, read_sigmf_samples,
                                              sigmf_start_epoch)
from gnuradio.gyrocopter.recordings.tlog_io import read_tlog, tlog_poses
from gnuradio.gyrocopter.recordings.truth import load_truth

DURATION = 6.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec")
    sc = default_scenario()
    summary = generate_recording(sc, str(out), duration_s=DURATION)
    return sc, str(out), summary


# --- IQ amplitude convention (docs/architecture.md, pulse message) ----------------

def test_pulse_amplitude_frequency_and_extent():
    sc = default_scenario()
    synth = IQSynthesizer(sc, rng=0, noise=False)
    fs = sc.receiver.samp_rate
    p_dbm = -50.0
    synth.add_pulses([0.5], [p_dbm], 0.018, sc.receiver.center_freq + 20e3)
    x = synth.render(0, int(fs))
    on = np.abs(x) > 0
    amp = 10 ** ((p_dbm - sc.receiver.full_scale_dbm) / 20)     # -30 dBFS
    np.testing.assert_allclose(np.abs(x[on]), amp, rtol=1e-5)
    assert 20 * np.log10(np.abs(x[on]).mean()) == pytest.approx(-30.0, abs=1e-4)
    assert on.sum() == pytest.approx(0.018 * fs, abs=1)
    centre = np.flatnonzero(on).mean() / fs
    assert centre == pytest.approx(0.5, abs=1.0 / fs)
    step = np.angle(x[on][1:] * np.conj(x[on][:-1]))
    np.testing.assert_allclose(step, 2 * np.pi * 20e3 / fs, atol=1e-4)
    assert synth.pending == 0


def test_noise_power_per_sample():
    sc = default_scenario()
    synth = IQSynthesizer(sc, rng=1)
    n = 1_000_000
    x = synth.render(0, n)
    power = np.mean(np.abs(x.astype(np.complex128)) ** 2)
    expected = 10 ** ((sc.receiver.noise_dbm() - sc.receiver.full_scale_dbm) / 10)
    # |x|^2 is exponential: the mean has relative sd 1/sqrt(n) = 0.1%
    assert power == pytest.approx(expected, rel=5 / math.sqrt(n))


def test_ci16_scaling_and_clipping():
    x = np.array([0.5 + 0.25j, 2.0 - 3.0j], dtype=np.complex64)
    raw = to_ci16(x)
    np.testing.assert_array_equal(raw, [16384, 8192, 32767, -32768])   # ADC clips
    np.testing.assert_allclose(from_ci16(raw)[0], 0.5 + 0.25j, atol=1e-4)


def test_cw_interferer_and_impulsive_noise():
    from gnuradio.gyrocopter.core.scenario import CwInterferer, ImpulsiveNoise
    sc = default_scenario()
    fs = sc.receiver.samp_rate
    sc.impairments.cw_interferer = CwInterferer(freq_hz=sc.receiver.center_freq + 31_250.0,
                                                power_dbm=-50.0)
    x = IQSynthesizer(sc, rng=2, noise=False).render(0, 8000)
    # a CW carrier of constant amplitude -30 dBFS at +31.25 kHz (bin 1000 of 8000)
    np.testing.assert_allclose(np.abs(x), 10 ** (-30 / 20), rtol=1e-5)
    assert np.argmax(np.abs(np.fft.fft(x))) == 1000
    sc.impairments.cw_interferer = None
    sc.impairments.impulsive = ImpulsiveNoise(rate_hz=50.0, power_dbm=-40.0, width_s=1e-4)
    x = IQSynthesizer(sc, rng=3, noise=False).render(0, int(4 * fs))
    bursts = np.count_nonzero(np.diff((np.abs(x) > 0).astype(int)) == 1)
    # Poisson(200) bursts (a few may merge): 5 sd margin
    assert abs(bursts - 200) < 5 * math.sqrt(200)


# --- SigMF ---------------------------------------------------------------------

def test_sigmf_metadata(recording):
    sc, out, summary = recording
    meta = read_sigmf_meta(os.path.join(out, "recording"))
    g = meta["global"]
    assert g["core:datatype"] == "ci16_le"
    assert g["core:sample_rate"] == sc.receiver.samp_rate
    cap = meta["captures"][0]
    assert cap["core:frequency"] == sc.receiver.center_freq
    assert sigmf_start_epoch(meta) == pytest.approx(sc.start_epoch, abs=1e-6)
    # SigMF core:geolocation is a global field (a GeoJSON point: lon, lat, alt)
    assert g["core:geolocation"]["coordinates"][:2] == [sc.origin.lon_deg, sc.origin.lat_deg]
    assert g["core:recorder"].startswith("gr-gyrocopter ") and "simulate" in g["core:recorder"]
    assert g["gyrocopter:origin"] == {"lat_deg": sc.origin.lat_deg, "lon_deg": sc.origin.lon_deg,
                                      "alt_m": sc.origin.alt_m}
    assert g["gyrocopter:mount_offset_deg"] == sc.antenna.mount_offset_deg
    assert len(meta["annotations"]) == summary["pulses_emitted"]
    starts = [a["core:sample_start"] for a in meta["annotations"]]
    assert starts == sorted(starts)
    size = os.path.getsize(os.path.join(out, "recording.sigmf-data"))
    assert size == 4 * int(DURATION * sc.receiver.samp_rate)


def test_sigmf_validates_with_the_sigmf_package(recording):
    sigmf = pytest.importorskip("sigmf")
    from sigmf import sigmffile, validate
    _, out, summary = recording
    path = os.path.join(out, "recording.sigmf-meta")
    with open(path) as f:
        validate.validate(json.load(f))
    handle = sigmffile.fromfile(path)
    assert handle.sample_count == int(DURATION * handle.get_global_field("core:sample_rate"))
    assert len(handle.get_annotations()) == summary["pulses_emitted"]
    assert sigmf is not None


def test_annotated_pulses_are_in_the_samples(recording):
    sc, out, _ = recording
    truth = load_truth(out)
    x = read_sigmf_samples(os.path.join(out, "recording"))
    noise = 10 ** ((sc.receiver.noise_dbm() - sc.receiver.full_scale_dbm) / 10)
    strong = [p for p in truth["pulses"] if p["snr_db"] > 30]
    assert len(strong) >= 10
    for p in strong:
        seg = x[p["sample_start"]:p["sample_start"] + p["sample_count"]].astype(np.complex128)
        # mean power over the pulse = |A|^2 + noise, |A| from the measured RSSI
        amp2 = 10 ** ((p["rssi_db"] - sc.receiver.full_scale_dbm) / 10)
        assert np.mean(np.abs(seg) ** 2) == pytest.approx(amp2 + noise, rel=0.1)


# --- tlog -----------------------------------------------------------------------

def test_tlog_round_trip_through_pymavlink(recording):
    from pymavlink import mavutil
    sc, out, _ = recording
    path = os.path.join(out, "recording.tlog")
    conn = mavutil.mavlink_connection(path)
    counts = {}
    stamps = []
    while True:
        msg = conn.recv_match()
        if msg is None:
            break
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
        if msg.get_type() == "ATTITUDE":
            stamps.append(msg._timestamp)
    rate = sc.vehicle.telemetry_rate_hz
    n = int(DURATION * rate) + 1
    assert counts["ATTITUDE"] == counts["LOCAL_POSITION_NED"] == counts["GLOBAL_POSITION_INT"] == n
    assert counts["HEARTBEAT"] == int(DURATION) + 1
    assert "BAD_DATA" not in counts
    assert np.median(np.diff(stamps)) == pytest.approx(1.0 / rate, abs=1e-5)
    assert stamps[0] == pytest.approx(sc.start_epoch, abs=1e-5)


def test_tlog_poses_match_the_flown_track(recording):
    sc, out, _ = recording
    track = scripted_track(sc, DURATION)
    origin = (sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m)
    for source in ("global", "local"):
        poses = tlog_poses(os.path.join(out, "recording.tlog"), origin=origin,
                           start_time=sc.start_epoch, position_source=source)
        assert len(poses) == len(track)
        t = np.array([p["time"] for p in poses])
        np.testing.assert_allclose(t, track.time, atol=2e-6)
        np.testing.assert_allclose([p["x"] for p in poses], track.x, atol=0.02)
        np.testing.assert_allclose([p["y"] for p in poses], track.y, atol=0.02)
        np.testing.assert_allclose([p["z"] for p in poses], track.z, atol=0.02)
        dyaw = np.array([p["yaw"] for p in poses]) - track.yaw
        np.testing.assert_allclose(np.cos(dyaw), 1.0, atol=1e-10)


def test_local_position_is_ned(recording):
    sc, out, _ = recording
    track = scripted_track(sc, DURATION)
    for stamp, msg in read_tlog(os.path.join(out, "recording.tlog"), types="LOCAL_POSITION_NED"):
        k = int(round((stamp - sc.start_epoch) * sc.vehicle.telemetry_rate_hz))
        assert msg.x == pytest.approx(track.y[k], abs=1e-3)     # north = ENU y
        assert msg.y == pytest.approx(track.x[k], abs=1e-3)     # east = ENU x
        assert msg.z == pytest.approx(-track.z[k], abs=1e-3)    # down = -up
        break


# --- ground truth ------------------------------------------------------------------

def test_truth_files(recording):
    sc, out, summary = recording
    truth = load_truth(out)
    assert truth["tag_freqs"] == sc.tag_freqs
    assert truth["rssi_offset_db"] == sc.receiver.full_scale_dbm
    assert len(truth["pulses"]) == summary["pulses_emitted"]
    assert len(truth["tracks"]) == 5
    for p in truth["pulses"]:
        assert 0.0 < p["time"] < DURATION
        assert -math.pi <= p["true_bearing"] < math.pi
    with open(os.path.join(out, "pulses.csv")) as f:
        assert len(f.readlines()) == summary["pulses_emitted"] + 1
    assert os.path.isfile(os.path.join(out, "scenario.yaml"))


# --- overwrite protection and the CLI ----------------------------------------------

def test_refuses_to_overwrite(recording):
    sc, out, _ = recording
    before = os.path.getmtime(os.path.join(out, "recording.sigmf-data"))
    # the library names its own option; the CLI's --force is checked below
    with pytest.raises(FileExistsError, match="force=True"):
        generate_recording(sc, out, duration_s=1.0)
    assert os.path.getmtime(os.path.join(out, "recording.sigmf-data")) == before


def test_cli_simulate_json_and_force(tmp_path, capsys):
    out = str(tmp_path / "cli")
    rc = cli_main(["simulate", "paper_sim", "-o", out, "--duration", "2", "--format", "cf32_le",
                   "--json", "--quiet"])
    assert rc == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    summary = json.loads(last)
    assert summary["datatype"] == "cf32_le"
    assert os.path.getsize(os.path.join(out, "recording.sigmf-data")) == 8 * 500_000
    rc = cli_main(["simulate", "paper_sim", "-o", out, "--duration", "2", "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "refusing to overwrite" in err
    assert "--force" in err          # the CLI quotes its own option
    rc = cli_main(["simulate", "paper_sim", "-o", out, "--duration", "1", "--quiet", "--force"])
    assert rc == 0
    assert os.path.getsize(os.path.join(out, "recording.sigmf-data")) == 4 * 250_000


def test_cli_no_iq_and_mavlogdump(tmp_path):
    import shutil
    import subprocess
    import sys
    out = str(tmp_path / "noiq")
    assert cli_main(["simulate", "field_trial", "-o", out, "--duration", "3", "--no-iq",
                     "--quiet"]) == 0
    assert not os.path.exists(os.path.join(out, "recording.sigmf-data"))
    assert len(load_truth(out)["tracks"]) == 4
    tool = shutil.which("mavlogdump.py")
    if tool is None:
        pytest.skip("mavlogdump.py not on PATH")
    res = subprocess.run([sys.executable, tool, "--types", "ATTITUDE", "--format", "csv",
                          os.path.join(out, "recording.tlog")], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0
    rows = [r for r in res.stdout.splitlines() if r.strip()]
    assert len(rows) == 1 + 3 * 25 + 1            # header + 25 Hz for 3 s (start included)


def test_cli_bad_scenario_names_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("area: 3\n")
    rc = cli_main(["simulate", str(bad), "-o", str(tmp_path / "x"), "--quiet"])
    assert rc == 2
    assert "bad.yaml" in capsys.readouterr().err


# --- scenario.yaml loads back (issue 23, item 5) ------------------------------------

def test_the_scenario_yaml_of_a_recording_from_scenario_from_dict_loads_back(tmp_path):
    """A scenario built in memory (no file to copy) is saved with to_dict: a path with
    no waypoints used to be written with ``loop: true``, which the loader refuses."""
    import yaml
    from gnuradio.gyrocopter.core.paths import data_path
    from gnuradio.gyrocopter.core.scenario import load_scenario, scenario_from_dict
    d = yaml.safe_load(open(data_path("scenarios/suite/ci_fast_small.yaml")))
    d["area"] = {"polygon": [[0, 0], [500, 0], [500, 500], [0, 500]],
                 "no_fly": [[[200, 120], [300, 120], [300, 200], [200, 200]]]}
    sc = scenario_from_dict(d)
    assert sc.vehicle.path.waypoints == [] and sc.vehicle.path.loop is True
    generate_recording(sc, str(tmp_path), duration_s=2.0, iq=False)
    again = load_scenario(str(tmp_path / "scenario.yaml"))
    assert again.to_dict() == sc.to_dict()
    assert again.vehicle.path.loop is True and again.area.no_fly == sc.area.no_fly
    # a looping path with waypoints keeps its loop; loop: false without waypoints too
    for path in ({"waypoints": [[0, 0], [100, 0]], "loop": True}, {"loop": False}):
        d2 = dict(d, vehicle=dict(d["vehicle"], path=path))
        s2 = scenario_from_dict(d2)
        back = scenario_from_dict(yaml.safe_load(yaml.safe_dump(s2.to_dict())))
        assert back.vehicle.path.loop == path["loop"] and back.to_dict() == s2.to_dict()


def test_every_bundled_scenario_round_trips_through_yaml():
    import glob
    import yaml
    from gnuradio.gyrocopter.core.paths import data_path
    from gnuradio.gyrocopter.core.scenario import load_scenario, scenario_from_dict
    files = sorted(glob.glob(os.path.join(data_path("scenarios"), "**", "*.yaml"),
                             recursive=True))
    assert len(files) >= 10
    for f in files:
        sc = load_scenario(f)
        back = scenario_from_dict(yaml.safe_load(yaml.safe_dump(sc.to_dict(), sort_keys=False)),
                                  source=f)
        assert back.to_dict() == sc.to_dict(), f
