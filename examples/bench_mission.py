#!/usr/bin/env python3
"""Benchmark the closed-loop mission (issue 5 targets).

Runs the default mission (bundled paper scenario, continuous planner,
pseudo_bearing) on ``--iq-seeds`` seeds (default 5) at IQ level (GNU Radio flowgraph:
rf_simulator_source -> pulse_detector -> rssi_differencer -> tracker ->
planner -> vehicle_simulator on sample time) and at pulse level
(mission/pulse_engine.py) on the same seeds, then ``--mc`` further pulse-level missions with
seeds 0..N-1 (tag start positions random per truth seed unless
``--fixed-start``) for the time/error statistics.

Realtime factor = simulated seconds / wall seconds of the whole run
(flowgraph construction included). Targets: IQ level >= 10x real time;
continuous planner localizes all 5 tags in a median time below 297 s with a
mean error below 16 m (the paper's GyroCopter row).

  .venv/bin/python examples/bench_mission.py --json

The last line of stdout is one JSON object: realtime_factor_iq,
realtime_factor_pulse, mission_time_s, mean_error_m, tags_localized (of the
first IQ run; realtime_factor_iq, over all IQ runs, is null if the IQ level
cannot run), iq_seeds, iq_mean_time_s, iq_mean_error_m (mean over the IQ
runs; a run that did not localize every tag counts at the cap) beside
pulse_mean_time_s_same_seeds and pulse_mean_error_m_same_seeds, plus mc_*
statistics of the pulse-level runs.

``--weak-tags N`` runs only the weak-tag scenario (issue 16) at IQ level on
seeds 0..N-1 without and with K = 4 folding (one gyration apart unless
``--weak-fold-period tag``) and reports weak_tag_* keys: per K the mean time
to first detection (when heard; ``..._of_first_pulse_s``: when that pulse
came), mission time and error, and beside them the tour bound
(weak_tag_tour_bound_s: the shortest flight within the farthest localization
distance of any run from every tag), the time above it (its ratio K = 4 /
K = 1: the target, <= 0.7 at no worse an error) and the ratios against
K = 1. K = 4's lanes come from its fold's reach (weak_tag_spacing).

``--many-tags N`` runs only an N-tag variant of the scenario at IQ level
(the tags' carriers spread over the receiver's band, their start positions
random from the seed; e.g. ``--many-tags 50 --particles 10000 --max-time
600``, several minutes) and reports many_tags_* keys: tags localized, time
and mean error, wall time, and the process's resident memory (RSS) after the
first 10 s of the mission and at its end (growth = end - first).

``--survey`` runs only the survey benchmark (issue 22): on ``--survey-seeds``
seeds (default 3) of ``--survey-scenario`` (default survey_petals, 480 s batteries), the
pulse-level survey (mission/survey.py: sorties of ``--flight-time`` s with
``--reserve`` s left on landing and ``--swap`` s swaps) beside the same
mission in one endless flight, and reports survey_completion_rate,
survey_flights_mean, survey_flight_time_s (airborne, all flights, mean over
the seeds), survey_min_reserve_s (the least left on any landing),
survey_error_mean_m, single_mission_time_s, single_error_mean_m and their
ratio survey_airborne_ratio (issue targets: 1.0, -, <= 1.3 x single, >=
the reserve, <= single + 3 m), survey_localized_per_flight (tags localized
in flight 1, 2, ..., mean over the seeds) and
survey_later_flights_localizing_mean (flights after the first that localized
a tag); the planner's sortie choice is on (``--no-sortie-choice``: off).
"""
import argparse
import json
import sys
import time

import numpy as np


