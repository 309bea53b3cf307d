/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// The DSP of pulse_detector, with no dependency on the GNU Radio scheduler:
// feed samples in, get detections (in sample indices) out.
//
// Stage 1, channeliser (overlap-save fast convolution): one forward FFT of
//   size N per hop of L input samples; for each tag, the Nsmall = N / D bins
//   around its carrier are weighted by a Kaiser low-pass prototype and
//   inverse-transformed, giving that tag's channel decimated by D. The cost
//   per input sample is one share of the big FFT, whatever the tag count.
// Stage 2, matched filter per tag: every hop of h2 channel samples, the last
//   N2 = pulse_width * fs_d samples are zero-padded to M2 and transformed;
//   |Y(f)|^2 for f within +-freq_tolerance of the carrier is the
//   noncoherent matched-filter statistic of a rectangular pulse of the
//   nominal width at frequency f and unknown phase.
// Noise floor: log-domain EMA (with a clamped step) of the per-hop median of
//   |Y|^2 across frequency cells: robust to pulses and to a few CW cells.
// CW mask: a per-cell running median (sign-step tracker); cells whose median
//   sits above the noise floor are continuous carriers and are excluded.
// Events: contiguous hops above threshold; the peak is refined on the
//   buffered channel samples (integer time search, parabolic frequency), then
//   width (maximum-likelihood edges) and RSSI are measured.
// K-pulse fold (docs/detector.md, "K-pulse mode"; off with fold_pulses = 1):
//   per tag channel the normalised cell powers of every hop are kept over the
//   last K periods (dilated over the jitter window and the carrier drift);
//   at every hop the noncoherent sum of the newest cell power and the K - 1
//   earlier ones at the positions of each period hypothesis is tested
//   against a threshold set from the false-alarm budget counting every
//   hypothesis. A fold emits its constituent pulses (measured like single
//   ones, flagged folded) that were not emitted before, per tag in time order.
// Bad input (docs/detector.md, "Bad input"): every sample is screened as it
//   enters. NaN/Inf (and absurd magnitudes) are replaced by zero; they and
//   runs of exact zeros mark an invalid span, and stage-2 hops whose window
//   touches one are skipped (no noise-floor, CW-mask or event update), so
//   detection resumes at the first clean window after it. Clipped and
//   over-range samples are counted; the noise floor and the width rejections
//   are checked against what a right format and sample rate would give.

#ifndef INCLUDED_GYROCOPTER_PULSE_DETECTOR_CORE_H
#define INCLUDED_GYROCOPTER_PULSE_DETECTOR_CORE_H

#include <gnuradio/fft/fft.h>
#include <gnuradio/gr_complex.h>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace gr {
namespace gyrocopter {

struct detector_config {
    double samp_rate = 0.0;
    double center_freq = 0.0;
    std::vector<double> tag_freqs;
    double pulse_width = 0.018;
    double freq_tolerance = 2000.0;
    double threshold_db = 0.0; // <= 0: from false_alarms_per_hour
    double false_alarms_per_hour = 6.0;
    double min_width_factor = 0.5;
    double max_width_factor = 2.0;
    // K-pulse fold (docs/detector.md, "K-pulse mode"); fold_pulses = 1: off
    int fold_pulses = 1;
    double fold_period_s = 1.0;            // nominal pulse period
    double fold_period_tolerance_s = 0.002; // |true period - nominal| at most this
    double fold_jitter_s = 0.002;          // each pulse within +- this of a regular train
    double fold_drift_hz = 5.0;           // carrier change across the K pulses
};

struct detection {
    int tag;
    double freq_hz;        // absolute carrier estimate
    double center_sample;  // pulse centre, fractional input-sample index
    double rssi_dbfs;      // 10 log10 |A|^2
    double snr_db;         // matched-filter output SNR (E/N0 estimate)
    double noise_dbfs;     // noise power per complex input sample
    double width_s;
    double rssi_sigma_db;  // standard deviation of rssi_dbfs expected from the SNR
    double noise_p = 0.0;  // probability that noise alone reaches its power in its search
    bool folded = false;   // emitted by a K-pulse fold (not strong enough alone)
    int64_t fold_id = -1;  // the fold that emitted it (-1: a single detection)
};

class pulse_detector_core
{
public:
    explicit pulse_detector_core(const detector_config& cfg);
    ~pulse_detector_core();

