/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "pulse_detector_core.h"
#include "math_constants.h"
#include <volk/volk.h>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstring>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace gr {
namespace gyrocopter {

namespace {

// Stopband attenuation of the channeliser's Kaiser prototype (docs/detector.md, step 1)
constexpr double PROTOTYPE_ATTENUATION_DB = 70.0;
// Time constant of the noise floor's log-domain EMA (docs/detector.md, step 3)
constexpr double NOISE_TIME_CONSTANT_S = 1.0;
// Largest step of the noise floor's EMA input per update (neper)
constexpr double NOISE_MAX_STEP = 0.3;
// The floor is a running mean over this first span of each channel
constexpr double NOISE_WARMUP_S = 0.25;
// After the warm-up the noise median is taken every NOISE_EVERY hops
constexpr int NOISE_EVERY = 4;
// A cell whose running median sits this far above the noise median is a
// continuous carrier and is masked (docs/detector.md, step 4)
constexpr double CW_MASK_DB = 6.0;
// each cell's own floor (normalise_cells): a running median that climbs 40 dB
// in this time, moved every CELL_FLOOR_EVERY hops, and counted only where it
// is above the noise mean by more than CELL_FLOOR_MARGIN (its own jitter,
// +-0.3 dB, would cost sensitivity)
constexpr double CELL_FLOOR_CLIMB_S = 20.0;
constexpr int CELL_FLOOR_EVERY = 4;
constexpr double CELL_FLOOR_MARGIN = 1.12;
// a masked cell L times the noise mean is guarded this x sqrt(L) cells
// either side (its sidelobes: 1 / pi bins per sqrt(L), 2 cells a bin)
constexpr double SIDELOBE_CELLS = 2.0 / PI;
// The cell medians climb 40 dB (a carrier switching on) in this time
constexpr double CW_MASK_CLIMB_S = 0.7;
// c in the false-alarm model c gamma B exp(-gamma) (docs/detector.md, step 7)
constexpr double FALSE_ALARM_FIELD_FACTOR = 1.5;
// Parameter bounds (docs/detector.md "Parameter bounds"): the fastest SDR the
// project targets samples 200 MS/s (USRP X310); an FFT of more than 2^22
// points (32 MiB a buffer, several buffers) is more than a companion
// computer should be asked to hold
constexpr double MAX_SAMP_RATE = 2e8;
constexpr double MAX_CENTER_FREQ = 1e11;
constexpr double MAX_PULSE_WIDTH_S = 1.0;
constexpr double MAX_THRESHOLD_DB = 60.0;
constexpr int64_t MAX_FFT_POINTS = int64_t(1) << 22;

// -- bad input (docs/detector.md, "Bad input"); full scale is 1.0 in every
// format (ci16 is read as value / 32767, cf32 as UHD writes it) --
// |I| or |Q| at or above this is at full scale: the receiver clips
constexpr float CLIP_LEVEL = 0.99f;
// above this a sample is beyond any format's full scale: a scaling error
constexpr float OVER_RANGE_LEVEL = 1.01f;
// above this a finite sample is replaced like a NaN: the float FFTs would
// overflow to Inf a few stages later
constexpr float ABSURD_LEVEL = 1e15f;
// this many exact zeros in a row are a dead span (noise never does it: even
// ci16 noise of 1 LSB rms gives 0 + 0j in ~10 % of samples, so 64 in a row
// has a probability under 1e-60)
constexpr int64_t ZERO_RUN_MIN = 64;
// noise floor (per input sample) a receiver can show with full scale 1.0:
// below ci16's quantisation noise (-101 dBFS) by 40 dB, or 10 dB over full
// scale, the declared format or its scaling is wrong
constexpr double NOISE_FLOOR_MIN_DBFS = -140.0;
constexpr double NOISE_FLOOR_MAX_DBFS = 10.0;
// at least this many events, and this fraction of them rejected for their
// width, suggest a wrong sample rate (every pulse looks too short or long)
constexpr uint64_t WIDTH_SIGN_MIN_EVENTS = 5;
constexpr double WIDTH_SIGN_FRACTION = 0.9;

// RSSI at low SNR (set_rssi): the prior's lower end (E/N0 = 0 dB: no pulse
// below it is detected) and the gain of the time/frequency search on |S|^2
// (x the noise mean): z is maximised over the arrival time and the carrier,
// two parameters beyond the complex amplitude, and by Wilks' theorem each
// adds 1/2 to E[z] (2 z is the likelihood-ratio statistic; docs/detector.md
// "RSSI at low SNR": measured 0.97 at 16-20 dB, single pulses)
constexpr double RSSI_PRIOR_MIN_SNR = 1.0;
constexpr double RSSI_SEARCH_GAIN = 1.0;
// dB per neper of amplitude (20 / ln 10): a relative amplitude error e is e x this in dB
constexpr double DB_PER_NEPER_AMPLITUDE = 8.685889638065035;

// -- K-pulse fold (docs/detector.md, "K-pulse mode") --
// most pulses a fold may sum
constexpr int FOLD_MAX_PULSES = 16;
// share of false_alarms_per_hour given to the folds; the single-pulse test
// keeps the rest, so both together stay within the budget
constexpr double FOLD_BUDGET_SHARE = 0.5;
// the folds' false-alarm model (setup_fold): c and a fitted to the false
// folds counted on noise (docs/detector.md, "K-pulse mode")
constexpr double FOLD_FIELD_FACTOR = 0.8;
constexpr double FOLD_WINDOW_FACTOR = 0.41;
// a hop with more than this share of its cells above this level (x the noise
// mean; 13.5 % of them under noise alone, +-2 %) is broadband, an impulse or
// a click lifting the whole band by 1.5 dB or more, not a tag: it is not
// folded (a sum of K terms would turn even that into a detection)
constexpr double BROADBAND_CELL_LEVEL = 2.0;
constexpr double BROADBAND_FRACTION = 0.25;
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
// an anchored fold (the pulses before one emitted alone) is false with at
// most this probability per pulse emitted alone
constexpr double FOLD_ANCHOR_FALSE = 1e-3;



// zeroth-order modified Bessel function, for the Kaiser window
double bessel_i0(double x)
{
    double sum = 1.0, term = 1.0, q = x * x / 4.0;
    for (int k = 1; k < 64; k++) {
        term *= q / (double(k) * double(k));
        sum += term;
        if (term < 1e-12 * sum)
            break;
    }
    return sum;
}

// ln I0(x), without overflow for large x
double log_bessel_i0(double x)
{
    if (x < 20.0)
        return std::log(bessel_i0(x));
    // asymptotic series: I0(x) ~ e^x / sqrt(2 pi x) (1 + 1/(8x) + 9/(128x^2) + 225/(3072 x^3))
    const double r = 1.0 / x;
    return x - 0.5 * std::log(2.0 * PI * x) +
           std::log1p(r / 8.0 + 9.0 * r * r / 128.0 + 225.0 * r * r * r / 3072.0);
}

// 64-bit: an int here overflowed (and looped for ever) past 2^30
int64_t next_pow2(int64_t x)
{
    int64_t p = 1;
    while (p < x && p < (int64_t(1) << 62))
        p <<= 1;
    return p;
}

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

// ln P(Gamma(K, 1) > g): the sum of K exponential(1) cell powers (noise
// alone, each normalised by its mean) exceeding g
double log_gamma_sf(int K, double g)
{
    double term = 1.0, sum = 1.0;
    for (int i = 1; i < K; i++) {
        term *= g / double(i);
        sum += term;
    }
    return -g + std::log(sum);
}

} // namespace

// Rows (one per stage-2 hop, row r = window ending at channel sample
// N2 - 1 + r h2) of one tag channel's fold search, in rings:
//   s:  normalised cell powers |Y|^2 / floor (CW-masked cells 0), the newest term
//   d:  s dilated over +-dc cells (carrier drift)
//   d2: d dilated over +-w rows (jitter window), the K - 1 earlier terms
// Rows over invalid input, broadband hops and single events are excluded
// (zero). Row r is final (its exclusions known) LAG rows later.
struct pulse_detector_core::fold_state {
    int nc = 0;
    int64_t rs = 0, rd = 0, rl = 0, rx = 0;
    std::vector<float> s, d, d2;
    std::vector<uint8_t> excl;
    int64_t exclude_until = -1; // rows up to this are excluded when written
    int64_t cap_until = -1;     // rows up to this are capped when written
    int64_t rows = 0;           // rows written
    // the fold event in progress
    bool in_fold = false;
    int quiet = 0, event_rows = 0;
    double peak = 0.0;
    int64_t peak_n = 0;
    int peak_c = 0, peak_m = 0;

