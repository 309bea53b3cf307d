/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// The pulse detector's core alone over generated noise at 3 MS/s, for
// instruction counts that a loaded machine does not change (docs/detector.md
// "Units"):
//   valgrind --tool=callgrind build/lib/gyrocopter_profile_detector 2 20 1
//   callgrind_annotate --inclusive=yes callgrind.out.<pid> | grep process
// Arguments: seconds of input, tags, K (fold_pulses). With UNIT_TIMING set in
// the environment it prints the wall ns per sample of each unit.

#include "pulse_detector_core.h"
#include <cstdio>
#include <cstdlib>
#include <random>

using namespace gr::gyrocopter;

int main(int argc, char** argv)
{
    const double seconds = argc > 1 ? std::atof(argv[1]) : 1.0;
    const int ntags = argc > 2 ? std::atoi(argv[2]) : 20;
    const int K = argc > 3 ? std::atoi(argv[3]) : 1;
    if (!(seconds > 0.0) || ntags < 1 || K < 1) {
        std::fprintf(stderr, "usage: %s SECONDS TAGS K\n", argv[0]);
        return 2;
    }
    detector_config cfg;
    cfg.samp_rate = 3e6;
    cfg.center_freq = 150e6;
    // the benchmark's tags: spread over +-0.4 fs (one tag: 100 kHz off)
    for (int i = 0; i < ntags; i++)
        cfg.tag_freqs.push_back(150e6 + (ntags == 1 ? 1e5
                                                    : -0.4 * 3e6 + 0.8 * 3e6 * i / (ntags - 1)));
    cfg.fold_pulses = K;
    pulse_detector_core core(cfg);
    const bool timing = std::getenv("UNIT_TIMING") != nullptr;
    core.set_unit_timing(timing);
    // one block of unit complex Gaussian noise, fed again and again
    const size_t block = size_t(1) << 20;
    std::vector<gr_complex> x(block);
    std::mt19937 rng(1);
    std::normal_distribution<float> g(0.0f, 0.70710678f);
    for (auto& v : x)
        v = gr_complex(g(rng), g(rng));
    const size_t n = size_t(seconds * cfg.samp_rate);
    std::vector<detection> out;
    for (size_t done = 0; done < n;) {
        const size_t m = std::min(block, n - done);
        core.process(x.data(), m, out);
        done += m;
    }
    if (timing)
        for (const auto& kv : core.unit_seconds())
            std::printf("%-16s %.3f ns/sample\n", kv.first.c_str(), 1e9 * kv.second / double(n));
    std::printf("%zu detections, threshold %.3f dB\n", out.size(), core.threshold_db());
    return 0;
}
