"""The closed-loop mission as one GNU Radio flowgraph on IQ samples (``--fidelity iq``).

    rf_simulator_source --IQ--> pulse_detector --pulses--> rssi_differencer --windows-->
      (lockstep)         \\--IQ--> vehicle_simulator --pose--> (driver)     tracker
          ^                           ^                        |            |
          |  pose                     | setpoints              | pose       | estimates
          +------------------------ driver ----> pulse_detector, planner <--+
                                       planner --setpoints--> vehicle_simulator

Everything runs on sample time (sample / samp_rate), as fast as the CPU
allows, in lockstep (mission/lockstep.py): the engine's driver releases the
samples of one vehicle pose period at a time, waits until the detector and
the vehicle have consumed them and until every pulse, window and estimate
they caused has been handled by the differencer, the tracker, the planner
and the mission's log, then hands each new pose to the detector, the RF
source and the planner and waits for the planner's setpoint to reach the
vehicle, before it releases the next chunk. So the planner decides on every
pulse up to one pose period before the pose it answers, the vehicle follows
the setpoint from the pose's sample time, and a seed gives the same mission
whatever the CPU and the load (tests/test_mission_iq.py runs one twice).
The set-up (seeds, ground truth, pulse-level RSSI noise, vehicle, tracker,
planner) is mission.setup.MissionSetup's and the result
mission.result.MissionLog's, as for the pulse-level loop
(mission/pulse_engine.py), so both fidelities fly over the same truth for a
given ``truth_seed`` and report the same keys. The mission ends at the end
of the chunk in which the last tag is localized, or at ``max_time_s``.

Methods: those that need only the directional antenna's pulses
(pseudo_bearing, pseudo_bearing_rolling, rssi, rssi_wrong_model); the
dual-antenna and rotation-for-bearing baselines are pulse-level only (the
detector has no omni channel and no bearing output).
"""
from __future__ import annotations

import itertools
import os
import time

import numpy as np
import pmt
from gnuradio import gr

from ..core.scenario import load_scenario
from ..core.files import refuse_overwrite
from ..core.validate import non_negative
from ..estimation.tag_state import collar_rates
from ..pmtdict import from_pmt, to_pmt
from ..sim.conditions import PoseReporter, believed_mount_offset_deg, telemetry_active
from .lockstep import (STALL_S, HandledCounter, SampleGate, Waiter, lockstep_source, pose_tap,
                       tick_samples)
from .result import MissionLog, planner_settings, stopped_early
from .setup import REFINE_LOCALIZED_M, MissionSetup, detector_fold_kwargs, refines_localized

# Large source buffers: a chunk (one pose period, 10,000 samples at 250 kS/s)
# must fit, and the Python source's per-call overhead is paid once per chunk.
SOURCE_BUFFER_ITEMS = 1 << 17
# A pulse reaches the log one chunk after its pose (the detector waits for the
# pose after it) plus the detector's delay: pulses emitted in the last second
# before the end are not counted at IQ level (MissionLog.result)
REPORT_LATENCY_S = 1.0
# mission seconds between checkpoints of an IQ mission, counted on its sample time (on
# wall time, 1 s then, they fell ~10 mission seconds apart and wherever the machine's
# load put them: a flight killed 6-20 s in resumed from up to 10 s before the kill,
# and from elsewhere on every run; tests/test_kill_resume.py)
CHECKPOINT_S = 2.0
PORT_POSE = pmt.intern("pose")
# SeedSequence([seed, key]) of the detector's telemetry errors (sim.conditions.PoseReporter)
TELEMETRY_SEED_KEY = 0x7E1E
PORT_SETPOINTS = pmt.intern("setpoints")
PORT_ESTIMATES = pmt.intern("estimates")
PORT_STATUS = pmt.intern("status")


def _nmsgs(block, port):
    """Messages waiting in a block's input queue (C++ or Python block)."""
    return block.to_basic_block().nmsgs(port)



