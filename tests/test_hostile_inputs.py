"""Hostile and broken inputs: every one is exit 2, one line on stderr naming the
problem, and nothing written. The files are generated here (no large fixtures)."""

import json
import os
import stat
import time

import pytest
import yaml

import vsplan.planner
from vsplan.cli import main
from vsplan.examples import fig1_scene


@pytest.fixture
def problem_dict():
    return fig1_scene().to_problem()


def listing(folder):
    """Every path under `folder` with its size and modification time (to see that nothing changed)."""
    return {p: (p.lstat().st_size, p.lstat().st_mtime_ns) for p in folder.rglob("*")}


def refused(capsys, tmp_path, argv, message):
    """Run the CLI; assert exit 2, exactly one stderr line containing `message`, nothing written."""
    before = listing(tmp_path)
    start = time.perf_counter()
    code = main(argv)
    elapsed = time.perf_counter() - start
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert message in err, err
    assert len(err) < 400, err  # values are quoted as short excerpts
    assert listing(tmp_path) == before, "something was written"
    assert elapsed < 20, elapsed
    return err


def write_problem(tmp_path, text, name="p.yaml"):
    path = tmp_path / name
    path.write_text(text) if isinstance(text, str) else path.write_bytes(text)
    return path


def plan_args(problem, tmp_path):
    return ["plan", str(problem), "-o", str(tmp_path / "plan.json"), "-q"]


# ------------------------------------------------------------------ hostile files

