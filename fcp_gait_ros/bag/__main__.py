import sys

from fcp_gait_ros.bag.cli import main

sys.exit(main())