    float* srow(int64_t r) { return &s[size_t(r % rs) * nc]; }
    float* drow(int64_t r) { return &d[size_t(r % rd) * nc]; }
    float* d2row(int64_t r) { return &d2[size_t(r % rl) * nc]; }
    uint8_t& excluded(int64_t r) { return excl[size_t(r % rx)]; }
};

struct pulse_detector_core::tag_channel {
    int index;
    int64_t k0;      // big-FFT bin of the nominal carrier
    double delta_f;  // nominal carrier relative to the bin centre (Hz)
    std::vector<int> cell_bins; // stage-2 FFT bins inside the tolerance
    std::vector<int> cell_q;    // the same as signed bin numbers
    struct run { int small, big, len; };
    std::vector<run> gather;    // big-FFT bins of the slice as contiguous runs
    int run1_start = 0, run1_len = 0, run2_start = 0, run2_len = 0; // bins as runs

    // channel samples, global index base + i
    std::vector<gr_complex> buf;
    int64_t base = 0;
    int64_t next_hop_end; // global index (exclusive) of the next window end

    // noise floor: mean |Y|^2 of noise-only cells
    int64_t hops = 0;
    double ln_nf = 0.0;
    double nf = 0.0;
    bool nf_init = false;

    // CW mask: per-cell running median of |Y|^2
    std::vector<float> cell_median;
    std::vector<uint8_t> masked;
    std::vector<uint8_t> guarded; // masked, or within a masked cell's sidelobes
    bool any_masked = false;
    // each cell's own floor (normalise_cells)
    std::vector<float> slow_median; // running median (CELL_FLOOR_CLIMB_S)
    std::vector<float> inv_floor;   // 1 / the cell's floor
    bool slow_init = false;

    // current event
    bool in_event = false;
    int event_hops = 0;
    int quiet_hops = 0;
    double peak_gamma = 0.0;
    int64_t peak_end = 0; // window end (inclusive global index)
    int peak_cell = 0;
    int64_t event_start_row = 0;

    // pulses emitted (single or folded): centres in channel samples, so a
    // fold emits each pulse at most once and per tag in time order
    std::deque<double> emitted;
    double last_emitted = -1e300;
    std::unique_ptr<fold_state> fold; // K-pulse mode only

