"""The range-only EKF (ekf.py): the compiled row kernels against a textbook EKF written here
with 2×2 NumPy matrices, hand-computed predict / update, the covariance staying symmetric
positive definite, and a static robot with good geometry reaching the Cramér–Rao bound of the
readings it has accumulated."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from avtflock.estimation.bounds import range_crlb_rmse
from avtflock.estimation.ekf import (
    MIN_ANCHOR_DISTANCE,
    EKFRecord,
    ekf_predict_covariance,
    ekf_predict_row,
    ekf_range_update,
    isotropic_covariance,
)

NO_ANCHOR_COV = np.zeros((1, 3))


def _matrix(row: np.ndarray) -> np.ndarray:
    """[P_xx, P_xy, P_yy] as the symmetric 2×2 matrix."""
    return np.array([[row[0], row[1]], [row[1], row[2]]])


def _textbook_update(q, p, anchor, p_anchor, z, r):
    """One EKF range update with explicit matrices (Thrun et al. 2005, Table 3.3; the anchor's
    covariance enters S through the same Jacobian): returns the new mean (2,) and P (2, 2)."""
    diff = q - anchor
    h = np.linalg.norm(diff)
    jac = (diff / h)[None, :]  # H, 1×2
    s = jac @ p @ jac.T + r + jac @ p_anchor @ jac.T  # 1×1
    k = p @ jac.T @ np.linalg.inv(s)  # 2×1
    return q + (k * (z - h)).ravel(), (np.eye(2) - k @ jac) @ p


def _textbook_predict(p, theta, dt, offset, v_std, omega_std, qc):
    g = np.array(
        [[math.cos(theta), -offset * math.sin(theta)], [math.sin(theta), offset * math.cos(theta)]]
    )
    return p + dt**2 * g @ np.diag([v_std**2, omega_std**2]) @ g.T + qc * dt * np.eye(2)


def _update(mean, cov, i, anchor, reading, r, a_cov=None, j=0):
    """ekf_range_update on row i, in place; a_cov (M, 3) and j: the anchor's covariance row."""
    use = a_cov is not None
    a_cov = NO_ANCHOR_COV if a_cov is None else a_cov
    ekf_range_update(mean, cov, i, float(anchor[0]), float(anchor[1]), a_cov, j, use, reading, r)


@st.composite
def _spd(draw: st.DrawFn, lo: float = 1e-4, hi: float = 1.0) -> np.ndarray:
    """A covariance row [P_xx, P_xy, P_yy]: eigenvalues in [lo, hi], any orientation."""
    e1, e2 = draw(st.floats(lo, hi)), draw(st.floats(lo, hi))
    phi = draw(st.floats(0.0, math.pi))
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    m = rot @ np.diag([e1, e2]) @ rot.T
    return np.array([m[0, 0], 0.5 * (m[0, 1] + m[1, 0]), m[1, 1]])


_coord = st.floats(-10.0, 10.0)
_point = st.tuples(_coord, _coord).map(np.array)


def _assert_spd(row: np.ndarray) -> None:
    """Stored as three entries, so symmetric by construction: positive definite (both
    eigenvalues > 0, i.e. P_xx > 0 and det > 0)."""
    assert row[0] > 0 and row[2] > 0
    assert row[0] * row[2] - row[1] ** 2 > 0
    assert np.all(np.linalg.eigvalsh(_matrix(row)) > 0)


# --- update ----------------------------------------------------------------------------------


def test_single_update_hand_computed():
    """Robot believed at (0, 0), P = 0.01 I; anchor (1, 0); reading 0.9; R = 0.01.

    h = 1, H = (−1, 0), S = 0.01 + 0.01 = 0.02, K = P Hᵀ / S = (−0.5, 0), innovation −0.1:
    mean → (0.05, 0) (towards the anchor), P_xx → 0.01 − 0.5 · 0.02 · 0.5 = 0.005, P_yy kept.
    """
    mean, cov = np.zeros((1, 2)), isotropic_covariance(0.1, 1)
    _update(mean, cov, 0, (1.0, 0.0), 0.9, 0.01)
    np.testing.assert_allclose(mean, [[0.05, 0.0]], atol=1e-15)
    np.testing.assert_allclose(cov, [[0.005, 0.0, 0.01]], atol=1e-15)


