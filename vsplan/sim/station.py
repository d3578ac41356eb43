"""The servoing station: arm + eye-in-hand RGB camera + dice + obstacles + table, as one Diagram.

``MakeServoingStation`` follows the style of manipulation's ``MakeHardwareStation``: it builds a
discrete MultibodyPlant with SceneGraph, the shipped arm under a joint-level inverse-dynamics
controller, the target geometry and an RgbdSensor rendered by RenderEngineVtk, and exports the
ports a servo loop needs. World frame W: table top z = 0, z up, meters.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    Cylinder,
    DepthRange,
    DepthRenderCamera,
    LightParameter,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from vsplan.errors import VsplanError
from vsplan.examples import DIE_SIDE_M, DOT_RADIUS_M, IMAGE_SIZE, Die, Sphere as SphereObstacle
from vsplan.sim.arm import CAMERA_FRAME, ArmConfig, add_arm, make_arm_plant
from vsplan.systems.image_switch import CoarseThenFineImage

#: Name of the RenderEngineVtk instance registered with SceneGraph.
RENDERER = "vsplan_vtk"
#: Colors (RGBA, 0..1) of the rendered scene.
WHITE = np.array([0.96, 0.96, 0.94, 1.0])
DOT_COLOR = np.array([0.05, 0.05, 0.07, 1.0])
TABLE_COLOR = np.array([0.78, 0.72, 0.62, 1.0])
OBSTACLE_COLOR = np.array([0.85, 0.55, 0.50, 1.0])
#: Thickness of a rendered dot or marker (a thin cylinder sunk into the surface under it), meters.
DOT_THICKNESS_M = 0.002
#: Height of each layer of a marker above the one under it, meters: a die's dot has its top one
#: layer above the face; a disc's white backing one layer above the surface, its dot two. Far
#: above the depth buffer's resolution (a few micrometers at 1 m with the 0.01 m near plane), so
#: that no two surfaces share a depth (no z-fighting), and small beside the dots.
MARKER_LAYER_M = 1e-4
#: Radius of a disc's white backing, in dot radii (when its neighbors leave room).
BACKING_RADII = 2.5
#: Smallest backing, in dot radii: a white ring of half a radius around the dot.
MIN_BACKING_RADII = 1.5
#: Smallest gap between the backings of two neighboring discs, meters.
MARKER_GAP_M = 0.001


@dataclass
class Disc:
    """A dark disc marking one explicit object point (for targets given as points).

    Attributes:
        center_W: (3,) center of the disc's visible surface in W, meters (the object point).
        normal_W: (3,) unit normal of the disc, pointing toward the camera side.
        radius: disc radius, meters.
    """

    center_W: tuple[float, float, float]
    normal_W: tuple[float, float, float] = (0.0, 0.0, 1.0)
    radius: float = DOT_RADIUS_M


@dataclass
class StationConfig:
    """What MakeServoingStation builds.

    Attributes:
        K: (3, 3) true intrinsics of the rendered camera, pixels.
        image_size: (width, height), pixels.
        arm: placement and control of the arm.
        dice: dice on the table (white cubes with dark dots).
        discs: explicit object points drawn as dark discs.
        obstacles_W: sphere obstacles (rendered, light red).
        table: whether to draw the table (a box whose top is z = 0).
        clipping_m: (near, far) clipping planes of the camera, meters.
        render_scale: resolution of the coarse camera, as a fraction of `image_size` (in
            (0, 1]), with the intrinsics scaled to match (make_camera_sensor); features are
            measured in the nominal image's pixels whatever it is (dark_blob_centroids).
        fine_from_s: `camera.color_image` comes from the coarse camera before this time and
            from the full-resolution one from then on, seconds (CoarseThenFineImage); 0 (or
            render_scale 1): always the full resolution.
    """

    K: np.ndarray
    image_size: tuple[int, int] = IMAGE_SIZE
    arm: ArmConfig = field(default_factory=ArmConfig)
    dice: list[Die] = field(default_factory=list)
    discs: list[Disc] = field(default_factory=list)
    obstacles_W: list[SphereObstacle] = field(default_factory=list)
    table: bool = True
    clipping_m: tuple[float, float] = (0.01, 10.0)
    render_scale: float = 1.0
    fine_from_s: float = 0.0


def _frame_with_z(origin: np.ndarray, z_axis: np.ndarray) -> RigidTransform:
    """A pose whose z axis is `z_axis` and whose origin is `origin`."""
    z = np.asarray(z_axis, float) / np.linalg.norm(z_axis)
    return RigidTransform(RotationMatrix.MakeFromOneVector(z, 2), np.asarray(origin, float))


def backing_radii(centers_W: np.ndarray, radius: float) -> np.ndarray:
    """Radii of the white backings of discs at `centers_W` (n, 3) with dot `radius`, meters.

    BACKING_RADII dot radii, or less where a neighbor is near: two backings keep MARKER_GAP_M
    apart, so that markers never overlap.

    Raises:
        VsplanError: when two discs are too close for even MIN_BACKING_RADII.
    """
    centers_W = np.asarray(centers_W, float).reshape(-1, 3)
    if len(centers_W) < 2:
        return np.full(len(centers_W), BACKING_RADII * radius)
    distance = np.linalg.norm(centers_W[:, None] - centers_W[None], axis=2)
    np.fill_diagonal(distance, np.inf)
    room = 0.5 * (distance.min(axis=1) - MARKER_GAP_M)
    i = int(np.argmin(room))
    if room[i] < MIN_BACKING_RADII * radius:
        j = int(np.argmin(distance[i]))
        raise VsplanError(
            f"discs {min(i, j)} and {max(i, j)} are {1e3 * distance[i, j]:.1f} mm apart: their "
            f"markers (dot radius {1e3 * radius:g} mm) need "
            f"{1e3 * (2 * MIN_BACKING_RADII * radius + MARKER_GAP_M):.1f} mm")
    return np.minimum(BACKING_RADII * radius, room)


def add_disc(plant: MultibodyPlant, name: str, center_W, normal_W, radius: float,
             backing_radius: float = 0.0) -> None:
    """Registers a dark disc centered at `center_W` (W, on a surface), facing `normal_W`.

    The disc's top is one MARKER_LAYER_M above the surface; with a `backing_radius` (meters), a
    white disc of that radius lies under it (a printed marker, so that the dot stands out
    whatever it is drawn on): the backing's top one layer above the surface, the dot's two.
    """
    n = np.asarray(normal_W, float) / np.linalg.norm(normal_W)
    if backing_radius > 0:
        _add_layer(plant, f"{name}_backing", center_W, n, 1, backing_radius, WHITE)
    _add_layer(plant, name, center_W, n, 2 if backing_radius > 0 else 1, radius, DOT_COLOR)


def _add_layer(plant: MultibodyPlant, name: str, center_W, n: np.ndarray, layer: int,
               radius: float, color: np.ndarray) -> None:
    """A thin cylinder whose top is `layer` MARKER_LAYER_M above `center_W` along `n`."""
    center = np.asarray(center_W, float) + (layer * MARKER_LAYER_M - 0.5 * DOT_THICKNESS_M) * n
    plant.RegisterVisualGeometry(plant.world_body(), _frame_with_z(center, n),
                                 Cylinder(radius, DOT_THICKNESS_M), name, color)


def add_die(plant: MultibodyPlant, die: Die, index: int) -> None:
    """Registers one die: a white cube and the dark dots of its shown face (examples.Die)."""
    plant.RegisterVisualGeometry(plant.world_body(), die.pose(),
                                 Box(DIE_SIDE_M, DIE_SIDE_M, DIE_SIDE_M), f"die{index}", WHITE)
    normal_W = die.pose().rotation().multiply(np.asarray(die.face_normal_D, float))
    for k, center in enumerate(die.dot_centers_W()):
        add_disc(plant, f"die{index}_dot{k}", center, normal_W, DOT_RADIUS_M)


def add_scenery(plant: MultibodyPlant, config: StationConfig) -> None:
    """Registers the table, the dice, the discs and the obstacles on the world body."""
    if config.table:
        plant.RegisterVisualGeometry(plant.world_body(), RigidTransform([0.0, 0.0, -0.01]),
                                     Box(3.0, 3.0, 0.02), "table", TABLE_COLOR)
    for i, die in enumerate(config.dice):
        add_die(plant, die, i)
    backings = backing_radii(np.array([d.center_W for d in config.discs]).reshape(-1, 3),
                             max((d.radius for d in config.discs), default=0.0))
    for i, (disc, backing) in enumerate(zip(config.discs, backings)):
        add_disc(plant, f"disc{i}", disc.center_W, disc.normal_W, disc.radius, backing)
    for i, sphere in enumerate(config.obstacles_W):
        plant.RegisterVisualGeometry(plant.world_body(), RigidTransform(np.asarray(sphere.center)),
                                     Sphere(sphere.radius), f"obstacle{i}", OBSTACLE_COLOR)


def make_render_params() -> RenderEngineVtkParams:
    """RenderEngineVtk with a camera headlight and a light from above the table.

    The headlight alone leaves faces seen at grazing angles dark, and dark faces hide dark dots;
    the overhead light keeps every die face bright enough for the dot contrast.
    """
    return RenderEngineVtkParams(lights=[
        LightParameter(type="directional", frame="camera", direction=[0.0, 0.0, 1.0],
                       intensity=0.7),
        LightParameter(type="directional", frame="world", direction=[0.6, 0.3, -1.0],
                       intensity=0.6),
    ])


def rendered_size(image_size: tuple[int, int], render_scale: float) -> tuple[int, int]:
    """(width, height) of the rendered image: `image_size` times `render_scale`, rounded."""
    return tuple(max(1, int(round(render_scale * n))) for n in image_size)


def make_camera_sensor(plant: MultibodyPlant, K: np.ndarray, image_size: tuple[int, int],
                       clipping_m: tuple[float, float], render_scale: float = 1.0) -> RgbdSensor:
    """An RgbdSensor on the arm's camera frame C with intrinsics K (pixels) at `image_size`.

    With render_scale < 1 it renders rendered_size(image_size, render_scale) pixels with K's
    rows scaled by the same per-axis factors s = rendered / nominal (u' = s_u u, v' = s_v v in
    Drake's pixel convention): the same view, fewer pixels (the render's cost is about
    proportional to them).
    """
    width, height = rendered_size(image_size, render_scale)
    s_u, s_v = width / image_size[0], height / image_size[1]
    info = CameraInfo(width=width, height=height, focal_x=s_u * K[0, 0], focal_y=s_v * K[1, 1],
                      center_x=s_u * K[0, 2], center_y=s_v * K[1, 2])
    core = RenderCameraCore(RENDERER, info, ClippingRange(*clipping_m), RigidTransform())
    frame_C = plant.GetFrameByName(CAMERA_FRAME)
    X_BC = frame_C.GetFixedPoseInBodyFrame()
    return RgbdSensor(plant.GetBodyFrameIdOrThrow(frame_C.body().index()), X_BC,
                      ColorRenderCamera(core, False),
                      DepthRenderCamera(core, DepthRange(clipping_m[0], clipping_m[1])))


def MakeServoingStation(config: StationConfig) -> Diagram:
    """Builds the station Diagram.

    .. pydrake_system::

        name: ServoingStation
        input_ports:
        - arm.desired_state
        output_ports:
        - arm.state
        - camera.color_image
        - camera.full_color_image
        - query_object
        - camera.X_WC

    Ports:
        arm.desired_state: (12,) desired joint positions (rad) and velocities (rad/s) of the
            joint-level controller (an InverseDynamicsController with gravity compensation).
        arm.state: (12,) measured joint positions and velocities.
        camera.color_image: ImageRgba8U rendered by RenderEngineVtk with the true K, what the
            tracker sees: before fine_from_s at render_scale times image_size
            (make_camera_sensor), then at image_size.
        camera.full_color_image: the same view at image_size (teaching by showing).
        camera.X_WC: RigidTransform, the true camera pose in W: the RgbdSensor's
            body_pose_in_world (its sensor frame is camera_link).
        query_object: SceneGraph's QueryObject.

    Subsystems are named "plant", "scene_graph", "arm_controller", "camera" and, with a coarse
    camera, "camera_coarse" and "image_switch".
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, config.arm.time_step)
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    arm = add_arm(plant, config.arm.X_WBase())
    add_scenery(plant, config)
    plant.Finalize()
    scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(make_render_params()))

    controller = builder.AddNamedSystem("arm_controller", _make_controller(config.arm))
    builder.Connect(plant.get_state_output_port(arm), controller.get_input_port_estimated_state())
    builder.Connect(controller.get_output_port_control(), plant.get_actuation_input_port(arm))
    builder.ExportInput(controller.get_input_port_desired_state(), "arm.desired_state")
    builder.ExportOutput(plant.get_state_output_port(arm), "arm.state")

    camera = builder.AddNamedSystem("camera", make_camera_sensor(
        plant, config.K, config.image_size, config.clipping_m))
    builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
    builder.ExportOutput(_tracking_image(builder, plant, scene_graph, camera, config),
                         "camera.color_image")
    builder.ExportOutput(camera.color_image_output_port(), "camera.full_color_image")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    builder.ExportOutput(camera.body_pose_in_world_output_port(), "camera.X_WC")
    diagram = builder.Build()
    diagram.set_name("ServoingStation")
    return diagram


