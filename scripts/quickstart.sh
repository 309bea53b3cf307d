#!/usr/bin/env bash
# Set up (idempotent) and run the main job on the bundled default scenario.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
. "$ROOT/scripts/env.sh"
exec gyrocopter demo "$@"
