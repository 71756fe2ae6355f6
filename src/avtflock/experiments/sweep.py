"""Parameter sweeps: a grid of scenario overrides × seeds, run in parallel, resumable.

A sweep file names a base scenario, fixed overrides, a grid of ``dotted.key = [values]`` (the
same keys as ``avtflock run --set``) and the seeds; every grid point of the full Cartesian
product is run once per seed::

    # sweep.toml
    scenario = "paper"           # built-in name, or a scenario file relative to this file
    seeds = 5                    # seeds 0..4; or a list: seeds = [0, 3, 7]
    metrics = ["position_rmse_all_m", "min_interrobot_distance_m"]   # optional, see below
    description = "noise vs swarm size"                              # optional

    [set]                        # fixed overrides applied to every run (optional)
    "simulation.duration" = 200.0

    [grid]                       # swept keys, in order: the first one is the x axis of plots
    "sensors.range.noise_std" = [0.02, 0.05]
    "robots.count" = [6, 8]

Keys of ``[set]`` and ``[grid]`` must be written in quotes (``"robots.count"``): an unquoted
dotted key is a nested TOML table, which is rejected rather than silently replacing a whole
scenario section. Values are TOML values (a list value such as ``"robots.initial.x_range" =
[[-1, 1], [-2, 2]]`` sweeps two ranges). A key may not be both set and swept. ``metrics``
chooses which metrics go into ``aggregate.csv`` and get a plot; names are the keys of
``metrics.json``; a per-robot metric (``position_rmse_m``) stands for all its columns
(``position_rmse_m.6``, ...), or name one (``"position_rmse_m.6"``). Default: every outcome
metric (all numeric ones except the echoes of the configuration in :data:`BOOKKEEPING` and
``wall_time_s``).

Everything is checked before the first run starts: unknown keys of the sweep file, empty or
repeated value lists, every value of every swept key, every grid point's scenario (a 1-step
probe run of each point also catches e.g. robots that cannot be placed), and the metric
names. A problem raises :class:`SweepError` with one line naming the key, e.g.
``grid."sensors.range.noise_std": value -0.1 rejected: sensors.range.noise_std: Input should
be greater than or equal to 0 (got -0.1)``.

Sweep directory (``OUT``)::

    OUT/
      sweep.toml        copy of the sweep file (written before the first run)
      runs/<id>.json    one file per finished run, written atomically as soon as it finishes
      runs.csv          tidy table: run id, grid keys, seed, every metric (per-robot metrics
      runs.parquet      flattened to "position_rmse_m.6"); one row per run, in grid × seed order
      aggregate.csv     per grid point and metric: n, mean, std, 95 % CI half-width (Student t)
      <metric>.png      figures, written by :func:`avtflock.viz.plots.save_sweep_figures`

A run's ``<id>`` is the sha256 of a canonical JSON of the fully resolved scenario TOML, the
overrides (``[set]`` and the grid point) and the seed: rerunning a sweep skips every run
whose file exists, so an interrupted sweep (Ctrl-C, a killed worker or process) loses at
most the runs that were in flight, and sweeps sharing a directory share their common runs
(the tables hold only the current sweep's runs).
The id does not include the avtflock version: after changing the simulation code, use a new
directory. Every run is deterministic given its seed, so the tables are bit-identical
whatever the number of workers or the executor (``wall_time_s`` aside, which is kept in
``runs.csv`` but never aggregated).

Executors: in-process for one worker, a local process pool (``spawn``) by
default, or Dask distributed (``pip install avtflock[dask]``): an existing cluster by address
or an embedded ``LocalCluster``. Dask workers need avtflock importable; each task carries
its scenario as TOML text, so they need no access to the scenario files.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import itertools
import json
import logging
import math
import multiprocessing
import os
import signal
import threading
import time
import tomllib
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TextColumn,
    TimeElapsedColumn,
)
from rich.text import Text

from avtflock.io.config import (
    ScenarioConfig,
    ScenarioError,
    ScenarioWarning,
    apply_overrides,
    build_scenario,
    builtin_scenarios,
    config_to_dict,
    load_config,
    read_toml_file,
    to_toml,
    validate_config,
)
from avtflock.io.staging import atomic_path, atomic_write_bytes
from avtflock.sim.engine import InitialPlacementError, simulate

RECORD_FORMAT = "avtflock-sweep-run"
RECORD_FORMAT_VERSION = 1

BOOKKEEPING = frozenset(
    {"seed", "n_robots", "duration_s", "dt_s", "settle_time_s", "samples", "wall_time_s"}
)
"""Metrics that echo the configuration (or the wall time): kept in ``runs.csv``, never a
default aggregate or plot metric. ``wall_time_s`` is never aggregated, even when chosen."""

ProgressCallback = Callable[[int, int], None]
"""``progress(done, total)``: called once before the first run (``done`` = runs already
finished by an earlier invocation) and after every finished run."""

_log = logging.getLogger(__name__)
_ALLOWED_KEYS = "scenario, seeds, metrics, description, set, grid"


class SweepError(ScenarioError):
    """A sweep file or option that is not valid; the message is one line naming the key."""


class SweepRunError(RuntimeError):
    """A run failed or a worker died. Finished runs are kept: fix and rerun to resume."""


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: pending runs were cancelled, finished ones are kept."""

    def __init__(self, done: int, total: int) -> None:
        super().__init__(f"interrupted: {done} of {total} runs done")
        self.done = done
        self.total = total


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
    """The sweep file as written (see the module docstring)."""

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


