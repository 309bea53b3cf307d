#!/usr/bin/env python3
"""Benchmark of pulse_detector: speed beside a stock GNU Radio chain, and
sensitivity beside the ideal noncoherent detector, in one run.

    . scripts/env.sh && .venv/bin/python examples/bench_detector.py --json

Throughput: samples/s through vector_source -> head -> pulse_detector at
3 MS/s (a B200mini's rate) with 1, 5 and 20 tags, one core (the flowgraph
has one busy block), beside vector_source -> head -> null_sink (what the
source alone costs) and the stock single-tag chain freq_xlating_fir_filter_ccc
-> complex_to_mag_squared -> moving_average_ff -> threshold_ff on the same
samples (64k-item stream buffers for every chain), with firdes.low_pass (Hamming, GRC's default) and, as a harder
reference, a Kaiser 70 dB design of the same selectivity as ours.

Sensitivity: P_d against pulse E/N0 (20 tags, random carrier within the
+-2 kHz tolerance, random phase and time), false alarms on noise alone, RSSI
and time errors; theory from gyrocopter.analysis.detection_theory. A PNG of P_d
against E/N0 is written beside the JSON.

K-pulse mode (docs/detector.md, "K-pulse mode"), K = 2, 4, 8 with the block's
default tolerances: P_d per pulse E/N0 down to 4 dB (tags pulsing every 1 s
with 1 ms of jitter about a regular train and a carrier drifting 1 Hz per
pulse; a pulse counts as detected when it is emitted, alone or folded, over
the pulses a fold can hold, i.e. with K - 1 periods of their train before
them), beside the ideal K-pulse sum with the search's hypotheses counted as
the detector counts them (its fold_trials_per_second()); false alarms per tag
per 10 minutes with K = 4 on noise and on noise with a CW carrier in every tag
channel (a false fold counts once however many pulses it emits); throughput
with K = 4 and 20 tags; the RSSI bias, rms error and reported sigma of the
pulses found at 8 dB with K = 4. The fold runs stream their samples from a
Python source (3 MS/s x 20 s does not fit in memory as one array).
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np
import pmt
from gnuradio import analog, blocks, filter as grfilter, gr
from gnuradio.fft import window
from gnuradio.filter import firdes

from gnuradio.gyrocopter import pulse_detector
from gnuradio.gyrocopter.testing.detect_flowgraph import detect_samples
from gnuradio.gyrocopter.message_collector import message_collector
from gnuradio.gyrocopter.analysis import detection_theory as theory
from gnuradio.gyrocopter.testing import iq_pulses as synth

FS = 3e6
CF = 150.0e6
WIDTH = 0.018
TOL = 2000.0


def tag_offsets(n):
    return [1e5] if n == 1 else list(np.linspace(-0.4 * FS, 0.4 * FS, n))


def time_flowgraph(build, n_items, repeats):
    """Median wall time of building and running a flowgraph over n_items."""
    walls = []
    for _ in range(repeats):
        tb = build()
        t0 = time.perf_counter()
        tb.run()
        walls.append(time.perf_counter() - t0)
    return float(np.median(walls))


BUFFER_ITEMS = 65536  # the same stream buffers for every chain measured


def throughput(buf, n_items, repeats):
    def source(tb):
        src = blocks.vector_source_c(buf, True)
        head = blocks.head(gr.sizeof_gr_complex, n_items)
        src.set_min_output_buffer(BUFFER_ITEMS)
        head.set_min_output_buffer(BUFFER_ITEMS)
        tb.connect(src, head)
        return head

    def only_source():
        tb = gr.top_block()
        tb.connect(source(tb), blocks.null_sink(gr.sizeof_gr_complex))
        return tb

    def detector(ntags, **kw):
        def build():
            tb = gr.top_block()
            det = pulse_detector(FS, CF, [CF + o for o in tag_offsets(ntags)], **kw)
            tb.connect(source(tb), det)
            tb._keep = det
            return tb
        return build

    def stock(taps, decim):
        def build():
            tb = gr.top_block()
            xlate = grfilter.freq_xlating_fir_filter_ccc(decim, taps, 1e5, FS)
            mag = blocks.complex_to_mag_squared()
            n_avg = max(1, int(round(WIDTH * FS / decim)))
            avg = blocks.moving_average_ff(n_avg, 1.0 / n_avg, 4000)
            thr = blocks.threshold_ff(2.0, 4.0)
            tb.connect(source(tb), xlate, mag, avg, thr, blocks.null_sink(gr.sizeof_float))
            return tb
        return build

    out = {}
    out["msps_source_only"] = n_items / time_flowgraph(only_source, n_items, repeats) / 1e6
    for ntags, key in [(1, "msps_1tag"), (5, "msps_5tags"), (20, "msps_20tags")]:
        out[key] = n_items / time_flowgraph(detector(ntags), n_items, repeats) / 1e6
    out["msps_20tags_k4"] = n_items / time_flowgraph(detector(20, fold_pulses=4), n_items, repeats) / 1e6
    # folded one gyration (9 s at 40 deg/s) apart: the same additions per hop over
    # 9 x more rows kept (docs/detector.md "Folding one gyration apart")
    out["msps_20tags_k4_gyration"] = n_items / time_flowgraph(
        detector(20, fold_pulses=4, fold_period_s=9.0), n_items, repeats) / 1e6
    half_band = TOL + 1.0 / WIDTH
    decim = 256  # the channel rate of our channeliser at 3 MS/s (11.7 kHz)
    hamming = firdes.low_pass(1.0, FS, half_band + 500.0, 1000.0, window.WIN_HAMMING)
    kaiser = firdes.low_pass_2(1.0, FS, (half_band + FS / decim / 2) / 2,
                               FS / decim / 2 - half_band, 70.0)
    out["msps_stock_1tag"] = n_items / time_flowgraph(stock(hamming, decim), n_items, repeats) / 1e6
    out["msps_stock_1tag_kaiser"] = n_items / time_flowgraph(stock(kaiser, decim), n_items, repeats) / 1e6
    out["stock_taps_hamming"] = len(hamming)
    out["stock_taps_kaiser"] = len(kaiser)
    # the ratios the targets are set on, within this run (docs/detector.md "Units")
    out["ratio_20tags_to_stock"] = out["msps_20tags"] / out["msps_stock_1tag"]
    out["ratio_20tags_k4_to_stock"] = out["msps_20tags_k4"] / out["msps_stock_1tag"]
    out.update(unit_costs(source, n_items, ""))
    out.update(unit_costs(source, n_items, "_k4", fold_pulses=4))
    return out


def unit_costs(source, n_items, suffix, **kw):
    """Wall ns per input sample spent in each unit of the detector with 20
    tags (its own clock, docs/detector.md "Units"): ns_per_sample_<unit><suffix>."""
    tb = gr.top_block()
    det = pulse_detector(FS, CF, [CF + o for o in tag_offsets(20)], **kw)
    tb.connect(source(tb), det)
    det.set_unit_timing(True)
    tb.run()
    costs = {f"ns_per_sample_{unit}{suffix}": 1e9 * s / n_items
             for unit, s in sorted(det.unit_seconds().items())}
    costs[f"ns_per_sample_units_total{suffix}"] = sum(costs.values())
    return costs


def sensitivity(en0_grid, seconds_per_point, rng, progress):
    offsets = tag_offsets(20)
    rows = []
    threshold_db = None
    for en0_db in en0_grid:
        amp = synth.amplitude_for_en0(en0_db, WIDTH, FS)
        x, truth = synth.pulse_train(FS, seconds_per_point, offsets, [amp], rng,
                                     drift_hz=TOL * 0.95, first_time_s=0.4)
        pulses, det, _ = detect_samples(x, FS, CF, [CF + o for o in offsets])
        threshold_db = det.threshold_db()
        pairs, false = synth.match_detections(truth, pulses, max_dt_s=0.01)
        found = [(p, d) for p, d in pairs if d is not None]
        rssi_err = [d["rssi_db"] - p.rssi_dbfs for p, d in found]
        time_err = [d["time"] - p.center_time_s for p, d in found]
        rows.append(dict(en0_db=en0_db, n=len(pairs), pd=len(found) / len(pairs),
                         rssi_bias_db=float(np.mean(rssi_err)) if found else None,
                         rssi_std_db=float(np.std(rssi_err)) if found else None,
                         time_rms_ms=float(np.sqrt(np.mean(np.square(time_err)))) * 1e3 if found else None,
                         false_in_run=len(false)))
        progress(f"E/N0 {en0_db:5.1f} dB: Pd {rows[-1]['pd']:.3f} ({len(pairs)} pulses)")
    return rows, threshold_db


def false_alarms(seconds, progress):
    offsets = tag_offsets(20)
    tb = gr.top_block()
    src = analog.fastnoise_source_c(analog.GR_GAUSSIAN, 1.0, 12345, 2 ** 22)
    head = blocks.head(gr.sizeof_gr_complex, int(seconds * FS))
    det = pulse_detector(FS, CF, [CF + o for o in offsets])
    col = message_collector()
    tb.connect(src, head, det)
    tb.msg_connect(det, "pulses", col, "in")
    t0 = time.perf_counter()
    tb.run()
    col.drain()
    progress(f"noise only: {len(col.items)} false alarms in {20 * seconds / 60:.0f} tag-minutes "
             f"({time.perf_counter() - t0:.1f} s)")
    return len(col.items), det.rejected_long(), det.rejected_width()


class plan_source(gr.sync_block):
    """Noise plus the pulses of a plan (testing.iq_pulses.pulse_train_plan),
    rendered block by block: the same samples whatever the scheduler's chunks."""
    BLOCK = 65536

    def __init__(self, truth, n_items, seed, extra=None):
        gr.sync_block.__init__(self, "plan_source", None, [np.complex64])
        n_items = -(-n_items // self.BLOCK) * self.BLOCK   # whole blocks
        self.truth, self.n_items, self.seed, self.extra = truth, n_items, seed, extra
        self.set_output_multiple(self.BLOCK)

    def work(self, input_items, output_items):
        out = output_items[0]
        start = self.nitems_written(0)
        if start >= self.n_items:
            return -1
        n = min(len(out), self.n_items - start)
        for b0 in range(0, n, self.BLOCK):
            g = start + b0
            m = min(self.BLOCK, n - b0)
            rng = np.random.default_rng([self.seed, g // self.BLOCK])
            out[b0:b0 + m] = synth.render(self.truth, FS, g, m, rng)
            if self.extra is not None:
                out[b0:b0 + m] += self.extra(g, m)
        return n


def run_fold(truth, seconds, seed, fold_pulses, extra=None, offsets=None):
    """Pulses of the detector over a planned stream; returns (pulses, detector)."""
    offsets = tag_offsets(20) if offsets is None else offsets
    tb = gr.top_block()
    src = plan_source(truth, int(seconds * FS), seed, extra)
    det = pulse_detector(FS, CF, [CF + o for o in offsets], fold_pulses=fold_pulses)
    col = message_collector()
    tb.connect(src, det)
    tb.msg_connect(det, "pulses", col, "in")
    tb.run()
    col.drain()  # what the detector published at stop (held folds)
    return col.items, det


def steady_pairs(truth, pulses, fold_pulses, seconds, period=1.0):
    """(pairs over the pulses a fold can hold, detections matching no pulse)."""
    first = {}
    for p in truth:
        first[p.tag] = min(first.get(p.tag, 1e9), p.center_time_s)
    steady = {id(p) for p in truth
              if first[p.tag] + (fold_pulses - 1) * period - 0.1 <= p.center_time_s <= seconds - 1.3}
    # (a weak folded pulse is placed within its jitter window: 15 ms, as the QA tests)
    pairs, false = synth.match_detections(truth, pulses, max_dt_s=0.015)
    return [(p, d) for p, d in pairs if id(p) in steady], false


def fold_sensitivity(fold_pulses, en0_grid, seconds, seed, progress):
    """P_d against E/N0 with K-pulse folding (20 tags); rows and the detector."""
    offsets = tag_offsets(20)
    rows, det = [], None
    for i, en0_db in enumerate(en0_grid):
        rng = np.random.default_rng([seed, fold_pulses, i])
        amp = synth.amplitude_for_en0(en0_db, WIDTH, FS)
        truth = synth.pulse_train_plan(seconds, offsets, [amp], rng, drift_hz=TOL * 0.95,
                                       first_time_s=0.4, grid_jitter=True, jitter_s=0.001,
                                       carrier_walk_hz=1.0)
        pulses, det = run_fold(truth, seconds, seed + 100 * fold_pulses + i, fold_pulses)
        pairs, false = steady_pairs(truth, pulses, fold_pulses, seconds)
        found = [(p, d) for p, d in pairs if d is not None]
        err = np.array([d["rssi_db"] - p.rssi_dbfs for p, d in found])
        sig = np.array([d["rssi_sigma_db"] for p, d in found])
        false_ids = {id(d) for d in false}
        folds = {}
        for d in pulses:
            if d["folded"]:
                folds.setdefault(d["fold_id"], []).append(d)
        rows.append(dict(en0_db=en0_db, n=len(pairs), pd=len(found) / len(pairs),
                         folded_share=float(np.mean([d["folded"] for _, d in found])) if found else None,
                         rssi_bias_db=float(err.mean()) if found else None,
                         rssi_rms_error_db=float(np.sqrt(np.mean(err ** 2))) if found else None,
                         rssi_sigma_reported_db=float(np.sqrt(np.mean(sig ** 2))) if found else None,
                         false_pulses=len(false),
                         false_folds=sum(all(id(d) in false_ids for d in v) for v in folds.values())))
        progress(f"K={fold_pulses} E/N0 {en0_db:5.1f} dB: Pd {rows[-1]['pd']:.3f} ({len(pairs)} pulses)")
    return rows, det


def fold_false_alarms(seconds, fold_pulses, cw, progress):
    """False alarms per tag per 10 min with folding: noise alone, or noise
    with a steady CW carrier 1.2 kHz from every tag's carrier (inside its
    tolerance: 25 dB over a pulse's E/N0 in half the channels, 3 dB, under
    the CW mask, in the others)."""
    offsets = tag_offsets(20)
    extra = None
    if cw:
        amps = np.array([synth.amplitude_for_en0(25.0 if i % 2 else 3.0, WIDTH, FS) for i in range(20)])
        freqs = np.array([o + 1200.0 for o in offsets])
        n = np.arange(plan_source.BLOCK)
        tones = (amps[:, None] * np.exp(2j * np.pi * freqs[:, None] * n[None, :] / FS)).astype(np.complex64)

        def extra(g, m):
            # each tone's block at its phase at sample g
            phase = np.exp(2j * np.pi * freqs * (g / FS)).astype(np.complex64)
            return (phase @ tones[:, :m]).astype(np.complex64)
    pulses, det = run_fold([], seconds, 4242 + int(cw), fold_pulses, extra=extra)
    folds = {d["fold_id"] for d in pulses if d["folded"]}
    singles = sum(not d["folded"] for d in pulses)
    progress(f"K={fold_pulses} {'noise + CW' if cw else 'noise'}: {len(folds)} false folds, "
             f"{singles} false single pulses in {20 * seconds / 60:.0f} tag-minutes")
    return (len(folds) + singles) / 20.0 / (seconds / 600.0), det


def en0_at_pd(rows, target):
    en0 = np.array([r["en0_db"] for r in rows])
    pd = np.array([r["pd"] for r in rows])
    above = np.nonzero(pd >= target)[0]
    if len(above) == 0 or above[0] == 0:
        return None
    i = above[0]
    return float(en0[i - 1] + (target - pd[i - 1]) * (en0[i] - en0[i - 1]) / (pd[i] - pd[i - 1]))


def plot(rows, threshold_db, fold, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    en0 = np.array([r["en0_db"] for r in rows])
    grid = np.linspace(min(en0.min(), 4.0), en0.max(), 300)
    g_ideal = theory.threshold_for_false_alarms(6.0, TOL, WIDTH)
    g_ours = 10 ** (threshold_db / 10)
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    ax.plot(grid, theory.detection_probability(grid, g_ideal), "k-",
            label=f"ideal, 1 pulse, 1 FA/tag/10 min (gamma={g_ideal:.1f})")
    ax.plot(grid, theory.detection_probability(grid, g_ours), "k--",
            label=f"ideal at our threshold ({threshold_db:.2f} dB)")
    ax.plot(en0, [r["pd"] for r in rows], "o-", color="C0", label="pulse_detector, K = 1")
    for i, (K, f) in enumerate(sorted(fold.items())):
        g = theory.k_pulse_threshold(6.0, f["trials_per_second"], K)
        c = f"C{i + 1}"
        ax.plot(grid, theory.k_pulse_detection_probability(grid, g, K), "-", color=c, lw=0.8,
                label=f"ideal K = {K}, search counted")
        ax.plot([r["en0_db"] for r in f["curve"]], [r["pd"] for r in f["curve"]], "s-", color=c,
                label=f"pulse_detector, K = {K}")
    ax.axhline(0.9, color="0.7", lw=0.8)
    ax.set_xlabel("pulse E/N0 (dB)")
    ax.set_ylabel("probability of detection")
    ax.set_title("gr-gyrocopter pulse_detector, 3 MS/s, 20 tags, +-2 kHz")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


PARTS = ("throughput", "single", "fa", "fold")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    ap.add_argument("--seconds", type=float, default=20.0, help="signal seconds per throughput run")
    ap.add_argument("--repeats", type=int, default=3, help="runs per throughput figure (median)")
    ap.add_argument("--fa-minutes", type=float, default=10.0,
                    help="minutes of noise per tag channel for the false-alarm count (20 channels)")
    ap.add_argument("--pd-seconds", type=float, default=12.0,
                    help="signal seconds per E/N0 point (folds: + 2 (K - 1) s)")
    ap.add_argument("--fold-grid", default="4,5,6,7,8,9,10,11,12,14",
                    help="E/N0 grid (dB) of the K-pulse curves")
    ap.add_argument("--out", default="results/bench_detector", help="folder for the plot and JSON")
    ap.add_argument("--throughput-only", action="store_true",
                    help="measure the throughput figures and unit costs only (--parts throughput)")
    ap.add_argument("--parts", default=",".join(PARTS),
                    help="comma-separated parts to run, of " + ", ".join(PARTS) +
                         " (single: the K = 1 curve; fa: K = 1 false alarms on noise and"
                         " noise + CW; fold: the K = 2, 4, 8 curves and their false alarms)")
    args = ap.parse_args()
    parts = ["throughput"] if args.throughput_only else [p for p in args.parts.split(",") if p]
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        ap.error(f"--parts: unknown part(s) {', '.join(unknown)} (known: {', '.join(PARTS)})")
    for name in ("seconds", "fa_minutes", "pd_seconds"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            ap.error(f"--{name.replace('_', '-')} must be a positive number of seconds/minutes, got {v}")
    if args.repeats < 1:
        ap.error(f"--repeats must be at least 1, got {args.repeats}")
    os.makedirs(args.out, exist_ok=True)

    def progress(msg):
        print(f"[bench_detector] {msg}", file=sys.stderr, flush=True)

    # the fixtures' unit noise power sits at full scale (0 dBFS), which the
    # detector rightly reports on every run as clipping and samples beyond
    # full scale (docs/detector.md, "Bad input"): keep the log to errors
    gr.logging().set_default_level(gr.log_levels.error)

    rng = np.random.default_rng(2026)
    # throughput buffer: noise plus 20 tags' pulses at 20 dB (realistic work);
    # drawn whatever the parts, so the K = 1 curve has the same seeds
    x, _ = synth.pulse_train(FS, 2 ** 22 / FS, tag_offsets(20),
                             [synth.amplitude_for_en0(20.0, WIDTH, FS)], rng, drift_hz=1500.0)
    result = {}
    if "throughput" in parts:
        n_items = int(args.seconds * FS)
        progress("throughput ...")
        result.update(throughput(x, n_items, args.repeats))
        progress(", ".join(f"{k} {v:.1f}" for k, v in result.items()))

    rows, threshold_db, fold = None, None, {}
    if "single" in parts:
        en0_grid = [4.0, 6.0, 8.0, 10.0, 11.0, 12.0, 13.0, 13.5, 14.0, 14.5, 15.0, 16.0, 17.0, 18.0, 20.0]
        rows, threshold_db = sensitivity(en0_grid, args.pd_seconds, rng, progress)
        g_ideal = theory.threshold_for_false_alarms(6.0, TOL, WIDTH)
        by_en0 = {r["en0_db"]: r for r in rows}
        result.update({
            "threshold_db": threshold_db,
            "pd_at_15db": by_en0[15.0]["pd"],
            "en0_db_for_pd90": en0_at_pd(rows, 0.9),
            "theory_en0_db_for_pd90": theory.en0_db_for_pd(0.9, g_ideal),
            "theory_en0_db_for_pd90_at_our_threshold": theory.en0_db_for_pd(0.9, 10 ** (threshold_db / 10)),
            "rssi_rms_error_db_at_20db": by_en0[20.0]["rssi_std_db"],
            "rssi_bias_db_at_20db": by_en0[20.0]["rssi_bias_db"],
            "rssi_bound_db_at_20db": float(theory.rssi_std_bound_db(20.0)),
            "time_rms_error_ms_at_15db": by_en0[15.0]["time_rms_ms"],
            "curve": rows,
        })
    if "fa" in parts:
        n_fa, n_long, n_width = false_alarms(args.fa_minutes * 60.0, progress)
        result.update({
            "false_alarms_per_tag_per_10min": n_fa / 20.0 / (args.fa_minutes / 10.0),
            "false_alarm_tag_minutes": 20.0 * args.fa_minutes,
            "noise_events_rejected_long": n_long,
            "noise_events_rejected_width": n_width,
            # K = 1 over noise with the CW carriers of the K = 4 run
            "false_alarms_per_tag_per_10min_cw":
                fold_false_alarms(args.fa_minutes * 60.0, 1, True, progress)[0],
        })
    if "fold" in parts:
        fold_grid = [float(v) for v in args.fold_grid.split(",")]
        for K in (2, 4, 8):
            seconds = args.pd_seconds + 2.0 * (K - 1)
            frows, fdet = fold_sensitivity(K, fold_grid, seconds, 2026, progress)
            trials = fdet.fold_trials_per_second()
            g = theory.k_pulse_threshold(6.0, trials, K)
            fold[K] = dict(curve=frows, threshold_db=fdet.fold_threshold_db(), trials_per_second=trials,
                           search=list(fdet.fold_search_size()),
                           en0_db_for_pd90=en0_at_pd(frows, 0.9),
                           theory_en0_db_for_pd90=theory.k_pulse_en0_db_for_pd(0.9, g, K),
                           ideal_en0_db_for_pd90_no_search=theory.k_pulse_en0_db_for_pd(
                               0.9, theory.k_pulse_threshold(6.0, theory.independent_cells_per_second(TOL, WIDTH), K), K))
        for K in (2, 4, 8):
            result[f"en0_db_for_pd90_k{K}"] = fold[K]["en0_db_for_pd90"]
            result[f"theory_en0_db_for_pd90_k{K}"] = fold[K]["theory_en0_db_for_pd90"]
        at8 = next(r for r in fold[4]["curve"] if r["en0_db"] == 8.0) if 8.0 in fold_grid else {}
        result.update({
            "false_alarms_per_tag_per_10min_k4": fold_false_alarms(args.fa_minutes * 60.0, 4, False, progress)[0],
            "false_alarms_per_tag_per_10min_k4_cw": fold_false_alarms(args.fa_minutes * 60.0, 4, True, progress)[0],
            "false_alarms_per_tag_per_10min_k8": fold_false_alarms(args.fa_minutes * 60.0, 8, False, progress)[0],
            "rssi_bias_db_at_8db": at8.get("rssi_bias_db"),
            "rssi_rms_error_db_at_8db": at8.get("rssi_rms_error_db"),
            "rssi_sigma_reported_db_at_8db": at8.get("rssi_sigma_reported_db"),
            "fold": {f"k{K}": v for K, v in fold.items()},
        })
    if rows is not None:
        png = os.path.join(args.out, "pd_vs_en0.png")
        plot(rows, threshold_db, fold, png)
        progress(f"wrote {png}")
    write_json_atomic(os.path.join(args.out, "bench_detector.json"), result)
    summary = {k: v for k, v in result.items() if k not in ("curve", "fold")}
    for k, v in summary.items():
        print(f"{k:42s} {v:.3f}" if isinstance(v, float) else f"{k:42s} {v}")
    if args.json:
        print(json.dumps(result))
    return 0


def write_json_atomic(path, obj):
    """Write, flush, rename: a reader never sees half a file."""
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


if __name__ == "__main__":
    sys.exit(main())
