"""What each robot of :mod:`avtflock.envs.flock_v0` observes: the observation space and the
observations of every robot at once, from one snapshot of the simulation.

Everything is what the robot knows (its belief, its ranges, the broadcasts it hears, the
map and the reference every robot is given), never the truth; positions of others are
relative to its own belief. Fixed sizes: ``neighbours`` has ``max_neighbours`` rows (the
nearest broadcasts within ``neighbour_range``), ``ranges`` one row per range slot
(``sensors.range.max_anchors``), ``obstacles`` one per obstacle of the scenario (at least
one row); a ``*_mask`` entry is 1.0 for a filled row and 0.0 for padding (whose row is 0).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from gymnasium import spaces

from avtflock.envs import _kernels
from avtflock.sim.scenario import Scenario

#: The uncertainty reported when a robot's ranges do not determine its position (fewer than
#: two usable ranges, or all anchors on one line through it), m: "no bound from this step".
UNCERTAINTY_CAP = 10.0

#: The observation's keys (the space's order, that of ``gymnasium.spaces.flatten``, is
#: alphabetical: gymnasium's Dict sorts its keys).
OBSERVATION_KEYS = (
    "position",
    "uncertainty",
    "gps",
    "heading",
    "reference",
    "neighbours",
    "neighbour_mask",
    "ranges",
    "range_mask",
    "obstacles",
    "obstacle_mask",
)


class Snapshot(NamedTuple):
    """One sensed step of the simulation, as copies (valid after the simulation moved on)."""

    k: int  # the step (its first half has run)
    pose: np.ndarray  # (N, 3) true [x, y, θ]
    q: np.ndarray  # (N, 2) true offset points
    belief: np.ndarray  # (N, 2) what each robot believes and broadcasts
    gps: np.ndarray  # (N,) bool
    heading: np.ndarray  # (N,) the heading each robot steers with
    command: np.ndarray  # (N, 2) the flocking law's command (the expert action)
    sigma: np.ndarray  # (N,) position uncertainty, m
    read_j: np.ndarray  # (N, A) int: the peers of this step's ranges (−1: none)
    read_v: np.ndarray  # (N, A) the ranges, m (0: none)
    n_read: np.ndarray  # (N,) int: how many
    q_ref: np.ndarray  # (2,) reference q_d at this step
    v_ref: np.ndarray  # (2,) its velocity


def observation_space(
    n_neighbours: int, n_ranges: int, n_obstacles: int
) -> spaces.Dict:  # fmt: skip
    """The Dict space of one robot's observation (every entry float64)."""
    inf = np.inf

    def box(low, high, shape) -> spaces.Box:
        return spaces.Box(
            np.broadcast_to(np.asarray(low, float), shape).copy(),
            np.broadcast_to(np.asarray(high, float), shape).copy(),
            shape=shape,
            dtype=np.float64,
        )

    a = n_ranges
    return spaces.Dict(
        {
            "position": box(-inf, inf, (2,)),
            "uncertainty": box(0.0, UNCERTAINTY_CAP, (1,)),
            "gps": box(0.0, 1.0, (1,)),
            "heading": box(-1.0, 1.0, (2,)),
            "reference": box(-inf, inf, (4,)),
            "neighbours": box(-inf, inf, (n_neighbours, 2)),
            "neighbour_mask": box(0.0, 1.0, (n_neighbours,)),
            "ranges": box(np.tile([0.0, -inf, -inf], (a, 1)), inf, (a, 3)),
            "range_mask": box(0.0, 1.0, (a,)),
            "obstacles": box(-inf, inf, (n_obstacles, 2)),
            "obstacle_mask": box(0.0, 1.0, (n_obstacles,)),
        }
    )


