"""What a mission records while it flies, and the one result builder.

Both engines feed a ``MissionLog`` (estimates, detected pulses, vehicle
poses) and end with ``MissionLog.result``, so every key of a MissionResult
means the same at pulse and at IQ level (docs/planner.md lists them):

* ``time_to_localize_s``, ``error_m``, ``nees``: at the first estimate of the
  tag that is localized (det(cov) below the threshold), against the truth at
  that estimate's time;
* ``final_estimate``: the tracker's state of the tag when the mission ends
  (localized tags keep being refined by pulses heard near them);
* ``error_end_m``: that estimate's distance from the tag's true position at
  the end (what the user gets; a tag that moved since its last update counts);
* ``n_pulses``: pulses of the tag the receiver reported (pulse level: the
  simulated detection; IQ level: pulse_detector's pulses, false alarms on
  the tag's channel included) among those emitted up to ``counted_until_s``;
* ``detection_rate``: ``n_pulses`` over the pulses the tag emitted up to
  ``counted_until_s``. ``counted_until_s`` is the mission's end minus the
  engine's reporting latency (0 at pulse level; at IQ level the detector
  reports a pulse only after the samples and the pose that follow it);
* ``mission_time_s``: simulated time when the engine stopped (the end of the
  control step in which the last tag was localized, or the time cap).

The operator's record of a tag. ``tag_result`` builds the one record per
tag that every table, export and map shows (mission, replay, demo,
``gyrocopter monitor``, the QT panel; CSV, GeoJSON and KML in export.py):
name, carrier, status (searching / tracking / localized), latitude and
longitude, the 95 % ellipse's semi-axes (m) and the direction of its major
axis (degrees clockwise from north, in [-90, 90), as the web map's feed),
the UTC and receiver time of the estimate, the UTC, receiver time and RSSI
of the last pulse heard, and the pulses used; in simulation also the error
against the truth. ENU stays the internal frame: positions are converted
with core.frames.enu_to_geodetic about the scenario's or recording's origin
only here, and the ENU mean and covariance ride along (``x_m``, ``y_m``,
``cov_m2``) for the exports' ellipse polygons. docs/replay.md "Tag table"
lists the keys and the time base.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.confidence import CONFIDENCE_LEVEL, ellipse_axes, grown_covariance
from ..core.frames import enu_to_geodetic
from ..core.jsonutil import to_jsonable
from ..core.timebase import iso_utc
from ..core.validate import finite, in_range
from ..estimation.tracker import nees

# suspect: the belief is tight, but the model does not explain the tag's pulses
# (estimation/consistency.py): never to be taken for a fix (docs/tracker.md)
TAG_STATUSES = ("searching", "tracking", "suspect", "localized")
# the record's keys in table / CSV order (docs/replay.md "Tag table")
RESULT_KEYS = ("tag", "name", "freq_hz", "status", "lat_deg", "lon_deg", "semi_major_m",
               "semi_minor_m", "orientation_deg", "ellipse_utc", "estimate_utc", "estimate_time_s",
               "last_heard_utc", "last_heard_time_s", "last_rssi_db", "pulses_used")
# added when the truth is known (simulation): the shown estimate's error against the
# truth at the estimate's time, and when the tag was declared localized
SIMULATION_KEYS = ("error_m", "localized_time_s")


def check_origin(origin, name="origin"):
    """(lat_deg, lon_deg[, alt_m]) -> checked (lat, lon, alt) floats, or None for None."""
    if origin is None:
        return None
    try:
        vals = [v for v in origin]
    except TypeError:
        raise ValueError(f"{name} must be (lat_deg, lon_deg[, alt_m]), got {origin!r}") from None
    if len(vals) not in (2, 3):
        raise ValueError(f"{name} must be (lat_deg, lon_deg[, alt_m]), got {origin!r}")
    lat = in_range(f"{name} lat_deg", vals[0], -90.0, 90.0)
    lon = in_range(f"{name} lon_deg", vals[1], -180.0, 180.0)
    alt = finite(f"{name} alt_m", vals[2]) if len(vals) == 3 else 0.0
    return (lat, lon, alt)


def utc_of(time_s, start_epoch):
    """Receiver time (s) -> ISO 8601 UTC with milliseconds ('2026-03-01T22:03:12.345Z').

    ``start_epoch``: UNIX seconds of receiver time 0 (a recording's first
    sample, a mission's start); 0.0 when the receiver clock is UNIX time
    itself (UHD rx_time from the PC clock, docs/field.md). None (unknown) or
    no time gives None.
    """
    if time_s is None or start_epoch is None:
        return None
    ms = int(round((float(start_epoch) + float(time_s)) * 1000.0))   # rounded, as time_s
    text = iso_utc(ms // 1000)                                          # ...SS.000000Z
    return f"{text[:19]}.{ms % 1000:03d}Z"


def tag_status(estimate, localized=None):
    """searching (no estimate yet) | tracking | suspect | localized (``localized``
    overrides the estimate's own flag, e.g. a mission's first localization; a
    ``suspect`` estimate, estimation/consistency.py, is never localized)."""
    if estimate is None:
        return "searching"
    flag = estimate["localized"] if localized is None else localized
    if flag:
        return "localized"
    return "suspect" if estimate.get("suspect") else "tracking"


def _round(v, digits):
    return None if v is None else round(float(v), digits)


def tag_result(tag, name=None, freq_hz=None, estimate=None, origin=None, start_epoch=None,
               last_pulse=None, pulses_used=0, localized=None, localized_time_s=None,
               true_xy=None, shown_time_s=None):
    """The operator's record of one tag (module docstring; a JSON-ready dict).

    ``estimate``: the tracker's estimate dict (docs/architecture.md: x, y,
    cov, time, localized) or None (never estimated: searching);
    ``origin``: (lat, lon[, alt]) of the ENU frame, or None (lat/lon None);
    ``start_epoch``: see ``utc_of``; ``last_pulse``: the last pulse heard
    (a dict with ``time`` and ``rssi_db``) or None; ``pulses_used``: the
    tag's pulses the tracker had (with a pose) up to the estimate, None if
    unknown; ``localized``: overrides the
    estimate's flag; ``localized_time_s`` and ``true_xy`` (the truth at the
    estimate's time, ENU m) add the simulation keys. ``shown_time_s``: the
    receiver time the record is shown for (default the estimate's own); the
    ellipse and ``cov_m2`` are then the covariance grown by the tag's random
    walk (the estimate's ``sigma_q``, core.confidence.grown_covariance) to that
    time, which ``ellipse_time_s`` / ``ellipse_utc`` give. Numbers are rounded to
    what they mean (lat/lon 1e-7 deg = 1 cm, metres to cm, times to ms).
    """
    origin = check_origin(origin)
    tag = int(tag)
    rec = {"tag": tag, "name": name or f"tag{tag}",
           "freq_hz": None if freq_hz is None else float(freq_hz),
           "status": tag_status(estimate, localized), "lat_deg": None, "lon_deg": None,
           "semi_major_m": None, "semi_minor_m": None, "orientation_deg": None,
           "estimate_utc": None, "estimate_time_s": None, "last_heard_utc": None,
           "last_heard_time_s": None, "last_rssi_db": None,
           "pulses_used": None if pulses_used is None else int(pulses_used),
           "confidence": CONFIDENCE_LEVEL, "x_m": None, "y_m": None, "cov_m2": None,
           "ellipse_time_s": None, "ellipse_utc": None}
    if estimate is not None:
        x = finite(f"tag {tag} estimate x", estimate["x"])
        y = finite(f"tag {tag} estimate y", estimate["y"])
        t = finite(f"tag {tag} estimate time", estimate["time"])
        shown = t if shown_time_s is None else finite(f"tag {tag} shown time", shown_time_s)
        sigma_q = estimate.get("sigma_q")
        cov = np.ravel(estimate["cov"]) if sigma_q is None else \
            grown_covariance(estimate["cov"], sigma_q, shown - t)
        cov = [float(v) for v in np.ravel(cov)]
        major, minor, heading = ellipse_axes(cov)        # 95 % (core.confidence)
        rec.update(semi_major_m=_round(major, 2), semi_minor_m=_round(minor, 2),
                   orientation_deg=_round(math.degrees(heading), 1),
                   estimate_time_s=_round(t, 3), estimate_utc=utc_of(t, start_epoch),
                   x_m=_round(x, 3), y_m=_round(y, 3), cov_m2=cov,
                   ellipse_time_s=_round(max(shown, t), 3),
                   ellipse_utc=utc_of(max(shown, t), start_epoch))
        if origin is not None:
            lat, lon, _ = enu_to_geodetic(np.array([x]), np.array([y]), np.zeros(1), *origin)
            rec["lat_deg"], rec["lon_deg"] = _round(lat[0], 7), _round(lon[0], 7)
    if last_pulse is not None:
        t = finite(f"tag {tag} last pulse time", last_pulse["time"])
        rec.update(last_heard_time_s=_round(t, 3), last_heard_utc=utc_of(t, start_epoch))
        if last_pulse.get("rssi_db") is not None:
            rec["last_rssi_db"] = _round(finite(f"tag {tag} last pulse rssi_db",
                                                last_pulse["rssi_db"]), 2)
    if true_xy is not None or localized_time_s is not None:
        rec["error_m"] = None
        if true_xy is not None and estimate is not None:
            rec["error_m"] = _round(math.hypot(estimate["x"] - true_xy[0],
                                               estimate["y"] - true_xy[1]), 2)
        rec["localized_time_s"] = _round(localized_time_s, 3)
    return rec


def _hms(utc):
    return utc[11:19] if utc else None


def table_cells(rec):
    """{column: text} of one record for the tag tables (text, QT panel)."""
    geo = rec["lat_deg"] is not None
    cells = {"tag": str(rec["tag"]), "name": str(rec["name"]),
             "carrier (MHz)": "-" if rec["freq_hz"] is None else f"{rec['freq_hz'] / 1e6:.5f}",
             "status": rec["status"]}
    if geo:
        cells["latitude"] = f"{rec['lat_deg']:.5f}"
        cells["longitude"] = f"{rec['lon_deg']:.5f}"
    else:
        cells["east (m)"] = "-" if rec["x_m"] is None else f"{rec['x_m']:.1f}"
        cells["north (m)"] = "-" if rec["y_m"] is None else f"{rec['y_m']:.1f}"
    if rec["semi_major_m"] is None:
        cells["95% axes (m)"], cells["axis (deg)"] = "-", "-"
    else:
        cells["95% axes (m)"] = f"{rec['semi_major_m']:.0f} x {rec['semi_minor_m']:.0f}"
        cells["axis (deg)"] = f"{rec['orientation_deg']:.0f}"
    # the ellipse is the one grown to this time (core.confidence.grown_covariance)
    t_ell = rec.get("ellipse_time_s")
    cells["ellipse at (UTC)"] = (_hms(rec.get("ellipse_utc")) if rec.get("ellipse_utc")
                                 else "-" if t_ell is None else f"t={t_ell:.1f}s")
    for key, col, t in (("estimate_utc", "estimate", "estimate_time_s"),
                        ("last_heard_utc", "last heard", "last_heard_time_s")):
        if rec[key]:
            cells[col + " (UTC)"] = _hms(rec[key])
        else:
            cells[col + " (UTC)"] = "-" if rec[t] is None else f"t={rec[t]:.1f}s"
    cells["RSSI (dB)"] = "-" if rec["last_rssi_db"] is None else f"{rec['last_rssi_db']:.1f}"
    cells["pulses used"] = "-" if rec["pulses_used"] is None else str(rec["pulses_used"])
    if "error_m" in rec:
        cells["error (m)"] = "-" if rec["error_m"] is None else f"{rec['error_m']:.1f}"
        cells["localized at (s)"] = ("-" if rec["localized_time_s"] is None
                                     else f"{rec['localized_time_s']:.1f}")
    return cells


def format_tag_flights(records):
    """Which flight of a survey localized each tag (its ``flight``, or '-'), as text:
    ``gyrocopter survey`` and the replay of a survey print it under the tag table."""
    lines = ["tag  flight"]
    lines += [f"{rec['tag']:3d}  {rec['flight'] if rec['flight'] is not None else '-'}"
              for rec in records]
    return "\n".join(lines)


def format_tag_table(records, title=None):
    """The tag table as text: one line per record (``table_cells``), a header,
    and a line naming the UTC date and the confidence level."""
    if not records:
        return (title + "\n" if title else "") + "no tags"
    rows = [table_cells(r) for r in records]
    cols = list(rows[0])
    for r in rows[1:]:
        cols += [c for c in r if c not in cols]
    left = {"name", "status"}
    width = {c: max(len(c), *(len(r.get(c, "-")) for r in rows)) for c in cols}
    fmt = lambda c, text: text.ljust(width[c]) if c in left else text.rjust(width[c])
    lines = [title] if title else []
    lines.append("  ".join(fmt(c, c) for c in cols))
    lines += ["  ".join(fmt(c, r.get(c, "-")) for c in cols) for r in rows]
    dates = sorted({u[:10] for r in records for u in (r["estimate_utc"], r["last_heard_utc"]) if u})
    note = f"ellipse: {100 * CONFIDENCE_LEVEL:.0f} % confidence, axis clockwise from north"
    if dates:
        note = f"times UTC on {', '.join(dates)}; " + note
    if records and records[0]["lat_deg"] is None and records[0]["x_m"] is not None:
        note += "; positions ENU metres (no geodetic origin)"
    lines.append(note)
    return "\n".join(lines)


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
    origin: tuple = None          # (lat, lon, alt) of the ENU frame (the scenario's)
    start_epoch: float = None     # UNIX seconds of mission time 0 (the scenario's start_time)
    results: list = field(default_factory=list)   # tag_result records, one per tag
    complete: bool = True         # False: stopped early (Ctrl-C, SIGTERM, SIGHUP)
    stopped_by: str = None        # why it stopped early ("Ctrl-C", "SIGTERM", ...)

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
    def mean_error_end_m(self):
        """Mean over localized tags of ``error_end_m``: what the tag table shows (the
        estimate at the end against the truth at the end), beside ``mean_error_m``
        at each tag's localization (the paper's figure)."""
        errors = [t["error_end_m"] for t in self.tags
                  if t["localized"] and t.get("error_end_m") is not None]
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
            "mean_error_end_m": self.mean_error_end_m,
            "counted_until_s": self.counted_until_s,
            "wall_time_s": self.wall_time_s, "realtime_factor": self.realtime_factor,
            "vehicle_path": self.vehicle_path, "true_tracks": self.true_tracks,
            "origin": None if self.origin is None else {
                "lat_deg": self.origin[0], "lon_deg": self.origin[1], "alt_m": self.origin[2]},
            "start_epoch": self.start_epoch,
            "start_utc": utc_of(0.0, self.start_epoch), "results": self.results,
            "complete": self.complete, "stopped_by": self.stopped_by,
        })


class MissionIncomplete(Exception):
    """A mission stopped early (Ctrl-C, SIGTERM, SIGHUP); ``result`` is the
    MissionResult of what it flew (``complete`` False, ``mission_time_s`` the
    time reached) and ``cause`` the KeyboardInterrupt."""

    def __init__(self, result, cause):
        super().__init__(f"mission stopped at {result.mission_time_s:.1f} s "
                         f"({result.stopped_by})")
        self.result = result
        self.cause = cause


def stopped_early(result, cause):
    """Mark ``result`` incomplete and raise MissionIncomplete from ``cause``."""
    result.complete = False
    result.stopped_by = str(cause) or "Ctrl-C"
    raise MissionIncomplete(result, cause) from cause


def end_error_m(tag):
    """Distance (m) of a tag's estimate at the mission's end (``final_estimate``, else
    the one at localization) from its true position at the end (``true_final``), or
    None: the error of what the user gets, beside ``error_m`` at the localization
    instant (the paper's figure)."""
    est = tag.get("final_estimate") or tag.get("estimate_at_localization")
    truth = tag.get("true_final")
    if not est or truth is None:
        return None
    return float(math.hypot(est["x"] - truth[0], est["y"] - truth[1]))


def planner_settings(planner):
    """What a mission result records of its planner: the wall time of every
    decision (``planner_decision_ms``) where the planner keeps them (the
    informative planner, docs/planner.md)."""
    decisions = getattr(planner, "decision_ms", None)
    return {} if decisions is None else {"planner_decision_ms": list(decisions)}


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
        self.received_times = [[] for _ in range(n)]   # when each was heard (folds: later)
        self.last_pulse = [None] * n        # per tag: {"time", "rssi_db"} of the latest heard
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

    def note_detected(self, tag, time, rssi_db=None, received_s=None):
        """One pulse of ``tag`` reported by the receiver at ``time`` (RSSI
        ``rssi_db`` dB, for the record's "last heard"), heard at mission time
        ``received_s`` (default ``time``; a folded pulse is heard up to K - 1
        fold periods after it came, docs/detector.md)."""
        if 0 <= tag < len(self.detected_times):
            self.detected_times[tag].append(float(time))
            self.received_times[tag].append(float(time if received_s is None else received_s))
            last = self.last_pulse[tag]
            if last is None or float(time) >= last["time"]:
                self.last_pulse[tag] = {"time": float(time),
                                        "rssi_db": None if rssi_db is None else float(rssi_db)}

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
            tags[-1]["error_end_m"] = end_error_m(tags[-1])
        tracks = [{"time": [], "x": [], "y": []} for _ in range(setup.n_tags)]
        for t in self.track_times:
            pos = self.truth.tag_positions(t)
            for i, tr in enumerate(tracks):
                tr["time"].append(t)
                tr["x"].append(float(pos[i, 0]))
                tr["y"].append(float(pos[i, 1]))
        origin = (sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m)
        start_epoch = sc.start_epoch
        results = []
        for i, t in enumerate(tags):
            # what the user gets: the tracker's estimate at the end (the one at
            # localization if the tracker has none), against the truth at the end
            # (a moving tag's estimate ages: error_end_m)
            est = t["final_estimate"] or t["estimate_at_localization"]
            true_xy = None if est is None else truth_end[i, :2]
            # pulses the estimate could use: those heard up to its time
            used = 0 if est is None else sum(1 for p in self.detected_times[i]
                                             if p <= est["time"] + 1e-9)
            results.append(tag_result(
                i, name=sc.tags[i].name, freq_hz=sc.tags[i].freq_hz, estimate=est,
                origin=origin, start_epoch=start_epoch, last_pulse=self.last_pulse[i],
                pulses_used=used, localized=t["localized"],
                localized_time_s=t["time_to_localize_s"], true_xy=true_xy, shown_time_s=end))
        return MissionResult(method=setup.method, planner_mode=setup.planner_mode,
                             seed=setup.seeds.seed, truth_seed=setup.seeds.truth_seed,
                             scenario=sc.name, settings=setup.settings(**engine_settings),
                             tags=tags, mission_time_s=end, wall_time_s=float(wall_time_s),
                             vehicle_path=self.path, true_tracks=tracks,
                             fidelity=setup.fidelity, terrain=self.truth.terrain,
                             counted_until_s=until, origin=origin, start_epoch=start_epoch,
                             results=results)
