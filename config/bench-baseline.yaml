# The settings fcp-bench compares against (its --baseline-params default): what the
# simulator and the lockstep were before the changes measured in docs/performance.md,
# restored by their named, selectable settings -- the robot as one PyBullet multibody,
# every neighbour message published after every tick, each on its own topic (98 messages
# per tick at N = 10), and the tips' force read after the tick's last physics step only.
/**:
  ros__parameters:
    sim:
      structure: chain
      lockstep_messages: every_tick
      fore_position: topic
      contact_sensing: last_step
