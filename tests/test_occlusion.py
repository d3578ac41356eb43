"""Sight lines from the camera center to the target points (issue 9, item 3): the exact check,
the planner's certificate, and the end points."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as P

from vsplan.certificates import polynomial_minima
from vsplan.constraints import TrajectoryData
from vsplan.errors import VsplanError
from vsplan.estimation import estimate
from vsplan.examples import fig1_scene, fig3_scene
from vsplan.planner.occlusion import fixed_sight_line_family, inflated_radius
from vsplan.planner.planning import plan
from vsplan.problem import problem_from_dict, with_planner
from vsplan.sight_lines import segment_distances, sight_line_minima, sight_line_minimum

SAMPLES = np.linspace(0.0, 1.0, 4001)
coordinate = st.floats(-2.0, 2.0, allow_nan=False)
vector = st.tuples(coordinate, coordinate, coordinate).map(np.array)


def sampled_minimum(translation, point, center):
    """The smallest distance from c to [t(a), q] over 4001 abscissae, and the Lipschitz bound
    of that distance in a (max ||t'(a)||, an end point moving moves the segment no more)."""
    ends = P.polyval(SAMPLES, translation).T
    speed = np.linalg.norm(P.polyval(SAMPLES, P.polyder(translation)).T, axis=1).max() if len(translation) > 1 else 0.0
    return segment_distances(center, ends, point).min(), speed


@settings(max_examples=300, deadline=None)
@given(st.lists(vector, min_size=1, max_size=4), st.lists(vector, min_size=1, max_size=3), vector)
def test_exact_sight_line_minimum_matches_dense_sampling(coefficients, points, center):
    t = np.array(coefficients)
    distances, abscissae = sight_line_minima(t, np.array(points), center)
    for point, exact, at in zip(points, distances, abscissae):
        sampled, speed = sampled_minimum(t, point, center)
        assert 0.0 <= at <= 1.0
        assert exact == pytest.approx(segment_distances(center, P.polyval(at, t)[None], point)[0], abs=1e-12)
        assert exact <= sampled + 1e-12  # a true distance at the minimizer, never above a sample
        assert sampled - exact <= speed * 0.5 / (len(SAMPLES) - 1) + 1e-9  # never below the true minimum


def test_sight_line_minimum_known_answers():
    t = np.array([[-1.0, 1.0, 0.0], [2.0, 0.0, 0.0]])  # (2a - 1, 1, 0)
    q = np.array([0.0, -1.0, 0.0])
    assert sight_line_minimum(t, q, np.zeros(3)) == pytest.approx((0.0, 0.5))  # through c at a = 1/2
    assert sight_line_minimum(t, q, np.array([0.0, -2.0, 0.0]))[0] == pytest.approx(1.0)  # q is closest
    d, at = sight_line_minimum(t, q, np.array([0.0, 3.0, 0.0]))  # the camera end is closest, at (0, 1, 0)
    assert (d, at) == pytest.approx((2.0, 0.5))


@settings(max_examples=60, deadline=None)
@given(vector, vector, vector, st.floats(0.05, 1.0))
def test_fixed_sight_line_family_is_exact(start, point, center, radius):
    """A fixed trajectory: the pieces' polynomials are all non-negative exactly when the sight
    lines keep the clearance (up to rounding at the boundary)."""
    t = np.array([start, -start])  # from `start` to the origin, as every plan ends
    problem = SimpleNamespace(obstacles=[SimpleNamespace(center=tuple(center), radius=radius)],
                              planner=SimpleNamespace(occlusion=True, obstacle_clearance=0.01, sight_clearance=0.01))
    family = fixed_sight_line_family(problem, point[None], TrajectoryData(t, np.zeros((6, 0)), np.zeros((2, 4))))
    lowest = polynomial_minima(family.coefficients(np.zeros(0)))[0].min()
    gap = sight_line_minimum(t, point, center)[0] - inflated_radius(problem, radius)
    if abs(gap) > 1e-6:
        assert (lowest >= 0) == (gap >= 0)


def fig1_with_sphere_near_sight_line(point: int, angle_deg: float):
    """Fig. 1 with its sphere replaced by a small one (radius 5 mm) that the straight line's
    sight line to `point` at a = 1/2 crosses 4 mm from its center, half way to the point; the
    camera path itself stays > 9 cm away and the end views are clear."""
    d = fig1_scene().to_problem()
    d["obstacles"] = []
    est = estimate(problem_from_dict(d))
    camera = 0.5 * est.t_ini
    q = est.points_D[point]
    line = (q - camera) / np.linalg.norm(q - camera)
    e1 = np.cross(line, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(line, e1)
    angle = np.radians(angle_deg)
    center = 0.5 * (camera + q) + 0.004 * (np.cos(angle) * e1 + np.sin(angle) * e2)
    d["obstacles"] = [{"center": center.tolist(), "radius": 0.005}]
    return problem_from_dict(d)


def test_occluded_straight_line_detours_and_the_sight_lines_stay_clear():
    problem = fig1_with_sphere_near_sight_line(2, 0.0)
    line = plan(with_planner(problem, translation_degree=1))  # the straight line, certified as it is
    assert line.status == "infeasible" and "sight line to point" in line.reason
    failed = {c["kind"] for c in line.checks if not c["passed"]}
    assert failed == {"occlusion"}  # the camera keeps its clearance, a sight line does not
    result = plan(problem)
    assert result.status == "certified"
    assert result.margins["min_sight_line_clearance"] >= problem.planner.obstacle_clearance
    c, radius = np.asarray(problem.obstacles[0].center), problem.obstacles[0].radius
    for q in result.points_D:
        assert sampled_minimum(result.translation, q, c)[0] - radius >= problem.planner.obstacle_clearance - 1e-9
    unguarded = plan(with_planner(problem, occlusion=False))  # the camera alone goes straight through
    assert unguarded.status == "certified" and "min_sight_line_clearance" not in unguarded.margins
    assert sight_line_minimum(unguarded.translation, result.points_D[2], c)[0] < radius


@pytest.mark.parametrize("point, angle", [(0, 0.0), (5, 90.0)])
def test_an_occluded_sight_line_is_never_certified(point, angle):
    problem = fig1_with_sphere_near_sight_line(point, angle)
    result = plan(problem)
    occlusion = [c for c in result.checks if c["kind"] == "occlusion"]
    assert result.status == "certified" or result.status == "infeasible"
    assert result.certified == all(c["passed"] for c in occlusion)


def test_a_blocked_end_view_is_infeasible_with_the_reason():
    d = fig1_scene().to_problem()
    est = estimate(problem_from_dict({**d, "obstacles": []}))
    center = 0.5 * (est.t_ini + est.points_D[4])  # on the initial view's sight line to point 4
    d["obstacles"] = [{"center": center.tolist(), "radius": 0.005}]
    result = plan(problem_from_dict(d))
    assert result.status == "infeasible"
    assert "sight line to point" in result.reason and "already fails at a = 0" in result.reason


def test_fig1_stays_certified_with_its_sight_lines(fig1_plan):
    assert fig1_plan.status == "certified"
    assert fig1_plan.margins["min_sight_line_clearance"] >= 0.01
    assert fig1_plan.planner["occlusion"] is True


@pytest.mark.parametrize("seed", [4, 5, 7])
def test_noisy_fig1_with_its_model_is_certified_with_clear_sight_lines(seed):
    """1 px of noise, the dice's model given (scale range about +-0.6 %): these seeds were
    infeasible while the first sight-line normals cleared the points at the estimate's scale
    only (at the range's upper end they did not, a negative constant in the program). The real
    path's sight lines keep the clearance too (the path deviation, vsplan.path_checks)."""
    problem = problem_from_dict(replace(fig1_scene(), model=True).to_problem(1.0, None, seed))
    result = plan(problem)
    assert result.status == "certified"
    assert result.margins["min_sight_line_clearance"] >= problem.planner.obstacle_clearance
    assert result.margins["min_path_sight_line_clearance"] >= problem.planner.obstacle_clearance


def test_first_sight_line_normals_clear_the_points_at_every_certified_scale():
    """Scales 0.97 and 1.03 (a 6 % range): every (piece, point) normal has the point on its
    side at both, and the fallback radius about the first center implies both."""
    from vsplan.planner.occlusion import initial_sight_lines, robust_radius
    from vsplan.robust import scaled_problem
    d = fig1_scene().to_problem()
    problem = problem_from_dict(d)
    est = estimate(problem)
    problems = [scaled_problem(problem, s) for s in (0.97, 1.03)]
    radius = robust_radius(problems, 0)
    c = np.asarray(problems[0].obstacles[0].center)
    assert radius == pytest.approx(inflated_radius(problems[1], problems[1].obstacles[0].radius)
                                   + np.linalg.norm(np.asarray(problems[1].obstacles[0].center) - c))
    line = np.array([est.t_ini, -est.t_ini])
    normals, breaks = initial_sight_lines(problems, est.points_D, line, [np.linspace(0, 1, 17)])
    for q in problems:
        ob = q.obstacles[0]
        slack = np.einsum("pix,ix->pi", normals[0], est.points_D - np.asarray(ob.center)) - inflated_radius(q, ob.radius)
        assert slack.min() >= 0.0


def test_fig3_cubic_is_refused_because_it_sees_point_8_through_sphere_1():
    problem = problem_from_dict(fig3_scene().to_problem())
    assert problem.planner.occlusion is False  # the paper's problem: the camera only
    camera_only = plan(problem)
    assert camera_only.status == "certified"
    assert "occlusion" not in {c["kind"] for c in camera_only.checks}  # the camera only
    worst = min(sight_line_minimum(camera_only.translation, q, np.asarray(ob.center))[0] - ob.radius
                for q in camera_only.points_D for ob in problem.obstacles)
    assert worst == pytest.approx(-0.00999, abs=1e-4)
    assert plan(with_planner(problem, occlusion=True)).status != "certified"


def test_occlusion_option_is_a_boolean():
    d = fig1_scene().to_problem()
    with pytest.raises(VsplanError, match="'planner.occlusion' must be true or false"):
        problem_from_dict({**d, "planner": {**d.get("planner", {}), "occlusion": "yes"}})
    assert problem_from_dict({**d, "planner": {"occlusion": False}}).planner.occlusion is False


def test_a_plan_file_from_before_the_sight_lines_is_verified_as_it_was_planned(fig1_plan, tmp_path):
    """A file whose problem has no planner.occlusion (written before it existed) is re-verified
    for the camera only, as it was planned; a current file must carry its sight-line check."""
    import json

    from vsplan.plan_integrity import content_digest
    from vsplan.plan_verification import audit_plan_file
    current = {k: v for k, v in fig1_plan.to_dict().items() if k != "digest"}
    older = json.loads(json.dumps(current))
    del older["problem"]["planner"]["occlusion"]
    older["checks"] = [c for c in older["checks"] if c["kind"] != "occlusion"]
    for name, d in (("older", older), ("current", current)):
        (tmp_path / f"{name}.json").write_text(json.dumps(d | {"digest": content_digest(d)}))
    assert audit_plan_file(tmp_path / "older.json").holds
    assert audit_plan_file(tmp_path / "current.json").holds
    trimmed = {**current, "checks": older["checks"]}
    (tmp_path / "trimmed.json").write_text(json.dumps(trimmed | {"digest": content_digest(trimmed)}))
    assert not audit_plan_file(tmp_path / "trimmed.json").holds


def test_fig2_free_model_run_never_sees_a_dot_through_the_sphere(tmp_path):
    """The certified plan of the free-camera Fig. 2 (the dice's model given) keeps its sight lines
    clear, and so does the simulated run: in the true scene, frame by frame, every dot's sight
    line stays outside the sphere and no dot is ever lost."""
    import json

    from vsplan.sim.simulation import simulate
    summary = simulate("fig2_free_model", tmp_path)
    plan_file = json.loads((tmp_path / "plan.json").read_text())
    assert plan_file["status"] == "certified"
    assert plan_file["margins"]["min_sight_line_clearance"] >= plan_file["planner"]["obstacle_clearance"]
    log = np.load(tmp_path / "log.npz")
    gaps = [segment_distances(ob[:3], X[None, :3, 3], q)[0] - ob[3]
            for X in log["X_DC"] for ob in log["obstacles"] for q in log["points_D"]]
    assert min(gaps) > 0.0 and summary["frames_with_lost_features"] == 0


def test_freed_rotation_steps_carry_the_sight_lines():
    """Fig. 1 with a 60 px image margin: freeing the rotation (gamma = 2) shortens the certified
    gamma = 1 path. A step without the sight lines' half-spaces moves the sight line to point 8
    to 8.3 mm of the sphere (10 mm required) and is refused, so nothing improves; with them the
    step is certified and every accepted iterate keeps every sight line clear."""
    from vsplan.planner.planning import optimize, start_planning
    from vsplan.planner.rotation_scp import START, free_rotation
    problem = with_planner(problem_from_dict(fig1_scene().to_problem()), rotation_degree=2, margin_px=60.0)
    run = start_planning(problem)
    status, _, x, verification = optimize(run)
    assert status == "certified" and run.separation[2] is not None
    best, rot = free_rotation(run, 2, x, verification)
    assert best.certified and best.detail != START and best.cost < rot.iterates[0].cost - 1e-3
    c, radius = np.asarray(problem.obstacles[0].center), problem.obstacles[0].radius
    for it in rot.iterates:
        assert it.verification.worst("occlusion").value >= problem.planner.obstacle_clearance
        for q in run.est.points_D:
            assert sampled_minimum(rot.coefficients(it.x), q, c)[0] - radius >= problem.planner.obstacle_clearance - 1e-9
    run.separation = (*run.separation[:2], None)  # the same planes, the sight lines left out of the steps
    unguarded, _ = free_rotation(run, 2, x, verification)
    assert unguarded.detail == START  # every step occluded a sight line and was refused
    freed = plan(problem)
    assert freed.status == "certified" and "accepted sequential steps" in freed.reason
    assert freed.margins["min_sight_line_clearance"] >= problem.planner.obstacle_clearance


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2 ** 31 - 1), st.booleans())
def test_closest_hull_points_match_nonnegative_least_squares(seed, thin):
    """The batched closest points of the hulls against scipy's NNLS on barycentric weights
    (a heavily weighted sum-to-one row), also for the thin hulls of a short arc and a far point."""
    from scipy.optimize import nnls

    from vsplan.planner.occlusion import closest_hull_points
    rng = np.random.default_rng(seed)
    vertices = rng.normal(size=(8, 6, 3))
    if thin:
        a = np.linspace(0.0, 1.0, 5)[None, :, None]
        vertices[:, :5] = rng.normal(size=(8, 1, 3)) + 0.01 * a * rng.normal(size=(8, 1, 3)) + 1e-4 * a ** 2
    center = 0.5 * rng.normal(size=3)
    got = closest_hull_points(vertices, center)
    for v, x in zip(vertices, got):
        rel = v - center
        weight = 1e3 * (1.0 + np.abs(rel).max())
        w, _ = nnls(np.vstack([rel.T, np.full(len(rel), weight)]), np.array([0.0, 0.0, 0.0, weight]))
        expected = np.linalg.norm(rel.T @ (w / w.sum()))
        assert np.linalg.norm(x - center) == pytest.approx(expected, rel=1e-6, abs=1e-9)


