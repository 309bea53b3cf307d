"""`gyrocopter fly SITE --check` against the simulated vehicle and the
simulated radio: every item reported, and each failing condition (no GPS
fix, GUID_TIMEOUT out of range, a CW carrier on a channel, no heartbeat, low
battery, a PX4 parameter) flips its own item to fail while the others stay."""
import json
import math
import os
import sys

import pytest

from gnuradio.gyrocopter.cli.main import main
from gnuradio.gyrocopter.mavlink.simulated_vehicle import MavlinkVehicle

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_mavlink_vehicle import free_udp_port  # noqa: E402

ITEMS = {"streaming", "heartbeat", "mode", "GPS", "battery", "GUID_TIMEOUT", "ATC_SLEW_YAW",
         "ATC_RATE_Y_MAX", "FENCE_ENABLE", "FENCE_TYPE", "FENCE_ACTION", "FENCE_ALT_MAX",
         "FENCE_RADIUS", "home", "polygon fence", "area", "no-fly 0", "flight time"}


def check(tmp_path, capsys, vehicle_kw=None, extra=(), site="example"):
    port = free_udp_port()
    vehicle = MavlinkVehicle(connections=(f"udpin:127.0.0.1:{port}",), **(vehicle_kw or {}))
    vehicle.start()
    try:
        rc = main(["fly", site, "--check", "--radio", "sim", "--link",
                   f"udpout:127.0.0.1:{port}", "--heartbeat-wait", "3", "-o",
                   str(tmp_path / "check"), "--json", *extra])
    finally:
        vehicle.stop()
    out = capsys.readouterr().out
    result = json.loads(out.strip().splitlines()[-1])
    return rc, result, {it["item"]: it for it in result["items"]}


def test_check_reports_every_item_and_passes_on_a_ready_vehicle(tmp_path, capsys):
    rc, result, items = check(tmp_path, capsys)
    assert rc == 0 and result["status"] in ("pass", "warn")
    assert ITEMS <= set(items), ITEMS - set(items)
    assert sum(1 for k in items if k.startswith("channel ")) == 5
    assert result["counts"]["fail"] == 0, [i for i in result["items"] if i["status"] == "fail"]
    for name in ("streaming", "heartbeat", "GPS", "battery", "GUID_TIMEOUT", "FENCE_RADIUS"):
        assert items[name]["status"] == "pass", items[name]
    for name in ("check.json", "check.txt", "scan.png"):
        assert os.path.getsize(tmp_path / "check" / name) > 0
    with open(tmp_path / "check" / "check.json") as f:
        assert json.load(f)["status"] == result["status"]


FLIPS = [
    ({"gps_fix": 1}, (), "GPS"),
    ({"params": {"GUID_TIMEOUT": 10.0}}, (), "GUID_TIMEOUT"),
    ({"params": {"FENCE_RADIUS": 500.0}}, (), "FENCE_RADIUS"),     # the area sticks out
    ({}, ("--sim-cw-hz", "150.0805e6"), "channel tag2 150.0800 MHz"),
    ({"heartbeat": False}, (), "heartbeat"),
    ({"battery_pct": 15.0}, (), "battery"),
]


@pytest.mark.parametrize("vehicle_kw, extra, failing", FLIPS, ids=[f[2] for f in FLIPS])
def test_each_failing_condition_fails_its_item(tmp_path, capsys, vehicle_kw, extra, failing):
    rc, result, items = check(tmp_path, capsys, vehicle_kw, extra)
    assert rc == 1 and result["status"] == "fail"
    assert items[failing]["status"] == "fail", items[failing]
    others = [i["item"] for i in result["items"] if i["status"] == "fail"]
    assert others == [failing], others         # nothing else fails with it


# -- the polygon fence, vertex by vertex --------------------------------------------------

SITE_POLYGON = [(-34.4400, 148.7200), (-34.4400, 148.7309), (-34.4310, 148.7309),
                (-34.4310, 148.7200)]           # example.yaml's area


def grown(polygon, metres):
    """The rectangle's corners moved out diagonally by ``metres`` along each axis."""
    lat0 = sum(p[0] for p in polygon) / len(polygon)
    lon0 = sum(p[1] for p in polygon) / len(polygon)
    dlat = metres / 111_195.0
    dlon = dlat / math.cos(math.radians(lat0))
    return [(lat + math.copysign(1.0, lat - lat0) * dlat,
             lon + math.copysign(1.0, lon - lon0) * dlon) for lat, lon in polygon]


def fence_items(polygon, command=5001):
    return {k: {"seq": k, "command": command, "param1": float(len(polygon)), "lat": lat,
                "lon": lon} for k, (lat, lon) in enumerate(polygon)}


