"""How many threads a run's compiled loop uses, and how they wait (``simulation.threads``).

Results never depend on it: every robot's arithmetic is the same in the serial and the
threaded build, whatever the thread count (tests/test_threads.py). What it changes is speed,
and there the choice matters:

- **Threads only where they pay.** Each step of the threaded loop opens a few parallel regions
  (OpenMP, numba's "omp" layer), each ending in a barrier that costs microseconds. Below
  :data:`THREADS_FROM` robots a step is short: two threads gain little idle and lose much
  beside a busy core (benchmarks/threads.md): ``"auto"`` then runs the serial build.
- **Measured during the run.** From :data:`THREADS_FROM` robots, whether the threads pay
  depends on what else the machine runs: ``"auto"`` times the run's own calls on both
  choices and runs the faster (:class:`ThreadChooser`); the run's metrics say which ran how
  many steps (``threads``, ``threads_steps``).
- **Waiting threads spin briefly, then sleep.** libgomp's default lets a thread that reached a
  barrier spin for about 3 ms (300 000 spins) before it sleeps; when another process holds a
  core, the spinning threads and that process take turns on it and a 1 000-robot run became
  13x slower than on one thread (21.9 against 295 steps/s, one niced process beside it).
  Sleeping at once (``OMP_WAIT_POLICY=PASSIVE``) costs a wake-up at every one of a step's
  parallel regions instead: on this VM 1 000 robots ran 0.39-0.53 µs per robot-step on two
  threads, against 0.30 with :data:`SPIN_COUNT` spins first (one thread: 0.54). So
  ``OMP_WAIT_POLICY`` defaults here to ``PASSIVE``, and ``GOMP_SPINCOUNT`` (which libgomp takes
  over the policy's spin count) to :data:`SPIN_COUNT` unless the environment sets it or
  ``OMP_WAIT_POLICY``. libgomp reads both when it is loaded (numba loads it at its first
  parallel launch or thread-count call): set them before anything else loads it. Beside a
  busy core two threads then lose more (1.15 against 0.64 µs with ``PASSIVE``, one thread
  0.53), which ``"auto"`` avoids: it measures, and runs one thread there. (``GOMP_SPINCOUNT``
  is libgomp's: numba's TBB layer, or an LLVM or Intel OpenMP, keep their own waits.)
- **Sweeps pin one thread per worker** (:func:`pinned`): a sweep already runs one process per
  core; threads inside them would only compete.

``"auto"``: :data:`THREADS_FROM` robots or more, one thread or :func:`numba.get_num_threads`
threads (all cores, unless ``NUMBA_NUM_THREADS``, ``numba.set_num_threads`` or a sweep's pin
says fewer), whichever the run measures faster; fewer robots, one. A number: exactly that
many (at most ``numba.config.NUMBA_NUM_THREADS``).
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Iterator

#: Spins a waiting OpenMP thread makes before it sleeps (``GOMP_SPINCOUNT``, unless the
#: environment sets it or ``OMP_WAIT_POLICY``): tens of µs, long enough to bridge the serial
#: gaps between a small swarm's parallel regions, short enough to cost little when another
#: process holds a core. Measured (2026-12-17 23:05, 1 000 robots, two threads, idle): 0, 1 000,
#: 2 000, 5 000 spins gave 0.39-0.53, 0.30-0.42, 0.30, 0.30 µs per robot-step.
SPIN_COUNT = 2000
if "OMP_WAIT_POLICY" not in os.environ:
    os.environ.setdefault("GOMP_SPINCOUNT", str(SPIN_COUNT))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402  (after the wait policy: libgomp reads it when loaded)

from avtflock.errors import InputError  # noqa: E402

#: Robots from which ``simulation.threads = "auto"`` may run the threaded build (below: one
#: thread, the serial build). Measured on the 2-core machine (benchmarks/threads.md,
#: 2026-12-17 23:37, AMD EPYC, with the short spin): two threads gained 1.02× idle at 100
#: robots, 1.31× at 1 000, 1.79× at 2 000 and 1.91× at 10 000; beside a busy core 0.25×,
#: 0.49×, 0.56×, 0.85×. From here the run measures both (:class:`ThreadChooser`): a busy core
#: costs little. (Two threads paid from ≈ 250 robots idle; the bound also decides the vector
#: env's and the batch's threading, so it stays.)
THREADS_FROM = 1000


class ThreadCountError(InputError):
    """``simulation.threads`` asks for more threads than numba may start in this process."""


def max_threads() -> int:
    """Threads numba may start in this process (``NUMBA_NUM_THREADS``, default: the cores)."""
    return int(numba.config.NUMBA_NUM_THREADS)


def resolve_threads(requested: int | str, n_robots: int) -> int:
    """The thread count of a run of ``n_robots`` robots for ``simulation.threads`` =
    ``requested`` ("auto" or a number ≥ 1): for "auto" with more than one, the most the run
    may use (it chooses between one and that: :class:`ThreadChooser`).

    Raises
    ------
    ThreadCountError
        A number above :func:`max_threads`.
    """
    if requested == "auto":
        return numba.get_num_threads() if n_robots >= THREADS_FROM else 1
    count = int(requested)
    if count > max_threads():
        raise ThreadCountError(
            f"simulation.threads: at most {max_threads()} here (the threads numba may start: "
            f"NUMBA_NUM_THREADS or the cores), got {count}"
        )
    return count


@contextlib.contextmanager
def using(threads: int) -> Iterator[None]:
    """Run the block's parallel regions on ``threads`` threads (numba's count is per calling
    thread: restored afterwards)."""
    before = numba.get_num_threads()
    if threads == before:
        yield
        return
    numba.set_num_threads(threads)
    try:
        yield
    finally:
        numba.set_num_threads(before)


@contextlib.contextmanager
def pinned(threads: int = 1) -> Iterator[None]:
    """``"auto"`` runs in the block use at most ``threads`` threads: a sweep's worker, one of
    several processes sharing the cores."""
    with using(min(threads, numba.get_num_threads())):
        yield


class ThreadChooser:
    """Which of one thread and ``many`` runs the next call of the compiled loop, chosen from
    the wall time of the calls of this run (``simulation.threads = "auto"``, from
    :data:`THREADS_FROM` robots).

    Whether two threads pay depends on what else the machine runs, now: idle, two threads
    gained 1.4-1.9× at 10 000 robots; beside a process holding a core they lost up to 0.85×.
    So the run measures. It starts on ``many`` threads; each *epoch* (calls of the current
    choice, cut to end when the epoch does) is followed by a *probe*: one short call (about
    ``probe_seconds``) on the other choice. The probe, if faster per step than the epoch by
    more than ``margin`` (3 %: no flapping between two about equal), is the choice of the next
    epoch; else the current choice stays. The first epoch is as short as a probe (the run
    compares both at once); an epoch that confirmed the choice is followed by one twice as long
    (at least ``first_epoch``, at most ``max_epoch``); a switch starts again at
    ``first_epoch``. An epoch also lasts at least 1 / ``probe_share`` probes (a probe is at
    least one step: ≈ 0.1 s on one thread at 100 000 robots). Steady state, the probes take
    < 1 % of the time (at most ``probe_share``); if the load changes, the run follows it
    within an epoch (and the call running when it changed). The numbers never depend on it
    (each robot's arithmetic is the same on any thread count: tests/test_threads.py).

    Pure bookkeeping (no numba): :meth:`next_call` says how to run the next call,
    :meth:`record` is told how long it took. A call that also compiled or loaded its build
    is recorded with ``measured=False``: it does not count.
    """

    def __init__(
        self,
        many: int,
        probe_seconds: float = 0.05,
        first_epoch: float = 1.0,
        max_epoch: float = 16.0,
        margin: float = 0.03,
        probe_share: float = 0.05,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        if many < 2:
            raise ValueError(f"many: a choice needs at least 2 threads, got {many}")
        self.many = many
        self.current = many
        self.probe_seconds = probe_seconds
        self.first_epoch = first_epoch
        self.max_epoch = max_epoch
        self.margin = margin
        self.probe_share = probe_share
        self._clock = clock
        self._epoch = probe_seconds
        self._epoch_end: float | None = None
        self._rate: dict[int, float] = {}  # steps per second of the latest measured call
        self._epoch_run = [0, 0.0]  # measured steps and seconds of the current choice's epoch
        self._probing = False
        self.steps_on = {many: 0, 1: 0}  # steps run on each choice
        self.switches = 0

    @property
    def other(self) -> int:
        return 1 if self.current == self.many else self.many

    def next_call(self, max_steps: int) -> tuple[int, int]:
        """(threads, at most how many steps) of the next call."""
        now = self._clock()
        if self._epoch_end is None:
            self._epoch_end = now + self._epoch
        rate = self._rate.get(self.current)
        if rate is None:  # nothing measured yet: a short first call
            return self.current, max(1, min(max_steps, 8))
        if now >= self._epoch_end:
            self._probing = True
            probe_rate = self._rate.get(self.other, rate)
            return self.other, max(1, min(max_steps, math.ceil(self.probe_seconds * probe_rate)))
        left = math.ceil((self._epoch_end - now) * rate)
        return self.current, max(1, min(max_steps, left))

    def record(self, threads: int, steps: int, seconds: float, measured: bool = True) -> None:
        """A call of ``steps`` steps on ``threads`` threads took ``seconds``."""
        self.steps_on[threads] = self.steps_on.get(threads, 0) + steps
        probe, self._probing = self._probing, False
        if not measured or steps <= 0 or seconds <= 0.0:
            return  # (a probe not measured is tried again at the next call)
        self._rate[threads] = steps / seconds
        if not probe or threads != self.other:
            self._epoch_run[0] += steps
            self._epoch_run[1] += seconds
            return
        epoch_steps, epoch_seconds = self._epoch_run
        epoch_rate = epoch_steps / epoch_seconds if epoch_seconds > 0 else self._rate[self.current]
        self._epoch_run = [0, 0.0]
        shortest = max(self.first_epoch, seconds / self.probe_share)
        if self._rate[threads] > epoch_rate * (1.0 + self.margin):
            self.current = threads
            self.switches += 1
            self._epoch = shortest
        else:
            self._epoch = max(min(2.0 * self._epoch, self.max_epoch), shortest)
        self._epoch_end = self._clock() + self._epoch

    def most_used(self) -> int:
        """The thread count that ran the most steps (``many`` on a tie)."""
        return max(self.steps_on, key=lambda t: (self.steps_on[t], t))

    def summary(self) -> str:
        """How the steps were shared, e.g. ``"2 threads 97.2 %, 1 thread 2.8 % (1 switch)"``."""
        total = sum(self.steps_on.values()) or 1
        parts = [
            f"{t} thread{'s' if t > 1 else ''} {100 * n / total:.1f} %"
            for t, n in sorted(self.steps_on.items(), reverse=True)
        ]
        switches = f"{self.switches} switch{'es' if self.switches != 1 else ''}"
        return f"{', '.join(parts)} ({switches})"
