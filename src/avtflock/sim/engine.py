"""The simulation engine: the one place where sensing → estimation → control → dynamics is wired.

Every step, for all robots at once:

1. GPS robots read a (noisy) GPS fix of their offset point.
2. GPS-denied robots measure ranges to the (at most ``max_anchors`` nearest) GPS robots
   within sensor range (the ``cooperative`` estimator: GPS robots first, then the nearest
   GPS-denied ones).
3. Range-level estimators (``raw``, ``avt``, ``mean``, ``median``, ``kf``) filter each range
   channel; with ≥ 3 usable anchors and a well-conditioned geometry the robot multilaterates
   (eq. (18)-(20), optionally refined by Gauss–Newton / Huber), otherwise it dead-reckons.
   Position-level estimators (``ekf``, ``cooperative``) update the robot's EKF prior (its
   dead-reckoned point and covariance) with each range.
4. Every robot's belief (fix, estimate or dead-reckoned point) is what it broadcasts and what
   the flocking controllers use. True positions only drive the dynamics and the metrics.
5. The flocking command u_p becomes unicycle inputs [v, ω] = Λ⁻¹(θ) u_p (eq. (16)),
   saturated, and eq. (13) is integrated over dt. Each robot's next prior is its belief
   moved by its *measured* inputs (odometry: applied inputs + noise), heading known.

Randomness: initial positions come from ``SeedSequence(seed)``; sensor noise (range noise,
range dropouts, GPS noise, odometry noise) from the counter-based generator of
:mod:`avtflock.sensing.noise`, keyed by the seed: the noise of a reading is a function of (seed, step,
robot, anchor) only, so every estimator, backend and neighbour-search method sees the same
noise for the same seed.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from avtflock.errors import InputError
from avtflock.estimation.avt import NO_FEEDBACK, AVTParams, AVTState, avt_reset, avt_track
from avtflock.estimation.ekf import ekf_predict_covariance, ekf_range_update, isotropic_covariance
from avtflock.estimation.multilateration import multilaterate_batch, refine_positions
from avtflock.estimation.rangefilters import (
    KF_SLOTS,
    RangeKFParams,
    kf_reset,
    kf_update,
    kf_value,
    moving_mean,
    moving_median,
    moving_reset,
    moving_slots,
    moving_update,
)
from avtflock.model.flocking import ControllerState, flocking_command
from avtflock.model.obstacles import Obstacles, obstacle_clearance
from avtflock.model.unicycle import (
    integrate_pose,
    inverse_offset_map,
    offset_point,
    saturate_inputs,
)
from avtflock.sensing.noise import odometry_draws, step_draws, stream_key
from avtflock.sensing.ranging import GPSSchedule, gps_fixes, odometry_readings, range_readings
from avtflock.sim.metrics import compute_metrics
from avtflock.sim.results import (
    MODE_DEAD_RECKONING,
    MODE_GPS,
    MODE_MULTILATERATION,
    SimulationResult,
)
from avtflock.sim.scenario import POSITION_LEVEL_KINDS, InitialConditions, Scenario

ProgressCallback = Callable[[int, int], None]


class InitialPlacementError(InputError):
    """Random initial positions with the requested spacing do not fit in the box."""


#: Random sequential addition of disks in the plane jams at a covered fraction of about 0.547
#: (Feder 1980; Hinrichsen, Feder & Jøssang 1986): more robots than that cannot be placed.
RSA_JAMMING_COVERAGE = 0.547


def initial_poses(
    init: InitialConditions,
    n: int,
    rng: np.random.Generator,
    obstacles: Obstacles | None = None,
) -> np.ndarray:
    """Initial poses (N, 3): given, or uniform in the box with a minimum spacing (rejection),
    or on a jittered hexagonal lattice.

    Random placement draws N candidates at a time and keeps each one at least ``min_spacing``
    from those kept before it (up to 1000 rounds); a cell grid of side ``min_spacing`` finds
    the robots near a candidate, so a round costs O(N). A count that random sequential
    addition cannot reach (:func:`placement_capacity`) fails at once. With ``obstacles``,
    random candidates and lattice sites closer than half a spacing to an obstacle (or
    inside it) are skipped; given positions are taken as they are.
    """
    if init.kind == "lattice":
        return _lattice_poses(init, n, rng, obstacles)
    if init.kind == "given":
        pos = np.asarray(init.positions, dtype=float).reshape(n, 2)
        head = np.asarray(init.headings, dtype=float)
        head = np.zeros(n) if head.size == 0 else head.reshape(n)
        return np.column_stack([pos, head])
    capacity = placement_capacity(init)
    if n > capacity:
        raise InitialPlacementError(_placement_message(init, n, capacity))
    lo = np.array([init.x_range[0], init.y_range[0]])
    hi = np.array([init.x_range[1], init.y_range[1]])
    spacing = init.min_spacing
    # Cells at least `spacing` wide (never so small that coordinates / cell overflow): every
    # robot closer than `spacing` to a candidate is then in the 3×3 cells around it.
    cell = max(spacing, 1e-9 * float(np.max(hi - lo)))
    kept: list[np.ndarray] = []
    grid: dict[tuple[int, int], list[np.ndarray]] = {}
    for _ in range(1000):
        cand = rng.uniform(lo, hi, size=(n, 2))
        free = _clear_of(obstacles, cand, 0.5 * spacing)
        for c, ok in zip(cand, free, strict=True):
            if not ok:
                continue
            if len(kept) == n:
                break
            if spacing <= 0:
                kept.append(c)
                continue
            cx, cy = int(np.floor(c[0] / cell)), int(np.floor(c[1] / cell))
            near = [
                p
                for dx in (-1, 0, 1)
                for dy in (-1, 0, 1)
                for p in grid.get((cx + dx, cy + dy), ())
            ]
            # Robots outside the 3×3 cells are more than one cell side (>= spacing) away.
            if not near or np.min(np.linalg.norm(np.array(near) - c, axis=1)) >= spacing:
                kept.append(c)
                grid.setdefault((cx, cy), []).append(c)
        if len(kept) == n:
            head = rng.uniform(-np.pi, np.pi, size=n)
            return np.column_stack([np.array(kept).reshape(n, 2), head])
    raise InitialPlacementError(_placement_message(init, n, capacity))


def placement_capacity(init: InitialConditions) -> float:
    """About the most robots random placement can put ``min_spacing`` apart in the box:
    disks of diameter ``min_spacing`` in the box grown by half a spacing on each side cover
    at most the jamming fraction of random sequential addition (``RSA_JAMMING_COVERAGE``)."""
    s = init.min_spacing
    disk = math.pi * s * s / 4.0
    if disk <= 0:  # no spacing (or one so small that its disk underflows)
        return math.inf
    width = init.x_range[1] - init.x_range[0] + s
    height = init.y_range[1] - init.y_range[0] + s
    return RSA_JAMMING_COVERAGE * width * height / disk


def _placement_message(init: InitialConditions, n: int, capacity: float) -> str:
    (x0, x1), (y0, y1) = init.x_range, init.y_range
    area = (x1 - x0) * (y1 - y0)
    return (
        f"robots.initial: cannot place {n} robots {init.min_spacing} m apart at random in "
        f"x [{x0:g}, {x1:g}] × y [{y0:g}, {y1:g}] m ({area:.3g} m²; random placement fits "
        f"about {int(capacity)} at that spacing); enlarge robots.initial.x_range / y_range, "
        'lower robots.initial.min_spacing or use robots.initial.kind = "lattice"'
    )


def _clear_of(obstacles: Obstacles | None, q: np.ndarray, margin: float) -> np.ndarray:
    """Whether each point (K, 2) is more than ``margin`` from every obstacle (K,) bool."""
    if obstacles is None or obstacles.circle_radii.size + obstacles.wall_starts.shape[0] == 0:
        return np.ones(q.shape[0], dtype=bool)
    return np.all(obstacle_clearance(obstacles, q) > margin, axis=1)


def _lattice_poses(
    init: InitialConditions, n: int, rng: np.random.Generator, obstacles: Obstacles | None
) -> np.ndarray:
    """The n sites of a hexagonal lattice nearest ``init.center`` that are clear of the
    obstacles (by half a spacing), jittered; random headings."""
    side = int(np.ceil(np.sqrt(n))) + 3
    while True:
        a, b = np.meshgrid(np.arange(-side, side + 1), np.arange(-side, side + 1))
        x = (a + 0.5 * (b % 2)) * init.spacing
        y = b * init.spacing * np.sqrt(3.0) / 2.0
        sites = np.column_stack([x.ravel(), y.ravel()])
        order = np.lexsort((sites[:, 1], sites[:, 0], np.round(np.hypot(*sites.T), 9)))
        ranked = sites[order] + np.asarray(init.center)
        ranked = ranked[_clear_of(obstacles, ranked, 0.5 * init.spacing)]
        if ranked.shape[0] >= n:  # the grid spans ±side spacings: enough sites, or grow it
            break
        side *= 2
    pos = ranked[:n].copy()
    pos += rng.uniform(-1.0, 1.0, size=(n, 2)) * init.jitter * init.spacing
    return np.column_stack([pos, rng.uniform(-np.pi, np.pi, size=n)])


def resolve_gps_schedule(scenario: Scenario, rng: np.random.Generator) -> GPSSchedule:
    """The fixed schedule plus this run's random GPS events (robots with fixed events excluded)."""
    sched = scenario.gps_schedule
    ev = scenario.gps_events
    if ev.denied_fraction == 0 and ev.loss_fraction == 0:
        return sched
    start = np.array(sched.available_from, dtype=float)
    until = np.array(sched.available_until, dtype=float)
    free = np.flatnonzero(np.isneginf(start) & np.isposinf(until))
    free = rng.permutation(free)
    n_denied = int(round(ev.denied_fraction * free.size))
    start[free[:n_denied]] = np.inf
    rest = free[n_denied:]
    n_loss = int(round(ev.loss_fraction * rest.size))
    until[rest[:n_loss]] = rng.uniform(*ev.loss_window, size=n_loss)
    return GPSSchedule(start, until)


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
    scenario: Scenario,
    *,
    seed: int = 0,
    progress: ProgressCallback | None = None,
    backend: Backend = "auto",
    neighbours: Neighbours = "auto",
    metrics: bool = True,
) -> SimulationResult:
    """Run one simulation of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        Usually from :func:`avtflock.load_scenario`.
    seed : int
        Seed of every random draw (initial positions, random GPS events, range noise, range
        dropout, GPS noise, odometry noise).
        The same seed gives bit-identical results on the same machine and backend.
    progress : callable(step, n_steps), optional
        Called after every chunk of steps (``CHUNK_STEPS``, 1024 for small swarms).
    backend : {"auto", "numba", "numpy"}
        "numpy" runs the reference kernels step by step; "numba" runs the same pipeline
        compiled (:mod:`avtflock.sim._loop`), equal to the reference to floating-point
        tolerance and much faster; "auto" takes numba when it is installed.
    neighbours : {"auto", "dense", "cells"}
        How the compiled path finds neighbours: all pairs (O(N²) per step) or cell lists with
        each robot's range channels in 2·max_anchors slots (O(N)); "auto" uses cells above
        ``DENSE_MAX_ROBOTS`` robots. The two agree to floating-point tolerance (tested). The
        NumPy reference is always dense. Cell runs record no (N, N) range series.
    metrics : bool
        Compute the end-of-run metrics (:func:`avtflock.sim.metrics.compute_metrics`, which
        include the Cramér–Rao bounds). False: ``.metrics`` holds only ``backend``,
        ``neighbours`` and ``wall_time_s`` (for timing the stepping alone, or when only
        the series are wanted).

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

    # Initial positions from a sequential generator; sensor noise from the counter-based one
    # (avtflock.sensing.noise), so each reading's noise depends only on (seed, step, robot, anchor).
    init_ss, events_ss = np.random.SeedSequence(seed).spawn(2)
    pose = initial_poses(  # fails fast when the robots cannot fit
        scenario.initial, n, np.random.default_rng(init_ss), scenario.obstacles
    )
    backend = _resolve_backend(backend)
    schedule = resolve_gps_schedule(scenario, np.random.default_rng(events_ss))
    key = stream_key(seed)

    k_rec = np.arange(0, n_steps + 1, every)
    if k_rec[-1] != n_steps:
        k_rec = np.append(k_rec, n_steps)
    t_n = k_rec.size
    use_cells = _use_cells(neighbours, backend, n)
    n_range = 0 if use_cells else n  # no (N, N) range series for large swarms
    check_memory(scenario, use_cells)
    rec = {
        "t": k_rec * dt,
        "q_true": np.empty((t_n, n, 2)),
        "theta": np.empty((t_n, n)),
        "q_belief": np.empty((t_n, n, 2)),
        "gps": np.empty((t_n, n), dtype=bool),
        "mode": np.empty((t_n, n), dtype=np.int8),
        "range_measured": np.empty((t_n, n, n_range)),
        "range_filtered": np.empty((t_n, n, n_range)),
        "command": np.empty((t_n, n, 2)),
        "inputs": np.empty((t_n, n, 2)),
        "q_ref": np.empty((t_n, 2)),
    }
    state = _EngineState.initial(
        scenario, pose, slots=2 * scenario.range_sensor.max_anchors if use_cells else 0
    )
    state.schedule = schedule
    chunk = CHUNK_STEPS
    row = 0
    for k0 in range(0, n_steps + 1, chunk):
        k1 = min(k0 + chunk, n_steps + 1)
        q_ref, v_ref = scenario.reference.evaluate_many(np.arange(k0, k1) * dt)
        if backend == "numba":
            row = _run_chunk_numba(
                scenario, state, k0, k1, key, q_ref, v_ref, k_rec, row, rec, use_cells
            )
        else:
            row = _run_chunk_numpy(scenario, state, k0, k1, key, q_ref, v_ref, k_rec, row, rec)
        if progress is not None:
            progress(min(k1, n_steps), n_steps)

    for arr in rec.values():
        arr.setflags(write=False)
    series = SimulationResult(scenario=scenario, seed=seed, **rec)
    values = compute_metrics(series) if metrics else {}
    values["backend"] = backend
    values["neighbours"] = "cells" if use_cells else "dense"
    values["wall_time_s"] = time.perf_counter() - start_wall
    # The result is built complete: the series with their metrics and wall time.
    return dataclasses.replace(series, wall_time_s=values["wall_time_s"], metrics=values)


CHUNK_STEPS = 1024
DENSE_MAX_ROBOTS = 64


class RunTooLargeError(InputError):
    """A run whose recorded series would not fit in this machine's memory."""