def survey_benchmark(scenario, seeds, flight_time_s, reserve_s, swap_s, particles,
                     sortie_choice=False):
    """The survey keys (module docstring) over seeds 0..seeds-1, pulse level."""
    from gnuradio.gyrocopter.mission.pulse_engine import run_mission
    from gnuradio.gyrocopter.mission.survey import run_survey
    import numpy as np
    overrides = {"n_particles": int(particles)}
    rows = []
    for seed in range(int(seeds)):
        single = run_mission(scenario, seed=seed, max_time_s=20000.0, tracker_overrides=overrides)
        result, s = run_survey(scenario, flight_time_s, reserve_s=reserve_s, swap_s=swap_s,
                               seed=seed, tracker_overrides=overrides,
                               planner_kwargs={"sortie_choice": bool(sortie_choice)})
        landings = [f["reserve_left_s"] for f in s["flights"][:-1]] or [s["flights"][-1]["reserve_left_s"]]
        rows.append({"seed": seed, "complete": bool(s["all_localized"]), "flights": s["n_flights"],
                     "airborne_s": s["airborne_s"], "min_reserve_s": min(landings),
                     "error_m": result.mean_error_m, "single_s": single.mission_time_s,
                     "single_error_m": single.mean_error_m,
                     "single_complete": bool(single.all_localized),
                     "tag_flight": s["tag_flight"],
                     "localized_per_flight": [f["n_localized"] for f in s["flights"]]})
    mean = lambda key: float(np.mean([r[key] for r in rows if r[key] is not None]))  # noqa: E731
    out = {"survey_scenario": scenario.name, "survey_seeds": int(seeds),
           "survey_flight_time_budget_s": flight_time_s, "survey_reserve_s": reserve_s,
           "survey_swap_s": swap_s, "survey_particles": int(particles),
           "survey_completion_rate": float(np.mean([r["complete"] for r in rows])),
           "survey_flights_mean": mean("flights"), "survey_flight_time_s": mean("airborne_s"),
           "survey_min_reserve_s": float(min(r["min_reserve_s"] for r in rows)),
           "survey_error_mean_m": mean("error_m"), "single_mission_time_s": mean("single_s"),
           "single_error_mean_m": mean("single_error_m"),
           "single_completion_rate": float(np.mean([r["single_complete"] for r in rows]))}
    out["survey_airborne_ratio"] = out["survey_flight_time_s"] / out["single_mission_time_s"]
    out["single_over_flight_time"] = out["single_mission_time_s"] / flight_time_s
    # tags localized in flight k (1, 2, ...), mean over the seeds (a survey that ended
    # sooner counts 0), and how many flights after the first localized any
    longest = max(len(r["localized_per_flight"]) for r in rows)
    per = np.array([r["localized_per_flight"] + [0] * (longest - len(r["localized_per_flight"]))
                    for r in rows], float)
    out["survey_localized_per_flight"] = [float(v) for v in per.mean(axis=0)]
    out["survey_later_flights_localizing_mean"] = float(np.mean((per[:, 1:] > 0).sum(axis=1)))
    out["survey_sortie_choice"] = bool(sortie_choice)
    out["survey_runs"] = rows
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--scenario", default="paper_sim", help="scenario file or bundled name")
    parser.add_argument("--planner", default="informative",
                        choices=("continuous", "discretized", "informative"),
                        help="planner (default informative, the measured best; continuous: "
                             "the paper's Algorithm 1)")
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
    parser.add_argument("--no-iq", action="store_true", help="skip the IQ-level runs")
    parser.add_argument("--iq-seeds", type=int, default=5, metavar="N",
                        help="IQ-level missions on seeds SEED .. SEED+N-1 (the first is the "
                             "headline run), each also run at pulse level on the same seed")
    parser.add_argument("--many-tags", type=int, default=0, metavar="N",
                        help="run only an N-tag variant of the scenario at IQ level (see above)")
    parser.add_argument("--particles", type=int, default=None,
                        help="particles per tag (default: the tracker's)")
    parser.add_argument("--weak-tags", type=int, default=0, metavar="SEEDS",
                        help="run only the weak-tag scenario (weak_tags.yaml) at IQ level on "
                             "SEEDS seeds without and with K = 4 folding (docs/detector.md)")
    parser.add_argument("--weak-spacing", type=float, default=0.0,
                        help="search lane spacing (m) of the weak-tag runs; 0 (default): twice "
                             "the range at which the detector mode windows a pulse through the "
                             "antenna's median gain (weak_tag_spacing, docs/planner.md)")
    parser.add_argument("--weak-silent-timeout", type=float, default=30.0,
                        help="planner silent_timeout_s of the weak-tag runs (s; 0 = off; "
                             "docs/planner.md \"Silent targets\")")
    parser.add_argument("--weak-fold-period", choices=("gyration", "tag"), default="gyration",
                        help="weak-tag K = 4 runs: fold pulses one gyration apart (default: the "
                             "whole number of tag periods nearest 360 / yaw rate, where each "
                             "meets the antenna at one angle) or one tag period apart "
                             "(docs/detector.md \"Folding one gyration apart\")")
    parser.add_argument("--weak-scale", type=float, default=1.0, metavar="S",
                        help="weak-tag runs: the area and the tags' positions scaled by S >= 1 "
                             "(2: 6 km x 6 km, where the search rather than the tour of the tags "
                             "is the mission; give --max-time to match)")
    parser.add_argument("--weak-any-target", action="store_true",
                        help="weak-tag runs: any heard tag is a target (default: only once its "
                             "belief's sd is under half the lane spacing, planner target_max_sd_m)")
    parser.add_argument("--survey", action="store_true",
                        help="run only the survey benchmark (sorties with battery swaps)")
    parser.add_argument("--survey-seeds", type=int, default=3, metavar="N")
    parser.add_argument("--survey-scenario", default="survey_petals")
    parser.add_argument("--flight-time", type=float, default=480.0, metavar="S",
                        help="survey: hover seconds of one battery (default 480; one flight "
                             "over survey_petals needs 3.1-3.2 x that on seeds 0-2)")
    parser.add_argument("--reserve", type=float, default=30.0, metavar="S")
    parser.add_argument("--swap", type=float, default=60.0, metavar="S")
    parser.add_argument("--no-sortie-choice", dest="sortie_choice", action="store_false",
                        help="survey: without the planner's sortie_choice (on by default: "
                             "survey_petals 0.96 x the single flight's airborne time with it, "
                             "0.99 x without; docs/planner.md \"Endurance\")")
    parser.add_argument("--json", action="store_true", help="print the JSON summary last")
    args = parser.parse_args(argv)

    from gnuradio.gyrocopter.mission.pulse_engine import run_mission
    from gnuradio.gyrocopter.core.scenario import load_scenario
    from tqdm import tqdm

    scenario = load_scenario(args.scenario)
    common = dict(method=args.method, planner_mode=args.planner, max_time_s=args.max_time,
                  planner_kwargs={"orbit_radius_m": args.orbit_radius})
    if args.particles is not None:
        common["tracker_overrides"] = {"n_particles": args.particles}
    if args.survey:
        out = survey_benchmark(load_scenario(args.survey_scenario), args.survey_seeds,
                               args.flight_time, args.reserve, args.swap,
                               args.particles or 2000, args.sortie_choice)
        for k, v in out.items():
            print(f"{k}: {v}")
        if args.json:
            print(json.dumps(out))
        return 0
    if args.weak_tags:
        out = weak_tags(args.weak_tags, args.max_time, args.weak_spacing, args.method,
                        args.planner, args.particles, args.weak_silent_timeout,
                        not args.weak_any_target, args.weak_fold_period, args.weak_scale)
        for k, v in out.items():
            print(f"{k}: {v}")
        if args.json:
            print(json.dumps(out))
        return 0
    if args.many_tags:
        out = many_tags(scenario, args.many_tags, args.seed, common)
        for k, v in out.items():
            print(f"{k}: {v}")
        if args.json:
            print(json.dumps(out))
        return 0
    out = {"realtime_factor_iq": None, "realtime_factor_pulse": None, "mission_time_s": None,
           "mean_error_m": None, "tags_localized": None}

    iq = None
    iq_runs = []
    if not args.no_iq and args.iq_seeds > 0:
        try:
            from gnuradio.gyrocopter.mission import iq_engine  # noqa: F401 (can it run?)
        except ImportError as exc:     # C++ pulse_detector not built
            print(f"IQ level unavailable: {exc}", file=sys.stderr)
        else:
            iq_sim_s = iq_wall = 0.0
            for seed in range(args.seed, args.seed + args.iq_seeds):
                r, wall = iq_mission_with_bar(scenario, seed, common, f"IQ mission seed {seed}")
                iq_sim_s += r.mission_time_s
                iq_wall += wall
                iq_runs.append(r)
                print(f"IQ level seed {seed}: {r.tags_localized}/{len(r.tags)} localized, "
                      f"mission {r.mission_time_s:.1f} s in {wall:.1f} s wall "
                      f"({r.mission_time_s / wall:.1f}x real time)", file=sys.stderr)
            iq = iq_runs[0]
            # simulated over wall seconds of all the IQ runs (flowgraph construction included)
            out["realtime_factor_iq"] = iq_sim_s / iq_wall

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
    if iq_runs:
        # the same seeds at pulse level: what the IQ chain (detector, differencer,
        # lockstep) changes against the pulse-level simulator
        same = [pulse] + [run_mission(scenario, seed=r.seed, **common) for r in iq_runs[1:]]
        out.update(iq_seeds=[int(r.seed) for r in iq_runs],
                   iq_mean_time_s=mean_mission_time(iq_runs),
                   iq_mean_error_m=mean_tag_error(iq_runs),
                   iq_tags_localized=[int(r.tags_localized) for r in iq_runs],
                   pulse_mean_time_s_same_seeds=mean_mission_time(same),
                   pulse_mean_error_m_same_seeds=mean_tag_error(same),
                   pulse_tags_localized_same_seeds=[int(r.tags_localized) for r in same])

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


