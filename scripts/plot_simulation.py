"""Fig. 2-style figure of closed-loop runs: camera paths in F_des and image trajectories.

Usage:
    python scripts/plot_simulation.py OUT.png RUN_DIR [RUN_DIR ...]

Each RUN_DIR holds the log.npz written by `vsplan simulate`. Left: camera centres in F_des (the
first run's object points and obstacles). Right: the first run's measured features (solid), its
reference s*(t) (dotted), the initial ("o") and desired ("x") images.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _sphere(ax, centre, radius) -> None:
    u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
    ax.plot_surface(centre[0] + radius * np.cos(u) * np.sin(v),
                    centre[1] + radius * np.sin(u) * np.sin(v),
                    centre[2] + radius * np.cos(v), color="salmon", alpha=0.35, linewidth=0)


def plot(runs: list[Path], out: Path) -> None:
    """Writes the figure for the runs' log.npz files."""
    logs = [np.load(run / "log.npz") for run in runs]
    first = logs[0]
    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for run, log in zip(runs, logs):
        c = log["X_DC"][:, :3, 3]
        ax.plot(c[:, 0], c[:, 1], c[:, 2], label=run.name)
    q = first["points_D"]
    ax.scatter(q[:, 0], q[:, 1], q[:, 2], s=8, color="k")
    for o in first["obstacles"]:
        _sphere(ax, o[:3], o[3])
    ax.scatter([0], [0], [0], marker="^", color="g")
    everything = np.vstack([q] + [log["X_DC"][:, :3, 3] for log in logs]
                           + [o[:3] + o[3] * s for o in first["obstacles"] for s in (-1, 1)])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)  # equal scale on the three axes
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("camera centre in F_des")
    ax.legend(fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    f, r = first["features_px"], first["reference_px"]
    for i in range(f.shape[1]):
        ax2.plot(f[:, i, 0], f[:, i, 1], "b-", linewidth=1)
        ax2.plot(r[:, i, 0], r[:, i, 1], "r:", linewidth=1)
    ax2.plot(f[0, :, 0], f[0, :, 1], "ko", fillstyle="none")
    ax2.plot(r[-1, :, 0], r[-1, :, 1], "kx")
    ax2.set_xlim(0, 640)
    ax2.set_ylim(480, 0)
    ax2.set_aspect("equal")
    ax2.set_title(f"{runs[0].name}: measured (solid), reference (dotted)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    plot([Path(p) for p in sys.argv[2:]], Path(sys.argv[1]))
