"""simulate(): end-to-end runs of the shipped scenarios, the baselines, the files, bad input."""

import copy
import json

import numpy as np
import pytest
import yaml

from vsplan.errors import VsplanError
from vsplan.sim.replan import REPLAN_ATTEMPTS
from vsplan.sim.scenario import shipped_scenarios
from vsplan.sim.simulation import simulate

SUMMARY_KEYS = {"success", "final_translation_error_m", "final_rotation_error_deg",
                "min_image_margin_px", "min_obstacle_clearance_m", "features_lost", "sim_time_s",
                "wall_time_s", "plan_status"}


def _scenario(name: str, **changes) -> dict:
    data = copy.deepcopy(yaml.safe_load(open(shipped_scenarios()[name])))
    for path, value in changes.items():
        *parents, key = path.split("__")
        target = data
        for p in parents:
            target = target.setdefault(p, {})
        target[key] = value
    return data


@pytest.fixture(scope="module")
def fig2_free(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig2_free")
    return simulate("fig2_free", out), out


def assert_reached_goal_clear_of_obstacles(summary):
    """A certified plan, success, within 5 mm / 0.5 deg, no feature lost, the camera center clear."""
    assert summary["plan_status"] == "certified" and summary["success"]
    assert summary["final_translation_error_m"] < 0.005
    assert summary["final_rotation_error_deg"] < 0.5
    assert summary["features_lost"] == 0
    assert summary["min_obstacle_clearance_m"] > 0.0


def test_fig2_free_camera_reaches_the_goal_around_the_obstacle(fig2_free):
    summary, out = fig2_free
    assert SUMMARY_KEYS <= set(summary)
    assert_reached_goal_clear_of_obstacles(summary)
    assert summary["min_image_margin_px"] > 5.0
    assert json.loads((out / "summary.json").read_text()) == summary


def test_log_has_the_documented_arrays(fig2_free):
    summary, out = fig2_free
    log = np.load(out / "log.npz")
    N, n = len(log["t"]), len(log["points_D"])
    assert log["X_DC"].shape == (N, 4, 4) and n == 9
    assert log["points_px"].shape == log["features_px"].shape == (N, n, 2)
    assert log["K_true"].shape == (3, 3) and log["obstacles"].shape == (1, 4)
    np.testing.assert_allclose(log["X_DC"][-1], np.eye(4), atol=0.01)
    # The free camera measures exact projections: the logged features are the true points
    # of the previous frame (one frame of latency).
    np.testing.assert_allclose(log["features_px"][1:], log["points_px"][:-1], atol=1e-6)
    assert abs(summary["sim_time_s"] - log["t"][-1]) < 1e-9
    assert (out / "problem.yaml").exists() and (out / "plan.json").exists()


def test_straight_line_baseline_hits_the_obstacle(tmp_path, fig2_free):
    summary = simulate("fig2_straight_line", tmp_path)
    assert summary["min_obstacle_clearance_m"] < 0.0
    assert not summary["success"]
    assert fig2_free[0]["min_obstacle_clearance_m"] > summary["min_obstacle_clearance_m"] + 0.01
    # Once inside the sphere the camera sees no dot (occlusion) and stops there.
    assert summary["features_lost"] == 9 and summary["final_translation_error_m"] > 0.05


def test_rotation_plan_turns_in_place_and_classic_ibvs_retreats(tmp_path):
    planned = simulate("rotation_09pi", tmp_path / "plan")
    classic = simulate("rotation_09pi_ibvs", tmp_path / "ibvs")
    assert planned["success"] and classic["final_translation_error_m"] < 0.005
    assert planned["max_retreat_m"] < 0.02 and planned["path_length_m"] < 0.1
    assert classic["max_retreat_m"] > 1.0
    assert classic["path_length_m"] > 20 * planned["path_length_m"]


def test_rendered_arm_follows_the_fig2_plan(tmp_path):
    """The paper's Fig. 2 with the arm and rendered images, sped up (4 s tracking, 7.5 s total: the last second must be within tolerance)."""
    summary = simulate(_scenario("fig2", controller__tracking_time_s=4.0, duration_s=7.5), tmp_path)
    assert_reached_goal_clear_of_obstacles(summary)
    # The whole arm stays out of the obstacle: the housing and wrist 3 were planned around.
    assert summary["min_arm_obstacle_clearance_m"] > 0.0
    problem = yaml.safe_load((tmp_path / "problem.yaml").read_text())
    assert len(problem["planner"]["camera_points"]) == 40
    # Every frame's dot centroids match the true projections (one frame of latency) within 1 px.
    log = np.load(tmp_path / "log.npz")
    error = np.linalg.norm(log["features_px"][1:] - log["points_px"][:-1], axis=2)
    assert np.max(error) < 1.0


def test_whole_frames_and_the_search_window_track_alike(tmp_path):
    """camera.render_window: false wires the tracker to the whole image (no origin: 0, 0); the
    first two seconds of rotation_09pi_arm then track the features the windowed camera tracks, to
    the rasterizer's rounding of a few edge pixels."""
    logs = {}
    for window in (True, False):
        out = tmp_path / str(window)
        simulate(_scenario("rotation_09pi_arm", camera__render_window=window, duration_s=2.0), out)
        logs[window] = np.load(out / "log.npz")
    assert len(logs[True]["features_px"]) == len(logs[False]["features_px"]) == 61
    np.testing.assert_array_equal(logs[True]["valid"], logs[False]["valid"])
    assert np.max(np.abs(logs[True]["features_px"] - logs[False]["features_px"])) < 0.1
    moved = np.abs(logs[True]["features_px"][-1] - logs[True]["features_px"][0])
    assert np.max(moved) > 5.0                                     # the dots did move


def test_arm_without_camera_link_points_is_replanned_with_them(tmp_path):
    """Planning for the camera center alone: the housing would pass through the sphere. The arm
    check sees it on the joint path before anything moves, and the run is planned again with the
    points of the camera-rigid links; that plan sees dot 8 too obliquely, so the camera moves
    along its normal (then other sides if needed); the plan that passes is executed (0.5 s of it
    here)."""
    summary = simulate(_scenario("fig2", robot__camera_link_points=False,
                                 controller__tracking_time_s=4.0, duration_s=0.5), tmp_path)
    first = summary["replans"][0]
    assert first["change"] == "points of the camera-rigid links" and first["plan_status"] == "certified"
    assert summary["replans"][1]["change"] == "camera moved 30 mm along the normal of point 8 at a = 0.41"
    assert len(summary["replans"]) <= REPLAN_ATTEMPTS
    check = summary["arm_check"]
    assert check["ok"] and check["certified_links"] == ["wrist_3_link", "camera_link"]
    assert check["min_clearance_m"] >= 0.02 - 1e-3
    assert summary["executed"] and summary["frames"] > 0
    problem = yaml.safe_load((tmp_path / "problem.yaml").read_text())
    assert len(problem["planner"]["camera_points"]) == 40


def test_camera_link_points_only_reach_arm_problems_with_scale_and_obstacles():
    from vsplan.sim.arm import camera_link_points
    from vsplan.sim.scenario import resolve, scenario_from_dict
    from vsplan.sim.teach import teach_free
    from vsplan.sim.simulation import make_problem

    def problem(name, **changes):
        r = resolve(scenario_from_dict(_scenario(name, **changes)))
        views = [teach_free(r.points_W, r.K, r.image_size, X, w).features_px
                 for X, w in ((r.X_WC_desired, "desired"), (r.X_WC_initial, "initial"))]
        return make_problem(r, *views).get("planner", {})

    mine = [[0.0, 0.0, -0.2]]
    arm = problem("fig2", planner={"translation_degree": 2, "camera_points": mine})
    np.testing.assert_allclose(arm["camera_points"], mine + camera_link_points().tolist(), atol=1e-9)
    assert "camera_points" not in problem("fig2_free")
    assert "camera_points" not in problem("fig2", obstacles=[])
    assert "camera_points" not in problem("fig2", obstacles=[], target__scale_points=[])


def test_obstacles_without_a_scale_are_refused():
    """Meters of obstacles would silently mean ||t_ini|| units in a problem without a scale."""
    from vsplan.sim.scenario import resolve, scenario_from_dict
    from vsplan.sim.simulation import make_problem

    r = resolve(scenario_from_dict(_scenario("fig2_free", target__scale_points=[])))
    p = np.zeros((len(r.points_W), 2))
    with pytest.raises(VsplanError, match="no CAD scale.*target.scale_points") as info:
        make_problem(r, p, p)
    assert "\n" not in str(info.value)
    halfspace = {"direction": [0.0, 0.0, 1.0], "origin": [0.0, 0.0, -1.0], "distance": 0.0}
    r = resolve(scenario_from_dict(_scenario("fig2_free", target__scale_points=[], obstacles=[],
                                             workspace=[halfspace])))
    with pytest.raises(VsplanError, match="no CAD scale"):
        make_problem(r, p, p)
    r = resolve(scenario_from_dict(_scenario("fig2_free", target__scale_points=[], obstacles=[])))
    problem = make_problem(r, p, p)
    assert "scale" not in problem and problem["obstacles"] == []


def test_unknown_scenario_name_lists_the_shipped_ones(tmp_path):
    with pytest.raises(VsplanError, match="no scenario file or shipped scenario named 'fig2_fre'") as info:
        simulate("fig2_fre", tmp_path)
    assert all(name in str(info.value) for name in shipped_scenarios())
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("changes, match", [
    ({"cameras__initial": {"position": [1.6, 0.0, 0.3], "target": [0.0, 0.0, 0.03]}},
     "cannot reach the initial pose"),
    ({"cameras__desired": {"position": [-0.4, 0.0, 0.3], "target": [-0.8, 0.0, 0.3]}},
     "taught desired view misses"),
])
def test_bad_arm_setups_fail_before_simulating(tmp_path, changes, match):
    with pytest.raises(VsplanError, match=match) as info:
        simulate(_scenario("fig2", **changes), tmp_path)
    assert "\n" not in str(info.value)
    assert not (tmp_path / "summary.json").exists()


def test_uncertified_plan_is_refused_unless_asked(tmp_path):
    data = _scenario("fig2_free", planner={"translation_degree": 1, "obstacle_clearance": 0.02,
                                           "on_ambiguity": "best"})
    with pytest.raises(VsplanError, match="not certified") as info:
        simulate(data, tmp_path)
    assert "\n" not in str(info.value)
    summary = simulate(data, tmp_path, run_uncertified=True)
    assert summary["plan_status"] == "infeasible"


def test_malformed_scenario_is_refused(tmp_path):
    with pytest.raises(VsplanError, match="unknown key 'controller.gian'"):
        simulate(_scenario("fig2_free", controller__gian=1.0), tmp_path)


def test_format_summary_reports_the_result(fig2_free):
    from vsplan.sim.simulation import format_summary

    summary, out = fig2_free
    text = format_summary(summary, out)
    assert "SUCCESS" in text and "plan certified" in text
    assert f"{1e3 * summary['min_obstacle_clearance_m']:.1f} mm" in text


def test_output_folder_that_cannot_be_created_is_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(VsplanError, match="cannot create output folder"):
        simulate("fig2_free", blocker / "out")


def test_workspace_reaches_the_problem(tmp_path):
    halfspace = {"direction": [0.0, 0.0, 1.0], "origin": [0.0, 0.0, -1.0], "distance": 0.0}
    summary = simulate(_scenario("fig2_free", workspace=[halfspace]), tmp_path)
    problem = yaml.safe_load((tmp_path / "problem.yaml").read_text())
    assert problem["workspace"] == [halfspace]
    assert summary["plan_status"] == "certified"


def test_success_is_judged_over_the_last_second_not_the_last_frame(tmp_path):
    """Fig. 2 free, tracked in 4 s and stopped at 6.5 s: the last frame is within 5 mm and
    0.5 deg, but 1 s earlier the camera was still 7.9 mm away: not (yet) a success."""
    changes = dict(controller__tracking_time_s=4.0, duration_s=6.5)
    summary = simulate(_scenario("fig2_free", **changes), tmp_path / "one")
    assert summary["final_translation_error_m"] < 0.005 and summary["final_rotation_error_deg"] < 0.5
    assert summary["window_translation_error_m"] > 0.005 and not summary["success"]
    assert summary["reason"].startswith("translation error up to ")
    assert "in the last 1 s (tolerance 5 mm)" in summary["reason"]
    wider = simulate(_scenario("fig2_free", success__window_s=0.0, **changes), tmp_path / "two")
    assert wider["success"] and wider["reason"] == ""


def test_baselines_say_why_they_fail(tmp_path):
    from vsplan.sim.simulation import format_summary

    summary = simulate("fig2_ibvs", tmp_path)
    assert (f"the camera center enters obstacle 0 by "
            f"{-1e3 * summary['min_obstacle_clearance_m']:.1f} mm") in summary["reason"]
    # Inside the sphere the free camera sees no dot (occlusion): every feature is lost.
    assert "feature(s) 0, 1, 2, 3, 4, 5, 6, 7, 8 lost in " in summary["reason"]
    assert format_summary(summary, tmp_path).splitlines()[-1].startswith(
        f"result       FAILED ({summary['reason']})")
