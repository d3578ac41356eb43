"""Benchmark of the batch engine: parallel efficiency and per-task overhead of Dask.

    python scripts/benchmark_batch.py [--repeat 3] [--runs 100] [--noop 1000] [--json docs/benchmark_batch.json]

1. The planning batch (vsplan/data/batch/fig2_planning.yaml: Fig. 2 scene, 1 px noise, K_hat of
   eq. 38, planning only, about 0.1 s per run) in this process without Dask, on a 1-worker and on
   a 2-worker LocalCluster (warm: the workers have imported vsplan and run one plan first).
   Parallel efficiency = T(1 worker) / (2 T(2 workers)).
2. Engine overhead per task: the same clusters on `--noop` tasks that do nothing but build a row
   (wall time per task), and on the planning batch (wall time minus the time spent in the tasks,
   per task, on 1 worker).
Each measurement waits for an idle machine (at most 15 % busy over 2 s), is repeated, and the
median is reported with the CPU share other processes took meanwhile. Output: a markdown table
and a JSON file.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path


def machine_jiffies() -> tuple[int, int]:
    """(busy, total) CPU jiffies of the whole machine since boot (/proc/stat)."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    idle = fields[3] + fields[4]
    return sum(fields) - idle, sum(fields)


def own_jiffies() -> int:
    """CPU jiffies used by this process and its descendants (the LocalCluster's processes)."""
    parents, used = {}, {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        pid = int(stat.parent.name)
        rest = text[text.rfind(")") + 2:].split()
        parents[pid], used[pid] = int(rest[1]), int(rest[11]) + int(rest[12])
    mine, frontier = {os.getpid()}, [os.getpid()]
    while frontier:
        pid = frontier.pop()
        children = [c for c, p in parents.items() if p == pid and c not in mine]
        mine.update(children)
        frontier.extend(children)
    return sum(used.get(pid, 0) for pid in mine)


def wait_for_idle(threshold: float = 0.15, window_s: float = 2.0, max_wait_s: float = 900.0) -> float:
    """Waits until the machine is at most `threshold` busy over `window_s`; returns the wait."""
    start = time.perf_counter()
    while time.perf_counter() - start < max_wait_s:
        b0, t0 = machine_jiffies()
        time.sleep(window_s)
        b1, t1 = machine_jiffies()
        if (b1 - b0) / max(t1 - t0, 1) <= threshold:
            break
    return time.perf_counter() - start


def measured(fn):
    """(wall s, result, foreign load): waits for an idle machine, runs fn, and measures the CPU
    share taken by other processes meanwhile (0 = undisturbed, 1 = one whole core's worth... of
    all cores)."""
    wait_for_idle()
    b0, t0 = machine_jiffies()
    o0 = own_jiffies()
    start = time.perf_counter()
    result = fn()
    wall = time.perf_counter() - start
    b1, t1 = machine_jiffies()
    foreign = max(0, (b1 - b0) - (own_jiffies() - o0)) / max(t1 - t0, 1)
    return wall, result, foreign


def noop_row(config, index, runs_dir=None) -> dict:
    """A run that does no work: the engine's cost alone."""
    return {"outcome": "certified", "certified": True}


def timed_batch(config, client, run_fn=None) -> tuple[float, list[dict]]:
    from vsplan.batch import run_batch

    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        result = run_batch(config, out, client=client, workers=0 if client is None else None,
                           progress=False, run_fn=run_fn, report=False)
        return time.perf_counter() - start, result.rows


def warm_up(client) -> None:
    """Import vsplan on every worker and plan once (Drake, OpenCV, Clarabel loaded)."""
    from vsplan.batch import load_config
    from vsplan.batch.run import execute

    config = load_config("fig2_planning")
    client.run(lambda: execute(config, 10_000))


def main() -> None:
    import sys

    import cloudpickle

    from vsplan.batch import dask_client, load_config, with_runs

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--noop", type=int, default=1000)
    parser.add_argument("--json", default="docs/benchmark_batch.json")
    args = parser.parse_args()
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    config = with_runs(load_config("fig2_planning"), args.runs)
    noop = with_runs(config, args.noop)
    results: dict = {"runs": args.runs, "noop_tasks": args.noop, "repeat": args.repeat,
                     "machine": f"{os.cpu_count()} cores, {platform.python_version()}",
                     }
    warm_up_local = timed_batch(with_runs(config, 1), None)  # imports in this process
    del warm_up_local
    serial = [measured(lambda: timed_batch(config, None)[1]) for _ in range(args.repeat)]
    results["serial_s"] = statistics.median(t for t, _, _ in serial)
    results["serial_task_s"] = statistics.median(sum(r["task_wall_s"] for r in rows) for _, rows, _ in serial)
    results["serial_foreign_load"] = [f for _, _, f in serial]
    for workers in (1, 2):
        start = time.perf_counter()
        with dask_client(workers=workers) as client:
            results[f"cluster_start_{workers}_s"] = time.perf_counter() - start
            t0 = time.perf_counter()
            warm_up(client)
            results[f"warm_up_{workers}_s"] = time.perf_counter() - t0
            runs = [measured(lambda: timed_batch(config, client)[1]) for _ in range(args.repeat)]
            noops = [measured(lambda: timed_batch(noop, client, noop_row)[1]) for _ in range(args.repeat)]
        results[f"dask_{workers}_s"] = statistics.median(t for t, _, _ in runs)
        results[f"dask_{workers}_task_s"] = statistics.median(sum(r["task_wall_s"] for r in rows)
                                                              for _, rows, _ in runs)
        results[f"noop_{workers}_s"] = statistics.median(t for t, _, _ in noops)
        results[f"dask_{workers}_all_s"] = [t for t, _, _ in runs]
        results[f"dask_{workers}_foreign_load"] = [f for _, _, f in runs]
    results["efficiency"] = results["dask_1_s"] / (2 * results["dask_2_s"])
    results["speedup_vs_serial"] = results["serial_s"] / results["dask_2_s"]
    results["overhead_1_ms_per_task"] = 1e3 * (results["dask_1_s"] - results["dask_1_task_s"]) / args.runs
    results["serial_overhead_ms_per_task"] = 1e3 * (results["serial_s"] - results["serial_task_s"]) / args.runs
    for w in (1, 2):
        results[f"noop_{w}_ms_per_task"] = 1e3 * results[f"noop_{w}_s"] / args.noop
    Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    print(report(results))


def report(r: dict) -> str:
    return "\n".join([
        f"| setting | wall time (s), {r['runs']} planning runs | time in the tasks (s) |",
        "|---|---|---|",
        f"| this process, no Dask | {r['serial_s']:.2f} | {r['serial_task_s']:.2f} |",
        f"| LocalCluster, 1 worker | {r['dask_1_s']:.2f} | {r['dask_1_task_s']:.2f} |",
        f"| LocalCluster, 2 workers | {r['dask_2_s']:.2f} | {r['dask_2_task_s']:.2f} |",
        "",
        f"parallel efficiency T1 / (2 T2) = {100 * r['efficiency']:.1f} %; speed-up against no Dask "
        f"{r['speedup_vs_serial']:.2f}x",
        f"engine overhead per task: {r['overhead_1_ms_per_task']:.2f} ms (1 worker, planning batch, wall "
        f"minus task time); no-op tasks: {r['noop_1_ms_per_task']:.2f} ms per task on 1 worker, "
        f"{r['noop_2_ms_per_task']:.2f} ms on 2 ({r['noop_tasks']} tasks)",
        f"cluster start: {r['cluster_start_1_s']:.2f} s (1 worker), {r['cluster_start_2_s']:.2f} s "
        f"(2 workers); first plan on fresh workers (imports): {r['warm_up_2_s']:.2f} s",
        "CPU share of other processes during the runs (0-1 of the machine): serial "
        f"{_fmt(r['serial_foreign_load'])}, 1 worker {_fmt(r['dask_1_foreign_load'])}, 2 workers "
        f"{_fmt(r['dask_2_foreign_load'])}",
    ])


def _fmt(values: list[float]) -> str:
    return "[" + ", ".join(f"{v:.2f}" for v in values) + "]"


if __name__ == "__main__":
    main()
