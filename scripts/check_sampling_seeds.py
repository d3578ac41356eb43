"""Does a batch's ambiguity verdict depend on the estimator's random sampling?

The two-view estimate starts from the solutions of OpenCV's RANSAC and LMedS estimators, whose
samples come from a seeded generator (vsplan.estimation.hypotheses.RANSAC_SEED, 0). Which local
minima the refinements reach can depend on those samples (docs/benchmarks.md, "Tried and
rejected"). This script re-estimates the runs of a finished batch with the seeds 1..K and counts
the runs whose verdict (ambiguous or not) changes: a certified run that becomes ambiguous under
another seed was certified on a search that missed a rival.

    python scripts/check_sampling_seeds.py fig2_montecarlo_low_noise out/batch/fig2_montecarlo_low_noise [--seeds 4] [--all]

Only the free-camera mode is supported (the taught views are the analytic projections, as the
batch made them). By default only the certified runs are re-estimated; --all takes every run.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from tqdm import tqdm

from vsplan.batch.config import load_config
from vsplan.batch.sampling import make_run
from vsplan.errors import VsplanError
from vsplan.estimation import estimate, hypotheses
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


def verdicts(problem, seeds: int) -> list[str]:
    """The verdict ("ambiguous", "unambiguous" or "refused") with RANSAC_SEED = 0..seeds."""
    out = []
    try:
        for seed in range(seeds + 1):
            hypotheses.RANSAC_SEED = seed
            try:
                out.append("unambiguous" if estimate(problem).ambiguity is None else "ambiguous")
            except VsplanError:
                out.append("refused")
    finally:
        hypotheses.RANSAC_SEED = 0
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", help="the batch config (a shipped name or a path)")
    parser.add_argument("out", type=Path, help="the batch's output folder (its results.csv)")
    parser.add_argument("--seeds", type=int, default=4, help="other sampling seeds to try (1..K)")
    parser.add_argument("--all", action="store_true", help="every run, not only the certified ones")
    args = parser.parse_args()
    config = load_config(args.config)
    if config.mode != "free":
        raise SystemExit("error: only free-camera batches are supported")
    with open(args.out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    ids = [int(r["run_id"]) for r in rows if args.all or r["certified"] == "true"]
    changed = []
    for index in tqdm(ids, desc="runs", unit="run"):
        v = verdicts(run_problem(config, index), args.seeds)
        if len(set(v)) > 1:
            changed.append((index, v))
    for index, v in changed:
        print(f"run {index}: " + ", ".join(f"seed {s} {x}" for s, x in enumerate(v)))
    print(f"{len(ids)} runs re-estimated with seeds 0..{args.seeds}: {len(changed)} change verdict")


if __name__ == "__main__":
    main()
