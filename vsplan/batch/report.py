"""Summary of a batch's result table: rates with confidence intervals, margins, timings, groups,
as a dictionary (summary.json), a markdown report (summary.md), a per-group table (summary.csv)
and matplotlib figures (rates.png, distributions.png). Pure functions of (config, rows).

Rates are counts over all runs (an error or an uncertified plan counts as a failure of the
pipeline), with Wilson 95 % intervals; the success rate is also given over certified runs.
Varied parameters (`sample` entries that are distributions) define the groups: `levels` and
`choice` by value, `uniform` by five equal-width bins.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from vsplan.batch.config import PARAMETERS, BatchConfig
from vsplan.batch.run import OUTCOMES
from vsplan.batch.table import write_table

#: Columns summarized by quantiles: (column, label, unit).
MARGIN_COLUMNS = [
    ("plan_min_image_margin_px", "planned image margin (certified plans)", "px"),
    ("plan_min_obstacle_clearance", "planned obstacle clearance (certified plans)", "plan units"),
    ("min_image_margin_px", "closed-loop image margin", "px"),
    ("min_obstacle_clearance_m", "closed-loop obstacle clearance (camera center)", "m"),
    ("final_translation_error_m", "final translation error", "m"),
    ("final_rotation_error_deg", "final rotation error", "deg"),
    ("depth_ratio", "estimated / true depth (median over points)", ""),
]
TIMING_COLUMNS = [
    ("plan_total_ms", "planning", "ms"),
    ("sim_wall_s", "closed loop (wall)", "s"),
    ("task_wall_s", "whole task on the worker", "s"),
]
BINS = 5


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (95 % by default)."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    center = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, center - half), min(1.0, center + half))


def rate(rows: list[dict], key: str) -> dict:
    """count, n, rate and Wilson 95 % interval of rows whose `key` is true."""
    k, n = sum(bool(r.get(key)) for r in rows), len(rows)
    return {"count": k, "n": n, "rate": k / n if n else float("nan"), "ci95": list(wilson(k, n))}


def quantiles(values) -> dict | None:
    """n, min, 5 %, median, 95 %, max of the finite values (None if there are none)."""
    v = np.array([x for x in values if x is not None], float)
    v = v[np.isfinite(v)]
    if not len(v):
        return None
    q = np.percentile(v, [5, 50, 95])
    return {"n": len(v), "min": float(v.min()), "p05": float(q[0]), "median": float(q[1]),
            "p95": float(q[2]), "max": float(v.max())}


def varied_parameters(config: BatchConfig) -> list[str]:
    """The sampled parameters that vary between runs (a distribution, not a constant)."""
    return [p for p in PARAMETERS if isinstance(config.sample.get(p), dict)]


def group_value(config: BatchConfig, parameter: str, value: float | None) -> float | None:
    """The group a run's value falls in: itself (levels, choice), or its bin center (uniform)."""
    spec = config.sample[parameter]
    if value is None or "uniform" not in spec:
        return value
    lo, hi = spec["uniform"]
    if hi <= lo:
        return lo
    k = min(BINS - 1, int((value - lo) / (hi - lo) * BINS))
    return lo + (k + 0.5) * (hi - lo) / BINS


def reason_category(row: dict) -> str:
    """The reason of a failed run with its numbers replaced by '#' (for counting)."""
    if row["outcome"] == "failed":
        reason = row.get("reason") or ""
        parts = [p for p, hit in (("feature(s) lost", bool(row.get("features_lost"))),
                                  ("obstacle touched", "obstacle touched" in reason)) if hit]
        return "closed loop: " + ("; ".join(parts) or "goal not reached within tolerance")
    text = re.sub(r"-?\d+(\.\d+)?(e-?\d+)?", "#", row.get("reason") or "")
    return f"{row['outcome']}: {text[:140]}"


def summarize(config: BatchConfig, rows: list[dict]) -> dict:
    """The summary dictionary of a table (see the module docstring)."""
    failing = [r for r in rows if r["outcome"] not in ("success", "certified")]
    reasons: dict[str, int] = {}
    for r in failing:
        reasons[reason_category(r)] = reasons.get(reason_category(r), 0) + 1
    certified = [r for r in rows if r.get("certified")]
    ambiguous = [r for r in rows if r.get("ambiguous_pose")]
    summary = {
        "name": config.name, "config_hash": config.config_hash(), "runs": config.runs,
        "rows": len(rows), "closed_loop": config.closed_loop, "mode": config.mode,
        "outcomes": {o: sum(r["outcome"] == o for r in rows) for o in OUTCOMES},
        "certified": rate(rows, "certified"),
        "success": rate(rows, "success") if config.closed_loop else None,
        "success_given_certified": rate(certified, "success") if config.closed_loop else None,
        "ambiguous_pose": {"count": len(ambiguous),
                           "success": sum(bool(r.get("success")) for r in ambiguous)},
        "margins": {c: quantiles(r.get(c) for r in (certified if c.startswith("plan_") else rows))
                    for c, _, _ in MARGIN_COLUMNS},
        "timings": {c: quantiles(r.get(c) for r in rows) for c, _, _ in TIMING_COLUMNS},
        "reasons": dict(sorted(reasons.items(), key=lambda kv: -kv[1])),
        "varied": varied_parameters(config),
        "groups": groups(config, rows),
    }
    return summary


