"""Tests for avtflock.estimation.multilateration (paper eq. 18-20, NOTES.md §3): the compiled
kernels behind multilaterate / multilaterate_batch / multilateration_condition /
refine_positions / range_residual_cost against numpy.linalg.lstsq, NumPy's SVD condition number
and scipy.optimize.least_squares, plus hand values, properties and input checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from avtflock.estimation.multilateration import (
    DegenerateGeometryError,
    multilaterate,
    multilaterate_batch,
    multilateration_condition,
    range_residual_cost,
    refine_positions,
)

coord = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)


def true_ranges(anchors: np.ndarray, point: np.ndarray) -> np.ndarray:
    return np.linalg.norm(anchors - point, axis=1)


@st.composite
def scenes(draw: st.DrawFn, min_m: int = 3, max_m: int = 8) -> tuple[np.ndarray, np.ndarray]:
    m = draw(st.integers(min_m, max_m))
    anchors = draw(arrays(float, (m, 2), elements=coord))
    point = draw(arrays(float, (2,), elements=coord))
    return anchors, point


def scene_scale(anchors: np.ndarray, point: np.ndarray) -> float:
    return max(1.0, float(np.max(np.abs(np.vstack([anchors, point])))))


def well_spread(anchors: np.ndarray, point: np.ndarray) -> bool:
    """Anchors spread over at least 1e-3 of the scene: otherwise Y of eq. (20) is a difference
    of nearly equal squared ranges and loses all its digits, whatever cond(X) (hypothesis found
    anchors 1e-119 apart with the point 1 m away). X's condition number is scale-invariant and
    cannot see this."""
    spread = float(np.ptp(anchors, axis=0).max())
    return spread >= 1e-3 * scene_scale(anchors, point)


def solve_unshifted(anchors: np.ndarray, ranges: np.ndarray, *, seed_sign: bool) -> np.ndarray:
    """Eq. (18)-(20) literally, in raw coordinates; ``seed_sign`` uses the seed's printed signs."""
    (x1, y1), d1 = anchors[0], ranges[0]
    xi, yi, di = anchors[1:, 0], anchors[1:, 1], ranges[1:]
    x = np.column_stack([2 * (x1 - xi), 2 * (y1 - yi)])
    if seed_sign:
        delta = x1**2 + y1**2 + d1**2
        y = delta - xi**2 - yi**2 - di**2
    else:
        delta = x1**2 + y1**2 - d1**2
        y = delta - xi**2 - yi**2 + di**2
    return np.linalg.lstsq(x, y, rcond=None)[0]


def eq18_system(anchors: np.ndarray, ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """X, Y of eq. (18)-(20) (NOTES.md signs) in coordinates shifted to the first anchor:
    |p − a_j|² − |p − a_1|² = d_j² − d_1² gives −2 s_j · (p − a_1) = d_j² − d_1² − |s_j|²,
    s_j = a_j − a_1."""
    s = anchors[1:] - anchors[0]
    return -2.0 * s, ranges[1:] ** 2 - ranges[0] ** 2 - np.sum(s**2, axis=1)


# --- hand-checked values ---------------------------------------------------------------------


def test_hand_checked_right_triangle() -> None:
    # X = [[-8, 0], [0, -8]]; d^2 = (5, 13, 5); Y = (-5 - 16 + 13, -5 - 16 + 5) = (-8, -16).
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]])
    ranges = np.sqrt([5.0, 13.0, 5.0])
    np.testing.assert_allclose(multilaterate(anchors, ranges), [1.0, 2.0], rtol=0, atol=1e-14)


def test_condition_hand_checked() -> None:
    # X rows (-8, 0), (0, -8): cond 1. X rows (-2, 0), (0, -8): cond 4.
    assert multilateration_condition(np.array([[0, 0], [4, 0], [0, 4.0]])) == pytest.approx(1.0)
    assert multilateration_condition(np.array([[0, 0], [1, 0], [0, 4.0]])) == pytest.approx(4.0)
    assert multilateration_condition(np.array([[0, 0], [1, 0.0]])) == np.inf
    assert multilateration_condition(np.array([[0, 0], [1, 1], [2, 2.0]])) > 1e12


