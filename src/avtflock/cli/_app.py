"""The ``avtflock`` Typer application: the commands registered in the order of ``--help``."""

from __future__ import annotations

import os

import typer

from avtflock.cli._commands import animate, export, report, run, scenarios, show
from avtflock.cli._experiments import compare, sweep
from avtflock.cli._fit import fit_sensor
from avtflock.cli._replay import replay

__all__ = ["app"]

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
    "moving filters, Kalman filters, EKF, pose EKF) and the paper's PI flocking; replay of "
    "recorded range logs.",
    pretty_exceptions_enable=False,
)
for _command in (run, scenarios, show, sweep, animate, report, export, compare, replay):
    app.command()(_command)
app.command("fit-sensor")(fit_sensor)
