/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "false-alarm model" of the pulse detector (docs/detector.md, steps 7
// and "K-pulse mode"): the thresholds that keep the false alarms within the
// budget, from the models of exceedances on the dense search grid. No state,
// no DSP: numbers in, thresholds out.

#ifndef INCLUDED_GYROCOPTER_FALSE_ALARM_MODEL_H
#define INCLUDED_GYROCOPTER_FALSE_ALARM_MODEL_H

namespace gr {
namespace gyrocopter {

// c in the single-pulse model c gamma B exp(-gamma) (docs/detector.md, step 7):
// what the refined statistic measured at 250 kS/s (5.3) with a margin
constexpr double FALSE_ALARM_FIELD_FACTOR = 6.0;
// the folds' model (fold_search_model): c and a fitted to the false folds
// counted on noise (docs/detector.md, "K-pulse mode")
constexpr double FOLD_FIELD_FACTOR = 0.8;
constexpr double FOLD_WINDOW_FACTOR = 0.41;

//! Single-pulse threshold (dB over the noise mean of |Y|^2) for
//! false_alarms_per_hour: the solution of c gamma B exp(-gamma) = rate, with
//! B = 2 tol + 1 / T independent cells per second; at least 0 dB.
double single_pulse_threshold_db(double false_alarms_per_hour,
                                 double freq_tolerance,
                                 double pulse_width);

//! ln P(Gamma(K, 1) > g): K exponential(1) cell powers summing over g.
double log_gamma_sf(int K, double g);

//! The fold search as the false-alarm model counts it.
struct fold_search_model {
    int K = 2;             // pulses summed
    double B = 0.0;        // cells per second of the newest pulse (2 tol + 1/T)
    double periods = 1.0;  // span of the period hypotheses, in pulse widths (+1)
    double span_t = 0.0;   // an earlier pulse's window, in pulse widths
    double span_f = 0.0;   // an earlier pulse's drift cells, in 1/T

    //! independent hypotheses per second: B periods ((1 + span_t)(1 + span_f))^(K-1)
    double trials_per_second() const;
    //! ln of the false folds per second at threshold g (x one term's noise mean)
    double log_rate(double g) const;
    //! ln P(an anchored fold of the K - 1 earlier terms reaches g)
    double log_p_anchor(double g) const;
    //! the threshold where log_rate falls to log_target (bisection over [K, 500])
    double threshold(double log_target) const;
    //! the anchored fold's threshold for a false-fold probability p_false
    double anchor_threshold(double p_false) const;
    //! chance that noise reaches z in one constituent's search (its window
    //! rows and drift cells): (1 + a s_t z)(1 + a s_f z) e^-z, at most 1
    double constituent_noise_p(double z) const;
};

} // namespace gyrocopter
} // namespace gr

#endif
