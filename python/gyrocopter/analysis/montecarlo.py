"""Monte Carlo harness: the paper's method comparison, the mobility sweep and
the rotation-speed study, run through the project's own closed-loop mission
engine (mission/pulse_engine.run_mission: pulse-level simulator, tracker,
planner), on a local process pool or a Dask distributed cluster.

Pairing and seeds. A run is identified by (set, run): ``truth_seed = seed +
set`` fixes the ground-truth tag tracks and random start positions (the
paper's "30 sets of ground truth paths with randomized initial locations"),
``run_seed = seed + 1000 * set + run`` the measurement noise, particles and
bearing noise (the paper's "35 Monte Carlo runs for each ground path").
Every method gets the same (truth_seed, run_seed) pairs, so differences
between methods are paired differences on the same ground truth and noise
streams. A task's result depends only on the task, so the same tasks give
bit-identical numbers serially, on a process pool or on Dask.

Tasks are plain dicts (picklable, JSON-able) and ``run_task`` is a
top-level function, so any executor can run them; identical tasks needed by
more than one study (the sigma_Q = 2 m point of the mobility sweep is the
main table's) are run once.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ..core.confidence import CHI2_2DOF_95, CHI2_2DOF_999

# bench method -> (closed_loop method, planner_mode)
METHODS = {
    "gyrocopter_continuous": ("pseudo_bearing", "continuous"),
    "gyrocopter_discretized": ("pseudo_bearing", "discretized"),
    "gyrocopter_informative": ("pseudo_bearing", "informative"),
    "gyrocopter_paper_rolling": ("pseudo_bearing_rolling", "continuous"),
    "rssi_ideal": ("rssi", "continuous"),
    "rssi_wrong_model": ("rssi_wrong_model", "continuous"),
    "dual_antenna": ("dual_antenna", "continuous"),
    "rotation_for_bearing": ("bearing", "continuous"),
}
MOBILITY_METHODS_DEFAULT = ("gyrocopter_continuous", "dual_antenna", "rotation_for_bearing",
                            "rssi_ideal")
# chi-square(2) points (core.confidence): consistent estimates fall below the 95 %
# one; above the 99.9 % one (13.816) an estimate is a confident miss
NEES_95_2DOF = CHI2_2DOF_95
NEES_999_2DOF = CHI2_2DOF_999
PAPER_NTH_M4 = 2e4              # the paper's localization threshold N_th (m^4)
PARETO_METHODS_DEFAULT = ("gyrocopter_continuous", "gyrocopter_informative", "dual_antenna")
PARETO_THRESHOLDS_DEFAULT = (PAPER_NTH_M4, PAPER_NTH_M4 / 4.0)
# methods whose filters must be consistent on their own data (issue 15 "fair baselines")
FAIR_METHODS = ("gyrocopter_continuous", "gyrocopter_discretized", "gyrocopter_informative",
                "dual_antenna", "rssi_ideal", "rotation_for_bearing")


@dataclass
class BenchConfig:
    """Everything a bench run depends on (written into its report)."""
    scenario: str = "default"                 # bundled name or YAML path
    methods: tuple = tuple(METHODS)
    sets: int = 5                             # ground-truth track sets
    runs: int = 6                             # Monte Carlo runs per set
    seed: int = 0
    max_time_s: float = 1200.0
    random_start: bool = True                 # tags start at random places per set
    mobility_sigma_q: tuple = (0.0, 2.0, 4.0, 8.0)
    mobility_methods: tuple = MOBILITY_METHODS_DEFAULT
    sweep_sets: int = 3                       # size of each mobility sweep point
    sweep_runs: int = 3
    rotation_speeds: tuple = (10.0, 20.0, 40.0, 75.0, 120.0)
    rotation_method: str = "gyrocopter_continuous"
    # the paper's rotation table: 4 sources (its field-trial setting); "" -> scenario
    rotation_scenario: str = "field_trial"
    rotation_sets: int = 3                    # size of each rotation sweep point
    rotation_runs: int = 3
    # Pareto view: these methods at these localization thresholds (m^4), on the main
    # table's sets x runs; a threshold equal to the scenario's reuses the table's missions
    pareto_methods: tuple = PARETO_METHODS_DEFAULT
    pareto_thresholds: tuple = PARETO_THRESHOLDS_DEFAULT
    control_dt_s: float = 0.1

    def validate(self):
        unknown = [m for m in tuple(self.methods) + tuple(self.mobility_methods)
                   + tuple(self.pareto_methods) + (self.rotation_method,) if m not in METHODS]
        if unknown:
            raise ValueError(f"methods: unknown {unknown}; choose from {list(METHODS)}")
        for name in ("sets", "runs", "sweep_sets", "sweep_runs", "rotation_sets",
                     "rotation_runs"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if not self.max_time_s > 0:
            raise ValueError(f"max_time_s must be > 0, got {self.max_time_s}")
        if any(s < 0 for s in self.mobility_sigma_q):
            raise ValueError(f"mobility_sigma_q values must be >= 0, got {self.mobility_sigma_q}")
        if any(not math.isfinite(s) for s in self.rotation_speeds):
            raise ValueError(f"rotation_speeds must be finite, got {self.rotation_speeds}")
        if any(not (math.isfinite(d) and d > 0) for d in self.pareto_thresholds):
            raise ValueError(f"pareto_thresholds must be positive numbers (m^4), "
                             f"got {self.pareto_thresholds}")
        return self

    def to_dict(self):
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


# --- tasks ------------------------------------------------------------------

def make_task(config, method, set_index, run_index, sigma_q_m=None, yaw_rate_deg=None,
              scenario=None, localized_det=None):
    """One mission to run, as a plain dict (see the module docstring for seeds);
    ``localized_det`` None is the scenario's threshold."""
    engine_method, planner_mode = METHODS[method]
    return {
        "method": method, "engine_method": engine_method, "planner_mode": planner_mode,
        "scenario": scenario or config.scenario,
        "set": int(set_index), "run": int(run_index),
        "truth_seed": int(config.seed + set_index),
        "seed": int(config.seed + 1000 * set_index + run_index),
        "sigma_q_m": None if sigma_q_m is None else float(sigma_q_m),
        "yaw_rate_deg": None if yaw_rate_deg is None else float(yaw_rate_deg),
        "localized_det": None if localized_det is None else float(localized_det),
        "max_time_s": float(config.max_time_s), "random_start": bool(config.random_start),
        "control_dt_s": float(config.control_dt_s),
    }


