"""Tests for the Adaptive Value Tracker (seed paper §4.2, Algorithm 1; NOTES.md).

Families: hand-checked step-rule sequences, properties (bounds, convergence,
tolerance), vectorised == loop of scalar trackers, noise behaviour, validation.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avtflock.estimation.avt import (
    DEFAULT_DECREASE_FACTOR,
    DEFAULT_INCREASE_FACTOR,
    NO_FEEDBACK,
    AdaptiveValueTracker,
    AVTParams,
    AVTState,
    Feedback,
    avt_adjust,
    avt_feedback,
    avt_init,
    avt_reset,
    avt_track,
)

INC, DEC, PRE = Feedback.INCREASE, Feedback.DECREASE, Feedback.PRESERVE


def _tracker(**kw: object) -> AdaptiveValueTracker:
    """The brief's hand-check setting: v in [0, 10], Δ in [0.1, 4], v=5, Δ=1."""
    args: dict[str, object] = dict(initial=5.0, initial_delta=1.0)
    args.update(kw)
    return AdaptiveValueTracker(0.0, 10.0, 0.1, 4.0, **args)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------
# Hand-checked step rule
# ---------------------------------------------------------------------------


def test_defaults() -> None:
    t = AdaptiveValueTracker(2.0, 4.0, 0.02, 0.5)
    assert t.value == 3.0  # mid-range
    assert t.delta == 0.5  # delta_max
    assert t.last_feedback is None
    assert t.increase_factor == DEFAULT_INCREASE_FACTOR == 2.0
    assert t.decrease_factor == DEFAULT_DECREASE_FACTOR == 3.0
    assert t.boost_after_preserve is False
    assert (t.v_min, t.v_max, t.delta_min, t.delta_max) == (2.0, 4.0, 0.02, 0.5)


@pytest.mark.parametrize(
    ("boost", "last_delta", "last_value"),
    [(False, 2 / 9, 22 / 3 + 2 / 9), (True, 4 / 9, 22 / 3 + 4 / 9)],
)
def test_hand_checked_sequence(boost: bool, last_delta: float, last_value: float) -> None:
    t = _tracker(boost_after_preserve=boost)
    # First feedback: Δ unchanged.
    assert t.adjust(INC) == 6.0 and t.delta == 1.0 and t.last_feedback is INC
    # Same direction twice: Δ·2, then v moves by the new Δ.
    assert t.adjust(INC) == 8.0 and t.delta == 2.0
    # Reversal: Δ/3.
    assert t.adjust(DEC) == pytest.approx(22 / 3, abs=1e-15)
    assert t.delta == pytest.approx(2 / 3, abs=1e-15)
    # PRESERVE: Δ/3 and v does not move.
    v = t.value
    assert t.adjust(PRE) == v and t.delta == pytest.approx(2 / 9, abs=1e-15)
    assert t.last_feedback is PRE
    # Direction right after PRESERVE: Δ unchanged (×2 with boost_after_preserve).
    assert t.adjust(INC) == pytest.approx(last_value, abs=1e-14)
    assert t.delta == pytest.approx(last_delta, abs=1e-15)


def test_first_feedback_preserve_shrinks_step() -> None:
    t = _tracker()
    assert t.adjust(PRE) == 5.0
    assert t.delta == pytest.approx(1 / 3)
    t.adjust(PRE)  # PRESERVE after PRESERVE keeps shrinking
    assert t.delta == pytest.approx(1 / 9)


def test_first_decrease_keeps_step() -> None:
    t = _tracker()
    assert t.adjust(DEC) == 4.0 and t.delta == 1.0


def test_delta_clamped_at_delta_max() -> None:
    t = AdaptiveValueTracker(0.0, 100.0, 0.1, 4.0, initial=0.0, initial_delta=1.0)
    values = [t.adjust(INC) for _ in range(5)]
    # Δ: 1, 2, 4, 4 (clamped, not 8), 4.
    assert values == [1.0, 3.0, 7.0, 11.0, 15.0]
    assert t.delta == 4.0


