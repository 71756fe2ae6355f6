"""Reliability at the edges (issue 9): the CLI's one error boundary, memory and time estimates
before a run starts, placement that cannot succeed, suspicious inputs, titles with overrides."""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np
import pytest
from helpers import run_cli
from hypothesis import given, settings
from hypothesis import strategies as st

from avtflock import cli
from avtflock.cli import _commands
from avtflock.io.config import (
    ScenarioError,
    ScenarioWarning,
    changed_keys,
    describe_changes,
    load_config,
    load_scenario,
)
from avtflock.sim.engine import (
    InitialPlacementError,
    RunTooLargeError,
    check_memory,
    estimate_memory,
    initial_poses,
    placement_capacity,
    simulate,
)
from avtflock.sim.scenario import InitialConditions

# ---------------------------------------------------------------- the error boundary


def _main(monkeypatch, capsys, *argv: str) -> tuple[int, str]:
    """``avtflock ARGV`` through the console script's entry point, in this process."""
    monkeypatch.setattr(sys, "argv", ["avtflock", *argv])
    with pytest.raises(SystemExit) as info:
        cli.main()
    code = info.value.code
    return (0 if code is None else int(code)), capsys.readouterr().err


@pytest.mark.parametrize(
    ("exc", "code", "words"),
    [
        (RuntimeError("boom"), 1, "internal error: RuntimeError: boom"),
        (KeyError("q_true"), 1, "internal error: KeyError"),
        (PermissionError(13, "Permission denied", "/x/y"), 2, "error: /x/y: Permission denied"),
        (OSError(28, "No space left on device", "/x/z"), 2, "/x/z: no space left on the device"),
        (MemoryError(), 2, "error: out of memory; shorten simulation.duration"),
        (KeyboardInterrupt(), 130, "interrupted"),
        (EOFError("No data left in file"), 1, "internal error: EOFError"),
    ],
)
def test_every_exception_is_one_line_with_its_exit_code(
    exc, code, words, monkeypatch, capsys, tmp_path
):
    def explode(*args, **kwargs):
        raise exc

    monkeypatch.setenv("AVTFLOCK_LOG_DIR", str(tmp_path / "logs"))
    monkeypatch.delenv("AVTFLOCK_DEBUG", raising=False)
    monkeypatch.setattr(_commands, "to_toml", explode)  # `show` calls it after loading
    got, err = _main(monkeypatch, capsys, "show", "paper")
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert got == code, err
    assert len(lines) == 1, err
    assert words in lines[0]
    assert "Traceback" not in err
    logs = list((tmp_path / "logs").glob("internal-error-*.log"))
    if code == 1:  # the traceback is kept where the line says
        assert len(logs) == 1 and str(logs[0]) in lines[0]
        assert "Traceback" in logs[0].read_text()
    else:
        assert not logs


