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
      <metric>.png      figures, written by :func:`avtflock.viz.sweep_figures.save_sweep_figures`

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

This module is the front door (:func:`run_sweep`, :func:`load_sweep`, :class:`SweepResult`
and the exceptions); the parts live in :mod:`~avtflock.experiments.sweep_spec` (the sweep
file, validation, the plan), :mod:`~avtflock.experiments._executors` (serial, process pool
and Dask execution), :mod:`~avtflock.experiments.sweep_tables` (rows, aggregate, CSV and
Parquet) and :mod:`~avtflock.experiments.sweep_progress` (the progress bar).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from avtflock.experiments._executors import (
    MAIN_GUARD_HINT,
    POOL_RESTARTS,
    SweepInterrupted,
    SweepRunError,
    check_options,
    default_workers,
    execute,
)
from avtflock.experiments.sweep_progress import SweepProgressBar
from avtflock.experiments.sweep_spec import (
    BOOKKEEPING,
    SweepError,
    SweepFile,
    SweepPlan,
    SweepRun,
    load_sweep,
    point_label,
    run_hash,
)
from avtflock.experiments.sweep_tables import (
    aggregate,
    columns_of,
    flatten_metrics,
    metric_columns,
    tidy_rows,
    write_csv,
    write_parquet,
)
from avtflock.io.staging import atomic_write_bytes

__all__ = [
    "BOOKKEEPING",
    "MAIN_GUARD_HINT",
    "POOL_RESTARTS",
    "RECORD_FORMAT",
    "RECORD_FORMAT_VERSION",
    "ProgressCallback",
    "SweepError",
    "SweepFile",
    "SweepInterrupted",
    "SweepPlan",
    "SweepProgressBar",
    "SweepResult",
    "SweepRun",
    "SweepRunError",
    "aggregate",
    "default_workers",
    "flatten_metrics",
    "load_sweep",
    "point_label",
    "run_hash",
    "run_sweep",
    "write_csv",
    "write_parquet",
]

RECORD_FORMAT = "avtflock-sweep-run"
RECORD_FORMAT_VERSION = 1

ProgressCallback = Callable[[int, int], None]
"""``progress(done, total)``: called once before the first run (``done`` = runs already
finished by an earlier invocation) and after every finished run."""


# ---------------------------------------------------------------- run records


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

        return pd.DataFrame(self.rows, columns=columns_of(self.rows))

    def aggregate_frame(self) -> Any:
        """``aggregate`` as a pandas DataFrame."""
        import pandas as pd

        return pd.DataFrame(self.aggregate, columns=columns_of(self.aggregate))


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
        Figures are not drawn here: see :func:`avtflock.viz.sweep_figures.save_sweep_figures`.

    Raises
    ------
    SweepError
        Invalid sweep file (the message names the TOML key) or options (it names the
        parameter: ``workers``, ``scheduler=``, ``dask_local=True``); nothing has run.
    SweepInterrupted
        Ctrl-C: pending runs cancelled, runs in flight lost, finished runs kept.
    SweepRunError
        A run raised (or, locally, workers died more than :data:`POOL_RESTARTS` times; Dask
        retries a run whose worker died by itself): no new run is started, those in flight
        finish and are kept, and no table is written.
    """
    check_options(workers, scheduler, dask_local)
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

    def started() -> None:
        if progress is not None:
            progress(len(records), plan.total)

    n = min(workers or default_workers(), max(1, len(pending)))
    try:
        execute(
            pending,
            on_done,
            workers=n,
            scheduler=scheduler,
            dask_local=dask_local,
            started=started,
        )
    except KeyboardInterrupt:
        raise SweepInterrupted(len(records), plan.total) from None

    rows = tidy_rows(plan, records)
    metrics = metric_columns(plan, rows)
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
