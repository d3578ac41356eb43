# The paper's Fig. 2 Monte-Carlo planned as the paper plans: the scenario fig2_free as shipped, for
# the estimate itself (planner.on_ambiguity: best, planner.uncertainty: nominal), with uniform
# noise of half-width 1 px on the taught points and the coarse K_hat of eq. 38, varying only the
# noise seed (the seeds of fig2_montecarlo). Its plans are certified for the estimated geometry,
# which two views of nine points at this noise do not pin: they measure what planning for the
# estimate costs, and are not certificates of the real run (fig2_montecarlo and
# fig2_montecarlo_model are). Results and the command that reproduces them: docs/batch.md.
format: 1
description: "Paper Fig. 2, Monte-Carlo over the noise seed, planned for the estimate as in the paper: noise 1 px, K_hat of eq. 38, free camera"
base: fig2_free
runs: 1000
seed: 2009
closed_loop: true
mode: free
sample:
  noise_px: 1.0           # the paper's noise (fig2_free has it too; stated here for the record)
  calibration_error: 1.0  # K_hat = K + 1.0 (eq. 38 - eq. 37) = eq. 38
