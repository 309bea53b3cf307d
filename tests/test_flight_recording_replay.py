"""From a flight to its replay (docs/sigmf.md, docs/replay.md): an IQ-level
mission records its flight the way the B200mini flowgraph does (sigmf_sink
on the radio's stream, with the simulator in place of the radio, and the
autopilot's poses as a tlog); `gyrocopter replay` of that recording, with
no option, takes the mounting offset, origin and tags from the recording's
own metadata, detects the same pulses (time and RSSI bit for bit, positions
to the tlog's 1e-7 deg encoding) and finds the tags where the mission's
tracker put them, within the particle filter's own Monte Carlo spread.

Why not "within 1 m": the final estimate of a 10k-particle filter moves by
~0.1 posterior sd (2-3.5 m on this flight) between tracker seeds, and by as
much when the pulse positions move by 5 mm (resampling picks other
particles), so only bit-identical inputs could give 1 m; the tlog's
encodings cannot. The bound below: the difference is within one posterior
standard deviation in the mission's own metric (Mahalanobis distance < 1),
several times the measured Monte Carlo spread.
"""
import json
import math
import os

import numpy as np
import pytest

gyrocopter = pytest.importorskip("gnuradio.gyrocopter")
if not hasattr(gyrocopter, "pulse_detector"):
    pytest.skip("C++ pulse_detector not built", allow_module_level=True)

from gnuradio.gyrocopter.core.scenario import default_scenario  # noqa: E402
from gnuradio.gyrocopter.message_collector import message_collector  # noqa: E402
from gnuradio.gyrocopter.mission.iq_engine import build_mission  # noqa: E402
from gnuradio.gyrocopter.recordings.recording import open_recording  # noqa: E402
from gnuradio.gyrocopter.replay.session import replay  # noqa: E402

PARTICLES = 10000


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    sc = default_scenario()
    # two tags, and an antenna mounted 30 deg off the nose: a replay that
    # ignored the recorded offset would put every bearing 30 deg off
    sc = sc.replace(tags=sc.tags[2:4], name="two_tags")
    sc.antenna.mount_offset_deg = 30.0
    out = tmp_path_factory.mktemp("flight")
    mission = build_mission(sc, seed=1, max_time_s=120.0, track_after_localized=True,
                            tracker_overrides={"n_particles": PARTICLES}, record_dir=str(out))
    pulses = message_collector()
    mission.tb.msg_connect(mission.parts["detector"], "pulses", pulses, "in")
    result = mission.run()
    final = {e["tag"]: e for e in mission.parts["tracker"].estimates()}
    return sc, out, mission, result, final, pulses.items


def test_the_recording_carries_what_its_replay_needs(flight):
    sc, out, *_ = flight
    rec = open_recording(str(out))
    assert rec.mount_offset_deg == 30.0
    assert rec.origin == pytest.approx((sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m))
    assert rec.tag_freqs == list(sc.tag_freqs)
    assert rec.tag_names == [t.name for t in sc.tags]
    assert rec.tlog_path and rec.tlog_path.endswith("recording.tlog")
    assert rec.truth_path is None and rec.scenario_path is None   # nothing but the flight's files
    assert rec.start_epoch == pytest.approx(sc.start_epoch, abs=1e-6)
    meta = json.load(open(rec.meta_path))
    assert "core:geolocation" in meta["global"]


def test_replay_finds_the_tags_where_the_mission_did(flight):
    sc, out, mission, result, final, mission_pulses = flight
    cfg = mission.setup.tracker
    r = replay(str(out), particles=PARTICLES, model=cfg.model, seed=cfg.seed, m=cfg.m,
               max_gap=cfg.max_gap, sigma_db=cfg.sigma_db, area=cfg.area)
    assert r.summary["pulses_with_pose"] == r.summary["pulses"] > 20
    # the same pulses: same samples (cf32) and detector; the poses came back
    # through the tlog (GLOBAL_POSITION_INT's 1e-7 deg is ~1 cm)
    a = sorted(mission_pulses, key=lambda p: (p["time"], p["tag"]))
    b = sorted(r.pulses, key=lambda p: (p["time"], p["tag"]))
    assert [(p["tag"], p["time"], p["rssi_db"]) for p in a] == [(p["tag"], p["time"], p["rssi_db"]) for p in b]
    for k, tol in (("x", 0.02), ("y", 0.02), ("yaw", 1e-5)):
        assert max(abs(p[k] - q[k]) for p, q in zip(a, b)) < tol, k
    assert set(r.final) == set(final)
    for tag, est in final.items():
        rep = r.final[tag]
        diff = np.array([rep["x"] - est["x"], rep["y"] - est["y"]])
        mahalanobis = math.sqrt(diff @ np.linalg.solve(np.reshape(est["cov"], (2, 2)), diff))
        assert mahalanobis < 1.0, (tag, diff, mahalanobis)
    # and a replay told a wrong mounting offset does not (the offset matters)
    wrong = replay(str(out), particles=PARTICLES, model=cfg.model, seed=cfg.seed, m=cfg.m,
                   max_gap=cfg.max_gap, sigma_db=cfg.sigma_db, area=cfg.area,
                   mount_offset_deg=0.0)
    moved = [math.hypot(wrong.final[t]["x"] - e["x"], wrong.final[t]["y"] - e["y"])
             for t, e in final.items() if t in wrong.final]
    assert max(moved) > 5.0