    int64_t count() const { return base + int64_t(buf.size()); }
    const gr_complex* at(int64_t g) const { return &buf[size_t(g - base)]; }
};

namespace {

uint32_t float_bits(float v)
{
    uint32_t u;
    std::memcpy(&u, &v, sizeof u);
    return u;
}

float bits_float(uint32_t u)
{
    float v;
    std::memcpy(&v, &u, sizeof v);
    return v;
}

// Tag band check shared by the constructor steps: each tag's band (carrier
// +- half_band) must lie inside the sampled band.
void check_config(const detector_config& cfg, double half_band)
{
    // errors name the parameter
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
                          "] (3600 x 1.5 B / e, B = 2 freq_tolerance + 1/pulse_width: more "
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

} // namespace

pulse_detector_core::pulse_detector_core(const detector_config& cfg) : d_cfg(cfg)
{
    // half-bandwidth a tag occupies: drift tolerance plus the pulse's main lobe
    const double half_band = cfg.freq_tolerance + 2.0 / cfg.pulse_width;
    check_config(cfg, half_band);
    d_fs = cfg.samp_rate;
    design_prototype(half_band);
    setup_matched_filter();
    setup_fold();
    for (size_t i = 0; i < cfg.tag_freqs.size(); i++)
        d_tags.push_back(setup_tag_channel(int(i)));
    // in K-pulse mode the folds take FOLD_BUDGET_SHARE of the false-alarm budget
    detector_config single = cfg;
    if (cfg.fold_pulses > 1)
        single.false_alarms_per_hour *= 1.0 - FOLD_BUDGET_SHARE;
    d_threshold_db = solve_threshold_db(single);
    d_threshold_lin = std::pow(10.0, d_threshold_db / 10.0);
}

// Stage 1: the decimation D, the Kaiser low-pass prototype (P taps), the FFT
// sizes of the overlap-save channeliser and the prototype's frequency
// response on the Nsmall bins each channel keeps.
void pulse_detector_core::design_prototype(double half_band)
{
    d_decim = 1;
    while (d_fs / (2.0 * d_decim) >= 4.0 * half_band)
        d_decim *= 2;
    d_fs_d = d_fs / d_decim;
    const double stop_edge = 0.5 * d_fs_d;
    const double trans = std::max(stop_edge - half_band, 0.05 * d_fs_d);
    const double beta = 0.1102 * (PROTOTYPE_ATTENUATION_DB - 8.7);
    int P = int(std::ceil((PROTOTYPE_ATTENUATION_DB - 8.0) / (2.285 * 2.0 * PI * trans / d_fs))) + 1;
    if (d_decim == 1)
        P = 1; // the whole band is the channel: no filtering needed
    if (P % 2 == 0)
        P++;
    d_P = P;
    // FFT size >= 8 P: 89 % of each transform is new samples (the overlap
    // costs the rest), and FFTW is as fast per point at 32k as at 16k
    // (measured 1.7 vs 2.5 ns per point here), so the cost per sample drops
    const int64_t n_fft =
        std::max({ next_pow2(8 * int64_t(P)), next_pow2(16 * int64_t(d_decim)), int64_t(1024) });
    if (n_fft > MAX_FFT_POINTS)
        bad_param("samp_rate", fmt_g(d_fs) + " samples/s with freq_tolerance " +
                                   fmt_g(d_cfg.freq_tolerance) + " Hz needs a " +
                                   std::to_string(n_fft) + "-point channeliser FFT (at most " +
                                   std::to_string(MAX_FFT_POINTS) +
                                   "): lower samp_rate or widen freq_tolerance");
    d_N = int(n_fft);
    d_nsmall = d_N / d_decim;
    d_L = ((d_N - P + 1) / d_decim) * d_decim;
    d_V = d_N - d_L;

    d_fwd = std::make_unique<gr::fft::fft_complex_fwd>(d_N);
    d_rev_small = std::make_unique<gr::fft::fft_complex_rev>(d_nsmall);

    // Kaiser-windowed sinc, cutoff midway through the transition band, unity DC gain
    std::vector<double> h(P);
    const double fc = (half_band + stop_edge) / 2.0 / d_fs; // cycles/sample
    double sum = 0.0;
    const double mid = (P - 1) / 2.0;
    for (int n = 0; n < P; n++) {
        double t = n - mid;
        double sinc = (t == 0.0) ? 2.0 * fc : std::sin(2.0 * PI * fc * t) / (PI * t);
        double r = (P > 1) ? (t / mid) : 0.0;
        double w = (P > 1) ? bessel_i0(beta * std::sqrt(std::max(0.0, 1.0 - r * r))) /
                                 bessel_i0(beta)
                           : 1.0;
        h[n] = sinc * w;
        sum += h[n];
    }
    gr_complex* fin = d_fwd->get_inbuf();
    std::fill(fin, fin + d_N, gr_complex(0, 0));
    for (int n = 0; n < P; n++)
        fin[n] = gr_complex(float(h[n] / sum), 0.0f);
    d_fwd->execute();
    const gr_complex* H = d_fwd->get_outbuf();
    d_weights.resize(d_nsmall);
    for (int k = -d_nsmall / 2; k < d_nsmall / 2; k++) {
        int big = (k + d_N) % d_N;
        int small = (k + d_nsmall) % d_nsmall;
        d_weights[small] = H[big] / float(d_N);
    }
    // start with V zeros of history so the first block yields output at sample 0
    std::fill(d_fwd->get_inbuf(), d_fwd->get_inbuf() + d_N, gr_complex(0, 0));
    d_fill = d_V;
    d_block_index = 0;
}

// Stage 2: window N2, zero-padded transform M2, hop, and the rates of the
// noise floor, CW mask and event logic (all in hops).
void pulse_detector_core::setup_matched_filter()
{
    d_N2 = int(std::lround(d_cfg.pulse_width * d_fs_d));
    if (d_N2 < 4)
        bad_param("pulse_width", "is too short for the channel rate");
    if (next_pow2(int64_t(2) * d_N2) > MAX_FFT_POINTS)
        bad_param("pulse_width", fmt_g(d_cfg.pulse_width) + " s at the channel rate " +
                                     fmt_g(d_fs_d) + " samples/s needs a matched-filter FFT of "
                                     "more than " + std::to_string(MAX_FFT_POINTS) + " points");
    d_M2 = int(next_pow2(int64_t(2) * d_N2));
    d_hop2 = std::max(1, d_N2 / 8);
    d_fft2 = std::make_unique<gr::fft::fft_complex_fwd>(d_M2);
    std::fill(d_fft2->get_inbuf(), d_fft2->get_inbuf() + d_M2, gr_complex(0, 0));
    const double hops_per_s = d_fs_d / d_hop2;
    d_noise_alpha = 1.0 / std::max(1.0, NOISE_TIME_CONSTANT_S * hops_per_s);
    d_warmup_hops = int(std::ceil(NOISE_WARMUP_S * hops_per_s));
    // median tracker step: CW_MASK_CLIMB_S to climb 40 dB (a CW switching on)
    d_cell_step = std::log(1e4) / (CW_MASK_CLIMB_S * hops_per_s);
    // a cell median this far above the noise median (ln 2 x the mean) is a carrier
    d_mask_factor = std::log(2.0) * std::pow(10.0, CW_MASK_DB / 10.0);
    // an event longer than (max_width_factor + 1) pulse widths is a carrier
    d_max_event_hops =
        int(std::ceil((d_cfg.max_width_factor + 1.0) * d_N2 / d_hop2)) + 2;
    d_scratch_pow.resize(d_M2);
    d_scratch_med.resize(d_M2);
    d_scratch_norm.resize(d_M2);
    d_floor_step = std::log(1e4) / (CELL_FLOOR_CLIMB_S * hops_per_s);
}

// One tag's slice of the big FFT (as contiguous runs of bins) and its
// stage-2 frequency cells within +-freq_tolerance of the carrier.
std::unique_ptr<pulse_detector_core::tag_channel>
pulse_detector_core::setup_tag_channel(int index) const
{
    auto ch = std::make_unique<tag_channel>();
    ch->index = index;
    double off = d_cfg.tag_freqs[index] - d_cfg.center_freq;
    ch->k0 = std::llround(off * d_N / d_fs);
    ch->delta_f = off - double(ch->k0) * d_fs / d_N;
    // slice bin k (-Nsmall/2 <= k < Nsmall/2) is big bin (k0 + k) mod N and
    // small bin k mod Nsmall; split where either index wraps
    for (int k = -d_nsmall / 2; k < d_nsmall / 2;) {
        int big = int(((ch->k0 + k) % d_N + d_N) % d_N);
        int small = (k + d_nsmall) % d_nsmall;
        int len = std::min({ d_nsmall / 2 - k, d_N - big, d_nsmall - small });
        ch->gather.push_back({ small, big, len });
        k += len;
    }
    const double df2 = d_fs_d / d_M2;
    int qlo = int(std::ceil((ch->delta_f - d_cfg.freq_tolerance) / df2));
    int qhi = int(std::floor((ch->delta_f + d_cfg.freq_tolerance) / df2));
    for (int q = qlo; q <= qhi; q++) {
        ch->cell_q.push_back(q);
        ch->cell_bins.push_back((q + d_M2) % d_M2);
    }
    if (ch->cell_q.empty()) // excluded by check_config's freq_tolerance bound
        bad_param("freq_tolerance", "leaves no frequency cell to search around tag " +
                                        std::to_string(index));
    // the cells in FFT-bin order are one run, or two when they wrap past 0
    ch->run1_start = ch->cell_bins.front();
    ch->run1_len = int(ch->cell_bins.size());
    for (size_t c = 1; c < ch->cell_bins.size(); c++) {
        if (ch->cell_bins[c] != ch->cell_bins[c - 1] + 1) {
            ch->run1_len = int(c);
            ch->run2_start = ch->cell_bins[c];
            ch->run2_len = int(ch->cell_bins.size() - c);
            break;
        }
    }
    ch->cell_median.assign(ch->cell_q.size(), 0.0f);
    ch->masked.assign(ch->cell_q.size(), 0);
    ch->guarded.assign(ch->cell_q.size(), 0);
    ch->slow_median.assign(ch->cell_q.size(), 0.0f);
    ch->inv_floor.assign(ch->cell_q.size(), 0.0f);
    ch->next_hop_end = d_N2;
    if (d_cfg.fold_pulses > 1) {
        auto f = std::make_unique<fold_state>();
        f->nc = int(ch->cell_q.size());
        f->rs = d_fold_lag + d_fold_w + 4;
        f->rd = 2 * d_fold_w + 2;
        f->rl = d_fold_rows;
        f->rx = d_fold_rows + d_fold_lag + 2 * d_fold_w + d_N2 / d_hop2 + 16;
        f->s.assign(size_t(f->rs) * f->nc, 0.0f);
        f->d.assign(size_t(f->rd) * f->nc, 0.0f);
        f->d2.assign(size_t(f->rl) * f->nc, 0.0f);
        f->excl.assign(size_t(f->rx), 1);
        ch->fold = std::move(f);
    }
    return ch;
}

// Threshold gamma (dB over the noise floor of |Y|^2): the configured one, or
// the solution of false_alarms_per_hour = c gamma B exp(-gamma) x 3600.
double pulse_detector_core::solve_threshold_db(const detector_config& cfg)
{
    if (cfg.threshold_db > 0.0)
        return cfg.threshold_db;
    // Under noise alone |Y|^2 / floor is exponential(1) in each cell. The
    // searched band has B = 2 tol + 1/T independent time-frequency cells
    // per second; the dense search grid (hop N2/8, zero padding >= 2x)
    // samples the chi-square field finely, so exceedances of gamma arrive
    // at about c gamma B exp(-gamma) per second, the up-crossing rate of a
    // smooth field. c = 1.5 covers the rates measured with
    // examples/bench_detector.py (1.0 at 3 MS/s, 1.44 at 250 kS/s).
    const double c = FALSE_ALARM_FIELD_FACTOR;
    const double B = 2.0 * cfg.freq_tolerance + 1.0 / cfg.pulse_width;
    const double target_per_s = cfg.false_alarms_per_hour / 3600.0;
    double gamma = 10.0;
    for (int it = 0; it < 50; it++)
        gamma = std::log(c * gamma * B / target_per_s);
    return 10.0 * std::log10(std::max(gamma, 1.0));
}

// K-pulse fold: the period hypotheses, the jitter window, the drift cells,
// the ring lengths and the threshold from the counted hypotheses
// (docs/detector.md, "K-pulse mode").
void pulse_detector_core::setup_fold()
{
    const int K = d_cfg.fold_pulses;
    if (K < 2)
        return;
    const double hop_dt = double(d_hop2) / d_fs_d;
    const double T = d_cfg.pulse_width;
    const double df2 = d_fs_d / d_M2;
    // period grid: step delta puts the oldest pulse within a hop of a
    // hypothesis; enough steps to cover +-fold_period_tolerance_s (few
    // hypotheses: each costs a sum over the cells at every hop)
    const double delta = 2.0 * hop_dt / double(K - 1);
    const int M = std::max(0, int(std::ceil(d_cfg.fold_period_tolerance_s / delta - 0.5)));
    // window of each earlier pulse: two pulses' jitter (2 j), the period
    // grid's residual (a hop) and the rounding to hops (half a hop)
    d_fold_w = int(std::ceil(2.0 * d_cfg.fold_jitter_s / hop_dt + 1.5 - 1e-9));
    // drift cells: +-dc cells cover +-fold_drift_hz with half a cell to spare
    d_fold_dc = std::max(0, int(std::ceil(d_cfg.fold_drift_hz / df2 - 0.5)));
    int64_t max_off = 0;
    d_fold_offsets.clear();
    for (int m = -M; m <= M; m++) {
        const double period = d_cfg.fold_period_s + m * delta;
        std::vector<int64_t> off(K);
        for (int k = 0; k < K; k++)
            off[k] = std::llround(double(k) * period / hop_dt);
        max_off = std::max(max_off, off[K - 1]);
        d_fold_offsets.push_back(off);
    }
    // rows a pulse spans in the sliding window, and the lag after which a
    // row's exclusions are known: the longest single event that is still a
    // pulse, its closing quiet, and that span either side
    d_fold_x = (d_N2 + d_hop2 - 1) / d_hop2;
    d_fold_lag = d_max_event_hops + d_N2 / (2 * d_hop2) + 1 + d_fold_x + 2;
    d_fold_rows = max_off + 2 * d_fold_w + 4;

    // hypotheses per second, counted as independent trials: the newest
    // pulse's time-frequency cells (B = 2 tol + 1/T per second, as for a
    // single pulse), the period hypotheses (the span of the oldest pulse's
    // position over them, in pulse widths) and for each earlier pulse the
    // arrival times within its window and the carriers within the drift
    // (spans in pulse widths and in 1/T)
    const double B = 2.0 * d_cfg.freq_tolerance + 1.0 / T;
    const double periods = 1.0 + 2.0 * M * (K - 1) * delta / T;
    const double span_t = 2.0 * d_fold_w * hop_dt / T;
    const double span_f = 2.0 * d_fold_dc * df2 * T;
    d_fold_span_t = span_t;
    d_fold_span_f = span_f;
    d_fold_trials = B * periods * std::pow((1.0 + span_t) * (1.0 + span_f), K - 1);
    // False folds per second on the dense search grid (docs/detector.md,
    // "K-pulse mode"): c gamma B periods prod_k (1 + a span x)(...) P(Gamma(K) > gamma)
    // with x = gamma / K, the level of one term when the sum reaches gamma;
    // for K = 1 it is the single-pulse model c gamma B exp(-gamma)
    auto log_rate = [&](double g) {
        const double x = g / K;
        return std::log(FOLD_FIELD_FACTOR * g * B * periods) +
               (K - 1) * (std::log1p(FOLD_WINDOW_FACTOR * span_t * x) +
                          std::log1p(FOLD_WINDOW_FACTOR * span_f * x)) +
               log_gamma_sf(K, g);
    };
    double target;
    if (d_cfg.threshold_db > 0.0) {
        // a fixed single-pulse threshold: the folds keep its false-alarm rate
        const double g1 = std::pow(10.0, d_cfg.threshold_db / 10.0);
        target = std::log(FALSE_ALARM_FIELD_FACTOR * g1 * B) - g1;
    } else {
        target = std::log(FOLD_BUDGET_SHARE * d_cfg.false_alarms_per_hour / 3600.0);
    }
    double lo = double(K), hi = 500.0; // the rate falls with gamma above K
    for (int it = 0; it < 200; it++) {
        const double mid = 0.5 * (lo + hi);
        (log_rate(mid) > target ? lo : hi) = mid;
    }
    d_fold_threshold_lin = 0.5 * (lo + hi);
    // a pulse emitted alone counts in folds like a weak one at the threshold
    d_fold_cap = d_fold_threshold_lin / K;
    // anchored fold (anchored_fold): the K - 1 terms before a pulse emitted
    // alone, the newest position and carrier known, false with probability
    // FOLD_ANCHOR_FALSE per such pulse
    auto log_p_anchor = [&](double g) {
        const double x = g / (K - 1);
        return std::log(periods) +
               (K - 1) * (std::log1p(FOLD_WINDOW_FACTOR * span_t * x) +
                          std::log1p(FOLD_WINDOW_FACTOR * span_f * x)) +
               log_gamma_sf(K - 1, g);
    };
    lo = double(K - 1);
    hi = 500.0;
    for (int it = 0; it < 200; it++) {
        const double mid = 0.5 * (lo + hi);
        (log_p_anchor(mid) > std::log(FOLD_ANCHOR_FALSE) ? lo : hi) = mid;
    }
    d_fold_anchor = 0.5 * (lo + hi);
    d_fold_threshold_db = 10.0 * std::log10(d_fold_threshold_lin);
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
             { "anchored_folds", d_anchored } };
}

pulse_detector_core::~pulse_detector_core() = default;

std::vector<double> pulse_detector_core::noise_floor_dbfs() const
{
    std::vector<double> out;
    for (auto& ch : d_tags)
        out.push_back(ch->nf_init ? 10.0 * std::log10(ch->nf * d_decim / d_N2) : NAN);
    return out;
}

void pulse_detector_core::process(const gr_complex* in, size_t n, std::vector<detection>& out)
{
    gr_complex* buf = d_fwd->get_inbuf();
    size_t used = 0;
    while (used < n) {
        size_t take = std::min(n - used, size_t(d_N - d_fill));
        std::memcpy(buf + d_fill, in + used, take * sizeof(gr_complex));
        // input index of inbuf[d_fill]: the block starts at b L - V
        screen_input(buf + d_fill, take, d_block_index * d_L - d_V + d_fill);
        d_fill += int(take);
        used += take;
        if (d_fill == d_N) {
            run_block(out);
            buf = d_fwd->get_inbuf();
            std::memmove(buf, buf + d_L, size_t(d_V) * sizeof(gr_complex));
            d_fill = d_V;
            d_block_index++;
        }
    }
}

void pulse_detector_core::run_block(std::vector<detection>& out)
{
    d_fwd->execute(); // out-of-place: the input (history) is preserved
    const gr_complex* X = d_fwd->get_outbuf();
    const int64_t block_start = d_block_index * d_L - d_V; // input index of inbuf[0]
    const int first = d_V / d_decim;
    const int nout = d_L / d_decim;
    gr_complex* sin = d_rev_small->get_inbuf();
    for (auto& chp : d_tags) {
        tag_channel& ch = *chp;
        // gather the Nsmall bins around k0, weighted by the prototype: bins
        // k0 .. k0 + Nsmall/2 - 1 go to 0 .. Nsmall/2 - 1, bins k0 - Nsmall/2 ..
        // k0 - 1 to Nsmall/2 .. Nsmall - 1 (each run contiguous in X, see
        // gather_runs), so the multiply is vectorised
        for (const auto& r : ch.gather)
            volk_32fc_x2_multiply_32fc(sin + r.small, X + r.big, d_weights.data() + r.small, r.len);
        d_rev_small->execute();
        const gr_complex* z = d_rev_small->get_outbuf();
        // overlap-save output is relative to the block start: rotate back to
        // the global downconversion phase exp(-j 2 pi k0 n / N)
        int64_t ph = ((ch.k0 % d_N) * (((block_start % d_N) + d_N) % d_N)) % d_N;
        double ang = -2.0 * PI * double(ph) / d_N;
        gr_complex rot(float(std::cos(ang)), float(std::sin(ang)));
        size_t old = ch.buf.size();
        ch.buf.resize(old + nout);
        volk_32fc_s32fc_multiply_32fc(&ch.buf[old], z + first, rot, nout);
        while (ch.count() >= ch.next_hop_end) {
            stage2_hop(ch, out);
            ch.next_hop_end += d_hop2;
        }
        // keep enough history for refinement and width estimation
        // (in K-pulse mode also the K periods a fold measures its pulses in)
        int64_t keep = int64_t((3.0 + 2.0 * d_cfg.max_width_factor) * d_N2) + 4 * d_hop2 + nout;
        if (ch.fold)
            keep += (d_fold_rows + d_fold_lag + 2 * d_fold_w + 16) * int64_t(d_hop2);
        if (int64_t(ch.buf.size()) > 2 * keep) {
            int64_t drop = int64_t(ch.buf.size()) - keep;
            ch.buf.erase(ch.buf.begin(), ch.buf.begin() + drop);
            ch.base += drop;
        }
    }
    // every channel shares the hop grid and the buffer: forget invalid ranges
    // that end before the oldest buffered channel sample
    const int64_t oldest = d_tags.front()->base;
    while (!d_invalid.empty() && d_invalid.front().second < oldest)
        d_invalid.pop_front();
}

void pulse_detector_core::stage2_hop(tag_channel& ch, std::vector<detection>& out)
{
    const int64_t end = ch.next_hop_end - 1; // inclusive window end
    const int64_t row = row_of(end);
    if (!d_invalid.empty() && window_invalid(end)) {
        skip_invalid_hop(ch, out);
        if (ch.fold)
            fold_row(ch, row, nullptr, out);
        return;
    }
    const float* pw = cell_powers(ch, end);
    ch.hops++;
    update_noise_floor(ch, pw);
    if (!detection_started(ch)) {
        if (ch.fold)
            fold_row(ch, row, nullptr, out);
        return;
    }
    const float* pn = normalise_cells(ch, pw, row);
    const int best_c = update_cw_mask(ch, pw, pn);
    const double best = (best_c >= 0) ? double(pn[best_c]) : 0.0;
    // (both may recompute cell powers into the scratch pw points to: the
    // fold row takes its cells first)
    if (ch.fold)
        fold_row(ch, row, pn, out);
    advance_event(ch, end, best_c, best, out);
}

// Each cell over its own floor: the noise mean, or the cell's slow running
// median (/ ln 2) when that is higher by more than CELL_FLOOR_MARGIN. Weak
// persistent energy below the CW mask (a weak carrier, a strong one's
// sidelobes) then raises no detections, alone or summed over K periods; a
// pulse train at a few % duty does not move a median. The median moves
// FLOOR_EVERY hops at a time (it climbs 40 dB in CELL_FLOOR_CLIMB_S).
const float* pulse_detector_core::normalise_cells(tag_channel& ch, const float* pw, int64_t row)
{
    const int nc = int(ch.cell_bins.size());
    float* sm = ch.slow_median.data();
    float* inv = ch.inv_floor.data();
    if (!ch.slow_init || row % CELL_FLOOR_EVERY == 0) {
        const float floor_median = float(ch.nf * std::log(2.0));
        if (!ch.slow_init) {
            std::fill(sm, sm + nc, floor_median);
            ch.slow_init = true;
        }
        const float up = float(std::exp(CELL_FLOOR_EVERY * d_floor_step));
        const float down = 1.0f / up;
        const float ln2 = float(std::log(2.0));
        const float margin = float(1.0 / CELL_FLOOR_MARGIN);
        for (int c = 0; c < nc; c++) {
            sm[c] *= (pw[c] > sm[c]) ? up : down;
            inv[c] = ln2 / std::max(sm[c] * margin, floor_median);
        }
    }
    float* pn = d_scratch_norm.data();
    volk_32f_x2_multiply_32f(pn, pw, inv, unsigned(nc));
    return pn;
}

// |Y|^2 of the in-band cells of the window ending at `end` (inclusive), in
// cell order, in d_scratch_pow.
const float* pulse_detector_core::cell_powers(const tag_channel& ch, int64_t end)
{
    gr_complex* in2 = d_fft2->get_inbuf();
    // the zero padding [N2, M2) was written once: the out-of-place plan
    // leaves its input alone
    std::memcpy(in2, ch.at(end - d_N2 + 1), size_t(d_N2) * sizeof(gr_complex));
    d_fft2->execute();
    // at most two contiguous runs of bins
    float* pw = d_scratch_pow.data();
    const gr_complex* Y = d_fft2->get_outbuf();
    volk_32fc_magnitude_squared_32f(pw, Y + ch.run1_start, ch.run1_len);
    if (ch.run2_len)
        volk_32fc_magnitude_squared_32f(pw + ch.run1_len, Y + ch.run2_start, ch.run2_len);
    return pw;
}

// Noise floor: median over every other cell (adjacent zero-padded cells are
// correlated); the median of an exponential is ln 2 x its mean. A running
// mean during the warm-up, then a log-domain EMA with a clamped step.
void pulse_detector_core::update_noise_floor(tag_channel& ch, const float* pw)
{
    // after the warm-up the floor is updated every NOISE_EVERY hops (it moves
    // on a 1 s time constant; the median is the costliest step of a hop)
    if (!(ch.hops <= d_warmup_hops || ch.hops % NOISE_EVERY == 0))
        return;
    const size_t nc = ch.cell_bins.size();
    size_t nm = 0;
    for (size_t c = 0; c < nc; c += 2)
        d_scratch_med[nm++] = pw[c];
    std::nth_element(d_scratch_med.begin(), d_scratch_med.begin() + nm / 2,
                     d_scratch_med.begin() + nm);
    double med = std::max(double(d_scratch_med[nm / 2]), 1e-30);
    double ln_mean = std::log(med / std::log(2.0));
    if (!ch.nf_init) {
        ch.ln_nf = ln_mean;
        ch.nf_init = true;
    } else if (ch.hops <= d_warmup_hops) {
        ch.ln_nf += (ln_mean - ch.ln_nf) / double(ch.hops); // running mean
    } else {
        // clamped step: a burst of strong pulses or a wideband click cannot
        // drag the floor, slow gain changes are followed within ~1 s
        double step = std::clamp(ln_mean - ch.ln_nf, -NOISE_MAX_STEP, NOISE_MAX_STEP);
        ch.ln_nf += NOISE_EVERY * d_noise_alpha * step;
    }
    ch.nf = std::exp(ch.ln_nf);
}

// Detections start once the running mean rests on 16 hops (about 0.1 dB of
// spread); the floor keeps averaging until the end of the warm-up. At that
// hop the CW mask's cell medians start from the noise median.
bool pulse_detector_core::detection_started(tag_channel& ch) const
{
    const int64_t first_detect_hop = std::min<int64_t>(16, d_warmup_hops);
    if (ch.hops < first_detect_hop)
        return false;
    if (ch.hops == first_detect_hop) {
        for (auto& m : ch.cell_median)
            m = float(ch.nf * std::log(2.0));
        return false;
    }
    return true;
}

// CW mask: per-cell running median (sign-step tracker in the log domain);
// returns the strongest cell that is neither masked nor within two cells of
// a masked one (-1 if there is none).
int pulse_detector_core::update_cw_mask(tag_channel& ch, const float* pw, const float* pn)
{
    const size_t nc = ch.cell_bins.size();
    const float up = float(std::exp(d_cell_step)), down = float(std::exp(-d_cell_step));
    const float mask_level = float(ch.nf * d_mask_factor);
    float* cm = ch.cell_median.data();
    int n_masked = 0;
    for (size_t c = 0; c < nc; c++) {
        cm[c] *= (pw[c] > cm[c]) ? up : down;
        n_masked += cm[c] > mask_level;
    }
    ch.any_masked = n_masked > 0;
    if (n_masked == 0) {
        uint32_t idx = 0;
        volk_32f_index_max_32u(&idx, pn, uint32_t(nc));
        return int(idx);
    }
    // continuous carriers present: skip masked cells and their sidelobes: a
    // carrier L times the noise mean has sidelobes over the noise out to
    // about sqrt(L) / pi bins (2 cells a bin), at least 2 cells of guard
    double best = 0.0;
    int best_c = -1;
    for (size_t c = 0; c < nc; c++)
        ch.masked[c] = cm[c] > mask_level;
    std::fill(ch.guarded.begin(), ch.guarded.end(), 0);
    const double inv_med = 1.0 / (ch.nf * std::log(2.0));
    for (int c = 0; c < int(nc); c++) {
        if (!ch.masked[c])
            continue;
        const int g = std::max(2, int(std::ceil(SIDELOBE_CELLS * std::sqrt(std::max(cm[c] * inv_med, 1.0)))));
        std::fill(ch.guarded.begin() + std::max(0, c - g),
                  ch.guarded.begin() + std::min(int(nc), c + g + 1), 1);
    }
    for (size_t c = 0; c < nc; c++) {
        const bool m = ch.guarded[c];
        if (!m && pn[c] > best) {
            best = pn[c];
            best_c = int(c);
        }
    }
    return best_c;
}

// Events: consecutive hops with the best cell above threshold; the event ends
// after half a pulse width of quiet and is then measured (finish_event) or,
// when it lasted too long for a pulse, rejected as a carrier.
void pulse_detector_core::advance_event(tag_channel& ch,
                                        int64_t end,
                                        int best_c,
                                        double gamma,
                                        std::vector<detection>& out)
{
    const int64_t row = row_of(end);
    if (best_c >= 0 && gamma >= d_threshold_lin) {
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
            ch.peak_end = end;
            ch.peak_cell = best_c;
        }
        // a carrier in progress: its rows are not folded (K-pulse mode)
        if (ch.fold && ch.event_hops > d_max_event_hops)
            exclude_rows(ch, ch.event_start_row - d_fold_x, row + d_fold_x, ROW_EXCLUDED);
    } else if (ch.in_event) {
        // near the threshold the statistic can dip below it inside one pulse:
        // close the event only after half a pulse width of quiet, so each
        // pulse gives one detection
        if (++ch.quiet_hops > d_N2 / (2 * d_hop2)) {
            // K-pulse mode: what the single-pulse test rejected (a carrier,
            // a click of the wrong width) is not folded; a pulse it emitted
            // counts in folds at most as much as a weak one (FOLD_CAP_SHARE)
            const int64_t first = ch.event_start_row - d_fold_x;
            const int64_t last = row - ch.quiet_hops + d_fold_x;
            ch.in_event = false;
            ch.quiet_hops = 0;
            bool accepted = false;
            if (ch.event_hops > d_max_event_hops)
                d_rejected_long++; // a carrier that stayed on: not a pulse
            else
                accepted = finish_event(ch, out);
            exclude_rows(ch, first, last, accepted ? ROW_CAPPED : ROW_EXCLUDED);
        }
    }
}