def _probe(cfg: ScenarioConfig, seed: int, label: str) -> dict[str, Any]:
    """A 1-step run of a grid point: checks that it starts, returns its metric keys."""
    dt = cfg.simulation.dt
    data = apply_overrides(
        config_to_dict(cfg), {"simulation.duration": dt, "simulation.record_dt": dt}
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario = build_scenario(validate_config(data))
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
            cfg = validate_config(apply_overrides(base_data, point))
        except ScenarioError as exc:
            raise SweepError(f"grid point {{{label}}}: {exc}") from None
        for name, value in _probe(cfg, seeds[0], label).items():
            probed.setdefault(name, value)
            if isinstance(value, dict):
                dict_metrics.add(name)
        toml_text = to_toml(cfg)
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


def _robots(point: Mapping[str, Any], base: ScenarioConfig) -> int:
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


# ---------------------------------------------------------------- running one


def _run_one(scenario_toml: str, seed: int) -> dict[str, Any]:
    """Worker entry point: simulate a scenario given as TOML text; return its metrics."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        cfg = validate_config(tomllib.loads(scenario_toml))
    return simulate(build_scenario(cfg), seed=seed).metrics


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_init() -> None:
    # Ctrl-C in a terminal reaches the whole process group: only the parent handles it.
    _ignore_sigint()
    # A pool worker would outlive a SIGKILLed parent: exit as soon as we are reparented.
    parent = os.getppid()
    threading.Thread(target=_exit_when_orphaned, args=(parent,), daemon=True).start()


def _exit_when_orphaned(parent: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(1)


def _record(plan: SweepPlan, run: SweepRun, metrics: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "format": RECORD_FORMAT,
        "format_version": RECORD_FORMAT_VERSION,
        "run": run.run_id,
        "scenario": plan.scenario,
        "point": run.point,
        "seed": run.seed,
        "overrides": run.overrides,
        "metrics": dict(metrics),
        "scenario_toml": run.scenario_toml,
    }


def _read_record(path: Path, run: SweepRun) -> dict[str, Any] | None:
    """A finished run's record, or None if missing, unreadable or not this run's."""
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    ok = (
        isinstance(rec, dict)
        and rec.get("format") == RECORD_FORMAT
        and rec.get("format_version") == RECORD_FORMAT_VERSION
        and rec.get("run") == run.run_id
        and isinstance(rec.get("metrics"), dict)
    )
    return rec if ok else None


# ---------------------------------------------------------------- executors

_OnDone = Callable[[SweepRun, dict[str, Any]], None]


def _failed(run: SweepRun, exc: BaseException) -> SweepRunError:
    what = f"{type(exc).__name__}: {exc}".strip().splitlines()[0].rstrip(".")
    return SweepRunError(
        f"run {run.run_id[:12]} ({point_label(run.point)}, seed {run.seed}) failed: {what}"
    )


def _execute_serial(pending: Sequence[SweepRun], on_done: _OnDone) -> None:
    for run in pending:
        try:
            metrics = _run_one(run.scenario_toml, run.seed)
        except Exception as exc:
            raise _failed(run, exc) from exc
        on_done(run, metrics)


def _mp_context() -> multiprocessing.context.BaseContext:
    # Not fork (threads of the parent, e.g. rich's refresh thread, do not survive it) and not
    # forkserver (its workers are the server's children: they cannot see the parent die).
    return multiprocessing.get_context("spawn")


def _terminate_workers(executor: ProcessPoolExecutor) -> None:
    terminate = getattr(executor, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for proc in list((getattr(executor, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()


POOL_RESTARTS = 2
"""How often a local pool whose worker died (killed, out of memory) is replaced before the
sweep gives up; runs in flight on a broken pool are run again on the new one."""


def _pool_pass(pending: Sequence[SweepRun], on_done: _OnDone, workers: int) -> list[SweepRun]:
    """Run ``pending`` on a fresh pool; return the runs lost to a broken pool."""
    executor = ProcessPoolExecutor(
        max_workers=workers, mp_context=_mp_context(), initializer=_worker_init
    )
    failure: SweepRunError | None = None
    lost: list[SweepRun] = []
    try:
        futures = {executor.submit(_run_one, r.scenario_toml, r.seed): r for r in pending}
        for fut in as_completed(futures):
            if fut.cancelled():
                continue
            exc = fut.exception()
            if exc is None:
                on_done(futures[fut], fut.result())
            elif isinstance(exc, BrokenProcessPool):
                lost.append(futures[fut])
            elif failure is None:
                # Stop scheduling; let the runs in flight finish and be kept.
                failure = _failed(futures[fut], exc)
                for other in futures:
                    other.cancel()
    except KeyboardInterrupt:
        _terminate_workers(executor)
        executor.shutdown(wait=True, cancel_futures=True)
        raise
    executor.shutdown(wait=True, cancel_futures=True)
    if failure is not None:
        raise failure
    return lost


MAIN_GUARD_HINT = (
    "local worker processes start by importing your script again (multiprocessing 'spawn'): "
    'put the call to run_sweep / run_compare under `if __name__ == "__main__":`, or pass '
    "workers=1 to run in this process"
)


def _unguarded_main_call() -> bool:
    """Whether ``__main__`` is a script that calls run_sweep / run_compare at its top level
    (outside ``if __name__ == "__main__":``): every spawned worker would call it again."""
    import ast

    import __main__

    path = getattr(__main__, "__file__", None)
    if not path or not str(path).endswith(".py"):
        return False
    try:
        tree = ast.parse(Path(path).read_text())
    except (OSError, SyntaxError, ValueError):
        return False

    def calls(nodes: Iterable[ast.AST]) -> bool:
        for node in nodes:
            if isinstance(node, ast.If) and "__name__" in ast.unparse(node.test):
                continue  # the guard (or a test of __name__): not run on import
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                continue
            for sub in ast.walk(node):
                if isinstance(sub, ast.Call):
                    f = sub.func
                    name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                    if name in ("run_sweep", "run_compare"):
                        return True
        return False

    return calls(tree.body)


def _execute_pool(pending: Sequence[SweepRun], on_done: _OnDone, workers: int) -> None:
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise SweepError(f"run_sweep called while a worker process was starting: {MAIN_GUARD_HINT}")
    if _unguarded_main_call():
        raise SweepError(f"{MAIN_GUARD_HINT}")
    todo = list(pending)
    for attempt in range(POOL_RESTARTS + 1):
        todo = _pool_pass(todo, on_done, min(workers, len(todo)))
        if not todo:
            return
        if attempt < POOL_RESTARTS:
            _log.warning("a worker process died; restarting the pool for %d runs", len(todo))
    raise SweepRunError(
        f"worker processes died {POOL_RESTARTS + 1} times (killed, or out of memory? from a "
        f"script: {MAIN_GUARD_HINT}); {len(todo)} runs not done"
    )


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise SweepError(
            "--scheduler/--dask-local need Dask: install avtflock[dask] "
            "(pip install 'avtflock[dask]')"
        ) from None
    return distributed


@contextlib.contextmanager
def _dask_client(scheduler: str | None, workers: int) -> Iterator[Any]:
    """A Dask client: to the cluster at ``scheduler``, or to a new embedded LocalCluster."""
    distributed = _import_distributed()
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        with client:
            yield client
        return
    with (
        distributed.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        # Its workers share our process group: let Ctrl-C reach only this process.
        client.run(_ignore_sigint)
        yield client


def _execute_dask(pending: Sequence[SweepRun], on_done: _OnDone, client: Any) -> None:
    import distributed

    failure: SweepRunError | None = None
    futures: dict[Any, SweepRun] = {}
    try:
        for r in pending:
            fut = client.submit(_run_one, r.scenario_toml, r.seed, key=f"avtflock-run-{r.run_id}")
            futures[fut] = r
        for fut in distributed.as_completed(list(futures)):
            run = futures[fut]
            if fut.status == "cancelled":
                continue
            try:
                metrics = fut.result()
            except Exception as exc:
                # Dask already retried a run whose worker died (KilledWorker after that).
                if failure is None:
                    failure = _failed(run, exc)
                    client.cancel([f for f in futures if not f.done()])
                continue
            on_done(run, metrics)
            fut.release()
    except KeyboardInterrupt:
        client.cancel(list(futures))
        raise
    if failure is not None:
        raise failure


# ---------------------------------------------------------------- tables


def flatten_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """``metrics.json`` content as flat columns: ``{"position_rmse_m": {"6": x}}`` →
    ``{"position_rmse_m.6": x}`` (robot ids in increasing order); ``seed`` is left out."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if key == "seed":
            continue
        if isinstance(value, dict):
            for robot in sorted(value, key=lambda r: (len(str(r)), str(r))):
                out[f"{key}.{robot}"] = value[robot]
        else:
            out[key] = value
    return out


def _tidy_rows(plan: SweepPlan, records: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    flat = [flatten_metrics(records[run.run_id]["metrics"]) for run in plan.runs]
    # Union of columns: metric order of the first run, a per-robot metric's ids in order.
    order: dict[str, int] = {}
    for f in flat:
        for col in f:
            order.setdefault(col.split(".")[0], len(order))

    def sort_key(col: str) -> tuple[int, int, str]:
        head, _, robot = col.partition(".")
        return (order[head], len(robot), robot)

    columns = sorted({c for f in flat for c in f}, key=sort_key)
    rows = []
    for run, f in zip(plan.runs, flat, strict=True):
        row: dict[str, Any] = {"run": run.run_id, **run.point, "seed": run.seed}
        row.update({c: f.get(c) for c in columns})
        rows.append(row)
    return rows


def _finite(values: Iterable[Any]) -> list[float]:
    """The finite numbers among ``values``; booleans count as 0 and 1 (mean = fraction)."""
    out = []
    for v in values:
        if isinstance(v, int | float) and math.isfinite(v):
            out.append(float(v))
    return out


def aggregate(
    rows: Sequence[Mapping[str, Any]], keys: Sequence[str], metrics: Sequence[str]
) -> list[dict[str, Any]]:
    """Mean and 95 % confidence interval of each metric per grid point (tidy, long format).

    Parameters
    ----------
    rows : sequence of mappings
        One per run, with the grid ``keys`` and the ``metrics`` as columns (``runs.csv``).
    keys : sequence of str
        Grid keys; rows with equal values form a group (groups in order of appearance).
    metrics : sequence of str
        Metric columns to aggregate. Missing, None and non-finite values are left out
        (``n`` counts the values used); booleans (``flock_broken``) count as 0 and 1, so
        their mean is the fraction of runs. ``wall_time_s`` is never aggregated.

    Returns
    -------
    list of dict
        One per group and metric: the key values, ``metric``, ``n``, ``mean``, ``std``
        (sample, ddof = 1), ``ci95`` — the half-width t₀.₉₇₅(n−1)·std/√n of the Student-t
        95 % interval of the mean. ``std`` and ``ci95`` are NaN for n < 2, ``mean`` for n = 0.
    """
    from scipy.stats import t as student_t

    groups: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(_canonical([row.get(k) for k in keys]), []).append(row)
    out = []
    for members in groups.values():
        point = {k: members[0].get(k) for k in keys}
        for metric in metrics:
            if metric == "wall_time_s":
                continue
            x = _finite(row.get(metric) for row in members)
            n = len(x)
            mean = math.fsum(x) / n if n else math.nan
            if n > 1:
                std = math.sqrt(math.fsum((v - mean) ** 2 for v in x) / (n - 1))
                ci = float(student_t.ppf(0.975, n - 1)) * std / math.sqrt(n)
            else:
                std = ci = math.nan
            out.append({**point, "metric": metric, "n": n, "mean": mean, "std": std, "ci95": ci})
    return out


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple | dict):
        return json.dumps(value, allow_nan=True)
    return str(value)  # floats: shortest repr that round-trips


def _columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    cols: dict[str, None] = {}
    for row in rows:
        cols.update(dict.fromkeys(row))
    return list(cols)


def write_csv(rows: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """Write rows as CSV (atomically); None/NaN as empty cells, lists as JSON."""
    path = Path(path)
    buf = io.StringIO()
    cols = _columns(rows)
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in cols])
    atomic_write_bytes(path, buf.getvalue().encode())
    return path


