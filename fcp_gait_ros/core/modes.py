"""The four control modes of section III as functions of the leg frame C_i^s.

* mode 1 and 2 (swing phases 1-2): the midair point P_up;
* mode 3 (swing phase 3): the new contact point P_new_i of eq. (2)-(4);
* mode 4 (stance): the desired contact point of eq. (5) toward P_target;
* the End line of the end legs and the PD law of eq. (1).

No rclpy or pybullet here.
"""
from __future__ import annotations

import numpy as np

from fcp_gait_ros.core.frames import Side, backward_sign, intersegment_rotation_leg, leg_axes
from fcp_gait_ros.core.linalg import dot, matmul, matvec, matvec_t, norm
from fcp_gait_ros.core.pose import quat_to_matrix

__all__ = ["midair_point", "target_point", "initial_tip", "new_contact_point",
           "stance_desired_point", "behind_target", "down_in_leg_frame", "hold_support_depth",
           "filtered_load", "load_shared_depth",
           "crossed_end_line", "pd_torque"]


def midair_point(gait, side: Side) -> np.ndarray:
    """P_up = (X_up, Y_up, -Z_up) on the left, (-X_up, Y_up, -Z_up) on the right (III.A)."""
    return np.array([backward_sign(side) * gait.midair_x_m, gait.midair_y_m, -gait.midair_z_m])


def target_point(gait, side: Side) -> np.ndarray:
    """P_target = (L_x/2, Y_tgt, L_z/2) on the left, (-L_x/2, Y_tgt, L_z/2) on the right (III.D)."""
    area = gait.control_area
    return np.array([backward_sign(side) * area.lx_m / 2.0, gait.target_y_m, area.lz_m / 2.0])


def initial_tip(gait) -> np.ndarray:
    """Initial tip of every leg (VI.A): (0, Y_tgt, L_z/2), on the bottom face of A_i.

    The paper prints (0, Y_tgt, L_z); L_z lies outside A_i, so we read it as L_z/2
    (docs/paper-notes.md).
    """
    return np.array([0.0, gait.target_y_m, gait.control_area.lz_m / 2.0])


def new_contact_point(fore_contact, yaw: float, pitch: float, side: Side,
                      half_width: float, joint_offset: float, relay_radius: float) -> np.ndarray:
    """P_new_i of eq. (2): R1(phi_i) R2^s(psi_i) w^s(i) + b^s(i).

    ``fore_contact`` is P_{i-1} in C_{i-1}^s, ``yaw``/``pitch`` are phi_i/psi_i.  With the
    frames of section III the double signs of (3)-(4) are taken in the order (r, l)
    (docs/paper-notes.md): on the left w = (x + 2R - L, y + W, z), b = (-L, -W, 0) and
    R2 = R_y(psi); on the right w = (x - 2R + L, y + W, z), b = (L, -W, 0) and R2 = R_y(-psi).
    The result is the fore leg's contact point moved 2R backward (along the fore leg's x)
    and expressed in C_i^s.
    """
    sigma = backward_sign(side)
    x, y, z = (float(v) for v in fore_contact)
    w = np.array([x + sigma * (2.0 * relay_radius - joint_offset), y + half_width, z])   # eq. (4)
    b = np.array([-sigma * joint_offset, -half_width, 0.0])                              # eq. (4)
    return matvec(intersegment_rotation_leg(yaw, pitch, side), w) + b                          # eq. (2), (3)


def stance_desired_point(contact_point, target, propulsion_distance: float) -> np.ndarray:
    """Eq. (5): P_hat = P_i + (P_target - P_i) / |P_target - P_i| * Delta_i.

    Within Delta_i of P_target the desired point is P_target itself (eq. (5) would
    overshoot and is undefined at P_target).
    """
    p = np.asarray(contact_point, dtype=float)
    t = np.asarray(target, dtype=float)
    d = t - p
    dist = norm(d)
    if dist <= propulsion_distance or dist < 1e-12:
        return t.copy()
    return p + d * (propulsion_distance / dist)


def behind_target(tip, target, side: Side) -> bool:
    """True once the tip has reached or passed P_target's x (the rear face of A_i)."""
    sigma = backward_sign(side)
    return sigma * float(tip[0]) >= sigma * float(target[0])


def down_in_leg_frame(trunk_orientation, side: Side) -> np.ndarray:
    """Unit vector of gravity (world -z) in C_i^s, from the trunk's own attitude.

    (0, 0, 1) for a level trunk; the trunk attitude is the segment's own sensing
    (LegState.trunk_pose), as an IMU on that trunk would give it.
    """
    r_world_leg = matmul(quat_to_matrix(trunk_orientation), leg_axes(side))
    return matvec_t(r_world_leg, (0.0, 0.0, -1.0))


def hold_support_depth(point, down, depth: float) -> np.ndarray:
    """``point`` moved along ``down`` so that it lies ``depth`` below the leg origin
    (measured along gravity): the stance leg holds its mounting point at that height."""
    p = np.asarray(point, dtype=float)
    return p + (depth - dot(p, down)) * down


def filtered_load(estimate: float, normal_force: float, weight: float) -> float:
    """One tick of the stance leg's load estimate: an exponential filter of the tip's
    normal force [N] with ``weight`` = gait.stance.load_filter (contact forces chatter
    from one physics step to the next)."""
    return estimate + weight * (normal_force - estimate)


def load_shared_depth(depth: float, load: float, goal: float, stance, share: float | None = None) -> float:
    """One tick of the held depth under load sharing (docs/paper-notes.md, "Load sharing").

    A leg carrying less than ``share`` [N] (default load_target_n; the automaton passes
    load_single_stance_factor x load_target_n in single stance) extends (holds its origin
    higher above the contact), one carrying more retracts, by load_gain_m per unit of
    relative load error;
    load_height_rate pulls the depth back toward ``goal`` (L_z/2). The step is at most
    support_rate_m, and the depth stays within [goal - load_retract_m, goal + load_extend_m].
    """
    share = stance.load_target_n if share is None else share
    error = max(-1.0, min(1.0, (share - load) / share))
    delta = stance.load_gain_m * error + stance.load_height_rate * (goal - depth)
    step = stance.support_rate_m
    depth += min(step, max(-step, delta))
    return min(goal + stance.load_extend_m, max(goal - stance.load_retract_m, depth))


def crossed_end_line(tip, side: Side, end_line_x: float) -> bool:
    """True once the tip lies behind the End line x = +-X_end (III.D, end legs)."""
    return backward_sign(side) * float(tip[0]) >= end_line_x


def pd_torque(kp: float, kd: float, desired_angle, angle, velocity, limit: float | None = None,
              out: np.ndarray | None = None) -> np.ndarray:
    """Eq. (1): tau_m = K_p (theta_hat_m - theta_m) - K_d dtheta_m, optionally saturated
    at +-``limit``.

    With ``out`` (a float64 array of the arguments' shape, e.g. a view into the
    simulator's torque vector) the torque is computed in place there, allocating only
    K_d dtheta_m: the simulator calls this every physics step for all 6N motors.  Both
    ways give the same bits.
    """
    tau = np.subtract(desired_angle, angle, out=out, dtype=float)
    tau *= kp
    tau -= np.multiply(velocity, kd, dtype=float)
    if limit is not None:
        np.clip(tau, -limit, limit, out=tau)
    return tau
