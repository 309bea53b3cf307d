"""examples/bench_mission.py end to end on a tiny configuration: the IQ-level
seeds and the pulse level on the same seeds (docs/planner.md "Numbers")."""
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "examples", "bench_mission.py")


@pytest.mark.parametrize("planner", ["continuous", "informative"])
def test_bench_mission_reports_every_iq_seed_beside_the_pulse_level(planner):
    proc = subprocess.run([sys.executable, SCRIPT, "--iq-seeds", "2", "--max-time", "12",
                           "--mc", "1", "--planner", planner, "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["iq_seeds"] == [0, 1]
    assert len(out["iq_tags_localized"]) == len(out["pulse_tags_localized_same_seeds"]) == 2
    # 12 s is too short to localize all five tags: every run counts at the cap
    assert out["iq_mean_time_s"] == pytest.approx(12.0, abs=0.2)
    assert out["pulse_mean_time_s_same_seeds"] == pytest.approx(12.0, abs=0.2)
    assert out["realtime_factor_iq"] > 0 and out["mc_runs"] == 1
    for key in ("iq_mean_error_m", "pulse_mean_error_m_same_seeds"):
        assert key in out and (out[key] is None or out[key] >= 0.0)
