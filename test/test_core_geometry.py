"""Geometry of the core, property-tested (kinematics, eq. (1)-(5), frames).

* IK o FK is the identity over the reachable workspace: joint angles within the limits,
  knee up (theta_3 <= 0, the only branch the limits allow) and bent (theta_3 <= -1e-6:
  a straight knee puts the tip on the reach sphere, where one ulp decides the clamped
  flag), the tip outward of the hip-yaw axis (Link 1 points toward the tip), left and
  right legs.  Tolerance: POSITION_TOL on the tip, ANGLE_TOL on the angles (acos near a
  straight knee loses about sqrt(machine epsilon)).  On the boundary (straight knee) the
  tip is still reached within POSITION_TOL.
* IK never raises and never returns NaN, whatever the target (NaN, inf, 1e300, the
  origin); an unclamped answer reaches the target exactly, an out-of-reach one is
  flagged and lands on the reachable point the clamp chose.
* Eq. (2)-(4): P_new_i is the fore leg's contact point moved 2R backward (along the
  fore leg's x) and carried rigidly into C_i (frames.fore_to_leg: distances and
  handedness kept); and in the world frame, with two trunk poses built from
  frames.intersegment_rotation_trunk and the joint at +L in trunk i / -L in trunk i-1,
  the fore point equals the rear leg's P_new mapped to the world minus 2R along the
  fore leg's backward axis.
* Eq. (5) moves the desired point toward P_target by exactly Delta_i, never past it,
  never NaN (at P_target itself, Delta_i = 0, huge Delta_i).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from fcp_gait_ros.core import allocation, control_area, frames, kinematics, modes
from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.messages import Command

CFG = load_config()
GEOM = kinematics.LegGeometry.from_robot(CFG.robot)
W, L = CFG.robot.half_width_m, CFG.robot.joint_offset_m
R = CFG.gait.relay_offset_radius_m
POSITION_TOL = 1e-9      # [m]
ANGLE_TOL = 1e-6         # [rad]
ON_AXIS_TOL = 2e-9       # [m]

sides = st.sampled_from(list(Side))
finite = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
points = st.tuples(finite, finite, finite).map(np.array)
angles_small = st.floats(-0.8, 0.8, allow_nan=False)        # intersegment yaw / pitch [rad]
garbage = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300]))


def _joint(k: int):
    return st.floats(GEOM.lower[k], GEOM.upper[k], allow_nan=False)


def _radial(angles) -> float:
    t1, t2, t3 = angles
    return GEOM.l1 + GEOM.l2 * math.cos(t2) + GEOM.l3 * math.cos(t2 + t3)


# ----------------------------------------------------------------------------- kinematics

@settings(max_examples=400, deadline=None)
@given(t1=_joint(0), t2=_joint(1), t3=_joint(2), side=sides)
@example(t1=0.0, t2=-1.5, t3=-2.8, side=Side.LEFT)          # folded, tip above the hip
@example(t1=1.45, t2=2.8, t3=-1e-6, side=Side.RIGHT)        # limits, nearly straight knee
def test_ik_inverts_fk_over_the_reachable_workspace(t1, t2, t3, side):
    angles = (t1, t2, t3)
    assume(_radial(angles) > 1e-3)          # tip outward of the hip-yaw axis
    tip = kinematics.forward(GEOM, angles, side)
    ik = kinematics.inverse(GEOM, tip, side)
    if t3 > -1e-6:                          # straight knee: on the reach sphere
        assert np.linalg.norm(kinematics.forward(GEOM, ik.angles, side) - tip) < POSITION_TOL
        return
    assert not ik.clamped, (angles, tip, ik)
    assert np.allclose(ik.angles, angles, atol=ANGLE_TOL, rtol=0.0), (angles, ik.angles)
    assert np.linalg.norm(kinematics.forward(GEOM, ik.angles, side) - tip) < POSITION_TOL


@settings(max_examples=200, deadline=None)
@given(t1=_joint(0), t2=_joint(1), t3=_joint(2))
def test_right_leg_is_the_mirror_of_the_left_leg(t1, t2, t3):
    left = kinematics.forward(GEOM, (t1, t2, t3), Side.LEFT)
    right = kinematics.forward(GEOM, (t1, t2, t3), Side.RIGHT)
    assert np.allclose(right, left * np.array([-1.0, 1.0, 1.0]), atol=1e-15)


@settings(max_examples=400, deadline=None)
@given(x=garbage, y=garbage, z=garbage, side=sides,
       previous=st.floats(GEOM.lower[0], GEOM.upper[0], allow_nan=False))
@example(x=0.0, y=0.0, z=0.0, side=Side.LEFT, previous=0.0)
@example(x=float("nan"), y=0.0, z=0.0, side=Side.RIGHT, previous=0.3)
def test_ik_never_raises_nor_returns_nan(x, y, z, side, previous):
    ik = kinematics.inverse(GEOM, (x, y, z), side, previous_yaw=previous)
    assert all(math.isfinite(a) for a in ik.angles), ik
    assert all(lo <= a <= hi for a, lo, hi in zip(ik.angles, GEOM.lower, GEOM.upper)), ik
    if not all(math.isfinite(v) for v in (x, y, z)):
        assert ik.clamped


@settings(max_examples=400, deadline=None)
@given(p=st.tuples(*[st.floats(-1.5, 1.5, allow_nan=False)] * 3).map(np.array), side=sides)
def test_ik_flags_clamping(p, side):
    """Unclamped: FK(IK(p)) = p (within ON_AXIS_TOL: on the hip-yaw axis, a 1e-9 m
    cylinder, IK keeps the previous yaw).  Clamped: the answer is a reachable point."""
    ik = kinematics.inverse(GEOM, p, side)
    reached = kinematics.forward(GEOM, ik.angles, side)
    if not ik.clamped:
        assert np.linalg.norm(reached - p) < ON_AXIS_TOL
    else:
        assert np.linalg.norm(reached - p) > 0.0 or not all(
            lo < a < hi for a, lo, hi in zip(ik.angles, GEOM.lower, GEOM.upper))


def test_far_targets_are_clamped_to_the_reach():
    for side in Side:
        for target in ([0.0, 5.0, 0.0], [3.0, 3.0, 3.0], [0.0, 0.0, 1.0], [1e300, -1e300, 0.0]):
            ik = kinematics.inverse(GEOM, target, side)
            assert ik.clamped
            tip = kinematics.forward(GEOM, ik.angles, side)
            assert np.linalg.norm(tip) <= GEOM.l1 + GEOM.l2 + GEOM.l3 + 1e-9


@pytest.mark.parametrize("side", list(Side))
def test_non_finite_previous_yaw_does_not_leak_into_the_angles(side):
    """previous_yaw comes from a measured joint angle; a NaN there must not come back."""
    for target in ([0.0, 0.0, 0.3], [float("nan")] * 3):
        ik = kinematics.inverse(GEOM, target, side, previous_yaw=float("nan"))
        assert all(math.isfinite(a) for a in ik.angles), ik


def test_the_control_area_is_reachable_and_paper_points_lie_behind_the_leg():
    assert control_area.unreachable_corners(CFG) == []
    gait = CFG.gait
    for side in Side:
        sigma = frames.backward_sign(side)
        for point in (modes.midair_point(gait, side), modes.target_point(gait, side)):
            assert sigma * point[0] >= 0.0                  # behind the leg origin
            assert not kinematics.inverse(GEOM, point, side).clamped
        assert modes.crossed_end_line([sigma * gait.end_line_x_m, 0.4, 0.2], side, gait.end_line_x_m)
        assert not modes.crossed_end_line([-sigma * 0.1, 0.4, 0.2], side, gait.end_line_x_m)
        # the trunk frame's "backward" (-x) is +sigma x in the leg frame
        assert np.allclose(frames.leg_axes(side) @ np.array([sigma, 0.0, 0.0]), [-1.0, 0.0, 0.0])


# ----------------------------------------------------------------------------- eq. (2)-(4)

@settings(max_examples=300, deadline=None)
@given(p=points, yaw=angles_small, pitch=angles_small, side=sides)
def test_new_contact_point_is_the_fore_point_moved_2r_back_and_carried_rigidly(p, yaw, pitch, side):
    sigma = frames.backward_sign(side)
    p_new = modes.new_contact_point(p, yaw, pitch, side, W, L, R)
    moved = p + np.array([2.0 * R * sigma, 0.0, 0.0])       # 2R backward along the fore leg's x
    assert np.allclose(p_new, frames.fore_to_leg(moved, yaw, pitch, side, W, L), atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(p=points, yaw=angles_small, pitch=angles_small, side=sides)
def test_fore_to_leg_is_rigid(p, yaw, pitch, side):
    there = frames.fore_to_leg(p, yaw, pitch, side, W, L)
    e = [frames.fore_to_leg(p + u, yaw, pitch, side, W, L) - there for u in np.eye(3)]
    # the images of the unit steps are orthonormal and right-handed: a proper rigid motion
    assert np.allclose(np.array(e) @ np.array(e).T, np.eye(3), atol=1e-12)
    assert np.allclose(np.cross(e[0], e[1]), e[2], atol=1e-12)
    q = p + np.array([0.1, -0.2, 0.3])
    d = frames.fore_to_leg(q, yaw, pitch, side, W, L) - there
    assert math.isclose(float(np.linalg.norm(d)), float(np.linalg.norm(q - p)), rel_tol=1e-12)


def test_intersegment_angle_signs():
    """phi > 0: the fore trunk is turned to the right of trunk i; psi > 0: nose down."""
    fore_x = frames.intersegment_rotation_trunk(0.3, 0.0)[:, 0]      # trunk i-1's x in B_i
    assert fore_x[1] < 0.0                                            # pointing right (y left)
    fore_x = frames.intersegment_rotation_trunk(0.0, 0.3)[:, 0]
    assert fore_x[2] < 0.0                                            # pointing down (z up)
    for side in Side:      # eq. (3) in leg axes is the same physical rotation on both sides
        m = frames.leg_axes(side)
        assert np.allclose(m @ frames.intersegment_rotation_leg(0.2, 0.3, side) @ m.T,
                           frames.intersegment_rotation_trunk(0.2, 0.3), atol=1e-15)


def _random_rotation(rng) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    from fcp_gait_ros.core.pose import quat_to_matrix
    return quat_to_matrix(q)


@settings(max_examples=300, deadline=None)
@given(p=points, yaw=angles_small, pitch=angles_small, side=sides,
       seed=st.integers(0, 2 ** 32 - 1))
def test_fcp_invariant_in_the_world_frame(p, yaw, pitch, side, seed):
    """The core invariant of FCP: a leg tip lands where its fore leg's tip stood, 2R behind.

    Trunk i-1 gets an arbitrary world pose; trunk i is placed by the intersegment joint:
    R_{i<-i-1} = frames.intersegment_rotation_trunk(phi, psi) (columns: trunk i-1's axes
    in B_i) and the joint at -L x in trunk i-1 and +L x in trunk i.
    """
    rng = np.random.default_rng(seed)
    rot_fore = _random_rotation(rng)
    pos_fore = rng.uniform(-5.0, 5.0, size=3)
    rot = rot_fore @ frames.intersegment_rotation_trunk(yaw, pitch).T
    joint = pos_fore + rot_fore @ np.array([-L, 0.0, 0.0])
    pos = joint - rot @ np.array([L, 0.0, 0.0])
    assert np.allclose(pos + rot @ np.array([L, 0.0, 0.0]), joint)

    def world(point, r, t):
        return r @ (frames.leg_axes(side) @ point + frames.leg_origin(side, W)) + t

    fore_world = world(p, rot_fore, pos_fore)
    p_new = modes.new_contact_point(p, yaw, pitch, side, W, L, R)
    fore_backward = rot_fore @ np.array([-1.0, 0.0, 0.0])
    assert np.allclose(world(p_new, rot, pos) - 2.0 * R * fore_backward, fore_world, atol=1e-9)
    # and fore_to_leg is exactly the change of frame between the two legs
    assert np.allclose(world(frames.fore_to_leg(p, yaw, pitch, side, W, L), rot, pos), fore_world,
                       atol=1e-9)


# ----------------------------------------------------------------------------- eq. (5)

@settings(max_examples=400, deadline=None)
@given(p=points, t=points, delta=st.floats(0.0, 1.0, allow_nan=False))
@example(p=np.array([0.3, 0.375, 0.2]), t=np.array([0.3, 0.375, 0.2]), delta=0.008)
@example(p=np.array([0.0, 0.375, 0.2]), t=np.array([0.3, 0.375, 0.2]), delta=0.0)
def test_stance_desired_point_moves_delta_toward_target(p, t, delta):
    hat = modes.stance_desired_point(p, t, delta)
    assert np.all(np.isfinite(hat))
    dist = float(np.linalg.norm(t - p))
    if dist > delta:
        assert math.isclose(float(np.linalg.norm(hat - p)), delta, rel_tol=1e-9, abs_tol=1e-12)
        # toward P_target: on the segment, exactly delta closer
        assert math.isclose(float(np.linalg.norm(t - hat)), dist - delta, rel_tol=1e-9, abs_tol=1e-12)
    else:                   # within Delta of P_target: P_target itself, never past it
        assert np.array_equal(hat, np.asarray(t, dtype=float))
    assert float(np.linalg.norm(t - hat)) <= dist + 1e-12


def test_stance_desired_point_at_the_target_and_with_a_huge_delta():
    t = modes.target_point(CFG.gait, Side.LEFT)
    assert np.array_equal(modes.stance_desired_point(t, t, 0.02), t)
    assert np.array_equal(modes.stance_desired_point(t - 1e-15, t, 0.02), t)
    assert np.array_equal(modes.stance_desired_point(np.zeros(3), t, 1e9), t)


# ----------------------------------------------------------------------------- eq. (1)

@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.sampled_from([1e-3, 1.0, 1e3]))
def test_pd_torque_is_eq_1_saturated_and_the_in_place_form_gives_the_same_bits(seed, scale):
    """Eq. (1) tau = K_p (theta_hat - theta) - K_d dtheta, clipped at the motor limit; the
    simulator's in-place form (``out``, a view of its torque vector) is bit-identical."""
    rng = np.random.default_rng(seed)
    desired, angle, velocity = (scale * rng.normal(size=12) for _ in range(3))
    kp, kd, limit = CFG.gait.kp, CFG.gait.kd, CFG.robot.motor_torque_limit_nm
    expected = np.clip(kp * (desired - angle) - kd * velocity, -limit, limit)
    assert modes.pd_torque(kp, kd, desired, angle, velocity, limit).tobytes() == expected.tobytes()
    torques = np.full(20, 7.0)
    view = torques[4:16]
    assert modes.pd_torque(kp, kd, desired, angle, velocity, limit, out=view) is view
    assert view.tobytes() == expected.tobytes()
    assert np.all(torques[:4] == 7.0) and np.all(torques[16:] == 7.0)      # only the view written
    free = modes.pd_torque(kp, kd, list(desired), list(angle), list(velocity))   # no limit
    assert free.tobytes() == (kp * (desired - angle) - kd * velocity).tobytes()
    assert np.all(np.abs(expected) <= limit)


