"""Ground-truth check of the path allowance (docs/method.md, "Beyond the scale: the path allowance").

For noise seeds of Fig. 1 with the dice's model (1 px uniform noise), with K_hat = K and with K_hat
off by +6 % / -5 % in the focal lengths and +8 px in cx (declared box 10 % / 20 px), plan with the
camera alone (planner.occlusion off) and compare the plan's path allowance with the deviation of
the camera that really sees the tracked images (vsplan.ground_truth.tracked_path_deviation).

    python scripts/check_path_allowance.py [--seeds 8]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from vsplan.examples import fig1_scene, offset_intrinsics
from vsplan.ground_truth import tracked_path_deviation
from vsplan.planner import plan
from vsplan.problem import problem_from_dict, with_planner

BOX = {"focal_rel": 0.1, "principal_px": 20}


def k_hat_in_box() -> np.ndarray:
    """K_hat off the true K by less than BOX: focal lengths +6 % and -5 %, cx +8 px."""
    return offset_intrinsics(0.06, -0.05, 8.0)


def row(seed: int, calibrated: bool) -> tuple[float, float, str]:
    """(true deviation, allowance) in meters and the plan's status for one seed."""
    scene = replace(fig1_scene(), model=True)
    d = scene.to_problem(1.0, None if calibrated else k_hat_in_box(), seed)
    if not calibrated:
        d["calibration_uncertainty"] = dict(BOX)
    problem = problem_from_dict(d)
    result = plan(with_planner(problem, occlusion=False))
    return (tracked_path_deviation(result, problem, scene), result.estimation["uncertainty"]["path_allowance"],
            result.status)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=8, help="noise seeds 0..N-1 (default 8)")
    args = parser.parse_args()
    print("| seed | K_hat | status | true deviation (mm) | allowance (mm) | ratio |")
    print("|---|---|---|---|---|---|")
    for seed in range(args.seeds):
        for calibrated in (True, False):
            dev, allowance, status = row(seed, calibrated)
            print(f"| {seed} | {'K' if calibrated else 'in the box'} | {status} | {1e3 * dev:.1f} | {1e3 * allowance:.1f} | "
                  f"{dev / allowance:.2f} |")


if __name__ == "__main__":
    main()
