"""GNU Radio block: MAVLink telemetry (live link or .tlog) -> `pose` messages.

A thin adapter over ``mavlink.telemetry_source.TelemetrySource`` (reading,
pacing, link supervision) and ``mavlink.codec.PoseAssembler`` (NED -> ENU,
geodetic -> local) and ``mavlink.clock.LinkClock`` (autopilot clock ->
receiver clock; docs/field.md, "One clock"); see those for the reasons.
Output port ``pose`` (docs/architecture.md pose schema, ENU, heading clockwise
from north). Output port ``clock_offset`` (live): the clock's state, when it
changes and every 10 s: ``{"time", "clock_offset_s"`` (autopilot GPS UTC
minus the receiver clock, s; 0 when ``utc_source`` is "host")``,
"utc_source"`` ("autopilot" | "host")``, "sync"`` ("timesync" | "receipt")``,
"utc"[, "latency_s"]}``; connect it to ``sigmf_sink``'s ``clock_offset`` port
so the recording stores ``gyrocopter:clock_offset_s``. Optional input port
``clock``: any dict message with a ``time`` key (for example the detector's
pulses) bounds a replay to that receiver time plus ``max_lead_s``.
"""
from __future__ import annotations

import math

import pmt
from gnuradio import gr

from .pmtdict import from_pmt, to_pmt
from .mavlink.telemetry_source import TelemetrySource


def _origin(origin_lat, origin_lon, origin_alt):
    if origin_lat is None and origin_lon is None:
        return None
    if origin_lat is None or origin_lon is None:
        raise ValueError("origin_lat and origin_lon: give both or neither")
    for name, v, lim in (("origin_lat", origin_lat, 90.0), ("origin_lon", origin_lon, 180.0)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and abs(v) <= lim):
            raise ValueError(f"{name} must be a number within +-{lim:g} deg, got {v!r}")
    if not (isinstance(origin_alt, (int, float)) and math.isfinite(origin_alt)):
        raise ValueError(f"origin_alt must be a finite number (m AMSL), got {origin_alt!r}")
    return (float(origin_lat), float(origin_lon), float(origin_alt))


class mavlink_telemetry(gr.basic_block):
    """Vehicle poses from MAVLink (live or .tlog replay) as `pose` messages.

    Parameters
    ----------
    connection : pymavlink connection string (udpin:127.0.0.1:14550,
        tcp:127.0.0.1:5760, /dev/ttyACM0) or a .tlog path (replay); network
        links stay on 127.0.0.1 unless allow_remote.
    origin_lat, origin_lon, origin_alt : ENU origin (deg, deg, m AMSL); with
        it, positions come from GLOBAL_POSITION_INT, without it from
        LOCAL_POSITION_NED (the autopilot's EKF origin).
    replay_start_time : receiver time zero, UNIX s, or a SigMF recording
        path (its core:datetime). Default: replay: the first tlog record;
        live: 0 (UNIX time).
    pace : replay speed, multiple of real time (1 = as recorded; 0 = as fast
        as possible). Ignored live.
    position_source : 'auto' | 'global' | 'local'.
    link_timeout_s : live link silent this long is reported lost.
    max_lead_s : with `clock` messages, how far (s) a replay may run ahead.
    finish_when_done : tell the scheduler the block is done when a replay ends.
    target_system, target_component : the vehicle's MAVLink ids (live: 1, 1;
        messages of any other system or component are counted and ignored);
        a replay takes the vehicle's id from the log.
    source_system : our system id in heartbeats and stream requests (0 = the
        vehicle's; component 192, a companion computer).
    allow_remote : allow a network connection beyond 127.0.0.1 (docs/field.md).
    signing_key_file : file with the MAVLink 2 signing passphrase ("" = none):
        unsigned or wrongly signed frames are then refused and counted.
    """

    def __init__(self, connection, origin_lat=None, origin_lon=None, origin_alt=0.0,
                 replay_start_time=None, pace=1.0, position_source="auto",
                 link_timeout_s=2.0, max_lead_s=5.0, baud=57600, source_system=0,
                 request_rate_hz=0.0, finish_when_done=False, target_system=1,
                 target_component=1, allow_remote=False, signing_key_file=""):
        gr.basic_block.__init__(self, name="mavlink_telemetry", in_sig=None, out_sig=None)
        self.port_pose = pmt.intern("pose")
        self.port_clock = pmt.intern("clock")
        self.port_clock_offset = pmt.intern("clock_offset")
        self.message_port_register_out(self.port_pose)
        self.message_port_register_out(self.port_clock_offset)
        self.message_port_register_in(self.port_clock)
        self.set_msg_handler(self.port_clock, self._on_clock)
        self.finish_when_done = bool(finish_when_done)
        self.source = TelemetrySource(
            connection, self._publish, origin=_origin(origin_lat, origin_lon, origin_alt),
            start_time=replay_start_time, pace=pace, position_source=position_source,
            link_timeout_s=link_timeout_s, max_lead_s=max_lead_s, baud=baud,
            source_system=source_system, request_rate_hz=request_rate_hz,
            log=self._log, on_done=self._done, target_system=target_system,
            target_component=target_component, allow_remote=allow_remote,
            signing_key_file=signing_key_file, on_clock=self._publish_clock)

    def _log(self, level, text):
        getattr(self.logger, level if level in ("info", "warn", "error") else "info")(text)

    def _publish(self, pose):
        self.message_port_pub(self.port_pose, to_pmt(pose))

    def _publish_clock(self, report):
        self.message_port_pub(self.port_clock_offset, to_pmt(report))

    def _done(self):
        if self.finish_when_done:
            self._post(pmt.intern("system"), pmt.cons(pmt.intern("done"), pmt.from_long(1)))

    def _on_clock(self, msg):
        try:
            d = from_pmt(msg)
            t = float(d["time"])
            if not math.isfinite(t):
                raise ValueError("time is not finite")
        except (ValueError, KeyError, TypeError) as exc:
            self.logger.warn(f"dropping malformed clock message: {exc}")
            return
        self.source.advance_clock(t)

    def start(self):
        self.source.start()
        return True

    def stop(self):
        self.source.stop()
        return True

    @property
    def stats(self):
        """Counters: messages, poses, bad_data, link_lost, reconnects, strangers,
        unsigned, bad_signature, time_defects (replay: per defect class), finished,
        out_of_order, timesync, timesync_rejected; the clock's clock_offset_s, sync
        and utc_source."""
        return dict(self.source.stats)
