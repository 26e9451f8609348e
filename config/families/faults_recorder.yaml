# The bag's loss bound (docs/graph.md, "Failure model"; docs/bags.md, "Loss bounds"):
# kill -9 of the recorder mid-run in the processes layout, flat ground, 30 s, recording
# (`fcp-launch --record RUN_DIR/run.mcap`).  The launcher restarts the recorder into
# run.1.mcap and, at the end of the run, recovers the cut bag into run.recovered.mcap and
# reads it with rosbags; the summary's recovered_bags[0].lost_s is the sim time between
# the kill's tick and the last message in the recovered bag (what the kill lost of what
# had been recorded).  Three kill times; each run is also run in direct (the recorder
# takes no part in the lockstep: the trajectory is direct's).
# Success: standing, the trajectory of direct, at most 1 s of messages lost (one chunk:
# 1 MiB or 1 s of recording, docs/bags.md).
# Cost: 3 runs x 30 s at RTF ~0.3 plus start-up, and 3 direct runs: about 7 min on 2 cores.
name: faults_recorder
description: Processes layout, flat 30 s, recording; kill -9 of the recorder at 7.3, 14.6 or 21.9 s; success = standing, the direct layout's trajectory, <= 1 s of the cut bag lost.
base: flat
duration_s: 30
layout: processes
record: true
compare_direct: true
params:
  sim.command_deadline_s: 10.0
  sim.neighbour_deadline_s: 10.0
grid:
  faults:
    - [{t: 7.3, fault: kill, node: recorder}]
    - [{t: 14.6, fault: kill, node: recorder}]
    - [{t: 21.9, fault: kill, node: recorder}]
repeats: 1
success:
  not_fallen: true
  equal_to_direct: true
  bag_lost_s_max: 1.0
metrics: [forward_m, "recovered_bags[0].lost_s", "recovered_bags[0].messages", "restarts[0].announced_after_s", rtf]
