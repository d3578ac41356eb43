"""Matplotlib figures of a plan: the 3D scene (paper Fig. 1a) and the image plane (Fig. 1b).

Functions draw into axes they are given (or create a figure) and return the figure, so that
notebooks, the CLI and scripts share them. Frames: everything is drawn in F_des, in the plan's
units; image coordinates in pixels with v pointing down as on a screen.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np

from vsplan.plans import Plan


def display_coordinates(points_D: np.ndarray) -> np.ndarray:
    """F_des coordinates (x right, y down, z forward) to plotting axes (x, z, -y), so that the
    3D view has the desired camera's "up" pointing up."""
    p = np.asarray(points_D, float)
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


def camera_frustum(plan: Plan, a: float, depth: float) -> np.ndarray:
    """(5, 3) apex and four image-corner rays of the camera at abscissa a, cut at `depth`."""
    w, h = plan.image_size
    corners = np.array([[0, 0, 1], [w, 0, 1], [w, h, 1], [0, h, 1]], float)
    rays = corners @ np.linalg.inv(plan.K_hat).T * depth
    X = plan.camera_pose(a)
    return np.vstack([X.translation(), X.multiply(rays.T).T])


def draw_camera(ax, plan: Plan, a: float, depth: float, color: str, label: str | None) -> None:
    """Draw the planned camera at abscissa a as a frustum cut at `depth` (plan units)."""
    apex, *corners = display_coordinates(camera_frustum(plan, a, depth))
    for c in corners:
        ax.plot(*np.c_[apex, c], color=color, lw=0.8)
    ring = np.array([*corners, corners[0]])
    ax.plot(*ring.T, color=color, lw=1.2, label=label)


def draw_sphere(ax, center: Sequence[float], radius: float, label: str | None) -> None:
    """Draw a sphere given in F_des (display coordinates are applied here)."""
    u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
    c = display_coordinates(np.asarray(center))
    ax.plot_surface(c[0] + radius * np.cos(u) * np.sin(v), c[1] + radius * np.sin(u) * np.sin(v),
                    c[2] + radius * np.cos(v), color="tab:red", alpha=0.25, linewidth=0)
    ax.plot([], [], color="tab:red", alpha=0.5, lw=6, label=label)


def plot_scene(plan: Plan, obstacles: Sequence = (), ax=None, frames: int = 5,
               compare: Sequence[tuple[Plan, str]] = ()):
    """3D view in F_des: cameras at a = 0 and 1 (frusta), intermediate frames, path, points, spheres.

    Axes show F_des with the desired camera's up (-y) vertical (`display_coordinates`).

    Args:
        plan: the plan to draw.
        obstacles: objects with `center` and `radius` (problem.Obstacle), plan units.
        frames: number of intermediate camera frames drawn along the path.
        compare: other plans drawn as dashed paths, with their labels.
    """
    if ax is None:
        fig = plt.figure(figsize=(6.4, 5.2))
        ax = fig.add_subplot(projection="3d")
    a = np.linspace(0, 1, 200)
    path = display_coordinates(plan.translation_at(a))
    scale = float(np.linalg.norm(path[0] - path[-1])) or 1.0
    depth = 0.15 * scale
    ax.plot(*display_coordinates(plan.points_D).T, "k.", ms=6, label="object points $\\hat q_i$")
    ax.plot(*path.T, color="tab:blue", lw=2, label=f"planned path ({plan.status})")
    for other, label in compare:
        ax.plot(*display_coordinates(other.translation_at(a)).T, "--", color="tab:gray", lw=1.5, label=label)
        failure = first_failure(other)
        if failure is not None:
            ax.plot(*display_coordinates(other.translation_at(failure["at"]))[:, None], "rX", ms=9,
                    label=f"fails: {failure['name']}")
    draw_camera(ax, plan, 0.0, depth, "tab:green", "initial camera")
    draw_camera(ax, plan, 1.0, depth, "tab:purple", "desired camera")
    for s in np.linspace(0, 1, frames + 2)[1:-1]:
        draw_camera(ax, plan, s, 0.6 * depth, "tab:blue", None)
    for k, ob in enumerate(obstacles):
        draw_sphere(ax, ob.center, ob.radius, "obstacle" if k == 0 else None)
    unit = "m" if plan.units == "m" else "normalized units"
    ax.set_xlabel(f"x, right [{unit}]")
    ax.set_ylabel(f"z, forward [{unit}]")
    ax.set_zlabel(f"-y, up [{unit}]")
    set_equal_aspect(ax, np.vstack([path, display_coordinates(plan.points_D)]
                                + [display_coordinates(np.array(o.center))[None] for o in obstacles]))
    ax.set_title("camera path in $F_{des}$")
    ax.legend(loc="upper left", fontsize=7)
    return ax.figure


