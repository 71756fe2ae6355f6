"""Figures of one run (paper Fig. 4-9), drawn from its ``SimulationResult``.

Plotting is separate from computation: every function takes a finished result, draws into the
``ax=``/``axes=`` it is given (or into a new pyplot figure when none is given) and returns the
axes it drew on. :func:`save_figures` writes the five figures of a run, these four and
:func:`avtflock.viz.error_figure.plot_estimation_error`, and a sixth, ``safety.png``
(:func:`avtflock.viz.safety_figure.plot_safety`), when the run has the safety filter's
status (``[safety] enabled``; :func:`figure_files`); it never touches pyplot: it draws on
bare :class:`matplotlib.figure.Figure` objects with an Agg canvas, so it works headless,
whatever backend the user selected, and leaves no figure open.

Robot labels use the paper's 1-based ids ("robot 1" is index 0). Long runs are thinned to at
most ``MAX_POINTS`` samples per curve (every k-th sample, the last one kept), which is
invisible at print resolution and keeps a 20 000-sample run well under a second per figure.
Large swarms are drawn at a bounded cost: above ``MAX_LEGEND_ROBOTS`` robots no per-robot
legend, curves of at most ``MAX_DRAWN_ROBOTS`` evenly spaced robots (one LineCollection), and
statistics over all robots where a curve per robot would not be readable. Those limits and
the helpers :func:`robot_colors`, :func:`shown_robots`, :func:`count_text`,
:func:`denied_robots` and :func:`gps_loss_times` are shared by every figure of
:mod:`avtflock.viz` (defined in its private ``_figure_common``) and imported from here.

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
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from numpy.typing import NDArray

from avtflock.io.config import changed_keys, describe_changes
from avtflock.sim.results import SimulationResult
from avtflock.viz._figure_common import (
    MAX_DRAWN_ROBOTS,
    MAX_LEGEND_ROBOTS,
    MAX_POINTS,
    MAX_STAT_POINTS,
    NO_DENIED_TEXT,
    REF_STYLE,
    agg_figure,
    count_text,
    denied_robots,
    gps_loss_times,
    line_collection,
    mark_times,
    new_axes,
    no_data,
    reference_with_breaks,
    robot_colors,
    save_png,
    shown_robots,
    thin,
)
from avtflock.viz.error_figure import plot_estimation_error
from avtflock.viz.safety_figure import SAFETY_FIGURE_FILE, plot_safety

__all__ = [
    "FIGURE_FILES",
    "MAX_DRAWN_ROBOTS",
    "MAX_LEGEND_ROBOTS",
    "MAX_PAIR_ROBOTS",
    "MAX_POINTS",
    "MAX_STAT_POINTS",
    "choose_links",
    "count_text",
    "denied_robots",
    "figure_files",
    "gps_loss_times",
    "plot_interrobot_distances",
    "plot_positions_vs_time",
    "plot_ranges",
    "plot_trajectories",
    "robot_colors",
    "save_figures",
    "shown_robots",
]

FIGURE_FILES = (
    "trajectories.png",
    "positions.png",
    "ranges.png",
    "interrobot_distances.png",
    "estimation_error.png",
)
"""The files :func:`save_figures` writes for every run, in its order."""

SAFETY_FIGURE = SAFETY_FIGURE_FILE
"""The figure :func:`save_figures` adds after :data:`FIGURE_FILES` for a run with the safety
filter's status (``SimulationResult.safety_status``)."""


