"""The compiled step loop: the invariants of a run in every configuration (dynamics,
sensing, estimation modes, saturation), deterministic, chunking-invariant,
thread-count-invariant, cell lists equal to all pairs, filter state carried across chunks.

The kernels it composes are checked one by one in their own test files (against hand
values and independent implementations); the golden file pins whole runs.
"""

from __future__ import annotations

import numpy as np
import pytest

import avtflock

pytest.importorskip("numba")


CONFIGS = {
    "paper-avt": ("paper", {}),
    "paper-raw": ("paper", {"estimator.kind": "raw"}),
    "table1-sigma": ("paper-table1", {}),
    "olfati-saber": ("paper", {"flocking.controller": "olfati-saber"}),
    "rk4-dropout-gpsnoise-tol0-boost": (
        "paper",
        {
            "robots.integrator": "rk4",
            "sensors.range.dropout": 0.3,
            "sensors.gps.noise_std": 0.02,
            "estimator.avt.tolerance": 0.0,
            "estimator.avt.boost_after_preserve": True,
            "robots.speed_max": 0.4,
        },
    ),
    "wall-and-circles-integral-limit": (
        "paper",
        {
            "obstacles.walls": [{"start": [3.0, -2.0], "end": [3.0, 2.0]}],
            "obstacles.circles": [
                {"center": [4.0, 0.6], "radius": 0.2},
                {"center": [4.3, -0.5], "radius": 0.3},
            ],
            "flocking.pi.integral_limit": 0.1,
            "flocking.pi.share_obstacle_terms": False,
        },
    ),
    "max-anchors-2-dropout": (
        "paper",
        {
            "sensors.range.max_anchors": 3,
            "sensors.range.dropout": 0.2,
            "robots.count": 9,
            "sensors.gps.never": [6, 9],
        },
    ),
    "dead-reckoning-odometry-noise": (
        "paper",
        {"robots.count": 4, "sensors.gps.never": [3, 4], "sensors.gps.lost_at": {}},
    ),
    # issue 4's estimators; robot 3 loses GPS at 4 s so channels and filters (re)start mid-run
    "mean-window5-dropout": (
        "paper",
        {
            "estimator.kind": "mean",
            "estimator.moving.window": 5,
            "sensors.range.dropout": 0.3,
            "sensors.gps.lost_at": {"3": 4.0},
        },
    ),
    "median-window4": (
        "paper",
        {
            "estimator.kind": "median",
            "estimator.moving.window": 4,
            "estimator.reset_after": 0.05,
            "sensors.range.dropout": 0.3,
            "sensors.gps.lost_at": {"3": 4.0},
        },
    ),
    "kf-dropout": (
        "paper",
        {"estimator.kind": "kf", "sensors.range.dropout": 0.2, "sensors.gps.lost_at": {"3": 4.0}},
    ),
    "ekf-rk4-gpsnoise": (
        "paper",
        {
            "estimator.kind": "ekf",
            "robots.integrator": "rk4",
            "sensors.gps.noise_std": 0.02,
            "sensors.range.dropout": 0.2,
            "sensors.gps.lost_at": {"3": 4.0},
        },
    ),
    "cooperative-few-anchors": (
        "paper",
        {
            "estimator.kind": "cooperative",
            "sensors.range.max_anchors": 3,
            "sensors.gps.never": [5, 6],
            "sensors.gps.lost_at": {"3": 4.0},
        },
    ),
    "raw-gauss-newton": ("paper", {"estimator.kind": "raw", "estimator.refine": "gauss-newton"}),
    "avt-huber-3-iterations": (
        "paper",
        {
            "estimator.refine": "huber",
            "estimator.refine_iterations": 3,
            "estimator.huber_scale": 0.02,
            "sensors.gps.lost_at": {"3": 4.0},
        },
    ),
}


