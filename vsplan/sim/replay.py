"""Replay a logged arm run in Meshcat and save it as a standalone HTML animation.

The log of `vsplan simulate` (log.npz) holds the joint positions q(t) of the simulated arm; the
replay rebuilds the same scene (arm, dice, obstacles, table) in a MultibodyPlant, sets q at each
logged time and records Meshcat frames, with the executed camera path drawn as a line. The
result is `Meshcat.StaticHtml()`: one file that opens in any browser without a server.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, Rgba
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from vsplan.errors import VsplanError
from vsplan.sim.arm import add_arm
from vsplan.sim.scenario import ResolvedScenario, make_station_config
from vsplan.sim.station import add_scenery


def record_arm_run_html(resolved: ResolvedScenario, log: dict, out_html: str | Path,
                        frame_stride: int = 1) -> Path:
    """Write the Meshcat animation of a logged arm run.

    Args:
        resolved: the scenario the run was made from (arm placement, dice, obstacles).
        log: the run's log (needs `t`, `q` and `X_DC`).
        out_html: file to write.
        frame_stride: keep every k-th logged sample.

    Raises:
        VsplanError: the log has no joint positions (a free-camera run).
    """
    if "q" not in log:
        raise VsplanError("the log has no joint positions 'q': only arm runs can be replayed")
    config = make_station_config(resolved)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_arm(plant, config.arm.X_WBase())
    add_scenery(plant, config)
    plant.Finalize()
    # Drake's Meshcat always serves; StaticHtml() needs no client, so listen on localhost only,
    # on a port the OS picks (never the well-known 7000).
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    target = np.mean(resolved.points_W, axis=0)
    meshcat.SetCameraPose(target + np.array([0.35, -0.75, 0.45]), target + np.array([-0.15, 0.0, 0.1]))
    meshcat.SetProperty("/Grid", "visible", False)
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    X_WD = resolved.X_WC_desired
    path_W = X_WD.multiply(np.asarray(log["X_DC"])[:, :3, 3].T)
    meshcat.SetLine("executed_camera_path", path_W, 2.0, Rgba(0.1, 0.4, 0.9, 1.0))
    visualizer.StartRecording(False)
    for t, q in zip(log["t"][::frame_stride], log["q"][::frame_stride]):
        context.SetTime(float(t))
        plant.SetPositions(plant_context, q)
        diagram.ForcedPublish(context)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    out = Path(out_html)
    out.write_text(meshcat.StaticHtml())
    return out