def test_fig1_tries_the_side_that_keeps_the_sight_lines_clear_first(fig1_problem, fig1_plan):
    """The natural detour side of Fig. 1 (bend 0) sees points through the sphere: the two sides
    that keep the sight lines clear are tried first, then the others by their clearance, and
    the plan takes four convex programs (a camera-only step, then three with the sight lines,
    the active set kept), not seven."""
    from vsplan.planner.occlusion import clear_sides_first, detour_reference, sampled_sight_line_clearance
    from vsplan.planner.planning import start_planning
    from vsplan.planner.separation import initial_separation
    run = start_planning(fig1_problem)
    sides = [initial_separation(run, 16, bend) for bend in range(4)]
    clearance = [sampled_sight_line_clearance(fig1_problem, run.est.points_D,
                                              run.coefficients(detour_reference(fig1_problem, run.family, *s)))
                 for s in sides]
    assert clearance[3] < clearance[0] < 0.0 < clearance[1] and clearance[2] > 0.0
    ordered = clear_sides_first(fig1_problem, run.family, run.est.points_D, sides)
    assert [next(j for j, s in enumerate(sides) if s is side) for side in ordered] == [1, 2, 0, 3]
    assert fig1_plan.status == "certified" and fig1_plan.solver["steps"] == 4
    assert fig1_plan.margins["min_sight_line_clearance"] == pytest.approx(0.0102226, abs=1e-6)


