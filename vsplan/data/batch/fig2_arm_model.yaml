# Arm-mode (rendered) twin of fig2_montecarlo_model: the scenario fig2_model (the UR5 with its
# eye-in-hand camera, rendered images, the dice's model handed to the planner) at the paper's
# noise (1 px) and K_hat of eq. 38, varying only the noise seed. Every plan is checked for the
# whole arm before it moves (vsplan/sim/arm_check.py) and replanned around what the check finds
# (vsplan/sim/replan.py). Results and the command that reproduces them: docs/batch.md.
format: 1
description: "Paper Fig. 2 on the arm (rendered), dice model given: noise 1 px, K_hat of eq. 38, 100 noise seeds"
base: fig2_model
runs: 100
seed: 2009
closed_loop: true
mode: arm
sample:
  noise_px: 1.0
  calibration_error: 1.0
