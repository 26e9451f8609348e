"""The kinematic verification harness (docs/verification.md) and what it finds.

Part 1, the idealised body (fcp_gait_ros.harness.kinematic_plant) is what it claims to be:
its batch IK/FK equal fcp_gait_ros.core.kinematics; the trunks form a chain whose joint
angles are the phi_i of frames.fore_to_leg; stance tips below the friction cap stay
fixed in the world, a tip whose spring force would exceed mu m g / (stance legs) slides
until it pulls with exactly that force; swing tips reach their targets and touch down
where their path meets the ground; the body moves as the stance legs push it (straight
for equal leads, turning left when the right legs lead more, as V.B says).

Part 2, the automata on that body (fcp_gait_ros.harness.verify.run_verification), shipped
configuration, N = 3, 5, 10, 20: every leg steps, no deadlock, zero coupled-swing
violations, relay error below the tip radius, and a left command turns left, a right
command right.  With feet that hold any force (``friction=False``, the body model before
the friction cap) the shipped gait jams in its first stride (gait.lift_when_fore_ready,
docs/verification.md, "Why the friction cap matters"); that jam is pinned by a test.
The paper's Fig. 7 lift rule passes the same checks (N = 3).
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from fcp_gait_ros.core import frames, kinematics, modes
from fcp_gait_ros.core.config import load_config, replace_flat
from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.lockstep import DirectLoop, leg_index
from fcp_gait_ros.core.messages import Command, LegCommand
from fcp_gait_ros.harness.kinematic_plant import (
    KinematicPlant,
    batch_forward,
    batch_inverse,
    default_yaw_spring,
    friction_force_cap,
    leg_stiffness,
)
from fcp_gait_ros.harness.verify import RelayAudit, is_clean, main, run_verification
from fcp_gait_ros.sim.model import total_mass

CFG = load_config()
GEOM = kinematics.LegGeometry.from_robot(CFG.robot)
TIP_RADIUS = CFG.robot.tip.radius_m
FIG7 = {"gait.lift_when_fore_ready": False}      # the paper's Fig. 7: lift on Contact alone

def cfg_for(segments: int, **overrides) -> object:
    return replace_flat(CFG, {"robot.segments": segments, **overrides})


# ============================================================================ part 1: the body

sides = st.sampled_from(list(Side))
coord = st.one_of(st.floats(-1.2, 1.2, allow_nan=False),
                  st.sampled_from([0.0, 1e-12, float("nan"), float("inf"), -1e300, 1e300, 1.3e308]))


@settings(max_examples=300, deadline=None)
@given(x=coord, y=coord, z=coord, side=sides)
@example(x=0.0, y=0.09390769, z=-0.07535078, side=Side.LEFT)     # folded leg (t2 wraps)
@example(x=0.5151540407298553, y=0.0, z=0.0, side=Side.LEFT)     # out of reach, straight knee
def test_batch_inverse_equals_kinematics_inverse(x, y, z, side):
    sigma = np.array([frames.backward_sign(side)])
    angles, clamped = batch_inverse(GEOM, np.array([[x, y, z]]), sigma)
    ik = kinematics.inverse(GEOM, (x, y, z), side)
    # acos is ill-conditioned at a straight knee: one ulp of cos_knee (numpy's hypot vs
    # math.hypot) is 3e-8 rad of theta_3 there, and 1e-8 m at the tip.
    assert np.allclose(angles[0], ik.angles, atol=1e-6, rtol=0.0), (angles, ik)
    assert bool(clamped[0]) == ik.clamped
    assert np.allclose(batch_forward(GEOM, angles, sigma)[0], kinematics.forward(GEOM, ik.angles, side),
                       atol=1e-9)


def _hold_commands(plant: KinematicPlant, tick: int = 0, mode: int = 4) -> list[LegCommand]:
    """Every leg holds its tip where it is (desired = measured)."""
    states = plant.leg_states(tick)
    return [LegCommand(tick, s.segment, s.side, np.array(s.joint_angles), s.tip_position, mode, False)
            for s in states]


def _command(plant, j, target, mode, tick=0) -> LegCommand:
    segment, side = plant.ids[j]
    ik = kinematics.inverse(GEOM, target, side)
    return LegCommand(tick, segment, side, np.array(ik.angles), np.asarray(target, dtype=float), mode,
                      ik.clamped)


def test_chain_joints_coincide_and_phi_is_the_frames_intersegment_yaw():
    cfg = cfg_for(5)
    plant = KinematicPlant(cfg)
    rng = np.random.default_rng(3)
    plant.head[:] = [0.4, -0.3, 0.7]
    plant.phi[1:] = rng.uniform(-0.4, 0.4, size=4)
    plant._update_chain()
    plant._refresh()
    poses = plant.trunk_poses()
    from fcp_gait_ros.core.pose import quat_to_matrix
    w, l = cfg.robot.half_width_m, cfg.robot.joint_offset_m
    states = plant.leg_states(0)
    for i in range(1, 5):
        r_fore, r = quat_to_matrix(poses[i - 1, 3:]), quat_to_matrix(poses[i, 3:])
        joint_fore = poses[i - 1, :3] + r_fore @ np.array([-l, 0.0, 0.0])
        joint = poses[i, :3] + r @ np.array([l, 0.0, 0.0])
        assert np.allclose(joint, joint_fore, atol=1e-12)
        for side in Side:
            j, jf = leg_index(i + 1, side), leg_index(i, side)
            phi = states[j].intersegment_yaw
            assert phi == pytest.approx(plant.phi[i])
            p = np.array([0.1, 0.3, 0.2])                  # a point of the fore leg's frame
            world = plant._one_leg_to_world(jf, p)
            assert np.allclose(plant._one_world_to_leg(j, world),
                               frames.fore_to_leg(p, phi, 0.0, side, w, l), atol=1e-12)


def test_holding_legs_do_not_move_a_straight_body():
    plant = KinematicPlant(cfg_for(3))
    before = plant.trunk_poses()
    for k in range(20):
        plant.apply_commands(_hold_commands(plant, k))
        plant.step_tick()
    assert np.allclose(plant.trunk_poses(), before, atol=1e-12)


def test_equal_leads_push_the_body_straight_ahead():
    """Eq. (5)-like leads straight back in every leg frame: the body advances along x by
    tracking * lead per tick and does not turn; the stance tips stay where they are."""
    cfg = cfg_for(4)
    plant = KinematicPlant(cfg, tracking=0.5)
    lead = 0.01
    tips0 = plant.tip_world_positions().copy()
    for k in range(10):
        commands = []
        for j, state in enumerate(plant.leg_states(k)):
            target = state.tip_position + np.array([frames.backward_sign(state.side) * lead, 0.0, 0.0])
            commands.append(_command(plant, j, target, 4, k))
        plant.apply_commands(commands)
        plant.step_tick()
    assert plant.head[0] == pytest.approx(10 * 0.5 * lead, rel=1e-3)
    assert abs(plant.head[1]) < 1e-9 and abs(plant.head[2]) < 1e-9 and np.allclose(plant.phi, 0.0, atol=1e-9)
    assert np.array_equal(plant.tip_world_positions(), tips0) and plant.slips == 0


@pytest.mark.parametrize("faster, sign", [(Side.RIGHT, 1.0), (Side.LEFT, -1.0)])
def test_a_faster_side_turns_the_body_away_from_it(faster, sign):
    """V.B: "When the left leg is faster (slower) than the right leg, the segment rotate
    to right (left)"."""
    plant = KinematicPlant(cfg_for(3))
    for k in range(30):
        commands = []
        for j, state in enumerate(plant.leg_states(k)):
            lead = 0.016 if state.side is faster else 0.004
            target = state.tip_position + np.array([frames.backward_sign(state.side) * lead, 0.0, 0.0])
            commands.append(_command(plant, j, target, 4, k))
        plant.apply_commands(commands)
        plant.step_tick()
    assert sign * plant.head[2] > 1e-3 and plant.head[0] > 0.0


