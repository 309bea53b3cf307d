"""Recover the IQ an older version left as ``<base>.sigmf-data.partial``.

Versions before the always-valid SigMF writer (docs/sigmf.md) wrote a
recording's samples to ``<base>.sigmf-data.partial`` and its metadata only
when the flowgraph stopped, so a kill or a power cut left IQ without
metadata. ``recover_partial`` writes the metadata from what the operator
knows (sample rate, centre frequency, sample format, tag carriers, start
time when known) and renames the data to ``<base>.sigmf-data``; the
recording is marked cut short (``gyrocopter:recording_complete: false``),
so its replay says so. ``gyrocopter recover`` is the command.
"""
from __future__ import annotations

import json
import os

from ..core.files import atomic_write, refuse_overwrite
from ..core.timebase import iso_utc
from ..core.validate import finite, positive
from .sigmf_io import COMPLETE_KEY, DATATYPES, EXTENSION, RECORDER, SIGMF_VERSION, sigmf_paths

PARTIAL = ".sigmf-data.partial"


def recover_partial(partial, samp_rate, center_freq, datatype="ci16_le", tag_freqs=(),
                    start_epoch=None, rssi_offset_db=0.0, mount_offset_deg=None, force=False,
                    allow="force=True"):
    """Write ``<base>.sigmf-meta`` for ``<base>.sigmf-data.partial`` and rename the
    data; returns (meta_path, data_path). ``start_epoch``: UNIX time of the first
    sample (None: the partial file's creation is unknown, so its modification
    time minus its duration, an estimate the metadata's description states)."""
    partial = str(partial)
    if not partial.endswith(PARTIAL):
        raise ValueError(f"{partial}: not a {PARTIAL} file")
    if not os.path.isfile(partial):
        raise FileNotFoundError(2, "no such file", partial)
    if datatype not in DATATYPES:
        raise ValueError(f"datatype must be one of {DATATYPES}, got {datatype!r}")
    fs = positive("samp_rate (Hz)", samp_rate)
    fc = positive("center_freq (Hz)", center_freq)
    tags = [positive("tag_freqs (Hz)", f) for f in tag_freqs]
    meta_path, data_path = sigmf_paths(partial[: -len(PARTIAL)])
    for p in (meta_path, data_path):
        refuse_overwrite(p, force, allow, what="a recording")
    item = 4 if datatype == "ci16_le" else 8
    duration = os.path.getsize(partial) // item / fs
    how = "given"
    if start_epoch is None:
        start_epoch = os.path.getmtime(partial) - duration
        how = "estimated from the file's modification time"
    start_epoch = finite("start_epoch", start_epoch)
    glob = {"core:datatype": datatype, "core:sample_rate": fs, "core:version": SIGMF_VERSION,
            "core:num_channels": 1, "core:recorder": f"{RECORDER} recover",
            "core:description": f"recovered from {os.path.basename(partial)} (start time {how})",
            "core:extensions": [dict(EXTENSION)],
            "gyrocopter:rssi_offset_db": finite("rssi_offset_db", rssi_offset_db),
            COMPLETE_KEY: False}
    if tags:
        glob["gyrocopter:tag_freqs"] = tags
    if mount_offset_deg is not None:
        glob["gyrocopter:mount_offset_deg"] = finite("mount_offset_deg", mount_offset_deg)
    meta = {"global": glob, "captures": [{"core:sample_start": 0, "core:frequency": fc,
                                          "core:datetime": iso_utc(start_epoch)}],
            "annotations": []}
    with atomic_write(meta_path, "w") as f:
        json.dump(meta, f, indent=1)
    os.replace(partial, data_path)
    return meta_path, data_path
