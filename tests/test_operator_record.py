"""The pre-flight check and the operator's actions in the flight record, and the
operator's page at ground-station level (docs/field.md "The flight record",
docs/web_map.md "Operator"): check.json written atomically with its verdict in
flight.json, actions.jsonl with the flight's UTC (web_map -> flight_record),
`gyrocopter fly` running the check first and not flying on a fail; per channel
the detector's noise floor and settings (channel_state, also through the
monitor), the vehicle's flight time left counted down from the planner's
budget; over plain Python and in headless chromium."""
import contextlib
import json
import os
import sys
import time

import pmt
import pytest

from gnuradio.gyrocopter.core.messages import MessageError
from gnuradio.gyrocopter.recordings.flight_record import FlightRecord, action_entry, \
    check_result, read_flight_record, record_paths
from gnuradio.gyrocopter.web import Feed
from gnuradio.gyrocopter.web.feed import check_detector_settings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_web_actions import ORIGIN, T0, TOKEN, poll_until, post, pulse, serving  # noqa: E402
from test_web_map import _chrome, wait_for  # noqa: E402

DETECTOR = {"pulse_width_s": 0.018, "freq_tolerance_hz": 2000.0, "threshold_db": 0.0,
            "false_alarms_per_hour": 6.0, "min_width_factor": 0.5, "max_width_factor": 2.0}


def check_json(status="warn"):
    items = [{"group": "radio", "item": "streaming", "status": "pass", "detail": "ok"},
             {"group": "vehicle", "item": "battery", "status": "pass", "detail": "96 %"}]
    if status != "pass":
        items.append({"group": "radio", "item": "channel tag2", "status": status,
                      "detail": "CW 150.0805 MHz"})
    counts = {s: sum(1 for i in items if i["status"] == s) for s in ("pass", "warn", "fail")}
    return {"status": status, "items": items, "counts": counts, "utc": "2026-03-01T21:55:00Z",
            "site": "example"}


def channel_state(tag, t, noise_db=-101.5, masked_cells=0, **extra):
    return dict({"tag": tag, "time": t, "detecting": True, "masked": masked_cells > 0,
                 "masked_cells": masked_cells, "pulses": 4, "pulses_last_s": 1,
                 "rejected_events": 2, "false_alarm_budget_used": 0.25, "noise_db": noise_db},
                **extra)


# -- the flight record: check.json and actions.jsonl -------------------------------------

def test_the_check_is_written_atomically_with_its_verdict_in_flight_json(tmp_path):
    rec = FlightRecord(tmp_path / "f")
    assert rec.write_check(check_json("warn"), source="/checks/check.json")
    paths = record_paths(tmp_path / "f")
    with open(paths["check"]) as f:
        assert json.load(f) == check_json("warn")
    assert not [n for n in os.listdir(tmp_path / "f") if ".tmp" in n]      # renamed in place
    with open(paths["meta"]) as f:
        meta = json.load(f)
    assert meta["check"] == {"status": "warn", "counts": {"pass": 2, "warn": 1, "fail": 0},
                             "utc": "2026-03-01T21:55:00Z", "source": "/checks/check.json"}
    assert meta["files"]["check"] == "check.json"
    rec.close()
    log = open(paths["log"]).read()
    assert "pre-flight check: warn (2 pass, 1 warn, 0 fail) from /checks/check.json" in log


@pytest.mark.parametrize("bad, says", [
    ([1, 2], "must be a JSON object"),
    ({**check_json(), "status": "ok"}, "key 'status'"),
    ({**check_json(), "items": []}, "key 'items'"),
    ({**check_json(), "items": [{"item": "GPS", "status": "maybe"}]}, "items[0]"),
    ({**check_json("fail"), "status": "pass"}, "its items say 'fail'"),
])
def test_a_malformed_check_is_refused_naming_the_key_and_nothing_is_written(tmp_path, bad, says):
    rec = FlightRecord(tmp_path / "f")
    with pytest.raises(ValueError, match=says.replace("[", r"\[").replace("]", r"\]")):
        rec.write_check(bad, source="check.json")
    assert not os.path.exists(record_paths(tmp_path / "f")["check"]) and rec.check is None
    rec.close()