// Screen n input samples (input index first ...) in place, in the FFT's input
// buffer: count each defect class; replace NaN/Inf/absurd samples by zero and
// mark them, and runs of zeros, as invalid spans.
void pulse_detector_core::screen_input(gr_complex* x, size_t n, int64_t first)
{
    const float* f = reinterpret_cast<const float*>(x);
    // one branch-free pass, vectorised by the compiler: |v| of a float orders
    // as its IEEE bits with the sign cleared (NaN and Inf above every finite
    // value), and the larger of |I| and |Q| classifies a sample
    constexpr uint32_t INF_BITS = 0x7f800000u;
    const uint32_t absurd_bits = float_bits(ABSURD_LEVEL);
    const uint32_t over_bits = float_bits(OVER_RANGE_LEVEL);
    const uint32_t clip_bits = float_bits(CLIP_LEVEL);
    uint32_t n_nonfinite = 0, n_bad = 0, n_over = 0, n_clip = 0, n_zero = 0, mx = 0;
    for (size_t i = 0; i < n; i++) {
        uint32_t a, b;
        std::memcpy(&a, f + 2 * i, sizeof a);
        std::memcpy(&b, f + 2 * i + 1, sizeof b);
        a &= 0x7fffffffu;
        b &= 0x7fffffffu;
        const uint32_t m = std::max(a, b);
        n_nonfinite += m >= INF_BITS;
        n_bad += m > absurd_bits; // NaN, Inf or absurd: replaced below
        n_over += m > over_bits;
        n_clip += m >= clip_bits;
        n_zero += m == 0;
        mx = std::max(mx, m & (0u - uint32_t(m < INF_BITS))); // largest finite
    }
    d_samples_in += n;
    d_nonfinite += n_nonfinite;
    d_over_range += n_over - n_nonfinite;
    d_clipped += n_clip - n_over;
    d_max_abs = std::max(d_max_abs, bits_float(mx));
    if (n_bad == 0 && n_zero == 0) {
        if (d_zero_run)
            end_zero_run(first);
        return;
    }
    if (n_bad == 0 && n_zero == n) {
        if (d_zero_run == 0)
            d_zero_run_start = first;
        d_zero_run += int64_t(n);
    } else {
        for (size_t i = 0; i < n; i++) {
            const float ar = std::fabs(f[2 * i]), ai = std::fabs(f[2 * i + 1]);
            const int64_t g = first + int64_t(i);
            if (!(ar <= ABSURD_LEVEL && ai <= ABSURD_LEVEL)) { // NaN, Inf or absurd
                x[i] = gr_complex(0.0f, 0.0f);
                if (d_zero_run)
                    end_zero_run(g);
                mark_invalid_input(g, g + 1);
            } else if (ar == 0.0f && ai == 0.0f) {
                if (d_zero_run++ == 0)
                    d_zero_run_start = g;
            } else if (d_zero_run) {
                end_zero_run(g);
            }
        }
    }
    // a run still open: what it covers so far is invalid (the block runs next)
    if (d_zero_run >= ZERO_RUN_MIN)
        mark_invalid_input(d_zero_run_start, first + int64_t(n));
}

