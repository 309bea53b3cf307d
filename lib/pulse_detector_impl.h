/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#ifndef INCLUDED_GYROCOPTER_PULSE_DETECTOR_IMPL_H
#define INCLUDED_GYROCOPTER_PULSE_DETECTOR_IMPL_H

#include "pose_interpolator.h"
#include "pulse_detector_core.h"
#include <gnuradio/gyrocopter/pulse_detector.h>
#include <deque>
#include <mutex>

namespace gr {
namespace gyrocopter {

class pulse_detector_impl : public pulse_detector
{
private:
    struct pending_pulse {
        detection det;
        double time;
    };
    struct time_ref {
        uint64_t offset;
        double time;
    };

    detector_config d_cfg;
    pulse_detector_core d_core;
    pose_interpolator d_poses;
    double d_rssi_offset_db, d_mount_offset_rad, d_start_time, d_pose_wait;
    double d_pose_keep; // poses kept this long behind the stream (folds tag old pulses)
    bool d_expect_pose;
    bool d_pose_seen = false;
    bool d_pose_ended = false;   // a {telemetry_end: true} message: no pose will come
    double d_stream_time = 0.0;  // receiver time of the last sample processed
    std::deque<time_ref> d_time_refs;
    std::deque<pending_pulse> d_pending;
    std::vector<detection> d_dets;
    std::vector<channel_state> d_states;
    uint64_t d_pulses_out = 0;
    // rate-limited warning about bad input: counts at the last warning
    uint64_t d_warned_bad = 0, d_warned_at = 0;
    bool d_warned = false;
    mutable std::mutex d_mutex;
    // tag_state messages fed back: all, used, dropped as malformed or out of range
    uint64_t d_states_received = 0, d_states_used = 0, d_states_dropped = 0;
    const pmt::pmt_t d_port_pulses, d_port_pose, d_port_channel_state, d_port_tag_state,
        d_port_channel_iq;
    std::vector<channel_chunk> d_chunks;

    double sample_time(double sample) const;
    void handle_pose(const pmt::pmt_t& msg);
    void handle_tag_state(const pmt::pmt_t& msg);
    void drop_tag_state(const std::string& why);
    double time_to_sample(double time) const;
    void flush_pending(double stream_time, bool final);
    void emit(const pending_pulse& p);
    void publish_channel_states();
    void publish_channel_iq(bool flush);
    void warn_bad_input(uint64_t stream_samples);

public:
    pulse_detector_impl(const detector_config& cfg,
                        double rssi_offset_db,
                        double mount_offset_deg,
                        double start_time,
                        double max_pose_gap,
                        double pose_wait,
                        bool expect_pose);
    ~pulse_detector_impl() override;

    bool start() override;
    bool stop() override;
    int work(int noutput_items,
             gr_vector_const_void_star& input_items,
             gr_vector_void_star& output_items) override;

    double threshold_db() const override { return d_core.threshold_db(); }
    int decimation() const override { return d_core.decimation(); }
    double channel_rate() const override { return d_core.channel_rate(); }
    uint64_t pulses_detected() const override;
    uint64_t rejected_long() const override;
    uint64_t rejected_width() const override;
    std::vector<double> noise_floor_db() const override;
    uint64_t nonfinite_samples() const override;
    uint64_t clipped_samples() const override;
    uint64_t over_range_samples() const override;
    uint64_t zero_samples() const override;
    uint64_t zero_spans() const override;
    uint64_t skipped_samples() const override;
    std::vector<std::string> defects() const override;
    std::map<std::string, uint64_t> defect_counts() const override;
    int fold_pulses() const override { return d_cfg.fold_pulses; }
    double fold_threshold_db() const override { return d_core.fold_threshold_db(); }
    double fold_trials_per_second() const override { return d_core.fold_trials_per_second(); }
    std::vector<int> fold_search_size() const override
    {
        return { d_core.fold_period_hypotheses(), d_core.fold_window_hops(),
                 d_core.fold_drift_cells() };
    }
    double hop_seconds() const override { return d_core.hop_seconds(); }
    std::map<std::string, uint64_t> fold_counts() const override;
    std::vector<double> channel_shift_hz() const override;
    std::vector<double> tracked_fold_period_s() const override;
    std::map<std::string, uint64_t> tracking_counts() const override;
    void set_unit_timing(bool on) override;
    std::map<std::string, double> unit_seconds() const override;
};

} // namespace gyrocopter
} // namespace gr

#endif /* INCLUDED_GYROCOPTER_PULSE_DETECTOR_IMPL_H */
