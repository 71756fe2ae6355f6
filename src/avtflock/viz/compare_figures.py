"""Figures of a comparison of estimators (``avtflock compare``).

:func:`plot_error_vs_time` (position error against time, one panel per GPS-denied robot, one
line per estimator, with the Cramér–Rao bounds) and :func:`plot_rmse_vs_noise` (position
RMSE against the range noise σ) draw arrays they are given; :func:`save_error_vs_time` and
:func:`save_rmse_vs_noise` write them as PNGs. :func:`save_compare_figures` writes both
figures of a :class:`~avtflock.experiments.compare.CompareResult` into its directory, from
the numbers the comparison computed (``result.figure_data``): nothing is computed here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from avtflock.sim.scenario import ESTIMATOR_KINDS
from avtflock.viz._figure_common import agg_figure, moving_mean, new_axes, no_data, save_png, thin

if TYPE_CHECKING:
    from avtflock.experiments.compare import CompareResult

COMPARE_FIGURE_FILES = ("error_vs_time.png", "rmse_vs_noise.png")
"""The files :func:`save_compare_figures` writes, in its order."""
_CRLB_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.2}
_POSTERIOR_STYLE = {"color": "black", "linestyle": ":", "linewidth": 1.6}


def estimator_color(kind: str) -> tuple[float, float, float, float]:
    """The colour of an estimator in every comparison figure (``tab10`` by its place in
    :data:`avtflock.sim.scenario.ESTIMATOR_KINDS`; grey for an unknown name)."""
    from matplotlib import colormaps

    if kind not in ESTIMATOR_KINDS:
        return (0.5, 0.5, 0.5, 1.0)
    return colormaps["tab10"](ESTIMATOR_KINDS.index(kind))


def _panel_grid(n_panels: int) -> tuple[int, int]:
    ncols = 1 if n_panels <= 1 else 2
    return math.ceil(max(n_panels, 1) / ncols), ncols


def plot_error_vs_time(
    t: NDArray[np.float64],
    errors: Mapping[str, NDArray[np.float64]],
    robot_ids: Sequence[int],
    crlb: NDArray[np.float64] | None = None,
    axes: Sequence[Axes] | None = None,
    window: float | None = None,
    posterior: NDArray[np.float64] | None = None,
) -> list[Axes]:
    """Position error against time, one panel per GPS-denied robot, one line per estimator.

    Parameters
    ----------
    t : array (T,), s
    errors : mapping estimator → array (T, K), m
        E.g. the mean over seeds of ‖q_belief − q_true‖ of the K robots (NaN while a robot
        has GPS). Drawn as a centred moving mean over ``window`` seconds.
    robot_ids : K ints — the paper's 1-based ids of the columns (panel titles).
    crlb : array (T, K), m, optional
        A Cramér–Rao bound per robot, drawn dashed black (non-finite values left out), with
        the same moving mean.
    axes : K Axes, optional — a new pyplot figure when omitted.
    window : float, s, optional — default duration/100, at least the sample spacing;
        0 draws every sample.
    posterior : array (T, K), m, optional — the posterior Cramér–Rao bound, dotted black.

    Returns
    -------
    list of Axes
        Lines with gid ``"error_vs_time"`` (label = estimator), ``"crlb"`` and
        ``"posterior_crlb"``. Log y axis.
    """
    k = len(robot_ids)
    if axes is None:
        nrows, ncols = _panel_grid(k)
        axes = new_axes(nrows, ncols, (6.0 * ncols, 1.2 + 2.6 * nrows), sharex=True)
    if len(axes) < k:
        raise ValueError(f"plot_error_vs_time needs {k} axes (one per robot), got {len(axes)}")
    t = np.asarray(t, dtype=float)
    dt_rec = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    if window is None:
        window = max(dt_rec, float(t[-1] - t[0]) / 100.0) if t.size > 1 else 0.0
    width = int(round(window / dt_rec)) if window > 0 else 0
    idx = thin(t.size)

    def smooth(x: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.where(np.isfinite(x), x, np.nan)
        y = moving_mean(x, width) if width > 1 else x
        return np.where(y > 0, y, np.nan)[idx]  # log axis

    for j, (ax, robot) in enumerate(zip(axes, robot_ids, strict=False)):
        for kind, err in errors.items():
            (ln,) = ax.plot(
                t[idx],
                smooth(np.asarray(err, float)[:, j]),
                color=estimator_color(kind),
                linewidth=1.4,
                label=kind,
            )
            ln.set_gid("error_vs_time")
        if crlb is not None and np.isfinite(crlb[:, j]).any():
            (bl,) = ax.plot(
                t[idx], smooth(np.asarray(crlb, float)[:, j]), label="CRLB", **_CRLB_STYLE
            )
            bl.set_gid("crlb")
        if posterior is not None and np.isfinite(posterior[:, j]).any():
            (pl,) = ax.plot(
                t[idx],
                smooth(np.asarray(posterior, float)[:, j]),
                label="posterior CRLB",
                **_POSTERIOR_STYLE,
            )
            pl.set_gid("posterior_crlb")
        ax.set_yscale("log")
        ax.set_title(f"robot {robot}", fontsize=10)
        ax.set_ylabel(r"$\|\hat q_i - q_i\|$ [m]")
        ax.grid(True, which="major", linewidth=0.4, alpha=0.5)
    for ax in axes[k:]:
        ax.set_visible(False)
    for ax in axes[max(0, k - 2) : k]:
        ax.set_xlabel("t [s]")
    if k:
        smooth_note = f"moving mean over {window:.3g} s" if width > 1 else "every sample"
        axes[0].legend(fontsize=8, frameon=False, title=smooth_note, title_fontsize=8)
        axes[0].set_xlim(t[0], t[-1])
    else:
        no_data(axes[0])
    return list(axes)


def plot_rmse_vs_noise(
    sigma: Sequence[float],
    rmse: Mapping[str, tuple[NDArray[np.float64], NDArray[np.float64]]],
    robot_ids: Sequence[int],
    crlb: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    axes: Sequence[Axes] | None = None,
    posterior: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> list[Axes]:
    """Position RMSE against the range noise σ, one panel per robot, one line per estimator.

    Parameters
    ----------
    sigma : L range-noise levels, m (> 0).
    rmse : mapping estimator → (mean, ci95), each an array (L, K), m
        Mean over seeds of each robot's position RMSE and the half-width of its 95 %
        confidence interval (error bars; NaN: none).
    robot_ids : K ints — the paper's 1-based ids of the columns (panel titles).
    crlb : (mean, ci95) arrays (L, K), optional — the Cramér–Rao bound, dashed black.
    axes : K Axes, optional — a new pyplot figure when omitted.
    posterior : (mean, ci95) arrays (L, K), optional — the posterior bound, dotted black.

    Returns
    -------
    list of Axes
        Error bars (containers labelled with the estimator, "CRLB", "posterior CRLB") whose
        data lines have gid ``"rmse_vs_noise"``, ``"crlb"`` and ``"posterior_crlb"``;
        log-log axes (a bound proportional to σ is a straight line).
    """
    k = len(robot_ids)
    if axes is None:
        nrows, ncols = _panel_grid(k)
        axes = new_axes(nrows, ncols, (5.5 * ncols, 1.2 + 3.2 * nrows))
    if len(axes) < k:
        raise ValueError(f"plot_rmse_vs_noise needs {k} axes (one per robot), got {len(axes)}")
    x = np.asarray(sigma, dtype=float)
    curves = dict(rmse)
    # Sideways shift by a few percent of a log decade, so that error bars stay apart.
    names = [*curves, "CRLB", "posterior CRLB"]
    shift = {name: 1.0 + 0.015 * (i - (len(names) - 1) / 2) for i, name in enumerate(names)}

    def draw(ax: Axes, xs, mean, ci, gid: str, label: str, **style: object) -> list[float]:
        """Error bars; returns the values the y range has to show."""
        ok = np.isfinite(mean) & (mean > 0)
        if not ok.any():
            return []
        err = np.where(np.isfinite(ci), ci, 0.0)[ok]
        bars = ax.errorbar(
            xs[ok], mean[ok], yerr=err, capsize=3, marker="o", markersize=4, label=label,
            **style,
        )  # fmt: skip
        bars.lines[0].set_gid(gid)  # the data line, not the caps
        low = mean[ok] - err
        return [*mean[ok], *(mean[ok] + err), *low[low > 0]]

    for j, (ax, robot) in enumerate(zip(axes, robot_ids, strict=False)):
        shown: list[float] = []
        for name, (mean, ci) in curves.items():
            m, c = np.asarray(mean, float)[:, j], np.asarray(ci, float)[:, j]
            shown += draw(
                ax, x * shift[name], m, c, "rmse_vs_noise", name, color=estimator_color(name)
            )
        if crlb is not None:
            m, c = np.asarray(crlb[0], float)[:, j], np.asarray(crlb[1], float)[:, j]
            shown += draw(ax, x * shift["CRLB"], m, c, "crlb", "CRLB", **_CRLB_STYLE)
        if posterior is not None:
            m, c = np.asarray(posterior[0], float)[:, j], np.asarray(posterior[1], float)[:, j]
            shown += draw(
                ax, x * shift["posterior CRLB"], m, c, "posterior_crlb", "posterior CRLB",
                **_POSTERIOR_STYLE,
            )  # fmt: skip
        ax.set_xscale("log")
        ax.set_yscale("log")
        if shown:
            # An interval reaching down to 0 runs off the bottom of the (log) axis instead of
            # stretching it over decades.
            ax.set_ylim(min(shown) / 1.25, max(shown) * 1.25)
        ax.set_xticks(x, [f"{v:g}" for v in x])
        ax.minorticks_off()
        ax.set_title(f"robot {robot}", fontsize=10)
        ax.set_xlabel("range noise σ [m]")
        ax.set_ylabel("position RMSE [m]")
        ax.grid(True, which="major", linewidth=0.4, alpha=0.5)
    for ax in axes[k:]:
        ax.set_visible(False)
    if k:
        axes[0].legend(fontsize=8, frameon=False)
    else:
        no_data(axes[0])
    return list(axes)


def wrap_title(fig: Figure, title: str, fontsize: float, fraction: float = 0.94) -> str:
    """``title`` with line breaks between words so that no line is wider than ``fraction``
    of the figure (measured with the figure's renderer; its own line breaks are kept)."""
    from matplotlib.font_manager import FontProperties

    renderer = fig.canvas.get_renderer()
    prop = FontProperties(size=fontsize)
    limit = fraction * fig.bbox.width

    def width(text: str) -> float:
        return renderer.get_text_width_height_descent(text, prop, ismath=False)[0]

    lines = []
    for paragraph in title.split("\n"):
        line = ""
        for word in paragraph.split(" "):
            longer = f"{line} {word}" if line else word
            if line and width(longer) > limit:
                lines.append(line)
                line = word
            else:
                line = longer
        lines.append(line)
    return "\n".join(lines)


def _save_panels(
    path: str | Path,
    n_panels: int,
    size: tuple[float, float],
    draw: Callable[[list[Axes]], object],
    title: str,
    sharex: bool = False,
) -> Path:
    nrows, ncols = _panel_grid(n_panels)
    fig = agg_figure((size[0] * ncols, 1.2 + size[1] * nrows))
    try:
        axes = list(fig.subplots(nrows, ncols, squeeze=False, sharex=sharex).ravel())
        draw(axes)
        # A one-panel figure is narrower than a long title: wrapped, and constrained layout
        # makes room for every line.
        fig.suptitle(wrap_title(fig, title, fontsize=10), fontsize=10)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        save_png(fig, path)
    finally:
        fig.clear()
    return path


def save_error_vs_time(
    path: str | Path,
    t: NDArray[np.float64],
    errors: Mapping[str, NDArray[np.float64]],
    robot_ids: Sequence[int],
    crlb: NDArray[np.float64] | None = None,
    title: str = "",
    posterior: NDArray[np.float64] | None = None,
) -> Path:
    """Write :func:`plot_error_vs_time` as a PNG (Agg canvas, no pyplot figure left)."""
    return _save_panels(
        path,
        len(robot_ids),
        (6.0, 2.6),
        lambda axes: plot_error_vs_time(t, errors, robot_ids, crlb, axes=axes, posterior=posterior),
        title,
        sharex=True,
    )


def save_rmse_vs_noise(
    path: str | Path,
    sigma: Sequence[float],
    rmse: Mapping[str, tuple[NDArray[np.float64], NDArray[np.float64]]],
    robot_ids: Sequence[int],
    crlb: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    title: str = "",
    posterior: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> Path:
    """Write :func:`plot_rmse_vs_noise` as a PNG (Agg canvas, no pyplot figure left)."""
    return _save_panels(
        path,
        len(robot_ids),
        (5.5, 3.2),
        lambda axes: plot_rmse_vs_noise(
            sigma, rmse, robot_ids, crlb, axes=axes, posterior=posterior
        ),
        title,
    )


def save_compare_figures(result: CompareResult) -> list[Path]:
    """Write ``error_vs_time.png`` and ``rmse_vs_noise.png`` of a comparison (run first with
    :func:`avtflock.experiments.compare.run_compare`) into ``result.out_dir``.

    The numbers are those of ``result.figure_data`` (a
    :class:`~avtflock.experiments.compare.CompareFigureData`): the error-vs-time figure shows
    the means over the time-series seeds with the two bounds, the RMSE-vs-noise figure the
    means and 95 % intervals over the noise seeds with the bounds pooled over the estimators.

    Returns
    -------
    list of Path
        The two files, in the order of :data:`COMPARE_FIGURE_FILES`.
    """
    data = result.figure_data
    out = Path(result.out_dir)
    ids = list(data.robot_ids)
    error_file, rmse_file = COMPARE_FIGURE_FILES
    return [
        save_error_vs_time(
            out / error_file,
            data.t,
            data.errors,
            ids,
            data.crlb,
            data.error_title,
            posterior=data.posterior_crlb,
        ),
        save_rmse_vs_noise(
            out / rmse_file,
            list(data.noise_levels),
            data.rmse,
            ids,
            data.rmse_crlb,
            data.rmse_title,
            posterior=data.rmse_posterior_crlb,
        ),
    ]
