# Monte-Carlo version of the paper's Fig. 2 with vsplan's defaults: the scenario fig2_free (three
# dice, one sphere, the free-flying camera with analytic projection) with uniform noise of
# half-width 1 px on the taught points and the coarse K_hat of eq. 38, varying only the noise
# seed, planned model-free as vsplan plans by default (an ambiguous estimate is refused, the
# margins are certified with the estimate's uncertainty). Plan; the certified plans close the
# loop; success = final pose within 5 mm and 0.5 deg, no feature lost, the camera center outside
# the sphere. fig2_montecarlo_paper plans the same seeds as the paper does (for the estimate,
# ambiguous or not). Results and the command that reproduces them: docs/batch.md.
format: 1
description: "Paper Fig. 2, Monte-Carlo over the noise seed, vsplan's defaults: noise 1 px, K_hat of eq. 38, free camera"
base: fig2_free
overrides:
  planner:
    on_ambiguity: refuse  # the defaults, which fig2_free leaves for the paper's practice
    uncertainty: robust
runs: 1000
seed: 2009
closed_loop: true
mode: free
sample:
  noise_px: 1.0           # the paper's noise (fig2_free has it too; stated here for the record)
  calibration_error: 1.0  # K_hat = K + 1.0 (eq. 38 - eq. 37) = eq. 38
