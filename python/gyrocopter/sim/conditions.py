"""Survey conditions of the pulse-level simulator beyond the paper's setup (issue 21).

The scenario sections of core/scenario.py "survey conditions" (docs/simulator.md
"Survey conditions") are simulated here, each a small function that
sim/pulse_level.py calls only when its section asks for it (so a scenario
without them simulates exactly as before):

* tag motion (``TagSpec.motion``): stop-and-go bouts and the home-range
  (Ornstein-Uhlenbeck) walk, and a polygon area (tags stay inside it or within
  ``area.tag_margin_m`` of its edge);
* vehicle attitude (``vehicle.attitude``): the airframe leans into its speed
  and tilts the antenna's pattern plane; the gain of a direction is the
  pattern's at its azimuth in that plane plus an elevation term;
* shadowing and fading (``propagation``): a spatially correlated log-normal
  field per tag over the receiver's position, Rician / Rayleigh power per pulse;
* telemetry (``telemetry``, ``estimator.mount_offset_deg``): the pose a pulse is
  stamped with (late, yaw biased and noisy, the mount offset the pipeline
  believes), while the radio sees the truth.

None of this reaches the estimator's model: the tracker keeps its level,
azimuth-only pattern, no shadowing and the pose it is given.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.frames import antenna_attitude, body_axes, body_relative_bearing, wrap_pi
from ..core.polygon import in_polygon_or_margin
from ..core.terrain import Terrain

# grid spacing of a shadowing field: a third of its correlation length, at most 10 m
SHADOW_GRID_MAX_M = 10.0
# the field covers the area and this much around it (the vehicle flies past the edge)
SHADOW_MARGIN_M = 300.0


# --- tag motion -------------------------------------------------------------

class TagRegion:
    """Where a tag may be: the area's bounds grown by tag_margin_m and, for a polygon
    area, inside the polygon or within tag_margin_m of its edge."""

    def __init__(self, area):
        self.bounds = area.tag_bounds()
        self.polygon = None if area.polygon is None else np.asarray(area.polygon, dtype=float)
        self.margin = float(area.tag_margin_m)

    def contains(self, x, y):
        xmin, xmax, ymin, ymax = self.bounds
        ok = (x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)
        if self.polygon is not None:
            ok = ok & in_polygon_or_margin(x, y, self.polygon, self.margin)
        return ok


class MotionState:
    """A tag's motion model (core.scenario.MotionSpec) and its state between blocks."""

    def __init__(self, tag, x0, y0, rng):
        self.spec = tag.motion
        self.sigma = float(tag.sigma_q_m)
        self.rng = rng
        m = self.spec
        self.home = (x0 if m.home_x is None else m.home_x, y0 if m.home_y is None else m.home_y)
        # stop-and-go: the bout the tag is in and the time left in it (s)
        self.moving = bool(rng.random() < m.move_s / (m.move_s + m.stop_s))
        self.left_s = float(rng.exponential(m.move_s if self.moving else m.stop_s))

    def moving_time(self, dt):
        """Seconds of the next ``dt`` spent moving (stop-and-go bouts)."""
        m, moving_s = self.spec, 0.0
        while dt > 0.0:
            step = min(dt, self.left_s)
            if self.moving:
                moving_s += step
            dt -= step
            self.left_s -= step
            if self.left_s <= 0.0:
                self.moving = not self.moving
                self.left_s = float(self.rng.exponential(m.move_s if self.moving else m.stop_s))
        return moving_s

    def step(self, x, y, dt, nx, ny):
        """Position after ``dt`` s from (x, y) given two standard normals."""
        m = self.spec
        if m.model == "home_range":
            a = math.exp(-dt / m.home_tau_s)
            s = self.sigma * math.sqrt(0.5 * m.home_tau_s * (1.0 - a * a))
            return (self.home[0] + (x - self.home[0]) * a + s * nx,
                    self.home[1] + (y - self.home[1]) * a + s * ny)
        if m.model == "stop_and_go":
            s = self.sigma * math.sqrt(self.moving_time(dt))
        else:
            s = self.sigma * math.sqrt(dt)
        return x + s * nx, y + s * ny


def walk_track(state, region, x_last, y_last, dt, nx, ny):
    """Positions at the ends of the steps ``dt`` (arrays) of a tag's motion model; a step
    that would leave the region is not taken (the tag waits at the edge)."""
    xs, ys = np.empty(dt.size), np.empty(dt.size)
    x, y = float(x_last), float(y_last)
    for k in range(dt.size):
        x1, y1 = state.step(x, y, float(dt[k]), float(nx[k]), float(ny[k]))
        if region.contains(np.array(x1), np.array(y1)):
            x, y = x1, y1
        xs[k], ys[k] = x, y
    return xs, ys


# --- vehicle attitude -------------------------------------------------------

