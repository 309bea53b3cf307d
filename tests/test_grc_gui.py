"""GNU Radio Companion opens every example flowgraph on a machine set up by
scripts/setup.sh (its window appears, no error or traceback in its output),
and every example's canvas is readable: no block, port or comment drawn over
another (rectangles from GRC's own drawing code, scripts/grc_canvas.py).

Both run under a virtual display (xvfb-run).
"""
import glob
import os
import shutil
import subprocess
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = sorted(glob.glob(os.path.join(ROOT, "examples", "*.grc")))

pytestmark = pytest.mark.skipif(shutil.which("xvfb-run") is None or shutil.which("xwininfo") is None,
                                reason="xvfb-run / xwininfo not installed (scripts/setup.sh installs them)")

# GRC prints ">>> Done" once the flowgraphs are loaded; then its window is listed.
OPEN_AND_LIST = r"""
gnuradio-companion --log info "$1" > "$2" 2>&1 &
pid=$!
for i in $(seq 120); do sleep 0.5; grep -q ">>> Done" "$2" && break; done
for i in $(seq 20); do
  xwininfo -root -tree | grep -F "$(basename "$1") - " > "$3" && break
  sleep 0.5
done
if command -v import >/dev/null; then import -window root "$4" 2>/dev/null || true; fi
kill $pid; wait $pid 2>/dev/null
exit 0
"""


@pytest.mark.parametrize("grc", EXAMPLES, ids=os.path.basename)
def test_gnuradio_companion_opens_the_example(grc, tmp_path):
    script = tmp_path / "open.sh"
    script.write_text(OPEN_AND_LIST)
    log, windows, shot = tmp_path / "grc.log", tmp_path / "windows.txt", tmp_path / "screen.png"
    env = dict(os.environ, HOME=str(tmp_path))   # a fresh GRC config, as on a new machine
    subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1600x1000x24", "bash", str(script), grc,
                    str(log), str(windows), str(shot)], env=env, timeout=180, check=True)
    out = log.read_text()
    assert ">>> Done" in out, out
    for bad in ("Traceback", "Error", "error:", "Failed to initialize", "not found"):
        assert bad not in out, out
    assert os.path.basename(grc) in windows.read_text(), "GRC's window did not open:\n" + out


def test_example_canvases_have_no_overlapping_blocks(tmp_path):
    env = dict(os.environ, HOME=str(tmp_path))
    res = subprocess.run(["xvfb-run", "-a", "/usr/bin/python3", os.path.join(ROOT, "scripts", "grc_canvas.py"),
                          "--overlaps", *EXAMPLES], capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
