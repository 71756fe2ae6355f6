"""Counter-based noise: statistics, independence of counters, numba twin == NumPy version."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from avtflock.sensing import noise
from avtflock.sim import _loop as compiled


def test_uniform_statistics_and_range():
    u = noise.counter_uniform(noise.stream_key(0), noise.STREAM_DROPOUT, 7, np.arange(200_000), 3)
    assert u.min() >= 0.0 and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 4 * np.sqrt(1 / 12 / u.size)
    counts, _ = np.histogram(u, bins=50, range=(0, 1))
    assert stats.chisquare(counts).pvalue > 1e-4


def test_normal_statistics():
    z = noise.counter_normal(
        noise.stream_key(1), noise.STREAM_RANGE_NOISE, 3, np.arange(200_000), 0
    )
    assert abs(z.mean()) < 4 / np.sqrt(z.size)
    assert abs(z.std() - 1.0) < 0.01
    assert stats.kstest(z, "norm").pvalue > 1e-4


@pytest.mark.parametrize("axis", ["step", "i", "j", "stream", "seed"])
def test_neighbouring_counters_are_uncorrelated(axis):
    n = 100_000
    idx = np.arange(n)
    args = {"seed": 4, "stream": 0, "step": 11, "i": idx, "j": 5}
    a = noise.counter_normal(noise.stream_key(args["seed"]), args["stream"], args["step"], idx, 5)
    shifted = dict(args)
    shifted[axis] = shifted[axis] + 1 if axis != "stream" else 2  # stream 1 is a's partner
    b = noise.counter_normal(
        noise.stream_key(shifted["seed"]),
        shifted["stream"],
        shifted["step"],
        shifted["i"],
        shifted["j"],
    )
    assert abs(np.corrcoef(a, b)[0, 1]) < 5 / np.sqrt(n)


def test_draws_depend_only_on_their_counters():
    key = noise.stream_key(9)
    z, u, g = noise.step_draws(key, 42, 8)
    z_big, u_big, g_big = noise.step_draws(key, 42, 20)
    np.testing.assert_array_equal(z, z_big[:8, :8])  # adding robots does not change old draws
    np.testing.assert_array_equal(u, u_big[:8, :8])
    np.testing.assert_array_equal(g, g_big[:8])
    assert not np.array_equal(z, noise.step_draws(key, 43, 8)[0])


def test_numba_twin_equals_numpy():
    pytest.importorskip("numba")

    key = noise.stream_key(123)
    rng = np.random.default_rng(0)
    for _ in range(200):
        stream = int(rng.integers(0, 6))
        step, i, j = (int(v) for v in rng.integers(0, 10**9, size=3))
        ref_u = float(noise.counter_uniform(key, stream, step, i, j))
        assert compiled.counter_uniform(np.uint64(key), stream, step, i, j) == ref_u
        ref_z = float(noise.counter_normal(key, stream, step, i, j))
        assert compiled.counter_normal(np.uint64(key), stream, step, i, j) == pytest.approx(
            ref_z, rel=1e-14, abs=1e-14
        )


def test_odometry_draws_depend_only_on_seed_step_and_robot():
    """Robot i's odometry noise at step k is the same whatever N (and so whatever estimator
    or backend asks for it), differs between steps and between v and ω, and is N(0, 1)."""
    from avtflock.sensing.noise import odometry_draws, stream_key

    key = stream_key(3)
    small, large = odometry_draws(key, 17, 4), odometry_draws(key, 17, 50)
    np.testing.assert_array_equal(small, large[:4])
    assert not np.array_equal(odometry_draws(key, 18, 4), small)
    assert not np.array_equal(small[:, 0], small[:, 1])
    z = np.concatenate([odometry_draws(key, k, 200).ravel() for k in range(100)])
    assert abs(z.mean()) < 0.02 and abs(z.std() - 1.0) < 0.02
