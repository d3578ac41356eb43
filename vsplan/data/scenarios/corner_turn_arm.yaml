# The corner turn of vsplan/data/corner_turn.yaml in closed loop: a 0.9 pi turn about the optical
# axis with five dark discs near the top-left corner of the desired image. The straight rotation
# (gamma = 1) would sweep them out of the image; the plan frees the rotation (gamma = 2). Arm, rendered images.
format: 1
description: "0.9 pi turn with the target in an image corner: track the freed-rotation plan (gamma = 2), arm, rendered images"
target:
  points: [[0.291667, 0.29375, 0.0], [0.308333, 0.30875, 0.0], [0.308333, 0.27875, 0.0],
           [0.275, 0.30875, 0.0], [0.271667, 0.27875, 0.0]]
  normal: [0.0, 0.0, 1.0]
  disc_radius: 0.004
  scale_points: [0, 1]
cameras:
  desired: {position: [0.0, 0.0, 0.5], target: [0.0, 0.0, 0.0], up: [1.0, 0.0, 0.0]}
  initial: {position: [0.0, 0.0, 0.5], target: [0.0, 0.0, 0.0], up: [1.0, 0.0, 0.0], roll_deg: 162.0}
obstacles: []
camera:
  noise_px: 0.0
  seed: 0
planner:
  rotation_degree: 2
robot:
  mode: arm
  base_position: [-0.45, 0.0, 0.0]
controller:
  reference: plan
  tracking_time_s: 8.0
duration_s: 30.0
