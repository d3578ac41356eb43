"""The rendered station: the arm reaches taught poses and rendered dots sit on their projections."""

from functools import lru_cache

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from pydrake.math import RigidTransform, RollPitchYaw

from vsplan.errors import VsplanError
from vsplan.geometry import project
from vsplan.scenes.arm import camera_pose_W, make_arm_plant, solve_camera_ik
from vsplan.scenes.scenario import load_scenario, make_station_config, resolve
from vsplan.scenes.station import MakeServoingStation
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


def _render_at(X_WC):
    scene, config, station, context, arm_plant = _station()
    q = solve_camera_ik(arm_plant, X_WC)
    plant = station.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
    X_true = station.GetOutputPort("camera.X_WC").Eval(context)
    image = station.GetOutputPort("camera.color_image").Eval(context)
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
    from vsplan.scenes.arm import arm_obstacle_clearance

    scene, _, _, _, arm_plant = _station()
    q = solve_camera_ik(arm_plant, scene.X_WC_initial)
    X = camera_pose_W(arm_plant, q)
    # A sphere 0.1 m in front of the camera is clear of the arm (everything is behind the lens)...
    ahead = X.multiply(np.array([0.0, 0.0, 0.1]))
    assert arm_obstacle_clearance(arm_plant, q[None], ahead[None], [0.03])[0] > 0.03
    # ...a sphere 0.1 m behind it touches the wrist.
    behind = X.multiply(np.array([0.0, 0.0, -0.1]))
    assert arm_obstacle_clearance(arm_plant, q[None], behind[None], [0.03])[0] < 0.0
