"""The simulator's speed-ups change nothing (docs/speed.md):

* ``Simulation.observed()`` returns what ``trunk_poses()`` / ``tip_world_positions()``
  read, and reads again once the world has stepped;
* the physics-only benchmark reports sane numbers.
"""
from __future__ import annotations

import numpy as np
import pytest

from fcp_gait_ros.core import kinematics, modes
from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.sim.physics import Simulation


def swing(sim: Simulation, ticks: int) -> None:
    """Half the legs between the stance pose and P_up every 0.2 s (contacts come and go)."""
    geom = kinematics.LegGeometry.from_robot(sim.cfg.robot)
    for k in range(ticks):
        cmds = sim.standing_commands()
        for c in cmds:
            if (c.segment + (c.side is Side.RIGHT)) % 2 == (k // 20) % 2:
                c.desired_joint_angles = np.array(
                    kinematics.inverse(geom, modes.midair_point(sim.cfg.gait, c.side), c.side).angles)
        sim.apply_commands(cmds)
        sim.step_tick()


@pytest.fixture(scope="module")
def sim():
    with Simulation(load_config(overrides={"robot.segments": 4})) as s:
        yield s


def test_observed_is_the_state_leg_states_read(sim):
    sim.leg_states()
    poses, tips = sim.observed()
    assert poses.tobytes() == sim.trunk_poses().tobytes()
    assert tips.tobytes() == sim.tip_world_positions().tobytes()
    sim.step_tick()
    poses2, tips2 = sim.observed()                  # stepped since: read again
    assert poses2.tobytes() == sim.trunk_poses().tobytes() and poses2.tobytes() != poses.tobytes()
    assert tips2.tobytes() == sim.tip_world_positions().tobytes()


def test_physics_only_benchmark():
    from fcp_gait_ros.bench.physics import measure
    r = measure(3, 0.2)
    assert r["ticks"] == 20 and r["segments"] == 3
    for part in ("physics", "physics_and_states"):
        assert r[part]["rtf"] > 0 and r[part]["cpu_ms_per_tick"] > 0 and r[part]["us_per_physics_step"] > 0


def test_the_physics_only_benchmark_times_one_part_when_asked():
    """``--only physics`` (fcp-bench's alternated pairs use that part only): the other
    part is not run."""
    from fcp_gait_ros.bench.physics import main, measure
    r = measure(3, 0.2, parts=("physics",))
    assert "physics_and_states" not in r and r["physics"]["cpu_ms_per_tick"] > 0
    with pytest.raises(SystemExit):
        main(["--segments", "3", "--seconds", "0.1", "--only", "nothing"])
