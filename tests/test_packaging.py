"""Packaging: the module's licence and the antenna tables' MIT notice, the
version in the package and on the command line, and the exports' layer name."""
import os
import subprocess
import sys

import gnuradio.gyrocopter as gyro
from gnuradio.gyrocopter.cli.mission import kml_layer_name
from gnuradio.gyrocopter.core import version

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def read(*parts):
    with open(os.path.join(*parts)) as f:
        return f.read()


def test_license_is_the_gpl3_the_sources_name():
    text = read(ROOT, "LICENSE")
    assert "GNU GENERAL PUBLIC LICENSE" in text and "Version 3, 29 June 2007" in text
    assert "SPDX-License-Identifier: GPL-3.0-or-later" in read(ROOT, "python", "gyrocopter",
                                                               "__init__.py")


def test_antenna_tables_carry_the_mit_permission_notice():
    pkg = os.path.dirname(os.path.abspath(gyro.__file__))   # the installed package
    text = read(pkg, "data", "antenna", "README.md")
    assert "Copyright (c) 2023 Fei Chen" in text
    assert "Permission is hereby granted, free of charge" in text
    assert "The above copyright notice and this permission notice shall be included" in text


def test_manifest_and_examples_readme_describe_this_module():
    manifest = read(ROOT, "MANIFEST.md")
    assert "Author Name" not in manifest and "Short description" not in manifest
    assert "license: GPL-3.0-or-later" in manifest
    examples = read(ROOT, "examples", "README")
    assert "good practice" not in examples
    for name in os.listdir(os.path.join(ROOT, "examples")):
        if name.endswith((".grc", ".py")):
            assert name in examples, f"examples/README does not mention {name}"


def test_version_is_exported_and_printed():
    assert gyro.__version__ == version.__version__
    proc = subprocess.run([sys.executable, "-m", "gnuradio.gyrocopter.cli.main", "--version"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"gyrocopter {version.__version__}"


def test_kml_layer_is_named_after_the_run_not_the_kind_twice():
    assert kml_layer_name("/x/out/demo-20260101T000000Z/mission") == \
        "gr-gyrocopter demo-20260101T000000Z"
    assert kml_layer_name("/x/out/mission-20260101T000000Z") == \
        "gr-gyrocopter mission-20260101T000000Z"
    assert "mission mission" not in kml_layer_name("out/demo-1/mission/")
