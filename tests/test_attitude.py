"""The airframe's attitude in the bearing (docs/tracker.md "Attitude").

A multirotor leans 10-20 deg into its cruise, and the antenna, level in the
airframe, leans with it: the tag's azimuth in the antenna's plane is not its
level bearing. These tests check the geometry (core.frames), that the simulator
stamps the attitude its radio used, that the message gates check it, and that
the tracker reading it stays honest where the level model is confidently wrong.
"""
import dataclasses
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.core import frames
from gnuradio.gyrocopter.core.messages import MessageError, validate_pose, validate_pulse
from gnuradio.gyrocopter.core.scenario import load_scenario
from gnuradio.gyrocopter.estimation import MultiTagTracker, TrackerConfig, nees
from gnuradio.gyrocopter.estimation.gates import ImplausibleMessage
from gnuradio.gyrocopter.recordings import checkpoint as ckpt
from gnuradio.gyrocopter.sim import conditions
from gnuradio.gyrocopter.sim.pulse_level import PulseLevelSimulator
from gnuradio.gyrocopter.sim.vehicle import ScriptedPath, fly, vehicle_from_scenario

AREA = (0.0, 1000.0, 0.0, 1000.0)


def random_attitudes(n, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-math.pi, math.pi, n), rng.uniform(-0.5, 0.5, n),
            rng.uniform(-0.5, 0.5, n), rng.uniform(-math.pi, math.pi, n))


def test_level_flight_gives_the_paper_bearing_whatever_the_height():
    heading, _, _, _ = random_attitudes(200)
    px, py = np.linspace(-300, 300, 200), np.linspace(400, -100, 200)
    level = frames.relative_bearing(px, py, 10.0, 20.0, heading)
    for pz in (-100.0, 0.0, 60.0):
        tilted = frames.body_relative_bearing(px, py, pz, 10.0, 20.0, 80.0, heading, 0.0, 0.0)
        np.testing.assert_allclose(frames.wrap_pi(tilted - level), 0.0, atol=1e-12)


def test_attitude_from_axes_inverts_body_axes():
    heading, roll, pitch, _ = random_attitudes(300)
    (nx, ny, nz), (rx, ry, rz), up = frames.body_axes(heading, roll, pitch)
    # the up axis is right x nose, a unit vector
    np.testing.assert_allclose(up, (ry * nz - rz * ny, rz * nx - rx * nz, rx * ny - ry * nx),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.stack(up), axis=0), 1.0, atol=1e-12)
    h, r, p = frames.attitude_from_axes((nx, ny, nz), up)
    np.testing.assert_allclose(frames.wrap_pi(h - heading), 0.0, atol=1e-12)
    np.testing.assert_allclose(r, roll, atol=1e-12)
    np.testing.assert_allclose(p, pitch, atol=1e-12)


def test_the_antenna_frame_sees_the_airframe_azimuth_less_the_mount_offset():
    heading, roll, pitch, offset = random_attitudes(300, seed=1)
    rng = np.random.default_rng(2)
    px, py, pz = rng.uniform(-500, 500, (3, 300))
    body = frames.body_relative_bearing(px, py, pz, 0.0, 0.0, 80.0, heading, roll, pitch)
    antenna = frames.body_relative_bearing(px, py, pz, 0.0, 0.0, 80.0,
                                           *frames.antenna_attitude(heading, roll, pitch, offset))
    np.testing.assert_allclose(frames.wrap_pi(antenna - (body - offset)), 0.0, atol=1e-9)
    # a quarter-turn mount: the airframe's roll (right side down) is the antenna's pitch
    h, r, p = frames.antenna_attitude(0.0, 0.2, 0.0, math.pi / 2)
    assert (float(h), float(r), float(p)) == pytest.approx((math.pi / 2, 0.0, -0.2), abs=1e-12)


def test_the_airframe_leans_into_its_speed():
    sc = load_scenario("suite/attitude")
    att, cruise = sc.vehicle.attitude, sc.vehicle.speed_m_s
    tilt = math.radians(att.tilt_at_cruise_deg)
    # facing north at cruise: flying north is nose down, flying east is right side down
    roll, pitch = conditions.lean_attitude(att, cruise, 0.0, 0.0, cruise)
    assert (float(roll), float(pitch)) == pytest.approx((0.0, -tilt), abs=1e-12)
    roll, pitch = conditions.lean_attitude(att, cruise, 0.0, cruise, 0.0)
    assert (float(roll), float(pitch)) == pytest.approx((tilt, 0.0), abs=1e-12)
    roll, pitch = conditions.lean_attitude(att, cruise, 0.0, 0.0, 0.0)     # hovering: level
    assert (float(roll), float(pitch)) == (0.0, 0.0)