# ----------------------------------------------------------------------------- section V

def test_stroke_speed_of_section_vb():
    """Delta_1: straight 1:1, turning left right:left = 4:1, turning right mirrored; stop 0."""
    gait = CFG.gait
    fwd = allocation.steering_for(gait, Command.FORWARD, 0, 0)
    left = allocation.steering_for(gait, Command.LEFT, 0, 0)
    right = allocation.steering_for(gait, Command.RIGHT, 0, 0)
    stop = allocation.steering_for(gait, Command.STOP, 0, 0)
    assert fwd.propulsion_distance_left == fwd.propulsion_distance_right > 0.0
    assert math.isclose(left.propulsion_distance_right / left.propulsion_distance_left, 4.0)
    assert (right.propulsion_distance_left, right.propulsion_distance_right) == \
        (left.propulsion_distance_right, left.propulsion_distance_left)
    assert stop.propulsion_distance_left == stop.propulsion_distance_right == 0.0


def test_first_leg_allocation_forward_and_turning():
    """Forward: on the target line, X_fr ahead of the leg origin, outside A_1.  Turning
    left the pair's midpoint moves left and the outer (right) point lies further ahead,
    at y = Y_out, the inner one at y = Y_in; mirrored for right."""
    from fcp_gait_ros.core.messages import AllocationMode
    gait = CFG.gait
    depth = np.full(3, 0.2)

    def trunk_xy(side, mode):
        p = allocation.new_first_contact_point(CFG, side, mode, depth)
        return (frames.leg_axes(side) @ p + frames.leg_origin(side, W))[:2]

    for side in Side:
        p = allocation.new_first_contact_point(CFG, side, AllocationMode.FORWARD, depth)
        assert np.allclose(p, [-frames.backward_sign(side) * gait.allocation.front_x_m,
                               gait.target_y_m, 0.2])
        assert not control_area.control_area(CFG).contains(p)         # ahead of A_1's front face
    mid_forward = sum(trunk_xy(s, AllocationMode.FORWARD) for s in Side) / 2.0
    assert np.allclose(mid_forward[1], 0.0)
    for mode, sign in ((AllocationMode.LEFT, 1.0), (AllocationMode.RIGHT, -1.0)):
        mid = sum(trunk_xy(s, mode) for s in Side) / 2.0
        assert sign * mid[1] > 0.0
        outer, inner = (Side.RIGHT, Side.LEFT) if mode is AllocationMode.LEFT else (Side.LEFT, Side.RIGHT)
        assert trunk_xy(outer, mode)[0] > trunk_xy(inner, mode)[0]
        assert math.isclose(allocation.new_first_contact_point(CFG, outer, mode, depth)[1],
                            gait.allocation.outer_y_m, abs_tol=1e-12)
        assert math.isclose(allocation.new_first_contact_point(CFG, inner, mode, depth)[1],
                            gait.allocation.inner_y_m, abs_tol=1e-12)


