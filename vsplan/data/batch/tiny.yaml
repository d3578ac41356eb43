# A small batch that runs in about ten seconds on two cores: the free-camera Fig. 2 scene with the
# paper's noise half-width (1 px) and K_hat of eq. 38, 20 noise seeds, plan and closed loop.
# `vsplan batch -o out/tiny` runs it (it is the default config).
format: 1
description: "Fig. 2 scene, free camera, noise 1 px, K_hat of eq. 38: 20 noise seeds"
base: fig2_free
runs: 20
seed: 0
closed_loop: true
