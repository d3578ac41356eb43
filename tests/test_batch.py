"""Batch studies (vsplan.batch*): config validation, deterministic generation, the result table,
Dask runs on a 2-worker LocalCluster, resume after an interruption, failing runs recorded."""

from __future__ import annotations

import copy
import json
import sys

import cloudpickle
import numpy as np
import pytest

from vsplan.batch import (
    config_from_dict,
    dask_client,
    load_config,
    load_results,
    run_batch,
    with_runs,
)
from vsplan.batch.config import PARAMETERS, shipped_configs
from vsplan.batch.report import summarize
from vsplan.batch.run import COLUMNS, OUTCOMES, TIMING_COLUMNS, execute
from vsplan.batch.sampling import make_run, stream
from vsplan.batch.table import ResultTable
from vsplan.errors import VsplanError
from vsplan.geometry import project
from vsplan.sim.scenario import load_scenario, resolve, scenario_from_dict

# Test run functions below are sent to the workers by value (they are not importable there).
cloudpickle.register_pickle_by_value(sys.modules[__name__])

PLANNING = {"format": 1, "name": "planning", "base": "fig2_free", "runs": 12, "seed": 5,
            "closed_loop": False}


@pytest.fixture(scope="module")
def client():
    """One 2-worker LocalCluster (processes, one thread each) for the module."""
    with dask_client(workers=2) as c:
        yield c


