# Planning only (no closed loop) on the Fig. 2 scene: the efficiency benchmark's batch
# (scripts/benchmark_batch.py), about 0.1 s per run.
format: 1
description: "Fig. 2 scene, planning only: noise 1 px, K_hat of eq. 38, 100 noise seeds"
base: fig2_free
runs: 100
seed: 1
closed_loop: false
