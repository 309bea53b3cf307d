"""The tag characterization target of issue 25 (docs/detector.md "Tags
characterized in flight"), through the pulse detector and the tag_state block
fed back, on examples/bench_tag_state.py's simulated collar: 10 minutes, its
carrier drifting 3 kHz (0 to +3000 Hz, quadratic: beyond the detector's
+-2 kHz search band after ~490 s), its period switching from 1.0 s to 1.5 s
at 300 s, 20 dB pulses. The carrier is tracked within 50 Hz, the period
within 5 ms (outside the switch's transition), the switch announced within
10 periods and no other, and no pulse is lost: every one the simulator sent
is found, and none the fixed channel found is missed with the feedback."""
import importlib.util
import os
import types

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "examples", "bench_tag_state.py")


def _bench():
    spec = importlib.util.spec_from_file_location("bench_tag_state", SCRIPT)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_a_drifting_switching_collar_is_characterized_and_keeps_every_pulse():
    bench = _bench()
    args = types.SimpleNamespace(duration=600.0, samp_rate=50e3, enr_db=20.0, fold_pulses=1,
                                 seed=1)
    r = bench.run_case(1500.0, args)            # the bench's 'beyond' case
    print(r)                                     # the figures (pytest -s)
    assert r["lockstep_timeouts_with_feedback"] == 0
    assert r["carrier_max_error_hz"] <= 50.0, r
    assert r["period_max_error_s"] <= 0.005, r
    assert r["switch_announced_periods"] is not None and r["switch_announced_periods"] <= 10.0, r
    assert r["false_switches"] == 0, r
    assert r["pulses_with_feedback"] == r["pulses_truth"], r
    assert r["pulses_lost_to_feedback"] == 0, r
    # the fixed channel loses the pulses beyond its band: the feedback is what keeps them
    assert r["pulses_without_feedback"] < r["pulses_truth"] - 50, r
    assert r["channel_retunes"] >= 4, r