def groups(config: BatchConfig, rows: list[dict]) -> list[dict]:
    """One entry per combination of the varied parameters' groups: n and rates."""
    varied = varied_parameters(config)
    if not varied:
        return []
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        key = tuple(group_value(config, p, r.get(p)) for p in varied)
        cells.setdefault(key, []).append(r)
    out = []
    for key in sorted(cells, key=lambda k: tuple(float("inf") if v is None else v for v in k)):
        cell = cells[key]
        entry = {p: v for p, v in zip(varied, key)}
        entry.update(n=len(cell), certified_rate=rate(cell, "certified")["rate"])
        if config.closed_loop:
            entry["success_rate"] = rate(cell, "success")["rate"]
            entry["success_ci95"] = rate(cell, "success")["ci95"]
        entry["errors"] = sum(r["outcome"] == "error" for r in cell)
        out.append(entry)
    return out


def markdown(summary: dict) -> str:
    """The summary as a markdown report."""
    def pct(entry: dict | None) -> str:
        if not entry:
            return "-"
        lo, hi = entry["ci95"]
        return f"{100 * entry['rate']:.1f} % ({entry['count']}/{entry['n']}; 95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)"

    s = summary
    lines = [f"# Batch `{s['name']}`", "",
             f"{s['rows']} of {s['runs']} runs, mode {s['mode']}, closed loop {'on' if s['closed_loop'] else 'off'}, "
             f"config hash `{s['config_hash']}`.", "",
             "| | |", "|---|---|",
             f"| certified | {pct(s['certified'])} |"]
    if s["closed_loop"]:
        lines += [f"| success | {pct(s['success'])} |",
                  f"| success of certified runs | {pct(s['success_given_certified'])} |"]
    lines += [f"| outcomes | {', '.join(f'{k} {v}' for k, v in s['outcomes'].items() if v)} |",
              f"| ambiguous pose warned | {s['ambiguous_pose']['count']} runs, "
              f"{s['ambiguous_pose']['success']} of them succeeded |", ""]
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
    if s["reasons"]:
        lines += ["", "| why runs failed | runs |", "|---|---|"]
        lines += [f"| {k.replace('|', '/')} | {v} |" for k, v in s["reasons"].items()]
    return "\n".join(lines) + "\n"


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    return "-" if value is None else str(value)


def write_report(config: BatchConfig, rows: list[dict], out: Path) -> dict:
    """Writes summary.json, summary.md, summary.csv, rates.png, distributions.png; returns the summary."""
    summary = summarize(config, rows)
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
    if rows:
        from vsplan.batch.plots import plot_distributions, plot_rates

        plot_rates(config, summary, rows).savefig(out / "rates.png", dpi=110)
        plot_distributions(config, rows).savefig(out / "distributions.png", dpi=110)
    return summary


def format_summary(summary: dict, out_dir: str | Path, ran: int, wall_s: float, workers: int) -> str:
    """A few human-readable lines about a batch, for the command line."""
    def pct(entry: dict | None) -> str:
        return "-" if not entry else f"{100 * entry['rate']:.1f} % ({entry['count']}/{entry['n']})"

    where = f"{workers} Dask worker(s)" if workers else "this process"
    lines = [f"batch        {summary['name']}: {summary['rows']} of {summary['runs']} runs "
             f"({ran} run now in {wall_s:.1f} s on {where}), mode {summary['mode']}",
             f"certified    {pct(summary['certified'])}"]
    if summary["closed_loop"]:
        lines.append(f"success      {pct(summary['success'])}; of certified runs "
                     f"{pct(summary['success_given_certified'])}")
    lines.append("outcomes     " + ", ".join(f"{k} {v}" for k, v in summary["outcomes"].items() if v))
    for reason, count in list(summary["reasons"].items())[:3]:
        lines.append(f"  {count:>5}x  {reason}")
    lines.append(f"wrote        {Path(out_dir)}/results.csv, summary.md, summary.csv, rates.png, "
                 "distributions.png")
    return "\n".join(lines)
