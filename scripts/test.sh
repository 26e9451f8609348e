#!/usr/bin/env bash
# Run the test suite: sets up (or updates) .venv first, then pytest over test/ with the
# venv's Python.  Extra arguments go to pytest, e.g. scripts/test.sh -k messages -x
# Exit code: pytest's; "no tests collected" (pytest's 5) counts as a failure too.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$ROOT/scripts/setup.sh"
cd "$ROOT"
set +e
"$ROOT/.venv/bin/python" -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "test: pytest collected no tests (exit 5): that is a failure" >&2
fi
exit "$rc"
