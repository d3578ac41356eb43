"""The paper's figures (§4), as functions that plan and return matplotlib figures.

Shared by the notebooks and scripts/make_figures.py, so both show the same thing.
"""

from __future__ import annotations

from collections.abc import Callable

from vsplan.examples import example_path
from vsplan.plans import Plan
from vsplan.planner import plan
from vsplan.plots.plan import plot_plan
from vsplan.problem import Problem, load_problem, with_planner


def plans_by_degree(problem: Problem, degrees: tuple[int, ...]) -> dict[int, Plan]:
    """Plan the same problem with several translation degrees."""
    return {d: plan(with_planner(problem, translation_degree=d)) for d in degrees}


def degree_comparison(example: str, low: int, high: int):
    """The shipped example planned at two degrees, drawn with the lower one for comparison.

    Returns:
        (figure, {degree: plan}, problem).
    """
    problem = load_problem(example_path(example))
    plans = plans_by_degree(problem, (low, high))
    compare = [(plans[low], f"degree {low} ({plans[low].status})")]
    figure = plot_plan(plans[high], problem, compare=compare)
    return figure, plans, problem


def fig1():
    """Paper Fig. 1: the dice, one sphere; the straight line (degree 1) against degree 2."""
    return degree_comparison("fig1", 1, 2)


def fig3():
    """Paper Fig. 3: three obstacles; degree 2 against degree 3."""
    return degree_comparison("fig3", 2, 3)


def simulated_fig2(out_dir, fast: bool = False,
                   on_run: Callable[[str], None] | None = None) -> dict:
    """Paper Fig. 2 in simulation: the certified plan tracked from rendered images by the arm,
    and classic IBVS to the taught image (no plan) on the same scene and arm. With `fast`, both
    use the free-flying camera with analytic projection instead (for quick runs under test).

    Args:
        out_dir: folder for the two runs (out_dir/plan, out_dir/ibvs).
        fast: free-flying camera and analytic projection instead of the arm and the renderer.
        on_run: called with each run's label before it starts (progress reports).

    Returns:
        {"plan": Run, "ibvs": Run}, read back from out_dir/plan and out_dir/ibvs.
    """
    import copy
    from pathlib import Path

    import yaml

    from vsplan.plots.runs import load_run
    from vsplan.sim.scenario import shipped_scenarios
    from vsplan.sim.simulation import simulate

    base = yaml.safe_load(Path(shipped_scenarios()["fig2"]).read_text())
    if fast:
        base["robot"]["mode"] = "free"
    ibvs = copy.deepcopy(base)
    ibvs["controller"]["reference"] = "goal"
    ibvs["controller"].pop("tracking_time_s", None)
    runs = {}
    for key, scenario, label in (("plan", base, "plan + tracking"), ("ibvs", ibvs, "classic IBVS")):
        folder = Path(out_dir) / key
        if on_run is not None:
            on_run(label)
        simulate(scenario, folder)
        runs[key] = load_run(folder, label)
    return runs
