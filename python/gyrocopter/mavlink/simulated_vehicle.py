"""A simulated multirotor that speaks real MAVLink over UDP and behaves like an autopilot.

No ArduPilot or PX4 SITL can be installed on the project's machines, so this
is the closed-loop MAVLink peer for ``mavlink_commander`` (and a telemetry
source for ``mavlink_telemetry``): the kinematic ``MultirotorModel`` of
``sim/vehicle.py`` behind the subset of the autopilot protocol the project
uses (docs/field.md, "MAVLink facts" and "Flight safety"):

* SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED with velocity + yaw
  rate (type_mask 1479) or position + yaw rate (1528), followed only in
  GUIDED (ArduCopter) / OFFBOARD (PX4) while armed; other frames and masks
  are counted and ignored, as an autopilot would;
* COMMAND_LONG: MAV_CMD_DO_SET_MODE (PX4 OFFBOARD accepted only after >= 1 s
  of setpoints above 2 Hz), MAV_CMD_COMPONENT_ARM_DISARM,
  MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_NAV_TAKEOFF; each answered with a
  COMMAND_ACK (DENIED for a non-finite or out-of-range parameter);
* every field it uses is validated: a non-finite or absurd value is refused
  and counted (``stats``), never fatal (an exception in a handler is a
  counted fault of the streaming thread, which goes on);
* it obeys only frames addressed to its system id and sent by its own
  system (the companion computer) or ``gcs_system`` (ArduPilot's
  SYSID_ENFORCE behaviour); others are counted in ``stats["strangers"]``;
* setpoint loss: ArduCopter stops (zero velocity and yaw rate) after
  ``guided_timeout_s`` (GUID_TIMEOUT, 3 s) without setpoints; PX4 fails
  over from OFFBOARD to AUTO.LOITER after ``offboard_loss_s``
  (COM_OF_LOSS_T);
* a scripted pilot (``pilot``): mode switches at given times, heartbeat
  loss, link loss (all links or some);
* airframe limits (``max_speed``, ``max_accel``, ``max_yaw_rate_deg``) are
  parameters of the model, so a planner can be checked against them
  (mavlink.limits.planner_warnings);
* optional MAVLink 2 signing (``signing_key_file``): unsigned or wrongly
  signed frames are refused and counted;
* rehearsal with a ground station (docs/site.md, "The pre-flight check"):
  it answers PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET for the
  parameters of ``mavlink.params`` (``params`` overrides them),
  MAV_CMD_REQUEST_MESSAGE for AUTOPILOT_VERSION and HOME_POSITION, an empty
  mission and rally list (MISSION_COUNT 0), the fence list empty or, with
  ``fence``, one inclusion polygon served item by item (MISSION_REQUEST_INT ->
  MISSION_ITEM_INT), refuses MAVLink FTP with
  a NAK (so MAVProxy and QGroundControl fall back to the parameter protocol
  instead of timing out), sends GPS_RAW_INT (``gps_fix``) and a battery
  level in SYS_STATUS (``battery_pct``), and answers a new peer's first
  heartbeat at once so a ground station detects it without waiting;
  ``heartbeat=False`` imitates an autopilot whose heartbeat never arrives;
* sends HEARTBEAT and SYSTEM_TIME at 1 Hz, ATTITUDE, LOCAL_POSITION_NED and
  GLOBAL_POSITION_INT at ``telemetry_hz`` (mavlink.codec);
* has a battery (sim.vehicle.Battery, 1200 s of hover starting at ``battery_pct``, unless
  ``model_kwargs["battery"]`` gives another) that drains with flight time,
  speed and yaw rate, reported at 1 Hz in SYS_STATUS and
  BATTERY_STATUS (voltage, current, remaining %, time remaining);
* its clocks are an autopilot's (docs/field.md, "One clock"): ``time_boot_ms``
  from its start; SYSTEM_TIME's UTC is this computer's clock plus
  ``utc_offset_s`` (imitates a companion computer whose clock is that far
  off its GPS: UAV-RT reports 22 min in the field), or 0 without a GPS fix
  (``gps_time=False``); it answers TIMESYNC requests (tc1 = 0) as ArduPilot
  and PX4 do, with its boot time in ns and the request's ts1 (unless
  ``answer_timesync=False``, like an autopilot that does not).

Frames: the model is ENU; NED and geodetic telemetry come from
mavlink.codec (core.frames). Heading = MAVLink yaw (clockwise from north).
"""
from __future__ import annotations

import collections
import math
import time

from ..sim.vehicle import Battery, MultirotorModel
from .codec import TelemetryEncoder, position_from_ned, setpoint_from_ned
from .link import (BootClock, SigningPolicy, StreamingThread, bad_data_kind, import_mavutil,
                   open_connection)
from .modes import (CONTROL_MODES, PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD, PX4_SUB_AUTO_LOITER,
                    check_autopilot, custom_mode, is_control_mode, mode_name, px4_custom_mode)

