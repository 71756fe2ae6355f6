"""The safety filter's figure of one run (``safety.png``; with ``[safety] enabled`` only).

What the CBF filter (:mod:`avtflock.model.safety`) did over time and what it kept: the top
panel is the fraction of robots whose flocking command the filter changed at each recorded
sample (any status but unchanged, ``SimulationResult.safety_status``), the fraction for which
only the input box was active (status box-only: the command clipped as the unicycle's
saturation would have clipped it, no barrier active), and the fraction for which it was
infeasible (the least-violating command); the bottom panel is the smallest
true distance between two robots and the smallest true clearance from a robot to an obstacle
surface at each sample, from ``q_true``, against the filter's bounds ``safety.min_distance``
(D) and ``safety.obstacle_margin`` (dashed). The filter only knows beliefs: the bottom panel
is what it achieved in truth.

Drawn like the other figures of a run (:mod:`avtflock.viz.run_figures`, whose
:func:`~avtflock.viz.run_figures.save_figures` writes it when the run has a
``safety_status``): into the ``axes=`` given or a new pyplot figure, artists named by
``gid``. The series are computed by :func:`safety_series` (no drawing), so that callers and
tests can check the curves against it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from numpy.typing import NDArray

from avtflock.model.obstacles import obstacle_clearance
from avtflock.model.safety import BOX_ONLY, INFEASIBLE, UNCHANGED
from avtflock.sim.results import SimulationResult
from avtflock.viz._figure_common import (
    MAX_POINTS,
    MAX_STAT_POINTS,
    count_text,
    mark_times,
    new_axes,
    no_data,
    robot_colors,
    thin,
)

SAFETY_FIGURE_FILE = "safety.png"
"""The file :func:`avtflock.viz.run_figures.save_figures` writes for a run with the filter."""

DENSE_MAX_ROBOTS = 30
"""Up to this many robots the minimum distance is taken over every pair; above, from a k-d
tree's nearest neighbours (the same number, computed in O(N log N) per sample)."""

OFF_TEXT = "safety filter off (no safety_status)"


@dataclass(frozen=True)
class SafetySeries:
    """The numbers of the safety figure at the samples ``idx`` of the run (thinned).

    Attributes
    ----------
    idx : (T',) int — the recorded samples used (every k-th, the last kept).
    t : (T',) s.
    active : (T',) — fraction of robots whose command the filter changed (status ≥ 1).
    box_only : (T',) — fraction of robots for which only the input box was active (status 3,
        BOX_ONLY; included in ``active``).
    infeasible : (T',) — fraction of robots for which it was infeasible (status 2).
    min_distance : (T',) m — smallest true distance between two robots (NaN: < 2 robots).
    min_clearance : (T',) m or None — smallest true clearance to an obstacle surface
        (negative: inside); None without obstacles.
    bound : m — D, ``safety.min_distance`` resolved (0.5 d when unset).
    obstacle_margin : m — ``safety.obstacle_margin``.
    """

    idx: NDArray[np.intp]
    t: NDArray[np.float64]
    active: NDArray[np.float64]
    box_only: NDArray[np.float64]
    infeasible: NDArray[np.float64]
    min_distance: NDArray[np.float64]
    min_clearance: NDArray[np.float64] | None
    bound: float
    obstacle_margin: float


