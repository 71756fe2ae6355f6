"""The ``avtflock`` command line: a thin layer over :func:`load_scenario` and :func:`simulate`.

The only place that parses arguments; no computation happens here. Bad input exits with
code 2 and one line on stderr naming the key and what is allowed.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from avtflock.config import (
    ScenarioError,
    ScenarioWarning,
    build_scenario,
    builtin_scenarios,
    load_config,
    parse_value,
    to_toml,
)
from avtflock.results import RunDirectoryError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=False,
    help="Flocking of unicycle robots when some have no GPS (AVT + multilateration).",
    pretty_exceptions_enable=False,
)
err = Console(stderr=True, highlight=False)
out = Console(highlight=False)


def _fail(message: str) -> None:
    err.print(f"[bold red]error:[/] {message}", soft_wrap=True)
    raise typer.Exit(code=2)


def _parse_sets(sets: list[str] | None) -> dict[str, Any]:
    overrides: dict[str, Any] = {}
    for item in sets or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            _fail(f"--set {item!r}: expected dotted.key=value, e.g. flocking.pi.kp_alpha=3")
        overrides[key.strip()] = parse_value(value.strip())
    return overrides


def _load(scenario: str, sets: list[str] | None, extra: dict[str, Any] | None = None):
    overrides = _parse_sets(sets)
    overrides.update(extra or {})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        try:
            cfg = load_config(scenario, overrides)
        except ScenarioError as exc:
            _fail(str(exc))
    for w in caught:
        if issubclass(w.category, ScenarioWarning):
            err.print(f"[yellow]warning:[/] {w.message}", soft_wrap=True)
    return cfg


class _LazyProgress:
    """A progress bar that appears only once a run has taken more than a second."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.start = time.perf_counter()
        self.bar: Progress | None = None
        self.task = None

    def __call__(self, step: int, total: int) -> None:
        if self.bar is None:
            # No bar for short runs, nor when stderr is not a terminal (logs, CI).
            if not err.is_terminal or time.perf_counter() - self.start < 1.0:
                return
            self.bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                TextColumn("{task.percentage:>3.0f}%"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=err,
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=total)
        self.bar.update(self.task, completed=step)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _fmt(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, dict):
        return ", ".join(f"robot {k}: {_fmt(v)}" for k, v in value.items()) or "—"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


HEADLINE = (
    ("position_rmse_m", "position RMSE while GPS-denied [m]"),
    ("position_rmse_all_m", "pooled position RMSE [m]"),
    ("min_interrobot_distance_m", "min inter-robot distance after settling [m]"),
    ("lattice_deviation", "lattice deviation |‖qi−qj‖−d|/d"),
    ("min_obstacle_clearance_m", "min obstacle clearance [m]"),
    ("final_goal_error_m", "final goal error [m]"),
    ("connected_fraction", "connected fraction"),
    ("dead_reckoning_fraction", "dead-reckoning fraction"),
    ("wall_time_s", "simulation wall time [s]"),
)


@app.command()
def run(
    scenario: Annotated[
        str,
        typer.Argument(help="Built-in scenario name (see `avtflock scenarios`) or a TOML file."),
    ] = "paper",
    out_dir: Annotated[
        Path | None,
        typer.Option("--out", help="Run directory (default: results/<scenario>[-<estimator>])."),
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of every random draw.", min=0)] = 0,
    estimator: Annotated[
        str | None, typer.Option(help="Override estimator.kind: avt or raw.")
    ] = None,
    sets: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a scenario key: dotted.key=value (repeatable)."),
    ] = None,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Write the figures.")] = True,
) -> None:
    """Run one simulation; write metrics.json, timeseries.npz, scenario.toml and figures."""
    from avtflock.engine import InitialPlacementError, simulate
    from avtflock.results import save_run

    extra = {"estimator.kind": estimator} if estimator is not None else {}
    cfg = _load(scenario, sets, extra)
    sc = build_scenario(cfg)
    if out_dir is None:
        out_dir = Path("results") / (cfg.name + (f"-{estimator}" if estimator else ""))
    progress = _LazyProgress(f"{cfg.name} ({cfg.estimator.kind}, seed {seed})")
    try:
        result = simulate(sc, seed=seed, progress=progress)
    except InitialPlacementError as exc:
        progress.close()
        _fail(str(exc))
    finally:
        progress.close()
    save_run(result, out_dir)
    files = ["metrics.json", "timeseries.npz", "scenario.toml"]
    if plots:
        from avtflock.plots import save_figures

        files += [p.name for p in save_figures(result, out_dir)]
    m = result.metrics
    table = Table(title=f"{cfg.name} — estimator {m['estimator']}, seed {seed}", show_header=False)
    for key, label in HEADLINE:
        table.add_row(label, _fmt(m.get(key)))
    out.print(table)
    out.print(f"Results in [bold]{out_dir}[/]: {', '.join(files)}")


@app.command()
def scenarios() -> None:
    """List the built-in scenarios."""
    for name, desc in builtin_scenarios().items():
        out.print(f"[bold]{name:<16}[/] {desc}")


@app.command()
def show(
    scenario: Annotated[str, typer.Argument(help="Built-in scenario name or a TOML file.")],
    sets: Annotated[
        list[str] | None, typer.Option("--set", help="Override a key first: dotted.key=value.")
    ] = None,
) -> None:
    """Print the full TOML of a scenario (every key, defaults included) to copy and edit."""
    cfg = _load(scenario, sets)
    sys.stdout.write(to_toml(cfg))


# ---- further commands (animate, report, export, sweep, ...) are added above this line ----


def main() -> None:
    """Entry point of the ``avtflock`` console script."""
    try:
        app()
    except (ScenarioError, RunDirectoryError) as exc:
        err.print(f"[bold red]error:[/] {exc}", soft_wrap=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
