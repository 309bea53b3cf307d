/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "channeliser.h"
#include "math_constants.h"
#include <volk/volk.h>
#include <algorithm>
#include <cmath>
#include <cstring>

namespace gr {
namespace gyrocopter {

channeliser::channeliser(double fs, double half_band) : d_plan(plan_channeliser(fs, half_band))
{
    const int N = d_plan.N, nsmall = d_plan.nsmall;
    d_fwd = std::make_unique<gr::fft::fft_complex_fwd>(N);
    d_rev_small = std::make_unique<gr::fft::fft_complex_rev>(nsmall);
    // the prototype's frequency response on the Nsmall bins each channel keeps
    const std::vector<double> h = kaiser_lowpass(d_plan);
    gr_complex* fin = d_fwd->get_inbuf();
    std::fill(fin, fin + N, gr_complex(0, 0));
    for (int n = 0; n < d_plan.P; n++)
        fin[n] = gr_complex(float(h[n]), 0.0f);
    d_fwd->execute();
    const gr_complex* H = d_fwd->get_outbuf();
    d_weights.resize(nsmall);
    for (int k = -nsmall / 2; k < nsmall / 2; k++) {
        int big = (k + N) % N;
        int small = (k + nsmall) % nsmall;
        d_weights[small] = H[big] / float(N);
    }
    // start with V zeros of history so the first block yields output at sample 0
    std::fill(d_fwd->get_inbuf(), d_fwd->get_inbuf() + N, gr_complex(0, 0));
    d_fill = d_plan.V;
    d_block_index = 0;
}

channel_slice channeliser::slice(double off) const
{
    const int N = d_plan.N, nsmall = d_plan.nsmall;
    channel_slice s;
    s.k0 = std::llround(off * N / d_plan.fs);
    s.delta_f = off - double(s.k0) * d_plan.fs / N;
    // slice bin k (-Nsmall/2 <= k < Nsmall/2) is big bin (k0 + k) mod N and
    // small bin k mod Nsmall; split where either index wraps
    for (int k = -nsmall / 2; k < nsmall / 2;) {
        int big = int(((s.k0 + k) % N + N) % N);
        int small = (k + nsmall) % nsmall;
        int len = std::min({ nsmall / 2 - k, N - big, nsmall - small });
        s.gather.push_back({ small, big, len });
        k += len;
    }
    return s;
}

void channeliser::transform()
{
    d_fwd->execute(); // out-of-place: the input (history) is preserved
}

void channeliser::extract(const channel_slice& s, gr_complex* out)
{
    const int N = d_plan.N;
    const gr_complex* X = d_fwd->get_outbuf();
    const int64_t block_start = d_block_index * d_plan.L - d_plan.V; // input index of inbuf[0]
    const int first = d_plan.V / d_plan.decim;
    gr_complex* sin = d_rev_small->get_inbuf();
    // gather the Nsmall bins around k0, weighted by the prototype: bins
    // k0 .. k0 + Nsmall/2 - 1 go to 0 .. Nsmall/2 - 1, bins k0 - Nsmall/2 ..
    // k0 - 1 to Nsmall/2 .. Nsmall - 1 (each run contiguous in X), so the
    // multiply is vectorised
    for (const auto& r : s.gather)
        volk_32fc_x2_multiply_32fc(sin + r.small, X + r.big, d_weights.data() + r.small, r.len);
    d_rev_small->execute();
    const gr_complex* z = d_rev_small->get_outbuf();
    // overlap-save output is relative to the block start: rotate back to
    // the global downconversion phase exp(-j 2 pi k0 n / N)
    int64_t ph = ((s.k0 % N) * (((block_start % N) + N) % N)) % N;
    double ang = -2.0 * PI * double(ph) / N;
    gr_complex rot(float(std::cos(ang)), float(std::sin(ang)));
    volk_32fc_s32fc_multiply_32fc(out, z + first, rot, outputs_per_block());
}

void channeliser::advance()
{
    gr_complex* buf = d_fwd->get_inbuf();
    std::memmove(buf, buf + d_plan.L, size_t(d_plan.V) * sizeof(gr_complex));
    d_fill = d_plan.V;
    d_block_index++;
}

} // namespace gyrocopter
} // namespace gr
