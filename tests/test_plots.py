"""Tests for the figures of avtflock.viz: run_figures and error_figure (paper Fig. 4-9 from a
SimulationResult), compare_figures, and the helpers they share (_figure_common)."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest
from helpers import small_swarm
from matplotlib.patches import Circle

from avtflock.model.obstacles import Obstacles
from avtflock.model.reference import CircleSegment, PointSegment, Reference
from avtflock.sensing.ranging import GPSParams
from avtflock.sim.engine import simulate
from avtflock.sim.metrics import crlb_series
from avtflock.sim.results import MODE_DEAD_RECKONING, SimulationResult
from avtflock.sim.scenario import InitialConditions, Robots, Scenario, Sensors, Simulation
from avtflock.viz import _figure_common as figure_common
from avtflock.viz import compare_figures, error_figure, run_figures

N = 6
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SIMULATION = Simulation(duration=20.0, dt=0.02, record_dt=0.1, settle_time=5.0)


def _scenario(**kw: object) -> Scenario:
    base: dict[str, object] = {
        "name": "plots-test",
        "simulation": SIMULATION,
        "robots": Robots(count=N, initial=InitialConditions("random", (3.0, 5.0), (-1.0, 1.0))),
        "reference": Reference(
            (CircleSegment(0.0, (0.0, 0.0), 4.0, 400.0), PointSegment(15.0, (3.0, 1.0)))
        ),
        "sensors": Sensors(gps=GPSParams(never=[6], lost_at={3: 10.0})),
        "obstacles": Obstacles.from_arrays(circle_centers=[[4.0, 1.5]], circle_radii=[0.3]),
    }
    base.update(kw)
    return Scenario(**base)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def result() -> SimulationResult:
    """Robot 6 never has GPS, robot 3 loses it at t = 10 s; one circular obstacle."""
    return simulate(_scenario(), seed=0)


@pytest.fixture(scope="module")
def result_all_gps() -> SimulationResult:
    """Every robot always has GPS, no obstacle, a single reference segment."""
    sc = _scenario(
        simulation=dataclasses.replace(SIMULATION, duration=4.0),
        sensors=Sensors(),
        obstacles=Obstacles(),
        reference=Reference((CircleSegment(0.0, (0.0, 0.0), 4.0, 400.0),)),
    )
    return simulate(sc, seed=1)


@pytest.fixture(autouse=True)
def _close_pyplot():
    yield
    plt.close("all")


def _by_gid(ax, gid: str) -> list:
    return [a for a in (*ax.lines, *ax.patches, *ax.collections) if a.get_gid() == gid]


# --- helpers ---------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 7, 3999, 4000, 4001, 20_000, 123_457])
def test_thin_keeps_ends_and_bounds_count(n: int) -> None:
    idx = figure_common.thin(n)
    assert idx[0] == 0 and idx[-1] == n - 1
    assert np.all(np.diff(idx) > 0)
    assert idx.size <= run_figures.MAX_POINTS + 1
    if n <= run_figures.MAX_POINTS:
        np.testing.assert_array_equal(idx, np.arange(n))


def test_gps_loss_times(result: SimulationResult) -> None:
    # Robot 3 (index 2) loses GPS at 10 s; robot 6 never had it, so no loss event.
    assert run_figures.gps_loss_times(result) == [(2, pytest.approx(10.0))]
    np.testing.assert_array_equal(run_figures.denied_robots(result), [2, 5])


def test_choose_links_covers_each_denied_robot(result: SimulationResult) -> None:
    links = run_figures.choose_links(result, max_links=4)
    assert len(links) == 4
    assert {i for i, _ in links} == {2, 5}
    valid = np.isfinite(result.range_measured).sum(axis=0)
    for i, j in links:
        assert valid[i, j] > 0 and not result.gps[:, i].all() and i != j
    # Ties (every link of robot 3 has the same count) go to the lowest robot id.
    assert run_figures.choose_links(result, max_links=1) == [(2, 0)]
    assert run_figures.choose_links(result, max_links=0) == []


def test_robot_colors_distinct() -> None:
    for n in (1, 6, 10, 25):
        colors = run_figures.robot_colors(n)
        assert len(colors) == n and len(set(colors)) == n


# --- Fig. 4 ----------------------------------------------------------------------------------


def test_trajectories_artists(result: SimulationResult) -> None:
    ax = run_figures.plot_trajectories(result)
    assert len(_by_gid(ax, "trajectory")) == N
    assert len(_by_gid(ax, "belief")) == 2  # robots 3 and 6
    assert len(_by_gid(ax, "reference")) == 1
    obstacles = _by_gid(ax, "obstacle")
    assert len(obstacles) == 1 and isinstance(obstacles[0], Circle)
    assert obstacles[0].get_radius() == pytest.approx(0.3)
    assert len(_by_gid(ax, "start")) == 1 and len(_by_gid(ax, "end")) == 1
    goal = _by_gid(ax, "goal")[0].get_offsets()[0]
    np.testing.assert_allclose(goal, [3.0, 1.0])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:N] == [
        "robot 1",
        "robot 2",
        "robot 3 (GPS-denied)",
        "robot 4",
        "robot 5",
        "robot 6 (GPS-denied)",
    ]
    assert ax.get_aspect() == 1.0


def test_trajectories_belief_only_while_denied(result: SimulationResult) -> None:
    ax = run_figures.plot_trajectories(result)
    belief = _by_gid(ax, "belief")
    robot3 = belief[0].get_xydata()
    before = result.t < 10.0 - 1e-9
    assert np.all(np.isnan(robot3[before]))
    np.testing.assert_allclose(robot3[~before], result.q_belief[~before, 2])


def test_reference_breaks_at_segment_switch(result: SimulationResult) -> None:
    ax = run_figures.plot_trajectories(result)
    ref = _by_gid(ax, "reference")[0].get_xydata()
    assert np.isnan(ref).any(axis=1).sum() == 1  # one break, at the 15 s switch


def test_trajectories_walls_and_given_ax(result: SimulationResult) -> None:
    walls = Obstacles.from_arrays(
        circle_centers=[[4.0, 1.5], [2.0, 0.0]],
        circle_radii=[0.3, 0.2],
        wall_starts=[[0.0, -2.0]],
        wall_ends=[[6.0, -2.0]],
    )
    res = dataclasses.replace(
        result, scenario=dataclasses.replace(result.scenario, obstacles=walls)
    )
    fig, ax = plt.subplots()
    out = run_figures.plot_trajectories(res, ax=ax)
    assert out is ax
    assert len(_by_gid(ax, "obstacle")) == 2
    (wall,) = _by_gid(ax, "wall")
    np.testing.assert_allclose(wall.get_xydata(), [[0.0, -2.0], [6.0, -2.0]])


# --- Fig. 5 ----------------------------------------------------------------------------------


def test_positions_vs_time_artists(result: SimulationResult) -> None:
    ax_x, ax_y = run_figures.plot_positions_vs_time(result)
    for k, ax in enumerate((ax_x, ax_y)):
        lines = _by_gid(ax, "trajectory")
        assert len(lines) == N
        np.testing.assert_allclose(lines[0].get_ydata(), result.q_true[:, 0, k])
        assert len(_by_gid(ax, "reference")) == 1
        (loss,) = _by_gid(ax, "gps_loss")
        assert loss.get_xdata()[0] == pytest.approx(10.0)
        (switch,) = _by_gid(ax, "segment_start")
        assert switch.get_xdata()[0] == pytest.approx(15.0)
    assert ax_x.get_ylabel().startswith("x") and ax_y.get_ylabel().startswith("y")


def test_positions_vs_time_needs_two_axes(result: SimulationResult) -> None:
    _, ax = plt.subplots()
    with pytest.raises(ValueError, match="2 axes"):
        run_figures.plot_positions_vs_time(result, axes=[ax])


# --- Fig. 6 ----------------------------------------------------------------------------------


def test_ranges_panels(result: SimulationResult) -> None:
    axes = run_figures.plot_ranges(result)
    assert len(axes) == 4
    titles = [ax.get_title() for ax in axes]
    assert titles == [f"robot {i + 1} → robot {j + 1}" for i, j in run_figures.choose_links(result)]
    for ax in axes:
        for gid in ("measured", "filtered", "true"):
            assert len(_by_gid(ax, gid)) == 1


def test_ranges_explicit_links_and_true_range(result: SimulationResult) -> None:
    axes = run_figures.plot_ranges(result, links=[(6, 1), (3, 2)])
    assert [ax.get_title() for ax in axes] == ["robot 6 → robot 1", "robot 3 → robot 2"]
    # Each panel spans the time its link has readings: robot 3 only after its GPS loss.
    assert axes[0].get_xlim() == pytest.approx((0.0, 20.0))
    assert axes[1].get_xlim() == pytest.approx((10.0, 20.0))
    true = _by_gid(axes[0], "true")[0].get_ydata()
    expected = np.linalg.norm(result.q_true[:, 5] - result.q_true[:, 0], axis=-1)
    np.testing.assert_allclose(true, expected)
    measured = _by_gid(axes[0], "measured")[0].get_ydata()
    np.testing.assert_array_equal(measured, result.range_measured[:, 5, 0])
    with pytest.raises(ValueError, match="1-based"):
        run_figures.plot_ranges(result, links=[(0, 1)])


def test_ranges_max_links_and_given_axes(result: SimulationResult) -> None:
    assert len(run_figures.plot_ranges(result, max_links=1)) == 1
    fig, axs = plt.subplots(1, 3)
    used = run_figures.plot_ranges(result, axes=list(axs), max_links=2)
    assert len(used) == 2 and not axs[2].get_visible()


# --- Fig. 7 ----------------------------------------------------------------------------------


def test_interrobot_distances_artists(result: SimulationResult) -> None:
    ax = run_figures.plot_interrobot_distances(result)
    pairs = _by_gid(ax, "pair")
    assert len(pairs) == N * (N - 1) // 2
    np.testing.assert_allclose(
        pairs[0].get_ydata(), np.linalg.norm(result.q_true[:, 0] - result.q_true[:, 1], axis=-1)
    )
    d = result.scenario.flocking.d
    assert _by_gid(ax, "d")[0].get_ydata()[0] == pytest.approx(d)
    assert _by_gid(ax, "r")[0].get_ydata()[0] == pytest.approx(result.scenario.flocking.r)
    assert _by_gid(ax, "collision")[0].get_ydata()[0] == pytest.approx(0.5 * d)
    assert len(_by_gid(ax, "settled")) == 1


# --- estimation error ------------------------------------------------------------------------


def test_estimation_error_only_while_denied(result: SimulationResult) -> None:
    ax = error_figure.plot_estimation_error(result)
    lines = _by_gid(ax, "error")
    assert len(lines) == 2
    rms = _by_gid(ax, "error_rms")
    assert [ln.get_label() for ln in rms] == ["robot 3", "robot 6"]
    assert np.all(np.isnan(rms[0].get_ydata()[result.gps[:, 2]]))
    err3 = lines[0].get_ydata()
    assert np.all(np.isnan(err3[result.gps[:, 2]]))
    np.testing.assert_allclose(err3[~result.gps[:, 2]], result.position_error[~result.gps[:, 2], 2])
    assert ax.get_yscale() == "log"


def test_estimation_error_without_rms(result: SimulationResult) -> None:
    ax = error_figure.plot_estimation_error(result, window=0)
    assert _by_gid(ax, "error_rms") == []
    assert [ln.get_label() for ln in _by_gid(ax, "error")] == ["robot 3", "robot 6"]


def test_moving_rms_matches_loop() -> None:
    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 1.0, 200)
    x[rng.uniform(size=200) < 0.3] = np.nan
    x[:20] = np.nan
    width = 9
    got = error_figure._moving_rms(x, width)
    half = width // 2
    for k in range(x.size):
        win = x[max(0, k - half) : k + half + 1]
        win = win[np.isfinite(win)]
        if np.isnan(x[k]) or win.size < 2:
            assert np.isnan(got[k])
        else:
            assert got[k] == pytest.approx(np.sqrt(np.mean(win**2)), rel=1e-12)


def test_estimation_error_marks_dead_reckoning(result: SimulationResult) -> None:
    mode = np.array(result.mode)
    mode[50:60, 5] = MODE_DEAD_RECKONING
    res = dataclasses.replace(result, mode=mode)
    ax = error_figure.plot_estimation_error(res)
    (marks,) = _by_gid(ax, "dead_reckoning")
    np.testing.assert_allclose(marks.get_offsets()[:, 0], result.t[50:60])


def test_estimation_error_draws_the_posterior_crlb(result: SimulationResult) -> None:
    from avtflock.sensing.ranging import OdometryParams
    from avtflock.sim.metrics import posterior_crlb_series

    # without odometry noise the bound is 0 (exact dead reckoning) and is not drawn
    assert _by_gid(error_figure.plot_estimation_error(result), "posterior_crlb") == []
    sensors = dataclasses.replace(result.scenario.sensors, odometry=OdometryParams(0.02, 0.02))
    noisy = dataclasses.replace(result.scenario, sensors=sensors)
    result = dataclasses.replace(result, scenario=noisy)
    ax = error_figure.plot_estimation_error(result)
    lines = _by_gid(ax, "posterior_crlb")
    assert len(lines) == 2  # robots 3 and 6
    expected = posterior_crlb_series(result)
    for line, i in zip(lines, (2, 5), strict=True):
        y = line.get_ydata()
        ok = expected[:, i] > 0
        assert ok.sum() > 10 and np.all(np.isnan(y[result.gps[:, i]]))
        np.testing.assert_allclose(y[ok], expected[ok, i])


def test_estimation_error_draws_the_crlb(result: SimulationResult) -> None:
    ax = error_figure.plot_estimation_error(result)
    bounds = _by_gid(ax, "crlb")
    assert len(bounds) == 2  # robots 3 and 6
    expected = crlb_series(result)
    for line, i in zip(bounds, (2, 5), strict=True):
        y = line.get_ydata()
        assert np.all(np.isnan(y[result.gps[:, i]]))
        ok = np.isfinite(expected[:, i])
        assert ok.sum() > 10
        np.testing.assert_allclose(y[ok], expected[ok, i])
    assert "Cramér–Rao bound" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_moving_mean_matches_loop() -> None:
    rng = np.random.default_rng(4)
    x = rng.normal(size=100)
    x[rng.uniform(size=100) < 0.3] = np.nan
    got = figure_common.moving_mean(x, 7)
    for k in range(x.size):
        win = x[max(0, k - 3) : k + 4]
        win = win[np.isfinite(win)]
        if np.isnan(x[k]) or win.size < 2:
            assert np.isnan(got[k])
        else:
            assert got[k] == pytest.approx(np.mean(win), rel=1e-12, abs=1e-15)


# --- comparing estimators --------------------------------------------------------------------


def test_error_vs_time_panels_lines_and_bound() -> None:
    t = np.arange(200) * 0.1
    err = np.full((200, 2), 0.05)
    err[:50, 0] = np.nan  # robot 3 has GPS at first
    errors = {"raw": err, "avt": err / 3}
    crlb = np.full((200, 2), 0.04)
    axes = compare_figures.plot_error_vs_time(t, errors, [3, 6], crlb, window=0)
    assert [ax.get_title() for ax in axes] == ["robot 3", "robot 6"]
    lines = _by_gid(axes[0], "error_vs_time")
    assert [ln.get_label() for ln in lines] == ["raw", "avt"]
    assert np.all(np.isnan(lines[0].get_ydata()[:50]))
    np.testing.assert_allclose(lines[1].get_ydata()[50:], 0.05 / 3)
    (bound,) = _by_gid(axes[1], "crlb")
    np.testing.assert_allclose(bound.get_ydata(), 0.04)
    assert lines[0].get_color() != lines[1].get_color()
    assert axes[0].get_yscale() == "log"
    # Smoothed: a constant stays constant; too few axes is an error.
    smooth = compare_figures.plot_error_vs_time(t, errors, [3, 6], None, window=2.0)
    assert _by_gid(smooth[0], "crlb") == []
    np.testing.assert_allclose(_by_gid(smooth[1], "error_vs_time")[0].get_ydata(), 0.05)
    with pytest.raises(ValueError, match="needs 2 axes"):
        compare_figures.plot_error_vs_time(t, errors, [3, 6], axes=[axes[0]])
    posterior = np.full((200, 2), 0.004)
    withp = compare_figures.plot_error_vs_time(
        t, errors, [3, 6], crlb, window=0, posterior=posterior
    )
    (pline,) = _by_gid(withp[0], "posterior_crlb")
    np.testing.assert_allclose(pline.get_ydata(), 0.004)
    assert pline.get_label() == "posterior CRLB"


def test_rmse_vs_noise_error_bars_and_bound(tmp_path: Path) -> None:
    sigma = [0.02, 0.05, 0.1]
    mean = np.array([[0.01], [0.025], [0.05]])
    ci = np.array([[0.002], [np.nan], [0.02]])
    rmse = {"raw": (3 * mean, ci), "avt": (mean, ci)}
    crlb = (2 * mean, np.zeros_like(mean))
    (ax,) = compare_figures.plot_rmse_vs_noise(sigma, rmse, [6], crlb)
    lines = _by_gid(ax, "rmse_vs_noise")
    assert len(lines) == 2
    assert [c.get_label() for c in ax.containers] == ["raw", "avt", "CRLB"]
    np.testing.assert_allclose(lines[1].get_ydata(), mean[:, 0])
    # Shifted sideways by at most a few percent, so error bars stay apart.
    np.testing.assert_allclose(lines[1].get_xdata(), sigma, rtol=0.05)
    (bound,) = _by_gid(ax, "crlb")
    np.testing.assert_allclose(bound.get_ydata(), 2 * mean[:, 0])
    assert ax.get_xscale() == ax.get_yscale() == "log"
    lo, hi = ax.get_ylim()
    assert lo <= 0.008 and hi >= 0.21
    (axp,) = compare_figures.plot_rmse_vs_noise(sigma, rmse, [6], crlb, posterior=(mean / 5, ci))
    assert [c.get_label() for c in axp.containers] == ["raw", "avt", "CRLB", "posterior CRLB"]
    (pline,) = _by_gid(axp, "posterior_crlb")
    np.testing.assert_allclose(pline.get_ydata(), mean[:, 0] / 5)
    path = compare_figures.save_rmse_vs_noise(tmp_path / "r.png", sigma, rmse, [6], crlb, title="t")
    assert path.read_bytes()[:8] == PNG_MAGIC
    path = compare_figures.save_error_vs_time(
        tmp_path / "e.png", np.arange(5.0), {"avt": np.ones((5, 0))}, [], None
    )
    assert path.read_bytes()[:8] == PNG_MAGIC  # no GPS-denied robot: an empty panel


def test_estimator_colors_are_fixed() -> None:
    from avtflock.sim.scenario import ESTIMATOR_KINDS

    colors = [compare_figures.estimator_color(k) for k in ESTIMATOR_KINDS]
    assert len(set(colors)) == len(colors)
    assert compare_figures.estimator_color("nonsense") == (0.5, 0.5, 0.5, 1.0)


# --- no GPS-denied robot, no obstacle --------------------------------------------------------


def _texts(ax) -> list[str]:
    return [t.get_text() for t in ax.texts]


def test_all_gps_run(result_all_gps: SimulationResult) -> None:
    ax = run_figures.plot_trajectories(result_all_gps)
    assert len(_by_gid(ax, "trajectory")) == N
    assert _by_gid(ax, "belief") == [] and _by_gid(ax, "obstacle") == []
    ax_x, _ = run_figures.plot_positions_vs_time(result_all_gps)
    assert _by_gid(ax_x, "gps_loss") == [] and _by_gid(ax_x, "segment_start") == []
    (ax,) = run_figures.plot_ranges(result_all_gps)
    assert _texts(ax) == ["no GPS-denied robot"]
    ax = error_figure.plot_estimation_error(result_all_gps)
    assert _texts(ax) == ["no GPS-denied robot"]
    assert len(_by_gid(run_figures.plot_interrobot_distances(result_all_gps), "pair")) == 15


# --- saving ----------------------------------------------------------------------------------


def _check_pngs(paths: list[Path], out: Path) -> None:
    assert [p.name for p in paths] == list(run_figures.FIGURE_FILES)
    for p in paths:
        assert p.parent == out and p.stat().st_size > 2_000
        assert p.read_bytes()[:8] == PNG_MAGIC
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary left


def test_save_figures(result: SimulationResult, tmp_path: Path) -> None:
    plt.close("all")
    backend = matplotlib.get_backend()
    out = tmp_path / "run" / "sub"
    paths = run_figures.save_figures(result, out)
    _check_pngs(paths, out)
    assert plt.get_fignums() == []
    assert matplotlib.get_backend() == backend
    # Saving again overwrites in place (str path accepted too).
    assert run_figures.save_figures(result, str(out)) == paths
    _check_pngs(paths, out)
    assert plt.get_fignums() == []


def test_save_figures_all_gps(result_all_gps: SimulationResult, tmp_path: Path) -> None:
    plt.close("all")
    _check_pngs(run_figures.save_figures(result_all_gps, tmp_path), tmp_path)
    assert plt.get_fignums() == []


def test_save_figures_long_run_is_fast(result: SimulationResult, tmp_path: Path) -> None:
    # 20 100 samples × 6 robots, built by repeating the real run's samples.
    rep = 100
    kw = {
        k: np.repeat(getattr(result, k), rep, axis=0)
        for k in (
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
    }
    kw["t"] = np.linspace(0.0, result.t[-1], kw["q_true"].shape[0])
    big = dataclasses.replace(result, **kw)
    start = time.perf_counter()
    paths = run_figures.save_figures(big, tmp_path)
    elapsed = time.perf_counter() - start
    assert len(paths) == 5
    assert elapsed < 10.0  # budget 5 s on an idle machine; slack for loaded CI
    ax = run_figures.plot_interrobot_distances(big)
    assert all(ln.get_xdata().size <= run_figures.MAX_POINTS + 1 for ln in _by_gid(ax, "pair"))


# --- large swarms ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def swarm_result() -> SimulationResult:
    """300 robots (cell lists), 2 s recorded every step; 45 never have GPS, ~38 lose it."""
    return small_swarm(
        4,
        simulation__duration=2.0,
        simulation__record_dt=0.02,
        sensors__gps__denied_fraction=0.15,
        sensors__gps__loss_fraction=0.15,
        sensors__gps__loss_window=[0.2, 1.8],
    )


def _legend_texts(ax) -> list[str]:
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def test_large_swarm_figures_have_no_per_robot_legend(swarm_result: SimulationResult) -> None:
    res = swarm_result
    assert res.n_robots > run_figures.MAX_DRAWN_ROBOTS
    assert len(run_figures.gps_loss_times(res)) > run_figures.MAX_LEGEND_ROBOTS
    assert run_figures.denied_robots(res).size > run_figures.MAX_LEGEND_ROBOTS
    axes = [
        run_figures.plot_trajectories(res),
        *run_figures.plot_positions_vs_time(res),
        run_figures.plot_interrobot_distances(res),
        error_figure.plot_estimation_error(res),
    ]
    for ax in axes:
        texts = _legend_texts(ax)
        assert len(texts) <= 10, texts
        assert not any(t.startswith("robot ") for t in texts), texts
        # GPS losses: one light collection, one legend entry at most
        assert len(_by_gid(ax, "gps_loss")) <= 1
    traj, pos_x = axes[0], axes[1]
    assert "paths of 200 of 300 robots (evenly spaced ids)" in _legend_texts(traj)
    assert "200 of 300 robots (evenly spaced ids)" in _legend_texts(pos_x)
    assert "GPS losses (" in " ".join(_legend_texts(pos_x))
    # one collection of the robots drawn, every robot's start and end
    (paths,) = _by_gid(traj, "trajectory")
    assert len(paths.get_segments()) == run_figures.MAX_DRAWN_ROBOTS
    np.testing.assert_allclose(paths.get_segments()[0], res.q_true[:, 0])
    np.testing.assert_allclose(paths.get_segments()[-1], res.q_true[:, -1])
    assert _by_gid(traj, "start")[0].get_xdata().size == res.n_robots
    (curves,) = _by_gid(pos_x, "trajectory")
    assert len(curves.get_segments()) == run_figures.MAX_DRAWN_ROBOTS
    # estimation error: statistics over the robots without GPS, no per-robot line
    err = axes[-1]
    assert _by_gid(err, "error") == [] and _by_gid(err, "error_rms") == []
    (median,) = _by_gid(err, "error_median")
    e = np.where(res.gps, np.nan, res.position_error)
    e = np.where(e > 0, e, np.nan)
    k = res.t.size // 2
    assert median.get_ydata()[k] == pytest.approx(np.nanmedian(e[k]))
    assert len(_by_gid(err, "error_band")) == 1


def test_few_robots_keep_their_legend(result: SimulationResult) -> None:
    # the paper's figures (6 robots) are unchanged: one legend entry per robot
    assert (
        sum(t.startswith("robot ") for t in _legend_texts(run_figures.plot_trajectories(result)))
        == N
    )
    ax_x, _ = run_figures.plot_positions_vs_time(result)
    assert [t for t in _legend_texts(ax_x) if t.startswith("robot ")][:N] == [
        f"robot {i + 1}" for i in range(N)
    ]
    assert "robot 3 loses GPS (t = 10 s)" in _legend_texts(ax_x)


def test_shown_robots_and_colors() -> None:
    np.testing.assert_array_equal(run_figures.shown_robots(5), np.arange(5))
    ids = run_figures.shown_robots(10_000, 200)
    assert ids.size == 200 and ids[0] == 0 and ids[-1] == 9_999 and np.all(np.diff(ids) > 0)
    np.testing.assert_array_equal(run_figures.shown_robots(np.array([3, 8, 9]), 2), [3, 9])
    assert run_figures.count_text(100_000) == "100 000"
    colors = run_figures.robot_colors(100_000)  # vectorised: fast for huge swarms
    assert len(colors) == 100_000 and len(colors[0]) == 4


def test_save_figures_of_a_large_swarm_is_fast(
    swarm_result: SimulationResult, tmp_path: Path
) -> None:
    calls: list[tuple[int, int]] = []
    start = time.perf_counter()
    paths = run_figures.save_figures(
        swarm_result, tmp_path, progress=lambda k, n: calls.append((k, n))
    )
    elapsed = time.perf_counter() - start
    _check_pngs(paths, tmp_path)
    assert calls == [(k, 5) for k in range(1, 6)]  # one tick per figure
    assert elapsed < 30.0  # ≈ 5 s on an idle machine; slack for a loaded one


def test_compare_figure_title_is_not_clipped(monkeypatch, tmp_path: Path) -> None:
    title = (
        "paper: position error of GPS-denied robots, mean over seeds 0–2 (of 20 seeds); "
        "CRLB dashed, posterior CRLB dotted (means over the same runs)"
    )
    seen = []
    save = compare_figures.save_png

    def spy(fig, path):
        save(fig, path)  # draws: the layout and the wrapped title are final
        renderer = fig.canvas.get_renderer()
        seen.append((fig._suptitle.get_window_extent(renderer), fig.bbox, fig._suptitle))

    monkeypatch.setattr(compare_figures, "save_png", spy)
    t = np.arange(100.0)
    for ids in ([6], [3, 6]):  # one panel: narrower than the title
        errors = {"avt": np.ones((100, len(ids))), "raw": 2 * np.ones((100, len(ids)))}
        compare_figures.save_error_vs_time(tmp_path / "e.png", t, errors, ids, None, title)
    mean = np.array([[0.01], [0.02]])
    compare_figures.save_rmse_vs_noise(tmp_path / "r.png", [0.02, 0.05], {"avt": (mean, mean)}, [6],
                             title=title)  # fmt: skip
    assert len(seen) == 3
    for box, fig_box, text in seen:
        assert fig_box.x0 <= box.x0 and box.x1 <= fig_box.x1, (box, fig_box)
        assert fig_box.y0 <= box.y0 and box.y1 <= fig_box.y1, (box, fig_box)
        assert text.get_text().replace("\n", " ") == title  # wrapped, not cut
    assert "\n" in seen[0][2].get_text()
