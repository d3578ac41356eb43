"""Planner benchmark: estimate / build / solve / verify on the Fig. 1 problem and on a grid of
n points x translation degree, against the straightforward Drake formulation; with --rotation,
the freed rotation (gamma >= 2) on the shipped corner examples and a grid of corner turns.

    python scripts/benchmark_planner.py [--quick] [--match fig1] [--objective feasibility] [--out docs/benchmark_planner.json]
    python scripts/benchmark_planner.py --rotation [--out docs/benchmark_rotation.json]
    python scripts/benchmark_planner.py --fig2 [--runs 200] [--out docs/benchmark_fig2.json]

"vsplan" is `vsplan.plan` end to end (medians after one warm-up run). "straightforward" builds
the same constraint polynomials as symbolic `Polynomial`s and adds one `NewSosPolynomial` (u)
plus one `AddSosConstraint` (h - a(1 - a) u) per constraint, all in one SDP with the same
objective; its end-to-end time is estimate + steps x (build + solve of that SDP) + verify, and
the ratio compares the two end-to-end times. --objective plans every case with that
`planner.objective` (default: each problem's own, `shortest`; `feasibility` is the paper's
problem, one certified program per detour side).

--fig2 times `vsplan.plan` (each run once, after one warm-up) on the first `--runs` runs of the
Fig. 2 Monte-Carlo batches `fig2_montecarlo` (model-free, vsplan's defaults: the estimate and its
ambiguity verdict), `fig2_montecarlo_paper` (model-free, planned for the estimate) and
`fig2_montecarlo_model` (the dice given as the model): each run's problem is built as the batch builds it (vsplan.batch: taught
views with the run's noise and K_hat), and only the planning is timed. It prints the median and
95th percentile of the plan's total and of its estimate (wall), of the process's CPU time per
plan, and the statuses.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
from pydrake.solvers import MathematicalProgram
from scipy.optimize import minimize
from pydrake.symbolic import Polynomial, Variables
from tqdm import tqdm

from vsplan.constraints import TrajectoryData, camera_frame_polynomials, image_corrections, image_numerators
from vsplan.errors import VsplanError
from vsplan.examples import corner_reach_scene, corner_turn_scene, example_path, fig1_scene, random_scene
from vsplan.planner import plan
from vsplan.planner.convex_step import add_objective
from vsplan.planner.planning import fixed_families, optimize, start_planning
from vsplan.planner.separation import OBSTACLE_PIECES, initial_separation, obstacle_families
from vsplan.planner.rotation_scp import ROTATION_WEIGHT, START, free_rotation
from vsplan.polynomials import evaluate
from vsplan.trajectory import RotationFamily, line_decision_vector, path_energy_matrix
from vsplan.verification import verify
from vsplan.problem import load_problem, problem_from_dict, with_planner


def vsplan_timings(problem, reps: int) -> dict:
    plan(problem)  # warm-up
    runs, cpu = [], []
    for _ in range(reps):
        start = time.process_time()
        runs.append(plan(problem))
        cpu.append(1e3 * (time.process_time() - start))
    out = {k: statistics.median(r.timings_ms[k] for r in runs) for k in runs[0].timings_ms}
    out["cpu"] = statistics.median(cpu)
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


def rotation_row(name: str, problem, degree: int) -> dict:
    """One freed-rotation case: gamma = 1 status, then plan() with rotation_degree = degree end to
    end (programs solved, total and per program) and the accepted sequential steps."""
    one = plan(with_planner(problem, rotation_degree=1))
    t0 = time.perf_counter()
    freed = plan(with_planner(problem, rotation_degree=degree))
    total = time.perf_counter() - t0
    run = start_planning(problem)  # the accepted steps of the same path as plan()'s
    status, _, x, _ = optimize(run)
    _, rot = free_rotation(run, degree, x if status == "certified" else None)
    return {"case": name, "gamma_1": one.status, "gamma": degree, "status": freed.status,
            "programs": freed.solver["steps"], "accepted": sum(it.detail != START for it in rot.iterates),
            "total_ms": 1e3 * total, "per_program_ms": 1e3 * total / max(1, freed.solver["steps"])}


def rotation_cases() -> list[tuple[str, object]]:
    """The shipped corner examples, a grid of corner turns (turn angle x target shift) and eight
    random corner reaches (the camera displaced 1-2 cm in a random direction, the target up to 20 px nearer the center, translation degree
    2); cases whose views leave the image are skipped (and said so)."""
    cases = [(name, load_problem(example_path(name))) for name in ("corner_turn", "corner_reach")]
    for turn in (0.5, 0.6, 0.7, 0.8, 0.9):
        for shift in (-40.0, -30.0, -20.0, -10.0, 0.0):
            name = f"turn {turn:g} pi, target {-shift:g} px nearer the center"
            try:
                cases.append((name, problem_from_dict(corner_turn_scene(shift, turn * np.pi).to_problem())))
            except VsplanError as exc:
                print(f"skipped {name}: {exc}")
    rng = np.random.default_rng(0)
    for k in range(12):  # random 1-2 cm camera displacements in a box 4 mm wider than the segment
        shift = rng.normal(size=3)
        shift *= rng.uniform(0.01, 0.02) / np.linalg.norm(shift)
        corner = rng.uniform(-20.0, 0.0)
        name = f"reach {k}: {np.round(100 * shift, 1).tolist()} cm, target {-corner:.0f} px in"
        try:
            cases.append((name, problem_from_dict(corner_reach_scene(tuple(shift), corner_shift_px=corner).to_problem())))
        except VsplanError as exc:
            print(f"skipped {name}: {exc}")
    return cases


#: Abscissae at which the NLP baseline imposes the constraints.
NLP_SAMPLES = np.linspace(0.0, 1.0, 41)


def sampled_slacks(problem, points_D, translation, rotation) -> np.ndarray:
    """Image margins minus margin_px (px) and depths minus min_depth at NLP_SAMPLES, and the
    workspace slacks there: the sampled constraints of the NLP baseline (>= 0 wanted)."""
    traj = TrajectoryData(translation, np.zeros((translation.size, 0)), rotation)
    f, _ = camera_frame_polynomials(traj, problem.intrinsics, points_D)
    g = image_numerators(f, image_corrections(f, problem.points_initial, problem.points_desired))
    fa, ga = evaluate(f, NLP_SAMPLES, axis=1), evaluate(g, NLP_SAMPLES, axis=1)  # (K, n, 3), (K, n, 2)
    p = ga / fa[..., 2:3]
    screen = problem.screen
    o = problem.planner
    margins = np.concatenate([(p - screen[:, 0]).ravel(), (screen[:, 1] - p).ravel()]) - o.margin_px
    r = evaluate(rotation, NLP_SAMPLES)
    depths = (fa[..., 2] / np.sum(r * r, axis=1)[:, None]).ravel() - o.min_depth
    t = evaluate(translation, NLP_SAMPLES)
    work = [(t - np.asarray(h.origin)) @ np.asarray(h.direction) - h.distance for h in problem.workspace]
    return np.concatenate([margins / 100.0, depths, *work])


def energy(degree: int, coefficients: np.ndarray) -> float:
    """int_0^1 ||c'(a)||^2 da of a polynomial curve (trajectory.path_energy_matrix)."""
    return float(np.einsum("kl,kd,ld->", path_energy_matrix(degree), coefficients, coefficients))


