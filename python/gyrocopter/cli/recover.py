"""Recover a recording an older version left as .sigmf-data.partial (no metadata).

Versions before the always-valid SigMF writer kept a recording's IQ in
BASE.sigmf-data.partial until the flowgraph stopped, so a kill or a power
cut left IQ without metadata. This writes BASE.sigmf-meta from what you
know of the flight and renames the data to BASE.sigmf-data; the recording
is marked cut short, and `gyrocopter replay` / `gyrocopter detect` then read
it like any other (docs/sigmf.md "A recording cut short").

  gyrocopter recover flights/f1.sigmf-data.partial --samp-rate 1e6 \\
      --center-freq 150.1e6 --tags 150.10e6,150.12e6 [--start UTC] [--format ci16_le]
"""
from __future__ import annotations

import json

from . import options


def add_arguments(p):
    p.add_argument("partial", metavar="PARTIAL", type=options.existing_file,
                   help="the BASE.sigmf-data.partial file to recover")
    p.add_argument("--samp-rate", type=options.positive, required=True, metavar="HZ",
                   help="sample rate of the recording (the flowgraph's samp_rate)")
    p.add_argument("--center-freq", type=options.positive, required=True, metavar="HZ",
                   help="RF centre frequency of the recording")
    p.add_argument("--tags", type=options.numbers(lo=0.0, lo_open=True), metavar="F1,F2,...",
                   help="tag carriers in Hz (else give --tags to the replay)")
    p.add_argument("--format", choices=("ci16_le", "cf32_le"), default="ci16_le",
                   help="sample format (sigmf_sink's datatype; default ci16_le)")
    p.add_argument("--start", metavar="UTC", default=None,
                   help="UTC of the first sample, ISO 8601 (default: estimated from the file's "
                        "modification time minus its length)")
    p.add_argument("--rssi-offset-db", type=options.finite, default=0.0, metavar="DB",
                   help="the detector's calibration (default 0)")
    p.add_argument("--mount-offset", type=options.number(-360.0, 360.0), default=None,
                   metavar="DEG", help="antenna boresight minus vehicle nose, degrees clockwise")
    p.add_argument("--force", action="store_true", help="overwrite an existing BASE.sigmf-meta")
    options.add_quiet_json(p)


def run(args) -> int:
    from ..core.timebase import parse_iso_utc
    from ..recordings.recover import recover_partial

    start = None
    if args.start is not None:
        try:
            start = parse_iso_utc(args.start)
        except ValueError:
            raise ValueError(f"--start: not an ISO 8601 UTC time: {args.start!r}") from None
    meta, data = recover_partial(args.partial, args.samp_rate, args.center_freq,
                                 datatype=args.format, tag_freqs=args.tags or (),
                                 start_epoch=start, rssi_offset_db=args.rssi_offset_db,
                                 mount_offset_deg=args.mount_offset, force=args.force,
                                 allow="--force")
    if not args.quiet:
        print(f"recovered: {meta} and {data} (marked cut short)")
    if args.json:
        print(json.dumps({"meta": meta, "data": data}))
    return 0
