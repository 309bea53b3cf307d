"""Ground-station messages (docs/field.md, "Ground-station messages"): the
tracker's results as STATUSTEXT and NAMED_VALUE_FLOAT through the commander.

The reports are checked as made (text, sizes, coordinates, rate limits, bad
input); then a pymavlink receiver on loopback plays the ground station: the
commander is stepped on a virtual clock and, after each step, the test waits
for exactly the messages the commander counts as sent, so every time and
count asserted is exact; last, the two blocks run in a flowgraph.
"""
import math
import socket
import time

import numpy as np
import pytest

from gnuradio.gyrocopter.core.confidence import CHI2_2DOF_95, ellipse_axes
from gnuradio.gyrocopter.core.frames import enu_to_geodetic, geodetic_to_enu
from gnuradio.gyrocopter.core.messages import MessageError
from gnuradio.gyrocopter.mavlink.commander import SetpointCommander
from gnuradio.gyrocopter.mavlink.gcs_reports import TagReporter, radius_95
from gnuradio.gyrocopter.mavlink.link import dialect, import_mavutil

mavutil = import_mavutil()
MAV = dialect()
ORIGIN = (-34.4400, 148.7200, 450.0)


def pulse(tag=3, t=10.0, rssi=-71.2, freq=150.0215e6):
    return {"tag": tag, "freq_hz": freq, "time": t, "rssi_db": rssi, "snr_db": 20.0,
            "noise_db": -95.0, "width_s": 0.018, "pose_valid": False}


def estimate(tag=3, t=20.0, x=250.0, y=-80.0, sxx=400.0, syy=100.0, sxy=50.0, localized=False):
    return {"tag": tag, "time": t, "x": x, "y": y, "cov": [sxx, sxy, sxy, syy],
            "det_cov": sxx * syy - sxy * sxy, "localized": localized, "n_eff": 500.0,
            "n_updates": 10}


def texts(messages):
    return [m["text"] for m in messages if "text" in m]


def values(messages):
    return [(m["name"], m["value"]) for m in messages if "name" in m]


# --- the reports ------------------------------------------------------------------------

def test_first_heard_localized_and_values():
    rep = TagReporter(origin=ORIGIN, n_tags=5, value_interval_s=5.0, update_interval_s=60.0)
    out = rep.on_pulse(pulse())
    assert texts(out) == ["tag3 heard 150.0215MHz -71dB"]
    assert values(out) == [("t3_rssi", pytest.approx(-71.2))]
    assert rep.on_pulse(pulse(t=11.0)) == []                 # heard once; rssi 1 s later: no
    assert values(rep.on_pulse(pulse(t=15.0, rssi=-65.0))) == [("t3_rssi", -65.0)]
    out = rep.on_estimate(estimate(t=20.0))
    assert texts(out) == []                                  # heard already, not localized
    r95 = radius_95([400.0, 50.0, 50.0, 100.0])
    assert values(out) == [("t3_r95", pytest.approx(r95))]
    # the 95 % radius: the semi-major axis of the chi-square(2) 95 % ellipse
    lam = np.linalg.eigvalsh([[400.0, 50.0], [50.0, 100.0]]).max()
    assert r95 == pytest.approx(math.sqrt(CHI2_2DOF_95 * lam)) == pytest.approx(
        ellipse_axes([400.0, 50.0, 50.0, 100.0])[0])
    out = rep.on_estimate(estimate(t=22.0, x=260.0, y=-75.0, localized=True))
    (loc,) = texts(out)
    assert values(out) == []                                 # r95 sent 2 s ago
    lat0, lon0, _ = enu_to_geodetic(260.0, -75.0, 0.0, *ORIGIN)
    assert loc == f"tag3 loc {float(lat0):.5f} {float(lon0):.5f} +-{round(r95)}m"
    assert loc.startswith("tag3 loc -34.4406")
    assert len(loc) <= 50
    # the reported latitude/longitude is the estimate within rounding (5 decimals ~ 1 m)
    _, _, lat, lon, _ = loc.split()
    e, n, _ = geodetic_to_enu(float(lat), float(lon), ORIGIN[2], *ORIGIN)
    assert math.hypot(float(e) - 260.0, float(n) + 75.0) < 1.0
    # refinements: not within update_interval_s, then only if it moved or tightened
    assert texts(rep.on_estimate(estimate(t=50.0, x=300.0, localized=True))) == []
    assert texts(rep.on_estimate(estimate(t=90.0, x=262.0, y=-75.0, localized=True))) == []
    upd = texts(rep.on_estimate(estimate(t=90.0, x=262.0, y=-75.0, sxx=100.0, syy=25.0,
                                         sxy=10.0, localized=True)))
    assert len(upd) == 1 and upd[0].startswith("tag3 loc ") and upd[0].endswith(
        f"+-{round(radius_95([100.0, 10.0, 10.0, 25.0]))}m")
    assert rep.stats == {"pulses": 3, "estimates": 5, "dropped": 0, "texts": 3, "values": 5}