def test_delta_clamped_at_delta_min() -> None:
    t = _tracker()
    for _ in range(6):
        t.adjust(PRE)
    assert t.delta == 0.1  # 1/3^6 ≈ 0.0014 would be below Δ_min
    t.adjust(INC)
    t.adjust(DEC)  # a reversal at Δ_min stays at Δ_min
    assert t.delta == 0.1


def test_value_clamped_to_bounds() -> None:
    t = AdaptiveValueTracker(0.0, 10.0, 0.1, 4.0, initial=9.0, initial_delta=4.0)
    assert t.adjust(INC) == 10.0
    assert t.adjust(INC) == 10.0
    t = AdaptiveValueTracker(0.0, 10.0, 0.1, 4.0, initial=1.0, initial_delta=4.0)
    assert t.adjust(DEC) == 0.0


def test_adjust_accepts_plain_ints_and_rejects_others() -> None:
    t = _tracker()
    assert t.adjust(1) == 6.0  # type: ignore[arg-type]
    assert t.last_feedback is INC
    with pytest.raises(ValueError, match="feedback"):
        t.adjust(2)  # type: ignore[arg-type]


def test_track_is_algorithm_1() -> None:
    assert _tracker().track(6.0) == 6.0  # error < 0 → INCREASE
    assert _tracker().track(4.0) == 4.0  # error > 0 → DECREASE
    t = _tracker()
    assert t.track(5.0) == 5.0 and t.last_feedback is PRE  # error == 0 → PRESERVE
    # Tolerance band is closed: |error| == tol is PRESERVE, just outside is a direction.
    t = _tracker()
    assert t.track(5.5, tolerance=0.5) == 5.0 and t.last_feedback is PRE
    t = _tracker()
    t.track(math.nextafter(4.5, -math.inf), tolerance=0.5)
    assert t.last_feedback is DEC


def test_track_nan_measurement_is_a_no_op() -> None:
    t = _tracker()
    t.adjust(INC)
    assert t.track(float("nan")) == 6.0
    assert t.delta == 1.0 and t.last_feedback is INC


def test_known_limit_cycle_exceeds_delta_min() -> None:
    """Deviation from §4.2's "|v_t − v*| ≤ Δ_min": a 4-cycle of steps Δ, 2Δ, Δ, 2Δ.

    From v=5, Δ=4 towards v*=5.4 (Δ in [0.25, 4]) the tracker settles on the cycle
    5.0 → 5.25 → 5.75 → 5.5 → 5.0 (errors −0.4, −0.15, +0.35, +0.1): the pointwise
    error reaches 0.4 > Δ_min = 0.25, but its mean over the cycle is Δ_min.
    """
    t = AdaptiveValueTracker(0.0, 10.0, 0.25, 4.0, initial=5.0)
    for _ in range(100):
        t.track(5.4)
    cycle = []
    for _ in range(8):
        t.track(5.4)
        cycle.append(t.value)
    assert sorted(set(np.round(cycle, 12))) == [5.0, 5.25, 5.5, 5.75]
    errors = np.abs(np.array(cycle) - 5.4)
    assert errors.max() == pytest.approx(0.4)
    assert errors.mean() == pytest.approx(0.25)


# ---------------------------------------------------------------------------
# Properties
# ---------------------------------------------------------------------------


@st.composite
def _config(draw: st.DrawFn) -> dict[str, float]:
    v_min = draw(st.floats(-10.0, 10.0))
    width = draw(st.floats(0.5, 50.0))
    delta_min = width * draw(st.floats(1e-4, 0.05))
    # Δ_max ≥ width/100 keeps the approach phase short (at most ~100 steps of Δ_max).
    delta_max = max(delta_min * draw(st.floats(1.5, 1000.0)), width / 100)
    return dict(v_min=v_min, v_max=v_min + width, delta_min=delta_min, delta_max=delta_max)