def iq_mission_with_bar(scenario, seed, common, desc, note=None):
    """(MissionResult, wall seconds) of one IQ-level mission, with a tqdm bar in
    simulated seconds whose postfix is ``note(t, n_localized)`` (default: the
    tags localized)."""
    from gnuradio.gyrocopter.mission.iq_engine import run_iq_mission
    from tqdm import tqdm
    bar = tqdm(total=common["max_time_s"], desc=desc, unit="sim s", file=sys.stderr)

    def progress(t, total, n_loc):
        bar.set_postfix_str(note(t, n_loc) if note else f"{n_loc} localized", refresh=False)
        bar.update(min(t, total) - bar.n)
    wall0 = time.perf_counter()
    r = run_iq_mission(scenario, seed=seed, progress=progress, **common)
    wall = time.perf_counter() - wall0
    bar.close()
    return r, wall


def mission_time(result):
    """The time a mission localized every tag, or its end (the time cap) if it did
    not, so incomplete runs cannot hide."""
    t_all = result.time_all_localized_s
    return float(result.mission_time_s if t_all is None else t_all)


def mean_mission_time(results):
    """Mean over missions of ``mission_time``."""
    return float(np.mean([mission_time(r) for r in results]))


def mean_tag_error(results):
    """Mean error (m) at the localization instant over every localized tag of the
    missions (None if none was)."""
    errors = [t["error_m"] for r in results for t in r.tags if t["localized"]]
    return float(np.mean(errors)) if errors else None


