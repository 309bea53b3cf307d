"""Bad input on the command line: one line on stderr naming the option, file or key,
exit status 2, never a traceback (docs/cli.md "Errors"). One test per case the
robustness and field issues list; each runs `gyrocopter` as a subprocess.
"""
import csv
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
import yaml

from gnuradio.gyrocopter.cli import main as cli
from gnuradio.gyrocopter.core.paths import DEFAULT_SCENARIO
from gnuradio.gyrocopter.core.scenario import default_scenario, scenario_from_dict, ScenarioError
from gnuradio.gyrocopter.sim.recording import generate_recording
from gnuradio.gyrocopter.sim.vehicle import ScriptedPath

CLI = [sys.executable, "-m", "gnuradio.gyrocopter.cli.main"]


def gyrocopter(*args, cwd=None, timeout=60, prelude=None):
    """Run the CLI; ``prelude``: Python run first in the child (e.g. hide a module)."""
    if prelude:
        cmd = [sys.executable, "-c", f"{prelude}\nimport sys\n"
               "from gnuradio.gyrocopter.cli.main import main\nsys.exit(main(sys.argv[1:]))",
               *args]
    else:
        cmd = [*CLI, *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=timeout)


def assert_one_line_error(proc, *names):
    """Exit 2; stderr is one line, `gyrocopter CMD: error: ...`, naming every name."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert re.match(r"gyrocopter \w+: error: ", lines[0]), lines[0]
    for name in names:
        assert name in lines[0], (name, lines[0])
    return lines[0]


def scenario_file(tmp_path, name, change):
    with open(DEFAULT_SCENARIO) as f:
        data = yaml.safe_load(f)
    change(data)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("rec") / "rec")
    generate_recording(default_scenario(), out, duration_s=3.0)
    return out


def free_port(kind=socket.SOCK_STREAM):
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- scenarios -----------------------------------------------------------------
def test_looping_path_without_waypoints_is_refused_not_flown_forever(tmp_path):
    def empty(d):
        d["vehicle"]["path"]["waypoints"] = []
        d["vehicle"]["path"]["loop"] = True
    path = scenario_file(tmp_path, "loop_empty", empty)
    proc = gyrocopter("simulate", path, "-o", str(tmp_path / "rec"), "--duration", "3",
                      timeout=30)
    assert_one_line_error(proc, path, "vehicle.path.waypoints", "loop")
    assert not os.path.exists(tmp_path / "rec")


def test_looping_path_within_the_capture_radius_is_refused():
    with open(DEFAULT_SCENARIO) as f:
        data = yaml.safe_load(f)
    data["vehicle"]["path"].update(waypoints=[[100, 100], [103, 104]], capture_radius_m=5.0)
    with pytest.raises(ScenarioError, match=r"vehicle\.path\.waypoints.*2 x capture_radius_m"):
        scenario_from_dict(data, "inline")
    # the same path once: fine; and a path without waypoints hovers (loop left default)
    data["vehicle"]["path"]["loop"] = False
    scenario_from_dict(data, "inline")
    data["vehicle"]["path"] = {}
    sc = scenario_from_dict(data, "inline")
    assert sc.vehicle.path.waypoints == []
    with pytest.raises(ValueError, match="loop forever"):
        ScriptedPath([[0, 0]], loop=True)


def test_scenario_name_cannot_put_outputs_outside_the_working_folder(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    path = scenario_file(tmp_path, "evil", lambda d: d.update(name="../../../../x"))
    proc = gyrocopter("mission", path, "--fidelity", "pulse", "--max-time", "5", "--no-map",
                      "--quiet", "--particles", "200", cwd=work, timeout=120)
    assert proc.returncode == 0, proc.stderr
    made = [os.path.relpath(os.path.join(d, f), work)
            for d, _, files in os.walk(work) for f in files]
    # everything in one new folder out/mission-<UTC>/ inside the working folder
    assert made and all(re.fullmatch(r"out/mission-\d{8}T\d{6}Z/[a-z_]+\.[a-z]+", m) for m in made), made
    assert len({os.path.dirname(m) for m in made}) == 1
    assert "out/" + os.path.basename(os.path.dirname(made[0])) + "/mission.json" in made
    assert sorted(os.listdir(tmp_path)) == ["evil.yaml", "work"]


def test_geotiff_terrain_without_rasterio_names_the_file_and_the_package(tmp_path):
    dem = tmp_path / "site.tif"
    dem.write_bytes(b"II*\x00")
    path = scenario_file(tmp_path, "geo", lambda d: d.update(terrain={"type": "geotiff",
                                                                      "path": str(dem)}))
    proc = gyrocopter("simulate", path, "-o", str(tmp_path / "rec"), "--duration", "2",
                      "--quiet", prelude="import sys; sys.modules['rasterio'] = None")
    assert_one_line_error(proc, str(dem), "rasterio")


# -- numbers -----------------------------------------------------------------------
@pytest.mark.parametrize("argv, option", [
    (["simulate", "--duration", "inf"], "--duration"),
    (["simulate", "--duration", "nan"], "--duration"),
    (["demo", "--duration", "-1"], "--duration"),
    (["vehicle", "--x", "nan"], "--x"),
    (["vehicle", "--origin", "nan,nan,0"], "--origin"),
    (["vehicle", "--origin=-91,10,0"], "--origin"),
    (["vehicle", "--telemetry-hz", "0"], "--telemetry-hz"),
    (["vehicle", "--duration", "inf"], "--duration"),
    (["detect", "rec", "--threshold-db", "nan"], "--threshold-db"),
    (["replay", "rec", "--particles", "0"], "--particles"),
    (["mission", "--particles", "0"], "--particles"),
    (["mission", "--max-time", "inf"], "--max-time"),
    (["replay", "rec", "--origin", "1e400,0"], "--origin"),
    (["replay", "rec", "--area", "0,0,0,1"], "--area"),
    (["replay", "rec", "--pace", "nan"], "--pace"),
    (["detect", "rec", "--fold-pulses", "0"], "--fold-pulses"),
    (["detect", "rec", "--fold-pulses", "17"], "--fold-pulses"),     # the block's K <= 16
    (["detect", "rec", "--fold-period", "inf"], "--fold-period"),
    (["replay", "rec", "--fold-period", "0"], "--fold-period"),
    (["replay", "rec", "--fold-tolerance", "-0.001"], "--fold-tolerance"),
    (["replay", "rec", "--fold-jitter", "nan"], "--fold-jitter"),
    (["detect", "rec", "--fold-drift", "-1"], "--fold-drift"),
    (["mission", "--fold-pulses", "0"], "--fold-pulses"),
    (["mission", "--fold-period", "spin"], "--fold-period"),
    (["monitor", "tcp://127.0.0.1:5555", "--duration", "inf"], "--duration"),
    (["crlb", "--step-deg", "0"], "--step-deg"),
    (["bench", "--sets", "0"], "--sets"),
    (["bench", "--workers", "0"], "--workers"),
    (["bench", "--scheduler", "notanaddress"], "--scheduler"),
])
def test_numbers_are_finite_and_in_range(argv, option):
    line = assert_one_line_error(gyrocopter(*argv, timeout=30), f"argument {option}")
    assert "must be" in line


def test_mission_folds_only_at_iq_level(tmp_path):
    proc = gyrocopter("mission", "weak_tags", "--fidelity", "pulse", "--fold-pulses", "4",
                      "-o", str(tmp_path / "m"))
    assert_one_line_error(proc, "--fold-pulses", "--fidelity iq")
    assert not os.path.exists(tmp_path / "m")


def test_duration_shorter_than_a_pulse_period_is_refused(tmp_path):
    out = tmp_path / "rec"
    proc = gyrocopter("simulate", "-o", str(out), "--duration", "1e-9")
    assert_one_line_error(proc, "--duration", "pulse period")
    assert not os.path.exists(out)           # no empty recording


@pytest.mark.parametrize("command, argv, option", [
    ("detect", ["--fold-tolerance", "0.1"], "--fold-tolerance"),       # > 0.05 x period
    ("detect", ["--fold-period", "0.1"], "--fold-period"),            # < 4 x 2 x pulse width
    ("detect", ["--fold-drift", "3000"], "--fold-drift"),
    ("replay", ["--fold-jitter", "0.06"], "--fold-jitter"),
])
def test_fold_settings_the_detector_refuses_name_the_option(recording, tmp_path, command,
                                                            argv, option):
    # checks that depend on several values are the block's own; the CLI names the option
    proc = gyrocopter(command, recording, "--fold-pulses", "4", *argv, "-o", str(tmp_path),
                      "--quiet")
    line = assert_one_line_error(proc, f"argument {option}", "must be")
    assert "pulse_detector: parameter" not in line
    assert not os.listdir(tmp_path)          # refused before any output


# -- endpoints -------------------------------------------------------------------
@pytest.mark.parametrize("conn", ["udpin:127.0.0.1:99999", "bogus:xx", "udpin:127.0.0.1"])
def test_vehicle_listen_is_checked(conn):
    line = assert_one_line_error(gyrocopter("vehicle", "--listen", conn, "--duration", "1"),
                                 "argument --listen", conn)
    assert "invalid literal" not in line      # no Python message leaks


def test_vehicle_port_in_use():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        conn = f"udpin:127.0.0.1:{taken.getsockname()[1]}"
        proc = gyrocopter("vehicle", "--listen", conn, "--duration", "1")
    assert_one_line_error(proc, "--listen", conn, "in use")


def test_replay_zmq_not_an_endpoint(recording):
    assert_one_line_error(gyrocopter("replay", recording, "--zmq", "notanendpoint", "--quiet"),
                          "argument --zmq", "notanendpoint")


def test_replay_zmq_port_in_use(recording, tmp_path):
    import zmq
    ctx = zmq.Context()
    sock = ctx.socket(zmq.PUB)
    port = sock.bind_to_random_port("tcp://127.0.0.1")
    try:
        ep = f"tcp://127.0.0.1:{port}"
        proc = gyrocopter("replay", recording, "--zmq", ep, "-o", str(tmp_path / "r"))
    finally:
        sock.close(0)
        ctx.term()
    assert_one_line_error(proc, "--zmq", ep, "in use")


def test_monitor_endpoint_is_checked():
    assert_one_line_error(gyrocopter("monitor", "localhost:5555", "--duration", "1"),
                          "argument ENDPOINT", "localhost:5555")


# -- paths -------------------------------------------------------------------------
def test_missing_files_are_named(tmp_path):
    missing = str(tmp_path / "nothing.yaml")
    assert_one_line_error(gyrocopter("simulate", missing, "-o", str(tmp_path / "o")), missing)
    missing = str(tmp_path / "nothing.sigmf-meta")
    assert_one_line_error(gyrocopter("replay", missing), missing)
    assert_one_line_error(gyrocopter("detect", missing), missing)


def test_tlog_option_is_checked(recording, tmp_path):
    missing = str(tmp_path / "flight.tlog")
    assert_one_line_error(gyrocopter("replay", recording, "--tlog", missing),
                          "argument --tlog", missing)


def test_output_folder_that_is_a_file(tmp_path):
    f = tmp_path / "taken"
    f.write_text("x")
    assert_one_line_error(gyrocopter("mission", "-o", str(f)), "argument -o/--output", str(f))


def test_bad_scenario_key_names_file_and_key(tmp_path):
    path = scenario_file(tmp_path, "bad", lambda d: d["receiver"].update(samp_rate="fast"))
    assert_one_line_error(gyrocopter("simulate", path, "-o", str(tmp_path / "o")), path,
                          "receiver.samp_rate")


def test_yaml_syntax_error_is_one_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("tags: [\n  - {freq_hz: 1\n")
    assert_one_line_error(gyrocopter("simulate", str(path), "-o", str(tmp_path / "o")),
                          str(path), "not valid YAML")


# -- what is not a user error ----------------------------------------------------------
def test_an_unexpected_exception_keeps_its_traceback(monkeypatch):
    """A bug is not dressed as a user error: it propagates (traceback, exit 1)."""
    from gnuradio.gyrocopter.cli import vehicle

    def broken(args):
        raise RuntimeError("a bug")
    monkeypatch.setattr(vehicle, "run", broken)
    with pytest.raises(RuntimeError, match="a bug"):
        cli.main(["vehicle", "--duration", "1"])


def test_known_error_classes_are_one_line(monkeypatch, capsys):
    import errno

    import zmq
    from gnuradio.gyrocopter.cli import vehicle
    from gnuradio.gyrocopter.recordings.recording import RecordingError
    cases = [
        (ValueError("--x: bad\nsecond line"), "--x: bad; second line"),
        (ScenarioError("s.yaml: key 'seed': must be >= 0"), "s.yaml: key 'seed': must be >= 0"),
        (RecordingError("r.sigmf-meta: no captures"), "r.sigmf-meta: no captures"),
        (OSError(errno.EADDRINUSE, "Address already in use"), "Address already in use"),
        (FileNotFoundError(errno.ENOENT, "No such file or directory", "/x/y"),
         "/x/y: No such file or directory"),
        (zmq.ZMQError(errno.EADDRINUSE), "Address already in use"),
        (ImportError("needs rasterio (apt-get install python3-rasterio)"),
         "needs rasterio (apt-get install python3-rasterio)"),
    ]
    for exc, expected in cases:
        monkeypatch.setattr(vehicle, "run", lambda args, e=exc: (_ for _ in ()).throw(e))
        assert cli.main(["vehicle"]) == 2
        assert capsys.readouterr().err == f"gyrocopter vehicle: error: {expected}\n"
    # an ImportError of the import system itself is a broken installation: traceback
    monkeypatch.setattr(vehicle, "run", lambda args: __import__("no_such_module_xyz"))
    with pytest.raises(ModuleNotFoundError):
        cli.main(["vehicle"])


# -- an interrupted replay keeps what it processed ------------------------------------------
@pytest.fixture(scope="module")
def long_recording(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("rec20") / "rec")
    generate_recording(default_scenario(), out, duration_s=20.0)
    return out


def test_interrupted_replay_writes_what_it_has_marked_incomplete(long_recording, tmp_path):
    out = tmp_path / "replay"
    # the child hears Ctrl-C as a terminal's foreground job does, however the
    # test runner was started (a shell's background job, e.g. `nohup ... &`,
    # passes SIGINT on ignored, and Python then installs no KeyboardInterrupt)
    proc = subprocess.Popen([*CLI, "replay", long_recording, "--pace", "1", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    progressed = threading.Event()
    err = []

    def read_progress():
        # the progress bar ("replay: ... 2.3/20.0 s"): interrupt once 2 s are replayed
        buf = ""
        while True:
            ch = proc.stderr.read(1)
            if not ch:
                return
            buf += ch
            err.append(ch)
            m = re.findall(r"(\d+\.\d)/20\.0 s", buf[-200:])
            if m and float(m[-1]) >= 2.0:
                progressed.set()

    reader = threading.Thread(target=read_progress, daemon=True)
    reader.start()
    try:
        assert progressed.wait(120), "".join(err)[-2000:]
        proc.send_signal(signal.SIGINT)
        proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    reader.join(10)
    stderr = "".join(err)
    assert proc.returncode == 130, stderr[-2000:]
    assert "Traceback" not in stderr
    assert "marked incomplete" in stderr
    with open(out / "estimates.json") as f:
        summary = json.load(f)["summary"]
    assert summary["complete"] is False
    assert 2.0 <= summary["processed_s"] < 20.0
    assert any(i.startswith("incomplete: interrupted") for i in summary["issues"])
    with open(out / "pulses.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == summary["pulses"] > 0
    # every pulse written lies in the processed part (time_s: seconds from the first sample)
    assert max(float(r["time_s"]) for r in rows) <= summary["processed_s"] + 1.0


def test_complete_replay_says_so(recording, tmp_path):
    out = tmp_path / "replay"
    proc = gyrocopter("replay", recording, "-o", str(out), "--quiet", "--no-map", "--json",
                      timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["complete"] is True and summary["processed_s"] == summary["duration_s"]


def test_replay_stopped_by_an_error_writes_what_it_has(recording, tmp_path, monkeypatch, capsys):
    """An error while the flowgraph runs (here: the disk fills up after the run
    started) still leaves the outputs of the part processed, marked incomplete."""
    from gnuradio.gyrocopter.replay import flowgraph
    original = flowgraph.ReplayFlowgraph.run

    def run_then_fail(self, progress=None, **kw):
        original(self, progress, **kw)
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(flowgraph.ReplayFlowgraph, "run", run_then_fail)
    out = tmp_path / "replay"
    assert cli.main(["replay", recording, "-o", str(out), "--quiet", "--no-map"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "gyrocopter replay: error: No space left on device"
    assert "marked incomplete" in err[0]
    with open(out / "estimates.json") as f:
        summary = json.load(f)["summary"]
    assert summary["complete"] is False
    assert "OSError" in summary["issues"][-1]
    # the library keeps raising the original exception unless asked for the partial result
    from gnuradio.gyrocopter.replay.session import replay
    with pytest.raises(OSError, match="No space"):
        replay(recording, particles=200)