def task_key(task):
    """Identity of a task (two studies needing the same mission share it)."""
    return tuple(sorted(task.items()))


@dataclass
class TaskPlan:
    """The unique tasks of a bench and which study cells use each."""
    tasks: list = field(default_factory=list)
    table: dict = field(default_factory=dict)      # method -> [task index]
    mobility: dict = field(default_factory=dict)   # (sigma_q, method) -> [task index]
    rotation: dict = field(default_factory=dict)   # speed -> [task index]
    pareto: dict = field(default_factory=dict)     # (method, threshold) -> [task index]

    def _add(self, task, index):
        key = task_key(task)
        if key not in index:
            index[key] = len(self.tasks)
            self.tasks.append(task)
        return index[key]


def plan_tasks(config, scenario_defaults=None):
    """All tasks of the three studies, deduplicated.

    ``scenario_defaults``: (sigma_q_m, yaw_rate_deg, localized_det) of the
    scenario, so a sweep point equal to the scenario's own setting reuses the
    main table's missions instead of running them again.
    """
    config.validate()
    plan, index = TaskPlan(), {}
    default_sigma, default_yaw, default_det = (tuple(scenario_defaults or ()) + (None,) * 3)[:3]

    def unless_default(value, default):
        """None (the scenario's own setting: the table's task) when value is it."""
        return None if default is not None and float(value) == float(default) else value

    for method in config.methods:
        plan.table[method] = [plan._add(make_task(config, method, s, r), index)
                              for s in range(config.sets) for r in range(config.runs)]
    for method in config.pareto_methods:
        for det in config.pareto_thresholds:
            plan.pareto[(method, float(det))] = [
                plan._add(make_task(config, method, s, r,
                                    localized_det=unless_default(det, default_det)), index)
                for s in range(config.sets) for r in range(config.runs)]
    for sigma in config.mobility_sigma_q:
        for method in config.mobility_methods:
            plan.mobility[(float(sigma), method)] = [
                plan._add(make_task(config, method, s, r,
                                    sigma_q_m=unless_default(sigma, default_sigma)), index)
                for s in range(config.sweep_sets) for r in range(config.sweep_runs)]
    rot_scenario = config.rotation_scenario or config.scenario
    for speed in config.rotation_speeds:
        yaw = unless_default(speed, default_yaw) if rot_scenario == config.scenario else speed
        plan.rotation[float(speed)] = [
            plan._add(make_task(config, config.rotation_method, s, r, yaw_rate_deg=yaw,
                                scenario=rot_scenario), index)
            for s in range(config.rotation_sets) for r in range(config.rotation_runs)]
    return plan


# --- running one task ----------------------------------------------------------

_SCENARIOS = {}


