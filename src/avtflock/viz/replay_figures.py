"""Figures of a replay (``avtflock replay``): estimators run again on a recorded range log.

A log holds one or many robots, estimates at irregular time stamps and, when it was
recorded with ground truth, the true positions. Every function here draws plain arrays it
is given (nothing is computed from a log or a scenario) and writes one PNG, returning its
path:

- :func:`trajectory_figure` — x–y paths: truth grey, each estimator's estimates in its colour,
  the fixed anchors as labelled triangles;
- :func:`error_figure` — position error against time, one colour per estimator;
- :func:`residual_figure` — range residuals (measured − true distance) per link, one small
  panel per link with its bias, σ, MAD and reading count;
- :func:`replay_compare_figure` — RMSE / p95 / max position error and the cost per reading of
  each estimator as horizontal bars.

Series are ``(t, robot, value)`` triples of equal length: time stamps (s, any order, not
necessarily shared by the robots), robot ids (any ints) and the value at each stamp; NaN
values (an estimator not yet initialised, no truth at that stamp) are left out, breaking a
line. Each line is thinned to at most :data:`MAX_LINE_POINTS` points. Files are written
from Agg canvases (:func:`~avtflock.viz._figure_common.agg_figure`), no pyplot state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import ArrayLike, NDArray

from avtflock.viz._figure_common import (
    MAX_DRAWN_ROBOTS,
    agg_figure,
    count_text,
    no_data,
    save_png,
    shown_robots,
    thin,
)
from avtflock.viz.compare_figures import estimator_color, wrap_title

Series = tuple[ArrayLike, ArrayLike, ArrayLike]
"""``(t, robot, value)``: time stamps (N,) s, robot ids (N,) and values (N,) or (N, 2)."""

MAX_LINE_POINTS = 5000
"""Most points drawn per line (per robot and estimator, or per residual panel)."""
MAX_RESIDUAL_PANELS = 12
"""Most links :func:`residual_figure` draws (those with the most readings)."""
MAX_ROBOT_LABELS = 10
"""Up to this many robots the trajectory figure writes each robot's id at its start."""
NO_RESIDUALS_TEXT = "no truth in the log: no residuals"
_TRUTH_COLOR = "0.55"
_MEDIAN_BINS = 200
_METRICS = (
    ("position_rmse_m", "RMSE", "tab:blue"),
    ("p95_error_m", "p95", "tab:orange"),
    ("max_error_m", "max", "tab:red"),
)


# ----------------------------------------------------------------------------- helpers


def estimator_colors(names: Sequence[str]) -> dict[str, tuple[float, float, float, float]]:
    """A distinct colour per estimator name: the colour of a known estimator kind is the one
    of every comparison figure (:func:`~avtflock.viz.compare_figures.estimator_color`), other
    names (e.g. ``"ekf (tuned)"``) get the ``tab10`` colours no known kind of ``names`` uses."""
    from matplotlib import colormaps

    tab10 = colormaps["tab10"]
    out: dict[str, tuple[float, float, float, float]] = {}
    unknown = []
    for name in names:
        color = estimator_color(name)
        if color == (0.5, 0.5, 0.5, 1.0):  # not a known kind
            unknown.append(name)
        else:
            out[name] = tuple(color)
    used = set(out.values())
    free = [tuple(tab10(i)) for i in range(10) if tuple(tab10(i)) not in used]
    if len(unknown) > len(free):
        turbo = colormaps["turbo"]
        free += [tuple(c) for c in turbo(np.linspace(0.05, 0.95, len(unknown))).tolist()]
    for name, color in zip(unknown, free, strict=False):
        out[name] = color
    return {name: out[name] for name in names}


def _split(series: Series, width: int) -> dict[int, tuple[NDArray[np.float64], NDArray]]:
    """Per robot id (sorted) its ``(t, values)`` in time order; values (n,) or (n, 2)."""
    t = np.asarray(series[0], dtype=float).ravel()
    robot = np.asarray(series[1]).ravel().astype(np.int64)
    v = np.asarray(series[2], dtype=float)
    v = v.reshape(t.size, width) if width > 1 else v.ravel()
    if robot.size != t.size or v.shape[0] != t.size:
        raise ValueError(
            f"t, robot and values differ in length ({t.size}, {robot.size}, {v.shape[0]})"
        )
    out = {}
    for r in np.unique(robot):
        sel = np.flatnonzero(robot == r)
        order = sel[np.argsort(t[sel], kind="stable")]
        out[int(r)] = (t[order], v[order])
    return out


