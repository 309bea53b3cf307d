"""One replay, start to finish: open, scan, run, summarise, write the outputs.

``replay(path, ...)`` is what ``gyrocopter replay``, the benchmark and the
tests run. It returns a ``ReplayResult`` (pulses, estimates, summary dict);
``write_outputs(result, out_dir)`` writes

* ``pulses.csv``: every detected pulse (docs/architecture.md pulse keys),
  its time as ``utc`` (ISO 8601) and ``time_s`` (s from the first sample);
* ``estimates.json``: final estimate per tag (ENU and geodetic), the
  localization time, the full estimate history and the replay summary
  (with ``results``: the tag records of mission.result.tag_result);
* ``map.png``: vehicle path, pulse positions, estimates with 95 %
  ellipses (and the true tracks when the recording has ground truth),
  latitude/longitude ticks and a scale bar;
* ``estimates.geojson``, ``estimates.kml`` and ``tags.csv`` (``export.py``).

Nothing existing is overwritten unless ``force``. With ``keep_partial=True``
(the CLI), a replay stopped before the end (Ctrl-C or an error while the
flowgraph runs) raises ``ReplayIncomplete`` holding the result of what was
processed (summary ``"complete": false``, ``"processed_s"``), which the CLI
writes like any other (docs/cli.md); otherwise the original exception
propagates.
"""
from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from ..core.files import atomic_write, refuse_overwrite
from ..core.jsonutil import to_jsonable
from ..mission.result import format_tag_table, tag_result, utc_of
from ..recordings.recording import open_recording
from ..recordings.telemetry_scan import scan_tlog

# the time base of every CSV (docs/replay.md "Time in the outputs"): UTC and
# seconds from the recording's first sample, both named
PULSE_COLUMNS = ("tag", "utc", "time_s", "freq_hz", "rssi_db", "snr_db", "noise_db", "width_s",
                 "pose_valid", "x", "y", "z", "yaw")
# decimals written per column: what the numbers resolve (0.1 Hz, 1 mdB, 1 us, 1 mm, 1e-5 rad)
PULSE_DECIMALS = {"time_s": 6, "freq_hz": 1, "rssi_db": 3, "snr_db": 3, "noise_db": 3,
                  "width_s": 6, "x": 3, "y": 3, "z": 3, "yaw": 5}
OUTPUT_FILES = {"pulses": "pulses.csv", "estimates": "estimates.json", "map": "map.png",
                "geojson": "estimates.geojson", "kml": "estimates.kml", "csv": "tags.csv"}
AREA_MARGIN_M = 500.0


class ReplayIncomplete(Exception):
    """The replay stopped early; ``result`` (a ReplayResult marked incomplete) holds
    what it processed and ``cause`` why it stopped (KeyboardInterrupt or an error)."""

    def __init__(self, result, cause):
        super().__init__(f"replay stopped at {result.summary['processed_s']:.1f} s: "
                         f"{type(cause).__name__}: {cause}")
        self.result = result
        self.cause = cause


@dataclass
class ReplayResult:
    recording: object
    scan: object
    pulses: list
    estimates: list              # every estimate published, in time order
    final: dict                  # tag -> last estimate (with error_m when there is truth)
    summary: dict
    truth: dict | None = None
    outputs: dict = field(default_factory=dict)


def _area_for(rec, scan):
    if rec.area is not None:
        return tuple(rec.area), "recording"
    if scan is not None and scan.n_poses:
        x, y = scan.poses["x"], scan.poses["y"]
        m = AREA_MARGIN_M
        return (float(x.min() - m), float(x.max() + m), float(y.min() - m),
                float(y.max() + m)), f"vehicle path + {m:g} m"
    return (-1000.0, 1000.0, -1000.0, 1000.0), "default +-1 km (no telemetry, no scenario)"


def _true_position(truth, tag, t):
    for tr in truth.get("tracks", []):
        if int(tr["tag"]) == tag and tr.get("time"):
            return (float(np.interp(t, tr["time"], tr["x"])), float(np.interp(t, tr["time"], tr["y"])))
    return None