@settings(max_examples=150, deadline=None)
@given(
    cfg=_config(),
    target_frac=st.floats(0.0, 1.0),
    start_frac=st.floats(0.0, 1.0),
    boost=st.booleans(),
)
def test_converges_on_constant_target(
    cfg: dict[str, float], target_frac: float, start_frac: float, boost: bool
) -> None:
    """Settles within 2Δ_min of v*, with mean |error| ≤ Δ_min over any 4 steps.

    The paper's pointwise "|v − v*| ≤ Δ_min" holds on the 2-cycle (errors e and
    Δ_min − e) but not on the 4-cycle shown in test_known_limit_cycle_exceeds_delta_min
    (errors up to 2Δ_min − e, mean exactly Δ_min). Measured over 8000 random settings:
    max settled error 1.9995 Δ_min, max 4-step mean 1.0000 Δ_min, Δ ≤ 2Δ_min.
    """
    lo, hi, dmin = cfg["v_min"], cfg["v_max"], cfg["delta_min"]
    target = lo + target_frac * (hi - lo)
    t = AdaptiveValueTracker(**cfg, initial=lo + start_frac * (hi - lo), boost_after_preserve=boost)
    for _ in range(int(4 * (hi - lo) / cfg["delta_max"]) + 200):
        t.track(target)
    slack = 1e-9 * dmin + 1e-12 * max(abs(lo), abs(hi))
    errors = []
    for _ in range(40):  # and it stays there
        t.track(target)
        errors.append(abs(t.value - target))
        assert errors[-1] < 2 * dmin + slack
        assert t.delta <= 2 * dmin
    window_means = np.convolve(errors, np.ones(4) / 4, mode="valid")
    assert window_means.max() <= dmin + slack


@settings(max_examples=100, deadline=None)
@given(
    cfg=_config(),
    target_frac=st.floats(0.0, 1.0),
    start_frac=st.floats(0.0, 1.0),
    tol_factor=st.floats(1.0, 3.0),
    boost=st.booleans(),
)
def test_tolerance_band_settles_and_preserves(
    cfg: dict[str, float], target_frac: float, start_frac: float, tol_factor: float, boost: bool
) -> None:
    """With tolerance ≥ Δ_min the tracker lands in the band and emits PRESERVE."""
    lo, hi = cfg["v_min"], cfg["v_max"]
    tol = tol_factor * cfg["delta_min"]
    target = lo + target_frac * (hi - lo)
    t = AdaptiveValueTracker(**cfg, initial=lo + start_frac * (hi - lo), boost_after_preserve=boost)
    for _ in range(int(4 * (hi - lo) / cfg["delta_max"]) + 200):
        t.track(target, tolerance=tol)
    assert t.last_feedback is PRE
    assert abs(t.value - target) <= tol
    settled = t.value
    for _ in range(5):
        assert t.track(target, tolerance=tol) == settled
        assert t.last_feedback is PRE
    assert t.delta == cfg["delta_min"]  # repeated PRESERVE drives Δ to its floor


@settings(max_examples=100, deadline=None)
@given(
    cfg=_config(),
    start_frac=st.floats(0.0, 1.0),
    boost=st.booleans(),
    feedback=st.lists(st.sampled_from([INC, DEC, PRE]), min_size=1, max_size=80),
)
def test_bounds_invariant(
    cfg: dict[str, float], start_frac: float, boost: bool, feedback: list[Feedback]
) -> None:
    lo, hi = cfg["v_min"], cfg["v_max"]
    t = AdaptiveValueTracker(
        **cfg,
        initial=lo + start_frac * (hi - lo),
        increase_factor=3.5,  # large factors hit both Δ bounds often
        decrease_factor=4.0,
        boost_after_preserve=boost,
    )
    for f in feedback:
        before = t.value
        v = t.adjust(f)
        assert lo <= v <= hi
        assert cfg["delta_min"] <= t.delta <= cfg["delta_max"]
        if f is PRE:
            assert v == before
        else:  # moves in the direction asked, unless pinned at a bound
            assert (v - before) * int(f) > 0 or v in (lo, hi)


