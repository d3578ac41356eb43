"""The file-format layer: validators with dotted keys, the strict reader, the safe writer."""

import json
import os
import stat

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vsplan import __version__
from vsplan.errors import VsplanError
from vsplan.fileformat import (
    MAX_MAGNITUDE, boolean, check_keys, check_output_file, check_output_folder, choice, excerpt,
    integer, make_output_folder, numbers, number, one_line, read_mapping, shipped_file,
    shipped_files, string, unit_vector, write_text,
)
from vsplan.plans import load_plan, plan_from_dict


def message(call, *args, **kwargs):
    with pytest.raises(VsplanError) as info:
        call(*args, **kwargs)
    text = str(info.value)
    assert "\n" not in text
    return text


# ------------------------------------------------------------------ validators

@given(st.floats(allow_nan=False, allow_infinity=False, min_value=-MAX_MAGNITUDE, max_value=MAX_MAGNITUDE))
def test_number_accepts_every_finite_number_in_range(x):
    assert number(x, "k") == x


@given(st.floats(allow_nan=True, allow_infinity=True).filter(lambda x: not abs(x) <= MAX_MAGNITUDE))
def test_number_refuses_non_finite_and_huge(x):
    assert message(number, x, "a.b[2]").startswith("'a.b[2]' must be ")


@pytest.mark.parametrize("value, text", [
    ("1.5", "'k' must be a number, not a string (got '1.5')"),
    (True, "'k' must be a number (got True)"),
    (None, "'k' must be a number (got None)"),
    (float("nan"), "'k' must be finite (got nan)"),
    (-1.0, "'k' must be non-negative (got -1.0)"),
    (2.0, "'k' must be a number <= 1 (got 2.0)"),
])
def test_number_messages(value, text):
    assert message(number, value, "k", 0.0, 1.0) == text


def test_positive_and_integer_and_others():
    assert message(number, 0.0, "r", positive=True) == "'r' must be positive (got 0)"
    assert integer(3, "n", 1, 5) == 3
    assert message(integer, 2.0, "n") == "'n' must be an integer (got 2.0)"
    assert message(integer, -1, "seed") == "'seed' must be an integer >= 0 (got -1)"
    assert message(integer, 10 ** 12, "runs", 1, 1000) == "'runs' must be an integer <= 1000 (got 1000000000000)"
    assert message(string, 3, "name") == "'name' must be a string (got 3)"
    assert message(boolean, "yes", "flag") == "'flag' must be true or false (got 'yes')"
    assert choice("arm", "robot.mode", ("arm", "free")) == "arm"
    assert message(choice, "frea", "robot.mode", ("arm", "free")) == \
        "unknown mode 'frea' in 'robot.mode' (did you mean 'free'?)"
    assert message(choice, "robot", "mode", ("arm", "free")) == \
        "unknown mode 'robot' in 'mode' (expected one of arm, free)"


def test_unit_vector_normalizes_within_the_tolerance_and_refuses_beyond():
    assert unit_vector([0, 0, 1 + 1e-7], "n", 1e-6) == pytest.approx([0.0, 0.0, 1.0], abs=1e-15)
    assert message(unit_vector, [0, 0, 0], "n", 1e-6) == "'n' must be a unit vector (norm 0)"
    assert message(unit_vector, [0, 0.6, 0.6], "v[2]", 1e-6) == "'v[2]' must be a unit vector (norm 0.848528)"
    assert message(unit_vector, [0, 1], "n", 1e-6) == "'n' must be a list of 3 numbers (got 2 entries)"


def test_check_keys_suggests_the_us_spelling():
    assert message(check_keys, {"centre": 1}, "obstacles[0]", {"center", "radius"}) == \
        "unknown key 'obstacles[0].centre' (did you mean 'center'?)"
    assert message(check_keys, {"colour": 1}, "", {"color", "name"}) == \
        "unknown key 'colour' (did you mean 'color'?)"
    assert message(check_keys, {"zzz": 1}, "", {"a", "b"}) == "unknown key 'zzz' (expected one of a, b)"
    assert message(check_keys, {"a": 1}, "s", {"a", "b"}, {"b"}) == "missing key 's.b'"


def test_numbers_names_the_element_and_returns_floats():
    assert numbers([[1, 2], [3, 4.5]], "p", (None, 2)) == [[1.0, 2.0], [3.0, 4.5]]
    assert message(numbers, [[1, 2], [3, "4"]], "p", (None, 2)) == \
        "'p[1][1]' must be a number, not a string (got '4')"
    assert message(numbers, [[1, 2], [3]], "p", (None, 2)) == "'p[1]' must be a list of 2 numbers (got 1 entries)"
    assert message(numbers, [[1, 2, 3]], "K", (3, 3)) == "'K' must be a 3 x 3 list of numbers (got 1 entries)"
    assert message(numbers, "abc", "v", (3,)) == "'v' must be a list of 3 numbers (got 'abc')"