def nlp_baseline(problem, degree: int) -> dict:
    """One non-convex NLP on sampled constraints (scipy SLSQP, finite-difference gradients) over
    the same (x, y) with the same objective, from the straight line; success = the exact
    verification of its answer passes."""
    run = start_planning(problem)
    family = RotationFamily(run.traj.rotation[0], run.traj.rotation.sum(axis=0), degree)
    n_x = run.family.n_free
    z0 = np.concatenate([line_decision_vector(run.family), line_decision_vector(family)])

    def parts(z):
        return run.family.coefficients(z[:n_x]), family.coefficients(z[n_x:])

    def cost(z):  # the planner's path energies (squared lengths: smooth where a length is zero)
        t, r = parts(z)
        return energy(run.family.degree, t) + ROTATION_WEIGHT * energy(degree, r)

    t0 = time.perf_counter()
    result = minimize(cost, z0, method="SLSQP", options={"maxiter": 200},
                      constraints=[{"type": "ineq", "fun": lambda z: sampled_slacks(problem, run.est.points_D, *parts(z))}])
    elapsed = time.perf_counter() - t0
    check = verify(problem, run.est.points_D, *parts(result.x))
    worst = check.worst("visibility")
    return {"nlp_success": bool(check.passed), "nlp_ms": 1e3 * elapsed, "nlp_iterations": int(result.nit),
            "nlp_min_image_margin_px": None if worst is None else worst.value, "nlp_message": result.message}


