# Model-based twin of perturbed_scenes: the scenario fig2_free_model hands the planner the dice's
# model (PnP in each view), and the planner is told K_hat's error box the samplers draw from
# (camera.K_hat_uncertainty: 5 % and 10 px; fig2_free_model's own 10 % / 20 px box is the one
# that contains eq. 38's error). Otherwise identical (same samplers and seed).
#
# Scenes, not only noise: the Fig. 2 scene with the object points, the initial camera and the
# sphere perturbed per run, random calibration errors around K, and a random noise level.
# Shows every sampler of the batch config (docs/batch.md).
format: 1
description: "Fig. 2 scene perturbed, dice model given: points, initial pose, obstacle, noise level, random K_hat errors"
base: fig2_free_model
runs: 200
seed: 7
closed_loop: true
overrides:
  camera:
    K_hat_uncertainty: {focal_rel: 0.05, principal_px: 10}   # what is known of K_hat's error: the sampled box
sample:
  noise_px: {uniform: [0.0, 2.0]}
  calibration_error: 0.0            # start from the true K ...
  focal_error: 0.05                 # ... focal lengths times 1 + U(-5 %, 5 %)
  principal_error_px: 10.0          # principal point + U(-10, 10) px per axis
  points_m: 0.005                   # each object point moved by U(-5, 5) mm per axis
  initial_position_m: 0.02          # initial camera center moved by U(-2, 2) cm per axis
  initial_rotation_deg: 5.0         # and turned by U(-5, 5) deg about a random axis
  obstacle_position_m: 0.01         # sphere center moved by U(-1, 1) cm per axis
  obstacle_radius_m: {choice: [0.03, 0.04, 0.05]}
