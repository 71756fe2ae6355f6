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
``tests/test_noise.py``. :mod:`avtflock.sim._loop` has a numba twin of these functions,
tested equal bit for bit.

References
----------
G. L. Steele, D. Lea, C. H. Flood, "Fast splittable pseudorandom number generators",
OOPSLA 2014. J. K. Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011
(the counter-based approach).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
MIX_2 = np.uint64(0x94D049BB133111EB)
# Streams: a normal draw uses streams s and s + 1.
STREAM_RANGE_NOISE = 0
STREAM_DROPOUT = 2
STREAM_GPS_X = 3
STREAM_GPS_Y = 5
STREAM_ODOMETRY = 7  # j = 0: forward speed, j = 1: turn rate
TWO_POW_53 = float(2**53)

U64 = NDArray[np.uint64]


def stream_key(seed: int) -> int:
    """The 64-bit key of a run's noise, derived from its seed through ``SeedSequence``."""
    return int(np.random.SeedSequence(seed).generate_state(1, np.uint64)[0])


def _mix(z: U64) -> U64:
    """SplitMix64 finaliser, element-wise on uint64 arrays (wrapping arithmetic)."""
    z = z ^ (z >> np.uint64(30))
    z = z * MIX_1
    z = z ^ (z >> np.uint64(27))
    z = z * MIX_2
    return z ^ (z >> np.uint64(31))


def counter_bits(key: int, stream: int, step: ArrayLike, i: ArrayLike, j: ArrayLike) -> U64:
    """64 random bits for every broadcast (step, i, j), uint64 array."""
    with np.errstate(over="ignore"):
        u = np.uint64
        h = _mix(np.asarray(u(key) ^ (u(stream) * GOLDEN), dtype=np.uint64))
        h = _mix(h + np.asarray(step, dtype=np.uint64) * GOLDEN)
        h = _mix(h + np.asarray(i, dtype=np.uint64) * GOLDEN)
        return _mix(h + np.asarray(j, dtype=np.uint64) * GOLDEN)


def counter_uniform(key: int, stream: int, step: ArrayLike, i: ArrayLike, j: ArrayLike):
    """Uniform draws in [0, 1) (53 random bits) for every broadcast (step, i, j)."""
    bits = counter_bits(key, stream, step, i, j)
    return (bits >> np.uint64(11)).astype(np.float64) / TWO_POW_53


def counter_normal(key: int, stream: int, step: ArrayLike, i: ArrayLike, j: ArrayLike):
    """Standard normal draws (Box–Muller on streams ``stream`` and ``stream + 1``)."""
    u1 = counter_uniform(key, stream, step, i, j)
    u2 = counter_uniform(key, stream + 1, step, i, j)
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)


def step_draws(key: int, step: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All of one step's sensor draws for N robots, as the dense reference engine uses them.

    Returns
    -------
    range_noise : (N, N) standard normals, reading (i, j)
    dropout : (N, N) uniforms in [0, 1), reading (i, j)
    gps_noise : (N, 2) standard normals, robot i's fix
    """
    i = np.arange(n, dtype=np.uint64)[:, None]
    j = np.arange(n, dtype=np.uint64)[None, :]
    gps = np.column_stack(
        [
            counter_normal(key, STREAM_GPS_X, step, i[:, 0], 0),
            counter_normal(key, STREAM_GPS_Y, step, i[:, 0], 0),
        ]
    )
    return (
        counter_normal(key, STREAM_RANGE_NOISE, step, i, j),
        counter_uniform(key, STREAM_DROPOUT, step, i, j),
        gps,
    )


def odometry_draws(key: int, step: int, n: int) -> np.ndarray:
    """Standard normals (N, 2) of one step's odometry noise: robot i's [v, ω] readings."""
    i = np.arange(n, dtype=np.uint64)[:, None]
    j = np.arange(2, dtype=np.uint64)[None, :]
    return counter_normal(key, STREAM_ODOMETRY, step, i, j)