def test_seed_paper_sign_gives_wrong_point() -> None:
    """Documents NOTES.md §3: the seed's printed signs of d^2 are wrong."""
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]])
    point = np.array([1.0, 2.0])
    ranges = true_ranges(anchors, point)
    wrong = solve_unshifted(anchors, ranges, seed_sign=True)
    right = solve_unshifted(anchors, ranges, seed_sign=False)
    np.testing.assert_allclose(right, point, atol=1e-12)
    assert np.linalg.norm(wrong - point) > 1.0
    # Seed signs: delta = 0 + 0 + 5 = 5, Y = (5 - 16 - 13, 5 - 16 - 5) = (-24, -16),
    # X = diag(-8, -8), so b = (3, 2) instead of (1, 2).
    np.testing.assert_allclose(wrong, [3.0, 2.0], atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(scenes())
def test_origin_shift_is_same_solution(scene: tuple[np.ndarray, np.ndarray]) -> None:
    anchors, point = scene
    assume(multilateration_condition(anchors) < 1e3)
    assume(well_spread(anchors, point))
    ranges = true_ranges(anchors, point)
    scale = scene_scale(anchors, point)
    shifted = multilaterate(anchors, ranges)
    raw = solve_unshifted(anchors, ranges, seed_sign=False)
    np.testing.assert_allclose(shifted, raw, rtol=0, atol=1e-7 * scale)


# --- properties ------------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    scenes(), arrays(float, (8,), elements=st.floats(-1.0, 1.0)), st.sampled_from([1e-3, 0.1, 3.0])
)
def test_noisy_ranges_equal_numpy_lstsq(scene, noise, sigma) -> None:
    """With noise (a least-squares residual), multilaterate == numpy.linalg.lstsq (SVD) on the
    eq. (18)-(20) system, to the perturbation bound of a backward-stable solver: ε·cond(X)²
    times the scene size, times scale / spread for the cancellation in Y."""
    anchors, point = scene
    assume(multilateration_condition(anchors) < 1e3)
    assume(well_spread(anchors, point))
    ranges = np.abs(true_ranges(anchors, point) + sigma * noise[: len(anchors)])
    x, y = eq18_system(anchors, ranges)
    want = np.linalg.lstsq(x, y, rcond=None)[0] + anchors[0]
    cond = np.linalg.cond(x)
    scale = scene_scale(anchors, point)
    spread = float(np.ptp(anchors, axis=0).max())
    got = multilaterate(anchors, ranges)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * cond**2 * scale**2 / spread)


@settings(max_examples=300, deadline=None)
@given(scenes())
def test_condition_equals_numpy_svd(scene) -> None:
    """multilateration_condition == numpy.linalg.cond(X) (ratio of X's singular values by SVD),
    to ε·cond; near-singular X (cond > 1e10 by SVD) is reported as ≥ 1e9."""
    anchors, _ = scene
    x, _ = eq18_system(anchors, np.zeros(len(anchors)))
    want = np.linalg.cond(x)
    got = multilateration_condition(anchors)
    if float(np.ptp(anchors, axis=0).max()) < 1e-150:
        # anchors closer than 1e-150 m: X's squared entries underflow, counted as coincident
        # (hypothesis found 2.2e-311 apart)
        assert got == math.inf
        return
    if not want < 1e10:
        assert got >= 1e9
        return
    assert got == pytest.approx(want, rel=1e-12 * want)


@settings(max_examples=200, deadline=None)
@given(scenes())
def test_noise_free_ranges_give_exact_point(scene: tuple[np.ndarray, np.ndarray]) -> None:
    anchors, point = scene
    assume(multilateration_condition(anchors) < 1e3)
    assume(well_spread(anchors, point))
    estimate = multilaterate(anchors, true_ranges(anchors, point))
    assert np.linalg.norm(estimate - point) <= 1e-7 * scene_scale(anchors, point)


def test_exact_far_from_origin() -> None:
    # The origin shift keeps accuracy when the scene sits far from the origin.
    offset = np.array([1e6, -2e6])
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [3.0, 5.0]]) + offset
    point = np.array([1.0, 2.0]) + offset
    estimate = multilaterate(anchors, true_ranges(anchors, point))
    np.testing.assert_allclose(estimate, point, rtol=0, atol=1e-6)


