"""Tests for avtflock.sensing.ranging (range sensor, GPS, odometry, GPS schedules; paper §4, §5).

The readings are kernels of one robot (or one pair) whose noise is a counter-based draw of
(step, robot, peer); the statistics below loop over those counters.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avtflock.io.config import ScenarioError, load_config
from avtflock.sensing.noise import (
    STREAM_DROPOUT,
    STREAM_RANGE_NOISE,
    counter_normal,
    counter_uniform,
    stream_key,
)
from avtflock.sensing.ranging import (
    SELECT_BY_RANK,
    GPSParams,
    GPSSchedule,
    OdometryParams,
    RangeSensorParams,
    SensorRecord,
    gps_fix,
    odometry_reading,
    range_reading,
    select_nearest,
    sensor_record,
)

KEY = np.uint64(stream_key(0))


def _record(
    noise_std: float = 0.0,
    dropout: float = 0.0,
    gps_std: float = 0.0,
    v_std: float = 0.0,
    omega_std: float = 0.0,
    max_anchors: int = 8,
) -> SensorRecord:
    return sensor_record(
        RangeSensorParams(noise_std=noise_std, dropout=dropout, max_anchors=max_anchors),
        GPSParams(noise_std=gps_std),
        OdometryParams(v_noise_std=v_std, omega_noise_std=omega_std),
    )


def _select(
    cand_j: list[int], cand_d: list[float], max_anchors: int, preferred: list[bool] | None = None
) -> list[bool]:
    """select_nearest on Python lists; ``preferred`` is indexed by robot (default: none)."""
    n_robots = max(cand_j, default=0) + 1
    pref = np.zeros(n_robots, bool) if preferred is None else np.array(preferred, bool)
    selected = np.zeros(len(cand_j), bool)
    j, d = np.array(cand_j, np.int64), np.array(cand_d, float)
    work = np.empty(max(max_anchors, min(len(cand_j), SELECT_BY_RANK)), np.int64)
    select_nearest(j, d, len(cand_j), max_anchors, pref, selected, work)
    return selected.tolist()


# --- RangeSensorParams -----------------------------------------------------------------------


def _refused(key: str, value: object) -> str:
    """The one-line error of loading ``paper`` with ``key = value`` (limits are the fields')."""
    with pytest.raises(ScenarioError) as info:
        load_config("paper", {key: value})
    return str(info.value)


@pytest.mark.parametrize(
    ("field", "bad"),
    [
        ("noise_std", -0.1),
        ("noise_std", math.nan),
        ("noise_std", math.inf),
        ("max_range", 0.0),
        ("max_range", -1.0),
        ("max_range", math.nan),
        ("dropout", 1.0),
        ("dropout", -0.01),
    ],
)
def test_range_params_limits_name_the_key(field: str, bad: float) -> None:
    assert _refused(f"sensors.range.{field}", bad).startswith(f"sensors.range.{field}: ")


@pytest.mark.parametrize("bad", [0, -1, True, 1.5, "2"])
def test_range_params_max_anchors_is_an_integer_of_at_least_1(bad) -> None:
    assert _refused("sensors.range.max_anchors", bad).startswith("sensors.range.max_anchors: ")


def test_range_params_defaults_and_frozen() -> None:
    p = RangeSensorParams()
    assert (p.noise_std, p.max_range, p.dropout, p.max_anchors) == (0.05, 5.0, 0.0, 8)
    assert RangeSensorParams(max_range=math.inf).max_range == math.inf
    with pytest.raises(AttributeError):
        p.noise_std = 1.0  # type: ignore[misc]


def test_sensor_record_flattens_params() -> None:
    rec = sensor_record(
        RangeSensorParams(noise_std=0.1, max_range=3.0, dropout=0.2, max_anchors=4),
        GPSParams(noise_std=0.3),
        OdometryParams(v_noise_std=0.01, omega_noise_std=0.02),
    )
    assert rec == SensorRecord(
        range_noise_std=0.1, max_range=3.0, dropout=0.2, max_anchors=4, gps_noise_std=0.3,
        odometry_v_std=0.01, odometry_omega_std=0.02,
    )  # fmt: skip
    assert isinstance(rec.max_anchors, int) and isinstance(rec.max_range, float)


# --- select_nearest --------------------------------------------------------------------------


def test_max_anchors_keeps_the_nearest() -> None:
    # Robot 0's partners 1..5 at distances 3, 1, 5, 2, 4 (robot 2 nearest, then robot 4).
    selected = _select([1, 2, 3, 4, 5], [3.0, 1.0, 5.0, 2.0, 4.0], max_anchors=2)
    assert selected == [False, True, False, True, False]


def test_select_nearest_ties_broken_by_index() -> None:
    # three candidates at the same distance, listed out of index order: the lower indices win
    assert _select([7, 3, 5], [1.0, 1.0, 1.0], max_anchors=2) == [False, True, True]
    # a tie at the boundary only: 4 (d 0.5) first, then 2 beats 6 at d = 1
    assert _select([6, 4, 2], [1.0, 0.5, 1.0], max_anchors=2) == [False, True, True]


def test_preferred_partners_are_selected_first() -> None:
    """max_anchors = 2 of three candidates: the far preferred one beats the nearer other."""
    cand_j, cand_d = [1, 2, 3], [1.0, 2.0, 3.0]
    assert _select(cand_j, cand_d, 2) == [True, True, False]  # the two nearest
    # both preferred, though farther
    assert _select(cand_j, cand_d, 2, [False, False, True, True]) == [False, True, True]
    # the preferred, then the nearest
    assert _select(cand_j, cand_d, 2, [False, False, False, True]) == [True, False, True]


@pytest.mark.parametrize("max_anchors", [3, 4, 100])
def test_select_nearest_keeps_all_when_few_candidates(max_anchors: int) -> None:
    # ncand ≤ max_anchors: every candidate, preferred or not, however far
    preferred = [True, False, False, False, False, True]
    assert _select([5, 1, 3], [9.0, 1.0, 4.0], max_anchors, preferred) == [True, True, True]


def test_select_nearest_reads_and_writes_only_the_first_ncand() -> None:
    cand_j = np.array([1, 2, 3, 99], np.int64)  # entry 3 is stale: beyond ncand
    cand_d = np.array([2.0, 1.0, 3.0, -1.0])
    selected = np.array([False, False, False, True])
    select_nearest(cand_j, cand_d, 3, 1, np.zeros(4, bool), selected, np.empty(3, np.int64))
    assert selected.tolist() == [False, True, False, True]


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from([1, 3, 8, 12, 40, SELECT_BY_RANK, SELECT_BY_RANK + 1, 150]).flatmap(
        lambda n: st.tuples(
            st.permutations(list(range(n))),
            st.lists(st.integers(0, 4), min_size=n, max_size=n),  # few values: many ties
            st.lists(st.booleans(), min_size=n, max_size=n),
            st.integers(0, n),
        )
    ),
    st.integers(1, 6),
)
def test_select_nearest_equals_sorted_reference(case, max_anchors: int) -> None:
    order, dist, pref, ncand = case
    cand_j, cand_d = order[:ncand], [float(d) for d in dist[:ncand]]
    # reference: sort by (not preferred, distance, index), keep the first max_anchors
    ranked = sorted(range(ncand), key=lambda a: (not pref[cand_j[a]], cand_d[a], cand_j[a]))
    keep = set(ranked[:max_anchors])
    expected = [a in keep for a in range(ncand)]
    assert _select(cand_j, cand_d, max_anchors, pref) == expected
    assert sum(expected) == min(ncand, max_anchors)


