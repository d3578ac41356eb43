"""Teaching by showing (paper §1): take the desired view, then the initial view, and measure them.

With the arm the camera is brought to each pose by inverse kinematics and the rendered image's dots
are extracted; in free-camera mode the true points are projected analytically. The paper assumes
the correspondences between the views are known: each measured blob is labelled with the nearest
true projection (that is the only use of ground truth here); the planner then receives only the
measured centroids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from vsplan.errors import VsplanError
from vsplan.geometry import project
from vsplan.sim.arm import make_arm_plant, solve_camera_ik
from vsplan.sim.station import MakeServoingStation, StationConfig
from vsplan.systems.features import dark_blob_centroids, label_blobs
from vsplan.systems.free_camera import visible

#: Largest distance between a true projection and the blob labelled with it, pixels.
LABEL_GATE_PX = 8.0


@dataclass
class TaughtView:
    """One taught view.

    Attributes:
        features_px: (n, 2) measured features, pixels.
        X_WC: the camera pose at which the view was taken (W).
        q: (6,) arm joint positions (arm mode) or None.
    """

    features_px: np.ndarray
    X_WC: RigidTransform
    q: np.ndarray | None = None


def _check_all_found(found: np.ndarray, which: str) -> None:
    if not found.all():
        missing = np.flatnonzero(~found).tolist()
        raise VsplanError(f"the taught {which} view misses {len(missing)} of {len(found)} features "
                          f"(points {missing}): move the camera so that every point is visible")


def teach_free(points_W: np.ndarray, K: np.ndarray, image_size: tuple[int, int],
               X_WC: RigidTransform, which: str) -> TaughtView:
    """Analytic view: true projections with the true K; a point off the image is an error."""
    p, depth = project(K, X_WC.rotation().matrix(), X_WC.translation(), points_W)
    _check_all_found(visible(p, depth, image_size), which)
    return TaughtView(p, X_WC)


class ArmTeacher:
    """Brings the arm's camera to a pose, renders it at full resolution (the station's
    camera.color_image) and extracts the labelled dot centroids."""

    def __init__(self, config: StationConfig, points_W: np.ndarray, q_seed: np.ndarray | None = None):
        """Args: config: the station; points_W: (n, 3) true points (labels); q_seed: IK seed."""
        self._config = config
        self._points_W = np.asarray(points_W, float)
        self._arm_plant = make_arm_plant(config.arm.X_WBase())
        self._station = MakeServoingStation(config)
        self._context = self._station.CreateDefaultContext()
        self._plant = self._station.GetSubsystemByName("plant")
        self._q_seed = q_seed

    def view(self, X_WC: RigidTransform, which: str) -> TaughtView:
        """The taught view at X_WC (W).

        Raises:
            VsplanError: when the arm cannot reach X_WC or a feature is missing in the image.
        """
        q = solve_camera_ik(self._arm_plant, X_WC, self._q_seed, tol_m=2e-5, tol_rad=2e-5,
                            what=f"{which} pose")
        self._plant.SetPositions(self._plant.GetMyMutableContextFromRoot(self._context), q)
        X_true = self._station.GetOutputPort("camera.X_WC").Eval(self._context)
        rgb = self._station.GetOutputPort("camera.color_image").Eval(self._context).data
        expected, _ = project(self._config.K, X_true.rotation().matrix(), X_true.translation(),
                              self._points_W)
        blobs = dark_blob_centroids(rgb)
        features, found = label_blobs(blobs, expected, LABEL_GATE_PX)
        _check_all_found(found, which)
        return TaughtView(features, X_true, q)
