"""Batch statistics and report (vsplan.batch.stats, report, plots): the Wilson interval against
known values, failure groups from structured fields, the terminal summary's counts, the
ambiguous-pose column from the estimate's warning codes, figures as Figure objects."""

from __future__ import annotations

import math

import pytest
from matplotlib.figure import Figure

from vsplan.batch import config_from_dict
from vsplan.batch.plots import plot_distributions, plot_rates
from vsplan.batch.report import format_summary, markdown, rate_in_words, summarize
from vsplan.batch.run import execute, plan_columns, plan_failure, plan_scenario
from vsplan.batch.sampling import make_run
from vsplan.batch.stats import group_value, rate, wilson
from vsplan.plans import plan_from_dict
from vsplan.sim.scenario import resolve, scenario_from_dict

PLANNING = {"format": 1, "name": "planning", "base": "fig2_free", "runs": 12, "seed": 5,
            "closed_loop": False}


def test_wilson_interval_known_values():
    # 5 of 10: centre 0.5, half-width 1.96 sqrt(0.025 + 0.0096) / 1.384 (Wilson 1927)
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.236593090512564, abs=1e-12)
    assert hi == pytest.approx(0.763406909487436, abs=1e-12)
    # the Fig. 2 Monte-Carlo's success rate in docs/batch.md: 556/1000 -> 52.5-58.7 %
    lo, hi = wilson(556, 1000)
    assert (round(100 * lo, 1), round(100 * hi, 1)) == (52.5, 58.7)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0
    assert all(math.isnan(v) for v in wilson(0, 0))


def test_uniform_parameters_group_by_bin_center():
    config = config_from_dict({**PLANNING, "sample": {"noise_px": {"uniform": [0, 2]}}})
    assert [group_value(config, "noise_px", v) for v in (0.0, 0.39, 0.41, 1.99, 2.0)] == \
        pytest.approx([0.2, 0.2, 0.6, 1.8, 1.8])


def _failing(run_id: int, outcome: str, kind: str | None, index: int | None = None) -> dict:
    return {"run_id": run_id, "outcome": outcome, "failure_kind": kind, "failure_index": index,
            "certified": outcome == "failed", "success": False, "reason": f"reason of run {run_id}"}


def test_failures_group_by_kind_and_index_and_the_terminal_summary_lists_them_all():
    config = config_from_dict({**PLANNING, "closed_loop": True, "runs": 20})
    rows = ([_failing(i, "failed", "goal_missed") for i in range(5)]
            + [_failing(5, "failed", "features_lost"), _failing(6, "failed", "obstacle_touched")]
            + [_failing(i, "not_certified", "obstacle", 0) for i in (7, 8)]
            + [_failing(9, "not_certified", "visibility", 5)]
            + [{"run_id": i, "outcome": "success", "certified": True, "success": True, "reason": None}
               for i in range(10, 20)])
    s = summarize(config, rows)
    assert [(g["label"], g["runs"], g["example_run"]) for g in s["failures"]] == [
        ("failed: goal not reached within tolerance", 5, 0), ("not_certified: obstacle 0", 2, 7),
        ("failed: feature(s) lost", 1, 5), ("failed: obstacle touched (camera center)", 1, 6),
        ("not_certified: visibility of point 5", 1, 9)]
    text = format_summary(s, "out/x", ran=1, wall_s=2.0, workers=1)
    assert "20 of 20 runs (1 run now in 2.0 s on 1 Dask worker)" in text
    assert "#" not in text
    for label, runs in (("goal not reached within tolerance", "5 runs"), ("obstacle 0", "2 runs"),
                        ("feature(s) lost", "1 run"), ("visibility of point 5", "1 run")):
        assert any(label in line and runs in line for line in text.splitlines()), label
    assert "| not_certified: obstacle 0 | 2 | run 7: reason of run 7 |" in markdown(s)
    # more groups than shown: the rest is counted, not dropped
    rows += [_failing(20 + k, "error", f"Error{k}") for k in range(3)]
    text = format_summary(summarize(config_from_dict({**PLANNING, "runs": 23}), rows), "o", 23, 1.0, 0)
    assert "and 2 more groups of 2 runs" in text and "(23 runs now in 1.0 s on this process)" in text


