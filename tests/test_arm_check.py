"""Whole-arm check of a plan before anything moves (vsplan.sim.arm_check): known answers."""

import copy

import numpy as np
import pytest
import yaml

from vsplan.examples import Sphere
from vsplan.planner import plan
from vsplan.plans import load_plan
from vsplan.problem import problem_from_dict
from vsplan.sim.arm import make_arm_plant, solve_camera_ik
from vsplan.sim.arm_check import ArmCollisionModel, check_arm_plan, corrected_path, joint_speeds
from vsplan.sim.replan import REPLAN_ATTEMPTS, Scene, plan_around_arm
from vsplan.sim.sight_check import (
    MAX_VIEW_DEG,
    SightTargets,
    dice_normals_W,
    sight_clearance,
    sight_failure,
    sight_targets,
    view_angles_deg,
)
from vsplan.sim.teach import ArmTeacher
from vsplan.sim.scenario import (
    make_station_config,
    resolve,
    scenario_from_dict,
    shipped_scenarios,
)
from vsplan.sim.simulation import check_arm_run, make_problem, simulate

#: Where the Fig. 2 arm's wrist passes halfway along its plan (W, meters): an obstacle there is
#: 0.16 m from the camera path, so the certificate (camera and the links rigid with it) holds.
WRIST_OBSTACLE = [-0.555, -0.157, 0.29]


def _fig2(**changes) -> dict:
    data = copy.deepcopy(yaml.safe_load(open(shipped_scenarios()["fig2"])))
    data["controller"].update(tracking_time_s=4.0)
    data["duration_s"] = 6.0
    data.update(changes)
    return data


@pytest.fixture(scope="module")
def wrist_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("wrist")
    scenario = _fig2(obstacles=[{"center": WRIST_OBSTACLE, "radius": 0.04}])
    return simulate(scenario, out), out, resolve(scenario_from_dict(scenario))


def test_a_plan_whose_middle_links_cross_the_obstacle_is_refused_not_executed(wrist_run):
    summary, out, _ = wrist_run
    plan = load_plan(out / "plan.json")
    assert plan.certified and plan.margins["min_obstacle_clearance"] >= 0.02 - 1e-6
    check = summary["arm_check"]
    assert not check["ok"] and check["failure"] == "collision"
    assert check["link"] in ("forearm_link", "wrist_1_link", "wrist_2_link")
    assert check["link"] not in check["certified_links"]
    assert check["obstacle"] == 0 and check["min_clearance_m"] < -0.01
    assert 0.0 < check["abscissa"] < 1.0
    assert summary["reason"].startswith(f"refused before moving: {check['link']} enters obstacle 0 by")
    # Planned around a bounded number of times (other detour sides, higher degrees), in vain;
    # the summary reports the first refusal.
    changes = [attempt["change"] for attempt in summary["replans"]]
    assert 1 <= len(changes) <= REPLAN_ATTEMPTS and changes[0].startswith("detour side ")
    assert f"({len(changes)} new plans tried, none passed: see replans)" in summary["reason"]
    assert not summary["executed"] and not summary["success"]
    assert not (out / "log.npz").exists() and summary["frames"] == 0


def test_the_same_plan_is_feasible_without_the_obstacle(wrist_run):
    _, out, r = wrist_run
    plan = load_plan(out / "plan.json")
    X_WBase = make_station_config(r).arm.X_WBase()
    q0 = solve_camera_ik(make_arm_plant(X_WBase), r.X_WC_initial)
    check = check_arm_plan(plan, X_WBase, r.X_WC_desired, q0, [], 0.02, 4.0)
    assert check.ok and check.min_clearance_m is None, check.reason
    assert check.certified_links == ["wrist_3_link", "camera_link"]
    assert "wrist_2_link" in check.verified_links and "camera_link" not in check.verified_links
    # The table is 39 mm under the upper arm's end at the shoulder-lift axis (89 mm high,
    # capsule radius 50 mm); the joint housings at a constant height are not checked against it.
    assert check.min_table_clearance_m == pytest.approx(0.089159 - 0.05, abs=1e-4)
    # Continuous from q0; the joint path ends where the camera is the desired one.
    np.testing.assert_allclose(check.q[0], q0, atol=1e-5)
    assert np.max(np.abs(np.diff(check.q, axis=0))) < 0.05
    # Too fast a timing law is refused on the joint velocity limits.
    rushed = check_arm_plan(plan, X_WBase, r.X_WC_desired, q0, [], 0.02, 0.05)
    assert not rushed.ok and rushed.failure == "joint_speed" and rushed.max_joint_speed_ratio > 1


