"""Frames, headings and angles: the project's conventions in one place.

Conventions (docs/architecture.md):

* Local frame ENU in metres: x east, y north, z up.
* Heading ``theta`` in radians, clockwise from north (as MAVLink yaw).
* Relative bearing of a source at ``p`` seen from a vehicle at ``u`` with
  heading ``theta``: ``Phi = atan2(p_x - u_x, p_y - u_y) - theta`` (paper,
  after eq. 1). ``Phi = 0`` is the antenna boresight when the mounting offset
  is zero; ``Phi`` grows clockwise.
* Attitude ``roll``, ``pitch`` in radians as MAVLink ATTITUDE reports them
  (Z-Y-X Euler angles after the heading: roll positive right side down, pitch
  positive nose up). With them, the relative bearing is the source's azimuth
  in the airframe's own level plane, clockwise from the nose
  (``body_relative_bearing``); level flight gives the paper's Phi.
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


def bearing_to(px, py, ux, uy):
    """Compass bearing (rad, clockwise from north) from (ux, uy) to (px, py)."""
    return np.arctan2(np.asarray(px) - ux, np.asarray(py) - uy)


def relative_bearing(px, py, ux, uy, heading):
    """Paper's Phi(x, u) = atan2(p_x - u_x, p_y - u_y) - theta, wrapped to [-pi, pi)."""
    return wrap_pi(bearing_to(px, py, ux, uy) - heading)


def body_axes(heading, roll, pitch):
    """The airframe's nose, right-wing and up unit vectors in ENU, each (east, north,
    up), for Z-Y-X Euler angles (heading clockwise from north, roll, pitch; MAVLink
    ATTITUDE's convention): the columns of R = Rz(heading) Ry(pitch) Rx(roll) in
    north-east-down, rewritten in ENU (up = right x nose)."""
    sh, ch = np.sin(heading), np.cos(heading)
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    nx, ny, nz = sh * cp, ch * cp, sp
    rx, ry, rz = sh * sp * sr + ch * cr, ch * sp * sr - sh * cr, -cp * sr
    up = (ry * nz - rz * ny, rz * nx - rx * nz, rx * ny - ry * nx)
    return (nx, ny, nz), (rx, ry, rz), up


def body_relative_bearing(px, py, pz, ux, uy, uz, heading, roll, pitch):
    """Azimuth (rad, clockwise from the nose, in [-pi, pi]) of a source at (px, py, pz)
    in the level plane of an airframe at (ux, uy, uz) with the given attitude: the
    angle its antenna, level in the airframe, sees the source at. Roll = pitch = 0
    gives ``relative_bearing`` (the source's height then does not matter)."""
    (nx, ny, nz), (rx, ry, rz), _ = body_axes(heading, roll, pitch)
    dx, dy, dz = np.asarray(px) - ux, np.asarray(py) - uy, np.asarray(pz) - uz
    return np.arctan2(dx * rx + dy * ry + dz * rz, dx * nx + dy * ny + dz * nz)


def attitude_from_axes(nose, up):
    """(heading, roll, pitch) of an airframe whose nose and up axes are the given
    ENU unit vectors (each (east, north, up)): the inverse of ``body_axes``."""
    nx, ny, nz = nose
    ux, uy, uz = up
    pitch = np.arcsin(np.clip(nz, -1.0, 1.0))
    heading = np.arctan2(nx, ny)
    # right = nose x up; roll from its vertical part against the up axis's
    rz = nx * uy - ny * ux
    roll = np.arctan2(-rz, uz)
    return heading, roll, pitch


def antenna_attitude(heading, roll, pitch, mount_offset):
    """(heading, roll, pitch) of the antenna's frame (x along its boresight, level in
    the airframe at ``mount_offset`` rad clockwise from the nose) for the
    airframe's Euler angles: the airframe's axes turned by the offset about its
    own vertical. Level flight gives (heading + mount_offset, 0, 0); tilted, the
    offset mixes roll and pitch (at 90 deg the airframe's roll is the antenna's
    pitch)."""
    (nx, ny, nz), (rx, ry, rz), up = body_axes(heading, roll, pitch)
    c, s = np.cos(mount_offset), np.sin(mount_offset)
    nose = (c * nx + s * rx, c * ny + s * ry, c * nz + s * rz)
    # the airframe's up axis is unchanged by a turn about it
    a_heading, a_roll, a_pitch = attitude_from_axes(nose, up)
    return wrap_pi(a_heading), a_roll, a_pitch


def heading_to_unit(heading):
    """Unit vector (east, north) of a heading: (sin theta, cos theta), shape (..., 2)."""
    h = np.asarray(heading, dtype=float)
    return np.stack([np.sin(h), np.cos(h)], axis=-1)


def heading_step(yaw0, yaw1, yaw_rate_hint=None, dt=None):
    """Signed change of heading (rad) from ``yaw0`` to ``yaw1``.

    The shortest arc, in [-pi, pi), unless a yaw-rate hint (rad/s) and the
    time between the samples are given: then the 2*pi branch closest to
    ``yaw_rate_hint * dt``, so a vehicle spinning faster than half a turn
    per sample interval is still followed the right way round.
    """
    delta = wrap_pi(np.asarray(yaw1) - yaw0)
    if yaw_rate_hint is not None and dt is not None:
        expected = yaw_rate_hint * dt
        delta = delta + 2.0 * np.pi * np.round((expected - delta) / (2.0 * np.pi))
    return delta


def interpolate_heading(yaw0, yaw1, frac, yaw_rate_hint=None, dt=None):
    """Heading a fraction ``frac`` of the way from ``yaw0`` to ``yaw1``, on the
    circle (the step as ``heading_step`` chooses it), wrapped to [-pi, pi)."""
    return wrap_pi(yaw0 + frac * heading_step(yaw0, yaw1, yaw_rate_hint, dt))


def unwrap_heading(yaw, time=None, yaw_rate=None):
    """A heading sequence made continuous (no 2*pi jumps), for interpolation.

    Without rates, each step is the shortest arc (``numpy.unwrap``). With the
    sample times and the yaw rate (rad/s) at each sample, each step is the
    ``heading_step`` closest to the mean of the two rates times the interval.
    """
    yaw = np.asarray(yaw, dtype=float)
    if yaw_rate is None or time is None or yaw.size < 2:
        return np.unwrap(yaw)
    rate = np.asarray(yaw_rate, dtype=float)
    delta = heading_step(yaw[:-1], yaw[1:], 0.5 * (rate[1:] + rate[:-1]), np.diff(time))
    return np.concatenate([[yaw[0]], yaw[0] + np.cumsum(delta)])


def heading_to_centidegrees(heading):
    """Heading (rad) -> MAVLink centidegrees, integers in [0, 36000) (e.g.
    GLOBAL_POSITION_INT ``hdg``); an int for a scalar, an int64 array otherwise."""
    cdeg = np.round(np.degrees(np.mod(heading, 2.0 * np.pi)) * 100.0).astype(np.int64) % 36000
    return int(cdeg) if cdeg.ndim == 0 else cdeg


# --- ENU <-> NED (MAVLink boundary) -------------------------------------

def ned_to_enu(n, e, d):
    """LOCAL_NED (north, east, down) -> ENU (east, north, up)."""
    return e, n, -np.asarray(d)


def enu_to_ned(x, y, z):
    """ENU (east, north, up) -> LOCAL_NED (north, east, down)."""
    return y, x, -np.asarray(z)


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
