"""Batch configuration files (format 1): schema, validation with one-line errors, hash.

A batch config says which scenario every run starts from (`base`, a scenario of
docs/simulation.md), how many runs to make from which seed, what to sample per run (`sample`:
noise level, calibration error of K_hat, initial pose, object points, obstacles) and whether to
close the loop. The full schema is in docs/batch.md. Loading resolves `base` into an inline
mapping, so a normalized config is self-contained: it can be sent to remote workers and hashed.
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from vsplan.errors import VsplanError
from vsplan.fileformat import (
    MAX_MAGNITUDE, boolean, check_format, check_keys, choice, integer, mapping, number,
    read_mapping, shipped_files, string,
)

FORMAT = 1
#: Bumped whenever the sampling of runs changes, so old result folders are not resumed.
GENERATOR_VERSION = 1
MODES = ("free", "arm")
#: Sampled parameters, in a fixed order: parameter j draws from the stream spawn_key=(index, j).
#: Append only (reordering would change every run).
PARAMETERS = ("noise_px", "calibration_error", "focal_error", "principal_error_px",
              "initial_position_m", "initial_rotation_deg", "points_m", "obstacle_position_m",
              "obstacle_radius_m")
#: Parameters left unset (None) keep the base scenario's value.
_KEEP_BASE = ("noise_px", "calibration_error", "obstacle_radius_m")
_NON_NEGATIVE = ("noise_px", "focal_error", "principal_error_px", "initial_position_m",
                 "initial_rotation_deg", "points_m", "obstacle_position_m")
_DISTRIBUTIONS = ("uniform", "choice", "levels")
_TOP_KEYS = {"format", "name", "description", "base", "overrides", "runs", "seed", "closed_loop",
             "mode", "keep_runs", "sample"}
#: Most runs a batch may ask for (every run is a row of the table and a task in the client).
MAX_RUNS = 1_000_000
#: Keys that do not change any run's result: left out of the hash (a batch can be extended).
_NOT_HASHED = ("name", "description", "runs", "keep_runs")


@dataclass(frozen=True)
class BatchConfig:
    """A validated batch configuration (see docs/batch.md).

    Attributes:
        name: used in summaries and plot titles.
        description: free text.
        base: the scenario every run starts from, as an inline scenario mapping (format 1).
        base_name: where `base` came from (shipped name or path), for information.
        overrides: mapping deep-merged into `base` before sampling.
        runs: number of runs N; run i uses index i in [0, N).
        seed: root seed; run i draws from numpy SeedSequence(seed, spawn_key=(i, j)).
        closed_loop: also run the closed loop (vsplan.sim.simulation) for certified plans.
        mode: "free" (analytic camera, default) or "arm" (rendered images); replaces robot.mode.
        keep_runs: keep each closed-loop run's folder (summary.json, log.npz, ...) in DIR/runs.
        sample: parameter name -> distribution (a number, {uniform: [lo, hi]}, {choice: [...]},
            {levels: [...]}) or None for the base's value.
    """

    name: str
    description: str
    base: dict
    base_name: str
    overrides: dict
    runs: int
    seed: int
    closed_loop: bool
    mode: str
    keep_runs: bool
    sample: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The normalized config as plain data (JSON/YAML-safe)."""
        return copy.deepcopy(asdict(self))

    def config_hash(self) -> str:
        """SHA-256 (hex, 16 digits) of everything that determines the runs' results."""
        data = {k: v for k, v in self.to_dict().items() if k not in _NOT_HASHED}
        data["generator_version"] = GENERATOR_VERSION
        text = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def merged_base(self) -> dict:
        """`base` with `overrides` deep-merged in and robot.mode set to `mode`."""
        scenario = deep_merge(self.base, self.overrides)
        scenario.setdefault("robot", {})
        scenario["robot"] = {**(scenario["robot"] or {}), "mode": self.mode}
        return scenario


def deep_merge(base: dict, overrides: dict) -> dict:
    """A copy of `base` with `overrides` merged in (mappings recursively, other values replaced)."""
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def shipped_configs() -> dict[str, str]:
    """Name -> path of the batch configs shipped in vsplan/data/batch."""
    return shipped_files("data/batch")


def load_config(path: str | Path) -> BatchConfig:
    """Reads and validates a batch config file; a bare name loads a shipped config.

    Raises:
        VsplanError: one line naming the offending key.
    """
    path = Path(path)
    if not path.exists() and path.suffix == "":
        shipped = shipped_configs()
        if path.name not in shipped:
            raise VsplanError(f"no batch config file or shipped config named '{path}' (shipped: "
                              f"{', '.join(shipped)})")
        path = Path(shipped[path.name])
    return config_from_dict(read_mapping(path, "batch config"), name=path.stem, base_dir=path.parent)