def test_an_estimate_alone_is_heard_and_reports_enu_without_an_origin():
    rep = TagReporter(origin=None)
    out = rep.on_estimate(estimate(tag=0, localized=True, x=123.4, y=-45.6))
    assert texts(out) == ["tag0 heard", f"tag0 loc E123 N-46 +-{round(radius_95([400, 50, 50, 100]))}m"]


def test_field_sizes_hold_for_long_names_far_places_and_big_ellipses():
    rep = TagReporter(origin=(-89.9, -179.9, 0.0), tag_names=["koala-with-a-very-long-collar-name"
                                                              "-number-seventeen"] + [""] * 9999)
    out = rep.on_pulse(pulse(tag=0, freq=1234.56789e6, rssi=-249.0))
    out += rep.on_estimate(estimate(tag=0, x=-9e5, y=-9e5, sxx=1e13, syy=1e13, sxy=0.0,
                                    localized=True))
    out += rep.on_pulse(pulse(tag=9999)) + rep.on_estimate(estimate(tag=9999, localized=True))
    for m in out:
        if "text" in m:
            assert 0 < len(m["text"]) <= 50 and m["text"].isascii()
        else:
            assert 0 < len(m["name"]) <= 10 and math.isfinite(m["value"])
    loc = [t for t in texts(out) if " loc " in t][0]
    r = round(radius_95([1e13, 0.0, 0.0, 1e13]))
    assert r == round(math.sqrt(CHI2_2DOF_95 * 1e13)) and r > 7e6
    assert loc.startswith("koala") and loc.endswith(f"+-{r}m") and len(loc) == 50
    assert ("t9999_rssi", -71.2) in values(out)


def test_bad_pulses_and_estimates_are_dropped_and_counted():
    warnings = []
    rep = TagReporter(origin=ORIGIN, n_tags=4, log=lambda level, text: warnings.append(text))
    nan = float("nan")
    bad_estimates = [
        "not a dict", {"tag": 1}, estimate(tag=1, sxx=nan), estimate(tag=1, x=math.inf),
        estimate(tag=1, x=1e308), estimate(tag=7), estimate(tag=-1),
        estimate(tag=1, sxx=-4.0), estimate(tag=1, sxx=1.0, syy=1.0, sxy=5.0),
        dict(estimate(tag=1), cov=[1.0, 2.0]), dict(estimate(tag=1), cov=[1.0, 0.5, -0.5, 1.0]),
        dict(estimate(tag=1), localized="yes"), dict(estimate(tag=1), det_cov=-1.0)]
    bad_pulses = [None, pulse(tag=9), pulse(tag=1, rssi=1e308), pulse(tag=1, rssi=nan),
                  dict(pulse(tag=1), tag=1.5)]
    for e in bad_estimates:
        assert rep.on_estimate(e) == []
    for p in bad_pulses:
        assert rep.on_pulse(p) == []
    assert rep.stats["dropped"] == len(bad_estimates) + len(bad_pulses) == 18
    assert rep.dropped == {"malformed": 9, "position": 1, "tag": 3, "covariance": 4, "rssi": 1}
    assert rep.stats["texts"] == rep.stats["values"] == 0 and not rep._tags
    assert len(warnings) == 3 + 0                # the first three, then every 100th
    # and it goes on with the next sound message
    assert texts(rep.on_estimate(estimate(tag=1, localized=True)))[1].startswith("tag1 loc")