def test_actions_are_written_with_the_flight_utc_and_bad_ones_refused(tmp_path):
    rec = FlightRecord(tmp_path / "f")
    action = {"action": "forget", "tag": 1, "text": "operator: forget tag1", "unix_s": T0 + 86400.0,
              "flight_time": T0 + 12.0, "flight_utc": "2026-03-01T22:00:12.000Z"}
    assert rec.action(action)
    assert rec.action({"action": "pause", "text": "operator: pause", "unix_s": T0, "id": 3})
    for bad, says in (({"action": "fly_away"}, "key 'action'"),
                      ({"action": "forget", "tag": -1}, "key 'tag'"),
                      ({"action": "forget", "tag": True}, "key 'tag'"),
                      ({"action": "pause", "flight_time": float("nan")}, "key 'flight_time'"),
                      ({"action": "pause", "flight_utc": 5}, "key 'flight_utc'"),
                      ({"action": "pause", "id": -2}, "key 'id'"), ("pause", "expected a dict")):
        with pytest.raises(ValueError, match=says):
            rec.action(bad)
    rec.close()
    meta, streams, issues = read_flight_record(tmp_path / "f")
    assert not issues and meta["counts"]["actions"] == 2
    assert streams["actions"] == [dict(action), {
        "action": "pause", "tag": None, "unix_s": T0, "flight_time": None, "flight_utc": None,
        "text": "operator: pause", "id": 3}]
    log = open(record_paths(tmp_path / "f")["log"]).read()
    assert "operator action: operator: forget tag1 (flight 2026-03-01T22:00:12.000Z)" in log
    assert action_entry(dict(action, tag=1.0))["tag"] == 1


def test_the_block_copies_the_check_and_refuses_a_bad_check_file(tmp_path):
    from gnuradio.gyrocopter.flight_record_block import flight_record
    good = tmp_path / "check.json"
    good.write_text(json.dumps(check_json("pass")))
    rec = flight_record(100e3, 150e6, folder=str(tmp_path / "f"), record_iq=False,
                        check_file=str(good))
    rec.stop()
    meta, _, _ = read_flight_record(tmp_path / "f")
    assert meta["check"]["status"] == "pass" and meta["check"]["source"] == str(good)
    with open(record_paths(tmp_path / "f")["check"]) as f:
        assert json.load(f) == check_json("pass")
    (tmp_path / "torn.json").write_text('{"status": "pa')
    (tmp_path / "wrong.json").write_text(json.dumps({**check_json("fail"), "status": "pass"}))
    for name, says in (("torn.json", "not JSON"), ("wrong.json", "its items say"),
                       ("missing.json", "No such file")):
        with pytest.raises(ValueError, match=f"check_file: .*{name}.*{says}"):
            flight_record(100e3, 150e6, folder=str(tmp_path / name), record_iq=False,
                          check_file=str(tmp_path / name))
        assert not os.path.exists(tmp_path / name / "flight.json")      # stopped before it