def load_bench_scenario(spec):
    """Scenario by bundled name / path ('default' -> default_scenario()), cached
    per process."""
    from ..core.scenario import default_scenario, load_scenario
    if spec not in _SCENARIOS:
        _SCENARIOS[spec] = default_scenario() if spec in (None, "", "default") \
            else load_scenario(spec)
    return _SCENARIOS[spec]


def scenario_defaults(spec):
    """(tag sigma_Q, yaw rate, localization threshold) of a scenario: the settings
    sweep points reuse."""
    sc = load_bench_scenario(spec)
    sigmas = {t.sigma_q_m for t in sc.tags}
    return (sigmas.pop() if len(sigmas) == 1 else None, sc.vehicle.yaw_rate_deg_s,
            sc.estimator.localized_det)


def with_mobility(scenario, sigma_q_m):
    """A copy of the scenario whose tags random-walk with sigma_Q and whose
    estimator is told the same sigma_Q (the paper's filter knows the motion
    model)."""
    import copy
    sc = copy.deepcopy(scenario)
    for tag in sc.tags:
        tag.sigma_q_m = float(sigma_q_m)
    sc.estimator.sigma_q_m = float(sigma_q_m)
    return sc


def summarize_mission(result):
    """The numbers the bench needs from a MissionResult dict (no paths)."""
    tags = result["tags"]
    decisions = (result.get("settings") or {}).get("planner_decision_ms")
    return {
        "all_localized": bool(result["all_localized"]),
        "time_all_localized_s": result["time_all_localized_s"],
        "mission_time_s": result["mission_time_s"],
        "tags_localized": int(result["tags_localized"]),
        "n_tags": len(tags),
        "errors_m": [t["error_m"] for t in tags if t["localized"]],
        "nees": [t["nees"] for t in tags if t["localized"] and t["nees"] is not None],
        "detection_rates": [t["detection_rate"] for t in tags],
        "times_to_localize_s": [t["time_to_localize_s"] for t in tags],
        # what the user gets: every localized tag's estimate at the mission's end
        "errors_end_m": [t.get("error_end_m") for t in tags if t["localized"]],
        "decision_ms": None if decisions is None else [round(float(x), 3) for x in decisions],
        "wall_time_s": result["wall_time_s"],
    }


def run_task(task):
    """Run one bench task with the closed-loop engine; returns the task and
    its summary. Top-level so process pools and Dask can pickle it."""
    from ..mission.pulse_engine import run_mission
    scenario = load_bench_scenario(task["scenario"])
    if task["sigma_q_m"] is not None:
        scenario = with_mobility(scenario, task["sigma_q_m"])
    det = task.get("localized_det")
    result = run_mission(scenario, method=task["engine_method"],
                         tracker_overrides=None if det is None else {"localized_det": det},
                         planner_mode=task["planner_mode"], seed=task["seed"],
                         truth_seed=task["truth_seed"], max_time_s=task["max_time_s"],
                         yaw_rate_deg=task["yaw_rate_deg"], random_start=task["random_start"],
                         control_dt_s=task["control_dt_s"])
    return {"task": task, "result": summarize_mission(result.to_dict())}


# --- executors -------------------------------------------------------------

def execute(tasks, task_fn=run_task, workers=1, scheduler=None, progress=None):
    """Run every task; results in task order.

    ``workers`` > 1: a local process pool; ``scheduler``: the address of a
    Dask distributed scheduler (tcp://host:port) or a distributed.Client;
    otherwise serially in this process. ``progress(n)`` is called as tasks
    finish.
    """
    if scheduler is not None:
        return _execute_dask(tasks, task_fn, scheduler, progress)
    if workers is None or workers <= 1:
        out = []
        for t in tasks:
            out.append(task_fn(t))
            if progress:
                progress(1)
        return out
    return _execute_pool(tasks, task_fn, int(workers), progress)


def _execute_pool(tasks, task_fn, workers, progress):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    out = [None] * len(tasks)
    # fork is cheap and inherits the imported modules; the engine is pure
    # numpy, so no threads are live in the parent at this point.
    ctx = mp.get_context("fork")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(task_fn, t): i for i, t in enumerate(tasks)}
        try:
            for fut in as_completed(futures):
                out[futures[fut]] = fut.result()
                if progress:
                    progress(1)
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    return out


