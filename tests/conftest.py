"""Shared fixtures: short versions of the built-in scenarios."""

from __future__ import annotations

import golden_cases
import pytest

import avtflock


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "golden: the golden-results test (tests/test_golden.py, ~50 full runs)"
    )


@pytest.fixture(scope="session")
def short_paper():
    """The paper scenario cut to 30 s (robot 6 GPS-denied from the start)."""
    return avtflock.load_scenario("paper", {"simulation.duration": 30.0})


@pytest.fixture(scope="session")
def simulated():
    """``simulated(scenario, overrides, seed)``: a :class:`golden_cases.Run` (metrics, golden
    record, series fingerprints) of that run, simulated once per session — the golden test and
    the fixtures below share their runs."""
    cache: dict[tuple, golden_cases.Run] = {}

    def get(scenario: str, overrides: dict, seed: int) -> golden_cases.Run:
        key = golden_cases.run_key(scenario, overrides, seed)
        if key not in cache:
            cache[key] = golden_cases.run(scenario, overrides, seed)
        return cache[key]

    return get


@pytest.fixture(scope="session")
def paper_metrics(simulated):
    """``paper_metrics(kind)``: metrics of the full paper run, seed 0, with that estimator —
    simulated once per session (shared with the golden test) by the tests that compare
    estimators."""
    return lambda kind: simulated("paper", {"estimator.kind": kind}, 0).metrics
