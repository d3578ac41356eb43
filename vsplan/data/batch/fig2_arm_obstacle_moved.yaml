# The arm's Fig. 2 (fig2_model: rendered, dice model given, noise 1 px, K_hat of eq. 38) with the
# sphere's center moved by U(-2, 2) cm per axis in every run (issue 9: the arm scenario used to
# fail 5 mm away from its tuned position). A run succeeds, or is refused before moving with a
# reason; it never moves into a collision. Results: docs/batch.md.
format: 1
description: "Paper Fig. 2 on the arm, dice model given, sphere moved by U(-2, 2) cm per axis"
base: fig2_model
runs: 100
seed: 92
closed_loop: true
mode: arm
sample:
  noise_px: 1.0
  calibration_error: 1.0
  obstacle_position_m: 0.02     # sphere center + U(-2, 2) cm per axis (W)
