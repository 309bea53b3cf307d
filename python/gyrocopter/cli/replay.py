"""Replay a recording (SigMF IQ + MAVLink tlog) headless: pulses, estimates, maps.

Runs the replay flowgraph (file source -> pulse_detector -> rssi_differencer
-> tracker, telemetry from the .tlog via mavlink_telemetry, paced by the
samples) over a recording as `gyrocopter simulate` writes it or a real
flight gives it, and writes to OUT (default DIR/replay):

  pulses.csv, estimates.json, map.png, estimates.geojson, estimates.kml

Defects (truncated data, metadata/data length mismatch, telemetry that
starts late, has gaps or is missing) are reported, not fatal. See
docs/replay.md.

  gyrocopter replay rec/ [--tlog flight.tlog] [-o out/] [--pace 1] [--json]
                  [--mount-offset DEG] [--origin LAT,LON[,ALT]] [--tags F1,F2,...]

Mounting offset, origin and tags come from the recording itself (the
gyrocopter SigMF extension, docs/sigmf.md); the options override them.
"""
from __future__ import annotations

import json
import os
import sys


def _floats(text, what, n=None):
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{what}: expected comma-separated numbers, got {text!r}") from None
    if n is not None and len(vals) != n:
        raise ValueError(f"{what}: expected {n} numbers, got {len(vals)}")
    return vals


def add_arguments(p):
    p.add_argument("recording", metavar="DIR_OR_SIGMF",
                   help="recording directory, SigMF base path, .sigmf-meta or .sigmf-data")
    p.add_argument("--tlog", metavar="FILE",
                   help="MAVLink telemetry log (default: the .tlog beside the recording)")
    p.add_argument("--no-telemetry", action="store_true",
                   help="ignore any telemetry: pulses only (no poses, no estimates)")
    p.add_argument("-o", "--output", metavar="OUT",
                   help="output directory (default: DIR/replay)")
    p.add_argument("--pace", nargs="?", type=float, const=1.0, default=0.0, metavar="X",
                   help="replay at X times real time (--pace alone: 1 = as recorded); "
                        "default: as fast as possible")
    p.add_argument("--tags", help="comma-separated tag carriers in Hz (default: from the metadata "
                                  "or scenario.yaml)")
    p.add_argument("--mount-offset", type=float, default=None, metavar="DEG",
                   help="antenna boresight minus vehicle nose, degrees clockwise (default: the "
                        "recording's gyrocopter:mount_offset_deg, else the scenario's, else 0)")
    p.add_argument("--origin", metavar="LAT,LON[,ALT]",
                   help="geodetic origin of the ENU frame (default: the recording's "
                        "gyrocopter:origin, else the scenario's, else the tlog's first fix)")
    p.add_argument("--particles", type=int, default=None,
                   help="particles per tag (default: the tracker's, 10000)")
    p.add_argument("--model", default="pseudo_bearing",
                   help="tracker measurement model (docs/tracker.md; default pseudo_bearing)")
    p.add_argument("--sigma-db", type=float, default=None,
                   help="RSSI noise per pulse, dB (default: the scenario's, else 2)")
    p.add_argument("--area", help="search area xmin,xmax,ymin,ymax in ENU m (default: the "
                                  "scenario's, else the vehicle path + 500 m)")
    p.add_argument("--seed", type=int, default=0, help="tracker seed (default 0: reproducible)")
    p.add_argument("--zmq", metavar="ENDPOINT",
                   help="also publish pulses, estimates and poses on this ZMQ PUB endpoint "
                        "(e.g. tcp://127.0.0.1:5555; watch with `gyrocopter monitor`)")
    p.add_argument("--no-map", action="store_true", help="skip map.png")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs in OUT")
    p.add_argument("--json", action="store_true",
                   help="print a JSON summary as the last line of stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from tqdm import tqdm

    from ..core.jsonutil import to_jsonable
    from ..recordings.recording import open_recording
    from ..replay.session import check_outputs, format_table, replay, write_outputs

    # check the options, the recording and the output directory before the long part
    tags = _floats(args.tags, "--tags") if args.tags else None
    origin = _floats(args.origin, "--origin") if args.origin else None
    rec = open_recording(args.recording, tlog=args.tlog, tag_freqs=tags,
                         mount_offset_deg=args.mount_offset, origin=origin)
    out_dir = args.output or os.path.join(rec.directory, "replay")
    try:
        check_outputs(out_dir, args.force, allow="--force")
    except FileExistsError as exc:
        print(f"gyrocopter replay: error: {exc}", file=sys.stderr)
        return 2
    area = _floats(args.area, "--area", 4) if args.area else None

    bar = None
    if not args.quiet:
        bar = tqdm(total=round(rec.duration_s, 1), unit="s", desc="replay", file=sys.stderr,
                   dynamic_ncols=True, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s "
                                                  "[{elapsed}<{remaining}, {rate_fmt}]")

    def progress(t, duration):
        bar.n = round(min(max(t, 0.0), duration), 1)
        bar.refresh()

    try:
        result = replay(args.recording, tlog=args.tlog, pace=args.pace, tags=tags,
                        particles=args.particles, model=args.model, seed=args.seed,
                        sigma_db=args.sigma_db, area=area, zmq_endpoint=args.zmq,
                        progress=progress if bar is not None else None,
                        no_telemetry=args.no_telemetry, mount_offset_deg=args.mount_offset,
                        origin=origin)
    finally:
        if bar is not None:
            bar.close()
    outputs = write_outputs(result, out_dir, force=args.force, map_png=not args.no_map,
                            allow="--force")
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
    for issue in s["issues"]:
        print(f"warning: {issue}")
    print(format_table(s))
    for kind, path in outputs.items():
        print(f"  {kind:9s} {path}")
    if args.json:
        print(json.dumps(to_jsonable(s)))
    return 0
