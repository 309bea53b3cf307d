#!/usr/bin/env python3
"""Benchmark of the tags characterized in flight (docs/detector.md "Tags
characterized in flight"): a simulated collar that drifts 3 kHz in 10 minutes
(quadratically, `drift_hz_per_s2`) and switches from 1.0 s to 1.5 s periods
half-way (`period_changes`; its collar's rates 1.0, 1.5 and 0.75 s:
mammal_activity_60ppm), through the pulse_detector and the tag_state block,
with and without the tag_state fed back into the detector.

    . scripts/env.sh && .venv/bin/python examples/bench_tag_state.py --json

Two drifts: `within` (-1500 Hz to +1500 Hz, inside the detector's +-2 kHz
tolerance: what a scenario may ask of a detector without feedback) and
`beyond` (0 to +3000 Hz: the collar leaves the fixed search band after ~490 s;
scenario validation refuses it, so the bench sets it after loading). Pulses
at a fixed E/N0 (`--enr-db`), 1 ms uniform jitter; the simulator's own pulse
schedule and carrier (sim.pulse_level). Figures per drift:

* `carrier_max_error_hz`: the largest |tracked - true carrier| over the
  locked states (target <= 50 Hz);
* `period_max_error_s`: the largest |tracked - true period| over the locked
  states outside the switch's transition (from the switch to 3 pulses after
  its announcement; target <= 5 ms);
* `switch_announced_periods`: (announcement - switch time) / 1.5 s (target
  <= 10), `false_switches`: switches announced other than that one;
* `pulses_truth`, `pulses_with_feedback`, `pulses_without_feedback`,
  `pulses_lost_to_feedback` (found without, missed with: target 0) and
  `channel_retunes`.
"""
import argparse
import json
import math
import sys

import numpy as np

from gnuradio.gyrocopter.core.scenario import scenario_from_dict
from gnuradio.gyrocopter.sim.iq_level import IQSynthesizer
from gnuradio.gyrocopter.sim.pulse_level import PulseLevelSimulator
from gnuradio.gyrocopter.testing.tag_feedback import detect_with_feedback

CF = 150.1e6
TAG_OFFSET_HZ = 10e3
SWITCH_S = 300.0
MATCH_S = 0.015


def scenario(duration_s, samp_rate, start_offset_hz):
    """One hovering vehicle, one collar that drifts and switches rate."""
    a = 2.0 * 3000.0 / 600.0 ** 2           # 3 kHz in 10 minutes, quadratic
    return scenario_from_dict({
        "name": "switching_collar", "seed": 7, "duration_s": duration_s,
        "origin": {"lat_deg": 33.2, "lon_deg": -97.2, "alt_m": 200.0},
        "area": {"xmin": -500.0, "xmax": 500.0, "ymin": -500.0, "ymax": 500.0},
        "terrain": {"type": "flat"},
        "receiver": {"samp_rate": samp_rate, "center_freq": CF, "full_scale_dbm": -20.0,
                     "noise_floor_dbm": -60.0, "sample_format": "cf32_le"},
        "vehicle": {"x": 0.0, "y": 0.0, "altitude_m": 30.0, "speed_m_s": 0.1,
                    "yaw_rate_deg_s": 0.0},
        "tags": [{"name": "collar", "freq_hz": CF + TAG_OFFSET_HZ, "x": 100.0, "y": 100.0,
                  "sigma_q_m": 0.0, "pulse_width_s": 0.018, "period_s": 1.0,
                  "period_jitter_s": 0.001, "freq_offset_hz": start_offset_hz,
                  "drift_hz_per_s2": a, "period_changes": [[SWITCH_S, 1.5]],
                  "collar": "mammal_activity_60ppm"}],
    }, source="<bench_tag_state>")


def truth_and_render(sc, enr_db, seed):
    """The collar's pulse times and carriers, and a render(n0, n) of its IQ at
    a fixed E/N0."""
    sim = PulseLevelSimulator(sc)
    tag = sc.tags[0]
    sim.tracks.extend_to(sc.duration_s + 2.0)
    times = sim.tracks.times[0]
    times = times[(times > 0.05) & (times < sc.duration_s - 0.1)]
    carriers = sim.carrier_hz(np.zeros(times.size, dtype=int), times)
    iq = IQSynthesizer(sc, rng=seed)
    rx = sc.receiver
    noise_dbm = rx.noise_dbm()
    # E/N0 = P w fs / N: the pulse power for the asked E/N0
    p_dbm = noise_dbm + enr_db - 10.0 * math.log10(tag.pulse_width_s * rx.samp_rate)
    iq.add_pulses(times, np.full(times.size, p_dbm), tag.pulse_width_s, carriers)
    return times, carriers, iq.render


