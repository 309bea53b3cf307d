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
from gnuradio.gyrocopter.monitor_state import decode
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
    out_dir = str(tmp_path / "monitor")
    png = os.path.join(out_dir, "monitor_map.png")
    out = io.StringIO()
    with publishing(ep), contextlib.redirect_stdout(out):
        rc = cli_main(["monitor", ep, "--duration", "1.5", "--interval", "0.5", "--quiet",
                       "-o", out_dir, "--json"])
    assert rc == 0
    state = json.loads(out.getvalue().strip().splitlines()[-1])
    assert state["counts"]["pulse"] > 0 and state["counts"]["setpoint"] > 0
    assert state["bad_frames"] == 0
    assert state["tags"]["2"]["estimate"]["det_cov"] == ESTIMATE["det_cov"]
    assert state["setpoint"]["mode"] == "continuous"
    assert os.path.getsize(png) > 0
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = cli_main(["monitor", ep, "--duration", "0.1", "-o", out_dir])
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


# -- hostile frames: the monitor in a subprocess with a memory limit -----------------------

MEMORY_LIMIT_BYTES = 1 << 30   # the monitor peaks near 0.5 GB of address space; GNU
                               # Radio's decoder wanted 6.3 GB for one 15-byte frame
MONITOR = ("import sys, resource; "
           "resource.setrlimit(resource.RLIMIT_AS, (int(sys.argv[1]),) * 2); "
           "from gnuradio.gyrocopter.cli.main import main; raise SystemExit(main(sys.argv[2:]))")


def hostile_monitor_frames():
    """Frames an attacker (or a broken link) may send, and the good ones after them."""
    rng = np.random.default_rng(12)
    good = pmt.serialize_str(to_pmt(PULSE))
    key = b"\x07\x02\x00\x01v"
    frames = [b"\x09" * 20000,                                              # segfaulted
              b"\x09" + key + b"\x08" + (400_000_000).to_bytes(4, "big") + b"\x06" * 4,  # 6.3 GB
              b"\x09" + key + b"\x0a\x09" + (400_000_000).to_bytes(4, "big") + b"\x01\x00\x06",
              b"\x09" + b"\x00" * 300_000,                                  # oversize
              b"", b"[" * 100_000, b'{"tag": NaN}', b'{"a": ' * 30_000, b"{\xff}", b"[1, 2]"]
    frames += [good[:n] for n in range(len(good))]                          # truncated
    for i in range(len(good)):                                              # one byte flipped
        flipped = bytearray(good)
        flipped[i] ^= 0xFF
        frames.append(bytes(flipped))
    frames += [bytes(rng.integers(0, 256, rng.integers(1, 400), dtype=np.uint8))
               for _ in range(200)]                                         # random bytes
    frames += [pmt.serialize_str(to_pmt(dict(PULSE, tag=t))) for t in range(300)]  # tag flood
    frames += [pmt.serialize_str(to_pmt(dict(PULSE, tag=-5)))]
    frames += [pmt.serialize_str(to_pmt(m)) for m in MESSAGES]              # good, PMT
    frames += [json.dumps(dict(ESTIMATE, tag=7)).encode()]                  # good, JSON
    return frames


