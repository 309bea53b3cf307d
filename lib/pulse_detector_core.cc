/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "pulse_detector_core.h"
#include "math_constants.h"
#include "pulse_measure.h"
#include "rssi_posterior.h"
#include <algorithm>
#include <cmath>
#include <cstring>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace gr {
namespace gyrocopter {

namespace {

// Parameter bounds (docs/detector.md "Parameter bounds"): the fastest SDR the
// project targets samples 200 MS/s (USRP X310); the FFT sizes' bound is
// MAX_FFT_POINTS (prototype_filter.h)
constexpr double MAX_SAMP_RATE = 2e8;
constexpr double MAX_CENTER_FREQ = 1e11;
constexpr double MAX_PULSE_WIDTH_S = 1.0;
constexpr double MAX_THRESHOLD_DB = 60.0;
// noise floor (per input sample) a receiver can show with full scale 1.0:
// below ci16's quantisation noise (-101 dBFS) by 40 dB, or 10 dB over full
// scale, the declared format or its scaling is wrong
constexpr double NOISE_FLOOR_MIN_DBFS = -140.0;
constexpr double NOISE_FLOOR_MAX_DBFS = 10.0;
// at least this many events, and this fraction of them rejected for their
// width, suggest a wrong sample rate (every pulse looks too short or long)
constexpr uint64_t WIDTH_SIGN_MIN_EVENTS = 5;
constexpr double WIDTH_SIGN_FRACTION = 0.9;

// a single-pulse event is broadband (an impulse, rejected) when at its peak
// the median cell is over this (x the noise mean) and within this share of
// the peak cell (a strong pulse's sidelobes fall off; docs/detector.md step 5)
constexpr double BROADBAND_MEDIAN_LEVEL = 2.0;
constexpr double BROADBAND_FLATNESS = 0.01;
// a constituent of a fold is emitted only if its own cell power reaches this
// (x the noise mean), or the second when the fold's other pulses alone reach
// the threshold: a fold carried by its other pulses does not invent one where
// a pulse is missing (noise reaches 5 in ~2 % of windows)
constexpr double FOLD_MIN_TERM = 3.0;
constexpr double FOLD_MIN_TERM_CARRIED = 5.0;
// Two stages (docs/detector.md step 5): an event starts where the hop grid's
// best cell crosses the threshold lowered by what the grid can lose to a
// pulse (matched_filter::grid_loss_db: half a hop and half a cell off, 1.17
// dB at 3 MS/s with h = N2 / 8, 1.76 dB with N2 / 4) and this slack, and is
// a pulse where its refined power (every channel sample of arrival time, the
// carrier between cells) reaches the threshold: every pulse the refinement
// would accept is a candidate.
constexpr double CANDIDATE_SLACK_DB = 0.1;
// Hops per matched-filter window (docs/detector.md step 2): the second stage
// recovers what a coarser hop loses, so single pulses are searched every
// N2 / 4; the folds sum the grid's cells without refinement and keep N2 / 8.
constexpr int SINGLE_HOPS_PER_WINDOW = 4;
constexpr int FOLD_HOPS_PER_WINDOW = 8;

[[noreturn]] void bad_param(const std::string& name, const std::string& why)
{
    throw std::invalid_argument("pulse_detector: parameter '" + name + "' " + why);
}

std::string fmt_g(double v)
{
    std::ostringstream s;
    s << std::setprecision(12) << v;
    return s.str();
}

// half-bandwidth a tag occupies: drift tolerance plus the pulse's main lobe
double tag_half_band(const detector_config& cfg)
{
    return cfg.freq_tolerance + 2.0 / cfg.pulse_width;
}

// The constructor's argument checks: errors name the parameter. Each tag's
// band (carrier +- half_band) must lie inside the sampled band.
void check_config(const detector_config& cfg, double half_band)
{
    if (!(cfg.samp_rate > 0.0) || !std::isfinite(cfg.samp_rate))
        bad_param("samp_rate", "must be a positive sample rate in Hz");
    if (cfg.tag_freqs.empty())
        bad_param("tag_freqs", "must list at least one tag carrier frequency (Hz)");
    if (!(cfg.pulse_width > 0.0))
        bad_param("pulse_width", "must be positive (seconds)");
    if (cfg.pulse_width * cfg.samp_rate < 16.0)
        bad_param("pulse_width", "is under 16 samples at this samp_rate");
    // the host must hold the channeliser: beyond MAX_SAMP_RATE its FFT size
    // (16 x the decimation, docs/detector.md "Parameter bounds") runs into GiB
    if (cfg.samp_rate > MAX_SAMP_RATE)
        bad_param("samp_rate", "must be at most " + fmt_g(MAX_SAMP_RATE) +
                                   " samples/s (the channeliser's FFT would not fit in memory)");
    if (!std::isfinite(cfg.center_freq) || !(cfg.center_freq >= 0.0) ||
        cfg.center_freq > MAX_CENTER_FREQ)
        bad_param("center_freq", "must be in [0, " + fmt_g(MAX_CENTER_FREQ) + "] Hz");
    if (!std::isfinite(cfg.pulse_width) || cfg.pulse_width > MAX_PULSE_WIDTH_S)
        bad_param("pulse_width", "must be at most " + fmt_g(MAX_PULSE_WIDTH_S) + " s");
    // the stage-2 FFT's cells are fs_d / M2 <= 1 / (2 pulse_width - 1 / fs_d)
    // apart: a search band of +-1/(2 pulse_width) always holds one, a
    // narrower one may hold none (the empty cell list segfaulted)
    if (!std::isfinite(cfg.freq_tolerance) || !(cfg.freq_tolerance >= 0.5 / cfg.pulse_width) ||
        !(cfg.freq_tolerance <= 0.25 * cfg.samp_rate))
        bad_param("freq_tolerance",
                  "must be in [1 / (2 pulse_width), samp_rate / 4] = [" +
                      fmt_g(0.5 / cfg.pulse_width) + ", " + fmt_g(0.25 * cfg.samp_rate) +
                      "] Hz (at least the FFT's frequency resolution)");
    if (cfg.threshold_db > 0.0 && !(cfg.threshold_db <= MAX_THRESHOLD_DB))
        bad_param("threshold_db", "must be <= " + fmt_g(MAX_THRESHOLD_DB) +
                                      " dB (<= 0: from false_alarms_per_hour)");
    if (!std::isfinite(cfg.threshold_db))
        bad_param("threshold_db", "must be finite");
    if (cfg.threshold_db <= 0.0) {
        // the threshold solves r = c gamma B exp(-gamma) (solve_threshold_db);
        // a solution gamma >= 1 exists only for r <= c B / e per second
        const double B = 2.0 * cfg.freq_tolerance + 1.0 / cfg.pulse_width;
        const double max_per_hour = 3600.0 * FALSE_ALARM_FIELD_FACTOR * B / std::exp(1.0);
        if (!(cfg.false_alarms_per_hour > 0.0) || !(cfg.false_alarms_per_hour <= max_per_hour))
            bad_param("false_alarms_per_hour",
                      "must be in (0, " + fmt_g(max_per_hour) +
                          "] (3600 x 6 B / e, B = 2 freq_tolerance + 1/pulse_width: more "
                          "gives no finite threshold) when threshold_db <= 0 selects the "
                          "threshold from it");
    }
    if (!(cfg.min_width_factor >= 0.0) || !(cfg.min_width_factor < 1.0))
        bad_param("min_width_factor", "must be in [0, 1)");
    if (!(cfg.max_width_factor > 1.0) || cfg.max_width_factor > 10.0)
        bad_param("max_width_factor", "must be in (1, 10]");
    if (cfg.fold_pulses < 1 || cfg.fold_pulses > FOLD_MAX_PULSES)
        bad_param("fold_pulses", "must be in [1, " + std::to_string(FOLD_MAX_PULSES) +
                                     "] (1: no folding)");
    if (cfg.fold_pulses > 1) {
        if (!std::isfinite(cfg.fold_period_s) ||
            !(cfg.fold_period_s >= 4.0 * cfg.max_width_factor * cfg.pulse_width) ||
            cfg.fold_period_s > 60.0)
            bad_param("fold_period_s",
                      "must be finite, at least 4 x max_width_factor x pulse_width and <= 60 s");
        if (!std::isfinite(cfg.fold_period_tolerance_s) || !(cfg.fold_period_tolerance_s >= 0.0) ||
            !(cfg.fold_period_tolerance_s <= 0.05 * cfg.fold_period_s))
            bad_param("fold_period_tolerance_s", "must be in [0, 0.05 x fold_period_s] (s)");
        if (!std::isfinite(cfg.fold_jitter_s) || !(cfg.fold_jitter_s >= 0.0) ||
            !(cfg.fold_jitter_s <= 0.05 * cfg.fold_period_s))
            bad_param("fold_jitter_s", "must be in [0, 0.05 x fold_period_s] (s)");
        if (!std::isfinite(cfg.fold_drift_hz) || !(cfg.fold_drift_hz >= 0.0) ||
            !(cfg.fold_drift_hz <= cfg.freq_tolerance + 1.0 / cfg.pulse_width))
            bad_param("fold_drift_hz", "must be in [0, freq_tolerance + 1 / pulse_width] (Hz)");
    }
    // the carrier rule of core/carriers.py (docs/detector.md "Carriers"): two
    // search bands plus a pulse lobe between any two carriers
    {
        std::vector<size_t> order(cfg.tag_freqs.size());
        for (size_t i = 0; i < order.size(); i++)
            order[i] = i;
        std::sort(order.begin(), order.end(),
                  [&](size_t a, size_t b) { return cfg.tag_freqs[a] < cfg.tag_freqs[b]; });
        const double need = 2.0 * cfg.freq_tolerance + 2.0 / cfg.pulse_width;
        for (size_t k = 1; k < order.size(); k++) {
            const size_t a = order[k - 1], b = order[k];
            const double gap = cfg.tag_freqs[b] - cfg.tag_freqs[a];
            if (gap < need) {
                std::ostringstream s;
                s << (gap == 0.0 ? "duplicate carriers: " : "carriers too close: ") << "entries "
                  << a << " (" << fmt_g(cfg.tag_freqs[a]) << " Hz) and " << b << " ("
                  << fmt_g(cfg.tag_freqs[b]) << " Hz) are " << fmt_g(gap)
                  << " Hz apart; they must be at least 2 x freq_tolerance + 2 / pulse_width = "
                  << fmt_g(need) << " Hz apart";
                bad_param("tag_freqs", s.str());
            }
        }
    }
    for (size_t i = 0; i < cfg.tag_freqs.size(); i++) {
        double off = cfg.tag_freqs[i] - cfg.center_freq;
        if (!std::isfinite(off) || std::fabs(off) + half_band >= 0.5 * cfg.samp_rate) {
            std::ostringstream s;
            s << "entry " << i << " (" << cfg.tag_freqs[i]
              << " Hz) is outside the sampled band center_freq +- samp_rate/2 "
                 "(with tolerance)";
            bad_param("tag_freqs", s.str());
        }
    }
}

// the configuration, checked (before any unit is built from it)
const detector_config& checked(const detector_config& cfg)
{
    check_config(cfg, tag_half_band(cfg));
    return cfg;
}

} // namespace

// the tag_state fed back (docs/detector.md "Tags characterized in flight"): a
// channel is retuned when the predicted carrier is this share of the
// tolerance off the channel's centre, only in the first half of the period
// after a pulse (no pulse then straddles the retune); a tracked period beyond
// this factor of fold_period_s is ignored (the fold's rings grow with it)
constexpr double RETUNE_TOLERANCE_SHARE = 0.25;
constexpr double RETUNE_QUIET_SHARE = 0.5;
constexpr double FOLD_MAX_PERIOD_FACTOR = 4.0;

struct pulse_detector_core::tag_channel {
    int index;
    channel_slice slice; // its bins of the big FFT
    cell_set cells;      // its stage-2 cells inside the tolerance
    // the tag_state fed back: the slice's bin at the nominal carrier, its shift
    // (whole big-FFT bins), the carrier's track (offset from the nominal at an
    // input sample, drift) and the period measured (0: not yet)
    int64_t k0_nominal = 0;
    int64_t shift_bins = 0;
    bool tracked = false;
    double trk_offset_hz = 0.0, trk_drift = 0.0, trk_sample = 0.0;
    double trk_period_s = 0.0;
    double plan_period_s = 0.0;      // the period the fold's plan assumes
    std::unique_ptr<fold_plan> plan; // K-pulse mode: the fold's plan at that period

