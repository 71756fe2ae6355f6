"""Range-level filters (moving mean, moving median, constant-velocity Kalman): the compiled
per-channel kernels against independent oracles (NumPy's mean and median over the last W
readings, FilterPy's KalmanFilter), hand values, and synthetic range sequences with known
answers: constant, ramp, step."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from avtflock.estimation.rangefilters import (
    KF_SLOTS,
    RangeKFParams,
    RangeKFRecord,
    kf_start,
    kf_update,
    moving_mean,
    moving_median,
    moving_slots,
    moving_start,
    moving_update,
)

SIGMA = 0.05  # m, range noise of the synthetic sequences
DT = 0.02  # s, reading interval (the paper scenario's step)
TRIALS = 400  # independent channels filtered per sequence


@njit
def _filter_kf(z, dt, kr):
    """Each column of z (K, T) through its own KF channel (kf_start, then kf_update)."""
    out = np.empty_like(z)
    s = np.empty(KF_SLOTS)
    for c in range(z.shape[1]):
        out[0, c] = kf_start(s, z[0, c], kr)
        for k in range(1, z.shape[0]):
            out[k, c] = kf_update(s, z[k, c], dt, kr)
    return out


@njit
def _filter_moving(z, window, median):
    """Each column of z (K, T) through its own moving mean / median channel."""
    out = np.empty_like(z)
    s = np.empty(window + 1)
    for c in range(z.shape[1]):
        for k in range(z.shape[0]):
            if k == 0:
                moving_start(s, z[k, c])
            else:
                moving_update(s, z[k, c])
            out[k, c] = moving_median(s) if median else moving_mean(s)
    return out


def _run(kind: str, truth: np.ndarray, window: int = 10, q: float = 0.01, seed: int = 0):
    """Filter ``TRIALS`` noisy copies of ``truth`` (K,); returns the outputs (K, TRIALS)."""
    rng = np.random.default_rng(seed)
    z = truth[:, None] + SIGMA * rng.standard_normal((truth.size, TRIALS))
    if kind == "kf":
        p = RangeKFParams(process_noise=q, measurement_variance=SIGMA**2)
        return _filter_kf(z, DT, p.record())
    return _filter_moving(z, window, kind == "median")


def _ring(readings, window: int) -> np.ndarray:
    """A moving-window channel state after ``readings`` (moving_start, then moving_update)."""
    s = np.empty(moving_slots(window))
    moving_start(s, readings[0])
    for v in readings[1:]:
        moving_update(s, v)
    return s


def _rmse(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


# --- hand values -------------------------------------------------------------------------


def test_moving_ring_hand_values():
    s = _ring([1.0], 3)
    np.testing.assert_array_equal(s, [1.0, np.nan, np.nan, 1.0])  # ring (NaN: empty) + count
    assert moving_mean(s) == 1.0 and moving_median(s) == 1.0
    for v in (2.0, 3.0):
        moving_update(s, v)
    assert moving_mean(s) == pytest.approx(2.0)
    moving_update(s, 10.0)  # overwrites the 1.0
    np.testing.assert_array_equal(s, [10.0, 2.0, 3.0, 4.0])  # ring + count
    assert moving_mean(s) == pytest.approx(5.0)
    assert moving_median(s) == 3.0
    moving_start(s, 7.0)  # a restart forgets the old readings
    np.testing.assert_array_equal(s, [7.0, np.nan, np.nan, 1.0])
    assert moving_mean(s) == 7.0 and moving_median(s) == 7.0


def test_median_of_even_count_is_mean_of_middle_two():
    s = _ring([4.0, 1.0], 4)
    assert moving_median(s) == 2.5
    assert moving_median(_ring([4.0, 1.0, 3.0, 1.0], 4)) == 2.0  # a tie in the middle


_TIES = st.sampled_from([1.0, 2.0, 2.5, 3.0])  # few values: many ties


@given(
    st.lists(st.one_of(_TIES, st.floats(0.0, 10.0)), min_size=1, max_size=30),
    st.integers(1, 12),
    st.integers(0, 30),
)
@settings(max_examples=200, deadline=None)
def test_moving_filters_equal_numpy_over_the_last_window(readings, window, restart_at):
    """moving_mean / moving_median == numpy's mean / median of the last W readings since the
    channel (re)started (the restart at ``restart_at``, if inside the sequence, forgets the
    readings before it); the median exactly (0.5·(a + b) and (a + b)/2 are the same double)."""
    s = _ring(readings, window)
    restart_at = restart_at % len(readings)
    if restart_at:
        moving_start(s, readings[restart_at])
        for v in readings[restart_at + 1 :]:
            moving_update(s, v)
    since = np.array(readings[restart_at:])
    last = since[-window:]
    assert s[window] == since.size  # readings since the start
    assert moving_mean(s) == pytest.approx(np.mean(last), rel=1e-12, abs=1e-12)
    assert moving_median(s) == np.median(last)


@given(st.lists(_TIES, min_size=1, max_size=30), st.integers(1, 12))
@settings(max_examples=100, deadline=None)
def test_moving_median_with_ties_only(readings, window):
    assert moving_median(_ring(readings, window)) == np.median(np.array(readings)[-window:])


def test_kf_start_state():
    p = RangeKFParams(process_noise=0.03, measurement_variance=0.01, initial_rate_std=0.2)
    kr = p.record()
    assert isinstance(kr, RangeKFRecord) and kr == (0.03, 0.01, 0.2)
    s = np.full(KF_SLOTS, np.nan)
    assert kf_start(s, 1.5, kr) == 1.5
    np.testing.assert_array_equal(s, [1.5, 0.0, 0.01, 0.0, 0.2**2])


def test_kf_first_update_hand_computed():
    """r₀ = 1, ṙ₀ = 0, P₀ = diag(R, v₀²) = diag(0.01, 0.01); q = 0.03; z = 1.1 after Δt = 1 s.

    Predicted P = [[0.01 + 0.01 + q/3, 0.01 + q/2], [·, 0.01 + q]] = [[0.03, 0.025], [·, 0.04]],
    S = 0.04, K = [0.75, 0.625], innovation 0.1: r = 1.075, ṙ = 0.0625,
    P = [[0.25 · 0.03, 0.25 · 0.025], [·, 0.04 − 0.625 · 0.025]].
    """
    p = RangeKFParams(process_noise=0.03, measurement_variance=0.01, initial_rate_std=0.1)
    s = np.empty(KF_SLOTS)
    kf_start(s, 1.0, p.record())
    np.testing.assert_allclose(s, [1.0, 0.0, 0.01, 0.0, 0.01])
    r = kf_update(s, 1.1, 1.0, p.record())
    np.testing.assert_allclose(s, [1.075, 0.0625, 0.0075, 0.00625, 0.024375], rtol=1e-12)
    assert r == s[0]


@pytest.mark.parametrize(
    ("q", "r", "rate_std", "seed"),
    [(0.05, SIGMA**2, 0.3, 3), (0.01, 0.0025, 0.0, 4), (2.0, 1e-4, 1.0, 5), (1e-4, 0.04, 0.3, 6)],
)
def test_kf_equals_filterpy(q, r, rate_std, seed):
    """kf_start / kf_update equal filterpy's KalmanFilter with the same model: x = [r, ṙ],
    F = [[1, Δt], [0, 1]], Q = Q_continuous_white_noise(Δt, q), H = [1, 0], R; random Δt."""
    from filterpy.common import Q_continuous_white_noise
    from filterpy.kalman import KalmanFilter

    kr = RangeKFParams(process_noise=q, measurement_variance=r, initial_rate_std=rate_std).record()
    rng = np.random.default_rng(seed)
    dts = rng.uniform(0.01, 0.2, size=60)
    z = 2.0 + 0.1 * np.r_[0.0, np.cumsum(dts)] + np.sqrt(r) * rng.standard_normal(61)
    s = np.empty(KF_SLOTS)
    kf_start(s, z[0], kr)
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.x = np.array([z[0], 0.0])
    kf.P = np.diag([r, rate_std**2])
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[r]])
    for k, dt in enumerate(dts, start=1):
        out = kf_update(s, z[k], dt, kr)
        kf.F = np.array([[1.0, dt], [0.0, 1.0]])
        kf.Q = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=q)
        kf.predict()
        kf.update(z[k])
        assert out == s[0]
        np.testing.assert_allclose(s[:2], kf.x, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(s[2:], kf.P[[0, 0, 1], [0, 1, 1]], rtol=1e-9, atol=1e-14)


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
