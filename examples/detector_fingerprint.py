#!/usr/bin/env python3
#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""Fingerprint of the pulse detector's output on fixed-seed inputs.

A refactoring that must leave the detector's output bit for bit (docs/detector.md
"Units") is checked by recording the output before it and comparing after:

    examples/detector_fingerprint.py --write before.json
    ... change the C++ units, bash scripts/build.sh ...
    examples/detector_fingerprint.py --compare before.json

Every pulse's keys (floats as their exact repr), the thresholds, the noise
floors and the defect and fold counters of each case are compared for exact
equality; the exit status is 1 on any difference (each is printed).
"""
import argparse
import json
import sys

import numpy as np

from gnuradio.gyrocopter.testing.detect_flowgraph import detect_samples
from gnuradio.gyrocopter.testing import iq_pulses as synth

CF = 150.0e6
WIDTH = 0.018


def _case_multi_tag():
    """K = 1, 250 kS/s, 3 tags at 19-31 dB with carrier drift."""
    fs = 250e3
    rng = np.random.default_rng(11)
    offsets = [-80e3, -5e3, 60e3]
    amp = synth.amplitude_for_en0(25.0, WIDTH, fs)
    x, _ = synth.pulse_train(fs, 8.0, offsets, [amp, amp / 2, amp * 2], rng,
                             drift_hz=1500.0, first_time_s=0.4)
    return x, fs, offsets, {}


def _case_bad_input_cw():
    """K = 1, 20 tags near threshold, a CW carrier, a NaN, a NaN burst, a zero run, clipping."""
    fs = 250e3
    rng = np.random.default_rng(5)
    offsets = list(np.linspace(-100e3, 100e3, 20))
    amp = synth.amplitude_for_en0(14.0, WIDTH, fs)
    x, _ = synth.pulse_train(fs, 8.0, offsets, [amp], rng, drift_hz=1900.0, first_time_s=0.4)
    n = np.arange(len(x))
    # a carrier 8 dB over the noise on tag 3's channel from 2 s on
    cw = (10 ** 0.4) ** 0.5 * np.exp(2j * np.pi * (offsets[3] + 300.0) * n / fs)
    x = x + np.where(n >= int(2.0 * fs), cw, 0).astype(np.complex64)
    x = x.astype(np.complex64)
    x[int(2.5 * fs)] = np.nan
    x[int(4.0 * fs):int(4.3 * fs)] = np.nan + 1j * np.nan
    x[int(5.0 * fs):int(5.2 * fs)] = 0
    x[int(6.0 * fs):int(6.0 * fs) + 500] *= 10.0
    return x, fs, offsets, {}


def _case_fold(K, period, drift_hz, seconds, n_tags, en0_db, seed):
    fs = 250e3
    rng = np.random.default_rng(seed)
    offsets = list(np.linspace(-100e3, 100e3, n_tags))
    amp = synth.amplitude_for_en0(en0_db, WIDTH, fs)
    x, _ = synth.pulse_train(fs, seconds, offsets, [amp], rng, drift_hz=1900.0,
                             first_time_s=0.4, grid_jitter=True, jitter_s=0.001,
                             carrier_walk_hz=1.0)
    return x, fs, offsets, dict(fold_pulses=K, fold_period_s=period, fold_drift_hz=drift_hz,
                                fold_period_tolerance_s=0.002 * period)


def _case_3msps():
    """K = 1, 3 MS/s (D = 256), 20 tags at 13 dB, 3 s."""
    fs = 3e6
    rng = np.random.default_rng(7)
    offsets = list(np.linspace(-1.2e6, 1.2e6, 20))
    amp = synth.amplitude_for_en0(13.0, WIDTH, fs)
    x, _ = synth.pulse_train(fs, 3.0, offsets, [amp], rng, drift_hz=1900.0, first_time_s=0.3)
    return x, fs, offsets, {}


CASES = {
    "multi_tag": _case_multi_tag,
    "bad_input_cw": _case_bad_input_cw,
    "fold_k4": lambda: _case_fold(4, 1.0, 5.0, 14.0, 8, 9.5, 21),
    "fold_k2_drift": lambda: _case_fold(2, 1.0, 60.0, 10.0, 6, 11.0, 22),
    "fold_k3_period3": lambda: _case_fold(3, 3.0, 5.0, 16.0, 4, 10.0, 23),
    "msps3_20tags": _case_3msps,
}


def run_case(name):
    x, fs, offsets, kw = CASES[name]()
    pulses, det, _ = detect_samples(x, fs, CF, [CF + o for o in offsets], **kw)
    return {
        "pulses": [{k: (repr(v) if isinstance(v, float) else v) for k, v in sorted(p.items())}
                   for p in pulses],
        "threshold_db": repr(det.threshold_db()),
        "fold_threshold_db": repr(det.fold_threshold_db()),
        "noise_floor_db": [repr(v) for v in det.noise_floor_db()],
        "defect_counts": dict(det.defect_counts()),
        "fold_counts": dict(det.fold_counts()),
    }


def compare(a, b, path=""):
    """Differences between two fingerprints, as 'path: a != b' lines."""
    if type(a) is not type(b):
        return [f"{path}: {a!r} != {b!r}"]
    if isinstance(a, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'after' if k not in a else 'before'}")
            else:
                out += compare(a[k], b[k], f"{path}/{k}")
        return out
    if isinstance(a, list):
        out = [f"{path}: {len(a)} items != {len(b)}"] if len(a) != len(b) else []
        for i, (u, v) in enumerate(zip(a, b)):
            out += compare(u, v, f"{path}[{i}]")
        return out
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", metavar="JSON", help="record the fingerprint into this new file")
    g.add_argument("--compare", metavar="JSON", help="compare against this recorded fingerprint")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    args = ap.parse_args(argv)
    names = [c for c in args.cases.split(",") if c]
    for c in names:
        if c not in CASES:
            print(f"detector_fingerprint: --cases: unknown case '{c}'", file=sys.stderr)
            return 2
    if args.write:
        from gnuradio.gyrocopter.core.files import refuse_overwrite
        try:
            refuse_overwrite(args.write, False, allow="another name")
        except FileExistsError as e:
            print(f"detector_fingerprint: --write: {e}", file=sys.stderr)
            return 2
    got = {c: run_case(c) for c in names}
    for c in names:
        print(f"{c}: {len(got[c]['pulses'])} pulses")
    if args.write:
        tmp = args.write + ".tmp"
        with open(tmp, "w") as f:
            json.dump(got, f, indent=1)
            f.flush()
        import os
        os.replace(tmp, args.write)
        return 0
    with open(args.compare) as f:
        ref = json.load(f)
    diffs = []
    for c in names:
        if c not in ref:
            diffs.append(f"{c}: not in {args.compare}")
            continue
        diffs += compare(ref[c], got[c], c)
    for d in diffs[:200]:
        print(d)
    print("identical" if not diffs else f"{len(diffs)} differences")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
