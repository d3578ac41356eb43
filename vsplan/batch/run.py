"""One batch run, as a worker executes it: scenario -> plan -> (closed loop) -> one result row.

`run_one(config, index)` never raises for a failing run: `execute` wraps any run function and
turns an exception into a row with outcome `error` and its one-line reason. The row schema
(`COLUMNS`) is the result table's; `TIMING_COLUMNS` are the ones that depend on the machine and
its load (everything else is a deterministic function of the config and the run index).

Outcomes, and the `failure_kind` (with `failure_index`) a run that did not succeed gets:
    success        closed loop ran and met the scenario's success criteria
    failed         closed loop ran (or was refused before moving) and missed them:
                   `refused_before_moving` (whole-arm check), `obstacle_touched` (camera
                   center), `arm_touched`, `features_lost` or `goal_missed`, the first that applies
    certified      planning only, the plan is certified
    ambiguous      the views fit several distinct poses (plan status `ambiguous`); no closed
                   loop: `ambiguous_pose`
    not_certified  the plan is infeasible; no closed loop: the kind of the plan's first failed
                   check (`visibility`, `depth`, `obstacle`, `workspace`, with its point,
                   obstacle or half-space index), or `no_certificate` when every check passed
    error          the run raised (bad scenario, a taught point off the image, solver error, a
                   bug): the exception's type name, or `killed` when it killed its worker process
"""

from __future__ import annotations

import os
import socket
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path

import numpy as np

from vsplan.batch.config import PARAMETERS, BatchConfig
from vsplan.errors import VsplanError
from vsplan.ground_truth import true_scale
from vsplan.robust import ROBUST_MODES

OUTCOMES = ("success", "failed", "certified", "not_certified", "ambiguous", "error")
#: failure_kind of a run whose worker process died (Dask's KilledWorker).
KILLED = "killed"

#: (name, type) of every result column, in table order. Types: int, float, bool, str.
COLUMNS: list[tuple[str, type]] = [
    ("run_id", int), ("outcome", str), ("reason", str), ("failure_kind", str),
    ("failure_index", int), ("noise_seed", int),
    *[(p, float) for p in PARAMETERS],
    ("noise_px_used", float), ("K_hat_fx", float), ("K_hat_fy", float), ("K_hat_cx", float),
    ("K_hat_cy", float),
    ("certified", bool), ("plan_status", str), ("plan_reason", str), ("estimation_method", str),
    ("ambiguous_pose", bool), ("reprojection_rms_px", float), ("depth_ratio", float),
    ("scale_range_lo", float), ("scale_range_hi", float), ("true_scale", float),
    ("scale_covered", bool), ("image_widening_px", float), ("path_allowance_m", float),
    ("plan_units", str), ("plan_min_image_margin_px", float), ("plan_min_depth", float),
    ("plan_min_obstacle_clearance", float), ("plan_min_workspace_slack", float),
    ("plan_min_path_obstacle_clearance", float),
    ("plan_steps", int),
    ("closed_loop", bool), ("success", bool), ("final_translation_error_m", float),
    ("final_rotation_error_deg", float), ("min_image_margin_px", float),
    ("min_obstacle_clearance_m", float), ("features_lost", int), ("max_retreat_m", float),
    ("path_length_m", float),
    ("plan_total_ms", float), ("plan_estimate_ms", float), ("plan_build_ms", float),
    ("plan_solve_ms", float), ("plan_verify_ms", float), ("sim_wall_s", float),
    ("task_wall_s", float), ("worker", str),
]
COLUMN_NAMES = [name for name, _ in COLUMNS]
TIMING_COLUMNS = ("plan_total_ms", "plan_estimate_ms", "plan_build_ms", "plan_solve_ms",
                  "plan_verify_ms", "sim_wall_s", "task_wall_s", "worker")

#: run_fn(config, index, runs_dir) -> row (a mapping of some COLUMNS); run_one is the default.
RunFunction = Callable[[BatchConfig, int, "str | None"], dict]


def execute(config: BatchConfig, index: int, run_fn: RunFunction | None = None,
            runs_dir: str | None = None) -> dict:
    """Runs `run_fn` (default `run_one`) for one index and returns a complete row; never raises
    for a failing run (the row's outcome is `error` and `reason` the exception in one line)."""
    start = time.perf_counter()
    try:
        row = (run_fn or run_one)(config, index, runs_dir)
    except (Exception, SystemExit) as error:  # a failing run is recorded, never fatal
        # (SystemExit: Drake's DRAKE_DEMAND failures reach Python as SystemExit)
        row = {**sampled_parameters(config, index), **error_row(index, error)}
        if os.environ.get("VSPLAN_DEBUG"):
            row["reason"] += " | " + " ".join(traceback.format_exc().split())[-800:]
    row = complete_row(row)
    row["run_id"] = index
    row["task_wall_s"] = time.perf_counter() - start
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