def test_the_stamped_attitude_is_the_one_the_radio_used():
    # without the elevation term the simulated gain is the pattern at the bearing of
    # the stamped antenna attitude, for a mount offset too
    sc = load_scenario("suite/attitude")
    att = dataclasses.replace(sc.vehicle.attitude, elevation_exponent=0.0)
    sim = PulseLevelSimulator(sc, rng=np.random.default_rng(0))
    rng = np.random.default_rng(3)
    n = 400
    tx, ty, ux, uy = rng.uniform(0, 1000, (4, n))
    tz, uz = rng.uniform(-60, 0, n), np.full(n, 80.0)
    yaw, vx, vy = rng.uniform(-math.pi, math.pi, n), rng.normal(0, 8, n), rng.normal(0, 8, n)
    offset = math.radians(35.0)
    gain = conditions.tilted_gain_db(sim.pattern, att, sc.vehicle.speed_m_s, tx, ty, tz, ux, uy,
                                     uz, yaw, offset, vx, vy)
    stamp = conditions.reported_attitude(att, sc.vehicle.speed_m_s, yaw + offset, offset, vx, vy)
    phi = frames.body_relative_bearing(tx, ty, tz, ux, uy, uz, *stamp)
    np.testing.assert_allclose(gain, sim.pattern.gain_db(phi), atol=1e-9)


def test_roll_and_pitch_come_together_and_within_sixty_degrees():
    pulse = dict(tag=0, freq_hz=150e6, time=1.0, rssi_db=-60.0, snr_db=20.0, noise_db=-80.0,
                 width_s=0.018, pose_valid=True, x=10.0, y=10.0, z=60.0, yaw=0.1)
    with pytest.raises(MessageError, match="'roll' without 'pitch'"):
        validate_pulse(dict(pulse, roll=0.1))
    with pytest.raises(MessageError, match="'pitch'"):
        validate_pose(dict(time=1.0, x=0.0, y=0.0, z=0.0, yaw=0.0, pitch=0.1))
    tr = MultiTagTracker(TrackerConfig(n_particles=200, area=AREA, seed=0))
    tr.process_pulse(dict(pulse, roll=0.1, pitch=-0.2))
    with pytest.raises(ImplausibleMessage, match="'pitch'"):
        tr.process_pulse(dict(pulse, time=2.0, roll=0.1, pitch=1.2))
    assert tr.rejections["attitude_range"] == 1


def tilted_pass(seed, duration_s=180.0, tag=2):
    """The attitude scenario's tag 2 heard from a gyrating box circuit at cruise (15 deg
    of lean), through the pulse-level simulator: (pulses without truth keys, truth)."""
    sc = load_scenario("suite/attitude")
    sim = PulseLevelSimulator(sc, rng=np.random.default_rng(seed))
    path = ScriptedPath([(250, 330), (800, 330), (800, 640), (250, 640)], speed=10.0,
                        yaw_rate_deg=40.0)
    track = fly(vehicle_from_scenario(sc), path, duration_s, 0.1)
    pulses = [p for p in sim.pulses(0.0, duration_s, track) if p["tag"] == tag]
    assert pulses and all("roll" in p and "pitch" in p for p in pulses)
    truth = (pulses[-1]["true_x"], pulses[-1]["true_y"])
    return [{k: v for k, v in p.items() if not k.startswith("true_")} for p in pulses], truth


def track_tag(pulses, seed, **options):
    tr = MultiTagTracker(TrackerConfig(n_particles=3000, area=AREA, seed=seed, sigma_db=2.0,
                                       **options))
    for p in pulses:
        tr.process_pulse(p)
    return tr


SEEDS = range(3)


# the filter the attitude was measured with: the offset a random walk, no boresight
# state (which, on by default, takes up part of a lean's bias as a heading error:
# docs/tracker.md "Offset trend"), so the comparison is the attitude's alone
RANDOM_WALK_ONLY = {"offset_rate_sd_db_s": 0.0, "boresight_sd_deg": 0.0}


