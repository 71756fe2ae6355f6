"""The numbers behind a comparison's figures (private to :mod:`avtflock.experiments.compare`).

The error-vs-time figure and the cost column need more than a sweep run's metrics: the
position error and both Cramér–Rao bounds of the GPS-denied robots at every sample, and the
wall time of a run in a process where the engine is already compiled. :func:`run_timeseries`
reruns one sweep run in this process; :func:`write_timeseries` and :func:`read_timeseries`
keep its arrays in ``timeseries/<id>.npz`` (a missing, truncated, corrupt or older file reads
as None: the run is done again). :func:`figure_data` turns the series and the RMSE-vs-noise
table into the arrays of both figures (:class:`CompareFigureData`), which
:func:`avtflock.viz.compare_figures.save_compare_figures` draws; :func:`plan_figure_data`
does so for a comparison's plan (the runs of the grid's first cell, with the titles).
"""

from __future__ import annotations

import tomllib
import warnings
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from avtflock.experiments._compare_grid import (
    ESTIMATOR_KEY,
    NOISE_KEY,
    in_cell,
    seed_text,
)
from avtflock.experiments.sweep_spec import point_label
from avtflock.experiments.sweep_tables import aggregate
from avtflock.io.config import ScenarioWarning, validate_config
from avtflock.io.staging import atomic_file
from avtflock.sim.engine import simulate
from avtflock.sim.metrics import crlb_series, posterior_crlb_series

if TYPE_CHECKING:
    from avtflock.experiments.compare import ComparePlan
    from avtflock.experiments.sweep import SweepResult, SweepRun

TIMESERIES_FORMAT = "avtflock-compare-timeseries"
TIMESERIES_FORMAT_VERSION = 2  # 2: with the posterior CRLB
TIMESERIES_KEYS = ("t", "ids", "error", "crlb", "posterior_crlb", "cost_per_step_us")


def write_timeseries(path: Path, data: Mapping[str, NDArray[Any]]) -> None:
    """Write the arrays of :func:`run_timeseries` (with the format and its version) as a
    compressed ``.npz``, via a temporary file and rename."""
    arrays = {
        "format": np.array(TIMESERIES_FORMAT),
        "format_version": np.array(TIMESERIES_FORMAT_VERSION),
        **data,
    }
    with atomic_file(path) as fh:
        np.savez_compressed(fh, **arrays)


def read_timeseries(path: Path) -> dict[str, NDArray[Any]] | None:
    """The arrays of :func:`write_timeseries`; None if the file is missing, truncated, corrupt
    or of another format or version (then the run is done again)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["format"]) != TIMESERIES_FORMAT:
                return None
            if int(data["format_version"]) != TIMESERIES_FORMAT_VERSION:
                return None
            return {k: data[k] for k in TIMESERIES_KEYS}
    except (OSError, KeyError, ValueError, TypeError, EOFError, zipfile.BadZipFile, zlib.error):
        return None  # missing, truncated or corrupt: rerun it


def run_timeseries(run: SweepRun) -> dict[str, NDArray[Any]]:
    """Rerun one sweep run in this process and keep what the error figure needs.

    Returns ``t`` (T,), ``ids`` (K,) paper ids of the robots without GPS at some sample,
    ``error`` (T, K) ‖q_belief − q_true‖ (NaN while the robot has GPS), ``crlb`` (T, K)
    (:func:`avtflock.sim.metrics.crlb_series`, non-finite values as NaN), ``posterior_crlb``
    (T, K) (:func:`avtflock.sim.metrics.posterior_crlb_series`) and
    ``cost_per_step_us`` () — the run's ``wall_time_s`` (simulation and metrics) per step, µs.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        scenario = validate_config(tomllib.loads(run.scenario_toml))
    res = simulate(scenario, seed=run.seed)
    denied = np.flatnonzero((~res.gps).any(axis=0))
    err = np.where(res.gps, np.nan, res.position_error)[:, denied]
    bound = crlb_series(res)[:, denied]
    posterior = posterior_crlb_series(res)[:, denied]
    return {
        "t": np.asarray(res.t, dtype=float),
        "ids": denied + 1,
        "error": err,
        "crlb": np.where(np.isfinite(bound), bound, np.nan),
        "posterior_crlb": posterior,
        "cost_per_step_us": np.array(1e6 * res.wall_time_s / max(1, scenario.n_steps)),
    }


