"""What a mission records while it flies, and the one result builder.

Both engines feed a ``MissionLog`` (estimates, detected pulses, vehicle
poses) and end with ``MissionLog.result``, so every key of a MissionResult
means the same at pulse and at IQ level (docs/planner.md lists them):

* ``time_to_localize_s``, ``error_m``, ``nees``: at the first estimate of the
  tag that is localized (det(cov) below the threshold), against the truth at
  that estimate's time;
* ``final_estimate``: the tracker's state of the tag when the mission ends;
* ``n_pulses``: pulses of the tag the receiver reported (pulse level: the
  simulated detection; IQ level: pulse_detector's pulses, false alarms on
  the tag's channel included) among those emitted up to ``counted_until_s``;
* ``detection_rate``: ``n_pulses`` over the pulses the tag emitted up to
  ``counted_until_s``. ``counted_until_s`` is the mission's end minus the
  engine's reporting latency (0 at pulse level; at IQ level the detector
  reports a pulse only after the samples and the pose that follow it);
* ``mission_time_s``: simulated time when the engine stopped (the end of the
  control step in which the last tag was localized, or the time cap).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.jsonutil import to_jsonable
from ..estimation.tracker import nees


@dataclass
class MissionResult:
    """Outcome of one closed-loop mission (module docstring; docs/planner.md for every key)."""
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
    counted_until_s: float = None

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
        return to_jsonable({
            "method": self.method, "planner_mode": self.planner_mode, "seed": self.seed,
            "truth_seed": self.truth_seed, "scenario": self.scenario, "fidelity": self.fidelity,
            "settings": self.settings, "tags": self.tags,
            "all_localized": self.all_localized, "tags_localized": self.tags_localized,
            "time_all_localized_s": self.time_all_localized_s,
            "mission_time_s": self.mission_time_s, "mean_error_m": self.mean_error_m,
            "counted_until_s": self.counted_until_s,
            "wall_time_s": self.wall_time_s, "realtime_factor": self.realtime_factor,
            "vehicle_path": self.vehicle_path, "true_tracks": self.true_tracks,
        })


class MissionLog:
    """The record of one mission: localizations, detected pulses, the vehicle path.

    ``truth`` is the mission's sim.pulse_level.PulseLevelSimulator (tag
    positions at any time, the pulse schedule); poses are kept at
    ``path_rate_hz``.
    """

    def __init__(self, setup, path_rate_hz=1.0):
        if not (path_rate_hz > 0 and math.isfinite(path_rate_hz)):
            raise ValueError(f"path_rate_hz must be a positive number (Hz), got {path_rate_hz!r}")
        self.setup = setup
        self.truth = setup.simulator
        n = setup.n_tags
        self.localized = [None] * n        # per tag: record at the moment of localization
        self.detected_times = [[] for _ in range(n)]
        self.path = {"time": [], "x": [], "y": [], "z": [], "yaw": []}
        self.track_times = []
        self.path_period_s = 1.0 / path_rate_hz
        self._next_path_t = 0.0

    @property
    def n_localized(self):
        return sum(x is not None for x in self.localized)

    @property
    def all_localized(self):
        return all(x is not None for x in self.localized)

    def note_estimate(self, est):
        """Record a tag's localization (time, error and NEES against the truth at
        the estimate's time) the first time it is localized; True if it was now."""
        tag = int(est["tag"])
        if not (est["localized"] and 0 <= tag < len(self.localized)
                and self.localized[tag] is None):
            return False
        truth = self.truth.tag_positions(est["time"])[tag, :2]
        self.localized[tag] = {
            "time_to_localize_s": float(est["time"]),
            "error_m": float(math.hypot(est["x"] - truth[0], est["y"] - truth[1])),
            "nees": nees(est, truth), "estimate": dict(est)}
        return True

    def note_detected(self, tag, time):
        """One pulse of ``tag`` reported by the receiver at ``time``."""
        if 0 <= tag < len(self.detected_times):
            self.detected_times[tag].append(float(time))

    def note_pose(self, pose, t=None):
        """Keep the pose (and the truth time ``t``, default its own) at the path rate."""
        t = float(pose["time"] if t is None else t)
        if t + 1e-9 < self._next_path_t:
            return
        self._next_path_t += self.path_period_s
        for k in self.path:
            self.path[k].append(float(pose[k]))
        self.track_times.append(t)

    def emitted_counts(self, until):
        """Pulses each tag emitted in (0, until] (the simulator's schedule)."""
        tracks = self.truth.tracks
        tracks.extend_to(until)
        return [int(np.count_nonzero(sent[(times > 0.0) & (times <= until)]))
                for times, sent in zip(tracks.times, tracks.sent)]

    def result(self, end_time_s, wall_time_s, final_estimates, counted_until_s=None,
               **engine_settings):
        """The MissionResult of the mission ended at ``end_time_s`` (module docstring).

        ``final_estimates``: the tracker's estimates at the end (a list of
        estimate dicts); ``engine_settings`` go to ``settings`` beside the
        set-up's.
        """
        setup = self.setup
        sc = setup.scenario
        end = float(end_time_s)
        until = end if counted_until_s is None else max(0.0, min(float(counted_until_s), end))
        emitted = self.emitted_counts(until)
        final = {int(e["tag"]): e for e in final_estimates}
        truth_end = self.truth.tag_positions(end)
        tags = []
        for i in range(setup.n_tags):
            loc = self.localized[i]
            n_pulses = sum(1 for t in self.detected_times[i] if t <= until)
            tags.append({
                "tag": i, "name": sc.tags[i].name,
                "localized": loc is not None,
                "time_to_localize_s": None if loc is None else loc["time_to_localize_s"],
                "error_m": None if loc is None else loc["error_m"],
                "nees": None if loc is None else loc["nees"],
                "estimate_at_localization": None if loc is None else loc["estimate"],
                "detection_rate": float(n_pulses / emitted[i]) if emitted[i] else 0.0,
                "n_pulses": int(n_pulses),
                "final_estimate": final.get(i),
                "true_final": [float(truth_end[i, 0]), float(truth_end[i, 1])],
            })
        tracks = [{"time": [], "x": [], "y": []} for _ in range(setup.n_tags)]
        for t in self.track_times:
            pos = self.truth.tag_positions(t)
            for i, tr in enumerate(tracks):
                tr["time"].append(t)
                tr["x"].append(float(pos[i, 0]))
                tr["y"].append(float(pos[i, 1]))
        return MissionResult(method=setup.method, planner_mode=setup.planner_mode,
                             seed=setup.seeds.seed, truth_seed=setup.seeds.truth_seed,
                             scenario=sc.name, settings=setup.settings(**engine_settings),
                             tags=tags, mission_time_s=end, wall_time_s=float(wall_time_s),
                             vehicle_path=self.path, true_tracks=tracks,
                             fidelity=setup.fidelity, terrain=self.truth.terrain,
                             counted_until_s=until)
