"""Detect tag pulses in a SigMF recording and write them as CSV.

    gyrocopter detect recording.sigmf-meta --tags 150.10e6,150.12e6 [-o DIR]

Writes DIR/pulses.csv (DIR: -o, default <recording folder>/detect/, as for
every command that reads a recording: docs/cli.md); an existing CSV is
never overwritten unless --force.

The tag carriers default to those annotated in the recording's metadata
(gyrocopter:tag_freqs, written by `gyrocopter simulate`). No telemetry is
used: pulses carry pose_valid = false (use `gyrocopter replay` for the
whole chain with telemetry). --fold-pulses K > 1 turns on the detector's
K-pulse mode for weak tags (docs/detector.md "K-pulse mode", docs/cli.md).
"""
from __future__ import annotations

import json
import os
import sys
import time

from . import options

OUTPUT_CSV = "pulses.csv"
# options of this command that are pulse_detector parameters (its errors name them)
DETECTOR_OPTIONS = {"--pulse-width": "pulse_width", "--tolerance": "freq_tolerance"}


def add_arguments(p):
    p.add_argument("recording", metavar="RECORDING",
                   help="SigMF recording (folder, base path, .sigmf-meta or .sigmf-data)")
    p.add_argument("--tags", type=options.numbers(lo=0.0, lo_open=True), metavar="F1,F2,...",
                   help="comma-separated absolute tag carriers in Hz")
    p.add_argument("--pulse-width", type=options.number(0.0, 1.0, lo_open=True), default=0.018,
                   metavar="S", help="pulse width (s, default 0.018)")
    p.add_argument("--tolerance", type=options.positive, default=2000.0, metavar="HZ",
                   help="carrier tolerance (Hz, default 2000)")
    p.add_argument("--threshold-db", type=options.number(0.0, 100.0), default=0.0, metavar="DB",
                   help="detection threshold (dB; 0, the default, = set from the false-alarm rate)")
    p.add_argument("--rssi-offset-db", type=options.finite, default=None, metavar="DB",
                   help="calibration added to dBFS (default: gyrocopter:rssi_offset_db from the metadata, else 0)")
    options.add_fold(p)
    options.add_output(p, "<recording folder>/detect/")
    p.add_argument("--force", action="store_true", help=f"overwrite DIR/{OUTPUT_CSV}")
    options.add_quiet_json(p)


def tag_freqs_from(args, rec):
    if args.tags:
        return list(args.tags)
    if not rec.tag_freqs:
        raise ValueError(f"{args.recording}: no tag carriers in the metadata; give --tags")
    return list(rec.tag_freqs)


def run(args):
    from gnuradio import gr

    from .. import pulse_detector, sigmf_source
    from ..message_collector import message_collector
    from ..recordings.recording import open_recording
    from ..core.files import refuse_overwrite
    from ..replay.session import fold_summary, write_pulses_csv

    # names the file; reports data defects; the carriers checked for this tolerance
    rec = open_recording(args.recording, tag_freqs=args.tags or None,
                         freq_tolerance=args.tolerance, pulse_width=args.pulse_width)
    out_dir = args.output or options.beside_recording(rec.directory, "detect")
    out_csv = os.path.join(out_dir, OUTPUT_CSV)
    refuse_overwrite(out_csv, args.force, "--force", what="detected pulses")
    for issue in rec.issues:
        print(f"gyrocopter detect: warning: {issue}", file=sys.stderr)
    tb = gr.top_block("gyrocopter_detect")
    src = sigmf_source(rec)
    n, fs, cf = rec.n_samples, rec.samp_rate, rec.center_freq
    start = rec.start_epoch or 0.0
    offset = args.rssi_offset_db if args.rssi_offset_db is not None else rec.rssi_offset_db
    tags = tag_freqs_from(args, rec)
    options.warn_unused_fold_options(args, "gyrocopter detect")
    fold = options.fold_detector_kwargs(args)
    with options.naming_detector_options(args, DETECTOR_OPTIONS):
        det = pulse_detector(fs, cf, tags, pulse_width=args.pulse_width,
                             freq_tolerance=args.tolerance, threshold_db=args.threshold_db,
                             rssi_offset_db=offset, start_time=start, **fold)
    col = message_collector()
    tb.connect(src, det)
    tb.msg_connect(det, "pulses", col, "in")
    t0 = time.perf_counter()
    tb.run()
    wall = time.perf_counter() - t0
    col.drain()  # what the detector published at stop (held folds)
    pulses = sorted(col.items, key=lambda p: p["time"])
    os.makedirs(out_dir, exist_ok=True)
    refuse_overwrite(out_csv, args.force, "--force", what="detected pulses")
    # the replay's columns and time base (time_s from the first sample, utc)
    write_pulses_csv(out_csv, pulses, start_epoch=rec.start_epoch, first_sample_time_s=start)
    print(f"{'tag':>3} {'time (s)':>14} {'carrier (Hz)':>14} {'RSSI (dB)':>9} {'SNR (dB)':>8} {'width (ms)':>10}")
    for p in pulses[:50]:
        print(f"{p['tag']:3d} {p['time'] - start:14.4f} {p['freq_hz']:14.1f} {p['rssi_db']:9.2f} "
              f"{p['snr_db']:8.1f} {1e3 * p['width_s']:10.2f}")
    if len(pulses) > 50:
        print(f"... {len(pulses) - 50} more")
    per_tag = {i: sum(1 for p in pulses if p["tag"] == i) for i in range(len(tags))}
    summary = {"recording": args.recording, "output": out_csv, "samples": n, "duration_s": n / fs, "pulses": len(pulses),
               "pulses_per_tag": per_tag, "threshold_db": det.threshold_db(),
               "rejected_long": det.rejected_long(), "rejected_width": det.rejected_width(),
               "realtime_factor": (n / fs) / wall if wall > 0 else None,
               # bad IQ input (NaN, all-zero, clipping, wrong format/rate): docs/detector.md
               "defects": list(det.defects()), "detector_defects": dict(det.defect_counts()),
               **fold_summary(det, fold)}
    for defect in summary["defects"]:
        print(f"gyrocopter detect: warning: {args.recording}: {defect}", file=sys.stderr)
    if not args.quiet:
        folded = (f"K = {summary['fold_pulses']}: {summary['fold_counts']['fold_pulses']} "
                  f"folded; " if summary["fold_pulses"] > 1 else "")
        print(f"{len(pulses)} pulses from {len(tags)} tags in {n / fs:.1f} s of IQ "
              f"({summary['realtime_factor']:.0f}x real time); {folded}per tag {per_tag}; "
              f"wrote {out_csv}", file=sys.stderr)
    if args.json:
        print(json.dumps(summary))
    return 0
