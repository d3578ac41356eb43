"""3D drawing primitives in F_des, shared by the plan and run figures.

Everything is given in F_des (x right, y down, z forward, the desired camera's frame) and drawn in
display coordinates (x, z, -y) so that the desired camera's "up" points up (`display_coordinates`).
Each function draws on a 3D axes it is given and returns nothing (or what it drew).
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import product

import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from vsplan.plans import Plan

#: Colors shared by the figures.
INITIAL_COLOR, DESIRED_COLOR, PATH_COLOR, OBSTACLE_COLOR = "tab:green", "tab:purple", "tab:blue", "tab:red"
WORKSPACE_COLOR = "tab:olive"


def display_coordinates(points_D: np.ndarray) -> np.ndarray:
    """F_des coordinates (x right, y down, z forward) to plotting axes (x, z, -y), so that the
    3D view has the desired camera's "up" pointing up. Linear and orthogonal: it maps directions
    as well as points."""
    p = np.asarray(points_D, float)
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


def camera_frustum(plan: Plan, a: float, depth: float) -> np.ndarray:
    """(5, 3) apex and four image-corner rays of the camera at abscissa a, cut at `depth`, F_des."""
    w, h = plan.image_size
    corners = np.array([[0, 0, 1], [w, 0, 1], [w, h, 1], [0, h, 1]], float)
    rays = corners @ np.linalg.inv(plan.K_hat).T * depth
    X = plan.camera_pose(a)
    return np.vstack([X.translation(), X.multiply(rays.T).T])


def draw_camera(ax, plan: Plan, a: float, depth: float, color: str, label: str | None,
                alpha: float = 1.0, lw: float = 1.2) -> None:
    """Draw the planned camera at abscissa a as a frustum cut at `depth` (plan units)."""
    apex, *corners = display_coordinates(camera_frustum(plan, a, depth))
    for c in corners:
        ax.plot(*np.c_[apex, c], color=color, lw=0.7 * lw, alpha=alpha)
    ring = np.array([*corners, corners[0]])
    ax.plot(*ring.T, color=color, lw=lw, alpha=alpha, label=label)


def draw_sphere(ax, center: Sequence[float], radius: float, label: str | None) -> None:
    """Draw a solid translucent sphere given in F_des."""
    x, y, z = _sphere_grid(center, radius, 24, 12)
    ax.plot_surface(x, y, z, color=OBSTACLE_COLOR, alpha=0.25, linewidth=0)
    ax.plot([], [], color=OBSTACLE_COLOR, alpha=0.5, lw=6, label=label)


def draw_wire_sphere(ax, center: Sequence[float], radius: float, label: str | None):
    """Draw a wireframe sphere given in F_des (the obstacle inflated by the clearance)."""
    x, y, z = _sphere_grid(center, radius, 16, 9)
    return ax.plot_wireframe(x, y, z, color=OBSTACLE_COLOR, lw=0.4, alpha=0.45, label=label)


def _sphere_grid(center: Sequence[float], radius: float, n_u: int, n_v: int) -> tuple:
    u, v = np.mgrid[0:2 * np.pi:complex(n_u), 0:np.pi:complex(n_v)]
    c = display_coordinates(np.asarray(center))
    return (c[0] + radius * np.cos(u) * np.sin(v), c[1] + radius * np.sin(u) * np.sin(v),
            c[2] + radius * np.cos(v))


def plane_in_box(normal: np.ndarray, offset: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Polygon where the plane normal'x = offset cuts the box [lo, hi] (display coordinates).

    Returns:
        (k, 3) vertices in order around the polygon (k = 3..6), or (0, 3) if the plane misses.
    """
    normal = np.asarray(normal, float)
    corners = np.array(list(product(*zip(lo, hi))), float)
    side = corners @ normal - offset
    hits = []
    for i, j in ((i, j) for i in range(8) for j in range(i + 1, 8)
                 if np.count_nonzero(corners[i] != corners[j]) == 1):
        if side[i] == 0:
            hits.append(corners[i])
        elif side[i] * side[j] < 0:
            hits.append(corners[i] + side[i] / (side[i] - side[j]) * (corners[j] - corners[i]))
    if len(hits) < 3:
        return np.zeros((0, 3))
    hits = np.unique(np.round(hits, 12), axis=0)
    center = hits.mean(axis=0)
    e1 = hits[0] - center
    e2 = np.cross(normal, e1)
    angles = np.arctan2((hits - center) @ e2, (hits - center) @ e1)
    return hits[np.argsort(angles)]