def test_corrected_path_starts_at_the_true_camera_and_ends_at_the_goal(wrist_run):
    _, out, r = wrist_run
    plan = load_plan(out / "plan.json")
    X_DC0 = r.X_WC_desired.inverse().multiply(r.X_WC_initial)
    path = corrected_path(plan, r.X_WC_desired, X_DC0, np.array([0.0, 1.0]))
    np.testing.assert_allclose(path[0].GetAsMatrix4(), r.X_WC_initial.GetAsMatrix4(), atol=1e-9)
    np.testing.assert_allclose(path[1].GetAsMatrix4(), r.X_WC_desired.GetAsMatrix4(), atol=1e-6)


def test_joint_speeds_follow_the_quintic_timing_law():
    # q = a (rad): |dq/dt| = da/dt, whose peak 30/16/T is at a = 0.5.
    a = np.linspace(0.0, 1.0, 101)
    speed = joint_speeds(np.tile(a[:, None], (1, 6)), a, 2.0)
    assert speed[50, 0] == pytest.approx(30.0 / 16.0 / 2.0, rel=1e-3)
    assert speed[0, 0] == pytest.approx(0.0, abs=1e-9)


def test_cli_refuses_the_wrist_plan_with_the_reason_and_a_failed_exit_code(tmp_path, capsys):
    from vsplan.cli import main

    path = tmp_path / "wrist.yaml"
    path.write_text(yaml.safe_dump(_fig2(obstacles=[{"center": WRIST_OBSTACLE, "radius": 0.04}])))
    assert main(["simulate", str(path), "-o", str(tmp_path / "out")]) == 1
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.startswith("result       FAILED (refused before moving: ")
    assert " enters obstacle 0 by " in last and " at a = " in last


# ---------------------------------------------------------------- what the camera sees

