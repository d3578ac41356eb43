"""What the arm's camera will see along a plan, checked densely before anything moves.

The rendered loop measures a dot only when the camera sees it within about 71 degrees of its face
normal (the detector rejects thinner ellipses; measured on the Fig. 2 arm runs: dots seen at
72-74 deg were lost for several frames, at 71 deg kept), and only when no obstacle (rendered
too) lies on its sight line. sight_failure checks both on the camera path X_WC(a) of the
whole-arm check (arm_check.corrected_path), in W and meters:

* viewing angle: angle(n_i, c(a) - p_i) <= max_view_deg for every point with a normal (or its
  angle at the start or the goal plus ENDPOINT_TOLERANCE_DEG, where it was measured);
* occlusion: the segment from c(a) to p_i keeps out of every sphere (distance of the center to
  the segment above the radius).

The planner certifies these on its estimated geometry where it is asked to (issue 9); this check
uses the true scene, so a plan whose real path loses a dot is refused (and replanned) instead of
executed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsplan.sight_lines import segment_distances
from vsplan.viewing import angle_deg

#: Largest viewing angle the rendered loop's dot detector measures reliably, degrees.
MAX_VIEW_DEG = 71.0
#: A point seen at the start or the goal beyond MAX_VIEW_DEG was measured there (the views were
#: taught): its limit is its larger end angle plus this, degrees.
ENDPOINT_TOLERANCE_DEG = 1.0


@dataclass(frozen=True)
class SightTargets:
    """The object points the camera must keep seeing.

    Attributes:
        points_W: (n, 3) object points, W, meters.
        normals_W: (n, 3) unit surface normals (toward the camera's side), NaN rows for points
            that can be seen from any side.
        max_view_deg: largest accepted angle between a normal and the sight line, degrees.
    """

    points_W: np.ndarray
    normals_W: np.ndarray
    max_view_deg: float = MAX_VIEW_DEG


def dice_normals_W(dice, n_discs: int, disc_normal_W) -> np.ndarray:
    """(n, 3) surface normals of the scenario's points in W: every die's dots, then the discs.

    Args:
        dice: the scenario's dice (examples.Die), in the order of its points.
        n_discs: number of explicit points (discs) after the dice's dots.
        disc_normal_W: (3,) normal of the discs (scenario key `target.normal`).
    """
    rows = []
    for die in dice:
        normal = die.pose().rotation().multiply(np.asarray(die.face_normal_D, float))
        rows += [normal] * len(die.dot_centers_W())
    disc = np.asarray(disc_normal_W, float)
    rows += [disc / np.linalg.norm(disc)] * n_discs
    return np.array(rows).reshape(-1, 3)


def view_angles_deg(centers_W: np.ndarray, points_W: np.ndarray, normals_W: np.ndarray) -> np.ndarray:
    """(N, n) angles between each normal and the line from its point to each camera center,
    degrees (NaN for points without a normal)."""
    return angle_deg(np.asarray(centers_W, float)[:, None] - np.asarray(points_W, float)[None],
                     np.asarray(normals_W, float))


def sight_clearance(centers_W: np.ndarray, points_W: np.ndarray, center: np.ndarray,
                    radius: float) -> np.ndarray:
    """(N, n) distance of a sphere to each segment camera center -> point, minus its radius,
    meters (negative: the sphere hides the point)."""
    return segment_distances(center, np.asarray(centers_W, float)[:, None],
                             np.asarray(points_W, float)[None]) - radius


def sight_failure(centers_W: np.ndarray, abscissae: np.ndarray, targets: SightTargets,
                  obstacles_W) -> dict | None:
    """The worst sight problem along the path, or None when every point stays measurable.

    Args:
        centers_W: (N, 3) camera centers, W, meters.
        abscissae: (N,) their abscissae a.
        targets: the points, normals and angle limit.
        obstacles_W: sphere obstacles (center, radius), W, meters.

    Returns:
        {"failure": "occluded" or "viewing", "reason", "point", "abscissa", "obstacle",
        "amount"} (amount in meters or degrees); occlusion is reported first.
    """
    a = np.asarray(abscissae, float)
    for i, sphere in enumerate(obstacles_W):
        gap = sight_clearance(centers_W, targets.points_W, sphere.center, sphere.radius)
        if gap.min() < 0.0:
            k, j = np.unravel_index(np.argmin(gap), gap.shape)
            return {"failure": "occluded", "point": int(j), "abscissa": float(a[k]), "obstacle": i,
                    "amount": float(-gap[k, j]),
                    "reason": f"obstacle {i} hides point {j} at a = {a[k]:.2f} (its sight line "
                              f"passes {-1e3 * gap[k, j]:.1f} mm inside)"}
    if np.isnan(targets.normals_W).all():
        return None
    angle = np.nan_to_num(view_angles_deg(centers_W, targets.points_W, targets.normals_W), nan=-1.0)
    limit = np.maximum(targets.max_view_deg, angle[[0, -1]].max(axis=0) + ENDPOINT_TOLERANCE_DEG)
    excess = angle - limit
    k, j = np.unravel_index(np.argmax(excess), excess.shape)
    if excess[k, j] <= 0.0:
        return None
    return {"failure": "viewing", "point": int(j), "abscissa": float(a[k]), "obstacle": None,
            "amount": float(excess[k, j]),
            "reason": f"point {j} is seen {angle[k, j]:.1f} deg from its surface normal at "
                      f"a = {a[k]:.2f} (the detector measures up to {limit[j]:.1f} deg)"}


def sight_targets(r) -> SightTargets:
    """The points of a resolved scenario (sim.scenario.ResolvedScenario) and their surface
    normals (dice faces, discs; none for a shipped scene's points), W."""
    normal = r.spec.target.normal if r.spec.target else (0.0, 0.0, 1.0)
    normals = dice_normals_W(r.dice, len(r.discs_W), normal)
    return SightTargets(r.points_W, normals if normals.shape == r.points_W.shape
                        else np.full(r.points_W.shape, np.nan))
