"""Does a batch's ambiguity verdict depend on the estimator's random samples?

The two-view estimate starts from the solutions of OpenCV's RANSAC and LMedS estimators. Their
samples come from a generator of OpenCV's own with a fixed seed, so they depend only on the
points and their order: the same views listed in another order draw other samples. Which local
minima the refinements reach can depend on those samples (docs/benchmarks.md, "Tried and
rejected"). This script re-estimates the runs of a finished batch with the correspondences handed
to the sampling estimators in K other orders (seeded permutations, the same for both views; the
essential matrix does not depend on the order, only the samples drawn do) and counts:

- the runs whose verdict (ambiguous, unambiguous or refused) changes: a certified run that
  becomes ambiguous in another order was certified on a search that missed a rival;
- the unambiguous runs whose chosen pose changes beyond the ambiguity test's tolerances (5 deg
  of rotation, 10 deg of translation direction, 10 % of depth): a silent change of branch;
- the ambiguous runs whose best pose changes branch (what `on_ambiguity: best` would plan for),
  and the runs whose chosen pose moves at all: only the RANSAC and LMedS starts change with the
  order (the eight-point, homography and partner starts do not), so "no change" can also mean
  that those starts never decided the result.

    python scripts/check_sampling_seeds.py fig2_montecarlo_low_noise out/batch/fig2_montecarlo_low_noise [--seeds 4] [--all]

Only free-camera batches whose estimate is two-view and may sample are supported (the taught
views are the analytic projections, as the batch made them; a model's PnP estimate and the
homography estimator do no sampling). By
default only the certified runs are re-estimated; --all takes every run. Seed 0 is the batch's
own order, and its verdict is checked against the batch's `ambiguous_pose` column.
"""

from __future__ import annotations

import argparse
import csv
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from vsplan.batch.config import load_config
from vsplan.batch.sampling import make_run
from vsplan.errors import VsplanError
from vsplan.estimation import estimate
from vsplan.estimation.ambiguity import difference
from vsplan.problem import problem_from_dict
from vsplan.sim.scenario import resolve, scenario_from_dict
from vsplan.sim.simulation import make_problem
from vsplan.sim.teach import teach_free


def run_problem(config, index: int):
    """The problem of batch run `index`, built as the batch builds it (free camera)."""
    r = resolve(scenario_from_dict(make_run(config, index).scenario, name=f"run {index}"))
    desired = teach_free(r.points_W, r.K, r.image_size, r.X_WC_desired, "desired")
    initial = teach_free(r.points_W, r.K, r.image_size, r.X_WC_initial, "initial")
    return problem_from_dict(make_problem(r, desired.features_px, initial.features_px))


@contextmanager
def sampling_order(seed: int):
    """Within the block, OpenCV's findEssentialMat sees the correspondences in the order of a
    permutation seeded by `seed` (0: as given)."""
    find = cv2.findEssentialMat

    def permuted(points1, points2, *args, **kwargs):
        order = np.random.default_rng(seed).permutation(len(points1)) if seed else slice(None)
        return find(np.ascontiguousarray(points1[order]), np.ascontiguousarray(points2[order]), *args, **kwargs)

    cv2.findEssentialMat = permuted
    try:
        yield
    finally:
        cv2.findEssentialMat = find


def outcomes(problem, seeds: int) -> list[tuple[str, object]]:
    """(verdict, estimate or None) for the orders 0..seeds."""
    out = []
    for seed in range(seeds + 1):
        with sampling_order(seed):
            try:
                est = estimate(problem)
            except VsplanError:
                out.append(("refused", None))
                continue
        out.append(("unambiguous" if est.ambiguity is None else "ambiguous", est))
    return out


def branch_changed(a, b) -> bool:
    """Whether two estimates differ beyond the ambiguity test's tolerances."""
    return difference(a.R_ini, a.t_ini, a.points_D[:, 2], b.R_ini, b.t_ini, b.points_D[:, 2]).distinct()


def samples(problem) -> bool:
    """Whether the problem's estimate runs OpenCV's sampling estimators (two-view, not the
    homography estimator)."""
    choice = problem.planner.estimator
    model = problem.model_points is not None and choice in ("auto", "model")
    return not model and choice != "homography"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", help="the batch config (a shipped name or a path)")
    parser.add_argument("out", type=Path, help="the batch's output folder (its results.csv)")
    parser.add_argument("--seeds", type=int, default=4, help="other orders to try (seeds 1..K)")
    parser.add_argument("--all", action="store_true", help="every run, not only the certified ones")
    args = parser.parse_args()
    config = load_config(args.config)
    if config.mode != "free":
        raise SystemExit("error: only free-camera batches are supported")
    with open(args.out / "results.csv", newline="") as f:
        rows = {int(r["run_id"]): r for r in csv.DictReader(f)}
    ids = [i for i, r in rows.items() if args.all or r["certified"] == "true"]
    verdict_changes, branch_changes, best_changes, moved, mismatches, unbuilt = [], [], [], [], [], []
    for index in tqdm(ids, desc="runs", unit="run"):
        try:
            problem = run_problem(config, index)
        except Exception as error:  # a run the batch itself could not build (its error row)
            unbuilt.append((index, str(error).splitlines()[0] if str(error) else type(error).__name__))
            continue
        if not samples(problem):
            raise SystemExit("error: the batch's estimate does not sample (the model's PnP, or the "
                             "homography estimator): nothing to vary")
        found = outcomes(problem, args.seeds)
        if (found[0][0] == "ambiguous") != (rows[index]["ambiguous_pose"] == "true"):
            mismatches.append(index)
        if len({v for v, _ in found}) > 1:
            verdict_changes.append((index, [v for v, _ in found]))
        for verdict, out in (("unambiguous", branch_changes), ("ambiguous", best_changes)):
            same = [e for v, e in found if v == verdict]
            if any(branch_changed(same[0], e) for e in same[1:]):
                out.append(index)
        estimates = [e for _, e in found if e is not None]
        if any(not np.array_equal(estimates[0].R_ini, e.R_ini) for e in estimates[1:]):
            moved.append(index)
    for index, v in verdict_changes:
        print(f"run {index}: " + ", ".join(f"order {s} {x}" for s, x in enumerate(v)))
    for index, reason in unbuilt:
        print(f"run {index}: not rebuilt ({reason})")
    print(f"{len(ids)} runs re-estimated in orders 0..{args.seeds}: {len(verdict_changes)} change verdict, "
          f"{len(branch_changes)} unambiguous and {len(best_changes)} ambiguous runs change branch, "
          f"{len(moved)} chosen poses move at all, {len(mismatches)} differ from the batch's own verdict "
          f"in order 0, {len(unbuilt)} not rebuilt")


if __name__ == "__main__":
    main()
