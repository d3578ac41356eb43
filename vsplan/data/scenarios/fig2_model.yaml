# Paper Fig. 2 on the arm with the dice's model handed to the planner (target.model): the same
# scene as fig2, but the pose of each view comes from PnP on the dots' known positions (the
# paper's "CAD model of the object"), so the plan is metric and free of the two-view ambiguity.
#
# Paper Fig. 2: the three dice of Fig. 1 (faces 2, 3, 4) and a sphere between the initial and the
# desired camera. The planner gets the taught image points with uniform noise in [-1, 1] px and
# the coarse K_hat of eq. 38; the arm tracks the certified plan from rendered images with the
# image-based controller of Mezouar & Chaumette (2002).
# The desired view is chosen so that every dot faces the camera at less than 60 degrees (dots
# seen edge-on cannot be measured). The obstacle sits between the two cameras, 60 % of the way
# from the initial one, a little above the line between them (the straight line goes 11 mm into
# it); far enough along that the planner's certified detour keeps the arm's camera housing and
# wrist out of it too (arm runs) and passes on the side that keeps every dot in view.
format: 1
description: "Paper Fig. 2: arm, rendered images, the dice's model given (PnP): noise 1 px, K_hat of eq. 38, track the plan"
target:
  dice: paper
  scale_points: [0, 8]   # two dots 0.2 m apart: the CAD distance that fixes the scale
  model: true            # the dots' positions are known: the planner gets them as model_points
  viewing_angle: "off"   # the arm's sight check (true path, 71 deg) decides: docs/simulation.md says why
cameras:
  initial: {position: [-0.22, -0.25, 0.25], target: [0.0, 0.0, 0.03], roll_deg: 28.6}
  desired: {position: [-0.40, -0.02, 0.32], target: [0.0, 0.0, 0.03]}
obstacles:
  - {center: [-0.326, -0.112, 0.319], radius: 0.04}
camera:
  K_hat: [[430, 0, 338], [0, 275, 250], [0, 0, 1]]
  noise_px: 1.0
  seed: 0
  K_hat_uncertainty: {focal_rel: 0.1, principal_px: 20}   # what is known of K_hat's error (eq. 38 is within it): the plan's scale range holds the truth
planner:
  translation_degree: 2
  obstacle_clearance: 0.02
  uncertainty: nominal    # robust refuses seed 0 before moving: docs/simulation.md says why
robot:
  mode: arm
controller:
  reference: plan
  gain: 1.0
  tracking_time_s: 8.0
duration_s: 12.0
