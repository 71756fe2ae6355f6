"""The interactive trajectory view of a run's report: robots over time with a time slider.

:func:`trajectory_figure` builds a plotly figure of the run (obstacles, the reference path,
the goal, faint true paths; robots along their heading in their GPS-state colours, the
estimates of robots without GPS, neighbour links, the current reference, in frames of a time
slider). A large swarm or a long run is decimated, so that the page stays a few MB: at most
:data:`MAX_VIEW_ROBOTS` robots, :data:`MAX_FRAMES` frames and :data:`MAX_VIEW_POINTS` robot
positions in all (:func:`view_sampling`); :func:`view_note` says what is left out.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from avtflock.sim.results import SimulationResult
from avtflock.viz.animation_frame import (
    STATE_COLORS,
    STATE_GPS,
    STATE_LABELS,
    gps_states,
    reference_path,
)
from avtflock.viz.run_figures import count_text, shown_robots

MAX_FRAMES = 300
"""Most frames of the trajectory view's time slider (evenly spaced samples)."""
MAX_VIEW_ROBOTS = 200
"""Most robots drawn in the trajectory view (evenly spaced ids; the page says so)."""
MAX_VIEW_POINTS = 15_000
"""Most robot positions (robots × frames) in the trajectory view's frames: larger swarms get
fewer frames, so that the page stays a few MB whatever the run."""
MAX_PATH_POINTS = 30_000
"""Most points of the faint true paths of the trajectory view, over all robots drawn."""


def _round(a: np.ndarray, digits: int = 4) -> list[Any]:
    return np.round(np.asarray(a, dtype=float), digits).tolist()


def _segments_xy(a: np.ndarray, b: np.ndarray) -> tuple[list[Any], list[Any]]:
    """Line segments a[k] → b[k] as one trace's x, y with None separators."""
    xs: list[Any] = []
    ys: list[Any] = []
    for p, q in zip(_round(a), _round(b), strict=True):
        xs += [p[0], q[0], None]
        ys += [p[1], q[1], None]
    return xs, ys


