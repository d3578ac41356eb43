"""Known-answer scenes: the paper's dice examples (§4, Figs. 1-3) and random synthetic scenes.

One place for ground truth, reused by the tests, the benchmarks, the notebooks and the simulator.
World frame W: the table top is the plane z = 0, z up, meters. Each scene knows the true camera
poses X_WC (camera axes x right, y down, z forward) and turns itself into a problem dictionary in
F_des (the frame of the desired camera), which is all the planner ever sees.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from vsplan.geometry import look_at, project
from vsplan.scene_problem import add_view_noise, problem_from_views, scale_entry  # noqa: F401

#: Side of each die, meters.
DIE_SIDE_M = 0.06
#: Radius of each dot on a die face, meters.
DOT_RADIUS_M = 0.0065
#: Offset of the corner dots from the face center along each face axis, meters.
DOT_OFFSET_M = 0.016

#: Intrinsics of paper eq. 37 (pixels) and the coarse estimate of eq. 38.
K_PAPER = np.array([[400.0, 0.0, 320.0], [0.0, 300.0, 240.0], [0.0, 0.0, 1.0]])
K_HAT_PAPER = np.array([[430.0, 0.0, 338.0], [0.0, 275.0, 250.0], [0.0, 0.0, 1.0]])
IMAGE_SIZE = (640, 480)

# Dot layouts in face coordinates (units of DOT_OFFSET_M) for the faces 2, 3 and 4.
_FACE_DOTS = {
    2: [(-1.0, -1.0), (1.0, 1.0)],
    3: [(-1.0, -1.0), (0.0, 0.0), (1.0, 1.0)],
    4: [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)],
}


@dataclass(frozen=True)
class Die:
    """A die on the table: its center (W, meters), yaw (radians) and the face shown toward -x."""

    center_W: tuple[float, float, float]
    yaw: float
    face: int
    face_normal_D: tuple[float, float, float]

    def pose(self) -> RigidTransform:
        """X_WDie: the die's frame (axes of the cube) in W."""
        return RigidTransform(RotationMatrix.MakeZRotation(self.yaw), np.array(self.center_W))

    def dot_centers_die(self) -> np.ndarray:
        """(k, 3) dot centers on the shown face, in the die frame, meters."""
        n = np.array(self.face_normal_D, float)
        a = np.roll(n, 1) if abs(n[2]) < 0.5 else np.array([1.0, 0.0, 0.0])
        b = np.cross(n, a)
        return np.array([0.5 * DIE_SIDE_M * n + DOT_OFFSET_M * (u * a + v * b)
                         for u, v in _FACE_DOTS[self.face]])

    def dot_centers_W(self) -> np.ndarray:
        """(k, 3) dot centers in W, meters."""
        return self.pose().multiply(self.dot_centers_die().T).T


def paper_dice() -> list[Die]:
    """The three dice of paper Fig. 1: faces 2 and 3 on vertical sides toward -x, face 4 on top."""
    h = DIE_SIDE_M / 2
    return [
        Die((-0.05, -0.10, h), -0.1, 2, (-1.0, 0.0, 0.0)),
        Die((0.05, 0.0, h), 0.17, 3, (-1.0, 0.0, 0.0)),
        Die((-0.03, 0.10, h), -0.5, 4, (0.0, 0.0, 1.0)),
    ]


@dataclass(frozen=True)
class Sphere:
    """A sphere obstacle: center (meters, frame given by context) and radius (meters)."""

    center: tuple[float, float, float]
    radius: float


