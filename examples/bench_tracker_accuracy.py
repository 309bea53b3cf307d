#!/usr/bin/env python3
"""Accuracy and consistency (NEES) of the tracker's formulations at the moment of localization.

Pulse-level simulation of the default scenario (sim/pulse_level.py with
data/scenarios/paper_sim.yaml: 5 random-walking tags in 1 km^2 of hilly
terrain with ITU knife-edge loss, P = 20 dBm, n = 3, sigma = 2 dB,
sigma_Q = 2 m, vehicle at 10 m/s gyrating at 40 deg/s), each seed with new
random start positions, tracks and noise. The vehicle flies the paper's
continuous task planner (Algorithm 1, line 8): straight at 10 m/s towards
the estimated position of the nearest tag not yet localized. For every tag
the error and the NEES (x - x_true)^T P^-1 (x - x_true) are taken the moment
det(cov_xy) first drops below 2e4 m^4.

Usage: bench_tracker_accuracy.py [--seeds 20] [--particles 5000]
           [--models pseudo_bearing_offset,rssi_exact,...] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

try:
    from gnuradio.gyrocopter.estimation import MultiTagTracker, TrackerConfig, nees
    from gnuradio.gyrocopter.sim.pulse_level import PulseLevelSimulator
    from gnuradio.gyrocopter.core.scenario import load_scenario
except ImportError:  # run from a source tree without an install
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
    from gyrocopter.estimation import MultiTagTracker, TrackerConfig, nees
    from gyrocopter.sim.pulse_level import PulseLevelSimulator
    from gyrocopter.core.scenario import load_scenario

from scipy import stats

# name -> TrackerConfig fields (beyond the shared ones)
VARIANTS = {
    "pseudo_bearing": {"model": "pseudo_bearing"},
    "pseudo_bearing_offset": {"model": "pseudo_bearing_offset"},
    "pseudo_bearing_offset_q0": {"model": "pseudo_bearing_offset", "offset_drift_db": 0.0},
    "pseudo_bearing_offset_q0.25": {"model": "pseudo_bearing_offset", "offset_drift_db": 0.25},
    "pseudo_bearing_offset_q1": {"model": "pseudo_bearing_offset", "offset_drift_db": 1.0},
    "pseudo_bearing_rolling": {"model": "pseudo_bearing_rolling", "m": 4},
    "pseudo_bearing_rolling_m2": {"model": "pseudo_bearing_rolling", "m": 2},
    "pseudo_bearing_disjoint": {"model": "pseudo_bearing_disjoint", "m": 4},
    "pseudo_bearing_disjoint_m2": {"model": "pseudo_bearing_disjoint", "m": 2},
    "rssi_exact": {"model": "rssi", "exact": True},
    # the simulator's own propagation (log-distance + knife-edge terrain + antenna) as the
    # likelihood mean: the paper's "exact model" ideal baseline (a terrain profile per
    # particle per pulse: about 14 ms per update of 10,000 particles)
    "rssi_terrain": {"model": "rssi", "exact": "terrain"},
    "rssi_wrong": {"model": "rssi", "rssi_power_dbm": 10.0, "rssi_pathloss_n": 2.0},
    "dual_antenna": {"model": "dual_antenna"},
}
DEFAULT_VARIANTS = ("pseudo_bearing", "pseudo_bearing_rolling", "pseudo_bearing_disjoint",
                    "rssi_exact", "rssi_wrong")


def nees_band(k, dof=2, level=0.95):
    """Band of the mean of k NEES values of a consistent estimator: chi2(k dof) / k."""
    lo, hi = stats.chi2.ppf([(1 - level) / 2, (1 + level) / 2], k * dof)
    return float(lo / k), float(hi / k)


def variant_kwargs(variant):
    """Tracker keywords of a variant: a VARIANTS name, optionally with overrides
    'name@key=value@key=value' (e.g. pseudo_bearing_offset@offset_drift_db=1.5)."""
    name, *overrides = variant.split("@")
    if name not in VARIANTS:
        raise ValueError(f"unknown variant {name!r}; choose from {sorted(VARIANTS)}")
    kwargs = dict(VARIANTS[name])
    for item in overrides:
        key, _, value = item.partition("=")
        kwargs[key] = float(value) if key != "m" else int(value)
    return kwargs


def exact_rssi_function(sim, scenario):
    """f(px, py, pulse) -> noise-free RSSI the simulator would produce from each particle
    (the simulator's own model, terrain included: PulseLevelSimulator.rssi_mean_function)."""
    return sim.rssi_mean_function()


def run_mission(scenario, variant, seed, n_particles, max_time_s, sim_cache):
    """One closed-loop mission; returns per-tag records at localization."""
    kwargs = variant_kwargs(variant)
    exact = kwargs.pop("exact", False)
    sc = scenario
    est = sc.estimator
    sigma_db = kwargs.pop("sigma_db", est.sigma_db)
    if exact:
        kwargs.update(rssi_power_dbm=sc.tags[0].power_dbm, rssi_pathloss_n=sc.tags[0].pathloss_n)
    else:
        kwargs.setdefault("rssi_power_dbm", est.power_dbm)
        kwargs.setdefault("rssi_pathloss_n", est.pathloss_n)
    area = sc.area.as_tuple()
    rng = np.random.default_rng([seed, 7])
    starts = np.column_stack([rng.uniform(area[0] + 50, area[1] - 50, len(sc.tags)),
                              rng.uniform(area[2] + 50, area[3] - 50, len(sc.tags))])
    sim = PulseLevelSimulator(sc, rng=np.random.default_rng([seed, 11]), track_seed=seed,
                              start_positions=starts, terrain=sim_cache.get("terrain"),
                              pattern=sim_cache.get("pattern"))
    if exact == "terrain":
        kwargs["rssi_mean_fn"] = exact_rssi_function(sim, sc)
    config = TrackerConfig(n_particles=n_particles, area=area, sigma_db=sigma_db,
                           sigma_q=est.sigma_q_m, localized_det=est.localized_det,
                           seed=seed, n_tags=len(sc.tags), **kwargs)
    tracker = MultiTagTracker(config)
    sim_cache.setdefault("terrain", sim.terrain)
    sim_cache.setdefault("pattern", sim.pattern)
    dual = kwargs.get("model") == "dual_antenna"
    v = sc.vehicle
    x, y, z, yaw = v.x, v.y, v.altitude_m, math.radians(v.yaw_deg)
    speed, yaw_rate = v.speed_m_s, math.radians(v.yaw_rate_deg_s)
    records = {}
    t = 0.0
    while t < max_time_s and len(records) < len(sc.tags):
        # paper Algorithm 1 (continuous): head for the nearest tag not yet localized
        targets = [e for e in tracker.estimates() if not e["localized"]]
        if targets:
            goal = min(targets, key=lambda e: math.hypot(e["x"] - x, e["y"] - y))
            gx, gy = goal["x"], goal["y"]
        else:
            gx, gy = 0.5 * (area[0] + area[1]), 0.5 * (area[2] + area[3])
        dist = math.hypot(gx - x, gy - y)
        vx, vy = (speed * (gx - x) / dist, speed * (gy - y) / dist) if dist > 1e-6 else (0.0, 0.0)
        pose = {"time": t, "x": x, "y": y, "z": z, "yaw": yaw, "vx": vx, "vy": vy, "vz": 0.0,
                "yaw_rate": yaw_rate}
        for p in sim.pulses(t, t + 1.0, pose):
            if dual:
                p["rssi_db"], p["rssi_omni_db"] = p["rssi_db"], p["rssi_omni_db"]
            e = tracker.process_pulse(p)
            if e is not None and e["localized"] and p["tag"] not in records:
                truth = (p["true_x"], p["true_y"])
                records[p["tag"]] = {"tag": p["tag"], "time": e["time"],
                                     "error_m": math.hypot(e["x"] - truth[0], e["y"] - truth[1]),
                                     "nees": nees(e, truth), "sd_m": e["det_cov"] ** 0.25}
        t += 1.0
        x, y = x + vx, y + vy
        yaw = (yaw + yaw_rate + math.pi) % (2 * math.pi) - math.pi
    return list(records.values()), len(sc.tags) - len(records), t


def summarise(records, n_missed, n_runs):
    err = np.array([r["error_m"] for r in records])
    ne = np.array([r["nees"] for r in records])
    tt = np.array([r["time"] for r in records])
    out = {"n_localized": int(err.size), "n_not_localized": int(n_missed), "runs": n_runs}
    if err.size:
        lo, hi = nees_band(err.size)
        out.update({
            "error_mean_m": float(err.mean()), "error_sd_m": float(err.std(ddof=1)) if err.size > 1 else 0.0,
            "error_median_m": float(np.median(err)),
            "claimed_sd_mean_m": float(np.mean([r["sd_m"] for r in records])),
            "nees_mean": float(ne.mean()), "nees_median": float(np.median(ne)),
            "nees_band95": [lo, hi], "nees_consistent": bool(lo <= ne.mean() <= hi),
            "time_to_localize_mean_s": float(tt.mean()),
        })
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="missions per variant (5 tags each)")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--particles", type=int, default=5000)
    ap.add_argument("--max-time", type=float, default=900.0, help="mission time limit (s)")
    ap.add_argument("--models", default=",".join(DEFAULT_VARIANTS),
                    help=f"comma-separated variants from {sorted(VARIANTS)}")
    ap.add_argument("--scenario", default="paper_sim")
    ap.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    args = ap.parse_args(argv)
    variants = [v for v in args.models.split(",") if v]
    for v in variants:
        try:
            variant_kwargs(v)
        except ValueError as exc:
            ap.error(f"--models: {exc}")
    scenario = load_scenario(args.scenario)
    try:
        from tqdm import tqdm
    except ImportError:  # progress bar is cosmetic
        def tqdm(it, **_):
            return it
    results = {}
    cache = {}
    t_start = time.perf_counter()
    for variant in variants:
        records, missed = [], 0
        for seed in tqdm(range(args.first_seed, args.first_seed + args.seeds), desc=variant,
                         file=sys.stderr):
            r, m, _ = run_mission(scenario, variant, seed, args.particles, args.max_time, cache)
            records += r
            missed += m
        results[variant] = summarise(records, missed, args.seeds)
        if not args.json:
            print(variant, json.dumps(results[variant]))
    out = {"scenario": scenario.name, "particles": args.particles, "seeds": args.seeds,
           "first_seed": args.first_seed, "wall_s": round(time.perf_counter() - t_start, 1),
           "results": results}
    ref = results.get("rssi_exact", {}).get("error_mean_m")
    for name, r in results.items():
        if ref and "error_mean_m" in r:
            r["error_vs_rssi_exact"] = r["error_mean_m"] / ref
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
