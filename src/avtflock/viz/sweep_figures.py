"""Figures of a sweep (``avtflock sweep``): a metric against the first swept key, per grid point.

:func:`plot_sweep` draws one metric of a :class:`~avtflock.experiments.sweep.SweepResult`
(mean ± 95 % confidence interval over the seeds, one line per combination of the other swept
keys); :func:`save_sweep_figures` writes ``<metric>.png`` for each metric into the sweep
directory (Agg canvas, no pyplot figure left open).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes

from avtflock.viz._figure_common import agg_figure, new_axes, robot_colors, save_png

if TYPE_CHECKING:
    from avtflock.experiments.sweep import SweepResult


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _sweep_value(value: object) -> str:
    """A swept value as a label: strings bare, anything else as in TOML."""
    if isinstance(value, str):
        return value
    from avtflock.experiments.sweep import point_label

    return point_label({"v": value}).removeprefix("v = ")


def plot_sweep(result: SweepResult, metric: str, ax: Axes | None = None) -> Axes:
    """A sweep's metric against its first swept key: mean ± 95 % CI per grid point.

    One line per combination of the other swept keys (legend), error bars the Student-t 95 %
    confidence interval of the mean over the seeds (none where n < 2). A numeric first key
    gives a numeric x axis, any other one evenly spaced categories; lines are shifted
    sideways a little so that their error bars stay visible.

    Parameters
    ----------
    result : SweepResult
        From :func:`avtflock.experiments.sweep.run_sweep`.
    metric : str
        One of ``result.metrics`` (an aggregated column, e.g. ``"position_rmse_m.6"``).
    ax : Axes, optional
        Where to draw; a new pyplot figure when omitted.

    Returns
    -------
    Axes
        Lines carry ``gid="sweep"``.
    """
    rows = [r for r in result.aggregate if r["metric"] == metric]
    if not rows:
        known = ", ".join(dict.fromkeys(r["metric"] for r in result.aggregate))
        raise ValueError(f"{metric}: not an aggregated metric of this sweep (one of: {known})")
    if ax is None:
        ax = new_axes(1, 1, (7.0, 4.5))[0]
    keys = list(result.keys)
    xkey, others = (keys[0], keys[1:]) if keys else (None, [])
    xs = list(dict.fromkeys(_sweep_value(r[xkey]) for r in rows)) if xkey else ["all runs"]
    raw_x = {_sweep_value(r[xkey]): r[xkey] for r in rows} if xkey else {}
    numeric = bool(xkey) and all(_is_number(v) for v in raw_x.values())
    groups: dict[str, list[dict]] = {}
    for r in rows:
        label = ", ".join(f"{k} = {_sweep_value(r[k])}" for k in others)
        groups.setdefault(label, []).append(r)
    colors = robot_colors(len(groups))
    # Lines side by side by a little, so that their error bars do not hide each other.
    if numeric:
        span = np.ptp([float(v) for v in raw_x.values()]) or 1.0
        dodge = 0.012 * span if len(groups) > 1 else 0.0
    else:
        dodge = 0.25 / len(groups) if len(groups) > 1 else 0.0
    for i, (label, members) in enumerate(groups.items()):
        if numeric:
            x = np.array([float(m[xkey]) for m in members])
        else:
            pos = {v: j for j, v in enumerate(xs)}
            x = np.array([pos[_sweep_value(m[xkey])] if xkey else 0 for m in members], float)
        x = x + (i - (len(groups) - 1) / 2) * dodge
        y = np.array([m["mean"] for m in members], dtype=float)
        err = np.array([m["ci95"] for m in members], dtype=float)
        ax.errorbar(
            x,
            y,
            yerr=np.where(np.isfinite(err), err, 0.0),
            marker="o",
            capsize=3,
            color=colors[i],
            label=label or None,
            gid="sweep",
        )
    if not numeric:
        ax.set_xticks(range(len(xs)), xs)
    n = sorted({m["n"] for m in rows})
    runs = f"n = {n[0]}" if len(n) == 1 else f"n = {n[0]}–{n[-1]}"
    ax.set_xlabel(xkey or "")
    ax.set_ylabel(metric)
    ax.set_title(f"{metric}: mean ± 95 % CI ({runs} per point)", fontsize=10)
    ax.grid(True, linewidth=0.4, alpha=0.5)
    if others:
        ax.legend(fontsize=8, frameon=False)
    return ax


def save_sweep_figures(
    result: SweepResult, out_dir: str | Path | None = None, metrics: Sequence[str] | None = None
) -> list[Path]:
    """Write ``<metric>.png`` (:func:`plot_sweep`) for each metric into the sweep directory.

    Parameters
    ----------
    result : SweepResult
    out_dir : str or Path, optional
        Default ``result.out_dir``.
    metrics : sequence of str, optional
        Default ``result.metrics`` (the sweep file's ``metrics``, per-robot ones expanded).

    Returns
    -------
    list of Path
        The files written, in the order of ``metrics``. Agg canvas, no pyplot figure left.
    """
    out = Path(out_dir) if out_dir is not None else Path(result.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for metric in metrics if metrics is not None else result.metrics:
        fig = agg_figure((7.0, 4.5))
        try:
            plot_sweep(result, metric, ax=fig.subplots())
            path = out / f"{metric}.png"
            save_png(fig, path)
            paths.append(path)
        finally:
            fig.clear()
    return paths
