"""Closed-loop mission at pulse level, pure Python (no GNU Radio).

scenario -> vehicle -> pulses -> tracker -> planner -> setpoints -> vehicle,
stepped on simulated time (``control_dt_s``, 10 Hz like the real commander),
so a 5-tag mission of several hundred seconds runs in seconds of wall time.
This is the engine of ``gyrocopter mission --fidelity pulse`` and of the
Monte Carlo benchmark; its interface is documented at the top of
docs/planner.md.

Per control step of length dt:

1. the pulse-level simulator (sim/pulse_level.py) draws every pulse emitted
   in (t, t + dt], at the vehicle pose extrapolated from the start of the
   step with its velocity and yaw rate (the yaw rate is constant within a
   step, so the heading at each pulse is exact to the first-order lag);
2. the tracker takes each detected pulse (or, for rotation-for-bearing, one
   bearing per full turn);
3. the planner takes every new estimate and the pose and returns a setpoint;
4. the vehicle model follows it for dt.

Seeds: ``truth_seed`` fixes the tag tracks and pulse schedule (and the
random start positions when ``random_start``), ``seed`` fixes the
measurement noise, the particle filters and the bearing noise, so runs of
different methods with the same ``truth_seed`` are paired on one ground truth.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from ..core.frames import bearing_to, wrap_pi
from ..estimation.tracker import MultiTagTracker, nees
from ..planning.planner import Planner
from ..sim.pulse_level import PulseLevelSimulator, batch_to_dicts
from ..core.scenario import load_scenario
from ..sim.vehicle import MultirotorModel

METHODS = ("pseudo_bearing", "pseudo_bearing_rolling", "rssi", "rssi_wrong_model",
           "dual_antenna", "bearing")

# rotation-for-bearing baseline (paper "Simulation Based Comparisons")
BEARING_ROTATION_S = 10.0        # one full turn per bearing
BEARING_SIGMA_DEG = 9.0          # bearing noise (1 sd)
BEARING_MIN_PULSES = 3           # pulses heard during a turn to take a bearing


@dataclass
class MissionResult:
    """Outcome of one closed-loop mission (see docs/planner.md for every key)."""
    method: str
    planner_mode: str
    seed: int
    truth_seed: int
    scenario: str
    settings: dict
    tags: list
    mission_time_s: float
    wall_time_s: float
    vehicle_path: dict = field(default_factory=dict)
    true_tracks: list = field(default_factory=list)
    fidelity: str = "pulse"
    terrain: object = field(default=None, repr=False, compare=False)   # for maps; not serialised

    @property
    def all_localized(self):
        return all(t["localized"] for t in self.tags)

    @property
    def time_all_localized_s(self):
        if not self.tags or not self.all_localized:
            return None
        return max(t["time_to_localize_s"] for t in self.tags)

    @property
    def tags_localized(self):
        return sum(1 for t in self.tags if t["localized"])

    @property
    def mean_error_m(self):
        errors = [t["error_m"] for t in self.tags if t["localized"]]
        return float(np.mean(errors)) if errors else None

    @property
    def realtime_factor(self):
        return self.mission_time_s / self.wall_time_s if self.wall_time_s > 0 else None

    def to_dict(self):
        return {
            "method": self.method, "planner_mode": self.planner_mode, "seed": self.seed,
            "truth_seed": self.truth_seed, "scenario": self.scenario, "fidelity": self.fidelity,
            "settings": _jsonable(self.settings), "tags": _jsonable(self.tags),
            "all_localized": self.all_localized, "tags_localized": self.tags_localized,
            "time_all_localized_s": self.time_all_localized_s,
            "mission_time_s": self.mission_time_s, "mean_error_m": self.mean_error_m,
            "wall_time_s": self.wall_time_s, "realtime_factor": self.realtime_factor,
            "vehicle_path": _jsonable(self.vehicle_path),
            "true_tracks": _jsonable(self.true_tracks),
        }


def _jsonable(value):
    """numpy scalars/arrays -> Python floats/lists, recursively."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


# what MissionResult.settings records in place of the exact model's callable
EXACT_RSSI_MODEL = "simulator (PulseLevelSimulator.rssi_mean_function: true P, n, d0, height, terrain)"


