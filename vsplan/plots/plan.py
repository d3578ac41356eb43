"""Matplotlib figures of a plan: the 3D scene (paper Fig. 1a) and the image plane (Fig. 1b).

Functions draw into axes they are given (or build a `matplotlib.figure.Figure`, never pyplot
state) and return the figure, so that notebooks, the CLI and scripts share them. Frames:
everything is drawn in F_des, in the plan's units; image coordinates in pixels with v pointing
down as on a screen. What the plan alone does not hold (obstacles, workspace, screen, margin,
clearance, name) comes from the `Problem` it was planned from, when given.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from vsplan.plans import Plan
from vsplan.robust import NEGLIGIBLE_PX, ROBUST_MODES
from vsplan.plots.drawing import (DESIRED_COLOR, INITIAL_COLOR, PATH_COLOR, display_coordinates,
                                  draw_camera, draw_direction, draw_sphere, draw_wire_sphere,
                                  draw_workspace, label_axes_D, set_equal_aspect, settle_layout)

#: Color of the binding (tightest or failing) image track and of failure markers.
BINDING_COLOR = "tab:red"
_SAMPLES = np.linspace(0, 1, 200)


def first_failure(plan: Plan, kind: str | None = None) -> dict | None:
    """The failed check with the most negative slack (of one kind, if given), or None."""
    failed = [c for c in plan.checks if not c["passed"] and (kind is None or c["kind"] == kind)]
    return min(failed, key=_slack) if failed else None


def binding_check(plan: Plan, kind: str) -> dict | None:
    """The check of one kind with the smallest slack (min - required), passed or not, or None."""
    checks = [c for c in plan.checks if c["kind"] == kind]
    return min(checks, key=_slack) if checks else None


def _slack(check: dict) -> float:
    return check["min"] - check["required"]


def format_length(value: float, units: str) -> str:
    """A length in the plan's units, in millimeters when the plan is metric."""
    return f"{1e3 * value:.2f} mm" if units == "m" else f"{value:.3g} (normalized)"


def plan_title(plan: Plan, name: str | None = None) -> str:
    """Human title: example name, status, degree, and the binding or failing margin."""
    head = f"{name + ': ' if name else ''}{plan.status}, translation degree {plan.translation_degree}"
    failure = first_failure(plan)
    if failure is not None:
        short = _slack(failure)
        amount = f"{-short:.1f} px" if failure["kind"] == "visibility" else format_length(-short, plan.units)
        return f"{head}\nfails: {failure['name']} by {amount} at a = {failure['at']:.2f}"
    parts = []
    image = binding_check(plan, "visibility")
    if image is not None:
        parts.append(f"image margin {image['min']:.1f} px (required {image['required']:g})")
    for kind, what in (("obstacle", "obstacle clearance"), ("obstacle_path", "with the path deviation"),
                       ("workspace", "workspace slack")):
        check = binding_check(plan, kind)
        if check is not None:
            required = f" (required {format_length(check['required'], plan.units)})" if check["required"] else ""
            parts.append(f"{what} {format_length(check['min'], plan.units)}{required}")
    return head + ("\ntightest: " + ", ".join(parts) if parts else "")


