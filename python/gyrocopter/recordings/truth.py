"""Ground truth beside a recording: JSON (everything) and CSV (pulses, tracks).

``truth.json`` holds the recording's parameters (start time, sample rate,
centre frequency, tag carriers, the detector calibration ``rssi_offset_db``,
origin and area), every tag's track at 1 s and every pulse the tags emitted:
time (centre, receiver clock), tag, true position, true and measured RSSI,
true relative bearing, terrain loss, whether the pulse-level model expects it
detected, and the vehicle pose. ``pulses.csv`` / ``tracks.csv`` are the same
tables for spreadsheets and pandas.
"""
from __future__ import annotations

import csv
import json
import os

import numpy as np

from ..core.files import atomic_write, refuse_overwrite
from ..core.text import csv_cell

PULSE_COLUMNS = ("time", "tag", "freq_hz", "emitted", "detected", "rssi_db", "true_rssi_db",
                 "snr_db", "noise_db", "width_s", "true_bearing", "true_azimuth", "distance_m",
                 "terrain_loss_db", "gain_db", "rssi_omni_db", "true_x", "true_y", "true_z",
                 "x", "y", "z", "yaw", "vehicle_yaw", "carrier_hz", "sample_start", "sample_count")


def pulse_table(batch, sim, samp_rate):
    """Columns of PULSE_COLUMNS from a PulseLevelSimulator batch (dict of arrays)."""
    t = batch["time"]
    table = {k: batch[k] for k in PULSE_COLUMNS if k in batch}
    table["carrier_hz"] = sim.carrier_hz(batch["tag"], t)
    half = 0.5 * batch["width_s"] * samp_rate
    start = np.ceil(t * samp_rate - half)
    table["sample_start"] = start.astype(np.int64)
    table["sample_count"] = (np.floor(t * samp_rate + half) + 1 - start).astype(np.int64)
    return table


def track_table(sim, duration_s, step_s=1.0):
    """Tag tracks sampled every step_s: columns time, tag, name, x, y, z."""
    times = np.arange(0.0, duration_s + 1e-9, step_s)
    rows = []
    for t in times:
        pos = sim.tag_positions(t)
        for i, tag in enumerate(sim.scenario.tags):
            rows.append((float(t), i, tag.name, *map(float, pos[i])))
    return rows


def write_truth(out_dir, info, table, tracks, force=False, basename="truth", allow="force=True"):
    """Write <basename>.json, pulses.csv and tracks.csv; returns their paths.
    An existing file is refused unless ``force`` (the error quotes ``allow``)."""
    json_path = os.path.join(out_dir, f"{basename}.json")
    pulses_csv = os.path.join(out_dir, "pulses.csv")
    tracks_csv = os.path.join(out_dir, "tracks.csv")
    for p in (json_path, pulses_csv, tracks_csv):
        refuse_overwrite(p, force, allow, what="a recording")
    cols = [c for c in PULSE_COLUMNS if c in table]
    lists = {c: np.asarray(table[c]).tolist() for c in cols}
    pulses = [dict(zip(cols, row)) for row in zip(*(lists[c] for c in cols))]
    by_tag = {}
    for t, i, name, x, y, z in tracks:
        d = by_tag.setdefault(i, {"tag": i, "name": name, "time": [], "x": [], "y": [], "z": []})
        for key, v in (("time", t), ("x", x), ("y", y), ("z", z)):
            d[key].append(round(v, 4))
    doc = dict(info)
    doc["tracks"] = [by_tag[i] for i in sorted(by_tag)]
    doc["pulses"] = pulses
    with atomic_write(json_path, "w") as f:
        json.dump(doc, f, indent=None, separators=(",", ":"))
    with atomic_write(pulses_csv, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for row in zip(*(lists[c] for c in cols)):
            w.writerow([csv_cell(v) for v in row])
    with atomic_write(tracks_csv, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(("time", "tag", "name", "x", "y", "z"))
        w.writerows([csv_cell(v) for v in row] for row in tracks)
    return json_path, pulses_csv, tracks_csv


def load_truth(path):
    """truth.json of a recording directory (or the file itself)."""
    if os.path.isdir(path):
        path = os.path.join(path, "truth.json")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"ground truth not found: {path}")
    with open(path) as f:
        return json.load(f)