def test_an_action_on_the_page_reaches_the_flight_record_with_the_flight_utc(tmp_path):
    from gnuradio import gr
    from gnuradio.gyrocopter.flight_record_block import flight_record_messages
    from gnuradio.gyrocopter.pmtdict import to_pmt
    from gnuradio.gyrocopter.web.actions import TOKEN_HEADER
    from gnuradio.gyrocopter.web_map_block import web_map
    token_file = tmp_path / "token"
    token_file.write_text(TOKEN + "\n")
    wm = web_map(*ORIGIN, port=0, tag_freqs=[150.02e6, 150.05e6], actions=True,
                 token_file=str(token_file))
    record = FlightRecord(tmp_path / "f", streams=("actions",))
    rec = flight_record_messages(record)
    tb = gr.top_block()
    tb.msg_connect(wm, "actions", rec, "actions")
    tb.start()
    try:
        wm._on_pulse(to_pmt(pulse(0, T0 + 42.5, 150.0201e6)))       # the flight clock: 42.5 s in
        assert post(wm.url, {"action": "reset", "tag": 1})[0] == 401            # refused: not recorded
        status, reply = post(wm.url, {"action": "reset", "tag": 1}, {TOKEN_HEADER: TOKEN})
        assert status == 200 and reply["flight_utc"] == "2026-03-01T22:00:42.500Z"
        poll_until(lambda: record.counts["actions"] == 1, what="the action in the record")
        rec._post(pmt.intern("actions"), to_pmt({"action": "fly_away"}))     # malformed: dropped
        poll_until(lambda: rec.n_dropped == 1, what="the malformed action dropped")
    finally:
        tb.stop()
        tb.wait()
        wm.close()
    record.close()
    _, streams, _ = read_flight_record(tmp_path / "f")
    (entry,) = streams["actions"]
    assert entry["action"] == "reset" and entry["tag"] == 1
    assert entry["flight_time"] == T0 + 42.5 and entry["flight_utc"] == "2026-03-01T22:00:42.500Z"
    assert entry["text"] == "operator: reset tag1"


# -- gyrocopter fly: the check first, into the flight's folder ------------------------------

def test_fly_runs_the_check_into_the_flight_folder_and_does_not_fly_on_a_fail(tmp_path, capsys):
    from gnuradio.gyrocopter.cli.main import main
    from gnuradio.gyrocopter.mavlink.simulated_vehicle import MavlinkVehicle
    from test_mavlink_vehicle import free_udp_port
    port = free_udp_port()
    vehicle = MavlinkVehicle(connections=(f"udpin:127.0.0.1:{port}",), gps_fix=1)
    vehicle.start()
    try:
        rc = main(["fly", "example", "--radio", "sim", "--link", f"udpout:127.0.0.1:{port}",
                   "--heartbeat-wait", "3", "-o", str(tmp_path / "flight")])
    finally:
        vehicle.stop()
    out = capsys.readouterr().out
    assert rc == 1 and "not flying" in out
    with open(tmp_path / "flight" / "check.json") as f:
        result = json.load(f)
    assert result["status"] == "fail"
    assert [i["item"] for i in result["items"] if i["status"] == "fail"] == ["GPS"]
    names = set(os.listdir(tmp_path / "flight"))
    assert {"check.json", "check.txt", "scan.png"} <= names
    assert "command.txt" not in names and "gyrocopter_b200mini.py" not in names     # not flown


def test_fly_refuses_a_failed_earlier_check(tmp_path, capsys):
    from gnuradio.gyrocopter.cli.main import main
    failed = tmp_path / "check.json"
    failed.write_text(json.dumps(check_json("fail")))
    assert main(["fly", "example", "--dry-run", "--check-file", str(failed), "-o",
                 str(tmp_path / "flight")]) == 1
    assert "not flying" in capsys.readouterr().out
    assert not os.path.exists(tmp_path / "flight" / "command.txt")


# -- the page: channels, detector, flight time left -----------------------------------------