def plot_scene(plan: Plan, problem=None, ax=None, frames: int = 3,
               compare: Sequence[tuple[Plan, str]] = ()) -> Figure:
    """3D view in F_des: initial and desired cameras (frusta), a few lighter intermediate
    frames, the path with arrows in the direction of travel, the real paths t(a) / s at both ends
    of a robust plan's scale range (thin), where its real clearance with the path deviation is
    least (a ring), the points, the obstacles (solid) with their clearance (wireframe), and the
    workspace half-spaces (translucent faces of the region they allow, `drawing.draw_workspace`).

    Args:
        plan: the plan to draw.
        problem: the Problem it was planned from (obstacles, workspace, clearance), or None.
        ax: a 3D axes to draw on, or None for a new figure.
        frames: number of intermediate camera frames drawn along the path.
        compare: other plans drawn as dashed paths, with their labels.
    """
    own = ax is None
    ax = ax if ax is not None else Figure(figsize=(6.4, 5.6), layout="constrained").add_subplot(projection="3d")
    obstacles = problem.obstacles if problem is not None else ()
    path = display_coordinates(plan.translation_at(_SAMPLES))
    depth = 0.15 * (float(np.linalg.norm(path[0] - path[-1])) or 1.0)
    points = display_coordinates(plan.points_D)
    ax.plot(*points.T, "k.", ms=6, label="object points $\\hat q_i$")
    ax.plot(*path.T, color=PATH_COLOR, lw=2, label=f"planned path ({plan.status})")
    draw_direction(ax, path, PATH_COLOR)
    for s, style in zip(certified_scale_range(plan), (":", "-.")):
        ax.plot(*(path / s).T, style, color=PATH_COLOR, lw=1, alpha=0.8,
                label=f"real path if the scene is {s:.3g}x the estimate's")
    for other, label in compare:
        ax.plot(*display_coordinates(other.translation_at(_SAMPLES)).T, "--", color="tab:gray", lw=1.5, label=label)
        failure = first_failure(other)
        if failure is not None:
            ax.plot(*display_coordinates(other.translation_at(failure["at"]))[:, None], "X", color=BINDING_COLOR,
                    ms=9, label=f"fails: {failure['name']}")
    real = binding_check(plan, "obstacle_path")
    if real is not None:
        ax.plot(*display_coordinates(plan.translation_at(real["at"]))[:, None], "o", mfc="none",
                color=BINDING_COLOR, ms=9, label=f"least real clearance with the path deviation, "
                f"{format_length(real['min'], plan.units)} (a = {real['at']:.2f})")
    draw_camera(ax, plan, 0.0, depth, INITIAL_COLOR, "initial camera (start)")
    draw_camera(ax, plan, 1.0, depth, DESIRED_COLOR, "desired camera (goal)")
    for s in np.linspace(0, 1, frames + 2)[1:-1]:
        draw_camera(ax, plan, s, 0.6 * depth, PATH_COLOR, None, alpha=0.35, lw=0.8)
    clearance = problem.planner.obstacle_clearance if problem is not None else 0.0
    for k, ob in enumerate(obstacles):
        draw_sphere(ax, ob.center, ob.radius, "obstacle" if k == 0 else None)
        if clearance > 0:
            draw_wire_sphere(ax, ob.center, ob.radius + clearance,
                             f"obstacle + clearance {format_length(clearance, plan.units)}" if k == 0 else None)
    label_axes_D(ax, "m" if plan.units == "m" else "normalized units")
    set_equal_aspect(ax, np.vstack([path, points] + [display_coordinates(np.array(o.center))[None] for o in obstacles]))
    draw_workspace(ax, problem.workspace if problem is not None else ())
    ax.set_title("camera path in $F_{des}$")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), ncols=2, fontsize=7, frameon=False)
    return settle_layout(ax.figure) if own else ax.figure


def certified_scale_range(plan: Plan) -> tuple[float, ...]:
    """(s_lo, s_hi) of a robust plan with a scale range wider than 0.1 % (the real path is
    t(a) / s, vsplan.robust), else ()."""
    u = plan.estimation.get("uncertainty") or {}
    lo, hi = u.get("scale_range", (1.0, 1.0))
    if plan.planner.get("uncertainty", "robust") not in ROBUST_MODES or hi / lo < 1.001:
        return ()
    return (lo, hi)


def image_widening(plan: Plan) -> float:
    """The mid-path widening of a robust plan's image margin, pixels (0 when none)."""
    u = plan.estimation.get("uncertainty") or {}
    if plan.planner.get("uncertainty", "robust") not in ROBUST_MODES or u.get("image_px", 0.0) < NEGLIGIBLE_PX:
        return 0.0
    return float(u["image_px"])


