"""Recordings that stand alone (docs/sigmf.md): what sigmf_sink writes, that
it validates with the sigmf package, that the replay's reader takes mounting
offset, origin and tags from it (and its overrides win), and that malformed
metadata is an error naming the file and the key."""
import json
import os
import re

import numpy as np
import pmt
import pytest
from gnuradio import blocks, gr

from gnuradio.gyrocopter.core.version import __version__
from gnuradio.gyrocopter.pmtdict import to_pmt
from gnuradio.gyrocopter.recordings.recording import RecordingError, open_recording
from gnuradio.gyrocopter.recordings.sigmf_io import EXTENSION_FIELDS, SigMFWriter
from gnuradio.gyrocopter.sigmf_sink_block import sigmf_sink

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FS = 250e3
ORIGIN = (-35.4700, 138.4700, 120.0)


def test_extension_doc_lists_every_field_with_type_and_unit():
    text = open(os.path.join(ROOT, "docs", "sigmf.md")).read()
    found = re.findall(r"^\| `(gyrocopter:[a-z_]+)` \| ([a-z]+) \| ([^|]+) \| ([^|]+) \|", text, re.M)
    rows = {key: (where, typ.strip(), unit.strip()) for key, where, typ, unit in found}
    assert set(rows) == set(EXTENSION_FIELDS)
    for key, (typ, unit, where, _) in EXTENSION_FIELDS.items():
        assert rows[key] == (where, typ, unit)


def test_version_matches_cmake():
    cmake = open(os.path.join(ROOT, "CMakeLists.txt")).read()
    parts = [re.search(rf"set\(VERSION_{k}\s+(\d+)\)", cmake).group(1) for k in ("MAJOR", "API", "ABI")]
    assert __version__ == ".".join(parts)


def _record(base, **kw):
    """Run 0.2 s of noise through a sigmf_sink with an rx_time tag on sample 0."""
    rng = np.random.default_rng(1)
    x = (0.01 * (rng.standard_normal(int(0.2 * FS)) + 1j * rng.standard_normal(int(0.2 * FS)))).astype(np.complex64)
    t0 = 1_765_000_000.25
    tag = gr.tag_t()
    tag.offset = 0
    tag.key = pmt.intern("rx_time")
    tag.value = pmt.make_tuple(pmt.from_uint64(int(t0)), pmt.from_double(t0 - int(t0)))
    tb = gr.top_block()
    src = blocks.vector_source_c(x.tolist(), False, 1, [tag])
    calls = []

    def hw():
        calls.append(1)
        return {"mboard_id": "B200mini", "mboard_serial": "31A0F2B", "rx_subdev_name": "FE-RX1",
                "rx_antenna": "RX2"}
    sink = sigmf_sink(base, FS, 150.1e6, tag_freqs=[150.05e6, 150.15e6], hw=hw,
                      tag_names=["quoll", "possum"], gain_db=55.0, mount_offset_deg=90.0,
                      origin=ORIGIN, rssi_offset_db=-10.0, **kw)
    # the first pose gives the geolocation; a malformed one is dropped and counted
    sink._handle_pose(to_pmt({"time": 0.0, "x": "bad"}))
    sink._handle_pose(to_pmt({"time": 0.1, "x": 100.0, "y": 200.0, "z": 30.0, "yaw": 0.0}))
    sink._handle_pose(to_pmt({"time": 0.2, "x": 900.0, "y": 900.0, "z": 30.0, "yaw": 0.0}))
    tb.connect(src, sink)
    tb.run()
    return sink, calls, t0


def test_sink_writes_a_recording_that_stands_alone(tmp_path):
    sink, calls, t0 = _record(str(tmp_path / "rec" / "flight_{utc}"))
    assert calls == [1]                                      # hw read once, at start
    assert sink.n_bad_poses == 1
    assert re.search(r"flight_\d{8}T\d{6}Z\.sigmf-meta$", sink.meta_path)
    meta = json.load(open(sink.meta_path))
    g = meta["global"]
    assert g["core:recorder"] == f"gr-gyrocopter {__version__}"
    assert g["core:hw"] == "B200mini, serial 31A0F2B, FE-RX1, port RX2"
    assert g["gyrocopter:tag_freqs"] == [150.05e6, 150.15e6]
    assert g["gyrocopter:tag_names"] == ["quoll", "possum"]
    assert g["gyrocopter:gain_db"] == 55.0 and g["gyrocopter:mount_offset_deg"] == 90.0
    assert g["gyrocopter:origin"] == dict(zip(("lat_deg", "lon_deg", "alt_m"), ORIGIN))
    from gnuradio.gyrocopter.core.frames import enu_to_geodetic
    lat, lon, alt = enu_to_geodetic(100.0, 200.0, 30.0, *ORIGIN)
    lon_r, lat_r, alt_r = g["core:geolocation"]["coordinates"]
    assert (lat_r, lon_r, alt_r) == pytest.approx((float(lat), float(lon), float(alt)), abs=1e-9)
    from gnuradio.gyrocopter.core.timebase import parse_iso_utc
    assert parse_iso_utc(meta["captures"][0]["core:datetime"]) == pytest.approx(t0, abs=1e-6)
    sigmf = pytest.importorskip("sigmf")
    from sigmf import validate
    validate.validate(meta)
    assert sigmf is not None


