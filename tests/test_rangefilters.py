"""Range-level filters (moving mean, moving median, constant-velocity Kalman) on synthetic range
sequences with known answers: constant, ramp, step; plus hand values and a filterpy oracle."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avtflock.estimation.rangefilters import (
    KF_SLOTS,
    RangeKFParams,
    kf_reset,
    kf_update,
    kf_value,
    moving_mean,
    moving_median,
    moving_reset,
    moving_slots,
    moving_update,
)

SIGMA = 0.05  # m, range noise of the synthetic sequences
DT = 0.02  # s, reading interval (the paper scenario's step)
TRIALS = 400  # independent channels filtered at once (the kernels are vectorised)


def _run(kind: str, truth: np.ndarray, window: int = 10, q: float = 0.01, seed: int = 0):
    """Filter ``TRIALS`` noisy copies of ``truth`` (K,) at once; returns the outputs (K, TRIALS)."""
    rng = np.random.default_rng(seed)
    z = truth[:, None] + SIGMA * rng.standard_normal((truth.size, TRIALS))
    on = np.ones(TRIALS, dtype=bool)
    out = np.empty_like(z)
    if kind == "kf":
        p = RangeKFParams(process_noise=q, measurement_variance=SIGMA**2)
        buf = kf_reset(p, np.zeros((TRIALS, KF_SLOTS)), on, z[0])
        out[0] = kf_value(buf)
        for k in range(1, truth.size):
            buf = kf_update(p, buf, on, z[k], np.full(TRIALS, DT))
            out[k] = kf_value(buf)
        return out
    value = moving_mean if kind == "mean" else moving_median
    buf = moving_reset(np.full((TRIALS, moving_slots(window)), np.nan), on, z[0])
    out[0] = value(buf)
    for k in range(1, truth.size):
        buf = moving_update(buf, on, z[k])
        out[k] = value(buf)
    return out


def _rmse(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


# --- hand values -------------------------------------------------------------------------


def test_moving_ring_hand_values():
    buf = moving_reset(np.full((1, moving_slots(3)), np.nan), np.array([True]), np.array([1.0]))
    assert moving_mean(buf)[0] == 1.0 and moving_median(buf)[0] == 1.0
    for v in (2.0, 3.0):
        buf = moving_update(buf, np.array([True]), np.array([v]))
    assert moving_mean(buf)[0] == pytest.approx(2.0)
    buf = moving_update(buf, np.array([True]), np.array([10.0]))  # overwrites the 1.0
    np.testing.assert_array_equal(buf[0], [10.0, 2.0, 3.0, 4.0])  # ring + count
    assert moving_mean(buf)[0] == pytest.approx(5.0)
    assert moving_median(buf)[0] == 3.0
    buf = moving_update(buf, np.array([False]), np.array([99.0]))  # inactive: unchanged
    np.testing.assert_array_equal(buf[0], [10.0, 2.0, 3.0, 4.0])


def test_median_of_even_count_is_mean_of_middle_two():
    buf = moving_reset(np.full((1, moving_slots(4)), np.nan), np.array([True]), np.array([4.0]))
    buf = moving_update(buf, np.array([True]), np.array([1.0]))
    assert moving_median(buf)[0] == 2.5
    assert np.isnan(moving_mean(np.full((1, 5), np.nan))[0])  # never started


@given(
    st.lists(st.floats(0.0, 10.0), min_size=1, max_size=30),
    st.integers(1, 8),
)
@settings(max_examples=60, deadline=None)
def test_moving_filters_equal_numpy_over_the_last_window(readings, window):
    z = np.array(readings)
    on = np.array([True])
    buf = moving_reset(np.full((1, moving_slots(window)), np.nan), on, z[:1])
    for v in z[1:]:
        buf = moving_update(buf, on, np.array([v]))
    last = z[-window:]
    assert moving_mean(buf)[0] == pytest.approx(np.mean(last), rel=1e-12, abs=1e-12)
    assert moving_median(buf)[0] == pytest.approx(np.median(last), rel=1e-12, abs=1e-12)


def test_kf_first_update_hand_computed():
    """r₀ = 1, ṙ₀ = 0, P₀ = diag(R, v₀²) = diag(0.01, 0.01); q = 0.03; z = 1.1 after Δt = 1 s.

    Predicted P = [[0.01 + 0.01 + q/3, 0.01 + q/2], [·, 0.01 + q]] = [[0.03, 0.025], [·, 0.04]],
    S = 0.04, K = [0.75, 0.625], innovation 0.1: r = 1.075, ṙ = 0.0625,
    P = [[0.25 · 0.03, 0.25 · 0.025], [·, 0.04 − 0.625 · 0.025]].
    """
    p = RangeKFParams(process_noise=0.03, measurement_variance=0.01, initial_rate_std=0.1)
    buf = kf_reset(p, np.zeros((1, KF_SLOTS)), np.array([True]), np.array([1.0]))
    np.testing.assert_allclose(buf[0], [1.0, 0.0, 0.01, 0.0, 0.01])
    buf = kf_update(p, buf, np.array([True]), np.array([1.1]), np.array([1.0]))
    np.testing.assert_allclose(buf[0], [1.075, 0.0625, 0.0075, 0.00625, 0.024375], rtol=1e-12)


def test_kf_equals_filterpy():
    """The vectorised closed form equals filterpy's KalmanFilter (continuous white noise Q)."""
    from filterpy.common import Q_continuous_white_noise
    from filterpy.kalman import KalmanFilter

    p = RangeKFParams(process_noise=0.05, measurement_variance=SIGMA**2, initial_rate_std=0.3)
    rng = np.random.default_rng(3)
    dts = rng.uniform(0.01, 0.2, size=60)
    z = 2.0 + 0.1 * np.r_[0.0, np.cumsum(dts)] + SIGMA * rng.standard_normal(61)
    buf = kf_reset(p, np.zeros((1, KF_SLOTS)), np.array([True]), z[:1])
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.x = np.array([z[0], 0.0])
    kf.P = np.diag([SIGMA**2, 0.3**2])
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[SIGMA**2]])
    for k, dt in enumerate(dts, start=1):
        buf = kf_update(p, buf, np.array([True]), z[k : k + 1], np.array([dt]))
        kf.F = np.array([[1.0, dt], [0.0, 1.0]])
        kf.Q = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=0.05)
        kf.predict()
        kf.update(z[k])
        np.testing.assert_allclose(buf[0, :2], kf.x, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(buf[0, 2:], kf.P[[0, 0, 1], [0, 1, 1]], rtol=1e-9, atol=1e-14)


# --- synthetic sequences with known answers ----------------------------------------------
# The stated bounds: an unbiased average of W independent readings has error std σ/√W; the
# median of W has std ≈ σ·√(π/2)/√W; a ramp of slope s seen through a window of W readings
# lags by s·dt·(W−1)/2; the CV Kalman filter tracks a ramp without lag.


def _kf_steady_error_std(q: float, r: float, dt: float) -> float:
    """Std of the KF's range error on a truly constant range, in steady state.

    The filter's gain K comes from its own Riccati recursion (model noise q); the actual
    error e = x̂ − x then obeys e ← (I − KH) F e + K v with no process noise (the range is
    constant), so its covariance C solves C = A C Aᵀ + K R Kᵀ, A = (I − KH) F. Both are
    iterated to convergence here; the answer is √C₀₀.
    """
    f = np.array([[1.0, dt], [0.0, 1.0]])
    qm = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    h = np.array([[1.0, 0.0]])
    p = np.diag([r, 0.3**2])
    c = p.copy()
    for _ in range(20000):
        pp = f @ p @ f.T + qm
        k = pp @ h.T / (pp[0, 0] + r)
        p = (np.eye(2) - k @ h) @ pp
        a = (np.eye(2) - k @ h) @ f
        c = a @ c @ a.T + r * (k @ k.T)
    return float(np.sqrt(c[0, 0]))


@pytest.mark.parametrize("kind", ["mean", "median", "kf"])
def test_constant_range_converges_to_the_expected_error(kind):
    """Error std on a constant range after settling, against its known value: σ/√W for the
    mean, σ·√(π/(2W)) for the median (asymptotic), and the steady-state Lyapunov solution
    for the Kalman filter (≈ 0.0139 m at q = 0.01 m²/s³, R = σ², dt = 0.02 s)."""
    truth = np.full(3000, 3.0)
    out = _run(kind, truth)
    err = out[1000:] - 3.0  # after settling
    expected = {
        "mean": SIGMA / np.sqrt(10),
        "median": SIGMA * np.sqrt(np.pi / 2 / 10),
        "kf": _kf_steady_error_std(0.01, SIGMA**2, DT),
    }[kind]
    assert abs(np.mean(err)) < 0.1 * SIGMA  # unbiased
    tolerance = 0.1 if kind == "median" else 0.03  # the median formula is asymptotic in W
    assert _rmse(err) == pytest.approx(expected, rel=tolerance)


@pytest.mark.parametrize("kind", ["mean", "median", "kf"])
def test_ramp_is_tracked_with_the_stated_lag(kind):
    slope = 0.3  # m/s, the paper robots' speed cap
    t = np.arange(600) * DT
    out = _run(kind, 1.0 + slope * t)
    err = out[200:] - (1.0 + slope * t[200:, None])
    lag = {"mean": -slope * DT * 9 / 2, "median": -slope * DT * 9 / 2, "kf": 0.0}[kind]
    assert np.mean(err) == pytest.approx(lag, abs=0.004)
    assert _rmse(err - np.mean(err)) < SIGMA / 2


@pytest.mark.parametrize(("kind", "settle"), [("mean", 10), ("median", 6), ("kf", 60)])
def test_step_is_followed_within_the_settling_time(kind, settle):
    truth = np.r_[np.full(200, 2.0), np.full(300, 2.5)]  # a 0.5 m jump (anchor switch)
    out = _run(kind, truth)
    after = out[200 + settle :] - 2.5
    assert abs(np.mean(after)) < 0.01
    assert np.all(np.abs(np.mean(out[200 + settle : 260], axis=1) - 2.5) < 0.03)


@pytest.mark.parametrize("bad", [{"process_noise": -1.0}, {"process_noise": 0.0},
                                 {"measurement_variance": 0.0},
                                 {"measurement_variance": float("nan")},
                                 {"initial_rate_std": -0.1}])  # fmt: skip
def test_kf_params_validated(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        RangeKFParams(**bad)
