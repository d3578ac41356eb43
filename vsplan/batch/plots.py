"""Matplotlib figures of a batch's result table: rates against the varied parameters, and the
distributions of margins, errors and timings. Functions build `matplotlib.figure.Figure` objects
(no pyplot state, any backend); `write_figures` saves rates.png and distributions.png."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from vsplan.batch.config import BatchConfig
from vsplan.batch.stats import group_values, rate, rows_in_group, varied_parameters

_PREFERRED_X = ("noise_px", "calibration_error")
_LABELS = {"noise_px": "noise half-width (px)", "calibration_error": "calibration error (x eq. 38 - eq. 37)",
           "focal_error": "focal-length error (relative)", "principal_error_px": "principal-point error (px)",
           "initial_position_m": "initial position perturbation (m)",
           "initial_rotation_deg": "initial rotation perturbation (deg)", "points_m": "point perturbation (m)",
           "obstacle_position_m": "obstacle position perturbation (m)", "obstacle_radius_m": "obstacle radius (m)"}


def write_figures(config: BatchConfig, summary: dict, rows: list[dict], out: str | Path) -> None:
    """Saves out/rates.png and out/distributions.png (nothing when there are no rows)."""
    if rows:
        plot_rates(config, summary, rows).savefig(Path(out) / "rates.png", dpi=110)
        plot_distributions(config, rows).savefig(Path(out) / "distributions.png", dpi=110)


def _figure(rows: int, cols: int, size: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    """A pyplot-free Figure and its axes grid."""
    fig = Figure(figsize=size)
    return fig, fig.subplots(rows, cols, squeeze=False)


def plot_rates(config: BatchConfig, summary: dict, rows: list[dict]) -> Figure:
    """Certified and success rates (Wilson 95 % bars) against the first varied parameter, one
    line per group of the second; outcome counts when nothing varies."""
    found = varied_parameters(config)
    varied = [p for p in _PREFERRED_X if p in found] + [p for p in found if p not in _PREFERRED_X]
    keys = ["certified"] + (["success"] if config.closed_loop else [])
    if not varied:
        fig, axes = _figure(1, 1, (6.0, 3.2))
        ax = axes[0, 0]
        outcomes = {k: v for k, v in summary["outcomes"].items() if v}
        ax.barh(list(outcomes), list(outcomes.values()), color="tab:blue")
        for y, v in enumerate(outcomes.values()):
            ax.text(v, y, f" {v}", va="center")
        ax.set_xlabel("runs")
        ax.set_title(f"{config.name}: {len(rows)} runs; " + ", ".join(
            f"{k} {100 * summary[k]['rate']:.1f} %" for k in keys))
        fig.tight_layout()
        return fig
    x_param, line_param = varied[0], (varied[1] if len(varied) > 1 else None)
    fig, axes = _figure(1, len(keys), (5.2 * len(keys), 3.8))
    lines = group_values(config, rows, line_param) if line_param else [None]
    for ax, key in zip(axes[0], keys):
        for line in lines:
            subset = rows_in_group(config, rows, line_param, line)
            xs = group_values(config, subset, x_param)
            stats = [rate(rows_in_group(config, subset, x_param, x), key) for x in xs]
            y = np.array([s["rate"] for s in stats])
            err = np.array([[s["rate"] - s["ci95"][0], s["ci95"][1] - s["rate"]] for s in stats]).T
            label = None if line_param is None else f"{line_param} = {line:.3g}"
            ax.errorbar(xs, 100 * y, yerr=100 * err, marker="o", capsize=3, label=label)
        ax.set_xlabel(_LABELS.get(x_param, x_param))
        ax.set_ylabel(f"{key} rate (%)")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        if line_param is not None:
            ax.legend(fontsize=8)
    fig.suptitle(f"{config.name}: {len(rows)} runs (bars: Wilson 95 % intervals)")
    fig.tight_layout()
    return fig


def _values(rows: list[dict], column: str, where=lambda r: True) -> np.ndarray:
    v = np.array([r[column] for r in rows if r.get(column) is not None and where(r)], float)
    return v[np.isfinite(v)]


def plot_distributions(config: BatchConfig, rows: list[dict]) -> Figure:
    """Histograms of margins, final errors and timings; depth ratio against final error."""
    fig, axes = _figure(2, 3, (14.0, 7.0))
    ok = lambda r: bool(r.get("success"))
    ax = axes[0, 0]
    certified = lambda r: bool(r.get("certified"))
    ax.hist(_values(rows, "plan_min_image_margin_px", certified), bins=30, color="tab:blue", alpha=0.7,
            label="planned (certified)")
    ax.hist(_values(rows, "min_image_margin_px"), bins=30, color="tab:orange", alpha=0.6, label="closed loop")
    ax.set(xlabel="smallest image margin (px)", ylabel="runs")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    ax.hist(_values(rows, "plan_min_obstacle_clearance", certified), bins=30, color="tab:blue", alpha=0.7,
            label="planned (certified)")
    ax.hist(_values(rows, "min_obstacle_clearance_m"), bins=30, color="tab:orange", alpha=0.6,
            label="closed loop (camera center, m)")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set(xlabel="smallest obstacle clearance (plan units)", ylabel="runs")
    ax.legend(fontsize=8)
    ax = axes[0, 2]
    err = _values(rows, "final_translation_error_m")
    if len(err):
        bins = np.logspace(np.log10(max(err.min(), 1e-6)), np.log10(max(err.max(), 1e-5)), 30)
        ax.hist([_values(rows, "final_translation_error_m", ok),
                 _values(rows, "final_translation_error_m", lambda r: not ok(r))],
                bins=bins, stacked=True, color=["tab:green", "tab:red"], label=["success", "failed"])
        ax.set_xscale("log")
        ax.legend(fontsize=8)
    ax.set(xlabel="final translation error (m)", ylabel="runs")
    ax = axes[1, 0]
    if len(err):
        for where, color, label in ((lambda r: not r.get("ambiguous_pose"), "tab:blue", "no warning"),
                                    (lambda r: bool(r.get("ambiguous_pose")), "tab:red", "ambiguous pose warned")):
            both = [r for r in rows if where(r) and r.get("depth_ratio") is not None
                    and r.get("final_translation_error_m") is not None]
            ax.scatter([r["depth_ratio"] for r in both], [r["final_translation_error_m"] for r in both],
                       s=10, color=color, alpha=0.6, label=label)
        ax.set_yscale("log")
        ax.set(xlabel="estimated / true depth", ylabel="final translation error (m)")
        ax.legend(fontsize=8)
    else:
        ax.hist(_values(rows, "depth_ratio"), bins=30, color="tab:blue")
        ax.set(xlabel="estimated / true depth", ylabel="runs")
    ax = axes[1, 1]
    ax.hist(_values(rows, "plan_total_ms"), bins=30, color="tab:purple")
    ax.set(xlabel="planning time (ms)", ylabel="runs")
    ax = axes[1, 2]
    ax.hist(_values(rows, "task_wall_s"), bins=30, color="tab:gray")
    ax.set(xlabel="task wall time on the worker (s)", ylabel="runs")
    fig.suptitle(f"{config.name}: {len(rows)} runs")
    fig.tight_layout()
    return fig
