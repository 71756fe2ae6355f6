"""The PettingZoo environment and its Gymnasium single-robot wrapper (avtflock.envs, issue 14):
the libraries' own API checks, expert actions = simulate(), random actions for 10 000 steps
with every termination flagged, observations and rewards against independent NumPy."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from pettingzoo.test import (  # noqa: E402
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
)

from avtflock.envs import _reward, flock_v0  # noqa: E402
from avtflock.estimation.bounds import range_crlb_rmse  # noqa: E402
from avtflock.io.config import load_scenario  # noqa: E402
from avtflock.model.obstacles import obstacle_clearance  # noqa: E402
from avtflock.sim.engine import Simulation, simulate  # noqa: E402
from avtflock.sim.metrics import pair_distances  # noqa: E402

SHORT = {"simulation.duration": 40.0}  # 2 000 steps of the paper's run

# Runs shorter than the paper's settle time (100 s) warn that its after-settling metrics are empty.
pytestmark = pytest.mark.filterwarnings("ignore:simulation.settle_time")


def _offset_points(pose: np.ndarray, l_off: float) -> np.ndarray:
    return pose[:, :2] + l_off * np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])


def _no_library_warnings(record) -> list[str]:
    return [str(w.message) for w in record if "pettingzoo" in str(w.filename).lower()]


# -- the libraries' checks ---------------------------------------------------------------


def test_parallel_api_test_passes():
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        parallel_api_test(flock_v0.parallel_env(), num_cycles=1000)
    assert not _no_library_warnings(record)


def test_parallel_seed_test_passes():
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        parallel_seed_test(lambda: flock_v0.parallel_env(), num_cycles=100)
    assert not _no_library_warnings(record)


def test_max_cycles_test_passes():
    max_cycles_test(flock_v0)


def test_aec_api_test_passes():
    api_test(flock_v0.env(), num_cycles=100)


def test_gymnasium_check_env_passes_for_the_single_robot_wrapper():
    env = flock_v0.SingleRobotEnv(render_mode="rgb_array")
    check_env(env)  # warns (does not fail) about the unbounded positions and m/s actions
    assert env.robot == "robot_6"  # paper: robot 6 never has GPS


# -- expert = the simulator ----------------------------------------------------------------


def test_expert_actions_reproduce_simulate_over_2000_steps():
    sc = load_scenario("paper", SHORT)
    env = flock_v0.parallel_env(sc)
    env.reset(seed=3)
    steps = 0
    while env.agents:
        _, rew, term, trunc, _ = env.step({a: env.expert_action(a) for a in env.agents})
        steps += 1
        assert not any(term.values())
        assert all(np.isfinite(list(rew.values())))
    assert steps == sc.n_steps == 2000 and all(trunc.values())
    got = env.simulation.result()
    ref = simulate(sc, seed=3)
    for key in ("q_true", "theta", "q_belief", "inputs", "command"):
        np.testing.assert_allclose(getattr(got, key), getattr(ref, key), rtol=0, atol=1e-9)
    assert np.array_equal(got.q_true, ref.q_true)  # in fact bit for bit


def test_missing_or_none_actions_are_the_expert_and_the_single_robot_env_too():
    sc = load_scenario("paper", {"simulation.duration": 4.0})
    sim = Simulation(sc, seed=1)
    sim.step(150)
    env = flock_v0.parallel_env(sc)
    env.reset(seed=1)
    for k in range(150):
        env.step({"robot_2": None} if k % 2 else {})
    np.testing.assert_array_equal(env.simulation.pose, sim.pose)
    single = flock_v0.SingleRobotEnv(sc)
    single.reset(seed=1)
    for _ in range(150):
        single.step(single.expert_action())
    np.testing.assert_array_equal(single.flock.simulation.pose, sim.pose)


# -- random actions ----------------------------------------------------------------------


def test_random_actions_10000_steps_no_nan_every_exit_terminated():
    """Random actions in a tight arena (the start box) with isolation checked from t = 5 s:
    robots leave it, collide and end up alone; every such robot must be terminated in the
    step it happens, with its reason, and then stay halted where it is."""
    sc = load_scenario("paper", SHORT)
    arena = (2.5, 5.5, -1.5, 1.5)
    env = flock_v0.parallel_env(sc, arena=arena, isolation_after=5.0)
    fp = sc.flocking
    l_off = sc.robots.offset
    seen: dict[str, int] = {}
    seed = 0
    env.reset(seed=seed)
    for agent in env.possible_agents:
        env.action_space(agent).seed(7)
    halted_pose: dict[int, np.ndarray] = {}
    truncated = 0
    for _ in range(10_000):
        if not env.agents:
            seed += 1
            env.reset(seed=seed)
            halted_pose = {}
        live = list(env.agents)
        actions = {a: env.action_space(a).sample() for a in live}
        obs, rew, term, trunc, infos = env.step(actions)
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == set(live)
        for a in live:
            assert all(np.all(np.isfinite(v)) for v in obs[a].values()), a
            assert env.observation_space(a).contains(obs[a])
            assert math.isfinite(rew[a])
        state = env.state()
        assert np.all(np.isfinite(state))
        pose = np.array(env.simulation.pose)
        q = _offset_points(pose, l_off)
        t = infos[live[0]]["t"]
        dist = pair_distances(q[None])[0]
        np.fill_diagonal(dist, np.inf)
        for a in live:
            i = int(a.split("_")[1]) - 1
            x, y = q[i]
            outside = not (arena[0] <= x <= arena[1] and arena[2] <= y <= arena[3])
            expected = (
                "collision" if dist[i].min() < 0.5 * fp.d
                else "obstacle" if obstacle_clearance(sc.obstacles, q[i : i + 1]).min()
                < 0.25 * fp.d
                else "isolated" if dist[i].min() > fp.r and t >= 5.0
                else "arena" if outside
                else ""
            )  # fmt: skip
            assert infos[a]["termination"] == expected, (a, expected, infos[a])
            assert term[a] == bool(expected)
            if expected:
                seen[expected] = seen.get(expected, 0) + 1
                assert a not in env.agents
                halted_pose[i] = pose[i].copy()
        truncated += sum(trunc.values())
        for i, p in halted_pose.items():  # halted robots do not move
            np.testing.assert_array_equal(pose[i], p)
        assert set(env.agents) == {a for a in live if not (term[a] or trunc[a])}
    assert seen.get("arena", 0) > 0 and seen.get("isolated", 0) > 0, seen
    assert sum(seen.values()) > 20 and truncated > 0, (seen, truncated)


def test_collisions_terminate_both_robots():
    sc = load_scenario(
        "paper",
        {
            "robots.initial.kind": "given",
            "robots.initial.positions": [[0, 0], [0.3, 0], [3, 0], [3.3, 0], [3, 3], [3.3, 3]],
            "robots.initial.headings": [0.0, math.pi, 0.0, 0.0, 0.0, 0.0],
        },
    )
    env = flock_v0.parallel_env(sc, reward_weights={"collision": 5.0})
    env.reset(seed=0)
    stop = np.zeros(2)
    for _ in range(200):
        actions = {a: stop for a in env.agents}
        actions.update({"robot_1": np.array([0.3, 0.0]), "robot_2": np.array([-0.3, 0.0])})
        _, rew, term, _, infos = env.step(actions)
        if term.get("robot_1"):
            break
    assert term["robot_1"] and term["robot_2"]
    assert infos["robot_1"]["termination"] == infos["robot_2"]["termination"] == "collision"
    assert infos["robot_1"]["costs"]["collision"] == 1.0
    assert "robot_1" not in env.agents and "robot_3" in env.agents


# -- observations, rewards, weights ------------------------------------------------------


@pytest.mark.parametrize("estimator", ["avt", "ekf"])
def test_observation_is_what_the_robot_knows(estimator):
    sc = load_scenario("paper", {**SHORT, "estimator.kind": estimator})
    env = flock_v0.parallel_env(sc, neighbour_range=2.0)
    obs, _ = env.reset(seed=5)
    for _ in range(300):
        obs, *_ = env.step({})
    sim = env.simulation
    belief = np.array(sim.belief)
    gps = np.array(sim.gps)
    ranges = sim.ranges()
    i = 5  # robot 6: no GPS
    o = obs["robot_6"]
    assert env.observation_space("robot_6").contains(o)
    np.testing.assert_array_equal(o["position"], belief[i])
    assert o["gps"][0] == 0.0 and obs["robot_1"]["gps"][0] == 1.0
    th = sim.pose[i, 2]
    np.testing.assert_allclose(o["heading"], [math.cos(th), math.sin(th)], atol=1e-15)
    t = sim.steps_done * sc.simulation.dt
    q_ref, v_ref = sc.reference.evaluate_many(np.array([t]))
    np.testing.assert_allclose(o["reference"], np.r_[q_ref[0] - belief[i], v_ref[0]], atol=1e-12)
    # ranges: this step's readings, anchors at their broadcast positions
    mine = ranges[i]
    assert o["range_mask"].sum() == len(mine) > 0
    for a, (j, r) in enumerate(mine):
        np.testing.assert_allclose(o["ranges"][a], [r, *(belief[j] - belief[i])], atol=1e-12)
    assert not o["ranges"][len(mine) :].any()
    # neighbours: the others' broadcasts within 2 m, nearest first
    rel = np.delete(belief - belief[i], i, axis=0)
    d = np.linalg.norm(rel, axis=1)
    keep = np.argsort(d, kind="stable")[: int((d <= 2.0).sum())]
    assert o["neighbour_mask"].sum() == keep.size
    np.testing.assert_allclose(o["neighbours"][: keep.size], rel[keep], atol=1e-12)
    # the obstacle: the nearest surface point of the circle
    vec = o["obstacles"][0]
    clear = obstacle_clearance(sc.obstacles, belief[i : i + 1])[0, 0]
    assert o["obstacle_mask"][0] == 1.0
    assert abs(np.linalg.norm(vec) - abs(clear)) < 1e-12
    # uncertainty: snapshot CRLB (range-level) or √λ_max of the covariance (EKF)
    if estimator == "ekf":
        want = math.sqrt(np.linalg.eigvalsh(np.array(sim.covariance[i])).max())
    else:
        anchors = belief[[j for j, _ in mine]]
        valid = np.ones(len(mine), dtype=bool)
        want = float(range_crlb_rmse(anchors, belief[i], valid, sc.sensors.range.noise_std))
    assert o["uncertainty"][0] == pytest.approx(want, rel=1e-12)
    assert obs["robot_1"]["uncertainty"][0] == sc.sensors.gps.noise_std  # GPS robot
    assert gps[0] and not gps[i]


def test_rewards_and_costs_against_numpy():
    sc = load_scenario(
        "paper",
        {**SHORT, "obstacles.walls": [{"start": [2.0, -3.0], "end": [6.0, -3.0]}]},
    )
    weights = {"lattice": 0.5, "tracking": 2.0, "collision": 10.0, "obstacle": 3.0,
               "estimation": 1.5}  # fmt: skip
    env = flock_v0.parallel_env(sc, reward_weights=weights)
    env.reset(seed=2)
    fp = sc.flocking
    for k in range(400):
        _, rew, _, _, infos = env.step({})
        if k % 50:
            continue
        sim = env.simulation
        q = _offset_points(np.array(sim.pose), sc.robots.offset)
        belief = np.array(sim.belief)
        t = sim.steps_done * sc.simulation.dt
        q_ref = sc.reference.evaluate_many(np.array([t]))[0][0]
        dist = pair_distances(q[None])[0]
        np.fill_diagonal(dist, np.inf)
        clearance = obstacle_clearance(sc.obstacles, q).min(axis=1)
        for i, a in enumerate(env.possible_agents):
            near = dist[i] < fp.r
            costs = {
                "lattice": float(np.mean(np.abs(dist[i][near] - fp.d) / fp.d)) if near.any()
                else 1.0,
                "tracking": float(np.linalg.norm(q.mean(axis=0) - q_ref)),
                "collision": float(dist[i].min() < 0.5 * fp.d),
                "obstacle": max(0.0, 1.0 - clearance[i] / fp.d_obstacle),
                "estimation": float(np.linalg.norm(belief[i] - q[i])),
            }  # fmt: skip
            for key, value in costs.items():
                assert infos[a]["costs"][key] == pytest.approx(value, rel=1e-12, abs=1e-14)
            want = -sum(weights[key] * costs[key] for key in weights)
            assert rew[a] == pytest.approx(want, rel=1e-12, abs=1e-14)


def test_reward_weights_are_validated():
    assert _reward.reward_weights(None) == _reward.DEFAULT_REWARD_WEIGHTS
    merged = _reward.reward_weights({"estimation": 2})
    assert merged["estimation"] == 2.0 and merged["lattice"] == 1.0
    with pytest.raises(ValueError, match="'latice'"):
        flock_v0.parallel_env(reward_weights={"latice": 1.0})
    with pytest.raises(ValueError, match="'tracking'.*a number"):
        flock_v0.parallel_env(reward_weights={"tracking": "1"})
    with pytest.raises(ValueError, match="finite"):
        flock_v0.parallel_env(reward_weights={"obstacle": math.inf})
    with pytest.raises(ValueError, match="a number"):
        flock_v0.parallel_env(reward_weights={"collision": True})


def test_bad_arguments_and_actions_are_refused():
    with pytest.raises(ValueError, match="render_mode"):
        flock_v0.parallel_env(render_mode="human")
    with pytest.raises(ValueError, match="arena"):
        flock_v0.parallel_env(arena=(1.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="max_cycles"):
        flock_v0.parallel_env(max_cycles=0)
    with pytest.raises(ValueError, match="robot"):
        flock_v0.SingleRobotEnv(robot="robot_7")
    env = flock_v0.parallel_env(overrides=SHORT)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="unknown agent 'robot_9'"):
        env.step({"robot_9": np.zeros(2)})
    with pytest.raises(ValueError, match="finite"):
        env.step({"robot_1": np.array([np.nan, 0.0])})
    with pytest.raises(ValueError, match="two finite numbers"):
        env.step({"robot_1": np.zeros(3)})


def test_expert_action_lies_in_the_action_space_over_the_paper_run():
    """The default bound (twice the navigation bound, 3.5 m/s) holds the law's commands."""
    ref = simulate(load_scenario("paper"), seed=0, metrics=False)
    bound = flock_v0.parallel_env().action_bound
    assert bound == 3.5 and np.abs(ref.command).max() < bound


def test_render_rgb_array_draws_the_run_so_far():
    env = flock_v0.parallel_env(overrides=SHORT, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(60):
        env.step({})
    frame = env.render()
    for img in (first, frame):
        assert isinstance(img, np.ndarray) and img.dtype == np.uint8
        assert img.ndim == 3 and img.shape[2] == 3 and img.shape[:2] == (360, 640)
        assert img.std() > 0
    assert not np.array_equal(first, frame)
    assert flock_v0.parallel_env().render() is None  # no render_mode: a warning, no image


def test_state_and_max_cycles_attribute():
    env = flock_v0.parallel_env(overrides=SHORT)
    env.reset(seed=0)
    s = env.state()
    assert env.state_space.contains(s) and s.shape == (6 * 6 + 2,)
    env.max_cycles = 3
    for k in range(3):
        _, _, _, trunc, _ = env.step({})
        assert all(trunc.values()) == (k == 2)
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
