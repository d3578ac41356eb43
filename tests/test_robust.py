"""The estimate's uncertainty in the certificate (vsplan.estimation.uncertainty, vsplan.robust).

Known answers: the true scale lies in the reported range (coverage over noise seeds and a K_hat
error inside the declared box); a robust plan keeps its clearance and depth for every scale in
the range, checked densely here without the certificate; the Bernstein-in-s form of the exact
obstacle family is the quadratic it replaces; bad keys get one line.
"""

from dataclasses import replace

import numpy as np
import pytest

from vsplan.errors import VsplanError
from vsplan.estimation import estimate
from vsplan.examples import fig1_scene, offset_intrinsics
from vsplan.ground_truth import tracked_clearance, tracked_path_deviation, true_scale
from vsplan.plan_verification import audit_plan_file, recomputed_uncertainty
from vsplan.planner import plan
from vsplan.planner.families import exact_obstacle_family
from vsplan.problem import problem_from_dict, with_planner
from vsplan.robust import scaled_problem
from vsplan.constraints import TrajectoryData
from vsplan.polynomials import evaluate

CALIBRATION = {"focal_rel": 0.1, "principal_px": 20}


def k_hat_in_box() -> np.ndarray:
    """A K_hat off the true K by less than CALIBRATION: focal lengths +6 % and -5 %, +8 px."""
    return offset_intrinsics(0.06, -0.05, 8.0)


#: A box that Fig. 1's robust plan fits in: its path deviation needs about 9 mm more clearance.
SMALL_CALIBRATION = {"focal_rel": 0.03, "principal_px": 6}


def k_hat_in_small_box() -> np.ndarray:
    """A K_hat off the true K by less than SMALL_CALIBRATION: focal lengths +2 % and -1.5 %, +3 px."""
    return offset_intrinsics(0.02, -0.015, 3.0)


def fig1_model(seed: int, noise_px: float = 1.0, K_hat=None, calibration=CALIBRATION, model=True):
    """Fig. 1's scene with the dice model (or its scale pair) given, noise and K_hat."""
    scene = replace(fig1_scene(), model=model)
    d = scene.to_problem(noise_px, K_hat, seed)
    if calibration:
        d["calibration_uncertainty"] = dict(calibration)
    return problem_from_dict(d), scene


@pytest.mark.parametrize("model, K_hat", [(True, None), (True, "box"), (False, None)])
def test_the_true_scale_lies_in_the_reported_range(model, K_hat):
    inside, widths = 0, []
    seeds = range(30)
    for seed in seeds:
        problem, scene = fig1_model(seed, K_hat=k_hat_in_box() if K_hat else None,
                                    calibration=CALIBRATION if K_hat else None, model=model)
        est = estimate(problem)
        lo, hi = est.uncertainty.scale_range
        inside += lo <= true_scale(est.points_D, scene.points_D()) <= hi
        widths.append(hi / lo)
    assert inside >= 28  # a 99 % interval (linearized) over 30 seeds
    assert max(widths) < 1.6  # and not a vacuous one


def test_noise_free_data_have_no_scale_range_and_plan_as_before():
    problem, _ = fig1_model(0, noise_px=0.0, calibration=None)
    est = estimate(problem)
    assert est.uncertainty.scale_range[1] / est.uncertainty.scale_range[0] - 1 < 1e-6
    robust, nominal = plan(problem), plan(with_planner(problem, uncertainty="nominal"))
    assert robust.status == nominal.status == "certified"
    np.testing.assert_allclose(robust.translation, nominal.translation, atol=1e-9)


def dense_true_clearance(result, problem, scales, samples: int = 2001) -> float:
    """Smallest clearance of the real path t(a) / s from every sphere surface, meters, over
    `scales` and `samples` abscissae (no certificate involved)."""
    a = np.linspace(0.0, 1.0, samples)
    path = result.translation_at(a)
    worst = np.inf
    for s in scales:
        for ob in problem.obstacles:
            worst = min(worst, (np.linalg.norm(path / s - np.asarray(ob.center), axis=1) - ob.radius).min())
    return worst