def figure_files(result: SimulationResult) -> tuple[str, ...]:
    """The files :func:`save_figures` writes for ``result``, in its order:
    :data:`FIGURE_FILES`, then :data:`SAFETY_FIGURE` if the run has a ``safety_status``."""
    return FIGURE_FILES + ((SAFETY_FIGURE,) if result.safety_status is not None else ())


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
        ax = new_axes(1, 1, (7.0, 6.0))[0]
    n = result.n_robots
    colors = robot_colors(n)
    many = n > MAX_LEGEND_ROBOTS
    drawn = shown_robots(n)
    idx = thin(result.t.size)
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

    t_ref, q_ref = reference_with_breaks(result, idx)
    (ln,) = ax.plot(q_ref[:, 0], q_ref[:, 1], zorder=2, **REF_STYLE)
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
        line_collection(
            ax, beliefs.transpose(1, 0, 2), [colors[i] for i in seen], "belief", **style
        )
        paths = q[:, drawn].transpose(1, 0, 2)
        line_collection(
            ax, paths, [colors[i] for i in drawn], "trajectory", linewidth=0.8, zorder=3
        )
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
        Line2D([], [], label="reference $q_d$", **REF_STYLE),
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
        axes = new_axes(2, 1, (8.0, 5.5), sharex=True)
    axes = list(axes)
    if len(axes) != 2:
        raise ValueError(f"plot_positions_vs_time needs 2 axes, got {len(axes)}")
    n = result.n_robots
    colors = robot_colors(n)
    many = n > MAX_LEGEND_ROBOTS
    drawn = shown_robots(n)
    idx = thin(result.t.size)
    t = result.t[idx]
    t_ref, q_ref = reference_with_breaks(result, idx)
    for k, (ax, name) in enumerate(zip(axes, ("x", "y"), strict=True)):
        if many:  # one collection: hundreds of Line2D cost seconds to lay out and draw
            ys = result.q_true[idx][:, drawn, k].T  # (robots, T')
            curves = np.stack([np.broadcast_to(t, ys.shape), ys], axis=-1)
            line_collection(ax, curves, [colors[i] for i in drawn], "trajectory", linewidth=0.6)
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
        (ln,) = ax.plot(t_ref, q_ref[:, k], label="reference $q_d$", **REF_STYLE)
        ln.set_gid("reference")
        mark_times(ax, result, colors, label=k == 0)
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
        axes = new_axes(nrows, ncols, (5.0 * ncols, 2.8 * nrows))
    axes = list(axes)
    if not chosen:
        text = NO_DENIED_TEXT if denied_robots(result).size == 0 else "no range reading"
        no_data(axes[0], text)
        axes[0].set_title("Measured vs filtered ranges (cf. paper Fig. 6)")
        for ax in axes[1:]:
            ax.set_visible(False)
        return axes[:1]

    colors = robot_colors(result.n_robots)
    idx = thin(result.t.size)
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
    acceptance test); the samples after ``scenario.simulation.settle_time`` (where lattice
    metrics are computed) are shaded.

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
        ax = new_axes(1, 1, (8.0, 4.5))[0]
    n = result.n_robots
    idx = thin(result.t.size)
    if n > MAX_PAIR_ROBOTS:
        idx = thin(result.t.size, min(MAX_POINTS, max(2, MAX_STAT_POINTS // n)))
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
    settle = result.scenario.simulation.settle_time
    if 0.0 < settle < result.t[-1]:
        ax.axvspan(
            settle,
            result.t[-1],
            color="tab:green",
            alpha=0.07,
            linewidth=0,
            label=f"t ≥ settle time ({settle:g} s)",
        ).set_gid("settled")
    mark_times(ax, result, robot_colors(n), label=True)
    ax.set_xlim(result.t[0], result.t[-1])
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\|q_i - q_j\|$ [m]")
    ax.set_title(title)
    ax.grid(True, linewidth=0.4, alpha=0.5)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    return ax


# --- saving ----------------------------------------------------------------------------------


def _range_figure(result: SimulationResult) -> Figure:
    n_panels = max(1, len(choose_links(result)))
    ncols = 1 if n_panels == 1 else 2
    nrows = math.ceil(n_panels / ncols)
    fig = agg_figure((5.0 * ncols, 1.0 + 2.6 * nrows))
    plot_ranges(result, axes=list(fig.subplots(nrows, ncols, squeeze=False).ravel()))
    return fig


def save_figures(
    result: SimulationResult,
    out_dir: str | Path,
    progress: Callable[[int, int], None] | None = None,
) -> list[Path]:
    """Write the figures of a run as PNG files into ``out_dir`` (:func:`figure_files`).

    ``trajectories.png`` (Fig. 4/8), ``positions.png`` (Fig. 5), ``ranges.png`` (Fig. 6),
    ``interrobot_distances.png`` (Fig. 7/9), ``estimation_error.png`` and, for a run with
    the safety filter's status (``[safety] enabled``), ``safety.png``
    (:func:`avtflock.viz.safety_figure.plot_safety`), at 120 dpi, each titled with the
    scenario name, the estimator and the seed. Uses the Agg canvas directly (works headless,
    leaves pyplot untouched, no figure left open).

    Parameters
    ----------
    result : SimulationResult
    out_dir : str or Path
        Created if missing.
    progress : callable(step, total), optional
        Called after each figure is written: ``progress(k, total)``, total 5 (6 with the
        safety figure; the signature of :func:`avtflock.sim.engine.simulate`'s ``progress``).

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
            fig = agg_figure(figsize)
            draw(res, fig.subplots())
            return fig

        return make

    def stacked(
        draw: Callable[[SimulationResult, list[Axes]], list[Axes]],
    ) -> Callable[[SimulationResult], Figure]:
        def make(res: SimulationResult) -> Figure:
            fig = agg_figure((8.5, 6.0))
            draw(res, list(fig.subplots(2, 1, sharex=True)))
            return fig

        return make

    makers: tuple[Callable[[SimulationResult], Figure], ...] = (
        single((8.0, 6.5), plot_trajectories),
        stacked(plot_positions_vs_time),
        _range_figure,
        single((8.5, 4.8), plot_interrobot_distances),
        single((8.5, 4.5), plot_estimation_error),
        stacked(plot_safety),
    )
    names = figure_files(result)
    paths = []
    for name, make in zip(names, makers[: len(names)], strict=True):
        fig = make(result)
        try:
            fig.suptitle(suptitle, fontsize=11)
            path = out / name
            save_png(fig, path)
            paths.append(path)
        finally:
            fig.clear()
        if progress is not None:
            progress(len(paths), len(names))
    return paths