def tilt_rad(attitude, cruise_speed_m_s, vx, vy):
    """Airframe tilt (rad) at horizontal velocity (vx, vy): tan(tilt) = tan(tilt at
    cruise) (v / cruise)^2, at most max_tilt_deg (core.scenario.AttitudeSpec)."""
    cruise = attitude.cruise_speed_m_s or cruise_speed_m_s
    ratio = np.hypot(vx, vy) / cruise
    tilt = np.arctan(math.tan(math.radians(attitude.tilt_at_cruise_deg)) * ratio ** 2)
    return np.minimum(tilt, math.radians(attitude.max_tilt_deg))


def lean_attitude(attitude, cruise_speed_m_s, heading, vx, vy):
    """(roll, pitch) rad of the airframe at ``heading`` leaning by the tilt
    (``tilt_rad``) towards its horizontal velocity (vx, vy): its up axis is
    (sin t v_hat, cos t) in ENU, v_hat the velocity's direction, and in Z-Y-X
    Euler angles (core.frames.body_axes) the lean's right part is sin(roll), its
    forward part -sin(pitch) cos(roll) (leaning forward is nose down)."""
    tau = tilt_rad(attitude, cruise_speed_m_s, vx, vy)
    speed = np.hypot(vx, vy)
    # unit velocity direction (east, north); any direction when hovering (tau = 0 there)
    vhx = np.where(speed > 1e-9, vx / np.maximum(speed, 1e-9), 0.0)
    vhy = np.where(speed > 1e-9, vy / np.maximum(speed, 1e-9), 1.0)
    sh, ch = np.sin(heading), np.cos(heading)
    forward = np.sin(tau) * (vhx * sh + vhy * ch)
    right = np.sin(tau) * (vhx * ch - vhy * sh)
    roll = np.arcsin(np.clip(right, -1.0, 1.0))
    pitch = -np.arcsin(np.clip(forward / np.cos(roll), -1.0, 1.0))
    return roll, pitch


def tilted_gain_db(pattern, attitude, cruise_speed_m_s, tx, ty, tz, ux, uy, uz, vehicle_yaw,
                   mount_offset, vx, vy):
    """Antenna gain (dB) towards the tag with the airframe leaning into its velocity.

    The airframe's attitude is ``lean_attitude``'s; the antenna, level in the
    airframe at ``mount_offset`` rad from the nose, turns with it
    (core.frames.antenna_attitude). The gain is the pattern's at the tag's
    azimuth in the tilted plane (core.frames.body_relative_bearing) plus 10
    elevation_exponent log10(cos e) for the tag's elevation e off that plane,
    floored at -elevation_floor_db.
    """
    roll, pitch = lean_attitude(attitude, cruise_speed_m_s, vehicle_yaw, vx, vy)
    heading, a_roll, a_pitch = antenna_attitude(vehicle_yaw, roll, pitch, mount_offset)
    phi = body_relative_bearing(tx, ty, tz, ux, uy, uz, heading, a_roll, a_pitch)
    _, _, (upx, upy, upz) = body_axes(heading, a_roll, a_pitch)
    dx, dy, dz = tx - ux, ty - uy, tz - uz
    norm = np.maximum(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-9)
    sin_e = np.clip((dx * upx + dy * upy + dz * upz) / norm, -1.0, 1.0)
    cos_e = np.sqrt(1.0 - sin_e ** 2)
    elevation = 10.0 * attitude.elevation_exponent * np.log10(np.maximum(cos_e, 1e-12))
    return pattern.gain_db(phi) + np.maximum(elevation, -attitude.elevation_floor_db)


def reported_attitude(attitude, cruise_speed_m_s, antenna_yaw, mount_offset, vx, vy):
    """(yaw, roll, pitch) a pulse is stamped with on a leaning airframe: the antenna
    frame's Euler angles (docs/architecture.md "Attitude") for the airframe at
    heading ``antenna_yaw - mount_offset`` (the reported antenna heading less the
    mount offset the pipeline applies)."""
    vehicle_yaw = antenna_yaw - mount_offset
    roll, pitch = lean_attitude(attitude, cruise_speed_m_s, vehicle_yaw, vx, vy)
    return antenna_attitude(vehicle_yaw, roll, pitch, mount_offset)


# --- shadowing and fading ---------------------------------------------------

