/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#ifndef INCLUDED_GYROCOPTER_PULSE_DETECTOR_H
#define INCLUDED_GYROCOPTER_PULSE_DETECTOR_H

#include <gnuradio/gyrocopter/api.h>
#include <gnuradio/sync_block.h>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace gr {
namespace gyrocopter {

/*!
 * \brief Matched-filter OOK pulse detector for radio tags, with yaw tagging.
 * \ingroup gyrocopter
 *
 * \details
 * Complex baseband in; one message on port \p pulses per detected tag pulse.
 * The band is channelised once by an FFT (overlap-save fast-convolution
 * filter bank); each tag's channel is decimated and searched with a
 * zero-padded sliding FFT whose window equals the pulse width: the matched
 * filter of an unmodulated pulse of known duration at an unknown carrier
 * (within +-freq_tolerance) and unknown phase. A robust (median-based)
 * noise floor per tag channel sets the threshold; continuous carriers are
 * masked per frequency cell and over-long events are rejected.
 *
 * Each pulse is tagged with the vehicle pose interpolated at the pulse
 * time from the messages received on port \p pose (position linearly,
 * heading on the circle), plus the antenna mounting offset. Pulse schema
 * (PMT dict): tag, freq_hz, time, rssi_db, rssi_sigma_db, snr_db, noise_db,
 * width_s, folded, pose_valid and, when valid, x, y, z, yaw (and roll,
 * pitch, the antenna frame's attitude, when the poses carried them);
 * fold_id when folded (docs/architecture.md).
 *
 * Port \p channel_state (docs/detector.md "Channel state"): one PMT dict
 * per tag channel once a second of input: tag, time, detecting, noise_db
 * (while detecting), masked, masked_cells, pulses, pulses_last_s,
 * rejected_events, false_alarm_budget_used; for the tracker's
 * missed-detection likelihood, the operator's page and the pre-flight check.
 *
 * Port \p channel_iq (docs/detector.md "Channel IQ"): each tag's channel as
 * the channeliser made it, half a second at a time, a PMT dict of tag, time
 * (receiver time of the first sample: channel sample m is input sample
 * m D - (P - 1) / 2, the prototype filter's delay, as for the pulses), rate
 * (the channel rate, channel_rate(), e.g. 15,625 S/s at 250 kS/s),
 * carrier_offset_hz (the tag's nominal carrier from the channel's centre),
 * and iq (a c32vector); for the confirmation clips of the Web Map, the
 * Flight Record and a remote monitor over ZMQ. The channel is copied only
 * when something is connected to the port at start (it costs nothing
 * otherwise); what is left is sent at stop.
 *
 * K-pulse mode (fold_pulses = K > 1, docs/detector.md "K-pulse mode"):
 * per tag, the matched-filter outputs of the last K periods are summed
 * noncoherently at the positions a nominal period (with tolerances for
 * period error, jitter and carrier drift) predicts; a sum over its
 * threshold (from the false-alarm budget, every hypothesis counted) emits
 * each constituent pulse not emitted before, with folded = true and the
 * fold's fold_id, per tag in time order. Pulses strong enough alone are
 * emitted at once as without folding.
 *
 * Tags characterized in flight (docs/detector.md): a tag_state message on
 * port \p tag_state (tag, time, carrier_offset_hz, drift_hz_per_s, period_s,
 * locked; from the tag_state block) makes the tag's channel follow the
 * carrier predicted from it, retuned by whole channeliser bins between
 * pulses, and, in K-pulse mode, its folds' period hypotheses follow the
 * period measured. Malformed or unlocked states are dropped and counted.
 *
 * Bad input never stops detection (docs/detector.md, "Bad input"): NaN/Inf
 * samples are replaced by zero and, like runs of exact zeros, suspend the
 * detection only over the windows they touch; clipped and over-range samples
 * are counted; a noise floor or width rejections that point at a wrong
 * format or sample rate are reported. The counters are the getters below;
 * defects() words them (and is logged at stop, with a warning at most every
 * 10 s of stream while they grow).
 */
class GYROCOPTER_API pulse_detector : virtual public gr::sync_block
{
public:
    typedef std::shared_ptr<pulse_detector> sptr;

