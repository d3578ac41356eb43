"""Summary of a batch's result table: rates with confidence intervals, margins, timings, groups
and why runs failed, as a dictionary (summary.json), a markdown report (summary.md), a per-group
table (summary.csv) and the terminal summary. Pure functions of (config, rows); the statistics
are `vsplan.batch.stats`, the figures `vsplan.batch.plots`.

Rates are counts over all runs (an error or an uncertified plan counts as a failure of the
pipeline), with Wilson 95 % intervals; the success rate is also given over certified runs.
Failed runs are grouped by their structured fields (outcome, failure_kind, failure_index), never
by their reason text.
"""

from __future__ import annotations

import json
from pathlib import Path

from vsplan.batch.config import BatchConfig
from vsplan.batch.run import OUTCOMES
from vsplan.batch.stats import groups, quantiles, rate, varied_parameters
from vsplan.batch.table import write_table

#: Columns summarized by quantiles: (column, label, unit).
MARGIN_COLUMNS = [
    ("plan_min_image_margin_px", "planned image margin (certified plans)", "px"),
    ("plan_min_obstacle_clearance", "planned obstacle clearance (certified plans)", "plan units"),
    ("plan_min_path_obstacle_clearance", "obstacle clearance with the path deviation (certified plans)", "plan units"),
    ("min_image_margin_px", "closed-loop image margin", "px"),
    ("min_obstacle_clearance_m", "closed-loop obstacle clearance (camera center)", "m"),
    ("final_translation_error_m", "final translation error", "m"),
    ("final_rotation_error_deg", "final rotation error", "deg"),
    ("depth_ratio", "estimated / true depth (median over points)", ""),
    ("true_scale", "estimated / true scale of the scene", ""),
    ("image_widening_px", "mid-path widening of the image margin", "px"),
]
TIMING_COLUMNS = [
    ("plan_total_ms", "planning", "ms"),
    ("sim_wall_s", "closed loop (wall)", "s"),
    ("task_wall_s", "whole task on the worker", "s"),
]
#: Failure groups the terminal summary lists before "and N more".
SHOWN_FAILURE_GROUPS = 6
#: How a failure_kind reads, with its index where it has one.
_KIND_LABELS = {
    "visibility": "visibility of point {}", "depth": "depth of point {}", "obstacle": "obstacle {}",
    "workspace": "workspace half-space {}", "no_certificate": "no certificate (every check passed)",
    "obstacle_touched": "obstacle touched (camera center)", "arm_touched": "arm touched an obstacle",
    "features_lost": "feature(s) lost", "goal_missed": "goal not reached within tolerance",
    "killed": "worker process killed",
}


def rate_in_words(entry: dict | None, interval: bool = False) -> str:
    """A rate of vsplan.batch.stats.rate as "12.5 % (5/40)" (with its Wilson 95 % interval when
    asked); "none (0/0)" when no run counts, e.g. success of certified runs when none is certified."""
    if not entry:
        return "-"
    if not entry["n"]:
        return "none (0/0)"
    text = f"{100 * entry['rate']:.1f} % ({entry['count']}/{entry['n']}"
    if interval:
        lo, hi = entry["ci95"]
        text += f"; 95 % CI {100 * lo:.1f}-{100 * hi:.1f} %"
    return text + ")"


def plural(count: int, word: str) -> str:
    """'1 run', '2 runs', '0 runs'."""
    return f"{count} {word}{'' if count == 1 else 's'}"


def failure_label(outcome: str, kind: str | None, index: int | None) -> str:
    """A failure group's name: 'not_certified: obstacle 0', 'failed: feature(s) lost', ..."""
    label = _KIND_LABELS.get(kind or "", kind or "unknown")
    if "{}" in label:
        label = label.format(index) if index is not None else label.replace(" {}", "")
    elif index is not None:
        label += f" {index}"
    return f"{outcome}: {label}"


def failure_groups(rows: list[dict]) -> list[dict]:
    """The runs that neither succeeded nor were certified, grouped by (outcome, failure_kind,
    failure_index), largest group first: label, runs, and the first run's id and reason."""
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        if r["outcome"] not in ("success", "certified"):
            key = (r["outcome"], r.get("failure_kind"), r.get("failure_index"))
            cells.setdefault(key, []).append(r)
    out = [{"outcome": o, "kind": k, "index": i, "label": failure_label(o, k, i), "runs": len(cell),
            "example_run": cell[0]["run_id"], "example_reason": cell[0].get("reason") or ""}
           for (o, k, i), cell in cells.items()]
    return sorted(out, key=lambda g: (-g["runs"], g["label"]))


def summarize(config: BatchConfig, rows: list[dict], damaged_lines: list[int] | None = None) -> dict:
    """The summary dictionary of a table (see the module docstring); `damaged_lines`: the
    line numbers of results.csv that were skipped as damaged (ResultTable.damaged_lines)."""
    certified = [r for r in rows if r.get("certified")]
    ambiguous = [r for r in rows if r.get("ambiguous_pose")]
    summary = {
        "name": config.name, "config_hash": config.config_hash(), "runs": config.runs,
        "rows": len(rows), "closed_loop": config.closed_loop, "mode": config.mode,
        "outcomes": {o: sum(r["outcome"] == o for r in rows) for o in OUTCOMES},
        "certified": rate(rows, "certified"),
        "success": rate(rows, "success") if config.closed_loop else None,
        "success_given_certified": rate(certified, "success") if config.closed_loop else None,
        "scale_covered": (rate(metric, "scale_covered") if (metric := [r for r in rows if r.get("scale_covered")
                                                                       is not None]) else None),
        "ambiguous_pose": {"count": len(ambiguous),
                           "success": sum(bool(r.get("success")) for r in ambiguous)},
        "margins": {c: quantiles(r.get(c) for r in (certified if c.startswith("plan_") else rows))
                    for c, _, _ in MARGIN_COLUMNS},
        "timings": {c: quantiles(r.get(c) for r in rows) for c, _, _ in TIMING_COLUMNS},
        "failures": failure_groups(rows),
        "varied": varied_parameters(config),
        "groups": groups(config, rows),
        "damaged_lines": list(damaged_lines or []),
    }
    return summary