def test_reporter_parameters_are_checked():
    for kw, match in ((dict(origin=(100.0, 0.0)), "origin"), (dict(origin=(0.0,)), "origin"),
                      (dict(origin=(float("nan"), 0.0)), "origin lat"),
                      (dict(n_tags=-1), "n_tags"), (dict(value_interval_s=-1), "value_interval"),
                      (dict(update_interval_s=float("inf")), "update_interval")):
        with pytest.raises(ValueError, match=match):
            TagReporter(**kw)


def test_commander_queue_keeps_events_and_the_latest_values():
    c = SetpointCommander(enable=True)
    c.submit_gcs({"name": "t1_rssi", "value": -80.0})
    c.submit_gcs({"text": "tag1 heard"})
    c.submit_gcs({"name": "t1_rssi", "value": -70.0})        # replaces the queued one
    assert list(c._gcs) == [("value", b"t1_rssi", -70.0), ("text", "tag1 heard", 6)]
    assert c.stats["gcs_replaced"] == 1
    for k in range(18):
        c.submit_gcs({"name": f"t{k}_r95", "value": float(k)})
    assert len(c._gcs) == 20
    c.submit_gcs({"text": "tag2 loc -34.43780 148.72250 +-34m", "severity": 5})
    # full: the oldest value made room, every text is kept
    assert len(c._gcs) == 20 and c.stats["gcs_dropped"] == 1
    assert [q[1] for q in c._gcs if q[0] == "text"] == ["tag1 heard",
                                                         "tag2 loc -34.43780 148.72250 +-34m"]
    assert ("value", b"t1_rssi", -70.0) not in c._gcs
    with pytest.raises(MessageError, match="gcs"):
        c.submit_gcs({"name": "x", "value": float("nan")})
    off = SetpointCommander(enable=False)
    off.submit_gcs("tag1 heard")
    assert off.stats["gcs_dropped"] == 1 and not off._gcs


# --- a pymavlink ground station on loopback -------------------------------------------------

def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class GroundStation:
    """A pymavlink receiver on udpin:127.0.0.1:PORT (a router's port in the field)."""

    def __init__(self):
        self.port = free_udp_port()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=255,
                                               source_component=190)
        self.messages = []          # (virtual time, msg)

    def receive(self, now, until, timeout=5.0):
        """Read until ``until()`` holds (a count the sender keeps), stamping ``now``."""
        end = time.monotonic() + timeout
        while not until():
            msg = self.conn.recv_match(blocking=True, timeout=max(0.01, end - time.monotonic()))
            if msg is not None and msg.get_type() != "BAD_DATA":
                self.messages.append((now, msg))
            elif time.monotonic() > end:
                raise AssertionError("messages never arrived")

    def of_type(self, *types):
        return [(t, m) for t, m in self.messages if m.get_type() in types]

    def close(self):
        self.conn.close()


@pytest.fixture
def ground_station():
    gs = GroundStation()
    yield gs
    gs.close()


