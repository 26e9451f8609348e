#!/usr/bin/env python3
"""fcp-launch without installing the console script: runs fcp_gait_ros.launch.cli.

    .venv/bin/python scripts/fcp_launch.py --scenario turn [--layout processes|single-process|direct] ...

Same options as ``fcp-launch --help`` (docs/graph.md).
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fcp_gait_ros.launch.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
