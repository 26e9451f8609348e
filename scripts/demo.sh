#!/usr/bin/env bash
# The demo: sets up (or updates) .venv, then runs the smallest real thing the project
# has so far, the closed-loop verification of the gait core (10 segments, 20 legs,
# operator commands forward, left, right).  Extra arguments are passed on to it.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$ROOT/scripts/setup.sh"
cd "$ROOT"
exec "$ROOT/.venv/bin/python" -m fcp_gait_ros.verify \
  --ticks 20000 --segments 10 --commands forward,left,right "$@"
