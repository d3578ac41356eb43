import numpy as np
import pytest
from hypothesis import assume, given, settings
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
    del d["scale"], d["obstacles"]
    with pytest.raises(VsplanError, match="at least 5 points"):
        estimate(problem_from_dict(d))


def four_point_scene(rotation_only: bool, model: bool = False):
    from dataclasses import replace
    scene = planar_scene(rotation_only)
    return replace(scene, points_W=scene.points_W[:4], model=model)


def test_four_points_give_a_pose_only_with_their_model_or_zero_parallax():
    """Four points fit a homography and a family of scenes exactly: model-free, only a pure
    rotation is estimated; a translated view is refused in one line (it used to stop in
    MINPACK: 17 unknowns, 16 residuals), and with the model PnP gives the pose."""
    translated = four_point_scene(rotation_only=False).to_problem()
    for estimator in ("auto", "homography", "essential"):
        with pytest.raises(VsplanError, match="at least 5 points"):
            estimate(problem_from_dict(translated | {"planner": {"estimator": estimator}}))
    rotated = estimate(problem_from_dict(four_point_scene(rotation_only=True).to_problem()))
    assert rotated.method == "rotation"
    scene = four_point_scene(rotation_only=False, model=True)
    est = estimate(problem_from_dict(scene.to_problem()))
    X = scene.X_DC_initial()
    assert est.method == "model" and est.ambiguity is None
    assert rotation_error_deg(est.R_ini, X.rotation().matrix()) < 1e-4
    np.testing.assert_allclose(est.t_ini, X.translation(), atol=1e-6)


def test_collinear_points_are_refused():
    d = fig1_scene().to_problem()
    d["points_initial"] = [[100 + 10 * i, 200 + 5 * i] for i in range(9)]
    with pytest.raises(VsplanError, match="collinear"):
        estimate(problem_from_dict(d))


def test_pose_differences_and_the_rejection_threshold():
    from scipy.stats import chi2

    from vsplan.estimation.ambiguity import difference, rejection_threshold_px2
    R, z = np.eye(3), np.ones(4)
    diff = difference(R, np.array([1.0, 0, 0]), z, R, np.array([0.0, 0, 2.0]), 0.5 * z)
    assert diff.direction_deg == pytest.approx(90) and diff.depth_ratio == pytest.approx(0.5)
    assert diff.distinct() and not difference(R, np.ones(3), z, R, np.ones(3), 1.01 * z).distinct()
    # 9 points: 4 degrees of freedom; the best fit (2 px^2) is below the stated noise (1 px)
    assert rejection_threshold_px2(1.0, 2.0, 9) == pytest.approx(chi2.ppf(0.99, 4))
    # a best fit worse than the noise widens the test
    assert rejection_threshold_px2(1.0, 40.0, 9) == pytest.approx(10 * chi2.ppf(0.99, 4))


def shuffled_fig1(seed: int):
    d = fig1_scene().to_problem()
    d["points_desired"] = np.random.default_rng(seed).permutation(np.array(d["points_desired"])).tolist()
    return problem_from_dict(d)


def test_wrong_correspondences_get_warning_codes():
    """Desired points in the wrong order: the estimate exists but fits badly, and a fit that bad
    (the test's noise is widened to it) cannot single out a pose."""
    from vsplan.estimation import POOR_FIT_PX
    poor = estimate(shuffled_fig1(4))
    assert poor.warnings == ["ambiguous_pose", "poor_fit"] and poor.reprojection_rms_px > POOR_FIT_PX
    assert len(poor.assumptions) == 2 and poor.ambiguity == poor.assumptions[0]
    with pytest.raises(VsplanError, match="no pose puts every point in front"):
        estimate(shuffled_fig1(15))


def test_exact_views_have_no_warnings():
    assert estimate(problem_from_dict(fig1_scene().to_problem())).warnings == []


def test_zero_parallax_says_scale_is_unused():
    d = planar_scene(rotation_only=True).to_problem()
    d["scale"] = {"points": [0, 1], "distance": 0.1}
    est = estimate(problem_from_dict(d))
    assert est.method == "rotation" and est.units == "normalized"
    assert est.warnings == ["zero_parallax", "scale_unused"]


