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
      compare.csv       one row per estimator (with a grid: per estimator and combination of
                        the grid's values): mean and 95 % interval of each main metric
      rmse_vs_noise.csv one row per (σ, estimator): position RMSE and both bounds per robot
      error_vs_time.png position error vs time per estimator, with the CRLB and posterior CRLB
      rmse_vs_noise.png position RMSE vs range noise σ per estimator, with both bounds

A grid (``grid={"safety.enabled": [True, False]}``, ``avtflock compare --grid``) crosses
scenario keys with the estimators in the estimator sweep: each estimator × combination is a
row of the table, with its own cost per step (the time-series reruns cover every
combination); the noise sweep and the error-vs-time figure use the first value of each key.
When the safety filter was on in some run, the table has the safety columns (the closest two
robots over the whole run, ``safety_active_fraction``, ``safety_infeasible_count``, the runs
closer than ``safety.min_distance`` and inside an obstacle; the filter's own metrics are NaN
in the rows where it was off).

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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from avtflock.experiments._compare_data import (
    CompareFigureData,
    plan_figure_data,
    read_timeseries,
    run_timeseries,
    write_timeseries,
)
from avtflock.experiments._compare_grid import (
    COLLISION_RUNS,
    ESTIMATOR_KEY,
    INSIDE_RUNS,
    NOISE_KEY,
    SAFETY_FLAG,
    SAFETY_METRICS,
    CompareError,
    cell_key,
    cell_text,
    cells,
    check_estimators,
    check_grid,
    check_noise_levels,
    check_seeds,
    first_cell,
    grid_text,
    safety_counts,
    safety_shown,
    scenario_source,
    seed_text,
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
from avtflock.sim.scenario import ESTIMATOR_KINDS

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
    grid: dict[str, list[Any]] = field(default_factory=dict)
    """Scenario keys crossed with the estimators (``--grid``): key → values."""

    @property
    def cells(self) -> list[dict[str, Any]]:
        """The grid's combinations of values, first key outermost (``[{}]`` without a grid):
        each estimator × cell is a row of the table."""
        return cells(self.grid)

    @property
    def figure_cell(self) -> dict[str, Any]:
        """The cell of the noise sweep and the figures: every grid key's first value."""
        return first_cell(self.grid)

    @property
    def timeseries_runs(self) -> tuple[SweepRun, ...]:
        """The estimator sweep's runs rerun for their time series (every cell: its cost per
        step; the error figure uses those of :attr:`figure_cell`)."""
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
    grid: Mapping[str, Sequence[Any]] | None = None,
) -> ComparePlan:
    """Validate a comparison without running it (parameters: :func:`run_compare`).

    Raises
    ------
    CompareError
        One line naming the option (estimators, seeds, noise_levels, noise_seeds,
        timeseries_seeds, overrides, grid, scenario) and what is allowed; scenario, override
        and grid values are checked like a sweep's (a 1-step probe run of every grid point).
    """
    source = scenario_source(scenario)
    kinds = check_estimators(estimators)
    seed_list = check_seeds(seeds, "seeds")
    levels = check_noise_levels(noise_levels)
    noise_list = seed_list if noise_seeds is None else check_seeds(noise_seeds, "noise_seeds")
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
    swept = check_grid(grid, sets, ESTIMATOR_KEY)
    main = {
        "scenario": source,
        "seeds": seed_list,
        "set": sets,
        "grid": {ESTIMATOR_KEY: list(kinds), **swept},
    }
    # The noise sweep sets σ itself: an override of σ applies to the estimator sweep only;
    # it runs the first cell of the grid.
    noise_sets = {k: v for k, v in {**sets, **first_cell(swept)}.items() if k != NOISE_KEY}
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
        grid=swept,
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


def _table_columns(ids: Sequence[str], safety: bool = False) -> list[tuple[str, str]]:
    cols = [(f"{head}.{i}", label.format(i)) for head, label in PER_ROBOT_METRICS for i in ids]
    return cols + list(SCALAR_METRICS) + (list(SAFETY_METRICS) if safety else [])


def estimator_table(
    result: SweepResult,
    ids: Sequence[str],
    costs: Mapping[str, Sequence[float]] | None = None,
    grid_keys: Sequence[str] = (),
    runs: Sequence[SweepRun] = (),
) -> list[dict[str, Any]]:
    """``compare.csv``: one row per estimator of the estimator sweep, or per estimator and
    cell of the grid ``grid_keys`` (statistics: module doc).

    Columns: ``estimator``, the grid keys (their values), ``n_seeds``, then per metric
    ``<metric>_mean``, ``_lo``, ``_hi`` (per-robot metrics for the robots ``ids``; with the
    safety filter on in some run also ``min_interrobot_distance_run_m``,
    ``safety_active_fraction`` and ``safety_infeasible_count`` — NaN for the rows without
    it — and ``collision_runs``, ``inside_obstacle_runs``: runs closer than D =
    ``safety.min_distance``, runs inside an obstacle; D read from ``runs``, the sweep's runs),
    ``flock_broken_runs``, ``flock_broken_fraction``, ``_lo``, ``_hi``,
    ``cost_per_step_us_median``, ``_min``, ``_max`` (from ``costs``: estimator — with a grid
    the row's key, :func:`~avtflock.experiments._compare_grid.cell_key` — → µs per step of
    some runs; NaN without).
    """
    rows = result.rows
    keys = list(grid_keys)
    safety = safety_shown(rows)
    columns = [c for c, _ in _table_columns(ids, safety)]
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(cell_key(r[ESTIMATOR_KEY], r, keys), []).append(r)
    table = []
    for key, members in groups.items():
        first = members[0]
        row: dict[str, Any] = {"estimator": first[ESTIMATOR_KEY]}
        row.update({k: first.get(k) for k in keys})
        row["n_seeds"] = len(members)
        for a in aggregate(members, [], columns):
            col, mean, ci = a["metric"], a["mean"], a["ci95"]
            row[f"{col}_mean"], row[f"{col}_lo"], row[f"{col}_hi"] = mean, mean - ci, mean + ci
        if safety:
            row.update(safety_counts(members, runs))
        broken = [r.get(BROKEN) for r in members if isinstance(r.get(BROKEN), bool)]
        k = sum(broken)
        row["flock_broken_runs"] = k
        row["flock_broken_fraction"] = k / len(broken) if broken else math.nan
        row["flock_broken_lo"], row["flock_broken_hi"] = wilson_interval(k, len(broken))
        cost = list((costs or {}).get(key, ()))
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
    grid: Mapping[str, Sequence[Any]] | None = None,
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
        from ``estimators`` to ``grid`` are taken from the plan).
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
    grid : mapping, optional
        ``dotted.key: [values]`` crossed with the estimators (e.g. ``{"safety.enabled":
        [True, False]}``): each estimator × combination of values is a row of the table, and
        the time-series reruns (the µs/step column) cover every combination. The noise sweep
        and the error-vs-time figure use the first value of each key. Not ``estimator.kind``
        nor a key of ``overrides``.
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
            grid=grid,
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
    keys = list(plan.grid)
    costs: dict[str, list[float]] = {}
    for run in ts_runs:
        cost = float(series[run.run_id]["cost_per_step_us"])
        costs.setdefault(cell_key(run.point[ESTIMATOR_KEY], run.point, keys), []).append(cost)
    table = estimator_table(main, shown, costs, keys, plan.estimators_plan.runs)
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
        figure_data=plan_figure_data(plan, series, ntable, noise, [int(i) for i in shown]),
        n_run=main.n_run + noise.n_run + n_ts_run,
        n_skipped=main.n_skipped + noise.n_skipped + (len(ts_runs) - n_ts_run),
        files=(md, *csvs),
    )
    md.write_text(compare_markdown(result))
    return result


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


