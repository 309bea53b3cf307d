"""Monte Carlo harness (analysis/montecarlo.py, `gyrocopter bench`).

Runs the real closed-loop engine on tiny configurations (short missions),
checks the report tables parse and agree with the JSON, that every method
gets the same paired seeds, and that a local process pool and a Dask
LocalCluster on loopback give the same numbers as a serial run.
"""
import json
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.analysis import montecarlo as mc
from gnuradio.gyrocopter.analysis.report import parse_markdown_table
from gnuradio.gyrocopter.cli.main import main

REQUIRED_KEYS = ("time_mean_s", "time_sd_s", "error_mean_m", "error_sd_m",
                 "completion_rate", "nees_mean", "detection_rate")


def deterministic(result):
    """A task result without its wall-clock timing."""
    r = dict(result["result"])
    r.pop("wall_time_s")
    r.pop("decision_ms", None)          # the informative planner's wall time per decision
    return result["task"], r


def fake_mission(task):
    """Stand-in task function: numbers drawn from the task's own seeds only."""
    rng = np.random.default_rng([task["truth_seed"], task["seed"], len(task["method"])])
    n_tags = 3
    done = rng.random() < 0.8
    times = list(rng.uniform(50, 400, n_tags))
    errors = list(rng.gamma(2.0, 8.0, n_tags))
    return {"task": task, "result": {
        "all_localized": bool(done), "time_all_localized_s": max(times) if done else None,
        "mission_time_s": max(times) if done else task["max_time_s"],
        "tags_localized": n_tags, "n_tags": n_tags, "errors_m": errors,
        "nees": list(rng.chisquare(2, n_tags)), "detection_rates": list(rng.uniform(0.8, 1, n_tags)),
        "times_to_localize_s": times, "wall_time_s": 0.0}}


def test_every_method_gets_the_same_seeds_and_shared_tasks_run_once():
    cfg = mc.BenchConfig(sets=3, runs=2, mobility_sigma_q=(0.0, 2.0),
                         mobility_methods=("gyrocopter_continuous", "dual_antenna"),
                         sweep_sets=2, sweep_runs=2, rotation_speeds=(40.0, 75.0),
                         rotation_scenario="", rotation_sets=2, rotation_runs=1)
    plan = mc.plan_tasks(cfg, scenario_defaults=(2.0, 40.0))
    seeds = {m: sorted((plan.tasks[i]["truth_seed"], plan.tasks[i]["seed"]) for i in idx)
             for m, idx in plan.table.items()}
    first = seeds[cfg.methods[0]]
    assert len(set(first)) == cfg.sets * cfg.runs
    assert all(s == first for s in seeds.values())
    assert len({t for t, _ in first}) == cfg.sets          # one truth seed per set
    # sigma_Q = 2 m and 40 deg/s are the scenario's own settings: reused
    for m in cfg.mobility_methods:
        assert set(plan.mobility[(2.0, m)]) <= set(plan.table[m])
        assert not set(plan.mobility[(0.0, m)]) & set(plan.table[m])
    assert set(plan.rotation[40.0]) <= set(plan.table["gyrocopter_continuous"])
    keys = [mc.task_key(t) for t in plan.tasks]
    assert len(keys) == len(set(keys))
    # on its own scenario (the paper's 4-source rotation study) nothing is shared
    other = mc.plan_tasks(mc.BenchConfig(sets=1, runs=1, mobility_sigma_q=(),
                                         rotation_speeds=(40.0,), rotation_sets=2,
                                         rotation_runs=2), scenario_defaults=(2.0, 40.0))
    rot = [other.tasks[i] for i in other.rotation[40.0]]
    assert len(rot) == 4 and all(t["scenario"] == "field_trial" and t["yaw_rate_deg"] == 40.0
                                 for t in rot)


def test_aggregate_matches_independent_statistics():
    cfg = mc.BenchConfig(sets=4, runs=5, mobility_sigma_q=(), rotation_speeds=())
    summary, results = mc.run_bench(cfg, task_fn=fake_mission)
    for name, stats in summary["methods"].items():
        # the main table: the scenario's own threshold (the Pareto view adds others)
        mine = [r["result"] for r in results if r["task"]["method"] == name
                and r["task"]["localized_det"] is None]
        done = [r["time_all_localized_s"] for r in mine if r["all_localized"]]
        errs = [e for r in mine for e in r["errors_m"]]
        assert stats["runs"] == cfg.sets * cfg.runs == len(mine)
        assert stats["completion_rate"] == pytest.approx(len(done) / len(mine))
        assert stats["time_mean_s"] == pytest.approx(np.mean(done))
        assert stats["time_sd_s"] == pytest.approx(np.std(done, ddof=1))
        assert stats["error_mean_m"] == pytest.approx(np.mean(errs))
        assert stats["nees_mean"] == pytest.approx(np.mean([x for r in mine for x in r["nees"]]))
    assert summary["runs_per_method"] == cfg.sets * cfg.runs


def test_process_pool_equals_serial():
    cfg = mc.BenchConfig(sets=2, runs=3, methods=("gyrocopter_continuous", "dual_antenna"),
                         mobility_sigma_q=(), rotation_speeds=())
    serial, rs = mc.run_bench(cfg, task_fn=fake_mission, workers=1)
    pooled, rp = mc.run_bench(cfg, task_fn=fake_mission, workers=2)
    assert [deterministic(r) for r in rs] == [deterministic(r) for r in rp]
    assert serial["methods"] == pooled["methods"]


