"""One set-up of a closed-loop mission from a scenario, for both engines.

``MissionSetup.from_scenario`` turns a scenario and the mission options
(method, planner mode, seeds, cruise speed, gyration rate, overrides) into
everything a mission engine needs: the seeds of every random stream, the
pulse-level simulator (ground truth and pulse-level RSSI), the vehicle
(sim.vehicle.vehicle_from_scenario, the one construction), the tracker's
TrackerConfig and the planner's arguments. The pulse-level engine
(pulse_engine.py) and the IQ-level engine (iq_engine.py) both start from it
and differ only in how pulses are produced; docs/planner.md documents the
options.

Seeds. Two user seeds drive a mission. ``truth_seed`` fixes the ground truth
(tag tracks, pulse schedules and, with ``random_start``, the tags' start
positions); ``seed`` fixes the measurement noise (pulse-level RSSI and
detection draws, the rotation-for-bearing baseline's bearing noise) and the
particle filters (TrackerConfig.seed). Each stream is a
``numpy.random.SeedSequence([user seed, KEY])`` with its own constant KEY
below, so no two streams overlap and runs of different methods (or of the two
fidelities) with the same ``truth_seed`` fly over the same truth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..analysis.detection_theory import gyration_fold_period_s
from ..estimation.tracker import TrackerConfig
from ..sim.pulse_level import PulseLevelSimulator
from ..sim.vehicle import vehicle_from_scenario

# SeedSequence keys of the mission's random streams (see the module docstring)
MEASUREMENT_SEED_KEY = 0x6A11     # seed -> (pulse-level RSSI/detection noise, bearing noise)
TRUTH_TRACK_SEED_KEY = 0x7EAC     # truth_seed -> tag tracks and pulse schedules
RANDOM_START_SEED_KEY = 0x57A7    # truth_seed -> random tag start positions

METHODS = ("pseudo_bearing", "pseudo_bearing_rolling", "rssi", "rssi_wrong_model",
           "dual_antenna", "bearing")
# the IQ-level chain has the directional antenna's pulses only: no omni
# channel (dual_antenna) and no bearing output (rotation-for-bearing)
IQ_METHODS = ("pseudo_bearing", "pseudo_bearing_rolling", "rssi", "rssi_wrong_model")
FIDELITIES = ("pulse", "iq")
# The planner of a mission that neither its caller nor its scenario's planner section
# names (gyrocopter mission, bench_mission.py, the engines): the information-driven
# one, measured best on the scenario suite and paper_sim (docs/planner.md); the
# paper's Algorithm 1 stays selectable as "continuous"
DEFAULT_PLANNER_MODE = "informative"

# rotation-for-bearing baseline (paper "Simulation Based Comparisons")
BEARING_ROTATION_S = 10.0        # one full turn per bearing
BEARING_SIGMA_DEG = 9.0          # bearing noise (1 sd)
BEARING_MIN_PULSES = 3           # pulses heard during a turn to take a bearing

# The planner holds when the pose it plans from is older than this, in the
# mission's own clock (simulated time at pulse level, sample time at IQ
# level). The planner block's wall-clock watchdog is off at IQ level: the
# flowgraph runs on sample time, slower or faster than real time.
PLANNER_POSE_TIMEOUT_S = 2.0

# Localized tags keep being refined by their pulses heard while the vehicle is this
# close to their latest estimate (m), in both engines: passing near a tag costs a few
# updates and keeps its estimate fresh for the end of the mission (MissionResult
# "final_estimate", "error_end_m"; docs/planner.md "Informative planner").
REFINE_LOCALIZED_M = 150.0


def tags_period_s(scenario):
    """The tags' pulse period (s) a K-pulse detector folds at: the median of the
    scenario's tags' periods."""
    periods = sorted(t.period_s for t in scenario.tags)
    return periods[len(periods) // 2]


def detector_fold_kwargs(scenario, fold_pulses, fold_period_s=None, yaw_rate_deg_s=None):
    """pulse_detector keyword arguments of the K-pulse mode for a scenario's tags
    (docs/detector.md "K-pulse mode"): {} for ``fold_pulses`` 1; else the fold
    period ``fold_period_s`` (None: the tags' period; "gyration": the whole number
    of tag periods nearest one turn at ``yaw_rate_deg_s``, default the scenario's,
    analysis.detection_theory.gyration_fold_period_s) and the tags' largest
    jitter (at least 0.1 ms) as the fold's jitter."""
    if int(fold_pulses) <= 1:
        return {}
    if fold_period_s is None:
        fold_period_s = tags_period_s(scenario)
    elif fold_period_s == "gyration":
        rate = scenario.vehicle.yaw_rate_deg_s if yaw_rate_deg_s is None else yaw_rate_deg_s
        fold_period_s = gyration_fold_period_s(tags_period_s(scenario), rate)[0]
    return dict(fold_pulses=int(fold_pulses), fold_period_s=float(fold_period_s),
                fold_jitter_s=max(max(t.period_jitter_s for t in scenario.tags), 1e-4))