def test_estimation_is_deterministic():
    """OpenCV's RANSAC and LMedS sample with a generator of their own (fixed seed): the same data,
    the same estimate, whatever the state of OpenCV's global generator."""
    import cv2
    problem = problem_from_dict(fig1_scene().to_problem(noise_px=1.0, K_hat=K_HAT_PAPER, seed=4))
    first = estimate(problem)
    cv2.setRNGSeed(12345)
    cv2.randu(np.zeros((10, 10)), 0, 1)  # disturb OpenCV's global generator
    second = estimate(problem)
    np.testing.assert_array_equal(first.R_ini, second.R_ini)
    np.testing.assert_array_equal(first.points_D, second.points_D)


def pose_is_right(est, scene, tol_deg=1e-2):
    X = scene.X_DC_initial()
    t = X.translation() / np.linalg.norm(X.translation())
    return (rotation_error_deg(est.R_ini, X.rotation().matrix()) < tol_deg
            and np.degrees(np.arccos(np.clip(est.t_ini @ t, -1, 1))) < tol_deg)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000))
def test_five_exact_points_never_give_a_wrong_pose_silently(seed):
    """Five noise-free points have up to ten exact essential-matrix solutions: the estimate is
    either the true pose or says that the pose is ambiguous."""
    scene = random_scene(5, seed)
    scene.scale_points = None
    try:
        est = estimate(problem_from_dict(scene.to_problem()))
    except VsplanError:
        return  # a refusal is not a wrong pose
    assert est.ambiguity is not None or pose_is_right(est, scene)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 100_000), st.integers(6, 9))
def test_six_to_nine_exact_points_never_give_a_wrong_pose_silently(seed, n):
    """Six to nine noise-free points: the true pose (or the ambiguity) is found although the
    sampling estimators cannot tell a sample's solutions apart at these sizes."""
    scene = random_scene(n, seed)
    scene.scale_points = None
    try:
        est = estimate(problem_from_dict(scene.to_problem()))
    except VsplanError:
        return
    assert est.ambiguity is not None or pose_is_right(est, scene)


def test_six_exact_points_the_samplers_miss_are_found_by_the_subsets(monkeypatch):
    """random_scene(6, 1032), noise-free: the RANSAC and LMedS matrices all miss the truth, and
    without the five-point subsets the estimate kept a pose 147 deg off at 0.003 px RMS, with no
    warning. With them it is the true pose, reprojected to round-off."""
    from vsplan.estimation import hypotheses
    scene = random_scene(6, 1032)
    scene.scale_points = None
    problem = problem_from_dict(scene.to_problem())
    est = estimate(problem)
    assert est.ambiguity is None and pose_is_right(est, scene, 1e-4)
    assert est.reprojection_rms_px < 1e-4
    monkeypatch.setattr(hypotheses, "SUBSET_MAX_POINTS", 5)  # the samplers alone
    without = estimate(problem)
    assert not pose_is_right(without, scene, 10.0) and without.reprojection_rms_px > 1e-3


def fig2_paper_run(index):
    """(problem, true depths in F_des) of run `index` of the shipped fig2_montecarlo_paper batch,
    built as the batch builds it."""
    from vsplan.batch.config import load_config
    from vsplan.batch.sampling import make_run
    from vsplan.sim.scenario import resolve, scenario_from_dict
    from vsplan.sim.simulation import make_problem
    from vsplan.sim.teach import teach_free
    r = resolve(scenario_from_dict(make_run(load_config("fig2_montecarlo_paper"), index).scenario, name="run"))
    views = [teach_free(r.points_W, r.K, r.image_size, X, key).features_px
             for X, key in ((r.X_WC_desired, "desired"), (r.X_WC_initial, "initial"))]
    depths = (r.X_WC_desired.inverse().multiply(r.points_W.T)).T[:, 2]
    return problem_from_dict(make_problem(r, *views)), depths


