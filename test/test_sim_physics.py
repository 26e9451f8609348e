"""Simulation: PD stance on flat ground, contact forces, probes, determinism, torque limits."""
from __future__ import annotations

import numpy as np
import pybullet as pb  # a hard dependency: a broken install fails here instead of skipping
import pytest

from fcp_gait_ros.core import kinematics, modes  # noqa: E402
from fcp_gait_ros.core.allocation import probe_points  # noqa: E402
from fcp_gait_ros.core.config import load_config  # noqa: E402
from fcp_gait_ros.core.frames import (
    Side,  # noqa: E402
    backward_sign,  # noqa: E402
)
from fcp_gait_ros.core.messages import LegCommand  # noqa: E402
from fcp_gait_ros.core.pose import quat_to_matrix  # noqa: E402
from fcp_gait_ros.core.scenario import parse_scenario  # noqa: E402
from fcp_gait_ros.sim.physics import Simulation  # noqa: E402
from fcp_gait_ros.sim.terrain import height_at, heightfield_grid  # noqa: E402

VELOCITY_CAP = 100.0   # PyBullet's default maxJointVelocity [rad/s]


def _scenario(terrain, duration=10.0):
    return parse_scenario({"name": "t", "duration_s": duration, "terrain": terrain,
                           "commands": [{"t": 0.0, "command": "forward"}]})


@pytest.fixture(scope="module")
def cfg():
    return load_config()


def test_pd_holds_the_standing_pose_for_5_s(cfg):
    """Commands = IK of the initial tip: 5 s on flat ground, no drift, forces = weight."""
    sim = Simulation(cfg)
    try:
        start = sim.trunk_poses()
        cmds = sim.standing_commands()
        geom = kinematics.LegGeometry.from_robot(cfg.robot)
        for cmd in cmds:   # the commands really are the IK of modes.initial_tip
            ik = kinematics.inverse(geom, modes.initial_tip(cfg.gait), cmd.side).angles
            assert np.allclose(cmd.desired_joint_angles, ik)
        max_speed = 0.0
        ticks = int(round(5.0 / cfg.sim.control_dt_s))
        for k in range(ticks):
            sim.apply_commands(sim.standing_commands())
            sim.step_tick()
            if k % 10 == 0:
                max_speed = max(max_speed, sim.max_joint_speed())
        assert sim.time_s == pytest.approx(5.0)
        assert sim.physics_steps == ticks * cfg.sim.physics_steps_per_tick
        assert sim.is_finite()
        end = sim.trunk_poses()
        drift = np.linalg.norm(end[:, :3] - start[:, :3], axis=1)
        assert drift.max() < 0.01, drift
        assert max_speed < 0.5 * VELOCITY_CAP
        states = sim.leg_states()
        assert len(states) == 2 * cfg.robot.segments
        assert [(s.segment, s.side) for s in states[:4]] == [(1, Side.LEFT), (1, Side.RIGHT),
                                                             (2, Side.LEFT), (2, Side.RIGHT)]
        weight = sim.total_mass_kg * cfg.sim.gravity_mps2
        total = sum(s.normal_force for s in states)
        assert total == pytest.approx(weight, rel=0.05)
        assert all(s.contact for s in states)
        assert sim.body_ground_contacts() == [] and sim.rolled_over() == []
        for s in states:
            assert np.all(np.isfinite(s.joint_angles)) and np.all(np.isfinite(s.joint_velocities))
            assert np.allclose(s.tip_position, modes.initial_tip(cfg.gait), atol=0.01)
            assert s.tick == ticks
            assert np.isclose(np.linalg.norm(s.trunk_orientation), 1.0)
            if s.segment == 1:
                assert np.all(np.isfinite(s.probe_depths))
                assert np.allclose(s.probe_depths, s.trunk_position[2], atol=1e-3)   # flat ground z = 0
            else:
                assert np.all(np.isnan(s.probe_depths))
    finally:
        sim.close()


