"""Drake systems of the closed servo loop, each a LeafSystem with a `.. pydrake_system::` docstring.

    from vsplan.systems import ImageTrackingController, PlannedReference, PinholeFeatureSensor

Feature sources (DotFeatureTracker, PinholeFeatureSensor), the reference (PlannedReference), the
controller (ImageTrackingController), and the two ways of moving the camera: the arm's
differential IK (CameraVelocityToJointCommand) and the free-flying camera (FreeFlyingCamera);
WindowedColorCamera renders only the part of the image a tracker searches.
ControllerGains and BlobParams configure them. The image trajectories a PlannedReference can
follow besides a Plan are in vsplan.systems.reference; helpers that add the systems to a
DiagramBuilder are in vsplan.sim.servo (AddPlannedServoLoop, ...).
"""

from vsplan.systems.camera_to_joints import CameraVelocityToJointCommand
from vsplan.systems.controller import ControllerGains, ImageTrackingController
from vsplan.systems.features import BlobParams, DotFeatureTracker
from vsplan.systems.free_camera import FreeFlyingCamera, PinholeFeatureSensor
from vsplan.systems.reference import PlannedReference
from vsplan.systems.window_camera import WindowedColorCamera

__all__ = [
    "BlobParams",
    "CameraVelocityToJointCommand",
    "ControllerGains",
    "DotFeatureTracker",
    "FreeFlyingCamera",
    "ImageTrackingController",
    "PinholeFeatureSensor",
    "PlannedReference",
    "WindowedColorCamera",
]
