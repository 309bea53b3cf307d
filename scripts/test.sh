#!/usr/bin/env bash
# Set up (idempotent) and run every test: GNU Radio QA tests (qa_*.py,
# registered with GR_ADD_TEST, run by ctest on the build tree) and the
# integration tests under tests/ (pytest on the installed module).
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh" || exit 1
# shellcheck disable=SC1091
. "$ROOT/scripts/env.sh"
cd "$ROOT/build"
echo "== ctest (GNU Radio QA tests) =="
ctest --output-on-failure -j2 --timeout 900
ctest_rc=$?
cd "$ROOT"
echo "== pytest (integration tests) =="
"$ROOT/.venv/bin/python" -m pytest -q -p no:cacheprovider --timeout=1200 tests "$@"
pytest_rc=$?
[ $pytest_rc -eq 5 ] && pytest_rc=0   # no tests collected is not a failure of the code
echo "ctest exit $ctest_rc, pytest exit $pytest_rc"
[ $ctest_rc -eq 0 ] && [ $pytest_rc -eq 0 ]
