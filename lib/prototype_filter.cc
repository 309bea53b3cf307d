/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "prototype_filter.h"
#include "math_constants.h"
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <stdexcept>

namespace gr {
namespace gyrocopter {

int64_t next_pow2(int64_t x)
{
    int64_t p = 1;
    while (p < x && p < (int64_t(1) << 62))
        p <<= 1;
    return p;
}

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

double log_bessel_i0(double x)
{
    if (x < 20.0)
        return std::log(bessel_i0(x));
    // asymptotic series: I0(x) ~ e^x / sqrt(2 pi x) (1 + 1/(8x) + 9/(128x^2) + 225/(3072 x^3))
    const double r = 1.0 / x;
    return x - 0.5 * std::log(2.0 * PI * x) +
           std::log1p(r / 8.0 + 9.0 * r * r / 128.0 + 225.0 * r * r * r / 3072.0);
}

channeliser_plan plan_channeliser(double fs, double half_band)
{
    channeliser_plan p;
    p.fs = fs;
    p.half_band = half_band;
    p.decim = 1;
    // (stopped past MAX_FFT_POINTS, whose FFT is refused below: the int
    // overflowed for rates no receiver has)
    while (fs / (2.0 * p.decim) >= 4.0 * half_band && p.decim <= MAX_FFT_POINTS)
        p.decim *= 2;
    p.fs_d = fs / p.decim;
    const double stop_edge = 0.5 * p.fs_d;
    const double trans = std::max(stop_edge - half_band, 0.05 * p.fs_d);
    p.beta = 0.1102 * (PROTOTYPE_ATTENUATION_DB - 8.7);
    int P = int(std::ceil((PROTOTYPE_ATTENUATION_DB - 8.0) / (2.285 * 2.0 * PI * trans / fs))) + 1;
    if (p.decim == 1)
        P = 1; // the whole band is the channel: no filtering needed
    if (P % 2 == 0)
        P++;
    p.P = P;
    // FFT size >= 8 P: 89 % of each transform is new samples (the overlap
    // costs the rest), and FFTW is as fast per point at 32k as at 16k
    // (measured 1.7 vs 2.5 ns per point here), so the cost per sample drops
    const int64_t n_fft =
        std::max({ next_pow2(8 * int64_t(P)), next_pow2(16 * int64_t(p.decim)), int64_t(1024) });
    if (n_fft > MAX_FFT_POINTS) {
        std::ostringstream s;
        s << "pulse_detector: parameter 'samp_rate' " << std::setprecision(12) << fs
          << " samples/s with a tag half band of " << half_band << " Hz needs a " << n_fft
          << "-point channeliser FFT (at most " << MAX_FFT_POINTS
          << "): lower samp_rate or widen freq_tolerance";
        throw std::invalid_argument(s.str());
    }
    p.N = int(n_fft);
    p.nsmall = p.N / p.decim;
    p.L = ((p.N - P + 1) / p.decim) * p.decim;
    p.V = p.N - p.L;
    // cutoff midway through the transition band
    p.cutoff = (half_band + stop_edge) / 2.0 / fs;
    return p;
}

std::vector<double> kaiser_lowpass(const channeliser_plan& plan)
{
    const int P = plan.P;
    std::vector<double> h(P);
    const double fc = plan.cutoff;
    double sum = 0.0;
    const double mid = (P - 1) / 2.0;
    for (int n = 0; n < P; n++) {
        double t = n - mid;
        double sinc = (t == 0.0) ? 2.0 * fc : std::sin(2.0 * PI * fc * t) / (PI * t);
        double r = (P > 1) ? (t / mid) : 0.0;
        double w = (P > 1) ? bessel_i0(plan.beta * std::sqrt(std::max(0.0, 1.0 - r * r))) /
                                 bessel_i0(plan.beta)
                           : 1.0;
        h[n] = sinc * w;
        sum += h[n];
    }
    for (auto& v : h)
        v /= sum;
    return h;
}

} // namespace gyrocopter
} // namespace gr
