"""GNU Radio block: the flight record, one folder per flight (docs/field.md "The flight record").

A thin adapter over ``recordings.flight_record.FlightRecord``: the
``sigmf_sink`` (which it is: the IQ on its stream input, valid at every
instant, docs/sigmf.md) plus message ports whose messages become JSON lines
in the same folder:

* ``pulses`` (pulse_detector), ``estimates`` (tracker), ``setpoints``
  (planner), ``commander`` (mavlink_commander's ``status``: its states and
  mode changes), ``tag_states`` (the tag_state block's) -> ``<port>.jsonl``;
* ``pose`` (mavlink_telemetry or vehicle_simulator): the first fix becomes
  ``core:geolocation``; with ``write_tlog`` (simulation) every pose is also
  written to ``recording.tlog``, so the record replays like a flight (in
  the field MAVProxy writes the autopilot's tlog);
* ``clock_offset`` (mavlink_telemetry): ``gyrocopter:clock_offset_s``;
* ``actions`` (web_map's ``actions``): the operator's actions on the page,
  each with the flight's UTC -> ``actions.jsonl`` and flight.log.

``check_file``: the check.json of the pre-flight check the flight starts
from (``gyrocopter fly`` runs it first), copied into the record as
``check.json`` with its verdict in flight.json (a file that cannot be read
or is not a check is an error naming the parameter and the file).

The folder is ``folder`` when given (the mission's output folder), else a
new ``<base_dir>/flights/<UTC>/`` (``base_dir`` absolute, default
``~/gyrocopter``); ``flight.json`` holds the module version, the block's
parameters and ``config`` (the flowgraph's settings), and says whether the
flight ended normally. Malformed messages are dropped with a warning and
counted (``n_dropped``); a write error is logged and noted, never fatal.
"""
from __future__ import annotations

import os
import queue
import threading

import pmt
from gnuradio import gr

from .pmtdict import from_pmt
from .analysis.channel_clips import ChannelHistory, FirstDetectionClips
from .message_collector import drain_queued
from .recordings.flight_record import DEFAULT_BASE, MESSAGE_STREAMS, RECORDING, FlightRecord, \
    new_flight_dir, read_check_file
from .sigmf_sink_block import sigmf_sink

PORT_POSE = pmt.intern("pose")
PORT_CHANNEL_IQ = pmt.intern("channel_iq")


