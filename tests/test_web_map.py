"""Live web map (docs/web_map.md): the feed's JSON events, the read-only
server, the page in a real headless browser (Debian's chromium driven by
selenium through chromium-driver), `gyrocopter monitor --web` on a ZMQ feed,
and the web_map GRC block.

The browser test feeds a recorded, deterministic stream (a serpentine
flight with gyrating yaw, pulses of three tags from the paper's RSSI model
with a fixed seed, estimates converging on two of them), half before the
page connects and half after, then checks the tag table (lat/lon to 5
decimals against core.frames.enu_to_geodetic, status) and counts the
Leaflet layers' DOM elements. The update latency (message handed to the
server -> drawn in the page, both on this machine's clock) is printed and
only bounded generously. A screenshot is kept in tmp_path and copied to
/tmp/web_map_screenshot.png.
"""
import contextlib
import http.client
import io
import json
import math
import os
import re
import shutil
import socket
import statistics
import subprocess
import sys
import threading
import time
import urllib.request

import numpy as np
import pytest

from gnuradio.gyrocopter.core.confidence import CHI2_2DOF_95, ellipse_axes
from gnuradio.gyrocopter.core.frames import enu_to_geodetic
from gnuradio.gyrocopter.testing.pulses import PulseSynth
from gnuradio.gyrocopter.web import Feed, WebMapServer
from gnuradio.gyrocopter.web.feed import MAX_TAGS

ORIGIN = (-35.47, 138.47, 150.0)
TAG_NAMES = ["possum", "quoll", "bandicoot"]
TAGS_XY = {0: (250.0, 400.0), 1: (450.0, 150.0), 2: (600.0, 560.0)}
WAYPOINTS = [(0.0, 0.0), (700.0, 0.0), (700.0, 200.0), (0.0, 200.0), (0.0, 400.0), (700.0, 400.0)]
SPEED = 8.0
YAW_RATE = math.radians(40.0)
# final estimates: tag 0 localized, tag 1 tracking, tag 2 heard but not estimated (searching)
FINAL = {0: {"x": 252.3, "y": 396.8, "cov": [60.0, 10.0, 10.0, 40.0], "localized": True},
         1: {"x": 440.0, "y": 162.5, "cov": [900.0, -200.0, -200.0, 400.0], "localized": False}}
LATENCY_BOUND_S = 5.0


def along(s):
    """Position at arc length s (m) along WAYPOINTS (clamped at the end)."""
    for (x0, y0), (x1, y1) in zip(WAYPOINTS[:-1], WAYPOINTS[1:]):
        seg = math.hypot(x1 - x0, y1 - y0)
        if s <= seg:
            f = s / seg
            return x0 + f * (x1 - x0), y0 + f * (y1 - y0)
        s -= seg
    return WAYPOINTS[-1]


def recorded_stream(duration_s=160.0, seed=7):
    """(kind, message) list in time order: 5 Hz poses, 1 Hz pulses per tag, estimates."""
    synth = PulseSynth(power_db=-20.0, pathloss_n=2.5, sigma_db=2.0,
                       rng=np.random.default_rng(seed))
    out = []
    for k in range(int(duration_s * 5) + 1):
        t = k * 0.2
        x, y = along(SPEED * t)
        yaw = (YAW_RATE * t + math.pi) % (2 * math.pi) - math.pi
        out.append((t, "pose", {"time": t, "x": x, "y": y, "z": 80.0, "yaw": yaw,
                                "yaw_rate": YAW_RATE}))
        if k % 5 == 0:
            for tag, xy in TAGS_XY.items():
                tp = t + 0.05 + 0.3 * tag
                px, py = along(SPEED * tp)
                pyaw = (YAW_RATE * tp + math.pi) % (2 * math.pi) - math.pi
                p = synth.pulse(tag, tp, xy, (px, py, 80.0, pyaw))
                p["freq_hz"] = 150.1e6 + 0.1e6 * tag
                if k % 50 == 25 and tag == 2:   # a pulse outside telemetry coverage
                    p["pose_valid"] = False
                    for key in ("x", "y", "z", "yaw"):
                        p.pop(key)
                out.append((tp, "pulse", p))
    # estimates every 10 s from 30 s on, converging on FINAL
    for k, t in enumerate(np.arange(30.0, duration_s + 1e-9, 10.0)):
        f = min(1.0, (k + 1) / 10.0)
        for tag, fin in FINAL.items():
            scale = 1.0 + 30.0 * (1.0 - f)
            cov = [c * scale for c in fin["cov"]]
            x = fin["x"] + 60.0 * (1.0 - f)
            y = fin["y"] - 40.0 * (1.0 - f)
            out.append((float(t) + 0.5, "estimate", {
                "tag": tag, "time": float(t) + 0.5, "x": x, "y": y, "cov": cov,
                "det_cov": cov[0] * cov[3] - cov[1] * cov[2],
                "localized": bool(fin["localized"] and f >= 1.0), "n_eff": 900.0,
                "n_updates": 10 * (k + 1)}))
    out.append((duration_s, "setpoint", {"time": duration_s, "vx": 2.0, "vy": -7.0, "vz": 0.0,
                                         "yaw_rate": YAW_RATE, "mode": "continuous",
                                         "target_tag": 1}))
    out.sort(key=lambda e: e[0])
    return [(kind, msg) for _, kind, msg in out]