#: Bytes per robot and recorded sample besides the ranges: q_true, theta, q_belief, command,
#: inputs (9 float64), gps and mode (2 bytes); with the end-of-run metrics' temporaries about
#: twice that is in memory at once.
_SAMPLE_BYTES_PER_ROBOT = 9 * 8 + 2
_WORKING_FACTOR = 2.0


def estimate_memory(scenario: Scenario, cells: bool) -> int:
    """Bytes a run of ``scenario`` needs for its recorded series and their metrics (an upper
    estimate; the step state itself is O(N) and small beside it). ``cells``: cell-list runs
    record no (N, N) range series."""
    n = scenario.n_robots
    samples = scenario.n_steps // scenario.record_every + 2
    per_sample = n * _SAMPLE_BYTES_PER_ROBOT + (0 if cells else 2 * 8 * n * n) + 16
    return int(_WORKING_FACTOR * samples * per_sample)


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``), None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        import os

        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(scenario: Scenario, cells: bool, available: int | None = None) -> None:
    """Refuse, before allocating anything, a run that needs more than 80 % of the available
    memory: one line with the estimate and the keys that change it."""
    need = estimate_memory(scenario, cells)
    have = available_memory() if available is None else available
    if have is None or need <= 0.8 * have:
        return
    gib = 2.0**30
    samples = scenario.n_steps // scenario.record_every + 1
    ranges = "" if cells else " and their (N, N) ranges"
    record_dt = scenario.record_every * scenario.dt
    raise RunTooLargeError(
        f"simulation: this run needs about {need / gib:.3g} GiB for {samples} recorded samples "
        f"of {scenario.n_robots} robots{ranges}, and {have / gib:.3g} GiB of memory is "
        f"available; raise simulation.record_dt (now {record_dt:g} s), shorten "
        f"simulation.duration (now {scenario.duration:g} s) or lower robots.count"
    )


