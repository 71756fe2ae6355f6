"""What a run produced: the :class:`SimulationResult` and its run-directory format.

Run directory layout (written by :func:`save_run`)::

    RUN_DIR/
      metrics.json      headline metrics (see README "What the numbers mean")
      scenario.toml     the exact scenario that was run (every key)
      timeseries.npz    time series, NumPy ``.npz`` (compressed), keys below
      *.png             figures (written by avtflock.plots)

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
======================  ==============  ======================================================
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from avtflock.scenario import Scenario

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
    wall_time_s: float = 0.0
    metrics: dict[str, Any] = field(default_factory=dict)

    @property
    def n_robots(self) -> int:
        return self.q_true.shape[1]

    @property
    def position_error(self) -> NDArray[np.float64]:
        """‖belief − truth‖ per robot and sample, (T, N), m."""
        return np.linalg.norm(self.q_belief - self.q_true, axis=-1)

    def series(self) -> dict[str, np.ndarray]:
        """The time series as a dict of arrays (the ``timeseries.npz`` content)."""
        return {k: getattr(self, k) for k in SERIES_KEYS}


@contextmanager
def atomic_path(path: Path, suffix: str = "") -> Iterator[Path]:
    """A temporary path next to ``path`` to write to; renamed onto ``path`` when the block
    ends without an error (readable by all: 0644), removed otherwise — so a crash never leaves
    a half-written file. ``suffix``: for writers that go by the file extension."""
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; output files are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_file(path: Path, mode: str = "wb", **open_args: Any) -> Iterator[IO[Any]]:
    """An open file whose content replaces ``path`` only once it is complete (atomic_path)."""
    with atomic_path(path) as tmp, open(tmp, mode, **open_args) as fh:
        yield fh


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through :func:`atomic_file`."""
    with atomic_file(path) as fh:
        fh.write(data)


def save_run(result: SimulationResult, out_dir: str | Path) -> Path:
    """Write ``metrics.json``, ``scenario.toml`` and ``timeseries.npz`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_file(out / "timeseries.npz") as fh:  # a file object: numpy adds no ".npz"
        np.savez_compressed(
            fh, format=np.array(FORMAT), format_version=np.array(FORMAT_VERSION), **result.series()
        )
    if result.scenario.source:
        atomic_write_bytes(out / "scenario.toml", result.scenario.source.encode())
    atomic_write_bytes(
        out / "metrics.json", (json.dumps(result.metrics, indent=2, allow_nan=True) + "\n").encode()
    )
    return out


class RunDirectoryError(ValueError):
    """A run directory that is missing, incomplete or of another format version."""


def load_series(run_dir: str | Path) -> dict[str, np.ndarray]:
    """Read ``timeseries.npz`` of a run directory, checking its format and version."""
    path = Path(run_dir) / "timeseries.npz"
    if not path.is_file():
        raise RunDirectoryError(f"{run_dir}: no timeseries.npz (not an avtflock run directory)")
    with np.load(path, allow_pickle=False) as data:
        if str(data.get("format", "")) != FORMAT:
            raise RunDirectoryError(f"{path}: not an avtflock run file")
        version = int(data["format_version"])
        if version != FORMAT_VERSION:
            raise RunDirectoryError(
                f"{path}: format version {version}, this avtflock reads version {FORMAT_VERSION}"
            )
        return {k: data[k] for k in SERIES_KEYS}
