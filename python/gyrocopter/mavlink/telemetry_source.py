"""Telemetry source: a live MAVLink link or a .tlog replayed on the receiver clock.

The logic behind the ``mavlink_telemetry`` block, without GNU Radio: a
thread reads MAVLink messages, ``codec.PoseAssembler`` turns them into
ENU poses, and ``on_pose(pose)`` is called for each.

* Live (``udpin:127.0.0.1:14550``, ``tcp:127.0.0.1:5760``, ``/dev/ttyACM0``,
  any pymavlink connection string; loopback only unless ``allow_remote``):
  only messages of the vehicle (``target_system``/``target_component``,
  default 1/1) are used, the others are counted (``stats["strangers"]``);
  with ``signing_key_file`` unsigned or wrongly signed frames are refused
  and counted. Pose time = autopilot time_boot_ms mapped to host time
  (PoseAssembler and mavlink.clock.LinkClock: TIMESYNC round trips, sent
  once a second, where the autopilot answers them, else the least-delayed
  message), minus ``start_time`` (default 0, i.e. UNIX seconds of the
  receiver clock: the host clock read once and then advanced without steps,
  as UHD's ``rx_time`` is with Sync = PC Clock). SYSTEM_TIME gives the
  autopilot's GPS UTC; ``on_clock`` receives the clock's state (UTC minus
  receiver clock, how it was measured; docs/field.md, "One clock") when it
  changes and every 10 s. Poses are emitted in time order. The link heartbeats
  as a companion computer (MAV_TYPE_ONBOARD_CONTROLLER, the vehicle's
  system id, component 192), so a udpin autopilot or router learns where to
  send, without posing as the ground station (system 255). A vehicle
  silent for ``link_timeout_s`` is reported lost (once) and restored when
  its messages return; errors from the port (unplugged serial, refused
  TCP) are reported and the connection is reopened every ``reconnect_s``;
  a garbled byte stream (BAD_DATA) is counted and reported, never fatal.
* Replay (a path ending in .tlog): pose time = record timestamp minus
  ``start_time`` (UNIX s of the IQ recording's first sample, from its
  SigMF ``core:datetime``; a .sigmf-meta path is accepted; default: the
  first record), so poses and pulses share the receiver clock; the
  vehicle is chosen as live, by ``target_system``/``target_component``
  (system and component compared; every other sender counted per id in
  ``stats["others"]``), or with ``target_system`` 0 the autopilot that sends
  the most position messages (recordings.telemetry_scan.select_vehicle,
  announced in the log). ``pace``
  > 0 replays at that multiple of real time (1 = as recorded), 0 as fast as
  possible. ``advance_clock(t)`` (the block's ``clock`` port) bounds the
  replay to ``t + max_lead_s``, so a headless replay paced by the sample
  stream does not race ahead of it.
"""
from __future__ import annotations

import os
import threading
import time

from ..core.files import not_a_file
from .clock import LinkClock, SteadyUnixClock
from .codec import PoseAssembler
from .link import (MAV_AUTOPILOT_INVALID, MAV_COMP_ID_ONBOARD_COMPUTER2, MAV_STATE_ACTIVE,
                   MAV_TYPE_ONBOARD_CONTROLLER, PeerFilter, SigningPolicy, StreamingThread,
                   bad_data_kind, open_connection)

HEARTBEAT_PERIOD_S = 1.0
CLOCK_REPORT_PERIOD_S = 10.0


def is_replay(connection):
    """True if the connection string names a telemetry log file."""
    c = str(connection)
    return c.lower().endswith((".tlog", ".mavlink")) or (os.path.isfile(c) and not c.startswith("/dev/"))


def resolve_start_time(start_time):
    """A number (UNIX s), None, or a SigMF recording path -> UNIX s or None."""
    if start_time is None or isinstance(start_time, (int, float)):
        return None if start_time is None else float(start_time)
    from ..recordings.sigmf_io import read_sigmf_meta, sigmf_start_epoch
    epoch = sigmf_start_epoch(read_sigmf_meta(str(start_time)))
    if epoch is None:
        raise ValueError(f"replay_start_time: {start_time} has no core:datetime in its first capture")
    return epoch