def expected_latlon(x, y, z=0.0):
    lat, lon, _ = enu_to_geodetic(np.array([x]), np.array([y]), np.array([z]), *ORIGIN)
    return float(lat[0]), float(lon[0])


def get(url, timeout=5.0):
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return r.status, r.headers, r.read()


@contextlib.contextmanager
def serving(feed, **kw):
    server = WebMapServer(feed, port=0, **kw).start()
    try:
        yield server
    finally:
        server.close()


# --- feed ---------------------------------------------------------------------------

def test_confidence_constant_and_ellipse_axes():
    assert CHI2_2DOF_95 == pytest.approx(5.991464547, abs=1e-9)
    # axis-aligned: 100 m^2 east, 25 m^2 north -> major along east (heading 90 deg)
    major, minor, heading = ellipse_axes([100.0, 0.0, 0.0, 25.0])
    assert major == pytest.approx(math.sqrt(CHI2_2DOF_95 * 100.0))
    assert minor == pytest.approx(math.sqrt(CHI2_2DOF_95 * 25.0))
    assert abs(heading) == pytest.approx(math.pi / 2)
    major, minor, heading = ellipse_axes([25.0, 0.0, 0.0, 100.0])   # major along north
    assert heading == pytest.approx(0.0, abs=1e-12)
    # major axis 22.5 deg north of east = heading 67.5 deg (docs/web_map.md's example)
    major, minor, heading = ellipse_axes([60.0, 10.0, 10.0, 40.0])
    assert math.degrees(heading) == pytest.approx(67.5)
    assert (round(major, 1), round(minor, 1)) == (19.6, 14.7)
    # a 95 % ellipse holds 95 % of Gaussian samples (fixed seed, 20000 draws: sd 0.15 %)
    cov = np.array([[900.0, -200.0], [-200.0, 400.0]])
    e = np.random.default_rng(3).multivariate_normal([0, 0], cov, 20000)
    d2 = np.einsum("ij,jk,ik->i", e, np.linalg.inv(cov), e)
    assert np.mean(d2 <= CHI2_2DOF_95) == pytest.approx(0.95, abs=0.006)
    with pytest.raises(ValueError, match="finite"):
        ellipse_axes([float("nan"), 0, 0, 1])
    # the same semi-axes as core.ellipse at 2.448 sigma
    from gnuradio.gyrocopter.core.ellipse import ellipse_semi_axes
    assert ellipse_axes(cov)[:2] == ellipse_semi_axes(cov, math.sqrt(CHI2_2DOF_95))