def test_yaw_springs_straighten_a_bent_chain_held_by_its_legs():
    for spring, straightens in ((None, True), (0.0, False)):
        plant = KinematicPlant(cfg_for(3), yaw_spring=spring)
        plant.phi[1:] = [0.2, -0.1]
        plant._update_chain()
        plant._refresh()
        for k in range(5):
            plant.apply_commands(_hold_commands(plant, k))
            plant.step_tick()
        if straightens:
            assert abs(plant.phi[1]) < 0.2 and abs(plant.phi[2]) < 0.1
        else:
            assert np.allclose(plant.phi[1:], [0.2, -0.1], atol=1e-9)
    assert default_yaw_spring(CFG) == pytest.approx(
        CFG.robot.intersegment.yaw_stiffness_nm_per_rad
        * ((math.hypot(0.3, CFG.gait.target_y_m) - 0.2) ** 2 + (CFG.gait.control_area.lz_m / 2.0) ** 2) / CFG.gait.kp)


@pytest.mark.parametrize("side", list(Side))
def test_swing_tip_reaches_its_target_at_swing_speed_and_lands_on_the_ground(side):
    cfg = cfg_for(3)
    plant = KinematicPlant(cfg, swing_speed=1.0)
    j = leg_index(2, side)
    start = plant.tip_in_leg(j)
    p_up = modes.midair_point(cfg.gait, side)
    step = 1.0 * cfg.sim.control_dt_s
    ticks = int(math.ceil(np.linalg.norm(p_up - start) / step))
    previous = start
    for k in range(ticks + 2):
        commands = _hold_commands(plant, k)
        commands[j] = _command(plant, j, p_up, 1, k)
        plant.apply_commands(commands)
        plant.step_tick()
        tip = plant.tip_in_leg(j)
        assert np.linalg.norm(tip - previous) <= step + 1e-12
        assert not plant.leg_states(k)[j].contact
        previous = tip
    assert np.allclose(plant.tip_in_leg(j), p_up, atol=1e-12)
    # mode 3 to a point on the ground: touches down exactly there
    ground_point = np.array([frames.backward_sign(side) * -0.1, 0.38, plant.height])
    for k in range(100):
        commands = _hold_commands(plant, k)
        commands[j] = _command(plant, j, ground_point, 3, k)
        plant.apply_commands(commands)
        plant.step_tick()
        if plant.stance[j]:
            break
    assert plant.leg_states(k)[j].contact
    assert np.allclose(plant.tip_in_leg(j), ground_point, atol=1e-9)
    world = plant.tip_world_positions()[j]
    assert world[2] == 0.0
    # and stays there while the body is pushed by the other legs
    for k in range(20):
        commands = []
        for jj, state in enumerate(plant.leg_states(k)):
            target = state.tip_position + np.array([frames.backward_sign(state.side) * 0.005, 0.0, 0.0])
            commands.append(_command(plant, jj, target, 4, k))
        plant.apply_commands(commands)
        plant.step_tick()
    assert plant.head[0] > 0.0 and np.array_equal(plant.tip_world_positions()[j], world)


