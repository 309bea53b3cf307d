/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "pulse_measure.h"
#include "math_constants.h"
#include <algorithm>
#include <cmath>
#include <complex>
#include <vector>

namespace gr {
namespace gyrocopter {

pulse_measurement measure_pulse(const matched_filter& mf,
                                const channel_view& ch,
                                const input_screen& screen,
                                int64_t peak_end,
                                double f0,
                                int64_t search_half,
                                bool single,
                                double T,
                                double min_width_factor,
                                double max_width_factor)
{
    pulse_measurement out;
    const int N2 = mf.window();
    const double df2 = mf.cell_hz();
    const double fs_d = mf.fs_d();
    auto power = [&](int64_t e, double f, gr_complex* sum) {
        return mf.window_power(ch.at(e - N2 + 1), f, sum);
    };

    // 1. time: integer search at the coarse frequency around the coarse peak
    // (at low SNR the best hop can be a few hops off the true alignment),
    // parabolic vertex below
    int64_t lo = std::max(peak_end - search_half, ch.base + N2 - 1);
    int64_t hi = std::min(peak_end + search_half, ch.count() - 1);
    if (hi < lo)
        return out;
    int64_t best_e = std::clamp(peak_end, lo, hi);
    double best_p = -1.0;
    const std::vector<std::complex<double>> w0 = mf.phasors(f0);
    {
        std::vector<double> p(size_t(hi - lo + 1));
        mf.window_powers(ch.at(lo - N2 + 1), int64_t(p.size()), w0.data(), p.data());
        for (int64_t e = lo; e <= hi; e++) {
            if (p[size_t(e - lo)] > best_p) {
                best_p = p[size_t(e - lo)];
                best_e = e;
            }
        }
    }
    // 2. frequency: parabola through log power at f0 - df2, f0, f0 + df2
    double pm = power(best_e, f0 - df2, nullptr);
    double pp = power(best_e, f0 + df2, nullptr);
    double lm = std::log(pm + 1e-30), l0 = std::log(best_p + 1e-30), lp = std::log(pp + 1e-30);
    double den = lm - 2.0 * l0 + lp;
    double fshift = (den < 0.0) ? std::clamp(0.5 * (lm - lp) / den, -1.0, 1.0) : 0.0;
    double fhat = f0 + fshift * df2;
    // refine time once more at the refined frequency
    double a = (best_e > lo) ? std::sqrt(power(best_e - 1, fhat, nullptr)) : 0.0;
    gr_complex S;
    double pc = power(best_e, fhat, &S);
    double b = std::sqrt(pc);
    double cc = (best_e < hi) ? std::sqrt(power(best_e + 1, fhat, nullptr)) : 0.0;
    double tden = a - 2.0 * b + cc;
    double tshift = (tden < 0.0 && a > 0.0 && cc > 0.0)
                        ? std::clamp(0.5 * (a - cc) / tden, -0.5, 0.5)
                        : 0.0;

    const double amp = std::sqrt(pc) / N2;

    // 3. width: maximum-likelihood edges of a rectangle of amplitude amp in the
    // in-phase component after removing carrier and phase (max-sum segment of
    // r - amp/2, Kadane)
    const int64_t start = best_e - N2 + 1;
    const int64_t half_span = int64_t((0.5 * max_width_factor + 0.75) * N2) + mf.hop();
    const int64_t centre = best_e - (N2 - 1) / 2;
    int64_t s0 = std::max(centre - half_span, ch.base);
    int64_t s1 = std::min(centre + half_span, ch.count() - 1);
    std::complex<double> unit =
        (pc > 0.0) ? std::complex<double>(S.real(), S.imag()) / std::sqrt(pc)
                   : std::complex<double>(1, 0);
    double best_sum = -1e300, run = 0.0;
    int64_t run_start = s0, seg_lo = centre, seg_hi = centre;
    for (int64_t g = s0; g <= s1; g++) {
        double ph = -2.0 * PI * fhat * double(g - start) / fs_d;
        std::complex<double> rot =
            std::conj(unit) * std::complex<double>(std::cos(ph), std::sin(ph));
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
    out.best_end = best_e;
    out.time_shift = tshift;
    out.freq = fhat;
    out.power = pc;
    out.edge_lo = seg_lo;
    out.edge_hi = seg_hi;
    // a pulse (or the window that measured it) within a hop of invalid input
    // is cut or corrupted there: dropped, never reported with a wrong RSSI
    if (screen.any_invalid() &&
        screen.touches_invalid(std::min(seg_lo, best_e - N2 + 1) - mf.hop(),
                               std::max(seg_hi, best_e) + mf.hop())) {
        out.status = pulse_measurement::INVALID_INPUT;
        return out;
    }
    const double width = double(seg_hi - seg_lo + 1) / fs_d;
    out.width_s = width;
    // (a fold's constituent is rejected when shorter than min_width_factor T
    // (a switching transient) or longer than a carrier event, (max_width_factor
    // + 1) T: the width of a weak pulse is noisy, and seldom that short)
    if (!single &&
        (width < min_width_factor * T || width > (max_width_factor + 1.0) * T)) {
        out.status = pulse_measurement::WIDTH_CONSTITUENT;
        return out;
    }
    if (single && (width < min_width_factor * T || width > max_width_factor * T)) {
        out.status = pulse_measurement::WIDTH_SINGLE;
        return out;
    }
    // pulse centre: the matched-filter peak, unless the pulse is clearly
    // longer/shorter than the template (flat-topped response): then the
    // middle of the estimated edges (not for a fold's weak constituents,
    // whose width estimate is mostly noise)
    out.centre = double(best_e) + tshift - 0.5 * (N2 - 1);
    if (single && std::fabs(width - T) > 0.3 * T)
        out.centre = 0.5 * double(seg_lo + seg_hi);
    out.status = pulse_measurement::OK;
    return out;
}

double refined_power(const matched_filter& mf,
                     const channel_view& ch,
                     int64_t peak_end,
                     double f0,
                     int64_t half)
{
    const int N2 = mf.window();
    const int64_t lo = std::max(peak_end - half, ch.base + N2 - 1);
    const int64_t hi = std::min(peak_end + half, ch.count() - 1);
    if (hi < lo)
        return 0.0;
    // time: every window end of the span at the cell's frequency
    const std::vector<std::complex<double>> w0 = mf.phasors(f0);
    std::vector<double> pw(size_t(hi - lo + 1));
    mf.window_powers(ch.at(lo - N2 + 1), int64_t(pw.size()), w0.data(), pw.data());
    int64_t best_e = lo;
    double best_p = -1.0;
    for (int64_t e = lo; e <= hi; e++) {
        if (pw[size_t(e - lo)] > best_p) {
            best_p = pw[size_t(e - lo)];
            best_e = e;
        }
    }
    // frequency: the vertex of a parabola through the log power one cell
    // either side (a tone's main lobe is near a parabola in dB there)
    const double df2 = mf.cell_hz();
    const gr_complex* x = ch.at(best_e - N2 + 1);
    const double lm = std::log(mf.window_power(x, f0 - df2, nullptr) + 1e-30);
    const double l0 = std::log(best_p + 1e-30);
    const double lp = std::log(mf.window_power(x, f0 + df2, nullptr) + 1e-30);
    const double den = lm - 2.0 * l0 + lp;
    if (!(den < 0.0))
        return best_p;
    const double shift = std::clamp(0.5 * (lm - lp) / den, -1.0, 1.0);
    return std::max(best_p, mf.window_power(x, f0 + shift * df2, nullptr));
}

} // namespace gyrocopter
} // namespace gr
