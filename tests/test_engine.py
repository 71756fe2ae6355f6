"""The engine: determinism, invariants of the estimation pipeline, every built-in scenario runs."""

from __future__ import annotations

import numpy as np
import pytest

import avtflock
from avtflock.sim.results import MODE_DEAD_RECKONING, MODE_GPS, MODE_MULTILATERATION

REQUIRED_METRICS = {
    "scenario",
    "seed",
    "estimator",
    "n_robots",
    "duration_s",
    "dt_s",
    "position_rmse_m",
    "position_rmse_all_m",
    "min_interrobot_distance_m",
    "lattice_deviation",
    "min_obstacle_clearance_m",
    "final_goal_error_m",
    "connected_fraction",
    "dead_reckoning_fraction",
    "wall_time_s",
}


@pytest.mark.parametrize("name", sorted(avtflock.builtin_scenarios()))
def test_every_builtin_scenario_runs(name):
    sc = avtflock.load_scenario(name, {"simulation.duration": 4.0, "simulation.settle_time": 1.0})
    result = avtflock.simulate(sc, seed=3)
    assert REQUIRED_METRICS <= set(result.metrics)
    assert np.isfinite(result.q_true).all()
    assert result.t[0] == 0.0 and result.t[-1] == pytest.approx(4.0)
    assert result.q_true.shape == (result.t.size, sc.robots.count, 2)


def test_same_seed_same_bits_other_seed_differs(short_paper):
    a = avtflock.simulate(short_paper, seed=11)
    b = avtflock.simulate(short_paper, seed=11)
    c = avtflock.simulate(short_paper, seed=12)
    for key, arr in a.series().items():
        np.testing.assert_array_equal(arr, b.series()[key], err_msg=key)
    assert not np.array_equal(a.q_true, c.q_true)


def test_noise_free_multilateration_recovers_truth(short_paper):
    """With exact ranges and GPS, the raw pipeline's estimate is the true position."""
    sc = avtflock.load_scenario(
        "paper",
        {
            "simulation.duration": 20.0,
            "sensors.range.noise_std": 0.0,
            "estimator.kind": "raw",
        },
    )
    r = avtflock.simulate(sc, seed=0)
    denied = ~r.gps
    assert denied[:, 5].all()
    assert (r.mode[denied] == MODE_MULTILATERATION).all()
    np.testing.assert_allclose(r.q_belief[denied], r.q_true[denied], atol=1e-9)
    assert r.metrics["position_rmse_m"]["6"] < 1e-9


def test_noise_free_avt_error_within_precision():
    """With exact ranges, each AVT settles within Δ_min of the true range."""
    sc = avtflock.load_scenario(
        "paper",
        {
            "simulation.duration": 60.0,
            "sensors.range.noise_std": 0.0,
            "estimator.avt.tolerance": 0.0,
        },
    )
    r = avtflock.simulate(sc, seed=0)
    late = r.t > 40.0
    q = r.q_true[late]
    true = np.linalg.norm(q[:, None, :, :] - q[:, :, None, :], axis=-1)
    err = np.abs(r.range_filtered[late] - true)
    delta_min = sc.estimator.avt.delta_min
    # tracking a slowly moving range adds at most a few Δ_min of lag
    assert np.nanmax(err[:, 5, :]) < 5 * delta_min
    assert np.nanmedian(err[:, 5, :]) <= delta_min


def test_gps_loss_switches_mode_and_controller_sees_beliefs_only():
    sc = avtflock.load_scenario(
        "paper", {"simulation.duration": 12.0, "sensors.gps.lost_at": {"3": 5.0}}
    )
    r = avtflock.simulate(sc, seed=1)
    before, after = r.t < 5.0, r.t >= 5.0
    assert (r.mode[before, 2] == MODE_GPS).all()
    assert (r.mode[after, 2] != MODE_GPS).all()
    # GPS robots' beliefs are their fixes (exact here), denied robots' beliefs differ from truth
    np.testing.assert_array_equal(r.q_belief[:, 0], r.q_true[:, 0])
    assert np.abs(r.q_belief[after, 2] - r.q_true[after, 2]).max() > 0


def _pi_commands(sc, positions, q_ref):
    """The PI command (eq. (21)-(22), K_i = 0, all pairs) of every robot at ``positions``,
    composed here from the flocking kernels one robot at a time."""
    from avtflock.model.flocking import (
        alpha_row,
        navigation,
        obstacle_row,
        pi_alpha_command,
        shared_obstacle_row,
    )

    fr = sc.flocking.record()
    o = sc.obstacles
    q = np.ascontiguousarray(positions, dtype=float)
    n = q.shape[0]
    velocity, integral = np.zeros((n, 2)), np.zeros((n, 2))
    own = np.array([obstacle_row(q, i, o.circle_centers, o.circle_radii, o.wall_starts,
                                 o.wall_ends, fr) for i in range(n)])  # fmt: skip
    out = np.empty((n, 2))
    for i in range(n):
        others = np.array([j for j in range(n) if j != i], dtype=np.int64)
        gx, gy, _, _ = alpha_row(q, velocity, i, others, 0, n - 1, fr)
        cx, cy = pi_alpha_command(gx, gy, integral, i, sc.simulation.dt, fr)
        bx, by = shared_obstacle_row(own, q, i, others, 0, n - 1, fr)
        nx, ny = navigation(q[i, 0], q[i, 1], q_ref[0], q_ref[1], fr)
        out[i] = cx + fr.kp_beta * bx - nx, cy + fr.kp_beta * by - ny
    return out