def test_view_angles_and_sight_clearance_known_values():
    point, normal = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])
    centers = np.array([[1.0, 0.0, 1.0], [0.0, 0.0, 2.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(view_angles_deg(centers, point, normal).ravel(), [45.0, 0.0, 90.0])
    camera = np.array([[0.0, 0.0, 2.0]])
    # A sphere of radius 5 cm 1 cm off the sight line hides the point by 4 cm; 10 cm off, it
    # keeps 5 cm; one behind the camera is measured from the camera center.
    assert sight_clearance(camera, point, [0.01, 0.0, 1.0], 0.05)[0, 0] == pytest.approx(-0.04)
    assert sight_clearance(camera, point, [0.1, 0.0, 1.0], 0.05)[0, 0] == pytest.approx(0.05)
    assert sight_clearance(camera, point, [0.0, 0.0, 3.0], 0.5)[0, 0] == pytest.approx(0.5)


def test_sight_failure_finds_the_oblique_point_and_tolerates_what_was_measured_at_the_ends():
    # One point with normal z; the camera moves on a circle of radius 1 from 72 deg to 60 deg
    # through 75 deg: the limit is max(71, 72 + 1) = 73 deg, exceeded by 2 deg at a = 0.25.
    degrees = np.array([72.0, 75.0, 70.0, 65.0, 60.0])
    centers = np.c_[np.sin(np.deg2rad(degrees)), np.zeros(5), np.cos(np.deg2rad(degrees))]
    targets = SightTargets(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))
    a = np.linspace(0.0, 1.0, 5)
    found = sight_failure(centers, a, targets, [])
    assert found["failure"] == "viewing" and found["point"] == 0
    assert found["abscissa"] == 0.25 and found["amount"] == pytest.approx(2.0)
    assert sight_failure(centers[[0, 2, 3, 4]], a[[0, 2, 3, 4]], targets, []) is None
    hidden = sight_failure(centers, a, targets, [Sphere((0.5 * centers[1, 0], 0.0, 0.5 * centers[1, 2]), 0.1)])
    assert hidden["failure"] == "occluded" and hidden["abscissa"] == 0.25
    assert hidden["amount"] == pytest.approx(0.1)


def test_dice_normals_follow_the_dice_order_then_the_discs():
    r = resolve(scenario_from_dict(yaml.safe_load(open(shipped_scenarios()["fig2_model"]))))
    normals = dice_normals_W(r.dice, 2, (0.0, 0.0, 2.0))
    assert normals.shape == (len(r.points_W) + 2, 3)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
    np.testing.assert_allclose(normals[-2:], [[0.0, 0.0, 1.0]] * 2)
    # Every die's dots face the desired camera (less than 90 deg).
    angles = view_angles_deg(r.X_WC_desired.translation()[None], r.points_W, normals[:-2])
    assert np.all(angles < 70.0)


# ---------------------------------------------------------------- replanning

@pytest.fixture(scope="module")
def fig2_model_first_plan():
    """The arm's Fig. 2 with the dice's model (noise seed 0): taught views, problem, first plan
    and its whole-arm check."""
    r = resolve(scenario_from_dict(yaml.safe_load(open(shipped_scenarios()["fig2_model"]))))
    station = make_station_config(r)
    teacher = ArmTeacher(station, r.points_W)
    desired, initial = teacher.view(r.X_WC_desired, "desired"), teacher.view(r.X_WC_initial, "initial")
    problem = make_problem(r, desired.features_px, initial.features_px)
    first = plan(problem_from_dict(problem))
    return r, station, initial, problem, first, check_arm_run(r, station, initial, first, problem)


def test_a_plan_that_loses_a_dot_is_replanned_toward_its_normal_and_passes(fig2_model_first_plan):
    r, station, initial, problem, first, check = fig2_model_first_plan
    # The certified plan's real path sees a dot of the third die (face normal toward the
    # image's top) at more than 71 deg from its face: the rendered loop would lose it.
    assert first.certified and not check.ok and check.failure == "viewing" and check.point == 8
    scene = Scene(ArmCollisionModel(station.arm.X_WBase(), r.obstacles_W), r.X_WC_desired,
                  sight_targets(r))
    around = plan_around_arm(problem, first, check, scene, lambda p: plan(problem_from_dict(p)),
                             lambda p, q: check_arm_run(r, station, initial, p, q))
    assert around.plan.certified and around.check.ok, around.attempts
    assert 1 <= len(around.attempts) <= REPLAN_ATTEMPTS
    # First the camera moves 30 mm along dot 8's face normal where it was lost (that plan's
    # housing then passes too close, so the clearance grows and another side is taken).
    assert around.attempts[0]["change"] == "camera moved 30 mm along the normal of point 8 at a = 0.42"
    assert any(w["at"] == pytest.approx(check.point_abscissa, abs=1e-6) for w in around.problem["workspace"])
    # Independently of the check: along the path the arm will follow, every dot is seen within
    # 71 deg of its face and every link keeps the 20 mm clearance.
    X_DC0 = r.X_WC_desired.inverse().multiply(r.X_WC_initial)
    path = corrected_path(around.plan, r.X_WC_desired, X_DC0, np.linspace(0.0, 1.0, 201))
    targets = sight_targets(r)
    angles = view_angles_deg(np.array([X.translation() for X in path]), targets.points_W,
                             targets.normals_W)
    assert angles[:, 5:].max() <= MAX_VIEW_DEG
    assert around.check.min_clearance_m >= 0.02
