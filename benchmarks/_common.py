"""What the benchmark scripts share: the machine they ran on."""

from __future__ import annotations

import os
import platform
import re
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


def section(text: str, begin: str, end: str) -> str:
    """The ``begin`` … ``end`` section of ``text`` (markers and its newline included), or ""."""
    found = re.search(re.escape(begin) + ".*?" + re.escape(end) + "\n?", text, re.S)
    return found.group(0) if found else ""


def splice(path: Path, text: str, begin: str, end: str) -> str:
    """``path``'s text with its ``begin`` … ``end`` section replaced by ``text`` (or appended):
    a script's own section of a Markdown file that others write too (results.md)."""
    old = path.read_text() if path.is_file() else ""
    kept = section(old, begin, end)
    if kept:
        return old.replace(kept, text, 1)
    return old.rstrip("\n") + ("\n\n" if old.strip() else "") + text