# --- range_reading ---------------------------------------------------------------------------


@pytest.mark.parametrize("distance", [0.0, 1e-9, 0.41, 5.0, 1e3])
def test_noise_free_reading_is_the_true_distance(distance: float) -> None:
    sr = _record(noise_std=0.0)
    for k, i, j in [(0, 0, 1), (17, 3, 2), (10**6, 5, 9)]:
        assert range_reading(KEY, k, i, j, distance, sr) == distance


def test_noise_statistics() -> None:
    # Pairs 5 m apart so that the clip at 0 has no effect (5 m vs sigma 0.05 m).
    sigma = 0.05
    sr = _record(noise_std=sigma)
    pairs = [(i, j) for i in range(4) for j in range(4) if i != j]
    k = 2000
    errors = np.array(
        [[range_reading(KEY, step, i, j, 5.0, sr) - 5.0 for i, j in pairs] for step in range(k)]
    )  # (k, 12)
    # Mean: standard error sigma / sqrt(k); allow 5 standard errors per pair.
    assert np.all(np.abs(errors.mean(axis=0)) < 5 * sigma / math.sqrt(k))
    # Std: standard error of s is about sigma / sqrt(2 (k - 1)).
    assert np.all(np.abs(errors.std(axis=0, ddof=1) - sigma) < 5 * sigma / math.sqrt(2 * (k - 1)))
    # Readings of (i, j) and (j, i) are independent measurements.
    corr = np.corrcoef(errors[:, pairs.index((0, 1))], errors[:, pairs.index((1, 0))])[0, 1]
    assert abs(corr) < 5 / math.sqrt(k)


