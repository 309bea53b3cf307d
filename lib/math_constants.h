/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// The one definition of pi for the whole library (GNU Radio's own value).

#ifndef INCLUDED_GYROCOPTER_MATH_CONSTANTS_H
#define INCLUDED_GYROCOPTER_MATH_CONSTANTS_H

#include <gnuradio/math.h>

namespace gr {
namespace gyrocopter {

constexpr double PI = GR_M_PI;

} // namespace gyrocopter
} // namespace gr

#endif
