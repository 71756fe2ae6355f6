"""Headline metrics of a run (the content of ``metrics.json``), computed from the recorded series.

Every metric is computed from the recorded samples (one every ``record_every`` steps).
Robot ids in the output are the paper's, 1-based.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from avtflock.estimation.bounds import (
    posterior_crlb_rmse,
    range_crlb_rmse,
    range_fisher_information,
)
from avtflock.estimation.ekf import ekf_predict_covariance, isotropic_covariance
from avtflock.model.obstacles import obstacle_clearance
from avtflock.sim.results import MODE_DEAD_RECKONING, SimulationResult


def pair_distances(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distances between all robots, (T, N, 2) → (T, N, N)."""
    z = q[:, None, :, :] - q[:, :, None, :]
    return np.sqrt(np.einsum("tijk,tijk->tij", z, z))


def connected(adjacency: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Whether each graph in a stack (T, N, N) of symmetric adjacency matrices is connected.

    Uses repeated squaring of the reachability matrix (⌈log₂ N⌉ batched products).
    """
    t, n, _ = adjacency.shape
    reach = (adjacency | np.eye(n, dtype=bool)[None]).astype(np.float64)
    for _ in range(max(1, int(np.ceil(np.log2(max(n, 2)))))):
        reach = np.minimum(reach @ reach, 1.0)
    return np.all(reach[:, 0, :] > 0, axis=1)


DENSE_METRICS_MAX_ROBOTS = 200


def _min_pair_distance(q: NDArray[np.float64]) -> float | None:
    """The smallest distance between two robots over samples q (T, N, 2); None if none."""
    t, n, _ = q.shape
    if t == 0 or n < 2:
        return None
    if n <= DENSE_METRICS_MAX_ROBOTS:
        iu = np.triu_indices(n, 1)
        return float(pair_distances(q)[:, iu[0], iu[1]].min())
    from scipy.spatial import cKDTree

    return min(float(cKDTree(q[k]).query(q[k], k=2)[0][:, 1].min()) for k in range(t))


def _pair_statistics(
    q: NDArray[np.float64], r: float, d: float
) -> tuple[float | None, float | None, float | None]:
    """(min distance, lattice deviation, connected fraction) over samples q (T, N, 2).

    Lattice deviation pools |‖q_i − q_j‖ − d|/d over all pairs closer than r in all samples.
    Dense pair matrices for small swarms, k-d trees (scipy) for large ones: same numbers.
    """
    t, n, _ = q.shape
    if t == 0 or n < 2:
        return None, None, None
    if n <= DENSE_METRICS_MAX_ROBOTS:
        dist = pair_distances(q)
        iu = np.triu_indices(n, 1)
        upper = dist[:, iu[0], iu[1]]
        near = upper[upper < r]
        lattice = float(np.mean(np.abs(near - d) / d)) if near.size else None
        return float(upper.min()), lattice, float(connected(dist < r).mean())
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    min_dist = np.inf
    dev_sum = 0.0
    dev_count = 0
    n_connected = 0
    for k in range(t):
        tree = cKDTree(q[k])
        min_dist = min(min_dist, float(tree.query(q[k], k=2)[0][:, 1].min()))
        pairs = tree.query_pairs(r, output_type="ndarray")
        if pairs.size:
            lengths = np.linalg.norm(q[k, pairs[:, 0]] - q[k, pairs[:, 1]], axis=1)
            keep = lengths < r
            pairs, lengths = pairs[keep], lengths[keep]
            dev_sum += float(np.sum(np.abs(lengths - d) / d))
            dev_count += lengths.size
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        n_connected += connected_components(graph, directed=False)[0] == 1
    lattice = dev_sum / dev_count if dev_count else None
    return min_dist, lattice, n_connected / t


def crlb_series(result: SimulationResult) -> NDArray[np.float64]:
    """Per sample and robot, the snapshot CRLB on position RMSE (bounds.range_crlb_rmse), m.

    For robot i at sample k without GPS: √trace(J⁻¹) of the GPS robots it measured a range to
    at that sample (finite ``range_measured[k, i, j]`` and ``gps[k, j]``), at their true
    positions, with σ the scenario's range noise — the same definition for every estimator
    (the cooperative one's ranges to GPS-denied robots are not counted: those anchors are not
    known). It bounds any unbiased estimator that uses only that sample's readings; filters
    that combine readings over time (or odometry) can go below it. ``inf`` where those
    anchors do not determine the position (fewer than two, or collinear with the robot).

    Returns
    -------
    array (T, N), m. NaN where the robot has GPS, and everywhere when σ = 0 or the run
    recorded no (N, N) range series (cell-list runs of large swarms).
    """
    q = result.q_true
    out = np.full(q.shape[:2], np.nan)
    ids, anchors = _bound_anchors(result)
    sigma = result.scenario.sensors.range.noise_std
    for k, i in enumerate(ids):  # one robot at a time: (T', N, 2)
        rows = ~result.gps[:, i]
        out[rows, i] = range_crlb_rmse(q[rows], q[rows, i], anchors[rows, k], sigma)
    return out


def _bound_anchors(result: SimulationResult) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """The robots the bounds apply to (without GPS at some sample; none when σ = 0 or no
    (N, N) range series was recorded) and their anchors (T, K, N): the GPS robots each one
    measured a range to at that sample."""
    n = result.q_true.shape[1]
    ids = np.flatnonzero((~result.gps).any(axis=0))
    if result.scenario.sensors.range.noise_std <= 0 or result.range_measured.shape[-1] != n:
        # No bound: cell-list runs record no (N, N) range series (shape (T, N, 0)).
        return ids[:0], np.zeros((result.q_true.shape[0], 0, n), dtype=bool)
    anchors = np.isfinite(result.range_measured[:, ids]) & result.gps[:, None, :]
    return ids, anchors


def posterior_crlb_series(result: SimulationResult) -> NDArray[np.float64]:
    """Per sample and robot, the posterior CRLB on position RMSE (bounds.posterior_crlb_rmse), m.

    The bound of an estimator that uses all of a GPS-denied robot's ranges to GPS robots so
    far and its odometry (``sensors.odometry`` noise, heading known) — filters included; the
    cooperative estimator's ranges to GPS-denied robots are not counted. Between two
    recorded samples the robot gets one snapshot per step (the information of the later
    sample's geometry, anchors as in :func:`crlb_series`) and the odometry noise of those
    steps (the earlier sample's heading); exact for ``record_dt = dt``, a close approximation
    when the geometry changes little within ``record_dt``. A GPS fix resets the bound to the
    GPS noise; the deployment point is known (0 at t = 0 for a robot without GPS).

    Returns
    -------
    array (T, N), m. NaN where the robot has GPS, and everywhere when σ = 0 or the run
    recorded no (N, N) range series (cell-list runs of large swarms).
    """
    sc = result.scenario
    q = result.q_true
    t_n, n, _ = q.shape
    out = np.full((t_n, n), np.nan)
    ids, anchors = _bound_anchors(result)
    if ids.size == 0:
        return out
    dt = sc.simulation.dt
    steps = np.diff(np.round(result.t / dt), prepend=-1.0)  # steps since the last sample
    info = range_fisher_information(q[:, None], q[:, ids], anchors, sc.sensors.range.noise_std)
    info *= steps[:, None, None]
    odo = sc.sensors.odometry
    theta_before = np.vstack([result.theta[:1, ids], result.theta[:-1, ids]])
    per_step = ekf_predict_covariance(
        np.zeros((theta_before.size, 3)), theta_before.ravel(), dt, sc.robots.offset,
        odo.v_noise_std, odo.omega_noise_std, 0.0,
    ).reshape(t_n, ids.size, 3)  # fmt: skip
    process = per_step * steps[:, None, None]
    gps_cov = isotropic_covariance(sc.sensors.gps.noise_std, ids.size)
    bound = posterior_crlb_rmse(info, process, result.gps[:, ids], gps_cov)
    out[:, ids] = np.where(result.gps[:, ids], np.nan, bound)
    return out


def _rms_per_robot(bound: NDArray[np.float64], ids: NDArray[np.intp]) -> dict[str, float]:
    """Per robot id: RMS over its samples of a bound series, leaving out the samples where it
    is not finite (no GPS-less sample, or anchors that do not determine the position)."""
    out = {}
    for i in ids:
        b = bound[:, i]
        b = b[np.isfinite(b)]
        if b.size:
            out[str(i + 1)] = float(np.sqrt(np.mean(b**2)))
    return out


def flock_broken(result: SimulationResult) -> bool:
    """Whether the flock broke in this run (the paper's "robot 3 diverges" as a yes/no).

    True if either

    - at the last sample some robot is more than ``flocking.r`` from every other robot (true
      positions): it has left the flock; or
    - some robot, at some sample with ``t ≥ settle_time`` at which it has no GPS, has a
      position error ‖q_belief − q_true‖ greater than ``flocking.d``.

    Both comparisons are strict. With one robot only the second condition applies.

    References
    ----------
    Seed paper §5.2, Fig. 8-9 (robot 3 diverging without AVT); ``scripts/paper_tables.py
    --divergence`` counts the same two events (there for robot 3 over its whole GPS-less
    time, which in ``paper`` starts after the settle time).
    """
    fp = result.scenario.flocking
    q_end = result.q_true[-1]
    n = q_end.shape[0]
    isolated = False
    if n > 1:
        if n <= DENSE_METRICS_MAX_ROBOTS:
            dist = pair_distances(q_end[None])[0]
            np.fill_diagonal(dist, np.inf)
            nearest = dist.min(axis=1)
        else:
            from scipy.spatial import cKDTree

            nearest = cKDTree(q_end).query(q_end, k=2)[0][:, 1]
        isolated = bool(nearest.max() > fp.r)
    watched = ~result.gps & (result.t >= result.scenario.simulation.settle_time)[:, None]
    diverged = bool(np.any(result.position_error[watched] > fp.d))
    return isolated or diverged


def heading_error(result: SimulationResult) -> NDArray[np.float64] | None:
    """θ̂ − θ wrapped to [−π, π), (T, N), rad: the heading each robot steered with minus its
    true heading; None when the heading is known (``sensors.odometry.heading = "known"``)."""
    if result.theta_belief is None:
        return None
    return (result.theta_belief - result.theta + np.pi) % (2.0 * np.pi) - np.pi


def _rmse(x: NDArray[np.float64]) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _box_only(result: SimulationResult, safety_on: bool, robot_steps: int) -> dict[str, Any]:
    """``safety_box_only_fraction`` (robot-steps at which only the input box was active,
    status BOX_ONLY, column 2 of ``safety_counts``) when the filter is on, else nothing: runs
    without the filter keep the keys they had before it."""
    if not safety_on:
        return {}
    counts = result.safety_counts
    value = float(counts[2] / robot_steps) if robot_steps and counts.size > 2 else None
    return {"safety_box_only_fraction": value}


def compute_metrics(result: SimulationResult) -> dict[str, Any]:
    """The metrics dictionary written to ``metrics.json`` (meanings in the README)."""
    sc = result.scenario
    fp = sc.flocking
    q = result.q_true
    no_gps = ~result.gps
    err = result.position_error
    settled = result.t >= sc.simulation.settle_time

    # per robot, over the samples it lacked GPS (vectorised: masked sums over time)
    denied_counts = no_gps.sum(axis=0)
    ids = np.flatnonzero(denied_counts)
    sq_sum = np.where(no_gps, err**2, 0.0).sum(axis=0)
    worst = np.where(no_gps, err, -np.inf).max(axis=0)
    rmse = {str(i + 1): float(np.sqrt(sq_sum[i] / denied_counts[i])) for i in ids}
    max_err = {str(i + 1): float(worst[i]) for i in ids}
    pooled = err[no_gps]

    n = q.shape[1]
    min_dist, lattice, connected_frac = _pair_statistics(q[settled], fp.r, fp.d)

    range_measured_rmse = range_filtered_rmse = None
    crlb: dict[str, float] | None = None
    pcrlb: dict[str, float] | None = None
    if result.range_measured.shape[-1] == n:  # cell-list runs record no (N, N) ranges
        true_ranges = pair_distances(q)
        range_measured_rmse = _rmse(result.range_measured - true_ranges)
        range_filtered_rmse = _rmse(result.range_filtered - true_ranges)
        if sc.sensors.range.noise_std > 0:
            crlb = _rms_per_robot(crlb_series(result), ids)
            pcrlb = _rms_per_robot(posterior_crlb_series(result), ids)

    clearance = None
    if sc.obstacles.count:
        clearance = float(obstacle_clearance(sc.obstacles, q.reshape(-1, 2)).min())
    goal = sc.reference.final_position(sc.simulation.duration)
    dr = result.mode[no_gps] == MODE_DEAD_RECKONING
    heading = heading_error(result)
    estimated = {} if heading is None else {"heading_rmse_rad": _rmse(heading)}
    before = _min_pair_distance(q[~settled])
    run_min = min((x for x in (min_dist, before) if x is not None), default=None)
    safety_on = sc.safety.enabled and result.safety_counts is not None
    robot_steps = n * sc.n_steps
    return {
        "scenario": sc.name,
        "seed": result.seed,
        "estimator": sc.estimator.kind,
        "controller": fp.controller,
        "n_robots": n,
        "duration_s": sc.simulation.duration,
        "dt_s": sc.simulation.dt,
        "settle_time_s": sc.simulation.settle_time,
        "samples": int(result.t.size),
        "position_rmse_m": rmse,
        "position_rmse_all_m": float(np.sqrt(np.mean(pooled**2))) if pooled.size else None,
        "max_position_error_m": max_err,
        "crlb_rmse_m": crlb,
        "posterior_crlb_rmse_m": pcrlb,
        "range_rmse_measured_m": range_measured_rmse,
        "range_rmse_filtered_m": range_filtered_rmse,
        "min_interrobot_distance_m": min_dist,
        "min_interrobot_distance_run_m": run_min,
        "lattice_deviation": lattice,
        "min_obstacle_clearance_m": clearance,
        "final_goal_error_m": float(np.linalg.norm(q[-1].mean(axis=0) - goal)),
        "connected_fraction": connected_frac,
        "flock_broken": flock_broken(result),
        "dead_reckoning_fraction": float(dr.mean()) if dr.size else 0.0,
        "safety_active_fraction": float(result.safety_counts.sum() / robot_steps)
        if safety_on and robot_steps
        else None,
        "safety_infeasible_count": int(result.safety_counts[1]) if safety_on else None,
        **estimated,  # absent when the heading is known (results as before this key)
        **_box_only(result, safety_on, robot_steps),  # absent when the filter is off
        "wall_time_s": result.wall_time_s,
    }


METRIC_MEANINGS: dict[str, tuple[str, str]] = {
    "position_rmse_m": (
        "position RMSE while GPS-denied [m]",
        "Per robot, the root mean square of ‖q̂ − q‖, its believed minus its true position, "
        "over the samples in which it has no GPS.",
    ),
    "position_rmse_all_m": (
        "pooled position RMSE [m]",
        "The same error pooled over every GPS-denied robot and sample.",
    ),
    "max_position_error_m": (
        "largest position error [m]",
        "Per robot, the worst ‖q̂ − q‖ while it has no GPS.",
    ),
    "crlb_rmse_m": (
        "Cramér–Rao bound [m]",
        "Per robot, the RMS over its GPS-less samples of the snapshot Cramér–Rao lower bound on "
        "position RMSE for the GPS robots it measured and the range noise: the limit of an "
        "estimator that uses one snapshot of ranges (filters that use history or odometry, "
        "like AVT or the EKF, can go below).",
    ),
    "posterior_crlb_rmse_m": (
        "posterior Cramér–Rao bound [m]",
        "Per robot, the RMS over its GPS-less samples of the posterior Cramér–Rao bound: the "
        "limit of any estimator that uses all the robot's ranges to GPS robots so far and "
        "its odometry (filters included; the EKF can reach it; the cooperative estimator's "
        "ranges to GPS-denied robots are not counted).",
    ),
    "range_rmse_measured_m": (
        "range RMSE, measured [m]",
        "Root mean square error of the raw range readings against the true distances.",
    ),
    "range_rmse_filtered_m": (
        "range RMSE, filtered [m]",
        "The same for the ranges after the estimator: the range filter's output (the raw "
        "reading for raw); for ekf and cooperative the ranges its estimate implies.",
    ),
    "min_interrobot_distance_m": (
        "min inter-robot distance after settling [m]",
        "The closest any two robots came after the settle time: the collision margin.",
    ),
    "min_interrobot_distance_run_m": (
        "min inter-robot distance, whole run [m]",
        "The closest any two robots came at any sample of the run, from the start (the "
        "safety filter's bound: safety.min_distance).",
    ),
    "lattice_deviation": (
        "lattice deviation |‖qi−qj‖−d|/d",
        "Mean relative deviation of neighbour distances (below r) from the desired spacing d "
        "after settling; 0 is a perfect α-lattice.",
    ),
    "min_obstacle_clearance_m": (
        "min obstacle clearance [m]",
        "The smallest distance from any robot to an obstacle surface during the run "
        "(negative: inside; empty without obstacles).",
    ),
    "final_goal_error_m": (
        "final goal error [m]",
        "Distance from the flock's centroid at the end of the run to the final reference position.",
    ),
    "connected_fraction": (
        "connected fraction",
        "Fraction of samples after settling in which the neighbour graph (distance < r) is "
        "connected.",
    ),
    "flock_broken": (
        "flock broken",
        "True if at the end some robot is more than r from every other robot, or after the "
        "settle time some robot without GPS has a position error above d.",
    ),
    "dead_reckoning_fraction": (
        "dead-reckoning fraction",
        "Fraction of the GPS-denied samples in which a robot had too few usable anchors (or "
        "a degenerate geometry) and dead-reckoned instead of multilaterating; for ekf and "
        "cooperative: samples without any range.",
    ),
    "safety_active_fraction": (
        "safety filter active [fraction]",
        "With [safety] enabled: the fraction of robot-steps at which the safety filter changed "
        "the flocking command (a constraint was active or the QP infeasible), including the "
        "steps at which only the input box was (safety_box_only_fraction); empty when off.",
    ),
    "safety_box_only_fraction": (
        "safety filter: input box only [fraction]",
        "With [safety] enabled: the fraction of robot-steps at which the filter changed the "
        "command only to fit the input box (|v| ≤ speed_max, |ω| ≤ omega_max: the command "
        "clipped as the unicycle would saturate it), no barrier active; "
        "safety_active_fraction minus this is the share of barrier interventions; empty when "
        "off.",
    ),
    "safety_infeasible_count": (
        "safety filter infeasible [robot-steps]",
        "With [safety] enabled: robot-steps at which no command met every constraint (the "
        "least-violating command was used); empty when off.",
    ),
    "heading_rmse_rad": (
        "heading RMSE [rad]",
        'With sensors.odometry.heading = "estimated": the root mean square of θ̂ − θ (wrapped), '
        "the heading a robot steered with minus its true heading, over every robot and sample.",
    ),
    "wall_time_s": (
        "simulation wall time [s]",
        "How long the simulation took on the machine that ran it.",
    ),
}
"""Key of :func:`compute_metrics` → (label, one sentence on what it means): the meaning and
unit of each headline metric, as the HTML report shows them."""
