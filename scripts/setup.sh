#!/usr/bin/env bash
# Idempotent setup for gr-gyrocopter on Debian 12:
#   1. Debian packages (GNU Radio 3.10, build tools, numpy/scipy/zmq/yaml/...)
#   2. a venv with --system-site-packages for what Debian lacks (pymavlink,
#      sigmf), with numpy/scipy pinned to Debian's so pip never replaces them
#   3. CMake build of the module, installed into ./install (no system install)
# A second run only rebuilds what changed.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

APT_PACKAGES=(
  gnuradio gnuradio-dev cmake g++ make pkg-config git
  pybind11-dev python3-pybind11 python3-pygccxml
  libspdlog-dev libfmt-dev libgmp-dev
  python3-numpy python3-scipy python3-zmq python3-yaml python3-matplotlib
  python3-tqdm python3-venv python3-pytest python3-pytest-timeout
  python3-dask python3-distributed
  # gnuradio-companion's GUI (GTK introspection data; --no-install-recommends
  # leaves it out) and the QT GUI flowgraphs
  gir1.2-gtk-3.0 gir1.2-pango-1.0 python3-gi python3-gi-cairo python3-pyqt5
  # site terrain from GeoTIFF DEMs (core/terrain.py)
  python3-rasterio
  # the tests check the GeoJSON exports' geometries with it (tests/test_exports.py)
  python3-geojson
  # tests of the GUIs under a virtual display, and of the web map in a
  # headless browser; the map's Leaflet is served offline from Debian's copy
  xvfb xauth x11-utils imagemagick chromium chromium-driver python3-selenium libjs-leaflet
  # what MAVProxy's router needs from Debian (MAVProxy itself: requirements-mavproxy.txt)
  python3-serial python3-defusedxml
  # the pulse detector units' C++ tests (lib/qa_*.cc, Boost.Test)
  libboost-test-dev
)

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "[setup] installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# venv on Debian's python (the only python that imports Debian's gnuradio)
VENV="$ROOT/.venv"
if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating venv $VENV (system site packages)"
  /usr/bin/python3 -m venv --system-site-packages "$VENV"
fi
REQ_STAMP="$VENV/.requirements.sha"
REQ_HASH="$(cat requirements-venv.txt requirements-mavproxy.txt | sha1sum | cut -d' ' -f1)"
if [ ! -f "$REQ_STAMP" ] || [ "$(cat "$REQ_STAMP")" != "$REQ_HASH" ]; then
  echo "[setup] pip install into venv (numpy/scipy pinned to Debian's)"
  CONSTRAINTS="$VENV/constraints.txt"
  /usr/bin/python3 - > "$CONSTRAINTS" <<'PY'
import numpy, scipy
print(f"numpy=={numpy.__version__}")
print(f"scipy=={scipy.__version__}")
PY
  "$VENV/bin/pip" install -q --disable-pip-version-check -c "$CONSTRAINTS" -r requirements-venv.txt
  # MAVProxy without its GUI/3-D requirements (see requirements-mavproxy.txt)
  "$VENV/bin/pip" install -q --disable-pip-version-check --no-deps -r requirements-mavproxy.txt
  echo "$REQ_HASH" > "$REQ_STAMP"
fi

# build + install into ./install
bash "$ROOT/scripts/build.sh"