def dense_true_depth(result, scales, samples: int = 2001) -> float:
    """Smallest true depth z / s of any point over the path (meters)."""
    a = np.linspace(0.0, 1.0, samples)
    R, t = result.rotation_at(a), result.translation_at(a)
    z = np.einsum("ank,ak->an", result.points_D[None] - t[:, None], R[:, :, 2])
    return min((z / s).min() for s in scales)


def test_a_robust_plan_keeps_clearance_and_depth_for_every_scale_in_the_range():
    problem, scene = fig1_model(3, K_hat=k_hat_in_small_box(), calibration=SMALL_CALIBRATION)
    result = plan(problem)
    assert result.certified, result.reason
    lo, hi = result.estimation["uncertainty"]["scale_range"]
    assert hi / lo > 1.05
    scales = np.geomspace(lo, hi, 41)
    clearance = problem.planner.obstacle_clearance
    assert dense_true_clearance(result, problem, scales) >= clearance - 1e-7
    assert dense_true_depth(result, scales) >= problem.planner.min_depth - 1e-9
    names = [c["name"] for c in result.checks if c["kind"] == "obstacle"]
    assert any("at scale" in n for n in names)
    assert result.margins["min_obstacle_clearance"] >= clearance - 1e-9
    # and the camera that really sees the tracked images (true points and K) keeps it too
    assert tracked_clearance(result, problem, scene) >= clearance


def test_the_nominal_plan_of_the_same_data_loses_its_clearance_inside_the_range():
    problem, _ = fig1_model(3, K_hat=k_hat_in_box())
    nominal = plan(with_planner(problem, uncertainty="nominal"))
    assert nominal.certified
    lo, hi = estimate(problem).uncertainty.scale_range
    # the nominal shortest path rides its clearance at s = 1, so some scale of the range eats into it
    assert dense_true_clearance(nominal, problem, np.geomspace(lo, hi, 41)) < problem.planner.obstacle_clearance - 1e-4


def test_the_image_margin_is_widened_mid_path_only():
    problem, _ = fig1_model(3, K_hat=k_hat_in_small_box(), calibration=SMALL_CALIBRATION)
    robust = plan(problem)
    assert robust.certified, robust.reason
    w = robust.estimation["uncertainty"]["image_px"]
    assert w > 1.0
    a = np.linspace(0.0, 1.0, 2001)
    p = robust.image_points(a)  # (N, n, 2)
    (u0, u1), (v0, v1) = problem.screen
    border = np.minimum.reduce([p[..., 0] - u0, u1 - p[..., 0], p[..., 1] - v0, v1 - p[..., 1]])
    left = border - (4 * w * a * (1 - a))[:, None]
    assert left.min() >= problem.planner.margin_px - 1e-6
    assert robust.margins["min_image_margin_px"] == pytest.approx(left.min(), abs=0.05)


