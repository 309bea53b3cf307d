"""Endurance (issue 22): the planner's flight-time budget and reserve, and a survey
of sorties with battery swaps (mission/survey.py, `gyrocopter survey`)."""
import json
import subprocess
import sys

import numpy as np
import pytest

from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.mission.pulse_engine import run_mission
from gnuradio.gyrocopter.mission.survey import run_survey
from gnuradio.gyrocopter.planning.planner import Planner

CLI = [sys.executable, "-m", "gnuradio.gyrocopter.cli.main"]


def pose(t, x, y):
    return {"time": t, "x": x, "y": y, "z": 50.0, "yaw": 0.0, "vx": 0.0, "vy": 0.0, "vz": 0.0,
            "yaw_rate": 0.0}


def test_the_planner_flies_home_when_the_reserve_would_be_reached():
    pl = Planner(area=(0.0, 2000.0, 0.0, 2000.0), flight_time_s=300.0, reserve_s=60.0,
                 speed=10.0)
    pl.setpoint(pose(0.0, 100.0, 100.0), 0.0)            # home, the sortie starts
    # 1000 m from home (100 s back): 300 - t - 100 <= 60 from t = 140 s
    sp = pl.setpoint(pose(139.0, 100.0, 1100.0), 139.0)
    assert sp["mode"] == "search" and pl.reserve_since is None
    sp = pl.setpoint(pose(141.0, 100.0, 1100.0), 141.0)
    assert sp["mode"] == "return" and pl.reserve_since == 141.0
    sp = pl.setpoint(pose(146.0, 100.0, 1100.0), 146.0)  # latched; heading home (south)
    assert sp["mode"] == "return" and sp["vy"] == pytest.approx(-10.0)
    assert pl.reserve_left_s(np.array([100.0, 1100.0]), 141.0) == pytest.approx(59.0)
    assert not pl.sortie_over
    sp = pl.setpoint(pose(250.0, 100.0, 101.0), 250.0)  # home again: hold, sortie over
    assert sp["mode"] == "hold" and pl.sortie_over
    pl.new_sortie(260.0)                                 # a fresh battery
    assert not pl.sortie_over and pl.flight_time_left_s(260.0) == pytest.approx(300.0)
    # the autopilot's own figure wins when lower
    pl.update_battery(270.0, 50.0)
    assert pl.flight_time_left_s(280.0) == pytest.approx(40.0)
    assert pl.setpoint(pose(280.0, 100.0, 400.0), 280.0)["mode"] == "return"


def test_without_a_budget_the_planner_never_returns_for_a_reserve():
    pl = Planner(area=(0.0, 2000.0, 0.0, 2000.0))
    pl.setpoint(pose(0.0, 100.0, 100.0), 0.0)
    assert pl.setpoint(pose(5000.0, 100.0, 1900.0), 5000.0)["mode"] == "search"
    assert pl.flight_time_left_s(5000.0) is None


def fly_survey(seed):
    # Algorithm 1: 400 s batteries are not enough for its mission here. (The informative
    # planner, the default, localizes every tag within one 400 s battery; with shorter
    # ones its sorties after the first swap localize nothing yet: a known limitation,
    # docs/planner.md "Endurance".)
    return run_survey(default_scenario(), flight_time_s=400.0, reserve_s=60.0, swap_s=60.0,
                      seed=seed, planner_mode="continuous",
                      tracker_overrides={"n_particles": 2000})


COMPARED_SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def surveys():
    return {seed: fly_survey(seed) for seed in COMPARED_SEEDS}


@pytest.fixture(scope="module")
def survey(surveys):
    return surveys[0]


def test_a_survey_flies_sorties_until_every_tag_is_localized(survey):
    result, s = survey
    assert s["all_localized"] and result.all_localized
    assert s["n_flights"] >= 2                      # one battery is not enough here
    landed = s["flights"][:-1]                      # the last one ends with the survey
    assert all(f["reserve_left_s"] >= 60.0 for f in landed), landed
    assert all(f["reserve_reached_s"] is not None for f in landed)
    assert all(f["airborne_s"] <= 400.0 for f in s["flights"])
    assert sorted(set(s["tag_flight"])) == list(range(1, s["n_flights"] + 1))[:len(set(s["tag_flight"]))]


