#!/usr/bin/env python
#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""QA for rf_simulator_source: samples at the scenario's levels, truth and
telemetry messages, pose-driven RSSI, malformed poses dropped."""

import math

import numpy as np
import pmt
from gnuradio import blocks, gr, gr_unittest

from gnuradio.gyrocopter import rf_simulator_source
from gnuradio.gyrocopter.core.messages import validate_pose, validate_pulse
from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt
from gnuradio.gyrocopter.core.scenario import default_scenario


class qa_rf_simulator_source(gr_unittest.TestCase):

    def setUp(self):
        self.tb = gr.top_block()

    def tearDown(self):
        self.tb = None

    def run_source(self, src, pre_msgs=()):
        sink = blocks.vector_sink_c()
        truth = blocks.message_debug()
        telemetry = blocks.message_debug()
        self.tb.connect(src, sink)
        self.tb.msg_connect(src, "truth", truth, "store")
        self.tb.msg_connect(src, "telemetry", telemetry, "store")
        for m in pre_msgs:
            src._post(pmt.intern("pose"), m)
        self.tb.run()
        msgs = lambda d: [from_pmt(d.get_message(i)) for i in range(d.num_messages())]
        return np.array(sink.data(), dtype=np.complex64), msgs(truth), msgs(telemetry)

    def test_scripted_mode_samples_truth_and_telemetry(self):
        sc = default_scenario()
        src = rf_simulator_source("paper_sim", mode="scripted", duration_s=3.0, seed=5)
        x, truth, telemetry = self.run_source(src)
        self.assertEqual(len(x), int(3.0 * sc.receiver.samp_rate))
        noise = 10 ** ((sc.receiver.noise_dbm() - sc.receiver.full_scale_dbm) / 10)
        self.assertGreaterEqual(len(truth), 14)               # 5 tags x ~3 pulses
        # away from every pulse the stream is noise of the scenario's floor;
        # |x|^2 is exponential, so its mean over N samples has sd noise/sqrt(N)
        fs = sc.receiver.samp_rate
        quiet = np.ones(len(x), dtype=bool)
        for p in truth:
            c = int(round(p["time"] * fs))
            quiet[max(0, c - 3000):c + 3000] = False
        power = np.mean(np.abs(x[quiet].astype(np.complex128)) ** 2)
        self.assertLess(abs(power / noise - 1.0), 5 / math.sqrt(quiet.sum()))
        for p in truth:
            validate_pulse(p)
        for p in telemetry:
            validate_pose(p)
        self.assertGreaterEqual(len(telemetry), int(3.0 * sc.vehicle.telemetry_rate_hz))
        # the strongest truth pulse is in the samples at its amplitude
        p = max((q for q in truth if q["time"] < 2.9), key=lambda q: q["rssi_db"])
        c = int(round(p["time"] * sc.receiver.samp_rate))
        seg = x[c - 1000:c + 1000]
        amp2 = 10 ** ((p["rssi_db"] - sc.receiver.full_scale_dbm) / 10)
        self.assertAlmostEqual(np.mean(np.abs(seg) ** 2) / (amp2 + noise), 1.0, delta=0.15)

    def test_pose_mode_uses_the_pose(self):
        sc = default_scenario()
        tag = sc.tags[2]
        # hover right above tag 2: it is the strongest by far
        above = {"time": 0.0, "x": tag.x, "y": tag.y, "z": 80.0, "yaw": 0.0,
                 "vx": 0.0, "vy": 0.0, "vz": 0.0, "yaw_rate": 0.0}
        src = rf_simulator_source("paper_sim", mode="pose", duration_s=2.0)
        _, truth, telemetry = self.run_source(
            src, [pmt.intern("garbage"), to_pmt({"time": 0.0}), to_pmt(above)])
        self.assertEqual(telemetry, [])
        self.assertEqual(src.n_poses_in, 1)
        for p in truth:
            self.assertAlmostEqual(p["x"], tag.x, places=6)
        near = [p for p in truth if p["tag"] == 2]
        self.assertTrue(near)
        self.assertLess(near[0]["distance_m"], 90.0)

    def test_bad_parameters_name_themselves(self):
        with self.assertRaisesRegex(ValueError, "mode"):
            rf_simulator_source("paper_sim", mode="free")
        with self.assertRaisesRegex(ValueError, "duration_s"):
            rf_simulator_source("paper_sim", duration_s=-1.0)


if __name__ == "__main__":
    gr_unittest.run(qa_rf_simulator_source)
