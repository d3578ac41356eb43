"""The summary of a simulated run: what summary.json holds and the lines `vsplan simulate` prints.

make_summary judges an executed run from its log (vsplan.sim.outcome: final window, retreat,
occlusion, the scenario's success criteria); refused_summary is the summary of an arm run the
whole-arm check refused before moving; format_summary writes either for the command line. Every
key is described in docs/simulation.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vsplan.sim.arm_check import ArmCheck, ArmCollisionModel
from vsplan.sim.outcome import (
    failure_reasons,
    final_window,
    max_retreat,
    occlusion,
    pose_errors,
)
from vsplan.sim.scenario import ResolvedScenario, make_station_config


def make_summary(r: ResolvedScenario, log: dict, plan, wall_time_s: float) -> dict:
    """The summary of a run (see docs/simulation.md for every key)."""
    X_DC, t_D = log["X_DC"], log["X_DC"][:, :3, 3]
    w, h = r.image_size
    depth = np.einsum("nji,nkj->nki", X_DC[:, :3, :3], log["points_D"][None] - t_D[:, None])[..., 2]
    p = log["points_px"]
    margins = np.minimum.reduce([p[..., 0], w - p[..., 0], p[..., 1], h - p[..., 1]])
    margins = np.where(depth > 0, margins, -np.inf)
    obstacles = log["obstacles"]
    clearance = (np.linalg.norm(t_D[:, None] - obstacles[None, :, :3], axis=2) - obstacles[None, :, 3]
                 if len(obstacles) else None)
    lost = (log["valid"] < 0.5).any(axis=0)
    trans, rot = pose_errors(X_DC)
    window = final_window(log["t"], r.spec.success.window_s)
    summary = {
        **run_header(r, plan),
        "final_translation_error_m": float(trans[-1]),
        "final_rotation_error_deg": float(rot[-1]),
        "window_translation_error_m": float(np.max(trans[window])),
        "window_rotation_error_deg": float(np.max(rot[window])),
        "min_image_margin_px": float(np.min(margins)) if np.isfinite(np.min(margins)) else None,
        "points_behind_camera": bool(np.any(depth <= 0)),
        "min_depth_m": float(np.min(depth)),
        "min_obstacle_clearance_m": float(np.min(clearance)) if clearance is not None else None,
        "min_obstacle_index": (int(np.unravel_index(np.argmin(clearance), clearance.shape)[1])
                               if clearance is not None else None),
        "features_lost": int(lost.sum()),
        "frames_with_lost_features": int((log["valid"] < 0.5).any(axis=1).sum()),
        **occlusion(log["X_DC"], log["points_D"], log["obstacles"]),
        "max_retreat_m": max_retreat(t_D),
        "path_length_m": float(np.sum(np.linalg.norm(np.diff(t_D, axis=0), axis=1))),
        "sim_time_s": float(log["t"][-1]),
        "frames": int(len(log["t"])),
        "wall_time_s": float(wall_time_s),
        "executed": True,
    }
    # "No obstacle touched": the camera center (what the paper constrains, eq. 31-33) and, in arm
    # runs, every link of the arm (capsules; the links rigid with the camera are planned around,
    # see make_problem).
    summary["min_arm_obstacle_clearance_m"] = _arm_clearance(r, log)
    return _judged(summary, r, lost)


def run_header(r: ResolvedScenario, plan) -> dict:
    return {"scenario": r.spec.name, "mode": r.spec.robot.mode,
            "reference": r.spec.controller.reference, "plan_status": plan.status,
            "plan_reason": one_line(plan.reason), "plan_units": plan.units}


def _judged(summary: dict, r: ResolvedScenario, lost: np.ndarray) -> dict:
    reasons = failure_reasons(summary, r.spec.success, lost)
    summary["success"] = not reasons
    summary["failure_reasons"] = reasons
    summary["reason"] = "; ".join(reasons)
    return summary


def refused_summary(r: ResolvedScenario, plan, arm: ArmCheck, replans: int = 0) -> dict:
    """The summary of an arm run refused before moving: the camera stays at its initial pose
    (its final errors are the initial ones); `reason` is the arm check's of `plan` (the
    `replans` new plans tried did not pass either)."""
    X_DC0 = r.X_WC_desired.inverse().multiply(r.X_WC_initial).GetAsMatrix4()[None]
    trans, rot = pose_errors(X_DC0)
    reason = f"refused before moving: {arm.reason}" + (
        f" ({replans} new plans tried, none passed: see replans)" if replans else "")
    return {**run_header(r, plan), "final_translation_error_m": float(trans[0]),
            "final_rotation_error_deg": float(rot[0]), "window_translation_error_m": None,
            "window_rotation_error_deg": None, "min_image_margin_px": None,
            "points_behind_camera": False, "min_depth_m": None, "min_obstacle_clearance_m": None,
            "min_obstacle_index": None, "features_lost": 0, "frames_with_lost_features": 0,
            "frames_with_occluded_points": 0, "occluded_points": [],
            "max_retreat_m": 0.0, "path_length_m": 0.0, "sim_time_s": 0.0, "frames": 0,
            "wall_time_s": 0.0, "executed": False, "min_arm_obstacle_clearance_m": None,
            "success": False, "failure_reasons": [reason], "reason": reason}


def _arm_clearance(r: ResolvedScenario, log: dict) -> float | None:
    """Smallest distance of the arm's links (capsules) to the obstacles, meters (arm runs)."""
    if "q" not in log or not r.obstacles_W:
        return None
    model = ArmCollisionModel(make_station_config(r).arm.X_WBase(), r.obstacles_W, table=False)
    return float(model.closest(log["q"])["obstacle"][0])


def format_summary(summary: dict, out_dir: str | Path) -> str:
    """A few human-readable lines about a run, for the command line; a failed run's last line
    says why (every failed criterion, or the arm check's refusal)."""
    def mm(value: float | None) -> str:
        return "-" if value is None else f"{1e3 * value:.1f} mm"

    head = (f"scenario     {summary['scenario']} ({summary['mode']}, reference "
            f"{summary['reference']}), plan {summary['plan_status']}")
    result = "SUCCESS" if summary["success"] else f"FAILED ({summary['reason']})"
    tail = f"result       {result}; wrote {Path(out_dir)}"
    if not summary.get("executed", True):
        return "\n".join([head, tail])
    margin = summary["min_image_margin_px"]
    return "\n".join([
        head,
        f"final error  {mm(summary['final_translation_error_m'])}, "
        f"{summary['final_rotation_error_deg']:.3f} deg",
        f"margins      image {'behind camera' if margin is None else f'{margin:.1f} px'}, "
        f"obstacle {mm(summary['min_obstacle_clearance_m'])} (camera center), "
        f"{mm(summary['min_arm_obstacle_clearance_m'])} (arm)",
        f"features     {summary['features_lost']} lost in {summary['frames_with_lost_features']} "
        f"of {summary['frames']} frames; points hidden by an obstacle in "
        f"{summary['frames_with_occluded_points']} frames",
        f"time         {summary['sim_time_s']:.1f} s simulated in {summary['wall_time_s']:.2f} s",
        *([f"arm check    {summary['arm_check']['reason']}"] if summary.get("arm_check") else []),
        tail,
    ])


def one_line(text: str) -> str:
    """Whitespace (newlines included) collapsed to single spaces."""
    return " ".join(str(text).split())
