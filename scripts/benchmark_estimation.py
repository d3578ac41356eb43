"""Estimation benchmark and regression sweep: `vsplan.estimation.estimate` on random scenes and
on Fig. 1, timed per case, with every verdict (method, ambiguous or not, warnings, pose)
recorded so that two versions of the estimator can be compared.

    python scripts/benchmark_estimation.py [--seeds 50] [--save verdicts.json]
    python scripts/benchmark_estimation.py --compare verdicts.json [--tol 1e-6]
    python scripts/benchmark_estimation.py --sweep [--seeds 150]
    python scripts/benchmark_estimation.py --noisy-sweep [--seeds 40]
    python scripts/benchmark_estimation.py --sweep --first-seed 1000   # scenes not yet seen
    python scripts/benchmark_estimation.py --wide-sweep --seeds 40 --first-seed 2000

Cases: `random_n` is vsplan.examples.random_scene(n, seed) noise-free (n = 5, 6, 9, 12);
`random9_noise1` the same nine-point scenes with 1 px of noise; `fig1_noise1` is Fig. 1 with
1 px of noise and the paper's coarse K_hat (eq. 38), noise seed = seed; `fig1` is the
noise-free Fig. 1 problem estimated `--seeds` times. Each estimate is timed once (after one
warm-up call; wall time, or with --cpu the process's CPU time, steadier on a shared machine);
the table gives the median and 95th percentile per case, milliseconds.

--compare reports every seed whose method, ambiguity verdict, warnings or refusal differ from
the saved run, and whose R_ini, t_ini or points_D differ by more than --tol (max abs). Where
several poses fit noise-free data exactly (an ambiguous estimate) the best one is a matter of
round-off; such pose differences are listed apart ("exact ties") when both runs call the
estimate ambiguous and both fit to within 1e-6 px.

--sweep is the noise-free correctness sweep instead: `--seeds` random scenes each of 5, 6 and 7
points and of 12 coplanar points (random_scene with the points on the plane z = 0 of W), no
scale; each estimate counted as right (rotation and translation direction within 0.1 deg of
the truth, not ambiguous), ambiguous, wrong (neither: a wrong pose returned silently) or
refused.

--noisy-sweep is the same count on noisy random scenes (random_scene(n, seed, rotation_deg=60),
no scale, uniform noise of the kind's half-width h, `noise_px` h / sqrt(3) as Scene.to_problem
states it), where a right estimate is within the ambiguity test's own
tolerances of the truth (rotation 5 deg, translation direction 10 deg) and a wrong one is a
non-ambiguous estimate beyond them: the silent failure the ambiguity test exists to prevent.
The kinds range from nearly always pinned (9 points at 0.05 px) to nearly never (9 points at
0.3 px).

--wide-sweep is the same count over many more kinds of scene (`WIDE_KINDS`): 4 to 20 points,
coplanar and shallow clouds, small objects far away, rotations up to 120 deg, exact and noisy,
model-free and with the model (some model rows unknown); right within 0.1 deg for exact data,
within the ambiguity test's tolerances for noisy data. A pose beyond those tolerances but within
the estimate's own 99 % half-widths of rotation and translation direction (its error model,
which the robust certificate carries) is counted "covered": a wide error model, not a silent
failure (the model-based estimate has no tolerance test of its region). "wrong" is beyond both.
"beyond" counts the estimates (right, covered or wrong) farther from the truth than their own
half-widths in rotation or direction: about 2 % of them if the error model is calibrated (two
99 % intervals).

`--first-seed S` starts any sweep at scene S instead of 0 (scenes not looked at before).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from vsplan.errors import VsplanError
from vsplan.estimation import estimate
from vsplan.estimation.ambiguity import DIRECTION_DEG, ROTATION_DEG
from vsplan.examples import K_HAT_PAPER, fig1_scene, random_scene
from vsplan.problem import problem_from_dict

#: Largest rotation and translation-direction error (degrees) of a right noise-free estimate.
RIGHT_DEG = 0.1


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


#: The clock of the timings: wall time, or with --cpu this process's CPU time (steadier when
#: other processes share the cores).
CLOCK = {"wall": time.perf_counter, "cpu": time.process_time}


def verdict(problem, clock=time.perf_counter) -> tuple[dict, float]:
    """The estimate's verdict as JSON-ready values, and the time it took, ms."""
    start = clock()
    try:
        est = estimate(problem)
    except VsplanError as error:
        return {"error": str(error)}, 1e3 * (clock() - start)
    elapsed = 1e3 * (clock() - start)
    return {"method": est.method, "ambiguous": est.ambiguity is not None, "warnings": est.warnings,
            "ambiguity": est.ambiguity, "candidates": est.candidates,
            "rms_px": est.reprojection_rms_px, "R_ini": est.R_ini.tolist(),
            "t_ini": est.t_ini.tolist(), "points_D": est.points_D.tolist()}, elapsed


