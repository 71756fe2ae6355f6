"""``render_mode="rgb_array"`` of :mod:`avtflock.envs.flock_v0`: the run so far drawn as one
frame of the project's video (:class:`avtflock.viz.animation_frame.Scene`: the arena, the
view following the flock, GPS states, estimates, neighbour links, the recent trails)."""

from __future__ import annotations

import numpy as np

from avtflock.sim.results import SimulationResult
from avtflock.sim.scenario import Scenario
from avtflock.viz.animation_frame import Scene

#: Dots per inch of the frame (the video's figure is 12.8 × 7.2 in): 640 × 360 pixels.
RENDER_DPI = 50.0


def history_result(
    scenario: Scenario,
    seed: int,
    series: dict[str, np.ndarray],
    rows: int,
    now: dict[str, np.ndarray | float],
) -> SimulationResult:
    """The recorded samples 0 … rows − 1 of ``series`` (``Simulation.series()``), followed by
    the current state ``now`` (t, q_true, theta, q_belief, gps, q_ref) unless it is the last
    recorded sample, as a :class:`SimulationResult` (no ranges, commands or metrics)."""
    t = series["t"][:rows]
    keys = ("q_true", "theta", "q_belief", "gps", "q_ref")
    parts = {k: series[k][:rows] for k in keys}
    if rows == 0 or float(t[-1]) < float(now["t"]) - 1e-12:
        t = np.append(t, float(now["t"]))
        parts = {k: np.concatenate([parts[k], np.asarray(now[k])[None]]) for k in keys}
    n_t, n = parts["theta"].shape
    empty = np.zeros((n_t, n, 0))
    return SimulationResult(
        scenario=scenario,
        seed=seed,
        t=t,
        mode=np.zeros((n_t, n), dtype=np.int8),
        range_measured=empty,
        range_filtered=empty,
        command=np.zeros((n_t, n, 2)),
        inputs=np.zeros((n_t, n, 2)),
        **parts,
    )


def render_frame(result: SimulationResult, dpi: float = RENDER_DPI) -> np.ndarray:
    """The last sample of ``result`` drawn as a video frame: an (H, W, 3) uint8 array."""
    frames = np.array([result.t.size - 1], dtype=np.intp)
    scene = Scene(result, frames, fps=20.0, dpi=dpi)
    try:
        w, h = scene.size
        rgba = np.frombuffer(scene.draw(0), dtype=np.uint8).reshape(h, w, 4)
        return rgba[:, :, :3].copy()
    finally:
        scene.close()
