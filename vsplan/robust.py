"""The estimate's uncertainty in the certificate: the problem at each end of the scale range.

Under a pure scale error s (estimated length / true length, vsplan.estimation.uncertainty) the
tracked image trajectory is the planned one, and the real camera follows t(a) / s relative to
the real target. A metric requirement on the real path, written in the estimate's coordinates,
is the same requirement with every given length multiplied by s:

- outside a sphere along the half-space n'(t(a) / s + R(a) o - c) >= rho  <=>
  n'(t(a) + R(a) (s o) - s c) >= s rho: center s c, radius s rho, camera points s o;
- a workspace half-space d'(t(a) / s - o) >= w  <=>  d'(t(a) - s o) >= s w;
- a depth z / s >= d_min  <=>  z >= s d_min.

Each is affine in s, so holding at both ends of [s_lo, s_hi] it holds for every s between
(`scaled_problem`). The image margin does not depend on s; it is widened mid-path by the
estimate's image bound w_px with the profile 4 a (1 - a) (zero at the measured end views).
What this covers and what it does not is stated in docs/method.md.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vsplan.estimation.uncertainty import Uncertainty
from vsplan.problem import Halfspace, Obstacle, Problem

#: planner.uncertainty values that carry the uncertainty into the certificate.
ROBUST_MODES = ("robust", "robust_path")
#: Scales at which the verification re-checks the metric margins, as fractions of the range
#: (the certificate needs only the ends; the inner ones are an independent dense check).
VERIFICATION_FRACTIONS = (0.0, 0.5, 1.0)
#: Scale ranges narrower than this (relative) are the estimate itself (noise-free data).
NEGLIGIBLE_RANGE = 1e-6
#: Image widenings below this are the estimate itself (noise-free data), pixels.
NEGLIGIBLE_PX = 1e-3


def scaled_problem(problem: Problem, s: float) -> Problem:
    """The problem's metric requirements as seen in the coordinates of an estimate whose lengths
    are s times the true ones: obstacle centers, radii and clearance, workspace origins and
    distances, camera points and min_depth multiplied by s (module docstring)."""
    if s == 1.0:
        return problem
    o = problem.planner
    planner = replace(o, obstacle_clearance=s * o.obstacle_clearance, min_depth=s * o.min_depth,
                      sight_line_clearance=None if o.sight_line_clearance is None else s * o.sight_line_clearance,
                      camera_points=tuple(tuple(s * c for c in q) for q in o.camera_points))
    return replace(problem, planner=planner,
                   obstacles=tuple(Obstacle(tuple(s * c for c in ob.center), s * ob.radius)
                                   for ob in problem.obstacles),
                   workspace=tuple(Halfspace(h.direction, tuple(s * c for c in h.origin), s * h.distance, h.at)
                                   for h in problem.workspace))


def certified_scales(problem: Problem, uncertainty: Uncertainty) -> tuple[float, ...]:
    """The scales the certificate must hold at: the ends of the scale range ("robust" with a
    range wider than NEGLIGIBLE_RANGE), else the estimate itself (1.0,)."""
    lo, hi = uncertainty.scale_range
    if problem.planner.uncertainty not in ROBUST_MODES or hi / lo - 1.0 < NEGLIGIBLE_RANGE:
        return (1.0,)
    return (lo, hi)


def verification_scales(problem: Problem, uncertainty: Uncertainty) -> tuple[float, ...]:
    """The scales the verification checks at: the ends and inner points of the range."""
    ends = certified_scales(problem, uncertainty)
    if len(ends) == 1:
        return ends
    return tuple(float(v) for v in np.exp(np.interp(VERIFICATION_FRACTIONS, [0, 1], np.log(ends))))


def image_widening_px(problem: Problem, uncertainty: Uncertainty) -> float:
    """The mid-path widening w_px of the image margin (0 unless "robust"; below NEGLIGIBLE_PX
    it is the round-off of noise-free data and taken as 0)."""
    w = uncertainty.image_px if problem.planner.uncertainty in ROBUST_MODES else 0.0
    return w if w >= NEGLIGIBLE_PX else 0.0


def with_allowance(problem: Problem, obstacles: float, workspace: float = 0.0, sight: float = 0.0,
                   depth: float = 0.0, viewing_deg: float = 0.0) -> Problem:
    """The problem with the camera's obstacle clearance widened by `obstacles`, the sight lines'
    by `sight`, every workspace half-space d'(t - o) >= w (||d|| = 1) moved inward by
    `workspace` (w + workspace), min_depth raised by `depth` (problem units) and every viewing
    limit lowered mid-path by `viewing_deg` (degrees, the profile 4 a (1 - a) of
    vsplan.viewing.viewing_polynomials, so that a limit set by a measured view can be lowered
    too): the margins a path deviation of that size needs (vsplan.planner.allowance)."""
    o = problem.planner
    if obstacles > 0.0 or sight > 0.0 or depth > 0.0:
        problem = replace(problem, planner=replace(o, obstacle_clearance=o.obstacle_clearance + obstacles,
                                                   sight_line_clearance=o.sight_clearance + sight,
                                                   min_depth=o.min_depth + depth))
    if workspace > 0.0:
        problem = replace(problem, workspace=tuple(
            replace(h, distance=h.distance + workspace)
            for h in problem.workspace))
    if viewing_deg > 0.0 and problem.viewing_angle is not None:
        view = problem.viewing_angle
        problem = replace(problem, viewing_angle=replace(view, lowering_deg=view.lowering_deg + viewing_deg))
    return problem


def widening_profile(widening_px: float) -> np.ndarray:
    """Power-basis coefficients of w_px 4 a (1 - a), pixels (zero at both measured views)."""
    return np.array([0.0, 4.0 * widening_px, -4.0 * widening_px])
