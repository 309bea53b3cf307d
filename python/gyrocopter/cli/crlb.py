"""CRLB rotation-speed study (paper: "Deriving the Optimal Rotation Speed").

Source at the origin, vehicle circling at --radius m at --orbit-rate deg/s
while self-rotating, one RSSI sample per --sample-period s, windows of --m
samples, sigma --sigma dB. Writes det(CRLB) over time for --speeds, the
steady-state det(CRLB) against rotation per sample (0..360 deg), the
dual-antenna (PAOA) level, the optimum and the crossing above which gyration
beats the dual antenna: crlb.json, crlb_curve.csv, crlb_time.csv, crlb.md,
crlb_steady.png, crlb_time.png in -o DIR (default out/crlb-<UTC time>/,
docs/cli.md). With --json the last line of stdout
is one JSON object {"pattern", "optimum_deg_per_sample",
"dual_crossing_deg_per_sample", "curve", "dual_det_crlb", ...}.
See docs/analysis.md.
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np

from . import options


def add_arguments(parser):
    from ..analysis.crlb import DIFFERENCING, NULL_HANDLING, ROTATION_FRAMES, CrlbSetup
    d = CrlbSetup()
    parser.add_argument("--pattern", default=None,
                        help="antenna pattern: default (bundled H antenna), h_antenna_ideal, "
                             "h_antenna_measured_like, omni, cardioid or a CSV path")
    options.add_output(parser, "out/crlb-<UTC time>/; must be new or empty unless --force")
    parser.add_argument("--force", action="store_true", help="overwrite files in DIR")
    parser.add_argument("--radius", type=options.positive, default=d.radius_m,
                        help="orbit radius (m)")
    parser.add_argument("--orbit-rate", type=options.finite, default=d.orbit_rate_deg_s,
                        help="orbit angular speed V_r (deg/s)")
    parser.add_argument("--sample-period", type=options.positive, default=d.sample_period_s,
                        help="time between RSSI samples (s)")
    parser.add_argument("--sigma", type=options.positive, default=d.sigma_db,
                        help="RSSI noise sd (dB)")
    parser.add_argument("--m", type=options.integer(2, 10_000), default=d.m,
                        help="samples per window")
    parser.add_argument("--differencing", choices=DIFFERENCING, default=d.differencing,
                        help="paper: windows counted as independent (the paper's recursion, "
                             "default); exact: correlation of overlapping windows included, "
                             "constant offset; offset_walk: exact with the offset drifting "
                             "(the tracker's default model)")
    parser.add_argument("--offset-drift", type=options.non_negative, default=d.offset_drift_db,
                        help="offset_walk: offset random walk (dB per sqrt(s))")
    parser.add_argument("--null-handling", choices=NULL_HANDLING, default=d.null_handling,
                        help="samples more than --null-floor-db below the peak: missing "
                             "(undetected, default), clip (gain clamped) or none")
    parser.add_argument("--null-floor-db", type=options.finite, default=d.null_floor_db,
                        help="receiver floor below the pattern's peak gain (dB)")
    parser.add_argument("--rotation-frame", choices=ROTATION_FRAMES, default=d.rotation_frame,
                        help="rotation measured against the line of sight (paper's axis, "
                             "default) or against north")
    parser.add_argument("--phases", type=options.integer(1, 100_000), default=d.n_phases,
                        help="start bearings averaged in the steady state (1 = one literal "
                             "trajectory of --steady-samples)")
    parser.add_argument("--steady-samples", type=options.integer(3, 10**9), default=100_000,
                        help="samples after which the steady-state bound is taken")
    parser.add_argument("--step-deg", type=options.number(0.0, 90.0, lo_open=True), default=1.0,
                        help="rotation-per-sample step of the 0..360 sweep")
    parser.add_argument("--speeds", type=options.numbers(), default="0,10,20,40,75",
                        help="rotation speeds (deg/s) of the over-time curves")
    parser.add_argument("--time-samples", type=options.integer(2, 10**8), default=600,
                        help="samples of the over-time curves")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    options.add_quiet_json(parser, "print the result as one JSON object on the last line")


def run(args) -> int:
    from tqdm import tqdm

    from ..analysis import crlb, report
    from ..core.antenna import AntennaPattern
    from ..core.jsonutil import to_jsonable

    if args.steady_samples < args.m + 1:
        raise ValueError(f"--steady-samples must be > --m, got {args.steady_samples}")
    setup = crlb.CrlbSetup(radius_m=args.radius, orbit_rate_deg_s=args.orbit_rate,
                           sample_period_s=args.sample_period, sigma_db=args.sigma, m=args.m,
                           differencing=args.differencing, null_handling=args.null_handling,
                           null_floor_db=args.null_floor_db,
                           rotation_frame=args.rotation_frame, n_phases=args.phases,
                           offset_drift_db=args.offset_drift).validate()
    pattern = AntennaPattern.load(args.pattern)       # fails early, naming the file
    out = args.output or options.default_output_dir("crlb")
    report.prepare_output_dir(out, force=args.force, allow="--force")
    degrees = np.arange(0.0, 360.0 + 1e-9, args.step_deg)
    speeds = list(args.speeds)
    t0 = time.time()
    # sweep + refinement (about 2 x step / 0.1 + 1 points) + the other differencings
    n_diff = len(crlb.DIFFERENCING)
    total = n_diff * degrees.size + int(2 * args.step_deg / min(0.1, args.step_deg / 4.0)) + 1
    with tqdm(total=total, desc="crlb", unit="speed", file=sys.stderr,
              disable=args.quiet) as bar:
        study = crlb.run_study(pattern, setup, degrees, n_steady=args.steady_samples,
                               time_speeds_deg_s=speeds, n_time=args.time_samples,
                               progress=bar.update)
    study["pattern"] = crlb.pattern_source(args.pattern)
    study["wall_s"] = time.time() - t0
    files = report.write_crlb_report(study, out, plots=not args.no_plots)
    study["files"] = files
    cross = study["dual_crossing_deg_per_sample"]
    print(f"pattern {pattern.name}: optimum {study['optimum_deg_per_sample']:.1f} deg/sample "
          f"({study['optimum_deg_per_s']:.1f} deg/s), gyration beats dual antenna above "
          f"{'never' if cross is None else f'{cross:.1f} deg/sample'}; "
          f"results in {out}/ ({time.time() - t0:.1f} s)")
    if args.json:
        print(json.dumps(to_jsonable(study)))
    return 0
