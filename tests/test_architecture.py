"""The package boundaries of docs/architecture.md, read from the source.

Every module's imports are read with ``ast`` (also the ones inside
functions, which run later but run all the same) and followed through the
package, so a boundary cannot be crossed by way of another module:

* the algorithm packages (core, sim, estimation, planning, analysis)
  import no gnuradio, pmt or pymavlink, and reach none through another
  module, except pymavlink inside the MAVLink and recordings boundary
  (e.g. sim/ writes a simulated flight's tlog with recordings.tlog_io);
* only mavlink/, recordings/ and the ``*_block.py`` adapters import
  pymavlink themselves (the QA tests aside; tests/ is not scanned);
* core/ imports nothing else of the package (everything builds on it);
* only the QA tests import the fixtures of testing/ (benchmarks and tests/
  are outside the package);
* recordings/ and replay/ (a real flight's files) never reach sim/;
* no file of the repository cites the reference design document or a path
  outside the repository (docs/*.md and the paper are what to cite).

Pure source reading: no GNU Radio needed, nothing imported.
"""
from __future__ import annotations

import ast
import os
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "python" / "gyrocopter"
INSTALLED_NAME = "gnuradio.gyrocopter"
ALGORITHM_PACKAGES = ("core", "sim", "estimation", "planning", "analysis")
RADIO_MODULES = {"gnuradio", "pmt", "pymavlink"}
GNURADIO_MODULES = {"gnuradio", "pmt"}
MAVLINK_BOUNDARY = ("mavlink", "recordings")
FLIGHT_FILE_PACKAGES = ("recordings", "replay")
CITATION_DIRS = ("python", "lib", "include", "docs", "grc", "examples", "apps")
TEXT_SUFFIXES = {".py", ".cc", ".h", ".hpp", ".md", ".yml", ".yaml", ".grc", ".txt", ".in",
                 ".cmake", ".sh", ""}
# written in pieces so that this file does not match itself
FORBIDDEN_CITATIONS = ("DESIGN" + ".md", "/" + "work/", "../" + "shared", "/shared/" + "reference")