Backend = Literal["auto", "numba", "numpy"]
Neighbours = Literal["auto", "dense", "cells"]


def _use_cells(neighbours: str, backend: str, n: int) -> bool:
    if neighbours not in ("auto", "dense", "cells"):
        raise ValueError(f"neighbours must be 'auto', 'dense' or 'cells' (got {neighbours!r})")
    if neighbours == "cells" and backend != "numba":
        raise ValueError("neighbours='cells' needs the numba backend")
    return neighbours == "cells" or (
        neighbours == "auto" and backend == "numba" and n > DENSE_MAX_ROBOTS
    )


def _resolve_backend(backend: str) -> str:
    if backend not in ("auto", "numba", "numpy"):
        raise ValueError(f"backend must be 'auto', 'numba' or 'numpy' (got {backend!r})")
    if backend == "numpy":
        return backend
    try:
        import avtflock.sim._loop  # noqa: F401
    except ImportError:
        if backend == "numba":
            raise
        return "numpy"
    return "numba"


@dataclass
class _EngineState:
    """Mutable per-run state carried from chunk to chunk (arrays over all robots)."""

    pose: np.ndarray  # (N, 3)
    predicted: np.ndarray  # (N, 2) dead-reckoned belief for the next step
    integral: np.ndarray  # (N, 2) PI integral
    velocity: np.ndarray  # (N, 2) commanded velocity (Olfati-Saber law)
    # Range channels (N, C): C = N (dense: channel j is the range to robot j) or S slots.
    chan_value: np.ndarray  # (N, C) filtered range: the AVT value; compiled: every filter
    avt_delta: np.ndarray  # (N, C) AVT step
    avt_last: np.ndarray  # (N, C) int8 AVT last feedback
    last_seen: np.ndarray  # (N, C) time of each channel's last reading, s
    slot_anchor: np.ndarray  # (N, S) anchor of each channel slot (cell mode), (N, 0) when dense
    chan_buf: np.ndarray  # (N, C, B) state of the moving-window / Kalman range filters
    cov: np.ndarray  # (N, 3) EKF covariance [P_xx, P_xy, P_yy] of each robot's position
    schedule: GPSSchedule  # this run's GPS schedule (fixed events + random ones)

    @classmethod
    def initial(cls, scenario: Scenario, pose: np.ndarray, slots: int = 0) -> _EngineState:
        n = pose.shape[0]
        c = slots if slots else n
        return cls(
            pose=pose,
            predicted=offset_point(pose, scenario.unicycle.offset),  # deployment point known
            integral=np.zeros((n, 2)),
            velocity=np.zeros((n, 2)),
            chan_value=np.zeros((n, c)),
            avt_delta=np.full((n, c), scenario.estimator.delta_min),
            avt_last=np.full((n, c), NO_FEEDBACK, dtype=np.int8),
            last_seen=np.full((n, c), -np.inf),
            slot_anchor=np.full((n, slots), -1, dtype=np.int64),
            chan_buf=np.full((n, c, _channel_slots(scenario)), np.nan),
            cov=isotropic_covariance(scenario.estimator.ekf_initial_std, n),
            schedule=scenario.gps_schedule,
        )


