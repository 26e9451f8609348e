# The paper's values of the parameters where config/fcp_gait.yaml deviates from Table II.
# Use it as an overlay:  fcp-launch --params config/paper.yaml ...
# (or load_config(overlays=["config/paper.yaml"])).  Why each deviation exists:
# docs/paper-notes.md.
# The tips' contact sensor (sim.contact_sensing) is a model of the simulator, on which the
# paper is silent, and stays as shipped.
/**:
  ros__parameters:
    robot:
      intersegment:
        pitch_stiffness_nm_per_rad: 150.0   # k_p of Table II (shipped: 300, "Load sharing")
        yaw_stiffness_nm_per_rad: 10.0   # k_y of Table II (shipped: 600, "Yaw springs")
      materials:                   # not in the paper: rigid tips (shipped: compliant, "Compliant tips")
        tip_contact_stiffness_n_per_m: 0.0
        tip_contact_damping_ns_per_m: 0.0
    gait:
      control_area:
        lz_m: 0.4                  # L_z of Table II (shipped: 0.45, "Load sharing")
      allocation:
        front_x_m: 0.5             # X_fr of Table II (shipped: 0.35, "Cycle budget")
        reach_timeout_s: 0.0       # not in the paper: wait for P_new_1 for ever (shipped 2.0)
      propulsion:                  # Delta_1 of VI.B (shipped: 0.008 / 0.016 / 0.004, "Stance")
        straight_m: 0.02
        turn_fast_m: 0.04
        turn_slow_m: 0.01
        heading_gain_m_per_rad: 0.0   # the paper's open loop (shipped 0.015, "Heading")
      steering:                    # the paper's open loop (shipped: tracked, "Heading tracking")
        heading_tracking: false
        delta_relay: touchdown     # V.B: Delta_i := Delta_(i-1) at touchdown
        rest_when_stopped: false
        rest_landing: point        # (with rest_when_stopped) a leg in the air lands on P_new_i (shipped: below, "Stop")
      lift_when_fore_ready: false  # Fig. 7: leave on the rear Contact, wait at P_up
      fore_ready_timeout_s: 0.0    # not in the paper (shipped 2.0)
      kd_at_rest: 0.0              # (with rest_when_stopped) eq. (1)'s K_d at rest too (shipped 7.0, "Stop")
      midair_timeout_s: 0.0        # Fig. 7: wait at P_up until the fore tip enters Area 1 (shipped 2.0, "Midair timeout")
      landing:
        approach_height_m: 0.0     # not in the paper: straight at P_new_i (shipped 0.02)
      stance:                      # eq. (5) literally: P_i = the measured tip
        hold_support: false
        brace_at_target: false
        propel_in_single_stance: true
        load_gain_m: 0.0           # not in the paper: no load sharing (shipped 0.0005)
        load_single_stance_factor: 1.0
