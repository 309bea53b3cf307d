"""The operator's view: one record per tag in latitude/longitude with its 95 %
ellipse, the same in every table (mission, replay, monitor, demo), and maps
that read at a glance (docs/replay.md "Tag table")."""
import contextlib
import io
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.core.confidence import N_SIGMA_95, ellipse_axes
from gnuradio.gyrocopter.core.ellipse import DEFAULT_N_SIGMA
from gnuradio.gyrocopter.core.frames import geodetic_to_enu
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.mission.pulse_engine import run_mission
from gnuradio.gyrocopter.mission.result import (RESULT_KEYS, format_tag_table, tag_result,
                                                table_cells, utc_of)
from gnuradio.gyrocopter.monitor_state import MonitorState

ORIGIN = (-34.44, 148.72, 480.0)
START = 1772402400.0          # 2026-03-01T22:00:00Z


def estimate(tag=0, t=30.0, x=300.0, y=-120.0, cov=(900.0, 200.0, 200.0, 100.0), localized=True):
    c = np.reshape(cov, (2, 2))
    return {"tag": tag, "time": t, "x": x, "y": y, "cov": list(cov),
            "det_cov": float(np.linalg.det(c)), "localized": localized, "n_eff": 500.0,
            "n_updates": 7}


def test_one_confidence_level_everywhere():
    assert DEFAULT_N_SIGMA == N_SIGMA_95 == pytest.approx(2.4477, abs=1e-4)


def test_record_is_geodetic_with_the_95_percent_ellipse():
    e = estimate()
    r = tag_result(0, name="possum", freq_hz=150.02e6, estimate=e, origin=ORIGIN,
                   start_epoch=START, last_pulse={"time": 31.5, "rssi_db": -71.26},
                   pulses_used=42, true_xy=(303.0, -124.0), localized_time_s=29.0)
    assert set(RESULT_KEYS) <= set(r)
    assert r["status"] == "localized" and r["name"] == "possum" and r["pulses_used"] == 42
    x, y, _ = geodetic_to_enu(r["lat_deg"], r["lon_deg"], ORIGIN[2], *ORIGIN)
    assert (float(x), float(y)) == pytest.approx((300.0, -120.0), abs=0.02)   # 1e-7 deg
    major, minor, heading = ellipse_axes(e["cov"])
    assert r["semi_major_m"] == pytest.approx(major, abs=0.01)
    assert r["semi_minor_m"] == pytest.approx(minor, abs=0.01)
    assert r["orientation_deg"] == pytest.approx(math.degrees(heading), abs=0.1)
    assert r["estimate_utc"] == "2026-03-01T22:00:30.000Z" and r["estimate_time_s"] == 30.0
    assert r["last_heard_utc"] == "2026-03-01T22:00:31.500Z" and r["last_rssi_db"] == -71.26
    assert r["error_m"] == pytest.approx(5.0) and r["localized_time_s"] == 29.0


def test_status_and_missing_parts():
    assert tag_result(1)["status"] == "searching"
    r = tag_result(1, estimate=estimate(localized=False))
    assert r["status"] == "tracking" and r["lat_deg"] is None and r["estimate_utc"] is None
    assert r["x_m"] == 300.0                                  # ENU kept without an origin
    # a mission's localization decides the status, whatever the last estimate says
    assert tag_result(1, estimate=estimate(localized=False), localized=True)["status"] == "localized"
    assert utc_of(1.0, 0.0) == "1970-01-01T00:00:01.000Z"     # receiver clock = UNIX time
    with pytest.raises(ValueError, match="origin lat_deg"):
        tag_result(0, estimate=estimate(), origin=(91.0, 0.0))
    with pytest.raises(ValueError, match="estimate x"):
        tag_result(0, estimate=estimate(x=float("nan")), origin=ORIGIN)


def test_table_text_geodetic_and_enu():
    recs = [tag_result(k, freq_hz=150.02e6 + k * 3e4, estimate=estimate(tag=k) if k else None,
                       origin=ORIGIN, start_epoch=START) for k in range(3)]
    text = format_tag_table(recs)
    lines = text.splitlines()
    assert "latitude" in lines[0] and "longitude" in lines[0] and "95% axes (m)" in lines[0]
    assert len(lines) == 1 + 3 + 1
    assert "searching" in lines[1] and "localized" in lines[2]
    assert f"{recs[1]['lat_deg']:.5f}" in lines[2] and "22:00:30" in lines[2]
    assert "times UTC on 2026-03-01" in lines[-1] and "95 %" in lines[-1]
    enu = format_tag_table([tag_result(0, estimate=estimate())])
    assert "east (m)" in enu and "300.0" in enu and "ENU metres" in enu
    assert table_cells(recs[1])["95% axes (m)"] == \
        f"{recs[1]['semi_major_m']:.0f} x {recs[1]['semi_minor_m']:.0f}"


@pytest.fixture(scope="module")
def mission():
    sc = default_scenario()
    sc = sc.replace(tags=sc.tags[2:4], name="two_tags")
    return run_mission(sc, seed=3, max_time_s=400.0, tracker_overrides={"n_particles": 2000})