def test_a_mode_3_target_above_the_ground_hovers_and_modes_1_2_never_go_below_it():
    cfg = cfg_for(3)
    plant = KinematicPlant(cfg)
    j = leg_index(1, Side.LEFT)
    above = np.array([-0.1, 0.38, plant.height - 0.05])
    below = np.array([-0.1, 0.38, plant.height + 0.05])
    for target, mode in ((above, 3), (below, 1)):
        for k in range(100):
            commands = _hold_commands(plant, k)
            commands[j] = _command(plant, j, target, mode, k)
            plant.apply_commands(commands)
            plant.step_tick()
        assert not plant.stance[j]
        assert plant.tip_in_leg(j)[2] <= plant.height
    assert np.allclose(plant.tip_in_leg(j)[:2], below[:2])


def test_stance_tips_stay_fixed_in_the_world_during_a_run():
    """Whole automata on the body with rigid feet (no friction cap): a tip on the ground
    does not move unless it slips out of reach."""
    cfg = cfg_for(3, **FIG7)
    plant = KinematicPlant(cfg, friction=False)
    seen = {}

    def observe(k, states, commands):
        tips = plant.tip_world_positions()
        for j, state in enumerate(states):
            if state.contact:
                seen.setdefault((j, "fixed"), []).append((k, tips[j].copy()))

    loop = DirectLoop(cfg, plant, [(0, Command.FORWARD)], [observe])
    loop.run(600)
    assert plant.slips == 0
    moved = 0
    for (j, _), records in seen.items():
        for (k0, p0), (k1, p1) in zip(records, records[1:]):
            if k1 == k0 + 1:
                assert np.array_equal(p0, p1), (j, k0)
                moved += 1
    assert moved > 1000 and plant.head[0] > 0.05


