"""An IQ-level survey and its replay (issue 22; docs/field.md "A survey's flight
records", docs/cli.md `gyrocopter survey --fidelity iq`, `gyrocopter replay`).

A small survey, flown by `gyrocopter survey --fidelity iq`: two tags of the
default scenario, a 170 s battery with a 20 s reserve, a 30 s swap, 2000
particles, seed 3. Measured: flight 1 localizes tag3, reaches the reserve at
63 s and lands after 124 s with 22.9 s left; flight 2 resumes its record 30 s
later and localizes tag2 after 61 s (tag_flight [2, 1], 6.5 m). Each sortie's
record must be a valid flight record that replays, the second must be the
resume of the first across the swap (its UTC start 154.24 s after the first's),
and the survey's tag table must agree with the flights. The survey's replay
(`gyrocopter replay SURVEY` and `replay_survey`, each flight's tracker
starting from the previous replay's checkpoint) must detect the pulses each
sortie detected (from the record's ci16 IQ: within 0.15 us and 2.3 mdB) and
put each tag where the live survey's tracker had it at
the end, within the filter's own spread: a Mahalanobis distance in the live
estimate's covariance under 1.5. Measured over replay seeds 0-7: 0.05-0.89
(0.6-8.5 m), tag3, localized in flight 1 and tracked through flight 2, the
wider (mean 0.50); both are one draw of the same filter each, so their
difference spreads by sqrt(2) of one filter's. The live survey tracks
localized tags, as a replay does.
"""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

gyrocopter = pytest.importorskip("gnuradio.gyrocopter")
if not hasattr(gyrocopter, "pulse_detector"):
    pytest.skip("C++ pulse_detector not built", allow_module_level=True)

sys.path.insert(0, os.path.dirname(__file__))
from two_tag_scenario import write_two_tag_scenario  # noqa: E402
from gnuradio.gyrocopter.recordings.flight_record import sortie_folders  # noqa: E402
from gnuradio.gyrocopter.recordings.flight_record import read_flight_record  # noqa: E402
from gnuradio.gyrocopter.recordings.recording import open_recording  # noqa: E402
from gnuradio.gyrocopter.replay.session import replay_survey, survey_records  # noqa: E402

FLIGHT_TIME_S, RESERVE_S, SWAP_S = 170.0, 20.0, 30.0
PARTICLES = 2000
CLI = [sys.executable, "-m", "gnuradio.gyrocopter.cli.main"]


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    return write_two_tag_scenario(tmp_path_factory.mktemp("scenario"))