def shadowing_fields(propagation, area, n_tags, seed):
    """One unit-variance Gaussian random field per tag over the receiver's position
    (core.terrain.Terrain grids, for their bilinear lookup), correlation
    exp(-r^2 / L^2) with L = shadowing_corr_m; None without shadowing."""
    if propagation.shadowing_sigma_db <= 0.0:
        return None
    from scipy.ndimage import gaussian_filter
    corr = propagation.shadowing_corr_m
    res = min(SHADOW_GRID_MAX_M, corr / 3.0)
    xmin, xmax, ymin, ymax = area
    x0, y0 = xmin - SHADOW_MARGIN_M, ymin - SHADOW_MARGIN_M
    nx = int(math.ceil((xmax - xmin + 2 * SHADOW_MARGIN_M) / res)) + 1
    ny = int(math.ceil((ymax - ymin + 2 * SHADOW_MARGIN_M) / res)) + 1
    rng = np.random.default_rng(seed)
    fields = []
    for _ in range(n_tags):
        # white noise smoothed by a Gaussian of sd L / 2 has correlation exp(-r^2 / L^2)
        f = gaussian_filter(rng.standard_normal((ny, nx)), sigma=0.5 * corr / res, mode="wrap")
        f = (f - f.mean()) / max(f.std(), 1e-12)
        fields.append(Terrain(f, x0, y0, res, name="shadowing"))
    return fields


def shadowing_db(fields, sigma_db, tag, ux, uy):
    """Shadowing (dB) of each pulse: sigma_db times tag's field at the receiver."""
    out = np.zeros(np.shape(tag))
    for i, f in enumerate(fields):
        sel = tag == i
        if np.any(sel):
            out[sel] = sigma_db * f.height(ux[sel], uy[sel])
    return out


def fading_db(rng, n, model, k_db):
    """Per-pulse power (dB) of a unit-mean-power Rician (K = k_db) or Rayleigh channel."""
    if model == "none" or n == 0:
        return np.zeros(n)
    k = 0.0 if model == "rayleigh" else 10.0 ** (k_db / 10.0)
    z = rng.standard_normal((2, n)) * math.sqrt(0.5 / (k + 1.0))
    h_re = math.sqrt(k / (k + 1.0)) + z[0]
    return 10.0 * np.log10(np.maximum(h_re ** 2 + z[1] ** 2, 1e-12))


# --- the pose the estimator sees ---------------------------------------------

def telemetry_active(scenario):
    """True when pulses are stamped with another pose than the truth."""
    tm = scenario.telemetry
    est_offset = scenario.estimator.mount_offset_deg
    return bool(tm.latency_s or tm.yaw_bias_deg or tm.yaw_noise_deg or tm.position_noise_m
                or (est_offset is not None and est_offset != scenario.antenna.mount_offset_deg))


def reported_pose(scenario, pose_fn, t, rng):
    """(x, y, z, antenna heading) each pulse is stamped with: the vehicle pose
    ``latency_s`` before the pulse, position noise, yaw bias and noise, plus the
    mount offset the pipeline believes (estimator.mount_offset_deg, else the true one)."""
    tm = scenario.telemetry
    x, y, z, yaw = (np.asarray(a, dtype=float) * np.ones_like(t)
                    for a in pose_fn(t - tm.latency_s))
    n = t.size
    if tm.position_noise_m:
        x = x + tm.position_noise_m * rng.standard_normal(n)
        y = y + tm.position_noise_m * rng.standard_normal(n)
    yaw = yaw + math.radians(tm.yaw_bias_deg)
    if tm.yaw_noise_deg:
        yaw = yaw + math.radians(tm.yaw_noise_deg) * rng.standard_normal(n)
    return x, y, z, wrap_pi(yaw + math.radians(believed_mount_offset_deg(scenario)))


def believed_mount_offset_deg(scenario):
    """The antenna mount offset the pipeline applies to the pose's yaw (deg):
    estimator.mount_offset_deg when the scenario sets one (a mount-offset error),
    else the true antenna.mount_offset_deg."""
    offset = scenario.estimator.mount_offset_deg
    return scenario.antenna.mount_offset_deg if offset is None else offset


class PoseReporter:
    """The telemetry errors of ``reported_pose`` on a stream of pose messages (the
    IQ-level mission's detector): each pose is answered with the one ``latency_s``
    earlier (held at the first), stamped with the new pose's time, its yaw biased and
    noisy and its position noisy. The mount offset is the detector's own parameter
    (``believed_mount_offset_deg``)."""

    def __init__(self, scenario, seed):
        self.telemetry = scenario.telemetry
        self.rng = np.random.default_rng(seed)
        self._history = []

    def report(self, pose):
        tm = self.telemetry
        self._history.append(dict(pose))
        t_seen = float(pose["time"]) - tm.latency_s
        while len(self._history) > 1 and float(self._history[1]["time"]) <= t_seen + 1e-9:
            self._history.pop(0)
        out = dict(self._history[0], time=pose["time"])
        if tm.position_noise_m:
            out["x"] = float(out["x"] + tm.position_noise_m * self.rng.standard_normal())
            out["y"] = float(out["y"] + tm.position_noise_m * self.rng.standard_normal())
        yaw = float(out["yaw"]) + math.radians(tm.yaw_bias_deg)
        if tm.yaw_noise_deg:
            yaw += math.radians(tm.yaw_noise_deg) * float(self.rng.standard_normal())
        out["yaw"] = float(wrap_pi(yaw))
        return out
