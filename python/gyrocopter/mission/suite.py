"""One mission of the scenario suite, and its map panels (gyrocopter bench --suite).

analysis.montecarlo plans the suite (``plan_suite_tasks``: every suite scenario,
the default configuration and Algorithm 1, paired seeds, pulse and IQ level) and
aggregates it (``aggregate_suite``); ``run_suite_task`` here runs one task with
the pulse-level engine (mission.pulse_engine) or the IQ-level GNU Radio chain
(mission.iq_engine, imported only for an IQ task) and summarizes it
(``summarize_suite_mission``). It is a top-level function of plain-dict tasks, so
a process pool and Dask run it like the bench's ``run_task``. The scenario's
estimator and planner sections apply as in ``gyrocopter mission``
(mission.setup); the time cap is the scenario's ``duration_s`` and the tags
start where the scenario puts them. docs/analysis.md "Scenario suite".
"""
from __future__ import annotations

import os

from ..analysis.montecarlo import load_bench_scenario, suite_key, summarize_suite_mission

# the map of one mission per scenario and method: the paths are kept at this rate
PANEL_PATH_RATE_HZ = 0.5


def run_suite_task(task):
    """Run one suite task; returns {"task", "result"} (and "panel": the mission's
    result dict for the maps when the task asks for it)."""
    scenario = load_bench_scenario(task["scenario"])
    kwargs = dict(method="pseudo_bearing", planner_mode=task["planner_mode"],
                  seed=task["seed"], truth_seed=task["truth_seed"],
                  max_time_s=float(scenario.duration_s))
    if task["fidelity"] == "iq":
        from .iq_engine import run_iq_mission
        result = run_iq_mission(scenario, **kwargs)
    else:
        from .pulse_engine import run_mission
        result = run_mission(scenario, control_dt_s=task["control_dt_s"],
                             path_rate_hz=PANEL_PATH_RATE_HZ, **kwargs)
    d = result.to_dict()
    out = {"task": task, "result": summarize_suite_mission(d)}
    if task.get("panel"):
        out["panel"] = {k: d[k] for k in ("method", "planner_mode", "seed", "tags", "results",
                                           "true_tracks", "vehicle_path", "origin",
                                           "time_all_localized_s", "tags_localized",
                                           "scenario")}
    return out


def write_suite_panels(results, out_dir):
    """One PNG per suite scenario (suite_<name>.png): a map per method of its first
    seed's mission (terrain, true tracks, vehicle path, estimates with their 95 %
    ellipses, mission.mission_map.draw_mission). Returns the paths written."""
    from ..analysis import maps
    from ..sim.pulse_level import PulseLevelSimulator
    from .mission_map import draw_mission
    by_scenario = {}
    for r in results:
        if r.get("panel"):
            by_scenario.setdefault(r["task"]["scenario"], []).append(r)
    plt = maps.agg_pyplot()
    paths = []
    for name, runs in by_scenario.items():
        sc = load_bench_scenario(name)
        terrain = PulseLevelSimulator(sc).terrain
        fig, axes = plt.subplots(1, len(runs), figsize=(7.5 * len(runs), 8.5), dpi=90,
                                 squeeze=False)
        for ax, r in zip(axes[0], runs):
            title = f"{suite_key(name)}: {r['task']['method']} ({r['panel']['planner_mode']})"
            draw_mission(ax, r["panel"], terrain=terrain, area=sc.area.as_tuple(), title=title,
                         polygon=sc.area.polygon)
        fig.tight_layout()
        path = os.path.join(out_dir, f"suite_{suite_key(name)}.png")
        tmp = path + ".part.png"
        fig.savefig(tmp, bbox_inches="tight")
        plt.close(fig)
        os.replace(tmp, path)
        paths.append(path)
    return paths
