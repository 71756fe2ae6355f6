"""The ``avtflock`` command line: a thin layer over :func:`load_scenario` and :func:`simulate`.

The only place that parses arguments; no computation happens here. Bad input exits with
code 2 and one line on stderr naming the key and what is allowed.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from avtflock.errors import InputError
from avtflock.io.config import (
    ScenarioError,
    ScenarioWarning,
    build_scenario,
    builtin_scenarios,
    load_config,
    parse_value,
    to_toml,
)
from avtflock.io.rundir import RunDirectoryError
from avtflock.sim.scenario import ESTIMATOR_KINDS

if TYPE_CHECKING:  # the sweep machinery is imported when a command needs it
    from avtflock.experiments.compare import CompareResult
    from avtflock.experiments.sweep import SweepProgressBar

T = TypeVar("T")

# Above 64 robots the compiled engine runs on every core through OpenMP (numba's "omp"
# layer), whose threads by default spin while they wait at the end of each parallel loop. On
# a machine whose cores are busy with other work that spinning made a 10 000-robot simulation
# about three times slower (69 s instead of 23 s, README "Large swarms and speed"): waiting
# threads sleep instead. Results do not depend on it; OMP_WAIT_POLICY=active in the
# environment keeps the spinning. Set before the engine first runs in parallel (OpenMP reads
# it when it starts), and inherited by worker processes.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

app = typer.Typer(
    add_completion=False,
    no_args_is_help=False,
    help="Flocking of unicycle robots when some have no GPS: range-only localisation (AVT, "
    "moving filters, Kalman filters, EKF) and the paper's PI flocking.",
    pretty_exceptions_enable=False,
)
err = Console(stderr=True, highlight=False)
out = Console(highlight=False)


def _fail(message: str) -> None:
    """One line on stderr (user input with newlines in it included), exit code 2."""
    err.print(f"[bold red]error:[/] {_one_line(message)}", soft_wrap=True)
    raise typer.Exit(code=2)


def _run_runs(bar: SweepProgressBar, kept_in: Path, work: Callable[[], T]) -> T:
    """Run a sweep-like job under its progress bar and turn its failures into exit codes:
    bad input 2 (one line), a failed run 1, Ctrl-C 130 — saying where finished runs are kept."""
    from rich.markup import escape

    from avtflock.experiments.sweep import SweepError, SweepInterrupted, SweepRunError

    try:
        return work()
    except SweepError as exc:
        bar.close()
        _fail(escape(str(exc)))
    except SweepInterrupted as exc:
        bar.close()
        _STATE["interrupt_reported"] = True
        err.print(
            f"[bold yellow]interrupted:[/] {exc.done} of {exc.total} runs done, kept in "
            f"{escape(str(kept_in))}; rerun the same command to resume",
            soft_wrap=True,
        )
        raise typer.Exit(code=130) from None
    except SweepRunError as exc:
        bar.close()
        err.print(f"[bold red]error:[/] {escape(str(exc))}; finished runs are kept", soft_wrap=True)
        raise typer.Exit(code=1) from None
    finally:
        bar.close()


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


#: Rough cost of the compiled step on one core: a fixed part plus a part per robot (s);
#: ``make bench`` measures 1.5 µs per robot-step at 6 robots, ≈ 1 µs from 1 000 robots up.
_STEP_COST_S = (4e-6, 1.0e-6)
_LONG_RUN_S = 600.0


def _warn_if_long(sc: Any) -> None:
    """Say before it starts that a run will take long, and which keys shorten it (after
    refusing one that cannot fit in memory)."""
    from avtflock.sim.engine import DENSE_MAX_ROBOTS, check_memory

    check_memory(sc, cells=sc.n_robots > DENSE_MAX_ROBOTS)
    seconds = sc.n_steps * (_STEP_COST_S[0] + _STEP_COST_S[1] * sc.n_robots)
    if seconds < _LONG_RUN_S:
        return
    hours = seconds / 3600.0
    took = f"{hours:.1f} h" if hours >= 1 else f"{seconds / 60:.0f} min"
    err.print(
        f"[yellow]warning:[/] {sc.n_steps:,} steps of {sc.n_robots:,} robots: roughly {took} "
        f"on one core (simulation.duration / simulation.dt; raise simulation.dt = {sc.dt:g} s "
        "or shorten simulation.duration to make it faster)",
        soft_wrap=True,
    )


class _LazyProgress:
    """A progress bar that appears only once a run has taken more than a second."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.start = time.perf_counter()
        self.bar: Progress | None = None
        self.task = None

    #: When stderr is not a terminal (logs, CI, a pipe): a plain line this often, in s.
    LOG_EVERY_S = 60.0

    def __call__(self, step: int, total: int) -> None:
        if self.bar is None:
            elapsed = time.perf_counter() - self.start
            if not err.is_terminal:  # no bar in logs; a line a minute on long work
                if elapsed >= getattr(self, "next_line", self.LOG_EVERY_S) and total:
                    self.next_line = elapsed + self.LOG_EVERY_S
                    left = elapsed * (total - step) / max(step, 1)
                    err.print(
                        f"{self.label}: {100 * step / total:.0f} % ({step:,} of {total:,}), "
                        f"{elapsed / 60:.1f} min so far, about {left / 60:.1f} min left",
                        soft_wrap=True,
                        highlight=False,
                    )
                return
            if elapsed < 1.0:  # no bar for short work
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

    def __enter__(self) -> _LazyProgress:
        self.start = time.perf_counter()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


