"""Replay inputs: SigMF metadata and data checks (defects reported, fatal errors
named), telemetry scan (late start, gaps, no overlap), GeoJSON/KML export.
No flowgraph runs here (see test_replay_session.py)."""
import json
import math
import os
import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gnuradio.gyrocopter.core.frames import geodetic_to_enu
from gnuradio.gyrocopter.core.confidence import CHI2_2DOF_95, N_SIGMA_95
from gnuradio.gyrocopter.export import covariance_ellipse, to_geojson, to_kml, write_geojson
from gnuradio.gyrocopter.recordings.recording import RecordingError, open_recording
from gnuradio.gyrocopter.recordings.telemetry_scan import scan_tlog
from gnuradio.gyrocopter.recordings.recording import recording_info
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim import scripted_track
from gnuradio.gyrocopter.sim.recording import generate_recording
from gnuradio.gyrocopter.sim.trajectory import PoseTrack
from gnuradio.gyrocopter.recordings.tlog_io import write_tlog

DURATION = 4.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("rec"))
    generate_recording(default_scenario(), out, duration_s=DURATION)
    return out


def copy_recording(src, dst):
    shutil.copytree(src, dst)
    return str(dst)


def edit_meta(rec_dir, fn):
    path = os.path.join(rec_dir, "recording.sigmf-meta")
    with open(path) as f:
        meta = json.load(f)
    fn(meta)
    with open(path, "w") as f:
        json.dump(meta, f)
    return path


def test_clean_recording_is_read_with_its_context(recording):
    sc = default_scenario()
    rec = open_recording(recording)
    assert rec.issues == []
    assert rec.samp_rate == sc.receiver.samp_rate
    assert rec.center_freq == sc.receiver.center_freq
    assert rec.n_samples == int(round(DURATION * sc.receiver.samp_rate))
    assert rec.tag_freqs == list(sc.tag_freqs)
    assert rec.rssi_offset_db == sc.receiver.full_scale_dbm
    assert rec.start_epoch == pytest.approx(sc.start_epoch)
    assert rec.origin == pytest.approx((sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m))
    assert rec.tlog_path.endswith("recording.tlog")
    # every way of naming the recording finds the same files
    for name in ("recording", "recording.sigmf-meta", "recording.sigmf-data"):
        assert open_recording(os.path.join(recording, name)).meta_path == rec.meta_path