def matched(found, truth):
    """Indices of the true pulses found within MATCH_S."""
    t = np.sort(np.asarray([p["time"] for p in found]))
    hit = set()
    for i, tt in enumerate(truth):
        j = np.searchsorted(t, tt)
        if any(0 <= k < t.size and abs(t[k] - tt) <= MATCH_S for k in (j - 1, j)):
            hit.add(i)
    return hit


def figures(sc, truth_t, truth_f, states):
    tag = sc.tags[0]
    locked = [s for s in states if s["locked"]]
    carrier_err = [abs(s["carrier_hz"] - (tag.freq_hz + float(tag.carrier_offset_hz(s["time"]))))
                   for s in locked]
    switches = [s for s in states if s["switched"]]
    real = [s for s in switches if s["time"] >= SWITCH_S and s["rate_period_s"] == 1.5]
    announced = real[0]["time"] if real else None
    # the transition: from the switch to 3 pulses after its announcement
    end = announced + 3 * 1.5 if announced is not None else float("inf")
    period_err = [abs(s["period_s"] - tag.period_at(s["time"] - 0.5)) for s in locked
                  if not SWITCH_S <= s["time"] <= end]
    return {
        "carrier_max_error_hz": max(carrier_err) if carrier_err else None,
        "carrier_rms_error_hz": float(np.sqrt(np.mean(np.square(carrier_err)))) if carrier_err else None,
        "period_max_error_s": max(period_err) if period_err else None,
        "switch_announced_periods": (announced - SWITCH_S) / 1.5 if announced is not None else None,
        "false_switches": len(switches) - (1 if real else 0),
        "states": len(states),
        "off_nominal_states": sum(1 for s in states if s["off_nominal"]),
    }


def run_case(shift_hz, args):
    sc = scenario(args.duration, args.samp_rate, -1500.0)
    # 'beyond': the same collar 1500 Hz higher, which the validator refuses
    # (its carrier leaves the detector's tolerance)
    sc.tags[0].freq_offset_hz += shift_hz
    out = {}
    results = {}
    for fb in (True, False):
        truth_t, truth_f, render = truth_and_render(sc, args.enr_db, args.seed)
        r = detect_with_feedback(render, int(args.duration * args.samp_rate), args.samp_rate, CF,
                                 [sc.tags[0].freq_hz], [[1.0, 1.5, 0.75]], feedback=fb,
                                 fold_pulses=args.fold_pulses, fold_period_s=1.0)
        results[fb] = r
        hits = matched(r["pulses"], truth_t)
        key = "with_feedback" if fb else "without_feedback"
        out[f"pulses_{key}"] = len(hits)
        out[f"hits_{key}"] = hits
        out[f"lockstep_timeouts_{key}"] = r["timeouts"]
        if fb:
            out.update(figures(sc, truth_t, truth_f, r["states"]))
            counts = dict(r["detector"].tracking_counts())
            out["channel_retunes"] = counts["channel_retunes"]
            out["fold_replans"] = counts["fold_replans"]
            out["channel_shift_hz_at_end"] = list(r["detector"].channel_shift_hz())[0]
            out["wall_s"] = r["wall_s"]
    out["pulses_truth"] = len(truth_t)
    out["pulses_lost_to_feedback"] = len(out["hits_without_feedback"] - out["hits_with_feedback"])
    del out["hits_with_feedback"], out["hits_without_feedback"]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    ap.add_argument("--duration", type=float, default=600.0, help="seconds of the collar (600)")
    ap.add_argument("--samp-rate", type=float, default=50e3, help="samples/s (50e3)")
    ap.add_argument("--enr-db", type=float, default=20.0, help="pulse E/N0 (dB)")
    ap.add_argument("--fold-pulses", type=int, default=1, help="the detector's K (1)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cases", default="within,beyond", help="within, beyond or both")
    args = ap.parse_args()
    if args.duration <= SWITCH_S + 30.0:
        print(f"--duration: must be over {SWITCH_S + 30:g} s (the switch is at {SWITCH_S:g} s)",
              file=sys.stderr)
        return 2
    result = {"duration_s": args.duration, "samp_rate": args.samp_rate, "enr_db": args.enr_db,
              "fold_pulses": args.fold_pulses}
    shifts = {"within": 0.0, "beyond": 1500.0}
    for name in args.cases.split(","):
        if name not in shifts:
            print(f"--cases: unknown case {name!r} (within, beyond)", file=sys.stderr)
            return 2
        result[name] = run_case(shifts[name], args)
        if not args.json:
            print(name, json.dumps(result[name], indent=1))
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
