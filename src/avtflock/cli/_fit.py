"""The `fit-sensor` command: the simulator's sensor model estimated from a log with truth."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from avtflock.cli._common import _fail, err, out
from avtflock.cli._options import LogWithTruthArgument, TruthOption, print_notes


def fit_sensor(
    log_path: LogWithTruthArgument,
    truth: TruthOption = None,
    t_from: Annotated[
        float, typer.Option("--from", metavar="S", help="Fit on readings from this time on, s.")
    ] = -math.inf,
    t_to: Annotated[
        float, typer.Option("--to", metavar="S", help="Fit on readings up to this time, s.")
    ] = math.inf,
    out_file: Annotated[
        Path | None,
        typer.Option("--out", metavar="FILE.toml", help="Also write the TOML block to this file."),
    ] = None,
) -> None:
    """Estimate the range and odometry model (sensors.range, sensors.odometry) from a log with
    ground truth, as a TOML block to paste into a scenario.

    Range bias (per link), noise σ, tails, outliers, resolution, rate and schedule from the
    range residuals; odometry noise, turn-rate bias and a calibration (v and ω scales, the
    effective wheel base, left/right swapped?) from the truth's motion. Prints a table and a
    TOML block ready to paste into a scenario.
    """
    from rich.markup import escape
    from rich.table import Table

    from avtflock.experiments.fit_sensor import fit_sensor as fit
    from avtflock.experiments.fit_sensor import toml_block
    from avtflock.io.rangelog import load_log
    from avtflock.io.staging import atomic_write_bytes

    if not t_from <= t_to:
        _fail(f"--from {t_from:g} is after --to {t_to:g}")
    log = load_log(log_path, truth=truth)
    if not log.has_truth:
        _fail(f"{log_path} has no ground truth: fit-sensor needs it")
    result = fit(log, t_from, t_to)
    print_notes((*log.notes, *result.notes))

    table = Table(title=f"{escape(log_path.name)}: sensor model fitted against the truth")
    for col in ("estimate", "value", "n"):
        table.add_column(col, justify="left" if col == "estimate" else "right")
    rows = [
        ("range bias_mean (m)", result.bias_mean, "bias_mean"),
        ("range bias_std (m)", result.bias_std, "bias_std"),
        ("range noise_std (m)", result.noise_std, "noise_std"),
        ("range noise", result.noise, "dof"),
        ("range dof", result.dof, "dof"),
        ("range excess kurtosis", result.kurtosis, "dof"),
        ("range outlier_prob", result.outlier_prob, "outlier_prob"),
        ("range outlier_mean (m)", result.outlier_mean, "outlier_mean"),
        ("range resolution (m)", result.resolution, "resolution"),
        ("range rate_hz", result.rate_hz, "rate_hz"),
        ("range schedule", result.schedule, "schedule"),
        *((f"  link {lk.key} bias (m)", lk.bias, lk.n) for lk in result.links),
        ("odometry v scale (true/measured)", result.v_scale, "v_scale"),
        ("odometry ω scale (true/measured)", result.omega_scale, "omega_scale"),
        ("odometry ω correlation", result.omega_corr, "omega_scale"),
        ("odometry omega_bias (rad/s)", result.omega_bias, "omega_bias"),
        ("odometry v_noise_std (m/s)", result.v_noise_std, "v_noise_std"),
        ("odometry omega_noise_std (rad/s)", result.omega_noise_std, "omega_noise_std"),
        ("odometry scale_std", result.scale_std, "scale_std"),
        ("wheel base printed (m)", result.wheel_base, None),
        ("wheel base effective (m)", result.wheel_base_effective, "omega_scale"),
        ("left/right swapped?", result.swapped, "omega_scale"),
    ]
    for label, value, n in rows:
        count = n if isinstance(n, int) else result.n.get(n) if n else None
        table.add_row(label, _fmt(value), "" if count is None else str(count))
    out.print(table)
    block = toml_block(result, log_name=log_path.name)
    out.print(escape(block), end="", soft_wrap=True, markup=True, highlight=False)
    if out_file is not None:
        try:
            atomic_write_bytes(out_file, block.encode("utf-8"))
        except OSError as exc:
            _fail(f"{out_file}: cannot write ({exc.strerror or exc})")
        err.print(f"TOML block written to [bold]{escape(str(out_file))}[/]", soft_wrap=True)


def _fmt(value: object) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, str):
        return value
    x = float(value)  # type: ignore[arg-type]
    return "—" if not math.isfinite(x) else f"{x:.4g}"