def _wiggle_commands(sim, k):
    """Every other leg lifted to P_up for 20 ticks, then put back: contacts change."""
    cfg = sim.cfg
    geom = kinematics.LegGeometry.from_robot(cfg.robot)
    out = []
    for cmd in sim.standing_commands():
        lift = ((cmd.segment + (cmd.side is Side.RIGHT)) % 2 == (k // 20) % 2)
        if lift:
            up = modes.midair_point(cfg.gait, cmd.side)
            cmd.desired_joint_angles = np.array(kinematics.inverse(geom, up, cmd.side).angles)
            cmd.mode = 1
        out.append(cmd)
    return out


def _run(sim, ticks):
    poses = []
    for k in range(ticks):
        sim.apply_commands(_wiggle_commands(sim, k))
        sim.step_tick()
        poses.append(sim.trunk_poses())
    return np.array(poses)


def test_two_identical_runs_are_bit_identical():
    cfg = load_config(overrides={"robot.segments": 3})
    a, b = Simulation(cfg), Simulation(cfg)
    try:
        pa, pb_ = _run(a, 120), _run(b, 120)
        assert pa.tobytes() == pb_.tobytes()
        assert a.state_digest() == b.state_digest()
        moved = np.abs(pa[-1] - pa[0]).max()
        assert moved > 1e-4          # the run did something
        a.reset()                     # reset() = a fresh simulation
        assert a.tick == 0
        assert _run(a, 120).tobytes() == pa.tobytes()
    finally:
        a.close()
        b.close()


def test_swinging_legs_stay_bounded_and_torques_saturate():
    cfg = load_config(overrides={"robot.segments": 3})
    sim = Simulation(cfg)
    try:
        limit = cfg.robot.motor_torque_limit_nm
        worst_speed, worst_torque = 0.0, 0.0
        for k in range(100):
            sim.apply_commands(_wiggle_commands(sim, k))
            for _ in range(cfg.sim.physics_steps_per_tick):
                sim.physics_step()
                js = pb.getJointStates(sim.robot.body, sim.robot.motor_joints, physicsClientId=sim.client)
                worst_torque = max(worst_torque, float(np.abs(sim.applied_torques()[:18]).max()))
                worst_speed = max(worst_speed, max(abs(s[1]) for s in js))
            sim.tick += 1
        assert worst_torque == pytest.approx(limit)      # the step commands saturate eq. (1)
        assert worst_speed < 0.9 * VELOCITY_CAP
        assert sim.is_finite() and sim.body_ground_contacts() == []
        lifted = [s for s in sim.leg_states() if (s.segment + (s.side is Side.RIGHT)) % 2 == (99 // 20) % 2]
        for s in lifted:
            assert not s.contact and s.normal_force == 0.0
            assert np.allclose(s.tip_position, modes.midair_point(cfg.gait, s.side), atol=0.03)
    finally:
        sim.close()


def test_apply_commands_validation_and_partial_update(cfg):
    sim = Simulation(load_config(overrides={"robot.segments": 3}))
    try:
        before = sim.desired_angles()
        q = np.array([0.1, 0.2, -0.5])
        sim.apply_commands([LegCommand(0, 2, Side.RIGHT, q, np.zeros(3), 1, False)])
        after = sim.desired_angles()
        assert np.array_equal(after[3], q)
        assert np.array_equal(np.delete(after, 3, axis=0), np.delete(before, 3, axis=0))
        sim.apply_commands([LegCommand(0, 1, 0, q, np.zeros(3), 1, False)])   # side as index
        assert np.array_equal(sim.desired_angles()[0], q)
        with pytest.raises(ValueError, match="finite"):
            sim.apply_commands([LegCommand(0, 1, Side.LEFT, np.array([np.nan, 0, 0]), np.zeros(3), 1, False)])
        with pytest.raises(ValueError, match="unknown leg"):
            sim.apply_commands([LegCommand(0, 4, Side.LEFT, q, np.zeros(3), 1, False)])
    finally:
        sim.close()


def test_a_commands_kd_is_the_damping_of_its_legs_motors_and_nan_is_gait_kd():
    """LegCommand.kd: eq. (1)'s K_d on that leg's three motors from then on (a leg at rest
    asks for gait.kd_at_rest); NaN restores gait.kd; the other legs keep theirs."""
    cfg = load_config(overrides={"robot.segments": 3})
    sim = Simulation(cfg)
    try:
        desired = sim.desired_angles()
        sim.apply_commands([LegCommand(0, 2, Side.RIGHT, desired[3], np.zeros(3), 4, False, kd=0.5)])
        for _ in range(20):                            # let the legs move: velocities not 0
            sim.physics_step()
        expected_kd = np.full(sim.desired_angles().size, cfg.gait.kd)
        expected_kd[9:12] = 0.5
        for kd in (expected_kd, None):
            if kd is None:
                sim.apply_commands([LegCommand(1, 2, Side.RIGHT, desired[3], np.zeros(3), 4, False)])
                kd = np.full(expected_kd.size, cfg.gait.kd)
            q, v = sim.joint_states()
            nm = kd.size
            assert np.abs(v[9:12]).max() > 1e-4
            tau = modes.pd_torque(cfg.gait.kp, kd, sim.desired_angles().ravel(), q[:nm], v[:nm],
                                  cfg.robot.motor_torque_limit_nm)
            sim.physics_step()
            assert np.array_equal(sim.applied_torques()[:nm], tau)
    finally:
        sim.close()


def test_probe_depths_see_a_box_and_not_the_robot():
    cfg = load_config(overrides={"robot.segments": 3})
    # Probe points lie X_fr, X_fr + s and X_fr + 2s ahead of the first legs' origins,
    # y = +-(W + Y): a box from X_fr - 0.1 to X_fr + 2s + 0.1 is under all three.
    x_fr = cfg.gait.allocation.front_x_m
    s = cfg.gait.allocation.probe_spacing_m
    scen = _scenario({"type": "box", "size_m": [2 * s + 0.2, 2.0, 0.1], "position_m": [x_fr + s, 0.0]})
    sim = Simulation(cfg, scen)
    try:
        states = sim.leg_states()
        h = states[0].trunk_position[2]
        for s in states[:2]:
            assert np.allclose(s.probe_depths, h - 0.1, atol=1e-6)
        # A first-leg tip held right under the probe does not hide the terrain.
        geom = kinematics.LegGeometry.from_robot(cfg.robot)
        x, y = probe_points(cfg, Side.LEFT)[0]
        q = kinematics.inverse(geom, (x, y, 0.0), Side.LEFT).angles
        leg = sim.robot.legs[0]
        for j, a in zip(leg.motors, q):
            pb.resetJointState(sim.robot.body, j, a, 0.0, physicsClientId=sim.client)
        assert sim.leg_states()[0].probe_depths[0] == pytest.approx(h - 0.1, abs=1e-6)
    finally:
        sim.close()


def test_probe_depths_on_a_heightfield_and_stairs():
    cfg = load_config(overrides={"robot.segments": 3})
    terrain = {"type": "heightfield", "amplitude_m": 0.05, "seed": 3, "start_x_m": 0.2,
               "size_m": [3.0, 2.0], "resolution_m": 0.05, "feature_m": 0.2}
    sim = Simulation(cfg, _scenario(terrain))
    try:
        grid = heightfield_grid(sim.terrain)
        assert np.abs(grid.z).max() <= 0.05 + 1e-12 and np.abs(grid.z).max() > 0.02
        assert np.array_equal(grid.z, heightfield_grid(sim.terrain).z)   # seeded
        frames = sim.leg_frames()[:2]
        depths = sim.probe_depths(frames)
        for k, side in enumerate(Side):
            origin, rot = frames[k]
            for m, (x, y) in enumerate(probe_points(cfg, side)):
                world = origin + rot @ np.array([x, y, 0.0])
                expected = origin[2] - height_at(sim.terrain, world[0], world[1], grid)
                # triangles vs bilinear interpolation inside a 5 cm cell
                assert depths[k, m] == pytest.approx(expected, abs=0.01)
        other = heightfield_grid(parse_scenario({"name": "t", "duration_s": 1.0, "terrain": dict(terrain, seed=4),
                                                 "commands": []}).terrain)
        assert not np.array_equal(other.z, grid.z)
    finally:
        sim.close()
    # Every probe point (X_fr ahead and two beyond) on the first tread.
    nearest = min(-backward_sign(side) * x for side in Side for x, _ in probe_points(cfg, side))
    stairs = _scenario({"type": "stairs", "start_x_m": nearest - 0.1, "steps": 3, "rise_m": 0.2, "run_m": 1.0})
    sim = Simulation(cfg, stairs)
    try:
        s = sim.leg_states()[0]
        assert np.allclose(s.probe_depths, s.trunk_position[2] - 0.2, atol=1e-6)
    finally:
        sim.close()


def test_body_contact_is_reported():
    cfg = load_config(overrides={"robot.segments": 3})
    sim = Simulation(cfg)
    try:
        # Fold every leg up: the robot drops onto its trunks.
        cmds = sim.standing_commands()
        for cmd in cmds:
            cmd.desired_joint_angles = np.array([0.0, 1.2, -0.3])
        for _ in range(60):
            sim.apply_commands(cmds)
            sim.step_tick()
        names = sim.body_ground_contacts()
        assert any(n.startswith("trunk_") for n in names), names
        assert sim.is_finite()
    finally:
        sim.close()


def test_a_body_on_folded_legs_has_fallen_and_a_trunk_leaning_on_one_edge_has_not(monkeypatch):
    """The fall check: a trunk lying on the terrain (touching it along its length) for
    FALL_CONTACT_S has fallen; one touching it along one line across it (its nose on a
    tread, its belly on a box's edge) leans, is not fallen, and counts as ``trunk_leaning_s``."""
    from fcp_gait_ros.sim.falls import FALL_CONTACT_S
    from fcp_gait_ros.sim.run import FALL_CHECK_PERIOD_TICKS, SimulationRun
    cfg = load_config(overrides={"robot.segments": 3})
    run = SimulationRun(cfg, _scenario({"type": "flat"}), keep_history=False)
    try:
        cmds = run.sim.standing_commands()
        for cmd in cmds:
            cmd.desired_joint_angles = np.array([0.0, 1.2, -0.3])       # every leg folded up
        for _ in range(150):
            run.advance(cmds)
        assert run.fallen_reason is not None and "lay on the ground" in run.fallen_reason
        assert run.summary("direct", 1.0)["trunk_leaning_s"] == 0.0
    finally:
        run.close()
    checks = int(FALL_CONTACT_S / (FALL_CHECK_PERIOD_TICKS * cfg.sim.control_dt_s)) + 2
    depth, width = cfg.robot.trunk.depth_m, cfg.robot.trunk.width_m
    for along, fallen in (((0.5 * depth, 0.5 * depth), False),       # the front edge
                          ((0.5 * depth, -0.5 * depth), True),       # front and rear edges
                          ((0.05 * depth, -0.05 * depth), False)):   # one line across the belly
        run = SimulationRun(cfg, _scenario({"type": "flat"}), keep_history=False)
        try:
            pose = run.sim.trunk_poses()[0]
            R = quat_to_matrix(pose[3:])
            points = [tuple(pose[:3] + R @ np.array([x, y, 0.0])) for x in along for y in (-width / 2, width / 2)]
            monkeypatch.setattr(run.sim, "body_ground_contact_points", lambda p=points: {"trunk_1": p})
            for _ in range(checks):
                run._check_fall(run.sim.trunk_poses())
            assert (run.fallen_reason is not None) == fallen, (along, run.fallen_reason)
            leaning_s = run.summary("direct", 1.0)["trunk_leaning_s"]
            assert leaning_s == (0.0 if fallen else pytest.approx(checks * FALL_CHECK_PERIOD_TICKS
                                                                  * cfg.sim.control_dt_s))
        finally:
            run.close()


@pytest.mark.parametrize("sensing", ["last_step", "tick_mean"])
def test_the_legs_sense_the_last_steps_tip_force_or_the_ticks_mean(sensing):
    """sim.contact_sensing: LegState.normal_force (and contact) is the tip's force in the
    tick's last physics step, or the mean over the tick's physics steps."""
    cfg = load_config(overrides={"robot.segments": 3, "sim.contact_sensing": sensing})
    sim = Simulation(cfg)
    try:
        per_step = []
        step = sim.physics_step

        def recording_step():
            step()
            per_step.append(sim.tip_normal_forces())
        sim.physics_step = recording_step
        cmds = sim.standing_commands()
        for _ in range(30):
            del per_step[:]
            sim.apply_commands(cmds)
            sim.step_tick()
        want = per_step[-1] if sensing == "last_step" else np.mean(per_step, axis=0)
        assert len(per_step) == cfg.sim.physics_steps_per_tick
        states = sim.leg_states()
        forces = np.array([s.normal_force for s in states])
        assert forces == pytest.approx(want, rel=1e-12, abs=1e-9)
        assert [s.contact for s in states] == list(want > cfg.sim.contact_force_threshold_n)
        assert np.ptp(np.array(per_step), axis=0).max() > 0.0      # the force does change in a tick
    finally:
        sim.close()


def test_gui_without_display_falls_back_to_direct(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.warns(UserWarning, match="headless"):
        sim = Simulation(load_config(overrides={"robot.segments": 3}), gui=True)
    try:
        assert sim.gui is False
    finally:
        sim.close()


def _airborne_knee_step(cfg, steps=300):
    """Robot held in the air (no gravity), a 0.05 rad step on one knee: its velocity trace."""
    sim = Simulation(cfg)
    try:
        _, orn = pb.getBasePositionAndOrientation(sim.robot.body, physicsClientId=sim.client)
        pb.resetBasePositionAndOrientation(sim.robot.body, [0, 0, 2.0], orn, physicsClientId=sim.client)
        cmds = sim.standing_commands()
        cmds[0].desired_joint_angles = cmds[0].desired_joint_angles + np.array([0.0, 0.0, 0.05])
        sim.apply_commands(cmds)
        trace = []
        for _ in range(steps):
            sim.physics_step()
            trace.append(sim.joint_states()[1][2])
        return np.array(trace)
    finally:
        sim.close()


def test_explicit_pd_at_1ms_does_not_chatter_with_table_1_inertias():
    """A knee step of a leg in the air in the standing posture, at Table II's K_d = 10:
    stable; a lighter tibia chatters.  (Other postures are lighter still: see
    test_walking_legs_chatter_at_table_2_kd_and_not_at_7.)"""
    base = {"robot.segments": 3, "sim.gravity_mps2": 1e-9, "gait.kd": 10.0}
    v = _airborne_knee_step(load_config(overrides=base))
    assert np.abs(v[-100:]).max() < 1e-3                       # settled
    assert np.sum(np.sign(v[1:100]) != np.sign(v[:99])) <= 2   # no step-to-step sign flips
    # The mechanism (docs/simulation.md): a lighter tibia chatters at 1 ms ...
    light = dict(base, **{"robot.link3.mass_kg": 0.2})
    with pytest.warns(UserWarning, match="chatter"):
        v = _airborne_knee_step(load_config(overrides=light))
    assert np.abs(v[-100:]).max() > 1.0
    # ... and is stable again at 0.5 ms with eq. (1) recomputed every step.
    half = dict(light, **{"sim.physics_dt_s": 0.0005})
    v = _airborne_knee_step(load_config(overrides=half), steps=600)
    assert np.abs(v[-100:]).max() < 0.05


def _walking_chatter(overrides: dict, seconds: float = 3.0) -> np.ndarray:
    """Fraction of physics steps in which each motor (1, 2, 3; mean over the legs) flips
    the sign of a torque above half its limit from one step to the next, walking flat."""
    from fcp_gait_ros.core.scenario import load_scenario
    from fcp_gait_ros.sim.run import run_scenario
    cfg = load_config(overrides={"sim.perturbation.seed": 1, **overrides})
    half = 0.5 * cfg.robot.motor_torque_limit_nm
    motors = 6 * cfg.robot.segments
    count = {"steps": 0, "flips": np.zeros(motors), "last": None}

    def hook(run, loop):
        step = run.sim.physics_step

        def counted():
            step()
            tau = run.sim.applied_torques()[:motors]
            if count["last"] is not None:
                last = count["last"]
                count["flips"] += (np.sign(tau) != np.sign(last)) & (np.abs(tau) > half) & (np.abs(last) > half)
            count["last"] = tau
            count["steps"] += 1
        run.sim.physics_step = counted
    run_scenario(cfg, load_scenario("flat"), ticks=int(round(seconds / cfg.sim.control_dt_s)), keep_history=False,
                 hooks=[hook])
    return count["flips"].reshape(-1, 3).mean(axis=0) / count["steps"]


def test_walking_legs_chatter_at_table_2_kd_and_not_at_7():
    """Eq. (1) computed explicitly every 1 ms (docs/simulation.md, "Stability"): with
    Table II's K_d = 10, the shipped value, the femur-tibia mode of a leg in the air
    chatters -- the torques of motors 2 and 3 flip between the limits from step to step --
    in about a fifth of the steps of the first 3 s of a walk, and propels the body; with
    K_d = 7 (measured, not shipped: docs/paper-notes.md, "K_d") no motor does."""
    assert _walking_chatter({"gait.kd": 10.0})[1:].min() >= 0.05
    assert _walking_chatter({"gait.kd": 7.0}).max() <= 0.001


@pytest.mark.parametrize("name", ["flat", "turn", "stairs", "rough", "box"])
def test_shipped_scenarios_build_and_stand(name):
    from fcp_gait_ros.core.scenario import load_scenario
    cfg = load_config(overrides={"robot.segments": 3})
    sim = Simulation(cfg, load_scenario(name))
    try:
        start = sim.trunk_poses()
        for _ in range(50):
            sim.apply_commands(sim.standing_commands())
            sim.step_tick()
        assert sim.is_finite() and sim.body_ground_contacts() == []
        assert np.abs(sim.trunk_poses()[:, :3] - start[:, :3]).max() < 0.005
        states = sim.leg_states()
        assert all(s.contact for s in states)
        assert np.all(np.isfinite(states[0].probe_depths)) and np.all(np.isfinite(states[1].probe_depths))
    finally:
        sim.close()


def test_stairs_summary_counts_the_most_trunks_on_the_top_tread_during_the_run():
    """'All N trunks above the top tread within 120 s' (the stairs floor): the most at once and when
    all N first were, not only the count at the end (a body that walks on leaves the 4 m
    top tread again)."""
    from fcp_gait_ros.sim.run import SimulationRun
    cfg = load_config(overrides={"robot.segments": 3})
    stairs = {"type": "stairs", "start_x_m": 1.5, "steps": 3, "rise_m": 0.2, "run_m": 1.0, "top_run_m": 2.0}
    run = SimulationRun(cfg, _scenario(stairs), keep_history=False)
    try:
        top_x = 1.5 + 2 * 1.0 + 0.5                       # on the top tread (3.5 .. 5.5 m)
        on_top = np.array([[top_x + 0.4, 0.0, 0.8], [top_x, 0.0, 0.8], [top_x - 0.4, 0.0, 0.8]])
        run._track_goals(on_top[:2] - [0.0, 0.0, 0.5])    # below the tread's height: not on it
        assert run.most_on_top == 0
        run._track_goals(on_top)
        run._track_goals(on_top + [5.0, 0.0, 0.0])        # walked off the far end
        s = run.summary("direct", 1.0)
        assert s["segments_on_top"] == 3 and s["all_on_top_at_s"] == 0.0
        assert s["segments_on_top_end"] == 0                # the robot itself is still at the start
    finally:
        run.close()
    flat = SimulationRun(cfg, _scenario({"type": "flat"}), keep_history=False)
    try:
        s = flat.summary("direct", 1.0)
        assert s["segments_on_top"] is None and s["segments_on_top_end"] is None
    finally:
        flat.close()


DESCENDING = {"type": "stairs", "start_x_m": 1.5, "steps": 3, "rise_m": 0.15, "run_m": 0.8,
              "descending": True}


def test_descending_stairs_step_down_from_a_landing_the_robot_starts_on():
    from fcp_gait_ros.sim.terrain import STAIRS_LANDING_BEHIND_M, goal_x, start_height
    t = _scenario(DESCENDING).terrain
    assert start_height(t) == pytest.approx(0.45) and goal_x(t) == pytest.approx(1.5 + 2 * 0.8)
    heights = [height_at(t, x, 0.0) for x in (-STAIRS_LANDING_BEHIND_M + 0.1, 1.4, 1.6, 2.4, 3.2, 5.0)]
    assert heights == pytest.approx([0.45, 0.45, 0.30, 0.15, 0.0, 0.0])
    assert start_height(_scenario({**DESCENDING, "descending": False}).terrain) == 0.0
    cfg = load_config(overrides={"robot.segments": 3})
    sim = Simulation(cfg, _scenario(DESCENDING))
    try:
        for _ in range(50):
            sim.apply_commands(sim.standing_commands())
            sim.step_tick()
        assert sim.is_finite() and sim.body_ground_contacts() == []
        assert all(s.contact for s in sim.leg_states())
        flat = Simulation(cfg, _scenario({"type": "flat"}))
        try:
            lift = sim.trunk_poses()[:, 2] - flat.trunk_poses()[:, 2]
        finally:
            flat.close()
        assert lift == pytest.approx(np.full(3, 0.45), abs=0.01)      # standing on the landing
    finally:
        sim.close()


@pytest.mark.parametrize("terrain, goal", [
    ({"type": "box", "size_m": [0.6, 2.0, 0.15], "position_m": [2.25, 0.0]}, 2.55),
    (DESCENDING, 3.1),
])
def test_all_past_is_when_every_trunk_first_was_beyond_the_goal_line(terrain, goal):
    from fcp_gait_ros.sim.run import SimulationRun
    cfg = load_config(overrides={"robot.segments": 3})
    run = SimulationRun(cfg, _scenario(terrain), keep_history=False)
    try:
        line = np.array([[goal + 0.4, 0.0, 0.3], [goal + 0.05, 0.0, 0.3], [goal - 0.05, 0.0, 0.3]])
        run._track_goals(line)                              # the last trunk not yet past
        assert run.most_past == 2 and run.all_past_at_s is None
        run._track_goals(line + [0.1, 0.0, 0.0])
        s = run.summary("direct", 1.0)
        assert s["segments_past"] == 3 and s["all_past_at_s"] == 0.0
        assert s["segments_on_top"] is None                 # not an ascending staircase
    finally:
        run.close()


def test_a_run_ends_early_once_until_holds_and_says_when():
    from fcp_gait_ros.sim.run import run_scenario
    cfg = load_config(overrides={"robot.segments": 3})
    result = run_scenario(cfg, _scenario({"type": "flat"}), ticks=100, keep_history=False,
                          until=lambda run: run.tick >= 30)
    assert result.summary["ticks"] == 30 and result.summary["ended_early_at_s"] == 0.3
    assert "ended_early_at_s" not in run_scenario(cfg, _scenario({"type": "flat"}), ticks=10,
                                                  keep_history=False).summary


def test_compliant_tips_get_the_configured_contact_stiffness_and_sink_under_load(cfg):
    """robot.materials.tip_contact_*: PyBullet's soft contact on the tips only; a standing
    robot's tips sink into the ground, which a rigid contact does not let them do."""
    from fcp_gait_ros.core.config import replace_flat
    soft = replace_flat(cfg, {"robot.materials.tip_contact_stiffness_n_per_m": 10000.0,
                              "robot.materials.tip_contact_damping_ns_per_m": 400.0})
    rigid = replace_flat(cfg, {"robot.materials.tip_contact_stiffness_n_per_m": 0.0,
                               "robot.materials.tip_contact_damping_ns_per_m": 0.0})
    sinking = {}
    for name, c in (("rigid", rigid), ("soft", soft)):
        with Simulation(c) as sim:
            body, tip = sim.robot.body, sorted(sim.robot.tip_links)[0]
            info = pb.getDynamicsInfo(body, tip, physicsClientId=sim.client)
            trunk = pb.getDynamicsInfo(body, -1, physicsClientId=sim.client)
            if name == "soft":
                assert info[8] == pytest.approx(400.0) and info[9] == pytest.approx(10000.0)
                assert trunk[9] != pytest.approx(10000.0)          # the trunk keeps a rigid contact
            for _ in range(100):                                   # 1 s standing
                sim.apply_commands(sim.standing_commands())
                sim.step_tick()
            radius = c.robot.tip.radius_m
            sinking[name] = radius - float(np.min(sim.tip_world_positions()[:, 2]))
    assert sinking["rigid"] < 0.002
    assert 0.002 < sinking["soft"] < 0.006            # about 36 N per tip over 10 kN/m
