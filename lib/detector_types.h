/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// The pulse detector's configuration and its detections, shared by the units
// (docs/detector.md "Units").

#ifndef INCLUDED_GYROCOPTER_DETECTOR_TYPES_H
#define INCLUDED_GYROCOPTER_DETECTOR_TYPES_H

#include <gnuradio/gr_complex.h>
#include <cstdint>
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

//! One tag channel's state, reported once a second of input (docs/detector.md
//! "Channel state"; the block's channel_state port).
struct channel_state {
    int tag = 0;
    double sample = 0.0;            // input sample index of the report
    bool detecting = false;         // the noise floor is measured (warm-up over)
    double noise_dbfs = 0.0;        // noise power per complex input sample (when detecting)
    int masked_cells = 0;           // cells masked as continuous carriers (CW)
    uint64_t pulses = 0;            // pulses emitted so far (single and folded)
    uint64_t pulses_last = 0;       // of which since the last report
    uint64_t rejected_events = 0;   // threshold crossings rejected (long, width, broadband)
    double false_alarm_budget_used = 0.0; // rejected_events / what false_alarms_per_hour allows
};

// A stretch of one tag's channel as the channeliser gave it (the confirmation
// clip's input, docs/detector.md "Channel IQ"): channel samples first ..
// first + iq.size() - 1 at channel_rate, centred on the channel's bin; the
// tag's nominal carrier sits carrier_offset_hz from that centre.
struct channel_chunk {
    int tag = 0;
    int64_t first = 0;              // channel sample index of iq[0]
    double carrier_offset_hz = 0.0; // nominal carrier relative to the channel centre
    std::vector<gr_complex> iq;
};

} // namespace gyrocopter
} // namespace gr

#endif
