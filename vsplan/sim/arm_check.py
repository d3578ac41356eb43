"""Whole-arm feasibility of a plan, before anything moves (no rendering, no simulation).

The certificate covers the camera center and the points rigid with the camera (docs/method.md,
camera points). The other links of the arm move with the joint angles; check_arm_plan verifies
them densely: the planned camera path is turned into a continuous joint path by inverse
kinematics from the initial configuration, and at every sample Drake's SceneGraph gives the signed
distance of every link (the capsules of arm.LINK_CAPSULES, registered as collision geometry) to
every obstacle and to the table. The joint path is also checked against the URDF position limits,
against the velocity limits at the reference's timing law (quintic, reference.quintic_timing) and
for the distance from singularities (smallest singular value of the camera Jacobian).

Frames: W is the world (meters); D (F_des) is the desired camera frame, X_WD = the taught desired
camera pose; the plan's camera path X_DC(a) lives in the planner's estimated F_des. The path that
is checked, X_WC(a) = X_WD X_DC(a) X_err(a), starts at the arm's true initial camera pose:
X_err(a) = exp((1 - a) log(X_DC(0)^-1 X_DC,0)) moves the plan's estimated start onto the true
one and vanishes at the goal, as the endpoint-corrected image reference does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.geometry import (
    Box,
    Capsule,
    CollisionFilterDeclaration,
    GeometrySet,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from vsplan.examples import Sphere as SphereObstacle
from vsplan.sim.arm import CAMERA_FRAME, LINK_CAPSULES, add_arm
from vsplan.sim.real_path import RealPathModel, pair_bounds, scaled_path
from vsplan.sim.sight_check import SightTargets, sight_failure
from vsplan.systems.reference import quintic_timing

#: Samples of the abscissa a in [0, 1] (the camera moves about 1 mm between two on Fig. 2).
SAMPLES = 401
#: Smallest accepted singular value of the 6x6 camera Jacobian [omega; v] (mixed rad and m).
MIN_SINGULAR_VALUE = 0.02
#: Largest accepted pose error of the inverse kinematics at a sample, meters and radians.
IK_TOLERANCE = 1e-6
#: Indices in arm.LINK_CAPSULES of the capsules whose height above the table never changes: the
#: shoulder (it turns about the vertical base axis) and the upper arm's joint housing (centered on
#: the horizontal shoulder-lift axis). They are not checked against the table.
FIXED_HEIGHT_CAPSULES = (0, 1)
#: On the real path, the smallest lower bound of a link's clearance is found exactly up to the
#: clearance plus this, meters (the pairs farther than that cannot reach it and are not bounded).
REPORTED_M = 0.02
#: Name of the table's collision geometry.
TABLE = "table"


@dataclass
class ArmCheck:
    """What check_arm_plan found.

    Attributes:
        ok: every requirement holds at every sample.
        reason: one sentence: the first failure (link, obstacle, abscissa, amount), or what held.
        failure: code of the failure ("collision", "table", "joint_limit", "joint_speed",
            "singular", "unreachable", and with sight targets "occluded", "viewing") or "" when
            ok.
        min_clearance_m: smallest signed distance of any link to any obstacle, meters (None
            without obstacles), with its `link`, `obstacle` index and `abscissa`.
        min_table_clearance_m: smallest signed distance of the moving links to the table, meters.
        min_singular_value: smallest singular value of the camera Jacobian along the path.
        max_joint_speed_ratio: largest |dq/dt| / velocity limit at the planned timing.
        certified_links: links rigid with the camera (covered by the certificate when the
            plan has the camera points).
        verified_links: the other links (verified densely here).
        real_path: what the real path's check found (robust plans with an error model, once
            the planned path passed; None otherwise): `scales`, the smallest lower bound of a
            link's clearance `min_clearance_m` with its `link`, `obstacle`, `abscissa`,
            `scale` and `loss_m` (the first-order 99 % loss there), the same for the table
            (`min_table_clearance_m`, `table_link`, `table_abscissa`, `table_scale`,
            `table_loss_m`), the
            largest loss of any pair `max_loss_m`, the smallest joint-limit margin with the
            deviation `min_joint_limit_margin_rad`, and on the scaled paths
            `min_singular_value` and `max_joint_speed_ratio` (real_path module docstring).
        q: (SAMPLES, 6) the joint path, radians; abscissae: (SAMPLES,) the a of each row.
    """

    ok: bool
    reason: str
    failure: str = ""
    min_clearance_m: float | None = None
    link: str = ""
    obstacle: int | None = None
    abscissa: float | None = None
    point: int | None = None
    point_abscissa: float | None = None
    min_table_clearance_m: float | None = None
    min_singular_value: float = float("nan")
    max_joint_speed_ratio: float = float("nan")
    certified_links: list[str] = field(default_factory=list)
    verified_links: list[str] = field(default_factory=list)
    real_path: dict | None = None
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)), repr=False)
    abscissae: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    @property
    def on_real_path(self) -> bool:
        """Whether the failure is the real path's (its code ends in "_path")."""
        return self.failure.endswith("_path")

    def offending(self) -> tuple[str, int | str | None, float | None]:
        """The failing (or closest) link, its obstacle and the clearance (a lower bound on the
        real path), meters: the real path's when the failure is."""
        if self.on_real_path and self.real_path is not None:
            return self.real_path["link"], self.real_path["obstacle"], self.real_path["min_clearance_m"]
        return self.link, self.obstacle, self.min_clearance_m

    def to_dict(self) -> dict:
        """The summary's `arm_check` entry (JSON-ready; without the joint path)."""
        keys = ("ok", "reason", "failure", "min_clearance_m", "link", "obstacle", "abscissa",
                "point", "point_abscissa", "min_table_clearance_m", "min_singular_value",
                "max_joint_speed_ratio", "certified_links", "verified_links", "real_path")
        out = {k: getattr(self, k) for k in keys}
        if self.real_path is not None:  # a path it could not follow leaves the margins unknown
            out["real_path"] = {k: None if isinstance(v, float) and not np.isfinite(v) else v
                                for k, v in self.real_path.items()}
        return out


