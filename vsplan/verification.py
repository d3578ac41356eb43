"""Independent verification of an extracted trajectory, without the SDP.

Every constraint of the problem is re-evaluated in floating point from the trajectory's
coefficients and its exact minimum on [0, 1] is found from the roots of the derivative and the
end points (`polynomials.minima`, `polynomials.rational_minima`). A plan is "certified" only
when every minimum meets its requirement.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from vsplan.constraints import (TrajectoryData, camera_frame_polynomials, halfspace_polynomial,
                                image_corrections, image_numerators, squared_distance_polynomials,
                                squared_norm_polynomial)
from vsplan.estimation.uncertainty import Uncertainty
from vsplan.polynomials import difference, evaluate, minima, product, rational_minima
from vsplan.problem import Problem
from vsplan.robust import (image_widening_px, scaled_problem, verification_scales, widening_profile,
                           with_allowance)
from vsplan.sight_lines import worst_sight_line
from vsplan.viewing import viewing_checks


@dataclass
class Check:
    """One verified requirement: the smallest value found and the value required.

    Attributes:
        name: human-readable name ("visibility of point 3 (u - 0)"), for people only.
        kind: "visibility", "depth", "workspace", "obstacle", "occlusion" (the sight lines to
            the points), "viewing" or "rotation" (gamma >= 2 only); in the robust modes also the
            real run's margins with the path deviation, "obstacle_path", "occlusion_path" and
            "workspace_path" (vsplan.path_checks, sampled, not exact).
        value: the exact minimum on [0, 1] (pixels for visibility, degrees for viewing: the
            margin max_deg - angle, vsplan.viewing; problem units otherwise).
        at: the abscissa a where it is attained.
        required: the smallest acceptable value.
        index: what the check is about, by kind: the object point (visibility, depth, viewing), the
            obstacle (obstacle, for the camera center and for every camera point; occlusion, for
            the worst sight line to it), the
            workspace half-space (workspace); None when nothing is indexed.
    """

    name: str
    kind: str
    value: float
    at: float
    required: float
    index: int | None = None

    @property
    def passed(self) -> bool:
        return self.value >= self.required - 1e-9 * max(1.0, abs(self.required))

    def at_scale(self, s: float, named: bool) -> "Check":
        """This check of a problem scaled by s (vsplan.robust.scaled_problem) in true units:
        value and requirement divided by s, the scale named when `named`."""
        if s == 1.0 and not named:
            return self
        return Check(f"{self.name} at scale {s:.4g}" if named else self.name, self.kind,
                     self.value / s, self.at, self.required / s, self.index)

    def describe(self) -> str:
        return f"{self.name}: {self.value:.6g} at a = {self.at:.3f} (required >= {self.required:g})"

    def to_dict(self) -> dict:
        """The plan file's `checks` entry (docs/formats.md): name, kind, min, at, required,
        passed, index."""
        return {"name": self.name, "kind": self.kind, "min": self.value, "at": self.at,
                "required": self.required, "passed": self.passed, "index": self.index}


@dataclass
class Verification:
    """All checks of a trajectory, and the summary margins reported in the plan file."""

    checks: list[Check] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def failures(self) -> list[Check]:
        return [c for c in self.checks if not c.passed]

    def worst(self, kind: str) -> Check | None:
        of_kind = [c for c in self.checks if c.kind == kind]
        return min(of_kind, key=lambda c: c.value - c.required) if of_kind else None

    def margins(self) -> dict:
        """Smallest margin of each kind, in the units of that kind (pixels or problem units)."""
        out = {}
        for kind, key in (("visibility", "min_image_margin_px"), ("depth", "min_depth"),
                          ("workspace", "min_workspace_slack"), ("obstacle", "min_obstacle_clearance"),
                          ("occlusion", "min_sight_line_clearance"), ("viewing", "min_viewing_margin_deg"),
                          ("obstacle_path", "min_path_obstacle_clearance"),
                          ("occlusion_path", "min_path_sight_line_clearance"),
                          ("workspace_path", "min_path_workspace_slack"), ("depth_path", "min_path_depth"),
                          ("viewing_path", "min_path_viewing_margin_deg")):
            worst = self.worst(kind)
            if worst is not None:
                out[key] = worst.value
                out[key + "_at"] = worst.at
                out[key + "_constraint"] = worst.name
        return out


def verify(problem: Problem, points_D: np.ndarray, translation: np.ndarray,
           rotation: np.ndarray, uncertainty: Uncertainty | None = None,
           allowance: float = 0.0) -> Verification:
    """Check visibility, depth, workspace, obstacles, (planner.occlusion) the sight lines to the
    points and the viewing angles of a trajectory for every a in [0, 1].

    With an uncertainty and `planner.uncertainty: robust` the metric checks (depth, workspace,
    obstacles) are repeated at scales across the scale range (vsplan.robust) and each keeps its
    worst value, in true units; the image margins are what is left after the mid-path widening.

    Args:
        problem: the validated problem (K_hat, screen, views, workspace, obstacles, margins).
        points_D: (n, 3) estimated object points in F_des.
        translation: (delta + 1, 3) coefficients of t(a).
        rotation: (gamma + 1, 4) coefficients of r(a).
        uncertainty: the estimate's uncertainty (None: the estimate is taken as exact).
        allowance: path allowance added to the obstacle clearance (`planner.uncertainty:
            robust_path`, vsplan.path_deviation), problem units.
    """
    uncertainty = uncertainty or Uncertainty()
    traj = TrajectoryData(np.asarray(translation, float), np.zeros((translation.size, 0)),
                          np.asarray(rotation, float))
    scales = verification_scales(problem, uncertainty)
    depth = _depth_checks(traj, problem, points_D)
    widened = with_allowance(problem, allowance)
    per_scale = [[c.at_scale(s, len(scales) > 1)
                  for c in _metric_checks(traj, scaled_problem(widened, s), depth, s, points_D)]
                 for s in scales]
    metric = [min(group, key=lambda c: c.value - c.required) for group in zip(*per_scale)]
    checks = [c for c in metric if c.kind == "depth"]
    if all(c.value > 0 for c in depth):
        checks += _visibility_checks(traj, problem, points_D, image_widening_px(problem, uncertainty))
    checks += [c for c in metric if c.kind != "depth"]
    checks += viewing_checks(traj, problem, points_D)
    return Verification(checks + _rotation_checks(traj))


def _metric_checks(traj, problem, depth: list[Check], s: float, points) -> list[Check]:
    """The checks whose requirements are lengths, for the problem scaled by s
    (vsplan.robust.scaled_problem): the depth checks of the unscaled problem (the depths do not
    depend on s, their requirement is s d_min), the workspace, the obstacles and (planner.occlusion)
    the sight lines."""
    return ([replace(c, required=s * c.required) for c in depth] + _workspace_checks(traj, problem)
            + _obstacle_checks(traj, problem, problem.planner.obstacle_clearance)
            + (_occlusion_checks(traj, problem, points) if problem.planner.occlusion else []))


#: Smallest ||r(a)||^2 accepted for a freed rotation, relative to the end points' (R(a) of eq. 17
#: needs r(a) != 0; with gamma = 1 and xi_ini . xi_des >= 0 it cannot vanish).
MIN_ROTATION_NORM2 = 1e-3


def _rotation_checks(traj) -> list[Check]:
    """For gamma >= 2: the smallest ||r(a)||^2 over [0, 1] divided by the larger end value."""
    if traj.rotation.shape[0] <= 2:
        return []
    norm2 = squared_norm_polynomial(traj.rotation)
    value, at = minima(norm2 / max(norm2[0], norm2.sum()))
    return [Check("rotation norm ||r(a)||^2 (relative)", "rotation", float(value), float(at),
                  MIN_ROTATION_NORM2)]


def _depth_checks(traj, problem, points) -> list[Check]:
    """Depth f_i3 / ||r||^2 of every point along the optical axis, problem units."""
    f, _ = camera_frame_polynomials(traj, problem.intrinsics, points)
    r_norm2 = squared_norm_polynomial(traj.rotation)
    values, at = rational_minima(f[:, :, 2], r_norm2[None], axis=1)
    return [Check(f"depth of point {i}", "depth", float(values[i]), float(at[i]),
                  problem.planner.min_depth, i) for i in range(len(points))]


def _visibility_checks(traj, problem, points, widening_px: float = 0.0) -> list[Check]:
    """Distance of each corrected image point (eq. 28) to each screen border, less the mid-path
    widening (vsplan.robust.widening_profile), pixels."""
    f, _ = camera_frame_polynomials(traj, problem.intrinsics, points)
    g = image_numerators(f, image_corrections(f, problem.points_initial, problem.points_desired))
    f3 = np.pad(f[:, :, 2], ((0, 0), (0, 1)))
    lo, hi = problem.screen[:, 0], problem.screen[:, 1]
    # [point, axis, side]: the distance to the lower and to the upper border, times f3
    numerators = np.stack([g - lo * f3[:, :, None], hi * f3[:, :, None] - g], axis=-1)
    if widening_px > 0:
        widened = product(widening_profile(widening_px)[None], f[:, :, 2], axis=1)[:, :, None, None]
        numerators = difference(numerators, widened, axis=1)
    values, at = rational_minima(numerators, f3[:, :, None, None], axis=1)
    return [Check(f"visibility of point {i} ({axis} - {lo[j]:g})" if k == 0 else
                  f"visibility of point {i} ({hi[j]:g} - {axis})", "visibility", float(values[i, j, k]),
                  float(at[i, j, k]), problem.planner.margin_px, i)
            for i in range(len(points)) for j, axis in enumerate("uv") for k in range(2)]


def _workspace_checks(traj, problem) -> list[Check]:
    """Slack d'(t(a) - o) - w of each workspace half-space (eq. 31), problem units."""
    out = []
    for k, h in enumerate(problem.workspace):
        slack, _ = halfspace_polynomial(traj, h.direction, h.origin, h.distance)
        if h.at is None:
            value, at = minima(slack)
        else:
            value, at = evaluate(slack, h.at), h.at
        out.append(Check(f"workspace {k}" + ("" if h.at is None else f" at a = {h.at:g}"),
                         "workspace", float(value), float(at), 0.0, k))
    return out


