"""Real-time MAVLink loop: vehicle process -> mavlink_telemetry -> planner ->
mavlink_commander -> vehicle process, all over loopback UDP."""
import json
import math
import socket
import subprocess
import sys
import time

import pmt
import pytest
from gnuradio import blocks, gr

from gnuradio import gyrocopter
from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def vehicle():
    command_port, telemetry_port = free_udp_port(), free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gnuradio.gyrocopter.cli.main", "vehicle",
         "--listen", f"udpin:127.0.0.1:{command_port}",
         "--listen", f"udpout:127.0.0.1:{telemetry_port}",
         "--x", "100", "--y", "100", "--z", "30", "--duration", "30", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(0.8)
    assert proc.poll() is None, proc.stderr.read()
    yield command_port, telemetry_port, proc
    if proc.poll() is None:
        proc.kill()
        proc.wait(5)


def test_planner_flies_the_mavlink_vehicle_toward_the_tag(vehicle):
    command_port, telemetry_port, proc = vehicle
    tb = gr.top_block()
    tel = gyrocopter.mavlink_telemetry(f"udpin:127.0.0.1:{telemetry_port}")
    pl = gyrocopter.planner(mode="continuous", area=(0.0, 1000.0, 0.0, 1000.0), altitude=30.0)
    cmd = gyrocopter.mavlink_commander(f"udpout:127.0.0.1:{command_port}", enable=True,
                                       set_mode=True, mode_delay_s=0.0)
    poses = blocks.message_debug()
    status = blocks.message_debug()
    tb.msg_connect(tel, "pose", pl, "pose")
    tb.msg_connect(tel, "pose", cmd, "pose")
    tb.msg_connect(pl, "setpoints", cmd, "setpoints")
    tb.msg_connect(cmd, "status", pl, "status")
    tb.msg_connect(cmd, "status", status, "store")
    tb.msg_connect(tel, "pose", poses, "store")
    tb.start()
    try:
        # a tag believed 500 m north of the vehicle
        pl.to_basic_block()._post(pmt.intern("estimates"), to_pmt(
            {"tag": 0, "time": 0.0, "x": 100.0, "y": 600.0, "cov": [400.0, 0.0, 0.0, 400.0],
             "det_cov": 1.6e5, "localized": False, "n_eff": 100.0, "n_updates": 5}))
        # the commander asks for GUIDED at the vehicle's first heartbeat and flies
        # from the heartbeat that shows it: 6 s from the hand-over
        end = time.monotonic() + 10.0
        while cmd.stats["state"] != "engaged" and time.monotonic() < end:
            time.sleep(0.05)
        assert cmd.stats["state"] == "engaged"
        time.sleep(6.0)
    finally:
        tb.stop()
        tb.wait()
    n = poses.num_messages()
    assert n >= 30, "too few poses from mavlink_telemetry"
    last = from_pmt(poses.get_message(n - 1))
    assert last["vy"] == pytest.approx(10.0, abs=1.0)          # north at v
    assert abs(last["vx"]) < 1.0
    assert last["y"] > 100.0 + 20.0
    assert last["yaw_rate"] == pytest.approx(math.radians(40.0), abs=0.05)
    assert cmd.stats["received"] > 20
    states = [from_pmt(status.get_message(i))["state"] for i in range(status.num_messages())]
    assert states[-1] == "engaged" and "pilot" in states      # LOITER, then GUIDED once
    proc.terminate()
    out, _ = proc.communicate(timeout=5)
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["custom_mode"] == 4 and summary["stats"]["setpoints"] > 30
