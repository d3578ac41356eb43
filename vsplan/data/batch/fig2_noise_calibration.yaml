# How the Fig. 2 pipeline degrades with image noise and calibration error: a full factorial of
# noise half-width (px) x calibration error c, where K_hat = K + c (eq. 38 - eq. 37), so c = 1 is
# the paper's K_hat and c = 0 the true K. 40 noise seeds per cell (levels cycle over the run index).
format: 1
description: "Fig. 2 scene, free camera: noise 0-2 px x calibration error 0-2 (x eq. 38), plan + closed loop"
base: fig2_free
runs: 1000
seed: 38
closed_loop: true
sample:
  noise_px: {levels: [0.0, 0.5, 1.0, 1.5, 2.0]}
  calibration_error: {levels: [0.0, 0.5, 1.0, 1.5, 2.0]}
