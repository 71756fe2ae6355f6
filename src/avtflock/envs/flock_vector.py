"""B copies of the flock environment stepped together (issue 14: batched stepping).

``flock_v0.vector_env(num_envs, scenario="paper", **kwargs)`` is a
:class:`FlockVectorEnv`: ``num_envs`` :class:`~avtflock.envs.flock_v0.FlockEnv` copies (the
same spaces, rewards and terminations; ``**kwargs`` as FlockEnv's) whose simulations are
advanced in one compiled call (:class:`avtflock.sim.batch.BatchSimulation`), the copies
spread over the cores. Each copy equals its own ``FlockEnv`` bit for bit.

The copies run in lockstep, as PettingZoo's parallel API does within one environment:
``reset(seed=s)`` resets all (copy b with seed s + b), ``step(actions)`` takes one dict of
actions per copy (``actions[b]``; an absent agent takes its expert action) and returns five
lists, one entry per copy, each as :meth:`FlockEnv.step` returns them. A copy whose agents
are all done (terminated) keeps its halted robots in its world and returns empty dicts until
every copy is done; then call ``reset()``. Truncation (the end of the run or ``max_cycles``)
comes at the same step for every copy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from avtflock.envs.flock_v0 import FlockEnv
from avtflock.sim.batch import BatchSimulation
from avtflock.sim.scenario import Scenario
from avtflock.sim.threads import THREADS_FROM

__all__ = ["FlockVectorEnv"]


class FlockVectorEnv:
    """``num_envs`` copies of :class:`FlockEnv` stepped together (module docstring).

    Attributes
    ----------
    envs : list of FlockEnv
        The copies (their ``possible_agents``, spaces, ``agents`` and ``simulation``).
    num_envs : int
    """

    def __init__(
        self, num_envs: int, scenario: str | Path | Scenario = "paper", **kwargs: Any
    ) -> None:
        if isinstance(num_envs, bool) or int(num_envs) < 1:
            raise ValueError(f"num_envs: an integer >= 1 (got {num_envs!r})")
        self.num_envs = int(num_envs)
        self.envs = [FlockEnv(scenario, **kwargs) for _ in range(self.num_envs)]
        for e in self.envs:
            e._batched = True
        first = self.envs[0]
        if first.scenario.robots.count >= THREADS_FROM and first.scenario.simulation.threads != 1:
            raise ValueError(
                f"scenario: a vector env batches runs of fewer than {THREADS_FROM} robots (each "
                "on one thread); set simulation.threads = 1 for larger ones"
            )
        self.possible_agents = first.possible_agents
        self._batch: BatchSimulation | None = None

    def observation_space(self, agent: str):
        return self.envs[0].observation_space(agent)

    def action_space(self, agent: str):
        return self.envs[0].action_space(agent)

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Reset every copy (copy b with seed ``seed + b``; unseeded: each draws its own);
        returns the lists of observations and infos."""
        out = [
            e.reset(seed=None if seed is None else int(seed) + b, options=options)
            for b, e in enumerate(self.envs)
        ]
        self._batch = BatchSimulation.of([e.simulation for e in self.envs])
        return [o for o, _ in out], [i for _, i in out]

    def step(self, actions: Sequence[Mapping[str, Any] | None]):
        """One step of every copy: ``actions[b]`` the live agents' actions of copy b (None or
        {}: every agent its expert's); returns five lists (observations, rewards,
        terminations, truncations, infos), one entry per copy."""
        if self._batch is None:
            raise RuntimeError("call reset() first")
        if len(actions) != self.num_envs:
            raise ValueError(f"actions: one mapping per copy ({self.num_envs}, got {len(actions)})")
        live = [bool(e.agents) for e in self.envs]
        if not any(live):
            raise RuntimeError("every agent of every copy is done: call reset()")
        n = self.envs[0].scenario.robots.count
        u = np.zeros((self.num_envs, n, 2))
        for b, (e, a) in enumerate(zip(self.envs, actions, strict=True)):
            if live[b]:
                u[b] = e._commands(a or {})
        self._batch.act(u, sense_next=True)
        results = [e._finish() if live[b] else ({}, {}, {}, {}, {}) for b, e in
                   enumerate(self.envs)]  # fmt: skip
        if self._batch.steps_done >= self._batch.n_steps:  # every copy's last sample
            self._batch.step()
        return tuple([r[i] for r in results] for i in range(5))

    def expert_actions(self) -> list[dict[str, np.ndarray]]:
        """Every live agent's expert action, per copy."""
        return [{a: e.expert_action(a) for a in e.agents} for e in self.envs]

    def close(self) -> None:
        for e in self.envs:
            e.close()
        self._batch = None
