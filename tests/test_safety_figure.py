"""The safety filter's run outputs (issue 13): ``safety_status`` saved in ``timeseries.npz`` and
read back (older run directories without it still load), and the figure of the filter's
interventions over time (``safety.png``, viz/safety_figure.py): written by ``save_figures``
and shown in the report when the filter is on, its curves equal to what the run's series
give, and no figure when the filter is off."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from avtflock import load_scenario, simulate
from avtflock.io.rundir import RunDirectoryError, load_run, save_run
from avtflock.viz import safety_figure
from avtflock.viz._figure_common import agg_figure
from avtflock.viz.report import write_report
from avtflock.viz.run_figures import FIGURE_FILES, figure_files, save_figures
from avtflock.viz.safety_figure import SAFETY_FIGURE_FILE, plot_safety, safety_series

PNG = b"\x89PNG\r\n\x1a\n"


def _run(name: str, **sets):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # settle time >= duration of a short run
        return simulate(load_scenario(name, sets), seed=0)


@pytest.fixture(scope="module")
def safe():
    """paper-safe for 20 s: the filter active from the start (robots spread out at random)."""
    return _run("paper-safe", **{"simulation.duration": 20.0})


@pytest.fixture(scope="module")
def plain():
    return _run("paper", **{"simulation.duration": 5.0})


def _lines(ax, gid: str):
    return [ln for ln in ax.get_lines() if ln.get_gid() == gid]


# ---------------------------------------------------------------- timeseries.npz


def test_safety_status_is_saved_and_loaded(safe, tmp_path: Path) -> None:
    save_run(safe, tmp_path / "run")
    with np.load(tmp_path / "run" / "timeseries.npz") as data:
        assert "safety_status" in data.files and data["safety_status"].dtype == np.int8
    back = load_run(tmp_path / "run")
    assert back.safety_status is not None and back.safety_status.dtype == np.int8
    np.testing.assert_array_equal(back.safety_status, safe.safety_status)
    assert back.safety_counts is None  # totals are in metrics.json
    assert back.metrics["safety_active_fraction"] == safe.metrics["safety_active_fraction"]


def test_runs_without_the_filter_and_older_run_directories_load_without_it(
    safe, plain, tmp_path: Path
) -> None:
    save_run(plain, tmp_path / "plain")
    with np.load(tmp_path / "plain" / "timeseries.npz") as data:
        assert "safety_status" not in data.files
    assert load_run(tmp_path / "plain").safety_status is None
    # A filtered run saved before safety_status was written: the same files without it.
    save_run(safe, tmp_path / "old")
    npz = tmp_path / "old" / "timeseries.npz"
    with np.load(npz) as data:
        arrays = {k: data[k] for k in data.files if k != "safety_status"}
    np.savez_compressed(npz, **arrays)
    old = load_run(tmp_path / "old")
    assert old.safety_status is None and old.scenario.safety.enabled
    assert figure_files(old) == FIGURE_FILES


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda s: s[:, :-1], "safety_status has shape"),
        (lambda s: s.astype(np.float64), "safety_status has dtype float64"),
        (lambda s: np.where(s == 0, 4, s).astype(np.int8), "safety_status has values outside"),
    ],
)
def test_a_corrupt_safety_status_is_one_line(safe, tmp_path: Path, change, message) -> None:
    save_run(safe, tmp_path / "run")
    npz = tmp_path / "run" / "timeseries.npz"
    with np.load(npz) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["safety_status"] = change(arrays["safety_status"])
    np.savez_compressed(npz, **arrays)
    with pytest.raises(RunDirectoryError, match=message) as exc:
        load_run(tmp_path / "run")
    assert "\n" not in str(exc.value)


# ---------------------------------------------------------------- the figure


def test_save_figures_writes_safety_png_with_the_filter_only(safe, plain, tmp_path: Path) -> None:
    calls = []
    paths = save_figures(safe, tmp_path / "on", progress=lambda k, n: calls.append((k, n)))
    assert (
        [p.name for p in paths] == [*FIGURE_FILES, SAFETY_FIGURE_FILE] == list(figure_files(safe))
    )
    assert (tmp_path / "on" / SAFETY_FIGURE_FILE).read_bytes().startswith(PNG)
    assert calls == [(k, 6) for k in range(1, 7)]
    paths = save_figures(plain, tmp_path / "off")
    assert [p.name for p in paths] == list(FIGURE_FILES) == list(figure_files(plain))
    assert not (tmp_path / "off" / SAFETY_FIGURE_FILE).exists()


def test_the_curves_are_the_runs_fractions_and_true_distances(safe) -> None:
    fig = agg_figure((8, 6))
    top, bottom = plot_safety(safe, axes=list(fig.subplots(2, 1, sharex=True)))
    status = safe.safety_status
    assert safe.t.size <= safety_figure.MAX_POINTS  # not thinned: every sample drawn
    (active,) = _lines(top, "active")
    (infeasible,) = _lines(top, "infeasible")
    np.testing.assert_array_equal(active.get_xdata(), safe.t)
    np.testing.assert_allclose(active.get_ydata(), (status >= 1).mean(axis=1), rtol=0, atol=0)
    np.testing.assert_allclose(infeasible.get_ydata(), (status == 2).mean(axis=1), atol=0)
    assert 0 < np.mean(active.get_ydata()) <= 1  # robots start closer than the lattice
    # closest two robots and closest approach to the obstacle (a circle), true positions
    sc = safe.scenario
    closest = np.array([pdist(q).min() for q in safe.q_true])
    (dist,) = _lines(bottom, "min_distance")
    np.testing.assert_allclose(dist.get_ydata(), closest, rtol=1e-12)
    (centre,), (radius,) = sc.obstacles.circle_centers, sc.obstacles.circle_radii
    clearance = (np.linalg.norm(safe.q_true - centre, axis=-1) - radius).min(axis=1)
    (clear,) = _lines(bottom, "min_clearance")
    np.testing.assert_allclose(clear.get_ydata(), clearance, rtol=1e-12)
    (bound,) = _lines(bottom, "min_distance_bound")
    np.testing.assert_allclose(bound.get_ydata(), 0.5 * sc.flocking.d, rtol=1e-12)
    (margin,) = _lines(bottom, "obstacle_margin")
    np.testing.assert_array_equal(margin.get_ydata(), sc.safety.obstacle_margin)
    # the filter holds the bound in truth here (2 cm margin for the estimates' errors)
    assert closest.min() >= 0.5 * sc.flocking.d and clearance.min() >= 0.0
    fig.clear()


def test_fractions_of_a_known_status_and_thinning(plain) -> None:
    """A designed status (robots 0..k−1 modified at sample k mod N, robot N−1 infeasible at odd
    samples), on a long run: the fractions at the thinned samples."""
    t_n, n = plain.gps.shape
    status = np.zeros((t_n, n), dtype=np.int8)
    for k in range(t_n):
        status[k, : k % n] = 1
    status[1::2, -1] = 2
    res = dataclasses.replace(plain, safety_status=status)
    s = safety_series(res)
    np.testing.assert_array_equal(s.t, plain.t[s.idx])
    want_active = np.array([min(n, k % n + (k % 2)) for k in s.idx]) / n
    np.testing.assert_allclose(s.active, want_active, atol=1e-15)
    np.testing.assert_allclose(s.infeasible, (s.idx % 2) / n, atol=1e-15)
    assert s.bound == pytest.approx(0.5 * plain.scenario.flocking.d)
    # thinning: a series longer than MAX_POINTS samples keeps at most ~MAX_POINTS, the last one
    long = dataclasses.replace(
        res,
        t=np.arange(9000) * 0.1,
        q_true=np.repeat(plain.q_true[:1], 9000, axis=0),
        safety_status=np.ones((9000, n), dtype=np.int8),
    )
    s = safety_series(long)
    assert s.idx.size <= safety_figure.MAX_POINTS + 1 and s.idx[-1] == 8999
    assert (s.active == 1).all() and (s.infeasible == 0).all()


def test_large_swarms_use_nearest_neighbours_with_the_same_result() -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform(0, 10, (4, safety_figure.DENSE_MAX_ROBOTS + 50, 2))
    fast = safety_figure._min_pair_distance(q)
    np.testing.assert_allclose(fast, [pdist(qk).min() for qk in q], rtol=1e-12)
    assert np.isnan(safety_figure._min_pair_distance(q[:, :1])).all()


def test_filter_off_says_so(plain) -> None:
    fig = agg_figure((8, 6))
    top, bottom = plot_safety(plain, axes=list(fig.subplots(2, 1)))
    assert any(safety_figure.OFF_TEXT in t.get_text() for t in top.texts)
    assert not bottom.get_visible() and not top.get_lines()
    with pytest.raises(ValueError, match="no safety_status"):
        safety_series(plain)
    fig.clear()


def test_report_shows_the_safety_figure(safe, plain, tmp_path: Path) -> None:
    save_run(safe, tmp_path / "on")
    html = write_report(load_run(tmp_path / "on"), tmp_path / "on").read_text()
    assert "The safety filter over time" in html and html.count("<img") == len(FIGURE_FILES) + 1
    save_run(plain, tmp_path / "off")
    html = write_report(plain, tmp_path / "off").read_text()
    assert "The safety filter over time" not in html
    assert html.count("<img") == len(FIGURE_FILES)