def test_feed_events_carry_latlon_status_and_ellipse():
    feed = Feed(ORIGIN, tag_names=TAG_NAMES, clock=lambda: 1.7e9)
    assert [r["status"] for r in feed.snapshot()["tags"]] == ["searching"] * 3
    est = dict(FINAL[0], tag=0, time=40.0, det_cov=2300.0, n_eff=800.0, n_updates=12)
    ev = feed.publish("estimate", est)
    lat, lon = expected_latlon(est["x"], est["y"])
    assert ev["kind"] == "estimate" and ev["seq"] == 1 and ev["status"] == "localized"
    assert ev["lat_deg"] == pytest.approx(lat, abs=1e-12) and ev["lon_deg"] == pytest.approx(lon, abs=1e-12)
    assert ev["x"] == est["x"] and ev["cov"] == est["cov"]          # the message keys, ENU
    major, minor, _ = ellipse_axes(est["cov"])
    assert ev["semi_major_m"] == pytest.approx(major) and ev["confidence"] == 0.95
    # the ring is the 95 % ellipse: every point at Mahalanobis distance^2 = 5.991
    ring = np.array(ev["ellipse"])
    from gnuradio.gyrocopter.core.frames import geodetic_to_enu
    e, n, _ = geodetic_to_enu(ring[:, 0], ring[:, 1], np.full(len(ring), ORIGIN[2]), *ORIGIN)
    d = np.vstack([e - est["x"], n - est["y"]])
    d2 = np.einsum("ij,jk,ki->i", d.T, np.linalg.inv(np.reshape(est["cov"], (2, 2))), d)
    np.testing.assert_allclose(d2, CHI2_2DOF_95, rtol=1e-3)
    p = feed.publish("pulse", {"tag": 2, "freq_hz": 150.3e6, "time": 41.0, "rssi_db": -71.5,
                               "snr_db": 20.0, "noise_db": -95.0, "width_s": 0.018,
                               "pose_valid": True, "x": 10.0, "y": 20.0, "z": 80.0, "yaw": 0.5})
    assert p["lat_deg"] == pytest.approx(expected_latlon(10.0, 20.0, 80.0)[0], abs=1e-12)
    pose = feed.publish("pose", {"time": 41.0, "x": 10.0, "y": 20.0, "z": 80.0, "yaw": -math.pi / 2})
    assert pose["heading_deg"] == pytest.approx(270.0)
    # poses closer than pose_interval_s are folded into the state, not sent
    assert feed.publish("pose", {"time": 41.05, "x": 11.0, "y": 20.0, "z": 80.0, "yaw": 0.0}) is None
    assert feed.snapshot()["pose"]["x"] == 11.0
    rows = {r["tag"]: r for r in feed.snapshot()["tags"]}
    assert rows[0]["status"] == "localized" and rows[0]["name"] == "possum"
    assert rows[2]["status"] == "searching" and rows[2]["last_rssi_db"] == -71.5
    # last heard in the flight's UTC (receiver time 41.0 s), not the host clock's
    assert rows[2]["last_heard_utc"] == "1970-01-01T00:00:41.000Z"
    assert rows[2]["freq_hz"] == 150.3e6 and rows[2]["snr_db"] == 20.0
    snap = json.loads(feed.snapshot_json(full=True))      # strict JSON (no NaN)
    assert len(snap["track"]) == 1 and len(snap["pulses"]) == 1 and len(snap["estimates"]) == 1


def test_feed_drops_and_counts_malformed_messages():
    feed = Feed(ORIGIN)
    sub = feed.subscribe()
    pose = {"time": 1.0, "x": 0.0, "y": 0.0, "z": 80.0, "yaw": 0.0}
    bad = [("pose", "not a dict"), ("pose", dict(pose, x=float("nan"))),
           ("pose", {k: v for k, v in pose.items() if k != "yaw"}),
           ("pose", dict(pose, x=1e308)),                                      # beyond any site
           ("estimate", {"tag": 0, "time": 1.0, "x": 0.0, "y": 0.0, "cov": [1.0, 0.0],
                         "det_cov": 1.0, "localized": False, "n_eff": 1.0, "n_updates": 1}),
           ("estimate", {"tag": 0, "time": 1.0, "x": 0.0, "y": 0.0, "cov": [1e300, 0, 0, 1e300],
                         "det_cov": 1.0, "localized": False, "n_eff": 1.0, "n_updates": 1}),
           ("setpoint", {"time": 1.0, "vx": 0.0, "vy": 0.0, "vz": 0.0, "yaw_rate": 0.0,
                         "mode": "warp", "target_tag": -1}),
           ("pulse", {"tag": -3, "freq_hz": 1.0, "time": 1.0, "rssi_db": -70.0, "snr_db": 1.0,
                      "noise_db": -90.0, "width_s": 0.02, "pose_valid": False}),
           ("pose", {"tag": 1, "freq_hz": 1.0, "time": 1.0, "rssi_db": -70.0, "snr_db": 1.0,
                     "noise_db": -90.0, "width_s": 0.02, "pose_valid": True, "x": 0.0,
                     "y": 0.0, "z": 0.0, "yaw": 0.0}),                         # a pulse, wrong port
           ("unknown", {"a": 1}), (None, {})]
    for kind, msg in bad:
        assert feed.publish(kind, msg) is None
    assert feed.n_dropped == len(bad) and feed.seq == 0 and sub.queue.empty()
    assert feed.dropped["malformed pose"] == 3 and feed.dropped["unknown kind"] == 2
    assert feed.dropped["not a pose"] == 2            # no yaw; a pulse on the pose port
    assert feed.publish("window", {"tag": 0}) is None and feed.ignored == 1
    # a good message after the bad ones goes through
    assert feed.publish("pose", pose)["seq"] == 1 and not sub.queue.empty()
    # a tag flood is capped
    for tag in range(MAX_TAGS + 5):
        feed.publish("pulse", {"tag": tag, "freq_hz": 1.0, "time": 1.0, "rssi_db": -70.0,
                               "snr_db": 1.0, "noise_db": -90.0, "width_s": 0.02,
                               "pose_valid": False})
    assert len(feed.tags) == MAX_TAGS and feed.dropped["malformed pulse"] == 1 + 5