@pytest.mark.parametrize("config", sorted(CONFIGS))
def test_configuration_keeps_the_invariants_of_a_run(config):
    """Every configuration (integrators, obstacles, dropout, GPS noise and events, every
    estimator and refinement): the state stays finite; the applied inputs are the saturated
    Λ⁻¹(θ)·command (eq. (16)); a GPS robot's belief is its fix and its mode GPS; a reading is
    recorded only for a GPS-denied robot, within range, and no more than max_anchors of them;
    raw filtered ranges are the readings; the run is deterministic."""
    name, overrides = CONFIGS[config]
    sc = avtflock.load_scenario(name, {"simulation.duration": 12.0, **overrides})
    r = avtflock.simulate(sc, seed=5)
    for key in ("q_true", "theta", "q_belief", "command", "inputs", "q_ref"):
        assert np.isfinite(r.series()[key]).all(), key
    uni = r.scenario.unicycle if hasattr(r.scenario, "unicycle") else r.scenario.robots
    th = r.theta
    v = np.cos(th) * r.command[..., 0] + np.sin(th) * r.command[..., 1]
    w = (np.cos(th) * r.command[..., 1] - np.sin(th) * r.command[..., 0]) / uni.offset
    np.testing.assert_allclose(r.inputs[..., 0], np.clip(v, -uni.speed_max, uni.speed_max))
    np.testing.assert_allclose(r.inputs[..., 1], np.clip(w, -uni.omega_max, uni.omega_max))
    gps = r.gps
    assert ((r.mode == 0) == gps).all()
    measured = np.isfinite(r.range_measured)
    assert not measured[gps].any()  # GPS robots do not range
    dist = np.linalg.norm(r.q_true[:, :, None, :] - r.q_true[:, None, :, :], axis=-1)
    rng = sc.range_sensor if hasattr(sc, "range_sensor") else sc.sensors.range
    assert (dist[measured] <= rng.max_range + 1e-12).all()
    assert (measured.sum(axis=2) <= rng.max_anchors).all()
    if sc.estimator.kind == "raw":
        np.testing.assert_array_equal(r.range_filtered[measured], r.range_measured[measured])
    again = avtflock.simulate(sc, seed=5)
    for key, arr in r.series().items():
        np.testing.assert_array_equal(arr, again.series()[key], err_msg=key)


def test_numba_is_deterministic_and_chunking_invariant(monkeypatch):
    sc = avtflock.load_scenario("paper", {"simulation.duration": 30.0})
    a = avtflock.simulate(sc, seed=2, backend="numba")
    import avtflock.sim.engine as engine

    monkeypatch.setattr(engine, "chunk_steps", lambda n: 37)  # chunk boundaries must not matter
    b = avtflock.simulate(sc, seed=2, backend="numba")
    for key, arr in a.series().items():
        np.testing.assert_array_equal(arr, b.series()[key], err_msg=key)


def test_unknown_backend_rejected():
    sc = avtflock.load_scenario("paper", {"simulation.duration": 1.0})
    with pytest.raises(ValueError, match="backend"):
        avtflock.simulate(sc, backend="cuda")


SWARM_30 = {
    "robots.count": 30,
    "robots.initial.x_range": [0.0, 3.0],
    "robots.initial.y_range": [0.0, 3.0],
    "robots.initial.min_spacing": 0.35,
    "sensors.gps.never": [6, 11, 17, 23, 29],
    "sensors.range.max_range": 1.2,
    "sensors.range.max_anchors": 5,
    "sensors.range.dropout": 0.1,
}


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("paper", {}),
        ("paper", {"estimator.kind": "raw"}),
        ("paper", {"flocking.controller": "olfati-saber"}),
        *[
            ("paper", {**SWARM_30, "estimator.kind": kind})
            for kind in ("mean", "median", "kf", "ekf", "cooperative")
        ],
        ("paper", {**SWARM_30, "estimator.refine": "huber"}),
        (
            "paper",
            {
                "robots.count": 30,
                "robots.initial.x_range": [0.0, 3.0],
                "robots.initial.y_range": [0.0, 3.0],
                "robots.initial.min_spacing": 0.35,
                "sensors.gps.never": [6, 11, 17, 23, 29],
                "sensors.range.max_range": 1.2,
                "sensors.range.max_anchors": 5,
                "sensors.range.dropout": 0.1,
            },
        ),
    ],
)
def test_cell_lists_equal_dense(name, overrides):
    """The neighbour-list path (cell lists, AVT channels in slots) equals the all-pairs path."""
    sc = avtflock.load_scenario(name, {"simulation.duration": 15.0, **overrides})
    dense = avtflock.simulate(sc, seed=1, backend="numba", neighbours="dense")
    cells = avtflock.simulate(sc, seed=1, backend="numba", neighbours="cells")
    assert cells.metrics["neighbours"] == "cells" and dense.metrics["neighbours"] == "dense"
    assert cells.range_measured.shape[-1] == 0  # no (N, N) series in cell mode
    for key in ("q_true", "theta", "q_belief", "command", "inputs"):
        np.testing.assert_allclose(
            cells.series()[key], dense.series()[key], rtol=0, atol=1e-9, err_msg=key
        )
    np.testing.assert_array_equal(cells.mode, dense.mode)
    for key in ("min_interrobot_distance_m", "lattice_deviation", "connected_fraction"):
        assert cells.metrics[key] == pytest.approx(dense.metrics[key], abs=1e-9)


