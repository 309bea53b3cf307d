#!/usr/bin/env python
#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""QA for the planner and vehicle_simulator blocks: setpoints from estimates and poses,
malformed messages dropped, and the two closing a loop on sample time.

No test depends on the order in which messages posted to two ports are handled, or
on thread timing: messages meant for two ports are given to the block's handlers
in order from the test thread (the flowgraph runs only to carry the outputs to a
message_debug), and every wait is on an observable condition with a generous
deadline, never a sleep."""

import math
import time

import numpy as np
import pmt
from gnuradio import blocks, gr, gr_unittest

from gnuradio.gyrocopter import planner, vehicle_simulator
from gnuradio.gyrocopter.core.messages import validate_setpoint
from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt


def estimate(tag, x, y, localized=False):
    return {"tag": tag, "time": 0.0, "x": x, "y": y, "cov": [400.0, 0.0, 0.0, 400.0],
            "det_cov": 1.6e5, "localized": localized, "n_eff": 100.0, "n_updates": 10}


def pose(t, x=500.0, y=500.0):
    return {"time": t, "x": x, "y": y, "z": 30.0, "yaw": 0.0}


class counting_vehicle(vehicle_simulator):
    """vehicle_simulator that counts the setpoints its handler has taken."""

    def __init__(self, **kw):
        vehicle_simulator.__init__(self, **kw)
        self.n_handled = 0

    def _on_setpoint(self, msg):
        vehicle_simulator._on_setpoint(self, msg)
        self.n_handled += 1


class lockstep(gr.sync_block):
    """Back-pressure for a closed loop in a test: passes the stream one pose period at a
    time, each only once ``ready()`` (the vehicle consumed everything passed and has
    handled the answer to every pose), so sample time never runs ahead of the planner
    and the result does not depend on thread timing or CPU speed."""

    def __init__(self, samples_per_step, ready, timeout_s=60.0):
        gr.sync_block.__init__(self, name="lockstep", in_sig=[np.complex64],
                               out_sig=[np.complex64])
        self.samples_per_step = int(samples_per_step)
        self.ready = ready
        self.timeout_s = timeout_s
        self.passed = 0
        self.timed_out = False

    def work(self, input_items, output_items):
        in_step = self.passed % self.samples_per_step
        if in_step == 0:
            deadline = time.monotonic() + self.timeout_s
            while not self.ready():
                if time.monotonic() > deadline:
                    self.timed_out = True
                    return -1  # end the flowgraph: the test fails on timed_out
                time.sleep(0.0002)
        n = min(len(input_items[0]), len(output_items[0]), self.samples_per_step - in_step)
        output_items[0][:n] = input_items[0][:n]
        self.passed += n
        return n


class qa_planner(gr_unittest.TestCase):

    def setUp(self):
        self.tb = gr.top_block()

    def tearDown(self):
        self.tb = None

    def wait_for(self, predicate, timeout=30.0):
        """Wait on an observable condition (generous deadline: a loaded machine is slow)."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                self.fail(f"condition not met within {timeout} s")
            time.sleep(0.01)

    def post(self, block, port, msg):
        block.to_basic_block()._post(pmt.intern(port), msg)

    def collect(self, pl):
        """Run a flowgraph that carries the planner's setpoints to a message_debug."""
        dbg = blocks.message_debug()
        self.tb.msg_connect(pl, "setpoints", dbg, "store")
        self.tb.start()
        return dbg

    def stop(self):
        self.tb.stop()
        self.tb.wait()

    def test_setpoints_toward_nearest_tag_and_malformed_dropped(self):
        pl = planner(mode="continuous", area=(0.0, 1000.0, 0.0, 1000.0), altitude=30.0, watchdog=False)
        dbg = self.collect(pl)
        # estimates and poses go to two ports: hand them to the handlers in order
        pl._on_estimate(to_pmt(estimate(0, 900.0, 500.0)))             # 400 m east
        pl._on_estimate(to_pmt(estimate(1, 500.0, 200.0)))             # 300 m south
        pl._on_estimate(pmt.intern("not a dict"))
        pl._on_estimate(to_pmt({"tag": 2, "x": 1.0}))
        for k in range(60):                                           # 6 s at 10 Hz
            pl._on_pose(to_pmt(pose(0.1 * k)))
        pl._on_pose(to_pmt({"time": 7.0, "x": 1.0}))                  # malformed
        self.wait_for(lambda: dbg.num_messages() >= 60)
        self.stop()
        self.assertEqual(dbg.num_messages(), 60)
        self.assertEqual(pl.n_dropped, 3)
        last = validate_setpoint(from_pmt(dbg.get_message(59)))
        self.assertEqual(last["target_tag"], 1)
        self.assertEqual(last["mode"], "continuous")
        self.assertAlmostEqual(last["vy"], -10.0, places=3)            # south at v
        self.assertAlmostEqual(last["yaw_rate"], math.radians(40.0))

    def test_setpoints_through_the_ports(self):
        # the message ports themselves, one port at a time (no cross-port order)
        pl = planner(mode="continuous", area=(0.0, 1000.0, 0.0, 1000.0), altitude=30.0, watchdog=False)
        dbg = self.collect(pl)
        self.post(pl, "estimates", to_pmt(estimate(1, 500.0, 200.0)))
        self.post(pl, "estimates", pmt.intern("not a dict"))
        self.wait_for(lambda: pl.n_dropped == 1)     # same port: the estimate came first
        for k in range(20):
            self.post(pl, "pose", to_pmt(pose(0.1 * k)))
        self.wait_for(lambda: dbg.num_messages() >= 20)
        self.stop()
        last = validate_setpoint(from_pmt(dbg.get_message(19)))
        self.assertEqual((last["mode"], last["target_tag"]), ("continuous", 1))

    def test_output_rate_limits_setpoints_per_pose_time(self):
        pl = planner(output_rate_hz=2.0, watchdog=False)
        dbg = self.collect(pl)
        for k in range(50):                                           # 2 s at 25 Hz
            pl._on_pose(to_pmt(pose(0.04 * k)))
        self.wait_for(lambda: dbg.num_messages() >= pl.n_setpoints)
        self.stop()
        self.assertIn(dbg.num_messages(), (4, 5))
        self.assertEqual(dbg.num_messages(), pl.n_setpoints)

    def test_watchdog_holds_when_poses_stop(self):
        pl = planner(mode="continuous", pose_timeout_s=0.3, replan_s=0.1, watchdog=True)
        dbg = self.collect(pl)
        pl._on_estimate(to_pmt(estimate(0, 900.0, 500.0)))
        pl._on_pose(to_pmt(pose(0.0)))    # its setpoint leaves before any watchdog hold
        self.wait_for(lambda: dbg.num_messages() >= 3)
        self.stop()
        modes = [from_pmt(dbg.get_message(i))["mode"] for i in range(dbg.num_messages())]
        self.assertEqual(modes[0], "continuous")
        self.assertEqual(modes[-1], "hold")
        self.assertEqual(set(modes[1:]), {"hold"})

    def test_watchdog_tick_on_explicit_wall_time(self):
        # the watchdog's decision, without its thread: hold only after pose_timeout_s
        pl = planner(pose_timeout_s=0.3, replan_s=0.1, watchdog=False)
        self.assertIsNone(pl._watchdog_tick(time.monotonic()))        # no pose yet
        pl._on_estimate(to_pmt(estimate(0, 900.0, 500.0)))
        pl._on_pose(to_pmt(pose(4.0)))
        t_pose = pl._last_pose_wall
        self.assertIsNone(pl._watchdog_tick(t_pose + 0.2))
        hold = validate_setpoint(pl._watchdog_tick(t_pose + 2.0))
        self.assertEqual(hold["mode"], "hold")
        self.assertAlmostEqual(hold["time"], 6.0)
        self.assertEqual(pl.n_setpoints, 2)

    def test_absurd_estimate_dropped_and_handler_errors_caught(self):
        pl = planner(area=(0.0, 1000.0, 0.0, 1000.0), altitude=30.0, watchdog=False)
        dbg = self.collect(pl)
        pl._on_estimate(to_pmt(estimate(0, 1e308, 1e308)))   # schema-valid, absurd
        real_setpoint = pl.planner.setpoint
        calls = {"n": 0}

        def flaky(p, now):
            calls["n"] += 1
            if calls["n"] == 3:
                raise RuntimeError("boom")   # a bug deep inside must not kill the handler
            return real_setpoint(p, now)

        pl.planner.setpoint = flaky
        for k in range(10):
            pl._on_pose(to_pmt(pose(0.1 * k)))
        self.wait_for(lambda: dbg.num_messages() >= 9)
        self.stop()
        self.assertEqual((pl.n_dropped, pl.n_errors, dbg.num_messages()), (1, 1, 9))
        for i in range(9):
            sp = validate_setpoint(from_pmt(dbg.get_message(i)))   # finite
            self.assertEqual(sp["mode"], "search")

    def test_closed_loop_with_vehicle_simulator_on_sample_time(self):
        samp_rate = 1000.0
        duration_s = 30.0
        src = blocks.null_source(gr.sizeof_gr_complex)
        head = blocks.head(gr.sizeof_gr_complex, int(duration_s * samp_rate))
        veh = counting_vehicle(samp_rate=samp_rate, x=500.0, y=500.0, z=30.0,
                               pose_rate_hz=10.0)
        pl = planner(mode="continuous", area=(0.0, 1000.0, 0.0, 1000.0), altitude=30.0, watchdog=False)
        # one setpoint per pose (both 10 Hz), handled by the vehicle before it goes on
        gate = lockstep(samp_rate / 10.0, lambda: veh._samples == gate.passed
                        and veh.n_handled >= veh.n_poses)
        dbg = blocks.message_debug()
        self.tb.connect(src, head, gate, veh)
        self.tb.msg_connect(veh, "pose", pl, "pose")
        self.tb.msg_connect(pl, "setpoints", veh, "setpoints")
        self.tb.msg_connect(veh, "pose", dbg, "store")
        pl._on_estimate(to_pmt(estimate(0, 500.0, 900.0)))   # 400 m north, before any pose
        self.tb.start()
        self.tb.wait()
        self.assertFalse(gate.timed_out)
        self.assertGreaterEqual(dbg.num_messages(), int(duration_s * 10.0))
        last = from_pmt(dbg.get_message(dbg.num_messages() - 1))
        self.assertAlmostEqual(last["time"], duration_s, delta=0.2)
        # flew north at about 10 m/s (acceleration and lag cost a few metres)
        self.assertAlmostEqual(last["x"], 500.0, delta=5.0)
        self.assertGreater(last["y"], 500.0 + 200.0)
        self.assertLess(last["y"], 500.0 + 10.0 * duration_s + 1.0)
        self.assertAlmostEqual(last["yaw_rate"], math.radians(40.0), delta=0.01)

    def test_vehicle_stops_after_setpoint_timeout_on_sample_time(self):
        samp_rate = 1000.0
        src = blocks.null_source(gr.sizeof_gr_complex)
        head = blocks.head(gr.sizeof_gr_complex, int(10.0 * samp_rate))
        throttle = blocks.throttle(gr.sizeof_gr_complex, 20 * samp_rate)
        veh = vehicle_simulator(samp_rate=samp_rate, x=0.0, y=0.0, z=30.0, pose_rate_hz=10.0,
                                setpoint_timeout_s=3.0)
        dbg = blocks.message_debug()
        self.tb.connect(src, head, throttle, veh)
        self.tb.msg_connect(veh, "pose", dbg, "store")
        # the setpoint arrives at sample time 0 whatever the thread timing
        veh._on_setpoint(to_pmt({"time": 0.0, "vx": 5.0, "vy": 0.0, "vz": 0.0,
                                 "yaw_rate": 0.5, "mode": "continuous", "target_tag": 0}))
        veh._on_setpoint(to_pmt({"time": 0.0, "vx": "fast"}))                 # malformed
        self.tb.start()
        self.tb.wait()
        poses = [from_pmt(dbg.get_message(i)) for i in range(dbg.num_messages())]
        t_sp = next(p["time"] for p in poses if p["vx"] > 0.1)        # setpoint arrived
        moving = [p for p in poses if t_sp + 1.5 < p["time"] < t_sp + 2.9]
        stopped = [p for p in poses if p["time"] > t_sp + 3.1 + 3.0]
        self.assertTrue(moving and stopped)
        self.assertAlmostEqual(moving[-1]["vx"], 5.0, delta=0.3)
        self.assertLess(abs(stopped[-1]["vx"]), 0.05)
        self.assertLess(abs(stopped[-1]["yaw_rate"]), 0.01)
        self.assertEqual(veh.n_dropped, 1)
        # it covered about 3 s at 5 m/s before stopping (lag and deceleration add ~3 m)
        self.assertGreater(stopped[-1]["x"], 12.0)
        self.assertLess(stopped[-1]["x"], 22.0)

    def test_bad_parameters_name_themselves(self):
        # the default planner is the information-driven one (docs/planner.md "The default")
        self.assertEqual(planner(watchdog=False).planner.mode, "informative")
        with self.assertRaisesRegex(ValueError, "mode"):
            planner(mode="fastest")
        with self.assertRaisesRegex(ValueError, "output_rate_hz"):
            planner(output_rate_hz=0.0)
        with self.assertRaisesRegex(ValueError, "samp_rate"):
            vehicle_simulator(samp_rate=0.0)


if __name__ == "__main__":
    gr_unittest.run(qa_planner)
