"""Reading a run directory back into a :class:`SimulationResult` (for plots, reports, exports).

A run directory holds ``metrics.json``, ``scenario.toml`` and ``timeseries.npz`` (format in
:mod:`avtflock.results`). Anything missing or of another format version raises
:class:`RunDirectoryError` with one line saying what is wrong.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

from avtflock.config import (
    ScenarioError,
    ScenarioWarning,
    build_scenario,
    parse_toml,
    read_text_file,
    validate_config,
)
from avtflock.results import RunDirectoryError, SimulationResult, load_series


def _number(metrics: dict, key: str, where: str, kind: type, default: float) -> float:
    """``metrics[key]`` as ``kind`` (int: a whole number >= 0), or one line naming it."""
    value = metrics.get(key, default)
    ok = (isinstance(value, int) and not isinstance(value, bool)) or (
        isinstance(value, float) and math.isfinite(value)
    )
    if not ok or (kind is int and (value != int(value) or value < 0)):
        what = "an integer >= 0" if kind is int else "a number"
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
        raise RunDirectoryError(f"{where}: {key} is {shown}, expected {what}")
    return kind(value)


def load_run(run_dir: str | Path) -> SimulationResult:
    """Load a run directory written by ``avtflock run`` (or :func:`avtflock.save_run`).

    Raises :class:`RunDirectoryError` (one line naming the file) if a file is missing,
    unreadable, not UTF-8, not valid TOML / JSON, of another format version, or if the time
    series are truncated, corrupt or inconsistent with each other or with the scenario.
    """
    path = Path(run_dir)
    if not path.is_dir():
        raise RunDirectoryError(f"{run_dir}: no such run directory")
    for name in ("metrics.json", "scenario.toml", "timeseries.npz"):
        if not (path / name).is_file():
            raise RunDirectoryError(f"{run_dir}: missing {name} (not a complete avtflock run)")
    series = load_series(path)
    where = f"{run_dir}/scenario.toml"
    data = parse_toml(
        read_text_file(path / "scenario.toml", RunDirectoryError, where=where),
        RunDirectoryError,
        where=where,
    )
    try:
        with warnings.catch_warnings():  # shown when the run was made; not again per report
            warnings.simplefilter("ignore", ScenarioWarning)
            scenario = build_scenario(validate_config(data))
    except ScenarioError as exc:
        raise RunDirectoryError(f"{where}: {exc}") from None
    where = f"{run_dir}/metrics.json"
    text = read_text_file(path / "metrics.json", RunDirectoryError, where=where)
    try:
        metrics = json.loads(text)
    except ValueError as exc:
        raise RunDirectoryError(f"{where}: not valid JSON ({exc})") from None
    except RecursionError:
        raise RunDirectoryError(f"{where}: not valid JSON (nested too deeply)") from None
    if not isinstance(metrics, dict):
        raise RunDirectoryError(
            f"{where}: holds a JSON {type(metrics).__name__}, expected an object of metrics"
        )
    seed = _number(metrics, "seed", where, int, 0)
    wall_time = _number(metrics, "wall_time_s", where, float, 0.0)
    if series["q_true"].shape[1] != scenario.n_robots:
        raise RunDirectoryError(
            f"{run_dir}: timeseries has {series['q_true'].shape[1]} robots, "
            f"scenario.toml has {scenario.n_robots}"
        )
    return SimulationResult(
        scenario=scenario,
        seed=seed,
        wall_time_s=wall_time,
        metrics=metrics,
        **series,
    )
