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
   moved by its *measured* inputs (odometry: applied inputs + noise). The heading θ of
   eq. (16) and of that dead reckoning is the true one (``sensors.odometry.heading =
   "known"``) or the robot's belief θ̂ (``"estimated"``: dead-reckoned from the start
   heading with the same measured inputs; the pose EKF's own heading state).

Randomness: initial positions come from ``SeedSequence(seed)``; sensor noise (range noise,
range dropouts, GPS noise, odometry noise) from the counter-based generator of
:mod:`avtflock.sensing.noise`, keyed by the seed: the noise of a reading is a function of
(seed, step, robot, anchor) only, so every estimator and neighbour-search method sees the
same noise for the same seed.
"""

from __future__ import annotations

import dataclasses
import operator
import time
from collections.abc import Callable, Iterator
from typing import Any, Literal

import numpy as np

from avtflock.estimation import registry
from avtflock.estimation.ekf import isotropic_covariance
from avtflock.estimation.pose_ekf import COV, STATE, pose_start
from avtflock.model.controllers import CONTROLLER_CODES, ObstacleArrays
from avtflock.model.safety import STATUS_COUNT_COLUMNS
from avtflock.onboard.records import kernel_records
from avtflock.sensing.noise import stream_key
from avtflock.sensing.ranging import GPSSchedule
from avtflock.sim import _loop, _state, threads
from avtflock.sim._fastpath import FastPath
from avtflock.sim._memory import (  # noqa: F401  (re-exported: the engine's API)
    RunTooLargeError,
    available_memory,
    check_memory,
    estimate_memory,
)
from avtflock.sim._placement import (  # noqa: F401  (re-exported: the engine's API)
    RSA_JAMMING_COVERAGE,
    InitialPlacementError,
    initial_poses,
    placement_capacity,
)
from avtflock.sim.metrics import compute_metrics
from avtflock.sim.results import SimulationResult
from avtflock.sim.scenario import Scenario

ProgressCallback = Callable[[int, int], None]


def resolve_gps_schedule(scenario: Scenario, rng: np.random.Generator) -> GPSSchedule:
    """The fixed schedule (``sensors.gps.never``, ``lost_at``) plus this run's random GPS events
    (``denied_fraction``, ``loss_fraction``; robots with fixed events excluded)."""
    sched = scenario.fixed_gps_schedule
    ev = scenario.sensors.gps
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


def estimator_sections(scenario: Scenario) -> dict[str, Any]:
    """The parameters of every ``[estimator.<section>]`` table of the registry."""
    return {name: getattr(scenario.estimator, name) for name in registry.sections()}


def simulate(
    scenario: Scenario,
    *,
    seed: int = 0,
    progress: ProgressCallback | None = None,
    backend: Backend = "auto",
    neighbours: Neighbours = "auto",
    metrics: bool = True,
) -> SimulationResult:
    """Run one simulation of ``scenario``: ``Simulation(scenario, seed=seed, ...).run()``.

    Parameters
    ----------
    scenario : Scenario
        Usually from :func:`avtflock.load_scenario`.
    seed : int
        Seed of every random draw (initial positions, random GPS events, range noise, range
        dropout, GPS noise, odometry noise).
        The same seed gives bit-identical results on the same machine and backend.
    progress : callable(step, n_steps), optional
        Called after every call of the compiled loop: a chunk of steps (:func:`chunk_steps`:
        1 024 to 16 384 steps), or fewer while ``"auto"`` threads time their choice.
    backend : {"auto", "numba"}
        The compiled step loop (:mod:`avtflock.sim._loop`); both names mean it (kept for
        scripts that pass it). For a pure-Python run to debug a kernel, set the environment
        variable ``NUMBA_DISABLE_JIT=1`` before importing avtflock.
    neighbours : {"auto", "dense", "cells"}
        How the loop finds neighbours: all pairs (O(N²) per step) or cell lists with each
        robot's range channels in 2·max_anchors slots (O(N)); "auto" uses cells above
        ``DENSE_MAX_ROBOTS`` robots. The two agree to floating-point tolerance (tested). Cell
        runs record no (N, N) range series.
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
    sim = Simulation(scenario, seed=seed, backend=backend, neighbours=neighbours, metrics=metrics)
    return sim.run(progress=progress)