def _thinned(t: NDArray[np.float64], v: NDArray) -> tuple[NDArray[np.float64], NDArray]:
    idx = thin(t.size, MAX_LINE_POINTS)
    return t[idx], v[idx]


def _shown_ids(ids: Sequence[int]) -> list[int]:
    """All robot ids, or :data:`MAX_DRAWN_ROBOTS` evenly spaced ones of a huge swarm."""
    ids = sorted(ids)
    return [ids[i] for i in shown_robots(len(ids), MAX_DRAWN_ROBOTS)]


def _finish(fig: Figure, path: str | Path, title: str) -> Path:
    if title:
        fig.suptitle(wrap_title(fig, title, fontsize=10), fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_png(fig, path)
    return path


def _legend_outside(ax: Axes, handles: list, **kw: object) -> None:
    ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8,
        frameon=False, **kw,
    )  # fmt: skip


# ----------------------------------------------------------------------------- trajectories


def _draw_anchors(ax: Axes, anchors: Mapping[int, tuple[float, float]]) -> None:
    if not anchors:
        return
    xy = np.array([anchors[k] for k in anchors], dtype=float).reshape(-1, 2)
    sc = ax.scatter(
        xy[:, 0], xy[:, 1], marker="^", s=70, color="black", edgecolors="white",
        linewidths=0.8, zorder=5,
    )  # fmt: skip
    sc.set_gid("anchors")
    fontsize = 8 if len(anchors) <= 30 else 6
    for key, (x, y) in zip(anchors, xy, strict=True):
        ax.annotate(
            str(key), (x, y), xytext=(5, 5), textcoords="offset points", fontsize=fontsize,
            color="black", zorder=6,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7},
        )  # fmt: skip


def trajectory_figure(
    path: str | Path,
    estimates: Mapping[str, Series],
    truth: Series | None,
    anchors: Mapping[int, tuple[float, float]],
    title: str = "",
) -> Path:
    """The x–y paths of a replay (equal aspect), written as a PNG.

    The legend has one entry per estimator (and for the truth and the anchors), never one
    per robot; up to :data:`MAX_ROBOT_LABELS` robots have their id written at their first
    position. Every line has at most :data:`MAX_LINE_POINTS` points; a swarm larger than
    :data:`~avtflock.viz._figure_common.MAX_DRAWN_ROBOTS` draws evenly spaced robots.

    Parameters
    ----------
    path : where the PNG goes (parent directories are made).
    estimates : mapping estimator name → ``(t, robot, xy)``
        Time stamps (N,) s, robot ids (N,), estimated positions (N, 2) m (NaN: none yet).
        Each estimator is one colour (:func:`estimator_colors`), a thin line per robot.
    truth : ``(t, robot, xy)`` or None
        The true positions, a thick light-grey line per robot (thinner above 5 robots,
        thinner still above 10, so that a swarm of 20 stays readable).
    anchors : mapping anchor id → (x, y) m — black triangles labelled with their id.
    title : figure title.
    """
    from matplotlib.collections import LineCollection

    colors = estimator_colors(list(estimates))
    split_est = {name: _split(s, 2) for name, s in estimates.items()}
    split_truth = _split(truth, 2) if truth is not None else {}
    ids = set(split_truth)
    for per_robot in split_est.values():
        ids |= set(per_robot)
    shown = _shown_ids(list(ids))
    n = len(ids)
    truth_width = 4.0 if n <= 5 else (2.5 if n <= 10 else 1.5)
    est_width = 1.1 if n <= 5 else 0.8

    fig = agg_figure((9.0, 7.0))
    try:
        ax = fig.add_subplot()
        handles: list = []
        if split_truth:
            curves = [_thinned(*split_truth[r])[1] for r in shown if r in split_truth]
            coll = LineCollection(
                curves, colors=_TRUTH_COLOR, linewidths=truth_width, alpha=0.6, zorder=1,
                capstyle="round", joinstyle="round",
            )  # fmt: skip
            coll.set_gid("truth")
            ax.add_collection(coll, autolim=True)
            handles.append(
                Line2D([], [], color=_TRUTH_COLOR, alpha=0.6, linewidth=truth_width,
                       label="truth")
            )  # fmt: skip
        for z, (name, per_robot) in enumerate(split_est.items()):
            curves = [_thinned(*per_robot[r])[1] for r in shown if r in per_robot]
            finite = sum(int(np.isfinite(c).all(axis=1).sum()) for c in curves)
            coll = LineCollection(
                curves, colors=[colors[name]], linewidths=est_width, alpha=0.8, zorder=2 + z
            )
            coll.set_gid(f"estimate:{name}")
            if finite:
                ax.add_collection(coll, autolim=True)
            label = name if finite else f"{name} (no estimate)"
            handles.append(Line2D([], [], color=colors[name], linewidth=1.5, label=label))
        if n <= MAX_ROBOT_LABELS:
            for r in shown:
                start = _first_position(r, split_truth, split_est)
                if start is not None:
                    ax.plot(*start, marker="o", markersize=4, color="0.25", zorder=4)
                    ax.annotate(
                        f"robot {r}", start, xytext=(-4, -10), textcoords="offset points",
                        fontsize=7, color="0.25", ha="right", zorder=6,
                    )  # fmt: skip
        _draw_anchors(ax, anchors)
        if anchors:
            handles.append(
                Line2D([], [], color="black", marker="^", linestyle="none", markersize=8,
                       label="anchor (id)")
            )  # fmt: skip
        if not ids and not anchors:
            no_data(ax, "no estimates")
        else:
            ax.autoscale_view()
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.grid(True, linewidth=0.4, alpha=0.5)
            robots = f"{count_text(n)} robot" + ("s" if n != 1 else "")
            if len(shown) < n:
                robots += f", {count_text(len(shown))} evenly spaced shown"
            _legend_outside(ax, handles, title=robots, title_fontsize=8)
        ax.set_title("Trajectories: estimates and truth", fontsize=10)
        return _finish(fig, path, title)
    finally:
        fig.clear()


