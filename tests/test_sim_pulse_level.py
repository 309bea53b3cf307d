"""Pulse-level simulator: the measurement model, noise, tracks, losses, calibration."""
import math

import numpy as np
import pytest
import yaml

from gnuradio.gyrocopter.core.antenna import AntennaPattern
from gnuradio.gyrocopter.core.messages import validate_pulse
from gnuradio.gyrocopter.core.paths import DEFAULT_SCENARIO
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim import PulseLevelSimulator, mission_detection_rate, scripted_track
from gnuradio.gyrocopter.core.scenario import scenario_from_dict


def _scenario(**changes):
    with open(DEFAULT_SCENARIO) as f:
        data = yaml.safe_load(f)
    data["terrain"] = {"type": "flat"}
    data["rssi_noise_db"] = 0.0
    data["tag_defaults"]["sigma_q_m"] = 0.0
    data["tag_defaults"]["period_jitter_s"] = 0.0
    for key, value in changes.items():
        data[key] = value
    return scenario_from_dict(data, "test")


def test_noise_free_rssi_is_the_measurement_model():
    # flat terrain, no noise, static tags high enough (30 m) that the ground
    # stays out of the first Fresnel zone: z = P - 10 n log10(d/d0) + G(Phi)
    sc = _scenario()
    for t in sc.tags:
        t.height_m = 30.0
    sim = PulseLevelSimulator(sc)
    pose = {"time": 0.0, "x": 400.0, "y": 300.0, "z": 60.0, "yaw": 0.7}
    batch = sim.simulate(0.0, 5.0, pose)
    assert batch["time"].size == 25                       # 5 tags x 5 pulses at 1 Hz
    pattern = AntennaPattern.load("default")
    for i in range(batch["time"].size):
        tag = sc.tags[batch["tag"][i]]
        dx, dy = tag.x - 400.0, tag.y - 300.0
        d = math.sqrt(dx * dx + dy * dy + (tag.height_m - 60.0) ** 2)
        phi = math.atan2(dx, dy) - 0.7
        expected = tag.power_dbm - 10 * tag.pathloss_n * math.log10(d) \
            + float(pattern.gain_db(np.array([phi]))[0])
        assert batch["true_rssi_db"][i] == pytest.approx(expected, abs=1e-6)
        assert batch["rssi_db"][i] == batch["true_rssi_db"][i]
        assert batch["terrain_loss_db"][i] == 0.0
        assert math.cos(batch["true_bearing"][i] - phi) == pytest.approx(1.0)
        # the omni antenna sees the same pulse without the pattern
        assert batch["true_rssi_omni_db"][i] == pytest.approx(expected - batch["gain_db"][i])


def test_ground_near_a_low_tag_is_the_obstruction():
    # a 1 m tag on flat ground: the ground near the tag intrudes into the
    # first Fresnel zone at long range, costing the knife-edge loss of the
    # flat profile (paper eq. terrainloss), and nothing at short range
    from gnuradio.gyrocopter.core.propagation import profile_terrain_loss_db
    sc = _scenario()
    sim = PulseLevelSimulator(sc)
    b = sim.simulate(0.0, 1.0, {"time": 0.0, "x": 0.0, "y": 0.0, "z": 60.0, "yaw": 0.0})
    horizontal = np.hypot(b["true_x"], b["true_y"])
    expected = profile_terrain_loss_db(np.zeros((b["time"].size, sc.terrain.profile_points)),
                                       b["true_z"], 60.0, horizontal,
                                       np.array(sc.tag_freqs)[b["tag"]])
    np.testing.assert_allclose(b["terrain_loss_db"], expected)
    assert b["terrain_loss_db"].max() > 0.0
    near = sim.simulate(0.0, 1.0, {"time": 0.0, "x": sc.tags[2].x, "y": sc.tags[2].y - 50.0,
                                   "z": 60.0, "yaw": 0.0})
    assert near["terrain_loss_db"][near["tag"] == 2][0] == 0.0


def test_mount_offset_turns_the_antenna():
    sc = _scenario(antenna={"pattern": "default", "mount_offset_deg": 90.0, "omni_gain_db": 0.0})
    sim = PulseLevelSimulator(sc)
    b = sim.simulate(0.0, 1.0, {"time": 0.0, "x": 500.0, "y": 500.0, "z": 60.0, "yaw": 0.0})
    # pulse yaw is the antenna heading = vehicle yaw + offset
    np.testing.assert_allclose(b["yaw"], math.pi / 2)
    np.testing.assert_allclose(b["vehicle_yaw"], 0.0)


