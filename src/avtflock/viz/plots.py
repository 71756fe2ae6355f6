"""Figures of one run (paper Fig. 4-9), drawn from a :class:`~avtflock.sim.results.SimulationResult`.

The only module of avtflock that imports matplotlib. Plotting is separate from computation:
every function takes a finished result, draws into the ``ax=``/``axes=`` it is given (or into
a new pyplot figure when none is given) and returns the axes it drew on.
:func:`save_figures` never touches pyplot: it draws on bare :class:`matplotlib.figure.Figure`
objects with an Agg canvas, so it works headless, whatever backend the user selected, and
leaves no figure open.

Robot labels use the paper's 1-based ids ("robot 1" is index 0). Long runs are thinned to at
most ``MAX_POINTS`` samples per curve (every k-th sample, the last one kept), which is
invisible at print resolution and keeps a 20 000-sample run well under a second per figure.
Large swarms are drawn at a bounded cost: above ``MAX_LEGEND_ROBOTS`` robots no per-robot
legend, curves of at most ``MAX_DRAWN_ROBOTS`` evenly spaced robots (one LineCollection), and
statistics over all robots where a curve per robot would not be readable.

Artists carry a ``gid`` naming what they show (``"trajectory"``, ``"belief"``,
``"reference"``, ``"obstacle"``, ``"wall"``, ``"pair"``, ...), so callers and tests can find
them without relying on drawing order.

References
----------
Seed paper §5.2: Fig. 4 (trajectories), Fig. 5 (x(t), y(t)), Fig. 6 (measured vs AVT
ranges), Fig. 7 (inter-robot distances); Fig. 8 and 9 are Fig. 4 and 7 of a run with
``estimator.kind = "raw"``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from numpy.typing import NDArray

from avtflock.io.config import changed_keys, describe_changes
from avtflock.io.staging import atomic_file
from avtflock.sim.metrics import crlb_series, posterior_crlb_series
from avtflock.sim.results import MODE_DEAD_RECKONING, SimulationResult
from avtflock.sim.scenario import ESTIMATOR_KINDS

MAX_POINTS = 4000
"""Most samples drawn per curve; longer series are thinned by an integer stride."""

MAX_LEGEND_ROBOTS = 30
"""Above this many robots (or GPS losses, or GPS-denied robots in the error figure), figures
have no per-robot legend entries: one entry for all of them, or statistics over them."""

MAX_DRAWN_ROBOTS = 200
"""Most robots whose curves a figure draws; larger swarms show evenly spaced robot ids (said
in the legend) or statistics over all robots."""

DPI = 120
FIGURE_FILES = (
    "trajectories.png",
    "positions.png",
    "ranges.png",
    "interrobot_distances.png",
    "estimation_error.png",
)
NO_DENIED_TEXT = "no GPS-denied robot"

_REF_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.2}


# --- helpers ---------------------------------------------------------------------------------


def _thin(n_samples: int, max_points: int = MAX_POINTS) -> NDArray[np.intp]:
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


def _segment_switch_times(result: SimulationResult) -> list[float]:
    return [float(s.start) for s in result.scenario.reference.segments if s.start > 0.0]


def _reference_with_breaks(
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


def _lines(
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


def _new_axes(nrows: int, ncols: int, figsize: tuple[float, float], **kw: object) -> list[Axes]:
    """Axes of a new pyplot figure (so it shows in notebooks and with ``plt.show()``)."""
    import matplotlib.pyplot as plt

    _, axes = plt.subplots(nrows, ncols, figsize=figsize, squeeze=False, layout="constrained", **kw)
    return list(axes.ravel())


def _no_data(ax: Axes, text: str = NO_DENIED_TEXT) -> None:
    ax.text(
        0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=12, color="0.3"
    )
    ax.set_xticks([])
    ax.set_yticks([])


def _mark_times(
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
    for t in _segment_switch_times(result):
        lab = f"reference switch (t = {t:g} s)" if label else None
        ln = ax.axvline(t, color="0.45", linestyle=":", linewidth=1.4, label=lab)
        ln.set_gid("segment_start")
        lines.append(ln)
    return lines


# --- Fig. 4 / Fig. 8 -------------------------------------------------------------------------


def plot_trajectories(result: SimulationResult, ax: Axes | None = None) -> Axes:
    """True trajectory of every robot in the plane (paper Fig. 4; Fig. 8 for a ``raw`` run).

    Draws, per robot, its true offset-point path ``q_true`` (one colour per robot, legend
    "robot i"), a start (o) and end (x) marker, and — while the robot has no GPS — a thin
    dotted overlay of what it *believed* (``q_belief``). Also the obstacles to scale (circles
    as filled patches, walls as thick grey lines), the reference ``q_ref`` dashed and the final
    goal (star). Equal aspect.

    Above :data:`MAX_LEGEND_ROBOTS` robots there is no per-robot legend entry, the start and
    end markers are small light grey dots and grey crosses under the paths (every robot: the
    shape of the swarm, gid ``"start"``, ``"end"``), and paths and beliefs are drawn for at
    most :data:`MAX_DRAWN_ROBOTS` robots (evenly spaced ids, :func:`shown_robots`; the legend
    says how many).

    Parameters
    ----------
    result : SimulationResult
    ax : matplotlib Axes, optional
        Drawn into if given; otherwise a new pyplot figure is made.

    Returns
    -------
    Axes
        Lines have gid ``"trajectory"`` (one per robot; above :data:`MAX_LEGEND_ROBOTS` robots
        one LineCollection of the robots drawn), ``"belief"`` (one per GPS-denied robot, or a
        LineCollection), ``"reference"``, ``"wall"``; circle patches have gid ``"obstacle"``.
    """
    if ax is None:
        ax = _new_axes(1, 1, (7.0, 6.0))[0]
    n = result.n_robots
    colors = robot_colors(n)
    many = n > MAX_LEGEND_ROBOTS
    drawn = shown_robots(n)
    idx = _thin(result.t.size)
    q = result.q_true[idx]
    gps = result.gps[idx]
    obs = result.scenario.obstacles

    for c, rad in zip(obs.circle_centers, obs.circle_radii, strict=True):
        patch = Circle(tuple(c), rad, facecolor="0.75", edgecolor="0.25", linewidth=1.0, zorder=1)
        patch.set_gid("obstacle")
        ax.add_patch(patch)
    for s, e in zip(obs.wall_starts, obs.wall_ends, strict=True):
        (ln,) = ax.plot(
            [s[0], e[0]], [s[1], e[1]], color="0.3", linewidth=4, solid_capstyle="butt", zorder=1
        )
        ln.set_gid("wall")

    t_ref, q_ref = _reference_with_breaks(result, idx)
    (ln,) = ax.plot(q_ref[:, 0], q_ref[:, 1], zorder=2, **_REF_STYLE)
    ln.set_gid("reference")
    goal = result.q_ref[-1]
    ax.scatter(
        [goal[0]], [goal[1]], marker="*", s=220, color="gold", edgecolor="black", zorder=6
    ).set_gid("goal")

    denied = set(denied_robots(result).tolist())
    if many:  # one collection each: hundreds of Line2D cost seconds to lay out and draw
        seen = [i for i in drawn.tolist() if i in denied]
        beliefs = np.where(gps[:, seen, None], np.nan, result.q_belief[idx][:, seen])
        style = {"linestyle": ":", "linewidth": 0.8, "alpha": 0.6, "zorder": 2.5}
        _lines(ax, beliefs.transpose(1, 0, 2), [colors[i] for i in seen], "belief", **style)
        paths = q[:, drawn].transpose(1, 0, 2)
        _lines(ax, paths, [colors[i] for i in drawn], "trajectory", linewidth=0.8, zorder=3)
    for i in [] if many else drawn.tolist():
        (ln,) = ax.plot(q[:, i, 0], q[:, i, 1], color=colors[i], linewidth=1.4, zorder=3)
        ln.set_label(f"robot {i + 1}" + (" (GPS-denied)" if i in denied else ""))
        ln.set_gid("trajectory")
        if i in denied:
            belief = np.where(gps[:, i, None], np.nan, result.q_belief[idx, i])
            (bl,) = ax.plot(
                belief[:, 0],
                belief[:, 1],
                color=colors[i],
                linestyle=":",
                linewidth=0.8,
                alpha=0.6,
                zorder=2.5,  # under the true paths: a noisy belief must not hide them
            )
            bl.set_gid("belief")
    start, end = result.q_true[0], result.q_true[-1]
    if many:  # every robot, small, light, under the paths: the swarm's shape at start and end
        (ln,) = ax.plot(*start.T, "o", color="0.8", markersize=1.5, mew=0, zorder=2)
        ln.set_gid("start")
        (ln,) = ax.plot(*end.T, "x", color="0.55", markersize=2.0, mew=0.5, zorder=2.2)
        ln.set_gid("end")
    else:
        ax.scatter(
            start[:, 0], start[:, 1], c=colors, marker="o", s=36, edgecolor="black", zorder=5
        ).set_gid("start")
        ax.scatter(
            end[:, 0], end[:, 1], c=colors, marker="x", s=50, linewidths=2, zorder=5
        ).set_gid("end")

    handles, _ = ax.get_legend_handles_labels()
    if many:
        which = (
            f"{count_text(drawn.size)} of {count_text(n)} robots (evenly spaced ids)"
            if drawn.size < n
            else f"all {count_text(n)} robots"
        )
        handles.append(Line2D([], [], color="0.4", linewidth=0.8, label=f"paths of {which}"))
    extra: list[object] = [
        Line2D([], [], label="reference $q_d$", **_REF_STYLE),
        Line2D(
            [],
            [],
            color="0.2",
            marker="*",
            markersize=13,
            markerfacecolor="gold",
            linestyle="none",
            label="final goal",
        ),
        Line2D(
            [],
            [],
            color="0.2",
            marker="o",
            markerfacecolor="white",
            linestyle="none",
            label="start",
        ),
        Line2D([], [], color="0.2", marker="x", markeredgewidth=2, linestyle="none", label="end"),
    ]
    if denied:
        extra.append(Line2D([], [], color="0.2", linestyle=":", label="believed, no GPS"))
    if obs.circle_radii.size:
        extra.append(Patch(facecolor="0.75", edgecolor="0.25", label="obstacle"))
    if obs.wall_starts.shape[0]:
        extra.append(Line2D([], [], color="0.3", linewidth=4, label="wall"))
    ax.legend(
        handles=handles + extra,
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        fontsize=8,
        frameon=False,
    )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Trajectories (cf. paper Fig. 4)")
    ax.grid(True, linewidth=0.4, alpha=0.5)
    return ax


# --- Fig. 5 ----------------------------------------------------------------------------------


def plot_positions_vs_time(
    result: SimulationResult, axes: Sequence[Axes] | None = None
) -> list[Axes]:
    """x(t) and y(t) of every robot in two stacked panels (paper Fig. 5).

    The reference q_d is dashed black; vertical dash-dot lines (robot colour) mark each GPS
    loss (``gps`` True → False) and grey dotted lines each reference segment start > 0.
    Above :data:`MAX_LEGEND_ROBOTS` robots: no per-robot legend entry, at most
    :data:`MAX_DRAWN_ROBOTS` robots drawn (evenly spaced ids, said in the legend).

    Parameters
    ----------
    result : SimulationResult
    axes : two matplotlib Axes, optional
        ``[x panel, y panel]``; a new pyplot figure with shared time axis if not given.

    Returns
    -------
    list of Axes
        ``[ax_x, ax_y]``; robot lines have gid ``"trajectory"`` (one LineCollection above
        :data:`MAX_LEGEND_ROBOTS` robots), the reference ``"reference"``, the markers
        ``"gps_loss"`` and ``"segment_start"``.
    """
    if axes is None:
        axes = _new_axes(2, 1, (8.0, 5.5), sharex=True)
    axes = list(axes)
    if len(axes) != 2:
        raise ValueError(f"plot_positions_vs_time needs 2 axes, got {len(axes)}")
    n = result.n_robots
    colors = robot_colors(n)
    many = n > MAX_LEGEND_ROBOTS
    drawn = shown_robots(n)
    idx = _thin(result.t.size)
    t = result.t[idx]
    t_ref, q_ref = _reference_with_breaks(result, idx)
    for k, (ax, name) in enumerate(zip(axes, ("x", "y"), strict=True)):
        if many:  # one collection: hundreds of Line2D cost seconds to lay out and draw
            ys = result.q_true[idx][:, drawn, k].T  # (robots, T')
            curves = np.stack([np.broadcast_to(t, ys.shape), ys], axis=-1)
            _lines(ax, curves, [colors[i] for i in drawn], "trajectory", linewidth=0.6)
        for i in [] if many else drawn.tolist():
            (ln,) = ax.plot(
                t, result.q_true[idx, i, k], color=colors[i], linewidth=1.2, label=f"robot {i + 1}"
            )
            ln.set_gid("trajectory")
        if many and k == 0:
            which = (
                f"{count_text(drawn.size)} of {count_text(n)} robots (evenly spaced ids)"
                if drawn.size < n
                else f"all {count_text(n)} robots"
            )
            ax.plot([], [], color="0.4", linewidth=0.6, label=which)
        (ln,) = ax.plot(t_ref, q_ref[:, k], label="reference $q_d$", **_REF_STYLE)
        ln.set_gid("reference")
        _mark_times(ax, result, colors, label=k == 0)
        ax.set_ylabel(f"{name} [m]")
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.set_xlim(result.t[0], result.t[-1])
    axes[0].set_title("Positions vs time (cf. paper Fig. 5)")
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    return axes


# --- Fig. 6 ----------------------------------------------------------------------------------


def choose_links(result: SimulationResult, max_links: int = 4) -> list[tuple[int, int]]:
    """Range links ``(i, j)`` (0-based, i GPS-denied) worth showing, at most ``max_links``.

    Within each GPS-denied robot the links are ranked by their number of valid (non-NaN)
    measured samples; robots then take turns (best link of each, then the second best, ...),
    so every GPS-denied robot appears, as in the paper's Fig. 6 (robot 6 → 1, 4; 3 → 2, 5).
    Links with no valid sample are never chosen. Returned sorted by (i, j).
    """
    valid = np.isfinite(result.range_measured).sum(axis=0)  # (N, N)
    ranked = []
    for i in denied_robots(result):
        counts = valid[i]
        order = [int(j) for j in np.argsort(-counts, kind="stable") if counts[j] > 0 and j != i]
        ranked.append([(int(i), j) for j in order])
    chosen: list[tuple[int, int]] = []
    depth = 0
    while len(chosen) < max_links and any(depth < len(r) for r in ranked):
        for r in ranked:
            if depth < len(r) and len(chosen) < max_links:
                chosen.append(r[depth])
        depth += 1
    return sorted(chosen)


def plot_ranges(
    result: SimulationResult,
    axes: Sequence[Axes] | None = None,
    max_links: int = 4,
    links: Sequence[tuple[int, int]] | None = None,
) -> list[Axes]:
    """Measured, filtered and true range of GPS-denied robots to GPS anchors (paper Fig. 6).

    One panel per link ``i → j``: the raw reading ``range_measured`` (light, thin), the
    estimator output ``range_filtered`` (bold; the AVT value, or the raw reading for
    ``estimator.kind = "raw"``) and the true distance ‖q_i − q_j‖ from ``q_true`` (thin
    black). Gaps are samples without a reading.

    Parameters
    ----------
    result : SimulationResult
    axes : sequence of Axes, optional
        One per link; a new pyplot figure (two columns) if not given. If fewer axes than links
        are given, only the first links are drawn.
    max_links : int
        Most links drawn when ``links`` is not given (see :func:`choose_links`).
    links : sequence of (i, j), optional
        Links to draw, as the paper's 1-based robot ids, e.g. ``[(6, 1), (6, 4), (3, 2),
        (3, 5)]`` for the paper's Fig. 6.

    Returns
    -------
    list of Axes
        Lines have gid ``"measured"``, ``"filtered"``, ``"true"``. With no GPS-denied robot (or
        no reading at all) one panel saying "no GPS-denied robot".
    """
    if links is not None:
        chosen = [(int(i) - 1, int(j) - 1) for i, j in links]
        n = result.n_robots
        bad = [(i + 1, j + 1) for i, j in chosen if not (0 <= i < n and 0 <= j < n) or i == j]
        if bad:
            raise ValueError(f"plot_ranges: invalid links {bad} for {n} robots (ids are 1-based)")
    else:
        chosen = choose_links(result, max_links)
    if axes is None:
        n_panels = max(1, len(chosen))
        ncols = 1 if n_panels == 1 else 2
        nrows = math.ceil(n_panels / ncols)
        axes = _new_axes(nrows, ncols, (5.0 * ncols, 2.8 * nrows))
    axes = list(axes)
    if not chosen:
        text = NO_DENIED_TEXT if denied_robots(result).size == 0 else "no range reading"
        _no_data(axes[0], text)
        axes[0].set_title("Measured vs filtered ranges (cf. paper Fig. 6)")
        for ax in axes[1:]:
            ax.set_visible(False)
        return axes[:1]

    colors = robot_colors(result.n_robots)
    idx = _thin(result.t.size)
    t = result.t[idx]
    q = result.q_true[idx]
    gps = result.gps[idx]
    for ax, (i, j) in zip(axes, chosen, strict=False):
        # True range only where robot i ranges (lacks GPS): keeps the scale on the readings.
        true = np.where(gps[:, i], np.nan, np.linalg.norm(q[:, i] - q[:, j], axis=-1))
        (m,) = ax.plot(
            t,
            result.range_measured[idx, i, j],
            color=colors[i],
            alpha=0.35,
            linewidth=0.6,
            label="measured",
        )
        m.set_gid("measured")
        (f,) = ax.plot(
            t,
            result.range_filtered[idx, i, j],
            color=colors[i],
            linewidth=2.0,
            label=f"filtered ({result.scenario.estimator.kind})",
        )
        f.set_gid("filtered")
        (tr,) = ax.plot(t, true, color="black", linewidth=0.8, label="true")
        tr.set_gid("true")
        ax.set_title(f"robot {i + 1} → robot {j + 1}", fontsize=10)
        ax.set_ylabel("range [m]")
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.set_xlabel("t [s]")
        # Each panel spans the samples where its link has a reading (robot 3 of the paper
        # only ranges after losing GPS at 600 s).
        has = np.flatnonzero(np.isfinite(result.range_measured[:, i, j]))
        if has.size:
            ax.set_xlim(result.t[has[0]], result.t[has[-1]])
        ax.legend(loc="best", fontsize=7)
    used = axes[: len(chosen)]
    for ax in axes[len(chosen) :]:
        ax.set_visible(False)
    return used


# --- Fig. 7 / Fig. 9 -------------------------------------------------------------------------


MAX_PAIR_ROBOTS = 30
"""Above this many robots the distance figure shows nearest-neighbour statistics, not pairs."""
MAX_STAT_POINTS = 2_000_000
"""Most robot-samples a statistics-over-robots curve is computed from (a large swarm's
long run gets fewer, evenly strided, samples)."""


def _plot_nearest_neighbour_band(ax: Axes, t: NDArray[np.float64], q: NDArray[np.float64]) -> None:
    """Min, median and max over robots of each robot's nearest-neighbour distance (k-d tree)."""
    from scipy.spatial import cKDTree

    nn = np.array([cKDTree(qk).query(qk, k=2)[0][:, 1] for qk in q])  # (T', N)
    lo, mid, hi = nn.min(axis=1), np.median(nn, axis=1), nn.max(axis=1)
    ax.fill_between(t, lo, hi, color="tab:blue", alpha=0.2, label="min–max over robots")
    (ln,) = ax.plot(t, mid, color="tab:blue", linewidth=1.5, label="median")
    ln.set_gid("nearest")
    (ln,) = ax.plot(t, lo, color="tab:blue", linewidth=0.8)
    ln.set_gid("nearest")


