"""The constraint families of a trajectory family: visibility, depth and workspace (§3.2)."""

from __future__ import annotations

from vsplan.constraints import (PolynomialFamily, TrajectoryData, depth_polynomials,
                                visibility_polynomials, workspace_polynomials)
from vsplan.estimation import Estimate
from vsplan.planner.state import BACKOFF_PX, BACKOFF_UNITS
from vsplan.problem import Problem


def constraint_families(p: Problem, est: Estimate, traj: TrajectoryData) -> list[PolynomialFamily]:
    """Visibility, depth and workspace families of a trajectory family, unnormalized (some may
    be empty)."""
    o = p.planner
    return [
        visibility_polynomials(traj, p.intrinsics, est.points_D, p.points_initial,
                               p.points_desired, p.screen, o.margin_px + BACKOFF_PX),
        depth_polynomials(traj, p.intrinsics, est.points_D, o.min_depth + BACKOFF_UNITS),
        workspace_polynomials(traj, list(p.workspace), BACKOFF_UNITS),
    ]
