"""The ``avtflock`` Typer application: the commands registered in the order of ``--help``."""

from __future__ import annotations

import typer

from avtflock.cli._commands import animate, export, report, run, scenarios, show
from avtflock.cli._experiments import compare, sweep
from avtflock.cli._fit import fit_sensor
from avtflock.cli._replay import replay

__all__ = ["app"]

# How the engine's threads wait (OMP_WAIT_POLICY, GOMP_SPINCOUNT) and how many it uses:
# avtflock.sim.threads.

app = typer.Typer(
    add_completion=False,
    no_args_is_help=False,
    help="Flocking of unicycle robots when some have no GPS: range-only localisation (AVT, "
    "moving filters, Kalman filters, EKF, pose EKF) and the paper's PI flocking; replay of "
    "recorded range logs.",
    pretty_exceptions_enable=False,
)
for _command in (run, scenarios, show, sweep, animate, report, export, compare, replay):
    app.command()(_command)
app.command("fit-sensor")(fit_sensor)
