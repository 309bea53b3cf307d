"""The detector's K-pulse mode from the command line (docs/cli.md "K-pulse mode"):
`gyrocopter detect` and `gyrocopter replay` take --fold-pulses K and the fold
settings with the block's defaults and bounds, report them, hear weak pulses
that single-pulse detection misses, and the replay's tracker admits the late
pulses of a fold (estimation.gates.max_late_for_fold_s)."""
import argparse
import contextlib
import csv
import io
import json
import os

import pytest
import yaml

from gnuradio.gyrocopter import pulse_detector
from gnuradio.gyrocopter.cli import options
from gnuradio.gyrocopter.cli.main import main as gyro
from gnuradio.gyrocopter.core.paths import data_path
from gnuradio.gyrocopter.core.scenario import scenario_from_dict
from gnuradio.gyrocopter.estimation.gates import DEFAULT_MAX_LATE_S, max_late_for_fold_s
from gnuradio.gyrocopter.sim.recording import generate_recording

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DURATION_S = 12.0
# the steady weak tag: E/N0 9.8-9.9 dB per pulse (checked below). Ideal P_d
# (analysis.detection_theory) there: one pulse 0.03 (threshold 13.05 dB in
# K-pulse mode), the K = 4 sum 0.87 (threshold 15.07 dB); the block needs
# 9.76 dB for 0.9 at K = 4 (docs/detector.md)
TAG_DISTANCE_M = 1900.0
EN0_DB = (9.6, 10.1)


@pytest.fixture(scope="module")
def weak(tmp_path_factory):
    """weak_tags with one tag straight ahead of a non-gyrating, slowly flying
    vehicle: every pulse meets the antenna's boresight at the same E/N0."""
    with open(data_path("scenarios", "weak_tags.yaml")) as f:
        d = yaml.safe_load(f)
    d["vehicle"].update(yaw_rate_deg_s=0.0, speed_m_s=1.0)
    d["tags"] = [dict(d["tags"][2], x=d["vehicle"]["x"], y=d["vehicle"]["y"] + TAG_DISTANCE_M)]
    out = str(tmp_path_factory.mktemp("weak"))
    generate_recording(scenario_from_dict(d), out, duration_s=DURATION_S)
    with open(os.path.join(out, "truth.json")) as f:
        truth = json.load(f)
    return out, truth


def run_json(argv):
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        rc = gyro(argv)
    assert rc == 0, err.getvalue()[-2000:]
    return json.loads(buf.getvalue().strip().splitlines()[-1]), err.getvalue()


def test_fold_defaults_are_the_blocks():
    with open(os.path.join(ROOT, "grc", "gyrocopter_pulse_detector.block.yml")) as f:
        grc = {p["id"]: p for p in yaml.safe_load(f)["parameters"]}
    p = argparse.ArgumentParser()
    options.add_fold(p)
    args = p.parse_args([])
    for option, (param, default) in options.FOLD_OPTIONS.items():
        assert float(grc[param]["default"]) == default, option
        assert getattr(args, option[2:].replace("-", "_")) == default, option
    assert options.fold_detector_kwargs(args) == {}          # K = 1: the block untouched


def test_fold_bounds_are_the_blocks():
    # the block's constructor is the home of the checks; the options restate only
    # its fixed bounds, so a bad K or period fails in argparse
    def make(**fold):
        return pulse_detector(50e3, 0.0, [0.0], **fold)
    assert make(fold_pulses=options.FOLD_MAX_PULSES).fold_pulses() == options.FOLD_MAX_PULSES
    with pytest.raises(ValueError, match="fold_pulses"):
        make(fold_pulses=options.FOLD_MAX_PULSES + 1)
    assert make(fold_pulses=2, fold_period_s=options.FOLD_MAX_PERIOD_S).fold_pulses() == 2
    with pytest.raises(ValueError, match="fold_period_s"):
        make(fold_pulses=2, fold_period_s=options.FOLD_MAX_PERIOD_S * 1.001)


