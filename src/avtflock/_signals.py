"""Holding back Ctrl-C (SIGINT) and SIGTERM over a step that must not be cut.

Used where an interruption half-way would leave things broken: swapping a run directory in
(:mod:`avtflock.io.staging`), and numba compiling or loading the step loop from its cache
(:mod:`avtflock.sim.engine`) — LLVM cut mid-way by a KeyboardInterrupt can abort the
process ("double free") instead of letting the CLI say "interrupted". The signals are
delivered as soon as the block ends.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold back SIGINT/SIGTERM in this thread during the block (delivered afterwards)."""
    mask = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, mask)
    except (AttributeError, OSError, ValueError):  # pragma: no cover - no POSIX signals
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