def test_nine_noisy_points_of_fig2_reach_the_right_branch_with_the_subsets(monkeypatch):
    """Run 603 of fig2_montecarlo_paper (1 px, K_hat of eq. 38): with the five-point subsets the
    best minimum is on the right branch (depths within the K_hat bias of the truth); with the
    samplers alone it was on the bas-relief branch (depth ratio 0.455 instead of 1.026)."""
    from vsplan.estimation import hypotheses
    problem, depths = fig2_paper_run(603)
    ratio = np.median(estimate(problem).points_D[:, 2] / depths)
    assert 1.0 < ratio < 1.1
    monkeypatch.setattr(hypotheses, "SUBSET_MAX_POINTS", 8)
    assert np.median(estimate(problem).points_D[:, 2] / depths) < 0.9


def test_subset_essentials_rank_the_true_matrix_first():
    """Every five-point subset of exact points has the true essential matrix among its
    solutions: it fits every point (Sampson distance to round-off) and comes first."""
    from vsplan.estimation.hypotheses import sampson_distances, subset_essentials
    scene = random_scene(8, 3)
    scene.scale_points = None
    x_des, x_ini = normalized_views(problem_from_dict(scene.to_problem()))
    X = scene.X_DC_initial().inverse()  # x_ini = R x_des + t
    t = X.translation() / np.linalg.norm(X.translation())
    E_true = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]]) @ X.rotation().matrix()
    kept = subset_essentials(x_des, x_ini, 4)
    assert len(kept) == 4
    gaps = [min(np.linalg.norm(E - F), np.linalg.norm(E + F)) for i, E in enumerate(kept) for F in kept[:i]]
    assert min(gaps) > 1e-3  # the same solution from other subsets (round-off apart) is one start
    assert abs(kept[0].ravel() @ E_true.ravel()) / np.linalg.norm(E_true) > 1 - 1e-8
    sums = [float(np.sum(sampson_distances(E, x_des, x_ini))) for E in kept]
    assert sums == sorted(sums) and sums[0] < 1e-14 < 1e-6 < sums[1]


def test_a_near_minimum_beyond_the_confidence_region_is_ambiguous(monkeypatch):
    """Five coplanar noise-free points (random_scene(5, 2014) flattened onto z = 0) fit exactly
    at poses 4-9 deg apart: not distinct by the planning tolerances, but far outside the exact
    fit's confidence region, which is all the certificate's error model covers. The estimate is
    ambiguous; without that test it kept a pose 4.9 deg off silently."""
    from dataclasses import replace
    from vsplan.estimation import ambiguity
    scene = random_scene(5, 2014)
    scene = replace(scene, points_W=scene.points_W * np.array([1.0, 1.0, 0.0]), scale_points=None)
    problem = problem_from_dict(scene.to_problem())
    est = estimate(problem)
    assert est.ambiguity is not None and "beyond the best pose's linearized confidence region" in est.ambiguity
    monkeypatch.setattr(ambiguity.PoseDifference, "beyond", lambda self, region: False)
    silent = estimate(problem)
    assert silent.ambiguity is None and not pose_is_right(silent, scene, 1.0)


def test_ambiguity_fires_at_the_papers_noise_and_not_on_exact_or_wide_views():
    """Fig. 1 with 1 px noise and the coarse K_hat: the nine dots do not pin the depth (the
    measurement: wrong branches at depth ratio 0.35-0.9). Noise-free, or forty points in a wide
    view at 0.5 px, the pose is singled out and right."""
    noisy = estimate(problem_from_dict(fig1_scene().to_problem(noise_px=1.0, K_hat=K_HAT_PAPER, seed=3)))
    assert noisy.ambiguity is not None and "depth ratio" in noisy.ambiguity
    assert noisy.warnings[0] == "ambiguous_pose"
    exact = estimate(problem_from_dict(fig1_scene().to_problem()))
    assert exact.ambiguity is None and exact.warnings == []
    scene = random_scene(40, 7)
    scene.scale_points = None
    wide = estimate(problem_from_dict(scene.to_problem(noise_px=0.5, seed=1)))
    assert wide.ambiguity is None and pose_is_right(wide, scene, tol_deg=2.0)