def test_rssi_noise_statistics_and_independent_omni_noise():
    sc = _scenario(rssi_noise_db=2.0)
    sim = PulseLevelSimulator(sc, rng=11)
    b = sim.simulate(0.0, 2000.0, {"time": 0.0, "x": 500.0, "y": 500.0, "z": 60.0, "yaw": 0.0})
    n = b["time"].size                                   # 10 000 pulses
    w = b["rssi_db"] - b["true_rssi_db"]
    w_omni = b["rssi_omni_db"] - b["true_rssi_omni_db"]
    # sample std of N normals has sd sigma / sqrt(2N) = 0.014 dB: 5 sd margins
    assert np.std(w) == pytest.approx(2.0, abs=5 * 2.0 / math.sqrt(2 * n))
    assert abs(np.mean(w)) < 5 * 2.0 / math.sqrt(n)
    assert abs(np.corrcoef(w, w_omni)[0, 1]) < 5 / math.sqrt(n)


def test_random_walk_step_size():
    sc = _scenario(area={"xmin": -1e6, "xmax": 1e6, "ymin": -1e6, "ymax": 1e6})
    for t in sc.tags:
        t.sigma_q_m = 2.0
    sim = PulseLevelSimulator(sc, track_seed=5)
    sim.tracks.extend_to(4000.0)
    steps = np.concatenate([np.diff(sim.tracks.xs[i]) for i in range(5)]
                           + [np.diff(sim.tracks.ys[i]) for i in range(5)])
    # 1 s between pulses: N(0, 2^2) per axis; std error sigma / sqrt(2N)
    assert np.std(steps) == pytest.approx(2.0, abs=5 * 2.0 / math.sqrt(2 * steps.size))


def test_tags_stay_in_area():
    sc = default_scenario()
    for t in sc.tags:
        t.sigma_q_m = 30.0
    sim = PulseLevelSimulator(sc)
    sim.tracks.extend_to(3000.0)
    for i in range(5):
        assert sim.tracks.xs[i].min() >= 0.0 and sim.tracks.xs[i].max() <= 1000.0
        assert sim.tracks.ys[i].min() >= 0.0 and sim.tracks.ys[i].max() <= 1000.0


def test_seeds_separate_tracks_from_noise_and_slicing_does_not_matter():
    sc = default_scenario()
    track = scripted_track(sc, 30.0)
    a = PulseLevelSimulator(sc, rng=1).simulate(0.0, 30.0, track)
    b = PulseLevelSimulator(sc, rng=2).simulate(0.0, 30.0, track)
    np.testing.assert_array_equal(a["true_x"], b["true_x"])        # same ground truth
    assert not np.allclose(a["rssi_db"], b["rssi_db"])             # different noise
    c = PulseLevelSimulator(sc, rng=1, track_seed=99).simulate(0.0, 30.0, track)
    assert not np.allclose(a["true_x"], c["true_x"])
    sim = PulseLevelSimulator(sc, rng=1)
    parts = [sim.simulate(t0, t0 + 1.0, track) for t0 in range(30)]
    np.testing.assert_allclose(np.concatenate([p["time"] for p in parts]), a["time"])
    np.testing.assert_allclose(np.concatenate([p["true_rssi_db"] for p in parts]),
                               a["true_rssi_db"])


def test_lost_pulses_are_below_sensitivity_and_dicts_follow_schema():
    sc = default_scenario()
    sim = PulseLevelSimulator(sc, rng=3)
    track = scripted_track(sc, 120.0)
    everything = sim.pulses(0.0, 120.0, track, include_lost=True)
    sens = sc.receiver.sensitivity_for(0.018)
    for p in everything:
        validate_pulse(p)
        assert p["detected"] == (p["rssi_db"] >= sens)
    sim2 = PulseLevelSimulator(sc, rng=3)
    detected = sim2.pulses(0.0, 120.0, track)
    assert len(detected) == sum(p["detected"] for p in everything)
    assert all(p["detected"] for p in detected)
    assert sim.pulses(200.0, 200.0, track) == []


def test_missed_pulse_impairment():
    sc = _scenario(impairments={"missed_pulse_prob": 0.25})
    b = PulseLevelSimulator(sc, track_seed=4).simulate(
        0.0, 1000.0, {"time": 0.0, "x": 500.0, "y": 500.0, "z": 60.0, "yaw": 0.0})
    missed = 1.0 - np.mean(b["emitted"])
    n = b["time"].size
    assert missed == pytest.approx(0.25, abs=5 * math.sqrt(0.25 * 0.75 / n))
    assert not np.any(b["detected"] & ~b["emitted"])


def test_default_mission_detection_rate_is_calibrated():
    # docs/simulator.md "Calibration": the scripted 300 s mission detects
    # 92-95% of pulses, as the paper's field trials did. One run has about
    # +-0.7% of noise spread (1500 pulses); three runs average it down.
    sc = default_scenario()
    track = scripted_track(sc)
    rates = [mission_detection_rate(sc, rng=s, track=track) for s in range(3)]
    assert 0.92 <= np.mean(rates) <= 0.95


