# The paper's values of the parameters where config/fcp_gait.yaml deviates from Table II.
# Use it as an overlay:  fcp-launch --params config/paper.yaml ...
# (or load_config(overlays=["config/paper.yaml"])).  Why each deviation exists:
# docs/paper-notes.md.
/**:
  ros__parameters:
    robot:
      intersegment:
        yaw_stiffness_nm_per_rad: 10.0   # k_y of Table II (shipped: 150, "Yaw springs")
    gait:
      allocation:
        front_x_m: 0.5             # X_fr of Table II (shipped: 0.35, "Cycle budget")
      propulsion:                  # Delta_1 of VI.B (shipped: 0.008 / 0.016 / 0.004, "Stance")
        straight_m: 0.02
        turn_fast_m: 0.04
        turn_slow_m: 0.01
        heading_gain_m_per_rad: 0.0   # the paper's open loop (shipped 0.015, "Heading")
      lift_when_fore_ready: false  # Fig. 7: leave on the rear Contact, wait at P_up
      stance:                      # eq. (5) literally: P_i = the measured tip
        hold_support: false
        brace_at_target: false
        propel_in_single_stance: true
