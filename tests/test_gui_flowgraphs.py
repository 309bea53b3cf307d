"""The QT GUI flowgraphs as an operator sees them (docs/field_grc.md "The GUI").

gyrocopter_replay_gui (compiled with grcc) runs under a virtual display
(xvfb-run) on a short simulated recording, through its own main() (its
options, its window-size snippet), paced at 1x; tests/gui_flowgraph_probe.py
adds only a timer that, after WAIT_S seconds, takes a screenshot of the
screen (ImageMagick's `import -window root`), measures the window with
xwininfo, reads the tag panel's QTableWidget and grabs the waterfall and
the map. The checks: the window opens at its usable default size with every
widget inside it; the table lists every tag of the recording, in
latitude/longitude equal to the estimates the flowgraph published; the
waterfall shows the 18 ms pulses as bright dots at the tags' carriers and
nothing bright elsewhere; the map shows the estimates; the screenshot holds
the window. The B200mini GUI flowgraph (no radio here) is compiled and
checked for the same layout. The screenshot stays in the test's temporary
directory (path printed) for a person to look at.
"""
import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml

import gnuradio.gyrocopter as gyro
from gnuradio.gyrocopter.core.frames import enu_to_geodetic
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.mission.result import TAG_STATUSES
from gnuradio.gyrocopter.recordings.recording import recording_info
from gnuradio.gyrocopter.sim.recording import generate_recording

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PROBE = os.path.join(ROOT, "tests", "gui_flowgraph_probe.py")
GUI_EXAMPLES = ("gyrocopter_replay_gui", "gyrocopter_b200mini_gui")
SCREEN = (1600, 1000)
WINDOW = (1280, 800)          # the flowgraphs' default size (their window_layout snippet)
RECORDING_S = 40.0
WAIT_S = 20.0

pytestmark = pytest.mark.skipif(
    not all(shutil.which(t) for t in ("xvfb-run", "xwininfo", "import", "grcc")),
    reason="xvfb-run, xwininfo, ImageMagick import and grcc are needed (scripts/setup.sh)")


