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
    from vsplan.plots.diagram import diagram_columns, diagram_edges, draw_diagram
    scene = fig1_scene()
    loop = MakeFreeCameraServoLoop(scene.points_W, scene.K, scene.image_size, scene.X_WC_initial,
                                   fig1_plan, fig1_plan.K_hat, ControllerGains(), LoopTiming())
    edges = diagram_edges(loop.diagram)
    assert ("controller", "V_WC_C", "free_camera", "V_WC_C") in edges
    columns = diagram_columns([s.get_name() for s in loop.diagram.GetSystems()], edges)
    assert columns["reference"] == 0 and columns["controller"] < columns["free_camera"] < columns["log_pose"]
    figure = draw_diagram(loop.diagram)
    assert len(figure.axes[0].texts) >= len(columns)


# --- plan figures -------------------------------------------------------------------------------

import dataclasses

import matplotlib.pyplot as plt
from matplotlib.patches import Rectangle
from mpl_toolkits.mplot3d.art3d import Poly3DCollection


@pytest.fixture(scope="module")
def fig1_figure(fig1_plan, fig1_problem):
    from vsplan.plots import plot_plan
    return plot_plan(fig1_plan, fig1_problem)


@pytest.fixture(scope="module")
def fig3_built():
    from vsplan.plots import fig3
    return fig3()


def test_figures_leave_no_pyplot_state(fig1_plan, fig1_problem, fig1_figure, fig3_built):
    from vsplan.plots import plot_image, plot_scene
    plot_scene(fig1_plan, fig1_problem)
    plot_image(fig1_plan, fig1_problem)
    assert plt.get_fignums() == []
    assert fig1_figure.canvas.figure is fig1_figure  # a Figure of its own, saved with savefig


def test_plan_title_is_for_people(fig1_figure, fig1_plan):
    title = fig1_figure.get_suptitle()
    assert title.startswith("fig1: certified, translation degree 2")
    assert "SOS" not in title and "Bernstein" not in title
    assert f"image margin {fig1_plan.margins['min_image_margin_px']:.1f} px" in title
    assert "obstacle clearance" in title


def test_title_of_a_plan_that_is_not_certified_names_the_failing_check(fig3_built):
    from vsplan.plots import plan_title
    from vsplan.plots.plan import first_failure
    _, plans, _ = fig3_built
    failure = first_failure(plans[2])
    title = plan_title(plans[2], "fig3")
    assert title.startswith("fig3: infeasible, translation degree 2\nfails: " + failure["name"])
    assert f"at a = {failure['at']:.2f}" in title


def test_image_tracks_are_numbered_from_their_start(fig1_figure, fig1_plan):
    image = fig1_figure.axes[1]
    numbers = [t for t in image.texts if t.get_gid() == "track-index"]
    assert sorted(int(t.get_text()) for t in numbers) == list(range(len(fig1_plan.points_D)))
    for t in numbers:
        start = fig1_plan.points_initial[int(t.get_text())]
        np.testing.assert_allclose(t.xy, start)


def test_screen_and_margin_rectangles(fig1_figure, fig1_problem):
    image = fig1_figure.axes[1]
    boxes = {p.get_label(): p for p in image.patches if isinstance(p, Rectangle)}
    (u0, u1), (v0, v1) = fig1_problem.screen
    m = fig1_problem.planner.margin_px
    assert boxes["screen"].get_bbox().bounds == pytest.approx((u0, v0, u1 - u0, v1 - v0))
    inner = boxes[f"screen less the {m:g} px margin"]
    assert inner.get_bbox().bounds == pytest.approx((u0 + m, v0 + m, u1 - u0 - 2 * m, v1 - v0 - 2 * m))


def test_binding_track_is_highlighted_from_the_check_index(fig1_plan, fig1_problem):
    from vsplan.plots import plot_image
    from vsplan.plots.plan import BINDING_COLOR
    tight = {"name": "visibility of point 4 (u - 0)", "kind": "visibility", "min": 6.0, "at": 0.5,
             "required": 5.0, "passed": True, "index": 4}
    plan = dataclasses.replace(fig1_plan, checks=[c for c in fig1_plan.checks if c["kind"] != "visibility"] + [tight])
    ax = plot_image(plan, fig1_problem).axes[0]
    red = [t.get_text() for t in ax.texts if t.get_gid() == "track-index" and t.get_color() == BINDING_COLOR]
    assert red == ["4"]
    assert any("binding: point 4" in line.get_label() for line in ax.lines)


def test_clearance_is_drawn_as_an_inflated_wireframe(fig1_plan, fig1_problem):
    from vsplan.plots import plot_scene
    no_clearance = dataclasses.replace(fig1_problem, planner=dataclasses.replace(fig1_problem.planner, obstacle_clearance=0.0))
    with_clearance = dataclasses.replace(fig1_problem, planner=dataclasses.replace(fig1_problem.planner, obstacle_clearance=0.01))
    labels = [c.get_label() for c in plot_scene(fig1_plan, with_clearance).axes[0].collections]
    assert "obstacle + clearance 10.00 mm" in labels
    labels = [c.get_label() for c in plot_scene(fig1_plan, no_clearance).axes[0].collections]
    assert not any("clearance" in label for label in labels)


