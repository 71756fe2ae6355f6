"""Reading a run directory back into a :class:`SimulationResult` (for plots, reports, exports).

A run directory holds ``metrics.json``, ``scenario.toml`` and ``timeseries.npz`` (format in
:mod:`avtflock.results`). Anything missing or of another format version raises
:class:`RunDirectoryError` with one line saying what is wrong.
"""

from __future__ import annotations

import json
from pathlib import Path

from avtflock.config import ScenarioError, load_scenario
from avtflock.results import RunDirectoryError, SimulationResult, load_series


def load_run(run_dir: str | Path) -> SimulationResult:
    """Load a run directory written by ``avtflock run`` (or :func:`avtflock.save_run`)."""
    path = Path(run_dir)
    if not path.is_dir():
        raise RunDirectoryError(f"{run_dir}: no such run directory")
    for name in ("metrics.json", "scenario.toml", "timeseries.npz"):
        if not (path / name).is_file():
            raise RunDirectoryError(f"{run_dir}: missing {name} (not a complete avtflock run)")
    series = load_series(path)
    try:
        scenario = load_scenario(path / "scenario.toml")
    except ScenarioError as exc:
        raise RunDirectoryError(f"{run_dir}/scenario.toml: {exc}") from None
    try:
        metrics = json.loads((path / "metrics.json").read_text())
    except json.JSONDecodeError as exc:
        raise RunDirectoryError(f"{run_dir}/metrics.json: not valid JSON ({exc})") from None
    if series["q_true"].shape[1] != scenario.n_robots:
        raise RunDirectoryError(
            f"{run_dir}: timeseries has {series['q_true'].shape[1]} robots, "
            f"scenario.toml has {scenario.n_robots}"
        )
    return SimulationResult(
        scenario=scenario,
        seed=int(metrics.get("seed", 0)),
        wall_time_s=float(metrics.get("wall_time_s", 0.0)),
        metrics=metrics,
        **series,
    )
