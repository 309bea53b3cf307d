"""ZMQ: a flowgraph publishes pulses, estimates and setpoints with
zeromq.pub_msg_sink on loopback; a pyzmq subscriber (and `gyrocopter monitor`)
receives and decodes the same dicts. Every socket and flowgraph is closed by
the test; ports are free ones picked at run time."""
import contextlib
import io
import json
import os
import socket
import threading
import time

import numpy as np
import pmt
import pytest
import zmq
from gnuradio import gr, zeromq

from gnuradio.gyrocopter.cli.main import main as cli_main
from gnuradio.gyrocopter.cli.monitor import decode
from gnuradio.gyrocopter.core.messages import classify
from gnuradio.gyrocopter.monitor_state import MonitorState
from gnuradio.gyrocopter.pmtdict import to_pmt
from gnuradio.gyrocopter.replay.session import replay
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim.recording import generate_recording

PULSE = {"tag": 2, "freq_hz": 150.08e6 + 151.5, "time": 12.25, "rssi_db": -71.5, "snr_db": 24.0,
         "noise_db": -79.5, "width_s": 0.0181, "pose_valid": True, "x": 101.5, "y": 99.0,
         "z": 80.0, "yaw": 1.25}
ESTIMATE = {"tag": 2, "time": 12.25, "x": 520.5, "y": 481.0, "cov": [400.0, 10.0, 10.0, 100.0],
            "det_cov": 39900.0, "localized": False, "n_eff": 812.5, "n_updates": 9}
SETPOINT = {"time": 12.3, "vx": 3.0, "vy": -2.5, "vz": 0.0, "yaw_rate": 0.698, "mode": "continuous",
            "target_tag": 2}
POSE = {"time": 12.3, "x": 101.6, "y": 99.1, "z": 80.0, "yaw": 1.3, "yaw_rate": 0.698}
MESSAGES = [PULSE, ESTIMATE, SETPOINT, POSE]


def free_endpoint():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


class _repeater(gr.basic_block):
    """Publishes the same messages every period until the flowgraph stops
    (a PUB socket drops what it sends before a subscriber has joined)."""

    def __init__(self, messages, period=0.02):
        gr.basic_block.__init__(self, name="repeater", in_sig=None, out_sig=None)
        self.messages = [to_pmt(m) for m in messages]
        self.period = period
        self.port = pmt.intern("out")
        self.message_port_register_out(self.port)
        self._stop = threading.Event()
        self._thread = None

    def _run(self):
        while not self._stop.wait(self.period):
            for m in self.messages:
                self.message_port_pub(self.port, m)

    def start(self):
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return True

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        return True


@contextlib.contextmanager
def publishing(endpoint, messages=MESSAGES):
    tb = gr.top_block()
    src = _repeater(messages)
    sink = zeromq.pub_msg_sink(endpoint, 100, True)
    tb.msg_connect(src, "out", sink, "in")
    tb.start()
    try:
        yield tb
    finally:
        tb.stop()
        tb.wait()


@contextlib.contextmanager
def subscriber(endpoint):
    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.SUB)
    sock.setsockopt(zmq.SUBSCRIBE, b"")
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(endpoint)
    try:
        yield sock
    finally:
        sock.close()


def assert_same(got, want):
    assert set(got) == set(want)
    for k, v in want.items():
        if isinstance(v, list):
            np.testing.assert_array_equal(got[k], v)
        else:
            assert got[k] == v and type(got[k]) is type(v), k


def test_pub_msg_sink_to_pyzmq_decodes_the_same_dicts():
    ep = free_endpoint()
    got = {}
    with subscriber(ep) as sock, publishing(ep):
        deadline = time.monotonic() + 10.0
        while len(got) < len(MESSAGES) and time.monotonic() < deadline:
            if sock.poll(200):
                d = decode(sock.recv())
                got.setdefault(classify(d), d)
    assert set(got) == {"pulse", "estimate", "setpoint", "pose"}
    assert_same(got["pulse"], PULSE)
    assert_same(got["estimate"], ESTIMATE)
    assert_same(got["setpoint"], SETPOINT)
    assert_same(got["pose"], POSE)


def test_decode_rejects_garbage_and_state_tracks_messages():
    with pytest.raises(ValueError):
        decode(b"\x00\x01 not a pmt")
    with pytest.raises(ValueError):
        decode(pmt.serialize_str(pmt.from_long(3)))     # a PMT, but not a dict
    st = MonitorState()
    for m in MESSAGES:
        st.add(dict(m))
    assert st.counts["pulse"] == st.counts["estimate"] == st.counts["setpoint"] == 1
    assert st.tags[2]["with_pose"] == 1 and st.tags[2]["estimate"]["x"] == ESTIMATE["x"]
    table = st.table()
    assert "continuous" in table and "520.5" in table


def test_monitor_command_receives_a_flowgraph(tmp_path):
    ep = free_endpoint()
    png = str(tmp_path / "map.png")
    out = io.StringIO()
    with publishing(ep), contextlib.redirect_stdout(out):
        rc = cli_main(["monitor", ep, "--duration", "1.5", "--interval", "0.5", "--quiet",
                       "--save-map", png, "--json"])
    assert rc == 0
    state = json.loads(out.getvalue().strip().splitlines()[-1])
    assert state["counts"]["pulse"] > 0 and state["counts"]["setpoint"] > 0
    assert state["bad_frames"] == 0
    assert state["tags"]["2"]["estimate"]["det_cov"] == ESTIMATE["det_cov"]
    assert state["setpoint"]["mode"] == "continuous"
    assert os.path.getsize(png) > 0
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = cli_main(["monitor", ep, "--duration", "0.1", "--save-map", png])
    assert rc == 2 and "refusing to overwrite" in err.getvalue()


def test_replay_publishes_its_pulses_and_estimates(tmp_path):
    rec = str(tmp_path / "rec")
    generate_recording(default_scenario(), rec, duration_s=6.0)
    ep = free_endpoint()
    received = []
    stop = threading.Event()

    def listen(sock):
        while not stop.is_set():
            if sock.poll(100):
                received.append(decode(sock.recv()))

    with subscriber(ep) as sock:
        t = threading.Thread(target=listen, args=(sock,), daemon=True)
        t.start()
        # paced so the run lasts long enough for the subscriber to join
        result = replay(rec, particles=500, pace=2.0, zmq_endpoint=ep)
        time.sleep(0.3)
        stop.set()
        t.join(5.0)
    pulses = [d for d in received if classify(d) == "pulse"]
    estimates = [d for d in received if classify(d) == "estimate"]
    # (the telemetry may publish all of its poses before the subscriber has
    # joined: it runs ahead of the stream by design, so poses are not counted)
    assert len(pulses) >= len(result.pulses) // 2 and estimates
    by_key = {(p["tag"], p["time"]): p for p in result.pulses}
    for p in pulses:       # each one is exactly a pulse the replay collected
        assert_same(p, by_key[(p["tag"], p["time"])])
    final = {e["tag"]: e for e in estimates}
    for tag, e in final.items():
        assert e["n_updates"] <= result.final[tag]["n_updates"]