def test_mission_result_carries_the_records(mission):
    sc = default_scenario()
    assert mission.origin == (sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m)
    d = mission.to_dict()
    assert d["start_utc"] == "2026-03-01T22:00:00.000Z" and len(d["results"]) == 2
    for rec, tag in zip(d["results"], d["tags"]):
        assert rec["name"] == tag["name"] and rec["status"] == "localized"
        assert rec["freq_hz"] == sc.tags[2 + rec["tag"]].freq_hz
        # the record shows the final estimate (refined after localization when the
        # vehicle passes near) and its error against the truth at the end
        assert rec["error_m"] == pytest.approx(tag["error_end_m"], abs=0.01)
        assert rec["localized_time_s"] == pytest.approx(tag["time_to_localize_s"], abs=1e-3)
        assert 0 < rec["pulses_used"] <= tag["n_pulses"]
        assert rec["last_heard_time_s"] <= d["mission_time_s"] and rec["last_rssi_db"] < 0
        x, y, _ = geodetic_to_enu(rec["lat_deg"], rec["lon_deg"], sc.origin.alt_m, *mission.origin)
        est = tag["final_estimate"]
        assert (float(x), float(y)) == pytest.approx((est["x"], est["y"]), abs=0.02)


def test_monitor_lists_expected_tags_and_shows_lat_lon():
    st = MonitorState(origin=ORIGIN, start_epoch=START, tag_freqs=[150.02e6, 150.05e6])
    recs = st.records()
    assert [r["status"] for r in recs] == ["searching", "searching"]
    st.add({"tag": 1, "freq_hz": 150.0503e6, "time": 29.5, "rssi_db": -66.0, "snr_db": 20.0,
            "noise_db": -80.0, "width_s": 0.018, "pose_valid": True, "x": 0.0, "y": 0.0,
            "z": 80.0, "yaw": 0.0})
    st.add(estimate(tag=1))
    text = st.table()
    row = [l for l in text.splitlines() if l.lstrip().startswith("1 ")][0]
    r = st.records()[1]
    assert r["status"] == "localized" and r["freq_hz"] == 150.05e6       # nominal carrier
    assert f"{r['lat_deg']:.5f}" in row and "22:00:29" in row and "-66.0" in row
    # no origin: metres, as before
    plain = MonitorState()
    plain.add(estimate(tag=0))
    assert "east (m)" in plain.table() and "300.0" in plain.table()


def _texts(fig):
    ax = fig.axes[0]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    xt = [t.get_text() for t in ax.get_xticklabels()]
    yt = [t.get_text() for t in ax.get_yticklabels()]
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar
    bars = [a for a in ax.artists if isinstance(a, AnchoredSizeBar)]
    return legend, xt, yt, bars


def test_mission_map_reads_at_a_glance(mission):
    from gnuradio.gyrocopter.mission.mission_map import mission_figure
    sc = default_scenario()
    fig = mission_figure(mission, area=sc.area.as_tuple())
    legend, xt, yt, bars = _texts(fig)
    assert any(t.startswith("truth") for t in legend)
    assert "estimate" in legend
    assert any("95 % ellipse" in t for t in legend)
    assert len(xt) >= 3 and all(t.endswith("\u00b0E") for t in xt)
    assert len(yt) >= 3 and all(t.endswith("\u00b0S") for t in yt)
    assert len(bars) == 1
    assert fig.axes[0].get_xlabel() == "longitude"
    # every tick sits where its meridian crosses the map (core.frames)
    ax = fig.axes[0]
    for pos, label in zip(ax.get_xticks(), xt):
        lon = float(label[:-2])
        e, _, _ = geodetic_to_enu(mission.origin[0] + 0.0, lon, mission.origin[2], *mission.origin)
        assert abs(float(e) - pos) < 5.0
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_replay_map_and_table(tmp_path):
    from gnuradio.gyrocopter.replay.session import format_table, replay, replay_figure
    from gnuradio.gyrocopter.sim.recording import generate_recording
    generate_recording(default_scenario(), str(tmp_path / "rec"), duration_s=10.0)
    r = replay(str(tmp_path / "rec"), particles=1000)
    table = format_table(r.summary)
    assert "latitude" in table and "carrier (MHz)" in table and "error (m)" in table
    assert len(r.summary["results"]) == 5
    fig = replay_figure(r)
    legend, xt, yt, bars = _texts(fig)
    assert any(t.startswith("truth") for t in legend) and "estimate" in legend
    assert any("95 % ellipse" in t for t in legend)
    assert all(t.endswith("\u00b0E") for t in xt) and len(bars) == 1
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_demo_ends_with_the_tag_table(tmp_path):
    from gnuradio.gyrocopter.cli.main import main as gyro
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = gyro(["demo", "-o", str(tmp_path / "demo"), "--duration", "4", "--fidelity", "pulse"])
    assert rc == 0
    lines = [l for l in out.getvalue().splitlines() if l.strip()]
    # the last screen: header, one row per tag (with the error against the truth), the note
    assert lines[-1].startswith("times UTC on")
    header = lines[-7]
    assert header.split()[:2] == ["tag", "name"] and "latitude" in header and "error" in header
    assert [l.split()[0] for l in lines[-6:-1]] == ["0", "1", "2", "3", "4"]
    # no pulse rows and no JSON line without --verbose / --json
    assert "time (s)" not in out.getvalue() and not any(l.startswith("{") for l in lines)
    mission_dir = tmp_path / "demo" / "mission"
    for name in ("mission_map.png", "estimates.geojson", "estimates.kml", "tags.csv"):
        assert (mission_dir / name).stat().st_size > 0
