"""The operator's page at ground-station level (docs/web_map.md "Operator"):
tag rows with carrier, SNR, pulses and age on the flight clock, the vehicle
and commander line, and token-protected actions that reach the tracker,
refused without the token, with a wrong one or from another origin; over
plain HTTP and in headless chromium."""
import contextlib
import http.server
import json
import os
import sys
import threading
import time
import urllib.error
import urllib.request

import pytest

from gnuradio.gyrocopter.estimation.tracker import MultiTagTracker, TrackerConfig
from gnuradio.gyrocopter.web import Feed, WebMapServer
from gnuradio.gyrocopter.web.actions import TOKEN_HEADER, Actions

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_web_map import _chrome, wait_for  # noqa: E402

ORIGIN = (-35.47, 138.47, 150.0)
TOKEN = "correct-horse-battery-staple-42"
T0 = 1772402400.0            # receiver time = UNIX time (2026-03-01T22:00:00Z)


def pulse(tag, t, freq, snr=18.0):
    return {"tag": tag, "freq_hz": freq, "time": t, "rssi_db": -80.0, "snr_db": snr,
            "noise_db": -98.0, "width_s": 0.018, "pose_valid": False}


def tracker_with_tags(n=3):
    tr = MultiTagTracker(TrackerConfig(model="pseudo_bearing", n_particles=200,
                                       area=(0.0, 1000.0, 0.0, 1000.0), seed=1, n_tags=n))
    for tag in range(n):
        tr.filter(tag)
    return tr


@contextlib.contextmanager
def serving(feed, actions=None):
    server = WebMapServer(feed, port=0, actions=actions).start()
    try:
        yield server
    finally:
        server.close()