@dataclass
class Scene:
    """Ground truth of a teaching-by-showing experiment.

    Attributes:
        points_W: (n, 3) object points in W, meters.
        X_WC_initial: true initial camera pose.
        X_WC_desired: true desired camera pose.
        K: true intrinsics, pixels.
        image_size: (width, height), pixels.
        obstacles_W: sphere obstacles in W.
        workspace_W: half-spaces (direction, origin, distance) in W: d'(t - o) >= w for every a.
        scale_points: indices (i, j) of two object points whose distance is known (CAD), or None.
        planner: planner options for the problem file.
    """

    points_W: np.ndarray
    X_WC_initial: RigidTransform
    X_WC_desired: RigidTransform
    K: np.ndarray = field(default_factory=lambda: K_PAPER.copy())
    image_size: tuple[int, int] = IMAGE_SIZE
    obstacles_W: list[Sphere] = field(default_factory=list)
    workspace_W: list[tuple] = field(default_factory=list)
    scale_points: tuple[int, int] | None = (0, 1)
    planner: dict = field(default_factory=dict)

    def X_DW(self) -> RigidTransform:
        """Pose of W in F_des."""
        return self.X_WC_desired.inverse()

    def points_D(self) -> np.ndarray:
        """(n, 3) object points in F_des, meters."""
        return self.X_DW().multiply(self.points_W.T).T

    def X_DC_initial(self) -> RigidTransform:
        """True initial camera pose in F_des."""
        return self.X_DW().multiply(self.X_WC_initial)

    def obstacles_D(self) -> list[Sphere]:
        """Obstacles expressed in F_des."""
        X = self.X_DW()
        return [Sphere(tuple(X.multiply(np.array(s.center))), s.radius) for s in self.obstacles_W]

    def image_points(self, X_WC: RigidTransform, K: np.ndarray | None = None) -> np.ndarray:
        """(n, 2) true projections (pixels) of the object points from camera pose X_WC."""
        p, _ = project(self.K if K is None else K, X_WC.rotation().matrix(), X_WC.translation(),
                       self.points_W)
        return p

    def to_problem(self, noise_px: float = 0.0, K_hat: np.ndarray | None = None,
                   seed: int = 0) -> dict:
        """A problem dictionary (the problem-file schema) as the planner would receive it
        (vsplan.scene_problem.problem_from_views, the builder the simulator uses too).

        Args:
            noise_px: half-width of the uniform image noise added to every coordinate, pixels.
            K_hat: intrinsics estimate given to the planner (default: the true K).
            seed: seed of the noise generator.
        """
        p_ini, p_des = add_view_noise(self.image_points(self.X_WC_initial),
                                      self.image_points(self.X_WC_desired), noise_px, seed,
                                      desired_first=False)
        return problem_from_views(self.points_W, self.X_WC_desired, p_ini, p_des,
                                  self.K if K_hat is None else K_hat, self.image_size,
                                  obstacles_W=self.obstacles_W, workspace_D=self.workspace_D(),
                                  scale_points=self.scale_points, planner=self.planner,
                                  noise_px=noise_px)

    def workspace_D(self) -> list[dict]:
        """The workspace half-spaces in F_des, as problem-file entries (meters)."""
        X = self.X_DW()
        return [{"direction": np.round(X.rotation().multiply(np.asarray(d, float)), 12).tolist(),
                 "origin": np.round(X.multiply(np.asarray(o, float)), 12).tolist(),
                 "distance": float(w)} for d, o, w in self.workspace_W]


def _camera(position, target=(0.0, 0.0, 0.03), roll=0.0) -> RigidTransform:
    return RigidTransform(RotationMatrix(look_at(np.array(position), np.array(target), roll=roll)),
                          np.array(position, float))


def fig1_scene() -> Scene:
    """Paper Fig. 1: three dice, the camera moves from the left to the right, one sphere between."""
    dice = paper_dice()
    points = np.vstack([d.dot_centers_W() for d in dice])
    X_ini = _camera((-0.15, -0.18, 0.20), roll=0.5)
    X_des = _camera((-0.22, 0.10, 0.18))
    mid = 0.5 * (X_ini.translation() + X_des.translation())
    return Scene(points, X_ini, X_des, obstacles_W=[Sphere(tuple(mid), 0.05)],
                 planner={"translation_degree": 2, "obstacle_clearance": 0.01})


