"""Counter-based noise: an independent pure-Python SplitMix64, statistics, independence of
neighbouring counters, draws that are pure functions of their counters."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from avtflock.sensing import noise

N_DRAWS = 20_000

# ---------------------------------------------------------------------------
# Reference: SplitMix64 on Python ints (Steele, Lea & Flood 2014), written out here
# ---------------------------------------------------------------------------

MASK = (1 << 64) - 1
REF_GOLDEN = 0x9E3779B97F4A7C15
REF_MIX_1 = 0xBF58476D1CE4E5B9
REF_MIX_2 = 0x94D049BB133111EB


def _ref_mix(z: int) -> int:
    z &= MASK
    z ^= z >> 30
    z = (z * REF_MIX_1) & MASK
    z ^= z >> 27
    z = (z * REF_MIX_2) & MASK
    return z ^ (z >> 31)


def _ref_bits(key: int, stream: int, step: int, i: int, j: int) -> int:
    """Four rounds, one per counter: stream (xor into the key), then step, i, j (added)."""
    h = _ref_mix(key ^ ((stream * REF_GOLDEN) & MASK))
    h = _ref_mix(h + step * REF_GOLDEN)
    h = _ref_mix(h + i * REF_GOLDEN)
    return _ref_mix(h + j * REF_GOLDEN)


def _ref_uniform(key: int, stream: int, step: int, i: int, j: int) -> float:
    return (_ref_bits(key, stream, step, i, j) >> 11) / 2**53


def _ref_normal(key: int, stream: int, step: int, i: int, j: int) -> float:
    u1 = _ref_uniform(key, stream, step, i, j)
    u2 = _ref_uniform(key, stream + 1, step, i, j)
    return math.sqrt(-2.0 * math.log1p(-u1)) * math.cos(2.0 * math.pi * u2)


def _uniforms(key: int, stream: int, step: int, j: int, n: int = N_DRAWS) -> np.ndarray:
    k = np.uint64(key)
    return np.fromiter((noise.counter_uniform(k, stream, step, i, j) for i in range(n)), float, n)


def _normals(key: int, stream: int, step: int, j: int, n: int = N_DRAWS) -> np.ndarray:
    k = np.uint64(key)
    return np.fromiter((noise.counter_normal(k, stream, step, i, j) for i in range(n)), float, n)


def test_reference_is_splitmix64() -> None:
    # SplitMix64 seeded with 0 outputs mix(γ), mix(2γ), mix(3γ): the published sequence
    # 0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F
    assert _ref_mix(REF_GOLDEN) == 0xE220A8397B1DCDAF
    assert _ref_mix(2 * REF_GOLDEN) == 0x6E789E6AA1B965F4
    assert _ref_mix(3 * REF_GOLDEN) == 0x06C45D188009454F
    # the module's constants are the published ones
    assert (int(noise.GOLDEN), int(noise.MIX_1), int(noise.MIX_2)) == (
        REF_GOLDEN,
        REF_MIX_1,
        REF_MIX_2,
    )


@pytest.mark.parametrize("seed", [0, 123, 2**40 + 7])
def test_kernels_match_pure_python_splitmix64(seed: int) -> None:
    key = noise.stream_key(seed)
    assert 0 <= key <= MASK
    rng = np.random.default_rng(seed % 1000)
    cases = [(0, 0, 0, 0), (8, 2**31 - 1, 2**20, 2**20)]
    cases += [
        (int(rng.integers(0, 9)), *(int(v) for v in rng.integers(0, 10**9, size=3)))
        for _ in range(200)
    ]
    for stream, step, i, j in cases:
        bits = noise.counter_bits(np.uint64(key), stream, step, i, j)
        assert int(bits) == _ref_bits(key, stream, step, i, j)
        u = noise.counter_uniform(np.uint64(key), stream, step, i, j)
        assert u == _ref_uniform(key, stream, step, i, j)  # exact: 53 bits / 2**53
        assert 0.0 <= u < 1.0
        z = noise.counter_normal(np.uint64(key), stream, step, i, j)
        assert z == pytest.approx(_ref_normal(key, stream, step, i, j), rel=1e-14, abs=1e-14)


def test_stream_key_deterministic_and_seed_dependent() -> None:
    assert noise.stream_key(5) == noise.stream_key(5)
    keys = {noise.stream_key(s) for s in range(50)}
    assert len(keys) == 50


def test_uniform_statistics_and_range() -> None:
    u = _uniforms(noise.stream_key(0), noise.STREAM_DROPOUT, 7, 3)
    assert u.min() >= 0.0 and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 4 * np.sqrt(1 / 12 / u.size)
    counts, _ = np.histogram(u, bins=50, range=(0, 1))
    assert stats.chisquare(counts).pvalue > 1e-4


def test_normal_statistics() -> None:
    z = _normals(noise.stream_key(1), noise.STREAM_RANGE_NOISE, 3, 0)
    assert abs(z.mean()) < 4 / np.sqrt(z.size)
    # the sample std has standard error ≈ 1/√(2n): 6 standard errors (0.01 at n = 200 000)
    assert abs(z.std() - 1.0) < 6 / np.sqrt(2 * z.size)
    assert stats.kstest(z, "norm").pvalue > 1e-4


@pytest.mark.parametrize("axis", ["step", "i", "j", "stream", "seed"])
def test_neighbouring_counters_are_uncorrelated(axis: str) -> None:
    n = N_DRAWS
    base = {"seed": 4, "stream": 0, "step": 11, "j": 5}
    shifted = dict(base)
    if axis == "stream":
        shifted["stream"] = 2  # stream 1 is the partner of stream 0 in a normal draw
    elif axis != "i":
        shifted[axis] += 1
    a = _normals(noise.stream_key(base["seed"]), base["stream"], base["step"], base["j"], n)
    if axis == "i":
        b = _normals(noise.stream_key(4), 0, 11, 5, n + 1)[1:]
    else:
        b = _normals(
            noise.stream_key(shifted["seed"]), shifted["stream"], shifted["step"], shifted["j"], n
        )
    assert abs(np.corrcoef(a, b)[0, 1]) < 5 / np.sqrt(n)


def test_draws_are_pure_functions_of_their_counters() -> None:
    """A draw depends on (key, stream, step, i, j) only: not on which draws came before it,
    nor on how many there are (adding robots does not change old draws)."""
    key = np.uint64(noise.stream_key(9))
    counters = [
        (s, k, i, j) for s in (0, 2, 3) for k in (42, 43) for i in range(6) for j in range(6)
    ]
    forward = [noise.counter_normal(key, *c) for c in counters]
    order = np.random.default_rng(0).permutation(len(counters))
    shuffled = {int(m): noise.counter_normal(key, *counters[m]) for m in order}
    assert forward == [shuffled[m] for m in range(len(counters))]
    # every counter matters: the 216 draws are distinct
    assert len(set(forward)) == len(forward)
    assert noise.counter_uniform(key, 0, 42, 1, 2) != noise.counter_uniform(key, 0, 42, 2, 1)


def test_streams_do_not_overlap() -> None:
    # a normal draw on stream s uses s and s + 1; the dropout stream is a single uniform
    normal_streams = [
        noise.STREAM_RANGE_NOISE,
        noise.STREAM_GPS_X,
        noise.STREAM_GPS_Y,
        noise.STREAM_ODOMETRY,
    ]
    used = [s + d for s in normal_streams for d in (0, 1)] + [noise.STREAM_DROPOUT]
    assert len(set(used)) == len(used)