def _module_name(path):
    rel = path.relative_to(PACKAGE).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _modules():
    """{dotted name relative to the package ('' the package itself): source path}."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        if "bindings" in path.relative_to(PACKAGE).parts:
            continue
        out[_module_name(path)] = path
    return out


MODULES = _modules()


def _is_package(name):
    return MODULES[name].name == "__init__.py"


def _imports(name):
    """(internal module names, external top-level names) that module ``name``
    imports anywhere in its source, relative imports resolved."""
    tree = ast.parse(MODULES[name].read_text(), str(MODULES[name]))
    here = name.split(".") if name else []
    if not _is_package(name):
        here = here[:-1]
    internal, external = set(), set()

    def add_internal(dotted):
        parts = dotted.split(".") if dotted else []
        for i in range(1, len(parts) + 1):      # importing a.b.c runs a and a.b first
            if ".".join(parts[:i]) in MODULES:
                internal.add(".".join(parts[:i]))

    def own(dotted):
        """'gnuradio.gyrocopter.x.y' -> 'x.y' ('' the package), else None."""
        if dotted == INSTALLED_NAME:
            return ""
        if dotted.startswith(INSTALLED_NAME + "."):
            return dotted[len(INSTALLED_NAME) + 1:]
        return None

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                external.add(alias.name.split(".")[0])   # gnuradio.gyrocopter runs GNU Radio's
                if own(alias.name) is not None:
                    add_internal(own(alias.name))
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                mod = node.module or ""
                external.add(mod.split(".")[0])
                base = own(mod)
                if base is None:
                    continue
            else:
                up = here[:len(here) - (node.level - 1)] if node.level > 1 else here
                base = ".".join(up + ([node.module] if node.module else []))
            add_internal(base)
            for alias in node.names:
                sub = f"{base}.{alias.name}" if base else alias.name
                if sub in MODULES:
                    add_internal(sub)
                elif not base and f"{alias.name}_block" in MODULES:
                    add_internal(f"{alias.name}_block")   # the package's lazy block names
    internal.discard(name)
    # the package root: its compiled blocks are optional (it imports without
    # them from a source tree) and its Python blocks load only on use
    internal.discard("")
    return internal, external


IMPORTS = {name: _imports(name) for name in MODULES}


def _reach(name):
    """{module reached from ``name``: the chain of imports that reaches it}."""
    chains = {name: [name]}
    todo = [name]
    while todo:
        m = todo.pop()
        for dep in sorted(IMPORTS[m][0]):
            if dep not in chains:
                chains[dep] = chains[m] + [dep]
                todo.append(dep)
    return chains


def _package(name):
    return name.split(".")[0] if name else ""


def _fmt(chain):
    return " -> ".join(c or "gyrocopter" for c in chain)


def test_the_scan_sees_the_package():
    # guards against a test that passes because it read nothing
    assert {"core.frames", "estimation.tracker", "replay.session", "mavlink_commander_block"} \
        <= set(MODULES)
    internal, external = IMPORTS["replay.session"]
    assert "recordings.recording" in internal and "numpy" in external


@pytest.mark.parametrize("package", ALGORITHM_PACKAGES)
def test_algorithm_packages_reach_no_radio_or_mavlink(package):
    bad = []
    for name in sorted(MODULES):
        if _package(name) != package:
            continue
        for reached, chain in _reach(name).items():
            forbidden = (GNURADIO_MODULES if _package(reached) in MAVLINK_BOUNDARY
                         else RADIO_MODULES)
            hit = IMPORTS[reached][1] & forbidden
            if hit:
                bad.append(f"{_fmt(chain)} imports {', '.join(sorted(hit))}")
    assert not bad, "\n".join(sorted(set(bad)))


def test_core_builds_on_nothing_else_of_the_package():
    bad = [f"{name} imports {dep}" for name in sorted(MODULES) if _package(name) == "core"
           for dep in sorted(IMPORTS[name][0]) if _package(dep) != "core"]
    assert not bad, "\n".join(bad)


def test_the_product_does_not_import_the_test_fixtures():
    bad = [f"{name} imports {dep}" for name in sorted(MODULES)
           if _package(name) != "testing" and not name.split(".")[-1].startswith("qa_")
           for dep in sorted(IMPORTS[name][0]) if _package(dep) == "testing"]
    assert not bad, "\n".join(bad)


def _script_imports(path):
    tree = ast.parse(path.read_text(), str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_only_the_mavlink_and_recordings_boundary_imports_pymavlink():
    bad = []
    for name, path in sorted(MODULES.items()):
        leaf = name.split(".")[-1]
        if _package(name) in MAVLINK_BOUNDARY or leaf.endswith("_block") or leaf.startswith("qa_"):
            continue
        if "pymavlink" in IMPORTS[name][1]:
            bad.append(str(path.relative_to(REPO)))
    for path in sorted((REPO / "examples").glob("*.py")) + sorted((REPO / "apps").glob("*")):
        if path.is_file() and (path.suffix == ".py" or path.read_text(errors="replace").startswith(
                "#!/usr/bin/env python")) and "pymavlink" in _script_imports(path):
            bad.append(str(path.relative_to(REPO)))
    assert not bad, "import pymavlink outside mavlink/, recordings/, *_block.py: " + ", ".join(bad)


@pytest.mark.parametrize("package", FLIGHT_FILE_PACKAGES)
def test_flight_files_and_replay_do_not_reach_the_simulator(package):
    bad = []
    for name in sorted(MODULES):
        if _package(name) != package:
            continue
        for reached, chain in _reach(name).items():
            if _package(reached) == "sim":
                bad.append(_fmt(chain))
    assert not bad, "\n".join(sorted(set(bad)))


def _text_files():
    for top in CITATION_DIRS:
        for root, dirs, files in os.walk(REPO / top):
            dirs[:] = [d for d in dirs if d not in ("__pycache__", ".git")]
            for f in files:
                path = Path(root) / f
                if path.suffix in TEXT_SUFFIXES or f == "CMakeLists.txt":
                    yield path


def test_no_citation_of_files_outside_the_repository():
    bad = []
    pattern = re.compile("|".join(re.escape(s) for s in FORBIDDEN_CITATIONS))
    n_files = 0
    for path in _text_files():
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        n_files += 1
        for lineno, line in enumerate(text.splitlines(), 1):
            if pattern.search(line):
                bad.append(f"{path.relative_to(REPO)}:{lineno}: {line.strip()[:100]}")
    assert n_files > 50
    assert not bad, "cite docs/*.md or the paper instead:\n" + "\n".join(bad)
