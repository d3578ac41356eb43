"""The path deviation's checks (vsplan.path_deviation, vsplan.path_checks, vsplan.planner.allowance).

Known answers: the calibration box's worst move is its worst corner (brute force); the bound of
d along a direction is sum_j |u'M_j| plus the noise interval; a straight path past a sphere loses
exactly that along its closest approach. Ground truth: on random scenes with a K_hat error, every
plan certified with the default `robust` keeps its clearance for the camera that really sees its
tracked images (true points and K), and the scene that the scale-only certificate got wrong is
refused.
"""

import itertools
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from vsplan.estimation.uncertainty import box_worst_move
from vsplan.examples import fig1_scene, random_scene, random_sphere_problem
from vsplan.ground_truth import tracked_clearance
from vsplan.estimation import estimate
from vsplan.path_checks import PATH_KINDS, path_checks
from vsplan.estimation.uncertainty import linearize
from vsplan.path_deviation import DeviationBounds, deviation_bounds
from vsplan.plan_verification import audit_plan_file
from vsplan.planner import plan
from vsplan.problem import problem_from_dict, with_planner
from vsplan.estimation.uncertainty import Uncertainty

matrices = st.lists(st.floats(-10, 10, allow_nan=False), min_size=12, max_size=12).map(
    lambda v: np.reshape(v, (3, 4)))


@settings(max_examples=60, deadline=None)
@given(matrices)
def test_the_box_worst_move_is_the_largest_corner_and_bounds_the_box(M):
    corners = [np.linalg.norm(M @ np.array(e)) for e in itertools.product((-1.0, 1.0), repeat=4)]
    assert box_worst_move(M) == pytest.approx(max(corners), rel=1e-12, abs=1e-12)
    inside = np.random.default_rng(0).uniform(-1, 1, (200, 4))
    assert np.linalg.norm(inside @ M.T, axis=1).max() <= box_worst_move(M) + 1e-9


def bounds_with(moved: np.ndarray, spread: np.ndarray | None = None, samples: int = 5) -> DeviationBounds:
    """Constant deviation bounds (one point) from a box map (3, 4) and a noise covariance (3, 3)."""
    spread = np.zeros((3, 3)) if spread is None else spread
    S = np.broadcast_to(spread, (samples, 1, 3, 3))
    M = np.broadcast_to(moved, (samples, 1, 3, 4))
    return DeviationBounds(np.linspace(0, 1, samples), np.full((samples, 1), box_worst_move(moved)), S, M,
                           np.zeros((1, 3, 3)), np.zeros((1, 3, 4)))


def test_the_bound_along_a_direction_is_the_exact_worst_corner_plus_the_noise():
    moved = np.array([[1.0, 0, 0, 0], [0, 2.0, 0, 0], [0, 0, 0, 0.5]])
    spread = np.diag([0.04, 0.0, 0.0])
    b = bounds_with(moved, spread)
    u = np.array([[[1.0, 1.0, 0.0]]]) / np.sqrt(2)
    expected = 3.0 / np.sqrt(2) + np.sqrt(chi2.ppf(0.99, 1)) * np.sqrt(0.02)
    assert b.along(np.array([0.3]), u)[0, 0] == pytest.approx(expected, rel=1e-12)
    assert b.envelope(np.array([0.3]))[0, 0] == pytest.approx(np.sqrt(1 + 4 + 0.25))


def line_past_sphere():
    """Fig. 1's problem with one sphere at the origin of F_des (radius 5 cm) and a straight
    translation t(a) = (0.1, a - 0.5, 0) that passes it 10 cm from its center at a = 0.5."""
    d = fig1_scene().to_problem()
    d["obstacles"] = [{"center": [0.0, 0.0, 0.0], "radius": 0.05}]
    d["planner"] = {"obstacle_clearance": 0.01, "occlusion": False}
    problem = problem_from_dict(d)
    translation = np.array([[0.1, -0.5, 0.0], [0.0, 1.0, 0.0]])
    rotation = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    return problem, translation, rotation