def _channel_slots(scenario: Scenario) -> int:
    """Float slots per range channel of the scenario's range filter (0: none beyond the AVT's)."""
    kind = scenario.estimator.kind
    if kind in ("mean", "median"):
        return moving_slots(scenario.estimator.window)
    return KF_SLOTS if kind == "kf" else 0


def _kf_params(scenario: Scenario) -> RangeKFParams:
    e = scenario.estimator
    return RangeKFParams(e.kf_process_noise, e.kf_measurement_variance, e.kf_initial_rate_std)


def _filter_channels(scenario, state, t, measured, valid):
    """Step every range channel that has a reading with the scenario's range filter.

    A channel starts at its first reading and again after a silence > reset_after; its
    filtered value stays usable for reset_after after its last reading. Returns the filtered
    ranges (NaN where no usable channel) and the new state arrays (assigned to ``state``).
    """
    est = scenario.estimator
    last_seen = state.last_seen
    restart = valid & (np.isneginf(last_seen) | (t - last_seen > est.reset_after))
    active = valid & ~restart
    if est.kind == "avt":
        avt_p = _avt_params(scenario)
        avt_state = AVTState(state.chan_value, state.avt_delta, state.avt_last)
        avt_state = avt_reset(avt_p, avt_state, restart, measured, initial_delta=est.delta_min)
        avt_state = avt_track(avt_p, avt_state, measured, active=active)
        state.chan_value = avt_state.value
        state.avt_delta = avt_state.delta
        state.avt_last = avt_state.last_feedback
        value = avt_state.value
    elif est.kind in ("mean", "median"):
        buf = moving_reset(state.chan_buf, restart, measured)
        state.chan_buf = moving_update(buf, active, measured)
        value = (moving_mean if est.kind == "mean" else moving_median)(state.chan_buf)
    else:  # kf
        kf_p = _kf_params(scenario)
        with np.errstate(invalid="ignore"):
            elapsed = t - last_seen
        buf = kf_reset(kf_p, state.chan_buf, restart, measured)
        state.chan_buf = kf_update(kf_p, buf, active, measured, elapsed)
        value = kf_value(state.chan_buf)
    state.last_seen = np.where(valid, t, last_seen)
    seen = state.last_seen
    usable = np.isfinite(seen) & (t - seen <= est.reset_after)
    return np.where(usable, value, np.nan), usable


