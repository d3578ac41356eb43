# A rotation of 0.9 pi about the optical axis in front of a planar target (six dark discs on the
# table): planning plus tracking turns the camera in place. Free camera.
format: 1
description: "0.9 pi about the optical axis, planar target: track the plan (turns in place), free camera"
target:
  points: [[-0.10, -0.08, 0.0], [0.10, -0.08, 0.0], [0.10, 0.08, 0.0], [-0.10, 0.08, 0.0],
           [0.0, 0.0, 0.0], [0.04, -0.03, 0.0]]
  normal: [0.0, 0.0, 1.0]
  scale_points: [0, 1]
cameras:
  desired: {position: [0.0, 0.0, 0.45], target: [0.0, 0.0, 0.0], up: [1.0, 0.0, 0.0]}
  initial: {position: [0.0, 0.0, 0.45], target: [0.0, 0.0, 0.0], up: [1.0, 0.0, 0.0], roll_deg: 162.0}
obstacles: []
camera:
  noise_px: 1.0
  seed: 0
robot:
  mode: free
controller:
  reference: plan
  tracking_time_s: 8.0
duration_s: 12.0
