"""Checkpoints of the tracker and the planner (recordings/checkpoint.py): written
atomically by a worker thread, restored on another receiver clock through UTC,
beliefs propagated by the motion model across the gap."""
import os
import time

import numpy as np
import pmt
import pytest

from gnuradio.gyrocopter.estimation import MultiTagTracker, TrackerConfig
from gnuradio.gyrocopter.planning.planner import Planner
from gnuradio.gyrocopter.recordings import checkpoint as ckpt
from gnuradio.gyrocopter.testing.pulses import PulseSynth, gyrating_line_poses

AREA = (0.0, 1000.0, 0.0, 1000.0)


def fed_tracker(n_particles=3000, n_tags=2, seconds=60, seed=1):
    tr = MultiTagTracker(TrackerConfig(n_particles=n_particles, seed=seed, area=AREA,
                                       n_tags=n_tags))
    rng = np.random.default_rng(seed)
    times = np.arange(seconds, dtype=float)
    poses = gyrating_line_poses(times, (100.0, 300.0), (8.0, 0.0))
    synth = PulseSynth(rng=rng)
    for k in range(seconds):
        for tag, xy in enumerate([(400.0, 600.0), (700.0, 200.0)][:n_tags]):
            tr.process_pulse(synth.pulse(tag, times[k], xy, poses[k]))
    return tr


def test_a_tracker_checkpoint_restores_every_belief_on_a_new_clock(tmp_path):
    tr = fed_tracker()
    path = str(tmp_path / ckpt.TRACKER_FILE)
    ckpt.write_tracker_checkpoint(path, tr.checkpoint_state(), clock_epoch=1.7e9)
    state, header = ckpt.read_tracker_checkpoint(path)
    assert header["state_time"] == pytest.approx(59.0)
    # the next flight's receiver clock started 500 s (UTC) after this one's
    shift = ckpt.time_shift_s(header, 1.7e9 + 500.0)
    assert shift == -500.0
    new = MultiTagTracker(TrackerConfig(n_particles=3000, seed=7, area=AREA, n_tags=2))
    new.restore_state(state, shift)
    for a, b in zip(tr.estimates(), new.estimates()):
        assert b["time"] == pytest.approx(a["time"] - 500.0)
        assert (b["x"], b["y"]) == pytest.approx((a["x"], a["y"]), abs=1e-9)
        assert b["cov"] == pytest.approx(a["cov"], rel=1e-9)
        assert b["localized"] == a["localized"] and b["n_updates"] == a["n_updates"]
    # across the gap the motion model spreads the belief: cov grows by sigma_q^2 * dt
    f = new.filter(0)
    before = np.array(f.estimate()["cov"]).reshape(2, 2)
    f.pf.predict_to(f.pf.time + 100.0)
    after = np.array(f.estimate()["cov"]).reshape(2, 2)
    grown = np.diag(after - before)
    assert grown == pytest.approx([2.0 ** 2 * 100.0] * 2, rel=0.15)


def test_a_checkpoint_of_another_particle_count_is_resampled(tmp_path):
    tr = fed_tracker(n_particles=4000, n_tags=1)
    small = MultiTagTracker(TrackerConfig(n_particles=1000, seed=2, area=AREA, n_tags=1))
    small.restore_state(tr.checkpoint_state())
    a, b = tr.estimate(0), small.estimate(0)
    assert small.filter(0).pf.particles.shape == (1000, 2)
    sd = np.sqrt(np.max(np.linalg.eigvalsh(np.array(a["cov"]).reshape(2, 2))))
    assert np.hypot(a["x"] - b["x"], a["y"] - b["y"]) < 0.5 * sd


def test_a_bad_checkpoint_is_an_error_naming_the_file(tmp_path):
    bad = tmp_path / ckpt.TRACKER_FILE
    bad.write_bytes(b"not an npz")
    with pytest.raises(ValueError, match=str(bad)):
        ckpt.read_tracker_checkpoint(str(bad))
    with pytest.raises(FileNotFoundError):
        ckpt.checkpoint_file(str(tmp_path / "nowhere"), ckpt.PLANNER_FILE)


