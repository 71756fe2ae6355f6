"""What the on-board robot (:class:`avtflock.onboard.robot.Robot`) receives and sends: the
:class:`Broadcast` message, a checked range reading, and the checks of its inputs (one
``ValueError`` line naming the argument)."""

from __future__ import annotations

import math
from numbers import Real
from typing import Any, NamedTuple

import numpy as np

Point = tuple[float, float]
Covariance = tuple[float, float, float]


class Broadcast(NamedTuple):
    """What a robot tells the others each step (:meth:`Robot.broadcast`): all that the
    flocking law, the safety filter and the estimators read of a neighbour.

    Attributes
    ----------
    id : int
        The robot's id (0-based).
    position : (x, y)
        Its belief of its offset point, m: its GPS fix, its estimate or its dead-reckoned
        point.
    covariance : (P_xx, P_xy, P_yy) or None
        The covariance of that belief, m² (position- and pose-level estimators; σ² I of the
        GPS noise on a fix); None for a range-level estimator without GPS (it has none).
    velocity : (u_x, u_y)
        Its last offset-point velocity command, m/s (Olfati-Saber's law reads the
        neighbours'; (0, 0) before its first command).
    obstacle_term : (x, y)
        Its own obstacle term (eq. (21)'s second sum, which the PI law shares; (0, 0)
        without obstacles).
    sigma : float
        The std of its position estimate, m, for the safety filter's ``"covariance"`` margin
        (0 when that margin is not in use).
    gps : bool
        Whether ``position`` is a GPS fix (then the robot is an anchor for the others'
        ranges).
    """

    id: int
    position: Point
    covariance: Covariance | None = None
    velocity: Point = (0.0, 0.0)
    obstacle_term: Point = (0.0, 0.0)
    sigma: float = 0.0
    gps: bool = True


def _real(name: str, value: Any) -> float:
    if type(value) is float and math.isfinite(value):  # the common case, fast
        return value
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name}: a real number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{name}: a finite number, got {out}")
    return out


def _pair(name: str, value: Any) -> Point:
    if type(value) is tuple and len(value) == 2:  # the common case, fast
        x, y = value
        if type(x) is float and type(y) is float and math.isfinite(x + y):
            return x, y
    arr = None
    if not isinstance(value, (str, bytes)):
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            arr = None
    if arr is None or arr.shape != (2,):
        raise ValueError(f"{name}: two numbers (x, y), got {value!r}")
    x, y = float(arr[0]), float(arr[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name}: two finite numbers, got ({x}, {y})")
    return x, y


def _covariance(name: str, value: Any) -> Covariance:
    """[P_xx, P_xy, P_yy] from three numbers or a symmetric 2 × 2 matrix."""
    if type(value) is tuple and len(value) == 3:  # the common case, fast
        pxx, pxy, pyy = value
        if (
            type(pxx) is float and type(pxy) is float and type(pyy) is float
            and math.isfinite(pxx + pxy + pyy) and pxx >= 0 and pyy >= 0
        ):  # fmt: skip
            return value
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: [P_xx, P_xy, P_yy] or a 2 × 2 matrix, got {value!r}") from None
    if arr.shape == (2, 2):
        if arr[0, 1] != arr[1, 0]:
            raise ValueError(f"{name}: a symmetric 2 × 2 matrix, got {arr.tolist()}")
        arr = np.array([arr[0, 0], arr[0, 1], arr[1, 1]])
    if arr.shape != (3,):
        raise ValueError(f"{name}: [P_xx, P_xy, P_yy] or a 2 × 2 matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or arr[0] < 0 or arr[2] < 0:
        raise ValueError(f"{name}: finite, with P_xx, P_yy ≥ 0, got {arr.tolist()}")
    return float(arr[0]), float(arr[1]), float(arr[2])


class _Peer(NamedTuple):
    """One entry of :meth:`Robot.localise`'s ``ranges``, checked."""

    id: int
    range: float  # NaN: no reading this step
    position: Point
    covariance: Covariance | None  # None: the position is a GPS fix
