"""Cramér–Rao bound of snapshot range-only localisation: hand values and properties."""

from __future__ import annotations

import math

import numpy as np
import pytest

import avtflock
from avtflock.bounds import range_crlb_rmse


def test_symmetric_three_anchors_hand_value():
    # Anchors at 120° around the robot: Σ u uᵀ = (3/2) I, so J = 3/(2σ²) I and
    # trace(J⁻¹) = 2 · 2σ²/3, i.e. RMSE ≥ σ·√(4/3) ≈ 1.1547 σ, whatever the radius.
    ang = np.deg2rad([90.0, 210.0, 330.0])
    for radius in (0.5, 3.0):
        anchors = radius * np.column_stack([np.cos(ang), np.sin(ang)])
        bound = range_crlb_rmse(anchors, [0.0, 0.0], [True, True, True], 0.05)
        assert bound == pytest.approx(0.05 * math.sqrt(4.0 / 3.0), rel=1e-12)


def test_two_orthogonal_anchors_and_degenerate_cases():
    # u = (1, 0) and (0, 1): J = I/σ², trace(J⁻¹) = 2σ²
    b = range_crlb_rmse([[-1.0, 0.0], [0.0, -2.0]], [0.0, 0.0], [True, True], 0.1)
    assert b == pytest.approx(0.1 * math.sqrt(2.0))
    # one anchor, or anchors on one line through the robot: position not determined
    assert range_crlb_rmse([[1.0, 0.0]], [0.0, 0.0], [True], 0.1) == np.inf
    line = range_crlb_rmse([[1.0, 0.0], [-2.0, 0.0], [3.0, 0.0]], [0.0, 0.0], [True] * 3, 0.1)
    assert line == np.inf
    # invalid anchors are ignored
    b2 = range_crlb_rmse(
        [[-1.0, 0.0], [0.0, -2.0], [5.0, 5.0]], [0.0, 0.0], [True, True, False], 0.1
    )
    assert b2 == pytest.approx(b)
    with pytest.raises(ValueError, match="sigma"):
        range_crlb_rmse([[1.0, 0.0]], [0.0, 0.0], [True], 0.0)


def test_more_anchors_lower_bound_and_scales_with_sigma():
    rng = np.random.default_rng(0)
    anchors = rng.uniform(-3, 3, size=(8, 2))
    few = range_crlb_rmse(anchors, [0.1, 0.2], [True] * 3 + [False] * 5, 0.05)
    many = range_crlb_rmse(anchors, [0.1, 0.2], [True] * 8, 0.05)
    assert many < few
    assert range_crlb_rmse(anchors, [0.1, 0.2], [True] * 8, 0.1) == pytest.approx(2 * many)


def test_raw_pipeline_does_not_beat_the_bound_on_the_paper_run():
    sc = avtflock.load_scenario("paper", {"estimator.kind": "raw", "simulation.duration": 200.0})
    m = avtflock.simulate(sc, seed=0).metrics
    for robot, bound in m["crlb_rmse_m"].items():
        assert bound > 0
        assert m["position_rmse_m"][robot] >= 0.9 * bound  # LS is near-efficient, never far below
