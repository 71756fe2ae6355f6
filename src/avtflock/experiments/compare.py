"""Estimators side by side (``avtflock compare``): same scenario, same seeds, same noise draws.

Every estimator runs on the same scenario with the same seeds. The range noise of a reading is
a function of (seed, step, robot, anchor) only (:mod:`avtflock.sensing.noise`), so for one seed
every estimator sees the same noise draws and the same initial positions; what differs between
estimators is only what they make of them. Two sweeps
(:func:`avtflock.experiments.sweep.run_sweep`, so an interrupted comparison resumes where it
stopped and never loses a finished run) and a few in-process reruns for the time series::

    OUT/
      estimators/       sweep: estimator.kind × seeds (runs/, runs.csv, aggregate.csv, ...)
      noise/            sweep: sensors.range.noise_std × estimator.kind × noise seeds
      timeseries/<id>.npz  position error, CRLB and posterior CRLB of the GPS-denied robots
                        of the first ``timeseries_seeds`` seeds of each estimator (id = the
                        sweep run's id)
      compare.md        the tables below, with their definitions
      compare.csv       one row per estimator: mean and 95 % interval of each main metric
      rmse_vs_noise.csv one row per (σ, estimator): position RMSE and both bounds per robot
      error_vs_time.png position error vs time per estimator, with the CRLB and posterior CRLB
      rmse_vs_noise.png position RMSE vs range noise σ per estimator, with both bounds

:func:`run_compare` writes the tables and ``compare.md`` and computes the numbers of the two
figures (``CompareResult.figure_data``); it draws nothing. The PNGs are drawn from them by
:func:`avtflock.viz.compare_figures.save_compare_figures` (as ``avtflock compare`` does).

Statistics over seeds (``compare.csv``): for every metric the mean and the Student-t 95 %
interval of the mean (``<metric>_mean``, ``_lo``, ``_hi``; no interval with one seed);
``flock_broken`` as the fraction of seeds with its Wilson 95 % interval; the cost per step
``wall_time_s / n_steps`` in µs (simulation and metrics) as the median, minimum and maximum over
the time-series reruns, which run one after the other in this process once the engine is
compiled (the sweeps' own wall times include loading the compiled engine in each new worker
process and share the cores, so they are not used).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from avtflock.experiments._compare_data import (
    CompareFigureData,
    figure_data,
    read_timeseries,
    run_timeseries,
    write_timeseries,
)
from avtflock.experiments.sweep import (
    ProgressCallback,
    SweepError,
    SweepInterrupted,
    SweepPlan,
    SweepResult,
    SweepRun,
    aggregate,
    load_sweep,
    point_label,
    run_sweep,
    write_csv,
)
from avtflock.io.config import builtin_scenarios
from avtflock.sim.scenario import ESTIMATOR_KINDS

ESTIMATOR_KEY = "estimator.kind"
NOISE_KEY = "sensors.range.noise_std"
DEFAULT_SEEDS = 20
DEFAULT_NOISE_LEVELS = (0.02, 0.05, 0.1)
DEFAULT_TIMESERIES_SEEDS = 3
MAX_ROBOTS_SHOWN = 6
"""Most GPS-denied robots with their own columns and figure panels (the first ones by id)."""

ESTIMATORS_DIR, NOISE_DIR, TIMESERIES_DIR = "estimators", "noise", "timeseries"

PER_ROBOT_METRICS = (
    ("position_rmse_m", "RMSE robot {} [m]"),
    ("crlb_rmse_m", "CRLB robot {} [m]"),
    ("posterior_crlb_rmse_m", "posterior CRLB robot {} [m]"),
    ("max_position_error_m", "max err robot {} [m]"),
)
SCALAR_METRICS = (
    ("position_rmse_all_m", "pooled RMSE [m]"),
    ("min_interrobot_distance_m", "min distance [m]"),
    ("min_obstacle_clearance_m", "min clearance [m]"),
    ("final_goal_error_m", "goal error [m]"),
)
COST = "cost_per_step_us"
BROKEN = "flock_broken"
Z95 = 1.959963984540054  # standard normal 97.5 % quantile (Wilson interval)


class CompareError(SweepError):
    """An invalid comparison option; the message is one line naming it (nothing has run)."""


# ---------------------------------------------------------------- validation


def _seeds(value: Any, name: str) -> list[int]:
    hint = "a count (20: seeds 0..19) or a list of distinct seeds >= 0"
    if isinstance(value, bool):
        raise CompareError(f"{name}: expected {hint} (got {value!r})")
    if isinstance(value, int):
        if value < 1:
            raise CompareError(f"{name}: need at least 1 seed (got {value})")
        return list(range(value))
    if isinstance(value, Sequence) and not isinstance(value, str) and value:
        seeds = list(value)
        if all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
            if len(set(seeds)) == len(seeds):
                return seeds
    raise CompareError(f"{name}: expected {hint} (got {value!r})")


def _estimators(value: Sequence[str] | None) -> tuple[str, ...]:
    allowed = ", ".join(ESTIMATOR_KINDS)
    if value is None:
        return ESTIMATOR_KINDS
    names = [value] if isinstance(value, str) else list(value)
    if not names:
        raise CompareError(f"estimators: empty list (allowed: {allowed})")
    for name in names:
        if name not in ESTIMATOR_KINDS:
            raise CompareError(f"estimators: {name!r} is not an estimator (allowed: {allowed})")
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise CompareError(f"estimators: {dup!r} appears twice")
    return tuple(names)


def _noise_levels(value: Sequence[float]) -> tuple[float, ...]:
    levels = list(value)
    if not levels:
        raise CompareError("noise_levels: empty list (range-noise σ values in m, each > 0)")
    out = []
    for v in levels:
        ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0
        if not ok:
            raise CompareError(f"noise_levels: {v!r} is not a range-noise σ (a number > 0, m)")
        out.append(float(v))
    if len(set(out)) != len(out):
        dup = next(v for v in out if out.count(v) > 1)
        raise CompareError(f"noise_levels: {dup:g} appears twice")
    return tuple(out)


def _scenario_source(scenario: str | Path) -> str:
    name = str(scenario)
    if name in builtin_scenarios():
        return name
    path = Path(name).expanduser()
    if path.is_dir():
        raise CompareError(f"scenario: {name!r} is a directory, not a scenario file")
    if not path.is_file():
        known = ", ".join(builtin_scenarios())
        raise CompareError(f"scenario: {name!r} is neither a built-in ({known}) nor a file")
    return str(path.resolve())


@dataclass(frozen=True)
class ComparePlan:
    """A validated comparison: its two sweep plans and which runs get a time series."""

    scenario: str
    estimators: tuple[str, ...]
    seeds: tuple[int, ...]
    noise_levels: tuple[float, ...]
    noise_seeds: tuple[int, ...]
    timeseries_seeds: tuple[int, ...]
    overrides: dict[str, Any]
    estimators_plan: SweepPlan
    noise_plan: SweepPlan

    @property
    def timeseries_runs(self) -> tuple[SweepRun, ...]:
        """The estimator sweep's runs whose time series the error figure needs."""
        return tuple(r for r in self.estimators_plan.runs if r.seed in self.timeseries_seeds)

    @property
    def total(self) -> int:
        """Simulations of the whole comparison (both sweeps and the time-series reruns)."""
        return self.estimators_plan.total + self.noise_plan.total + len(self.timeseries_runs)


