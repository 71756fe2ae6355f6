"""The replay figures (:mod:`avtflock.viz.replay_figures`) on synthetic data."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from avtflock.viz import replay_figures
from avtflock.viz.replay_figures import (
    NO_RESIDUALS_TEXT,
    error_figure,
    estimator_colors,
    replay_compare_figure,
    residual_figure,
    residual_stats,
    trajectory_figure,
)

ESTIMATORS = ("ekf", "raw", "my tuned ekf")
ANCHORS = {101: (-12.0, -12.0), 102: (12.0, -12.0), 103: (12.0, 12.0), 104: (-12.0, 12.0)}


def _is_png(path: Path) -> bool:
    return path.is_file() and path.read_bytes()[:4] == b"\x89PNG"


def _circles(n_robots: int, n_stamps: int = 400, seed: int = 0):
    """Truth on circles (one per robot) at irregular stamps, and noisy estimates of it."""
    rng = np.random.default_rng(seed)
    t_parts, r_parts, xy_parts = [], [], []
    for r in range(n_robots):
        t = np.sort(rng.uniform(0.0, 60.0, n_stamps))
        phase = 2 * math.pi * r / max(n_robots, 1)
        radius = 4.0 + 0.3 * r
        xy = np.column_stack([radius * np.cos(0.1 * t + phase), radius * np.sin(0.1 * t + phase)])
        t_parts.append(t)
        r_parts.append(np.full(t.size, r))
        xy_parts.append(xy)
    t, robot, xy = np.concatenate(t_parts), np.concatenate(r_parts), np.concatenate(xy_parts)
    shuffle = rng.permutation(t.size)  # any order
    t, robot, xy = t[shuffle], robot[shuffle], xy[shuffle]
    estimates, errors = {}, {}
    for k, name in enumerate(ESTIMATORS):
        # A slowly varying bias (as a filter's error) and a little white noise.
        drift = np.column_stack([np.sin(0.3 * t + k + robot), np.cos(0.2 * t + 2 * k)])
        est = xy + 0.15 * (k + 1) * drift + rng.normal(0.0, 0.03 * (k + 1), xy.shape)
        est[t < 1.0 + k] = np.nan  # not initialised yet
        estimates[name] = (t, robot, est)
        errors[name] = (t, robot, np.linalg.norm(est - xy, axis=1))
    return (t, robot, xy), estimates, errors


def _links(n_links: int, seed: int = 1) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = {}
    for j in range(n_links):
        n = 30 + 10 * j
        t = np.sort(rng.uniform(0.0, 60.0, n))
        res = rng.normal(0.05 * (j % 3), 0.1, n)
        res[::17] += 1.5  # a few NLOS outliers
        out[f"robot {j % 4} → anchor {101 + j}"] = (t, res)
    return out


@pytest.mark.parametrize("n_robots", [1, 20])
def test_trajectory_figure(tmp_path, n_robots):
    truth, estimates, _ = _circles(n_robots)
    out = trajectory_figure(tmp_path / "sub" / "traj.png", estimates, truth, ANCHORS, "replay")
    assert out == tmp_path / "sub" / "traj.png"
    assert _is_png(out)


def test_trajectory_figure_without_truth_or_anchors(tmp_path):
    _, estimates, _ = _circles(3)
    assert _is_png(trajectory_figure(tmp_path / "a.png", estimates, None, {}))
    assert _is_png(trajectory_figure(tmp_path / "b.png", {}, None, {}))


def test_trajectory_figure_thins_long_series(tmp_path):
    t = np.linspace(0.0, 100.0, 50_000)
    xy = np.column_stack([np.cos(t), np.sin(t)])
    robot = np.zeros(t.size, dtype=int)
    out = trajectory_figure(tmp_path / "long.png", {"ekf": (t, robot, xy)}, (t, robot, xy), {})
    assert _is_png(out)


@pytest.mark.parametrize("n_robots", [1, 20])
def test_error_figure(tmp_path, n_robots):
    _, _, errors = _circles(n_robots)
    # NaN before each estimator starts (see _circles), plus scattered NaN.
    t, robot, err = errors["raw"]
    err = err.copy()
    err[::7] = np.nan
    errors["raw"] = (t, robot, err)
    assert any(np.isnan(e).any() for _, _, e in errors.values())
    assert _is_png(error_figure(tmp_path / "err.png", errors, "replay"))


def test_error_figure_all_nan(tmp_path):
    t = np.arange(10.0)
    robot = np.zeros(10, dtype=int)
    errors = {"ekf": (t, robot, np.full(10, np.nan))}
    assert _is_png(error_figure(tmp_path / "nan.png", errors))
    both = {**errors, "raw": (t, robot, np.ones(10))}
    assert _is_png(error_figure(tmp_path / "half.png", both))


@pytest.mark.parametrize("n_links", [1, 5])
def test_residual_figure(tmp_path, n_links):
    assert _is_png(residual_figure(tmp_path / "res.png", _links(n_links), "replay"))


def test_residual_figure_empty(tmp_path):
    assert NO_RESIDUALS_TEXT == "no truth in the log: no residuals"
    assert _is_png(residual_figure(tmp_path / "empty.png", {}))


def test_residual_figure_caps_panels(tmp_path, monkeypatch):
    titles = []
    original = replay_figures._finish

    def spy(fig, path, title):
        titles.append(title)
        return original(fig, path, title)

    monkeypatch.setattr(replay_figures, "_finish", spy)
    links = _links(40)
    links["robot 9 → anchor 999"] = (np.arange(3.0), np.full(3, np.nan))  # no finite reading
    out = residual_figure(tmp_path / "cap.png", links, "replay")
    assert _is_png(out)
    assert "12 of 41 links shown" in titles[0]


def test_residual_stats():
    s = residual_stats([1.0, 2.0, 3.0, np.nan, 10.0])
    assert s["bias"] == 2.5
    assert s["mad"] == pytest.approx(np.median(np.abs(np.array([1, 2, 3, 10]) - 2.5)))
    assert s["n"] == 4
    assert math.isnan(residual_stats([np.nan])["bias"])


def _rows(n: int) -> list[dict[str, object]]:
    rows = []
    for k in range(n):
        rows.append(
            {
                "estimator": f"estimator {k}" if k > 2 else ESTIMATORS[k],
                "position_rmse_m": 0.1 * (k + 1),
                "p95_error_m": 0.2 * (k + 1),
                "max_error_m": 0.5 * (k + 1),
                "us_per_reading": 3.0 * (k + 1),
            }
        )
    return rows


@pytest.mark.parametrize("n", [1, 6])
def test_replay_compare_figure(tmp_path, n):
    assert _is_png(replay_compare_figure(tmp_path / "cmp.png", _rows(n), "replay"))


def test_replay_compare_figure_nan_and_empty(tmp_path):
    rows = _rows(3)
    rows[1]["p95_error_m"] = math.nan
    rows[2]["us_per_reading"] = math.nan
    rows[0]["max_error_m"] = float("nan")
    assert _is_png(replay_compare_figure(tmp_path / "nan.png", rows))
    all_nan = [{"estimator": "ekf", **{k: math.nan for k in _rows(1)[0] if k != "estimator"}}]
    assert _is_png(replay_compare_figure(tmp_path / "allnan.png", all_nan))
    assert _is_png(replay_compare_figure(tmp_path / "empty.png", []))


def test_estimator_colors_distinct():
    colors = estimator_colors(["ekf", "raw", "custom a", "custom b", *(f"x{i}" for i in range(12))])
    assert len(set(colors.values())) == len(colors)


def test_no_pyplot():
    source = Path(replay_figures.__file__).read_text(encoding="utf-8")
    assert "import matplotlib.pyplot" not in source
    assert "from matplotlib import pyplot" not in source
    for layer in ("avtflock.experiments", "avtflock.cli", "avtflock.io"):
        assert layer not in source
