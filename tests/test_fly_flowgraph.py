"""`gyrocopter fly SITE` runs gyrocopter_b200mini.grc with the site's options:
the flowgraphs' GRC Parameter blocks make real command-line options, the
generated script's --help works without a radio, and the options `fly`
passes are the site's (parsed by the generated script's own parser)."""
import importlib.util
import os
import shlex
import subprocess
import sys

import numpy as np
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
                   "--origin-lla", "--signing-key-file", "--record-to", "--area-polygon-enu",
                   "--no-fly-enu", "--check-file", "--flight-time-s", "--guided-limits"):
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
    # the planner's flight-time budget (the page counts it down); a dry run checks nothing
    assert args.flight_time_s == site.planner["flight_time_s"] == 1200.0
    assert args.check_file == "" and not (compiled / "check.json").exists()
    # the polygon and its no-fly zones reach the planner block (planning/region.py)
    from gnuradio.gyrocopter.planner_block import region_options
    region = region_options(args.area_polygon_enu, args.no_fly_enu)
    np.testing.assert_allclose(region["polygon"], site.area_polygon, atol=0.06)
    assert len(region["no_fly"]) == len(site.no_fly) == 1
    np.testing.assert_allclose(region["no_fly"][0], site.no_fly[0], atol=0.06)
    script = (compiled / "gyrocopter_b200mini.py").read_text()
    assert "polygon_enu=area_polygon_enu" in script and "no_fly_enu=no_fly_enu" in script
    assert "flight_time_s=flight_time_s" in script and "check_file=check_file" in script
    assert "detector=detector_settings" in script
    # ArduPilot's second fence: the site's limits reach the commander (example.yaml
    # gives horiz_max_m 1500; "auto" would take it from the area at the hand-over)
    assert site.mavlink["autopilot"] == "ardupilot"
    assert args.guided_limits == "1200,10,60,1500"
    assert "guided_limits=guided_limits" in script
    from gnuradio.gyrocopter.mavlink.limits import GuidedLimits
    assert GuidedLimits.from_value(args.guided_limits) == GuidedLimits(1200.0, 10.0, 60.0, 1500.0)
    assert GuidedLimits.from_value("600,0,50,auto").horiz_max_m is None
    assert GuidedLimits.from_value("") is None


def test_fly_passes_an_earlier_check_to_the_flight_record(compiled, tmp_path):
    import json
    check = tmp_path / "check.json"
    check.write_text(json.dumps({"status": "pass", "items": [
        {"group": "radio", "item": "streaming", "status": "pass", "detail": "ok"}]}))
    out = tmp_path / "flight"
    assert main(["fly", "example", "--dry-run", "-o", str(out), "--quiet",
                 "--check-file", str(check)]) == 0
    argv = shlex.split((out / "command.txt").read_text())
    assert f"--check-file={check}" in argv


def test_fly_passes_the_operator_page_options(compiled, tmp_path):
    command = shlex.split((compiled / "command.txt").read_text())
    argv = command[command.index(str(compiled / "gyrocopter_b200mini.py")) + 1:]
    spec = importlib.util.spec_from_file_location("b200w", compiled / "gyrocopter_b200mini.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    args = module.argument_parser().parse_args(argv)
    # by default: on loopback, read-only
    assert args.web_bind == "127.0.0.1" and args.web_port == 8080
    assert args.web_token_file == "" and args.web_actions == 0
    token = tmp_path / "token"
    token.write_text("a-token-of-twenty-chars\n")
    out = tmp_path / "flight"
    assert main(["fly", "example", "--dry-run", "-o", str(out), "--quiet", "--web-port", "8181",
                 "--web-token-file", str(token)]) == 0
    argv = shlex.split((out / "command.txt").read_text())
    argv = argv[argv.index(str(out / "gyrocopter_b200mini.py")) + 1:]
    args = module.argument_parser().parse_args(argv)
    assert args.web_port == 8181 and args.web_token_file == str(token) and args.web_actions == 0


@pytest.mark.parametrize("bad", [["--web-token-file", "/nonexistent/token"],
                                 ["--web-port", "0"], ["--web-port", "70000"],
                                 ["--web-bind", ""]])
def test_bad_operator_page_options_are_one_line_errors(bad, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["fly", "example", "--dry-run", "-o", str(tmp_path / "f"), *bad])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and bad[0] in err
    assert not (tmp_path / "f").exists()


def test_a_short_token_file_is_refused(tmp_path, capsys):
    token = tmp_path / "token"
    token.write_text("short\n")
    with pytest.raises(SystemExit) as exc:
        main(["fly", "example", "--dry-run", "-o", str(tmp_path / "f"),
              "--web-token-file", str(token)])
    assert exc.value.code == 2 and "at least 16 characters" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["gyrocopter_b200mini.grc", "gyrocopter_b200mini_gui.grc"])
