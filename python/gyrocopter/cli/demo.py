"""The README's main job: simulate, detect and fly the bundled default scenario.

    gyrocopter demo [SCENARIO] [-o DIR] [--duration 30] [--fidelity pulse|iq] [--verbose]

1. `gyrocopter simulate`: a short IQ recording (SigMF + tlog + truth) of the
   paper's scenario (5 tags, 1 km x 1 km, hilly terrain);
2. `gyrocopter detect`: the C++ pulse_detector over it, checked against the
   simulator's ground truth (detection rate, RSSI and time errors);
3. `gyrocopter mission`: the closed-loop mission until every tag is
   localized, through the whole GNU Radio chain (RF simulator -> pulse_detector
   -> rssi_differencer -> tracker -> planner -> simulated vehicle, on sample
   time); results JSON, a map PNG and the exports (GeoJSON, KML, CSV).

The last screen is the tag table: latitude/longitude, 95 % ellipse, status,
UTC of the estimate and of the last pulse heard, pulses used, and (this
being a simulation) the error against the truth. --verbose also shows each
step's own output (the detector's pulse rows). Everything goes to a new
folder (-o, default out/demo-<UTC time>/; docs/cli.md), so nothing is ever
overwritten.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import sys

import numpy as np

from . import options
from .mission import mean_errors_text


def add_arguments(p):
    p.add_argument("scenario", nargs="?", default="paper_sim", metavar="SCENARIO",
                   help="scenario YAML file or bundled name (default paper_sim)")
    options.add_output(p, "out/demo-<UTC time>/")
    p.add_argument("--duration", type=options.positive, default=30.0, metavar="S",
                   help="length of the IQ recording (s, default 30)")
    p.add_argument("--fidelity", choices=("pulse", "iq"), default="iq",
                   help="mission fidelity (default iq: the whole GNU Radio chain; pulse: faster)")
    p.add_argument("--seed", type=options.seed, default=0, help="mission seed")
    p.add_argument("--verbose", action="store_true",
                   help="also show each step's own output (the detector's pulse rows, tables)")
    options.add_quiet_json(p)


def compare_with_truth(pulses, truth_path, tolerance_s=0.01):
    """Detection rate of detectable pulses, RSSI and time error against truth.json."""
    with open(truth_path) as f:
        truth = json.load(f)
    true_pulses = [p for p in truth["pulses"] if p.get("emitted", True) and p.get("detected", True)]
    by_tag = {}
    for p in pulses:
        by_tag.setdefault(p["tag"], []).append(p)
    dt, drssi, found = [], [], 0
    for t in true_pulses:
        cands = by_tag.get(t["tag"], [])
        if not cands:
            continue
        best = min(cands, key=lambda p: abs(p["time"] - t["time"]))
        if abs(best["time"] - t["time"]) <= tolerance_s:
            found += 1
            dt.append(best["time"] - t["time"])
            drssi.append(best["rssi_db"] - t["rssi_db"])
    n = len(true_pulses)
    return {"true_detectable": n, "matched": found,
            "detection_rate": found / n if n else None,
            "time_rms_ms": float(np.sqrt(np.mean(np.square(dt)))) * 1e3 if dt else None,
            "rssi_bias_db": float(np.mean(drssi)) if drssi else None,
            "rssi_std_db": float(np.std(drssi)) if drssi else None}


def _quietly(verbose, fn, *a):
    """Run ``fn(*a)``; unless ``verbose`` its stdout (tables, pulse rows, JSON) is
    kept back and shown only if it fails. Returns (exit status, captured text)."""
    if verbose:
        return fn(*a), ""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = fn(*a)
    if rc:
        sys.stdout.write(buf.getvalue())
    return rc, buf.getvalue()


def run(args):
    from ..core.scenario import load_scenario
    from ..mission.result import format_tag_table
    from .main import main as gyro
    from .simulate import check_duration

    check_duration(args.duration, load_scenario(args.scenario))   # before any folder is made
    out = args.output or options.default_output_dir("demo")
    if os.path.exists(out) and os.listdir(out):
        raise FileExistsError(f"{out} is not empty; choose another -o/--output")
    os.makedirs(out, exist_ok=True)
    quiet = ["--quiet"] if args.quiet else []
    rec = os.path.join(out, "recording")
    print(f"== 1/3 simulate {args.duration:.0f} s of IQ ({args.scenario}) -> {rec}", flush=True)
    rc, _ = _quietly(args.verbose, gyro, ["simulate", args.scenario, "-o", rec, "--duration",
                                          repr(args.duration), *quiet])
    if rc:
        return rc

    print("== 2/3 detect pulses with pulse_detector", flush=True)
    pulses_csv = os.path.join(out, "pulses.csv")      # detect -o OUT writes OUT/pulses.csv
    from ..sim.recording import recording_paths
    paths = recording_paths(rec)
    rc, _ = _quietly(args.verbose, gyro, ["detect", paths["meta"], "-o", out, *quiet])
    if rc:
        return rc
    import csv
    # the CSV's time base (docs/replay.md): time_s from the first sample, as truth.json
    with open(pulses_csv) as f:
        pulses = [{"tag": int(r["tag"]), "time": float(r["time_s"]), "rssi_db": float(r["rssi_db"])}
                  for r in csv.DictReader(f)]
    check = compare_with_truth(pulses, paths["truth"])
    print(f"detector vs truth: {check['matched']}/{check['true_detectable']} detectable pulses found "
          f"({100 * (check['detection_rate'] or 0):.1f} %), time rms {check['time_rms_ms'] or float('nan'):.2f} ms, "
          f"RSSI error {check['rssi_bias_db'] or float('nan'):+.2f} +- {check['rssi_std_db'] or float('nan'):.2f} dB",
          flush=True)

    print(f"== 3/3 closed-loop mission ({args.fidelity} level)", flush=True)
    mission_dir = os.path.join(out, "mission")
    argv = ["mission", args.scenario, "-o", mission_dir, "--fidelity", args.fidelity,
            "--seed", str(args.seed), *quiet]
    rc, _ = _quietly(args.verbose, gyro, argv)
    summary = {"output": out, "detector": check, "mission_exit": rc}
    mj = os.path.join(mission_dir, "mission.json")
    if not os.path.isfile(mj):
        return rc or 1
    summary["mission_json"] = mj
    with open(mj) as f:
        mission = json.load(f)
    files = [os.path.join(mission_dir, n) for n in ("mission_map.png", "estimates.geojson",
                                                    "estimates.kml", "tags.csv")]
    summary["files"] = [p for p in files if os.path.isfile(p)]
    print(f"demo outputs in {out}/: recording/, pulses.csv, mission/ (mission.json, "
          + ", ".join(os.path.basename(p) for p in summary["files"]) + ")")
    t_all = mission["time_all_localized_s"]
    print(f"\n{mission['tags_localized']}/{len(mission['tags'])} tags localized"
          + (f" in {t_all:.0f} s" if t_all is not None else f" in {mission['mission_time_s']:.0f} s")
          + f"; {mean_errors_text(mission)}"
          + " (simulation: errors against the simulated truth)")
    print(format_tag_table(mission["results"]))
    if args.json:
        print(json.dumps(summary))
    return rc