def view_sampling(
    result: SimulationResult, max_frames: int = MAX_FRAMES, max_robots: int = MAX_VIEW_ROBOTS
) -> tuple[np.ndarray, np.ndarray]:
    """The robots and samples the trajectory view draws: ``(robot indices, sample indices)``.

    Every robot up to ``max_robots``, else that many evenly spaced ids; at most
    ``max_frames`` evenly spaced samples, and at most :data:`MAX_VIEW_POINTS` robot positions
    in all (first and last sample kept).
    """
    robots = shown_robots(result.n_robots, max_robots)
    t_n = result.t.size
    n_frames = min(max_frames, t_n, max(2, MAX_VIEW_POINTS // max(1, robots.size)))
    frames = np.unique(np.linspace(0, t_n - 1, n_frames).round().astype(int))
    return robots, frames


def _every(step: float, noun: str) -> str:
    """ "every 50th id", "about every 13th sample", or "evenly spaced ids" for a stride < 1.5."""
    k = round(step)
    if k <= 1:
        return f"evenly spaced {noun}s"
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return ("" if abs(step - k) < 1e-9 else "about ") + f"every {k}{suffix} {noun}"


def view_note(result: SimulationResult, robots: np.ndarray, frames: np.ndarray) -> str:
    """What the trajectory view leaves out, as a sentence ("" when it shows everything)."""
    n, t_n = result.n_robots, result.t.size
    if robots.size == n and frames.size == t_n:
        return ""
    robot_step = (n - 1) / max(1, robots.size - 1)
    who = (
        f"{count_text(robots.size)} of {count_text(n)} robots ({_every(robot_step, 'id')})"
        if robots.size < n
        else f"all {count_text(n)} robots"
    )
    when = (
        f"{count_text(frames.size)} of {count_text(t_n)} recorded samples "
        f"({_every((t_n - 1) / max(1, frames.size - 1), 'sample')})"
        if frames.size < t_n
        else f"all {count_text(t_n)} recorded samples"
    )
    return (
        f"Showing {who} at {when}, to keep this page small"
        + ("" if robots.size == n else " (and no neighbour links)")
        + "; every robot and sample is in timeseries.npz (avtflock export writes them as CSV)."
    )


def trajectory_figure(
    result: SimulationResult,
    max_frames: int = MAX_FRAMES,
    max_robots: int = MAX_VIEW_ROBOTS,
    progress: Callable[[int, int], None] | None = None,
) -> Any:
    """Interactive plotly view of the run: robots over time with a time slider and play button.

    Static: obstacles, the reference path, the goal and faint true paths. Moving (the first
    five traces, updated by the frames): neighbour links, estimate-error segments, robots
    (triangles along their heading, coloured by GPS state, hover for details), estimates of
    robots without GPS, the current reference. The robots and samples drawn are those of
    :func:`view_sampling` (all of them for small runs); neighbour links only when every robot
    is drawn.
    ``progress(frame, n_frames)`` is called after each frame is built.
    """
    import plotly.graph_objects as go

    robots, frames_idx = view_sampling(result, max_frames, max_robots)
    n = robots.size
    decimated = n < result.n_robots
    t = result.t
    states = gps_states(result.gps[:, robots])
    r = float(result.scenario.flocking.r)
    # Links among a subset of the robots would be misleading (and the largest part of the
    # page): drawn only when every robot is.
    iu = np.triu_indices(0 if decimated else n, 1)

    def moving(k: int) -> list[dict[str, Any]]:
        q = result.q_true[k, robots]
        b = result.q_belief[k, robots]
        st = states[k]
        d = np.linalg.norm(q[iu[0]] - q[iu[1]], axis=-1)
        near = d < r
        lx, ly = _segments_xy(q[iu[0][near]], q[iu[1][near]])
        denied = np.flatnonzero(st != STATE_GPS)
        ex, ey = _segments_xy(q[denied], b[denied])
        err = np.linalg.norm(b - q, axis=-1)
        theta = result.theta[k, robots]
        heading = np.degrees(np.angle(np.exp(1j * theta)))  # wrapped to (−180, 180]
        # The position comes from the trace's hovertemplate (x, y are sent anyway).
        hover = [
            f"robot {robots[i] + 1}<br>{STATE_LABELS[st[i]]}<br>θ = {heading[i]:.0f}°"
            + (f"<br>estimate error {100 * err[i]:.1f} cm" if st[i] != STATE_GPS else "")
            for i in range(n)
        ]
        # Plotly's triangle-up points up; marker.angle turns it clockwise, in degrees.
        angle = _round(90.0 - np.degrees(theta), 1)
        return [
            {"type": "scatter", "x": lx, "y": ly},
            {"type": "scatter", "x": ex, "y": ey},
            {
                "type": "scatter",
                "x": _round(q[:, 0]),
                "y": _round(q[:, 1]),
                "marker": {"color": [STATE_COLORS[s] for s in st], "angle": angle},
                "hovertext": hover,
            },
            {
                "type": "scatter",
                "x": _round(b[denied, 0]),
                "y": _round(b[denied, 1]),
                "marker": {
                    "color": "rgba(0,0,0,0)",
                    "line": {"color": [STATE_COLORS[s] for s in st[denied]], "width": 2},
                },
            },
            {"type": "scatter", "x": [float(result.q_ref[k, 0])], "y": [float(result.q_ref[k, 1])]},
        ]

    first = moving(int(frames_idx[0]))
    fig = go.Figure()
    fig.add_trace(
        go.Scatter(
            **first[0],
            mode="lines",
            line={"color": "#999", "width": 1.2},
            name=f"neighbours (< r = {r:g} m)",
            hoverinfo="skip",
            showlegend=not decimated,
        )
    )
    fig.add_trace(
        go.Scatter(
            **first[1],
            mode="lines",
            line={"color": "#333", "width": 1},
            name="estimate error",
            hoverinfo="skip",
            showlegend=False,
        )
    )
    fig.add_trace(
        go.Scatter(
            x=first[2]["x"],
            y=first[2]["y"],
            mode="markers+text",
            marker={
                "symbol": "triangle-up",
                "size": 16,
                "line": {"color": "black", "width": 1},
                **first[2]["marker"],
            },
            text=[str(i + 1) for i in robots] if n <= 30 else None,
            textposition="top right",
            hovertext=first[2]["hovertext"],
            hovertemplate="%{hovertext}<br>q = (%{x:.3f}, %{y:.3f}) m<extra></extra>",
            name="robots",
            showlegend=False,
        )
    )
    fig.add_trace(
        go.Scatter(
            x=first[3]["x"],
            y=first[3]["y"],
            mode="markers",
            name="estimate (no GPS)",
            marker={"symbol": "circle", "size": 11, **first[3]["marker"]},
            hoverinfo="skip",
        )
    )
    fig.add_trace(
        go.Scatter(
            x=first[4]["x"],
            y=first[4]["y"],
            mode="markers",
            name="reference q_d now",
            marker={
                "symbol": "cross",
                "size": 12,
                "color": "black",
                "line": {"color": "white", "width": 1},
            },
            hoverinfo="skip",
        )
    )
    n_moving = 5

    for s, label in zip(STATE_COLORS, STATE_LABELS, strict=True):
        fig.add_trace(
            go.Scatter(
                x=[None],
                y=[None],
                mode="markers",
                name=f"robot: {label}",
                marker={
                    "symbol": "triangle-up",
                    "size": 13,
                    "color": s,
                    "line": {"color": "black", "width": 1},
                },
            )
        )
    # The faint true paths: one trace, robots apart by None (one trace per robot costs
    # plotly a lot for large swarms).
    step = max(1, math.ceil(t.size / 3000), math.ceil(t.size * n / MAX_PATH_POINTS))
    path = result.q_true[::step, robots]  # (T', n, 2)
    gap = np.full((1, n, 2), np.nan)
    path = np.concatenate([path, gap]).transpose(1, 0, 2).reshape(-1, 2)
    path_x = [None if math.isnan(v) else v for v in _round(path[:, 0], 3)]
    path_y = [None if math.isnan(v) else v for v in _round(path[:, 1], 3)]
    fig.add_trace(
        go.Scatter(
            x=path_x,
            y=path_y,
            mode="lines",
            connectgaps=False,
            line={"color": "rgba(120,120,120,0.35)", "width": 1},
            hoverinfo="skip",
            name="true paths" + (" (robots shown)" if decimated else ""),
        )
    )
    ref = reference_path(result, 3000)
    ref_x = [None if math.isnan(v) else v for v in _round(ref[:, 0], 3)]
    ref_y = [None if math.isnan(v) else v for v in _round(ref[:, 1], 3)]
    fig.add_trace(
        go.Scatter(
            x=ref_x,
            y=ref_y,
            mode="lines",
            connectgaps=False,
            line={"color": "#555", "dash": "dash", "width": 1},
            name="reference path",
            hoverinfo="skip",
        )
    )
    goal = result.q_ref[-1]
    fig.add_trace(
        go.Scatter(
            x=[float(goal[0])],
            y=[float(goal[1])],
            mode="markers",
            marker={
                "symbol": "star",
                "size": 18,
                "color": "gold",
                "line": {"color": "black", "width": 1},
            },
            name="final goal",
        )
    )

    obs = result.scenario.obstacles
    shapes = []
    for c, rad in zip(obs.circle_centers, obs.circle_radii, strict=True):
        shapes.append(
            {
                "type": "circle",
                "xref": "x",
                "yref": "y",
                "x0": float(c[0] - rad),
                "x1": float(c[0] + rad),
                "y0": float(c[1] - rad),
                "y1": float(c[1] + rad),
                "fillcolor": "#bfbfbf",
                "line": {"color": "#404040"},
                "layer": "below",
            }
        )
    for s, e in zip(obs.wall_starts, obs.wall_ends, strict=True):
        shapes.append(
            {
                "type": "line",
                "xref": "x",
                "yref": "y",
                "x0": float(s[0]),
                "y0": float(s[1]),
                "x1": float(e[0]),
                "y1": float(e[1]),
                "line": {"color": "#4d4d4d", "width": 5},
            }
        )

    frames = []
    steps = []
    for j, k in enumerate(frames_idx):
        name = f"{t[k]:.1f}"
        frames.append(go.Frame(name=name, data=moving(int(k)), traces=list(range(n_moving))))
        if progress is not None:
            progress(j + 1, frames_idx.size)
        steps.append(
            {
                "label": name,
                "method": "animate",
                "execute": False,
                "args": [
                    [name],
                    {
                        "mode": "immediate",
                        "frame": {"duration": 0, "redraw": True},
                        "transition": {"duration": 0},
                    },
                ],
            }
        )
    fig.frames = frames

    pts = np.concatenate([result.q_true.reshape(-1, 2), result.q_ref])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
    fig.update_layout(
        height=720,
        margin={"l": 50, "r": 20, "t": 40, "b": 20},
        plot_bgcolor="white",
        title={"text": "Robots over time (drag the slider or press play)", "x": 0.01},
        xaxis={
            "title": "x [m]",
            "range": [float(lo[0]), float(hi[0])],
            "gridcolor": "#eee",
            "zeroline": False,
        },
        yaxis={
            "title": "y [m]",
            "range": [float(lo[1]), float(hi[1])],
            "gridcolor": "#eee",
            "scaleanchor": "x",
            "scaleratio": 1,
            "zeroline": False,
        },
        legend={"x": 1.01, "y": 1, "xanchor": "left"},
        shapes=shapes,
        sliders=[
            {
                "active": 0,
                "steps": steps,
                "pad": {"t": 40},
                "x": 0.1,
                "len": 0.9,
                "currentvalue": {
                    "prefix": "t = ",
                    "suffix": " s",
                    "xanchor": "right",
                    "font": {"size": 14},
                },
            }
        ],
        updatemenus=[
            {
                "type": "buttons",
                "direction": "left",
                "x": 0.0,
                "y": 0.0,
                "xanchor": "left",
                "yanchor": "top",
                "pad": {"t": 50},
                "buttons": [
                    {
                        "label": "▶",
                        "method": "animate",
                        "execute": False,
                        "args": [
                            None,
                            {
                                "frame": {"duration": 60, "redraw": True},
                                "transition": {"duration": 0},
                                "fromcurrent": True,
                                "mode": "immediate",
                            },
                        ],
                    },
                    {
                        "label": "❚❚",
                        "method": "animate",
                        "execute": False,
                        "args": [
                            [None],
                            {"frame": {"duration": 0, "redraw": False}, "mode": "immediate"},
                        ],
                    },
                ],
            }
        ],
    )
    return fig
