"""Nothing lost to a power cut (issue "A survey is several flights"): a recording
valid at every instant, SIGTERM/SIGHUP ending commands like Ctrl-C, write errors
that name the file and leave nothing truncated, JSON lines that survive a kill.

Each kill is a real one: a child process gets SIGKILL / SIGTERM / SIGHUP, or
runs under a file-size limit (RLIMIT_FSIZE, as `ulimit -f`).
"""
import csv
import json
import os
import re
import resource
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

from gnuradio.gyrocopter.core.files import OutputWriteError, atomic_write
from gnuradio.gyrocopter.core.jsonlines import JsonLinesWriter, read_json_lines
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.core.timebase import parse_iso_utc
from gnuradio.gyrocopter.recordings.recording import RecordingError, open_recording
from gnuradio.gyrocopter.recordings.sigmf_io import COMPLETE_KEY, SigMFWriter, read_sigmf_meta
from gnuradio.gyrocopter.sim.recording import generate_recording

CLI = [sys.executable, "-m", "gnuradio.gyrocopter.cli.main"]
FS = 250e3


def wait_for(condition, what, timeout=120.0):
    """Poll ``condition`` with a generous deadline (never a fixed sleep)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


# -- the SigMF writer -----------------------------------------------------------------
def test_metadata_exists_from_the_start_and_says_incomplete_until_closed(tmp_path):
    clock = [0.0]
    w = SigMFWriter(str(tmp_path / "r"), FS, 150e6, 1.7e9, datatype="cf32_le",
                    clock=lambda: clock[0])
    meta = read_sigmf_meta(w.meta_path)
    assert meta["global"][COMPLETE_KEY] is False
    assert os.path.isfile(w.data_path) and not os.path.exists(w.data_path + ".partial")
    w.annotate(0, 10, 1, 2, "a")
    w.annotate(2000, 10, 1, 2, "b")          # past the data written below
    w.write(np.ones(1000, np.complex64))
    assert len(read_sigmf_meta(w.meta_path)["annotations"]) == 0   # no checkpoint yet
    clock[0] = 1.5
    w.write(np.ones(1000, np.complex64))       # a second later: checkpoint
    meta = read_sigmf_meta(w.meta_path)
    assert [a["core:label"] for a in meta["annotations"]] == ["a"]   # only those on disk
    assert os.path.getsize(w.data_path) == 2000 * 8
    w.close()
    meta = read_sigmf_meta(w.meta_path)
    assert meta["global"][COMPLETE_KEY] is True
    assert [a["core:label"] for a in meta["annotations"]] == ["a", "b"]
    assert not any("cut short" in i for i in open_recording(w.meta_path, tag_freqs=[150e6]).issues)


SINK_CHILD = textwrap.dedent("""
    import sys, time
    from gnuradio import blocks, gr
    from gnuradio.gyrocopter import rf_simulator_source, sigmf_sink
    from gnuradio.gyrocopter.core.scenario import default_scenario
    sc = default_scenario()
    rx = sc.receiver
    tb = gr.top_block()
    src = rf_simulator_source("paper_sim", mode="scripted", seed=3, realtime=True)
    sink = sigmf_sink(sys.argv[1], rx.samp_rate, rx.center_freq, tag_freqs=list(sc.tag_freqs),
                      rssi_offset_db=rx.full_scale_dbm, datatype="ci16_le",
                      start_epoch=sc.start_epoch)
    tb.connect(src, sink)
    tb.start()
    time.sleep(600)
