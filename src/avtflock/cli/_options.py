"""Options shared or set apart from a command's body: those of the commands that read a
recorded range log (`replay`, `fit-sensor`: their ``LOG`` argument, the ``--truth`` option,
and how they print the log's notes) and those of the live view of `run` (``--live``,
``--speed``, ``--port``, ``--host``).

The options are ``Annotated`` types, one definition and one ``--help`` text each; a command
uses them as ``truth: TruthOption = None``.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Annotated

import typer

from avtflock.cli._common import err

_LOG_HELP = (
    "A libRSF text file (its _GT sibling is the truth) or an avtflock range-log directory{} "
    "(`avtflock export RUN --format rangelog`)."
)

#: ``LOG``: a libRSF file or a range-log directory.
LogArgument = Annotated[Path, typer.Argument(metavar="LOG", help=_LOG_HELP.format(""))]
#: ``LOG`` of a command that needs the log's ground truth.
LogWithTruthArgument = Annotated[
    Path, typer.Argument(metavar="LOG", help=_LOG_HELP.format(" with truth.csv"))
]
#: ``--truth``: the ground-truth file of a libRSF log.
TruthOption = Annotated[
    Path | None, typer.Option(help="Ground-truth file of a libRSF log (default: _GT sibling).")
]


def print_notes(notes: Iterable[str]) -> None:
    """Each note as one ``note: …`` line on stderr (markup in it shown as typed)."""
    from rich.markup import escape

    for note in notes:
        err.print(f"note: {escape(note)}", soft_wrap=True)


#: ``--live``: serve the run over the Foxglove WebSocket protocol while it is computed.
LiveOption = Annotated[
    bool,
    typer.Option(
        "--live",
        help="Serve the run live over the Foxglove WebSocket protocol as it is computed (the "
        "topics of the MCAP export) and print the URL to open in Foxglove; needs the "
        'foxglove-sdk package (pip install "avtflock\\[live]"). The run directory is written '
        "as usual at the end.",
    ),
]
#: ``--speed``: the live view's pace.
SpeedOption = Annotated[
    str | None,
    typer.Option(
        metavar="X",
        help="With --live: publish at X times real time (default 1); inf or unlimited: as "
        "fast as computed.",
        show_default=False,
    ),
]
#: ``--port``: the live view's port.
PortOption = Annotated[
    int | None,
    typer.Option(
        min=0,
        max=65535,
        help="With --live: the WebSocket port (default 8765, Foxglove's; 0: any free port).",
        show_default=False,
    ),
]
#: ``--host``: the address the live view listens on.
HostOption = Annotated[
    str | None,
    typer.Option(
        help="With --live: the address to listen on (default 127.0.0.1, this machine only; "
        "0.0.0.0: every network interface).",
        show_default=False,
    ),
]