def plot_interrobot_distances(result: SimulationResult, ax: Axes | None = None) -> Axes:
    """‖q_i − q_j‖ over time for every pair i < j (paper Fig. 7; Fig. 9 for a ``raw`` run).

    Thin lines, one per pair; horizontal lines at the lattice spacing d (black dashed), the
    interaction range r (grey dashed) and 0.5·d (red dotted: the collision threshold of the
    acceptance test); the samples after ``scenario.settle_time`` (where lattice metrics are
    computed) are shaded.

    Parameters
    ----------
    result : SimulationResult
    ax : matplotlib Axes, optional

    Returns
    -------
    Axes
        Pair lines have gid ``"pair"`` (N(N−1)/2), the thresholds ``"d"``, ``"r"``,
        ``"collision"``, the shading ``"settled"``.
    """
    if ax is None:
        ax = _new_axes(1, 1, (8.0, 4.5))[0]
    n = result.n_robots
    idx = _thin(result.t.size)
    if n > MAX_PAIR_ROBOTS:
        idx = _thin(result.t.size, min(MAX_POINTS, max(2, MAX_STAT_POINTS // n)))
    t = result.t[idx]
    q = result.q_true[idx]
    if n > MAX_PAIR_ROBOTS:
        _plot_nearest_neighbour_band(ax, t, q)
        title = f"Nearest-neighbour distances of {count_text(n)} robots"
    else:
        iu, ju = np.triu_indices(n, 1)
        dist = np.linalg.norm(q[:, iu] - q[:, ju], axis=-1)  # (T', P)
        from matplotlib import colormaps

        cmap = colormaps["viridis"]
        n_pairs = iu.size
        for p in range(n_pairs):
            colour = cmap(0.85 * p / max(1, n_pairs - 1))
            (ln,) = ax.plot(t, dist[:, p], linewidth=0.8, alpha=0.85, color=colour)
            ln.set_gid("pair")
        title = f"Inter-robot distances, {n_pairs} pairs (cf. paper Fig. 7)"
    fl = result.scenario.flocking
    for y, gid, style, lab in (
        (fl.r, "r", {"color": "0.5", "linestyle": "--"}, f"r = {fl.r:g} m"),
        (fl.d, "d", {"color": "black", "linestyle": "--"}, f"d = {fl.d:g} m"),
        (0.5 * fl.d, "collision", {"color": "red", "linestyle": ":"}, f"0.5 d = {0.5 * fl.d:g} m"),
    ):
        ax.axhline(y, linewidth=1.5, label=lab, **style).set_gid(gid)
    settle = result.scenario.settle_time
    if 0.0 < settle < result.t[-1]:
        ax.axvspan(
            settle,
            result.t[-1],
            color="tab:green",
            alpha=0.07,
            linewidth=0,
            label=f"t ≥ settle time ({settle:g} s)",
        ).set_gid("settled")
    _mark_times(ax, result, robot_colors(n), label=True)
    ax.set_xlim(result.t[0], result.t[-1])
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\|q_i - q_j\|$ [m]")
    ax.set_title(title)
    ax.grid(True, linewidth=0.4, alpha=0.5)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    return ax


# --- estimation error ------------------------------------------------------------------------


def _moving_mean(x: NDArray[np.float64], width: int) -> NDArray[np.float64]:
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


def _moving_rms(x: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """Centred moving RMS of ``x`` over ``width`` samples (NaN handling of :func:`_moving_mean`)."""
    return np.sqrt(_moving_mean(x * x, width))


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
    idx = _thin(result.t.size, min(MAX_POINTS, max(2, MAX_STAT_POINTS // denied.size)))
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
        ax = _new_axes(1, 1, (8.0, 4.0))[0]
    denied = denied_robots(result)
    if denied.size == 0:
        _no_data(ax)
        ax.set_title("Position estimation error")
        return ax
    if denied.size > MAX_LEGEND_ROBOTS:
        _plot_error_statistics(ax, result, denied)
        sigma = result.scenario.range_sensor.noise_std
        if sigma > 0:
            label = f"range noise σ = {sigma:g} m"
            ax.axhline(sigma, color="0.4", linestyle="-.", linewidth=1.0, label=label).set_gid(
                "sigma"
            )
        _mark_times(ax, result, robot_colors(result.n_robots), label=True)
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
    idx = _thin(result.t.size)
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
    sigma = result.scenario.range_sensor.noise_std
    if sigma > 0:
        ax.axhline(
            sigma, color="0.4", linestyle="-.", linewidth=1.0, label=f"range noise σ = {sigma:g} m"
        ).set_gid("sigma")
    _mark_times(ax, result, colors, label=False)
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


# --- saving ----------------------------------------------------------------------------------


def _agg_figure(figsize: tuple[float, float]) -> Figure:
    """A figure outside pyplot's registry with an Agg canvas: headless and garbage-collected."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> None:
    """Write a PNG via a temporary file and rename (no half-written figure after a crash)."""
    with atomic_file(path) as fh:
        fig.savefig(fh, format="png", dpi=DPI)


def _range_figure(result: SimulationResult) -> Figure:
    n_panels = max(1, len(choose_links(result)))
    ncols = 1 if n_panels == 1 else 2
    nrows = math.ceil(n_panels / ncols)
    fig = _agg_figure((5.0 * ncols, 1.0 + 2.6 * nrows))
    plot_ranges(result, axes=list(fig.subplots(nrows, ncols, squeeze=False).ravel()))
    return fig


def save_figures(
    result: SimulationResult,
    out_dir: str | Path,
    progress: Callable[[int, int], None] | None = None,
) -> list[Path]:
    """Write the five figures of a run as PNG files into ``out_dir``.

    ``trajectories.png`` (Fig. 4/8), ``positions.png`` (Fig. 5), ``ranges.png`` (Fig. 6),
    ``interrobot_distances.png`` (Fig. 7/9) and ``estimation_error.png``, at 120 dpi, each
    titled with the scenario name, the estimator and the seed. Uses the Agg canvas directly
    (works headless, leaves pyplot untouched, no figure left open).

    Parameters
    ----------
    result : SimulationResult
    out_dir : str or Path
        Created if missing.
    progress : callable(step, total), optional
        Called after each figure is written: ``progress(k, 5)`` (the signature of
        :func:`avtflock.sim.engine.simulate`'s ``progress``).

    Returns
    -------
    list of Path
        The files written, in the order above.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = result.scenario
    suptitle = f"{sc.name} — estimator {sc.estimator.kind}, seed {result.seed}"
    changes = {k: v for k, v in changed_keys(sc).items() if k != "estimator.kind"}
    if changes:  # two runs with different overrides never get the same title
        suptitle += f"\n{describe_changes(changes)}"

    def single(
        figsize: tuple[float, float], draw: Callable[[SimulationResult, Axes], Axes]
    ) -> Callable[[SimulationResult], Figure]:
        def make(res: SimulationResult) -> Figure:
            fig = _agg_figure(figsize)
            draw(res, fig.subplots())
            return fig

        return make

    def positions(res: SimulationResult) -> Figure:
        fig = _agg_figure((8.5, 6.0))
        plot_positions_vs_time(res, axes=list(fig.subplots(2, 1, sharex=True)))
        return fig

    makers: tuple[Callable[[SimulationResult], Figure], ...] = (
        single((8.0, 6.5), plot_trajectories),
        positions,
        _range_figure,
        single((8.5, 4.8), plot_interrobot_distances),
        single((8.5, 4.5), plot_estimation_error),
    )
    paths = []
    for name, make in zip(FIGURE_FILES, makers, strict=True):
        fig = make(result)
        try:
            fig.suptitle(suptitle, fontsize=11)
            path = out / name
            _save(fig, path)
            paths.append(path)
        finally:
            fig.clear()
        if progress is not None:
            progress(len(paths), len(FIGURE_FILES))
    return paths


# --- sweeps ----------------------------------------------------------------------------------

import typing as _typing  # noqa: E402  (appended section; kept apart from the run figures)

if _typing.TYPE_CHECKING:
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
        ax = _new_axes(1, 1, (7.0, 4.5))[0]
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
        fig = _agg_figure((7.0, 4.5))
        try:
            plot_sweep(result, metric, ax=fig.subplots())
            path = out / f"{metric}.png"
            _save(fig, path)
            paths.append(path)
        finally:
            fig.clear()
    return paths


# --- comparing estimators --------------------------------------------------------------------

COMPARE_FIGURE_FILES = ("error_vs_time.png", "rmse_vs_noise.png")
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
        axes = _new_axes(nrows, ncols, (6.0 * ncols, 1.2 + 2.6 * nrows), sharex=True)
    if len(axes) < k:
        raise ValueError(f"plot_error_vs_time needs {k} axes (one per robot), got {len(axes)}")
    t = np.asarray(t, dtype=float)
    dt_rec = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    if window is None:
        window = max(dt_rec, float(t[-1] - t[0]) / 100.0) if t.size > 1 else 0.0
    width = int(round(window / dt_rec)) if window > 0 else 0
    idx = _thin(t.size)

    def smooth(x: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.where(np.isfinite(x), x, np.nan)
        y = _moving_mean(x, width) if width > 1 else x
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
        _no_data(axes[0])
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
        axes = _new_axes(nrows, ncols, (5.5 * ncols, 1.2 + 3.2 * nrows))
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
        _no_data(axes[0])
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
    fig = _agg_figure((size[0] * ncols, 1.2 + size[1] * nrows))
    try:
        axes = list(fig.subplots(nrows, ncols, squeeze=False, sharex=sharex).ravel())
        draw(axes)
        # A one-panel figure is narrower than a long title: wrapped, and constrained layout
        # makes room for every line.
        fig.suptitle(wrap_title(fig, title, fontsize=10), fontsize=10)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        _save(fig, path)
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
