"""Vehicle pose as a function of time, for the simulators.

The simulators need the antenna pose at arbitrary pulse times. Three kinds
of "pose source" are accepted wherever a simulator asks for one (see
``as_pose_function``):

* a ``PoseTrack`` (sampled trajectory, interpolated; heading unwrapped
  first so a spinning vehicle interpolates the right way round);
* a pose dict (docs/architecture.md pose schema), extrapolated to nearby times with its
  optional vx, vy, vz, yaw_rate (what a closed loop stepping at 1 s has);
* any callable ``f(times) -> (x, y, z, yaw)`` of arrays.
"""
from __future__ import annotations

import numpy as np

from ..core.frames import unwrap_heading, wrap_pi


class PoseTrack:
    """A sampled trajectory: arrays of time (s, increasing), x, y, z (ENU m),
    yaw (rad) and optional vx, vy, vz (m/s), yaw_rate (rad/s)."""

    def __init__(self, time, x, y, z, yaw, vx=None, vy=None, vz=None, yaw_rate=None):
        self.time = np.asarray(time, dtype=float)
        if self.time.ndim != 1 or self.time.size < 1:
            raise ValueError("PoseTrack: time must be a non-empty 1-D array")
        if self.time.size > 1 and np.any(np.diff(self.time) <= 0):
            raise ValueError("PoseTrack: time must be strictly increasing")
        self.x = np.asarray(x, dtype=float)
        self.y = np.asarray(y, dtype=float)
        self.z = np.asarray(z, dtype=float)
        self.yaw = wrap_pi(np.asarray(yaw, dtype=float))
        n = self.time.size
        for name in ("x", "y", "z", "yaw"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"PoseTrack: {name} must have the length of time ({n})")
        # unwrapped with the rate as a hint, so turns faster than half a
        # revolution per sample are still followed
        self._yaw_unwrapped = unwrap_heading(self.yaw, self.time, yaw_rate)
        self.vx = None if vx is None else np.asarray(vx, dtype=float)
        self.vy = None if vy is None else np.asarray(vy, dtype=float)
        self.vz = None if vz is None else np.asarray(vz, dtype=float)
        self.yaw_rate = None if yaw_rate is None else np.asarray(yaw_rate, dtype=float)

    def __len__(self):
        return self.time.size

    def __call__(self, t):
        """(x, y, z, yaw) at times t (linear interpolation; held at the ends)."""
        t = np.asarray(t, dtype=float)
        return (np.interp(t, self.time, self.x), np.interp(t, self.time, self.y),
                np.interp(t, self.time, self.z),
                wrap_pi(np.interp(t, self.time, self._yaw_unwrapped)))

    def poses(self):
        """Iterate pose dicts (docs/architecture.md pose schema)."""
        for k in range(len(self)):
            p = {"time": float(self.time[k]), "x": float(self.x[k]), "y": float(self.y[k]),
                 "z": float(self.z[k]), "yaw": float(self.yaw[k])}
            for name in ("vx", "vy", "vz", "yaw_rate"):
                arr = getattr(self, name)
                if arr is not None:
                    p[name] = float(arr[k])
            yield p

    def velocity(self, t):
        """(vx, vy, vz, yaw_rate) at t: the stored ones interpolated, else finite differences."""
        t = np.asarray(t, dtype=float)
        if self.vx is not None and self.yaw_rate is not None:
            return (np.interp(t, self.time, self.vx), np.interp(t, self.time, self.vy),
                    np.interp(t, self.time, self.vz), np.interp(t, self.time, self.yaw_rate))
        if len(self) < 2:
            z = np.zeros_like(t)
            return z, z, z, z
        grads = [np.gradient(a, self.time) for a in (self.x, self.y, self.z, self._yaw_unwrapped)]
        return tuple(np.interp(t, self.time, g) for g in grads)


def pose_extrapolator(pose):
    """A pose function that extrapolates a pose dict with its velocities and yaw rate."""
    t0 = float(pose["time"])
    x0, y0, z0, yaw0 = (float(pose[k]) for k in ("x", "y", "z", "yaw"))
    vx, vy, vz, wz = (float(pose.get(k, 0.0)) for k in ("vx", "vy", "vz", "yaw_rate"))

    def at(t):
        dt = np.asarray(t, dtype=float) - t0
        return x0 + vx * dt, y0 + vy * dt, z0 + vz * dt, wrap_pi(yaw0 + wz * dt)
    return at


def as_pose_function(source):
    """Normalise a pose source (PoseTrack, pose dict, callable) to f(times) -> (x, y, z, yaw)."""
    if isinstance(source, dict):
        return pose_extrapolator(source)
    if callable(source):
        return source
    raise TypeError("pose source must be a PoseTrack, a pose dict or a callable f(t) -> (x, y, z, yaw)")


def pose_velocity(source, t, h=0.05):
    """Horizontal velocity (vx, vy) of a pose source at times t (m/s): a pose dict's
    vx, vy; a PoseTrack's ``velocity``; else central differences over +-h s (the
    vehicle attitude of sim/pulse_level.py needs it)."""
    t = np.asarray(t, dtype=float)
    if isinstance(source, dict):
        return (np.full(t.shape, float(source.get("vx", 0.0))),
                np.full(t.shape, float(source.get("vy", 0.0))))
    if isinstance(source, PoseTrack):
        vx, vy, _, _ = source.velocity(t)
        return vx, vy
    f = as_pose_function(source)
    x1, y1, _, _ = f(t + h)
    x0, y0, _, _ = f(t - h)
    return (np.asarray(x1) - np.asarray(x0)) / (2 * h), (np.asarray(y1) - np.asarray(y0)) / (2 * h)
