"""The reward terms, the terminations and the arena of :mod:`avtflock.envs.flock_v0`.

Every term is a cost ≥ 0 computed from the true state after the step (the positions the
action led to) and the beliefs of the next step; a robot's reward is −Σ_k w_k · cost_k.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from avtflock.envs import _kernels
from avtflock.sim.scenario import Scenario

#: The reward terms and their default weights.
DEFAULT_REWARD_WEIGHTS: dict[str, float] = {
    "lattice": 1.0,
    "tracking": 1.0,
    "collision": 10.0,
    "obstacle": 10.0,
    "estimation": 0.0,
}

#: What each cost term is (per robot i, true offset points q, after the step).
REWARD_TERMS: dict[str, str] = {
    "lattice": "mean over the robots j within r of |‖q_i − q_j‖ − d| / d (the metrics' "
    "lattice deviation, per robot); 1 when no robot is within r",
    "tracking": "‖mean_j q_j − q_ref‖, m: the flock's centroid from the reference (the same "
    "for every robot)",
    "collision": "1 if another robot is closer than 0.5 d, else 0",
    "obstacle": "max(0, 1 − c_i / d′), c_i the clearance to the nearest obstacle surface, "
    "d′ = flocking.d_obstacle: 0 beyond d′, 1 on the surface, > 1 inside",
    "estimation": "‖q̂_i − q_i‖, m: the robot's position error (belief minus truth)",
}

#: The cost terms, in the order of :attr:`Outcome.matrix`'s columns.
COST_KEYS = _kernels.COST_KEYS
#: "" and the termination reasons, by the code :func:`avtflock.envs._kernels.outcome` writes.
REASONS = _kernels.REASON_NAMES

#: Why a robot's episode ended (``infos[agent]["termination"]``; "" while it goes on), the
#: first that applies in this order.
TERMINATION_REASONS = _kernels.REASON_NAMES[1:]

#: The arena is the box around the robots' start, the reference path and the obstacles,
#: grown by this much on each side, m.
ARENA_MARGIN = 2.0


def reward_weights(weights: Mapping[str, float] | None) -> dict[str, float]:
    """The defaults updated with ``weights``; an unknown key or a weight that is not a finite
    number is a ValueError naming it."""
    out = dict(DEFAULT_REWARD_WEIGHTS)
    for key, value in (weights or {}).items():
        if key not in out:
            raise ValueError(f"reward_weights: unknown term {key!r} (the terms: {', '.join(out)})")
        if isinstance(value, bool) or not isinstance(value, int | float | np.number):
            raise ValueError(f"reward_weights[{key!r}]: a number (got {value!r})")
        if not math.isfinite(float(value)):
            raise ValueError(f"reward_weights[{key!r}]: a finite number (got {value!r})")
        out[key] = float(value)
    return out


def default_arena(scenario: Scenario, start: np.ndarray) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max), m: the box around the start positions ``start`` (N, 2),
    the reference over the run and the obstacles, grown by :data:`ARENA_MARGIN`."""
    t = np.linspace(0.0, scenario.simulation.duration, 2001)
    q_ref, _ = scenario.reference.evaluate_many(t)
    obs = scenario.obstacles
    pts = [start, q_ref]
    if obs.circle_radii.size:
        pts += [obs.circle_centers - obs.circle_radii[:, None],
                obs.circle_centers + obs.circle_radii[:, None]]  # fmt: skip
    if obs.wall_starts.size:
        pts += [obs.wall_starts, obs.wall_ends]
    allp = np.concatenate(pts)
    lo = allp.min(axis=0) - ARENA_MARGIN
    hi = allp.max(axis=0) + ARENA_MARGIN
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


class Outcome:
    """The costs (``costs[key]``: (N,)), terminations (N,) bool and their reasons (N,) str of
    every robot after one step, in one compiled call (:func:`avtflock.envs._kernels.outcome`)."""

    def __init__(
        self,
        scenario: Scenario,
        q: np.ndarray,
        belief: np.ndarray,
        q_ref: np.ndarray,
        t: float,
        arena: tuple[float, float, float, float],
        isolation_after: float,
    ) -> None:
        fp = scenario.flocking
        obs = scenario.obstacles
        n = q.shape[0]
        costs = np.empty((n, len(COST_KEYS)))
        code = np.empty(n, dtype=np.int64)
        _kernels.outcome(
            q, belief, q_ref, float(t), np.asarray(arena, dtype=float), float(isolation_after),
            float(fp.d), float(fp.r), float(fp.d_obstacle),
            np.ascontiguousarray(obs.circle_centers, dtype=float).reshape(-1, 2),
            np.ascontiguousarray(obs.circle_radii, dtype=float).reshape(-1),
            np.ascontiguousarray(obs.wall_starts, dtype=float).reshape(-1, 2),
            np.ascontiguousarray(obs.wall_ends, dtype=float).reshape(-1, 2), costs, code,
        )  # fmt: skip
        self.matrix = costs  # (N, 5): the columns of COST_KEYS
        self.costs = {key: costs[:, c] for c, key in enumerate(COST_KEYS)}
        self.code = code  # (N,) index into REASONS
        self.terminated = code > 0

    def reason(self, i: int) -> str:
        """Why robot i's episode ended ("" if it goes on)."""
        return REASONS[int(self.code[i])]

    def rewards(self, weights: Mapping[str, float]) -> np.ndarray:
        """−Σ_k w_k · cost_k per robot (N,)."""
        w = np.array([weights[key] for key in COST_KEYS])
        return -(self.matrix @ w)
