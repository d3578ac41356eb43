# The arm's Fig. 2 (fig2_model: rendered, dice model given, noise 1 px, K_hat of eq. 38) with the
# initial camera pose perturbed in every run: center + U(-2, 2) cm per axis, turned by
# U(-3, 3) deg about a random axis (the arm is taught there by IK). A run succeeds, or is
# refused before moving with a reason; it never moves into a collision. Results: docs/batch.md.
format: 1
description: "Paper Fig. 2 on the arm, dice model given, initial pose moved by U(-2, 2) cm and U(-3, 3) deg"
base: fig2_model
runs: 100
seed: 93
closed_loop: true
mode: arm
sample:
  noise_px: 1.0
  calibration_error: 1.0
  initial_position_m: 0.02      # initial camera center + U(-2, 2) cm per axis (W)
  initial_rotation_deg: 3.0     # turned by U(-3, 3) deg about a random axis