def _tracking_image(builder: DiagramBuilder, plant: MultibodyPlant, scene_graph: SceneGraph,
                    camera: RgbdSensor, config: StationConfig) -> OutputPort:
    """The image the tracker sees: the full camera's, or coarse-then-fine (CoarseThenFineImage)."""
    if config.render_scale >= 1.0 or config.fine_from_s <= 0.0:
        return camera.color_image_output_port()
    coarse = builder.AddNamedSystem("camera_coarse", make_camera_sensor(
        plant, config.K, config.image_size, config.clipping_m, config.render_scale))
    builder.Connect(scene_graph.get_query_output_port(), coarse.query_object_input_port())
    switch = builder.AddNamedSystem("image_switch",
                                    CoarseThenFineImage(config.image_size, config.fine_from_s))
    builder.Connect(coarse.color_image_output_port(), switch.GetInputPort("coarse_image"))
    builder.Connect(camera.color_image_output_port(), switch.GetInputPort("fine_image"))
    return switch.GetOutputPort("color_image")


def _make_controller(arm: ArmConfig) -> InverseDynamicsController:
    control_plant = make_arm_plant(arm.X_WBase())
    n = control_plant.num_positions()
    return InverseDynamicsController(control_plant, kp=np.full(n, arm.kp), ki=np.zeros(n),
                                     kd=np.full(n, arm.kd), has_reference_acceleration=False)

