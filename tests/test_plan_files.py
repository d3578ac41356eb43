"""Plan files that check themselves: semantic corruptions are refused on load with one
line naming the key, `vsplan verify` re-runs the verification from the file alone (0 holds,
1 does not, 2 bad file), and the digest makes hand edits visible."""

import json
import warnings

import numpy as np
import pytest

from vsplan.cli import main
from vsplan.errors import VsplanError
from vsplan.plans import EditedPlanWarning, content_digest, digest_status, load_plan, plan_from_dict
from vsplan.planner import plan
from vsplan.problem import with_planner


@pytest.fixture(scope="module")
def infeasible_plan(fig1_problem):
    result = plan(with_planner(fig1_problem, margin_px=200.0))
    assert result.status == "infeasible"
    return result


def plan_dict(p):
    return json.loads(p.to_json())


def write(tmp_path, d, name="plan.json"):
    """The plan file of `d`, with its digest recomputed (a careful forger)."""
    d = dict(d)
    d.pop("digest", None)
    d["digest"] = content_digest(d)
    path = tmp_path / name
    path.write_text(json.dumps(d))
    return path


def verify(capsys, path):
    code = main(["verify", str(path)])
    out, err = capsys.readouterr()
    return code, out, err


def refused(capsys, path, message):
    """load_plan refuses `path` naming it, and `vsplan verify` exits 2 with one stderr line."""
    with pytest.raises(VsplanError) as info:
        load_plan(path)
    assert str(info.value).startswith(f"{path}: ") and message in str(info.value), info.value
    code, out, err = verify(capsys, path)
    assert code == 2 and out == "" and err.count("\n") == 1 and message in err, err
    return str(info.value)


# ------------------------------------------------------------------ a good plan

def test_a_plan_file_verifies_from_the_file_alone(capsys, tmp_path, fig1_plan):
    path = tmp_path / "plan.json"
    fig1_plan.save(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_plan(path) == fig1_plan
    d = json.loads(path.read_text())
    assert digest_status(d) == "match" and d["digest"].startswith("sha256:")
    assert d["problem"]["points_initial"] == fig1_plan.points_initial.tolist()
    assert np.allclose(d["estimation"]["t_ini"], fig1_plan.translation[0])
    code, out, err = verify(capsys, path)
    assert code == 0, out + err
    assert out.splitlines()[-1] == "certificate  HOLDS"
    depth = fig1_plan.margins["min_depth"]
    assert f"  {'depth':<15}{depth:>10.4g} m" in out
    assert f"{len(fig1_plan.checks)} of {len(fig1_plan.checks)} checks pass" in out


# ------------------------------------------------------------------ corruptions refused on load

def moved_initial_position(d, offset, also_t_ini):
    """t(0) moved by `offset` along the initial camera's x axis, t(1) kept (c_0 += v, c_1 -= v)."""
    move = offset * plan_from_dict(d).rotation_at(0.0)[:, 0]
    d["translation"][0] = (np.array(d["translation"][0]) + move).tolist()
    d["translation"][1] = (np.array(d["translation"][1]) - move).tolist()
    if also_t_ini:
        d["estimation"]["t_ini"] = d["translation"][0]


@pytest.mark.parametrize("corrupt, message", [
    (lambda d: moved_initial_position(d, 5.0, False),
     "'translation' does not start at the estimated initial position 'estimation.t_ini' (off by 5)"),
    (lambda d: moved_initial_position(d, 5.0, True), "image trajectory does not describe its camera path"),
    (lambda d: (moved_initial_position(d, 5.0, False), d["estimation"].pop("t_ini")),
     "'estimation.t_ini' is required in a plan file that carries 'problem'"),
    (lambda d: (moved_initial_position(d, 1e-3, True), d["estimation"].update(reprojection_rms_px=1e6)),
     "'estimation.reprojection_rms_px' (1e+06 px) is not the RMS of the file's own end residuals"),
    (lambda d: d["estimation"].update(reprojection_rms_px=0.5),
     "'estimation.reprojection_rms_px' (0.5 px) is not the RMS"),
    (lambda d: d["points"][4].__setitem__(2, -d["points"][4][2]), "'points[4]' lies behind the"),
    (lambda d: d.update(intrinsics=[[0, 0, 0], [0, 0, 0], [0, 0, 0]]), "plan key 'intrinsics' must be"),
    (lambda d: d["intrinsics"][0].__setitem__(0, -800.0), "'intrinsics' must have positive focal lengths"),
    (lambda d: d["translation"][1].__setitem__(0, 1e308), "'translation[1][0]' must be a number <= 1e+06"),
    (lambda d: d["rotation"][1].__setitem__(0, 1e308), "'rotation[1][0]' must be a number <= 1e+06"),
    (lambda d: d["translation"][-1].__setitem__(0, d["translation"][-1][0] + 0.1),
     "'translation' does not end at t(1) = 0"),
    (lambda d: d["rotation"][1].__setitem__(0, d["rotation"][1][0] + 0.05),
     "'rotation' does not end at the desired orientation"),
    (lambda d: d["estimation"].update(xi_ini=[0.0, 0.0, 0.0, 1.0]),
     "'rotation' does not start at the estimated initial orientation"),
    (lambda d: d["problem"]["points_desired"][0].__setitem__(0, 1.0),
     "'points_desired' differs from 'problem.points_desired'"),
    (lambda d: d["problem"].update(intrinsics=[[1, 0, 0], [0, 1, 0], [0, 0, 2]]),
     "plan key 'problem': 'intrinsics' must be upper triangular"),
    (lambda d: d.update(checks=[]), "status 'certified' but no 'checks'"),
    (lambda d: d.update(points=d["points"] * 1200, points_initial=d["points_initial"] * 1200,
                        points_desired=d["points_desired"] * 1200), "at most 10000 are accepted"),
])
def test_semantic_corruption_is_refused_in_one_line(capsys, tmp_path, fig1_plan, corrupt, message):
    d = plan_dict(fig1_plan)
    corrupt(d)
    refused(capsys, write(tmp_path, d), message)


def test_infeasible_plan_relabelled_certified_is_refused(capsys, tmp_path, infeasible_plan):
    d = plan_dict(infeasible_plan) | {"status": "certified"}
    refused(capsys, write(tmp_path, d), "plan has status 'certified' but 'checks[")


def test_relabelled_plan_with_forged_checks_fails_verification(capsys, tmp_path, infeasible_plan):
    """Status and every check's `passed` forged consistently (digest recomputed): it loads, but
    the re-run verification finds the failing constraint and the forged checks."""
    d = plan_dict(infeasible_plan) | {"status": "certified"}
    for c in d["checks"]:
        c["passed"] = True
    path = write(tmp_path, d)
    assert load_plan(path).certified
    code, out, err = verify(capsys, path)
    assert code == 1 and err == ""
    verdict = out.splitlines()[-1]
    assert verdict.startswith("certificate  DOES NOT HOLD: re-run check fails: visibility of point")
    assert "(required >= 200)" in verdict and "differs from the re-run" in verdict


def test_eq28_tolerance_accepts_estimation_noise_and_refuses_a_small_move(tmp_path, fig1_plan):
    """Moving t(0) (and t_ini) by 1 mm sideways stays within the correction tolerance; 5 cm does not.
    (The recorded RMS follows the move, as it would for an estimate that far off.)"""
    for offset, accepted in ((1e-3, True), (5e-2, False)):
        d = plan_dict(fig1_plan)
        moved_initial_position(d, offset, True)
        w = np.concatenate([plan_from_dict({**d, "estimation": {**d["estimation"], "reprojection_rms_px": None}})
                            .image_corrections(a) for a in (0.0, 1.0)]) if accepted else None
        if accepted:
            d["estimation"]["reprojection_rms_px"] = float(np.sqrt(np.mean(np.sum(w ** 2, axis=1))))
            assert plan_from_dict(d).translation[0] == pytest.approx(d["translation"][0])
        else:
            # fig1 is noise-free (RMS 0) in a 640 x 480 image: 1 % of the 800 px diagonal
            with pytest.raises(VsplanError, match=r"is 119 px \(allowed 8 px\)"):
                plan_from_dict(d)


# ------------------------------------------------------------------ digest and verify

def test_hand_edit_is_warned_on_load_and_fails_verify(capsys, tmp_path, fig1_plan):
    d = plan_dict(fig1_plan)
    d["reason"] = "trust me"
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(d))  # the old digest kept: the edit shows
    with pytest.warns(EditedPlanWarning, match="edited after it was written"):
        load_plan(path)
    code, out, _ = verify(capsys, path)
    assert code == 1
    assert "digest       DOES NOT MATCH" in out
    assert out.splitlines()[-1] == ("certificate  DOES NOT HOLD: the file was edited after it was written "
                                    "(its digest does not match)")