class ArmCollisionModel:
    """The arm (capsules as collision geometry), the obstacles and the table in one SceneGraph.

    Args:
        X_WBase: pose of the arm's base in W.
        obstacles_W: sphere obstacles in W, meters.
        table: whether to add the table (a box whose top is z = 0).

    Attributes:
        X_WBase: the base pose given.
        obstacle_centers_W: (3,) center of each sphere obstacle in W, meters.
    """

    def __init__(self, X_WBase: RigidTransform, obstacles_W: list[SphereObstacle],
                 table: bool = True):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        add_arm(plant, X_WBase)
        self.X_WBase = X_WBase
        self.obstacle_centers_W = [np.asarray(s.center, float) for s in obstacles_W]
        self.link_of, self.body_of, fixed_height = {}, {}, []
        for k, (link, a, b, r) in enumerate(LINK_CAPSULES):
            a, b = np.asarray(a, float), np.asarray(b, float)
            X_LG = RigidTransform(RotationMatrix.MakeFromOneVector(b - a, 2), (a + b) / 2)
            gid = plant.RegisterCollisionGeometry(plant.GetBodyByName(link), X_LG,
                                                  Capsule(r, float(np.linalg.norm(b - a))),
                                                  f"{link}_capsule{k}", CoulombFriction())
            self.link_of[gid] = link
            self.body_of[gid] = int(plant.GetBodyByName(link).index())
            if k in FIXED_HEIGHT_CAPSULES:
                fixed_height.append(gid)
        self.obstacle_of, table_set = {}, GeometrySet()
        for i, s in enumerate(obstacles_W):
            gid = plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(np.asarray(s.center)),
                                                  Sphere(s.radius), f"obstacle{i}", CoulombFriction())
            self.obstacle_of[gid] = i
        if table:
            gid = plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0.0, 0.0, -0.01]),
                                                  Box(3.0, 3.0, 0.02), TABLE, CoulombFriction())
            self.obstacle_of[gid] = TABLE
            table_set = GeometrySet(gid)
        plant.Finalize()
        arm_set = GeometrySet(list(self.link_of))
        world = GeometrySet(list(self.obstacle_of))
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(arm_set).ExcludeWithin(world)
            .ExcludeBetween(GeometrySet(fixed_height), table_set))
        self.plant, self.scene_graph = plant, scene_graph
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self.frame_C = plant.GetFrameByName(CAMERA_FRAME)
        self._joints = [plant.get_joint(j) for j in plant.GetJointIndices()
                        if plant.get_joint(j).num_positions() == 1]
        self._joints.sort(key=lambda joint: joint.position_start())
        self._joint_children = [int(j.child_body().index()) for j in self._joints]
        frames = [j.frame_on_child().GetFixedPoseInBodyFrame() for j in self._joints]
        self._joint_axes_B = np.array([X.rotation().multiply(j.revolute_axis()) for X, j in zip(frames, self._joints)])
        self._joint_points_B = np.array([X.translation() for X in frames])
        #: the link bodies (LINK_CAPSULES' links), their extent (largest distance of their
        #: capsules from their origin, meters) and the joints that move them ((B, 6) bool)
        self.link_bodies = list(dict.fromkeys(int(plant.GetBodyByName(link).index()) for link, *_ in LINK_CAPSULES))
        self.row_of = {b: k for k, b in enumerate(self.link_bodies)}
        self.extent = np.zeros(len(self.link_bodies))
        for link, a, b, r in LINK_CAPSULES:
            k = self.row_of[int(plant.GetBodyByName(link).index())]
            self.extent[k] = max(self.extent[k], max(np.linalg.norm(a), np.linalg.norm(b)) + r)
        affected = [{int(b) for b in plant.GetBodiesKinematicallyAffectedBy([j.index()])} for j in self._joints]
        self.moved_by = np.array([[b in bodies for bodies in affected] for b in self.link_bodies])
        self.camera_body = int(self.frame_C.body().index())  # its frame is the camera frame C

    def distances(self, q: np.ndarray) -> list[tuple[str, int | str, float]]:
        """(link, obstacle index or "table", signed distance in meters) of every pair at q."""
        self.plant.SetPositions(self.plant_context, q)
        query = self.scene_graph.get_query_output_port().Eval(
            self.scene_graph.GetMyContextFromRoot(self.context))
        out = []
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(np.inf):
            link = self.link_of.get(pair.id_A, self.link_of.get(pair.id_B))
            other = self.obstacle_of.get(pair.id_A, self.obstacle_of.get(pair.id_B))
            out.append((link, other, float(pair.distance)))
        return out

    def witnesses(self, q: np.ndarray, max_distance: float = np.inf
                  ) -> list[tuple[str, int | str, float, int, np.ndarray, np.ndarray]]:
        """Every pair at q closer than max_distance with its witness: (link, obstacle index or
        "table", signed distance in meters, the link's body index, the witness point on the link
        in W, the unit normal in W from the obstacle toward the link, along which the distance
        grows). The link's witness is the obstacle's (fixed in W) plus distance times the
        normal."""
        self.plant.SetPositions(self.plant_context, q)
        query = self.scene_graph.get_query_output_port().Eval(
            self.scene_graph.GetMyContextFromRoot(self.context))
        out = []
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(max_distance):
            if pair.id_A in self.link_of:
                gid, other, p_O, n_W = pair.id_A, pair.id_B, pair.p_BCb, np.asarray(pair.nhat_BA_W)
            else:
                gid, other, p_O, n_W = pair.id_B, pair.id_A, pair.p_ACa, -np.asarray(pair.nhat_BA_W)
            out.append((self.link_of[gid], self.obstacle_of[other], float(pair.distance), self.body_of[gid],
                        query.GetPoseInWorld(other).multiply(p_O) + pair.distance * n_W, n_W))
        return out

    def joint_axes(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At q: (6, 3) each revolute joint's unit axis and (6, 3) a point on it, W, in the order
        of q, and (B, 3) the origins in W of the link bodies (`link_bodies`' order). A point p of
        a body moves by sum_j axis_j x (p - o_j) dq_j over the joints that move it
        (`moved_by`)."""
        self.plant.SetPositions(self.plant_context, q)
        poses = self.plant.get_body_poses_output_port().Eval(self.plant_context)
        X = np.array([poses[b].GetAsMatrix4() for b in self._joint_children])  # (6, 4, 4)
        axes = np.einsum("jik,jk->ji", X[:, :3, :3], self._joint_axes_B)
        origins = np.einsum("jik,jk->ji", X[:, :3, :3], self._joint_points_B) + X[:, :3, 3]
        return axes, origins, np.array([poses[b].translation() for b in self.link_bodies])

    def closest(self, q_samples: np.ndarray) -> dict[str, tuple[float, str, int | str | None, int]]:
        """The closest pair over joint samples, for the obstacles and for the table.

        Args:
            q_samples: (N, 6) joint positions, radians.

        Returns:
            {"obstacle": ..., "table": ...}, each (signed distance in meters, link, obstacle
            index or "table", sample index); distance inf and link "" when there is none.
        """
        worst = {"obstacle": (np.inf, "", None, 0), "table": (np.inf, "", None, 0)}
        for k, q in enumerate(q_samples):
            for link, other, d in self.distances(q):
                kind = "table" if other == TABLE else "obstacle"
                if d < worst[kind][0]:
                    worst[kind] = (d, link, other, k)
        return worst

    def camera_rigid_links(self) -> set[str]:
        """Names of the bodies welded to the camera frame (they move rigidly with it)."""
        return {b.name() for b in self.plant.GetBodiesWeldedTo(self.frame_C.body())}

    def camera_pose(self, q: np.ndarray) -> RigidTransform:
        """X_WC at joint positions q."""
        self.plant.SetPositions(self.plant_context, q)
        return self.frame_C.CalcPoseInWorld(self.plant_context)

    def camera_jacobian(self, q: np.ndarray) -> np.ndarray:
        """(6, 6) Jacobian of the camera's spatial velocity [omega; v] in W w.r.t. q."""
        self.plant.SetPositions(self.plant_context, q)
        return self.plant.CalcJacobianSpatialVelocity(
            self.plant_context, JacobianWrtVariable.kV, self.frame_C, np.zeros(3),
            self.plant.world_frame(), self.plant.world_frame())

    def follow(self, X_WC: RigidTransform, q: np.ndarray, iterations: int = 30) -> np.ndarray | None:
        """Joint positions near q that put the camera at X_WC (Newton steps), or None."""
        q = np.array(q, float)
        R_to, p_to = X_WC.rotation().matrix(), X_WC.translation()
        world = self.plant.world_frame()
        for k in range(iterations + 1):
            self.plant.SetPositions(self.plant_context, q)
            X = self.frame_C.CalcPoseInWorld(self.plant_context)
            error = pose_error(X.rotation().matrix(), X.translation(), R_to, p_to)
            if np.linalg.norm(error) < IK_TOLERANCE:
                return q
            if k < iterations:
                J = self.plant.CalcJacobianSpatialVelocity(
                    self.plant_context, JacobianWrtVariable.kV, self.frame_C, np.zeros(3), world, world)
                q = q + _newton_step(J, error)
        return None


def pose_error(R_from: np.ndarray, p_from: np.ndarray, R_to: np.ndarray, p_to: np.ndarray) -> np.ndarray:
    """(6,) [rotation vector; translation] taking the pose (R_from, p_from) to (R_to, p_to),
    expressed in W: the rotation vector of R_to R_from' and p_to - p_from."""
    R = (R_to @ R_from.T).tolist()
    angle = math.acos(min(max(0.5 * (R[0][0] + R[1][1] + R[2][2] - 1.0), -1.0), 1.0))
    if angle > math.pi - 1e-3:  # the skew part vanishes near a half turn
        aa = RotationMatrix(np.array(R)).ToAngleAxis()
        w = (aa.angle() * aa.axis()).tolist()
    else:
        f = 0.5 * (angle / math.sin(angle) if angle > 1e-8 else 1.0)
        w = [f * (R[2][1] - R[1][2]), f * (R[0][2] - R[2][0]), f * (R[1][0] - R[0][1])]
    return np.array(w + (p_to - p_from).tolist())


def _newton_step(J: np.ndarray, error: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(J, error)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(J, error, rcond=1e-6)[0]


def corrected_path(plan, X_WD: RigidTransform, X_DC0: RigidTransform,
                   abscissae: np.ndarray) -> list[RigidTransform]:
    """X_WC(a) = X_WD X_DC(a) X_err(a) (module docstring), meters.

    Args:
        plan: a Plan (camera_pose in plan units; a normalized plan is scaled so that its start
            lies as far from the goal as the true initial camera).
        X_WD: the true desired camera pose in W.
        X_DC0: the true initial camera pose in F_des.
        abscissae: (N,) values of a in [0, 1].
    """
    poses = plan.camera_pose(np.asarray(abscissae, float))
    start = poses[0]
    scale = 1.0
    if getattr(plan, "units", "m") != "m" and np.linalg.norm(start.translation()) > 0:
        scale = np.linalg.norm(X_DC0.translation()) / np.linalg.norm(start.translation())
    scaled = [RigidTransform(X.rotation(), scale * X.translation()) for X in poses]
    X_err = scaled[0].inverse().multiply(X_DC0)
    aa = X_err.rotation().ToAngleAxis()
    out = []
    for a, X in zip(abscissae, scaled):
        w = 1.0 - float(a)
        correction = RigidTransform(RotationMatrix(AngleAxis(w * aa.angle(), aa.axis())),
                                    w * X_err.translation())
        out.append(X_WD.multiply(X).multiply(correction))
    return out


def joint_path(model: ArmCollisionModel, path_W: list[RigidTransform],
               q0: np.ndarray) -> tuple[np.ndarray, int | None]:
    """The continuous joint path along `path_W` from q0: (N, 6) radians and the first sample
    that could not be reached (None when every sample was). Each sample's Newton steps start
    from the two previous samples' linear extrapolation (one step fewer on smooth paths)."""
    rows = []
    for k, X in enumerate(path_W):
        seed = np.asarray(q0, float) if not rows else rows[-1] if len(rows) == 1 else 2.0 * rows[-1] - rows[-2]
        q_next = model.follow(X, seed)
        if q_next is None:
            return np.array(rows).reshape(-1, 6), k
        rows.append(q_next)
    return np.array(rows), None


def joint_speeds(q: np.ndarray, abscissae: np.ndarray, tracking_time_s: float) -> np.ndarray:
    """(N, 6) |dq/dt| in rad/s at the quintic timing law a(t) of duration tracking_time_s."""
    tau = np.linspace(0.0, 1.0, 4001)
    a_of_tau = np.array([quintic_timing(t, 1.0)[0] for t in tau])
    tau_a = np.interp(abscissae, a_of_tau, tau)
    rate = 30.0 * tau_a ** 2 * (1.0 - tau_a) ** 2 / tracking_time_s
    return np.abs(np.gradient(q, abscissae, axis=0)) * rate[:, None]


def check_arm_plan(plan, X_WBase: RigidTransform, X_WD: RigidTransform, q0: np.ndarray,
                   obstacles_W: list[SphereObstacle], clearance_m: float,
                   tracking_time_s: float, camera_points: bool = True, table: bool = True,
                   samples: int = SAMPLES,
                   min_singular_value: float = MIN_SINGULAR_VALUE,
                   sight: SightTargets | None = None,
                   real_path: RealPathModel | None = None) -> ArmCheck:
    """Checks that the arm can follow `plan` from q0 without touching anything.

    Args:
        plan: the Plan (its camera path in the estimated F_des).
        X_WBase: pose of the arm's base in W.
        X_WD: the true desired camera pose in W (the taught one).
        q0: (6,) initial joint positions, radians (the taught initial configuration).
        obstacles_W: sphere obstacles in W, meters.
        clearance_m: distance every link must keep from every obstacle and the table, meters
            (the planner's `obstacle_clearance`).
        tracking_time_s: T of the reference's timing law, seconds.
        camera_points: whether the plan certified the links rigid with the camera.
        table: check the table too.
        samples: number of abscissae, uniformly in [0, 1].
        min_singular_value: smallest accepted singular value of the camera Jacobian.
        sight: the object points the camera must keep seeing (sight_check.sight_failure), or
            None not to check them.
        real_path: the real path's scales and pose deviation (real_path.real_path_model), or
            None to check the planned path only (nominal plans).

    Returns:
        The ArmCheck: the first failure in the order unreachable, collision, table, joint limit,
        joint speed, singular (the planned path), then the same on the real path (failure codes
        with "_path"), then occluded, viewing.
    """
    model = ArmCollisionModel(X_WBase, obstacles_W, table)
    a = np.linspace(0.0, 1.0, samples)
    X_DC0 = X_WD.inverse().multiply(model.camera_pose(q0))
    path = corrected_path(plan, X_WD, X_DC0, a)
    q, unreachable = joint_path(model, path, q0)
    rigid, moving = _link_groups(model)
    base = dict(certified_links=rigid if camera_points else [], verified_links=moving
                if camera_points else rigid + moving, q=q, abscissae=a[:len(q)])
    if unreachable is not None:
        return ArmCheck(False, f"the arm cannot follow the plan: no joint configuration continues "
                        f"the path at a = {a[unreachable]:.2f}", "unreachable",
                        abscissa=float(a[unreachable]), **base)
    check = _judge(model, q, a, clearance_m, tracking_time_s, min_singular_value, base)
    if check.ok and real_path is not None:
        check = _judge_real_path(check, model, plan, X_WD, q0, a, clearance_m, tracking_time_s,
                                 min_singular_value, real_path)
    seen = None if sight is None or not check.ok else sight_failure(
        np.array([X.translation() for X in path]), a, sight, obstacles_W)
    if seen is None:
        return check
    check.ok, check.failure, check.reason = False, seen["failure"], seen["reason"]
    check.point, check.point_abscissa = seen["point"], seen["abscissa"]
    return check


def _link_groups(model: ArmCollisionModel) -> tuple[list[str], list[str]]:
    welded = model.camera_rigid_links()
    links = list(dict.fromkeys(link for link, *_ in LINK_CAPSULES))
    return [k for k in links if k in welded], [k for k in links if k not in welded]


def _judge(model: ArmCollisionModel, q: np.ndarray, a: np.ndarray, clearance_m: float,
           tracking_time_s: float, min_singular_value: float, base: dict) -> ArmCheck:
    worst = {kind: (d, link, other, float(a[k])) for kind, (d, link, other, k)
             in model.closest(q).items()}
    sigma = np.array([np.linalg.svd(model.camera_jacobian(qk), compute_uv=False)[-1] for qk in q])
    limit = model.plant.GetVelocityUpperLimits()
    speed = joint_speeds(q, a, tracking_time_s) / limit
    lo, hi = model.plant.GetPositionLowerLimits(), model.plant.GetPositionUpperLimits()
    d, link, obstacle, at = worst["obstacle"]
    dt, table_link, _, table_at = worst["table"]
    found = dict(min_clearance_m=None if np.isinf(d) else d, link=link, obstacle=obstacle,
                 abscissa=at if not np.isinf(d) else None,
                 min_table_clearance_m=None if np.isinf(dt) else dt,
                 min_singular_value=float(sigma.min()), max_joint_speed_ratio=float(speed.max()))
    failure = _first_failure(found, dt, table_link, table_at, clearance_m, q, a, lo, hi, speed,
                             sigma, min_singular_value)
    if failure:
        return ArmCheck(False, failure[1], failure[0], **found, **base)
    summary = (f"every link keeps {1e3 * d:.1f} mm from the obstacles" if not np.isinf(d)
               else "no obstacles")
    return ArmCheck(True, f"{summary}; joint limits, speeds and conditioning hold at every "
                    f"sample", **found, **base)


def _first_failure(found, dt, table_link, table_at, clearance_m, q, a, lo, hi, speed, sigma,
                   min_sv) -> tuple[str, str] | None:
    d, link, obstacle, at = (found["min_clearance_m"], found["link"], found["obstacle"],
                             found["abscissa"])
    if d is not None and d < clearance_m:
        return "collision", _clearance_sentence(link, f"obstacle {obstacle}", d, clearance_m, at)
    if found["min_table_clearance_m"] is not None and dt < clearance_m:
        return "table", _clearance_sentence(table_link, "the table", dt, clearance_m, table_at)
    outside = np.maximum(lo - q, q - hi)
    if outside.max() > 0:
        k, j = np.unravel_index(np.argmax(outside), outside.shape)
        return "joint_limit", (f"joint {j + 1} leaves its position limits by "
                               f"{np.rad2deg(outside[k, j]):.1f} deg at a = {a[k]:.2f}")
    if speed.max() > 1.0:
        k, j = np.unravel_index(np.argmax(speed), speed.shape)
        return "joint_speed", (f"joint {j + 1} needs {speed[k, j]:.2f} times its velocity limit "
                               f"at a = {a[k]:.2f}")
    if sigma.min() < min_sv:
        k = int(np.argmin(sigma))
        return "singular", (f"the arm passes near a singularity at a = {a[k]:.2f} (smallest "
                            f"singular value of the camera Jacobian {sigma[k]:.4f} < {min_sv})")
    return None


def _judge_real_path(check: ArmCheck, model: ArmCollisionModel, plan, X_WD: RigidTransform,
                     q0: np.ndarray, a: np.ndarray, clearance_m: float, tracking_time_s: float,
                     min_sv: float, real: RealPathModel) -> ArmCheck:
    """The planned path's passing check with the real path's (real_path module docstring):
    every link's first-order clearance, the joint limits with the deviation, the speeds and
    the conditioning on the scaled paths, at every verification scale."""
    found = {"scales": [float(s) for s in real.scales], "min_clearance_m": None, "link": "",
             "obstacle": None, "abscissa": None, "scale": None, "loss_m": None,
             "min_table_clearance_m": None, "table_link": "", "table_abscissa": None,
             "table_scale": None, "table_loss_m": None, "max_loss_m": 0.0,
             "min_joint_limit_margin_rad": np.inf, "min_singular_value": np.inf,
             "max_joint_speed_ratio": 0.0}
    check.real_path, sentences = found, {}
    for s in real.scales:
        q, unreachable = joint_path(model, scaled_path(plan, X_WD, s, a), q0)
        if unreachable is not None:
            return _fail(check, "unreachable_path", f"the arm cannot follow the real path at scale "
                         f"{s:.3f}: no joint configuration continues it at a = {a[unreachable]:.2f}")
        pairs, move, sigma = pair_bounds(model, q, a, real.bounds, X_WD.rotation().matrix(),
                                         clearance_m + REPORTED_M)
        _keep_closest(found, pairs, a, s)
        _keep_joint_margins(found, sentences, model, q, move, sigma, a, s, tracking_time_s, min_sv)
    for kind, key, what in (("collision_path", "", f"obstacle {found['obstacle']}"),
                            ("table_path", "table_", "the table")):
        lower = found[f"min_{key}clearance_m"]
        if lower is not None and lower < clearance_m:
            return _fail(check, kind, _real_clearance_sentence(
                found[f"{key}link"], what, lower, clearance_m, found[f"{key}abscissa"],
                found[f"{key}scale"], found[f"{key}loss_m"]))
    for kind, fails in (("joint_limit_path", found["min_joint_limit_margin_rad"] < 0.0),
                        ("joint_speed_path", found["max_joint_speed_ratio"] > 1.0),
                        ("singular_path", found["min_singular_value"] < min_sv)):
        if fails:
            return _fail(check, kind, sentences[kind])
    if any(other != TABLE for other in model.obstacle_of.values()):
        lower = found["min_clearance_m"]
        kept = (f"{1e3 * lower:.1f} mm" if lower is not None
                else f"more than {1e3 * (clearance_m + REPORTED_M):.0f} mm")
        check.reason += (f"; on the real path (scales {found['scales'][0]:.3f}-{found['scales'][-1]:.3f}, "
                         f"linearized 99 %) every link keeps {kept}")
    return check


def _keep_closest(found: dict, pairs, a: np.ndarray, s: float) -> None:
    """The smallest lower bounds of the obstacles' and the table's pairs at scale s, kept in
    `found` where they are the smallest so far."""
    found["max_loss_m"] = max(found["max_loss_m"], float(pairs.loss.max(initial=0.0)))
    for table, key in ((False, ""), (True, "table_")):
        kept = np.flatnonzero((pairs.other == TABLE) == table)
        if not kept.size:
            continue
        i = kept[np.argmin(pairs.lower[kept])]
        if found[f"min_{key}clearance_m"] is None or pairs.lower[i] < found[f"min_{key}clearance_m"]:
            found.update({f"min_{key}clearance_m": float(pairs.lower[i]), f"{key}link": pairs.link[i],
                          f"{key}abscissa": float(a[pairs.sample[i]]), f"{key}scale": float(s),
                          f"{key}loss_m": float(pairs.loss[i])})
            if not table:
                found["obstacle"] = pairs.other[i]


def _keep_joint_margins(found: dict, sentences: dict, model: ArmCollisionModel, q: np.ndarray,
                        move: np.ndarray, sigma: np.ndarray, a: np.ndarray, s: float,
                        tracking_time_s: float, min_sv: float) -> None:
    """The joint-limit margin with the deviation's 99 % joint moves, the speed ratio and the
    smallest singular value on the path at scale s, kept in `found` (with their failure
    sentences) where they are the worst so far."""
    lo, hi = model.plant.GetPositionLowerLimits(), model.plant.GetPositionUpperLimits()
    margin = np.minimum(q - move - lo, hi - q - move)
    if margin.min() < found["min_joint_limit_margin_rad"]:
        found["min_joint_limit_margin_rad"] = float(margin.min())
        k, j = np.unravel_index(np.argmin(margin), margin.shape)
        sentences["joint_limit_path"] = (
            f"joint {j + 1} may leave its position limits by {np.rad2deg(-margin[k, j]):.1f} deg "
            f"at a = {a[k]:.2f} on the real path (scale {s:.3f}, linearized 99 %)")
    speed = joint_speeds(q, a, tracking_time_s) / model.plant.GetVelocityUpperLimits()
    if speed.max() > found["max_joint_speed_ratio"]:
        found["max_joint_speed_ratio"] = float(speed.max())
        k, j = np.unravel_index(np.argmax(speed), speed.shape)
        sentences["joint_speed_path"] = (f"joint {j + 1} needs {speed[k, j]:.2f} times its velocity "
                                         f"limit at a = {a[k]:.2f} on the real path (scale {s:.3f})")
    if sigma.min() < found["min_singular_value"]:
        found["min_singular_value"] = float(sigma.min())
        k = int(np.argmin(sigma))
        sentences["singular_path"] = (
            f"the arm passes near a singularity at a = {a[k]:.2f} on the real path (scale {s:.3f}; "
            f"smallest singular value of the camera Jacobian {sigma[k]:.4f} < {min_sv})")


def _fail(check: ArmCheck, failure: str, reason: str) -> ArmCheck:
    check.ok, check.failure, check.reason = False, failure, reason
    return check


def _real_clearance_sentence(link: str, what: str, d: float, clearance_m: float, at: float,
                             s: float, loss: float) -> str:
    amount = f"enter {what} by {-1e3 * d:.1f} mm" if d < 0 else f"come within {1e3 * d:.1f} mm of {what}"
    return (f"{link} may {amount} at a = {at:.2f} on the real path ({1e3 * clearance_m:.0f} mm asked; "
            f"scale {s:.3f}, {1e3 * loss:.1f} mm lost to the pose deviation, linearized 99 %)")


def _clearance_sentence(link: str, what: str, d: float, clearance_m: float, at: float) -> str:
    if d < 0:
        return f"{link} enters {what} by {-1e3 * d:.1f} mm at a = {at:.2f}"
    return (f"{link} comes within {1e3 * d:.1f} mm of {what} (clearance {1e3 * clearance_m:.0f} mm) "
            f"at a = {at:.2f}")
