"""How many threads a run's compiled loop uses, and how they wait (``simulation.threads``).

Results never depend on it: every robot's arithmetic is the same in the serial and the
threaded build, whatever the thread count (tests/test_threads.py). What it changes is speed,
and there the choice matters:

- **Threads only where they pay.** Each step of the threaded loop opens a few parallel regions
  (OpenMP, numba's "omp" layer), each ending in a barrier that costs microseconds. Below
  :data:`THREADS_FROM` robots a step is too short to amortise them and one thread is faster
  (measured, benchmarks/results.md "Threads"): ``"auto"`` then runs the serial build.
- **Waiting threads sleep.** libgomp's default lets a thread that reached a barrier spin for a
  while before it sleeps; when another process holds a core, the spinning threads and that
  process take turns on it and a 1 000-robot run became 13x slower than on one thread (21.9
  against 295 steps/s, one niced process beside it). ``OMP_WAIT_POLICY=PASSIVE`` (set here
  unless the environment already sets it; OpenMP reads it when its first parallel region
  starts) makes them sleep: never much slower than one thread on a shared machine, at the
  price of a slower wake-up on an idle one. ``OMP_WAIT_POLICY=active`` keeps the spinning.
- **Sweeps pin one thread per worker** (:func:`pinned`): a sweep already runs one process per
  core; threads inside them would only compete.

``"auto"``: :data:`THREADS_FROM` robots or more, :func:`numba.get_num_threads` threads (all
cores, unless ``NUMBA_NUM_THREADS``, ``numba.set_num_threads`` or a sweep's pin says fewer);
fewer, one. A number: exactly that many (at most ``numba.config.NUMBA_NUM_THREADS``).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402  (after the wait policy: OpenMP reads it when it starts)

from avtflock.errors import InputError  # noqa: E402

#: Robots from which ``simulation.threads = "auto"`` runs the threaded build (below: one
#: thread). Measured on the 2-core machine (benchmarks/threads.md, 2026-12-17, after the
#: serial build began to evaluate each robot pair once): two threads gained 1.03-1.44× idle
#: from 1 000 to 4 000 robots but lost (0.80-0.89×) when another process held a core; at
#: 10 000 1.20-1.39× idle and 0.88-1.02× beside a busy core.
THREADS_FROM = 5000


class ThreadCountError(InputError):
    """``simulation.threads`` asks for more threads than numba may start in this process."""


def max_threads() -> int:
    """Threads numba may start in this process (``NUMBA_NUM_THREADS``, default: the cores)."""
    return int(numba.config.NUMBA_NUM_THREADS)


def resolve_threads(requested: int | str, n_robots: int) -> int:
    """The thread count of a run of ``n_robots`` robots for ``simulation.threads`` =
    ``requested`` ("auto" or a number ≥ 1).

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