def test_channel_rows_carry_the_noise_floor_and_bad_states_are_dropped():
    feed = Feed(ORIGIN, tag_names=["possum", "quoll"], tag_freqs=[150.02e6, 150.05e6],
                detector=DETECTOR)
    snap = feed.snapshot()
    assert [c["name"] for c in snap["channels"]] == ["possum", "quoll"]
    assert snap["channels"][1]["time"] is None and snap["channels"][1]["noise_db"] is None
    assert snap["detector"] == DETECTOR
    assert feed.publish("channel_state", channel_state(0, T0 + 3.0)) is None     # folded in
    feed.publish("channel_state", channel_state(1, T0 + 3.0, noise_db=-97.0, masked_cells=48))
    feed.publish("pose", {"time": T0 + 5.0, "x": 0.0, "y": 0.0, "z": 30.0, "yaw": 0.0})
    ch0, ch1 = feed.snapshot()["channels"]
    assert ch0["noise_db"] == -101.5 and not ch0["masked"] and ch0["age_s"] == pytest.approx(2.0)
    assert ch1["masked"] and ch1["masked_cells"] == 48 and ch1["freq_hz"] == 150.05e6
    assert ch0["false_alarm_budget_used"] == 0.25 and ch0["pulses_last_s"] == 1
    for bad in (channel_state(0, T0, noise_db=float("nan")), channel_state(0, T0, noise_db=500.0),
                channel_state(0, T0, masked=True), channel_state(70, T0),
                dict(channel_state(0, T0), false_alarm_budget_used=-1.0),
                {k: v for k, v in channel_state(0, T0).items() if k != "noise_db"}):
        feed.publish("channel_state", bad)
    assert feed.n_dropped == 6 and feed.snapshot()["channels"][0]["noise_db"] == -101.5
    assert feed.publish("pulse", channel_state(0, T0)) is None and feed.n_dropped == 7  # wrong port


@pytest.mark.parametrize("bad, says", [({"pulse_width_s": 0.0}, "pulse_width_s"),
                                       ({"threshold_db": float("inf")}, "threshold_db"),
                                       ({"fold_pulses": True}, "fold_pulses"),
                                       ({"gain": 3.0}, "unknown setting")])
def test_detector_settings_are_checked_where_they_enter(bad, says):
    with pytest.raises(ValueError, match=says):
        check_detector_settings(dict(DETECTOR, **bad))


def planner_state(**extra):
    return dict({"paused": False, "held": False, "chosen": -1, "set_aside": [], "silent": [],
                 "choice_ended": ""}, **extra)


def test_flight_time_left_counts_down_from_the_planners_budget():
    feed = Feed(ORIGIN)
    assert feed.snapshot()["vehicle"]["flight_time_left_s"] is None
    feed.update_vehicle({"state": "engaged", "battery": {"time_left_s": 700.0,
                                                         "remaining_pct": 64.0}})
    v = feed.snapshot()["vehicle"]
    assert v["flight_time_left_s"] == 700.0 and v["flight_time_left_from"] == "battery"
    assert v["battery_pct"] == 64.0
    assert feed.update_planner(planner_state(flight_time_left_s=600.0, budget_time=T0 + 10.0))
    feed.publish("pose", {"time": T0 + 70.0, "x": 0.0, "y": 0.0, "z": 30.0, "yaw": 0.0})
    v = feed.snapshot()["vehicle"]
    assert v["flight_time_left_s"] == pytest.approx(540.0) and v["flight_time_left_from"] == "planner"
    feed.publish("pose", {"time": T0 + 900.0, "x": 0.0, "y": 0.0, "z": 30.0, "yaw": 0.0})
    assert feed.snapshot()["vehicle"]["flight_time_left_s"] == 0.0          # never negative
    for bad in (planner_state(flight_time_left_s=float("nan"), budget_time=T0),
                planner_state(flight_time_left_s=-1.0, budget_time=T0),
                planner_state(flight_time_left_s=60.0),                      # no budget_time
                planner_state(flight_time_left_s=1e9, budget_time=T0)):
        assert feed.update_planner(bad) is False
    assert feed.n_dropped == 4