def planner_flown(seconds=40):
    pl = Planner(area=AREA, n_tags=2, silent_timeout_s=5.0, silent_radius_m=500.0)
    pose = {"time": 0.0, "x": 100.0, "y": 100.0, "z": 50.0, "yaw": 0.0, "vx": 0.0, "vy": 0.0,
            "vz": 0.0, "yaw_rate": 0.0}
    est = {"tag": 1, "time": 1.0, "x": 300.0, "y": 300.0, "cov": np.array([100.0, 0, 0, 100.0]),
           "det_cov": 1e4, "localized": False, "n_eff": 100.0, "n_updates": 3}
    for k in range(seconds * 10):
        t = 0.1 * k
        if k == 20:
            pl.update_estimate(est)
        pl.setpoint(dict(pose, time=t, x=100.0 + t, y=100.0 + t), t)
    return pl


def test_a_planner_checkpoint_keeps_home_set_aside_tags_and_searched_ground(tmp_path):
    pl = planner_flown()
    state = pl.checkpoint_state()
    assert state["home"][:2] == [100.0, 100.0]
    assert state["silent"] == {"1": 1.0}            # tag 1 was set aside near its mean
    path = str(tmp_path / ckpt.PLANNER_FILE)
    ckpt.write_planner_checkpoint(path, state, clock_epoch=1.7e9)
    loaded, header = ckpt.read_planner_checkpoint(path)
    new = Planner(area=AREA, n_tags=2, silent_timeout_s=5.0, silent_radius_m=500.0)
    new.restore_state(loaded, ckpt.time_shift_s(header, 1.7e9 + 40.0))
    again = new.checkpoint_state()
    assert again["home"] == state["home"] and again["n_silent"] == state["n_silent"]
    assert again["silent"] == {"1": pytest.approx(1.0 - 40.0)}
    assert again["beliefs"]["1"]["time"] == pytest.approx(1.0 - 40.0)
    assert again["waypoint_index"] == state["waypoint_index"]
    assert again["waypoints"] == state["waypoints"]


def test_the_writer_thread_writes_the_newest_state_and_counts_errors(tmp_path):
    seen = []

    def slow_write(path, state):
        time.sleep(0.05)
        seen.append(state)
        ckpt.write_planner_checkpoint(path, {"n": state}, 0.0)

    w = ckpt.CheckpointWriter(str(tmp_path / "c.json"), slow_write, period_s=1e-9)
    for n in range(20):
        w.submit(n)                    # never waits for the slow write
    w.close()
    assert seen[-1] == 19 and len(seen) < 20        # intermediate states were replaced
    assert ckpt.read_planner_checkpoint(str(tmp_path / "c.json"))[0] == {"n": 19}
    assert not [n for n in os.listdir(tmp_path) if ".tmp" in n]
    (tmp_path / "a_file").write_text("x")      # a folder that cannot be made
    broken = ckpt.CheckpointWriter(str(tmp_path / "a_file" / "c.json"),
                                   lambda p, s: ckpt.write_planner_checkpoint(p, s, 0.0))
    broken.close({"x": 1})
    assert broken.n_errors == 1 and "a_file" in broken.last_error


def test_the_tracker_block_checkpoints_and_resumes(tmp_path):
    from gnuradio import gr

    from gnuradio.gyrocopter import tracker
    from gnuradio.gyrocopter.pmtdict import to_pmt
    path = str(tmp_path / ckpt.TRACKER_FILE)
    blk = tracker(TrackerConfig(n_particles=2000, seed=3, area=AREA, n_tags=1),
                  checkpoint_path=path, checkpoint_s=0.01, clock_epoch=1000.0)
    rng = np.random.default_rng(5)
    poses = gyrating_line_poses(np.arange(20.0), (100.0, 300.0), (8.0, 0.0))
    synth = PulseSynth(rng=rng)
    from gnuradio.gyrocopter.message_collector import message_collector
    tb = gr.top_block()
    sink = message_collector()
    tb.msg_connect(blk, "estimates", sink, "in")
    tb.start()
    for k in range(20):
        blk.to_basic_block()._post(pmt.intern("pulses"),
                                   to_pmt(synth.pulse(0, float(k), (400.0, 600.0), poses[k])))
    deadline = time.monotonic() + 60
    while blk.n_estimates < 20 and time.monotonic() < deadline:
        time.sleep(0.02)
    tb.stop()
    tb.wait()
    blk.stop()
    assert blk.checkpointer.n_written >= 1 and blk.checkpointer.n_errors == 0
    resumed = tracker(TrackerConfig(n_particles=2000, seed=9, area=AREA, n_tags=1),
                      resume_from=str(tmp_path), clock_epoch=1010.0)
    a, b = blk.estimates()[0], resumed.estimates()[0]
    assert b["time"] == pytest.approx(a["time"] - 10.0)
    assert (b["x"], b["y"]) == pytest.approx((a["x"], a["y"]))
