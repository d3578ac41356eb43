"""Ground truth on random scenes: does a certified plan keep its clearance for the camera that
really sees the tracked images? (docs/method.md, "Uncertainty in the certificate").

Each scene: `vsplan.examples.random_sphere_problem` (a random 12-point scene with its points
given as the model, a 4 cm sphere near the straight line, 1 px uniform noise, K_hat off by up to
5 % and 10 px, declared box 10 % / 20 px), clearance 10 mm. Every certified plan is followed by the camera that sees its tracked images
through the true points and K (PnP, vsplan.ground_truth.tracked_clearance), and its
smallest distance to the sphere surface is reported, for `robust` and `robust_path`.

    python scripts/check_random_scenes.py [--scenes 30]
"""

from __future__ import annotations

import argparse
import numpy as np

from vsplan.errors import VsplanError
from vsplan.examples import random_sphere_problem
from vsplan.ground_truth import tracked_clearance
from vsplan.planner import plan
from vsplan.problem import problem_from_dict, with_planner

CLEARANCE_M = 0.01


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", type=int, default=30, help="random scenes (default 30)")
    args = parser.parse_args()
    rng = np.random.default_rng(11)
    for seed in range(args.scenes):
        try:
            d, scene = random_sphere_problem(seed, rng, CLEARANCE_M)
            problem = problem_from_dict(d)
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