def weak_tag_spacing(scenario, fold_pulses, pd=0.9, fold_period=None):
    """Lane spacing (m) for a detector mode (docs/planner.md "Search spacing"):
    twice the range at which a pulse through the antenna's median gain over
    the circle is windowed with probability pd (analysis/detection_theory.py:
    the detector's own thresholds and search, the windower's noise_p level,
    the scenario's link budget); the lanes of the lawnmower follow from it.
    Folded one gyration apart (``fold_period`` "gyration") a fold's pulses
    meet the antenna at one angle, so the range is the fold's own reach: the
    E/N0 at which the fold emits its pulses with probability pd, without the
    windower's gate on each constituent (at boresight 1.4x K = 1's range on
    the weak_tags link budget, where the windowed range is 1.24x)."""
    from gnuradio.gyrocopter import pulse_detector
    from gnuradio.gyrocopter.analysis import detection_theory as theory
    from gnuradio.gyrocopter.core.antenna import AntennaPattern
    from gnuradio.gyrocopter.estimation.windows import DEFAULT_MAX_NOISE_P
    from gnuradio.gyrocopter.mission.setup import detector_fold_kwargs
    rx = scenario.receiver
    width = max(t.pulse_width_s for t in scenario.tags)
    fold = detector_fold_kwargs(scenario, fold_pulses)
    det = pulse_detector(rx.samp_rate, rx.center_freq, list(scenario.tag_freqs), pulse_width=width,
                         **fold)
    if fold_pulses == 1:
        need = theory.windowed_en0_db(pd, 1, 10 ** (det.threshold_db() / 10))
    elif fold_period == "gyration":
        need = theory.windowed_en0_db(pd, fold_pulses, 10 ** (det.fold_threshold_db() / 10))
    else:
        _, w, dc = det.fold_search_size()
        if dc:
            raise ValueError("weak_tag_spacing: a drift search over cells is not modelled")
        span_t = 2.0 * w * det.hop_seconds() / width
        need = theory.windowed_en0_db(pd, fold_pulses, 10 ** (det.fold_threshold_db() / 10),
                                      DEFAULT_MAX_NOISE_P, span_t, 0.0)
    gains = AntennaPattern.load(scenario.antenna.pattern).gain_db(
        np.linspace(0.0, 2.0 * np.pi, 3600, endpoint=False))
    weakest = min(scenario.tags, key=lambda t: t.power_dbm)
    r = theory.detection_range_m(need, weakest.power_dbm, weakest.pathloss_n, weakest.ref_distance_m,
                                 rx.sensitivity_for(width), rx.detection_snr_db,
                                 float(np.median(gains)))
    return 2.0 * r


