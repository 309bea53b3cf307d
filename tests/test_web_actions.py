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
                 "commander_state": "pilot", "commander_text": "pilot in control"}
    for bad in ({"battery_pct": float("nan")}, {"battery_pct": 140.0}, {"gps_fix": 9},
                {"gps_fix": True}, "LOITER"):
        assert feed.update_vehicle(bad) is False
    assert feed.snapshot()["vehicle"] == v and feed.n_dropped == 5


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
