#!/usr/bin/env python3
"""Benchmark the closed-loop mission (issue 5 targets).

Runs the default mission (bundled paper scenario, continuous planner,
pseudo_bearing, default seed) at IQ level (GNU Radio flowgraph:
rf_simulator_source -> pulse_detector -> rssi_differencer -> tracker ->
planner -> vehicle_simulator on sample time) and at pulse level
(mission/pulse_engine.py), then ``--mc`` further pulse-level missions with
seeds 0..N-1 (tag start positions random per truth seed unless
``--fixed-start``) for the time/error statistics.

Realtime factor = simulated seconds / wall seconds of the whole run
(flowgraph construction included). Targets: IQ level >= 10x real time;
continuous planner localizes all 5 tags in a median time below 297 s with a
mean error below 16 m (the paper's GyroCopter row).

  .venv/bin/python examples/bench_mission.py --json

The last line of stdout is one JSON object: realtime_factor_iq,
realtime_factor_pulse, mission_time_s, mean_error_m, tags_localized (of the
IQ run; realtime_factor_iq is null if the IQ level cannot run), plus
mc_* statistics of the pulse-level runs.
"""
import argparse
import json
import sys
import time

import numpy as np


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--scenario", default="paper_sim", help="scenario file or bundled name")
    parser.add_argument("--planner", default="continuous", choices=("continuous", "discretized"))
    parser.add_argument("--method", default="pseudo_bearing")
    parser.add_argument("--seed", type=int, default=0, help="seed of the IQ and pulse runs")
    parser.add_argument("--orbit-radius", type=float, default=0.0,
                        help="continuous planner orbit radius (m; 0 = paper's straight approach)")
    parser.add_argument("--max-time", type=float, default=900.0, help="simulated seconds cap")
    parser.add_argument("--mc", type=int, default=20,
                        help="pulse-level missions (seeds 0..N-1) for time/error statistics")
    parser.add_argument("--fixed-start", action="store_true",
                        help="--mc runs start the tags where the scenario puts them (default: "
                             "uniformly random per truth seed, as in the paper's Monte Carlo)")
    parser.add_argument("--no-iq", action="store_true", help="skip the IQ-level run")
    parser.add_argument("--json", action="store_true", help="print the JSON summary last")
    args = parser.parse_args(argv)

    from gnuradio.gyrocopter.mission.pulse_engine import run_mission
    from gnuradio.gyrocopter.core.scenario import load_scenario
    from tqdm import tqdm

    scenario = load_scenario(args.scenario)
    common = dict(method=args.method, planner_mode=args.planner, max_time_s=args.max_time,
                  planner_kwargs={"orbit_radius_m": args.orbit_radius})
    out = {"realtime_factor_iq": None, "realtime_factor_pulse": None, "mission_time_s": None,
           "mean_error_m": None, "tags_localized": None}

    iq = None
    if not args.no_iq:
        try:
            from gnuradio.gyrocopter.mission.iq_engine import run_iq_mission
        except ImportError as exc:     # C++ pulse_detector not built
            print(f"IQ level unavailable: {exc}", file=sys.stderr)
        else:
            bar = tqdm(total=args.max_time, desc="IQ mission", unit="sim s", file=sys.stderr)

            def progress(t, total, n_loc):
                bar.set_postfix_str(f"{n_loc} localized", refresh=False)
                bar.update(min(t, total) - bar.n)
            wall0 = time.perf_counter()
            iq = run_iq_mission(scenario, seed=args.seed, progress=progress, **common)
            iq_wall = time.perf_counter() - wall0
            bar.close()
            out["realtime_factor_iq"] = iq.mission_time_s / iq_wall
            print(f"IQ level: {iq.tags_localized}/{len(iq.tags)} localized, mission "
                  f"{iq.mission_time_s:.1f} s in {iq_wall:.1f} s wall "
                  f"({out['realtime_factor_iq']:.1f}x real time)", file=sys.stderr)

    wall0 = time.perf_counter()
    pulse = run_mission(scenario, seed=args.seed, **common)
    pulse_wall = time.perf_counter() - wall0
    out["realtime_factor_pulse"] = pulse.mission_time_s / pulse_wall
    headline = iq if iq is not None else pulse
    out["headline_fidelity"] = "iq" if iq is not None else "pulse"
    out["mission_time_s"] = headline.mission_time_s
    out["mean_error_m"] = headline.mean_error_m
    out["tags_localized"] = headline.tags_localized
    out["pulse_mission_time_s"] = pulse.mission_time_s
    out["pulse_mean_error_m"] = pulse.mean_error_m

    if args.mc > 0:
        times, errors, nees, n_all = [], [], [], 0
        for s in tqdm(range(args.mc), desc="pulse-level Monte Carlo", file=sys.stderr):
            r = run_mission(scenario, seed=s, truth_seed=s, random_start=not args.fixed_start,
                            **common)
            n_all += r.all_localized
            times.append(r.time_all_localized_s if r.all_localized else float("inf"))
            errors += [t["error_m"] for t in r.tags if t["localized"]]
            nees += [t["nees"] for t in r.tags if t["localized"]]
        finite = [t for t in times if np.isfinite(t)]
        out.update({
            "mc_runs": args.mc, "mc_all_localized": n_all,
            "mc_median_time_s": float(np.median(times)) if n_all * 2 > args.mc else None,
            "mc_mean_time_s": float(np.mean(finite)) if finite else None,
            "mc_sd_time_s": float(np.std(finite)) if finite else None,
            "mc_mean_error_m": float(np.mean(errors)) if errors else None,
            "mc_sd_error_m": float(np.std(errors)) if errors else None,
            "mc_median_error_m": float(np.median(errors)) if errors else None,
            "mc_mean_nees": float(np.mean(nees)) if nees else None,
            "mc_random_start": not args.fixed_start, "orbit_radius_m": args.orbit_radius,
            "targets": {"realtime_factor_iq_min": 10.0, "median_time_s_max": 297.0,
                        "mean_error_m_max": 16.0},
        })
    for k, v in out.items():
        if k != "targets":
            print(f"{k}: {v}")
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
