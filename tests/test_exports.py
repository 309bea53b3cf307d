"""Exports from a mission and a replay alike (docs/replay.md "Exports", "Time in the outputs").

GeoJSON valid under RFC 7946: the `geojson` package (Debian's python3-geojson)
checks the geometries when it is installed; the rest is checked by hand
because it checks geometries only: no `properties`/`geometry` member on the
FeatureCollection (section 7.1), [lon, lat] order, closed counter-clockwise
exterior rings (section 3.1.6), the ellipse on the 95 % contour. KML: a
style per status with IconStyle colours that differ, TimeStamp/TimeSpan,
ellipse polygons, the vehicle track, descriptions without 17-digit floats.
CSV: the result table and the pulses, on the one time base (utc + time_s).
"""
import csv
import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gnuradio.gyrocopter.core.confidence import CHI2_2DOF_95
from gnuradio.gyrocopter.core.frames import geodetic_to_enu
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.core.timebase import parse_iso_utc
from gnuradio.gyrocopter.export import (EXPORT_FILES, STATUS_COLORS_KML, csv_columns,
                                        to_geojson, to_kml, write_exports)
from gnuradio.gyrocopter.mission.pulse_engine import run_mission
from gnuradio.gyrocopter.mission.result import RESULT_KEYS, TAG_STATUSES
from gnuradio.gyrocopter.replay.session import PULSE_COLUMNS, write_pulses_csv

KML = {"k": "http://www.opengis.net/kml/2.2"}


@pytest.fixture(scope="module")
def mission():
    """A short pulse-level mission over two tags, stopped before the second is localized
    (so the exports hold both a localized and a tracking tag)."""
    sc = default_scenario()
    sc = sc.replace(tags=sc.tags[2:4], name="two_tags")
    return run_mission(sc, seed=3, max_time_s=40.0, tracker_overrides={"n_particles": 2000})


@pytest.fixture(scope="module")
def exported(mission, tmp_path_factory):
    d = str(tmp_path_factory.mktemp("exports"))
    vp = mission.vehicle_path
    paths = write_exports(d, mission.results, mission.origin, vehicle_path=(vp["x"], vp["y"]),
                          vehicle_times=vp["time"], start_epoch=mission.start_epoch,
                          name="test mission")
    return paths