def tracker_settings(scenario, method, m=None, seed=0, tracker_kwargs=None, simulator=None):
    """MultiTagTracker keyword arguments for a method on a scenario.

    The estimator is told what the scenario's ``estimator`` section says
    (the paper's mismatched P = 10 dBm, n = 2) except for "rssi", the ideal
    baseline ("RSSI-only with the exact model"): given the mission's
    ``simulator`` (sim.pulse_level.PulseLevelSimulator) it gets the
    simulator's own noise-free received power as its likelihood mean
    (``rssi_mean_fn``: each tag's true P, n, d0 and height, the antenna
    pattern and the knife-edge terrain loss over the same DEM); the true P,
    n, d0 and tag height of the first tag are passed too, and are the
    whole model when no simulator is given (no terrain). "rssi_wrong_model"
    keeps P = 10 dBm, n = 2 and no terrain.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    est = scenario.estimator
    model = {"rssi_wrong_model": "rssi"}.get(method, method)
    kwargs = {"model": model, "area": scenario.area.as_tuple(), "sigma_db": est.sigma_db,
              "sigma_q": est.sigma_q_m, "pattern": scenario.antenna.pattern,
              "localized_det": est.localized_det, "seed": int(seed),
              "n_tags": len(scenario.tags), "omni_gain_db": scenario.antenna.omni_gain_db}
    if m is not None:
        kwargs["m"] = int(m)
    if method == "rssi":
        tag = scenario.tags[0]
        kwargs.update(rssi_power_dbm=tag.power_dbm, rssi_pathloss_n=tag.pathloss_n,
                      rssi_d0=tag.ref_distance_m, tag_z=tag.height_m)
        if simulator is not None:
            kwargs["rssi_mean_fn"] = simulator.rssi_mean_function()
    elif method == "rssi_wrong_model":
        kwargs.update(rssi_power_dbm=10.0, rssi_pathloss_n=2.0)
    kwargs.update(tracker_kwargs or {})
    return kwargs


def recorded_tracker_settings(tracker_kwargs):
    """The tracker keywords as MissionResult.settings["tracker"] records them
    (JSON-able: no pattern table, prior or callable)."""
    out = {k: v for k, v in tracker_kwargs.items() if k not in ("pattern", "prior", "rssi_mean_fn")}
    if tracker_kwargs.get("rssi_mean_fn") is not None:
        out["rssi_mean_fn"] = EXACT_RSSI_MODEL
    return out


class ClosedLoopMission:
    """One mission, stepped explicitly (``step()``) or run to the end (``run()``).

    Exposed so that tests and the IQ-level flowgraph can look inside:
    ``vehicle``, ``planner``, ``tracker``, ``simulator``, ``t``.
    """

    def __init__(self, scenario, method="pseudo_bearing", planner_mode="continuous", seed=0,
                 truth_seed=None, max_time_s=900.0, yaw_rate_deg=None, speed=None, m=None,
                 tracker_kwargs=None, planner_kwargs=None, control_dt_s=0.1,
                 random_start=False, track_after_localized=False, path_rate_hz=1.0):
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if not (max_time_s > 0):
            raise ValueError(f"max_time_s must be > 0, got {max_time_s!r}")
        if not (0 < control_dt_s <= 1.0):
            raise ValueError(f"control_dt_s must be in (0, 1] s, got {control_dt_s!r}")
        self.scenario = sc = scenario
        self.method = method
        self.planner_mode = planner_mode
        self.seed = int(seed)
        self.truth_seed = int(seed if truth_seed is None else truth_seed)
        self.max_time_s = float(max_time_s)
        self.dt = float(control_dt_s)
        self.track_after_localized = bool(track_after_localized)
        v = sc.vehicle
        self.yaw_rate_deg = float(v.yaw_rate_deg_s if yaw_rate_deg is None else yaw_rate_deg)
        self.speed = float(v.speed_m_s if speed is None else speed)
        self.m = m
        n_tags = len(sc.tags)
        self.n_tags = n_tags

        seeds = np.random.SeedSequence([self.seed, 0x6A11])
        noise_seq, bearing_seq = seeds.spawn(2)
        track_seq = np.random.SeedSequence([self.truth_seed, 0x7EAC])
        start_positions = None
        if random_start:
            xmin, xmax, ymin, ymax = sc.area.as_tuple()
            rs = np.random.default_rng(np.random.SeedSequence([self.truth_seed, 0x57A7]))
            start_positions = np.column_stack([rs.uniform(xmin, xmax, n_tags),
                                               rs.uniform(ymin, ymax, n_tags)])
        self.simulator = PulseLevelSimulator(sc, rng=np.random.default_rng(noise_seq),
                                             track_seed=track_seq,
                                             start_positions=start_positions)
        self._bearing_rng = np.random.default_rng(bearing_seq)
        self.tracker_kwargs = tracker_settings(sc, method, m, self.seed, tracker_kwargs,
                                               simulator=self.simulator)
        self.tracker = MultiTagTracker(**self.tracker_kwargs)
        self.vehicle = MultirotorModel(
            x=v.x, y=v.y, z=v.altitude_m, yaw=math.radians(v.yaw_deg),
            max_speed=max(v.max_speed_m_s, self.speed), max_accel=v.max_accel_m_s2,
            velocity_tau_s=v.velocity_tau_s, yaw_rate_tau_s=v.yaw_rate_tau_s,
            max_yaw_rate_deg=max(v.max_yaw_rate_deg_s, abs(self.yaw_rate_deg), 36.0), t=0.0)
        pk = {"mode": planner_mode, "speed": self.speed, "yaw_rate_deg": self.yaw_rate_deg,
              "area": sc.area.as_tuple(), "altitude": v.altitude_m,
              "max_accel": v.max_accel_m_s2, "sigma_q": sc.estimator.sigma_q_m,
              "n_tags": n_tags, "pose_timeout_s": 2.0}
        pk.update(planner_kwargs or {})
        self.planner = Planner(**pk)

        self.t = 0.0
        self.emitted = np.zeros(n_tags, dtype=int)
        self.detected = np.zeros(n_tags, dtype=int)
        self.localized = [None] * n_tags      # per tag: dict at the moment of localization
        self.path_period_s = 1.0 / path_rate_hz
        self._next_path_t = 0.0
        self.path = {"time": [], "x": [], "y": [], "z": [], "yaw": []}
        self.tracks = [{"time": [], "x": [], "y": []} for _ in range(n_tags)]
        # rotation-for-bearing state machine: "rotate" (10 s turn) | "move"
        self._bearing_phase = "rotate"
        self._phase_end = BEARING_ROTATION_S
        self._turn_pulses = [[] for _ in range(n_tags)]
        self.setpoint = None

    # -- pieces --------------------------------------------------------------
    @property
    def done(self):
        return self.t >= self.max_time_s - 1e-9 or all(x is not None for x in self.localized)

    def _record(self):
        if self.t + 1e-9 < self._next_path_t:
            return
        self._next_path_t += self.path_period_s
        p = self.vehicle.pose()
        for k in ("time", "x", "y", "z", "yaw"):
            self.path[k].append(float(p[k]))
        truth = self.simulator.tag_positions(self.t)
        for i, tr in enumerate(self.tracks):
            tr["time"].append(self.t)
            tr["x"].append(float(truth[i, 0]))
            tr["y"].append(float(truth[i, 1]))

    def _note_estimate(self, est):
        """Record localization (time, error, NEES against the truth at that time)."""
        tag = int(est["tag"])
        self.planner.update_estimate(est)
        if est["localized"] and self.localized[tag] is None:
            truth = self.simulator.tag_positions(est["time"])[tag, :2]
            self.localized[tag] = {
                "time_to_localize_s": float(est["time"]),
                "error_m": float(math.hypot(est["x"] - truth[0], est["y"] - truth[1])),
                "nees": nees(est, truth), "estimate": dict(est)}

    def _pulses(self, t0, t1, pose):
        """Detected pulse dicts in (t0, t1], counting emitted/detected per tag."""
        batch = self.simulator.simulate(t0, t1, pose)
        if batch["time"].size == 0:
            return []
        tags = batch["tag"]
        np.add.at(self.emitted, tags[batch["emitted"]], 1)
        np.add.at(self.detected, tags[batch["detected"]], 1)
        return batch_to_dicts(batch, batch["detected"])

    def _feed_pulses(self, pulses):
        for pulse in pulses:
            tag = pulse["tag"]
            if self.localized[tag] is not None and not self.track_after_localized:
                continue
            est = self.tracker.process_pulse(pulse)
            if est is not None:
                self._note_estimate(est)

    # -- rotation-for-bearing --------------------------------------------------
    def _bearing_setpoint(self, pose):
        """Stop and turn 360 deg in 10 s, take one bearing per tag heard, then fly."""
        if self.t + 1e-9 >= self._phase_end:
            if self._bearing_phase == "rotate":
                self._take_bearings(pose)
                self._bearing_phase = "move"
                self._phase_end = self.t + self.planner.step_s
            else:
                self._bearing_phase = "rotate"
                self._phase_end = self.t + BEARING_ROTATION_S
                self._turn_pulses = [[] for _ in range(self.n_tags)]
        sp = self.planner.setpoint(pose, self.t)
        if self._bearing_phase == "rotate":
            sp = dict(sp, vx=0.0, vy=0.0, yaw_rate=2.0 * math.pi / BEARING_ROTATION_S)
            self.planner.override_command(self.t, 0.0, 0.0)
        else:
            sp = dict(sp, yaw_rate=0.0)
        return sp

    def _take_bearings(self, pose):
        sigma = math.radians(BEARING_SIGMA_DEG)
        truth = self.simulator.tag_positions(self.t)
        for tag, heard in enumerate(self._turn_pulses):
            if len(heard) < BEARING_MIN_PULSES:
                continue
            if self.localized[tag] is not None and not self.track_after_localized:
                continue
            true_bearing = float(bearing_to(truth[tag, 0], truth[tag, 1], pose["x"], pose["y"]))
            meas = {"tag": tag, "time": self.t, "x": float(pose["x"]), "y": float(pose["y"]),
                    "bearing_rad": float(wrap_pi(true_bearing + sigma * self._bearing_rng.standard_normal())),
                    "sigma_rad": sigma}
            est = self.tracker.process_bearing(meas)
            if est is not None:
                self._note_estimate(est)

    # -- one control step --------------------------------------------------------
    def step(self):
        pose = self.vehicle.pose()
        self._record()
        t0, t1 = self.t, min(self.t + self.dt, self.max_time_s)
        if self.method == "bearing":
            sp = self._bearing_setpoint(pose)
        else:
            sp = self.planner.setpoint(pose, t0)
        self.setpoint = sp
        self.vehicle.command(sp["vx"], sp["vy"], sp["vz"], sp["yaw_rate"])
        # pulses of (t0, t1] at the pose extrapolated with the commanded motion
        # (the vehicle's own velocity/yaw rate at t0, the model's state)
        pulses = self._pulses(t0, t1, pose)
        if self.method == "bearing":
            if self._bearing_phase == "rotate":
                for p in pulses:
                    self._turn_pulses[p["tag"]].append(p)
        else:
            self._feed_pulses(pulses)
        self.vehicle.step(t1 - t0)
        self.t = t1

    def run(self, progress=None):
        wall0 = _time.perf_counter()
        next_report = 1.0
        while not self.done:
            self.step()
            if progress is not None and self.t >= next_report:
                next_report += 1.0
                progress(self.t, self.max_time_s, sum(x is not None for x in self.localized))
        self._record()
        return self.result(_time.perf_counter() - wall0)

    def result(self, wall_time_s):
        tags = []
        final = {e["tag"]: e for e in self.tracker.estimates()}
        truth = self.simulator.tag_positions(self.t)
        for i in range(self.n_tags):
            loc = self.localized[i]
            tags.append({
                "tag": i, "name": self.scenario.tags[i].name,
                "localized": loc is not None,
                "time_to_localize_s": None if loc is None else loc["time_to_localize_s"],
                "error_m": None if loc is None else loc["error_m"],
                "nees": None if loc is None else loc["nees"],
                "estimate_at_localization": None if loc is None else loc["estimate"],
                "detection_rate": float(self.detected[i] / self.emitted[i]) if self.emitted[i] else 0.0,
                "n_pulses": int(self.detected[i]),
                "final_estimate": final.get(i),
                "true_final": [float(truth[i, 0]), float(truth[i, 1])],
            })
        settings = {"yaw_rate_deg": self.yaw_rate_deg, "speed": self.speed,
                    "m": self.tracker_kwargs.get("m"), "max_time_s": self.max_time_s,
                    "control_dt_s": self.dt,
                    "tracker": recorded_tracker_settings(self.tracker_kwargs)}
        return MissionResult(method=self.method, planner_mode=self.planner_mode, seed=self.seed,
                             truth_seed=self.truth_seed, scenario=self.scenario.name,
                             settings=settings, tags=tags, mission_time_s=float(self.t),
                             wall_time_s=float(wall_time_s), vehicle_path=self.path,
                             true_tracks=self.tracks, terrain=self.simulator.terrain)


def run_mission(scenario, method="pseudo_bearing", planner_mode="continuous", seed=0,
                truth_seed=None, max_time_s=900.0, yaw_rate_deg=None, speed=None, m=None,
                tracker_kwargs=None, planner_kwargs=None, progress=None, **options):
    """Run one closed-loop mission at pulse level; returns a MissionResult.

    ``scenario``: a core.scenario.Scenario (or a path to a YAML file).
    Further ``options`` go to ClosedLoopMission (control_dt_s, random_start,
    track_after_localized, path_rate_hz).
    """
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    mission = ClosedLoopMission(scenario, method=method, planner_mode=planner_mode, seed=seed,
                                truth_seed=truth_seed, max_time_s=max_time_s,
                                yaw_rate_deg=yaw_rate_deg, speed=speed, m=m,
                                tracker_kwargs=tracker_kwargs, planner_kwargs=planner_kwargs,
                                **options)
    return mission.run(progress=progress)
