"""Figure helpers: the Meshcat replay, the diagram drawing and the run plots."""

import numpy as np
import pytest

from vsplan.sim.scenario import load_scenario, resolve, shipped_scenarios


def test_replay_writes_a_standalone_animation(tmp_path):
    from vsplan.sim.replay import record_arm_run_html
    scenario = resolve(load_scenario(shipped_scenarios()["fig2"]))
    t = np.linspace(0, 1, 4)
    X = np.repeat(np.eye(4)[None], 4, axis=0)
    X[:, 0, 3] = np.linspace(0.3, 0.0, 4)
    log = {"t": t, "q": np.linspace(0, 0.2, 4)[:, None] * np.ones(6), "X_DC": X}
    path = record_arm_run_html(scenario, log, tmp_path / "run.html")
    html = path.read_text()
    assert "set_animation" in html  # the scene and the frames are embedded (msgpack, base64)
    assert len(html) > 100_000


def test_replay_refuses_free_camera_logs(tmp_path):
    from vsplan.errors import VsplanError
    from vsplan.sim.replay import record_arm_run_html
    scenario = resolve(load_scenario(shipped_scenarios()["fig2"]))
    with pytest.raises(VsplanError, match="only arm runs"):
        record_arm_run_html(scenario, {"t": np.zeros(1), "X_DC": np.eye(4)[None]}, tmp_path / "x.html")


def test_diagram_drawing_lists_every_connection(fig1_plan):
    from vsplan.examples import fig1_scene
    from vsplan.sim.servo import LoopTiming, MakeFreeCameraServoLoop
    from vsplan.systems.controller import ControllerGains
    from vsplan.plots.diagram import _columns, diagram_edges, draw_diagram
    scene = fig1_scene()
    loop = MakeFreeCameraServoLoop(scene.points_W, scene.K, scene.image_size, scene.X_WC_initial,
                                   fig1_plan, fig1_plan.K_hat, ControllerGains(), LoopTiming())
    edges = diagram_edges(loop.diagram)
    assert ("controller", "V_WC_C", "free_camera", "V_WC_C") in edges
    columns = _columns([s.get_name() for s in loop.diagram.GetSystems()], edges)
    assert columns["reference"] == 0 and columns["controller"] < columns["free_camera"] < columns["log_pose"]
    figure = draw_diagram(loop.diagram)
    assert len(figure.axes[0].texts) >= len(columns)
