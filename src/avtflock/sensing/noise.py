"""Counter-based random numbers: each draw is a pure function of (key, stream, step, i, j).

Sensor noise is drawn this way instead of from a sequential generator so that the noise on a
reading depends only on *which* reading it is — robot i ranging robot j at step k — and not on
how many other readings were drawn before it. Consequences: every estimator, backend, chunk
size and neighbour-search method sees exactly the same noise for the same seed, and a large
swarm draws noise only for the pairs that actually measure (O(N) per step, not O(N²)).

The bits come from four rounds of the SplitMix64 finaliser (Steele, Lea & Flood 2014; the
mixer of ``java.util.SplittableRandom``), one round per counter; uniforms take the top 53
bits; normals use the Box–Muller transform of two uniforms from two streams. Statistical checks
(mean, variance, correlation between neighbouring counters, a χ² test of uniformity) are in
``tests/test_noise.py``, with an independent pure-Python SplitMix64. The draws are numba
kernels: key, counters and streams are scalars (the key as ``numpy.uint64``).

References
----------
G. L. Steele, D. Lea, C. H. Flood, "Fast splittable pseudorandom number generators",
OOPSLA 2014. J. K. Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011
(the counter-based approach).
"""

from __future__ import annotations

import math

import numpy as np

from avtflock._jit import kernel

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
MIX_2 = np.uint64(0x94D049BB133111EB)
# Streams: a normal draw uses streams s and s + 1.
STREAM_RANGE_NOISE = 0
STREAM_DROPOUT = 2
STREAM_GPS_X = 3
STREAM_GPS_Y = 5
STREAM_ODOMETRY = 7  # j = 0: forward speed, j = 1: turn rate
STREAM_RANGE_BIAS = 9  # constant bias of link {i, j}: step 0, (min, max) of the pair
STREAM_OUTLIER = 11  # uniform: does reading (k, i, j) carry an NLOS excess?
STREAM_OUTLIER_SIZE = 12  # uniform: the excess's exponential draw
STREAM_ODOMETRY_SCALE = 13  # constant wheel-scale error of robot i: step 0, j = 0
# Student-t range noise: attempt m of the χ² (gamma) draw of reading (k, i, j) uses the
# normal of streams STREAM_STUDENT_GAMMA + 3m (and + 1) and the uniform of + 3m + 2; the
# streams from STREAM_STUDENT_GAMMA on (ranging.STUDENT_MAX_ATTEMPTS attempts) are reserved.
STREAM_STUDENT_GAMMA = 1000
TWO_POW_53 = float(2**53)


def stream_key(seed: int) -> int:
    """The 64-bit key of a run's noise, derived from its seed through ``SeedSequence``."""
    return int(np.random.SeedSequence(seed).generate_state(1, np.uint64)[0])


@kernel(inline="always")
def _mix(z: np.uint64) -> np.uint64:
    """SplitMix64 finaliser (wrapping uint64 arithmetic)."""
    z = z ^ (z >> np.uint64(30))
    z = z * MIX_1
    z = z ^ (z >> np.uint64(27))
    z = z * MIX_2
    return z ^ (z >> np.uint64(31))


@kernel(inline="always")
def counter_bits(key: np.uint64, stream: int, step: int, i: int, j: int) -> np.uint64:
    """64 random bits for (key, stream, step, i, j): one SplitMix64 round per counter."""
    h = _mix(key ^ (np.uint64(stream) * GOLDEN))
    h = _mix(h + np.uint64(step) * GOLDEN)
    h = _mix(h + np.uint64(i) * GOLDEN)
    return _mix(h + np.uint64(j) * GOLDEN)


@kernel(inline="always")
def counter_uniform(key: np.uint64, stream: int, step: int, i: int, j: int) -> float:
    """Uniform draw in [0, 1) (the top 53 random bits) for (key, stream, step, i, j)."""
    return float(counter_bits(key, stream, step, i, j) >> np.uint64(11)) / TWO_POW_53


@kernel(inline="always")
def counter_normal(key: np.uint64, stream: int, step: int, i: int, j: int) -> float:
    """Standard normal draw (Box–Muller on streams ``stream`` and ``stream + 1``)."""
    u1 = counter_uniform(key, stream, step, i, j)
    u2 = counter_uniform(key, stream + 1, step, i, j)
    return math.sqrt(-2.0 * math.log1p(-u1)) * math.cos(2.0 * math.pi * u2)
