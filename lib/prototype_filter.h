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

// Largest FFT the detector builds (docs/detector.md "Parameter bounds"): an
// FFT of more than 2^22 points (32 MiB a buffer, several buffers) is more
// than a companion computer should be asked to hold
constexpr int64_t MAX_FFT_POINTS = int64_t(1) << 22;

//! smallest power of two >= x (at least 1, at most 2^62); 64-bit: an int
//! here overflowed (and looped for ever) past 2^30
int64_t next_pow2(int64_t x);

//! zeroth-order modified Bessel function I0(x) (the Kaiser window), and ln I0(x)
//! without overflow for large x (the RSSI posterior)
double bessel_i0(double x);
double log_bessel_i0(double x);

//! The channeliser's geometry for input rate fs and a tag's half band (Hz);
//! std::invalid_argument naming samp_rate when its FFT would exceed
//! MAX_FFT_POINTS.
channeliser_plan plan_channeliser(double fs, double half_band);

//! The plan's Kaiser-windowed sinc (P taps), normalised to unity DC gain.
std::vector<double> kaiser_lowpass(const channeliser_plan& plan);

} // namespace gyrocopter
} // namespace gr

#endif
