/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "matched_filter.h"
#include "math_constants.h"
#include "prototype_filter.h"
#include <volk/volk.h>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstring>
#include <iomanip>
#include <sstream>
#include <stdexcept>

namespace gr {
namespace gyrocopter {

matched_filter::matched_filter(double fs_d, double pulse_width, int hops_per_window)
    : d_fs_d(fs_d)
{
    if (hops_per_window < 1)
        throw std::invalid_argument("matched_filter: hops_per_window must be at least 1");
    d_N2 = int(std::lround(pulse_width * fs_d));
    if (d_N2 < 4)
        throw std::invalid_argument(
            "pulse_detector: parameter 'pulse_width' is too short for the channel rate");
    // (the message names the detector's parameter: check_config bounds
    // pulse_width, this the FFT it needs at this channel rate)
    const int64_t m2 = next_pow2(int64_t(2) * d_N2);
    if (m2 > MAX_FFT_POINTS) {
        std::ostringstream s;
        s << "pulse_detector: parameter 'pulse_width' " << std::setprecision(12) << pulse_width
          << " s at the channel rate " << fs_d << " samples/s needs a matched-filter FFT of "
          << "more than " << MAX_FFT_POINTS << " points";
        throw std::invalid_argument(s.str());
    }
    d_M2 = int(m2);
    d_hop = std::max(1, d_N2 / hops_per_window);
    d_fft = std::make_unique<gr::fft::fft_complex_fwd>(d_M2);
    // the zero padding [N2, M2) is written once: the out-of-place plan
    // leaves its input alone
    std::fill(d_fft->get_inbuf(), d_fft->get_inbuf() + d_M2, gr_complex(0, 0));
}

double matched_filter::grid_loss_db() const
{
    const double hop_amplitude = 1.0 - 0.5 * double(d_hop) / d_N2;
    const double x = PI * 0.5 * double(d_N2) / d_M2; // half a cell x T, in radians
    const double sinc = std::sin(x) / x;
    return -20.0 * std::log10(hop_amplitude) - 20.0 * std::log10(sinc);
}

cell_set matched_filter::cells(double delta_f, double tol) const
{
    cell_set s;
    const double df2 = cell_hz();
    int qlo = int(std::ceil((delta_f - tol) / df2));
    int qhi = int(std::floor((delta_f + tol) / df2));
    for (int q = qlo; q <= qhi; q++) {
        s.q.push_back(q);
        s.bins.push_back((q + d_M2) % d_M2);
    }
    // a tolerance under half a cell may leave none (the detector refuses
    // it, check_config); an empty set has empty runs
    if (s.bins.empty())
        return s;
    // the cells in FFT-bin order are one run, or two when they wrap past 0
    s.run1_start = s.bins.front();
    s.run1_len = int(s.bins.size());
    for (size_t c = 1; c < s.bins.size(); c++) {
        if (s.bins[c] != s.bins[c - 1] + 1) {
            s.run1_len = int(c);
            s.run2_start = s.bins[c];
            s.run2_len = int(s.bins.size() - c);
            break;
        }
    }
    return s;
}

void matched_filter::cell_powers(const gr_complex* x, const cell_set& cells, float* pw)
{
    gr_complex* in2 = d_fft->get_inbuf();
    std::memcpy(in2, x, size_t(d_N2) * sizeof(gr_complex));
    d_fft->execute();
    // at most two contiguous runs of bins
    const gr_complex* Y = d_fft->get_outbuf();
    volk_32fc_magnitude_squared_32f(pw, Y + cells.run1_start, cells.run1_len);
    if (cells.run2_len)
        volk_32fc_magnitude_squared_32f(pw + cells.run1_len, Y + cells.run2_start,
                                        cells.run2_len);
}

double matched_filter::window_power(const gr_complex* c, double f, gr_complex* sum_out) const
{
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

std::vector<std::complex<double>> matched_filter::phasors(double f) const
{
    std::vector<std::complex<double>> w(static_cast<size_t>(d_N2) + 0);
    std::complex<double> v(1, 0);
    const double ang = -2.0 * PI * f / d_fs_d;
    const std::complex<double> step(std::cos(ang), std::sin(ang));
    for (int i = 0; i < d_N2; i++) {
        w[size_t(i)] = v;
        v *= step;
    }
    return w;
}

double matched_filter::window_power(const gr_complex* c, const std::complex<double>* w) const
{
    std::complex<double> acc(0, 0);
    for (int i = 0; i < d_N2; i++)
        acc += std::complex<double>(c[i].real(), c[i].imag()) * w[i];
    return std::norm(acc);
}

void matched_filter::window_powers(const gr_complex* x,
                                   int64_t n,
                                   const std::complex<double>* w,
                                   double* out) const
{
    // S_k = sum_i x[k + i] w^i with w^i = phasors[i] = step^i, so
    // S_{k+1} = (S_k - x[k] + x[k + N2] step^N2) / step
    if (n <= 0)
        return;
    const std::complex<double> step = d_N2 > 1 ? w[1] : std::complex<double>(1, 0);
    const std::complex<double> inv_step = std::conj(step); // |step| = 1
    const std::complex<double> step_n2 = w[d_N2 - 1] * step;
    std::complex<double> acc(0, 0);
    for (int64_t k = 0; k < n; k++) {
        const gr_complex* c = x + k;
        if (k % SLIDE_RESTART == 0) {
            acc = std::complex<double>(0, 0);
            for (int i = 0; i < d_N2; i++)
                acc += std::complex<double>(c[i].real(), c[i].imag()) * w[i];
        } else {
            const std::complex<double> gone(c[-1].real(), c[-1].imag());
            const std::complex<double> come(c[d_N2 - 1].real(), c[d_N2 - 1].imag());
            acc = (acc - gone + come * step_n2) * inv_step;
        }
        out[k] = std::norm(acc);
    }
}

} // namespace gyrocopter
} // namespace gr