def _ekf_beliefs(scenario, state, avail, fix, measured, valid):
    """EKF update of every GPS-denied robot with its readings (increasing anchor index).

    Priors: the dead-reckoned ``state.predicted`` and ``state.cov``. Anchors: GPS fixes
    (covariance 0) and, for the cooperative filter, the other denied robots' priors with
    their covariance. Returns beliefs (N, 2) and whether each robot was updated.
    """
    est = scenario.estimator
    n = avail.size
    prior_mean, prior_cov = state.predicted, state.cov
    gps_cov = isotropic_covariance(scenario.gps.noise_std, n)
    anchor_pos = np.where(avail[:, None], fix, prior_mean)
    anchor_cov = np.where(avail[:, None], 0.0, prior_cov)
    rows = np.flatnonzero(~avail)
    mean, cov = prior_mean[rows], prior_cov[rows]
    v = valid[rows]
    order = np.argsort(~v, axis=1, kind="stable")  # each row's readings first, by anchor index
    count = v.sum(axis=1)
    for rank in range(int(count.max(initial=0))):
        j = order[:, rank]
        mean, cov = ekf_range_update(
            mean,
            cov,
            anchor_pos[j],
            anchor_cov[j],
            measured[rows, j],
            est.ekf_measurement_variance,
            rank < count,
        )
    belief = fix.copy()
    belief[rows] = mean
    state.cov = gps_cov.copy()
    state.cov[rows] = cov
    updated = np.zeros(n, dtype=bool)
    updated[rows] = count > 0
    return belief, updated


