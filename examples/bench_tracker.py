#!/usr/bin/env python3
"""Time of one tracker update with 10,000 particles, for m = 2, 4, 8, beside a dense reference.

One "update" is what the tracker does per message: predict (random walk),
evaluate the likelihood of every particle, add the log-weights, normalise,
resample when the ESS is low (as often as it happens on real data), and
compute the estimate (mean, covariance, det). Measured:

* ``update_ms_m{2,4,8}``: a rolling window of m pulses through
  ``MultiTagTracker.process_window`` (model pseudo_bearing_rolling), the
  worst case per message (m gains per particle);
* ``update_ms_offset``: one pulse through the default formulation
  (pseudo_bearing = pseudo_bearing_offset; one gain per particle);
* ``likelihood_ms_m{2,4,8}``: the closed-form likelihood alone (gains included);
* ``reference_dense_ms_m{2,4,8}``: the same likelihood evaluated the obvious
  way, scipy.stats.multivariate_normal.logpdf with the dense (m-1)x(m-1)
  tridiagonal covariance on the (N, m-1) residuals (likelihood only);
* ``tags_per_core_at_1hz``: 1000 ms / (cost per tag-second of the default
  formulation: one pulse update + estimate), the number of tags at 1 pulse/s
  one core sustains;
* ``checkpoint_ms``: median wall time of writing the checkpoint of 5 tags x
  ``--particles`` (recordings.checkpoint.write_tracker_checkpoint: npz,
  write + fsync + rename; the worker thread's cost), beside
  ``checkpoint_update_ms``, one tracker update of the same particle count;
* ``checkpoint_block_ms``: the most the tracker's message handler spends on
  a checkpoint (MultiTagTracker.checkpoint_state + CheckpointWriter.submit:
  references only), over ``--repeats`` updates with a checkpoint each;
  targets 50 ms and 5 ms (issue 22).

Usage: bench_tracker.py [--particles 10000] [--repeats 300] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

try:
    from gnuradio.gyrocopter.estimation import MultiTagTracker, TrackerConfig
    from gnuradio.gyrocopter.estimation.measurement_models import (differenced_window_loglik,
                                                                   window_gains)
    from gnuradio.gyrocopter.testing.pulses import PulseSynth, gyrating_line_poses
    from gnuradio.gyrocopter.estimation.windows import window_from_pulses
except ImportError:
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
    from gyrocopter.estimation import MultiTagTracker, TrackerConfig
    from gyrocopter.estimation.measurement_models import differenced_window_loglik, window_gains
    from gyrocopter.testing.pulses import PulseSynth, gyrating_line_poses
    from gyrocopter.estimation.windows import window_from_pulses
from scipy import stats

TAG_XY = (400.0, 600.0)


def pulse_stream(n, seed=0):
    rng = np.random.default_rng(seed)
    times = np.arange(n, dtype=float)
    poses = gyrating_line_poses(times, (0.0, 300.0), (10.0, 0.0))
    synth = PulseSynth(rng=rng)
    return [synth.pulse(0, times[k], TAG_XY, poses[k]) for k in range(n)]


def percentiles_ms(samples):
    a = np.asarray(samples) * 1e3
    return float(np.median(a)), float(np.percentile(a, 99))


def time_windows(m, n_particles, repeats, warmup=30):
    """Median/p99 ms of process_window (+ estimate) on a rolling-window stream."""
    pulses = pulse_stream(repeats + warmup + m)
    tr = MultiTagTracker(TrackerConfig(model="pseudo_bearing_rolling", n_particles=n_particles,
                                       seed=1, m=m))
    windows = [window_from_pulses(pulses[k:k + m]) for k in range(len(pulses) - m + 1)]
    samples = []
    for w in windows[:repeats + warmup]:
        t0 = time.perf_counter()
        tr.process_window(w)
        samples.append(time.perf_counter() - t0)
    return percentiles_ms(samples[warmup:])


def time_pulses(n_particles, repeats, warmup=30, model="pseudo_bearing"):
    pulses = pulse_stream(repeats + warmup)
    tr = MultiTagTracker(TrackerConfig(model=model, n_particles=n_particles, seed=1))
    samples = []
    for p in pulses:
        t0 = time.perf_counter()
        tr.process_pulse(p)
        samples.append(time.perf_counter() - t0)
    return percentiles_ms(samples[warmup:])


def time_closed_form(m, n_particles, repeats):
    """Our closed-form differenced likelihood, gains included (likelihood only)."""
    rng = np.random.default_rng(2)
    px, py = rng.uniform(0, 1000, n_particles), rng.uniform(0, 1000, n_particles)
    tr = MultiTagTracker(TrackerConfig(n_particles=16))
    w = window_from_pulses(pulse_stream(m))
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        differenced_window_loglik(w["diff_db"], window_gains(tr.gain, px, py, w["x"], w["y"], w["yaw"]), 2.0)
        samples.append(time.perf_counter() - t0)
    return percentiles_ms(samples)


def time_dense_reference(m, n_particles, repeats):
    """scipy multivariate_normal.logpdf with the dense paper covariance (likelihood only)."""
    rng = np.random.default_rng(2)
    px, py = rng.uniform(0, 1000, n_particles), rng.uniform(0, 1000, n_particles)
    tr = MultiTagTracker(TrackerConfig(n_particles=16))
    pulses = pulse_stream(m)
    w = window_from_pulses(pulses)
    k = m - 1
    cov = 4.0 * (2 * np.eye(k) - np.eye(k, k=1) - np.eye(k, k=-1))
    mvn = stats.multivariate_normal(np.zeros(k), cov)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        g = window_gains(tr.gain, px, py, w["x"], w["y"], w["yaw"])
        mvn.logpdf((w["diff_db"][:, None] - np.diff(g, axis=0)).T)
        samples.append(time.perf_counter() - t0)
    return percentiles_ms(samples)


def time_checkpoints(n_particles, repeats, n_tags=5):
    """checkpoint_ms (the worker's write), checkpoint_block_ms (the handler's part)."""
    import tempfile

    from gnuradio.gyrocopter.recordings.checkpoint import CheckpointWriter, write_tracker_checkpoint
    tr = MultiTagTracker(TrackerConfig(model="pseudo_bearing", n_particles=n_particles, seed=4))
    pulses = pulse_stream(40)
    for p in pulses:
        for tag in range(n_tags):
            tr.process_pulse(dict(p, tag=tag))
    out = {}
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "checkpoint_tracker.npz")
        writes = []
        for _ in range(max(5, min(30, repeats // 10))):
            t0 = time.perf_counter()
            write_tracker_checkpoint(path, tr.checkpoint_state(), 0.0)
            writes.append(time.perf_counter() - t0)
        out["checkpoint_ms"], out["checkpoint_p99_ms"] = percentiles_ms(writes)
        out["checkpoint_bytes"] = os.path.getsize(path)
        writer = CheckpointWriter(path, lambda p, s: write_tracker_checkpoint(p, s, 0.0),
                                  period_s=1e-9)
        block, updates = [], []
        stream = pulse_stream(repeats, seed=9)
        for k, p in enumerate(stream):
            t0 = time.perf_counter()
            tr.process_pulse(dict(p, tag=k % n_tags, time=p["time"] + 40.0))
            t1 = time.perf_counter()
            writer.submit(tr.checkpoint_state())       # what the handler does
            block.append(time.perf_counter() - t1)
            updates.append(t1 - t0)
        writer.close()
    out["checkpoint_block_ms"] = float(np.max(block) * 1e3)
    out["checkpoint_block_median_ms"] = float(np.median(block) * 1e3)
    out["checkpoint_update_ms"] = percentiles_ms(updates)[0]
    out["checkpoint_tags"] = n_tags
    out["target_checkpoint_ms"] = 50.0
    out["target_checkpoint_block_ms"] = 5.0
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=300)
    ap.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    args = ap.parse_args(argv)
    out = {"particles": args.particles, "repeats": args.repeats}
    for m in (2, 4, 8):
        med, p99 = time_windows(m, args.particles, args.repeats)
        out[f"update_ms_m{m}"], out[f"update_p99_ms_m{m}"] = med, p99
        med, p99 = time_closed_form(m, args.particles, args.repeats)
        out[f"likelihood_ms_m{m}"], out[f"likelihood_p99_ms_m{m}"] = med, p99
        med, p99 = time_dense_reference(m, args.particles, max(20, args.repeats // 5))
        out[f"reference_dense_ms_m{m}"], out[f"reference_dense_p99_ms_m{m}"] = med, p99
    med, p99 = time_pulses(args.particles, args.repeats)
    out["update_ms_offset"], out["update_p99_ms_offset"] = med, p99
    # mean cost per tag-second: one pulse per second per tag
    pulses = pulse_stream(200)
    tr = MultiTagTracker(TrackerConfig(model="pseudo_bearing", n_particles=args.particles, seed=3))
    t0 = time.perf_counter()
    for p in pulses:
        tr.process_pulse(p)
    per_tag_second = (time.perf_counter() - t0) / len(pulses)
    out["mean_ms_per_tag_second"] = per_tag_second * 1e3
    out["tags_per_core_at_1hz"] = int(1.0 / per_tag_second)
    out.update(time_checkpoints(args.particles, args.repeats))
    out["target_update_ms_m4"] = 1.0
    out["target_tags_per_core_at_1hz"] = 200
    if not args.json:
        for key, value in out.items():
            print(f"{key:32s} {value}")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
