"""Occlusion in the rendered loop: a sphere hides a dot, the tracker loses it, the summary says so."""

import numpy as np

from vsplan.sim.outcome import occlusion
from vsplan.sim.simulation import simulate
from vsplan.systems.free_camera import occluded

#: Six discs on the table seen from above; the camera moves 8 cm along W x toward the desired
#: view (classic IBVS: no plan to certify, a nearly straight path) under a 16 mm sphere that the
#: sight line to disc 2 crosses on the way (when the camera is 22-58 mm from the goal).
SCENE = {
    "format": 1, "name": "occlusion",
    "target": {"points": [[-0.10, -0.08, 0.0], [0.10, -0.08, 0.0], [0.10, 0.08, 0.0],
                          [-0.10, 0.08, 0.0], [0.0, 0.0, 0.0], [0.04, -0.03, 0.0]]},
    "cameras": {"desired": {"position": [0.0, 0.0, 0.45], "target": [0.0, 0.0, 0.0], "up": [1, 0, 0]},
                "initial": {"position": [0.08, 0.0, 0.45], "target": [0.08, 0.0, 0.0], "up": [1, 0, 0]}},
    "obstacles": [{"center": [0.0733, 0.0444, 0.2], "radius": 0.008}],
    "robot": {"mode": "arm", "base_position": [-0.45, 0.0, 0.0]},
    "controller": {"reference": "goal"},
    "duration_s": 2.5,
}


def test_occlusion_of_a_camera_path_by_hand():
    # Camera at x = 0, 1, 2, 3, height 2; point 0 at the origin, point 1 at (0, 5, 0); a sphere
    # of radius 0.3 at (1, 0, 1). The sight line to point 0 passes |2 - x| / sqrt(x^2 + 4) from
    # the sphere's center: 1, 0.447, 0 and 0.277, so it is inside the sphere from x = 2 and
    # x = 3; the sight line to point 1 passes 1.2 away or more.
    X = np.tile(np.eye(4), (4, 1, 1))
    X[:, 0, 3] = [0.0, 1.0, 2.0, 3.0]
    X[:, 2, 3] = 2.0
    points = np.array([[0.0, 0.0, 0.0], [0.0, 5.0, 0.0]])
    sphere = np.array([[1.0, 0.0, 1.0, 0.3]])
    assert occlusion(X, points, sphere) == {"frames_with_occluded_points": 2, "occluded_points": [0]}
    sphere[0, 3] = 0.25   # 0.277 is outside now: only x = 2
    assert occlusion(X, points, sphere)["frames_with_occluded_points"] == 1
    assert occlusion(X, points, np.zeros((0, 4))) == {"frames_with_occluded_points": 0,
                                                       "occluded_points": []}


def test_a_rendered_sphere_hides_a_dot_and_the_tracker_loses_it(tmp_path):
    summary = simulate(SCENE, tmp_path)
    log = np.load(tmp_path / "log.npz")
    # The sphere hides disc 2, and only it, for about a second.
    assert summary["occluded_points"] == [2]
    centers = log["X_DC"][:, :3, 3]
    hidden = np.array([occluded(c, log["points_D"], log["obstacles"])[2] for c in centers])
    assert 20 <= summary["frames_with_occluded_points"] == hidden.sum() <= 40
    # Wholly hidden: the sight line passes the sphere's center closer than its radius less the
    # disc's radius scaled to the sphere's distance (6.5 mm x 0.25 / 0.45). Then the dot is not
    # seen (the logged features are one frame late); near the limb it is partly seen.
    inner = log["obstacles"] - [0.0, 0.0, 0.0, 0.0036]
    wholly = np.array([occluded(c, log["points_D"], inner)[2] for c in centers])
    assert wholly.sum() >= 10
    lost = log["valid"] < 0.5
    assert lost[1:][wholly[:-1], 2].all()
    assert summary["features_lost"] == 1 and summary["frames_with_lost_features"] >= wholly.sum()
    assert "feature(s) 2 lost" in summary["reason"]
    # The other dots are never lost and their features sit on their dots; dot 2's, while it is
    # seen, within the tracker's consistency tolerance (a part of it behind the limb): it never
    # takes another blob (its neighbors are 50 px away or more). It comes back at the end.
    error = np.linalg.norm(log["features_px"][1:] - log["points_px"][:-1], axis=2)
    others = [0, 1, 3, 4, 5]
    assert not lost[:, others].any() and np.max(error[:, others]) < 1.0
    assert np.max(error[~lost[1:, 2], 2]) < 4.0
    assert not lost[-10:].any()
