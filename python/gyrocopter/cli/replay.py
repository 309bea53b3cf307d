"""Replay a recording (SigMF IQ + MAVLink tlog) headless: pulses, estimates, maps.

Runs the replay flowgraph (file source -> pulse_detector -> rssi_differencer
-> tracker, telemetry from the .tlog via mavlink_telemetry, paced by the
samples) over a recording as `gyrocopter simulate` writes it or a real
flight gives it, and writes to OUT (default DIR/replay):

  pulses.csv, estimates.json, map.png, estimates.geojson, estimates.kml,
  and while it runs pulses.jsonl, estimates.jsonl, flight.json, flight.log
  (the flight record's writer, docs/field.md: a replay killed midway keeps
  every pulse and estimate it published)

Defects (truncated data, metadata/data length mismatch, telemetry that
starts late, has gaps or is missing) are reported, not fatal. A replay
stopped early (Ctrl-C or an error) still writes what it processed, marked
"complete": false in estimates.json. See docs/replay.md and docs/cli.md.

  gyrocopter replay rec/ [--tlog flight.tlog] [-o out/] [--pace 1] [--json]
                  [--mount-offset DEG] [--origin LAT,LON[,ALT]] [--tags F1,F2,...]
                  [--fold-pulses K [--fold-period S] ...]

--fold-pulses K > 1 turns on the detector's K-pulse mode for weak tags
(docs/detector.md); the tracker then admits pulses up to
max_late_for_fold_s late (docs/replay.md "Folding in a replay").

A survey's flight records (`gyrocopter survey --fidelity iq`: the survey
folder, or its flight-N folders given in flight order) replay as the survey
flew them: each into OUT/flight-N/ (OUT default SURVEY/replay/), the tracker
of each starting from the previous one's last checkpoint, and one tag table
for the survey in OUT/survey_replay.json with the flight whose replay
localized each tag (replay.session.replay_survey, docs/replay.md).

  gyrocopter replay out/survey-X/            # or: gyrocopter replay F1/ F2/ ...

Mounting offset, origin and tags come from the recording itself (the
gyrocopter SigMF extension, docs/sigmf.md); the options override them.
"""
from __future__ import annotations

import json
import os
import socket
import sys

from . import options
from .signals import interrupted_by, interrupted_status


def check_zmq_bind(endpoint, option="--zmq"):
    """Fail before the replay if a tcp:// endpoint cannot be bound (port in use,
    address not on this computer), naming the option and the endpoint."""
    if not endpoint.startswith("tcp://"):
        return
    host, _, port = endpoint[len("tcp://"):].rpartition(":")
    host = "" if host == "*" else host.strip("[]")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # as ZMQ's listener
            s.bind((host, int(port)))
    except OSError as exc:
        raise ValueError(f"{option} {endpoint}: cannot bind: {exc.strerror or exc}") from None


def add_arguments(p):
    p.add_argument("recording", metavar="RECORDING", nargs="+",
                   help="recording directory, SigMF base path, .sigmf-meta or .sigmf-data; "
                        "or a survey's folder, or its flight records in flight order")
    p.add_argument("--tlog", metavar="FILE", type=options.existing_file,
                   help="MAVLink telemetry log (default: the .tlog beside the recording)")
    p.add_argument("--no-telemetry", action="store_true",
                   help="ignore any telemetry: pulses only (no poses, no estimates)")
    options.add_output(p, "<recording folder>/replay/")
    p.add_argument("--target-system", type=options.integer(1, 255), default=None, metavar="ID",
                   help="MAVLink system id of the vehicle in the tlog (default: the autopilot "
                        "that sends the most position messages, announced)")
    p.add_argument("--target-component", type=options.integer(1, 255), default=None, metavar="ID",
                   help="its component id (default 1 with --target-system, the autopilot's)")
    p.add_argument("--pace", nargs="?", type=options.non_negative, const=1.0, default=0.0, metavar="X",
                   help="replay at X times real time (--pace alone: 1 = as recorded); "
                        "default: as fast as possible")
    p.add_argument("--tags", type=options.numbers(lo=0.0, lo_open=True), metavar="F1,F2,...",
                   help="comma-separated tag carriers in Hz (default: from the metadata "
                                  "or scenario.yaml)")
    p.add_argument("--mount-offset", type=options.number(-360.0, 360.0), default=None, metavar="DEG",
                   help="antenna boresight minus vehicle nose, degrees clockwise (default: the "
                        "recording's gyrocopter:mount_offset_deg, else the scenario's, else 0)")
    p.add_argument("--origin", metavar="LAT,LON[,ALT]", type=options.geodetic,
                   help="geodetic origin of the ENU frame (default: the recording's "
                        "gyrocopter:origin, else the scenario's, else the tlog's first fix)")
    p.add_argument("--particles", type=options.particles, default=None,
                   help="particles per tag, 2 to 10^7 (default: the tracker's, 10000)")
    p.add_argument("--model", default="pseudo_bearing",
                   help="tracker measurement model (docs/tracker.md; default pseudo_bearing)")
    p.add_argument("--sigma-db", type=options.positive, default=None,
                   help="RSSI noise per pulse, dB (default: the scenario's, else 2)")
    p.add_argument("--area", type=options.area, metavar="XMIN,XMAX,YMIN,YMAX",
                   help="search area xmin,xmax,ymin,ymax in ENU m (default: the "
                                  "scenario's, else the vehicle path + 500 m)")
    p.add_argument("--seed", type=options.seed, default=0, help="tracker seed (default 0: reproducible)")
    options.add_fold(p)
    p.add_argument("--zmq", metavar="ENDPOINT", type=options.zmq_endpoint,
                   help="also publish pulses, estimates and poses on this ZMQ PUB endpoint "
                        "(e.g. tcp://127.0.0.1:5555; watch with `gyrocopter monitor`)")
    p.add_argument("--no-map", action="store_true", help="skip map.png")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs in DIR")
    options.add_quiet_json(p)