def test_the_sight_lines_keep_their_own_clearance():
    """`sight_line_clearance` apart from the camera's `obstacle_clearance`: the certificate and
    the exact checks ask each its own, the sampled sight lines keep it, and an end view whose
    sight line cannot keep it is refused with that clearance named."""
    problem = fig1_with_sphere_near_sight_line(2, 0.0)
    narrow = plan(with_planner(problem, sight_line_clearance=0.005))
    assert narrow.status == "certified", narrow.reason
    assert {c["required"] for c in narrow.checks if c["kind"] == "occlusion"} == {0.005}
    assert {c["required"] for c in narrow.checks if c["kind"] == "obstacle"} == {problem.planner.obstacle_clearance}
    c, radius = np.asarray(problem.obstacles[0].center), problem.obstacles[0].radius
    sight = min(sampled_minimum(narrow.translation, q, c)[0] for q in narrow.points_D) - radius
    assert 0.005 - 1e-9 <= sight < problem.planner.obstacle_clearance  # it uses the room it was given
    assert plan(problem).margins["min_sight_line_clearance"] >= problem.planner.obstacle_clearance
    wide = plan(with_planner(problem, sight_line_clearance=0.012))  # point 5's initial sight line: 10.2 mm
    assert wide.status == "infeasible"
    assert "sight-line clearance 0.012" in wide.reason and "already fails at a = 0" in wide.reason


def test_sight_line_clearance_is_a_non_negative_number_or_null():
    d = fig1_scene().to_problem()
    with pytest.raises(VsplanError, match="'planner.sight_line_clearance' must be non-negative"):
        problem_from_dict({**d, "planner": {"sight_line_clearance": -0.01}})
    assert problem_from_dict({**d, "planner": {"sight_line_clearance": None}}).planner.sight_clearance == 0.01
    assert problem_from_dict({**d, "planner": {"sight_line_clearance": 0.0}}).planner.sight_clearance == 0.0