def columns_of(data: Mapping[str, NDArray[Any]], key: str, ids: Sequence[int]) -> NDArray[Any]:
    """Columns of robots ``ids`` of a cached series; NaN for a robot that had GPS all along in
    that run (with random GPS events, the denied robots differ between seeds)."""
    out = np.full((data["t"].size, len(ids)), np.nan)
    where = {int(i): j for j, i in enumerate(data["ids"])}
    for k, i in enumerate(ids):
        if i in where:
            out[:, k] = data[key][:, where[i]]
    return out


def nanmean(stack: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
    """Mean over the first axis ignoring NaN; NaN where every value is NaN (no warning)."""
    x = np.stack(stack)
    ok = np.isfinite(x)
    count = ok.sum(axis=0)
    total = np.where(ok, x, 0.0).sum(axis=0)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


Bars = tuple[NDArray[np.float64], NDArray[np.float64]]
"""(mean, ci95) arrays (L, K), m: a mean over seeds and its 95 % interval half-width."""


@dataclass(frozen=True)
class CompareFigureData:
    """The numbers of a comparison's two figures, per GPS-denied robot shown (``robot_ids``:
    paper ids, the columns K of every array); drawn by
    :func:`avtflock.viz.compare_figures.save_compare_figures`.

    Error vs time (``error_vs_time.png``): ``t`` (T,) s; ``errors`` estimator → (T, K) m,
    the position error, mean over the time-series seeds; ``crlb`` and ``posterior_crlb``
    (T, K) m, means over the same runs of every estimator (None: no finite value).
    RMSE vs noise (``rmse_vs_noise.png``): ``rmse`` estimator → (mean, ci95), each (L, K) m
    over the noise seeds, for the L ``noise_levels``; ``rmse_crlb`` and
    ``rmse_posterior_crlb`` the same for the bounds, pooled over the estimators' runs (they
    depend on the geometry only; None: no finite value). Each figure has its title.
    """

    robot_ids: tuple[int, ...]
    t: NDArray[np.float64]
    errors: dict[str, NDArray[np.float64]]
    crlb: NDArray[np.float64] | None
    posterior_crlb: NDArray[np.float64] | None
    error_title: str
    noise_levels: tuple[float, ...]
    rmse: dict[str, Bars]
    rmse_crlb: Bars | None
    rmse_posterior_crlb: Bars | None
    rmse_title: str


def figure_data(
    runs: Mapping[str, Sequence[Mapping[str, NDArray[Any]]]],
    noise_rows: Sequence[Mapping[str, Any]],
    noise_levels: Sequence[float],
    ids: Sequence[int],
    *,
    rmse_bounds: tuple[Bars | None, Bars | None],
    titles: tuple[str, str],
) -> CompareFigureData:
    """The arrays of both figures for the robots ``ids`` (paper ids).

    Parameters
    ----------
    runs : mapping estimator → sequence of series
        The time series (:func:`run_timeseries`) of each estimator's time-series runs: the
        errors are averaged over an estimator's runs, the two bounds over all of them.
    noise_rows : the RMSE-vs-noise table (rows with ``noise_std_m``, ``estimator`` and
        ``position_rmse_m.<id>_mean``, ``_ci95``).
    noise_levels : the σ values of the table, in the order of the figure.
    ids : paper ids of the robots shown.
    rmse_bounds : (CRLB, posterior CRLB) against σ, each :data:`Bars` or None.
    titles : (error-vs-time title, RMSE-vs-noise title).
    """
    errors: dict[str, NDArray[np.float64]] = {}
    bounds: list[NDArray[np.float64]] = []
    posteriors: list[NDArray[np.float64]] = []
    t = np.zeros(0)
    for kind, kind_runs in runs.items():
        stack = []
        for data in kind_runs:
            t = data["t"]
            stack.append(columns_of(data, "error", ids))
            bounds.append(columns_of(data, "crlb", ids))
            posteriors.append(columns_of(data, "posterior_crlb", ids))
        errors[kind] = nanmean(stack)
    crlb = nanmean(bounds) if bounds and np.isfinite(np.stack(bounds)).any() else None
    posterior = (
        nanmean(posteriors) if posteriors and np.isfinite(np.stack(posteriors)).any() else None
    )
    levels = list(noise_levels)
    rmse = {}
    for kind in runs:
        rows = {r["noise_std_m"]: r for r in noise_rows if r["estimator"] == kind}
        mean = np.array(
            [[rows[s].get(f"position_rmse_m.{i}_mean", np.nan) for i in ids] for s in levels],
            dtype=float,
        )
        ci = np.array(
            [[rows[s].get(f"position_rmse_m.{i}_ci95", np.nan) for i in ids] for s in levels],
            dtype=float,
        )
        rmse[kind] = (mean, ci)
    return CompareFigureData(
        robot_ids=tuple(ids),
        t=t,
        errors=errors,
        crlb=crlb,
        posterior_crlb=posterior,
        error_title=titles[0],
        noise_levels=tuple(levels),
        rmse=rmse,
        rmse_crlb=rmse_bounds[0],
        rmse_posterior_crlb=rmse_bounds[1],
        rmse_title=titles[1],
    )


def group_stats(
    rows: Sequence[Mapping[str, Any]], key: str, columns: Sequence[str]
) -> dict[Any, dict[str, dict[str, float]]]:
    """Per value of ``key`` and column: n, mean and its Student-t 95 % interval (lo, hi)."""
    out: dict[Any, dict[str, dict[str, float]]] = {}
    for a in aggregate(rows, [key], columns):
        lo = a["mean"] - a["ci95"]
        hi = a["mean"] + a["ci95"]
        out.setdefault(a[key], {})[a["metric"]] = {
            "n": a["n"],
            "mean": a["mean"],
            "ci95": a["ci95"],
            "lo": lo,
            "hi": hi,
        }
    return out


def plan_figure_data(
    plan: ComparePlan,
    series: Mapping[str, Mapping[str, NDArray[Any]]],
    noise_rows: Sequence[Mapping[str, Any]],
    noise_sweep: SweepResult,
    ids: Sequence[int],
) -> CompareFigureData:
    """The numbers of both figures for robots ``ids``, from the time series (by run id) of
    the plan's time-series runs, the RMSE-vs-noise table and the noise sweep's runs."""
    # Error vs time: mean over the time-series seeds, per estimator; CRLB: mean over all
    # (of the grid's first cell, as the noise sweep).
    cell = plan.figure_cell
    ts_runs = [r for r in plan.timeseries_runs if in_cell(r.point, cell)]
    runs = {
        kind: [series[r.run_id] for r in ts_runs if r.point[ESTIMATOR_KEY] == kind]
        for kind in plan.estimators
    }
    levels = list(plan.noise_levels)
    # The CRLB depends on the geometry only: pooled over the runs of every estimator.
    pooled_bounds = []
    for metric in ("crlb_rmse_m", "posterior_crlb_rmse_m"):
        cols = [f"{metric}.{i}" for i in ids]
        pooled = group_stats(noise_sweep.rows, NOISE_KEY, cols)
        b_mean = np.array([[pooled[s][c]["mean"] for c in cols] for s in levels], dtype=float)
        b_ci = np.array([[pooled[s][c]["ci95"] for c in cols] for s in levels], dtype=float)
        pooled_bounds.append((b_mean, b_ci) if np.isfinite(b_mean).any() else None)
    name, n, ns = Path(plan.scenario).stem, len(plan.seeds), len(plan.noise_seeds)
    if cell:
        name += f" ({point_label(cell)})"
    error_title = (
        f"{name}: position error of GPS-denied robots, mean over "
        f"{seed_text(plan.timeseries_seeds)} (of {n} seed{'s' * (n > 1)}); "
        "CRLB dashed, posterior CRLB dotted (means over the same runs)"
    )
    rmse_title = (
        f"{name}: position RMSE vs range noise, mean ± 95 % CI over "
        f"{ns} seed{'s' * (ns > 1)}; CRLB dashed, posterior CRLB dotted (pooled over estimators)"
    )
    bound, posterior_bound = pooled_bounds
    titles = (error_title, rmse_title)
    return figure_data(
        runs, noise_rows, levels, ids, rmse_bounds=(bound, posterior_bound), titles=titles
    )
