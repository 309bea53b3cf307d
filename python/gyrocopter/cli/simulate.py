"""Simulate a scenario: write SigMF IQ, a MAVLink tlog and ground truth.

Flies the scenario's scripted path with the kinematic multirotor and writes
DIR/recording.sigmf-meta + .sigmf-data (IQ), DIR/recording.tlog (telemetry),
DIR/truth.json, pulses.csv, tracks.csv (ground truth) and DIR/scenario.yaml
(DIR: -o, default out/simulate-<UTC time>/). An existing recording is never
overwritten unless --force. See docs/simulator.md and docs/cli.md.

  gyrocopter simulate paper_sim -o rec --duration 60 --format cf32_le
"""
from __future__ import annotations

import json
import sys

from . import options


def add_arguments(parser):
    parser.add_argument("scenario", nargs="?", default="paper_sim", metavar="SCENARIO",
                        help="scenario YAML file or bundled name (paper_sim, field_trial); "
                             "default paper_sim")
    options.add_output(parser, "out/simulate-<UTC time>/")
    parser.add_argument("--duration", type=options.positive, default=None, metavar="S",
                        help="recording length in seconds, at least one pulse period "
                             "(default: the scenario's duration_s)")
    parser.add_argument("--format", choices=("ci16_le", "cf32_le"), default=None,
                        help="IQ sample format (default: the scenario's receiver.sample_format)")
    parser.add_argument("--seed", type=options.seed, default=None,
                        help="seed of the IQ noise and RSSI noise (default: the scenario's seed)")
    parser.add_argument("--no-iq", action="store_true",
                        help="write only telemetry and ground truth (pulse level), no IQ")
    parser.add_argument("--force", action="store_true",
                        help="overwrite an existing recording in DIR")
    options.add_quiet_json(parser)


def check_duration(duration_s, scenario, option="--duration"):
    """A recording must hold at least one pulse period of every tag: anything shorter
    (e.g. 1e-9 s, less than one FFT block) would be an empty recording."""
    shortest = max(t.period_s for t in scenario.tags)
    if duration_s < shortest:
        raise ValueError(f"{option}: {duration_s:g} s is shorter than one pulse period of the "
                         f"scenario's tags ({shortest:g} s); nothing would be recorded")
    return duration_s


def run(args) -> int:
    from ..core.jsonutil import to_jsonable
    from ..core.scenario import load_scenario
    from ..sim.recording import check_writable, generate_recording

    scenario = load_scenario(args.scenario)
    duration = scenario.duration_s if args.duration is None else args.duration
    check_duration(duration, scenario, "--duration" if args.duration is not None
                   else f"{scenario.source}: key 'duration_s'")
    output = args.output or options.default_output_dir("simulate")
    check_writable(output, args.force, allow="--force")
    bar = None
    total = int(round(duration * scenario.receiver.samp_rate))

    def progress(done, _total):
        nonlocal bar
        if bar is None:                 # made at the first chunk: set-up errors stay one line
            from tqdm import tqdm
            bar = tqdm(total=total, unit="S", unit_scale=True, desc="simulate", file=sys.stderr,
                       dynamic_ncols=True)
        bar.update(done - bar.n)

    try:
        summary = generate_recording(scenario, output, duration_s=duration,
                                     datatype=args.format, force=args.force, allow="--force",
                                     progress=None if args.quiet or args.no_iq else progress,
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
        summary["output"] = output
        print(json.dumps(to_jsonable(summary)))
    return 0
