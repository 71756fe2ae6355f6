"""What the figures of :mod:`avtflock.viz` share: canvases, sizes, colours and styles, thinning.

Private to :mod:`avtflock.viz`. Long series are thinned to at most ``MAX_POINTS`` samples per
curve (every k-th sample, the last one kept), which is invisible at print resolution and keeps
a 20 000-sample run well under a second per figure. Large swarms are drawn at a bounded cost:
above ``MAX_LEGEND_ROBOTS`` robots no per-robot legend, curves of at most ``MAX_DRAWN_ROBOTS``
evenly spaced robots (one LineCollection), statistics over all robots where a curve per robot
would not be readable. Files are written from bare :class:`matplotlib.figure.Figure` objects
with an Agg canvas (:func:`agg_figure`, :func:`save_png`): headless, whatever backend the user
selected, no figure left open; interactive use draws into new pyplot figures
(:func:`new_axes`).

The public names here (:func:`robot_colors`, :func:`shown_robots`, :func:`count_text`,
:func:`denied_robots`, :func:`gps_loss_times` and the ``MAX_*`` limits) are imported by
users from :mod:`avtflock.viz.run_figures`, which re-exports them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from avtflock.io.staging import atomic_file
from avtflock.sim.results import SimulationResult

MAX_POINTS = 4000
"""Most samples drawn per curve; longer series are thinned by an integer stride."""

MAX_LEGEND_ROBOTS = 30
"""Above this many robots (or GPS losses, or GPS-denied robots in the error figure), figures
have no per-robot legend entries: one entry for all of them, or statistics over them."""

MAX_DRAWN_ROBOTS = 200
"""Most robots whose curves a figure draws; larger swarms show evenly spaced robot ids (said
in the legend) or statistics over all robots."""

MAX_STAT_POINTS = 2_000_000
"""Most robot-samples a statistics-over-robots curve is computed from (a large swarm's
long run gets fewer, evenly strided, samples)."""

DPI = 120
"""Resolution of every PNG written (:func:`save_png`)."""
NO_DENIED_TEXT = "no GPS-denied robot"
REF_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.2}
"""The reference path q_d: dashed black."""


def thin(n_samples: int, max_points: int = MAX_POINTS) -> NDArray[np.intp]:
    """Indices of at most ~``max_points`` evenly strided samples, first and last kept."""
    step = max(1, math.ceil(n_samples / max_points))
    idx = np.arange(0, n_samples, step)
    if idx.size and idx[-1] != n_samples - 1:
        idx = np.append(idx, n_samples - 1)
    return idx


def robot_colors(n: int) -> list[tuple[float, float, float, float]]:
    """One distinct colour per robot: ``tab10`` up to 10 robots, ``turbo`` beyond."""
    from matplotlib import colormaps

    if n <= 10:
        cmap = colormaps["tab10"]
        return [cmap(i) for i in range(n)]
    cmap = colormaps["turbo"]
    return [tuple(c) for c in cmap(np.linspace(0.05, 0.95, n)).tolist()]


def shown_robots(
    candidates: int | NDArray[np.intp], max_robots: int = MAX_DRAWN_ROBOTS
) -> NDArray[np.intp]:
    """At most ``max_robots`` evenly spaced robot indices: all of them when there are few.

    ``candidates`` is a robot count N (indices 0 … N−1) or an array of indices to choose from
    (first and last kept).
    """
    ids = np.arange(candidates) if np.ndim(candidates) == 0 else np.asarray(candidates, np.intp)
    if ids.size <= max_robots:
        return ids
    pick = np.unique(np.linspace(0, ids.size - 1, max(1, max_robots)).round().astype(np.intp))
    return ids[pick]


def count_text(n: int) -> str:
    """An integer with its groups of three digits apart, as in the README: ``10 000``."""
    return f"{n:,}".replace(",", " ")


def denied_robots(result: SimulationResult) -> NDArray[np.intp]:
    """0-based indices of the robots without GPS at some sample (those that estimate)."""
    return np.flatnonzero(np.any(~result.gps, axis=0))


def gps_loss_times(result: SimulationResult) -> list[tuple[int, float]]:
    """``(robot index, t)`` of every sample where ``gps`` goes from True to False."""
    lost = result.gps[:-1] & ~result.gps[1:]
    rows, robots = np.nonzero(lost)
    return sorted((int(i), float(result.t[k + 1])) for k, i in zip(rows, robots, strict=True))


def segment_switch_times(result: SimulationResult) -> list[float]:
    return [float(s.start) for s in result.scenario.reference.segments if s.start > 0.0]


def reference_with_breaks(
    result: SimulationResult, idx: NDArray[np.intp]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Thinned ``(t, q_ref)`` with a NaN row where the active segment changes.

    Without the break a switch to a distant goal would be drawn as a spurious straight leg.
    """
    t = result.t[idx]
    q = result.q_ref[idx]
    starts = np.array([s.start for s in result.scenario.reference.segments])
    seg = np.searchsorted(starts, t, side="right")
    cut = np.flatnonzero(np.diff(seg) != 0) + 1
    t = np.insert(t.astype(float), cut, np.nan)
    q = np.insert(q.astype(float), cut, np.nan, axis=0)
    return t, q