def test_fig3_draws_its_workspace_half_spaces(fig3_built):
    figure, plans, problem = fig3_built
    faces = [c for c in figure.axes[0].collections if isinstance(c, Poly3DCollection) and c.get_gid() == "workspace"]
    assert len(problem.workspace) == 4 and len(faces) == 4
    assert [c.get_label() for c in faces].count("workspace boundary") == 1


def test_workspace_faces_lie_on_their_planes_and_bound_the_allowed_region(fig3_built):
    from vsplan.plots import plot_scene
    from vsplan.plots.drawing import display_coordinates, draw_workspace
    _, plans, problem = fig3_built
    faces = draw_workspace(plot_scene(plans[3]).axes[0], problem.workspace)
    for face, w in zip(faces, problem.workspace):
        assert len(face) >= 3
        d, o = display_coordinates(np.array(w.direction)), display_coordinates(np.array(w.origin))
        np.testing.assert_allclose((face - o) @ d, w.distance, atol=1e-9)
        for other in problem.workspace:
            d2, o2 = display_coordinates(np.array(other.direction)), display_coordinates(np.array(other.origin))
            assert ((face - o2) @ d2 >= other.distance - 1e-9).all()


def test_plane_in_box_known_answers():
    from vsplan.plots.drawing import clip_polygon, plane_in_box
    lo, hi = np.zeros(3), np.ones(3)
    square = plane_in_box(np.array([1.0, 0, 0]), 0.5, lo, hi)
    assert sorted(map(tuple, square.round(12))) == [(0.5, 0, 0), (0.5, 0, 1), (0.5, 1, 0), (0.5, 1, 1)]
    hexagon = plane_in_box(np.ones(3), 1.5, lo, hi)
    assert len(hexagon) == 6 and np.allclose(hexagon.sum(axis=1), 1.5)
    assert len(plane_in_box(np.array([0, 0, 1.0]), 2.0, lo, hi)) == 0
    half = clip_polygon(square, np.array([0, 1.0, 0]), 0.25)
    assert half[:, 1].min() == pytest.approx(0.25) and len(half) == 4


def test_fig2_legend_says_which_frame_the_plan_is_in(tmp_path):
    from vsplan.plots import plot_runs, simulated_fig2
    runs = simulated_fig2(tmp_path, fast=True)
    labels = [t.get_text() for t in plot_runs([runs["plan"], runs["ibvs"]]).axes[0].get_legend().get_texts()]
    assert any("estimated $F_{des}$" in label for label in labels)
    assert "object points (estimated)" in labels
    assert plt.get_fignums() == []


def test_feature_error_is_to_the_goal_image_and_skips_lost_features():
    from vsplan.plots.runs import feature_error_px
    goal = np.array([[100.0, 100.0], [200.0, 100.0]])
    log = {"features_px": np.array([[[103.0, 104.0], [200.0, 100.0]], [[100.0, 100.0], [900.0, 900.0]],
                                    [[0.0, 0.0], [0.0, 0.0]]]),
           "reference_px": np.array([goal + 50, goal + 10, goal]),
           "valid": np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])}
    error = feature_error_px(log)
    assert error[0] == pytest.approx(2.5) and error[1] == pytest.approx(0.0) and np.isnan(error[2])


def _fits_in_figure(figure) -> bool:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    renderer = FigureCanvasAgg(figure).get_renderer()
    figure.draw(renderer)
    box = figure.bbox
    parts = [ax.get_legend() for ax in figure.axes] + [ax.xaxis.label for ax in figure.axes if ax.name != "3d"]
    return all(box.x0 - 1 <= e.x0 and e.x1 <= box.x1 + 1 and box.y0 - 1 <= e.y0 and e.y1 <= box.y1 + 1
               for e in (p.get_window_extent(renderer) for p in parts))


def test_legends_and_labels_fit_in_the_figures(fig3_built, tmp_path):
    from vsplan.plots import plot_runs, simulated_fig2
    assert _fits_in_figure(fig3_built[0])
    runs = simulated_fig2(tmp_path, fast=True)
    assert _fits_in_figure(plot_runs([runs["plan"], runs["ibvs"], runs["plan"]]))


def test_the_plots_package_never_touches_pyplot():
    import re
    from pathlib import Path

    import vsplan.plots
    sources = {p.name: p.read_text() for p in Path(vsplan.plots.__file__).parent.glob("*.py")}
    assert {"plan.py", "runs.py", "paper.py", "diagram.py"} <= set(sources)
    assert [name for name, text in sources.items() if re.search(r"import matplotlib\.pyplot|\bplt\.", text)] == []