    // channel samples, global index base + i
    std::vector<gr_complex> buf;
    int64_t base = 0;
    int64_t next_hop_end; // global index (exclusive) of the next window end

    int64_t hops = 0; // clean hops measured
    noise_floor floor;
    cw_mask mask;

    // current event
    bool in_event = false;
    int event_hops = 0;
    int quiet_hops = 0;
    double peak_gamma = 0.0;
    double peak_floor = 0.0; // the floor the peak cell was tested over (|Y|^2)
    int64_t peak_end = 0; // window end (inclusive global index)
    int peak_cell = 0;
    int64_t event_start_row = 0;

    // pulses emitted (single or folded): centres in channel samples, so a
    // fold emits each pulse at most once and per tag in time order
    std::deque<double> emitted;
    double last_emitted = -1e300;
    // K-pulse mode: pulses held until no fold can emit an older one (in time
    // order when released), and the latest centre out
    pulse_hold hold;
    // channel state (report_channel_states)
    uint64_t pulses_out = 0, pulses_reported = 0, rejected = 0;
    // the channel tap (set_channel_tap): samples not yet taken, from tap_first
    std::vector<gr_complex> tap;
    int64_t tap_first = 0;
    std::unique_ptr<fold_rows> fold; // K-pulse mode only

    tag_channel(int nc, double hops_per_s) : floor(hops_per_s), mask(nc, hops_per_s) {}
    int64_t count() const { return base + int64_t(buf.size()); }
    const gr_complex* at(int64_t g) const { return &buf[size_t(g - base)]; }
    channel_view view() const { return { buf.data(), base, int64_t(buf.size()) }; }
};

pulse_detector_core::pulse_detector_core(const detector_config& cfg)
    : d_cfg(checked(cfg)),
      d_chan(cfg.samp_rate, tag_half_band(cfg)),
      d_plan(d_chan.plan()),
      d_screen(d_plan.decim, d_plan.P),
      d_mf(d_plan.fs_d, cfg.pulse_width,
           cfg.fold_pulses > 1 ? FOLD_HOPS_PER_WINDOW : SINGLE_HOPS_PER_WINDOW)
{
    d_N2 = d_mf.window();
    d_M2 = d_mf.transform();
    d_hop2 = d_mf.hop();
    const double hops_per_s = d_mf.hops_per_s();
    d_warmup_hops = int(std::ceil(NOISE_WARMUP_S * hops_per_s));
    // an event longer than (max_width_factor + 1) pulse widths is a carrier
    d_max_event_hops = int(std::ceil((d_cfg.max_width_factor + 1.0) * d_N2 / d_hop2)) + 2;
    d_scratch_pow.resize(d_M2);
    d_scratch_med.resize(d_M2);
    d_scratch_norm.resize(d_M2);
    if (cfg.fold_pulses > 1) {
        d_fold = plan_fold(cfg, double(d_hop2) / d_plan.fs_d, d_mf.cell_hz(), d_N2, d_hop2,
                           d_max_event_hops);
        d_fold_trials = d_fold.model.trials_per_second();
        d_fold_threshold_db = 10.0 * std::log10(d_fold.threshold);
        // K-pulse mode: a pulse is held until every fold that could emit a
        // constituent before it has been tested (plan_fold's hold_rows,
        // docs/detector.md "Held folds")
        d_hold_rows = d_fold.hold_rows;
    }
    for (size_t i = 0; i < cfg.tag_freqs.size(); i++)
        d_tags.push_back(setup_tag_channel(int(i)));
    // in K-pulse mode the folds take FOLD_BUDGET_SHARE of the false-alarm budget
    detector_config single = cfg;
    if (cfg.fold_pulses > 1)
        single.false_alarms_per_hour *= 1.0 - FOLD_BUDGET_SHARE;
    d_threshold_db = solve_threshold_db(single);
    d_threshold_lin = std::pow(10.0, d_threshold_db / 10.0);
    d_candidate_lin =
        std::pow(10.0, (d_threshold_db - d_mf.grid_loss_db() - CANDIDATE_SLACK_DB) / 10.0);
}

// One tag's slice of the big FFT and its stage-2 frequency cells within
// +-freq_tolerance of the carrier.
std::unique_ptr<pulse_detector_core::tag_channel>
pulse_detector_core::setup_tag_channel(int index) const
{
    const double off = d_cfg.tag_freqs[index] - d_cfg.center_freq;
    channel_slice slice = d_chan.slice(off);
    cell_set cells = d_mf.cells(slice.delta_f, d_cfg.freq_tolerance);
    if (cells.size() == 0) // excluded by check_config's freq_tolerance bound
        bad_param("freq_tolerance", "leaves no frequency cell to search around tag " +
                                        std::to_string(index));
    auto ch = std::make_unique<tag_channel>(cells.size(), d_mf.hops_per_s());
    ch->index = index;
    ch->slice = std::move(slice);
    ch->cells = std::move(cells);
    ch->next_hop_end = d_N2;
    ch->k0_nominal = ch->slice.k0;
    ch->plan_period_s = d_cfg.fold_period_s;
    if (d_cfg.fold_pulses > 1) {
        ch->plan = std::make_unique<fold_plan>(d_fold);
        ch->fold = std::make_unique<fold_rows>(*ch->plan, ch->cells.size());
    }
    return ch;
}

// Threshold gamma (dB over the noise floor of |Y|^2): the configured one, or
// the false-alarm model's for false_alarms_per_hour.
double pulse_detector_core::solve_threshold_db(const detector_config& cfg)
{
    if (cfg.threshold_db > 0.0)
        return cfg.threshold_db;
    return single_pulse_threshold_db(cfg.false_alarms_per_hour, cfg.freq_tolerance,
                                     cfg.pulse_width);
}

std::map<std::string, uint64_t> pulse_detector_core::fold_counts() const
{
    return { { "folds", d_folds },
             { "fold_pulses", d_fold_pulses_out },
             { "fold_events_without_new_pulse", d_fold_empty },
             { "constituents_too_weak", d_fold_weak },
             { "constituents_already_emitted", d_fold_already },
             { "constituents_dropped_out_of_order", d_fold_order },
             { "constituents_excluded", d_fold_excluded },
             { "fold_events_rejected_long", d_fold_long },
             { "constituents_rejected_width", d_fold_width },
             { "broadband_rows", d_broadband_rows },
             { "anchored_folds", d_anchored },
             { "pulses_held", d_held_groups } };
}

pulse_detector_core::~pulse_detector_core() = default;

std::vector<double> pulse_detector_core::noise_floor_dbfs() const
{
    std::vector<double> out;
    for (auto& ch : d_tags)
        out.push_back(ch->floor.ready()
                          ? 10.0 * std::log10(ch->floor.mean() * d_plan.decim / d_N2)
                          : NAN);
    return out;
}

void pulse_detector_core::process(const gr_complex* in, size_t n, std::vector<detection>& out)
{
    size_t used = 0;
    while (used < n) {
        const size_t take = std::min(n - used, d_chan.room());
        {
            unit_clock::scope t(d_clock, unit_clock::SCREEN);
            d_screen.screen(in + used, d_chan.input_slot(), take, d_chan.next_input_index());
        }
        d_chan.commit(take);
        used += take;
        if (d_chan.full()) {
            run_block(out);
            d_chan.advance();
        }
    }
}

void pulse_detector_core::run_block(std::vector<detection>& out)
{
    {
        unit_clock::scope t(d_clock, unit_clock::CHANNELISER);
        d_chan.transform();
    }
    const int nout = d_chan.outputs_per_block();
    for (auto& chp : d_tags) {
        tag_channel& ch = *chp;
        if (ch.tracked)
            follow_carrier(ch);
        {
            unit_clock::scope t(d_clock, unit_clock::CHANNELISER);
            size_t old = ch.buf.size();
            ch.buf.resize(old + nout);
            d_chan.extract(ch.slice, &ch.buf[old]);
            if (d_tap_on) {
                if (ch.tap.empty())
                    ch.tap_first = ch.base + int64_t(old);
                ch.tap.insert(ch.tap.end(), ch.buf.begin() + old, ch.buf.end());
            }
        }
        while (ch.count() >= ch.next_hop_end) {
            stage2_hop(ch, out);
            if (ch.hold.held())
                release_held(ch, row_of(ch.next_hop_end - 1), false, out);
            ch.next_hop_end += d_hop2;
        }
        // keep enough history for refinement and width estimation
        // (in K-pulse mode also the K periods a fold measures its pulses in)
        int64_t keep = int64_t((3.0 + 2.0 * d_cfg.max_width_factor) * d_N2) + 4 * d_hop2 + nout;
        if (ch.fold)
            keep += (ch.plan->rows + d_fold.lag + 2 * d_fold.w + 16) * int64_t(d_hop2);
        if (int64_t(ch.buf.size()) > 2 * keep) {
            int64_t drop = int64_t(ch.buf.size()) - keep;
            ch.buf.erase(ch.buf.begin(), ch.buf.begin() + drop);
            ch.base += drop;
        }
    }
    // every channel shares the hop grid and the buffer: forget invalid ranges
    // that end before the oldest buffered channel sample
    d_screen.forget_before(d_tags.front()->base);
    // once a second of input, each channel's state
    const int64_t block_end = d_chan.next_input_index();
    if (double(block_end) >= double(d_reports + 1) * d_plan.fs) {
        d_reports++;
        report_channel_states(block_end);
    }
}

void pulse_detector_core::report_channel_states(int64_t sample)
{
    // what false_alarms_per_hour allows since the start (at least a minute of it)
    const double hours = std::max(double(sample) / d_plan.fs, 60.0) / 3600.0;
    const double allowed = d_cfg.false_alarms_per_hour * hours;
    for (auto& chp : d_tags) {
        tag_channel& ch = *chp;
        channel_state s;
        s.tag = ch.index;
        s.sample = double(sample);
        s.detecting = ch.floor.ready() && ch.hops > std::min<int64_t>(16, d_warmup_hops);
        s.noise_dbfs = ch.floor.ready()
                           ? 10.0 * std::log10(ch.floor.mean() * d_plan.decim / d_N2)
                           : 0.0;
        s.masked_cells = ch.mask.any_masked() ? ch.mask.masked_cells() : 0;
        s.pulses = ch.pulses_out;
        s.pulses_last = ch.pulses_out - ch.pulses_reported;
        ch.pulses_reported = ch.pulses_out;
        s.rejected_events = ch.rejected;
        s.false_alarm_budget_used = allowed > 0.0 ? double(ch.rejected) / allowed : 0.0;
        d_states.push_back(s);
    }
}

void pulse_detector_core::set_channel_tap(bool on, double chunk_s)
{
    if (!(std::isfinite(chunk_s) && chunk_s > 0.0 && chunk_s <= 60.0))
        bad_param("chunk_s", "must be in (0, 60] s");
    d_tap_on = on;
    d_tap_chunk = std::max<int64_t>(1, int64_t(std::llround(chunk_s * d_plan.fs_d)));
    if (!on)
        for (auto& chp : d_tags)
            chp->tap.clear();
}

void pulse_detector_core::take_channel_iq(std::vector<channel_chunk>& out, bool flush)
{
    for (auto& chp : d_tags) {
        tag_channel& ch = *chp;
        if (ch.tap.empty() || (!flush && int64_t(ch.tap.size()) < d_tap_chunk))
            continue;
        channel_chunk c;
        c.tag = ch.index;
        c.first = ch.tap_first;
        // the channel is centred on its slice's bin (retuned with the carrier)
        c.carrier_offset_hz = d_cfg.tag_freqs[size_t(ch.index)] - d_cfg.center_freq -
                              double(ch.slice.k0) * d_plan.fs / d_plan.N;
        c.iq.swap(ch.tap);
        ch.tap.clear();
        out.push_back(std::move(c));
    }
}

void pulse_detector_core::take_channel_states(std::vector<channel_state>& out)
{
    out.insert(out.end(), d_states.begin(), d_states.end());
    d_states.clear();
}

void pulse_detector_core::stage2_hop(tag_channel& ch, std::vector<detection>& out)
{
    const int64_t end = ch.next_hop_end - 1; // inclusive window end
    const int64_t row = row_of(end);
    if (d_screen.any_invalid() && window_invalid(end)) {
        skip_invalid_hop(ch, out);
        if (ch.fold)
            fold_row(ch, row, nullptr, out);
        return;
    }
    const float* pw;
    {
        unit_clock::scope t(d_clock, unit_clock::MATCHED_FILTER);
        pw = cell_powers(ch, end);
    }
    ch.hops++;
    {
        unit_clock::scope t(d_clock, unit_clock::NOISE_FLOOR);
        ch.floor.update(pw, size_t(ch.cells.size()), ch.hops);
    }
    // Detections start once the running mean rests on 16 hops (about 0.1 dB
    // of spread); the floor keeps averaging until the end of the warm-up. At
    // that hop the CW mask's cell medians start from the noise median.
    const int64_t first_detect_hop = std::min<int64_t>(16, d_warmup_hops);
    if (ch.hops <= first_detect_hop) {
        if (ch.hops == first_detect_hop)
            ch.mask.start(ch.floor.mean());
        if (ch.fold)
            fold_row(ch, row, nullptr, out);
        return;
    }
    float* pn = d_scratch_norm.data();
    int best_c;
    {
        unit_clock::scope t(d_clock, unit_clock::CW_MASK);
        ch.mask.normalise(pw, ch.floor.mean(), row, pn);
        best_c = ch.mask.update(pw, pn, ch.floor.mean());
    }
    const double best = (best_c >= 0) ? double(pn[best_c]) : 0.0;
    // (the floor of the best cell: the noise mean, or the cell's own)
    const double best_floor = best > 0.0 ? double(pw[best_c]) / best : ch.floor.mean();
    // (both may recompute cell powers into the scratch pw points to: the
    // fold row takes its cells first)
    if (ch.fold) {
        unit_clock::scope t(d_clock, unit_clock::FOLD);
        fold_row(ch, row, pn, out);
    }
    unit_clock::scope t(d_clock, unit_clock::EVENTS);
    advance_event(ch, end, best_c, best, best_floor, out);
}

// |Y|^2 of the in-band cells of the window ending at `end` (inclusive), in
// cell order, in d_scratch_pow.
const float* pulse_detector_core::cell_powers(const tag_channel& ch, int64_t end)
{
    float* pw = d_scratch_pow.data();
    d_mf.cell_powers(ch.at(end - d_N2 + 1), ch.cells, pw);
    return pw;
}

// Does the window of channel samples [end - N2 + 1, end] touch an invalid range?
bool pulse_detector_core::window_invalid(int64_t end) const
{
    return d_screen.touches_invalid(end - d_N2 + 1, end);
}

// Events: consecutive hops with the best cell above threshold; the event ends
// after half a pulse width of quiet and is then measured (finish_event) or,
// when it lasted too long for a pulse, rejected as a carrier.
void pulse_detector_core::advance_event(tag_channel& ch,
                                        int64_t end,
                                        int best_c,
                                        double gamma,
                                        double floor,
                                        std::vector<detection>& out)
{
    const int64_t row = row_of(end);
    if (best_c >= 0 && gamma >= d_candidate_lin) {
        if (!ch.in_event) {
            ch.in_event = true;
            ch.event_hops = 0;
            ch.peak_gamma = 0.0;
            ch.event_start_row = row;
        }
        ch.event_hops += 1 + ch.quiet_hops; // a dip inside the event counts too
        ch.quiet_hops = 0;
        if (gamma > ch.peak_gamma) {
            ch.peak_gamma = gamma;
            ch.peak_floor = floor;
            ch.peak_end = end;
            ch.peak_cell = best_c;
        }
        // a carrier in progress: its rows are not folded (K-pulse mode);
        // (one under the threshold itself is no crossing, as below)
        if (ch.fold && ch.event_hops > d_max_event_hops && ch.peak_gamma >= d_threshold_lin)
            exclude_rows(ch, ch.event_start_row - d_fold.x, row + d_fold.x, fold_rows::EXCLUDED);
    } else if (ch.in_event) {
        // near the threshold the statistic can dip below it inside one pulse:
        // close the event only after half a pulse width of quiet, so each
        // pulse gives one detection
        if (++ch.quiet_hops > d_N2 / (2 * d_hop2))
            close_event(ch, row - ch.quiet_hops, out);
    }
}

// The event in progress ends (its last row above threshold `last_row`): a
// carrier that stayed on is rejected, else it is measured. K-pulse mode: what
// the single-pulse test rejected (a carrier, a click of the wrong width) is
// not folded; a pulse it emitted counts in folds at most as a weak one.
void pulse_detector_core::close_event(tag_channel& ch, int64_t last_row,
                                      std::vector<detection>& out)
{
    const int64_t first = ch.event_start_row - d_fold.x;
    const int64_t last = last_row + d_fold.x;
    ch.in_event = false;
    ch.quiet_hops = 0;
    event_outcome outcome = REJECTED;
    if (ch.event_hops > d_max_event_hops && ch.peak_gamma < d_threshold_lin) {
        // a long candidate the grid never saw over the threshold (a weak
        // carrier under the CW mask): no crossing, not a rejection
        d_candidates_below++;
        outcome = BELOW_THRESHOLD;
    } else if (ch.event_hops > d_max_event_hops) {
        d_rejected_long++; // a carrier that stayed on: not a pulse
        ch.rejected++;
    } else {
        outcome = finish_event(ch, out);
    }
    // (a candidate under the threshold once refined is no crossing: its rows
    // stay free for the folds, where a weak pulse counts)
    if (outcome != BELOW_THRESHOLD)
        exclude_rows(ch, first, last,
                     outcome == EMITTED ? fold_rows::CAPPED : fold_rows::EXCLUDED);
}

// A hop over invalid input: the noise floor, the CW mask and the warm-up are
// left as they are. An event in progress is measured on what precedes the
// span; finish_event drops it if the pulse touches the span.
void pulse_detector_core::skip_invalid_hop(tag_channel& ch, std::vector<detection>& out)
{
    if (ch.index == 0)
        d_skipped_hops++;
    if (!ch.in_event)
        return;
    close_event(ch, row_of(ch.next_hop_end - 1), out);
}

uint64_t pulse_detector_core::skipped_samples() const
{
    return d_skipped_hops * uint64_t(d_hop2) * uint64_t(d_plan.decim);
}

std::map<std::string, uint64_t> pulse_detector_core::defect_counts() const
{
    uint64_t implausible = 0;
    for (double nf : noise_floor_dbfs())
        implausible += std::isfinite(nf) &&
                       (nf < NOISE_FLOOR_MIN_DBFS || nf > NOISE_FLOOR_MAX_DBFS);
    return { { "samples", d_screen.samples() },
             { "nonfinite_samples", d_screen.nonfinite() },
             { "clipped_samples", d_screen.clipped() },
             { "over_range_samples", d_screen.over_range() },
             { "zero_samples", zero_samples() },
             { "zero_spans", zero_spans() },
             { "skipped_samples", skipped_samples() },
             { "events_dropped_invalid", d_dropped_invalid },
             { "rejected_width", d_rejected_width },
             { "rejected_long", d_rejected_long },
             { "rejected_broadband", d_rejected_broadband },
             { "candidates_below_threshold", d_candidates_below },
             { "implausible_noise_floor_channels", implausible } };
}
std::vector<std::string> pulse_detector_core::defects() const
{
    std::vector<std::string> out;
    auto seconds = [this](uint64_t n) { return double(n) / d_plan.fs; };
    // a share of the input, as "0.42 %" (or "< 0.001 %")
    auto percent = [this](uint64_t n) {
        const double p = d_screen.samples() ? 100.0 * double(n) / double(d_screen.samples()) : 0.0;
        std::ostringstream t;
        if (p < 0.001)
            t << "< 0.001 %";
        else
            t << std::setprecision(p < 1.0 ? 2 : 3) << p << " %";
        return t.str();
    };
    std::ostringstream s;
    s << std::setprecision(3);
    auto flush = [&]() {
        out.push_back(s.str());
        s.str("");
    };
    if (d_screen.nonfinite()) {
        s << d_screen.nonfinite() << " non-finite (NaN/Inf) IQ samples ("
          << percent(d_screen.nonfinite()) << ") replaced by zero";
        flush();
    }
    if (const uint64_t z = zero_samples()) {
        s << z << " all-zero IQ samples (" << seconds(z) << " s) in "
          << zero_spans() << " span(s) of >= " << ZERO_RUN_MIN
          << " zeros: dead input (a stalled source, dropped samples zero-filled?)";
        flush();
    }
    if (const uint64_t k = skipped_samples()) {
        s << "detection skipped " << seconds(k)
          << " s of input around the invalid samples and resumed after each span ("
          << d_dropped_invalid << " pulse(s) touching them dropped)";
        flush();
    }
    if (d_screen.clipped()) {
        s << d_screen.clipped() << " IQ samples (" << percent(d_screen.clipped())
          << ") at full scale (|I| or |Q| >= " << CLIP_LEVEL
          << "): the receiver clips; lower its gain (RSSI of strong pulses is too low)";
        flush();
    }
    if (d_screen.over_range()) {
        s << d_screen.over_range() << " IQ samples (" << percent(d_screen.over_range())
          << ") beyond full scale 1.0 (largest |I| or |Q| " << d_screen.max_abs()
          << "): is the declared format (ci16_le / cf32_le) or its scaling right?";
        flush();
    }
    const std::vector<double> nf = noise_floor_dbfs();
    std::vector<size_t> odd;
    bool any_floor = false;
    for (size_t i = 0; i < nf.size(); i++) {
        any_floor = any_floor || std::isfinite(nf[i]);
        if (std::isfinite(nf[i]) && (nf[i] < NOISE_FLOOR_MIN_DBFS || nf[i] > NOISE_FLOOR_MAX_DBFS))
            odd.push_back(i);
    }
    if (!odd.empty()) {
        s << std::fixed << std::setprecision(1) << "noise floor of "
          << odd.size() << " of " << nf.size() << " tag channel(s) at " << nf[odd.front()]
          << " dBFS per sample, outside the " << NOISE_FLOOR_MIN_DBFS << " .. "
          << NOISE_FLOOR_MAX_DBFS
          << " dBFS a receiver with full scale 1.0 shows: is the declared format or its "
             "scaling right?";
        flush();
        s << std::defaultfloat << std::setprecision(3);
    } else if (!any_floor && d_screen.samples() >= uint64_t(d_N2) * d_plan.decim + uint64_t(d_plan.N)) {
        // (enough input for a first hop, yet none was clean)
        s << "no clean input to measure the noise floor on";
        flush();
    }
    const uint64_t events = d_rejected_width + d_accepted;
    if (d_rejected_width >= WIDTH_SIGN_MIN_EVENTS &&
        double(d_rejected_width) >= WIDTH_SIGN_FRACTION * double(events)) {
        const double ratio = std::exp(d_rejected_log_width / double(d_rejected_width));
        s << d_rejected_width << " of " << events
          << " events rejected for their width (typically " << 1e3 * ratio * d_cfg.pulse_width
          << " ms, nominal " << 1e3 * d_cfg.pulse_width
          << " ms): is the declared sample rate right? The widths fit about "
          << ratio * d_plan.fs << " samples/s";
        flush();
    }
    return out;
}

pulse_detector_core::event_outcome pulse_detector_core::finish_event(tag_channel& ch,
                                                                    std::vector<detection>& out)
{
    // the second stage: the candidate is a pulse when its refined power
    // (every window end within half a hop, the carrier between cells)
    // reaches the threshold over the peak cell's floor
    if (!refine_reaches_threshold(ch)) {
        d_candidates_below++;
        return BELOW_THRESHOLD;
    }
    if (broadband_peak(ch, ch.peak_end)) {
        d_rejected_broadband++;
        ch.rejected++;
        return REJECTED;
    }
    detection det;
    if (!measure_pulse(ch, ch.peak_end, ch.peak_cell, d_N2 / 2, true, det))
        return REJECTED;
    // K-pulse mode: the weak pulses before it, found by a fold anchored on
    // it, leave first (per tag in time order)
    if (ch.fold)
        anchored_fold(ch, row_of(ch.peak_end), ch.peak_cell, out);
    // (a pulse near its threshold: the tag's next folds may find pulses
    // older than it, so its pulses wait for them, pulse_hold::weak_single)
    if (ch.fold && det.snr_db < d_threshold_db + HOLD_WEAK_SINGLE_DB)
        ch.hold.weak_single(ch.fold->rows_written() - 1);
    emit(ch, det, out);
    d_accepted++;
    return EMITTED;
}

// The second stage (docs/detector.md step 5): an event of the hop grid over
// the candidate threshold is a pulse when the refined power at its peak
// (pulse_measure's refined_power over +-h of window ends, and between cells)
// reaches the threshold over the peak cell's floor. (+-h, not the h/2 the
// grid's spacing needs: noise can put the grid's peak a hop off the pulse's;
// bench_detector's E/N0 for P_d 0.9 was 0.04 dB higher with h/2.)
bool pulse_detector_core::refine_reaches_threshold(const tag_channel& ch) const
{
    const double f0 = ch.cells.q[size_t(ch.peak_cell)] * d_mf.cell_hz();
    const double p = refined_power(d_mf, ch.view(), ch.peak_end, f0, d_hop2);
    return p >= d_threshold_lin * ch.peak_floor;
}

// An impulse or a click lifts every cell of its hops about alike; a tag's
// pulse lifts its own cells and, when very strong, its sidelobes, which fall
// off from the peak: the event is broadband when the median cell sits over
// BROADBAND_MEDIAN_LEVEL (x the noise mean) and within BROADBAND_FLATNESS of
// the peak cell.
bool pulse_detector_core::broadband_peak(const tag_channel& ch, int64_t end)
{
    if (end - d_N2 + 1 < ch.base || end >= ch.count())
        return false;
    const float* pw = cell_powers(ch, end);
    const size_t nc = size_t(ch.cells.size());
    std::copy(pw, pw + nc, d_scratch_med.begin());
    const float peak = *std::max_element(pw, pw + nc);
    std::nth_element(d_scratch_med.begin(), d_scratch_med.begin() + nc / 2,
                     d_scratch_med.begin() + nc);
    const double median = d_scratch_med[nc / 2];
    return median / std::log(2.0) > BROADBAND_MEDIAN_LEVEL * ch.floor.mean() &&
           median > BROADBAND_FLATNESS * peak;
}

// Measure a pulse whose matched filter peaks near window end `peak_end` in
// cell `peak_cell` (pulse_measure), count what rejects it, and fill the
// detection: absolute carrier, centre in input samples, RSSI (rssi_posterior).
bool pulse_detector_core::measure_pulse(tag_channel& ch,
                                        int64_t peak_end,
                                        int peak_cell,
                                        int64_t search_half,
                                        bool single,
                                        detection& det)
{
    const double f0 = ch.cells.q[size_t(peak_cell)] * d_mf.cell_hz();
    const pulse_measurement m =
        gyrocopter::measure_pulse(d_mf, ch.view(), d_screen, peak_end, f0, search_half, single,
                                  d_cfg.pulse_width, d_cfg.min_width_factor,
                                  d_cfg.max_width_factor);
    switch (m.status) {
    case pulse_measurement::OK:
        break;
    case pulse_measurement::INVALID_INPUT:
        d_dropped_invalid++;
        return false;
    case pulse_measurement::WIDTH_CONSTITUENT:
        d_fold_width++;
        return false;
    case pulse_measurement::WIDTH_SINGLE:
        d_rejected_width++;
        ch.rejected++;
        d_rejected_log_width += std::log(std::max(m.width_s, 1e-9) / d_cfg.pulse_width);
        return false;
    default:
        return false;
    }
    const double nf = ch.floor.mean();
    det = detection();
    det.tag = ch.index;
    det.freq_hz = d_cfg.center_freq + double(ch.slice.k0) * d_plan.fs / d_plan.N + m.freq;
    // channel sample m is the prototype's output at input sample m D, which is
    // delayed by (P - 1) / 2 input samples
    det.center_sample = m.centre * d_plan.decim - 0.5 * (d_plan.P - 1);
    // rho = |A|^2 N2^2 / nf (docs/detector.md "RSSI at low SNR")
    const rssi_estimate r = rssi_from_power(m.power / nf);
    det.snr_db = r.snr_db;
    det.rssi_dbfs = r.rho_db + 10.0 * std::log10(nf / (double(d_N2) * d_N2));
    det.rssi_sigma_db = r.rho_sd_db;
    // (a single pulse at its own position: noise reaches z there with e^-z;
    // a fold's constituent replaces it with its search's, emit_constituents)
    det.noise_p = r.noise_p;
    det.noise_dbfs = 10.0 * std::log10(nf * d_plan.decim / d_N2);
    det.width_s = m.width_s;
    return true;
}

// A pulse was emitted: remember its centre (channel samples) so that folds
// emit it at most once and a tag's pulses leave in time order
void pulse_detector_core::record_emitted(tag_channel& ch, const detection& det)
{
    const double c = (det.center_sample + 0.5 * (d_plan.P - 1)) / d_plan.decim;
    ch.emitted.push_back(c);
    ch.last_emitted = std::max(ch.last_emitted, c);
    const double span =
        ((ch.plan ? ch.plan->rows : d_fold.rows) + d_fold.lag + 4 * d_fold.w + 8) *
            double(d_hop2) +
        4.0 * d_N2;
    while (!ch.emitted.empty() && ch.emitted.front() < ch.last_emitted - span)
        ch.emitted.pop_front();
}

// -- K-pulse fold (docs/detector.md, "K-pulse mode") --

// Rows first..last of a channel are excluded from folds or capped (a pulse
// the single-pulse test emitted); exclusion wins over a cap.
void pulse_detector_core::exclude_rows(tag_channel& ch, int64_t first, int64_t last, uint8_t mark)
{
    if (ch.fold)
        ch.fold->mark(first, last, mark);
}

// Write row `row` (pn: its cell powers over their floors, nullptr when the
// hop was skipped or detection has not started), then test the row that
// became final as the newest pulse of a fold.
void pulse_detector_core::fold_row(tag_channel& ch,
                                   int64_t row,
                                   const float* pn,
                                   std::vector<detection>& out)
{
    fold_rows& f = *ch.fold;
    // (rows of the warm-up are not folded: a sum of K terms amplifies the
    // error of a floor still settling)
    const float* terms = ch.hops <= d_warmup_hops ? nullptr : pn;
    d_broadband_rows += f.write(row, terms, ch.mask.any_masked() ? ch.mask.guarded_cells() : nullptr);
    const int64_t p = f.advance(row);
    if (p < 0)
        return;
    const fold_rows::hit h = f.test(p);
    fold_rows::hit peak;
    int64_t peak_row = 0;
    bool long_event = false;
    if (!f.event(h, p, d_N2 / (2 * d_hop2), d_max_event_hops, peak, peak_row, long_event))
        return;
    if (long_event)
        d_fold_long++;
    else
        emit_constituents(ch, peak_row, peak.cell, peak.m, 0, peak.sum, d_fold.threshold, out);
}

// A pulse the single-pulse test is about to emit at row `newest`, cell `cell`:
// if the K - 1 rows before it (at the period hypotheses, within the windows)
// sum over the anchored threshold, their pulses not emitted yet leave first.
void pulse_detector_core::anchored_fold(tag_channel& ch, int64_t newest, int cell,
                                        std::vector<detection>& out)
{
    const fold_rows::hit h = ch.fold->anchored(newest, cell);
    if (h.m < 0 || h.sum < d_fold.anchor)
        return;
    d_anchored++;
    emit_constituents(ch, newest, cell, h.m, 1, h.sum, d_fold.anchor, out);
}

// A fold crossed the threshold: find each constituent pulse (the best row
// within its window and cell within the drift, recomputed from the buffered
// channel), and emit, oldest first, those that were not emitted before, are
// strong enough by themselves (FOLD_MIN_TERM) and come after the tag's last
// emitted pulse.
void pulse_detector_core::emit_constituents(tag_channel& ch,
                                            int64_t newest,
                                            int cell,
                                            int m,
                                            int k_min,
                                            double sum,
                                            double threshold,
                                            std::vector<detection>& out)
{
    fold_rows& f = *ch.fold;
    const int K = d_cfg.fold_pulses;
    const int nc = ch.cells.size();
    const auto& off = ch.plan->offsets[size_t(m)];
    const double half = 0.5 * d_N2;
    std::vector<detection> dets;
    for (int k = K - 1; k >= k_min; k--) {
        const int64_t r0 = newest - off[k];
        const int64_t w = (k == 0) ? 0 : d_fold.w;
        // a pulse emitted already within the window: nothing to search
        {
            const double c_lo = double(end_of(r0 - w)) - 0.5 * (d_N2 - 1) - half;
            const double c_hi = double(end_of(r0 + w)) - 0.5 * (d_N2 - 1) + half;
            bool emitted = false;
            for (double c : ch.emitted)
                emitted = emitted || (c > c_lo && c < c_hi);
            if (emitted) {
                d_fold_already++;
                continue;
            }
        }
        double best_z = 0.0;
        int64_t best_r = -1;
        int best_c = cell;
        for (int64_t r = r0 - w; r <= r0 + w; r++) {
            const int64_t e = end_of(r);
            if (r < 0 || f.mark_of(r) == fold_rows::EXCLUDED || e - d_N2 + 1 - d_hop2 < ch.base ||
                e + d_hop2 >= ch.count())
                continue;
            const float* pw = cell_powers(ch, e);
            const int c0 = std::max(0, cell - d_fold.dc);
            const int c1 = std::min(nc - 1, cell + d_fold.dc);
            for (int c = c0; c <= c1; c++) {
                if (ch.mask.any_masked() && ch.mask.guarded(c))
                    continue;
                const double z = pw[c] / ch.floor.mean();
                if (z > best_z) {
                    best_z = z;
                    best_r = r;
                    best_c = c;
                }
            }
        }
        if (best_r < 0) {
            d_fold_excluded++;
            continue;
        }
        // its own evidence: a constituent the fold needed (the others alone
        // stay under the threshold) from FOLD_MIN_TERM; one the others carry
        // from FOLD_MIN_TERM_CARRIED (where a pulse is missing from a strong
        // train, the fold would otherwise invent one from noise)
        const bool carried = sum - best_z >= threshold;
        if (best_z < (carried ? FOLD_MIN_TERM_CARRIED : FOLD_MIN_TERM)) {
            d_fold_weak++;
            continue;
        }
        const double centre = double(end_of(best_r)) - 0.5 * (d_N2 - 1);
        bool seen = false;
        for (double c : ch.emitted)
            seen = seen || std::fabs(c - centre) < half;
        if (seen) {
            d_fold_already++;
            continue;
        }
        // (the pulses held are not out yet: a constituent joins them in time
        // order; only what has left bounds it)
        const double last =
            !dets.empty()        ? (dets.back().center_sample + 0.5 * (d_plan.P - 1)) / d_plan.decim
            : ch.hold.any_left() ? (ch.hold.last_left() + 0.5 * (d_plan.P - 1)) / d_plan.decim
                                 : -1e300;
        if (centre < last + half) {
            d_fold_order++;
            continue;
        }
        detection det;
        if (!measure_pulse(ch, end_of(best_r), best_c, d_hop2, false, det))
            continue; // (counted by measure_pulse: invalid input or width)
        det.folded = true;
        // the chance that noise alone reaches best_z somewhere in the
        // constituent's search (its window rows and drift cells), the folds'
        // own false-alarm model for one term: a constituent at an antenna
        // null is emitted (the others carry the fold) but its RSSI is the
        // noise's (docs/detector.md "RSSI at low SNR")
        det.noise_p = d_fold.model.constituent_noise_p(best_z);
        dets.push_back(det);
    }
    if (dets.empty()) {
        d_fold_empty++;
        return;
    }
    const int64_t id = d_next_fold_id++;
    d_folds++;
    for (auto& det : dets) {
        det.fold_id = id;
        // (one noise explains, a constituent at an antenna null, does not
        // make the tag's pulses wait: the windows skip it, docs/detector.md
        // "RSSI at low SNR")
        if (det.noise_p <= FOLD_ANCHOR_FALSE)
            ch.hold.fold_found(f.rows_written() - 1);
        emit(ch, det, out);
        d_fold_pulses_out++;
    }
}

// A pulse leaves: at once, or (K-pulse mode) held until release_held
void pulse_detector_core::emit(tag_channel& ch, const detection& det, std::vector<detection>& out)
{
    record_emitted(ch, det);
    if (ch.fold) {
        ch.hold.hold(det);
        d_held_groups++;
        return;
    }
    output(ch, det, out);
}

// A pulse leaves the core: per tag in time order
void pulse_detector_core::output(tag_channel& ch, const detection& det, std::vector<detection>& out)
{
    ch.hold.left(det);
    ch.pulses_out++;
    out.push_back(det);
}

// The held pulses leave in time order once their hold has run out at row
// `row` (or `all`, at the end of the stream).
void pulse_detector_core::release_held(tag_channel& ch, int64_t row, bool all,
                                       std::vector<detection>& out)
{
    // (input samples of the pulses' centres; what is older than the bound
    // can no longer be preceded by a constituent of a fold still to come;
    // the wait is the folds' reach only while they find pulses,
    // pulse_hold::wait_rows)
    const int64_t wait = ch.hold.wait_rows(row, d_hold_rows);
    const double bound = (double(end_of(row - wait)) - 0.5 * (d_N2 - 1)) * d_plan.decim -
                         0.5 * (d_plan.P - 1);
    std::vector<detection> released;
    ch.hold.release(bound, all, released);
    for (const auto& det : released)
        output(ch, det, out);
}

// -- the tag_state fed back (docs/detector.md "Tags characterized in flight") --

bool pulse_detector_core::set_tracked_carrier(int tag,
                                              double offset_hz,
                                              double drift_hz_per_s,
                                              double at_sample)
{
    // an offset beyond the sampled band or a drift beyond 1 kHz/s is no collar's
    if (tag < 0 || size_t(tag) >= d_tags.size() || !std::isfinite(offset_hz) ||
        !std::isfinite(drift_hz_per_s) || !std::isfinite(at_sample) ||
        std::fabs(offset_hz) > 0.5 * d_plan.fs || std::fabs(drift_hz_per_s) > 1000.0)
        return false;
    tag_channel& ch = *d_tags[size_t(tag)];
    ch.tracked = true;
    ch.trk_offset_hz = offset_hz;
    ch.trk_drift = drift_hz_per_s;
    ch.trk_sample = at_sample;
    return true;
}

bool pulse_detector_core::set_tracked_period(int tag, double period_s)
{
    if (tag < 0 || size_t(tag) >= d_tags.size() || !std::isfinite(period_s) ||
        !(period_s > 2.0 * d_cfg.pulse_width) || period_s > 3600.0)
        return false;
    tag_channel& ch = *d_tags[size_t(tag)];
    ch.trk_period_s = period_s;
    if (!ch.fold)
        return true;
    // the fold's period: the whole number of the tag's periods nearest the
    // configured one (1 for folds one period apart; for folds one gyration
    // apart, the gyration), its hypotheses around it; re-planned (its rows
    // start again) when it moves by more than half the period tolerance (the
    // fold's threshold does not depend on the period). Beyond
    // FOLD_MAX_PERIOD_FACTOR x the configured period the rows would grow too
    // long: left as it is.
    const double multiple = std::max(1.0, std::round(d_cfg.fold_period_s / period_s));
    const double fold_period = multiple * period_s;
    if (fold_period > FOLD_MAX_PERIOD_FACTOR * d_cfg.fold_period_s)
        return false;
    const double planned = fold_period_s(tag);
    if (std::fabs(fold_period - planned) <= 0.5 * d_cfg.fold_period_tolerance_s)
        return true;
    detector_config cfg = d_cfg;
    cfg.fold_period_s = fold_period;
    *ch.plan = plan_fold(cfg, double(d_hop2) / d_plan.fs_d, d_mf.cell_hz(), d_N2, d_hop2,
                         d_max_event_hops);
    ch.fold = std::make_unique<fold_rows>(*ch.plan, ch.cells.size());
    ch.plan_period_s = fold_period;
    d_hold_rows = 0;
    for (const auto& c : d_tags)
        d_hold_rows = std::max(d_hold_rows, c->plan->hold_rows);
    d_fold_replans++;
    return true;
}

double pulse_detector_core::channel_shift_hz(int tag) const
{
    if (tag < 0 || size_t(tag) >= d_tags.size())
        return 0.0;
    return double(d_tags[size_t(tag)]->shift_bins) * d_plan.fs / d_plan.N;
}

double pulse_detector_core::fold_period_s(int tag) const
{
    if (tag < 0 || size_t(tag) >= d_tags.size())
        return d_cfg.fold_period_s;
    return d_tags[size_t(tag)]->plan_period_s;
}

// Would the channel shifted by `bins` keep its search band and lobe inside the
// sampled band and clear of every other channel's (the carrier rule,
// docs/detector.md "Carriers")?
bool pulse_detector_core::shift_allowed(const tag_channel& ch, int64_t bins) const
{
    const double bin = d_plan.fs / d_plan.N;
    const double f = d_cfg.tag_freqs[size_t(ch.index)] + double(bins) * bin;
    if (std::fabs(f - d_cfg.center_freq) + d_plan.half_band >= 0.5 * d_cfg.samp_rate)
        return false;
    const double need = 2.0 * d_cfg.freq_tolerance + 2.0 / d_cfg.pulse_width;
    for (const auto& o : d_tags) {
        if (o->index == ch.index)
            continue;
        const double g = d_cfg.tag_freqs[size_t(o->index)] + double(o->shift_bins) * bin;
        if (std::fabs(f - g) < need)
            return false;
    }
    return true;
}

// Before this block's channel samples are extracted: retune the channel to the
// carrier the tag_state predicts, by whole bins (the cells keep their place
// relative to the slice), when it is RETUNE_TOLERANCE_SHARE of the tolerance
// off and the channel is quiet: no event, and within the first half period
// after the last pulse (well past it: 2 pulse widths), so no pulse is measured
// across the retune. In K-pulse mode the rows before it are excluded (their
// cells lie elsewhere now).
void pulse_detector_core::follow_carrier(tag_channel& ch)
{
    const double bin = d_plan.fs / d_plan.N;
    const double here = double(ch.count()) * d_plan.decim; // input sample of the next output
    const double predicted = ch.trk_offset_hz + ch.trk_drift * (here - ch.trk_sample) / d_plan.fs;
    if (std::fabs(predicted - double(ch.shift_bins) * bin) <=
        RETUNE_TOLERANCE_SHARE * d_cfg.freq_tolerance)
        return;
    if (ch.in_event || ch.last_emitted < -1e299)
        return;
    const double since = double(ch.count()) - ch.last_emitted; // channel samples
    const double period = ch.trk_period_s > 0.0 ? ch.trk_period_s : d_cfg.fold_period_s;
    if (since < 2.0 * d_N2 || since > RETUNE_QUIET_SHARE * period * d_plan.fs_d)
        return;
    int64_t bins = std::llround(predicted / bin);
    // as far toward the prediction as the band and the neighbours allow
    while (bins != ch.shift_bins && !shift_allowed(ch, bins))
        bins += bins > ch.shift_bins ? -1 : 1;
    if (bins == ch.shift_bins)
        return;
    channel_slice s =
        d_chan.slice(d_cfg.tag_freqs[size_t(ch.index)] - d_cfg.center_freq + double(bins) * bin);
    if (s.k0 != ch.k0_nominal + bins)
        return; // (a rounding tie: the next block)
    ch.slice = std::move(s);
    ch.shift_bins = bins;
    d_retunes++;
    if (ch.fold) {
        const int64_t now_row = row_of(ch.count() + d_N2 + d_hop2);
        exclude_rows(ch, ch.fold->oldest_markable(), now_row, fold_rows::EXCLUDED);
    }
}

void pulse_detector_core::flush(std::vector<detection>& out)
{
    for (auto& ch : d_tags)
        if (ch->hold.held())
            release_held(*ch, 0, true, out);
}

} // namespace gyrocopter
} // namespace gr
