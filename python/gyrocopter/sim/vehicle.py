"""Kinematic multirotor and scripted paths for open-loop runs.

``MultirotorModel`` is what an autopilot in GUIDED/OFFBOARD does with a
velocity + yaw-rate setpoint, to the accuracy that matters to the method:
the velocity follows the setpoint with a first-order lag (time constant
``velocity_tau_s``) whose acceleration is limited to ``max_accel``; the yaw
rate follows its setpoint with a first-order lag (``yaw_rate_tau_s``);
setpoints are clipped to ``max_speed`` (horizontal) and ``max_yaw_rate_deg``.
``step(dt)`` integrates this exactly (piecewise closed form, no sub-steps),
so large steps (1 s, the planner's rate) cost the same as small ones.

Frames as everywhere (core.frames): ENU metres; heading ``yaw`` in rad,
clockwise from north, wrapped to [-pi, pi); yaw_rate > 0 turns clockwise.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.frames import wrap_pi
from ..core.scenario import loop_can_finish


class Battery:
    """A flight battery that drains with flight time, speed and yaw rate.

    Its charge is counted in seconds of hover (``capacity_s`` when full): a
    second of flight at horizontal speed v and yaw rate r costs
    ``1 + speed_coeff (v / ref_speed)^2 + yaw_coeff |r| / ref_yaw_rate``
    hover-seconds (forward flight and the gyration both need more thrust than
    a hover; defaults: +15 % at 10 m/s, +10 % at 40 deg/s). The pack's
    voltage falls linearly from ``full_v`` to ``empty_v`` with the charge and
    its current is ``hover_current_a`` times the drain rate, so the
    autopilot's messages (SYS_STATUS, BATTERY_STATUS) can be filled in.
    """

    def __init__(self, capacity_s=1200.0, speed_coeff=0.15, ref_speed=10.0, yaw_coeff=0.10,
                 ref_yaw_rate_deg=40.0, full_v=16.8, empty_v=13.2, hover_current_a=18.0,
                 remaining_s=None):
        for name, value in (("capacity_s", capacity_s), ("ref_speed", ref_speed),
                            ("ref_yaw_rate_deg", ref_yaw_rate_deg), ("full_v", full_v),
                            ("hover_current_a", hover_current_a)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"Battery: {name} must be a positive number, got {value!r}")
        for name, value in (("speed_coeff", speed_coeff), ("yaw_coeff", yaw_coeff),
                            ("empty_v", empty_v)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"Battery: {name} must be a number >= 0, got {value!r}")
        if not empty_v < full_v:
            raise ValueError(f"Battery: empty_v ({empty_v}) must be below full_v ({full_v})")
        self.capacity_s = float(capacity_s)
        self.speed_coeff, self.ref_speed = float(speed_coeff), float(ref_speed)
        self.yaw_coeff, self.ref_yaw_rate = float(yaw_coeff), math.radians(ref_yaw_rate_deg)
        self.full_v, self.empty_v = float(full_v), float(empty_v)
        self.hover_current_a = float(hover_current_a)
        self.remaining_s = self.capacity_s if remaining_s is None else \
            min(max(float(remaining_s), 0.0), self.capacity_s)
        self.rate = 1.0               # hover-seconds per second, at the last step
        self.consumed_as = 0.0        # charge drawn, ampere-seconds

    def drain_rate(self, speed, yaw_rate):
        """Hover-seconds of charge per second of flight at ``speed`` (m/s), ``yaw_rate`` (rad/s)."""
        return (1.0 + self.speed_coeff * (float(speed) / self.ref_speed) ** 2
                + self.yaw_coeff * abs(float(yaw_rate)) / self.ref_yaw_rate)

    def drain(self, dt, speed, yaw_rate):
        """Fly ``dt`` seconds at ``speed`` and ``yaw_rate``."""
        self.rate = self.drain_rate(speed, yaw_rate)
        used = self.rate * float(dt)
        self.remaining_s = max(0.0, self.remaining_s - used)
        self.consumed_as += self.hover_current_a * used

    @property
    def fraction(self):
        """Charge left, 0 to 1."""
        return self.remaining_s / self.capacity_s

    @property
    def voltage_v(self):
        return self.empty_v + (self.full_v - self.empty_v) * self.fraction

    @property
    def current_a(self):
        return self.hover_current_a * self.rate

    def time_left_s(self, speed=0.0, yaw_rate=0.0):
        """Seconds of flight left at ``speed`` and ``yaw_rate``."""
        return self.remaining_s / self.drain_rate(speed, yaw_rate)

    def swap(self):
        """A full pack (a battery swap on the ground)."""
        self.remaining_s = self.capacity_s
        self.consumed_as = 0.0


class MultirotorModel:
    """Kinematic multirotor (ENU, heading clockwise from north).

    ``battery``: a ``Battery`` drained by ``step`` with the flight's mean
    horizontal speed and yaw rate over the step, or None (endless).
    ``lean``: f(heading, vx, vy) -> (roll, pitch) of the airframe leaning into its
    speed (``scenario_lean``), reported in its poses; None: level, and the poses
    carry no attitude.
    """

    def __init__(self, x=0.0, y=0.0, z=30.0, yaw=0.0, max_speed=15.0, max_accel=4.0,
                 velocity_tau_s=0.6, yaw_rate_tau_s=0.3, max_yaw_rate_deg=200.0, t=0.0,
                 battery=None, lean=None):
        for name, value in (("max_speed", max_speed), ("max_accel", max_accel),
                            ("velocity_tau_s", velocity_tau_s),
                            ("yaw_rate_tau_s", yaw_rate_tau_s),
                            ("max_yaw_rate_deg", max_yaw_rate_deg)):
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"MultirotorModel: {name} must be a positive number, got {value!r}")
        self.t = float(t)
        self.x, self.y, self.z = float(x), float(y), float(z)
        self.yaw = float(wrap_pi(yaw))
        self.vx = self.vy = self.vz = 0.0
        self.yaw_rate = 0.0
        self.max_speed = float(max_speed)
        self.max_accel = float(max_accel)
        self.velocity_tau_s = float(velocity_tau_s)
        self.yaw_rate_tau_s = float(yaw_rate_tau_s)
        self.max_yaw_rate = math.radians(max_yaw_rate_deg)
        self._cmd = np.zeros(3)
        self._cmd_yaw_rate = 0.0
        self.battery = battery
        self.lean = lean

    # -- setpoints --------------------------------------------------------
    def command(self, vx, vy, vz, yaw_rate):
        """Set the ENU velocity (m/s) and yaw-rate (rad/s) setpoint.

        The horizontal speed is clipped to max_speed (direction kept), the
        vertical to max_speed, the yaw rate to +-max_yaw_rate.
        """
        v = np.array([vx, vy, vz], dtype=float)
        if not np.all(np.isfinite(v)) or not math.isfinite(yaw_rate):
            raise ValueError("MultirotorModel.command: setpoint must be finite")
        horizontal = math.hypot(v[0], v[1])
        if horizontal > self.max_speed:
            v[:2] *= self.max_speed / horizontal
        v[2] = min(max(v[2], -self.max_speed), self.max_speed)
        self._cmd = v
        self._cmd_yaw_rate = min(max(float(yaw_rate), -self.max_yaw_rate), self.max_yaw_rate)

    @property
    def setpoint(self):
        """Current (vx, vy, vz, yaw_rate) setpoint after clipping."""
        return (*self._cmd.tolist(), self._cmd_yaw_rate)

    # -- dynamics ---------------------------------------------------------
    def step(self, dt):
        """Advance the state by ``dt`` seconds (exact for a constant setpoint)."""
        if dt < 0 or not math.isfinite(dt):
            raise ValueError(f"MultirotorModel.step: dt must be >= 0, got {dt!r}")
        if dt == 0:
            return self.pose()
        v = np.array([self.vx, self.vy, self.vz])
        pos = np.array([self.x, self.y, self.z])
        start = (pos[:2].copy(), self.yaw_rate)
        pos, v = self._advance_velocity(pos, v, self._cmd, dt)
        self.x, self.y, self.z = pos.tolist()
        self.vx, self.vy, self.vz = v.tolist()
        self._advance_yaw(dt)
        self.t += dt
        if self.battery is not None:     # the step's mean speed and mean yaw rate
            speed = float(np.hypot(*(pos[:2] - start[0]))) / dt
            self.battery.drain(dt, speed, 0.5 * (abs(start[1]) + abs(self.yaw_rate)))
        return self.pose()

    def _advance_velocity(self, pos, v, cmd, dt):
        """First-order velocity response dv/dt = (cmd - v) / tau with |dv/dt| <= a_max.

        While the error is large the acceleration saturates at a_max along
        the (fixed) direction of the error; once |cmd - v| <= a_max tau the
        response is the exponential one. Both phases have closed forms.
        """
        tau, a_max = self.velocity_tau_s, self.max_accel
        err = cmd - v
        e = float(np.linalg.norm(err))
        remaining = dt
        if e > a_max * tau:
            unit = err / e
            t_sat = (e - a_max * tau) / a_max
            t1 = min(t_sat, remaining)
            pos = pos + v * t1 + 0.5 * a_max * unit * t1 * t1
            v = v + a_max * unit * t1
            remaining -= t1
        if remaining > 0:
            err = v - cmd
            decay = math.exp(-remaining / tau)
            pos = pos + cmd * remaining + err * tau * (1.0 - decay)
            v = cmd + err * decay
        return pos, v

    def _advance_yaw(self, dt):
        """First-order yaw-rate response; heading integrates it in closed form."""
        tau = self.yaw_rate_tau_s
        err = self.yaw_rate - self._cmd_yaw_rate
        decay = math.exp(-dt / tau)
        self.yaw = float(wrap_pi(self.yaw + self._cmd_yaw_rate * dt + err * tau * (1.0 - decay)))
        self.yaw_rate = self._cmd_yaw_rate + err * decay

    # -- output -----------------------------------------------------------
    def pose(self):
        """Pose message dict (docs/architecture.md pose schema, with velocities and yaw rate)."""
        pose = {"time": self.t, "x": self.x, "y": self.y, "z": self.z, "yaw": self.yaw,
                "vx": self.vx, "vy": self.vy, "vz": self.vz, "yaw_rate": self.yaw_rate}
        if self.lean is not None:
            roll, pitch = self.lean(self.yaw, self.vx, self.vy)
            pose.update(roll=float(roll), pitch=float(pitch))
        return pose

    def __repr__(self):
        return (f"MultirotorModel(t={self.t:.2f}, x={self.x:.1f}, y={self.y:.1f}, z={self.z:.1f}, "
                f"yaw={math.degrees(self.yaw):.1f} deg)")


class ScriptedPath:
    """Open-loop flight plan: fly through waypoints at a speed while gyrating.

    Parameters
    ----------
    waypoints : sequence of (x, y) or (x, y, z) ENU positions (m); without z
        the vehicle holds ``altitude_m`` (or its current height if None).
    speed : cruise ground speed (m/s).
    yaw_rate_deg : constant gyration rate (deg/s, positive clockwise).
    loop : after the last waypoint, start again at the first (else hover
        there, still gyrating). A looping path needs two waypoints more than
        2 x ``capture_radius_m`` apart (``loop_can_finish``): otherwise the
        vehicle can be within reach of every waypoint at once and the path
        would advance forever without flying anywhere.
    capture_radius_m : a waypoint is reached within this distance.
    """

    def __init__(self, waypoints, speed=10.0, yaw_rate_deg=40.0, loop=False,
                 capture_radius_m=5.0, altitude_m=None, climb_gain=0.5):
        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[0] < 1 or pts.shape[1] not in (2, 3):
            raise ValueError("ScriptedPath: waypoints must be a list of [x, y] or [x, y, z]")
        if not speed > 0:
            raise ValueError(f"ScriptedPath: speed must be > 0, got {speed!r}")
        if not capture_radius_m > 0:
            raise ValueError("ScriptedPath: capture_radius_m must be > 0")
        if loop and not loop_can_finish(pts, capture_radius_m):
            raise ValueError(f"ScriptedPath: a looping path needs two waypoints more than "
                             f"2 x capture_radius_m = {2 * capture_radius_m:g} m apart "
                             f"(nothing to reach: it would loop forever)")
        self.waypoints = pts
        self.speed = float(speed)
        self.yaw_rate = math.radians(yaw_rate_deg)
        self.loop = bool(loop)
        self.capture_radius_m = float(capture_radius_m)
        self.altitude_m = altitude_m
        self.climb_gain = float(climb_gain)
        self.index = 0
        self.finished = False

    def command(self, vehicle):
        """(vx, vy, vz, yaw_rate) setpoint toward the current waypoint.

        The approach speed is reduced near a final waypoint so the vehicle
        stops on it instead of overshooting (speed <= distance / 1 s).
        """
        target = self._target(vehicle)
        dx, dy = target[0] - vehicle.x, target[1] - vehicle.y
        dist = math.hypot(dx, dy)
        while dist < self.capture_radius_m and not self.finished:
            self._advance()
            target = self._target(vehicle)
            dx, dy = target[0] - vehicle.x, target[1] - vehicle.y
            dist = math.hypot(dx, dy)
        last = self.finished or (not self.loop and self.index == len(self.waypoints) - 1)
        speed = min(self.speed, dist / 1.0) if last else self.speed
        if dist > 1e-9:
            vx, vy = speed * dx / dist, speed * dy / dist
        else:
            vx = vy = 0.0
        vz = self.climb_gain * (target[2] - vehicle.z)
        return vx, vy, vz, self.yaw_rate

    def _target(self, vehicle):
        p = self.waypoints[self.index]
        if p.size == 3:
            z = p[2]
        else:
            z = self.altitude_m if self.altitude_m is not None else vehicle.z
        return p[0], p[1], z

    def _advance(self):
        if self.index < len(self.waypoints) - 1:
            self.index += 1
        elif self.loop:
            self.index = 0
        else:
            self.finished = True


def fly(vehicle, path, duration_s, dt=0.04):
    """Fly ``path`` (a ScriptedPath or a callable vehicle -> setpoint) for
    ``duration_s``; returns a PoseTrack sampled every ``dt`` (start included)."""
    from .trajectory import PoseTrack
    n = int(math.floor(duration_s / dt + 1e-9)) + 1
    out = np.empty((n, 9))
    command = path.command if hasattr(path, "command") else path
    for k in range(n):
        if k:
            vehicle.step(dt)
        p = vehicle.pose()
        out[k] = (p["time"], p["x"], p["y"], p["z"], p["yaw"], p["vx"], p["vy"], p["vz"],
                  p["yaw_rate"])
        vehicle.command(*command(vehicle))
    return PoseTrack(out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4],
                     vx=out[:, 5], vy=out[:, 6], vz=out[:, 7], yaw_rate=out[:, 8])


# --- from a scenario -----------------------------------------------------------

def vehicle_from_scenario(scenario, speed=None, yaw_rate_deg=None, min_yaw_rate_deg=0.0):
    """The MultirotorModel of a scenario: at its start pose with its flight limits.

    The one way the vehicle is built (open-loop recordings, both mission
    engines, the RF simulator's start pose). The airframe's limits are
    raised to what the flight commands, so a flight plan is never clipped by
    the model: the horizontal speed limit to the cruise ``speed`` (default
    the scenario's ``speed_m_s``), the yaw-rate limit to the gyration rate
    ``yaw_rate_deg`` (default the scenario's ``yaw_rate_deg_s``) and to
    ``min_yaw_rate_deg`` (e.g. the rotation-for-bearing baseline's full turn
    in 10 s).
    """
    v = scenario.vehicle
    cruise = v.speed_m_s if speed is None else speed
    gyration = v.yaw_rate_deg_s if yaw_rate_deg is None else yaw_rate_deg
    return MultirotorModel(x=v.x, y=v.y, z=v.altitude_m, yaw=math.radians(v.yaw_deg),
                           max_speed=max(v.max_speed_m_s, abs(float(cruise))),
                           max_accel=v.max_accel_m_s2, velocity_tau_s=v.velocity_tau_s,
                           yaw_rate_tau_s=v.yaw_rate_tau_s,
                           max_yaw_rate_deg=max(v.max_yaw_rate_deg_s, abs(float(gyration)),
                                                float(min_yaw_rate_deg)),
                           t=0.0, lean=scenario_lean(scenario))


def scenario_lean(scenario):
    """f(heading, vx, vy) -> (roll, pitch) of the scenario's airframe leaning into its
    speed (``vehicle.attitude``, sim.conditions.lean_attitude: the attitude the
    simulated radio sees), or None for a level airframe (no attitude section)."""
    attitude = scenario.vehicle.attitude
    if attitude is None:
        return None
    from .conditions import lean_attitude
    cruise = scenario.vehicle.speed_m_s
    return lambda heading, vx, vy: lean_attitude(attitude, cruise, heading, vx, vy)


def scripted_path_from_scenario(scenario):
    """The scenario's open-loop path (hover and gyrate in place if it has no waypoints:
    there is nothing to loop over, core.scenario rejects ``loop: true`` with none)."""
    v = scenario.vehicle
    waypoints = v.path.waypoints or [[v.x, v.y]]
    return ScriptedPath(waypoints, speed=v.speed_m_s, yaw_rate_deg=v.yaw_rate_deg_s,
                        loop=v.path.loop and bool(v.path.waypoints), capture_radius_m=v.path.capture_radius_m,
                        altitude_m=v.altitude_m)


def scripted_track(scenario, duration_s=None, dt=None):
    """Fly the scenario's scripted path; PoseTrack at the telemetry rate."""
    duration = scenario.duration_s if duration_s is None else duration_s
    step = 1.0 / scenario.vehicle.telemetry_rate_hz if dt is None else dt
    return fly(vehicle_from_scenario(scenario), scripted_path_from_scenario(scenario),
               duration, step)
