#!/usr/bin/env python
#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""QA for the tracker block: estimates from windows and pulses, malformed input dropped
with every filter unchanged, reset/forget commands."""

import math
import time

import numpy as np
import pmt
from gnuradio import blocks, gr, gr_unittest

from gnuradio.gyrocopter import rssi_differencer, tracker
from gnuradio.gyrocopter.core.messages import validate_estimate
from gnuradio.gyrocopter.testing.pulses import (PulseSynth, flyby_pulses,
                                                      gyrating_line_poses)
from gnuradio.gyrocopter.estimation.windows import RssiWindower
from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt

TAG_XY = (420.0, 560.0)


def flyby(n=90, seed=1, tag=0):
    rng = np.random.default_rng(seed)
    times = np.arange(n, dtype=float)
    poses = gyrating_line_poses(times, (100.0, 450.0), (10.0, 0.0))
    track = np.tile(TAG_XY, (n, 1))
    return flyby_pulses(track, poses, times, PulseSynth(rng=rng), tag=tag)


class qa_tracker(gr_unittest.TestCase):

    def setUp(self):
        self.tb = gr.top_block()

    def tearDown(self):
        self.tb = None

    def wait_for(self, predicate, timeout=20.0):
        deadline = time.time() + timeout
        while time.time() < deadline and not predicate():
            time.sleep(0.01)

    def start(self, block):
        self.debug = blocks.message_debug()
        self.tb.msg_connect(block, "estimates", self.debug, "store")
        self.tb.start()

    def stop(self):
        time.sleep(0.05)
        self.tb.stop()
        self.tb.wait()

    def post(self, block, port, msgs):
        for msg in msgs:
            block.to_basic_block()._post(pmt.intern(port), msg)

    def test_windows_from_differencer_localize_a_tag(self):
        trk = tracker(model="pseudo_bearing_rolling", n_particles=3000, seed=3, m=4)
        diff = rssi_differencer(m=4, max_gap=2.5)
        self.tb.msg_connect(diff, "windows", trk, "windows")
        self.start(trk)
        pulses = flyby()
        self.post(diff, "pulses", [to_pmt(p) for p in pulses])
        self.wait_for(lambda: self.debug.num_messages() >= len(pulses) - 3)
        self.stop()
        out = [from_pmt(self.debug.get_message(i)) for i in range(self.debug.num_messages())]
        self.assertEqual(len(out), len(pulses) - 3)  # one estimate per rolling window
        for est in out:
            validate_estimate(est)
        last = out[-1]
        self.assertTrue(last["localized"])
        err = math.hypot(last["x"] - TAG_XY[0], last["y"] - TAG_XY[1])
        self.assertLess(err, 4.0 * last["det_cov"] ** 0.25)  # within ~4 sd of a 2-D Gaussian

    def test_pulses_port_with_rssi_model(self):
        trk = tracker(model="rssi", n_particles=2000, seed=1, rssi_power_dbm=20.0,
                      rssi_pathloss_n=3.0, n_tags=2)
        self.start(trk)
        pulses = flyby(40, tag=1)
        self.post(trk, "pulses", [to_pmt(p) for p in pulses])
        self.wait_for(lambda: self.debug.num_messages() >= len(pulses))
        self.stop()
        self.assertEqual(self.debug.num_messages(), len(pulses))
        self.assertEqual(trk.tracker.tags, [1])

    def test_rssi_reference_distance_reaches_the_tracker(self):
        # P at d0 = 10 m is P + 10 n log10(10) at 1 m: the same model, so the
        # same estimates from the same seed; and rssi_mean_fn is passed through
        a = tracker(model="rssi", n_particles=1000, seed=4, rssi_power_dbm=20.0,
                    rssi_pathloss_n=3.0)
        b = tracker(model="rssi", n_particles=1000, seed=4, rssi_power_dbm=-10.0,
                    rssi_pathloss_n=3.0, rssi_d0=10.0)
        self.assertEqual(b.tracker.config["rssi_d0"], 10.0)
        for p in flyby(30):
            ea, eb = a.tracker.process_pulse(p), b.tracker.process_pulse(p)
        self.assertAlmostEqual(ea["x"], eb["x"], delta=1e-6)
        self.assertAlmostEqual(ea["y"], eb["y"], delta=1e-6)
        with self.assertRaisesRegex(ValueError, "rssi_d0"):
            tracker(model="rssi", rssi_d0=0.0)
        fn = lambda px, py, pulse: np.zeros_like(px)  # noqa: E731
        self.assertIs(tracker(model="rssi", rssi_mean_fn=fn).tracker.config["rssi_mean_fn"], fn)

    def test_malformed_windows_dropped_and_filters_unchanged(self):
        trk = tracker(model="pseudo_bearing_rolling", n_particles=1000, seed=2, m=3, n_tags=4)
        self.start(trk)
        windower = RssiWindower(m=3)
        windows = [w for p in flyby(12) for w in windower.push(p)]
        self.post(trk, "windows", [to_pmt(w) for w in windows])
        self.wait_for(lambda: self.debug.num_messages() >= len(windows))
        before = trk.tracker.filter(0).particles.copy()
        lw_before = trk.tracker.filter(0).pf.log_weights.copy()
        good = windows[-1]
        nan_rssi = dict(good, diff_db=np.array([np.nan, 1.0]))
        short = dict(good, yaw=good["yaw"][:2])
        wrong_type = dict(good, m=3.0)
        unknown_tag = dict(good, tag=7)
        negative_tag = dict(good, tag=-1)
        missing = {k: v for k, v in good.items() if k != "x"}
        bad = [pmt.intern("hello"), pmt.from_long(3), to_pmt(nan_rssi), to_pmt(short),
               to_pmt(wrong_type), to_pmt(unknown_tag), to_pmt(negative_tag), to_pmt(missing)]
        self.post(trk, "windows", bad)
        self.wait_for(lambda: trk.n_dropped >= len(bad))
        self.stop()
        self.assertEqual(trk.n_dropped, len(bad))
        self.assertEqual(self.debug.num_messages(), len(windows))
        self.assertEqual(trk.tracker.tags, [0])
        np.testing.assert_array_equal(trk.tracker.filter(0).particles, before)
        np.testing.assert_array_equal(trk.tracker.filter(0).pf.log_weights, lw_before)

    def test_commands_reset_and_forget(self):
        trk = tracker(model="pseudo_bearing_offset", n_particles=1000, seed=4)
        self.start(trk)
        # two tags heard together: their pulses interleaved in time, as a detector emits them
        # (the tracker's clock admits pulses up to max_late_s late, estimation/gates.py)
        pulses = sorted(flyby(30) + flyby(30, seed=2, tag=2), key=lambda p: p["time"])
        self.post(trk, "pulses", [to_pmt(p) for p in pulses])
        self.wait_for(lambda: trk.tracker.estimate(2) is not None
                      and trk.tracker.estimate(2)["n_updates"] == 29)
        self.assertGreater(trk.tracker.estimate(0)["n_updates"], 0)
        self.post(trk, "command", [to_pmt({"cmd": "reset", "tag": 0}), to_pmt({"cmd": "explode"}),
                                   to_pmt({"cmd": "forget", "tag": 2})])
        self.wait_for(lambda: trk.n_dropped >= 1 and trk.tracker.tags == [0])
        self.stop()
        self.assertEqual(trk.tracker.tags, [0])
        self.assertEqual(trk.tracker.estimate(0)["n_updates"], 0)
        self.assertEqual(trk.n_dropped, 1)

    def test_poison_pulses_dropped_and_the_next_valid_ones_used(self):
        # one absurd pulse used to freeze the filter (or kill the handler with model=rssi)
        trk = tracker(model="rssi", n_particles=1000, seed=1, rssi_power_dbm=20.0,
                      rssi_pathloss_n=3.0)
        self.start(trk)
        pulses = flyby(50)
        poisons = [dict(pulses[0], rssi_db=1e308), dict(pulses[0], rssi_db=-1e308),
                   dict(pulses[0], time=1e308), dict(pulses[0], x=1e308)]
        self.post(trk, "pulses", [to_pmt(p) for p in poisons + pulses[1:]])
        self.wait_for(lambda: self.debug.num_messages() >= 49)
        self.stop()
        self.assertEqual(self.debug.num_messages(), 49)
        self.assertEqual(trk.drop_counts(), {"rssi_range": 2, "time_absurd": 1,
                                             "position_range": 1})
        self.assertEqual(trk.n_dropped, 4)
        for i in range(49):
            est = validate_estimate(from_pmt(self.debug.get_message(i)))
            self.assertTrue(np.all(np.isfinite(est["cov"])))
        self.assertEqual(est["n_updates"], 49)
        self.assertLess(math.hypot(est["x"] - TAG_XY[0], est["y"] - TAG_XY[1]), 60.0)

    def test_an_exception_in_the_tracker_is_caught_and_the_handler_continues(self):
        def mean_fn(px, py, pulse):
            if pulse["snr_db"] == 99.0:
                raise OverflowError("math range error")  # what the handler thread used to die of
            return 20.0 - 30.0 * np.log10(np.hypot(px - pulse["x"], py - pulse["y"]) + 1.0)

        trk = tracker(model="rssi", n_particles=500, seed=1, rssi_mean_fn=mean_fn)
        self.start(trk)
        pulses = flyby(20)
        msgs = [to_pmt(pulses[0]), to_pmt(dict(pulses[1], snr_db=99.0)),
                pmt.cons(pmt.intern("a"), pmt.intern("pair"))] + [to_pmt(p) for p in pulses[1:]]
        self.post(trk, "pulses", msgs)
        self.wait_for(lambda: self.debug.num_messages() >= 20)
        self.stop()
        self.assertEqual(self.debug.num_messages(), 20)
        self.assertEqual(trk.drop_counts(), {"handler_error": 1, "malformed": 1})
        self.assertEqual(trk.tracker.estimate(0)["n_updates"], 20)

    def test_bad_parameters_raise(self):
        with self.assertRaisesRegex(ValueError, "model"):
            tracker(model="magic")
        with self.assertRaisesRegex(ValueError, "area"):
            tracker(area=(0, 0, 0, 1))
        with self.assertRaisesRegex(ValueError, "sigma_db"):
            tracker(sigma_db=0.0)
        with self.assertRaisesRegex(ValueError, "n_particles"):
            tracker(n_particles=1)


if __name__ == "__main__":
    gr_unittest.run(qa_tracker)
