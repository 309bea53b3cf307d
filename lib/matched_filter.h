/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "matched filter" (docs/detector.md, step 2): every hop of h channel
// samples the last N2 = T fs_d samples are zero-padded to M2 >= 2 N2 points
// and transformed; |Y(f)|^2 at the cells within +-tol of a tag's carrier is
// the noncoherent matched filter of a rectangular pulse of width T at f.
// window_power is the same statistic at any frequency, by direct sum.

#ifndef INCLUDED_GYROCOPTER_MATCHED_FILTER_H
#define INCLUDED_GYROCOPTER_MATCHED_FILTER_H

#include <gnuradio/fft/fft.h>
#include <gnuradio/gr_complex.h>
#include <complex>
#include <cstdint>
#include <memory>
#include <vector>

namespace gr {
namespace gyrocopter {

//! A tag's frequency cells: the stage-2 bins within +-tol of its carrier.
struct cell_set {
    std::vector<int> q;    // signed bin numbers, in frequency order
    std::vector<int> bins; // the same as FFT bins (mod M2)
    int run1_start = 0, run1_len = 0, run2_start = 0, run2_len = 0; // bins as runs
    int size() const { return int(q.size()); }
};

class matched_filter
{
public:
    //! channel rate fs_d, pulse width T (s), hops_per_window hops per N2
    //! (the hop h = N2 / hops_per_window, at least 1 sample)
    matched_filter(double fs_d, double pulse_width, int hops_per_window = 8);

    int window() const { return d_N2; }    // N2
    int transform() const { return d_M2; } // M2
    int hop() const { return d_hop; }       // h = N2 / hops_per_window
    double fs_d() const { return d_fs_d; }
    double cell_hz() const { return d_fs_d / d_M2; }
    double hops_per_s() const { return d_fs_d / d_hop; }
    //! what the grid can lose to a pulse at worst (dB): its window half a hop
    //! off (an amplitude of 1 - h / (2 N2)) and its carrier half a cell off
    //! (sinc^2 of half a cell in 1/T)
    double grid_loss_db() const;

    //! the cells within +-tol of delta_f (Hz from the channel's centre)
    cell_set cells(double delta_f, double tol) const;
    //! |Y|^2 of the cells of the window starting at x (N2 samples), in cell
    //! order, into out[0 .. cells.size())
    void cell_powers(const gr_complex* x, const cell_set& cells, float* out);
    //! |sum_i x[i] exp(-j 2 pi f i / fs_d)|^2 over the window starting at x;
    //! the sum itself into sum_out when not null
    double window_power(const gr_complex* x, double f, gr_complex* sum_out) const;
    //! the phasors window_power multiplies the window by at f (N2 of them, by
    //! the same recurrence), and the power with them: the same bits, half
    //! the work when many windows are searched at one frequency
    std::vector<std::complex<double>> phasors(double f) const;
    double window_power(const gr_complex* x, const std::complex<double>* phasors) const;
    //! the powers of the n consecutive windows starting at x, x + 1, ..., x +
    //! n - 1 (x[0 .. n - 1 + N2) read) at the frequency of `phasors`, into
    //! out[0 .. n): the first by the direct sum, each next one by sliding the
    //! sum one sample (O(1) a window instead of O(N2)), summed directly
    //! again every SLIDE_RESTART windows so rounding cannot accumulate
    void window_powers(const gr_complex* x,
                       int64_t n,
                       const std::complex<double>* phasors,
                       double* out) const;
    static constexpr int SLIDE_RESTART = 64;

private:
    double d_fs_d;
    int d_N2, d_M2, d_hop;
    std::unique_ptr<gr::fft::fft_complex_fwd> d_fft;
};

} // namespace gyrocopter
} // namespace gr

#endif