@settings(max_examples=100, deadline=None)
@given(scenes(), st.randoms(use_true_random=False))
def test_permutation_invariance(scene: tuple[np.ndarray, np.ndarray], rnd) -> None:
    anchors, point = scene
    perm = np.array(rnd.sample(range(len(anchors)), len(anchors)))
    assume(multilateration_condition(anchors) < 1e3)
    assume(multilateration_condition(anchors[perm]) < 1e3)
    assume(well_spread(anchors, point))
    ranges = true_ranges(anchors, point)
    a = multilaterate(anchors, ranges)
    b = multilaterate(anchors[perm], ranges[perm])
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-7 * scene_scale(anchors, point))


@pytest.mark.parametrize(
    "anchors",
    [
        np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]),
        np.array([[0.0, 0.0], [1.0, 1.0], [3.0, 3.0], [-2.0, -2.0]]),
        np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]),  # coincident
        np.array([[0.0, 0.0], [1.0, 1e-9], [2.0, 0.0]]),  # within 1e-9 of a line
        np.array([[0.0, 0.0], [1.0, 0.0], [2.0, -1e-9], [3.0, 1e-9]]),
    ],
)
def test_collinear_anchors_raise(anchors: np.ndarray) -> None:
    ranges = true_ranges(anchors, np.array([0.5, 2.0]))
    with pytest.raises(DegenerateGeometryError, match="collinear: condition number"):
        multilaterate(anchors, ranges)


def test_collinear_message_format() -> None:
    anchors = np.array([[0.0, 0.0], [1.0, 1e-9], [2.0, 0.0]])
    with pytest.raises(DegenerateGeometryError, match=r"e\+0\d > max_condition 1e\+06"):
        multilaterate(anchors, np.ones(3))


@settings(max_examples=100, deadline=None)
@given(
    arrays(float, (2,), elements=coord),
    arrays(float, (2,), elements=st.floats(-1, 1)),
    arrays(float, (5,), elements=st.floats(-30, 30)),
    st.floats(0.0, 1e-9),
)
def test_near_collinear_random_raise(p0, direction, ts, eps) -> None:
    norm = np.linalg.norm(direction)
    assume(norm > 0.1 and np.ptp(ts) > 1.0)
    u = direction / norm
    normal = np.array([-u[1], u[0]])
    wiggle = eps * np.array([0.0, 1.0, -1.0, 0.5, 0.0])
    anchors = p0 + ts[:, None] * u + wiggle[:, None] * normal
    with pytest.raises(DegenerateGeometryError):
        multilaterate(anchors, np.ones(5))


def test_max_condition_threshold_is_used() -> None:
    anchors = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 4.0]])  # cond exactly 4
    ranges = true_ranges(anchors, np.array([0.3, 0.7]))
    np.testing.assert_allclose(multilaterate(anchors, ranges, max_condition=5.0), [0.3, 0.7])
    with pytest.raises(DegenerateGeometryError, match="max_condition 3e\\+00"):
        multilaterate(anchors, ranges, max_condition=3.0)


@pytest.mark.parametrize("m", [0, 1, 2])
def test_too_few_anchors_raise(m: int) -> None:
    anchors = np.array([[0.0, 0.0], [1.0, 0.0]])[:m]
    with pytest.raises(
        DegenerateGeometryError, match=f"need at least 3 anchors to fix a 2-D position, got {m}"
    ):
        multilaterate(anchors.reshape(m, 2), np.ones(m))


def test_degenerate_is_value_error() -> None:
    assert issubclass(DegenerateGeometryError, ValueError)


@pytest.mark.parametrize(
    ("anchors", "ranges", "match"),
    [
        (np.zeros((3, 3)), np.ones(3), "anchors must have shape"),
        (np.zeros(6), np.ones(3), "anchors must have shape"),
        (np.eye(3, 2), np.ones(4), "ranges must have shape"),
        (np.eye(3, 2), np.ones((3, 1)), "ranges must have shape"),
        (np.array([[0, 0], [1, 0], [0, np.nan]]), np.ones(3), "anchors must be finite"),
        (np.eye(3, 2), np.array([1.0, np.inf, 1.0]), "ranges must be finite and >= 0"),
        (np.eye(3, 2), np.array([1.0, -0.1, 1.0]), "ranges must be finite and >= 0"),
    ],
)
def test_invalid_inputs(anchors, ranges, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        multilaterate(anchors, ranges)


@pytest.mark.parametrize("bad", [0.5, 0.0, -1.0, np.inf, np.nan])
def test_invalid_max_condition(bad: float) -> None:
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]])
    with pytest.raises(ValueError, match="max_condition must be"):
        multilaterate(anchors, np.ones(3), max_condition=bad)
    with pytest.raises(ValueError, match="max_condition must be"):
        multilaterate_batch(anchors, np.ones((1, 3)), np.ones((1, 3), bool), max_condition=bad)


