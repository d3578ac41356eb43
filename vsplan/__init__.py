"""vsplan: certified trajectory planning for visual servoing (Chesi, ICINCO 2009), on Drake.

Public API:
    load_problem(path) -> Problem      read and validate a problem file
    problem_from_dict(d) -> Problem    validate a problem dictionary
    plan(problem) -> Plan              estimate, certify and verify a camera trajectory
    load_plan(path) -> Plan            read a plan file
"""

from importlib.metadata import PackageNotFoundError, version

from vsplan.errors import VsplanError
from vsplan.plans import Plan, load_plan, plan_from_dict
from vsplan.planner import plan
from vsplan.problem import PlannerOptions, Problem, load_problem, problem_from_dict, save_problem

__all__ = ["Plan", "PlannerOptions", "Problem", "VsplanError", "load_plan", "load_problem", "plan",
           "plan_from_dict", "problem_from_dict", "save_problem"]
try:
    __version__ = version("vsplan")  # the one source: pyproject.toml's [project] version
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"
