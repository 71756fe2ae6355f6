"""The error boundary of the command line: every failure as one line and an exit code.

:func:`_error_boundary` gives the exit code of an exception that left a command (2 bad input,
1 internal error, its traceback logged, 130 Ctrl-C); :func:`_run_runs` does the same for the
runs of `sweep` and `compare`, whose errors name the parameters of
:func:`~avtflock.experiments.sweep.run_sweep` and are shown with the options instead
(:func:`_as_options`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import typer

from avtflock.cli._common import _STATE, _fail, _one_line, err
from avtflock.errors import InputError

if TYPE_CHECKING:  # the sweep machinery is imported when a command needs it
    from avtflock.experiments.sweep import SweepProgressBar


T = TypeVar("T")


def _run_runs(bar: SweepProgressBar, kept_in: Path, work: Callable[[], T]) -> T:
    """Run a sweep-like job under its progress bar and turn its failures into exit codes:
    bad input 2 (one line), a failed run 1, Ctrl-C 130 — saying where finished runs are kept."""
    from rich.markup import escape

    from avtflock.experiments.sweep import SweepError, SweepInterrupted, SweepRunError

    try:
        return work()
    except SweepError as exc:
        bar.close()
        _fail(escape(_as_options(str(exc))))
    except SweepInterrupted as exc:
        bar.close()
        _STATE["interrupt_reported"] = True
        err.print(
            f"[bold yellow]interrupted:[/] {exc.done} of {exc.total} runs done, kept in "
            f"{escape(str(kept_in))}; rerun the same command to resume",
            soft_wrap=True,
        )
        raise typer.Exit(code=130) from None
    except SweepRunError as exc:
        bar.close()
        message = escape(_as_options(str(exc)))
        err.print(f"[bold red]error:[/] {message}; finished runs are kept", soft_wrap=True)
        raise typer.Exit(code=1) from None
    finally:
        bar.close()


#: The parameters of run_sweep, as its errors name them, and the options that set them.
_SWEEP_OPTIONS = {"workers": "--workers", "scheduler": "--scheduler", "dask_local": "--dask-local"}


def _as_options(message: str) -> str:
    """A sweep error with the options as typed here instead of run_sweep's parameters: a
    leading ``workers:`` and ``scheduler=``, ``scheduler='tcp://…'``, ``dask_local=True``,
    ``workers=1`` in the text become ``--workers:``, ``--scheduler``, ``--scheduler tcp://…``,
    ``--dask-local``, ``--workers 1``."""
    import re

    names = "|".join(_SWEEP_OPTIONS)
    head = re.match(rf"({names}):", message)
    if head:
        message = _SWEEP_OPTIONS[head[1]] + message[len(head[1]) :]

    def option(m: re.Match[str]) -> str:
        flag, value = _SWEEP_OPTIONS[m[1]], m[2]
        return flag if value in (None, "True") else flag + " " + value.strip("'\"")

    return re.sub(rf"(?<![\w.-])({names})=(True\b|'[^']*'|\"[^\"]*\"|\d+)?", option, message)


def _say_interrupted() -> None:
    err.print("[bold yellow]interrupted[/] (Ctrl-C); no half-written output was kept")


def _log_internal_error(exc: BaseException) -> Path | None:
    """Write the traceback of an unexpected exception to a log file; its path (None if even
    that fails). ``AVTFLOCK_LOG_DIR`` chooses the directory (default: the temp directory)."""
    import os
    import tempfile
    import traceback

    folder = Path(os.environ.get("AVTFLOCK_LOG_DIR") or Path(tempfile.gettempdir()) / "avtflock")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"internal-error-{stamp}-{os.getpid()}.log"
        text = "".join(traceback.format_exception(exc))
        path.write_text(f"avtflock {' '.join(sys.argv[1:])}\n\n{text}")
        return path
    except OSError:
        return None


def _error_boundary(exc: BaseException) -> int:
    """The exit code of an exception that left a command, after saying it in one line.

    Expected failures (bad input, unreadable or unwritable paths, a full disk, memory) exit
    with 2; Ctrl-C with 130; anything else is an internal error: one line saying where the
    traceback was logged, exit 1. ``AVTFLOCK_DEBUG=1`` re-raises instead (for developers).
    """
    import errno
    import os

    from rich.markup import escape

    def say(kind: str, message: str) -> None:
        err.print(f"[bold red]{kind}:[/] {escape(_one_line(message))}", soft_wrap=True)

    if isinstance(exc, typer.Abort) and isinstance(exc.__context__, EOFError | KeyboardInterrupt):
        exc = exc.__context__  # click turns both into Abort; an EOFError is not a Ctrl-C
    if isinstance(exc, KeyboardInterrupt | typer.Abort):
        _say_interrupted()
        return 130
    if os.environ.get("AVTFLOCK_DEBUG"):
        raise exc
    if isinstance(exc, InputError):
        say("error", str(exc))
        return 2
    if isinstance(exc, MemoryError):
        say(
            "error",
            "out of memory; shorten simulation.duration, raise simulation.record_dt or use "
            "fewer robots (robots.count)",
        )
        return 2
    if isinstance(exc, OSError):
        where = exc.filename if exc.filename is not None else "output"
        reason = exc.strerror or str(exc)
        if exc.errno == errno.ENOSPC:
            reason = "no space left on the device"
        say("error", f"{where}: {reason}")
        return 2
    if getattr(exc, "exit_code", None) == 2 and hasattr(exc, "format_message"):
        # click's UsageError family (vendored by typer): exit code 2 and format_message().
        ctx = getattr(exc, "ctx", None)
        where = f"avtflock {ctx.info_name}: " if ctx is not None and ctx.info_name else ""
        say("error", f"{where}{exc.format_message()} (see --help)")
        return 2
    log = _log_internal_error(exc)
    kept = f"; the traceback is in {log}" if log else ""
    say(
        "internal error",
        f"{type(exc).__name__}: {exc}{kept} (a bug in avtflock: please report it with that file)",
    )
    return 1
