"""What the commands share: the two consoles, one-line failures (exit code 2), and a scenario
read with its ``--set`` overrides (warnings shown, errors as one line)."""

from __future__ import annotations

import warnings
from typing import Any

import typer
from rich.console import Console

from avtflock.io.config import ScenarioError, ScenarioWarning, load_config, parse_value

err = Console(stderr=True, highlight=False)
out = Console(highlight=False)


#: Whether a command already said it was interrupted (then :func:`avtflock.cli.main` does not).
_STATE = {"interrupt_reported": False}


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _fail(message: str) -> None:
    """One line on stderr (user input with newlines in it included), exit code 2."""
    err.print(f"[bold red]error:[/] {_one_line(message)}", soft_wrap=True)
    raise typer.Exit(code=2)


def _parse_sets(sets: list[str] | None) -> dict[str, Any]:
    overrides: dict[str, Any] = {}
    for item in sets or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            _fail(f"--set {item!r}: expected dotted.key=value, e.g. flocking.pi.kp_alpha=3")
        overrides[key.strip()] = parse_value(value.strip())
    return overrides


def _load(scenario: str, sets: list[str] | None, extra: dict[str, Any] | None = None):
    overrides = _parse_sets(sets)
    overrides.update(extra or {})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        try:
            sc = load_config(scenario, overrides)
        except ScenarioError as exc:
            _fail(str(exc))
    for w in caught:
        if issubclass(w.category, ScenarioWarning):
            err.print(f"[yellow]warning:[/] {w.message}", soft_wrap=True)
    return sc