def weak_tags(n_seeds, max_time_s, spacing_m, method, planner_mode, particles,
              silent_timeout_s=30.0, broad_targets_searched=True, fold_period="gyration",
              scale=1.0):
    """The weak-tag scenario at IQ level, seeds 0 .. n_seeds - 1, K = 1 and K = 4
    on the same seeds (issue 16): mean time to first detection (over the tags,
    a tag never heard counted at the cap), mission time (the time all tags are
    localized; a run that hits the cap counts at the cap) and the mean error
    at localization of the tags localized. K = 4 folds pulses one gyration
    apart unless ``fold_period`` is "tag". Beside them the tour bound: a
    mission that localizes each tag from no farther than the farthest any of
    these runs did is no shorter than the flight within that distance of
    every tag, at cruise speed
    (planning.informative.tour_lower_bound_m; docs/detector.md)."""
    from gnuradio.gyrocopter.analysis.detection_theory import gyration_fold_period_s
    from gnuradio.gyrocopter.mission.iq_engine import build_mission
    from gnuradio.gyrocopter.mission.setup import tags_period_s
    from gnuradio.gyrocopter.core.scenario import load_scenario
    from gnuradio.gyrocopter.planning.informative import tour_lower_bound_m
    scenario = scaled_area(load_scenario("weak_tags"), scale)
    tag_period = tags_period_s(scenario)
    if fold_period == "gyration":
        period_k4, slip = gyration_fold_period_s(tag_period, scenario.vehicle.yaw_rate_deg_s)
    else:
        period_k4, slip = tag_period, None
    out = {"weak_tag_seeds": n_seeds, "weak_tag_max_time_s": max_time_s,
           "weak_tag_silent_timeout_s": silent_timeout_s,
           "weak_tag_target_max_sd": "spacing / 2" if broad_targets_searched else None,
           "weak_tag_fold_period_s_k4": period_k4, "weak_tag_fold_slip_deg_k4": slip,
           "weak_tag_area_scale": scale,
           "weak_tag_runs": []}
    starts = {}
    fold_totals = {}
    for K in (1, 4):
        spacing = spacing_m if spacing_m > 0 else weak_tag_spacing(
            scenario, K, fold_period=fold_period if K > 1 else None)
        out[f"weak_tag_search_spacing_m_k{K}"] = spacing
        planner_kwargs = {"search_spacing_m": spacing}
        if silent_timeout_s:
            planner_kwargs["silent_timeout_s"] = silent_timeout_s
        if broad_targets_searched:
            planner_kwargs["target_max_sd_m"] = spacing / 2.0
        first, came_first, mission, errors = [], [], [], []
        for seed in range(n_seeds):
            wall0 = time.perf_counter()
            m = build_mission(scenario, method=method, planner_mode=planner_mode, seed=seed,
                              max_time_s=max_time_s, fold_pulses=K,
                              fold_period_s=period_k4 if K > 1 else None,
                              planner_kwargs=planner_kwargs,
                              tracker_overrides={"n_particles": particles} if particles else None)
            r = m.run()
            if K > 1:
                # the detector's fold counters (docs/detector.md "Held folds")
                for name, v in dict(m.parts["detector"].fold_counts()).items():
                    fold_totals[name] = fold_totals.get(name, 0) + int(v)
            # when the first pulse of each tag was heard (a fold's, up to K - 1
            # fold periods after the pulse itself: its time is first_pulse_s)
            heard = [min(ts) if ts else max_time_s for ts in m.log.received_times]
            came = [min(ts) if ts else max_time_s for ts in m.log.detected_times]
            run = {"K": K, "seed": seed, "first_detection_s": float(np.mean(heard)),
                   "first_pulse_s": float(np.mean(came)),
                   "mission_time_s": mission_time(r),
                   "tags_localized": r.tags_localized, "pulses": [len(ts) for ts in m.log.detected_times],
                   "errors_m": [t["error_m"] for t in r.tags if t["localized"]],
                   "localization_distance_m": localization_distances(m.log, r),
                   "wall_s": time.perf_counter() - wall0}
            starts[seed] = (m.log.path["x"][0], m.log.path["y"][0]), m.log.truth.tag_positions(0.0)[:, :2]
            out["weak_tag_runs"].append(run)
            first.append(run["first_detection_s"])
            came_first.append(run["first_pulse_s"])
            mission.append(run["mission_time_s"])
            errors += run["errors_m"]
            print(f"weak tags K={K} seed {seed}: first detection {run['first_detection_s']:.0f} s "
                  f"(its pulse {run['first_pulse_s']:.0f} s), "
                  f"mission {run['mission_time_s']:.0f} s, {r.tags_localized} localized, "
                  f"pulses {run['pulses']}, wall {run['wall_s']:.0f} s", file=sys.stderr, flush=True)
        out[f"weak_tag_time_to_first_detection_s_k{K}"] = float(np.mean(first))
        out[f"weak_tag_time_of_first_pulse_s_k{K}"] = float(np.mean(came_first))
        out[f"weak_tag_mission_time_s_k{K}"] = float(np.mean(mission))
        out[f"weak_tag_mean_error_m_k{K}"] = float(np.mean(errors)) if errors else None
    # constituents of the K = 4 folds lost to the per-tag time order, over those
    # the folds emitted and lost (docs/detector.md "Held folds"); the other
    # reasons a constituent is not emitted are in weak_tag_fold_counts_k4
    dropped = fold_totals.get("constituents_dropped_out_of_order", 0)
    emitted = fold_totals.get("fold_pulses", 0)
    out["weak_tag_fold_counts_k4"] = fold_totals
    out["fold_constituents_dropped_fraction"] = (dropped / (dropped + emitted)
                                                 if dropped + emitted else None)
    # the tour bound at the farthest any run localized a tag from (the smallest bound)
    radius = max((d for run in out["weak_tag_runs"] for d in run["localization_distance_m"]),
                 default=0.0)
    speed = scenario.vehicle.speed_m_s
    bounds = [tour_lower_bound_m(start, tags, radius) / speed for start, tags in starts.values()]
    k1, k4 = out["weak_tag_mission_time_s_k1"], out["weak_tag_mission_time_s_k4"]
    bound = float(np.mean(bounds))
    # the time each mode spends above the tour bound (the part of the mission
    # a detector can shorten: the tour itself it cannot); None when K = 1 is
    # not above it (runs at a cap shorter than the tour)
    above = (k4 - bound) / (k1 - bound) if k1 > bound else None
    out.update(weak_tag_tour_bound_radius_m=radius, weak_tag_tour_bound_s=bound,
               weak_tag_mission_time_ratio_k4_k1=k4 / k1,
               weak_tag_mission_time_ratio_bound=bound / k1,
               weak_tag_time_above_bound_s_k1=k1 - bound, weak_tag_time_above_bound_s_k4=k4 - bound,
               weak_tag_time_above_bound_ratio_k4_k1=above)
    e1, e4 = out["weak_tag_mean_error_m_k1"], out["weak_tag_mean_error_m_k4"]
    out["targets"] = {"weak_tag_time_above_bound_ratio_k4_k1_max": 0.7,
                      "weak_tag_mean_error_no_worse": True,
                      "met": bool(above is not None and above <= 0.7 and e1 is not None
                                  and e4 is not None and e4 <= e1)}
    return out


