"""The ``avtflock`` command line: a thin layer over :func:`load_scenario` and :func:`simulate`.

The only place that parses arguments; no computation happens here. Bad input exits with
code 2 and one line on stderr naming the key and what is allowed.

The package: :mod:`avtflock.cli._common` (consoles, one-line failures, scenario input),
:mod:`avtflock.cli._errors` (the error boundary and exit codes),
:mod:`avtflock.cli._commands` (`run`, `scenarios`, `show`, `animate`, `report`, `export`) and
:mod:`avtflock.cli._experiments` (`sweep`, `compare`); :mod:`avtflock.cli._app` registers the
commands in the order of ``avtflock --help``. This module is light on purpose:
:func:`main` imports the application inside its error boundary, so that a Ctrl-C while
numpy, numba and typer load is answered with one line, not a traceback.
"""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["app", "main"]


def main() -> None:
    """Entry point of the ``avtflock`` console script: every command runs inside one error
    boundary (:func:`_error_boundary`), so no failure prints a bare traceback.

    Exit codes: 0 done, 1 a run failed or an internal error, 2 bad input (one line naming
    the key, file or option), 130 interrupted.
    """
    try:
        import typer

        from avtflock.cli._app import app
        from avtflock.cli._common import _STATE
        from avtflock.cli._errors import _error_boundary, _say_interrupted
    except KeyboardInterrupt:  # Ctrl-C while starting up (numpy, numba, typer import)
        import os
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C changes nothing now
        sys.stderr.write("interrupted (Ctrl-C) while starting; nothing was written\n")
        sys.stderr.flush()
        # Out at once: nothing was written, and a half-imported library's shutdown could still
        # end the process by the signal instead (exit -2: seen once in CI, not reproduced).
        os._exit(130)
    try:
        code = app(standalone_mode=False)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except BaseException as exc:  # noqa: BLE001 — this is the boundary
        if isinstance(exc, SystemExit):
            raise
        sys.exit(_error_boundary(exc))
    if code == 130 and not _STATE["interrupt_reported"]:  # typer turns Ctrl-C into Exit(130)
        _say_interrupted()
    if isinstance(code, int) and code:
        sys.exit(code)


def __getattr__(name: str) -> Any:
    """``app`` and ``_default_run_name`` are imported at first use (start-up stays light)."""
    if name == "app":
        from avtflock.cli._app import app

        return app
    if name == "_default_run_name":
        from avtflock.cli._commands import _default_run_name

        return _default_run_name
    raise AttributeError(f"module 'avtflock.cli' has no attribute {name!r}")
