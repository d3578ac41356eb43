"""Every system's `.. pydrake_system::` docstring lists exactly the ports it declares."""

import re

import numpy as np
import pytest
from pydrake.geometry import FrameId
from pydrake.math import RigidTransform

from vsplan.examples import K_PAPER
from vsplan.sim.arm import CAMERA_FRAME, ArmConfig, make_arm_plant
from vsplan.sim.scenario import load_scenario, make_station_config, resolve
from vsplan.sim.station import MakeServoingStation
from vsplan.systems.camera_to_joints import CameraVelocityToJointCommand
from vsplan.systems.controller import ImageTrackingController
from vsplan.systems.features import DotFeatureTracker
from vsplan.systems.free_camera import FreeFlyingCamera, PinholeFeatureSensor
from vsplan.systems.reference import FixedImageGoal, PlannedReference
from vsplan.systems.window_camera import WindowedColorCamera


def _documented(doc: str, kind: str) -> list[str]:
    block = re.search(rf"{kind}:\n((?:\s+- \S+\n)+)", doc)
    return re.findall(r"- (\S+)", block.group(1)) if block else []


def _systems():
    points = np.zeros((4, 2))
    yield DotFeatureTracker(points, (640, 480))
    yield PlannedReference(FixedImageGoal(points, np.ones(4)), 1.0)
    yield ImageTrackingController(4, K_PAPER)
    yield CameraVelocityToJointCommand(make_arm_plant(ArmConfig().X_WBase()), CAMERA_FRAME,
                                       np.zeros(6))
    yield FreeFlyingCamera(RigidTransform())
    yield PinholeFeatureSensor(np.ones((4, 3)), K_PAPER, (640, 480))
    yield WindowedColorCamera("renderer", FrameId.get_new_id(), RigidTransform(), K_PAPER,
                              (640, 480), (0.01, 10.0))


@pytest.mark.parametrize("system", list(_systems()), ids=lambda s: type(s).__name__)
def test_docstring_lists_the_declared_ports(system):
    doc = type(system).__doc__
    assert ".. pydrake_system::" in doc
    inputs = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
    outputs = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    assert _documented(doc, "input_ports") == inputs
    assert _documented(doc, "output_ports") == outputs


def test_station_exports_the_documented_ports():
    station = MakeServoingStation(make_station_config(resolve(load_scenario("fig2"))))
    doc = MakeServoingStation.__doc__
    inputs = [station.get_input_port(i).get_name() for i in range(station.num_input_ports())]
    outputs = [station.get_output_port(i).get_name() for i in range(station.num_output_ports())]
    assert _documented(doc, "input_ports") == inputs
    assert _documented(doc, "output_ports") == outputs