def run(args) -> int:
    from ..core.jsonutil import to_jsonable
    from ..recordings.recording import open_recording
    from ..replay.session import ReplayIncomplete, check_outputs, format_table, replay, write_outputs

    from ..replay.session import survey_records
    records = survey_records(args.recording)
    if records:
        return _run_survey(args, records)
    args.recording = args.recording[0]
    # check the options, the recording and the output directory before the long part
    tags = args.tags or None
    origin = args.origin
    rec = open_recording(args.recording, tlog=args.tlog, tag_freqs=tags,
                         mount_offset_deg=args.mount_offset, origin=origin)
    out_dir = args.output or options.beside_recording(rec.directory, "replay")
    check_outputs(out_dir, args.force, allow="--force")
    if args.zmq:
        check_zmq_bind(args.zmq)
    options.warn_unused_fold_options(args, "gyrocopter replay")
    if args.target_component is not None and args.target_system is None:
        raise ValueError("--target-component needs --target-system")

    bar = None

    def progress(t, duration):
        nonlocal bar
        if bar is None:                 # made once it runs: set-up errors stay one line
            from tqdm import tqdm
            bar = tqdm(total=round(duration, 1), unit="s", desc="replay", file=sys.stderr,
                       dynamic_ncols=True, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s "
                                                      "[{elapsed}<{remaining}, {rate_fmt}]")
        bar.n = round(min(max(t, 0.0), duration), 1)
        bar.refresh()

    stopped = None
    try:
        with options.naming_detector_options(args):
            result = replay(args.recording, tlog=args.tlog, pace=args.pace, tags=tags,
                            particles=args.particles, model=args.model, seed=args.seed,
                            sigma_db=args.sigma_db, area=args.area, zmq_endpoint=args.zmq,
                            progress=None if args.quiet else progress,
                            no_telemetry=args.no_telemetry, mount_offset_deg=args.mount_offset,
                            origin=origin, keep_partial=True, record_dir=out_dir,
                            force=args.force,
                            target_system=args.target_system,
                            target_component=args.target_component,
                            detector=options.fold_detector_kwargs(args))
    except ReplayIncomplete as incomplete:     # Ctrl-C or an error: keep what was processed
        result, stopped = incomplete.result, incomplete.cause
    finally:
        if bar is not None:
            bar.close()
    outputs = write_outputs(result, out_dir, force=args.force, map_png=not args.no_map,
                            allow="--force")
    if stopped is not None:
        s = result.summary
        why = ("interrupted: " + interrupted_by(stopped)
               if isinstance(stopped, KeyboardInterrupt) else "error")
        print(f"gyrocopter replay: stopped at {s['processed_s']:.1f} of {s['duration_s']:.1f} s "
              f"({why}); "
              f"wrote what it had, marked incomplete, to {out_dir}", file=sys.stderr)
        if isinstance(stopped, KeyboardInterrupt):
            return interrupted_status(stopped)
        raise stopped                   # main: one line and exit 2, or a bug's traceback
    s = result.summary
    s["outputs"] = outputs
    print(f"replayed {s['duration_s']:.1f} s of IQ ({s['samples']} samples at "
          f"{s['samp_rate'] / 1e6:g} MS/s) in {s['wall_s']:.1f} s "
          f"({s['replay_realtime_factor']:.1f}x real time)")
    tel = s["telemetry"]
    if tel is None:
        print("telemetry: NONE - pulses only; without poses no tag can be located")
    else:
        print(f"telemetry: {tel['poses']} poses from {tel['path']} "
              f"({tel['first_pose_s']:.1f} .. {tel['last_pose_s']:.1f} s)"
              if tel["poses"] else f"telemetry: {tel['path']} has no poses")
    print(f"pulses: {s['pulses']} ({s['pulses_with_pose']} with a pose), windows: {s['windows']}, "
          f"estimates: {s['estimates']}, localized: {s['tags_localized']}/{s['n_tags']}")
    if s["fold_pulses"] > 1:
        print(f"K-pulse mode: K = {s['fold_pulses']}, period {s['fold_period_s']:g} s, fold "
              f"threshold {s['fold_threshold_db']:.2f} dB, {s['fold_counts']['fold_pulses']} "
              f"pulses from {s['fold_counts']['folds']} folds; tracker admits pulses "
              f"{s['tracker']['max_late_s']:g} s late")
    for issue in s["issues"]:
        print(f"warning: {issue}")
    print(format_table(s))
    for kind, path in outputs.items():
        print(f"  {kind:9s} {path}")
    if args.json:
        print(json.dumps(to_jsonable(s)))
    return 0