def config_from_dict(data: Any, name: str = "batch", base_dir: str | Path = ".") -> BatchConfig:
    """Validates a batch config mapping (as read from YAML).

    Args:
        data: the mapping.
        name: default name.
        base_dir: folder that a relative `base` path is taken from.

    Raises:
        VsplanError: one line naming the offending key (unknown, missing or wrong shape).
    """
    if not isinstance(data, dict):
        raise VsplanError("a batch config must be a mapping of keys (format, base, runs, sample, ...)")
    check_keys(data, "", _TOP_KEYS)
    check_format(data, FORMAT, "batch config")
    base, base_name = _base(data.get("base", "fig2_free"), Path(base_dir))
    config = BatchConfig(
        name=string(data.get("name", name), "name"),
        description=string(data.get("description", ""), "description"),
        base=base, base_name=base_name,
        overrides=copy.deepcopy(mapping(data.get("overrides", {}), "overrides")),
        runs=integer(data.get("runs", 20), "runs", 1, MAX_RUNS),
        seed=integer(data.get("seed", 0), "seed", 0, 2 ** 63 - 1),
        closed_loop=boolean(data.get("closed_loop", True), "closed_loop"),
        mode=choice(data.get("mode", "free"), "mode", MODES),
        keep_runs=boolean(data.get("keep_runs", False), "keep_runs"),
        sample=_sample(data.get("sample", {})),
    )
    _check_scenario(config)
    return config


def _base(value: Any, base_dir: Path) -> tuple[dict, str]:
    if isinstance(value, dict):
        return copy.deepcopy(value), "inline"
    if not isinstance(value, str) or not value:
        raise VsplanError("'base' must be a scenario name, a scenario file path or a scenario mapping")
    from vsplan.sim.scenario import shipped_scenarios

    path = Path(value) if Path(value).is_absolute() else base_dir / value
    if not path.exists() and Path(value).suffix == "":
        if value not in shipped_scenarios():
            raise VsplanError(f"'base': no scenario file or shipped scenario named '{value}' "
                              f"(shipped: {', '.join(shipped_scenarios())})")
        path = Path(shipped_scenarios()[value])
    try:
        data = read_mapping(path, "scenario")
    except VsplanError as error:
        raise VsplanError(f"'base': {error}") from None
    data.setdefault("name", path.stem)
    return data, value


def _check_scenario(config: BatchConfig) -> None:
    """The merged base scenario must itself be valid (named errors come from the scenario schema)."""
    from vsplan.sim.scenario import scenario_from_dict

    try:
        scenario_from_dict(config.merged_base(), name=config.base.get("name", "scenario"))
    except VsplanError as error:
        raise VsplanError(f"base scenario: {error}") from None
    if config.mode == "arm" and config.sample.get("points_m"):
        raise VsplanError("'sample.points_m' needs mode free (arm runs render the base's dice and discs)")


def _sample(value: Any) -> dict:
    value = mapping(value, "sample")
    check_keys(value, "sample", PARAMETERS)
    out = {}
    for key in PARAMETERS:
        default = None if key in _KEEP_BASE else 0.0
        spec = value.get(key, default)
        out[key] = None if spec is None else _distribution(spec, f"sample.{key}", key in _NON_NEGATIVE)
    return out


def _distribution(spec: Any, key: str, non_negative: bool) -> float | dict:
    """A number, or {uniform: [lo, hi]}, {choice: [v, ...]} or {levels: [v, ...]}."""
    if isinstance(spec, dict):
        if len(spec) != 1 or next(iter(spec)) not in _DISTRIBUTIONS:
            raise VsplanError(f"'{key}' must be a number or one of {{uniform: [lo, hi]}}, "
                              "{choice: [values]}, {levels: [values]}")
        kind, values = next(iter(spec.items()))
        if not isinstance(values, list) or not values:
            raise VsplanError(f"'{key}.{kind}' must be a non-empty list of numbers")
        low = 0.0 if non_negative else -MAX_MAGNITUDE
        values = [number(v, f"{key}.{kind}[{i}]", low) for i, v in enumerate(values)]
        if kind == "uniform" and (len(values) != 2 or values[0] > values[1]):
            raise VsplanError(f"'{key}.uniform' must be [lo, hi] with lo <= hi")
        return {kind: values}
    return number(spec, key, 0.0 if non_negative else -MAX_MAGNITUDE)