@pytest.fixture(scope="module")
def survey(scenario_file, tmp_path_factory):
    """The survey as `gyrocopter survey --fidelity iq` flies it: (folder, survey.json,
    each flight's mission.json)."""
    out = str(tmp_path_factory.mktemp("survey") / "s")
    proc = subprocess.run([*CLI, "survey", scenario_file, "--fidelity", "iq",
                           "--flight-time", str(FLIGHT_TIME_S), "--reserve", str(RESERVE_S),
                           "--swap", str(SWAP_S), "--max-time", "900", "--seed", "3",
                           "--particles", str(PARTICLES), "--track-after-localized",
                           "-o", out, "--json"], capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    with open(os.path.join(out, "survey.json")) as f:
        doc = json.load(f)
    assert summary["records"] == [fl["record"] for fl in doc["survey"]["flights"]]
    missions = []
    for fl in doc["survey"]["flights"]:
        with open(os.path.join(fl["record"], "mission.json")) as f:
            missions.append(json.load(f))
    return out, doc, missions, proc.stdout


def last_estimates(folder):
    """The last estimate of each tag in a flight record's estimates.jsonl."""
    _, streams, _ = read_flight_record(folder)
    return {int(e["tag"]): e for e in streams["estimates"]}


def test_each_sortie_is_a_flight_record_resumed_from_the_last(survey):
    out, doc, missions, stdout = survey
    s = doc["survey"]
    print({k: s[k] for k in ("n_flights", "airborne_s", "min_reserve_left_s", "tag_flight")},
          [(f["airborne_s"], f["reserve_left_s"]) for f in s["flights"]], doc["mean_error_m"])
    assert s["n_flights"] == 2 and s["all_localized"] and doc["all_localized"]
    folders = sortie_folders(out)
    assert folders == [f["record"] for f in s["flights"]]
    # flight 1 came home on the reserve: more than the reserve left on landing
    first, second = s["flights"]
    assert first["reserve_reached_s"] is not None
    assert first["reserve_left_s"] >= RESERVE_S
    assert first["airborne_s"] <= FLIGHT_TIME_S
    metas = []
    for folder in folders:
        meta, streams, issues = read_flight_record(folder)
        assert meta["complete"] and not issues, (folder, issues)
        assert streams["pulses"] and streams["estimates"]
        for name in ("recording.sigmf-meta", "recording.sigmf-data", "recording.tlog",
                     "checkpoint_tracker.npz", "checkpoint_planner.json"):
            assert os.path.isfile(os.path.join(folder, name)), (folder, name)
        rec = open_recording(folder)
        assert rec.tlog_path and not rec.issues, rec.issues
        metas.append(meta)
    resume = metas[1]["config"]["mission"]["resume"]
    assert resume["resumed_from"] == os.path.abspath(folders[0])
    assert resume["gap_s"] == SWAP_S
    # the second flight's receiver clock starts after the first's end and the swap, in UTC
    starts = [open_recording(f).start_epoch for f in folders]
    assert starts[1] - starts[0] == pytest.approx(resume["resumed_at_s"] + SWAP_S, abs=1e-3)
    assert resume["resumed_at_s"] == pytest.approx(first["airborne_s"], abs=0.05)
    # the survey's tags and flights agree: each tag localized once, in the flight named
    assert sorted(s["tag_flight"]) == [1, 2]
    assert [f["n_localized"] for f in s["flights"]] == [1, 1]
    for i, k in enumerate(s["tag_flight"]):
        assert missions[k - 1]["tags"][i]["localized"]
        if k > 1:
            assert not missions[k - 2]["tags"][i]["localized"]
    table = doc["results"]
    assert [r["flight"] for r in table] == s["tag_flight"]
    assert all(r["status"] == "localized" for r in table)
    assert [r["error_m"] for r in table] == pytest.approx(
        [missions[k - 1]["tags"][i]["error_m"] for i, k in enumerate(s["tag_flight"])], abs=0.01)
    assert doc["mean_error_m"] < 15.0                               # measured 6.5 m
    assert "tag  flight" in stdout


def test_the_survey_replays_to_the_live_estimates(survey, tmp_path):
    out, doc, missions, _ = survey
    s = doc["survey"]
    folders = survey_records([out])
    assert folders == sortie_folders(out)
    live = last_estimates(folders[-1])
    worst = []
    # seed 0 as `gyrocopter replay SURVEY` replays it, seed 1 through replay_survey
    proc = subprocess.run([*CLI, "replay", out, "--particles", str(PARTICLES), "--seed", "0",
                           "--no-map", "--quiet", "--json", "-o", str(tmp_path / "replay0")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with open(json.loads(proc.stdout.strip().splitlines()[-1])["file"]) as f:
        runs = [(0, json.load(f), None)]
    reps, doc1 = replay_survey(folders, str(tmp_path / "replay1"), seed=1,
                               particles=PARTICLES, map_png=False)
    runs.append((1, doc1, reps))
    for seed, rdoc, reps in runs:
        assert rdoc["survey_replay"]["n_flights"] == 2
        if reps is not None:     # the same pulses as each sortie detected
            for folder, r in zip(folders, reps):
                _, streams, _ = read_flight_record(folder)
                a = sorted((p["tag"], p["time"], p["rssi_db"]) for p in streams["pulses"])
                b = sorted((p["tag"], p["time"], p["rssi_db"]) for p in r.pulses)
                assert [x[0] for x in a] == [x[0] for x in b], folder
                # the record's IQ is ci16 (the mission's detector heard floats): measured
                # 0.15 us and 2.3 mdB at most
                assert max(abs(x[1] - y[1]) for x, y in zip(a, b)) < 1e-5, folder
                assert max(abs(x[2] - y[2]) for x, y in zip(a, b)) < 0.01, folder
        final = {r["tag"]: r["estimate"] for r in rdoc["results"]}
        for tag, est in live.items():
            rep = final[tag]
            diff = np.array([rep["x"] - est["x"], rep["y"] - est["y"]])
            d = math.sqrt(diff @ np.linalg.solve(np.reshape(est["cov"], (2, 2)), diff))
            worst.append((seed, tag, round(float(np.hypot(*diff)), 2), round(d, 3)))
        # the tag localized in flight 1 is localized in its replay's flight 1 too
        assert rdoc["survey_replay"]["tag_flight"][s["tag_flight"].index(1)] == 1
    print("replay vs live (seed, tag, m, Mahalanobis):", worst)
    assert max(w[3] for w in worst) < 1.5, worst       # measured <= 0.89 over seeds 0-7
