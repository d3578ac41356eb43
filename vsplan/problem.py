"""The problem file (format 1): schema, validation with one-line errors, load and save.

The `planner` mapping and its defaults are vsplan.planner_options (PlannerOptions is re-exported
here).

A problem is what the planner may know: two views of n points (pixels, same order), an estimate
K_hat of the intrinsics, the screen, optional metric scale, workspace and obstacles (in F_des, in
meters when a scale is given, else in the normalized unit ||t_ini|| = 1), and planner options.
The full schema is documented in docs/formats.md.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vsplan.errors import VsplanError
from vsplan.fileformat import (
    boolean, check_format, check_keys, choice, excerpt, integer, mapping, number, numbers, read_mapping,
    sequence, string, unit_vector, write_text,
)
from vsplan.planner_options import PlannerOptions, check_planner, planner_options

FORMAT = 1


@dataclass(frozen=True)
class Halfspace:
    """Workspace constraint d'(t(a) - o) >= w (eq. 31) at abscissa `at`, or every a if None."""

    direction: tuple[float, float, float]
    origin: tuple[float, float, float]
    distance: float
    at: float | None = None


@dataclass(frozen=True)
class Obstacle:
    """Sphere the camera center must stay out of: center in F_des and radius (problem units)."""

    center: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class ViewingAngle:
    """Each point with a normal is seen within max_deg of it for every a (vsplan.viewing).

    Attributes:
        max_deg: largest angle between a point's surface normal and its line of sight, degrees.
        normals: (n, 3) unit normals, NaN rows for points without one.
        frame: "model" (the frame of `model_points`) or "desired" (F_des).
        path_check: whether the robust modes also check the real run's angle with the path
            deviation (vsplan.path_checks, "viewing_path") and re-plan when it falls short
            (default false: the limit is certified for the estimate; docs/method.md says why).
        lowering_deg: the planner's own mid-path lowering of every limit, degrees (a re-plan's
            widening, vsplan.planner.allowance; not part of the problem file).
    """

    max_deg: float
    normals: np.ndarray
    frame: str
    path_check: bool = False
    lowering_deg: float = 0.0


