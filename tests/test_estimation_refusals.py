"""When the two-view estimator refuses, it is for the real cause, and it does not refuse data that
do pin a pose (vsplan.estimation.hypotheses, vsplan.estimation.two_view.no_pose_reason).

Known cases found on random problems: a wide-baseline scene seen through a K_hat 5 % off, where
every start of the tight RANSAC consensus was 88-101 deg off and the estimator said no pose keeps
the points in front (the 10 px consensus starts near the truth); and a small-baseline scene
whose best fits send a point to infinity within the noise, which was blamed on "points in a
different order, a moving object".
"""

from dataclasses import replace

import numpy as np
import pytest

from vsplan.errors import VsplanError
from vsplan.estimation import estimate
from vsplan.estimation.hypotheses import LostPoint
from vsplan.estimation.two_view import no_pose_reason
from vsplan.examples import offset_intrinsics, random_scene
from vsplan.problem import problem_from_dict


def rotation_error_deg(estimate_result, scene) -> float:
    """Angle between the estimated and the true initial camera orientation in F_des, degrees."""
    X_DI = scene.X_WC_desired.inverse() @ scene.X_WC_initial
    R = estimate_result.R_ini.T @ X_DI.rotation().matrix()
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def problem_of(scene, K_hat, noise, seed):
    return problem_from_dict(replace(scene, scale_points=(0, 1)).to_problem(noise, K_hat, seed))


def test_a_coarse_K_hat_over_a_wide_baseline_still_finds_the_pose():
    """Views 90 deg apart, K_hat's focal 4.8 % short, 1.2 px noise: the estimate lies within 5 deg
    of the truth (it was refused: every start of the tight consensus was about 90 deg off)."""
    scene = random_scene(12, 514)
    result = estimate(problem_of(scene, offset_intrinsics(-0.048, 0.0057, -0.19, 1.96), 1.18, 14))
    assert rotation_error_deg(result, scene) < 5.0


def test_too_little_parallax_for_the_noise_is_named_as_such():
    """A 9 deg parallax and 1.1 px noise: the best fits send a point to infinity within the noise;
    the refusal says that the depths are not pinned, not that the views mismatch."""
    with pytest.raises(VsplanError) as error:
        estimate(problem_of(random_scene(12, 906), None, 1.13, 6))
    message = str(error.value)
    assert "do not pin the points' depths" in message and "to infinity" in message
    assert "different order" not in message


def test_the_reason_tells_a_fit_within_the_noise_from_a_misfit():
    """no_pose_reason: a lost point at a cost inside the 99 % chi-square bound of the noise
    (n = 12: 7 degrees of freedom, bound 18.48 sigma^2) is the depth's fault; above it, or
    with nothing lost, the views do not fit one scene."""
    n, noise = 12, 0.5
    inside, outside = LostPoint(18.0 * noise ** 2, 3), LostPoint(19.0 * noise ** 2, 4)
    assert "point 3 to infinity" in no_pose_reason(noise, [outside, inside], n)
    assert "0.31 px RMS" in no_pose_reason(noise, [inside], n)  # sqrt(4.5 / 48)
    for lost in ([outside], []):
        assert no_pose_reason(noise, lost, n).startswith("no pose puts every point in front")


def test_wide_baseline_scenes_with_a_coarse_K_hat_are_never_refused():
    """30 random 12-point scenes (views about 0.8 m from the points), K_hat off by up to 5 % and
    10 px, 0.3-1.5 px noise: every one gets a pose (right or flagged ambiguous: never refused)."""
    rng = np.random.default_rng(5)
    for seed in range(30):
        scene = random_scene(12, 500 + seed)
        K_hat = offset_intrinsics(*rng.uniform(-0.05, 0.05, 2), *rng.uniform(-10, 10, 2))
        result = estimate(problem_of(scene, K_hat, rng.uniform(0.3, 1.5), seed))
        assert rotation_error_deg(result, scene) < 5.0 or "ambiguous_pose" in result.warnings, seed