def first_failure(plan: Plan, kind: str | None = None) -> dict | None:
    """The failed check with the most negative slack (of one kind, if given), or None."""
    failed = [c for c in plan.checks if not c["passed"] and (kind is None or c["kind"] == kind)]
    return min(failed, key=lambda c: c["min"] - c["required"]) if failed else None


def set_equal_aspect(ax, points: np.ndarray) -> None:
    """Equal scale on the three axes of a 3D plot, around the given (display) points."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    center, half = 0.5 * (lo + hi), 0.5 * (hi - lo).max() * 1.1
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), center):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))


def plot_image(plan: Plan, screen: np.ndarray | None = None, ax=None,
               compare: Sequence[tuple[Plan, str]] = ()):
    """Image plane: initial points "o", desired points "x", planned image trajectories, screen.

    Args:
        screen: (2, 2) [[u_min, u_max], [v_min, v_max]] pixels (default: the whole image).
    """
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 5.0))
    w, h = plan.image_size
    screen = np.array([[0, w], [0, h]], float) if screen is None else np.asarray(screen)
    (u0, u1), (v0, v1) = screen
    ax.plot([u0, u1, u1, u0, u0], [v0, v0, v1, v1, v0], "k-", lw=1, label="screen")
    a = np.linspace(0, 1, 200)
    traj = plan.image_points(a)
    for i in range(traj.shape[1]):
        ax.plot(traj[:, i, 0], traj[:, i, 1], color="tab:blue", lw=1.2,
                label="planned image trajectories" if i == 0 else None)
    for other, label in compare:
        t2 = other.image_points(a)
        for i in range(t2.shape[1]):
            ax.plot(t2[:, i, 0], t2[:, i, 1], "--", color="tab:gray", lw=1, label=label if i == 0 else None)
        failure = first_failure(other, kind="visibility")
        if failure is not None:
            point = int(failure["name"].split()[3])
            ax.plot(*other.image_points(failure["at"])[point], "rX", ms=9, label=f"fails: {failure['name']}")
    ax.plot(*plan.points_initial.T, "o", mfc="none", color="tab:green", label="initial view")
    ax.plot(*plan.points_desired.T, "x", color="tab:purple", label="desired view")
    margin = 0.05 * max(w, h)
    ax.set_xlim(min(u0, traj[..., 0].min()) - margin, max(u1, traj[..., 0].max()) + margin)
    ax.set_ylim(max(v1, traj[..., 1].max()) + margin, min(v0, traj[..., 1].min()) - margin)
    ax.set_aspect("equal")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    ax.set_title(f"image plane (min margin {plan.margins.get('min_image_margin_px', float('nan')):.1f} px)")
    ax.legend(loc="best", fontsize=7)
    return ax.figure


def plot_plan(plan: Plan, obstacles: Sequence = (), screen: np.ndarray | None = None,
              compare: Sequence[tuple[Plan, str]] = ()):
    """Both views side by side (paper Fig. 1a and 1b)."""
    fig = plt.figure(figsize=(12.5, 5.6))
    plot_scene(plan, obstacles, ax=fig.add_subplot(1, 2, 1, projection="3d"), compare=compare)
    plot_image(plan, screen, ax=fig.add_subplot(1, 2, 2), compare=compare)
    fig.suptitle(f"{plan.status}: {plan.reason}", fontsize=9)
    fig.tight_layout()
    return fig
