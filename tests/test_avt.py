"""Tests for the Adaptive Value Tracker (seed paper §4.2, Algorithm 1; NOTES.md).

Families: hand-checked step-rule sequences and properties (bounds, convergence,
tolerance) of the scalar AdaptiveValueTracker; the compiled kernels the engine runs
(avt_start / avt_update / avt_feedback) equal to it bit for bit, with hand values and
convergence of their own; noise behaviour; validation.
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
    AVTRecord,
    Feedback,
    avt_feedback,
    avt_start,
    avt_update,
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
# Compiled kernels (avt_start / avt_update / avt_feedback) == the scalar class
# ---------------------------------------------------------------------------


def _code(t: AdaptiveValueTracker) -> int:
    """The kernels' code of a tracker's last feedback (NO_FEEDBACK before the first)."""
    return NO_FEEDBACK if t.last_feedback is None else int(t.last_feedback)


def _scalar_twin(params: AVTParams, initial: float, initial_delta: float) -> AdaptiveValueTracker:
    return AdaptiveValueTracker(
        params.v_min,
        params.v_max,
        params.delta_min,
        params.delta_max,
        initial=initial,
        initial_delta=initial_delta,
        increase_factor=params.increase_factor,
        decrease_factor=params.decrease_factor,
        boost_after_preserve=params.boost_after_preserve,
    )


def _started_twin(params: AVTParams, reading: float) -> AdaptiveValueTracker:
    """The scalar tracker equivalent to ``avt_start(reading)``: the engine starts a channel at
    v = its first reading clamped to [v_min, v_max], Δ = Δ_min, no feedback yet."""
    return _scalar_twin(params, min(max(reading, params.v_min), params.v_max), params.delta_min)


def _assert_same(state: tuple[float, float, int], t: AdaptiveValueTracker) -> None:
    """Exact equality of (v, Δ, p) (``==``: +0.0 and −0.0 count as equal)."""
    value, delta, last = state
    assert type(value) is float and type(delta) is float and type(last) is int
    assert value == t.value, (value, t.value)
    assert delta == t.delta, (delta, t.delta)
    assert last == _code(t), (last, _code(t))


@st.composite
def _params(draw: st.DrawFn) -> AVTParams:
    cfg = draw(_config())
    tol = draw(st.one_of(st.just(0.0), st.sampled_from([0.5, 1.0, 2.0]), st.floats(0.0, 3.0)))
    return AVTParams(
        **cfg,
        increase_factor=draw(st.floats(1.05, 4.0)),
        decrease_factor=draw(st.floats(1.05, 4.0)),
        boost_after_preserve=draw(st.booleans()),
        tolerance=tol * cfg["delta_min"],
    )


def _readings(value: float, params: AVTParams) -> st.SearchStrategy[float]:
    """A reading for a channel at ``value``: on it, on the band edges and one ulp outside,
    near it (PRESERVE / reversals), or anywhere, outside the search space too."""
    tol = params.tolerance
    width = params.v_max - params.v_min
    return st.one_of(
        st.just(value),
        st.sampled_from(
            [
                value + tol,
                value - tol,
                math.nextafter(value + tol, math.inf),
                math.nextafter(value - tol, -math.inf),
            ]
        ),
        st.floats(value - 5 * params.delta_min, value + 5 * params.delta_min),
        st.floats(params.v_min - width, params.v_max + width),
    )


@settings(max_examples=200, deadline=None)
@given(params=_params(), engine_start=st.booleans(), data=st.data())
def test_kernels_equal_scalar_tracker_bit_for_bit(
    params: AVTParams, engine_start: bool, data: st.DataObject
) -> None:
    """avt_start / avt_update == AdaptiveValueTracker(...).track(reading, tolerance), exactly,
    after every reading: from the engine's start (avt_start of a first reading anywhere, even
    outside [v_min, v_max]) or from any state (v, Δ, no feedback)."""
    ar = params.record()
    lo, hi = params.v_min, params.v_max
    if engine_start:
        first = data.draw(st.floats(lo - (hi - lo), hi + (hi - lo)), label="first reading")
        state = avt_start(first, ar)
        tracker = _started_twin(params, first)
    else:
        value = data.draw(st.floats(lo, hi), label="initial value")
        delta = data.draw(st.floats(params.delta_min, params.delta_max), label="initial delta")
        state = (value, delta, NO_FEEDBACK)
        tracker = _scalar_twin(params, value, delta)
    _assert_same(state, tracker)
    for _ in range(data.draw(st.integers(1, 60), label="readings")):
        reading = data.draw(_readings(state[0], params), label="reading")
        state = avt_update(*state, reading, ar)
        tracker.track(reading, params.tolerance)
        _assert_same(state, tracker)


def test_avt_feedback_codes() -> None:
    """Algorithm 1 with a closed tolerance band: |error| == tol is PRESERVE."""
    meas = [6.0, 5.5, 5.2, 5.0, 4.5, math.nextafter(4.5, 0.0)]
    assert [avt_feedback(5.0, m, 0.5) for m in meas] == [1, 0, 0, 0, 0, -1]
    # tolerance 0: exact Algorithm 1, one ulp either side is a direction.
    meas0 = [math.nextafter(5.0, 9.0), 5.0, math.nextafter(5.0, 0.0)]
    assert [avt_feedback(5.0, m, 0.0) for m in meas0] == [1, 0, -1]
    assert [int(f) for f in (INC, PRE, DEC)] == [1, 0, -1]  # the kernels' codes


def test_avt_start_clamps_and_starts_at_delta_min() -> None:
    ar = AVTParams(0.0, 10.0, 0.1, 2.0).record()
    assert avt_start(3.0, ar) == (3.0, 0.1, NO_FEEDBACK)
    assert avt_start(-5.0, ar) == (0.0, 0.1, NO_FEEDBACK)  # clamped
    assert avt_start(12.0, ar) == (10.0, 0.1, NO_FEEDBACK)
    # First direction keeps Δ = Δ_min, the second one doubles it.
    state = avt_update(*avt_start(3.0, ar), 9.0, ar)
    assert state == (3.1, 0.1, 1)
    assert avt_update(*state, 9.0, ar) == (pytest.approx(3.3, abs=1e-15), 0.2, 1)


def test_avt_update_hand_values_at_delta_max() -> None:
    """Δ = Δ_max = 1 from v = 1, 2.6, …, 9 towards 5: one step of 1 each; a repeated direction
    would double Δ but it stays at Δ_max."""
    ar = AVTParams(0.0, 10.0, 0.01, 1.0).record()
    states = [avt_update(v, 1.0, NO_FEEDBACK, 5.0, ar) for v in np.linspace(1, 9, 6)]
    np.testing.assert_allclose([s[0] for s in states], [2.0, 3.6, 5.2, 4.8, 6.4, 8.0], atol=1e-15)
    assert [s[1:] for s in states] == [(1.0, 1)] * 3 + [(1.0, -1)] * 3
    up = avt_update(*states[0], 9.0, ar)
    down = avt_update(*states[4], 1.0, ar)
    assert up[0] == pytest.approx(3.0, abs=1e-15) and up[1:] == (1.0, 1)
    assert down[0] == pytest.approx(5.4, abs=1e-15) and down[1:] == (1.0, -1)


@settings(max_examples=150, deadline=None)
@given(
    cfg=_config(),
    target_frac=st.floats(0.0, 1.0),
    start_frac=st.floats(0.0, 1.0),
    boost=st.booleans(),
    engine_start=st.booleans(),
)
def test_kernel_converges_on_constant_target(
    cfg: dict[str, float], target_frac: float, start_frac: float, boost: bool, engine_start: bool
) -> None:
    """test_converges_on_constant_target on the kernels, from the engine's start (avt_start:
    Δ = Δ_min) or from Δ = Δ_max: within 2Δ_min of v*, mean |error| ≤ Δ_min over any 4
    steps, Δ ≤ 2Δ_min."""
    lo, hi, dmin = cfg["v_min"], cfg["v_max"], cfg["delta_min"]
    ar = AVTParams(**cfg, boost_after_preserve=boost).record()
    target = lo + target_frac * (hi - lo)
    start = lo + start_frac * (hi - lo)
    state = avt_start(start, ar) if engine_start else (start, cfg["delta_max"], NO_FEEDBACK)
    for _ in range(int(4 * (hi - lo) / cfg["delta_max"]) + 200):
        state = avt_update(*state, target, ar)
    slack = 1e-9 * dmin + 1e-12 * max(abs(lo), abs(hi))
    errors = []
    for _ in range(40):  # and it stays there
        state = avt_update(*state, target, ar)
        errors.append(abs(state[0] - target))
        assert errors[-1] < 2 * dmin + slack
        assert state[1] <= 2 * dmin
    window_means = np.convolve(errors, np.ones(4) / 4, mode="valid")
    assert window_means.max() <= dmin + slack


def test_avt_params_fields_frozen_and_record() -> None:
    params = AVTParams(0, 10, 0.1, 2)
    names = [
        "v_min",
        "v_max",
        "delta_min",
        "delta_max",
        "increase_factor",
        "decrease_factor",
        "boost_after_preserve",
        "tolerance",
    ]
    assert [f.name for f in dataclasses.fields(params)] == names
    assert isinstance(params.v_min, float)
    record = params.record()
    assert isinstance(record, AVTRecord) and list(record._fields) == names
    assert tuple(record) == dataclasses.astuple(params)
    assert [type(x) for x in record] == [float] * 6 + [bool, float]
    assert params == AVTParams(0.0, 10.0, 0.1, 2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.v_min = 1.0  # type: ignore[misc]


# ---------------------------------------------------------------------------
# Noise (NOTES.md: a sign-based tracker needs Δ_min well below the noise)
# ---------------------------------------------------------------------------


def _settled_rms(params: AVTParams, sigma: float, seed: int) -> tuple[float, float]:
    """RMS error of the AVT kernels and of the raw measurements on v* = 3 + N(0, σ²), 32
    channels started at v = 5, Δ = Δ_max."""
    rng = np.random.default_rng(seed)
    ar = params.record()
    channels, settle, steps = 32, 1000, 4000
    states = [(5.0, params.delta_max, NO_FEEDBACK)] * channels
    sq_avt = sq_raw = 0.0
    for k in range(settle + steps):
        meas = 3.0 + sigma * rng.standard_normal(channels)
        states = [avt_update(*s, float(m), ar) for s, m in zip(states, meas, strict=True)]
        if k >= settle:
            sq_avt += sum((s[0] - 3.0) ** 2 for s in states)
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


def test_auto_delta_max_follows_a_range_that_a_fixed_bound_cannot() -> None:
    """estimator.avt.delta_max = "auto": Δ_max = max_rate · Δt per reading. A range growing at
    0.4 m/s read every 0.5 s (0.2 m per reading, as on the libRSF log): with max_rate 0.5 m/s
    the tracker keeps up (its sign feedback saws around the ramp, but its error stays below
    2.5 readings' change once past the start-up); the paper's fixed Δ_max = 0.05 m falls behind by
    0.15 m per reading."""
    from avtflock.estimation import registry
    from avtflock.estimation.avt import AVTFilterParams, avt_channel_start, avt_channel_update
    from avtflock.sensing.ranging import RangeSensorParams

    sensors = RangeSensorParams(noise_std=0.05, max_range=20.0)

    def track(avt: AVTFilterParams) -> float:
        params = {name: cls() for name, cls in registry.sections().items()}
        rec = registry.parameter_record({**params, "avt": avt}, sensors)[0]
        s = np.zeros(3)
        avt_channel_start(s, 1.0, rec)
        worst = 0.0
        for k in range(1, 40):
            v = avt_channel_update(s, 1.0 + 0.2 * k, 0.5, rec)
            if k >= 20:  # after the start-up (Δ doubles from Δ_min: ~7 readings to 0.25 m)
                worst = max(worst, abs(v - (1.0 + 0.2 * k)))
        return worst

    auto = AVTFilterParams(delta_min=0.002, delta_max="auto", max_rate=0.5)
    assert track(auto) <= 2.5 * 0.2
    assert track(AVTFilterParams(delta_min=0.002, delta_max=0.05)) > 5.0  # 39 × 0.15 m behind
