"""Regression tests of the paper's experiment (§5) against the acceptance criteria of the README.

Full-length runs (950 s of simulated time each): the `paper` scenario with AVT and with raw
ranges on the same seeds, and `paper-table1` (Table 1 taken literally).
"""

from __future__ import annotations

import functools

import pytest

import avtflock

SEEDS = (0, 1, 2, 3, 4)


@functools.cache
def metrics(name: str, estimator: str, seed: int) -> dict:
    sc = avtflock.load_scenario(name, {"estimator.kind": estimator})
    return avtflock.simulate(sc, seed=seed).metrics


@pytest.mark.parametrize("seed", SEEDS)
def test_flock_forms_holds_and_reaches_goal(seed):
    m = metrics("paper", "avt", seed)
    d = avtflock.load_scenario("paper").flocking.d
    assert m["min_interrobot_distance_m"] >= 0.5 * d  # no collision after settling
    assert m["min_obstacle_clearance_m"] > 0.0  # nobody inside the obstacle
    assert m["final_goal_error_m"] <= 0.2  # barycentre at (−4, 4)
    assert m["lattice_deviation"] <= 0.1  # quasi α-lattice: mean spacing error ≤ 10 % of d
    # r-disk connectivity: the PI integral can hold a link just beyond r = 0.6 m for a while
    # (README); the flock must still be connected most of the time.
    assert m["connected_fraction"] >= 0.5


@pytest.mark.parametrize("seed", SEEDS)
def test_avt_beats_raw_ranges(seed):
    avt = metrics("paper", "avt", seed)["position_rmse_m"]
    raw = metrics("paper", "raw", seed)["position_rmse_m"]
    assert set(avt) == set(raw) == {"3", "6"}  # the two GPS-denied robots of §5
    for robot in avt:
        assert avt[robot] <= 0.6 * raw[robot], (robot, avt[robot], raw[robot])


def test_table1_literal_collapses():
    """With σ-gradient repulsion (Table 1 as printed) robots end up on top of each other."""
    m = metrics("paper-table1", "avt", 0)
    d = avtflock.load_scenario("paper-table1").flocking.d
    assert m["min_interrobot_distance_m"] < 0.1 * d
