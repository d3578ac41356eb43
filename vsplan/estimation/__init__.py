"""Relative pose and object points from two views and K_hat (paper §3.3).

`estimate` chooses the estimator: with the problem's `model_points` (the paper's CAD model), the
pose of each view by PnP (model_based); otherwise from the two views alone (two_view), every
pose hypothesis refined and compared at the measurement noise (hypotheses, ambiguity).
"""

from __future__ import annotations

from vsplan.errors import VsplanError
from vsplan.estimation.model_based import estimate_with_model
from vsplan.estimation.result import (AMBIGUOUS_POSE, POOR_FIT, POOR_FIT_PX, SCALE_UNUSED,
                                      ZERO_PARALLAX, Estimate)
from vsplan.estimation.two_view import MIN_POINTS, estimate_two_view, normalized_coordinates
from vsplan.problem import Problem

__all__ = ["AMBIGUOUS_POSE", "MIN_POINTS", "POOR_FIT", "POOR_FIT_PX", "SCALE_UNUSED",
           "ZERO_PARALLAX", "Estimate", "estimate", "normalized_coordinates"]


def estimate(problem: Problem) -> Estimate:
    """Estimate R_ini, t_ini and the object points in F_des (model-based when the problem has
    `model_points` and the estimator is "auto" or "model", else from the two views).

    Raises:
        VsplanError: too few points, collinear points, no consistent pose, or "model" requested
            without model points.
    """
    choice = problem.planner.estimator
    if choice == "model" and problem.model_points is None:
        raise VsplanError("'planner.estimator' is 'model' but the problem has no 'model_points'")
    if problem.model_points is not None and choice in ("auto", "model"):
        return estimate_with_model(problem)
    return estimate_two_view(problem)
