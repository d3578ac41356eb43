"""The problem file: round trip, defaults, and one-line errors for bad input."""

import json

import numpy as np
import pytest
import yaml

from vsplan.errors import VsplanError
from vsplan.examples import fig1_scene
from vsplan.problem import PlannerOptions, load_problem, problem_from_dict, save_problem


@pytest.fixture
def good():
    return fig1_scene().to_problem()


def test_round_trip_yaml_and_json(tmp_path, good):
    p = problem_from_dict(good)
    for name in ("p.yaml", "p.json"):
        save_problem(p, tmp_path / name)
        back = load_problem(tmp_path / name)
        np.testing.assert_array_equal(back.points_initial, p.points_initial)
        np.testing.assert_array_equal(back.intrinsics, p.intrinsics)
        assert back.obstacles == p.obstacles and back.planner == p.planner and back.scale == p.scale


def test_viewing_angle_round_trip(good):
    normals = [[0.0, 0.0, 1.0]] * 8 + [None]
    p = problem_from_dict({**good, "viewing_angle": {"max_deg": 60, "normals": normals, "frame": "desired"}})
    assert p.viewing_angle.max_deg == 60.0 and p.viewing_angle.frame == "desired"
    assert np.isnan(p.viewing_angle.normals[8]).all()
    back = problem_from_dict(p.to_dict())
    np.testing.assert_array_equal(back.viewing_angle.normals, p.viewing_angle.normals)
    assert problem_from_dict(good).viewing_angle is None and "viewing_angle" not in problem_from_dict(good).to_dict()


def test_defaults(good):
    p = problem_from_dict(good)
    assert p.planner == PlannerOptions(translation_degree=2)
    np.testing.assert_array_equal(p.screen, [[0, 640], [0, 480]])
    assert p.workspace == ()


def edit(d, path, value):
    d = json.loads(json.dumps(d))
    *head, last = path
    target = d
    for k in head:
        target = target[k]
    if value is KeyError:
        del target[last]
    else:
        target[last] = value
    return d