def test_excerpts_are_short():
    assert len(excerpt("x" * 10 ** 6)) <= 40
    assert excerpt(list(range(10 ** 6))) == "a list of 1000000 items"
    assert one_line("a\n  b\tc") == "a b c"
    assert len(message(string, {"k": "v" * 10 ** 6}, "name")) < 100


# ------------------------------------------------------------------ reader

def test_read_mapping_round_trip_and_refusals(tmp_path):
    good = tmp_path / "a.yaml"
    good.write_text("a: 1\nb: [1, 2]\nc: {d: x}\n")
    assert read_mapping(good) == {"a": 1, "b": [1, 2], "c": {"d": "x"}}
    j = tmp_path / "a.json"
    j.write_text(json.dumps({"a": [1, {"b": 2}]}))
    assert read_mapping(j) == {"a": [1, {"b": 2}]}
    dup = tmp_path / "dup.yaml"
    dup.write_text("a: 1\nc:\n  d: 1\n  d: 2\n")
    assert message(read_mapping, dup) == f"{dup}: duplicate key 'd' (line 4)"
    merge = tmp_path / "merge.yaml"
    merge.write_text("base: &b {x: 1}\nother:\n  <<: *b\n")
    assert "anchors and aliases are not allowed" in message(read_mapping, merge)
    assert message(read_mapping, tmp_path) == f"{tmp_path}: the file is not a regular file"
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1, 2\n")
    assert message(read_mapping, bad, "scenario").startswith(f"{bad}: not valid YAML: ")
    as_json = tmp_path / "plan"
    as_json.write_text("a: 1")
    assert message(read_mapping, as_json, syntax="json").startswith(f"{as_json}: not valid JSON: ")


def test_shipped_files_are_found_through_the_package():
    assert shipped_file("data", "fig1.yaml").is_file()
    scenarios = shipped_files("data/scenarios")
    assert "fig2" in scenarios and all(p.endswith(".yaml") for p in scenarios.values())
    assert shipped_files("no/such/folder") == {}


# ------------------------------------------------------------------ writer

def test_write_text_is_atomic_and_follows_the_umask(tmp_path):
    path = tmp_path / "out.txt"
    old = os.umask(0o027)
    try:
        write_text(path, "one")
        write_text(path, "two")
    finally:
        os.umask(old)
    assert path.read_text() == "two" and stat.S_IMODE(path.stat().st_mode) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_check_output_file_refusals(tmp_path):
    source = tmp_path / "in.yaml"
    source.write_text("x")
    assert "is also an input" in message(check_output_file, source, [source])
    assert "is a folder" in message(check_output_file, tmp_path)
    assert "is not a regular file" in message(check_output_file, "/dev/null")
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "elsewhere")
    assert "is a symbolic link" in message(check_output_file, link)
    assert "does not exist" in message(check_output_file, tmp_path / "a" / "b.json")
    assert check_output_file(tmp_path / "new.json", [source]) == tmp_path / "new.json"


def test_output_folder_is_checked_without_creating_it(tmp_path):
    target = tmp_path / "a" / "b"
    assert check_output_folder(target) == target and not (tmp_path / "a").exists()
    assert make_output_folder(target).is_dir()
    (tmp_path / "file").write_text("x")
    assert "is not a folder" in message(check_output_folder, tmp_path / "file" / "c")


# ------------------------------------------------------------------ plan files

@pytest.fixture(scope="module")
def plan_dict(fig1_plan):
    return json.loads(json.dumps(fig1_plan.to_dict(), default=lambda v: np.asarray(v).tolist()))


@pytest.mark.parametrize("change, text", [
    ({"colour": 1}, "unknown key 'colour'"),
    ({"units": "normalised"}, "unknown units 'normalised' in 'units' (did you mean 'normalized'?)"),
    ({"translation": [[1e308, 0, 0], [0, 0, 0], [0, 0, 0]]}, "'translation[0][0]' must be a number <= 1e+06"),
    ({"intrinsics": [[800, 0, "320"], [0, 800, 240], [0, 0, 1]]}, "'intrinsics[0][2]' must be a number, not a string"),
    ({"status": "certifed"}, "unknown status 'certifed' in 'status' (did you mean 'certified'?)"),
])
def test_corrupt_plan_is_refused_naming_the_key(plan_dict, change, text):
    assert text in message(plan_from_dict, {**plan_dict, **change})


def test_certified_plan_with_a_failed_check_is_refused(tmp_path, plan_dict):
    assert plan_dict["status"] == "certified"
    checks = [dict(c) for c in plan_dict["checks"]]
    checks[3]["passed"] = False
    path = tmp_path / "plan.json"
    path.write_text(json.dumps({**plan_dict, "checks": checks}))
    assert message(load_plan, path) == f"{path}: plan has status 'certified' but 'checks[3]' did not pass"


def test_version_comes_from_pyproject():
    import tomllib
    from pathlib import Path

    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert __version__ == pyproject["project"]["version"]
