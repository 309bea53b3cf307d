"""Monte Carlo comparison of methods: the paper's table, mobility and rotation sweeps.

Runs closed-loop pulse-level missions (mission/pulse_engine.run_mission) for
every method on the same paired seeds: --sets ground-truth track sets x
--runs Monte Carlo runs each (the paper: 30 x 35), plus a mobility sweep
(--sigma-q) and a rotation-speed sweep (--rotation-speeds) on
--sweep-sets x --sweep-runs (mobility) and --rotation-sets x
--rotation-runs (rotation, on the 4-source field_trial scenario). Writes bench.md (tables with the paper's
numbers beside ours), bench_table.csv, bench_mobility.csv,
bench_rotation.csv, bench_pareto.csv (--pareto-methods at --pareto-thresholds:
time against error, the paper's point marked), runs.jsonl, bench.json and PNG
plots into -o DIR (a new folder, default out/bench-<UTC time>/: docs/cli.md).
--workers N uses a local process pool; --scheduler ADDRESS a Dask
distributed cluster, with results identical to the local run for the same
seeds. With --json the last line of stdout is one JSON object
{"runs_per_method", "wall_s", "methods": {NAME: {...}}, ...}.

The default size (5 x 6 runs x 7 methods + sweeps, 363 missions) takes
8 to 12 minutes on the project's 2-core machine (one worker per CPU by
default); see docs/analysis.md.

--suite runs the scenario suite instead (docs/analysis.md "Scenario suite"):
every bundled suite scenario (data/scenarios/suite/, or --suite-scenarios)
with the default configuration and with the paper's Algorithm 1
(``continuous``) on --suite-sets paired pulse-level seeds, plus
--suite-iq-sets IQ-level seeds of the default configuration (--no-iq: none),
on the same executors. Writes suite.md, suite.json, suite_table.csv,
suite_runs.jsonl and one map panel per scenario (suite_<name>.png); --json
prints {"suite": {SCENARIO: {METHOD: {completion_rate, time_mean_s, ...}}}}.
"""
from __future__ import annotations

import json
import os
import sys

from . import options


def _names(text, name):
    from ..analysis.montecarlo import METHODS
    names = tuple(v.strip() for v in text.split(",") if v.strip())
    bad = [n for n in names if n not in METHODS]
    if bad:
        raise ValueError(f"--{name}: unknown method(s) {bad}; choose from {list(METHODS)}")
    return names


