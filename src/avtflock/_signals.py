"""Holding back Ctrl-C (SIGINT) and SIGTERM over a step that must not be cut.

Used where an interruption half-way would leave things broken: swapping a run directory in
(:mod:`avtflock.io.staging`), and numba compiling or loading any kernel from its cache
(:func:`hold_signals_while_compiling`, installed by :mod:`avtflock._jit`): a KeyboardInterrupt
raised inside numba's code generation leaves half-built llvmlite objects whose destructors
then print tracebacks, and can abort the process ("double free"), instead of letting the CLI
say "interrupted". The signals are delivered as soon as the block ends.

In the main thread the Python-level handlers are swapped for ones that only take note (a
signal may reach the process through any OS thread, e.g. one of numba's workers, so masking
the main thread alone is not enough); elsewhere the thread's signal mask is used.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

_HELD = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold back SIGINT/SIGTERM during the block; those that arrived are delivered afterwards."""
    if threading.current_thread() is not threading.main_thread():
        with _masked():
            yield
        return
    pending: list[int] = []

    def note(signum: int, _frame: Any) -> None:
        if signum not in pending:
            pending.append(signum)

    old = {}
    for sig in _HELD:
        handler = signal.getsignal(sig)
        if handler in (signal.SIG_IGN, None):  # ignored stays ignored; not ours to touch
            continue
        old[sig] = signal.signal(sig, note)
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        for sig in pending:
            signal.raise_signal(sig)


@contextlib.contextmanager
def _masked() -> Iterator[None]:
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, set(_HELD))
    except (AttributeError, OSError, ValueError):  # pragma: no cover - no POSIX signals
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class _CompileGuard:
    """numba event listener: signals held from the outermost compiler-lock entry to its exit
    (compiling and loading from the on-disk cache both take that lock)."""

    def __init__(self) -> None:
        self._depth = threading.local()

    def notify(self, event: Any) -> None:
        depth = getattr(self._depth, "n", 0)
        if event.is_start:
            if depth == 0:
                self._depth.block = signals_deferred()
                self._depth.block.__enter__()
            self._depth.n = depth + 1
        elif depth > 0:
            self._depth.n = depth - 1
            if depth == 1:
                self._depth.block.__exit__(None, None, None)


_installed = False


def hold_signals_while_compiling() -> None:
    """Install (once per process) the listener that holds SIGINT/SIGTERM while numba compiles."""
    global _installed
    if _installed:
        return
    from numba.core import event

    class _Listener(event.Listener):
        def __init__(self, guard: _CompileGuard) -> None:
            self._guard = guard

        def on_start(self, event: Any) -> None:
            self._guard.notify(event)

        def on_end(self, event: Any) -> None:
            self._guard.notify(event)

    event.register("numba:compiler_lock", _Listener(_CompileGuard()))
    _installed = True