# ---------------------------------------------------------------------------
# Vectorised == loop of scalar trackers
# ---------------------------------------------------------------------------


def _scalar_state(trackers: list[AdaptiveValueTracker], shape: tuple[int, ...]) -> tuple:
    value = np.array([t.value for t in trackers]).reshape(shape)
    delta = np.array([t.delta for t in trackers]).reshape(shape)
    last = np.array(
        [NO_FEEDBACK if t.last_feedback is None else int(t.last_feedback) for t in trackers],
        dtype=np.int8,
    ).reshape(shape)
    return value, delta, last


def _assert_same(state: AVTState, trackers: list[AdaptiveValueTracker]) -> None:
    value, delta, last = _scalar_state(trackers, state.value.shape)
    assert state.value.dtype == np.float64 and state.delta.dtype == np.float64
    assert state.last_feedback.dtype == np.int8
    np.testing.assert_array_equal(state.value, value)
    np.testing.assert_array_equal(state.delta, delta)
    np.testing.assert_array_equal(state.last_feedback, last)


@settings(max_examples=60, deadline=None)
@given(
    cfg=_config(),
    boost=st.booleans(),
    tol_factor=st.sampled_from([0.0, 0.0, 0.5, 2.0]),
    factors=st.tuples(st.floats(1.05, 4.0), st.floats(1.05, 4.0)),
    seed=st.integers(0, 2**32 - 1),
    n_ops=st.integers(1, 40),
)
def test_vectorised_equals_scalar_loop(
    cfg: dict[str, float],
    boost: bool,
    tol_factor: float,
    factors: tuple[float, float],
    seed: int,
    n_ops: int,
) -> None:
    shape = (3, 4)
    n = 12
    lo, hi = cfg["v_min"], cfg["v_max"]
    width = hi - lo
    lam_inc, lam_dec = factors
    tol = tol_factor * cfg["delta_min"]
    params = AVTParams(
        **cfg,
        increase_factor=lam_inc,
        decrease_factor=lam_dec,
        boost_after_preserve=boost,
        tolerance=tol,
    )
    kw = dict(cfg, increase_factor=lam_inc, decrease_factor=lam_dec, boost_after_preserve=boost)
    rng = np.random.default_rng(seed)

    initial = rng.uniform(lo, hi, shape)
    init_delta = float(rng.uniform(cfg["delta_min"], cfg["delta_max"]))
    state = avt_init(params, initial, initial_delta=init_delta)
    trackers = [
        AdaptiveValueTracker(**kw, initial=x, initial_delta=init_delta) for x in initial.flat
    ]
    _assert_same(state, trackers)

    for _ in range(n_ops):
        op = rng.choice(["track", "track", "track", "adjust", "reset"])
        active = rng.random(shape) < 0.8 if rng.random() < 0.5 else None
        act_flat = np.ones(n, bool) if active is None else active.ravel()
        snapshot = [a.copy() for a in (state.value, state.delta, state.last_feedback)]
        if op == "track":
            # Near the current values (to exercise PRESERVE and the band edges), out of
            # range, or missing.
            m = state.value + rng.normal(0.0, 3 * cfg["delta_min"], shape)
            m = np.where(rng.random(shape) < 0.15, state.value, m)
            m = np.where(rng.random(shape) < 0.1, state.value + tol, m)
            m = np.where(rng.random(shape) < 0.15, rng.uniform(lo - width, hi + width, shape), m)
            m = np.where(rng.random(shape) < 0.15, np.nan, m)
            m_in = m.copy()
            new = avt_track(params, state, m, active)
            np.testing.assert_array_equal(m, m_in)  # input untouched
            for k in np.flatnonzero(act_flat):
                trackers[k].track(float(m.flat[k]), tol)
        elif op == "adjust":
            codes = rng.choice(np.array([-1, 0, 1, NO_FEEDBACK], dtype=np.int8), shape)
            new = avt_adjust(params, state, codes, active)
            for k in np.flatnonzero(act_flat):
                if codes.flat[k] != NO_FEEDBACK:
                    trackers[k].adjust(Feedback(int(codes.flat[k])))
        else:
            mask = rng.random(shape) < 0.3
            values = rng.uniform(lo - width / 2, hi + width / 2, shape)
            values[~mask & (rng.random(shape) < 0.5)] = np.nan  # ignored where not masked
            reset_delta = float(rng.uniform(cfg["delta_min"], cfg["delta_max"]))
            use_default = rng.random() < 0.5
            new = avt_reset(
                params, state, mask, values, initial_delta=None if use_default else reset_delta
            )
            for k in np.flatnonzero(mask.ravel()):
                trackers[k] = AdaptiveValueTracker(
                    **kw,
                    initial=min(max(float(values.flat[k]), lo), hi),
                    initial_delta=cfg["delta_max"] if use_default else reset_delta,
                )
        # Pure functions: the old state is untouched.
        for a, b in zip((state.value, state.delta, state.last_feedback), snapshot, strict=True):
            np.testing.assert_array_equal(a, b)
        state = new
        _assert_same(state, trackers)


