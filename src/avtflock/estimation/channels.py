"""Dispatch to the registered estimators' kernels inside the compiled loop.

A GPS-denied robot keeps one channel per anchor it ranges (dense runs: channel j is the range
to robot j; cell-list runs: a few slots per robot). Each reading goes into its channel with
:func:`channel_step`, which starts the channel at its first reading and after a silence longer
than ``reset_after`` and otherwise updates it, with the kernels of the scenario's range filter
(:data:`avtflock.estimation.registry.ESTIMATORS`). :func:`position_update` and
:func:`position_predict` do the same for position-level estimators. :class:`EstimatorRecord`
carries the estimator's kind and level into the loop; its parameters travel in the
structured record of :func:`avtflock.estimation.registry.parameter_record`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import literal_unroll

from avtflock._jit import kernel
from avtflock.estimation.registry import (
    KIND_CODES,
    LEVEL_CODES,
    POSITION_KERNELS,
    RANGE_KERNELS,
    get,
)

LEVEL_RAW, LEVEL_RANGE, LEVEL_POSITION, LEVEL_POSE = (
    LEVEL_CODES[k] for k in ("raw", "range", "position", "pose")
)


class EstimatorRecord(NamedTuple):
    """The estimator's kind (its code in the registry) and how the loop treats it."""

    kind: int
    level: int  # LEVEL_RAW, LEVEL_RANGE or LEVEL_POSITION
    reset_after: float  # s: a channel silent longer than this restarts
    ranges_to_estimates: bool  # also range GPS-denied robots (cooperative)


def estimator_record(kind: str, reset_after: float) -> EstimatorRecord:
    """The :class:`EstimatorRecord` of estimator ``kind``."""
    entry = get(kind)
    return EstimatorRecord(
        KIND_CODES[kind], LEVEL_CODES[entry.level], float(reset_after), entry.ranges_to_estimates
    )


@kernel(_nrt=False)
def channel_step(
    value: np.ndarray,
    buf: np.ndarray,
    last_seen: np.ndarray,
    i: int,
    c: int,
    reading: float,
    t: float,
    er: EstimatorRecord,
    params: np.ndarray,
) -> None:
    """One reading on robot i's channel c at time t: the range filter's start or update on
    the channel's state ``buf[i, c]``; ``value[i, c]`` is its filtered range afterwards and
    ``last_seen[i, c]`` the time of its last reading. ``params``: the (1,) structured array
    of :func:`avtflock.estimation.registry.parameter_record` (an array, not its record: numba's
    parallel loops take arrays)."""
    p = params[0]
    seen = last_seen[i, c]
    restart = seen == -np.inf or t - seen > er.reset_after
    s = buf[i, c]
    for entry in literal_unroll(RANGE_KERNELS):
        if entry[0] == er.kind:
            if restart:
                value[i, c] = entry[1](s, reading, p)
            else:
                value[i, c] = entry[2](s, reading, t - seen, p)
    last_seen[i, c] = t


@kernel(_nrt=False)
def position_update(
    mean, cov, i, ax, ay, anchor_cov, j, anchor_is_estimate, reading, er: EstimatorRecord, params
) -> None:
    """One range update of robot i's belief with the position-level estimator's kernel."""
    p = params[0]
    for entry in literal_unroll(POSITION_KERNELS):
        if entry[0] == er.kind:
            entry[1](mean, cov, i, ax, ay, anchor_cov, j, anchor_is_estimate, reading, p)


@kernel(_nrt=False)
def position_predict(cov, i, theta, dt, offset, er: EstimatorRecord, params) -> None:
    """Robot i's covariance prediction over one step with the estimator's kernel."""
    p = params[0]
    for entry in literal_unroll(POSITION_KERNELS):
        if entry[0] == er.kind:
            entry[2](cov, i, theta, dt, offset, p)
