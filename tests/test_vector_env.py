"""flock_v0.vector_env (issue 14 part 4): B copies of FlockEnv stepped in one compiled call;
each copy's observations, rewards and terminations equal its own FlockEnv's, expert actions
reproduce simulate(), bad input is one clear error."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

import avtflock  # noqa: E402
from avtflock.envs import flock_v0  # noqa: E402

OVER = {"simulation.duration": 1.0, "sensors.gps.lost_at": {"3": 0.4}}


def _equal_obs(a, b):
    assert a.keys() == b.keys()
    for agent in a:
        for key in a[agent]:
            np.testing.assert_array_equal(a[agent][key], b[agent][key], err_msg=f"{agent} {key}")


def test_copies_equal_their_own_env_with_random_actions():
    venv = flock_v0.vector_env(3, "paper", overrides=OVER)
    singles = [flock_v0.parallel_env("paper", overrides=OVER) for _ in range(3)]
    obs, _ = venv.reset(seed=10)
    for b, e in enumerate(singles):
        o, _ = e.reset(seed=10 + b)
        _equal_obs(obs[b], o)
    rng = np.random.default_rng(1)
    steps = 0
    while any(e.agents for e in venv.envs):
        acts = [{a: rng.normal(0, 0.05, 2) for a in e.agents} for e in venv.envs]
        got = venv.step(acts)
        for b, e in enumerate(singles):
            want = e.step(acts[b]) if e.agents else ({}, {}, {}, {}, {})
            _equal_obs(got[0][b], want[0])
            assert got[1][b] == want[1] and got[2][b] == want[2] and got[3][b] == want[3]
        steps += 1
    assert steps == venv.envs[0].scenario.n_steps
    for e, s in zip(venv.envs, singles, strict=True):
        a, b = e.simulation.result(), s.simulation.result()
        for key, arr in a.series().items():
            np.testing.assert_array_equal(arr, b.series()[key], err_msg=key)


def test_expert_actions_reproduce_simulate():
    venv = flock_v0.vector_env(2, "paper", overrides=OVER)
    venv.reset(seed=4)
    while any(e.agents for e in venv.envs):
        venv.step(venv.expert_actions())
    sc = venv.envs[0].scenario
    for b, e in enumerate(venv.envs):
        want = avtflock.simulate(sc, seed=4 + b)
        np.testing.assert_array_equal(e.simulation.result().q_true, want.q_true)
    with pytest.raises(RuntimeError, match="every agent of every copy is done"):
        venv.step([{}, {}])


def test_bad_input():
    with pytest.raises(ValueError, match="num_envs"):
        flock_v0.vector_env(0)
    venv = flock_v0.vector_env(2, "paper", overrides=OVER)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step([{}, {}])
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="one mapping per copy"):
        venv.step([{}])
    with pytest.raises(ValueError, match="robot_2"):
        venv.step([{"robot_2": [np.nan, 0.0]}, {}])
    with pytest.raises(ValueError, match="unknown agent"):
        venv.step([{"robot_9": [0.0, 0.0]}, {}])