def add_arguments(parser):
    from ..analysis.montecarlo import METHODS, BenchConfig
    d = BenchConfig()
    parser.add_argument("scenario", nargs="?", default=d.scenario, metavar="SCENARIO",
                        help="scenario: default (paper_sim), a bundled name or a YAML path")
    parser.add_argument("--methods", default=",".join(d.methods),
                        help=f"comma-separated, from {', '.join(METHODS)}")
    parser.add_argument("--sets", type=options.count, default=d.sets,
                        help="ground-truth track sets")
    parser.add_argument("--runs", type=options.count, default=d.runs,
                        help="Monte Carlo runs per set")
    parser.add_argument("--seed", type=options.seed, default=d.seed,
                        help="base seed (paired for all methods)")
    parser.add_argument("--max-time", type=options.positive, default=d.max_time_s,
                        help="simulated seconds before a mission gives up")
    parser.add_argument("--sigma-q", type=options.optional_numbers(lo=0.0),
                        default=",".join(f"{v:g}" for v in d.mobility_sigma_q),
                        help="mobility sweep: tag random-walk sigma_Q values (m per s); '' skips")
    parser.add_argument("--mobility-methods", default=",".join(d.mobility_methods),
                        help="methods of the mobility sweep")
    parser.add_argument("--rotation-speeds", type=options.optional_numbers(),
                        default=",".join(f"{v:g}" for v in d.rotation_speeds),
                        help="rotation sweep: gyration rates (deg/s); '' skips")
    parser.add_argument("--rotation-method", default=d.rotation_method,
                        help="method of the rotation sweep")
    parser.add_argument("--rotation-scenario", default=d.rotation_scenario,
                        help="scenario of the rotation sweep (default field_trial: 4 sources, "
                             "as the paper's rotation table; '' = SCENARIO)")
    parser.add_argument("--rotation-sets", type=options.count, default=d.rotation_sets,
                        help="track sets of each rotation sweep point")
    parser.add_argument("--rotation-runs", type=options.count, default=d.rotation_runs,
                        help="runs per set of each rotation sweep point")
    parser.add_argument("--sweep-sets", type=options.count, default=d.sweep_sets,
                        help="track sets of each mobility sweep point")
    parser.add_argument("--sweep-runs", type=options.count, default=d.sweep_runs,
                        help="runs per set of each mobility sweep point")
    parser.add_argument("--pareto-methods", default=",".join(d.pareto_methods),
                        help="methods of the Pareto view (localization threshold sweep); "
                             "'' skips it")
    parser.add_argument("--pareto-thresholds", type=options.numbers(lo=0.0, lo_open=True),
                        default=",".join(f"{v:g}" for v in d.pareto_thresholds),
                        help="localization thresholds N_th (m^4) of the Pareto view")
    parser.add_argument("--fixed-start", action="store_true",
                        help="tags start where the scenario puts them (default: random per set)")
    parser.add_argument("--workers", type=options.count, default=None,
                        help="local worker processes (default: the CPUs this process may "
                             "use; 1 = run in this process)")
    parser.add_argument("--scheduler", type=options.scheduler_address, default=None,
                        help="Dask distributed scheduler address (tcp://host:port)")
    from ..analysis.montecarlo import SuiteConfig
    sd = SuiteConfig()
    parser.add_argument("--suite", action="store_true",
                        help="run the scenario suite (data/scenarios/suite/) with the default "
                             "configuration and Algorithm 1 instead of the paper's bench")
    parser.add_argument("--suite-scenarios", default="",
                        help="with --suite: comma-separated suite scenarios (names as "
                             "'rough_ridges' or 'suite/rough_ridges', or YAML paths; "
                             "default: every bundled one)")
    parser.add_argument("--suite-methods", default=",".join(sd.methods),
                        help="with --suite: comma-separated, from default (the mission's "
                             "default configuration), continuous (Algorithm 1), informative")
    parser.add_argument("--suite-sets", type=options.count, default=sd.sets,
                        help="with --suite: paired pulse-level seeds per scenario and method")
    parser.add_argument("--suite-iq-sets", type=options.integer(0, 100), default=sd.iq_sets,
                        help="with --suite: IQ-level seeds of the default configuration per "
                             "scenario (0 = none)")
    parser.add_argument("--no-iq", action="store_true",
                        help="with --suite: skip the IQ-level runs (same as --suite-iq-sets 0)")
    options.add_output(parser, "out/bench-<UTC time>/; must be new or empty unless --force")
    parser.add_argument("--force", action="store_true", help="overwrite files in DIR")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    options.add_quiet_json(parser, "print the summary as one JSON object on the last line")


