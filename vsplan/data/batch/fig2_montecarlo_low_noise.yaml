# Model-free plans that vsplan does certify: the scene of fig2_montecarlo (fig2_free, planned
# with vsplan's defaults: an ambiguous estimate is refused, the margins are certified with the
# estimate's uncertainty) at image noise low enough for the two views to pin the pose, with the
# true K and with the paper's K_hat (eq. 38). At the paper's 1 px every estimate of this narrow
# view is ambiguous (fig2_montecarlo certifies none), so this batch is where "success among
# certified model-free runs" has runs to count. K_hat's error box is declared (as in fig2_model),
# so that the certified scale range holds the truth with eq. 38 too. Noise half-width x
# calibration error is a full factorial, 125 noise seeds per cell. Results and the command:
# docs/batch.md.
format: 1
description: "Fig. 2, model-free with vsplan's defaults: noise 0.02-0.2 px x K / K_hat of eq. 38, free camera"
base: fig2_free
overrides:
  planner:
    on_ambiguity: refuse  # the defaults, which fig2_free leaves for the paper's practice
    uncertainty: robust
  camera:
    K_hat_uncertainty: {focal_rel: 0.1, principal_px: 20}  # what is known of K_hat's error (eq. 38 is within it)
runs: 1000
seed: 2010
closed_loop: true
mode: free
sample:
  noise_px: {levels: [0.02, 0.05, 0.1, 0.2]}
  calibration_error: {levels: [0.0, 1.0]}   # K_hat = K, or eq. 38
