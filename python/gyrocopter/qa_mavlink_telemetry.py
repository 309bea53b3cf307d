#!/usr/bin/env python
#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""QA for the mavlink_telemetry block: tlog replay to `pose` messages on the
recording's clock, malformed clock messages dropped, bad parameters named."""

import os
import shutil
import tempfile
import time

import numpy as np
import pmt
from gnuradio import blocks, gr, gr_unittest

from gnuradio.gyrocopter import mavlink_telemetry
from gnuradio.gyrocopter.core.messages import validate_pose
from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim import scripted_track
from gnuradio.gyrocopter.recordings.tlog_io import write_tlog


class qa_mavlink_telemetry(gr_unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="qa_mavlink_telemetry_")
        cls.sc = default_scenario()
        cls.track = scripted_track(cls.sc, 3.0)
        cls.origin = (cls.sc.origin.lat_deg, cls.sc.origin.lon_deg, cls.sc.origin.alt_m)
        cls.tlog = os.path.join(cls.dir, "flight.tlog")
        write_tlog(cls.tlog, cls.track, cls.origin, cls.sc.start_epoch)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.dir, ignore_errors=True)

    def setUp(self):
        self.tb = gr.top_block()

    def tearDown(self):
        self.tb = None

    def replay(self, block, clock_msgs=()):
        debug = blocks.message_debug()
        self.tb.msg_connect(block, "pose", debug, "store")
        self.tb.start()
        for m in clock_msgs:
            block._post(pmt.intern("clock"), m)
        deadline = time.monotonic() + 20.0
        while not block.stats["finished"] and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.1)
        self.tb.stop()
        self.tb.wait()
        return [from_pmt(debug.get_message(i)) for i in range(debug.num_messages())]

    def test_replay_poses_in_enu_on_recording_clock(self):
        block = mavlink_telemetry(self.tlog, origin_lat=self.origin[0], origin_lon=self.origin[1],
                                  origin_alt=self.origin[2],
                                  replay_start_time=self.sc.start_epoch, pace=0.0)
        poses = self.replay(block)
        self.assertEqual(len(poses), len(self.track))
        for p in poses:
            validate_pose(p)
        np.testing.assert_allclose([p["time"] for p in poses], self.track.time, atol=2e-6)
        np.testing.assert_allclose([p["x"] for p in poses], self.track.x, atol=0.02)
        np.testing.assert_allclose([p["y"] for p in poses], self.track.y, atol=0.02)
        self.assertEqual(block.stats["bad_data"], 0)

    def test_malformed_clock_message_is_dropped(self):
        block = mavlink_telemetry(self.tlog, pace=0.0)     # LOCAL_POSITION_NED, first record = 0
        poses = self.replay(block, [pmt.intern("not a dict"), to_pmt({"time": "soon"}),
                                    to_pmt({"x": 1.0})])
        self.assertEqual(len(poses), len(self.track))
        self.assertAlmostEqual(poses[0]["time"], 0.0, places=5)

    def test_bad_parameters_name_themselves(self):
        with self.assertRaisesRegex(ValueError, "origin_lat"):
            mavlink_telemetry(self.tlog, origin_lat=123.0, origin_lon=10.0)
        with self.assertRaisesRegex(ValueError, "origin_lon"):
            mavlink_telemetry(self.tlog, origin_lat=10.0)
        with self.assertRaisesRegex(ValueError, "pace"):
            mavlink_telemetry(self.tlog, pace=-1.0)
        with self.assertRaisesRegex(ValueError, "position_source"):
            mavlink_telemetry(self.tlog, position_source="gps")
        with self.assertRaises(FileNotFoundError):
            mavlink_telemetry(os.path.join(self.dir, "missing.tlog"))


if __name__ == "__main__":
    gr_unittest.run(qa_mavlink_telemetry)
