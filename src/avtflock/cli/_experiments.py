"""The commands over many runs: `sweep` and `compare` (kept and resumed output directories;
exit code 1 when a run fails, 130 on Ctrl-C)."""

from __future__ import annotations

import tomllib
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from avtflock.cli._common import _fail, _parse_sets, err, out
from avtflock.cli._errors import _run_runs
from avtflock.io.config import ScenarioWarning, parse_value
from avtflock.sim.scenario import ESTIMATOR_KINDS

if TYPE_CHECKING:  # the sweep machinery is imported when a command needs it
    from avtflock.experiments.compare import CompareResult


def _kept_dir(out_dir: str | None, default: Path) -> Path:
    """The ``--out`` of `sweep` / `compare` (kept and resumed, never replaced), checked before
    any run: not empty, not a file, not under a file."""
    from rich.markup import escape

    from avtflock.io.staging import OutputDirectoryError, check_directory_path

    try:
        check_directory_path(default if out_dir is None else out_dir)
    except OutputDirectoryError as exc:
        _fail(escape(str(exc) if out_dir is None else f"--out {exc}"))
    return default if out_dir is None else Path(out_dir)


def sweep(
    sweep_file: Annotated[
        Path,
        typer.Argument(help="Sweep file (TOML): scenario, seeds, set and grid tables, metrics."),
    ],
    out_dir: Annotated[
        str | None,
        typer.Option(
            "--out",
            metavar="DIR",
            help="Sweep directory (default: results/<file stem>); finished runs are kept.",
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(help="Worker processes (default: all cores; 1: in this process).", min=1),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(help="Address of a running Dask scheduler (needs the dask extra)."),
    ] = None,
    dask_local: Annotated[
        bool, typer.Option("--dask-local", help="Run on an embedded Dask LocalCluster.")
    ] = False,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Write the figures.")] = True,
) -> None:
    """Run a grid of overrides × seeds; rerun the same command to resume an interrupted sweep.

    Writes runs/ID.json per run as it finishes, then runs.csv, runs.parquet, aggregate.csv and
    METRIC.png. Exit codes: 0 done, 1 a run failed, 2 bad input, 130 interrupted.
    """
    from rich.markup import escape

    from avtflock.experiments.sweep import (
        SweepError,
        SweepProgressBar,
        load_sweep,
        run_sweep,
    )

    out_path = _kept_dir(out_dir, Path("results") / sweep_file.stem)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        try:
            plan = load_sweep(sweep_file)
        except SweepError as exc:
            _fail(escape(str(exc)))
    for message in dict.fromkeys(str(w.message) for w in caught):
        err.print(f"[yellow]warning:[/] {escape(message)}", soft_wrap=True)
    where = f" on Dask at {scheduler}" if scheduler else " on Dask" if dask_local else ""
    points, seeds = len(plan.points), len(plan.seeds)
    label = f"{points} point{'s' * (points > 1)} × {seeds} seed{'s' * (seeds > 1)}{where}"
    bar = SweepProgressBar(console=err, description=label)
    result = _run_runs(
        bar,
        out_path / "runs",
        lambda: run_sweep(
            plan,
            out_path,
            workers=workers,
            scheduler=scheduler,
            dask_local=dask_local,
            progress=bar,
        ),
    )
    files = [p.name for p in result.files]
    if plots:
        from avtflock.viz.sweep_figures import save_sweep_figures

        files += [p.name for p in save_sweep_figures(result)]
    runs = f"{result.n_total} run{'s' * (result.n_total != 1)}"
    out.print(
        f"{runs}: {result.n_run} new, {result.n_skipped} already done ({result.wall_time_s:.1f} s)"
    )
    out.print(f"Results in [bold]{out_path}[/]: {', '.join(files)}", soft_wrap=True)


def _split(option: str, text: str) -> list[str]:
    items = [x.strip() for x in text.split(",")]
    if not all(items):
        _fail(f"{option} {text!r}: expected a comma-separated list without empty items")
    return items


def _floats(option: str, text: str) -> list[float]:
    out = []
    for item in _split(option, text):
        try:
            out.append(float(item))
        except ValueError:
            _fail(f"{option}: {item!r} is not a number (expected e.g. 0.02,0.05,0.1)")
    return out


def _grid_values(text: str) -> list[Any]:
    """``V1,V2,...`` of ``--grid KEY=V1,V2`` as values: a TOML array's items if ``[V1,V2]``
    parses (``true,false``, ``0.02,0.05``, ``[4, 5],[6]``), else the items between commas
    outside brackets, each as a ``--set`` value (bare words as strings)."""
    try:
        return list(tomllib.loads(f"v = [{text}]")["v"])
    except tomllib.TOMLDecodeError:
        pass
    items, depth, start = [], 0, 0
    for i, ch in enumerate(text + ","):
        depth += (ch in "[{") - (ch in "]}")
        if ch == "," and depth <= 0:
            items.append(text[start:i].strip())
            start = i + 1
    if not all(items):
        _fail(f"--grid {text!r}: expected comma-separated values without empty items")
    return [parse_value(item) for item in items]


def _parse_grid(grids: list[str] | None) -> dict[str, list[Any]]:
    """``--grid KEY=V1,V2`` (repeatable) as ``{KEY: [V1, V2]}``, or one line and exit 2."""
    out: dict[str, list[Any]] = {}
    for item in grids or []:
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or not key or not values.strip():
            _fail(f"--grid {item!r}: expected dotted.key=v1,v2, e.g. safety.enabled=true,false")
        if key in out:
            _fail(f"--grid {key}: given twice (one --grid per key, its values comma-separated)")
        out[key] = _grid_values(values.strip())
    return out


_COMPARE_OPTIONS = {
    "estimators:": "--estimators:",
    "seeds:": "--seeds:",
    "noise_levels:": "--noise-levels:",
    "noise_seeds:": "--noise-seeds:",
    "timeseries_seeds:": "--timeseries-seeds:",
    "overrides:": "--set:",
}


def _option_names(message: str) -> str:
    """A :class:`~avtflock.experiments.compare.CompareError` message with the option as typed
    here."""
    for name, option in _COMPARE_OPTIONS.items():
        if message.startswith(name):
            return option + message.removeprefix(name)
    for name, option in (('overrides."', "--set"), ('grid."', "--grid")):
        if message.startswith(name):
            key, _, rest = message.removeprefix(name).partition('"')
            return f"{option} {key}{rest}"
    return message


def compare(
    scenario: Annotated[
        str,
        typer.Argument(help="Built-in scenario name (see `avtflock scenarios`) or a TOML file."),
    ] = "paper",
    estimators: Annotated[
        str,
        typer.Option(help="Comma-separated estimators to compare (default: all)."),
    ] = ",".join(ESTIMATOR_KINDS),
    seeds: Annotated[
        int, typer.Option(help="Seeds 0..N-1, the same for every estimator (same noise).")
    ] = 20,
    out_dir: Annotated[
        str | None,
        typer.Option(
            "--out",
            metavar="DIR",
            help="Output directory (default: results/compare-<scenario>); resumable.",
        ),
    ] = None,
    noise_levels: Annotated[
        str, typer.Option(help="Range-noise σ values in m of the RMSE-vs-noise sweep.")
    ] = "0.02,0.05,0.1",
    noise_seeds: Annotated[
        int | None, typer.Option(help="Seeds per point of the noise sweep (default: --seeds).")
    ] = None,
    timeseries_seeds: Annotated[
        int, typer.Option(help="Seeds averaged in the error-vs-time figure (rerun here).")
    ] = 3,
    sets: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a scenario key: dotted.key=value (repeatable)."),
    ] = None,
    grids: Annotated[
        list[str] | None,
        typer.Option(
            "--grid",
            metavar="KEY=V1,V2",
            help="Cross a scenario key's values with the estimators, e.g. "
            "safety.enabled=true,false: one table row per estimator and value (repeatable: "
            "every combination). The noise sweep and the error figure use the first value.",
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(help="Worker processes (default: all cores; 1: in this process)."),
    ] = None,
) -> None:
    """Run estimators side by side on the same scenario and seeds; tables and figures.

    Writes compare.md, compare.csv, rmse_vs_noise.csv, error_vs_time.png, rmse_vs_noise.png
    and the two sweep directories (estimators/, noise/). Rerun the same command to resume.
    Exit codes: 0 done, 1 a run failed, 2 bad input, 130 interrupted.

    --grid safety.enabled=true,false: each estimator with and without the safety
    filter, one row each; runs with the filter add its columns (closest two robots
    over the run, filter active, infeasible, runs closer than safety.min_distance
    or inside an obstacle).
    """
    from rich.markup import escape

    from avtflock.experiments.compare import load_compare, run_compare, table_cells
    from avtflock.experiments.sweep import SweepError, SweepProgressBar
    from avtflock.viz.compare_figures import save_compare_figures

    if workers is not None and workers < 1:
        _fail(f"--workers: need at least 1 (got {workers})")
    kinds = _split("--estimators", estimators)
    levels = _floats("--noise-levels", noise_levels)
    overrides = _parse_sets(sets)
    grid = _parse_grid(grids)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        try:
            plan = load_compare(
                scenario,
                kinds,
                seeds,
                noise_levels=levels,
                noise_seeds=noise_seeds,
                timeseries_seeds=timeseries_seeds,
                overrides=overrides,
                grid=grid,
            )
        except SweepError as exc:
            _fail(escape(_option_names(str(exc))))
    for message in dict.fromkeys(str(w.message) for w in caught):
        err.print(f"[yellow]warning:[/] {escape(message)}", soft_wrap=True)
    out_path = _kept_dir(out_dir, Path("results") / f"compare-{Path(scenario).stem}")
    cells = len(plan.cells)
    label = (
        f"{len(plan.estimators)} estimators{f' × {cells} grid cells' * bool(grid)} × "
        f"{len(plan.seeds)} seeds, then {len(plan.noise_levels)} σ × {len(plan.noise_seeds)} seeds"
    )
    bar = SweepProgressBar(console=err, description=label)

    def compare() -> CompareResult:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ScenarioWarning)  # already shown
            return run_compare(plan, out_dir=out_path, workers=workers, progress=bar)

    result = _run_runs(bar, out_path, compare)
    files = [*result.files, *save_compare_figures(result)]  # the tables, then the figures
    header, rows = table_cells(result)
    # One column per estimator (and grid cell, its values under the name): fits a terminal
    # better than one column per metric.
    table = Table(title=f"{Path(scenario).stem}: {len(plan.seeds)} seeds, mean ± 95 % CI")
    table.add_column("metric")
    n_keys = 1 + len(plan.grid)
    for r in rows:
        cell = [f"{k}={v}" for k, v in zip(header[1:n_keys], r[1:n_keys], strict=True)]
        table.add_column(escape("\n".join([r[0], *cell])), overflow="fold")
    for j, h in enumerate(header[n_keys:], start=n_keys):
        table.add_row(escape(h), *(escape(r[j]) for r in rows))
    out.print(table)
    out.print(
        f"{result.n_run + result.n_skipped} runs: {result.n_run} new, {result.n_skipped} "
        "already done"
    )
    out.print(
        f"Results in [bold]{escape(str(out_path))}[/]: {', '.join(p.name for p in files)}",
        soft_wrap=True,
    )