def rotation_benchmark(out: Path | None) -> None:
    rows = [rotation_row(name, problem, degree) | nlp_baseline(problem, degree)
            for name, problem in tqdm(rotation_cases(), desc="rotation") for degree in (2, 3)]
    head = (f"{'case':<44}{'gamma=1':>12}{'gamma':>6}{'status':>12}{'programs':>9}{'accepted':>9}{'total':>9}"
            f"{'/prog':>8} | {'nlp ok':>7}{'nlp it':>7}{'nlp ms':>8}{'nlp px':>8}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['case']:<44}{r['gamma_1']:>12}{r['gamma']:>6}{r['status']:>12}{r['programs']:>9}"
              f"{r['accepted']:>9}{r['total_ms']:>9.0f}{r['per_program_ms']:>8.1f} | {r['nlp_success']!s:>7}"
              f"{r['nlp_iterations']:>7}{r['nlp_ms']:>8.0f}{r['nlp_min_image_margin_px'] or float('nan'):>8.2f}")
    print("times in ms (one run each); programs = convex programs solved, gamma = 1 ones included; "
          "accepted = accepted sequential steps (the certified gamma = 1 start not counted); nlp = one "
          "SLSQP on constraints sampled at 41 abscissae, ok = its answer passes the exact verification, "
          "px = its exact smallest image margin")
    if out:
        out.write_text(json.dumps(rows, indent=2) + "\n")


FIG2_BATCHES = ("fig2_montecarlo", "fig2_montecarlo_paper", "fig2_montecarlo_model")


def fig2_problems(batch: str, runs: int):
    """The problems of the batch's first `runs` runs, built as vsplan.batch.run builds them."""
    from vsplan.batch.config import load_config
    from vsplan.batch.sampling import make_run
    from vsplan.sim.scenario import resolve, scenario_from_dict
    from vsplan.sim.simulation import make_problem
    from vsplan.sim.teach import teach_free

    config = load_config(batch)
    for index in range(runs):
        run = make_run(config, index)
        r = resolve(scenario_from_dict(run.scenario, name=run.scenario["name"]))
        desired = teach_free(r.points_W, r.K, r.image_size, r.X_WC_desired, "desired")
        initial = teach_free(r.points_W, r.K, r.image_size, r.X_WC_initial, "initial")
        yield problem_from_dict(make_problem(r, desired.features_px, initial.features_px), name=r.spec.name)


