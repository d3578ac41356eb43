"""Ground truth on random scenes: does a certified plan keep its clearance for the camera that
really sees the tracked images? (docs/method.md, "Uncertainty in the certificate").

Each scene: `vsplan.examples.random_scene(12, 100 + seed)` with its points given as the model, a
4 cm sphere 3 cm off the straight line at 55 % of the way, 1 px uniform noise, K_hat with random
focal errors of up to 5 % and a principal point up to 10 px off (declared box 10 % / 20 px),
clearance 10 mm. Every certified plan is followed by the camera that sees its tracked images
through the true points and K (PnP, vsplan.ground_truth.tracked_clearance), and its
smallest distance to the sphere surface is reported, for `robust` and `robust_path`.

    python scripts/check_random_scenes.py [--scenes 30]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from vsplan.errors import VsplanError
from vsplan.examples import K_PAPER, Sphere, random_scene
from vsplan.ground_truth import tracked_clearance
from vsplan.planner import plan
from vsplan.problem import problem_from_dict, with_planner

CLEARANCE_M = 0.01


def problem_of(seed: int, rng: np.random.Generator):
    """(problem, scene) of one random scene (module docstring)."""
    scene = random_scene(12, 100 + seed)
    c0, c1 = scene.X_WC_initial.translation(), scene.X_WC_desired.translation()
    off = rng.normal(size=3)
    off -= off @ (c1 - c0) / np.dot(c1 - c0, c1 - c0) * (c1 - c0)
    center = c0 + 0.55 * (c1 - c0) + 0.03 * off / np.linalg.norm(off)
    scene = replace(scene, model=True, obstacles_W=[Sphere(tuple(center), 0.04)], scale_points=None)
    K = K_PAPER.copy()
    K[0, 0] *= 1 + rng.uniform(-0.05, 0.05)
    K[1, 1] *= 1 + rng.uniform(-0.05, 0.05)
    K[0, 2] += rng.uniform(-10, 10)
    d = scene.to_problem(1.0, K, seed)
    d["calibration_uncertainty"] = {"focal_rel": 0.1, "principal_px": 20}
    d["planner"] = {"obstacle_clearance": CLEARANCE_M}
    return problem_from_dict(d), scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", type=int, default=30, help="random scenes (default 30)")
    args = parser.parse_args()
    rng = np.random.default_rng(11)
    for seed in range(args.scenes):
        try:
            problem, scene = problem_of(seed, rng)
        except VsplanError as error:
            print(f"scene {seed}: refused ({error})")
            continue
        cells = []
        for mode in ("robust", "robust_path"):
            result = plan(with_planner(problem, uncertainty=mode))
            cells.append(f"{mode}: {1e3 * tracked_clearance(result, problem, scene):6.1f} mm" if result.certified
                         else f"{mode}: {result.status}")
        print(f"scene {seed:2d}: " + ", ".join(cells))


if __name__ == "__main__":
    main()