def test_the_planner_block_reports_its_flight_time_left_every_few_seconds():
    from gnuradio import blocks, gr
    from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt
    from gnuradio.gyrocopter.planner_block import BUDGET_PERIOD_S, planner
    pl = planner(mode="continuous", area=(0.0, 1000.0, 0.0, 1000.0), n_tags=1, watchdog=False,
                 flight_time_s=600.0, reserve_s=60.0)
    sink = blocks.message_debug()
    tb = gr.top_block()
    tb.msg_connect(pl, "state", sink, "store")
    tb.start()
    try:
        for k in range(0, 121):                   # 12 s of poses at 10 Hz from t = 100 s
            pl._on_pose(to_pmt({"time": 100.0 + 0.1 * k, "x": 500.0, "y": 500.0, "z": 30.0,
                                "yaw": 0.0}))
        poll_until(lambda: sink.num_messages() >= 3, what="three budget reports")
    finally:
        tb.stop()
        tb.wait()
    states = [from_pmt(sink.get_message(i)) for i in range(sink.num_messages())]
    times = [s["budget_time"] for s in states]
    assert times[0] == pytest.approx(100.0) and len(states) == 3
    assert all(b - a >= BUDGET_PERIOD_S - 1e-6 for a, b in zip(times, times[1:]))
    for s in states:                              # the budget less the sortie's flight time
        assert s["flight_time_left_s"] == pytest.approx(600.0 - (s["budget_time"] - 100.0))
        assert s["paused"] is False and s["chosen"] == -1


def test_the_monitor_hands_channel_states_to_its_page():
    from gnuradio.gyrocopter.monitor_state import MonitorState
    from gnuradio.gyrocopter.web import serve_monitor
    state = MonitorState()
    link = serve_monitor(state, ",".join(str(v) for v in ORIGIN), port=0)
    try:
        assert state.ingest(json.dumps(channel_state(2, T0 + 1.0, noise_db=-99.0)).encode()) \
            == "channel_state"
        bad = json.dumps(dict(channel_state(2, T0), masked_cells=-3)).encode()
        assert state.ingest(bad) is None and state.bad_reasons["invalid"] == 1
        snap = json.loads(__import__("urllib.request").request.urlopen(
            link.url + "status", timeout=5).read())
        (ch,) = snap["channels"]
        assert ch["tag"] == 2 and ch["noise_db"] == -99.0 and snap["detector"] is None
    finally:
        link.close()


def test_channels_detector_and_flight_time_left_in_headless_chromium():
    feed = Feed(ORIGIN, tag_names=["possum", "quoll"], tag_freqs=[150.02e6, 150.05e6],
                detector=DETECTOR)
    feed.publish("channel_state", channel_state(0, T0 + 3.0))
    feed.publish("channel_state", channel_state(1, T0 + 3.0, noise_db=-96.4, masked_cells=52))
    feed.update_vehicle({"state": "engaged", "mode": "GUIDED", "armed": True, "gps_fix": 3})
    feed.update_planner(planner_state(flight_time_left_s=600.0, budget_time=T0 + 3.0))
    feed.publish("pose", {"time": T0 + 63.0, "x": 0.0, "y": 0.0, "z": 30.0, "yaw": 0.0})
    with serving(feed) as server:
        driver = _chrome()
        try:
            driver.get(server.url)
            wait_for(driver, "return document.querySelectorAll('#op-channels tr[data-tag]')"
                     ".length === 2", what="two channel rows")
            rows = driver.execute_script("""
                return Array.from(document.querySelectorAll('#op-channels tr[data-tag]')).map(
                  function (tr) { return [tr.className].concat(Array.from(tr.cells).map(
                    function (td) { return td.textContent; })); });""")
            assert rows == [["", "possum", "150.0200", "-101.5", "none", "1", "25 %"],
                            ["op-ch-warn", "quoll", "150.0500", "-96.4", "masked (52)", "1",
                             "25 %"]]
            detector = driver.find_element("id", "op-detector").text
            assert detector == ("Detector: pulse 18 ms \u00b7 \u00b12.0 kHz \u00b7 threshold "
                                "auto \u00b7 6.0 false alarms/h \u00b7 width 0.5\u20132.0\u00d7")
            vehicle = driver.find_element("id", "op-vehicle").text
            assert "flight left 9:00" in vehicle and "GUIDED armed" in vehicle   # 600 s - 60 s
        finally:
            driver.quit()