def test_terrain_shadowing_costs_detections():
    # same mission and noise over flat ground: fewer pulses lost, and the lost
    # ones over hills have (on average) more terrain loss than the detected ones
    sc = default_scenario()
    track = scripted_track(sc)
    hilly = PulseLevelSimulator(sc, rng=0).simulate(0.0, sc.duration_s, track)
    flat_sc = default_scenario()
    flat_sc.terrain.type = "flat"
    flat = PulseLevelSimulator(flat_sc, rng=0).simulate(0.0, flat_sc.duration_s, track)
    assert np.mean(flat["detected"]) > np.mean(hilly["detected"]) + 0.01
    lost = ~hilly["detected"]
    assert hilly["terrain_loss_db"][lost].mean() > hilly["terrain_loss_db"][~lost].mean() + 3.0


def test_random_and_given_start_positions():
    sc = default_scenario()
    for t in sc.tags:
        t.x = t.y = None
    a = PulseLevelSimulator(sc, track_seed=1).tag_positions(0.0)
    b = PulseLevelSimulator(sc, track_seed=1).tag_positions(0.0)
    c = PulseLevelSimulator(sc, track_seed=2).tag_positions(0.0)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[:, :2], c[:, :2])
    assert np.all((a[:, :2] >= 0.0) & (a[:, :2] <= 1000.0))
    given = np.array([[10.0, 20.0], [30.0, 40.0], [50.0, 60.0], [70.0, 80.0], [90.0, 99.0]])
    sim = PulseLevelSimulator(sc, start_positions=given)
    first = [sim.tracks.xs[i][0] for i in range(5)], [sim.tracks.ys[i][0] for i in range(5)]
    np.testing.assert_array_equal(np.column_stack(first), given)


def test_ideal_detector_model_follows_noncoherent_theory():
    # 'ideal': P_d = Q(2 gamma; 2, 2 E/N0) per pulse, amplitude error with the
    # Cramer-Rao sd (10/ln 10)/sqrt(2 E/N0); checked in E/N0 bins with
    # binomial / chi-square margins (5 sd)
    from scipy import stats
    sc = _scenario(rssi_noise_db=3.0)
    sc.receiver.detector_model = "ideal"
    sc.receiver.noise_floor_dbm = -45.0          # weak pulses: E/N0 around the threshold
    for t in sc.tags:
        t.height_m = 30.0
    sim = PulseLevelSimulator(sc, rng=21)
    b = sim.simulate(0.0, 4000.0, {"time": 0.0, "x": 500.0, "y": 500.0, "z": 60.0,
                                   "yaw": 0.0, "yaw_rate": math.radians(40.0)})
    # the E/N0 the detector saw: from the true amplitude incl. w (not the estimate)
    en0_db = b["rssi_db"] - sim.noise_dbm + 10 * math.log10(0.018 * sc.receiver.samp_rate)
    gamma = 10 ** (sc.receiver.detection_snr_db / 10)
    err = b["rssi_db"] - b["true_rssi_db"]
    tested = 0
    for lo in (10.0, 12.0, 14.0, 16.0):
        m = (en0_db >= lo) & (en0_db < lo + 2.0)
        if m.sum() < 200:
            continue
        pd = stats.ncx2.sf(2 * gamma, 2, 2 * 10 ** (en0_db[m] / 10)).mean()
        rate = b["detected"][m].mean()
        assert abs(rate - pd) < 5 * math.sqrt(pd * (1 - pd) / m.sum()) + 0.01
        tested += 1
    assert tested >= 2


def test_ideal_detector_amplitude_error_is_the_cramer_rao_sd():
    # without RSSI noise w the measured minus true RSSI is only the estimate
    # error: normalised by (10/ln 10)/sqrt(2 E/N0) it is N(0, 1)
    sc = _scenario(rssi_noise_db=0.0)
    sc.receiver.detector_model = "ideal"
    sc.receiver.noise_floor_dbm = -45.0
    for t in sc.tags:
        t.height_m = 30.0
    sim = PulseLevelSimulator(sc, rng=22)
    b = sim.simulate(0.0, 2000.0, {"time": 0.0, "x": 500.0, "y": 500.0, "z": 60.0,
                                   "yaw": 0.0, "yaw_rate": math.radians(40.0)})
    en0 = 10 ** ((b["true_rssi_db"] - sim.noise_dbm
                  + 10 * math.log10(0.018 * sc.receiver.samp_rate)) / 10)
    z = (b["rssi_db"] - b["true_rssi_db"]) / ((10 / math.log(10)) / np.sqrt(2 * en0))
    n = z.size
    assert np.var(z) == pytest.approx(1.0, abs=5 * math.sqrt(2 / n))
    assert abs(np.mean(z)) < 5 / math.sqrt(n)
