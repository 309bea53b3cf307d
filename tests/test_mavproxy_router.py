"""The router people use (docs/field.md, "The router"): MAVProxy, headless,
between the autopilot and the two blocks, with --logfile for the flight's tlog.

The simulated vehicle (in-process, its own thread, on udpout to MAVProxy's
master port as a serial autopilot would push), MAVProxy (from the venv, a
subprocess), and the real telemetry source and commander on MAVProxy's two
loopback outputs, all on real clocks: every wait is on an observable
condition with a generous deadline, nothing decides on a sleep.
"""
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from gnuradio.gyrocopter.mavlink.commander import SetpointCommander
from gnuradio.gyrocopter.mavlink.simulated_vehicle import MavlinkVehicle
from gnuradio.gyrocopter.mavlink.telemetry_source import TelemetrySource
from gnuradio.gyrocopter.recordings.tlog_io import TlogReader

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
MAVPROXY = (shutil.which("mavproxy.py", path=os.path.dirname(sys.executable))
            or shutil.which("mavproxy.py"))
# the router command of docs/field.md, but for its serial master and its ports
ROUTER_FLAGS = ("--daemon", "--non-interactive", "--streamrate=-1", "--state-basedir=",
                "--logfile=", "--out=udpout:127.0.0.1:14550", "--out=udpin:127.0.0.1:14551")
HOST_BEHIND_S = 22 * 60.0

pytestmark = pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed "
                                "(scripts/setup.sh puts it in .venv; requirements-mavproxy.txt)")


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(what, predicate, timeout=60.0):
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.02)


def documented_router_command():
    with open(os.path.join(ROOT, "docs", "field.md")) as fh:
        text = fh.read()
    blocks = re.findall(r"```\n(.*?)```", text, flags=re.S)
    commands = [b.replace("\\\n", " ") for b in blocks if "mavproxy.py" in b]
    assert commands, "docs/field.md has no mavproxy.py command"
    return commands[0]


def test_documented_router_command_has_the_flags_the_test_runs():
    cmd = documented_router_command()
    for flag in ROUTER_FLAGS:
        assert flag in cmd, f"docs/field.md's router command lacks {flag}"
    assert ".venv/bin/mavproxy.py" in cmd and "--master=" in cmd
    with open(os.path.join(ROOT, "docs", "field_grc.md")) as fh:
        grc_doc = fh.read()
    for flag in ROUTER_FLAGS:
        assert flag in grc_doc, f"docs/field_grc.md's router command lacks {flag}"