class TelemetrySource(StreamingThread):
    """Read MAVLink (live or .tlog) in a thread and call ``on_pose`` with ENU poses.

    Parameters (see the module docstring): connection, origin ((lat, lon,
    alt) or None), start_time, pace, position_source, link_timeout_s,
    max_lead_s, baud, source_system, request_rate_hz (live: ask the
    autopilot for ATTITUDE/position/SYSTEM_TIME at this rate; 0 = don't),
    reconnect_s, log (callable(level, text)), on_done (called when a replay
    ends), target_system and target_component (live: the vehicle's MAVLink
    ids, 1/1; a replay takes them from the log), source_system (0 = the
    vehicle's) and source_component (192) of our heartbeats, allow_remote,
    signing_key_file, clock (monotonic s; live link supervision),
    receipt_clock (receiver-clock UNIX s stamped on each received message;
    default a SteadyUnixClock), on_clock (callable(dict): the LinkClock's
    report, live), utc_timeout_s (no GPS time after this: warn, host clock
    stands for UTC).
    """

    def __init__(self, connection, on_pose, origin=None, start_time=None, pace=1.0,
                 position_source="auto", link_timeout_s=2.0, max_lead_s=5.0, baud=57600,
                 source_system=0, request_rate_hz=0.0, reconnect_s=1.0, log=None,
                 on_done=None, target_system=1, target_component=1,
                 source_component=MAV_COMP_ID_ONBOARD_COMPUTER2, allow_remote=False,
                 signing_key_file="", clock=None, receipt_clock=None, on_clock=None,
                 utc_timeout_s=10.0):
        if not connection:
            raise ValueError("connection: give a pymavlink connection string or a .tlog path")
        if pace < 0:
            raise ValueError(f"pace must be >= 0 (0 = as fast as possible), got {pace}")
        if link_timeout_s <= 0:
            raise ValueError(f"link_timeout_s must be > 0, got {link_timeout_s}")
        if max_lead_s <= 0:
            raise ValueError(f"max_lead_s must be > 0, got {max_lead_s}")
        super().__init__("mavlink_telemetry", 0.05, clock=clock, log=log)
        self.connection = str(connection)
        self.replay = is_replay(self.connection)
        if self.replay and not_a_file(self.connection):
            raise FileNotFoundError(f"connection: telemetry log {self.connection} "
                                    f"{not_a_file(self.connection)}")
        self.on_pose = on_pose
        self.origin = origin
        self.start_time = resolve_start_time(start_time)
        self.pace = float(pace)
        self.position_source = position_source
        if self.replay and target_system == 0:
            target_system, target_component = self._select_vehicle()
        self.peer = PeerFilter(target_system, target_component)     # validates both
        self.link_clock = LinkClock(log=self.log, utc_timeout_s=utc_timeout_s)
        # validates position_source; live and replay alike follow the one vehicle
        self.assembler = PoseAssembler(origin, position_source, system_id=self.peer.system,
                                       component_id=self.peer.component,
                                       clock=self.link_clock)
        self.link_timeout_s = float(link_timeout_s)
        self.max_lead_s = float(max_lead_s)
        self.baud = int(baud)
        self.source_system = int(source_system) or self.peer.system
        self.source_component = int(source_component)
        self.allow_remote = bool(allow_remote)
        self.signing_key_file = str(signing_key_file or "")
        self._signing = None
        self.request_rate_hz = float(request_rate_hz)
        self.reconnect_s = float(reconnect_s)
        self.receipt_clock = receipt_clock or SteadyUnixClock()
        self.on_clock = on_clock
        self.on_done = on_done
        self._stop = self._stop_event
        self._clock = None
        self._clock_cond = threading.Condition()
        self._conn = None
        self._live = None
        self.stats = {"messages": 0, "poses": 0, "bad_data": 0, "link_lost": 0,
                      "reconnects": 0, "strangers": 0, "unsigned": 0, "bad_signature": 0,
                      "time_defects": {}, "finished": False, "out_of_order": 0,
                      "timesync": 0, "timesync_rejected": 0, "clock_offset_s": None,
                      "sync": None, "utc_source": "host", "others": {},
                      "position_glitches": 0}
        self._last_pose_time = None
        self._clock_reported = None     # (time, utc_source, sync, offset) of the last report

    def _select_vehicle(self):
        """(system, component) of the log's most prolific autopilot (target_system 0)."""
        from ..recordings.telemetry_scan import select_vehicle
        chosen = select_vehicle(self.connection)
        if chosen is None:
            self.log("warn", f"telemetry: {self.connection} has no position messages; "
                             f"following 1/1")
            return 1, 1
        self.log("warn" if chosen[2] else "info",
                 chosen[2] or f"telemetry: following {chosen[0]}/{chosen[1]} in {self.connection}")
        return chosen[0], chosen[1]

    def _report_others(self):
        """Every other sender seen, with its message count, in ``stats["others"]``."""
        others = dict(self.peer.stranger_ids)
        for src, n in self.assembler.others.items():
            others[src] = others.get(src, 0) + n
        self.stats["others"] = {f"{s}/{c}": n for (s, c), n in sorted(others.items())}
        self.stats["position_glitches"] = self.assembler.gate.n_glitches
        return others

    # -- control -----------------------------------------------------------
    def start(self):
        if self._thread is not None:
            return self
        if not self.replay:
            return super().start()
        self._stop.clear()
        self._thread = threading.Thread(target=self._guard(self._run_replay),
                                        name="mavlink_telemetry", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout=2.0):
        with self._clock_cond:
            self._stop.set()
            self._clock_cond.notify_all()
        super().stop(timeout)

    def join(self, timeout=None):
        if self._thread is not None:
            self._thread.join(timeout)

    def advance_clock(self, t):
        """Receiver time (s) the consumer has reached; replay stays within max_lead_s of it."""
        with self._clock_cond:
            if self._clock is None or t > self._clock:
                self._clock = float(t)
            self._clock_cond.notify_all()

    def _guard(self, target):
        def run():
            try:
                target()
            except Exception as exc:  # the thread must report, never die silently
                self.log("error", f"telemetry thread stopped: {type(exc).__name__}: {exc}")
        return run

    # -- shared --------------------------------------------------------------
    def _handle(self, msg, receipt_s, t0, in_order=False):
        self.stats["messages"] += 1
        if msg.get_type() == "BAD_DATA":
            self.stats["bad_data"] += 1
            n = self.stats["bad_data"]
            if n == 1 or n % 100 == 0:
                self.log("warn", f"garbled MAVLink data ({n} bad packets so far); skipping")
            return None
        glitches = self.assembler.gate.n_glitches
        pose = self.assembler.feed(msg, receipt_s)
        if self.assembler.gate.n_glitches != glitches:
            n = self.assembler.gate.n_glitches
            self.stats["position_glitches"] = n
            if n == 1 or n % 100 == 0:
                self.log("warn", f"telemetry: position jump the reported velocity and the "
                                 f"airframe cannot make dropped ({n} so far; GPS glitch?)")
        if pose is None:
            return None
        pose["time"] -= t0
        if in_order:
            # a better clock estimate (the first TIMESYNC answer) may move
            # times back by the link's delay: never publish a pose out of order
            if self._last_pose_time is not None and pose["time"] <= self._last_pose_time:
                self.stats["out_of_order"] += 1
                return None
            self._last_pose_time = pose["time"]
        self.stats["poses"] += 1
        self.on_pose(pose)
        return pose

    # -- replay ----------------------------------------------------------------
    def _wait_for_clock(self, t):
        with self._clock_cond:
            while (not self._stop.is_set() and self._clock is not None
                   and t > self._clock + self.max_lead_s):
                self._clock_cond.wait(0.1)

    def _run_replay(self):
        from ..recordings.tlog_io import TlogReader
        reader = TlogReader(self.connection)
        t0 = self.start_time
        first = None
        wall0 = time.monotonic()
        for stamp, msg in reader:
            if self._stop.is_set():
                break
            if t0 is None:
                t0 = stamp
            if first is None:
                first = stamp
            if self.pace > 0:
                delay = wall0 + (stamp - first) / self.pace - time.monotonic()
                if delay > 0 and self._stop.wait(delay):
                    break
            self._wait_for_clock(stamp - t0)
            if self._stop.is_set():
                break
            self.guarded("replay", lambda when, m=msg: self._handle(m, when, t0), stamp)
            self.stats["bad_data"] = reader.defects["garbled"]
            self.stats["time_defects"] = dict(reader.defects)
        self.stats["bad_data"] = reader.defects["garbled"]
        self.stats["time_defects"] = dict(reader.defects)
        if self._stop.is_set():
            self.log("info", f"telemetry replay of {self.connection} stopped after "
                             f"{self.stats['poses']} poses")
            return
        self.stats["finished"] = True
        defects = reader.summary()
        others = self._report_others()
        if others:
            from ..recordings.telemetry_scan import format_senders
            defects = "; ".join(d for d in (defects, f"other senders ignored (following "
                                f"{self.peer.system}/{self.peer.component}): "
                                f"{format_senders(others)}") if d)
        self.log("warn" if defects else "info",
                 f"telemetry replay of {self.connection} finished: {self.stats['poses']} poses"
                 + (f"; {defects}" if defects else ""))
        if self.on_done is not None:
            self.on_done()

    # -- live ------------------------------------------------------------------
    def open(self):
        self._conn = None
        self._live = {"last_rx": None, "lost": False, "requested": False,
                      "next_heartbeat": None, "next_open": None}

    def close(self):
        if self._conn is not None:
            try:
                self._conn.close()
            except Exception:  # noqa: BLE001
                pass
            self._conn = None

    def _open_live(self):
        if self._signing is None and self.signing_key_file:
            self._signing = SigningPolicy.from_file(self.signing_key_file, self.log)
        return open_connection(self.connection, self.source_system, self.source_component,
                               baud=self.baud, allow_remote=self.allow_remote,
                               signing=self._signing)

    def _request_streams(self, conn, msg):
        """MAV_CMD_SET_MESSAGE_INTERVAL (511) for the messages poses are made of."""
        interval_us = int(1e6 / self.request_rate_hz)
        for msg_id, us in ((30, interval_us), (32, interval_us), (33, interval_us),
                           (2, 1_000_000)):  # ATTITUDE, LOCAL_/GLOBAL_POSITION, SYSTEM_TIME 1 Hz
            conn.mav.command_long_send(msg.get_srcSystem(), msg.get_srcComponent(),
                                       511, 0, msg_id, us, 0, 0, 0, 0, 0)

    def _link_failed(self, what, exc, now):
        self.log("warn", f"MAVLink connection {self.connection} {what}: {exc}; "
                         f"retrying in {self.reconnect_s:g} s")
        self.close()
        self.stats["reconnects"] += 1
        self._live["next_open"] = now + self.reconnect_s

    def _receive(self, msg, now):
        """One message from the live link, received at monotonic ``now``."""
        if self._signing is not None:
            self.stats["unsigned"] = self._signing.counts["unsigned"]
            self.stats["bad_signature"] = self._signing.counts["bad_signature"]
        if msg.get_type() == "BAD_DATA":
            if bad_data_kind(msg) == "garbled":
                self._handle(msg, 0.0, 0.0)          # counted and reported there
            return
        if not self.peer.accept(msg):
            self.stats["strangers"] = self.peer.strangers
            n = self.peer.strangers
            others = self._report_others()
            if n == 1 or n % 1000 == 0:
                from ..recordings.telemetry_scan import format_senders
                self.log("warn", f"MAVLink messages from other systems or components ignored "
                                 f"({n} so far: {format_senders(others)}); following "
                                 f"{self.peer.system}/{self.peer.component}")
            return
        live = self._live
        live["last_rx"] = now
        if live["lost"]:
            live["lost"] = False
            self.log("info", f"MAVLink link restored ({self.connection})")
        if self.request_rate_hz > 0 and not live["requested"] and msg.get_type() == "HEARTBEAT":
            self._request_streams(self._conn, msg)
            live["requested"] = True
        self._handle(msg, self.receipt_clock(), self.start_time or 0.0, in_order=True)

    def _drain(self, now, timeout):
        """Read what has arrived (waiting up to ``timeout`` s for more)."""
        end = self.clock() + timeout
        while self._conn is not None and not self._stop.is_set():
            left = end - self.clock()
            try:
                msg = self._conn.recv_match(blocking=left > 0, timeout=max(left, 0.0) or None)
            except Exception as exc:  # noqa: BLE001  (pyserial, socket errors vary)
                self._link_failed("failed", exc, self.clock())
                return
            if msg is None:
                return
            self.guarded("receive", lambda when, m=msg: self._receive(m, when), self.clock())

    def poll(self, now):
        self._drain(now, 0.0)

    def idle(self, timeout):
        if self._conn is None:
            self._stop.wait(timeout)
        elif timeout > 0:
            self._drain(self.clock(), timeout)

    def _report_clock(self, now):
        """Log the clock's fall-backs; hand its state to ``on_clock`` when it
        changes (source, method, or offset by > 1 ms) and every 10 s."""
        clock = self.link_clock
        receipt = self.receipt_clock()
        clock.supervise(receipt)
        self.stats.update(timesync=clock.counts["timesync"],
                          timesync_rejected=clock.counts["timesync_rejected"],
                          clock_offset_s=clock.clock_offset_s, sync=clock.sync,
                          utc_source=clock.utc_source)
        if clock.sync is None:
            return                       # nothing heard yet
        offset = clock.clock_offset_s
        last = self._clock_reported
        changed = (last is None or (last[1], last[2]) != (clock.utc_source, clock.sync)
                   or (offset is not None and last[3] is not None and abs(offset - last[3]) > 1e-3)
                   or now - last[0] >= CLOCK_REPORT_PERIOD_S)
        if not changed:
            return
        self._clock_reported = (now, clock.utc_source, clock.sync, offset)
        if self.on_clock is not None:
            report = clock.report(receipt)
            report["time"] -= self.start_time or 0.0
            try:
                self.on_clock(report)
            except Exception as exc:  # noqa: BLE001
                self.log("error", f"telemetry: clock consumer failed: {exc}")

    def tick(self, now):
        if self._signing is not None:
            self.stats["unsigned"] = self._signing.counts["unsigned"]
            self.stats["bad_signature"] = self._signing.counts["bad_signature"]
        live = self._live
        if live["last_rx"] is None:
            live["last_rx"] = now
        if self._conn is None:
            if live["next_open"] is not None and now < live["next_open"]:
                return
            try:
                self._conn = self._open_live()
            except Exception as exc:  # noqa: BLE001  (pyserial, socket errors vary)
                self._link_failed("cannot be opened", exc, now)
                return
            live["next_heartbeat"] = now
        if now >= live["next_heartbeat"]:
            # 1 Hz heartbeat as a companion computer: on a udpout link the
            # autopilot (or a router) only learns where to send telemetry
            # from what it receives
            live["next_heartbeat"] = now + HEARTBEAT_PERIOD_S
            try:
                self._conn.mav.heartbeat_send(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID,
                                              0, 0, MAV_STATE_ACTIVE)
                # and a TIMESYNC request: the answer maps the autopilot's boot
                # clock with the link's latency removed (mavlink.clock)
                ts1 = self.link_clock.timesync_request(self.receipt_clock())
                self._conn.mav.timesync_send(0, ts1)
            except Exception as exc:  # noqa: BLE001
                self.log("warn", f"heartbeat to {self.connection} failed: {exc}")
        self._report_clock(now)
        if not live["lost"] and now - live["last_rx"] > self.link_timeout_s:
            live["lost"] = True
            self.stats["link_lost"] += 1
            self.log("warn", f"MAVLink link lost: nothing from {self.connection} "
                             f"for {self.link_timeout_s:g} s")