def run_monitor_against(frames, duration_s, flood=None):
    """Start `gyrocopter monitor` (memory-limited) on an XPUB socket, send ``frames`` once it
    has subscribed (then ``flood()`` frames until it exits, if given); return
    (returncode, final JSON state, seconds from subscription to exit, stderr)."""
    import subprocess
    import sys
    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.XPUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.setsockopt(zmq.SNDHWM, 0)           # never drop: the counts below are exact
    port = pub.bind_to_random_port("tcp://127.0.0.1")
    proc = subprocess.Popen(
        [sys.executable, "-c", MONITOR, str(MEMORY_LIMIT_BYTES), "monitor",
         f"tcp://127.0.0.1:{port}", "--duration", str(duration_s), "--quiet", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        # the XPUB socket hears the subscription: nothing is sent before the monitor listens
        assert pub.poll(60_000), "the monitor never subscribed"
        assert pub.recv() == b"\x01"
        t_sub = time.monotonic()
        for f in frames:
            pub.send(f)
        if flood is not None:
            while proc.poll() is None and time.monotonic() - t_sub < duration_s + 60:
                pub.send(flood())
        out, err = proc.communicate(timeout=duration_s + 60)
        elapsed = time.monotonic() - t_sub
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        pub.close()
    state = json.loads(out.decode().strip().splitlines()[-1]) if out.strip() else None
    return proc.returncode, state, elapsed, err.decode()


def test_monitor_survives_hostile_frames_counts_them_and_ends_at_duration():
    frames = hostile_monitor_frames()
    # what an in-process monitor makes of the same frames (pmtwire is checked against GNU
    # Radio's decoder in test_pmtwire.py): the subprocess must count exactly the same
    expected = MonitorState()
    for f in frames:
        expected.ingest(f)
    assert expected.bad_reasons["oversize"] == 1 and expected.bad_reasons["tag_cap"] == 300 + 2 - 256
    assert expected.bad_frames > 600 and expected.counts["setpoint"] == 1
    rc, state, elapsed, err = run_monitor_against(frames, duration_s=6.0)
    assert rc == 0, err[-2000:]
    assert "Traceback" not in err and "Segmentation" not in err
    assert state["bad_frames"] == expected.bad_frames
    assert state["bad_frame_reasons"] == expected.bad_reasons
    assert state["counts"] == expected.counts
    assert state["tags"]["7"]["estimate"]["x"] == ESTIMATE["x"]       # the JSON frame
    assert state["setpoint"]["mode"] == "continuous"                  # the good PMT frames
    assert 6.0 - 0.5 <= elapsed < 6.0 + 20.0


def test_monitor_ends_at_duration_under_a_flood():
    rng = np.random.default_rng(3)
    giant = b"\x09" * (4 * (1 << 20))   # above ZMQ's MAXMSGSIZE: ZMQ drops the link
    rc, state, elapsed, err = run_monitor_against(
        [giant], duration_s=3.0,
        flood=lambda: bytes(rng.integers(0, 256, 64, dtype=np.uint8)))
    assert rc == 0, err[-2000:]
    assert state["links_dropped"] == 1          # ... and the monitor reconnected it:
    assert state["bad_frames"] > 100            # the flood's frames kept arriving, all bad
    assert state["bad_frames"] == state["bad_frame_reasons"]["undecodable"] + \
        state["bad_frame_reasons"]["invalid"]
    assert 3.0 - 0.5 <= elapsed < 3.0 + 20.0


# -- the JSON publication ----------------------------------------------------------------

@contextlib.contextmanager
def publishing_json(endpoint, messages=MESSAGES):
    from gnuradio.gyrocopter import json_pub_sink
    tb = gr.top_block()
    src = _repeater(messages)
    sink = json_pub_sink(endpoint)
    tb.msg_connect(src, "out", sink, "in")
    tb.start()
    try:
        yield sink
    finally:
        tb.stop()
        tb.wait()
        sink.close()


def test_json_pub_sink_publishes_the_same_dicts_as_json():
    from gnuradio.gyrocopter.core.jsonutil import to_jsonable
    ep = free_endpoint()
    got = {}
    with subscriber(ep) as sock, publishing_json(ep):
        deadline = time.monotonic() + 10.0
        while len(got) < len(MESSAGES) and time.monotonic() < deadline:
            if sock.poll(200):
                frame = sock.recv()
                assert frame[:1] == b"{"
                d = json.loads(frame)
                got.setdefault(classify(d), d)
                assert decode(frame) == d            # the monitor reads it the same way
    for m in MESSAGES:
        assert got[classify(m)] == to_jsonable(m)


def test_monitor_reads_the_json_publication():
    ep = free_endpoint()
    out = io.StringIO()
    with publishing_json(ep), contextlib.redirect_stdout(out):
        rc = cli_main(["monitor", ep, "--duration", "1.5", "--interval", "0.5", "--quiet",
                       "--json"])
    assert rc == 0
    state = json.loads(out.getvalue().strip().splitlines()[-1])
    assert state["bad_frames"] == 0
    assert min(state["counts"][k] for k in ("pulse", "estimate", "setpoint", "pose")) > 0
    assert state["tags"]["2"]["estimate"]["det_cov"] == ESTIMATE["det_cov"]


def test_json_pub_sink_bad_endpoints_name_themselves():
    from gnuradio.gyrocopter import json_pub_sink
    with pytest.raises(ValueError, match="endpoint"):
        json_pub_sink("notanendpoint")
    ep = free_endpoint()
    first = json_pub_sink(ep)
    try:
        with pytest.raises(ValueError, match=f"endpoint {ep}: cannot bind"):
            json_pub_sink(ep)                     # in use
    finally:
        first.close()