def test_detect_folding_hears_the_weak_pulses_single_pulses_miss(weak, tmp_path):
    rec, truth = weak
    true_t = [p["time"] for p in truth["pulses"] if p["emitted"]]
    sens = truth["sensitivity_dbm"][0]          # the power at E/N0 = detection_snr_db
    en0 = [p["true_rssi_db"] - sens + 13.0 for p in truth["pulses"]]
    assert EN0_DB[0] <= min(en0) and max(en0) <= EN0_DB[1]
    one, _ = run_json(["detect", rec, "-o", str(tmp_path / "k1"), "--json", "--quiet"])
    four, _ = run_json(["detect", rec, "-o", str(tmp_path / "k4"), "--json", "--quiet",
                        "--fold-pulses", "4"])
    assert one["fold_pulses"] == 1 and "fold_counts" not in one
    # the settings as the block has them, its threshold and counters
    assert four["fold_pulses"] == 4
    assert (four["fold_period_s"], four["fold_period_tolerance_s"], four["fold_jitter_s"],
            four["fold_drift_hz"]) == (1.0, 0.002, 0.002, 5.0)
    assert four["fold_threshold_db"] > four["threshold_db"] > 0
    assert four["fold_counts"]["folds"] >= 1 and four["fold_counts"]["fold_pulses"] >= 1
    n = len(true_t)
    # P_d 0.05 alone (ideal): a few at most; folded 0.87: at least half the pulses
    assert one["pulses"] <= n / 3
    assert four["pulses"] >= n / 2 and four["pulses"] >= one["pulses"] + 3
    with open(four["output"]) as f:
        times = [float(row["time_s"]) for row in csv.DictReader(f)]
    assert len(times) == four["pulses"]
    # every pulse is a true one (times within 15 ms: docs/detector.md "Constituents")
    assert all(min(abs(t - u) for u in true_t) < 0.015 for t in times)


def test_fold_options_without_folding_warn(weak, tmp_path):
    rec, _ = weak
    s, err = run_json(["detect", rec, "-o", str(tmp_path), "--json", "--quiet",
                       "--fold-period", "9"])
    assert s["fold_pulses"] == 1
    assert "--fold-period does nothing without --fold-pulses" in err


def test_replay_tracker_admits_the_folds_late_pulses(weak, tmp_path):
    rec, _ = weak
    base = ["replay", rec, "--json", "--quiet", "--no-map", "--particles", "500"]
    s, _ = run_json(base + ["-o", str(tmp_path / "k1")])
    assert s["fold_pulses"] == 1 and s["tracker"]["max_late_s"] == DEFAULT_MAX_LATE_S
    # 4 pulses one gyration (9 s) apart: (K - 1) 9 s is beyond the default gate
    s, out = run_json(base + ["-o", str(tmp_path / "k4"), "--fold-pulses", "4",
                              "--fold-period", "9", "--fold-tolerance", "0.01",
                              "--fold-jitter", "0.005"])
    late = max_late_for_fold_s(4, 9.0, 0.01, 0.005)
    assert late > DEFAULT_MAX_LATE_S
    assert s["tracker"]["max_late_s"] == pytest.approx(late)
    assert (s["fold_pulses"], s["fold_period_s"], s["fold_period_tolerance_s"],
            s["fold_jitter_s"]) == (4, 9.0, 0.01, 0.005)
    assert "fold_threshold_db" in s and "folds" in s["fold_counts"]
    with open(tmp_path / "k4" / "estimates.json") as f:
        assert json.load(f)["summary"]["fold_pulses"] == 4


def test_replay_flowgraph_sets_the_trackers_late_gate(weak):
    from gnuradio.gyrocopter.estimation.tracker import TrackerConfig
    from gnuradio.gyrocopter.recordings.recording import open_recording
    from gnuradio.gyrocopter.replay.flowgraph import ReplayFlowgraph

    rec = open_recording(weak[0])
    fold = {"fold_pulses": 8, "fold_period_s": 2.0}
    fg = ReplayFlowgraph(rec, None, detector=fold, tracker={"n_particles": 100})
    assert fg.tracker.tracker.clock.max_late_s == pytest.approx(max_late_for_fold_s(8, 2.0))
    # a tracker asking for more keeps it
    config = TrackerConfig(n_particles=100, max_late_s=100.0, n_tags=1)
    fg = ReplayFlowgraph(rec, None, detector=fold, tracker=config)
    assert fg.tracker.tracker.clock.max_late_s == 100.0
