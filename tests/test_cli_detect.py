"""`gyrocopter detect` and `gyrocopter demo` end to end on a short simulated recording."""
import csv
import json
import os

import pytest

from gnuradio.gyrocopter.cli.main import main as gyro
from gnuradio.gyrocopter.sim.recording import recording_paths


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec")
    assert gyro(["simulate", "paper_sim", "-o", str(out), "--duration", "8"]) == 0
    return recording_paths(str(out))


def last_json(capsys):
    lines = [l for l in capsys.readouterr().out.splitlines() if l.strip()]
    return json.loads(lines[-1])


def test_detect_finds_the_detectable_pulses(recording, tmp_path, capsys):
    out_csv = tmp_path / "pulses.csv"                 # -o names the folder
    assert gyro(["detect", recording["meta"], "-o", str(tmp_path), "--json"]) == 0
    summary = last_json(capsys)
    with open(recording["truth"]) as f:
        truth = json.load(f)
    detectable = [p for p in truth["pulses"] if p["emitted"] and p["detected"]]
    assert summary["pulses"] >= 0.9 * len(detectable)
    assert summary["pulses"] <= len([p for p in truth["pulses"] if p["emitted"]]) + 1
    with open(out_csv) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == summary["pulses"]
    assert {"tag", "utc", "time_s", "rssi_db", "snr_db", "pose_valid"} <= set(rows[0])
    # tags are indices into the recording's tag list
    assert {int(r["tag"]) for r in rows} <= set(range(len(truth["tag_freqs"])))


def test_detect_refuses_to_overwrite(recording, tmp_path, capsys):
    out_csv = tmp_path / "pulses.csv"
    out_csv.write_text("keep me\n")
    assert gyro(["detect", recording["meta"], "-o", str(tmp_path)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    assert out_csv.read_text() == "keep me\n"


def test_detect_names_a_missing_file(tmp_path, capsys):
    missing = tmp_path / "nothing.sigmf-meta"
    assert gyro(["detect", str(missing)]) == 2
    assert "nothing.sigmf-meta" in capsys.readouterr().err


def test_demo_runs_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = gyro(["demo", "-o", str(out), "--duration", "6", "--json"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err[-3000:]
    summary = json.loads([l for l in captured.out.splitlines() if l.strip()][-1])
    assert summary["detector"]["detection_rate"] >= 0.9
    with open(summary["mission_json"]) as f:
        mission = json.load(f)
    assert os.path.isfile(out / "mission" / "mission_map.png")
    assert mission  # the mission's own tests check its content
    # a second demo into the same, now non-empty, folder is refused
    assert gyro(["demo", "-o", str(out), "--duration", "6"]) == 2
