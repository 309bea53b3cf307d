"""GNU Radio block: the simulated multirotor inside a flowgraph, on sample time.

A thin adapter over ``sim.vehicle.MultirotorModel``. The block is a sink of
the IQ stream it is clocked by (connect it beside the pulse_detector, to the
same source): sample n is time ``start_time + n / samp_rate``, so the closed
loop runs on sample time, as fast as the flowgraph can go, and the vehicle
never runs more than a GNU Radio buffer ahead of or behind the RF simulator.

Ports:

* ``setpoints`` in: docs/architecture.md setpoints (ENU m/s, yaw rate rad/s); a
  setpoint is followed from the sample time at which it arrives;
* ``pose`` out: docs/architecture.md pose (with vx, vy, vz, yaw_rate) every
  1 / ``pose_rate_hz`` seconds of sample time, at exact tick times.

Like ArduCopter in GUIDED (GUID_TIMEOUT), the vehicle stops (zero velocity
and yaw rate) when no setpoint has arrived for ``setpoint_timeout_s`` of
sample time. A malformed setpoint is dropped with a warning.
"""
from __future__ import annotations

import math

import numpy as np
import pmt
from gnuradio import gr

from .core.messages import MessageError, validate_setpoint
from .pmtdict import from_pmt, to_pmt
from .sim.vehicle import MultirotorModel

PORT_SETPOINTS = pmt.intern("setpoints")
PORT_POSE = pmt.intern("pose")


class vehicle_simulator(gr.sync_block):
    """Kinematic multirotor clocked by an IQ stream (see MultirotorModel).

    Parameters: samp_rate (Hz) of the clocking stream, start_time (s), start
    pose x, y, z (ENU m) and yaw_deg (deg clockwise from north), pose_rate_hz,
    setpoint_timeout_s (s of sample time), max_speed (m/s), max_accel (m/s^2),
    velocity_tau_s and yaw_rate_tau_s (s), max_yaw_rate_deg (deg/s).
    ``vehicle``: an existing MultirotorModel to fly instead (e.g.
    ``sim.vehicle.vehicle_from_scenario``, the one construction the missions
    use); its state and limits replace the pose and limit parameters and
    ``start_time`` must be its time.
    """

    def __init__(self, samp_rate=250e3, start_time=0.0, x=0.0, y=0.0, z=30.0, yaw_deg=0.0,
                 pose_rate_hz=25.0, setpoint_timeout_s=3.0, max_speed=15.0, max_accel=4.0,
                 velocity_tau_s=0.6, yaw_rate_tau_s=0.3, max_yaw_rate_deg=200.0, vehicle=None):
        gr.sync_block.__init__(self, name="vehicle_simulator", in_sig=[np.complex64], out_sig=None)
        if not (samp_rate > 0 and math.isfinite(samp_rate)):
            raise ValueError(f"samp_rate must be a positive number (Hz), got {samp_rate!r}")
        if not (pose_rate_hz > 0 and math.isfinite(pose_rate_hz)):
            raise ValueError(f"pose_rate_hz must be a positive number (Hz), got {pose_rate_hz!r}")
        if not (setpoint_timeout_s > 0):
            raise ValueError(f"setpoint_timeout_s must be > 0 (s), got {setpoint_timeout_s!r}")
        if vehicle is not None:
            if not isinstance(vehicle, MultirotorModel):
                raise ValueError(f"vehicle must be a MultirotorModel, got {vehicle!r}")
            if vehicle.t != start_time:
                raise ValueError(f"start_time ({start_time!r} s) must be the vehicle's time "
                                 f"({vehicle.t!r} s)")
            self.model = vehicle
        else:
            self.model = MultirotorModel(x=x, y=y, z=z, yaw=math.radians(yaw_deg),
                                         max_speed=max_speed, max_accel=max_accel,
                                         velocity_tau_s=velocity_tau_s,
                                         yaw_rate_tau_s=yaw_rate_tau_s,
                                         max_yaw_rate_deg=max_yaw_rate_deg, t=start_time)
        self.samp_rate = float(samp_rate)
        self.start_time = float(start_time)
        self.pose_period_s = 1.0 / float(pose_rate_hz)
        self.setpoint_timeout_s = float(setpoint_timeout_s)
        self._samples = 0
        self._next_pose_t = self.start_time
        self._last_setpoint_t = None
        self.n_dropped = 0
        self.n_poses = 0
        self.message_port_register_in(PORT_SETPOINTS)
        self.message_port_register_out(PORT_POSE)
        self.set_msg_handler(PORT_SETPOINTS, self._on_setpoint)

    def _on_setpoint(self, msg):
        try:
            sp = validate_setpoint(from_pmt(msg))
            self.model.command(sp["vx"], sp["vy"], sp["vz"], sp["yaw_rate"])
        except (MessageError, ValueError, TypeError) as exc:
            self.n_dropped += 1
            self.logger.warn(f"dropping malformed setpoint: {exc}")
            return
        self._last_setpoint_t = self.model.t

    def _advance_to(self, t):
        """Step the model to sample time t, publishing a pose at every tick passed."""
        while self._next_pose_t <= t + 1e-12:
            self._step_model_to(self._next_pose_t)
            self.n_poses += 1
            self.message_port_pub(PORT_POSE, to_pmt(self.model.pose()))
            self._next_pose_t += self.pose_period_s
        self._step_model_to(t)

    def _step_model_to(self, t):
        if self._last_setpoint_t is not None and t - self._last_setpoint_t > self.setpoint_timeout_s:
            self.model.command(0.0, 0.0, 0.0, 0.0)
            self._last_setpoint_t = None
        dt = t - self.model.t
        if dt > 0:
            self.model.step(dt)

    def work(self, input_items, output_items):
        n = len(input_items[0])
        self._samples += n
        self._advance_to(self.start_time + self._samples / self.samp_rate)
        return n