def test_avt_feedback_codes() -> None:
    params = AVTParams(0.0, 10.0, 0.1, 1.0, tolerance=0.5)
    value = np.full(7, 5.0)
    meas = np.array([6.0, 5.5, 5.2, 5.0, 4.5, math.nextafter(4.5, 0.0), np.nan])
    np.testing.assert_array_equal(avt_feedback(params, value, meas), [1, 0, 0, 0, 0, -1, 2])
    assert avt_feedback(params, value, meas).dtype == np.int8
    # tolerance 0: exact Algorithm 1, one ulp either side is a direction.
    p0 = AVTParams(0.0, 10.0, 0.1, 1.0)
    meas0 = np.array([math.nextafter(5.0, 9.0), 5.0, math.nextafter(5.0, 0.0)])
    np.testing.assert_array_equal(avt_feedback(p0, np.full(3, 5.0), meas0), [1, 0, -1])


def test_avt_track_equals_feedback_then_adjust() -> None:
    params = AVTParams(0.0, 10.0, 0.01, 1.0, tolerance=0.02)
    rng = np.random.default_rng(7)
    state = avt_init(params, rng.uniform(0, 10, (5, 5)))
    for _ in range(30):
        m = rng.uniform(0, 10, (5, 5))
        m[rng.random((5, 5)) < 0.2] = np.nan
        active = rng.random((5, 5)) < 0.7
        a = avt_track(params, state, m, active)
        b = avt_adjust(params, state, avt_feedback(params, state.value, m), active)
        for x, y in zip(dataclasses.astuple(a), dataclasses.astuple(b), strict=True):
            np.testing.assert_array_equal(x, y)
        state = a


def test_inactive_and_nan_channels_keep_state_exactly() -> None:
    params = AVTParams(0.0, 10.0, 0.01, 1.0)
    state = avt_init(params, np.linspace(1, 9, 6).reshape(2, 3))
    state = avt_track(params, state, np.full((2, 3), 5.0))  # ±1 towards 5
    np.testing.assert_allclose(state.value, [[2.0, 3.6, 5.2], [4.8, 6.4, 8.0]], atol=1e-15)
    meas = np.array([[9.0, np.nan, 9.0], [1.0, 1.0, np.nan]])
    active = np.array([[True, True, False], [False, True, True]])
    new = avt_track(params, state, meas, active)
    keep = np.array([[False, True, True], [True, False, True]])
    for old_a, new_a in zip(dataclasses.astuple(state), dataclasses.astuple(new), strict=True):
        np.testing.assert_array_equal(new_a[keep], old_a[keep])
    # The two live channels repeat their direction: Δ would double but Δ_max = 1.
    np.testing.assert_allclose(new.value[~keep], [3.0, 5.4], atol=1e-15)
    np.testing.assert_array_equal(new.delta[~keep], [1.0, 1.0])
    np.testing.assert_array_equal(new.last_feedback[~keep], [1, -1])