TYPE_MASK_VELOCITY_YAW_RATE = 0x5C7   # 1479
TYPE_MASK_POSITION_YAW_RATE = 0x5F8   # 1528
MAX_TAKEOFF_ALT_M = 1000.0
MAV_CMD_DO_GUIDED_LIMITS = 222           # ArduPilot: limits on external (GUIDED) control
MAX_POSITION_M = 1e6                  # a position setpoint further than this is refused
LOG_LENGTH = 100_000                  # entries kept in each of the vehicle's logs
PILOT_ACTIONS = ("mode", "heartbeat_loss", "link_loss")
REHEARSAL_MESSAGES = ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET",
                      "MISSION_REQUEST_LIST", "FILE_TRANSFER_PROTOCOL", "MISSION_REQUEST_INT",
                      "MISSION_REQUEST")
FENCE_POLYGON_VERTEX_INCLUSION = 5001   # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
FTP_OP_NAK = 129
FTP_ERR_UNKNOWN_COMMAND = 7


class PilotEvent:
    """At ``time_s`` (s after the vehicle starts): switch to ``mode``, or lose
    heartbeats / the link (``links``: indices, None = all) for ``duration_s``."""

    __slots__ = ("time_s", "action", "mode", "duration_s", "links")

    def __init__(self, time_s, action, mode=None, duration_s=0.0, links=None):
        if action not in PILOT_ACTIONS:
            raise ValueError(f"pilot action must be one of {PILOT_ACTIONS}, got {action!r}")
        if not (isinstance(time_s, (int, float)) and math.isfinite(time_s) and time_s >= 0):
            raise ValueError(f"pilot event time must be a number >= 0 s, got {time_s!r}")
        if action == "mode" and not mode:
            raise ValueError("a pilot 'mode' event needs a mode name")
        if action != "mode" and not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"pilot {action}: duration must be > 0 s, got {duration_s!r}")
        self.time_s = float(time_s)
        self.action = action
        self.mode = None if mode is None else str(mode).upper()
        self.duration_s = float(duration_s)
        self.links = None if links is None else tuple(int(i) for i in links)

    @classmethod
    def parse(cls, text):
        """'T:MODE', 'T:heartbeat-loss:D' or 'T:link-loss:D[:i+j]' (the CLI's --pilot)."""
        parts = str(text).split(":")
        try:
            t = float(parts[0])
            if len(parts) == 2:
                return cls(t, "mode", mode=parts[1])
            action = parts[1].replace("-", "_")
            links = None if len(parts) < 4 else [int(i) for i in parts[3].split("+")]
            return cls(t, action, duration_s=float(parts[2]), links=links)
        except (IndexError, ValueError) as exc:
            raise ValueError(f"--pilot {text!r}: expected T:MODE, T:heartbeat-loss:SECONDS or "
                             f"T:link-loss:SECONDS[:LINK+LINK] ({exc})") from None


