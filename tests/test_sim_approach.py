"""The rendered 2.5x approach (approach_25x_arm): the tracker follows the change of scale."""

import numpy as np

from vsplan.sim.simulation import simulate


def test_rendered_arm_approaches_the_target_2_5_times_without_losing_or_swapping_a_dot(tmp_path):
    summary = simulate("approach_25x_arm", tmp_path)
    assert summary["plan_status"] == "certified" and summary["success"], summary["reason"]
    assert summary["window_translation_error_m"] < 0.002
    assert summary["window_rotation_error_deg"] < 0.3
    assert summary["features_lost"] == 0 and summary["frames_with_lost_features"] == 0
    log = np.load(tmp_path / "log.npz")
    points = log["points_px"]

    def spread(p):
        return np.mean(np.linalg.norm(p - p.mean(axis=0), axis=1))

    assert spread(points[-1]) / spread(points[0]) > 2.45
    # Every measured feature sits on its own dot's true projection (one frame of latency): a swap
    # or a neighbor's blob would be 20 px or more off.
    error = np.linalg.norm(log["features_px"][1:] - points[:-1], axis=2)
    assert np.max(error) < 1.0