def test_noise_error_scales_linearly() -> None:
    rng = np.random.default_rng(1)
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0], [2.0, -1.0]])
    point = np.array([1.3, 2.1])
    ranges = true_ranges(anchors, point)
    direction = rng.standard_normal(len(anchors))
    errors = {}
    for sigma in (1e-2, 1e-4, 1e-6):
        estimate = multilaterate(anchors, ranges + sigma * direction)
        errors[sigma] = np.linalg.norm(estimate - point)
    # First-order perturbation: error / sigma tends to a constant; small noise, small error.
    assert errors[1e-6] > 0
    assert errors[1e-4] / 1e-4 == pytest.approx(errors[1e-6] / 1e-6, rel=1e-3)
    assert errors[1e-2] / 1e-2 == pytest.approx(errors[1e-6] / 1e-6, rel=5e-2)
    assert errors[1e-2] < 10 * 1e-2 * np.linalg.norm(direction)


def test_noise_error_statistics_small() -> None:
    rng = np.random.default_rng(2)
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0]])
    point = np.array([1.5, 2.5])
    ranges = true_ranges(anchors, point)
    sigma = 0.01
    n = 2000
    noisy = ranges + sigma * rng.standard_normal((n, len(anchors)))
    est, ok = multilaterate_batch(anchors, noisy, np.ones_like(noisy, dtype=bool))
    assert ok.all()
    rms = np.sqrt(np.mean(np.sum((est - point) ** 2, axis=1)))
    assert 0.1 * sigma < rms < 5 * sigma


# --- batch vs scalar -------------------------------------------------------------------------


@st.composite
def batch_problems(draw: st.DrawFn):
    m = draw(st.integers(0, 7))
    n = draw(st.integers(0, 12))
    anchors = draw(arrays(float, (m, 2), elements=coord))
    points = draw(arrays(float, (n, 2), elements=coord))
    valid = draw(arrays(bool, (n, m)))
    noise = draw(arrays(float, (n, m), elements=st.floats(-0.1, 0.1)))
    return anchors, points, valid, noise


@settings(max_examples=200, deadline=None)
@given(batch_problems())
def test_batch_matches_scalar(problem) -> None:
    anchors, points, valid, noise = problem
    n, m = valid.shape
    ranges = np.linalg.norm(points[:, None, :] - anchors[None, :, :], axis=2) if m else noise
    ranges = np.abs(ranges + noise)
    ranges_nan = np.where(valid, ranges, np.nan)  # NaN must not poison valid entries
    max_condition = 1e4
    positions, ok = multilaterate_batch(anchors, ranges_nan, valid, max_condition=max_condition)
    assert positions.shape == (n, 2)
    assert ok.shape == (n,) and ok.dtype == np.bool_
    for i in range(n):
        sub = anchors[valid[i]]
        cond = multilateration_condition(sub)
        # Skip rows whose condition number sits on the threshold within rounding.
        if abs(cond / max_condition - 1.0) < 1e-6:
            continue
        try:
            expected = multilaterate(sub, ranges[i, valid[i]], max_condition=max_condition)
        except DegenerateGeometryError:
            assert not ok[i]
            assert np.all(np.isnan(positions[i]))
            continue
        assert ok[i]
        scale = scene_scale(sub, expected)
        np.testing.assert_allclose(positions[i], expected, rtol=0, atol=1e-9 * scale * cond)


def test_batch_hand_checked_with_masks() -> None:
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0], [8.0, 0.0]])
    points = np.array([[1.0, 2.0], [3.0, 1.0], [2.0, 2.0], [0.5, 0.5]])
    ranges = np.linalg.norm(points[:, None, :] - anchors[None, :, :], axis=2)
    valid = np.array(
        [
            [True, True, True, False, False],
            [False, True, True, True, False],  # reference is anchor 1, not 0
            [True, True, False, False, False],  # too few anchors
            [True, True, False, False, True],  # collinear
        ]
    )
    ranges = np.where(valid, ranges, np.nan)
    positions, ok = multilaterate_batch(anchors, ranges, valid)
    np.testing.assert_array_equal(ok, [True, True, False, False])
    np.testing.assert_allclose(positions[:2], points[:2], atol=1e-12)
    assert np.all(np.isnan(positions[2:]))