def test_friction_cap_is_mu_m_g_over_the_stance_legs_and_the_spring_is_kp_over_l2():
    cfg = cfg_for(3)
    mu = CFG.robot.materials.tip_friction * CFG.robot.materials.ground_friction
    assert friction_force_cap(cfg, 6) == pytest.approx(mu * total_mass(cfg) * CFG.sim.gravity_mps2 / 6)
    assert friction_force_cap(cfg, 6) == pytest.approx(32.5, abs=0.1)       # N = 3, all on the ground
    assert leg_stiffness(cfg) == pytest.approx(
        CFG.gait.kp / ((math.hypot(0.3, CFG.gait.target_y_m) - 0.2) ** 2 + (CFG.gait.control_area.lz_m / 2.0) ** 2))


def _push_segment_2(plant, lead):
    """Both legs of segment 2 lead their tips by ``lead`` straight back, the others hold."""
    commands = _hold_commands(plant)
    for side in Side:
        j = leg_index(2, side)
        target = plant.tip_in_leg(j) + np.array([frames.backward_sign(side) * lead, 0.0, 0.0])
        commands[j] = _command(plant, j, target, 4)
    plant.apply_commands(commands)
    plant.step_tick()
    return [kinematics.forward(GEOM, commands[leg_index(2, side)].desired_joint_angles, side)
            for side in Side]                       # what the joints realise (the plant's P_hat)


def test_a_leg_below_the_friction_cap_holds_its_tip():
    """2 pushers of 5 mm against 4 holders: springs balance at 5/3 mm of body travel, the
    pushers then pull with k * 3.3 mm = 17 N < 32.5 N, and no tip moves."""
    plant = KinematicPlant(cfg_for(3), tracking=1.0)
    tips0 = plant.tip_world_positions().copy()
    _push_segment_2(plant, 0.005)
    assert plant.head[0] == pytest.approx(2 * 0.005 / 6, rel=1e-6)
    assert plant.slips == 0 and np.array_equal(plant.tip_world_positions(), tips0)


def test_a_leg_over_the_friction_cap_slides_and_pulls_with_the_cap():
    """2 pushers of 50 mm (k * 50 mm = 250 N) against 4 holders: with rigid feet the body
    moves 2 * 50 / 6 mm; with the cap each pusher slides until it pulls with F, and the
    holders balance 2 F with 4 k d, d = F / 2k; the holders' tips stay put."""
    cfg = cfg_for(3)
    rigid = KinematicPlant(cfg, tracking=1.0, friction=False)
    _push_segment_2(rigid, 0.05)
    assert rigid.head[0] == pytest.approx(2 * 0.05 / 6, rel=1e-6) and rigid.slips == 0
    plant = KinematicPlant(cfg, tracking=1.0)
    tips0 = plant.tip_world_positions().copy()
    desired = _push_segment_2(plant, 0.05)
    k, force = leg_stiffness(cfg), friction_force_cap(cfg, 6)
    assert plant.head[0] == pytest.approx(force / (2 * k), rel=1e-6)
    assert abs(plant.head[1]) < 1e-12 and abs(plant.head[2]) < 1e-12
    assert plant.slips == plant.friction_slips == 2
    for side, p_hat in zip(Side, desired):
        j = leg_index(2, side)
        assert np.linalg.norm(p_hat - plant.tip_in_leg(j)) == pytest.approx(force / k, rel=1e-6)
    moved = np.linalg.norm(plant.tip_world_positions() - tips0, axis=1)
    assert [j for j in range(6) if moved[j] > 0] == [leg_index(2, s) for s in Side]
    assert plant.friction_slip_m == pytest.approx(2 * (0.05 - force / (2 * k) - force / k), rel=1e-6)