def load_compare(
    scenario: str | Path = "paper",
    estimators: Sequence[str] | None = None,
    seeds: int | Sequence[int] = DEFAULT_SEEDS,
    *,
    noise_levels: Sequence[float] = DEFAULT_NOISE_LEVELS,
    noise_seeds: int | Sequence[int] | None = None,
    timeseries_seeds: int = DEFAULT_TIMESERIES_SEEDS,
    overrides: Mapping[str, Any] | None = None,
) -> ComparePlan:
    """Validate a comparison without running it (parameters: :func:`run_compare`).

    Raises
    ------
    CompareError
        One line naming the option (estimators, seeds, noise_levels, noise_seeds,
        timeseries_seeds, overrides, scenario) and what is allowed; scenario and override
        values are checked like a sweep's (a 1-step probe run of every grid point).
    """
    source = _scenario_source(scenario)
    kinds = _estimators(estimators)
    seed_list = _seeds(seeds, "seeds")
    levels = _noise_levels(noise_levels)
    noise_list = seed_list if noise_seeds is None else _seeds(noise_seeds, "noise_seeds")
    if isinstance(timeseries_seeds, bool) or not isinstance(timeseries_seeds, int):
        raise CompareError(f"timeseries_seeds: expected a count >= 1 (got {timeseries_seeds!r})")
    if timeseries_seeds < 1:
        raise CompareError(f"timeseries_seeds: need at least 1 (got {timeseries_seeds})")
    sets = dict(overrides or {})
    if ESTIMATOR_KEY in sets:
        raise CompareError(
            f"overrides: {ESTIMATOR_KEY} is what compare varies; choose them with --estimators "
            f"(allowed: {', '.join(ESTIMATOR_KINDS)})"
        )
    main = {"scenario": source, "seeds": seed_list, "set": sets, "grid": {ESTIMATOR_KEY: kinds}}
    # The noise sweep sets σ itself: an override of σ applies to the estimator sweep only.
    noise_sets = {k: v for k, v in sets.items() if k != NOISE_KEY}
    noise = {
        "scenario": source,
        "seeds": noise_list,
        "set": noise_sets,
        "grid": {NOISE_KEY: list(levels), ESTIMATOR_KEY: list(kinds)},
    }
    try:
        main_plan = load_sweep(main)
        noise_plan = load_sweep(noise)
    except CompareError:
        raise
    except SweepError as exc:
        raise CompareError(str(exc).replace('set."', 'overrides."')) from None
    return ComparePlan(
        scenario=str(scenario),
        estimators=kinds,
        seeds=tuple(seed_list),
        noise_levels=levels,
        noise_seeds=tuple(noise_list),
        timeseries_seeds=tuple(seed_list[:timeseries_seeds]),
        overrides=sets,
        estimators_plan=main_plan,
        noise_plan=noise_plan,
    )