def scaled_area(scenario, scale):
    """The scenario with its search area and its tags' positions scaled by
    ``scale`` (>= 1) about the ENU origin; the vehicle starts where it did."""
    import dataclasses
    if not (np.isfinite(scale) and scale >= 1.0):
        raise ValueError(f"--weak-scale must be a number >= 1, got {scale!r}")
    if scale == 1.0:
        return scenario
    a = scenario.area
    area = dataclasses.replace(a, xmin=a.xmin * scale, xmax=a.xmax * scale,
                               ymin=a.ymin * scale, ymax=a.ymax * scale)
    tags = [dataclasses.replace(t, x=t.x * scale, y=t.y * scale) for t in scenario.tags]
    return scenario.replace(area=area, tags=tags, name=f"{scenario.name}_x{scale:g}")


def localization_distances(log, result):
    """Per localized tag, the vehicle's distance (m) from the tag's true position
    at the moment it was localized (the path is kept at 1 Hz: the nearest sample)."""
    t = np.asarray(log.path["time"])
    out = []
    for i, tag in enumerate(result.tags):
        if not tag["localized"] or t.size == 0:
            continue
        when = tag["time_to_localize_s"]
        j = int(np.clip(np.searchsorted(t, when), 0, t.size - 1))
        truth = log.truth.tag_positions(when)[i, :2]
        out.append(float(np.hypot(log.path["x"][j] - truth[0], log.path["y"][j] - truth[1])))
    return out


