#!/usr/bin/env python
#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""QA for the rssi_differencer block: windows per tag, gaps, invalid poses, malformed pulses."""

import time

import numpy as np
import pmt
from gnuradio import blocks, gr, gr_unittest

from gnuradio.gyrocopter import rssi_differencer
from gnuradio.gyrocopter.core.messages import validate_window
from gnuradio.gyrocopter.testing.pulses import make_pulse
from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt


def pulse(tag, t, **changes):
    p = make_pulse(tag, t, -60.0 + 3.0 * t, 10.0 * t, 5.0, 30.0, 0.7 * t)
    p.update(changes)
    return p


class qa_rssi_differencer(gr_unittest.TestCase):

    def setUp(self):
        self.tb = gr.top_block()

    def tearDown(self):
        self.tb = None

    def run_messages(self, block, msgs):
        """Feed PMT messages through a flowgraph; return what arrived on `windows`."""
        debug = blocks.message_debug()
        self.tb.msg_connect(block, "windows", debug, "store")
        self.tb.start()
        for msg in msgs:
            block.to_basic_block()._post(pmt.intern("pulses"), msg)
        deadline = time.time() + 30.0  # generous: a loaded machine is slow
        expected = getattr(self, "expected", None)
        while time.time() < deadline and (expected is None or debug.num_messages() < expected):
            time.sleep(0.01)
        time.sleep(0.1)
        self.tb.stop()
        self.tb.wait()
        return [from_pmt(debug.get_message(i)) for i in range(debug.num_messages())]

    def test_rolling_windows_per_tag(self):
        block = rssi_differencer(m=3, max_gap=2.5)
        msgs = []
        for t in range(5):
            msgs.append(to_pmt(pulse(0, float(t))))
            msgs.append(to_pmt(pulse(1, t + 0.5)))
        self.expected = 6
        out = self.run_messages(block, msgs)
        self.assertEqual(len(out), 6)
        for w in out:
            validate_window(w)
            np.testing.assert_allclose(w["diff_db"], np.diff(w["rssi_db"]))
        tag0 = [tuple(w["time_s"]) for w in out if w["tag"] == 0]
        self.assertEqual(tag0, [(0, 1, 2), (1, 2, 3), (2, 3, 4)])

    def test_gap_and_invalid_pose_restart_or_skip(self):
        block = rssi_differencer(m=2, max_gap=1.5)
        msgs = [to_pmt(pulse(0, 0.0)), to_pmt(pulse(0, 1.0, pose_valid=False)),
                to_pmt(pulse(0, 3.0)), to_pmt(pulse(0, 4.0))]
        self.expected = 1
        out = self.run_messages(block, msgs)
        self.assertEqual([tuple(w["time_s"]) for w in out], [(3.0, 4.0)])

    def test_malformed_pulses_are_dropped(self):
        block = rssi_differencer(m=2, max_gap=2.5)
        good = [pulse(0, 0.0), pulse(0, 1.0)]
        bad = [pmt.intern("not a dict"), to_pmt({"tag": 0}),
               to_pmt(dict(good[1], rssi_db=float("nan"))), to_pmt(dict(good[1], tag=1.5)),
               to_pmt(dict(good[1], x="east"))]
        self.expected = 1
        out = self.run_messages(block, [to_pmt(good[0])] + bad + [to_pmt(good[1])])
        self.assertEqual(len(out), 1)
        self.assertEqual(block.n_dropped, len(bad))
        self.assertEqual(tuple(out[0]["time_s"]), (0.0, 1.0))

    def test_absurd_pulses_cost_no_window_and_errors_do_not_stop_the_handler(self):
        block = rssi_differencer(m=2, max_gap=2.5)
        push = block.windower.push
        calls = {"n": 0}

        def flaky_push(p):  # the second call fails the way a bug deep inside would
            calls["n"] += 1
            if calls["n"] == 2:
                raise RuntimeError("boom")
            return push(p)

        block.windower.push = flaky_push
        good = [pulse(0, float(t)) for t in range(4)]
        msgs = [to_pmt(good[0]), to_pmt(good[1]),                      # 2nd: RuntimeError
                to_pmt(dict(good[1], rssi_db=1e308)), to_pmt(dict(good[1], time=1e308)),
                to_pmt(good[1]), to_pmt(good[2]), to_pmt(good[3])]
        self.expected = 3
        out = self.run_messages(block, msgs)
        self.assertEqual([tuple(w["time_s"]) for w in out], [(0.0, 1.0), (1.0, 2.0), (2.0, 3.0)])
        self.assertEqual((block.n_dropped, block.n_errors), (3, 1))
        self.assertEqual(block.windower.rejections, {"rssi_range": 1, "time_absurd": 1})

    def test_bad_parameters_raise(self):
        with self.assertRaisesRegex(ValueError, "m must"):
            rssi_differencer(m=1)
        with self.assertRaisesRegex(ValueError, "max_gap"):
            rssi_differencer(m=3, max_gap=-1.0)


if __name__ == "__main__":
    gr_unittest.run(qa_rssi_differencer)
