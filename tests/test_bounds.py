"""Cramér–Rao bound of snapshot range-only localisation: hand values and properties."""

from __future__ import annotations

import math

import numpy as np
import pytest

import avtflock
from avtflock.estimation.bounds import range_crlb_rmse


def test_symmetric_three_anchors_hand_value():
    # Anchors at 120° around the robot: Σ u uᵀ = (3/2) I, so J = 3/(2σ²) I and
    # trace(J⁻¹) = 2 · 2σ²/3, i.e. RMSE ≥ σ·√(4/3) ≈ 1.1547 σ, whatever the radius.
    ang = np.deg2rad([90.0, 210.0, 330.0])
    for radius in (0.5, 3.0):
        anchors = radius * np.column_stack([np.cos(ang), np.sin(ang)])
        bound = range_crlb_rmse(anchors, [0.0, 0.0], [True, True, True], 0.05)
        assert bound == pytest.approx(0.05 * math.sqrt(4.0 / 3.0), rel=1e-12)


def test_two_orthogonal_anchors_and_degenerate_cases():
    # u = (1, 0) and (0, 1): J = I/σ², trace(J⁻¹) = 2σ²
    b = range_crlb_rmse([[-1.0, 0.0], [0.0, -2.0]], [0.0, 0.0], [True, True], 0.1)
    assert b == pytest.approx(0.1 * math.sqrt(2.0))
    # one anchor, or anchors on one line through the robot: position not determined
    assert range_crlb_rmse([[1.0, 0.0]], [0.0, 0.0], [True], 0.1) == np.inf
    line = range_crlb_rmse([[1.0, 0.0], [-2.0, 0.0], [3.0, 0.0]], [0.0, 0.0], [True] * 3, 0.1)
    assert line == np.inf
    # invalid anchors are ignored
    b2 = range_crlb_rmse(
        [[-1.0, 0.0], [0.0, -2.0], [5.0, 5.0]], [0.0, 0.0], [True, True, False], 0.1
    )
    assert b2 == pytest.approx(b)
    with pytest.raises(ValueError, match="sigma"):
        range_crlb_rmse([[1.0, 0.0]], [0.0, 0.0], [True], 0.0)


def test_more_anchors_lower_bound_and_scales_with_sigma():
    rng = np.random.default_rng(0)
    anchors = rng.uniform(-3, 3, size=(8, 2))
    few = range_crlb_rmse(anchors, [0.1, 0.2], [True] * 3 + [False] * 5, 0.05)
    many = range_crlb_rmse(anchors, [0.1, 0.2], [True] * 8, 0.05)
    assert many < few
    assert range_crlb_rmse(anchors, [0.1, 0.2], [True] * 8, 0.1) == pytest.approx(2 * many)


def test_raw_pipeline_does_not_beat_the_bound_on_the_paper_run():
    sc = avtflock.load_scenario("paper", {"estimator.kind": "raw", "simulation.duration": 200.0})
    m = avtflock.simulate(sc, seed=0).metrics
    for robot, bound in m["crlb_rmse_m"].items():
        assert bound > 0
        assert m["position_rmse_m"][robot] >= 0.9 * bound  # LS is near-efficient, never far below


# --- posterior (Bayesian) CRLB ------------------------------------------------------------


