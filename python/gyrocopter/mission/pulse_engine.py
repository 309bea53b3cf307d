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

Seeds, simulator, vehicle, tracker and planner come from
mission.setup.MissionSetup (the same set-up as the IQ-level engine, whose
module docstring says what each seed fixes), the result from
mission.result.MissionLog (the same result builder).
"""
from __future__ import annotations

import math
import time as _time

from ..core.frames import bearing_to, wrap_pi
from ..core.scenario import load_scenario
from ..core.validate import non_negative
from ..estimation.tracker import MultiTagTracker
from ..planning.informative import make_planner
from ..sim.pulse_level import batch_to_dicts
from .result import MissionLog, planner_settings, stopped_early
from .setup import (BEARING_MIN_PULSES, BEARING_ROTATION_S, BEARING_SIGMA_DEG,
                    REFINE_LOCALIZED_M, MissionSetup, refines_localized)


class ClosedLoopMission:
    """One mission, stepped explicitly (``step()``) or run to the end (``run()``).

    Built from a mission.setup.MissionSetup (``setup``; or from a scenario
    and the options of MissionSetup.from_scenario). Exposed so that tests
    can look inside: ``vehicle``, ``planner``, ``tracker``, ``simulator``,
    ``log`` (mission.result.MissionLog), ``t``.
    """

    def __init__(self, scenario=None, method="pseudo_bearing", planner_mode=None, seed=0,
                 truth_seed=None, max_time_s=900.0, yaw_rate_deg=None, speed=None, m=None,
                 tracker_overrides=None, planner_kwargs=None, control_dt_s=0.1,
                 random_start=False, track_after_localized=False, path_rate_hz=1.0, setup=None,
                 refine_localized_m=REFINE_LOCALIZED_M):
        if not (0 < control_dt_s <= 1.0):
            raise ValueError(f"control_dt_s must be in (0, 1] s, got {control_dt_s!r}")
        if setup is None:
            setup = MissionSetup.from_scenario(
                scenario, method=method, planner_mode=planner_mode, fidelity="pulse", seed=seed,
                truth_seed=truth_seed, max_time_s=max_time_s, yaw_rate_deg=yaw_rate_deg,
                speed=speed, m=m, tracker_overrides=tracker_overrides,
                planner_kwargs=planner_kwargs, random_start=random_start)
        elif setup.fidelity != "pulse":
            raise ValueError(f"ClosedLoopMission runs pulse-level set-ups, got {setup.fidelity!r}")
        self.setup = setup
        self.scenario = setup.scenario
        self.method = setup.method
        self.planner_mode = setup.planner_mode
        self.seed = setup.seeds.seed
        self.truth_seed = setup.seeds.truth_seed
        self.max_time_s = setup.max_time_s
        self.dt = float(control_dt_s)
        self.track_after_localized = bool(track_after_localized)
        self.refine_localized_m = non_negative("refine_localized_m", refine_localized_m)
        self.yaw_rate_deg = setup.yaw_rate_deg
        self.speed = setup.speed
        self.n_tags = setup.n_tags
        self.simulator = setup.simulator
        self._bearing_rng = setup.bearing_rng
        self.tracker = MultiTagTracker(setup.tracker)
        self.vehicle = setup.build_vehicle()
        self.planner = make_planner(**setup.planner)
        self.log = MissionLog(setup, path_rate_hz)

        self.t = 0.0
        # rotation-for-bearing state machine: "rotate" (10 s turn) | "move"
        self._bearing_phase = "rotate"
        self._phase_end = BEARING_ROTATION_S
        self._turn_pulses = [[] for _ in range(self.n_tags)]
        self.setpoint = None

    # -- pieces --------------------------------------------------------------
    @property
    def localized(self):
        """Per tag: the record at the moment of localization, or None."""
        return self.log.localized

    @property
    def done(self):
        return self.t >= self.max_time_s - 1e-9 or self.log.all_localized

    def _note_estimate(self, est):
        self.planner.update_estimate(est)
        self.log.note_estimate(est)

    def _pulses(self, t0, t1, pose):
        """Detected pulse dicts in (t0, t1], noted in the log."""
        batch = self.simulator.simulate(t0, t1, pose)
        if batch["time"].size == 0:
            return []
        detected = batch["detected"]
        for tag, t, rssi in zip(batch["tag"][detected].tolist(), batch["time"][detected].tolist(),
                                batch["rssi_db"][detected].tolist()):
            self.log.note_detected(tag, t, rssi)
        return batch_to_dicts(batch, detected)

    def _refines(self, tag, pulse):
        """A localized tag's pulse is still used when the vehicle is within
        ``refine_localized_m`` of its estimate (cheap: only when passing near it)."""
        est = self.tracker.estimate(tag)
        return est is not None and refines_localized(self.refine_localized_m,
                                                     (est["x"], est["y"]), (pulse["x"], pulse["y"]))

    def _feed_pulses(self, pulses):
        for pulse in pulses:
            tag = pulse["tag"]
            if (self.localized[tag] is not None and not self.track_after_localized
                    and not self._refines(tag, pulse)):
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
        self.log.note_pose(pose, self.t)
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
            # not hearing is information (estimation/silence.py; a no-op without the model)
            for est in self.tracker.note_pose(pose):
                self._note_estimate(est)
        self.vehicle.step(t1 - t0)
        self.t = t1

    def run(self, progress=None):
        """Fly to the end; Ctrl-C (or SIGTERM/SIGHUP in the CLI) raises
        MissionIncomplete holding the result of what was flown."""
        wall0 = _time.perf_counter()
        next_report = 1.0
        try:
            while not self.done:
                self.step()
                if progress is not None and self.t >= next_report:
                    next_report += 1.0
                    progress(self.t, self.max_time_s, self.log.n_localized)
        except KeyboardInterrupt as exc:
            self.log.note_pose(self.vehicle.pose(), self.t)
            stopped_early(self.result(_time.perf_counter() - wall0), exc)
        self.log.note_pose(self.vehicle.pose(), self.t)
        return self.result(_time.perf_counter() - wall0)

    def result(self, wall_time_s):
        """The MissionResult so far (mission.result.MissionLog.result)."""
        return self.log.result(self.t, wall_time_s, self.tracker.estimates(),
                               control_dt_s=self.dt,
                               track_after_localized=self.track_after_localized,
                               refine_localized_m=self.refine_localized_m,
                               **planner_settings(self.planner))


def run_mission(scenario, method="pseudo_bearing", planner_mode=None, seed=0,
                truth_seed=None, max_time_s=900.0, yaw_rate_deg=None, speed=None, m=None,
                tracker_overrides=None, planner_kwargs=None, progress=None, **options):
    """Run one closed-loop mission at pulse level; returns a MissionResult.

    ``scenario``: a core.scenario.Scenario (or a path to a YAML file).
    ``tracker_overrides``: TrackerConfig fields to change (e.g.
    ``{"n_particles": 2000}``). Further ``options`` go to ClosedLoopMission
    (control_dt_s, random_start, track_after_localized, path_rate_hz).
    """
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    mission = ClosedLoopMission(scenario, method=method, planner_mode=planner_mode, seed=seed,
                                truth_seed=truth_seed, max_time_s=max_time_s,
                                yaw_rate_deg=yaw_rate_deg, speed=speed, m=m,
                                tracker_overrides=tracker_overrides,
                                planner_kwargs=planner_kwargs, **options)
    return mission.run(progress=progress)
