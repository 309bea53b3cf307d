"""GNU Radio block: planner setpoints -> MAVLink velocity + yaw-rate commands, safely.

A thin adapter over ``mavlink.commander.SetpointCommander`` (which holds the
MAVLink logic and its reasons; docs/field.md, "Flight safety"). Ports:

* ``setpoints`` in: planner setpoints (docs/architecture.md schema);
* ``pose`` in: vehicle poses, for the commander's own geofence check (no
  motion is sent without a fresh pose);
* ``gcs`` in: messages for the ground station (a string, {"text",
  "severity"} -> STATUSTEXT, {"name", "value"} -> NAMED_VALUE_FLOAT),
  rate-limited; the commander owns the link to the autopilot (with
  ``gcs_when_disabled`` these are sent even while ``enable`` is False,
  never a setpoint);
* ``status`` out: each change of who is in control ({"state": "engaged" |
  "pilot" | "lost" | "standby" | "disarmed" | "waiting" | "disabled",
  "engaged", "text", "mode", "armed", ...}; also ``{"state", "battery"}``
  and, with ``guided_limits`` on ArduPilot, ``{"state", "guided_limits":
  {outcome, text, result, timeout_s, alt_min_m, alt_max_m, horiz_max_m}}``
  for each DO_GUIDED_LIMITS sent and its answer); connect it to the
  planner's ``status`` port so the planner holds its plan while the pilot
  flies, and to the flight record and the page.

The commander's own thread streams between ``start()`` and ``stop()`` of
the flowgraph. Malformed messages are dropped with a warning and counted.
"""
from __future__ import annotations

import pmt
from gnuradio import gr

from .core.messages import MessageError
from .mavlink.commander import SetpointCommander
from .pmtdict import from_pmt, to_pmt

PORT_SETPOINTS = pmt.intern("setpoints")
PORT_POSE = pmt.intern("pose")
PORT_GCS = pmt.intern("gcs")
PORT_STATUS = pmt.intern("status")


class mavlink_commander(gr.basic_block):
    """Stream setpoints to an ArduCopter (GUIDED) or PX4 (OFFBOARD) autopilot.

    Does nothing at all unless ``enable=True``; never arms; requests the
    mode only with ``set_mode`` (once, at start). See SetpointCommander for
    every parameter.
    """

    def __init__(self, connection="udpout:127.0.0.1:14550", enable=False, autopilot="ardupilot",
                 rate_hz=10.0, setpoint_timeout_s=0.5, set_mode=False, handover_mode="",
                 mode_delay_s=1.2, heartbeat_timeout_s=1.5, pose_timeout_s=0.8,
                 max_speed_h=12.0, max_speed_v=2.5, max_yaw_rate_deg=90.0, max_decel=2.5,
                 area=(0.0, 1000.0, 0.0, 1000.0), geofence_margin=50.0,
                 target_system=1, target_component=1, source_system=0, source_component=191,
                 baud=57600, allow_remote=False, signing_key_file="", gcs_rate_hz=1.0,
                 gcs_when_disabled=False, guided_limits=None):
        gr.basic_block.__init__(self, name="mavlink_commander", in_sig=None, out_sig=None)
        self.n_dropped = 0
        self.message_port_register_out(PORT_STATUS)
        self.commander = SetpointCommander(
            connection, enable=enable, autopilot=autopilot, rate_hz=rate_hz,
            setpoint_timeout_s=setpoint_timeout_s, set_mode=set_mode,
            handover_mode=handover_mode, mode_delay_s=mode_delay_s,
            heartbeat_timeout_s=heartbeat_timeout_s, pose_timeout_s=pose_timeout_s,
            max_speed_h=max_speed_h, max_speed_v=max_speed_v, max_yaw_rate_deg=max_yaw_rate_deg,
            max_decel=max_decel, area=area, geofence_margin=geofence_margin,
            target_system=target_system, target_component=target_component,
            source_system=source_system, source_component=source_component, baud=baud,
            allow_remote=allow_remote, signing_key_file=signing_key_file,
            gcs_rate_hz=gcs_rate_hz, gcs_when_disabled=gcs_when_disabled,
            guided_limits=guided_limits, log=self._log,
            on_status=self._publish_status)
        for port, handler in ((PORT_SETPOINTS, self._on_setpoint), (PORT_POSE, self._on_pose),
                              (PORT_GCS, self._on_gcs)):
            self.message_port_register_in(port)
            self.set_msg_handler(port, handler)

    def _log(self, level, text):
        getattr(self.logger, level if level in ("info", "warn", "error") else "info")(text)

    def _publish_status(self, status):
        self.message_port_pub(PORT_STATUS, to_pmt(status))

    def _drop(self, what, exc):
        self.n_dropped += 1
        self.logger.warn(f"dropping malformed {what}: {exc}")

    def _handle(self, what, submit, msg, convert=from_pmt):
        try:
            submit(convert(msg))
        except (MessageError, ValueError, TypeError, KeyError) as exc:
            self._drop(what, exc)
        except Exception as exc:  # noqa: BLE001  (a handler must never die)
            self._drop(what, f"{type(exc).__name__}: {exc}")

    def _on_setpoint(self, msg):
        self._handle("setpoint", self.commander.submit, msg)

    def _on_pose(self, msg):
        self._handle("pose", self.commander.submit_pose, msg)

    def _on_gcs(self, msg):
        self._handle("ground-station message", self.commander.submit_gcs, msg,
                     lambda m: pmt.symbol_to_string(m) if pmt.is_symbol(m) else from_pmt(m))

    def start(self):
        self.commander.start()
        return True

    def stop(self):
        self.commander.stop()
        return True

    @property
    def stats(self):
        return dict(self.commander.stats, faults=self.commander.faults, state=self.commander.state)