def test_batch_invalid_ranges_are_ignored_even_if_garbage() -> None:
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0]])
    point = np.array([1.0, 2.0])
    ranges = true_ranges(anchors, point)[None, :].repeat(3, axis=0)
    ranges[0, 3] = np.nan
    ranges[1, 3] = -5.0
    ranges[2, 3] = np.inf
    valid = np.array([[True, True, True, False]] * 3)
    positions, ok = multilaterate_batch(anchors, ranges, valid)
    assert ok.all()
    np.testing.assert_allclose(positions, np.tile(point, (3, 1)), atol=1e-12)


@pytest.mark.parametrize(
    ("ranges", "valid", "match"),
    [
        (np.ones((2, 4)), np.ones((2, 4), bool), "ranges must have shape"),
        (np.ones(3), np.ones(3, bool), "ranges must have shape"),
        (np.ones((2, 3)), np.ones((2, 2), bool), "valid must have the same shape"),
        (np.ones((2, 3)), np.ones((2, 3)), "valid must be a boolean array"),
        (np.array([[1, np.nan, 1], [1, 1, 1]]), np.ones((2, 3), bool), "finite wherever"),
        (np.array([[1, -1, 1], [1, 1, 1]]), np.ones((2, 3), bool), ">= 0 wherever"),
    ],
)
def test_batch_invalid_inputs(ranges, valid, match: str) -> None:
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]])
    with pytest.raises(ValueError, match=match):
        multilaterate_batch(anchors, ranges, valid)


def test_batch_empty_and_too_few_anchor_columns() -> None:
    positions, ok = multilaterate_batch(np.zeros((3, 2)), np.zeros((0, 3)), np.zeros((0, 3), bool))
    assert positions.shape == (0, 2) and ok.shape == (0,)
    positions, ok = multilaterate_batch(np.eye(2), np.ones((4, 2)), np.ones((4, 2), bool))
    assert positions.shape == (4, 2) and not ok.any() and np.isnan(positions).all()


# --- Gauss–Newton / Huber refinement (refine_positions) ----------------------------------


def _refine_problem(seed: int, outlier: float = 0.0):
    from avtflock.estimation.multilateration import multilaterate_batch

    rng = np.random.default_rng(seed)
    anchors = rng.uniform(-4.0, 4.0, size=(6, 2))
    truth = rng.uniform(-1.0, 1.0, size=2)
    ranges = np.linalg.norm(anchors - truth, axis=1) + 0.05 * rng.standard_normal(6)
    ranges[0] += outlier
    valid = np.ones((1, 6), dtype=bool)
    start, ok = multilaterate_batch(anchors, ranges[None], valid, max_condition=1e6, check=False)
    return anchors, truth, ranges, valid, start, bool(ok[0])


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(
    ("loss", "scale", "outlier"),
    [("linear", None, 0.0), ("huber", 0.05, 1.0), ("huber", 0.3, 1.0)],
)
def test_refinement_finds_scipy_least_squares_minimiser(seed, loss, scale, outlier):
    """The Gauss–Newton / IRLS kernel (refine_row) converges to scipy.optimize.least_squares'
    minimiser of Σ ρ(‖x − a_j‖ − r_j) (plain or Huber loss with f_scale = huber_scale), and
    range_residual_cost is scipy's cost there (0.5 Σ ρ of scipy's loss, scaled by f_scale²)."""
    from scipy.optimize import least_squares

    from avtflock.estimation.multilateration import refine_positions

    anchors, _, ranges, valid, start, ok = _refine_problem(seed, outlier)
    assert ok
    mine = refine_positions(start, anchors, ranges[None], valid, iterations=60, huber_scale=scale)
    ref = least_squares(
        lambda x: np.linalg.norm(anchors - x, axis=1) - ranges,
        start[0], loss=loss, f_scale=scale or 1.0, xtol=1e-14, ftol=1e-14, gtol=1e-14,
    )  # fmt: skip
    np.testing.assert_allclose(mine[0], ref.x, atol=1e-7)
    at_ref = range_residual_cost(ref.x[None], anchors, ranges[None], valid, scale)[0]
    assert at_ref == pytest.approx(ref.cost, rel=1e-12)
    assert range_residual_cost(mine, anchors, ranges[None], valid, scale)[0] <= ref.cost * (
        1 + 1e-9
    )