class _RecordPorts:
    """The JSON-lines message ports of a flight record (shared by both blocks)."""

    def _register_streams(self, tag_names=()):
        self.n_dropped = 0
        # GNU Radio's Python gateway calls a handler by its name on the block,
        # so each port gets a named method (no lambda)
        for kind in MESSAGE_STREAMS:
            self.message_port_register_in(pmt.intern(kind))
            self.set_msg_handler(pmt.intern(kind), getattr(self, f"_on_{kind}"))
        # the clip of each tag's first detection, from the detector's channel_iq
        # (analysis.channel_clips; clips/ and clips.jsonl)
        self.clip_names = list(tag_names or ())
        self.first_clips = (FirstDetectionClips(ChannelHistory())
                            if "clips" in self.record.streams else None)
        self.n_bad_channel_iq = 0
        self._clip_queue = queue.Queue()
        self._clip_thread = None
        self.message_port_register_in(PORT_CHANNEL_IQ)
        self.set_msg_handler(PORT_CHANNEL_IQ, self._on_channel_iq)

    def _on_channel_iq(self, msg):
        if self.first_clips is None:
            return
        try:
            # the pulses queued so far first: GNU Radio hands a block one port's
            # whole queue before the next's, and a replay running faster than real
            # time floods channel_iq, so its history could drop a first pulse's
            # window before that pulse was noted (the detector publishes a pulse
            # before the channel that follows it)
            drain_queued(self, "pulses", self._on_pulses)
        except Exception as exc:  # noqa: BLE001  (never out of a handler)
            self.logger.warn(f"channel_iq: the queued pulses not read first: {exc!r}")
        try:
            self.first_clips.history.add(from_pmt(msg))
        except Exception as exc:   # a bad message is dropped, never fatal
            self.n_bad_channel_iq += 1
            if self.n_bad_channel_iq <= 10 or self.n_bad_channel_iq % 100 == 0:
                self.logger.warn(f"channel_iq: dropping a message ({self.n_bad_channel_iq} so "
                                 f"far): {exc}")
            return
        self._write_clips(self.first_clips.ready())

    def _write_clips(self, clips):
        """Hand clips to the writer thread: drawing a spectrogram takes a few
        hundred ms, which the handler (the IQ sink's thread) must not wait for."""
        if not clips:
            return
        if self._clip_thread is None:
            self._clip_thread = threading.Thread(target=self._clip_writer, daemon=True,
                                                 name="flight_record-clips")
            self._clip_thread.start()
        for item in clips:
            self._clip_queue.put(item)

    def _clip_writer(self):
        while True:
            item = self._clip_queue.get()
            if item is None:
                return
            clip, first = item
            try:
                name = (self.clip_names[clip.tag] if clip.tag < len(self.clip_names)
                        else f"tag{clip.tag}")
                self.record.write_clip(clip, name, first)
            except Exception as exc:  # noqa: BLE001  (never out of the thread)
                self.logger.error(f"clip of tag {clip.tag}: not written: {exc!r}")

    def flush_clips(self):
        """At the flight's end: the first detections' clips not yet written, cut
        to the channel there is; waits until every clip is written."""
        if self.first_clips is None:
            return
        self._write_clips(self.first_clips.flush())
        if self._clip_thread is not None:
            self._clip_queue.put(None)
            self._clip_thread.join()
            self._clip_thread = None

    def _on_pulses(self, msg):
        self._on_stream("pulses", msg)

    def _on_estimates(self, msg):
        self._on_stream("estimates", msg)

    def _on_setpoints(self, msg):
        self._on_stream("setpoints", msg)

    def _on_commander(self, msg):
        self._on_stream("commander", msg)

    def _on_tag_states(self, msg):
        self._on_stream("tag_states", msg)

    def _on_actions(self, msg):
        self._on_stream("actions", msg)

    def _on_stream(self, kind, msg):
        try:
            d = from_pmt(msg)
            if not isinstance(d, dict):
                raise ValueError(f"expected a dict, got {type(d).__name__}")
            if kind == "actions":
                self.record.action(d)        # checked, with its flight UTC in the log
            else:
                self.record.write(kind, d)
            if kind == "commander" and isinstance(d.get("guided_limits"), dict):
                # ArduPilot's DO_GUIDED_LIMITS and its answer, in flight.log too
                limits = d["guided_limits"]
                self.record.log(str(limits.get("text", "guided limits")),
                                level="warn" if limits.get("outcome") in ("refused", "no answer")
                                else "info")
            if kind == "pulses" and self.first_clips is not None \
                    and isinstance(d.get("tag"), int) and isinstance(d.get("time"), float):
                self.first_clips.pulse(d["tag"], d["time"])
        except Exception as exc:   # a bad message is dropped, never fatal
            self.n_dropped += 1
            self.logger.warn(f"{kind}: dropping a message: {exc}")


