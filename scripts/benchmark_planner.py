"""Planner benchmark: estimate / build / solve / verify on the Fig. 1 problem and on a grid of
n points x translation degree, against the straightforward Drake formulation.

    python scripts/benchmark_planner.py [--quick] [--out docs/benchmark_planner.json]

"vsplan" is `vsplan.plan` end to end (medians after one warm-up run). "straightforward" builds
the same constraint polynomials as symbolic `Polynomial`s and adds one `NewSosPolynomial` (u)
plus one `AddSosConstraint` (h - a(1 - a) u) per constraint, all in one SDP with the same
objective; its end-to-end time is estimate + steps x (build + solve of that SDP) + verify, and
the ratio compares the two end-to-end times.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
from pydrake.solvers import MathematicalProgram
from pydrake.symbolic import Polynomial, Variables
from tqdm import tqdm

from vsplan.examples import fig1_scene, random_scene
from vsplan.planner import plan
from vsplan.planner.convex_step import add_objective
from vsplan.planner.planning import fixed_families, start_planning
from vsplan.planner.separation import OBSTACLE_PIECES, initial_separation, obstacle_families
from vsplan.problem import problem_from_dict, with_planner


def vsplan_timings(problem, reps: int) -> dict:
    plan(problem)  # warm-up
    runs = [plan(problem) for _ in range(reps)]
    out = {k: statistics.median(r.timings_ms[k] for r in runs) for k in runs[0].timings_ms}
    out["status"] = runs[-1].status
    out["steps"] = runs[-1].solver["steps"]
    out["certificates"] = runs[-1].solver.get("certificates", {})
    return out


def first_step(problem):
    """The planner's first convex step: run state and its constraint families."""
    run = start_planning(problem)
    families = fixed_families(run)
    if problem.obstacles:
        normals, breaks = initial_separation(run, OBSTACLE_PIECES[0], 0)
        families += obstacle_families(run, normals, breaks)
    return run, families


def straightforward_step_ms(problem, reps: int) -> tuple[float, float]:
    run, families = first_step(problem)
    build, solve = [], []
    for _ in range(reps + 1):
        t0 = time.perf_counter()
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(run.traj.n_free, "x")
        a = prog.NewIndeterminates(1, "a")[0]
        indeterminates = Variables([a])
        weight = Polynomial(a * (1 - a), indeterminates)
        for fam in families:
            m = (fam.degree + 1) // 2
            powers = np.array([a ** k for k in range(fam.degree + 1)])
            for i in range(len(fam)):
                coefficients = fam.offset[i] + fam.gain[i] @ x
                h = Polynomial(powers @ coefficients, indeterminates)
                if m >= 1:
                    u, _ = prog.NewSosPolynomial(indeterminates, 2 * m - 2)
                    h = h - weight * u
                prog.AddSosConstraint(h)
        add_objective(prog, x, run)
        t1 = time.perf_counter()
        result, _ = run.solver.solve(prog)
        t2 = time.perf_counter()
        assert result.is_success(), result.get_solution_result()
        build.append(t1 - t0)
        solve.append(t2 - t1)
    return 1e3 * statistics.median(build[1:]), 1e3 * statistics.median(solve[1:])


def grid_problem(n: int, degree: int):
    scene = random_scene(n, seed=n)
    scene.scale_points = None
    return with_planner(problem_from_dict(scene.to_problem(), name=f"random-{n}"), translation_degree=degree)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions, no 144-point straightforward run")
    parser.add_argument("--out", type=Path, help="write the results as JSON")
    args = parser.parse_args()
    reps = 5 if args.quick else 21
    cases = [("fig1 (9 points, degree 2, 1 sphere)", problem_from_dict(fig1_scene().to_problem()))]
    d = fig1_scene().to_problem()
    d["obstacles"] = []
    cases.append(("fig1 without the sphere (9 points, degree 2)", problem_from_dict(d)))
    cases += [(f"random {n} points, degree {deg}", grid_problem(n, deg)) for n in (9, 36, 144) for deg in (2, 4, 6)]
    rows = []
    for name, problem in tqdm(cases, desc="benchmark", unit="case"):
        large = problem.n_points >= 144
        r = max(3, reps // (7 if large else 1))
        row = {"case": name, **vsplan_timings(problem, r)}
        if not (args.quick and large):
            b, s = straightforward_step_ms(problem, max(2, r // 3))
            row["straightforward_build_ms"], row["straightforward_solve_ms"] = b, s
            row["straightforward_total_ms"] = row["estimate"] + row["steps"] * (b + s) + row["verify"]
            row["ratio"] = row["straightforward_total_ms"] / row["total"]
        rows.append(row)
    print_table(rows)
    if args.out:
        args.out.write_text(json.dumps(rows, indent=2) + "\n")


def print_table(rows: list[dict]) -> None:
    head = (f"{'case':<46}{'status':>11}{'steps':>6}{'estim':>8}{'build':>8}{'solve':>8}{'verify':>8}"
            f"{'total':>8} | {'plain b':>9}{'plain s':>9}{'plain tot':>10}{'ratio':>7}")
    print(head)
    print("-" * len(head))
    for r in rows:
        plain = (f"{r['straightforward_build_ms']:>9.1f}{r['straightforward_solve_ms']:>9.1f}"
                 f"{r['straightforward_total_ms']:>10.1f}{r['ratio']:>7.1f}" if "ratio" in r
                 else f"{'-':>9}{'-':>9}{'-':>10}{'-':>7}")
        print(f"{r['case']:<46}{r['status']:>11}{r['steps']:>6}{r['estimate']:>8.1f}{r['build']:>8.1f}"
              f"{r['solve']:>8.1f}{r['verify']:>8.1f}{r['total']:>8.1f} | {plain}")
    print("times in ms (medians); plain b / s = build / solve of one straightforward SDP with every "
          "constraint; plain tot = estimate + steps x (b + s) + verify; ratio = plain tot / total")


if __name__ == "__main__":
    main()