def test_anchor_covariance_inflates_the_innovation_variance():
    """A cooperative anchor with variance 0.01 along the line of sight: S = 0.03, K = −1/3."""
    a_cov = np.array([[9.0, 9.0, 9.0], [0.01, 0.0, 5.0]])  # row j = 1 is the anchor's
    mean, cov = np.zeros((1, 2)), isotropic_covariance(0.1, 1)
    _update(mean, cov, 0, (1.0, 0.0), 0.9, 0.01, a_cov, 1)
    np.testing.assert_allclose(mean, [[0.1 / 3, 0.0]], atol=1e-15)  # P_a,yy is across: no effect
    np.testing.assert_allclose(cov, [[0.01 - 0.01**2 / 0.03, 0.0, 0.01]], atol=1e-15)
    # use_anchor_cov False ignores a_cov: the plain update of test_single_update_hand_computed
    mean, cov = np.zeros((1, 2)), isotropic_covariance(0.1, 1)
    ekf_range_update(mean, cov, 0, 1.0, 0.0, a_cov, 1, False, 0.9, 0.01)
    np.testing.assert_allclose(mean, [[0.05, 0.0]], atol=1e-15)


def test_update_touches_row_i_only_and_not_at_the_anchor():
    mean0 = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 4.0]])
    cov0 = isotropic_covariance([0.1, 0.2, 0.3], 3)
    mean, cov = mean0.copy(), cov0.copy()
    _update(mean, cov, 1, (1.0, 0.0), 0.5, 0.01)  # robot 1 sits on the anchor: no update
    _update(mean, cov, 2, (3.0 + 0.5 * MIN_ANCHOR_DISTANCE, 4.0), 0.5, 0.01)  # nor closer than MIN
    np.testing.assert_array_equal(mean, mean0)
    np.testing.assert_array_equal(cov, cov0)
    _update(mean, cov, 2, (0.0, 0.0), 4.0, 0.01)  # robot 2 alone moves
    np.testing.assert_array_equal(mean[:2], mean0[:2])
    np.testing.assert_array_equal(cov[:2], cov0[:2])
    assert not np.array_equal(mean[2], mean0[2]) and not np.array_equal(cov[2], cov0[2])