@dataclass(frozen=True)
class Problem:
    """A validated planning problem. Arrays are numpy, pixels and problem units as documented."""

    intrinsics: np.ndarray
    image_size: tuple[int, int]
    points_initial: np.ndarray
    points_desired: np.ndarray
    screen: np.ndarray
    scale: dict | None = None
    workspace: tuple[Halfspace, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    planner: PlannerOptions = field(default_factory=PlannerOptions)
    name: str = "problem"
    noise_px: float = 1.0
    model_points: np.ndarray | None = None
    units: str | None = None
    calibration_uncertainty: tuple[float, float] = (0.0, 0.0)
    viewing_angle: ViewingAngle | None = None

    @property
    def n_points(self) -> int:
        return self.points_initial.shape[0]

    def to_dict(self) -> dict:
        """The problem-file dictionary (JSON/YAML-ready) that `problem_from_dict` reads back."""
        d = {
            "format": FORMAT,
            "name": self.name,
            "intrinsics": self.intrinsics.tolist(),
            "image_size": list(self.image_size),
            "screen": {"u": self.screen[0].tolist(), "v": self.screen[1].tolist()},
            "points_initial": self.points_initial.tolist(),
            "points_desired": self.points_desired.tolist(),
            "workspace": [{k: (list(v) if isinstance(v, tuple) else v)
                           for k, v in asdict(w).items() if v is not None} for w in self.workspace],
            "obstacles": [{"center": list(o.center), "radius": o.radius} for o in self.obstacles],
            "planner": {k: ([list(q) for q in v] if k == "camera_points" else v)
                        for k, v in asdict(self.planner).items()},
        }
        if self.scale is not None:
            d["scale"] = dict(self.scale)
        d["noise_px"] = float(self.noise_px)
        if self.units is not None:
            d["units"] = self.units
        if any(self.calibration_uncertainty):
            d["calibration_uncertainty"] = dict(zip(CALIBRATION_KEYS, self.calibration_uncertainty))
        if self.model_points is not None:
            d["model_points"] = [None if np.isnan(q).any() else q.tolist() for q in self.model_points]
        if self.viewing_angle is not None:
            v = self.viewing_angle
            d["viewing_angle"] = {"max_deg": v.max_deg, "frame": v.frame,
                                  "normals": [None if np.isnan(q).any() else q.tolist() for q in v.normals]}
            if v.path_check:
                d["viewing_angle"]["path_check"] = True
        return d


_TOP_KEYS = {"format", "name", "intrinsics", "image_size", "screen", "points_initial",
             "points_desired", "scale", "workspace", "obstacles", "planner", "noise_px", "model_points",
             "units", "calibration_uncertainty", "viewing_angle"}
#: Keys of `calibration_uncertainty`: the relative error of each focal length and the error of
#: each principal-point coordinate (pixels) that K_hat may have (vsplan.estimation.uncertainty).
CALIBRATION_KEYS = ("focal_rel", "principal_px")
#: Values of the problem's `units`: meters (needs `scale` or `model_points`) or ||t_ini|| = 1.
UNITS = ("m", "normalized")
#: Tolerance on the norm of a workspace direction (it must be a unit vector).
UNIT_DIRECTION_TOL = 1e-6
_REQUIRED = ("intrinsics", "image_size", "points_initial", "points_desired")
#: Largest image side accepted, pixels.
MAX_IMAGE_SIDE = 100_000
#: Most points accepted in a view (estimation and the SDP grow with n; docs/formats.md).
MAX_POINTS = 10_000


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file (YAML, or JSON by extension; rules in docs/formats.md).

    Raises:
        VsplanError: one-line message naming the file and the offending key.
    """
    path = Path(path)
    data = read_mapping(path, "problem file")
    try:
        return problem_from_dict(data, name=path.stem)
    except VsplanError as exc:
        raise VsplanError(f"{path}: {exc}") from None


def save_problem(problem: Problem, path: str | Path) -> None:
    """Write a problem file (YAML unless the extension is .json), atomically as a plain file."""
    path = Path(path)
    d = problem.to_dict()
    text = json.dumps(d, indent=2) if path.suffix.lower() == ".json" else yaml.safe_dump(d, sort_keys=False)
    write_text(path, text)


def problem_from_dict(data: Any, name: str = "problem") -> Problem:
    """Validate a problem dictionary (the file's content) into a Problem.

    Raises:
        VsplanError: one-line message naming the dotted key and the expected shape.
    """
    if not isinstance(data, dict):
        raise VsplanError("the problem must be a mapping of keys (intrinsics, image_size, ...)")
    check_keys(data, "", _TOP_KEYS, _REQUIRED)
    check_format(data, FORMAT, "problem", required=False)
    K = intrinsics_matrix(data["intrinsics"])
    w, h = _image_size(data["image_size"])
    p_ini = _points(data["points_initial"], "points_initial")
    p_des = _points(data["points_desired"], "points_desired")
    if p_ini.shape != p_des.shape:
        raise VsplanError(f"'points_initial' has {len(p_ini)} points but 'points_desired' has {len(p_des)}")
    screen = _screen(data.get("screen"), w, h)
    for key, p in (("points_initial", p_ini), ("points_desired", p_des)):
        outside = np.flatnonzero((p[:, 0] < 0) | (p[:, 0] > w) | (p[:, 1] < 0) | (p[:, 1] > h))
        if outside.size:
            i = outside[0]
            raise VsplanError(f"'{key}[{i}]' at ({p[i, 0]:g}, {p[i, 1]:g}) px lies outside the {w}x{h} image")
    problem = Problem(
        intrinsics=K, image_size=(w, h), points_initial=p_ini, points_desired=p_des, screen=screen,
        scale=_scale(data.get("scale"), len(p_ini)),
        workspace=tuple(_halfspace(e, k) for k, e in enumerate(sequence(data.get("workspace"), "workspace"))),
        obstacles=tuple(_obstacle(e, k) for k, e in enumerate(sequence(data.get("obstacles"), "obstacles"))),
        planner=planner_options(data.get("planner")),
        name=string(data.get("name", name), "name"),
        noise_px=number(data.get("noise_px", 1.0), "noise_px", 0.0, 1000.0),
        model_points=_model_points(data.get("model_points"), len(p_ini)),
        units=None if data.get("units") is None else string(data["units"], "units").lower(),
        calibration_uncertainty=_calibration(data.get("calibration_uncertainty")),
    )
    problem = replace(problem, viewing_angle=_viewing_angle(data.get("viewing_angle"), problem))
    _check_units(problem)
    return problem


def _check_units(p: Problem) -> None:
    """Lengths cannot be read in the wrong unit: a problem without `scale` or `model_points`
    is in the normalized unit ||t_ini|| = 1, so obstacles, a workspace or camera points in it
    must be declared `units: normalized`; a declared unit must match the problem."""
    metric = p.scale is not None or p.model_points is not None
    if p.units is not None and p.units not in UNITS:
        raise VsplanError(f"unknown 'units' '{p.units}' (expected one of {', '.join(UNITS)})")
    if p.units == "m" and not metric:
        raise VsplanError("'units' is m but the problem has neither 'scale' nor 'model_points': its "
                          "lengths would be in the normalized unit ||t_ini|| = 1")
    if p.units == "normalized" and metric:
        raise VsplanError("'units' is normalized but 'scale' or 'model_points' make the problem metric (m)")
    lengths = [key for key, v in (("obstacles", p.obstacles), ("workspace", p.workspace),
                                  ("planner.camera_points", p.planner.camera_points)) if v]
    if lengths and not metric and p.units is None:
        raise VsplanError(f"'{lengths[0]}' given without 'scale' or 'model_points': the problem is in "
                          "the normalized unit ||t_ini|| = 1, not meters; declare 'units: normalized' "
                          "if its lengths are in that unit")


def _array(value: Any, key: str, shape: tuple) -> np.ndarray:
    return np.array(numbers(value, key, shape), dtype=float).reshape([len(value) if s is None else s
                                                                      for s in shape])


def intrinsics_matrix(value: Any) -> np.ndarray:
    """K̂ validated (3 x 3, upper triangular, K[2][2] = 1, positive focal lengths), pixels.

    Raises:
        VsplanError: one line naming the key 'intrinsics'.
    """
    K = _array(value, "intrinsics", (3, 3))
    if not (np.allclose(K[1:, 0], 0) and K[2, 1] == 0 and K[2, 2] == 1):
        raise VsplanError("'intrinsics' must be upper triangular with K[2][2] = 1")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise VsplanError("'intrinsics' must have positive focal lengths K[0][0] and K[1][1]")
    if np.linalg.cond(K) > 1e12:
        raise VsplanError("'intrinsics' is singular")
    return K


def _image_size(value: Any) -> tuple[int, int]:
    if not isinstance(value, list) or len(value) != 2:
        raise VsplanError(f"'image_size' must be two positive integers [width, height] in pixels "
                          f"(got {excerpt(value)})")
    w, h = (integer(v, f"image_size[{i}]", 1, MAX_IMAGE_SIDE) for i, v in enumerate(value))
    return w, h


def _points(value: Any, key: str) -> np.ndarray:
    if isinstance(value, list) and len(value) > MAX_POINTS:
        raise VsplanError(f"'{key}' has {len(value)} points: at most {MAX_POINTS} are accepted")
    points = _array(value, key, (None, 2))
    if len(points) == 0:
        raise VsplanError(f"'{key}' must be a non-empty n x 2 list of pixel coordinates")
    return points


def _screen(value: Any, w: int, h: int) -> np.ndarray:
    if value is None:
        return np.array([[0.0, w], [0.0, h]])
    check_keys(mapping(value, "screen"), "screen", {"u", "v"})
    u = _array(value.get("u", [0, w]), "screen.u", (2,))
    v = _array(value.get("v", [0, h]), "screen.v", (2,))
    if u[0] >= u[1] or v[0] >= v[1]:
        raise VsplanError("'screen' limits must satisfy min < max")
    return np.array([u, v])


def _scale(value: Any, n: int) -> dict | None:
    if value is None:
        return None
    check_keys(mapping(value, "scale"), "scale", {"points", "distance"}, {"points", "distance"})
    idx = sequence(value["points"], "scale.points")
    if len(idx) != 2:
        raise VsplanError(f"'scale.points' must be two point indices [i, j] (got {excerpt(idx)})")
    i, j = (integer(v, f"scale.points[{k}]", 0, n - 1) for k, v in enumerate(idx))
    if i == j:
        raise VsplanError(f"'scale.points' must be two different point indices in 0..{n - 1}")
    return {"points": [i, j], "distance": number(value["distance"], "scale.distance", positive=True)}


def _calibration(value: Any) -> tuple[float, float]:
    """(focal_rel, principal_px) of `calibration_uncertainty`, both optional (default 0)."""
    if value is None:
        return 0.0, 0.0
    e = check_keys(mapping(value, "calibration_uncertainty"), "calibration_uncertainty", set(CALIBRATION_KEYS))
    return (number(e.get("focal_rel", 0.0), "calibration_uncertainty.focal_rel", 0.0, 0.5),
            number(e.get("principal_px", 0.0), "calibration_uncertainty.principal_px", 0.0, 10000.0))


def _model_points(value: Any, n: int) -> np.ndarray | None:
    """(n, 3) model points in the object frame, meters; NaN rows for the points not modeled."""
    if value is None:
        return None
    rows = sequence(value, "model_points")
    if len(rows) != n:
        raise VsplanError(f"'model_points' must have one row per image point ({n}), got {len(rows)}")
    model = np.full((n, 3), np.nan)
    for i, row in enumerate(rows):
        if row is not None:
            model[i] = _array(row, f"model_points[{i}]", (3,))
    return model


#: Frames of `viewing_angle.normals`.
VIEWING_FRAMES = ("model", "desired")


def _viewing_angle(value: Any, p: Problem) -> ViewingAngle | None:
    """`viewing_angle`: max_deg in (0, 90), one unit normal (or null) per point, frame."""
    if value is None:
        return None
    e = check_keys(mapping(value, "viewing_angle"), "viewing_angle", {"max_deg", "normals", "frame", "path_check"},
                   {"max_deg", "normals", "frame"})
    max_deg = number(e["max_deg"], "viewing_angle.max_deg", 0.0, 90.0, positive=True)
    if max_deg >= 90.0:
        raise VsplanError("'viewing_angle.max_deg' must be below 90 degrees (got 90)")
    frame = choice(e["frame"], "viewing_angle.frame", VIEWING_FRAMES)
    if frame == "model" and p.model_points is None:
        raise VsplanError("'viewing_angle.frame' is model but the problem has no 'model_points'")
    rows = sequence(e["normals"], "viewing_angle.normals")
    if len(rows) != p.n_points:
        raise VsplanError(f"'viewing_angle.normals' must have one row per image point ({p.n_points}), "
                          f"got {len(rows)}")
    normals = np.full((p.n_points, 3), np.nan)
    for i, row in enumerate(rows):
        if row is not None:
            normals[i] = unit_vector(row, f"viewing_angle.normals[{i}]", UNIT_DIRECTION_TOL)
    if np.isnan(normals).all():
        raise VsplanError("'viewing_angle.normals' has no normal (every row is null)")
    return ViewingAngle(max_deg, normals, frame, boolean(e.get("path_check", False), "viewing_angle.path_check"))


def _halfspace(value: Any, k: int) -> Halfspace:
    key = f"workspace[{k}]"
    e = check_keys(mapping(value, key), key, {"direction", "origin", "distance", "at"},
                   {"direction", "origin", "distance"})
    d = _array(e["direction"], f"{key}.direction", (3,))
    if np.linalg.norm(d) < 1e-9:
        raise VsplanError(f"'{key}.direction' must be non-zero")
    if abs(np.linalg.norm(d) - 1.0) > UNIT_DIRECTION_TOL:
        raise VsplanError(f"'{key}.direction' must be a unit vector (norm {np.linalg.norm(d):.6g}): the "
                          "constraint is d'(t(a) - o) >= w with ||d|| = 1 (divide d and w by the norm)")
    at = e.get("at")
    if at is not None:
        at = number(at, f"{key}.at", 0.0, 1.0)
    return Halfspace(_floats(d / np.linalg.norm(d)), _floats(_array(e["origin"], f"{key}.origin", (3,))),
                     number(e["distance"], f"{key}.distance"), at)


def _obstacle(value: Any, k: int) -> Obstacle:
    key = f"obstacles[{k}]"
    e = check_keys(mapping(value, key), key, {"center", "radius"}, {"center", "radius"})
    r = number(e["radius"], f"{key}.radius", positive=True)
    return Obstacle(_floats(_array(e["center"], f"{key}.center", (3,))), r)


def _floats(a: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in a)


def with_planner(problem: Problem, **changes: Any) -> Problem:
    """A copy of the problem with some planner options changed (validated)."""
    options = replace(problem.planner, **changes)
    check_planner(options)
    return replace(problem, planner=options)