def test_constructed_bas_relief_case_is_ambiguous():
    """A narrow view (the random cloud shrunk to a 9 cm box, seen from 0.8 m): rotation and
    translation trade off against the relief (bas-relief), so 0.5 px of noise leaves the depth
    undetermined."""
    from dataclasses import replace
    scene = replace(random_scene(9, 11), scale_points=None)
    narrow = replace(scene, points_W=scene.points_W * 0.3)
    assert estimate(problem_from_dict(narrow.to_problem(noise_px=0.5, seed=2))).ambiguity is not None


def test_model_points_give_metric_pose_within_the_noise():
    """With the dots' model, PnP in each view and the joint refinement recover the pose in
    meters: 1 px of noise on nine points 0.3-0.4 m away moves the center by a few millimeters."""
    scene = fig1_scene()
    d = scene.to_problem(noise_px=1.0, seed=5)
    d["model_points"] = scene.points_W.tolist()
    est = estimate(problem_from_dict(d))
    X = scene.X_DC_initial()
    assert est.method == "model" and est.units == "m" and est.ambiguity is None
    assert rotation_error_deg(est.R_ini, X.rotation().matrix()) < 1.0
    assert np.linalg.norm(est.t_ini - X.translation()) < 0.01
    np.testing.assert_allclose(est.points_D, scene.points_D(), atol=0.005)
    exact = scene.to_problem() | {"model_points": scene.points_W.tolist()}
    est = estimate(problem_from_dict(exact))
    np.testing.assert_allclose(est.t_ini, X.translation(), atol=1e-7)


def plate_scene(half_width_m: float, distance_m: float, n: int):
    """n points on a square plate (z = 0 of W, half-width half_width_m) seen by two cameras
    about distance_m away, the plate given as the model."""
    from vsplan.examples import Scene
    from vsplan.geometry import look_at
    from pydrake.math import RigidTransform, RotationMatrix
    rng = np.random.default_rng(3)
    plate = np.column_stack([rng.uniform(-half_width_m, half_width_m, (n, 2)), np.zeros(n)])

    def camera(x, y):
        position = distance_m * np.array([x, y, 1.0])
        return RigidTransform(RotationMatrix(look_at(position, np.zeros(3))), position)
    return Scene(plate, camera(0.3, 0.1), camera(-0.2, -0.2), scale_points=None, model=True)


def test_small_planar_model_far_away_is_ambiguous():
    """A 6 cm plate of six points at 0.5 m: each view's pose has its IPPE partner (the plate's
    tilt flipped) that fits 1 px of noise as well, so the relative pose is not singled out;
    noise-free, the right pair fits exactly and the others do not."""
    from vsplan.estimation.model_based import is_planar, pnp_poses
    scene = plate_scene(0.03, 0.5, 6)
    problem = problem_from_dict(scene.to_problem(noise_px=1.0, seed=0))
    assert is_planar(problem.model_points)
    assert len(pnp_poses(problem.model_points, problem.points_desired, problem.intrinsics, "d")) == 2
    for seed in range(5):
        est = estimate(problem_from_dict(scene.to_problem(noise_px=1.0, seed=seed)))
        assert est.method == "model" and est.candidates >= 2
        assert est.ambiguity is not None and "rotation" in est.ambiguity
        assert est.warnings[0] == "ambiguous_pose"
    exact = estimate(problem_from_dict(scene.to_problem()))
    X = scene.X_DC_initial()
    assert exact.ambiguity is None and exact.warnings == []
    assert rotation_error_deg(exact.R_ini, X.rotation().matrix()) < 1e-4
    np.testing.assert_allclose(exact.t_ini, X.translation(), atol=1e-6)