def markdown(summary: dict) -> str:
    """The summary as a markdown report."""
    s = summary
    lines = [f"# Batch `{s['name']}`", "",
             f"{s['rows']} of {s['runs']} runs, mode {s['mode']}, closed loop {'on' if s['closed_loop'] else 'off'}, "
             f"config hash `{s['config_hash']}`.", "",
             "| | |", "|---|---|",
             f"| certified | {rate_in_words(s['certified'], True)} |"]
    if s["closed_loop"]:
        lines += [f"| success | {rate_in_words(s['success'], True)} |",
                  f"| success of certified runs | {rate_in_words(s['success_given_certified'], True)} |"]
    lines += [f"| outcomes | {', '.join(f'{k} {v}' for k, v in s['outcomes'].items() if v)} |",
              f"| ambiguous pose warned | {s['ambiguous_pose']['count']} runs, "
              f"{s['ambiguous_pose']['success']} of them succeeded |",
              f"| true scale inside the estimate's scale range (metric plans) | {rate_in_words(s.get('scale_covered'), True)} |", ""]
    lines += ["| quantity | n | min | 5 % | median | 95 % | max |", "|---|---|---|---|---|---|---|"]
    for column, label, unit in MARGIN_COLUMNS + TIMING_COLUMNS:
        q = s["margins"].get(column) or s["timings"].get(column)
        if q:
            lines.append(f"| {label}{f' ({unit})' if unit else ''} | {q['n']} | " +
                         " | ".join(f"{q[k]:.4g}" for k in ("min", "p05", "median", "p95", "max")) + " |")
    if s["groups"]:
        keys = [k for k in s["groups"][0] if k not in ("success_ci95",)]
        lines += ["", "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
        for g in s["groups"]:
            lines.append("| " + " | ".join(_cell(g[k]) for k in keys) + " |")
    if s["failures"]:
        lines += ["", "| why runs failed | runs | for example |", "|---|---|---|"]
        lines += [f"| {g['label']} | {g['runs']} | run {g['example_run']}: "
                  f"{g['example_reason'][:160].replace('|', '/')} |" for g in s["failures"]]
    if s["damaged_lines"]:
        lines += ["", damaged_note(s["damaged_lines"])]
    return "\n".join(lines) + "\n"


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    return "-" if value is None else str(value)


def damaged_note(lines: list[int]) -> str:
    """One sentence on the damaged lines of results.csv that were skipped."""
    shown = ", ".join(map(str, lines[:10])) + (f" and {len(lines) - 10} more" if len(lines) > 10 else "")
    return (f"results.csv: skipped {plural(len(lines), 'damaged line')} ({shown}); "
            "their runs count as missing and are run when the batch resumes")


def write_report(config: BatchConfig, rows: list[dict], out: Path,
                 damaged_lines: list[int] | None = None) -> dict:
    """Writes summary.json, summary.md and summary.csv; returns the summary."""
    summary = summarize(config, rows, damaged_lines)
    out = Path(out)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "summary.md").write_text(markdown(summary))
    varied = summary["varied"]
    columns = [(p, float) for p in varied] + [("n", int), ("certified_rate", float)]
    if config.closed_loop:
        columns.append(("success_rate", float))
    columns.append(("errors", int))
    total = {"n": len(rows), "certified_rate": summary["certified"]["rate"], "errors": summary["outcomes"]["error"],
             **({"success_rate": summary["success"]["rate"]} if config.closed_loop else {})}
    write_table(out / "summary.csv", columns, summary["groups"] + [total])
    return summary


def format_summary(summary: dict, out_dir: str | Path, ran: int, wall_s: float, workers: int) -> str:
    """A few human-readable lines about a batch, for the command line: every failure group
    up to SHOWN_FAILURE_GROUPS, then how many more there are."""
    where = plural(workers, "Dask worker") if workers else "this process"
    lines = [f"batch        {summary['name']}: {summary['rows']} of {plural(summary['runs'], 'run')} "
             f"({plural(ran, 'run')} now in {wall_s:.1f} s on {where}), mode {summary['mode']}",
             f"certified    {rate_in_words(summary['certified'])}"]
    if summary["closed_loop"]:
        lines.append(f"success      {rate_in_words(summary['success'])}; of certified runs "
                     f"{rate_in_words(summary['success_given_certified'])}")
    lines.append("outcomes     " + ", ".join(f"{k} {v}" for k, v in summary["outcomes"].items() if v))
    failures = summary["failures"]
    for group in failures[:SHOWN_FAILURE_GROUPS]:
        lines.append(f"  {plural(group['runs'], 'run'):>9}  {group['label']}")
    if len(failures) > SHOWN_FAILURE_GROUPS:
        rest = failures[SHOWN_FAILURE_GROUPS:]
        lines.append(f"  and {plural(len(rest), 'more group')} of "
                     f"{plural(sum(g['runs'] for g in rest), 'run')} (summary.md)")
    if summary["damaged_lines"]:
        lines.append(damaged_note(summary["damaged_lines"]))
    lines.append(f"wrote        {Path(out_dir)}/results.csv, summary.md, summary.csv, rates.png, "
                 "distributions.png")
    return "\n".join(lines)
