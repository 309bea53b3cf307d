#!/usr/bin/env python
#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""QA for the planner and vehicle_simulator blocks: setpoints from estimates and poses,
malformed messages dropped, and the two closing a loop on sample time."""

import math
import time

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


class qa_planner(gr_unittest.TestCase):

    def setUp(self):
        self.tb = gr.top_block()

    def tearDown(self):
        self.tb = None

    def wait_for(self, predicate, timeout=10.0):
        deadline = time.time() + timeout
        while time.time() < deadline and not predicate():
            time.sleep(0.01)

    def post(self, block, port, msg):
        block.to_basic_block()._post(pmt.intern(port), msg)

    def test_setpoints_toward_nearest_tag_and_malformed_dropped(self):
        pl = planner(area=(0.0, 1000.0, 0.0, 1000.0), altitude=30.0, watchdog=False)
        dbg = blocks.message_debug()
        self.tb.msg_connect(pl, "setpoints", dbg, "store")
        self.tb.start()
        self.post(pl, "estimates", to_pmt(estimate(0, 900.0, 500.0)))   # 400 m east
        self.post(pl, "estimates", to_pmt(estimate(1, 500.0, 200.0)))   # 300 m south
        self.post(pl, "estimates", pmt.intern("not a dict"))
        self.post(pl, "estimates", to_pmt({"tag": 2, "x": 1.0}))
        for k in range(60):                                           # 6 s at 10 Hz
            self.post(pl, "pose", to_pmt(pose(0.1 * k)))
        self.post(pl, "pose", to_pmt({"time": 7.0, "x": 1.0}))        # malformed
        self.wait_for(lambda: dbg.num_messages() >= 60)
        self.tb.stop()
        self.tb.wait()
        self.assertEqual(dbg.num_messages(), 60)
        self.assertEqual(pl.n_dropped, 3)
        last = validate_setpoint(from_pmt(dbg.get_message(59)))
        self.assertEqual(last["target_tag"], 1)
        self.assertEqual(last["mode"], "continuous")
        self.assertAlmostEqual(last["vy"], -10.0, places=3)            # south at v
        self.assertAlmostEqual(last["yaw_rate"], math.radians(40.0))

    def test_output_rate_limits_setpoints_per_pose_time(self):
        pl = planner(output_rate_hz=2.0, watchdog=False)
        dbg = blocks.message_debug()
        self.tb.msg_connect(pl, "setpoints", dbg, "store")
        self.tb.start()
        for k in range(50):                                           # 2 s at 25 Hz
            self.post(pl, "pose", to_pmt(pose(0.04 * k)))
        time.sleep(0.3)
        self.tb.stop()
        self.tb.wait()
        self.assertIn(dbg.num_messages(), (4, 5))

    def test_watchdog_holds_when_poses_stop(self):
        pl = planner(pose_timeout_s=0.3, replan_s=0.1, watchdog=True)
        dbg = blocks.message_debug()
        self.tb.msg_connect(pl, "setpoints", dbg, "store")
        self.tb.start()
        self.post(pl, "estimates", to_pmt(estimate(0, 900.0, 500.0)))
        self.post(pl, "pose", to_pmt(pose(0.0)))
        self.wait_for(lambda: dbg.num_messages() >= 3, timeout=3.0)
        self.tb.stop()
        self.tb.wait()
        modes = [from_pmt(dbg.get_message(i))["mode"] for i in range(dbg.num_messages())]
        self.assertEqual(modes[0], "continuous")
        self.assertEqual(modes[-1], "hold")

    def test_closed_loop_with_vehicle_simulator_on_sample_time(self):
        samp_rate = 1000.0
        duration_s = 30.0
        src = blocks.null_source(gr.sizeof_gr_complex)
        head = blocks.head(gr.sizeof_gr_complex, int(duration_s * samp_rate))
        throttle = blocks.throttle(gr.sizeof_gr_complex, 30 * samp_rate)  # 30x real time
        veh = vehicle_simulator(samp_rate=samp_rate, x=500.0, y=500.0, z=30.0,
                                pose_rate_hz=10.0)
        pl = planner(area=(0.0, 1000.0, 0.0, 1000.0), altitude=30.0, watchdog=False)
        dbg = blocks.message_debug()
        self.tb.connect(src, head, throttle, veh)
        self.tb.msg_connect(veh, "pose", pl, "pose")
        self.tb.msg_connect(pl, "setpoints", veh, "setpoints")
        self.tb.msg_connect(veh, "pose", dbg, "store")
        self.tb.start()
        self.post(pl, "estimates", to_pmt(estimate(0, 500.0, 900.0)))   # 400 m north
        self.tb.wait()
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
        self.tb.start()
        self.post(veh, "setpoints", to_pmt({"time": 0.0, "vx": 5.0, "vy": 0.0, "vz": 0.0,
                                            "yaw_rate": 0.5, "mode": "continuous",
                                            "target_tag": 0}))
        self.post(veh, "setpoints", to_pmt({"time": 0.0, "vx": "fast"}))      # malformed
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
        with self.assertRaisesRegex(ValueError, "mode"):
            planner(mode="fastest")
        with self.assertRaisesRegex(ValueError, "output_rate_hz"):
            planner(output_rate_hz=0.0)
        with self.assertRaisesRegex(ValueError, "samp_rate"):
            vehicle_simulator(samp_rate=0.0)


if __name__ == "__main__":
    gr_unittest.run(qa_planner)
