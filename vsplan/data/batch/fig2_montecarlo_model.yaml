# Model-based twin of fig2_montecarlo: the scenario fig2_free_model hands the planner the dice's
# model (PnP in each view). Otherwise identical (noise seeds, K_hat of eq. 38, closed loop).
#
# Monte-Carlo version of the paper's Fig. 2: the scenario fig2_free (three dice, one sphere, the
# free-flying camera with analytic projection) with uniform noise of half-width 1 px on the taught
# points and the coarse K_hat of eq. 38, varying only the noise seed. Plan, then close the loop;
# success = final pose within 5 mm and 0.5 deg, no feature lost, the camera center outside the
# sphere. Results and the command that reproduces them: docs/batch.md.
format: 1
description: "Paper Fig. 2, Monte-Carlo over the noise seed, dice model given: noise 1 px, K_hat of eq. 38, free camera"
base: fig2_free_model
runs: 1000
seed: 2009
closed_loop: true
mode: free
sample:
  noise_px: 1.0           # the paper's noise (fig2_free has it too; stated here for the record)
  calibration_error: 1.0  # K_hat = K + 1.0 (eq. 38 - eq. 37) = eq. 38