def test_slow_client_is_cut_off_not_the_feed():
    feed = Feed(ORIGIN, queue_len=5)
    sub = feed.subscribe()
    for k in range(20):
        feed.publish("pose", {"time": float(k), "x": 0.0, "y": 0.0, "z": 80.0, "yaw": 0.0})
    assert sub.overflowed and sub.queue.qsize() == 5 and feed.seq == 20
    feed.unsubscribe(sub)
    assert feed.slow_clients == 1 and feed.n_subscribers == 0


# --- server -------------------------------------------------------------------------

def test_server_binds_loopback_by_default_and_refuses_other_methods():
    feed = Feed(ORIGIN)
    with serving(feed) as server:
        assert server.httpd.server_address[0] == "127.0.0.1"
        assert server.url == f"http://127.0.0.1:{server.port}/"
        for method in ("POST", "PUT", "DELETE", "PATCH", "OPTIONS", "HEAD"):
            conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=5)
            conn.request(method, "/state", body=b'{"kind": "pose"}' if method != "HEAD" else None)
            r = conn.getresponse()
            assert r.status == 405 and r.getheader("Allow") == "GET", method
            conn.close()
        assert server.refused == 6 and feed.seq == 0 and feed.n_dropped == 0
        status, headers, body = get(server.url + "state")
        assert status == 200 and json.loads(body)["kind"] == "state"
        assert "default-src 'self'" in headers["Content-Security-Policy"]
        status, _, body = get(server.url)
        assert status == 200 and b"app.js" in body
        with pytest.raises(urllib.error.HTTPError) as exc:
            get(server.url + "leaflet/../../../etc/passwd")
        assert exc.value.code == 404
        # a foreign host name (DNS rebinding) is refused; IP literals and localhost are not
        for host, want in (("evil.example", 403), ("evil.example:8080", 403),
                           (f"127.0.0.1:{server.port}", 200), (f"localhost:{server.port}", 200),
                           (f"[::1]:{server.port}", 200)):
            conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=5)
            conn.request("GET", "/state", headers={"Host": host})
            r = conn.getresponse()
            r.read()
            assert r.status == want, host
            conn.close()
    # the monitor's --bind default is loopback too
    from gnuradio.gyrocopter.cli.main import build_parser
    args = build_parser().parse_args(["monitor", "tcp://127.0.0.1:1", "--web"])
    assert args.bind == "127.0.0.1" and args.port == 8080
    with pytest.raises(ValueError, match="port"):
        WebMapServer(feed, port=70000)
    with pytest.raises(ValueError, match="cannot listen"):
        with serving(feed) as taken:
            WebMapServer(feed, port=taken.port)