def fig2_benchmark(runs: int, out: Path | None) -> None:
    """Planning time over the Fig. 2 Monte-Carlo batches (median, 95th percentile)."""
    rows = []
    for batch in FIG2_BATCHES:
        problems = list(fig2_problems(batch, runs))
        plan(problems[0])  # warm-up
        plans, cpu = [], []
        for problem in tqdm(problems, desc=batch, unit="run"):
            start = time.process_time()
            plans.append(plan(problem))
            cpu.append(1e3 * (time.process_time() - start))
        total = [p.timings_ms["total"] for p in plans]
        est = [p.timings_ms["estimate"] for p in plans]
        statuses = {s: sum(p.status == s for p in plans) for s in sorted({p.status for p in plans})}
        rows.append({"batch": batch, "runs": len(plans), "total_median_ms": float(np.median(total)),
                     "total_p95_ms": float(np.percentile(total, 95)), "total_max_ms": float(np.max(total)),
                     "estimate_median_ms": float(np.median(est)), "estimate_p95_ms": float(np.percentile(est, 95)),
                     "cpu_median_ms": float(np.median(cpu)), "cpu_p95_ms": float(np.percentile(cpu, 95)),
                     "statuses": statuses})
    print(f"{'batch':<24}{'runs':>6}{'median':>9}{'p95':>9}{'max':>9}{'est med':>9}{'est p95':>9}"
          f"{'cpu med':>9}{'cpu p95':>9}  statuses")
    for r in rows:
        print(f"{r['batch']:<24}{r['runs']:>6}{r['total_median_ms']:>9.1f}{r['total_p95_ms']:>9.1f}"
              f"{r['total_max_ms']:>9.1f}{r['estimate_median_ms']:>9.1f}{r['estimate_p95_ms']:>9.1f}"
              f"{r['cpu_median_ms']:>9.1f}{r['cpu_p95_ms']:>9.1f}  {r['statuses']}")
    print("plan() wall times in ms, each run once; est = the estimate's share; cpu = the process's CPU "
          "time of the whole plan() (steadier on a shared machine)")
    if out:
        out.write_text(json.dumps(rows, indent=2) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions, no 144-point straightforward run")
    parser.add_argument("--rotation", action="store_true", help="the freed-rotation benchmark instead")
    parser.add_argument("--fig2", action="store_true", help="planning time over the Fig. 2 Monte-Carlo instead")
    parser.add_argument("--runs", type=int, default=200, help="runs of each Fig. 2 batch (--fig2)")
    parser.add_argument("--out", type=Path, help="write the results as JSON")
    parser.add_argument("--match", default="", help="only the cases whose name contains this text")
    parser.add_argument("--objective", choices=("shortest", "feasibility"),
                        help="plan every case with this planner.objective")
    args = parser.parse_args()
    if args.fig2:
        fig2_benchmark(args.runs, args.out)
        return
    if args.rotation:
        rotation_benchmark(args.out)
        return
    reps = 5 if args.quick else 21
    cases = [("fig1 (9 points, degree 2, 1 sphere)", problem_from_dict(fig1_scene().to_problem()))]
    d = fig1_scene().to_problem()
    d["obstacles"] = []
    cases.append(("fig1 without the sphere (9 points, degree 2)", problem_from_dict(d)))
    cases += [(f"random {n} points, degree {deg}", grid_problem(n, deg)) for n in (9, 36, 144) for deg in (2, 4, 6)]
    if args.objective:
        cases = [(name, with_planner(problem, objective=args.objective)) for name, problem in cases]
    rows = []
    for name, problem in tqdm([c for c in cases if args.match in c[0]], desc="benchmark", unit="case"):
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
            f"{'total':>8}{'cpu':>8} | {'plain b':>9}{'plain s':>9}{'plain tot':>10}{'ratio':>7}")
    print(head)
    print("-" * len(head))
    for r in rows:
        plain = (f"{r['straightforward_build_ms']:>9.1f}{r['straightforward_solve_ms']:>9.1f}"
                 f"{r['straightforward_total_ms']:>10.1f}{r['ratio']:>7.1f}" if "ratio" in r
                 else f"{'-':>9}{'-':>9}{'-':>10}{'-':>7}")
        print(f"{r['case']:<46}{r['status']:>11}{r['steps']:>6}{r['estimate']:>8.1f}{r['build']:>8.1f}"
              f"{r['solve']:>8.1f}{r['verify']:>8.1f}{r['total']:>8.1f}{r['cpu']:>8.1f} | {plain}")
    print("times in ms (medians); cpu = the process's CPU time of plan() (steadier on a shared machine); "
          "plain b / s = build / solve of one straightforward SDP with every constraint; plain tot = "
          "estimate + steps x (b + s) + verify; ratio = plain tot / total")


if __name__ == "__main__":
    main()
