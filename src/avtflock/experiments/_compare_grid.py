"""The options of a comparison and its grid (private to :mod:`avtflock.experiments.compare`).

The checks of ``load_compare``'s options (seeds, estimators, noise levels, scenario), and the
grid of ``avtflock compare --grid KEY=V1,V2``: scenario keys crossed with the estimators, each
estimator × grid cell a row of the table (:func:`cells`, :func:`cell_key`, :func:`cell_text`).
A comparison whose runs used the safety filter (``safety_active_fraction`` finite in a run)
gets the safety columns (:data:`SAFETY_METRICS`, :func:`safety_counts`): the closest two
robots over the whole run, how often the filter acted, and the runs in which two robots came
closer than ``safety.min_distance`` or one entered an obstacle, for every row (the rows
without the filter included: that is the comparison).
"""

from __future__ import annotations

import itertools
import math
import tomllib
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from avtflock.experiments.sweep_spec import SweepError, SweepRun, _canonical, _show
from avtflock.io.config import ScenarioWarning, builtin_scenarios, validate_config
from avtflock.sim.scenario import ESTIMATOR_KINDS

ESTIMATOR_KEY = "estimator.kind"
NOISE_KEY = "sensors.range.noise_std"
SAFETY_METRICS = (
    ("min_interrobot_distance_run_m", "min distance, whole run [m]"),
    ("safety_active_fraction", "filter active [fraction of robot-steps]"),
    ("safety_infeasible_count", "filter infeasible [robot-steps]"),
    ("safety_box_only_fraction", "input box only [fraction of robot-steps]"),
)
"""Metric columns added when a run of the comparison had the safety filter on."""
SAFETY_FLAG = "safety_active_fraction"
COLLISION_RUNS, INSIDE_RUNS = "collision_runs", "inside_obstacle_runs"


class CompareError(SweepError):
    """An invalid comparison option; the message is one line naming it (nothing has run)."""


# ---------------------------------------------------------------- options


def check_seeds(value: Any, name: str) -> list[int]:
    hint = "a count (20: seeds 0..19) or a list of distinct seeds >= 0"
    if isinstance(value, bool):
        raise CompareError(f"{name}: expected {hint} (got {value!r})")
    if isinstance(value, int):
        if value < 1:
            raise CompareError(f"{name}: need at least 1 seed (got {value})")
        return list(range(value))
    if isinstance(value, Sequence) and not isinstance(value, str) and value:
        seeds = list(value)
        if all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
            if len(set(seeds)) == len(seeds):
                return seeds
    raise CompareError(f"{name}: expected {hint} (got {value!r})")


def check_estimators(value: Sequence[str] | None) -> tuple[str, ...]:
    allowed = ", ".join(ESTIMATOR_KINDS)
    if value is None:
        return ESTIMATOR_KINDS
    names = [value] if isinstance(value, str) else list(value)
    if not names:
        raise CompareError(f"estimators: empty list (allowed: {allowed})")
    for name in names:
        if name not in ESTIMATOR_KINDS:
            raise CompareError(f"estimators: {name!r} is not an estimator (allowed: {allowed})")
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise CompareError(f"estimators: {dup!r} appears twice")
    return tuple(names)


def check_noise_levels(value: Sequence[float]) -> tuple[float, ...]:
    levels = list(value)
    if not levels:
        raise CompareError("noise_levels: empty list (range-noise σ values in m, each > 0)")
    out = []
    for v in levels:
        ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0
        if not ok:
            raise CompareError(f"noise_levels: {v!r} is not a range-noise σ (a number > 0, m)")
        out.append(float(v))
    if len(set(out)) != len(out):
        dup = next(v for v in out if out.count(v) > 1)
        raise CompareError(f"noise_levels: {dup:g} appears twice")
    return tuple(out)


def scenario_source(scenario: str | Path) -> str:
    name = str(scenario)
    if name in builtin_scenarios():
        return name
    path = Path(name).expanduser()
    if path.is_dir():
        raise CompareError(f"scenario: {name!r} is a directory, not a scenario file")
    if not path.is_file():
        known = ", ".join(builtin_scenarios())
        raise CompareError(f"scenario: {name!r} is neither a built-in ({known}) nor a file")
    return str(path.resolve())