def test_debug_environment_variable_reraises(monkeypatch, capsys):
    def explode(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setenv("AVTFLOCK_DEBUG", "1")
    monkeypatch.setattr(_commands, "to_toml", explode)
    monkeypatch.setattr(sys, "argv", ["avtflock", "show", "paper"])
    with pytest.raises(RuntimeError, match="boom"):
        cli.main()


# ---------------------------------------------------------------- memory and time estimates


def test_memory_estimate_counts_the_recorded_series():
    sc = load_scenario("paper")  # 9 501 samples of 6 robots, (6, 6) ranges
    samples = sc.n_steps // sc.record_every + 2
    per_sample = 6 * (9 * 8 + 2) + 2 * 8 * 36 + 16
    assert estimate_memory(sc, cells=False) == int(2.0 * samples * per_sample)
    assert estimate_memory(sc, cells=True) < estimate_memory(sc, cells=False)


def test_a_run_too_large_for_memory_is_refused_before_allocating():
    sc = load_scenario("paper", {"simulation.duration": 1e7})  # ≈ 193 GiB of series
    with pytest.raises(RunTooLargeError) as info:
        check_memory(sc, cells=False, available=16 * 2**30)
    text = str(info.value)
    assert "\n" not in text
    for word in ("GiB", "simulation.record_dt", "simulation.duration", "robots.count"):
        assert word in text
    check_memory(load_scenario("paper"), cells=False, available=16 * 2**30)  # fits: no error


def test_cli_refuses_a_huge_run_in_one_line_fast(tmp_path):
    start = time.perf_counter()
    res = run_cli("run", "paper", "--set", "simulation.duration=1e7", "--out", str(tmp_path / "x"))
    assert res.returncode == 2, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "GiB" in lines[0], res.stderr
    assert time.perf_counter() - start < 30  # interpreter + imports; nothing is simulated
    assert not (tmp_path / "x").exists()


def test_long_runs_are_announced_with_the_key_to_change(capsys):
    _commands._warn_if_long(load_scenario("paper", {"simulation.dt": 1e-5}))  # 9.5e7 steps
    err = capsys.readouterr().err
    assert "warning:" in err and "simulation.dt" in err and "95,000,000 steps" in err
    _commands._warn_if_long(load_scenario("paper"))
    assert capsys.readouterr().err == ""


# ---------------------------------------------------------------- initial placement


def test_placement_capacity_hand_value():
    # box 3 × 3 m grown by s/2 per side: 3.5 × 3.5 m; disks of diameter 0.5 m: 0.196 m² each
    init = InitialConditions(kind="random", x_range=(0, 3), y_range=(0, 3), min_spacing=0.5)
    assert placement_capacity(init) == pytest.approx(0.547 * 12.25 / (np.pi * 0.0625))
    assert placement_capacity(InitialConditions(min_spacing=0.0)) == np.inf


def test_impossible_placement_fails_in_under_a_second_with_the_numbers():
    sc = load_scenario("paper", {"robots.count": 100_000, "simulation.duration": 1})
    start = time.perf_counter()
    with pytest.raises(InitialPlacementError) as info:
        simulate(sc)
    assert time.perf_counter() - start < 1.0
    text = str(info.value)
    for part in ("100000 robots", "0.5 m apart", "9 m²", "fits about 34", "x_range"):
        assert part in text, text


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 60),
    spacing=st.floats(0.0, 0.6),
    seed=st.integers(0, 2**32 - 1),
)
def test_random_placement_keeps_its_spacing(n, spacing, seed):
    init = InitialConditions(kind="random", x_range=(-2, 2), y_range=(-1, 1), min_spacing=spacing)
    try:
        pose = initial_poses(init, n, np.random.default_rng(seed))
    except InitialPlacementError:
        assert n > 0.2 * placement_capacity(init)  # only refused when the box is crowded
        return
    pos = pose[:, :2]
    assert pose.shape == (n, 3)
    assert np.all((pos >= [-2, -1]) & (pos <= [2, 1]))
    if n > 1:
        gaps = np.linalg.norm(pos[:, None] - pos[None], axis=-1)[np.triu_indices(n, 1)]
        assert gaps.min() >= spacing


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("swarm", {"robots.count": 10_000}),  # the lattice grows over the obstacle field
        ("paper", {"obstacles.circles": [{"center": [4, 0], "radius": 0.8}]}),  # in the box
    ],
)
def test_placement_keeps_robots_out_of_obstacles(name, overrides):
    from avtflock.model.obstacles import obstacle_clearance

    sc = load_scenario(name, overrides)
    for seed in range(3):
        init = sc.robots.initial
        pose = initial_poses(init, sc.robots.count, np.random.default_rng(seed), sc.obstacles)
        spacing = init.spacing if init.kind == "lattice" else init.min_spacing
        margin = 0.5 * spacing - init.jitter * init.spacing * (init.kind == "lattice")
        assert obstacle_clearance(sc.obstacles, pose[:, :2]).min() > margin


def _lattice_rows(pos: np.ndarray, center_y: float, spacing: float) -> np.ndarray:
    """Each position's hexagonal-lattice row (rows are √3/2 spacings apart in y)."""
    return np.round((pos[:, 1] - center_y) / (spacing * np.sqrt(3.0) / 2.0))


@pytest.mark.parametrize("n", [1, 7, 19, 200, 1000])
def test_lattice_sites_are_the_nearest_and_numbered_row_by_row(n):
    """The n sites nearest the center (a hexagon of 1, 7, 19 … sites is exact), numbered by
    lattice row (increasing y), each row by increasing x: neighbours near in index."""
    s = 0.41
    init = InitialConditions(kind="lattice", spacing=s, center=(1.0, -2.0), jitter=0.0)
    pos = initial_poses(init, n, np.random.default_rng(0))[:, :2]
    row = _lattice_rows(pos, -2.0, s)
    assert np.all(np.diff(row) >= 0)
    same_row = np.diff(row) == 0
    assert np.all(np.diff(pos[:, 0])[same_row] > 0.99 * s)  # one spacing apart along a row
    radius = np.hypot(pos[:, 0] - 1.0, pos[:, 1] + 2.0)
    hexagon = {1: 0, 7: 1, 19: 2}  # full hexagons: exactly the sites within 0, 1, 2 spacings
    if n in hexagon:
        assert radius.max() <= hexagon[n] * s + 1e-9
    # nearest: every site left out lies at least as far as the farthest kept (checked
    # on a larger placement, which contains these sites)
    more = initial_poses(init, 4 * n + 20, np.random.default_rng(0))[:, :2]
    rest = more[~(np.abs(more[:, None] - pos[None]).sum(-1) < 1e-9).any(1)]
    assert len(rest) == len(more) - n  # every site kept is one of the larger placement's
    assert np.hypot(rest[:, 0] - 1.0, rest[:, 1] + 2.0).min() >= radius.max() - 1e-9


def test_lattice_numbering_with_an_obstacle_in_the_patch():
    """Sites skipped for an obstacle leave gaps in their rows; the rest stay numbered row by
    row and clear of it."""
    from avtflock.model.obstacles import Obstacles, obstacle_clearance

    s = 0.41
    init = InitialConditions(kind="lattice", spacing=s, center=(0.0, 0.0), jitter=0.0)
    circle = Obstacles.from_arrays(circle_centers=[[1.0, 0.5]], circle_radii=[0.8])
    pos = initial_poses(init, 300, np.random.default_rng(0), circle)[:, :2]
    assert obstacle_clearance(circle, pos).min() > 0.5 * s
    row = _lattice_rows(pos, 0.0, s)
    assert np.all(np.diff(row) >= 0)
    gaps = np.diff(pos[:, 0])[np.diff(row) == 0]
    assert np.all(gaps > 0.99 * s) and gaps.max() > 2.5 * s  # a row cut by the obstacle