def test_a_survey_finds_the_tags_as_well_as_one_endless_flight(surveys):
    """Mean error over three seeds within 3 m of the single flights' with the same
    planner (Algorithm 1; the issue's
    bench target, which is also a mean over seeds: one seed's error moves by
    several metres with one tag, e.g. seed 0: 6.5 or 16.0 m as one pulse's noise
    scale differs); the survey's extra airborne time (the flights home and back
    out) is measured, not bounded here: 1.41 x on paper_sim with 400 s batteries,
    above the issue's 1.3 x target for its survey scenario (docs/planner.md
    "Endurance")."""
    survey_errors, single_errors = [], []
    for seed, (result, s) in surveys.items():
        single = run_mission(default_scenario(), seed=seed, planner_mode="continuous",
                             tracker_overrides={"n_particles": 2000})
        assert single.all_localized and result.all_localized
        print(f"seed {seed}: survey {s['n_flights']} flights, {s['airborne_s']:.0f} s "
              f"airborne, error {result.mean_error_m:.1f} m; single flight "
              f"{single.mission_time_s:.0f} s, error {single.mean_error_m:.1f} m")
        # the sorties fly home and back out: more airborne time than one flight, never less
        assert single.mission_time_s < s["airborne_s"]
        survey_errors.append(result.mean_error_m)
        single_errors.append(single.mean_error_m)
    assert np.mean(survey_errors) <= np.mean(single_errors) + 3.0


