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
    FrameId,
    LightParameter,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from vsplan.errors import VsplanError
from vsplan.examples import DIE_SIDE_M, DOT_RADIUS_M, IMAGE_SIZE, Die, Sphere as SphereObstacle
from vsplan.sim.arm import CAMERA_FRAME, ArmConfig, add_arm, make_arm_plant
from vsplan.systems.window_camera import WindowedColorCamera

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
    """

    K: np.ndarray
    image_size: tuple[int, int] = IMAGE_SIZE
    arm: ArmConfig = field(default_factory=ArmConfig)
    dice: list[Die] = field(default_factory=list)
    discs: list[Disc] = field(default_factory=list)
    obstacles_W: list[SphereObstacle] = field(default_factory=list)
    table: bool = True
    clipping_m: tuple[float, float] = (0.01, 10.0)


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


def make_camera_sensor(plant: MultibodyPlant, K: np.ndarray, image_size: tuple[int, int],
                       clipping_m: tuple[float, float]) -> RgbdSensor:
    """An RgbdSensor on the arm's camera frame C with intrinsics K (pixels) at `image_size`."""
    width, height = image_size
    info = CameraInfo(width=width, height=height, focal_x=K[0, 0], focal_y=K[1, 1],
                      center_x=K[0, 2], center_y=K[1, 2])
    core = RenderCameraCore(RENDERER, info, ClippingRange(*clipping_m), RigidTransform())
    parent, X_BC = camera_mount(plant)
    return RgbdSensor(parent, X_BC, ColorRenderCamera(core, False),
                      DepthRenderCamera(core, DepthRange(clipping_m[0], clipping_m[1])))


def camera_mount(plant: MultibodyPlant) -> tuple[FrameId, RigidTransform]:
    """The geometry frame of the body carrying the camera frame C, and X_BC."""
    frame_C = plant.GetFrameByName(CAMERA_FRAME)
    return (plant.GetBodyFrameIdOrThrow(frame_C.body().index()),
            frame_C.GetFixedPoseInBodyFrame())


def MakeServoingStation(config: StationConfig) -> Diagram:
    """Builds the station Diagram.

    .. pydrake_system::

        name: ServoingStation
        input_ports:
        - arm.desired_state
        - camera.window
        output_ports:
        - arm.state
        - camera.color_image
        - camera.window_image
        - camera.window_origin
        - query_object
        - camera.X_WC

    Ports:
        arm.desired_state: (12,) desired joint positions (rad) and velocities (rad/s) of the
            joint-level controller (an InverseDynamicsController with gravity compensation).
        arm.state: (12,) measured joint positions and velocities.
        camera.window: (4,) (u_min, v_min, u_max, v_max), pixels: the part of the image
            camera.window_image renders (a DotFeatureTracker's search_window).
        camera.color_image: ImageRgba8U at image_size rendered by RenderEngineVtk with the true
            K (teaching by showing; the tracker of `render_window: false` scenarios).
        camera.window_image: the same camera's pixels inside camera.window only (held with the
            principal point; WindowedColorCamera), what the tracker sees: a frame costs about
            in proportion to its pixels.
        camera.window_origin: (2,) pixel of the whole image at camera.window_image's first.
        camera.X_WC: RigidTransform, the true camera pose in W: the RgbdSensor's
            body_pose_in_world (its sensor frame is camera_link).
        query_object: SceneGraph's QueryObject.

    Subsystems are named "plant", "scene_graph", "arm_controller", "camera" and
    "window_camera"; a port that is not evaluated renders nothing.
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
    builder.ExportOutput(camera.color_image_output_port(), "camera.color_image")
    window = builder.AddNamedSystem("window_camera", WindowedColorCamera(
        RENDERER, *camera_mount(plant), config.K, config.image_size, config.clipping_m))
    builder.Connect(scene_graph.get_query_output_port(), window.GetInputPort("query_object"))
    builder.ExportInput(window.GetInputPort("window"), "camera.window")
    builder.ExportOutput(window.GetOutputPort("color_image"), "camera.window_image")
    builder.ExportOutput(window.GetOutputPort("origin"), "camera.window_origin")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    builder.ExportOutput(camera.body_pose_in_world_output_port(), "camera.X_WC")
    diagram = builder.Build()
    diagram.set_name("ServoingStation")
    return diagram


def _make_controller(arm: ArmConfig) -> InverseDynamicsController:
    control_plant = make_arm_plant(arm.X_WBase())
    n = control_plant.num_positions()
    return InverseDynamicsController(control_plant, kp=np.full(n, arm.kp), ki=np.zeros(n),
                                     kd=np.full(n, arm.kd), has_reference_acceleration=False)

