"""Known-answer scenes: the paper's dice examples (§4, Figs. 1-3) and random synthetic scenes.

One place for ground truth, reused by the tests, the benchmarks, the notebooks and the simulator.
World frame W: the table top is the plane z = 0, z up, meters. Each scene knows the true camera
poses X_WC (camera axes x right, y down, z forward) and turns itself into a problem dictionary in
F_des (the frame of the desired camera), which is all the planner ever sees.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from vsplan.geometry import aligned_euler_parameters, look_at, project, rotation_from_euler_parameters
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
        model: the target is a known object: the problem carries its points as `model_points`
            (the estimate is then model-based, in meters).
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
    model: bool = False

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
                                  noise_px=noise_px, model=self.model)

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
    cannot pass both spheres inside the slab; a cubic can weave between them. As in the paper,
    only the camera is kept out of the spheres (planner.occlusion: false): the cubic sees point 8
    through sphere 1, and with the sight lines required clear nothing is certified.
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
                 workspace_W=workspace, planner={"translation_degree": 3, "obstacle_clearance": 0.01,
                                                   "occlusion": False})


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


#: Pixels of the corner target in the desired view of `corner_turn_scene` (about 290 px from
#: the principal point of K_PAPER, more than the image half-height of 240 px).
CORNER_PIXELS = np.array([[85.0, 65.0], [73.0, 55.0], [97.0, 55.0], [73.0, 75.0], [97.0, 77.0]])


def corner_turn_scene(corner_shift_px: float = 0.0, turn_rad: float = 0.9 * np.pi) -> Scene:
    """Zero parallax with the target in an image corner: the initial camera is the desired one
    (0.5 m above the table, looking down) turned by `turn_rad` (0.9 pi) about its optical axis,
    and five points on the table are seen near the top-left corner of the desired image
    (CORNER_PIXELS, moved by `corner_shift_px` toward the corner along both axes).

    The straight rotation (gamma = 1: about the optical axis) sweeps them on circles around the
    principal point whose radius exceeds the image half-height, so they leave the image (by
    11 px, 16 px short of the 5 px margin, at every translation degree: with zero parallax the
    translation is held); a freed rotation (gamma = 2) tilts them toward the center, turns, and
    tilts back.
    """
    position = np.array([0.0, 0.0, 0.5])
    X_des = RigidTransform(RotationMatrix(look_at(position, np.zeros(3), up=(1.0, 0.0, 0.0))), position)
    pixels = CORNER_PIXELS - corner_shift_px
    rays = np.column_stack([pixels, np.ones(len(pixels))]) @ np.linalg.inv(K_PAPER).T
    points = X_des.multiply((0.5 * rays).T).T  # depth 0.5 m: on the table z = 0
    X_ini = RigidTransform(X_des.rotation().multiply(RotationMatrix.MakeZRotation(turn_rad)), position)
    return Scene(points, X_ini, X_des, scale_points=None, planner={"rotation_degree": 2})


#: Camera displacement (W, meters) from the desired to the initial pose of `corner_reach_scene`,
#: and the half-width of its workspace box around that segment.
CORNER_REACH_SHIFT_M = (0.03, -0.02, 0.01)
CORNER_REACH_BOX_M = 0.004


def corner_reach_scene(shift_m: tuple = CORNER_REACH_SHIFT_M, box_m: float = CORNER_REACH_BOX_M,
                       corner_shift_px: float = 12.0) -> Scene:
    """The corner turn with translation in a tight workspace: the target 12 px deeper in the
    corner, the initial camera 3.7 cm away from the desired one, and the camera kept within a
    box 4 mm wider than that segment on every side (a wrist that can turn but barely move).
    The five dots are a known object (`model_points`): from five points alone the two views
    admit several exact poses (the five-point problem), which vsplan reports as `ambiguous`.

    The straight rotation leaves the target 32 px short of the 5 px margin, and 4 mm of
    translation moves the image by about 3 px: gamma = 1 is not certified at any translation
    degree up to 6 (Clarabel proves it infeasible for delta <= 4; at delta = 5 and 6 it stops on
    a numerical error and CSDP proves infeasibility), while gamma = 2 (with delta = 2) is.

    Args:
        shift_m: the initial camera center minus the desired one, W, meters.
        box_m: how much wider than the segment the workspace box is on every side, meters.
        corner_shift_px: the target's shift toward the corner (`corner_turn_scene`), pixels.
    """
    base = corner_turn_scene(corner_shift_px)
    t_ini = base.X_WC_desired.translation() + np.array(shift_m, float)
    t_des = base.X_WC_desired.translation()
    low = np.minimum(t_ini, t_des) - box_m
    high = np.maximum(t_ini, t_des) + box_m
    workspace = [(tuple(e), tuple(low), 0.0) for e in np.eye(3)] + \
        [(tuple(-e), tuple(high), 0.0) for e in np.eye(3)]
    return Scene(base.points_W, RigidTransform(base.X_WC_initial.rotation(), t_ini), base.X_WC_desired,
                 workspace_W=workspace, scale_points=(0, 1), model=True,
                 planner={"rotation_degree": "auto", "translation_degree": 2})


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


def offset_intrinsics(focal_x_rel: float, focal_y_rel: float, principal_x_px: float,
                      principal_y_px: float = 0.0) -> np.ndarray:
    """K_PAPER with the focal lengths times 1 + focal_*_rel and the principal point moved by
    principal_*_px: a K_hat with a known error (pixels)."""
    K = K_PAPER.copy()
    K[0, 0] *= 1 + focal_x_rel
    K[1, 1] *= 1 + focal_y_rel
    K[0, 2] += principal_x_px
    K[1, 2] += principal_y_px
    return K


#: The K_hat error box the random ground-truth problems declare (calibration_uncertainty): twice
#: the error random_K_hat draws.
RANDOM_K_HAT_BOX = {"focal_rel": 0.1, "principal_px": 20}


def random_K_hat(rng: np.random.Generator) -> np.ndarray:
    """K_PAPER with focal lengths off by U(-5 %, 5 %) each and the principal point by U(-10, 10)
    px in x (drawn in that order): the K_hat of the random ground-truth problems."""
    return offset_intrinsics(rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(-10, 10))


def random_sphere_problem(seed: int, rng: np.random.Generator, clearance_m: float = 0.01) -> tuple[dict, Scene]:
    """(problem dictionary, scene) of a random ground-truth check (scripts/check_random_scenes.py,
    tests/test_path_checks.py): `random_scene(12, 100 + seed)` with its points given as the model,
    a 4 cm sphere 3 cm off the straight line at 55 % of the way, 1 px uniform noise, K_hat with
    focal errors of up to 5 % and a principal point up to 10 px off (drawn from rng; declared box
    10 % / 20 px), the given obstacle clearance (meters)."""
    return _with_sphere_model_problem(random_scene(12, 100 + seed), seed, rng, clearance_m)


def _with_sphere_model_problem(scene: Scene, seed: int, rng: np.random.Generator,
                               clearance_m: float) -> tuple[dict, Scene]:
    """The scene with a 4 cm sphere 3 cm off its straight line at 55 % of the way, its points
    as the model, 1 px uniform noise (seed), K_hat from rng (random_K_hat, box declared)."""
    c0, c1 = scene.X_WC_initial.translation(), scene.X_WC_desired.translation()
    off = rng.normal(size=3)
    off -= off @ (c1 - c0) / np.dot(c1 - c0, c1 - c0) * (c1 - c0)
    center = c0 + 0.55 * (c1 - c0) + 0.03 * off / np.linalg.norm(off)
    scene = replace(scene, model=True, obstacles_W=[Sphere(tuple(center), 0.04)], scale_points=None)
    K = random_K_hat(rng)
    d = scene.to_problem(1.0, K, seed)
    d["calibration_uncertainty"] = dict(RANDOM_K_HAT_BOX)
    d["planner"] = {"obstacle_clearance": clearance_m}
    return d, scene


def random_planar_sphere_problem(seed: int, rng: np.random.Generator, clearance_m: float = 0.01,
                                 n_points: int = 4) -> tuple[dict, Scene]:
    """(problem dictionary, scene) of `random_sphere_problem` with a planar target of n_points
    dots (scripts/check_random_scenes.py --kind planar): `random_scene(n_points, 400 + seed)`
    flattened onto the plane z = 0 of W, its points given as the model (four coplanar dots: the
    usual visual-servoing target, whose PnP has two poses near each other when seen from afar),
    the same sphere, noise, K_hat and declared box."""
    scene = random_scene(n_points, 400 + seed)
    scene = replace(scene, points_W=scene.points_W * np.array([1.0, 1.0, 0.0]))
    return _with_sphere_model_problem(scene, seed, rng, clearance_m)


def random_workspace_problem(seed: int, rng: np.random.Generator, wall_m: float = 0.12,
                             distance_m: float = 0.01) -> tuple[dict, Scene]:
    """(problem dictionary, scene) of `random_sphere_problem` (its sphere, noise, K_hat, declared
    box, 10 mm clearance) with a wall (scripts/check_random_scenes.py --kind workspace): the
    half-space whose plane is parallel to the true straight line, wall_m from it on the side
    away from the sphere's offset, where the detour around the sphere goes, the camera center
    to keep distance_m from it (meters)."""
    d, scene = random_sphere_problem(seed, rng)
    c0, c1 = scene.X_WC_initial.translation(), scene.X_WC_desired.translation()
    axis = (c1 - c0) / np.linalg.norm(c1 - c0)
    offset = np.asarray(scene.obstacles_W[0].center) - (c0 + 0.55 * (c1 - c0))
    normal = _unit(offset - (offset @ axis) * axis)  # toward the sphere: the wall stands behind the detour
    scene = replace(scene, workspace_W=[(tuple(normal), tuple(c0 - wall_m * normal), distance_m)])
    d["workspace"] = scene.workspace_D()
    return d, scene


def random_free_sphere_problem(seed: int, rng: np.random.Generator, clearance_m: float = 0.01,
                               noise_px: float = 0.1) -> tuple[dict, Scene]:
    """(problem dictionary, scene) of `random_sphere_problem` planned model-free: the object's
    model not given, the distance between points 0 and 1 given instead (`scale`), uniform noise
    of half-width noise_px (pixels), the same K_hat and declared box (scripts/check_random_scenes.py
    --kind free)."""
    d, scene = random_sphere_problem(seed, rng, clearance_m)
    scene = replace(scene, model=False, scale_points=(0, 1))
    free = scene.to_problem(noise_px, np.array(d["intrinsics"]), seed)
    free["calibration_uncertainty"], free["planner"] = d["calibration_uncertainty"], d["planner"]
    return free, scene


def random_depth_problem(seed: int, rng: np.random.Generator, slack_m: float = 0.0,
                         end_ratio: float = 1.15) -> tuple[dict, Scene]:
    """(problem dictionary, scene) with a tight depth margin (tests/test_path_checks.py,
    scripts/check_random_scenes.py): the first `random_scene(12, 200 + 100 seed + k)`, k = 0, 1,
    ..., whose true views see every point at least end_ratio times deeper than the straight line
    between them comes (so that the scale range leaves the end views room), with its points given
    as the model, 1 px uniform noise, K_hat off like `random_sphere_problem` (declared box
    10 % / 20 px), no obstacle, and planner.min_depth that smallest true depth along the straight
    line (its Euler parameters interpolated linearly, as the planner's gamma = 1) less slack_m
    (meters)."""
    for k in range(100):
        scene = replace(random_scene(12, 200 + 100 * seed + k), model=True, scale_points=None)
        if end_depth(scene) >= end_ratio * straight_line_depth(scene):
            break
    K = random_K_hat(rng)
    d = scene.to_problem(1.0, K, seed)
    d["calibration_uncertainty"] = dict(RANDOM_K_HAT_BOX)
    d["planner"] = {"min_depth": float(straight_line_depth(scene) - slack_m)}
    return d, scene


def end_depth(scene: Scene) -> float:
    """The smallest true depth of the scene's points in its two views, meters."""
    R, t = scene.X_DC_initial().rotation().matrix(), scene.X_DC_initial().translation()
    P = scene.points_D()
    return float(min(((P - t) @ R[:, 2]).min(), P[:, 2].min()))


def straight_line_depth(scene: Scene, samples: int = 101) -> float:
    """The smallest true depth of the scene's points from the straight line between its true
    views, the rotation's Euler parameters interpolated linearly (gamma = 1), meters."""
    X_ini = scene.X_DC_initial()
    xi_ini, xi_des = aligned_euler_parameters(X_ini.rotation().matrix(), np.eye(3))
    a = np.linspace(0.0, 1.0, samples)
    R = rotation_from_euler_parameters((1 - a)[:, None] * xi_ini + a[:, None] * xi_des)
    t = (1 - a)[:, None] * X_ini.translation()
    return float(np.einsum("anj,aj->an", scene.points_D()[None] - t[:, None], R[:, :, 2]).min())


def random_viewing_problem(seed: int, rng: np.random.Generator, max_deg: float = 60.0, room_deg: float = 2.0,
                           radius_m: float = 0.08) -> tuple[dict, Scene, np.ndarray]:
    """(problem dictionary, scene, normals_W) with a tight viewing angle (tests/test_viewing.py,
    scripts/check_random_scenes.py): `random_scene(12, 300 + seed)` with its points given as the
    model, a sphere of radius_m 1 cm off the straight line at half way (so that the path detours
    by about its radius), 1 px uniform noise, K_hat off like `random_sphere_problem` (declared
    box 10 % / 20 px), clearance 10 mm (sight lines not checked), and every point given a unit normal (model frame = W)
    tilted from the bisector of its true lines of sight toward a random direction until the
    larger of its two true views' angles is max_deg - room_deg; `viewing_angle: {max_deg, frame:
    model}`. max_deg is raised to a whole degree where the two views of a point are so far apart
    that its bisector is seen beyond max_deg - room_deg - 1."""
    scene = random_scene(12, 300 + seed)
    c0, c1 = scene.X_WC_initial.translation(), scene.X_WC_desired.translation()
    off = rng.normal(size=3)
    off -= off @ (c1 - c0) / np.dot(c1 - c0, c1 - c0) * (c1 - c0)
    center = 0.5 * (c0 + c1) + 0.01 * _unit(off)
    scene = replace(scene, model=True, obstacles_W=[Sphere(tuple(center), radius_m)], scale_points=None)
    K = random_K_hat(rng)
    d = scene.to_problem(1.0, K, seed)
    d["calibration_uncertainty"] = dict(RANDOM_K_HAT_BOX)
    d["planner"] = {"obstacle_clearance": 0.01, "occlusion": False}
    half = max(0.5 * np.degrees(np.arccos(np.clip(_unit(c0 - q) @ _unit(c1 - q), -1.0, 1.0))) for q in scene.points_W)
    max_deg = max(max_deg, float(np.ceil(half + room_deg + 1.0)))
    normals = np.array([_tilted_normal(q, c0, c1, rng.normal(size=3), max_deg - room_deg) for q in scene.points_W])
    d["viewing_angle"] = {"max_deg": max_deg, "frame": "model", "normals": np.round(normals, 12).tolist(),
                          "path_check": True}
    return d, scene, normals


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _tilted_normal(q: np.ndarray, c0: np.ndarray, c1: np.ndarray, side: np.ndarray, angle_deg: float) -> np.ndarray:
    """The unit bisector of the lines of sight q -> c0, q -> c1 turned toward `side` (its part
    perpendicular to the bisector) until the larger angle to the two lines is angle_deg."""
    u0, u1 = _unit(c0 - q), _unit(c1 - q)
    b = _unit(u0 + u1)
    w = _unit(side - (side @ b) * b)
    tilts = np.radians(np.linspace(0.0, 89.0, 8901))
    n = np.cos(tilts)[:, None] * b + np.sin(tilts)[:, None] * w
    worst = np.degrees(np.arccos(np.clip(np.minimum(n @ u0, n @ u1), -1.0, 1.0)))
    return n[np.flatnonzero(worst <= angle_deg)[-1]]


#: Names of the example problems shipped in vsplan/data.
SHIPPED_EXAMPLES = ("fig1", "fig3", "corner_turn", "corner_reach")


def example_path(name: str) -> Path:
    """Path of a shipped example problem file (vsplan/data/NAME.yaml)."""
    return Path(str(resources.files("vsplan") / "data" / f"{name}.yaml"))


def shipped_problems() -> dict[str, dict]:
    """The example problem files shipped in vsplan/data, by name, each with a `description`."""
    fig1, fig3, turn, reach = (scene().to_problem() | {"name": name} for name, scene in (
        ("fig1", fig1_scene), ("fig3", fig3_scene), ("corner_turn", corner_turn_scene),
        ("corner_reach", corner_reach_scene)))
    return {
        "fig1": {"description": "Paper Fig. 1: three dice (faces 2, 3, 4), K of eq. 37, one sphere "
                                "between the initial and desired cameras. Degree 1 is not certified, "
                                "degree 2 is (1 cm from the sphere).", **fig1},
        "fig3": {"description": "Paper Fig. 3: the Fig. 1 views with three obstacles. Degree 2 is "
                                "not certified, degree 3 is (1 cm from every sphere; the camera only, "
                                "as in the paper: planner.occlusion false).", **fig3},
        "corner_turn": {"description": "Zero parallax: a 0.9 pi turn about the optical axis with the "
                                       "target in the top-left corner. The straight rotation (gamma = 1) "
                                       "leaves the image; the freed rotation gamma = 2 is certified.",
                        **turn},
        "corner_reach": {"description": "The corner turn with a 3.7 cm translation inside a box 4 mm "
                                        "wider than the segment. gamma = 1 is not certified up to "
                                        "translation degree 6; rotation_degree auto frees the rotation "
                                        "to gamma = 2, which is certified.", **reach},
    }
