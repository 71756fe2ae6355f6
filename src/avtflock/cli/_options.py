"""What the commands that read a recorded range log share (`replay`, `fit-sensor`): their
``LOG`` argument, the ``--truth`` option, and how they print the log's notes.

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
