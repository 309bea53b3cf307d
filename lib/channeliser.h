/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "channeliser" (docs/detector.md, step 1): overlap-save fast
// convolution, once for the whole band. Input samples are written into the
// forward FFT's buffer (input_slot / commit); when it is full, transform()
// runs one forward FFT of N points, and extract() gives each tag's channel:
// the N / D bins around its carrier weighted by the prototype, inverse
// transformed (decimated by D) and rotated back to the global
// downconversion phase. advance() keeps the history for the next block.

#ifndef INCLUDED_GYROCOPTER_CHANNELISER_H
#define INCLUDED_GYROCOPTER_CHANNELISER_H

#include "prototype_filter.h"
#include <gnuradio/fft/fft.h>
#include <gnuradio/gr_complex.h>
#include <memory>
#include <vector>

namespace gr {
namespace gyrocopter {

//! One tag's slice of the big FFT.
struct channel_slice {
    int64_t k0 = 0;       // big-FFT bin of the nominal carrier
    double delta_f = 0.0; // nominal carrier relative to the bin centre (Hz)
    struct run {
        int small, big, len;
    };
    std::vector<run> gather; // big-FFT bins of the slice as contiguous runs
};

class channeliser
{
public:
    channeliser(double fs, double half_band);

    const channeliser_plan& plan() const { return d_plan; }
    //! the prototype's response on the N / D bins a channel keeps (1/N folded in)
    const std::vector<gr_complex>& weights() const { return d_weights; }
    //! the slice of a carrier offset_hz from the centre (|offset| within the band)
    channel_slice slice(double offset_hz) const;

    //! where the next input samples go, how many fit, and the input index of
    //! the first of them
    gr_complex* input_slot() { return d_fwd->get_inbuf() + d_fill; }
    size_t room() const { return size_t(d_plan.N - d_fill); }
    int64_t next_input_index() const { return d_block_index * d_plan.L - d_plan.V + d_fill; }
    void commit(size_t n) { d_fill += int(n); }
    bool full() const { return d_fill == d_plan.N; }

    //! forward FFT of the full buffer (out of place: the history is kept)
    void transform();
    //! channel samples per block, written by extract
    int outputs_per_block() const { return d_plan.L / d_plan.decim; }
    //! this block's channel samples of a slice (outputs_per_block() of them)
    void extract(const channel_slice& s, gr_complex* out);
    //! keep the history (V samples) and start the next block
    void advance();
    int64_t blocks() const { return d_block_index; }

private:
    channeliser_plan d_plan;
    std::unique_ptr<gr::fft::fft_complex_fwd> d_fwd;
    std::unique_ptr<gr::fft::fft_complex_rev> d_rev_small;
    int d_fill = 0;              // samples in the forward FFT's input buffer
    int64_t d_block_index = 0;   // blocks processed
    std::vector<gr_complex> d_weights;
};

} // namespace gyrocopter
} // namespace gr

#endif
