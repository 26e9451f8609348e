"""The idealised body: a kinematic plant for the automata and ``fcp-verify`` over it.

Uses ``fcp_gait_ros.core`` only (no physics engine, no ROS).
"""
