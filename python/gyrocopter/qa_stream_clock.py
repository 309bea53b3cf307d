#!/usr/bin/env python
#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""QA for stream_clock: clock messages follow the stream, the stream waits for
the expected poses, a silent telemetry costs one stall timeout (no hang),
pace holds the rate, bad parameters name themselves."""

import threading
import time

import numpy as np
import pmt
from gnuradio import blocks, gr, gr_unittest

from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt
from gnuradio.gyrocopter.stream_clock_block import stream_clock

FS = 20000.0


class _pose_feeder(gr.basic_block):
    """Publishes poses at the given times from its own thread, 10 ms apart, and
    takes the clock (as mavlink_telemetry does; the clock connection is also
    what tells a message-only block that the stream has ended)."""

    def __init__(self, times):
        gr.basic_block.__init__(self, name="pose_feeder", in_sig=None, out_sig=None)
        self.times = times
        self.message_port_register_out(pmt.intern("pose"))
        self.message_port_register_in(pmt.intern("clock"))
        self.set_msg_handler(pmt.intern("clock"), self._on_clock)
        self._thread = None

    def _on_clock(self, msg):
        pass

    def _run(self):
        for t in self.times:
            time.sleep(0.01)
            self.message_port_pub(pmt.intern("pose"), to_pmt(
                {"time": float(t), "x": 0.0, "y": 0.0, "z": 0.0, "yaw": 0.0}))

    def start(self):
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return True

    def stop(self):
        self._thread.join(5.0)
        return True


class qa_stream_clock(gr_unittest.TestCase):

    def run_clock(self, n, clock, poses=None):
        tb = gr.top_block()
        src = blocks.vector_source_c(np.zeros(n, dtype=np.complex64).tolist(), False)
        debug = blocks.message_debug()
        tb.connect(src, clock)
        tb.msg_connect(clock, "clock", debug, "store")
        if poses is not None:
            feeder = _pose_feeder(poses)
            tb.msg_connect(feeder, "pose", clock, "pose")
            tb.msg_connect(clock, "clock", feeder, "clock")
        t0 = time.monotonic()
        tb.run()
        wall = time.monotonic() - t0
        return [from_pmt(debug.get_message(i))["time"] for i in range(debug.num_messages())], wall

    def test_clock_messages_follow_the_stream(self):
        clock = stream_clock(FS, start_time=10.0, lookahead_s=1.5, interval_s=0.1,
                             wait_for_poses=False)
        times, _ = self.run_clock(int(2 * FS), clock)
        self.assertGreater(len(times), 1)
        self.assertTrue(all(b > a for a, b in zip(times, times[1:])))
        self.assertTrue(all(b - a >= 0.1 - 1e-9 for a, b in zip(times, times[1:])))
        self.assertLessEqual(times[-1], 10.0 + 2.0 + 1.5 + 1e-9)
        self.assertGreater(times[-1], 10.0 + 1.5)
        self.assertAlmostEqual(clock.stream_time, 12.0, places=9)

    def test_stream_waits_for_the_expected_poses(self):
        expected = np.arange(0.0, 3.01, 0.1)
        clock = stream_clock(FS, lookahead_s=0.5, interval_s=0.1, expected_pose_times=expected,
                             stall_timeout_s=5.0)
        seen_at_end = []
        clock._gate.stop = lambda: seen_at_end.append(clock.poses_seen) or True
        _, wall = self.run_clock(int(2.0 * FS), clock, poses=expected)
        # the 2 s stream plus 0.5 s lookahead needs the poses up to 2.5 s: 26 of them,
        # published 10 ms apart, so the stream cannot end before ~0.25 s
        self.assertGreaterEqual(seen_at_end[0], 26)
        self.assertGreaterEqual(wall, 0.2)
        self.assertEqual(clock.n_stalls, 0)

    def test_silent_telemetry_costs_one_stall_not_a_hang(self):
        clock = stream_clock(FS, lookahead_s=0.5, first_pose_timeout_s=0.3, stall_timeout_s=0.3)
        _, wall = self.run_clock(int(3 * FS), clock)
        self.assertEqual(clock.n_stalls, 1)
        self.assertGreaterEqual(wall, 0.28)
        self.assertLess(wall, 10.0)

    def test_pace_holds_the_rate(self):
        clock = stream_clock(FS, pace=4.0, wait_for_poses=False)
        _, wall = self.run_clock(int(2 * FS), clock)
        self.assertGreaterEqual(wall, 0.9 * 2.0 / 4.0)

    def test_bad_parameters_name_themselves(self):
        for kwargs, name in (({"samp_rate": 0.0}, "samp_rate"), ({"lookahead_s": -1.0}, "lookahead_s"),
                             ({"pace": -1.0}, "pace"), ({"interval_s": 0.0}, "interval_s")):
            args = {"samp_rate": FS}
            args.update(kwargs)
            with self.assertRaisesRegex(ValueError, name):
                stream_clock(**args)


if __name__ == "__main__":
    gr_unittest.run(qa_stream_clock)
