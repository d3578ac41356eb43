"""Scenario -> teach -> plan -> closed-loop run -> summary and log (what `vsplan simulate` calls).

simulate() validates everything that can be checked before simulating (scenario keys, reachable
poses, complete taught views, plan certification) and raises VsplanError with one line for bad
input. Output files in out_dir:

* summary.json: success and its reason, final_translation_error_m, final_rotation_error_deg,
  min_image_margin_px, min_obstacle_clearance_m, min_arm_obstacle_clearance_m (arm runs),
  features_lost, arm_check and replans (arm runs), executed, sim_time_s, wall_time_s,
  plan_status and more (docs/simulation.md). An arm run whose plan fails the whole-arm check
  (sim/arm_check.py), also after replanning around it (sim/replan.py), is not executed: its
  summary says why and there is no log.npz.
* log.npz: t (N), X_DC (N, 4, 4) true camera pose in F_des, points_px (N, n, 2) true projections,
  features_px (N, n, 2) measured, points_D (n, 3) true points in F_des, K_true (3, 3),
  obstacles (m, 4) center and radius in F_des; plus valid (N, n), reference_px (N, n, 2),
  V_WC_C (N, 6), K_hat (3, 3), points_D_estimated (n, 3).
* problem.yaml (what the planner was given) and plan.json (what it returned).

The summary itself is built in vsplan.sim.summary (format_summary is re-exported here for the
command line).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import yaml

from vsplan.errors import VsplanError, drake_guard
from vsplan.fileformat import check_output_folder, make_output_folder
from vsplan.geometry import project
from vsplan.planner import plan as plan_trajectory
from vsplan.problem import planner_options, problem_from_dict
from vsplan.scene_problem import (
    add_view_noise,
    planner_normals,
    problem_from_views,
    target_normals_W,
)
from vsplan.sim.arm import camera_link_points
from vsplan.sim.arm_check import ArmCheck, ArmCollisionModel, check_arm_plan
from vsplan.sim.real_path import real_path_model
from vsplan.sim.replan import Replanning, Scene, covers_camera_links, plan_around_arm
from vsplan.sim.scenario import (
    ResolvedScenario,
    Scenario,
    load_scenario,
    make_station_config,
    resolve,
    scenario_from_dict,
)
from vsplan.sim.servo import (
    LoopTiming,
    MakeArmServoLoop,
    MakeFreeCameraServoLoop,
    run_servo_loop,
)
from vsplan.sim.sight_check import sight_targets
from vsplan.sim.station import StationConfig
from vsplan.sim.summary import format_summary, make_summary, one_line, refused_summary
from vsplan.sim.teach import ArmTeacher, TaughtView, teach_free
from vsplan.systems.controller import ControllerGains
from vsplan.systems.features import RENDERED_CENTROID_NOISE_PX
from vsplan.systems.free_camera import DOT_MAX_VIEW_ANGLE_DEG
from vsplan.systems.reference import (
    EndpointCorrectedTrajectory,
    FixedImageGoal,
    StraightLineTrajectory,
    quintic_timing,
)

__all__ = [
    "check_arm_run",
    "format_summary",
    "make_log",
    "make_problem",
    "make_reference_trajectory",
    "simulate",
    "target_normals",
]


@drake_guard("the simulation")
def simulate(scenario: str | Path | Scenario | dict, out_dir: str | Path,
             run_uncertified: bool = False) -> dict:
    """Runs one scenario end to end and writes summary.json, log.npz, problem.yaml, plan.json.

    Args:
        scenario: a scenario file path, the name of a shipped scenario, a dict or a Scenario.
        out_dir: output folder (created).
        run_uncertified: track the plan even when it is not certified.

    Returns:
        The summary dictionary (also written to out_dir/summary.json).

    Raises:
        VsplanError: one-line message for malformed scenarios, unreachable poses, taught views
            with missing features, and plans that are not certified (unless run_uncertified);
            a Drake internal check that fails (SystemExit) ends as VsplanError too.
    """
    start = time.perf_counter()
    resolved = _resolve(scenario)
    spec = resolved.spec
    out = _output_folder(out_dir)
    station = make_station_config(resolved) if spec.robot.mode == "arm" else None
    desired, initial = _teach(resolved, station)
    problem = make_problem(resolved, desired.features_px, initial.features_px)
    t_plan = time.perf_counter()
    plan = plan_trajectory(problem_from_dict(problem, name=spec.name))
    planning_time = time.perf_counter() - t_plan
    arm, attempts = None, []
    if station is not None and plan.status == "infeasible":  # arm runs: try a longer detour
        around = _plan_around_arm(resolved, station, initial, plan, problem, None)
        plan, arm, problem, attempts = around.plan, around.check, around.problem, around.attempts
    _check_plan(plan, spec.controller.reference, run_uncertified)
    arm = arm or check_arm_run(resolved, station, initial, plan, problem)
    if arm is not None and not arm.ok and plan.certified:
        around = _plan_around_arm(resolved, station, initial, plan, problem, arm)
        plan, arm, problem = around.plan, around.check, around.problem
        attempts += around.attempts
    planning_time = time.perf_counter() - t_plan
    trajectory = make_reference_trajectory(plan, spec.controller.reference, initial.features_px,
                                           desired.features_px)
    if arm is not None and not arm.ok:
        summary = refused_summary(resolved, plan, arm, len(attempts))
        log = None
    else:
        raw, wall = _run(resolved, station, initial, trajectory, plan)
        log = make_log(resolved, raw, trajectory, plan)
        summary = make_summary(resolved, log, plan, wall)
    summary["arm_check"] = None if arm is None else arm.to_dict()
    summary["replans"] = attempts
    summary["planning_time_s"] = planning_time
    summary["total_wall_time_s"] = time.perf_counter() - start
    _write(make_output_folder(out), summary, log, problem, plan)
    return summary


def _plan_around_arm(r: ResolvedScenario, station: StationConfig, initial: TaughtView, plan,
                     problem: dict, arm: ArmCheck | None) -> Replanning:
    """Replans around what the arm check found, or around an infeasible plan (arm None)
    (replan.plan_around_arm), metric plans that are tracked only."""
    if plan.units != "m" or r.spec.controller.reference != "plan":
        return Replanning(plan, arm, problem)
    scene = Scene(ArmCollisionModel(station.arm.X_WBase(), r.obstacles_W), r.X_WC_desired,
                  sight_targets(r))
    return plan_around_arm(
        problem, plan, arm, scene, lambda p: plan_trajectory(problem_from_dict(p, name=r.spec.name)),
        lambda p, q: check_arm_run(r, station, initial, p, q))


def check_arm_run(r: ResolvedScenario, station: StationConfig | None, initial: TaughtView, plan,
                  problem: dict) -> ArmCheck | None:
    """The whole-arm check of the path the arm will be asked to follow (arm runs that track a
    plan or the straight line; classic IBVS has no planned path), before anything moves.

    The links rigid with the camera are certified by the plan when make_problem gave it their
    points; every link is verified densely (arm_check.check_arm_plan) with the planner's
    obstacle clearance. A tracked plan made with a robust mode and an error model is also
    checked on the real path: at the verification scales, with every link's first-order loss
    under the camera's pose deviation (sim.real_path).
    """
    if station is None or r.spec.controller.reference == "goal":
        return None
    path = plan if r.spec.controller.reference == "plan" else StraightLineTrajectory.from_plan(plan)
    clearance = planner_options(problem.get("planner")).obstacle_clearance if r.obstacles_W else 0.0
    if plan.units != "m":
        clearance = 0.0  # a normalized plan's clearance is not in meters
    real = real_path_model(plan, problem) if r.spec.controller.reference == "plan" else None
    return check_arm_plan(path, station.arm.X_WBase(), r.X_WC_desired, initial.q, r.obstacles_W,
                          clearance, r.spec.controller.tracking_time_s,
                          camera_points=covers_camera_links(problem), sight=sight_targets(r),
                          real_path=real)


def _output_folder(out_dir: str | Path) -> Path:
    """The output folder, checked to be creatable now but created only when results are written."""
    return check_output_folder(out_dir)


def _resolve(scenario: str | Path | Scenario | dict) -> ResolvedScenario:
    if isinstance(scenario, Scenario):
        return resolve(scenario)
    if isinstance(scenario, dict):
        return resolve(scenario_from_dict(scenario))
    return resolve(load_scenario(scenario))


def _teach(r: ResolvedScenario, station: StationConfig | None) -> tuple[TaughtView, TaughtView]:
    """The desired view first, then the initial view (paper §1)."""
    if station is None:
        return (teach_free(r.points_W, r.K, r.image_size, r.X_WC_desired, "desired"),
                teach_free(r.points_W, r.K, r.image_size, r.X_WC_initial, "initial"))
    seed = np.array(r.spec.robot.q_seed, float) if r.spec.robot.q_seed else None
    teacher = ArmTeacher(station, r.points_W, seed)
    return teacher.view(r.X_WC_desired, "desired"), teacher.view(r.X_WC_initial, "initial")


def make_problem(r: ResolvedScenario, p_desired: np.ndarray, p_initial: np.ndarray) -> dict:
    """The problem dictionary given to the planner: measured points plus the configured noise.

    Built by vsplan.scene_problem.problem_from_views, like the known-answer scenes' problems.
    Obstacles are expressed in F_des (the user knows the scene relative to the desired view, as in
    the paper); the scale is the true distance of two points (the paper's CAD case). In arm mode
    with a scale (meters) and `robot.camera_link_points`, the vertices of a polytope enclosing the
    links rigid with the camera (arm.camera_link_points, camera frame) are appended to
    `planner.camera_points`, so the plan keeps the camera housing and the last wrist link out of
    the obstacles too, not only the camera center. The dots' surface normals, with the detector's
    limit DOT_MAX_VIEW_ANGLE_DEG, make the problem's `viewing_angle` when `target.viewing_angle`
    says so (scene_problem.planner_normals).

    Raises:
        VsplanError: obstacles or a workspace without `target.scale_points` (meters in a
            normalized problem).
    """
    p_ini, p_des = add_view_noise(p_initial, p_desired, r.spec.camera.noise_px,
                                  r.spec.camera.seed, desired_first=True)
    planner = dict(r.planner)
    if _guards_camera_links(r):
        planner["camera_points"] = [list(map(float, p)) for p in planner.get("camera_points", [])] \
            + np.round(camera_link_points(), 9).tolist()
    try:
        return problem_from_views(r.points_W, r.X_WC_desired, p_ini, p_des, r.K_hat, r.image_size,
                                  obstacles_W=r.obstacles_W, workspace_D=r.spec.workspace,
                                  scale_points=r.scale_points, planner=planner, name=r.spec.name,
                                  noise_px=r.spec.camera.noise_px,
                                  model=bool(r.spec.target and r.spec.target.model),
                                  calibration_uncertainty=r.spec.camera.K_hat_uncertainty,
                                  normals_W=planner_normals(r.spec.target, target_normals(r)),
                                  max_view_deg=DOT_MAX_VIEW_ANGLE_DEG,
                                  measurement_noise_px=RENDERED_CENTROID_NOISE_PX if r.spec.robot.mode == "arm" else 0.0)
    except VsplanError as error:
        raise VsplanError(f"{error} (scenario key 'target.scale_points')") from None


def target_normals(r: ResolvedScenario) -> np.ndarray:
    """(n, 3) unit surface normals of the target's points in W (scene_problem.target_normals_W)."""
    return target_normals_W(r.dice, r.discs_W, r.spec.target.normal if r.spec.target else (0.0, 0.0, 1.0))


def _guards_camera_links(r: ResolvedScenario) -> bool:
    """Whether make_problem adds the arm's camera-rigid links to the planner's camera points."""
    return (r.spec.robot.mode == "arm" and r.spec.robot.camera_link_points
            and r.scale_points is not None and bool(r.obstacles_W))


def _check_plan(plan, reference: str, run_uncertified: bool) -> None:
    if plan.status == "error":
        raise VsplanError(f"planning failed: {one_line(plan.reason)}")
    if reference == "plan" and not plan.certified and not run_uncertified:
        raise VsplanError(f"the plan is not certified ({plan.status}: {one_line(plan.reason)}); "
                          "run it anyway with --run-uncertified")


def make_reference_trajectory(plan, reference: str, p_initial_px: np.ndarray,
                              p_desired_px: np.ndarray):
    """The image trajectory to track: the plan, the straight line, or the fixed goal.

    The noise of the scenario perturbs only what the planner is given; the reference starts on
    the measured initial image and ends on the measured (taught) desired image
    (EndpointCorrectedTrajectory), and classic IBVS servoes to the taught desired image.
    """
    if reference == "goal":
        return FixedImageGoal(p_desired_px, plan.depths(1.0))
    base = plan if reference == "plan" else StraightLineTrajectory.from_plan(plan)
    return EndpointCorrectedTrajectory(base, p_initial_px, p_desired_px)


def _gains(r: ResolvedScenario) -> ControllerGains:
    c = r.spec.controller
    interaction = c.interaction or ("current" if c.reference == "goal" else "reference")
    return ControllerGains(c.gain, c.max_linear_speed, c.max_angular_speed, interaction)


def _run(r: ResolvedScenario, station: StationConfig | None, initial: TaughtView, trajectory,
         plan) -> tuple[dict, float]:
    spec = r.spec
    timing = LoopTiming(spec.camera.frame_rate_hz, spec.controller.tracking_time_s,
                        spec.robot.diff_ik_period_s)
    if station is None:
        loop = MakeFreeCameraServoLoop(r.points_W, r.K, r.image_size, initial.X_WC, trajectory,
                                       plan.K_hat, _gains(r), timing,
                                       spec.camera.measurement_noise_px, spec.camera.seed,
                                       [list(s.center) + [s.radius] for s in r.obstacles_W],
                                       target_normals(r))
        return run_servo_loop(loop, spec.duration_s, initial.features_px)
    loop = MakeArmServoLoop(station, initial.q, initial.features_px, trajectory, plan.K_hat,
                            _gains(r), timing, spec.controller.gate_px,
                            spec.camera.render_window)
    return run_servo_loop(loop, spec.duration_s, initial.features_px, initial.q)


def make_log(r: ResolvedScenario, raw: dict, trajectory, plan) -> dict[str, np.ndarray]:
    """The log arrays (module docstring) from the loop's logs (servo.servo_log)."""
    X_DW = r.X_WC_desired.inverse().GetAsMatrix4()
    X_DC = np.einsum("ij,njk->nik", X_DW, raw["X_WC"])
    points_D = (X_DW[:3, :3] @ r.points_W.T).T + X_DW[:3, 3]
    points_px = np.array([project(r.K, X[:3, :3], X[:3, 3], points_D)[0] for X in X_DC])
    a = [quintic_timing(t, r.spec.controller.tracking_time_s)[0] for t in raw["t"]]
    reference = np.array([trajectory.image_points(ai) for ai in a])
    obstacles = np.array([list(X_DW[:3, :3] @ np.array(s.center) + X_DW[:3, 3]) + [s.radius]
                          for s in r.obstacles_W]).reshape(-1, 4)
    return {"t": raw["t"], "X_DC": X_DC, "points_px": points_px, "features_px": raw["features_px"],
            "points_D": points_D, "K_true": r.K, "obstacles": obstacles, "valid": raw["valid"],
            "reference_px": reference, "V_WC_C": raw["V_WC_C"], "K_hat": np.asarray(plan.K_hat),
            "points_D_estimated": np.asarray(plan.points_D, float),
            **({"q": raw["q"]} if "q" in raw else {})}


def _write(out: Path, summary: dict, log: dict | None, problem: dict, plan) -> None:
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if log is not None:
        np.savez_compressed(out / "log.npz", **log)
    (out / "problem.yaml").write_text(yaml.safe_dump(problem, sort_keys=False))
    plan.save(out / "plan.json")
