"""Fly a survey in simulation: sorties with battery swaps until every tag is localized.

Each sortie flies on one battery (--flight-time S of hover; forward flight
and the gyration drain it faster, sim.vehicle.Battery); the planner keeps
enough to fly home at cruise speed with --reserve S left, flies home when
that is reached, and the battery is swapped at home (--swap S) before the
next sortie, which continues with everything the tracker and the planner
knew (mission/survey.py). Ends when every tag is localized, after
--max-flights sorties, or at --max-time. Prints one tag table for the
survey with the flight in which each tag was localized, and writes
DIR/survey.json (DIR: -o, default out/survey-<UTC time>/).

--fidelity iq flies each sortie as an IQ-level mission (the GNU Radio chain on
simulated IQ, mission/iq_engine.py) with its own flight record, DIR/flight-1/,
DIR/flight-2/, ... (SigMF, the simulated vehicle's tlog, pulses, estimates,
checkpoints, mission.json; docs/field.md "Flight record"); each sortie after the
first resumes the previous one's record across the swap (mission/survey.py
``run_iq_survey``), and `gyrocopter replay DIR` replays them in order.

  gyrocopter survey paper_sim --flight-time 300 --reserve 60 --json
  gyrocopter survey survey_petals --flight-time 480 --reserve 30 --swap 60 --sortie-choice
  gyrocopter survey two_tags.yaml --flight-time 220 --reserve 20 --swap 30 --fidelity iq
"""
from __future__ import annotations

import json
import os
import sys

from . import options


def add_arguments(parser):
    parser.add_argument("scenario", nargs="?", default="paper_sim", metavar="SCENARIO",
                        help="scenario YAML file or bundled name (default paper_sim)")
    parser.add_argument("--flight-time", type=options.positive, required=True, metavar="S",
                        help="flight time of one battery in hover (s)")
    parser.add_argument("--reserve", type=options.non_negative, default=60.0, metavar="S",
                        help="flight time to land with, after the flight home (s, default 60)")
    parser.add_argument("--swap", type=options.non_negative, default=120.0, metavar="S",
                        help="time on the ground for a battery swap (s, default 120)")
    parser.add_argument("--max-flights", type=options.integer(1, 100), default=10, metavar="N",
                        help="give up after this many sorties (default 10)")
    parser.add_argument("--max-time", type=options.positive, default=20000.0, metavar="S",
                        help="give up after this much simulated time, swaps included (s)")
    parser.add_argument("--planner", choices=("continuous", "discretized", "informative"),
                        default=None,
                        help="planner (default: the scenario's, else informative; the "
                             "survey across batteries is measured with continuous, "
                             "docs/planner.md \"Endurance\")")
    parser.add_argument("--sortie-choice", action="store_true",
                        help="each sortie works only on the tags it can reach, localize and "
                             "come back from, else all on the one it does quickest (for "
                             "short batteries, docs/planner.md \"Endurance\")")
    parser.add_argument("--seed", type=options.seed, default=0, help="seed (default 0)")
    parser.add_argument("--particles", type=options.particles, default=None,
                        help="particles per tag (default: the tracker's)")
    parser.add_argument("--fidelity", choices=("pulse", "iq"), default="pulse",
                        help="pulse (default) or iq: each sortie an IQ-level mission with "
                             "its flight record DIR/flight-N/")
    parser.add_argument("--track-after-localized", action="store_true",
                        help="iq: keep updating localized tags with every window (as a "
                             "replay does); default: only windows heard near the estimate")
    options.add_output(parser, "out/survey-<UTC time>/")
    parser.add_argument("--force", action="store_true", help="overwrite DIR/survey.json")
    options.add_quiet_json(parser)