def test_commands_are_computed_from_beliefs_not_truth():
    """Recompute the (stateless, K_i = 0) PI command from the recorded beliefs with the
    flocking kernels: it matches the recorded command, while the same law on the true
    positions does not."""
    sc = avtflock.load_scenario(
        "paper",
        {"simulation.duration": 20.0, "flocking.pi.ki_alpha": 0.0, "sensors.gps.noise_std": 0.02},
    )
    r = avtflock.simulate(sc, seed=2)
    for k in range(0, r.t.size, 20):
        from_belief = _pi_commands(sc, r.q_belief[k], r.q_ref[k])
        from_truth = _pi_commands(sc, r.q_true[k], r.q_ref[k])
        np.testing.assert_allclose(r.command[k], from_belief, atol=1e-9)
        assert np.abs(from_truth - r.command[k]).max() > 1e-6


def test_channel_reseeded_after_silence():
    """A range channel silent for longer than reset_after restarts at its next reading; one
    that was never read is never used."""
    sc = avtflock.load_scenario(
        "paper",
        {
            "simulation.duration": 30.0,
            "sensors.range.dropout": 0.9,
            "estimator.reset_after": 0.05,
        },
    )
    r = avtflock.simulate(sc, seed=0)
    meas, filt = r.range_measured[:, 5, :], r.range_filtered[:, 5, :]
    # with reset_after (0.05 s) < record_dt, a usable channel was read at most 0.05 s ago; a
    # recorded filtered value without a reading in the same sample is therefore rare, and a
    # restart sets the value to the reading exactly:
    fresh = np.isfinite(meas) & np.isfinite(filt)
    assert fresh.any()
    assert np.isnan(filt[~np.isfinite(meas)]).mean() > 0.5
    assert np.isnan(r.range_filtered[:, 5, 5]).all()  # no channel to itself


THREE_ROBOTS_ONE_DENIED = {
    "robots.count": 3,
    "sensors.gps.never": [3],
    "sensors.gps.lost_at": {},
    "simulation.duration": 10.0,
    "simulation.settle_time": 1.0,
}


def test_dead_reckoning_with_too_few_anchors():
    """Three robots: the GPS-denied one has only two anchors, so it must dead-reckon."""
    sc = avtflock.load_scenario(
        "paper",
        {**THREE_ROBOTS_ONE_DENIED, "sensors.odometry.v_noise_std": 0.0,
         "sensors.odometry.omega_noise_std": 0.0},
    )  # fmt: skip
    r = avtflock.simulate(sc, seed=0)
    assert (r.mode[:, 2] == MODE_DEAD_RECKONING).all()
    assert r.metrics["dead_reckoning_fraction"] == 1.0
    # Dead reckoning integrates the robot's own applied motion exactly (no odometry noise):
    np.testing.assert_allclose(r.q_belief[:, 2], r.q_true[:, 2], atol=1e-9)


def test_dead_reckoning_drifts_like_a_random_walk_with_odometry_noise():
    """With odometry noise σ_v the dead-reckoned point drifts; after T s its error is of the
    order σ_v·√(dt·T) per axis (a random walk of T/dt steps of σ_v·dt) — here ≈ 0.009 m."""
    sc = avtflock.load_scenario(
        "paper",
        {**THREE_ROBOTS_ONE_DENIED, "sensors.odometry.v_noise_std": 0.02,
         "sensors.odometry.omega_noise_std": 0.0},
    )  # fmt: skip
    errors = []
    for seed in range(8):
        r = avtflock.simulate(sc, seed=seed)
        errors.append(np.linalg.norm(r.q_belief[-1, 2] - r.q_true[-1, 2]))
    walk = 0.02 * np.sqrt(sc.simulation.dt * sc.simulation.duration)
    rms = float(np.sqrt(np.mean(np.square(errors))))
    assert 0.6 * walk < rms < 1.5 * walk  # measured ≈ 0.95 × walk over these 8 seeds


def test_rk4_and_euler_close_on_short_run():
    base = {"simulation.duration": 5.0, "sensors.range.noise_std": 0.0}
    a = avtflock.simulate(avtflock.load_scenario("paper", base), seed=0)
    b = avtflock.simulate(
        avtflock.load_scenario("paper", {**base, "robots.integrator": "rk4"}), seed=0
    )
    assert np.abs(a.q_true - b.q_true).max() < 0.05


def test_pair_statistics_kdtree_equals_dense(monkeypatch):
    from avtflock.sim import metrics

    rng = np.random.default_rng(0)
    q = rng.uniform(0, 6, size=(3, 260, 2))
    big = metrics._pair_statistics(q, 0.6, 0.41)  # k-d tree path (N > 200)
    monkeypatch.setattr(metrics, "DENSE_METRICS_MAX_ROBOTS", 10_000)
    dense = metrics._pair_statistics(q, 0.6, 0.41)
    assert big == pytest.approx(dense, rel=1e-12)


def test_the_numpy_backend_is_gone_with_a_pointer_to_the_debug_path():
    sc = avtflock.load_scenario("paper", {"simulation.duration": 1.0})
    with pytest.raises(ValueError, match="NUMBA_DISABLE_JIT"):
        avtflock.simulate(sc, backend="numpy")
    assert avtflock.simulate(sc, backend="numba").metrics["backend"] == "numba"