    //! Process n samples; detections are appended to out.
    void process(const gr_complex* in, size_t n, std::vector<detection>& out);

    double threshold_db() const { return d_threshold_db; }
    int decimation() const { return d_decim; }
    double channel_rate() const { return d_fs_d; }
    uint64_t rejected_long() const { return d_rejected_long; }
    uint64_t rejected_width() const { return d_rejected_width; }
    std::vector<double> noise_floor_dbfs() const;

    // -- K-pulse fold (docs/detector.md, "K-pulse mode") --
    int fold_pulses() const { return d_cfg.fold_pulses; }
    //! threshold of the fold sum (dB over the noise mean of one term), 0 when off
    double fold_threshold_db() const { return d_fold_threshold_db; }
    //! independent hypotheses the fold search tests per second (the count the
    //! threshold is set from: frequency cells x time positions x period
    //! hypotheses x jitter windows and drift cells of the K - 1 earlier pulses)
    double fold_trials_per_second() const { return d_fold_trials; }
    //! period hypotheses tested, jitter window half-width (hops), drift (cells)
    int fold_period_hypotheses() const { return int(d_fold_offsets.size()); }
    int fold_window_hops() const { return d_fold_w; }
    int fold_drift_cells() const { return d_fold_dc; }
    //! seconds per hop of the matched filter (the time grid of the search)
    double hop_seconds() const { return double(d_hop2) / d_fs_d; }
    //! fold counters by name (folds, pulses emitted, skipped, dropped)
    std::map<std::string, uint64_t> fold_counts() const;

    // -- bad input (docs/detector.md, "Bad input") --
    //! samples with a NaN or Inf component (replaced by zero)
    uint64_t nonfinite_samples() const { return d_nonfinite; }
    //! samples with |I| or |Q| in [0.99, 1.01]: at full scale (clipped)
    uint64_t clipped_samples() const { return d_clipped; }
    //! finite samples with |I| or |Q| > 1.01: beyond any format's full scale
    uint64_t over_range_samples() const { return d_over_range; }
    //! samples in runs of >= ZERO_RUN_MIN exact zeros, and the number of runs
    uint64_t zero_samples() const;
    uint64_t zero_spans() const;
    //! input samples over which detection was suspended (invalid spans)
    uint64_t skipped_samples() const;
    //! input samples screened so far
    uint64_t samples_in() const { return d_samples_in; }
    //! one sentence per defect class present (empty when the input is clean)
    std::vector<std::string> defects() const;
    //! every bad-input counter by name (for JSON reports)
    std::map<std::string, uint64_t> defect_counts() const;

private:
    struct tag_channel;
    struct fold_state;

    // construction steps
    void design_prototype(double half_band);
    void setup_matched_filter();
    std::unique_ptr<tag_channel> setup_tag_channel(int index) const;
    static double solve_threshold_db(const detector_config& cfg);
    void setup_fold();

    // streaming steps
    void screen_input(gr_complex* x, size_t n, int64_t first);
    void end_zero_run(int64_t end);
    void mark_invalid_input(int64_t begin, int64_t end);
    bool window_invalid(int64_t end) const;
    bool touches_invalid(int64_t lo, int64_t hi) const;
    void skip_invalid_hop(tag_channel& ch, std::vector<detection>& out);
    void run_block(std::vector<detection>& out);
    void stage2_hop(tag_channel& ch, std::vector<detection>& out);
    const float* cell_powers(const tag_channel& ch, int64_t end);
    void update_noise_floor(tag_channel& ch, const float* pw);
    bool detection_started(tag_channel& ch) const;
    const float* normalise_cells(tag_channel& ch, const float* pw, int64_t row);
    int update_cw_mask(tag_channel& ch, const float* pw, const float* pn);
    void advance_event(tag_channel& ch, int64_t end, int best_cell, double gamma,
                       std::vector<detection>& out);
    bool finish_event(tag_channel& ch, std::vector<detection>& out);
    bool broadband_peak(const tag_channel& ch, int64_t end);
    bool measure_pulse(const tag_channel& ch, int64_t peak_end, int peak_cell,
                       int64_t search_half, bool single, detection& det);
    void set_rssi(detection& det, double pc, double nf) const;
    void record_emitted(tag_channel& ch, const detection& det);
    // K-pulse fold steps
    int64_t row_of(int64_t end) const { return (end - (d_N2 - 1)) / d_hop2; }
    int64_t end_of(int64_t row) const { return d_N2 - 1 + row * d_hop2; }
    // row marks: folded freely, capped (a pulse the single-pulse test
    // emitted), excluded (invalid input, broadband, a rejected event)
    static constexpr uint8_t ROW_FREE = 0, ROW_CAPPED = 1, ROW_EXCLUDED = 2;
    void exclude_rows(tag_channel& ch, int64_t first, int64_t last, uint8_t mark);
    void fold_row(tag_channel& ch, int64_t row, const float* pn, std::vector<detection>& out);
    void fold_test(tag_channel& ch, int64_t newest, std::vector<detection>& out);
    void anchored_fold(tag_channel& ch, int64_t newest, int cell, std::vector<detection>& out);
    void emit_constituents(tag_channel& ch, int64_t newest, int cell, int m, int k_min,
                           double sum, double threshold, std::vector<detection>& out);
    double window_power(const tag_channel& ch, int64_t end, double f, gr_complex* sum) const;

