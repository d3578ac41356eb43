import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsplan.errors import VsplanError
from vsplan.estimation import estimate
from vsplan.examples import K_HAT_PAPER, fig1_scene, planar_scene, random_scene
from vsplan.problem import problem_from_dict


def rotation_error_deg(R1, R2):
    return np.degrees(np.arccos(np.clip((np.trace(R1.T @ R2) - 1) / 2, -1, 1)))


@settings(max_examples=25, deadline=None)
@given(st.integers(8, 40), st.integers(0, 10_000))
def test_random_scenes_recover_pose_and_points(n, seed):
    scene = random_scene(n, seed)
    scene.scale_points = None
    d = scene.to_problem()
    d["planner"] = {"estimator": "essential"}  # some random scenes are nearly planar: auto may
    est = estimate(problem_from_dict(d))       # rightly take the homography (tested elsewhere)
    X = scene.X_DC_initial()
    truth_t = X.translation() / np.linalg.norm(X.translation())
    assert est.method == "essential"
    assert est.units == "normalized"
    assert rotation_error_deg(est.R_ini, X.rotation().matrix()) < 1e-3
    np.testing.assert_allclose(est.t_ini, truth_t, atol=1e-5)
    np.testing.assert_allclose(est.points_D, scene.points_D() / np.linalg.norm(X.translation()), atol=1e-4)
    assert est.reprojection_rms_px < 1e-3


def test_metric_scale_from_known_distance():
    scene = fig1_scene()
    est = estimate(problem_from_dict(scene.to_problem()))
    assert est.units == "m"
    np.testing.assert_allclose(est.t_ini, scene.X_DC_initial().translation(), atol=1e-6)
    np.testing.assert_allclose(est.points_D, scene.points_D(), atol=1e-6)


def test_noise_and_coarse_calibration_stay_close():
    scene = fig1_scene()
    est = estimate(problem_from_dict(scene.to_problem(noise_px=1.0, K_hat=K_HAT_PAPER, seed=3)))
    X = scene.X_DC_initial()
    assert rotation_error_deg(est.R_ini, X.rotation().matrix()) < 10
    assert np.linalg.norm(est.t_ini - X.translation()) < 0.2 * np.linalg.norm(X.translation())


def test_planar_scene_uses_homography():
    scene = planar_scene(rotation_only=False)
    est = estimate(problem_from_dict(scene.to_problem()))
    X = scene.X_DC_initial()
    assert est.method == "homography"
    assert "homography" in est.reason
    assert rotation_error_deg(est.R_ini, X.rotation().matrix()) < 1e-3
    np.testing.assert_allclose(est.t_ini, X.translation() / np.linalg.norm(X.translation()), atol=1e-5)


def test_pure_rotation_is_detected_and_assumptions_stated():
    scene = planar_scene(rotation_only=True)
    est = estimate(problem_from_dict(scene.to_problem(noise_px=0.5)))
    assert est.method == "rotation"
    np.testing.assert_allclose(est.t_ini, 0.0)
    assert est.warnings == ["zero_parallax"] and len(est.assumptions) == 2
    assert rotation_error_deg(est.R_ini, scene.X_DC_initial().rotation().matrix()) < 0.5


def test_too_few_points_for_the_essential_matrix():
    d = fig1_scene().to_problem()
    d["points_initial"], d["points_desired"] = d["points_initial"][:4], d["points_desired"][:4]
    d["planner"] = {"estimator": "essential"}
    del d["scale"]
    with pytest.raises(VsplanError, match="at least 5 points"):
        estimate(problem_from_dict(d))


def test_collinear_points_are_refused():
    d = fig1_scene().to_problem()
    d["points_initial"] = [[100 + 10 * i, 200 + 5 * i] for i in range(9)]
    with pytest.raises(VsplanError, match="collinear"):
        estimate(problem_from_dict(d))


def test_ambiguous_poses_are_reported():
    from vsplan.estimation import pose_ambiguity
    R = np.eye(3)
    t1, t2 = np.array([1.0, 0, 0]), np.array([0.0, 0, 1.0])
    assert "90 deg away" in pose_ambiguity([(R, t1, 1.0), (R, t2, 1.2)], 9)
    assert pose_ambiguity([(R, t1, 1.0), (R, t2, 3.0)], 9) is None       # clearly worse
    assert pose_ambiguity([(R, t1, 1.0), (R, t1 * 1.0, 1.0)], 9) is None  # the same pose


def shuffled_fig1(seed: int):
    d = fig1_scene().to_problem()
    d["points_desired"] = np.random.default_rng(seed).permutation(np.array(d["points_desired"])).tolist()
    return problem_from_dict(d)


def test_wrong_correspondences_get_warning_codes():
    """Desired points in the wrong order: the estimate exists but fits badly (seed 4), and with
    seed 15 a second pose fits almost as badly as the best."""
    from vsplan.estimation import POOR_FIT_PX
    poor = estimate(shuffled_fig1(4))
    assert poor.warnings == ["poor_fit"] and poor.reprojection_rms_px > POOR_FIT_PX
    ambiguous = estimate(shuffled_fig1(15))
    assert ambiguous.warnings == ["ambiguous_pose", "poor_fit"]
    assert len(ambiguous.assumptions) == 2


def test_exact_views_have_no_warnings():
    assert estimate(problem_from_dict(fig1_scene().to_problem())).warnings == []


def test_zero_parallax_says_scale_is_unused():
    d = planar_scene(rotation_only=True).to_problem()
    d["scale"] = {"points": [0, 1], "distance": 0.1}
    est = estimate(problem_from_dict(d))
    assert est.method == "rotation" and est.units == "normalized"
    assert est.warnings == ["zero_parallax", "scale_unused"]


def test_estimation_is_deterministic():
    """RANSAC hypotheses come from a seeded generator: the same data, the same estimate."""
    import cv2
    problem = problem_from_dict(fig1_scene().to_problem(noise_px=1.0, K_hat=K_HAT_PAPER, seed=4))
    first = estimate(problem)
    cv2.setRNGSeed(12345)
    cv2.randu(np.zeros((10, 10)), 0, 1)  # disturb OpenCV's global generator
    second = estimate(problem)
    np.testing.assert_array_equal(first.R_ini, second.R_ini)
    np.testing.assert_array_equal(first.points_D, second.points_D)
