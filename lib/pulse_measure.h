/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "pulse measurement" (docs/detector.md, step 6): a pulse found near a
// window end and a cell is refined on the buffered channel samples: time by
// exhaustive search of the window end then a parabola, carrier by a parabola
// through the log power one cell either side, the coherent sum at the refined
// point, and the width from the maximum-likelihood edges of a rectangle.

#ifndef INCLUDED_GYROCOPTER_PULSE_MEASURE_H
#define INCLUDED_GYROCOPTER_PULSE_MEASURE_H

#include "input_screen.h"
#include "matched_filter.h"
#include <gnuradio/gr_complex.h>
#include <cstdint>

namespace gr {
namespace gyrocopter {

//! Channel samples held in memory: global indices base .. base + size - 1.
struct channel_view {
    const gr_complex* data = nullptr;
    int64_t base = 0;
    int64_t size = 0;
    int64_t count() const { return base + size; }
    const gr_complex* at(int64_t g) const { return data + (g - base); }
};

struct pulse_measurement {
    enum status_t { OK, NO_SPAN, INVALID_INPUT, WIDTH_SINGLE, WIDTH_CONSTITUENT };
    status_t status = NO_SPAN;
    int64_t best_end = 0;   // refined window end (inclusive channel sample)
    double time_shift = 0;  // parabolic vertex about best_end (channel samples)
    double freq = 0;        // refined carrier within the channel (Hz)
    double power = 0;       // |S|^2 at the refined point
    int64_t edge_lo = 0, edge_hi = 0; // the pulse's estimated edges
    double width_s = 0;
    double centre = 0;      // centre in channel samples (fractional)
};

//! Refine a pulse whose matched filter peaks near window end `peak_end` at
//! cell frequency f0 (Hz): the time over +-search_half channel samples. A
//! single pulse (`single`) of width outside [min, max] x T is rejected
//! (WIDTH_SINGLE; its centre is the middle of its edges when its width is
//! 30 % off T); a fold's constituent outside [min, max + 1] x T
//! (WIDTH_CONSTITUENT). A pulse within a hop of invalid input: INVALID_INPUT.
pulse_measurement measure_pulse(const matched_filter& mf,
                                const channel_view& ch,
                                const input_screen& screen,
                                int64_t peak_end,
                                double f0,
                                int64_t search_half,
                                bool single,
                                double pulse_width,
                                double min_width_factor,
                                double max_width_factor);

//! The second stage's statistic (docs/detector.md step 5): the largest
//! |S|^2 over the window ends peak_end - half .. peak_end + half (every channel
//! sample) at cell frequency f0, then at the carrier of a parabola through the
//! log power one cell either side (never less than at f0); 0 when the span is
//! not buffered. With half >= h / 2 it recovers what the hop grid loses
//! between hops and cells (matched_filter::grid_loss_db); the detector
//! searches half = h, the grid's peak hop being one off in noise.
double refined_power(const matched_filter& mf,
                     const channel_view& ch,
                     int64_t peak_end,
                     double f0,
                     int64_t half);

} // namespace gyrocopter
} // namespace gr

#endif