""")


def test_sigmf_sink_killed_leaves_a_recording_that_detects_to_its_end(tmp_path):
    base = str(tmp_path / "flight")
    proc = subprocess.Popen([sys.executable, "-c", SINK_CHILD, base],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        rate = default_scenario().receiver.samp_rate
        # at least 6 s of IQ in the metadata's checkpoint: the tags pulse every ~1 s
        wait_for(lambda: os.path.isfile(base + ".sigmf-meta")
                 and os.path.getsize(base + ".sigmf-data") >= 6.0 * rate * 4, "6 s of IQ")
        time.sleep(0.3)        # the kill lands in the middle of a checkpoint period
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert not os.path.exists(base + ".sigmf-data.partial")
    rec = open_recording(base)
    assert any("cut short" in i for i in rec.issues), rec.issues
    assert rec.n_samples == os.path.getsize(base + ".sigmf-data") // 4
    assert rec.duration_s >= 6.0
    out = tmp_path / "detect"
    done = subprocess.run([*CLI, "detect", base, "-o", str(out), "--quiet", "--json"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    with open(out / "pulses.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= 3, summary
    times = [float(r["time_s"]) for r in rows]
    assert max(times) <= rec.duration_s
    assert max(times) >= rec.duration_s - 3.0      # detected to the end of what was kept


def test_a_legacy_partial_is_named_with_its_recovery_command_and_recovered(tmp_path):
    sc = default_scenario()
    rec_dir = tmp_path / "rec"
    generate_recording(sc, str(rec_dir), duration_s=4.0)
    # what an older version left after a kill: the IQ as .partial, no metadata
    os.replace(rec_dir / "recording.sigmf-data", rec_dir / "old.sigmf-data.partial")
    for name in ("recording.sigmf-meta", "recording.tlog"):
        os.remove(rec_dir / name)
    proc = subprocess.run([*CLI, "detect", str(rec_dir / "old"), "-o", str(tmp_path / "d")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "old.sigmf-data.partial" in proc.stderr and "gyrocopter recover" in proc.stderr
    rx = sc.receiver
    proc = subprocess.run([*CLI, "recover", str(rec_dir / "old.sigmf-data.partial"),
                           "--samp-rate", str(rx.samp_rate), "--center-freq", str(rx.center_freq),
                           "--format", rx.sample_format,
                           "--tags", ",".join(str(f) for f in sc.tag_freqs),
                           "--start", "2026-12-15T07:15:46Z"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    rec = open_recording(str(rec_dir / "old"))
    assert any("cut short" in i for i in rec.issues)
    assert rec.start_epoch == pytest.approx(parse_iso_utc("2026-12-15T07:15:46Z"))
    assert rec.tag_freqs == list(sc.tag_freqs)
    proc = subprocess.run([*CLI, "detect", str(rec_dir / "old"), "-o", str(tmp_path / "d"),
                           "--quiet"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    with open(tmp_path / "d" / "pulses.csv") as f:
        assert len(list(csv.DictReader(f))) >= 2


# -- SIGTERM and SIGHUP end a command like Ctrl-C ------------------------------------
@pytest.fixture(scope="module")
def long_recording(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("rec20") / "rec")
    generate_recording(default_scenario(), out, duration_s=20.0)
    return out


def run_until_progress(argv, pattern, at_least, sig):
    """Start the CLI, wait until its progress bar shows ``at_least`` (group 1 of
    ``pattern``), send ``sig``; returns (returncode, stderr)."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    progressed = threading.Event()
    err = []

    def read_progress():
        buf = ""
        while True:
            ch = proc.stderr.read(1)
            if not ch:
                return
            buf += ch
            err.append(ch)
            m = re.findall(pattern, buf[-300:])
            if m and float(m[-1]) >= at_least:
                progressed.set()

    reader = threading.Thread(target=read_progress, daemon=True)
    reader.start()
    try:
        assert progressed.wait(180), "".join(err)[-2000:]
        proc.send_signal(sig)
        proc.wait(120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    reader.join(10)
    return proc.returncode, "".join(err)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_stop_signals_end_a_replay_like_ctrl_c(long_recording, tmp_path, sig):
    out = tmp_path / "replay"
    code, stderr = run_until_progress(
        [*CLI, "replay", long_recording, "--pace", "1", "-o", str(out), "--no-map"],
        r"(\d+\.\d)/20\.0 s", 2.0, sig)
    assert code == 128 + sig, stderr[-2000:]
    assert "Traceback" not in stderr
    assert signal.Signals(sig).name in stderr and "marked incomplete" in stderr
    with open(out / "estimates.json") as f:
        summary = json.load(f)["summary"]
    assert summary["complete"] is False
    assert 2.0 <= summary["processed_s"] < 20.0
    assert any(i.startswith(f"incomplete: interrupted ({signal.Signals(sig).name})")
               for i in summary["issues"])


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_stop_signals_end_a_mission_with_its_partial_result(tmp_path, sig):
    out = tmp_path / "mission"
    code, stderr = run_until_progress(
        [*CLI, "mission", "--fidelity", "pulse", "--max-time", "100000", "--particles", "300",
         "-o", str(out), "--no-map"], r"(\d+)/100000 sim s", 20.0, sig)
    assert code == 128 + sig, stderr[-2000:]
    assert "Traceback" not in stderr and "marked incomplete" in stderr
    with open(out / "mission.json") as f:
        d = json.load(f)
    assert d["complete"] is False and d["stopped_by"] == signal.Signals(sig).name
    assert 20.0 <= d["mission_time_s"] < 100000
    assert os.path.isfile(out / "tags.csv")


def test_sigterm_ends_an_iq_mission_with_its_record_marked_incomplete(tmp_path):
    out = tmp_path / "mission"
    code, stderr = run_until_progress(
        [*CLI, "mission", "--fidelity", "iq", "--max-time", "100000", "--particles", "300",
         "--no-iq-record", "-o", str(out), "--no-map"], r"(\d+)/100000 sim s", 5.0,
        signal.SIGTERM)
    assert code == 128 + signal.SIGTERM, stderr[-2000:]
    with open(out / "mission.json") as f:
        d = json.load(f)
    assert d["complete"] is False and d["stopped_by"] == "SIGTERM"
    with open(out / "flight.json") as f:
        record = json.load(f)
    assert record["complete"] is False and record["ended_utc"]
    assert "stopped early: SIGTERM" in (out / "flight.log").read_text()


# -- write errors ----------------------------------------------------------------------
def limit_file_size(nbytes):
    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))


