"""The planner's output stage: setpoints -> MAVLink velocity + yaw-rate commands,
and the one owner of the companion computer's link to the autopilot.

``SetpointCommander`` is what the ``mavlink_commander`` block wraps; it
imports pymavlink (through ``mavlink.link``) but no GNU Radio. What it does
and why (docs/field.md, "Flight safety" and "MAVLink facts"):

* **Setpoints**: SET_POSITION_TARGET_LOCAL_NED, MAV_FRAME_LOCAL_NED (earth
  frame: in the body frames ArduCopter rotates the velocity with the
  heading, so a gyrating vehicle would fly circles), type_mask 0x5C7 = 1479
  (velocity + yaw rate), yaw rate in rad/s, from its own thread at
  ``rate_hz`` (>= 5 Hz) independent of the 1 Hz replanning (PX4 leaves
  OFFBOARD below 2 Hz; ArduCopter stops after 3 s). ENU -> NED here only
  (mavlink.codec).
* **Mode gate**: motion setpoints are sent only while the target
  autopilot's own HEARTBEAT (``target_system``/``target_component``)
  reports armed and GUIDED (ArduCopter) / OFFBOARD (PX4) *and* the pilot
  handed over while this commander was running (a hand-over is the
  vehicle entering that mode, seen live). Outside it nothing is sent to
  ArduCopter; PX4 gets zero-velocity holds above 2 Hz, because it refuses
  OFFBOARD unless setpoints already stream (a hold cannot move it). When
  the vehicle leaves the mode, or its heartbeat is missing for
  ``heartbeat_timeout_s``, motion stops at once (within one heartbeat
  period of the switch), the commander announces "pilot in control" /
  "autopilot lost" (``on_status``, the log, a STATUSTEXT) and it never
  requests the mode again: motion resumes only when the pilot engages the
  mode again. A vehicle already in GUIDED/OFFBOARD when the commander
  starts (a flowgraph restarted mid-flight) is not taken over either.
* **Never arms.** ``set_mode`` (default False) requests GUIDED/OFFBOARD
  once, at start only: only if the first heartbeat shows the vehicle armed
  and in ``handover_mode`` (LOITER / POSCTL), retried while it stays there
  (at most 5 times, PX4 after ``mode_delay_s`` of streaming), abandoned for
  good if the pilot picks any other mode.
* **Limits at the boundary** (mavlink.limits): setpoints are clamped to the
  airframe's speed, climb and yaw-rate limits; non-finite ones become a
  hold; the geofence (``area`` + ``geofence_margin``) is enforced again
  against the latest pose (``submit_pose``) with the braking distance
  v^2 / (2 ``max_decel``); without a pose fresher than ``pose_timeout_s``
  only holds are sent. A planner silent for ``setpoint_timeout_s`` also
  gives a hold.
* **Never dies**: an exception in the streaming thread (a send that fails,
  an absurd value) is logged and counted; the thread sends a hold and goes
  on streaming and heart-beating (mavlink.link.StreamingThread).
* **Knows its peer**: only the target's heartbeats and ACKs count (others
  are counted in ``stats["strangers"]``); the link is loopback-only unless
  ``allow_remote`` (a ``udpout`` socket is bound to 127.0.0.1 and
  connected to its peer); optional MAVLink 2 signing with the key of
  ``signing_key_file``. Heartbeats as a companion computer
  (MAV_TYPE_ONBOARD_CONTROLLER, the vehicle's system id, component 191).
* **Ground-station messages**: ``submit_gcs`` queues STATUSTEXT /
  NAMED_VALUE_FLOAT for the ground station (the tag reports of
  mavlink.gcs_reports), sent at most ``gcs_rate_hz`` per second in bursts
  of 2; a value of a name already waiting replaces it (the plot wants the
  latest), and past 20 waiting the oldest value, else the oldest text, is
  dropped.
* **A second fence on ArduPilot**: with ``guided_limits``, each hand-over
  to GUIDED sends MAV_CMD_DO_GUIDED_LIMITS once (the site's time, altitude
  band and a horizontal limit covering the area from the hand-over point;
  mavlink.limits.GuidedLimits), resent at most twice while unanswered. Its
  COMMAND_ACK is logged and announced on ``on_status`` (``guided_limits``)
  and the flight record; a refusal (ArduCopter treats the command as a
  mission item and answers UNSUPPORTED to it in GUIDED, docs/field.md
  "Autopilot backstops") is a warning and a STATUSTEXT, never a reason to
  stop: the autopilot fence stays the backstop. PX4 has no such command and
  gets none.
* ``enable=False`` (the default): no connection, nothing sent at all;
  unless ``gcs_when_disabled``: then the link is opened for the
  ground-station messages alone (with heartbeats as a companion computer),
  and no setpoint, hold or mode request is ever sent.
"""
from __future__ import annotations

