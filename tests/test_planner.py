"""The planner on known-answer problems: statuses, margins, exact boundary conditions, checks."""

import numpy as np
import pytest

from vsplan.constraints import TrajectoryData
from vsplan.examples import K_HAT_PAPER, fig1_scene
from vsplan.plans import load_plan
from vsplan.planner import plan
from vsplan.planner.occlusion import fixed_sight_line_family
from vsplan.problem import problem_from_dict, with_planner


def test_fig1_straight_line_is_not_certified_and_names_the_obstacle(fig1_problem):
    line = plan(with_planner(fig1_problem, translation_degree=1))
    assert line.status == "infeasible"
    assert "obstacle 0" in line.reason
    assert line.margins["min_obstacle_clearance"] < 0


def test_fig1_degree_two_is_certified_with_margins(fig1_problem, fig1_plan):
    p, o = fig1_plan, fig1_problem.planner
    assert p.status == "certified"
    assert p.translation_degree == 2
    assert p.margins["min_image_margin_px"] >= o.margin_px
    assert p.margins["min_depth"] >= o.min_depth
    assert o.obstacle_clearance == 0.01  # 1 cm, the shipped example's and the default
    assert p.margins["min_obstacle_clearance"] >= o.obstacle_clearance
    assert all(c["passed"] for c in p.checks)


def test_certified_plan_holds_on_dense_samples(fig1_problem, fig1_plan):
    """Independent of the root-based check: sample the trajectory densely."""
    a = np.linspace(0, 1, 5001)
    ob = fig1_problem.obstacles[0]
    distance = np.linalg.norm(fig1_plan.translation_at(a) - np.asarray(ob.center), axis=1)
    assert distance.min() >= ob.radius + fig1_problem.planner.obstacle_clearance
    p = fig1_plan.image_points(a)
    w, h = fig1_problem.image_size
    margin = fig1_problem.planner.margin_px
    assert p[..., 0].min() >= margin and p[..., 0].max() <= w - margin
    assert p[..., 1].min() >= margin and p[..., 1].max() <= h - margin
    assert fig1_plan.depths(a).min() >= fig1_problem.planner.min_depth


