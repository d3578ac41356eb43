"""Benchmark of the closed-loop simulation: real-time factors and per-frame costs.

Usage:
    python scripts/benchmark_simulation.py [--repeat N] [--json PATH]

Runs the shipped scenarios end to end (simulate()) and times the whole-arm check of the arm
scenarios (vsplan.sim.arm_check: the planned path alone, and with the real path of robust plans,
vsplan.sim.real_path) against their runs' total wall time, and the pieces of the rendered loop:
one RenderEngineVtk frame at 640x480 and of the tracker's window only (camera.window_image,
around fig2's desired dots), dot extraction on the whole image and in the window, one
differential-IK step. With --whole-frames the arm scenarios run a second time rendering whole
frames (camera.render_window: false), for the comparison. Prints the machine
(cores, load average at the start and at the end, Drake and Python versions), a Markdown table
with the loop's milliseconds per frame and real-time factor, and the per-piece costs; the numbers
recorded in docs/simulation.md come from this script. Timings depend on the load: record the
load averages printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from importlib import metadata

import numpy as np
import yaml

from vsplan.geometry import project
from vsplan.planner import plan as plan_trajectory
from vsplan.problem import problem_from_dict
from vsplan.sim.arm import CAMERA_FRAME, make_arm_plant, solve_camera_ik
from vsplan.sim.real_path import real_path_model
from vsplan.sim.scenario import load_scenario, make_station_config, resolve, shipped_scenarios
from vsplan.sim.simulation import check_arm_run, make_problem, simulate
from vsplan.sim.teach import ArmTeacher
from vsplan.sim.station import MakeServoingStation
from vsplan.systems.camera_to_joints import CameraVelocityToJointCommand
from vsplan.systems.features import GATE_PX, BlobParams, dark_blob_centroids, window_around

SCENARIOS = ("fig2", "rotation_09pi_arm", "approach_25x_arm", "fig2_free", "rotation_09pi",
             "rotation_09pi_ibvs")


def time_scenarios(repeat: int, whole_frames: bool = False) -> list[dict]:
    """simulate() on each scenario; the loop's wall time excludes teaching and planning. With
    `whole_frames` the arm scenarios only, rendering whole frames (camera.render_window false)."""
    rows = []
    for name in SCENARIOS:
        with open(shipped_scenarios()[name]) as f:
            scenario = yaml.safe_load(f)
        if whole_frames:
            if scenario.get("robot", {}).get("mode") != "arm":
                continue
            scenario["camera"] = {**scenario.get("camera", {}), "render_window": False}
        best = None
        for _ in range(repeat):
            with tempfile.TemporaryDirectory() as out:
                summary = simulate(scenario, out)
                summary["feature_error_px"] = feature_error_px(np.load(f"{out}/log.npz"))
            if best is None or summary["wall_time_s"] < best["wall_time_s"]:
                best = summary
        rows.append({"scenario": name + (" (whole frames)" if whole_frames else ""),
                     "whole_frames": whole_frames,
                     "mode": best["mode"], "sim_time_s": best["sim_time_s"],
                     "frames": best["frames"], "wall_time_s": best["wall_time_s"],
                     "ms_per_frame": 1e3 * best["wall_time_s"] / best["frames"],
                     "real_time_factor": best["sim_time_s"] / best["wall_time_s"],
                     "total_wall_time_s": best["total_wall_time_s"],
                     "success": best["success"], "feature_error_px": best["feature_error_px"],
                     "final_translation_error_m": best["final_translation_error_m"],
                     "final_rotation_error_deg": best["final_rotation_error_deg"]})
    return rows


def feature_error_px(log) -> float:
    """Largest distance of a tracked feature from its dot's true projection one frame earlier
    (the tracker's latency), pixels, over the run's log."""
    return float(np.max(np.linalg.norm(log["features_px"][1:] - log["points_px"][:-1], axis=2)))


def window_fidelity(every: int = 6) -> dict:
    """camera.window_image against camera.color_image along fig2's arm run, every `every`-th
    frame, each with the tracker's window around the logged features: how many pixels differ
    and how far the dots' centroids move (dark_blob_centroids in the window)."""
    with tempfile.TemporaryDirectory() as out:
        simulate("fig2", out)
        log = np.load(f"{out}/log.npz")
    station = MakeServoingStation(make_station_config(resolve(load_scenario("fig2"))))
    context = station.CreateDefaultContext()
    plant = station.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    counts = {"frames": 0, "pixels": 0, "differing_pixels": 0, "max_centroid_shift_px": 0.0}
    for q, features in zip(log["q"][::every], log["features_px"][::every]):
        plant.SetPositions(plant_context, q)
        window = window_around(features, GATE_PX + BlobParams().kernel_px)
        station.GetInputPort("camera.window").FixValue(context, np.array(window))
        whole = station.GetOutputPort("camera.color_image").Eval(context).data
        part = station.GetOutputPort("camera.window_image").Eval(context).data
        u0, v0 = station.GetOutputPort("camera.window_origin").Eval(context).astype(int)
        same = whole[v0:v0 + part.shape[0], u0:u0 + part.shape[1]] == part
        a = dark_blob_centroids(whole, window_px=window)
        b = dark_blob_centroids(part, window_px=window, origin_px=(u0, v0))
        shift = np.inf if a.shape != b.shape else float(np.max(np.abs(np.sort(a, 0) - np.sort(b, 0)), initial=0.0))
        counts["frames"] += 1
        counts["pixels"] += part.shape[0] * part.shape[1]
        counts["differing_pixels"] += int(np.sum(~same.all(axis=2)))
        counts["max_centroid_shift_px"] = max(counts["max_centroid_shift_px"], shift)
    return counts


def time_arm_checks(rows: list[dict], repeat: int) -> list[dict]:
    """The whole-arm check of each arm scenario's first plan (best of `repeat`): the planned
    path alone (check_arm_run told the plan is nominal) and as simulate runs it (check_arm_run:
    the real path too for robust plans with an error model, its model recomputed), with its
    share of the scenario's total wall time in `rows` (time_scenarios)."""
    out = []
    for row in (row for row in rows if row["mode"] == "arm" and not row["whole_frames"]):
        r = resolve(load_scenario(row["scenario"]))
        station = make_station_config(r)
        seed = np.array(r.spec.robot.q_seed, float) if r.spec.robot.q_seed else None
        teacher = ArmTeacher(station, r.points_W, seed)
        desired, initial = teacher.view(r.X_WC_desired, "desired"), teacher.view(r.X_WC_initial, "initial")
        problem = make_problem(r, desired.features_px, initial.features_px)
        plan = plan_trajectory(problem_from_dict(problem))
        real = real_path_model(plan, problem)
        planned_only = {**problem, "planner": {**problem.get("planner", {}), "uncertainty": "nominal"}}
        times = {"planned": [], "checked": []}
        for _ in range(repeat):
            t0 = time.perf_counter()
            check_arm_run(r, station, initial, plan, planned_only)
            t1 = time.perf_counter()
            check = check_arm_run(r, station, initial, plan, problem)
            times["planned"].append(t1 - t0)
            times["checked"].append(time.perf_counter() - t1)
        best = {key: min(value) for key, value in times.items()}
        out.append({"scenario": row["scenario"], "real_path_scales": 0 if real is None else len(real.scales),
                    "planned_path_s": best["planned"], "arm_check_s": best["checked"],
                    "share_of_run": best["checked"] / row["total_wall_time_s"], "ok": check.ok})
    return out


def time_pieces(frames: int = 60) -> dict:
    """Median per-frame costs of rendering (the whole image and the tracker's window only), dot
    extraction (whole image and window) and one differential-IK step (ms), at poses near fig2's
    desired one."""
    r = resolve(load_scenario("fig2"))
    config = make_station_config(r)
    arm_plant = make_arm_plant(config.arm.X_WBase())
    q = solve_camera_ik(arm_plant, r.X_WC_desired)
    station = MakeServoingStation(config)
    context = station.CreateDefaultContext()
    plant = station.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    full = station.GetOutputPort("camera.color_image")
    part = station.GetOutputPort("camera.window_image")
    plant.SetPositions(plant_context, q)
    X_WC = station.GetOutputPort("camera.X_WC").Eval(context)
    expected = project(r.K, X_WC.rotation().matrix(), X_WC.translation(), r.points_W)[0]
    window = window_around(expected, GATE_PX + BlobParams().kernel_px)
    station.GetInputPort("camera.window").FixValue(context, np.array(window))
    times = {key: [] for key in ("render", "render_window", "extract", "extract_window")}
    for port in (full, part):
        port.Eval(context)                                   # the first render starts the engine
    for k in range(frames):
        plant.SetPositions(plant_context, q + 1e-4 * np.sin(k) * np.ones(6))
        t0 = time.perf_counter()
        rgb = full.Eval(context).data
        t1 = time.perf_counter()
        part.Eval(context)
        t2 = time.perf_counter()
        dark_blob_centroids(rgb)
        t3 = time.perf_counter()
        dark_blob_centroids(rgb, window_px=window)
        t4 = time.perf_counter()
        for key, dt in zip(times, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            times[key].append(dt)
    command = CameraVelocityToJointCommand(arm_plant, CAMERA_FRAME, q)
    times["diff_ik"] = []
    for k in range(frames):
        t0 = time.perf_counter()
        command.joint_velocities(q, np.array([0.0, 0.1, 0.0, 0.05, 0.0, 0.02]))
        times["diff_ik"].append(time.perf_counter() - t0)
    pieces = {f"{key}_ms": 1e3 * float(np.median(value)) for key, value in times.items()}
    pieces["window_size"] = list(part.Eval(context).data.shape[1::-1])
    return pieces


def machine() -> dict:
    """Cores, load averages (1, 5, 15 min) and versions: what a timing needs beside it."""
    return {"cores": os.cpu_count(), "load_average": [round(v, 2) for v in os.getloadavg()],
            "python": platform.python_version(), "drake": metadata.version("drake"),
            "processor": platform.processor() or platform.machine()}


def describe(m: dict) -> str:
    load = ", ".join(f"{v:.2f}" for v in m["load_average"])
    return (f"{m['cores']} cores ({m['processor']}), load average {load} (1, 5, 15 min), "
            f"Drake {m['drake']}, Python {m['python']}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="runs per scenario (best is kept)")
    parser.add_argument("--json", help="also write the results to this JSON file")
    parser.add_argument("--whole-frames", action="store_true",
                        help="also run the arm scenarios rendering whole frames")
    args = parser.parse_args()
    start = machine()
    print(f"machine at the start: {describe(start)}")
    pieces = time_pieces()
    fidelity = window_fidelity()
    rows = time_scenarios(args.repeat)
    if args.whole_frames:
        rows += time_scenarios(args.repeat, whole_frames=True)
    checks = time_arm_checks(rows, max(args.repeat, 3))
    end = machine()
    print(f"machine at the end:   {describe(end)}")
    print()
    print("| scenario | mode | sim time (s) | frames | loop wall time (s) | ms per frame | "
          "real-time factor | total wall (s) | success | feature error (px) | final error (mm, deg) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(f"| {row['scenario']} | {row['mode']} | {row['sim_time_s']:.1f} | {row['frames']} | "
              f"{row['wall_time_s']:.2f} | {row['ms_per_frame']:.1f} | "
              f"{row['real_time_factor']:.1f}x | {row['total_wall_time_s']:.2f} | {row['success']} | "
              f"{row['feature_error_px']:.2f} | {1e3 * row['final_translation_error_m']:.3f}, "
              f"{row['final_rotation_error_deg']:.4f} |")
    print()
    print("| scenario | real path (scales) | planned path only (s) | arm check (s) | share of the run | passes |")
    print("|---|---|---|---|---|---|")
    for row in checks:
        print(f"| {row['scenario']} | {row['real_path_scales'] or 'no'} | {row['planned_path_s']:.3f} | "
              f"{row['arm_check_s']:.3f} | {100 * row['share_of_run']:.1f} % | {row['ok']} |")
    print()
    width, height = pieces["window_size"]
    print(f"per frame: render {pieces['render_ms']:.1f} ms at 640x480, "
          f"{pieces['render_window_ms']:.1f} ms of the {width}x{height} window; dot extraction "
          f"{pieces['extract_ms']:.1f} ms (whole image), {pieces['extract_window_ms']:.1f} ms "
          f"(tracker's window); one differential-IK step {pieces['diff_ik_ms']:.2f} ms")
    print(f"window against whole image along fig2's arm run ({fidelity['frames']} frames): "
          f"{fidelity['differing_pixels']} of {fidelity['pixels']} pixels differ, dot centroids "
          f"move by {fidelity['max_centroid_shift_px']:.3f} px at most")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine_start": start, "machine_end": end, "scenarios": rows,
                       "arm_checks": checks, "pieces": pieces, "window_fidelity": fidelity},
                      f, indent=2)


if __name__ == "__main__":
    main()