def test_reports_reach_a_pymavlink_ground_station_parsed_sized_and_rate_limited(ground_station):
    gs = ground_station
    clock = [1000.0]
    # disabled commander with gcs_when_disabled: the reports pass, nothing else does
    cmd = SetpointCommander(f"udpout:127.0.0.1:{gs.port}", enable=False, gcs_when_disabled=True,
                            set_mode=True, gcs_rate_hz=1.0, clock=lambda: clock[0])
    rep = TagReporter(origin=ORIGIN, n_tags=3, value_interval_s=2.0)
    cmd.open()
    sent = lambda: len(gs.of_type("STATUSTEXT", "NAMED_VALUE_FLOAT"))  # noqa: E731
    vehicle = MAV.MAVLink(None, srcSystem=1, srcComponent=1)
    armed_guided = vehicle.decode(bytearray(vehicle.heartbeat_encode(2, 3, 128 | 1, 4, 4)
                                            .pack(vehicle)))
    bad = 0
    try:
        for k in range(300):                        # 30 s at 10 Hz
            now = round(1000.0 + 0.1 * k, 9)
            clock[0] = now
            t = 0.1 * k                             # receiver time of the tracker
            if k % 10 == 0:                         # 1 Hz pulses of three tags
                for tag in range(3):
                    for m in rep.on_pulse(pulse(tag=tag, t=t, rssi=-80.0 + tag)):
                        cmd.submit_gcs(m)
            if k % 5 == 0:                          # 2 Hz estimates, tag 1 localized at 12 s
                for m in rep.on_estimate(estimate(tag=1, t=t, localized=t >= 12.0)):
                    cmd.submit_gcs(m)
                rep.on_estimate(estimate(tag=1, t=t, sxx=float("nan")))
                rep.on_estimate(estimate(tag=5, t=t))
                bad += 2
            # the vehicle armed in GUIDED and a planner's setpoint: still nothing moves
            cmd.deliver(armed_guided, now)
            cmd.submit({"time": now, "vx": 5.0, "vy": 0.0, "vz": 0.0, "yaw_rate": 0.7,
                        "mode": "continuous", "target_tag": 1}, now)
            cmd.step(now)
            gs.receive(now, lambda: sent() == cmd.stats["gcs_sent"])
    finally:
        cmd.close()
    assert rep.stats["dropped"] == bad == 120
    assert rep.dropped == {"malformed": 60, "tag": 60}     # NaN: the schema's finite check
    got = gs.of_type("STATUSTEXT", "NAMED_VALUE_FLOAT")
    # rate-limited: a burst of 2 at most, then at most 1 per second
    times = [t for t, _ in got]
    for i in range(2, len(times)):
        assert times[i] - times[i - 2] >= 1.0 - 1e-6
    assert len(got) <= 2 + 30 and len(got) >= 29
    # every text parses, fits, and the events all arrived (never dropped for values)
    status = [(t, m.text if isinstance(m.text, str) else m.text.decode(), m.severity)
              for t, m in got if m.get_type() == "STATUSTEXT"]
    assert all(len(text) <= 50 and text.isascii() for _, text, _ in status)
    labels = [text for _, text, _ in status]
    assert labels[:3] == ["tag0 heard 150.0215MHz -80dB", "tag1 heard 150.0215MHz -79dB",
                          "tag2 heard 150.0215MHz -78dB"]
    (loc,) = [(t, text, sev) for t, text, sev in status if " loc " in text]
    assert loc[1] == rep.location_text(1, 250.0, -80.0, radius_95([400, 50, 50, 100]))
    assert loc[2] == 5 and 1012.0 <= loc[0] <= 1012.0 + 10.0
    nvf = [(t, m.name if isinstance(m.name, str) else m.name.decode(), m.value)
           for t, m in got if m.get_type() == "NAMED_VALUE_FLOAT"]
    assert nvf and all(1 <= len(name) <= 10 and math.isfinite(v) for _, name, v in nvf)
    assert {name for _, name, _ in nvf} == {"t0_rssi", "t1_rssi", "t2_rssi", "t1_r95"}
    assert cmd.stats["gcs_replaced"] > 0          # stale values replaced, not queued
    # nothing but heartbeats and these went to the "autopilot"
    others = {m.get_type() for _, m in gs.messages} - {"STATUSTEXT", "NAMED_VALUE_FLOAT"}
    assert others <= {"HEARTBEAT"}
    assert cmd.stats["sent"] == cmd.stats["mode_requests"] == 0 and cmd.state == "disabled"
    assert cmd.faults == 0


