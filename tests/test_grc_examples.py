"""GRC: every examples/*.grc compiles with grcc (into a temporary directory;
the generated Python is never committed), and the headless replay and
closed-loop simulator flowgraphs run to completion on short inputs and
produce estimates. Also: the live B200mini flowgraph keeps the commander
disabled, and the block descriptions added with the replay are complete."""
import glob
import json
import os
import shutil
import subprocess
import sys
import time

import pytest
import yaml

import gnuradio.gyrocopter as gyro
from gnuradio.gyrocopter.core.messages import validate_estimate, validate_pulse, validate_setpoint
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim.recording import generate_recording

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = sorted(glob.glob(os.path.join(ROOT, "examples", "*.grc")))
MY_BLOCKS = ("stream_clock", "sigmf_source", "sigmf_sink", "jsonl_sink", "json_pub_sink",
             "flight_record")


def grc_env():
    """Environment in which grcc and the generated scripts see the installed module."""
    env = dict(os.environ)
    pkg = os.path.dirname(os.path.abspath(gyro.__file__))            # .../site-packages/gnuradio/gyrocopter
    prefix = os.path.abspath(os.path.join(pkg, *[os.pardir] * 5))   # install prefix
    blocks = os.path.join(prefix, "share", "gnuradio", "grc", "blocks")
    paths = [p for p in env.get("GRC_BLOCKS_PATH", "").split(os.pathsep) if p]
    if os.path.isdir(blocks) and blocks not in paths:
        paths.insert(0, blocks)
    env["GRC_BLOCKS_PATH"] = os.pathsep.join(paths)
    site = os.path.dirname(os.path.dirname(pkg))
    env["PYTHONPATH"] = os.pathsep.join([site] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    env["QT_QPA_PLATFORM"] = "offscreen"
    return env


def flowgraph_id(path):
    with open(path) as f:
        return yaml.safe_load(f)["options"]["parameters"]["id"]


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    grcc = shutil.which("grcc")
    assert grcc, "grcc (Debian package gnuradio) is not on PATH"
    out = str(tmp_path_factory.mktemp("grc"))
    proc = subprocess.run([grcc, "-o", out] + EXAMPLES, env=grc_env(), capture_output=True,
                          text=True, timeout=300)
    return out, proc


def test_examples_exist():
    names = {os.path.basename(p) for p in EXAMPLES}
    assert {"gyrocopter_b200mini.grc", "gyrocopter_replay.grc", "gyrocopter_sim.grc"} <= names


def test_every_example_compiles(compiled):
    out, proc = compiled
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    for bad in ("Error", "Traceback", "NameError"):
        assert bad not in log, log
    for path in EXAMPLES:
        script = os.path.join(out, flowgraph_id(path) + ".py")
        assert os.path.isfile(script), f"{path}: grcc wrote no {script}\n{log}"
        # the output is valid Python
        compile(open(script).read(), script, "exec")


def test_no_example_draws_a_grcc_warning(compiled):
    # stream_clock paces the replays (flags: [throttle]); the live ones have UHD
    out, proc = compiled
    log = proc.stdout + proc.stderr
    assert "Warning" not in log, log


def run_script(script, args, timeout=240):
    proc = subprocess.run([sys.executable, script] + args, env=grc_env(), capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def read_jsonl(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def test_replay_flowgraph_runs_headless_and_produces_estimates(compiled, tmp_path):
    out, _ = compiled
    rec = str(tmp_path / "rec")
    generate_recording(default_scenario(), rec, duration_s=10.0)
    results = str(tmp_path / "results")
    run_script(os.path.join(out, "gyrocopter_replay.py"),
               ["--recording", os.path.join(rec, "recording"), "--out-dir", results,
                "--n-particles", "2000", "--zmq-endpoint", "tcp://127.0.0.1:0"])
    pulses = read_jsonl(os.path.join(results, "pulses.jsonl"))
    estimates = read_jsonl(os.path.join(results, "estimates.jsonl"))
    assert len(pulses) > 20 and estimates
    for p in pulses:
        p["pose_valid"] = bool(p["pose_valid"])
        validate_pulse(p)
    assert sum(p["pose_valid"] for p in pulses) >= 0.9 * len(pulses)
    for e in estimates:
        validate_estimate(e)
    assert len({e["tag"] for e in estimates}) >= 3
    assert max(p["time"] for p in pulses) < 10.0


@pytest.mark.parametrize("planner_mode", ["continuous", "informative"])
def test_sim_flowgraph_closes_the_loop(compiled, tmp_path, planner_mode):
    out, _ = compiled
    results = str(tmp_path / "sim")
    run_script(os.path.join(out, "gyrocopter_sim.py"),
               ["--duration-s", "20", "--out-dir", results, "--n-particles", "2000",
                "--zmq-endpoint", "tcp://127.0.0.1:0", "--planner-mode", planner_mode])
    estimates = read_jsonl(os.path.join(results, "estimates.jsonl"))
    setpoints = read_jsonl(os.path.join(results, "setpoints.jsonl"))
    pulses = read_jsonl(os.path.join(results, "pulses.jsonl"))
    assert estimates and setpoints and pulses
    for s in setpoints:
        validate_setpoint(s)
    for e in estimates:
        validate_estimate(e)
    # the planner's setpoints moved and spun the vehicle, and the detector saw
    # it: pulses carry poses that change over the run
    assert max(abs(s["vx"]) + abs(s["vy"]) for s in setpoints) > 1.0
    assert max(abs(s["yaw_rate"]) for s in setpoints) > 0.1
    posed = [p for p in pulses if p["pose_valid"]]
    assert len(posed) >= 0.9 * len(pulses)
    assert max(p["x"] for p in posed) - min(p["x"] for p in posed) > 20.0
    assert max(s["time"] for s in setpoints) <= 20.0 + 1e-6
    # the -m parameter reaches the planner block (once a tag is heard it plans in it)
    assert planner_mode in {s["mode"] for s in setpoints}


def test_b200mini_commander_is_disabled_and_times_from_the_pc_clock(compiled):
    out, _ = compiled
    path = os.path.join(ROOT, "examples", "gyrocopter_b200mini.grc")
    with open(path) as f:
        fg = yaml.safe_load(f)
    blocks = {b["name"]: b for b in fg["blocks"]}
    # a GRC Parameter (the script's --enable-commander), 0 unless set for a flight
    assert blocks["enable_commander"]["id"] == "parameter"
    assert blocks["enable_commander"]["parameters"]["value"] == "0"
    assert blocks["commander"]["parameters"]["enable"] == "bool(enable_commander)"
    assert blocks["usrp"]["parameters"]["sync"] == "pc_clock"
    script = open(os.path.join(out, "gyrocopter_b200mini.py")).read()
    assert "uhd.usrp_source" in script and "set_time_now" in script
    assert "mavlink_commander(" in script and "zeromq.pub_msg_sink(" in script


@pytest.mark.parametrize("name", MY_BLOCKS)
def test_block_descriptions_are_complete(name):
    path = os.path.join(ROOT, "grc", f"gyrocopter_{name}.block.yml")
    with open(path) as f:
        d = yaml.safe_load(f)
    assert d["category"] == "[GyroCopter]"
    doc = d["documentation"]
    assert len(doc.split("\n\n")[0]) > 200          # the one-paragraph description
    for p in d["parameters"]:
        assert f"{p['id']}:" in doc, f"{path}: parameter {p['id']} undocumented"


def test_replay_gui_variant_runs_offscreen(compiled, tmp_path):
    """The QT variant (waterfall, spectrum, tag monitor panel) runs with an
    offscreen display; a QT app never exits by itself, so the test stops it."""
    out, _ = compiled
    rec = str(tmp_path / "rec")
    generate_recording(default_scenario(), rec, duration_s=6.0)
    results = str(tmp_path / "gui")
    proc = subprocess.Popen([sys.executable, os.path.join(out, "gyrocopter_replay_gui.py"),
                             "--recording", os.path.join(rec, "recording"), "--out-dir", results,
                             "--pace", "3", "--n-particles", "1000",
                             "--zmq-endpoint", "tcp://127.0.0.1:0"],
                            env=grc_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    estimates = os.path.join(results, "estimates.jsonl")
    try:
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and proc.poll() is None:
            if os.path.exists(estimates) and len(read_jsonl(estimates)) >= 5:
                break
            time.sleep(0.2)
        time.sleep(1.5)          # a few panel redraws with data
        assert proc.poll() is None, proc.communicate()[1]
    finally:
        proc.terminate()
        try:
            _, err = proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
    assert "Traceback" not in err, err
    assert len(read_jsonl(estimates)) >= 5


def test_qt_monitor_panel_shows_the_messages():
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PyQt5 import QtWidgets
    from gnuradio import blocks, gr
    from gnuradio.gyrocopter.pmtdict import to_pmt
    from gnuradio.gyrocopter.qt_monitor_block import qt_monitor
    import pmt

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
    panel = qt_monitor(area=(0.0, 1000.0, 0.0, 1000.0), refresh_s=10.0)
    msgs = [{"tag": 1, "freq_hz": 150.05e6, "time": 3.0, "rssi_db": -70.25, "snr_db": 21.5,
             "noise_db": -80.0, "width_s": 0.018, "pose_valid": True, "x": 10.0, "y": 20.0,
             "z": 80.0, "yaw": 0.5},
            {"tag": 1, "time": 3.0, "x": 612.5, "y": 433.0, "cov": [100.0, 0.0, 0.0, 25.0],
             "det_cov": 2500.0, "localized": True, "n_eff": 500.0, "n_updates": 4},
            {"time": 3.1, "x": 11.0, "y": 21.0, "z": 80.0, "yaw": 0.6},
            {"time": 3.2, "x": 12.0, "y": 19.0, "z": 80.0, "yaw": 0.7}]
    # the panel in a running flowgraph (its messages are handled by its own
    # thread); the strobe's non-dict messages must be dropped, not shown
    tb = gr.top_block()
    strobe = blocks.message_strobe(pmt.intern("not a dict"), 50)
    tb.msg_connect(strobe, "strobe", panel, "in")
    tb.start()
    try:
        for m in msgs:
            panel._post(pmt.intern("in"), to_pmt(m))
        deadline = time.monotonic() + 5.0
        while (panel.state.counts["pose"] < 2 or not panel.n_dropped) \
                and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        tb.stop()
        tb.wait()
    w = panel.widget
    w.resize(800, 900)
    w.show()
    app.processEvents()
    w.refresh()
    app.processEvents()
    assert panel.n_dropped >= 1
    assert w.table.rowCount() == 1
    # the tag record's columns (mission.result.table_cells); no origin: east/north metres
    header = [w.table.horizontalHeaderItem(j).text() for j in range(w.table.columnCount())]
    cells = dict(zip(header, (w.table.item(0, j).text() for j in range(w.table.columnCount()))))
    assert cells["tag"] == "1" and cells["pulses used"] == "1" and cells["status"] == "localized"
    assert cells["east (m)"] == "612.5" and cells["north (m)"] == "433.0"
    assert cells["RSSI (dB)"] in ("-70.2", "-70.3")
    assert len(w.ax.lines) >= 3              # area, path, ellipse, estimate
    w.close()
