"""A self-contained HTML page of one run (``report.html``), and the blocks to build such pages.

The page needs no network to be viewed: plotly.js is inlined once in the page head, figures
are PNG files embedded as base64 ``data:`` URIs. Sections: the scenario summary and its
events, the headline metrics with one sentence on what each means, every figure of
:func:`avtflock.viz.plots.save_figures`, an interactive trajectory view with a time slider (at
most :data:`MAX_VIEW_ROBOTS` robots and :data:`MAX_VIEW_POINTS` robot positions: a large
swarm is decimated, and the page says so), and the full scenario TOML.

Building blocks for other pages (comparisons, sweeps): :func:`html_page` turns a title and
``(heading, html)`` sections into a page; :func:`table_html`, :func:`image_html`,
:func:`plotly_html`, :func:`metrics_table_html` and :func:`escape` make section bodies.
"""

from __future__ import annotations

import base64
import html
import math
import tempfile
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from avtflock.io.staging import atomic_file
from avtflock.sim.results import SimulationResult
from avtflock.viz.animate import (
    STATE_COLORS,
    STATE_GPS,
    STATE_LABELS,
    gps_states,
    reference_path,
    run_events,
)
from avtflock.viz.plots import FIGURE_FILES, count_text, save_figures, shown_robots

REPORT_FILE = "report.html"
MAX_FRAMES = 300
"""Most frames of the trajectory view's time slider (evenly spaced samples)."""
MAX_VIEW_ROBOTS = 200
"""Most robots drawn in the trajectory view (evenly spaced ids; the page says so)."""
MAX_VIEW_POINTS = 15_000
"""Most robot positions (robots × frames) in the trajectory view's frames: larger swarms get
fewer frames, so that the page stays a few MB whatever the run."""
MAX_PATH_POINTS = 30_000
"""Most points of the faint true paths of the trajectory view, over all robots drawn."""
MAX_LISTED = 30
"""Most robot ids, events or per-robot values listed in the page; more are summarised."""
PLOT_DIV_ID = "trajectory-plot"

# Key → (label, one sentence on what it means). Keys of avtflock.sim.metrics.compute_metrics.
METRIC_MEANINGS: dict[str, tuple[str, str]] = {
    "position_rmse_m": (
        "position RMSE while GPS-denied [m]",
        "Per robot, the root mean square of ‖q̂ − q‖, its believed minus its true position, "
        "over the samples in which it has no GPS.",
    ),
    "position_rmse_all_m": (
        "pooled position RMSE [m]",
        "The same error pooled over every GPS-denied robot and sample.",
    ),
    "max_position_error_m": (
        "largest position error [m]",
        "Per robot, the worst ‖q̂ − q‖ while it has no GPS.",
    ),
    "crlb_rmse_m": (
        "Cramér–Rao bound [m]",
        "Per robot, the RMS over its GPS-less samples of the snapshot Cramér–Rao lower bound on "
        "position RMSE for the GPS robots it measured and the range noise: the limit of an "
        "estimator that uses one snapshot of ranges (filters that use history or odometry, "
        "like AVT or the EKF, can go below).",
    ),
    "posterior_crlb_rmse_m": (
        "posterior Cramér–Rao bound [m]",
        "Per robot, the RMS over its GPS-less samples of the posterior Cramér–Rao bound: the "
        "limit of any estimator that uses all the robot's ranges to GPS robots so far and "
        "its odometry (filters included; the EKF can reach it; the cooperative estimator's "
        "ranges to GPS-denied robots are not counted).",
    ),
    "range_rmse_measured_m": (
        "range RMSE, measured [m]",
        "Root mean square error of the raw range readings against the true distances.",
    ),
    "range_rmse_filtered_m": (
        "range RMSE, filtered [m]",
        "The same for the ranges after the estimator: the range filter's output (the raw "
        "reading for raw); for ekf and cooperative the ranges its estimate implies.",
    ),
    "min_interrobot_distance_m": (
        "min inter-robot distance after settling [m]",
        "The closest any two robots came after the settle time: the collision margin.",
    ),
    "lattice_deviation": (
        "lattice deviation |‖qi−qj‖−d|/d",
        "Mean relative deviation of neighbour distances (below r) from the desired spacing d "
        "after settling; 0 is a perfect α-lattice.",
    ),
    "min_obstacle_clearance_m": (
        "min obstacle clearance [m]",
        "The smallest distance from any robot to an obstacle surface during the run "
        "(negative: inside; empty without obstacles).",
    ),
    "final_goal_error_m": (
        "final goal error [m]",
        "Distance from the flock's centroid at the end of the run to the final reference position.",
    ),
    "connected_fraction": (
        "connected fraction",
        "Fraction of samples after settling in which the neighbour graph (distance < r) is "
        "connected.",
    ),
    "flock_broken": (
        "flock broken",
        "True if at the end some robot is more than r from every other robot, or after the "
        "settle time some robot without GPS has a position error above d.",
    ),
    "dead_reckoning_fraction": (
        "dead-reckoning fraction",
        "Fraction of the GPS-denied samples in which a robot had too few usable anchors (or "
        "a degenerate geometry) and dead-reckoned instead of multilaterating; for ekf and "
        "cooperative: samples without any range.",
    ),
    "wall_time_s": (
        "simulation wall time [s]",
        "How long the simulation took on the machine that ran it.",
    ),
}
RUN_KEYS = (
    "scenario",
    "seed",
    "estimator",
    "controller",
    "n_robots",
    "duration_s",
    "dt_s",
    "settle_time_s",
    "samples",
    "backend",
    "neighbours",
)
"""Metrics keys that describe the run rather than measure it (shown in the summary)."""

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d1d1f;
       margin: 0; background: #f6f7f9; line-height: 1.45; }
