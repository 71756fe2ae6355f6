"""A rich progress bar for sweeps and comparisons: runs done of total, elapsed time, ETA.

:class:`SweepProgressBar` is a ``progress(done, total)`` callback
(:data:`avtflock.experiments.sweep.ProgressCallback`) for
:func:`~avtflock.experiments.sweep.run_sweep` and
:func:`~avtflock.experiments.compare.run_compare`.
"""

from __future__ import annotations

import time
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TextColumn,
    TimeElapsedColumn,
)
from rich.text import Text


class _EtaColumn(ProgressColumn):
    """Remaining time from this invocation's throughput (skipped runs do not count)."""

    def render(self, task: Task) -> Text:
        f = task.fields
        new = task.completed - f["done0"]
        if task.total is not None and task.completed >= task.total:
            return Text("ETA 0:00:00", style="progress.remaining")
        if new <= 0 or f["t_last"] <= f["t0"] or task.total is None:
            return Text("ETA -:--:--", style="progress.remaining")
        rate = new / (f["t_last"] - f["t0"])
        eta = (task.total - task.completed) / rate - (time.perf_counter() - f["t_last"])
        s = max(0, int(round(eta)))
        return Text(f"ETA {s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}", style="progress.remaining")


class SweepProgressBar:
    """A rich progress bar for ``run_sweep(progress=...)``: done/total, elapsed time, ETA.

    Runs finished by an earlier invocation count as done from the start; the ETA uses only
    the runs finished now. Use as a context manager (or call :meth:`close`).
    """

    def __init__(self, console: Console | None = None, description: str = "sweep") -> None:
        self.console = console
        self.description = description
        self._bar: Progress | None = None
        self._task: Any = None

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if self._bar is None:
            self._bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("runs"),
                TimeElapsedColumn(),
                _EtaColumn(),
                console=self.console,
            )
            self._bar.start()
            self._task = self._bar.add_task(
                self.description, total=total, completed=done, t0=now, done0=done, t_last=now
            )
        else:
            self._bar.update(self._task, completed=done, total=total, t_last=now)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    def __enter__(self) -> SweepProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