def test_bernstein_form_in_s_is_the_quadratic_it_replaces():
    problem, _ = fig1_model(3, K_hat=k_hat_in_box())
    problem = with_planner(problem, camera_points=((0.03, 0.0, 0.0), (0.0, -0.03, 0.01)))
    est = estimate(problem)
    lo, hi = est.uncertainty.scale_range
    line = plan(with_planner(problem, translation_degree=1, uncertainty="nominal"))
    traj = TrajectoryData(line.translation, np.zeros((line.translation.size, 0)), line.rotation)
    family = exact_obstacle_family(problem, est, traj)
    rows = len(family) // 3
    a = np.linspace(0.0, 1.0, 11)
    b = evaluate(family.offset.T, a)  # (11, 3 rows)
    for s in np.linspace(lo, hi, 7):
        lam = (s - lo) / (hi - lo)
        direct = exact_obstacle_family(scaled_problem(with_planner(problem, uncertainty="nominal"), s), est, traj)
        expected = evaluate(direct.offset.T, a)
        combined = ((1 - lam) ** 2 * b[:, :rows] + 2 * lam * (1 - lam) * b[:, rows:2 * rows]
                    + lam ** 2 * b[:, 2 * rows:])
        np.testing.assert_allclose(combined, expected, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("entry, message", [
    ({"focal_rel": -0.1}, "calibration_uncertainty.focal_rel"),
    ({"focal_rel": 0.9}, "calibration_uncertainty.focal_rel"),
    ({"principal": 3}, "unknown key 'calibration_uncertainty.principal' \\(did you mean 'principal_px'"),
    ({"principal_px": "5"}, "not a string"),
])
def test_bad_calibration_uncertainty_gets_one_line(entry, message):
    d = fig1_scene().to_problem() | {"calibration_uncertainty": entry}
    with pytest.raises(VsplanError, match=message):
        problem_from_dict(d)


def test_unknown_uncertainty_choice_gets_one_line():
    d = fig1_scene().to_problem()
    d["planner"] = dict(d.get("planner", {}), uncertainty="maybe")
    with pytest.raises(VsplanError, match="unknown choice 'maybe' in 'planner.uncertainty'"):
        problem_from_dict(d)


def test_verify_recomputes_the_uncertainty_from_the_file(tmp_path):
    problem, _ = fig1_model(3, K_hat=k_hat_in_small_box(), calibration=SMALL_CALIBRATION)
    result = plan(problem)
    assert any(c["kind"] == "obstacle_path" for c in result.checks)
    result.save(tmp_path / "plan.json")
    audit = audit_plan_file(tmp_path / "plan.json")
    assert audit.holds, audit.reasons()
    recomputed = recomputed_uncertainty(audit.plan, problem)
    np.testing.assert_allclose(recomputed.scale_range, result.estimation["uncertainty"]["scale_range"], rtol=1e-6)
    assert recomputed.image_px == pytest.approx(result.estimation["uncertainty"]["image_px"], rel=1e-6)


@pytest.mark.parametrize("seed", range(8))
def test_the_path_allowance_bounds_the_tracked_path(seed):
    problem, scene = fig1_model(seed, calibration=None)
    result = plan(with_planner(problem, occlusion=False))  # the camera alone: certified on every seed
    assert result.certified
    allowance = result.estimation["uncertainty"]["path_allowance"]
    deviation = tracked_path_deviation(result, problem, scene)
    assert 0.0 < deviation <= allowance
    assert "the real run keeps its margins" in result.reason
    assert tracked_clearance(result, problem, scene) >= problem.planner.obstacle_clearance


def test_robust_path_certifies_the_clearance_plus_the_allowance(tmp_path):
    problem, _ = fig1_model(3, calibration=None)
    result = plan(with_planner(problem, uncertainty="robust_path"))
    assert result.certified, result.reason
    allowance = result.estimation["uncertainty"]["path_allowance"]
    assert allowance > 0.005
    lo, hi = result.estimation["uncertainty"]["scale_range"]
    clearance = problem.planner.obstacle_clearance
    assert dense_true_clearance(result, problem, np.geomspace(lo, hi, 21)) >= clearance + allowance - 1e-7
    assert "includes a path allowance" in result.reason
    result.save(tmp_path / "plan.json")
    audit = audit_plan_file(tmp_path / "plan.json")
    assert audit.holds, audit.reasons()


def test_robust_path_refuses_when_the_allowance_cannot_be_kept():
    problem, _ = fig1_model(3, K_hat=k_hat_in_box())  # the calibration box makes it about 10 cm
    result = plan(with_planner(problem, uncertainty="robust_path"))
    assert result.status == "infeasible"
    assert "path allowance" in result.reason
