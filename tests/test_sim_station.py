"""The rendered station: the arm reaches taught poses and rendered dots sit on their projections."""

from functools import lru_cache

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from pydrake.math import RigidTransform, RollPitchYaw

from vsplan.errors import VsplanError
from vsplan.geometry import project
from vsplan.sim.arm import camera_pose_W, make_arm_plant, solve_camera_ik
from vsplan.sim.scenario import load_scenario, make_station_config, resolve
from vsplan.sim.station import MakeServoingStation
from vsplan.systems.features import dark_blob_centroids, label_blobs


class _Scene:
    """The Fig. 2 scenario's dice, cameras and obstacle (the rendered known answer)."""

    def __init__(self):
        self.r = resolve(load_scenario("fig2"))
        self.X_WC_desired, self.X_WC_initial = self.r.X_WC_desired, self.r.X_WC_initial

    def image_points(self, X_WC):
        return project(self.r.K, X_WC.rotation().matrix(), X_WC.translation(), self.r.points_W)[0]


@lru_cache(maxsize=1)
def _station():
    scene = _Scene()
    config = make_station_config(scene.r)
    station = MakeServoingStation(config)
    context = station.CreateDefaultContext()
    return scene, config, station, context, make_arm_plant(config.arm.X_WBase())


def _render_at(X_WC, port="camera.color_image"):
    scene, config, station, context, arm_plant = _station()
    q = solve_camera_ik(arm_plant, X_WC)
    plant = station.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
    X_true = station.GetOutputPort("camera.X_WC").Eval(context)
    image = station.GetOutputPort(port).Eval(context)
    return X_true, np.array(image.data, copy=True)


@pytest.mark.parametrize("which", ["desired", "initial"])
def test_rendered_dot_centroids_match_analytic_projection(which):
    scene = _station()[0]
    X_WC = scene.X_WC_desired if which == "desired" else scene.X_WC_initial
    X_true, rgb = _render_at(X_WC)
    assert np.linalg.norm(X_true.translation() - X_WC.translation()) < 2e-4
    expected = scene.image_points(X_true)
    features, found = label_blobs(dark_blob_centroids(rgb), expected, gate_px=5.0)
    assert found.all()
    assert np.max(np.linalg.norm(features - expected, axis=1)) < 0.5


@pytest.mark.parametrize("which", ["desired", "initial"])
def test_the_window_image_is_the_whole_image_inside_the_window(which):
    """camera.window_image renders only the window (with the principal point) at full
    resolution: its pixels are the whole image's there, but for a few edge pixels the rasterizer
    rounds the other way (a shift of the viewport by whole pixels is not exact in floating
    point), and its dots' centroids are the whole image's within 0.1 px."""
    from vsplan.systems.features import BlobParams, GATE_PX, window_around

    scene, config, station, context, arm_plant = _station()
    X_WC = scene.X_WC_desired if which == "desired" else scene.X_WC_initial
    plant = station.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), solve_camera_ik(arm_plant, X_WC))
    X_true = station.GetOutputPort("camera.X_WC").Eval(context)
    expected = scene.image_points(X_true)
    window = window_around(expected, GATE_PX + BlobParams().kernel_px)
    station.GetInputPort("camera.window").FixValue(context, np.array(window))
    whole = station.GetOutputPort("camera.color_image").Eval(context).data
    part = station.GetOutputPort("camera.window_image").Eval(context).data
    u0, v0 = station.GetOutputPort("camera.window_origin").Eval(context).astype(int)
    assert (u0, v0) == (int(np.floor(window[0])), int(np.floor(window[1])))
    assert part.shape[:2] == (int(np.ceil(window[3])) - v0, int(np.ceil(window[2])) - u0)
    assert part.shape[0] * part.shape[1] < 0.5 * whole.shape[0] * whole.shape[1]
    same = whole[v0:v0 + part.shape[0], u0:u0 + part.shape[1]] == part
    assert np.mean(same.all(axis=2)) > 0.999
    from_part = dark_blob_centroids(part, window_px=window, origin_px=(u0, v0))
    from_whole = dark_blob_centroids(whole, window_px=window)
    assert from_part.shape == from_whole.shape and len(from_part) >= len(expected)
    assert np.max(np.abs(np.sort(from_part, axis=0) - np.sort(from_whole, axis=0))) < 0.1
    features, found = label_blobs(from_part, expected, gate_px=5.0)
    assert found.all()
    assert np.max(np.linalg.norm(features - expected, axis=1)) < 0.5


