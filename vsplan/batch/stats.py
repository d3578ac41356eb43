"""Statistics of a batch's result rows, shared by the report and the plots: binomial rates with
Wilson 95 % intervals, quantiles, and the groups that the varied parameters define.

Varied parameters (`sample` entries that are distributions) define the groups: `levels` and
`choice` by value, `uniform` by `BINS` equal-width bins (a run's group is its bin center).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from scipy.stats import binomtest

from vsplan.batch.config import PARAMETERS, BatchConfig

#: Number of equal-width bins of a `uniform` parameter.
BINS = 5


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of the binomial proportion k / n (NaN, NaN when n = 0)."""
    if n == 0:
        return (float("nan"), float("nan"))
    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


def rate(rows: list[dict], key: str) -> dict:
    """count, n, rate and Wilson 95 % interval (`ci95`) of the rows whose `key` is true."""
    k, n = sum(bool(r.get(key)) for r in rows), len(rows)
    return {"count": k, "n": n, "rate": k / n if n else float("nan"), "ci95": list(wilson(k, n))}


def quantiles(values: Iterable) -> dict | None:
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


def rows_in_group(config: BatchConfig, rows: list[dict], parameter: str | None,
                  value: float | None) -> list[dict]:
    """The rows whose group of `parameter` is `value` (all rows when parameter is None)."""
    if parameter is None:
        return list(rows)
    return [r for r in rows if group_value(config, parameter, r.get(parameter)) == value]


def group_values(config: BatchConfig, rows: list[dict], parameter: str) -> list[float]:
    """The sorted groups of `parameter` that occur in the rows."""
    return sorted({group_value(config, parameter, r.get(parameter)) for r in rows} - {None})


def groups(config: BatchConfig, rows: list[dict]) -> list[dict]:
    """One entry per combination of the varied parameters' groups: the group values, n, the
    certified rate, the success rate and its interval (closed loop) and the number of errors."""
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
            success = rate(cell, "success")
            entry["success_rate"], entry["success_ci95"] = success["rate"], success["ci95"]
        entry["errors"] = sum(r["outcome"] == "error" for r in cell)
        out.append(entry)
    return out
