# The paper's values of the parameters where config/fcp_gait.yaml deviates from Table II.
# Use it as an overlay:  fcp-launch --params config/paper.yaml ...
# (or load_config(overlays=["config/paper.yaml"])).  Why each deviation exists:
# docs/paper-notes.md.
/**:
  ros__parameters:
    gait:
      allocation:
        front_x_m: 0.5             # X_fr of Table II (shipped: 0.35, "Cycle budget")
