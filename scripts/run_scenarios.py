"""Runs every shipped scenario with simulate() and prints the results table of docs/simulation.md.

Usage:
    python scripts/run_scenarios.py [OUT_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

from vsplan.sim.scenario import shipped_scenarios
from vsplan.sim.simulation import simulate


def main() -> None:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/scenarios")
    print("| scenario | mode | reference | plan | final error (mm, deg) | min margin (px) | "
          "min clearance (mm) | lost | max retreat (m) | path (m) | success |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in shipped_scenarios():
        s = simulate(name, out / name)
        clearance = ("-" if s["min_obstacle_clearance_m"] is None
                     else f"{1e3 * s['min_obstacle_clearance_m']:.1f}")
        margin = "behind" if s["min_image_margin_px"] is None else f"{s['min_image_margin_px']:.0f}"
        print(f"| {name} | {s['mode']} | {s['reference']} | {s['plan_status']} | "
              f"{1e3 * s['final_translation_error_m']:.2f}, {s['final_rotation_error_deg']:.3f} | "
              f"{margin} | {clearance} | {s['features_lost']} | {s['max_retreat_m']:.3f} | "
              f"{s['path_length_m']:.3f} | {s['success']} |")


if __name__ == "__main__":
    main()
