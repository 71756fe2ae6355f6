"""The safety filter inside the simulation (model/safety.py wired into sim/_loop.py): off by
default (the golden runs hold that bit for bit), the bound held in true positions where the
flocking law alone breaks it, its metrics, `paper-safe`, dense and cell-list loops agreeing,
and its keys validated."""

from __future__ import annotations

import numpy as np
import pytest

from avtflock import load_scenario, simulate
from avtflock.errors import InputError


def _run(name: str, seed: int = 0, **sets):
    return simulate(load_scenario(name, sets), seed=seed)


def test_off_by_default_reports_no_safety_metrics() -> None:
    m = _run("paper", **{"simulation.duration": 150.0}).metrics
    assert m["safety_active_fraction"] is None and m["safety_infeasible_count"] is None
    assert m["min_interrobot_distance_run_m"] <= m["min_interrobot_distance_m"]


def test_table1_collides_without_and_holds_the_bound_with_the_filter() -> None:
    """paper-table1 (Table 1 as printed) collides in every seed (README); with the filter and
    a 2 cm margin for the estimates' errors the closest two robots come, in true positions,
    stays above min_distance = 0.5 d. Without a margin the filter holds the bound on the
    beliefs, and the true distance falls below it by about the estimates' error (measured
    0.197 m against 0.205 m, seed 0)."""
    sc = load_scenario("paper-table1")
    bound = 0.5 * sc.flocking.d
    off = _run("paper-table1").metrics
    bare = _run("paper-table1", **{"safety.enabled": True}).metrics
    on = _run("paper-table1", **{"safety.enabled": True, "safety.margin": 0.02}).metrics
    assert off["min_interrobot_distance_run_m"] < 0.5 * bound
    assert 0.9 * bound < bare["min_interrobot_distance_run_m"]
    assert on["min_interrobot_distance_run_m"] >= bound
    assert 0.0 < on["safety_active_fraction"] <= 1.0
    assert on["safety_infeasible_count"] >= 0


def test_paper_safe_keeps_distance_and_clearance() -> None:
    sc = load_scenario("paper-safe")
    assert sc.safety.enabled and sc.safety.margin == 0.02
    assert sc.safety.min_distance == pytest.approx(0.5 * sc.flocking.d)
    r = simulate(sc, seed=1)
    m = r.metrics
    assert m["min_interrobot_distance_run_m"] >= sc.safety.min_distance * (1 - 1e-3)
    assert m["min_obstacle_clearance_m"] >= 0.0
    assert m["final_goal_error_m"] < 0.5
    assert r.safety_status is not None and r.safety_status.shape == r.gps.shape
    assert set(np.unique(r.safety_status)) <= {0, 1, 2, 3}  # 3: the input box only


def test_dense_and_cell_loops_filter_alike() -> None:
    """The serial dense loop and the threaded cell-list loop (one scratch row per thread
    block) give the same filtered run."""
    sc = load_scenario("paper-table1", {"safety.enabled": True, "simulation.duration": 100.0})
    a = simulate(sc, seed=0, neighbours="dense")
    b = simulate(sc, seed=0, neighbours="cells")
    np.testing.assert_allclose(a.q_true, b.q_true, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(a.safety_status, b.safety_status)
    # the counters behind safety_active_fraction (lost in the threaded loop until fixed)
    np.testing.assert_array_equal(a.safety_counts, b.safety_counts)
    assert a.safety_counts[0] > 0


@pytest.mark.parametrize(
    ("key", "value"),
    [("safety.gamma", 0.0), ("safety.min_distance", -1.0), ("safety.margin", "wide"),
     ("safety.confidence", 0.0), ("safety.obstacle_margin", -0.1)],
)  # fmt: skip
def test_bad_safety_keys_name_the_key(key: str, value: object) -> None:
    with pytest.raises(InputError, match=key.replace(".", r"\.")):
        load_scenario("paper", {key: value})
