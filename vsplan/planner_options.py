"""Planner options: the `planner` mapping of a problem file (docs/formats.md), its defaults (every
planner default lives here) and its validation with one-line errors naming the dotted key."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from vsplan.errors import VsplanError
from vsplan.fileformat import boolean, check_keys, excerpt, integer, mapping, number, numbers, string

SOLVERS = ("clarabel", "scs", "csdp", "mosek")
OBJECTIVES = ("shortest", "feasibility")
ESTIMATORS = ("auto", "essential", "homography", "model")
#: What the planner does when the data fit more than one distinct pose (docs/method.md).
ON_AMBIGUITY = ("refuse", "best")
#: How the estimate's uncertainty enters the certificate (docs/method.md, vsplan.robust).
UNCERTAINTY = ("robust", "robust_path", "nominal")
#: Highest translation degree accepted (power-basis conditioning on [0, 1] degrades beyond).
MAX_TRANSLATION_DEGREE = 12
#: Highest rotation degree accepted (gamma of eq. 23; E(r(a)) has degree 2 gamma).
MAX_ROTATION_DEGREE = 6
#: Highest number of separating-plane refinements accepted (each is one convex program).
MAX_ITERATIONS = 100


@dataclass(frozen=True)
class PlannerOptions:
    """Planner settings; every key has a default.

    Attributes:
        translation_degree: delta, degree of t(a) (eq. 16), >= 1.
        rotation_degree: gamma, degree of r(a) (eq. 23): 1 (the straight line in Euler
            parameters, eq. 26), 2..MAX_ROTATION_DEGREE (the rotation freed, certified sequential
            convex programs), or "auto" (gamma = 1 first, the rotation freed to 2, then 3, only
            when gamma = 1 is not certified).
        margin_px: required distance of every image point to the screen border, pixels.
        min_depth: required depth of every point along the optical axis, problem units.
        objective: "shortest" (minimize int ||t'(a)||^2 da) or "feasibility" (as in the paper).
        solver: "clarabel", "scs", "csdp" or "mosek" (licensed only).
        obstacle_clearance: extra distance kept from every sphere surface, problem units (1 cm
            in meters; 1 % of ||t_ini|| in the normalized unit).
        sight_line_clearance: distance kept between every sight line and every sphere surface
            (planner.occlusion), problem units; None: obstacle_clearance.
        max_iterations: separating-plane refinements for obstacles (sequential convex steps).
        estimator: "auto" (PnP on the model points when the problem has them, else the
            essential matrix or homography, chosen from the data), "essential", "homography" or
            "model".
        on_ambiguity: "refuse" (an ambiguous estimate ends the plan as "ambiguous") or "best"
            (plan for the best-fitting pose anyway; the reason and warnings say so).
        homography_threshold_px: auto chooses the homography when it explains every point to
            within this RMS transfer error, pixels.
        camera_points: points rigidly attached to the camera (camera frame C, problem units),
            e.g. the corners of its housing, that must stay out of the obstacles too.
        time_limit_s: wall-time limit of every solve, seconds (the solver's own option; CSDP
            has none); a solve stopped by it ends the plan as an error.
        occlusion: keep the sight line from the camera center to every target point clear of
            every sphere (with obstacle_clearance) for every a: certified and verified
            (docs/method.md); false checks the camera (and its camera points) only.
        uncertainty: "robust" (the metric margins hold at both ends of the estimate's scale
            range, the image margin is widened mid-path by its image bound, vsplan.robust, and
            the real run's margins with the path deviation are checked along the path,
            vsplan.path_checks), "robust_path" (also the obstacle clearance widened by the
            whole path allowance of vsplan.path_deviation) or "nominal" (the margins hold for
            the estimate itself, as in the paper).
    """

    translation_degree: int = 2
    rotation_degree: int | str = 1
    margin_px: float = 5.0
    min_depth: float = 0.01
    objective: str = "shortest"
    solver: str = "clarabel"
    obstacle_clearance: float = 0.01
    sight_line_clearance: float | None = None
    max_iterations: int = 8
    estimator: str = "auto"
    on_ambiguity: str = "refuse"
    homography_threshold_px: float = 2.0
    camera_points: tuple[tuple[float, float, float], ...] = ()
    time_limit_s: float = 60.0
    occlusion: bool = True
    uncertainty: str = "robust"

    @property
    def sight_clearance(self) -> float:
        """The sight lines' clearance: sight_line_clearance, or obstacle_clearance when unset."""
        return self.obstacle_clearance if self.sight_line_clearance is None else self.sight_line_clearance


def planner_options(value: Any, where: str = "planner") -> PlannerOptions:
    """Validate a `planner` mapping (every key optional) into PlannerOptions.

    Raises:
        VsplanError: naming the dotted key, e.g. 'planner.camera_points[2]'.
    """
    if value is None:
        return PlannerOptions()
    defaults = PlannerOptions()
    e = check_keys(mapping(value, where), where, {f.name for f in fields(PlannerOptions)})
    kwargs = {}
    for key, v in e.items():
        default, path = getattr(defaults, key), f"{where}.{key}"
        if key == "rotation_degree":
            kwargs[key] = rotation_degree(v, path)
        elif key == "camera_points":
            points = np.array(numbers(v, path, (None, 3)), float).reshape(-1, 3) if v else np.zeros((0, 3))
            kwargs[key] = tuple(tuple(float(c) for c in q) for q in points)
        elif key == "sight_line_clearance":
            kwargs[key] = None if v is None else number(v, path)
        elif isinstance(default, bool):
            kwargs[key] = boolean(v, path)
        elif isinstance(default, str):
            kwargs[key] = string(v, path).lower()
        elif isinstance(default, int):
            kwargs[key] = integer(v, path, -2 ** 31, 2 ** 31 - 1)  # ranges: _check_planner
        else:
            kwargs[key] = number(v, path)
    options = PlannerOptions(**kwargs)
    check_planner(options)
    return options


def rotation_degree(value: Any, path: str) -> int | str:
    """A rotation degree gamma in 1..MAX_ROTATION_DEGREE or "auto".

    Raises:
        VsplanError: naming `path`.
    """
    if isinstance(value, str):
        if string(value, path).lower() == "auto":
            return "auto"
        raise VsplanError(f"'{path}' must be an integer between 1 and {MAX_ROTATION_DEGREE} or 'auto' "
                          f"(got {excerpt(value)})")
    return integer(value, path, 1, MAX_ROTATION_DEGREE)


def check_planner(o: PlannerOptions) -> None:
    """Range checks of every planner option (one-line VsplanError naming the key)."""
    if not 1 <= o.translation_degree <= MAX_TRANSLATION_DEGREE:
        raise VsplanError(f"'planner.translation_degree' must be between 1 and {MAX_TRANSLATION_DEGREE} "
                          f"(got {o.translation_degree})")
    rotation_degree(o.rotation_degree, "planner.rotation_degree")
    if o.solver not in SOLVERS:
        raise VsplanError(f"unknown solver '{o.solver}' in 'planner.solver' (expected one of {', '.join(SOLVERS)})")
    if o.objective not in OBJECTIVES:
        raise VsplanError(f"unknown objective '{o.objective}' in 'planner.objective' (expected one of {', '.join(OBJECTIVES)})")
    if o.estimator not in ESTIMATORS:
        raise VsplanError(f"unknown estimator '{o.estimator}' in 'planner.estimator' (expected one of {', '.join(ESTIMATORS)})")
    for key in ("margin_px", "min_depth", "obstacle_clearance", "sight_line_clearance"):
        if (getattr(o, key) or 0.0) < 0:
            raise VsplanError(f"'planner.{key}' must be non-negative")
    if o.min_depth <= 0:
        raise VsplanError("'planner.min_depth' must be positive (points must stay in front of the camera)")
    if not 1 <= o.max_iterations <= MAX_ITERATIONS:
        raise VsplanError(f"'planner.max_iterations' must be between 1 and {MAX_ITERATIONS} "
                          f"(got {o.max_iterations})")
    if o.on_ambiguity not in ON_AMBIGUITY:
        raise VsplanError(f"unknown choice '{o.on_ambiguity}' in 'planner.on_ambiguity' (expected one of {', '.join(ON_AMBIGUITY)})")
    if o.uncertainty not in UNCERTAINTY:
        raise VsplanError(f"unknown choice '{o.uncertainty}' in 'planner.uncertainty' (expected one of {', '.join(UNCERTAINTY)})")
    if o.homography_threshold_px <= 0:
        raise VsplanError("'planner.homography_threshold_px' must be positive")
    if o.time_limit_s <= 0:
        raise VsplanError("'planner.time_limit_s' must be positive (seconds)")