#: Per-robot values listed in the terminal table; more are summarised (all in metrics.json).
MAX_LISTED_ROBOTS = 6


def _fmt(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, dict):
        if len(value) > MAX_LISTED_ROBOTS:  # a swarm: its spread, not a page of numbers
            nums = sorted(v for v in value.values() if isinstance(v, int | float))
            spread = f", median {_fmt(nums[len(nums) // 2])}, max {_fmt(nums[-1])}" if nums else ""
            count = f"{len(value):,}".replace(",", " ")
            return f"{count} robots{spread} (each in metrics.json)"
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
        str | None,
        typer.Option(
            "--out",
            metavar="DIR",
            help="Run directory, replaced as a whole; must be absent, empty or an earlier run "
            "(default: results/<name>[-<estimator>][-<hash of the --set values>], numbered "
            "-2, -3, … rather than replace a different run).",
            show_default=False,
        ),
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of every random draw.", min=0)] = 0,
    estimator: Annotated[
        str | None,
        typer.Option(help=f"Override estimator.kind: one of {', '.join(ESTIMATOR_KINDS)}."),
    ] = None,
    sets: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a scenario key: dotted.key=value (repeatable)."),
    ] = None,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Write the figures.")] = True,
) -> None:
    """Run one simulation; write metrics.json, timeseries.npz, scenario.toml, figures and
    report.html into a run directory.

    The run directory is written all or nothing: built in a hidden temporary directory next to
    it and swapped in at the end, so Ctrl-C or an error leaves the previous one as it was, and
    it then holds only what this run wrote. One run at a time writes a directory (another one
    exits with 2). Default directory: results/NAME, NAME the built-in scenario or the TOML
    file's name without .toml (a run directory's scenario.toml: that directory's name), plus
    -ESTIMATOR with --estimator and -HASH (8 hex digits of the --set values) with --set. If
    that directory holds a different run (another scenario.toml or seed), NAME-2, NAME-3, …
    is used instead, the first that is free or holds this very run (which is replaced).
    """
    from rich.markup import escape

    from avtflock.io.rundir import write_run_files
    from avtflock.io.staging import OutputDirectoryError, RunDirectoryWriter
    from avtflock.sim.engine import InitialPlacementError, simulate

    extra = {"estimator.kind": estimator} if estimator is not None else {}
    cfg = _load(scenario, sets, extra)
    sc = build_scenario(cfg)
    _warn_if_long(sc)
    if out_dir is None:
        name = _default_run_name(scenario, cfg.name, estimator, _parse_sets(sets))
        writer = RunDirectoryWriter(Path("results") / name, numbered=(sc.source, seed))
    else:
        writer = RunDirectoryWriter(out_dir)
    with contextlib.ExitStack() as stack:
        try:  # the directory is checked, locked and staged before anything is simulated
            stage = stack.enter_context(writer).path
        except OutputDirectoryError as exc:
            _fail(escape(f"--out {exc}" if out_dir is not None else str(exc)))
        progress = _LazyProgress(f"{cfg.name} ({cfg.estimator.kind}, seed {seed})")
        try:
            result = simulate(sc, seed=seed, progress=progress)
        except InitialPlacementError as exc:
            progress.close()
            _fail(str(exc))
        finally:
            progress.close()
        write_run_files(result, stage)
        files = ["metrics.json", "timeseries.npz", "scenario.toml"]
        if plots:
            from avtflock.viz.plots import save_figures

            with _LazyProgress("figures") as bar:  # one phase label at a time
                files += [p.name for p in save_figures(result, stage, progress=bar)]
        with _LazyProgress("report") as bar:
            files.append(_write_report(result, stage, figures=plots, progress=bar))
    # Only here, the run directory has been swapped in.
    m = result.metrics
    table = Table(title=f"{cfg.name} — estimator {m['estimator']}, seed {seed}", show_header=False)
    for key, label in HEADLINE:
        table.add_row(label, _fmt(m.get(key)))
    out.print(table)
    out.print(
        f"Results in [bold]{escape(str(writer.target))}[/]: {', '.join(files)}", soft_wrap=True
    )