class flight_record(sigmf_sink, _RecordPorts):
    """Record a flight: IQ, telemetry (simulation), pulses, estimates, setpoints,
    commander states, log, version and configuration (see the module docstring).

    Parameters (beside sigmf_sink's: samp_rate, center_freq, tag_freqs,
    tag_names, datatype, rssi_offset_db, gain_db, mount_offset_deg,
    antenna_pattern, origin, hw, start_epoch)
    ----------
    base_dir : absolute folder whose ``flights/<UTC>/`` receives the flight.
    folder : the flight's folder itself (overrides base_dir), or ''.
    record_iq : record the IQ as SigMF (False: the samples are only consumed).
    write_tlog : write the poses as ``recording.tlog`` (simulation; needs
        origin and start_epoch). In the field MAVProxy writes the tlog.
    config : mapping of the flowgraph's settings, stored in flight.json.
    force : overwrite an existing record in ``folder``.
    check_file : the pre-flight check's check.json to copy into the record, or ''.
    """

    BLOCK_NAME = "flight_record"

    def __init__(self, samp_rate, center_freq, tag_freqs=(), base_dir=DEFAULT_BASE, folder="",
                 record_iq=True, write_tlog=False, config=None, datatype="ci16_le",
                 rssi_offset_db=0.0, force=False, description="", hw="", tag_names=(),
                 gain_db=None, mount_offset_deg=0.0, antenna_pattern="default", origin=None,
                 start_epoch=None, check_file=""):
        check = None
        if check_file:                       # read before anything is made: a bad one stops here
            try:
                check = read_check_file(os.path.expanduser(str(check_file)))[0]
            except ValueError as exc:
                raise ValueError(f"check_file: {exc}") from None
        if folder:
            directory = os.path.abspath(os.path.expanduser(str(folder)))
        else:
            directory = new_flight_dir(base_dir)
        if write_tlog and (origin is None or len(tuple(origin)) == 0 or start_epoch is None):
            raise ValueError("write_tlog: needs origin (lat, lon, alt) and start_epoch")
        sigmf_sink.__init__(self, os.path.join(directory, RECORDING), samp_rate, center_freq,
                            tag_freqs=tag_freqs, datatype=datatype, rssi_offset_db=rssi_offset_db,
                            enable=record_iq, force=force, hw=hw, tag_names=tag_names,
                            gain_db=gain_db, mount_offset_deg=mount_offset_deg,
                            antenna_pattern=antenna_pattern, origin=origin,
                            start_epoch=start_epoch,
                            description=description or "gr-gyrocopter flight record")
        params = {"samp_rate": samp_rate, "center_freq": center_freq,
                  "tag_freqs": list(tag_freqs), "tag_names": list(tag_names),
                  "datatype": datatype, "rssi_offset_db": rssi_offset_db, "gain_db": gain_db,
                  "mount_offset_deg": mount_offset_deg, "antenna_pattern": antenna_pattern,
                  "origin": None if self.origin is None else list(self.origin),
                  "record_iq": bool(record_iq), "write_tlog": bool(write_tlog),
                  "start_epoch": start_epoch}
        tlog = (self.origin, float(start_epoch)) if write_tlog else None
        self.record = FlightRecord(directory, config={"flight_record": params,
                                                      **dict(config or {})},
                                   tlog=tlog, iq=bool(record_iq), force=force,
                                   allow="the Overwrite parameter")
        if check is not None:
            self.record.write_check(check, source=os.path.abspath(os.path.expanduser(check_file)))
        self.directory = directory
        self.stopped_early = None    # why the flight was cut short (set before stop), or None
        self.logger.info(f"flight record: {directory}")
        self._register_streams(tag_names)
        self.set_msg_handler(PORT_POSE, self._on_pose)

    def _on_pose(self, msg):
        self._handle_pose(msg)               # the first fix: core:geolocation
        if self.record._tlog is None:
            return
        try:
            d = from_pmt(msg)
            if not isinstance(d, dict) or "time" not in d or "x" not in d or "y" not in d:
                raise ValueError("a pose needs time, x and y")
            self.record.pose(d)
        except Exception as exc:   # a bad message is dropped, never fatal
            self.n_bad_poses += 1
            self.logger.warn(f"pose: not written to the tlog: {exc}")

    def stop(self):
        sigmf_sink.stop(self)
        self.flush_clips()
        if self.write_error:
            self.record.errors.append(self.write_error)
        if self.stopped_early:
            self.record.log(f"stopped early: {self.stopped_early}", level="warn")
        self.record.close(complete=not self.stopped_early)
        return True


class flight_record_messages(gr.basic_block, _RecordPorts):
    """The JSON-lines part of a flight record alone (no IQ, no tlog): the replay's
    output folder, with the first detections' clips when the record keeps
    ``clips`` (its ``channel_iq`` input; ``flush_clips`` at the end, before the
    record is closed). ``record``: an open FlightRecord, closed by the caller;
    ``tag_names``: the clips' names (``tag<N>`` otherwise)."""

    def __init__(self, record, tag_names=()):
        gr.basic_block.__init__(self, name="flight_record_messages", in_sig=None, out_sig=None)
        self.record = record
        self._register_streams(tag_names)
