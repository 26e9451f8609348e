"""The paper's logic, pure: importable without rclpy, pybullet or matplotlib.

Frames, kinematics, the control modes (section III), the automata (section IV), the
first legs' allocation (section V), the tick semantics shared by every layout, the
operator's logic, configuration and scenario schemas, and run metrics.  Nothing here
imports a project module outside ``fcp_gait_ros.core`` (test/test_layers.py).
"""