def test_truncated_data_is_reported_and_whole_samples_kept(recording, tmp_path):
    d = copy_recording(recording, tmp_path / "r")
    data = os.path.join(d, "recording.sigmf-data")
    size = os.path.getsize(data)
    with open(data, "r+b") as f:
        f.truncate(size // 2 + 3)          # ends inside a ci16 sample
    rec = open_recording(d)
    assert rec.n_samples == (size // 2 + 3) // 4
    text = " ".join(rec.issues)
    assert "ends inside a sample" in text and data in text
    # the annotations still describe the full length: reported as a short data file
    assert "the data file is short" in text


def test_metadata_describing_more_samples_than_data(recording, tmp_path):
    d = copy_recording(recording, tmp_path / "r")
    n = open_recording(d).n_samples
    edit_meta(d, lambda m: m["captures"][0].update({"core:sample_count": n + 1000}))
    rec = open_recording(d)
    assert any(f"at least {n + 1000} samples" in i for i in rec.issues)
    assert rec.n_samples == n


def test_missing_datetime_and_extra_captures_are_reported(recording, tmp_path):
    d = copy_recording(recording, tmp_path / "r")

    def edit(m):
        del m["captures"][0]["core:datetime"]
        m["captures"].append({"core:sample_start": 10, "core:frequency": 1.0})
    edit_meta(d, edit)
    rec = open_recording(d)
    assert rec.start_epoch is None
    assert any("no core:datetime" in i for i in rec.issues)
    assert any("2 captures" in i for i in rec.issues)


@pytest.mark.parametrize("edit, message", [
    (lambda m: m["global"].pop("core:sample_rate"), "core:sample_rate"),
    (lambda m: m["global"].update({"core:datatype": "ri8"}), "core:datatype"),
    (lambda m: m["captures"][0].pop("core:frequency"), "core:frequency"),
    (lambda m: m["global"].update({"core:sample_rate": -1.0}), "core:sample_rate must be in (0"),
])
def test_unusable_metadata_raises_naming_file_and_key(recording, tmp_path, edit, message):
    d = copy_recording(recording, tmp_path / "r")
    meta = edit_meta(d, edit)
    with pytest.raises(RecordingError) as err:
        open_recording(d)
    assert message in str(err.value) and meta in str(err.value)


def test_missing_and_broken_files_are_named(recording, tmp_path):
    with pytest.raises(RecordingError, match="not found"):
        open_recording(str(tmp_path / "nothing"))
    d = copy_recording(recording, tmp_path / "r")
    os.remove(os.path.join(d, "recording.sigmf-data"))
    with pytest.raises(RecordingError, match="recording.sigmf-data"):
        open_recording(d)
    d2 = copy_recording(recording, tmp_path / "r2")
    with open(os.path.join(d2, "recording.sigmf-meta"), "w") as f:
        f.write("{not json")
    with pytest.raises(RecordingError, match="not valid JSON"):
        open_recording(d2)
    with pytest.raises(RecordingError, match="telemetry log not found"):
        open_recording(recording, tlog=str(tmp_path / "missing.tlog"))


def test_recording_info_falls_back_for_grc_validation(recording, tmp_path):
    info = recording_info(os.path.join(recording, "recording"))
    assert info.exists and info.samp_rate == open_recording(recording).samp_rate
    missing = recording_info(str(tmp_path / "later" / "recording"))
    assert not missing.exists and "not found" in missing.error
    assert missing.samp_rate > 0 and missing.tag_freqs


# -- telemetry scan -------------------------------------------------------------

def _partial_tlog(path, keep):
    sc = default_scenario()
    tr = scripted_track(sc, DURATION)
    vx, vy, vz, wz = tr.velocity(tr.time)
    m = keep(tr.time)
    sub = PoseTrack(tr.time[m], tr.x[m], tr.y[m], tr.z[m], tr.yaw[m], vx=vx[m], vy=vy[m],
                    vz=vz[m], yaw_rate=wz[m])
    write_tlog(path, sub, (sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m),
               sc.start_epoch, force=True)
    return sc


def test_scan_of_a_complete_tlog(recording):
    rec = open_recording(recording)
    scan = scan_tlog(rec.tlog_path, rec.start_epoch, rec.origin, rec.duration_s)
    tr = scripted_track(default_scenario(), DURATION)
    assert scan.issues == [] and scan.gaps == []
    assert scan.n_poses == len(tr)
    np.testing.assert_allclose(scan.poses["time"], tr.time, atol=1e-5)
    np.testing.assert_allclose(scan.poses["x"], tr.x, atol=0.05)
    assert scan.first_pose["time"] == pytest.approx(0.0, abs=1e-5)
    assert scan.covered([0.5, 2.0], 0.5).all()


def test_scan_reports_late_start_and_gap(tmp_path):
    path = str(tmp_path / "late_gap.tlog")
    sc = _partial_tlog(path, lambda t: (t >= 1.0) & ((t < 2.0) | (t > 3.0)))
    scan = scan_tlog(path, sc.start_epoch, (sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m),
                     DURATION)
    text = " ".join(scan.issues)
    assert "starts 1.0 s after the IQ" in text
    assert len(scan.gaps) == 1 and scan.gaps[0][0] == pytest.approx(2.0, abs=0.05)
    assert scan.gaps[0][1] == pytest.approx(3.0, abs=0.05)
    covered = scan.covered([0.5, 1.5, 2.5, 3.5], 0.5)
    assert covered.tolist() == [False, True, False, True]


def test_scan_reports_no_overlap_and_empty_logs(tmp_path):
    path = str(tmp_path / "t.tlog")
    sc = _partial_tlog(path, lambda t: t >= 0)
    scan = scan_tlog(path, sc.start_epoch + 3600.0, None, DURATION)
    assert any("does not overlap" in i for i in scan.issues)
    # without an origin the first GPS fix becomes one, and says so
    assert scan.origin[0] == pytest.approx(sc.origin.lat_deg, abs=1e-3)
    assert any("first GPS fix" in i for i in scan.issues)
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="empty telemetry log"):
        scan_tlog(str(empty))


# -- export ----------------------------------------------------------------------

def _estimate(tag, x, y, cov, localized=True):
    return {"tag": tag, "time": 10.0, "x": x, "y": y, "cov": list(np.ravel(cov)),
            "det_cov": float(np.linalg.det(cov)), "localized": localized, "n_eff": 100.0,
            "n_updates": 5}


def test_covariance_ellipse_axes_and_orientation():
    cov = np.array([[400.0, 150.0], [150.0, 100.0]])
    ell = covariance_ellipse(cov, n_sigma=2.0, n_points=360)
    # each outline point satisfies p^T C^-1 p = n_sigma^2
    q = np.einsum("in,ij,jn->n", ell, np.linalg.inv(cov), ell)
    np.testing.assert_allclose(q, 4.0, rtol=1e-9)
    # counter-clockwise (positive signed area), as RFC 7946 wants exterior rings
    x, y = ell
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0


def test_geojson_and_kml_are_geodetic_about_the_origin(tmp_path):
    origin = (-34.44, 148.72, 480.0)
    ests = [_estimate(0, 120.0, 840.0, [[900.0, 0.0], [0.0, 100.0]]),
            _estimate(1, -300.0, 50.0, [[50.0, 20.0], [20.0, 80.0]], localized=False)]
    gj = to_geojson(ests, origin, tag_names=["alpha", "beta"],
                    vehicle_path=([0.0, 100.0], [0.0, 100.0]))
    points = [f for f in gj["features"] if f["properties"].get("kind") == "estimate"]
    polys = [f for f in gj["features"] if f["properties"].get("kind") == "covariance_ellipse"]
    assert [p["properties"]["name"] for p in points] == ["alpha", "beta"]
    for est, pt, poly in zip(ests, points, polys):
        lon, lat = pt["geometry"]["coordinates"]
        e, n, _ = geodetic_to_enu(lat, lon, origin[2], *origin)
        assert float(e) == pytest.approx(est["x"], abs=0.01)
        assert float(n) == pytest.approx(est["y"], abs=0.01)
        ring = np.array(poly["geometry"]["coordinates"][0])
        assert (ring[0] == ring[-1]).all() and len(ring) > 10
        re, rn, _ = geodetic_to_enu(ring[:, 1], ring[:, 0], np.full(len(ring), origin[2]), *origin)
        cov = np.reshape(est["cov"], (2, 2))
        d = np.vstack([re - est["x"], rn - est["y"]])
        # the 95 % ellipse (core.confidence): Mahalanobis distance^2 = 5.991
        np.testing.assert_allclose(np.einsum("in,ij,jn->n", d, np.linalg.inv(cov), d),
                                   CHI2_2DOF_95, rtol=1e-3)
    assert points[0]["properties"]["semi_major_m"] == pytest.approx(30.0 * N_SIGMA_95, abs=0.01)
    root = ET.fromstring(to_kml(ests, origin, tag_names=["alpha", "beta"]))
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    marks = root.findall(".//k:Placemark", ns)
    assert len(marks) == 4
    coords = root.find(".//k:Point/k:coordinates", ns).text.split(",")
    assert float(coords[0]) == pytest.approx(points[0]["geometry"]["coordinates"][0], abs=1e-7)
    path = str(tmp_path / "e.geojson")
    write_geojson(path, ests, origin)
    with pytest.raises(FileExistsError):
        write_geojson(path, ests, origin)
    with pytest.raises(ValueError, match="origin"):
        to_geojson(ests, None)
    assert math.isfinite(json.load(open(path))["features"][0]["geometry"]["coordinates"][0])