def _run_chunk_numpy(scenario, state, k0, k1, key, q_refs, v_refs, k_rec, row, rec) -> int:
    """Reference path: steps k0 … k1−1 with the NumPy kernels, one step at a time."""
    n = scenario.n_robots
    dt = scenario.dt
    n_steps = scenario.n_steps
    uni = scenario.unicycle
    l_off = uni.offset
    est = scenario.estimator
    position_level = est.kind in POSITION_LEVEL_KINDS
    huber = est.huber_scale if est.refine == "huber" else None
    ctrl = ControllerState(state.integral, state.velocity)
    pose = state.pose
    not_self = ~np.eye(n, dtype=bool)
    for k in range(k0, k1):
        c = k - k0
        t = k * dt
        avail = state.schedule.available(t)
        q = offset_point(pose, l_off)
        z_range, u_drop, z_gps = step_draws(key, k, n)
        fix = gps_fixes(scenario.gps, q, avail, z_gps)
        partners = avail[None, :] | (est.kind == "cooperative")
        requested = ~avail[:, None] & partners & not_self
        measured, valid = range_readings(
            scenario.range_sensor, q, z_range, u_drop, requested, preferred=avail
        )

        if position_level:
            belief, ok = _ekf_beliefs(scenario, state, avail, fix, measured, valid)
            filtered = None  # the ranges the estimate implies: computed when recorded
        else:
            if est.kind == "raw":
                usable, filtered = valid, measured
            else:
                filtered, usable = _filter_channels(scenario, state, t, measured, valid)
                usable &= requested  # only anchors that have GPS now
                filtered = np.where(usable, filtered, np.nan)
            # Only GPS-denied robots multilaterate; non-GPS anchor rows are masked by `usable`.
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
                if est.refine != "none":
                    good = denied[ok[denied]]
                    estimate[good] = refine_positions(
                        estimate[good],
                        anchors,
                        filtered[good],
                        usable[good],
                        iterations=est.refine_iterations,
                        huber_scale=huber,
                    )
            belief = np.where(avail[:, None], fix, np.where(ok[:, None], estimate, state.predicted))

        q_ref, v_ref = q_refs[c], v_refs[c]
        command, ctrl = flocking_command(
            scenario.flocking, scenario.obstacles, ctrl, belief, q_ref, v_ref, dt
        )
        inputs = saturate_inputs(inverse_offset_map(pose[:, 2], command, l_off), uni)

        if row < k_rec.size and k == k_rec[row]:
            rec["q_true"][row] = q
            rec["theta"][row] = pose[:, 2]
            rec["q_belief"][row] = belief
            rec["gps"][row] = avail
            rec["mode"][row] = np.where(
                avail, MODE_GPS, np.where(ok, MODE_MULTILATERATION, MODE_DEAD_RECKONING)
            )
            rec["range_measured"][row] = measured
            if filtered is None:  # ekf: the range from the estimate to each anchor it read
                anchor_pos = np.where(avail[:, None], fix, state.predicted)
                implied = np.linalg.norm(belief[:, None, :] - anchor_pos[None, :, :], axis=2)
                filtered = np.where(valid, implied, np.nan)
            rec["range_filtered"][row] = filtered
            rec["command"][row] = command
            rec["inputs"][row] = inputs
            rec["q_ref"][row] = q_ref
            row += 1
        if k == n_steps:
            break
        # Dead reckoning: the robot moves its belief with its measured inputs (odometry)
        # through the same motion model (heading assumed known, e.g. from a compass).
        odometry = odometry_readings(scenario.odometry, inputs, odometry_draws(key, k, n))
        believed_pose = pose.copy()
        believed_pose[:, :2] += belief - q
        state.predicted = offset_point(
            integrate_pose(believed_pose, odometry, dt, uni.integrator), l_off
        )
        if position_level:
            state.cov = ekf_predict_covariance(
                state.cov,
                pose[:, 2],
                dt,
                l_off,
                est.odometry_v_std,
                est.odometry_omega_std,
                est.ekf_process_noise,
            )
        pose = integrate_pose(pose, inputs, dt, uni.integrator)
    state.pose = pose
    state.integral, state.velocity = ctrl.integral, ctrl.velocity
    return row