def test_sse_stream_and_client_disconnects_are_harmless(caplog):
    feed = Feed(ORIGIN)
    with serving(feed, state_period_s=0.2) as server:
        for _ in range(5):                       # clients that hang up at once, mid-stream
            s = socket.create_connection(("127.0.0.1", server.port), timeout=5)
            s.sendall(b"GET /events HTTP/1.0\r\n\r\n")
            s.recv(100)
            s.close()
        s = socket.create_connection(("127.0.0.1", server.port), timeout=5)
        s.sendall(b"GET /events HTTP/1.0\r\n\r\n")
        f = s.makefile("rb")
        head = b""
        while not head.endswith(b"\r\n\r\n"):
            head += f.readline()
        assert b"text/event-stream" in head

        def events(n):
            out = []
            while len(out) < n:
                line = f.readline()
                assert line, "stream ended"
                if line.startswith(b"data: "):
                    out.append(json.loads(line[6:]))
            return out

        first = events(1)[0]
        assert first["kind"] == "state" and first["full"]
        feed.publish("pose", {"time": 1.0, "x": 5.0, "y": 6.0, "z": 80.0, "yaw": 0.1})
        got = []
        while not ("pose" in got and got[-1] == "state"):   # the pose, then a periodic state
            ev = events(1)[0]
            got.append(ev["kind"])
            if ev["kind"] == "pose":
                pose = ev
            assert len(got) < 100
        assert pose["lat_deg"] == pytest.approx(expected_latlon(5.0, 6.0, 80.0)[0], abs=1e-12)
        assert pose["seq"] == 1 and set(got) == {"pose", "state"}
        f.close()
        s.close()
        deadline = time.monotonic() + 5
        while feed.n_subscribers and time.monotonic() < deadline:
            feed.publish("pose", {"time": 2.0 + time.monotonic(), "x": 0.0, "y": 0.0, "z": 80.0,
                                  "yaw": 0.0})
            time.sleep(0.05)
        assert feed.n_subscribers == 0
        assert get(server.url + "state")[0] == 200           # still serving
        assert server.handler_errors == 0
    assert not [r for r in caplog.records if r.levelname in ("ERROR", "CRITICAL")]


# --- the page in a browser ------------------------------------------------------------

def _chrome(width=1280, height=800):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    driver_path = shutil.which("chromedriver") or "/usr/bin/chromedriver"
    if not os.path.exists(driver_path) or not shutil.which("chromium"):
        pytest.fail("chromium and chromium-driver are needed (scripts/setup.sh installs them)")
    opts = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              f"--window-size={width},{height}", "--force-device-scale-factor=1"):
        opts.add_argument(a)
    opts.binary_location = shutil.which("chromium")
    return webdriver.Chrome(service=Service(driver_path), options=opts)


def wait_for(driver, script, timeout=20.0, what="condition"):
    deadline = time.monotonic() + timeout
    while True:
        v = driver.execute_script(script)
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}: {script}")
        time.sleep(0.05)


def table_rows(driver):
    return driver.execute_script("""
        return Array.from(document.querySelectorAll('#tagrows tr[data-tag]')).map(function (tr) {
          var c = function (k) { return tr.querySelector('.' + k).textContent.trim(); };
          return {tag: +tr.dataset.tag, name: c('name'), status: c('status'), lat: c('lat'),
                  lon: c('lon'), axes: c('axes'), heard: c('heard'), rssi: c('rssi')};
        });""")


def count(driver, selector):
    return driver.execute_script(f"return document.querySelectorAll({selector!r}).length;")