def test_gcs_reporter_block_into_the_commander_block(ground_station):
    import pmt
    from gnuradio import gr

    from gnuradio import gyrocopter
    from gnuradio.gyrocopter.pmtdict import to_pmt

    gs = ground_station
    tb = gr.top_block()
    reporter = gyrocopter.gcs_reporter(origin=ORIGIN, n_tags=2)
    commander = gyrocopter.mavlink_commander(f"udpout:127.0.0.1:{gs.port}", enable=False,
                                             gcs_when_disabled=True, gcs_rate_hz=5.0)
    tb.msg_connect(reporter, "gcs", commander, "gcs")
    tb.start()
    post = reporter.to_basic_block()._post
    try:
        post(pmt.intern("estimates"), to_pmt(estimate(tag=1, localized=True)))
        post(pmt.intern("estimates"), to_pmt(estimate(tag=1, x=1e308)))
        post(pmt.intern("pulses"), pmt.intern("garbage"))
        text = rep_text = TagReporter(origin=ORIGIN).location_text(
            1, 250.0, -80.0, radius_95([400, 50, 50, 100]))
        assert text == rep_text

        def arrived():
            return any((m.text if isinstance(m.text, str) else m.text.decode()) == text
                       for _, m in gs.of_type("STATUSTEXT"))

        end = time.monotonic() + 30.0
        while not arrived() and time.monotonic() < end:
            msg = gs.conn.recv_match(blocking=True, timeout=0.5)
            if msg is not None:
                gs.messages.append((None, msg))
        assert arrived()
        end = time.monotonic() + 10.0
        while reporter.stats["dropped"] < 2 and time.monotonic() < end:
            time.sleep(0.01)
    finally:
        tb.stop()
        tb.wait()
    assert reporter.stats["dropped_by_reason"] == {"position": 1, "malformed": 1}
    assert reporter.stats["errors"] == 0
    assert not gs.of_type("SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG")


# --- wired in the live flowgraphs ---------------------------------------------------------

@pytest.mark.parametrize("example", ["gyrocopter_b200mini.grc", "gyrocopter_b200mini_gui.grc"])
def test_b200mini_flowgraphs_wire_the_reports_and_the_clock(example):
    import os

    import yaml
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    with open(os.path.join(root, "examples", example)) as fh:
        graph = yaml.safe_load(fh)
    blocks = {b["name"]: b for b in graph["blocks"]}
    links = {tuple(c[:4]) for c in graph["connections"]}
    reporter = [n for n, b in blocks.items() if b["id"] == "gyrocopter_gcs_reporter"]
    assert len(reporter) == 1
    r = reporter[0]
    assert {("detector", "pulses", r, "pulses"), ("tracker", "estimates", r, "estimates"),
            (r, "gcs", "commander", "gcs"),
            ("telemetry", "clock_offset", "recorder", "clock_offset")} <= links
    # one origin for the telemetry's frame, the reports and the recording
    assert blocks[r]["parameters"]["origin"] == "origin"
    assert blocks["recorder"]["parameters"]["origin"] == "origin"
    assert "origin[0]" in blocks["telemetry"]["parameters"]["origin_lat"]
    assert blocks["origin_lla"]["parameters"]["value"] == ""        # the EKF origin by default
    assert "else None" in blocks["origin"]["parameters"]["value"]
    # the reports reach the ground station while the commander is disabled
    assert blocks["commander"]["parameters"]["gcs_when_disabled"] == "True"
    assert blocks["enable_commander"]["parameters"]["value"] == "0"
