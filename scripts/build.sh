#!/usr/bin/env bash
# Configure (once), build and install the module into ./install.
# Serialised with flock so parallel callers never share a half-built tree.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
mkdir -p "$ROOT/build"
exec 9>"$ROOT/build/.lock"
flock 9
if [ ! -f "$ROOT/build/CMakeCache.txt" ]; then
  cmake -S "$ROOT" -B "$ROOT/build" -DCMAKE_BUILD_TYPE=Release \
        -DCMAKE_INSTALL_PREFIX="$ROOT/install" \
        -DPYTHON_EXECUTABLE=/usr/bin/python3 -DGYROCOPTER_RUNTIME_PYTHON="$ROOT/.venv/bin/python" -DENABLE_DOXYGEN=OFF >"$ROOT/build/cmake.log" 2>&1 \
    || { cat "$ROOT/build/cmake.log"; exit 1; }
fi
cmake --build "$ROOT/build" -j"$(nproc)" 2>&1 | grep -E "error|warning: unused|Error" || true
test "${PIPESTATUS[0]}" -eq 0
cmake --install "$ROOT/build" >/dev/null