def sampled_parameters(config: BatchConfig, index: int) -> dict:
    """What run `index` drew (sampling.make_run), or {} if even that fails."""
    from vsplan.batch.sampling import make_run

    try:
        return dict(make_run(config, index).parameters)
    except Exception:
        return {}


def error_row(index: int, error: BaseException) -> dict:
    """The row of a run that raised: outcome `error`, reason `Type: message` in one line,
    failure_kind the exception's type name."""
    message = one_line(str(error)) or "(no message)"
    reason = message if isinstance(error, VsplanError) else f"{type(error).__name__}: {message}"
    return {"run_id": index, "outcome": "error", "reason": reason, "failure_kind": type(error).__name__}


def killed_row(config: BatchConfig, index: int) -> dict:
    """The complete row of a run whose worker process died each time it ran it, also alone
    (outcome `error`, failure_kind `killed`)."""
    reason = ("killed: the worker process died each time it ran this run, also alone (Dask "
              "KilledWorker; e.g. a solver that calls exit(), or a crash in compiled code)")
    return complete_row({**sampled_parameters(config, index), "run_id": index, "outcome": "error",
                         "reason": reason, "failure_kind": KILLED})


def complete_row(row: dict) -> dict:
    """`row` with every column present (None where unknown, also for empty strings: the table
    cannot tell them apart) and no other key."""
    return {name: (None if row.get(name) == "" else row.get(name)) for name in COLUMN_NAMES}


def one_line(text: str) -> str:
    """Whitespace (newlines included) collapsed to single spaces."""
    return " ".join(str(text).split())


def run_one(config: BatchConfig, index: int, runs_dir: str | None = None) -> dict:
    """Generates run `index`, plans it and, if configured and certified, closes the loop.

    The closed loop is `vsplan.sim.simulation.simulate` on the run's scenario (so any row can be
    re-run alone with `vsplan simulate`), in a temporary folder, or in runs_dir/run_<id> when
    given (keep_runs). When simulate refuses the run (it refuses uncertified plans), the run is
    planned again here to record why; any other refusal is re-raised.

    Raises:
        VsplanError, or anything the planner or simulator raises (recorded by `execute`).
    """
    from vsplan.batch.sampling import make_run
    from vsplan.sim.scenario import resolve, scenario_from_dict

    run = make_run(config, index)
    resolved = resolve(scenario_from_dict(run.scenario, name=run.scenario["name"]))
    row = {"run_id": index, **run.parameters}
    refusal = None
    if config.closed_loop:
        try:
            summary, plan = closed_loop(run.scenario, index, runs_dir)
            return {**row, **plan_columns(plan, resolved), **loop_columns(summary)}
        except VsplanError as error:
            refusal = error
    plan = plan_scenario(resolved)
    if plan.certified and refusal is not None:
        raise refusal
    row.update(plan_columns(plan, resolved))
    row["closed_loop"] = False
    row["outcome"] = ("certified" if plan.certified else
                      "ambiguous" if plan.status == "ambiguous" else "not_certified")
    row["reason"] = "" if plan.certified else one_line(plan.reason)
    if plan.status == "ambiguous":
        row["failure_kind"] = "ambiguous_pose"
    elif not plan.certified:
        row["failure_kind"], row["failure_index"] = plan_failure(plan.checks)
    return row


def plan_failure(checks: list[dict]) -> tuple[str, int | None]:
    """(kind, index) of the first failed check of a plan file's `checks`, or
    ("no_certificate", None) when every check passed (the certificate alone failed)."""
    for check in checks:
        if not check.get("passed", True):
            return str(check["kind"]), check.get("index")
    return "no_certificate", None


def closed_loop(scenario: dict, index: int, runs_dir: str | None = None):
    """(summary, Plan) of `vsplan.sim.simulation.simulate` on the scenario.

    Raises:
        VsplanError: when simulate refuses the run (e.g. the plan is not certified).
    """
    from vsplan.plans import load_plan
    from vsplan.sim.simulation import simulate

    with tempfile.TemporaryDirectory(prefix="vsplan-run-") as tmp:
        out = Path(runs_dir) / f"run_{index:05d}" if runs_dir else Path(tmp)
        summary = simulate(scenario, out)
        return summary, load_plan(out / "plan.json")


