"""``fcp-launch``: the launcher of the graph and the ROS-free ``direct`` layout (docs/graph.md)."""