def test_readings_clipped_at_zero() -> None:
    sr = _record(noise_std=1.0)
    many = np.array([range_reading(KEY, k, 0, 1, 0.001, sr) for k in range(2000)])
    assert np.all(many >= 0.0)
    assert np.mean(many == 0.0) > 0.3  # about half the draws fall below zero before the clip


@settings(max_examples=200, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.integers(0, 50),
    st.integers(0, 50),
    st.floats(0.0, 100.0),
    st.floats(0.0, 10.0),
    st.floats(0.0, 0.99),
)
def test_reading_non_negative_or_nan(
    k: int, i: int, j: int, distance: float, sigma: float, dropout: float
) -> None:
    r = range_reading(KEY, k, i, j, distance, _record(noise_std=sigma, dropout=dropout))
    assert math.isnan(r) or r >= 0.0
    if dropout == 0.0:
        assert not math.isnan(r)


def test_dropout_0999_loses_almost_every_reading() -> None:
    sr = _record(noise_std=0.05, dropout=0.999)
    readings = np.array(
        [range_reading(KEY, k, i, j, 1.0, sr) for k in range(200) for i in range(4) for j in (5, 6)]
    )
    lost = np.isnan(readings)
    assert lost.size == 1600
    assert lost.sum() >= 1590  # expected 1598.4
    assert np.all(readings[~lost] >= 0.0)


@pytest.mark.parametrize("p", [0.1, 0.5])
def test_dropout_fraction(p: float) -> None:
    sr = _record(noise_std=0.05, dropout=p)
    trials = 20_000
    lost = sum(math.isnan(range_reading(KEY, k, k % 7, 7 + k % 5, 1.0, sr)) for k in range(trials))
    assert abs(lost / trials - p) < 5 * math.sqrt(p * (1 - p) / trials)


def test_reading_draws_independent_of_dropout_and_noise_level() -> None:
    """The noise of reading (k, i, j) is σ·z with z = counter_normal(key, STREAM_RANGE_NOISE,
    k, i, j), whatever σ; it is dropped when counter_uniform(key, STREAM_DROPOUT, k, i, j) <
    dropout; so changing the dropout or the noise level changes no other draw."""
    d = 10.0
    for k, i, j in [(0, 0, 1), (1, 1, 0), (5, 2, 7), (123456, 40, 3)]:
        z = counter_normal(KEY, STREAM_RANGE_NOISE, k, i, j)
        low = range_reading(KEY, k, i, j, d, _record(noise_std=0.1))
        high = range_reading(KEY, k, i, j, d, _record(noise_std=0.2))
        assert low == pytest.approx(d + 0.1 * z, rel=1e-15)
        assert (high - d) == pytest.approx(2.0 * (low - d), rel=1e-12)
        with_dropout = range_reading(KEY, k, i, j, d, _record(noise_std=0.1, dropout=0.5))
        if counter_uniform(KEY, STREAM_DROPOUT, k, i, j) < 0.5:
            assert math.isnan(with_dropout)
        else:
            assert with_dropout == low