def _obstacle_checks(traj, problem, clearance: float) -> list[Check]:
    """Clearance ||P(a) - c|| - rho of the camera center and of every camera point (problem units).

    For a camera point P = t + E(r) o / ||r||^2 the squared distance is the rational function
    ||t ||r||^2 + E(r) o - c ||r||^2||^2 / ||r||^4, minimized exactly like the image margins.
    """
    out = []
    points = np.reshape(problem.planner.camera_points, (-1, 3))
    r_norm2 = squared_norm_polynomial(traj.rotation)
    for k, ob in enumerate(problem.obstacles):
        center, numerators = squared_distance_polynomials(traj, ob.center, points)
        value, at = minima(center)
        out.append(Check(f"obstacle {k}", "obstacle", float(np.sqrt(max(value, 0.0))) - ob.radius,
                         float(at), clearance, k))
        if len(points) == 0:
            continue
        values, at = rational_minima(numerators, product(r_norm2, r_norm2)[None], axis=1)
        out += [Check(f"obstacle {k} (camera point {j})", "obstacle",
                      float(np.sqrt(max(v, 0.0))) - ob.radius, float(a), clearance, k)
                for j, (v, a) in enumerate(zip(values, at))]
    return out


def _occlusion_checks(traj, problem, points) -> list[Check]:
    """Clearance from each sphere of the worst sight line [t(a), q_i] over a in [0, 1], exact
    (`sight_lines.sight_line_minimum`), problem units."""
    out = []
    for k, ob in enumerate(problem.obstacles):
        i, distance, at = worst_sight_line(traj.C0, points, np.asarray(ob.center, float))
        out.append(Check(f"sight line to point {i} clear of obstacle {k}", "occlusion",
                         distance - ob.radius, at, problem.planner.sight_clearance, k))
    return out
