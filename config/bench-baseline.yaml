# The settings fcp-bench compares against (its --baseline-params default): what the
# simulator and the lockstep were before the changes measured in docs/performance.md,
# restored by their named, selectable settings -- the robot as one PyBullet multibody and
# every neighbour message published after every tick (98 messages per tick at N = 10).
/**:
  ros__parameters:
    sim:
      structure: chain
      lockstep_messages: every_tick
