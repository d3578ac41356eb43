"""The freed rotation (gamma >= 2): exact end points, the kernel of E(r(a)), the linearization, and
certified sequential convex programs on the shipped corner examples."""

from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, strategies as st
from numpy.polynomial import polynomial as P

from vsplan.constraints import (TrajectoryData, linearized_families, rotation_polynomial, visibility_polynomials,
                                workspace_polynomials)
from vsplan.examples import example_path, random_scene
from vsplan.geometry import aligned_euler_parameters, euler_matrix, project, rotation_from_euler_parameters
from vsplan.plans import load_plan
from vsplan.planner import plan
from vsplan.planner.families import fixed_trajectory_families
from vsplan.planner.planning import optimize, start_planning
from vsplan.planner.rotation_scp import START, free_rotation, freed_rotation
from vsplan.planner.separation import initial_separation
from vsplan.planner.solvers import make_solver
from vsplan.problem import load_problem, problem_from_dict, with_planner
from vsplan.trajectory import RotationFamily

DENSE = np.linspace(0.0, 1.0, 4001)


@pytest.fixture(scope="module")
def corner_turn():
    return load_problem(example_path("corner_turn"))


@pytest.fixture(scope="module")
def corner_reach():
    return load_problem(example_path("corner_reach"))


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


@given(st.integers(1, 6), st.integers(0, 2 ** 31 - 1))
def test_boundary_conditions_hold_exactly_for_every_degree(degree, seed):
    rng = np.random.default_rng(seed)
    xi_ini, xi_des = _unit(rng.normal(size=4)), _unit(rng.normal(size=4))
    family = RotationFamily(xi_ini, xi_des, degree)
    r = family.coefficients(rng.normal(size=family.n_free) * 3.0)
    assert r.shape == (degree + 1, 4)
    np.testing.assert_array_equal(r[0], xi_ini)
    np.testing.assert_allclose(r.sum(axis=0), xi_des, rtol=0, atol=1e-14)


@given(st.integers(1, 4), st.integers(0, 2 ** 31 - 1))
def test_rotation_polynomial_is_E_of_r_at_every_abscissa(degree, seed):
    r = np.random.default_rng(seed).normal(size=(degree + 1, 4))
    E = rotation_polynomial(r)
    assert E.shape == (2 * degree + 1, 3, 3)
    for a in (0.0, 0.3, 0.77, 1.0):
        np.testing.assert_allclose(P.polyval(a, E), euler_matrix(P.polyval(a, r)),
                                   atol=1e-12 * np.abs(r).max() ** 2)


def test_linearized_families_are_exact_at_the_point_and_first_order_off_it(corner_turn):
    run = start_planning(corner_turn)
    family = RotationFamily(run.traj.rotation[0], run.traj.rotation.sum(axis=0), 2)
    est, p = run.est, corner_turn

    def build(r):
        traj = TrajectoryData(run.traj.C0, run.traj.M, r)
        return [visibility_polynomials(traj, p.intrinsics, est.points_D, p.points_initial,
                                       p.points_desired, p.screen, 5.0)]

    y0 = np.random.default_rng(1).normal(size=family.n_free) * 0.1
    (lin,) = linearized_families(build, family.coefficients, np.zeros(0), y0)
    exact = lambda y: build(family.coefficients(y))[0].offset
    np.testing.assert_allclose(lin.coefficients(y0), exact(y0), atol=1e-9 * np.abs(exact(y0)).max())
    d = np.random.default_rng(2).normal(size=family.n_free)
    errors = [np.abs(lin.coefficients(y0 + h * d) - exact(y0 + h * d)).max() for h in (1e-2, 1e-3)]
    assert errors[1] < errors[0] / 50  # quadratic remainder: 100 times smaller for h / 10


