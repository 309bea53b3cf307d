/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "fold_search.h"
#include <volk/volk.h>
#include <algorithm>
#include <cmath>
#include <cstring>

namespace gr {
namespace gyrocopter {

fold_plan plan_fold(const detector_config& cfg,
                    double hop_dt,
                    double df2,
                    int N2,
                    int hop2,
                    int max_event_hops)
{
    fold_plan p;
    const int K = cfg.fold_pulses;
    p.K = K;
    const double T = cfg.pulse_width;
    // period grid: step delta puts the oldest pulse within a hop of a
    // hypothesis; enough steps to cover +-fold_period_tolerance_s (few
    // hypotheses: each costs a sum over the cells at every hop)
    const double delta = 2.0 * hop_dt / double(K - 1);
    const int M = std::max(0, int(std::ceil(cfg.fold_period_tolerance_s / delta - 0.5)));
    // window of each earlier pulse: two pulses' jitter (2 j), the period
    // grid's residual (a hop) and the rounding to hops (half a hop)
    p.w = int(std::ceil(2.0 * cfg.fold_jitter_s / hop_dt + 1.5 - 1e-9));
    // drift cells: +-dc cells cover +-fold_drift_hz with half a cell to spare
    p.dc = std::max(0, int(std::ceil(cfg.fold_drift_hz / df2 - 0.5)));
    int64_t max_off = 0;
    for (int m = -M; m <= M; m++) {
        const double period = cfg.fold_period_s + m * delta;
        std::vector<int64_t> off(K);
        for (int k = 0; k < K; k++)
            off[k] = std::llround(double(k) * period / hop_dt);
        max_off = std::max(max_off, off[K - 1]);
        p.offsets.push_back(off);
    }
    // rows a pulse spans in the sliding window, and the lag after which a
    // row's exclusions are known: the longest single event that is still a
    // pulse, its closing quiet, and that span either side
    p.x = (N2 + hop2 - 1) / hop2;
    p.window_hops = N2 / hop2;
    p.lag = max_event_hops + N2 / (2 * hop2) + 1 + p.x + 2;
    p.rows = max_off + 2 * p.w + 4;
    p.hold_rows = max_off + 2 * p.w + p.lag + max_event_hops + N2 / (2 * hop2) + 4;

    // hypotheses per second, counted as independent trials: the newest
    // pulse's time-frequency cells (B = 2 tol + 1/T per second, as for a
    // single pulse), the period hypotheses (the span of the oldest pulse's
    // position over them, in pulse widths) and for each earlier pulse the
    // arrival times within its window and the carriers within the drift
    // (spans in pulse widths and in 1/T)
    fold_search_model& mdl = p.model;
    mdl.K = K;
    mdl.B = 2.0 * cfg.freq_tolerance + 1.0 / T;
    mdl.periods = 1.0 + 2.0 * M * (K - 1) * delta / T;
    mdl.span_t = 2.0 * p.w * hop_dt / T;
    mdl.span_f = 2.0 * p.dc * df2 * T;
    double target;
    if (cfg.threshold_db > 0.0) {
        // a fixed single-pulse threshold: the folds keep its false-alarm rate
        const double g1 = std::pow(10.0, cfg.threshold_db / 10.0);
        target = std::log(FALSE_ALARM_FIELD_FACTOR * g1 * mdl.B) - g1;
    } else {
        target = std::log(FOLD_BUDGET_SHARE * cfg.false_alarms_per_hour / 3600.0);
    }
    p.threshold = mdl.threshold(target);
    // a pulse emitted alone counts in folds like a weak one at the threshold
    p.cap = p.threshold / K;
    // anchored fold: the K - 1 terms before a pulse emitted alone, false with
    // probability FOLD_ANCHOR_FALSE per such pulse
    p.anchor = mdl.anchor_threshold(FOLD_ANCHOR_FALSE);
    return p;
}

fold_rows::fold_rows(const fold_plan& plan, int nc)
    : d_plan(plan),
      d_nc(nc),
      d_rs(plan.lag + plan.w + 4),
      d_rd(2 * plan.w + 2),
      d_rl(plan.rows),
      d_rx(plan.rows + plan.lag + 2 * plan.w + plan.window_hops + 16)
{
    d_s.assign(size_t(d_rs) * nc, 0.0f);
    d_d.assign(size_t(d_rd) * nc, 0.0f);
    d_d2.assign(size_t(d_rl) * nc, 0.0f);
    d_excl.assign(size_t(d_rx), 1);
}

void fold_rows::mark(int64_t first, int64_t last, uint8_t mark)
{
    first = std::max<int64_t>({ first, 0, d_rows - d_rx + 1 });
    for (int64_t r = first; r <= std::min(last, d_rows - 1); r++)
        excluded(r) = std::max(excluded(r), mark);
    if (last >= d_rows) {
        if (mark == EXCLUDED)
            d_exclude_until = std::max(d_exclude_until, last);
        else
            d_cap_until = std::max(d_cap_until, last);
    }
}

bool fold_rows::write(int64_t row, const float* pn, const uint8_t* guarded)
{
    const int nc = d_nc;
    float* s = srow(row);
    bool excl = pn == nullptr || row <= d_exclude_until;
    bool broadband = false;
    if (!excl) {
        std::memcpy(s, pn, sizeof(float) * size_t(nc));
        // CW-masked cells are left out with their sidelobes
        if (guarded) {
            for (int c = 0; c < nc; c++)
                if (guarded[c])
                    s[c] = 0.0f;
        }
        // a click or an impulse lifts every cell; a tag's pulse a few
        int above = 0;
        for (int c = 0; c < nc; c++)
            above += s[c] > float(BROADBAND_CELL_LEVEL);
        excl = broadband = above > BROADBAND_FRACTION * nc;
    }
    if (excl)
        std::fill(s, s + nc, 0.0f);
    excluded(row) = excl ? EXCLUDED : (row <= d_cap_until ? CAPPED : FREE);
    d_rows = row + 1;
    return broadband;
}

int64_t fold_rows::advance(int64_t row)
{
    const int nc = d_nc;
    // the drift dilation of the row that has just become final
    const int64_t q = row - d_plan.lag;
    if (q < 0)
        return -1;
    float* d = drow(q);
    const uint8_t mk = excluded(q);
    if (mk == EXCLUDED) {
        std::fill(d, d + nc, 0.0f);
    } else {
        const float* sq = srow(q);
        const int dc = d_plan.dc;
        if (dc == 0) {
            std::memcpy(d, sq, sizeof(float) * size_t(nc));
        } else {
            for (int c = 0; c < nc; c++) {
                float m = sq[c];
                for (int j = std::max(0, c - dc); j <= std::min(nc - 1, c + dc); j++)
                    m = std::max(m, sq[j]);
                d[c] = m;
            }
        }
        if (mk == CAPPED) {
            const float cap = float(d_plan.cap);
            for (int c = 0; c < nc; c++)
                d[c] = std::min(d[c], cap);
        }
    }
    // the window dilation of row p = q - w (rows p - w .. p + w = q)
    const int64_t p = q - d_plan.w;
    if (p < 0)
        return -1;
    float* d2 = d2row(p);
    std::memcpy(d2, drow(q), sizeof(float) * size_t(nc));
    for (int64_t r = std::max<int64_t>(0, p - d_plan.w); r < q; r++)
        volk_32f_x2_max_32f(d2, d2, drow(r), unsigned(nc));
    return p;
}

// for each period hypothesis m, acc[c] = s[newest][c] + sum_k d2[newest - off[m][k]][c]
fold_rows::hit fold_rows::test(int64_t newest)
{
    const int nc = d_nc;
    const int K = d_plan.K;
    hit best;
    // (a newest row the single-pulse test emitted is left to the anchored fold)
    if (excluded(newest) != FREE)
        return best;
    d_acc.resize(size_t(nc));
    float* acc = d_acc.data();
    const float* s = srow(newest);
    for (size_t m = 0; m < d_plan.offsets.size(); m++) {
        const auto& off = d_plan.offsets[m];
        if (newest - off[K - 1] - d_plan.w < 0)
            continue; // not K periods of rows yet
        volk_32f_x2_add_32f(acc, s, d2row(newest - off[1]), unsigned(nc));
        for (int k = 2; k < K; k++)
            volk_32f_x2_add_32f(acc, acc, d2row(newest - off[k]), unsigned(nc));
        uint32_t idx = 0;
        volk_32f_index_max_32u(&idx, acc, uint32_t(nc));
        if (acc[idx] > best.sum) {
            best.sum = acc[idx];
            best.cell = int(idx);
            best.m = int(m);
        }
    }
    return best;
}

bool fold_rows::event(const hit& h, int64_t newest, int quiet_rows, int max_event_rows,
                      hit& peak, int64_t& peak_row, bool& long_event)
{
    if (h.sum >= d_plan.threshold) {
        if (!d_in_fold) {
            d_in_fold = true;
            d_event_rows = 0;
            d_peak = hit();
        }
        d_event_rows += 1 + d_quiet;
        d_quiet = 0;
        if (h.sum > d_peak.sum) {
            d_peak = h;
            d_peak_row = newest;
        }
    } else if (d_in_fold) {
        if (++d_quiet > quiet_rows) {
            d_in_fold = false;
            d_quiet = 0;
            long_event = d_event_rows > max_event_rows; // a fold that stays up is no train
            peak = d_peak;
            peak_row = d_peak_row;
            return true;
        }
    }
    return false;
}

fold_rows::hit fold_rows::anchored(int64_t newest, int cell)
{
    const int K = d_plan.K;
    hit best;
    best.m = -1;
    best.cell = cell;
    for (size_t m = 0; m < d_plan.offsets.size(); m++) {
        const auto& off = d_plan.offsets[m];
        // rows must be final (LAG) and still in the ring
        if (newest - off[K - 1] - d_plan.w < 0 ||
            newest - off[1] + d_plan.w + d_plan.lag >= d_rows)
            continue;
        double sum = 0.0;
        for (int k = 1; k < K; k++)
            sum += d2row(newest - off[k])[cell];
        if (sum > best.sum) {
            best.sum = sum;
            best.m = int(m);
        }
    }
    return best;
}

} // namespace gyrocopter
} // namespace gr
