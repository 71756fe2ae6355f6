"""The estimators avtflock offers, one line each (how to add one: ``docs/extending.md``).

The order is the order of reports and comparisons; ``estimator.kind`` takes the names. The
step loop dispatches on the position of an estimator in this tuple, over the kernels of the
entries (compiled in: editing this file recompiles the loop, see :mod:`avtflock._jit`).
"""

from __future__ import annotations

import typing
from collections.abc import Mapping
from typing import Any

import numpy as np

from avtflock.estimation import avt, ekf, pose_ekf, rangefilters
from avtflock.estimation._plugin import Estimator

ESTIMATORS: tuple[Estimator, ...] = (
    Estimator("raw", "raw", "this step's readings as they are, then multilateration"),
    avt.AVT,
    rangefilters.MOVING_MEAN,
    rangefilters.MOVING_MEDIAN,
    rangefilters.RANGE_KF,
    ekf.EKF,
    ekf.COOPERATIVE,
    pose_ekf.POSE_EKF,
)

#: Every estimator name, in registry order.
ESTIMATOR_KINDS: tuple[str, ...] = tuple(e.name for e in ESTIMATORS)
#: Range-level estimators (a filter per range channel, or none: raw), then multilateration.
RANGE_LEVEL_KINDS: tuple[str, ...] = tuple(
    e.name for e in ESTIMATORS if e.level in ("raw", "range")
)
#: Position-level estimators: a filter over the robot's position, fed with ranges and odometry.
POSITION_LEVEL_KINDS: tuple[str, ...] = tuple(e.name for e in ESTIMATORS if e.level == "position")
#: Pose-level estimators: position, heading (no compass) and range bias, with odometry.
POSE_LEVEL_KINDS: tuple[str, ...] = tuple(e.name for e in ESTIMATORS if e.level == "pose")
#: The code of each estimator in the compiled loop.
KIND_CODES: dict[str, int] = {e.name: code for code, e in enumerate(ESTIMATORS)}
LEVEL_CODES: dict[str, int] = {"raw": 0, "range": 1, "position": 2, "pose": 3}


def get(name: str) -> Estimator:
    """The registry entry of ``name`` (KeyError listing the names if unknown)."""
    for entry in ESTIMATORS:
        if entry.name == name:
            return entry
    raise KeyError(f"unknown estimator {name!r}; one of {', '.join(ESTIMATOR_KINDS)}")


def sections() -> dict[str, type]:
    """Each parameter table ``[estimator.<section>]`` and its dataclass, in registry order."""
    out: dict[str, type] = {}
    for entry in ESTIMATORS:
        if entry.section is not None:
            known = out.setdefault(entry.section, entry.params)
            if known is not entry.params:
                raise TypeError(f"[estimator.{entry.section}] has two parameter classes")
    return out


_DTYPES = {float: "f8", int: "i8", bool: "?"}


def _record_dtype(record: tuple) -> np.dtype:
    hints = typing.get_type_hints(type(record))
    return np.dtype([(name, _DTYPES[hints[name]]) for name in record._fields])


def parameter_record(params: Mapping[str, Any], sensors: Any) -> np.recarray:
    """Every section's parameters as one structured record array of shape (1,); its element
    is the ``p`` of the kernels (``p.avt.delta_min`` …). ``params`` maps each section to its
    dataclass instance; ``sensors`` is the range sensor (for bounds derived from it)."""
    records = {}
    for entry in ESTIMATORS:
        if entry.section is not None and entry.section not in records:
            records[entry.section] = entry.record(params[entry.section], sensors)
    dtype = np.dtype([(name, _record_dtype(rec)) for name, rec in records.items()])
    out = np.zeros(1, dtype=dtype).view(np.recarray)  # a recarray: p.avt.delta_min works in
    for name, rec in records.items():  # Python too (NUMBA_DISABLE_JIT), not only in numba
        for field, value in zip(rec._fields, rec, strict=True):
            out[name][field][0] = value
    return out


# The kernels the loop dispatches over: (code, start, update) of the range filters and
# (code, update, predict) of the position-level estimators.
RANGE_KERNELS = tuple(
    (code, e.start, e.update) for code, e in enumerate(ESTIMATORS) if e.level == "range"
)
POSITION_KERNELS = tuple(
    (code, e.update, e.predict) for code, e in enumerate(ESTIMATORS) if e.level == "position"
)