def replay(path, tlog=None, pace=0.0, tags=None, particles=None, model="pseudo_bearing",
           seed=0, m=4, max_gap=2.5, sigma_db=None, area=None, zmq_endpoint=None,
           progress=None, no_telemetry=False, detector=None, exact_wait=True,
           mount_offset_deg=None, origin=None, keep_partial=False, target_system=None,
           target_component=None, record_dir=None, force=False, checkpoint_path=None,
           resume_from=None):
    """Replay a recording; see the module docstring. ``progress(t_s, duration_s)``.

    ``tags`` (Hz), ``mount_offset_deg`` and ``origin`` (lat, lon[, alt])
    override the recording's own values (recordings.recording.open_recording).
    ``keep_partial``: see the module docstring (ReplayIncomplete).
    ``record_dir``: write the pulses and estimates there as JSON lines while
    the replay runs (recordings.flight_record, the output folder's
    pulses.jsonl / estimates.jsonl / flight.json / flight.log, and each tag's
    first-detection clip in clips/ and clips.jsonl, as a flight's; ``force``
    overwrites them), so a replay killed midway keeps what it found.
    ``target_system``/``target_component``: the vehicle in the tlog
    (recordings.telemetry_scan.select_vehicle; None: the autopilot that sends
    the most position messages). ``checkpoint_path``, ``resume_from``: the
    tracker's checkpoint file and the checkpoint it starts from
    (``replay_survey``).
    """
    from .flowgraph import ReplayFlowgraph, localization_times

    t_begin = time.perf_counter()
    rec = open_recording(path, tlog=tlog, tag_freqs=tags or None,
                         mount_offset_deg=mount_offset_deg, origin=origin)
    if not rec.tag_freqs:
        raise ValueError(f"{rec.meta_path}: no tag frequencies in the metadata "
                         f"(gyrocopter:tag_freqs) or a scenario.yaml beside it; give --tags")
    scan = None
    issues = list(rec.issues)
    if rec.tlog_path and not no_telemetry:
        scan = scan_tlog(rec.tlog_path, rec.start_epoch, rec.origin, rec.duration_s,
                         target_system=target_system, target_component=target_component)
        issues += scan.issues
        if rec.origin is None and scan.origin is not None:
            rec.origin = scan.origin
    else:
        issues.append(f"{rec.directory}: no telemetry ("
                      f"{'--no-telemetry' if no_telemetry else 'no .tlog found'}): pulses only, "
                      f"without poses, so no tag can be located")
    area_val, area_from = (tuple(area), "--area") if area else _area_for(rec, scan)
    est = rec.estimator
    trk = {"model": model, "area": area_val, "seed": seed,
           "sigma_db": float(sigma_db if sigma_db is not None else est.get("sigma_db", 2.0)),
           "sigma_q": float(est.get("sigma_q", 2.0)),
           "localized_det": float(est.get("localized_det", 2e4)),
           # the recording's antenna (checked by open_recording), never silently the default
           "pattern": rec.antenna_pattern or "default"}
    if particles:
        trk["n_particles"] = int(particles)
    fg = ReplayFlowgraph(rec, scan, pace=pace, tracker=trk, m=m, max_gap=max_gap,
                         zmq_endpoint=zmq_endpoint, detector=detector, exact_wait=exact_wait,
                         checkpoint_path=checkpoint_path, resume_from=resume_from)
    record = None
    if record_dir is not None:         # after the flowgraph: a bad option leaves no file
        from ..recordings.flight_record import FlightRecord
        record = FlightRecord(record_dir, streams=("pulses", "estimates", "tag_states", "clips"),
                              force=force,
                              allow="--force", config={"replay": {
                                  "recording": rec.meta_path, "tlog": rec.tlog_path,
                                  "tracker": trk, "m": m, "max_gap": max_gap, "pace": pace,
                                  "detector": detector or {}, "no_telemetry": no_telemetry,
                                  "tags": rec.tag_freqs, "origin": rec.origin,
                                  "mount_offset_deg": rec.mount_offset_deg,
                                  "resume_from": resume_from}})
        fg.attach_record(record)
    cb = None if progress is None else (lambda t: progress(t, rec.duration_s))
    setup_s = time.perf_counter() - t_begin     # checks, tlog scan, flowgraph build
    t_run = time.perf_counter()
    stopped = None
    try:
        wall = fg.run(cb)
    except (KeyboardInterrupt, Exception) as exc:   # keep what was processed
        if not keep_partial:
            if record is not None:
                record.close(complete=False)
            raise
        stopped = exc
        if not isinstance(exc, KeyboardInterrupt):  # run() stops the graph on Ctrl-C itself
            fg.tb.stop()
            fg.tb.wait()
        wall = time.perf_counter() - t_run
    if record is not None:
        if stopped is not None:       # cut short: the clips the channel has so far
            fg.record.flush_clips()
        record.close(complete=stopped is None)

    pulses = fg.pulse_list()
    estimates = fg.estimate_list()
    final = {int(e["tag"]): dict(e) for e in fg.final_estimates()}
    t_loc = localization_times(estimates)
    truth = None
    if rec.truth_path:
        from ..recordings.truth import load_truth
        truth = load_truth(rec.truth_path)
        for tag, e in final.items():
            p = _true_position(truth, tag, e["time"])
            if p is not None:
                e["true_x"], e["true_y"] = p
                e["error_m"] = math.hypot(e["x"] - p[0], e["y"] - p[1])

    # bad IQ input the detector found (NaN, all-zero, clipping, wrong format/rate)
    issues += [f"{rec.data_path}: {d}" for d in fg.detector.defects()]
    n_tags = len(rec.tag_freqs)
    valid = np.array([bool(p["pose_valid"]) for p in pulses], dtype=bool)
    if pulses and scan is not None and (~valid).any():
        t_bad = np.array([p["time"] for p in pulses])[~valid]
        outside = ~scan.covered(t_bad, (detector or {}).get("max_pose_gap", 0.5))
        after = np.array([p["time"] for p in pulses])[~valid] > (scan.last if scan.n_poses
                                                                  else -math.inf)
        issues.append(f"{int((~valid).sum())} of {len(pulses)} pulses have no pose "
                      f"({int(outside.sum())} outside the telemetry's coverage"
                      + (f", {int(after.sum())} after the telemetry ends; kept without a pose"
                         if after.any() else "") + ")")
    per_tag, results = [], []
    # the table shows every ellipse grown to the flight's last data (core.confidence)
    shown_time = max([p["time"] for p in pulses] + [e["time"] for e in final.values()],
                     default=None)
    for k in range(n_tags):
        mine = [p for p in pulses if p["tag"] == k]
        e = final.get(k)
        results.append(tag_result(
            k, name=rec.tag_names[k] if rec.tag_names and k < len(rec.tag_names) else None,
            freq_hz=rec.tag_freqs[k], estimate=e, origin=rec.origin, start_epoch=rec.start_epoch,
            last_pulse=max(mine, key=lambda p: p["time"]) if mine else None,
            pulses_used=sum(1 for p in mine if p["pose_valid"] and e is not None
                            and p["time"] <= e["time"] + 1e-9),
            localized_time_s=t_loc.get(k) if truth is not None else None,
            true_xy=(e["true_x"], e["true_y"]) if e is not None and "true_x" in e else None,
            shown_time_s=shown_time))
        row = {"tag": k, "name": rec.tag_names[k] if rec.tag_names and k < len(rec.tag_names)
               else f"tag{k}", "freq_hz": rec.tag_freqs[k], "pulses": len(mine),
               "pulses_with_pose": sum(1 for p in mine if p["pose_valid"]),
               "mean_snr_db": float(np.mean([p["snr_db"] for p in mine])) if mine else None,
               "estimate": None, "localized": False, "time_localized_s": t_loc.get(k),
               "error_m": None}
        if e is not None:
            row["estimate"] = {key: (list(map(float, e[key])) if key == "cov" else e[key])
                               for key in ("time", "x", "y", "cov", "det_cov", "localized",
                                           "n_eff", "n_updates")}
            row["localized"] = bool(e["localized"])
            row["error_m"] = e.get("error_m")
        per_tag.append(row)
    duration = rec.duration_s
    summary = {
        "recording": rec.meta_path, "tlog": scan.path if scan else None,
        "duration_s": duration, "samples": rec.n_samples, "samp_rate": rec.samp_rate,
        "wall_s": wall, "replay_realtime_factor": duration / wall if wall > 0 else None,
        "setup_s": setup_s,
        "pace": pace, "pulses": len(pulses), "pulses_with_pose": int(valid.sum()),
        "pulses_without_pose": int((~valid).sum()),
        "pulses_after_telemetry": (sum(1 for p in pulses if p["time"] > scan.last)
                                   if scan is not None and scan.n_poses else 0),
        "estimates": len(estimates),
        "windows": fg.differencer.n_windows, "tags_localized": sum(r["localized"] for r in per_tag),
        "n_tags": n_tags, "telemetry": scan.summary() if scan else None,
        "telemetry_waits_s": fg.clock.wait_wall_s, "telemetry_stalls": fg.clock.n_stalls,
        "threshold_db": fg.detector.threshold_db(),
        "detector_defects": dict(fg.detector.defect_counts()), "area": list(area_val), "area_from": area_from,
        **fold_summary(fg.detector, detector),
        "tracker": {**{k: (list(v) if isinstance(v, tuple) else v) for k, v in trk.items()},
                    "max_late_s": fg.tracker_config.max_late_s},
        "origin": list(rec.origin) if rec.origin else None, "start_epoch": rec.start_epoch,
        "start_utc": utc_of(0.0, rec.start_epoch),
        "per_tag": per_tag, "results": results, "issues": issues,
        "complete": stopped is None,
        "processed_s": duration if stopped is None else min(float(fg.clock.stream_time), duration),
    }
    result = ReplayResult(rec, scan, pulses, estimates, final, summary, truth)
    if stopped is not None:
        why = f"interrupted ({str(stopped) or 'Ctrl-C'})" if isinstance(stopped, KeyboardInterrupt) else \
            f"stopped by an error ({type(stopped).__name__}: {stopped})"
        issues.append(f"incomplete: {why} after {summary['processed_s']:.1f} of "
                      f"{duration:.1f} s; the results cover only that part")
        raise ReplayIncomplete(result, stopped) from stopped
    return result


