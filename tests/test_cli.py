"""`vsplan plan`: exit codes, one-line errors, nothing written on bad input."""

import json
import subprocess
import sys

import pytest
import yaml

from vsplan.cli import main
from vsplan.examples import example_path, fig1_scene, shipped_problems


def run(*args):
    return subprocess.run([sys.executable, "-m", "vsplan.cli", *args], capture_output=True, text=True, timeout=300)


def test_example_fig1_certifies_and_writes_plan_and_figure(tmp_path):
    out, fig = tmp_path / "plan.json", tmp_path / "fig1.png"
    r = run("plan", "--example", "fig1", "-o", str(out), "--figure", str(fig))
    assert r.returncode == 0, r.stderr
    assert "CERTIFIED" in r.stdout and "image margin" in r.stdout
    plan = json.loads(out.read_text())
    assert plan["status"] == "certified" and len(plan["translation"]) == 3
    assert fig.stat().st_size > 10_000


def test_degree_one_exits_with_not_certified(tmp_path):
    out = tmp_path / "plan.json"
    assert main(["plan", "--example", "fig1", "--degree", "1", "-o", str(out), "-q"]) == 1
    assert json.loads(out.read_text())["status"] == "infeasible"


@pytest.mark.parametrize("content, message", [
    ("intrinsics: [[1, 0, 0]]\n", "missing key 'image_size'"),
    (":\n  - [", "not valid YAML"),
])
def test_bad_file_is_one_line_and_writes_nothing(tmp_path, content, message):
    problem, out = tmp_path / "p.yaml", tmp_path / "plan.json"
    problem.write_text(content)
    r = run("plan", str(problem), "-o", str(out))
    assert r.returncode == 2
    assert message in r.stderr and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert not out.exists()


def test_missing_file_and_unknown_solver(tmp_path):
    out = tmp_path / "plan.json"
    r = run("plan", str(tmp_path / "nope.yaml"), "-o", str(out))
    assert r.returncode == 2 and "cannot read" in r.stderr
    r = run("plan", "--example", "fig1", "--solver", "gurobi", "-o", str(out))
    assert r.returncode == 2 and "unknown solver 'gurobi'" in r.stderr
    assert not out.exists()


def test_degenerate_points_are_an_error(tmp_path):
    d = fig1_scene().to_problem()
    d["points_desired"] = [[100 + 20 * i, 100 + 10 * i] for i in range(9)]
    problem, out = tmp_path / "p.yaml", tmp_path / "plan.json"
    problem.write_text(yaml.safe_dump(d))
    r = run("plan", str(problem), "-o", str(out))
    assert r.returncode == 2 and "collinear" in r.stderr and not out.exists()
    assert r.stderr.startswith(f"vsplan: error: {problem}: 'points_desired' points are (nearly) collinear")


def test_shipped_examples_match_their_generator():
    for name, problem in shipped_problems().items():
        problem.pop("description")
        assert yaml.safe_load(example_path(name).read_text()) == yaml.safe_load(
            yaml.safe_dump(problem, sort_keys=False, default_flow_style=None))


def test_simulate_free_camera_succeeds_and_writes_outputs(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", "fig2_free", "-o", str(out), "-q"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] and summary["plan_status"] == "certified"
    assert summary["final_translation_error_m"] < 5e-3 and summary["features_lost"] == 0
    assert (out / "log.npz").exists()


def test_simulate_unknown_scenario_is_one_line(tmp_path):
    r = run("simulate", "no-such-scenario", "-o", str(tmp_path / "run"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "no scenario file or shipped scenario named 'no-such-scenario'" in r.stderr
    assert "fig2_free" in r.stderr  # the shipped ones are listed
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("make_output, message", [
    (lambda tmp: tmp, "is a folder"),
    (lambda tmp: tmp / "missing" / "plan.json", "does not exist"),
])
def test_bad_output_path_is_refused_before_planning(tmp_path, make_output, message):
    r = run("plan", "--example", "fig1", "-o", str(make_output(tmp_path)))
    assert r.returncode == 2 and message in r.stderr and r.stderr.count("\n") == 1


def test_binary_problem_file_is_one_line(tmp_path):
    problem = tmp_path / "p.yaml"
    problem.write_bytes(b"\xff\xfe\x00")
    r = run("plan", str(problem), "-o", str(tmp_path / "plan.json"))
    assert r.returncode == 2 and "not a text file" in r.stderr and str(problem) in r.stderr
    assert not (tmp_path / "plan.json").exists()


def test_degree_above_the_cap_is_refused(tmp_path):
    r = run("plan", "--example", "fig1", "--degree", "22", "-o", str(tmp_path / "plan.json"))
    assert r.returncode == 2 and "between 1 and 12" in r.stderr


def test_plan_to_stdout_then_verify(tmp_path):
    """`-o -`: the plan file is all of stdout (the summary goes to stderr); `verify` reads it back."""
    r = run("plan", "--example", "fig1", "-o", "-")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["status"] == "certified"
    assert "status       CERTIFIED" in r.stderr and "CERTIFIED" not in r.stdout.replace('"certified"', "")
    plan = tmp_path / "plan.json"
    plan.write_text(r.stdout)
    v = run("verify", str(plan))
    assert v.returncode == 0 and v.stdout.splitlines()[-1] == "certificate  HOLDS", v.stdout + v.stderr
    assert v.stderr == ""


def test_verify_of_an_infeasible_plan_exits_1(tmp_path):
    out = tmp_path / "plan.json"
    assert main(["plan", "--example", "fig1", "--degree", "1", "-o", str(out), "-q"]) == 1
    r = run("verify", str(out))
    assert r.returncode == 1
    assert r.stdout.splitlines()[-1].startswith("certificate  DOES NOT HOLD: the plan is not certified "
                                                "(status infeasible); re-run check fails: obstacle 0")


def test_verify_of_a_problem_file_is_one_line_exit_2():
    r = run("verify", str(example_path("fig1")))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "not valid JSON" in r.stderr
