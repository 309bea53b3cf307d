#!/usr/bin/env python
#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""QA for the mavlink_commander block: setpoint messages become MAVLink bytes on
loopback UDP once the (fake) autopilot is handed over; the status port tells
who is in control; ground-station messages become STATUSTEXT; malformed
messages are dropped; enable=False sends nothing."""

import math
import os
import socket
import time

import pmt
from gnuradio import gr, gr_unittest

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")
from pymavlink import mavutil  # noqa: E402
from gnuradio import blocks  # noqa: E402

from gnuradio.gyrocopter import mavlink_commander, planner  # noqa: E402
from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt  # noqa: E402

MAV = mavutil.mavlink
POSE = {"time": 0.0, "x": 500.0, "y": 500.0, "z": 30.0, "yaw": 0.0}


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def setpoint(vx, vy):
    return {"time": 0.0, "vx": vx, "vy": vy, "vz": 0.0, "yaw_rate": math.radians(40.0),
            "mode": "continuous", "target_tag": 0}


class qa_mavlink_commander(gr_unittest.TestCase):

    def setUp(self):
        self.tb = gr.top_block()
        self.port = free_udp_port()
        self.autopilot = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}",
                                                    source_system=1, source_component=1)

    def tearDown(self):
        self.autopilot.close()
        self.tb = None

    def keep_in_graph(self, blk):
        """A message-only sink must be connected to run: fed by a planner that gets no poses."""
        self.upstream = planner(watchdog=False)
        self.tb.msg_connect(self.upstream, "setpoints", blk, "setpoints")

    def collect(self, seconds, hand_over_at=None):
        """What the fake autopilot receives; it heartbeats armed in LOITER every
        0.3 s, in GUIDED from ``hand_over_at`` s on (the pilot hands over)."""
        out = []
        start = time.monotonic()
        next_hb = start
        while time.monotonic() - start < seconds:
            now = time.monotonic()
            if now >= next_hb and self.autopilot.clients:
                mode = 4 if hand_over_at is not None and now - start >= hand_over_at else 5
                self.autopilot.mav.heartbeat_send(MAV.MAV_TYPE_QUADROTOR,
                                                  MAV.MAV_AUTOPILOT_ARDUPILOTMEGA, 128 | 1, mode, 4)
                next_hb = now + 0.3
            msg = self.autopilot.recv_match(blocking=True, timeout=0.05)
            if msg is not None and msg.get_type() != "BAD_DATA":
                out.append(msg)
        return out

    def test_setpoints_streamed_and_malformed_dropped(self):
        blk = mavlink_commander(f"udpout:127.0.0.1:{self.port}", enable=True,
                                setpoint_timeout_s=5.0, pose_timeout_s=5.0, set_mode=False)
        self.keep_in_graph(blk)
        status = blocks.message_debug()
        self.tb.msg_connect(blk, "status", status, "store")
        self.tb.start()
        post = blk.to_basic_block()._post
        post(pmt.intern("pose"), to_pmt(POSE))
        post(pmt.intern("setpoints"), to_pmt(setpoint(2.0, 6.0)))
        post(pmt.intern("setpoints"), pmt.intern("garbage"))
        post(pmt.intern("setpoints"), to_pmt(dict(setpoint(9.0, 9.0), mode="warp")))
        post(pmt.intern("pose"), to_pmt({"x": 1.0}))
        post(pmt.intern("gcs"), pmt.intern("hello ground station"))
        post(pmt.intern("gcs"), to_pmt({"text": "tag0 heard", "severity": 5}))
        post(pmt.intern("gcs"), to_pmt({"severity": 5}))
        msgs = self.collect(2.5, hand_over_at=0.6)
        self.tb.stop()
        self.tb.wait()
        sps = [m for m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
        self.assertGreaterEqual(len(sps), 8)
        last = sps[-1]
        self.assertEqual(last.type_mask, 1479)
        self.assertEqual(last.coordinate_frame, mavutil.mavlink.MAV_FRAME_LOCAL_NED)
        self.assertAlmostEqual(last.vx, 6.0, places=4)     # north
        self.assertAlmostEqual(last.vy, 2.0, places=4)     # east
        self.assertEqual(blk.stats["received"], 1)
        self.assertEqual(blk.n_dropped, 4)
        self.assertFalse(any(m.get_type() == "COMMAND_LONG" for m in msgs))
        states = [from_pmt(status.get_message(i))["state"] for i in range(status.num_messages())]
        self.assertEqual(states, ["waiting", "pilot", "engaged"])
        texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
        self.assertIn("hello ground station", texts)
        self.assertIn("tag0 heard", texts)
        self.assertIn("gyrocopter: companion in control (GUIDED)", texts)

    def test_disabled_block_sends_nothing(self):
        blk = mavlink_commander(f"udpout:127.0.0.1:{self.port}", enable=False, set_mode=True)
        self.keep_in_graph(blk)
        self.tb.start()
        blk.to_basic_block()._post(pmt.intern("setpoints"), to_pmt(setpoint(2.0, 6.0)))
        msgs = self.collect(1.0)
        self.tb.stop()
        self.tb.wait()
        self.assertEqual(msgs, [])
        self.assertEqual(blk.stats["sent"], 0)

    def test_no_arm_parameter(self):
        with self.assertRaises(TypeError):
            mavlink_commander(f"udpout:127.0.0.1:{self.port}", arm=True)


if __name__ == "__main__":
    gr_unittest.run(qa_mavlink_commander)
