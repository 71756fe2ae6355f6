"""The commands on one run: `run`, `scenarios`, `show`, `animate`, `report`, `export`."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from avtflock.cli._common import _fail, _load, _parse_sets, err, out
from avtflock.cli._options import HostOption, LiveOption, PortOption, SpeedOption
from avtflock.io.config import builtin_scenarios, to_toml
from avtflock.io.rundir import RunDirectoryError
from avtflock.sim.scenario import ESTIMATOR_KINDS

#: Rough cost of the compiled step on one core: a fixed part plus a part per robot (s);
#: ``make bench`` measures 1.5 µs per robot-step at 6 robots, ≈ 1 µs from 1 000 robots up.
_STEP_COST_S = (4e-6, 1.0e-6)
_LONG_RUN_S = 600.0


def _warn_if_long(sc: Any) -> None:
    """Say before it starts that a run will take long, and which keys shorten it (after
    refusing one that cannot fit in memory)."""
    from avtflock.sim.engine import DENSE_MAX_ROBOTS, check_memory

    check_memory(sc, cells=sc.robots.count > DENSE_MAX_ROBOTS)
    seconds = sc.n_steps * (_STEP_COST_S[0] + _STEP_COST_S[1] * sc.robots.count)
    if seconds < _LONG_RUN_S:
        return
    hours = seconds / 3600.0
    took = f"{hours:.1f} h" if hours >= 1 else f"{seconds / 60:.0f} min"
    dt = sc.simulation.dt
    err.print(
        f"[yellow]warning:[/] {sc.n_steps:,} steps of {sc.robots.count:,} robots: roughly {took} "
        f"on one core (simulation.duration / simulation.dt; raise simulation.dt = {dt:g} s "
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
    threads: Annotated[
        str | None,
        typer.Option(
            metavar="N|auto",
            help="Threads of the simulation (simulation.threads): auto (default) uses one "
            "below 1 000 robots, else one or every core, whichever it measures "
            "faster during the run; the results do not depend on it.",
            show_default=False,
        ),
    ] = None,
    live: LiveOption = False,
    speed: SpeedOption = None,
    port: PortOption = None,
    host: HostOption = None,
) -> None:
    """Run one simulation; write metrics.json, timeseries.npz, scenario.toml, figures and
    report.html into a run directory.

    With --live, the run is also served as it is computed over the Foxglove WebSocket
    protocol (the topics of `export --format mcap`, paced at --speed times real time) and
    the URL that opens it in Foxglove is printed first.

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

    live_options = _live_options(live, speed, port, host)
    extra: dict[str, Any] = {"estimator.kind": estimator} if estimator is not None else {}
    if threads is not None:
        extra["simulation.threads"] = _threads_value(threads)
    sc = _load(scenario, sets, extra)
    _warn_if_long(sc)
    if out_dir is None:
        name = _default_run_name(scenario, sc.name, estimator, _parse_sets(sets))
        writer = RunDirectoryWriter(Path("results") / name, numbered=(sc.source, seed))
    else:
        writer = RunDirectoryWriter(out_dir)
    with contextlib.ExitStack() as stack:
        try:  # the directory is checked, locked and staged before anything is simulated
            stage = stack.enter_context(writer).path
        except OutputDirectoryError as exc:
            _fail(escape(f"--out {exc}" if out_dir is not None else str(exc)))
        progress = _LazyProgress(f"{sc.name} ({sc.estimator.kind}, seed {seed})")
        try:
            if live_options is None:
                result = simulate(sc, seed=seed, progress=progress)
            else:
                result = _serve_live(sc, seed, live_options, stack, progress)
        except InitialPlacementError as exc:
            progress.close()
            _fail(str(exc))
        finally:
            progress.close()
        write_run_files(result, stage)
        files = ["metrics.json", "timeseries.npz", "scenario.toml"]
        if plots:
            from avtflock.viz.run_figures import save_figures

            with _LazyProgress("figures") as bar:  # one phase label at a time
                files += [p.name for p in save_figures(result, stage, progress=bar)]
        with _LazyProgress("report") as bar:
            files.append(_write_report(result, stage, figures=plots, progress=bar))
    # Only here, the run directory has been swapped in.
    m = result.metrics
    table = Table(title=f"{sc.name} — estimator {m['estimator']}, seed {seed}", show_header=False)
    for key, label in HEADLINE:
        table.add_row(label, _fmt(m.get(key)))
    out.print(table)
    out.print(
        f"Results in [bold]{escape(str(writer.target))}[/]: {', '.join(files)}", soft_wrap=True
    )


def _threads_value(text: str) -> int | str:
    """``--threads``' value as the scenario key takes it (validated there)."""
    text = text.strip()
    return int(text) if text.lstrip("+-").isdigit() else text


