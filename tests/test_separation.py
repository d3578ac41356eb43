"""Initial separating planes for the camera points (vsplan.planner.separation): known answers."""

import dataclasses

import numpy as np
import pytest

from vsplan.batch.config import load_config, shipped_configs
from vsplan.batch.sampling import make_run
from vsplan.planner import plan
from vsplan.planner.planning import start_planning
from vsplan.planner.separation import BENDS, initial_separation, separating_direction
from vsplan.problem import problem_from_dict
from vsplan.sim.scenario import make_station_config, resolve, scenario_from_dict
from vsplan.sim.simulation import make_problem
from vsplan.sim.teach import ArmTeacher

#: fig2_arm_obstacle_moved's run 7: the sphere moved so that the camera housing at the desired
#: view is 33 mm from it (13 mm beyond the 20 mm clearance).
MOVED_SPHERE_RUN = 7


def test_separating_direction_of_two_points_is_their_bisector():
    n, margin = separating_direction(np.array([[2.0, 0.0, 0.0], [0.0, 2.0, 0.0]]))
    np.testing.assert_allclose(n, [np.sqrt(0.5), np.sqrt(0.5), 0.0], atol=1e-6)
    assert margin == pytest.approx(np.sqrt(2.0), abs=1e-6)


def test_points_around_the_origin_cannot_be_separated():
    V = np.array([[1.0, 0.0, 0.0], [-1.0, 0.1, 0.0], [0.0, -1.0, 0.2], [0.0, 1.0, -0.3]])
    assert separating_direction(V)[1] <= 1e-6


def test_separating_direction_beats_every_sampled_direction():
    rng = np.random.default_rng(3)
    directions = rng.normal(size=(4000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    for _ in range(20):
        V = rng.normal(size=(12, 3)) * 0.3 + rng.normal(size=3)
        n, margin = separating_direction(V)
        assert np.linalg.norm(n) == pytest.approx(1.0)
        assert margin == pytest.approx(np.min(V @ n))
        assert margin >= np.max(np.min(V @ directions.T, axis=0)) - 1e-6


@pytest.fixture(scope="module")
def moved_sphere_problem() -> dict:
    """The planner's problem of fig2_arm_obstacle_moved's run 7 (taught views, housing points)."""
    run = make_run(load_config(shipped_configs()["fig2_arm_obstacle_moved"]), MOVED_SPHERE_RUN)
    r = resolve(scenario_from_dict(run.scenario, name=run.scenario["name"]))
    teacher = ArmTeacher(make_station_config(r), r.points_W)
    desired, initial = teacher.view(r.X_WC_desired, "desired"), teacher.view(r.X_WC_initial, "initial")
    return make_problem(r, desired.features_px, initial.features_px)


def housing_slack_at_goal(problem: dict, normal: np.ndarray) -> float:
    """min_j n'(o_j - c) - (radius + clearance) over the camera center and its points at the
    desired view (a = 1: t = 0, R = I, where nothing can move), meters."""
    points = np.vstack([np.zeros(3), np.asarray(problem["planner"]["camera_points"], float)])
    sphere = problem["obstacles"][0]
    rho = sphere["radius"] + problem["planner"]["obstacle_clearance"]
    return float(np.min((points - np.asarray(sphere["center"])) @ normal) - rho)


def test_planes_bent_for_the_center_cut_through_the_housing_at_the_goal(moved_sphere_problem):
    # What made the first convex step infeasible: on every detour side, the last sub-interval's
    # plane, bent for the camera center alone, leaves housing points on the sphere's side at
    # a = 1, where they cannot move.
    p = problem_from_dict(moved_sphere_problem)
    center_only = start_planning(dataclasses.replace(p, planner=dataclasses.replace(p.planner, camera_points=())))
    for bend in range(BENDS):
        normals, _ = initial_separation(center_only, 16, bend)
        assert housing_slack_at_goal(moved_sphere_problem, normals[0][-1]) < -1e-3
    # The planes aimed at the camera points keep the housing out at a = 1 on every side.
    run = start_planning(p)
    for bend in range(BENDS):
        normals, _ = initial_separation(run, 16, bend)
        assert housing_slack_at_goal(moved_sphere_problem, normals[0][-1]) >= 0.0


def test_the_moved_sphere_is_certified_with_every_camera_point_clear(moved_sphere_problem):
    result = plan(problem_from_dict(moved_sphere_problem))
    assert result.certified, result.reason
    assert result.margins["min_obstacle_clearance"] >= 0.02
    # Independently of the verification: dense samples of every camera point of the plan.
    points = np.vstack([np.zeros(3), np.asarray(moved_sphere_problem["planner"]["camera_points"], float)])
    sphere = moved_sphere_problem["obstacles"][0]
    gaps = []
    for a in np.linspace(0.0, 1.0, 1001):
        X = result.camera_pose(a)
        P = X.translation() + points @ X.rotation().matrix().T
        gaps.append(np.linalg.norm(P - np.asarray(sphere["center"]), axis=1).min() - sphere["radius"])
    assert min(gaps) >= 0.02 - 1e-9
    assert min(gaps) <= 0.035  # the housing does pass close to the sphere (13 mm beyond at the goal)
