"""Run a closed-loop simulated mission: planner + tracker + simulated vehicle.

The vehicle gyrates and flies where the planner sends it (the information-driven
planner by default; --planner continuous is the paper's Algorithm 1); the
tracker localizes every tag from the pulses it hears, and moves a tag's belief
away from where it is not heard (docs/tracker.md). Prints
the tag table (latitude/longitude, 95 % ellipse, status, UTC of the
estimate and of the last pulse, pulses used, the error against the truth),
writes DIR/mission.json (every number, the vehicle path and the true
tracks), DIR/mission_map.png (terrain, true tracks, vehicle path, estimates
with 95 % ellipses) and the exports DIR/estimates.geojson, estimates.kml
and tags.csv (docs/replay.md "Exports"); DIR is -o, default
out/mission-<UTC time>/ (docs/cli.md). At IQ level DIR is also the
flight's record, written as a live flight's is (docs/field.md "The flight
record"): recording.sigmf-* (unless --no-iq-record), recording.tlog,
pulses/estimates/setpoints.jsonl, flight.log and flight.json, valid at
every instant, so `gyrocopter replay DIR` replays it like a flight.

  gyrocopter mission                              # bundled paper scenario
  gyrocopter mission my.yaml --planner discretized --yaw-rate 60 -o out --json

--fidelity iq (default) runs the GNU Radio flowgraph rf_simulator_source ->
pulse_detector -> rssi_differencer -> tracker -> planner -> vehicle_simulator
on sample time in lockstep, so a seed gives the same mission on any CPU
(about 10x real time here); --fidelity pulse runs the pure-Python
pulse-level loop (mission/pulse_engine.py, the Monte Carlo engine, about
100-200x).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

from . import options

DEFAULT_MAX_TIME_S = 900.0
OUTPUT_FILES = ("mission.json", "mission_map.png", "estimates.geojson", "estimates.kml", "tags.csv",
                "flight.json")


def add_arguments(parser):
    parser.add_argument("scenario", nargs="?", default="paper_sim", metavar="SCENARIO",
                        help="scenario YAML file or bundled name (default paper_sim)")
    parser.add_argument("--planner", choices=("continuous", "discretized", "informative"),
                        default=None,
                        help="planner: Algorithm 1 continuous or discretized, or the "
                             "information-driven planner (informative; docs/planner.md); "
                             "default: the scenario's planner.name, else informative (measured best)")
    parser.add_argument("--method", default="pseudo_bearing",
                        help="estimator: pseudo_bearing (default), pseudo_bearing_rolling, rssi, "
                             "rssi_wrong_model, dual_antenna, bearing")
    parser.add_argument("--yaw-rate", type=options.number(-720.0, 720.0), default=None, metavar="DEG_S",
                        help="gyration rate (deg/s; default: the scenario's, paper 40)")
    parser.add_argument("--speed", type=options.number(0.0, 50.0, lo_open=True), default=None, metavar="M_S",
                        help="cruise speed (m/s; default: the scenario's, paper 10)")
    parser.add_argument("--m", type=options.integer(2, 1000), default=None,
                        help="RSSI window length m (pulses; default: the tracker's)")
    parser.add_argument("--orbit-radius", type=options.non_negative, default=None, metavar="M",
                        help="continuous planner: pass the target at this radius and circle "
                             "it (m; 0 = the paper's straight approach; default: the "
                             "scenario's planner.orbit_radius_m, else 0)")
    parser.add_argument("--seed", type=options.seed, default=0,
                        help="seed of measurement noise and filters (default 0)")
    parser.add_argument("--truth-seed", type=options.seed, default=None,
                        help="seed of the tag tracks (default: --seed)")
    parser.add_argument("--random-start", action="store_true",
                        help="draw the tags' start positions from --truth-seed")
    parser.add_argument("--max-time", type=options.positive, default=None, metavar="S",
                        help="give up after this much simulated time (s, default 900; with "
                             "--resume: what the resumed mission had left)")
    parser.add_argument("--particles", type=options.particles, default=None,
                        help="particles per tag, 2 to 10^7 (default: the tracker's)")
    parser.add_argument("--fidelity", choices=("pulse", "iq"), default="iq",
                        help="iq (default): the whole GNU Radio chain on IQ samples (RF "
                             "simulator -> pulse_detector -> tracker -> planner -> vehicle); "
                             "pulse: pure-Python pulse level, several times faster")
    parser.add_argument("--fold-pulses", type=options.integer(1, options.FOLD_MAX_PULSES), default=1,
                        metavar="K", help="--fidelity iq: the detector sums K pulses of a tag "
                                          "before deciding, for weak tags (docs/detector.md "
                                          "\"K-pulse mode\"; default 1: off)")
    parser.add_argument("--fold-period", type=fold_period, default=None, metavar="S|gyration",
                        help="with --fold-pulses: the fold's period in s, or 'gyration': the whole "
                             "number of tag periods nearest 360 / yaw rate, so folded pulses meet "
                             "the antenna at one angle (default: the tags' period)")
    options.add_output(parser, "out/mission-<UTC time>/")
    parser.add_argument("--tracker-option", action="append", type=key_value, default=[],
                        metavar="KEY=VALUE",
                        help="a tracker option (a TrackerConfig field, docs/tracker.md), e.g. "
                             "silence_range_m=null or consistency_window=0; repeatable; "
                             "overrides the scenario's estimator section")
    parser.add_argument("--planner-option", action="append", type=key_value, default=[],
                        metavar="KEY=VALUE",
                        help="a planner option (docs/planner.md), e.g. stall_s=90 or "
                             "silent_timeout_s=30; repeatable; overrides the scenario's "
                             "planner section")
    parser.add_argument("--force", action="store_true",
                        help="overwrite mission.json / mission_map.png in DIR")
    parser.add_argument("--no-map", action="store_true", help="do not draw the map PNG")
    parser.add_argument("--resume", metavar="DIR", type=options.output_dir, default=None,
                        help="continue the IQ-level mission whose flight record is DIR (after a "
                             "kill, a reboot or a landing) from its newest checkpoint, into a new "
                             "-o folder; its scenario, seeds and options come from DIR/flight.json "
                             "(docs/field.md \"Resume\")")
    parser.add_argument("--no-iq-record", action="store_true",
                        help="--fidelity iq: keep the flight record (DIR/flight.json, tlog, "
                             "pulses, estimates, setpoints, log) without its IQ (about 1 MB per "
                             "second of flight at 250 kS/s)")
    options.add_quiet_json(parser)


def check_outputs(directory, force):
    """Refuse to overwrite existing results unless ``force``."""
    existing = [f for f in OUTPUT_FILES if os.path.exists(os.path.join(directory, f))]
    if existing and not force:
        raise FileExistsError(f"{directory} already holds {', '.join(existing)}; "
                              "use --force to overwrite or -o to choose another directory")
    os.makedirs(directory, exist_ok=True)


def summary_of(d):
    return {"scenario": d["scenario"], "method": d["method"], "planner": d["planner_mode"],
            "fidelity": d["fidelity"], "seed": d["seed"], "truth_seed": d["truth_seed"],
            "all_localized": d["all_localized"], "tags_localized": d["tags_localized"],
            "time_all_localized_s": d["time_all_localized_s"], "mean_error_m": d["mean_error_m"],
            "mean_error_end_m": d.get("mean_error_end_m"),
            "mission_time_s": d["mission_time_s"], "wall_time_s": d["wall_time_s"],
            "realtime_factor": d["realtime_factor"], "complete": d["complete"],
            "tags": [{"tag": t["tag"], "name": t["name"], "localized": t["localized"],
                      "time_to_localize_s": t["time_to_localize_s"], "error_m": t["error_m"],
                      "error_end_m": t.get("error_end_m"),
                      "nees": t["nees"], "detection_rate": t["detection_rate"]}
                     for t in d["tags"]]}


def print_table(d, out=None):
    # sys.stdout looked up at call time: a default bound at import would keep
    # a stream that a caller (or a test's capture) has since replaced
    out = sys.stdout if out is None else out
    from ..mission.result import format_tag_table

    print(format_tag_table(d["results"], title=f"{d['scenario']}: {d['method']}, "
                           f"{d['planner_mode']} planner, {d['fidelity']} level, seed {d['seed']}"),
          file=out)
    t_all = d["time_all_localized_s"]
    print(f"all localized: {'%.1f s' % t_all if t_all is not None else 'no'}; "
          f"{mean_errors_text(d)}; {d['mission_time_s']:.0f} s simulated "
          f"in {d['wall_time_s']:.1f} s ({d['realtime_factor']:.0f}x real time)", file=out)


def mean_errors_text(d):
    """The two mean errors of a mission result dict, each under its own name: at each
    tag's localization (the paper's figure) and at the end (what the table shows)."""
    def m(v):
        return "-" if v is None else f"{v:.1f} m"
    return (f"mean error at localization {m(d.get('mean_error_m'))}, "
            f"at the end {m(d.get('mean_error_end_m'))} (the table's)")


def key_value(text):
    """argparse type of --tracker-option / --planner-option: KEY=VALUE, the value read
    as YAML (a number, true/false, null, a list); the key is checked by the tracker or
    the planner, which name it when they refuse it."""
    import yaml
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError:
        raise argparse.ArgumentTypeError(f"{key}: value {value!r} is not a number, "
                                         f"true/false, null or a list") from None
    if isinstance(parsed, float) and not math.isfinite(parsed):
        raise argparse.ArgumentTypeError(f"{key}: value {value!r} is not finite")
    return key, parsed


def fold_period(text):
    """argparse type of --fold-period: 'gyration' or a period in (0, 60] s."""
    if text.strip().lower() == "gyration":
        return "gyration"
    return options.number(0.0, options.FOLD_MAX_PERIOD_S, lo_open=True)(text)


def fold_settings(args, scenario):
    """(fold_pulses, fold_period_s or None) of the IQ mission's detector, the
    period resolved as the mission resolves it (mission.setup.detector_fold_kwargs)."""
    from ..mission.setup import detector_fold_kwargs
    if args.fold_pulses > 1 and args.fidelity != "iq":
        raise ValueError("--fold-pulses: the K-pulse mode is the IQ-level detector's; "
                         "use --fidelity iq")
    if args.fold_pulses == 1 and args.fold_period is not None:
        print("gyrocopter mission: warning: --fold-period does nothing without "
              "--fold-pulses K > 1", file=sys.stderr)
    fold = detector_fold_kwargs(scenario, args.fold_pulses, args.fold_period, args.yaw_rate)
    return args.fold_pulses, fold.get("fold_period_s")


def kml_layer_name(directory):
    """The exports' layer name: the run's folder (``mission-<UTC>``), or for a
    mission inside a demo (``demo-<UTC>/mission``) the demo's folder, so the
    name never repeats the kind ("gr-gyrocopter mission mission")."""
    folder = os.path.abspath(directory)
    name = os.path.basename(folder)
    if name == "mission" and os.path.basename(os.path.dirname(folder)):
        name = os.path.basename(os.path.dirname(folder))
    return f"gr-gyrocopter {name}"


def run(args) -> int:
    from ..core.files import atomic_write
    from ..core.scenario import load_scenario
    from ..mission.setup import METHODS

    if args.method not in METHODS:
        raise ValueError(f"--method must be one of {METHODS}, got {args.method!r}")
    resume = None
    if args.resume is not None:
        if args.fidelity != "iq":
            raise ValueError("--resume: only IQ-level missions write checkpoints; use --fidelity iq")
        from ..mission.resume import resume_arguments
        scenario, resumed_kwargs, resume = resume_arguments(args.resume, args.max_time)
        args.max_time = resumed_kwargs["max_time_s"]
    else:
        scenario = load_scenario(args.scenario)
        if args.max_time is None:
            args.max_time = DEFAULT_MAX_TIME_S
    # the scenario's name (user data) is never part of a path: docs/cli.md
    directory = args.output or options.default_output_dir("mission")
    if resume is not None and os.path.abspath(directory) == os.path.abspath(args.resume):
        raise ValueError(f"--resume {args.resume}: the resumed flight is a new record; give -o "
                         f"another folder")
    fold_pulses, fold_period_s = fold_settings(args, scenario)
    check_outputs(directory, args.force)
    # TrackerConfig fields; an option left out (None) keeps the set-up's value
    tracker_overrides = dict(args.tracker_option)
    if args.particles is not None:
        tracker_overrides["n_particles"] = args.particles
    tracker_overrides = tracker_overrides or None
    # the scenario's planner and estimator sections apply (mission.setup); options
    # given here override them
    planner_kwargs = dict(args.planner_option)
    if args.orbit_radius is not None:
        planner_kwargs["orbit_radius_m"] = args.orbit_radius
    planner_kwargs = planner_kwargs or None

    bar = None

    def progress(t, total, n_localized):
        nonlocal bar
        if args.quiet:
            return
        if bar is None:                 # made at the first step: set-up errors stay one line
            from tqdm import tqdm
            bar = tqdm(total=args.max_time, unit="sim s", desc="mission", file=sys.stderr,
                       dynamic_ncols=True, bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim s "
                                                      "[{elapsed}<{remaining}] {postfix}")
        if bar is not None:
            bar.set_postfix_str(f"{n_localized}/{len(scenario.tags)} localized", refresh=False)
            bar.update(min(t, total) - bar.n)     # redraws at most every mininterval

    kwargs = dict(method=args.method, planner_mode=args.planner, seed=args.seed,
                  truth_seed=args.truth_seed, max_time_s=args.max_time,
                  yaw_rate_deg=args.yaw_rate, speed=args.speed, m=args.m,
                  tracker_overrides=tracker_overrides, planner_kwargs=planner_kwargs,
                  progress=progress,
                  random_start=args.random_start)
    if resume is not None:          # the record's own settings, not this command line's
        fold_pulses, fold_period_s = resumed_kwargs.pop("fold_pulses"), resumed_kwargs.pop("fold_period_s")
        kwargs = dict(resumed_kwargs, progress=progress)
    from ..mission.result import MissionIncomplete
    stopped = None
    try:
        if args.fidelity == "pulse":
            from ..mission.pulse_engine import run_mission
            result = run_mission(scenario, **kwargs)
        else:
            from ..mission.iq_engine import run_iq_mission
            # the output folder is the flight's record (docs/field.md), as a live flight's
            result = run_iq_mission(scenario, fold_pulses=fold_pulses,
                                    fold_period_s=fold_period_s, record_dir=directory,
                                    record_options={"record_iq": not args.no_iq_record,
                                                    "record_datatype": "ci16_le",
                                                    "record_force": args.force},
                                    resume_from=args.resume, resume=resume, **kwargs)
    except MissionIncomplete as incomplete:   # Ctrl-C, SIGTERM, SIGHUP: keep what was flown
        result, stopped = incomplete.result, incomplete.cause
    finally:
        if bar is not None:
            bar.close()
    d = result.to_dict()
    d["detector_fold"] = {"fold_pulses": fold_pulses, "fold_period_s": fold_period_s}
    d["resume"] = resume
    json_path = os.path.join(directory, "mission.json")
    with atomic_write(json_path, "w") as f:
        json.dump(d, f, indent=1)
    files = [json_path]
    from ..export import write_exports
    vp = d["vehicle_path"]
    files += write_exports(directory, d["results"], result.origin,
                           vehicle_path=(vp["x"], vp["y"]) if vp.get("x") else None,
                           vehicle_times=vp.get("time"), start_epoch=result.start_epoch,
                           name=kml_layer_name(directory),
                           force=True).values()
    if not args.no_map:
        from ..mission.mission_map import plot_mission
        terrain = getattr(result, "terrain", None)
        png = plot_mission(d, os.path.join(directory, "mission_map.png"), terrain=terrain,
                           area=scenario.area.as_tuple())
        files.append(png)
    print_table(d)
    print("wrote " + ", ".join(files))
    if args.json:
        summary = summary_of(d)
        summary["files"] = files
        print(json.dumps(summary))
    if stopped is not None:
        from .signals import interrupted_by, interrupted_status
        print(f"gyrocopter mission: stopped at {result.mission_time_s:.1f} s (interrupted: "
              f"{interrupted_by(stopped)}); wrote what it had, marked incomplete, to "
              f"{directory}", file=sys.stderr)
        return interrupted_status(stopped)
    return 0