def rss_mb():
    """Resident memory of this process (MB), from /proc (None elsewhere)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None


def many_tag_variant(scenario, n_tags, band_fraction=0.88):
    """The scenario with ``n_tags`` copies of its first tag: carriers evenly over
    ``band_fraction`` of the receiver band, start positions left to the
    simulator's random placement (from the truth seed)."""
    import dataclasses
    rx = scenario.receiver
    span = band_fraction * rx.samp_rate
    step = span / n_tags
    tags = [dataclasses.replace(scenario.tags[0], name=f"tag{i}", x=None, y=None,
                                freq_hz=rx.center_freq - span / 2 + (i + 0.5) * step,
                                freq_offset_hz=0.0)
            for i in range(n_tags)]
    return scenario.replace(tags=tags, name=f"{scenario.name}_{n_tags}tags")


def many_tags(scenario, n_tags, seed, common):
    sc = many_tag_variant(scenario, n_tags)
    rss = {"first": None, "max": rss_mb()}

    def note(t, n_loc):
        now = rss_mb()
        rss["max"] = max(rss["max"] or 0.0, now or 0.0)
        if t >= 10.0 and rss["first"] is None:
            rss["first"] = now
        return f"{n_loc}/{n_tags} localized, {now:.0f} MB"
    r, wall = iq_mission_with_bar(sc, seed, common, f"IQ mission, {n_tags} tags", note)
    end = rss_mb()
    return {"many_tags": n_tags, "many_tags_seed": seed,
            "many_tags_particles": r.settings["tracker"]["n_particles"],
            "many_tags_localized": r.tags_localized,
            "many_tags_time_all_localized_s": r.time_all_localized_s,
            "many_tags_mission_time_s": r.mission_time_s,
            "many_tags_mean_error_m": r.mean_error_m,
            "many_tags_wall_s": wall, "many_tags_realtime_factor": r.mission_time_s / wall,
            "many_tags_rss_first_10s_mb": rss["first"], "many_tags_rss_end_mb": end,
            "many_tags_rss_max_mb": rss["max"],
            "many_tags_rss_growth_mb": (end - rss["first"]) if rss["first"] and end else None}


if __name__ == "__main__":
    sys.exit(main())
