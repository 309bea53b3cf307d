"""Window policy: rolling (paper) and disjoint windows, gaps, invalid poses, schema."""
import numpy as np
import pytest

from gnuradio.gyrocopter.core.messages import MessageError, validate_window
from gnuradio.gyrocopter.testing.pulses import make_pulse
from gnuradio.gyrocopter.estimation.windows import RssiWindower


def pulses(times, tag=0):
    return [make_pulse(tag, t, -50.0 + t, t, 2 * t, 30.0, 0.1 * t) for t in times]


def windows_of(windower, seq):
    out = []
    for p in seq:
        out += windower.push(p)
    return out


def test_rolling_window_slides_one_pulse():
    ws = windows_of(RssiWindower(m=4, max_gap=2.5), pulses(range(10)))
    assert len(ws) == 7
    for k, w in enumerate(ws):
        validate_window(w)
        np.testing.assert_array_equal(w["time_s"], np.arange(k, k + 4, dtype=float))
        np.testing.assert_allclose(w["diff_db"], np.diff(w["rssi_db"]))
        assert w["time"] == w["time_s"][-1] and w["m"] == 4


def test_disjoint_windows_use_every_pulse_once():
    ws = windows_of(RssiWindower(m=3, max_gap=2.5, hop=3), pulses(range(10)))
    used = np.concatenate([w["time_s"] for w in ws])
    np.testing.assert_array_equal(used, np.arange(9, dtype=float))


def test_gap_restarts_and_tags_are_separate():
    seq = pulses([0, 1, 2, 6, 7, 8, 9]) + pulses([0.5, 1.5], tag=3)
    seq.sort(key=lambda p: p["time"])
    ws = windows_of(RssiWindower(m=3, max_gap=2.5), seq)
    assert [tuple(w["time_s"]) for w in ws if w["tag"] == 0] == [(0, 1, 2), (6, 7, 8), (7, 8, 9)]
    assert [tuple(w["time_s"]) for w in ws if w["tag"] == 3] == []


def test_invalid_pose_skipped_and_malformed_pulse_rejected():
    w = RssiWindower(m=2, max_gap=2.5)
    p = pulses([0, 1])
    bad = dict(p[1], pose_valid=False)
    assert w.push(p[0]) == [] and w.push(bad) == []
    assert len(w.push(p[1])) == 1
    with pytest.raises(MessageError, match="rssi_db"):
        w.push(dict(p[1], rssi_db=float("nan")))


@pytest.mark.parametrize("kw, name", [({"m": 1}, "m"), ({"max_gap": 0}, "max_gap"),
                                      ({"m": 3, "hop": 4}, "hop")])
def test_bad_policy_names_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        RssiWindower(**kw)
