"""Estimation benchmark and regression sweep: `vsplan.estimation.estimate` on random scenes and
on Fig. 1, timed per case, with every verdict (method, ambiguous or not, warnings, pose)
recorded so that two versions of the estimator can be compared.

    python scripts/benchmark_estimation.py [--seeds 50] [--save verdicts.json]
    python scripts/benchmark_estimation.py --compare verdicts.json [--tol 1e-6]

Cases: `random_n` is vsplan.examples.random_scene(n, seed) noise-free (n = 5, 6, 9, 12);
`random9_noise1` the same nine-point scenes with 1 px of noise; `fig1_noise1` is Fig. 1 with
1 px of noise and the paper's coarse K_hat (eq. 38), noise seed = seed; `fig1` is the
noise-free Fig. 1 problem estimated `--seeds` times. Each estimate is timed once (after one
warm-up call); the table gives the median and 95th percentile per case, milliseconds.

--compare reports every seed whose method, ambiguity verdict, warnings or refusal differ from
the saved run, and whose R_ini, t_ini or points_D differ by more than --tol (max abs). Where
several poses fit noise-free data exactly (an ambiguous estimate) the best one is a matter of
round-off; such pose differences are listed apart ("exact ties") when both runs call the
estimate ambiguous and both fit to within 1e-6 px.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from vsplan.errors import VsplanError
from vsplan.estimation import estimate
from vsplan.examples import K_HAT_PAPER, fig1_scene, random_scene
from vsplan.problem import problem_from_dict


def case_problems(name: str, seeds: int):
    """(seed, problem) of a case."""
    for seed in range(seeds):
        if name == "fig1":
            yield seed, problem_from_dict(fig1_scene().to_problem())
        elif name == "fig1_noise1":
            yield seed, problem_from_dict(fig1_scene().to_problem(noise_px=1.0, K_hat=K_HAT_PAPER, seed=seed))
        elif name == "random9_noise1":
            yield seed, problem_from_dict(random_scene(9, seed).to_problem(noise_px=1.0, seed=seed))
        else:
            yield seed, problem_from_dict(random_scene(int(name.split("_")[1]), seed).to_problem())


CASES = ("fig1", "fig1_noise1", "random_5", "random_6", "random_9", "random_12", "random9_noise1")


def verdict(problem) -> tuple[dict, float]:
    """The estimate's verdict as JSON-ready values, and the time it took, ms."""
    start = time.perf_counter()
    try:
        est = estimate(problem)
    except VsplanError as error:
        return {"error": str(error)}, 1e3 * (time.perf_counter() - start)
    elapsed = 1e3 * (time.perf_counter() - start)
    return {"method": est.method, "ambiguous": est.ambiguity is not None, "warnings": est.warnings,
            "ambiguity": est.ambiguity, "candidates": est.candidates,
            "rms_px": est.reprojection_rms_px, "R_ini": est.R_ini.tolist(),
            "t_ini": est.t_ini.tolist(), "points_D": est.points_D.tolist()}, elapsed


def run(seeds: int, cases: tuple[str, ...]) -> tuple[dict, dict]:
    """Verdicts and times (ms) per case and seed."""
    verdicts, times = {}, {}
    estimate(problem_from_dict(fig1_scene().to_problem()))  # warm-up (imports, OpenCV)
    for name in cases:
        verdicts[name], times[name] = {}, []
        for seed, problem in case_problems(name, seeds):
            v, ms = verdict(problem)
            verdicts[name][str(seed)] = v
            times[name].append(ms)
    return verdicts, times


def pose_gap(a: dict, b: dict) -> float:
    """Largest absolute difference of R_ini, t_ini and points_D between two verdicts."""
    return max(float(np.max(np.abs(np.asarray(a[k]) - np.asarray(b[k])))) for k in ("R_ini", "t_ini", "points_D"))


def compare(saved: dict, now: dict, tol: float) -> tuple[list[str], list[str]]:
    """(differences, exact ties) between two runs' verdicts."""
    diffs, ties = [], []
    for name, seeds in now.items():
        for seed, b in seeds.items():
            a = saved.get(name, {}).get(seed)
            tag = f"{name} seed {seed}"
            if a is None:
                continue
            if ("error" in a) != ("error" in b):
                diffs.append(f"{tag}: {a.get('error', a.get('method'))!r} -> {b.get('error', b.get('method'))!r}")
                continue
            if "error" in a:
                continue
            for key in ("method", "ambiguous", "warnings"):
                if a[key] != b[key]:
                    diffs.append(f"{tag}: {key} {a[key]} -> {b[key]}")
            gap = pose_gap(a, b)
            if gap > tol:
                exact = max(a["rms_px"], b["rms_px"]) < 1e-6 and a["ambiguous"] and b["ambiguous"]
                (ties if exact else diffs).append(f"{tag}: pose differs by {gap:.2e}")
    return diffs, ties


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--cases", nargs="*", default=list(CASES), choices=CASES)
    parser.add_argument("--save", type=Path, help="write the verdicts (and times) to this JSON file")
    parser.add_argument("--compare", type=Path, help="compare the verdicts with this JSON file")
    parser.add_argument("--tol", type=float, default=1e-6)
    args = parser.parse_args()
    verdicts, times = run(args.seeds, tuple(args.cases))
    print(f"{'case':16s} {'median ms':>10s} {'p95 ms':>10s} {'ambiguous':>10s} {'refused':>8s}")
    for name, ms in times.items():
        v = verdicts[name].values()
        print(f"{name:16s} {np.median(ms):10.2f} {np.percentile(ms, 95):10.2f} "
              f"{sum(bool(x.get('ambiguous')) for x in v):10d} {sum('error' in x for x in v):8d}")
    if args.save:
        args.save.write_text(json.dumps({"verdicts": verdicts, "times_ms": times}))
    if args.compare:
        diffs, ties = compare(json.loads(args.compare.read_text())["verdicts"], verdicts, args.tol)
        for line in ties:
            print("exact tie:", line)
        for line in diffs:
            print("DIFFERENT:", line)
        print(f"{len(diffs)} differences, {len(ties)} exact ties")
        if diffs:
            raise SystemExit(1)


if __name__ == "__main__":
    main()