class Router:
    """Vehicle -> MAVProxy -> telemetry source (udpin) and commander (udpout)."""

    def __init__(self, tmp_path):
        self.tmp = tmp_path
        pm, pt, pc = free_udp_port(), free_udp_port(), free_udp_port()
        self.vehicle = MavlinkVehicle([f"udpout:127.0.0.1:{pm}"], x=100.0, y=100.0, z=30.0,
                                      telemetry_hz=10.0, utc_offset_s=HOST_BEHIND_S)
        self.tlog = str(tmp_path / "flight.tlog")
        self.argv = [MAVPROXY, f"--master=udpin:127.0.0.1:{pm}",
                     f"--out=udpout:127.0.0.1:{pt}", f"--out=udpin:127.0.0.1:{pc}",
                     "--daemon", "--non-interactive", "--streamrate=-1",
                     f"--state-basedir={tmp_path / 'state'}", f"--logfile={self.tlog}"]
        self.proc = None
        self.poses = []
        self.logs = []
        log = lambda level, text: self.logs.append((level, text))  # noqa: E731
        self.commander = SetpointCommander(f"udpout:127.0.0.1:{pc}", enable=True,
                                           area=(0.0, 1000.0, 0.0, 1000.0), log=log)
        self.telemetry = TelemetrySource(f"udpin:127.0.0.1:{pt}", self._on_pose, log=log)
        self._stop = threading.Event()
        self._feeder = threading.Thread(target=self._feed, daemon=True)

    def _on_pose(self, pose):
        self.poses.append(pose)
        self.commander.submit_pose(pose)

    def _feed(self):
        # the planner: 3 m/s east, 40 deg/s, at 10 Hz
        while not self._stop.wait(0.1):
            self.commander.submit({"time": time.time(), "vx": 3.0, "vy": 0.0, "vz": 0.0,
                                   "yaw_rate": math.radians(40.0), "mode": "continuous",
                                   "target_tag": 0})

    def start(self):
        self.vehicle.start()
        self.out = open(self.tmp / "mavproxy.out", "w")
        self.proc = subprocess.Popen(self.argv, cwd=self.tmp, stdout=self.out,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        self.telemetry.start()
        self.commander.start()
        self._feeder.start()

    def stop_router(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)

    def close(self):
        self._stop.set()
        self.commander.stop()
        self.telemetry.stop()
        self.stop_router()
        self.vehicle.stop()
        if hasattr(self, "out"):
            self.out.close()

    def followed(self):
        return [e for e in list(self.vehicle.setpoint_log) if e[1] == (1, 191) and e[3]
                and e[2][0] > 2.9]

    def output(self):
        with open(self.tmp / "mavproxy.out") as fh:
            return fh.read()


@pytest.fixture
def router(tmp_path):
    r = Router(tmp_path)
    yield r
    r.close()


def test_mavproxy_routes_poses_and_setpoints_and_its_tlog_replays(router):
    router.start()
    # poses flow from the vehicle through MAVProxy to the telemetry block
    wait_for("poses through MAVProxy", lambda: len(router.poses) >= 30)
    assert all(abs(p["x"] - 100.0) < 5.0 and abs(p["z"] - 30.0) < 1.0 for p in router.poses[:30])
    # the commander hears the autopilot's heartbeat through the router: LOITER
    wait_for("the commander to see the pilot's LOITER", lambda: router.commander.state == "pilot")
    assert router.commander.stats["motion_sent"] == 0
    assert not router.followed()
    # the pilot hands over: motion setpoints reach the vehicle through MAVProxy
    router.vehicle.pilot_now("GUIDED")
    wait_for("followed setpoints", lambda: len(router.followed()) >= 20)
    assert router.commander.state == "engaged"
    wait_for("the vehicle to move east", lambda: router.vehicle.model.x > 103.0)
    # the clock: TIMESYNC answered through the router, the GPS UTC 22 min ahead
    wait_for("TIMESYNC and GPS time", lambda: router.telemetry.stats["sync"] == "timesync"
             and router.telemetry.stats["clock_offset_s"] is not None)
    assert router.telemetry.stats["clock_offset_s"] == pytest.approx(HOST_BEHIND_S, abs=0.05)
    # the commander's status reached the vehicle (MAVProxy forwards outputs to the master)
    wait_for("STATUSTEXT", lambda: any("companion in control" in t
                                       for _, s, _, t in router.vehicle.statustexts if s == (1, 191)))
    # whatever else MAVProxy forwards is not the vehicle's
    assert (1, 1) not in router.telemetry.peer.stranger_ids
    assert router.telemetry.stats["bad_data"] == 0 and router.commander.faults == 0
    live = list(router.poses)
    router._stop.set()
    router.commander.stop()
    router.telemetry.stop()
    router.stop_router()
    assert router.proc.returncode is not None
    assert os.path.getsize(router.tlog) > 1000, router.output()

    # the --logfile tlog replays: the same track, and the commander's setpoints in it
    replayed = []
    source = TelemetrySource(router.tlog, replayed.append, pace=0.0, start_time=0.0)   # UNIX s
    source.start()
    wait_for("the tlog replay to finish", lambda: source.stats["finished"], timeout=60.0)
    source.join(5.0)
    assert len(replayed) >= len(live) - 5
    t_rep = [p["time"] for p in replayed]
    matched = 0
    for p in live[::10]:
        k = min(range(len(t_rep)), key=lambda i: abs(t_rep[i] - p["time"]))
        q = replayed[k]
        # both on this computer's clock: MAVProxy stamps receipt, the block maps boot
        # time with TIMESYNC (measured: within 8 ms of each other)
        assert abs(q["time"] - p["time"]) < 0.05
        assert math.hypot(q["x"] - p["x"], q["y"] - p["y"]) < 0.5
        matched += 1
    assert matched >= 3
    setpoints = [m for _, m in TlogReader(router.tlog, types="SET_POSITION_TARGET_LOCAL_NED")
                 if (m.get_srcSystem(), m.get_srcComponent()) == (1, 191)]
    assert len(setpoints) >= 20 and any(m.vy > 2.9 for m in setpoints)      # NED: east