def test_placement_without_obstacles_nearby_is_unchanged():
    """The obstacle test only skips candidates: with none near, the draws are the same."""
    sc = load_scenario("paper")
    with_obstacles = initial_poses(sc.robots.initial, 6, np.random.default_rng(3), sc.obstacles)
    without = initial_poses(sc.robots.initial, 6, np.random.default_rng(3))
    assert with_obstacles.tobytes() == without.tobytes()


# ---------------------------------------------------------------- suspicious input


def _warnings_of(overrides: dict) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        load_config("paper", overrides)
    return [str(w.message) for w in caught if issubclass(w.category, ScenarioWarning)]


@pytest.mark.parametrize("name", ["paper", "paper-table1", "swarm"])
def test_builtins_give_no_warning(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        load_config(name)


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        ({"sensors.gps.never": [6, 6]}, "sensors.gps.never: robot ids listed twice: [6]"),
        ({"simulation.record_dt": 0.03}, "recorded every 2 steps (0.04 s)"),
        (
            {
                "robots.initial.kind": "given",
                "robots.initial.positions": [[0, 4], [1, 0], [2, 0], [3, 0], [4, 0], [5, 0]],
            },
            "obstacles.circles: obstacle 1 (1-based) contains some of robots.initial.positions",
        ),
        ({"reference.segments.1.position": [0, 4]}, "lies inside the obstacle"),
    ],
)
def test_suspicious_inputs_are_named_in_a_warning(overrides, key):
    messages = _warnings_of(overrides)
    assert any(key in m for m in messages), messages


def test_a_boolean_is_not_a_robot_count():
    with pytest.raises(ScenarioError, match="robots.count: Input should be a valid integer"):
        load_config("paper", {"robots.count": True})


def test_an_inline_table_override_keeps_the_other_keys():
    cfg = load_config("paper", {"simulation": {"duration": 10.0, "settle_time": 1.0}})
    base = load_config("paper")
    assert cfg.simulation.duration == 10.0
    assert cfg.simulation.dt == base.simulation.dt
    assert cfg.simulation.record_dt == base.simulation.record_dt
    # a parameter whose value is a table is replaced, not merged
    assert load_config("paper", {"sensors.gps.lost_at": {}}).sensors.gps.lost_at == {}
    nested = load_config("paper", {"sensors": {"gps": {"never": [5]}}})
    assert nested.sensors.gps.never == [5] and nested.sensors.gps.lost_at == {3: 600.0}
    assert nested.sensors.range == base.sensors.range


# ---------------------------------------------------------------- titles say what changed


def test_changed_keys_are_the_overrides():
    sc = load_scenario("paper", {"sensors.range.noise_std": 0.1, "sensors.gps.never": [5, 6]})
    assert changed_keys(sc) == {"sensors.range.noise_std": 0.1, "sensors.gps.never": [5, 6]}
    assert describe_changes(changed_keys(sc)) == (
        "sensors.range.noise_std=0.1, sensors.gps.never=[5, 6]"
    )
    assert changed_keys(load_scenario("paper")) == {}
    many = {f"k{i}": i for i in range(6)}
    assert describe_changes(many, limit=4) == "k0=0, k1=1, k2=2, k3=3 +2 more"


def test_figure_titles_show_the_overrides(tmp_path):
    from avtflock.viz.run_figures import save_figures

    sc = load_config("paper", {"simulation.duration": 20.0, "simulation.settle_time": 5.0})
    result = simulate(sc)
    seen: list[str] = []
    import matplotlib.figure

    original = matplotlib.figure.Figure.suptitle

    def spy(self, t, **kw):
        seen.append(t)
        return original(self, t, **kw)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(matplotlib.figure.Figure, "suptitle", spy)
        save_figures(result, tmp_path)
    assert seen and all("simulation.duration=20.0" in t for t in seen), seen


# ---------------------------------------------------------------- sweeps from scripts


def test_an_unguarded_script_is_told_to_add_the_main_guard(tmp_path, monkeypatch):
    import __main__
    from avtflock.experiments import _executors

    script = tmp_path / "script.py"
    script.write_text(
        "from avtflock.experiments.compare import run_compare\n"
        "def helper():\n    run_compare('paper', ['avt'])\n"
        "res = run_compare('paper', ['avt', 'raw'], seeds=5)\n"
    )
    monkeypatch.setattr(__main__, "__file__", str(script), raising=False)
    assert _executors._unguarded_main_call()
    script.write_text(
        "from avtflock.experiments.compare import run_compare\n"
        "if __name__ == '__main__':\n    run_compare('paper', ['avt', 'raw'], seeds=5)\n"
    )
    assert not _executors._unguarded_main_call()
