"""``python -m fcp_gait_ros.report`` = ``fcp-report``."""
import sys

from fcp_gait_ros.report.cli import main

sys.exit(main())
