"""``python -m fcp_gait_ros.campaign`` = ``fcp-campaign``."""
import sys

from fcp_gait_ros.campaign.cli import main

if __name__ == "__main__":    # the pool's spawned workers import this module as __mp_main__
    sys.exit(main())
