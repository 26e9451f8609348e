"""fcp_gait_ros: an ament_python package (package.xml), installable with pip or colcon.

scripts/setup.sh installs it in editable mode into .venv; in a ROS 2 workspace colcon
builds it next to msg_defs/ (docs/workspace.md).
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "fcp_gait_ros"

# Console scripts: every program the project ships, one "name = module:function" line each.
# Later issues add theirs here (fcp-launch, fcp-teleop, fcp-graph-check, fcp-bag,
# fcp-report, fcp-bench); test/test_package.py imports every target.
CONSOLE_SCRIPTS = [
    "fcp-verify = fcp_gait_ros.harness.verify:main",
    # the node graph (docs/graph.md)
    "fcp-launch = fcp_gait_ros.launch.cli:main",
    "fcp-leg = fcp_gait_ros.ros.leg_node:main",
    "fcp-operator = fcp_gait_ros.ros.operator_node:main",
    "fcp-sim = fcp_gait_ros.ros.sim_node:main",
    "fcp-teleop = fcp_gait_ros.ros.teleop:main",
    "fcp-graph-check = fcp_gait_ros.ros.graph_check:main",
    # the benchmark (docs/performance.md)
    "fcp-bench = fcp_gait_ros.bench.cli:main",
    # bags (docs/bags.md) and the figures of a run folder or bag (fcp_gait_ros/report)
    "fcp-bag = fcp_gait_ros.bag.cli:main",
    "fcp-report = fcp_gait_ros.report.cli:main",
    # perturbed ensembles and their success rates (docs/campaigns.md)
    "fcp-campaign = fcp_gait_ros.campaign.cli:main",
]

# Pip names of the Python libraries package.xml lists as rosdep keys (test/test_package.py
# compares the two).  The ROS 2 packages themselves (rclpy, the message packages) are not
# listed: a ROS install provides them; in .venv they come from requirements.txt.
INSTALL_REQUIRES = [
    "numpy",
    "pyyaml",
    "pydantic",
    "pybullet",
    "mcap",
    "mcap-ros2-support",
    "rosbags",
    "matplotlib",
    "psutil",
    "tqdm",
    "setproctitle",
]

# Optional extras: `pip install .[cluster]` for `fcp-campaign --scheduler` (Dask distributed;
# pinned in requirements-cluster.txt, which scripts/setup.sh installs into .venv for the tests).
EXTRAS_REQUIRE = {"cluster": ["distributed"]}

setup(
    name=PACKAGE,
    version="0.1.0",
    description="Follow-the-Contact-Point gait control of a 20-legged centipede robot "
                "as a ROS 2 node graph, simulated in PyBullet",
    license="Apache-2.0",
    maintainer="fcp_gait_ros maintainers",
    maintainer_email="maintainers@fcp-gait.example.org",
    python_requires=">=3.10",
    packages=find_packages(exclude=["test", "test.*"]),
    include_package_data=False,
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        (f"share/{PACKAGE}/config/scenarios", sorted(glob("config/scenarios/*.yaml"))),
        (f"share/{PACKAGE}/config/families", sorted(glob("config/families/*.yaml"))),
    ],
    install_requires=INSTALL_REQUIRES,
    extras_require=EXTRAS_REQUIRE,
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
