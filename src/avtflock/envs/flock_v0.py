"""A PettingZoo ``ParallelEnv`` of the flock: one agent per robot, stepping the simulator.

``parallel_env(scenario="paper", ...)`` (or :class:`FlockEnv`) runs a scenario with
:class:`avtflock.sim.engine.Simulation`, one environment step per simulation step (dt).
Agents are ``"robot_1"`` … ``"robot_N"`` (the scenario file's 1-based ids; row i − 1 of the
simulator's arrays). ``env(...)`` is the same environment in PettingZoo's AEC form, and
:class:`SingleRobotEnv` a Gymnasium ``Env`` in which one robot learns and the others follow
the paper's controller. Needs the ``rl`` extra: ``pip install "avtflock[rl]"``.

Action
    The robot's desired offset-point velocity u = (u_x, u_y), m/s, in the world frame: what
    the flocking law commands (paper eq. (21)-(22)). The simulator then applies it as it does
    the law's: the safety filter (``[safety] enabled``), then eq. (16) u → [v, ω] with the
    saturations |v| ≤ ``robots.speed_max``, |ω| ≤ ``robots.omega_max``. The space is a
    float64 Box [−b, b]², b = ``action_bound`` (default: twice the PI law's navigation bound
    max(x*, y*), 3.5 m/s in ``paper``, whose commands stayed below 2.2 m/s; Olfati-Saber's law
    ``speed_limit``). Actions are applied as given, not clipped (any finite value); an agent
    left out of the actions (or given None) takes its expert action.
    :meth:`FlockEnv.expert_action` is the law's own command u for the step the action will
    finish (unclipped: it may exceed the Box, rarely).

Observation (a Dict of float64 arrays; what the robot knows, never the truth)
    ``position`` (2,) its belief q̂ (what it broadcasts), m; ``uncertainty`` (1,) the std σ
    of that belief, m (GPS: ``sensors.gps.noise_std``; ``ekf``, ``cooperative``,
    ``pose-ekf``: √λ_max of the 2 × 2 position covariance; the range-level estimators: the
    snapshot Cramér–Rao bound σ_r √trace(J⁻¹) of this step's ranges at the belief — as the
    safety filter's "covariance" margin takes it — capped at
    :data:`~avtflock.envs._observe.UNCERTAINTY_CAP` = 10 m, which also means "no bound":
    fewer than two ranges); ``gps`` (1,) 1.0 with GPS this step; ``heading`` (2,) cos θ,
    sin θ of the heading it steers with; ``reference`` (4,) q_ref − q̂ and v_ref (the
    navigation target every robot is given); ``neighbours`` (K, 2) the broadcast positions
    q̂_j − q̂ of the K = ``max_neighbours`` (default N − 1) nearest other robots within
    ``neighbour_range`` (default ``flocking.r``, the law's interaction range), nearest first,
    with ``neighbour_mask`` (K,); ``ranges`` (A, 3) this step's range readings [range,
    anchor's broadcast position − q̂] (A = ``sensors.range.max_anchors``; GPS robots range
    nothing), with ``range_mask`` (A,); ``obstacles`` (M, 2) the vector from q̂ to the
    nearest surface point of each obstacle (circles then walls, M = their count, at least
    1), with ``obstacle_mask`` (M,). Masks are 1.0 for a filled row, 0.0 for padding (row
    0). ``gymnasium.spaces.flatten`` gives one vector (keys in alphabetical order).

Reward
    −Σ_k w_k · cost_k per robot, weights by key (``reward_weights``; defaults
    :data:`~avtflock.envs._reward.DEFAULT_REWARD_WEIGHTS`: lattice 1, tracking 1, collision
    10, obstacle 10, estimation 0; an unknown key is a ValueError). The costs, from the true
    offset points after the step (``infos[agent]["costs"]``): ``lattice`` mean |‖q_i − q_j‖ −
    d| / d over the robots within r (1 with none); ``tracking`` ‖centroid − q_ref‖, m (shared);
    ``collision`` 1 if another robot is closer than 0.5 d; ``obstacle`` max(0, 1 − c / d′),
    c the clearance to the nearest obstacle, d′ = ``flocking.d_obstacle``; ``estimation``
    ‖q̂ − q‖, m.

Termination (true positions after the step; ``infos[agent]["termination"]`` says why)
    ``"collision"``: another robot closer than 0.5 d (both end); ``"obstacle"``: closer than
    d / 4 to an obstacle surface (a robot body of radius d / 4, the one at which two robots
    touch at 0.5 d) or inside it; ``"isolated"``: farther than r from every other robot — it
    left the flock — from ``isolation_after`` on (default ``simulation.settle_time``: robots
    start spread out and gather first); ``"arena"``: outside the arena box (``arena`` =
    (x_min, x_max, y_min, y_max), m; default the box around the start positions, the
    reference path and the obstacles, grown by 2 m). A terminated robot's body stays in the
    world, halted (u = 0): the others still range to it and hear its broadcasts.

Truncation
    Every remaining agent at the end of the run (``simulation.duration``; then the simulation
    records its last sample and ``FlockEnv.simulation.result()`` is the run's
    :class:`~avtflock.sim.results.SimulationResult`) or after ``max_cycles`` steps.

Reset
    ``reset(seed=s)`` starts the simulation with seed s (placement, GPS events, every noise):
    expert actions then reproduce ``simulate(scenario, seed=s)`` (tested to 1e-9: bit for
    bit). Unseeded resets draw their seed from the generator of the last seeded one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
    from pettingzoo.utils import parallel_to_aec
except ImportError as exc:  # pragma: no cover - the rl extra is missing
    raise ImportError(
        'avtflock.envs needs the rl extra (pettingzoo, gymnasium): pip install "avtflock[rl]"'
    ) from exc

from avtflock.envs import _observe, _render, _reward
from avtflock.io.config import apply_overrides, config_to_dict, load_scenario, validate_config
from avtflock.sim.engine import Simulation
from avtflock.sim.scenario import Scenario

__all__ = ["FlockEnv", "SingleRobotEnv", "env", "parallel_env", "vector_env"]

DEFAULT_REWARD_WEIGHTS = _reward.DEFAULT_REWARD_WEIGHTS
UNCERTAINTY_CAP = _observe.UNCERTAINTY_CAP


def _scenario(scenario: str | Path | Scenario, overrides: Mapping[str, Any] | None) -> Scenario:
    if isinstance(scenario, Scenario):
        if not overrides:
            return scenario
        return validate_config(apply_overrides(config_to_dict(scenario), overrides))
    return load_scenario(scenario, overrides)


def _default_bound(scenario: Scenario) -> float:
    fp = scenario.flocking
    if fp.controller == "pi":
        return 2.0 * max(fp.pi.nav_limit)
    return float(fp.olfati_saber.speed_limit)


def _positive(name: str, value: float, inf_ok: bool = False) -> float:
    v = float(value)
    if not (v > 0 and (inf_ok or math.isfinite(v))):
        raise ValueError(f"{name}: a positive number (got {value!r})")
    return v


class FlockEnv(ParallelEnv):
    """The flock as a PettingZoo ``ParallelEnv`` (the module docstring has the spaces, the
    reward and the terminations).

    Parameters
    ----------
    scenario : str, Path or Scenario
        A built-in scenario's name, a scenario file, or a :class:`Scenario`.
    overrides : mapping, optional
        ``{"dotted.key": value}`` applied to the scenario (as ``--set``).
    reward_weights : mapping, optional
        Weights of the reward terms, updating the defaults (unknown key: ValueError).
    max_cycles : int, optional
        Truncate every agent after this many steps (default: at the end of the run).
    arena : (x_min, x_max, y_min, y_max), optional
        The box a robot must stay in, m (default: around the start, the reference and the
        obstacles, grown by 2 m).
    neighbour_range : float, optional
        How far the observed broadcasts reach, m (default ``flocking.r``; inf: everyone).
    max_neighbours : int, optional
        Rows of the ``neighbours`` observation (default N − 1).
    action_bound : float, optional
        Half-width of the action Box, m/s (default: twice the navigation bound).
    isolation_after : float, optional
        From this time on, a robot farther than r from every other terminates, s (default
        ``simulation.settle_time``; inf: never).
    render_mode : {None, "rgb_array"}
    """

    metadata = {"name": "flock_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(
        self,
        scenario: str | Path | Scenario = "paper",
        *,
        overrides: Mapping[str, Any] | None = None,
        reward_weights: Mapping[str, float] | None = None,
        max_cycles: int | None = None,
        arena: tuple[float, float, float, float] | None = None,
        neighbour_range: float | None = None,
        max_neighbours: int | None = None,
        action_bound: float | None = None,
        isolation_after: float | None = None,
        render_mode: str | None = None,
    ) -> None:
        sc = _scenario(scenario, overrides)
        self.scenario = sc
        n = sc.robots.count
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: None or 'rgb_array' (got {render_mode!r})")
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / sc.simulation.dt}
        self.reward_weights = _reward.reward_weights(reward_weights)
        if max_cycles is not None and (isinstance(max_cycles, bool) or int(max_cycles) < 1):
            raise ValueError(f"max_cycles: an integer >= 1 or None (got {max_cycles!r})")
        self.max_cycles = None if max_cycles is None else int(max_cycles)
        if arena is not None:
            x0, x1, y0, y1 = (float(v) for v in arena)
            if not (x0 < x1 and y0 < y1):
                raise ValueError(f"arena: (x_min, x_max, y_min, y_max) with min < max ({arena})")
            arena = (x0, x1, y0, y1)
        self._arena_given = arena
        self.arena = arena
        self.neighbour_range = _positive(
            "neighbour_range", sc.flocking.r if neighbour_range is None else neighbour_range,
            inf_ok=True,
        )  # fmt: skip
        k = max(1, n - 1) if max_neighbours is None else int(max_neighbours)
        if k < 1:
            raise ValueError(f"max_neighbours: an integer >= 1 (got {max_neighbours!r})")
        self.max_neighbours = k
        bound = _default_bound(sc) if action_bound is None else action_bound
        self.action_bound = _positive("action_bound", bound)
        self.isolation_after = (
            sc.simulation.settle_time if isolation_after is None else float(isolation_after)
        )
        self.possible_agents = [f"robot_{i + 1}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._slots = sc.sensors.range.max_anchors
        self._obstacle_rows = max(1, sc.obstacles.count)
        self.observation_spaces = {
            a: _observe.observation_space(k, self._slots, self._obstacle_rows)
            for a in self.possible_agents
        }
        b = self.action_bound
        self.action_spaces = {
            a: spaces.Box(-b, b, shape=(2,), dtype=np.float64) for a in self.possible_agents
        }
        self._observer = _observe.Observer(sc, k, self.neighbour_range, self._slots)
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(6 * n + 2,), dtype=np.float64)
        times = np.arange(sc.n_steps + 1) * sc.simulation.dt
        self._q_ref, self._v_ref = sc.reference.evaluate_many(times)
        self._sim: Simulation | None = None
        self._snap: _observe.Snapshot | None = None
        self._seeds: np.random.Generator | None = None
        self._halted = np.zeros(n, dtype=bool)
        self._cycles = 0
        self._batched = False  # stepped by a FlockVectorEnv (which records the last sample)

    # -- spaces ---------------------------------------------------------------------------

    def observation_space(self, agent: str) -> spaces.Dict:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    @property
    def simulation(self) -> Simulation:
        """The simulation being stepped (after :meth:`reset`)."""
        if self._sim is None:
            raise RuntimeError("call reset() first")
        return self._sim

    # -- episode --------------------------------------------------------------------------

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict]]:
        """Start a run: seed ``seed`` (else one drawn from the last seeded reset's generator,
        or from fresh entropy); returns the observations and infos of every robot."""
        if seed is not None:
            self._seeds = np.random.default_rng(seed)
            run_seed = int(seed)
        else:
            if self._seeds is None:
                self._seeds = np.random.default_rng()
            run_seed = int(self._seeds.integers(2**31 - 1))
        if self._sim is not None and self._sim.seed == run_seed:
            self._sim.reset()
        else:
            self._sim = Simulation(self.scenario, seed=run_seed)
        self._sim.sense()
        self._snap = self._snapshot()
        if self._arena_given is None:
            self.arena = _reward.default_arena(self.scenario, self._snap.q)
        self.agents = self.possible_agents[:]
        self._halted[:] = False
        self._cycles = 0
        obs = self._observations(self.agents)
        return obs, {a: {} for a in self.agents}

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Finish this step with the live agents' actions (absent or None: the expert's) and
        sense the next; returns observations, rewards, terminations, truncations, infos of
        the agents that acted."""
        u = self._commands(actions)
        self._sim.act(u, sense_next=True)
        return self._finish()

    def _commands(self, actions: Mapping[str, Any]) -> np.ndarray:
        """The (N, 2) commands of this step: the live agents' actions (checked), the expert's
        for the others, 0 for the halted."""
        if self._sim is None or self._snap is None:
            raise RuntimeError("call reset() first")
        if not self.agents:
            raise RuntimeError("every agent is done: call reset()")
        live_set = set(self.agents)
        u = self._snap.command.copy()
        for name, action in actions.items():
            i = self._index.get(name)
            if i is None:
                raise ValueError(f"actions: unknown agent {name!r} (agents robot_1 … "
                                 f"robot_{len(self.possible_agents)})")  # fmt: skip
            if action is None or name not in live_set:
                continue
            a = np.asarray(action, dtype=np.float64)
            if a.shape != (2,):
                raise ValueError(_bad_action(name, action))
            u[i] = a
        if not np.isfinite(u).all():  # one check for all (the expert's are finite)
            bad = next(n for n, a in actions.items() if not np.isfinite(u[self._index[n]]).all())
            raise ValueError(_bad_action(bad, actions[bad]))
        u[self._halted] = 0.0
        return u

    def _finish(self) -> tuple[dict, dict, dict, dict, dict]:
        """After the simulation ran the step (and sensed the next): the agents' observations,
        rewards, terminations, truncations and infos; records the last sample at the end."""
        live = self.agents
        sim = self._sim
        self._cycles += 1
        snap = self._snapshot()
        self._snap = snap
        sc = self.scenario
        t = snap.k * sc.simulation.dt
        out = _reward.Outcome(sc, snap.q, snap.belief, snap.q_ref, t, self.arena,
                              self.isolation_after)  # fmt: skip
        rewards = out.rewards(self.reward_weights).tolist()
        at_end = snap.k >= sc.n_steps
        truncate = at_end or (self.max_cycles is not None and self._cycles >= self.max_cycles)
        obs = self._observations(live)
        costs, codes = out.matrix.tolist(), out.code.tolist()
        keys, reasons = _reward.COST_KEYS, _reward.REASONS
        rew, term, trunc, infos = {}, {}, {}, {}
        for a in live:
            i = self._index[a]
            rew[a] = rewards[i]
            term[a] = codes[i] > 0
            trunc[a] = truncate
            infos[a] = {
                "costs": dict(zip(keys, costs[i], strict=True)),
                "termination": reasons[codes[i]],
                "t": t,
            }
            if term[a]:
                self._halted[i] = True
        self.agents = [a for a in live if not (term[a] or trunc[a])]
        if at_end and not self._batched:  # the last sample (t = duration): result() complete
            sim.act()
        return obs, rew, term, trunc, infos

    def expert_action(self, agent: str) -> np.ndarray:
        """The paper's controller for ``agent`` this step: the flocking law's command u (m/s,
        (2,)), computed on what the robots broadcast. Passing every agent's expert action
        reproduces :func:`avtflock.simulate`."""
        if self._snap is None:
            raise RuntimeError("call reset() first")
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r}")
        return self._snap.command[self._index[agent]].copy()

    def state(self) -> np.ndarray:
        """The global state: true poses [x, y, θ] (N × 3), beliefs (N × 2), GPS flags (N),
        reference q_ref (2), flattened (``state_space``)."""
        if self._snap is None:
            raise RuntimeError("call reset() first")
        s = self._snap
        return np.concatenate([s.pose.ravel(), s.belief.ravel(), s.gps.astype(np.float64), s.q_ref])

    def render(self) -> np.ndarray | None:
        """``render_mode="rgb_array"``: the run so far as one frame of the project's video
        (the arena, the view following the flock, estimates, links, trails), (H, W, 3) uint8,
        640 × 360."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() without render_mode: pass render_mode='rgb_array'")
            return None
        if self._sim is None or self._snap is None:
            raise RuntimeError("call reset() first")
        s = self._snap
        now = {"t": s.k * self.scenario.simulation.dt, "q_true": s.q, "theta": s.pose[:, 2],
               "q_belief": s.belief, "gps": s.gps, "q_ref": s.q_ref}  # fmt: skip
        result = _render.history_result(
            self.scenario, self._sim.seed, self._sim.series(), self._sim.n_recorded, now
        )
        return _render.render_frame(result)

    def close(self) -> None:
        self._sim = None
        self._snap = None

    # -- internals ------------------------------------------------------------------------

    def _snapshot(self) -> _observe.Snapshot:
        sim = self._sim
        sc = self.scenario
        k = sim.steps_done
        pose = np.array(sim.pose)
        l_off = sc.robots.offset
        q = pose[:, :2].copy()
        q[:, 0] += l_off * np.cos(pose[:, 2])
        q[:, 1] += l_off * np.sin(pose[:, 2])
        belief = np.array(sim.belief)
        gps = np.array(sim.gps)
        read_j, read_v, n_read = _observe.range_arrays(*sim.readings(), self._slots)
        sigma = _observe.position_sigma(sc, belief, gps, sim.covariance, read_j, n_read)
        return _observe.Snapshot(
            k=k, pose=pose, q=q, belief=belief, gps=gps, heading=_steering_heading(sim, pose),
            command=np.array(sim.command), sigma=sigma, read_j=read_j, read_v=read_v,
            n_read=n_read, q_ref=self._q_ref[k], v_ref=self._v_ref[k],
        )  # fmt: skip

    def _observations(self, agents: list[str]) -> dict[str, dict[str, np.ndarray]]:
        batch = self._observer(self._snap)
        keys = tuple(batch)
        rows = list(zip(*(list(v) for v in batch.values()), strict=True))  # robot i's views
        index = self._index
        return {a: dict(zip(keys, rows[index[a]], strict=True)) for a in agents}


def _bad_action(name: str, action: Any) -> str:
    return f"actions[{name!r}]: two finite numbers (u_x, u_y) in m/s (got {action!r})"


def _steering_heading(sim: Simulation, pose: np.ndarray) -> np.ndarray:
    """The heading each robot steers with: the true one (``sensors.odometry.heading =
    "known"``) or its belief θ̂ (``"estimated"``: :attr:`Simulation.heading`)."""
    if sim.scenario.sensors.odometry.heading == "known":
        return pose[:, 2].copy()
    return np.array(sim.heading)


def parallel_env(scenario: str | Path | Scenario = "paper", **kwargs: Any) -> FlockEnv:
    """The flock as a PettingZoo ``ParallelEnv``: ``FlockEnv(scenario, **kwargs)``."""
    return FlockEnv(scenario, **kwargs)


def env(scenario: str | Path | Scenario = "paper", **kwargs: Any):
    """The same environment in PettingZoo's AEC form (``parallel_to_aec``)."""
    return parallel_to_aec(FlockEnv(scenario, **kwargs))


