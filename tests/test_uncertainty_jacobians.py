"""The analytic Jacobians of the estimate's error model (vsplan.estimation.uncertainty): the
residuals' Jacobians in the parameters and the intrinsics against central differences, and the
uncertainty they give against the forward differences it was computed with before."""

from dataclasses import replace

import numpy as np
import pytest

from vsplan.estimation import estimate
from vsplan.estimation.uncertainty import jacobian, linearize, summarize, view_residuals
from vsplan.examples import K_HAT_PAPER, fig1_scene
from vsplan.problem import problem_from_dict

CALIBRATION = {"focal_rel": 0.03, "principal_px": 6.0}


def problems():
    """Fig. 1 two-view (noise-free, and 1 px with the paper's K_hat), with the model, and with
    the model but point 4 not modeled; a skewed K_hat."""
    two_view = fig1_scene().to_problem(1.0, K_HAT_PAPER, 3)
    model = replace(fig1_scene(), model=True).to_problem(1.0, None, 5)
    partial = {**model, "model_points": [None if i == 4 else row for i, row in enumerate(model["model_points"])]}
    skewed = {**two_view, "intrinsics": (np.asarray(two_view["intrinsics"]) + [[0, 2.0, 0], [0, 0, 0], [0, 0, 0]]).tolist()}
    for d in (fig1_scene().to_problem(), two_view, model, partial, skewed):
        yield problem_from_dict({**d, "calibration_uncertainty": CALIBRATION})


def central(f, x0, h=1e-5):
    """Central differences of f at x0, steps h max(1, |x|)."""
    columns = []
    for j in range(x0.size):
        e = np.zeros_like(x0)
        e[j] = h * max(1.0, abs(x0[j]))
        columns.append((f(x0 + e) - f(x0 - e)) / (2 * e[j]))
    return np.column_stack(columns)


@pytest.mark.parametrize("index", range(5))
def test_residual_jacobians_match_central_differences(index):
    problem = list(problems())[index]
    est = estimate(problem)
    lin = linearize(problem, est.method, est.R_ini, est.t_ini, est.points_D)
    assert est.method == ("model" if index in (2, 3) else "essential")
    J = central(lambda th: view_residuals(problem, lin.geometry, th, lin.k0), lin.theta0)
    Jk = central(lambda k: view_residuals(problem, lin.geometry, lin.theta0, k), lin.k0)
    assert np.abs(lin.J - J).max() <= 1e-7 * np.abs(J).max()
    assert np.abs(lin.Jk - Jk).max() <= 1e-7 * np.abs(Jk).max()


@pytest.mark.parametrize("index", range(5))
def test_uncertainty_is_the_one_of_forward_differences(index):
    """The numbers of the plan's `estimation.uncertainty` stay those of the forward-difference
    Jacobians (relative step 1e-7) to 1e-6 relative."""
    problem = list(problems())[index]
    est = estimate(problem)
    lin = linearize(problem, est.method, est.R_ini, est.t_ini, est.points_D)
    J = jacobian(lambda th: view_residuals(problem, lin.geometry, th, lin.k0), lin.theta0)
    Jk = jacobian(lambda k: view_residuals(problem, lin.geometry, lin.theta0, k), lin.k0)
    N_inv = np.linalg.pinv(J.T @ J, rcond=1e-10, hermitian=True)
    differenced = replace(lin, J=J, Jk=Jk, cov=lin.sigma2 * N_inv, shift=-(N_inv @ (J.T @ Jk)) * lin.box)
    a, b = summarize(problem, lin, est.t_ini), summarize(problem, differenced, est.t_ini)
    assert a == est.uncertainty
    assert np.log(a.scale_range[1]) == pytest.approx(np.log(b.scale_range[1]), rel=1e-6)
    assert a.scale_range[1] > 1.001  # metric: a scale range to compare
    for key in ("rotation_deg", "direction_deg", "image_px"):
        assert getattr(a, key) == pytest.approx(getattr(b, key), rel=1e-6)


@pytest.mark.parametrize("index", range(5))
def test_quantity_jacobian_matches_central_differences(index):
    """d (rotation vector, direction of t_ini in the tangent basis, log scale) / d theta."""
    from vsplan.estimation.uncertainty import quantity_jacobian
    problem = list(problems())[index]
    est = estimate(problem)
    lin = linearize(problem, est.method, est.R_ini, est.t_ini, est.points_D)
    basis = np.linalg.svd(est.t_ini[None])[2][1:].T

    def quantities(theta):
        _, t, P = lin.geometry(theta)
        return np.concatenate([theta[lin.rotation], basis.T @ (t / np.linalg.norm(t)), [np.log(lin.scene_scale(P))]])

    G = central(quantities, lin.theta0)
    assert np.abs(quantity_jacobian(lin, est.t_ini) - G).max() <= 1e-6 * np.abs(G).max()
