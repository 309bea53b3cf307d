#!/usr/bin/env python3
#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""QA of the tag_state block fed back into the pulse_detector (docs/detector.md
"Tags characterized in flight"): the channel follows a carrier that drifts
beyond the tolerance, the folds follow a period that switches, malformed
tag_state messages are dropped and counted. The stream runs in lockstep with
the feedback (testing/tag_feedback.py), so the runs are deterministic."""
import math

import numpy as np
import pmt
from gnuradio import blocks, gr, gr_unittest

from gnuradio.gyrocopter import pulse_detector
from gnuradio.gyrocopter.core import messages
from gnuradio.gyrocopter.message_collector import message_collector
from gnuradio.gyrocopter.pmtdict import to_pmt
from gnuradio.gyrocopter.testing.tag_feedback import detect_with_feedback

FS = 50e3
CF = 150.0e6
TAG = CF + 8e3
WIDTH = 0.018
MATCH_S = 0.015


def collar(duration, switch_s, enr_db, drift, seed, p0=1.0, p1=1.5, jitter=0.0005):
    """Pulse times, carriers (Hz from TAG) and a render(n0, n) of noise (-40 dBFS)
    with them at E/N0 ``enr_db``."""
    rng = np.random.default_rng(seed)
    times, t = [], 0.37
    while t < duration - 0.1:
        times.append(t + rng.uniform(-jitter, jitter))
        t += p0 if t < switch_s else p1
    times = np.array(times)
    offsets = drift(times)
    noise = 0.01                           # noise sd per component / sqrt(2): -40 dBFS
    amp = noise * math.sqrt(10 ** (enr_db / 10) / (WIDTH * FS))
    phases = rng.uniform(0, 2 * np.pi, times.size)
    half = int(round(WIDTH * FS / 2))

    def render(n0, n):
        g = np.random.default_rng([seed, n0])
        x = (noise * (g.standard_normal(n) + 1j * g.standard_normal(n)) / math.sqrt(2)
             ).astype(np.complex64)
        centre = np.round(times * FS).astype(int)
        for c, f, ph in zip(centre, offsets, phases):
            a, b = max(c - half, n0), min(c + half, n0 + n)
            if b > a:
                k = np.arange(a, b)
                x[a - n0:b - n0] += (amp * np.exp(1j * (ph + 2 * np.pi * (TAG - CF + f) * k / FS))
                                     ).astype(np.complex64)
        return x
    return times, offsets, render


def found(pulses, times):
    """Which true pulses were detected (within MATCH_S)."""
    t = np.sort([p["time"] for p in pulses])
    out = np.zeros(times.size, dtype=bool)
    for i, tt in enumerate(times):
        j = np.searchsorted(t, tt)
        out[i] = any(0 <= k < t.size and abs(t[k] - tt) <= MATCH_S for k in (j - 1, j))
    return out


class qa_tag_state(gr_unittest.TestCase):

    def test_001_channel_follows_a_carrier_beyond_the_tolerance(self):
        # 0 -> +3000 Hz in 120 s (quadratic), the tolerance +-2000 Hz; 1.0 s
        # periods, 1.5 s from 40 s on; 20 dB E/N0: every pulse is found alone
        dur, switch = 120.0, 40.0
        drift = lambda t: 3000.0 * (t / dur) ** 2       # noqa: E731
        times, offsets, render = collar(dur, switch, 20.0, drift, seed=4)
        runs = {fb: detect_with_feedback(render, int(dur * FS), FS, CF, [TAG], [1.0, 1.5, 0.75],
                                         feedback=fb)
                for fb in (True, False)}
        with_fb, without = (found(runs[fb]["pulses"], times) for fb in (True, False))
        for r in runs.values():
            self.assertEqual(r["timeouts"], 0)
        # without the feedback, the pulses beyond the tolerance (and its lobe) are lost
        far = offsets > 2150.0
        self.assertGreater(far.sum(), 8)
        self.assertEqual(without[far].sum(), 0)
        self.assertTrue(without[offsets < 1800.0].all())
        # with it, every one is found, and none that the fixed channel found is lost
        self.assertTrue(with_fb.all(), np.flatnonzero(~with_fb))
        self.assertFalse((without & ~with_fb).any())
        det = runs[True]["detector"]
        counts = dict(det.tracking_counts())
        self.assertGreaterEqual(counts["channel_retunes"], 4)
        self.assertEqual(counts["tag_states_dropped"], 0)
        self.assertLess(abs(det.channel_shift_hz()[0] - offsets[-1]), 500.0 + FS / 1024)
        self.assertEqual(list(runs[False]["detector"].channel_shift_hz()), [0.0])
        # the pulses' carriers are measured where they are (a noise false
        # alarm aside: seed 4 has one at 13 dB, with the feedback and without)
        for p in runs[True]["pulses"]:
            i = int(np.argmin(np.abs(times - p["time"])))
            if abs(times[i] - p["time"]) <= MATCH_S:
                self.assertLess(abs(p["freq_hz"] - (TAG + offsets[i])), 30.0)
        # the states: validated, classified, the carrier within 50 Hz, the
        # switch announced within 10 periods of the new rate
        states = runs[True]["states"]
        for s in states:
            messages.validate_tag_state(s)
            self.assertEqual(messages.classify(s), "tag_state")
        locked = [s for s in states if s["locked"]]
        self.assertLess(max(abs(s["carrier_offset_hz"] - drift(s["time"])) for s in locked), 50.0)
        switched = [s for s in states if s["switched"]]
        self.assertEqual(len(switched), 1)
        self.assertEqual((switched[0]["switch_from_s"], switched[0]["rate_period_s"]), (1.0, 1.5))
        self.assertLessEqual(switched[0]["time"] - switch, 10 * 1.5)
        self.assertLess(abs(states[-1]["period_s"] - 1.5), 0.005)
        self.assertTrue(states[-1]["off_nominal"])

    def test_002_folds_follow_the_switched_period(self):
        # K = 4 at 11 dB (a single pulse's P_d about 0.4): after the switch to
        # 1.5 s the folds planned at 1.0 s find only single pulses; with the
        # period fed back they fold at 1.5 s
        dur, switch = 100.0, 30.0
        times, _, render = collar(dur, switch, 11.0, lambda t: 100.0 + 0.0 * t, seed=9)
        runs = {fb: detect_with_feedback(render, int(dur * FS), FS, CF, [TAG], [1.0, 1.5],
                                         feedback=fb, fold_pulses=4, fold_period_s=1.0)
                for fb in (True, False)}
        after = times > switch + 20.0         # the switch announced, the folds re-planned
        rate = {fb: found(runs[fb]["pulses"], times)[after].mean() for fb in (True, False)}
        self.assertGreater(rate[True], 0.8, rate)
        self.assertLess(rate[False], rate[True] - 0.2, rate)
        det = runs[True]["detector"]
        self.assertAlmostEqual(det.tracked_fold_period_s()[0], 1.5, delta=0.001)
        self.assertGreaterEqual(dict(det.tracking_counts())["fold_replans"], 1)
        self.assertEqual(list(runs[False]["detector"].tracked_fold_period_s()), [1.0])

    def test_003_malformed_tag_states_dropped(self):
        # every malformed tag_state is dropped and counted, an unlocked one is
        # taken but not used, and detection goes on
        _, _, render = collar(6.0, 1e9, 20.0, lambda t: 0.0 * t, seed=5)
        x = render(0, int(6.0 * FS))
        tb = gr.top_block()
        det = pulse_detector(FS, CF, [TAG])
        pulses = message_collector()
        tb.connect(blocks.vector_source_c(x, False), det)
        tb.msg_connect(det, "pulses", pulses, "in")
        good = {"tag": 0, "time": 0.5, "carrier_offset_hz": 50.0, "drift_hz_per_s": 0.0,
                "period_s": 1.0, "locked": True}
        port = pmt.intern("tag_state")
        det._post(port, pmt.intern("not a dict"))
        for bad in (dict(good, time=float("nan")), {k: v for k, v in good.items() if k != "period_s"},
                    dict(good, tag=7), dict(good, carrier_offset_hz=1e9), dict(good, locked=1)):
            det._post(port, to_pmt(bad))
        det._post(port, to_pmt(dict(good, locked=False)))
        det._post(port, to_pmt(good))
        tb.run()
        pulses.drain()
        counts = dict(det.tracking_counts())
        self.assertEqual(counts["tag_states_received"], 8)
        self.assertEqual(counts["tag_states_dropped"], 6)
        self.assertEqual(counts["tag_states_used"], 1)
        self.assertGreaterEqual(len(pulses.items), 5)


if __name__ == "__main__":
    gr_unittest.run(qa_tag_state)
