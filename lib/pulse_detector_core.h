/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// The DSP of pulse_detector, with no dependency on the GNU Radio scheduler:
// feed samples in, get detections (in sample indices) out. A composition of
// units with one job each (docs/detector.md "Units"):
//   input_screen     bad input: counted, replaced, invalid spans
//   channeliser      stage 1: overlap-save FFT channeliser (prototype_filter)
//   matched_filter   stage 2: the per-tag matched filter's cell powers
//   noise_floor      per channel noise mean
//   cw_mask          per channel continuous carriers and cell floors
//   pulse_measure    refinement of time, carrier, amplitude and width
//   rssi_posterior   RSSI and its sigma at low SNR
//   fold_search      K-pulse fold rows and test (false_alarm_model: thresholds)
//   pulse_hold       K-pulse mode: a tag's pulses held for the folds' reach
// The core holds the per-tag state, runs the hop (events), emits pulses and
// folds' constituents in time order and keeps the counters.

#ifndef INCLUDED_GYROCOPTER_PULSE_DETECTOR_CORE_H
#define INCLUDED_GYROCOPTER_PULSE_DETECTOR_CORE_H

#include "channeliser.h"
#include "cw_mask.h"
#include "detector_types.h"
#include "fold_search.h"
#include "input_screen.h"
#include "matched_filter.h"
#include "noise_floor.h"
#include "pulse_hold.h"
#include "unit_clock.h"
#include <gnuradio/gr_complex.h>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace gr {
namespace gyrocopter {

class pulse_detector_core
{
public:
    explicit pulse_detector_core(const detector_config& cfg);
    ~pulse_detector_core();

    //! Process n samples; detections are appended to out.
    void process(const gr_complex* in, size_t n, std::vector<detection>& out);
    //! The end of the stream: the pulses still held (K-pulse mode) to out.
    void flush(std::vector<detection>& out);
    //! the channel states reported since the last call (one per tag channel
    //! once a second of input), appended to out
    void take_channel_states(std::vector<channel_state>& out);

    //! keep each tag's channel samples for take_channel_iq (off by default:
    //! the confirmation clip's tap, docs/detector.md "Channel IQ"), handed
    //! out in chunks of at least chunk_s seconds
    void set_channel_tap(bool on, double chunk_s = 0.5);
    bool channel_tap() const { return d_tap_on; }
    //! the tapped channel samples of every tag with a full chunk, appended to
    //! out (all of them when flush)
    void take_channel_iq(std::vector<channel_chunk>& out, bool flush = false);
    //! input sample index of channel sample m (the channeliser's delay included)
    double input_sample_of(double m) const { return m * d_plan.decim - 0.5 * (d_plan.P - 1); }

    double threshold_db() const { return d_threshold_db; }
    int decimation() const { return d_plan.decim; }
    double channel_rate() const { return d_plan.fs_d; }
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
    int fold_period_hypotheses() const { return int(d_fold.offsets.size()); }
    int fold_window_hops() const { return d_fold.w; }
    int fold_drift_cells() const { return d_fold.dc; }
    //! seconds per hop of the matched filter (the time grid of the search)
    double hop_seconds() const { return double(d_hop2) / d_plan.fs_d; }
    //! fold counters by name (folds, pulses emitted, skipped, dropped)
    std::map<std::string, uint64_t> fold_counts() const;

    // -- bad input (docs/detector.md, "Bad input") --
    //! samples with a NaN or Inf component (replaced by zero)
    uint64_t nonfinite_samples() const { return d_screen.nonfinite(); }
    //! samples with |I| or |Q| in [0.99, 1.01]: at full scale (clipped)
    uint64_t clipped_samples() const { return d_screen.clipped(); }
    //! finite samples with |I| or |Q| > 1.01: beyond any format's full scale
    uint64_t over_range_samples() const { return d_screen.over_range(); }
    //! samples in runs of >= ZERO_RUN_MIN exact zeros, and the number of runs
    uint64_t zero_samples() const { return d_screen.zero_samples(); }
    uint64_t zero_spans() const { return d_screen.zero_spans(); }
    //! input samples over which detection was suspended (invalid spans)
    uint64_t skipped_samples() const;
    //! input samples screened so far
    uint64_t samples_in() const { return d_screen.samples(); }
    //! one sentence per defect class present (empty when the input is clean)
    std::vector<std::string> defects() const;
    //! every bad-input counter by name (for JSON reports)
    std::map<std::string, uint64_t> defect_counts() const;

    // -- tags characterized in flight (docs/detector.md "Tags characterized in
    // flight"): the tag_state fed back --
    //! the tag's carrier measured offset_hz from its nominal at input sample
    //! at_sample, drifting drift_hz_per_s: its channel follows the carrier
    //! predicted from them, retuned by whole bins of the channeliser between
    //! pulses; false (ignored) for an unknown tag or numbers out of range
    bool set_tracked_carrier(int tag, double offset_hz, double drift_hz_per_s, double at_sample);
    //! the tag's pulse period measured (s): the quiet time for retuning and,
    //! in K-pulse mode, the fold's period (the whole number of these periods
    //! nearest fold_period_s) and its hypotheses, re-planned when it moves by
    //! more than half fold_period_tolerance_s; false (ignored) when out of
    //! range (a fold period beyond FOLD_MAX_PERIOD_FACTOR x fold_period_s)
    bool set_tracked_period(int tag, double period_s);
    //! how far the tag's channel is tuned from its nominal carrier (Hz)
    double channel_shift_hz(int tag) const;
    //! the period the tag's folds assume (s)
    double fold_period_s(int tag) const;
    //! channels retuned and folds re-planned so far
    uint64_t retunes() const { return d_retunes; }
    uint64_t fold_replans() const { return d_fold_replans; }