def test_sink_never_overwrites_and_names_the_parameter(tmp_path):
    base = str(tmp_path / "flight")
    _record(base)
    with pytest.raises(FileExistsError, match="flight.sigmf-.*the Overwrite parameter"):
        _record(base)
    _record(base, force=True)


def test_sink_refuses_bad_parameters_naming_them():
    with pytest.raises(ValueError, match="origin"):
        sigmf_sink("", FS, 150e6, origin=(95.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="tag_names"):
        sigmf_sink("", FS, 150e6, tag_freqs=[150.1e6], tag_names=["a", "b"])
    with pytest.raises(ValueError, match="center_freq"):
        sigmf_sink("", FS, float("nan"))


def _bare_recording(tmp_path, extra=None, captures=None):
    base = str(tmp_path / "r")
    w = SigMFWriter(base, FS, 150.1e6, 1_765_000_000.0, extra_global=extra or {})
    w.write(np.zeros(1000, np.complex64))
    w.close()
    if captures is not None:
        meta = json.load(open(base + ".sigmf-meta"))
        meta["captures"] = captures
        json.dump(meta, open(base + ".sigmf-meta", "w"))
    return base


def test_replay_takes_offset_origin_and_tags_from_the_recording(tmp_path):
    base = _bare_recording(tmp_path, {"gyrocopter:tag_freqs": [150.05e6], "gyrocopter:tag_names": ["q"],
                                      "gyrocopter:mount_offset_deg": 45.0,
                                      "gyrocopter:origin": {"lat_deg": 10.0, "lon_deg": 20.0}})
    rec = open_recording(base)
    assert rec.mount_offset_deg == 45.0 and rec.origin == (10.0, 20.0, 0.0)
    assert rec.tag_freqs == [150.05e6] and rec.tag_names == ["q"]
    assert not any("mounting offset" in i for i in rec.issues)
    rec = open_recording(base, mount_offset_deg=-30.0, origin=(11.0, 21.0, 5.0), tag_freqs=[150.15e6, 150.2e6])
    assert rec.mount_offset_deg == -30.0 and rec.origin == (11.0, 21.0, 5.0)
    assert rec.tag_freqs == [150.15e6, 150.2e6] and rec.tag_names is None


def test_replay_reports_an_unrecorded_mounting_offset(tmp_path):
    rec = open_recording(_bare_recording(tmp_path, {"gyrocopter:tag_freqs": [150.05e6]}))
    assert rec.mount_offset_deg == 0.0
    assert any("mounting offset" in i and "--mount-offset" in i for i in rec.issues)


@pytest.mark.parametrize("extra, captures, key", [
    ({}, {"core:frequency": 1.0}, "captures"),
    ({"gyrocopter:tag_freqs": [None]}, None, "gyrocopter:tag_freqs"),
    ({"gyrocopter:time_jumps": [[1]]}, None, "gyrocopter:time_jumps"),
    ({"gyrocopter:origin": {"lon_deg": 1.0}}, None, "gyrocopter:origin.lat_deg"),
    ({"gyrocopter:mount_offset_deg": "ninety"}, None, "gyrocopter:mount_offset_deg"),
    ({}, [{"core:frequency": 150e6, "core:sample_start": "abc"}], "core:sample_start"),
], ids=["captures_object", "tag_freqs_null", "time_jumps_short", "origin_no_lat", "offset_text",
        "sample_start_text"])
def test_malformed_metadata_names_file_and_key(tmp_path, extra, captures, key):
    base = _bare_recording(tmp_path, extra, captures)
    with pytest.raises(RecordingError) as exc:
        open_recording(base)
    assert "r.sigmf-meta" in str(exc.value) and key in str(exc.value)


def test_non_utf8_metadata_names_the_file(tmp_path):
    base = _bare_recording(tmp_path)
    with open(base + ".sigmf-meta", "r+b") as f:
        f.seek(3)
        f.write(b"\xff\xfe")
    with pytest.raises(RecordingError, match="r.sigmf-meta.*UTF-8"):
        open_recording(base)