@pytest.mark.parametrize("side", list(Side))
def test_new_first_point_goes_on_an_obstacle_seen_ahead(side):
    """Fig. 10: terrain higher than under the forward point by more than H/2 within the
    probe's look-ahead is an obstacle: the point goes on the farthest higher sample; a
    smaller bump, a missing reading or flat ground leave the forward point."""
    from fcp_gait_ros.core.messages import AllocationMode
    gait = CFG.gait
    h, s = gait.allocation.obstacle_clearance_m, gait.allocation.probe_spacing_m
    sigma = frames.backward_sign(side)
    forward = allocation.new_first_contact_point(CFG, side, AllocationMode.FORWARD, np.full(3, 0.2))
    assert np.allclose(forward, [-sigma * gait.allocation.front_x_m, gait.target_y_m, 0.2])
    assert np.allclose(allocation.probe_points(CFG, side),
                       [(-sigma * (gait.allocation.front_x_m + k * s), gait.target_y_m) for k in range(3)])
    box = allocation.new_first_contact_point(CFG, side, AllocationMode.FORWARD, np.array([0.2, 0.05, 0.05]))
    assert np.allclose(box, [-sigma * (gait.allocation.front_x_m + 2 * s), gait.target_y_m, 0.05])
    edge = allocation.new_first_contact_point(CFG, side, AllocationMode.FORWARD, np.array([0.2, 0.05, 0.2]))
    assert np.allclose(edge, [-sigma * (gait.allocation.front_x_m + s), gait.target_y_m, 0.05])
    bump = allocation.new_first_contact_point(CFG, side, AllocationMode.FORWARD,
                                              np.array([0.2, 0.2 - 0.4 * h, 0.2 - 0.4 * h]))
    assert np.allclose(bump, forward)
    unseen = allocation.new_first_contact_point(CFG, side, AllocationMode.FORWARD, np.full(3, np.nan))
    assert np.allclose(unseen, [forward[0], forward[1], gait.control_area.lz_m / 2.0])