# ---------------------------------------------------------------- statistics


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (95 % by default); NaN for n = 0.

    Stays within [0, 1] and always contains k/n, unlike the normal-approximation interval.
    """
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _robot_ids(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Paper ids of the GPS-denied robots (columns ``position_rmse_m.<id>``), in id order."""
    ids = {c.partition(".")[2] for row in rows for c in row if c.startswith("position_rmse_m.")}
    return sorted(ids, key=int)


def _group_stats(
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


def _table_columns(ids: Sequence[str]) -> list[tuple[str, str]]:
    cols = [(f"{head}.{i}", label.format(i)) for head, label in PER_ROBOT_METRICS for i in ids]
    return cols + list(SCALAR_METRICS)


def estimator_table(
    result: SweepResult, ids: Sequence[str], costs: Mapping[str, Sequence[float]] | None = None
) -> list[dict[str, Any]]:
    """``compare.csv``: one row per estimator of the estimator sweep (statistics: module doc).

    Columns: ``estimator``, ``n_seeds``, then per metric ``<metric>_mean``, ``_lo``, ``_hi``
    (per-robot metrics for the robots ``ids``), ``flock_broken_runs``,
    ``flock_broken_fraction``, ``_lo``, ``_hi``, ``cost_per_step_us_median``, ``_min``,
    ``_max`` (from ``costs``: estimator → µs per step of some runs; NaN without).
    """
    rows = result.rows
    columns = [c for c, _ in _table_columns(ids)]
    stats = _group_stats(rows, ESTIMATOR_KEY, columns)
    table = []
    for kind in dict.fromkeys(r[ESTIMATOR_KEY] for r in rows):
        members = [r for r in rows if r[ESTIMATOR_KEY] == kind]
        row: dict[str, Any] = {"estimator": kind, "n_seeds": len(members)}
        for col in columns:
            s = stats[kind][col]
            row[f"{col}_mean"], row[f"{col}_lo"], row[f"{col}_hi"] = s["mean"], s["lo"], s["hi"]
        broken = [r.get(BROKEN) for r in members if isinstance(r.get(BROKEN), bool)]
        k = sum(broken)
        row["flock_broken_runs"] = k
        row["flock_broken_fraction"] = k / len(broken) if broken else math.nan
        row["flock_broken_lo"], row["flock_broken_hi"] = wilson_interval(k, len(broken))
        cost = list((costs or {}).get(kind, ()))
        row[f"{COST}_median"] = float(np.median(cost)) if cost else math.nan
        row[f"{COST}_min"] = min(cost) if cost else math.nan
        row[f"{COST}_max"] = max(cost) if cost else math.nan
        table.append(row)
    return table


#: Per-robot columns of the RMSE-vs-noise table.
NOISE_BOUND_METRICS = ("position_rmse_m", "crlb_rmse_m", "posterior_crlb_rmse_m")


def noise_table(result: SweepResult, ids: Sequence[str]) -> list[dict[str, Any]]:
    """``rmse_vs_noise.csv``: per (σ, estimator) the mean and 95 % interval half-width of each
    robot's position RMSE, the pooled RMSE and each robot's CRLB (``<metric>_mean``,
    ``<metric>_ci95``)."""
    columns = [f"{h}.{i}" for h in NOISE_BOUND_METRICS for i in ids]
    columns.append("position_rmse_all_m")
    out = []
    for a_rows in _by_point(aggregate(result.rows, [NOISE_KEY, ESTIMATOR_KEY], columns)):
        first = a_rows[0]
        row: dict[str, Any] = {"noise_std_m": first[NOISE_KEY], "estimator": first[ESTIMATOR_KEY]}
        row["n_seeds"] = max(a["n"] for a in a_rows)
        for a in a_rows:
            row[f"{a['metric']}_mean"] = a["mean"]
            row[f"{a['metric']}_ci95"] = a["ci95"]
        out.append(row)
    return out


def _by_point(agg: Sequence[Mapping[str, Any]]) -> list[list[Mapping[str, Any]]]:
    groups: dict[tuple[Any, Any], list[Mapping[str, Any]]] = {}
    for a in agg:
        groups.setdefault((a[NOISE_KEY], a[ESTIMATOR_KEY]), []).append(a)
    return list(groups.values())


# ---------------------------------------------------------------- the front door


@dataclass(frozen=True)
class CompareResult:
    """What a comparison produced: tables as lists of dicts, the two sweeps, the numbers of
    the figures (``figure_data``) and the files written (``compare.md``, ``compare.csv``,
    ``rmse_vs_noise.csv``; the figures are drawn apart, see :func:`run_compare`)."""

    out_dir: Path
    plan: ComparePlan
    robot_ids: tuple[str, ...]
    table: list[dict[str, Any]]
    noise_table: list[dict[str, Any]]
    estimators_sweep: SweepResult
    noise_sweep: SweepResult
    figure_data: CompareFigureData
    n_run: int
    n_skipped: int
    files: tuple[Path, ...]

    def markdown(self) -> str:
        """The ``compare.md`` text."""
        return compare_markdown(self)


def run_compare(
    scenario: str | Path | ComparePlan = "paper",
    estimators: Sequence[str] | None = None,
    seeds: int | Sequence[int] = DEFAULT_SEEDS,
    out_dir: str | Path | None = None,
    *,
    noise_levels: Sequence[float] = DEFAULT_NOISE_LEVELS,
    noise_seeds: int | Sequence[int] | None = None,
    timeseries_seeds: int = DEFAULT_TIMESERIES_SEEDS,
    overrides: Mapping[str, Any] | None = None,
    workers: int | None = None,
    progress: ProgressCallback | None = None,
) -> CompareResult:
    """Run every estimator on the same scenario and seeds; write the tables and ``compare.md``.

    The figures are not drawn here: their numbers are in the result's ``figure_data``, and
    :func:`avtflock.viz.compare_figures.save_compare_figures` writes ``error_vs_time.png`` and
    ``rmse_vs_noise.png`` from them.

    Parameters
    ----------
    scenario : str, Path or ComparePlan
        Built-in name or scenario file; or :func:`load_compare`'s plan (then the options
        from ``estimators`` to ``overrides`` are taken from the plan).
    estimators : sequence of str, optional
        Names from :data:`avtflock.sim.scenario.ESTIMATOR_KINDS` (default: all of them).
    seeds : int or sequence of int
        A count (seeds 0..n−1) or the seeds; the same for every estimator.
    out_dir : str or Path, optional
        Output directory (layout in the module docstring); default ``results/compare-<name>``.
        Finished runs already there are not run again.
    noise_levels : sequence of float
        Range-noise σ values (m, > 0) of the RMSE-vs-noise sweep.
    noise_seeds : int or sequence of int, optional
        Seeds of the noise sweep (default: ``seeds``).
    timeseries_seeds : int
        The error-vs-time figure averages the first this many seeds (rerun in this process,
        their series cached in ``timeseries/``).
    overrides : mapping, optional
        ``dotted.key: value`` applied to every run (not ``estimator.kind``; an override of
        ``sensors.range.noise_std`` applies to the estimator sweep, the noise sweep sets σ).
    workers : int, optional
        Worker processes of the sweeps (default: all cores; 1: in this process).
    progress : callable(done, total), optional
        Over all simulations of the comparison (see
        :data:`avtflock.experiments.sweep.ProgressCallback`).

    Returns
    -------
    CompareResult

    Raises
    ------
    CompareError
        Invalid options (nothing has run).
    SweepInterrupted
        Ctrl-C; finished runs are kept (counts over the whole comparison).
    SweepRunError
        A run failed; finished runs are kept.
    """
    if isinstance(scenario, ComparePlan):
        plan = scenario
    else:
        plan = load_compare(
            scenario,
            estimators,
            seeds,
            noise_levels=noise_levels,
            noise_seeds=noise_seeds,
            timeseries_seeds=timeseries_seeds,
            overrides=overrides,
        )
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise CompareError(f"workers: need at least 1 (got {workers})")
    if out_dir is None:
        out_dir = Path("results") / f"compare-{Path(plan.scenario).stem}"
    out = Path(out_dir)
    ts_dir = out / TIMESERIES_DIR
    ts_dir.mkdir(parents=True, exist_ok=True)

    # Progress over the three stages: runs finished earlier count as done from the start.
    stages = [
        (plan.estimators_plan, out / ESTIMATORS_DIR / "runs"),
        (plan.noise_plan, out / NOISE_DIR / "runs"),
    ]
    done0 = [sum((d / f"{r.run_id}.json").is_file() for r in p.runs) for p, d in stages]
    ts_runs = plan.timeseries_runs
    ts_cached = {r.run_id: read_timeseries(ts_dir / f"{r.run_id}.npz") for r in ts_runs}
    done0.append(sum(v is not None for v in ts_cached.values()))
    sizes = [plan.estimators_plan.total, plan.noise_plan.total, len(ts_runs)]
    total = sum(sizes)
    state = {"stage": 0, "done": 0}
    n_ts_run = 0

    def report(stage: int, done: int) -> None:
        state["stage"], state["done"] = stage, done
        if progress is not None:
            progress(sum(sizes[:stage]) + done + sum(done0[stage + 1 :]), total)

    try:
        sweeps = []
        for stage, (sweep_plan, runs_dir) in enumerate(stages):
            sweeps.append(
                run_sweep(
                    sweep_plan,
                    runs_dir.parent,
                    workers=workers,
                    progress=lambda d, _t, s=stage: report(s, d),
                )
            )
        series: dict[str, dict[str, NDArray[Any]]] = {}
        report(2, done0[2])
        for run in ts_runs:
            data = ts_cached[run.run_id]
            if data is None:
                data = run_timeseries(run)
                write_timeseries(ts_dir / f"{run.run_id}.npz", data)
                n_ts_run += 1
                report(2, done0[2] + n_ts_run)
            series[run.run_id] = data
    except SweepInterrupted as exc:
        raise SweepInterrupted(sum(sizes[: state["stage"]]) + exc.done, total) from None
    except KeyboardInterrupt:
        raise SweepInterrupted(sum(sizes[:2]) + done0[2] + n_ts_run, total) from None

    main, noise = sweeps
    ids = _robot_ids(main.rows)
    shown = ids[:MAX_ROBOTS_SHOWN]
    costs: dict[str, list[float]] = {}
    for run in ts_runs:
        cost = float(series[run.run_id]["cost_per_step_us"])
        costs.setdefault(run.point[ESTIMATOR_KEY], []).append(cost)
    table = estimator_table(main, shown, costs)
    ntable = noise_table(noise, shown)
    md = out / "compare.md"
    csvs = (write_csv(table, out / "compare.csv"), write_csv(ntable, out / "rmse_vs_noise.csv"))
    result = CompareResult(
        out_dir=out,
        plan=plan,
        robot_ids=tuple(shown),
        table=table,
        noise_table=ntable,
        estimators_sweep=main,
        noise_sweep=noise,
        figure_data=_figure_data(plan, series, ntable, noise, [int(i) for i in shown]),
        n_run=main.n_run + noise.n_run + n_ts_run,
        n_skipped=main.n_skipped + noise.n_skipped + (len(ts_runs) - n_ts_run),
        files=(md, *csvs),
    )
    md.write_text(compare_markdown(result))
    return result


def _seed_text(seeds: Sequence[int]) -> str:
    seeds = list(seeds)
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))) and len(seeds) > 2:
        return f"seeds {seeds[0]}–{seeds[-1]}"
    return ("seed " if len(seeds) == 1 else "seeds ") + ", ".join(map(str, seeds))