def test_page_in_headless_chromium(tmp_path):
    stream = recorded_stream()
    half = len(stream) // 2
    feed = Feed(ORIGIN, tag_names=TAG_NAMES)
    with serving(feed) as server:
        for kind, msg in stream[:half]:              # before the page opens: from the full state
            assert feed.publish(kind, msg) is not None or kind == "pose"
        driver = _chrome()
        try:
            driver.get(server.url)
            wait_for(driver, "return window.gc && window.gc.states > 0", what="first state")
            assert driver.execute_script("return window.gc.leaflet") is True
            for kind, msg in stream[half:]:           # live, as a flight would send them
                feed.publish(kind, msg)
            last = feed.seq
            wait_for(driver, f"return window.gc.shown[{last}] !== undefined", what="last event")
            wait_for(driver, "return window.gc.states > 2", what="a periodic state")

            # latency: a message handed to the server -> drawn in the page (same clock)
            latencies = []
            for k in range(8):
                fin = FINAL[1]
                est = {"tag": 1, "time": 200.0 + k, "x": fin["x"] + 0.5 * k, "y": fin["y"],
                       "cov": fin["cov"], "det_cov": 3.2e5, "localized": False,
                       "n_eff": 900.0, "n_updates": 200 + k}
                t0 = time.time()
                seq = feed.publish("estimate", est)["seq"]
                shown_ms = wait_for(driver, f"return window.gc.shown[{seq}]", what=f"event {seq}")
                latencies.append(shown_ms / 1000.0 - t0)
                time.sleep(0.15)
            lat_med, lat_max = statistics.median(latencies), max(latencies)
            print(f"\nweb map update latency (handed to server -> drawn): median "
                  f"{lat_med * 1e3:.0f} ms, max {lat_max * 1e3:.0f} ms over {len(latencies)}")
            assert lat_max < LATENCY_BOUND_S

            rows = {r["tag"]: r for r in table_rows(driver)}
            assert [rows[k]["name"] for k in (0, 1, 2)] == TAG_NAMES
            assert [rows[k]["status"].lower() for k in (0, 1, 2)] == \
                ["localized", "tracking", "searching"]
            finals = {0: (FINAL[0]["x"], FINAL[0]["y"]), 1: (FINAL[1]["x"] + 3.5, FINAL[1]["y"])}
            for tag, (x, y) in finals.items():
                lat, lon = expected_latlon(x, y)
                for key, want in (("lat", lat), ("lon", lon)):     # 5 decimals, rounded
                    text = rows[tag][key]
                    assert re.fullmatch(r"-?\d+\.\d{5}", text), text
                    assert abs(float(text) - want) <= 0.5e-5 + 1e-12, (key, text, want)
                major, minor, _ = ellipse_axes(FINAL[tag]["cov"])
                assert rows[tag]["axes"] == f"{major:.0f} \u00d7 {minor:.0f}"
            assert rows[2]["lat"] == "\u2013" and rows[2]["heard"] != "\u2013"
            last_pulse2 = [m for k, m in stream if k == "pulse" and m["tag"] == 2][-1]
            assert rows[2]["rssi"] == f"{last_pulse2['rssi_db']:.1f}"

            # map layers: one SVG path per drawn pulse / ellipse / estimate, the track, the vehicle
            n_pulses_with_pose = sum(1 for k, m in stream if k == "pulse" and m["pose_valid"])
            assert count(driver, "path.gc-pulse") == n_pulses_with_pose
            assert count(driver, "path.gc-ellipse") == 2
            assert count(driver, "path.gc-estimate") == 2
            assert count(driver, "path.gc-track") == 1
            assert count(driver, ".gc-vehicle") == 1
            assert count(driver, "path.gc-grid") >= 4 and count(driver, ".gc-grid-label") >= 4
            assert count(driver, ".leaflet-control-scale-line") == 1
            heading = driver.execute_script(
                "return document.querySelector('.gc-vehicle .gc-heading').style.transform")
            assert heading.startswith("rotate(") and heading.endswith("deg)")
            assert float(heading[7:-4]) == pytest.approx(feed.pose["heading_deg"], abs=1e-3)
            assert "LIVE" in driver.find_element("id", "conn").text
            assert driver.execute_script("return window.gc.badEvents") == 0

            shot = tmp_path / "web_map.png"
            driver.save_screenshot(str(shot))
            shutil.copy(shot, "/tmp/web_map_screenshot.png")
            assert shot.stat().st_size > 10000
            # a phone-/portrait-sized view stacks map and table, table still complete
            driver.set_window_size(800, 1280)
            time.sleep(0.3)
            driver.save_screenshot(str(tmp_path / "web_map_portrait.png"))
            shutil.copy(tmp_path / "web_map_portrait.png", "/tmp/web_map_screenshot_portrait.png")
            assert len(table_rows(driver)) == 3
        finally:
            driver.quit()
        assert server.handler_errors == 0


