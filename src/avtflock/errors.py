"""The one base class of expected failures: bad input that the user can fix.

Every error that is the user's input — a scenario key, a file that cannot be read or decoded,
a corrupt run directory, an output path that cannot be written, a run too large for memory —
derives from :class:`InputError`. The command line turns it into one line on stderr and exit
code 2; anything else is an internal error (exit 1, details in a log file).
"""

from __future__ import annotations


class InputError(ValueError):
    """An expected failure caused by the user's input; its message is one line that names the
    key, file or option and what is allowed."""
