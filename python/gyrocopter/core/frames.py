"""Frames, headings and angles: the project's conventions in one place.

Conventions (docs/architecture.md):

* Local frame ENU in metres: x east, y north, z up.
* Heading ``theta`` in radians, clockwise from north (as MAVLink yaw).
* Relative bearing of a source at ``p`` seen from a vehicle at ``u`` with
  heading ``theta``: ``Phi = atan2(p_x - u_x, p_y - u_y) - theta`` (paper,
  after eq. 1). ``Phi = 0`` is the antenna boresight when the mounting offset
  is zero; ``Phi`` grows clockwise.
* MAVLink LOCAL_NED (x north, y east, z down) and geodetic coordinates are
  converted here, and used only at the boundaries (MAVLink, files).
"""
from __future__ import annotations

import numpy as np

# WGS-84
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def wrap_pi(angle):
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def wrap_2pi(angle):
    """Wrap angles (rad) to [0, 2 pi)."""
    return np.asarray(angle) % (2.0 * np.pi)


def bearing_to(px, py, ux, uy):
    """Compass bearing (rad, clockwise from north) from (ux, uy) to (px, py)."""
    return np.arctan2(np.asarray(px) - ux, np.asarray(py) - uy)


def relative_bearing(px, py, ux, uy, heading):
    """Paper's Phi(x, u) = atan2(p_x - u_x, p_y - u_y) - theta, wrapped to [-pi, pi)."""
    return wrap_pi(bearing_to(px, py, ux, uy) - heading)


def interpolate_heading(yaw0, yaw1, frac, yaw_rate_hint=None, dt=None):
    """Heading between two samples, interpolated on the circle.

    The shortest arc is used unless a yaw-rate hint (rad/s) and the time
    between the samples are given: then the 2*pi branch closest to
    ``yaw_rate_hint * dt`` is taken, so a vehicle spinning faster than half a
    turn per pose interval is still interpolated the right way round.
    """
    delta = wrap_pi(yaw1 - yaw0)
    if yaw_rate_hint is not None and dt is not None:
        expected = yaw_rate_hint * dt
        delta = delta + 2.0 * np.pi * np.round((expected - delta) / (2.0 * np.pi))
    return wrap_pi(yaw0 + frac * delta)


# --- ENU <-> NED (MAVLink boundary) -------------------------------------

def ned_to_enu(n, e, d):
    """LOCAL_NED (north, east, down) -> ENU (east, north, up)."""
    return e, n, -np.asarray(d)


def enu_to_ned(x, y, z):
    """ENU (east, north, up) -> LOCAL_NED (north, east, down)."""
    return y, x, -np.asarray(z)


def mavlink_yaw_to_heading(yaw):
    """MAVLink yaw (rad, clockwise from north, any range) -> heading in [-pi, pi).

    MAVLink's yaw already follows the project's heading convention; only the
    range is normalised.
    """
    return wrap_pi(yaw)


def heading_to_centidegrees(heading):
    """Heading (rad, clockwise from north) -> integer centidegrees in [0, 36000)
    (GLOBAL_POSITION_INT ``hdg``)."""
    return np.round(np.degrees(wrap_2pi(heading)) * 100.0).astype(np.int64) % 36000


# --- geodetic <-> local ENU about an origin --------------------------------

def geodetic_to_ecef(lat_deg, lon_deg, alt_m):
    lat = np.radians(lat_deg)
    lon = np.radians(lon_deg)
    sl, cl = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    x = (n + alt_m) * cl * np.cos(lon)
    y = (n + alt_m) * cl * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + alt_m) * sl
    return x, y, z


def ecef_to_geodetic(x, y, z):
    """ECEF -> (lat_deg, lon_deg, alt_m), Bowring's iteration (mm accuracy)."""
    x, y, z = (np.asarray(v, dtype=float) for v in (x, y, z))
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(5):
        sl = np.sin(lat)
        n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)
        alt = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + alt)))
    sl = np.sin(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    alt = p / np.cos(lat) - n
    return np.degrees(lat), np.degrees(lon), alt


def _enu_rotation(lat0_deg, lon0_deg):
    lat, lon = np.radians(lat0_deg), np.radians(lon0_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-so, co, 0.0],
                     [-sl * co, -sl * so, cl],
                     [cl * co, cl * so, sl]])


def geodetic_to_enu(lat_deg, lon_deg, alt_m, lat0_deg, lon0_deg, alt0_m=0.0):
    """Geodetic -> local ENU (m) about the origin (lat0, lon0, alt0)."""
    x, y, z = geodetic_to_ecef(lat_deg, lon_deg, alt_m)
    x0, y0, z0 = geodetic_to_ecef(lat0_deg, lon0_deg, alt0_m)
    d = np.stack([np.asarray(x) - x0, np.asarray(y) - y0, np.asarray(z) - z0])
    enu = _enu_rotation(lat0_deg, lon0_deg) @ d.reshape(3, -1)
    e, n, u = (enu[i].reshape(np.shape(x)) for i in range(3))
    return e, n, u


def enu_to_geodetic(e, n, u, lat0_deg, lon0_deg, alt0_m=0.0):
    """Local ENU (m) about the origin -> geodetic (lat_deg, lon_deg, alt_m)."""
    r = _enu_rotation(lat0_deg, lon0_deg).T
    d = r @ np.stack([np.asarray(e, float), np.asarray(n, float),
                      np.asarray(u, float)]).reshape(3, -1)
    x0, y0, z0 = geodetic_to_ecef(lat0_deg, lon0_deg, alt0_m)
    shape = np.shape(e)
    lat, lon, alt = ecef_to_geodetic(d[0] + x0, d[1] + y0, d[2] + z0)
    return lat.reshape(shape), lon.reshape(shape), alt.reshape(shape)
