"""Success criteria of a run (vsplan.sim.outcome): final window, retreat, reasons; hand-computed."""

import numpy as np
import pytest

from vsplan.sim.outcome import failure_reasons, final_window, max_retreat, pose_errors
from vsplan.sim.scenario import SuccessSpec


def test_final_window_keeps_the_last_second():
    t = np.arange(0.0, 3.01, 0.5)  # 0, 0.5, ..., 3.0
    np.testing.assert_array_equal(final_window(t, 1.0), [0, 0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(final_window(t, 0.0), [0, 0, 0, 0, 0, 0, 1])


def test_retreat_counts_only_distance_beyond_the_initial_one():
    # Starts 0.3 m behind the goal, backs off to 0.5 m, then comes in: retreat 0.2 m, not 0.5.
    t_D = np.array([[0, 0, -0.3], [0, 0, -0.5], [0, 0.1, -0.2], [0, 0, 0]])
    assert max_retreat(t_D) == pytest.approx(0.2)
    # A path that only approaches never retreats, even from behind the goal.
    assert max_retreat(np.array([[0.0, 0.0, -0.4], [0.0, 0.0, -0.1]])) == 0.0
    # A turn in place that wanders 3-4-5 away from the goal: 5 m of retreat.
    assert max_retreat(np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [0.0, 0.0, 0.0]])) == 5.0


def test_pose_errors_of_a_shifted_and_turned_camera():
    X = np.eye(4)[None].repeat(2, 0)
    X[1, :3, 3] = [0.003, 0.004, 0.0]
    c, s = np.cos(np.deg2rad(2.0)), np.sin(np.deg2rad(2.0))
    X[1, :2, :2] = [[c, -s], [s, c]]
    trans, rot = pose_errors(X)
    np.testing.assert_allclose(trans, [0.0, 0.005])
    np.testing.assert_allclose(rot, [0.0, 2.0], atol=1e-9)


def _summary(**changes):
    base = {"window_translation_error_m": 0.001, "window_rotation_error_deg": 0.1,
            "min_obstacle_clearance_m": 0.01, "min_obstacle_index": 0,
            "min_arm_obstacle_clearance_m": None, "frames_with_lost_features": 0}
    return {**base, **changes}


def test_a_good_run_has_no_reasons():
    assert failure_reasons(_summary(), SuccessSpec(), np.zeros(3, bool)) == []


def test_each_failed_criterion_says_by_how_much():
    reasons = failure_reasons(
        _summary(window_translation_error_m=0.0123, window_rotation_error_deg=0.75,
                 min_obstacle_clearance_m=-0.011, min_arm_obstacle_clearance_m=-0.0031,
                 frames_with_lost_features=15),
        SuccessSpec(translation_m=0.005, rotation_deg=0.5, window_s=1.0),
        np.array([False, True, False, True]))
    assert reasons == [
        "translation error up to 12.3 mm in the last 1 s (tolerance 5 mm)",
        "rotation error up to 0.75 deg in the last 1 s (tolerance 0.5 deg)",
        "feature(s) 1, 3 lost in 15 frames",
        "the camera center enters obstacle 0 by 11.0 mm",
        "the arm enters an obstacle by 3.1 mm",
    ]
