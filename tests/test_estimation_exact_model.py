"""The ideal baseline's exact RSSI model: PulseLevelSimulator.mean_rssi_dbm / rssi_mean_function.

"RSSI-only with the exact model" must predict what the simulator draws
before the noise, terrain included: these tests hold the filter's fast,
blocked evaluation to the simulator's received power and to a plain
point-by-point statement of paper eq. (terrainloss), within TOL_DB.
"""
import numpy as np
import pytest

from gnuradio.gyrocopter.core.frames import bearing_to, wrap_pi
from gnuradio.gyrocopter.core.propagation import (TERRAIN_BLOCK_PATHS, fresnel_radius_m,
                                                  knife_edge_loss_db, log_distance_db,
                                                  profile_terrain_loss_db)
from gnuradio.gyrocopter.mission.setup import tracker_config
from gnuradio.gyrocopter.sim.pulse_level import PulseLevelSimulator, batch_to_dicts
from gnuradio.gyrocopter.core.scenario import default_scenario

TOL_DB = 1e-9      # the same model, evaluated in another order: rounding only
POSE = {"time": 0.0, "x": 300.0, "y": 200.0, "z": 80.0, "yaw": 0.2, "vx": 8.0, "vy": 5.0,
        "vz": 0.0, "yaw_rate": 0.7}


@pytest.fixture(scope="module")
def sim():
    return PulseLevelSimulator(default_scenario())


def reference_rssi_dbm(sim, tag, px, py, ux, uy, uz, heading):
    """Paper eqs. (rssi_meas) + (terrainloss) point by point, unblocked: the
    knife-edge loss of every profile point from fresnel_radius_m and
    knife_edge_loss_db, the worst one kept."""
    t = sim.terrain
    tz = t.height(px, py) + sim._height[tag]
    horizontal = np.hypot(ux - px, uy - py)
    k = sim.profile_points
    frac = (np.arange(k) + 1.0) / (k + 1.0)
    ground = t.profile(px, py, ux, uy, k)
    clearance = tz[:, None] + (uz - tz)[:, None] * frac - ground
    d1 = frac * horizontal[:, None]
    f1 = fresnel_radius_m(d1, horizontal[:, None] - d1, sim._freq[tag])
    loss = knife_edge_loss_db(clearance, f1).max(axis=1)
    distance = np.sqrt(horizontal ** 2 + (uz - tz) ** 2)
    gain = sim.pattern.gain_db(wrap_pi(bearing_to(px, py, ux, uy) - heading))
    return log_distance_db(sim._power[tag], sim._n[tag], distance, sim._d0[tag]) - loss + gain


def test_exact_mean_is_the_simulators_noise_free_power(sim):
    """At the true tag position and the pulse's pose, the filter's model gives
    the simulator's true RSSI of every pulse (lost ones too)."""
    pulses = batch_to_dicts(sim.simulate(0.0, 40.0, POSE))
    assert len(pulses) >= 150 and max(p["terrain_loss_db"] for p in pulses) > 5.0
    fn = sim.rssi_mean_function()
    for p in pulses:
        m = fn(np.array([p["true_x"]]), np.array([p["true_y"]]), p)
        assert abs(m[0] - p["true_rssi_db"]) <= TOL_DB


def test_exact_mean_over_particle_clouds_matches_the_full_computation(sim):
    """Clouds of several blocks, some particles beyond the DEM: the blocked
    evaluation = received_power_dbm one path at a time = the point-by-point
    reference, within TOL_DB, including where the terrain costs tens of dB."""
    rng = np.random.default_rng(7)
    n = 3 * TERRAIN_BLOCK_PATHS + 77
    worst, nonzero = 0.0, []
    for trial in range(6):
        tag = trial % sim.n_tags
        ux, uy = rng.uniform(-50.0, 1050.0, 2)
        uz, heading = rng.uniform(60.0, 90.0), rng.uniform(-np.pi, np.pi)
        px = np.concatenate([rng.uniform(-150.0, 1150.0, n // 2), rng.normal(500.0, 60.0, n - n // 2)])
        py = np.concatenate([rng.uniform(-150.0, 1150.0, n // 2), rng.normal(500.0, 60.0, n - n // 2)])
        fast = sim.mean_rssi_dbm(tag, px, py, ux, uy, uz, heading)
        ref = reference_rssi_dbm(sim, tag, px, py, ux, uy, uz, heading)
        worst = max(worst, float(np.max(np.abs(fast - ref))))
        tz = sim.terrain.height(px, py) + sim._height[tag]
        one = [sim.received_power_dbm(tag, px[i], py[i], tz[i], ux, uy, uz, heading)[0]
               for i in range(0, n, 37)]
        np.testing.assert_allclose(fast[::37], one, rtol=0, atol=TOL_DB)
        loss = sim.received_power_dbm(tag, px, py, tz, ux, uy, uz, heading)[2]
        nonzero.append(np.mean(loss > 0.0))
        assert loss.max() > 10.0
    assert worst <= TOL_DB
    assert 0.1 < np.mean(nonzero) < 0.9           # the terrain term is exercised


def test_separable_fresnel_form_matches_the_per_point_formula():
    rng = np.random.default_rng(3)
    ground = rng.uniform(0.0, 20.0, (50, 31)) * rng.uniform(0.0, 2.0, (50, 1))
    tx, rx = rng.uniform(0.0, 40.0, 50), rng.uniform(40.0, 100.0, 50)
    length = rng.uniform(5.0, 1500.0, 50)
    freq = rng.uniform(140e6, 160e6, 50)
    frac = (np.arange(31) + 1.0) / 32.0
    d1 = frac * length[:, None]
    f1 = fresnel_radius_m(d1, length[:, None] - d1, freq[:, None])
    clearance = tx[:, None] + (rx - tx)[:, None] * frac - ground
    expected = knife_edge_loss_db(clearance, f1).max(axis=1)
    np.testing.assert_allclose(profile_terrain_loss_db(ground, tx, rx, length, freq), expected,
                               rtol=0, atol=1e-9)
    assert expected.max() > 20.0 and np.mean(expected == 0.0) > 0.1


def test_tracker_config_gives_the_ideal_baseline_the_exact_model(sim):
    sc = sim.scenario
    ideal = tracker_config(sc, "rssi", simulator=sim)
    pulse = batch_to_dicts(sim.simulate(0.0, 3.0, POSE))[0]
    px, py = np.array([pulse["true_x"]]), np.array([pulse["true_y"]])
    assert abs(ideal.rssi_mean_fn(px, py, pulse)[0] - pulse["true_rssi_db"]) <= TOL_DB
    assert tracker_config(sc, "rssi").rssi_mean_fn is None        # no simulator: no terrain
    wrong = tracker_config(sc, "rssi_wrong_model", simulator=sim)
    assert wrong.rssi_mean_fn is None
    assert (wrong.rssi_power_dbm, wrong.rssi_pathloss_n) == (10.0, 2.0)
