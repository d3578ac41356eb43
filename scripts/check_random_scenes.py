"""Ground truth on random scenes: does a certified plan keep its margins for the camera that
really sees the tracked images? (docs/method.md, "Uncertainty in the certificate").

Three kinds of scene, each followed by the camera that sees its tracked images through the true
points and K (PnP, vsplan.ground_truth):

- `sphere` (default): `vsplan.examples.random_sphere_problem` (a random 12-point scene with its
  points given as the model, a 4 cm sphere near the straight line, 1 px uniform noise, K_hat off
  by up to 5 % and 10 px, declared box 10 % / 20 px), clearance 10 mm: the smallest distance to
  the sphere's surface (`tracked_clearance`), for `robust` and `robust_path`;
- `free`: `random_free_sphere_problem`, the `sphere` scenes planned model-free (the distance
  between two points given instead of the model; uniform noise of half-width `--noise`, default
  0.1 px, since at 1 px these narrow views are mostly ambiguous), the same clearance check;
- `planar`: `random_planar_sphere_problem` (four coplanar dots given as the model, the usual
  servoing target, with the `sphere` kind's sphere, noise and K_hat), the same clearance check;
- `depth`: `random_depth_problem` (min_depth at the true straight line's smallest depth): the
  smallest real depth less min_depth (`tracked_depth`), for `nominal` and `robust`;
- `workspace`: `random_workspace_problem` (the `sphere` scenes with a wall 12 cm from the
  straight line behind the detour, about the K_hat box's path deviation, and 10 mm to keep
  from it): the smallest real distance to the wall less 10 mm (`tracked_workspace_slack`), for
  `nominal` and `robust`;
- `viewing`: `random_viewing_problem` (true views 2 deg within a 60 deg limit, an 8 cm sphere
  to detour around): max_deg less the largest real viewing angle (`tracked_viewing_angles`), for
  `nominal` and `robust`.

`--before` switches the depth and viewing-angle path checks off (what `robust` did before
them), to compare.

    python scripts/check_random_scenes.py [--kind sphere|free|planar|depth|workspace|viewing] [--scenes 30] [--noise 0.1] [--before]
    python scripts/check_random_scenes.py --first-seed 1000   # scenes nobody has looked at

`--first-seed S` checks scenes S, S + 1, ... with the draws (sphere offsets, K_hat) from a
generator seeded with (11, S) instead of 11: other scenes than the recorded ones, for a check on
problems the project was not tuned on.

Every kind prints, per mode, how many scenes were certified and the worst real margin of those;
a negative one is a broken certificate.
"""

from __future__ import annotations

import argparse

import numpy as np

from vsplan.errors import VsplanError
from vsplan.examples import (random_depth_problem, random_free_sphere_problem, random_planar_sphere_problem,
                             random_sphere_problem, random_viewing_problem, random_workspace_problem)
from vsplan.ground_truth import tracked_clearance, tracked_depth, tracked_viewing_angles, tracked_workspace_slack
from vsplan.planner import plan
from vsplan.problem import problem_from_dict, with_planner

CLEARANCE_M = 0.01
MODES = {"sphere": ("robust", "robust_path"), "free": ("robust", "robust_path"), "planar": ("robust", "robust_path"),
         "depth": ("nominal", "robust"), "workspace": ("nominal", "robust"), "viewing": ("nominal", "robust")}
UNITS = {"sphere": "mm", "free": "mm", "planar": "mm", "depth": "mm", "workspace": "mm", "viewing": "deg"}


def scene_of(kind: str, seed: int, rng: np.random.Generator, noise_px: float = 0.1):
    """(problem, real margin of a plan) of random scene `seed` of the kind (noise_px: the
    half-width of the `free` kind's noise)."""
    if kind in ("sphere", "free", "planar"):
        d, scene = (random_sphere_problem(seed, rng, CLEARANCE_M) if kind == "sphere"
                    else random_planar_sphere_problem(seed, rng, CLEARANCE_M) if kind == "planar"
                    else random_free_sphere_problem(seed, rng, CLEARANCE_M, noise_px))
        problem = problem_from_dict(d)
        return problem, lambda result: 1e3 * tracked_clearance(result, problem, scene)
    if kind == "workspace":
        d, scene = random_workspace_problem(seed, rng)
        problem = problem_from_dict(d)
        return problem, lambda result: 1e3 * tracked_workspace_slack(result, problem, scene)
    if kind == "depth":
        d, scene = random_depth_problem(seed, rng)
        problem = problem_from_dict(d)
        return problem, lambda result: 1e3 * (tracked_depth(result, problem, scene) - problem.planner.min_depth)
    d, scene, normals = random_viewing_problem(seed, rng)
    problem = problem_from_dict(d)
    return problem, lambda result: (problem.viewing_angle.max_deg
                                    - tracked_viewing_angles(result, problem, scene, normals).max())


def switch_off_new_checks() -> None:
    """The depth and viewing-angle path checks off (for --before)."""
    import vsplan.path_checks as checks

    checks._depth_checks = lambda *args, **kwargs: []
    checks._viewing_checks = lambda *args, **kwargs: []


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kind", choices=tuple(MODES), default="sphere", help="kind of scene (default sphere)")
    parser.add_argument("--scenes", type=int, default=30, help="random scenes (default 30)")
    parser.add_argument("--noise", type=float, default=0.1, help="noise half-width of --kind free, px (default 0.1)")
    parser.add_argument("--before", action="store_true", help="without the depth and viewing-angle path checks")
    parser.add_argument("--first-seed", type=int, default=0, help="first scene (default 0; others draw from (11, S))")
    args = parser.parse_args()
    if args.before:
        switch_off_new_checks()
    rng = np.random.default_rng(11 if args.first_seed == 0 else [11, args.first_seed])
    unit = UNITS[args.kind]
    kept = {mode: [] for mode in MODES[args.kind]}
    for seed in range(args.first_seed, args.first_seed + args.scenes):
        try:
            problem, real = scene_of(args.kind, seed, rng, args.noise)
        except VsplanError as error:
            print(f"scene {seed}: refused ({error})")
            continue
        cells = []
        for mode in MODES[args.kind]:
            result = plan(with_planner(problem, uncertainty=mode))
            if result.certified:
                kept[mode].append(real(result))
                cells.append(f"{mode}: {kept[mode][-1]:6.2f} {unit}")
            else:
                cells.append(f"{mode}: {result.status}")
        print(f"scene {seed:2d}: " + ", ".join(cells), flush=True)
    for mode, values in kept.items():
        broken = sum(v < 0 for v in values)
        worst = f", worst real margin {min(values):.2f} {unit}, {broken} broken" if values else ""
        print(f"{mode}: {len(values)}/{args.scenes} certified{worst}")


if __name__ == "__main__":
    main()
