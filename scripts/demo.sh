#!/usr/bin/env bash
# The demo: sets up (or updates) .venv, then runs the robot turning (forward, left,
# forward, right: Fig. 11) and climbing three 0.2 m steps (Fig. 12) with the whole node
# graph -- one process per leg node -- headless, records both runs as MCAP bags, writes
# the figures and prints the summary table.  Everything goes to runs/demo-<time>/.
# Options: --quick (shorter runs), --gui (PyBullet window), --layout single-process|direct.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$ROOT/scripts/setup.sh"
cd "$ROOT"
exec "$ROOT/.venv/bin/python" -m fcp_gait_ros.launch.demo "$@"