def test_boundary_conditions_are_exact(fig1_problem, fig1_plan):
    truth = fig1_scene()
    X0, X1 = fig1_plan.camera_pose(0.0), fig1_plan.camera_pose(1.0)
    np.testing.assert_allclose(X1.GetAsMatrix4(), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(X0.translation(), truth.X_DC_initial().translation(), atol=1e-6)
    np.testing.assert_allclose(fig1_plan.image_points(0.0), fig1_problem.points_initial, atol=1e-9)
    np.testing.assert_allclose(fig1_plan.image_points(1.0), fig1_problem.points_desired, atol=1e-9)


def test_image_rate_matches_finite_differences(fig1_plan):
    a, h = 0.37, 1e-6
    fd = (fig1_plan.image_points(a + h) - fig1_plan.image_points(a - h)) / (2 * h)
    np.testing.assert_allclose(fig1_plan.image_points_rate(a), fd, rtol=1e-5, atol=1e-4)
    batch = fig1_plan.image_points_rate(np.array([0.1, a]))
    np.testing.assert_allclose(batch[1], fig1_plan.image_points_rate(a))


def test_shortest_objective_is_no_longer_than_feasibility(fig1_problem, fig1_plan):
    from vsplan.trajectory import path_length
    feasible = plan(with_planner(fig1_problem, objective="feasibility"))
    assert feasible.status == "certified"
    assert path_length(fig1_plan.translation) <= path_length(feasible.translation) + 1e-9


def test_noise_and_coarse_calibration_are_ambiguous_unless_best_is_asked():
    """1 px noise and the K_hat of eq. 38 on nine dots: the depth is not pinned, so the
    plan is not certified; `on_ambiguity: best` plans for the best-fitting pose, marked."""
    problem = problem_from_dict(fig1_scene().to_problem(noise_px=1.0, K_hat=K_HAT_PAPER, seed=1))
    refused = plan(problem)
    assert refused.status == "ambiguous" and not refused.certified
    assert "depth ratio" in refused.reason and "nothing is certified" in refused.reason
    assert "ambiguous_pose" in refused.estimation["warnings"]
    # nominal: K_hat's error is not declared, so the robust path checks refuse this estimate
    result = plan(with_planner(problem, on_ambiguity="best", uncertainty="nominal"))
    assert result.status == "certified"
    assert result.reason.startswith("planned for the best-fitting of several poses")
    np.testing.assert_allclose(result.image_points(0.0), problem.points_initial, atol=1e-9)


def test_endpoint_violation_is_infeasible_and_named():
    d = fig1_scene().to_problem()
    d["planner"] = {"margin_px": 250}
    result = plan(problem_from_dict(d))
    assert result.status == "infeasible"
    assert "already fails at a = 0" in result.reason and "visibility of point" in result.reason


def test_obstacle_at_the_start_is_infeasible():
    d = fig1_scene().to_problem()
    X = fig1_scene().X_DC_initial()
    d["obstacles"] = [{"center": X.translation().tolist(), "radius": 0.01}]
    result = plan(problem_from_dict(d))
    assert result.status == "infeasible" and "obstacle 0" in result.reason


def test_workspace_every_a_and_at_abscissa(fig1_problem, fig1_plan):
    # A floor below the certified path that the straight line respects: still certified and kept.
    path = fig1_plan.translation_at(np.linspace(0, 1, 101))
    low = float(path[:, 1].max()) + 0.01  # camera y points down in F_des: y <= low
    d = fig1_problem.to_dict()
    d["workspace"] = [{"direction": [0, -1, 0], "origin": [0, 0, 0], "distance": -low},
                      {"direction": [0, -1, 0], "origin": [0, 0, 0], "distance": -low, "at": 0.5}]
    result = plan(problem_from_dict(d))
    assert result.status == "certified"
    assert result.margins["min_workspace_slack"] >= 0
    assert result.translation_at(np.linspace(0, 1, 1001))[:, 1].max() <= low + 1e-9


def test_impossible_workspace_is_infeasible(fig1_problem):
    # Force the camera center through the sphere at a = 0.5: no trajectory can do both.
    ob = fig1_problem.obstacles[0]
    d = fig1_problem.to_dict()
    d["workspace"] = [{"direction": [0, 0, 1], "origin": list(ob.center), "distance": 0.0, "at": 0.5},
                      {"direction": [0, 0, -1], "origin": list(ob.center), "distance": 0.0, "at": 0.5},
                      {"direction": [1, 0, 0], "origin": list(ob.center), "distance": 0.0, "at": 0.5},
                      {"direction": [-1, 0, 0], "origin": list(ob.center), "distance": 0.0, "at": 0.5},
                      {"direction": [0, 1, 0], "origin": list(ob.center), "distance": 0.0, "at": 0.5},
                      {"direction": [0, -1, 0], "origin": list(ob.center), "distance": 0.0, "at": 0.5}]
    result = plan(problem_from_dict(d))
    assert result.status == "infeasible"


@pytest.mark.parametrize("solver", ["scs", "csdp"])
def test_other_solvers_find_the_same_shortest_path(fig1_problem, solver):
    """SCS and CSDP on Fig. 1 without the sphere (one convex step, a strictly convex objective):
    both certify the trajectory Clarabel finds, to the solvers' accuracy."""
    d = fig1_problem.to_dict()
    d["obstacles"] = []
    reference = plan(problem_from_dict(d))
    result = plan(with_planner(problem_from_dict(d), solver=solver))
    assert result.status == "certified" and result.solver["name"] == solver
    assert all(c["passed"] for c in result.checks)
    np.testing.assert_allclose(result.translation, reference.translation, atol=1e-3)
    assert result.margins["min_image_margin_px"] == pytest.approx(42.76, abs=0.05)


def test_unlicensed_mosek_is_a_clear_error(fig1_problem):
    from pydrake.solvers import MosekSolver
    from vsplan.errors import VsplanError
    if MosekSolver().enabled():
        pytest.skip("MOSEK is licensed here")
    with pytest.raises(VsplanError, match="mosek"):
        plan(with_planner(fig1_problem, solver="mosek"))


@pytest.mark.parametrize("solver", ["clarabel", "scs"])
def test_a_solve_stopped_by_the_time_limit_is_an_error(fig1_problem, solver):
    result = plan(with_planner(fig1_problem, solver=solver, time_limit_s=1e-9))
    assert result.status == "error"
    assert "time limit of 1e-09 s" in result.reason and "planner.time_limit_s" in result.reason
    assert result.solver["steps"] == 1  # the search stops at the first timed-out solve
    t_ini = result.translation[0]  # the plan carries the straight line, as every failed plan
    np.testing.assert_allclose(result.translation, [t_ini, -t_ini, np.zeros(3)], atol=1e-12)


def test_time_limit_must_be_positive(fig1_problem):
    from vsplan.errors import VsplanError
    assert fig1_problem.planner.time_limit_s == 60.0
    d = fig1_problem.to_dict()
    d["planner"]["time_limit_s"] = 0
    with pytest.raises(VsplanError, match="'planner.time_limit_s' must be positive"):
        problem_from_dict(d)
    d["planner"]["time_limit_s"] = "soon"
    with pytest.raises(VsplanError, match="'planner.time_limit_s' must be a number, not a string"):
        problem_from_dict(d)


def test_plan_file_round_trip(tmp_path, fig1_plan):
    path = tmp_path / "plan.json"
    fig1_plan.save(path)
    back = load_plan(path)
    assert back.status == fig1_plan.status
    np.testing.assert_array_equal(back.translation, fig1_plan.translation)
    np.testing.assert_array_equal(back.rotation, fig1_plan.rotation)
    np.testing.assert_allclose(back.image_points(0.4), fig1_plan.image_points(0.4))
    assert set(back.timings_ms) == {"estimate", "build", "solve", "verify", "total"}
    assert back.estimation["method"] == "essential"


def test_fig3_needs_degree_three():
    from vsplan.examples import fig3_scene
    problem = problem_from_dict(fig3_scene().to_problem())
    parabola = plan(with_planner(problem, translation_degree=2))
    cubic = plan(with_planner(problem, translation_degree=3))
    assert parabola.status == "infeasible"
    assert cubic.status == "certified"
    assert cubic.margins["min_obstacle_clearance"] >= problem.planner.obstacle_clearance == 0.01
    assert cubic.margins["min_workspace_slack"] >= 0


def test_infeasible_plan_reports_the_real_straight_line():
    """Fig. 3 at degree 2: the straight line keeps every point 42.8 px inside the image and
    fails only the obstacles; the plan carries it (not the family's base t_ini (1 - a^2))."""
    from vsplan.examples import fig3_scene
    problem = problem_from_dict(fig3_scene().to_problem())
    parabola = plan(with_planner(problem, translation_degree=2))
    assert parabola.status == "infeasible"
    assert "the straight line violates obstacle" in parabola.reason
    assert "visibility" not in parabola.reason
    t_ini = parabola.translation[0]
    np.testing.assert_allclose(parabola.translation, [t_ini, -t_ini, np.zeros(3)], atol=1e-12)
    assert parabola.margins["min_image_margin_px"] == pytest.approx(42.76, abs=0.01)
    failed = {c["kind"] for c in parabola.checks if not c["passed"]}
    assert failed == {"obstacle"}


def test_pure_rotation_turns_in_place():
    from vsplan.examples import planar_scene
    problem = problem_from_dict(planar_scene(rotation_only=True).to_problem(noise_px=0.5))
    result = plan(problem)
    assert result.estimation["method"] == "rotation"
    assert result.status == "certified"
    np.testing.assert_allclose(result.translation, 0.0)
    assert result.estimation["warnings"] == ["zero_parallax"]
    np.testing.assert_allclose(result.image_points(1.0), problem.points_desired, atol=1e-9)


def test_planar_target_plans_with_homography():
    from vsplan.examples import planar_scene
    problem = problem_from_dict(planar_scene(rotation_only=False).to_problem())
    assert plan(problem).status == "ambiguous"  # noise-free planar views: two exact poses
    result = plan(with_planner(problem, on_ambiguity="best"))
    assert result.estimation["method"] == "homography"
    assert result.status == "certified"


def test_camera_points_keep_the_housing_out_of_the_obstacle(fig1_problem, fig1_plan):
    """Points rigidly attached to the camera (a 6 cm housing around the lens) are kept out too."""
    housing = [(0.03, 0, 0), (-0.03, 0, 0), (0, 0.03, 0), (0, -0.03, 0), (0, 0, 0.03), (0, 0, -0.03)]
    result = plan(with_planner(fig1_problem, camera_points=housing))
    assert result.status == "certified"
    ob = fig1_problem.obstacles[0]
    a = np.linspace(0, 1, 2001)
    for o in housing:
        P = np.array([result.camera_pose(s).multiply(np.array(o)) for s in a])
        assert np.linalg.norm(P - np.asarray(ob.center), axis=1).min() >= ob.radius
    names = [c["name"] for c in result.checks if c["kind"] == "obstacle"]
    assert "obstacle 0 (camera point 5)" in names
    # Without the housing constraint, the certified path lets some housing point into the sphere.
    P = np.array([fig1_plan.camera_pose(s).multiply(np.array(o)) for s in a for o in housing])
    assert np.linalg.norm(P - np.asarray(ob.center), axis=1).min() < ob.radius


def test_camera_point_inside_at_the_start_is_infeasible(fig1_problem):
    ob = fig1_problem.obstacles[0]
    X0 = plan(with_planner(fig1_problem, translation_degree=1)).camera_pose(0.0)
    offset = X0.inverse().multiply(np.asarray(ob.center))  # the sphere center, in the camera frame
    result = plan(with_planner(fig1_problem, camera_points=[tuple(offset)]))
    assert result.status == "infeasible" and "camera point 0" in result.reason


def test_fixed_straight_line_is_certified_when_it_is_clear():
    """Degree 1 has no free coefficient: its constraints are certified as they are."""
    d = fig1_scene().to_problem()
    d["obstacles"] = [{"center": [0.5, 0.5, 0.0], "radius": 0.05}]
    result = plan(with_planner(problem_from_dict(d), translation_degree=1))
    assert result.status == "certified"
    counts = result.solver["certificates"]
    # visibility, depth, obstacle, and the exact sight-line pieces: at least one per point
    line = TrajectoryData(result.translation, np.zeros((6, 0)), result.rotation)
    sight = fixed_sight_line_family(problem_from_dict(result.problem), result.points_D, line)
    assert len(sight) >= 9
    assert counts["sos"] + counts["bernstein"] == 9 * 5 + 1 + len(sight)
    assert result.margins["min_obstacle_clearance"] > 0


def test_margin_met_only_within_the_backoff_is_infeasible_not_an_error(fig1_problem):
    w, h = fig1_problem.image_size
    p = np.vstack([fig1_problem.points_initial, fig1_problem.points_desired])
    closest = min(p[:, 0].min(), w - p[:, 0].max(), p[:, 1].min(), h - p[:, 1].max())
    result = plan(with_planner(fig1_problem, margin_px=float(closest) - 5e-4))
    assert result.status == "infeasible" and "already fails" in result.reason


def test_plan_file_rejects_degenerate_rotation_and_image_size(fig1_plan):
    from vsplan.errors import VsplanError
    from vsplan.plans import plan_from_dict
    d = fig1_plan.to_dict()
    with pytest.raises(VsplanError, match="'rotation'"):
        plan_from_dict({**d, "rotation": [[0, 0, 0, 0], [0, 0, 0, 0]]})
    with pytest.raises(VsplanError, match="'image_size'"):
        plan_from_dict({**d, "image_size": "ab"})


def test_mismatched_views_get_a_poor_fit_warning(tmp_path):
    d = fig1_scene().to_problem()
    rng = np.random.default_rng(4)  # a permutation whose estimate exists but fits badly
    d["points_desired"] = rng.permutation(np.array(d["points_desired"])).tolist()  # wrong order
    result = plan(problem_from_dict(d))
    assert result.estimation["warnings"] == ["ambiguous_pose", "poor_fit"]  # a fit that bad
    assert result.estimation["reprojection_rms_px"] > 5                      # pins nothing
    result.save(tmp_path / "plan.json")
    assert load_plan(tmp_path / "plan.json").estimation["warnings"] == ["ambiguous_pose", "poor_fit"]


def test_an_unverified_solved_step_is_checked_before_it_is_judged():
    """conclude() checks a solved step that carries no verification (an aim step) instead of
    reading a missing one: the straight line of Fig. 1 passes no check of the sphere."""
    from vsplan.planner.planning import conclude, start_planning
    from vsplan.planner.state import Step
    from vsplan.trajectory import line_decision_vector
    run = start_planning(problem_from_dict(fig1_scene().to_problem()))
    x = line_decision_vector(run.family)
    status, reason, _, verification = conclude(run, Step("solved", "aim step", x, 1.0))
    assert status == "error" and "failed the independent check" in reason
    assert verification is not None and not verification.passed
    assert any(c.kind == "obstacle" for c in verification.failures())


def test_a_plan_says_what_its_certificate_takes_as_exact():
    """Robust without calibration_uncertainty: K_hat (its error is not covered); a declared box
    removes the sentence; nominal: the estimate itself, box or not."""
    from vsplan.planner.planning import ESTIMATE_AS_TRUE, K_HAT_AS_GIVEN
    d = fig1_scene().to_problem(noise_px=0.05, K_hat=K_HAT_PAPER, seed=1)
    boxed_d = dict(d, calibration_uncertainty={"focal_rel": 0.1, "principal_px": 20})
    bare = plan(problem_from_dict(d))
    assert bare.status == "certified" and K_HAT_AS_GIVEN in bare.estimation["assumptions"]
    assert ESTIMATE_AS_TRUE not in bare.estimation["assumptions"]
    boxed = plan(problem_from_dict(boxed_d))
    assert not {K_HAT_AS_GIVEN, ESTIMATE_AS_TRUE} & set(boxed.estimation["assumptions"])
    nominal = plan(with_planner(problem_from_dict(boxed_d), uncertainty="nominal"))
    assert ESTIMATE_AS_TRUE in nominal.estimation["assumptions"]
    assert K_HAT_AS_GIVEN not in nominal.estimation["assumptions"]


def test_a_zero_parallax_plan_says_that_its_rotation_is_taken_as_exact():
    """A rotation-only estimate has no error model: box or not, the plan says that neither the
    noise nor K_hat's error is in its margins (and does not claim to cover the noise)."""
    from vsplan.examples import planar_scene
    from vsplan.planner.planning import K_HAT_AS_GIVEN, ROTATION_AS_TRUE
    d = planar_scene(rotation_only=True).to_problem(noise_px=0.5)
    for extra in ({}, {"calibration_uncertainty": {"focal_rel": 0.1, "principal_px": 20}}):
        result = plan(problem_from_dict(dict(d, **extra)))
        assert result.estimation["method"] == "rotation"
        assert ROTATION_AS_TRUE in result.estimation["assumptions"]
        assert K_HAT_AS_GIVEN not in result.estimation["assumptions"]
