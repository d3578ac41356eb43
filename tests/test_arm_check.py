"""Whole-arm check of a plan before anything moves (vsplan.sim.arm_check): known answers."""

import copy
import itertools
import re

import numpy as np
import pytest
import yaml
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation

from vsplan.estimation.uncertainty import Z99
from vsplan.examples import Sphere
from vsplan.path_deviation import DeviationBounds
from vsplan.planner import plan
from vsplan.plans import load_plan
from vsplan.problem import problem_from_dict
from vsplan.sim.arm import make_arm_plant, solve_camera_ik
from vsplan.sim.arm_check import ArmCollisionModel, check_arm_plan, corrected_path, joint_speeds
from vsplan.sim.real_path import pair_bounds, real_path_model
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


# ---------------------------------------------------------------- the real path (robust plans)

@pytest.fixture(scope="module")
def robust_fig2_model():
    """The arm's Fig. 2 with the dice's model, planned `robust` with K_hat's error declared in a
    10 % / 20 px box (eq. 38's error lies inside) and no obstacle: the plan, its problem, the
    real path's model, the scene and the initial view."""
    data = yaml.safe_load(open(shipped_scenarios()["fig2_model"]))
    data["planner"]["uncertainty"] = "robust"
    data["camera"]["K_hat_uncertainty"] = {"focal_rel": 0.1, "principal_px": 20}
    data["obstacles"] = []
    r = resolve(scenario_from_dict(data))
    station = make_station_config(r)
    teacher = ArmTeacher(station, r.points_W)
    desired, initial = teacher.view(r.X_WC_desired, "desired"), teacher.view(r.X_WC_initial, "initial")
    problem = make_problem(r, desired.features_px, initial.features_px)
    robust = plan(problem_from_dict(problem))
    assert robust.certified, robust.reason
    return r, station, initial, problem, robust, real_path_model(robust, problem)


def _beside_wrist(r, station, initial, plan_, offset):
    """A 3 cm sphere `offset` (W, meters) from wrist 2's capsule end halfway along the plan."""
    nominal = check_arm_plan(plan_, station.arm.X_WBase(), r.X_WC_desired, initial.q, [], 0.02, 8.0)
    model = ArmCollisionModel(station.arm.X_WBase(), [], table=False)
    model.plant.SetPositions(model.plant_context, nominal.q[200])
    X_WL = model.plant.GetBodyByName("wrist_2_link").EvalPoseInWorld(model.plant_context)
    return Sphere(tuple(X_WL.multiply(np.array([0.0, 0.0, 0.05])) + np.asarray(offset)), 0.03), nominal.q[200]


def _moved_camera(model, q, R_WD, v):
    """Joints that put the camera at its pose at q moved by the pose deviation v = [w; d_0]
    (F_des): orientation exp([R_WD w]x) R_WC, center p_WC + R_WD d_0 (re-solved IK)."""
    X = model.camera_pose(q)
    R = Rotation.from_rotvec(R_WD @ v[:3]).as_matrix() @ X.rotation().matrix()
    moved = model.follow(RigidTransform(RotationMatrix(R), X.translation() + R_WD @ v[3:]), q)
    assert moved is not None
    return moved


def _pose_bounds(spread, moved) -> DeviationBounds:
    """Deviation bounds that hold only the pose deviation, the same at every sample."""
    S = 17
    return DeviationBounds(np.linspace(0.0, 1.0, S), np.zeros((S, 1)), np.zeros((S, 1, 3, 3)),
                           np.zeros((S, 1, 3, 4)), np.zeros((0, 3, 3)), np.zeros((0, 3, 4)),
                           np.broadcast_to(spread, (S, 6, 6)), np.broadcast_to(moved, (S, 6, 4)))