# --- GPS -------------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, None])
def test_gps_params_limits(bad) -> None:
    assert _refused("sensors.gps.noise_std", bad).startswith("sensors.gps.noise_std: ")


def test_gps_fixed_schedule_uses_the_paper_ids() -> None:
    sched = GPSParams(never=[6], lost_at={3: 600.0}).fixed_schedule(6)
    assert sched.available(599.9).tolist() == [True] * 5 + [False]
    assert sched.available(600.0).tolist() == [True, True, False, True, True, False]


def test_gps_fix_exact_without_noise() -> None:
    sr = _record(gps_std=0.0)
    for k, i, (x, y) in [(0, 0, (1.0, 2.0)), (9, 1, (3.0, 4.0)), (10**7, 2, (-5.5, 1e-3))]:
        assert gps_fix(KEY, k, i, x, y, sr) == (x, y)


def test_gps_fix_noise_statistics() -> None:
    sigma = 0.3
    sr = _record(gps_std=sigma)
    positions = np.array([[1.0, 2.0], [3.0, 4.0]])
    k = 4000
    fixes = np.array(
        [[gps_fix(KEY, step, i, *positions[i], sr) for i in range(2)] for step in range(k)]
    )  # (k, 2 robots, 2 axes)
    err = fixes - positions
    assert np.all(np.abs(err.mean(axis=0)) < 5 * sigma / math.sqrt(k))
    assert np.all(np.abs(err.std(axis=0, ddof=1) - sigma) < 5 * sigma / math.sqrt(2 * (k - 1)))
    # x and y noise, and the noise of two robots, are independent
    flat = err.reshape(k, 4)
    corr = np.corrcoef(flat.T)
    assert np.all(np.abs(corr[np.triu_indices(4, 1)]) < 5 / math.sqrt(k))


# --- Odometry --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "bad"),
    [("v_noise_std", -0.1), ("v_noise_std", math.nan), ("omega_noise_std", math.inf)],
)
def test_odometry_params_limits(field: str, bad: float) -> None:
    assert _refused(f"sensors.odometry.{field}", bad).startswith(f"sensors.odometry.{field}: ")


def test_odometry_exact_without_noise() -> None:
    sr = _record()
    for k, i, v, w in [(0, 0, 0.5, -0.1), (3, 7, -1.0, 3.0), (10**6, 2, 0.0, 0.0)]:
        assert odometry_reading(KEY, k, i, v, w, sr) == (v, w)


def test_odometry_noise_depends_on_step_and_robot_and_is_standard_normal() -> None:
    """Robot i's odometry noise at step k differs between steps, robots and between v and ω,
    does not depend on the inputs, and is N(0, σ²)."""
    sr = _record(v_std=1.0, omega_std=1.0)
    base = odometry_reading(KEY, 17, 3, 0.0, 0.0, sr)
    assert odometry_reading(KEY, 18, 3, 0.0, 0.0, sr) != base
    assert odometry_reading(KEY, 17, 4, 0.0, 0.0, sr) != base
    assert base[0] != base[1]
    v, w = odometry_reading(KEY, 17, 3, 0.7, -2.0, sr)
    assert (v - 0.7, w + 2.0) == pytest.approx(base, rel=1e-12, abs=1e-15)
    z = np.array(
        [odometry_reading(KEY, k, i, 0.0, 0.0, sr) for k in range(100) for i in range(200)]
    )
    assert z.shape == (20_000, 2)
    flat = z.ravel()
    assert abs(flat.mean()) < 0.02 and abs(flat.std() - 1.0) < 0.02
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 5 / math.sqrt(len(z))
    # the levels scale the same draws: σ_v = 0.2, σ_ω = 0.05
    scaled = odometry_reading(KEY, 17, 3, 0.0, 0.0, _record(v_std=0.2, omega_std=0.05))
    assert scaled == pytest.approx((0.2 * base[0], 0.05 * base[1]), rel=1e-15)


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
