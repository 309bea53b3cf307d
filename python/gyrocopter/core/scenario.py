"""Scenario files: everything a simulation needs, in one validated YAML file.

``load_scenario(path)`` reads a YAML scenario into the ``Scenario``
dataclass tree; every key is checked on load and an unknown key, a wrong
type or an impossible value raises ``ScenarioError`` naming the key (with
its path, e.g. ``tags[2].freq_hz``) and the file. ``default_scenario()``
loads the paper's simulation setup (data/scenarios/paper_sim.yaml).

Units are in the key names (``_m``, ``_s``, ``_hz``, ``_db``, ``_dbm``,
``_deg``); ENU metres about ``origin`` (core.frames). Numbers may be written
as YAML numbers or strings such as ``150.02e6`` (PyYAML reads those as text).
The bundled files document every key; docs/simulator.md has the reference.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
import yaml

from .carriers import CarrierError, check_carriers

from .paths import DEFAULT_SCENARIO, data_path
from .text import check_name
from .timebase import parse_iso_utc

SAMPLE_FORMATS = ("ci16_le", "cf32_le")
# pulse-level detection: 'hard' = lost below the sensitivity; 'ideal' = the
# ideal noncoherent detector's P_d at the pulse's E/N0 with threshold
# detection_snr_db, plus its amplitude-estimate error (sim/pulse_level.py)
DETECTOR_MODELS = ("hard", "ideal")
TERRAIN_TYPES = ("synthetic", "flat", "jacksboro", "geotiff")


class ScenarioError(ValueError):
    """A scenario file that is not valid; the message names the key and the file."""


def _spec(kind, *, default=dataclasses.MISSING, minimum=None, above=None, maximum=None,
          choices=None, optional=False, doc=""):
    """Dataclass field with validation metadata.

    kind: 'float' | 'int' | 'bool' | 'str' | 'floats' (list of numbers) |
    'waypoints' (list of [x, y] or [x, y, z]) | 'polygons' (list of such lists) |
    'pairs' (list of two numbers each, named by ``doc``) | 'dict' (free-form mapping)
    """
    meta = {"kind": kind, "min": minimum, "above": above, "max": maximum,
            "choices": choices, "optional": optional, "doc": doc}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda d=default: copy.deepcopy(d), metadata=meta)
    return field(default=default, metadata=meta)


# --- survey conditions (issue 21; docs/simulator.md "Survey conditions") --------
# Sections the scenario suite needs beyond the paper's setup: tag motion models,
# vehicle attitude, shadowing and fading, telemetry errors, tracker and planner
# options. Each default leaves the simulation exactly as without the section.

MOTION_MODELS = ("random_walk", "stop_and_go", "home_range")
FADING_MODELS = ("none", "rician", "rayleigh")
PLANNER_NAMES = ("continuous", "discretized", "informative")
# the tracker formulations a scenario may choose for the default method
# (estimation.tracker.MODELS, the pseudo-bearing ones)
TRACKER_MODELS = ("pseudo_bearing", "pseudo_bearing_rolling", "pseudo_bearing_disjoint",
                  "pseudo_bearing_offset")


@dataclass
class MotionSpec:
    """A tag's motion (sim/pulse_level.py TagTracks); the step sigma is the tag's sigma_q_m.

    random_walk: the paper's walk, sigma_q_m per sqrt(s). stop_and_go: the same walk
    in moving bouts of mean ``move_s`` between resting bouts of mean ``stop_s``
    (both exponential; the tag starts resting with probability stop_s / (move_s +
    stop_s)). home_range: an Ornstein-Uhlenbeck walk pulled back to (home_x, home_y)
    (default: the start position) with time constant ``home_tau_s``; its spread
    about the centre is sigma_q_m sqrt(home_tau_s / 2) per axis.
    """
    model: str = _spec("str", default="random_walk", choices=MOTION_MODELS)
    move_s: float = _spec("float", default=60.0, above=0.0)
    stop_s: float = _spec("float", default=120.0, above=0.0)
    home_x: Optional[float] = _spec("float", default=None, optional=True)
    home_y: Optional[float] = _spec("float", default=None, optional=True)
    home_tau_s: float = _spec("float", default=300.0, above=0.0)


@dataclass
class AttitudeSpec:
    """The airframe's tilt and the antenna's elevation pattern (sim/pulse_level.py).

    A multirotor holding speed v leans into it: tan(tilt) = tan(tilt_at_cruise_deg)
    (v / cruise_speed_m_s)^2 (drag ~ v^2), at most max_tilt_deg, tilting the
    antenna's pattern plane with it. The gain of a direction is the pattern's at
    its azimuth in the tilted plane plus 10 elevation_exponent log10(cos e) for its
    elevation e off that plane (at least -elevation_floor_db); the estimator
    keeps its level, azimuth-only pattern.
    """
    tilt_at_cruise_deg: float = _spec("float", default=0.0, minimum=0.0, maximum=45.0)
    cruise_speed_m_s: Optional[float] = _spec("float", default=None, optional=True, above=0.0)
    max_tilt_deg: float = _spec("float", default=35.0, minimum=0.0, maximum=60.0)
    elevation_exponent: float = _spec("float", default=2.0, minimum=0.0, maximum=20.0)
    elevation_floor_db: float = _spec("float", default=25.0, minimum=0.0)


@dataclass
class PropagationSpec:
    """Channel effects beyond the knife-edge loss (sim/pulse_level.py).

    Shadowing: a log-normal term of sd ``shadowing_sigma_db``, one Gaussian random
    field per tag over the receiver's position with correlation length
    ``shadowing_corr_m`` (fixed by the scenario's seed, like the terrain). Fading:
    per pulse, the power of a Rician (K = ``rician_k_db``) or Rayleigh channel of
    unit mean power.
    """
    shadowing_sigma_db: float = _spec("float", default=0.0, minimum=0.0, maximum=30.0)
    shadowing_corr_m: float = _spec("float", default=50.0, above=0.0)
    fading: str = _spec("str", default="none", choices=FADING_MODELS)
    rician_k_db: float = _spec("float", default=6.0, minimum=-30.0, maximum=40.0)


@dataclass
class TelemetrySpec:
    """Errors of the pose the estimator sees (sim/pulse_level.py "reported pose").

    Each pulse is stamped with the vehicle pose ``latency_s`` earlier, its yaw off
    by ``yaw_bias_deg`` plus white noise of sd ``yaw_noise_deg`` and its position
    by white noise of sd ``position_noise_m`` per axis; the radio sees the truth.
    """
    latency_s: float = _spec("float", default=0.0, minimum=0.0, maximum=5.0)
    yaw_bias_deg: float = _spec("float", default=0.0, minimum=-180.0, maximum=180.0)
    yaw_noise_deg: float = _spec("float", default=0.0, minimum=0.0, maximum=90.0)
    position_noise_m: float = _spec("float", default=0.0, minimum=0.0, maximum=100.0)


@dataclass
class PlannerSpec:
    """Planner options of a scenario (planning.planner.Planner and
    planning.informative.InformativePlanner arguments; null = the planner's
    default). ``name`` chooses the planner when the command line does not; the
    options configure the planner the section names (all of them when it names
    none), so a command line choosing another planner gets that one's defaults.
    """
    name: Optional[str] = _spec("str", default=None, optional=True, choices=PLANNER_NAMES)
    silent_timeout_s: Optional[float] = _spec("float", default=None, optional=True, above=0.0)
    silent_radius_m: Optional[float] = _spec("float", default=None, optional=True, above=0.0)
    target_max_sd_m: Optional[float] = _spec("float", default=None, optional=True, above=0.0)
    orbit_radius_m: Optional[float] = _spec("float", default=None, optional=True, minimum=0.0)
    search_spacing_m: Optional[float] = _spec("float", default=None, optional=True, above=0.0)
    geofence_margin: Optional[float] = _spec("float", default=None, optional=True, minimum=0.0)
    estimate_margin_m: Optional[float] = _spec("float", default=None, optional=True,
                                               minimum=0.0)
    replan_s: Optional[float] = _spec("float", default=None, optional=True, above=0.0)
    step_s: Optional[float] = _spec("float", default=None, optional=True, above=0.0)
    hold_s: Optional[float] = _spec("float", default=None, optional=True, minimum=0.0)
    return_home: Optional[bool] = _spec("bool", default=None, optional=True)
    horizon_s: Optional[float] = _spec("float", default=None, optional=True, above=0.0)
    time_value: Optional[float] = _spec("float", default=None, optional=True, minimum=0.0)
    n_headings: Optional[int] = _spec("int", default=None, optional=True, minimum=2,
                                      maximum=360)

    # options only the information-driven planner takes (planning/informative.py)
    INFORMATIVE_ONLY = ("horizon_s", "time_value", "n_headings")

    def options(self):
        """The planner keyword arguments set here (``name`` and nulls left out)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name != "name" and getattr(self, f.name) is not None}


