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
localized (or at ``max_time_s`` of sample time). The ground truth (tag
tracks) and the pulse-level RSSI noise use the same seeds as the pulse-level
loop (mission/pulse_engine.py), so both fidelities fly over the same truth for a
given ``truth_seed``.

Methods: those that need only the directional antenna's pulses
(pseudo_bearing, pseudo_bearing_rolling, rssi, rssi_wrong_model); the
dual-antenna and rotation-for-bearing baselines are pulse-level only (the
detector has no omni channel and no bearing output).
"""
from __future__ import annotations

import inspect
import math
import threading
import time

import numpy as np
import pmt
from gnuradio import gr

from ..estimation.windows import DEFAULT_M, DEFAULT_MAX_GAP_S
from ..pmtdict import from_pmt
from .pulse_engine import MissionResult, recorded_tracker_settings, tracker_settings

SOURCE_BUFFER_ITEMS = 1 << 17
IQ_METHODS = ("pseudo_bearing", "pseudo_bearing_rolling", "rssi", "rssi_wrong_model")


class _mission_monitor(gr.basic_block):
    """Records estimates, pulses, truth and poses; signals when the mission is over."""

    def __init__(self, n_tags, max_time_s, path_period_s=1.0, progress=None):
        gr.basic_block.__init__(self, name="mission_monitor", in_sig=None, out_sig=None)
        self.n_tags = n_tags
        self.max_time_s = max_time_s
        self.path_period_s = path_period_s
        self.progress = progress
        self.localized = {}                 # tag -> estimate dict at localization
        self.detected_times = [[] for _ in range(n_tags)]   # pulse times, per tag
        self.emitted_times = [[] for _ in range(n_tags)]
        self.final = {}
        self.path = {"time": [], "x": [], "y": [], "z": [], "yaw": []}
        self.sim_time = 0.0
        self.done = threading.Event()
        self._next_path_t = 0.0
        self._next_report = 1.0
        for port, handler in (("estimates", self._on_estimate), ("pulses", self._on_pulse),
                              ("truth", self._on_truth), ("pose", self._on_pose)):
            self.message_port_register_in(pmt.intern(port))
            self.set_msg_handler(pmt.intern(port), handler)

    def _on_estimate(self, msg):
        est = from_pmt(msg)
        tag = int(est["tag"])
        self.final[tag] = est
        if est["localized"] and tag not in self.localized:
            self.localized[tag] = est
            if len(self.localized) >= self.n_tags:
                self.done.set()

    def _on_pulse(self, msg):
        p = from_pmt(msg)
        if 0 <= p["tag"] < self.n_tags:
            self.detected_times[p["tag"]].append(float(p["time"]))

    def _on_truth(self, msg):
        p = from_pmt(msg)
        if p.get("emitted", True):
            self.emitted_times[int(p["tag"])].append(float(p["time"]))

    def _on_pose(self, msg):
        p = from_pmt(msg)
        self.sim_time = float(p["time"])
        if self.sim_time + 1e-9 >= self._next_path_t:
            self._next_path_t += self.path_period_s
            for k in self.path:
                self.path[k].append(float(p[k]))
        if self.progress is not None and self.sim_time >= self._next_report:
            self._next_report += 1.0
            self.progress(self.sim_time, self.max_time_s, len(self.localized))
        if self.sim_time >= self.max_time_s:
            self.done.set()


def build_mission_flowgraph(scenario, method="pseudo_bearing", planner_mode="continuous",
                            seed=0, truth_seed=None, max_time_s=900.0, yaw_rate_deg=None,
                            speed=None, m=None, tracker_kwargs=None, planner_kwargs=None,
                            progress=None, random_start=False):
    """(top_block, parts dict) of the IQ-level closed loop; see module docstring."""
    from .. import planner, pulse_detector, rf_simulator_source, rssi_differencer, tracker, \
        vehicle_simulator
    from ..sim.pulse_level import PulseLevelSimulator

    if method not in IQ_METHODS:
        raise ValueError(f"method {method!r} is not available at IQ level; use one of "
                         f"{IQ_METHODS} or --fidelity pulse")
    sc = scenario
    v = sc.vehicle
    rx = sc.receiver
    n_tags = len(sc.tags)
    seed = int(seed)
    truth_seed = seed if truth_seed is None else int(truth_seed)
    yaw_rate = float(v.yaw_rate_deg_s if yaw_rate_deg is None else yaw_rate_deg)
    cruise = float(v.speed_m_s if speed is None else speed)

    # Same ground truth and RSSI noise streams as the pulse-level loop
    # (mission/pulse_engine.py), so the two fidelities are paired by truth_seed.
    noise_seq, _ = np.random.SeedSequence([seed, 0x6A11]).spawn(2)
    start_positions = None
    if random_start:
        xmin, xmax, ymin, ymax = sc.area.as_tuple()
        rs = np.random.default_rng(np.random.SeedSequence([truth_seed, 0x57A7]))
        start_positions = np.column_stack([rs.uniform(xmin, xmax, n_tags),
                                           rs.uniform(ymin, ymax, n_tags)])
    pulse_sim = PulseLevelSimulator(sc, rng=np.random.default_rng(noise_seq),
                                    track_seed=np.random.SeedSequence([truth_seed, 0x7EAC]),
                                    start_positions=start_positions)
    src = rf_simulator_source(sc, mode="pose", seed=seed, duration_s=max_time_s + 1.0,
                              simulator=pulse_sim)
    det = pulse_detector(rx.samp_rate, rx.center_freq, list(sc.tag_freqs),
                         pulse_width=max(t.pulse_width_s for t in sc.tags),
                         rssi_offset_db=rx.full_scale_dbm,
                         mount_offset_deg=sc.antenna.mount_offset_deg)
    veh = vehicle_simulator(samp_rate=rx.samp_rate, x=v.x, y=v.y, z=v.altitude_m,
                            yaw_deg=v.yaw_deg, pose_rate_hz=v.telemetry_rate_hz,
                            max_speed=max(v.max_speed_m_s, cruise), max_accel=v.max_accel_m_s2,
                            velocity_tau_s=v.velocity_tau_s, yaw_rate_tau_s=v.yaw_rate_tau_s,
                            max_yaw_rate_deg=max(v.max_yaw_rate_deg_s, abs(yaw_rate)))
    # method "rssi" (the ideal baseline) gets the source's own propagation
    # model, terrain included, as its likelihood mean (rssi_mean_fn)
    tk = tracker_settings(sc, method, m, seed, tracker_kwargs, simulator=pulse_sim)
    tk.setdefault("m", DEFAULT_M)
    tk.setdefault("max_gap", DEFAULT_MAX_GAP_S)
    accepted = inspect.signature(tracker.__init__).parameters
    ignored = sorted(k for k in tk if k not in accepted)
    if ignored:
        raise ValueError(f"tracker_kwargs {ignored} are not parameters of the tracker block")
    diff = rssi_differencer(m=tk["m"], max_gap=tk["max_gap"])
    trk = tracker(**tk)
    pk = {"mode": planner_mode, "speed": cruise, "yaw_rate_deg": yaw_rate,
          "area": sc.area.as_tuple(), "altitude": v.altitude_m, "max_accel": v.max_accel_m_s2,
          "sigma_q": sc.estimator.sigma_q_m, "n_tags": n_tags, "watchdog": False}
    pk.update(planner_kwargs or {})
    pl = planner(**pk)
    mon = _mission_monitor(n_tags, max_time_s, progress=progress)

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
    tb.msg_connect(src, "truth", mon, "truth")
    tb.msg_connect(diff, "windows", trk, "windows")
    tb.msg_connect(trk, "estimates", pl, "estimates")
    tb.msg_connect(trk, "estimates", mon, "estimates")
    tb.msg_connect(pl, "setpoints", veh, "setpoints")
    parts = {"source": src, "detector": det, "vehicle": veh, "differencer": diff,
             "tracker": trk, "planner": pl, "monitor": mon, "tracker_kwargs": tk,
             "seed": seed, "truth_seed": truth_seed, "yaw_rate_deg": yaw_rate, "speed": cruise}
    return tb, parts


def run_iq_mission(scenario, method="pseudo_bearing", planner_mode="continuous", seed=0,
                   truth_seed=None, max_time_s=900.0, yaw_rate_deg=None, speed=None, m=None,
                   tracker_kwargs=None, planner_kwargs=None, progress=None, random_start=False):
    """Run the IQ-level closed loop; returns a MissionResult with fidelity "iq"."""
    if isinstance(scenario, str):
        from ..core.scenario import load_scenario
        scenario = load_scenario(scenario)
    tb, parts = build_mission_flowgraph(scenario, method, planner_mode, seed, truth_seed,
                                        max_time_s, yaw_rate_deg, speed, m, tracker_kwargs,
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
    return _result(scenario, method, planner_mode, parts, wall, max_time_s)


def _result(sc, method, planner_mode, parts, wall, max_time_s):
    from ..estimation.tracker import nees
    mon = parts["monitor"]
    sim = parts["source"].sim
    n_tags = len(sc.tags)
    end_t = min(mon.sim_time, max_time_s)
    if len(mon.localized) == n_tags:
        end_t = max(e["time"] for e in mon.localized.values())
    truth_end = sim.tag_positions(end_t)
    # Detection rate over pulses older than 1 s at the end: the flowgraph is
    # stopped with messages in flight, and the detector holds a pulse until
    # the pose after it has arrived.
    cutoff = end_t - 1.0
    detected = [sum(t <= cutoff for t in ts) for ts in mon.detected_times]
    emitted = [sum(t <= cutoff for t in ts) for ts in mon.emitted_times]
    tags = []
    for i in range(n_tags):
        est = mon.localized.get(i)
        entry = {"tag": i, "name": sc.tags[i].name, "localized": est is not None,
                 "time_to_localize_s": None, "error_m": None, "nees": None,
                 "estimate_at_localization": est,
                 "detection_rate": float(detected[i] / emitted[i]) if emitted[i] else 0.0,
                 "n_pulses": len(mon.detected_times[i]), "final_estimate": mon.final.get(i),
                 "true_final": [float(truth_end[i, 0]), float(truth_end[i, 1])]}
        if est is not None:
            truth = sim.tag_positions(est["time"])[i, :2]
            entry.update(time_to_localize_s=float(est["time"]),
                         error_m=float(math.hypot(est["x"] - truth[0], est["y"] - truth[1])),
                         nees=nees(est, truth))
        tags.append(entry)
    tracks = [{"time": [], "x": [], "y": []} for _ in range(n_tags)]
    for t in mon.path["time"]:
        pos = sim.tag_positions(t)
        for i, tr in enumerate(tracks):
            tr["time"].append(t)
            tr["x"].append(float(pos[i, 0]))
            tr["y"].append(float(pos[i, 1]))
    tk = parts["tracker_kwargs"]
    settings = {"yaw_rate_deg": parts["yaw_rate_deg"], "speed": parts["speed"],
                "m": tk.get("m"), "max_time_s": max_time_s,
                "tracker": recorded_tracker_settings(tk)}
    return MissionResult(method=method, planner_mode=planner_mode, seed=parts["seed"],
                         truth_seed=parts["truth_seed"], scenario=sc.name, settings=settings,
                         tags=tags, mission_time_s=float(end_t), wall_time_s=float(wall),
                         vehicle_path=mon.path, true_tracks=tracks, fidelity="iq",
                         terrain=sim.terrain)