def refines_localized(refine_localized_m, estimate_xy, heard_xy):
    """The engines' one refinement rule: a localized tag's measurement heard at
    ``heard_xy`` (the vehicle, m) is still used when it lies within
    ``refine_localized_m`` (> 0) of the tag's latest estimate ``estimate_xy``."""
    return refine_localized_m > 0.0 and math.hypot(
        heard_xy[0] - estimate_xy[0], heard_xy[1] - estimate_xy[1]) <= refine_localized_m

# The ideal RSSI baseline's likelihood is tempered: sigma x 1.625 (the exponent
# beta = 1 / 1.625^2 = 0.38 on the exact Gaussian), because the knife-edge terrain loss
# is rough at the DEM's 10 m scale, finer than 10,000 particles over the area resolve:
# with the true 2 dB the cloud locks onto a wrong lobe (mean NEES 8.6, 6.7 % of tags
# above 13.8 in the default bench); measured 3.0 / 3.25 / 3.5 / 4.0 dB: NEES 3.7 / 1.9
# / 1.3 / 1.1 (docs/tracker.md "Consistency of the baselines").
RSSI_IDEAL_SIGMA_SCALE = 1.625


def scenario_planner(scenario, planner_mode=None):
    """(planner mode, keyword arguments) a scenario's ``planner`` section gives a mission.

    The mode is ``planner_mode`` if given, else the section's ``name``, else
    DEFAULT_PLANNER_MODE. The section's options configure the planner it names
    (every planner when it names none): a caller choosing another planner gets
    that planner's defaults (core.scenario.PlannerSpec).
    """
    spec = scenario.planner
    mode = planner_mode or spec.name or DEFAULT_PLANNER_MODE
    options = spec.options() if spec.name in (None, mode) else {}
    if mode != "informative":
        wrong = [k for k in spec.INFORMATIVE_ONLY if k in options]
        if wrong:
            raise ValueError(f"scenario {scenario.source}: planner.{wrong[0]} is an option of "
                             f"the informative planner, not of the {mode} planner; name the "
                             f"planner in the section (planner.name: informative)")
    return mode, options


def scenario_tracker_options(scenario, method):
    """TrackerConfig fields a scenario's ``estimator`` section sets beyond the paper's
    model (core.scenario.EstimatorSpec.tracker_options); its formulation (``model``)
    only for the default method, pseudo_bearing (the baselines keep their own)."""
    options = scenario.estimator.tracker_options()
    if method != "pseudo_bearing":
        options.pop("model", None)
    return options


# what MissionResult.settings records in place of the exact model's callable
EXACT_RSSI_MODEL = "simulator (PulseLevelSimulator.rssi_mean_function: true P, n, d0, height, terrain)"


