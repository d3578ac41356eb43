"""Shared fixtures: the known-answer problems of vsplan.examples."""

import os

import pytest
from hypothesis import settings

# CI runs the same examples every time; locally hypothesis explores new ones.
settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")

from vsplan.examples import fig1_scene
from vsplan.problem import problem_from_dict


@pytest.fixture(scope="session")
def fig1_problem():
    return problem_from_dict(fig1_scene().to_problem(), name="fig1")


@pytest.fixture(scope="session")
def fig1_plan(fig1_problem):
    from vsplan.planner import plan
    return plan(fig1_problem)