def run(args) -> int:
    from ..core.files import atomic_write, refuse_overwrite
    from ..core.jsonutil import to_jsonable
    from ..core.scenario import load_scenario
    from ..mission.result import format_tag_flights, format_tag_table
    from ..mission.survey import run_survey

    scenario = load_scenario(args.scenario)
    directory = args.output or options.default_output_dir("survey")
    path = os.path.join(directory, "survey.json")
    refuse_overwrite(path, args.force, "--force", what="a survey")
    if args.fidelity == "iq":
        from ..recordings.flight_record import SORTIE_FOLDER
        refuse_overwrite(os.path.join(directory, SORTIE_FOLDER.format(1)), args.force, "--force",
                         what="a survey's flight record")
    elif args.track_after_localized:
        raise ValueError("--track-after-localized: only with --fidelity iq")
    os.makedirs(directory, exist_ok=True)
    overrides = {"n_particles": args.particles} if args.particles else None
    planner_kwargs = {"sortie_choice": True} if args.sortie_choice else None
    if args.fidelity == "iq":
        d, survey = _iq_survey(args, scenario, directory, overrides, planner_kwargs)
    else:
        result, survey = run_survey(scenario, args.flight_time, reserve_s=args.reserve,
                                    swap_s=args.swap, max_flights=args.max_flights,
                                    max_time_s=args.max_time, seed=args.seed,
                                    planner_mode=args.planner, tracker_overrides=overrides,
                                    planner_kwargs=planner_kwargs)
        d = result.to_dict()
        d["survey"] = survey
        for rec, flight in zip(d["results"], survey["tag_flight"]):
            rec["flight"] = flight
    with atomic_write(path, "w") as f:
        json.dump(to_jsonable(d), f, indent=1)
    if not args.quiet:
        print(format_tag_table(d["results"], title=f"{d['scenario']}: survey, "
                               f"{survey['n_flights']} flights of {args.flight_time:g} s"))
        print(format_tag_flights(d["results"]))
        for fl in survey["flights"]:
            print(f"flight {fl['flight']}: {fl['airborne_s']:.0f} s airborne, "
                  f"{fl['reserve_left_s']:.0f} s left on landing, "
                  f"{fl['n_localized']} localized")
        print(f"wrote {path}")
    if args.json:
        print(json.dumps(to_jsonable({
            "all_localized": survey["all_localized"], "n_flights": survey["n_flights"],
            "airborne_s": survey["airborne_s"], "min_reserve_left_s": survey["min_reserve_left_s"],
            "mean_error_m": d["mean_error_m"], "tag_flight": survey["tag_flight"],
            "localized_per_flight": [f["n_localized"] for f in survey["flights"]],
            "file": path, **({"records": [f["record"] for f in survey["flights"]]}
                             if args.fidelity == "iq" else {})})))
    return 0


def _iq_survey(args, scenario, directory, overrides, planner_kwargs):
    """The IQ-level survey: one flight record per sortie (mission.survey.run_iq_survey),
    each with its mission.json; returns (survey.json's dict, survey dict)."""
    from ..core.files import atomic_write
    from ..mission.survey import run_iq_survey, survey_mean_error_m, survey_tag_records

    results, survey = run_iq_survey(
        scenario, args.flight_time, directory, reserve_s=args.reserve, swap_s=args.swap,
        max_flights=args.max_flights, max_time_s=args.max_time, seed=args.seed,
        planner_mode=args.planner, tracker_overrides=overrides, planner_kwargs=planner_kwargs,
        track_after_localized=args.track_after_localized,
        record_options={"record_datatype": "ci16_le", "record_force": args.force})
    for result, flight in zip(results, survey["flights"]):
        with atomic_write(os.path.join(flight["record"], "mission.json"), "w") as f:
            json.dump(result.to_dict(), f, indent=1)
    last = results[-1].to_dict()
    d = {k: last[k] for k in ("method", "planner_mode", "seed", "truth_seed", "scenario",
                              "fidelity", "origin", "start_epoch", "start_utc")}
    d.update(results=survey_tag_records(results, survey["tag_flight"], survey["flights"]),
             all_localized=survey["all_localized"],
             tags_localized=sum(f is not None for f in survey["tag_flight"]),
             mean_error_m=survey_mean_error_m(results, survey["tag_flight"]),
             mission_time_s=survey["flights"][-1]["end_s"], survey=survey)
    return d, survey