def test_pareto_points_aggregate_their_own_threshold_and_targets_say_what_is_met():
    cfg = mc.BenchConfig(sets=2, runs=3, mobility_sigma_q=(), rotation_speeds=(),
                         pareto_thresholds=(2e4, 5e3))
    summary, results = mc.run_bench(cfg, task_fn=fake_mission)
    points = {(p["method"], p["localized_det_m4"]): p for p in summary["pareto"]}
    assert set(points) == {(m, d) for m in cfg.pareto_methods for d in (2e4, 5e3)}
    for (method, det), p in points.items():
        mine = [r["result"] for r in results if r["task"]["method"] == method
                and r["task"]["localized_det"] == det]
        done = [r["time_all_localized_s"] for r in mine if r["all_localized"]]
        assert p["runs"] == cfg.sets * cfg.runs == len(mine)
        assert p["completion_rate"] == pytest.approx(len(done) / len(mine))
        assert p["time_mean_s"] == pytest.approx(np.mean(done))
        assert p["error_mean_m"] == pytest.approx(np.mean([e for r in mine for e in r["errors_m"]]))
    t = summary["targets"]
    ratio = (summary["methods"]["gyrocopter_informative"]["time_mean_s"]
             / summary["methods"]["gyrocopter_continuous"]["time_mean_s"])
    assert t["informative_vs_continuous"]["value"]["time_ratio"] == pytest.approx(ratio)
    # the stand-in completes 80 % of runs: a completion target cannot be met
    assert t["completion"]["met"] is False
    assert all(isinstance(v["met"], bool) and "target" in v for v in t.values())


def test_bad_config_names_the_parameter():
    with pytest.raises(ValueError, match="methods"):
        mc.BenchConfig(methods=("gyrocopter_fast",)).validate()
    with pytest.raises(ValueError, match="sets"):
        mc.BenchConfig(sets=0).validate()


def test_tiny_bench_cli_completes_and_table_parses(tmp_path, capsys):
    out = tmp_path / "bench"
    argv = ["bench", "-o", str(out), "--sets", "2", "--runs", "2", "--max-time", "45",
            "--sigma-q", "0,2", "--mobility-methods", "gyrocopter_continuous",
            "--rotation-speeds", "40,75", "--sweep-sets", "1", "--sweep-runs", "1",
            "--rotation-sets", "1", "--rotation-runs", "1",
            "--workers", "2", "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["runs_per_method"] == 4
    assert summary["wall_s"] > 0
    assert set(summary["methods"]) == set(mc.METHODS)
    for stats in summary["methods"].values():
        assert all(k in stats for k in REQUIRED_KEYS)
        assert 0.0 <= stats["completion_rate"] <= 1.0
        assert stats["detection_rate"] is None or 0.0 <= stats["detection_rate"] <= 1.0
    rows = parse_markdown_table((out / "bench.md").read_text())
    assert [r["method"] for r in rows] == list(summary["methods"])
    for r in rows:
        assert int(r["runs"]) == 4
        cr = summary["methods"][r["method"]]["completion_rate"]
        assert r["completion"] == f"{100 * cr:.0f}%"
    assert rows[[r["method"] for r in rows].index("dual_antenna")]["paper time (s)"] == "304 +- 54"
    # paired: every method ran the same (truth_seed, seed) pairs
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    pairs = {}
    for r in runs:
        if r["task"]["sigma_q_m"] is None and r["task"]["yaw_rate_deg"] is None:
            pairs.setdefault(r["task"]["method"], set()).add(
                (r["task"]["truth_seed"], r["task"]["seed"]))
    assert len({frozenset(p) for p in pairs.values()}) == 1
    for name in ("bench_table.csv", "bench_mobility.csv", "bench_rotation.csv",
                 "bench_table.png", "bench_mobility.png", "bench_rotation.png"):
        assert (out / name).stat().st_size > 0
    assert {r["sigma_q_m"] for r in summary["mobility"]} == {0.0, 2.0}
    assert {r["yaw_rate_deg_s"] for r in summary["rotation"]} == {40.0, 75.0}
    # never overwrite silently
    assert main(argv) == 2
    assert "not empty" in capsys.readouterr().err


@pytest.fixture
def local_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None,
                                       memory_limit="1GiB", silence_logs=40)
    try:
        yield cluster
    finally:
        cluster.close()


def test_dask_gives_the_same_numbers_as_local(local_cluster):
    cfg = mc.BenchConfig(sets=2, runs=1, methods=("gyrocopter_continuous", "rotation_for_bearing"),
                         max_time_s=40.0, mobility_sigma_q=(0.0,),
                         mobility_methods=("gyrocopter_continuous",), sweep_sets=1,
                         sweep_runs=1, rotation_speeds=(75.0,), rotation_sets=1,
                         rotation_runs=1)
    local, rl = mc.run_bench(cfg, workers=1)
    dask, rd = mc.run_bench(cfg, scheduler=local_cluster.scheduler_address)
    assert [deterministic(r) for r in rl] == [deterministic(r) for r in rd]
    strip = lambda stats: {k: v for k, v in stats.items()
                           if k not in ("wall_mean_s", "decision_ms_p95")}
    for name in cfg.methods:
        assert strip(local["methods"][name]) == strip(dask["methods"][name])
    assert dask["executor"]["scheduler"] == local_cluster.scheduler_address
    # the missions really ran (pulses were heard)
    assert all(math.isfinite(r["result"]["mission_time_s"]) and r["result"]["detection_rates"]
               for r in rd)
