"""The viewing-angle constraint: known angles, the pyramid inside the cone, exact check against
dense sampling, and the planner keeping a detour within the limit (vsplan.viewing)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsplan.constraints import TrajectoryData
from vsplan.errors import VsplanError
from vsplan.examples import fig1_scene, paper_dice
from vsplan.planner import plan
from vsplan.problem import problem_from_dict, with_planner
from vsplan.scene_problem import target_normals_W, viewing_angle_entry
from vsplan.verification import verify
from vsplan.viewing import (
    ENDPOINT_SLACK_DEG,
    angle_deg,
    largest_angles,
    model_rotation,
    pyramid_faces,
    viewing_checks,
    viewing_polynomials,
)

Z = np.array([0.0, 0.0, 1.0])


def largest_angle(C, q, n):
    angles, at = largest_angles(C, np.array([q]), np.array([n]))
    return float(angles[0]), float(at[0])


def test_a_camera_on_the_normal_sees_at_zero_degrees():
    angle, _ = largest_angle(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]), np.zeros(3), Z)
    assert angle == pytest.approx(0.0, abs=1e-6)


def test_a_parabola_through_60_degrees_at_its_middle():
    # t(a) = (4 tan 60 a (1 - a), 0, 1): on the normal at both ends, 60 deg from it at a = 1/2
    k = 4.0 * np.tan(np.radians(60.0))
    angle, at = largest_angle(np.array([[0.0, 0.0, 1.0], [k, 0.0, 0.0], [-k, 0.0, 0.0]]), np.zeros(3), Z)
    assert angle == pytest.approx(60.0, abs=1e-9) and at == pytest.approx(0.5, abs=1e-9)


def test_a_path_behind_the_surface_reports_more_than_90_degrees():
    angle, at = largest_angle(np.array([[1.0, 0.0, 1.0], [0.0, 0.0, -2.0]]), np.zeros(3), Z)
    assert angle == pytest.approx(135.0) and at == 1.0


unit = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1).map(
    lambda v: np.array(v) / np.linalg.norm(v))


@settings(max_examples=200, deadline=None)
@given(unit, st.floats(5.0, 85.0), st.lists(unit, max_size=3), st.integers(3, 12), st.integers(0, 2 ** 31))
def test_the_pyramid_lies_inside_the_cone_and_reaches_it_toward_the_ends(n, theta_deg, toward, faces, seed):
    theta = np.radians(theta_deg)
    h = pyramid_faces(n, theta, np.array(toward).reshape(-1, 3), faces)
    assert len(h) >= faces and np.allclose(np.linalg.norm(h, axis=1), 1.0) and np.all(h @ n > 0)
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(4000, 3))
    inside = np.all(d @ h.T >= 0, axis=1)
    assert np.all(angle_deg(d[inside], n) <= theta_deg + 1e-7)
    for w in toward:  # the direction at the cone's angle at w's azimuth is an edge: in the pyramid
        side = w - (w @ n) * n
        if np.linalg.norm(side) > 1e-6:
            edge = np.cos(theta) * n + np.sin(theta) * side / np.linalg.norm(side)
            assert np.min(h @ edge) >= -1e-5  # edges closer than MERGE_RAD are merged


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2 ** 31), st.integers(1, 4))
def test_the_exact_largest_angle_agrees_with_4001_samples(seed, degree):
    rng = np.random.default_rng(seed)
    C = rng.normal(size=(degree + 1, 3))
    C[0] += [0.0, 0.0, 3.0]  # mostly above the surface, sometimes crossing it
    q, n = rng.normal(scale=0.3, size=3), Z
    a = np.linspace(0.0, 1.0, 4001)
    t = np.polynomial.polynomial.polyval(a, C).T
    sampled = angle_deg(t - q, n).max()
    exact, at = largest_angle(C, q, n)
    assert exact >= sampled - 1e-9
    assert exact - sampled < 1e-3
    assert angle_deg(np.polynomial.polynomial.polyval(at, C) - q, n) == pytest.approx(exact, abs=1e-6)


def fig1_problem(max_deg: float, normals_W=None) -> dict:
    """Paper Fig. 1 with the dice's model and the dots' face normals (one sphere on the line)."""
    scene = fig1_scene()
    scene.model = True
    d = scene.to_problem()
    normals = target_normals_W(paper_dice(), np.zeros((0, 3)), Z) if normals_W is None else normals_W
    d["viewing_angle"] = viewing_angle_entry(normals, scene.X_DW(), max_deg, True)
    # the camera only: with the sight lines kept clear too (planner.occlusion) the detour passes
    # on the sphere's other side, which sees dots 5-8 beyond 49 deg (not certified at 49 deg)
    d["planner"]["occlusion"] = False
    return d


def test_model_rotation_recovers_the_desired_view():
    scene = fig1_scene()
    R = model_rotation(scene.points_W, scene.points_D())
    np.testing.assert_allclose(R, scene.X_DW().rotation().matrix(), atol=1e-12)


def test_a_detour_is_kept_within_the_limit():
    """Fig. 1's detour around the sphere sees dot 3 at 50.0 deg (48.4 deg on the straight line and
    at the ends), and dots 1 and 2 beyond their angles at the ends (their limits: more than 49 deg
    there); with a 49 deg limit the planner finds another detour, within every limit."""
    with_limit = problem_from_dict(fig1_problem(49.0))
    free = plan(problem_from_dict({k: v for k, v in fig1_problem(49.0).items() if k != "viewing_angle"}))
    assert free.certified
    unconstrained = verify(with_limit, free.points_D, free.translation, free.rotation)
    failed = [c for c in unconstrained.failures() if c.kind == "viewing"]
    assert [c.index for c in failed] == [1, 2, 3] and failed[2].value == pytest.approx(-1.0, abs=0.1)
    constrained = plan(with_limit)
    assert constrained.certified, constrained.reason
    viewing = [c for c in constrained.checks if c["kind"] == "viewing"]
    assert len(viewing) == 9 and all(c["passed"] for c in viewing)
    assert constrained.margins["min_viewing_margin_deg"] >= 0.0
    assert next(c for c in viewing if c["index"] == 3)["name"] == "viewing angle of point 3 (margin to 49 deg)"


def test_vsplan_verify_re_runs_the_viewing_checks_from_the_plan_file(tmp_path):
    from vsplan.plan_verification import audit_plan_file

    result = plan(problem_from_dict(fig1_problem(49.0)))
    result.save(tmp_path / "plan.json")
    audit = audit_plan_file(tmp_path / "plan.json")
    assert audit.holds, audit.reasons()
    assert sum(c.kind == "viewing" for c in audit.verification.checks) == 9


def test_a_point_seen_from_behind_its_surface_is_refused_at_the_initial_view():
    normals = target_normals_W(paper_dice(), np.zeros((0, 3)), Z)
    normals[0] *= -1.0
    result = plan(problem_from_dict(fig1_problem(60.0, normals)))
    assert result.status == "infeasible"
    assert result.reason.startswith("viewing angle of point 0 (")
    assert "already fails at a = 0 (initial view)" in result.reason


def test_a_measured_view_beyond_the_limit_raises_that_point_s_limit():
    """Dot 0 is seen at 74 deg in Fig. 1's initial view: its limit becomes that angle plus
    ENDPOINT_SLACK_DEG, the others keep 60 deg or their own end angles."""
    p = problem_from_dict(fig1_problem(60.0))
    line = np.array([[0.0, 0.0, 0.0]] * 2)
    estimate_points = fig1_scene().points_D()
    line[0] = fig1_scene().X_DC_initial().translation()
    line[1] = -line[0]
    checks = viewing_checks(TrajectoryData(line, np.zeros((6, 0)), np.array([[0, 0, 0, 1.0]] * 2)), p,
                            estimate_points)
    assert checks[0].value == pytest.approx(ENDPOINT_SLACK_DEG) and checks[0].at == 0.0
    assert "margin to 74" in checks[0].name
    assert checks[3].name == "viewing angle of point 3 (margin to 60 deg)" and checks[3].value > 11.0


def test_the_pyramid_family_has_one_member_per_face_of_every_point():
    p = problem_from_dict(fig1_problem(60.0))
    C0 = np.array([fig1_scene().X_DC_initial().translation(), -fig1_scene().X_DC_initial().translation(),
                   np.zeros(3)])
    M = np.zeros((9, 3))
    M[6:] = np.eye(3)  # the quadratic coefficient free
    family = viewing_polynomials(TrajectoryData(C0, M, np.array([[0, 0, 0, 1.0]] * 2)), p,
                                 fig1_scene().points_D(), 0.0)
    assert family.kind == "viewing" and len(family) >= 9 * 8
    assert family.labels[0] == "viewing angle of point 0 (face 0)"
    # the straight line (x = 0) is inside every pyramid: the cones are convex, the ends inside
    a = np.linspace(0, 1, 101)
    values = np.polynomial.polynomial.polyval(a, family.coefficients(np.zeros(3)).T)
    assert np.all(values > -1e-12)
    # the end points lie inside by far more than the SDP's backoff (1e-6 m): an edge toward each
    assert values[:, [0, -1]].min() > 1e-5


# ------------------------------------------------------------------ the simulator

def test_the_free_sensor_loses_a_dot_beyond_the_detector_limit():
    from pydrake.math import RigidTransform, RotationMatrix

    from vsplan.examples import K_PAPER
    from vsplan.geometry import look_at
    from vsplan.systems.free_camera import (
        DOT_MAX_VIEW_ANGLE_DEG,
        PinholeFeatureSensor,
        too_oblique,
    )

    points = np.zeros((2, 3))
    normals = np.array([Z, [np.nan] * 3])
    for angle, lost in ((DOT_MAX_VIEW_ANGLE_DEG - 1.0, False), (DOT_MAX_VIEW_ANGLE_DEG + 1.0, True)):
        b = np.radians(angle)
        camera = 0.5 * np.array([np.sin(b), 0.0, np.cos(b)])
        assert list(too_oblique(camera, points, normals)) == [lost, False]
        X = RigidTransform(RotationMatrix(look_at(camera, np.zeros(3))), camera)
        _, seen = PinholeFeatureSensor(points, K_PAPER, (640, 480), normals_W=normals).measure(X)
        assert list(seen) == [not lost, True]
    assert too_oblique(np.array([0.0, 0.0, -1.0]), points[:1], Z).all()  # from behind


def scenario_problem(name: str, **target) -> dict:
    from vsplan.sim.scenario import load_scenario, resolve, scenario_from_dict
    from vsplan.sim.simulation import make_problem
    from vsplan.sim.teach import teach_free

    if not target:
        spec = load_scenario(name)
    else:
        data = {"format": 1, "target": {"dice": "paper", "scale_points": [0, 8], **target},
                "cameras": {"initial": {"position": [-0.22, -0.25, 0.25], "target": [0, 0, 0.03]},
                            "desired": {"position": [-0.40, -0.02, 0.32], "target": [0, 0, 0.03]}}}
        spec = scenario_from_dict(data)
    r = resolve(spec)
    views = [teach_free(r.points_W, r.K, r.image_size, X, "view").features_px
             for X in (r.X_WC_desired, r.X_WC_initial)]
    return make_problem(r, *views)


def test_the_simulator_gives_the_planner_the_dots_normals_with_the_model():
    d = scenario_problem("fig2_free_model")
    view = d["viewing_angle"]
    assert view["frame"] == "model" and view["max_deg"] == 70.0
    np.testing.assert_allclose(view["normals"][5], Z)  # a dot of the face 4 on top of its die
    assert view["normals"][0][0] == pytest.approx(-np.cos(0.1))  # face 2, die turned by -0.1 rad
    result = plan(problem_from_dict(d))  # K_hat of eq. 38: dot 0 estimated beyond 70 deg at a = 0
    assert result.certified, result.reason  # the path check of the viewing angle is not asked for
    assert not any(c["kind"] == "viewing_path" for c in result.checks)
    names = [c["name"] for c in result.checks if c["kind"] == "viewing"]
    assert float(names[0].split("margin to ")[1].split(" deg")[0]) > 73.0
    assert all(name.endswith("(margin to 70 deg)") for name in names[2:])
    assert "viewing_angle" not in scenario_problem("fig2_free")
    desired = scenario_problem("", viewing_angle="on")["viewing_angle"]
    assert desired["frame"] == "desired"
    assert "viewing_angle" not in scenario_problem("", model=True, viewing_angle="off")


def test_an_unknown_viewing_setting_is_one_line():
    from vsplan.errors import VsplanError

    with pytest.raises(VsplanError, match=r"^unknown viewing_angle 'yes' in 'target.viewing_angle' "
                                          r"\(expected auto, on, off\)$"):
        scenario_problem("", viewing_angle="yes")


def random_viewing(seed: int):
    from vsplan.examples import random_viewing_problem

    d, scene, normals = random_viewing_problem(seed, np.random.default_rng(seed))
    return problem_from_dict(d), scene, normals


def test_the_nominal_plan_of_a_tight_viewing_scene_breaks_it_in_reality():
    """Random viewing scene 1 (true views 2 deg within the limit, a detour around an 8 cm
    sphere): the nominal plan rides the estimate's limit and the camera that really sees its
    tracked images sees a dot beyond max_deg."""
    from vsplan.ground_truth import tracked_viewing_angles

    problem, scene, normals = random_viewing(1)
    result = plan(with_planner(problem, uncertainty="nominal"))
    assert result.certified
    assert tracked_viewing_angles(result, problem, scene, normals).max() > problem.viewing_angle.max_deg


@pytest.mark.parametrize("seed", range(7))
def test_tight_viewing_scenes_certified_by_default_keep_it_in_reality(seed):
    """Every default-certified plan keeps every dot within max_deg for the real camera; scene 1
    needs its limits lowered mid-path to be certified."""
    from vsplan.ground_truth import tracked_viewing_angles

    problem, scene, normals = random_viewing(seed)
    result = plan(problem)
    if seed == 1:
        assert result.certified and "viewing limits lowered mid-path" in result.reason
    if result.certified:
        assert result.margins["min_path_viewing_margin_deg"] >= 0.0
        assert tracked_viewing_angles(result, problem, scene, normals).max() <= problem.viewing_angle.max_deg


def test_plans_refused_by_the_viewing_check_verify_from_their_file(tmp_path):
    """Fig. 2 (free camera, the dice's model, `viewing_angle.path_check` on) with the viewing
    limit at 62 deg: the robust plan
    falls short on its viewing-angle path check and no re-plan is certified, and its file
    verifies with no disagreement; at 70 deg (after a re-plan that lowers the limits mid-path)
    it is certified, carries the check and holds."""
    from vsplan.plan_verification import audit_plan_file

    d = scenario_problem("fig2_free_model")
    d["viewing_angle"]["path_check"] = True
    for max_deg, certified in ((62.0, False), (70.0, True)):
        d["viewing_angle"]["max_deg"] = max_deg
        result = plan(problem_from_dict(d))
        assert result.certified == certified, result.reason
        if certified:
            assert any(c["kind"] == "viewing_path" for c in result.checks)
        else:
            assert "viewing angle of point" in result.reason and "path deviation" in result.reason
        result.save(tmp_path / f"plan_{max_deg:g}.json")
        audit = audit_plan_file(tmp_path / f"plan_{max_deg:g}.json")
        assert audit.disagreements == [] and audit.holds == certified, audit.reasons()


@pytest.mark.parametrize("seed", [0, 2, 3])
def test_the_model_rotations_error_is_within_its_bound(seed):
    """The fitted model rotation R_DO of a random viewing scene (model frame = W) is off the
    true R_DW by less than the 99 % bound of omega that the path deviation keeps
    (DeviationBounds.normal_spread, normal_moved), which is not zero; `desired`-frame normals
    get none (they are given in the true F_des)."""
    from dataclasses import replace

    from scipy.spatial.transform import Rotation

    from vsplan.estimation.uncertainty import norm_bound
    from vsplan.path_deviation import deviation_bounds
    from vsplan.plan_verification import recomputed_linearization

    problem, scene, _ = random_viewing(seed)
    result = plan(with_planner(problem, uncertainty="nominal"))
    lin = recomputed_linearization(result, problem)
    bounds = deviation_bounds(problem, lin, result.points_D, result.translation, result.rotation)
    bound = float(norm_bound(bounds.normal_spread, bounds.normal_moved))
    error = Rotation.from_matrix(scene.X_DW().rotation().matrix()
                                 @ model_rotation(problem.model_points, result.points_D).T).magnitude()
    assert 0.0 < error < bound
    desired = replace(problem, viewing_angle=replace(problem.viewing_angle, frame="desired"))
    flat = deviation_bounds(desired, lin, result.points_D, result.translation, result.rotation)
    assert not flat.normal_moved.any() and not flat.normal_spread.any()


def test_the_viewing_path_check_is_asked_for_in_the_problem():
    """`viewing_angle.path_check` (default false) turns the viewing_path check on; it round-trips
    through the problem file and a non-boolean is refused in one line naming the key."""
    d = scenario_problem("fig2_free_model")
    assert not problem_from_dict(d).viewing_angle.path_check
    d["viewing_angle"]["path_check"] = True
    problem = problem_from_dict(d)
    assert problem.viewing_angle.path_check and problem_from_dict(problem.to_dict()).viewing_angle.path_check
    d["viewing_angle"]["path_check"] = "yes"
    with pytest.raises(VsplanError, match="viewing_angle.path_check"):
        problem_from_dict(d)