// The current run of zeros ended before input index `end`.
void pulse_detector_core::end_zero_run(int64_t end)
{
    if (d_zero_run >= ZERO_RUN_MIN) {
        d_zero_samples += uint64_t(d_zero_run);
        d_zero_spans++;
        mark_invalid_input(d_zero_run_start, end);
    }
    d_zero_run = 0;
}

// Input samples [begin, end) are invalid: channel sample g is the prototype's
// output at input g D, made of inputs g D - P + 1 .. g D, so the channel
// samples ceil(begin / D) .. (end - 1 + P - 1) / D are affected.
void pulse_detector_core::mark_invalid_input(int64_t begin, int64_t end)
{
    const int64_t g0 = (std::max<int64_t>(begin, 0) + d_decim - 1) / d_decim;
    const int64_t g1 = (end - 1 + d_P - 1) / d_decim;
    if (!d_invalid.empty() && g0 <= d_invalid.back().second + 1)
        d_invalid.back().second = std::max(d_invalid.back().second, g1);
    else
        d_invalid.emplace_back(g0, g1);
}

// Does the window of channel samples [end - N2 + 1, end] touch an invalid range?
bool pulse_detector_core::window_invalid(int64_t end) const
{
    return touches_invalid(end - d_N2 + 1, end);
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
    const int64_t first = ch.event_start_row - d_fold_x;
    ch.in_event = false;
    ch.quiet_hops = 0;
    bool accepted = false;
    if (ch.event_hops > d_max_event_hops)
        d_rejected_long++;
    else
        accepted = finish_event(ch, out);
    exclude_rows(ch, first, row_of(ch.next_hop_end - 1) + d_fold_x,
                 accepted ? ROW_CAPPED : ROW_EXCLUDED);
}