import collections
import math
import threading
import time

from ..core.messages import MessageError, validate_pose, validate_setpoint
from ..core.validate import non_negative, positive
from .codec import setpoint_to_ned
from .limits import Airframe, Geofence, GuidedLimits, clamp_setpoint, is_finite_setpoint
from .link import (MAV_AUTOPILOT_INVALID, MAV_STATE_ACTIVE, MAV_TYPE_ONBOARD_CONTROLLER,
                   BootClock, PeerFilter, SigningPolicy, StreamingThread, bad_data_kind,
                   open_connection)
from .modes import (CONTROL_MODES, HANDOVER_MODES, MAV_AUTOPILOT, check_autopilot, custom_mode,
                    is_control_mode, mode_name, same_mode, set_mode_params)

TYPE_MASK_VELOCITY_YAW_RATE = 0x5C7      # 1479: velocity + yaw rate
MIN_RATE_HZ = 5.0
MAV_FRAME_LOCAL_NED = 1
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_GUIDED_LIMITS = 222
GUIDED_LIMITS_TRIES = 3
GUIDED_LIMITS_RETRY_S = 1.0
MAV_RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED",
                    4: "FAILED", 5: "IN_PROGRESS", 6: "CANCELLED"}
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_RESULT_ACCEPTED = 0
MAV_SEVERITY = {"emergency": 0, "alert": 1, "critical": 2, "error": 3, "warning": 4,
                "notice": 5, "info": 6, "debug": 7}
STATUSTEXT_LEN = 50
NAMED_VALUE_LEN = 10
GCS_QUEUE = 20
MODE_REQUEST_TRIES = 5
MODE_REQUEST_WINDOW_S = 10.0     # after mode_delay_s: "at start" ends here
# time before a new command takes effect, beyond one stream period and the pose's age:
# link latency (0.2 s) and the multirotor's velocity response (about 0.6 s: ArduCopter's
# position controller, the simulated vehicle's time constant)
REACTION_MARGIN_S = 0.8

HOLD = {"time": 0.0, "vx": 0.0, "vy": 0.0, "vz": 0.0, "yaw_rate": 0.0, "mode": "hold",
        "target_tag": -1}

# gate states: what the commander is allowed to do, and what it says
STATES = {
    "disabled": "commander disabled: sending nothing",
    "waiting": "waiting for the autopilot",
    "engaged": "companion in control",
    "pilot": "pilot in control",
    "disarmed": "vehicle disarmed",
    "standby": "not handed over",
    "lost": "autopilot lost",
}


