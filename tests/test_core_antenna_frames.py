"""core.antenna and core.frames: the conventions every component relies on."""
import csv
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.core import frames
from gnuradio.gyrocopter.core.antenna import AntennaPattern
from gnuradio.gyrocopter.core.paths import DEFAULT_PATTERN


def test_pattern_matches_its_table_and_is_periodic():
    p = AntennaPattern.load()
    with open(DEFAULT_PATTERN) as f:
        rows = [(float(r["angle_deg"]), float(r["azimuth_gain_db"])) for r in csv.DictReader(f)]
    for ang, gain in rows[::250]:
        assert p.gain_db(math.radians(ang)) == pytest.approx(gain, abs=0.05)
    phi = np.linspace(-10, 10, 101)
    np.testing.assert_allclose(p.gain_db(phi), p.gain_db(phi + 2 * np.pi), atol=1e-9)
    assert isinstance(float(p.gain_db(0.0)), float)  # scalars work too


def test_h_antenna_front_to_back_and_nulls():
    p = AntennaPattern.load()
    assert p.gain_db(0.0) == pytest.approx(6.15, abs=0.01)
    assert p.front_to_back_db() == pytest.approx(10.0, abs=0.2)
    assert p.gain_db(math.pi / 2) < -15.0 and p.gain_db(-math.pi / 2) < -15.0


def test_derivative_matches_finite_differences():
    p = AntennaPattern.load()
    phi = np.linspace(0.1, 6.0, 40)
    phi = phi[p.gain_db(phi) > -12.0]  # away from the deep nulls, where dG/dPhi curves fast
    h = 2 * np.pi / p.n
    numeric = (p.gain_db(phi + h) - p.gain_db(phi - h)) / (2 * h)
    np.testing.assert_allclose(p.dgain_db(phi), numeric, atol=0.02 * np.abs(numeric).max())


def test_bad_pattern_files_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        AntennaPattern.load(str(tmp_path / "nope.csv"))
    bad = tmp_path / "bad.csv"
    bad.write_text("deg,gain\n0,1\n")
    with pytest.raises(ValueError, match="angle_deg"):
        AntennaPattern.from_csv(str(bad))


def test_relative_bearing_convention():
    # source due east of a vehicle heading north: Phi = +90 deg (clockwise)
    assert frames.relative_bearing(10.0, 0.0, 0.0, 0.0, 0.0) == pytest.approx(math.pi / 2)
    # vehicle heading east: the same source is on the boresight
    assert frames.relative_bearing(10.0, 0.0, 0.0, 0.0, math.pi / 2) == pytest.approx(0.0)
    # source due south, heading north: behind (wrapped to [-pi, pi))
    assert abs(frames.relative_bearing(0.0, -5.0, 0.0, 0.0, 0.0)) == pytest.approx(math.pi)


def test_ned_enu_and_geodetic_round_trips():
    x, y, z = frames.ned_to_enu(*frames.enu_to_ned(3.0, 4.0, 5.0))
    assert (x, y, float(z)) == (3.0, 4.0, 5.0)
    n, e, d = frames.enu_to_ned(3.0, 4.0, 5.0)
    assert (n, e, float(d)) == (4.0, 3.0, -5.0)
    lat0, lon0 = -34.45, 148.72
    lat, lon, alt = frames.enu_to_geodetic(np.array([100.0]), np.array([200.0]), np.array([30.0]), lat0, lon0, 500.0)
    e, n, u = frames.geodetic_to_enu(lat, lon, alt, lat0, lon0, 500.0)
    np.testing.assert_allclose([e[0], n[0], u[0]], [100.0, 200.0, 30.0], atol=1e-3)
    assert lat[0] > lat0 and lon[0] > lon0  # north and east


def test_heading_interpolation_takes_the_short_arc_or_the_rate_hint():
    assert frames.interpolate_heading(3.0, -3.0, 0.5) == pytest.approx(-math.pi, abs=1e-9) or \
        frames.interpolate_heading(3.0, -3.0, 0.5) == pytest.approx(math.pi, abs=1e-9)
    # 0 -> 4 rad in 0.5 s at +8 rad/s: halfway is 2 rad, not the short way
    assert frames.interpolate_heading(0.0, 4.0 - 2 * math.pi, 0.5, yaw_rate_hint=8.0, dt=0.5) == pytest.approx(2.0)


def test_heading_step_and_unwrap_follow_the_rate_hint():
    # 170 deg -> -170 deg: the short way is +20 deg; at -700 deg/s over 0.5 s it is -340 deg
    a, b = math.radians(170.0), math.radians(-170.0)
    assert frames.heading_step(a, b) == pytest.approx(math.radians(20.0))
    assert frames.heading_step(a, b, yaw_rate_hint=math.radians(-700.0), dt=0.5) == \
        pytest.approx(math.radians(-340.0))
    # a vehicle spinning at 8 rad/s sampled every 0.5 s (4 rad per sample, more than pi)
    t = np.arange(6) * 0.5
    true = 1.0 + 8.0 * t
    yaw = frames.wrap_pi(true)
    np.testing.assert_allclose(frames.unwrap_heading(yaw, t, np.full(t.size, 8.0)), true, atol=1e-12)
    # without the rate, the shortest arc: the spin appears backwards (4 - 2 pi per sample)
    np.testing.assert_allclose(np.diff(frames.unwrap_heading(yaw)), 4.0 - 2 * math.pi, atol=1e-12)


def test_heading_unit_vector_and_centidegrees():
    # north, east, south, west in ENU (east, north)
    np.testing.assert_allclose(frames.heading_to_unit([0.0, math.pi / 2, -math.pi, -math.pi / 2]),
                               [[0, 1], [1, 0], [0, -1], [-1, 0]], atol=1e-12)
    # bearing_to inverts it
    assert frames.bearing_to(*frames.heading_to_unit(2.5), 0.0, 0.0) == pytest.approx(2.5)
    assert frames.heading_to_centidegrees(0.0) == 0
    assert frames.heading_to_centidegrees(-math.pi / 2) == 27000
    assert frames.heading_to_centidegrees(math.radians(359.996)) == 0   # rounds into [0, 36000)
    assert isinstance(frames.heading_to_centidegrees(1.0), int)
    np.testing.assert_array_equal(frames.heading_to_centidegrees(np.radians([90.0, 180.0, -0.01])),
                                  [9000, 18000, 35999])