def check_grid(
    grid: Mapping[str, Sequence[Any]] | None, overrides: Mapping[str, Any], varied: str
) -> dict[str, list[Any]]:
    """The grid as ``{dotted.key: [values]}``, its form checked (``grid."key": ...``, one
    line); the values themselves are checked by the sweep (every grid point)."""
    out: dict[str, list[Any]] = {}
    for key, values in (grid or {}).items():
        where = f'grid."{key}"'
        if not isinstance(key, str) or "." not in key or not all(key.split(".")):
            raise CompareError(f"{where}: not a dotted scenario key like safety.enabled")
        if key == varied:
            raise CompareError(
                f"{where}: {varied} is what compare varies; choose them with --estimators "
                f"(allowed: {', '.join(ESTIMATOR_KINDS)})"
            )
        if key in overrides:
            raise CompareError(
                f"{where}: also in the overrides (--set); a key is either set or swept"
            )
        if isinstance(values, str) or not isinstance(values, Sequence):
            raise CompareError(f"{where}: expected a list of values (got {_show(values)})")
        if not values:
            raise CompareError(f"{where}: empty list of values")
        out[key] = list(values)
    return out


# ---------------------------------------------------------------- cells and rows


def cells(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Every combination of the grid's values, first key outermost ([{}] without a grid)."""
    keys = list(grid)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*grid.values())]


def first_cell(grid: Mapping[str, Sequence[Any]]) -> dict[str, Any]:
    """The first value of every grid key: the cell of the noise sweep and the figures."""
    return {k: v[0] for k, v in grid.items()}


def in_cell(point: Mapping[str, Any], cell: Mapping[str, Any]) -> bool:
    return all(_canonical(point.get(k)) == _canonical(v) for k, v in cell.items())


def cell_key(kind: str, point: Mapping[str, Any], keys: Sequence[str]) -> str:
    """The key of a table row: the estimator, with the grid values (``keys``) if any."""
    if not keys:
        return kind
    return _canonical([kind, *(point.get(k) for k in keys)])


def cell_text(point: Mapping[str, Any], keys: Sequence[str]) -> list[str]:
    """The grid values of a row as TOML text (``true``, ``0.02``, ``[4, 5, 6]``)."""
    return [_show(point.get(k)) for k in keys]


def grid_text(grid: Mapping[str, Sequence[Any]]) -> str:
    """``safety.enabled`` = true, false; ... (Markdown)."""
    return "; ".join(f"`{k}` = {', '.join(_show(v) for v in vals)}" for k, vals in grid.items())


# ---------------------------------------------------------------- safety columns


def safety_shown(rows: Sequence[Mapping[str, Any]]) -> bool:
    """Whether a run of ``rows`` had the safety filter on (a finite active fraction)."""
    return any(
        isinstance(r.get(SAFETY_FLAG), int | float) and math.isfinite(r[SAFETY_FLAG]) for r in rows
    )


def _min_distances(runs: Sequence[SweepRun]) -> dict[str, float]:
    """run id → D (``safety.min_distance`` resolved), one scenario read per grid point."""
    by_point: dict[int, float] = {}
    out = {}
    for run in runs:
        if run.point_index not in by_point:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ScenarioWarning)
                sc = validate_config(tomllib.loads(run.scenario_toml))
            by_point[run.point_index] = sc.safety.resolve_min_distance(sc.flocking.d)
        out[run.run_id] = by_point[run.point_index]
    return out


def safety_counts(
    members: Sequence[Mapping[str, Any]], runs: Sequence[SweepRun]
) -> dict[str, int | None]:
    """Of the runs ``members`` (rows of ``runs.csv``): in how many two robots came closer
    than D at a recorded sample (``collision_runs``; None if a member is not among ``runs``,
    whose scenarios give D) and in how many a robot was inside an obstacle
    (``inside_obstacle_runs``: clearance < 0)."""
    bound = _min_distances([r for r in runs if r.run_id in {m["run"] for m in members}])

    def below(row: Mapping[str, Any], key: str, limit: float) -> bool:
        value = row.get(key)
        return isinstance(value, int | float) and value < limit

    collisions = None
    if all(m["run"] in bound for m in members):
        collisions = sum(
            below(m, "min_interrobot_distance_run_m", bound[m["run"]]) for m in members
        )
    inside = sum(below(m, "min_obstacle_clearance_m", 0.0) for m in members)
    return {COLLISION_RUNS: collisions, INSIDE_RUNS: inside}


def seed_text(seeds: Sequence[int]) -> str:
    seeds = list(seeds)
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))) and len(seeds) > 2:
        return f"seeds {seeds[0]}–{seeds[-1]}"
    return ("seed " if len(seeds) == 1 else "seeds ") + ", ".join(map(str, seeds))