def test_large_planar_model_nearby_is_not_ambiguous():
    """A 30 cm plate of twelve points at 0.35 m: strong perspective rules out the flipped
    poses, and the estimate is right within the noise."""
    scene = plate_scene(0.15, 0.35, 12)
    X = scene.X_DC_initial()
    for seed in range(5):
        est = estimate(problem_from_dict(scene.to_problem(noise_px=1.0, seed=seed)))
        assert est.method == "model" and est.ambiguity is None and est.warnings == []
        assert rotation_error_deg(est.R_ini, X.rotation().matrix()) < 1.0
        assert np.linalg.norm(est.t_ini - X.translation()) < 0.01


def test_four_model_points_the_sqpnp_start_misses_are_found_by_epnp(monkeypatch):
    """random_scene(4, 2005) with its model, noise-free: SQPnP's one solution for the desired
    view refines to a 638 px^2 minimum, and the joint refinement kept a pose 157 deg off at 8.9 px
    RMS. EPnP's solution is a start too, and the estimate is exact."""
    import cv2
    from dataclasses import replace
    from vsplan.estimation import model_based
    scene = replace(random_scene(4, 2005), model=True, scale_points=None)
    problem = problem_from_dict(scene.to_problem())
    est = estimate(problem)
    X = scene.X_DC_initial()
    assert est.method == "model" and est.ambiguity is None and est.reprojection_rms_px < 1e-6
    assert rotation_error_deg(est.R_ini, X.rotation().matrix()) < 1e-4
    np.testing.assert_allclose(est.t_ini, X.translation(), atol=1e-7)
    solutions = model_based._solutions
    monkeypatch.setattr(model_based, "_solutions",
                        lambda M, p, K, flag: [] if flag == cv2.SOLVEPNP_EPNP else solutions(M, p, K, flag))
    without = estimate(problem)
    assert without.reprojection_rms_px > 1.0 and rotation_error_deg(without.R_ini, X.rotation().matrix()) > 10.0


def test_model_points_may_leave_points_unknown():
    scene = fig1_scene()
    model = scene.points_W.tolist()
    model[2] = model[7] = None
    est = estimate(problem_from_dict(scene.to_problem() | {"model_points": model}))
    np.testing.assert_allclose(est.points_D, scene.points_D(), atol=1e-6)
    with pytest.raises(VsplanError, match="at least 4"):
        estimate(problem_from_dict(scene.to_problem() | {"model_points": [None] * 6 + model[:3]}))
    with pytest.raises(VsplanError, match="one row per image point"):
        problem_from_dict(scene.to_problem() | {"model_points": model[:3]})
    with pytest.raises(VsplanError, match="noise_px"):
        problem_from_dict(scene.to_problem() | {"noise_px": -1})


def normalized_views(problem):
    from vsplan.estimation import normalized_coordinates
    K = problem.intrinsics
    return (normalized_coordinates(K, problem.points_desired)[:, :2],
            normalized_coordinates(K, problem.points_initial)[:, :2])


def test_exact_views_need_only_the_eight_point_matrix():
    """Nine exact points have one essential matrix: the sampling estimators are skipped, and it is
    the true one; with noise every estimator is asked."""
    from vsplan.estimation.hypotheses import essential_matrices
    scene = fig1_scene()
    exact = essential_matrices(*normalized_views(problem_from_dict(scene.to_problem())))
    X = scene.X_DC_initial().inverse()  # x_ini = R x_des + t
    t = X.translation() / np.linalg.norm(X.translation())
    E_true = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]]) @ X.rotation().matrix()
    assert len(exact) == 1
    E = exact[0] / np.linalg.norm(exact[0]) * np.sign(exact[0].ravel() @ E_true.ravel())
    np.testing.assert_allclose(E, E_true / np.linalg.norm(E_true), atol=1e-5)  # pixels rounded
    noisy = essential_matrices(*normalized_views(problem_from_dict(scene.to_problem(noise_px=1.0, seed=2))))
    assert len(noisy) >= 4


def full_search_estimate(problem, monkeypatch):
    """The estimate with the noise-free shortcut of hypotheses.refined_candidates switched off."""
    from vsplan.estimation import hypotheses, two_view
    with monkeypatch.context() as m:
        m.setattr(two_view, "refined_candidates",
                  lambda *args, **kwargs: hypotheses.refined_candidates(*args, **{**kwargs, "noise_free": False}))
        return estimate(problem)