@pytest.mark.parametrize(("loss", "scale"), [("linear", None), ("huber", 0.05), ("huber", 0.3)])
def test_refinement_rows_masks_and_per_robot_anchors_equal_scipy(loss, scale):
    """refine_positions over rows with their own anchors (N, M, 2) and validity masks (invalid
    ranges NaN: ignored) == scipy.optimize.least_squares on each row's valid anchors; a row
    with a NaN position comes back as it is."""
    from scipy.optimize import least_squares

    rng = np.random.default_rng(9)
    n, m = 8, 7
    anchors = rng.uniform(-4.0, 4.0, size=(n, m, 2))
    truth = rng.uniform(-1.0, 1.0, size=(n, 2))
    ranges = np.linalg.norm(anchors - truth[:, None, :], axis=-1)
    ranges += 0.05 * rng.standard_normal((n, m))
    ranges[:, 0] += 1.0  # an outlier in every row
    valid = rng.random((n, m)) < 0.6
    valid[:, :4] = True
    start = truth + 0.1 * rng.standard_normal((n, 2))
    start[3] = np.nan
    got = refine_positions(
        start, anchors, np.where(valid, ranges, np.nan), valid, iterations=60, huber_scale=scale
    )
    assert np.isnan(got[3]).all()
    for i in set(range(n)) - {3}:
        a, r = anchors[i, valid[i]], ranges[i, valid[i]]
        ref = least_squares(
            lambda x, a=a, r=r: np.linalg.norm(a - x, axis=1) - r,
            start[i], loss=loss, f_scale=scale or 1.0, xtol=1e-14, ftol=1e-14, gtol=1e-14,
        )  # fmt: skip
        np.testing.assert_allclose(got[i], ref.x, atol=1e-7, err_msg=str(i))


@settings(max_examples=100, deadline=None)
@given(
    arrays(float, (4, 5, 2), elements=coord),
    arrays(float, (4, 2), elements=coord),
    arrays(float, (4, 5), elements=st.floats(0.0, 100.0)),
    arrays(bool, (4, 5)),
    st.one_of(st.none(), st.floats(1e-3, 10.0)),
)
def test_residual_cost_equals_numpy(anchors, positions, ranges, valid, scale):
    """range_residual_cost == Σ over the valid anchors of ρ(‖x − a_j‖ − r_j) written with
    NumPy: e²/2, or Huber's e²/2 for |e| ≤ s and s(|e| − s/2) beyond; per-robot (N, M, 2) or
    shared (M, 2) anchors; invalid ranges (NaN here) ignored."""

    def want(a: np.ndarray) -> np.ndarray:
        e = np.linalg.norm(positions[:, None, :] - a, axis=-1) - ranges
        rho = 0.5 * e**2
        if scale is not None:
            rho = np.where(np.abs(e) <= scale, rho, scale * (np.abs(e) - 0.5 * scale))
        return np.sum(np.where(valid, rho, 0.0), axis=1)

    masked = np.where(valid, ranges, np.nan)
    got = range_residual_cost(positions, anchors, masked, valid, scale)
    np.testing.assert_allclose(got, want(anchors), rtol=1e-12, atol=1e-12)
    shared = range_residual_cost(positions, anchors[0], masked, valid, scale)
    np.testing.assert_allclose(shared, want(anchors[0][None]), rtol=1e-12, atol=1e-12)


def test_refinement_keeps_noise_free_exact_point_and_helps_with_an_outlier():
    from avtflock.estimation.multilateration import refine_positions

    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0]])
    truth = np.array([1.0, 2.5])
    exact = np.linalg.norm(anchors - truth, axis=1)
    valid = np.ones((1, 4), dtype=bool)
    np.testing.assert_allclose(
        refine_positions(truth[None], anchors, exact[None], valid, iterations=5), [truth],
        atol=1e-12,
    )  # fmt: skip
    errs = {}
    for scale in (None, 0.05):
        errs[scale] = []
        for seed in range(20):
            a, t, r, v, start, ok = _refine_problem(seed, outlier=1.0)
            if ok:
                x = refine_positions(start, a, r[None], v, iterations=20, huber_scale=scale)
                errs[scale].append(np.linalg.norm(x[0] - t))
    assert np.median(errs[0.05]) < np.median(errs[None])  # Huber resists the 1 m outlier


