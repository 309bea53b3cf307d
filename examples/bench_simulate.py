#!/usr/bin/env python3
"""Benchmark the simulator: time to write the default 300 s recording (SigMF
IQ at 250 kS/s + tlog + truth) and the realtime factors of the IQ and pulse
levels. The last line of stdout is one JSON object (--json):
generate_300s_s, sim_realtime_factor_iq, sim_realtime_factor_pulse.

  .venv/bin/python examples/bench_simulate.py --json
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import sys
import tempfile
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_sim")
    ap.add_argument("--duration", type=float, default=300.0, help="recording length (s)")
    ap.add_argument("--format", default="ci16_le", choices=("ci16_le", "cf32_le"))
    ap.add_argument("--pulse-steps", type=int, default=3000,
                    help="1 s pulse-level steps for the pulse realtime factor")
    ap.add_argument("--keep", metavar="DIR", help="write the recording here and keep it")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    from gnuradio.gyrocopter.core.scenario import load_scenario
    from gnuradio.gyrocopter.sim import PulseLevelSimulator, scripted_track
    from gnuradio.gyrocopter.sim.recording import generate_recording

    sc = load_scenario(args.scenario)
    out = args.keep or tempfile.mkdtemp(prefix="bench_simulate_")
    try:
        t0 = time.perf_counter()
        summary = generate_recording(sc, out, duration_s=args.duration, datatype=args.format,
                                     force=bool(args.keep))
        generate_s = time.perf_counter() - t0
        data_mb = os.path.getsize(summary["paths"]["data"]) / 1e6
    finally:
        if not args.keep:
            shutil.rmtree(out, ignore_errors=True)
    iq_s = summary["timing_s"]["iq"]

    # pulse level as the closed loop uses it: 1 s steps with a pose dict
    sim = PulseLevelSimulator(sc, rng=1)
    track = scripted_track(sc, 60.0)
    poses = list(track.poses())
    rate = sc.vehicle.telemetry_rate_hz
    t0 = time.perf_counter()
    n_pulses = 0
    for k in range(args.pulse_steps):
        pose = dict(poses[int(k % 60 * rate)])
        pose["time"] = float(k)
        n_pulses += len(sim.pulses(float(k), float(k + 1), pose))
    pulse_s = time.perf_counter() - t0

    result = {
        "scenario": sc.name, "duration_s": args.duration, "format": args.format,
        "samp_rate": sc.receiver.samp_rate, "n_tags": len(sc.tags),
        "generate_300s_s": round(generate_s * 300.0 / args.duration, 3),
        "generate_s": round(generate_s, 3), "data_mb": round(data_mb, 1),
        "sim_realtime_factor_iq": round(args.duration / iq_s, 1),
        "sim_realtime_factor_pulse": round(args.pulse_steps / pulse_s, 1),
        "pulse_step_ms": round(1e3 * pulse_s / args.pulse_steps, 4),
        "detection_rate": round(summary["detection_rate"], 4),
        "pulses_emitted": summary["pulses_emitted"], "pulses_per_step_detected":
            round(n_pulses / args.pulse_steps, 3),
        "timing_s": {k: round(v, 3) for k, v in summary["timing_s"].items()},
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }
    if not args.json:
        for k, v in result.items():
            print(f"{k:28s} {v}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