def grc_env(home):
    env = dict(os.environ)
    pkg = os.path.dirname(os.path.abspath(gyro.__file__))
    prefix = os.path.abspath(os.path.join(pkg, *[os.pardir] * 5))
    blocks = os.path.join(prefix, "share", "gnuradio", "grc", "blocks")
    env["GRC_BLOCKS_PATH"] = os.pathsep.join(
        [blocks] + [p for p in env.get("GRC_BLOCKS_PATH", "").split(os.pathsep) if p])
    site = os.path.dirname(os.path.dirname(pkg))
    env["PYTHONPATH"] = os.pathsep.join([site] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    env["QT_QPA_PLATFORM"] = "xcb"            # the real X server (Xvfb), not offscreen
    env["HOME"] = str(home)                  # no saved window geometry: the default size
    return env


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    out = tmp_path_factory.mktemp("grc_gui")
    env = grc_env(out)
    paths = [os.path.join(ROOT, "examples", n + ".grc") for n in GUI_EXAMPLES]
    proc = subprocess.run(["grcc", "-o", str(out)] + paths, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return {n: os.path.join(out, n + ".py") for n in GUI_EXAMPLES}


@pytest.fixture(scope="module")
def probed(compiled, tmp_path_factory):
    work = tmp_path_factory.mktemp("gui_run")
    rec = str(work / "rec")
    generate_recording(default_scenario(), rec, duration_s=RECORDING_S)
    result, shot, out = work / "result.json", work / "screenshot.png", work / "out"
    cmd = ["xvfb-run", "-a", "-s", f"-screen 0 {SCREEN[0]}x{SCREEN[1]}x24", sys.executable,
           PROBE, compiled["gyrocopter_replay_gui"], str(result), str(shot), str(WAIT_S), "--",
           "--recording", os.path.join(rec, "recording"), "--out-dir", str(out),
           "--n-particles", "2000", "--zmq-endpoint", "tcp://127.0.0.1:0"]
    proc = subprocess.run(cmd, env=grc_env(work), capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0 and result.exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    res = json.loads(result.read_text())
    assert "error" not in res, res["error"]
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    print(f"screenshot of the replay GUI: {shot}")
    res["recording"] = os.path.join(rec, "recording")
    res["out"] = str(out)
    res["shot"] = str(shot)
    return res


def image(path):
    import matplotlib.image as mpimg
    return mpimg.imread(path)[..., :3]


def test_window_opens_at_its_default_size_with_everything_inside(probed):
    geo = probed["xwininfo"]
    assert (geo["Width"], geo["Height"]) == WINDOW, probed["xwininfo_text"]
    assert probed["title"] == "GyroCopter replay with waterfall"
    for name, w in probed["widgets"].items():
        # inside the window: nothing below the fold, no scrolling
        assert w["x"] >= 0 and w["y"] >= 0, name
        assert w["x"] + w["width"] <= WINDOW[0] and w["y"] + w["height"] <= WINDOW[1], (name, w)
        assert w["width"] >= 400 and w["height"] >= 400, (name, w)   # readable, not squeezed


def test_table_lists_every_tag_in_latitude_longitude(probed):
    info = recording_info(probed["recording"])
    panel = probed["panels"]["panel"]
    cols = panel["columns"]
    for c in ("tag", "name", "carrier (MHz)", "status", "latitude", "longitude", "95% axes (m)",
              "axis (deg)", "estimate (UTC)", "last heard (UTC)", "RSSI (dB)", "pulses used"):
        assert c in cols
    rows = [dict(zip(cols, r)) for r in panel["rows"]]
    n_tags = len(info.tag_freqs)
    assert [r["tag"] for r in rows] == [str(k) for k in range(n_tags)]        # every tag
    assert panel["table_visible_height"] >= panel["table_rows_height"]       # every row shown
    for r, f in zip(rows, info.tag_freqs):
        assert r["status"] in TAG_STATUSES
        assert float(r["carrier (MHz)"]) == pytest.approx(f / 1e6, abs=1e-5)
    # each position shown is one the tracker published, converted about the recording's origin
    estimates = [json.loads(line) for line in open(os.path.join(probed["out"], "estimates.jsonl"))]
    placed = [r for r in rows if r["latitude"] != "-"]
    assert len(placed) >= 3, rows
    for r in placed:
        mine = [e for e in estimates if e["tag"] == int(r["tag"])]
        lat, lon, _ = enu_to_geodetic(np.array([e["x"] for e in mine]),
                                      np.array([e["y"] for e in mine]), np.zeros(len(mine)),
                                      *info.origin)
        d = np.hypot(lat - float(r["latitude"]), lon - float(r["longitude"]))
        assert d.min() < 1e-5, r                       # the table rounds to 5 decimals
        assert r["estimate (UTC)"].count(":") == 2       # UTC from the recording's start
        major, minor = (float(v) for v in r["95% axes (m)"].split(" x "))
        assert major >= minor > 0
    # the same rows as the block's own state (the table is redrawn once a second)
    assert [(s["tag"], s["name"]) for s in panel["state_rows"]] == \
        [(r["tag"], r["name"]) for r in rows]


def test_waterfall_shows_the_pulses_at_the_tag_carriers(probed):
    info = recording_info(probed["recording"])
    w = probed["widgets"]["waterfall_win"]
    x, y, cw, ch = w["canvas"]
    lum = image(w["png"])[y + 2:y + ch - 2, x + 2:x + cw - 2].mean(axis=2)
    # the colour scale puts the noise near black; pulses are orange to white
    assert np.percentile(lum, 99) < 0.3
    ys, xs = np.nonzero(lum > 0.45)
    assert xs.size >= 10
    f = info.center_freq - info.samp_rate / 2 + (xs + 2.5) / cw * info.samp_rate
    tags = np.asarray(info.tag_freqs)
    near = np.abs(f[:, None] - tags[None, :]) < 3e3              # a 2 kHz column either side
    assert near.any(axis=1).mean() >= 0.9                       # bright only at the carriers
    assert (near.sum(axis=0) > 0).sum() >= 2                    # several tags' pulses shown


def test_map_shows_the_estimates_in_the_tags_colours(probed):
    import matplotlib.colors as mcolors
    px = image(probed["widgets"]["panel_map"]["png"]).reshape(-1, 3)
    seen = 0
    for k in range(5):
        c = np.array(mcolors.to_rgb(f"C{k}"))
        seen += int((np.abs(px - c).max(axis=1) < 0.08).sum() >= 20)
    assert seen >= 3


def test_screenshot_holds_the_window(probed):
    assert probed["import_rc"] == 0, probed["import_err"]
    shot = image(probed["shot"])
    assert shot.shape[:2] == (SCREEN[1], SCREEN[0])
    inside = shot[:WINDOW[1] - 5, :WINDOW[0] - 5]
    outside = shot[:, WINDOW[0] + 5:]
    assert inside.std() > 0.1                              # drawn content
    assert outside.max() < 0.05                            # the bare (black) root window


def test_both_gui_flowgraphs_share_the_layout(compiled):
    for name, script in compiled.items():
        with open(os.path.join(ROOT, "examples", name + ".grc")) as f:
            blocks = {b["name"]: b for b in yaml.safe_load(f)["blocks"]}
        panel = blocks["panel"]["parameters"]
        assert (panel["gui_hint"], panel["map_gui_hint"], panel["separate_map"]) == \
            ("0,0,1,2", "1,0,1,1", "True"), name
        assert blocks["rf_tabs"]["parameters"]["gui_hint"] == "1,1,1,1"
        assert blocks["waterfall"]["parameters"]["gui_hint"] == "rf_tabs@0"
        assert blocks["freq"]["parameters"]["gui_hint"] == "rf_tabs@1"
        assert panel["tag_freqs"] == "tag_freqs"
        text = open(script).read()
        assert "self.resize(1280, 800)" in text and "snippets_main_after_init(tb)" in text
        assert "qtgui.time_raster_sink_f(" in text and "fft.fft_vcc(" in text
        # the waterfall's frames hold a whole pulse: about 30 ms at the flowgraph's rate
        assert "2**int(round(__import__('math').log2(samp_rate * 0.03)))" in text
    rate = 250e3
    assert 0.018 < 2 ** int(round(math.log2(rate * 0.03))) / rate < 0.04