def test_edited_margin_in_the_problem_fails_verify(capsys, tmp_path, fig1_plan):
    d = plan_dict(fig1_plan)
    d["problem"]["planner"]["min_depth"] = 1.0
    code, out, _ = verify(capsys, write(tmp_path, d))
    assert code == 1 and "re-run check fails: depth of point" in out.splitlines()[-1]


def test_recorded_check_that_disagrees_fails_verify(capsys, tmp_path, fig1_plan):
    d = plan_dict(fig1_plan)
    d["checks"][0]["min"] += 1.0
    code, out, _ = verify(capsys, write(tmp_path, d))
    assert code == 1 and "recorded 'checks[0]' (depth of point 0: min" in out.splitlines()[-1]


def test_plan_file_without_problem_loads_but_cannot_be_verified(capsys, tmp_path, fig1_plan):
    d = plan_dict(fig1_plan)
    d.pop("problem")
    path = write(tmp_path, d)
    assert load_plan(path).problem == {}
    code, out, err = verify(capsys, path)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "predates the 'problem' key" in err


def test_plan_to_stdout(capsys, tmp_path):
    code = main(["plan", "--example", "fig1", "-o", "-"])
    out, err = capsys.readouterr()
    assert code == 0
    back = plan_from_dict(json.loads(out))
    assert back.certified and digest_status(json.loads(out)) == "match"
    assert "wrote        standard output" in err and "status       CERTIFIED" in err
    assert list(tmp_path.iterdir()) == []


def test_a_plan_file_without_its_digest_does_not_verify(capsys, tmp_path, fig1_plan):
    """Removing the digest (and loosening the recorded margin) must not pass as certified."""
    d = plan_dict(fig1_plan)
    d.pop("digest")
    d["problem"]["planner"]["margin_px"] = 1.0
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(d))
    code, out, _ = verify(capsys, path)
    assert code == 1
    assert "the file carries no digest" in out.splitlines()[-1]
