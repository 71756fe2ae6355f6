"""What a run produced: the :class:`SimulationResult` and its run-directory format.

Run directory layout (written by :func:`avtflock.io.rundir.save_run`)::

    RUN_DIR/
      metrics.json      headline metrics (see README "What the numbers mean")
      scenario.toml     the exact scenario that was run (every key)
      timeseries.npz    time series, NumPy ``.npz`` (compressed), keys below
      *.png             figures (written by avtflock.viz.run_figures)
      report.html       the report page (written by avtflock.viz.report)

A run directory is written all or nothing and replaced as a whole (:func:`run_directory`,
in :mod:`avtflock.io.staging`): built in a temporary sibling, swapped in at the end.

``timeseries.npz`` keys (T samples, N robots; time-major; robot index 0-based = paper id − 1):

======================  ==============  ======================================================
key                     shape, dtype    meaning
======================  ==============  ======================================================
format                  ()  str         ``"avtflock-run"``
format_version          ()  int         1
t                       (T,) float      sample times, s
q_true                  (T, N, 2)       true offset-point positions q_l (eq. (14)), m
theta                   (T, N)          true headings, rad
q_belief                (T, N, 2)       what each robot believes and broadcasts: its GPS fix,
                                        its estimate (multilateration or EKF), or its
                                        dead-reckoned position, m
gps                     (T, N) bool     GPS available
mode                    (T, N) int8     0 GPS, 1 estimate (multilateration, or an EKF
                                        update with >= 1 range), 2 dead reckoning
range_measured          (T, N, N)       range robot i measured to robot j (a GPS robot;
                                        cooperative: any robot), m (NaN: none)
range_filtered          (T, N, N)       range after the estimator (the range filter's
                                        output; raw: the reading; ekf, cooperative: the
                                        range its estimate implies), m (NaN: none)
command                 (T, N, 2)       offset-point velocity command u_p (eq. (21)), m/s
inputs                  (T, N, 2)       applied [v, ω] after saturation, m/s and rad/s
q_ref                   (T, 2)          reference q_d, m
safety_status           (T, N) int8     only with ``[safety] enabled``: the safety filter's
                                        status at the recorded step, 0 command unchanged,
                                        1 modified (a barrier active), 2 infeasible (the
                                        least-violating command), 3 only the input box
                                        active (the command clipped as the unicycle's
                                        saturation would; :mod:`avtflock.model.safety`)
======================  ==============  ======================================================

``safety_status`` is optional (:data:`OPTIONAL_SERIES_KEYS`): absent when the filter is off
and in run directories written before it was saved (``None`` after loading); the format
version stays 1. ``safety_counts`` (robot-steps modified, infeasible and box-only over every
step, not only the recorded ones) is not written: its totals are the ``safety_*`` metrics in
``metrics.json``; ``None`` after loading.

With ``sensors.odometry.heading = "estimated"`` the result also holds ``theta_belief`` (T, N):
the heading θ̂ each robot steered with, rad (its metric ``heading_rmse_rad`` is in
``metrics.json``); it is not written to ``timeseries.npz`` (``None`` after loading a run).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from avtflock.sim.scenario import Scenario

FORMAT = "avtflock-run"
FORMAT_VERSION = 1

MODE_GPS, MODE_MULTILATERATION, MODE_DEAD_RECKONING = 0, 1, 2

SERIES_KEYS = (
    "t",
    "q_true",
    "theta",
    "q_belief",
    "gps",
    "mode",
    "range_measured",
    "range_filtered",
    "command",
    "inputs",
    "q_ref",
)
OPTIONAL_SERIES_KEYS = ("safety_status",)
"""Series written to ``timeseries.npz`` only when the run has them (not ``None``)."""


@dataclass(frozen=True)
class SimulationResult:
    """Time series of one run (shapes in the module docstring), its scenario, seed and metrics."""

    scenario: Scenario
    seed: int
    t: NDArray[np.float64]
    q_true: NDArray[np.float64]
    theta: NDArray[np.float64]
    q_belief: NDArray[np.float64]
    gps: NDArray[np.bool_]
    mode: NDArray[np.int8]
    range_measured: NDArray[np.float64]
    range_filtered: NDArray[np.float64]
    command: NDArray[np.float64]
    inputs: NDArray[np.float64]
    q_ref: NDArray[np.float64]
    theta_belief: NDArray[np.float64] | None = None
    safety_status: NDArray[np.int8] | None = None  # (T, N) with [safety] enabled: 0/1/2/3
    safety_counts: NDArray[np.int64] | None = None  # (3,) modified, infeasible, box only
    wall_time_s: float = 0.0
    metrics: dict[str, Any] = field(default_factory=dict)

    @property
    def n_robots(self) -> int:
        return self.q_true.shape[1]

    @property
    def odometry_heading(self) -> NDArray[np.float64]:
        """The heading each robot's odometry reports, (T, N), rad: the true θ when the heading
        is known (``sensors.odometry.heading = "known"``), NaN when it is estimated."""
        if self.scenario.sensors.odometry.heading == "known":
            return self.theta
        return np.full(self.theta.shape, np.nan)

    @property
    def position_error(self) -> NDArray[np.float64]:
        """‖belief − truth‖ per robot and sample, (T, N), m."""
        return np.linalg.norm(self.q_belief - self.q_true, axis=-1)

    def series(self) -> dict[str, np.ndarray]:
        """The time series every run has, as a dict of arrays (:data:`SERIES_KEYS`)."""
        return {k: getattr(self, k) for k in SERIES_KEYS}

    def saved_series(self) -> dict[str, np.ndarray]:
        """The ``timeseries.npz`` content: :meth:`series` and those of
        :data:`OPTIONAL_SERIES_KEYS` the run has."""
        optional = {k: getattr(self, k) for k in OPTIONAL_SERIES_KEYS}
        return {**self.series(), **{k: v for k, v in optional.items() if v is not None}}