def test_the_survey_command_prints_each_tags_flight(tmp_path):
    proc = subprocess.run([*CLI, "survey", "--flight-time", "400", "--swap", "60",
                           "--planner", "continuous",
                           "--particles", "2000", "-o", str(tmp_path / "s"), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["all_localized"] and summary["n_flights"] >= 2
    assert "tag  flight" in proc.stdout and "left on landing" in proc.stdout
    with open(tmp_path / "s" / "survey.json") as f:
        d = json.load(f)
    assert [r["flight"] for r in d["results"]] == summary["tag_flight"]
    assert summary["localized_per_flight"] == [
        sum(1 for f in summary["tag_flight"] if f == k) for k in range(1, summary["n_flights"] + 1)]
    assert "localized" in proc.stdout.splitlines()[-3]
    short = subprocess.run([*CLI, "survey", "--flight-time", "120", "--reserve", "30",
                            "--sortie-choice", "--max-time", "20", "--particles", "500",
                            "-o", str(tmp_path / "c"), "--json"],
                           capture_output=True, text=True, timeout=600)
    assert short.returncode == 0, short.stderr
    assert json.loads(short.stdout.strip().splitlines()[-1])["n_flights"] == 1
    bad = subprocess.run([*CLI, "survey", "--flight-time", "50", "--reserve", "60"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "reserve_s" in bad.stderr


def test_the_commander_reports_the_battery_and_the_planner_block_announces_the_reserve():
    """BATTERY_STATUS -> the commander's status port -> the planner block's budget;
    the reserve sends the vehicle home with one STATUSTEXT for the ground station."""
    import pmt
    from gnuradio import gr

    from gnuradio.gyrocopter import planner
    from gnuradio.gyrocopter.mavlink.commander import battery_report
    from gnuradio.gyrocopter.mavlink.link import dialect
    from gnuradio.gyrocopter.message_collector import message_collector
    from gnuradio.gyrocopter.pmtdict import to_pmt
    m = dialect()
    msg = m.MAVLink_battery_status_message(0, 0, 0, 0, [15800] + [65535] * 9, 1800, 500, -1,
                                           72, 95, 1)
    assert battery_report(msg) == {"time_left_s": 95.0, "remaining_pct": 72.0, "voltage_v": 15.8}
    assert battery_report(m.MAVLink_battery_status_message(
        0, 0, 0, 0, [0] * 10, 0, 0, -1, 120, 0, 0)) is None           # 120 % is no battery
    blk = planner(area=(0.0, 2000.0, 0.0, 2000.0), flight_time_s=1000.0, reserve_s=60.0,
                  watchdog=False)
    gcs = message_collector()
    setpoints = message_collector()
    tb = gr.top_block()
    tb.msg_connect(blk, "gcs", gcs, "in")
    tb.msg_connect(blk, "setpoints", setpoints, "in")
    tb.start()
    post = blk.to_basic_block()._post
    import time

    def wait_for(condition):                 # poll: never the order of two ports
        deadline = time.monotonic() + 30
        while not condition() and time.monotonic() < deadline:
            time.sleep(0.02)
    post(pmt.intern("pose"), to_pmt(pose(0.0, 100.0, 100.0)))
    post(pmt.intern("pose"), to_pmt(pose(10.0, 100.0, 900.0)))
    wait_for(lambda: len(setpoints.items) == 2)
    # the autopilot says 120 s left: 800 m home at 10 m/s leaves 40 s < 60 s
    post(pmt.intern("status"), to_pmt({"state": "engaged", "battery": battery_report(
        m.MAVLink_battery_status_message(0, 0, 0, 0, [15800] + [65535] * 9, 1800, 500, -1,
                                         40, 120, 1))}))
    wait_for(lambda: blk.n_status == 1)
    for k in range(5):
        post(pmt.intern("pose"), to_pmt(pose(11.0 + k, 100.0, 900.0)))
    wait_for(lambda: len(setpoints.items) == 7 and len(gcs.items) == 1)
    tb.stop()
    tb.wait()
    modes = [s["mode"] for s in setpoints.items]
    assert modes[:2] == ["search", "search"] and modes[-1] == "return", modes
    assert [g["text"] for g in gcs.items] == ["gyrocopter: flight-time reserve reached, flying home"]


def test_with_short_batteries_the_sortie_choice_finishes_the_survey_above_the_reserve():
    """survey_ring with 140 s batteries (112 s at cruise with the gyration, 30 s reserve:
    ~6 s at a tag 380 m out after the flights out and home). The planner reads the
    battery at the drain of the flight home; 120 s batteries, for which the sortie choice
    once finished what every tag a target did not, reach no tag and come back with the
    reserve at that drain (96 - 30 s < 76 s out and back), and finish neither way in 12
    flights (the advantage came from the reading at the drain of the moment, which
    landed up to 2.2 s under the reserve). Measured, seed 1: 5 flights both ways, tags by
    flights 2, 4, 3, 3, 5, 2 with the choice (docs/planner.md "Endurance")."""
    from gnuradio.gyrocopter.core.scenario import load_scenario

    def fly(choice):
        return run_survey(load_scenario("survey_ring"), flight_time_s=140.0, reserve_s=30.0,
                          swap_s=60.0, seed=1, max_flights=8,
                          tracker_overrides={"n_particles": 2000},
                          planner_kwargs={"sortie_choice": choice})
    result, s = fly(True)
    _, without = fly(False)
    print(f"survey_ring, 140 s batteries: {s['n_flights']} flights, tag flights "
          f"{s['tag_flight']}; every tag a target: {without['n_flights']} flights, "
          f"{without['tag_flight']}")
    assert s["all_localized"] and result.all_localized and without["all_localized"]
    later = {f for f in s["tag_flight"] if f >= 2}
    assert len(later) >= 3, s["tag_flight"]        # measured 4 sorties after the first
    for survey in (s, without):
        assert all(f["reserve_left_s"] >= 30.0 for f in survey["flights"][:-1]), survey["flights"]


def test_the_planner_block_takes_the_sortie_choice():
    from gnuradio.gyrocopter import planner
    blk = planner(area=(0.0, 2000.0, 0.0, 2000.0), flight_time_s=300.0, watchdog=False,
                  sortie_choice=True)
    assert blk.planner.sortie_choice is True
    assert planner(watchdog=False).planner.sortie_choice is False