@settings(max_examples=8, deadline=None)
@given(dx=st.floats(-0.03, 0.03), dy=st.floats(-0.03, 0.03), dz=st.floats(-0.03, 0.03),
       roll=st.floats(-0.3, 0.3))
def test_centroids_match_projection_around_desired_pose(dx, dy, dz, roll):
    scene = _station()[0]
    X_WC = scene.X_WC_desired.multiply(RigidTransform(RollPitchYaw(0, 0, roll), [dx, dy, dz]))
    X_true, rgb = _render_at(X_WC)
    expected = scene.image_points(X_true)
    features, found = label_blobs(dark_blob_centroids(rgb), expected, gate_px=5.0)
    assert found.all()
    assert np.max(np.linalg.norm(features - expected, axis=1)) < 0.6


def test_unreachable_pose_is_a_one_line_error():
    arm_plant = _station()[4]
    far = RigidTransform([3.0, 0.0, 0.3])
    with pytest.raises(VsplanError, match="cannot reach") as info:
        solve_camera_ik(arm_plant, far, what="initial pose")
    assert "\n" not in str(info.value)


def test_inverse_kinematics_round_trip():
    scene, _, _, _, arm_plant = _station()
    q = solve_camera_ik(arm_plant, scene.X_WC_initial)
    X = camera_pose_W(arm_plant, q)
    assert np.linalg.norm(X.translation() - scene.X_WC_initial.translation()) < 1e-4
    assert np.all(q >= arm_plant.GetPositionLowerLimits())
    assert np.all(q <= arm_plant.GetPositionUpperLimits())


def test_arm_clearance_of_capsules():
    from vsplan.examples import Sphere
    from vsplan.sim.arm_check import ArmCollisionModel

    scene, config, _, _, arm_plant = _station()
    q = solve_camera_ik(arm_plant, scene.X_WC_initial)
    X = camera_pose_W(arm_plant, q)

    def closest(center):
        model = ArmCollisionModel(config.arm.X_WBase(), [Sphere(tuple(center), 0.03)], table=False)
        return model.closest(q[None])["obstacle"]

    # A sphere 0.1 m in front of the camera is clear of the arm (everything is behind the lens):
    # the camera housing's capsule ends 4 mm behind the lens with radius 40 mm, so the gap is
    # 0.1 + 0.004 - 0.04 - 0.03 = 34 mm...
    d, link, obstacle, _ = closest(X.multiply(np.array([0.0, 0.0, 0.1])))
    assert d == pytest.approx(0.034, abs=1e-6) and link == "camera_link" and obstacle == 0
    # ...a sphere 0.1 m behind it touches the wrist.
    assert closest(X.multiply(np.array([0.0, 0.0, -0.1])))[0] < 0.0


def test_camera_rigid_capsules_are_the_housing_and_wrist_3():
    from vsplan.sim.arm import LINK_CAPSULES, camera_rigid_capsules

    scene, _, _, _, arm_plant = _station()
    capsules = camera_rigid_capsules(arm_plant)
    assert sorted(link for link, *_ in capsules) == ["camera_link", "wrist_3_link"]
    # Their ends are fixed in C: at two configurations, X_WC * end equals the link's own end in W.
    context = arm_plant.CreateDefaultContext()
    model = {(link, r): (a, b) for link, a, b, r in LINK_CAPSULES}
    for q in (solve_camera_ik(arm_plant, scene.X_WC_initial), solve_camera_ik(arm_plant, scene.X_WC_desired)):
        arm_plant.SetPositions(context, q)
        X_WC = camera_pose_W(arm_plant, q)
        for link, a_C, b_C, r in capsules:
            X_WL = arm_plant.GetFrameByName(link).CalcPoseInWorld(context)
            a_L, b_L = model[(link, r)]
            np.testing.assert_allclose(X_WC.multiply(a_C), X_WL.multiply(np.array(a_L)), atol=1e-12)
            np.testing.assert_allclose(X_WC.multiply(b_C), X_WL.multiply(np.array(b_L)), atol=1e-12)


