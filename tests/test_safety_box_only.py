"""The safety filter's BOX_ONLY status (model/safety.py): a command changed only to fit the
input box (|v| ≤ speed_max, |ω| ≤ omega_max), no barrier active, told apart from a barrier
intervention (MODIFIED); the same command either way; qp_project_2d's own statuses unchanged;
the box-only fraction in the metrics and the safety figure."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avtflock import load_scenario, simulate
from avtflock.model.controllers import ObstacleArrays
from avtflock.model.obstacles import Obstacles
from avtflock.model.safety import (
    BOX_ONLY,
    INFEASIBLE,
    MODIFIED,
    STATUS_COUNT_COLUMNS,
    UNCHANGED,
    SafetyParams,
    constraint_capacity,
    input_box_count,
    qp_project_2d,
    safety_constraints_row,
    safety_filter_row,
)
from avtflock.model.unicycle import UnicycleRecord, offset_inputs
from avtflock.sim import metrics as sim_metrics
from avtflock.viz._figure_common import agg_figure
from avtflock.viz.safety_figure import plot_safety, safety_series

BOXED = UnicycleRecord(offset=0.01, omega_max=math.pi, speed_max=0.3, rk4=False)
NO_OBSTACLES = ObstacleArrays.of(Obstacles())
NO_SIGMA = np.empty(0)
SR = SafetyParams(enabled=True, gamma=1.0).record(0.2)


def _filter(i, u_ref, q, nbrs, th, ur=BOXED, sr=SR):
    q = np.ascontiguousarray(q, float)
    nbr = np.asarray(nbrs, np.int64)
    size = constraint_capacity(len(nbr), 0, 0)
    bufs = np.empty((size, 2)), np.empty(size), np.empty(size)
    return safety_filter_row(
        i, float(u_ref[0]), float(u_ref[1]), q, NO_SIGMA, nbr, 0, len(nbr), NO_OBSTACLES, th,
        ur, sr, *bufs,
    )  # fmt: skip


def test_status_codes_keep_their_values() -> None:
    """Saved run directories hold 0/1/2: the new status is a new value, counted in column
    status − 1 of the loop's (N, STATUS_COUNT_COLUMNS) counts."""
    assert (UNCHANGED, MODIFIED, INFEASIBLE, BOX_ONLY) == (0, 1, 2, 3)
    assert STATUS_COUNT_COLUMNS == BOX_ONLY


def test_a_lateral_command_alone_is_box_only_and_is_the_saturated_one() -> None:
    # Heading along x, u_ref sideways at 0.2 m/s > l ω_max = 3.1 cm/s: ω saturates.
    status, ux, uy = _filter(0, (0.05, 0.2), [[0.0, 0.0]], [], 0.0)
    assert status == BOX_ONLY
    v, w = offset_inputs(0.0, ux, uy, BOXED)
    assert (v, w) == pytest.approx(offset_inputs(0.0, 0.05, 0.2, BOXED), abs=1e-12)
    assert w == pytest.approx(math.pi) and v == pytest.approx(0.05)


def test_a_neighbour_in_the_way_is_a_barrier_intervention() -> None:
    # Head-on at 0.25 m (D = 0.2), u_ref along the heading, inside the box: the barrier acts.
    status, ux, _ = _filter(0, (0.2, 0.0), [[0.0, 0.0], [0.25, 0.0]], [1], 0.0)
    assert status == MODIFIED and ux < 0.2


def test_box_projection_that_breaks_a_barrier_is_not_box_only() -> None:
    # Too fast (v > speed_max) towards a neighbour: clipping v to 0.3 alone would still
    # violate the pair barrier, so a barrier is active at the optimum.
    status, ux, _ = _filter(0, (0.5, 0.0), [[0.0, 0.0], [0.25, 0.0]], [1], 0.0)
    assert status == MODIFIED and ux < 0.3 - 1e-6
    # Far from it, the same command is only clipped.
    status, ux, _ = _filter(0, (0.5, 0.0), [[0.0, 0.0], [3.0, 0.0]], [1], 0.0)
    assert status == BOX_ONLY and ux == pytest.approx(0.3)


def test_unbounded_inputs_are_never_box_only() -> None:
    free = UnicycleRecord(offset=0.01, omega_max=math.inf, speed_max=math.inf, rk4=False)
    assert _filter(0, (0.05, 5.0), [[0.0, 0.0]], [], 0.0, ur=free)[0] == UNCHANGED
    assert _filter(0, (0.2, 0.0), [[0.0, 0.0], [0.25, 0.0]], [1], 0.0, ur=free)[0] == MODIFIED