def _default_run_name(
    scenario: str, name: str, estimator: str | None, overrides: dict[str, Any]
) -> str:
    """The default run directory name of `run` (its docstring): the built-in name or the
    file's stem, ``-<estimator>``, ``-<8 hex digits of the sorted --set values>``."""
    import hashlib
    import json
    import re

    if scenario in builtin_scenarios():
        base = scenario
    else:
        path = Path(scenario)
        base = path.resolve().parent.name if path.name == "scenario.toml" else path.stem
        # Whatever the file is called, the directory name stays one safe path component.
        base = re.sub(r"[^A-Za-z0-9._-]+", "-", base).lstrip("._-")[:80] or name
    if estimator:
        base += f"-{estimator}"
    if overrides:
        text = json.dumps(overrides, sort_keys=True, default=str, ensure_ascii=True)
        base += "-" + hashlib.sha256(text.encode()).hexdigest()[:8]
    return base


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


@app.command()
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
        from avtflock.viz.plots import save_sweep_figures

        files += [p.name for p in save_sweep_figures(result)]
    runs = f"{result.n_total} run{'s' * (result.n_total != 1)}"
    out.print(
        f"{runs}: {result.n_run} new, {result.n_skipped} already done ({result.wall_time_s:.1f} s)"
    )
    out.print(f"Results in [bold]{out_path}[/]: {', '.join(files)}", soft_wrap=True)


def _run_dir_result(run_dir: Path):
    """The run in ``run_dir``, or one line on stderr and exit code 2."""
    from rich.markup import escape

    from avtflock.io.rundir import load_run

    try:
        return load_run(run_dir)
    except RunDirectoryError as exc:
        _fail(escape(str(exc)))