def test_the_b200mini_flowgraphs_serve_the_operator_page(name):
    """The live flowgraphs' web map: on loopback, actions off unless a token file or
    web_actions, its actions wired to the tracker, the planner and the commander."""
    import yaml
    here = os.path.dirname(os.path.abspath(__file__))
    with open(os.path.join(here, os.pardir, "examples", name)) as f:
        grc = yaml.safe_load(f)
    blocks = {b["name"]: b for b in grc["blocks"]}
    page = blocks["web_page"]
    assert page["id"] == "gyrocopter_web_map" and page["parameters"]["bind"] == "web_bind"
    assert blocks["web_bind"]["parameters"]["value"] == "127.0.0.1"
    assert blocks["web_token_file"]["parameters"]["value"] == ""
    assert blocks["web_actions"]["parameters"]["value"] == "0"
    actions = page["parameters"]["actions"]
    for web_actions, token_file, on in ((0, "", False), (1, "", True), (0, "/tok", True)):
        assert eval(actions, {"web_actions": web_actions, "web_token_file": token_file}) is on
    conns = {tuple(c) for c in grc["connections"]}
    for c in (("web_page", "commands", "tracker", "command"),
              ("web_page", "planner_commands", "planner", "command"),
              ("planner", "state", "web_page", "planner_state"),
              ("web_page", "gcs", "commander", "gcs"),
              ("commander", "status", "web_page", "status"),
              ("tracker", "estimates", "web_page", "estimates"),
              ("detector", "pulses", "web_page", "pulses"),
              ("telemetry", "pose", "web_page", "pose"),
              ("detector", "channel_state", "web_page", "channel_state"),
              ("detector", "channel_state", "zmq_pub", "in"),
              ("web_page", "actions", "recorder", "actions"),
              # the confirmation clip: the page's Listen and the record's clips/
              ("detector", "channel_iq", "web_page", "channel_iq"),
              ("detector", "channel_iq", "recorder", "channel_iq"),
              # and for a remote `gyrocopter monitor --web`'s Listen, on its own endpoint
              ("detector", "channel_iq", "zmq_iq_pub", "in")):
        assert c in conns, c
    # the page shows the detector's own settings: one dict feeds both
    assert page["parameters"]["detector"] == "detector_settings"
    settings = eval(blocks["detector_settings"]["parameters"]["value"])
    det = blocks["detector"]["parameters"]
    assert eval(det["pulse_width"], {"detector_settings": settings}) == settings["pulse_width_s"]
    assert eval(det["false_alarms_per_hour"], {"detector_settings": settings}) == 6.0
    from gnuradio.gyrocopter.web.feed import check_detector_settings
    assert check_detector_settings(settings) == settings
    assert blocks["recorder"]["parameters"]["check_file"] == "check_file"
    assert blocks["planner"]["parameters"]["flight_time_s"] == "flight_time_s"
    assert blocks["zmq_iq_pub"]["parameters"]["address"] == "zmq_iq_endpoint"
    assert blocks["zmq_iq_endpoint"]["parameters"]["value"] == "tcp://127.0.0.1:5557"
    assert ("detector", "channel_iq", "zmq_pub", "in") not in conns     # the feed stays light
    # DO_GUIDED_LIMITS from the site, reported on the status port to the record and page
    assert blocks["commander"]["parameters"]["guided_limits"] == "guided_limits"
    assert blocks["guided_limits"]["parameters"]["value"] == ""
    assert ("commander", "status", "recorder", "commander") in conns


def test_the_web_map_is_off_without_an_origin():
    from gnuradio.gyrocopter.web_map_block import web_map
    wm = web_map(None, None, port=0, actions=True)
    assert wm.off and wm.url is None and wm.start() and wm.stop()
    from gnuradio.gyrocopter.pmtdict import to_pmt
    wm._on_pose(to_pmt({"time": 1.0, "x": 0.0, "y": 0.0, "z": 0.0, "yaw": 0.0}))
    assert wm.n_dropped == 0
    wm.close()
