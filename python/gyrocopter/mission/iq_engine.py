"""The closed-loop mission as one GNU Radio flowgraph on IQ samples (``--fidelity iq``).

    rf_simulator_source (pose mode) --IQ--> pulse_detector --pulses--> rssi_differencer
            ^        \\--IQ--> vehicle_simulator (clocked by the same samples)
            |                     |  pose -> rf source, detector, planner
      pose  |                     v
            +------------- vehicle_simulator <--setpoints-- planner <--estimates-- tracker
                                                                         ^-- windows --/

Everything runs on sample time (sample / samp_rate), as fast as the two cores
allow; nothing is throttled. A collector block records the estimates, the
pulses and the vehicle path and stops the flowgraph once every tag is
localized (or at ``max_time_s`` of sample time). The set-up (seeds,
ground truth, pulse-level RSSI noise, vehicle, tracker, planner) is
mission.setup.MissionSetup's and the result mission.result.MissionLog's, as
for the pulse-level loop (mission/pulse_engine.py), so both fidelities fly
over the same truth for a given ``truth_seed`` and report the same keys.

Methods: those that need only the directional antenna's pulses
(pseudo_bearing, pseudo_bearing_rolling, rssi, rssi_wrong_model); the
dual-antenna and rotation-for-bearing baselines are pulse-level only (the
detector has no omni channel and no bearing output).
"""
from __future__ import annotations

import threading
import time

import pmt
from gnuradio import gr

from ..pmtdict import from_pmt
from .result import MissionLog
from .setup import MissionSetup

SOURCE_BUFFER_ITEMS = 1 << 17
# The detector reports a pulse once the pose after it has arrived; pulses
# emitted in the last second before the end are not counted (MissionLog.result)
REPORT_LATENCY_S = 1.0


class _mission_monitor(gr.basic_block):
    """Feeds the mission's MissionLog; signals when the mission is over."""

    def __init__(self, log, max_time_s, progress=None):
        gr.basic_block.__init__(self, name="mission_monitor", in_sig=None, out_sig=None)
        self.log = log
        self.max_time_s = max_time_s
        self.progress = progress
        self.sim_time = 0.0
        self.done = threading.Event()
        self._next_report = 1.0
        for port, handler in (("estimates", self._on_estimate), ("pulses", self._on_pulse),
                              ("pose", self._on_pose)):
            self.message_port_register_in(pmt.intern(port))
            self.set_msg_handler(pmt.intern(port), handler)

    def _on_estimate(self, msg):
        self.log.note_estimate(from_pmt(msg))
        if self.log.all_localized:
            self.done.set()

    def _on_pulse(self, msg):
        p = from_pmt(msg)
        self.log.note_detected(int(p["tag"]), p["time"])

    def _on_pose(self, msg):
        p = from_pmt(msg)
        self.sim_time = float(p["time"])
        self.log.note_pose(p)
        if self.progress is not None and self.sim_time >= self._next_report:
            self._next_report += 1.0
            self.progress(self.sim_time, self.max_time_s, self.log.n_localized)
        if self.sim_time >= self.max_time_s:
            self.done.set()


