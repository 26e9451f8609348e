# fcp_gait_ros parameters, as a ROS 2 parameter file. Every node of the graph reads this
# file; `fcp-launch --param gait.kp:=500.0` (or --ros-args -p on a single node) overrides
# one value. Units are SI; the suffix of a name says its unit.
#
# Paper: S. Inagaki, T. Niwa, T. Suzuki, "Follow-the-Contact-Point Gait Control of
# Centipede-Like Multi-Legged Robot to Navigate and Walk on Uneven Terrain".
# Table I = robot.*  (dimensions and masses), Table II = gait.* and robot.intersegment.*.
# Every deviation from the paper is marked "deviation" and explained in docs/paper-notes.md.
/**:
  ros__parameters:
    robot:
      segments: 10                 # N (Table II), any N >= 3
      trunk:                       # Table I: 0.40 x 0.20 x 0.05 m, 3.0 kg
        width_m: 0.40              # lateral
        depth_m: 0.20              # longitudinal
        height_m: 0.05
        mass_kg: 3.0
      link1:                       # Table I: 0.2 x 0.04 x 0.04 m, 0.9 kg (coxa, motor 1 = yaw)
        length_m: 0.2
        width_m: 0.04
        height_m: 0.04
        mass_kg: 0.9
      link2:                       # Table I: 0.2 x 0.04 x 0.04 m, 0.9 kg (femur, motor 2 = pitch)
        length_m: 0.2
        width_m: 0.04
        height_m: 0.04
        mass_kg: 0.9
      link3:                       # Table I: 0.3 x 0.02 x 0.02 m, 0.35 kg (tibia, motor 3 = pitch)
        length_m: 0.3
        width_m: 0.02
        height_m: 0.02
        mass_kg: 0.35
      tip:                         # Table I: rubber sphere, radius 0.02 m, 0.017 kg
        radius_m: 0.02
        mass_kg: 0.017
      half_width_m: 0.15           # W (Table II): lateral offset of each leg origin from the centre line
      joint_offset_m: 0.175        # L (Table II): trunk centre to intersegment joint centre
      intersegment:                # passive pitch / yaw springs between trunks (Table II)
        pitch_stiffness_nm_per_rad: 300.0   # k_p. Deviation: paper 150 (docs/paper-notes.md, "Load sharing")
        pitch_damping_nms_per_rad: 10.0     # d_p
        yaw_stiffness_nm_per_rad: 600.0     # k_y. Deviation: paper 10 (docs/paper-notes.md, "Yaw springs")
        yaw_damping_nms_per_rad: 10.0       # d_y
        pitch_limit_rad: 0.8
        yaw_limit_rad: 0.8
      joint_lower_rad: [-1.45, -1.5, -2.8]  # motors 1..3 (angles defined in docs/kinematics.md)
      joint_upper_rad: [1.45, 2.8, 0.0]
      motor_torque_limit_nm: 150.0          # |tau_m| saturation of eq. (1); not in the paper
      materials:                   # section VI: aluminium links, rubber tips, asphalt ground
        tip_friction: 0.9          # PyBullet multiplies the two bodies' coefficients
        link_friction: 0.5
        ground_friction: 1.0
        tip_restitution: 0.2
        link_restitution: 0.1
        ground_restitution: 0.1
        tip_contact_stiffness_n_per_m: 10000.0   # rubber tip compliance; 0 = PyBullet's rigid contact ("Compliant tips")
        tip_contact_damping_ns_per_m: 400.0      # its damping; 0 with a rigid contact
    gait:                          # Table II and section III-V
      kp: 600.0                    # K_p of eq. (1) [N m/rad]
      kd: 10.0                     # K_d of eq. (1) [N m s/rad]
      kd_at_rest: 7.0              # K_d on the motors of a leg at rest (0 = kd; not in the paper, "Stop")
      control_area:                # A_i, cuboid L_x x L_y x L_z in C_i (section II)
        lx_m: 0.6
        ly_m: 0.5
        lz_m: 0.45                 # deviation: paper 0.4; the trunk is held 0.225 m above its contacts, clear of a 0.2 m riser
      midair_x_m: 0.05             # X_up: P_up = (+-X_up, Y_up, -Z_up)
      midair_y_m: 0.4              # Y_up
      midair_z_m: 0.1              # Z_up
      target_y_m: 0.375            # Y_tgt: P_target = (+-L_x/2, Y_tgt, L_z/2)
      end_line_x_m: 0.2            # X_end: End line of the end legs at x = +-X_end
      relay_offset_radius_m: 0.035 # R of eq. (4): a new contact point lies 2R behind the fore leg's
      allocation:                  # section V.A, Fig. 9 / Fig. 10 (first legs)
        front_x_m: 0.35            # X_fr: new contact point this far ahead of the leg origin. Deviation: paper 0.5 (docs/paper-notes.md, "Cycle budget")
        inner_y_m: 0.35            # Y_in: lateral coordinate of the inner leg's point in a turn
        outer_y_m: 0.3             # Y_out: lateral coordinate of the outer leg's point in a turn
        obstacle_clearance_m: 0.1  # H: the tip passes this high above a new point on an obstacle
        probe_spacing_m: 0.1       # the height probe looks this far apart beyond the forward point (not in the paper)
        reach_timeout_s: 2.0       # after this long in mode 2, P_new_1 is pulled into A_1's footprint (0 = wait for ever; not in the paper)
        hold_heading: false        # true: turn the points toward a reference heading (not in the paper; docs/paper-notes.md "Heading")
        turn_rate_rad_per_s: 0.1   # the reference heading's turn rate during left / right
      propulsion:                  # section V.B and VI.B (Delta_1); deviation: paper 0.02 / 0.04 / 0.01 ("Stance")
        straight_m: 0.008          # both sides, walking straight
        turn_fast_m: 0.016         # outer side when turning (right side for a left turn)
        turn_slow_m: 0.004         # inner side when turning
        heading_gain_m_per_rad: 0.015  # forward: Delta_1 -/+ this x heading error on the left / right (0 = the paper's open loop; docs/paper-notes.md "Heading")
      steering:                    # closed-loop steering (not in the paper; docs/paper-notes.md "Heading tracking")
        heading_tracking: true     # the first legs track the desired heading psi* with Delta_1 every tick (false = VI.B's open loop)
        delta_relay: every_tick     # touchdown (V.B) | every_tick | symmetric: every tick, only the speed part of Delta_1 goes tail-wards
        asymmetry_decay: 1.0       # every_tick: each segment passes on this fraction of its fore leg's Delta asymmetry
        rest_when_stopped: true    # a leg whose Delta_i is 0 does not leave stance: stop stops
        rest_hold: tip             # tip: hold the tip where it came to rest; footprint: its (x, y) only
        rest_landing: below        # below: at rest a leg in the air lands under its tip; point: on P_new_i clamped into A_i
        rest_yaw_hold_radius_m: 0.0  # at rest, a desired tip this close to the coxa axis keeps the measured yaw
        turn_allocation: true      # while r* != 0, P_new_1 as Fig. 9's turned pair
        turn_rate_rad_per_s: 0.1   # r* of the words left / right
        max_turn_rate_rad_per_s: 0.25  # a Twist's angular.z is clamped to +-this
        kp_m_per_rad: 0.02         # u = kp e + kd (r* - r) + kff r*;  Delta_1 = Delta -/+ u (left / right)
        kd_m_s_per_rad: 0.02
        kff_m_s_per_rad: 0.04
        max_asymmetry_m: 0.007     # |u| <= this
        max_error_rad: 0.5         # e in the P term clipped to +-this
        min_propulsion_m: 0.001    # a walking first leg's Delta_1 within [min, max]
        max_propulsion_m: 0.016
        rate_filter_s: 0.3         # low-pass of the sensed yaw rate (own attitude, differenced)
        asymmetry_slew_m_per_s: 0.014  # u changes at most this fast (0.007 m in 0.5 s)
        speed_table_mps: [0.096, 0.188, 0.249, 0.346]  # measured: the body's speed on flat ground, 8-25 s, median of 4 seeds (docs/paper-notes.md, "Speed table")
        speed_table_delta_m: [0.002, 0.004, 0.006, 0.008]
      stance:                      # mode 4 on a dynamic body (docs/paper-notes.md, "Stance")
        hold_support: true         # hold the leg origin L_z/2 above the contact along gravity
        support_rate_m: 0.002      # per tick, the held height moves toward L_z/2 by at most this
        brace_at_target: true      # a tip at or behind P_target is pulled back toward P_target ...
        brace_max_lead_m: 1.0      # ... by a set point at most this far ahead of it
        propel_in_single_stance: false  # a leg whose coupled leg swings only holds (not in the paper)
        load_gain_m: 0.0005        # load sharing (not in the paper; docs/paper-notes.md "Load sharing"): 0 = off.
                                   # Per tick, the held depth moves by this x the relative load error ...
        load_target_n: 36.0        # ... toward carrying this normal force (robot weight / 2N) ...
        load_height_rate: 0.01     # ... and back toward L_z/2 by this fraction of the difference
        load_filter: 0.1           # weight of a tick's normal force reading in the filtered load, (0, 1]
        load_extend_m: 0.15        # the held depth stays within L_z/2 + this ...
        load_retract_m: 0.08       # ... and L_z/2 - this
        load_single_stance_factor: 3.0  # a leg whose coupled leg is not in mode 4 aims at this x load_target_n
      landing:                     # mode 3 once P_new_i is reached without touchdown
        search_speed_mps: 0.3      # the target then goes down along gravity at this speed
        max_search_m: 0.15         # at most this far below P_new_i
        approach_height_m: 0.02    # legs 2..N approach P_new_i from this high above it (0 = straight at it; not in the paper)
      midair_tolerance_m: 0.03     # mode 1 -> 2 when |tip - P_up| is below this (not in the paper)
      lift_when_fore_ready: true   # leave mode 4 only when the fore contact point is in reach (not in the paper)
      fore_ready_timeout_s: 2.0    # ... or after waiting this long for it with the exit otherwise due (0 = wait for ever)
      fore_ready_latch: false      # ... and that wait, once over, stays over until the leg leaves stance (measured on stairs, not shipped: docs/paper-notes.md)
      midair_timeout_s: 2.0        # legs 2..N: after this long at P_up with the fore leg standing, approach its point clamped into A_i (0 = wait for ever; not in the paper, "Midair timeout")
      in_mode_4_guard: partner_in_stance   # partner_in_stance | literal (docs/paper-notes.md)
    operator:                      # operator node (sections V.A, V.B)
      initial_command: forward     # forward | left | right | stop, in force before any teleop input
      twist_deadband: 0.01         # |angular.z| [rad/s] and linear.x [m/s] up to this count as zero (/cmd_vel)
      default_speed_mps: 0.346     # forward / left / right walk at this speed, the table's fastest (Delta_1 0.008 m; with gait.steering.heading_tracking)
      twist_reject_linear_mps: 5.0         # |linear.x| above this is refused as absurd (below it, clamped to the speed table)
      twist_reject_angular_rad_per_s: 5.0  # |angular.z| above this is refused (below it, clamped to max_turn_rate)
    sim:
      physics_dt_s: 0.001          # section VI: dynamics step 1 ms
      control_dt_s: 0.01           # section VI: controller sampling 10 ms
      gravity_mps2: 9.81
      solver_iterations: 50
      structure: chain             # chain: one multibody (N <= 12); segments: one per segment + fixed constraints
      contact_force_threshold_n: 1.0   # a tip is "in contact" above this normal force
      contact_sensing: tick_mean     # last_step | tick_mean: the tip force sensor (docs/simulation.md)
      command_deadline_s: 1.0      # wall-clock wait for a leg's command before reusing its last one
      neighbour_deadline_s: 1.0    # wall-clock wait of a leg node for its neighbours' messages
      lockstep_messages: on_change # on_change: Contact and In-Mode-4 when they change; every_tick: all, every tick
      fore_position: in_command    # in_command: a leg's position for its rear leg rides in its LegCommand; topic: its own message
      pose_publish_period_ticks: 5     # trunk poses at 20 Hz
      marker_publish_period_ticks: 10  # markers at 10 Hz
      tf_publish_period_ticks: 10      # /tf (odom -> trunk_1, every moving joint) at 10 Hz
      joint_state_publish_period_ticks: 10  # /joint_states at 10 Hz
      imu_publish_period_ticks: 5      # the head trunk's IMU (/fcp/head/imu) at 20 Hz
      perturbation:                # the initial state of a run, perturbed reproducibly (fcp-launch --perturb-seed)
        seed: 0                    # 0: the nominal start of section VI.A; S > 0: the perturbation drawn from seed S
        position_m: 0.003          # the robot's start position moves by up to this in x and y
        yaw_rad: 0.003             # ... its heading by up to this (0.17 deg)
        joint_rad: 0.005           # ... and every motor's initial angle by up to this
