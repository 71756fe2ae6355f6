"""A self-contained HTML page of one run (``report.html``).

The page needs no network to be viewed: plotly.js is inlined once in the page head, figures
are PNG files embedded as base64 ``data:`` URIs (:mod:`avtflock.viz.html_blocks`). Sections:
the scenario summary and its events, the headline metrics with one sentence on what each
means (:data:`avtflock.sim.metrics.METRIC_MEANINGS`), every figure of
:func:`avtflock.viz.run_figures.save_figures` (``safety.png`` too for a run with the safety
filter, :func:`~avtflock.viz.run_figures.figure_files`), an interactive trajectory view with a time
slider (:mod:`avtflock.viz.trajectory_view`: at most
:data:`~avtflock.viz.trajectory_view.MAX_VIEW_ROBOTS` robots and
:data:`~avtflock.viz.trajectory_view.MAX_VIEW_POINTS` robot positions: a large swarm is
decimated, and the page says so), and the full scenario TOML.

:func:`report_sections` gives the sections for a page of one's own
(:func:`avtflock.viz.html_blocks.html_page`); :func:`metrics_table_html` and
:func:`format_value` make the metrics section.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from avtflock.io.staging import atomic_file
from avtflock.sim.metrics import METRIC_MEANINGS
from avtflock.sim.results import SimulationResult
from avtflock.viz.animation_frame import run_events
from avtflock.viz.html_blocks import escape, html_page, image_html, plotly_html, table_html
from avtflock.viz.run_figures import SAFETY_FIGURE, count_text, figure_files, save_figures
from avtflock.viz.trajectory_view import trajectory_figure, view_note, view_sampling

REPORT_FILE = "report.html"
MAX_LISTED = 30
"""Most robot ids, events or per-robot values listed in the page; more are summarised."""
PLOT_DIV_ID = "trajectory-plot"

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
    "threads",
    "threads_steps",
)
"""Metrics keys that describe the run rather than measure it (shown in the summary)."""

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
    SAFETY_FIGURE: (
        "The safety filter over time: the fraction of robots whose command it changed (of "
        "them, those for which only the input box was active, and those for which it was "
        "infeasible) at each sample; below, the closest two robots and the "
        "closest approach to an obstacle in true positions, against safety.min_distance and "
        "safety.obstacle_margin (dashed)."
    ),
}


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
    sim = sc.simulation
    ranging = sc.sensors.range
    rows = [
        ("scenario", sc.name),
        ("robots", f"{sc.robots.count}"),
        ("duration", f"{sim.duration:g} s, step {sim.dt:g} s, {result.t.size} recorded samples"),
        ("seed", str(result.seed)),
        ("estimator", sc.estimator.kind),
        ("controller", f"{fl.controller}; spacing d = {fl.d:g} m, neighbour range r = {fl.r:g} m"),
        (
            "range sensor",
            f"noise σ = {ranging.noise_std:g} m, max range {ranging.max_range:g} m",
        ),
        ("never have GPS", _ids(never)),
        ("lose GPS during the run", _ids(lost)),
        ("obstacles", "; ".join(obstacles) or "none"),
        ("reference", "<br>".join(escape(_segment_text(s)) for s in sc.reference.segments)),
        ("settle time", f"{sim.settle_time:g} s (lattice metrics after it)"),
    ]
    if "backend" in result.metrics:
        rows.append(("engine backend", str(result.metrics["backend"])))
    if "neighbours" in result.metrics:
        rows.append(("neighbour search", str(result.metrics["neighbours"])))
    if "threads" in result.metrics:
        split = result.metrics.get("threads_steps")
        threads = str(result.metrics["threads"])
        rows.append(("threads", f"{threads} (auto: {split})" if split else threads))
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


def _missing_figures(result: SimulationResult, run_dir: Path | None) -> list[str]:
    return [n for n in figure_files(result) if run_dir is None or not (run_dir / n).is_file()]


def _figure_pngs(
    result: SimulationResult,
    run_dir: Path | None,
    draw_missing: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> list[tuple[str, bytes]]:
    """The PNGs of :func:`~avtflock.viz.run_figures.figure_files`: from the run directory,
    drawn now if missing (``progress`` as in :func:`avtflock.viz.run_figures.save_figures`)."""
    names = figure_files(result)
    found = {}
    if run_dir is not None:
        for name in names:
            p = run_dir / name
            if p.is_file():
                found[name] = p.read_bytes()
    if draw_missing and len(found) < len(names):
        with tempfile.TemporaryDirectory() as tmp:
            for p in save_figures(result, tmp, progress=progress):
                found.setdefault(p.name, p.read_bytes())
    return [(name, found[name]) for name in names if name in found]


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
    n_draw = len(figure_files(result)) if figures and _missing_figures(result, rd) else 0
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
        subtitle=f"estimator {sc.estimator.kind} · seed {result.seed} · {sc.robots.count} robots · "
        f"{sc.simulation.duration:g} s",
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