def test_camera_link_points_enclose_the_camera_rigid_capsules():
    from scipy.spatial import ConvexHull

    from vsplan.sim.arm import ball_polytope, camera_link_points, camera_rigid_capsules

    # The ball polytope's faces are at the radius or beyond: it contains the ball.
    hull = ConvexHull(ball_polytope(0.04))
    assert np.min(-hull.equations[:, 3]) == pytest.approx(0.04, rel=1e-12)
    points = camera_link_points()
    assert points.shape == (40, 3)
    hull = ConvexHull(points)
    # Every point of every capsule surface is inside the hull of the camera points.
    rng = np.random.default_rng(0)
    for _, a, b, r in camera_rigid_capsules():
        u = rng.normal(size=(2000, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        surface = a + rng.uniform(0, 1, (2000, 1)) * (b - a) + r * u
        assert np.max(surface @ hull.equations[:, :3].T + hull.equations[:, 3]) <= 1e-12
    # ... and the hull is not much larger: its vertices are within 1.25 radii of the capsules' axes.
    assert np.max(np.linalg.norm(points[:, :2], axis=1)) < 1.25 * 0.04


def test_marker_backings_shrink_near_a_neighbor_and_close_discs_are_refused():
    from vsplan.sim.station import backing_radii

    centers = np.array([[0.0, 0.0, 0.0], [0.030, 0.0, 0.0], [0.2, 0.0, 0.0]])
    # 2.5 radii (16.25 mm) where there is room; (30 - 1) / 2 = 14.5 mm for the close pair.
    np.testing.assert_allclose(backing_radii(centers, 0.0065), [0.0145, 0.0145, 0.01625])
    with pytest.raises(VsplanError, match="discs 0 and 1 are 20.0 mm apart.*20.5 mm"):
        backing_radii(centers * [2 / 3, 1, 1], 0.0065)


def test_scenario_with_overlapping_markers_is_a_one_line_error():
    from vsplan.sim.scenario import scenario_from_dict

    data = {"format": 1, "target": {"points": [[0, 0, 0], [0.015, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]]},
            "cameras": {"initial": {"position": [0, 0, 0.5], "up": [1, 0, 0]},
                        "desired": {"position": [0, 0, 0.4], "up": [1, 0, 0]}},
            "robot": {"mode": "arm"}}
    with pytest.raises(VsplanError, match="'target.points': discs 0 and 1 are 15.0 mm apart"):
        scenario_from_dict(data)
    data["robot"] = {"mode": "free"}  # nothing is rendered: the points are only points
    assert len(scenario_from_dict(data).target.points) == 4


def test_dots_of_a_die_face_do_not_touch():
    from vsplan.examples import DOT_RADIUS_M, paper_dice

    for die in paper_dice():
        dots = die.dot_centers_W()
        distance = np.linalg.norm(dots[:, None] - dots[None], axis=2) + np.eye(len(dots))
        assert distance.min() > 2 * DOT_RADIUS_M + 0.003     # at least 3 mm of white between


def test_disc_markers_do_not_z_fight_with_the_table():
    """Six discs on the table seen from above (rotation_09pi_arm's desired view): the white ring
    of every marker (1.4 to 2.2 dot radii) is white in every pixel; with the backing's top at the
    table's height the table showed through in 38 of them."""
    r = resolve(load_scenario("rotation_09pi_arm"))
    config = make_station_config(r)
    station = MakeServoingStation(config)
    context = station.CreateDefaultContext()
    plant = station.GetSubsystemByName("plant")
    q = solve_camera_ik(make_arm_plant(config.arm.X_WBase()), r.X_WC_desired)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
    rgb = station.GetOutputPort("camera.color_image").Eval(context).data[..., :3]
    X = station.GetOutputPort("camera.X_WC").Eval(context)
    centers, depth = project(r.K, X.rotation().matrix(), X.translation(), r.points_W)
    v, u = np.mgrid[0:480, 0:640] + 0.5
    for (cu, cv), z in zip(centers, depth):
        rho = np.hypot((u - cu) / (r.K[0, 0] * r.spec.target.disc_radius / z),
                       (v - cv) / (r.K[1, 1] * r.spec.target.disc_radius / z))
        ring = rgb[(rho > 1.4) & (rho < 2.2)]
        assert len(ring) > 100 and ring.min() >= 225
