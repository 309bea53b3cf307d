"""`gyrocopter fly SITE` runs gyrocopter_b200mini.grc with the site's options:
the flowgraphs' GRC Parameter blocks make real command-line options, the
generated script's --help works without a radio, and the options `fly`
passes are the site's (parsed by the generated script's own parser)."""
import importlib.util
import os
import shlex
import subprocess
import sys

import pytest

from gnuradio.gyrocopter.cli.main import main
from gnuradio.gyrocopter.core.paths import data_path
from gnuradio.gyrocopter.core.site import load_site

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_grc_examples import grc_env  # noqa: E402


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    out = tmp_path_factory.mktemp("fly")
    rc = main(["fly", "example", "--dry-run", "-o", str(out / "flight"), "--quiet"])
    assert rc == 0
    return out / "flight"


def test_generated_script_help_works_without_a_radio(compiled):
    script = compiled / "gyrocopter_b200mini.py"
    proc = subprocess.run([sys.executable, str(script), "--help"], env=grc_env(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for option in ("--carriers", "--gain-db", "--antenna", "--mount-offset-deg",
                   "--telemetry-link", "--command-link", "--enable-commander", "--area-enu",
                   "--origin-lla", "--signing-key-file", "--record-to"):
        assert option in proc.stdout, option
    assert "No devices found" not in proc.stdout + proc.stderr


def test_fly_passes_the_site_to_the_flowgraph(compiled):
    site = load_site(data_path("sites", "example.yaml"))
    command = shlex.split((compiled / "command.txt").read_text())
    argv = command[command.index(str(compiled / "gyrocopter_b200mini.py")) + 1:]
    spec = importlib.util.spec_from_file_location("b200", compiled / "gyrocopter_b200mini.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)              # defines the class; nothing runs
    args = module.argument_parser().parse_args(argv)
    assert [float(f) for f in args.carriers.split(",")] == pytest.approx(site.tag_freqs)
    assert tuple(float(v) for v in args.area_enu.split(",")) == pytest.approx(site.area, abs=1e-3)
    assert tuple(float(v) for v in args.origin_lla.split(",")) == pytest.approx(site.origin)
    assert args.gain_db == 40.0 and args.antenna == "RX2" and args.enable_commander == 0
    assert args.telemetry_link == site.mavlink["telemetry_link"]
    assert args.yaw_rate_deg == 40.0 and args.altitude == 40.0
    assert args.record_to == str(compiled / "recording") and args.signing_key_file == ""