def _write_report(
    result: Any,
    out_dir: Path,
    figures: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> str:
    """Write ``report.html`` of a run into ``out_dir``; returns the file name (for `run`)."""
    from avtflock.viz.report import write_report

    return write_report(result, out_dir, figures=figures, progress=progress).name


@app.command()
def animate(
    run_dir: Annotated[Path, typer.Argument(help="A run directory written by `avtflock run`.")],
    fmt: Annotated[
        str | None,
        typer.Option("--format", help="mp4 or gif (default: from --out, else mp4)."),
    ] = None,
    fps: Annotated[float, typer.Option(help="Frames per second of the video.")] = 20.0,
    speed: Annotated[
        float, typer.Option(help="Simulated seconds per second of video (20 = 20× real time).")
    ] = 20.0,
    out_file: Annotated[
        Path | None,
        typer.Option("--out", help="Video file (default: RUN_DIR/animation.mp4 or .gif)."),
    ] = None,
) -> None:
    """Make a video of a run: robots, estimates, links, obstacles, reference, clock, events."""
    from rich.markup import escape

    from avtflock.viz.animate import AnimationError, check_options, video_format
    from avtflock.viz.animate import animate as make_video

    try:
        kind = video_format(out_file, fmt)
        check_options(fps, speed, kind)
    except AnimationError as exc:
        _fail(escape(str(exc)))
    result = _run_dir_result(run_dir)
    if out_file is None:
        out_file = run_dir / f"animation.{kind}"
    progress = _LazyProgress(f"animating {run_dir}")
    try:
        info = make_video(result, out_file, fps=fps, speed=speed, fmt=kind, progress=progress)
    except AnimationError as exc:
        progress.close()
        _fail(escape(str(exc)))
    except OSError as exc:
        progress.close()
        _fail(escape(f"{out_file}: {exc.strerror or exc}"))
    finally:
        progress.close()
    out.print(
        f"Wrote [bold]{escape(str(info.path))}[/]: {info.n_frames} frames "
        f"({info.duration_s:.1f} s at {info.fps:g} fps, {info.speed:g}× real time), "
        f"{info.size[0]}×{info.size[1]}, made in {info.wall_time_s:.1f} s"
    )


@app.command()
def report(
    run_dir: Annotated[Path, typer.Argument(help="A run directory written by `avtflock run`.")],
    out_file: Annotated[
        Path | None, typer.Option("--out", help="HTML file (default: RUN_DIR/report.html).")
    ] = None,
) -> None:
    """(Re)make the self-contained HTML report of a run (metrics, figures, trajectory view)."""
    from rich.markup import escape

    from avtflock.viz.report import write_report

    result = _run_dir_result(run_dir)
    try:
        with _LazyProgress("report") as bar:
            path = write_report(result, run_dir, out_file, progress=bar)
    except OSError as exc:
        _fail(escape(f"{out_file or run_dir}: {exc.strerror or exc}"))
    out.print(f"Wrote [bold]{escape(str(path))}[/] ({path.stat().st_size / 1e6:.1f} MB)")


@app.command()
def export(
    run_dir: Annotated[Path, typer.Argument(help="A run directory written by `avtflock run`.")],
    fmt: Annotated[
        str, typer.Option("--format", help="csv (one tidy file per signal) or mcap (Foxglove).")
    ] = "csv",
    out_dir: Annotated[
        Path | None, typer.Option("--out", help="Output directory (default: RUN_DIR/export).")
    ] = None,
) -> None:
    """Export a run as tidy CSV files or as an MCAP file (topics per robot, for Foxglove)."""
    from rich.markup import escape

    from avtflock.io.export import MCAP_FILE, export_csv, export_mcap

    if fmt not in ("csv", "mcap"):
        _fail(escape(f"--format {fmt!r}: must be one of csv, mcap"))
    result = _run_dir_result(run_dir)
    target = out_dir if out_dir is not None else run_dir / "export"
    try:
        if fmt == "csv":
            paths = export_csv(result, target)
        else:
            paths = [export_mcap(result, target / MCAP_FILE)]
    except OSError as exc:
        _fail(escape(f"{target}: {exc.strerror or exc}"))
    out.print(f"Wrote in [bold]{escape(str(target))}[/]: {', '.join(p.name for p in paths)}")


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


_COMPARE_OPTIONS = {
    "estimators:": "--estimators:",
    "seeds:": "--seeds:",
    "noise_levels:": "--noise-levels:",
    "noise_seeds:": "--noise-seeds:",
    "timeseries_seeds:": "--timeseries-seeds:",
    "overrides:": "--set:",
}


def _option_names(message: str) -> str:
    """A :class:`~avtflock.experiments.compare.CompareError` message with the option as typed here."""
    for name, option in _COMPARE_OPTIONS.items():
        if message.startswith(name):
            return option + message.removeprefix(name)
    if message.startswith('overrides."'):
        key, _, rest = message.removeprefix('overrides."').partition('"')
        return f"--set {key}{rest}"
    return message


@app.command()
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
    workers: Annotated[
        int | None,
        typer.Option(help="Worker processes (default: all cores; 1: in this process)."),
    ] = None,
) -> None:
    """Run estimators side by side on the same scenario and seeds; tables and figures.

    Writes compare.md, compare.csv, rmse_vs_noise.csv, error_vs_time.png, rmse_vs_noise.png
    and the two sweep directories (estimators/, noise/). Rerun the same command to resume.
    Exit codes: 0 done, 1 a run failed, 2 bad input, 130 interrupted.
    """
    from rich.markup import escape

    from avtflock.experiments.compare import load_compare, run_compare, table_cells
    from avtflock.experiments.sweep import SweepError, SweepProgressBar

    if workers is not None and workers < 1:
        _fail(f"--workers: need at least 1 (got {workers})")
    kinds = _split("--estimators", estimators)
    levels = _floats("--noise-levels", noise_levels)
    overrides = _parse_sets(sets)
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
            )
        except SweepError as exc:
            _fail(escape(_option_names(str(exc))))
    for message in dict.fromkeys(str(w.message) for w in caught):
        err.print(f"[yellow]warning:[/] {escape(message)}", soft_wrap=True)
    out_path = _kept_dir(out_dir, Path("results") / f"compare-{Path(scenario).stem}")
    label = (
        f"{len(plan.estimators)} estimators × {len(plan.seeds)} seeds, then "
        f"{len(plan.noise_levels)} σ × {len(plan.noise_seeds)} seeds"
    )
    bar = SweepProgressBar(console=err, description=label)

    def compare() -> CompareResult:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ScenarioWarning)  # already shown
            return run_compare(plan, out_dir=out_path, workers=workers, progress=bar)

    result = _run_runs(bar, out_path, compare)
    header, rows = table_cells(result)
    # One column per estimator: fits a terminal better than one column per metric.
    table = Table(title=f"{Path(scenario).stem}: {len(plan.seeds)} seeds, mean ± 95 % CI")
    table.add_column("metric")
    for r in rows:
        table.add_column(escape(r[0]), overflow="fold")
    for j, h in enumerate(header[1:], start=1):
        table.add_row(escape(h), *(escape(r[j]) for r in rows))
    out.print(table)
    out.print(
        f"{result.n_run + result.n_skipped} runs: {result.n_run} new, {result.n_skipped} "
        "already done"
    )
    out.print(
        f"Results in [bold]{escape(str(out_path))}[/]: {', '.join(p.name for p in result.files)}",
        soft_wrap=True,
    )