def same_estimate(a, b):
    np.testing.assert_allclose(a.R_ini, b.R_ini, atol=1e-9)
    np.testing.assert_allclose(a.t_ini, b.t_ini, atol=1e-9)
    np.testing.assert_allclose(a.points_D, b.points_D, atol=1e-9)
    assert (a.method, a.ambiguity, a.warnings, a.units) == (b.method, b.ambiguity, b.warnings, b.units)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.integers(9, 16), st.booleans())
def test_noise_free_data_with_a_unique_essential_matrix_refine_only_its_decompositions(seed, n, flat):
    """noise_px = 0 and a unique, exact essential matrix: one candidate, and the same pose, points,
    verdict and warnings as the whole search (homography and partner starts included), on random
    and on shallow (relief 3 cm) scenes."""
    from dataclasses import replace
    from vsplan.estimation.hypotheses import unique_exact_essential
    import pytest as _pytest
    scene = replace(random_scene(n, seed), scale_points=None)
    if flat:
        scene = replace(scene, points_W=scene.points_W * np.array([1.0, 1.0, 0.2]))
    problem = problem_from_dict(scene.to_problem())
    assume(unique_exact_essential(*normalized_views(problem)) is not None)
    short = estimate(problem)
    with _pytest.MonkeyPatch.context() as monkeypatch:
        full = full_search_estimate(problem, monkeypatch)
    assert short.candidates == 1 and full.candidates >= 1
    same_estimate(short, full)


def test_the_noise_free_shortcut_matches_the_whole_search_on_fig1_and_needs_the_round_off_gap(monkeypatch):
    """Fig. 1 (noise_px 0) takes the shortcut with the whole search's answer; a nine-point scene
    whose eight-point system's ninth singular value is 1.9e-6 of its eighth (above the 1e-6 of
    round-off) and noisy data stated as noise-free do not take it."""
    from dataclasses import replace
    from vsplan.estimation.hypotheses import unique_exact_essential
    problem = problem_from_dict(fig1_scene().to_problem())
    short, full = estimate(problem), full_search_estimate(problem, monkeypatch)
    assert short.candidates == 1 and full.candidates > 1
    same_estimate(short, full)
    assert unique_exact_essential(*normalized_views(problem_from_dict(random_scene(9, 14).to_problem()))) is None
    noisy = replace(random_scene(12, 3), scale_points=None).to_problem(noise_px=0.01, seed=3)
    assert unique_exact_essential(*normalized_views(problem_from_dict(dict(noisy, noise_px=0.0)))) is None


def test_the_noise_free_shortcut_falls_back_to_the_whole_search(monkeypatch):
    """When none of the four decompositions refines to a pose with every point in front, every
    start is refined: the same estimate as the whole search."""
    from vsplan.estimation import hypotheses
    problem = problem_from_dict(fig1_scene().to_problem())
    full = full_search_estimate(problem, monkeypatch)
    refine_all = hypotheses._refine_all
    monkeypatch.setattr(hypotheses, "_refine_all", lambda starts, x_des, x_ini, K, found, lost:
                        [] if lost is None else refine_all(starts, x_des, x_ini, K, found, lost))
    fallback = estimate(problem)
    assert fallback.candidates == full.candidates > 1
    same_estimate(fallback, full)


def test_refinement_stops_at_a_known_minimum():
    from vsplan.estimation.hypotheses import bundle_adjust
    scene = fig1_scene()
    problem = problem_from_dict(scene.to_problem(noise_px=1.0, seed=2))
    x_des, x_ini = normalized_views(problem)
    X = scene.X_DC_initial().inverse()
    R, t = X.rotation().matrix(), X.translation() / np.linalg.norm(X.translation())
    first = bundle_adjust(R, t, x_des, x_ini, problem.intrinsics, "essential")
    assert first is not None and rotation_error_deg(first.R, R) < 2.0
    assert bundle_adjust(R, t, x_des, x_ini, problem.intrinsics, "essential", known=[first]) is None


