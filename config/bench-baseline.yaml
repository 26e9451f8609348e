# The settings fcp-bench compares against (its --baseline-params default): what the
# simulator was before the changes measured in docs/performance.md, restored by its named,
# selectable settings -- the robot as one PyBullet multibody.
/**:
  ros__parameters:
    sim:
      structure: chain