def _run_survey(args, records):
    """A survey's flight records, replayed in a chain (replay.session.replay_survey)."""
    from ..core.jsonutil import to_jsonable
    from ..mission.result import format_tag_flights, format_tag_table
    from ..recordings.recording import open_recording
    from ..replay.session import SURVEY_REPLAY_FILE, replay_survey

    for name in ("tlog", "zmq"):
        if getattr(args, name):
            raise ValueError(f"--{name}: not with a survey's flight records (each has its own)")
    for record in records:            # each opens before the long part (one line naming it)
        open_recording(record, tag_freqs=args.tags or None, mount_offset_deg=args.mount_offset,
                       origin=args.origin)
    options.warn_unused_fold_options(args, "gyrocopter replay")
    if len(args.recording) == 1:
        base = os.path.abspath(args.recording[0])
    else:
        base = os.path.dirname(os.path.abspath(records[0]))
    out_dir = args.output or os.path.join(base, "replay")

    def progress(k, t, duration):
        if not args.quiet:
            print(f"\rflight {k}/{len(records)}: {t:.0f}/{duration:.0f} s", end="",
                  file=sys.stderr, flush=True)

    with options.naming_detector_options(args):
        results, doc = replay_survey(
            records, out_dir, seed=args.seed, force=args.force, map_png=not args.no_map,
            allow="--force", progress=progress, tags=args.tags or None,
            particles=args.particles, model=args.model, sigma_db=args.sigma_db,
            area=args.area, pace=args.pace, no_telemetry=args.no_telemetry,
            mount_offset_deg=args.mount_offset, origin=args.origin,
            target_system=args.target_system, target_component=args.target_component,
            detector=options.fold_detector_kwargs(args))
    if not args.quiet:
        print(file=sys.stderr)
    survey = doc["survey_replay"]
    if not args.quiet:
        print(format_tag_table(doc["results"], title=f"replay of a survey: "
                               f"{survey['n_flights']} flights"))
        print(format_tag_flights(doc["results"]))
        for fl in survey["flights"]:
            print(f"flight {fl['flight']}: {fl['duration_s']:.0f} s, {fl['pulses']} pulses, "
                  f"{fl['tags_localized']} localized by its end ({fl['replay']})")
            for issue in fl["issues"]:
                print(f"  warning: {issue}")
        print(f"wrote {os.path.join(out_dir, SURVEY_REPLAY_FILE)}")
    if args.json:
        print(json.dumps(to_jsonable({"tag_flight": survey["tag_flight"],
                                      "tags_localized": survey["tags_localized"],
                                      "n_flights": survey["n_flights"],
                                      "file": os.path.join(out_dir, SURVEY_REPLAY_FILE)})))
    return 0