def planner_block_options(options):
    """The planner block's keyword arguments from the mission's Planner options: the
    block takes the survey polygon and no-fly zones as its GRC option strings
    (``polygon_enu`` / ``no_fly_enu``, core.polygon), the Planner as vertex lists."""
    from ..core.polygon import format_polygons_enu
    out = dict(options)
    polygon, no_fly = out.pop("polygon", None), out.pop("no_fly", None)
    if polygon is not None:
        out["polygon_enu"] = format_polygons_enu([polygon])
    if no_fly:
        out["no_fly_enu"] = format_polygons_enu(no_fly)
    return out

class _mission_monitor(gr.basic_block):
    """Feeds the mission's MissionLog with the estimates and the detector's pulses."""

    def __init__(self, log, notify, clock=None):
        gr.basic_block.__init__(self, name="mission_monitor", in_sig=None, out_sig=None)
        self.log = log
        self.notify = notify
        self.clock = clock      # () -> the mission's time (s): when a pulse is heard
        self.n_estimates = 0
        self.n_pulses = 0
        self.latest = {}        # tag -> (x, y) of its latest estimate
        for port, handler in (("estimates", self._on_estimate), ("pulses", self._on_pulse)):
            self.message_port_register_in(pmt.intern(port))
            self.set_msg_handler(pmt.intern(port), handler)

    def _on_estimate(self, msg):
        try:
            est = from_pmt(msg)
            self.latest[int(est["tag"])] = (float(est["x"]), float(est["y"]))
            self.log.note_estimate(est)
        finally:
            self.n_estimates += 1
            self.notify()

    def _on_pulse(self, msg):
        try:
            p = from_pmt(msg)
            self.log.note_detected(int(p["tag"]), p["time"], p.get("rssi_db"),
                                   received_s=None if self.clock is None else self.clock())
        finally:
            self.n_pulses += 1
            self.notify()


class _window_gate(gr.basic_block):
    """Passes windows to the tracker except those of ``frozen`` tags (localized
    ones when the mission does not track after localization, as at pulse
    level) heard farther than ``refine_m`` from the tag's latest estimate
    (``frozen``: tag -> (x, y)); ``frozen`` changes only between lockstep chunks."""

    def __init__(self, notify, refine_m=0.0):
        gr.basic_block.__init__(self, name="window_gate", in_sig=None, out_sig=None)
        self.frozen = {}
        self.refine_m = float(refine_m)
        self.notify = notify
        self.n_handled = 0
        self.n_passed = 0
        self.message_port_register_in(pmt.intern("in"))
        self.message_port_register_out(pmt.intern("out"))
        self.set_msg_handler(pmt.intern("in"), self._on_window)

    def _on_window(self, msg):
        try:
            tag = pmt.dict_ref(msg, pmt.intern("tag"), pmt.PMT_NIL) if pmt.is_dict(msg) else None
            if tag is None or not pmt.is_integer(tag) or self._refines(pmt.to_long(tag), msg):
                self.n_passed += 1
                self.message_port_pub(pmt.intern("out"), msg)
        finally:
            self.n_handled += 1
            self.notify()

    def _refines(self, tag, msg):
        """A window of a tag not frozen, or of a frozen one heard (its newest pulse)
        within ``refine_m`` of the tag's estimate (the pulse engine's rule)."""
        centre = self.frozen.get(tag)
        if centre is None:
            return True
        if self.refine_m <= 0.0:
            return False
        xs = pmt.dict_ref(msg, pmt.intern("x"), pmt.PMT_NIL)
        ys = pmt.dict_ref(msg, pmt.intern("y"), pmt.PMT_NIL)
        if not (pmt.is_f64vector(xs) and pmt.is_f64vector(ys)) or pmt.length(xs) == 0:
            return True                 # the tracker's own validation drops it, counted
        last = pmt.length(xs) - 1
        return refines_localized(self.refine_m, centre,
                                 (pmt.f64vector_ref(xs, last), pmt.f64vector_ref(ys, last)))


