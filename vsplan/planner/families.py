"""The constraint families of a trajectory family: visibility, depth and workspace (§3.2), and
the exact obstacle distances of a trajectory without free coefficients."""

from __future__ import annotations

import numpy as np

from vsplan.certificates import normalize
from vsplan.constraints import (PolynomialFamily, TrajectoryData, concatenated, depth_polynomials,
                                fixed_obstacle_polynomials, visibility_polynomials,
                                workspace_polynomials)
from vsplan.estimation import Estimate
from vsplan.planner.occlusion import SightLines, fixed_sight_line_family, occlusion_families
from vsplan.planner.state import BACKOFF_PX, BACKOFF_UNITS
from vsplan.problem import Problem
from vsplan.robust import certified_scales, image_widening_px, scaled_problem, widening_profile
from vsplan.viewing import viewing_polynomials


def constraint_families(p: Problem, est: Estimate, traj: TrajectoryData) -> list[PolynomialFamily]:
    """Visibility, depth, workspace and viewing-angle families of a trajectory family,
    unnormalized (some may be empty); the workspace at each certified scale (vsplan.robust; the
    viewing angles do not depend on the scale)."""
    return image_families(p, est, traj) + [
        labeled(workspace_polynomials(traj, list(q.workspace), BACKOFF_UNITS), s, n)
        for s, q, n in scaled_problems(p, est)] + [viewing_polynomials(traj, p, est.points_D, BACKOFF_UNITS)]


def scaled_problems(p: Problem, est: Estimate) -> list[tuple[float, Problem, int]]:
    """(s, the problem scaled by s, number of scales) for every scale the certificate holds at
    (vsplan.robust.certified_scales)."""
    scales = certified_scales(p, est.uncertainty)
    return [(s, scaled_problem(p, s), len(scales)) for s in scales]


def labeled(family: PolynomialFamily, s: float, count: int) -> PolynomialFamily:
    """The family with its scale in every label when more than one scale is certified."""
    if count == 1:
        return family
    return PolynomialFamily(family.offset, family.gain, [f"{label} at scale {s:.4g}" for label in family.labels],
                            family.kind)


def image_families(p: Problem, est: Estimate, traj: TrajectoryData) -> list[PolynomialFamily]:
    """Visibility (widened mid-path by the estimate's image bound) and depth (at the largest
    certified scale, where z >= s d_min is hardest) families (eq. 28-32), unnormalized: the ones
    that depend on the rotation r(a)."""
    o = p.planner
    widening_px = image_widening_px(p, est.uncertainty)
    deepest = scaled_problem(p, max(certified_scales(p, est.uncertainty))).planner.min_depth
    return [
        visibility_polynomials(traj, p.intrinsics, est.points_D, p.points_initial,
                               p.points_desired, p.screen, o.margin_px + BACKOFF_PX,
                               widening_profile(widening_px) if widening_px > 0 else None),
        depth_polynomials(traj, p.intrinsics, est.points_D, deepest + BACKOFF_UNITS),
    ]


def exact_obstacle_family(p: Problem, est: Estimate, traj: TrajectoryData) -> PolynomialFamily:
    """||P(a) - c||^2 - rho^2 of the camera center and the planner's camera points for every
    obstacle (rho = radius + clearance + backoff), unnormalized; traj without free coefficients
    in the translation (`constraints.fixed_obstacle_polynomials`).

    With a scale range [lo, hi] (vsplan.robust) the requirement f(s; a) >= 0 for the problem
    scaled by s is quadratic in s: f(s) = A + 2 B s + C s^2 (A = f(0), the distance of t alone).
    Its three Bernstein coefficients on [lo, hi], f(lo), A + B (lo + hi) + C lo hi and f(hi),
    are certified instead: non-negative, they keep f >= 0 for every s between.
    """
    def at_scale(s):
        q = scaled_problem(p, s)
        return fixed_obstacle_polynomials(traj, list(q.obstacles), q.planner.obstacle_clearance + BACKOFF_UNITS,
                                          np.reshape(q.planner.camera_points, (-1, 3)))

    scales = certified_scales(p, est.uncertainty)
    if len(scales) == 1:
        return at_scale(scales[0])
    lo, hi = scales
    A, f_lo, f_hi = at_scale(0.0), at_scale(lo), at_scale(hi)
    weights = (1.0 - hi / (2 * lo) - lo / (2 * hi), hi / (2 * lo), lo / (2 * hi))
    mixed = [sum(w * getattr(f, key) for w, f in zip(weights, (A, f_lo, f_hi))) for key in ("offset", "gain")]
    between = PolynomialFamily(*mixed, [f"{label} between scales {lo:.4g} and {hi:.4g}" for label in f_lo.labels],
                               "obstacle")
    return concatenated([labeled(f_lo, lo, 2), between, labeled(f_hi, hi, 2)])


def fixed_trajectory_families(p: Problem, est: Estimate, traj: TrajectoryData) -> list[PolynomialFamily]:
    """Every constraint of a trajectory without free coefficients, normalized and non-empty:
    visibility, depth, workspace, the obstacles' exact distance polynomials and (planner.occlusion)
    the sight lines' exact ones at every certified scale (no separating planes are needed when
    nothing can move)."""
    families = constraint_families(p, est, traj) + [exact_obstacle_family(p, est, traj)] + [
        labeled(fixed_sight_line_family(q, est.points_D, traj), s, n) for s, q, n in scaled_problems(p, est)]
    return [normalize(f) for f in families if len(f)]


def sight_line_families(p: Problem, est: Estimate, traj: TrajectoryData,
                        sight: SightLines | None) -> list[PolynomialFamily]:
    """The sight lines' half-spaces (`occlusion.occlusion_families`, normalized) at every
    certified scale: the same planes for the spheres as the estimate sees them at each end."""
    return [labeled(f, s, n) for s, q, n in scaled_problems(p, est) for f in occlusion_families(q, traj, est.points_D, sight)]
