# Arm-mode (rendered) twin of perturbed_scenes_model: the scenario fig2_model (the UR5 with its
# eye-in-hand camera, rendered images, the dice's model handed to the planner) with the scene
# perturbed per run as perturbed_scenes_model perturbs it, but for the object points (arm runs
# render the base's dice, so their dots cannot move): random calibration errors around K (told
# to the planner as the box they are drawn from), a random noise level, the initial camera moved
# and turned, the sphere moved and resized. Every plan is checked for the whole arm before it
# moves and replanned around what the check finds. Results: docs/batch.md.
format: 1
description: "Fig. 2 scene perturbed, on the arm (rendered), dice model given: initial pose, obstacle, noise level, random K_hat errors"
base: fig2_model
runs: 100
seed: 7
closed_loop: true
mode: arm
overrides:
  camera:
    K_hat_uncertainty: {focal_rel: 0.05, principal_px: 10}   # what is known of K_hat's error: the sampled box
sample:
  noise_px: {uniform: [0.0, 2.0]}
  calibration_error: 0.0            # start from the true K ...
  focal_error: 0.05                 # ... focal lengths times 1 + U(-5 %, 5 %)
  principal_error_px: 10.0          # principal point + U(-10, 10) px per axis
  initial_position_m: 0.02          # initial camera center moved by U(-2, 2) cm per axis
  initial_rotation_deg: 5.0         # and turned by U(-5, 5) deg about a random axis
  obstacle_position_m: 0.01         # sphere center moved by U(-1, 1) cm per axis
  obstacle_radius_m: {choice: [0.03, 0.04, 0.05]}
