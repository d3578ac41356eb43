"""The constraint families of a trajectory family: visibility, depth and workspace (§3.2), and
the exact obstacle distances of a trajectory without free coefficients."""

from __future__ import annotations

import numpy as np

from vsplan.certificates import normalize
from vsplan.constraints import (PolynomialFamily, TrajectoryData, depth_polynomials,
                                fixed_obstacle_polynomials, visibility_polynomials,
                                workspace_polynomials)
from vsplan.estimation import Estimate
from vsplan.planner.occlusion import fixed_sight_line_family
from vsplan.planner.state import BACKOFF_PX, BACKOFF_UNITS
from vsplan.problem import Problem


def constraint_families(p: Problem, est: Estimate, traj: TrajectoryData) -> list[PolynomialFamily]:
    """Visibility, depth and workspace families of a trajectory family, unnormalized (some may
    be empty)."""
    return image_families(p, est, traj) + [workspace_polynomials(traj, list(p.workspace), BACKOFF_UNITS)]


def image_families(p: Problem, est: Estimate, traj: TrajectoryData) -> list[PolynomialFamily]:
    """Visibility and depth families (eq. 28-32), unnormalized: the ones that depend on the
    rotation r(a)."""
    o = p.planner
    return [
        visibility_polynomials(traj, p.intrinsics, est.points_D, p.points_initial,
                               p.points_desired, p.screen, o.margin_px + BACKOFF_PX),
        depth_polynomials(traj, p.intrinsics, est.points_D, o.min_depth + BACKOFF_UNITS),
    ]


def exact_obstacle_family(p: Problem, traj: TrajectoryData) -> PolynomialFamily:
    """||P(a) - c||^2 - rho^2 of the camera center and the planner's camera points for every
    obstacle (rho = radius + clearance + backoff), unnormalized; traj without free coefficients
    in the translation (`constraints.fixed_obstacle_polynomials`)."""
    o = p.planner
    return fixed_obstacle_polynomials(traj, list(p.obstacles), o.obstacle_clearance + BACKOFF_UNITS,
                                      np.reshape(o.camera_points, (-1, 3)))


def fixed_trajectory_families(p: Problem, est: Estimate, traj: TrajectoryData) -> list[PolynomialFamily]:
    """Every constraint of a trajectory without free coefficients, normalized and non-empty:
    visibility, depth, workspace, the obstacles' exact distance polynomials and (planner.occlusion)
    the sight lines' exact ones (no separating planes are needed when nothing can move)."""
    families = constraint_families(p, est, traj) + [exact_obstacle_family(p, traj),
                                                    fixed_sight_line_family(p, est.points_D, traj)]
    return [normalize(f) for f in families if len(f)]
