"""gyrocopter mission --tracker-option / --planner-option (issue 21: a mission may set the
tracker's and the planner's options on its command line, as a scenario may in its
estimator and planner sections)."""
import json
import subprocess
import sys

from gnuradio.gyrocopter.cli.main import main


def test_options_reach_the_tracker_and_the_planner(tmp_path, capsys):
    out = tmp_path / "m"
    argv = ["mission", "--fidelity", "pulse", "--max-time", "10", "-o", str(out), "--quiet",
            "--no-map", "--tracker-option", "silence_range_m=null",
            "--tracker-option", "consistency_window=0", "--planner-option", "stall_s=45"]
    assert main(argv) == 0
    settings = json.loads((out / "mission.json").read_text())["settings"]
    assert settings["tracker"]["silence_range_m"] is None
    assert settings["tracker"]["consistency_window"] == 0
    assert settings["planner"]["stall_s"] == 45


def test_a_bad_option_is_one_line_naming_it(tmp_path):
    for bad, word in ((["--tracker-option", "no_such=1"], "no_such"),
                      (["--tracker-option", "consistency_window=1"], "consistency_window"),
                      (["--tracker-option", "oops"], "--tracker-option"),
                      (["--planner-option", "stall_s=-3"], "stall_s")):
        out = tmp_path / word.strip("-")
        r = subprocess.run([sys.executable, "-m", "gnuradio.gyrocopter.cli.main", "mission",
                            "--fidelity", "pulse", "--max-time", "5", "-o", str(out), "--quiet",
                            *bad], capture_output=True, text=True)
        assert r.returncode == 2, (bad, r.stderr)
        lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
        assert len(lines) == 1 and word in lines[0], (bad, r.stderr)
        assert not (out / "mission.json").exists()