def polygon_area_m2(polygon):
    """Area (m^2) of a simple polygon [[x, y], ...] (shoelace formula)."""
    p = [(float(a[0]), float(a[1])) for a in polygon]
    return 0.5 * abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(p, p[1:] + p[:1])))


def _segments_cross(a, b, c, d):
    """True if the segments a-b and c-d properly intersect (cross each other)."""
    def side(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    return (side(a, b, c) * side(a, b, d) < 0) and (side(c, d, a) * side(c, d, b) < 0)


def _check_polygon(polygon, source, key="area.polygon"):
    """A polygon area (or no-fly zone, ``key``): >= 3 [x, y] vertices, no crossing
    edges, a positive area."""
    if len(polygon) < 3:
        _fail(source, key, f"needs at least 3 [x, y] vertices, got {len(polygon)}")
    for i, v in enumerate(polygon):
        if len(v) != 2:
            _fail(source, f"{key}[{i}]", f"must be [x, y] (ENU m), got {v!r}")
    n = len(polygon)
    edges = [(polygon[i], polygon[(i + 1) % n]) for i in range(n)]
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue                       # neighbours through the closing vertex
            if _segments_cross(*edges[i], *edges[j]):
                _fail(source, key, f"edges {i} and {j} cross: the polygon must be simple")
    if polygon_area_m2(polygon) <= 0.0:
        _fail(source, key, "has zero area")


def _check_area_shape(sc, area_raw, source):
    """A rectangle (xmin..ymax, all required) or a polygon, whose bounding box is
    filled in as xmin..ymax (everything that takes a rectangle uses that)."""
    a = sc.area
    given = [k for k in ("xmin", "xmax", "ymin", "ymax")
             if isinstance(area_raw, dict) and k in area_raw]
    for j, zone in enumerate(a.no_fly):
        _check_polygon(zone, source, f"area.no_fly[{j}]")
    if a.polygon is not None:
        _check_polygon(a.polygon, source)
        xs, ys = [v[0] for v in a.polygon], [v[1] for v in a.polygon]
        box = {"xmin": min(xs), "xmax": max(xs), "ymin": min(ys), "ymax": max(ys)}
        for k in given:       # a saved scenario (Scenario.to_dict) repeats the box
            if not math.isclose(getattr(a, k), box[k], abs_tol=1e-6):
                _fail(source, f"area.{k}", f"{getattr(a, k)} is not the polygon's bounding "
                                           f"box ({box[k]}); give area.polygon alone")
        a.xmin, a.xmax, a.ymin, a.ymax = box["xmin"], box["xmax"], box["ymin"], box["ymax"]
        return
    for k in ("xmin", "xmax", "ymin", "ymax"):
        if getattr(a, k) is None:
            _fail(source, f"area.{k}", "is required (or give area.polygon)")


def _check_survey_conditions(sc, source):
    """Cross-key checks of the issue-21 sections."""
    a = sc.area
    if a.polygon is not None:
        from .polygon import in_polygon_or_margin
        for i, t in enumerate(sc.tags):
            if t.x is not None and t.y is not None and not in_polygon_or_margin(
                    t.x, t.y, a.polygon, a.tag_margin_m):
                _fail(source, f"tags[{i}].x", f"({t.x}, {t.y}) is outside area.polygon"
                      + (f" by more than area.tag_margin_m {a.tag_margin_m:g}"
                         if a.tag_margin_m else ""))
    p = sc.planner
    if p.name in ("continuous", "discretized"):
        for k in p.INFORMATIVE_ONLY:
            if getattr(p, k) is not None:
                _fail(source, f"planner.{k}", f"is an option of the informative planner, not "
                                              f"of planner.name {p.name!r}")
    for i, t in enumerate(sc.tags):
        m = t.motion
        if m.model == "home_range" and (m.home_x is None) != (m.home_y is None):
            _fail(source, f"tags[{i}].motion.home_x", "give both home_x and home_y, or neither "
                                                      "(the start position)")


@dataclass
class Area:
    """Search area, ENU metres about the origin: a rectangle, or a ``polygon``
    whose bounding box becomes xmin..ymax (_check_area_shape)."""
    xmin: float = _spec("float", default=None, optional=True)
    xmax: float = _spec("float", default=None, optional=True)
    ymin: float = _spec("float", default=None, optional=True)
    ymax: float = _spec("float", default=None, optional=True)
    # issue 21: a non-rectangular area and tags just outside it (_check_area_shape)
    polygon: Optional[list] = _spec("waypoints", default=None, optional=True)
    tag_margin_m: float = _spec("float", default=0.0, minimum=0.0)
    # zones the planner keeps out of (planning/region.py), each a polygon [[x, y], ...]
    no_fly: list = _spec("polygons", default=[])

    def as_tuple(self):
        return (self.xmin, self.xmax, self.ymin, self.ymax)

    @property
    def hectares(self):
        if self.polygon:
            return polygon_area_m2(self.polygon) / 1e4
        return (self.xmax - self.xmin) * (self.ymax - self.ymin) / 1e4

    def tag_bounds(self):
        """(xmin, xmax, ymin, ymax) a tag may be in: the bounding box grown by tag_margin_m."""
        m = self.tag_margin_m
        return (self.xmin - m, self.xmax + m, self.ymin - m, self.ymax + m)


@dataclass
class Origin:
    """Geodetic origin of the local ENU frame (WGS-84)."""
    lat_deg: float = _spec("float", minimum=-90.0, maximum=90.0)
    lon_deg: float = _spec("float", minimum=-180.0, maximum=180.0)
    alt_m: float = _spec("float", default=0.0)


@dataclass
class TerrainSpec:
    """Terrain model (core.terrain); type-specific keys go beside ``type``."""
    type: str = _spec("str", default="synthetic", choices=TERRAIN_TYPES)
    resolution_m: float = _spec("float", default=10.0, above=0.0)
    relief_m: float = _spec("float", default=60.0, minimum=0.0)
    spectral_exponent: float = _spec("float", default=3.2, above=0.0)
    seed: Optional[int] = _spec("int", default=None, optional=True)
    row: int = _spec("int", default=150, minimum=0)
    col: int = _spec("int", default=150, minimum=0)
    relief_scale: float = _spec("float", default=1.0, minimum=0.0)
    path: Optional[str] = _spec("str", default=None, optional=True)
    profile_points: int = _spec("int", default=48, minimum=4, maximum=4096)

    def terrain_kwargs(self):
        """Keyword arguments for core.terrain.load_terrain."""
        if self.type == "flat":
            return {"type": "flat", "resolution_m": max(self.resolution_m, 10.0)}
        if self.type == "synthetic":
            out = {"type": "synthetic", "resolution_m": self.resolution_m,
                   "relief_m": self.relief_m, "spectral_exponent": self.spectral_exponent}
            if self.seed is not None:
                out["seed"] = self.seed
            return out
        if self.type == "jacksboro":
            return {"type": "jacksboro", "row": self.row, "col": self.col,
                    "relief_scale": self.relief_scale}
        return {"type": "geotiff", "path": self.path, "resolution_m": self.resolution_m}


@dataclass
class TagSpec:
    """One radio tag (collar): carrier, power, propagation and motion."""
    freq_hz: float = _spec("float", above=0.0)
    x: Optional[float] = _spec("float", default=None, optional=True)
    y: Optional[float] = _spec("float", default=None, optional=True)
    name: Optional[str] = _spec("str", default=None, optional=True)
    power_dbm: float = _spec("float", default=20.0)
    pathloss_n: float = _spec("float", default=3.0, above=0.0, maximum=10.0)
    ref_distance_m: float = _spec("float", default=1.0, above=0.0)
    height_m: float = _spec("float", default=1.0, minimum=0.0)
    sigma_q_m: float = _spec("float", default=2.0, minimum=0.0)
    pulse_width_s: float = _spec("float", default=0.018, above=0.0)
    period_s: float = _spec("float", default=1.0, above=0.0)
    period_jitter_s: float = _spec("float", default=0.0, minimum=0.0)
    freq_offset_hz: float = _spec("float", default=0.0)
    drift_hz_per_s: float = _spec("float", default=0.0)
    # a collar that switches pulse rate and drifts non-linearly (docs/simulator.md
    # "Collars that switch rate and drift"): [[time_s, period_s], ...] from each
    # time on; the carrier's curvature (Hz/s^2) and a piecewise-linear curve
    # [[time_s, offset_hz], ...] added to freq_offset_hz + drift_hz_per_s t;
    # the periods the collar may switch between (its model's rates)
    period_changes: list = _spec("pairs", default=[], doc="[time_s, period_s]")
    drift_hz_per_s2: float = _spec("float", default=0.0)
    drift_curve: list = _spec("pairs", default=[], doc="[time_s, offset_hz]")
    collar: Optional[str] = _spec("str", default=None, optional=True)
    rates: list = _spec("floats", default=[])
    motion: MotionSpec = field(default_factory=MotionSpec,
                               metadata={"kind": "section", "cls": MotionSpec})

    def period_at(self, t):
        """The pulse period (s) the collar runs at from time ``t`` on (its
        period_changes, else period_s)."""
        period = self.period_s
        for t_change, p in self.period_changes:
            if t >= t_change:
                period = p
        return period

    def carrier_offset_hz(self, t):
        """The carrier's offset from freq_hz at time(s) t (Hz): freq_offset_hz +
        drift_hz_per_s t + drift_hz_per_s2 t^2 / 2 + drift_curve(t) (linear
        between its points, its first and last value outside them)."""
        t = np.asarray(t, dtype=float)
        out = self.freq_offset_hz + self.drift_hz_per_s * t
        if self.drift_hz_per_s2:
            out = out + 0.5 * self.drift_hz_per_s2 * t * t
        if self.drift_curve:
            ct = [p[0] for p in self.drift_curve]
            cf = [p[1] for p in self.drift_curve]
            out = out + np.interp(t, ct, cf)
        return out

    def allowed_periods(self):
        """The periods the collar may pulse at (s): its ``rates``, else its collar
        model's, else the periods it is given (period_s and period_changes)."""
        if self.rates:
            return sorted(float(r) for r in self.rates)
        if self.collar is not None:
            from .site import load_collars
            return sorted(float(r) for r in load_collars()[self.collar]["rates"].values())
        return sorted({float(self.period_s)} | {float(p[1]) for p in self.period_changes})


@dataclass
class ReceiverSpec:
    """SDR receiver and its calibration (see docs/simulator.md "Levels")."""
    samp_rate: float = _spec("float", default=250e3, above=0.0)
    center_freq: float = _spec("float", default=150.1e6, above=0.0)
    full_scale_dbm: float = _spec("float", default=-20.0)
    noise_floor_dbm: Optional[float] = _spec("float", default=None, optional=True)
    noise_figure_db: float = _spec("float", default=20.0, minimum=0.0)
    sensitivity_dbm: Optional[float] = _spec("float", default=None, optional=True)
    detection_snr_db: float = _spec("float", default=13.0, above=0.0)
    detector_model: str = _spec("str", default="hard", choices=DETECTOR_MODELS)
    sample_format: str = _spec("str", default="ci16_le", choices=SAMPLE_FORMATS)
    freq_error_hz: float = _spec("float", default=5.0, minimum=0.0)

    def noise_dbm(self):
        """Noise power per complex sample (dBm over samp_rate): the explicit
        noise floor, else kTBF from the noise figure."""
        if self.noise_floor_dbm is not None:
            return self.noise_floor_dbm
        return -173.977 + self.noise_figure_db + 10.0 * math.log10(self.samp_rate)

    def sensitivity_for(self, pulse_width_s):
        """Weakest pulse (dBm) that is detected: the explicit sensitivity_dbm,
        else the power whose pulse E/N0 = P * w * fs / N equals
        detection_snr_db (the pulse_detector's automatic threshold, ~12-13 dB)."""
        if self.sensitivity_dbm is not None:
            return self.sensitivity_dbm
        return (self.noise_dbm() + self.detection_snr_db
                - 10.0 * math.log10(pulse_width_s * self.samp_rate))


@dataclass
class AntennaSpec:
    """Directional antenna (core.antenna spec) and its mounting."""
    pattern: str = _spec("str", default="default")
    mount_offset_deg: float = _spec("float", default=0.0)
    omni_gain_db: float = _spec("float", default=0.0)


@dataclass
class PathSpec:
    """Scripted open-loop path."""
    waypoints: list = _spec("waypoints", default=[])
    loop: bool = _spec("bool", default=True)
    capture_radius_m: float = _spec("float", default=5.0, above=0.0)


@dataclass
class VehicleSpec:
    """Multirotor start pose, flight parameters and scripted path."""
    x: float = _spec("float", default=0.0)
    y: float = _spec("float", default=0.0)
    altitude_m: float = _spec("float", default=50.0)
    yaw_deg: float = _spec("float", default=0.0)
    speed_m_s: float = _spec("float", default=10.0, above=0.0)
    yaw_rate_deg_s: float = _spec("float", default=40.0)
    max_speed_m_s: float = _spec("float", default=15.0, above=0.0)
    max_accel_m_s2: float = _spec("float", default=4.0, above=0.0)
    velocity_tau_s: float = _spec("float", default=0.6, above=0.0)
    yaw_rate_tau_s: float = _spec("float", default=0.3, above=0.0)
    max_yaw_rate_deg_s: float = _spec("float", default=200.0, above=0.0)
    telemetry_rate_hz: float = _spec("float", default=25.0, minimum=1.0, maximum=200.0)
    path: PathSpec = field(default_factory=PathSpec, metadata={"kind": "section", "cls": PathSpec})
    attitude: Optional[AttitudeSpec] = field(
        default=None, metadata={"kind": "section", "cls": AttitudeSpec, "optional": True})


@dataclass
class CwInterferer:
    freq_hz: float = _spec("float", above=0.0)
    power_dbm: float = _spec("float")


@dataclass
class ImpulsiveNoise:
    rate_hz: float = _spec("float", minimum=0.0)
    power_dbm: float = _spec("float")
    width_s: float = _spec("float", default=1e-4, above=0.0)


@dataclass
class Impairments:
    """IQ-level impairments (missed pulses also apply at pulse level)."""
    missed_pulse_prob: float = _spec("float", default=0.0, minimum=0.0, maximum=1.0)
    cw_interferer: Optional[CwInterferer] = field(
        default=None, metadata={"kind": "section", "cls": CwInterferer, "optional": True})
    impulsive: Optional[ImpulsiveNoise] = field(
        default=None, metadata={"kind": "section", "cls": ImpulsiveNoise, "optional": True})


@dataclass
class EstimatorSpec:
    """What the estimator is told (not used by the simulator): the paper's
    mismatched model P = 10 dBm, n = 2, and the localisation threshold."""
    power_dbm: float = _spec("float", default=10.0)
    pathloss_n: float = _spec("float", default=2.0, above=0.0)
    sigma_db: float = _spec("float", default=2.0, above=0.0)
    sigma_q_m: float = _spec("float", default=2.0, minimum=0.0)
    localized_det: float = _spec("float", default=2e4, above=0.0)
    # issue 21: mismatch and tracker options (null: the tracker's default)
    mount_offset_deg: Optional[float] = _spec("float", default=None, optional=True,
                                              minimum=-360.0, maximum=360.0)
    model: Optional[str] = _spec("str", default=None, optional=True, choices=TRACKER_MODELS)
    n_particles: Optional[int] = _spec("int", default=None, optional=True, minimum=100,
                                       maximum=1000000)
    m: Optional[int] = _spec("int", default=None, optional=True, minimum=2, maximum=1000)
    offset_drift_db: Optional[float] = _spec("float", default=None, optional=True, minimum=0.0)
    # the offset's rate: its prior sd (dB/s) and drift (docs/tracker.md "Offset trend")
    offset_rate_sd_db_s: Optional[float] = _spec("float", default=None, optional=True,
                                                 minimum=0.0, maximum=100.0)
    offset_rate_drift: Optional[float] = _spec("float", default=None, optional=True,
                                               minimum=0.0, maximum=100.0)
    outlier_prob: Optional[float] = _spec("float", default=None, optional=True, minimum=0.0,
                                          maximum=1.0)
    localize_updates: Optional[int] = _spec("int", default=None, optional=True, minimum=1)
    localize_max_bimodality: Optional[float] = _spec("float", default=None, optional=True,
                                                     above=0.0, maximum=1.0)
    max_gap: Optional[float] = _spec("float", default=None, optional=True, above=0.0)
    # the prior sd of the antenna's heading error the tracker estimates, and the part
    # of it that differs between tags (docs/tracker.md "Boresight error")
    boresight_sd_deg: Optional[float] = _spec("float", default=None, optional=True,
                                              minimum=0.0, maximum=45.0)
    boresight_tag_sd_deg: Optional[float] = _spec("float", default=None, optional=True,
                                                  minimum=0.0, maximum=45.0)
    boresight_shared: Optional[bool] = _spec("bool", default=None, optional=True)
    # the bearing in the tilted airframe's plane and the tags' height spread there
    # (docs/tracker.md "Attitude")
    use_attitude: Optional[bool] = _spec("bool", default=None, optional=True)
    tag_height_sd_m: Optional[float] = _spec("float", default=None, optional=True,
                                             minimum=0.0, maximum=1000.0)

    # the TrackerConfig fields a scenario may set (estimation.tracker.TrackerConfig)
    TRACKER_OPTIONS = ("model", "n_particles", "m", "max_gap", "offset_drift_db",
                       "offset_rate_sd_db_s", "offset_rate_drift",
                       "outlier_prob", "localize_updates", "localize_max_bimodality",
                       "boresight_sd_deg", "boresight_tag_sd_deg", "boresight_shared",
                       "use_attitude", "tag_height_sd_m")

    def tracker_options(self):
        """TrackerConfig fields this section sets beyond the paper's model (nulls left out)."""
        names = self.TRACKER_OPTIONS
        return {k: getattr(self, k) for k in names if getattr(self, k) is not None}


@dataclass
class Scenario:
    """A complete simulation scenario (see docs/simulator.md)."""
    area: Area = field(metadata={"kind": "section", "cls": Area})
    origin: Origin = field(metadata={"kind": "section", "cls": Origin})
    tags: List[TagSpec] = field(metadata={"kind": "tags"})
    name: str = _spec("str", default="scenario")
    description: str = _spec("str", default="")
    seed: int = _spec("int", default=0, minimum=0)
    duration_s: float = _spec("float", default=300.0, above=0.0)
    start_time: str = _spec("str", default="2026-01-01T00:00:00Z")
    rssi_noise_db: float = _spec("float", default=2.0, minimum=0.0)
    terrain: TerrainSpec = field(default_factory=TerrainSpec,
                                 metadata={"kind": "section", "cls": TerrainSpec})
    receiver: ReceiverSpec = field(default_factory=ReceiverSpec,
                                   metadata={"kind": "section", "cls": ReceiverSpec})
    antenna: AntennaSpec = field(default_factory=AntennaSpec,
                                 metadata={"kind": "section", "cls": AntennaSpec})
    vehicle: VehicleSpec = field(default_factory=VehicleSpec,
                                 metadata={"kind": "section", "cls": VehicleSpec})
    impairments: Impairments = field(default_factory=Impairments,
                                     metadata={"kind": "section", "cls": Impairments})
    estimator: EstimatorSpec = field(default_factory=EstimatorSpec,
                                     metadata={"kind": "section", "cls": EstimatorSpec})
    propagation: PropagationSpec = field(default_factory=PropagationSpec,
                                         metadata={"kind": "section", "cls": PropagationSpec})
    telemetry: TelemetrySpec = field(default_factory=TelemetrySpec,
                                     metadata={"kind": "section", "cls": TelemetrySpec})
    planner: PlannerSpec = field(default_factory=PlannerSpec,
                                 metadata={"kind": "section", "cls": PlannerSpec})
    source: str = field(default="<memory>", metadata={"kind": "internal"})

    # -- conveniences used by the simulators and other components ---------
    @property
    def tag_freqs(self):
        """Nominal carrier of every tag (Hz): the pulse_detector's tag_freqs."""
        return [t.freq_hz for t in self.tags]

    @property
    def start_epoch(self):
        """Recording start as UNIX seconds (from ``start_time``)."""
        return parse_iso_utc(self.start_time)

    def replace(self, **changes):
        """A copy with top-level fields replaced (dataclasses.replace)."""
        return dataclasses.replace(copy.deepcopy(self), **changes)

    def to_dict(self):
        """The scenario as a mapping ``scenario_from_dict`` loads back to an equal one."""
        d = dataclasses.asdict(self)
        d.pop("source", None)
        path = d.get("vehicle", {}).get("path") or {}
        if not path.get("waypoints") and path.get("loop", True):
            # no waypoints: the default loop hovers in place, but an explicit
            # ``loop: true`` without waypoints is refused (_check_path), so leave it out
            path.pop("loop", None)
        return d


# --- validation --------------------------------------------------------------

def _fail(source, key, message):
    raise ScenarioError(f"{source}: key '{key}': {message}")


def _convert(value, meta, key, source):
    kind = meta["kind"]
    if value is None:
        if meta.get("optional"):
            return None
        _fail(source, key, "must not be empty (null)")
    if kind == "float":
        if isinstance(value, bool):
            _fail(source, key, f"must be a number, got {value!r}")
        if isinstance(value, str):
            try:
                value = float(value)
            except ValueError:
                _fail(source, key, f"must be a number, got {value!r}")
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            _fail(source, key, f"must be a finite number, got {value!r}")
        value = float(value)
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(source, key, f"must be an integer, got {value!r}")
    elif kind == "bool":
        if not isinstance(value, bool):
            _fail(source, key, f"must be true or false, got {value!r}")
    elif kind == "str":
        if not isinstance(value, str):
            _fail(source, key, f"must be a string, got {value!r}")
    elif kind == "polygons":
        if not isinstance(value, list):
            _fail(source, key, "must be a list of polygons, each a list of [x, y] points")
        value = [_convert(v, {"kind": "waypoints"}, f"{key}[{j}]", source)
                 for j, v in enumerate(value)]
    elif kind == "waypoints":
        if not isinstance(value, list):
            _fail(source, key, "must be a list of [x, y] or [x, y, z] points")
        pts = []
        for i, p in enumerate(value):
            if not isinstance(p, (list, tuple)) or len(p) not in (2, 3):
                _fail(source, f"{key}[{i}]", f"must be [x, y] or [x, y, z], got {p!r}")
            pts.append([_convert(c, {"kind": "float"}, f"{key}[{i}]", source) for c in p])
        value = pts
    elif kind == "pairs":
        if not isinstance(value, list):
            _fail(source, key, f"must be a list of {meta['doc']} pairs")
        pts = []
        for i, p in enumerate(value):
            if not isinstance(p, (list, tuple)) or len(p) != 2:
                _fail(source, f"{key}[{i}]", f"must be {meta['doc']}, got {p!r}")
            pts.append([_convert(c, {"kind": "float"}, f"{key}[{i}]", source) for c in p])
        value = pts
    elif kind == "floats":
        if not isinstance(value, list):
            _fail(source, key, "must be a list of numbers")
        value = [_convert(c, {"kind": "float"}, f"{key}[{i}]", source) for i, c in enumerate(value)]
    if kind in ("float", "int"):
        if meta.get("min") is not None and value < meta["min"]:
            _fail(source, key, f"must be >= {meta['min']}, got {value!r}")
        if meta.get("above") is not None and value <= meta["above"]:
            _fail(source, key, f"must be > {meta['above']}, got {value!r}")
        if meta.get("max") is not None and value > meta["max"]:
            _fail(source, key, f"must be <= {meta['max']}, got {value!r}")
    if meta.get("choices") and value not in meta["choices"]:
        _fail(source, key, f"must be one of {list(meta['choices'])}, got {value!r}")
    return value


def _build(cls, mapping, prefix, source, defaults=None):
    """Instantiate dataclass ``cls`` from ``mapping``, checking every key."""
    if mapping is None:
        mapping = {}
    if not isinstance(mapping, dict):
        _fail(source, prefix or "<top>", f"must be a mapping, got {type(mapping).__name__}")
    merged = dict(defaults or {})
    merged.update(mapping)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.metadata.get("kind") != "internal"}
    for key in merged:
        if key not in fields:
            where = f"{prefix}.{key}" if prefix else str(key)
            _fail(source, where, f"unknown key (allowed: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, f in fields.items():
        where = f"{prefix}.{name}" if prefix else name
        meta = f.metadata
        if name not in merged:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                _fail(source, where, "is required")
            continue
        value = merged[name]
        kind = meta.get("kind")
        if kind == "section":
            if value is None and meta.get("optional"):
                kwargs[name] = None
            else:
                kwargs[name] = _build(meta["cls"], value, where, source)
        elif kind == "tags":
            kwargs[name] = value  # handled by the caller
        else:
            kwargs[name] = _convert(value, meta, where, source)
    return cls(**kwargs)


def loop_can_finish(waypoints, capture_radius_m):
    """True if a looping path always has a waypoint out of reach: two waypoints
    more than 2 x capture_radius_m apart (horizontally) cannot both be within
    capture_radius_m of the vehicle, so advancing to the next one ends
    (sim/vehicle.py ScriptedPath). False for fewer than two waypoints."""
    xy = [(float(p[0]), float(p[1])) for p in waypoints]
    return any(math.hypot(a[0] - b[0], a[1] - b[1]) > 2.0 * capture_radius_m
               for i, a in enumerate(xy) for b in xy[i + 1:])


def _check_path(sc, path_raw, source):
    """A scripted path must be able to finish: ``loop: true`` needs something to reach."""
    path = sc.vehicle.path
    loop_given = isinstance(path_raw, dict) and "loop" in path_raw
    if not path.loop or (not path.waypoints and not loop_given):
        return          # no waypoints and the default loop: hover in place (sim/vehicle.py)
    if not path.waypoints:
        _fail(source, "vehicle.path.waypoints",
              "a looping path (loop: true) needs waypoints to fly to, got none; give at "
              "least two, or set loop: false to hover in place")
    if not loop_can_finish(path.waypoints, path.capture_radius_m):
        _fail(source, "vehicle.path.waypoints",
              f"a looping path needs two waypoints more than 2 x capture_radius_m = "
              f"{2 * path.capture_radius_m:g} m apart, or it can loop forever without "
              f"flying anywhere; got {path.waypoints!r}")


def max_carrier_offset_hz(tag, duration_s):
    """Largest |offset| of the tag's carrier from its nominal over [0, duration_s]
    (Hz): its curve sampled at every breakpoint and 2001 points between."""
    t = np.linspace(0.0, float(duration_s), 2001)
    knots = [p[0] for p in tag.drift_curve if 0.0 <= p[0] <= duration_s]
    t = np.concatenate([t, knots])
    return float(np.max(np.abs(tag.carrier_offset_hz(t))))


def _check_collar_behaviour(sc, source):
    """period_changes, drift_curve, collar and rates (docs/simulator.md "Collars
    that switch rate and drift"): pairs in time order, periods the collar has."""
    collars = None
    for i, t in enumerate(sc.tags):
        for name in ("period_changes", "drift_curve"):
            last = None
            for j, p in enumerate(getattr(t, name)):
                key = f"tags[{i}].{name}[{j}]"
                if not 0.0 <= p[0] <= 86400.0:
                    _fail(source, key, f"time {p[0]:g} s must be in [0, 86400]")
                if last is not None and p[0] <= last:
                    _fail(source, key, f"times must increase, {p[0]:g} s follows {last:g} s")
                last = p[0]
                if name == "drift_curve" and abs(p[1]) > 1e5:
                    _fail(source, key, f"offset {p[1]:g} Hz must be within +-1e5 Hz")
        periods = [t.period_s]
        for j, (_, period) in enumerate(t.period_changes):
            key = f"tags[{i}].period_changes[{j}]"
            if not 0.01 <= period <= 3600.0:
                _fail(source, key, f"period {period:g} s must be in [0.01, 3600]")
            if t.pulse_width_s >= period:
                _fail(source, key, f"period {period:g} s must be longer than pulse_width_s")
            if t.period_jitter_s >= 0.5 * (period - t.pulse_width_s):
                _fail(source, key, f"period {period:g} s: period_jitter_s must be below half "
                                   "the gap between pulses")
            periods.append(period)
        for j, r in enumerate(t.rates):
            if not 0.01 <= r <= 3600.0:
                _fail(source, f"tags[{i}].rates[{j}]", f"period {r:g} s must be in [0.01, 3600]")
        if t.collar is not None:
            if collars is None:
                from .site import load_collars
                collars = load_collars()
            if t.collar not in collars:
                _fail(source, f"tags[{i}].collar", f"unknown collar model {t.collar!r} "
                                                   f"(bundled: {', '.join(sorted(collars))})")
        if t.rates or t.collar is not None:
            allowed = t.allowed_periods()
            key = f"tags[{i}].rates" if t.rates else f"tags[{i}].collar"
            for period in periods:
                if min(abs(period - a) for a in allowed) > 1e-6 * period:
                    _fail(source, key, f"the collar pulses at {period:g} s, not one of its "
                                       f"rates {allowed}")


def _check_carriers(sc, source):
    """The carrier rule (core.carriers) with the pulse_detector's default tolerance:
    the tags' carriers with their offsets and drift over duration_s, apart and
    inside the receiver band."""
    rx = sc.receiver
    try:
        check_carriers([t.freq_hz for t in sc.tags], rx.center_freq, rx.samp_rate,
                       pulse_width_s=min(t.pulse_width_s for t in sc.tags), key="tags",
                       offsets=[max_carrier_offset_hz(t, sc.duration_s) for t in sc.tags],
                       labels=[f"tags[{i}].freq_hz" for i in range(len(sc.tags))])
    except CarrierError as exc:
        _fail(source, exc.key, exc.text)


def _check_consistency(sc, source):
    a = sc.area
    if a.xmax <= a.xmin:
        _fail(source, "area.xmax", f"must be > area.xmin ({a.xmin}), got {a.xmax}")
    if a.ymax <= a.ymin:
        _fail(source, "area.ymax", f"must be > area.ymin ({a.ymin}), got {a.ymax}")
    _check_collar_behaviour(sc, source)
    _check_carriers(sc, source)
    for i, t in enumerate(sc.tags):
        if t.pulse_width_s >= t.period_s:
            _fail(source, f"tags[{i}].pulse_width_s", "must be shorter than period_s")
        if t.period_jitter_s >= 0.5 * (t.period_s - t.pulse_width_s):
            _fail(source, f"tags[{i}].period_jitter_s",
                  "must be below half the gap between pulses (period_s - pulse_width_s)")
        bxmin, bxmax, bymin, bymax = a.tag_bounds()
        for axis, lo, hi in (("x", bxmin, bxmax), ("y", bymin, bymax)):
            v = getattr(t, axis)
            if v is not None and not lo <= v <= hi:
                _fail(source, f"tags[{i}].{axis}", f"{v} is outside the area [{lo}, {hi}]"
                      + (f" (area.tag_margin_m {a.tag_margin_m:g} included)"
                         if a.tag_margin_m else ""))
    if sc.terrain.type == "geotiff":
        if not sc.terrain.path:
            _fail(source, "terrain.path", "is required for terrain type geotiff")
        # a relative DEM path is relative to the scenario file's folder
        if not os.path.isabs(sc.terrain.path) and os.path.isfile(str(source)):
            sc.terrain.path = os.path.join(os.path.dirname(os.path.abspath(source)), sc.terrain.path)
        if not os.path.isfile(sc.terrain.path):
            _fail(source, "terrain.path", f"GeoTIFF {sc.terrain.path} not found")
    try:
        parse_iso_utc(sc.start_time)
    except ValueError:
        _fail(source, "start_time", f"must be an ISO 8601 time such as 2026-01-01T00:00:00Z, "
                                    f"got {sc.start_time!r}")


# --- ranges and cost (issue 24; docs/simulator.md "Ranges and cost") -----------

UTC_2000 = 946684800.0     # the tlog reader refuses record stamps before 2000 (recordings.tlog_io)
UTC_2100 = 4102444800.0
# (key, lo, hi): every numeric key a scenario may set beyond its type's checks.
# None bounds are open; the why is in docs/simulator.md.
RANGES = (
    ("duration_s", 0.0, 86400.0),
    ("rssi_noise_db", 0.0, 60.0),
    ("origin.alt_m", -500.0, 9000.0),
    ("area.xmin", -1e6, 1e6), ("area.xmax", -1e6, 1e6),
    ("area.ymin", -1e6, 1e6), ("area.ymax", -1e6, 1e6),
    ("terrain.resolution_m", 0.5, 1000.0), ("terrain.relief_m", 0.0, 9000.0),
    ("terrain.spectral_exponent", 0.0, 10.0), ("terrain.relief_scale", 0.0, 100.0),
    ("receiver.samp_rate", 1e3, 2e8), ("receiver.center_freq", 1e3, 1e11),
    ("receiver.full_scale_dbm", -150.0, 30.0), ("receiver.noise_floor_dbm", -200.0, 30.0),
    ("receiver.noise_figure_db", 0.0, 60.0), ("receiver.sensitivity_dbm", -200.0, 30.0),
    ("receiver.detection_snr_db", 0.0, 60.0), ("receiver.freq_error_hz", 0.0, 1e4),
    ("antenna.mount_offset_deg", -360.0, 360.0), ("antenna.omni_gain_db", -50.0, 50.0),
    ("vehicle.x", -1e6, 1e6), ("vehicle.y", -1e6, 1e6),
    ("vehicle.altitude_m", 0.5, 10000.0), ("vehicle.yaw_deg", -360.0, 360.0),
    ("vehicle.speed_m_s", 0.0, 100.0), ("vehicle.yaw_rate_deg_s", -1000.0, 1000.0),
    ("vehicle.max_speed_m_s", 0.0, 100.0), ("vehicle.max_accel_m_s2", 0.0, 100.0),
    ("vehicle.velocity_tau_s", 0.0, 60.0), ("vehicle.yaw_rate_tau_s", 0.0, 60.0),
    ("vehicle.max_yaw_rate_deg_s", 0.0, 1000.0),
    ("impairments.cw_interferer.power_dbm", -200.0, 60.0),
    ("impairments.impulsive.rate_hz", 0.0, 1e4),
    ("impairments.impulsive.power_dbm", -200.0, 60.0),
    ("impairments.impulsive.width_s", 0.0, 0.1),
    ("estimator.power_dbm", -50.0, 60.0), ("estimator.pathloss_n", 0.0, 10.0),
    ("estimator.sigma_db", 0.0, 60.0), ("estimator.sigma_q_m", 0.0, 1000.0),
)
TAG_RANGES = (
    ("x", -1e6, 1e6), ("y", -1e6, 1e6), ("power_dbm", -50.0, 60.0), ("pathloss_n", 0.0, 10.0),
    ("ref_distance_m", 0.0, 1000.0), ("height_m", 0.0, 1000.0), ("sigma_q_m", 0.0, 1000.0),
    ("pulse_width_s", 1e-4, 1.0), ("period_s", 0.01, 3600.0), ("period_jitter_s", 0.0, 3600.0),
    ("freq_offset_hz", -1e5, 1e5), ("drift_hz_per_s", -1000.0, 1000.0),
    ("drift_hz_per_s2", -10.0, 10.0),
)
# memory and time bounds of what a scenario makes the simulator allocate
MAX_TERRAIN_CELLS = 4_000_000         # a synthetic DEM grid (~80 B a cell while it is made)
MAX_IQ_CHUNK_BYTES = 1 << 30          # one IQ chunk (1 s) of complex samples and temporaries
IQ_BYTES_PER_SAMPLE = 64              # complex64 buffers and complex128 temporaries per sample
MAX_IQ_SAMPLES = 2e10                 # samples of one simulated recording (~hours of CPU)
MAX_PULSES = 5e6                      # pulses of one scenario (tags x duration / period)


def _value(obj, path):
    for part in path.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            return None
    return obj


def _check_ranges(sc, source):
    """Every numeric key within RANGES / TAG_RANGES, the start time within
    2000..2100 (what the tlog reader and SigMF times accept), the noise floor
    inside the sample format's range; one line naming the key."""
    def check(key, v, lo, hi):
        if v is not None and not (lo <= float(v) <= hi):
            _fail(source, key, f"must be in [{lo:g}, {hi:g}], got {v:g}")
    for key, lo, hi in RANGES:
        check(key, _value(sc, key), lo, hi)
    for i, t in enumerate(sc.tags):
        for key, lo, hi in TAG_RANGES:
            check(f"tags[{i}].{key}", getattr(t, key), lo, hi)
    try:
        t0 = parse_iso_utc(sc.start_time)
    except ValueError:
        return                                      # named by _check_consistency
    if not (UTC_2000 <= t0 and t0 + sc.duration_s < UTC_2100):
        _fail(source, "start_time", f"must lie in 2000-01-01 .. 2100-01-01 with the "
                                    f"recording (the tlog and SigMF times), got {sc.start_time!r}")
    rx = sc.receiver
    noise = rx.noise_dbm()
    dbfs = noise - rx.full_scale_dbm
    lo = -80.0 if rx.sample_format == "ci16_le" else -250.0
    if not lo <= dbfs <= -3.0:
        key = "receiver.noise_floor_dbm" if rx.noise_floor_dbm is not None else \
            "receiver.noise_figure_db"
        _fail(source, key,
              f"the noise floor {noise:g} dBm is {dbfs:+.1f} dB from full scale "
              f"(receiver.full_scale_dbm {rx.full_scale_dbm:g}); it must be within "
              f"[{lo:g}, -3] dBFS for {rx.sample_format}, or the IQ is all zero "
              f"(below one LSB) or clipped")


def _check_names(sc, source):
    """Tag names without control characters (core.text.check_name): every export stays valid."""
    for i, t in enumerate(sc.tags):
        try:
            check_name(f"tags[{i}].name", t.name)
        except ValueError as exc:
            _fail(source, f"tags[{i}].name", str(exc).split(": ", 1)[1])


def scenario_cost(sc, iq=True):
    """Estimated cost of simulating ``sc``: {what: (amount, bound, key)} for the
    terrain grid, the pulses and, with ``iq``, the IQ chunk and total samples."""
    a = sc.area
    out = {}
    if sc.terrain.type == "synthetic":
        r = sc.terrain.resolution_m
        cells = ((a.xmax - a.xmin + 200.0) / r + 1) * ((a.ymax - a.ymin + 200.0) / r + 1)
        out["terrain cells"] = (cells, MAX_TERRAIN_CELLS, "terrain.resolution_m")
    pulses = sum(sc.duration_s / t.period_s for t in sc.tags)
    out["pulses"] = (pulses, MAX_PULSES, "tags[].period_s")
    if iq:
        fs = sc.receiver.samp_rate
        out["IQ chunk bytes"] = (fs * IQ_BYTES_PER_SAMPLE, MAX_IQ_CHUNK_BYTES, "receiver.samp_rate")
        out["IQ samples"] = (fs * sc.duration_s, MAX_IQ_SAMPLES, "duration_s")
    imp = sc.impairments.impulsive
    if imp is not None and imp.rate_hz > 0:
        out["impulsive duty cycle"] = (imp.rate_hz * imp.width_s, 0.5, "impairments.impulsive")
    return out


def check_cost(sc, iq=True, source=None):
    """ScenarioError naming the key when an estimate of ``scenario_cost`` is past
    its bound: refused before anything is allocated or simulated."""
    for what, (amount, bound, key) in scenario_cost(sc, iq).items():
        if amount > bound:
            _fail(source or sc.source, key, f"the scenario needs {amount:.3g} {what} "
                                            f"(at most {bound:.3g}; docs/simulator.md "
                                            f"\"Ranges and cost\")")


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses a mapping with the same key twice (YAML keeps the
    last silently)."""


def _unique_mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            continue
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first on line {seen[key] + 1})",
                key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)


def load_yaml_unique(stream):
    """yaml.safe_load that refuses duplicate keys (yaml.YAMLError naming the line)."""
    return yaml.load(stream, Loader=_UniqueKeyLoader)  # noqa: S506  (a SafeLoader subclass)


def scenario_from_dict(data, source="<memory>"):
    """Validate a parsed scenario mapping (as from YAML) into a Scenario."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: the file must hold a mapping of scenario keys")
    data = dict(data)
    tag_defaults = data.pop("tag_defaults", {}) or {}
    if not isinstance(tag_defaults, dict):
        _fail(source, "tag_defaults", "must be a mapping")
    tag_keys = {f.name for f in dataclasses.fields(TagSpec)}
    for key in tag_defaults:
        if key not in tag_keys:
            _fail(source, f"tag_defaults.{key}", f"unknown key (allowed: {', '.join(sorted(tag_keys))})")
    tags_raw = data.get("tags")
    if not isinstance(tags_raw, list) or not tags_raw:
        _fail(source, "tags", "must be a non-empty list of tags")
    sc = _build(Scenario, data, "", source)
    sc.tags = [_build(TagSpec, t, f"tags[{i}]", source, defaults=tag_defaults)
               for i, t in enumerate(tags_raw)]
    for i, t in enumerate(sc.tags):
        if t.name is None:
            t.name = f"tag{i}"
    sc.source = source
    _check_ranges(sc, source)
    _check_names(sc, source)
    _check_area_shape(sc, data.get("area"), source)
    _check_consistency(sc, source)
    _check_survey_conditions(sc, source)
    check_cost(sc, iq=False, source=source)
    vehicle_raw = data.get("vehicle")
    _check_path(sc, vehicle_raw.get("path") if isinstance(vehicle_raw, dict) else None, source)
    return sc


def load_scenario(path):
    """Load and validate a scenario YAML file; ``ScenarioError`` names key and file.

    ``path`` may also be the name of a bundled scenario ('paper_sim',
    'field_trial').
    """
    if not os.path.isfile(path):
        bundled = data_path("scenarios", f"{path}.yaml")
        if os.path.isfile(bundled):
            path = bundled
        else:
            raise FileNotFoundError(f"scenario file not found: {path}")
    with open(path) as f:
        try:
            data = load_yaml_unique(f)
        except yaml.YAMLError as exc:
            raise ScenarioError(f"{path}: not valid YAML: {exc}") from exc
    return scenario_from_dict(data, source=path)


def default_scenario():
    """The paper's simulation setup (data/scenarios/paper_sim.yaml)."""
    return load_scenario(DEFAULT_SCENARIO)