def _figure_data(
    plan: ComparePlan,
    series: Mapping[str, Mapping[str, NDArray[Any]]],
    noise_rows: Sequence[Mapping[str, Any]],
    noise_sweep: SweepResult,
    ids: Sequence[int],
) -> CompareFigureData:
    """The numbers of both figures for robots ``ids``, from the time series (by run id) of
    the plan's time-series runs, the RMSE-vs-noise table and the noise sweep's runs."""
    # Error vs time: mean over the time-series seeds, per estimator; CRLB: mean over all.
    runs = {
        kind: [series[r.run_id] for r in plan.timeseries_runs if r.point[ESTIMATOR_KEY] == kind]
        for kind in plan.estimators
    }
    levels = list(plan.noise_levels)
    # The CRLB depends on the geometry only: pooled over the runs of every estimator.
    pooled_bounds = []
    for metric in ("crlb_rmse_m", "posterior_crlb_rmse_m"):
        cols = [f"{metric}.{i}" for i in ids]
        pooled = _group_stats(noise_sweep.rows, NOISE_KEY, cols)
        b_mean = np.array([[pooled[s][c]["mean"] for c in cols] for s in levels], dtype=float)
        b_ci = np.array([[pooled[s][c]["ci95"] for c in cols] for s in levels], dtype=float)
        pooled_bounds.append((b_mean, b_ci) if np.isfinite(b_mean).any() else None)
    name, n, ns = Path(plan.scenario).stem, len(plan.seeds), len(plan.noise_seeds)
    error_title = (
        f"{name}: position error of GPS-denied robots, mean over "
        f"{_seed_text(plan.timeseries_seeds)} (of {n} seed{'s' * (n > 1)}); "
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


# ---------------------------------------------------------------- Markdown


def _num(x: Any) -> str:
    if not isinstance(x, int | float) or not math.isfinite(x):
        return "—"
    return f"{x:.3g}"


def _pm(mean: Any, lo: Any, hi: Any) -> str:
    if not isinstance(mean, int | float) or not math.isfinite(mean):
        return "—"
    if isinstance(hi, int | float) and math.isfinite(hi) and math.isfinite(lo):
        return f"{mean:.3g} ± {(hi - lo) / 2:.2g}"
    return f"{mean:.3g}"


def table_cells(result: CompareResult) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the estimator table as text (``compare.md``, the CLI's table)."""
    columns = _table_columns(result.robot_ids)
    header = ["estimator", *(label for _, label in columns), "flock broken", "µs/step"]
    rows = []
    for row in result.table:
        cells = [row["estimator"]]
        for col, _ in columns:
            cells.append(_pm(row[f"{col}_mean"], row[f"{col}_lo"], row[f"{col}_hi"]))
        k, n = row["flock_broken_runs"], row["n_seeds"]
        lo, hi = row["flock_broken_lo"], row["flock_broken_hi"]
        cells.append(f"{k}/{n} ({100 * lo:.0f}–{100 * hi:.0f} %)" if n else "—")
        med, cmin, cmax = (row[f"{COST}_{s}"] for s in ("median", "min", "max"))
        cells.append(f"{_num(med)} ({_num(cmin)}–{_num(cmax)})")
        rows.append(cells)
    return header, rows


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def compare_markdown(result: CompareResult) -> str:
    """``compare.md``: both tables, the definitions and the files."""
    plan = result.plan
    name = Path(plan.scenario).stem
    header, rows = table_cells(result)
    ids = result.robot_ids
    nheader = [
        "σ [m]",
        "estimator",
        *(f"RMSE robot {i} [m]" for i in ids),
        *(f"CRLB robot {i} [m]" for i in ids),
        *(f"posterior CRLB robot {i} [m]" for i in ids),
        "pooled RMSE [m]",
    ]
    nrows = []
    for r in result.noise_table:
        cells = [f"{r['noise_std_m']:g}", r["estimator"]]
        for col in [f"{h}.{i}" for h in NOISE_BOUND_METRICS for i in ids]:
            mean, ci = r.get(f"{col}_mean"), r.get(f"{col}_ci95")
            cells.append(_pm(mean, mean - ci, mean + ci) if mean is not None else "—")
        mean, ci = r.get("position_rmse_all_m_mean"), r.get("position_rmse_all_m_ci95")
        cells.append(_pm(mean, mean - ci, mean + ci) if mean is not None else "—")
        nrows.append(cells)
    sets = ", ".join(f"`{point_label({k: v})}`" for k, v in plan.overrides.items()) or "none"
    all_ids = _robot_ids(result.estimators_sweep.rows)
    more = (
        f" (robots {', '.join(ids)} shown of the {len(all_ids)} robots without GPS in some run)"
        if len(all_ids) > len(ids)
        else ""
    )
    return f"""# Estimators compared: `{name}`

Scenario `{plan.scenario}`, overrides: {sets}; estimators {", ".join(plan.estimators)};
{_seed_text(plan.seeds)} (the same seeds, hence the same range-noise draws and initial positions,
for every estimator){more}.

## Per estimator

Mean ± half-width of the Student-t 95 % interval over the seeds; flock broken: runs in which
the flock broke, with the Wilson 95 % interval of the fraction; µs/step: wall_time_s / n_steps
(simulation and metrics), median (min–max) over the {_seed_text(plan.timeseries_seeds)} rerun
one after the other in one process with the engine compiled.

{_md_table(header, rows)}

## Position RMSE vs range noise σ

{_seed_text(plan.noise_seeds)} per point; mean ± half-width of the 95 % interval.

{_md_table(nheader, nrows)}

## Definitions

- RMSE robot i: RMS of ‖q_belief − q_true‖ over the samples in which robot i has no GPS;
  max err: the largest such error; pooled RMSE: over every GPS-denied robot and sample.
- CRLB robot i: RMS over the same samples of the snapshot Cramér–Rao bound for the GPS robots
  it measured and the range noise σ (estimators that use past readings or odometry can go
  below it). Posterior CRLB: the bound of any estimator that uses all the robot's ranges to
  GPS robots so far and its odometry — filters included (cooperative also ranges to GPS-denied
  robots, which the bound does not count).
- min distance: closest two robots after the settle time; min clearance: closest approach to
  an obstacle surface (negative: inside); goal error: the flock's barycentre at the end
  against the final reference point.
- flock broken: at the last sample some robot is more than r from every other robot (true
  positions), or after the settle time some robot without GPS has a position error above d.

Files: `compare.csv` (this table with the intervals as columns), `rmse_vs_noise.csv`,
`error_vs_time.png` (mean over {_seed_text(plan.timeseries_seeds)}), `rmse_vs_noise.png`; the
runs in `{ESTIMATORS_DIR}/` and `{NOISE_DIR}/` (sweep directories: `runs.csv` per run).
"""