# ---- further commands (animate, report, export, sweep, ...) are added above this line ----


_STATE = {"interrupt_reported": False}


def _say_interrupted() -> None:
    err.print("[bold yellow]interrupted[/] (Ctrl-C); no half-written output was kept")


def _log_internal_error(exc: BaseException) -> Path | None:
    """Write the traceback of an unexpected exception to a log file; its path (None if even
    that fails). ``AVTFLOCK_LOG_DIR`` chooses the directory (default: the temp directory)."""
    import os
    import tempfile
    import traceback

    folder = Path(os.environ.get("AVTFLOCK_LOG_DIR") or Path(tempfile.gettempdir()) / "avtflock")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"internal-error-{stamp}-{os.getpid()}.log"
        text = "".join(traceback.format_exception(exc))
        path.write_text(f"avtflock {' '.join(sys.argv[1:])}\n\n{text}")
        return path
    except OSError:
        return None


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _error_boundary(exc: BaseException) -> int:
    """The exit code of an exception that left a command, after saying it in one line.

    Expected failures (bad input, unreadable or unwritable paths, a full disk, memory) exit
    with 2; Ctrl-C with 130; anything else is an internal error: one line saying where the
    traceback was logged, exit 1. ``AVTFLOCK_DEBUG=1`` re-raises instead (for developers).
    """
    import errno
    import os

    from rich.markup import escape

    def say(kind: str, message: str) -> None:
        err.print(f"[bold red]{kind}:[/] {escape(_one_line(message))}", soft_wrap=True)

    if isinstance(exc, typer.Abort) and isinstance(exc.__context__, EOFError | KeyboardInterrupt):
        exc = exc.__context__  # click turns both into Abort; an EOFError is not a Ctrl-C
    if isinstance(exc, KeyboardInterrupt | typer.Abort):
        _say_interrupted()
        return 130
    if os.environ.get("AVTFLOCK_DEBUG"):
        raise exc
    if isinstance(exc, InputError):
        say("error", str(exc))
        return 2
    if isinstance(exc, MemoryError):
        say(
            "error",
            "out of memory; shorten simulation.duration, raise simulation.record_dt or use "
            "fewer robots (robots.count)",
        )
        return 2
    if isinstance(exc, OSError):
        where = exc.filename if exc.filename is not None else "output"
        reason = exc.strerror or str(exc)
        if exc.errno == errno.ENOSPC:
            reason = "no space left on the device"
        say("error", f"{where}: {reason}")
        return 2
    if getattr(exc, "exit_code", None) == 2 and hasattr(exc, "format_message"):
        # click's UsageError family (vendored by typer): exit code 2 and format_message().
        ctx = getattr(exc, "ctx", None)
        where = f"avtflock {ctx.info_name}: " if ctx is not None and ctx.info_name else ""
        say("error", f"{where}{exc.format_message()} (see --help)")
        return 2
    log = _log_internal_error(exc)
    kept = f"; the traceback is in {log}" if log else ""
    say(
        "internal error",
        f"{type(exc).__name__}: {exc}{kept} (a bug in avtflock: please report it with that file)",
    )
    return 1


def main() -> None:
    """Entry point of the ``avtflock`` console script: every command runs inside one error
    boundary (:func:`_error_boundary`), so no failure prints a bare traceback.

    Exit codes: 0 done, 1 a run failed or an internal error, 2 bad input (one line naming
    the key, file or option), 130 interrupted.
    """
    try:
        code = app(standalone_mode=False)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except BaseException as exc:  # noqa: BLE001 — this is the boundary
        if isinstance(exc, SystemExit):
            raise
        sys.exit(_error_boundary(exc))
    if code == 130 and not _STATE["interrupt_reported"]:  # typer turns Ctrl-C into Exit(130)
        _say_interrupted()
    if isinstance(code, int) and code:
        sys.exit(code)


if __name__ == "__main__":
    main()
