"""Plan evaluation and comparison: poses for arrays, no extrapolation, equality, check indices."""

import json

import numpy as np
import pytest
from pydrake.math import RigidTransform

from vsplan.errors import VsplanError
from vsplan.examples import K_HAT_PAPER, fig1_scene
from vsplan.geometry import project
from vsplan.plans import load_plan, plan_from_dict
from vsplan.problem import problem_from_dict
from vsplan.systems.reference import StraightLineTrajectory
from vsplan.verification import verify


def test_plans_compare_by_value(tmp_path, fig1_plan):
    path = tmp_path / "plan.json"
    fig1_plan.save(path)
    back = load_plan(path)
    assert back == fig1_plan and not (back != fig1_plan)
    moved = plan_from_dict(fig1_plan.to_dict() | {"translation": (fig1_plan.translation + 1e-9).tolist()})
    assert moved != fig1_plan
    assert plan_from_dict(fig1_plan.to_dict() | {"reason": "other"}) != fig1_plan
    assert fig1_plan != "a plan"


def test_camera_pose_accepts_arrays(fig1_plan):
    a = np.array([0.0, 0.25, 1.0])
    poses = fig1_plan.camera_pose(a)
    assert isinstance(poses, list) and len(poses) == 3
    assert isinstance(fig1_plan.camera_pose(0.25), RigidTransform)
    for ak, X in zip(a, poses):
        one = fig1_plan.camera_pose(float(ak))
        np.testing.assert_allclose(X.GetAsMatrix4(), one.GetAsMatrix4(), atol=1e-15)
    np.testing.assert_allclose(poses[0].translation(), fig1_plan.translation[0], atol=1e-15)
    R = fig1_plan.rotation_at(a)
    assert R.shape == (3, 3, 3)
    np.testing.assert_allclose(R[1] @ R[1].T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("method", ["image_points", "image_points_rate", "depths", "translation_at",
                                    "rotation_at", "camera_pose"])
@pytest.mark.parametrize("a", [1.5, -0.01, np.array([0.5, 1.0 + 1e-9]), np.nan])
def test_abscissae_outside_the_path_are_refused(fig1_plan, method, a):
    with pytest.raises(VsplanError, match=r"outside the path's range \[0, 1\]"):
        getattr(fig1_plan, method)(a)


def test_round_off_at_the_ends_is_accepted(fig1_plan):
    np.testing.assert_allclose(fig1_plan.image_points(1.0 + 1e-13), fig1_plan.image_points(1.0))
    np.testing.assert_allclose(fig1_plan.image_points(-1e-13), fig1_plan.points_initial, atol=1e-9)


def test_plan_checks_carry_the_index(fig1_problem, fig1_plan):
    n = fig1_problem.n_points
    by_kind = {}
    for c in fig1_plan.checks:
        by_kind.setdefault(c["kind"], []).append(c["index"])
    assert by_kind["depth"] == list(range(n))
    assert sorted(by_kind["visibility"]) == sorted(4 * list(range(n)))  # u, v at both borders
    assert set(by_kind["obstacle"]) == {0}


def test_older_plan_files_load_with_no_index(tmp_path, fig1_plan):
    d = fig1_plan.to_dict()
    d["checks"] = [{k: v for k, v in c.items() if k != "index"} for c in d["checks"]]
    path = tmp_path / "old.json"
    path.write_text(json.dumps(d))
    assert all(c["index"] is None for c in load_plan(path).checks)
    with pytest.raises(VsplanError, match="'checks\[0\]' must be a mapping"):
        plan_from_dict(d | {"checks": ["depth"]})


def test_verification_indexes_points_half_spaces_and_obstacles(fig1_problem):
    scene = fig1_scene()
    d = fig1_problem.to_dict()
    d["obstacles"] = d["obstacles"] * 2
    d["planner"] = dict(d.get("planner", {}), camera_points=[[0.0, 0.0, -0.01]])
    d["workspace"] = [{"direction": [0, 0, 1], "origin": [0, 0, -5], "distance": 0},
                      {"direction": [0, -1, 0], "origin": [0, 0, 0], "distance": -1, "at": 0.5}]
    problem = problem_from_dict(d)
    q, X0 = scene.points_D(), scene.X_DC_initial()
    p0, _ = project(K_HAT_PAPER, X0.rotation().matrix(), X0.translation(), q)
    line = StraightLineTrajectory(X0, RigidTransform(), q, K_HAT_PAPER, p0, p0)
    checks = verify(problem, q, line.translation, line.rotation).checks
    workspace = [c for c in checks if c.kind == "workspace"]
    assert [c.index for c in workspace] == [0, 1]
    assert workspace[1].at == 0.5
    obstacle = [c.index for c in checks if c.kind == "obstacle"]
    assert obstacle == [0, 0, 1, 1]  # camera center and camera point, for each sphere
    entry = checks[0].to_dict()
    assert set(entry) == {"name", "kind", "min", "at", "required", "passed", "index"}
    assert entry["index"] == 0 and entry["kind"] == "depth"