def post(url, body, headers=None):
    data = json.dumps(body).encode()
    req = urllib.request.Request(url + "action", data=data, method="POST",
                                 headers={"Content-Type": "application/json", **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as err:
        body = err.read()
        return err.code, (json.loads(body) if body.startswith(b"{") else {})


def test_rows_carry_carrier_snr_pulses_and_flight_age():
    # the host clock is a day later than the flight (a paced replay of yesterday)
    feed = Feed(ORIGIN, tag_names=["possum", "quoll"], tag_freqs=[150.02e6, 150.05e6],
                clock=lambda: T0 + 86400.0)
    feed.publish("pulse", pulse(0, T0 + 10.0, 150.0203e6, snr=21.5))
    feed.publish("pulse", pulse(0, T0 + 11.0, 150.0203e6, snr=19.0))
    feed.publish("pose", {"time": T0 + 25.0, "x": 0.0, "y": 0.0, "z": 30.0, "yaw": 0.0})
    rows = {r["tag"]: r for r in feed.snapshot()["tags"]}
    assert rows[0]["freq_hz"] == 150.0203e6 and rows[0]["snr_db"] == 19.0
    assert rows[0]["pulses"] == 2
    assert rows[0]["age_s"] == pytest.approx(14.0)       # flight time 25 s - heard at 11 s
    assert rows[0]["last_heard_utc"] == "2026-03-01T22:00:11.000Z"   # the flight's, not today's
    assert rows[1]["freq_hz"] == 150.05e6 and rows[1]["pulses"] == 0 and rows[1]["age_s"] is None
    assert feed.snapshot()["flight_utc"] == "2026-03-01T22:00:25.000Z"


def test_vehicle_and_commander_status_are_checked_and_shown():
    feed = Feed(ORIGIN)
    assert feed.update_vehicle({"state": "pilot", "text": "pilot in control", "mode": "LOITER",
                                "armed": True})
    assert feed.update_vehicle({"battery_pct": 76.0, "gps_fix": 3})
    v = feed.snapshot()["vehicle"]
    assert v == {"mode": "LOITER", "armed": True, "battery_pct": 76.0, "gps_fix": 3,
                 "commander_state": "pilot", "commander_text": "pilot in control",
                 "battery_time_left_s": None, "flight_time_left_s": None,
                 "flight_time_left_from": None, "guided_limits": None}
    for bad in ({"battery_pct": float("nan")}, {"battery_pct": 140.0}, {"gps_fix": 9},
                {"gps_fix": True}, "LOITER", {"battery": {"time_left_s": float("inf")}},
                {"battery": {"time_left_s": -5.0}}, {"battery": {"remaining_pct": 101.0}},
                {"battery": 12.0}):
        assert feed.update_vehicle(bad) is False
    assert feed.snapshot()["vehicle"] == v and feed.n_dropped == 9
    # ArduPilot's DO_GUIDED_LIMITS report: its own line, the gate's text kept
    assert feed.update_vehicle({"state": "pilot", "guided_limits": {
        "outcome": "refused", "text": "guided limits refused (UNSUPPORTED): the autopilot "
                                      "fence is the backstop"}})
    v2 = feed.snapshot()["vehicle"]
    assert v2["guided_limits"].startswith("guided limits refused (UNSUPPORTED)")
    assert v2["commander_text"] == "pilot in control"
    assert feed.update_vehicle({"state": "pilot", "guided_limits": "refused"}) is False


def test_actions_over_http_need_the_token_json_and_the_same_origin():
    tracker = tracker_with_tags()
    actions = Actions({"forget": tracker.forget, "reset": tracker.reset}, token=TOKEN, n_tags=3)
    feed = Feed(ORIGIN)
    with serving(feed, actions) as server:
        url = server.url
        host = url.split("//", 1)[1].rstrip("/")
        good = {TOKEN_HEADER: TOKEN}
        assert post(url, {"action": "forget", "tag": 1})[0] == 401             # no token
        assert post(url, {"action": "forget", "tag": 1}, {TOKEN_HEADER: "x" * 30})[0] == 403
        assert post(url, {"action": "forget", "tag": 1},
                    {**good, "Origin": "http://evil.example"})[0] == 403
        assert post(url, {"action": "forget", "tag": 1},
                    {**good, "Sec-Fetch-Site": "cross-site"})[0] == 403
        assert post(url, {"action": "forget", "tag": 1},
                    {**good, "Content-Type": "text/plain"})[0] == 415
        assert post(url, {"action": "fly_away", "tag": 1}, good)[0] == 400
        assert post(url, {"action": "forget", "tag": 7}, good)[0] == 400
        status, reply = post(url, {"action": "pause"}, good)
        assert status == 501 and "cannot pause" in reply["error"]
        assert tracker.tags == [0, 1, 2]                        # nothing acted yet
        status, reply = post(url, {"action": "forget", "tag": 1},
                             {**good, "Origin": f"http://{host}"})
        assert status == 200 and reply["ok"] and reply["text"] == "operator: forget tag1"
        assert tracker.tags == [0, 2]
        snap = json.loads(urllib.request.urlopen(url + "status", timeout=5).read())
        assert snap["actions_enabled"] is True
        assert [a["action"] for a in snap["actions"]] == ["forget"]
        # the token never travels in a URL: a GET with it is not an action
        assert urllib.request.urlopen(url + f"state?token={TOKEN}", timeout=5).status == 200
        assert actions.counts == {"accepted": 1, "refused": 8}
    read_only = Feed(ORIGIN)
    with serving(read_only) as server:                 # without actions: read-only, 405
        assert post(server.url, {"action": "forget", "tag": 1}, good)[0] == 405
        assert read_only.snapshot()["actions_enabled"] is False


@contextlib.contextmanager
def other_site():
    """Another web site (another origin: another port) whose page tries to act."""
    class Page(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            body = b"<!doctype html><title>other site</title><p>hello"
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *a):
            pass
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Page)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    finally:
        httpd.shutdown()
        httpd.server_close()


FETCH = """
var done = arguments[arguments.length - 1];
fetch(arguments[0], {method: "POST", headers: arguments[1], body: arguments[2]})
  .then(function (r) { done("status " + r.status); }, function (e) { done("error " + e); });
"""


def test_page_actions_in_headless_chromium(tmp_path):
    tracker = tracker_with_tags()
    acted = []

    def forget(tag):
        tracker.forget(tag)
        acted.append((time.monotonic(), tag))
    actions = Actions({"forget": forget, "reset": tracker.reset}, token=TOKEN, n_tags=3)
    feed = Feed(ORIGIN, tag_names=["possum", "quoll", "bandicoot"],
                tag_freqs=[150.02e6, 150.05e6, 150.08e6])
    feed.publish("pulse", pulse(2, T0 + 5.0, 150.0801e6, snr=23.0))
    feed.update_vehicle({"state": "engaged", "text": "companion in control", "mode": "GUIDED",
                         "armed": True, "battery_pct": 81.0, "gps_fix": 3})
    with serving(feed, actions) as server, other_site() as evil:
        driver = _chrome()
        try:
            driver.get(server.url)
            wait_for(driver, "return window.gcOperator && window.gcOperator.polls > 0",
                     what="the operator panel's first status")
            wait_for(driver, "return !document.getElementById('op-actions').hidden",
                     what="the actions shown")
            vehicle = driver.find_element("id", "op-vehicle").text
            assert "GUIDED armed" in vehicle and "battery 81 %" in vehicle
            assert "GPS fix 3" in vehicle and "commander engaged" in vehicle
            row = driver.execute_script("""
                var tr = document.querySelector('#op-tags tr[data-tag="2"]');
                return [tr.querySelector('.op-freq').textContent,
                        tr.querySelector('.op-snr').textContent,
                        tr.querySelector('.op-pulses').textContent];""")
            assert row == ["150.0801", "23.0", "1"]

            def click(action, tag, token):
                driver.execute_script(
                    "var t = document.getElementById('op-token'); t.value = arguments[0];"
                    "document.getElementById('op-tag').value = arguments[1];"
                    "window.gcOperator.lastReply = null;", token, str(tag))
                t0 = time.monotonic()
                driver.find_element("id", f"op-{action}").click()
                wait_for(driver, "return window.gcOperator.lastReply !== null", what="a reply")
                return t0

            # without the token, with a wrong one: refused, the tracker unchanged
            for token, code in (("", 401), ("wrong-token-wrong-token", 403)):
                click("forget", 1, token)
                assert driver.execute_script("return window.gcOperator.lastReply.status") == code
                assert "refused" in driver.find_element("id", "op-reply").text
            assert tracker.tags == [0, 1, 2] and not acted

            # with the token: the tracker forgets the tag, under 1 s from the click
            t0 = click("forget", 1, TOKEN)
            assert driver.execute_script("return window.gcOperator.lastReply.status") == 200
            assert acted and acted[0][1] == 1 and tracker.tags == [0, 2]
            # in the page's clock: the click, then the reply the server sends once the
            # tracker has forgotten the tag (webdriver's own click call is not counted)
            round_trip = driver.execute_script(
                "return (window.gcOperator.repliedAt - window.gcOperator.clickedAt) / 1000;")
            print(f"\naction round trip (click -> tracker changed -> reply in the page): "
                  f"{round_trip * 1e3:.0f} ms; webdriver click to handler "
                  f"{(acted[0][0] - t0) * 1e3:.0f} ms")
            assert 0 < round_trip < 1.0
            assert "operator: forget tag1" in driver.find_element("id", "op-reply").text

            # another site's page, with the right token: the browser's preflight is
            # refused (JSON), and a plain form-like POST is refused for its origin
            driver.get(evil)
            target = server.url + "action"
            body = json.dumps({"action": "forget", "tag": 0})
            preflighted = driver.execute_async_script(
                FETCH, target, {"Content-Type": "application/json", TOKEN_HEADER: TOKEN}, body)
            simple = driver.execute_async_script(FETCH, target, {"Content-Type": "text/plain"},
                                                 body)
            assert preflighted.startswith("error"), preflighted     # blocked by the browser
            assert simple.startswith("error") or simple in ("status 403", "status 415"), simple
            assert tracker.tags == [0, 2] and len(acted) == 1
            assert actions.counts["accepted"] == 1
        finally:
            driver.quit()


# -- the planner's actions, through a flowgraph: web_map -> planner -> web_map -----------

def poll_until(predicate, timeout=10.0, what="condition"):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


@contextlib.contextmanager
def planner_flowgraph(tmp_path, connect_planner=True):
    """A web_map with actions and a planner (two tags heard, tag 2 not), wired
    planner_commands -> command and state -> planner_state; gcs to a message_debug."""
    from gnuradio import blocks, gr
    from gnuradio.gyrocopter.pmtdict import to_pmt
    from gnuradio.gyrocopter.planner_block import planner
    from gnuradio.gyrocopter.web_map_block import web_map
    token_file = tmp_path / "token"
    token_file.write_text(TOKEN + "\n")
    wm = web_map(*ORIGIN, port=0, tag_names=["possum", "quoll", "bandicoot"],
                 tag_freqs=[150.02e6, 150.05e6, 150.08e6], actions=True,
                 token_file=str(token_file))
    pl = planner(mode="continuous", area=(0.0, 1000.0, 0.0, 1000.0), n_tags=3, watchdog=False)
    for tag, (x, y) in enumerate(((560.0, 500.0), (500.0, 900.0))):
        pl._on_estimate(to_pmt({"tag": tag, "time": 0.0, "x": x, "y": y,
                                "cov": [400.0, 0.0, 0.0, 400.0], "det_cov": 1.6e5,
                                "localized": False, "n_eff": 100.0, "n_updates": 10}))
    gcs = blocks.message_debug()
    tb = gr.top_block()
    if connect_planner:
        tb.msg_connect(wm, "planner_commands", pl, "command")
        tb.msg_connect(pl, "state", wm, "planner_state")
    tb.msg_connect(wm, "gcs", gcs, "store")
    tb.start()
    try:
        yield wm, pl, gcs
    finally:
        tb.stop()
        tb.wait()
        wm.close()


def gcs_texts(gcs):
    import pmt
    return [pmt.symbol_to_string(pmt.dict_ref(gcs.get_message(i), pmt.intern("text"), pmt.PMT_NIL))
            for i in range(gcs.num_messages())]


def test_planner_actions_over_http_reach_the_planner_and_are_answered(tmp_path):
    with planner_flowgraph(tmp_path) as (wm, pl, gcs):
        good = {TOKEN_HEADER: TOKEN}
        status, reply = post(wm.url, {"action": "choose", "tag": 1}, good)
        assert status == 200 and reply["ok"] and reply["id"] == 1
        poll_until(lambda: pl.planner.chosen == 1, what="the planner's choice")
        poll_until(lambda: (wm.feed.snapshot()["planner"] or {}).get("command"),
                   what="the planner's answer on the page's state")
        snap = wm.feed.snapshot()
        assert snap["planner"]["command"] == {"id": 1, "cmd": "choose", "tag": 1, "ok": True,
                                              "text": "tag1 chosen: the target until "
                                                      "localized or set aside"}
        assert [r["planner"] for r in snap["tags"]] == [None, "chosen", None]
        # a valid action the planner cannot do: answered, refused, counted
        status, reply = post(wm.url, {"action": "choose", "tag": 2}, good)
        assert status == 200
        poll_until(lambda: wm.feed.snapshot()["planner"]["command"]["id"] == reply["id"],
                   what="the refusal")
        answer = wm.feed.snapshot()["planner"]["command"]
        assert answer["ok"] is False and "not heard" in answer["text"] and pl.n_refused == 1
        for action, check in (("set_aside", lambda: pl.planner.set_aside_tags() == [0]),
                              ("pause", lambda: pl.planner.paused),
                              ("resume", lambda: not pl.planner.paused),
                              ("bring_back", lambda: pl.planner.set_aside_tags() == [])):
            status, _ = post(wm.url, {"action": action, "tag": 0}, good)
            assert status == 200
            poll_until(check, what=action)
        # forget goes to the tracker's port and makes the planner drop its belief
        assert post(wm.url, {"action": "forget", "tag": 1}, good)[0] == 200
        poll_until(lambda: pl.planner.chosen is None, what="the planner forgetting tag 1")
        poll_until(lambda: len(gcs_texts(gcs)) == 7, what="7 STATUSTEXTs")
        assert gcs_texts(gcs) == ["gyrocopter: operator: " + t for t in (
            "choose tag1", "choose tag2", "set aside tag0", "pause", "resume",
            "bring back tag0", "forget tag1")]
        # malformed commands straight to the planner's port: dropped, counted, never raised
        import pmt
        from gnuradio.gyrocopter.pmtdict import to_pmt
        before = pl.n_dropped
        for bad in (pmt.intern("pause"), to_pmt({"cmd": "fly_away"}),
                    to_pmt({"cmd": "choose", "tag": 99}), to_pmt({"cmd": "pause", "id": "x"})):
            pl._on_command(bad)
        assert pl.n_dropped == before + 4 and pl.n_errors == 0 and not pl.planner.paused


def test_planner_actions_are_refused_while_no_planner_is_wired(tmp_path):
    with planner_flowgraph(tmp_path, connect_planner=False) as (wm, pl, gcs):
        good = {TOKEN_HEADER: TOKEN}
        for body in ({"action": "pause"}, {"action": "choose", "tag": 1},
                     {"action": "set_aside", "tag": 0}):
            status, reply = post(wm.url, body, good)
            assert status == 501 and "this flowgraph cannot" in reply["error"]
        assert post(wm.url, {"action": "pause"})[0] == 401          # no token first
        assert not pl.planner.paused and pl.planner.chosen is None
        assert gcs_texts(gcs) == []
        # a bad planner state on the web map's input is dropped and counted
        from gnuradio.gyrocopter.pmtdict import to_pmt
        before = wm.n_dropped
        wm._on_planner_state(to_pmt({"paused": 1, "held": False}))
        wm._on_planner_state(to_pmt({"paused": True, "held": False, "chosen": 70}))
        assert wm.n_dropped == before + 2 and wm.feed.snapshot()["planner"] is None


def test_planner_action_round_trip_in_headless_chromium(tmp_path):
    with planner_flowgraph(tmp_path) as (wm, pl, gcs):
        driver = _chrome()
        try:
            driver.get(wm.url)
            wait_for(driver, "return !document.getElementById('op-actions').hidden",
                     what="the actions shown")

            def click(action, tag, token=TOKEN):
                driver.execute_script(
                    "var t = document.getElementById('op-token'); t.value = arguments[0];"
                    "document.getElementById('op-tag').value = arguments[1];"
                    "window.gcOperator.lastReply = null; window.gcOperator.answer = null;",
                    token, str(tag))
                driver.find_element("id", f"op-{action}").click()
                wait_for(driver, "return window.gcOperator.lastReply !== null", what="a reply")
                return driver.execute_script("return window.gcOperator.lastReply.status")

            # refused without the token and with a wrong one: the planner unchanged
            assert click("pause", 0, "") == 401
            assert click("pause", 0, "wrong-token-wrong-token") == 403
            assert "refused" in driver.find_element("id", "op-reply").text
            assert not pl.planner.paused

            # pause: the planner holds, and the page shows its answer and state
            assert click("pause", 0) == 200
            wait_for(driver, "return window.gcOperator.answer !== null", what="the answer")
            assert pl.planner.paused
            round_trip = driver.execute_script(
                "return (window.gcOperator.answeredAt - window.gcOperator.clickedAt) / 1000;")
            print(f"\nplanner action round trip (click -> planner paused -> its answer shown "
                  f"in the page): {round_trip * 1e3:.0f} ms")
            assert 0 < round_trip < 1.0
            assert "planner did it: planner paused" in driver.find_element("id", "op-reply").text
            wait_for(driver, "return document.getElementById('op-planner').textContent"
                     ".indexOf('PAUSED') >= 0", what="PAUSED on the page")

            # choose a tag not heard yet: the planner refuses, the page says why
            assert click("choose", 2) == 200
            wait_for(driver, "return window.gcOperator.answer !== null", what="the refusal")
            assert "planner refused: tag2 not heard yet" in \
                driver.find_element("id", "op-reply").text and pl.planner.chosen is None
            # choose tag 1: the row says so
            assert click("choose", 1) == 200
            wait_for(driver, "return window.gcOperator.answer !== null", what="the choice")
            assert pl.planner.chosen == 1
            wait_for(driver, "var td = document.querySelector('#op-tags tr[data-tag=\"1\"] "
                     ".op-role'); return td && td.textContent === 'chosen'", what="the row")
            assert click("resume", 0) == 200
            wait_for(driver, "return window.gcOperator.answer !== null", what="resumed")
            assert not pl.planner.paused
            assert "PAUSED" not in driver.find_element("id", "op-planner").text
        finally:
            driver.quit()


# -- the ellipse grown to now, and suspect tags -----------------------------------------

def estimate_msg(tag, t, x=100.0, y=200.0, var=100.0, **extra):
    return dict({"tag": tag, "time": t, "x": x, "y": y, "cov": [var, 0.0, 0.0, var],
                 "det_cov": var * var, "localized": False, "n_eff": 500.0, "n_updates": 30},
                **extra)


def test_rows_carry_the_ellipse_grown_to_the_flight_time():
    from gnuradio.gyrocopter.mission.result import tag_result
    feed = Feed(ORIGIN, clock=lambda: T0 + 86400.0)
    est = estimate_msg(0, T0 + 10.0, var=100.0, sigma_q=2.0)
    assert feed.publish("estimate", est) is not None
    feed.publish("estimate", estimate_msg(1, T0 + 10.0, var=100.0))          # no sigma_q
    row0, row1 = feed.snapshot()["tags"]
    assert row0["grown_s"] == 0.0 and row0["ellipse_time"] == T0 + 10.0
    feed.publish("pose", {"time": T0 + 110.0, "x": 0.0, "y": 0.0, "z": 30.0, "yaw": 0.0})
    row0, row1 = feed.snapshot()["tags"]
    # 100 s of a 2 m / sqrt(s) walk: 100 + 4 * 100 m^2 per axis, 95 %: sqrt(5.991 * 500)
    assert row0["semi_major_m"] == pytest.approx((5.991 * 500.0) ** 0.5, rel=1e-3)
    assert row0["grown_s"] == pytest.approx(100.0)
    assert row0["ellipse_time"] == pytest.approx(T0 + 110.0)
    assert row0["ellipse_utc"] == "2026-03-01T22:01:50.000Z"
    # the same as the exported record shown at that time (one rule, core.confidence)
    rec = tag_result(0, estimate=est, origin=ORIGIN, shown_time_s=T0 + 110.0)
    assert row0["semi_major_m"] == pytest.approx(rec["semi_major_m"], abs=0.01)
    assert len(row0["ellipse"]) == 48
    lat_span = max(p[0] for p in row0["ellipse"]) - min(p[0] for p in row0["ellipse"])
    assert lat_span * 111.2e3 == pytest.approx(2 * row0["semi_major_m"], rel=0.02)
    # without sigma_q the ellipse is the estimate's own
    assert row1["semi_major_m"] == pytest.approx((5.991 * 100.0) ** 0.5, rel=1e-3)
    assert row1["grown_s"] == 0.0 and row1["ellipse_time"] == T0 + 10.0
    # the estimate event itself keeps its own time's ellipse
    assert feed.estimates[0]["semi_major_m"] == pytest.approx((5.991 * 100.0) ** 0.5, rel=1e-3)


def test_bad_sigma_q_or_suspect_drops_the_estimate_and_suspect_is_never_localized():
    feed = Feed(ORIGIN)
    for bad in ({"sigma_q": float("nan")}, {"sigma_q": -1.0}, {"sigma_q": 1e4},
                {"sigma_q": True}, {"suspect": 1}):
        assert feed.publish("estimate", estimate_msg(0, T0, **bad)) is None
    assert feed.n_dropped == 5 and 0 not in feed.estimates
    ev = feed.publish("estimate", estimate_msg(0, T0, suspect=True, localized=True))
    assert ev["status"] == "suspect"
    assert feed.snapshot()["tags"][0]["status"] == "suspect"


def test_suspect_and_grown_ellipses_in_headless_chromium():
    feed = Feed(ORIGIN, tag_names=["possum", "quoll"])
    feed.publish("estimate", estimate_msg(0, T0 + 10.0, sigma_q=2.0))
    feed.publish("estimate", estimate_msg(1, T0 + 10.0, x=300.0, suspect=True, sigma_q=2.0))
    feed.publish("pose", {"time": T0 + 110.0, "x": 0.0, "y": 0.0, "z": 30.0, "yaw": 0.0})
    with serving(feed) as server:
        driver = _chrome()
        try:
            driver.get(server.url)
            wait_for(driver, "return document.querySelectorAll('#tagrows tr[data-tag]')"
                     ".length === 2", what="two rows")
            cells = driver.execute_script("""
                var out = {};
                document.querySelectorAll('#tagrows tr[data-tag]').forEach(function (tr) {
                  out[tr.dataset.tag] = [tr.querySelector('.badge').textContent,
                                         getComputedStyle(tr.querySelector('.badge')).backgroundColor,
                                         tr.querySelector('.axes').textContent]; });
                return out;""")
            assert cells["1"][0] == "suspect \u2013 not localized"
            assert cells["1"][1] == "rgb(192, 57, 43)"                  # red
            assert cells["0"][0] == "tracking"
            # the axes are the grown ones, with the flight time they are grown to
            assert "at 22:01:50" in cells["0"][2] and cells["0"][2].startswith("55 \u00d7 55")
            if driver.execute_script("return window.gc.leaflet"):
                wait_for(driver, "return document.querySelectorAll('path.gc-ellipse').length === 2",
                         what="two ellipses")
                strokes = driver.execute_script(
                    "return Array.from(document.querySelectorAll('path.gc-ellipse'))"
                    ".map(function (p) { return p.getAttribute('stroke'); });")
                assert sorted(strokes) == ["#c0392b", "#d35400"]
                labels = driver.execute_script(
                    "return Array.from(document.querySelectorAll('.gc-tag-label'))"
                    ".map(function (e) { return e.textContent; });")
                assert "quoll \u2013 SUSPECT" in labels
        finally:
            driver.quit()
