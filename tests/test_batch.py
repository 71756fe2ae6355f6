"""BatchSimulation (issue 14 part 4): B copies stepped in one compiled call, each equal to its
own single run bit for bit — whole runs, cut anywhere, with commands from outside, on cell
lists, whatever the thread count; bad input is one clear error."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import avtflock
from avtflock import BatchSimulation


def _same(a, b) -> None:
    sa, sb = a.series(), b.series()
    assert sa.keys() == sb.keys()
    for key in sa:
        np.testing.assert_array_equal(sa[key], sb[key], err_msg=key)


@pytest.mark.parametrize("kind", ["avt", "ekf"])
def test_every_copy_equals_its_own_run(kind):
    sc = avtflock.load_scenario(
        "paper",
        {"simulation.duration": 30.0, "estimator.kind": kind, "sensors.gps.lost_at": {"3": 10.0}},
    )
    seeds = [3, 0, 3]  # duplicates allowed: two copies of one run
    batch = BatchSimulation(sc, seeds)
    assert len(batch) == 3 and not batch.done
    assert batch.step(700) == 700 and batch.steps_done == 700
    results = batch.run()
    assert batch.done and batch.step() == 0
    for seed, r in zip(seeds, results, strict=True):
        one = avtflock.simulate(sc, seed=seed)
        _same(r, one)
        assert r.seed == seed
        assert r.metrics["final_goal_error_m"] == one.metrics["final_goal_error_m"]


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="one core")
def test_cells_and_thread_count_do_not_change_a_bit():
    sc = avtflock.load_scenario("swarm", {"robots.count": 120, "simulation.duration": 3.0})
    one = BatchSimulation(sc, [1, 2], threads=1, metrics=False).run()
    two = BatchSimulation(sc, [1, 2], threads=2, metrics=False).run()
    for a, b, seed in zip(one, two, (1, 2), strict=True):
        _same(a, b)
        _same(a, avtflock.simulate(sc, seed=seed, metrics=False))
        assert a.metrics["neighbours"] == "cells"


def test_commands_from_outside_equal_a_single_simulation_given_them():
    """sense() / act(commands) of the batch = Simulation.sense() / act(command) per copy."""
    sc = avtflock.load_scenario("paper", {"simulation.duration": 2.0})
    batch = BatchSimulation(sc, [5, 6], metrics=False)
    singles = [avtflock.Simulation(sc, seed=s, metrics=False) for s in (5, 6)]
    rng = np.random.default_rng(0)
    batch.sense()
    for s in singles:
        s.sense()
    while batch.steps_done < sc.n_steps:
        u = rng.normal(0.0, 0.05, (2, sc.robots.count, 2))
        for b, s in enumerate(singles):
            np.testing.assert_array_equal(batch.simulations[b].belief, s.belief)
            s.act(u[b], sense_next=True)
        batch.act(u, sense_next=True)
    batch.step()  # the last sample
    for s in singles:
        s.step()
    for a, s in zip(batch.results(), singles, strict=True):
        _same(a, s.result())


def test_bad_input_is_one_clear_error():
    sc = avtflock.load_scenario("paper", {"simulation.duration": 1.0})
    with pytest.raises(ValueError, match="seeds: at least one"):
        BatchSimulation(sc, [])
    batch = BatchSimulation(sc, [0, 1], metrics=False)
    with pytest.raises(ValueError, match=r"commands: shape \(2, 6, 2\) expected"):
        batch.act(np.zeros((6, 2)))
    bad = np.zeros((2, 6, 2))
    bad[1, 3, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        batch.act(bad)
    with pytest.raises(ValueError, match="n must be >= 0"):
        batch.step(-1)
    with pytest.raises(RuntimeError, match="not finished"):
        batch.results()
