"""Regenerate every figure of the notebooks as PNG and PDF, and the 3D animation of the Fig. 2
run as a standalone Meshcat HTML file.

    python scripts/make_figures.py [OUT_DIR] [--fast]

OUT_DIR defaults to out/figures. --fast runs Fig. 2 with the free-flying camera (no animation).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib.pyplot as plt
from tqdm import tqdm

from vsplan.plots.paper import fig1, fig3, simulated_fig2
from vsplan.plots.runs import plot_runs, plot_runs_time_series


def save(figure, out: Path, name: str) -> list[Path]:
    paths = [out / f"{name}.png", out / f"{name}.pdf"]
    for path in paths:
        figure.savefig(path, dpi=150)
    plt.close(figure)
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="out/figures", type=Path)
    parser.add_argument("--fast", action="store_true", help="free-flying camera for Fig. 2, no animation")
    args = parser.parse_args()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    written = []
    steps = tqdm(total=4, desc="figures", unit="step")
    written += save(fig1()[0], out, "fig1_planning")
    steps.update()
    written += save(fig3()[0], out, "fig3_three_obstacles")
    steps.update()
    runs = simulated_fig2(out / "runs", fast=args.fast)
    written += save(plot_runs([runs["plan"], runs["ibvs"]]), out, "fig2_paths")
    written += save(plot_runs_time_series([runs["plan"], runs["ibvs"]]), out, "fig2_time_series")
    steps.update()
    if not args.fast:
        from vsplan.sim.replay import record_arm_run_html
        from vsplan.sim.scenario import load_scenario, resolve, shipped_scenarios

        scenario = resolve(load_scenario(shipped_scenarios()["fig2"]))
        written.append(record_arm_run_html(scenario, runs["plan"].log, out / "fig2_animation.html"))
    steps.update()
    steps.close()
    for path in written:
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