def build_mission_flowgraph(scenario, method="pseudo_bearing", planner_mode="continuous",
                            seed=0, truth_seed=None, max_time_s=900.0, yaw_rate_deg=None,
                            speed=None, m=None, tracker_overrides=None, planner_kwargs=None,
                            progress=None, random_start=False):
    """(top_block, parts dict) of the IQ-level closed loop; see module docstring.

    The set-up (seeds, simulator, vehicle, tracker, planner) is
    mission.setup.MissionSetup's, the same as the pulse-level engine's.
    """
    from .. import planner, pulse_detector, rf_simulator_source, rssi_differencer, tracker, \
        vehicle_simulator

    setup = MissionSetup.from_scenario(
        scenario, method=method, planner_mode=planner_mode, fidelity="iq", seed=seed,
        truth_seed=truth_seed, max_time_s=max_time_s, yaw_rate_deg=yaw_rate_deg, speed=speed,
        m=m, tracker_overrides=tracker_overrides, planner_kwargs=planner_kwargs,
        random_start=random_start)
    sc = setup.scenario
    rx = sc.receiver
    src = rf_simulator_source(sc, mode="pose", seed=setup.seeds.seed,
                              duration_s=setup.max_time_s + 1.0, simulator=setup.simulator)
    det = pulse_detector(rx.samp_rate, rx.center_freq, list(sc.tag_freqs),
                         pulse_width=max(t.pulse_width_s for t in sc.tags),
                         rssi_offset_db=rx.full_scale_dbm,
                         mount_offset_deg=sc.antenna.mount_offset_deg)
    veh = vehicle_simulator(samp_rate=rx.samp_rate, pose_rate_hz=sc.vehicle.telemetry_rate_hz,
                            vehicle=setup.build_vehicle())
    # method "rssi" (the ideal baseline) gets the source's own propagation
    # model, terrain included, as its likelihood mean (setup.tracker.rssi_mean_fn)
    diff = rssi_differencer(m=setup.tracker.m, max_gap=setup.tracker.max_gap)
    trk = tracker(setup.tracker)
    pl = planner(watchdog=False, **setup.planner)
    log = MissionLog(setup)
    mon = _mission_monitor(log, setup.max_time_s, progress=progress)

    # Large source buffers: the Python source's per-call overhead dominates
    # with GNU Radio's default (measured 10x -> 54x real time for the source
    # alone with 2^17 samples, 0.5 s). The vehicle then runs up to a buffer
    # behind the source, which extrapolates the last pose with its velocity
    # and (constant) yaw rate: at 4 m/s^2 that is < 1 m of position error.
    src.set_min_output_buffer(SOURCE_BUFFER_ITEMS)
    tb = gr.top_block("gyrocopter_mission")
    tb.connect(src, det)
    tb.connect(src, veh)
    for sink, port in ((src, "pose"), (det, "pose"), (pl, "pose"), (mon, "pose")):
        tb.msg_connect(veh, "pose", sink, port)
    tb.msg_connect(det, "pulses", diff, "pulses")
    tb.msg_connect(det, "pulses", mon, "pulses")
    tb.msg_connect(diff, "windows", trk, "windows")
    tb.msg_connect(trk, "estimates", pl, "estimates")
    tb.msg_connect(trk, "estimates", mon, "estimates")
    tb.msg_connect(pl, "setpoints", veh, "setpoints")
    parts = {"source": src, "detector": det, "vehicle": veh, "differencer": diff,
             "tracker": trk, "planner": pl, "monitor": mon, "setup": setup, "log": log}
    return tb, parts


def run_iq_mission(scenario, method="pseudo_bearing", planner_mode="continuous", seed=0,
                   truth_seed=None, max_time_s=900.0, yaw_rate_deg=None, speed=None, m=None,
                   tracker_overrides=None, planner_kwargs=None, progress=None, random_start=False):
    """Run the IQ-level closed loop; returns a MissionResult with fidelity "iq"."""
    if isinstance(scenario, str):
        from ..core.scenario import load_scenario
        scenario = load_scenario(scenario)
    tb, parts = build_mission_flowgraph(scenario, method, planner_mode, seed, truth_seed,
                                        max_time_s, yaw_rate_deg, speed, m, tracker_overrides,
                                        planner_kwargs, progress, random_start)
    mon = parts["monitor"]
    finished = threading.Event()

    def wait_flowgraph():
        tb.wait()
        finished.set()
        mon.done.set()

    wall0 = time.perf_counter()
    tb.start()
    waiter = threading.Thread(target=wait_flowgraph, daemon=True)
    waiter.start()
    mon.done.wait()
    if not finished.is_set():
        tb.stop()
    waiter.join(30.0)
    wall = time.perf_counter() - wall0
    log = parts["log"]
    setup = parts["setup"]
    end_t = min(mon.sim_time, setup.max_time_s)
    if log.all_localized:
        end_t = max(x["time_to_localize_s"] for x in log.localized)
    return log.result(end_t, wall, parts["tracker"].estimates(),
                      counted_until_s=end_t - REPORT_LATENCY_S)