def test_fence_compared_vertex_by_vertex():
    from gnuradio.gyrocopter.analysis.preflight import fence_check
    from gnuradio.gyrocopter.core.paths import data_path
    from gnuradio.gyrocopter.core.site import load_site
    site = load_site(data_path("sites", "example.yaml"))
    # the site's own polygon, in any start and direction: pass
    for poly in (SITE_POLYGON, SITE_POLYGON[2:] + SITE_POLYGON[:2], SITE_POLYGON[::-1]):
        status, detail = fence_check(site, 4, fence_items(poly))
        assert status == "pass" and "within 0 m" in detail, detail
    # grown by docs/field.md's 70 m: each corner 99 m out, within the tolerance
    status, detail = fence_check(site, 4, fence_items(grown(SITE_POLYGON, 70.0)))
    assert status == "pass" and "within 99 m" in detail, detail
    # one corner 300 m out: holds the area, but not the site's polygon: warn, naming it
    moved = list(SITE_POLYGON)
    moved[2] = grown(SITE_POLYGON, 300.0)[2]
    status, detail = fence_check(site, 4, fence_items(moved))
    assert status == "warn" and "vertex 2 is 424 m" in detail, detail
    # one corner 100 m in: the fence cuts the area
    moved[2] = grown(SITE_POLYGON, -100.0)[2]
    status, detail = fence_check(site, 4, fence_items(moved))
    assert status == "fail" and "site vertex 2" in detail and "cuts" in detail, detail
    # another shape (5 vertices, holding the area), items lost, circles only, none
    five = grown(SITE_POLYGON, 70.0) + [(-34.4355, 148.7150)]
    five = five[:4] + [five[4]]
    assert fence_check(site, 5, fence_items(five))[0] == "warn"
    assert "2 read" in fence_check(site, 4, dict(list(fence_items(SITE_POLYGON).items())[:2]))[1]
    assert "no inclusion polygon" in fence_check(site, 4, fence_items(SITE_POLYGON, 5003))[1]
    assert fence_check(site, 0, {})[0] == "warn"


def test_check_reads_the_uploaded_fence_over_mavlink(tmp_path, capsys):
    rc, result, items = check(tmp_path, capsys, {"fence": grown(SITE_POLYGON, 70.0)})
    assert items["polygon fence"]["status"] == "pass", items["polygon fence"]
    shrunk = list(SITE_POLYGON)
    shrunk[1] = grown(SITE_POLYGON, -100.0)[1]
    rc, result, items = check(tmp_path / "2", capsys, {"fence": shrunk})
    assert rc == 1 and items["polygon fence"]["status"] == "fail", items["polygon fence"]
    assert [i["item"] for i in result["items"] if i["status"] == "fail"] == ["polygon fence"]


def test_px4_vehicle_is_checked_against_px4_parameters(tmp_path, capsys):
    site = tmp_path / "px4.yaml"
    from gnuradio.gyrocopter.core.paths import data_path
    text = open(data_path("sites", "example.yaml")).read().replace("autopilot: ardupilot",
                                                                    "autopilot: px4")
    site.write_text(text)
    rc, result, items = check(tmp_path, capsys, {"autopilot": "px4",
                                                 "params": {"COM_RC_OVERRIDE": 1}},
                              site=str(site))
    assert "COM_OF_LOSS_T" in items and "GUID_TIMEOUT" not in items
    assert items["COM_RC_OVERRIDE"]["status"] == "fail"
    assert items["COM_OF_LOSS_T"]["status"] == "pass"


def test_bad_site_is_one_line_and_status_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("origin: {lat_deg: -34.44, lon_deg: 148.72}\ntags: []\n")
    rc = main(["fly", str(bad), "--check", "--radio", "sim", "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "key 'tags'" in err and len(err.splitlines()) == 1
    assert not os.path.exists(tmp_path / "o")


def test_check_through_the_mavproxy_router(tmp_path, capsys):
    # the field's wiring (docs/field.md "The router"): the autopilot on MAVProxy's
    # master, the check on a udpin port MAVProxy pushes to, as the telemetry block
    import subprocess
    import time
    from test_vehicle_rehearsal import MAVPROXY
    if MAVPROXY is None:
        pytest.skip("MAVProxy (requirements-mavproxy.txt) not installed")
    master, out = free_udp_port(), free_udp_port()
    vehicle = MavlinkVehicle(connections=(f"udpin:127.0.0.1:{master}",))
    vehicle.start()
    proc = subprocess.Popen([sys.executable, MAVPROXY, f"--master=udpout:127.0.0.1:{master}",
                             f"--out=udpout:127.0.0.1:{out}", "--daemon", "--non-interactive",
                             "--streamrate=-1", f"--state-basedir={tmp_path}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            cwd=str(tmp_path))
    try:
        deadline = time.monotonic() + 20
        while not vehicle.peers and time.monotonic() < deadline:   # MAVProxy is up
            time.sleep(0.1)
        rc = main(["fly", "example", "--check", "--radio", "sim", "--link",
                   f"udpin:127.0.0.1:{out}", "--heartbeat-wait", "10", "-o",
                   str(tmp_path / "check"), "--json"])
    finally:
        proc.terminate()
        proc.wait(20)
        vehicle.stop()
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    items = {it["item"]: it for it in result["items"]}
    assert rc == 0 and result["counts"]["fail"] == 0, result["items"]
    for name in ("heartbeat", "GPS", "battery", "GUID_TIMEOUT", "FENCE_RADIUS", "home"):
        assert items[name]["status"] == "pass", items[name]
