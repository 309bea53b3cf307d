"""The replay flowgraph: recorded IQ + tlog through detector, differencer, tracker.

::

    file_source (+ interleaved_short_to_complex for ci16_le)
      -> pulse_detector --pulses--> rssi_differencer --windows--> tracker
      -> stream_clock  --clock--> mavlink_telemetry --pose--> pulse_detector, stream_clock
    pulses, estimates (and poses, channel_iq) -> collectors, optional zeromq.pub_msg_sink

The same blocks as ``examples/gyrocopter_replay.grc``; this builder adds
what a script needs: the recording checks (``recordings.recording``), the
telemetry scan (``recordings.telemetry_scan``) that makes the stream_clock's wait
exact, collectors for the results and a progress callback.
Receiver time 0 is the recording's first sample; the telemetry is aligned
on the SigMF ``core:datetime`` (``Recording.start_epoch``).
"""
from __future__ import annotations

import threading
import time

import numpy as np
import pmt
from gnuradio import gr

from .. import pulse_detector
from ..estimation.tracker import TrackerConfig
from ..message_collector import message_collector

# Stream buffer of the IQ source, in items. Large buffers cut the per-call
# cost of the Python stream_clock; the clock's lookahead must exceed the
# buffer's duration (a reader can lag the fastest reader by one buffer).
SOURCE_BUFFER_ITEMS = 1 << 20
BUFFER_TARGET_S = 0.25


def default_buffer_items(samp_rate):
    """About BUFFER_TARGET_S of samples as a power of two in [2^14, SOURCE_BUFFER_ITEMS]:
    large enough to keep Python calls rare at 3 MS/s, short enough at low rates
    that the detector never runs a pose_wait (1 s) ahead of the telemetry."""
    n = 1 << max(14, int(round(np.log2(max(1.0, samp_rate * BUFFER_TARGET_S)))))
    return min(n, SOURCE_BUFFER_ITEMS)


def iq_source(rec, buffer_items=SOURCE_BUFFER_ITEMS):
    """Complex64 source of a Recording's samples (full scale 1.0), exactly n_samples
    long: the SigMF Source block over the already checked recording."""
    from ..sigmf_source_block import sigmf_source
    return sigmf_source(rec, buffer_items=buffer_items)


def _tag_rates(rec, rates, det_kw):
    """The tag_state block's collar periods: given, the simulated recording's
    scenario's (its tags' period_s first), else the detector's fold period."""
    if rates is not None:
        return rates
    if rec.scenario_path:
        from ..core.scenario import load_scenario
        from ..estimation.tag_state import collar_rates
        sc = load_scenario(rec.scenario_path)
        if len(sc.tags) == len(rec.tag_freqs):
            return collar_rates(sc.tags)
    return [float(det_kw.get("fold_period_s", 1.0))]