def signed_area(ring):
    r = np.asarray(ring, dtype=float)
    x, y = r[:, 0], r[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def check_rfc7946(doc):
    """What RFC 7946 asks of our FeatureCollection, by hand."""
    assert doc["type"] == "FeatureCollection"
    assert "properties" not in doc and "geometry" not in doc       # section 7.1
    assert "crs" not in doc                                          # WGS 84 only (section 4)
    for f in doc["features"]:
        assert f["type"] == "Feature" and "geometry" in f and "properties" in f
        assert "features" not in f and "crs" not in f
        g = f["geometry"]
        if g["type"] == "Point":
            rings = [[g["coordinates"]]]
        elif g["type"] == "LineString":
            assert len(g["coordinates"]) >= 2
            rings = [g["coordinates"]]
        else:
            assert g["type"] == "Polygon"
            rings = g["coordinates"]
            ext = rings[0]
            assert len(ext) >= 4 and ext[0] == ext[-1]               # a closed LinearRing
            assert signed_area(ext) > 0                              # counter-clockwise
        for ring in rings:
            for pos in ring:
                assert len(pos) == 2
                lon, lat = pos
                assert -180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0


def test_geojson_is_rfc7946(exported, mission):
    text = open(exported["geojson"]).read()
    doc = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-finite {c} in GeoJSON"))
    check_rfc7946(doc)
    try:
        import geojson
    except ImportError:
        geojson = None
    if geojson is not None:       # Debian's python3-geojson: the geometries
        obj = geojson.loads(text)
        assert obj.is_valid, obj.errors()
        for f in obj["features"]:
            assert f.is_valid and f["geometry"].is_valid, f["geometry"].errors()
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds.count("vehicle_path") == 1
    # [lon, lat]: at the paper's site lon 148.7, lat -34.4
    by_tag = {r["tag"]: r for r in mission.results}
    points = [f for f in doc["features"] if f["properties"]["kind"] == "estimate"]
    assert len(points) == sum(r["lat_deg"] is not None for r in mission.results) == 2
    for f in points:
        lon, lat = f["geometry"]["coordinates"]
        rec = by_tag[f["properties"]["tag"]]
        assert (lon, lat) == (rec["lon_deg"], rec["lat_deg"])
        assert 148.0 < lon < 149.0 and -35.0 < lat < -34.0
        assert f["properties"]["status"] in TAG_STATUSES
        assert set(RESULT_KEYS) <= set(f["properties"])
    assert {f["properties"]["status"] for f in points} == {"localized", "tracking"}
    assert doc["gyrocopter"]["confidence"] == 0.95
    assert doc["gyrocopter"]["origin"]["lat_deg"] == mission.origin[0]


def test_geojson_ellipse_is_the_95_percent_contour(exported, mission):
    doc = json.load(open(exported["geojson"]))
    lat0, lon0, alt0 = mission.origin
    for f in doc["features"]:
        if f["properties"]["kind"] != "covariance_ellipse":
            continue
        rec = next(r for r in mission.results if r["tag"] == f["properties"]["tag"])
        ring = np.array(f["geometry"]["coordinates"][0])
        e, n, _ = geodetic_to_enu(ring[:, 1], ring[:, 0], np.full(len(ring), alt0), lat0, lon0, alt0)
        d = np.vstack([e - rec["x_m"], n - rec["y_m"]])
        q = np.einsum("in,ij,jn->n", d, np.linalg.inv(np.reshape(rec["cov_m2"], (2, 2))), d)
        # 1e-7 deg rounding of the coordinates is 1 cm
        np.testing.assert_allclose(q, CHI2_2DOF_95, rtol=2e-3)
        assert float(np.sqrt(np.max(d[0] ** 2 + d[1] ** 2))) == \
            pytest.approx(rec["semi_major_m"], abs=0.05)


def test_kml_styles_times_track_and_descriptions(exported, mission):
    root = ET.parse(exported["kml"]).getroot()
    styles = {s.get("id"): s for s in root.iter("{%s}Style" % KML["k"])}
    colors = {}
    for status in TAG_STATUSES:
        icon = styles[status].find("k:IconStyle/k:color", KML)
        assert icon is not None, status
        colors[status] = icon.text
    assert len(set(colors.values())) == len(TAG_STATUSES)              # pins that differ
    assert colors == STATUS_COLORS_KML
    marks = root.findall(".//k:Placemark", KML)
    points = [m for m in marks if m.find("k:Point", KML) is not None]
    polys = [m for m in marks if m.find("k:Polygon", KML) is not None]
    tracks = [m for m in marks if m.find("k:LineString", KML) is not None]
    assert len(points) == len(polys) == 2 and len(tracks) == 1
    by_name = {r["name"]: r for r in mission.results}
    for m in points + polys:
        name = m.find("k:name", KML).text.split()[0]
        rec = by_name[name]
        assert m.find("k:styleUrl", KML).text == "#" + rec["status"]
        when = m.find("k:TimeStamp/k:when", KML).text
        assert when == rec["estimate_utc"]
        assert parse_iso_utc(when) == pytest.approx(mission.start_epoch + rec["estimate_time_s"],
                                                    abs=1e-3)
    for m in points:
        desc = m.find("k:description", KML).text
        assert "95 % ellipse" in desc and "last heard" in desc and "UTC" in desc
        assert not re.search(r"\d\.\d{8,}", desc), desc                   # readable numbers
        lon, lat, _ = (float(v) for v in m.find("k:Point/k:coordinates", KML).text.split(","))
        rec = by_name[m.find("k:name", KML).text]
        assert (lon, lat) == pytest.approx((rec["lon_deg"], rec["lat_deg"]), abs=1e-7)
    span = tracks[0].find("k:TimeSpan", KML)
    begin, end = (parse_iso_utc(span.find(f"k:{k}", KML).text) for k in ("begin", "end"))
    assert begin == pytest.approx(mission.start_epoch, abs=1.0) and end > begin
    coords = tracks[0].find(".//k:coordinates", KML).text.split()
    assert len(coords) == len(mission.vehicle_path["x"])


def test_csv_is_the_result_table_on_the_one_time_base(exported, mission):
    rows = list(csv.DictReader(open(exported["csv"])))
    assert list(rows[0]) == list(csv_columns(mission.results))
    assert [int(r["tag"]) for r in rows] == [r["tag"] for r in mission.results]
    for row, rec in zip(rows, mission.results):
        assert row["status"] == rec["status"]
        assert float(row["lat_deg"]) == rec["lat_deg"]
        for event in ("estimate", "last_heard"):
            t = float(row[f"{event}_time_s"])
            assert parse_iso_utc(row[f"{event}_utc"]) == pytest.approx(mission.start_epoch + t,
                                                                      abs=1e-3)
        assert float(row["error_m"]) >= 0.0


def test_exports_refuse_to_overwrite(exported, mission):
    d = os.path.dirname(exported["csv"])
    before = open(exported["geojson"]).read()
    with pytest.raises(FileExistsError, match="estimates.geojson"):
        write_exports(d, mission.results, mission.origin)
    assert open(exported["geojson"]).read() == before
    # without an origin only the CSV can be written
    d2 = os.path.join(d, "no_origin")
    os.makedirs(d2)
    assert set(write_exports(d2, mission.results, None)) == {"csv"}


def test_estimate_dicts_export_like_records():
    """The replay's older call: plain estimate dicts about an origin."""
    est = {"tag": 0, "time": 12.0, "x": 100.0, "y": 50.0, "cov": [400.0, 0.0, 0.0, 100.0],
           "det_cov": 4e4, "localized": False, "n_eff": 100.0, "n_updates": 3}
    doc = to_geojson([est], (-34.44, 148.72, 480.0), start_epoch=1.7724024e9)
    check_rfc7946(doc)
    props = doc["features"][0]["properties"]
    assert props["status"] == "tracking" and props["estimate_utc"].endswith("Z")
    assert props["semi_major_m"] == pytest.approx(20.0 * 2.4477, abs=0.01)
    root = ET.fromstring(to_kml([est], (-34.44, 148.72, 480.0)))
    assert root.find(".//k:Placemark/k:styleUrl", KML).text == "#tracking"
    with pytest.raises(ValueError, match="origin lat_deg"):
        to_geojson([est], (95.0, 148.72, 0.0))


def test_pulses_csv_time_base(tmp_path):
    """UNIX receiver times (detect gives the detector the recording's start) and
    seconds from the first sample (replay) give the same time_s and utc columns."""
    start = 1772402400.0
    pulse = {"tag": 1, "freq_hz": 150.05e6, "rssi_db": -70.123456789, "snr_db": 20.0,
             "noise_db": -80.0, "width_s": 0.018, "pose_valid": False}
    out = {}
    for name, t, first in (("replay", 12.25, 0.0), ("detect", start + 12.25, start)):
        path = str(tmp_path / f"{name}.csv")
        write_pulses_csv(path, [dict(pulse, time=t)], start_epoch=start, first_sample_time_s=first)
        out[name] = list(csv.DictReader(open(path)))
    assert out["replay"] == out["detect"]
    row = out["replay"][0]
    assert list(row) == list(PULSE_COLUMNS)
    assert float(row["time_s"]) == 12.25 and row["utc"] == "2026-03-01T22:00:12.250Z"
    assert row["rssi_db"] == "-70.123"                       # no 17-digit floats


def test_detect_csv_has_seconds_from_the_first_sample(tmp_path):
    from gnuradio.gyrocopter.cli.main import main as gyro
    from gnuradio.gyrocopter.recordings.recording import open_recording
    from gnuradio.gyrocopter.sim.recording import recording_paths

    rec = tmp_path / "rec"
    assert gyro(["simulate", "paper_sim", "-o", str(rec), "--duration", "4"]) == 0
    paths = recording_paths(str(rec))
    assert gyro(["detect", paths["meta"], "-o", str(tmp_path / "detect")]) == 0
    out = tmp_path / "detect" / "pulses.csv"          # detect -o DIR writes DIR/pulses.csv
    rows = list(csv.DictReader(open(out)))
    truth = json.load(open(paths["truth"]))
    start = open_recording(paths["meta"]).start_epoch
    assert rows and {"utc", "time_s"} <= set(rows[0])
    for r in rows:
        t = float(r["time_s"])
        assert 0.0 <= t <= 4.0                                # not UNIX time
        assert parse_iso_utc(r["utc"]) == pytest.approx(start + t, abs=1e-3)
        nearest = min(abs(p["time"] - t) for p in truth["pulses"] if p["tag"] == int(r["tag"]))
        assert nearest < 0.01                                 # truth.json's time base


def test_mission_cli_writes_the_exports(tmp_path):
    out = tmp_path / "m"
    cmd = [sys.executable, "-m", "gnuradio.gyrocopter.cli.main", "mission", "--fidelity", "pulse",
           "--max-time", "30", "--particles", "1000", "--quiet", "-o", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in EXPORT_FILES.values():
        assert (out / name).stat().st_size > 0
        assert str(out / name) in proc.stdout
    check_rfc7946(json.load(open(out / "estimates.geojson")))
    assert "latitude" in proc.stdout and "longitude" in proc.stdout
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert again.returncode == 2 and "--force" in again.stderr