def test_reading_the_attitude_keeps_a_leaning_survey_honest():
    # measured, seeds 0-3: with the attitude 4.9-10.2 m, NEES 0.2-1.1; the level
    # bearing 25.9-28.4 m, NEES 8.7-13.1 (a tight ellipse beside the tag)
    for seed in SEEDS:
        pulses, truth = tilted_pass(seed)
        tilted = track_tag(pulses, seed, **RANDOM_WALK_ONLY).estimate(2)
        level = track_tag(pulses, seed, use_attitude=False, **RANDOM_WALK_ONLY).estimate(2)
        err = math.hypot(tilted["x"] - truth[0], tilted["y"] - truth[1])
        err_level = math.hypot(level["x"] - truth[0], level["y"] - truth[1])
        assert err < 16.0 and nees(tilted, truth) < 9.21, (seed, err)     # chi2(2) 99 %
        assert err_level > 18.0, (seed, err_level)
        assert err_level > 2.0 * err
    # the default filter, with the attitude: as honest on the same passes
    for seed in SEEDS:
        pulses, truth = tilted_pass(seed)
        est = track_tag(pulses, seed).estimate(2)
        assert math.hypot(est["x"] - truth[0], est["y"] - truth[1]) < 16.0
        assert nees(est, truth) < 9.21


def test_a_checkpoint_keeps_each_particle_tag_height(tmp_path):
    pulses, _ = tilted_pass(0, duration_s=60.0)
    tr = track_tag(pulses, 0)
    heights = tr.filter(2).pf.aux["tag_z"]
    assert heights.shape == (3000,) and np.std(heights) > 1.0
    path = str(tmp_path / ckpt.TRACKER_FILE)
    ckpt.write_tracker_checkpoint(path, tr.checkpoint_state(), clock_epoch=1.7e9)
    state, _ = ckpt.read_tracker_checkpoint(path)
    back = MultiTagTracker(TrackerConfig(n_particles=3000, area=AREA, seed=9, sigma_db=2.0))
    back.restore_state(state)
    np.testing.assert_array_equal(back.filter(2).pf.aux["tag_z"], heights)
    # a level flight never draws the height (its bearing does not depend on it)
    level = track_tag([dict(p, roll=0.0, pitch=0.0) for p in pulses], 0)
    assert "tag_z" not in level.filter(2).pf.aux


def test_a_scenario_sets_the_attitude_options_and_bad_ones_name_their_key():
    from gnuradio.gyrocopter.core.scenario import ScenarioError, scenario_from_dict
    from gnuradio.gyrocopter.mission.setup import tracker_config
    d = load_scenario("suite/attitude").to_dict()
    d["estimator"].update(use_attitude=False, tag_height_sd_m=10.0)
    config = tracker_config(scenario_from_dict(d), "pseudo_bearing")
    assert config.use_attitude is False and config.tag_height_sd_m == 10.0
    d["estimator"]["tag_height_sd_m"] = -1.0
    with pytest.raises(ScenarioError, match="estimator.tag_height_sd_m"):
        scenario_from_dict(d)


def test_windows_carry_the_attitude_to_the_tracker():
    # the IQ chain and the flowgraphs feed the tracker windows (rssi_differencer):
    # the attitude must survive the windowing, a level pulse reading as roll = pitch = 0
    from gnuradio.gyrocopter.core.messages import validate_window
    from gnuradio.gyrocopter.estimation.tracker import pulses_of_window
    from gnuradio.gyrocopter.estimation.windows import window_from_pulses
    base = dict(tag=1, rssi_db=-60.0, x=10.0, y=20.0, z=60.0, yaw=0.3)
    pulses = [dict(base, time=1.0, roll=0.1, pitch=-0.2), dict(base, time=2.0)]
    window = validate_window(window_from_pulses(pulses))
    np.testing.assert_array_equal(window["roll"], [0.1, 0.0])
    back = pulses_of_window(window)
    assert [(p["roll"], p["pitch"]) for p in back] == [(0.1, -0.2), (0.0, 0.0)]
    assert "roll" not in window_from_pulses([dict(base, time=1.0), dict(base, time=2.0)])
    with pytest.raises(MessageError, match="'roll'"):
        validate_window(dict(window, roll=np.array([0.1, 0.0, 0.2])))
    with pytest.raises(MessageError, match="'pitch'"):
        validate_window({k: v for k, v in window.items() if k != "pitch"})
