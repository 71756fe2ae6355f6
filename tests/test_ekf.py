"""The range-only EKF (ekf.py): hand-computed predict / update, and a static robot with good
geometry reaching the Cramér–Rao bound of the readings it has accumulated."""

from __future__ import annotations

import numpy as np
import pytest

from avtflock.estimation.bounds import range_crlb_rmse
from avtflock.estimation.ekf import ekf_predict_covariance, ekf_range_update, isotropic_covariance


def test_single_update_hand_computed():
    """Robot believed at (0, 0), P = 0.01 I; anchor (1, 0); reading 0.9; R = 0.01.

    h = 1, H = (−1, 0), S = 0.01 + 0.01 = 0.02, K = P Hᵀ / S = (−0.5, 0), innovation −0.1:
    mean → (0.05, 0) (towards the anchor), P_xx → 0.01 − 0.5 · 0.02 · 0.5 = 0.005, P_yy kept.
    """
    mean, cov = ekf_range_update(
        np.zeros((1, 2)),
        isotropic_covariance(0.1, 1),
        np.array([[1.0, 0.0]]),
        np.zeros((1, 3)),
        np.array([0.9]),
        0.01,
        np.array([True]),
    )
    np.testing.assert_allclose(mean, [[0.05, 0.0]], atol=1e-15)
    np.testing.assert_allclose(cov, [[0.005, 0.0, 0.01]], atol=1e-15)


def test_anchor_covariance_inflates_the_innovation_variance():
    """A cooperative anchor with variance 0.01 along the line of sight: S = 0.03, K = −1/3."""
    args = (np.zeros((1, 2)), isotropic_covariance(0.1, 1), np.array([[1.0, 0.0]]))
    mean, cov = ekf_range_update(
        *args, np.array([[0.01, 0.0, 5.0]]), np.array([0.9]), 0.01, np.array([True])
    )
    np.testing.assert_allclose(mean, [[0.1 / 3, 0.0]], atol=1e-15)  # P_a,yy is across: no effect
    np.testing.assert_allclose(cov, [[0.01 - 0.01**2 / 0.03, 0.0, 0.01]], atol=1e-15)


def test_inactive_rows_and_zero_distance_are_left_alone():
    mean0 = np.array([[0.0, 0.0], [1.0, 0.0]])
    cov0 = isotropic_covariance(0.1, 2)
    mean, cov = ekf_range_update(
        mean0, cov0, np.array([[1.0, 0.0], [1.0, 0.0]]), np.zeros((2, 3)),
        np.array([0.5, 0.5]), 0.01, np.array([False, True]),
    )  # fmt: skip
    np.testing.assert_array_equal(mean, mean0)
    np.testing.assert_array_equal(cov, cov0)


@pytest.mark.parametrize("theta", [0.3, 2.0, -2.5])
def test_predict_covariance_equals_g_sigma_gt(theta):
    """P gain = Δt² G(θ) diag(σ_v², σ_ω²) G(θ)ᵀ + q_c Δt I with the explicit matrix product,
    σ_v ≠ l·σ_ω so the cross term is not zero."""
    dt, l_off, sv, sw, qc = 0.05, 0.2, 0.03, 0.4, 1e-4
    g = np.array([[np.cos(theta), -l_off * np.sin(theta)], [np.sin(theta), l_off * np.cos(theta)]])
    want = dt**2 * g @ np.diag([sv**2, sw**2]) @ g.T + qc * dt * np.eye(2)
    got = ekf_predict_covariance(np.zeros((1, 3)), np.array([theta]), dt, l_off, sv, sw, qc)
    np.testing.assert_allclose(got[0], [want[0, 0], want[0, 1], want[1, 1]], rtol=1e-12)
    assert abs(want[0, 1]) > 1e-7


def test_predict_covariance_hand_computed():
    """dt = 0.1, l = 0.1, σ_v = 0.1, σ_ω = 1, q_c = 0: G Σ Gᵀ dt² = diag(1e-4, 1e-4) at θ = 0;
    at θ = π/4 with σ_ω = 0 every entry is dt²·σ_v²/2 = 5e-5; q_c = 0.02 alone adds q_c·Δt I."""
    zero = np.zeros((1, 3))
    np.testing.assert_allclose(
        ekf_predict_covariance(zero, np.array([0.0]), 0.1, 0.1, 0.1, 1.0, 0.0),
        [[1e-4, 0.0, 1e-4]], atol=1e-18,
    )  # fmt: skip
    np.testing.assert_allclose(
        ekf_predict_covariance(zero, np.array([np.pi / 4]), 0.1, 0.1, 0.1, 0.0, 0.0),
        [[5e-5, 5e-5, 5e-5]], atol=1e-18,
    )  # fmt: skip
    np.testing.assert_allclose(
        ekf_predict_covariance(zero, np.array([1.0]), 0.5, 0.1, 0.0, 0.0, 0.02),
        [[0.01, 0.0, 0.01]], atol=1e-18,
    )  # fmt: skip


@pytest.mark.parametrize("n_updates", [1, 20, 250])
def test_static_robot_reaches_the_crlb_of_its_readings(n_updates):
    """A static robot ranging 4 well-spread anchors every step, no process or odometry noise.

    The bound for an estimator that has seen K readings of each anchor, with a Gaussian prior
    N(truth, P₀), is the Bayesian CRLB √trace((P₀⁻¹ + K·J)⁻¹), J = Σ u uᵀ / σ² the Fisher
    information of one snapshot (bounds.range_crlb_rmse is the K = 1, no-prior case). After
    settling, the EKF's RMSE over 2000 independent runs is within 1.5× of it (and, being a
    bound, not meaningfully below it).
    """
    sigma, p0_std, trials = 0.05, 0.1, 2000
    truth = np.array([0.3, -0.2])
    anchors = np.array([[2.0, 0.5], [-1.5, 1.8], [-1.0, -2.2], [1.7, -1.9]])
    rng = np.random.default_rng(11)
    mean = truth + p0_std * rng.standard_normal((trials, 2))
    cov = isotropic_covariance(p0_std, trials)
    on = np.ones(trials, dtype=bool)
    for _ in range(n_updates):
        for a in anchors:  # sequential updates, one anchor at a time
            dist = np.linalg.norm(truth - a)
            z = dist + sigma * rng.standard_normal(trials)
            mean, cov = ekf_range_update(
                mean, cov, np.broadcast_to(a, (trials, 2)), np.zeros((trials, 3)), z,
                sigma**2, on,
            )  # fmt: skip
    rmse = np.sqrt(np.mean(np.sum((mean - truth) ** 2, axis=1)))
    u = (truth - anchors) / np.linalg.norm(truth - anchors, axis=1)[:, None]
    fisher = (u.T @ u) / sigma**2  # one snapshot
    snapshot = range_crlb_rmse(anchors, truth, np.ones(4, dtype=bool), sigma)
    assert np.sqrt(np.trace(np.linalg.inv(fisher))) == pytest.approx(snapshot, rel=1e-12)
    bound = np.sqrt(np.trace(np.linalg.inv(n_updates * fisher + np.eye(2) / p0_std**2)))
    assert 0.9 * bound < rmse < 1.5 * bound
    # and the filter's own covariance agrees with its error (consistency)
    assert np.sqrt(np.mean(cov[:, 0] + cov[:, 2])) == pytest.approx(bound, rel=0.2)