def line_collection(
    ax: Axes, curves: NDArray[np.float64], colors: Sequence[object], gid: str, **style: object
) -> None:
    """Curves (K, T, 2) as one LineCollection (NaN breaks a curve), limits updated."""
    from matplotlib.collections import LineCollection

    if len(curves) == 0:
        return
    coll = LineCollection(list(curves), colors=list(colors), **style)
    coll.set_gid(gid)
    ax.add_collection(coll, autolim=True)
    ax.autoscale_view()


def new_axes(nrows: int, ncols: int, figsize: tuple[float, float], **kw: object) -> list[Axes]:
    """Axes of a new pyplot figure (so it shows in notebooks and with ``plt.show()``)."""
    import matplotlib.pyplot as plt

    _, axes = plt.subplots(nrows, ncols, figsize=figsize, squeeze=False, layout="constrained", **kw)
    return list(axes.ravel())


def no_data(ax: Axes, text: str = NO_DENIED_TEXT) -> None:
    ax.text(
        0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=12, color="0.3"
    )
    ax.set_xticks([])
    ax.set_yticks([])


def mark_times(
    ax: Axes, result: SimulationResult, colors: Sequence[object], *, label: bool
) -> list[Line2D]:
    """Vertical lines at GPS losses (robot colour, dash-dot) and reference switches (grey).

    More than :data:`MAX_LEGEND_ROBOTS` losses are drawn as one light collection (gid
    ``"gps_loss"``) with a single legend entry.
    """
    lines = []
    losses = gps_loss_times(result)
    if len(losses) > MAX_LEGEND_ROBOTS:
        times = np.unique([t for _, t in losses])
        n_lost = len({i for i, _ in losses})
        lab = f"GPS losses ({count_text(n_lost)} robots)" if label else None
        coll = ax.vlines(
            times,
            0,
            1,
            transform=ax.get_xaxis_transform(),
            colors="tab:red",
            alpha=0.25,
            linestyles="-.",
            linewidth=0.8,
            label=lab,
        )
        coll.set_gid("gps_loss")
        losses = []
    for i, t in losses:
        lab = f"robot {i + 1} loses GPS (t = {t:g} s)" if label else None
        ln = ax.axvline(t, color=colors[i], linestyle="-.", linewidth=1.2, label=lab)
        ln.set_gid("gps_loss")
        lines.append(ln)
    for t in segment_switch_times(result):
        lab = f"reference switch (t = {t:g} s)" if label else None
        ln = ax.axvline(t, color="0.45", linestyle=":", linewidth=1.4, label=lab)
        ln.set_gid("segment_start")
        lines.append(ln)
    return lines


def moving_mean(x: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """Centred moving mean of ``x`` over ``width`` samples, ignoring NaN (NaN where x is NaN).

    A window with fewer than half its samples valid (the edges of a GPS-denied interval) is
    still averaged over what it has, but needs at least one valid sample besides the centre.
    """
    valid = np.isfinite(x)
    csum = np.concatenate([[0.0], np.cumsum(np.where(valid, x, 0.0))])
    ccount = np.concatenate([[0], np.cumsum(valid)])
    half = max(1, width // 2)
    k = np.arange(x.size)
    lo = np.clip(k - half, 0, x.size)
    hi = np.clip(k + half + 1, 0, x.size)
    count = ccount[hi] - ccount[lo]
    out = (csum[hi] - csum[lo]) / np.maximum(count, 1)
    out[~valid | (count < 2)] = np.nan
    return out


def agg_figure(figsize: tuple[float, float]) -> Figure:
    """A figure outside pyplot's registry with an Agg canvas: headless and garbage-collected."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: Path) -> None:
    """Write a PNG via a temporary file and rename (no half-written figure after a crash)."""
    with atomic_file(path) as fh:
        fig.savefig(fh, format="png", dpi=DPI)