@settings(max_examples=200, deadline=None)
@given(
    q=_point,
    p=_spd(),
    anchor=_point,
    p_anchor=st.one_of(st.none(), _spd(0.0, 0.5)),
    noise=st.floats(-1.0, 1.0),
    r=st.floats(1e-4, 1.0),
)
def test_update_equals_textbook_ekf(q, p, anchor, p_anchor, noise, r):
    """ekf_range_update == the textbook EKF with explicit H, S, K matrices (with and without
    the anchor's covariance); the updated covariance is SPD and no larger than before
    (P − P⁺ = K S Kᵀ ⪰ 0)."""
    dist = np.linalg.norm(q - anchor)
    reading = max(dist + noise, 0.0)
    mean, cov = q[None, :].copy(), p[None, :].copy()
    if dist <= MIN_ANCHOR_DISTANCE:  # no direction: left alone
        _update(mean, cov, 0, anchor, reading, r)
        np.testing.assert_array_equal(cov[0], p)
        return
    a_cov = None if p_anchor is None else p_anchor[None, :]
    _update(mean, cov, 0, anchor, reading, r, a_cov, 0)
    pa = np.zeros((2, 2)) if p_anchor is None else _matrix(p_anchor)
    want_q, want_p = _textbook_update(q, _matrix(p), anchor, pa, reading, r)
    np.testing.assert_allclose(mean[0], want_q, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(want_p[0, 1], want_p[1, 0], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(
        cov[0], [want_p[0, 0], want_p[0, 1], want_p[1, 1]], rtol=1e-9, atol=1e-15
    )
    _assert_spd(cov[0])
    assert np.all(np.linalg.eigvalsh(_matrix(p) - _matrix(cov[0])) >= -1e-14)


# --- predict ---------------------------------------------------------------------------------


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


@settings(max_examples=100, deadline=None)
@given(
    rows=st.lists(_spd(), min_size=1, max_size=5),
    thetas=st.lists(st.floats(-math.pi, math.pi), min_size=5, max_size=5),
    dt=st.floats(1e-3, 0.5),
    offset=st.floats(0.0, 0.5),
    v_std=st.floats(0.0, 0.2),
    omega_std=st.floats(0.0, 1.0),
    qc=st.floats(0.0, 1e-2),
)
def test_predict_equals_textbook(rows, thetas, dt, offset, v_std, omega_std, qc):
    """ekf_predict_covariance (all rows, a new array) and ekf_predict_row (row i, in place)
    == P + Δt² G Σ_u Gᵀ + q_c Δt I with the matrices; SPD stays SPD."""
    cov0 = np.array(rows)
    theta = np.array(thetas[: len(rows)])
    want = [
        _textbook_predict(_matrix(c), t, dt, offset, v_std, omega_std, qc)
        for c, t in zip(cov0, theta, strict=True)
    ]
    want = np.array([[w[0, 0], w[0, 1], w[1, 1]] for w in want])
    before = cov0.copy()
    got = ekf_predict_covariance(cov0, theta, dt, offset, v_std, omega_std, qc)
    np.testing.assert_array_equal(cov0, before)  # not changed
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-17)
    er = EKFRecord(qc, 0.123, v_std, omega_std)  # R is not used by the prediction
    inplace = cov0.copy()
    for i in range(len(rows)):
        ekf_predict_row(inplace, i, float(theta[i]), dt, offset, er)
        np.testing.assert_array_equal(inplace[i + 1 :], cov0[i + 1 :])  # later rows untouched
    np.testing.assert_array_equal(inplace, got)
    for row in got:
        _assert_spd(row)


# --- a whole filter --------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    start=_point,
    p=_spd(1e-3, 1.0),
    anchors=st.lists(_point, min_size=1, max_size=4),
    steps=st.integers(1, 15),
    seed=st.integers(0, 2**32 - 1),
    r=st.floats(1e-3, 0.1),
)
def test_predict_update_sequence_equals_textbook_and_stays_spd(start, p, anchors, steps, seed, r):
    """Predict, then one range update per anchor, ``steps`` times: the kernels and the textbook
    EKF (matrices, own mean) agree and the covariance stays SPD throughout."""
    rng = np.random.default_rng(seed)
    truth = start + rng.normal(0.0, 0.3, 2)
    er = EKFRecord(1e-4, r, 0.05, 0.3)
    mean, cov = start[None, :].copy(), p[None, :].copy()
    q_ref, p_ref = start.copy(), _matrix(p)
    for _ in range(steps):
        theta, dt = float(rng.uniform(-np.pi, np.pi)), 0.05
        ekf_predict_row(cov, 0, theta, dt, 0.1, er)
        p_ref = _textbook_predict(p_ref, theta, dt, 0.1, 0.05, 0.3, 1e-4)
        _assert_spd(cov[0])
        for a in anchors:
            if np.linalg.norm(mean[0] - a) <= 1e-3:  # too close to linearise either way
                continue
            z = max(float(np.linalg.norm(truth - a) + rng.normal(0.0, math.sqrt(r))), 0.0)
            _update(mean, cov, 0, a, z, r)
            q_ref, p_ref = _textbook_update(q_ref, p_ref, a, np.zeros((2, 2)), z, r)
            _assert_spd(cov[0])
            scale = 1e-9 * (1.0 + np.abs(p_ref).max())
            np.testing.assert_allclose(mean[0], q_ref, rtol=0, atol=1e-8)
            np.testing.assert_allclose(
                cov[0], [p_ref[0, 0], 0.5 * (p_ref[0, 1] + p_ref[1, 0]), p_ref[1, 1]],
                rtol=1e-7, atol=scale,
            )  # fmt: skip


@njit
def _sequential_updates(mean, cov, anchors, z, r):
    """Every trial (row) through z.shape[0] rounds of one range update per anchor."""
    for k in range(z.shape[0]):
        for a in range(anchors.shape[0]):
            for i in range(mean.shape[0]):
                ekf_range_update(
                    mean, cov, i, anchors[a, 0], anchors[a, 1], cov, 0, False, z[k, a, i], r
                )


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
    dist = np.linalg.norm(truth - anchors, axis=1)
    # sequential updates, one anchor at a time: readings z[k, a, trial]
    z = dist[None, :, None] + sigma * rng.standard_normal((n_updates, len(anchors), trials))
    _sequential_updates(mean, cov, anchors, z, sigma**2)
    rmse = np.sqrt(np.mean(np.sum((mean - truth) ** 2, axis=1)))
    u = (truth - anchors) / np.linalg.norm(truth - anchors, axis=1)[:, None]
    fisher = (u.T @ u) / sigma**2  # one snapshot
    snapshot = range_crlb_rmse(anchors, truth, np.ones(4, dtype=bool), sigma)
    assert np.sqrt(np.trace(np.linalg.inv(fisher))) == pytest.approx(snapshot, rel=1e-12)
    bound = np.sqrt(np.trace(np.linalg.inv(n_updates * fisher + np.eye(2) / p0_std**2)))
    assert 0.9 * bound < rmse < 1.5 * bound
    # and the filter's own covariance agrees with its error (consistency)
    assert np.sqrt(np.mean(cov[:, 0] + cov[:, 2])) == pytest.approx(bound, rel=0.2)
