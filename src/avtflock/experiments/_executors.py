"""Running the runs of a sweep: in this process, on a local process pool, or on Dask.

:func:`execute` sends every pending run (its scenario as TOML text and its seed) to one
executor and hands each finished run's metrics to a callback, in the order they finish:

* one worker: the runs one after the other in this process;
* a local :class:`~concurrent.futures.ProcessPoolExecutor` (``spawn``): workers ignore Ctrl-C
  (the parent handles it and terminates them) and exit when the parent dies; a pool whose
  worker died is replaced up to :data:`POOL_RESTARTS` times, its runs in flight run again;
* Dask distributed: a cluster at a scheduler address, or an embedded ``LocalCluster``.

On a pool or Dask, a run with ``simulation.threads = "auto"`` uses one thread: the workers
already share the cores (:func:`avtflock.sim.threads.pinned`); in this process, "auto" as
usual.

A run that raises stops the sweep: no new run is started, those in flight finish and are
handed over, then :class:`SweepRunError` is raised. Ctrl-C cancels the pending runs and
propagates as :class:`KeyboardInterrupt` (``run_sweep`` turns it into
:class:`SweepInterrupted`). Errors name the parameters of ``run_sweep`` (``workers=``,
``scheduler=``, ``dask_local=True``), never command-line options.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import threading
import time
import tomllib
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from avtflock.experiments.sweep_spec import SweepError, SweepRun, point_label
from avtflock.io.config import ScenarioWarning, validate_config
from avtflock.sim.engine import simulate
from avtflock.sim.threads import pinned

# The logger of the sweep module these executors were split from (its name is kept).
_log = logging.getLogger("avtflock.experiments.sweep")


class SweepRunError(RuntimeError):
    """A run failed or a worker died. Finished runs are kept: fix and rerun to resume."""


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: pending runs were cancelled, finished ones are kept."""

    def __init__(self, done: int, total: int) -> None:
        super().__init__(f"interrupted: {done} of {total} runs done")
        self.done = done
        self.total = total


def default_workers() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def check_options(workers: int | None, scheduler: str | None, dask_local: bool) -> None:
    """Refuse conflicting executor options, and Dask options without Dask, before any work.

    Raises
    ------
    SweepError
        Naming the parameters: ``scheduler=`` with ``dask_local=True``, ``workers`` with
        ``scheduler=``, ``workers`` < 1, or ``scheduler=`` / ``dask_local=True`` without the
        ``distributed`` package.
    """
    if scheduler is not None and dask_local:
        raise SweepError("scheduler= and dask_local=True exclude each other")
    if scheduler is not None and workers is not None:
        raise SweepError("workers: not used with scheduler= (the cluster has its workers)")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise SweepError(f"workers: need at least 1 (got {workers})")
    if scheduler is not None or dask_local:
        _import_distributed()


_OnDone = Callable[[SweepRun, dict[str, Any]], None]


def execute(
    pending: Sequence[SweepRun],
    on_done: _OnDone,
    *,
    workers: int,
    scheduler: str | None = None,
    dask_local: bool = False,
    started: Callable[[], None] | None = None,
) -> None:
    """Run ``pending`` on one executor; ``on_done(run, metrics)`` after each finished run.

    Parameters
    ----------
    pending : sequence of SweepRun
        The runs to do (possibly none).
    on_done : callable(run, metrics)
        Called in this process, in the order the runs finish.
    workers : int
        Local worker processes (1: in this process), or the Dask workers of ``dask_local``.
    scheduler : str, optional
        Address of a running Dask scheduler; ``workers`` is then not used.
    dask_local : bool
        Start an embedded Dask ``LocalCluster`` of ``workers`` workers.
    started : callable(), optional
        Called once the executor is ready (after a Dask cluster started), before the first run.

    Raises
    ------
    SweepRunError
        A run raised, or local workers died more than :data:`POOL_RESTARTS` times.
    SweepError
        A Dask scheduler that cannot be reached, or a local pool started from a script
        without the main guard (:data:`MAIN_GUARD_HINT`).
    KeyboardInterrupt
        Ctrl-C: pending runs cancelled, local workers terminated.
    """
    use_dask = bool(pending) and (scheduler is not None or dask_local)
    with contextlib.ExitStack() as stack:
        client = stack.enter_context(_dask_client(scheduler, workers)) if use_dask else None
        if started is not None:
            started()
        if client is not None:
            _execute_dask(pending, on_done, client)
        elif workers == 1:
            _execute_serial(pending, on_done)
        elif pending:
            _execute_pool(pending, on_done, workers)