def vector_env(num_envs: int, scenario: str | Path | Scenario = "paper", **kwargs: Any):
    """``num_envs`` copies of the environment stepped together, their simulations in one
    compiled call: :class:`avtflock.envs.flock_vector.FlockVectorEnv`."""
    from avtflock.envs.flock_vector import FlockVectorEnv

    return FlockVectorEnv(num_envs, scenario, **kwargs)


raw_env = FlockEnv


def _default_robot(sc: Scenario) -> int:
    """The 0-based row of the first robot that never has GPS, else of the first that loses
    it, else the last robot."""
    gps = sc.sensors.gps
    if gps.never:
        return int(min(gps.never)) - 1
    if gps.lost_at:
        return int(min(gps.lost_at)) - 1
    return sc.robots.count - 1


class SingleRobotEnv(gymnasium.Env):
    """A Gymnasium ``Env``: one robot learns, the others take their expert actions.

    Parameters
    ----------
    scenario : as :class:`FlockEnv`.
    robot : str, optional
        The learning agent, ``"robot_<id>"`` (default: the first robot that never has GPS —
        robot 6 in ``paper`` — else the first that loses it, else the last).
    **kwargs
        :class:`FlockEnv`'s other parameters (``render_mode`` included).

    Observation and action spaces are that robot's in :class:`FlockEnv`; the episode ends
    when it terminates (the others that terminate are halted) or at truncation.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        scenario: str | Path | Scenario = "paper",
        *,
        robot: str | None = None,
        **kwargs: Any,
    ) -> None:
        self.flock = FlockEnv(scenario, **kwargs)
        if robot is None:
            robot = self.flock.possible_agents[_default_robot(self.flock.scenario)]
        if robot not in self.flock.possible_agents:
            raise ValueError(
                f"robot: one of robot_1 … robot_{len(self.flock.possible_agents)} (got {robot!r})"
            )
        self.robot = robot
        self.render_mode = self.flock.render_mode
        self.metadata = {**type(self).metadata, "render_fps": self.flock.metadata["render_fps"]}
        self.observation_space = self.flock.observation_space(robot)
        self.action_space = self.flock.action_space(robot)
        self._done = True

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        run_seed = seed if seed is not None else int(self.np_random.integers(2**31 - 1))
        obs, infos = self.flock.reset(seed=run_seed, options=options)
        self._done = False
        return obs[self.robot], infos[self.robot]

    def step(self, action):
        if self._done:
            raise RuntimeError("the episode is over: call reset()")
        obs, rew, term, trunc, infos = self.flock.step({self.robot: action})
        r = self.robot
        self._done = term[r] or trunc[r]
        return obs[r], rew[r], term[r], trunc[r], infos[r]

    def expert_action(self) -> np.ndarray:
        """The learning robot's expert action this step (:meth:`FlockEnv.expert_action`)."""
        return self.flock.expert_action(self.robot)

    def render(self) -> np.ndarray | None:
        return self.flock.render()

    def close(self) -> None:
        self.flock.close()
