"""The estimation-error figure of one run (``estimation_error.png``; no paper figure).

Complements paper Fig. 6: what the filtered ranges give after multilateration, against the
snapshot and posterior Cramér–Rao bounds. Drawn like the other figures of a run in
:mod:`avtflock.viz.run_figures` (whose :func:`~avtflock.viz.run_figures.save_figures` writes
it): into the ``ax=`` given or a new pyplot figure, artists named by ``gid``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from avtflock.sim.metrics import crlb_series, posterior_crlb_series
from avtflock.sim.results import MODE_DEAD_RECKONING, SimulationResult
from avtflock.viz._figure_common import (
    MAX_LEGEND_ROBOTS,
    MAX_POINTS,
    MAX_STAT_POINTS,
    count_text,
    denied_robots,
    mark_times,
    moving_mean,
    new_axes,
    no_data,
    robot_colors,
    thin,
)


def _moving_rms(x: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """Centred moving RMS of ``x`` over ``width`` samples (NaN handling as in ``moving_mean``)."""
    return np.sqrt(moving_mean(x * x, width))


def _over_robots(x: NDArray[np.float64], qs: Sequence[float]) -> NDArray[np.float64]:
    """Percentiles ``qs`` over robots (axis 1) of the finite values, (T, K) → (len(qs), T);
    NaN at samples without any."""
    out = np.full((len(qs), x.shape[0]), np.nan)
    has = np.isfinite(x).any(axis=1)
    if has.any():
        out[:, has] = np.nanpercentile(x[has], qs, axis=1)
    return out


def _plot_error_statistics(ax: Axes, result: SimulationResult, denied: NDArray[np.intp]) -> None:
    """Min, median, 90th percentile and max over the robots without GPS of the position error,
    and the median of their bounds (a large swarm's estimation-error figure)."""
    idx = thin(result.t.size, min(MAX_POINTS, max(2, MAX_STAT_POINTS // denied.size)))
    t = result.t[idx]
    rows = np.ix_(idx, denied)
    e = np.where(result.gps[rows], np.nan, result.position_error[rows])
    e = np.where(e > 0.0, e, np.nan)  # log axis
    lo, mid, p90, hi = _over_robots(e, [0, 50, 90, 100])
    ax.fill_between(
        t, lo, hi, color="tab:red", alpha=0.15, linewidth=0, label="min–max over those robots"
    ).set_gid("error_band")
    (ln,) = ax.plot(t, mid, color="tab:red", linewidth=2.0, label="median")
    ln.set_gid("error_median")
    (ln,) = ax.plot(t, p90, color="tab:red", linewidth=0.9, label="90th percentile")
    ln.set_gid("error_p90")
    bounds = (
        (crlb_series, "crlb", "--", 1.0, "Cramér–Rao bound"),
        (posterior_crlb_series, "posterior_crlb", ":", 1.4, "posterior Cramér–Rao bound"),
    )
    for series, gid, linestyle, width, label in bounds:
        b = series(result)[rows]
        b = np.where(np.isfinite(b) & (b > 0), b, np.nan)
        if np.isfinite(b).any():
            median = _over_robots(b, [50])[0]
            style = {"linestyle": linestyle, "linewidth": width}
            (bl,) = ax.plot(t, median, color="black", label=f"median {label}", **style)
            bl.set_gid(gid)


def plot_estimation_error(
    result: SimulationResult, ax: Axes | None = None, window: float | None = None
) -> Axes:
    """Position error ‖q_belief − q_true‖ of each robot while it lacks GPS (no paper figure).

    Complements paper Fig. 6: what the filtered ranges give after multilateration. Each
    sample is a thin light line, its centred moving RMS over ``window`` seconds a bold line
    (a long run is otherwise a solid band). Samples in dead-reckoning mode (``mode == 2``: too
    few anchors or a degenerate geometry) are marked with crosses. Log y axis; the range
    noise σ is a dash-dotted reference line, each robot's snapshot Cramér–Rao bound
    (:func:`avtflock.sim.metrics.crlb_series`) a dashed line in its colour, and its posterior
    bound (:func:`avtflock.sim.metrics.posterior_crlb_series`: any estimator using all readings
    and odometry so far) a dotted one.

    More than :data:`MAX_LEGEND_ROBOTS` GPS-denied robots are drawn as statistics over the
    robots without GPS at each sample instead: a min–max band (gid ``"error_band"``), the
    median (``"error_median"``) and 90th percentile (``"error_p90"``) of their errors and the
    medians of their bounds (``"crlb"``, ``"posterior_crlb"``, black); no per-robot lines.

    Parameters
    ----------
    result : SimulationResult
    ax : matplotlib Axes, optional
    window : float, s, optional
        Width of the moving RMS; default duration/100, at least 1 s. 0 draws no RMS line.

    Returns
    -------
    Axes
        Per GPS-denied robot a line with gid ``"error"`` (every sample, NaN while it has GPS)
        and one with gid ``"error_rms"`` (moving RMS, legend "robot i"), its CRLB ``"crlb"``
        (NaN where it has GPS or the bound is infinite; none without range series or noise)
        and its posterior bound ``"posterior_crlb"``;
        dead-reckoning markers ``"dead_reckoning"``. Says "no GPS-denied robot" when every
        robot always has GPS.
    """
    if ax is None:
        ax = new_axes(1, 1, (8.0, 4.0))[0]
    denied = denied_robots(result)
    if denied.size == 0:
        no_data(ax)
        ax.set_title("Position estimation error")
        return ax
    if denied.size > MAX_LEGEND_ROBOTS:
        _plot_error_statistics(ax, result, denied)
        sigma = result.scenario.sensors.range.noise_std
        if sigma > 0:
            label = f"range noise σ = {sigma:g} m"
            ax.axhline(sigma, color="0.4", linestyle="-.", linewidth=1.0, label=label).set_gid(
                "sigma"
            )
        mark_times(ax, result, robot_colors(result.n_robots), label=True)
        ax.set_yscale("log")
        ax.set_xlim(result.t[0], result.t[-1])
        ax.set_xlabel("t [s]")
        ax.set_ylabel(r"$\|\hat q_i - q_i\|$ [m]")
        ax.set_title(
            f"Position estimation error of {count_text(denied.size)} GPS-denied robots "
            "(over those without GPS at each sample)",
            fontsize=10,
        )
        ax.grid(True, which="major", linewidth=0.4, alpha=0.5)
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
        return ax
    colors = robot_colors(result.n_robots)
    idx = thin(result.t.size)
    t = result.t[idx]
    err = result.position_error[idx]
    gps = result.gps[idx]
    dr = (result.mode[idx] == MODE_DEAD_RECKONING) & ~gps
    if window is None:
        window = max(1.0, float(result.t[-1] - result.t[0]) / 100.0)
    dt_rec = float(np.median(np.diff(result.t))) if result.t.size > 1 else 1.0
    width = int(round(window / dt_rec)) if window > 0 else 0
    dr_labelled = False
    bound = crlb_series(result)[idx]
    bound = np.where(np.isfinite(bound), bound, np.nan)
    has_bound = bool(np.isfinite(bound).any())
    posterior = posterior_crlb_series(result)[idx]
    posterior = np.where(posterior > 0, posterior, np.nan)  # 0 (known start): off a log axis
    for i in denied:
        e = np.where(gps[:, i], np.nan, err[:, i])
        # A zero error (exact estimate) cannot be drawn on a log axis.
        e = np.where(e > 0.0, e, np.nan)
        light = {"alpha": 0.35, "linewidth": 0.6} if width > 1 else {"linewidth": 1.0}
        (ln,) = ax.plot(t, e, color=colors[i], **light)
        ln.set_gid("error")
        if width > 1:
            full = np.where(result.gps[:, i], np.nan, result.position_error[:, i])
            rms = _moving_rms(full, width)[idx]
            (rl,) = ax.plot(t, rms, color=colors[i], linewidth=2.0, label=f"robot {i + 1}")
            rl.set_gid("error_rms")
        else:
            ln.set_label(f"robot {i + 1}")
        if has_bound:
            (bl,) = ax.plot(t, bound[:, i], color=colors[i], linestyle="--", linewidth=1.0)
            bl.set_gid("crlb")
        if np.isfinite(posterior[:, i]).any():
            (pl,) = ax.plot(t, posterior[:, i], color=colors[i], linestyle=":", linewidth=1.4)
            pl.set_gid("posterior_crlb")
        if dr[:, i].any():
            sc = ax.scatter(
                t[dr[:, i]],
                np.maximum(err[dr[:, i], i], 1e-6),
                marker="x",
                s=14,
                color=colors[i],
                linewidths=1.0,
                zorder=4,
                label=None if dr_labelled else "dead reckoning",
            )
            sc.set_gid("dead_reckoning")
            dr_labelled = True
    sigma = result.scenario.sensors.range.noise_std
    if sigma > 0:
        ax.axhline(
            sigma, color="0.4", linestyle="-.", linewidth=1.0, label=f"range noise σ = {sigma:g} m"
        ).set_gid("sigma")
    mark_times(ax, result, colors, label=False)
    handles, _ = ax.get_legend_handles_labels()
    if width > 1:
        handles += [
            Line2D([], [], color="0.3", alpha=0.5, linewidth=0.6, label="each sample"),
            Line2D([], [], color="0.3", linewidth=2.0, label=f"moving RMS ({window:.3g} s)"),
        ]
    if has_bound:
        handles.append(
            Line2D([], [], color="0.3", linestyle="--", linewidth=1.0, label="Cramér–Rao bound")
        )
    if np.isfinite(posterior).any():
        handles.append(
            Line2D(
                [],
                [],
                color="0.3",
                linestyle=":",
                linewidth=1.4,
                label="posterior Cramér–Rao bound",
            )
        )
    ax.set_yscale("log")
    ax.set_xlim(result.t[0], result.t[-1])
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\|\hat q_i - q_i\|$ [m]")
    ax.set_title("Position estimation error while GPS-denied")
    ax.grid(True, which="major", linewidth=0.4, alpha=0.5)
    ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False
    )
    return ax
