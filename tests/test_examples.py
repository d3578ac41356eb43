"""The composition example of examples/ runs and its loop tracks the plan."""

import os
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "compose_servo_loop.py"


def test_compose_servo_loop_tracks_the_plan():
    example = runpy.run_path(str(EXAMPLE))          # defines, does not run (no __main__)
    result = example["build_and_run"](2.0)
    assert result["plan_units"] == "m"
    assert len(result["t"]) == 61                    # 30 frames per second from t = 0
    error = np.abs(result["features_px"][-1] - result["reference_px"]).max()
    assert error < 3.0                               # one frame of latency, about 1.5 px
    assert 0.02 < result["camera_moved_m"] < 0.1


def test_compose_servo_loop_runs_as_a_script():
    env = {**os.environ, "PYTHONPATH": str(EXAMPLE.parent.parent)}
    done = subprocess.run([sys.executable, str(EXAMPLE), "0.5"], capture_output=True, text=True,
                          env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "simulated 0.5 s (16 frames), plan in m" in done.stdout


def test_the_free_sphere_problem_is_the_sphere_problem_without_its_model():
    """random_free_sphere_problem: the same scene, K_hat, box and planner as random_sphere_problem,
    no model points, the distance between points 0 and 1 given, the stated noise."""
    import numpy as np
    from vsplan.examples import random_free_sphere_problem, random_sphere_problem
    d, scene = random_sphere_problem(3, np.random.default_rng(5))
    free, free_scene = random_free_sphere_problem(3, np.random.default_rng(5), noise_px=0.3)
    assert "model_points" in d and "model_points" not in free
    assert free["scale"]["points"] == [0, 1]
    np.testing.assert_allclose(free["scale"]["distance"], np.linalg.norm(scene.points_W[0] - scene.points_W[1]))
    assert free["intrinsics"] == d["intrinsics"] and free["calibration_uncertainty"] == d["calibration_uncertainty"]
    assert free["planner"] == d["planner"] and free["obstacles"] == d["obstacles"]
    np.testing.assert_allclose(free["noise_px"], 0.3 / np.sqrt(3))
    np.testing.assert_array_equal(free_scene.points_W, scene.points_W)
