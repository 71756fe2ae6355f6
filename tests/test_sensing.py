"""Tests for avtflock.sensing.ranging (range sensor, GPS, GPS schedules; paper §4, §5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from avtflock.sensing.ranging import (
    GPSParams,
    GPSSchedule,
    RangeSensorParams,
    measure_ranges,
    pairwise_ranges,
    range_readings,
    read_gps,
)

positions_strategy = st.integers(0, 8).flatmap(
    lambda n: arrays(float, (n, 2), elements=st.floats(-20, 20))
)


# --- pairwise_ranges -------------------------------------------------------------------------


def test_pairwise_ranges_hand_checked() -> None:
    positions = np.array([[0.0, 0.0], [3.0, 4.0], [0.0, -1.0]])
    expected = np.array([[0.0, 5.0, 1.0], [5.0, 0.0, math.sqrt(9 + 25)], [1.0, math.sqrt(34), 0]])
    np.testing.assert_allclose(pairwise_ranges(positions), expected, rtol=1e-15)


@settings(max_examples=100, deadline=None)
@given(positions_strategy)
def test_pairwise_ranges_matches_loop(positions: np.ndarray) -> None:
    d = pairwise_ranges(positions)
    n = len(positions)
    assert d.shape == (n, n)
    loop = np.array(
        [[math.dist(positions[i], positions[j]) for j in range(n)] for i in range(n)]
    ).reshape(n, n)
    np.testing.assert_allclose(d, loop, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(d, d.T)
    np.testing.assert_array_equal(np.diag(d), 0.0)


@pytest.mark.parametrize("bad", [np.zeros((3, 3)), np.zeros(4), np.array([[0.0, np.nan]])])
def test_pairwise_ranges_validation(bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match="positions must"):
        pairwise_ranges(bad)


# --- RangeSensorParams -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"noise_std": -0.1}, "noise_std"),
        ({"noise_std": math.nan}, "noise_std"),
        ({"noise_std": math.inf}, "noise_std"),
        ({"noise_std": "0.1"}, "noise_std"),
        ({"max_range": 0.0}, "max_range"),
        ({"max_range": -1.0}, "max_range"),
        ({"max_range": math.nan}, "max_range"),
        ({"dropout": 1.0}, "dropout"),
        ({"dropout": -0.01}, "dropout"),
        ({"dropout": True}, "dropout"),
    ],
)
def test_range_params_validation_names_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        RangeSensorParams(**kwargs)


def test_range_params_defaults_and_frozen() -> None:
    p = RangeSensorParams()
    assert (p.noise_std, p.max_range, p.dropout) == (0.05, 5.0, 0.0)
    assert RangeSensorParams(max_range=math.inf).max_range == math.inf
    with pytest.raises(AttributeError):
        p.noise_std = 1.0  # type: ignore[misc]


# --- measure_ranges --------------------------------------------------------------------------


def test_noise_free_readings_equal_true_ranges() -> None:
    positions = np.array([[0.0, 0.0], [3.0, 4.0], [1.0, 0.0]])
    ranges, valid = measure_ranges(
        RangeSensorParams(noise_std=0.0, max_range=10.0), positions, np.random.default_rng(0)
    )
    expected_valid = ~np.eye(3, dtype=bool)
    np.testing.assert_array_equal(valid, expected_valid)
    np.testing.assert_allclose(ranges[valid], pairwise_ranges(positions)[valid])
    assert np.isnan(ranges[~valid]).all()


def test_noise_statistics() -> None:
    # Pairs far apart so that the clip at 0 has no effect (5 m vs sigma 0.05 m).
    sigma = 0.05
    positions = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0], [5.0, 5.0]])
    params = RangeSensorParams(noise_std=sigma, max_range=10.0)
    rng = np.random.default_rng(123)
    k = 5000
    samples = np.stack([measure_ranges(params, positions, rng)[0] for _ in range(k)])
    off = ~np.eye(4, dtype=bool)
    errors = samples[:, off] - pairwise_ranges(positions)[off]  # (k, 12)
    # Mean: standard error sigma / sqrt(k); allow 5 standard errors per pair.
    assert np.all(np.abs(errors.mean(axis=0)) < 5 * sigma / math.sqrt(k))
    # Std: standard error of s is about sigma / sqrt(2 (k - 1)).
    assert np.all(np.abs(errors.std(axis=0, ddof=1) - sigma) < 5 * sigma / math.sqrt(2 * (k - 1)))
    # Readings of (i, j) and (j, i) are independent measurements.
    corr = np.corrcoef(errors[:, 0], samples[:, 1, 0] - 5.0)[0, 1]
    assert abs(corr) < 5 / math.sqrt(k)


def test_readings_clipped_at_zero() -> None:
    positions = np.array([[0.0, 0.0], [0.001, 0.0]])
    params = RangeSensorParams(noise_std=1.0)
    rng = np.random.default_rng(5)
    many = np.stack([measure_ranges(params, positions, rng)[0][0, 1] for _ in range(200)])
    assert np.all(many >= 0.0)
    assert np.mean(many == 0.0) > 0.3  # about half the draws fall below zero before the clip


def test_max_range_mask() -> None:
    positions = np.array([[0.0, 0.0], [2.0, 0.0], [5.0, 0.0], [5.0001, 0.0]])
    ranges, valid = measure_ranges(
        RangeSensorParams(noise_std=0.5, max_range=5.0), positions, np.random.default_rng(0)
    )
    true = pairwise_ranges(positions)
    expected = (true <= 5.0) & ~np.eye(4, dtype=bool)
    np.testing.assert_array_equal(valid, expected)
    assert valid[0, 2] and not valid[0, 3]  # exactly at max_range counts, just beyond does not
    assert np.isnan(ranges[~valid]).all() and np.isfinite(ranges[valid]).all()


@pytest.mark.parametrize("p", [0.1, 0.5])
def test_dropout_fraction(p: float) -> None:
    n = 60
    rng = np.random.default_rng(7)
    positions = rng.uniform(0, 1, (n, 2))
    params = RangeSensorParams(dropout=p, max_range=10.0, max_anchors=n)
    k = 10
    kept = sum(np.count_nonzero(measure_ranges(params, positions, rng)[1]) for _ in range(k))
    trials = k * n * (n - 1)
    lost = 1 - kept / trials
    assert abs(lost - p) < 5 * math.sqrt(p * (1 - p) / trials)


def test_requested_mask_and_diagonal() -> None:
    rng = np.random.default_rng(3)
    positions = rng.uniform(0, 2, (5, 2))
    requested = rng.random((5, 5)) < 0.5
    np.fill_diagonal(requested, True)  # even when requested, i == i is never a reading
    ranges, valid = measure_ranges(RangeSensorParams(), positions, rng, requested)
    np.testing.assert_array_equal(valid, requested & ~np.eye(5, dtype=bool))
    assert not np.diag(valid).any() and np.isnan(np.diag(ranges)).all()


@settings(max_examples=50, deadline=None)
@given(
    st.integers(0, 7).flatmap(
        lambda n: st.tuples(
            arrays(float, (n, 2), elements=st.floats(-4, 4)),
            arrays(bool, (n, n)),
        )
    ),
    st.integers(0, 2**32 - 1),
    st.floats(0.0, 0.9),
)
def test_same_seed_same_draws_whatever_requested(data, seed: int, dropout: float) -> None:
    positions, requested = data
    n = len(positions)
    params = RangeSensorParams(noise_std=0.1, dropout=dropout)
    rng_all = np.random.default_rng(seed)
    rng_some = np.random.default_rng(seed)
    r_all, v_all = measure_ranges(params, positions, rng_all)
    r_some, v_some = measure_ranges(params, positions, rng_some, requested)
    both = v_all & requested
    np.testing.assert_array_equal(v_some, both)
    np.testing.assert_array_equal(r_some[both], r_all[both])
    # Each call consumed exactly one (N, N) normal block and one (N, N) uniform block.
    ref = np.random.default_rng(seed)
    ref.standard_normal((n, n))
    ref.random((n, n))
    assert rng_all.bit_generator.state == ref.bit_generator.state
    assert rng_some.bit_generator.state == ref.bit_generator.state


def test_stream_independent_of_dropout_and_noise_level() -> None:
    positions = np.random.default_rng(0).uniform(0, 3, (6, 2))
    after = []
    for params in (
        RangeSensorParams(noise_std=0.0, dropout=0.0),
        RangeSensorParams(noise_std=0.2, dropout=0.5),
    ):
        rng = np.random.default_rng(42)
        measure_ranges(params, positions, rng)
        after.append(rng.random(3))
    ref = np.random.default_rng(42)
    ref.standard_normal((6, 6))
    ref.random((6, 6))
    np.testing.assert_array_equal(after[0], after[1])
    np.testing.assert_array_equal(after[0], ref.random(3))


def test_measure_ranges_validation() -> None:
    rng = np.random.default_rng(0)
    positions = np.zeros((3, 2))
    with pytest.raises(ValueError, match="requested must have shape"):
        measure_ranges(RangeSensorParams(), positions, rng, np.ones((3, 2), bool))
    with pytest.raises(ValueError, match="requested must be a boolean"):
        measure_ranges(RangeSensorParams(), positions, rng, np.ones((3, 3)))
    with pytest.raises(ValueError, match="positions must"):
        measure_ranges(RangeSensorParams(), np.zeros((3, 3)), rng)


# --- GPS -------------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, None])
def test_gps_params_validation(bad) -> None:
    with pytest.raises(ValueError, match="noise_std"):
        GPSParams(noise_std=bad)


def test_read_gps_exact_and_nan_rows() -> None:
    positions = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    available = np.array([True, False, True])
    fixes = read_gps(GPSParams(), positions, available, np.random.default_rng(0))
    np.testing.assert_array_equal(fixes[available], positions[available])
    assert np.isnan(fixes[1]).all()


def test_read_gps_noise_statistics_and_stream() -> None:
    sigma = 0.3
    positions = np.array([[1.0, 2.0], [3.0, 4.0]])
    rng = np.random.default_rng(9)
    k = 4000
    fixes = np.stack(
        [read_gps(GPSParams(sigma), positions, np.array([True, True]), rng) for _ in range(k)]
    )
    err = fixes - positions
    assert np.all(np.abs(err.mean(axis=0)) < 5 * sigma / math.sqrt(k))
    assert np.all(np.abs(err.std(axis=0, ddof=1) - sigma) < 5 * sigma / math.sqrt(2 * (k - 1)))
    # Availability does not change the draws.
    a = read_gps(GPSParams(sigma), positions, np.array([True, True]), np.random.default_rng(1))
    b = read_gps(GPSParams(sigma), positions, np.array([False, True]), np.random.default_rng(1))
    np.testing.assert_array_equal(a[1], b[1])


def test_read_gps_validation() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="available must have shape"):
        read_gps(GPSParams(), np.zeros((3, 2)), np.ones(2, bool), rng)
    with pytest.raises(ValueError, match="available must be a boolean"):
        read_gps(GPSParams(), np.zeros((3, 2)), np.ones(3), rng)


# --- GPSSchedule -----------------------------------------------------------------------------


def test_schedule_paper_scenario_boundaries() -> None:
    # Paper §5.1: robot 6 (index 5) never has GPS, robot 3 (index 2) loses it at t = 600 s.
    sched = GPSSchedule.from_events(6, never=[5], lost_at={2: 600.0})
    assert sched.n == 6
    np.testing.assert_array_equal(sched.available(0.0), [1, 1, 1, 1, 1, 0])
    np.testing.assert_array_equal(sched.available(599.99), [1, 1, 1, 1, 1, 0])
    np.testing.assert_array_equal(sched.available(600.0), [1, 1, 0, 1, 1, 0])
    np.testing.assert_array_equal(sched.available(1e9), [1, 1, 0, 1, 1, 0])
    assert sched.available(0.0).dtype == np.bool_


def test_schedule_half_open_interval() -> None:
    sched = GPSSchedule(np.array([10.0, 0.0]), np.array([20.0, 0.0]))
    assert sched.available(9.999).tolist() == [False, False]
    assert sched.available(10.0).tolist() == [True, False]
    assert sched.available(19.999).tolist() == [True, False]
    assert sched.available(20.0).tolist() == [False, False]


def test_schedule_always() -> None:
    sched = GPSSchedule.always(4)
    assert sched.available(0.0).all() and sched.available(1e12).all()
    assert sched == GPSSchedule.from_events(4)
    assert sched != GPSSchedule.from_events(4, never=[0])
    assert GPSSchedule.always(0).available(1.0).shape == (0,)


def test_schedule_arrays_read_only_and_copied() -> None:
    start = np.array([0.0, 1.0])
    sched = GPSSchedule(start, np.array([5.0, 6.0]))
    with pytest.raises(ValueError):
        sched.available_from[0] = 3.0
    start[0] = 99.0  # the caller's array is not aliased
    assert sched.available_from[0] == 0.0
    with pytest.raises(AttributeError):
        sched.available_from = np.zeros(2)  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"available_from": np.zeros(3), "available_until": np.ones(2)}, "same shape"),
        ({"available_from": np.zeros((2, 1)), "available_until": np.ones((2, 1))}, "1-D"),
        ({"available_from": np.array([0.0, np.nan]), "available_until": np.ones(2)}, "NaN"),
        ({"available_from": np.array([0.0, 2.0]), "available_until": np.ones(2)}, "robot 1"),
    ],
)
def test_schedule_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GPSSchedule(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n": 3, "never": [3]}, r"never: robot index 3 .*\[0, 2\]"),
        ({"n": 3, "never": [-1]}, r"never: robot index -1"),
        ({"n": 3, "lost_at": {5: 1.0}}, r"lost_at: robot index 5 .*\[0, 2\]"),
        ({"n": 3, "never": [1], "lost_at": {1: 1.0}}, "also listed in never"),
        ({"n": 3, "lost_at": {1: math.nan}}, r"lost_at\[1\]"),
        ({"n": -1}, "n must be"),
        ({"n": 2.0}, "n must be"),
        ({"n": 0, "never": [0]}, "no robots"),
    ],
)
def test_from_events_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GPSSchedule.from_events(**kwargs)


def test_schedule_available_rejects_nan_time() -> None:
    with pytest.raises(ValueError, match="t must not be NaN"):
        GPSSchedule.always(2).available(math.nan)


@settings(max_examples=100, deadline=None)
@given(
    st.integers(1, 10).flatmap(
        lambda n: st.tuples(
            st.just(n),
            st.sets(st.integers(0, n - 1)),
            st.dictionaries(st.integers(0, n - 1), st.floats(0, 1000)),
            st.floats(0, 1000),
        )
    )
)
def test_from_events_matches_per_robot_rule(case) -> None:
    n, never, lost, t = case
    lost = {k: v for k, v in lost.items() if k not in never}
    avail = GPSSchedule.from_events(n, never=sorted(never), lost_at=lost).available(t)
    expected = [i not in never and (i not in lost or t < lost[i]) for i in range(n)]
    assert avail.tolist() == expected


def test_max_anchors_keeps_the_nearest() -> None:
    # Robot 0 at the origin, partners at distances 1..5 along x (given in shuffled order).
    positions = np.array([[0.0, 0.0], [3.0, 0.0], [1.0, 0.0], [5.0, 0.0], [2.0, 0.0], [4.0, 0.0]])
    params = RangeSensorParams(noise_std=0.0, max_range=10.0, max_anchors=2)
    requested = np.zeros((6, 6), dtype=bool)
    requested[0, 1:] = True
    z = np.zeros((6, 6))
    u = np.ones((6, 6))
    ranges, valid = range_readings(params, positions, z, u, requested)
    assert set(np.flatnonzero(valid[0])) == {2, 4}  # the two nearest: distances 1 and 2
    np.testing.assert_array_equal(ranges[0, [2, 4]], [1.0, 2.0])
    assert not valid[1:].any()
    with pytest.raises(ValueError, match="max_anchors"):
        RangeSensorParams(max_anchors=0)


def test_preferred_partners_are_selected_first():
    """max_anchors = 2 of three candidates: the far preferred one beats the nearer other."""
    from avtflock.sensing.ranging import RangeSensorParams, range_readings

    q = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    params = RangeSensorParams(noise_std=0.0, max_range=10.0, max_anchors=2)
    zeros = np.zeros((4, 4))
    requested = np.zeros((4, 4), dtype=bool)
    requested[0, 1:] = True
    _, plain = range_readings(params, q, zeros, np.ones((4, 4)), requested)
    assert plain[0].tolist() == [False, True, True, False]  # the two nearest
    preferred = np.array([False, False, True, True])
    _, pref = range_readings(params, q, zeros, np.ones((4, 4)), requested, preferred=preferred)
    assert pref[0].tolist() == [False, False, True, True]  # both preferred, though farther
    preferred = np.array([False, False, False, True])
    _, one = range_readings(params, q, zeros, np.ones((4, 4)), requested, preferred=preferred)
    assert one[0].tolist() == [False, True, False, True]  # the preferred, then the nearest