    detector_config d_cfg;
    double d_fs, d_fs_d, d_threshold_db, d_threshold_lin;
    int d_decim, d_N, d_P, d_L, d_V, d_nsmall;
    int d_N2, d_M2, d_hop2, d_warmup_hops, d_max_event_hops;
    double d_noise_alpha, d_cell_step, d_mask_factor;

    // stage 1
    std::unique_ptr<gr::fft::fft_complex_fwd> d_fwd;
    std::unique_ptr<gr::fft::fft_complex_rev> d_rev_small;
    int d_fill;                       // samples in the forward FFT's input buffer
    int64_t d_block_index;            // blocks processed
    std::vector<gr_complex> d_weights; // Nsmall prototype weights (1/N folded in)

    // stage 2
    std::unique_ptr<gr::fft::fft_complex_fwd> d_fft2;
    std::vector<std::unique_ptr<tag_channel>> d_tags;
    std::vector<float> d_scratch_pow;
    std::vector<float> d_scratch_med;
    std::vector<float> d_scratch_norm; // cell powers over their floors
    double d_floor_step = 0.0;          // log step of the cells' floors

    // K-pulse fold (setup_fold): offsets[m][k] in hops of pulse k before the
    // newest under period hypothesis m, window +-w hops, drift +-dc cells
    std::vector<std::vector<int64_t>> d_fold_offsets;
    int d_fold_w = 0, d_fold_dc = 0, d_fold_lag = 0, d_fold_x = 0;
    double d_fold_span_t = 0.0, d_fold_span_f = 0.0; // a constituent's search (pulse widths, 1/T)
    int64_t d_fold_rows = 0; // rows of the long ring (the K periods)
    double d_fold_threshold_db = 0.0, d_fold_threshold_lin = 0.0, d_fold_trials = 0.0;
    double d_fold_cap = 0.0;    // a capped row's cell powers at most this
    double d_fold_anchor = 0.0; // threshold of the K - 1 terms of an anchored fold
    uint64_t d_anchored = 0, d_fold_width = 0, d_broadband_rows = 0;
    int64_t d_next_fold_id = 0;
    uint64_t d_folds = 0, d_fold_pulses_out = 0, d_fold_weak = 0, d_fold_order = 0,
             d_fold_already = 0, d_fold_excluded = 0, d_fold_empty = 0, d_fold_long = 0;
    std::vector<float> d_fold_acc;

    uint64_t d_rejected_long = 0, d_rejected_width = 0, d_rejected_broadband = 0;
    uint64_t d_accepted = 0;            // events measured and emitted
    double d_rejected_log_width = 0.0;  // sum of ln(width / T) of width rejections

    // bad input
    uint64_t d_samples_in = 0, d_nonfinite = 0, d_clipped = 0, d_over_range = 0;
    uint64_t d_zero_samples = 0, d_zero_spans = 0; // closed runs
    int64_t d_zero_run = 0, d_zero_run_start = 0;  // the current run of zeros
    float d_max_abs = 0.0f;            // largest finite |I|, |Q|
    uint64_t d_skipped_hops = 0;       // of tag channel 0 (all share the hop grid)
    uint64_t d_dropped_invalid = 0;    // events dropped for touching invalid input
    // invalid channel-sample ranges [first, last], sorted and disjoint, kept
    // while the channel buffers hold them
    std::deque<std::pair<int64_t, int64_t>> d_invalid;
};

} // namespace gyrocopter
} // namespace gr

#endif