def test_posterior_bound_of_a_static_robot_is_the_bayesian_bound_of_k_snapshots():
    """No motion noise: after k samples of J each, P = (P₀⁻¹ + k J)⁻¹ (matrix algebra)."""
    from avtflock.estimation.bounds import posterior_crlb_rmse, range_fisher_information

    anchors = np.array([[2.0, 0.5], [-1.5, 1.8], [-1.0, -2.2]])
    truth = np.array([0.3, -0.2])
    info = range_fisher_information(anchors, truth, np.ones(3, bool), 0.05)
    t_n = 50
    bound = posterior_crlb_rmse(
        np.broadcast_to(info, (t_n, 1, 3)), np.zeros((t_n, 1, 3)), np.zeros((t_n, 1), bool),
        np.array([[0.01, 0.0, 0.01]]),
    )  # fmt: skip
    j = np.array([[info[0], info[1]], [info[1], info[2]]])
    for k in (1, 10, 50):
        want = np.sqrt(np.trace(np.linalg.inv(np.eye(2) / 0.01 + k * j)))
        assert bound[k - 1, 0] == pytest.approx(want, rel=1e-12)
    # one snapshot, no prior knowledge (huge P₀): the snapshot bound
    flat = posterior_crlb_rmse(info[None, None], np.zeros((1, 1, 3)), np.zeros((1, 1), bool),
                               np.array([[1e12, 0.0, 1e12]]))  # fmt: skip
    assert flat[0, 0] == pytest.approx(float(range_crlb_rmse(anchors, truth, [1, 1, 1], 0.05)))


def test_posterior_bound_steady_state_hand_computed():
    """J = j I, Q = q I per sample: the steady state p per axis solves p = (p + q)/(1 + (p + q) j),
    i.e. j p² + q j p − q = 0; the bound is √(2p). A GPS fix resets it to its covariance."""
    from avtflock.estimation.bounds import posterior_crlb_rmse

    j, q, t_n = 400.0, 1e-6, 3000
    info = np.broadcast_to([j, 0.0, j], (t_n, 1, 3))
    proc = np.broadcast_to([q, 0.0, q], (t_n, 1, 3))
    reset = np.zeros((t_n, 1), bool)
    reset[2000] = True
    bound = posterior_crlb_rmse(info, proc, reset, np.zeros((1, 3)))
    p = (-q * j + math.sqrt((q * j) ** 2 + 4 * q * j)) / (2 * j)
    assert bound[1999, 0] == pytest.approx(math.sqrt(2 * p), rel=1e-9)
    assert bound[0, 0] == pytest.approx(math.sqrt(2 * q / (1 + q * j)), rel=1e-12)  # from P = 0
    assert bound[2000, 0] == 0.0


def test_every_estimator_is_above_the_posterior_bound_and_the_ekf_is_close_to_it(
    paper_metrics,
):
    """The posterior CRLB bounds every estimator (it uses all readings and the odometry);
    the EKF, which uses exactly that information, is within 1.5× of it (paper, seed 0)."""
    from avtflock.sim.scenario import ESTIMATOR_KINDS

    for kind in ESTIMATOR_KINDS:
        if kind == "cooperative":  # also ranges to GPS-denied robots: more information
            continue
        m = paper_metrics(kind)
        for robot, rmse in m["position_rmse_m"].items():
            bound = m["posterior_crlb_rmse_m"][robot]
            assert rmse > 0.95 * bound, (kind, robot)
            assert bound < m["crlb_rmse_m"][robot]  # more information, lower bound
            if kind == "ekf":
                assert rmse < 1.5 * bound, (kind, robot)


def test_range_crlb_row_is_range_crlb_rmse() -> None:
    """The compiled row form (the safety filter's σ for range-level estimators) equals the
    NumPy bound, degenerate cases (one anchor, collinear, at an anchor) included."""
    from avtflock.estimation.bounds import range_crlb_row

    rng = np.random.default_rng(3)
    for m in range(0, 7):
        for _ in range(20):
            pts = rng.uniform(-5, 5, (m, 2))
            if m == 3 and _ < 3:
                pts[:, 1] = 0.0  # on one line with the robot below: still determined
            x, y = rng.uniform(-5, 5, 2)
            want = range_crlb_rmse(pts, np.array([x, y]), np.ones(m, bool), 0.1)
            got = range_crlb_row(pts, np.arange(m), m, float(x), float(y), 0.1)
            assert got == pytest.approx(float(want), rel=1e-12) or (got == want == np.inf)
    line = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert range_crlb_row(line, np.arange(3), 3, 5.0, 0.0, 0.1) == np.inf