def run(seeds: int, cases: tuple[str, ...], clock=time.perf_counter) -> tuple[dict, dict]:
    """Verdicts and times (ms) per case and seed."""
    verdicts, times = {}, {}
    estimate(problem_from_dict(fig1_scene().to_problem()))  # warm-up (imports, OpenCV)
    for name in cases:
        verdicts[name], times[name] = {}, []
        for seed, problem in case_problems(name, seeds):
            v, ms = verdict(problem, clock)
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


def sweep_scene(name: str, seed: int):
    """A noise-free sweep scene: random_scene(5, 6 or 7), or 12 points on the plane z = 0."""
    n = {"5 points": 5, "6 points": 6, "7 points": 7, "12 planar points": 12}[name]
    scene = replace(random_scene(n, seed), scale_points=None)
    if name == "12 planar points":
        scene = replace(scene, points_W=scene.points_W * np.array([1.0, 1.0, 0.0]))
    return scene


def sweep_outcome(scene) -> str:
    """"right", "ambiguous", "wrong" or "refused" (see the module docstring)."""
    return outcome(scene, scene.to_problem(), RIGHT_DEG, RIGHT_DEG)


def outcome(scene, problem: dict, rotation_deg: float, direction_deg: float) -> str:
    """"refused", "ambiguous", or "right" when the estimate's rotation and translation direction
    are within the given degrees of the scene's truth, else "wrong" (a wrong pose returned
    silently)."""
    return judged(scene, problem, rotation_deg, direction_deg)[0]


def judged(scene, problem: dict, rotation_deg: float, direction_deg: float) -> tuple[str, bool]:
    """(outcome, beyond): the outcome, and whether an estimate that is not refused or ambiguous
    is farther from the truth in rotation or translation direction than its own 99 % half-widths
    (`estimation.uncertainty`: noise and the declared K_hat box) say it can be."""
    try:
        est = estimate(problem_from_dict(problem))
    except VsplanError:
        return "refused", False
    if est.ambiguity is not None:
        return "ambiguous", False
    X = scene.X_DC_initial()
    truth_R, truth_t = X.rotation().matrix(), X.translation() / np.linalg.norm(X.translation())
    rotation = np.degrees(np.arccos(np.clip((np.trace(truth_R.T @ est.R_ini) - 1) / 2, -1, 1)))
    direction = np.degrees(np.arccos(np.clip(est.t_ini @ truth_t / np.linalg.norm(est.t_ini), -1, 1)))
    u = est.uncertainty
    beyond = rotation > max(u.rotation_deg, RIGHT_DEG) or direction > max(u.direction_deg, RIGHT_DEG)
    return ("right" if rotation <= rotation_deg and direction <= direction_deg else "wrong"), bool(beyond)


#: The noisy sweep's kinds: (number of points, noise half-width h in pixels).
NOISY_KINDS = {"6 points, 0.02 px": (6, 0.02), "9 points, 0.05 px": (9, 0.05), "9 points, 0.3 px": (9, 0.3),
               "12 points, 0.1 px": (12, 0.1), "20 points, 0.2 px": (20, 0.2), "30 points, 0.3 px": (30, 0.3)}