# ============================================================================ part 2: the automata

def _check_clean(summary, segments):
    assert summary["coupled_swing_violations"] == 0, summary
    assert summary["pair_swing_ticks"] == 0
    assert summary["steps_per_leg"]["min"] >= 1, summary["steps_per_leg"]
    assert not summary["deadlock"], summary["longest_in_one_mode_ticks"]
    relay = summary["relay_error_m"]
    assert relay["count"] >= 2 * (segments - 1)
    # p95 of all landings (docs/verification.md, "Metrics"); and the max of every landing whose
    # relayed point lay in A_i (the automaton clamps the others into A_i by design).
    assert relay["p95"] < TIP_RADIUS, relay
    unclamped = summary["relay_error_unclamped_m"]
    assert unclamped["count"] >= relay["count"] - 2 and unclamped["max"] < TIP_RADIUS, unclamped
    assert unclamped["count"] + summary["relay_clamped_landings"] == relay["count"]
    assert is_clean(summary)


#: (N, ticks, command, deadlock threshold [s]): long enough for every leg to step and for
#: a jam to outlast the threshold; the threshold above the longest normal stay measured.
RUNS = [(3, 2500, "forward", 10.0), (5, 2500, "right", 14.0), (10, 2500, "left", 15.0),
        (20, 2200, "forward", 18.5)]          # N = 20, L_z 0.45: longest normal stay 17.68 s


@pytest.fixture(scope="module")
def shipped_runs():
    return {n: run_verification(cfg_for(n), ticks, [command], deadlock_s=dead)
            for n, ticks, command, dead in RUNS}


@pytest.mark.parametrize("segments", [n for n, *_ in RUNS])
def test_harness_is_clean_with_the_shipped_gait(shipped_runs, segments):
    _check_clean(shipped_runs[segments], segments)
    assert shipped_runs[segments]["lift_when_fore_ready"] is True and shipped_runs[segments]["friction"]


def test_left_turns_left_and_right_turns_right(shipped_runs):
    assert shipped_runs[10]["phases"][0]["command"] == "left"
    assert shipped_runs[10]["heading_change_deg"] > 5.0
    assert shipped_runs[5]["phases"][0]["command"] == "right"
    assert shipped_runs[5]["heading_change_deg"] < -5.0
    for n in (3, 20):                        # forward stays roughly straight
        assert abs(shipped_runs[n]["heading_change_deg"]) < 10.0
        assert shipped_runs[n]["forward_m"] > 0.3


def test_harness_is_clean_with_the_paper_fig7_gait():
    _check_clean(run_verification(cfg_for(3, **FIG7), 2500, ["forward"], deadlock_s=10.0), 3)


def test_relay_audit_tells_a_clamped_landing_from_a_missed_one():
    """A landing off its relayed point counts as a relay error, unless the relayed point
    lay outside A_i (the automaton then clamps P_new_i into A_i)."""
    cfg = cfg_for(3)
    plant = KinematicPlant(cfg)
    audit = RelayAudit(cfg, plant)
    j = leg_index(2, Side.LEFT)                           # lands; its fore leg is L1 (j - 2)
    approach = [dataclasses.replace(c, mode=3) if i == j else c
                for i, c in enumerate(_hold_commands(plant))]
    audit.on_tick(0, None, approach)
    audit.on_tick(1, None, _hold_commands(plant, 1))    # tip at x = 0, relayed at x = -0.28
    plant.tip_world[j - 2, 1] += 0.3                      # fore point far outward of A_2
    audit.on_tick(2, None, approach)
    audit.on_tick(3, None, _hold_commands(plant, 3))
    out = audit.summary()
    assert out["relay_error_unclamped_m"]["count"] == 1
    assert out["relay_error_unclamped_m"]["max"] == pytest.approx(0.35 - 2 * CFG.gait.relay_offset_radius_m)
    assert out["relay_clamped_landings"] == 1 and out["relay_clamp_m"]["max"] > 0.1