def _execute_dask(tasks, task_fn, scheduler, progress):
    from distributed import Client, as_completed
    own = not isinstance(scheduler, Client)
    if own:
        try:
            client = Client(scheduler, set_as_default=False, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"--scheduler {scheduler}: cannot connect to a Dask "
                             f"scheduler there ({exc})") from None
    else:
        client = scheduler
    try:
        # pure=False: two equal dicts are still two submissions we track
        futures = client.map(task_fn, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out = [None] * len(tasks)
        for fut in as_completed(futures, loop=client.loop):   # not the default client
            out[index[fut.key]] = fut.result()
            if progress:
                progress(1)
            fut.release()
        return out
    finally:
        if own:
            client.close()


# --- aggregation -------------------------------------------------------------

def _mean_sd(values):
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size == 0:
        return None, None
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0


def aggregate(results):
    """Per-method statistics of a list of task summaries (one method's runs).

    time: time to localize all tags, over the runs that localized all
    (completion_rate says how many); error: every localized tag's error at
    its moment of localization, pooled over runs (error_p95_m its 95th
    percentile), error_end: the same tags' estimates at the mission's end (what
    the user gets); nees: mean NEES of the estimates at localization (2
    degrees of freedom: 2 if consistent), frac_nees_gt_13_8 the fraction above
    the chi-square 99.9 % point (confident misses); detection_rate: mean
    fraction of pulses detected per tag; decision_ms_p95: the planner's
    decision wall time, pooled over runs (informative planner only).
    """
    res = [r["result"] for r in results]
    n = len(res)
    times = [r["time_all_localized_s"] for r in res if r["all_localized"]]
    censored = [r["time_all_localized_s"] if r["all_localized"] else r["mission_time_s"]
                for r in res]
    errors = [e for r in res for e in r["errors_m"] if e is not None]
    nees = [x for r in res for x in r["nees"] if x is not None and math.isfinite(x)]
    det = [d for r in res for d in r["detection_rates"]]
    errors_end = [e for r in res for e in r.get("errors_end_m", []) if e is not None]
    decisions = [x for r in res for x in (r.get("decision_ms") or [])]
    tm, ts = _mean_sd(times)
    em, es = _mean_sd(errors)
    tags_total = sum(r["n_tags"] for r in res)
    return {
        "runs": n,
        "time_mean_s": tm, "time_sd_s": ts,
        "error_mean_m": em, "error_sd_m": es,
        "error_p95_m": float(np.percentile(errors, 95)) if errors else None,
        "error_end_mean_m": _mean_sd(errors_end)[0],
        "completion_rate": (len(times) / n) if n else None,
        "nees_mean": float(np.mean(nees)) if nees else None,
        "frac_nees_gt_13_8": float(np.mean(np.asarray(nees) > NEES_999_2DOF)) if nees else None,
        "nees_median": float(np.median(nees)) if nees else None,
        "nees_within_95": float(np.mean(np.asarray(nees) < NEES_95_2DOF)) if nees else None,
        "detection_rate": float(np.mean(det)) if det else None,
        "tags_localized_rate": (sum(r["tags_localized"] for r in res) / tags_total)
        if tags_total else None,
        "time_censored_mean_s": _mean_sd(censored)[0],
        "wall_mean_s": _mean_sd([r["wall_time_s"] for r in res])[0],
        "decision_ms_p95": float(np.percentile(decisions, 95)) if decisions else None,
    }


PAPER_ROW = (297.0, 16.0)          # the paper's GyroCopter row: time (s), error (m)
NO_WORSE_M = 1.0                   # "no worse" allows +1 m (about a standard error)
BENCH_WALL_MAX_S = 900.0           # default bench under 15 minutes on 2 cores
DECISION_MS_MAX = 50.0             # informative planner: per decision, 5 tags, one core


def _pareto_point(pareto, method, det):
    for p in pareto:
        if p["method"] == method and math.isclose(p["localized_det_m4"], det, rel_tol=1e-9):
            return p
    return None


def targets(methods, pareto=(), wall_s=None, nth=PAPER_NTH_M4):
    """Issue 15's targets, measured on this run (every entry: value, target, met).

    A time target counts only when the runs it compares all completed
    (completion_rate 1.0): time_mean_s averages completed runs, so incomplete
    ones must not hide there.
    """
    def get(name, key):
        return (methods.get(name) or {}).get(key)

    def complete(*names):
        return all(get(n, "completion_rate") == 1.0 for n in names)

    def faster(method, reference, max_ratio, slack_m, key, target):
        """Target "method's time <= max_ratio x reference's, error <= reference's +
        slack_m, both complete" (None when either lacks a figure)."""
        t, e = get(method, "time_mean_s"), get(method, "error_mean_m")
        t_ref, e_ref = get(reference, "time_mean_s"), get(reference, "error_mean_m")
        if None in (t, e, t_ref, e_ref):
            return
        ratio = t / t_ref
        out[key] = {"value": {"time_ratio": ratio,
                              f"error_{method.removeprefix('gyrocopter_')}_m": e,
                              f"error_{reference.removeprefix('gyrocopter_')}_m": e_ref},
                    "target": target,
                    "met": bool(ratio <= max_ratio and e <= e_ref + slack_m
                                and complete(method, reference))}

    out = {}
    faster("gyrocopter_informative", "gyrocopter_continuous", 0.8, NO_WORSE_M,
           "informative_vs_continuous",
           f"time <= 0.8 x gyrocopter_continuous, error <= continuous + {NO_WORSE_M:g} m, "
           f"both complete, at N_th = {nth:g} m^4")
    best = None
    for m in ("gyrocopter_continuous", "gyrocopter_discretized", "gyrocopter_informative"):
        p = _pareto_point(pareto, m, nth / 4.0)
        if p is None or p["time_mean_s"] is None or p["error_mean_m"] is None:
            continue
        ok = p["error_mean_m"] <= 11.0 and p["time_mean_s"] < PAPER_ROW[0] \
            and p["completion_rate"] == 1.0
        if best is None or (ok, -p["error_mean_m"]) > (best[0], -best[1]["error_mean_m"]):
            best = (ok, p)
    if best is not None:
        out["dominates_paper_at_nth_over_4"] = {
            "value": {"method": best[1]["method"], "time_mean_s": best[1]["time_mean_s"],
                      "error_mean_m": best[1]["error_mean_m"],
                      "completion_rate": best[1]["completion_rate"]},
            "target": f"a GyroCopter method at N_th/4 = {nth / 4.0:g} m^4: error <= 11 m and "
                      f"time < {PAPER_ROW[0]:g} s, complete (the paper: {PAPER_ROW[0]:g} s, "
                      f"{PAPER_ROW[1]:g} m)",
            "met": bool(best[0])}
    faster("gyrocopter_informative", "dual_antenna", 0.95, 0.0, "informative_vs_dual_antenna",
           f"time <= 0.95 x dual_antenna and error <= dual_antenna's, both complete, at "
           f"N_th = {nth:g} m^4")
    fair = [m for m in FAIR_METHODS if m in methods]
    misses = {m: get(m, "frac_nees_gt_13_8") for m in fair}
    if misses:
        out["confident_misses"] = {
            "value": misses, "target": "frac_nees_gt_13_8 <= 0.02 for every method named",
            "met": all(v is not None and v <= 0.02 for v in misses.values())}
    nees = {m: get(m, "nees_mean") for m in fair}
    if nees:
        out["fair_baselines_nees"] = {
            "value": nees, "target": "mean NEES in [1, 3] for every method named",
            "met": all(v is not None and 1.0 <= v <= 3.0 for v in nees.values())}
    named = [m for m in ("gyrocopter_continuous", "gyrocopter_informative", "dual_antenna")
             if m in methods]
    if named:
        out["completion"] = {"value": {m: get(m, "completion_rate") for m in named},
                             "target": "completion_rate 1.0", "met": complete(*named)}
    dec = get("gyrocopter_informative", "decision_ms_p95")
    if dec is not None:
        out["decision_ms_p95"] = {"value": dec, "target": f"<= {DECISION_MS_MAX:g} ms per "
                                  "decision (5 tags, one core, wall time on this machine)",
                                  "met": dec <= DECISION_MS_MAX}
    if wall_s is not None:
        out["bench_wall_s"] = {"value": wall_s, "target": f"< {BENCH_WALL_MAX_S:g} s on 2 cores",
                               "met": wall_s < BENCH_WALL_MAX_S}
    return out


def pareto_point(method, localized_det, stats):
    """One point of the Pareto view: {method, localized_det_m4, time_mean_s,
    error_mean_m, completion_rate, runs} plus the rest of the method's statistics."""
    head = {"method": method, "localized_det_m4": float(localized_det),
            "time_mean_s": stats["time_mean_s"], "error_mean_m": stats["error_mean_m"],
            "completion_rate": stats["completion_rate"], "runs": stats["runs"]}
    return {**head, **{k: v for k, v in stats.items() if k not in head}}


def _scheduler_address(scheduler):
    if scheduler is None or isinstance(scheduler, str):
        return scheduler
    return getattr(getattr(scheduler, "scheduler", None), "address", str(scheduler))


def run_bench(config, task_fn=run_task, workers=1, scheduler=None, progress=None,
              on_plan=None):
    """Plan, execute and aggregate a bench. Returns (summary dict, task results)."""
    config.validate()
    defaults = scenario_defaults(config.scenario) if task_fn is run_task else None
    plan = plan_tasks(config, defaults)
    if on_plan:
        on_plan(plan)
    t0 = time.time()
    results = execute(plan.tasks, task_fn, workers=workers, scheduler=scheduler,
                      progress=progress)
    wall = time.time() - t0
    methods = {m: aggregate([results[i] for i in idx]) for m, idx in plan.table.items()}
    mobility = [{"sigma_q_m": s, "method": m, **aggregate([results[i] for i in idx])}
                for (s, m), idx in plan.mobility.items()]
    rotation = [{"yaw_rate_deg_s": s, "method": config.rotation_method,
                 **aggregate([results[i] for i in idx])} for s, idx in plan.rotation.items()]
    pareto = [pareto_point(m, d, aggregate([results[i] for i in idx]))
              for (m, d), idx in plan.pareto.items()]
    runs_per_method = config.sets * config.runs
    summary = {
        "runs_per_method": runs_per_method,
        "wall_s": wall,
        "methods": methods,
        "targets": targets(methods, pareto, wall, nth=defaults[2] if defaults else PAPER_NTH_M4),
        "pareto": pareto,
        "mobility": mobility,
        "rotation": rotation,
        "n_tasks": len(plan.tasks),
        "config": config.to_dict(),
        "executor": {"workers": workers, "scheduler": _scheduler_address(scheduler)},
    }
    return summary, results


# --- the scenario suite (issue 21: gyrocopter bench --suite) ------------------------
#
# Every bundled suite scenario (data/scenarios/suite/) with the default configuration
# and with the paper's Algorithm 1, on paired seeds at pulse level, plus IQ-level
# seeds of the default configuration. Pure planning and metrics here; the task
# function (it may run the GNU Radio IQ engine) is mission.suite.run_suite_task.

# suite method -> planner mode: "default" is the mission's default configuration
# (the scenario's planner section, else mission.setup.DEFAULT_PLANNER_MODE, as
# gyrocopter mission), "continuous" the paper's Algorithm 1 (the scenario's planner
# options left out unless its section names that planner); "informative" on request
SUITE_METHODS = {"default": None, "continuous": "continuous", "informative": "informative"}
SUITE_METHODS_DEFAULT = ("default", "continuous")
SUITE_DIR = "suite"
# the suite's per scenario and method metrics (docs/analysis.md "Scenario suite")
SUITE_METRICS = ("completion_rate", "time_mean_s", "error_mean_m", "error_end_mean_m",
                 "nees_mean", "frac_nees_gt_13_8", "coverage95_at_localization",
                 "coverage95_at_end", "suspect_rate")


def suite_scenario_names():
    """Names of the bundled suite scenarios ('suite/<name>', sorted), loadable by
    core.scenario.load_scenario."""
    import glob
    import os

    from ..core.paths import data_path
    return [f"{SUITE_DIR}/{os.path.basename(p)[:-5]}"
            for p in sorted(glob.glob(data_path("scenarios", SUITE_DIR, "*.yaml")))]


@dataclass
class SuiteConfig:
    """A suite run: scenarios x methods x ``sets`` paired pulse-level seeds, plus
    ``iq_sets`` IQ-level seeds (the first sets' seeds) of ``iq_methods``."""
    scenarios: tuple = ()                     # () = every bundled suite scenario
    methods: tuple = SUITE_METHODS_DEFAULT
    sets: int = 3
    iq_sets: int = 1
    iq_methods: tuple = ("default",)
    seed: int = 0
    control_dt_s: float = 0.1
    panels: bool = True                       # keep set 0's missions for the map panels

    def validate(self):
        unknown = [m for m in tuple(self.methods) + tuple(self.iq_methods)
                   if m not in SUITE_METHODS]
        if unknown:
            raise ValueError(f"suite methods: unknown {unknown}; choose from "
                             f"{list(SUITE_METHODS)}")
        for name, lo in (("sets", 1), ("iq_sets", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        return self

    def scenario_names(self):
        return tuple(self.scenarios) or tuple(suite_scenario_names())

    def to_dict(self):
        out = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}
        out["scenarios"] = list(self.scenario_names())
        return out


def suite_key(scenario):
    """'suite/rough_ridges' -> 'rough_ridges' (the JSON key of a suite scenario)."""
    return scenario.rsplit("/", 1)[-1][:-5] if scenario.endswith(".yaml") \
        else scenario.rsplit("/", 1)[-1]


def make_suite_task(config, scenario, method, set_index, fidelity="pulse"):
    """One suite mission as a plain dict: truth_seed = seed + set, seed = seed + 1000
    set (the bench's pairing, one run per set), the scenario's own tag start
    positions and its ``duration_s`` as the time cap."""
    return {"kind": "suite", "scenario": scenario, "method": method,
            "planner_mode": SUITE_METHODS[method], "fidelity": fidelity,
            "set": int(set_index), "truth_seed": int(config.seed + set_index),
            "seed": int(config.seed + 1000 * set_index),
            "control_dt_s": float(config.control_dt_s),
            "panel": bool(config.panels and set_index == 0 and fidelity == "pulse")}


def suite_planner(scenario, method):
    """(planner mode, options) a suite method flies on a scenario
    (mission.setup.scenario_planner): two methods that fly the same share missions."""
    from ..mission.setup import scenario_planner
    mode, options = scenario_planner(load_bench_scenario(scenario), SUITE_METHODS[method])
    return mode, tuple(sorted(options.items()))


def plan_suite_tasks(config):
    """(tasks, {(scenario key, row name): task indices}); IQ rows are '<method>_iq'.

    Methods that fly the same planner with the same options on a scenario (``default``
    and ``informative`` where the scenario names no planner) share their missions:
    each runs once, both rows report it.
    """
    config.validate()
    tasks, rows, index = [], {}, {}

    def add(scenario, method, s, fidelity):
        key = (scenario, suite_planner(scenario, method), s, fidelity)
        if key not in index:
            index[key] = len(tasks)
            tasks.append(make_suite_task(config, scenario, method, s, fidelity))
        return index[key]

    for scenario in config.scenario_names():
        key = suite_key(scenario)
        for method in config.methods:
            rows[(key, method)] = [add(scenario, method, s, "pulse") for s in range(config.sets)]
        for method in config.iq_methods:
            rows[(key, f"{method}_iq")] = [add(scenario, method, s, "iq")
                                          for s in range(config.iq_sets)]
    return tasks, rows


def tag_status(estimate):
    """The status a tag estimate reports: 'suspect' (the tracker's ``status:
    "suspect"`` or ``suspect: true``), 'localized', 'tracking', or 'searching'
    (no estimate)."""
    if not estimate:
        return "searching"
    if estimate.get("status") == "suspect" or estimate.get("suspect"):
        return "suspect"
    if estimate.get("status") is not None:
        return str(estimate["status"])
    return "localized" if estimate.get("localized") else "tracking"


def grown_covariance(cov, sigma_q_m, age_s):
    """A position covariance (2x2 or [xx, xy, yx, yy], m^2) grown by a random walk of
    sigma_q_m per sqrt(s) over age_s s: cov + sigma_q^2 age I (the tracker's motion
    model between the estimate's time and the time it is shown for)."""
    c = np.asarray(cov, dtype=float).reshape(2, 2)
    return c + (float(sigma_q_m) ** 2) * max(0.0, float(age_s)) * np.eye(2)


def inside_95(estimate_xy, cov, truth_xy):
    """True if truth_xy lies inside the 95 % ellipse of (estimate_xy, cov):
    squared Mahalanobis distance <= CHI2_2DOF_95 (core.confidence)."""
    from ..core.confidence import CHI2_2DOF_95
    e = np.asarray(truth_xy, dtype=float)[:2] - np.asarray(estimate_xy, dtype=float)[:2]
    c = np.asarray(cov, dtype=float).reshape(2, 2)
    return bool(float(e @ np.linalg.solve(c, e)) <= CHI2_2DOF_95)


def suite_tag_record(tag, sigma_q_m, end_time_s):
    """One tag of a MissionResult dict as the suite counts it: status at the end,
    error / NEES / 95 % coverage at localization, and at the end the estimate's error
    and coverage with its covariance grown by sigma_q_m to the end (``grown_covariance``)
    if the estimate is older than the truth."""
    final = tag.get("final_estimate") or tag.get("estimate_at_localization")
    status = tag_status(final)
    rec = {"status_end": status, "localized_once": bool(tag.get("localized")),
           "error_m": tag.get("error_m"), "nees": tag.get("nees"),
           "covered_at_localization": None, "error_end_m": None, "covered_at_end": None,
           "detection_rate": tag.get("detection_rate")}
    if tag.get("localized") and tag.get("nees") is not None:
        from ..core.confidence import CHI2_2DOF_95
        rec["covered_at_localization"] = bool(tag["nees"] <= CHI2_2DOF_95)
    truth = tag.get("true_final")
    if final is not None and truth is not None:
        age = float(end_time_s) - float(final["time"])
        cov = grown_covariance(final["cov"], sigma_q_m, age)
        rec["error_end_m"] = float(math.hypot(final["x"] - truth[0], final["y"] - truth[1]))
        rec["covered_at_end"] = inside_95((final["x"], final["y"]), cov, truth)
    return rec


def summarize_suite_mission(result):
    """The numbers the suite needs from a MissionResult dict: every tag's
    ``suite_tag_record``, completion (every tag LOCALIZED at the end, none
    suspect) and the time it took."""
    tracker = (result.get("settings") or {}).get("tracker") or {}
    sigma_q = float(tracker.get("sigma_q", 0.0) or 0.0)
    end = float(result["mission_time_s"])
    tags = [suite_tag_record(t, sigma_q, end) for t in result["tags"]]
    complete = bool(tags) and all(t["status_end"] == "localized" for t in tags)
    return {"complete": complete,
            "time_all_localized_s": result["time_all_localized_s"] if complete else None,
            "mission_time_s": end, "tags": tags, "sigma_q_m": sigma_q,
            "wall_time_s": result["wall_time_s"], "n_tags": len(tags)}


def _se(sd, n):
    return None if sd is None or n < 2 else sd / math.sqrt(n)


def _frac(flags):
    flags = [bool(f) for f in flags if f is not None]
    return float(np.mean(flags)) if flags else None


def aggregate_suite(results):
    """Per scenario and method statistics of suite task results (``SUITE_METRICS``,
    with sd and standard errors of time and errors, and the counts behind them).

    completion_rate: runs whose every tag is LOCALIZED at the end (a suspect tag is
    not complete); time: over complete runs; error_mean_m, nees_mean,
    frac_nees_gt_13_8, coverage95_at_localization: every tag localized during the
    mission, at its localization; error_end_mean_m, coverage95_at_end: every tag
    LOCALIZED at the end, its estimate against the truth at the end with the grown
    covariance; suspect_rate: tags ending suspect over all tags.
    """
    res = [r["result"] for r in results]
    n = len(res)
    times = [r["time_all_localized_s"] for r in res if r["complete"]]
    tags = [t for r in res for t in r["tags"]]
    loc = [t for t in tags if t["localized_once"]]
    end = [t for t in tags if t["status_end"] == "localized"]
    errors = [t["error_m"] for t in loc if t["error_m"] is not None]
    nees = [t["nees"] for t in loc if t["nees"] is not None and math.isfinite(t["nees"])]
    errors_end = [t["error_end_m"] for t in end if t["error_end_m"] is not None]
    tm, ts = _mean_sd(times)
    em, es = _mean_sd(errors)
    eem, ees = _mean_sd(errors_end)
    return {
        "runs": n, "tags": len(tags), "tags_localized": len(loc), "tags_localized_end": len(end),
        "completion_rate": (len(times) / n) if n else None,
        "time_mean_s": tm, "time_sd_s": ts, "time_se_s": _se(ts, len(times)),
        "error_mean_m": em, "error_sd_m": es, "error_se_m": _se(es, len(errors)),
        "error_max_m": max(errors) if errors else None,
        "error_end_mean_m": eem, "error_end_sd_m": ees,
        "error_end_se_m": _se(ees, len(errors_end)),
        "nees_mean": float(np.mean(nees)) if nees else None,
        "frac_nees_gt_13_8": float(np.mean(np.asarray(nees) > NEES_999_2DOF)) if nees else None,
        "coverage95_at_localization": _frac(t["covered_at_localization"] for t in loc),
        "coverage95_at_end": _frac(t["covered_at_end"] for t in end),
        "suspect_rate": (sum(t["status_end"] == "suspect" for t in tags) / len(tags))
        if tags else None,
        "detection_rate": _frac_mean([t["detection_rate"] for t in tags]),
        "wall_mean_s": _mean_sd([r["wall_time_s"] for r in res])[0],
    }


def _frac_mean(values):
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


SUITE_WALL_MAX_S = 1800.0           # --suite under 30 minutes on 2 cores (issue 21)


def run_suite(config, task_fn, workers=1, scheduler=None, progress=None, on_plan=None):
    """Plan, execute (``execute``: serial, process pool or Dask) and aggregate a suite.
    Returns (summary, task results); summary["suite"][scenario][row] holds the
    ``aggregate_suite`` statistics (rows: the methods and '<method>_iq')."""
    tasks, rows = plan_suite_tasks(config)
    if on_plan:
        on_plan(tasks)
    t0 = time.time()
    results = execute(tasks, task_fn, workers=workers, scheduler=scheduler, progress=progress)
    wall = time.time() - t0
    suite = {}
    for (key, row), idx in rows.items():
        if idx:
            suite.setdefault(key, {})[row] = aggregate_suite([results[i] for i in idx])
    summary = {"suite": suite, "wall_s": wall, "n_tasks": len(tasks),
               "config": config.to_dict(),
               "targets": {"suite_wall_s": {"value": wall,
                                            "target": f"< {SUITE_WALL_MAX_S:g} s on 2 cores",
                                            "met": wall < SUITE_WALL_MAX_S}},
               "executor": {"workers": workers, "scheduler": _scheduler_address(scheduler)}}
    return summary, results