def range_arrays(peers: np.ndarray, ranges: np.ndarray, counts: np.ndarray, slots: int):
    """``Simulation.readings()`` in ``slots`` columns: peers (N, slots) (−1: none), ranges
    (N, slots) (0: none) and counts (N,)."""
    n = counts.shape[0]
    m = min(slots, peers.shape[1])
    count = np.minimum(counts, m).astype(np.int64)
    read = np.arange(m)[None, :] < count[:, None]
    peer = np.full((n, slots), -1, dtype=np.int64)
    value = np.zeros((n, slots))
    peer[:, :m] = np.where(read, peers[:, :m], -1)
    value[:, :m] = np.where(read, ranges[:, :m], 0.0)
    return peer, value, count


def position_sigma(
    scenario: Scenario,
    belief: np.ndarray,
    gps: np.ndarray,
    covariance: np.ndarray | None,
    read_j: np.ndarray,
    n_read: np.ndarray,
) -> np.ndarray:
    """Each robot's position uncertainty σ, m (N,), as the safety filter's "covariance"
    margin takes it: a GPS robot σ_GPS; the EKF estimators √λ_max of their 2 × 2 position
    covariance; the range-level estimators the snapshot Cramér–Rao bound of this step's ranges
    at the belief (σ_r √trace(J⁻¹), :func:`avtflock.estimation.bounds.range_crlb_row`, the
    anchors at their broadcast positions); capped at :data:`UNCERTAINTY_CAP` (which also
    stands for "no bound": fewer than two ranges, or a degenerate geometry)."""
    sigma = np.empty(belief.shape[0])
    has_cov = covariance is not None
    cov = np.ascontiguousarray(covariance) if has_cov else np.zeros((1, 2, 2))
    _kernels.uncertainty(
        sigma, belief, gps, cov, has_cov, read_j, n_read, float(scenario.sensors.range.noise_std),
        float(scenario.sensors.gps.noise_std), UNCERTAINTY_CAP,
    )  # fmt: skip
    return sigma


class Observer:
    """Builds every robot's observation of a :class:`Snapshot` into arrays it owns afresh
    each call, as one compiled call (:func:`avtflock.envs._kernels.observe`)."""

    def __init__(
        self, scenario: Scenario, n_neighbours: int, neighbour_range: float, n_ranges: int
    ) -> None:
        obs = scenario.obstacles
        self.n = scenario.robots.count
        self.k = n_neighbours
        self.a = n_ranges
        self.m = max(1, obs.count)
        self.neighbour_range = float(neighbour_range)
        self.geometry = (
            np.ascontiguousarray(obs.circle_centers, dtype=float).reshape(-1, 2),
            np.ascontiguousarray(obs.circle_radii, dtype=float).reshape(-1),
            np.ascontiguousarray(obs.wall_starts, dtype=float).reshape(-1, 2),
            np.ascontiguousarray(obs.wall_ends, dtype=float).reshape(-1, 2),
        )

    def __call__(self, snap: Snapshot) -> dict[str, np.ndarray]:
        """Each key of :data:`OBSERVATION_KEYS` → an array whose row i is robot i's entry."""
        n, k, a, m = self.n, self.k, self.a, self.m
        own = np.empty((n, _kernels.OWN_WIDTH))
        out = {
            "neighbours": np.empty((n, k, 2)),
            "neighbour_mask": np.empty((n, k)),
            "ranges": np.empty((n, a, 3)),
            "range_mask": np.empty((n, a)),
            "obstacles": np.empty((n, m, 2)),
            "obstacle_mask": np.empty((n, m)),
        }
        _kernels.observe(
            snap.belief, snap.gps, snap.heading, snap.sigma, snap.read_j, snap.read_v,
            snap.n_read, snap.q_ref, snap.v_ref, *self.geometry, self.neighbour_range, own,
            out["neighbours"], out["neighbour_mask"], out["ranges"], out["range_mask"],
            out["obstacles"], out["obstacle_mask"],
        )  # fmt: skip
        for key, sl in _kernels.OWN_SLICES.items():
            out[key] = own[:, sl]
        return out
