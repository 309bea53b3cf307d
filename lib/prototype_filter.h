/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "prototype filter" (docs/detector.md, step 1): the channeliser's
// geometry (decimation, prototype length, FFT size, hop) and its Kaiser
// low-pass prototype. Pure functions.

#ifndef INCLUDED_GYROCOPTER_PROTOTYPE_FILTER_H
#define INCLUDED_GYROCOPTER_PROTOTYPE_FILTER_H

#include <cstdint>
#include <vector>

namespace gr {
namespace gyrocopter {

// Stopband attenuation of the channeliser's Kaiser prototype (docs/detector.md, step 1)
constexpr double PROTOTYPE_ATTENUATION_DB = 70.0;

//! The overlap-save channeliser's sizes for a sample rate and a tag's half band.
struct channeliser_plan {
    double fs = 0.0;   // input rate
    double fs_d = 0.0; // channel rate fs / decim
    int decim = 1;     // D: a power of two, the largest with fs/D >= 4 x 2 half_band
    int P = 1;         // prototype taps (odd)
    int N = 0;         // forward FFT size (a power of two >= 8 P)
    int nsmall = 0;    // N / D: bins per channel, the inverse FFT's size
    int L = 0;         // new input samples per block (a multiple of D)
    int V = 0;         // history kept: N - L
    double half_band = 0.0;
    double cutoff = 0.0; // prototype cutoff (cycles per input sample)
    double beta = 0.0;   // Kaiser beta
};

//! smallest power of two >= x (at least 1)
int next_pow2(int64_t x);

//! zeroth-order modified Bessel function I0(x) (the Kaiser window), and ln I0(x)
//! without overflow for large x (the RSSI posterior)
double bessel_i0(double x);
double log_bessel_i0(double x);

//! The channeliser's geometry for input rate fs and a tag's half band (Hz).
channeliser_plan plan_channeliser(double fs, double half_band);

//! The plan's Kaiser-windowed sinc (P taps), normalised to unity DC gain.
std::vector<double> kaiser_lowpass(const channeliser_plan& plan);

} // namespace gyrocopter
} // namespace gr

#endif