// Does any invalid channel sample lie in [lo, hi]?
bool pulse_detector_core::touches_invalid(int64_t lo, int64_t hi) const
{
    // ranges are sorted and disjoint: the last one starting at or before hi decides
    for (auto r = d_invalid.rbegin(); r != d_invalid.rend(); ++r) {
        if (r->first <= hi)
            return r->second >= lo;
    }
    return false;
}

uint64_t pulse_detector_core::zero_samples() const
{
    return d_zero_samples + (d_zero_run >= ZERO_RUN_MIN ? uint64_t(d_zero_run) : 0);
}

uint64_t pulse_detector_core::zero_spans() const
{
    return d_zero_spans + (d_zero_run >= ZERO_RUN_MIN ? 1 : 0);
}

uint64_t pulse_detector_core::skipped_samples() const
{
    return d_skipped_hops * uint64_t(d_hop2) * uint64_t(d_decim);
}

std::map<std::string, uint64_t> pulse_detector_core::defect_counts() const
{
    uint64_t implausible = 0;
    for (double nf : noise_floor_dbfs())
        implausible += std::isfinite(nf) &&
                       (nf < NOISE_FLOOR_MIN_DBFS || nf > NOISE_FLOOR_MAX_DBFS);
    return { { "samples", d_samples_in },
             { "nonfinite_samples", d_nonfinite },
             { "clipped_samples", d_clipped },
             { "over_range_samples", d_over_range },
             { "zero_samples", zero_samples() },
             { "zero_spans", zero_spans() },
             { "skipped_samples", skipped_samples() },
             { "events_dropped_invalid", d_dropped_invalid },
             { "rejected_width", d_rejected_width },
             { "rejected_long", d_rejected_long },
             { "rejected_broadband", d_rejected_broadband },
             { "implausible_noise_floor_channels", implausible } };
}

