"""An idealised body for verifying the automata without dynamics (docs/verification.md).

The plant is a quasi-static compliant chain on flat ground; it sees only the legs'
commands, like the simulator, and never reads the automata.

* **Trunks move as a chain.**  The configuration is the head's planar pose (x, y, yaw)
  and the N-1 intersegment yaws phi_i; trunk i's centre lies 2L behind trunk i-1's along
  the two half-trunks through joint i (joint at +L in trunk i, -L in trunk i-1), so the
  joints never come apart.  Pitch is zero, every trunk stays L_z/2 above the ground
  plane of the tip centres (P_target's depth).
* **Stance tips hold up to the friction limit.**  A tip on the ground does not move
  while its leg's force stays below the Coulomb cap F = mu m g / n (mu = tip x ground
  friction of config ``robot.materials``, m = body_mass.total_mass, n = legs in mode-4
  stance); a tip whose force would exceed F slides toward its set point until it pulls
  with exactly F (counted in ``slips`` / ``slip_m`` and ``friction_slips`` /
  ``friction_slip_m``).  If the body's motion carries a stance tip out of its leg's
  reach (IK clamped), it slides to the nearest reachable point (counted in ``slips``).
  ``friction=False`` gives the former rigid feet (any force held).
* **The body moves as the stance legs push it.**  Each stance leg commanded in mode 4
  is a spring of stiffness k = K_p / l^2 (eq. (1)'s PD gain over the squared lever from
  motor 2 to P_target, ``leg_stiffness``) between its tip and its commanded tip (the
  forward kinematics of the commanded joint angles: eq. (5)'s P_hat, as the joints can
  realise it).  With the tips fixed, that is a request on the chain's configuration.
  Every tick the chain takes ``tracking`` times the step toward the equilibrium of those
  springs, each capped at F (a Huber energy, solved by reweighted least squares), and of
  the passive yaw springs k_y of the intersegment joints, weighted against the legs'
  stiffness (``yaw_spring``, m^2/rad^2, default k_y l^2 / K_p); the sliding tips move
  ``tracking`` of their excess over F / k.  That is the static balance of eq. (1)'s PD
  legs on a massless chain with viscous body motion (``tracking`` < 1 sets the body's
  speed: 0.1 moves the body by a tenth of the way per tick).  A leg that holds its tip
  (desired = measured) resists motion, a braced leg behind P_target pulls back -- with
  at most F, beyond which it is dragged --, and a left/right difference of Delta yaws
  the trunks -- nothing is scripted: the head's path, the body's curvature and its
  speed all come out of the legs' commands.
* **Swing tips reach their targets.**  A tip in the air moves in its leg frame straight
  toward the commanded tip at ``swing_speed``; it touches down (and its contact flag goes
  up) where its path meets the ground -- a mode-3 tip aimed at a point on the ground
  lands exactly there.  A tip aimed above the ground hovers until the automaton's
  landing search lowers its target.  Tips in modes 1-2 never go below the ground.

Limits: planar (no pitch, no roll, flat ground only: the probes report the ground's
depth); no dynamics (no inertia, no tipping over, no computed support forces: the
weight is shared equally by the stance legs); the legs' stiffness is isotropic and equal;
static = kinetic friction.  No rclpy or pybullet here.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fcp_gait_ros.core import kinematics, modes
from fcp_gait_ros.core.body_mass import total_mass
from fcp_gait_ros.core.frames import Side, backward_sign, leg_axes, leg_origin
from fcp_gait_ros.core.lockstep import leg_ids
from fcp_gait_ros.core.messages import LegCommand, LegState

__all__ = ["KinematicPlant", "DEFAULT_TRACKING", "DEFAULT_SWING_SPEED", "default_yaw_spring",
           "leg_stiffness", "friction_force_cap", "batch_forward", "batch_inverse"]

#: Fraction of the step to the stance legs' equilibrium the body makes per tick.
DEFAULT_TRACKING = 0.1
#: Speed of a swing tip relative to its trunk [m/s].
DEFAULT_SWING_SPEED = 1.0
#: Regularisation of the body step (keeps it defined with few legs on the ground).
DAMPING = 1e-6
#: A tip this close above the ground touches it [m].
CONTACT_TOLERANCE_M = 1e-9
#: The friction-limited equilibrium is solved by iteratively reweighted least squares;
#: it stops when no leg changes between holding and sliding, or after this many passes.
FRICTION_ITERATIONS = 30


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)])


def _lever_squared(cfg) -> float:
    """l^2: squared lever from motor 2 to P_target [m^2]."""
    target = modes.target_point(cfg.gait, Side.LEFT)
    return (math.hypot(float(target[0]), float(target[1])) - cfg.robot.link_lengths[0]) ** 2 \
        + float(target[2]) ** 2


def leg_stiffness(cfg) -> float:
    """Cartesian stiffness of a PD stance leg at its tip, K_p / l^2 [N/m] (eq. (1))."""
    return cfg.gait.kp / _lever_squared(cfg)


def friction_force_cap(cfg, stance_legs: int) -> float:
    """Coulomb limit of one stance tip's horizontal force [N]: mu * m g / (legs on the ground).

    mu is the tip's times the ground's friction coefficient (PyBullet multiplies them),
    m the simulated robot's mass (body_mass.total_mass), shared equally by the stance legs.
    """
    m = cfg.robot.materials
    mu = m.tip_friction * m.ground_friction
    return mu * total_mass(cfg) * cfg.sim.gravity_mps2 / max(1, stance_legs)


def default_yaw_spring(cfg) -> float:
    """k_y of the intersegment joints over the legs' Cartesian stiffness [m^2/rad^2].

    A PD leg (eq. (1), K_p per joint) is about K_p / l^2 stiff at its tip, l the lever
    from motor 2 to P_target; a yaw spring of k_y [N m/rad] bent by phi stores
    k_y phi^2 / 2, as much as a leg displaced by phi * sqrt(k_y l^2 / K_p).
    """
    return cfg.robot.intersegment.yaw_stiffness_nm_per_rad * _lever_squared(cfg) / cfg.gait.kp


# ----------------------------------------------------------------------------- batch IK / FK

def batch_forward(geom: kinematics.LegGeometry, angles: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """kinematics.forward for many legs at once: angles (m, 3), sigma (m,) = backward_sign."""
    t1, t2, t3 = angles[:, 0], angles[:, 1], angles[:, 2]
    radial = geom.l1 + geom.l2 * np.cos(t2) + geom.l3 * np.cos(t2 + t3)
    up = geom.l2 * np.sin(t2) + geom.l3 * np.sin(t2 + t3)
    return np.stack([sigma * (-np.sin(t1) * radial), np.cos(t1) * radial, -up], axis=1)


def batch_inverse(geom: kinematics.LegGeometry, targets: np.ndarray, sigma: np.ndarray,
                  previous_yaw: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """kinematics.inverse for many legs at once: (angles (m, 3), clamped (m,)).

    The same arithmetic, element by element (test/test_core_harness.py checks it against
    kinematics.inverse).
    """
    p = np.asarray(targets, dtype=float)
    m = p.shape[0]
    prev = np.zeros(m) if previous_yaw is None else np.asarray(previous_yaw, dtype=float)
    prev = np.where(np.isfinite(prev), prev, 0.0)
    lo, hi = np.asarray(geom.lower), np.asarray(geom.upper)
    finite = np.all(np.isfinite(p), axis=1)
    p = np.where(finite[:, None], p, 0.0)
    big = np.max(np.abs(p), axis=1, keepdims=True)
    p = np.where(big > kinematics._HUGE_M, p / np.maximum(big, 1.0) * kinematics._HUGE_M, p)
    x_back, y, z = sigma * p[:, 0], p[:, 1], p[:, 2]
    horizontal = np.hypot(x_back, y)
    t1 = np.where(horizontal > 1e-9, np.arctan2(-x_back, y), prev)
    t1c = np.minimum(np.maximum(t1, lo[0]), hi[0])
    clamped = ~((lo[0] <= t1) & (t1 <= hi[0]))
    t1 = t1c
    radial = -np.sin(t1) * x_back + np.cos(t1) * y
    rho, up = radial - geom.l1, -z
    reach_max, reach_min = geom.l2 + geom.l3, abs(geom.l2 - geom.l3)
    dist = np.hypot(rho, up)
    out = (dist > reach_max) | (dist < reach_min)
    clamped |= out
    scale = np.where(dist > reach_max, reach_max, reach_min) / np.maximum(dist, 1e-12)
    tiny = dist <= 1e-12
    rho = np.where(out, np.where(tiny, reach_min, rho * scale), rho)
    up = np.where(out, np.where(tiny, 0.0, up * scale), up)
    cos_knee = (rho * rho + up * up - geom.l2 ** 2 - geom.l3 ** 2) / (2.0 * geom.l2 * geom.l3)
    t3 = -np.arccos(np.clip(cos_knee, -1.0, 1.0))
    t2 = np.arctan2(up, rho) - np.arctan2(geom.l3 * np.sin(t3), geom.l2 + geom.l3 * np.cos(t3))
    t2 = np.where(t2 > math.pi, t2 - 2.0 * math.pi, np.where(t2 <= -math.pi, t2 + 2.0 * math.pi, t2))
    angles = np.stack([t1, t2, t3], axis=1)
    angles = np.where(finite[:, None], angles, np.stack([prev, np.zeros(m), -np.ones(m)], axis=1))
    clipped = np.minimum(np.maximum(angles, lo), hi)
    limited = np.any(np.abs(clipped - angles) > 1e-12, axis=1)
    return clipped, clamped | limited | ~finite


class KinematicPlant:
    """Planar chain of N trunks with 2N ideal legs (see module docstring)."""

    def __init__(self, cfg, tracking: float = DEFAULT_TRACKING,
                 swing_speed: float = DEFAULT_SWING_SPEED, yaw_spring: float | None = None,
                 friction: bool = True):
        if not 0.0 < tracking <= 1.0:
            raise ValueError(f"tracking must lie in (0, 1], got {tracking}")
        if swing_speed <= 0.0:
            raise ValueError(f"swing_speed must be positive, got {swing_speed}")
        if yaw_spring is not None and yaw_spring < 0.0:
            raise ValueError(f"yaw_spring must not be negative, got {yaw_spring}")
        self.cfg = cfg
        self.n = n = cfg.robot.segments
        self.tracking = tracking
        self.swing_speed = swing_speed
        self.swing_step = swing_speed * cfg.sim.control_dt_s
        self.yaw_spring = default_yaw_spring(cfg) if yaw_spring is None else float(yaw_spring)
        self.friction = bool(friction)
        self.stiffness = leg_stiffness(cfg)                       # N/m per stance leg
        self.geometry = kinematics.LegGeometry.from_robot(cfg.robot)
        self.w, self.l = cfg.robot.half_width_m, cfg.robot.joint_offset_m
        self.height = cfg.gait.control_area.lz_m / 2.0          # leg origin above tip centres
        self.ids = leg_ids(n)
        self.sides = [side for _, side in self.ids]
        self.trunk_of = np.array([segment - 1 for segment, _ in self.ids])
        self.sigma = np.array([backward_sign(side) for side in self.sides])
        # C_i^s -> B_i: p_trunk = diag * p + origin (leg_axes are diagonal, self-inverse).
        self.diag = np.array([np.diag(leg_axes(side)) for side in self.sides])
        self.origin = np.array([leg_origin(side, self.w) for side in self.sides])
        # Configuration: head (x, y, yaw) and phi_2..phi_N (phi[0] unused, always 0).
        self.head = np.zeros(3)
        self.phi = np.zeros(n)
        self._update_chain()
        legs = 2 * n
        self.stance = np.ones(legs, dtype=bool)
        self.tip_leg = np.tile(modes.initial_tip(cfg.gait), (legs, 1))   # swing tips, leg frame
        self.tip_world = self._leg_to_world(self.tip_leg)
        self.tip_world[:, 2] = 0.0
        self.commands: list[LegCommand] | None = None
        self.slips, self.slip_m = 0, 0.0                          # legs x ticks slipping, distance
        self.friction_slips, self.friction_slip_m = 0, 0.0        # ... of those, over the friction cap
        self._refresh()

    # ------------------------------------------------------------------ chain
    def _update_chain(self) -> None:
        """Trunk yaws, centres and joints from the configuration (head pose, phi)."""
        self.yaw = self.head[2] + np.cumsum(self.phi)
        u = np.stack([np.cos(self.yaw), np.sin(self.yaw)], axis=1)
        self.centre = np.zeros((self.n, 2))
        self.joint = np.zeros((self.n, 2))                      # joint[i]: between i-1 and i
        self.centre[0] = self.head[:2]
        for i in range(1, self.n):
            self.joint[i] = self.centre[i - 1] - self.l * u[i - 1]
            self.centre[i] = self.joint[i] - self.l * u[i]
        c, s = u[:, 0], u[:, 1]
        self.rot2 = np.stack([np.stack([c, -s], 1), np.stack([s, c], 1)], 1)   # (n, 2, 2)

    def intersegment_yaw(self, segment: int) -> float:
        """phi_i of the joint between trunks i-1 and i (> 0: the fore trunk turned right)."""
        return float(self.phi[segment - 1]) if segment > 1 else 0.0

    # ------------------------------------------------------------------ frames (all legs)
    def _leg_to_world(self, p_leg: np.ndarray) -> np.ndarray:
        p_trunk = self.diag * p_leg + self.origin
        rot = self.rot2[self.trunk_of]
        out = np.empty_like(p_trunk)
        out[:, :2] = np.einsum('mab,mb->ma', rot, p_trunk[:, :2]) + self.centre[self.trunk_of]
        out[:, 2] = p_trunk[:, 2] + self.height
        return out

    def _world_to_leg(self, p_world: np.ndarray) -> np.ndarray:
        rot = self.rot2[self.trunk_of]
        p_trunk = np.empty_like(p_world)
        p_trunk[:, :2] = np.einsum('mba,mb->ma', rot, p_world[:, :2] - self.centre[self.trunk_of])
        p_trunk[:, 2] = p_world[:, 2] - self.height
        return self.diag * (p_trunk - self.origin)

    def _tips_in_leg(self) -> np.ndarray:
        return np.where(self.stance[:, None], self._world_to_leg(self.tip_world), self.tip_leg)

    def _refresh(self) -> None:
        """Tips in their leg frames and their joint angles, after the plant moved; stance
        tips the body carried out of reach slip first."""
        tips = self._tips_in_leg()
        angles, clamped = batch_inverse(self.geometry, tips, self.sigma)
        slipping = np.nonzero(clamped & self.stance)[0]
        if slipping.size:
            self._slip(slipping, tips)
            tips = self._tips_in_leg()
            angles, clamped = batch_inverse(self.geometry, tips, self.sigma)
        self.tips, self.angles, self.clamped = tips, angles, clamped

    def tip_in_leg(self, j: int) -> np.ndarray:
        return self.tips[j].copy()

    # ------------------------------------------------------------------ plant API
    def leg_states(self, tick: int) -> list[LegState]:
        states = []
        nan3 = np.full(3, np.nan)
        probe = np.full(3, self.height)                  # flat ground under every candidate
        for j, (segment, side) in enumerate(self.ids):
            i = segment - 1
            states.append(LegState(
                tick=tick, segment=segment, side=side,
                joint_angles=self.angles[j].copy(), joint_velocities=np.zeros(3),
                tip_position=self.tips[j].copy(), contact=bool(self.stance[j]),
                normal_force=0.0, intersegment_yaw=self.intersegment_yaw(segment),
                intersegment_pitch=0.0,
                trunk_position=np.array([self.centre[i, 0], self.centre[i, 1], self.height]),
                trunk_orientation=_yaw_quat(float(self.yaw[i])),
                probe_depths=probe.copy() if segment == 1 else nan3.copy()))
        return states

    def apply_commands(self, commands: Sequence[LegCommand]) -> None:
        self.commands = list(commands)

    def step_tick(self) -> None:
        cmd_angles = np.array([c.desired_joint_angles for c in self.commands], dtype=float)
        mode = np.array([c.mode for c in self.commands])
        targets = batch_forward(self.geometry, cmd_angles, self.sigma)   # what the joints realise
        self._move_body(targets, self.stance & (mode == 4))
        tips = self._tips_in_leg()
        for j in range(2 * self.n):
            if mode[j] == 4:
                if not self.stance[j]:            # commanded stance in the air: drop onto the ground
                    self._land(j, tips[j])
                continue
            if self.stance[j]:                     # lift off
                self.tip_leg[j] = tips[j]
                self.stance[j] = False
            self._swing(j, targets[j], landing=mode[j] == 3)
        self._refresh()

    # ------------------------------------------------------------------ legs
    def _slip(self, legs: np.ndarray, tips: np.ndarray) -> None:
        """Stance tips dragged out of their leg's reach slide to the nearest reachable point
        on the ground (as a real foot slips)."""
        for j in legs:
            side, p = self.sides[j], tips[j]
            for _ in range(3):                     # reachable, and on the ground
                ik = kinematics.inverse(self.geometry, p, side)
                if not ik.clamped:
                    break
                p = self._one_leg_to_world(j, kinematics.forward(self.geometry, ik.angles, side))
                p[2] = 0.0
                p = self._one_world_to_leg(j, p)
            held = self._one_leg_to_world(j, p)
            held[2] = 0.0
            self.slip_m += float(np.linalg.norm(held - self.tip_world[j]))
            self.slips += 1
            self.tip_world[j] = held

    def _one_leg_to_world(self, j: int, p: np.ndarray) -> np.ndarray:
        i = self.trunk_of[j]
        t = self.diag[j] * p + self.origin[j]
        return np.array([*(self.rot2[i] @ t[:2] + self.centre[i]), t[2] + self.height])

    def _one_world_to_leg(self, j: int, p: np.ndarray) -> np.ndarray:
        i = self.trunk_of[j]
        xy = self.rot2[i].T @ (p[:2] - self.centre[i])
        return self.diag[j] * (np.array([xy[0], xy[1], p[2] - self.height]) - self.origin[j])

    def _swing(self, j: int, target: np.ndarray, landing: bool) -> None:
        start = self.tip_leg[j]
        d = target - start
        dist = float(np.linalg.norm(d))
        end = target.copy() if dist <= self.swing_step else start + d * (self.swing_step / dist)
        ground = self.height                       # leg-frame z of the ground (level trunks)
        if end[2] >= ground - CONTACT_TOLERANCE_M:
            if landing:                            # the path meets the ground: touch down there
                f = (ground - start[2]) / (end[2] - start[2]) if end[2] > start[2] else 1.0
                self._land(j, start + min(1.0, max(0.0, f)) * (end - start))
                return
            end[2] = ground - CONTACT_TOLERANCE_M  # modes 1-2: the tip stays above the ground
        self.tip_leg[j] = end

    def _land(self, j: int, tip_leg: np.ndarray) -> None:
        world = self._one_leg_to_world(j, tip_leg)
        world[2] = 0.0                             # flat ground at the tip-centre plane
        self.tip_world[j] = world
        self.stance[j] = True

    # ------------------------------------------------------------------ body
    def _move_body(self, targets: np.ndarray, pushing: np.ndarray) -> None:
        """``tracking`` of the step toward the stance legs' friction-limited equilibrium.

        Unknowns dq = (dx, dy, dyaw of the head, dphi_2..dphi_N).  A stance tip w fixed in
        the world is seen from trunk i at p = R_i^T (w - c_i); translating the head moves
        it by -R_i^T dt, turning the chain by dr about a point o (the head's centre for the
        head's yaw, joint k for phi_k, k <= i) by -dr J R_i^T (w - o).

        Each leg is a spring of stiffness k (``stiffness``) between its tip and its set
        point: after the step its residual r_j = lead_j - A_j dq pulls the tip with k r_j.
        Coulomb friction holds a tip only up to ``friction_force_cap`` (F): a leg whose
        spring force would exceed it slides, and then pushes the body with exactly F along
        r_j.  The equilibrium of those capped springs and the yaw springs minimises a Huber
        energy (quadratic up to |r_j| = F/k, linear beyond), solved here by iteratively
        reweighted least squares.  The sliding tips move ``tracking`` of their excess
        (|r_j| - F/k along r_j) in the world, as the body moves ``tracking`` of dq.
        """
        legs = np.nonzero(pushing)[0]
        if legs.size == 0:
            return
        n = self.n
        trunk = self.trunk_of[legs]
        tips = self._world_to_leg(self.tip_world)[legs]
        lead = (self.diag[legs] * (targets[legs] - tips))[:, :2]        # requested tip motion, B_i
        rt = np.transpose(self.rot2[trunk], (0, 2, 1))                   # R_i^T, (m, 2, 2)
        w = self.tip_world[legs, :2]
        a = np.zeros((legs.size, 2, n + 2))
        a[:, :, 0:2] = -rt
        pivots = np.concatenate([self.centre[:1], self.joint[1:]])       # o of head yaw, phi_2..N
        v = np.einsum('mab,mkb->mka', rt, w[:, None, :] - pivots[None, :, :])   # R^T (w - o)
        jv = np.stack([-v[..., 1], v[..., 0]], axis=-1)                  # J R^T (w - o)
        mask = np.arange(n)[None, :] <= trunk[:, None]                   # chain pivots before trunk i
        a[:, :, 2:] = -np.transpose(jv * mask[..., None], (0, 2, 1))
        h0 = DAMPING * np.eye(n + 2)
        g0 = np.zeros(n + 2)
        if n > 1 and self.yaw_spring > 0.0:                              # yaw_spring (phi + dphi)^2
            idx = np.arange(3, n + 2)
            h0[idx, idx] += self.yaw_spring
            g0[idx] -= self.yaw_spring * self.phi[1:]
        weight = np.ones(legs.size)
        cap = friction_force_cap(self.cfg, legs.size) / self.stiffness if self.friction else math.inf
        sliding = np.zeros(legs.size, dtype=bool)
        for _ in range(FRICTION_ITERATIONS):
            aw = a * weight[:, None, None]
            h = h0 + np.einsum('mai,maj->ij', aw, a)
            g = g0 + np.einsum('mai,ma->i', aw, lead)
            dq = np.linalg.solve(h, g)
            if not self.friction:
                break
            resid = lead - np.einsum('mai,i->ma', a, dq)
            norm = np.linalg.norm(resid, axis=1)
            now = norm > cap
            weight_new = np.where(now, cap / np.maximum(norm, 1e-300), 1.0)
            converged = np.array_equal(now, sliding) and np.allclose(weight_new, weight, rtol=1e-9, atol=0.0)
            sliding, weight = now, weight_new
            if converged:
                break
        if self.friction and sliding.any():
            excess = self.tracking * (norm[sliding] - cap)
            move_b = resid[sliding] / norm[sliding, None] * excess[:, None]     # in B_i
            move_w = np.einsum('mab,mb->ma', self.rot2[trunk[sliding]], move_b)
            self.tip_world[legs[sliding], :2] += move_w
            self.slips += int(sliding.sum())
            self.friction_slips += int(sliding.sum())
            dist = float(np.sum(excess))
            self.slip_m += dist
            self.friction_slip_m += dist
        dq = self.tracking * dq
        self.head += dq[:3]
        self.phi[1:] += dq[3:]
        self._update_chain()

    # ------------------------------------------------------------------ observation
    def trunk_poses(self) -> np.ndarray:
        out = np.zeros((self.n, 7))
        out[:, :2] = self.centre
        out[:, 2] = self.height
        out[:, 5] = np.sin(self.yaw / 2.0)
        out[:, 6] = np.cos(self.yaw / 2.0)
        return out

    def tip_world_positions(self) -> np.ndarray:
        return np.where(self.stance[:, None], self.tip_world, self._leg_to_world(self.tip_leg))
