"""Regenerate every figure of the notebooks as PNG and PDF, and the 3D animation of the Fig. 2
run as a standalone Meshcat HTML file.

    python scripts/make_figures.py [OUT_DIR] [--fast]

OUT_DIR defaults to out/figures. --fast runs Fig. 2 with the free-flying camera (no animation).
Prints one line per step with its duration (the arm run of Fig. 2 renders images and takes tens
of seconds). The animation needs no browser or live viewer: Drake's Meshcat serves on localhost at
a port the OS picks while the frames are recorded, and the file is its StaticHtml().
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from vsplan.plots.paper import fig1, fig3, simulated_fig2
from vsplan.plots.runs import plot_runs, plot_runs_time_series


class Progress:
    """One line per step: '[k/n] what ... done in s'."""

    def __init__(self, total: int) -> None:
        self.total, self.done, self.start = total, 0, None

    def step(self, what: str) -> None:
        self.finish()
        self.done += 1
        self.start = time.perf_counter()
        print(f"[{self.done}/{self.total}] {what} ...", end="", flush=True)

    def finish(self) -> None:
        if self.start is not None:
            print(f" {time.perf_counter() - self.start:.1f} s", flush=True)
            self.start = None


def save(figure, out: Path, name: str) -> list[Path]:
    paths = [out / f"{name}.png", out / f"{name}.pdf"]
    for path in paths:
        figure.savefig(path, dpi=150)
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="out/figures", type=Path)
    parser.add_argument("--fast", action="store_true", help="free-flying camera for Fig. 2, no animation")
    args = parser.parse_args()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    mode = "free camera" if args.fast else "arm, rendered images"
    progress = Progress(5 if args.fast else 6)
    written = []
    progress.step("Fig. 1: planning degrees 1 and 2")
    written += save(fig1()[0], out, "fig1_planning")
    progress.step("Fig. 3: planning degrees 2 and 3")
    written += save(fig3()[0], out, "fig3_three_obstacles")
    runs = simulated_fig2(out / "runs", fast=args.fast,
                          on_run=lambda label: progress.step(f"Fig. 2: simulating {label} ({mode})"))
    progress.step("Fig. 2: drawing the runs")
    written += save(plot_runs([runs["plan"], runs["ibvs"]]), out, "fig2_paths")
    written += save(plot_runs_time_series([runs["plan"], runs["ibvs"]]), out, "fig2_time_series")
    if not args.fast:
        from vsplan.sim.replay import record_arm_run_html
        from vsplan.sim.scenario import load_scenario, resolve, shipped_scenarios

        progress.step("Fig. 2: recording the Meshcat animation")
        scenario = resolve(load_scenario(shipped_scenarios()["fig2"]))
        written.append(record_arm_run_html(scenario, runs["plan"].log, out / "fig2_animation.html"))
    progress.finish()
    for path in written:
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