@pytest.mark.parametrize("side", list(Side))
def test_a_tip_near_the_coxa_axis_keeps_the_measured_yaw_within_the_hold_radius(side):
    """On the coxa's axis the yaw that reaches a tip turns by up to pi for a millimetre of
    the tip's motion (a coxa set point flipping between its limits whips the trunk);
    within yaw_hold_radius the measured yaw is kept, and the tip is still reached along it
    within that radius.  Outside it, and with radius 0, the yaw is the target's."""
    depth = 0.22
    across = [(0.002, -0.002, depth), (-0.002, 0.002, depth)]         # 3 mm either side of the axis
    free = [kinematics.inverse(GEOM, t, side, previous_yaw=0.4).angles[0] for t in across]
    assert abs(free[0] - free[1]) > 2.0                                 # the flip the radius removes
    for t in across:
        ik = kinematics.inverse(GEOM, t, side, previous_yaw=0.4, yaw_hold_radius=0.05)
        assert ik.angles[0] == 0.4
        reached = kinematics.forward(GEOM, ik.angles, side)
        assert np.hypot(*(reached - np.array(t))[:2]) < 0.05 and abs(reached[2] - depth) < 1e-6
    far = (0.0, 0.375, depth)
    assert (kinematics.inverse(GEOM, far, side, previous_yaw=0.4, yaw_hold_radius=0.05).angles
            == kinematics.inverse(GEOM, far, side, previous_yaw=0.4).angles)
