"""Read, before take-off, what the pre-flight check needs from the autopilot.

``read_autopilot`` opens one link (loopback unless told otherwise, optional
signing), heartbeats as a companion component (193: the commander is 191,
the telemetry 192), and collects, within ``timeout_s``: the heartbeat (mode,
armed, autopilot), GPS_RAW_INT (fix type, satellites), SYS_STATUS (battery
remaining), the named parameters read one by one with PARAM_REQUEST_READ
(retried), HOME_POSITION (MAV_CMD_REQUEST_MESSAGE) and the fence items
(MISSION_REQUEST_LIST, mission type FENCE, then each item with
MISSION_REQUEST_INT, retried, and a MISSION_ACK: the download protocol). It only asks: it sends
no command that changes the vehicle (no mode, no arming, no parameter set).
Only messages from ``target_system`` / component 1 count; each received
value is checked for range before it is kept (docs/architecture.md,
"Conventions").
"""
from __future__ import annotations

import math
import time

from .link import import_mavutil, open_connection
from .modes import mode_name
from .params import param_name

CHECK_COMPONENT = 193            # MAV_COMP_ID_ONBOARD_COMPUTER3
PARAM_TRIES = 3
PARAM_WAIT_S = 0.4
MAX_FENCE_ITEMS = 250            # more than any ground station uploads for one site
FENCE_ITEM_TRIES = 3


