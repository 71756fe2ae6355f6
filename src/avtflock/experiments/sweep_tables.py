"""The tables of a sweep: tidy rows, their aggregate per grid point, CSV and Parquet files.

``runs.csv`` / ``runs.parquet`` have one row per run (:func:`tidy_rows`: run id, grid keys,
seed, every metric with per-robot metrics flattened by :func:`flatten_metrics`), and
``aggregate.csv`` one row per grid point and metric (:func:`aggregate`: n, mean, std and the
half-width of the Student-t 95 % interval of the mean).
"""

from __future__ import annotations

import csv
import io
import json
import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from avtflock.experiments.sweep_spec import SweepPlan, _canonical
from avtflock.io.staging import atomic_path, atomic_write_bytes


def flatten_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """``metrics.json`` content as flat columns: ``{"position_rmse_m": {"6": x}}`` →
    ``{"position_rmse_m.6": x}`` (robot ids in increasing order); ``seed`` is left out."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if key == "seed":
            continue
        if isinstance(value, dict):
            for robot in sorted(value, key=lambda r: (len(str(r)), str(r))):
                out[f"{key}.{robot}"] = value[robot]
        else:
            out[key] = value
    return out


def tidy_rows(plan: SweepPlan, records: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The rows of ``runs.csv``, in plan order: ``records`` (run id → run record) of every run."""
    flat = [flatten_metrics(records[run.run_id]["metrics"]) for run in plan.runs]
    # Union of columns: metric order of the first run, a per-robot metric's ids in order.
    order: dict[str, int] = {}
    for f in flat:
        for col in f:
            order.setdefault(col.split(".")[0], len(order))

    def sort_key(col: str) -> tuple[int, int, str]:
        head, _, robot = col.partition(".")
        return (order[head], len(robot), robot)

    columns = sorted({c for f in flat for c in f}, key=sort_key)
    rows = []
    for run, f in zip(plan.runs, flat, strict=True):
        row: dict[str, Any] = {"run": run.run_id, **run.point, "seed": run.seed}
        row.update({c: f.get(c) for c in columns})
        rows.append(row)
    return rows


def _finite(values: Iterable[Any]) -> list[float]:
    """The finite numbers among ``values``; booleans count as 0 and 1 (mean = fraction)."""
    out = []
    for v in values:
        if isinstance(v, int | float) and math.isfinite(v):
            out.append(float(v))
    return out


def aggregate(
    rows: Sequence[Mapping[str, Any]], keys: Sequence[str], metrics: Sequence[str]
) -> list[dict[str, Any]]:
    """Mean and 95 % confidence interval of each metric per grid point (tidy, long format).

    Parameters
    ----------
    rows : sequence of mappings
        One per run, with the grid ``keys`` and the ``metrics`` as columns (``runs.csv``).
    keys : sequence of str
        Grid keys; rows with equal values form a group (groups in order of appearance).
    metrics : sequence of str
        Metric columns to aggregate. Missing, None and non-finite values are left out
        (``n`` counts the values used); booleans (``flock_broken``) count as 0 and 1, so
        their mean is the fraction of runs. ``wall_time_s`` is never aggregated.

    Returns
    -------
    list of dict
        One per group and metric: the key values, ``metric``, ``n``, ``mean``, ``std``
        (sample, ddof = 1), ``ci95`` — the half-width t₀.₉₇₅(n−1)·std/√n of the Student-t
        95 % interval of the mean. ``std`` and ``ci95`` are NaN for n < 2, ``mean`` for n = 0.
    """
    from scipy.stats import t as student_t

    groups: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(_canonical([row.get(k) for k in keys]), []).append(row)
    out = []
    for members in groups.values():
        point = {k: members[0].get(k) for k in keys}
        for metric in metrics:
            if metric == "wall_time_s":
                continue
            x = _finite(row.get(metric) for row in members)
            n = len(x)
            mean = math.fsum(x) / n if n else math.nan
            if n > 1:
                std = math.sqrt(math.fsum((v - mean) ** 2 for v in x) / (n - 1))
                ci = float(student_t.ppf(0.975, n - 1)) * std / math.sqrt(n)
            else:
                std = ci = math.nan
            out.append({**point, "metric": metric, "n": n, "mean": mean, "std": std, "ci95": ci})
    return out


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple | dict):
        return json.dumps(value, allow_nan=True)
    return str(value)  # floats: shortest repr that round-trips


def columns_of(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Every key of ``rows``, in order of first appearance."""
    cols: dict[str, None] = {}
    for row in rows:
        cols.update(dict.fromkeys(row))
    return list(cols)


def write_csv(rows: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """Write rows as CSV (atomically); None/NaN as empty cells, lists as JSON."""
    path = Path(path)
    buf = io.StringIO()
    cols = columns_of(rows)
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in cols])
    atomic_write_bytes(path, buf.getvalue().encode())
    return path


def write_parquet(rows: Sequence[Mapping[str, Any]], path: str | Path) -> Path | None:
    """Write rows as Parquet (atomically) with pyarrow; None (and a warning) without it."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        warnings.warn(f"{path} not written: install pyarrow", RuntimeWarning, stacklevel=2)
        return None
    path = Path(path)
    arrays = {}
    for col in columns_of(rows):
        values = [row.get(col) for row in rows]
        numbers = [v for v in values if v is not None]
        if numbers and all(isinstance(v, int | float) and not isinstance(v, bool) for v in numbers):
            if any(isinstance(v, float) for v in numbers):
                values = [None if v is None else float(v) for v in values]
        try:
            arrays[col] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError):
            arrays[col] = pa.array([None if v is None else _cell(v) for v in values])
    with atomic_path(path) as tmp:
        pq.write_table(pa.table(arrays), tmp)
    return path


def metric_columns(plan: SweepPlan, rows: Sequence[Mapping[str, Any]]) -> tuple[str, ...]:
    """The plan's metrics as columns of ``rows``: a per-robot metric as its robots' columns."""
    present = columns_of(rows)
    out: list[str] = []
    for name in plan.metrics:
        if name in plan.dict_metrics:
            out += [c for c in present if c.rpartition(".")[0] == name]
        else:
            out.append(name)
    return tuple(dict.fromkeys(out))
