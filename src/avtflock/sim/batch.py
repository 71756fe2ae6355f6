"""B independent copies of one scenario stepped together: one compiled call runs a chunk of
steps of every copy, the copies spread over the cores (issue 14: throughput for
reinforcement learning and Monte Carlo).

Each copy is a :class:`~avtflock.sim.engine.Simulation` of its own seed — the same state
arrays, the same serial step loop (:func:`avtflock.sim._loop.run_chunk`) — so every copy
equals its own single run bit for bit, whatever B and the thread count (tested); only the
calls are shared: ``prange`` over the copies, each copy's steps on one thread.

Example::

    batch = avtflock.BatchSimulation(avtflock.load_scenario("paper"), seeds=range(64))
    batch.run()                      # or step(n), or sense() / act(commands) per step
    results = batch.results()        # one SimulationResult per seed
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numba
import numpy as np
from numba import prange
from numba.typed import List

from avtflock._jit import kernel
from avtflock.sim import _loop
from avtflock.sim import threads as _threads
from avtflock.sim.engine import Simulation, chunk_ends, chunk_steps, reference_window
from avtflock.sim.results import SimulationResult
from avtflock.sim.scenario import Scenario


def _run_batch_impl(
    k0, k1, n_steps, dt, states, worlds, obs, controller, fr, ur, sr, er, mr, params, sfr,
    recs, rows, use_cells, scratches, resume, pause,
):  # fmt: skip
    """Steps k0 … k1 − 1 of every copy b (``run_chunk`` on ``states[b]`` …, one thread per
    copy); ``rows[b]`` the copy's next sample row, updated (−1: its neighbour lists outgrew
    the scratch buffer in a paused call)."""
    for c in prange(len(states)):
        b = np.int64(c)  # typed lists are indexed by signed integers
        rows[b] = _loop.run_chunk(
            k0, k1, n_steps, dt, states[b], worlds[b], obs, controller, fr, ur, sr, er, mr,
            params, sfr, recs[b], rows[b], use_cells, 1, scratches[b], resume, pause,
        )  # fmt: skip


_run_batch = kernel(_run_batch_impl, name="run_batch", parallel=True)


class BatchSimulation:
    """B copies of ``scenario``, one per seed, stepped together in one compiled call.

    Parameters
    ----------
    scenario : Scenario
    seeds : iterable of int
        One copy per seed (at least one; duplicates allowed).
    metrics : bool
        Compute each copy's end-of-run metrics in :meth:`results` (as :func:`simulate`).
    threads : int, optional
        Threads the copies are spread over (default: every core numba may use); each copy
        runs on one thread, so the results do not depend on it.

    The copies are :attr:`simulations` (read their state there: ``pose``, ``belief`` …
    after :meth:`sense`); step them only through this object.
    """

    def __init__(
        self, scenario: Scenario, seeds: Iterable[int], *, metrics: bool = True,
        threads: int | None = None,
    ) -> None:  # fmt: skip
        seeds = [int(s) for s in seeds]
        if not seeds:
            raise ValueError("seeds: at least one")
        one = scenario if scenario.simulation.threads == 1 else _one_thread(scenario)
        self._attach([Simulation(one, seed=s, metrics=metrics) for s in seeds], threads)

    @classmethod
    def of(cls, simulations: Sequence[Simulation], threads: int | None = None) -> BatchSimulation:
        """A batch of existing simulations of one scenario, all at the same point of their
        run, each on one thread (``simulation.threads`` resolved to 1, e.g. fewer than
        :data:`~avtflock.sim.threads.THREADS_FROM` robots with "auto")."""
        if not simulations:
            raise ValueError("simulations: at least one")
        first = simulations[0]
        for s in simulations:
            if s.scenario != first.scenario:
                raise ValueError("simulations: all of one scenario")
            if (s._k, s._half) != (first._k, first._half):
                raise ValueError("simulations: all at the same step (and half-step)")
            if s._threads != 1:
                raise ValueError("simulations: each on one thread (simulation.threads = 1)")
        batch = cls.__new__(cls)
        batch._attach(list(simulations), threads)
        return batch

    def _attach(self, simulations: list[Simulation], threads: int | None) -> None:
        self.simulations = simulations
        first = simulations[0]
        self.scenario = first.scenario
        self.seeds = [s.seed for s in simulations]
        # the copies, not the robots, are spread over the cores: "auto" = every core
        self._threads = numba.get_num_threads() if threads is None else threads
        self._threads = _threads.resolve_threads(self._threads, len(simulations))
        self._state_objects = [s._state for s in self.simulations]
        self._states = _typed(self._state_objects)
        self._scratches = _typed(s._scratch for s in self.simulations)
        self._recs = _typed(s._recording for s in self.simulations)
        self._rows = np.zeros(len(simulations), dtype=np.int64)
        self._worlds = None
        self._ref_span = (0, 0)
        self._use_cells = first._use_cells
        self._k = first._k
        self._half = first._half
        self._rows[:] = [s._row for s in simulations]

    def __len__(self) -> int:
        return len(self.simulations)

    @property
    def n_steps(self) -> int:
        """Steps of each copy's run."""
        return self.scenario.n_steps

    @property
    def steps_done(self) -> int:
        """Steps run so far (the same for every copy)."""
        return min(self._k, self.n_steps)

    @property
    def done(self) -> bool:
        """Every step run and the last sample recorded."""
        return self._k > self.n_steps

    def _window(self, k0: int, stop: int) -> None:
        """Every copy's reference window covers steps k0 … stop − 1 (one evaluation for all)."""
        lo, hi = self._ref_span
        if self._worlds is not None and (stop <= k0 or (lo <= k0 and stop <= hi)):
            return
        chunk = chunk_steps(self.scenario.robots.count)
        q_ref, v_ref = reference_window(self.scenario, k0, stop, chunk)
        block = k0 + q_ref.shape[0]
        for s in self.simulations:
            s._world = s._world._replace(q_ref=q_ref, v_ref=v_ref, ref_k0=k0)
        self._worlds = _typed(s._world for s in self.simulations)
        self._ref_span = (k0, block)

    def _call(self, k0: int, k1: int, resume: bool = False, pause: bool = False) -> None:
        self._window(k0, k1 + 1 if pause else k1)
        if any(
            s._state is not o for s, o in zip(self.simulations, self._state_objects, strict=True)
        ):
            # a copy's state was replaced (set_gps gave a robot range channels)
            self._state_objects = [s._state for s in self.simulations]
            self._states = _typed(self._state_objects)
        first = self.simulations[0]
        with _threads.using(self._threads):
            _run_batch(
                k0, k1, self.n_steps, self.scenario.simulation.dt, self._states, self._worlds,
                first._obstacles, first._controller, *first._records, self._recs, self._rows,
                self._use_cells, self._scratches, resume, pause,
            )  # fmt: skip
        if (self._rows < 0).any():
            raise RuntimeError(
                "the neighbour lists outgrew their buffer in a paused step; step this "
                "scenario with step() (whole steps)"
            )
        for s, row in zip(self.simulations, self._rows.tolist(), strict=True):
            s._row = row

    def _sync(self) -> None:
        for s in self.simulations:
            s._k = self._k
            s._half = self._half

    def step(self, n: int = 1) -> int:
        """Run the next ``n`` steps of every copy (fewer at the end); returns how many ran."""
        if n < 0:
            raise ValueError(f"n must be >= 0 (got {n})")
        if self.done:
            return 0
        n_steps = self.n_steps
        target = min(self._k + n, n_steps)
        ran = target - self._k
        for k1 in chunk_ends(self._k, target, n_steps, chunk_steps(self.scenario.robots.count)):
            self._call(self._k, k1, resume=self._half)
            self._half = False
            self._k = k1
        self._sync()
        return ran

    def run(self) -> list[SimulationResult]:
        """Run every remaining step; returns :meth:`results`."""
        self.step(self.n_steps - self.steps_done)
        return self.results()

    def sense(self) -> None:
        """The first half of the next step of every copy (see :meth:`Simulation.sense`)."""
        if self.done:
            raise RuntimeError("the run is finished: nothing to sense")
        if not self._half:
            self._call(self._k, self._k, pause=True)
            self._half = True
            self._sync()

    def act(self, commands: np.ndarray | None = None, *, sense_next: bool = False) -> None:
        """Finish the step :meth:`sense` began in every copy, with ``commands`` (B, N, 2) in
        place of the flocking law's offset-point velocities (m/s; None: the law's own);
        ``sense_next``: the next step's first half in the same call."""
        if not self._half:
            self.sense()
        b, n = len(self), self.scenario.robots.count
        if commands is not None:
            u = np.asarray(commands, dtype=float)
            if u.shape != (b, n, 2):
                raise ValueError(f"commands: shape ({b}, {n}, 2) expected (got {u.shape})")
            if not np.all(np.isfinite(u)):
                raise ValueError("commands: every value must be finite (m/s)")
            for s, ui in zip(self.simulations, u, strict=True):
                s._scratch.override[:] = ui
                s._scratch.override_on[:] = True
        k = self._k
        pause = sense_next and k < self.n_steps
        try:
            self._call(k, k + 1, resume=True, pause=pause)
            self._k = k + 1
            self._half = pause
        finally:
            for s in self.simulations:
                s._scratch.override_on[:] = False
            self._sync()

    def results(self) -> list[SimulationResult]:
        """Each copy's :class:`SimulationResult` (once :attr:`done`), in the order of
        :attr:`seeds`."""
        return [s.result() for s in self.simulations]


def _one_thread(scenario: Scenario) -> Scenario:
    """``scenario`` with ``simulation.threads = 1``: each copy runs serially (the batch
    spreads the copies, not the robots, over the cores)."""
    import dataclasses

    return dataclasses.replace(
        scenario, simulation=dataclasses.replace(scenario.simulation, threads=1)
    )


def _typed(items: Iterable) -> List:
    out = List()
    for item in items:
        out.append(item)
    return out


__all__: Sequence[str] = ["BatchSimulation"]
