"""The ROS 2 shells around the pure core: one node per leg, the operator, the lockstep
simulator, teleop and the graph check (docs/graph.md).

Everything here imports rclpy; the core modules (fcp_gait_ros/core/) never do.
"""
