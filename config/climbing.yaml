# Climbing overlay (issue 6, stairs): `fcp-launch --scenario stairs --params config/climbing.yaml`.
# Laid over config/fcp_gait.yaml. Measured in docs/results.md ("Climbing overlay") and
# docs/tuning.md; every value is explained in docs/paper-notes.md ("Load sharing").
# It climbs the three 0.2 m steps with all 10 trunks, but it misses the flat floor's relay
# error (p95 0.053 m > 0.05 m), so it is not the default.
/**:
  ros__parameters:
    robot:
      intersegment:
        pitch_stiffness_nm_per_rad: 300.0   # k_p: paper 150
        yaw_stiffness_nm_per_rad: 600.0     # k_y: paper 10, default 150
      materials:
        tip_contact_stiffness_n_per_m: 10000.0   # compliant rubber tips
        tip_contact_damping_ns_per_m: 400.0
    gait:
      control_area:
        lz_m: 0.45                 # L_z: paper 0.4; the trunk is held 0.225 m above its contacts, clear of a 0.2 m riser
      stance:
        load_gain_m: 0.0005        # load sharing on

