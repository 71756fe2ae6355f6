"""What an estimator is to avtflock: one :class:`Estimator` entry in the registry.

The step loop knows three levels of estimator and nothing else about them:

``"raw"``
    The robot multilaterates with this step's readings as they are.
``"range"``
    One filter per range channel (robot i's readings of anchor j), then multilateration
    (eq. (18)-(20)). The filter's state is a float vector ``s`` of ``state_size(params)``
    entries per channel; ``start(s, reading, p) -> range`` at the channel's first reading
    (and after a silence longer than ``estimator.reset_after``), ``update(s, reading, dt, p)
    -> range`` at every later one.
``"position"``
    A Gaussian belief over the robot's position (mean (N, 2), covariance [P_xx, P_xy, P_yy]
    (N, 3)), predicted with odometry, ``predict(cov, i, theta, dt, offset, p)``, and updated
    with each range, ``update(mean, cov, i, ax, ay, anchor_cov, j, anchor_is_estimate,
    reading, p)`` (anchor_cov[j] is the anchor's covariance when it is itself an estimate).
``"pose"``
    A Gaussian belief over the robot's offset point, heading and a common range bias
    (:mod:`avtflock.estimation.pose_ekf`, the only one): it does not use the robot's heading,
    it estimates it from odometry and ranges. The loops call its kernels directly.

``p`` is one record holding every registered estimator's parameters, one field per TOML
section (``p.avt.delta_min`` is ``estimator.avt.delta_min``); a kernel reads its own
section. Kernels are compiled with :func:`avtflock._jit.kernel`. How to add one:
``docs/extending.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

Level = Literal["raw", "range", "position", "pose"]


def _no_state(params: Any) -> int:
    return 0


@dataclass(frozen=True)
class Estimator:
    """One estimator: its name (``estimator.kind``), level, parameters and kernels.

    Attributes
    ----------
    name : str
        The ``estimator.kind`` value.
    level : {"raw", "range", "position"}
    summary : str
        One line for reports and ``avtflock scenarios``.
    section : str or None
        The TOML table ``[estimator.<section>]`` holding its parameters (several estimators
        may share one, e.g. ``moving`` for mean and median).
    params : type or None
        The frozen dataclass of that table (defaults, limits and meaning of each key).
    record : callable(params, sensors) -> NamedTuple, optional
        The numbers its kernels read as ``p.<section>`` (``sensors``: the
        :class:`~avtflock.sensing.ranging.RangeSensorParams`, for bounds derived from them).
    state_size : callable(params) -> int
        Range level: floats of state per channel.
    start, update : kernels
        Range level: ``start(s, reading, p)``, ``update(s, reading, dt, p)``; position level:
        ``update`` as in the module docstring.
    predict : kernel, optional
        Position level: covariance prediction.
    initial_std : callable(params) -> float, optional
        Position level: prior std of a robot's position when it starts without GPS.
    ranges_to_estimates : bool
        Position level: also range GPS-denied neighbours, using their broadcast estimate and
        covariance as the anchor (the cooperative filter).
    """

    name: str
    level: Level
    summary: str
    section: str | None = None
    params: type | None = None
    record: Callable[[Any, Any], tuple] | None = None
    state_size: Callable[[Any], int] = _no_state
    start: Any = None
    update: Any = None
    predict: Any = None
    initial_std: Callable[[Any], float] | None = None
    ranges_to_estimates: bool = False

    def __post_init__(self) -> None:
        if self.level not in ("raw", "range", "position", "pose"):
            raise ValueError(f"{self.name}: level must be raw, range, position or pose")
        needs = {"range": ("start", "update"), "position": ("update", "predict")}
        for name in needs.get(self.level, ()):
            if getattr(self, name) is None:
                raise ValueError(f"{self.name}: a {self.level}-level estimator needs {name}")
        if (self.section is None) != (self.params is None) or (
            self.params is not None and self.record is None
        ):
            raise ValueError(f"{self.name}: section, params and record go together")