    /*!
     * \param samp_rate          input sample rate (Hz), > 0
     * \param center_freq        RF centre frequency of the input (Hz)
     * \param tag_freqs          absolute carrier of each tag (Hz); the pulse's
     *                           `tag` is the index into this list
     * \param pulse_width        nominal pulse width (s), default 18 ms
     * \param freq_tolerance     search +- this around each carrier (Hz)
     * \param threshold_db       detection threshold on the matched-filter
     *                           output, dB over the noise floor; <= 0 selects
     *                           it from \p false_alarms_per_hour
     * \param rssi_offset_db     calibration added to dBFS for rssi_db/noise_db
     * \param mount_offset_deg   antenna boresight relative to the vehicle
     *                           heading (deg, clockwise); added to the yaw
     * \param start_time         receiver time of sample 0 (s) without rx_time
     * \param max_pose_gap       poses bracketing a pulse further apart than
     *                           this (s) give pose_valid = false
     * \param false_alarms_per_hour  target false alarms per tag per hour when
     *                           threshold_db <= 0 (default 6 = 1 per 10 min)
     * \param min_width_factor   reject pulses shorter than this x pulse_width
     * \param max_width_factor   reject pulses longer than this x pulse_width
     * \param pose_wait          hold a pulse up to this long (s, stream time)
     *                           for a pose after it before giving up
     * \param expect_pose        wait for poses (up to pose_wait) even before
     *                           the first pose has arrived; otherwise, with no
     *                           telemetry at all, pulses are sent at once
     * \param fold_pulses        K pulses summed per fold (1: no folding)
     * \param fold_period_s      nominal pulse period of the tags (s)
     * \param fold_period_tolerance_s  the true period is within +- this of
     *                           fold_period_s (s)
     * \param fold_jitter_s      each pulse within +- this of a regular train (s)
     * \param fold_drift_hz      carrier change allowed across a fold's pulses (Hz)
     */
    static sptr make(double samp_rate,
                     double center_freq,
                     const std::vector<double>& tag_freqs,
                     double pulse_width = 0.018,
                     double freq_tolerance = 2000.0,
                     double threshold_db = 0.0,
                     double rssi_offset_db = 0.0,
                     double mount_offset_deg = 0.0,
                     double start_time = 0.0,
                     double max_pose_gap = 0.5,
                     double false_alarms_per_hour = 6.0,
                     double min_width_factor = 0.5,
                     double max_width_factor = 2.0,
                     double pose_wait = 1.0,
                     bool expect_pose = false,
                     int fold_pulses = 1,
                     double fold_period_s = 1.0,
                     double fold_period_tolerance_s = 0.002,
                     double fold_jitter_s = 0.002,
                     double fold_drift_hz = 5.0);

    //! threshold in use (dB over the noise floor of the matched-filter output)
    virtual double threshold_db() const = 0;
    //! decimation of the channeliser (input samples per channel sample)
    virtual int decimation() const = 0;
    //! channel sample rate (Hz)
    virtual double channel_rate() const = 0;
    //! pulses emitted so far
    virtual uint64_t pulses_detected() const = 0;
    //! events rejected as continuous carriers / too long
    virtual uint64_t rejected_long() const = 0;
    //! events rejected for a width outside the allowed range
    virtual uint64_t rejected_width() const = 0;
    //! current noise floor of each tag channel (dB per input sample, with offset)
    virtual std::vector<double> noise_floor_db() const = 0;
    //! input samples with a NaN or Inf component (replaced by zero)
    virtual uint64_t nonfinite_samples() const = 0;
    //! input samples at full scale (|I| or |Q| in [0.99, 1.01]): clipping
    virtual uint64_t clipped_samples() const = 0;
    //! finite input samples beyond full scale (|I| or |Q| > 1.01): wrong scaling
    virtual uint64_t over_range_samples() const = 0;
    //! input samples in runs of >= 64 exact zeros
    virtual uint64_t zero_samples() const = 0;
    //! number of such all-zero runs
    virtual uint64_t zero_spans() const = 0;
    //! input samples over which detection was suspended (invalid spans)
    virtual uint64_t skipped_samples() const = 0;
    //! one sentence per input defect found so far (empty: clean input)
    virtual std::vector<std::string> defects() const = 0;
    //! every bad-input counter by name
    virtual std::map<std::string, uint64_t> defect_counts() const = 0;
    //! K pulses per fold (1: folding off)
    virtual int fold_pulses() const = 0;
    //! threshold of the fold sum (dB over one term's noise mean; 0 when off)
    virtual double fold_threshold_db() const = 0;
    //! independent hypotheses the fold search tests per second (threshold basis)
    virtual double fold_trials_per_second() const = 0;
    //! period hypotheses, jitter window half-width (hops) and drift (cells)
    virtual std::vector<int> fold_search_size() const = 0;
    //! seconds per hop of the matched filter (the search's time grid)
    virtual double hop_seconds() const = 0;
    //! fold counters by name
    virtual std::map<std::string, uint64_t> fold_counts() const = 0;
    //! per tag, how far its channel is tuned from its nominal carrier (Hz),
    //! following the tag_state fed back (docs/detector.md "Tags characterized
    //! in flight")
    virtual std::vector<double> channel_shift_hz() const = 0;
    //! per tag, the period its folds assume (s): fold_period_s until a
    //! tag_state moves it
    virtual std::vector<double> tracked_fold_period_s() const = 0;
    //! tag_state messages used and dropped, channels retuned, folds re-planned
    virtual std::map<std::string, uint64_t> tracking_counts() const = 0;
    //! time each unit of the detector from now on (docs/detector.md "Units"; off by default)
    virtual void set_unit_timing(bool on) = 0;
    //! wall seconds spent per unit since timing was enabled, by unit name
    virtual std::map<std::string, double> unit_seconds() const = 0;
};

} // namespace gyrocopter
} // namespace gr

#endif /* INCLUDED_GYROCOPTER_PULSE_DETECTOR_H */