def test_a_file_size_limit_names_the_file_and_leaves_nothing_truncated(long_recording, tmp_path):
    out = tmp_path / "replay"
    # `ulimit -f 4`: 4096 bytes per file; the pulses CSV of 20 s is longer
    proc = subprocess.run([*CLI, "replay", long_recording, "-o", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=300,
                          preexec_fn=limit_file_size(4096))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert "Traceback" not in proc.stderr
    failed = re.search(r"error: (\S+): File too large", proc.stderr)
    assert failed, proc.stderr
    assert not os.path.exists(failed.group(1))           # nothing under its final name
    assert "rerun" in lines[-1] and "--force" in lines[-1]
    assert not os.path.exists(out / "estimates.json")    # its absence marks the folder incomplete
    left = os.listdir(out)
    assert not [n for n in left if ".tmp" in n], left    # no temporary file left behind
    for name in left:                                    # whatever is there is whole
        if name.endswith(".json") or name.endswith(".geojson"):
            with open(out / name) as f:
                json.load(f)
    # the rerun with room to write, with --force, completes the folder
    proc = subprocess.run([*CLI, "replay", long_recording, "-o", str(out), "--quiet",
                           "--no-map", "--force"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with open(out / "estimates.json") as f:
        assert json.load(f)["summary"]["complete"] is True


def test_atomic_write_keeps_the_old_file_and_names_the_path_on_error(tmp_path):
    path = tmp_path / "a.json"
    path.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(str(path)) as f:
            f.write("new, half")
            raise RuntimeError("killed")
    assert path.read_text() == "old" and os.listdir(tmp_path) == ["a.json"]
    with pytest.raises(OutputWriteError) as info:
        with atomic_write(str(path)) as f:
            raise OSError(28, "No space left on device")
    assert info.value.filename == str(path) and path.read_text() == "old"


# -- JSON lines --------------------------------------------------------------------
JSONL_CHILD = textwrap.dedent("""
    import sys, time
    from gnuradio.gyrocopter.core.jsonlines import JsonLinesWriter
    w = JsonLinesWriter(sys.argv[1])
    for i in range(10 ** 9):
        w.write({"i": i, "pad": "x" * 200})
        if i == 500:
            print("ready", flush=True)
""")


def test_json_lines_survive_a_kill_and_a_torn_last_line_is_skipped(tmp_path):
    path = str(tmp_path / "pulses.jsonl")
    proc = subprocess.Popen([sys.executable, "-c", JSONL_CHILD, path], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    with open(path, "ab") as f:           # a kill mid-line, made certain
        f.write(b'{"i": -1, "pa')
    issues = []
    rows = read_json_lines(path, issues)
    assert len(rows) > 500
    assert [r["i"] for r in rows] == list(range(len(rows)))   # every whole line, in order
    assert len(issues) == 1 and "cut short" in issues[0] and path in issues[0]
    with open(path, "ab") as f:           # a bad line in the middle is an error, not skipped
        f.write(b'\n{"i": 0}\n')
    with pytest.raises(ValueError, match=re.escape(path)):
        read_json_lines(path)


def test_json_lines_writer_fsyncs_at_least_every_second(tmp_path, monkeypatch):
    clock = [0.0]
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(clock[0]), real_fsync(fd)))
    w = JsonLinesWriter(str(tmp_path / "e.jsonl"), clock=lambda: clock[0])
    for k in range(30):
        clock[0] = k * 0.25
        w.write({"k": k})
        # every line is in the file at once (flushed), whatever the fsync period
        assert len(read_json_lines(w.path)) == k + 1
    assert synced and all(b - a <= 1.0 + 1e-9 for a, b in zip([0.0] + synced, synced))
    assert synced[-1] >= 7.25 - 1.0
    w.close()


def test_json_lines_writer_refuses_an_existing_file(tmp_path):
    p = tmp_path / "x.jsonl"
    p.write_text("{}\n")
    with pytest.raises(FileExistsError, match="x.jsonl"):
        JsonLinesWriter(str(p))