@pytest.mark.parametrize("kind", ["kf", "median", "ekf", "cooperative"])
def test_filter_state_carries_across_chunks_and_gps_regained(monkeypatch, kind):
    """Chunks of 37 steps (the filters' state — chan_buf, cov — crosses 16 chunk boundaries),
    robot 6 starting without GPS and gaining it at 3 s, robot 3 losing it at 6 s: the compiled
    path equals itself run in one chunk."""

    import avtflock.sim.engine as engine
    from avtflock.sensing.ranging import GPSSchedule

    sc = avtflock.load_scenario(
        "paper",
        {"simulation.duration": 12.0, "estimator.kind": kind, "sensors.range.dropout": 0.2,
         "sensors.gps.noise_std": 0.01},
    )  # fmt: skip
    start = np.full(6, -np.inf)
    start[5] = 3.0
    until = np.full(6, np.inf)
    until[2] = 6.0
    monkeypatch.setattr(
        engine, "resolve_gps_schedule", lambda scenario, rng: GPSSchedule(start, until)
    )
    whole = avtflock.simulate(sc, seed=3, backend="numba")
    monkeypatch.setattr(engine, "chunk_steps", lambda n: 37)
    fast = avtflock.simulate(sc, seed=3, backend="numba")
    assert fast.gps[:, 5].any() and not fast.gps[0, 5] and not fast.gps[-1, 2]
    for key, b in fast.series().items():
        np.testing.assert_array_equal(b, whole.series()[key], err_msg=key)


_DEBUG_CASES = {
    "avt": ("paper", {"simulation.duration": 1.0}),
    "ekf": ("paper", {"simulation.duration": 1.0, "estimator.kind": "ekf"}),
    "olfati-saber": ("paper", {"simulation.duration": 1.0, "flocking.controller": "olfati-saber"}),
    "cells": ("swarm", {"robots.count": 80, "simulation.duration": 0.1}),
}
_SERIES = """
import json, sys, warnings
warnings.simplefilter("ignore")
import numpy as np, avtflock
for name, (scenario, overrides) in json.loads(sys.argv[1]).items():
    neighbours = "cells" if name == "cells" else "auto"
    sc = avtflock.load_scenario(scenario, overrides)
    r = avtflock.simulate(sc, seed=1, neighbours=neighbours)
    np.savez(f"{sys.argv[2]}/{name}.npz", **r.series())
"""


def test_the_pure_python_debug_path_gives_the_same_numbers(tmp_path):
    """NUMBA_DISABLE_JIT=1 (the README's way to step through a kernel) runs the same kernels
    as plain Python: every series bit for bit as the compiled loop, but for the diagnostic
    range the EKF's estimate implies (``math.hypot``: CPython's and the C library's differ in
    the last bit)."""
    import json
    import os
    import subprocess
    import sys

    for mode, env in (("python", {"NUMBA_DISABLE_JIT": "1"}), ("jit", {})):
        (tmp_path / mode).mkdir()
        proc = subprocess.run(
            [sys.executable, "-c", _SERIES, json.dumps(_DEBUG_CASES), str(tmp_path / mode)],
            capture_output=True, text=True, env={**os.environ, **env}, timeout=600,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-2000:]
    for name in _DEBUG_CASES:
        python = np.load(tmp_path / "python" / f"{name}.npz")
        jit = np.load(tmp_path / "jit" / f"{name}.npz")
        for key in jit.files:
            if key == "range_filtered" and name == "ekf":
                np.testing.assert_allclose(python[key], jit[key], rtol=1e-15, equal_nan=True)
            else:
                np.testing.assert_array_equal(python[key], jit[key], err_msg=f"{name} {key}")