def test_page_without_leaflet_says_so_and_keeps_the_table(tmp_path):
    feed = Feed(ORIGIN)
    with serving(feed, leaflet_dir=str(tmp_path / "no-leaflet")) as server:
        feed.publish("estimate", dict(FINAL[0], tag=0, time=1.0, det_cov=2300.0, n_eff=1.0,
                                      n_updates=1))
        driver = _chrome()
        try:
            driver.get(server.url)
            wait_for(driver, "return window.gc && window.gc.states > 0", what="first state")
            assert driver.execute_script("return window.gc.leaflet") is False
            msg = driver.find_element("id", "noleaflet")
            assert msg.is_displayed() and "libjs-leaflet" in msg.text
            rows = table_rows(driver)
            assert len(rows) == 1 and rows[0]["status"].lower() == "localized"
            assert abs(float(rows[0]["lat"]) - expected_latlon(FINAL[0]["x"], FINAL[0]["y"])[0]) <= 5.01e-6
        finally:
            driver.quit()


# --- gyrocopter monitor --web -------------------------------------------------------------

def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_monitor_web_serves_what_it_decodes():
    zmq = pytest.importorskip("zmq")
    import pmt  # noqa: F401
    from gnuradio.gyrocopter.cli.main import main as cli_main
    from gnuradio.gyrocopter.pmtdict import to_pmt

    zport, wport = free_port(), free_port()
    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.bind(f"tcp://127.0.0.1:{zport}")
    est = dict(FINAL[0], tag=0, time=1.0, det_cov=2300.0, n_eff=1.0, n_updates=3)
    frames = [pmt.serialize_str(to_pmt(est)), b"\x00garbage"]
    rc, err = {}, io.StringIO()

    def run():
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            rc["rc"] = cli_main(["monitor", f"tcp://127.0.0.1:{zport}", "--web", "--port",
                                 str(wport), "--origin=" + ",".join(map(str, ORIGIN)),
                                 "--duration", "4", "--quiet"])

    t = threading.Thread(target=run)
    t.start()
    try:
        state = None
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline:
            for f in frames:
                pub.send(f)
            try:
                state = json.loads(get(f"http://127.0.0.1:{wport}/state", timeout=1)[2])
                if state["tags"] and state["tags"][0]["status"] == "localized":
                    break
            except OSError:
                pass
            time.sleep(0.1)
    finally:
        t.join(10)
        pub.close()
    assert rc.get("rc") == 0, err.getvalue()
    assert state and state["tags"][0]["status"] == "localized"
    assert state["tags"][0]["lat_deg"] == pytest.approx(
        expected_latlon(FINAL[0]["x"], FINAL[0]["y"])[0], abs=1e-9)
    assert f"web map on http://127.0.0.1:{wport}/" in err.getvalue()
    with pytest.raises(OSError):           # closed with the monitor
        get(f"http://127.0.0.1:{wport}/state", timeout=1)
    # --web without an origin: one-line error naming the option
    err2 = io.StringIO()
    with contextlib.redirect_stderr(err2):
        assert cli_main(["monitor", f"tcp://127.0.0.1:{zport}", "--web", "--duration", "1"]) == 2
    assert "--origin" in err2.getvalue() and "Traceback" not in err2.getvalue()


def test_monitor_table_shows_latitude_longitude_with_origin():
    """`gyrocopter monitor --origin` (no --web): the text table is geodetic too."""
    import pmt
    import zmq

    from gnuradio.gyrocopter.cli.main import main as cli_main
    from gnuradio.gyrocopter.pmtdict import to_pmt

    zport = free_port()
    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.bind(f"tcp://127.0.0.1:{zport}")
    est = dict(FINAL[0], tag=0, time=1.0, det_cov=2300.0, n_eff=1.0, n_updates=3)
    out, err, rc = io.StringIO(), io.StringIO(), {}

    def run():
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc["rc"] = cli_main(["monitor", f"tcp://127.0.0.1:{zport}", "--interval", "0.2",
                                 "--origin=" + ",".join(map(str, ORIGIN)), "--duration", "3"])

    t = threading.Thread(target=run)
    t.start()
    try:
        while t.is_alive():                 # a SUB joins late: keep publishing until it ends
            pub.send(pmt.serialize_str(to_pmt(est)))
            time.sleep(0.1)
    finally:
        t.join(10)
        pub.close()
    assert rc.get("rc") == 0, err.getvalue()
    lat, lon = expected_latlon(FINAL[0]["x"], FINAL[0]["y"])[:2]
    assert f"{lat:.5f}" in out.getvalue() and f"{lon:.5f}" in out.getvalue()
    # a bad origin is refused naming the option
    with contextlib.redirect_stderr(io.StringIO()) as bad:
        with pytest.raises(SystemExit):
            cli_main(["monitor", f"tcp://127.0.0.1:{zport}", "--origin", "91,0"])
    assert "--origin" in bad.getvalue()