class SetpointCommander(StreamingThread):
    """Stream the latest planner setpoint to an autopilot over MAVLink, safely.

    Parameters
    ----------
    connection : pymavlink connection string (``udpout:127.0.0.1:14550``,
        ``/dev/ttyACM0``, ``tcp:127.0.0.1:5760``); loopback only unless
        ``allow_remote``
    enable : nothing is opened or sent unless True
    autopilot : "ardupilot" (GUIDED) | "px4" (OFFBOARD)
    rate_hz : setpoint stream rate (Hz, >= 5)
    setpoint_timeout_s : planner silence after which a hold is streamed (s)
    set_mode : request GUIDED / OFFBOARD once at start (see the module docstring)
    handover_mode : the mode the pilot hands over from ("" = LOITER / POSCTL)
    mode_delay_s : PX4: stream this long before asking for OFFBOARD (s, >= 1 for PX4)
    heartbeat_timeout_s : autopilot heartbeat silence that stops motion (s)
    pose_timeout_s : pose age beyond which only holds are sent (s)
    max_speed_h, max_speed_v, max_yaw_rate_deg, max_decel : airframe limits
        (m/s, m/s, deg/s, m/s^2; mavlink.limits.Airframe has the defaults)
    area, geofence_margin : the geofence, as the planner's (ENU m, m)
    target_system, target_component : the autopilot's MAVLink ids (1, 1)
    source_system, source_component : ours (0 = the vehicle's system id; 191)
    baud : serial baud rate when ``connection`` is a serial device
    allow_remote : allow a network connection beyond 127.0.0.1 (docs/field.md)
    signing_key_file : file with the MAVLink 2 signing passphrase ("" = no signing)
    gcs_rate_hz : ground-station messages per second at most
    gcs_when_disabled : with enable=False, still send ground-station messages
        (and heartbeats), never a setpoint
    guided_limits : ArduPilot's DO_GUIDED_LIMITS at each hand-over: None (not
        sent), or (timeout_s, alt_min_m, alt_max_m, horiz_max_m) / a dict of
        those keys, horiz_max_m None = from ``area`` at the hand-over
        (mavlink.limits.GuidedLimits)
    log : callable(level, text); on_status : callable(dict) for each gate change
    clock : monotonic clock (s) of the streaming thread (tests drive ``step``)
    """

    def __init__(self, connection="udpout:127.0.0.1:14550", enable=False, autopilot="ardupilot",
                 rate_hz=10.0, setpoint_timeout_s=0.5, set_mode=False, handover_mode="",
                 mode_delay_s=1.2, heartbeat_timeout_s=1.5, pose_timeout_s=0.8,
                 max_speed_h=12.0, max_speed_v=2.5, max_yaw_rate_deg=90.0, max_decel=2.5,
                 area=(0.0, 1000.0, 0.0, 1000.0), geofence_margin=50.0,
                 target_system=1, target_component=1, source_system=0, source_component=191,
                 baud=57600, allow_remote=False, signing_key_file="", gcs_rate_hz=1.0,
                 log=None, on_status=None, clock=None, gcs_when_disabled=False,
                 guided_limits=None):
        if not isinstance(connection, str) or not connection:
            raise ValueError(f"connection must be a pymavlink connection string, got {connection!r}")
        check_autopilot(autopilot)
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz >= MIN_RATE_HZ):
            raise ValueError(f"rate_hz must be >= {MIN_RATE_HZ} (PX4 leaves OFFBOARD below 2 Hz), "
                             f"got {rate_hz!r}")
        super().__init__("mavlink-commander", 1.0 / float(rate_hz), clock=clock, log=log)
        self.connection = connection
        self.enable = bool(enable)
        self.gcs_when_disabled = bool(gcs_when_disabled)
        self.autopilot = autopilot
        self.rate_hz = float(rate_hz)
        self.setpoint_timeout_s = positive("setpoint_timeout_s", setpoint_timeout_s)
        self.set_mode = bool(set_mode)
        self.handover_mode = str(handover_mode or HANDOVER_MODES[autopilot]).upper()
        self._handover_word = custom_mode(autopilot, self.handover_mode)   # validates
        if is_control_mode(autopilot, self._handover_word):
            raise ValueError(f"handover_mode must not be {CONTROL_MODES[autopilot]} itself")
        self.mode_delay_s = non_negative("mode_delay_s", mode_delay_s)
        self.heartbeat_timeout_s = positive("heartbeat_timeout_s", heartbeat_timeout_s)
        self.pose_timeout_s = positive("pose_timeout_s", pose_timeout_s)
        self.airframe = Airframe(max_speed_h, max_speed_v, max_yaw_rate_deg, max_decel)
        self.geofence = Geofence.from_area(area, geofence_margin, self.airframe.max_decel)
        self.guided_limits = GuidedLimits.from_value(guided_limits)
        if self.guided_limits is not None and autopilot != "ardupilot":
            self.log("warn", "mavlink_commander: guided_limits is ArduPilot's "
                             "(MAV_CMD_DO_GUIDED_LIMITS); not sent to PX4")
        self.peer = PeerFilter(target_system, target_component)
        self.target_system = self.peer.system
        self.target_component = self.peer.component
        self.source_system = int(source_system) or self.target_system
        self.source_component = int(source_component)
        for label, value in (("source_system", self.source_system),
                             ("source_component", self.source_component)):
            if not 1 <= value <= 255:
                raise ValueError(f"{label} must be 1..255 (source_system 0 = the vehicle's)")
        self.baud = int(baud)
        self.allow_remote = bool(allow_remote)
        self.signing_key_file = str(signing_key_file or "")
        self.gcs_rate_hz = positive("gcs_rate_hz", gcs_rate_hz)
        self.on_status = on_status
        self._lock = threading.Lock()
        self._latest = None            # (time received, setpoint dict)
        self._pose = None              # (time received, pose dict)
        self._gcs = collections.deque()
        self._gcs_tokens = 1.0
        self._gcs_last = None
        self._link = None
        self._signing = None
        self._boot = None
        self._reset_state()
        self.state = "disabled" if not self.enable else "waiting"
        self.status_log = []           # every status dict announced, in order
        self.limits_log = []           # every DO_GUIDED_LIMITS report, in order
        self.stats = {"received": 0, "sent": 0, "motion_sent": 0, "hold_sent": 0,
                      "heartbeats": 0, "mode_requests": 0, "non_finite": 0, "malformed": 0,
                      "clamped": 0, "fenced": 0, "pose_stale": 0, "poses": 0, "strangers": 0,
                      "bad_data": 0, "unsigned": 0, "bad_signature": 0, "send_errors": 0,
                      "statustext_sent": 0, "gcs_sent": 0, "gcs_dropped": 0,
                      "gcs_replaced": 0, "autopilot_mismatch": 0, "guided_limits_sent": 0,
                      "guided_limits_accepted": 0, "guided_limits_refused": 0}
        self.acks = {}                 # command id -> last MAV_RESULT from the target
        self.vehicle = {}              # latest message of each type from the target
        self.battery = None            # the latest battery_report, or None

    def _reset_state(self):
        self._hb = None                # (time received, custom_mode, armed, autopilot ok)
        self._prev_in_control = None   # (armed, in control mode) of the previous heartbeat
        self._handed_over = False
        self._first_hb = None
        self._mode_request = None      # None | dict(state, tries, next, not_before, until)
        self._next_heartbeat = None
        self._streaming_since = None
        self._last_motion = None
        self._limits = None            # None | dict(state, tries, next, params) per hand-over

    # -- inputs (any thread) ----------------------------------------------------
    def submit(self, setpoint, now=None):
        """Take a planner setpoint dict. Non-finite velocities -> a hold (counted);
        otherwise MessageError if malformed (nothing changes then)."""
        now = self.clock() if now is None else now
        if isinstance(setpoint, dict) and not is_finite_setpoint(setpoint) \
                and all(k in setpoint for k in ("vx", "vy", "vz", "yaw_rate")):
            with self._lock:
                self._latest = (now, dict(HOLD, time=float(now)))
                self.stats["non_finite"] += 1
                n = self.stats["non_finite"]
            if n == 1 or n % 100 == 0:
                self.log("warn", f"mavlink_commander: non-finite setpoint replaced by a hold "
                                 f"({n} so far)")
            return
        try:
            validate_setpoint(setpoint)
        except MessageError:
            with self._lock:
                self.stats["malformed"] += 1
            raise
        with self._lock:
            self._latest = (now, dict(setpoint))
            self.stats["received"] += 1

    def submit_pose(self, pose, now=None):
        """The latest vehicle pose (ENU, docs/architecture.md schema) for the geofence;
        MessageError if malformed."""
        validate_pose(pose)
        now = self.clock() if now is None else now
        with self._lock:
            self._pose = (now, dict(pose))
            self.stats["poses"] += 1

    def submit_gcs(self, message):
        """Queue a message for the ground station: a string or {"text", "severity"}
        (STATUSTEXT, cut to 50 characters) or {"name", "value"} (NAMED_VALUE_FLOAT,
        name cut to 10 characters). MessageError if it is neither."""
        item = _gcs_item(message)
        with self._lock:
            if not (self.enable or self.gcs_when_disabled):
                self.stats["gcs_dropped"] += 1
                return
            if item[0] == "value":
                for k, queued in enumerate(self._gcs):
                    if queued[0] == "value" and queued[1] == item[1]:
                        self._gcs[k] = item         # the latest value of that name
                        self.stats["gcs_replaced"] += 1
                        return
            if len(self._gcs) >= GCS_QUEUE:
                victim = next((k for k, q in enumerate(self._gcs) if q[0] == "value"), 0)
                del self._gcs[victim]               # a value first: texts are events
                self.stats["gcs_dropped"] += 1
            self._gcs.append(item)

    def current_setpoint(self, now=None):
        """What would be streamed to an engaged vehicle now (after every limit)."""
        now = self.clock() if now is None else now
        return self._motion_setpoint(now, count=False)

    # -- life cycle ----------------------------------------------------------------
    def start(self):
        if not self.enable:
            if self.gcs_when_disabled:
                self.log("info", "mavlink_commander: enable=False: ground-station messages "
                                 "only, never a setpoint")
                self._announce("disabled", None)
                return super().start()
            self.log("info", "mavlink_commander: enable=False, sending nothing")
            self._announce("disabled", None)
            return self
        return super().start()

    def open(self):
        self._signing = SigningPolicy.from_file(self.signing_key_file, self.log)
        self._link = open_connection(self.connection, self.source_system, self.source_component,
                                     baud=self.baud, allow_remote=self.allow_remote,
                                     signing=self._signing)
        self._boot = BootClock(self.clock)
        self._reset_state()
        # the first tick announces "waiting"; a disabled commander stays disabled
        self.state = None if self.enable else "disabled"

    def close(self):
        if self._link is not None:
            try:
                self._link.close()
            except OSError:
                pass
            self._link = None

    # -- incoming ----------------------------------------------------------------
    def poll(self, now):
        for _ in range(500):
            msg = self._link.recv_match(blocking=False)
            if msg is None:
                break
            self.deliver(msg, now)
        if self._signing is not None:
            self.stats["unsigned"] = self._signing.counts["unsigned"]
            self.stats["bad_signature"] = self._signing.counts["bad_signature"]

    def deliver(self, msg, now):
        """Handle one received message (from ``poll``; tests may call it directly)."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            if bad_data_kind(msg) == "garbled":
                self.stats["bad_data"] += 1
            return
        if not self.peer.accept(msg):
            self.stats["strangers"] = self.peer.strangers
            return
        if kind == "HEARTBEAT":
            self._on_heartbeat(msg, now)
        elif kind == "COMMAND_ACK":
            self.acks[int(msg.command)] = int(msg.result)
            if int(msg.command) == MAV_CMD_DO_GUIDED_LIMITS:
                self._on_limits_ack(int(msg.result), now)
        elif kind == "BATTERY_STATUS":
            self._on_battery(msg)
        self.vehicle[kind] = msg

    def _on_heartbeat(self, msg, now):
        ok = int(msg.autopilot) == MAV_AUTOPILOT[self.autopilot]
        if not ok:
            self.stats["autopilot_mismatch"] += 1
            if self.stats["autopilot_mismatch"] == 1:
                self.log("error", f"mavlink_commander: the target's heartbeat says autopilot "
                                  f"{int(msg.autopilot)}, not {self.autopilot}; never commanding it")
        word = int(msg.custom_mode)
        armed = bool(int(msg.base_mode) & MAV_MODE_FLAG_SAFETY_ARMED)
        in_control = ok and armed and is_control_mode(self.autopilot, word)
        fresh = self._hb is not None and now - self._hb[0] <= self.heartbeat_timeout_s
        if in_control and fresh and self._prev_in_control == (True, False):
            # armed in another mode, then armed in GUIDED/OFFBOARD: the pilot handed over
            self._handed_over = True
        if not in_control:
            self._handed_over = False
        self._prev_in_control = (armed, in_control)
        self._hb = (now, word, armed, ok)
        if self._first_hb is None:
            self._first_hb = (now, word, armed)
            if self.enable:
                self._plan_mode_request(now, word, armed)
        self._update_gate(now)

    # -- the battery (issue 22): BATTERY_STATUS -> a battery report on the status port --
    def _on_battery(self, msg):
        """The autopilot's battery as ``{"state": <the gate's>, "battery": {time_left_s,
        remaining_pct, voltage_v}}`` for ``on_status`` (the planner's budget); fields
        the autopilot does not know (time_remaining 0, remaining -1) are None."""
        report = battery_report(msg)
        if report is None:
            self.stats["bad_battery"] = self.stats.get("bad_battery", 0) + 1
            return
        self.battery = report
        if self.on_status is not None:
            try:
                self.on_status({"time": time.time(), "state": self.state or "waiting",
                                "battery": dict(report)})
            except Exception as exc:  # noqa: BLE001
                self.log("error", f"mavlink_commander: status consumer failed: {exc}")

    # -- the gate ----------------------------------------------------------------
    def _gate(self, now):
        hb = self._hb
        if hb is None:
            return "waiting"
        t, word, armed, ok = hb
        if now - t > self.heartbeat_timeout_s:
            return "lost"
        if not armed:
            return "disarmed"
        if not (ok and is_control_mode(self.autopilot, word)):
            return "pilot"
        return "engaged" if self._handed_over else "standby"

    def _update_gate(self, now):
        if not self.enable:
            return                       # ground-station messages only: never engaged
        state = self._gate(now)
        if state == "lost":
            # a hand-over seen before the loss does not count after it
            self._handed_over = False
            self._prev_in_control = None
        if state != self.state:
            self._announce(state, now)

    def _announce(self, state, now):
        previous = self.state
        self.state = state
        if state == "engaged":
            self._plan_limits(now)
        elif self._limits is not None and self._limits["state"] == "pending":
            self._limits = None        # the hand-over ended before the limits went out
        hb = self._hb
        mode = None if hb is None else mode_name(self.autopilot, hb[1])
        text = STATES[state]
        if state in ("engaged", "pilot") and mode:
            text = f"{text} ({mode})"
        elif state == "standby" and mode:
            text = f"{mode} without a hand-over: switch out and back to hand over"
        elif state == "lost":
            text = f"autopilot lost: no heartbeat for {self.heartbeat_timeout_s:g} s"
        elif state == "waiting":
            text = f"waiting for the autopilot ({self.target_system}/{self.target_component})"
        status = {"time": time.time(), "state": state, "previous": previous or "",
                  "engaged": state == "engaged", "text": text, "mode": mode or "",
                  "armed": bool(hb[2]) if hb is not None else False,
                  "autopilot": self.autopilot}
        self.status_log.append(status)
        level = "info" if state in ("engaged", "waiting", "disabled") else "warn"
        self.log(level, f"mavlink_commander: {text}")
        if state != "disabled" and self._link is not None:
            severity = MAV_SEVERITY["notice" if state == "engaged" else "warning"]
            self.guarded("statustext", self._send_statustext, severity, "gyrocopter: " + text)
        if self.on_status is not None:
            try:
                self.on_status(dict(status))
            except Exception as exc:  # noqa: BLE001
                self.log("error", f"mavlink_commander: status consumer failed: {exc}")

    # -- ArduPilot's second fence: DO_GUIDED_LIMITS at each hand-over --------------------
    def _plan_limits(self, now):
        if self.guided_limits is None or self.autopilot != "ardupilot":
            return
        self._limits = {"state": "pending", "tries": 0, "next": now, "params": None}

    def _limits_step(self, now):
        req = self._limits
        if req is None or req["state"] != "pending" or self.state != "engaged" \
                or now < req["next"]:
            return
        if req["tries"] >= GUIDED_LIMITS_TRIES:
            req["state"] = "no answer"
            self._report_limits("no answer", None, now)
            return
        if req["params"] is None:
            with self._lock:
                pose = self._pose
            if pose is None or now - pose[0] > self.pose_timeout_s:
                return                  # the hand-over point is not known yet
            req["params"] = self.guided_limits.params(self.geofence.fence,
                                                      float(pose[1]["x"]), float(pose[1]["y"]))
        p1, p2, p3, p4 = req["params"]
        self._link.mav.command_long_send(self.target_system, self.target_component,
                                         MAV_CMD_DO_GUIDED_LIMITS, 0, p1, p2, p3, p4, 0, 0, 0)
        self.stats["guided_limits_sent"] += 1
        if req["tries"] == 0:
            self._report_limits("sent", None, now)
        req["tries"] += 1
        req["next"] = now + GUIDED_LIMITS_RETRY_S

    def _on_limits_ack(self, result, now):
        req = self._limits
        if req is None or req["state"] != "pending" or req["params"] is None:
            return                      # an answer to nothing we asked (a late duplicate)
        if result == 5:                 # MAV_RESULT_IN_PROGRESS: the final answer follows
            return
        accepted = result == MAV_RESULT_ACCEPTED
        req["state"] = "accepted" if accepted else "refused"
        self.stats["guided_limits_accepted" if accepted else "guided_limits_refused"] += 1
        self._report_limits(req["state"], result, now)

    def _report_limits(self, outcome, result, now):
        """Log, announce on ``on_status`` and (refused / no answer) tell the ground
        station what became of the hand-over's DO_GUIDED_LIMITS."""
        params = (self._limits or {}).get("params") or (0.0, 0.0, 0.0, 0.0)
        numbers = (f"{params[0]:g} s, altitude {params[1]:g}-{params[2]:g} m, "
                   f"{params[3]:.0f} m from the hand-over")
        name = MAV_RESULT_NAMES.get(result, str(result)) if result is not None else ""
        if outcome == "sent":
            text = f"guided limits sent: {numbers}"
        elif outcome == "accepted":
            text = f"guided limits accepted: {numbers}"
        elif outcome == "refused":
            text = f"guided limits refused ({name}): the autopilot fence is the backstop"
        else:
            text = (f"guided limits unanswered after {GUIDED_LIMITS_TRIES} tries: the "
                    f"autopilot fence is the backstop")
        level = "warn" if outcome in ("refused", "no answer") else "info"
        self.log(level, f"mavlink_commander: {text}")
        if level == "warn" and self._link is not None:
            self.guarded("statustext", self._send_statustext, MAV_SEVERITY["warning"],
                         "gyrocopter: " + text)
        report = {"outcome": outcome, "text": text, "result": name,
                  "timeout_s": params[0], "alt_min_m": params[1], "alt_max_m": params[2],
                  "horiz_max_m": params[3]}
        self.limits_log.append(dict(report))
        if self.on_status is not None:
            try:
                self.on_status({"time": time.time(), "state": self.state or "waiting",
                                "guided_limits": report})
            except Exception as exc:  # noqa: BLE001
                self.log("error", f"mavlink_commander: status consumer failed: {exc}")

    # -- mode request (set_mode) ----------------------------------------------------
    def _plan_mode_request(self, now, word, armed):
        if not self.set_mode:
            return
        target = CONTROL_MODES[self.autopilot]
        if armed and same_mode(self.autopilot, word, self._handover_word):
            delay = self.mode_delay_s if self.autopilot == "px4" else 0.0
            self._mode_request = {"state": "pending", "tries": 0, "next": now + delay,
                                  "until": now + delay + MODE_REQUEST_WINDOW_S}
        else:
            self._mode_request = {"state": "declined"}
            self.log("warn", f"mavlink_commander: set_mode: the vehicle is "
                             f"{'armed' if armed else 'disarmed'} in "
                             f"{mode_name(self.autopilot, word)} at start, not armed in "
                             f"{self.handover_mode}: not requesting {target}")

    def _mode_step(self, now):
        req = self._mode_request
        if req is None or req["state"] != "pending" or self._hb is None:
            return
        _, word, armed, _ = self._hb
        if is_control_mode(self.autopilot, word):
            req["state"] = "done"
            return
        if self.state != "pilot" or not same_mode(self.autopilot, word, self._handover_word):
            req["state"] = "abandoned"
            self.log("warn", f"mavlink_commander: set_mode: the vehicle left {self.handover_mode} "
                             f"({mode_name(self.autopilot, word)}); not requesting again")
            return
        if now > req["until"] or req["tries"] >= MODE_REQUEST_TRIES:
            req["state"] = "abandoned"
            self.log("warn", "mavlink_commander: set_mode: no hand-over after "
                             f"{req['tries']} requests; the pilot must switch")
            return
        if now >= req["next"]:
            p2, p3 = set_mode_params(self.autopilot, CONTROL_MODES[self.autopilot])
            self._link.mav.command_long_send(self.target_system, self.target_component,
                                             MAV_CMD_DO_SET_MODE, 0,
                                             MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, p2, p3, 0, 0, 0, 0)
            self.stats["mode_requests"] += 1
            req["tries"] += 1
            req["next"] = now + 1.0

    # -- the setpoint ----------------------------------------------------------------
    def _motion_setpoint(self, now, count=True):
        with self._lock:
            latest, pose = self._latest, self._pose
        if latest is None or now - latest[0] > self.setpoint_timeout_s:
            return HOLD
        sp = latest[1]
        if sp["mode"] == "hold":
            return HOLD
        if pose is None or now - pose[0] > self.pose_timeout_s:
            if count:
                self.stats["pose_stale"] += 1
            return HOLD
        sp, clamped = clamp_setpoint(sp, self.airframe)
        age = max(0.0, now - pose[0])
        p = pose[1]
        x = float(p["x"]) + float(p.get("vx", 0.0)) * age
        y = float(p["y"]) + float(p.get("vy", 0.0)) * age
        reaction = self.period_s + age + REACTION_MARGIN_S
        vx, vy, fenced = self.geofence.limit(sp["vx"], sp["vy"], x, y, reaction)
        if fenced:
            sp["vx"], sp["vy"] = vx, vy
        if count:
            self.stats["clamped"] += int(clamped)
            self.stats["fenced"] += int(fenced)
        return sp

    def _send_setpoint(self, setpoint, now):
        vn, ve, vd, yaw_rate = setpoint_to_ned(setpoint)
        self._link.mav.set_position_target_local_ned_send(
            self._boot.ms(now), self.target_system, self.target_component,
            MAV_FRAME_LOCAL_NED, TYPE_MASK_VELOCITY_YAW_RATE,
            0.0, 0.0, 0.0, vn, ve, vd, 0.0, 0.0, 0.0, 0.0, yaw_rate)
        self.stats["sent"] += 1
        if setpoint is HOLD:
            self.stats["hold_sent"] += 1
        else:
            self.stats["motion_sent"] += 1
            self._last_motion = now

    def _send_heartbeat(self, now):
        self._link.mav.heartbeat_send(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID,
                                      0, 0, MAV_STATE_ACTIVE)
        self.stats["heartbeats"] += 1

    def _send_statustext(self, severity, text):
        data = str(text).encode("ascii", "replace")[:STATUSTEXT_LEN]
        self._link.mav.statustext_send(int(severity), data)
        self.stats["statustext_sent"] += 1

    def _send_gcs(self, now):
        if self._gcs_last is not None:
            burst = max(1.0, 2.0 * self.gcs_rate_hz)
            self._gcs_tokens = min(burst, self._gcs_tokens + (now - self._gcs_last) * self.gcs_rate_hz)
        self._gcs_last = now
        while self._gcs_tokens >= 1.0:
            with self._lock:
                if not self._gcs:
                    return
                item = self._gcs.popleft()
            self._gcs_tokens -= 1.0
            if item[0] == "text":
                self._send_statustext(item[2], item[1])
            else:
                self._link.mav.named_value_float_send(self._boot.ms(now), item[1], item[2])
            self.stats["gcs_sent"] += 1

    def _stream(self, now):
        if self.state == "engaged":
            self._send_setpoint(self._motion_setpoint(now), now)
        elif self.autopilot == "px4":
            # PX4 enters OFFBOARD only with a setpoint stream already running
            self._send_setpoint(HOLD, now)

    def tick(self, now):
        if self._next_heartbeat is None:
            self._next_heartbeat = now
        if now >= self._next_heartbeat:
            self._next_heartbeat = max(self._next_heartbeat + 1.0, now - 1.0)
            self.guarded("heartbeat", self._send_heartbeat, now)
        if not self.enable:
            # gcs_when_disabled: the ground station hears the tag reports, the
            # autopilot never a setpoint
            self.guarded("ground-station message", self._send_gcs, now)
            return
        self._update_gate(now)
        self.guarded("setpoint", self._stream, now)
        self.guarded("mode request", self._mode_step, now)
        self.guarded("guided limits", self._limits_step, now)
        self.guarded("ground-station message", self._send_gcs, now)

    def on_fault(self, where, exc, now):
        self.stats["send_errors"] += 1
        if where == "setpoint" and now is not None and self.enable and (
                self.state == "engaged" or self.autopilot == "px4"):
            self._send_setpoint(HOLD, now)        # itself guarded by StreamingThread.fault


def battery_report(msg):
    """{time_left_s, remaining_pct, voltage_v} of a BATTERY_STATUS (unknown: None), or
    None when a field is out of its range."""
    left, pct = int(msg.time_remaining), int(msg.battery_remaining)
    volts = int(msg.voltages[0]) if len(msg.voltages) else 65535
    if left < 0 or left > 86400 or pct < -1 or pct > 100:
        return None
    return {"time_left_s": float(left) if left > 0 else None,
            "remaining_pct": None if pct < 0 else float(pct),
            "voltage_v": None if volts in (0, 65535) else volts / 1000.0}


def _gcs_item(message):
    """("text", text, severity) or ("value", name, value) of a ground-station message."""
    if isinstance(message, str):
        message = {"text": message}
    if not isinstance(message, dict):
        raise MessageError(f"gcs: expected a string or a dict, got {type(message).__name__}")
    if "text" in message:
        text = message["text"]
        if not isinstance(text, str) or not text:
            raise MessageError("gcs: key 'text' must be a non-empty string")
        severity = message.get("severity", MAV_SEVERITY["info"])
        if isinstance(severity, str):
            severity = MAV_SEVERITY.get(severity.lower(), None)
        if isinstance(severity, bool) or not isinstance(severity, int) or not 0 <= severity <= 7:
            raise MessageError("gcs: key 'severity' must be 0..7 or a MAV_SEVERITY name")
        return ("text", text[:STATUSTEXT_LEN], int(severity))
    if "name" in message and "value" in message:
        name, value = message["name"], message["value"]
        if not isinstance(name, str) or not name:
            raise MessageError("gcs: key 'name' must be a non-empty string")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise MessageError("gcs: key 'value' must be a finite number")
        if abs(value) > 3.4e38:
            raise MessageError("gcs: key 'value' is beyond a float32")
        return ("value", name.encode("ascii", "replace")[:NAMED_VALUE_LEN], float(value))
    raise MessageError("gcs: give 'text' (STATUSTEXT) or 'name' and 'value' (NAMED_VALUE_FLOAT)")
