"""Shared fixtures: short versions of the built-in scenarios."""

from __future__ import annotations

import pytest

import avtflock


@pytest.fixture(scope="session")
def short_paper():
    """The paper scenario cut to 30 s (robot 6 GPS-denied from the start)."""
    return avtflock.load_scenario("paper", {"simulation.duration": 30.0})
