"""Kinematic multirotor: first-order responses, limits, exact stepping, scripted paths."""
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.core.messages import validate_pose
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim import MultirotorModel, ScriptedPath, fly, scripted_track


def test_first_order_velocity_response():
    # 2 m/s step: initial acceleration 2 / 0.6 = 3.3 < 4 m/s^2, so unsaturated:
    # v(tau) = 2 (1 - 1/e), x(tau) = 2 (tau - tau (1 - 1/e))
    v = MultirotorModel(velocity_tau_s=0.6, max_accel=4.0)
    v.command(2.0, 0.0, 0.0, 0.0)
    v.step(0.6)
    assert v.vx == pytest.approx(2.0 * (1 - math.exp(-1)))
    assert v.x == pytest.approx(2.0 * (0.6 - 0.6 * (1 - math.exp(-1))))
    assert v.vy == 0.0 and v.y == 0.0


def test_acceleration_limit():
    # 10 m/s step saturates: a = 4 m/s^2 until |error| = a tau = 2.4 m/s (1.9 s)
    v = MultirotorModel(velocity_tau_s=0.6, max_accel=4.0)
    v.command(0.0, 10.0, 0.0, 0.0)
    v.step(1.0)
    assert v.vy == pytest.approx(4.0)
    assert v.y == pytest.approx(2.0)
    v.step(0.9)
    assert v.vy == pytest.approx(7.6)
    v.step(20.0)
    assert v.vy == pytest.approx(10.0, abs=1e-9)


def test_one_big_step_equals_many_small_ones():
    a, b = MultirotorModel(), MultirotorModel()
    for m in (a, b):
        m.command(8.0, -6.0, 1.0, math.radians(40))
    a.step(3.0)
    for _ in range(300):
        b.step(0.01)
    for key in ("x", "y", "z", "vx", "vy", "vz", "yaw_rate"):
        assert getattr(a, key) == pytest.approx(getattr(b, key), abs=1e-9)
    assert float(np.cos(a.yaw - b.yaw)) == pytest.approx(1.0)


def test_yaw_rate_response_and_heading():
    v = MultirotorModel(yaw_rate_tau_s=0.3)
    rate = math.radians(40.0)
    v.command(0.0, 0.0, 0.0, rate)
    v.step(2.0)
    assert v.yaw_rate == pytest.approx(rate * (1 - math.exp(-2.0 / 0.3)))
    expected = rate * 2.0 - rate * 0.3 * (1 - math.exp(-2.0 / 0.3))
    assert v.yaw == pytest.approx(expected)   # positive rate turns clockwise (heading grows)


def test_setpoint_limits():
    v = MultirotorModel(max_speed=15.0, max_yaw_rate_deg=200.0)
    v.command(30.0, 40.0, 0.0, 100.0)
    vx, vy, vz, wz = v.setpoint
    assert math.hypot(vx, vy) == pytest.approx(15.0)
    assert vy / vx == pytest.approx(40.0 / 30.0)
    assert wz == pytest.approx(math.radians(200.0))


@pytest.mark.parametrize("name", ["max_speed", "max_accel", "velocity_tau_s", "yaw_rate_tau_s",
                                  "max_yaw_rate_deg"])
def test_bad_parameters_name_themselves(name):
    with pytest.raises(ValueError, match=name):
        MultirotorModel(**{name: 0.0})


def test_pose_follows_schema():
    v = MultirotorModel(x=1.0, y=2.0, z=30.0, yaw=4.0)
    p = v.pose()
    validate_pose(p)
    assert -math.pi <= p["yaw"] < math.pi
    assert set(p) == {"time", "x", "y", "z", "yaw", "vx", "vy", "vz", "yaw_rate"}


def test_scripted_path_visits_waypoints_while_gyrating():
    wps = [[200.0, 0.0], [200.0, 200.0], [0.0, 200.0]]
    path = ScriptedPath(wps, speed=10.0, yaw_rate_deg=40.0, loop=False, altitude_m=50.0)
    track = fly(MultirotorModel(x=0.0, y=0.0, z=40.0), path, 90.0, dt=0.1)
    for wx, wy in wps:
        assert np.min(np.hypot(track.x - wx, track.y - wy)) < 5.5
    # stops at the last waypoint, at the commanded altitude, still turning at 40 deg/s
    assert math.hypot(track.x[-1], track.y[-1] - 200.0) < 1.0
    assert track.z[-1] == pytest.approx(50.0, abs=0.1)
    assert track.yaw_rate[-1] == pytest.approx(math.radians(40.0))
    speed = np.hypot(track.vx, track.vy)
    assert speed.max() <= 10.0 + 1e-9


def test_scenario_track_at_telemetry_rate():
    sc = default_scenario()
    track = scripted_track(sc, 20.0)
    assert len(track) == int(20.0 * sc.vehicle.telemetry_rate_hz) + 1
    assert track.x[0] == sc.vehicle.x and track.y[0] == sc.vehicle.y
    # the interpolated heading follows the rotation the right way round
    x, y, z, yaw = track(np.array([10.0, 10.02]))
    assert (yaw[1] - yaw[0]) % (2 * math.pi) == pytest.approx(math.radians(40.0) * 0.02, rel=1e-3)
