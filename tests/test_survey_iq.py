"""An IQ-level survey and its replay (issue 22; docs/field.md "A survey's flight
records", docs/cli.md `gyrocopter survey --fidelity iq`, `gyrocopter replay`).

A small survey flown as `gyrocopter survey --fidelity iq` flies it: two tags of
the default scenario, a 170 s battery with a 20 s reserve, a 30 s swap, 2000
particles, seed 3. Measured: flight 1 localizes tag3, reaches the reserve at
63 s and lands after 124 s with 22.9 s left; flight 2 resumes its record 30 s
later and localizes tag2 after 61 s (tag_flight [2, 1], 6.5 m). Each sortie's
record must be a valid flight record that replays, the second must be the
resume of the first across the swap (its UTC start 154.24 s after the first's),
and the survey's tag table must agree with the flights. The survey's replay
(`replay_survey`, each flight's tracker starting from the previous replay's
checkpoint) must detect the pulses each sortie detected and put each tag
where the live survey's tracker had it at the end, within the filter's own
spread: Mahalanobis distance in the live estimate's covariance under 1.0
(measured, replay seeds 0-2: see test_the_survey_replays_to_the_live_estimates).
"""
import math
import os

import numpy as np
import pytest

gyrocopter = pytest.importorskip("gnuradio.gyrocopter")
if not hasattr(gyrocopter, "pulse_detector"):
    pytest.skip("C++ pulse_detector not built", allow_module_level=True)

from gnuradio.gyrocopter.core.scenario import default_scenario  # noqa: E402
from gnuradio.gyrocopter.mission.survey import (run_iq_survey, sortie_folders,  # noqa: E402
                                                survey_mean_error_m, survey_tag_records)
from gnuradio.gyrocopter.recordings.flight_record import read_flight_record  # noqa: E402
from gnuradio.gyrocopter.recordings.recording import open_recording  # noqa: E402
from gnuradio.gyrocopter.replay.session import replay_survey, survey_records  # noqa: E402

FLIGHT_TIME_S, RESERVE_S, SWAP_S = 170.0, 20.0, 30.0
PARTICLES = 2000


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    sc = default_scenario()
    sc = sc.replace(tags=sc.tags[2:4], name="two_tags")
    out = str(tmp_path_factory.mktemp("survey"))
    results, s = run_iq_survey(sc, FLIGHT_TIME_S, out, reserve_s=RESERVE_S, swap_s=SWAP_S,
                               seed=3, max_time_s=900.0, track_after_localized=True,
                               tracker_overrides={"n_particles": PARTICLES})
    return sc, out, results, s


def last_estimates(folder):
    """The last estimate of each tag in a flight record's estimates.jsonl."""
    _, streams, _ = read_flight_record(folder)
    return {int(e["tag"]): e for e in streams["estimates"]}


def test_each_sortie_is_a_flight_record_resumed_from_the_last(survey):
    sc, out, results, s = survey
    print({k: s[k] for k in ("n_flights", "airborne_s", "min_reserve_left_s", "tag_flight")},
          [(f["airborne_s"], f["reserve_left_s"]) for f in s["flights"]],
          survey_mean_error_m(results, s["tag_flight"]))
    assert s["n_flights"] == 2 and s["all_localized"]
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
    assert starts[1] - starts[0] == pytest.approx(
        resume["resumed_at_s"] + SWAP_S, abs=1e-3)
    assert resume["resumed_at_s"] == pytest.approx(first["airborne_s"], abs=0.05)
    # the survey's tags and flights agree: each tag localized once, in the flight named
    assert sorted(f for f in s["tag_flight"]) == [1, 2]
    assert [f["n_localized"] for f in s["flights"]] == [1, 1]
    for i, k in enumerate(s["tag_flight"]):
        assert results[k - 1].tags[i]["localized"]
        if k > 1:
            assert not results[k - 2].tags[i]["localized"]
    table = survey_tag_records(results, s["tag_flight"], s["flights"])
    assert [r["flight"] for r in table] == s["tag_flight"]
    assert all(r["status"] == "localized" for r in table)
    assert survey_mean_error_m(results, s["tag_flight"]) < 15.0       # measured 6.5 m


def test_the_survey_replays_to_the_live_estimates(survey, tmp_path):
    sc, out, results, s = survey
    folders = survey_records([out])
    assert folders == sortie_folders(out)
    live = last_estimates(folders[-1])
    worst = []
    for seed in (0, 1):
        reps, doc = replay_survey(folders, str(tmp_path / f"replay{seed}"), seed=seed,
                                  particles=PARTICLES, map_png=False)
        assert doc["survey_replay"]["n_flights"] == 2
        # the same pulses as each sortie detected (the same IQ through the same detector)
        for folder, r in zip(folders, reps):
            _, streams, _ = read_flight_record(folder)
            a = sorted((p["tag"], round(p["time"], 6)) for p in streams["pulses"])
            b = sorted((p["tag"], round(p["time"], 6)) for p in r.pulses)
            assert a == b, folder
        final = reps[-1].final
        for tag, est in live.items():
            rep = final[tag]
            diff = np.array([rep["x"] - est["x"], rep["y"] - est["y"]])
            d = math.sqrt(diff @ np.linalg.solve(np.reshape(est["cov"], (2, 2)), diff))
            worst.append((seed, tag, round(float(np.hypot(*diff)), 2), round(d, 3)))
        # the tag localized in flight 1 is localized in its replay too
        assert doc["survey_replay"]["tag_flight"][s["tag_flight"].index(1)] == 1
    print("replay vs live (seed, tag, m, Mahalanobis):", worst)
    assert max(w[3] for w in worst) < 1.0, worst