#: the shipped gait without the fore-ready timeout: a leg waits for its fore point for ever
NO_TIMEOUT = {"gait.fore_ready_timeout_s": 0.0}


def test_with_rigid_feet_the_shipped_gait_jams_and_with_friction_it_does_not():
    """The same 15 s at N = 3: feet that hold any force deadlock (8 s threshold), feet
    under the friction cap do not; nor do rigid feet with the fore-ready timeout
    (gait.fore_ready_timeout_s, shipped 2 s), which lifts the braced leg of the jam below."""
    rigid = run_verification(cfg_for(3, **NO_TIMEOUT), 1500, ["forward"], deadlock_s=8.0, friction=False)
    assert rigid["deadlock"] and not is_clean(rigid) and rigid["slip_events"] == 0
    capped = run_verification(cfg_for(3, **NO_TIMEOUT), 1500, ["forward"], deadlock_s=8.0)
    _check_clean(capped, 3)
    assert capped["friction_slip_events"] > 0
    timed_out = run_verification(cfg_for(3), 1500, ["forward"], deadlock_s=8.0, friction=False)
    assert is_clean(timed_out) and timed_out["steps_per_leg"]["min"] >= 2, timed_out["steps_per_leg"]


def test_the_rigid_feet_jam_is_a_braced_leg_waiting_for_its_fore_point():
    """With rigid feet the shipped gait stops in its first cycle with every leg in stance,
    the body at a standstill and some leg behind P_target: the braced legs hold the body
    that alone could bring leg 1's new point into leg 2's reach."""
    cfg = cfg_for(3, **NO_TIMEOUT)
    plant = KinematicPlant(cfg, friction=False)
    loop = DirectLoop(cfg, plant, [(0, Command.FORWARD)], [])
    loop.run(1200)
    head = plant.head.copy()
    modes_now = [c.mode for c in loop.step()]
    loop.run(300)
    assert modes_now == [4] * 6 and [c.automaton.mode for c in loop.controllers] == [4] * 6
    assert np.linalg.norm(plant.head[:2] - head[:2]) < 0.01              # stalled
    behind = [j for j, (seg, side) in enumerate(plant.ids)
              if frames.backward_sign(side) * plant.tip_in_leg(j)[0] > cfg.gait.control_area.lx_m / 2.0]
    assert behind, "no leg braced behind P_target"


def test_literal_guard_never_lets_a_leg_leave_the_initial_stance():
    """The literal reading needs the partner out of mode 4 to leave; from VI.A's initial
    state (every leg in mode 4) nobody ever lifts."""
    summary = run_verification(cfg_for(3, **{"gait.in_mode_4_guard": "literal"}), 400, ["forward"],
                               deadlock_s=3.0)
    assert summary["steps_per_leg"]["max"] == 0 and summary["deadlock"]


# ============================================================================ the command

def test_verify_command_prints_one_json_object(capsys):
    code = main(["--ticks", "40", "--segments", "3", "--commands", "forward,left", "--json"])
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    summary = json.loads(out[0])
    for key in ("ticks", "steps_per_leg", "relay_error_m", "coupled_swing_violations",
                "pair_swing_ticks", "adjacent_swing_ticks", "deadlock", "phases"):
        assert key in summary
    assert summary["ticks"] == 40 and [p["command"] for p in summary["phases"]] == ["forward", "left"]
    assert all("heading_change_deg" in p for p in summary["phases"])
    assert code == 1                                     # 40 ticks: no leg has stepped yet


@pytest.mark.parametrize("argv", [["--ticks", "0"], ["--commands", "forward,jump"],
                                  ["--tracking", "2"], ["--param", "gait.kp"],
                                  ["--param", "gait.nonsense:=1"]])
def test_verify_command_rejects_bad_arguments(argv, capsys):
    assert main(argv) == 2
    assert "verify: error" in capsys.readouterr().err