def test_refinement_rejects_bad_arguments():
    from avtflock.estimation.multilateration import refine_positions

    with pytest.raises(ValueError, match="iterations"):
        refine_positions(np.zeros((1, 2)), np.zeros((3, 2)), np.ones((1, 3)),
                         np.ones((1, 3), bool), iterations=0)  # fmt: skip
    with pytest.raises(ValueError, match="huber_scale"):
        refine_positions(np.zeros((1, 2)), np.zeros((3, 2)), np.ones((1, 3)),
                         np.ones((1, 3), bool), huber_scale=0.0)  # fmt: skip


def test_refinement_never_raises_the_cost_on_near_collinear_anchors():
    """Undamped Gauss–Newton can jump across a line of anchors; with step halving the refined
    cost is never above the linear solution's (3 anchors within ±3 cm of a line, the robot
    5–50 cm off it: the reviewer's adversarial family)."""
    from avtflock.estimation.multilateration import (
        multilaterate_batch,
        range_residual_cost,
        refine_positions,
    )

    rng = np.random.default_rng(5)
    n = 3000
    x_line = rng.uniform(-2.0, 2.0, size=(n, 3))
    anchors = np.stack([x_line, rng.uniform(-0.03, 0.03, size=(n, 3))], axis=-1)
    truth = np.column_stack(
        [rng.uniform(-1, 1, n), rng.choice([-1, 1], n) * rng.uniform(0.05, 0.5, n)]
    )
    ranges = np.linalg.norm(anchors - truth[:, None, :], axis=-1) + 0.05 * rng.standard_normal(
        (n, 3)
    )
    valid = np.ones((n, 3), dtype=bool)
    start = np.empty((n, 2))
    ok = np.zeros(n, dtype=bool)
    for k in range(n):  # per-robot anchors: one problem at a time
        start[k], ok[k] = multilaterate_batch(anchors[k], ranges[k : k + 1], valid[k : k + 1],
                                              max_condition=1e3, check=False)  # fmt: skip
    assert ok.sum() > 500
    s, a, r, v = start[ok], anchors[ok], ranges[ok], valid[ok]
    for scale in (None, 0.05):
        refined = refine_positions(s, a, r, v, iterations=5, huber_scale=scale)
        before = range_residual_cost(s, a, r, v, scale)
        after = range_residual_cost(refined, a, r, v, scale)
        assert np.all(after <= before * (1 + 1e-9) + 1e-15)
        assert np.mean(after < before * (1 - 1e-6)) > 0.5  # and it does improve most of them


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-1e3, 1e3, allow_nan=False),
    st.floats(-1e3, 1e3, allow_nan=False),
    st.floats(-1e3, 1e3, allow_nan=False),
)
def test_triangular_singular_values_equal_numpy_svd(f, g, h) -> None:
    """(s_max, s_min) of [[f, g], [0, h]] == numpy's SVD to a few ulps of s_max, also when the
    two are nearly equal (where the closed form from RᵀR's eigenvalues loses half its digits;
    hypothesis found a cond of 1.0000116 that it got wrong by 3e-12)."""
    from avtflock.estimation.multilateration import triangular_singular_values

    want = np.linalg.svd(np.array([[f, g], [0.0, h]]), compute_uv=False)
    got = triangular_singular_values(f, g, h)
    scale = max(want[0], 1e-300)
    assert got[0] == pytest.approx(want[0], rel=1e-14, abs=1e-300)
    assert abs(got[1] - want[1]) <= 1e-14 * scale


def test_condition_of_nearly_orthogonal_anchors_is_accurate() -> None:
    anchors = np.array([[5.25, 5.25], [0.0, 5.25], [5.25, 6.103515625e-05]])
    x, _ = eq18_system(anchors, np.zeros(3))
    assert multilateration_condition(anchors) == pytest.approx(np.linalg.cond(x), rel=1e-14)