@pytest.mark.parametrize("path, value, message", [
    (("intrinsics",), KeyError, "missing key 'intrinsics'"),
    (("color",), 1, "unknown key 'color'"),
    (("intrinsics",), [[1, 0], [0, 1]], "'intrinsics' must be a 3 x 3 list of numbers (got 2 entries)"),
    (("intrinsics", 0, 0), "400", "'intrinsics[0][0]' must be a number, not a string"),
    (("intrinsics",), [[400, 0, 320], [0, 0, 240], [0, 0, 1]], "positive focal"),
    (("intrinsics",), [[400, 0, 320], [0, 300, 240], [1, 0, 1]], "upper triangular"),
    (("points_initial", 0, 0), float("nan"), "'points_initial[0][0]' must be finite"),
    (("points_initial", 2, 1), "100", "'points_initial[2][1]' must be a number, not a string"),
    (("points_initial", 2, 1), True, "'points_initial[2][1]' must be a number"),
    (("points_initial", 0), [1, 2, 3], "'points_initial[0]' must be a list of 2 numbers (got 3 entries)"),
    (("points_desired",), [[1, 2]] * 8, "9 points but 'points_desired' has 8"),
    (("points_initial", 0), [700, 100], "'points_initial[0]' at (700, 100) px lies outside the 640x480 image"),
    (("image_size",), [640], "'image_size' must be"),
    (("planner",), {"translation_degree": 0}, "between 1 and 12"),
    (("planner",), {"translation_degree": 10**6}, "between 1 and 12"),
    (("image_size",), [True, True], "'image_size[0]' must be an integer"),
    (("image_size",), [640, 1e300], "'image_size[1]' must be an integer"),
    (("image_size",), [640, 10**9], "'image_size[1]' must be an integer <= 100000"),
    (("planner",), {"rotation_degree": 7}, "rotation_degree"),
    (("planner",), {"rotation_degree": "free"}, "or 'auto'"),
    (("planner",), {"solver": "gurobi"}, "unknown solver 'gurobi'"),
    (("planner",), {"speed": 3}, "unknown key 'planner.speed'"),
    (("planner",), {"margin": 3}, "unknown key 'planner.margin' (did you mean 'margin_px'?)"),
    (("planner",), {"camera_points": [[0, 0, 0], [0, 0, 0], [0, "1", 0]]},
     "'planner.camera_points[2][1]' must be a number, not a string"),
    (("planner",), {"max_iterations": 10**9}, "'planner.max_iterations' must be between 1 and 100"),
    (("planner",), {"margin_px": "big"}, "'planner.margin_px' must be a number, not a string"),
    (("obstacles", 0, "radius"), -1, "'obstacles[0].radius' must be positive"),
    (("obstacles", 0, "center"), [1e308, 0, 0], "'obstacles[0].center[0]' must be a number <= 1e+06"),
    (("obstacles", 0), {"centre": [0, 0, 0], "radius": 1}, "unknown key 'obstacles[0].centre' (did you mean 'center'?)"),
    (("obstacles", 0), {"center": [0, 0, 0]}, "missing key 'obstacles[0].radius'"),
    (("scale",), {"points": [0, 0], "distance": 1}, "two different point indices"),
    (("scale",), {"points": [0, 1], "distance": "0.05"}, "'scale.distance' must be a number, not a string"),
    (("scale",), {"points": [0, 1], "distance": 1e308}, "'scale.distance' must be a number <= 1e+06"),
    (("scale",), {"points": [0, 99], "distance": 1}, "'scale.points[1]' must be an integer <= 8"),
    (("workspace",), [{"direction": [0, 0, 0], "origin": [0, 0, 0], "distance": 0}], "non-zero"),
    (("workspace",), [{"direction": [0, 0, 1], "origin": [0, 0, 0], "distance": 0, "at": 2}],
     "'workspace[0].at' must be a number <= 1"),
    (("workspace",), [{"direction": [1e308, 0, 0], "origin": [0, 0, 0], "distance": 0}],
     "'workspace[0].direction[0]' must be a number <= 1e+06"),
    (("colour",), 1, "unknown key 'colour'"),
    (("viewing_angle",), {"max_deg": 60, "normals": [[0, 0, 1]] * 9}, "missing key 'viewing_angle.frame'"),
    (("viewing_angle",), {"max_deg": 60, "normals": [[0, 0, 1]] * 9, "frame": "model"},
     "'viewing_angle.frame' is model but the problem has no 'model_points'"),
    (("viewing_angle",), {"max_deg": 60, "normals": [[0, 0, 1]] * 9, "frame": "camera"},
     "unknown frame 'camera' in 'viewing_angle.frame' (expected one of desired, model)"),
    (("viewing_angle",), {"max_deg": 90, "normals": [[0, 0, 1]] * 9, "frame": "desired"},
     "'viewing_angle.max_deg' must be below 90 degrees"),
    (("viewing_angle",), {"max_deg": 0, "normals": [[0, 0, 1]] * 9, "frame": "desired"},
     "'viewing_angle.max_deg' must be positive"),
    (("viewing_angle",), {"max_deg": 60, "normals": [[0, 0, 1]] * 8, "frame": "desired"},
     "'viewing_angle.normals' must have one row per image point (9), got 8"),
    (("viewing_angle",), {"max_deg": 60, "normals": [[0, 0, 1]] * 8 + [[0, 0, 2]], "frame": "desired"},
     "'viewing_angle.normals[8]' must be a unit vector (norm 2)"),
    (("viewing_angle",), {"max_deg": 60, "normals": [[0, 0, 1]] * 8 + [[0, "1", 0]], "frame": "desired"},
     "'viewing_angle.normals[8][1]' must be a number, not a string"),
    (("viewing_angle",), {"max_deg": 60, "normals": [None] * 9, "frame": "desired"},
     "'viewing_angle.normals' has no normal (every row is null)"),
])
def test_bad_input_names_the_key(good, path, value, message):
    with pytest.raises(VsplanError, match=None) as info:
        problem_from_dict(edit(good, path, value))
    text = str(info.value)
    assert message in text, text
    assert "\n" not in text


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(VsplanError, match="cannot read"):
        load_problem(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("intrinsics: [1, 2\n")
    with pytest.raises(VsplanError, match="not valid YAML"):
        load_problem(bad)
    listing = tmp_path / "list.yaml"
    listing.write_text(yaml.safe_dump([1, 2]))
    with pytest.raises(VsplanError, match="mapping"):
        load_problem(listing)
