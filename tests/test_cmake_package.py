"""The installed library links the way other out-of-tree modules do: a tiny
dependent CMake project finds it after the usual
``find_package(Gnuradio COMPONENTS runtime)``, builds against its public
header and runs a pulse_detector it made (docs/grc.md, "C++ users").
"""
import os
import shutil
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PREFIX = os.path.join(ROOT, "install")

CMAKELISTS = """
cmake_minimum_required(VERSION 3.8)
project(gyrocopter_dependent CXX)
find_package(Gnuradio "3.10" REQUIRED COMPONENTS runtime)
find_package(gnuradio-gyrocopter REQUIRED)
add_executable(dependent main.cc)
target_link_libraries(dependent gnuradio::gnuradio-gyrocopter)
"""

MAIN_CC = """
#include <gnuradio/gyrocopter/pulse_detector.h>
#include <iostream>
int main()
{
    auto det = gr::gyrocopter::pulse_detector::make(250e3, 150.0e6, {150.05e6});
    std::cout << "decimation " << det->decimation() << " rate " << det->channel_rate() << std::endl;
    return det->decimation() > 0 ? 0 : 1;
}
"""


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_dependent_project_finds_links_and_runs(tmp_path):
    (tmp_path / "CMakeLists.txt").write_text(CMAKELISTS)
    (tmp_path / "main.cc").write_text(MAIN_CC)
    build = tmp_path / "build"
    cfg = subprocess.run(["cmake", "-S", str(tmp_path), "-B", str(build),
                          f"-DCMAKE_PREFIX_PATH={PREFIX}", "-DCMAKE_BUILD_TYPE=Release"],
                         capture_output=True, text=True, timeout=300)
    assert cfg.returncode == 0, cfg.stdout + cfg.stderr
    bld = subprocess.run(["cmake", "--build", str(build)], capture_output=True, text=True, timeout=600)
    assert bld.returncode == 0, bld.stdout + bld.stderr
    env = dict(os.environ)
    libdirs = [os.path.join(PREFIX, d) for d in ("lib", "lib/x86_64-linux-gnu")]
    env["LD_LIBRARY_PATH"] = ":".join(libdirs + [env.get("LD_LIBRARY_PATH", "")])
    run = subprocess.run([str(build / "dependent")], capture_output=True, text=True, env=env, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "decimation" in run.stdout