SURVEY_REPLAY_FILE = "survey_replay.json"


def survey_records(paths):
    """The flight records a replay of a survey takes, in flight order: one survey
    folder (its ``flight-1``, ``flight-2``, ... from `gyrocopter survey --fidelity
    iq`) or several record folders as given; [] when ``paths`` is one recording."""
    from ..recordings.flight_record import sortie_folders
    paths = [str(p) for p in paths]
    if len(paths) > 1:
        for p in paths:
            if not os.path.isdir(p):
                raise FileNotFoundError(2, "a survey's flight record must be a folder", p)
        return paths
    return sortie_folders(paths[0]) if os.path.isdir(paths[0]) else []


def replay_survey(records, out_dir, seed=0, force=False, map_png=True, allow="force=True",
                  progress=None, **replay_kwargs):
    """Replay a survey's flight records in order, each into ``out_dir/flight-N/``
    (``write_outputs``' files and the flight record's JSON lines), the tracker of
    each starting from the previous replay's last checkpoint (its beliefs moved
    across the swap by the clocks' UTC, as the live survey's; tracker seed
    ``seed + N - 1``, a fresh stream per flight as the survey's); writes
    ``out_dir/survey_replay.json`` (each tag's final estimate, the flight whose
    replay localized it first, the flights' summaries) and returns
    (list of ReplayResults, that dict)."""
    from ..recordings.flight_record import SORTIE_FOLDER
    from ..recordings.checkpoint import TRACKER_FILE

    if not records:
        raise ValueError("no flight records to replay")
    summary_path = os.path.join(out_dir, SURVEY_REPLAY_FILE)
    refuse_overwrite(summary_path, force, allow, what="a survey's replay")
    folders = [os.path.join(out_dir, SORTIE_FOLDER.format(k)) for k in range(1, len(records) + 1)]
    for folder in folders:       # before the long part
        check_outputs(folder, force, allow)
        refuse_overwrite(os.path.join(folder, TRACKER_FILE), force, allow,
                         what="a checkpoint")
    results, flights, first_localized = [], [], {}
    previous = None
    for k, (record, folder) in enumerate(zip(records, folders), start=1):
        checkpoint = os.path.join(folder, TRACKER_FILE)
        if force and os.path.exists(checkpoint):
            os.remove(checkpoint)
        r = replay(record, seed=int(seed) + k - 1, record_dir=folder, force=force,
                   checkpoint_path=checkpoint, resume_from=previous,
                   progress=None if progress is None else
                   (lambda t, d, k=k: progress(k, t, d)), **replay_kwargs)
        write_outputs(r, folder, force=force, map_png=map_png, allow=allow)
        results.append(r)
        for row in r.summary["per_tag"]:
            if row["localized"]:
                first_localized.setdefault(row["tag"], k)
        s = r.summary
        flights.append({"flight": k, "record": os.path.abspath(record), "replay": folder,
                        "duration_s": s["duration_s"], "pulses": s["pulses"],
                        "estimates": s["estimates"], "tags_localized": s["tags_localized"],
                        "start_utc": s["start_utc"], "issues": s["issues"]})
        previous = checkpoint
    last = results[-1]
    tags = []
    for rec_row, row in zip(last.summary["results"], last.summary["per_tag"]):
        tags.append(dict(rec_row, flight=first_localized.get(row["tag"]),
                         estimate=row["estimate"], localized=row["localized"]))
    doc = {"survey_replay": {"n_flights": len(records), "flights": flights,
                             "tag_flight": [first_localized.get(i)
                                            for i in range(last.summary["n_tags"])],
                             "tags_localized": sum(t["localized"] for t in tags),
                             "n_tags": last.summary["n_tags"]},
           "results": tags}
    with atomic_write(summary_path, "w") as f:
        json.dump(to_jsonable(doc), f, indent=1)
    return results, doc


