"""Shared fixtures: short versions of the built-in scenarios."""

from __future__ import annotations

import pytest

import avtflock


@pytest.fixture(scope="session")
def short_paper():
    """The paper scenario cut to 30 s (robot 6 GPS-denied from the start)."""
    return avtflock.load_scenario("paper", {"simulation.duration": 30.0})


@pytest.fixture(scope="session")
def paper_metrics():
    """``paper_metrics(kind)``: metrics of the full paper run, seed 0, with that estimator —
    simulated once per session and shared by the tests that compare estimators."""
    cache: dict[str, dict] = {}

    def get(kind: str) -> dict:
        if kind not in cache:
            sc = avtflock.load_scenario("paper", {"estimator.kind": kind})
            cache[kind] = avtflock.simulate(sc, seed=0).metrics
        return cache[kind]

    return get
