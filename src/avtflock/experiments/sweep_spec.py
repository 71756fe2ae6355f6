"""The sweep file and its plan: parsing, validation before any run, run ids.

:func:`load_sweep` turns a sweep file (format: :mod:`avtflock.experiments.sweep`) into a
:class:`SweepPlan`: every run of the grid × seeds, each with its fully resolved scenario TOML
and content id (:func:`run_hash`). Everything is checked here, before the first run: the keys
of the sweep file, the value lists, every value of every swept key, every grid point's
scenario (by a 1-step probe run) and the metric names; a problem raises :class:`SweepError`
with one line naming the TOML key.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from avtflock.io.config import (
    ScenarioError,
    ScenarioWarning,
    apply_overrides,
    builtin_scenarios,
    config_to_dict,
    load_config,
    read_toml_file,
    to_toml,
    validate_config,
)
from avtflock.sim.engine import InitialPlacementError, simulate
from avtflock.sim.scenario import Scenario

BOOKKEEPING = frozenset(
    {"seed", "n_robots", "duration_s", "dt_s", "settle_time_s", "samples", "wall_time_s"}
)
"""Metrics that echo the configuration (or the wall time): kept in ``runs.csv``, never a
default aggregate or plot metric. ``wall_time_s`` is never aggregated, even when chosen."""

_ALLOWED_KEYS = "scenario, seeds, metrics, description, set, grid"


class SweepError(ScenarioError):
    """A sweep file or option that is not valid; the message is one line naming the TOML key
    (or, for an option of :func:`~avtflock.experiments.sweep.run_sweep`, the parameter)."""


# ---------------------------------------------------------------- the sweep file


def _show(value: Any) -> str:
    """A value as it would be written in TOML (for error messages and labels)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_show(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _plain(value: Any) -> Any:
    """Plain JSON/TOML data: tuples as lists, NumPy scalars and arrays as Python values."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, str | bytes):
        return _plain(value.tolist())
    return value


def _first_leaf(table: Mapping[str, Any]) -> str:
    """``{"range": {"noise_std": 0.1}}`` → ``"range.noise_std"`` (for hints)."""
    for key, value in table.items():
        if isinstance(value, Mapping) and value:
            return f"{key}.{_first_leaf(value)}"
        return key
    return ""


def _canonical(value: Any) -> str:
    # default=repr: TOML dates and times are no JSON; the scenario rejects them with one line,
    # so they only need to compare (and hash) here, not to raise
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True, default=repr)


class SweepFile(BaseModel):
    """The sweep file as written (format: :mod:`avtflock.experiments.sweep`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    scenario: str
    description: str = ""
    seeds: list[int]
    metrics: list[str] | None = None
    overrides: dict[str, Any] = Field(default_factory=dict, alias="set")
    grid: dict[str, list[Any]] = Field(default_factory=dict)

    @field_validator("seeds", mode="before")
    @classmethod
    def _seeds(cls, v: Any) -> list[int]:
        hint = "a count (5: seeds 0..4) or a list of seeds ([0, 3, 7])"
        v = _plain(v)
        if isinstance(v, int) and not isinstance(v, bool):
            if v < 1:
                raise ValueError(f"seeds: need at least 1 seed (got {v}); {hint}")
            return list(range(v))
        if not isinstance(v, list) or not v:
            raise ValueError(f"seeds: expected {hint} (got {_show(v)})")
        for s in v:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise ValueError(f"seeds: {_show(s)} is not a seed (integers >= 0)")
        if len(set(v)) != len(v):
            dup = next(s for s in v if v.count(s) > 1)
            raise ValueError(f"seeds: seed {dup} appears twice")
        return v

    @field_validator("metrics", mode="before")
    @classmethod
    def _metrics(cls, v: Any) -> Any:
        if not isinstance(v, list) or not v or not all(isinstance(m, str) for m in v):
            raise ValueError(f"metrics: expected a non-empty list of metric names (got {_show(v)})")
        if len(set(v)) != len(v):
            raise ValueError(f"metrics: {_show(next(m for m in v if v.count(m) > 1))} twice")
        return v

    @field_validator("overrides", mode="before")
    @classmethod
    def _set(cls, v: Any) -> Any:
        if not isinstance(v, dict):
            raise ValueError('set: expected a table of "dotted.key" = value')
        v = _plain(v)
        for key, value in v.items():
            if "." not in key and isinstance(value, dict) and value:
                inner = _first_leaf(value)
                raise ValueError(
                    f"set.{key}: a table, not a value; write dotted keys in quotes, e.g. "
                    f'"{key}.{inner}" = ... (an unquoted key replaces the whole section)'
                )
        return v

    @field_validator("grid", mode="before")
    @classmethod
    def _grid(cls, v: Any) -> Any:
        if not isinstance(v, dict):
            raise ValueError('grid: expected a table of "dotted.key" = [values]')
        v = _plain(v)
        for key, values in v.items():
            if "." not in key and isinstance(values, dict):
                inner = _first_leaf(values) or "key"
                raise ValueError(
                    f"grid.{key}: a table, not a list of values; write dotted keys in quotes, "
                    f'e.g. "{key}.{inner}" = [...]'
                )
            if not isinstance(values, list):
                raise ValueError(f'grid."{key}": expected a list of values, e.g. [{_show(values)}]')
            if not values:
                raise ValueError(f'grid."{key}": empty list of values')
            seen = [_canonical(x) for x in values]
            for x, c in zip(values, seen, strict=True):
                if seen.count(c) > 1:
                    raise ValueError(f'grid."{key}": value {_show(x)} appears twice')
        return v


def _format_error(err: ValidationError) -> str:
    e = err.errors(include_url=False)[0]
    parts: list[str] = []
    for p in e["loc"]:
        if isinstance(p, int):
            parts.append(f"[{p}]")
        elif parts and "." in str(p):
            parts.append(f'."{p}"')
        else:
            parts.append(("." if parts else "") + str(p))
    loc = "".join(parts)
    msg = e["msg"].removeprefix("Value error, ")
    if e["type"] == "value_error":
        return msg  # our own validators name their key
    if e["type"] == "extra_forbidden":
        return f"{loc}: unknown key in the sweep file (allowed: {_ALLOWED_KEYS})"
    if e["type"] == "missing":
        return f"{loc}: required key is missing"
    got = e.get("input")
    shown = "" if isinstance(got, dict | list) else f" (got {_show(got)})"
    return f"{loc}: {msg}{shown}"


# ---------------------------------------------------------------- the plan


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: a grid point and a seed, with its resolved scenario and id."""

    point_index: int
    point: dict[str, Any]
    seed: int
    overrides: dict[str, Any]
    scenario_toml: str
    run_id: str


@dataclass(frozen=True)
class SweepPlan:
    """A validated sweep: every run to do, in grid × seed order (first key outermost)."""

    spec: SweepFile
    source_text: str
    scenario: str
    keys: tuple[str, ...]
    points: tuple[dict[str, Any], ...]
    seeds: tuple[int, ...]
    runs: tuple[SweepRun, ...]
    metrics: tuple[str, ...]
    dict_metrics: frozenset[str]

    @property
    def total(self) -> int:
        return len(self.runs)


def run_hash(scenario_toml: str, overrides: Mapping[str, Any], seed: int) -> str:
    """The content id of a run: sha256 of canonical JSON of (scenario TOML, overrides, seed)."""
    payload = {"scenario": scenario_toml, "overrides": dict(overrides), "seed": int(seed)}
    return hashlib.sha256(_canonical(payload).encode()).hexdigest()


def point_label(point: Mapping[str, Any]) -> str:
    """``robots.count = 7, sensors.range.noise_std = 0.02`` (``all runs`` for no grid)."""
    return ", ".join(f"{k} = {_show(v)}" for k, v in point.items()) or "all runs"


def _blame(where: str, value: Any, msg: str) -> SweepError:
    return SweepError(f"{where}: value {_show(value)} rejected: {msg}")


def _probe(sc: Scenario, seed: int, label: str) -> dict[str, Any]:
    """A 1-step run of a grid point: checks that it starts, returns its metric keys."""
    dt = sc.simulation.dt
    data = apply_overrides(
        config_to_dict(sc), {"simulation.duration": dt, "simulation.record_dt": dt}
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario = validate_config(data)
        try:
            return simulate(scenario, seed=seed).metrics
        except (InitialPlacementError, ScenarioError) as exc:
            raise SweepError(f"grid point {{{label}}}, seed {seed}: {exc}") from None


def _read_spec(spec_or_path: str | Path | Mapping[str, Any]) -> tuple[SweepFile, str, Path]:
    if isinstance(spec_or_path, Mapping):
        data = dict(spec_or_path)
        base_dir = Path.cwd()
        try:
            text = tomli_w.dumps(data)
        except (TypeError, ValueError):
            text = ""
    else:
        path = Path(spec_or_path)
        if not path.is_file() and not path.is_dir():
            raise SweepError(f"{path}: no such sweep file")
        text, data = read_toml_file(path, SweepError)
        base_dir = path.resolve().parent
    try:
        spec = SweepFile.model_validate(data)
    except ValidationError as exc:
        raise SweepError(_format_error(exc)) from None
    return spec, text, base_dir


def load_sweep(spec_or_path: str | Path | Mapping[str, Any] | SweepPlan) -> SweepPlan:
    """Read and validate a sweep, every grid point included, without running anything.

    Parameters
    ----------
    spec_or_path : str, Path, mapping or SweepPlan
        A sweep file, or its content as a mapping (relative scenario paths are then relative
        to the working directory). A plan is returned as is.

    Returns
    -------
    SweepPlan

    Raises
    ------
    SweepError
        One line naming the offending key (and value). Scenario warnings (e.g. an AVT
        precision not well below the range noise of a grid point) are issued as
        :class:`~avtflock.io.config.ScenarioWarning`.
    """
    if isinstance(spec_or_path, SweepPlan):
        return spec_or_path
    spec, text, base_dir = _read_spec(spec_or_path)
    both = sorted(set(spec.overrides) & set(spec.grid))
    if both:
        raise SweepError(f'grid."{both[0]}": also in the set table; a key is either set or swept')

    scenario = spec.scenario
    if scenario not in builtin_scenarios():
        path = Path(scenario).expanduser()
        path = path if path.is_absolute() else base_dir / path
        if path.is_dir():
            raise SweepError(f"scenario: {scenario!r} is a directory, not a scenario file")
        if not path.is_file():
            known = ", ".join(builtin_scenarios())
            raise SweepError(
                f"scenario: {scenario!r} is neither a built-in ({known}) nor a file "
                f"(relative paths are relative to the sweep file)"
            )
        scenario = str(path)

    # Blame the first culprit: the scenario, a set key, a swept value, then a grid point.
    # Warnings only from the grid points, which are what will run.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        try:
            load_config(scenario)
        except ScenarioError as exc:
            reason = str(exc).removeprefix(f"{scenario}: ")  # the file is named once
            raise SweepError(f"scenario {spec.scenario!r}: {reason}") from None
        try:
            base = load_config(scenario, spec.overrides)
        except ScenarioError as exc:
            for key, value in spec.overrides.items():
                try:
                    load_config(scenario, {key: value})
                except ScenarioError as one:
                    raise _blame(f'set."{key}"', value, str(one)) from None
            raise SweepError(f"set: {exc}") from None
        base_data = config_to_dict(base)
        for key, values in spec.grid.items():
            for value in values:
                try:
                    validate_config(apply_overrides(base_data, {key: value}))
                except ScenarioError as exc:
                    raise _blame(f'grid."{key}"', value, str(exc)) from None

    keys = tuple(spec.grid)
    points = tuple(
        dict(zip(keys, combo, strict=True))
        for combo in itertools.product(*(spec.grid[k] for k in keys))
    )
    seeds = tuple(spec.seeds)
    runs: list[SweepRun] = []
    probed: dict[str, Any] = {}
    dict_metrics: set[str] = set()
    for index, point in enumerate(points):
        label = point_label(point)
        try:
            sc = validate_config(apply_overrides(base_data, point))
        except ScenarioError as exc:
            raise SweepError(f"grid point {{{label}}}: {exc}") from None
        for name, value in _probe(sc, seeds[0], label).items():
            probed.setdefault(name, value)
            if isinstance(value, dict):
                dict_metrics.add(name)
        toml_text = to_toml(sc)
        overrides = {**spec.overrides, **point}
        for seed in seeds:
            runs.append(
                SweepRun(
                    index, point, seed, overrides, toml_text, run_hash(toml_text, overrides, seed)
                )
            )

    max_robots = max(_robots(p, base) for p in points)
    metrics = _check_metrics(spec.metrics, probed, frozenset(dict_metrics), max_robots)
    return SweepPlan(
        spec=spec,
        source_text=text,
        scenario=spec.scenario,
        keys=keys,
        points=points,
        seeds=seeds,
        runs=tuple(runs),
        metrics=metrics,
        dict_metrics=frozenset(dict_metrics),
    )


def _robots(point: Mapping[str, Any], base: Scenario) -> int:
    value = point.get("robots.count", base.robots.count)
    return int(value) if isinstance(value, int | float) else base.robots.count


def _check_metrics(
    chosen: Sequence[str] | None,
    probed: Mapping[str, Any],
    dict_metrics: frozenset[str],
    max_robots: int,
) -> tuple[str, ...]:
    numeric = [k for k, v in probed.items() if not isinstance(v, str)]
    if chosen is None:
        return tuple(k for k in numeric if k not in BOOKKEEPING)
    known = ", ".join(k for k in numeric if k not in {"seed", "wall_time_s"})
    for name in chosen:
        head, _, robot = name.rpartition(".")
        if head in dict_metrics:
            if not robot.isdigit() or not 1 <= int(robot) <= max_robots:
                raise SweepError(
                    f"metrics: {name!r}: robot id {robot!r} does not exist (ids are "
                    f"1..{max_robots}; or write {head!r} for every robot)"
                )
            continue
        if name in ("seed", "wall_time_s"):
            raise SweepError(f"metrics: {name!r} is not aggregated (known: {known})")
        if name not in probed:
            raise SweepError(f"metrics: unknown metric {name!r} (known: {known})")
        if isinstance(probed[name], str):
            raise SweepError(f"metrics: {name!r} is not numeric (known: {known})")
    return tuple(chosen)
