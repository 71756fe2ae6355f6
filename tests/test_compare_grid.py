"""`avtflock compare --grid KEY=V1,V2` (issue 13: compare safety on/off): the grid's values
crossed with the estimators, one table row per estimator × value, the safety columns when a
run had the filter on, the grid checked like a sweep's before any run."""

from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path

import pytest
from helpers import invoke, one_error_line

from avtflock import load_scenario, simulate
from avtflock.cli._experiments import _grid_values, _option_names
from avtflock.experiments.compare import CompareError, load_compare, run_compare

SHORT = {"simulation.duration": 30}  # as the command line parses it (same run ids)
ARGS = ["paper-safe", "--estimators", "raw,avt", "--seeds", "2", "--set", "simulation.duration=30"]
FAST = ["--noise-levels", "0.05", "--timeseries-seeds", "1", "--workers", "1"]


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """The command of the issue: paper-safe, 2 seeds, raw and avt, safety on and off."""
    out = tmp_path_factory.mktemp("grid") / "cmp"
    res = invoke("compare", *ARGS, "--grid", "safety.enabled=true,false", *FAST, "--out", str(out))
    assert res.exit_code == 0, res.output
    with (out / "compare.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    return out, rows, res.output


def _number(text: str) -> float:
    return float(text) if text else math.nan


def test_one_row_per_estimator_and_value(compared) -> None:
    out, rows, _ = compared
    assert [(r["estimator"], r["safety.enabled"]) for r in rows] == [
        ("raw", "true"),
        ("raw", "false"),
        ("avt", "true"),
        ("avt", "false"),
    ]
    assert all(r["n_seeds"] == "2" for r in rows)
    md = (out / "compare.md").read_text()
    assert "| estimator | safety.enabled | RMSE robot 6 [m] |" in md
    for kind in ("raw", "avt"):
        assert md.count(f"\n| {kind} | true |") == 1 and md.count(f"\n| {kind} | false |") == 1
    assert "grid `safety.enabled` = true, false" in md
    # every row has its own cost per step (time-series reruns of every cell)
    assert all(math.isfinite(_number(r["cost_per_step_us_median"])) for r in rows)


def test_safety_columns_on_rows_and_off_rows(compared) -> None:
    out, rows, _ = compared
    for r in rows:
        active = _number(r["safety_active_fraction_mean"])
        infeasible = _number(r["safety_infeasible_count_mean"])
        if r["safety.enabled"] == "true":
            assert 0.0 <= active <= 1.0 and infeasible >= 0.0
        else:
            assert math.isnan(active) and math.isnan(infeasible)
        assert _number(r["min_interrobot_distance_run_m_mean"]) > 0
        counts = {"0", "1", "2"}
        assert r["collision_runs"] in counts and r["inside_obstacle_runs"] in counts
    on = [r for r in rows if r["safety.enabled"] == "true"]
    assert all(r["collision_runs"] == "0" for r in on)  # the filter holds D in truth
    md = (out / "compare.md").read_text()
    assert "| filter active [fraction of robot-steps] |" in md and "| collisions (< D) |" in md


def test_the_off_cell_is_the_scenario_without_the_filter(compared, tmp_path: Path) -> None:
    """A row's runs are the scenario with the grid value applied: the off cell's seed-0 avt
    run is `paper-safe` with `safety.enabled = false`."""
    out, _, _ = compared
    with (out / "estimators" / "runs.csv").open() as fh:
        runs = list(csv.DictReader(fh))
    (row,) = [
        r
        for r in runs
        if r["estimator.kind"] == "avt" and r["safety.enabled"] == "false" and r["seed"] == "0"
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario(
            "paper-safe", {**SHORT, "safety.enabled": False, "estimator.kind": "avt"}
        )
    m = simulate(sc, seed=0).metrics
    assert float(row["min_interrobot_distance_run_m"]) == m["min_interrobot_distance_run_m"]
    assert row["safety_active_fraction"] == "" and m["safety_active_fraction"] is None


def test_plan_noise_sweep_and_figures_use_the_first_value(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan = load_compare(
            "paper-safe",
            ["raw", "avt"],
            2,
            noise_levels=[0.05],
            timeseries_seeds=1,
            overrides=SHORT,
            grid={"safety.enabled": [False, True]},
        )
    assert plan.cells == [{"safety.enabled": False}, {"safety.enabled": True}]
    assert plan.figure_cell == {"safety.enabled": False}
    assert plan.estimators_plan.total == 2 * 2 * 2 and len(plan.timeseries_runs) == 2 * 2
    assert plan.total == 8 + 2 * 2 + 4
    assert all(r.overrides["safety.enabled"] is False for r in plan.noise_plan.runs)


def test_figures_of_a_grid_are_those_of_its_first_cell(compared) -> None:
    out, _, _ = compared
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = run_compare(
            "paper-safe",
            ["raw", "avt"],
            2,
            out,
            noise_levels=[0.05],
            timeseries_seeds=1,
            overrides=SHORT,
            grid={"safety.enabled": [True, False]},
            workers=1,
        )
    assert result.n_run == 0  # resumed: every run of the fixture's command is there
    data = result.figure_data
    assert list(data.errors) == ["raw", "avt"]
    assert "(safety.enabled = true)" in data.error_title
    assert [r["estimator"] for r in result.table] == ["raw", "raw", "avt", "avt"]


@pytest.mark.parametrize(
    ("grid", "overrides", "needle"),
    [
        ({"safety.enabld": [True]}, {}, 'grid."safety.enabld": value true rejected'),
        ({"safety.enabled": [True, "maybe"]}, {}, 'grid."safety.enabled": value "maybe" rejected'),
        ({"safety.enabled": []}, {}, 'grid."safety.enabled": empty list'),
        ({"safety.enabled": [True, True]}, {}, "value true appears twice"),
        ({"estimator.kind": ["raw"]}, {}, "estimator.kind is what compare varies"),
        ({"safety": [True]}, {}, "not a dotted scenario key"),
        ({"safety.gamma": 2.0}, {}, "expected a list of values"),
        ({"safety.gamma": [1.0, 2.0]}, {"safety.gamma": 1.0}, "either set or swept"),
    ],
)
def test_bad_grids_fail_in_one_line_before_any_run(grid, overrides, needle) -> None:
    with pytest.raises(CompareError) as info, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load_compare("paper-safe", ["avt"], 1, overrides={**SHORT, **overrides}, grid=grid)
    assert needle in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("grid", "needle"),
    [
        ("safety.enabld=true,false", "error: --grid safety.enabld: value true rejected"),
        ("safety.enabled", "error: --grid 'safety.enabled': expected dotted.key=v1,v2"),
        ("simulation.duration=3,4", "error: --grid simulation.duration: also in the overrides"),
    ],
)
def test_cli_bad_grid_exits_2_with_one_line(grid, needle, tmp_path: Path) -> None:
    res = invoke("compare", *ARGS, "--grid", grid, "--out", str(tmp_path / "never"))
    assert one_error_line(res).startswith(needle)
    assert not (tmp_path / "never").exists()


def test_cli_repeats_a_key_once(tmp_path: Path) -> None:
    res = invoke(
        "compare", *ARGS, "--grid", "safety.enabled=true", "--grid", "safety.enabled=false",
        "--out", str(tmp_path / "never"),
    )  # fmt: skip
    assert "--grid safety.enabled: given twice" in one_error_line(res)


def test_grid_values_are_toml_or_bare_words() -> None:
    assert _grid_values("true,false") == [True, False]
    assert _grid_values("0.02, 0.05") == [0.02, 0.05]
    assert _grid_values("[4, 5, 6],[6]") == [[4, 5, 6], [6]]
    assert _grid_values("none,covariance,0.02") == ["none", "covariance", 0.02]
    assert _grid_values("rk4,euler") == ["rk4", "euler"]
    assert _option_names('grid."safety.gamma": value -1 rejected') == (
        "--grid safety.gamma: value -1 rejected"
    )