def alias_bomb() -> str:
    """A ~1 kB YAML whose `name` expands to 10**9 strings (43 s and 0.9 GB before the reader refused aliases)."""
    lines = ['l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for level in range(1, 9):
        lines.append(f"l{level}: &l{level} [" + ", ".join([f"*l{level - 1}"] * 10) + "]")
    lines.append("name: *l8")
    return "\n".join(lines) + "\n"


def deep_yaml(depth: int) -> str:
    return "intrinsics: " + "[" * depth + "]" * depth + "\n"


def deep_json(depth: int) -> str:
    return '{"intrinsics": ' + "[" * depth + "]" * depth + "}"


@pytest.mark.parametrize("name, content, message", [
    ("bomb.yaml", alias_bomb(), "anchors and aliases are not allowed"),
    ("anchor.yaml", "image_size: &s [640, 480]\n", "anchors and aliases are not allowed (line 1)"),
    ("binary.yaml", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "is not a text file (it holds NUL bytes)"),
    ("latin1.yaml", "name: caf\xe9\n".encode("latin-1"), "is not a text file (not UTF-8 at byte 9)"),
    ("deep.yaml", deep_yaml(100_000), "nested deeper than 32 levels"),
    ("deep40.yaml", deep_yaml(40), "nested deeper than 32 levels"),
    ("deep.json", deep_json(100_000), "nested too deeply"),
    ("deep40.json", deep_json(40), "nested deeper than 32 levels"),
    ("list.yaml", "- 1\n- 2\n", "the problem file must be a mapping of keys (got a list)"),
    ("empty.yaml", "", "the problem file must be a mapping of keys (got an empty file)"),
    ("scalar.json", "3", "the problem file must be a mapping of keys (got a int)"),
    ("dup.json", '{"name": "a", "name": "b"}', "duplicate key 'name'"),
    ("digits.yaml", "name: x\nimage_size: [" + "1" * 5000 + ", 480]\n", "not valid YAML: Exceeds the limit"),
    ("digits.json", '{"image_size": [' + "1" * 5000 + ", 480]}", "not valid JSON: Exceeds the limit"),
])
def test_hostile_file_is_refused(capsys, tmp_path, name, content, message):
    problem = write_problem(tmp_path, content, name)
    err = refused(capsys, tmp_path, plan_args(problem, tmp_path), message)
    assert str(problem) in err


@pytest.mark.parametrize("name, content, message", [
    ("binary.json", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "is not a text file (it holds NUL bytes)"),
    ("deep.json", deep_json(100_000), "nested too deeply"),
    ("dup.json", '{"status": "certified", "status": "error"}', "duplicate key 'status'"),
    ("list.json", "[1, 2, 3]", "the plan file must be a mapping of keys (got a list)"),
    ("unknown.json", '{"status": "certified", "centre": 1}', "unknown key 'centre'"),
])
def test_hostile_plan_file_is_refused_by_verify(capsys, tmp_path, name, content, message):
    plan = write_problem(tmp_path, content, name)
    err = refused(capsys, tmp_path, ["verify", str(plan)], message)
    assert str(plan) in err


def test_plan_file_fifo_does_not_block_verify(capsys, tmp_path):
    os.mkfifo(tmp_path / "plan.json")
    refused(capsys, tmp_path, ["verify", str(tmp_path / "plan.json")], "the plan file is not a regular file")


def test_duplicate_yaml_key_is_refused_naming_the_key(capsys, tmp_path, problem_dict):
    text = yaml.safe_dump(problem_dict, sort_keys=False) + "image_size: [64000, 48000]\n"
    problem = write_problem(tmp_path, text)
    refused(capsys, tmp_path, plan_args(problem, tmp_path), "duplicate key 'image_size' (line")


def test_fifo_as_input_does_not_block(capsys, tmp_path):
    fifo = tmp_path / "p.yaml"
    os.mkfifo(fifo)
    refused(capsys, tmp_path, plan_args(fifo, tmp_path), "the problem file is not a regular file")


def test_oversized_file_is_refused(capsys, tmp_path):
    problem = write_problem(tmp_path, "name: x\n" + "#" * (9 * 2 ** 20) + "\n")
    refused(capsys, tmp_path, plan_args(problem, tmp_path), "larger than 8 MB")


# ------------------------------------------------------------------ hostile values

def edited(d, path, value):
    d = json.loads(json.dumps(d))
    target = d
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return d


@pytest.mark.parametrize("path, value, message", [
    (("obstacles", 0, "center"), [1e308, 0.0, 0.0], "'obstacles[0].center[0]' must be a number <= 1e+06"),
    (("scale",), {"points": [0, 1], "distance": 1e308}, "'scale.distance' must be a number <= 1e+06"),
    (("workspace",), [{"direction": [1e308, 0, 0], "origin": [0, 0, 0], "distance": 0}],
     "'workspace[0].direction[0]' must be a number <= 1e+06"),
    (("image_size",), [640, 1e300], "'image_size[1]' must be an integer (got 1e+300)"),
    (("points_initial", 3, 0), float("nan"), "'points_initial[3][0]' must be finite"),
    (("planner",), {"margin_px": float("inf")}, "'planner.margin_px' must be finite"),
    (("points_initial", 3, 0), "NaN", "'points_initial[3][0]' must be a number, not a string"),
    (("intrinsics", 0, 0), "400", "'intrinsics[0][0]' must be a number, not a string"),
    (("points_desired", 1, 1), "120.5", "'points_desired[1][1]' must be a number, not a string"),
    (("scale",), {"points": [0, 1], "distance": "0.05"}, "'scale.distance' must be a number, not a string"),
    (("scale",), {"points": ["0", 1], "distance": 0.05}, "'scale.points[0]' must be an integer"),
    (("obstacles", 0), {"centre": [0, 0, 0], "radius": 0.1},
     "unknown key 'obstacles[0].centre' (did you mean 'center'?)"),
    (("planner",), {"colour": "red"}, "unknown key 'planner.colour'"),
    (("planner",), {"obstacle_clearence": 0.1},
     "unknown key 'planner.obstacle_clearence' (did you mean 'obstacle_clearance'?)"),
    (("name",), "caf\ud800", "'name' holds a lone surrogate"),
    (("name",), ["x" * 1000] * 100, "'name' must be a string (got a list of 100 items)"),
    (("name",), {"x" * 10_000: 1}, "'name' must be a string (got {'xxxxxxxx"),
])
@pytest.mark.parametrize("syntax", ["yaml", "json"])
def test_hostile_value_is_refused_naming_the_key(capsys, tmp_path, problem_dict, path, value, message, syntax):
    d = edited(problem_dict, path, value)
    text = json.dumps(d) if syntax == "json" else yaml.safe_dump(d)
    problem = write_problem(tmp_path, text, f"p.{syntax}")
    refused(capsys, tmp_path, plan_args(problem, tmp_path), message)


def test_too_many_points_are_refused(capsys, tmp_path, problem_dict):
    many = [[100.0 + i % 400, 100.0 + i // 400] for i in range(10_001)]
    d = problem_dict | {"points_initial": many, "points_desired": many}
    problem = write_problem(tmp_path, json.dumps(d), "p.json")
    refused(capsys, tmp_path, plan_args(problem, tmp_path),
            "'points_initial' has 10001 points: at most 10000 are accepted")


def test_estimator_error_names_the_problem_file(capsys, tmp_path, problem_dict):
    d = problem_dict | {"points_initial": [[100 + 20 * i, 100 + 10 * i] for i in range(9)]}
    problem = write_problem(tmp_path, yaml.safe_dump(d))
    refused(capsys, tmp_path, plan_args(problem, tmp_path),
            f"vsplan: error: {problem}: 'points_initial' points are (nearly) collinear")


def test_yaml_nan_spelling_is_refused(capsys, tmp_path, problem_dict):
    text = yaml.safe_dump(problem_dict).replace("radius: ", "radius: .nan #", 1)
    problem = write_problem(tmp_path, text)
    refused(capsys, tmp_path, plan_args(problem, tmp_path), "'obstacles[0].radius' must be finite")


# ------------------------------------------------------------------ output paths

@pytest.fixture
def problem_file(tmp_path, problem_dict):
    return write_problem(tmp_path, yaml.safe_dump(problem_dict, sort_keys=False))


def test_output_equal_to_input_is_refused(capsys, tmp_path, problem_file):
    refused(capsys, tmp_path, ["plan", str(problem_file), "-o", str(problem_file)], "is also an input")
    other_name = tmp_path / "." / problem_file.name
    refused(capsys, tmp_path, ["plan", str(problem_file), "-o", str(other_name)], "is also an input")
    link = tmp_path / "link.yaml"
    link.symlink_to(problem_file)
    refused(capsys, tmp_path, ["plan", str(problem_file), "-o", str(link)], "is also an input")


def test_output_folder_symlink_and_device_are_refused(capsys, tmp_path, problem_file):
    refused(capsys, tmp_path, ["plan", str(problem_file), "-o", str(tmp_path)], "is a folder")
    target = tmp_path / "target.json"
    target.write_text("keep me")
    link = tmp_path / "plan.json"
    link.symlink_to(target)
    refused(capsys, tmp_path, ["plan", str(problem_file), "-o", str(link)], "is a symbolic link")
    assert link.is_symlink() and target.read_text() == "keep me"
    refused(capsys, tmp_path, ["plan", str(problem_file), "-o", "/dev/null"], "is not a regular file")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@pytest.mark.parametrize("figure, message", [
    ("fig.xyz", "must end in one of"),
    ("fig", "must end in one of"),
    ("missing/fig.png", "does not exist"),
    ("plan.json", "must end in one of"),
])
def test_bad_figure_path_is_refused_before_planning(capsys, tmp_path, problem_file, figure, message):
    argv = ["plan", str(problem_file), "-o", str(tmp_path / "plan.json"), "--figure", str(tmp_path / figure)]
    refused(capsys, tmp_path, argv, message)


def test_figure_equal_to_output_is_refused(capsys, tmp_path, problem_file):
    argv = ["plan", str(problem_file), "-o", str(tmp_path / "plan.png"), "--figure", str(tmp_path / "plan.png")]
    refused(capsys, tmp_path, argv, "is also an input")


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_outputs_are_created_with_the_umask_mode(tmp_path, problem_file, umask, mode):
    old = os.umask(umask)
    try:
        code = main(["plan", str(problem_file), "-o", str(tmp_path / "plan.json"), "--degree", "1", "-q"])
    finally:
        os.umask(old)
    assert code == 1  # the straight line is not certified, the plan file is still written
    assert stat.S_IMODE((tmp_path / "plan.json").stat().st_mode) == mode
    assert json.loads((tmp_path / "plan.json").read_text())["status"] == "infeasible"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.yaml", "plan.json"]  # no temporary left


# ------------------------------------------------------------------ solver failures

def test_solver_system_exit_is_one_line_exit_2(capsys, tmp_path, problem_file, monkeypatch):
    def drake_demand(problem):  # what DRAKE_DEMAND does on NaN: SystemExit past every handler
        raise SystemExit("abort: Failure at solvers/foo.cc:12 in Bar(): condition 'x' failed.\nmore\nlines")

    monkeypatch.setattr(vsplan.planner, "plan", drake_demand)
    err = refused(capsys, tmp_path, plan_args(problem_file, tmp_path), "solver failure: abort: Failure")
    assert "more lines" in err


def test_library_plan_never_leaks_system_exit(fig1_problem, monkeypatch):
    """A DRAKE_DEMAND inside the solve (SystemExit) is an `error` plan naming the solver."""
    from vsplan.planner.solvers import Solver

    def drake_demand(self, prog):
        raise SystemExit("abort: Failure at solvers/foo.cc:12 in Bar(): condition 'x' failed.")

    monkeypatch.setattr(Solver, "solve", drake_demand)
    result = vsplan.planner.plan(fig1_problem)
    assert result.status == "error"
    assert result.reason == ("solver failed: clarabel failed: abort: Failure at solvers/foo.cc:12 in Bar(): "
                             "condition 'x' failed.")


def test_library_entry_points_turn_system_exit_into_vsplan_error(fig1_problem, monkeypatch):
    import vsplan.planner.planning
    from vsplan.errors import VsplanError

    def drake_demand(problem):
        raise SystemExit("abort: condition 'is_finite' failed")

    monkeypatch.setattr(vsplan.planner.planning, "start_planning", drake_demand)
    with pytest.raises(VsplanError, match="^planning failed inside Drake: abort: condition 'is_finite' failed$"):
        vsplan.planner.plan(fig1_problem)


# ------------------------------------------------------------------ simulate and batch

def fig2_scenario():
    from vsplan.sim.scenario import shipped_scenarios
    return yaml.safe_load(open(shipped_scenarios()["fig2_free"]).read())


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["obstacles"][0].update(centre=d["obstacles"][0].pop("center")),
     "unknown key 'obstacles[0].centre' (did you mean 'center'?)"),
    (lambda d: d.update(planner={"translation_degre": 2}),
     "unknown key 'planner.translation_degre' (did you mean 'translation_degree'?)"),
    (lambda d: d["camera"].update(seed=-1), "'camera.seed' must be an integer >= 0"),
    (lambda d: d["camera"].update(K=[[800, 0, "320"], [0, 800, 240], [0, 0, 1]]),
     "'camera.K[0][2]' must be a number, not a string"),
    (lambda d: d.update(duration_s=1e308), "'duration_s' must be a number <= 1e+06"),
    (lambda d: d["cameras"]["initial"].update(target=list(d["cameras"]["initial"]["position"])),
     "'cameras.initial' is a degenerate pose: 'position' equals 'target' (no view direction)"),
    (lambda d: d["cameras"]["desired"].update(up=[0.0, 0.0, 0.0]),
     "'cameras.desired' is a degenerate pose: 'up' is zero or parallel to the view direction"),
])
def test_bad_scenario_writes_no_output_folder(capsys, tmp_path, edit, message):
    data = fig2_scenario()
    edit(data)
    scenario = tmp_path / "s.yaml"
    scenario.write_text(yaml.safe_dump(data))
    out = tmp_path / "out" / "run"
    refused(capsys, tmp_path, ["simulate", str(scenario), "-o", str(out), "-q"], message)
    assert not (tmp_path / "out").exists()