class ReplayFlowgraph:
    """Build (``__init__``) and run (``run``) the replay of one recording.

    Parameters
    ----------
    rec : recordings.recording.Recording (tag_freqs must be set).
    scan : recordings.telemetry_scan.TelemetryScan or None (no telemetry: pulses only).
    pace : 0 = as fast as possible, > 0 = that multiple of real time.
    detector : extra pulse_detector keyword arguments. With ``fold_pulses`` > 1
        (K-pulse mode, docs/detector.md) the tracker admits pulses as late as
        the folds emit them (TrackerConfig.admitting_folds: its ``max_late_s``
        raised to estimation.gates.max_late_for_fold_s unless it asks for more;
        docs/replay.md "Folding in a replay").
    tracker : the tracker's estimation.tracker.TrackerConfig, or a mapping of
        its fields (model, n_particles, area, ...) where ``m``, ``max_gap``
        and ``n_tags`` (the recording's tag count) fill in what is missing.
    m, max_gap : rssi_differencer window policy when ``tracker`` is a mapping
        (a TrackerConfig's own m and max_gap drive the differencer).
    zmq_endpoint : publish pulses, estimates, poses and the detector's channel_iq
        there (PUB, bind), or None.
    buffer_items : IQ stream buffer (items; None: default_buffer_items).
    exact_wait : give stream_clock the scanned pose times (exact waiting);
        False = its wall-clock stall heuristic, as in the GRC flowgraph.
    record : a recordings.flight_record.FlightRecord that takes the pulses and
        estimates (and tag states, and each tag's first-detection clip from the
        detector's channel_iq, when it keeps them) as JSON lines while the
        replay runs (the output folder's), or None.
    tag_rates : the periods (s) each tag's collar may pulse at, for the
        tag_state block (docs/detector.md "Tags characterized in flight");
        None: the simulated recording's scenario's, else the fold period.
    tag_feedback : feed the tag states back into the detector (its channel
        follows the carrier, its folds the period). Off by default: the
        feedback's timing depends on the threads, so a replay with it is not
        reproducible to the bit.
    checkpoint_path, resume_from : the tracker block's: write its beliefs there
        (at the end at least), start from a checkpoint (a file or a folder holding
        checkpoint_tracker.npz), its times moved onto this recording's clock
    """

    def __init__(self, rec, scan=None, pace=0.0, detector=None, tracker=None, m=4, max_gap=2.5,
                 zmq_endpoint=None, buffer_items=None, exact_wait=True, record=None,
                 tag_rates=None, tag_feedback=False, checkpoint_path=None, resume_from=None):
        from .. import mavlink_telemetry, rssi_differencer, tag_state
        from .. import tracker as tracker_block
        from ..stream_clock_block import stream_clock

        if not rec.tag_freqs:
            raise ValueError(f"{rec.meta_path}: no tag frequencies (gyrocopter:tag_freqs, "
                             f"scenario.yaml); give them with --tags")
        self.rec = rec
        self.scan = scan
        tb = self.tb = gr.top_block("gyrocopter_replay")
        buffer_items = int(buffer_items or default_buffer_items(rec.samp_rate))
        det_kw = {"rssi_offset_db": rec.rssi_offset_db, "mount_offset_deg": rec.mount_offset_deg,
                  "start_time": 0.0}
        det_kw.update(detector or {})
        # the detector first: a parameter it refuses is then the only message (the
        # source logs its buffer size when made)
        self.detector = pulse_detector(rec.samp_rate, rec.center_freq, list(rec.tag_freqs),
                                       **det_kw)
        src = iq_source(rec, buffer_items)
        buffer_s = buffer_items / rec.samp_rate
        lookahead = max(2.0, 1.5 * buffer_s)
        use_tlog = scan is not None and scan.n_poses > 0
        self.clock = stream_clock(rec.samp_rate, 0.0, lookahead_s=lookahead, pace=pace,
                                  wait_for_poses=use_tlog,
                                  expected_pose_times=(scan.poses["time"]
                                                       if use_tlog and exact_wait else None))
        tb.connect(src, self.detector)
        tb.connect(src, self.clock)

        if isinstance(tracker, TrackerConfig):
            config = tracker
        else:
            config = TrackerConfig.from_options(**{"m": m, "max_gap": max_gap,
                                                   "n_tags": len(rec.tag_freqs),
                                                   **(tracker or {})})
        config = config.admitting_folds(det_kw)
        self.tracker_config = config
        self.differencer = rssi_differencer(m=config.m, max_gap=config.max_gap)
        # checkpoints on the recording's clock (its UTC start), as the mission's: a
        # survey's flights replay in a chain (replay.session.replay_survey)
        self.tracker = tracker_block(config, checkpoint_path=checkpoint_path or "",
                                     clock_epoch=float(rec.start_epoch or 0.0),
                                     resume_from=resume_from or "")
        if use_tlog and config.silence_range_m is not None:
            # the tlog's whole track, judged in message order (deterministic replays)
            self.tracker.tracker.set_pose_track(scan.poses["time"], scan.poses["x"],
                                                scan.poses["y"])
        self.pulses = message_collector("replay_pulses")
        self.estimates = message_collector("replay_estimates")
        tb.msg_connect(self.detector, "pulses", self.differencer, "pulses")
        tb.msg_connect(self.differencer, "windows", self.tracker, "windows")
        tb.msg_connect(self.detector, "pulses", self.pulses, "in")
        tb.msg_connect(self.tracker, "estimates", self.estimates, "in")
        # each tag's carrier, period and collar rate from its pulses
        self.tag_state = tag_state(list(rec.tag_freqs), _tag_rates(rec, tag_rates, det_kw),
                                   det_kw.get("freq_tolerance", 2000.0))
        self.tag_states = message_collector("replay_tag_states")
        tb.msg_connect(self.detector, "pulses", self.tag_state, "pulses")
        tb.msg_connect(self.tag_state, "tag_state", self.tag_states, "in")
        if tag_feedback:
            tb.msg_connect(self.tag_state, "tag_state", self.detector, "tag_state")

        self.telemetry = None
        if use_tlog:
            origin = scan.origin or (None, None, 0.0)
            vehicle = scan.vehicle or (1, 1)
            self.telemetry = mavlink_telemetry(
                scan.path, origin_lat=origin[0], origin_lon=origin[1], origin_alt=origin[2],
                replay_start_time=scan.start_epoch, pace=0.0,
                position_source=scan.position_source, max_lead_s=lookahead + 3.0,
                target_system=vehicle[0], target_component=vehicle[1])
            # once the log is read, no pose can come: the detector then publishes
            # the pulses it holds for one at once (without a pose when none
            # covers them) instead of at stop(), when nothing receives them
            block_done = self.telemetry.source.on_done
            self.telemetry.source.on_done = lambda: (self._telemetry_ended(), block_done())
            tb.msg_connect(self.telemetry, "pose", self.detector, "pose")
            tb.msg_connect(self.telemetry, "pose", self.clock, "pose")
            tb.msg_connect(self.clock, "clock", self.telemetry, "clock")
            # The detector emits pulses at once, without a pose, until it has seen
            # one; the first IQ buffer can reach it before the telemetry thread
            # has read anything. So it gets the first pose (exactly as the block
            # will publish it: the duplicate replaces it) before the start.
            from ..pmtdict import to_pmt
            self.detector._post(pmt.intern("pose"), to_pmt(scan.first_pose))

        self.record = None
        if record is not None:
            self.attach_record(record)

        self.zmq = None
        if zmq_endpoint:
            from gnuradio import zeromq
            self.zmq = zeromq.pub_msg_sink(zmq_endpoint, 100, True)
            tb.msg_connect(self.detector, "pulses", self.zmq, "in")
            tb.msg_connect(self.tracker, "estimates", self.zmq, "in")
            if self.telemetry is not None:
                tb.msg_connect(self.telemetry, "pose", self.zmq, "in")
            # the tags' channels: `gyrocopter monitor --web`'s Listen (docs/web_map.md)
            tb.msg_connect(self.detector, "channel_iq", self.zmq, "in")
        self.wall_s = None

    def attach_record(self, record):
        """Write the pulses and estimates to ``record`` (a FlightRecord) as they come;
        before ``run``."""
        from ..flight_record_block import flight_record_messages
        self.record = flight_record_messages(record, self.rec.tag_names or ())
        self.tb.msg_connect(self.detector, "pulses", self.record, "pulses")
        self.tb.msg_connect(self.tracker, "estimates", self.record, "estimates")
        if "tag_states" in record.streams:
            self.tb.msg_connect(self.tag_state, "tag_state", self.record, "tag_states")
        if "clips" in record.streams:
            # each tag's first-detection clip, as a live flight's record keeps it
            self.tb.msg_connect(self.detector, "channel_iq", self.record, "channel_iq")

    def _telemetry_ended(self):
        from ..pmtdict import to_pmt
        self.detector._post(pmt.intern("pose"), to_pmt({"telemetry_end": True}))

    def run(self, progress=None, poll_s=0.2):
        """Run to the end of the recording; ``progress(stream_time_s)`` is called while it runs.

        Returns the wall time (s). Ctrl-C stops the flowgraph cleanly.
        """
        done = threading.Event()

        def wait():
            self.tb.wait()
            done.set()

        t0 = time.perf_counter()
        self.tb.start()
        waiter = threading.Thread(target=wait, name="replay-wait", daemon=True)
        waiter.start()
        try:
            while not done.wait(poll_s):
                if progress is not None:
                    progress(self.clock.stream_time)
        except KeyboardInterrupt:
            self.tb.stop()
            waiter.join(10.0)
            raise
        waiter.join()
        self._drain_after_stop()
        self.wall_s = time.perf_counter() - t0
        if progress is not None:
            progress(self.clock.stream_time)
        return self.wall_s

    def _drain_after_stop(self):
        """The detector's stop() publishes the pulses it still held after the
        other blocks' threads ended: the tag_state block handles them here, then
        the record and the collectors take what is still queued for them, so
        the replay's tag states match the mission's (one per pulse it uses)."""
        from ..message_collector import drain_queued
        drain_queued(self.tag_state, "pulses", self.tag_state._on_pulse)
        self.tag_states.drain()
        if self.record is not None:
            for kind in ("pulses", "estimates", "tag_states"):
                if kind in self.record.record.streams:
                    drain_queued(self.record, kind, getattr(self.record, f"_on_{kind}"))
            if "clips" in self.record.record.streams:
                # the channel the detector sent at stop, then every clip not yet
                # written (cut to the channel there is), before the record closes
                drain_queued(self.record, "channel_iq", self.record._on_channel_iq)
                self.record.flush_clips()

    # -- results -------------------------------------------------------------
    def pulse_list(self):
        self.pulses.drain()  # what the detector published at stop (held folds)
        return sorted(self.pulses.items, key=lambda p: (p["time"], p["tag"]))

    def estimate_list(self):
        return sorted(self.estimates.items, key=lambda e: (e["time"], e["tag"]))

    def final_estimates(self):
        """Last estimate of each tag (the tracker's current state), sorted by tag."""
        return self.tracker.estimates()


def localization_times(estimates):
    """{tag: time of the first estimate with localized true}."""
    out = {}
    for e in sorted(estimates, key=lambda e: e["time"]):
        if e.get("localized") and int(e["tag"]) not in out:
            out[int(e["tag"])] = float(e["time"])
    return out