@settings(max_examples=300, deadline=None)
@given(
    th=st.floats(-math.pi, math.pi),
    ux=st.floats(-1.0, 1.0),
    uy=st.floats(-1.0, 1.0),
    qx=st.floats(-1.0, 1.0),
    qy=st.floats(-1.0, 1.0),
)
def test_statuses_agree_with_qp_project_2d(th, ux, uy, qx, qy) -> None:
    """Same command as qp_project_2d; BOX_ONLY exactly when that command is the box's own
    clipping of u_ref (offset_inputs' saturation) and satisfies every barrier row, MODIFIED
    otherwise; UNCHANGED and INFEASIBLE untouched."""
    q = np.array([[0.0, 0.0], [qx, qy]])
    nbr = np.array([1], np.int64)
    size = constraint_capacity(1, 0, 0)
    a, b = np.empty((size, 2)), np.empty(size)
    m = safety_constraints_row(0, q, NO_SIGMA, nbr, 0, 1, NO_OBSTACLES, th, BOXED, SR, a, b)
    n_hard = input_box_count(BOXED)
    ref = qp_project_2d(ux, uy, a, b, m, n_hard, np.empty(size))
    status, fx, fy = _filter(0, (ux, uy), q, [1], th)
    assert (fx, fy) == (ref[1], ref[2])
    if ref[0] != MODIFIED:
        assert status == ref[0]
        return
    assert status in (MODIFIED, BOX_ONLY)
    # the saturated inputs of u_ref, mapped back to the offset point's velocity
    v, w = offset_inputs(th, ux, uy, BOXED)
    cx = math.cos(th) * v - math.sin(th) * BOXED.offset * w
    cy = math.sin(th) * v + math.cos(th) * BOXED.offset * w
    # the clipped command's worst barrier slack (normalised; +inf without barrier rows)
    worst = min(
        ((a[k, 0] * cx + a[k, 1] * cy - b[k]) / math.hypot(a[k, 0], a[k, 1])
         for k in range(n_hard, m)),
        default=math.inf,
    )  # fmt: skip
    if status == BOX_ONLY:
        assert worst >= -1e-9
        assert (fx, fy) == pytest.approx((cx, cy), abs=1e-9)
    else:  # a barrier is active: the clipped command is not inside every barrier
        assert worst <= 1e-9


# ---------------------------------------------------------------- metrics and figure


@pytest.fixture(scope="module")
def plain():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(load_scenario("paper", {"simulation.duration": 5.0}), seed=0)


def test_box_only_fraction_is_a_metric_only_with_the_filter(plain) -> None:
    assert "safety_box_only_fraction" not in plain.metrics  # off: the keys of before
    assert "safety_box_only_fraction" in sim_metrics.METRIC_MEANINGS
    sc = dataclasses.replace(
        plain.scenario, safety=dataclasses.replace(plain.scenario.safety, enabled=True)
    )
    n, steps = plain.n_robots, plain.scenario.n_steps
    counts = np.array([2 * steps, 3, steps], np.int64)  # modified, infeasible, box only
    on = dataclasses.replace(plain, scenario=sc, safety_counts=counts)
    m = sim_metrics.compute_metrics(on)
    assert m["safety_box_only_fraction"] == pytest.approx(1.0 / n)
    assert m["safety_active_fraction"] == pytest.approx((3 * steps + 3) / (n * steps))
    assert m["safety_infeasible_count"] == 3


def test_figure_draws_the_box_only_fraction(plain) -> None:
    t_n, n = plain.gps.shape
    status = np.zeros((t_n, n), dtype=np.int8)
    status[:, 0] = BOX_ONLY
    status[::2, 1] = MODIFIED
    status[1::2, 2] = INFEASIBLE
    res = dataclasses.replace(plain, safety_status=status)
    s = safety_series(res)
    np.testing.assert_allclose(s.box_only, 1.0 / n, atol=1e-15)
    np.testing.assert_allclose(s.active, 2.0 / n, atol=1e-15)
    np.testing.assert_allclose(s.infeasible, (s.idx % 2) / n, atol=1e-15)
    fig = agg_figure((8, 6))
    top, _ = plot_safety(res, axes=list(fig.subplots(2, 1, sharex=True)))
    (line,) = [ln for ln in top.get_lines() if ln.get_gid() == "box_only"]
    np.testing.assert_allclose(line.get_ydata(), s.box_only, atol=0)
    fig.clear()
