"""The simulation engine: the one place where sensing → estimation → control → dynamics is wired.

Every step, for all robots at once:

1. GPS robots read a (noisy) GPS fix of their offset point.
2. GPS-denied robots measure ranges to the GPS robots within sensor range; each range channel
   is filtered by its own Adaptive Value Tracker (``avt``) or used as is (``raw``).
3. With ≥ 3 usable anchors and a well-conditioned geometry, a GPS-denied robot multilaterates
   (eq. (18)-(20)); otherwise it dead-reckons: last belief + its own applied motion × dt.
4. Every robot's belief (fix, estimate or dead-reckoned point) is what it broadcasts and what
   the flocking controllers use. True positions only drive the dynamics and the metrics.
5. The flocking command u_p becomes unicycle inputs [v, ω] = Λ⁻¹(θ) u_p (eq. (16)),
   saturated, and eq. (13) is integrated over dt.

Randomness: ``SeedSequence(seed)`` is split into independent streams for the initial
positions, the range noise and the GPS noise, each drawn in full every step whatever the
estimator, so every estimator sees the same noise for the same seed.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from avtflock.avt import AVTParams, avt_init, avt_reset, avt_track
from avtflock.flocking import ControllerState, flocking_command
from avtflock.metrics import compute_metrics
from avtflock.multilateration import multilaterate_batch
from avtflock.results import (
    MODE_DEAD_RECKONING,
    MODE_GPS,
    MODE_MULTILATERATION,
    SimulationResult,
)
from avtflock.scenario import InitialConditions, Scenario
from avtflock.sensing import measure_ranges, read_gps
from avtflock.unicycle import (
    integrate_pose,
    inverse_offset_map,
    offset_point,
    saturate_inputs,
)

ProgressCallback = Callable[[int, int], None]


class InitialPlacementError(ValueError):
    """Random initial positions with the requested spacing do not fit in the box."""


def initial_poses(init: InitialConditions, n: int, rng: np.random.Generator) -> np.ndarray:
    """Initial poses (N, 3): given, or uniform in the box with a minimum spacing (rejection)."""
    if init.kind == "given":
        pos = np.asarray(init.positions, dtype=float).reshape(n, 2)
        head = np.asarray(init.headings, dtype=float)
        head = np.zeros(n) if head.size == 0 else head.reshape(n)
        return np.column_stack([pos, head])
    lo = np.array([init.x_range[0], init.y_range[0]])
    hi = np.array([init.x_range[1], init.y_range[1]])
    pos = np.empty((0, 2))
    for _ in range(1000):
        cand = rng.uniform(lo, hi, size=(n, 2))
        for c in cand:
            if pos.shape[0] == n:
                break
            if pos.shape[0] == 0 or np.min(np.linalg.norm(pos - c, axis=1)) >= init.min_spacing:
                pos = np.vstack([pos, c])
        if pos.shape[0] == n:
            head = rng.uniform(-np.pi, np.pi, size=n)
            return np.column_stack([pos, head])
    raise InitialPlacementError(
        f"robots.initial: cannot place {n} robots {init.min_spacing} m apart in "
        f"x {init.x_range} × y {init.y_range}; enlarge the box or lower min_spacing"
    )


def _avt_params(scenario: Scenario) -> AVTParams:
    e = scenario.estimator
    return AVTParams(
        v_min=0.0,
        v_max=scenario.range_sensor.max_range + 6.0 * scenario.range_sensor.noise_std,
        delta_min=e.delta_min,
        delta_max=e.delta_max,
        increase_factor=e.increase_factor,
        decrease_factor=e.decrease_factor,
        boost_after_preserve=e.boost_after_preserve,
        tolerance=e.tolerance,
    )


def simulate(
    scenario: Scenario, *, seed: int = 0, progress: ProgressCallback | None = None
) -> SimulationResult:
    """Run one simulation of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        Usually from :func:`avtflock.load_scenario`.
    seed : int
        Seed of every random draw (initial positions, range and GPS noise). The same seed gives
        bit-identical results on the same machine.
    progress : callable(step, n_steps), optional
        Called every few hundred steps.

    Returns
    -------
    SimulationResult
        Time series sampled every ``scenario.record_every`` steps (the first sample at t = 0,
        the last at t = duration) and ``.metrics`` (the ``metrics.json`` content).
    """
    start_wall = time.perf_counter()
    n = scenario.n_robots
    dt = scenario.dt
    n_steps = scenario.n_steps
    every = scenario.record_every
    uni = scenario.unicycle
    l_off = uni.offset
    est = scenario.estimator
    use_avt = est.kind == "avt"
    sched = scenario.gps_schedule

    init_ss, range_ss, gps_ss = np.random.SeedSequence(seed).spawn(3)
    rng_range = np.random.default_rng(range_ss)
    rng_gps = np.random.default_rng(gps_ss)
    pose = initial_poses(scenario.initial, n, np.random.default_rng(init_ss))

    avt_p = _avt_params(scenario)
    avt_state = avt_init(avt_p, np.zeros((n, n)), initial_delta=est.delta_min)
    last_seen = np.full((n, n), -np.inf)
    ctrl = ControllerState.zeros(n)
    predicted = offset_point(pose, l_off)  # deployment position known at t = 0

    k_rec = np.arange(0, n_steps + 1, every)
    if k_rec[-1] != n_steps:
        k_rec = np.append(k_rec, n_steps)
    t_n = k_rec.size
    rec = {
        "t": k_rec * dt,
        "q_true": np.empty((t_n, n, 2)),
        "theta": np.empty((t_n, n)),
        "q_belief": np.empty((t_n, n, 2)),
        "gps": np.empty((t_n, n), dtype=bool),
        "mode": np.empty((t_n, n), dtype=np.int8),
        "range_measured": np.empty((t_n, n, n)),
        "range_filtered": np.empty((t_n, n, n)),
        "command": np.empty((t_n, n, 2)),
        "inputs": np.empty((t_n, n, 2)),
        "q_ref": np.empty((t_n, 2)),
    }
    row = 0
    report_every = max(1, n_steps // 200)
    for k in range(n_steps + 1):
        t = k * dt
        avail = sched.available(t)
        q = offset_point(pose, l_off)
        fix = read_gps(scenario.gps, q, avail, rng_gps)
        requested = ~avail[:, None] & avail[None, :]
        measured, valid = measure_ranges(scenario.range_sensor, q, rng_range, requested)

        if use_avt:
            restart = valid & (t - last_seen > est.reset_after)
            avt_state = avt_reset(avt_p, avt_state, restart, measured, initial_delta=est.delta_min)
            avt_state = avt_track(avt_p, avt_state, measured, active=valid & ~restart)
            last_seen = np.where(valid, t, last_seen)
            usable = requested & (t - last_seen <= est.reset_after)
            filtered = np.where(usable, avt_state.value, np.nan)
        else:
            usable = valid
            filtered = measured

        # Only GPS-denied robots multilaterate; non-GPS anchor rows are masked out by `usable`.
        anchors = np.where(avail[:, None], fix, 0.0)
        denied = np.flatnonzero(~avail)
        estimate = np.full((n, 2), np.nan)
        ok = np.zeros(n, dtype=bool)
        if denied.size:
            estimate[denied], ok[denied] = multilaterate_batch(
                anchors,
                filtered[denied],
                usable[denied],
                max_condition=est.max_condition,
                check=False,
            )
        belief = np.where(avail[:, None], fix, np.where(ok[:, None], estimate, predicted))

        q_ref, v_ref = scenario.reference.evaluate(t)
        command, ctrl = flocking_command(
            scenario.flocking, scenario.obstacles, ctrl, belief, q_ref, v_ref, dt
        )
        inputs = saturate_inputs(inverse_offset_map(pose[:, 2], command, l_off), uni)

        if row < t_n and k == k_rec[row]:
            rec["q_true"][row] = q
            rec["theta"][row] = pose[:, 2]
            rec["q_belief"][row] = belief
            rec["gps"][row] = avail
            rec["mode"][row] = np.where(
                avail, MODE_GPS, np.where(ok, MODE_MULTILATERATION, MODE_DEAD_RECKONING)
            )
            rec["range_measured"][row] = measured
            rec["range_filtered"][row] = filtered
            rec["command"][row] = command
            rec["inputs"][row] = inputs
            rec["q_ref"][row] = q_ref
            row += 1
        if k == n_steps:
            break
        # Dead reckoning: the robot moves its belief with its own applied inputs through the
        # same motion model (heading assumed known, e.g. from a compass).
        believed_pose = pose.copy()
        believed_pose[:, :2] += belief - q
        predicted = offset_point(integrate_pose(believed_pose, inputs, dt, uni.integrator), l_off)
        pose = integrate_pose(pose, inputs, dt, uni.integrator)
        if progress is not None and k % report_every == 0:
            progress(k, n_steps)
    if progress is not None:
        progress(n_steps, n_steps)

    for arr in rec.values():
        arr.setflags(write=False)
    result = SimulationResult(
        scenario=scenario, seed=seed, wall_time_s=time.perf_counter() - start_wall, **rec
    )
    metrics = compute_metrics(result)
    metrics["wall_time_s"] = time.perf_counter() - start_wall
    object.__setattr__(result, "wall_time_s", metrics["wall_time_s"])
    result.metrics.update(metrics)
    return result