def deterministic(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def assert_same_table(a: list[dict], b: list[dict], rel: float = 1e-4) -> None:
    """Equal rows except timings; floats to `rel`. The estimate of a problem depends in the 9th
    digit on what the process computed before (measured: bit-identical inputs, and the pose
    refinement's result moves by ~1e-9, the plan's margins by up to 2.5e-6 relative), so a
    resumed table cannot be bit-identical to an uninterrupted one; every discrete column is."""
    assert len(a) == len(b)
    for ra, rb in zip(deterministic(a), deterministic(b)):
        assert ra.keys() == rb.keys()
        for key in ra:
            if isinstance(ra[key], float) and isinstance(rb[key], float):
                assert ra[key] == pytest.approx(rb[key], rel=rel, abs=1e-12), (ra["run_id"], key)
            else:
                assert ra[key] == rb[key], (ra["run_id"], key)


# ---------------------------------------------------------------- config

@pytest.mark.parametrize("data, message", [
    ({"format": 1, "runz": 3}, "unknown key 'runz'"),
    ({"runs": 3}, "'format' must be 1"),
    ({"format": 1, "runs": 0}, "'runs' must be an integer >= 1"),
    ({"format": 1, "sample": {"noise": 1}}, "unknown key 'sample.noise'"),
    ({"format": 1, "sample": {"noise_px": {"gauss": [0, 1]}}}, "'sample.noise_px' must be a number or one of"),
    ({"format": 1, "sample": {"noise_px": {"uniform": [2, 1]}}}, "lo <= hi"),
    ({"format": 1, "sample": {"noise_px": -1}}, "'sample.noise_px' must be non-negative"),
    ({"format": 1, "mode": "robot"}, "unknown mode 'robot' in 'mode'"),
    ({"format": 1, "base": "no_such_scenario"}, "no scenario file or shipped scenario named 'no_such_scenario'"),
    ({"format": 1, "overrides": {"camera": {"noise": 1}}}, "base scenario: "),
    ({"format": 1, "mode": "arm", "sample": {"points_m": 0.01}}, "'sample.points_m' needs mode free"),
])
def test_config_errors_name_the_key(data, message):
    with pytest.raises(VsplanError, match=message.replace("(", r"\(").replace(")", r"\)")) as error:
        config_from_dict(data)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("name, planner", [
    ("fig2_montecarlo", {"on_ambiguity": "refuse", "uncertainty": "robust"}),  # vsplan's defaults
    ("fig2_montecarlo_paper", {"on_ambiguity": "best", "uncertainty": "nominal"}),  # the paper's practice
])
def test_shipped_configs_load_and_the_monte_carlo_is_the_paper_setting(name, planner):
    """Both model-free Monte-Carlos vary only the noise seed of the paper's Fig. 2 (noise 1 px,
    K_hat of eq. 38); fig2_montecarlo plans with vsplan's defaults, fig2_montecarlo_paper as the
    paper does (for the estimate)."""
    assert {"tiny", "fig2_montecarlo", "fig2_montecarlo_paper", "fig2_noise_calibration",
            "fig2_planning"} <= set(shipped_configs())
    for shipped in shipped_configs():
        load_config(shipped)
    config = load_config(name)
    assert config.runs >= 200 and config.mode == "free" and config.closed_loop
    fig2 = load_scenario("fig2_free")
    run = make_run(config, 17)
    spec = scenario_from_dict(run.scenario).camera
    assert spec.noise_px == fig2.camera.noise_px == 1.0
    assert spec.K_hat == fig2.camera.K_hat == [[430, 0, 338], [0, 275, 250], [0, 0, 1]]
    assert {k: run.scenario["planner"][k] for k in planner} == planner
    # only the noise seed, the name and the planner's two choices differ from the shipped scenario
    base = copy.deepcopy(config.base)
    other = copy.deepcopy(run.scenario)
    for d in (base, other):
        d.pop("name"), d["camera"].pop("seed"), d["camera"].pop("K_hat")
        d["robot"] = {**d.get("robot", {}), "mode": "free"}
        for key in planner:
            d["planner"].pop(key, None)
    assert other == base


def test_hash_ignores_the_number_of_runs_but_not_the_seed():
    config = config_from_dict(PLANNING)
    assert with_runs(config, 50).config_hash() == config.config_hash()
    assert config_from_dict({**PLANNING, "seed": 6}).config_hash() != config.config_hash()


# ---------------------------------------------------------------- generation

def test_runs_are_deterministic_and_independent_of_the_number_of_runs():
    config = config_from_dict({**PLANNING, "sample": {"noise_px": {"uniform": [0, 2]},
                                                      "initial_position_m": 0.01, "points_m": 0.002}})
    a, b = make_run(config, 7), make_run(with_runs(config, 3), 7)
    assert a == b
    seeds = {make_run(config, i).parameters["noise_seed"] for i in range(10)}
    assert len(seeds) == 10
    assert make_run(config, 1).scenario["cameras"] != make_run(config, 2).scenario["cameras"]


def test_levels_form_a_balanced_factorial():
    config = config_from_dict({**PLANNING, "runs": 12, "sample": {
        "noise_px": {"levels": [0.0, 1.0, 2.0]}, "calibration_error": {"levels": [0.0, 1.0]}}})
    cells = [(r.parameters["noise_px"], r.parameters["calibration_error"])
             for r in (make_run(config, i) for i in range(12))]
    assert sorted(set(cells)) == [(n, c) for n in (0.0, 1.0, 2.0) for c in (0.0, 1.0)]
    assert all(cells.count(cell) == 2 for cell in set(cells))
    run = make_run(config, 3)  # cell (1, 1): the paper's K_hat
    assert (run.parameters["K_hat_fx"], run.parameters["K_hat_cy"]) == (430.0, 250.0)


def test_perturbed_initial_pose_is_written_exactly():
    config = config_from_dict({**PLANNING, "sample": {"initial_position_m": 0.02, "initial_rotation_deg": 5}})
    run = make_run(config, 4)
    X = resolve(scenario_from_dict(run.scenario)).X_WC_initial
    X0 = resolve(scenario_from_dict(config.merged_base())).X_WC_initial
    offset = X.translation() - X0.translation()
    angle = np.degrees(X0.rotation().inverse().multiply(X.rotation()).ToAngleAxis().angle())
    assert 0 < np.abs(offset).max() <= 0.02 and 0 < angle <= 5.0 + 1e-9


def test_perturbed_obstacle_is_the_base_plus_the_run_s_uniform_draw():
    # Run i moves every sphere center by U(-d, d) per axis from the stream spawn_key=(i, j),
    # j = PARAMETERS.index("obstacle_position_m"); the radius stays the base's.
    config = config_from_dict({**PLANNING, "sample": {"obstacle_position_m": 0.02}})
    j = PARAMETERS.index("obstacle_position_m")
    for index in (3, 4):
        obstacles = make_run(config, index).scenario["obstacles"]
        draw = stream(config.seed, index, j).uniform(-0.02, 0.02, 3)
        np.testing.assert_allclose(obstacles[0]["center"], np.array([-0.326, -0.112, 0.319]) + draw,
                                   atol=1e-15)
        assert obstacles[0]["radius"] == 0.04
    # Known values (seed 5, run 3): the offset is (-2.79, -4.04, -19.05) mm.
    np.testing.assert_allclose(make_run(config, 3).scenario["obstacles"][0]["center"],
                               [-0.328788160, -0.116043503, 0.299952213], atol=1e-9)


def test_perturbed_initial_position_is_the_base_plus_the_run_s_uniform_draw():
    config = config_from_dict({**PLANNING, "sample": {"initial_position_m": 0.02,
                                                      "initial_rotation_deg": 3}})
    initial = make_run(config, 3).scenario["cameras"]["initial"]
    j = PARAMETERS.index("initial_position_m")
    draw = stream(config.seed, 3, j).uniform(-0.02, 0.02, 3)
    np.testing.assert_allclose(initial["position"], np.array([-0.22, -0.25, 0.25]) + draw, atol=1e-15)
    # Known values (seed 5, run 3): the offset is (9.90, 11.91, 7.34) mm.
    np.testing.assert_allclose(initial["position"], [-0.210100349, -0.238093327, 0.257339421], atol=1e-9)


# ---------------------------------------------------------------- table

def test_table_round_trips_and_drops_a_partial_last_line(tmp_path):
    rows = [execute(config_from_dict(PLANNING), i, _cheap_row) for i in (2, 0, 1)]
    with ResultTable(tmp_path / "t.csv", COLUMNS) as table:
        table.extend(rows)
        table.append({**rows[0], "reason": "a later duplicate"})
    with (tmp_path / "t.csv").open("a") as f:
        f.write("3,success,,12")  # interrupted in the middle of a row
    table = ResultTable(tmp_path / "t.csv", COLUMNS)
    read = table.read()
    assert [r["run_id"] for r in read] == [0, 1, 2]
    assert read == sorted(rows, key=lambda r: r["run_id"])
    with table:
        table.append(rows[0])
    assert (tmp_path / "t.csv").read_text().count("\n") == 6  # header, 4 rows, the new one


# ---------------------------------------------------------------- Dask runs

def test_a_20_run_batch_on_two_workers(tmp_path, client):
    config = load_config("tiny")
    assert config.runs == 20 and config.closed_loop
    result = run_batch(config, tmp_path / "tiny", client=client, progress=False)
    rows = result.rows
    assert result.ran == 20 and result.workers == 2
    assert [r["run_id"] for r in rows] == list(range(20))
    assert {r["outcome"] for r in rows} <= set(OUTCOMES) - {"error"}
    assert len({r["worker"] for r in rows}) == 2  # both workers took runs
    for r in rows:
        assert r["closed_loop"] == bool(r["certified"])
        assert (r["outcome"] == "success") == bool(r["success"])
        assert r["plan_units"] == "m" and r["noise_px_used"] == 1.0
    summary = json.loads((tmp_path / "tiny" / "summary.json").read_text())
    assert summary["certified"]["count"] == sum(bool(r["certified"]) for r in rows)
    assert summary["success"]["count"] == sum(bool(r["success"]) for r in rows)
    assert sum(summary["outcomes"].values()) == 20
    for name in ("results.csv", "summary.md", "summary.csv", "rates.png", "distributions.png", "batch.json"):
        assert (tmp_path / "tiny" / name).stat().st_size > 0
    # a run on a worker gives the same row as the run in this process
    assert_same_table([execute(config, 3)], [rows[3]])
    assert load_results(tmp_path / "tiny") == rows
    # done: running again does nothing and gives the same table
    again = run_batch(config, tmp_path / "tiny", client=client, progress=False)
    assert again.ran == 0 and again.rows == rows


def test_interrupted_and_resumed_batch_gives_the_same_table(tmp_path, client):
    config = config_from_dict(PLANNING)
    whole = run_batch(config, tmp_path / "whole", client=client, progress=False, report=False)

    seen = []

    def interrupt_after_five(row):
        seen.append(row)
        if len(seen) == 5:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        run_batch(config, tmp_path / "parts", client=client, progress=False, on_row=interrupt_after_five)
    assert len(ResultTable(tmp_path / "parts" / "results.csv", COLUMNS).read()) == 5
    with (tmp_path / "parts" / "results.csv").open("a") as f:
        f.write("11,certified,,1234")  # killed while writing a row
    resumed = run_batch(config, tmp_path / "parts", client=client, progress=False, report=False)
    assert resumed.ran == 7
    assert_same_table(resumed.rows, whole.rows)
    assert [r["run_id"] for r in resumed.rows] == list(range(12))
    # another config is refused in that folder; more runs of the same config extend it
    with pytest.raises(VsplanError, match="holds results of another batch config"):
        run_batch(config_from_dict({**PLANNING, "seed": 99}), tmp_path / "parts", client=client)
    more = run_batch(with_runs(config, 14), tmp_path / "parts", client=client, progress=False, report=False)
    assert more.ran == 2
    assert_same_table(more.rows[:12], whole.rows)


def test_a_batch_on_an_existing_scheduler(tmp_path, client):
    address = client.scheduler.address
    result = run_batch(config_from_dict({**PLANNING, "runs": 4}), tmp_path / "b", scheduler=address,
                       progress=False, run_fn=_cheap_row, report=False)
    assert result.ran == 4 and result.workers == 2
    assert [r["outcome"] for r in result.rows] == ["certified"] * 4
    # (an unreachable address is a one-line VsplanError after the 10 s connect timeout: not tested)


def _cheap_row(config, index, runs_dir=None):
    """A run function that does not plan: the sampled parameters and a fake outcome."""
    run = make_run(config, index)
    return {**run.parameters, "outcome": "certified", "certified": True, "reason": ""}


def _raises_on_three(config, index, runs_dir=None):
    if index == 3:
        raise RuntimeError(f"boom at {index}\nsecond line")
    return _cheap_row(config, index)


def test_a_run_that_raises_is_recorded_not_fatal(tmp_path, client):
    config = config_from_dict({**PLANNING, "runs": 6})
    result = run_batch(config, tmp_path / "b", client=client, progress=False, run_fn=_raises_on_three)
    outcomes = [r["outcome"] for r in result.rows]
    assert outcomes == ["certified"] * 3 + ["error"] + ["certified"] * 2
    assert result.rows[3]["reason"] == "RuntimeError: boom at 3 second line"
    assert result.rows[3]["noise_seed"] == make_run(config, 3).parameters["noise_seed"]  # what it drew
    assert result.summary["outcomes"]["error"] == 1


def test_invalid_runs_are_recorded_with_their_reason(tmp_path, client):
    """Initial cameras moved by up to 15 cm: the runs whose initial view loses a point fail with
    the teacher's message, exactly those, and the others plan."""
    config = config_from_dict({**PLANNING, "runs": 8, "seed": 3, "sample": {"initial_position_m": 0.15}})
    rows = run_batch(config, tmp_path / "b", client=client, progress=False).rows
    expected_errors = []
    for i in range(8):
        r = resolve(scenario_from_dict(make_run(config, i).scenario))
        p, depth = project(r.K, r.X_WC_initial.rotation().matrix(), r.X_WC_initial.translation(), r.points_W)
        inside = (depth > 0) & (p[:, 0] >= 0) & (p[:, 0] <= 640) & (p[:, 1] >= 0) & (p[:, 1] <= 480)
        if not inside.all():
            expected_errors.append(i)
    errors = [r["run_id"] for r in rows if r["outcome"] == "error"]
    assert errors == expected_errors and 0 < len(errors) < 8
    assert all("the taught initial view misses" in rows[i]["reason"] for i in errors)
    assert all(rows[i]["plan_status"] is None for i in errors)


# ---------------------------------------------------------------- summary

def test_summary_rates_and_groups():
    config = config_from_dict({**PLANNING, "closed_loop": True, "sample": {"noise_px": {"levels": [0.0, 1.0]}}})
    rows = [{"run_id": i, "noise_px": float(i % 2), "outcome": o, "certified": o != "not_certified",
             "success": o == "success", "reason": ""}
            for i, o in enumerate(["success", "failed", "success", "not_certified"])]
    s = summarize(config, rows)
    assert s["certified"]["count"] == 3 and s["success"]["rate"] == 0.5
    assert s["success_given_certified"]["count"] == 2 and s["success_given_certified"]["n"] == 3
    assert [(g["noise_px"], g["n"], g["success_rate"]) for g in s["groups"]] == [(0.0, 2, 1.0), (1.0, 2, 0.0)]


def _dies_on_two(config, index, runs_dir=None):
    if index == 2:
        import os
        os._exit(3)  # the worker process dies (as CSDP's exit() can do, Drake issue 16732)
    return _cheap_row(config, index)


def test_a_run_that_kills_its_worker_is_recorded(tmp_path):
    """Dask retries the tasks of a dead worker (3 times by default, so the runs queued with the
    culprit survive); the culprit ends as KilledWorker, is retried alone, recorded as killed,
    and the batch goes on (1 worker: tests/test_batch_robustness.py)."""
    with dask_client(workers=2) as c:
        result = run_batch(config_from_dict({**PLANNING, "runs": 5}), tmp_path / "b", client=c,
                           progress=False, run_fn=_dies_on_two, report=False)
    assert [r["outcome"] for r in result.rows] == ["certified"] * 2 + ["error"] + ["certified"] * 2
    assert result.rows[2]["failure_kind"] == "killed" and result.rows[2]["reason"].startswith("killed: ")
    assert result.rows[2]["noise_px_used"] == 1.0


# ---------------------------------------------------------------- command line

def test_cli_batch_runs_resumes_and_refuses_another_config(tmp_path, capsys):
    from vsplan.cli import main

    config = tmp_path / "small.yaml"
    config.write_text("format: 1\nbase: fig2_free\nruns: 3\nseed: 2\nclosed_loop: false\n")
    out = tmp_path / "out"
    assert main(["batch", str(config), "-o", str(out), "--workers", "0", "-q"]) == 0
    assert len(ResultTable(out / "results.csv", COLUMNS).read()) == 3
    assert main(["batch", str(config), "-o", str(out), "--workers", "0", "--runs", "4"]) == 0
    printed = capsys.readouterr().out
    assert "4 of 4 runs (1 run now" in printed and "certified" in printed
    assert main(["batch", str(config), "-o", str(out), "--workers", "0"]) == 0
    assert "3 of 3 runs (0 runs now" in capsys.readouterr().out
    config.write_text("format: 1\nbase: fig2_free\nruns: 3\nseed: 3\nclosed_loop: false\n")
    assert main(["batch", str(config), "-o", str(out), "--workers", "0", "-q"]) == 2
    err = capsys.readouterr().err
    assert "holds results of another batch config" in err and err.count("\n") == 1
    config.write_text("format: 1\nrun: 3\n")
    assert main(["batch", str(config), "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vsplan: error: unknown key 'run'") and err.count("\n") == 1
    assert not (tmp_path / "x").exists()
