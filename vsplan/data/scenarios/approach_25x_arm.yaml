# A 2.5x approach with the rendered arm: six discs on the table (the corners of a 12 x 9 cm
# rectangle, its center and one more point) seen from above, the camera 0.60 m above them at
# first and 0.24 m in the desired view, with a 20 degree roll between the two. The dots' image
# grows 2.5 times: the tracker's association (optimal, gated, checked for consistency with the
# motion of the others) must follow the change of scale without swapping two dots.
format: 1
description: "2.5x approach: desired view 2.5 times closer than the initial one, 20 deg roll, arm, rendered images"
target:
  points: [[-0.06, -0.045, 0.0], [0.06, -0.045, 0.0], [0.06, 0.045, 0.0], [-0.06, 0.045, 0.0],
           [0.0, 0.0, 0.0], [0.03, -0.02, 0.0]]
  normal: [0.0, 0.0, 1.0]
  scale_points: [0, 1]   # two discs 0.12 m apart: the CAD distance that fixes the scale
  model: true            # a known (planar) marker board: each view's pose from PnP
cameras:
  initial: {position: [0.0, 0.0, 0.60], target: [0.0, 0.0, 0.0], up: [1.0, 0.0, 0.0], roll_deg: 20.0}
  desired: {position: [0.0, 0.0, 0.24], target: [0.0, 0.0, 0.0], up: [1.0, 0.0, 0.0]}
obstacles: []
camera:
  noise_px: 1.0
  seed: 0
robot:
  mode: arm
  base_position: [-0.40, 0.0, 0.0]   # 0.75 m above the table is out of reach from further away
controller:
  reference: plan
  tracking_time_s: 6.0
duration_s: 10.0