# ---------------------------------------------------------------- running one


def _run_one(scenario_toml: str, seed: int, pin: bool = False) -> dict[str, Any]:
    """Worker entry point: simulate a scenario given as TOML text; return its metrics.
    ``pin``: one of several workers sharing the cores, ``simulation.threads = "auto"`` runs
    on one thread (:func:`avtflock.sim.threads.pinned`)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        scenario = validate_config(tomllib.loads(scenario_toml))
    with pinned(1) if pin else contextlib.nullcontext():
        return simulate(scenario, seed=seed).metrics


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_init(parent: int) -> None:
    """Pool worker start-up. ``parent``: the sweep's pid, passed by the sweep itself: a worker
    still importing when the sweep was SIGKILLed would read its new parent from getppid()."""
    # Ctrl-C in a terminal reaches the whole process group: only the parent handles it. (The
    # worker was spawned ignoring it already, see _sigint_ignored: this is for the record.)
    _ignore_sigint()
    # A pool worker would outlive a SIGKILLed parent: exit as soon as we are reparented.
    if os.getppid() != parent:
        os._exit(1)
    threading.Thread(target=_exit_when_orphaned, args=(parent,), daemon=True).start()


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT while worker processes are spawned: an ignored signal stays ignored
    through exec, so a Ctrl-C while a worker imports (seconds on a loaded machine) is not a
    traceback from the worker. (A blocked mask is not inherited by spawn; a handler is reset.)
    A Ctrl-C within this window is lost: it spans only the first submissions."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _exit_when_orphaned(parent: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(1)


# ---------------------------------------------------------------- executors


def _failed(run: SweepRun, exc: BaseException) -> SweepRunError:
    what = f"{type(exc).__name__}: {exc}".strip().splitlines()[0].rstrip(".")
    return SweepRunError(
        f"run {run.run_id[:12]} ({point_label(run.point)}, seed {run.seed}) failed: {what}"
    )


def _execute_serial(pending: Sequence[SweepRun], on_done: _OnDone) -> None:
    for run in pending:
        try:
            metrics = _run_one(run.scenario_toml, run.seed)
        except Exception as exc:
            raise _failed(run, exc) from exc
        on_done(run, metrics)


def _mp_context() -> multiprocessing.context.BaseContext:
    # Not fork (threads of the parent, e.g. rich's refresh thread, do not survive it) and not
    # forkserver (its workers are the server's children: they cannot see the parent die).
    return multiprocessing.get_context("spawn")


def _terminate_workers(executor: ProcessPoolExecutor) -> None:
    terminate = getattr(executor, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for proc in list((getattr(executor, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()


POOL_RESTARTS = 2
"""How often a local pool whose worker died (killed, out of memory) is replaced before the
sweep gives up; runs in flight on a broken pool are run again on the new one."""


def _pool_pass(pending: Sequence[SweepRun], on_done: _OnDone, workers: int) -> list[SweepRun]:
    """Run ``pending`` on a fresh pool; return the runs lost to a broken pool."""
    executor = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=_mp_context(),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    failure: SweepRunError | None = None
    lost: list[SweepRun] = []
    try:
        # A spawning pool starts a worker at a submission while it has fewer than `workers`
        # and none idle: the first `workers` submissions start them all.
        with _sigint_ignored():
            futures = {
                executor.submit(_run_one, r.scenario_toml, r.seed, True): r
                for r in pending[:workers]
            }
        futures |= {
            executor.submit(_run_one, r.scenario_toml, r.seed, True): r for r in pending[workers:]
        }
        for fut in as_completed(futures):
            if fut.cancelled():
                continue
            exc = fut.exception()
            if exc is None:
                on_done(futures[fut], fut.result())
            elif isinstance(exc, BrokenProcessPool):
                lost.append(futures[fut])
            elif failure is None:
                # Stop scheduling; let the runs in flight finish and be kept.
                failure = _failed(futures[fut], exc)
                for other in futures:
                    other.cancel()
    except KeyboardInterrupt:
        _terminate_workers(executor)
        executor.shutdown(wait=True, cancel_futures=True)
        raise
    executor.shutdown(wait=True, cancel_futures=True)
    if failure is not None:
        raise failure
    return lost


MAIN_GUARD_HINT = (
    "local worker processes start by importing your script again (multiprocessing 'spawn'): "
    'put the call to run_sweep / run_compare under `if __name__ == "__main__":`, or pass '
    "workers=1 to run in this process"
)


def _unguarded_main_call() -> bool:
    """Whether ``__main__`` is a script that calls run_sweep / run_compare at its top level
    (outside ``if __name__ == "__main__":``): every spawned worker would call it again."""
    import ast

    import __main__

    path = getattr(__main__, "__file__", None)
    if not path or not str(path).endswith(".py"):
        return False
    try:
        tree = ast.parse(Path(path).read_text())
    except (OSError, SyntaxError, ValueError):
        return False

    def calls(nodes: Iterable[ast.AST]) -> bool:
        for node in nodes:
            if isinstance(node, ast.If) and "__name__" in ast.unparse(node.test):
                continue  # the guard (or a test of __name__): not run on import
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                continue
            for sub in ast.walk(node):
                if isinstance(sub, ast.Call):
                    f = sub.func
                    name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                    if name in ("run_sweep", "run_compare"):
                        return True
        return False

    return calls(tree.body)


def _execute_pool(pending: Sequence[SweepRun], on_done: _OnDone, workers: int) -> None:
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise SweepError(f"run_sweep called while a worker process was starting: {MAIN_GUARD_HINT}")
    if _unguarded_main_call():
        raise SweepError(f"{MAIN_GUARD_HINT}")
    todo = list(pending)
    for attempt in range(POOL_RESTARTS + 1):
        todo = _pool_pass(todo, on_done, min(workers, len(todo)))
        if not todo:
            return
        if attempt < POOL_RESTARTS:
            _log.warning("a worker process died; restarting the pool for %d runs", len(todo))
    raise SweepRunError(
        f"worker processes died {POOL_RESTARTS + 1} times (killed, or out of memory? from a "
        f"script: {MAIN_GUARD_HINT}); {len(todo)} runs not done"
    )


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise SweepError(
            "scheduler=/dask_local=True need Dask: install avtflock[dask] "
            "(pip install 'avtflock[dask]')"
        ) from None
    return distributed


@contextlib.contextmanager
def _dask_client(scheduler: str | None, workers: int) -> Iterator[Any]:
    """A Dask client: to the cluster at ``scheduler``, or to a new embedded LocalCluster."""
    distributed = _import_distributed()
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"scheduler={scheduler!r}: cannot connect ({exc})") from None
        with client:
            yield client
        return
    with (
        distributed.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        # Its workers share our process group: let Ctrl-C reach only this process.
        client.run(_ignore_sigint)
        yield client


def _execute_dask(pending: Sequence[SweepRun], on_done: _OnDone, client: Any) -> None:
    import distributed

    failure: SweepRunError | None = None
    futures: dict[Any, SweepRun] = {}
    try:
        for r in pending:
            fut = client.submit(
                _run_one, r.scenario_toml, r.seed, True, key=f"avtflock-run-{r.run_id}"
            )
            futures[fut] = r
        for fut in distributed.as_completed(list(futures)):
            run = futures[fut]
            if fut.status == "cancelled":
                continue
            try:
                metrics = fut.result()
            except Exception as exc:
                # Dask already retried a run whose worker died (KilledWorker after that).
                if failure is None:
                    failure = _failed(run, exc)
                    client.cancel([f for f in futures if not f.done()])
                continue
            on_done(run, metrics)
            fut.release()
    except KeyboardInterrupt:
        client.cancel(list(futures))
        raise
    if failure is not None:
        raise failure
