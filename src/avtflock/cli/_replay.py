"""The `replay` command: the registry's estimators on a recorded range log."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Annotated

import typer

from avtflock.cli._common import _fail, _parse_sets, err, out
from avtflock.cli._options import LogArgument, TruthOption, print_notes

#: Keys a replay may set besides the scenario tree's (none yet: the estimators' keys are it).
_ALL = "all"


def _kinds(estimator: str | None, estimators: str | None) -> list[str]:
    from avtflock.experiments.replay import REPLAY_KINDS

    if estimator is not None and estimators is not None:
        _fail("--estimator and --estimators: give one of them")
    text = estimator if estimator is not None else (estimators or _ALL)
    if text.strip() == _ALL:
        return list(REPLAY_KINDS)
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    option = "--estimator" if estimator is not None else "--estimators"
    if not kinds:
        _fail(f"{option}: give at least one of {', '.join(REPLAY_KINDS)}")
    for k in kinds:
        if k not in REPLAY_KINDS:
            _fail(f"{option} {k!r}: must be one of {', '.join(REPLAY_KINDS)} (or all)")
    if estimator is not None and len(kinds) != 1:
        _fail("--estimator takes one kind; use --estimators a,b,… for several")
    return list(dict.fromkeys(kinds))


def replay(
    log_path: LogArgument,
    estimator: Annotated[
        str | None, typer.Option(help="One estimator kind (see `avtflock scenarios`).")
    ] = None,
    estimators: Annotated[
        str | None, typer.Option(help="all (default) or a comma-separated list of kinds.")
    ] = None,
    sets: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="Override an estimator key: dotted.key=value (repeatable), e.g. "
            "estimator.avt.delta_max=0.1.",
        ),  # fmt: skip
    ] = None,
    scenario: Annotated[
        str, typer.Option(help="Scenario whose estimator parameters are the base.")
    ] = "paper",
    log_defaults: Annotated[
        bool,
        typer.Option(
            "--log-defaults/--no-log-defaults",
            help="Pick reset_after, AVT Δ_max/tolerance, EKF noise from the log's rates, "
            "speeds and stated variances (never its truth) for keys not --set.",
        ),
    ] = True,
    truth: TruthOption = None,
    v_scale: Annotated[
        float,
        typer.Option(
            help="Odometry calibration: multiply the log's speeds by this (see "
            "`avtflock fit-sensor`; labelled as fitted on truth)."
        ),
    ] = 1.0,
    omega_scale: Annotated[
        float,
        typer.Option(
            help="Odometry calibration: multiply the log's turn rates by this "
            "(negative: left and right wheels swapped)."
        ),
    ] = 1.0,
    score_from: Annotated[
        float,
        typer.Option(help="Score only from this time on, s (e.g. after a calibration window)."),
    ] = float("-inf"),
    out_dir: Annotated[
        str | None,
        typer.Option("--out", metavar="DIR", help="Run directory (default: results/replay-<log>)."),
    ] = None,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Write the figures.")] = True,
) -> None:
    """Replay estimators on a recorded range log (on its own time stamps, through the engine's
    kernels) and score them against its truth.

    Writes metrics.json (per estimator and robot: RMSE, median, p95, max error; per link:
    range bias, σ, MAD, outlier fraction), estimates.csv, trajectory.png, error.png,
    residuals.png and, for several estimators, compare.csv, compare.md and compare.png.
    """
    from rich.markup import escape
    from rich.table import Table

    from avtflock.experiments import replay as rp
    from avtflock.io.config import ScenarioError, ScenarioWarning
    from avtflock.io.rangelog import load_log
    from avtflock.io.staging import run_directory

    kinds = _kinds(estimator, estimators)
    overrides = _parse_sets(sets)
    if math.isnan(score_from):
        _fail("--score-from nan: must be a time in s (or -inf: score everything)")
    for name, value in (("--v-scale", v_scale), ("--omega-scale", omega_scale)):
        if not math.isfinite(value) or value == 0.0:
            _fail(f"{name} {value!r}: must be a finite number other than 0")
    log = load_log(log_path, truth=truth)
    labels = []
    if v_scale != 1.0 or omega_scale != 1.0:
        log = rp.calibrated(log, v_scale, omega_scale)
        labels.append(
            f"odometry calibrated: v × {v_scale:g}, ω × {omega_scale:g} (fitted on the truth)"
        )
    if math.isfinite(score_from):
        labels.append(f"scored from t = {score_from:g} s on")
    prepared = rp.prepare(log)
    scenarios = {}
    chosen = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        for kind in kinds:
            try:
                scenarios[kind], chosen[kind] = rp.scenario_for(
                    log, prepared, kind, scenario, overrides, use_log_defaults=log_defaults
                )
            except ScenarioError as exc:
                _fail(str(exc))
    for message in dict.fromkeys(str(w.message) for w in caught):
        if "is not well below sensors.range.noise_std" not in message:  # paper's σ, not the log's
            err.print(f"[yellow]warning:[/] {escape(message)}", soft_wrap=True)
    print_notes((*log.notes, *prepared.notes))
    if not log.has_truth:
        print_notes(["no truth in the log: no error metrics"])
    picked = {k: v for c in chosen.values() for k, v in c.items()}
    if picked:
        shown = ", ".join(
            f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
            for k, v in sorted(picked.items())
        )
        err.print(f"log defaults (from its rates and speeds): {escape(shown)}", soft_wrap=True)
    results = []
    with err.status(f"replaying {prepared.n_readings} readings …"):
        for kind in kinds:
            results.append(rp.replay_log(log, scenarios[kind], prepared))
    scores = {r.estimator: rp.score(log, r, t_from=score_from) for r in results}
    links = rp.link_residuals(log)
    target = (
        Path(out_dir)
        if out_dir is not None
        else Path("results")
        / ("replay-" + (log_path.stem if log_path.is_file() else log_path.name))
    )
    with run_directory(target) as stage:
        files, errors, rows = rp.write_replay(
            stage, log, prepared, results, scores, links, chosen, labels
        )
        if plots:
            files += _figures(stage, log, results, links, errors, rows)
    table = Table(title=f"{escape(log_path.name)}: {prepared.n_readings} range readings")
    for col in ("estimator", "RMSE (m)", "p95 (m)", "max (m)", "µs/reading"):
        table.add_column(col, justify="left" if col == "estimator" else "right")
    for row in rows:
        table.add_row(
            row["estimator"], *(_fmt(row[k]) for k in ("position_rmse_m", "p95_error_m",
                                                       "max_error_m")),
            f"{row['us_per_reading']:.2f}",
        )  # fmt: skip
    out.print(table)
    for label in labels:
        out.print(f"[bold]{escape(label)}[/]")
    out.print(
        f"Results in [bold]{escape(str(target))}[/]: {', '.join(p.name for p in files)}",
        soft_wrap=True,
    )


def _fmt(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{x:.3f}"


def _figures(stage: Path, log, results, links, errors, rows) -> list[Path]:
    from avtflock.viz import replay_figures as rf

    title = Path(log.source).name
    truth = (log.truth_t, log.truth_robot, log.truth_xy) if log.has_truth else None
    est = {r.estimator: (r.t, r.robot, r.xy) for r in results}
    files = [rf.trajectory_figure(stage / "trajectory.png", est, truth, log.anchors(), title)]
    if log.has_truth:
        series = {r.estimator: (r.t, r.robot, errors[r.estimator]) for r in results}
        files.append(rf.error_figure(stage / "error.png", series, title))
    residual = {}
    for key, d in links.items():
        robot, peer = key.split("->")
        residual[f"robot {robot} → {peer}"] = (d["t"], d["residual"])
    files.append(rf.residual_figure(stage / "residuals.png", residual, title))
    if len(results) > 1:
        files.append(rf.replay_compare_figure(stage / "compare.png", rows, title))
    return files