class Simulation:
    """One run of a scenario, stepped from Python: ``reset()``, ``step(n)``, ``run()``,
    ``result()``.

    ``Simulation(scenario, seed=s).run()`` is :func:`simulate` (bit-identical: the loop's
    results do not depend on where a run is cut into calls, tested). Construction places the
    robots, resolves the GPS events, allocates the recorded series and compiles (or loads)
    the step loop; each :meth:`step` call runs the compiled loop over the next steps.
    Step k records sample ``k / record_every`` (when due) before moving the robots, so after
    ``step(n)`` from the start the samples of steps 0 … n − 1 are written.

    Parameters are those of :func:`simulate`.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        seed: int = 0,
        backend: Backend = "auto",
        neighbours: Neighbours = "auto",
        metrics: bool = True,
    ) -> None:
        self.scenario = scenario
        self.seed = seed
        self._backend = _resolve_backend(backend)
        self._use_cells = _use_cells(neighbours, scenario.robots.count)
        self._metrics = metrics
        self.reset()

    def reset(self) -> None:
        """Back to t = 0 with the same seed: the same placement, events and noise."""
        self._start_wall = time.perf_counter()
        scenario, seed = self.scenario, self.seed
        n = scenario.robots.count
        n_steps = scenario.n_steps
        every = scenario.record_every
        use_cells = self._use_cells

        # Initial positions from a sequential generator; sensor noise from the counter-based
        # one (avtflock.sensing.noise): each reading's noise depends only on (seed, step,
        # robot, anchor).
        init_ss, events_ss = np.random.SeedSequence(seed).spawn(2)
        pose = initial_poses(  # fails fast when the robots cannot fit
            scenario.robots.initial, n, np.random.default_rng(init_ss), scenario.obstacles
        )
        schedule = resolve_gps_schedule(scenario, np.random.default_rng(events_ss))
        k_rec = np.arange(0, n_steps + 1, every)
        if k_rec[-1] != n_steps:
            k_rec = np.append(k_rec, n_steps)
        t_n = k_rec.size
        n_range = 0 if use_cells else n  # no (N, N) range series for large swarms
        estimated = scenario.sensors.odometry.heading == "estimated"
        check_memory(scenario, use_cells)
        self._rec = {
            "t": k_rec * scenario.simulation.dt,
            "q_true": np.empty((t_n, n, 2)),
            "theta": np.empty((t_n, n)),
            "theta_belief": np.empty((t_n, n if estimated else 0)),
            "q_belief": np.empty((t_n, n, 2)),
            "gps": np.empty((t_n, n), dtype=bool),
            "mode": np.empty((t_n, n), dtype=np.int8),
            "range_measured": np.empty((t_n, n, n_range)),
            "range_filtered": np.empty((t_n, n, n_range)),
            "command": np.empty((t_n, n, 2)),
            "inputs": np.empty((t_n, n, 2)),
            "q_ref": np.empty((t_n, 2)),
            "safety": np.empty((t_n, n if scenario.safety.enabled else 0), dtype=np.int8),
        }
        self._records = scenario_records(scenario)
        self._world = _state.World(
            np.array(schedule.available_from, dtype=float),  # copies: set_gps writes them
            np.array(schedule.available_until, dtype=float),
            np.uint64(stream_key(seed)), np.zeros((0, 2)), np.zeros((0, 2)), 0,
        )  # fmt: skip
        w = self._world
        # channel rows: every robot (dense), or those without GPS at some step (cells)
        end = n_steps * scenario.simulation.dt
        denied = (w.gps_from > 0.0) | (w.gps_until <= end) | (not use_cells)
        self._state = _initial_state(
            scenario, pose, denied, slots=2 * scenario.sensors.range.max_anchors if use_cells else 0
        )
        self._scratch = _state.make_scratch(n, scenario.sensors.range.max_anchors, use_cells)
        self._obstacles = ObstacleArrays.of(scenario.obstacles)
        self._controller = CONTROLLER_CODES[scenario.flocking.controller]
        self._recording = _loop.Recording(
            k_rec, *(self._rec[k] for k in _loop.Recording._fields[1:])
        )
        # threads only where they pay (sim/threads.py); the count never changes the numbers
        self._threads = threads.resolve_threads(scenario.simulation.threads, n)
        self._chooser = (  # "auto" on several threads: measured during the run
            threads.ThreadChooser(self._threads)
            if scenario.simulation.threads == "auto" and self._threads > 1
            else None
        )
        self._loops = {1: _loop.run_chunk}  # the serial build on one thread, else the threaded
        if self._threads > 1:
            self._loops[self._threads] = _loop.run_chunk_parallel
        self._n_steps = n_steps
        self._dt = float(scenario.simulation.dt)
        self._chunk = chunk_steps(n)
        self._fast: dict[int, FastPath] = {}  # by thread count: resolved by its first call
        self._k = 0  # the next step to run
        self._half = False  # the first half of step _k has run (sense), not its second
        self._row = 0  # the next sample to write
        self._result: SimulationResult | None = None
        self._call(0, 0)  # compile or load the loop (Ctrl-C meanwhile is held: _signals)
        if self._chooser is not None:  # and the serial one, which the chooser will time
            self._call(0, 0, n_threads=1)

    def _call(
        self, k0: int, k1: int, resume: bool = False, pause: bool = False, n_threads: int = 0
    ) -> bool:
        """Run steps k0 … k1 − 1 in one call of the compiled loop (``resume``: from the second
        half of step k0; ``pause``: then the first half of step k1) on ``n_threads`` threads
        (0: the current choice); true if it went the fast way.

        The first call of a build (the serial one, or the threaded one) goes through numba's
        dispatcher (which compiles or loads the loop and types every argument); the next ones
        call the compiled overload directly (:class:`FastPath`) as long as the argument
        objects keep their types."""
        n_threads = n_threads or self._current_threads
        loop = self._loops[n_threads]
        dt = self._dt
        stop = k1 + 1 if pause else k1
        w = self._world
        if stop > k0 and not (w.ref_k0 <= k0 and stop <= w.ref_k0 + w.q_ref.shape[0]):
            q_ref, v_ref = reference_window(self.scenario, k0, stop, self._chunk)
            self._world = w = w._replace(q_ref=q_ref, v_ref=v_ref, ref_k0=k0)
        st, sc, f = self._state, self._scratch, self._fast.get(n_threads)
        if f is not None and (
            (
                w is f.world
                and st is f.state
                and sc is f.scratch
                and self._records is f.records
                and self._recording is f.recording
                and self._obstacles is f.obstacles
            )
            or f.adopt(self)
        ):  # the objects the entry point was typed for, or new ones of the same types
            call = f.entry
            args = f.arguments(k0, k1, self._row, resume, pause)
        else:
            call = loop
            args = (
                k0, k1, self._n_steps, dt, st, w, self._obstacles, self._controller,
                *self._records, self._recording, self._row, self._use_cells, n_threads, sc,
                resume, pause,
            )  # fmt: skip
        if n_threads == 1:  # the serial build: numba's thread count does not matter
            row = call(*args)
        else:
            with threads.using(n_threads):
                row = call(*args)
        if call is loop and (f is None or f.entry is not None):
            # typed and checked by the dispatcher: resolve (again) the overload it ran
            self._fast[n_threads] = FastPath.resolve(loop, args, self, n_threads)
        if row < 0:
            raise RuntimeError(
                "the neighbour lists outgrew their buffer in a paused step; step this "
                "scenario with step() (whole steps) or neighbours='dense'"
            )
        self._row = row
        return call is not loop

    @property
    def _current_threads(self) -> int:
        return self._threads if self._chooser is None else self._chooser.current

    @property
    def n_steps(self) -> int:
        """Steps of the whole run (``duration / dt``)."""
        return self._n_steps

    @property
    def steps_done(self) -> int:
        """Steps run so far (0 … ``n_steps``)."""
        return min(self._k, self.n_steps)

    @property
    def time(self) -> float:
        """Simulation time of the next step, s."""
        return self.steps_done * self.scenario.simulation.dt

    @property
    def done(self) -> bool:
        """Every step run and the last sample (t = duration) recorded."""
        return self._k > self.n_steps

    @property
    def n_recorded(self) -> int:
        """Samples written so far: rows 0 … n_recorded − 1 of :meth:`series` are valid."""
        return self._row

    @property
    def pose(self) -> np.ndarray:
        """The robots' true poses [x, y, θ] (N, 3) now (a read-only view)."""
        return self._read_only(self._state.pose)

    def _sensed(self, name: str) -> None:
        if not self._half:
            raise RuntimeError(f"{name}: call sense() first (it is this step's, once sensed)")

    @staticmethod
    def _read_only(a: np.ndarray) -> np.ndarray:
        view = a.view()
        view.setflags(write=False)
        return view

    @property
    def belief(self) -> np.ndarray:
        """(N, 2) what each robot believes its offset point is (and broadcasts), this step
        (after :meth:`sense`)."""
        self._sensed("belief")
        return self._read_only(self._scratch.belief)

    @property
    def gps(self) -> np.ndarray:
        """(N,) bool: which robots have GPS this step (after :meth:`sense`)."""
        self._sensed("gps")
        return self._read_only(self._scratch.avail)

    @property
    def heading(self) -> np.ndarray:
        """(N,) the heading θ (rad) each robot steers with this step: the true one, or its
        belief θ̂ with ``sensors.odometry.heading = "estimated"`` (after :meth:`sense`)."""
        self._sensed("heading")
        return self._read_only(self._scratch.th_hat)

    @property
    def mode(self) -> np.ndarray:
        """(N,) int8 how each robot knows its position this step: 0 GPS, 1 multilateration
        (or an estimator's update), 2 dead reckoning (after :meth:`sense`)."""
        self._sensed("mode")
        return self._read_only(self._scratch.mode)

    @property
    def command(self) -> np.ndarray:
        """(N, 2) the flocking law's command u (m/s) this step, before the safety filter:
        what :meth:`act` uses when given no command (after :meth:`sense`)."""
        self._sensed("command")
        return self._read_only(self._scratch.command)

    @property
    def covariance(self) -> np.ndarray | None:
        """(N, 2, 2) the position estimators' covariance, m² (``ekf``, ``cooperative``,
        ``pose-ekf``; GPS robots σ_GPS² I), or None for the range-level estimators (after
        :meth:`sense`)."""
        self._sensed("covariance")
        st = self._state
        if st.pose_cov.shape[0]:
            c = st.pose_cov.reshape(-1, 6, 6)[:, :2, :2].copy()
        elif registry.get(self.scenario.estimator.kind).level == "position":
            c = np.stack([st.cov[:, [0, 1]], st.cov[:, [1, 2]]], axis=1)
        else:
            return None
        c.setflags(write=False)
        return c

    def readings(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """This step's range readings as arrays (after :meth:`sense`): peers (N, A) int64 and
        ranges (N, A) m, of which the first ``count[i]`` of row i are read; count (N,)."""
        self._sensed("readings")
        sc = self._scratch
        return tuple(self._read_only(a) for a in (sc.read_j, sc.read_v, sc.n_read))

    def ranges(self) -> list[list[tuple[int, float]]]:
        """This step's range readings of each robot: [(peer, range m), …] per robot (after
        :meth:`sense`; :meth:`readings` gives them as arrays)."""
        peer, value, count = self.readings()
        return [
            list(zip(peer[i, :c].tolist(), value[i, :c].tolist(), strict=True))
            for i, c in enumerate(count.tolist())
        ]

    def set_gps(self, robot: int, available: bool) -> None:
        """From the next step on, robot ``robot`` (0-based) has GPS or not (until the end of
        the run, or the next call)."""
        n = self.scenario.robots.count
        if not 0 <= robot < n:
            raise ValueError(f"robot: an index 0 … {n - 1} (got {robot})")
        t = (self._k + (1 if self._half else 0)) * self.scenario.simulation.dt
        w = self._world
        if available:
            w.gps_from[robot] = t
            w.gps_until[robot] = np.inf
        else:
            w.gps_until[robot] = min(w.gps_until[robot], t)
            if w.gps_from[robot] >= t:
                w.gps_from[robot] = np.inf
            if self._state.chan_row[robot] < 0:  # it will range: it needs range channels
                self._state = _state.with_channel_row(self._state, robot)

    def series(self) -> dict[str, np.ndarray]:
        """The recorded series as read-only views of their whole buffers (names as in
        :class:`SimulationResult`; ``safety`` is its ``safety_status``): only the first
        :attr:`n_recorded` rows are written."""
        return {name: self._read_only(arr) for name, arr in self._rec.items()}

    def step(self, n: int = 1, progress: ProgressCallback | None = None) -> int:
        """Run the next ``n`` steps (fewer at the end of the run); returns how many ran.

        Reaching the last step also records the final sample (t = duration), after which
        :attr:`done` is true. ``progress(step, n_steps)`` is called after every call of the
        compiled loop (a chunk, or fewer steps while ``"auto"`` threads time their choice).
        """
        n = operator.index(n)
        if n < 0:
            raise ValueError(f"n must be >= 0 (got {n})")
        n_steps = self._n_steps
        if self._k > n_steps:  # done
            return 0
        target = self._k + n
        if target > n_steps:
            target = n_steps
        ran = target - self._k
        choose = self._chooser
        while True:
            n_threads, chunk = (0, self._chunk) if choose is None else choose.next_call(self._chunk)
            k1 = next(chunk_ends(self._k, target, n_steps, chunk), None)
            if k1 is None:
                break
            start = time.perf_counter()
            fast = self._call(self._k, k1, resume=self._half, n_threads=n_threads)
            if choose is not None:
                choose.record(n_threads, k1 - self._k, time.perf_counter() - start, fast)
            self._half = False
            self._k = k1
            if progress is not None:
                progress(min(k1, n_steps), n_steps)
        return ran

    # -- a step in two halves: what the robots know, then what they do --------------------

    def sense(self) -> None:
        """Run the first half of the next step: sensing, beliefs, neighbour lists and the
        flocking command (:attr:`command`), and stop there. The next :meth:`act`,
        :meth:`step` or :meth:`run` finishes the step. Calling it twice is harmless."""
        if self.done:
            raise RuntimeError("the run is finished: nothing to sense")
        if not self._half:
            self._call(self._k, self._k, pause=True)
            self._half = True

    def act(
        self, command: np.ndarray | None = None, robots: np.ndarray | None = None, *,
        sense_next: bool = False,
    ) -> None:  # fmt: skip
        """Finish the step :meth:`sense` began, with ``command`` (N, 2) — or (len(robots), 2)
        for the robots listed in ``robots`` — in place of the flocking law's offset-point
        velocity u (m/s; then the safety filter, if on, and eq. (16) as usual); None: the
        law's own. ``sense_next``: run the next step's first half in the same call."""
        if not self._half:
            self.sense()
        sc = self._scratch
        if command is not None:
            n = self.scenario.robots.count
            idx = np.arange(n) if robots is None else np.asarray(robots, dtype=np.int64)
            u = np.asarray(command, dtype=float).reshape(idx.size, 2)
            if not np.all(np.isfinite(u)):
                raise ValueError("command: every value must be finite (m/s)")
            if idx.size and (idx.min() < 0 or idx.max() >= n):
                raise ValueError(f"robots: indices 0 … {n - 1} (got {idx.tolist()})")
            sc.override[idx] = u
            sc.override_on[idx] = True
        k = self._k
        pause = bool(sense_next) and k < self._n_steps  # the last step only records
        try:
            self._call(k, k + 1, resume=True, pause=pause)
            self._k = k + 1
            self._half = pause
        finally:
            if command is not None:
                sc.override_on[:] = False

    def run(self, progress: ProgressCallback | None = None) -> SimulationResult:
        """Run every remaining step and return :meth:`result`."""
        self.step(self.n_steps - self.steps_done, progress=progress)
        return self.result()

    def result(self) -> SimulationResult:
        """The run's :class:`SimulationResult` with its metrics (once :attr:`done`)."""
        if self._result is not None:
            return self._result
        if not self.done:
            raise RuntimeError(
                f"the run is not finished ({self.steps_done} of {self.n_steps} steps): "
                "call step() or run() first"
            )
        rec = dict(self._rec)
        for arr in rec.values():
            arr.setflags(write=False)
        theta_belief = rec.pop("theta_belief")
        safety = rec.pop("safety")
        scenario = self.scenario
        series = SimulationResult(
            scenario=scenario, seed=self.seed, **rec,
            theta_belief=theta_belief if scenario.sensors.odometry.heading == "estimated"
            else None,
            safety_status=safety if scenario.safety.enabled else None,
            safety_counts=self._state.safety_count.sum(axis=0),
        )  # fmt: skip
        values = compute_metrics(series) if self._metrics else {}
        values["backend"] = self._backend
        values["neighbours"] = "cells" if self._use_cells else "dense"
        values["threads"] = self._threads if self._chooser is None else self._chooser.most_used()
        if self._chooser is not None:
            values["threads_steps"] = self._chooser.summary()
        values["wall_time_s"] = time.perf_counter() - self._start_wall
        # The result is built complete: the series with their metrics and wall time.
        self._result = dataclasses.replace(
            series, wall_time_s=values["wall_time_s"], metrics=values
        )
        return self._result


CHUNK_STEPS = 1024
#: A chunk (one call of the compiled loop) holds about this many robot-steps, between
#: CHUNK_STEPS and MAX_CHUNK_STEPS steps: each call costs ~1 ms of argument checking and
#: reference evaluation, which small swarms would otherwise pay every 1 024 steps.
CHUNK_ROBOT_STEPS = 100_000
MAX_CHUNK_STEPS = 16_384


def chunk_steps(n_robots: int) -> int:
    """Steps per call of the compiled loop for ``n_robots`` robots (results do not depend
    on it: tested)."""
    return max(CHUNK_STEPS, min(MAX_CHUNK_STEPS, CHUNK_ROBOT_STEPS // max(n_robots, 1)))


def chunk_ends(k: int, target: int, n_steps: int, chunk: int) -> Iterator[int]:
    """The end k1 of each call of the compiled loop that runs steps k … target − 1, at most
    ``chunk`` steps a call; the call that reaches ``n_steps`` also runs k = n_steps, which
    only records (so a call at k = target = n_steps still runs, once)."""
    while k < target or k == n_steps == target:
        k1 = k + chunk
        if k1 > target:
            k1 = target
        if k1 == n_steps:
            k1 += 1
        yield k1
        k = k1


def reference_window(scenario: Scenario, k0: int, stop: int, chunk: int):
    """(q_ref, v_ref) of steps k0 … at least stop − 1: a chunk's worth at once, so that short
    calls reuse it (never past step n_steps)."""
    block = max(stop, min(k0 + chunk, scenario.n_steps + 1))
    return scenario.reference.evaluate_many(np.arange(k0, block) * scenario.simulation.dt)


DENSE_MAX_ROBOTS = 64


Backend = Literal["auto", "numba", "numpy"]
Neighbours = Literal["auto", "dense", "cells"]


def _use_cells(neighbours: str, n: int) -> bool:
    if neighbours not in ("auto", "dense", "cells"):
        raise ValueError(f"neighbours must be 'auto', 'dense' or 'cells' (got {neighbours!r})")
    return neighbours == "cells" or (neighbours == "auto" and n > DENSE_MAX_ROBOTS)


def _resolve_backend(backend: str) -> str:
    if backend == "numpy":
        raise ValueError(
            "backend='numpy' was removed: every equation now has one compiled implementation; "
            "for a pure-Python run set NUMBA_DISABLE_JIT=1 before importing avtflock"
        )
    if backend not in ("auto", "numba"):
        raise ValueError(f"backend must be 'auto' or 'numba' (got {backend!r})")
    return "numba"


def _initial_state(
    scenario: Scenario, pose: np.ndarray, channel_rows: np.ndarray, slots: int = 0
) -> _state.State:
    """The state at t = 0: range channels for the robots flagged in ``channel_rows`` (N,),
    ``slots`` of them per robot (cell lists), or one per robot."""
    n = pose.shape[0]
    c = slots if slots else n
    chan_row = np.full(n, -1, dtype=np.int64)
    rows = np.flatnonzero(channel_rows)
    chan_row[rows] = np.arange(rows.size)
    entry = registry.get(scenario.estimator.kind)
    params = estimator_sections(scenario).get(entry.section)
    l_off = scenario.robots.offset
    predicted = pose[:, :2] + l_off * np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])
    prior_std = entry.initial_std(params) if entry.initial_std is not None else 0.0
    pose_state, pose_cov = np.zeros((0, STATE)), np.zeros((0, COV))
    if entry.level == "pose":  # the deployment pose is known; its prior spread is the kernel's
        pose_state, pose_cov = np.zeros((n, STATE)), np.zeros((n, COV))
        rec = registry.parameter_record(estimator_sections(scenario), scenario.sensors.range)
        for i in range(n):
            pose_start(pose_state, pose_cov, i, predicted[i, 0], predicted[i, 1], pose[i, 2], rec)
    # an estimated heading starts at the true start heading (known, as the start point)
    estimated = scenario.sensors.odometry.heading == "estimated"
    heading = pose[:, 2].copy() if estimated else np.zeros(0)
    return _state.State(
        pose=pose,
        predicted=predicted,  # the deployment point is known
        integral=np.zeros((n, 2)),
        velocity=np.zeros((n, 2)),
        chan_row=chan_row,
        **_state.channel_arrays(rows.size, c, slots, entry.state_size(params)),
        cov=isotropic_covariance(prior_std, n),
        pose_state=pose_state,
        pose_cov=pose_cov,
        heading=heading,
        sigma=np.zeros(n),
        safety_count=np.zeros((n, STATUS_COUNT_COLUMNS), dtype=np.int64),
    )


def scenario_records(scenario: Scenario) -> _state.Records:
    """The scenario's parameters as the records the compiled loop takes (those of the
    on-board robot too: :func:`avtflock.onboard.records.kernel_records`)."""
    return _state.Records(*kernel_records(scenario))