def test_the_first_order_loss_is_the_distance_change_of_the_box_corner_and_of_the_noise(robust_fig2_model):
    r, station, initial, _, robust, _ = robust_fig2_model
    sphere, q = _beside_wrist(r, station, initial, robust, [0.0, 0.0, -0.13])
    model = ArmCollisionModel(station.arm.X_WBase(), [sphere], table=False)
    R_WD = r.X_WC_desired.rotation().matrix()
    rng = np.random.default_rng(3)
    M = np.vstack([0.004 * rng.standard_normal((3, 4)), 0.003 * rng.standard_normal((3, 4))])  # rad, m
    pairs, move, _ = pair_bounds(model, q[None], np.array([0.5]), _pose_bounds(np.zeros((6, 6)), M),
                                 R_WD, np.inf)
    assert set(pairs.link) >= {"wrist_1_link", "wrist_2_link", "camera_link", "forearm_link"}
    axes, origins, bodies = model.joint_axes(q)  # the camera Jacobian from the joint axes
    camera = bodies[model.link_bodies.index(model.camera_body)]
    np.testing.assert_allclose(np.vstack([axes.T, np.cross(axes, camera - origins).T]), model.camera_jacobian(q),
                               atol=1e-12)
    # The box's worst corner, found by re-solving IK at every corner: each pair's largest
    # decrease is its loss and each joint's largest move its bound, to first order.
    decrease, joint = np.zeros(len(pairs.link)), np.zeros(6)
    for corner in itertools.product((-1.0, 1.0), repeat=4):
        moved = _moved_camera(model, q, R_WD, M @ np.array(corner))
        decrease = np.maximum(decrease, pairs.distance - [d for *_, d in model.distances(moved)])
        joint = np.maximum(joint, np.abs(moved - q))
    # mm-sized losses (the comparison is not round-off), except the shoulder's: its capsule lies
    # on the base joint's axis, so its distance does not change to first order.
    assert pairs.loss[pairs.link != "shoulder_link"].min() > 1e-3 > 1e-9 > pairs.loss[pairs.link == "shoulder_link"].max()
    np.testing.assert_allclose(decrease, pairs.loss, rtol=0.03, atol=5e-5)
    np.testing.assert_allclose(joint, move[0], rtol=0.03, atol=1e-4)
    # The noise: the row g of d(distance) / d[w; d_0] by central differences of re-solved IK;
    # the loss is Z99 sqrt(g' S g) (no box).
    step = 1e-5
    g = np.array([(np.array([d for *_, d in model.distances(_moved_camera(model, q, R_WD, step * e))])
                   - [d for *_, d in model.distances(_moved_camera(model, q, R_WD, -step * e))]) / (2 * step)
                  for e in np.eye(6)]).T  # (pairs, 6)
    A = rng.standard_normal((6, 6)) * 1e-3
    spread = A @ A.T
    noisy, _, _ = pair_bounds(model, q[None], np.array([0.5]), _pose_bounds(spread, np.zeros((6, 4))), R_WD, np.inf)
    np.testing.assert_allclose(noisy.loss, Z99 * np.sqrt(np.einsum("ki,ij,kj->k", g, spread, g)), rtol=1e-3, atol=1e-9)


def test_a_plan_whose_planned_path_passes_is_refused_on_the_real_path(robust_fig2_model):
    r, station, initial, problem, robust, real = robust_fig2_model
    assert len(real.scales) == 3 and real.scales[0] < 0.95 and real.scales[-1] > 1.05
    # A sphere under the wrist, 5 cm from every link on the planned path; on the real path (the
    # scale range's ends, the pose deviation under K_hat's 10 % / 20 px box) a link may pass
    # within the 2 cm clearance.
    sphere, _ = _beside_wrist(r, station, initial, robust, [0.0, 0.0, -0.15])
    args = (robust, station.arm.X_WBase(), r.X_WC_desired, initial.q, [sphere], 0.02, 8.0)
    nominal = check_arm_plan(*args)
    assert nominal.ok and nominal.real_path is None and 0.04 < nominal.min_clearance_m < 0.06, nominal.reason
    check = check_arm_plan(*args, real_path=real)
    assert not check.ok and check.failure == "collision_path" and check.on_real_path
    found = check.real_path
    assert found["link"] not in ("camera_link", "wrist_3_link") and found["obstacle"] == 0
    assert 0.0 < found["min_clearance_m"] < 0.02 < found["loss_m"] and found["scale"] in real.scales
    assert found["min_clearance_m"] < nominal.min_clearance_m - 0.02
    assert re.fullmatch(rf"{found['link']} may come within \d+\.\d mm of obstacle 0 at a = 0\.\d\d on the real path "
                        r"\(20 mm asked; scale \d\.\d{3}, \d+\.\d mm lost to the pose deviation, linearized 99 %\)",
                        check.reason), check.reason
    assert check.offending() == (found["link"], 0, found["min_clearance_m"])
    # Replanned a bounded number of times: first a wider planner clearance (by the shortfall
    # plus 5 mm), then higher degrees; the plan still fails (the sphere is not in its problem),
    # so it is refused (simulate then runs nothing: refused_summary).
    scene = Scene(ArmCollisionModel(station.arm.X_WBase(), [sphere]), r.X_WC_desired)
    around = plan_around_arm(problem, robust, check, scene, lambda p: robust,
                             lambda p, q: check_arm_plan(*args, real_path=real_path_model(p, q)))
    assert not around.check.ok and around.check is check and around.plan is robust
    changes = [attempt["change"] for attempt in around.attempts]
    assert 1 <= len(changes) <= REPLAN_ATTEMPTS
    wanted = 0.02 + (0.02 - found["min_clearance_m"]) + 0.005
    assert changes[0] == f"planner clearance {1e3 * wanted:.1f} mm"
    assert all(attempt["arm_check"].endswith("linearized 99 %)") for attempt in around.attempts
               if attempt["arm_check"])


