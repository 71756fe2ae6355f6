"""What one frame of a run's video shows, and how it is drawn (for :mod:`avtflock.viz.animate`).

Each frame shows, on the left, the whole arena (obstacles, the reference path, the goal, the
recent trail of every robot and a box around the flock) and, on the right, a view that
follows the flock, zoomed so that the gap between a GPS-denied robot's estimate and its true
position can be seen. Robots are arrowheads pointing along their heading ``theta``, filled
with the colour of their GPS state (GPS / never had GPS / GPS lost); the estimate
``q_belief`` of a robot without GPS is a hollow circle joined to the true position ``q_true``
by a thin line; neighbours (true distance < ``flocking.r``) are joined by grey links; the
current reference ``q_ref`` is a black cross. A clock, a timeline and the list of events
(GPS losses and regains, reference switches) complete the frame; an event is announced in a
banner when it happens. Above ``DETAIL_MAX_ROBOTS`` robots, where arrowheads and links would
merge into a solid area, robots are small dots in their GPS-state colour, links are left out
and trails are drawn for that many evenly spaced robots (the legend says so).

:class:`Scene` draws with blitting: the static part of the figure is rendered once and every
frame only restores it and draws the moving artists; :meth:`Scene.draw` returns the RGBA
buffer, which :mod:`avtflock.viz.animate` hands straight to the encoder. :func:`gps_states`,
:func:`run_events` and :func:`reference_path` are shared with the HTML report
(:mod:`avtflock.viz.report`).

Robot labels are the paper's 1-based ids.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.colors import to_rgba_array
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Rectangle
from matplotlib.path import Path as MplPath
from matplotlib.textpath import TextPath
from matplotlib.transforms import IdentityTransform
from numpy.typing import NDArray

from avtflock.sim.results import SimulationResult

STATE_GPS, STATE_NEVER, STATE_LOST = 0, 1, 2
STATE_LABELS = ("GPS", "never had GPS", "GPS lost")
STATE_COLORS = ("#2b7bba", "#d7301f", "#f28e2b")
"""Fill colour per GPS state (index = state): blue GPS, red never had GPS, orange GPS lost."""

FIG_SIZE = (12.8, 7.2)
"""Inches; at the default 100 dpi (MP4) a 1280 × 720 video, at 62.5 dpi (GIF) 800 × 450."""
TRAIL_S = 40.0
"""Seconds of recent true path drawn behind each robot in the overview."""
BANNER_VIDEO_S = 2.5
"""Seconds of video an event banner stays up."""
LABEL_MAX_ROBOTS = 30
"""Robot ids are written next to the robots up to this many robots."""
DENSE_LINKS_MAX_ROBOTS = 64
"""Up to this many robots the neighbour links are found among all pairs, above it with a
k-d tree (the same links)."""
DETAIL_MAX_ROBOTS = 200
"""Up to this many robots: arrowheads, neighbour links and every robot's trail. Above it
(where arrowheads and links overlap into a solid area, and cost seconds per frame) robots are
dots in the colour of their GPS state, with no links, and the trails of
``DETAIL_MAX_ROBOTS`` evenly spaced robots."""

_GOAL, _BANNER, _BANNER_BG, _PROGRESS = "#ffd700", "#b2182b", "#fff4f0", "#b5d1e7"
KEY_COLORS = (_GOAL, _BANNER, _BANNER_BG, _PROGRESS)
"""The goal, banner, banner background and progress-bar colours (kept exact in a GIF palette)."""
_ARROW = np.array([[1.0, 0.0], [-0.7, 0.62], [-0.35, 0.0], [-0.7, -0.62], [1.0, 0.0]])
_ARROW_CODES = [MplPath.MOVETO, MplPath.LINETO, MplPath.LINETO, MplPath.LINETO, MplPath.CLOSEPOLY]


@dataclass(frozen=True)
class Event:
    """Something that happens at one instant of a run.

    Attributes
    ----------
    t : float, s
    kind : {"gps_lost", "gps_regained", "goal_switch"}
    robot : int or None
        0-based robot index (None for a reference switch).
    text : str
        What happened, for people ("robot 3 loses GPS", "reference → goal (-4, 4)").
    """

    t: float
    kind: str
    robot: int | None
    text: str


# --- what is shown -------------------------------------------------------------------------


def gps_states(gps: NDArray[np.bool_]) -> NDArray[np.int8]:
    """GPS state per sample and robot, (T, N) → (T, N) int8.

    ``STATE_GPS`` while ``gps`` is True, ``STATE_NEVER`` before the robot's first GPS fix
    (it never had GPS so far), ``STATE_LOST`` once it had GPS and lost it.
    """
    had = np.logical_or.accumulate(gps, axis=0)
    return np.where(gps, STATE_GPS, np.where(had, STATE_LOST, STATE_NEVER)).astype(np.int8)


def _describe_segment(seg: object) -> str:
    if hasattr(seg, "position"):
        x, y = seg.position  # type: ignore[attr-defined]
        return f"goal ({x:g}, {y:g})"
    if hasattr(seg, "radius"):
        return f"circle r = {seg.radius:g} m"  # type: ignore[attr-defined]
    if hasattr(seg, "points"):
        x, y = seg.points[-1]  # type: ignore[attr-defined]
        return f"waypoints → ({x:g}, {y:g})"
    return type(seg).__name__


def run_events(result: SimulationResult) -> list[Event]:
    """Every event of a run, sorted by time.

    GPS losses (``gps`` True → False) and regains (False → True) at the first sample after
    the change, and reference switches (segment starts > 0 within the run).
    """
    events = []
    gps = result.gps
    for kind, change, verb in (
        ("gps_lost", gps[:-1] & ~gps[1:], "loses GPS"),
        ("gps_regained", ~gps[:-1] & gps[1:], "regains GPS"),
    ):
        for k, i in zip(*np.nonzero(change), strict=True):
            t = float(result.t[k + 1])
            events.append(Event(t, kind, int(i), f"robot {int(i) + 1} {verb}"))
    t_end = float(result.t[-1]) if result.t.size else 0.0
    for seg in result.scenario.reference.segments:
        if 0.0 < seg.start <= t_end:
            events.append(
                Event(
                    float(seg.start), "goal_switch", None, f"reference → {_describe_segment(seg)}"
                )
            )
    return sorted(events, key=lambda e: (e.t, e.robot if e.robot is not None else -1))


def _smooth_max(x: NDArray[np.float64], half: int) -> NDArray[np.float64]:
    """Running maximum over ±half samples, then a running mean over the same window."""
    if half < 1 or x.size < 2:
        return x
    pad = np.pad(x, half, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1)
    m = windows.max(axis=1)
    pad = np.pad(m, half, mode="edge")
    return np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1).mean(axis=1)


def _nice_length(span: float) -> float:
    """A round scale-bar length of about a quarter of ``span``."""
    target = span / 4.0
    best = 0.01
    for mag in (0.01, 0.1, 1.0, 10.0, 100.0):
        for f in (1.0, 2.0, 2.5, 5.0):
            if f * mag <= target:
                best = f * mag
    return best


def reference_path(result: SimulationResult, max_points: int = 4000) -> NDArray[np.float64]:
    """Thinned q_ref, (≤ max_points + segments, 2), NaN rows where the segment changes.

    Without the break a switch to a distant goal would be drawn as a spurious straight leg.
    """
    step = max(1, math.ceil(result.t.size / max_points))
    idx = np.arange(0, result.t.size, step)
    q = result.q_ref[idx].astype(float)
    starts = np.array([s.start for s in result.scenario.reference.segments])
    seg = np.searchsorted(starts, result.t[idx], side="right")
    cut = np.flatnonzero(np.diff(seg) != 0) + 1
    return np.insert(q, cut, np.nan, axis=0)


# --- the scene -----------------------------------------------------------------------------


class Scene:
    """A figure with a static background and the moving artists; ``draw(k)`` renders frame k.

    ``frames`` are sample indices; every per-frame quantity is precomputed in ``__init__``.
    """

    def __init__(self, result: SimulationResult, frames: NDArray[np.intp], fps: float, dpi: float):
        self.result = result
        self.frames = frames
        self.fps = fps
        sc = result.scenario
        n = result.n_robots
        self.n = n
        self.states = gps_states(result.gps)
        self.events = run_events(result)
        self.r = float(sc.flocking.r)
        self.iu = np.triu_indices(n if n <= DENSE_LINKS_MAX_ROBOTS else 0, 1)
        self.ref_path = reference_path(result)
        t = result.t
        self.t0 = float(t[0])
        self.t_end = float(t[-1])
        self.labels = n <= LABEL_MAX_ROBOTS
        self.detail = n <= DETAIL_MAX_ROBOTS
        # robots whose trail is drawn (all of them, or evenly spaced ids)
        self.trail_ids = np.unique(np.linspace(0, n - 1, min(n, DETAIL_MAX_ROBOTS)).round())
        self.trail_ids = self.trail_ids.astype(np.intp)
        self.state_rgba = to_rgba_array(STATE_COLORS)
        self.dt_rec = float(np.median(np.diff(t))) if t.size > 1 else 1.0
        self.trail_samples = max(2, int(round(TRAIL_S / self.dt_rec)))
        self.trail_stride = max(1, self.trail_samples // 200)
        sim_per_frame = float(t[frames[1]] - t[frames[0]]) if frames.size > 1 else 1.0
        self.banner_sim_s = max(BANNER_VIDEO_S * fps * sim_per_frame, 1e-9)

        # Zoom window following the flock: centroid of the true positions, half-width from the
        # flock radius, smoothed over ±1 s of video so that it breathes instead of jittering.
        q = result.q_true[frames]
        self.centre = q.mean(axis=1)
        radius = np.linalg.norm(q - self.centre[:, None, :], axis=-1).max(axis=1)
        half = np.maximum(radius + 0.35, 0.8)
        self.half = _smooth_max(half, int(round(fps)))

        self.fig = Figure(figsize=FIG_SIZE, dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.size = self.canvas.get_width_height()
        self._build()
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    # -- layout and static artists --

    def _obstacles(self, ax, zorder: float = 1.0) -> list:
        obs = self.result.scenario.obstacles
        artists = []
        for c, rad in zip(obs.circle_centers, obs.circle_radii, strict=True):
            patch = Circle(
                tuple(c), rad, facecolor="0.75", edgecolor="0.25", linewidth=1.0, zorder=zorder
            )
            ax.add_patch(patch)
            artists.append(patch)
        for s, e in zip(obs.wall_starts, obs.wall_ends, strict=True):
            (ln,) = ax.plot(
                [s[0], e[0]], [s[1], e[1]], color="0.3", lw=4, solid_capstyle="butt", zorder=zorder
            )
            artists.append(ln)
        return artists

    def _build(self) -> None:
        res = self.result
        sc = res.scenario
        fig = self.fig
        w, h = FIG_SIZE
        self.dynamic: list = []
        fig.patch.set_facecolor("white")

        # Layout in inches: two squares side by side at the bottom, a column on the right.
        side, left, gap, bottom = 4.7, 0.5, 0.2, 0.55

        def rect(x: float, y: float, width: float, height: float) -> tuple[float, ...]:
            return (x / w, y / h, width / w, height / h)

        ov = fig.add_axes(rect(left, bottom, side, side))
        self.ov = ov
        self._obstacles(ov)
        ov.plot(self.ref_path[:, 0], self.ref_path[:, 1], color="0.35", ls="--", lw=1.0, zorder=1)
        goal = res.q_ref[-1]
        ov.scatter([goal[0]], [goal[1]], marker="*", s=260, c=_GOAL, edgecolors="k", zorder=2)
        pts = [res.q_true.reshape(-1, 2), res.q_ref]
        obs = sc.obstacles
        if obs.circle_radii.size:
            pts.append(obs.circle_centers + obs.circle_radii[:, None])
            pts.append(obs.circle_centers - obs.circle_radii[:, None])
        if obs.wall_starts.size:
            pts += [obs.wall_starts, obs.wall_ends]
        allp = np.concatenate([p for p in pts if p.size])
        allp = allp[np.all(np.isfinite(allp), axis=1)]
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        mid, span = (lo + hi) / 2, max(float((hi - lo).max()), 1.0) * 1.06 + 0.6
        ov.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
        ov.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
        ov.grid(True, lw=0.4, alpha=0.5)
        ov.set_xlabel("x [m]", fontsize=9, labelpad=1)
        ov.set_ylabel("y [m]", fontsize=9, labelpad=0)
        ov.tick_params(labelsize=8)
        ov.set_title("arena", fontsize=11, loc="left")

        zx = left + side + gap
        zv = fig.add_axes(rect(zx, bottom, side, side))
        self.zv = zv
        zv.set_xticks([])
        zv.set_yticks([])
        zv.set_facecolor("#fbfbfb")
        zv.set_title("following the flock (dotted box on the left)", fontsize=11, loc="left")
        for spine in zv.spines.values():
            spine.set_edgecolor("0.4")

        # Top band: title, clock and the event banner.
        fig.text(
            left / w,
            (h - 0.35) / h,
            f"{sc.name} · estimator {sc.estimator.kind} · seed {res.seed} · {self._speed_text()}",
            fontsize=12,
            va="center",
        )
        self.error_text = fig.text(
            left / w, (h - 0.7) / h, "", fontsize=10, va="center", color="0.15"
        )
        self.clock = fig.text(
            (zx + side) / w,
            (h - 0.4) / h,
            "",
            fontsize=22,
            family="monospace",
            fontweight="bold",
            va="center",
            ha="right",
        )
        self.banner = fig.text(
            (left + side + gap / 2) / w,
            (bottom + side + 0.75) / h,
            "",
            ha="center",
            va="center",
            fontsize=14,
            fontweight="bold",
            color=_BANNER,
            bbox={"boxstyle": "round,pad=0.4", "facecolor": _BANNER_BG, "edgecolor": _BANNER},
        )

        # Right column: legend, events, timeline.
        cx = zx + side + 0.25
        present = set(np.unique(self.states).tolist())
        handles = [
            Line2D(
                [],
                [],
                marker=MplPath(_ARROW, _ARROW_CODES) if self.detail else "o",
                markersize=13 if self.detail else 6,
                ls="none",
                markerfacecolor=c,
                markeredgecolor="k",
                label=f"robot: {lab}",
            )
            for st, (c, lab) in enumerate(zip(STATE_COLORS, STATE_LABELS, strict=True))
            if st in present  # only the states that occur in this run
        ]
        if (self.states != STATE_GPS).any():
            handles.append(
                Line2D(
                    [],
                    [],
                    marker="o",
                    markersize=8,
                    ls="none",
                    markerfacecolor="none",
                    markeredgecolor="0.2",
                    markeredgewidth=1.6,
                    label="its estimate (no GPS)",
                )
            )
        if self.detail:
            handles.append(
                Line2D([], [], color="0.55", lw=1.2, label=f"neighbours (< r = {self.r:g} m)")
            )
        trail_label = f"last {TRAIL_S:g} s"
        if self.trail_ids.size < self.n:
            trail_label += f" ({self.trail_ids.size} of {self.n:,} robots)".replace(",", " ")
        handles += [
            Line2D(
                [], [], color="k", marker="P", markersize=9, ls="none", label="reference $q_d$ now"
            ),
            Line2D([], [], color="0.35", ls="--", lw=1.0, label="reference path"),
            Line2D(
                [],
                [],
                color="k",
                marker="*",
                markersize=13,
                markerfacecolor=_GOAL,
                ls="none",
                label="final goal",
            ),
            Line2D([], [], color="0.55", lw=1.0, alpha=0.7, label=trail_label),
        ]
        if obs.circle_radii.size:
            handles.append(Patch(facecolor="0.75", edgecolor="0.25", label="obstacle"))
        if obs.wall_starts.size:
            handles.append(Line2D([], [], color="0.3", lw=4, label="wall"))
        fig.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(cx / w, (h - 0.85) / h),
            fontsize=9,
            frameon=False,
            handlelength=1.6,
            borderaxespad=0.0,
        )
        ev_top = bottom + side - 2.05
        fig.text(cx / w, ev_top / h, "events", fontsize=11, fontweight="bold", va="bottom")
        self.event_log = fig.text(
            cx / w,
            (ev_top - 0.06) / h,
            "",
            fontsize=8,
            va="top",
            family="monospace",
            linespacing=1.4,
        )

        tl = fig.add_axes(rect(cx, bottom + 0.3, w - cx - 0.15, 0.3))
        self.tl = tl
        tl.set_xlim(self.t0, max(self.t_end, self.t0 + 1e-9))
        tl.set_ylim(0, 1)
        tl.set_yticks([])
        tl.tick_params(labelsize=8)
        tl.set_xlabel("t [s]", fontsize=8, labelpad=1)
        self.tl_events = []  # drawn over the progress bar
        for e in self.events:
            color = STATE_COLORS[STATE_LOST] if e.kind == "gps_lost" else "0.3"
            self.tl_events.append(tl.axvline(e.t, color=color, lw=1.5))
        self.progress = Rectangle((self.t0, 0), 0, 1, facecolor=_PROGRESS, lw=0)
        tl.add_patch(self.progress)

        # Moving artists.
        self.trails = LineCollection([], colors="0.55", linewidths=1.0, alpha=0.7, zorder=2)
        ov.add_collection(self.trails, autolim=False)
        self.zoom_box = Rectangle((0, 0), 0, 0, fill=False, edgecolor="0.2", lw=0.8, ls=":")
        ov.add_patch(self.zoom_box)
        self.views = []
        # Dots (large swarms): radius ≈ 0.3 spacing in the overview, 0.6 to 4 points.
        span_m = float(np.ptp(ov.get_xlim()))
        dot = float(np.clip(0.3 * sc.flocking.d * side * 72.0 / span_m, 0.6, 4.0))
        for ax, size, link_lw in ((ov, 28.0, 0.8), (zv, 120.0, 1.3)):
            links = LineCollection([], colors="0.55", linewidths=link_lw, zorder=3)
            ax.add_collection(links, autolim=False)
            errs = LineCollection([], colors="0.15", linewidths=1.0, zorder=4)
            ax.add_collection(errs, autolim=False)
            belief = ax.scatter(
                [], [], s=size * 0.9, facecolors="none", edgecolors="k", linewidths=1.6, zorder=6
            )
            if self.detail:
                shapes, sizes, edge = [MplPath(_ARROW, _ARROW_CODES)] * self.n, [size], 0.8
            else:  # one small octagon for every robot, no outline: fast to draw
                scale = 2.25 if ax is zv else 1.0
                shapes, sizes, edge = [MplPath.unit_regular_polygon(8)], [dot * dot * scale], 0.0
            robots = PathCollection(
                shapes,
                sizes=sizes,
                offsets=np.zeros((self.n, 2)),
                offset_transform=ax.transData,
                transform=IdentityTransform(),  # arrow vertices in points, scaled by sizes
                edgecolors="k",
                linewidths=edge,
                zorder=5,
            )
            ax.add_collection(robots, autolim=False)
            (ref,) = ax.plot(
                [],
                [],
                marker="P",
                color="k",
                markersize=11 if ax is zv else 8,
                markeredgecolor="white",
                ls="none",
                zorder=7,
            )
            self.views.append(
                {"links": links, "errs": errs, "belief": belief, "robots": robots, "ref": ref}
            )
            self.dynamic += [links, errs, robots, belief, ref]  # drawing order
        # The follow view redraws its own copy of the static scene (its limits move).
        self.zoom_static = self._obstacles(zv)
        (zref,) = zv.plot(
            self.ref_path[:, 0], self.ref_path[:, 1], color="0.35", ls="--", lw=1.0, zorder=1
        )
        zgoal = zv.scatter([goal[0]], [goal[1]], marker="*", s=500, c=_GOAL, edgecolors="k")
        self.zoom_static += [zref, zgoal]
        # Robot ids as glyph outlines in one collection: far cheaper to draw every frame than
        # one text artist per robot (text layout dominates the frame time otherwise).
        labels = []
        if self.labels:
            bold = FontProperties(weight="bold")
            labels = [TextPath((7.0, 5.0), str(i + 1), size=10, prop=bold) for i in range(self.n)]
        self.robot_labels = PathCollection(
            labels,
            sizes=[1.0],  # path units are points
            offsets=np.zeros((len(labels), 2)),
            offset_transform=zv.transData,
            transform=IdentityTransform(),
            facecolors="0.1",
            edgecolors="none",
            zorder=8,
        )
        zv.add_collection(self.robot_labels, autolim=False)
        (self.scale_bar,) = zv.plot([], [], color="k", lw=3, solid_capstyle="butt", zorder=8)
        self.scale_text = zv.text(0, 0, "", fontsize=9, ha="center", va="bottom", zorder=8)
        self.dynamic = (
            [self.trails, self.zoom_box]
            + self.zoom_static
            + self.dynamic
            + [self.robot_labels, self.scale_bar, self.scale_text, self.banner, self.clock]
            + [self.error_text, self.progress]
            + self.tl_events
        )
        for a in self.dynamic:
            a.set_animated(True)
        # The event log changes only at events: it stays in the background, which is redrawn
        # when the log changes.
        self._log_drawn: str | None = None

    def _speed_text(self) -> str:
        return "real time" if self.frames.size < 2 else f"{self._speed():g}× real time"

    def _speed(self) -> float:
        t = self.result.t
        return float(t[self.frames[1]] - t[self.frames[0]]) * self.fps

    # -- one frame --

    def _links(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Segments (L, 2, 2) between robots closer than ``r``."""
        if self.n <= DENSE_LINKS_MAX_ROBOTS:
            d = np.linalg.norm(q[self.iu[0]] - q[self.iu[1]], axis=-1)
            near = d < self.r
            return np.stack([q[self.iu[0][near]], q[self.iu[1][near]]], axis=1)
        from scipy.spatial import cKDTree

        pairs = cKDTree(q).query_pairs(self.r, output_type="ndarray")
        pairs = pairs[np.linalg.norm(q[pairs[:, 0]] - q[pairs[:, 1]], axis=-1) < self.r]
        return np.stack([q[pairs[:, 0]], q[pairs[:, 1]]], axis=1)

    def update(self, f: int) -> None:
        """Set every moving artist to frame number ``f``."""
        res = self.result
        k = int(self.frames[f])
        t = float(res.t[k])
        q = res.q_true[k]
        b = res.q_belief[k]
        state = self.states[k]
        theta = res.theta[k]
        if self.detail:
            c, s = np.cos(theta), np.sin(theta)
            paths = [
                MplPath(_ARROW @ np.array([[ci, si], [-si, ci]]), _ARROW_CODES)
                for ci, si in zip(c, s, strict=True)
            ]
        colors = self.state_rgba[state]  # (N, 4): no colour parsing per robot and frame
        denied = np.flatnonzero(state != STATE_GPS)
        links = self._links(q) if self.detail else None
        errs = np.stack([q[denied], b[denied]], axis=1)
        ref = res.q_ref[k]
        for v in self.views:
            if self.detail:
                v["robots"].set_paths(paths)
                v["links"].set_segments(links)
            v["robots"].set_offsets(q)
            v["robots"].set_facecolors(colors)
            v["errs"].set_segments(errs)
            v["belief"].set_offsets(b[denied] if denied.size else np.zeros((0, 2)))
            v["belief"].set_edgecolors(colors[denied] if denied.size else "k")
            v["ref"].set_data([ref[0]], [ref[1]])

        lo = max(0, k - self.trail_samples)
        # every trail_stride-th recent sample, ending exactly at the robot
        ids = self.trail_ids
        trail = np.concatenate(
            [res.q_true[lo : k + 1 : self.trail_stride, ids], q[None, ids]], axis=0
        )
        self.trails.set_segments(list(trail.transpose(1, 0, 2)))

        cen, half = self.centre[f], float(self.half[f])
        self.zv.set_xlim(cen[0] - half, cen[0] + half)
        self.zv.set_ylim(cen[1] - half, cen[1] + half)
        self.zoom_box.set_bounds(cen[0] - half, cen[1] - half, 2 * half, 2 * half)
        if self.labels:
            self.robot_labels.set_offsets(q)
        bar = _nice_length(2 * half)
        x0, y0 = cen[0] - half * 0.9, cen[1] - half * 0.9
        self.scale_bar.set_data([x0, x0 + bar], [y0, y0])
        self.scale_text.set_position((x0 + bar / 2, y0 + half * 0.02))
        self.scale_text.set_text(f"{bar:g} m")

        self.clock.set_text(f"t = {t:.1f} s")
        if denied.size:
            err_cm = 100.0 * np.linalg.norm(b[denied] - q[denied], axis=-1)
            parts = [f"robot {i + 1}: {e:.1f} cm" for i, e in zip(denied, err_cm, strict=True)]
            shown_parts = parts[:6] + ([f"+{len(parts) - 6} more"] if len(parts) > 6 else [])
            self.error_text.set_text("estimate error ‖q̂ − q‖   " + "   ".join(shown_parts))
        else:
            self.error_text.set_text("every robot has GPS")
        self.progress.set_width(t - self.t0)
        past = [e for e in self.events if e.t <= t + 1e-9]
        shown = past[-12:]
        lines = [f"{e.t:.1f} s  {e.text}" for e in shown]
        if len(past) > len(shown):
            lines.insert(0, f"(+{len(past) - len(shown)} earlier)")
        self.event_log.set_text("\n".join(lines) if lines else "—")
        recent = [e for e in past if t - e.t < self.banner_sim_s]
        if recent:
            self.banner.set_text("\n".join(f"t = {e.t:.1f} s: {e.text}" for e in recent[-3:]))
            self.banner.set_visible(True)
        else:
            self.banner.set_visible(False)

    def draw(self, f: int) -> memoryview:
        """Render frame ``f``; returns the canvas RGBA buffer (valid until the next draw)."""
        self.update(f)
        if self.event_log.get_text() != self._log_drawn:
            self.canvas.draw()  # animated artists are left out of a full draw
            self.background = self.canvas.copy_from_bbox(self.fig.bbox)
            self._log_drawn = self.event_log.get_text()
        self.canvas.restore_region(self.background)
        for a in self.dynamic:
            if a.get_visible():
                a.axes.draw_artist(a) if a.axes is not None else self.fig.draw_artist(a)
        return self.canvas.buffer_rgba()

    def close(self) -> None:
        self.fig.clear()
