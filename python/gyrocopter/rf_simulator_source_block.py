"""GNU Radio block: the scenario simulator as an IQ source, for closed loops.

A thin adapter over ``sim.pulse_level.PulseLevelSimulator`` (which pulses,
at what RSSI, for the vehicle's pose) and ``sim.iq_level.IQSynthesizer``
(their complex baseband plus noise and impairments). The stream's clock is
sample index / samp_rate from 0, the receiver clock the pulse_detector uses
when there is no rx_time tag, so the pulses it finds line up with poses
stamped on the same clock.

Two ways to know where the antenna is:

* ``mode='pose'``: `pose` messages (from vehicle_simulator or
  mavlink_telemetry; the closed loop) give the vehicle pose; each pulse uses
  the latest one, extrapolated to the pulse time with its velocities. Until
  the first pose arrives the vehicle is at the scenario's start pose.
* ``mode='scripted'``: the block flies the scenario's scripted path itself
  and publishes the poses on `telemetry` (at the scenario's telemetry rate).

Every simulated pulse (with its ground truth) is published on `truth`.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pmt
from gnuradio import gr

from .core.messages import MessageError, validate_pose
from .pmtdict import from_pmt, to_pmt
from .sim.iq_level import IQSynthesizer
from .sim.pulse_level import PulseLevelSimulator, batch_to_dicts
from .core.scenario import Scenario, load_scenario
from .sim.trajectory import PoseTrack
from .sim.vehicle import scripted_path_from_scenario, vehicle_from_scenario

MODES = ("pose", "scripted")


class rf_simulator_source(gr.sync_block):
    """Complex baseband of the scenario's tags as seen from the vehicle.

    Parameters
    ----------
    scenario : scenario YAML path, bundled name ('paper_sim', 'field_trial')
        or a core.scenario.Scenario.
    mode : 'pose' (driven by `pose` messages) or 'scripted' (flies the
        scenario's path and publishes `telemetry`).
    seed : RNG seed of noise and phases (-1: the scenario's seed).
    duration_s : stop after this many seconds of samples (0: endless).
    realtime : throttle the stream to wall-clock time (needed when the poses
        come from something running in real time).
    simulator : an existing sim.pulse_level.PulseLevelSimulator to draw the
        pulses from (None: one built from the scenario and seed), so that an
        IQ-level run shares its ground truth and RSSI noise with a
        pulse-level run of the same seeds.
    buffer_items : minimum output buffer (items); large buffers cut the
        scheduler's per-call overhead (the source runs ~5x faster at 2^17).
    """

    def __init__(self, scenario="paper_sim", mode="pose", seed=-1, duration_s=0.0,
                 realtime=False, simulator=None, buffer_items=1 << 17):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if not (duration_s >= 0 and math.isfinite(duration_s)):
            raise ValueError(f"duration_s must be >= 0 (0 = endless), got {duration_s!r}")
        if not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed must be an integer (-1: the scenario's), got {seed!r}")
        gr.sync_block.__init__(self, name="rf_simulator_source", in_sig=None,
                               out_sig=[np.complex64])
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        sc = self.scenario
        seed = sc.seed if seed < 0 else int(seed)
        noise_seq, iq_seq = np.random.SeedSequence([seed, 7]).spawn(2)
        self.sim = simulator if simulator is not None else \
            PulseLevelSimulator(sc, rng=np.random.default_rng(noise_seq))
        if buffer_items > 0:
            self.set_min_output_buffer(int(buffer_items))
        self.synth = IQSynthesizer(sc, rng=np.random.default_rng(iq_seq))
        self.samp_rate = sc.receiver.samp_rate
        self.mode = mode
        self.realtime = bool(realtime)
        self.total = int(round(duration_s * self.samp_rate)) if duration_s > 0 else None
        self.max_width = max(t.pulse_width_s for t in sc.tags)
        self._n0 = 0
        self._t_done = 0.0
        self._wall0 = None
        self._lock = threading.Lock()
        start = vehicle_from_scenario(sc).pose()
        self._pose = start
        self.n_poses_in = 0
        if mode == "scripted":
            self._vehicle = vehicle_from_scenario(sc)
            self._path = scripted_path_from_scenario(sc)
            self._dt = 1.0 / sc.vehicle.telemetry_rate_hz
            self._vehicle.command(*self._path.command(self._vehicle))
        self.port_pose = pmt.intern("pose")
        self.port_truth = pmt.intern("truth")
        self.port_telemetry = pmt.intern("telemetry")
        self.message_port_register_in(self.port_pose)
        self.set_msg_handler(self.port_pose, self._on_pose)
        self.message_port_register_out(self.port_truth)
        self.message_port_register_out(self.port_telemetry)
        self._history = []

    # -- poses ---------------------------------------------------------------
    def _on_pose(self, msg):
        try:
            self.set_pose(from_pmt(msg))
        except (MessageError, ValueError) as exc:
            self.logger.warn(f"dropping malformed pose: {exc}")

    def set_pose(self, pose):
        """Use this pose (a pose dict, validated) from the next block of samples on:
        what a `pose` message does, for a caller that must know when it takes
        effect (the IQ-level mission's lockstep, mission/iq_engine.py)."""
        pose = validate_pose(dict(pose))
        with self._lock:
            self._pose = dict(pose)
            self.n_poses_in += 1

    def _scripted_poses(self, t_start, t_end):
        """Fly the scripted path up to t_end, publishing each pose on
        `telemetry`; PoseTrack of the poses spanning [t_start, t_end]."""
        v = self._vehicle
        if not self._history:
            self._history.append(v.pose())
            self.message_port_pub(self.port_telemetry, to_pmt(self._history[-1]))
        while v.t < t_end:
            v.step(self._dt)
            v.command(*self._path.command(v))
            self._history.append(v.pose())
            self.message_port_pub(self.port_telemetry, to_pmt(self._history[-1]))
        # keep the last pose at or before t_start, so every pulse time in
        # (t_start, t_end] lies between two poses
        while len(self._history) > 1 and self._history[1]["time"] <= t_start:
            self._history.pop(0)
        rows = self._history
        cols = {k: np.array([r[k] for r in rows]) for k in rows[0]}
        return PoseTrack(cols["time"], cols["x"], cols["y"], cols["z"], cols["yaw"],
                         vx=cols["vx"], vy=cols["vy"], vz=cols["vz"], yaw_rate=cols["yaw_rate"])

    # -- stream ----------------------------------------------------------------
    def work(self, input_items, output_items):
        out = output_items[0]
        n = len(out)
        if self.total is not None:
            n = min(n, self.total - self._n0)
            if n <= 0:
                return -1   # WORK_DONE
        t1 = (self._n0 + n) / self.samp_rate
        # every pulse that starts before the end of this block must be queued
        t_query = t1 + self.max_width
        if t_query > self._t_done:
            if self.mode == "scripted":
                source = self._scripted_poses(self._t_done, t_query)
            else:
                with self._lock:
                    source = dict(self._pose)
            batch = self.sim.simulate(self._t_done, t_query, source)
            self.synth.add_batch(batch, self.sim)
            for d in batch_to_dicts(batch):
                self.message_port_pub(self.port_truth, to_pmt(d))
            self._t_done = t_query
        out[:n] = self.synth.render(self._n0, n)
        self._n0 += n
        if self.realtime:
            if self._wall0 is None:
                self._wall0 = time.monotonic()
            delay = self._wall0 + t1 - time.monotonic()
            if delay > 0:
                time.sleep(min(delay, 1.0))
        return n