def _first_position(
    robot: int, truth: Mapping[int, tuple], estimates: Mapping[str, Mapping[int, tuple]]
) -> tuple[float, float] | None:
    """The first finite position of a robot: its truth, else its first estimate."""
    sources = [truth.get(robot)] + [per_robot.get(robot) for per_robot in estimates.values()]
    for src in sources:
        if src is None:
            continue
        ok = np.flatnonzero(np.isfinite(src[1]).all(axis=1))
        if ok.size:
            x, y = src[1][ok[0]]
            return float(x), float(y)
    return None


# ----------------------------------------------------------------------------- error


def _binned_median(
    per_robot: Mapping[int, tuple[NDArray[np.float64], NDArray[np.float64]]],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Median of all finite errors in each of at most ``_MEDIAN_BINS`` equal time bins
    (bin centres, medians; NaN in empty bins)."""
    t = np.concatenate([tt for tt, _ in per_robot.values()])
    e = np.concatenate([ee for _, ee in per_robot.values()])
    ok = np.isfinite(t) & np.isfinite(e)
    t, e = t[ok], e[ok]
    if t.size == 0:
        return np.array([]), np.array([])
    per_robot_count = max(1, t.size // max(1, len(per_robot)))
    n_bins = int(min(_MEDIAN_BINS, max(1, per_robot_count)))
    lo, hi = float(t.min()), float(t.max())
    if hi <= lo:
        return np.array([lo]), np.array([np.median(e)])
    edges = np.linspace(lo, hi, n_bins + 1)
    which = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n_bins - 1)
    order = np.argsort(which, kind="stable")
    which, e = which[order], e[order]
    cuts = np.searchsorted(which, np.arange(n_bins + 1))
    med = np.full(n_bins, np.nan)
    for b in range(n_bins):
        if cuts[b + 1] > cuts[b]:
            med[b] = np.median(e[cuts[b] : cuts[b + 1]])
    return 0.5 * (edges[:-1] + edges[1:]), med


def error_figure(path: str | Path, errors: Mapping[str, Series], title: str = "") -> Path:
    """Position error against time, one colour per estimator, written as a PNG.

    Parameters
    ----------
    path : where the PNG goes.
    errors : mapping estimator name → ``(t, robot, err)``
        Time stamps (N,) s, robot ids (N,), position errors ‖q̂ − q‖ (N,) m; NaN (no
        estimate or no truth at that stamp) is left out.
    title : figure title.

    One robot: a line per estimator through every (thinned) error. Several robots: each
    robot's errors as a thin light line in the estimator's colour and, bold, the median over
    robots — as robots are not estimated at shared time stamps, the median of all finite
    errors in each of at most 200 equal time bins (fewer when there are fewer stamps per
    robot). The legend gives each estimator's RMSE over all its finite errors. Linear y axis
    from 0.
    """
    from matplotlib import patheffects
    from matplotlib.collections import LineCollection

    colors = estimator_colors(list(errors))
    split = {name: _split(s, 1) for name, s in errors.items()}
    ids: set[int] = set()
    for per_robot in split.values():
        ids |= set(per_robot)
    n = len(ids)
    fig = agg_figure((9.0, 4.5))
    try:
        ax = fig.add_subplot()
        handles: list = []
        t_min, t_max = math.inf, -math.inf
        for name, per_robot in split.items():
            color = colors[name]
            allerr = np.concatenate([e for _, e in per_robot.values()]) if per_robot else []
            finite = np.asarray(allerr, float)[np.isfinite(allerr)]
            if finite.size == 0:
                handles.append(Line2D([], [], color=color, label=f"{name} (no finite error)"))
                continue
            for tt, _ in per_robot.values():
                if tt.size:
                    t_min, t_max = min(t_min, float(tt.min())), max(t_max, float(tt.max()))
            rmse = float(np.sqrt(np.mean(finite**2)))
            label = f"{name} (RMSE {rmse:.3f} m)"
            if n == 1:
                (tt, ee) = _thinned(*next(iter(per_robot.values())))
                (ln,) = ax.plot(tt, ee, color=color, linewidth=1.2, label=label)
                ln.set_gid(f"error:{name}")
                handles.append(ln)
                continue
            curves = []
            for r in _shown_ids(list(per_robot)):
                tt, ee = _thinned(*per_robot[r])
                curves.append(np.column_stack([tt, ee]))
            alpha = 0.3 if n <= 5 else 0.12
            coll = LineCollection(curves, colors=[color], linewidths=0.6, alpha=alpha)
            coll.set_gid(f"error_robots:{name}")
            ax.add_collection(coll, autolim=True)
            tb, med = _binned_median(per_robot)
            (ln,) = ax.plot(tb, med, color=color, linewidth=2.2, label=label, zorder=3)
            # A white outline keeps the medians apart from the robots' lines beneath.
            ln.set_path_effects([patheffects.Stroke(linewidth=3.6, foreground="white"),
                                 patheffects.Normal()])  # fmt: skip
            ln.set_gid(f"error_median:{name}")
            handles.append(ln)
        if not math.isfinite(t_min):
            no_data(ax, "no finite position error")
        else:
            ax.autoscale_view()
            if t_max > t_min:
                ax.set_xlim(t_min, t_max)
            ax.set_ylim(bottom=0.0)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(r"position error $\|\hat q - q\|$ [m]")
            ax.grid(True, linewidth=0.4, alpha=0.5)
            if n > 1:
                handles += [
                    Line2D([], [], color="0.3", alpha=0.5, linewidth=0.8, label="each robot"),
                    Line2D([], [], color="0.3", linewidth=2.2, label="median over robots"),
                ]
        if handles:
            _legend_outside(ax, handles)
        robots = f"{count_text(n)} robot" + ("s" if n != 1 else "")
        ax.set_title(f"Position error ({robots})", fontsize=10)
        return _finish(fig, path, title)
    finally:
        fig.clear()


# ----------------------------------------------------------------------------- residuals


def residual_stats(residual: ArrayLike) -> dict[str, float]:
    """``bias`` (median), ``sigma`` (sample standard deviation), ``mad`` (median absolute
    deviation from the median, unscaled) and ``n`` of the finite residuals (NaN when none)."""
    r = np.asarray(residual, dtype=float).ravel()
    r = r[np.isfinite(r)]
    if r.size == 0:
        return {"bias": math.nan, "sigma": math.nan, "mad": math.nan, "n": 0}
    bias = float(np.median(r))
    sigma = float(np.std(r, ddof=1)) if r.size > 1 else 0.0
    return {"bias": bias, "sigma": sigma, "mad": float(np.median(np.abs(r - bias))), "n": r.size}


def residual_figure(
    path: str | Path, links: Mapping[str, tuple[ArrayLike, ArrayLike]], title: str = ""
) -> Path:
    """Range residuals (measured − true distance) per link, written as a PNG.

    Parameters
    ----------
    path : where the PNG goes.
    links : mapping link label → ``(t, residual)``
        E.g. ``"robot 0 → anchor 105"`` → time stamps (N,) s and residuals (N,) m (NaN left
        out). One small panel per link, in decreasing order of readings: the residuals as
        dots, their median (the bias) as a red line and a box with bias, σ (sample standard
        deviation), MAD (median absolute deviation from the median, unscaled) and n
        (:func:`residual_stats`).
    title : figure title; when there are more than :data:`MAX_RESIDUAL_PANELS` links only
        those with the most finite readings are drawn and the title says "12 of 40 links
        shown".

    An empty mapping (a log without truth) gives a figure saying so.
    """
    counts = {
        key: int(np.isfinite(np.asarray(v[1], dtype=float)).sum()) for key, v in links.items()
    }
    # Most readings first; ties keep the order given.
    keys = sorted(links, key=lambda k: -counts[k])[:MAX_RESIDUAL_PANELS]
    k = len(keys)
    if len(links) > k:
        note = f"{k} of {count_text(len(links))} links shown (those with the most readings)"
        title = f"{title} — {note}" if title else note
    ncols = 1 if k <= 1 else (2 if k <= 4 else 3)
    nrows = max(1, math.ceil(k / ncols))
    fig = agg_figure((4.3 * ncols + (1.5 if k <= 1 else 0.0), 0.8 + 2.4 * nrows))
    try:
        if k == 0:
            ax = fig.add_subplot()
            no_data(ax, NO_RESIDUALS_TEXT)
            ax.set_title("Range residuals", fontsize=10)
            return _finish(fig, path, title)
        axes = list(fig.subplots(nrows, ncols, squeeze=False, sharex=True).ravel())
        for ax, key in zip(axes, keys, strict=False):
            t = np.asarray(links[key][0], dtype=float).ravel()
            r = np.asarray(links[key][1], dtype=float).ravel()
            ok = np.isfinite(t) & np.isfinite(r)
            t, r = t[ok], r[ok]
            order = np.argsort(t, kind="stable")
            idx = order[thin(order.size, MAX_LINE_POINTS)] if order.size else order
            ax.set_title(str(key), fontsize=9)
            ax.grid(True, linewidth=0.4, alpha=0.5)
            ax.axhline(0.0, color="0.4", linewidth=0.8)
            if r.size == 0:
                ax.text(0.5, 0.5, "no finite residual", transform=ax.transAxes, ha="center",
                        va="center", fontsize=9, color="0.3")  # fmt: skip
                continue
            size = 6.0 if idx.size < 500 else 2.0
            sc = ax.scatter(t[idx], r[idx], s=size, color="tab:blue", alpha=0.5, linewidths=0)
            sc.set_gid("residual")
            s = residual_stats(r)
            ax.axhline(s["bias"], color="tab:red", linewidth=1.4).set_gid("bias")
            text = (
                f"bias {s['bias']:+.3f} m\nσ {s['sigma']:.3f} m\n"
                f"MAD {s['mad']:.3f} m\nn {count_text(int(s['n']))}"
            )
            ax.text(
                0.98, 0.96, text, transform=ax.transAxes, ha="right", va="top", fontsize=7,
                family="monospace",
                bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": "0.7", "alpha": 0.85},
            )  # fmt: skip
            # Headroom above the data for the box.
            lo, hi = float(r.min()), float(r.max())
            span = max(hi - lo, 1e-3)
            ax.set_ylim(min(lo, 0.0) - 0.08 * span, max(hi, 0.0) + 0.75 * span)
        for ax in axes[k:]:
            ax.set_visible(False)
        for j, ax in enumerate(axes[:k]):
            if j % ncols == 0:
                ax.set_ylabel("residual [m]")
            if j >= k - ncols:
                ax.set_xlabel("t [s]")
                ax.xaxis.set_tick_params(labelbottom=True)
        return _finish(fig, path, title or "Range residuals (measured − true distance)")
    finally:
        fig.clear()


# ----------------------------------------------------------------------------- compare


def _value(row: Mapping[str, object], key: str) -> float:
    try:
        return float(row.get(key, math.nan))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan


def replay_compare_figure(
    path: str | Path, rows: Sequence[Mapping[str, object]], title: str = ""
) -> Path:
    """The estimators of a replay side by side, written as a PNG.

    Parameters
    ----------
    path : where the PNG goes.
    rows : one mapping per estimator, drawn top to bottom in the order given, with keys
        ``estimator`` (name), ``position_rmse_m``, ``p95_error_m``, ``max_error_m`` (m) and
        ``us_per_reading`` (µs of estimator time per range reading); NaN or missing values
        give no bar and "n/a".
    title : figure title.

    Left: horizontal grouped bars of RMSE, 95th percentile and max position error per
    estimator, each value written at its bar end (3 decimals). Right, narrower: µs per
    reading.
    """
    n = len(rows)
    fig = agg_figure((10.0, 1.6 + 0.75 * max(n, 1)))
    try:
        if n == 0:
            ax = fig.add_subplot()
            no_data(ax, "no estimator")
            return _finish(fig, path, title)
        ax, ax_us = fig.subplots(1, 2, sharey=True, width_ratios=[3.0, 1.0])
        names = [str(row.get("estimator", f"#{i}")) for i, row in enumerate(rows)]
        y = np.arange(n, dtype=float)
        height = 0.8 / len(_METRICS)
        top = 0.0
        for j, (key, label, color) in enumerate(_METRICS):
            values = np.array([_value(row, key) for row in rows])
            yy = y + (j - (len(_METRICS) - 1) / 2) * height
            shown = np.where(np.isfinite(values), values, 0.0)
            bars = ax.barh(yy, shown, height=height * 0.92, color=color, label=label)
            for bar in bars:
                bar.set_gid(f"bars:{key}")
            for yv, v in zip(yy, values, strict=True):
                text = f"{v:.3f}" if math.isfinite(v) else "n/a"
                ax.annotate(
                    text, (v if math.isfinite(v) else 0.0, yv), xytext=(3, 0),
                    textcoords="offset points", va="center", fontsize=7,
                )  # fmt: skip
            if np.isfinite(values).any():
                top = max(top, float(np.nanmax(values)))
        ax.set_xlim(0.0, top * 1.18 if top > 0 else 1.0)
        ax.set_yticks(y, names)
        ax.invert_yaxis()  # first row on top
        ax.set_xlabel("position error [m]")
        ax.set_title("Position error", fontsize=10)
        ax.grid(True, axis="x", linewidth=0.4, alpha=0.5)
        fig.legend(
            *ax.get_legend_handles_labels(), loc="outside lower center", ncols=len(_METRICS),
            fontsize=8, frameon=False,
        )  # fmt: skip

        us = np.array([_value(row, "us_per_reading") for row in rows])
        bars = ax_us.barh(y, np.where(np.isfinite(us), us, 0.0), height=0.6, color="0.5")
        for bar in bars:
            bar.set_gid("bars:us_per_reading")
        for yv, v in zip(y, us, strict=True):
            text = f"{v:.3g}" if math.isfinite(v) else "n/a"
            ax_us.annotate(
                text, (v if math.isfinite(v) else 0.0, yv), xytext=(3, 0),
                textcoords="offset points", va="center", fontsize=7,
            )  # fmt: skip
        us_top = float(np.nanmax(us)) if np.isfinite(us).any() else 0.0
        ax_us.set_xlim(0.0, us_top * 1.35 if us_top > 0 else 1.0)
        ax_us.set_xlabel("µs per reading")
        ax_us.set_title("Cost", fontsize=10)
        ax_us.grid(True, axis="x", linewidth=0.4, alpha=0.5)
        ax_us.tick_params(axis="y", left=False)
        return _finish(fig, path, title)
    finally:
        fig.clear()