def plot_image(plan: Plan, problem=None, ax=None, compare: Sequence[tuple[Plan, str]] = ()) -> Figure:
    """Image plane: initial points "o", desired points "x", planned image trajectories numbered
    by point index (the binding one highlighted), the screen, the screen shrunk by the margin and,
    for a robust plan, by the margin plus its mid-path widening at a = 1/2.

    Args:
        plan: the plan to draw.
        problem: the Problem it was planned from (screen, margin), or None (whole image, margin
            read from the plan's visibility checks).
        ax: axes to draw on, or None for a new figure.
        compare: other plans drawn dashed, with their labels; a failing visibility check is marked.
    """
    ax = ax if ax is not None else Figure(figsize=(6.4, 5.4), layout="constrained").add_subplot()
    screen = _screen(plan, problem)
    margin = problem.planner.margin_px if problem is not None else _required_margin(plan)
    (u0, u1), (v0, v1) = screen
    ax.add_patch(Rectangle((u0, v0), u1 - u0, v1 - v0, fill=False, color="k", lw=1, label="screen"))
    if margin:
        ax.add_patch(Rectangle((u0 + margin, v0 + margin), u1 - u0 - 2 * margin, v1 - v0 - 2 * margin,
                               fill=False, color="0.45", lw=0.8, ls="--", label=f"screen less the {margin:g} px margin"))
    widening = image_widening(plan)
    if widening:
        inner = margin + widening
        ax.add_patch(Rectangle((u0 + inner, v0 + inner), u1 - u0 - 2 * inner, v1 - v0 - 2 * inner,
                               fill=False, color="0.45", lw=0.8, ls=":",
                               label=f"and less the widening at a = 1/2 ({widening:.1f} px, zero at the ends)"))
    for other, label in compare:
        _draw_compared_tracks(ax, other, label)
    binding = binding_check(plan, "visibility")
    binding_point = binding.get("index") if binding is not None else None
    traj = plan.image_points(_SAMPLES)
    for i in range(traj.shape[1]):
        emphasis = i == binding_point
        ax.plot(traj[:, i, 0], traj[:, i, 1], color=BINDING_COLOR if emphasis else PATH_COLOR,
                lw=2.0 if emphasis else 1.2, label="planned image trajectories" if i == 0 else None)
        mid = len(_SAMPLES) // 2
        ax.annotate("", xy=traj[mid + 1, i], xytext=traj[mid - 1, i],
                    arrowprops={"arrowstyle": "-|>", "color": PATH_COLOR, "lw": 0})
        _number_track(ax, traj[:, i], i, BINDING_COLOR if emphasis else "k")
    if binding_point is not None:
        ax.plot(*plan.image_points(binding["at"])[binding_point], "o", color=BINDING_COLOR, ms=5,
                label=f"binding: point {binding_point}, {binding['min']:.1f} px at a = {binding['at']:.2f}")
    ax.plot(*plan.points_initial.T, "o", mfc="none", color=INITIAL_COLOR, label="initial view (start)")
    ax.plot(*plan.points_desired.T, "x", color=DESIRED_COLOR, label="desired view (goal)")
    _frame_image(ax, plan, screen, traj)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncols=2, fontsize=7, frameon=False)
    return ax.figure


def _number_track(ax, track: np.ndarray, index: int, color: str) -> None:
    """Write the point index just before the track's start, away from the direction it leaves in."""
    leaving = track[min(10, len(track) - 1)] - track[0]
    away = -leaving / (np.linalg.norm(leaving) or 1.0)
    ax.annotate(str(index), track[0], xytext=(9 * away[0], -9 * away[1]), textcoords="offset points",
                fontsize=8, ha="center", va="center", color=color, gid="track-index")


def _screen(plan: Plan, problem) -> np.ndarray:
    if problem is not None and problem.screen is not None:
        return np.asarray(problem.screen, float)
    w, h = plan.image_size
    return np.array([[0, w], [0, h]], float)


def _required_margin(plan: Plan) -> float:
    return max((c["required"] for c in plan.checks if c["kind"] == "visibility"), default=0.0)


def _draw_compared_tracks(ax, other: Plan, label: str) -> None:
    tracks = other.image_points(_SAMPLES)
    for i in range(tracks.shape[1]):
        ax.plot(tracks[:, i, 0], tracks[:, i, 1], "--", color="tab:gray", lw=1, label=label if i == 0 else None)
    failure = first_failure(other, kind="visibility")
    point = failure.get("index") if failure is not None else None
    if point is not None:
        ax.plot(*other.image_points(failure["at"])[point], "X", color=BINDING_COLOR, ms=9,
                label=f"fails: {failure['name']}")


def _frame_image(ax, plan: Plan, screen: np.ndarray, traj: np.ndarray) -> None:
    (u0, u1), (v0, v1) = screen
    pad = 0.05 * max(plan.image_size)
    ax.set_xlim(min(u0, traj[..., 0].min()) - pad, max(u1, traj[..., 0].max()) + pad)
    ax.set_ylim(max(v1, traj[..., 1].max()) + pad, min(v0, traj[..., 1].min()) - pad)
    ax.set_aspect("equal")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    ax.set_title("image plane")


def plot_plan(plan: Plan, problem=None, compare: Sequence[tuple[Plan, str]] = ()) -> Figure:
    """Both views side by side (paper Fig. 1a and 1b), titled with `plan_title`.

    Args:
        plan: the plan to draw.
        problem: the Problem it was planned from (obstacles, workspace, screen, margin,
            clearance, name), or None.
        compare: other plans drawn dashed, with their labels.
    """
    fig = Figure(figsize=(12.5, 6.6), layout="constrained")
    plot_scene(plan, problem, ax=fig.add_subplot(1, 2, 1, projection="3d"), compare=compare)
    plot_image(plan, problem, ax=fig.add_subplot(1, 2, 2), compare=compare)
    fig.suptitle(plan_title(plan, problem.name if problem is not None else None), fontsize=11)
    return settle_layout(fig)