def test_a_robust_plan_without_obstacles_passes_the_real_path_and_nominal_plans_are_not_checked_on_it(
        robust_fig2_model):
    r, station, initial, problem, robust, real = robust_fig2_model
    check = check_arm_plan(robust, station.arm.X_WBase(), r.X_WC_desired, initial.q, [], 0.02, 8.0,
                           real_path=real)
    assert check.ok and check.real_path["min_clearance_m"] is None, check.reason
    assert check.real_path["max_loss_m"] > 0.01 and check.real_path["min_table_clearance_m"] > 0.02
    assert check.real_path["min_singular_value"] >= 0.02 and check.real_path["max_joint_speed_ratio"] < 1.0
    nominal = copy.deepcopy(problem)
    nominal["planner"]["uncertainty"] = "nominal"
    assert real_path_model(plan(problem_from_dict(nominal)), nominal) is None
    assert real_path_model(robust, problem).scales == real.scales


def test_a_trailing_link_in_a_sphere_tries_the_detour_sides_toward_the_base_first():
    """Base at the origin of W, a sphere 0.5 m away along x and 0.3 m up, F_des turned 90 deg
    about z (x_D = y_W, y_D = -x_W): the direction toward the base is mostly +y in F_des, so of
    four sides about the line +y comes first for wrist 1 and -y last; a camera-rigid link, the
    table and other failures keep the shortest-detour order."""
    from vsplan.sim.arm_check import ArmCheck
    from vsplan.sim.replan import ranked_sides, sphere_side_toward_base

    model = ArmCollisionModel(RigidTransform(), [Sphere((0.5, 0.0, 0.3), 0.05)])
    R_WD = RotationMatrix.MakeZRotation(np.pi / 2)          # x_D = y_W, y_D = -x_W
    scene = Scene(model, RigidTransform(R_WD, [0.5, 0.0, 0.8]))
    toward = sphere_side_toward_base(ArmCheck(False, "", "collision", 0.01, "wrist_1_link", 0), scene)
    expected_D = R_WD.inverse().multiply(np.array([-0.5, 0.0, -0.3]) / np.hypot(0.5, 0.3))
    np.testing.assert_allclose(toward, expected_D, atol=1e-12)
    assert expected_D[1] > 0.8                                # mostly +y in F_des
    sides = [np.array(v, float) for v in ([1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0])]
    wrist = ArmCheck(False, "", "collision", -0.002, "wrist_1_link", 0)
    assert [s.tolist() for s in ranked_sides(sides, wrist, scene)][:1] == [[0.0, 1.0, 0.0]]
    assert [s.tolist() for s in ranked_sides(sides, wrist, scene)][-1] == [0.0, -1.0, 0.0]
    natural_order = ranked_sides(sides, None, scene)          # nearest to the natural side first
    for other in (ArmCheck(False, "", "collision", 0.01, "camera_link", 0),
                  ArmCheck(False, "", "table", 0.01, "wrist_1_link", "table"),
                  ArmCheck(False, "", "joint_limit")):
        assert sphere_side_toward_base(other, scene) is None
        assert [s.tolist() for s in ranked_sides(sides, other, scene)] == [s.tolist() for s in natural_order]