def _packed_params(scenario: Scenario) -> tuple[np.ndarray, ...]:
    """Scenario parameters packed as the float arrays :func:`compiled.run_chunk` takes."""
    from avtflock.sim import _loop as c

    f = scenario.flocking
    pi, os_ = f.pi, f.olfati_saber
    fp = np.empty(c.N_F)
    fp[[c.F_A, c.F_B, c.F_EPS, c.F_H, c.F_D, c.F_R, c.F_D_OBS, c.F_R_OBS]] = (
        f.a,
        f.b,
        f.epsilon,
        f.h,
        f.d,
        f.r,
        f.d_obstacle,
        f.r_obstacle,
    )
    fp[[c.F_KP_A, c.F_KI_A, c.F_KP_B, c.F_KP_G, c.F_NAV_X, c.F_NAV_Y, c.F_INT_LIM]] = (
        pi.kp_alpha,
        pi.ki_alpha,
        pi.kp_beta,
        pi.kp_gamma,
        *pi.nav_limit,
        pi.integral_limit,
    )
    fp[c.F_UNIT] = pi.repulsion == "unit"
    fp[c.F_SHARE] = pi.share_obstacle_terms
    fp[c.F_CONTROLLER] = 0.0 if f.controller == "pi" else 1.0
    fp[[c.F_C1A, c.F_C2A, c.F_C1B, c.F_C2B, c.F_C1G, c.F_C2G, c.F_SPEED_LIM]] = (
        os_.c1_alpha,
        os_.c2_alpha,
        os_.c1_beta,
        os_.c2_beta,
        os_.c1_gamma,
        os_.c2_gamma,
        os_.speed_limit,
    )
    fp[[c.F_R_ALPHA, c.F_D_ALPHA, c.F_D_BETA]] = f.r_alpha, f.d_alpha, f.d_beta
    u = scenario.unicycle
    up = np.array([u.offset, u.omega_max, u.speed_max, float(u.integrator == "rk4")])
    rs = scenario.range_sensor
    odo = scenario.odometry
    sp = np.array(
        [
            rs.noise_std,
            rs.max_range,
            rs.dropout,
            scenario.gps.noise_std,
            rs.max_anchors,
            odo.v_noise_std,
            odo.omega_noise_std,
        ]
    )
    e = scenario.estimator
    avt_p = _avt_params(scenario)
    ep = np.array(
        [
            c.KIND_CODES[e.kind],
            e.delta_min,
            e.delta_max,
            e.increase_factor,
            e.decrease_factor,
            float(e.boost_after_preserve),
            e.tolerance,
            e.reset_after,
            e.max_condition,
            avt_p.v_min,
            avt_p.v_max,
            e.kf_process_noise,
            e.kf_measurement_variance,
            e.kf_initial_rate_std,
            e.ekf_process_noise,
            e.ekf_measurement_variance,
            e.odometry_v_std,
            e.odometry_omega_std,
            c.REFINE_CODES[e.refine],
            e.refine_iterations,
            e.huber_scale,
        ]
    )
    return fp, up, sp, ep