header { background: #233044; color: #fff; padding: 18px 32px; }
header h1 { margin: 0; font-size: 1.6em; }
header p { margin: 4px 0 0; color: #c9d3e0; }
nav { padding: 8px 32px; background: #e8ecf1; font-size: 0.95em; }
nav a { margin-right: 16px; color: #233044; }
main { max-width: 1180px; margin: 0 auto; padding: 8px 24px 40px; }
section { background: #fff; border-radius: 8px; padding: 8px 24px 20px; margin: 18px 0;
          box-shadow: 0 1px 3px rgba(0,0,0,0.08); }
h2 { font-size: 1.3em; border-bottom: 1px solid #e1e4e8; padding-bottom: 6px; }
table { border-collapse: collapse; margin: 8px 0; font-size: 0.95em; }
th, td { text-align: left; padding: 5px 12px; border-bottom: 1px solid #eceff3;
         vertical-align: top; }
th { background: #f2f4f7; }
td.value { font-family: ui-monospace, Menlo, Consolas, monospace; white-space: nowrap; }
td.meaning { color: #444; }
figure { margin: 16px 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eceff3; }
figcaption { color: #555; font-size: 0.9em; }
pre { background: #f6f8fa; padding: 12px; overflow: auto; white-space: pre-wrap;
      font-size: 0.85em; border: 1px solid #eceff3; }
.muted { color: #666; }
footer { text-align: center; color: #777; font-size: 0.85em; padding: 16px; }
"""

FIGURE_CAPTIONS = {
    "trajectories.png": "True paths of every robot, obstacles, the reference and the goal "
    "(paper Fig. 4; Fig. 8 for a raw run); dotted: what a robot without GPS believed.",
    "positions.png": "x(t) and y(t) of every robot against the reference (paper Fig. 5); "
    "vertical lines mark GPS losses and reference switches.",
    "ranges.png": "Measured, filtered and true ranges of GPS-denied robots to GPS anchors "
    "(paper Fig. 6).",
    "interrobot_distances.png": "Distances between robots against the desired spacing d "
    "(paper Fig. 7; Fig. 9 for a raw run).",
    "estimation_error.png": (
        "Position error ‖q̂ − q‖ of each robot while it has no GPS, with its snapshot "
        "Cramér–Rao bound (dashed) and posterior bound (dotted)."
    ),
}


# --- generic building blocks ---------------------------------------------------------------


def escape(text: object) -> str:
    """HTML-escape ``str(text)`` (quotes included)."""
    return html.escape(str(text), quote=True)


def _anchor(heading: str) -> str:
    slug = "".join(c if c.isalnum() else "-" for c in heading.lower()).strip("-")
    return "sec-" + ("-".join(p for p in slug.split("-") if p) or "section")


def html_page(
    title: str,
    sections: Sequence[tuple[str, str]],
    *,
    subtitle: str = "",
    plotly: bool = False,
    footer: str | None = None,
) -> str:
    """A complete, self-contained HTML page.

    Parameters
    ----------
    title : str
        Page title and top heading (plain text, escaped).
    sections : sequence of (heading, html)
        Each becomes a ``<section>`` with an ``<h2>`` (plain text, escaped) and the given
        body (HTML, inserted as is); a navigation bar links to every heading.
    subtitle : str
        A line under the title (plain text).
    plotly : bool
        Inline plotly.js once in the head (needed by :func:`plotly_html` bodies).
    footer : str, optional
        Plain text at the bottom; default "made by avtflock" with the time.
    """
    anchors: list[str] = []
    for heading, _ in sections:
        a = _anchor(heading)
        while a in anchors:
            a += "-x"
        anchors.append(a)
    nav = " ".join(
        f'<a href="#{a}">{escape(h)}</a>' for a, (h, _) in zip(anchors, sections, strict=True)
    )
    body = "\n".join(
        f'<section id="{a}">\n<h2>{escape(h)}</h2>\n{content}\n</section>'
        for a, (h, content) in zip(anchors, sections, strict=True)
    )
    script = ""
    if plotly:
        from plotly.offline import get_plotlyjs

        # "</script" cannot appear inside an inline script; plotly.js does not contain it,
        # but guard anyway so that the page can never break.
        script = "<script>" + get_plotlyjs().replace("</script", "<\\/script") + "</script>"
    if footer is None:
        footer = f"made by avtflock on {datetime.now(UTC):%Y-%m-%d %H:%M} UTC"
    sub = f"<p>{escape(subtitle)}</p>" if subtitle else ""
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{escape(title)}</title>\n<style>{_CSS}</style>\n{script}\n</head>\n<body>\n"
        f"<header><h1>{escape(title)}</h1>{sub}</header>\n<nav>{nav}</nav>\n"
        f"<main>\n{body}\n</main>\n<footer>{escape(footer)}</footer>\n</body>\n</html>\n"
    )


def table_html(
    rows: Sequence[Sequence[str]],
    header: Sequence[str] | None = None,
    *,
    classes: Sequence[str] | None = None,
    table_id: str | None = None,
) -> str:
    """A ``<table>``; cells are HTML (escape plain text first with :func:`escape`).

    ``classes`` gives one CSS class per column (e.g. ``"value"``, ``"meaning"``).
    """
    cls = list(classes or [])

    def cell(tag: str, k: int, content: str) -> str:
        c = f' class="{cls[k]}"' if k < len(cls) and cls[k] else ""
        return f"<{tag}{c}>{content}</{tag}>"

    head = ""
    if header is not None:
        head = "<thead><tr>" + "".join(f"<th>{h}</th>" for h in header) + "</tr></thead>"
    body = "".join(
        "<tr>" + "".join(cell("td", k, c) for k, c in enumerate(row)) + "</tr>" for row in rows
    )
    tid = f' id="{escape(table_id)}"' if table_id else ""
    return f"<table{tid}>{head}<tbody>{body}</tbody></table>"


def image_html(png: bytes | str | Path, alt: str, caption: str = "") -> str:
    """A ``<figure>`` with the PNG embedded as a base64 data URI."""
    data = png if isinstance(png, bytes) else Path(png).read_bytes()
    b64 = base64.b64encode(data).decode("ascii")
    cap = f"<figcaption>{escape(caption)}</figcaption>" if caption else ""
    return f'<figure><img alt="{escape(alt)}" src="data:image/png;base64,{b64}">{cap}</figure>'


# Sliders and buttons of plotly figures are built with ``execute: False`` and run here, so
# that an animation interrupted by the next one (dragging the slider) does not leave an
# unhandled promise rejection ("Uncaught (in promise)") in the console.
_ANIMATE_JS = """
var gd = document.getElementById('{plot_id}');
function run(args) {
  if (!args) { return; }
  var p = Plotly.animate(gd, args[0], args[1]);
  if (p && p.catch) { p.catch(function () {}); }
}
gd.on('plotly_sliderchange', function (e) { run(e.step.args); });
gd.on('plotly_buttonclicked', function (e) {
  if (e.button.method === 'animate') { run(e.button.args); }
});
"""


def plotly_html(fig: Any, div_id: str, *, height: int | None = None) -> str:
    """A plotly figure as a ``<div>`` + script, without plotly.js (see ``html_page(plotly=True)``).

    Slider steps and buttons with ``method = "animate"`` and ``execute = False`` are run by
    a small script that swallows the rejection of an interrupted animation.
    """
    return fig.to_html(
        full_html=False,
        include_plotlyjs=False,
        div_id=div_id,
        default_height=f"{height}px" if height else "100%",
        config={"displaylogo": False, "responsive": True},
        post_script=_ANIMATE_JS,
        auto_play=False,
    )


def format_value(value: Any) -> str:
    """A metric value as short text: 4 significant digits, per-robot dicts as "robot i: v"
    (more than :data:`MAX_LISTED` robots: the first ones, then the count, median and max)."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, Mapping):
        items = list(value.items())
        text = ", ".join(f"robot {k}: {format_value(v)}" for k, v in items[:MAX_LISTED])
        if len(items) > MAX_LISTED:
            nums = np.array([v for _, v in items if isinstance(v, int | float)], dtype=float)
            nums = nums[np.isfinite(nums)]
            stats = (
                f"; median {format_value(float(np.median(nums)))}, max "
                f"{format_value(float(nums.max()))}"
                if nums.size
                else ""
            )
            text += (
                f", … ({count_text(len(items))} robots in all{stats}; every value in metrics.json)"
            )
        return text or "—"
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        return f"{value:.4g}"
    return str(value)


def metrics_table_html(metrics: Mapping[str, Any], *, table_id: str = "metrics") -> str:
    """The measured metrics (all but :data:`RUN_KEYS`), each with its label and meaning."""
    rows = []
    for key, value in metrics.items():
        if key in RUN_KEYS:
            continue
        label, meaning = METRIC_MEANINGS.get(key, (key, ""))
        rows.append(
            [
                f"{escape(label)}<br><code class='muted'>{escape(key)}</code>",
                escape(format_value(value)),
                escape(meaning),
            ]
        )
    return table_html(
        rows, ["metric", "value", "meaning"], classes=["", "value", "meaning"], table_id=table_id
    )


# --- the run's sections --------------------------------------------------------------------


def _segment_text(seg: Any) -> str:
    if hasattr(seg, "position"):
        return f"from t = {seg.start:g} s: hold the goal ({seg.position[0]:g}, {seg.position[1]:g})"
    if hasattr(seg, "radius"):
        turn = "counter-clockwise" if seg.period > 0 else "clockwise"
        return (
            f"from t = {seg.start:g} s: circle of radius {seg.radius:g} m about "
            f"({seg.center[0]:g}, {seg.center[1]:g}), period {abs(seg.period):g} s, {turn}"
        )
    if hasattr(seg, "points"):
        return (
            f"from t = {seg.start:g} s: {len(seg.points)} waypoints at {seg.speed:g} m/s, "
            f"ending at ({seg.points[-1][0]:g}, {seg.points[-1][1]:g})"
        )
    return f"from t = {seg.start:g} s: {type(seg).__name__}"


def _ids(indices: Sequence[int] | np.ndarray) -> str:
    ids = [str(int(i) + 1) for i in indices]
    if len(ids) > MAX_LISTED:
        return ", ".join(ids[:MAX_LISTED]) + f", … ({count_text(len(ids))} robots)"
    return ", ".join(ids) or "none"


def summary_html(result: SimulationResult) -> str:
    """Scenario summary: what was run, who lacks GPS, obstacles, reference and events."""
    sc = result.scenario
    gps = result.gps
    never = np.flatnonzero(~gps.any(axis=0))
    lost = [i for i in np.flatnonzero(gps.any(axis=0) & (~gps).any(axis=0))]
    obs = sc.obstacles
    obstacles = []
    for c, r in zip(obs.circle_centers, obs.circle_radii, strict=True):
        obstacles.append(f"circle r = {r:g} m at ({c[0]:g}, {c[1]:g})")
    for s, e in zip(obs.wall_starts, obs.wall_ends, strict=True):
        obstacles.append(f"wall ({s[0]:g}, {s[1]:g}) – ({e[0]:g}, {e[1]:g})")
    fl = sc.flocking
    rows = [
        ("scenario", sc.name),
        ("robots", f"{sc.n_robots}"),
        ("duration", f"{sc.duration:g} s, step {sc.dt:g} s, {result.t.size} recorded samples"),
        ("seed", str(result.seed)),
        ("estimator", sc.estimator.kind),
        ("controller", f"{fl.controller}; spacing d = {fl.d:g} m, neighbour range r = {fl.r:g} m"),
        (
            "range sensor",
            f"noise σ = {sc.range_sensor.noise_std:g} m, max range {sc.range_sensor.max_range:g} m",
        ),
        ("never have GPS", _ids(never)),
        ("lose GPS during the run", _ids(lost)),
        ("obstacles", "; ".join(obstacles) or "none"),
        ("reference", "<br>".join(escape(_segment_text(s)) for s in sc.reference.segments)),
        ("settle time", f"{sc.settle_time:g} s (lattice metrics after it)"),
    ]
    if "backend" in result.metrics:
        rows.append(("engine backend", str(result.metrics["backend"])))
    if "neighbours" in result.metrics:
        rows.append(("neighbour search", str(result.metrics["neighbours"])))
    table = table_html(
        [[escape(k), v if k == "reference" else escape(v)] for k, v in rows], table_id="summary"
    )
    desc = "".join(f"<p>{escape(p)}</p>" for p in sc.description.split("\n\n") if p.strip())
    events = run_events(result)
    if events:
        ev = "<ul>" + "".join(
            f"<li>t = {e.t:g} s: {escape(e.text)}</li>" for e in events[:MAX_LISTED]
        )
        if len(events) > MAX_LISTED:
            ev += f"<li>… and {count_text(len(events) - MAX_LISTED)} more</li>"
        ev += "</ul>"
    else:
        ev = "<p class='muted'>none</p>"
    return f"{desc}{table}<h3>Events</h3>{ev}"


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


def _missing_figures(run_dir: Path | None) -> list[str]:
    return [n for n in FIGURE_FILES if run_dir is None or not (run_dir / n).is_file()]


def _figure_pngs(
    result: SimulationResult,
    run_dir: Path | None,
    draw_missing: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> list[tuple[str, bytes]]:
    """The PNGs of :data:`FIGURE_FILES`: from the run directory, drawn now if missing
    (``progress`` as in :func:`avtflock.viz.plots.save_figures`)."""
    found = {}
    if run_dir is not None:
        for name in FIGURE_FILES:
            p = run_dir / name
            if p.is_file():
                found[name] = p.read_bytes()
    if draw_missing and len(found) < len(FIGURE_FILES):
        with tempfile.TemporaryDirectory() as tmp:
            for p in save_figures(result, tmp, progress=progress):
                found.setdefault(p.name, p.read_bytes())
    return [(name, found[name]) for name in FIGURE_FILES if name in found]


def report_sections(
    result: SimulationResult,
    run_dir: str | Path | None = None,
    *,
    figures: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> list[tuple[str, str]]:
    """The ``(heading, html)`` sections of a run's report (for :func:`html_page`).

    ``figures=False``: only the figures already in ``run_dir`` are shown (none drawn).
    ``progress(step, total)``: called as each missing figure is drawn and each frame of the
    trajectory view is built.
    """
    rd = Path(run_dir) if run_dir is not None else None
    sc = result.scenario
    robots, frames = view_sampling(result)
    # save_figures draws all of them when any is missing
    n_draw = len(FIGURE_FILES) if figures and _missing_figures(rd) else 0
    total = n_draw + frames.size

    def tick(offset: int) -> Callable[[int, int], None] | None:
        if progress is None:
            return None
        return lambda step, _total: progress(offset + step, total)

    figures_html = "".join(
        image_html(png, name.removesuffix(".png").replace("_", " "), FIGURE_CAPTIONS.get(name, ""))
        for name, png in _figure_pngs(result, rd, figures, tick(0))
    )
    toml_text = sc.source
    if rd is not None and (rd / "scenario.toml").is_file():
        toml_text = (rd / "scenario.toml").read_text()
    view = plotly_html(trajectory_figure(result, progress=tick(n_draw)), PLOT_DIV_ID)
    note = view_note(result, robots, frames)
    view += (
        (f"<p id='view-note'><b>{escape(note)}</b></p>" if note else "")
        + "<p class='muted'>Triangles point along each robot's heading; hover a robot for its "
        "state and estimate error. Hollow circles are the positions that robots without GPS "
        "believe.</p>"
    )
    video = ""
    if rd is not None:
        for name in ("animation.mp4", "animation.gif"):
            if (rd / name).is_file():
                tag = (
                    f'<video src="{name}" controls style="max-width:100%"></video>'
                    if name.endswith(".mp4")
                    else f'<img src="{name}" alt="animation" style="max-width:100%">'
                )
                video = f"<p>The animation <code>{name}</code> next to this page:</p>{tag}"
                break
    sections = [
        ("Scenario", summary_html(result)),
        ("Metrics", metrics_table_html(result.metrics)),
        ("Trajectory view", view + video),
        (
            "Figures",
            figures_html
            or "<p class='muted'>No figures in the run directory (run "
            "without --no-plots, or remake this page with <code>avtflock report</code>).</p>",
        ),
        ("Scenario TOML", f"<pre id='scenario-toml'>{escape(toml_text)}</pre>"),
    ]
    return sections


def build_report(
    result: SimulationResult,
    run_dir: str | Path | None = None,
    *,
    figures: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> str:
    """The report page of a run as HTML text (``figures``, ``progress`` as in
    :func:`report_sections`)."""
    sc = result.scenario
    return html_page(
        f"avtflock run: {sc.name}",
        report_sections(result, run_dir, figures=figures, progress=progress),
        subtitle=f"estimator {sc.estimator.kind} · seed {result.seed} · {sc.n_robots} robots · "
        f"{sc.duration:g} s",
        plotly=True,
    )


def write_report(
    result: SimulationResult,
    run_dir: str | Path,
    path: str | Path | None = None,
    *,
    figures: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write the report page of a run (default ``RUN_DIR/report.html``); returns its path.

    Figures are taken from the run directory; those missing are drawn for the page (the run
    directory is not changed), unless ``figures=False``. Large swarms are decimated in the
    trajectory view (:func:`view_sampling`; the page says what is shown), so the page stays
    a few MB. ``progress(step, total)``, if given, is called as the page is built (each
    figure drawn, each frame of the trajectory view), the same signature as
    :func:`avtflock.sim.engine.simulate`'s. Written via a temporary file and renamed.
    """
    rd = Path(run_dir)
    out = Path(path) if path is not None else rd / REPORT_FILE
    out.parent.mkdir(parents=True, exist_ok=True)
    text = build_report(result, rd, figures=figures, progress=progress)
    with atomic_file(out, "w", encoding="utf-8") as fh:
        fh.write(text)
    return out
