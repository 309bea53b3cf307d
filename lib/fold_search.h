/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "fold search" (docs/detector.md, "K-pulse mode"): the K-pulse fold's
// plan (period hypotheses, jitter window, drift cells, ring lengths,
// thresholds) and one tag channel's rows. Row r is the hop whose window ends
// at channel sample N2 - 1 + r h2; the rows are kept in rings:
//   s:  normalised cell powers |Y|^2 / floor (CW-masked cells 0), the newest term
//   d:  s dilated over +-dc cells (carrier drift)
//   d2: d dilated over +-w rows (jitter window), the K - 1 earlier terms
// Rows over invalid input, broadband hops and rejected single events are
// excluded (zero); rows of a pulse emitted alone are capped. Row r is final
// (its exclusions known) LAG rows later; then it is tested as the newest
// pulse of a fold against every period hypothesis.

#ifndef INCLUDED_GYROCOPTER_FOLD_SEARCH_H
#define INCLUDED_GYROCOPTER_FOLD_SEARCH_H

#include "detector_types.h"
#include "false_alarm_model.h"
#include <cstddef>
#include <cstdint>
#include <vector>

namespace gr {
namespace gyrocopter {

// most pulses a fold may sum
constexpr int FOLD_MAX_PULSES = 16;
// share of false_alarms_per_hour given to the folds; the single-pulse test
// keeps the rest, so both together stay within the budget
constexpr double FOLD_BUDGET_SHARE = 0.5;
// a hop with more than this share of its cells above this level (x the noise
// mean; 13.5 % of them under noise alone, +-2 %) is broadband, an impulse or
// a click lifting the whole band by 1.5 dB or more, not a tag: it is not
// folded (a sum of K terms would turn even that into a detection)
constexpr double BROADBAND_CELL_LEVEL = 2.0;
constexpr double BROADBAND_FRACTION = 0.25;
// an anchored fold (the pulses before one emitted alone) is false with at
// most this probability per pulse emitted alone
constexpr double FOLD_ANCHOR_FALSE = 1e-3;

struct fold_plan {
    int K = 1;
    //! offsets[m][k]: hops of pulse k before the newest under period hypothesis m
    std::vector<std::vector<int64_t>> offsets;
    int w = 0;        // jitter window half-width (hops)
    int dc = 0;       // drift half-width (cells)
    int lag = 0;      // rows after which a row is final
    int x = 0;        // rows a pulse spans in the sliding window
    int window_hops = 0; // N2 / h2
    int64_t rows = 0; // rows of the long ring (the K periods)
    //! the fold's reach in rows: a fold emits no pulse older than this many
    //! rows before the row being written (its oldest pulse's offset and
    //! window, the rows' lag, a fold event's length and closing quiet), so a
    //! pulse held that long has nothing older still to come ("Held folds")
    int64_t hold_rows = 0;
    double threshold = 0.0; // of the fold sum (x one term's noise mean)
    double cap = 0.0;       // a capped row's cell powers at most this
    double anchor = 0.0;    // threshold of the K - 1 terms of an anchored fold
    fold_search_model model;
};

//! The fold's plan for a configuration (fold_pulses >= 2) and the matched
//! filter's hop (s), cell (Hz), window N2 and hop h2 (channel samples) and
//! longest single event (hops).
fold_plan plan_fold(const detector_config& cfg,
                    double hop_dt,
                    double cell_hz,
                    int N2,
                    int hop2,
                    int max_event_hops);

class fold_rows
{
public:
    // row marks: folded freely, capped (a pulse the single-pulse test
    // emitted), excluded (invalid input, broadband, a rejected event)
    static constexpr uint8_t FREE = 0, CAPPED = 1, EXCLUDED = 2;

    struct hit {
        double sum = 0.0;
        int cell = 0, m = 0;
    };

    fold_rows(const fold_plan& plan, int nc);

    //! write row `row`: pn its cell powers over their floors (nullptr: the
    //! hop was skipped or is in the warm-up), guarded the CW-guarded cells
    //! (nullptr: none); true when the row was broadband (then excluded)
    bool write(int64_t row, const float* pn, const uint8_t* guarded);
    //! after write(row): the drift and window dilations of the rows that
    //! became final; the row now ready for the fold test, or -1
    int64_t advance(int64_t row);
    //! the best (period hypothesis, cell) with row `newest` as the newest
    //! pulse (sum 0 unless the row is free and K periods of rows are kept)
    hit test(int64_t newest);
    //! feed a tested row's hit to the fold event; true when an event closed
    //! after half a pulse width of quiet (its peak in `peak`, `peak_row`;
    //! `long_event` when it lasted longer than max_event_rows)
    bool event(const hit& h, int64_t newest, int quiet_rows, int max_event_rows,
               hit& peak, int64_t& peak_row, bool& long_event);
    //! the best period hypothesis for the K - 1 terms before row `newest` in
    //! `cell` (m = -1 when no hypothesis has its rows final and kept)
    hit anchored(int64_t newest, int cell);

    //! rows first .. last excluded or capped (also those not written yet)
    void mark(int64_t first, int64_t last, uint8_t mark);
    uint8_t mark_of(int64_t r) { return excluded(r); }
    int64_t rows_written() const { return d_rows; }
    int64_t oldest_markable() const { return d_rows - d_rx + 1; }

private:
    float* srow(int64_t r) { return &d_s[size_t(r % d_rs) * d_nc]; }
    float* drow(int64_t r) { return &d_d[size_t(r % d_rd) * d_nc]; }
    float* d2row(int64_t r) { return &d_d2[size_t(r % d_rl) * d_nc]; }
    uint8_t& excluded(int64_t r) { return d_excl[size_t(r % d_rx)]; }

    const fold_plan& d_plan;
    int d_nc;
    int64_t d_rs, d_rd, d_rl, d_rx;
    std::vector<float> d_s, d_d, d_d2, d_acc;
    std::vector<uint8_t> d_excl;
    int64_t d_exclude_until = -1; // rows up to this are excluded when written
    int64_t d_cap_until = -1;     // rows up to this are capped when written
    int64_t d_rows = 0;           // rows written
    // the fold event in progress
    bool d_in_fold = false;
    int d_quiet = 0, d_event_rows = 0;
    hit d_peak;
    int64_t d_peak_row = 0;
};

} // namespace gyrocopter
} // namespace gr

#endif
