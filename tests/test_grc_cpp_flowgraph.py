"""A C++ GRC flowgraph using pulse_detector builds and runs (issue 14, "GRC
and C++ users"; docs/grc.md, "C++ users"): grcc generates C++ with
``output_language: cpp``, the block yaml's ``cpp_templates`` give the
include, the declaration, the make call and ``packages:`` (so the generated
CMakeLists.txt does ``find_package(gnuradio-gyrocopter)``), and the project
is configured and built against ./install like any dependent project.

The flowgraph keeps pulse_detector at its defaults (the samp_rate variable
of a new flowgraph is 32 kS/s; the default tags lie inside that band), reads
pulses of both default tags from a file and prints what it detects.
"""
import os
import re
import shutil
import subprocess

import numpy as np
import pytest
import yaml

from gnuradio.gyrocopter.testing import iq_pulses as synth

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PREFIX = os.path.join(ROOT, "install")
BLOCK_YML = os.path.join(ROOT, "grc", "gyrocopter_pulse_detector.block.yml")
FS = 32000.0  # GRC's samp_rate variable in a new flowgraph


def block_defaults():
    with open(BLOCK_YML) as f:
        block = yaml.safe_load(f)
    return {p["id"]: p.get("default") for p in block["parameters"]}


def grc_env():
    env = dict(os.environ)
    blocks = os.path.join(PREFIX, "share", "gnuradio", "grc", "blocks")
    env["GRC_BLOCKS_PATH"] = os.pathsep.join([blocks] + [p for p in env.get("GRC_BLOCKS_PATH", "").split(os.pathsep) if p])
    libdirs = [os.path.join(PREFIX, d) for d in ("lib", "lib/x86_64-linux-gnu")]
    env["LD_LIBRARY_PATH"] = ":".join(libdirs + [env.get("LD_LIBRARY_PATH", "")])
    return env


def flowgraph(data_path):
    def blk(name, key, params, x):
        return {"name": name, "id": key, "parameters": params,
                "states": {"coordinate": [x, 120], "rotation": 0, "state": "enabled"}}
    return {
        "options": {"parameters": {"id": "gyro_cpp_detect", "title": "pulse_detector in C++",
                                   "output_language": "cpp", "generate_options": "no_gui",
                                   "gen_cmake": "On", "gen_linking": "dynamic", "cmake_opt": "",
                                   "run_options": "run", "category": "[GRC Hier Blocks]"},
                    "states": {"coordinate": [8, 8], "rotation": 0, "state": "enabled"}},
        "blocks": [
            {"name": "samp_rate", "id": "variable", "parameters": {"value": "32000"},
             "states": {"coordinate": [200, 12], "rotation": 0, "state": "enabled"}},
            # the path as a double-quoted expression: GRC 3.10 writes a plain
            # file name in Python quotes ('...'), which C++ reads as a char
            blk("src", "blocks_file_source", {"file": '"' + data_path + '"', "type": "complex", "repeat": "False",
                                              "vlen": "1", "begin_tag": "pmt.PMT_NIL", "offset": "0",
                                              "length": "0"}, 8),
            # every parameter at the block yaml's default
            blk("det", "gyrocopter_pulse_detector", {}, 300),
            blk("dbg", "blocks_message_debug", {"en_uvec": "True"}, 600),
        ],
        "connections": [["src", "0", "det", "0"], ["det", "pulses", "dbg", "print"]],
        "metadata": {"file_format": 1},
    }


@pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("grcc") is None,
                    reason="cmake or grcc not installed")
def test_cpp_flowgraph_with_pulse_detector_builds_and_detects(tmp_path):
    defaults = block_defaults()
    cf = float(eval(defaults["center_freq"]))
    tags = [float(v) for v in eval(defaults["tag_freqs"])]
    # 2 tags x 4 pulses at 25 dB E/N0 (1 s period, no jitter): all detected
    rng = np.random.default_rng(14)
    amp = synth.amplitude_for_en0(25.0, 0.018, FS, noise_power=1e-4)
    x, truth = synth.pulse_train(FS, 4.6, [t - cf for t in tags], [amp], rng, noise_power=1e-4,
                                 first_time_s=0.5, jitter_s=0.0)
    data = tmp_path / "pulses.cf32"
    x.astype(np.complex64).tofile(data)
    grc = tmp_path / "gyro_cpp_detect.grc"
    grc.write_text(yaml.safe_dump(flowgraph(str(data))))

    env = grc_env()
    gen = subprocess.run(["grcc", "-o", str(tmp_path / "gen"), str(grc)], capture_output=True,
                         text=True, env=env, timeout=300)
    assert gen.returncode == 0, gen.stdout + gen.stderr
    src = tmp_path / "gen" / "gyro_cpp_detect"
    cmake_lists = (src / "CMakeLists.txt").read_text()
    assert "find_package(gnuradio-gyrocopter)" in cmake_lists   # cpp_templates: packages
    assert "gnuradio::gnuradio-gyrocopter" in cmake_lists       # cpp_templates: link
    build = tmp_path / "build"
    cfg = subprocess.run(["cmake", "-S", str(src), "-B", str(build), f"-DCMAKE_PREFIX_PATH={PREFIX}",
                          "-DCMAKE_BUILD_TYPE=Release"], capture_output=True, text=True, timeout=300)
    assert cfg.returncode == 0, cfg.stdout + cfg.stderr
    bld = subprocess.run(["cmake", "--build", str(build)], capture_output=True, text=True, timeout=900)
    assert bld.returncode == 0, bld.stdout + bld.stderr
    run = subprocess.run([str(build / "gyro_cpp_detect")], capture_output=True, text=True, env=env,
                         timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    # message_debug prints each pulse dict: "((tag . 0) (freq_hz . ...) ...)"
    found = [int(m) for m in re.findall(r"\(tag \. (\d+)\)", run.stdout)]
    assert sorted(found) == sorted(p.tag for p in truth), run.stdout + run.stderr
    assert len(truth) == 8
