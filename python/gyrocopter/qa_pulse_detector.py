#!/usr/bin/env python3
#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""QA of the C++ pulse_detector on synthetic IQ generated here.

Statistical assertions use fixed seeds and margins taken from the theory of
the ideal noncoherent detector (analysis/detection_theory.py): the ideal detector at
the same threshold bounds P_d from above; a stated implementation loss
(grid scalloping + hop misalignment, at most 1 dB) bounds it from below;
binomial/Poisson spreads are added at 3 sigma.
"""
import math

import numpy as np
import pmt
from gnuradio import blocks, gr, gr_unittest

from gnuradio.gyrocopter import pulse_detector
from gnuradio.gyrocopter.testing.detect_flowgraph import detect_samples
from gnuradio.gyrocopter.analysis import detection_theory as theory
from gnuradio.gyrocopter.testing import iq_pulses as synth

FS = 250e3
CF = 150.0e6
WIDTH = 0.018


def tag_freqs(offsets):
    return [CF + o for o in offsets]


class qa_pulse_detector(gr_unittest.TestCase):

    def test_001_multi_tag_times_rssi_and_carrier(self):
        rng = np.random.default_rng(11)
        offsets = [-80e3, -5e3, 60e3]
        amp = synth.amplitude_for_en0(25.0, WIDTH, FS)
        x, truth = synth.pulse_train(FS, 8.0, offsets, [amp, amp / 2, amp * 2], rng,
                                     drift_hz=1500.0, first_time_s=0.4)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets))
        pairs, false = synth.match_detections(truth, pulses)
        self.assertEqual(false, [], "false detections at 25 dB E/N0")
        self.assertTrue(all(d is not None for _, d in pairs), "missed pulses at >= 19 dB")
        time_errors = [d["time"] - p.center_time_s for p, d in pairs]
        # matched-filter peak of a rectangular pulse: errors of a few channel
        # samples (64 us), rare outliers of ~20 at 19 dB
        self.assertLess(float(np.sqrt(np.mean(np.square(time_errors)))), 0.5e-3)
        self.assertLess(float(np.max(np.abs(time_errors))), 3e-3)
        for p, d in pairs:
            en0_db = 10 * math.log10(p.amplitude ** 2 * WIDTH * FS)
            # 5 x the amplitude bound, plus 0.1 dB for the finite search grid
            self.assertLess(abs(d["rssi_db"] - p.rssi_dbfs), 5 * theory.rssi_std_bound_db(en0_db) + 0.1)
            self.assertLess(abs(d["freq_hz"] - (CF + p.freq_offset_hz)), 20.0)
            self.assertAlmostEqual(d["width_s"], WIDTH, delta=0.15 * WIDTH)
            self.assertFalse(d["pose_valid"])
            self.assertNotIn("x", d)
            self.assertEqual(d["noise_db"], d["noise_db"])
            self.assertAlmostEqual(d["noise_db"], 0.0, delta=0.5)  # unit noise power
        self.assertEqual(set(pulses[0].keys()),
                         {"tag", "freq_hz", "time", "rssi_db", "rssi_sigma_db", "snr_db", "noise_db",
                          "width_s", "folded", "pose_valid", "noise_p"})
        # a single pulse at its own position: noise reaches its z with e^-z
        for d in pulses:
            self.assertAlmostEqual(d["noise_p"], math.exp(-(1 + 10 ** (d["snr_db"] / 10))),
                                   delta=1e-12)
        self.assertFalse(any(d["folded"] for d in pulses))     # K = 1: nothing folded
        for p, d in pairs:
            # the reported RSSI spread follows the Cramer-Rao bound at this SNR
            en0_db = 10 * math.log10(p.amplitude ** 2 * WIDTH * FS)
            self.assertAlmostEqual(d["rssi_sigma_db"], theory.rssi_std_bound_db(en0_db),
                                   delta=0.3 * theory.rssi_std_bound_db(en0_db))

    def test_002_detection_probability_against_theory(self):
        rng = np.random.default_rng(5)
        offsets = list(np.linspace(-100e3, 100e3, 20))
        en0_db = 15.0
        amp = synth.amplitude_for_en0(en0_db, WIDTH, FS)
        x, truth = synth.pulse_train(FS, 16.0, offsets, [amp], rng, drift_hz=1900.0,
                                     first_time_s=0.4)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets))
        pairs, false = synth.match_detections(truth, pulses, max_dt_s=0.005)
        n = len(pairs)
        pd = sum(d is not None for _, d in pairs) / n
        gamma = 10 ** (det.threshold_db() / 10)
        pd_hi = float(theory.detection_probability(en0_db, gamma))
        pd_lo = float(theory.detection_probability(en0_db - 1.0, gamma))
        spread = 3 * math.sqrt(0.25 / n)
        self.assertGreaterEqual(pd, pd_lo - spread, f"Pd {pd:.3f} below ideal-1dB {pd_lo:.3f}")
        self.assertLessEqual(pd, pd_hi + spread, f"Pd {pd:.3f} above the ideal {pd_hi:.3f}")
        self.assertLessEqual(len(false), 3)

    def test_003_false_alarm_rate_follows_threshold_model(self):
        # noise only, 20 tag channels, a low threshold so events are plentiful:
        # the count must follow c gamma B exp(-gamma) with c in [2, 4] (the
        # model behind the automatic threshold, docs/detector.md step 7: 2.6
        # measured at 10 dB, c grows with gamma to 5.3 at the default
        # threshold, the model's c = 6 covers it); a biased noise floor or
        # statistic would move it by orders of magnitude.
        rng = np.random.default_rng(3)
        offsets = list(np.linspace(-100e3, 100e3, 20))
        dur = 12.0
        x = synth.complex_noise(int(dur * FS), 1.0, rng)
        thr_db = 10.0
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets), threshold_db=thr_db)
        gamma = 10 ** (thr_db / 10)
        B = theory.independent_cells_per_second(2000.0, WIDTH)
        per_c = gamma * B * math.exp(-gamma) * 20 * (dur - 0.3)
        n = len(pulses) + det.rejected_width()
        self.assertGreater(n, 2.0 * per_c - 3 * math.sqrt(2.0 * per_c))
        self.assertLess(n, 4.0 * per_c + 3 * math.sqrt(4.0 * per_c))

    def test_004_default_threshold_false_alarms(self):
        rng = np.random.default_rng(4)
        offsets = list(np.linspace(-100e3, 100e3, 20))
        dur = 30.0
        x = synth.complex_noise(int(dur * FS), 1.0, rng)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets))
        expected = 6.0 * 20 * dur / 3600.0  # 6 per tag per hour budget: 1.0 here
        # Poisson 99.9 % quantile of mean 1.0 is 5
        self.assertLessEqual(len(pulses), 5)
        self.assertGreater(det.threshold_db(), 10 * math.log10(theory.threshold_for_false_alarms(6.0, 2000.0, WIDTH)))
        self.assertLess(expected, 2.0)

    def test_005_cw_carrier_is_not_a_pulse(self):
        rng = np.random.default_rng(6)
        offsets = [20e3]
        amp = synth.amplitude_for_en0(25.0, WIDTH, FS)
        x, truth = synth.pulse_train(FS, 10.0, offsets, [amp], rng, drift_hz=0.0, first_time_s=0.4)
        # a CW 1.2 kHz above the tag's carrier (inside its tolerance), 20 dB
        # over the pulses' per-sample level, on from 2 s to the end
        n = np.arange(len(x))
        cw = (amp * 10.0) * np.exp(2j * np.pi * (offsets[0] + 1200.0) * n / FS)
        cw[: int(2.0 * FS)] = 0
        x = (x + cw).astype(np.complex64)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets))
        near_cw = [d for d in pulses if abs(d["freq_hz"] - (CF + offsets[0] + 1200.0)) < 300.0]
        self.assertEqual(near_cw, [], "a continuous carrier was reported as pulses")
        self.assertGreaterEqual(det.rejected_long(), 1)
        # the tag's own pulses (1.2 kHz away from the CW) are still found once
        # the CW is masked: all but the ones during the masking transient
        late = [p for p in truth if p.center_time_s > 4.0]
        pairs, _ = synth.match_detections(late, pulses)
        self.assertGreaterEqual(sum(d is not None for _, d in pairs), len(late) - 1)

    def test_006_pulse_split_across_work_calls(self):
        rng = np.random.default_rng(7)
        offsets = [-30e3, 45e3]
        amp = synth.amplitude_for_en0(22.0, WIDTH, FS)
        x, truth = synth.pulse_train(FS, 6.0, offsets, [amp], rng, drift_hz=1000.0, first_time_s=0.4)

        def run(max_items):
            tb = gr.top_block()
            src = blocks.vector_source_c(x, False)
            det = pulse_detector(FS, CF, tag_freqs(offsets))
            det.set_max_noutput_items(max_items)
            dbg = blocks.message_debug()
            tb.connect(src, det)
            tb.msg_connect(det, "pulses", dbg, "store")
            tb.run()
            return [pmt.to_python(dbg.get_message(i)) for i in range(dbg.num_messages())]

        small = run(997)   # a pulse (4500 samples) spans several work() calls
        large = run(65536)
        self.assertEqual(len(small), len(truth))
        self.assertEqual(len(small), len(large))
        for a, b in zip(small, large):
            self.assertEqual(a["tag"], b["tag"])
            self.assertAlmostEqual(a["time"], b["time"], places=9)
            self.assertAlmostEqual(a["rssi_db"], b["rssi_db"], places=4)

    def test_007_rx_time_tags_set_the_clock(self):
        rng = np.random.default_rng(8)
        offsets = [10e3]
        amp = synth.amplitude_for_en0(25.0, WIDTH, FS)
        x, truth = synth.pulse_train(FS, 8.0, offsets, [amp], rng, first_time_s=0.4, jitter_s=0.0)
        jump = int(4.0 * FS)  # an overflow: the clock restarts 5 s later
        tags = [gr.tag_utils.python_to_tag((0, pmt.intern("rx_time"),
                                            pmt.make_tuple(pmt.from_uint64(1000), pmt.from_double(0.25)))),
                gr.tag_utils.python_to_tag((jump, pmt.intern("rx_time"),
                                            pmt.make_tuple(pmt.from_uint64(1009), pmt.from_double(0.25))))]
        pulses, _, _ = detect_samples(x, FS, CF, tag_freqs(offsets), tags=tags, start_time=77.0)
        self.assertEqual(len(pulses), len(truth))
        for p, d in zip(truth, pulses):
            expected = 1000.25 + p.center_time_s + (5.0 if p.center_time_s * FS >= jump else 0.0)
            self.assertAlmostEqual(d["time"], expected, delta=1e-3)

    def _single_pulse(self, t_pulse, seed=9):
        rng = np.random.default_rng(seed)
        x = synth.complex_noise(int(3.0 * FS), 1.0, rng)
        p = synth.TruePulse(tag=0, center_time_s=t_pulse, freq_offset_hz=15e3,
                            amplitude=synth.amplitude_for_en0(30.0, WIDTH, FS), phase_rad=0.3,
                            width_s=WIDTH)
        synth.add_pulse(x, FS, p)
        return x

    def test_008_heading_interpolated_across_the_wrap(self):
        t = 1.5
        x = self._single_pulse(t)
        poses = [dict(time=t - 0.05, x=0.0, y=0.0, z=30.0, yaw=3.0),
                 dict(time=t + 0.05, x=10.0, y=-4.0, z=32.0, yaw=-3.0)]
        pulses, _, _ = detect_samples(x, FS, CF, [CF + 15e3], poses=poses, mount_offset_deg=10.0)
        self.assertEqual(len(pulses), 1)
        d = pulses[0]
        self.assertTrue(d["pose_valid"])
        frac = (d["time"] - (t - 0.05)) / 0.1
        # shortest arc from 3.0 to -3.0 goes through pi (2 pi - 6 = 0.283 rad)
        yaw_vehicle = 3.0 + frac * (2 * math.pi - 6.0)
        expected = math.remainder(yaw_vehicle + math.radians(10.0), 2 * math.pi)
        self.assertAlmostEqual(math.remainder(d["yaw"] - expected, 2 * math.pi), 0.0, delta=1e-3)
        self.assertAlmostEqual(d["x"], 10.0 * frac, delta=0.02)
        self.assertAlmostEqual(d["y"], -4.0 * frac, delta=0.01)
        self.assertAlmostEqual(d["z"], 30.0 + 2.0 * frac, delta=0.01)

    def test_008b_attitude_reaches_the_pulse_in_the_antenna_frame(self):
        # the airframe's roll and pitch interpolate between the poses and leave in the
        # antenna's frame (mount offset 90 deg: the airframe's roll is its pitch);
        # a pose with one of them, or a tilt beyond 60 deg, is dropped
        from gnuradio.gyrocopter.core.frames import antenna_attitude
        t = 1.5
        x = self._single_pulse(t)
        poses = [dict(time=t - 0.05, x=0.0, y=0.0, z=30.0, yaw=0.4, roll=0.10, pitch=-0.05),
                 dict(time=t + 0.05, x=0.0, y=0.0, z=30.0, yaw=0.4, roll=0.20, pitch=-0.05)]
        pulses, _, _ = detect_samples(x, FS, CF, [CF + 15e3], poses=poses, mount_offset_deg=90.0)
        d = pulses[0]
        frac = (d["time"] - (t - 0.05)) / 0.1
        want = antenna_attitude(0.4, 0.10 + 0.10 * frac, -0.05, math.pi / 2)
        for key, value in zip(("yaw", "roll", "pitch"), want):
            self.assertAlmostEqual(math.remainder(d[key] - float(value), 2 * math.pi), 0.0,
                                   delta=1e-6, msg=key)
        self.assertLess(d["pitch"], -0.1)          # the right wing down: the antenna looks down
        for bad in (dict(roll=0.1), dict(roll=0.1, pitch=float("nan")), dict(roll=1.2, pitch=0.0)):
            poses = [dict(time=t - 0.05, x=0.0, y=0.0, z=30.0, yaw=0.4, **bad),
                     dict(time=t + 0.05, x=0.0, y=0.0, z=30.0, yaw=0.4, **bad)]
            pulses, _, _ = detect_samples(x, FS, CF, [CF + 15e3], poses=poses)
            self.assertFalse(pulses[0]["pose_valid"], bad)
            self.assertNotIn("roll", pulses[0], bad)

    def test_009_yaw_rate_selects_the_long_way_round(self):
        t = 1.5
        x = self._single_pulse(t)
        # spinning at +8 rad/s for 0.5 s = 4 rad: from 0 to 4 (seen as -2.28)
        poses = [dict(time=t - 0.25, x=0.0, y=0.0, z=30.0, yaw=0.0, yaw_rate=8.0),
                 dict(time=t + 0.25, x=0.0, y=0.0, z=30.0, yaw=math.remainder(4.0, 2 * math.pi), yaw_rate=8.0)]
        pulses, _, _ = detect_samples(x, FS, CF, [CF + 15e3], poses=poses, max_pose_gap=1.0)
        d = pulses[0]
        frac = (d["time"] - (t - 0.25)) / 0.5
        expected = math.remainder(4.0 * frac, 2 * math.pi)
        self.assertAlmostEqual(math.remainder(d["yaw"] - expected, 2 * math.pi), 0.0, delta=1e-3)

    def test_010_no_pose_stale_pose_and_outside_span(self):
        t = 1.5
        x = self._single_pulse(t)
        cases = {
            "stale": [dict(time=t - 0.4, x=0, y=0, z=0, yaw=0), dict(time=t + 0.4, x=0, y=0, z=0, yaw=0)],
            "before_span": [dict(time=t + 0.1, x=0, y=0, z=0, yaw=0), dict(time=t + 0.2, x=0, y=0, z=0, yaw=0)],
            "after_span": [dict(time=t - 0.2, x=0, y=0, z=0, yaw=0), dict(time=t - 0.1, x=0, y=0, z=0, yaw=0)],
        }
        for name, poses in cases.items():
            pulses, _, _ = detect_samples(x, FS, CF, [CF + 15e3], poses=poses, max_pose_gap=0.5)
            self.assertEqual(len(pulses), 1, name)
            self.assertFalse(pulses[0]["pose_valid"], name)
            self.assertNotIn("yaw", pulses[0], name)

    def test_011_malformed_pose_messages_are_dropped(self):
        t = 1.5
        x = self._single_pulse(t)
        tb = gr.top_block()
        src = blocks.vector_source_c(x, False)
        det = pulse_detector(FS, CF, [CF + 15e3])
        dbg = blocks.message_debug()
        tb.connect(src, det)
        tb.msg_connect(det, "pulses", dbg, "store")
        port = pmt.intern("pose")
        bad = [pmt.intern("garbage"), pmt.PMT_NIL,
               pmt.dict_add(pmt.make_dict(), pmt.intern("time"), pmt.from_double(t)),
               pmt.dict_add(pmt.dict_add(pmt.dict_add(pmt.dict_add(pmt.dict_add(
                   pmt.make_dict(), pmt.intern("time"), pmt.intern("soon")), pmt.intern("x"), pmt.from_double(0)),
                   pmt.intern("y"), pmt.from_double(0)), pmt.intern("z"), pmt.from_double(0)),
                   pmt.intern("yaw"), pmt.from_double(0))]
        from gnuradio.gyrocopter.pmtdict import to_pmt
        for m in bad:
            det._post(port, m)
        det._post(port, to_pmt(dict(time=t - 0.1, x=1.0, y=2.0, z=3.0, yaw=0.5)))
        det._post(port, to_pmt(dict(time=t + 0.1, x=1.0, y=2.0, z=3.0, yaw=0.5)))
        tb.run()
        self.assertEqual(dbg.num_messages(), 1)
        d = pmt.to_python(dbg.get_message(0))
        self.assertTrue(d["pose_valid"])
        self.assertAlmostEqual(d["x"], 1.0)

    def test_012_bad_parameters_name_the_parameter(self):
        cases = [
            (dict(samp_rate=0.0, center_freq=CF, tag_freqs=[CF]), "samp_rate"),
            (dict(samp_rate=-1.0, center_freq=CF, tag_freqs=[CF]), "samp_rate"),
            (dict(samp_rate=FS, center_freq=CF, tag_freqs=[]), "tag_freqs"),
            (dict(samp_rate=FS, center_freq=CF, tag_freqs=[CF + 0.6 * FS]), "tag_freqs"),
            (dict(samp_rate=FS, center_freq=CF, tag_freqs=[CF], pulse_width=2e-5), "pulse_width"),
            (dict(samp_rate=FS, center_freq=CF, tag_freqs=[CF], max_pose_gap=0.0), "max_pose_gap"),
            (dict(samp_rate=FS, center_freq=CF, tag_freqs=[CF], freq_tolerance=-5.0), "freq_tolerance"),
        ]
        for kwargs, name in cases:
            with self.assertRaises(ValueError) as ctx:
                pulse_detector(**kwargs)
            self.assertIn(name, str(ctx.exception))

    def test_013_noise_floor_follows_gain_and_ignores_pulses(self):
        rng = np.random.default_rng(13)
        offsets = [-40e3, 40e3]
        dur = 12.0
        n = int(dur * FS)
        # noise power ramps by +6 dB over the recording (a slow gain change);
        # tag 1 sends strong pulses (40 dB E/N0) five times a second
        ramp = 10 ** (6.0 / 10 * np.arange(n) / n)
        x = synth.complex_noise(n, 1.0, rng) * np.sqrt(ramp).astype(np.float32)
        amp = synth.amplitude_for_en0(40.0, WIDTH, FS)
        t = 0.5
        while t < dur - 0.1:
            synth.add_pulse(x, FS, synth.TruePulse(1, t, offsets[1], amp, rng.uniform(0, 6.28), WIDTH))
            t += 0.2
        pulses, det, _ = detect_samples(x.astype(np.complex64), FS, CF, tag_freqs(offsets))
        floor = det.noise_floor_db()
        final_db = 10 * math.log10(ramp[-1])
        # the EMA lags a ramp of 0.5 dB/s by about its 1 s time constant
        self.assertAlmostEqual(floor[0], final_db, delta=0.8)
        self.assertAlmostEqual(floor[1], final_db, delta=0.8)   # pulses do not lift it
        self.assertEqual([d for d in pulses if d["tag"] == 0], [])
        strong = [d for d in pulses if d["tag"] == 1]
        self.assertGreaterEqual(len(strong), int((dur - 0.6) / 0.2) - 1)
        for d in strong:
            local_noise_db = 10 * math.log10(ramp[int(d["time"] * FS)])
            self.assertAlmostEqual(d["noise_db"], local_noise_db, delta=1.0)

    def test_014_expect_pose_waits_for_late_telemetry(self):
        """Telemetry that starts after the first pulse: with expect_pose the
        pulse waits (up to pose_wait) and gets its pose; without, a detector
        that has never seen a pose sends it at once, without one."""
        t = 1.5
        x = self._single_pulse(t)
        from gnuradio.gyrocopter.pmtdict import to_pmt

        class late_telemetry_source(gr.sync_block):
            # streams x in chunks and publishes two poses bracketing the pulse
            # only once the stream is 0.6 s past it
            def __init__(self):
                gr.sync_block.__init__(self, "late_telemetry_source", None, [np.complex64])
                self.message_port_register_out(pmt.intern("pose"))
                self.sent = False

            def work(self, input_items, output_items):
                n0 = self.nitems_written(0)
                n = min(len(output_items[0]), 2048, len(x) - n0)
                if n <= 0:
                    return -1
                output_items[0][:n] = x[n0:n0 + n]
                if not self.sent and (n0 + n) / FS > t + 0.6:
                    for tp in (t - 0.05, t + 0.05):
                        self.message_port_pub(pmt.intern("pose"),
                                              to_pmt(dict(time=tp, x=5.0, y=6.0, z=7.0, yaw=0.25)))
                    self.sent = True
                return n

        for expect, valid in ((True, True), (False, False)):
            tb = gr.top_block()
            src = late_telemetry_source()
            det = pulse_detector(FS, CF, [CF + 15e3], expect_pose=expect, pose_wait=1.0)
            dbg = blocks.message_debug()
            tb.connect(src, det)
            tb.msg_connect(src, "pose", det, "pose")
            tb.msg_connect(det, "pulses", dbg, "store")
            tb.run()
            self.assertEqual(dbg.num_messages(), 1)
            d = pmt.to_python(dbg.get_message(0))
            self.assertEqual(d["pose_valid"], valid, f"expect_pose={expect}")

    # -- bad input (docs/detector.md, "Bad input"). Realistic levels here:
    # noise at -60 dBFS, so full scale 1.0 means what it means for a radio.
    NOISE = 1e-6
    # the channeliser's FFT block at 250 kS/s: N = 2048 points, a 189-tap
    # prototype, L = 1856 new samples, V = 192 samples of history
    BLOCK_L, BLOCK_V = 1856, 192

    def _bad_input_train(self, seed, dur=8.0, en0_db=25.0):
        rng = np.random.default_rng(seed)
        offsets = [-60e3, -10e3, 40e3]
        amp = synth.amplitude_for_en0(en0_db, WIDTH, FS, noise_power=self.NOISE)
        x, truth = synth.pulse_train(FS, dur, offsets, [amp], rng, noise_power=self.NOISE,
                                     drift_hz=1500.0, first_time_s=0.4)
        return x, truth, offsets

    @staticmethod
    def _overlaps(p, t0, t1):
        return p.center_time_s + 0.5 * p.width_s > t0 and p.center_time_s - 0.5 * p.width_s < t1

    def test_015_one_nan_costs_only_the_pulses_of_its_fft_block(self):
        x, truth, offsets = self._bad_input_train(15)
        i_nan = int(2.0 * FS)
        # a pulse of tag 0 across the NaN, one of tag 1 just after its FFT block
        block = i_nan // self.BLOCK_L
        b0 = (block * self.BLOCK_L - self.BLOCK_V) / FS         # block's input span
        b1 = (block + 1) * self.BLOCK_L / FS
        amp = truth[0].amplitude
        extra = [synth.TruePulse(0, 2.0 + 0.004, offsets[0], amp, 0.4, WIDTH),
                 synth.TruePulse(1, b1 + 0.002 + WIDTH / 2, offsets[1], amp, 1.1, WIDTH)]
        truth = [p for p in truth if not any(p.tag == e.tag and abs(p.center_time_s - e.center_time_s) < 0.1
                                             for e in extra)]
        for e in extra:
            synth.add_pulse(x, FS, e)
        truth += extra
        x[i_nan] = complex(np.nan, np.nan)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets))
        pairs, false = synth.match_detections(truth, pulses)
        lost = [p for p, d in pairs if d is None]
        in_block = [p for p in truth if self._overlaps(p, b0, b1)]
        self.assertEqual(false, [])
        self.assertLessEqual(len(lost), len(in_block))
        self.assertTrue(all(self._overlaps(p, b0, b1) for p in lost), lost)
        self.assertGreaterEqual(len(in_block), 1)
        self.assertEqual(det.nonfinite_samples(), 1)
        self.assertEqual(det.zero_samples(), 0)
        self.assertEqual(det.clipped_samples(), 0)
        # detection was suspended over about one pulse width plus a hop
        self.assertLess(det.skipped_samples(), 2 * WIDTH * FS)
        for nf in det.noise_floor_db():
            self.assertAlmostEqual(nf, -60.0, delta=0.5)
        text = " ".join(det.defects())
        self.assertIn("1 non-finite", text)
        self.assertEqual(det.defect_counts()["nonfinite_samples"], 1)

    def test_016_a_one_second_nan_burst_costs_about_that_second(self):
        x, truth, offsets = self._bad_input_train(16, dur=10.0)
        i0, i1 = int(3.0 * FS), int(4.0 * FS)
        burst = np.full(i1 - i0, complex(np.nan, 0.0), dtype=np.complex64)
        burst[::7] = complex(np.inf, 1.0)          # Inf and NaN mixed
        burst[::11] = complex(0.5, -np.inf)
        x[i0:i1] = burst
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets))
        pairs, false = synth.match_detections(truth, pulses)
        self.assertEqual(false, [])
        # what is lost lies within the burst, widened by a pulse width and an
        # FFT block either side; every pulse clear of that is found
        margin = WIDTH + (self.BLOCK_L + self.BLOCK_V) / FS
        for p, d in pairs:
            near = self._overlaps(p, 3.0 - margin, 4.0 + margin)
            inside = self._overlaps(p, 3.0, 4.0)
            if not near:
                self.assertIsNotNone(d, f"pulse at {p.center_time_s:.3f} s lost")
            if inside:
                self.assertIsNone(d, f"pulse at {p.center_time_s:.3f} s reported from NaNs")
        after = [p for p, d in pairs if p.center_time_s > 4.0 + margin]
        self.assertGreaterEqual(len(after), 15)                 # detection resumed
        self.assertEqual(det.nonfinite_samples(), i1 - i0)
        self.assertGreaterEqual(det.skipped_samples(), i1 - i0)
        self.assertLess(det.skipped_samples(), i1 - i0 + 2 * WIDTH * FS)
        for nf in det.noise_floor_db():
            self.assertAlmostEqual(nf, -60.0, delta=0.5)
        for d in pulses:
            self.assertTrue(all(math.isfinite(d[k]) for k in ("time", "rssi_db", "snr_db", "freq_hz")))

    def test_017_all_zero_input_is_reported_and_skipped(self):
        # (a) nothing but zeros: no pulses, one span, no noise floor
        n = int(3.0 * FS)
        pulses, det, _ = detect_samples(np.zeros(n, np.complex64), FS, CF, [CF + 15e3])
        self.assertEqual(pulses, [])
        self.assertEqual(det.zero_samples(), n)
        self.assertEqual(det.zero_spans(), 1)
        self.assertTrue(all(math.isnan(v) for v in det.noise_floor_db()))
        text = " ".join(det.defects())
        self.assertIn("all-zero", text)
        self.assertIn("no clean input", text)
        # (b) a dead second (a stalled source zero-filled) inside a recording,
        # and short zero runs (63 samples) that are not dead spans
        x, truth, offsets = self._bad_input_train(17, dur=8.0)
        i0, i1 = int(2.5 * FS), int(3.5 * FS)
        x[i0:i1] = 0
        for k in range(5):
            j = int((5.0 + 0.5 * k) * FS)
            x[j:j + 63] = 0
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets))
        self.assertEqual(det.zero_samples(), i1 - i0)
        self.assertEqual(det.zero_spans(), 1)
        self.assertEqual(det.nonfinite_samples(), 0)
        pairs, false = synth.match_detections(truth, pulses)
        self.assertEqual(false, [])
        margin = WIDTH + (self.BLOCK_L + self.BLOCK_V) / FS
        lost = [p for p, d in pairs if d is None]
        self.assertTrue(all(self._overlaps(p, 2.5 - margin, 3.5 + margin) for p in lost), lost)
        for nf in det.noise_floor_db():
            self.assertAlmostEqual(nf, -60.0, delta=0.5)   # the dead span did not pull it down

    def test_018_clipping_and_wrong_scaling_are_reported(self):
        x, truth, offsets = self._bad_input_train(18, dur=6.0)
        # strong pulses of tag 2 that saturate a 1.0 full-scale receiver
        for p in truth:
            if p.tag == 2:
                synth.add_pulse(x, FS, synth.TruePulse(2, p.center_time_s, p.freq_offset_hz, 1.5,
                                                       p.phase_rad, WIDTH))
        clipped = (np.clip(x.real, -1, 1) + 1j * np.clip(x.imag, -1, 1)).astype(np.complex64)
        m = np.maximum(np.abs(clipped.real), np.abs(clipped.imag))
        expected = int(np.count_nonzero((m >= np.float32(0.99)) & (m <= np.float32(1.01))))
        self.assertGreater(expected, 1000)
        pulses, det, _ = detect_samples(clipped, FS, CF, tag_freqs(offsets))
        self.assertEqual(det.clipped_samples(), expected)
        self.assertEqual(det.over_range_samples(), 0)
        self.assertIn("clips", " ".join(det.defects()))
        self.assertGreaterEqual(len(pulses), len(truth) - 2)   # still detected
        # the same recording scaled by 1e4 (a cf32 file not in UHD's scale):
        # detection is scale-free, but the floor (+20 dBFS) and the samples
        # beyond full scale are reported
        x2, truth2, _ = self._bad_input_train(19, dur=6.0)
        pulses, det, _ = detect_samples((x2 * 1e4).astype(np.complex64), FS, CF, tag_freqs(offsets))
        pairs, false = synth.match_detections(truth2, pulses)
        self.assertTrue(all(d is not None for _, d in pairs))
        self.assertGreater(det.over_range_samples(), 0.5 * len(x2))
        text = " ".join(det.defects())
        self.assertIn("noise floor", text)
        self.assertIn("beyond full scale", text)
        self.assertEqual(det.defect_counts()["implausible_noise_floor_channels"], 3)
        # ... and by 1e30 (absurd: replaced like NaN, nothing poisons the state)
        pulses, det, _ = detect_samples((x2 * 1e30).astype(np.complex64), FS, CF, tag_freqs(offsets))
        self.assertEqual(pulses, [])
        self.assertEqual(det.over_range_samples(), len(x2))
        self.assertIn("beyond full scale", " ".join(det.defects()))
        # the clean, correctly scaled recording reports nothing
        pulses, det, _ = detect_samples(x2, FS, CF, tag_freqs(offsets))
        self.assertEqual(list(det.defects()), [])
        self.assertEqual(det.defect_counts()["clipped_samples"], 0)

    def test_019_wrong_sample_rate_shows_as_width_rejections(self):
        # recorded at 100 kS/s, declared as 250 kS/s: every pulse lasts
        # 0.4 x 18 ms in the declared time and its carrier sits 2.5 x further out
        rng = np.random.default_rng(19)
        true_fs = 100e3
        declared = [-50e3, 50e3]
        amp = synth.amplitude_for_en0(35.0, WIDTH, true_fs, noise_power=self.NOISE)
        x, truth = synth.pulse_train(true_fs, 20.0, [o / 2.5 for o in declared], [amp], rng,
                                     noise_power=self.NOISE, first_time_s=0.4)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(declared))
        self.assertLessEqual(len(pulses), 2)
        self.assertGreaterEqual(det.rejected_width(), 0.8 * len(truth))
        text = " ".join(det.defects())
        self.assertIn("sample rate", text)
        # the widths point at the true rate (within 15 %)
        rate = float(text.split("fit about ")[1].split(" samples/s")[0])
        self.assertAlmostEqual(rate / true_fs, 1.0, delta=0.15)

    def test_020_detect_and_replay_report_the_defects(self):
        import json
        import os
        import tempfile
        from contextlib import redirect_stdout
        from io import StringIO
        from gnuradio.gyrocopter.cli.main import main as gyro
        from gnuradio.gyrocopter.recordings.sigmf_io import SigMFWriter
        from gnuradio.gyrocopter.replay.session import replay
        x, truth, offsets = self._bad_input_train(20, dur=5.0)
        x[int(2.0 * FS):int(2.0 * FS) + 10] = np.nan
        with tempfile.TemporaryDirectory() as d:
            base = os.path.join(d, "nan")
            with SigMFWriter(base, FS, CF, 1.7e9, datatype="cf32_le",
                             extra_global={"gyrocopter:tag_freqs": tag_freqs(offsets)}) as w:
                w.write(x)
            out = StringIO()
            with redirect_stdout(out):
                self.assertEqual(gyro(["detect", base + ".sigmf-meta", "--json"]), 0)
            summary = json.loads(out.getvalue().strip().splitlines()[-1])
            self.assertEqual(summary["detector_defects"]["nonfinite_samples"], 10)
            self.assertTrue(any("10 non-finite" in t for t in summary["defects"]))
            self.assertGreaterEqual(summary["pulses"], len(truth) - 3)
            r = replay(base + ".sigmf-meta", no_telemetry=True, particles=200, area=(-500, 500, -500, 500))
            self.assertTrue(any("10 non-finite" in t for t in r.summary["issues"]))
            self.assertEqual(r.summary["detector_defects"]["nonfinite_samples"], 10)


    # -- K-pulse mode (docs/detector.md, "K-pulse mode") --
    K = 4
    FOLD = dict(fold_pulses=4)
    OFFSETS20 = list(np.linspace(-100e3, 100e3, 20))

    def _weak_train(self, seed, en0_db, dur=20.0, offsets=None, **kw):
        rng = np.random.default_rng(seed)
        offsets = self.OFFSETS20 if offsets is None else offsets
        amp = synth.amplitude_for_en0(en0_db, WIDTH, FS)
        args = dict(drift_hz=1900.0, first_time_s=0.4, grid_jitter=True, jitter_s=0.001,
                    carrier_walk_hz=1.0)
        args.update(kw)
        x, truth = synth.pulse_train(FS, dur, offsets, [amp], rng, **args)
        return x, truth, offsets

    def _steady(self, truth, dur, K=4, period=1.0):
        """Pulses with K - 1 periods of their train before them and one after:
        a fold can hold them as its newest or as an earlier pulse."""
        first = {}
        for p in truth:
            first[p.tag] = min(first.get(p.tag, 1e9), p.center_time_s)
        return [p for p in truth if p.center_time_s >= first[p.tag] + (K - 1) * period - 0.1
                and p.center_time_s <= dur - 1.3]

    # a weak folded pulse is placed from its jitter window: times off by up to
    # ~15 ms at 10 dB (the matched-filter peak of noise within the window)
    FOLD_MATCH_S = 0.015

    def _steady_pd(self, truth, pulses, dur, period=1.0):
        """(Pd over the steady pulses, their number, detections matching no true pulse)"""
        steady = set(id(p) for p in self._steady(truth, dur, period=period))
        pairs, false = synth.match_detections(truth, pulses, max_dt_s=self.FOLD_MATCH_S)
        found = [d is not None for p, d in pairs if id(p) in steady]
        return sum(found) / len(found), len(found), false

    @staticmethod
    def _fold_ids(pulses):
        return {d["fold_id"] for d in pulses if d["folded"]}

    def test_021_k_pulse_detects_weak_trains_against_theory(self):
        en0_db, dur = 9.5, 20.0
        x, truth, offsets = self._weak_train(21, en0_db, dur)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets), **self.FOLD)
        steady = set(id(p) for p in self._steady(truth, dur))
        all_pairs, false = synth.match_detections(truth, pulses, max_dt_s=self.FOLD_MATCH_S)
        pairs = [(p, d) for p, d in all_pairs if id(p) in steady]
        n = len(pairs)
        pd = sum(d is not None for _, d in pairs) / n
        spread = 3 * math.sqrt(0.25 / n)
        gamma = 10 ** (det.fold_threshold_db() / 10)
        # below: the ideal 4-pulse sum at the detector's threshold, one fold
        # per pulse and 1 dB of implementation loss (each pulse is in K folds)
        pd_lo = float(theory.k_pulse_detection_probability(en0_db - 1.0, gamma, 4))
        self.assertGreaterEqual(pd, pd_lo - spread, f"Pd {pd:.3f} below {pd_lo:.3f}")
        self.assertGreaterEqual(pd, 0.85)
        # the detector alone on the same samples hears few of them
        single, det1, _ = detect_samples(x, FS, CF, tag_freqs(offsets))
        pairs1 = [(p, d) for p, d in synth.match_detections(truth, single)[0] if id(p) in steady]
        pd1 = sum(d is not None for _, d in pairs1) / n
        pd1_hi = float(theory.detection_probability(en0_db, 10 ** (det1.threshold_db() / 10)))
        self.assertLessEqual(pd1, pd1_hi + spread)
        self.assertGreater(pd, pd1 + 0.5)
        self.assertGreater(sum(d["folded"] for d in pulses), 0.8 * len(pulses))
        # false pulses: a handful at most (the matcher's 10 ms is ~ the jitter
        # window's edge); no false fold from noise alone here
        self.assertLessEqual(len(false), 4)
        # the theory counts the search as the detector does
        n_periods, w, dc = det.fold_search_size()
        trials = theory.fold_trials_per_second(2000.0, WIDTH, 4, det.hop_seconds(), w, dc,
                                               det.channel_rate() / 1024, 0.002)
        self.assertAlmostEqual(trials / det.fold_trials_per_second(), 1.0, places=9)
        self.assertEqual(n_periods, 2 * theory.fold_period_grid(4, det.hop_seconds(), 0.002)[1] + 1)
        g_ideal = theory.k_pulse_threshold(6.0, trials, 4)
        self.assertAlmostEqual(theory.k_pulse_en0_db_for_pd(0.9, g_ideal, 4), 8.9, delta=0.2)

    def test_022_k_pulse_false_alarms_on_noise_and_cw(self):
        # noise alone, 20 tag channels x 60 s: the folds' share of the budget
        # and the single pulses' together keep 1 per tag per 10 min (mean 2
        # here; Poisson 99.9 % quantile 7)
        rng = np.random.default_rng(22)
        dur = 60.0
        x = synth.complex_noise(int(dur * FS), 1.0, rng)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(self.OFFSETS20), **self.FOLD)
        events = len(self._fold_ids(pulses)) + sum(not d["folded"] for d in pulses)
        self.assertLessEqual(events, 7, det.fold_counts())
        # CW carriers 1.2 kHz from each tag's carrier (inside its tolerance),
        # as E/N0 of a pulse-long stretch: steady at 25 dB in 5 channels, at
        # 8 dB (below the single-pulse threshold) in 5 and at 3 dB (below the
        # CW mask: what a fold would sum) in 5; in 5 at 25 dB switching on and
        # off at random (on 0.5-2 s, off 1-3 s)
        dur = 20.0
        x = synth.complex_noise(int(dur * FS), 1.0, rng)
        t = np.arange(len(x)) / FS
        for i, o in enumerate(self.OFFSETS20):
            kind = i // 5
            amp = synth.amplitude_for_en0((25.0, 8.0, 3.0, 25.0)[kind], WIDTH, FS)
            tone = amp * np.exp(2j * np.pi * (o + 1200.0) * t)
            if kind == 3:
                gate = np.zeros(len(t), bool)
                t_on = rng.uniform(0.0, 2.0)
                while t_on < dur:
                    t_off = t_on + rng.uniform(0.5, 2.0)
                    gate[(t >= t_on) & (t < t_off)] = True
                    t_on = t_off + rng.uniform(1.0, 3.0)
                tone = tone * gate
            x += tone.astype(np.complex64)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(self.OFFSETS20), **self.FOLD)
        folded = [d for d in pulses if d["folded"]]
        self.assertEqual(folded, [], det.fold_counts())
        self.assertLessEqual(len(pulses), 3)

    def test_023_k_pulse_jitter_and_period_error_at_the_tolerance_edges(self):
        en0_db, dur = 10.5, 16.0
        offsets = self.OFFSETS20[::2]
        j, e = 0.002, 0.002   # the defaults fold_jitter_s, fold_period_tolerance_s

        def pd_of(seed, **kw):
            x, truth, _ = self._weak_train(seed, en0_db, dur, offsets, **kw)
            pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets), **self.FOLD)
            pd, n, _ = self._steady_pd(truth, pulses, dur, kw.get("period_s", 1.0))
            return pd, n

        nominal, n = pd_of(231, jitter_s=0.0)
        # every pulse at +-j, alternating (the largest difference, 2 j, between
        # neighbours), and the true period e off the nominal one, either way
        edge_jitter, _ = pd_of(232, jitter_s=lambda tag, k: j if k % 2 else -j)
        long_period, _ = pd_of(233, jitter_s=0.0, period_s=1.0 + e)
        short_period, _ = pd_of(234, jitter_s=0.0, period_s=1.0 - e)
        spread = 3 * math.sqrt(0.25 / n)
        self.assertGreaterEqual(nominal, 0.9)
        for name, pd in (("jitter", edge_jitter), ("long", long_period), ("short", short_period)):
            self.assertGreaterEqual(pd, nominal - spread - 0.05, name)
        # well beyond the tolerances (the matched filter itself tolerates a
        # fraction of a pulse width) the fold cannot line the pulses up: what
        # single pulses find is left
        off_period, _ = pd_of(235, jitter_s=0.0, period_s=1.0 + 10 * e)
        self.assertLess(off_period, 0.5)

    def test_024_k_pulse_train_with_a_missing_pulse(self):
        en0_db, dur = 10.5, 16.0
        x, truth, offsets = self._weak_train(24, en0_db, dur, skip=lambda tag, k: k == 7)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets), **self.FOLD)
        pd, _, false = self._steady_pd(truth, pulses, dur)
        self.assertGreaterEqual(pd, 0.9)
        # where pulse 7 would have been, a fold of its neighbours emits a pulse
        # only from what is there by itself (FOLD_MIN_TERM, FOLD_MIN_TERM_CARRIED):
        # noise that a weak pulse could be, in at most a third of the 20
        # trains, and reported as weak (low SNR, a wide rssi_sigma_db)
        invented = []
        for tag in range(len(offsets)):
            ts = sorted(p.center_time_s for p in truth if p.tag == tag)
            gap = [a for a, b in zip(ts, ts[1:]) if b - a > 1.5]
            self.assertEqual(len(gap), 1)
            t_missing = gap[0] + 1.0
            invented += [d for d in pulses if d["tag"] == tag and abs(d["time"] - t_missing) < 0.012]
        self.assertLessEqual(len(invented), 7)
        for d in invented:
            self.assertTrue(d["folded"])
            self.assertLess(d["snr_db"], 9.0)
            self.assertGreater(d["rssi_sigma_db"], 1.8)
            # and noise explains it: the windower does not take its RSSI
            # (estimation/windows.py DEFAULT_MAX_NOISE_P)
            self.assertGreater(d["noise_p"], 1e-3)
        # the true pulses' constituents mostly pass that test at 10.5 dB (their
        # median z ~ 1 + 11; noise_p 1e-3 is z ~ 8.3 for this search)
        real = [d for d in pulses if d["folded"] and d not in invented]
        kept = np.mean([d["noise_p"] <= 1e-3 for d in real])
        print(f"kept {kept:.3f} of {len(real)}, invented {len(invented)}")
        self.assertGreater(kept, 0.7)
        self.assertLessEqual(len(false), len(invented) + 3)

    def test_025_random_impulses_are_not_folded(self):
        # noise plus wideband impulses (0.5 ms bursts, 3 per second at random
        # times, from just audible to far over the noise): the hops they fill
        # are broadband and never folded; the strong ones are rejected by the
        # single-pulse test for their width
        rng = np.random.default_rng(25)
        dur = 30.0
        x = synth.complex_noise(int(dur * FS), 1.0, rng)
        n_imp = int(3 * dur)
        starts = rng.integers(0, len(x) - 200, n_imp)
        levels_db = rng.uniform(-5.0, 25.0, n_imp)   # per-sample power over the noise
        for s0, lv in zip(starts, levels_db):
            m = int(0.0005 * FS)
            x[s0:s0 + m] += synth.complex_noise(m, 10 ** (lv / 10), rng)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(self.OFFSETS20), **self.FOLD)
        counts = det.fold_counts()
        # no folded pulse at an impulse; folds overall no more than noise
        # alone gives (budget: 0.5 per tag per 10 min, 10 tag-minutes here)
        t_imp = starts / FS
        at_impulse = [d for d in pulses if np.min(np.abs(t_imp - d["time"])) < 0.02]
        self.assertEqual([d for d in at_impulse if d["folded"]], [], counts)
        self.assertLessEqual(len(self._fold_ids(pulses)), 3, counts)
        self.assertGreater(counts["broadband_rows"], 0)
        # the single-pulse test rejects them too (broadband at the peak, or
        # of the wrong width): a few of the 90 x 20 channel events pass
        self.assertLessEqual(len(at_impulse), 4)
        self.assertGreater(det.defect_counts()["rejected_broadband"], 100)
        # and the same impulses beside a weak train do not stop its folds
        x2, truth, offsets = self._weak_train(251, 10.5, dur)
        for s0, lv in zip(starts, levels_db):
            m = int(0.0005 * FS)
            x2[s0:s0 + m] += synth.complex_noise(m, 10 ** (lv / 10), rng)
        pulses, det, _ = detect_samples(x2, FS, CF, tag_freqs(offsets), **self.FOLD)
        pd, _, false = self._steady_pd(truth, pulses, dur)
        self.assertGreaterEqual(pd, 0.85)
        self.assertLessEqual(len(false), 4)

    def test_026_folded_pulses_once_in_time_order_with_their_pose(self):
        # every 4th pulse strong (22 dB, emitted alone at once), the others
        # weak (10 dB, emitted by folds up to 3 periods later); poses at 10 Hz
        # of a vehicle spinning at 1 rad/s
        dur = 16.0
        strong = synth.amplitude_for_en0(22.0, WIDTH, FS)
        weak = synth.amplitude_for_en0(10.0, WIDTH, FS)
        offsets = self.OFFSETS20[::4]
        rng = np.random.default_rng(26)
        x, truth = synth.pulse_train(FS, dur, offsets, lambda tag, k: strong if k % 4 == 2 else weak,
                                     rng, drift_hz=1900.0, first_time_s=0.4, grid_jitter=True,
                                     jitter_s=0.001, carrier_walk_hz=1.0)
        poses = [dict(time=0.1 * i, x=float(i), y=0.0, z=30.0,
                      yaw=math.remainder(0.1 * i, 2 * math.pi), yaw_rate=1.0)
                 for i in range(int(dur * 10) + 1)]
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets), poses=poses, **self.FOLD)
        for tag in range(len(offsets)):
            ts = [d["time"] for d in pulses if d["tag"] == tag]
            self.assertTrue(all(b > a + 0.5 for a, b in zip(ts, ts[1:])), f"tag {tag}: {ts}")
        pd, _, false = self._steady_pd(truth, pulses, dur)
        self.assertLessEqual(len(false), 2)
        self.assertGreaterEqual(pd, 0.9)
        found = [(p, d) for p, d in synth.match_detections(truth, pulses)[0] if d is not None]
        for p, d in found:
            if p.amplitude == strong:
                self.assertFalse(d["folded"])      # emitted at once, alone
            self.assertTrue(d["pose_valid"])
            self.assertAlmostEqual(d["x"], d["time"] * 10.0, delta=1e-6)
            self.assertAlmostEqual(math.remainder(d["yaw"] - d["time"], 2 * math.pi), 0.0, delta=1e-6)
        weak_found = [d for p, d in found if p.amplitude == weak]
        self.assertGreater(sum(d["folded"] for d in weak_found), 0.8 * len(weak_found))
        self.assertGreater(det.fold_counts()["anchored_folds"], 0)

    def test_030_overlapping_folds_keep_every_constituent(self):
        # folds one long period (3 s) apart: a fold's oldest pulse is 6 s old
        # when it fires, older than pulses other folds (and single pulses)
        # emitted before; while a tag's folds find pulses, its pulses are held
        # until no fold can emit an older one (docs/detector.md "Held folds"),
        # so the per-tag time order drops no constituent of overlapping folds:
        # 24 of 59 were dropped without the hold, on this stream. What it
        # still drops are the older constituents of a tag's first fold, behind
        # the single pulses that left at once before it: at most K - 1 per tag
        dur, period, K = 16.0, 3.0, 3
        x, truth, offsets = self._weak_train(30, 10.0, dur, offsets=self.OFFSETS20[::5])
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets), fold_pulses=K,
                                        fold_period_s=period, fold_period_tolerance_s=0.006)
        counts = det.fold_counts()
        dropped = counts["constituents_dropped_out_of_order"]
        self.assertLessEqual(dropped, (K - 1) * len(offsets), counts)
        self.assertEqual(counts["pulses_held"], len(pulses))   # every pulse, held then out
        for tag in range(len(offsets)):
            ts = [d["time"] for d in pulses if d["tag"] == tag]
            self.assertTrue(all(b > a + 0.5 for a, b in zip(ts, ts[1:])), f"tag {tag}: {ts}")
        _, false = synth.match_detections(truth, pulses, max_dt_s=self.FOLD_MATCH_S)
        self.assertLessEqual(len(false), 2)

    def test_031_channel_state_once_a_second(self):
        # 3 tags, 8 s: a carrier at the noise's power per sample (36 dB over
        # it in the matched filter) on tag 1 from 3 s on;
        # each channel reports its state once a second (docs/detector.md
        # "Channel state"), as core.messages validates and classifies it
        from gnuradio.gyrocopter.core import messages
        from gnuradio.gyrocopter.message_collector import message_collector
        rng = np.random.default_rng(31)
        offsets = [-60e3, 0.0, 45e3]
        dur = 8.0
        amp = synth.amplitude_for_en0(25.0, WIDTH, FS)
        x, truth = synth.pulse_train(FS, dur, offsets, [amp], rng, first_time_s=0.4)
        n = np.arange(len(x))
        cw = np.exp(2j * np.pi * (offsets[1] + 700.0) * n / FS)   # 0 dB per sample
        x = (x + np.where(n >= int(3.0 * FS), cw, 0)).astype(np.complex64)
        tb = gr.top_block()
        det = pulse_detector(FS, CF, tag_freqs(offsets))
        pulses, states = message_collector(), message_collector("states")
        tb.connect(blocks.vector_source_c(x, False), det)
        tb.msg_connect(det, "pulses", pulses, "in")
        tb.msg_connect(det, "channel_state", states, "in")
        tb.run()
        pulses.drain()
        states.drain()
        for tag in range(3):
            st = [m for m in states.items if m["tag"] == tag]
            self.assertIn(len(st), (int(dur) - 1, int(dur)))   # (the last partial block)
            times = [m["time"] for m in st]
            self.assertTrue(all(0.9 < b - a < 1.1 for a, b in zip(times, times[1:])), times)
            for m in st:
                self.assertEqual(messages.classify(m), "channel_state")
                messages.validate_channel_state(m)
            late = [m for m in st if m["time"] > 4.5]
            self.assertTrue(all(m["detecting"] for m in st[1:]))
            # unit noise; the carrier's sidelobes (a rectangular window's fall
            # off slowly) lift its channel's floor: the state shows it deafened
            self.assertTrue(all(abs(m["noise_db"]) < 0.5 for m in st[1:] if m["time"] < 3.0))
            for m in late:
                self.assertEqual(abs(m["noise_db"]) > 1.0, tag == 1, late)
            # the carrier's channel is masked once its medians have climbed
            self.assertTrue(all(m["masked"] == (tag == 1) for m in late), late)
            # pulses heard: the running count and the count since the last report agree
            self.assertEqual(sum(m["pulses_last_s"] for m in st), st[-1]["pulses"])
            self.assertLessEqual(st[-1]["pulses"], sum(1 for d in pulses.items if d["tag"] == tag))
            self.assertGreaterEqual(st[-1]["pulses"], 5)
        self.assertEqual(messages.classify(pulses.items[0]), "pulse")
        with self.assertRaises(messages.MessageError):
            messages.validate_channel_state(dict(states.items[-1], masked_cells=-1))

    def test_027_fold_parameters_name_the_parameter(self):
        base = dict(samp_rate=FS, center_freq=CF, tag_freqs=[CF])
        cases = [(dict(fold_pulses=0), "fold_pulses"), (dict(fold_pulses=17), "fold_pulses"),
                 (dict(fold_pulses=4, fold_period_s=0.05), "fold_period_s"),
                 (dict(fold_pulses=4, fold_period_s=float("nan")), "fold_period_s"),
                 (dict(fold_pulses=4, fold_period_tolerance_s=-1e-3), "fold_period_tolerance_s"),
                 (dict(fold_pulses=4, fold_jitter_s=0.2), "fold_jitter_s"),
                 (dict(fold_pulses=4, fold_drift_hz=-1.0), "fold_drift_hz")]
        for kwargs, name in cases:
            with self.assertRaises(ValueError) as ctx:
                pulse_detector(**base, **kwargs)
            self.assertIn(name, str(ctx.exception))
        det = pulse_detector(**base)
        self.assertEqual(det.fold_pulses(), 1)
        self.assertEqual(det.fold_threshold_db(), 0.0)

    def test_028_rssi_honest_at_low_snr(self):
        # folded pulses at 8 dB: the noise-lucky ones that pass are corrected
        # (posterior mean under a log-uniform prior, docs/detector.md "RSSI at
        # low SNR"): bias within 0.5 dB and the reported sigma within 25 % of
        # the error measured (both at 3 sigma of their sampling spread)
        x, truth, offsets = self._weak_train(28, 8.0, 24.0)
        pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets), **self.FOLD)
        pairs, _ = synth.match_detections(truth, pulses)
        err = np.array([d["rssi_db"] - p.rssi_dbfs for p, d in pairs if d is not None])
        sig = np.array([d["rssi_sigma_db"] for p, d in pairs if d is not None])
        n = len(err)
        self.assertGreater(n, 150)
        rms = float(np.sqrt(np.mean(err ** 2)))
        self.assertLess(abs(float(err.mean())), 0.5 + 3 * err.std() / math.sqrt(n))
        reported = float(np.sqrt(np.mean(sig ** 2)))
        self.assertLess(abs(reported / rms - 1.0), 0.25 + 3 / math.sqrt(2 * n))
        # the uncorrected power-subtraction estimate was ~1.3 dB high here
        raw = np.array([d["snr_db"] for p, d in pairs if d is not None])
        true_db = 8.0
        self.assertGreater(float(np.mean(raw)) - true_db, float(err.mean()) + 0.5)
        # the posterior is the detector's: the same numbers from theory
        z = 1 + 10 ** (pulses[0]["snr_db"] / 10)
        mean_db, sd_db = theory.rssi_posterior_db(z)
        self.assertAlmostEqual(sd_db, pulses[0]["rssi_sigma_db"], delta=0.02)
        self.assertAlmostEqual(mean_db + pulses[0]["noise_db"] - 10 * math.log10(WIDTH * FS),
                               pulses[0]["rssi_db"], delta=0.05)


    def test_029_fold_one_gyration_apart_hears_the_antenna_peak(self):
        # a tag seen through the H antenna turning 40 deg per pulse period
        # (docs/detector.md "Folding one gyration apart"): consecutive pulses
        # sum the pattern over 120 deg, pulses 9 s apart share one gain. The
        # pulse of each gyration nearest boresight, at 11 dB there:
        from gnuradio.gyrocopter.core.antenna import AntennaPattern
        rng = np.random.default_rng(29)
        offsets = self.OFFSETS20[::2]
        pattern = AntennaPattern.load("default")
        peak_db = float(np.max(pattern.gain_db(np.linspace(0, 2 * np.pi, 3600, endpoint=False))))
        phase_deg = rng.uniform(0.0, 360.0, len(offsets))
        period, step_deg, en0_peak_db, dur = 9.0, 40.0, 11.0, 64.0

        def gain_db(tag, k):
            return float(pattern.gain_db(np.radians(phase_deg[tag] + step_deg * k))) - peak_db

        amp = synth.amplitude_for_en0(en0_peak_db, WIDTH, FS)
        x, truth = synth.pulse_train(FS, dur, offsets, lambda tag, k: amp * 10 ** (gain_db(tag, k) / 20),
                                     rng, drift_hz=1900.0, first_time_s=0.4, grid_jitter=True,
                                     jitter_s=0.001, carrier_walk_hz=1.0)
        first = {}
        for p in truth:
            first.setdefault(p.tag, p.center_time_s)
        best, gains = [], []
        for p in truth:
            k = round(p.center_time_s - first[p.tag])
            g = gain_db(p.tag, k)
            if (g >= max(gain_db(p.tag, k + d) for d in range(-4, 5))
                    and first[p.tag] + 3 * period - 0.1 <= p.center_time_s <= dur - 1.3):
                best.append(id(p))
                gains.append(g)
        n = len(best)
        self.assertGreaterEqual(n, 30)

        def pd_of(**kw):
            pulses, det, _ = detect_samples(x, FS, CF, tag_freqs(offsets), **kw)
            pairs, _ = synth.match_detections(truth, pulses, max_dt_s=self.FOLD_MATCH_S)
            return sum(d is not None for p, d in pairs if id(p) in best) / n, det

        pd_gyration, det = pd_of(fold_pulses=4, fold_period_s=period)
        pd_consecutive, _ = pd_of(fold_pulses=4)
        # below: the ideal 4-pulse sum at the pulses' own E/N0 less 1 dB of
        # implementation loss (test 021), averaged over them
        gamma = 10 ** (det.fold_threshold_db() / 10)
        pd_lo = float(np.mean(theory.k_pulse_detection_probability(
            en0_peak_db + np.array(gains) - 1.0, gamma, 4)))
        spread = 3 * math.sqrt(0.25 / n)
        self.assertGreaterEqual(pd_gyration, pd_lo - spread, f"Pd {pd_gyration:.3f} below {pd_lo:.3f}")
        self.assertGreaterEqual(pd_gyration, 0.85)
        # the consecutive fold sums those pulses with weaker ones (0.6 here):
        # 3 sigma of the difference of two binomials is 0.25 at n = 40
        self.assertGreater(pd_gyration - pd_consecutive, 0.1)
        self.assertAlmostEqual(theory.gyration_fold_period_s(1.0, step_deg)[0], period)

if __name__ == "__main__":
    gr_unittest.run(qa_pulse_detector)