std::vector<std::string> pulse_detector_core::defects() const
{
    std::vector<std::string> out;
    auto seconds = [this](uint64_t n) { return double(n) / d_fs; };
    // a share of the input, as "0.42 %" (or "< 0.001 %")
    auto percent = [this](uint64_t n) {
        const double p = d_samples_in ? 100.0 * double(n) / double(d_samples_in) : 0.0;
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
    if (d_nonfinite) {
        s << d_nonfinite << " non-finite (NaN/Inf) IQ samples ("
          << percent(d_nonfinite) << ") replaced by zero";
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
    if (d_clipped) {
        s << d_clipped << " IQ samples (" << percent(d_clipped)
          << ") at full scale (|I| or |Q| >= " << CLIP_LEVEL
          << "): the receiver clips; lower its gain (RSSI of strong pulses is too low)";
        flush();
    }
    if (d_over_range) {
        s << d_over_range << " IQ samples (" << percent(d_over_range)
          << ") beyond full scale 1.0 (largest |I| or |Q| " << d_max_abs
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
    } else if (!any_floor && d_samples_in >= uint64_t(d_N2) * d_decim + uint64_t(d_N)) {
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
          << ratio * d_fs << " samples/s";
        flush();
    }
    return out;
}

double pulse_detector_core::window_power(const tag_channel& ch,
                                         int64_t end,
                                         double f,
                                         gr_complex* sum_out) const
{
    const gr_complex* c = ch.at(end - d_N2 + 1);
    std::complex<double> acc(0, 0);
    std::complex<double> w(1, 0);
    const double ang = -2.0 * PI * f / d_fs_d;
    const std::complex<double> step(std::cos(ang), std::sin(ang));
    for (int i = 0; i < d_N2; i++) {
        acc += std::complex<double>(c[i].real(), c[i].imag()) * w;
        w *= step;
    }
    if (sum_out)
        *sum_out = gr_complex(float(acc.real()), float(acc.imag()));
    return std::norm(acc);
}

bool pulse_detector_core::finish_event(tag_channel& ch, std::vector<detection>& out)
{
    if (broadband_peak(ch, ch.peak_end)) {
        d_rejected_broadband++;
        return false;
    }
    detection det;
    if (!measure_pulse(ch, ch.peak_end, ch.peak_cell, d_N2 / 2, true, det))
        return false;
    // K-pulse mode: the weak pulses before it, found by a fold anchored on
    // it, leave first (per tag in time order)
    if (ch.fold)
        anchored_fold(ch, row_of(ch.peak_end), ch.peak_cell, out);
    record_emitted(ch, det);
    out.push_back(det);
    d_accepted++;
    return true;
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
    const size_t nc = ch.cell_bins.size();
    std::copy(pw, pw + nc, d_scratch_med.begin());
    const float peak = *std::max_element(pw, pw + nc);
    std::nth_element(d_scratch_med.begin(), d_scratch_med.begin() + nc / 2,
                     d_scratch_med.begin() + nc);
    const double median = d_scratch_med[nc / 2];
    return median / std::log(2.0) > BROADBAND_MEDIAN_LEVEL * ch.nf &&
           median > BROADBAND_FLATNESS * peak;
}

// Measure a pulse whose matched filter peaks near window end `peak_end` in
// cell `peak_cell`: time (exhaustive search over +-search_half channel
// samples, then a parabola), carrier (parabola over the cells either side),
// amplitude, width; false when it touches invalid input or its width is
// outside the allowed range. `single`: a single-pulse event (its width
// rejections are the defect counters'; a pulse of the wrong width is centred
// between its edges), else a fold's constituent.
bool pulse_detector_core::measure_pulse(const tag_channel& ch,
                                        int64_t peak_end,
                                        int peak_cell,
                                        int64_t search_half,
                                        bool single,
                                        detection& det)
{
    const double df2 = d_fs_d / d_M2;
    double f0 = ch.cell_q[peak_cell] * df2;

    // 1. time: integer search at the coarse frequency around the coarse peak
    // (at low SNR the best hop can be a few hops off the true alignment),
    // parabolic vertex below
    int64_t lo = std::max(peak_end - search_half, ch.base + d_N2 - 1);
    int64_t hi = std::min(peak_end + search_half, ch.count() - 1);
    if (hi < lo)
        return false;
    int64_t best_e = std::clamp(peak_end, lo, hi);
    double best_p = -1.0;
    for (int64_t e = lo; e <= hi; e++) {
        double p = window_power(ch, e, f0, nullptr);
        if (p > best_p) {
            best_p = p;
            best_e = e;
        }
    }
    // 2. frequency: parabola through log power at f0 - df2, f0, f0 + df2
    double pm = window_power(ch, best_e, f0 - df2, nullptr);
    double pp = window_power(ch, best_e, f0 + df2, nullptr);
    double lm = std::log(pm + 1e-30), l0 = std::log(best_p + 1e-30), lp = std::log(pp + 1e-30);
    double den = lm - 2.0 * l0 + lp;
    double fshift = (den < 0.0) ? std::clamp(0.5 * (lm - lp) / den, -1.0, 1.0) : 0.0;
    double fhat = f0 + fshift * df2;
    // refine time once more at the refined frequency
    double a = (best_e > lo) ? std::sqrt(window_power(ch, best_e - 1, fhat, nullptr)) : 0.0;
    gr_complex S;
    double pc = window_power(ch, best_e, fhat, &S);
    double b = std::sqrt(pc);
    double cc = (best_e < hi) ? std::sqrt(window_power(ch, best_e + 1, fhat, nullptr)) : 0.0;
    double tden = a - 2.0 * b + cc;
    double tshift = (tden < 0.0 && a > 0.0 && cc > 0.0)
                        ? std::clamp(0.5 * (a - cc) / tden, -0.5, 0.5)
                        : 0.0;

    const double nf = ch.nf;
    const double amp = std::sqrt(pc) / d_N2;

    // 3. width: maximum-likelihood edges of a rectangle of amplitude amp in the
    // in-phase component after removing carrier and phase (max-sum segment of
    // r - amp/2, Kadane)
    const int64_t start = best_e - d_N2 + 1;
    const int64_t half_span = int64_t((0.5 * d_cfg.max_width_factor + 0.75) * d_N2) + d_hop2;
    const int64_t centre = best_e - (d_N2 - 1) / 2;
    int64_t s0 = std::max(centre - half_span, ch.base);
    int64_t s1 = std::min(centre + half_span, ch.count() - 1);
    std::complex<double> unit =
        (pc > 0.0) ? std::complex<double>(S.real(), S.imag()) / std::sqrt(pc)
                   : std::complex<double>(1, 0);
    double best_sum = -1e300, run = 0.0;
    int64_t run_start = s0, seg_lo = centre, seg_hi = centre;
    for (int64_t g = s0; g <= s1; g++) {
        double ph = -2.0 * PI * fhat * double(g - start) / d_fs_d;
        std::complex<double> rot = std::conj(unit) * std::complex<double>(std::cos(ph), std::sin(ph));
        const gr_complex& v = *ch.at(g);
        double r = (std::complex<double>(v.real(), v.imag()) * rot).real() - 0.5 * amp;
        if (run <= 0.0) {
            run = r;
            run_start = g;
        } else {
            run += r;
        }
        if (run > best_sum) {
            best_sum = run;
            seg_lo = run_start;
            seg_hi = g;
        }
    }
    // a pulse (or the window that measured it) within a hop of invalid input
    // is cut or corrupted there: dropped, never reported with a wrong RSSI
    if (!d_invalid.empty() && touches_invalid(std::min(seg_lo, best_e - d_N2 + 1) - d_hop2,
                                              std::max(seg_hi, best_e) + d_hop2)) {
        d_dropped_invalid++;
        return false;
    }
    const double width = double(seg_hi - seg_lo + 1) / d_fs_d;
    const double T = d_cfg.pulse_width;
    // (a fold's constituent is rejected when shorter than min_width_factor T
    // (a switching transient) or longer than a carrier event, (max_width_factor
    // + 1) T: the width of a weak pulse is noisy, and seldom that short)
    if (!single && (width < d_cfg.min_width_factor * T ||
                    width > (d_cfg.max_width_factor + 1.0) * T)) {
        d_fold_width++;
        return false;
    }
    if (single && (width < d_cfg.min_width_factor * T || width > d_cfg.max_width_factor * T)) {
        d_rejected_width++;
        d_rejected_log_width += std::log(std::max(width, 1e-9) / T);
        return false;
    }

    // pulse centre: the matched-filter peak, unless the pulse is clearly
    // longer/shorter than the template (flat-topped response): then the
    // middle of the estimated edges (not for a fold's weak constituents,
    // whose width estimate is mostly noise)
    double centre_d = double(best_e) + tshift - 0.5 * (d_N2 - 1);
    if (single && std::fabs(width - T) > 0.3 * T)
        centre_d = 0.5 * double(seg_lo + seg_hi);

    det = detection();
    det.tag = ch.index;
    det.freq_hz = d_cfg.center_freq + double(ch.k0) * d_fs / d_N + fhat;
    // channel sample m is the prototype's output at input sample m D, which is
    // delayed by (P - 1) / 2 input samples
    det.center_sample = centre_d * d_decim - 0.5 * (d_P - 1);
    set_rssi(det, pc, nf);
    det.noise_dbfs = 10.0 * std::log10(nf * d_decim / d_N2);
    det.width_s = width;
    return true;
}

// RSSI and SNR of a pulse from the matched filter's |S|^2 = pc at its peak
// and the noise mean nf of |S|^2 (docs/detector.md, step 6, "RSSI at low
// SNR"). z = pc / nf given rho = E/N0 is Rician: p(z | rho) = exp(-(z + rho))
// I0(2 sqrt(z rho)), i.e. E[z] = 1 + rho (the noise bias that power
// subtraction removes) and var z = 1 + 2 rho. The RSSI is the posterior mean
// of 10 log10 rho under a log-uniform prior on rho >= RSSI_PRIOR_MIN_SNR
// (the scale-free prior of a tag seen from any distance), the search's own
// gain RSSI_SEARCH_GAIN taken off z first; rssi_sigma_db is the posterior
// standard deviation. At high SNR both tend to 10 log10(z - 1) and the
// Cramer-Rao 8.69 / sqrt(2 rho); near the threshold they correct the upward
// bias of noise-lucky detections and report their spread.
void pulse_detector_core::set_rssi(detection& det, double pc, double nf) const
{
    const double z = pc / nf;
    det.snr_db = 10.0 * std::log10(std::max(z - 1.0, 1e-3));
    const double ze = std::max(z - RSSI_SEARCH_GAIN, 1e-3);
    double mean_db, sd_db;
    if (ze > 2000.0) {
        // (the posterior is a narrow Gaussian: its moments in closed form)
        const double rho = ze - 1.0;
        mean_db = 10.0 * std::log10(rho);
        sd_db = DB_PER_NEPER_AMPLITUDE / std::sqrt(2.0 * rho) * std::sqrt(1.0 + 0.5 / rho);
    } else {
        // posterior on a grid in ln rho (the prior is flat there)
        constexpr int N = 256;
        const double l0 = std::log(RSSI_PRIOR_MIN_SNR);
        const double l1 = std::log(std::max(4.0 * ze + 40.0, 2.0 * RSSI_PRIOR_MIN_SNR));
        double wmax = -1e300;
        double ll[N];
        for (int i = 0; i < N; i++) {
            const double rho = std::exp(l0 + (l1 - l0) * i / (N - 1));
            ll[i] = -(ze + rho) + log_bessel_i0(2.0 * std::sqrt(ze * rho));
            wmax = std::max(wmax, ll[i]);
        }
        double sw = 0.0, s1 = 0.0, s2 = 0.0;
        for (int i = 0; i < N; i++) {
            const double w = std::exp(ll[i] - wmax);
            const double db = 10.0 / std::log(10.0) * (l0 + (l1 - l0) * i / (N - 1));
            sw += w;
            s1 += w * db;
            s2 += w * db * db;
        }
        mean_db = s1 / sw;
        sd_db = std::sqrt(std::max(s2 / sw - mean_db * mean_db, 0.0));
    }
    // rho = |A|^2 N2^2 / nf
    det.rssi_dbfs = mean_db + 10.0 * std::log10(nf / (double(d_N2) * d_N2));
    det.rssi_sigma_db = sd_db;
    // (a single pulse at its own position: noise reaches z there with e^-z;
    // a fold's constituent replaces it with its search's, emit_constituents)
    det.noise_p = std::exp(-z);
}

// A pulse was emitted: remember its centre (channel samples) so that folds
// emit it at most once and a tag's pulses leave in time order
void pulse_detector_core::record_emitted(tag_channel& ch, const detection& det)
{
    const double c = (det.center_sample + 0.5 * (d_P - 1)) / d_decim;
    ch.emitted.push_back(c);
    ch.last_emitted = std::max(ch.last_emitted, c);
    const double span = (d_fold_rows + d_fold_lag + 4 * d_fold_w + 8) * double(d_hop2) + 4.0 * d_N2;
    while (!ch.emitted.empty() && ch.emitted.front() < ch.last_emitted - span)
        ch.emitted.pop_front();
}

// -- K-pulse fold (docs/detector.md, "K-pulse mode") --

// Rows first..last of a channel are excluded from folds (ROW_EXCLUDED) or
// capped (ROW_CAPPED, a pulse the single-pulse test emitted): rows written
// already are flagged (they are not final before LAG rows), later ones when
// they are written. Exclusion wins over a cap.
void pulse_detector_core::exclude_rows(tag_channel& ch, int64_t first, int64_t last, uint8_t mark)
{
    if (!ch.fold)
        return;
    fold_state& f = *ch.fold;
    first = std::max<int64_t>({ first, 0, f.rows - f.rx + 1 });
    for (int64_t r = first; r <= std::min(last, f.rows - 1); r++)
        f.excluded(r) = std::max(f.excluded(r), mark);
    if (last >= f.rows) {
        if (mark == ROW_EXCLUDED)
            f.exclude_until = std::max(f.exclude_until, last);
        else
            f.cap_until = std::max(f.cap_until, last);
    }
}

// Write row `row` (pn: its cell powers over their floors, nullptr when the
// hop was skipped or detection has not started), then advance the rows that became final: the
// drift dilation LAG rows back, the window dilation w rows before that, and
// the fold test with that row as the newest pulse.
void pulse_detector_core::fold_row(tag_channel& ch,
                                   int64_t row,
                                   const float* pn,
                                   std::vector<detection>& out)
{
    fold_state& f = *ch.fold;
    const int nc = f.nc;
    float* s = f.srow(row);
    // (rows of the warm-up are not folded: a sum of K terms amplifies the
    // error of a floor still settling)
    bool excluded = pn == nullptr || row <= f.exclude_until || ch.hops <= d_warmup_hops;
    if (!excluded) {
        std::memcpy(s, pn, sizeof(float) * size_t(nc));
        // CW-masked cells are left out with their sidelobes (update_cw_mask)
        if (ch.any_masked) {
            for (int c = 0; c < nc; c++)
                if (ch.guarded[c])
                    s[c] = 0.0f;
        }
        // a click or an impulse lifts every cell; a tag's pulse a few
        int above = 0;
        for (int c = 0; c < nc; c++)
            above += s[c] > float(BROADBAND_CELL_LEVEL);
        excluded = above > BROADBAND_FRACTION * nc;
        d_broadband_rows += excluded;
    }
    if (excluded)
        std::fill(s, s + nc, 0.0f);
    f.excluded(row) = excluded ? ROW_EXCLUDED : (row <= f.cap_until ? ROW_CAPPED : ROW_FREE);
    f.rows = row + 1;

    // the drift dilation of the row that has just become final
    const int64_t q = row - d_fold_lag;
    if (q < 0)
        return;
    float* d = f.drow(q);
    const uint8_t mark = f.excluded(q);
    if (mark == ROW_EXCLUDED) {
        std::fill(d, d + nc, 0.0f);
    } else {
        const float* sq = f.srow(q);
        const int dc = d_fold_dc;
        if (dc == 0) {
            std::memcpy(d, sq, sizeof(float) * size_t(nc));
        } else {
            for (int c = 0; c < nc; c++) {
                float m = sq[c];
                for (int j = std::max(0, c - dc); j <= std::min(nc - 1, c + dc); j++)
                    m = std::max(m, sq[j]);
                d[c] = m;
            }
        }
        if (mark == ROW_CAPPED) {
            const float cap = float(d_fold_cap);
            for (int c = 0; c < nc; c++)
                d[c] = std::min(d[c], cap);
        }
    }
    // the window dilation of row p = q - w (rows p - w .. p + w = q)
    const int64_t p = q - d_fold_w;
    if (p < 0)
        return;
    float* d2 = f.d2row(p);
    std::memcpy(d2, f.drow(q), sizeof(float) * size_t(nc));
    for (int64_t r = std::max<int64_t>(0, p - d_fold_w); r < q; r++)
        volk_32f_x2_max_32f(d2, d2, f.drow(r), unsigned(nc));
    fold_test(ch, p, out);
}

// The fold test with row `newest` as the newest pulse: for each period
// hypothesis m, acc[c] = s[newest][c] + sum_k d2[newest - off[m][k]][c]; the
// best (m, c) feeds the fold event (contiguous rows above threshold, closed
// after half a pulse width of quiet like a single event).
void pulse_detector_core::fold_test(tag_channel& ch, int64_t newest, std::vector<detection>& out)
{
    fold_state& f = *ch.fold;
    const int nc = f.nc;
    const int K = d_cfg.fold_pulses;
    double best = 0.0;
    int best_c = 0, best_m = 0;
    // (a newest row the single-pulse test emitted is left to anchored_fold)
    if (f.excluded(newest) == ROW_FREE) {
        d_fold_acc.resize(size_t(nc));
        float* acc = d_fold_acc.data();
        const float* s = f.srow(newest);
        for (size_t m = 0; m < d_fold_offsets.size(); m++) {
            const auto& off = d_fold_offsets[m];
            if (newest - off[K - 1] - d_fold_w < 0)
                continue; // not K periods of rows yet
            volk_32f_x2_add_32f(acc, s, f.d2row(newest - off[1]), unsigned(nc));
            for (int k = 2; k < K; k++)
                volk_32f_x2_add_32f(acc, acc, f.d2row(newest - off[k]), unsigned(nc));
            uint32_t idx = 0;
            volk_32f_index_max_32u(&idx, acc, uint32_t(nc));
            if (acc[idx] > best) {
                best = acc[idx];
                best_c = int(idx);
                best_m = int(m);
            }
        }
    }
    if (best >= d_fold_threshold_lin) {
        if (!f.in_fold) {
            f.in_fold = true;
            f.event_rows = 0;
            f.peak = 0.0;
        }
        f.event_rows += 1 + f.quiet;
        f.quiet = 0;
        if (best > f.peak) {
            f.peak = best;
            f.peak_n = newest;
            f.peak_c = best_c;
            f.peak_m = best_m;
        }
    } else if (f.in_fold) {
        if (++f.quiet > d_N2 / (2 * d_hop2)) {
            f.in_fold = false;
            f.quiet = 0;
            if (f.event_rows > d_max_event_hops)
                d_fold_long++; // a fold that stays up is no pulse train
            else
                emit_constituents(ch, f.peak_n, f.peak_c, f.peak_m, 0, f.peak,
                                  d_fold_threshold_lin, out);
        }
    }
}

// A pulse the single-pulse test is about to emit at row `newest`, cell `cell`:
// if the K - 1 rows before it (at the period hypotheses, within the windows)
// sum over the anchored threshold, their pulses not emitted yet leave first.
// The anchor fixes the newest position and carrier, so only the period
// hypotheses and windows are searched (threshold d_fold_anchor).
void pulse_detector_core::anchored_fold(tag_channel& ch, int64_t newest, int cell,
                                        std::vector<detection>& out)
{
    fold_state& f = *ch.fold;
    const int K = d_cfg.fold_pulses;
    double best = 0.0;
    int best_m = -1;
    for (size_t m = 0; m < d_fold_offsets.size(); m++) {
        const auto& off = d_fold_offsets[m];
        // rows must be final (LAG) and still in the ring
        if (newest - off[K - 1] - d_fold_w < 0 || newest - off[1] + d_fold_w + d_fold_lag >= f.rows)
            continue;
        double sum = 0.0;
        for (int k = 1; k < K; k++)
            sum += f.d2row(newest - off[k])[cell];
        if (sum > best) {
            best = sum;
            best_m = int(m);
        }
    }
    if (best_m < 0 || best < d_fold_anchor)
        return;
    d_anchored++;
    emit_constituents(ch, newest, cell, best_m, 1, best, d_fold_anchor, out);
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
    fold_state& f = *ch.fold;
    const int K = d_cfg.fold_pulses;
    const int nc = f.nc;
    const auto& off = d_fold_offsets[size_t(m)];
    const double half = 0.5 * d_N2;
    std::vector<detection> dets;
    for (int k = K - 1; k >= k_min; k--) {
        const int64_t r0 = newest - off[k];
        const int64_t w = (k == 0) ? 0 : d_fold_w;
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
            if (r < 0 || f.excluded(r) == ROW_EXCLUDED || e - d_N2 + 1 - d_hop2 < ch.base ||
                e + d_hop2 >= ch.count())
                continue;
            const float* pw = cell_powers(ch, e);
            const int c0 = std::max(0, cell - d_fold_dc);
            const int c1 = std::min(nc - 1, cell + d_fold_dc);
            for (int c = c0; c <= c1; c++) {
                if (ch.any_masked && ch.guarded[c])
                    continue;
                const double z = pw[c] / ch.nf;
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
        const double last = dets.empty()
                                ? ch.last_emitted
                                : (dets.back().center_sample + 0.5 * (d_P - 1)) / d_decim;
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
        // own false-alarm model for one term (setup_fold, log_p_anchor): a
        // constituent at an antenna null is emitted (the others carry the
        // fold) but its RSSI is the noise's (docs/detector.md "RSSI at low SNR")
        det.noise_p = std::min(1.0, (1.0 + FOLD_WINDOW_FACTOR * d_fold_span_t * best_z) *
                                        (1.0 + FOLD_WINDOW_FACTOR * d_fold_span_f * best_z) *
                                        std::exp(-best_z));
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
        record_emitted(ch, det);
        out.push_back(det);
        d_fold_pulses_out++;
    }
}

} // namespace gyrocopter
} // namespace gr