class MavlinkVehicle(StreamingThread):
    """Real-time kinematic multirotor behind MAVLink endpoints.

    Parameters
    ----------
    connections : pymavlink connection strings (e.g. ``udpin:127.0.0.1:14550``);
        commands are accepted on all, telemetry goes to all; loopback only
        unless ``allow_remote``
    autopilot : "ardupilot" | "px4" (mode numbers and setpoint-loss rules)
    x, y, z, yaw : initial ENU position (m) and heading (rad); the vehicle
        starts airborne and hovering there
    armed : start armed (the pilot has taken off)
    mode : start mode ("" = LOITER / POSCTL)
    origin : (lat_deg, lon_deg, alt_m) of the ENU origin, for GLOBAL_POSITION_INT
    step_hz : integration rate of the model (Hz)
    telemetry_hz : rate of ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT (Hz)
    guided_timeout_s : ArduCopter GUID_TIMEOUT (s)
    offboard_loss_s : PX4 COM_OF_LOSS_T (s)
    system_id : its MAVLink system id; gcs_system : the ground station's
    max_speed, max_accel, max_yaw_rate_deg : airframe limits of the model
    pilot : PilotEvent list (a scripted pilot)
    signing_key_file : MAVLink 2 signing passphrase file ("" = no signing)
    model_kwargs : extra MultirotorModel parameters (velocity_tau_s, ...)
    clock : monotonic clock (s); tests drive ``step`` with explicit times
    utc_offset_s : its GPS UTC minus this computer's clock (s)
    gps_time : False: SYSTEM_TIME carries time_unix_usec = 0 (no GPS time yet)
    answer_timesync : answer TIMESYNC requests
    host_clock : callable(now) -> this computer's UNIX time at vehicle time
        ``now`` (default: the wall clock read at open, advanced with ``clock``)
    params : {NAME: value} over the parameters of ``mavlink.params.DEFAULTS``
    gps_fix : GPS_RAW_INT fix_type (0-1 no fix, 2 2D, 3 3D, ...)
    battery_pct : SYS_STATUS battery_remaining (%, 0-100)
    heartbeat : False: send no HEARTBEAT at all (a check must fail)
    fence : the uploaded polygon fence, [(lat_deg, lon_deg), ...] (one inclusion
        polygon, served as the fence mission list); None: no fence
    refuse_guided_limits : answer MAV_CMD_DO_GUIDED_LIMITS with UNSUPPORTED, as
        ArduCopter does outside a mission (docs/field.md "Autopilot backstops");
        otherwise an ArduPilot vehicle accepts and keeps them (``guided_limits``),
        a PX4 one refuses them (UNSUPPORTED) always
    """

    def __init__(self, connections=("udpin:127.0.0.1:14550",), autopilot="ardupilot",
                 x=0.0, y=0.0, z=30.0, yaw=0.0, armed=True, mode="",
                 origin=(-34.4400, 148.7200, 450.0), step_hz=50.0, telemetry_hz=10.0,
                 guided_timeout_s=3.0, offboard_loss_s=1.0, system_id=1, gcs_system=255,
                 max_speed=15.0, max_accel=4.0, max_yaw_rate_deg=200.0, pilot=(),
                 allow_remote=False, signing_key_file="", model_kwargs=None, clock=None,
                 log=None, utc_offset_s=0.0, gps_time=True, answer_timesync=True,
                 host_clock=None, params=None, gps_fix=3, battery_pct=100.0, heartbeat=True,
                 fence=None, refuse_guided_limits=False):
        check_autopilot(autopilot)
        if isinstance(connections, str):
            connections = (connections,)
        if not connections:
            raise ValueError("connections: give at least one MAVLink connection string")
        for name, value in (("step_hz", step_hz), ("telemetry_hz", telemetry_hz),
                            ("guided_timeout_s", guided_timeout_s),
                            ("offboard_loss_s", offboard_loss_s)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        for name, value in (("x", x), ("y", y), ("z", z), ("yaw", yaw)):
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if not (isinstance(utc_offset_s, (int, float)) and math.isfinite(utc_offset_s)
                and abs(utc_offset_s) < 1e9):
            raise ValueError(f"utc_offset_s must be a finite number of seconds, got {utc_offset_s!r}")
        super().__init__("mavlink-vehicle", 1.0 / float(step_hz), clock=clock, log=log)
        self.utc_offset_s = float(utc_offset_s)
        self.gps_time = bool(gps_time)
        self.answer_timesync = bool(answer_timesync)
        self.host_clock = host_clock
        self._pilot_queue = collections.deque()   # events from pilot_now (any thread)
        self.mavutil = import_mavutil()
        self.mavlink = self.mavutil.mavlink
        self.connections = tuple(connections)
        self.allow_remote = bool(allow_remote)
        self.signing_key_file = str(signing_key_file or "")
        self.system_id = int(system_id)
        self.gcs_system = int(gcs_system)
        self.autopilot = autopilot
        kwargs = dict(model_kwargs or {})
        kwargs.update(max_speed=max_speed, max_accel=max_accel, max_yaw_rate_deg=max_yaw_rate_deg)
        own_battery = "battery" not in kwargs
        kwargs.setdefault("battery", Battery())
        self.model = MultirotorModel(x=x, y=y, z=z, yaw=yaw, **kwargs)
        self.origin = tuple(float(v) for v in origin)
        self.step_s = 1.0 / float(step_hz)
        self.telemetry_period_s = 1.0 / float(telemetry_hz)
        self.guided_timeout_s = float(guided_timeout_s)
        self.offboard_loss_s = float(offboard_loss_s)
        self.armed = bool(armed)
        self.custom_mode = custom_mode(autopilot, mode or
                                       ("LOITER" if autopilot == "ardupilot" else "POSCTL"))
        self.pilot = sorted((e if isinstance(e, PilotEvent) else PilotEvent(*e) for e in pilot),
                            key=lambda e: e.time_s)
        self.links = []
        self.signing = None
        self.stats = {"setpoints": 0, "setpoints_ignored": 0, "setpoints_refused": 0,
                      "commands": 0, "commands_refused": 0, "strangers": 0, "bad_data": 0,
                      "unsigned": 0, "bad_signature": 0, "statustext": 0, "pilot_events": 0,
                      "timesync": 0}
        self.last_setpoint = None          # (vx, vy, vz, yaw_rate) ENU, as followed
        log_of = lambda: collections.deque(maxlen=LOG_LENGTH)  # noqa: E731
        self.setpoint_log = log_of()       # (time, sender (sys, comp), ENU tuple, followed)
        self.mode_log = log_of()           # (time, custom_mode, why)
        self.statustexts = log_of()        # (time, sender, severity, text)
        self.commands_log = log_of()       # (time, sender, command, result)
        self.received = collections.Counter()   # (type, system, component) of decoded frames
        self.peers = {}                    # (system, component) -> (MAV_TYPE, MAV_AUTOPILOT)
        self._setpoint_times = []          # times of recent setpoints (PX4 rule)
        self._last_setpoint_time = None
        self._position_target = None       # ENU (x, y, z) for position setpoints
        self.encoder = TelemetryEncoder(self.origin)
        self._boot = None
        self._times = None
        self._pilot_next = 0
        self._heartbeat_loss_until = None
        self._link_loss = []               # (until, link indices or None)
        self._init_rehearsal(params, gps_fix, battery_pct, heartbeat)
        if own_battery:                  # the default battery starts at battery_pct
            b = self.model.battery
            b.remaining_s = b.capacity_s * self.battery_pct / 100.0
        self.fence = self._check_fence(fence)
        self.refuse_guided_limits = bool(refuse_guided_limits)
        self.guided_limits = None          # (timeout_s, alt_min_m, alt_max_m, horiz_max_m) taken

    # -- modes -----------------------------------------------------------
    @property
    def in_control_mode(self):
        """True in GUIDED (ArduCopter) / OFFBOARD (PX4): setpoints are followed."""
        return is_control_mode(self.autopilot, self.custom_mode)

    @property
    def mode(self):
        return mode_name(self.autopilot, self.custom_mode)

    def _switch(self, word, now, why):
        if word != self.custom_mode:
            self.custom_mode = word
            self.mode_log.append((now, word, why))
            if not self.in_control_mode:
                self._stop_motion()

    # -- incoming ----------------------------------------------------------
    def _obeys(self, msg):
        """Addressed to this vehicle (or broadcast, target 0, as ArduPilot and PX4
        accept: a ground station sends so before it has seen a heartbeat) and
        sent by its own system or the ground station."""
        sender = msg.get_srcSystem()
        ok = (int(getattr(msg, "target_system", -1)) in (0, self.system_id)
              and sender in (self.system_id, self.gcs_system))
        if not ok:
            self.stats["strangers"] += 1
        return ok

    def _handle(self, link, msg, now):
        kind = msg.get_type()
        if kind == "BAD_DATA":
            if bad_data_kind(msg) == "garbled":
                self.stats["bad_data"] += 1
            return
        self.received[(kind, msg.get_srcSystem(), msg.get_srcComponent())] += 1
        if kind == "HEARTBEAT":
            peer = (msg.get_srcSystem(), msg.get_srcComponent())
            new_peer = peer not in self.peers
            self.peers[peer] = (int(msg.type), int(msg.autopilot))
            if new_peer and self._boot is not None:
                self._greet(link, now)
        elif kind in REHEARSAL_MESSAGES:
            if self._obeys(msg):
                self._on_rehearsal(link, msg, kind, now)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if self._obeys(msg):
                self._on_setpoint(msg, now)
        elif kind == "COMMAND_LONG":
            if self._obeys(msg):
                self._on_command(link, msg, now)
        elif kind == "TIMESYNC":
            self._on_timesync(link, msg, now)
        elif kind == "STATUSTEXT":
            text = msg.text.decode("ascii", "replace") if isinstance(msg.text, bytes) else str(msg.text)
            self.statustexts.append((now, (msg.get_srcSystem(), msg.get_srcComponent()),
                                     int(msg.severity), text))
            self.stats["statustext"] += 1

    def _on_setpoint(self, msg, now):
        mask = int(msg.type_mask) & 0xFFF
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.coordinate_frame != self.mavlink.MAV_FRAME_LOCAL_NED or \
                mask not in (TYPE_MASK_VELOCITY_YAW_RATE, TYPE_MASK_POSITION_YAW_RATE):
            self.stats["setpoints_ignored"] += 1
            return
        used = ((msg.vx, msg.vy, msg.vz) if mask == TYPE_MASK_VELOCITY_YAW_RATE
                else (msg.x, msg.y, msg.z)) + (msg.yaw_rate,)
        if not all(math.isfinite(v) for v in used) or (
                mask == TYPE_MASK_POSITION_YAW_RATE and max(abs(v) for v in used[:3]) > MAX_POSITION_M):
            self.stats["setpoints_refused"] += 1
            return
        self.stats["setpoints"] += 1
        self._setpoint_times = [t for t in self._setpoint_times if now - t <= 1.0] + [now]
        self._last_setpoint_time = now
        followed = self.in_control_mode and self.armed
        if mask == TYPE_MASK_VELOCITY_YAW_RATE:
            enu = setpoint_from_ned(msg.vx, msg.vy, msg.vz, msg.yaw_rate)
        else:
            enu = position_from_ned(msg.x, msg.y, msg.z) + (float(msg.yaw_rate),)
        self.setpoint_log.append((now, sender, enu, followed))
        if not followed:
            return
        if mask == TYPE_MASK_VELOCITY_YAW_RATE:
            self._position_target = None
            self.last_setpoint = enu
        else:
            self._position_target = enu[:3]
            self.last_setpoint = (0.0, 0.0, 0.0, enu[3])

    def _on_timesync(self, link, msg, now):
        # a request (tc1 = 0) is answered with our boot time in ns and its ts1,
        # whoever sends it (as ArduPilot and PX4 do); answers are not ours to use
        if not self.answer_timesync or int(msg.tc1) != 0:
            return
        self.stats["timesync"] += 1
        link.mav.timesync_send(int(round(self._boot.seconds(now) * 1e9)), int(msg.ts1))

    def _on_command(self, link, msg, now):
        m = self.mavlink
        self.stats["commands"] += 1
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        result = m.MAV_RESULT_ACCEPTED
        if msg.command == m.MAV_CMD_DO_SET_MODE:
            if not all(math.isfinite(p) for p in params[:3]) or not 0 <= params[1] <= 255 \
                    or not 0 <= params[2] <= 255:
                result = m.MAV_RESULT_DENIED
            else:
                result = self._set_mode(int(round(params[1])), int(round(params[2])), now)
        elif msg.command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            if params[0] not in (0.0, 1.0):
                result = m.MAV_RESULT_DENIED
            else:
                self.armed = params[0] == 1.0
                if not self.armed:
                    self._stop_motion()
        elif msg.command == m.MAV_CMD_NAV_TAKEOFF:
            alt = params[6]
            if not (self.armed and self.in_control_mode):
                result = m.MAV_RESULT_DENIED
            elif not (math.isfinite(alt) and 0.0 < alt <= MAX_TAKEOFF_ALT_M):
                result = m.MAV_RESULT_DENIED
            else:
                self._position_target = (self.model.x, self.model.y, float(alt))
        elif msg.command == MAV_CMD_DO_GUIDED_LIMITS:
            if self.autopilot != "ardupilot" or self.refuse_guided_limits:
                result = m.MAV_RESULT_UNSUPPORTED
            elif not all(math.isfinite(p) and p >= 0.0 for p in params[:4]):
                result = m.MAV_RESULT_DENIED
            else:
                self.guided_limits = tuple(float(p) for p in params[:4])
        elif msg.command in (m.MAV_CMD_REQUEST_MESSAGE, m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            result = self._on_request_message(link, msg.command, params[0], now)
        elif msg.command == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not (math.isfinite(params[0]) and math.isfinite(params[1])):
                result = m.MAV_RESULT_DENIED
            elif int(params[0]) in (m.MAVLINK_MSG_ID_ATTITUDE, m.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                    m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT) and params[1] > 0:
                self.telemetry_period_s = min(max(params[1] * 1e-6, 0.005), 10.0)
        else:
            result = m.MAV_RESULT_UNSUPPORTED
        if result != m.MAV_RESULT_ACCEPTED:
            self.stats["commands_refused"] += 1
        self.commands_log.append((now, (msg.get_srcSystem(), msg.get_srcComponent()),
                                  int(msg.command), int(result)))
        link.mav.command_ack_send(msg.command, result)

    def _set_mode(self, main_mode, sub_mode, now):
        m = self.mavlink
        if self.autopilot == "ardupilot":
            if mode_name("ardupilot", main_mode).startswith("mode "):
                return m.MAV_RESULT_DENIED               # no such mode
            self._switch(main_mode, now, "DO_SET_MODE")
            return m.MAV_RESULT_ACCEPTED
        if main_mode == PX4_MAIN_OFFBOARD and not self._offboard_stream_ok(now):
            return m.MAV_RESULT_DENIED
        word = px4_custom_mode(main_mode, sub_mode)
        if mode_name("px4", word).startswith("mode "):
            return m.MAV_RESULT_DENIED
        self._switch(word, now, "DO_SET_MODE")
        return m.MAV_RESULT_ACCEPTED

    def _offboard_stream_ok(self, now):
        # PX4 refuses OFFBOARD unless setpoints have streamed above 2 Hz for the last second
        recent = [t for t in self._setpoint_times if now - t <= 1.0]
        return len(recent) >= 3 and now - recent[0] >= 0.5

    def _stop_motion(self):
        self.last_setpoint = (0.0, 0.0, 0.0, 0.0)
        self._position_target = None

    def _check_setpoint_loss(self, now):
        if not self.in_control_mode or self._last_setpoint_time is None:
            return
        silent = now - self._last_setpoint_time
        if self.autopilot == "ardupilot" and silent > self.guided_timeout_s:
            self._stop_motion()
        elif self.autopilot == "px4" and silent > self.offboard_loss_s:
            self._switch(px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER), now,
                         "offboard loss")

    # -- the pilot ------------------------------------------------------------
    def pilot_now(self, mode):
        """The pilot switches to ``mode`` at the next step (from any thread)."""
        custom_mode(self.autopilot, mode)        # validates the name
        self._pilot_queue.append(str(mode).upper())

    def _run_pilot(self, now):
        while self._pilot_queue:
            word = custom_mode(self.autopilot, self._pilot_queue.popleft())
            self.stats["pilot_events"] += 1
            if (self.autopilot == "px4" and is_control_mode("px4", word)
                    and not self._offboard_stream_ok(now)):
                self.log("warn", "pilot: PX4 refuses OFFBOARD without a setpoint stream")
                continue
            self._switch(word, now, "pilot")
        elapsed = self._boot.seconds(now)
        while self._pilot_next < len(self.pilot) and self.pilot[self._pilot_next].time_s <= elapsed:
            event = self.pilot[self._pilot_next]
            self._pilot_next += 1
            self.stats["pilot_events"] += 1
            if event.action == "mode":
                word = custom_mode(self.autopilot, event.mode)
                if (self.autopilot == "px4" and is_control_mode("px4", word)
                        and not self._offboard_stream_ok(now)):
                    self.log("warn", "pilot: PX4 refuses OFFBOARD without a setpoint stream")
                    continue
                self._switch(word, now, "pilot")
            elif event.action == "heartbeat_loss":
                self._heartbeat_loss_until = now + event.duration_s
            else:
                self._link_loss.append((now + event.duration_s, event.links))

    def _link_down(self, index, now):
        self._link_loss = [(until, links) for until, links in self._link_loss if now < until]
        return any(links is None or index in links for _, links in self._link_loss)

    # -- dynamics ----------------------------------------------------------
    def _command_model(self):
        sp = self.last_setpoint if (self.armed and self.in_control_mode) else None
        if sp is None:
            sp = (0.0, 0.0, 0.0, 0.0)
        vx, vy, vz, yaw_rate = sp
        if self._position_target is not None:
            # position setpoint: proportional approach, the model clips the speed
            gain = 0.5
            tx, ty, tz = self._position_target
            vx, vy, vz = gain * (tx - self.model.x), gain * (ty - self.model.y), gain * (tz - self.model.z)
        self.model.command(vx, vy, vz, yaw_rate)

    # -- outgoing ----------------------------------------------------------
    def _heartbeat(self, link, now):
        m = self.mavlink
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        ap = m.MAV_AUTOPILOT_ARDUPILOTMEGA if self.autopilot == "ardupilot" else m.MAV_AUTOPILOT_PX4
        status = m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY
        link.mav.heartbeat_send(m.MAV_TYPE_QUADROTOR, ap, base, self.custom_mode, status)
        link.mav.system_time_send(self._utc_us(now), self._boot.ms(now))

    # -- battery (SYS_STATUS, BATTERY_STATUS; issue 22) ------------------------
    def _battery_fields(self):
        """(voltage mV, current cA, remaining %, consumed mAh, time remaining s) or None."""
        b = self.model.battery
        if b is None:
            return None
        speed = math.hypot(self.model.vx, self.model.vy)
        return (int(round(b.voltage_v * 1000.0)), int(round(b.current_a * 100.0)),
                int(round(100.0 * b.fraction)), int(round(b.consumed_as / 3.6)),
                int(b.time_left_s(speed, self.model.yaw_rate)))

    def _battery_status(self, link):
        fields = self._battery_fields()
        if fields is None:
            return
        m = self.mavlink
        mv, ca, pct, mah, left = fields
        state = (m.MAV_BATTERY_CHARGE_STATE_OK if pct > 30 else m.MAV_BATTERY_CHARGE_STATE_LOW
                 if pct > 15 else m.MAV_BATTERY_CHARGE_STATE_CRITICAL)
        cells = [min(mv, 65534)] + [65535] * 9        # the pack's voltage; no cell voltages
        link.mav.battery_status_send(0, m.MAV_BATTERY_FUNCTION_ALL, m.MAV_BATTERY_TYPE_LIPO,
                                     32767, cells, ca, mah, -1, pct, left, state)

    def _utc_us(self, now):
        """SYSTEM_TIME time_unix_usec: its GPS time (this computer's clock plus
        utc_offset_s), 0 without GPS time."""
        if not self.gps_time:
            return 0
        host = (self.host_clock(now) if self.host_clock is not None
                else self._unix0 + self._boot.seconds(now))
        return int(round((host + self.utc_offset_s) * 1e6))

    def _telemetry_messages(self, now):
        mdl = self.model
        # the attitude the simulated radio sees: the scenario's lean, else level
        pose = mdl.pose()
        roll, pitch = pose.get("roll", 0.0), pose.get("pitch", 0.0)
        fields = self.encoder.fields(self._boot.ms(now), mdl.x, mdl.y, mdl.z, mdl.yaw, mdl.vx,
                                     mdl.vy, mdl.vz, mdl.yaw_rate, roll, pitch)
        return self.encoder.messages(fields)

    def _peer_known(self, link):
        # a udpin endpoint answers every peer that has sent it something
        # (pymavlink keeps them in ``clients``); before that it cannot send
        if getattr(link, "udp_server", False):
            return bool(getattr(link, "clients", None) or getattr(link, "last_address", None))
        return True

    # -- rehearsal: parameters, mission list, FTP, version, GPS, battery ---
    def _init_rehearsal(self, params, gps_fix, battery_pct, heartbeat):
        from .params import DEFAULTS, PARAM_TYPE_REAL32
        table = {name: [float(v), t] for name, (v, t) in DEFAULTS[self.autopilot].items()}
        for name, value in dict(params or {}).items():
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"params: {name} must be a finite number, got {value!r}")
            key = str(name).upper()
            table.setdefault(key, [value, PARAM_TYPE_REAL32])[0] = value
        if self.autopilot == "ardupilot" and "GUID_TIMEOUT" in table:
            self.guided_timeout_s = max(0.1, table["GUID_TIMEOUT"][0])
        self.params = table
        self._param_names = sorted(table)
        if not (isinstance(gps_fix, int) and 0 <= gps_fix <= 8):
            raise ValueError(f"gps_fix must be a GPS_FIX_TYPE 0..8, got {gps_fix!r}")
        if not (isinstance(battery_pct, (int, float)) and 0.0 <= battery_pct <= 100.0):
            raise ValueError(f"battery_pct must be 0..100 %, got {battery_pct!r}")
        self.gps_fix = int(gps_fix)
        self.battery_pct = float(battery_pct)
        self.send_heartbeat = bool(heartbeat)
        for key in ("params_sent", "params_set", "params_unknown", "missions", "ftp_refused",
                    "versions"):
            self.stats[key] = 0

    def _greet(self, link, now):
        # a ground station (MAVProxy, QGroundControl) detects the vehicle by its
        # heartbeat: answer a new peer's first one at once, so a command typed
        # right after connecting ("mode GUIDED") finds the vehicle known
        if self.send_heartbeat and (self._heartbeat_loss_until is None
                                    or now >= self._heartbeat_loss_until):
            self._heartbeat(link, now)

    def _on_rehearsal(self, link, msg, kind, now):
        if kind == "PARAM_REQUEST_LIST":
            for index in range(len(self._param_names)):
                self._send_param(link, index)
        elif kind == "PARAM_REQUEST_READ":
            self._on_param_read(link, msg)
        elif kind == "PARAM_SET":
            self._on_param_set(link, msg)
        elif kind == "MISSION_REQUEST_LIST":
            # no mission or rally points stored: an empty list of the asked type; the
            # fence's vertices when one was given
            self.stats["missions"] += 1
            mtype = int(getattr(msg, "mission_type", 0))
            n = len(self.fence) if mtype == self.mavlink.MAV_MISSION_TYPE_FENCE else 0
            link.mav.mission_count_send(msg.get_srcSystem(), msg.get_srcComponent(), n, mtype)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._send_fence_item(link, msg)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self._refuse_ftp(link, msg)

    @staticmethod
    def _check_fence(fence):
        if fence is None:
            return []
        points = [(float(lat), float(lon)) for lat, lon in fence]
        if len(points) < 3 or not all(math.isfinite(a) and math.isfinite(b) and abs(a) <= 90
                                      and abs(b) <= 180 for a, b in points):
            raise ValueError("fence: at least 3 finite (lat_deg, lon_deg) vertices")
        return points

    def _send_fence_item(self, link, msg):
        """One vertex of the fence (MISSION_ITEM_INT, an inclusion polygon's vertex:
        param1 = its vertex count); a request beyond the list is not answered."""
        m = self.mavlink
        seq = int(msg.seq)
        if int(getattr(msg, "mission_type", 0)) != m.MAV_MISSION_TYPE_FENCE \
                or not 0 <= seq < len(self.fence):
            return
        lat, lon = self.fence[seq]
        link.mav.mission_item_int_send(
            msg.get_srcSystem(), msg.get_srcComponent(), seq, m.MAV_FRAME_GLOBAL,
            FENCE_POLYGON_VERTEX_INCLUSION, 0, 1, float(len(self.fence)), 0.0, 0.0, 0.0,
            int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0, m.MAV_MISSION_TYPE_FENCE)

    def _param_id(self, msg):
        from .params import param_name
        return param_name(msg.param_id).upper()

    def _send_param(self, link, index):
        name = self._param_names[index]
        value, ptype = self.params[name]
        self.stats["params_sent"] += 1
        link.mav.param_value_send(name.encode("ascii"), value, ptype, len(self._param_names),
                                  index)

    def _on_param_read(self, link, msg):
        index = int(msg.param_index)
        if index < 0:
            name = self._param_id(msg)
            index = self._param_names.index(name) if name in self.params else -1
        if 0 <= index < len(self._param_names):
            self._send_param(link, index)
        else:                          # an autopilot does not answer an unknown name
            self.stats["params_unknown"] += 1

    def _on_param_set(self, link, msg):
        name = self._param_id(msg)
        value = float(msg.param_value)
        if name not in self.params:
            self.stats["params_unknown"] += 1
            return
        if not math.isfinite(value):
            self.stats["bad_data"] += 1
            self._send_param(link, self._param_names.index(name))   # unchanged value
            return
        self.params[name][0] = value
        if name == "GUID_TIMEOUT" and self.autopilot == "ardupilot":
            self.guided_timeout_s = max(0.1, value)
        self.stats["params_set"] += 1
        self._send_param(link, self._param_names.index(name))

    def _refuse_ftp(self, link, msg):
        # MAVLink FTP header: seq u16, session, opcode, size, req_opcode,
        # burst_complete, padding, offset u32; a NAK (129) with one data byte,
        # the error (7 UnknownCommand), answers seq + 1: clients give up at once
        payload = bytes(msg.payload)
        if len(payload) < 12:
            self.stats["bad_data"] += 1
            return
        seq = payload[0] | (payload[1] << 8)
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2] = payload[2]                 # session
        reply[3] = FTP_OP_NAK
        reply[4] = 1                          # size of the data: the error code
        reply[5] = payload[3]                 # the refused request's opcode
        reply[12] = FTP_ERR_UNKNOWN_COMMAND
        self.stats["ftp_refused"] += 1
        link.mav.file_transfer_protocol_send(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                             list(reply))

    def _on_request_message(self, link, command, message_id, now):
        m = self.mavlink
        if command == m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            message_id = m.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        if not math.isfinite(message_id):
            return m.MAV_RESULT_DENIED
        message_id = int(message_id)
        if message_id == m.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._autopilot_version(link)
        elif message_id == m.MAVLINK_MSG_ID_HOME_POSITION:
            lat, lon, alt = self.origin
            link.mav.home_position_send(int(round(lat * 1e7)), int(round(lon * 1e7)),
                                        int(round(alt * 1000.0)), 0.0, 0.0, 0.0,
                                        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)
        elif message_id == m.MAVLINK_MSG_ID_GPS_RAW_INT:
            self._gps_raw(link, now)
        else:
            return m.MAV_RESULT_UNSUPPORTED
        return m.MAV_RESULT_ACCEPTED

    def _autopilot_version(self, link):
        m = self.mavlink
        # no FTP capability advertised: ground stations use the parameter protocol
        caps = (m.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | m.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
        version = (4 << 24) | (5 << 16) | (0 << 8) | 255     # 4.5.0 official (FIRMWARE_VERSION_TYPE)
        self.stats["versions"] += 1
        link.mav.autopilot_version_send(caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                        0, 0, self.system_id)

    def _gps_raw(self, link, now):
        mdl = self.model
        f = self.encoder.fields(self._boot.ms(now), mdl.x, mdl.y, mdl.z, mdl.yaw, mdl.vx,
                                mdl.vy, mdl.vz, mdl.yaw_rate)
        fixed = self.gps_fix >= 2
        link.mav.gps_raw_int_send(int(self._boot.seconds(now) * 1e6), self.gps_fix,
                                  int(f["lat"]) if fixed else 0, int(f["lon"]) if fixed else 0,
                                  int(f["alt"]) if fixed else 0, 80 if fixed else 9999,
                                  120 if fixed else 9999, 65535, 65535, 12 if fixed else 0)

    def _battery_message(self, link):
        # the battery model (sim.vehicle.Battery, starting at battery_pct) in SYS_STATUS,
        # and its BATTERY_STATUS (_battery_status)
        m = self.mavlink
        sensors = m.MAV_SYS_STATUS_SENSOR_GPS | m.MAV_SYS_STATUS_SENSOR_BATTERY
        if self.params.get("FENCE_ENABLE", [0])[0] == 1 or self.params.get("GF_ACTION", [0])[0]:
            sensors |= m.MAV_SYS_STATUS_GEOFENCE       # present, enabled and not breached
        fields = self._battery_fields()
        mv, ca, pct = (22800, -1, int(round(self.battery_pct))) if fields is None else fields[:3]
        link.mav.sys_status_send(sensors, sensors, sensors, 0, mv, ca, pct, 0, 0, 0, 0, 0, 0)
        self._battery_status(link)

    def _status_messages(self, link, now):
        """What an autopilot streams at 1 Hz besides its heartbeat (GPS, battery)."""
        self._gps_raw(link, now)
        self._battery_message(link)

    # -- main loop -----------------------------------------------------------
    def open(self):
        """Open the links (once: opened already, it does nothing; ``close`` undoes it)."""
        if self.links:
            return
        self.signing = SigningPolicy.from_file(self.signing_key_file, self.log)
        links = []
        try:
            for c in self.connections:
                links.append(open_connection(c, self.system_id, 1, allow_remote=self.allow_remote,
                                             signing=self.signing, name="--listen"))
        except Exception:
            for link in links:
                link.close()
            raise
        self.links = links
        self._boot = BootClock(self.clock)
        self._unix0 = time.time()
        self._times = None
        self._pilot_next = 0

    def close(self):
        for link in self.links:
            try:
                link.close()
            except OSError:
                pass
        self.links = []

    def poll(self, now):
        for index, link in enumerate(self.links):
            down = self._link_down(index, now)
            for _ in range(200):
                msg = link.recv_match(blocking=False)
                if msg is None:
                    break
                if not down:
                    self.guarded("message", lambda t, lk=link, mg=msg: self._handle(lk, mg, t), now)
        if self.signing is not None:
            self.stats["unsigned"] = self.signing.counts["unsigned"]
            self.stats["bad_signature"] = self.signing.counts["bad_signature"]

    def tick(self, now):
        if self._times is None:
            self._times = {"telemetry": now, "heartbeat": now, "last": now}
        times = self._times
        self._run_pilot(now)
        self._check_setpoint_loss(now)
        self._command_model()
        self.model.step(max(0.0, now - times["last"]))
        times["last"] = now
        if now >= times["heartbeat"]:
            times["heartbeat"] = max(times["heartbeat"] + 1.0, now - 1.0)
            for i, link in enumerate(self.links):
                if self._peer_known(link) and not self._link_down(i, now):
                    if self.send_heartbeat and (self._heartbeat_loss_until is None
                                                or now >= self._heartbeat_loss_until):
                        self._heartbeat(link, now)
                    self._status_messages(link, now)
        if now >= times["telemetry"]:
            times["telemetry"] = max(times["telemetry"] + self.telemetry_period_s, now - 1.0)
            messages = self._telemetry_messages(now)
            for i, link in enumerate(self.links):
                if self._peer_known(link) and not self._link_down(i, now):
                    for msg in messages:
                        link.mav.send(msg)

    def run(self, duration_s=None):
        """Serve in the calling thread until ``stop()`` or ``duration_s`` (wall s)."""
        self.serve(duration_s)

    def summary(self):
        """Final pose, counters and mode (what ``gyrocopter vehicle --json`` prints)."""
        pose = self.model.pose()
        return {"pose": {k: float(v) for k, v in pose.items()}, "stats": dict(self.stats),
                "custom_mode": self.custom_mode, "mode": self.mode, "armed": self.armed,
                "faults": self.faults,
                "control_mode": CONTROL_MODES[self.autopilot],
                "guided_limits": (None if self.guided_limits is None
                                  else dict(zip(("timeout_s", "alt_min_m", "alt_max_m",
                                                 "horiz_max_m"), self.guided_limits)))}