class IQMission:
    """The IQ-level closed loop of one MissionSetup; ``run()`` flies it to the end.

    ``parts``: the flowgraph's blocks (source, detector, vehicle, differencer,
    tracker, planner, monitor) for tests and scripts.
    """

    def __init__(self, setup, progress=None, track_after_localized=False, stall_s=STALL_S,
                 record_dir=None, record_datatype="cf32_le", fold_pulses=1,
                 fold_period_s=None, refine_localized_m=REFINE_LOCALIZED_M, record_iq=True,
                 record_force=False, checkpoint_s=CHECKPOINT_S, resume_from=None, resume=None,
                 battery=None):
        """``record_dir``: write the flight record there as a real flight's is
        written (the flight_record block of the B200mini flowgraph on the
        simulated radio: IQ unless not ``record_iq``, the vehicle's poses as a
        MAVLink tlog pose by pose, pulses, estimates, setpoints, the log and
        the configuration; docs/field.md), for ``gyrocopter replay``;
        ``record_force`` overwrites an earlier record there. With a record,
        the tracker and the planner checkpoint into it every ``checkpoint_s``
        seconds of mission time (recordings/checkpoint.py); ``resume_from``: a record
        whose checkpoints they start from (mission/resume.py builds the
        continued scenario; ``resume`` is its description, for the record).
        ``fold_pulses``: the detector's K-pulse mode (docs/detector.md), with
        the tags' jitter as its tolerance; ``fold_period_s`` the fold's period
        (None: the tags' own; "gyration": one turn at the mission's yaw rate;
        mission.setup.detector_fold_kwargs). The tracker then
        admits pulses as late as the folds emit them (TrackerConfig.
        admitting_folds) unless its config asks for more. ``battery``: a
        sim.vehicle.Battery on the simulated vehicle (drained by its flight);
        before each pose the planner gets the battery's time left at the drain
        of the flight home, as the commander's BATTERY_STATUS report (the
        planner block's ``status`` port), and the mission ends when the planner
        is home after its reserve was reached (a sortie of a survey,
        mission/survey.py ``run_iq_survey``)."""
        from .. import (planner, pulse_detector, rssi_differencer, tag_state, tracker,
                        vehicle_simulator)

        if setup.fidelity != "iq":
            raise ValueError(f"IQMission runs IQ-level set-ups, got {setup.fidelity!r}")
        self.setup = setup
        self.progress = progress
        self.track_after_localized = bool(track_after_localized)
        self.refine_localized_m = non_negative("refine_localized_m", refine_localized_m)
        sc = setup.scenario
        rx = sc.receiver
        self.samp_rate = float(rx.samp_rate)
        self.pose_period_s = 1.0 / float(sc.vehicle.telemetry_rate_hz)
        self.waiter = Waiter(stall_s)
        notify = self.waiter.notify
        self.gate = SampleGate()
        self.log = MissionLog(setup)

        src = lockstep_source(sc, self.gate, notify=notify, seed=setup.seeds.seed,
                              duration_s=setup.max_time_s + 1.0, simulator=setup.simulator,
                              buffer_items=SOURCE_BUFFER_ITEMS)
        # expect_pose: hold every pulse until the pose after it (never a pulse
        # without a pose because the first pose came a moment late)
        fold = detector_fold_kwargs(sc, fold_pulses, fold_period_s, setup.yaw_rate_deg)
        tracker_config = setup.tracker.admitting_folds(fold)
        det = pulse_detector(rx.samp_rate, rx.center_freq, list(sc.tag_freqs),
                             pulse_width=max(t.pulse_width_s for t in sc.tags),
                             rssi_offset_db=rx.full_scale_dbm,
                             mount_offset_deg=believed_mount_offset_deg(sc), expect_pose=True,
                             **fold)
        veh = vehicle_simulator(samp_rate=rx.samp_rate, pose_rate_hz=sc.vehicle.telemetry_rate_hz,
                                vehicle=setup.build_vehicle())
        tap = pose_tap(notify)
        diff = rssi_differencer(m=setup.tracker.m, max_gap=setup.tracker.max_gap)
        wgate = _window_gate(notify, self.refine_localized_m)
        # method "rssi" (the ideal baseline) gets the source's own propagation
        # model, terrain included, as its likelihood mean (setup.tracker.rssi_mean_fn)
        self.fold = {"fold_pulses": int(fold_pulses), "fold_period_s": fold_period_s}
        self.resume = dict(resume or {})
        ckpt_kw = {}
        if record_dir is not None:
            from ..recordings import checkpoint as ckpt
            ckpt_kw = {"checkpoint_s": checkpoint_s, "clock_epoch": sc.start_epoch}
            trk_ckpt = os.path.join(str(record_dir), ckpt.TRACKER_FILE)
            pl_ckpt = os.path.join(str(record_dir), ckpt.PLANNER_FILE)
            for path in (trk_ckpt, pl_ckpt):
                if not record_force:
                    refuse_overwrite(path, False, "--force", what="a checkpoint")
        elif resume_from is not None:
            ckpt_kw = {"clock_epoch": sc.start_epoch}
        resume_kw = {} if resume_from is None else {"resume_from": str(resume_from)}
        trk = tracker(tracker_config, **({"checkpoint_path": trk_ckpt} if record_dir else {}),
                      **ckpt_kw, **resume_kw)
        pl = planner(watchdog=False, **({"checkpoint_path": pl_ckpt} if record_dir else {}),
                     **ckpt_kw, **resume_kw, **planner_block_options(setup.planner))
        # a folded pulse is heard (K - 1) fold periods after it came: the
        # released samples bound the stream's time when its message arrives
        mon = _mission_monitor(self.log, notify,
                               clock=lambda: self.gate.released / self.samp_rate)
        for blk in (trk, pl):
            if blk.checkpointer is not None:
                blk.checkpointer.use_clock(lambda: self.gate.released / self.samp_rate)

        tb = self.tb = gr.top_block("gyrocopter_mission")
        tb.connect(src, det)
        tb.connect(src, veh)
        tb.msg_connect(veh, "pose", tap, "pose")
        tb.msg_connect(det, "pulses", diff, "pulses")
        tb.msg_connect(det, "pulses", mon, "pulses")
        tb.msg_connect(diff, "windows", wgate, "in")
        tb.msg_connect(wgate, "out", trk, "windows")
        tb.msg_connect(trk, "estimates", pl, "estimates")
        tb.msg_connect(trk, "estimates", mon, "estimates")
        tb.msg_connect(pl, "setpoints", veh, "setpoints")
        # each tag's carrier, period and rate (docs/detector.md "Tags
        # characterized in flight"), recorded; not fed back into the detector
        # here: the feedback's timing is not part of the lockstep, and a seed
        # must give the same mission
        ts = tag_state(list(sc.tag_freqs), collar_rates(sc.tags))
        tb.msg_connect(det, "pulses", ts, "pulses")
        self._diff_handled = HandledCounter(diff, "pulses", notify)
        self._trk_handled = HandledCounter(trk, "windows", notify)
        self._pl_pose_handled = HandledCounter(pl, "pose", notify)
        self._trk_pose_handled = HandledCounter(trk, "pose", notify)
        self.battery = battery
        if battery is not None:
            veh.model.battery = battery
            self._pl_status_handled = HandledCounter(pl, "status", notify)
            self._n_status = 0
        self.parts = {"source": src, "detector": det, "vehicle": veh, "differencer": diff,
                      "tracker": trk, "planner": pl, "monitor": mon, "window_gate": wgate,
                      "pose_tap": tap, "setup": setup, "log": self.log, "tag_state": ts}
        self.record_dir = None if record_dir is None else str(record_dir)
        if self.record_dir is not None:
            self.parts["recorder"] = self._flight_record(record_datatype, record_iq, record_force)

        self.t = 0.0
        self.n_chunks = 0
        self._poses_delivered = 0
        # telemetry errors of the scenario (sim.conditions): the detector stamps pulses
        # with a late, biased pose; the RF source, the planner and the log see the truth
        self._pose_reporter = (PoseReporter(sc, np.random.SeedSequence(
            [setup.seeds.seed, TELEMETRY_SEED_KEY])) if telemetry_active(sc) else None)
        if resume_from is not None:
            self._note_resumed(trk, mon)

    def _note_resumed(self, trk, mon):
        """Tags the checkpoint had localized are localized from the start (time 0 of
        this flight), and frozen like those localized in flight."""
        for est in trk.estimates():
            mon.latest[int(est["tag"])] = (float(est["x"]), float(est["y"]))
            if est["localized"]:
                self.log.note_estimate(dict(est, time=max(0.0, float(est["time"]))))

    # -- one chunk ---------------------------------------------------------------
    def _advance(self, n_end):
        """Release samples up to n_end and wait until everything they caused is handled."""
        p, until = self.parts, self.waiter.until
        det, veh, tap, mon = p["detector"], p["vehicle"], p["pose_tap"], p["monitor"]
        diff, wgate, trk = p["differencer"], p["window_gate"], p["tracker"]
        self.gate.release(n_end)
        until(lambda: det.nitems_read(0) >= n_end and veh.nitems_read(0) >= n_end,
              lambda: f"the detector ({det.nitems_read(0)}) and the vehicle "
                      f"({veh.nitems_read(0)}) to consume sample {n_end}")
        until(lambda: len(tap.poses) + self._poses_delivered >= veh.n_poses,
              lambda: f"{veh.n_poses} poses from the vehicle")
        n_pulses = det.pulses_detected()
        until(lambda: self._diff_handled.n >= n_pulses and mon.n_pulses >= n_pulses,
              lambda: f"the differencer ({self._diff_handled.n}) and the log "
                      f"({mon.n_pulses}) to handle {n_pulses} pulses")
        until(lambda: wgate.n_handled >= diff.n_windows,
              lambda: f"{diff.n_windows} windows")
        until(lambda: self._trk_handled.n >= wgate.n_passed,
              lambda: f"the tracker to handle {wgate.n_passed} windows")
        until(lambda: mon.n_estimates >= trk.n_estimates
              and _nmsgs(p["planner"], PORT_ESTIMATES) == 0,
              lambda: f"the log and the planner to take {trk.n_estimates} estimates")
        self.t = n_end / self.samp_rate
        self.n_chunks += 1

    def _deliver(self, pose):
        """Hand one vehicle pose to the log, the RF source, the detector and the planner,
        in that order, and wait until the planner's answer has reached the vehicle."""
        p, until = self.parts, self.waiter.until
        det, pl, veh, trk = p["detector"], p["planner"], p["vehicle"], p["tracker"]
        self.log.note_pose(pose)
        p["source"].set_pose(pose)
        msg = to_pmt(pose)
        reported = msg if self._pose_reporter is None else \
            to_pmt(self._pose_reporter.report(pose))     # what the estimator sees
        if self.record_dir is not None:     # the tlog (and the first fix: core:geolocation)
            p["recorder"].to_basic_block()._post(PORT_POSE, msg)
        det.to_basic_block()._post(PORT_POSE, reported)
        self._poses_delivered += 1
        n = self._poses_delivered
        # the tracker first (not hearing is information, estimation/silence.py), and the
        # planner only once the estimates that pose moved have reached it
        trk.to_basic_block()._post(PORT_POSE, reported)
        until(lambda: self._trk_pose_handled.n >= n,
              lambda: f"the tracker to handle pose {n}")
        until(lambda: p["monitor"].n_estimates >= trk.n_estimates
              and _nmsgs(pl, PORT_ESTIMATES) == 0,
              lambda: f"the log and the planner to take {trk.n_estimates} estimates")
        if self.battery is not None:
            self._report_battery(pl)
        pl.to_basic_block()._post(PORT_POSE, msg)
        until(lambda: self._pl_pose_handled.n >= n,
              lambda: f"the planner to handle pose {n}")
        until(lambda: _nmsgs(veh, PORT_SETPOINTS) == 0 and _nmsgs(det, PORT_POSE) == 0,
              lambda: "the vehicle to take its setpoint and the detector its pose")

    def _report_battery(self, pl):
        """The battery's time left, at the drain of the flight home (cruise speed,
        gyrating; the pulse-level survey's figure, docs/planner.md "Endurance"), to
        the planner as the commander's status report; waits until it is handled."""
        planner = pl.planner
        left = self.battery.time_left_s(planner.speed, planner.yaw_rate)
        pl.to_basic_block()._post(PORT_STATUS, to_pmt(
            {"state": "engaged", "battery": {"time_left_s": float(left)}}))
        self._n_status += 1
        n = self._n_status
        self.waiter.until(lambda: self._pl_status_handled.n >= n,
                          lambda: f"the planner to handle battery report {n}")

    @property
    def sortie_over(self):
        """With a battery: the planner is home after its reserve was reached."""
        return self.battery is not None and self.parts["planner"].planner.sortie_over

    @property
    def done(self):
        return (self.t >= self.setup.max_time_s - 1e-9 or self.log.all_localized
                or self.sortie_over)

    def run(self):
        """Fly the mission to its end; returns the MissionResult (fidelity "iq")."""
        setup = self.setup
        tap, trk, wgate = self.parts["pose_tap"], self.parts["tracker"], self.parts["window_gate"]
        # chunk 0 is one sample (the vehicle publishes its first pose there);
        # then one chunk per pose period
        chunk_ends = itertools.chain([1], tick_samples(self.samp_rate, self.pose_period_s))
        wall0 = time.perf_counter()
        next_report = 1.0
        final = None
        stopped = None
        self.tb.start()
        try:
            for n_end in chunk_ends:
                self._advance(n_end)
                if self.done:
                    break
                poses = list(tap.poses)
                tap.poses.clear()       # the tap is idle: every pose of the chunk is in
                for pose in poses:
                    self._deliver(pose)
                if not self.track_after_localized:
                    latest = self.parts["monitor"].latest
                    wgate.frozen = {i: latest[i] for i, x in enumerate(self.log.localized)
                                    if x is not None and i in latest}
                if self.progress is not None and self.t >= next_report:
                    next_report += 1.0
                    self.progress(self.t, setup.max_time_s, self.log.n_localized)
            if self.record_dir is not None:
                self._drain_record()
        except KeyboardInterrupt as exc:     # keep what was flown (MissionIncomplete)
            stopped = exc
            if self.record_dir is not None:  # the record says it was cut short
                self.parts["recorder"].stopped_early = str(exc) or "Ctrl-C"
        finally:
            self.gate.close()
            self.tb.stop()
            self.tb.wait()
        final = trk.estimates()
        wall = time.perf_counter() - wall0
        self.log.note_pose(self.parts["vehicle"].model.pose())
        result = self.log.result(self.t, wall, final,
                               counted_until_s=self.t - REPORT_LATENCY_S,
                               lockstep_period_s=self.pose_period_s,
                               track_after_localized=self.track_after_localized,
                               refine_localized_m=self.refine_localized_m,
                               **planner_settings(self.parts["planner"].planner))
        if self.record_dir is not None:
            self.parts["recorder"].record.note(summary={
                "complete": stopped is None, "mission_time_s": self.t,
                "tags_localized": result.tags_localized, "mean_error_m": result.mean_error_m})
        if stopped is not None:
            stopped_early(result, stopped)
        return result


    def _flight_record(self, datatype, record_iq, force):
        """The flight_record block on the simulated radio, fed like the live flowgraph's."""
        from ..flight_record_block import flight_record
        setup, p, tb = self.setup, self.parts, self.tb
        sc = setup.scenario
        rx, o = sc.receiver, sc.origin
        options = {"max_time_s": setup.max_time_s, "random_start": setup.random_start,
                   "yaw_rate_deg": setup.yaw_rate_deg, "speed": setup.speed,
                   "m": setup.tracker.m, "n_particles": setup.tracker.n_particles,
                   "planner_kwargs": setup.planner,
                   "track_after_localized": self.track_after_localized, **self.fold,
                   "flown_before_s": float(self.resume.get("flown_before_s", 0.0))}
        config = {"mission": {"engine": "iq", "scenario": sc.to_dict(), "method": setup.method,
                              "planner_mode": setup.planner_mode, "seed": setup.seeds.seed,
                              "truth_seed": setup.seeds.truth_seed, "options": options,
                              "resume": self.resume or None, "settings": setup.settings()}}
        rec = flight_record(rx.samp_rate, rx.center_freq, tag_freqs=list(sc.tag_freqs),
                            folder=self.record_dir, record_iq=record_iq, write_tlog=True,
                            config=config, datatype=datatype, force=force,
                            tag_names=[t.name for t in sc.tags], rssi_offset_db=rx.full_scale_dbm,
                            mount_offset_deg=sc.antenna.mount_offset_deg,
                            antenna_pattern=str(sc.antenna.pattern),
                            origin=(o.lat_deg, o.lon_deg, o.alt_m), start_epoch=sc.start_epoch,
                            hw="gr-gyrocopter rf_simulator_source (simulated radio)",
                            description=f"IQ-level mission of scenario '{sc.name}', seed "
                                        f"{setup.seeds.seed}")
        tb.connect(p["source"], rec)
        tb.msg_connect(p["detector"], "pulses", rec, "pulses")
        tb.msg_connect(p["tracker"], "estimates", rec, "estimates")
        tb.msg_connect(p["planner"], "setpoints", rec, "setpoints")
        tb.msg_connect(p["tag_state"], "tag_state", rec, "tag_states")
        # each tag's channel: the clip of its first detection (clips/)
        tb.msg_connect(p["detector"], "channel_iq", rec, "channel_iq")
        return rec

    def _drain_record(self):
        """Wait until the record has every pulse, estimate, tag state and pose of
        the mission (its queue is not part of the lockstep)."""
        rec, mon = self.parts["recorder"], self.parts["monitor"]
        ts = self.parts["tag_state"]
        self.waiter.until(lambda: rec.record.counts["pulses"] >= mon.n_pulses
                          and rec.record.counts["estimates"] >= mon.n_estimates
                          and ts.n_pulses >= mon.n_pulses
                          and rec.record.counts["tag_states"] >= ts.n_states
                          and rec.record.n_poses >= self._poses_delivered,
                          lambda: "the flight record to take every message")


