"""avtflock.Simulation: the step-by-step run equals simulate() bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from avtflock.io.config import load_scenario
from avtflock.sim.engine import Simulation, simulate

SERIES = ("t", "q_true", "theta", "q_belief", "gps", "mode", "range_measured",
          "range_filtered", "command", "inputs", "q_ref")  # fmt: skip


def _short(name: str = "paper", **extra):
    return load_scenario(name, {"simulation.duration": 30.0, "simulation.settle_time": 10.0,
                                "sensors.gps.lost_at": {"3": 12.0}, **extra})  # fmt: skip


def _equal(a, b) -> None:
    for name in SERIES:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for key, value in a.metrics.items():
        if key != "wall_time_s":
            assert b.metrics[key] == value or (
                value != value and b.metrics[key] != b.metrics[key]
            ), key


@pytest.mark.parametrize("slices", [(1, 7, 250, 3, 10_000), (1499, 1, 1, 1)])
def test_stepping_in_slices_equals_simulate(slices):
    scenario = _short()
    ref = simulate(scenario, seed=3)
    sim = Simulation(scenario, seed=3)
    ran = [sim.step(n) for n in slices]
    while not sim.done:
        ran.append(sim.step(100))
    assert sum(ran) == scenario.n_steps
    _equal(ref, sim.result())


def test_cells_and_safety_stepping_equals_simulate():
    extra = {"robots.count": 80, "sensors.gps.never": [], "sensors.gps.lost_at": {},
             "sensors.gps.denied_fraction": 0.2, "robots.initial.kind": "lattice"}  # fmt: skip
    scenario = _short("paper-safe", **extra)
    ref = simulate(scenario, seed=1, metrics=False)
    sim = Simulation(scenario, seed=1, metrics=False)
    for n in (5, 13, 700):
        sim.step(n)
    sim.run()
    np.testing.assert_array_equal(sim.result().q_true, ref.q_true)
    np.testing.assert_array_equal(sim.result().safety_status, ref.safety_status)
    assert ref.metrics["neighbours"] == "cells"


def test_channel_rows_only_for_gps_denied_robots_and_grown_by_set_gps():
    """Large swarms keep range channels only for the robots that lose GPS at some step; a
    robot whose GPS set_gps takes away mid-run gets its row then, with the same results as
    if it had had one from the start."""
    from avtflock.sim._state import with_channel_row

    extra = {"robots.count": 80, "sensors.gps.never": [], "sensors.gps.lost_at": {"7": 3.0},
             "sensors.gps.denied_fraction": 0.1, "robots.initial.kind": "lattice"}  # fmt: skip
    scenario = _short(**extra)
    lazy = Simulation(scenario, seed=2, metrics=False, neighbours="cells")
    st = lazy._state
    rows = np.flatnonzero(st.chan_row >= 0)
    assert 0 < rows.size < 80 and 6 in rows  # robot 7 (0-based 6) loses GPS at 3 s
    assert st.chan_value.shape[0] == rows.size
    np.testing.assert_array_equal(st.chan_row[rows], np.arange(rows.size))
    robot = int(np.flatnonzero(st.chan_row < 0)[0])  # has GPS throughout
    eager = Simulation(scenario, seed=2, metrics=False, neighbours="cells")
    for i in np.flatnonzero(eager._state.chan_row < 0):
        eager._state = with_channel_row(eager._state, int(i))
    assert eager._state.chan_value.shape[0] == 80
    for sim in (lazy, eager):
        sim.step(200)
        sim.set_gps(robot, False)
        sim.run()
    assert lazy._state.chan_value.shape[0] == rows.size + 1
    assert not lazy.result().gps[-1, robot]
    np.testing.assert_array_equal(lazy.result().q_belief, eager.result().q_belief)
    np.testing.assert_array_equal(lazy.result().q_true, eager.result().q_true)


def test_state_between_steps_and_reset():
    scenario = _short()
    sim = Simulation(scenario, seed=0)
    every = scenario.record_every
    assert sim.steps_done == 0 and sim.n_recorded == 0 and not sim.done
    start = sim.pose.copy()
    assert sim.step(3 * every) == 3 * every
    assert sim.n_recorded == 3 and sim.time == pytest.approx(3 * every * scenario.simulation.dt)
    series = sim.series()
    heading = np.column_stack([np.cos(start[:, 2]), np.sin(start[:, 2])])
    np.testing.assert_array_equal(
        series["q_true"][0], start[:, :2] + scenario.robots.offset * heading
    )
    with pytest.raises(ValueError, match="read-only"):
        sim.pose[0, 0] = 1.0
    with pytest.raises(RuntimeError, match="not finished"):
        sim.result()
    moved = sim.pose.copy()
    sim.reset()
    np.testing.assert_array_equal(sim.pose, start)
    sim.step(3 * every)
    np.testing.assert_array_equal(sim.pose, moved)
    result = sim.run()
    assert sim.done and sim.step(5) == 0 and sim.result() is result
    assert sim.n_recorded == result.t.size


def test_bad_step_count():
    sim = Simulation(_short(), seed=0)
    with pytest.raises(ValueError, match="n must be"):
        sim.step(-1)


def test_sense_then_act_equals_simulate_and_exposes_the_step():
    scenario = _short(**{"estimator.kind": "ekf"})
    ref = simulate(scenario, seed=2)
    sim = Simulation(scenario, seed=2)
    every = scenario.record_every
    for k in range(40):
        sim.sense()
        sim.sense()  # twice: harmless
        if k % every == 0:  # what the step records is what sense() showed
            row = k // every
            np.testing.assert_array_equal(sim.belief, ref.q_belief[row])
            np.testing.assert_array_equal(sim.gps, ref.gps[row])
        assert sim.covariance.shape == (6, 2, 2)
        ranges = sim.ranges()
        assert all(p != i for i, rs in enumerate(ranges) for p, _ in rs)
        expert = sim.command.copy()
        # the law's own command given back as an override: the same step, bit for bit
        sim.act(expert, sense_next=(k % 2 == 0))
    sim.run()
    _equal(ref, sim.result())


def test_act_overrides_commands_of_chosen_robots():
    scenario = _short()
    sim = Simulation(scenario, seed=0)
    sim.sense()
    law = sim.command.copy()
    sim.act([[0.05, -0.02]], robots=[4])
    assert sim.steps_done == 1
    sim.step(scenario.record_every)  # the next sample shows the commanded velocity of robot 5
    got = sim.series()["command"][1]
    np.testing.assert_array_equal(sim.series()["command"][0, 4], [0.05, -0.02])
    np.testing.assert_array_equal(sim.series()["command"][0, :4], law[:4])
    assert got.shape == (6, 2)
    with pytest.raises(ValueError, match="robots"):
        sim.act([[0.0, 0.0]], robots=[6])
    with pytest.raises(ValueError, match="finite"):
        sim.act([[np.nan, 0.0]], robots=[0])


def test_set_gps_cuts_and_restores_a_robot():
    scenario = _short()
    sim = Simulation(scenario, seed=0)
    sim.step(10)
    sim.set_gps(0, False)
    sim.sense()
    assert not sim.gps[0] and sim.gps[1]
    sim.act()
    sim.set_gps(0, True)
    sim.set_gps(5, True)  # robot 6 never had GPS
    sim.sense()
    assert sim.gps[0] and sim.gps[5]
    # the scenario's own schedule is untouched
    fresh = Simulation(scenario, seed=0)
    fresh.sense()
    assert fresh.gps[0] and not fresh.gps[5]
    with pytest.raises(RuntimeError, match="sense"):
        _ = Simulation(scenario, seed=0).belief


def test_heading_and_mode_after_sense():
    scenario = _short()
    ref = simulate(scenario, seed=0)
    sim = Simulation(scenario, seed=0)
    sim.sense()
    np.testing.assert_array_equal(sim.heading, ref.theta[0])
    np.testing.assert_array_equal(sim.mode, ref.mode[0])


def test_a_large_swarm_keeps_under_1000_bytes_of_state_per_robot():
    """Issue 12's memory bound (< 2 kB per robot plus the recorded series): the per-run state
    and the step's scratch arrays of a 2 000-robot swarm (10 % without GPS, 5 % losing it)."""
    scenario = load_scenario("swarm", {"robots.count": 2000, "simulation.duration": 1.0})
    sim = Simulation(scenario, seed=0, metrics=False)
    state = sum(a.nbytes for a in sim._state)
    # the neighbour lists' buffers are a capacity (np.empty, 64 entries per robot: only the
    # pages the lists fill become resident), the rest is written every step
    capacity = sim._scratch.nbr_idx.nbytes
    scratch = sum(a.nbytes for a in sim._scratch) - capacity
    assert state / 2000 < 500 and scratch / 2000 < 500, (state / 2000, scratch / 2000)
    assert sim._scratch.nbr_idx.size <= 64 * 2000
    assert sim._state.chan_value.shape[0] < 0.25 * 2000  # channels only for the GPS-denied