    // -- cost per unit (docs/detector.md "Units"), off by default --
    void set_unit_timing(bool on) { d_clock.enable(on); }
    //! wall seconds spent per unit since timing was enabled (events and fold
    //! include the pulse measurements they start)
    std::map<std::string, double> unit_seconds() const { return d_clock.seconds(); }

private:
    struct tag_channel;

    // construction steps
    std::unique_ptr<tag_channel> setup_tag_channel(int index) const;
    static double solve_threshold_db(const detector_config& cfg);

    // streaming steps
    void run_block(std::vector<detection>& out);
    void stage2_hop(tag_channel& ch, std::vector<detection>& out);
    const float* cell_powers(const tag_channel& ch, int64_t end);
    bool window_invalid(int64_t end) const;
    void skip_invalid_hop(tag_channel& ch, std::vector<detection>& out);
    void advance_event(tag_channel& ch, int64_t end, int best_cell, double gamma, double floor,
                       std::vector<detection>& out);
    void close_event(tag_channel& ch, int64_t last_row, std::vector<detection>& out);
    enum event_outcome { EMITTED, REJECTED, BELOW_THRESHOLD };
    event_outcome finish_event(tag_channel& ch, std::vector<detection>& out);
    bool broadband_peak(const tag_channel& ch, int64_t end);
    bool refine_reaches_threshold(const tag_channel& ch) const;
    bool measure_pulse(tag_channel& ch, int64_t peak_end, int peak_cell,
                       int64_t search_half, bool single, detection& det);
    void record_emitted(tag_channel& ch, const detection& det);
    void emit(tag_channel& ch, const detection& det, std::vector<detection>& out);
    void output(tag_channel& ch, const detection& det, std::vector<detection>& out);
    void report_channel_states(int64_t sample);
    void follow_carrier(tag_channel& ch);
    bool shift_allowed(const tag_channel& ch, int64_t bins) const;
    void release_held(tag_channel& ch, int64_t row, bool all, std::vector<detection>& out);
    // K-pulse fold steps
    int64_t row_of(int64_t end) const { return (end - (d_N2 - 1)) / d_hop2; }
    int64_t end_of(int64_t row) const { return d_N2 - 1 + row * d_hop2; }
    void exclude_rows(tag_channel& ch, int64_t first, int64_t last, uint8_t mark);
    void fold_row(tag_channel& ch, int64_t row, const float* pn, std::vector<detection>& out);
    void anchored_fold(tag_channel& ch, int64_t newest, int cell, std::vector<detection>& out);
    void emit_constituents(tag_channel& ch, int64_t newest, int cell, int m, int k_min,
                           double sum, double threshold, std::vector<detection>& out);

    detector_config d_cfg;
    double d_threshold_db, d_threshold_lin;
    double d_candidate_lin; // the first stage's threshold (the grid's loss and a slack under)
    int d_N2, d_M2, d_hop2, d_warmup_hops, d_max_event_hops;

    channeliser d_chan;
    const channeliser_plan& d_plan;
    input_screen d_screen;
    matched_filter d_mf;
    std::vector<std::unique_ptr<tag_channel>> d_tags;
    std::vector<float> d_scratch_pow;
    std::vector<float> d_scratch_med;
    std::vector<float> d_scratch_norm; // cell powers over their floors

    // K-pulse fold (plan_fold)
    fold_plan d_fold;
    double d_fold_threshold_db = 0.0, d_fold_trials = 0.0;
    uint64_t d_anchored = 0, d_fold_width = 0, d_broadband_rows = 0;
    int64_t d_next_fold_id = 0;
    int64_t d_hold_rows = 0; // how long a fold's pulses are held for overlapping folds
    uint64_t d_held_groups = 0; // pulses held (K-pulse mode)
    uint64_t d_folds = 0, d_fold_pulses_out = 0, d_fold_weak = 0, d_fold_order = 0,
             d_fold_already = 0, d_fold_excluded = 0, d_fold_empty = 0, d_fold_long = 0;

    uint64_t d_rejected_long = 0, d_rejected_width = 0, d_rejected_broadband = 0;
    uint64_t d_accepted = 0;            // events measured and emitted
    uint64_t d_candidates_below = 0;    // events under the threshold once refined
    double d_rejected_log_width = 0.0;  // sum of ln(width / T) of width rejections

    unit_clock d_clock;
    std::vector<channel_state> d_states; // reported, not yet taken
    int64_t d_reports = 0;                // channel-state reports so far

    uint64_t d_retunes = 0, d_fold_replans = 0; // the tag_state fed back

    bool d_tap_on = false;             // channel samples kept for take_channel_iq
    int64_t d_tap_chunk = 0;           // channel samples per chunk

    // bad input (the screen's counters are its own)
    uint64_t d_skipped_hops = 0;       // of tag channel 0 (all share the hop grid)
    uint64_t d_dropped_invalid = 0;    // events dropped for touching invalid input
};

} // namespace gyrocopter
} // namespace gr

#endif
