"""Every `gyrocopter` subcommand follows one grammar and one output rule (docs/cli.md).

The help walk runs `gyrocopter COMMAND --help` for every subcommand, as a
user would, and reads the options it lists.
"""
import os
import re
import shutil
import subprocess
import sys

import pytest

from gnuradio.gyrocopter.cli import options
from gnuradio.gyrocopter.cli.main import SUBCOMMANDS
from gnuradio.gyrocopter.sim.recording import generate_recording
from gnuradio.gyrocopter.core.scenario import default_scenario

# commands that write no files and so have no -o/--output (docs/cli.md)
# no -o: vehicle writes nothing; recover writes the metadata beside the data it names
WRITE_NOTHING = {"vehicle", "recover"}
TAKE_SCENARIO = {"demo", "simulate", "mission", "bench"}
TAKE_RECORDING = {"detect", "replay"}


def gyrocopter_cmd():
    exe = shutil.which("gyrocopter")
    return [exe] if exe else [sys.executable, "-m", "gnuradio.gyrocopter.cli.main"]


def run(*args, cwd=None, timeout=120):
    return subprocess.run([*gyrocopter_cmd(), *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


def help_text(command):
    proc = run(command, "--help")
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def option_lines(text):
    """{option string: its help line} of the options section."""
    section = text.split("options:", 1)[1]
    found = {}
    for line in section.splitlines():
        m = re.match(r"\s{2}(-[^\s].*?)(\s{2,}|$)", line)
        if not m:
            continue
        for opt in re.findall(r"(?<![\w-])(--?[A-Za-z][\w-]*)", m.group(1)):
            found[opt] = line
    return found


@pytest.fixture(scope="module")
def helps():
    return {c: help_text(c) for c in SUBCOMMANDS}


def test_every_subcommand_is_walked(helps):
    top = run("--help").stdout
    for c in SUBCOMMANDS:
        assert re.search(rf"^\s+{c}\s", top, re.M), c
    assert len(helps) == len(SUBCOMMANDS) == 13


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_grammar_of(command, helps):
    text = helps[command]
    opts = option_lines(text)
    usage = text.split("\n\n", 1)[0]
    assert "--quiet" in opts and "--json" in opts, command
    for old in ("--out", "--scenario", "--seconds", "--save-map", "--out-dir"):
        assert old not in opts, f"{command} still has {old}"
    # the one output flag, a folder
    if command in WRITE_NOTHING:
        assert "--output" not in opts and "-o" not in opts
    else:
        assert "-o" in opts and "--output" in opts, command
        assert opts["-o"] is opts["--output"] or opts["-o"] == opts["--output"]
        assert re.search(r"-o DIR, --output DIR", opts["-o"]), opts["-o"]
    # no other option names an output path
    outputs = [o for o in opts if o.startswith("--") and "out" in o and o != "--output"]
    assert not outputs, outputs
    if command in TAKE_SCENARIO:
        assert "[SCENARIO]" in usage, usage
    if command in TAKE_RECORDING:       # replay also takes a survey's records, in order
        assert re.search(r"\sRECORDING( \[RECORDING \.\.\.\])?\s*$", usage), usage


def test_renamed_flags_say_what_replaced_them():
    proc = run("demo", "--seconds", "5")
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("gyrocopter demo: error: --seconds is now --duration "
                                   "(see gyrocopter demo --help)")
    # an option a command never had is reported by that command, in one line
    proc = run("mission", "--seconds", "5")
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("gyrocopter mission: error: unrecognized arguments: "
                                   "--seconds (see gyrocopter mission --help)")


# -- where outputs go ----------------------------------------------------------
def test_default_output_folder_pattern(tmp_path):
    when = 1767268800.0                                   # 2026-01-01T12:00:00Z
    root = str(tmp_path / "out")
    first = options.default_output_dir("mission", now=when, root=root)
    assert first == os.path.join(root, "mission-20260101T120000Z")
    os.makedirs(first)
    assert options.default_output_dir("mission", now=when, root=root) == first + "-2"


@pytest.mark.parametrize("name", ["../../../../x", "/etc/passwd", "..", "a/../../b", "", ".hidden"])
def test_names_from_user_data_stay_inside(tmp_path, name):
    safe = options.safe_name(name)
    assert safe and "/" not in safe and not safe.startswith(".")
    inside = os.path.realpath(os.path.join(tmp_path, safe))
    assert os.path.dirname(inside) == os.path.realpath(tmp_path)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("rec") / "rec")
    generate_recording(default_scenario(), out, duration_s=3.0)
    return out


def test_detect_writes_its_csv_beside_the_recording_by_default(recording):
    csv = os.path.join(recording, "detect", "pulses.csv")
    proc = run("detect", recording, "--quiet", "--json")
    assert proc.returncode == 0, proc.stderr
    with open(csv) as f:
        rows = f.read().splitlines()
    assert rows[0].startswith("tag,utc,time_s,") and len(rows) > 5
    # a second run refuses to overwrite it, naming the file and --force
    before = os.path.getmtime(csv)
    again = run("detect", recording, "--quiet")
    assert again.returncode == 2
    assert csv in again.stderr and "--force" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1
    assert os.path.getmtime(csv) == before


def test_simulate_defaults_to_out_command_utc_and_its_bar_counts_samples(tmp_path):
    proc = run("simulate", "--duration", "3", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    made = os.listdir(tmp_path / "out")
    assert len(made) == 1 and re.fullmatch(r"simulate-\d{8}T\d{6}Z", made[0]), made
    assert os.path.isfile(tmp_path / "out" / made[0] / "recording.sigmf-meta")
    # the progress bar counts the recording's samples from the start (3 s x 250 kS/s)
    assert "/1.00" not in proc.stderr
    assert "750k/750k" in proc.stderr.replace("\r", "\n")


def test_quiet_prints_no_progress(tmp_path):
    proc = run("simulate", "-o", str(tmp_path / "rec"), "--duration", "2", "--quiet")
    assert proc.returncode == 0 and proc.stderr == ""