def test_plan_failure_is_the_first_failed_check():
    checks = [{"name": "visibility of point 1", "kind": "visibility", "passed": True, "index": 1},
              {"name": "depth of point 3", "kind": "depth", "passed": False, "index": 3},
              {"name": "obstacle 0", "kind": "obstacle", "passed": False, "index": 0}]
    assert plan_failure(checks) == ("depth", 3)
    assert plan_failure(checks[:1]) == ("no_certificate", None)
    assert plan_failure([{"kind": "obstacle", "passed": False}]) == ("obstacle", None)


def test_an_uncertified_run_records_the_failed_constraint():
    """Sphere radius 7 cm: the initial camera is 11.5 mm from it, inside the 20 mm clearance
    (the plan's reason says so in words; the row says it in fields)."""
    config = config_from_dict({**PLANNING, "sample": {"obstacle_radius_m": 0.07}})
    row = execute(config, 0)
    assert row["outcome"] == "not_certified" and row["failure_kind"] == "obstacle"
    assert row["failure_index"] == 0  # the plan's failed check carries the obstacle's index


@pytest.fixture(scope="module")
def fig2_plan():
    run = make_run(config_from_dict(PLANNING), 0)
    resolved = resolve(scenario_from_dict(run.scenario, name=run.scenario["name"]))
    return plan_scenario(resolved), resolved


@pytest.mark.parametrize("warnings, assumptions, expected", [
    (["ambiguous_pose"], [], True),
    (["poor_fit", "ambiguous_pose"], [], True),
    ([], ["ambiguous pose: a distinct pose fits almost as well"], False),  # text is not read
    (None, ["ambiguous pose: a distinct pose fits almost as well"], False),
])
def test_ambiguous_pose_comes_from_the_warning_codes(fig2_plan, warnings, assumptions, expected):
    plan, resolved = fig2_plan
    data = plan.to_dict()
    data["estimation"] = {**data["estimation"], "assumptions": assumptions}
    if warnings is None:
        data["estimation"].pop("warnings", None)
    else:
        data["estimation"]["warnings"] = warnings
    assert plan_columns(plan_from_dict(data), resolved)["ambiguous_pose"] is expected


def test_plots_are_figure_objects():
    config = config_from_dict({**PLANNING, "closed_loop": True, "sample": {"noise_px": {"levels": [0.0, 1.0]}}})
    rows = [{"run_id": i, "noise_px": float(i % 2), "outcome": "success" if i % 3 else "failed",
             "certified": True, "success": bool(i % 3), "final_translation_error_m": 1e-4 * (i + 1),
             "depth_ratio": 0.5 + 0.05 * i, "plan_total_ms": 100.0 + i, "task_wall_s": 0.2}
            for i in range(8)]
    summary = summarize(config, rows)
    rates, distributions = plot_rates(config, summary, rows), plot_distributions(config, rows)
    assert isinstance(rates, Figure) and isinstance(distributions, Figure)
    lines = rates.axes[0].get_lines()
    assert len(rates.axes) == 2 and lines  # certified and success panels, one point per level
    assert list(lines[0].get_xdata()) == [0.0, 1.0]


def test_a_rate_over_no_run_reads_as_none_not_nan():
    """Success of certified runs when nothing is certified (a batch whose every estimate is
    ambiguous) is "none (0/0)", not "nan %"; other rates keep their counts and interval."""
    rows = [{"certified": False}] * 3  # Wilson: 0/3 has upper bound z^2 / (3 + z^2) = 0.5615
    assert rate_in_words(rate([], "certified")) == "none (0/0)"
    assert rate_in_words(rate(rows, "certified"), interval=True) == "0.0 % (0/3; 95 % CI 0.0-56.1 %)"
    assert rate_in_words(rate([{"ok": True}, {"ok": False}], "ok")) == "50.0 % (1/2)"
    assert rate_in_words(None) == "-"