def test_schur_complement_step_equals_the_dense_normal_equations_solve():
    from vsplan.estimation.bundle import BlockArrow, schur_step
    rng = np.random.default_rng(3)
    n, shared = 6, 5
    k = np.arange(n)
    structure = BlockArrow(shared, np.column_stack([2 * k, 2 * k + 1, 2 * n + 2 * k, 2 * n + 2 * k + 1]),
                           np.column_stack([shared + k, shared + n + 2 * k, shared + n + 2 * k + 1]))
    J = np.zeros((4 * n, shared + 3 * n))
    J[:, :shared] = rng.normal(size=(4 * n, shared))
    J[structure.rows[:, :, None], structure.cols[:, None, :]] = rng.normal(size=(n, 4, 3))
    r = rng.normal(size=4 * n)
    damping = rng.uniform(0.1, 1.0, size=shared + 3 * n)
    dense = np.linalg.solve(J.T @ J + np.diag(damping), -J.T @ r)
    dp, dq = schur_step(*structure.blocks(J, r), damping[:shared], damping[structure.cols])
    np.testing.assert_allclose(dp, dense[:shared], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(dq, dense[structure.cols], rtol=1e-10, atol=1e-12)



@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.integers(5, 24))
def test_refinement_jacobian_matches_central_differences(seed, n):
    """The refinement's Jacobian (only its non-zeros computed) is the derivative of its residuals
    in its parameters and, with `left`, in a left rotation exp([w]x) R, at a perturbed pose,
    depths and ray offsets of random scenes with noise; the vectorized known-minimum test agrees
    with _near_minimum."""
    import cv2
    from dataclasses import replace
    from vsplan.estimation import hypotheses as H
    problem = problem_from_dict(random_scene(n, seed).to_problem(noise_px=0.5, seed=seed))
    K = problem.intrinsics
    f = np.array([K[0, 0], K[1, 1]])
    x_des, x_ini = normalized_views(problem)
    found = H.refined_candidates(x_des, x_ini, K, ("essential",), None)
    assume(found)
    c = found[0]
    rng = np.random.default_rng(seed)
    model = H._TwoViewResiduals(x_des, x_ini, f, c.t)
    rotation = cv2.Rodrigues(c.R)[0].ravel()
    x = np.concatenate([rotation, rng.normal(0, 0.01, 2), np.log(c.depths) + rng.normal(0, 0.05, n),
                        rng.normal(0, 1e-3, 2 * n)])
    h = 1e-6

    def central(fun, y):
        return np.column_stack([(fun(y + e) - fun(y - e)) / (2 * h) for e in h * np.eye(y.size)])

    J = model.jacobian(x)
    numeric = central(model.residuals, x)
    assert np.abs(J - numeric).max() <= 1e-5 * np.abs(numeric).max()

    def turned(w):  # residuals at exp([w]x) R, the other parameters as in x
        return model.residuals(np.concatenate([cv2.Rodrigues(cv2.Rodrigues(w)[0] @ c.R)[0].ravel(), x[3:]]))

    J_left = model.jacobian(x, left=True)
    assert np.abs(J_left[:, :3] - central(turned, np.zeros(3))).max() <= 1e-5 * np.abs(numeric).max()
    np.testing.assert_allclose(J_left[:, 3:], J[:, 3:], rtol=0, atol=1e-12 * np.abs(J).max())
    other = replace(c, R=cv2.Rodrigues(np.array([3e-3, 0.0, 0.0]))[0] @ c.R)  # 0.17 deg off c
    outcomes = []
    for known in ([c], [other], [other, c]):
        near = H._TwoViewResiduals(x_des, x_ini, f, c.t, known)
        for params in (x, np.concatenate([rotation, np.zeros(2), np.log(c.depths) + 5e-4, np.zeros(2 * n)])):
            R, _, _, t, P = near._evaluate(params)
            outcomes.append(near._near_known(R, t, P[:, 2]))
            assert outcomes[-1] == any(H._near_minimum(R, t, P[:, 2], k) for k in known)
    assert outcomes == [False, True, False, False, False, True]
