"""What the benchmark scripts share: the machine they ran on."""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cores() -> str:
    """E.g. "2 cores (Intel(R) Xeon(R) Processor @ 2.00GHz)"."""
    return f"{os.cpu_count()} cores ({cpu_model()})"


def publish(text: str, name: str, no_write: bool) -> None:
    """Print a benchmark's Markdown and, unless ``no_write``, write it to benchmarks/<name>."""
    print(text)
    if not no_write:
        (Path(__file__).resolve().parent / name).write_text(text + "\n")