def check_method(method, fidelity="pulse"):
    """Raise ValueError naming ``method`` unless the fidelity runs it."""
    if fidelity not in FIDELITIES:
        raise ValueError(f"fidelity must be one of {FIDELITIES}, got {fidelity!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if fidelity == "iq" and method not in IQ_METHODS:
        raise ValueError(f"method {method!r} is not available at IQ level; use one of "
                         f"{IQ_METHODS} or --fidelity pulse")
    return method


@dataclass(frozen=True)
class MissionSeeds:
    """The two user seeds and the streams derived from them (module docstring)."""
    seed: int
    truth_seed: int

    @classmethod
    def of(cls, seed=0, truth_seed=None):
        for name, value in (("seed", seed), ("truth_seed", truth_seed)):
            if value is not None and (isinstance(value, bool) or int(value) != value or value < 0):
                raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
        seed = int(seed)
        return cls(seed, seed if truth_seed is None else int(truth_seed))

    def measurement_streams(self):
        """(pulse-level noise, bearing noise) SeedSequences of ``seed``."""
        noise, bearing = np.random.SeedSequence([self.seed, MEASUREMENT_SEED_KEY]).spawn(2)
        return noise, bearing

    def track_stream(self):
        """SeedSequence of the tag tracks and pulse schedules (``truth_seed``)."""
        return np.random.SeedSequence([self.truth_seed, TRUTH_TRACK_SEED_KEY])

    def start_positions(self, scenario):
        """(n_tags, 2) tag start positions drawn uniformly over the area (a polygon area:
        inside the polygon)."""
        xmin, xmax, ymin, ymax = scenario.area.as_tuple()
        n = len(scenario.tags)
        rs = np.random.default_rng(np.random.SeedSequence([self.truth_seed,
                                                           RANDOM_START_SEED_KEY]))
        xy = np.column_stack([rs.uniform(xmin, xmax, n), rs.uniform(ymin, ymax, n)])
        polygon = scenario.area.polygon
        if polygon is not None:             # a polygon area: redraw the ones outside it
            from ..core.polygon import point_in_polygon
            out = ~point_in_polygon(xy[:, 0], xy[:, 1], polygon)
            while np.any(out):
                k = int(np.count_nonzero(out))
                xy[out] = np.column_stack([rs.uniform(xmin, xmax, k), rs.uniform(ymin, ymax, k)])
                out = ~point_in_polygon(xy[:, 0], xy[:, 1], polygon)
        return xy


def tracker_config(scenario, method, seed=0, simulator=None, m=None, overrides=None):
    """The TrackerConfig of a method on a scenario.

    The estimator is told what the scenario's ``estimator`` section says
    (the paper's mismatched P = 10 dBm, n = 2) except for "rssi", the ideal
    baseline ("RSSI-only with the exact model"): given the mission's
    ``simulator`` (sim.pulse_level.PulseLevelSimulator) it gets the
    simulator's own noise-free received power as its likelihood mean
    (``rssi_mean_fn``: each tag's true P, n, d0 and height, the antenna
    pattern and the knife-edge terrain loss over the same DEM); the true P,
    n, d0 and tag height of the first tag are set too, and are the whole
    model when no simulator is given (no terrain). "rssi_wrong_model" keeps
    P = 10 dBm, n = 2 and no terrain. ``m`` (window length) and
    ``overrides`` (a TrackerConfig's fields, e.g. ``{"n_particles": 2000}``)
    come last.
    """
    check_method(method)
    est = scenario.estimator
    options = {"model": {"rssi_wrong_model": "rssi"}.get(method, method),
               "area": scenario.area.as_tuple(), "sigma_db": est.sigma_db,
               "sigma_q": est.sigma_q_m, "pattern": scenario.antenna.pattern,
               "localized_det": est.localized_det, "seed": int(seed),
               "n_tags": len(scenario.tags), "omni_gain_db": scenario.antenna.omni_gain_db,
               # not hearing a tag for a period is information (estimation/silence.py)
               "silence_period_s": tags_period_s(scenario)}
    options.update(scenario_tracker_options(scenario, method))
    if m is not None:
        options["m"] = m
    if method == "rssi":
        tag = scenario.tags[0]
        options.update(rssi_power_dbm=tag.power_dbm, rssi_pathloss_n=tag.pathloss_n,
                       rssi_d0=tag.ref_distance_m, tag_z=tag.height_m)
        if simulator is not None:
            options["rssi_mean_fn"] = simulator.rssi_mean_function()
            options["sigma_db"] = est.sigma_db * RSSI_IDEAL_SIGMA_SCALE
    elif method == "rssi_wrong_model":
        options.update(rssi_power_dbm=10.0, rssi_pathloss_n=2.0)
    config = TrackerConfig.from_options(**options)
    if overrides:
        if isinstance(overrides, TrackerConfig):
            raise ValueError("tracker overrides are a mapping of TrackerConfig fields, "
                             "not a TrackerConfig")
        unknown = sorted(set(overrides) - set(TrackerConfig.option_names()))
        if unknown:
            raise ValueError(f"tracker overrides {unknown} are not parameters of the tracker "
                             f"block (TrackerConfig fields: "
                             f"{', '.join(TrackerConfig.option_names())})")
        config = config.replace(**overrides)
    return config


def tracker_record(config):
    """TrackerConfig.to_record, naming the simulator's exact model when it is the mean."""
    out = config.to_record()
    if config.rssi_mean_fn is not None:
        out["rssi_mean_fn"] = EXACT_RSSI_MODEL
    return out


@dataclass
class MissionSetup:
    """Everything a mission engine starts from (module docstring); built by ``from_scenario``.

    ``planner`` holds planning.planner.Planner keyword arguments (the
    planner block takes the same); ``simulator`` is the pulse-level
    simulator that both engines draw the truth (and, at pulse level, the
    pulses) from; ``build_vehicle()`` returns a new vehicle at the start pose.
    """
    scenario: object
    method: str
    planner_mode: str
    fidelity: str
    seeds: MissionSeeds
    max_time_s: float
    yaw_rate_deg: float
    speed: float
    random_start: bool
    simulator: PulseLevelSimulator
    tracker: TrackerConfig
    planner: dict
    bearing_rng: np.random.Generator

    @classmethod
    def from_scenario(cls, scenario, method="pseudo_bearing", planner_mode=None,
                      fidelity="pulse", seed=0, truth_seed=None, max_time_s=900.0,
                      yaw_rate_deg=None, speed=None, m=None, tracker_overrides=None,
                      planner_kwargs=None, random_start=False):
        check_method(method, fidelity)
        if isinstance(max_time_s, bool) or not (isinstance(max_time_s, (int, float))
                                                and 0 < max_time_s < float("inf")):
            raise ValueError(f"max_time_s must be a positive number of seconds, "
                             f"got {max_time_s!r}")
        sc = scenario
        v = sc.vehicle
        # planner_mode None: the scenario's planner section, else the default
        planner_mode, scenario_planner_kwargs = scenario_planner(sc, planner_mode)
        seeds = MissionSeeds.of(seed, truth_seed)
        noise_seq, bearing_seq = seeds.measurement_streams()
        simulator = PulseLevelSimulator(
            sc, rng=np.random.default_rng(noise_seq), track_seed=seeds.track_stream(),
            start_positions=seeds.start_positions(sc) if random_start else None)
        yaw_rate = float(v.yaw_rate_deg_s if yaw_rate_deg is None else yaw_rate_deg)
        cruise = float(v.speed_m_s if speed is None else speed)
        tracker = tracker_config(sc, method, seeds.seed, simulator, m, tracker_overrides)
        planner = {"mode": planner_mode, "speed": cruise, "yaw_rate_deg": yaw_rate,
                   "area": sc.area.as_tuple(), "altitude": v.altitude_m,
                   "max_accel": v.max_accel_m_s2, "sigma_q": sc.estimator.sigma_q_m,
                   "n_tags": len(sc.tags), "pose_timeout_s": PLANNER_POSE_TIMEOUT_S}
        if sc.area.polygon is not None or sc.area.no_fly:
            # fly the polygon less its no-fly zones, not only its bounding box (planning/region.py)
            planner.update(polygon=sc.area.polygon, no_fly=sc.area.no_fly or None)
        if planner_mode == "informative":
            # the information-driven planner scores flights with the tracker's own
            # model: its threshold, noise, offset drift and antenna (planning/informative.py)
            planner.update(localized_det=tracker.localized_det, sigma_db=tracker.sigma_db,
                           offset_drift_db=tracker.offset_drift_db,
                           pattern=sc.antenna.pattern)
        planner.update(scenario_planner_kwargs)
        planner.update(planner_kwargs or {})
        return cls(scenario=sc, method=method, planner_mode=planner_mode, fidelity=fidelity,
                   seeds=seeds, max_time_s=float(max_time_s), yaw_rate_deg=yaw_rate,
                   speed=cruise, random_start=bool(random_start), simulator=simulator,
                   tracker=tracker, planner=planner,
                   bearing_rng=np.random.default_rng(bearing_seq))

    @property
    def n_tags(self):
        return len(self.scenario.tags)

    @property
    def min_yaw_rate_deg(self):
        """Yaw rate the vehicle must reach beyond the gyration: a full turn in
        BEARING_ROTATION_S for the rotation-for-bearing baseline."""
        return 360.0 / BEARING_ROTATION_S if self.method == "bearing" else 0.0

    def build_vehicle(self):
        """A new MultirotorModel at the scenario's start pose
        (sim.vehicle.vehicle_from_scenario)."""
        return vehicle_from_scenario(self.scenario, speed=self.speed,
                                     yaw_rate_deg=self.yaw_rate_deg,
                                     min_yaw_rate_deg=self.min_yaw_rate_deg)

    def settings(self, **engine):
        """What MissionResult.settings records: the set-up's options plus the engine's own."""
        out = {"yaw_rate_deg": self.yaw_rate_deg, "speed": self.speed, "m": self.tracker.m,
               "max_time_s": self.max_time_s, "random_start": self.random_start,
               "tracker": tracker_record(self.tracker),
               "planner": {k: (list(v) if isinstance(v, tuple) else v)
                           for k, v in self.planner.items()}}
        out.update(engine)
        return out