def write_parquet(rows: Sequence[Mapping[str, Any]], path: str | Path) -> Path | None:
    """Write rows as Parquet (atomically) with pyarrow; None (and a warning) without it."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        warnings.warn(f"{path} not written: install pyarrow", RuntimeWarning, stacklevel=2)
        return None
    path = Path(path)
    arrays = {}
    for col in _columns(rows):
        values = [row.get(col) for row in rows]
        numbers = [v for v in values if v is not None]
        if numbers and all(isinstance(v, int | float) and not isinstance(v, bool) for v in numbers):
            if any(isinstance(v, float) for v in numbers):
                values = [None if v is None else float(v) for v in values]
        try:
            arrays[col] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError):
            arrays[col] = pa.array([None if v is None else _cell(v) for v in values])
    with atomic_path(path) as tmp:
        pq.write_table(pa.table(arrays), tmp)
    return path


# ---------------------------------------------------------------- the front door


@dataclass(frozen=True)
class SweepResult:
    """What a sweep produced: the tidy rows, the aggregate, and where they were written.

    ``rows`` (one dict per run, ``runs.csv``) and ``aggregate`` (one dict per grid point and
    metric, ``aggregate.csv``) are plain lists of dicts; :meth:`runs_frame` and
    :meth:`aggregate_frame` give pandas DataFrames (pandas needed).
    """

    out_dir: Path
    keys: tuple[str, ...]
    seeds: tuple[int, ...]
    metrics: tuple[str, ...]
    rows: list[dict[str, Any]]
    aggregate: list[dict[str, Any]]
    n_total: int
    n_skipped: int
    n_run: int
    wall_time_s: float
    files: tuple[Path, ...] = field(default=())

    def runs_frame(self) -> Any:
        """``rows`` as a pandas DataFrame."""
        import pandas as pd

        return pd.DataFrame(self.rows, columns=_columns(self.rows))

    def aggregate_frame(self) -> Any:
        """``aggregate`` as a pandas DataFrame."""
        import pandas as pd

        return pd.DataFrame(self.aggregate, columns=_columns(self.aggregate))


def _resolve_columns(plan: SweepPlan, rows: Sequence[Mapping[str, Any]]) -> tuple[str, ...]:
    present = _columns(rows)
    out: list[str] = []
    for name in plan.metrics:
        if name in plan.dict_metrics:
            out += [c for c in present if c.rpartition(".")[0] == name]
        else:
            out.append(name)
    return tuple(dict.fromkeys(out))


def default_workers() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def run_sweep(
    spec_or_path: str | Path | Mapping[str, Any] | SweepPlan,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: bool = False,
    progress: ProgressCallback | None = None,
) -> SweepResult:
    """Run a sweep (or finish an interrupted one) and write its tables.

    Parameters
    ----------
    spec_or_path : str, Path, mapping or SweepPlan
        The sweep file (format in the module docstring), its content, or
        :func:`load_sweep`'s plan. Everything is validated before the first run.
    out_dir : str or Path
        Sweep directory (layout in the module docstring). Runs already in ``out_dir/runs``
        are not run again.
    workers : int, optional
        Local worker processes (default: all cores; 1 runs in this process). With
        ``dask_local``: the number of Dask workers. Not allowed with ``scheduler``.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``) to send the runs to.
    dask_local : bool
        Start an embedded Dask ``LocalCluster`` (one thread per worker process).
    progress : callable(done, total), optional
        See :data:`ProgressCallback`; e.g. a :class:`SweepProgressBar`.

    Returns
    -------
    SweepResult
        Figures are not drawn here: see :func:`avtflock.viz.plots.save_sweep_figures`.

    Raises
    ------
    SweepError
        Invalid sweep file or options (nothing has run).
    SweepInterrupted
        Ctrl-C: pending runs cancelled, runs in flight lost, finished runs kept.
    SweepRunError
        A run raised (or, locally, workers died more than :data:`POOL_RESTARTS` times; Dask
        retries a run whose worker died by itself): no new run is started, those in flight
        finish and are kept, and no table is written.
    """
    if scheduler is not None and dask_local:
        raise SweepError("--scheduler and --dask-local exclude each other")
    if scheduler is not None and workers is not None:
        raise SweepError("--workers: not used with --scheduler (the cluster has its workers)")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise SweepError(f"--workers: need at least 1 (got {workers})")
    if scheduler is not None or dask_local:
        _import_distributed()
    plan = load_sweep(spec_or_path)

    start = time.perf_counter()
    out = Path(out_dir)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    if plan.source_text:
        atomic_write_bytes(out / "sweep.toml", plan.source_text.encode())

    records: dict[str, dict[str, Any]] = {}
    pending: list[SweepRun] = []
    for run in plan.runs:
        rec = _read_record(runs_dir / f"{run.run_id}.json", run)
        if rec is None:
            pending.append(run)
        else:
            records[run.run_id] = rec
    n_skipped = len(records)

    def on_done(run: SweepRun, metrics: dict[str, Any]) -> None:
        rec = _record(plan, run, metrics)
        data = json.dumps(rec, indent=1, allow_nan=True) + "\n"
        atomic_write_bytes(runs_dir / f"{run.run_id}.json", data.encode())
        records[run.run_id] = rec
        if progress is not None:
            progress(len(records), plan.total)

    n = min(workers or default_workers(), max(1, len(pending)))
    use_dask = bool(pending) and (scheduler is not None or dask_local)
    try:
        with contextlib.ExitStack() as stack:
            client = stack.enter_context(_dask_client(scheduler, n)) if use_dask else None
            if progress is not None:
                progress(len(records), plan.total)
            if client is not None:
                _execute_dask(pending, on_done, client)
            elif n == 1:
                _execute_serial(pending, on_done)
            elif pending:
                _execute_pool(pending, on_done, n)
    except KeyboardInterrupt:
        raise SweepInterrupted(len(records), plan.total) from None

    rows = _tidy_rows(plan, records)
    metrics = _resolve_columns(plan, rows)
    agg = aggregate(rows, plan.keys, metrics)
    files = [write_csv(rows, out / "runs.csv")]
    parquet = write_parquet(rows, out / "runs.parquet")
    if parquet is not None:
        files.append(parquet)
    files.append(write_csv(agg, out / "aggregate.csv"))
    return SweepResult(
        out_dir=out,
        keys=plan.keys,
        seeds=plan.seeds,
        metrics=metrics,
        rows=rows,
        aggregate=agg,
        n_total=plan.total,
        n_skipped=n_skipped,
        n_run=len(records) - n_skipped,
        wall_time_s=time.perf_counter() - start,
        files=tuple(files),
    )


# ---------------------------------------------------------------- progress bar


class _EtaColumn(ProgressColumn):
    """Remaining time from this invocation's throughput (skipped runs do not count)."""

    def render(self, task: Task) -> Text:
        f = task.fields
        new = task.completed - f["done0"]
        if task.total is not None and task.completed >= task.total:
            return Text("ETA 0:00:00", style="progress.remaining")
        if new <= 0 or f["t_last"] <= f["t0"] or task.total is None:
            return Text("ETA -:--:--", style="progress.remaining")
        rate = new / (f["t_last"] - f["t0"])
        eta = (task.total - task.completed) / rate - (time.perf_counter() - f["t_last"])
        s = max(0, int(round(eta)))
        return Text(f"ETA {s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}", style="progress.remaining")


class SweepProgressBar:
    """A rich progress bar for ``run_sweep(progress=...)``: done/total, elapsed time, ETA.

    Runs finished by an earlier invocation count as done from the start; the ETA uses only
    the runs finished now. Use as a context manager (or call :meth:`close`).
    """

    def __init__(self, console: Console | None = None, description: str = "sweep") -> None:
        self.console = console
        self.description = description
        self._bar: Progress | None = None
        self._task: Any = None

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if self._bar is None:
            self._bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("runs"),
                TimeElapsedColumn(),
                _EtaColumn(),
                console=self.console,
            )
            self._bar.start()
            self._task = self._bar.add_task(
                self.description, total=total, completed=done, t0=now, done0=done, t_last=now
            )
        else:
            self._bar.update(self._task, completed=done, total=total, t_last=now)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    def __enter__(self) -> SweepProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
