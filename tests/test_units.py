"""Units that cannot be mixed: a problem's lengths are read in one unit only,
and a workspace direction means what docs/formats.md says (d'(t(a) - o) >= w, ||d|| = 1)."""

import numpy as np
import pytest

from vsplan.errors import VsplanError
from vsplan.examples import fig1_scene
from vsplan.planner import plan
from vsplan.problem import problem_from_dict


def normalized_fig1_with_obstacle() -> dict:
    """The case found on an unseen scenario: no CAD distance, but an obstacle written in meters."""
    d = fig1_scene().to_problem()
    del d["scale"]
    assert d["obstacles"]
    return d


def test_obstacle_in_a_normalized_problem_is_refused_unless_declared():
    d = normalized_fig1_with_obstacle()
    with pytest.raises(VsplanError, match="normalized unit .* declare 'units: normalized'"):
        problem_from_dict(d)
    problem = problem_from_dict(d | {"units": "normalized"})
    assert problem.units == "normalized" and problem_from_dict(problem.to_dict()).units == "normalized"


def test_declared_units_must_match_the_problem():
    d = fig1_scene().to_problem()
    with pytest.raises(VsplanError, match="'units' is normalized but"):
        problem_from_dict(d | {"units": "normalized"})
    assert problem_from_dict(d | {"units": "m"}).units == "m"
    with pytest.raises(VsplanError, match="'units' is m but"):
        problem_from_dict({k: v for k, v in d.items() if k not in ("scale", "obstacles")} | {"units": "m"})
    with pytest.raises(VsplanError, match="unknown 'units'"):
        problem_from_dict(d | {"units": "mm"})


@pytest.mark.parametrize("norm", [0.5, 2.0, 1.001])
def test_non_unit_workspace_direction_is_refused(norm):
    d = fig1_scene().to_problem()
    d["workspace"] = [{"direction": [0.0, 0.0, norm], "origin": [0, 0, -5], "distance": 0.1}]
    with pytest.raises(VsplanError, match=r"'workspace\[0\].direction' must be a unit vector"):
        problem_from_dict(d)


def test_certified_workspace_holds_as_documented():
    """A certified plan with a unit-direction half-space satisfies d'(t(a) - o) >= w, checked
    densely on the plan's own trajectory (independently of the certificate)."""
    d = fig1_scene().to_problem()
    direction, origin, w = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.02, 0.0]), 0.01
    d["workspace"] = [{"direction": direction.tolist(), "origin": origin.tolist(), "distance": w}]
    d["planner"]["translation_degree"] = 3  # a parabola keeping the sight lines clear on this side has < 1 mm to spare
    result = plan(problem_from_dict(d))
    assert result.status == "certified"
    t = result.translation_at(np.linspace(0, 1, 2001))
    assert np.min((t - origin) @ direction) >= w - 1e-9
