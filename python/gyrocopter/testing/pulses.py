"""Small pulse-level generator from the paper's equations, for the estimation tests and benchmarks.

RSSI of a pulse (paper eq. (full_rssi_meas)):
    z = P - 10 n log10(d / 1 m) + G_r(Phi) + xi + w,   w ~ N(0, sigma^2),
with Phi = atan2(p_x - u_x, p_y - u_y) - yaw (yaw = antenna heading), d the
3-D distance to a tag at ground level, and xi an optional shadowing term
drifting as a first-order Gauss-Markov process and/or a random walk (stand-ins
for terrain). The
full simulator (sim/pulse_level.py, terrain and all) is the scenario
engineer's; this module only exists so that estimation can be tested from
the same equations without it.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.antenna import AntennaPattern
from ..core.frames import relative_bearing, wrap_pi


def make_pulse(tag, time, rssi_db, x, y, z, yaw, **extra):
    """Pulse dict in the docs/architecture.md schema (detector-only keys filled with plausible values)."""
    p = {"tag": int(tag), "freq_hz": 150.0e6, "time": float(time), "rssi_db": float(rssi_db),
         "snr_db": 20.0, "noise_db": -100.0, "width_s": 0.018, "pose_valid": True,
         "x": float(x), "y": float(y), "z": float(z), "yaw": float(yaw)}
    p.update(extra)
    return p


def random_walk(start_xy, n_steps, sigma_q, rng):
    """Tag positions at 1 s steps: x_k = x_{k-1} + N(0, sigma_q^2 I) (paper's transition density)."""
    steps = rng.standard_normal((n_steps, 2)) * sigma_q
    steps[0] = 0.0
    return np.asarray(start_xy, float) + np.cumsum(steps, axis=0)


class PulseSynth:
    """Draw pulse RSSI values for one tag seen from given poses.

    Parameters: pattern (AntennaPattern or spec), power_db (P at 1 m, dB),
    pathloss_n, sigma_db, tag_z (m), shadow_sigma_db and shadow_tau_s
    (Gauss-Markov shadowing; 0 disables it), rng.
    """

    def __init__(self, pattern=None, power_db=20.0, pathloss_n=3.0, sigma_db=2.0, tag_z=0.0,
                 shadow_sigma_db=0.0, shadow_tau_s=30.0, rng=None, omni_gain_db=0.0,
                 shadow_drift_db=0.0):
        self.pattern = AntennaPattern.load(pattern)
        self.power_db = power_db
        self.pathloss_n = pathloss_n
        self.sigma_db = sigma_db
        self.tag_z = tag_z
        self.shadow_sigma_db = shadow_sigma_db
        self.shadow_tau_s = shadow_tau_s
        self.omni_gain_db = omni_gain_db
        self.shadow_drift_db = shadow_drift_db
        self._walk = 0.0
        self.rng = rng if rng is not None else np.random.default_rng()
        self._shadow = 0.0
        self._shadow_time = None

    def mean_rssi(self, tag_xy, pose, with_antenna=True):
        """Noise-free RSSI (dB) of a tag at tag_xy from pose (x, y, z, yaw)."""
        x, y, z, yaw = pose
        d = math.sqrt((tag_xy[0] - x) ** 2 + (tag_xy[1] - y) ** 2 + (z - self.tag_z) ** 2)
        level = self.power_db - 10.0 * self.pathloss_n * math.log10(max(d, 0.1))
        if with_antenna:
            level += self._gain(relative_bearing(tag_xy[0], tag_xy[1], x, y, yaw))
        return level

    def _gain(self, phi):
        # AntennaPattern.gain_db needs an array (a 0-d input fails in np.minimum(out=))
        return float(self.pattern.gain_db(np.array([phi]))[0])

    def shadowing(self, time):
        """Shadowing xi(t): Gauss-Markov (shadow_sigma_db, shadow_tau_s) plus a random walk
        (shadow_drift_db per sqrt(s), the drift model of pseudo_bearing_offset)."""
        if self.shadow_drift_db > 0 and self._shadow_time is not None:
            self._walk += self.rng.normal(0.0, self.shadow_drift_db
                                          * math.sqrt(max(time - self._shadow_time, 0.0)))
        if self.shadow_sigma_db <= 0:
            self._shadow_time = time
            return self._walk
        if self._shadow_time is None:
            self._shadow = self.rng.normal(0.0, self.shadow_sigma_db)
        else:
            # exact discretisation of an Ornstein-Uhlenbeck process with variance sigma^2
            a = math.exp(-max(time - self._shadow_time, 0.0) / self.shadow_tau_s)
            self._shadow = a * self._shadow + math.sqrt(1 - a * a) * self.rng.normal(0.0, self.shadow_sigma_db)
        self._shadow_time = time
        return self._shadow + self._walk

    def pulse(self, tag, time, tag_xy, pose, dual=False):
        """One pulse dict; with dual=True also ``rssi_omni_db`` (same offset, own noise)."""
        common = self.mean_rssi(tag_xy, pose, with_antenna=False) + self.shadowing(time)
        x, y, z, yaw = pose
        phi = relative_bearing(tag_xy[0], tag_xy[1], x, y, yaw)
        rssi = common + self._gain(phi) + self.rng.normal(0.0, self.sigma_db)
        extra = {}
        if dual:
            extra["rssi_omni_db"] = common + self.omni_gain_db + self.rng.normal(0.0, self.sigma_db)
        return make_pulse(tag, time, rssi, x, y, z, yaw, **extra)


def gyrating_line_poses(times, start_xy, velocity_xy, altitude=30.0, yaw0=0.0,
                        yaw_rate=math.radians(40.0)):
    """Poses (x, y, z, yaw) at the given times along a straight line, yawing at a constant rate."""
    t = np.asarray(times, float)
    x = start_xy[0] + velocity_xy[0] * t
    y = start_xy[1] + velocity_xy[1] * t
    yaw = wrap_pi(yaw0 + yaw_rate * t)
    return [(x[k], y[k], altitude, yaw[k]) for k in range(t.size)]


def flyby_pulses(tag_track, poses, times, synth, tag=0, dual=False):
    """Pulse dicts for a tag track (positions at ``times``) seen from ``poses``."""
    return [synth.pulse(tag, times[k], tag_track[k], poses[k], dual=dual) for k in range(len(times))]