def test_avt_init_and_reset() -> None:
    params = AVTParams(0.0, 10.0, 0.1, 2.0)
    initial = np.array([[1.0, 2.0], [3.0, 4.0]])
    state = avt_init(params, initial)
    initial[0, 0] = 7.0  # the state does not alias the caller's array
    assert state.value[0, 0] == 1.0
    np.testing.assert_array_equal(state.delta, np.full((2, 2), 2.0))
    np.testing.assert_array_equal(state.last_feedback, np.full((2, 2), NO_FEEDBACK))
    state = avt_track(params, state, np.full((2, 2), 9.0))
    mask = np.array([[True, False], [True, False]])
    reset = avt_reset(params, state, mask, np.array([[-5.0, np.nan], [12.0, np.nan]]), 0.5)
    np.testing.assert_array_equal(reset.value, [[0.0, 4.0], [10.0, 6.0]])  # clamped
    np.testing.assert_array_equal(reset.delta, [[0.5, 2.0], [0.5, 2.0]])
    np.testing.assert_array_equal(reset.last_feedback, [[NO_FEEDBACK, 1], [NO_FEEDBACK, 1]])
    nothing = np.zeros((2, 2), bool)
    assert avt_reset(params, state, nothing, np.nan) is state  # NaN ignored off the mask
    with pytest.raises(ValueError, match="mask"):
        avt_reset(params, state, np.ones(3, bool), 1.0)
    with pytest.raises(ValueError, match="values must not be NaN"):
        avt_reset(params, state, mask, np.nan)
    with pytest.raises(ValueError, match="initial_delta"):
        avt_reset(params, state, mask, 1.0, initial_delta=3.0)