def test_rotation_independent_families_are_passed_through_with_a_zero_rotation_gain(corner_reach):
    run = start_planning(corner_reach)
    family = RotationFamily(run.traj.rotation[0], run.traj.rotation.sum(axis=0), 3)
    workspace = workspace_polynomials(run.traj, list(corner_reach.workspace), 0.0)
    built = []
    (lin,) = linearized_families(lambda r: built.append(r) or [], family.coefficients,
                                 np.zeros(run.family.n_free), np.zeros(family.n_free), independent=[workspace])
    assert len(built) == 1 + 2 * family.n_free  # the build callback never sees the workspace
    np.testing.assert_array_equal(lin.gain[:, :, :run.family.n_free], workspace.gain)
    np.testing.assert_array_equal(lin.gain[:, :, run.family.n_free:], 0.0)
    np.testing.assert_array_equal(lin.offset, workspace.offset)


def _independent_margins(problem, points_D, translation, rotation):
    """Smallest image margin (px) and depth on DENSE, from the projection of eq. 3 and the
    eq. 28 corrections, without the constraint polynomials."""
    t = P.polyval(DENSE, translation).T
    R = rotation_from_euler_parameters(P.polyval(DENSE, rotation).T)
    raw = np.array([project(problem.intrinsics, Rk, tk, points_D)[0] for Rk, tk in zip(R, t)])
    depth = np.einsum("kni,ki->kn", points_D[None] - t[:, None], R[:, :, 2])
    p = raw + (1 - DENSE)[:, None, None] * (problem.points_initial - raw[0]) \
        + DENSE[:, None, None] * (problem.points_desired - raw[-1])
    (u0, u1), (v0, v1) = problem.screen
    margin = np.minimum.reduce([p[..., 0] - u0, u1 - p[..., 0], p[..., 1] - v0, v1 - p[..., 1]])
    return margin.min(), depth.min(), t


@pytest.mark.parametrize("name,degree", [("corner_turn", 2), ("corner_turn", 3), ("corner_reach", 2)])
def test_every_accepted_iterate_is_certified_on_a_dense_grid(name, degree):
    problem = load_problem(example_path(name))
    run = start_planning(problem)
    best, rot = free_rotation(run, degree, None)
    assert best is not None and best.certified
    certified = [it for it in rot.iterates if it.verification.passed]
    assert certified and certified[-1] is best
    for it in certified:
        # the certificates are those of the iterate's own exact polynomials, one per member
        traj = TrajectoryData(rot.coefficients(it.x), np.zeros((rot.coefficients(it.x).size, 0)), rot.rotation(it.x))
        members = sum(len(f) for f in fixed_trajectory_families(problem, run.est, traj))
        assert it.certificates["sos"] + it.certificates["bernstein"] == members
        margin, depth, t = _independent_margins(problem, run.est.points_D, rot.coefficients(it.x), rot.rotation(it.x))
        assert margin >= problem.planner.margin_px - 1e-6
        assert depth >= problem.planner.min_depth
        for h in problem.workspace:
            assert ((t - np.asarray(h.origin)) @ np.asarray(h.direction)).min() >= h.distance - 1e-9
    costs = [it.cost for it in certified]
    assert all(b <= a + 1e-9 for a, b in pairwise(costs))  # certified iterates never get worse