def clip_polygon(polygon: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """The part of a convex (k, 3) polygon where normal'x >= offset (Sutherland-Hodgman)."""
    kept = []
    for p, q in zip(polygon, np.roll(polygon, -1, axis=0)):
        sp, sq = p @ normal - offset, q @ normal - offset
        if sp >= 0:
            kept.append(p)
        if sp * sq < 0:
            kept.append(p + sp / (sp - sq) * (q - p))
    return np.array(kept).reshape(-1, 3)


def draw_workspace(ax, halfspaces: Sequence, label: str = "workspace boundary") -> list[np.ndarray]:
    """Draw the workspace half-spaces d'(t - o) >= w (eq. 31, F_des) as translucent faces of the
    region they allow, clipped to the current axis limits, each with a short arrow into the
    allowed side. Half-spaces that hold at every a bound the region together; one imposed at a
    single abscissa (`at`) is drawn as its whole plane in the box.

    Args:
        halfspaces: objects with `direction`, `origin`, `distance` and `at` (problem.Halfspace).

    Returns:
        The polygons drawn, one per half-space (display coordinates; (0, 3) if nothing shows).
    """
    lo = np.array([ax.get_xlim()[0], ax.get_ylim()[0], ax.get_zlim()[0]])
    hi = np.array([ax.get_xlim()[1], ax.get_ylim()[1], ax.get_zlim()[1]])
    planes = [_display_plane(w) for w in halfspaces]
    always = [plane for plane, w in zip(planes, halfspaces) if w.at is None]
    drawn = []
    for k, ((normal, offset), w) in enumerate(zip(planes, halfspaces)):
        face = plane_in_box(normal, offset, lo, hi)
        for other in always if w.at is None else ():
            if other is not planes[k] and len(face):
                face = clip_polygon(face, *other)
        drawn.append(face)
        if len(face) < 3:
            continue
        ax.add_collection3d(Poly3DCollection([face], facecolor=WORKSPACE_COLOR, alpha=0.15, edgecolor=WORKSPACE_COLOR,
                                             linewidth=0.8, linestyle="-" if w.at is None else "--", gid="workspace",
                                             label=label if not any(len(f) >= 3 for f in drawn[:-1]) else None))
        arrow = 0.05 * float((hi - lo).max()) * normal / np.linalg.norm(normal)
        ax.quiver(*face.mean(axis=0), *arrow, color=WORKSPACE_COLOR, lw=1.0, arrow_length_ratio=0.4)
    return drawn


def _display_plane(halfspace) -> tuple[np.ndarray, float]:
    """(normal, offset) of a half-space in display coordinates: normal'x >= offset."""
    d = display_coordinates(np.asarray(halfspace.direction, float))
    o = display_coordinates(np.asarray(halfspace.origin, float))
    return d, float(d @ o + halfspace.distance)


def draw_direction(ax, path: np.ndarray, color: str, count: int = 3) -> None:
    """Arrows along a (N, 3) display-coordinate path showing its direction of travel."""
    length = 0.12 * float(np.ptp(path, axis=0).max() or 1.0)
    for k in np.linspace(0, len(path) - 1, count + 2)[1:-1].astype(int):
        step = path[min(k + 1, len(path) - 1)] - path[max(k - 1, 0)]
        if np.linalg.norm(step) > 0:
            ax.quiver(*path[k], *(length * step / np.linalg.norm(step)), color=color, lw=2.0,
                      arrow_length_ratio=0.5, pivot="middle")


def set_equal_aspect(ax, points: np.ndarray) -> None:
    """Equal scale on the three axes of a 3D plot, around the given (display) points."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    center, half = 0.5 * (lo + hi), 0.5 * (hi - lo).max() * 1.1
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), center):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))


def settle_layout(fig, passes: int = 4):
    """Run the figure's constrained layout until its 3D axes settle, then keep that layout.

    A 3D axes' tight box depends on its size, so the pass made at draw time can leave a legend
    placed below it clipped by the figure's edge; a few passes converge.
    """
    engine = fig.get_layout_engine()
    for _ in range(passes):
        engine.execute(fig)
    fig.set_layout_engine("none")
    return fig


def label_axes_D(ax, unit: str) -> None:
    """Axis labels of a 3D view in F_des (display coordinates)."""
    ax.set_xlabel(f"x, right [{unit}]")
    ax.set_ylabel(f"z, forward [{unit}]")
    ax.set_zlabel(f"-y, up [{unit}]")
