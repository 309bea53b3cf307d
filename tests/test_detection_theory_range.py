"""Search lanes from the link budget (docs/planner.md "Search spacing"):
the E/N0 a detector mode needs to window a pulse, and the range at which a
tag's pulse arrives with it."""
import math

import numpy as np
import pytest
from scipy import stats

from gnuradio.gyrocopter.analysis import detection_theory as theory


def test_detection_range_inverts_the_log_distance_link_budget():
    # E/N0 = P + G - 10 n log10(d / d0) - (sensitivity - its E/N0)
    d = theory.detection_range_m(14.0, 10.0, 3.0, 1.0, -83.0, 13.0, -4.0)
    en0 = 10.0 - 4.0 - 30.0 * math.log10(d) + 83.0 + 13.0
    assert en0 == pytest.approx(14.0, abs=1e-9)
    # 3 dB less needed: 10^(3/30) farther at n = 3
    assert theory.detection_range_m(11.0, 10.0, 3.0, 1.0, -83.0, 13.0, -4.0) / d == \
        pytest.approx(10 ** 0.1, rel=1e-12)


def test_windowed_en0_single_fold_and_the_constituents_gate():
    g1 = 18.0
    assert theory.windowed_en0_db(0.9, 1, g1) == pytest.approx(theory.en0_db_for_pd(0.9, g1))
    gk = 32.0
    fold_only = theory.k_pulse_en0_db_for_pd(0.9, gk, 4)
    # a lax gate leaves the fold's need; a strict one decides
    assert theory.windowed_en0_db(0.9, 4, gk, 0.5, 0.75, 0.0) == pytest.approx(fold_only)
    strict = theory.windowed_en0_db(0.9, 4, gk, 1e-3, 0.75, 0.0)
    z = theory.constituent_power_for_noise_p(1e-3, 0.75, 0.0)
    assert (1 + 0.41 * 0.75 * z) * math.exp(-z) == pytest.approx(1e-3, rel=1e-9)
    rho = 10 ** (strict / 10)
    assert stats.ncx2.sf(2 * z, 2, 2 * rho) == pytest.approx(0.9, abs=1e-6)
    assert strict > fold_only


def test_gyration_fold_period_is_the_whole_number_of_periods_nearest_a_turn():
    from gnuradio.gyrocopter.analysis.detection_theory import gyration_fold_period_s
    assert gyration_fold_period_s(1.0, 40.0) == (pytest.approx(9.0), pytest.approx(0.0))
    # 1.1 s pulses at 40 deg/s: 8 of them (8.8 s) leave the antenna 8 deg short of a turn
    period, slip = gyration_fold_period_s(1.1, 40.0)
    assert period == pytest.approx(8.8) and slip == pytest.approx(-8.0)
    # the sense of the turn does not matter; a turn shorter than a period folds every pulse
    assert gyration_fold_period_s(1.0, -40.0)[0] == pytest.approx(9.0)
    assert gyration_fold_period_s(1.0, 720.0)[0] == pytest.approx(1.0)
    for args, name in (((0.0, 40.0), "period_s"), ((1.0, 0.0), "yaw_rate_deg_s"),
                       ((1.0, float("inf")), "yaw_rate_deg_s")):
        with pytest.raises(ValueError, match=name):
            gyration_fold_period_s(*args)