def test_corner_turn_straight_rotation_fails_and_the_freed_rotation_is_certified(corner_turn, tmp_path):
    straight = plan(with_planner(corner_turn, rotation_degree=1))
    assert straight.status == "infeasible" and "visibility" in straight.reason
    assert straight.margins["min_image_margin_px"] < 0  # a point leaves the image
    assert np.allclose(straight.translation, 0.0)  # zero parallax: the translation is held
    freed = plan(corner_turn)  # the shipped file asks for rotation_degree 2
    assert freed.status == "certified"
    assert freed.rotation.shape == (3, 4) and freed.planner["rotation_degree"] == 2
    assert freed.margins["min_image_margin_px"] >= 5.0
    assert "rotation freed to degree 2 because gamma = 1 was not certified" in freed.reason
    np.testing.assert_allclose(freed.rotation_at(0.0), straight.rotation_at(0.0), atol=1e-12)
    np.testing.assert_allclose(freed.rotation_at(1.0), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(freed.image_points(np.array([0.0, 1.0])),
                               [corner_turn.points_initial, corner_turn.points_desired], atol=1e-9)
    freed.save(tmp_path / "plan.json")
    assert load_plan(tmp_path / "plan.json") == freed


def test_corner_reach_gamma_one_fails_at_every_degree_and_auto_frees_the_rotation(corner_reach):
    for delta in range(1, 7):  # delta >= 5: Clarabel stops on a numerical error, CSDP proves it
        solver = "clarabel" if delta <= 4 else "csdp"
        line = plan(with_planner(corner_reach, rotation_degree=1, translation_degree=delta, solver=solver))
        assert line.status == "infeasible", delta
    auto = plan(corner_reach)  # rotation_degree auto, translation degree 2
    assert auto.status == "certified" and auto.rotation.shape == (3, 4)
    assert "because gamma = 1 was not certified" in auto.reason
    assert auto.margins["min_workspace_slack"] >= 0.0


def test_auto_keeps_a_certified_gamma_one_plan(fig1_problem, fig1_plan):
    auto = plan(with_planner(fig1_problem, rotation_degree="auto"))
    assert auto.status == fig1_plan.status == "certified"
    np.testing.assert_array_equal(auto.translation, fig1_plan.translation)
    np.testing.assert_array_equal(auto.rotation, fig1_plan.rotation)
    assert auto.margins == fig1_plan.margins
    assert auto.reason.startswith(fig1_plan.reason) and "gamma = 1 is certified" in auto.reason


@pytest.mark.parametrize("seed", [3, 7, 11])
def test_auto_never_worsens_random_problems(seed):
    problem = problem_from_dict(random_scene(8, seed).to_problem())
    one = plan(problem)
    auto = plan(with_planner(problem, rotation_degree="auto"))
    if one.certified:
        np.testing.assert_array_equal(auto.translation, one.translation)
        np.testing.assert_array_equal(auto.rotation, one.rotation)
    assert auto.certified or not one.certified


def test_gamma_one_results_unchanged(fig1_problem, fig1_plan):
    """The numbers of the fig1 plan before the rotation could be freed (same solver, same data;
    since issue 9 its sight lines to the dice are kept clear of the sphere too; since the
    refinement keeps its active set from step to step, 18 members in the SDP instead of 3, the
    solver's optimum moved by 2e-6 of the path)."""
    assert fig1_plan.margins["min_image_margin_px"] == pytest.approx(39.02369002406949, abs=1e-9)
    assert float(np.abs(fig1_plan.translation).sum()) == pytest.approx(1.409119640069875, abs=1e-12)
    assert fig1_plan.rotation.shape == (2, 4) and fig1_plan.planner["rotation_degree"] == 1
    xi_ini, xi_des = aligned_euler_parameters(fig1_plan.rotation_at(0.0), np.eye(3))
    np.testing.assert_allclose(fig1_plan.rotation, [xi_ini, xi_des - xi_ini], atol=1e-12)


def test_freed_rotation_starts_from_the_certified_gamma_one_plan_and_its_planes(fig1_problem, fig1_plan):
    run = start_planning(with_planner(fig1_problem, rotation_degree=2))
    status, _, x, verification = optimize(run)
    assert status == "certified" and run.separation is not None
    best, rot = free_rotation(run, 2, x, verification)
    assert rot.iterates[0].detail == START and rot.iterates[0].verification is verification
    assert best.certified and best.verification.worst("obstacle").value >= 0.01
    freed = plan(with_planner(fig1_problem, rotation_degree=2))
    assert freed.status == "certified" and freed.margins["min_obstacle_clearance"] >= 0.01
    # gamma = 1 is the optimum of its planes here: the certified gamma = 1 plan is kept, and said so
    assert "rotation freed to degree 2 did not improve it, so the gamma = 1 plan is kept" in freed.reason
    np.testing.assert_array_equal(freed.translation, fig1_plan.translation)
    assert freed.rotation.shape == (2, 4)


def test_a_time_out_keeps_the_certified_gamma_one_plan(fig1_problem):
    run = start_planning(with_planner(fig1_problem, rotation_degree=2))
    outcome = optimize(run)
    run.solver = make_solver("clarabel", 1e-9)  # every freed-rotation program hits the limit
    kept, (status, reason, x, verification) = freed_rotation(run, outcome)
    assert status == "certified" and kept is run
    np.testing.assert_array_equal(x, outcome[2])
    assert verification is outcome[3]
    assert "time limit" in reason and "the gamma = 1 plan is kept" in reason


def _zero_parallax_with_obstacle(base, center, radius, camera_points):
    d = base.to_dict()
    d["obstacles"] = [{"center": [float(c) for c in center], "radius": radius}]
    d["planner"]["camera_points"] = camera_points
    d["units"] = "normalized"  # zero parallax: points at unit depth, lengths in that unit
    return problem_from_dict(d)


def test_zero_parallax_planes_are_finite(corner_turn):
    run = start_planning(_zero_parallax_with_obstacle(corner_turn, [0.5, 0.0, 0.0], 0.1, []))
    assert run.family.n_free == 0 and np.allclose(run.family.t_ini, 0.0)
    normals, breaks = initial_separation(run, 16, 0)
    np.testing.assert_allclose(normals[0], np.tile([-1.0, 0.0, 0.0], (16, 1)))
    assert initial_separation(run, 16, 1) is None


def test_zero_parallax_corner_turn_keeps_a_swept_camera_point_out_of_a_sphere(corner_turn):
    straight = plan(with_planner(corner_turn, rotation_degree=1))
    o = np.array([0.3, 0.0, 0.0])  # a camera point 0.3 from the optical axis
    on_sweep = straight.rotation_at(0.5) @ o  # the straight turn sweeps it through this center
    away = plan(_zero_parallax_with_obstacle(corner_turn, [0.5, 0.0, 0.0], 0.1, []))
    assert away.status == "certified" and away.margins["min_obstacle_clearance"] >= 0.4 - 1e-9
    swept = plan(_zero_parallax_with_obstacle(corner_turn, on_sweep, 0.05, [o.tolist()]))
    assert swept.status == "certified" and swept.rotation.shape == (3, 4)
    points = np.array([swept.rotation_at(a) @ o for a in DENSE])
    assert np.linalg.norm(points - on_sweep, axis=1).min() >= 0.05
    assert swept.margins["min_image_margin_px"] >= 5.0


def test_corner_turn_is_tracked_in_closed_loop_by_the_free_camera(tmp_path):
    from vsplan.sim.simulation import simulate
    summary = simulate("corner_turn", tmp_path)
    assert summary["plan_status"] == "certified" and summary["success"]
    assert summary["final_translation_error_m"] < 0.005
    assert summary["final_rotation_error_deg"] < 0.5
    assert summary["features_lost"] == 0 and summary["min_image_margin_px"] > 0.0


def test_auto_keeps_the_status_and_says_what_it_tried_when_nothing_is_certified(fig1_problem):
    # The straight translation through the sphere: no rotation can move the camera center.
    auto = plan(with_planner(fig1_problem, translation_degree=1, rotation_degree="auto"))
    assert auto.status == "infeasible" and "obstacle 0" in auto.reason
    assert "rotation freed to degree 2 and 3 no trajectory was certified" in auto.reason
    assert auto.rotation.shape == (2, 4) and auto.planner["rotation_degree"] == 1
    assert auto.solver["steps"] > 1  # the sequential programs are counted


def test_feasibility_objective_stops_at_the_first_certified_iterate(corner_turn):
    freed = plan(with_planner(corner_turn, objective="feasibility"))
    assert freed.status == "certified" and "1 accepted sequential steps" in freed.reason


def test_rotation_degree_accepts_auto_and_round_trips(corner_reach, tmp_path):
    from vsplan.problem import save_problem
    assert corner_reach.planner.rotation_degree == "auto"
    d = corner_reach.to_dict()
    d["planner"]["rotation_degree"] = "Auto"
    assert problem_from_dict(d).planner.rotation_degree == "auto"
    save_problem(corner_reach, tmp_path / "p.yaml")
    assert load_problem(tmp_path / "p.yaml").planner == corner_reach.planner