#: Largest rotation and translation-direction error (degrees) of a right noisy estimate: the
#: ambiguity test's tolerances (vsplan.estimation.ambiguity).
NOISY_RIGHT_DEG = (ROTATION_DEG, DIRECTION_DEG)


def noisy_outcome(n: int, half_width_px: float, seed: int) -> str:
    """"right", "ambiguous", "wrong" or "refused" of a noisy sweep problem (module docstring)."""
    scene = replace(random_scene(n, seed, rotation_deg=60.0), scale_points=None)
    return outcome(scene, scene.to_problem(noise_px=half_width_px, seed=seed), *NOISY_RIGHT_DEG)


@dataclass(frozen=True)
class WideKind:
    """A kind of scene of the wide sweep: `random_scene(n, seed, rotation_deg)` with its points'
    z scaled by `relief` (0: coplanar) and the whole cloud by `size` (a small object far away),
    uniform noise of half-width `half_width_px`, and with `model` its points given as
    `model_points`, the first `unmodeled` rows unknown."""

    n: int
    rotation_deg: float = 40.0
    relief: float = 1.0
    size: float = 1.0
    half_width_px: float = 0.0
    model: bool = False
    unmodeled: int = 0

    def name(self) -> str:
        shape = ("coplanar" if self.relief == 0 else f"relief {self.relief:g}" if self.relief != 1 else "3D")
        extra = "".join([f", {self.rotation_deg:g} deg" if self.rotation_deg != 40 else "",
                         f", size x{self.size:g}" if self.size != 1 else "",
                         f", {self.half_width_px:g} px" if self.half_width_px else ", exact",
                         f", model ({self.n - self.unmodeled} known)" if self.model else ""])
        return f"{self.n} {shape}{extra}"


#: The wide sweep's kinds (--wide-sweep): model-free and with the model, few points to many,
#: coplanar, shallow, small and far, wide rotations, noise-free and noisy.
WIDE_KINDS = ([WideKind(n) for n in (5, 6, 7, 8, 9, 10, 12, 20)]
              + [WideKind(n, rotation_deg=120.0) for n in (6, 8, 9, 12)]
              + [WideKind(n, relief=r) for n, r in ((6, 0.1), (9, 0.1), (12, 0.02), (4, 0.0), (5, 0.0),
                                                   (6, 0.0), (9, 0.0))]
              + [WideKind(n, rotation_deg=60.0, half_width_px=h) for n, h in ((6, 0.05), (7, 0.05), (8, 0.1),
                                                                             (10, 0.1), (12, 0.5), (15, 1.0))]
              + [WideKind(n, relief=r, half_width_px=h) for n, r, h in ((9, 0.0, 0.1), (12, 0.0, 0.5), (9, 0.1, 0.1),
                                                                        (20, 0.05, 0.3))]
              + [WideKind(n, relief=r, half_width_px=h, model=True) for n in (4, 5, 6, 9)
                 for r in (1.0, 0.0) for h in (0.0, 1.0)]
              + [WideKind(n, relief=r, size=f, half_width_px=h, model=True)
                 for n, f, h in ((4, 0.2, 0.5), (6, 0.2, 1.0), (9, 0.1, 1.0), (4, 0.1, 0.0)) for r in (0.0, 1.0)]
              + [WideKind(9, half_width_px=h, model=True, unmodeled=m) for m, h in ((3, 0.0), (4, 1.0))])


