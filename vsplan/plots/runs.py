"""Matplotlib figures of closed-loop runs, from the logs `vsplan simulate` writes.

A run is a folder with log.npz, summary.json and plan.json (`load_run`). Figures: executed
camera paths against the plan in 3D (F_des, drawn with the desired camera's up vertical, as in
`vsplan.plots.drawing`), measured image trajectories against the planned ones, and time series of the
feature error, the camera velocity and the pose error (paper Fig. 2). Every function builds a
`matplotlib.figure.Figure` (or draws on the axes it is given), never pyplot state.

The executed path is the true camera pose in F_des; the plan lives in the planner's estimate of
F_des (relative pose and points estimated from noisy pixels with K_hat, eq. 38), so the planned
path starts at the estimated initial camera, not at the true one; both end at the desired camera.
The run figures draw the estimated points beside the true ones and say so in the legend. A plan
in normalized units (no metric scale) is not drawn in the metric 3D view.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from vsplan.plans import Plan, load_plan
from vsplan.plots.drawing import (DESIRED_COLOR, INITIAL_COLOR, display_coordinates, draw_camera,
                                  draw_direction, draw_sphere, label_axes_D, set_equal_aspect,
                                  settle_layout)
from vsplan.rotations import rotation_angle_deg


#: Colors of the runs, in order.
RUN_COLORS = ("tab:blue", "tab:orange", "tab:cyan", "tab:brown", "tab:pink", "tab:gray")


@dataclass
class Run:
    """One simulated run: its log arrays, summary and plan."""

    name: str
    log: dict
    summary: dict
    plan: Plan | None

    @property
    def camera_centers_D(self) -> np.ndarray:
        return self.log["X_DC"][:, :3, 3]


def run_color(k: int) -> str:
    """Color of the k-th run (none of the initial, desired or obstacle colors)."""
    return RUN_COLORS[k % len(RUN_COLORS)]


def load_run(folder: str | Path, name: str | None = None) -> Run:
    """Read log.npz, summary.json and (if present) plan.json from a run folder."""
    folder = Path(folder)
    log = dict(np.load(folder / "log.npz"))
    summary = json.loads((folder / "summary.json").read_text())
    plan = load_plan(folder / "plan.json") if (folder / "plan.json").exists() else None
    return Run(name or folder.name, log, summary, plan)


def rotation_error_deg(X_DC: np.ndarray) -> np.ndarray:
    """Rotation angle of each camera pose relative to the desired one (F_des), degrees."""
    return rotation_angle_deg(X_DC[:, :3, :3])


def plot_runs_scene(runs: list[Run], ax=None) -> Figure:
    """Executed camera paths of several runs (solid, true poses) and the first run's plan
    (dashed, in the planner's estimate of F_des; metric plans only), in F_des, with the true and
    the estimated object points, the obstacles and the planned initial and desired cameras."""
    own = ax is None
    ax = ax if ax is not None else Figure(figsize=(6.4, 5.6), layout="constrained").add_subplot(projection="3d")
    first = runs[0]
    everything = [display_coordinates(first.log["points_D"])]
    ax.plot(*everything[0].T, "k.", ms=6, label="object points (true)")
    for k, run in enumerate(runs):
        path = display_coordinates(run.camera_centers_D)
        everything.append(path)
        ax.plot(*path.T, lw=2, color=run_color(k), label=f"{run.name}: executed")
        draw_direction(ax, path, run_color(k), count=2)
    ax.plot(*everything[1][0], "o", color=INITIAL_COLOR, ms=6, label="true initial camera center")
    ax.plot([0], [0], [0], "*", color=DESIRED_COLOR, ms=9, label="desired camera center (goal)")
    if first.plan is not None and first.plan.units == "m":
        planned = display_coordinates(first.plan.translation_at(np.linspace(0, 1, 200)))
        estimated = display_coordinates(first.plan.points_D)
        everything += [planned, estimated]
        ax.plot(*estimated.T, ".", color="0.55", ms=6, label="object points (estimated)")
        ax.plot(*planned.T, "--", color="k", lw=1.2,
                label=f"{first.name}: planned, in the estimated $F_{{des}}$")
        depth = 0.15 * float(np.linalg.norm(planned[0] - planned[-1]) or 1.0)
        draw_camera(ax, first.plan, 0.0, depth, INITIAL_COLOR, "estimated initial camera")
        draw_camera(ax, first.plan, 1.0, depth, DESIRED_COLOR, "desired camera")
    for k, (cx, cy, cz, r) in enumerate(first.log["obstacles"]):
        draw_sphere(ax, (cx, cy, cz), r, "obstacle" if k == 0 else None)
        everything.append(display_coordinates(np.array([[cx, cy, cz]])))
    label_axes_D(ax, "m")
    set_equal_aspect(ax, np.vstack(everything))
    ax.set_title("camera path in $F_{des}$")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), ncols=3, fontsize=7, frameon=False)
    return settle_layout(ax.figure) if own else ax.figure


def plot_run_image(run: Run, ax=None) -> Figure:
    """Measured features (solid) against the planned image trajectories (dashed), pixels."""
    ax = ax if ax is not None else Figure(figsize=(6.4, 5.4), layout="constrained").add_subplot()
    f = run.log["features_px"]
    w, h = run.plan.image_size if run.plan is not None else (640, 480)
    ax.plot([0, w, w, 0, 0], [0, 0, h, h, 0], "k-", lw=1, label="screen")
    for i in range(f.shape[1]):
        ax.plot(f[:, i, 0], f[:, i, 1], color="tab:blue", lw=1.2, label="measured" if i == 0 else None)
    if run.plan is not None:
        planned = run.plan.image_points(np.linspace(0, 1, 200))
        for i in range(planned.shape[1]):
            ax.plot(planned[:, i, 0], planned[:, i, 1], "--", color="tab:orange", lw=1,
                    label="planned" if i == 0 else None)
    ax.plot(*f[0].T, "o", mfc="none", color="tab:green", label="initial view")
    ax.plot(*f[-1].T, "x", color="tab:purple", label="final view")
    ax.set_xlim(-0.05 * w, 1.05 * w)
    ax.set_ylim(1.05 * h, -0.05 * h)
    ax.set_aspect("equal")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    ax.set_title(f"{run.name}: image")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncols=3, fontsize=7, frameon=False)
    return ax.figure


def feature_error_px(log: dict) -> np.ndarray:
    """(N,) mean distance of the valid measured features to the goal image (the reference's last
    sample, the taught desired view), pixels; NaN in frames where every feature is lost."""
    error = np.linalg.norm(log["features_px"] - log["reference_px"][-1], axis=2)
    valid = log["valid"] > 0.5
    with np.errstate(invalid="ignore"):
        return np.where(valid, error, 0.0).sum(axis=1) / valid.sum(axis=1)


def plot_runs_time_series(runs: list[Run]) -> Figure:
    """Feature error, camera velocity and pose error over time for each run."""
    fig = Figure(figsize=(13.5, 4.0), layout="constrained")
    axes = fig.subplots(1, 3)
    for k, run in enumerate(runs):
        t, log, c = run.log["t"], run.log, run_color(k)
        axes[0].plot(t, feature_error_px(log), color=c, label=run.name)
        V = log["V_WC_C"]
        axes[1].plot(t, np.linalg.norm(V[:, 3:], axis=1), color=c, label=f"{run.name}: |v| [m/s]")
        axes[1].plot(t, np.linalg.norm(V[:, :3], axis=1), ":", color=c, label=f"{run.name}: |ω| [rad/s]")
        axes[2].plot(t, 1e3 * np.linalg.norm(run.camera_centers_D, axis=1), color=c,
                     label=f"{run.name}: translation [mm]")
        axes[2].plot(t, rotation_error_deg(log["X_DC"]), ":", color=c, label=f"{run.name}: rotation [deg]")
    axes[0].set_ylabel("mean feature error [px]")
    axes[1].set_ylabel("camera speed")
    axes[2].set_ylabel("pose error")
    axes[2].set_yscale("symlog", linthresh=1.0)
    for ax, title in zip(axes, ("valid features to the goal image", "camera velocity", "pose error to F_des")):
        ax.set_xlabel("t [s]")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def plot_runs(runs: list[Run]) -> Figure:
    """3D paths and the first run's image side by side."""
    fig = Figure(figsize=(12.5, 6.6), layout="constrained")
    plot_runs_scene(runs, ax=fig.add_subplot(1, 2, 1, projection="3d"))
    plot_run_image(runs[0], ax=fig.add_subplot(1, 2, 2))
    return settle_layout(fig)