def test_simulate_output_that_is_a_file_is_refused(capsys, tmp_path):
    (tmp_path / "run").write_text("a file")
    refused(capsys, tmp_path, ["simulate", "fig2_free", "-o", str(tmp_path / "run" / "x"), "-q"],
            "cannot create output folder")


@pytest.mark.parametrize("text, message", [
    ("format: 1\nruns: 1000000000\n", "'runs' must be an integer <= 1000000"),
    ("format: 1\nseed: -1\n", "'seed' must be an integer >= 0"),
    ("format: 1\nrun: 3\n", "unknown key 'run' (did you mean 'runs'?)"),
    ("format: 1\nruns: 3\nruns: 4\n", "duplicate key 'runs'"),
    ("format: 1\nsample: {noise_px: '0.5'}\n", "'sample.noise_px' must be a number, not a string"),
])
def test_bad_batch_config_writes_nothing(capsys, tmp_path, text, message):
    config = tmp_path / "c.yaml"
    config.write_text(text)
    refused(capsys, tmp_path, ["batch", str(config), "-o", str(tmp_path / "out"), "--workers", "0", "-q"],
            message)


def test_batch_runs_option_is_bounded(capsys, tmp_path):
    refused(capsys, tmp_path, ["batch", "tiny", "-o", str(tmp_path / "out"), "--runs", str(10 ** 9), "-q"],
            "'--runs' must be an integer <= 1000000")