def _live_options(
    live: bool, speed: str | None, port: int | None, host: str | None
) -> tuple[float, int, str] | None:
    """The live view's (speed, port, host) of `run --live`, checked before anything runs;
    None without --live (then nothing of the live view is imported)."""
    if not live:
        options = (("speed", speed), ("port", port), ("host", host))
        given = [f"--{k}" for k, v in options if v is not None]
        if given:
            _fail(f"{', '.join(given)}: only with --live (the live view's options)")
        return None
    import importlib.util

    from rich.markup import escape

    from avtflock.io.live import DEFAULT_HOST, DEFAULT_PORT, LiveViewError, parse_speed

    try:
        pace = parse_speed(speed if speed is not None else 1.0)
    except LiveViewError as exc:
        _fail(escape(str(exc)))
    if importlib.util.find_spec("foxglove") is None:
        _fail('--live needs the foxglove-sdk package: pip install "avtflock[live]"')
    return pace, DEFAULT_PORT if port is None else port, host or DEFAULT_HOST


def _serve_live(
    sc: Any,
    seed: int,
    options: tuple[float, int, str],
    stack: contextlib.ExitStack,
    progress: Callable[[int, int], None],
) -> Any:
    """`run --live`: start the server (closed with ``stack``, after the run directory is
    written), print its URL, and run while serving."""
    from rich.markup import escape

    from avtflock.io.live import LivePortError, LiveView, run_live, speed_text

    speed, port, host = options
    try:
        view = LiveView(sc, host=host, port=port, name=f"avtflock {sc.name} (seed {seed})")
    except LivePortError as exc:
        _fail(escape(str(exc)))
    stack.enter_context(view)
    out.print(
        f"Live view on {escape(view.ws_url)} ({speed_text(speed)}); open in Foxglove: "
        f"{escape(view.url)}",
        soft_wrap=True,
    )
    return run_live(sc, seed, speed=speed, view=view, progress=progress)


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


def scenarios() -> None:
    """List the built-in scenarios."""
    for name, desc in builtin_scenarios().items():
        out.print(f"[bold]{name:<16}[/] {desc}")


def show(
    scenario: Annotated[str, typer.Argument(help="Built-in scenario name or a TOML file.")],
    sets: Annotated[
        list[str] | None, typer.Option("--set", help="Override a key first: dotted.key=value.")
    ] = None,
) -> None:
    """Print the full TOML of a scenario (every key, defaults included) to copy and edit."""
    sys.stdout.write(to_toml(_load(scenario, sets)))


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


def export(
    run_dir: Annotated[
        Path,
        typer.Argument(help="A run directory written by `avtflock run` (rosbag2: or `replay`)."),
    ],
    fmt: Annotated[
        str,
        typer.Option(
            "--format",
            help="csv (one tidy file per signal), mcap (Foxglove), rangelog (for `avtflock "
            "replay`; needs simulation.record_dt = simulation.dt) or rosbag2 (a ROS 2 bag "
            "directory; needs the rosbags package).",
        ),
    ] = "csv",
    out_dir: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="Output directory (default: RUN_DIR/export, RUN_DIR/rangelog, RUN_DIR/rosbag2).",
        ),
    ] = None,
) -> None:
    """Export a run as tidy CSV files, an MCAP file (topics per robot, for Foxglove), a
    range log (ranges, odometry, GPS fixes and truth, replayable with `avtflock replay`) or a
    ROS 2 bag (standard messages, CDR in MCAP; a replay's estimates too)."""
    from rich.markup import escape

    from avtflock.io.export import MCAP_FILE, export_csv, export_mcap, export_rangelog

    if fmt not in ("csv", "mcap", "rangelog", "rosbag2"):
        _fail(escape(f"--format {fmt!r}: must be one of csv, mcap, rangelog, rosbag2"))
    default = run_dir / {"rangelog": "rangelog", "rosbag2": "rosbag2"}.get(fmt, "export")
    target = out_dir if out_dir is not None else default
    if fmt == "rosbag2":  # its own reading: a run or a replay directory
        from avtflock.errors import InputError
        from avtflock.io.rosbag2 import export_rosbag2

        try:
            bag = export_rosbag2(run_dir, target)
        except InputError as exc:
            _fail(escape(str(exc)))
        except OSError as exc:
            _fail(escape(f"{target}: {exc.strerror or exc}"))
        names = sorted(p.name for p in bag.iterdir())
        out.print(f"Wrote in [bold]{escape(str(bag))}[/]: {', '.join(names)}", soft_wrap=True)
        return
    result = _run_dir_result(run_dir)
    try:
        if fmt == "csv":
            paths = export_csv(result, target)
        elif fmt == "rangelog":
            paths = export_rangelog(result, target)
        else:
            paths = [export_mcap(result, target / MCAP_FILE)]
    except OSError as exc:
        _fail(escape(f"{target}: {exc.strerror or exc}"))
    out.print(f"Wrote in [bold]{escape(str(target))}[/]: {', '.join(p.name for p in paths)}")