# --- the GRC block ----------------------------------------------------------------------

def test_web_map_block_in_a_flowgraph():
    import pmt
    from gnuradio import blocks, gr
    from gnuradio.gyrocopter.pmtdict import to_pmt
    from gnuradio.gyrocopter.web_map_block import web_map

    blk = web_map(ORIGIN[0], ORIGIN[1], ORIGIN[2], port=0, tag_names=TAG_NAMES)
    est = dict(FINAL[1], tag=1, time=1.0, det_cov=3.2e5, n_eff=1.0, n_updates=3)
    blk.handle("estimate", to_pmt(est))
    blk.handle("pose", pmt.from_long(3))             # not a dict: dropped, counted
    blk.handle("pose", to_pmt({"time": 1.0, "x": float("inf"), "y": 0.0, "z": 0.0, "yaw": 0.0}))
    assert blk.n_dropped == 2
    tb = gr.top_block()
    strobe = blocks.message_strobe(to_pmt({"time": 2.0, "x": 30.0, "y": 40.0, "z": 80.0,
                                           "yaw": 0.3}), 50)
    tb.msg_connect(strobe, "strobe", blk, "pose")
    tb.start()
    try:
        deadline = time.monotonic() + 10
        state = None
        while time.monotonic() < deadline:
            try:
                state = json.loads(get(blk.url + "state", timeout=1)[2])
                if state["pose"]:
                    break
            except OSError:
                pass
            time.sleep(0.05)
    finally:
        tb.stop()
        tb.wait()
        blk.close()
    assert state["pose"]["lat_deg"] == pytest.approx(expected_latlon(30.0, 40.0, 80.0)[0], abs=1e-12)
    rows = {r["tag"]: r for r in state["tags"]}
    assert rows[1]["status"] == "tracking" and rows[0]["status"] == "searching"


def test_web_map_block_yaml_compiles_with_grcc(tmp_path):
    import yaml
    from test_grc_examples import grc_env
    grcc = shutil.which("grcc")
    assert grcc, "grcc (Debian package gnuradio) is not on PATH"
    fg = {"options": {"parameters": {"id": "web_map_fg", "generate_options": "no_gui",
                                     "output_language": "python", "title": "web map"},
                      "states": {"coordinate": [8, 8], "rotation": 0, "state": "enabled"}},
          "blocks": [
              {"name": "web", "id": "gyrocopter_web_map",
               "parameters": {"origin_lat": "-35.47", "origin_lon": "138.47", "origin_alt": "150.0",
                              "bind": "127.0.0.1", "port": "0", "tag_names": "['possum']"},
               "states": {"coordinate": [300, 100], "rotation": 0, "state": "enabled"}},
              {"name": "strobe", "id": "blocks_message_strobe",
               "parameters": {"msg": "pmt.PMT_T", "period": "1000"},
               "states": {"coordinate": [50, 100], "rotation": 0, "state": "enabled"}}],
          "connections": [["strobe", "strobe", "web", "pose"]],
          "metadata": {"file_format": 1}}
    path = tmp_path / "web_map_fg.grc"
    path.write_text(yaml.safe_dump(fg))
    proc = subprocess.run([grcc, "-o", str(tmp_path), str(path)], env=grc_env(),
                          capture_output=True, text=True, timeout=120)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    script = (tmp_path / "web_map_fg.py").read_text()
    assert ("web_map(-35.47, 138.47, origin_alt=150.0, bind='127.0.0.1', port=0, "
            "tag_names=['possum'], tag_freqs=None, actions=False, token_file='', "
            "utc_offset_s=0.0, detector=None)") in script
    # the generated flowgraph runs: starts the server, drops the strobe's non-dict, stops
    run = subprocess.run([sys.executable, str(tmp_path / "web_map_fg.py")], env=grc_env(),
                         stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120)
    out = run.stdout + run.stderr
    assert run.returncode == 0 and "web map on http://127.0.0.1:" in out, out
    assert "Traceback" not in out, out