class AutopilotReader:
    """One link to the autopilot; ``read(names)`` -> observations dict."""

    def __init__(self, connection, target_system=1, autopilot="ardupilot", allow_remote=False,
                 signing_key_file="", clock=time.monotonic):
        self.mavutil = import_mavutil()
        self.m = self.mavutil.mavlink
        self.target_system = int(target_system)
        self.autopilot = autopilot
        self.clock = clock
        signing = None
        if signing_key_file:
            from .link import SigningPolicy
            signing = SigningPolicy.from_file(signing_key_file)
        self.link = open_connection(connection, self.target_system, CHECK_COMPONENT,
                                    allow_remote=allow_remote, signing=signing,
                                    name="mavlink.telemetry_link")
        self.obs = {"connection": connection, "heartbeat": None, "gps": None, "battery_pct": None, "params": {},
                    "home": None, "fence_items": None, "fence": {}, "ignored": 0}
        self._last_hb_sent = -1e9

    def close(self):
        try:
            self.link.close()
        except OSError:
            pass

    def _hello(self):
        now = self.clock()
        if now - self._last_hb_sent >= 1.0:
            self._last_hb_sent = now
            self.link.mav.heartbeat_send(self.m.MAV_TYPE_ONBOARD_CONTROLLER,
                                         self.m.MAV_AUTOPILOT_INVALID, 0, 0,
                                         self.m.MAV_STATE_ACTIVE)

    def _take(self, msg):
        kind = msg.get_type()
        if msg.get_srcSystem() != self.target_system or msg.get_srcComponent() != 1:
            self.obs["ignored"] += 1
            return
        if kind == "HEARTBEAT":
            if int(msg.type) in (self.m.MAV_TYPE_GCS, self.m.MAV_TYPE_ONBOARD_CONTROLLER):
                return
            ap = "px4" if int(msg.autopilot) == self.m.MAV_AUTOPILOT_PX4 else "ardupilot"
            self.obs["heartbeat"] = {
                "autopilot": ap, "custom_mode": int(msg.custom_mode),
                "mode": mode_name(ap, int(msg.custom_mode)),
                "armed": bool(int(msg.base_mode) & self.m.MAV_MODE_FLAG_SAFETY_ARMED),
                "time": self.clock()}
        elif kind == "GPS_RAW_INT":
            if 0 <= int(msg.fix_type) <= 8:
                self.obs["gps"] = {"fix_type": int(msg.fix_type),
                                   "satellites": int(msg.satellites_visible)}
        elif kind == "SYS_STATUS":
            pct = int(msg.battery_remaining)
            self.obs["battery_pct"] = float(pct) if 0 <= pct <= 100 else None
        elif kind == "PARAM_VALUE":
            value = float(msg.param_value)
            if math.isfinite(value):
                self.obs["params"][param_name(msg.param_id)] = value
        elif kind == "HOME_POSITION":
            lat, lon = msg.latitude * 1e-7, msg.longitude * 1e-7
            if -90 <= lat <= 90 and -180 <= lon <= 180:
                self.obs["home"] = (lat, lon, msg.altitude * 1e-3)
        elif kind == "MISSION_COUNT":
            if int(getattr(msg, "mission_type", 0)) == self.m.MAV_MISSION_TYPE_FENCE:
                self.obs["fence_items"] = int(msg.count)
        elif kind == "MISSION_ITEM_INT":
            if int(getattr(msg, "mission_type", 0)) == self.m.MAV_MISSION_TYPE_FENCE:
                lat, lon, p1 = msg.x * 1e-7, msg.y * 1e-7, float(msg.param1)
                if -90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(p1):
                    self.obs["fence"][int(msg.seq)] = {"seq": int(msg.seq),
                                                       "command": int(msg.command),
                                                       "param1": p1, "lat": lat, "lon": lon}

    def pump(self, seconds):
        end = self.clock() + seconds
        while True:
            self._hello()
            msg = self.link.recv_match(blocking=True, timeout=0.05)
            if msg is not None and msg.get_type() != "BAD_DATA":
                self._take(msg)
            if self.clock() >= end:
                return

    def wait_for(self, predicate, seconds):
        end = self.clock() + seconds
        while self.clock() < end:
            if predicate():
                return True
            self.pump(0.05)
        return predicate()

    def read(self, names, timeout_s=5.0):
        """Heartbeat first (up to ``timeout_s``), then status, parameters, home, fence."""
        if not self.wait_for(lambda: self.obs["heartbeat"] is not None, timeout_s):
            self.pump(0.2)
            return self.obs
        ts = self.target_system
        self.wait_for(lambda: self.obs["gps"] is not None and self.obs["battery_pct"] is not None,
                      2.5)
        for name in names:
            for _ in range(PARAM_TRIES):
                self.link.mav.param_request_read_send(ts, 1, name.encode("ascii"), -1)
                if self.wait_for(lambda n=name: n in self.obs["params"], PARAM_WAIT_S):
                    break
        self.link.mav.command_long_send(ts, 1, self.m.MAV_CMD_REQUEST_MESSAGE, 0,
                                        self.m.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
        self.link.mav.mission_request_list_send(ts, 1, self.m.MAV_MISSION_TYPE_FENCE)
        self.wait_for(lambda: self.obs["home"] is not None and self.obs["fence_items"] is not None,
                      1.5)
        self.read_fence()
        return self.obs

    def read_fence(self):
        """Each fence item in turn (MISSION_REQUEST_INT), then MISSION_ACK; what
        arrived is in ``obs["fence"]`` by seq (fewer than ``fence_items``: lost)."""
        n = self.obs["fence_items"] or 0
        if n <= 0:
            return
        ts, fence = self.target_system, self.m.MAV_MISSION_TYPE_FENCE
        for seq in range(min(n, MAX_FENCE_ITEMS)):
            for _ in range(FENCE_ITEM_TRIES):
                self.link.mav.mission_request_int_send(ts, 1, seq, fence)
                if self.wait_for(lambda s=seq: s in self.obs["fence"], PARAM_WAIT_S):
                    break
        self.link.mav.mission_ack_send(ts, 1, self.m.MAV_MISSION_ACCEPTED, fence)


def read_autopilot(connection, names, target_system=1, autopilot="ardupilot", timeout_s=5.0,
                   allow_remote=False, signing_key_file=""):
    """Observations of the autopilot on ``connection`` (see AutopilotReader)."""
    reader = AutopilotReader(connection, target_system, autopilot, allow_remote, signing_key_file)
    try:
        return reader.read(names, timeout_s)
    finally:
        reader.close()