def _has_safety(result: CompareResult) -> bool:
    return any(f"{SAFETY_FLAG}_mean" in row for row in result.table)


def table_cells(result: CompareResult) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the estimator table as text (``compare.md``, the CLI's table): the
    estimator, the grid's values (one column per key), the metrics, with the safety filter
    in some run its columns and the runs closer than D / inside an obstacle, flock broken and
    µs/step."""
    keys = list(result.plan.grid)
    safety = _has_safety(result)
    columns = _table_columns(result.robot_ids, safety)
    counts = ["collisions (< D)", "inside obstacle"] if safety else []
    labels = [label for _, label in columns]
    header = ["estimator", *keys, *labels, *counts, "flock broken", "µs/step"]
    rows = []
    for row in result.table:
        cells = [row["estimator"], *cell_text(row, keys)]
        for col, _ in columns:
            cells.append(_pm(row[f"{col}_mean"], row[f"{col}_lo"], row[f"{col}_hi"]))
        for key in (COLLISION_RUNS, INSIDE_RUNS) if safety else ():
            cells.append("—" if row[key] is None else f"{row[key]}/{row['n_seeds']}")
        k, n = row["flock_broken_runs"], row["n_seeds"]
        lo, hi = row["flock_broken_lo"], row["flock_broken_hi"]
        cells.append(f"{k}/{n} ({100 * lo:.0f}–{100 * hi:.0f} %)" if n else "—")
        med, cmin, cmax = (row[f"{COST}_{s}"] for s in ("median", "min", "max"))
        cells.append(f"{_num(med)} ({_num(cmin)}–{_num(cmax)})")
        rows.append(cells)
    return header, rows


SAFETY_DEFINITIONS = """\
- min distance, whole run: closest two robots at any recorded sample; collisions (< D): runs
  in which it is below D = `safety.min_distance` (0.5 d unless set), inside obstacle: runs
  with a negative clearance (rows without the filter included); filter active: the fraction
  of robot-steps at which the safety filter changed the command, infeasible: robot-steps at
  which no command met every constraint (— where the filter was off).
"""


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
    grid = ""
    if plan.grid:
        grid = (
            f";\ngrid {grid_text(plan.grid)} (each estimator × combination a row; the noise "
            f"sweep and the error figure: `{point_label(plan.figure_cell)}`)"
        )
    safety = ""
    if _has_safety(result):
        safety = SAFETY_DEFINITIONS
    all_ids = _robot_ids(result.estimators_sweep.rows)
    more = (
        f" (robots {', '.join(ids)} shown of the {len(all_ids)} robots without GPS in some run)"
        if len(all_ids) > len(ids)
        else ""
    )
    return f"""# Estimators compared: `{name}`

Scenario `{plan.scenario}`, overrides: {sets}; estimators {", ".join(plan.estimators)}{grid};
{seed_text(plan.seeds)} (the same seeds, hence the same range-noise draws and initial positions,
for every estimator){more}.

## Per estimator

Mean ± half-width of the Student-t 95 % interval over the seeds; flock broken: runs in which
the flock broke, with the Wilson 95 % interval of the fraction; µs/step: wall_time_s / n_steps
(simulation and metrics), median (min–max) over the {seed_text(plan.timeseries_seeds)} rerun
one after the other in one process with the engine compiled.

{_md_table(header, rows)}

## Position RMSE vs range noise σ

{seed_text(plan.noise_seeds)} per point; mean ± half-width of the 95 % interval.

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
{safety}
Files: `compare.csv` (this table with the intervals as columns), `rmse_vs_noise.csv`,
`error_vs_time.png` (mean over {seed_text(plan.timeseries_seeds)}), `rmse_vs_noise.png`; the
runs in `{ESTIMATORS_DIR}/` and `{NOISE_DIR}/` (sweep directories: `runs.csv` per run).
"""