def _run_chunk_numba(scenario, state, k0, k1, key, q_ref, v_ref, k_rec, row, rec, cells) -> int:
    """Fast path: the same steps through :func:`avtflock.sim._loop.run_chunk`."""
    import numba

    from avtflock.sim._loop import run_chunk, run_chunk_parallel

    fp, up, sp, ep = _packed_params(scenario)
    obs = scenario.obstacles
    sched = state.schedule
    kernel = run_chunk_parallel if cells else run_chunk
    return kernel(
        k0, k1, scenario.n_steps, scenario.dt,
        state.pose, state.predicted, state.integral, state.velocity,
        state.chan_value, state.avt_delta, state.avt_last, state.last_seen,
        state.chan_buf, state.cov, state.slot_anchor,
        cells, numba.get_num_threads() if cells else 1,
        np.ascontiguousarray(sched.available_from, dtype=float),
        np.ascontiguousarray(sched.available_until, dtype=float),
        np.uint64(key), q_ref, v_ref, fp, up, sp, ep,
        np.ascontiguousarray(obs.circle_centers), np.ascontiguousarray(obs.circle_radii),
        np.ascontiguousarray(obs.wall_starts), np.ascontiguousarray(obs.wall_ends),
        k_rec, row,
        rec["q_true"], rec["theta"], rec["q_belief"], rec["gps"], rec["mode"],
        rec["range_measured"], rec["range_filtered"], rec["command"], rec["inputs"],
        rec["q_ref"],
    )  # fmt: skip