def fold_summary(det, detector_kwargs=None):
    """The detector's K-pulse mode (docs/detector.md) in a JSON summary:
    ``fold_pulses`` as the block has it and, when it folds, the fold settings
    given (``fold_period_s``, ...), its threshold ``fold_threshold_db`` (dB
    over one term's noise mean) and its counters ``fold_counts``."""
    out = {"fold_pulses": int(det.fold_pulses())}
    if out["fold_pulses"] > 1:
        out.update({k: v for k, v in (detector_kwargs or {}).items()
                    if k.startswith("fold_") and k != "fold_pulses"})
        out["fold_threshold_db"] = float(det.fold_threshold_db())
        out["fold_counts"] = {k: int(v) for k, v in dict(det.fold_counts()).items()}
    return out


# -- outputs -----------------------------------------------------------------
def output_paths(out_dir):
    return {k: os.path.join(out_dir, v) for k, v in OUTPUT_FILES.items()}


def check_outputs(out_dir, force=False, allow="force=True"):
    """Raise FileExistsError if any output already exists (before a long run);
    the error names the file and ``allow``, the caller's way to permit it."""
    for p in output_paths(out_dir).values():
        refuse_overwrite(p, force, allow, what="replay outputs")


def write_pulses_csv(path, pulses, start_epoch=None, first_sample_time_s=0.0):
    """Every pulse as a CSV row (PULSE_COLUMNS) on the one time base of the
    project's CSVs: ``time_s`` seconds from the recording's first sample and
    ``utc`` (ISO 8601, when ``start_epoch``, the UNIX time of that sample, is
    known). ``first_sample_time_s``: the pulses' receiver time of the first
    sample (the pulse_detector's start_time: 0 in the replay; the recording's
    UNIX start when `gyrocopter detect` gives the detector that)."""
    t0 = float(first_sample_time_s)
    with atomic_write(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=PULSE_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for p in pulses:
            row = {k: (round(p[k], PULSE_DECIMALS[k])
                       if k in PULSE_DECIMALS and isinstance(p.get(k), float) else p.get(k, ""))
                   for k in PULSE_COLUMNS}
            t = float(p["time"]) - t0
            row["time_s"] = round(t, PULSE_DECIMALS["time_s"])
            row["utc"] = utc_of(t, start_epoch) or ""
            w.writerow(row)


def write_outputs(result, out_dir, force=False, map_png=True, allow="force=True"):
    """Write pulses CSV, estimates JSON, map PNG, GeoJSON, KML and the tag
    table CSV; returns {kind: path}. Each file is written all or nothing
    (``core.files.atomic_write``) and estimates.json last: a folder whose
    estimates.json is missing is incomplete (a write error stopped it)."""
    from ..export import write_exports

    os.makedirs(out_dir, exist_ok=True)
    check_outputs(out_dir, force, allow)
    paths = output_paths(out_dir)
    rec, scan = result.recording, result.scan
    write_pulses_csv(paths["pulses"], result.pulses, start_epoch=rec.start_epoch)
    finals = [result.final[k] for k in sorted(result.final)]
    records = {r["tag"]: r for r in result.summary["results"]}
    geo = {}
    for k, r in records.items():
        if r["lat_deg"] is not None:
            geo[k] = {"lat_deg": r["lat_deg"], "lon_deg": r["lon_deg"],
                      "semi_major_m": r["semi_major_m"], "semi_minor_m": r["semi_minor_m"],
                      "orientation_deg": r["orientation_deg"], "confidence": r["confidence"]}
    doc = {"summary": result.summary,
           "final": [dict(e, **({"geodetic": geo[int(e["tag"])]} if int(e["tag"]) in geo else {}))
                     for e in finals],
           "history": result.estimates}
    out = {"pulses": paths["pulses"]}
    has_poses = scan is not None and scan.n_poses
    out.update(write_exports(
        out_dir, result.summary["results"], rec.origin,
        vehicle_path=(scan.poses["x"][::10], scan.poses["y"][::10]) if has_poses else None,
        vehicle_times=scan.poses["time"][::10] if has_poses else None,
        start_epoch=rec.start_epoch, force=True,
        name=f"gr-gyrocopter replay of {os.path.basename(rec.meta_path)}"))
    if rec.origin is None:
        result.summary["issues"].append("no ENU origin (no scenario, no GPS fix in the telemetry): "
                                        "GeoJSON and KML not written")
    if map_png:
        plot_replay(result, paths["map"])
        out["map"] = paths["map"]
    with atomic_write(paths["estimates"], "w") as f:
        json.dump(to_jsonable(doc), f, indent=1)
    out["estimates"] = paths["estimates"]
    result.outputs = out
    return out


def plot_replay(result, path):
    """PNG map: vehicle path, pulses at the vehicle position, estimates and ellipses
    (``analysis.maps``), and the true tracks when the recording has ground truth."""
    from ..analysis import maps

    plt = maps.agg_pyplot()
    fig = replay_figure(result)
    with atomic_write(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110, bbox_inches="tight")   # the legend below the map
    plt.close(fig)


def replay_figure(result):
    """The replay map as a matplotlib Figure (Agg); ``plot_replay`` saves it."""
    from ..analysis import maps

    rec, scan = result.recording, result.scan
    plt = maps.agg_pyplot()
    fig, ax = plt.subplots(figsize=(8, 8.6))
    maps.draw_search_area(ax, result.summary["area"])
    if scan is not None and scan.n_poses:
        maps.draw_vehicle_path(ax, scan.poses["x"], scan.poses["y"])
    with_pose = [p for p in result.pulses if p["pose_valid"]]
    maps.draw_pulses(ax, [p["tag"] for p in with_pose], [p["x"] for p in with_pose],
                     [p["y"] for p in with_pose])
    for tr in (result.truth or {}).get("tracks", []):
        if int(tr["tag"]) < len(rec.tag_freqs):
            maps.draw_true_track(ax, int(tr["tag"]), tr["x"], tr["y"], mark="end")
    for k in range(len(rec.tag_freqs)):
        name = rec.tag_names[k] if rec.tag_names and k < len(rec.tag_names) else f"tag{k}"
        e = result.final.get(k)
        if e is not None:
            maps.draw_estimate(ax, k, e,
                               label=f"{name} {'localized' if e['localized'] else 'tracking'}")
    maps.legend_entries(ax, "truth: track, x at the end" if result.truth else None)
    maps.finish_map(ax, f"replay of {os.path.basename(rec.meta_path)}: "
                        f"{result.summary['tags_localized']}/{len(rec.tag_freqs)} localized "
                        f"({result.summary['duration_s']:.0f} s)", legend_loc="below",
                    origin=rec.origin)
    fig.tight_layout()
    return fig


def format_table(summary):
    """The tag table (mission.result.format_tag_table) at the end of the replay."""
    return format_tag_table(summary["results"])