def test_a_straight_path_loses_the_bound_along_its_closest_approach():
    problem, translation, rotation = line_past_sphere()
    # 1 cm of box move along x (toward the sphere at the closest approach), 3 cm along z (tangent)
    b = bounds_with(np.array([[0.01, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0.03, 0]]))
    checks = path_checks(problem, Uncertainty(), b, np.zeros((0, 3)), translation, rotation)
    (check,) = [c for c in checks if c.kind == "obstacle_path"]
    assert check.value == pytest.approx(0.1 - 0.05 - 0.01, abs=1e-9)
    assert check.at == pytest.approx(0.5)
    assert check.required == 0.01 and check.passed
    # a 5 cm move toward the sphere leaves 0 where 1 cm is required
    b = bounds_with(np.array([[0.05, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]))
    (check,) = [c for c in path_checks(problem, Uncertainty(), b, np.zeros((0, 3)), translation, rotation)
                if c.kind == "obstacle_path"]
    assert check.value == pytest.approx(0.0, abs=1e-9) and not check.passed


def test_the_scale_range_moves_the_real_path():
    problem, translation, rotation = line_past_sphere()
    b = bounds_with(np.zeros((3, 4)))
    wide = Uncertainty(scale_range=(0.8, 1.25))
    (check,) = [c for c in path_checks(problem, wide, b, np.zeros((0, 3)), translation, rotation)
                if c.kind == "obstacle_path"]
    # at s = 1.25 the real path is t / 1.25: it passes 8 cm from the center
    assert check.value == pytest.approx(0.1 / 1.25 - 0.05, abs=1e-9)


def random_problem(seed: int):
    d, scene = random_sphere_problem(seed, np.random.default_rng(1000 + seed))
    return problem_from_dict(d), scene


@pytest.mark.parametrize("seed", [1, 2, 3, 5, 12, 15])
def test_random_scenes_certified_by_default_keep_their_clearance_in_reality(seed):
    problem, scene = random_problem(seed)
    result = plan(problem)
    assert result.status in ("certified", "infeasible"), result.reason
    if result.certified:
        assert tracked_clearance(result, problem, scene) >= problem.planner.obstacle_clearance
        assert result.margins["min_path_obstacle_clearance"] >= problem.planner.obstacle_clearance - 1e-9
    else:
        assert "path deviation" in result.reason


@pytest.mark.parametrize("seed", [1, 3])
def test_the_nominal_plans_of_those_scenes_break_their_clearance_in_reality(seed):
    """The known answer that makes the test above able to fail: certified for the estimate, the
    camera that really sees the tracked images comes within the 10 mm (8.3 and 7.9 mm)."""
    problem, scene = random_problem(seed)
    nominal = plan(with_planner(problem, uncertainty="nominal"))
    assert nominal.certified
    assert tracked_clearance(nominal, problem, scene) < problem.planner.obstacle_clearance


def test_a_sight_line_loses_only_the_bound_across_it():
    """The sight line from t(a) = (0.1, a - 0.5, 0) to (0.1, 1, 0) passes 10 cm from the sphere's
    center for a < 0.5, its closest point inside the segment, at mu = (0.5 - a) / (1.5 - a): a
    camera move across (x) is lost in proportion 1 - mu (all of it as a -> 0.5), one along z is
    not; a move of the target across is lost in proportion mu (a third at a = 0). From a = 0.5 on
    the closest point is the camera, left to the camera's check."""
    problem, translation, rotation = line_past_sphere()
    problem = with_planner(problem, occlusion=True)
    target = np.array([[0.1, 1.0, 0.0]])
    across = np.array([[0.01, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
    for moved, expected in ((across, 0.04), (np.array([[0, 0, 0, 0], [0, 0, 0, 0], [0.03, 0, 0, 0]]), 0.05)):
        (check,) = [c for c in path_checks(problem, Uncertainty(), bounds_with(moved), target, translation, rotation)
                    if c.kind == "occlusion_path"]
        assert check.value == pytest.approx(expected, abs=5e-5) and check.value >= expected - 1e-12
        assert check.at < 0.5
    b = replace(bounds_with(np.zeros((3, 4))), target_moved=2.0 * across[None])
    (check,) = [c for c in path_checks(problem, Uncertainty(), b, target, translation, rotation)
                if c.kind == "occlusion_path"]
    assert check.value == pytest.approx(0.05 - 0.02 / 3, abs=1e-3) and check.at == pytest.approx(0.0)


def test_a_workspace_half_space_loses_the_bound_along_its_direction():
    """d = (0, 0, 1), o = (0, 0, -0.1), w = 0.025: the slack d'(t - o) - w is 0.075 along the path
    (z = 0); a 1 cm move along z costs 1 cm, one along x nothing."""
    problem, translation, rotation = line_past_sphere()
    d = problem.to_dict() | {"workspace": [{"direction": [0.0, 0.0, 1.0], "origin": [0.0, 0.0, -0.1],
                                            "distance": 0.025}]}
    problem = problem_from_dict(d)
    for moved, expected in ((np.array([[0, 0, 0, 0], [0, 0, 0, 0], [0, 0.01, 0, 0]]), 0.065),
                            (np.array([[0.01, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]), 0.075)):
        (check,) = [c for c in path_checks(problem, Uncertainty(), bounds_with(moved), np.zeros((0, 3)),
                                           translation, rotation) if c.kind == "workspace_path"]
        assert check.value == pytest.approx(expected, abs=1e-9) and check.index == 0


def test_the_bound_at_a_sample_is_its_own_and_between_samples_the_larger():
    """d(1) = 0 at the goal: the envelope there must be that sample's own bound, not its
    neighbor's."""
    b = DeviationBounds(np.linspace(0, 1, 5), np.array([[4.0], [3.0], [2.0], [1.0], [0.0]]),
                        np.zeros((5, 1, 3, 3)), np.zeros((5, 1, 3, 4)), np.zeros((1, 3, 3)), np.zeros((1, 3, 4)))
    np.testing.assert_array_equal(b.envelope(np.array([0.0, 0.25, 1.0]))[:, 0], [4.0, 3.0, 0.0])
    np.testing.assert_array_equal(b.envelope(np.array([0.1, 0.9, 0.999]))[:, 0], [4.0, 1.0, 1.0])


def two_view_problem():
    """Fig. 1 without the model, its CAD pair giving meters, 1 px noise, K_hat in a box."""
    d = fig1_scene().to_problem(1.0, None, 3)
    d["calibration_uncertainty"] = {"focal_rel": 0.03, "principal_px": 6}
    return with_planner(problem_from_dict(d), on_ambiguity="best")


@pytest.mark.parametrize("metric", [True, False])
def test_the_two_view_deviation_does_not_depend_on_the_scale_gauge(metric):
    """A two-view estimate fixes its scale only by the CAD pair (or ||t_ini|| = 1): adding
    uncertainty along the pure-scale direction of its parameters (points and t_ini scaled
    together, which no image sees) must not change the path deviation's bounds."""
    problem = two_view_problem()
    if not metric:
        problem = problem_from_dict({k: v for k, v in problem.to_dict().items() if k not in ("scale", "obstacles")})
    result = plan(with_planner(problem, uncertainty="nominal", occlusion=False))
    lin = linearize(problem, result.estimation["method"], result.rotation_at(0.0), result.translation[0],
                    result.points_D)
    assert lin.unit is not None and (lin.scene_scale is not None) == metric
    gauge = np.concatenate([result.points_D.ravel(), np.zeros(3), result.translation[0]])
    assert np.abs(lin.J @ gauge).max() < 1e-6 * np.abs(lin.J).max()  # no image sees it
    loose = replace(lin, cov=lin.cov + 0.01 * np.outer(gauge, gauge), shift=lin.shift + 0.1 * gauge[:, None])
    tight, wide = (deviation_bounds(problem, m, result.points_D, result.translation, result.rotation)
                   for m in (lin, loose))
    assert tight.allowance > 0
    # (without the unit factor the gauge's 0.1 per box axis alone moves the bounds by about 10 cm)
    np.testing.assert_allclose(wide.bounds, tight.bounds, rtol=2e-3, atol=1e-6)
    np.testing.assert_allclose(wide.target_moved, tight.target_moved, rtol=2e-3, atol=1e-5)


def test_plans_refused_by_the_path_checks_verify_from_their_file(tmp_path):
    """A refused plan carries the path check that refused it; `vsplan verify` recomputes the same
    checks (count, kinds, minima), and a certified one's hold."""
    for seed in (1, 3, 12):
        problem, _ = random_problem(seed)
        result = plan(problem)
        result.save(tmp_path / f"plan_{seed}.json")
        audit = audit_plan_file(tmp_path / f"plan_{seed}.json")
        assert audit.disagreements == [], (seed, audit.disagreements)
        assert audit.holds == result.certified


@pytest.mark.parametrize("mode", ["robust", "robust_path"])
def test_a_widened_workspace_and_clearance_verify_from_the_file(mode, tmp_path):
    """Random scene 1 with a workspace half-space at a = 0.5 near the detour: the path checks widen
    the workspace and (robust_path) the clearance by the allowance; the plan file records its
    exact checks against the user's problem, so `vsplan verify` finds no disagreement, and
    robust_path keeps the allowance in the clearance."""
    d, _ = random_sphere_problem(1, np.random.default_rng(1001))
    base = problem_from_dict(d)
    t = plan(with_planner(base, uncertainty="nominal")).translation[0]
    off = np.asarray(d["obstacles"][0]["center"]) - 0.45 * t
    off -= off @ t / (t @ t) * t
    normal = np.cross(t, off) / np.linalg.norm(np.cross(t, off))
    d["workspace"] = [{"direction": normal.tolist(), "origin": (0.5 * t).tolist(), "distance": -0.02, "at": 0.5}]
    d["planner"] = dict(d["planner"], uncertainty=mode)
    result = plan(problem_from_dict(d))
    assert result.certified, result.reason
    assert {c["kind"] for c in result.checks} >= {"obstacle_path", "workspace_path"}
    result.save(tmp_path / "plan.json")
    audit = audit_plan_file(tmp_path / "plan.json")
    assert audit.holds and audit.disagreements == [], audit.reasons()
    if mode == "robust_path":
        allowance = result.estimation["uncertainty"]["path_allowance"]
        assert result.margins["min_obstacle_clearance"] >= d["planner"]["obstacle_clearance"] + allowance - 1e-9


def test_the_pose_deviation_moves_the_camera_points_rigidly():
    """DeviationBounds' pose deviation [w; d_0] is the one its camera points make: d_j = d_0 +
    w x R(a) o_j for every point o_j rigid with the camera, in the noise's covariance and in the
    box's move alike, and its center part is the center's own."""
    problem, _ = random_problem(1)
    offsets = np.array([[0.05, 0.0, 0.0], [0.0, -0.04, 0.03]])
    problem = with_planner(problem, camera_points=offsets.tolist())
    result = plan(with_planner(problem, uncertainty="nominal"))
    lin = linearize(problem, result.estimation["method"], result.rotation_at(0.0), result.translation[0],
                    result.points_D)
    b = deviation_bounds(problem, lin, result.points_D, result.translation, result.rotation)
    assert b.pose_spread.shape == (len(b.a), 6, 6) and b.pose_moved.shape == (len(b.a), 6, 4)
    np.testing.assert_allclose(b.pose_moved[:, 3:], b.moved[:, 0], atol=1e-12)
    np.testing.assert_allclose(b.pose_spread[:, 3:, 3:], b.spread[:, 0], atol=1e-15)
    for s, a in enumerate(b.a):
        R = result.rotation_at(a)
        for j, o in enumerate(offsets, start=1):
            lever = R @ o
            A = np.hstack([-np.array([[0, -lever[2], lever[1]], [lever[2], 0, -lever[0]],
                                      [-lever[1], lever[0], 0]]), np.eye(3)])  # d_j = A [w; d_0]
            np.testing.assert_allclose(A @ b.pose_moved[s], b.moved[s, j], atol=1e-9)
            np.testing.assert_allclose(A @ b.pose_spread[s] @ A.T, b.spread[s, j], atol=1e-12)
    assert np.abs(b.pose_moved[1:-1, :3]).max() > 1e-4  # the rotation does deviate mid-path


def joint_bounds(n: int, pose_moved: np.ndarray, target_moved: np.ndarray | None = None,
                 pose_spread: np.ndarray | None = None, samples: int = 5) -> DeviationBounds:
    """Constant deviation bounds with the joint error model: the pose deviation [w; d_0] moves by
    pose_moved (6, 4) per box axis (noise covariance pose_spread (6, 6), the same at every sample
    and uncorrelated across samples' noise beyond that), every target point by target_moved
    (3, 4), no model rotation error."""
    pose_spread = np.zeros((6, 6)) if pose_spread is None else pose_spread
    target_moved = np.zeros((3, 4)) if target_moved is None else target_moved
    moved = np.broadcast_to(pose_moved[3:], (samples, 1, 3, 4))
    base = DeviationBounds(np.linspace(0, 1, samples), np.full((samples, 1), box_worst_move(pose_moved[3:])),
                           np.broadcast_to(pose_spread[3:, 3:], (samples, 1, 3, 3)), moved, np.zeros((n, 3, 3)),
                           np.broadcast_to(target_moved, (n, 3, 4)))
    cross = np.zeros((samples, samples, 6, 6))
    cross[np.arange(samples), np.arange(samples)] = pose_spread
    return replace(base, pose_spread=cross[np.arange(samples), np.arange(samples)],
                   pose_moved=np.broadcast_to(pose_moved, (samples, 6, 4)), pose_cross=cross,
                   pose_target_cross=np.zeros((samples, n, 6, 3)), pose_normal_cross=np.zeros((samples, 6, 3)),
                   target_normal_cross=np.zeros((n, 3, 3)))


def line_under_a_point(min_depth: float = 0.5):
    """Fig. 1's problem (no obstacle) seen along t(a) = (a - 0.5, 0, 0) with R = I, and its
    points replaced by q_0 = (0, 0, 1) (the others far off): point 0's depth is 1 everywhere."""
    d = fig1_scene().to_problem()
    d["planner"] = {"min_depth": min_depth, "occlusion": False}
    problem = problem_from_dict(d)
    points = np.tile([0.0, 0.0, 5.0], (problem.n_points, 1))
    points[0] = [0.0, 0.0, 1.0]
    return (problem, points, np.array([[-0.5, 0.0, 0.0], [1.0, 0.0, 0.0]]),
            np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]]))


def test_the_depth_loses_the_center_move_along_the_axis_and_the_turn_times_the_offset():
    """d_0 moves 1 cm along the optical axis (box axis 0), the camera turns by 0.02 rad about y
    (box axis 1): the depth of q_0 loses 0.01 + |t_x| 0.02 (r_3 x v = (0, -t_x, 0)), least at
    the ends: 1 - 0.01 - 0.01 = 0.98; with 0.01 rad about z (the optical axis) nothing more."""
    problem, points, translation, rotation = line_under_a_point()
    pose = np.zeros((6, 4))
    pose[5, 0], pose[1, 1], pose[2, 2] = 0.01, 0.02, 0.01
    checks = path_checks(problem, Uncertainty(), joint_bounds(len(points), pose), points, translation, rotation)
    (check,) = [c for c in checks if c.kind == "depth_path" and c.index == 0]
    assert check.value == pytest.approx(0.98, abs=1e-12) and check.at in (0.0, 1.0)
    assert check.required == 0.5 and check.passed


def test_a_target_point_moving_with_the_camera_keeps_its_depth():
    """e_0 moves exactly as d_0 (the same box axis): the depth does not change, so the joint
    bound is 0 where two separate bounds would add to 2 cm; the noise of d_0 alone adds its
    99 % interval."""
    problem, points, translation, rotation = line_under_a_point()
    pose, target = np.zeros((6, 4)), np.zeros((3, 4))
    pose[5, 0], target[2, 0] = 0.01, 0.01
    spread = np.zeros((6, 6))
    spread[5, 5] = 1e-6
    for var, loss in ((None, 0.0), (spread, np.sqrt(chi2.ppf(0.99, 1)) * 1e-3)):
        b = joint_bounds(len(points), pose, target, var)
        (check,) = [c for c in path_checks(problem, Uncertainty(), b, points, translation, rotation)
                    if c.kind == "depth_path" and c.index == 0]
        assert check.value == pytest.approx(1.0 - loss, abs=1e-12)


def test_a_depth_shortfall_is_reported_against_min_depth():
    problem, points, translation, rotation = line_under_a_point(min_depth=0.995)
    pose = np.zeros((6, 4))
    pose[5, 0] = 0.01
    checks = path_checks(problem, Uncertainty(), joint_bounds(len(points), pose), points, translation, rotation)
    (check,) = [c for c in checks if c.kind == "depth_path" and c.index == 0]
    assert check.value == pytest.approx(0.99) and not check.passed


def random_depth(seed: int):
    from vsplan.examples import random_depth_problem

    d, scene = random_depth_problem(seed, np.random.default_rng(seed))
    return problem_from_dict(d), scene


@pytest.mark.parametrize("seed", [4, 5, 8, 12])
def test_the_nominal_plans_of_tight_depth_scenes_break_it_in_reality(seed):
    """min_depth at the true straight line's smallest depth: the nominal plan, made for the
    estimate, comes closer than min_depth for the camera that really sees its tracked images."""
    from vsplan.ground_truth import tracked_depth

    problem, scene = random_depth(seed)
    result = plan(with_planner(problem, uncertainty="nominal"))
    assert result.certified
    assert tracked_depth(result, problem, scene) < problem.planner.min_depth


@pytest.mark.parametrize("seed", range(8))
def test_tight_depth_scenes_certified_by_default_keep_it_in_reality(seed):
    from vsplan.ground_truth import tracked_depth

    problem, scene = random_depth(seed)
    result = plan(problem)
    if result.certified:
        assert result.margins["min_path_depth"] >= problem.planner.min_depth
        assert tracked_depth(result, problem, scene) >= problem.planner.min_depth
    else:
        assert "depth" in result.reason


def test_plans_refused_by_the_depth_check_verify_from_their_file(tmp_path):
    """Tight depth scene 6: its initial view may already be too close for the real camera, so
    the plan is refused at once, and the file's checks (depth_path among them) are what `vsplan
    verify` recomputes; scene 2 (a re-plan raised min_depth) verifies and holds."""
    for seed, certified in ((6, False), (2, True)):
        problem, _ = random_depth(seed)
        result = plan(problem)
        assert result.certified == certified, result.reason
        assert any(c["kind"] == "depth_path" for c in result.checks)
        if not certified:
            assert "depth of point" in result.reason and "initial view" in result.reason
        result.save(tmp_path / f"plan_{seed}.json")
        audit = audit_plan_file(tmp_path / f"plan_{seed}.json")
        assert audit.disagreements == [], (seed, audit.disagreements)
        assert audit.holds == certified


def line_under_a_normal(max_deg: float):
    """line_under_a_point with point 0 given the normal (0, 0, -1) (frame desired, toward the
    path): the line of sight (t_x, 0, -1) is seen at atan(|t_x|), 26.565 deg at the ends."""
    from vsplan.problem import ViewingAngle

    problem, points, translation, rotation = line_under_a_point()
    normals = np.full((problem.n_points, 3), np.nan)
    normals[0] = [0.0, 0.0, -1.0]
    return (replace(problem, viewing_angle=ViewingAngle(max_deg, normals, "desired", path_check=True)), points,
            translation, rotation)


def viewing_path_check(problem, points, translation, rotation, pose, normal_moved=None):
    b = joint_bounds(len(points), pose)
    if normal_moved is not None:
        b = replace(b, normal_moved=normal_moved)
    (check,) = [c for c in path_checks(problem, Uncertainty(), b, points, translation, rotation)
                if c.kind == "viewing_path"]
    return check


def test_the_viewing_angle_loses_the_turn_of_the_line_of_sight_and_of_the_normal():
    """d_0 moves 1 cm along x: the angle atan(t_x) changes by 0.01 / (1 + t_x^2), 0.008 rad at
    the ends, so the margin to 30 deg is 30 - 26.565 - 0.458 deg there; the model rotation's
    error of 0.01 rad about y (another box axis) turns the normal by 0.01 rad in the plane of the
    line of sight: 0.573 deg more."""
    problem, points, translation, rotation = line_under_a_normal(30.0)
    pose = np.zeros((6, 4))
    pose[3, 0] = 0.01
    ends = 30.0 - np.degrees(np.arctan(0.5))
    check = viewing_path_check(problem, points, translation, rotation, pose)
    assert check.value == pytest.approx(ends - np.degrees(0.008), abs=1e-9) and check.at in (0.0, 1.0)
    normal = np.zeros((3, 4))
    normal[1, 1] = 0.01
    check = viewing_path_check(problem, points, translation, rotation, pose, normal)
    assert check.value == pytest.approx(ends - np.degrees(0.008) - np.degrees(0.01), abs=1e-9)


def test_a_point_measured_at_the_limit_keeps_the_measured_views_angle():
    """max_deg 26 deg, below the estimate's 26.565 deg at both ends: the bound from max_deg fails
    there, but every point was measured within max_deg in both real views, so the margin at the
    ends is 0 (the real angle there is the measured one) and the path, which turns toward the
    normal, keeps a positive one even with max_deg 20. A path t(a) = (0.5, 0.8 a (1 - a), 0)
    that bulges away from it (28.3 deg half way) falls short mid-path."""
    problem, points, translation, rotation = line_under_a_normal(26.0)
    pose = np.zeros((6, 4))
    pose[3, 0] = 0.01
    check = viewing_path_check(problem, points, translation, rotation, pose)
    assert check.value == pytest.approx(0.0, abs=1e-12) and check.at in (0.0, 1.0) and check.passed
    problem = replace(problem, viewing_angle=replace(problem.viewing_angle, max_deg=20.0))
    assert viewing_path_check(problem, points, translation, rotation, pose).passed
    bulge = np.array([[0.5, 0.0, 0.0], [0.0, 0.8, 0.0], [0.0, -0.8, 0.0]])
    problem = replace(problem, viewing_angle=replace(problem.viewing_angle, max_deg=27.0))
    check = viewing_path_check(problem, points, bulge, rotation, pose)
    assert not check.passed and 0.3 < check.at < 0.7
    assert check.value < 27.0 - np.degrees(np.arctan(np.hypot(0.5, 0.2)))


def test_exact_data_get_no_path_checks_and_noisy_data_do():
    """Noise-free Fig. 1 without a calibration box: the error model is exact (sigma_eff^2 at its
    floor), nothing can deviate, so no path check is made; the same views with 0.3 px of noise
    (or a declared box) get them."""
    exact = problem_from_dict(fig1_scene().to_problem())
    assert estimate(exact).linearization.exact
    result = plan(exact)
    assert result.certified and not {c["kind"] for c in result.checks} & set(PATH_KINDS)
    noisy = problem_from_dict(fig1_scene().to_problem(noise_px=0.3, seed=2))
    assert not estimate(noisy).linearization.exact
    boxed = problem_from_dict(fig1_scene().to_problem() | {"calibration_uncertainty": {"focal_rel": 0.01, "principal_px": 1}})
    assert not estimate(boxed).linearization.exact
    result = plan(noisy)
    assert {c["kind"] for c in result.checks} & set(PATH_KINDS), result.status


def test_five_points_cannot_show_their_noise_so_their_model_is_never_exact():
    """Five points in two views fit exactly whatever their noise (no residual degree of freedom):
    with 1 px of noise and noise_px declared 0 the fit is at round-off, yet the error model is
    not taken as exact; six points show the same noise and are not exact either."""
    for n, testable in ((5, False), (6, True)):
        d = random_scene(n, 7).to_problem(1.0, None, 7)
        d["noise_px"] = 0.0
        lin = estimate(problem_from_dict(d)).linearization
        assert lin.testable == testable and not lin.exact, n


def test_the_tracked_workspace_slack_of_exact_data_is_the_plans_own():
    """Noise-free views through the true K: the camera that sees the tracked images is the
    planned one, so its slack to the wall is the plan's verified workspace margin."""
    from vsplan.examples import random_workspace_problem
    from vsplan.ground_truth import tracked_workspace_slack

    d, scene = random_workspace_problem(2, np.random.default_rng(11))
    exact = scene.to_problem() | {"planner": d["planner"]}
    problem = problem_from_dict(exact)
    result = plan(with_planner(problem, uncertainty="nominal"))
    assert result.certified and len(problem.workspace) == 1
    assert tracked_workspace_slack(result, problem, scene, samples=257) == pytest.approx(
        result.margins["min_workspace_slack"], abs=2e-4)


@pytest.mark.parametrize("seed", range(6))
def test_workspace_scenes_certified_by_default_keep_the_wall_in_reality(seed):
    """A wall 12 cm behind the detour, 10 mm to keep (random_workspace_problem): a plan
    certified by default keeps it for the camera that really sees its tracked images."""
    from vsplan.examples import random_workspace_problem
    from vsplan.ground_truth import tracked_workspace_slack

    d, scene = random_workspace_problem(seed, np.random.default_rng(seed))
    problem = problem_from_dict(d)
    result = plan(problem)
    if result.certified:
        assert tracked_workspace_slack(result, problem, scene) >= 0.0
    else:
        assert result.status == "infeasible" and result.reason
