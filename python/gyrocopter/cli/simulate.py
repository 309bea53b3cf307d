"""Simulate a scenario: write SigMF IQ, a MAVLink tlog and ground truth.

Flies the scenario's scripted path with the kinematic multirotor and writes
DIR/recording.sigmf-meta + .sigmf-data (IQ), DIR/recording.tlog (telemetry),
DIR/truth.json, pulses.csv, tracks.csv (ground truth) and DIR/scenario.yaml.
An existing recording is never overwritten unless --force. See
docs/simulator.md.

  gyrocopter simulate paper_sim -o rec --duration 60 --format cf32_le
"""
from __future__ import annotations

import json
import sys


def add_arguments(parser):
    parser.add_argument("scenario", nargs="?", default="paper_sim",
                        help="scenario YAML file or bundled name (paper_sim, field_trial); "
                             "default paper_sim")
    parser.add_argument("-o", "--output", required=True, metavar="DIR",
                        help="output directory (created if missing)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="recording length in seconds (default: the scenario's duration_s)")
    parser.add_argument("--format", choices=("ci16_le", "cf32_le"), default=None,
                        help="IQ sample format (default: the scenario's receiver.sample_format)")
    parser.add_argument("--seed", type=int, default=None,
                        help="seed of the IQ noise and RSSI noise (default: the scenario's seed)")
    parser.add_argument("--no-iq", action="store_true",
                        help="write only telemetry and ground truth (pulse level), no IQ")
    parser.add_argument("--force", action="store_true",
                        help="overwrite an existing recording in DIR")
    parser.add_argument("--json", action="store_true",
                        help="print a JSON summary as the last line of stdout")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from tqdm import tqdm
    from ..core.jsonutil import to_jsonable
    from ..core.scenario import load_scenario
    from ..sim.recording import check_writable, generate_recording

    scenario = load_scenario(args.scenario)
    try:
        check_writable(args.output, args.force, allow="--force")
    except FileExistsError as exc:
        print(f"gyrocopter simulate: error: {exc}", file=sys.stderr)
        return 2
    bar = None
    if not args.quiet and not args.no_iq:
        bar = tqdm(total=1, unit="S", unit_scale=True, desc="simulate", file=sys.stderr,
                   dynamic_ncols=True)

    def progress(done, total):
        bar.total = total
        bar.n = done
        bar.refresh()

    try:
        summary = generate_recording(scenario, args.output, duration_s=args.duration,
                                     datatype=args.format, force=args.force, allow="--force",
                                     progress=progress if bar is not None else None,
                                     rng_seed=args.seed, iq=not args.no_iq)
    finally:
        if bar is not None:
            bar.close()
    paths = summary["paths"]
    print(f"scenario {scenario.name}: {summary['duration_s']:.1f} s, "
          f"{summary['pulses_emitted']} pulses emitted, "
          f"{100 * summary['detection_rate']:.1f}% above sensitivity")
    for key in ("meta", "data", "tlog", "truth"):
        if key in ("meta", "data") and args.no_iq:
            continue
        print(f"  {paths[key]}")
    print(f"  detector calibration: rssi_offset_db = {scenario.receiver.full_scale_dbm:g}")
    print(f"  took {summary['timing_s']['total']:.1f} s")
    if args.json:
        print(json.dumps(to_jsonable(summary)))
    return 0