def fig3_scene() -> Scene:
    """Paper Fig. 3: the Fig. 1 views with three obstacles; degree 2 fails, degree 3 succeeds.

    Two spheres block the straight line at a = 1/3 and a = 2/3, pushed slightly to opposite
    sides; a third sits just above the middle of the line; the workspace is a slab around the
    line (3.5 cm sideways, 1.5 cm up or down). A parabola (degree 2) bends to one side only and
    cannot pass both spheres inside the slab; a cubic can weave between them.
    """
    scene = fig1_scene()
    p0, p1 = scene.X_WC_initial.translation(), scene.X_WC_desired.translation()
    d = p1 - p0
    side = np.cross(d, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    up = np.cross(side, d)
    up /= np.linalg.norm(up)
    obstacles = [
        Sphere(tuple(p0 + d / 3 - 0.02 * side), 0.03),
        Sphere(tuple(p0 + 2 * d / 3 + 0.02 * side), 0.03),
        Sphere(tuple(p0 + d / 2 + 0.022 * up), 0.012),
    ]
    mid = tuple(p0 + d / 2)
    workspace = [(tuple(side), mid, -0.035), (tuple(-side), mid, -0.035),
                 (tuple(up), mid, -0.015), (tuple(-up), mid, -0.015)]
    return Scene(scene.points_W, scene.X_WC_initial, scene.X_WC_desired, obstacles_W=obstacles,
                 workspace_W=workspace, planner={"translation_degree": 3, "obstacle_clearance": 0.01})


def planar_scene(rotation_only: bool) -> Scene:
    """Twelve points on the plane z = 0 of W seen from 0.5 m; the initial camera is either a
    0.9 pi turn of the desired one about its optical axis (zero parallax) or a translated view."""
    rng = np.random.default_rng(4)
    points = np.column_stack([rng.uniform(-0.15, 0.15, (12, 2)), np.zeros(12)])
    X_des = _camera((0.05, -0.05, 0.5), target=(0.0, 0.0, 0.0))
    if rotation_only:
        X_ini = RigidTransform(X_des.rotation().multiply(RotationMatrix.MakeZRotation(0.9 * np.pi)),
                               X_des.translation())
    else:
        X_ini = _camera((-0.15, 0.1, 0.55), target=(0.0, 0.0, 0.0))
    return Scene(points, X_ini, X_des, scale_points=None)


def random_scene(n_points: int, seed: int, rotation_deg: float = 40.0) -> Scene:
    """A random 3D point cloud seen from two random cameras, for property tests and benchmarks.

    Points fill a 0.3 m box around the origin; both cameras stand about 0.8 m away looking at it.
    """
    rng = np.random.default_rng(seed)
    points = rng.uniform(-0.15, 0.15, (n_points, 3))

    def random_camera() -> RigidTransform:
        direction = rng.normal(size=3)
        direction[2] = abs(direction[2]) + 0.5
        direction /= np.linalg.norm(direction)
        roll = np.deg2rad(rng.uniform(-rotation_deg, rotation_deg))
        return _camera(0.8 * direction, target=rng.uniform(-0.03, 0.03, 3), roll=roll)

    return Scene(points, random_camera(), random_camera(), obstacles_W=[])


#: Names of the example problems shipped in vsplan/data.
SHIPPED_EXAMPLES = ("fig1", "fig3")


def example_path(name: str) -> Path:
    """Path of a shipped example problem file (vsplan/data/NAME.yaml)."""
    return Path(str(resources.files("vsplan") / "data" / f"{name}.yaml"))


def shipped_problems() -> dict[str, dict]:
    """The example problem files shipped in vsplan/data, by name, each with a `description`."""
    fig1 = fig1_scene().to_problem()
    fig1["name"] = "fig1"
    fig3 = fig3_scene().to_problem()
    fig3["name"] = "fig3"
    return {
        "fig1": {"description": "Paper Fig. 1: three dice (faces 2, 3, 4), K of eq. 37, one sphere "
                                "between the initial and desired cameras. Degree 1 is not certified, "
                                "degree 2 is (1 cm from the sphere).", **fig1},
        "fig3": {"description": "Paper Fig. 3: the Fig. 1 views with three obstacles. Degree 2 is "
                                "not certified, degree 3 is (1 cm from every sphere).", **fig3},
    }
