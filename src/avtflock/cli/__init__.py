"""The ``avtflock`` command line: a thin layer over :func:`load_scenario` and :func:`simulate`.

The only place that parses arguments; no computation happens here. Bad input exits with
code 2 and one line on stderr naming the key and what is allowed.

The package: :mod:`avtflock.cli._common` (consoles, one-line failures, scenario input),
:mod:`avtflock.cli._errors` (the error boundary and exit codes),
:mod:`avtflock.cli._commands` (`run`, `scenarios`, `show`, `animate`, `report`, `export`) and
:mod:`avtflock.cli._experiments` (`sweep`, `compare`); the commands are registered here, in
the order of ``avtflock --help``.
"""

from __future__ import annotations

import os
import sys

import typer

from avtflock.cli._commands import _default_run_name as _default_run_name
from avtflock.cli._commands import animate, export, report, run, scenarios, show
from avtflock.cli._common import _STATE
from avtflock.cli._errors import _error_boundary, _say_interrupted
from avtflock.cli._experiments import compare, sweep

__all__ = ["app", "main"]

# Above 64 robots the compiled engine runs on every core through OpenMP (numba's "omp"
# layer), whose threads by default spin while they wait at the end of each parallel loop. On
# a machine whose cores are busy with other work that spinning made a 10 000-robot simulation
# about three times slower (69 s instead of 23 s, README "Large swarms and speed"): waiting
# threads sleep instead. Results do not depend on it; OMP_WAIT_POLICY=active in the
# environment keeps the spinning. Set before the engine first runs in parallel (OpenMP reads
# it when it starts), and inherited by worker processes.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

app = typer.Typer(
    add_completion=False,
    no_args_is_help=False,
    help="Flocking of unicycle robots when some have no GPS: range-only localisation (AVT, "
    "moving filters, Kalman filters, EKF) and the paper's PI flocking.",
    pretty_exceptions_enable=False,
)
for _command in (run, scenarios, show, sweep, animate, report, export, compare):
    app.command()(_command)


def main() -> None:
    """Entry point of the ``avtflock`` console script: every command runs inside one error
    boundary (:func:`_error_boundary`), so no failure prints a bare traceback.

    Exit codes: 0 done, 1 a run failed or an internal error, 2 bad input (one line naming
    the key, file or option), 130 interrupted.
    """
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
