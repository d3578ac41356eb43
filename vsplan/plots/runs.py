"""Matplotlib figures of closed-loop runs, from the logs `vsplan simulate` writes.

A run is a folder with log.npz, summary.json and plan.json (`load_run`). Figures: executed
camera paths against the plan in 3D (F_des, drawn with the desired camera's up vertical, as in
`plotting`), measured image trajectories against the planned ones, and time series of the
feature error, the camera velocity and the pose error (paper Fig. 2).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from vsplan.plans import Plan, load_plan
from vsplan.plots.plan import display_coordinates, draw_camera, draw_sphere, set_equal_aspect
from vsplan.rotations import rotation_angle_deg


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


def plot_runs_scene(runs: list[Run], ax=None):
    """Executed camera paths of several runs (solid) and the first run's plan (dashed), in F_des,
    with the true object points, the obstacles and the initial and desired cameras."""
    if ax is None:
        fig = plt.figure(figsize=(6.4, 5.2))
        ax = fig.add_subplot(projection="3d")
    first = runs[0]
    everything = [display_coordinates(first.log["points_D"])]
    ax.plot(*everything[0].T, "k.", ms=6, label="object points (true)")
    for k, run in enumerate(runs):
        path = display_coordinates(run.camera_centers_D)
        everything.append(path)
        ax.plot(*path.T, lw=2, color=f"C{k}", label=f"{run.name}: executed")
    if first.plan is not None:
        a = np.linspace(0, 1, 200)
        planned = display_coordinates(first.plan.translation_at(a))
        ax.plot(*planned.T, "--", color="k", lw=1.2, label=f"{first.name}: planned")
        depth = 0.15 * float(np.linalg.norm(planned[0] - planned[-1]) or 1.0)
        draw_camera(ax, first.plan, 0.0, depth, "tab:green", "initial camera")
        draw_camera(ax, first.plan, 1.0, depth, "tab:purple", "desired camera")
    for k, (cx, cy, cz, r) in enumerate(first.log["obstacles"]):
        draw_sphere(ax, (cx, cy, cz), r, "obstacle" if k == 0 else None)
        everything.append(display_coordinates(np.array([[cx, cy, cz]])))
    ax.set_xlabel("x, right [m]")
    ax.set_ylabel("z, forward [m]")
    ax.set_zlabel("-y, up [m]")
    set_equal_aspect(ax, np.vstack(everything))
    ax.set_title("camera path in $F_{des}$")
    ax.legend(loc="upper left", fontsize=7)
    return ax.figure


def plot_run_image(run: Run, ax=None):
    """Measured features (solid) against the planned image trajectories (dashed), pixels."""
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 5.0))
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
    ax.legend(loc="best", fontsize=7)
    return ax.figure


def plot_runs_time_series(runs: list[Run]):
    """Feature error, camera velocity and pose error over time for each run."""
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 3.8))
    for k, run in enumerate(runs):
        t, log, c = run.log["t"], run.log, f"C{k}"
        error = np.linalg.norm(log["features_px"] - log["points_px"][-1], axis=2).mean(axis=1)
        axes[0].plot(t, error, color=c, label=run.name)
        V = log["V_WC_C"]
        axes[1].plot(t, np.linalg.norm(V[:, 3:], axis=1), color=c, label=f"{run.name}: |v| [m/s]")
        axes[1].plot(t, np.linalg.norm(V[:, :3], axis=1), ":", color=c, label=f"{run.name}: |ω| [rad/s]")
        axes[2].plot(t, 1e3 * np.linalg.norm(run.camera_centers_D, axis=1), color=c,
                     label=f"{run.name}: translation [mm]")
        axes[2].plot(t, rotation_error_deg(log["X_DC"]), ":", color=c, label=f"{run.name}: rotation [deg]")
    axes[0].set_ylabel("mean feature error to the goal image [px]")
    axes[1].set_ylabel("camera speed")
    axes[2].set_ylabel("pose error")
    axes[2].set_yscale("symlog", linthresh=1.0)
    for ax, title in zip(axes, ("feature error", "camera velocity", "pose error to F_des")):
        ax.set_xlabel("t [s]")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_runs(runs: list[Run]):
    """3D paths and the first run's image side by side."""
    fig = plt.figure(figsize=(12.5, 5.6))
    plot_runs_scene(runs, ax=fig.add_subplot(1, 2, 1, projection="3d"))
    plot_run_image(runs[0], ax=fig.add_subplot(1, 2, 2))
    fig.tight_layout()
    return fig
