"""The `swarm` scenario at its default size stays connected and collision-free (issue 3)."""

from __future__ import annotations

import numpy as np
import pytest

import avtflock

pytest.importorskip("numba")


@pytest.fixture(scope="module")
def swarm_run():
    sc = avtflock.load_scenario("swarm", {"simulation.duration": 100.0})
    return sc, avtflock.simulate(sc, seed=0)


def test_default_swarm_holds(swarm_run):
    sc, r = swarm_run
    m = r.metrics
    assert sc.robots.count == 1000 and m["neighbours"] == "cells"
    assert m["connected_fraction"] == 1.0
    assert m["min_interrobot_distance_m"] >= 0.5 * sc.flocking.d
    assert m["min_obstacle_clearance_m"] > 0.0
    assert m["lattice_deviation"] < 0.05


def test_swarm_gps_events_and_estimation(swarm_run):
    sc, r = swarm_run
    from avtflock.sim.engine import resolve_gps_schedule

    never = ~r.gps.any(axis=0)
    assert never.sum() == 100  # 10 % of 1000 never have GPS
    sched = resolve_gps_schedule(sc, np.random.default_rng(0))
    losing = np.isfinite(sched.available_until)
    assert losing.sum() == round(0.05 * 900)  # 5 % of the others lose it, in loss_window
    lo, hi = sc.sensors.gps.loss_window
    assert ((sched.available_until[losing] >= lo) & (sched.available_until[losing] <= hi)).all()
    lost = r.gps[0] & ~r.gps[-1]
    assert 0 < lost.sum() <= losing.sum()  # those whose loss time falls before the end
    # every GPS-denied robot estimates its position to within a few range-noise sigmas
    assert r.metrics["position_rmse_all_m"] < 3 * sc.sensors.range.noise_std
    assert r.metrics["dead_reckoning_fraction"] < 0.05


def test_random_gps_events_follow_the_seed():
    sc = avtflock.load_scenario("swarm", {"simulation.duration": 1.0, "robots.count": 200})
    a = avtflock.simulate(sc, seed=3)
    b = avtflock.simulate(sc, seed=3)
    c = avtflock.simulate(sc, seed=4)
    np.testing.assert_array_equal(a.gps, b.gps)
    assert not np.array_equal(a.gps, c.gps)