def plan_scenario(resolved):
    """Teaches both views (analytic, or rendered with the arm), builds the problem like
    `vsplan simulate` does and plans it. Returns the Plan."""
    from vsplan.planner import plan as plan_trajectory
    from vsplan.problem import problem_from_dict
    from vsplan.sim.scenario import make_station_config
    from vsplan.sim.teach import ArmTeacher, teach_free
    from vsplan.sim.simulation import make_problem

    r = resolved
    if r.spec.robot.mode == "arm":
        seed = np.array(r.spec.robot.q_seed, float) if r.spec.robot.q_seed else None
        teacher = ArmTeacher(make_station_config(r), r.points_W, seed)
        desired, initial = teacher.view(r.X_WC_desired, "desired"), teacher.view(r.X_WC_initial, "initial")
    else:
        desired = teach_free(r.points_W, r.K, r.image_size, r.X_WC_desired, "desired")
        initial = teach_free(r.points_W, r.K, r.image_size, r.X_WC_initial, "initial")
    problem = make_problem(r, desired.features_px, initial.features_px)
    plan = plan_trajectory(problem_from_dict(problem, name=r.spec.name))
    if plan.status == "error":
        raise VsplanError(f"planning failed: {one_line(plan.reason)}")
    return plan


def plan_columns(plan, resolved) -> dict:
    """The plan's part of a row: status, estimation, verified margins, timings."""
    m, t, est = plan.margins, plan.timings_ms, plan.estimation
    return {
        "certified": bool(plan.certified), "plan_status": plan.status,
        "plan_reason": one_line(plan.reason), "estimation_method": est.get("method"),
        "ambiguous_pose": "ambiguous_pose" in (est.get("warnings") or []),
        "reprojection_rms_px": est.get("reprojection_rms_px"),
        "depth_ratio": depth_ratio(plan, resolved), "plan_units": plan.units,
        **scale_columns(plan, resolved),
        "plan_min_image_margin_px": m.get("min_image_margin_px"), "plan_min_depth": m.get("min_depth"),
        "plan_min_obstacle_clearance": m.get("min_obstacle_clearance"),
        "plan_min_workspace_slack": m.get("min_workspace_slack"),
        "plan_min_path_obstacle_clearance": m.get("min_path_obstacle_clearance"),
        "plan_steps": plan.solver.get("steps"),
        **{f"plan_{k}_ms": t.get(k) for k in ("total", "estimate", "build", "solve", "verify")},
    }


def scale_columns(plan, resolved) -> dict:
    """The estimate's scale range, the true scale (estimated / true RMS distance of the points
    from the desired camera center, vsplan.estimation.uncertainty) and whether the range holds
    it (metric plans only), and the image widening the planner used."""
    u = plan.estimation.get("uncertainty") or {}
    lo, hi = u.get("scale_range", (None, None))
    out = {"scale_range_lo": lo, "scale_range_hi": hi, "true_scale": None, "scale_covered": None,
           "image_widening_px": u.get("image_px") if plan.planner.get("uncertainty") in ROBUST_MODES else 0.0,
           "path_allowance_m": u.get("path_allowance")}
    if plan.units == "m" and lo is not None:
        true_D = resolved.X_WC_desired.inverse().multiply(resolved.points_W.T).T
        out["true_scale"] = true_scale(plan.points_D, true_D)
        out["scale_covered"] = bool(lo <= out["true_scale"] <= hi)
    return out


def depth_ratio(plan, resolved) -> float | None:
    """Median ratio of estimated to true depths of the object points in the desired view
    (metric plans only): 1 for a good estimate; the ambiguous Fig. 2 seeds give about 0.44."""
    if plan.units != "m":
        return None
    X_DW = resolved.X_WC_desired.inverse()
    true_z = X_DW.multiply(resolved.points_W.T)[2]
    return float(np.median(np.asarray(plan.points_D, float)[:, 2] / true_z))


def loop_columns(summary: dict) -> dict:
    """The closed loop's part of a row, and the outcome and reason it implies."""
    keys = ("final_translation_error_m", "final_rotation_error_deg", "min_image_margin_px",
            "min_obstacle_clearance_m", "features_lost", "max_retreat_m", "path_length_m")
    row = {k: summary.get(k) for k in keys}
    row.update(closed_loop=True, success=bool(summary["success"]), sim_wall_s=summary.get("wall_time_s"))
    row["outcome"] = "success" if row["success"] else "failed"
    row["reason"] = "" if row["success"] else summary["reason"]
    row["failure_kind"] = None if row["success"] else loop_failure(summary)
    return row


def loop_failure(summary: dict) -> str:
    """The failure_kind of a closed loop that missed its success criteria: the first of
    refused_before_moving (the whole-arm check refused the plan), obstacle_touched (camera
    center), arm_touched, features_lost, goal_missed that applies."""
    touched = lambda key: summary.get(key) is not None and summary[key] < 0.0
    if not summary.get("executed", True):
        return "refused_before_moving"
    if touched("min_obstacle_clearance_m"):
        return "obstacle_touched"
    if touched("min_arm_obstacle_clearance_m"):
        return "arm_touched"
    if summary.get("features_lost"):
        return "features_lost"
    return "goal_missed"