def _min_pair_distance(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Smallest distance between two robots at each sample, (T, N, 2) → (T,)."""
    t, n, _ = q.shape
    if n < 2:
        return np.full(t, np.nan)
    if n <= DENSE_MAX_ROBOTS:
        iu, ju = np.triu_indices(n, 1)
        return np.linalg.norm(q[:, iu] - q[:, ju], axis=-1).min(axis=1)
    from scipy.spatial import cKDTree

    return np.array([cKDTree(qk).query(qk, k=2)[0][:, 1].min() for qk in q])


def safety_series(result: SimulationResult) -> SafetySeries:
    """The curves of :func:`plot_safety` (module docstring), without drawing.

    Long runs are thinned to at most :data:`~avtflock.viz.run_figures.MAX_POINTS` samples,
    large swarms to at most :data:`~avtflock.viz.run_figures.MAX_STAT_POINTS` robot-samples
    (as the distance figure does). Raises ``ValueError`` if the run has no ``safety_status``.
    """
    status = result.safety_status
    if status is None:
        raise ValueError("safety_series: the run has no safety_status (filter off)")
    n = result.n_robots
    idx = thin(result.t.size, min(MAX_POINTS, max(2, MAX_STAT_POINTS // max(n, 1))))
    s = status[idx]
    q = result.q_true[idx]
    sc = result.scenario
    clearance = None
    if sc.obstacles.count:
        clearance = obstacle_clearance(sc.obstacles, q.reshape(-1, 2)).min(axis=1)
        clearance = clearance.reshape(q.shape[0], n).min(axis=1)
    return SafetySeries(
        idx=idx,
        t=result.t[idx],
        active=(s > UNCHANGED).mean(axis=1),
        box_only=(s == BOX_ONLY).mean(axis=1),
        infeasible=(s == INFEASIBLE).mean(axis=1),
        min_distance=_min_pair_distance(q),
        min_clearance=clearance,
        bound=sc.safety.resolve_min_distance(sc.flocking.d),
        obstacle_margin=float(sc.safety.obstacle_margin),
    )


def _percent(metrics: dict, key: str) -> str:
    value = metrics.get(key)
    return f"{100 * value:.1f} %" if isinstance(value, int | float) else "—"


def plot_safety(result: SimulationResult, axes: Sequence[Axes] | None = None) -> list[Axes]:
    """What the safety filter did and kept over time, two stacked panels (module docstring).

    Top: the fraction of robots whose command the filter changed at each recorded sample
    (gid ``"active"``: any status but unchanged), the fraction for which only the input box was
    active (``"box_only"``) and the fraction for which it was infeasible (``"infeasible"``), in
    [0, 1]; the title gives the run's totals over every step (``safety_active_fraction``,
    ``safety_box_only_fraction``, ``safety_infeasible_count`` of ``metrics.json``). Bottom: the
    smallest true inter-robot distance (``"min_distance"``) and the smallest true obstacle
    clearance (``"min_clearance"``, with obstacles only) at each sample, with D
    (``"min_distance_bound"``, red dashed) and the obstacle margin (``"obstacle_margin"``,
    dashed). Its y axis ends at max(1.5 r, 1.1 × the largest minimum distance): a clearance far
    from every obstacle leaves the panel at the top. Vertical lines: GPS losses and reference
    switches (:func:`~avtflock.viz.run_figures.plot_positions_vs_time`'s).

    The curves are :func:`safety_series` (thinned as it says). Without a ``safety_status``
    (filter off, or a run directory written before it was saved) the top panel says so and
    the bottom one is hidden.

    Parameters
    ----------
    result : SimulationResult
    axes : two matplotlib Axes, optional
        ``[top, bottom]``; a new pyplot figure with a shared time axis if not given.

    Returns
    -------
    list of Axes
        ``[top, bottom]``.
    """
    if axes is None:
        axes = new_axes(2, 1, (8.0, 5.5), sharex=True)
    axes = list(axes)
    if len(axes) != 2:
        raise ValueError(f"plot_safety needs 2 axes, got {len(axes)}")
    top, bottom = axes
    if result.safety_status is None:
        no_data(top, OFF_TEXT)
        top.set_title("Safety filter")
        bottom.set_visible(False)
        return axes
    s = safety_series(result)
    n = result.n_robots
    colors = robot_colors(n)
    (ln,) = top.plot(
        s.t, s.active, color="tab:orange", linewidth=1.0, label="command changed by the filter"
    )
    ln.set_gid("active")
    (ln,) = top.plot(
        s.t, s.box_only, color="tab:gray", linewidth=0.8, label="input box only (no barrier)"
    )
    ln.set_gid("box_only")
    (ln,) = top.plot(
        s.t, s.infeasible, color="tab:red", linewidth=1.2, label="infeasible (least violation)"
    )
    ln.set_gid("infeasible")
    top.set_ylim(-0.02, 1.02)
    top.set_ylabel(f"fraction of\n{count_text(n)} robots")
    m = result.metrics
    infeasible = m.get("safety_infeasible_count")
    top.set_title(
        f"Safety filter: command changed at {_percent(m, 'safety_active_fraction')} of "
        f"robot-steps\n(input box only {_percent(m, 'safety_box_only_fraction')}), infeasible at "
        f"{'—' if infeasible is None else count_text(int(infeasible))}",
        fontsize=10,
    )

    (ln,) = bottom.plot(
        s.t, s.min_distance, color="tab:blue", linewidth=1.2, label="closest two robots (true)"
    )
    ln.set_gid("min_distance")
    bottom.axhline(
        s.bound, color="tab:red", linestyle="--", linewidth=1.4, label=f"D = {s.bound:g} m"
    ).set_gid("min_distance_bound")
    lows = [np.nanmin(s.min_distance)] if np.isfinite(s.min_distance).any() else []
    if s.min_clearance is not None:
        (ln,) = bottom.plot(
            s.t,
            s.min_clearance,
            color="tab:brown",
            linewidth=1.2,
            label="closest robot to an obstacle surface (true)",
        )
        ln.set_gid("min_clearance")
        bottom.axhline(
            s.obstacle_margin,
            color="tab:brown",
            linestyle="--",
            linewidth=1.2,
            label=f"obstacle margin = {s.obstacle_margin:g} m",
        ).set_gid("obstacle_margin")
        lows.append(float(np.min(s.min_clearance)))
    highs = s.min_distance[np.isfinite(s.min_distance)]
    top_y = max(1.5 * result.scenario.flocking.r, 1.1 * float(highs.max()) if highs.size else 0)
    bottom.set_ylim(min([0.0, *(1.1 * x for x in lows)]), top_y)
    bottom.set_ylabel("distance [m]")
    bottom.set_xlabel("t [s]")
    for ax in axes:
        mark_times(ax, result, colors, label=ax is bottom)
        ax.set_xlim(result.t[0], result.t[-1])
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    return axes
