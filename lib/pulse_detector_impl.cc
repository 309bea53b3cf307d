/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "pulse_detector_impl.h"
#include "math_constants.h"
#include <gnuradio/io_signature.h>
#include <cmath>
#include <stdexcept>

namespace gr {
namespace gyrocopter {

// seconds of each tag channel per channel_iq message
constexpr double CHANNEL_IQ_CHUNK_S = 0.5;

namespace {
bool dict_number(const pmt::pmt_t& dict, const char* key, double& out)
{
    pmt::pmt_t v = pmt::dict_ref(dict, pmt::intern(key), pmt::PMT_NIL);
    if (pmt::is_null(v) || !pmt::is_number(v) || pmt::is_complex(v))
        return false;
    out = pmt::to_double(v);
    return std::isfinite(out);
}
} // namespace

pulse_detector::sptr pulse_detector::make(double samp_rate,
                                          double center_freq,
                                          const std::vector<double>& tag_freqs,
                                          double pulse_width,
                                          double freq_tolerance,
                                          double threshold_db,
                                          double rssi_offset_db,
                                          double mount_offset_deg,
                                          double start_time,
                                          double max_pose_gap,
                                          double false_alarms_per_hour,
                                          double min_width_factor,
                                          double max_width_factor,
                                          double pose_wait,
                                          bool expect_pose,
                                          int fold_pulses,
                                          double fold_period_s,
                                          double fold_period_tolerance_s,
                                          double fold_jitter_s,
                                          double fold_drift_hz)
{
    // bounds of docs/detector.md "Parameter bounds": a calibration beyond
    // +-300 dB, an offset beyond a turn, a time beyond 2100 or waits beyond a
    // minute are typing errors, never settings
    if (!std::isfinite(rssi_offset_db) || std::fabs(rssi_offset_db) > 300.0)
        throw std::invalid_argument(
            "pulse_detector: parameter 'rssi_offset_db' must be in [-300, 300] dB");
    if (!std::isfinite(mount_offset_deg) || std::fabs(mount_offset_deg) > 360.0)
        throw std::invalid_argument(
            "pulse_detector: parameter 'mount_offset_deg' must be in [-360, 360] deg");
    if (!std::isfinite(start_time) || std::fabs(start_time) > 4102444800.0)
        throw std::invalid_argument("pulse_detector: parameter 'start_time' must be within "
                                    "+-4102444800 s (receiver seconds, UNIX time up to 2100)");
    if (!(max_pose_gap > 0.0) || !(max_pose_gap <= 3600.0))
        throw std::invalid_argument(
            "pulse_detector: parameter 'max_pose_gap' must be in (0, 3600] s");
    if (!(pose_wait >= 0.0) || !(pose_wait <= 60.0))
        throw std::invalid_argument("pulse_detector: parameter 'pose_wait' must be in [0, 60] s");
    detector_config cfg;
    cfg.samp_rate = samp_rate;
    cfg.center_freq = center_freq;
    cfg.tag_freqs = tag_freqs;
    cfg.pulse_width = pulse_width;
    cfg.freq_tolerance = freq_tolerance;
    cfg.threshold_db = threshold_db;
    cfg.false_alarms_per_hour = false_alarms_per_hour;
    cfg.min_width_factor = min_width_factor;
    cfg.max_width_factor = max_width_factor;
    cfg.fold_pulses = fold_pulses;
    cfg.fold_period_s = fold_period_s;
    cfg.fold_period_tolerance_s = fold_period_tolerance_s;
    cfg.fold_jitter_s = fold_jitter_s;
    cfg.fold_drift_hz = fold_drift_hz;
    return gnuradio::make_block_sptr<pulse_detector_impl>(
        cfg, rssi_offset_db, mount_offset_deg, start_time, max_pose_gap, pose_wait, expect_pose);
}

pulse_detector_impl::pulse_detector_impl(const detector_config& cfg,
                                         double rssi_offset_db,
                                         double mount_offset_deg,
                                         double start_time,
                                         double max_pose_gap,
                                         double pose_wait,
                                         bool expect_pose)
    : gr::sync_block("pulse_detector",
                     gr::io_signature::make(1, 1, sizeof(gr_complex)),
                     gr::io_signature::make(0, 0, 0)),
      d_cfg(cfg),
      d_core(cfg),
      d_poses(max_pose_gap),
      d_rssi_offset_db(rssi_offset_db),
      d_mount_offset_rad(mount_offset_deg * PI / 180.0),
      d_start_time(start_time),
      d_pose_wait(pose_wait),
      // a fold tags pulses up to K periods (plus its search lag) old
      d_pose_keep(pose_wait + 10.0 +
                  (cfg.fold_pulses > 1
                       ? cfg.fold_pulses * (cfg.fold_period_s + cfg.fold_period_tolerance_s) + 1.0
                       : 0.0)),
      d_expect_pose(expect_pose),
      d_port_pulses(pmt::mp("pulses")),
      d_port_pose(pmt::mp("pose")),
      d_port_channel_state(pmt::mp("channel_state")),
      d_port_tag_state(pmt::mp("tag_state")),
      d_port_channel_iq(pmt::mp("channel_iq"))
{
    message_port_register_out(d_port_pulses);
    message_port_register_out(d_port_channel_state);
    message_port_register_out(d_port_channel_iq);
    message_port_register_in(d_port_pose);
    set_msg_handler(d_port_pose, [this](const pmt::pmt_t& msg) { this->handle_pose(msg); });
    message_port_register_in(d_port_tag_state);
    set_msg_handler(d_port_tag_state,
                    [this](const pmt::pmt_t& msg) { this->handle_tag_state(msg); });
    // rx_time tags must stay on our item count: no tag propagation (sink)
    set_tag_propagation_policy(TPP_DONT);
}

pulse_detector_impl::~pulse_detector_impl() {}

void pulse_detector_impl::handle_pose(const pmt::pmt_t& msg)
{
    if (!pmt::is_dict(msg)) {
        d_logger->warn("pose message dropped: not a PMT dict");
        return;
    }
    if (pmt::dict_has_key(msg, pmt::mp("telemetry_end"))) {
        // the telemetry has ended (a replay read its whole log): pulses held
        // for a pose are published now, with one where a pose covers them
        std::lock_guard<std::mutex> lock(d_mutex);
        d_pose_ended = true;
        flush_pending(d_stream_time, false);
        return;
    }
    pose_sample p{};
    const char* keys[] = { "time", "x", "y", "z", "yaw" };
    double* dst[] = { &p.time, &p.x, &p.y, &p.z, &p.yaw };
    for (int i = 0; i < 5; i++) {
        if (!dict_number(msg, keys[i], *dst[i])) {
            d_logger->warn("pose message dropped: key '{}' missing or not a finite number",
                           keys[i]);
            return;
        }
    }
    p.has_yaw_rate = dict_number(msg, "yaw_rate", p.yaw_rate);
    // the airframe's attitude (MAVLink ATTITUDE's roll and pitch): both or neither,
    // each finite and at most MAX_TILT_RAD
    const bool has_roll = pmt::dict_has_key(msg, pmt::mp("roll"));
    const bool has_pitch = pmt::dict_has_key(msg, pmt::mp("pitch"));
    if (has_roll || has_pitch) {
        if (!(has_roll && has_pitch && dict_number(msg, "roll", p.roll) &&
              dict_number(msg, "pitch", p.pitch) && std::abs(p.roll) <= MAX_TILT_RAD &&
              std::abs(p.pitch) <= MAX_TILT_RAD)) {
            d_logger->warn("pose message dropped: 'roll' and 'pitch' must both be finite "
                           "numbers of at most {} rad",
                           MAX_TILT_RAD);
            return;
        }
        p.has_attitude = true;
    }
    std::lock_guard<std::mutex> lock(d_mutex);
    d_poses.add(p);
    d_pose_seen = true;
    d_pose_ended = false;
}

// A tag_state (docs/architecture.md "Messages", from the tag_state block): the
// tag's channel follows its carrier, its folds its period (docs/detector.md
// "Tags characterized in flight"). Unlocked states (too few pulses yet) are
// not used; malformed ones are dropped, counted and warned about.
void pulse_detector_impl::handle_tag_state(const pmt::pmt_t& msg)
{
    if (!pmt::is_dict(msg)) {
        drop_tag_state("not a PMT dict");
        return;
    }
    pmt::pmt_t tag_v = pmt::dict_ref(msg, pmt::mp("tag"), pmt::PMT_NIL);
    if (!pmt::is_integer(tag_v)) {
        drop_tag_state("key 'tag' missing or not an integer");
        return;
    }
    const long tag = pmt::to_long(tag_v);
    pmt::pmt_t locked = pmt::dict_ref(msg, pmt::mp("locked"), pmt::PMT_NIL);
    if (!pmt::is_bool(locked)) {
        drop_tag_state("key 'locked' missing or not a bool");
        return;
    }
    double time, offset, drift, period;
    const char* keys[] = { "time", "carrier_offset_hz", "drift_hz_per_s", "period_s" };
    double* dst[] = { &time, &offset, &drift, &period };
    for (int i = 0; i < 4; i++) {
        if (!dict_number(msg, keys[i], *dst[i])) {
            drop_tag_state(std::string("key '") + keys[i] + "' missing or not a finite number");
            return;
        }
    }
    std::lock_guard<std::mutex> lock(d_mutex);
    d_states_received++;
    if (!pmt::to_bool(locked))
        return; // a track of too few pulses: not fed back yet
    if (tag < 0 || tag >= long(d_cfg.tag_freqs.size()) ||
        !d_core.set_tracked_carrier(int(tag), offset, drift, time_to_sample(time))) {
        d_states_dropped++;
        d_logger->warn("tag_state dropped: tag {} unknown, or its carrier offset {} Hz or drift "
                       "{} Hz/s out of range ({} dropped so far)",
                       tag, offset, drift, d_states_dropped);
        return;
    }
    // a period the folds cannot take (beyond their bound) leaves them as they are
    d_core.set_tracked_period(int(tag), period);
    d_states_used++;
}

void pulse_detector_impl::drop_tag_state(const std::string& why)
{
    std::lock_guard<std::mutex> lock(d_mutex);
    d_states_received++;
    d_states_dropped++;
    if (d_states_dropped <= 10 || d_states_dropped % 100 == 0)
        d_logger->warn("tag_state message dropped: {} ({} dropped so far)", why, d_states_dropped);
}

// the input sample of a receiver time: the inverse of sample_time, by the most
// recent rx_time tag
double pulse_detector_impl::time_to_sample(double time) const
{
    if (d_time_refs.empty())
        return (time - d_start_time) * d_cfg.samp_rate;
    const time_ref& r = d_time_refs.back();
    return double(r.offset) + (time - r.time) * d_cfg.samp_rate;
}

double pulse_detector_impl::sample_time(double sample) const
{
    // the most recent rx_time at or before this sample defines the clock
    for (auto it = d_time_refs.rbegin(); it != d_time_refs.rend(); ++it) {
        if (double(it->offset) <= sample)
            return it->time + (sample - double(it->offset)) / d_cfg.samp_rate;
    }
    return d_start_time + sample / d_cfg.samp_rate;
}

void pulse_detector_impl::emit(const pending_pulse& p)
{
    const detection& d = p.det;
    pmt::pmt_t m = pmt::make_dict();
    m = pmt::dict_add(m, pmt::mp("tag"), pmt::from_long(d.tag));
    m = pmt::dict_add(m, pmt::mp("freq_hz"), pmt::from_double(d.freq_hz));
    m = pmt::dict_add(m, pmt::mp("time"), pmt::from_double(p.time));
    m = pmt::dict_add(m, pmt::mp("rssi_db"), pmt::from_double(d.rssi_dbfs + d_rssi_offset_db));
    m = pmt::dict_add(m, pmt::mp("rssi_sigma_db"), pmt::from_double(d.rssi_sigma_db));
    m = pmt::dict_add(m, pmt::mp("noise_p"), pmt::from_double(d.noise_p));
    m = pmt::dict_add(m, pmt::mp("snr_db"), pmt::from_double(d.snr_db));
    m = pmt::dict_add(m, pmt::mp("noise_db"), pmt::from_double(d.noise_dbfs + d_rssi_offset_db));
    m = pmt::dict_add(m, pmt::mp("width_s"), pmt::from_double(d.width_s));
    m = pmt::dict_add(m, pmt::mp("folded"), pmt::from_bool(d.folded));
    if (d.folded)
        m = pmt::dict_add(m, pmt::mp("fold_id"), pmt::from_long(long(d.fold_id)));
    pose_sample ps;
    bool valid = d_poses.at(p.time, ps);
    m = pmt::dict_add(m, pmt::mp("pose_valid"), pmt::from_bool(valid));
    if (valid) {
        m = pmt::dict_add(m, pmt::mp("x"), pmt::from_double(ps.x));
        m = pmt::dict_add(m, pmt::mp("y"), pmt::from_double(ps.y));
        m = pmt::dict_add(m, pmt::mp("z"), pmt::from_double(ps.z));
        if (ps.has_attitude) {
            // the antenna frame's Euler angles (docs/architecture.md "Attitude")
            const attitude a = antenna_attitude(ps.yaw, ps.roll, ps.pitch, d_mount_offset_rad);
            m = pmt::dict_add(m, pmt::mp("yaw"), pmt::from_double(a.yaw));
            m = pmt::dict_add(m, pmt::mp("roll"), pmt::from_double(a.roll));
            m = pmt::dict_add(m, pmt::mp("pitch"), pmt::from_double(a.pitch));
        } else {
            // antenna heading = vehicle heading + mounting offset
            m = pmt::dict_add(m, pmt::mp("yaw"),
                              pmt::from_double(wrap_pi(ps.yaw + d_mount_offset_rad)));
        }
    }
    message_port_pub(d_port_pulses, m);
    d_pulses_out++;
}

// Each tag channel's state once a second (docs/architecture.md "Messages",
// channel_state): the noise floor, the CW mask, the pulses heard and the
// false-alarm budget the rejected threshold crossings used.
void pulse_detector_impl::publish_channel_states()
{
    d_states.clear();
    d_core.take_channel_states(d_states);
    for (const auto& s : d_states) {
        pmt::pmt_t m = pmt::make_dict();
        m = pmt::dict_add(m, pmt::mp("tag"), pmt::from_long(s.tag));
        m = pmt::dict_add(m, pmt::mp("time"), pmt::from_double(sample_time(s.sample)));
        m = pmt::dict_add(m, pmt::mp("detecting"), pmt::from_bool(s.detecting));
        if (s.detecting)
            m = pmt::dict_add(
                m, pmt::mp("noise_db"), pmt::from_double(s.noise_dbfs + d_rssi_offset_db));
        m = pmt::dict_add(m, pmt::mp("masked"), pmt::from_bool(s.masked_cells > 0));
        m = pmt::dict_add(m, pmt::mp("masked_cells"), pmt::from_long(s.masked_cells));
        m = pmt::dict_add(m, pmt::mp("pulses"), pmt::from_long(long(s.pulses)));
        m = pmt::dict_add(m, pmt::mp("pulses_last_s"), pmt::from_long(long(s.pulses_last)));
        m = pmt::dict_add(m, pmt::mp("rejected_events"), pmt::from_long(long(s.rejected_events)));
        m = pmt::dict_add(m,
                          pmt::mp("false_alarm_budget_used"),
                          pmt::from_double(s.false_alarm_budget_used));
        message_port_pub(d_port_channel_state, m);
    }
}

void pulse_detector_impl::flush_pending(double stream_time, bool final)
{
    while (!d_pending.empty()) {
        const pending_pulse& p = d_pending.front();
        // wait for a pose at or after the pulse, unless there is no telemetry
        // at all or the pose stream is late by more than pose_wait
        bool ready = final || d_pose_ended || !(d_pose_seen || d_expect_pose) ||
                     d_poses.latest_time() >= p.time ||
                     stream_time - p.time > d_pose_wait;
        if (!ready)
            break;
        emit(p);
        d_pending.pop_front();
    }
    if (d_pending.empty())
        d_poses.prune_before(stream_time - d_pose_keep);
}

int pulse_detector_impl::work(int noutput_items,
                              gr_vector_const_void_star& input_items,
                              gr_vector_void_star& output_items)
{
    const gr_complex* in = static_cast<const gr_complex*>(input_items[0]);
    const uint64_t n0 = nitems_read(0);

    std::vector<gr::tag_t> tags;
    get_tags_in_window(tags, 0, 0, noutput_items, pmt::mp("rx_time"));

    std::lock_guard<std::mutex> lock(d_mutex);
    for (const auto& tag : tags) {
        const pmt::pmt_t& v = tag.value;
        if (pmt::is_tuple(v) && pmt::length(v) == 2 && pmt::is_number(pmt::tuple_ref(v, 0)) &&
            pmt::is_number(pmt::tuple_ref(v, 1))) {
            pmt::pmt_t s = pmt::tuple_ref(v, 0);
            double secs = pmt::is_uint64(s) ? double(pmt::to_uint64(s)) : pmt::to_double(s);
            double t = secs + pmt::to_double(pmt::tuple_ref(v, 1));
            d_time_refs.push_back({ tag.offset, t });
            while (d_time_refs.size() > 64)
                d_time_refs.pop_front();
        } else {
            d_logger->warn("rx_time tag at sample {} ignored: expected (uint64 secs, double frac)",
                           tag.offset);
        }
    }

    d_dets.clear();
    d_core.process(in, size_t(noutput_items), d_dets);
    for (const auto& d : d_dets)
        d_pending.push_back({ d, sample_time(std::max(0.0, d.center_sample)) });
    d_stream_time = sample_time(double(n0 + noutput_items));
    flush_pending(d_stream_time, false);
    publish_channel_states();
    publish_channel_iq(false);
    warn_bad_input(n0 + noutput_items);
    return noutput_items;
}

void pulse_detector_impl::warn_bad_input(uint64_t stream_samples)
{
    // at most one warning per BAD_INPUT_WARN_S of stream while bad samples
    // keep coming; the whole account is logged at stop()
    constexpr double BAD_INPUT_WARN_S = 10.0;
    const uint64_t bad = d_core.nonfinite_samples() + d_core.zero_samples() +
                         d_core.clipped_samples() + d_core.over_range_samples();
    if (bad == d_warned_bad)
        return;
    if (d_warned && double(stream_samples - d_warned_at) < BAD_INPUT_WARN_S * d_cfg.samp_rate)
        return;
    d_logger->warn("bad IQ input so far: {} non-finite (replaced by zero), {} all-zero, {} "
                   "clipped, {} beyond full scale of {} samples; detection skipped {} samples",
                   d_core.nonfinite_samples(),
                   d_core.zero_samples(),
                   d_core.clipped_samples(),
                   d_core.over_range_samples(),
                   d_core.samples_in(),
                   d_core.skipped_samples());
    d_warned = true;
    d_warned_bad = bad;
    d_warned_at = stream_samples;
}

// The channel tap costs a copy of every tag channel: on only when something
// listens on channel_iq (the confirmation clip: web_map, flight_record).
bool pulse_detector_impl::start()
{
    std::lock_guard<std::mutex> lock(d_mutex);
    d_core.set_channel_tap(pmt::is_pair(message_subscribers(d_port_channel_iq)),
                           CHANNEL_IQ_CHUNK_S);
    return true;
}

// Each tag channel's samples (docs/detector.md "Channel IQ"), CHANNEL_IQ_CHUNK_S
// at a time: tag, time (receiver time of iq[0]), rate (channel samples/s),
// carrier_offset_hz (the nominal carrier from the channel's centre), iq.
void pulse_detector_impl::publish_channel_iq(bool flush)
{
    if (!d_core.channel_tap())
        return;
    d_chunks.clear();
    d_core.take_channel_iq(d_chunks, flush);
    for (const auto& c : d_chunks) {
        pmt::pmt_t m = pmt::make_dict();
        m = pmt::dict_add(m, pmt::mp("tag"), pmt::from_long(c.tag));
        m = pmt::dict_add(m,
                          pmt::mp("time"),
                          pmt::from_double(sample_time(d_core.input_sample_of(double(c.first)))));
        m = pmt::dict_add(m, pmt::mp("rate"), pmt::from_double(d_core.channel_rate()));
        m = pmt::dict_add(m, pmt::mp("carrier_offset_hz"), pmt::from_double(c.carrier_offset_hz));
        m = pmt::dict_add(m, pmt::mp("iq"), pmt::init_c32vector(c.iq.size(), c.iq.data()));
        message_port_pub(d_port_channel_iq, m);
    }
}

bool pulse_detector_impl::stop()
{
    std::lock_guard<std::mutex> lock(d_mutex);
    publish_channel_iq(true);
    // the pulses the folds still hold (K-pulse mode), then all that waits for poses
    d_dets.clear();
    d_core.flush(d_dets);
    for (const auto& d : d_dets)
        d_pending.push_back({ d, sample_time(std::max(0.0, d.center_sample)) });
    flush_pending(0.0, true);
    for (const auto& d : d_core.defects())
        d_logger->warn("{}", d);
    return true;
}

uint64_t pulse_detector_impl::pulses_detected() const
{
    std::lock_guard<std::mutex> lock(d_mutex);
    return d_pulses_out;
}
uint64_t pulse_detector_impl::rejected_long() const
{
    std::lock_guard<std::mutex> lock(d_mutex);
    return d_core.rejected_long();
}
uint64_t pulse_detector_impl::rejected_width() const
{
    std::lock_guard<std::mutex> lock(d_mutex);
    return d_core.rejected_width();
}
std::vector<double> pulse_detector_impl::noise_floor_db() const
{
    std::lock_guard<std::mutex> lock(d_mutex);
    auto v = d_core.noise_floor_dbfs();
    for (auto& x : v)
        x += d_rssi_offset_db;
    return v;
}

#define GYRO_LOCKED_GETTER(type, name)        \
    type pulse_detector_impl::name() const    \
    {                                         \
        std::lock_guard<std::mutex> lock(d_mutex); \
        return d_core.name();                 \
    }
GYRO_LOCKED_GETTER(uint64_t, nonfinite_samples)
GYRO_LOCKED_GETTER(uint64_t, clipped_samples)
GYRO_LOCKED_GETTER(uint64_t, over_range_samples)
GYRO_LOCKED_GETTER(uint64_t, zero_samples)
GYRO_LOCKED_GETTER(uint64_t, zero_spans)
GYRO_LOCKED_GETTER(uint64_t, skipped_samples)
GYRO_LOCKED_GETTER(std::vector<std::string>, defects)
using defect_map = std::map<std::string, uint64_t>;
GYRO_LOCKED_GETTER(defect_map, defect_counts)
using count_map = std::map<std::string, uint64_t>;
GYRO_LOCKED_GETTER(count_map, fold_counts)
using seconds_map = std::map<std::string, double>;
GYRO_LOCKED_GETTER(seconds_map, unit_seconds)
#undef GYRO_LOCKED_GETTER

std::vector<double> pulse_detector_impl::channel_shift_hz() const
{
    std::lock_guard<std::mutex> lock(d_mutex);
    std::vector<double> out;
    for (size_t i = 0; i < d_cfg.tag_freqs.size(); i++)
        out.push_back(d_core.channel_shift_hz(int(i)));
    return out;
}

std::vector<double> pulse_detector_impl::tracked_fold_period_s() const
{
    std::lock_guard<std::mutex> lock(d_mutex);
    std::vector<double> out;
    for (size_t i = 0; i < d_cfg.tag_freqs.size(); i++)
        out.push_back(d_core.fold_period_s(int(i)));
    return out;
}

std::map<std::string, uint64_t> pulse_detector_impl::tracking_counts() const
{
    std::lock_guard<std::mutex> lock(d_mutex);
    return { { "tag_states_received", d_states_received },
             { "tag_states_used", d_states_used },
             { "tag_states_dropped", d_states_dropped },
             { "channel_retunes", d_core.retunes() },
             { "fold_replans", d_core.fold_replans() } };
}

void pulse_detector_impl::set_unit_timing(bool on)
{
    std::lock_guard<std::mutex> lock(d_mutex);
    d_core.set_unit_timing(on);
}

} // namespace gyrocopter
} // namespace gr