def wide_outcome(kind: WideKind, seed: int) -> tuple[str, bool]:
    """(outcome, beyond its own bound) of a wide-sweep scene (`judged`); a pose beyond the
    tolerances but within its own bound is "covered"."""
    scene = random_scene(kind.n, seed, rotation_deg=kind.rotation_deg)
    scene = replace(scene, points_W=scene.points_W * np.array([1.0, 1.0, kind.relief]) * kind.size,
                    scale_points=None, model=kind.model)
    problem = scene.to_problem(noise_px=kind.half_width_px, seed=seed)
    if kind.unmodeled:
        problem["model_points"][:kind.unmodeled] = [None] * kind.unmodeled
    verdict, beyond = judged(scene, problem, *(NOISY_RIGHT_DEG if kind.half_width_px else (RIGHT_DEG, RIGHT_DEG)))
    return ("covered" if verdict == "wrong" and not beyond else verdict), beyond


def wide_sweep(seeds: int, first: int = 0) -> None:
    """Prints the wide sweep's counts per kind, the estimates beyond their own bound, and the
    seeds of the wrong ones."""
    outcomes = ("right", "covered", "ambiguous", "wrong", "refused")
    print(f"{'scenes':44s}" + "".join(f"{o:>10s}" for o in outcomes) + f"{'beyond':>8s}")
    for kind in WIDE_KINDS:
        found = {seed: wide_outcome(kind, seed) for seed in range(first, first + seeds)}
        verdicts = [o for o, _ in found.values()]
        wrong = [seed for seed, (o, _) in found.items() if o == "wrong"]
        print(f"{kind.name():44s}" + "".join(f"{verdicts.count(o):10d}" for o in outcomes)
              + f"{sum(b for _, b in found.values()):8d}" + (f"   wrong: seeds {wrong}" if wrong else ""), flush=True)


def noisy_sweep(seeds: int, first: int = 0) -> None:
    """Prints the noisy sweep's counts per kind (scenes first, ..., first + seeds - 1)."""
    outcomes = ("right", "ambiguous", "wrong", "refused")
    print(f"{'scenes':18s}" + "".join(f"{o:>10s}" for o in outcomes))
    for name, (n, half_width_px) in NOISY_KINDS.items():
        counts = [noisy_outcome(n, half_width_px, seed) for seed in range(first, first + seeds)]
        print(f"{name:18s}" + "".join(f"{counts.count(o):10d}" for o in outcomes))


def sweep(seeds: int, first: int = 0) -> None:
    """Prints the noise-free sweep's counts per scene kind (scenes first, ..., first + seeds - 1)."""
    outcomes = ("right", "ambiguous", "wrong", "refused")
    print(f"{'scenes':18s}" + "".join(f"{o:>10s}" for o in outcomes))
    for name in ("5 points", "6 points", "7 points", "12 planar points"):
        counts = [sweep_outcome(sweep_scene(name, seed)) for seed in range(first, first + seeds)]
        print(f"{name:18s}" + "".join(f"{counts.count(o):10d}" for o in outcomes))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--cases", nargs="*", default=list(CASES), choices=CASES)
    parser.add_argument("--save", type=Path, help="write the verdicts (and times) to this JSON file")
    parser.add_argument("--compare", type=Path, help="compare the verdicts with this JSON file")
    parser.add_argument("--tol", type=float, default=1e-6)
    parser.add_argument("--sweep", action="store_true", help="the noise-free correctness sweep instead")
    parser.add_argument("--noisy-sweep", action="store_true", help="the noisy ground-truth sweep instead")
    parser.add_argument("--wide-sweep", action="store_true", help="the wide ground-truth sweep instead")
    parser.add_argument("--cpu", action="store_true", help="time this process's CPU time, not wall time")
    parser.add_argument("--first-seed", type=int, default=0,
                        help="first scene of --sweep, --noisy-sweep and --wide-sweep (default 0; e.g. 1000 for "
                             "scenes not yet seen)")
    args = parser.parse_args()
    if args.sweep:
        sweep(args.seeds, args.first_seed)
        return
    if args.noisy_sweep:
        noisy_sweep(args.seeds, args.first_seed)
        return
    if args.wide_sweep:
        wide_sweep(args.seeds, args.first_seed)
        return
    verdicts, times = run(args.seeds, tuple(args.cases), CLOCK["cpu" if args.cpu else "wall"])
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