def default_workers():
    """CPUs this process may run on (the default pool size)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                       # not Linux
        return max(1, os.cpu_count() or 1)


def config_from_args(args):
    from ..analysis.montecarlo import BenchConfig
    return BenchConfig(
        scenario=args.scenario, methods=_names(args.methods, "methods"), sets=args.sets,
        runs=args.runs, seed=args.seed, max_time_s=args.max_time,
        random_start=not args.fixed_start,
        mobility_sigma_q=tuple(args.sigma_q),
        mobility_methods=_names(args.mobility_methods, "mobility-methods"),
        sweep_sets=args.sweep_sets, sweep_runs=args.sweep_runs,
        rotation_speeds=tuple(args.rotation_speeds),
        rotation_method=_names(args.rotation_method, "rotation-method")[0]
        if args.rotation_method else "gyrocopter_continuous",
        rotation_scenario=args.rotation_scenario, rotation_sets=args.rotation_sets,
        rotation_runs=args.rotation_runs,
        pareto_methods=_names(args.pareto_methods, "pareto-methods"),
        pareto_thresholds=tuple(args.pareto_thresholds)).validate()


def suite_config_from_args(args):
    """The SuiteConfig of ``gyrocopter bench --suite``; scenario names are checked by
    loading them (a bad one fails before any work)."""
    from ..analysis.montecarlo import SUITE_DIR, SuiteConfig, load_bench_scenario
    names = []
    for name in (v.strip() for v in args.suite_scenarios.split(",") if v.strip()):
        if not name.endswith(".yaml") and "/" not in name:
            name = f"{SUITE_DIR}/{name}"
        try:
            load_bench_scenario(name)
        except FileNotFoundError:
            raise ValueError(f"--suite-scenarios: no scenario {name!r}") from None
        names.append(name)
    methods = tuple(v.strip() for v in args.suite_methods.split(",") if v.strip())
    return SuiteConfig(scenarios=tuple(names), methods=methods, sets=args.suite_sets,
                       seed=args.seed,
                       iq_sets=0 if args.no_iq else args.suite_iq_sets).validate()


def run_suite(args, workers) -> int:
    """gyrocopter bench --suite (module docstring)."""
    from ..analysis import montecarlo, report
    from ..mission.suite import run_suite_task, write_suite_panels

    config = suite_config_from_args(args)
    out = args.output or options.default_output_dir("bench")
    report.prepare_output_dir(out, force=args.force, allow="--force")
    return _run_and_report(
        args, out, "suite", len,
        lambda **kw: montecarlo.run_suite(config, run_suite_task, workers=workers,
                                          scheduler=args.scheduler, **kw),
        lambda summary, results: report.write_suite_report(
            summary, results, out, plots=False if args.no_plots else write_suite_panels),
        report.suite_markdown)


def _run_and_report(args, out, desc, count, start, write, markdown):
    """Run a planned study with a progress bar (``count(plan)`` missions), write its
    files (``write(summary, results)``), print its Markdown and, with --json, the
    summary as the last line."""
    from tqdm import tqdm

    from ..core.jsonutil import to_jsonable

    bar = tqdm(total=0, desc=desc, unit="mission", file=sys.stderr, disable=args.quiet,
               smoothing=0.05)

    def on_plan(plan):
        bar.total = count(plan)
        bar.refresh()

    try:
        summary, results = start(progress=bar.update, on_plan=on_plan)
    finally:
        bar.close()
    summary["files"] = write(summary, results)
    print(markdown(summary))
    print(f"\nresults in {os.path.abspath(out)}/ ({summary['n_tasks']} missions, "
          f"{summary['wall_s']:.0f} s)")
    if args.json:
        print(json.dumps(to_jsonable(summary)))
    return 0


def run(args) -> int:
    from ..analysis import montecarlo, report

    workers = default_workers() if args.workers is None else args.workers
    if args.suite:
        return run_suite(args, workers)
    config = config_from_args(args)
    # resolve the scenarios now, so a bad path fails before any work
    montecarlo.load_bench_scenario(config.scenario)
    if config.rotation_scenario:
        montecarlo.load_bench_scenario(config.rotation_scenario)
    out = args.output or options.default_output_dir("bench")
    report.prepare_output_dir(out, force=args.force, allow="--force")
    return _run_and_report(
        args, out, "bench", lambda plan: len(plan.tasks),
        lambda **kw: montecarlo.run_bench(config, workers=workers, scheduler=args.scheduler,
                                          **kw),
        lambda summary, results: report.write_bench_report(summary, results, out,
                                                           plots=not args.no_plots),
        report.bench_markdown)
