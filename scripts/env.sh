# Source this file (". scripts/env.sh") to use the module installed in
# ./install: gnuradio-companion, grcc, python and the `gyrocopter` command
# then see the GyroCopter blocks.
_GYRO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
_GYRO_PY="$(ls -d "$_GYRO_ROOT"/install/lib/python3*/*-packages 2>/dev/null | head -n1)"
_GYRO_VENV_SITE="$(ls -d "$_GYRO_ROOT"/.venv/lib/python3*/site-packages 2>/dev/null | head -n1)"
export PATH="$_GYRO_ROOT/install/bin:$_GYRO_ROOT/.venv/bin:$PATH"
export PYTHONPATH="$_GYRO_PY:$_GYRO_VENV_SITE${PYTHONPATH:+:$PYTHONPATH}"
export LD_LIBRARY_PATH="$_GYRO_ROOT/install/lib:$_GYRO_ROOT/install/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export GRC_BLOCKS_PATH="$_GYRO_ROOT/install/share/gnuradio/grc/blocks${GRC_BLOCKS_PATH:+:$GRC_BLOCKS_PATH}"
export MAVLINK20=1
export MAVLINK_DIALECT="${MAVLINK_DIALECT:-common}"
export GYROCOPTER_ROOT="$_GYRO_ROOT"
# GYRO_DEV=1: import the pure-Python parts straight from the source tree
# (python/gyrocopter), ahead of the installed copy; C++ blocks still need a build.
if [ "${GYRO_DEV:-0}" = "1" ]; then
  mkdir -p "$_GYRO_ROOT/build/devpy/gnuradio"
  ln -sfn "$_GYRO_ROOT/python/gyrocopter" "$_GYRO_ROOT/build/devpy/gnuradio/gyrocopter"
  export PYTHONPATH="$_GYRO_ROOT/build/devpy:$PYTHONPATH"
fi