def test_avt_params_fields_and_frozen() -> None:
    params = AVTParams(0, 10, 0.1, 2)
    assert [f.name for f in dataclasses.fields(params)] == [
        "v_min",
        "v_max",
        "delta_min",
        "delta_max",
        "increase_factor",
        "decrease_factor",
        "boost_after_preserve",
        "tolerance",
    ]
    assert isinstance(params.v_min, float)
    avt_track(params, avt_init(params, np.ones(3)), np.ones(3))  # builds the cached tables
    assert params == AVTParams(0.0, 10.0, 0.1, 2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.v_min = 1.0  # type: ignore[misc]


# ---------------------------------------------------------------------------
# Noise (NOTES.md: a sign-based tracker needs Δ_min well below the noise)
# ---------------------------------------------------------------------------


def _settled_rms(params: AVTParams, sigma: float, seed: int) -> tuple[float, float]:
    """RMS error of the AVT and of the raw measurements on v* = 3 + N(0, σ²)."""
    rng = np.random.default_rng(seed)
    channels, settle, steps = 32, 1000, 4000
    state = avt_init(params, np.full(channels, 5.0))
    sq_avt = sq_raw = 0.0
    for k in range(settle + steps):
        meas = 3.0 + sigma * rng.standard_normal(channels)
        state = avt_track(params, state, meas)
        if k >= settle:
            sq_avt += float(np.sum((state.value - 3.0) ** 2))
            sq_raw += float(np.sum((meas - 3.0) ** 2))
    n = channels * steps
    return math.sqrt(sq_avt / n), math.sqrt(sq_raw / n)


def test_noise_small_delta_min_beats_raw() -> None:
    """σ = 0.05, Δ_min = 0.002, Δ_max = 0.02: measured RMS ≈ 0.39σ (raw ≈ 1.00σ).

    Δ_max matters: with Δ_max = 0.5 the doubling on runs of same-sign noise gives
    ≈ 0.70σ, still below the raw noise but not "well below".
    """
    sigma = 0.05
    rms, raw = _settled_rms(AVTParams(0.0, 10.0, 0.002, 0.02), sigma, seed=1)
    assert raw == pytest.approx(sigma, rel=0.02)
    assert rms < 0.5 * sigma
    rms_wide, _ = _settled_rms(AVTParams(0.0, 10.0, 0.002, 0.5), sigma, seed=1)
    assert rms < rms_wide < raw


def test_noise_delta_min_equal_sigma_is_no_better_than_raw() -> None:
    """Δ_min = σ: measured RMS ≈ 2.0σ, worse than the raw measurement (NOTES.md saw
    0.0275 m vs 0.0199 m raw with Δ_min = 0.01 m, σ = 0.02 m)."""
    sigma = 0.05
    rms, raw = _settled_rms(AVTParams(0.0, 10.0, sigma, 10 * sigma), sigma, seed=2)
    assert rms > 0.9 * raw


# ---------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------

_GOOD = dict(v_min=0.0, v_max=10.0, delta_min=0.1, delta_max=2.0)


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        (dict(v_max=0.0), "v_min"),
        (dict(v_min=float("nan")), "v_min"),
        (dict(v_max=float("inf")), "v_max"),
        (dict(delta_min=0.0), "delta_min"),
        (dict(delta_min=-1.0), "delta_min"),
        (dict(delta_min=2.0), "delta_min"),
        (dict(delta_max=float("inf")), "delta_max"),
        (dict(increase_factor=1.0), "increase_factor"),
        (dict(decrease_factor=0.5), "decrease_factor"),
        (dict(decrease_factor=float("nan")), "decrease_factor"),
    ],
)
def test_validation_names_argument(changes: dict[str, float], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        AdaptiveValueTracker(**(_GOOD | changes))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=name):
        AVTParams(**(_GOOD | changes))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        (dict(initial=-0.1), "initial"),
        (dict(initial=float("nan")), "initial"),
        (dict(initial_delta=0.05), "initial_delta"),
        (dict(initial_delta=2.5), "initial_delta"),
    ],
)
def test_scalar_initial_validation(kw: dict[str, float], name: str) -> None:
    with pytest.raises(ValueError, match=f"^{name} must"):
        AdaptiveValueTracker(**_GOOD, **kw)  # type: ignore[arg-type]


def test_tolerance_validation() -> None:
    with pytest.raises(ValueError, match="tolerance"):
        AVTParams(**_GOOD, tolerance=-0.1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="tolerance"):
        AdaptiveValueTracker(**_GOOD).track(1.0, tolerance=-1e-9)  # type: ignore[arg-type]


def test_vectorised_input_validation() -> None:
    params = AVTParams(**_GOOD)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="^initial must"):
        avt_init(params, np.array([1.0, 11.0]))
    with pytest.raises(ValueError, match="^initial must"):
        avt_init(params, np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="initial_delta"):
        avt_init(params, np.ones(2), initial_delta=0.01)
    state = avt_init(params, np.ones((2, 3)))
    with pytest.raises(ValueError, match="feedback"):
        avt_adjust(params, state, np.full((2, 3), 3))
    with pytest.raises(ValueError, match="feedback"):
        avt_adjust(params, state, np.full((2, 3), 1.0))
    with pytest.raises(ValueError, match="feedback must be broadcastable"):
        avt_adjust(params, state, np.ones((4, 3), np.int8))
    with pytest.raises(ValueError, match="measurement"):
        avt_track(params, state, np.ones((3, 2)))
    with pytest.raises(ValueError, match="active"):
        avt_track(params, state, np.ones((2, 3)), active=np.ones((2, 2), bool))