def build_mission(scenario, method="pseudo_bearing", planner_mode=None, seed=0,
                  truth_seed=None, max_time_s=900.0, yaw_rate_deg=None, speed=None, m=None,
                  tracker_overrides=None, planner_kwargs=None, progress=None, random_start=False,
                  track_after_localized=False, record_dir=None, fold_pulses=1,
                  fold_period_s=None, record_options=None, resume_from=None, resume=None,
                  battery=None):
    """The IQMission of a scenario and the options of MissionSetup.from_scenario;
    ``record_dir``: write the flight record there (``record_options``: IQMission's
    record_iq, record_datatype, record_force), ``fold_pulses``, ``fold_period_s``:
    the detector's K-pulse mode, ``resume_from``, ``resume``: the checkpoints to
    start from, ``battery``: the vehicle's (IQMission)."""
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    setup = MissionSetup.from_scenario(
        scenario, method=method, planner_mode=planner_mode, fidelity="iq", seed=seed,
        truth_seed=truth_seed, max_time_s=max_time_s, yaw_rate_deg=yaw_rate_deg, speed=speed,
        m=m, tracker_overrides=tracker_overrides, planner_kwargs=planner_kwargs,
        random_start=random_start)
    return IQMission(setup, progress=progress, track_after_localized=track_after_localized,
                     record_dir=record_dir, fold_pulses=fold_pulses, fold_period_s=fold_period_s,
                     resume_from=resume_from, resume=resume, battery=battery,
                     **(record_options or {}))


def run_iq_mission(scenario, method="pseudo_bearing", planner_mode=None, seed=0,
                   truth_seed=None, max_time_s=900.0, yaw_rate_deg=None, speed=None, m=None,
                   tracker_overrides=None, planner_kwargs=None, progress=None, random_start=False,
                   track_after_localized=False, fold_pulses=1, fold_period_s=None,
                   record_dir=None, record_options=None, resume_from=None, resume=None):
    """Run the IQ-level closed loop; returns a MissionResult with fidelity "iq"
    (``record_dir``, ``record_options``: the flight record; ``resume_from``,
    ``resume``: the checkpoints to start from; build_mission)."""
    return build_mission(scenario, method, planner_mode, seed, truth_seed, max_time_s,
                         yaw_rate_deg, speed, m, tracker_overrides, planner_kwargs, progress,
                         random_start, track_after_localized, record_dir=record_dir,
                         fold_pulses=fold_pulses, fold_period_s=fold_period_s,
                         record_options=record_options, resume_from=resume_from,
                         resume=resume).run()
