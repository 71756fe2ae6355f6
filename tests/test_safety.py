"""Tests for the CBF safety filter (src/avtflock/model/safety.py).

Families: hand values (one active row: the projection onto a line; two: the corner; u_ref
feasible returned bit for bit; zero rows, parallel rows, m = 0; the constraint rows of a pair,
a circle and a wall with each margin mode); properties against independent solvers (clarabel
on random feasible QPs, scipy's HiGHS on the least-violation LP of random infeasible ones);
the input box against ``offset_inputs``' saturation; closed loops with these kernels alone
(single-integrator points and a unicycle, Euler steps): pairs, walls and circles kept at their
distance, margins growing by k (σ_i + σ_j), an unsafe start recovered; the parameters.
"""

from __future__ import annotations

import math

import clarabel
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pydantic import TypeAdapter, ValidationError
from scipy import sparse
from scipy.optimize import linprog, nnls

from avtflock.model.controllers import ObstacleArrays
from avtflock.model.obstacles import Obstacles
from avtflock.model.safety import (
    BOX_ONLY,
    INFEASIBLE,
    MARGIN_COVARIANCE,
    MARGIN_FIXED,
    MARGIN_NONE,
    MODIFIED,
    ROBUST_SIN_MAX,
    UNCHANGED,
    SafetyParams,
    SafetyRecord,
    constraint_capacity,
    input_box_count,
    position_std,
    qp_project_2d,
    robust_pair_rows,
    safety_constraints_row,
    safety_filter_row,
)
from avtflock.model.unicycle import (
    UnicycleRecord,
    integrate_row,
    offset_inputs,
    offset_point,
    offset_velocity,
)

FREE = UnicycleRecord(offset=0.01, omega_max=math.inf, speed_max=math.inf, rk4=False)
NO_OBSTACLES = ObstacleArrays.of(Obstacles())
NO_SIGMA = np.empty(0)


def _qp(r, a, b, n_hard: int = 0):
    a = np.ascontiguousarray(np.asarray(a, float).reshape(-1, 2))
    b = np.ascontiguousarray(np.asarray(b, float).reshape(-1))
    return qp_project_2d(float(r[0]), float(r[1]), a, b, b.shape[0], n_hard, np.empty(len(b)))


def _record(
    d=0.5, gamma=1.0, obstacle_margin=0.0, margin="none", k=2.0, margin_max=math.inf
) -> SafetyRecord:
    return SafetyParams(
        enabled=True, obstacle_margin=obstacle_margin, gamma=gamma, margin=margin, confidence=k,
        margin_max=margin_max,
    ).record(d)  # fmt: skip


def _obstacles(circles=(), walls=()) -> ObstacleArrays:
    centers = [c[:2] for c in circles]
    radii = [c[2] for c in circles]
    starts = [w[0] for w in walls]
    ends = [w[1] for w in walls]
    return ObstacleArrays.of(Obstacles.from_arrays(centers, radii, starts, ends))


def _rows(i, q, sigma, nbrs, obs, th, ur, sr):
    q = np.ascontiguousarray(q, float)
    nbr = np.asarray(nbrs, np.int64)
    size = constraint_capacity(len(nbr), obs.circle_radii.shape[0], obs.wall_starts.shape[0])
    a, b = np.full((size, 2), np.nan), np.full(size, np.nan)
    m = safety_constraints_row(i, q, sigma, nbr, 0, len(nbr), obs, th, ur, sr, a, b)
    assert m <= size
    return a[:m], b[:m]


# ---------------------------------------------------------------------------
# The QP by hand
# ---------------------------------------------------------------------------


def test_no_rows_and_feasible_reference_are_returned_bit_for_bit() -> None:
    r = (0.1 + 0.2, 1.0 / 3.0)  # not representable: any arithmetic would show
    assert _qp(r, np.empty((0, 2)), np.empty(0)) == (UNCHANGED, r[0], r[1])
    a = [[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]]  # x ≥ 0, y ≥ 0, x + y ≤ 2
    assert _qp(r, a, [0.0, 0.0, -2.0]) == (UNCHANGED, r[0], r[1])
    # On the boundary exactly: still feasible, still untouched.
    assert _qp((0.0, 0.5), a, [0.0, 0.0, -2.0]) == (UNCHANGED, 0.0, 0.5)


def test_one_active_row_projects_onto_its_line() -> None:
    # x + y ≥ 2 from the origin: the foot of the perpendicular, (1, 1).
    status, ux, uy = _qp((0.0, 0.0), [[1.0, 1.0]], [2.0])
    assert status == MODIFIED
    assert (ux, uy) == pytest.approx((1.0, 1.0), abs=1e-15)
    # 3x − 4y ≥ 5 from (1, 2): λ = (5 − (3 − 8))/25 = 0.4, u = (1 + 1.2, 2 − 1.6).
    status, ux, uy = _qp((1.0, 2.0), [[3.0, -4.0], [0.0, 1.0]], [5.0, -10.0])
    assert status == MODIFIED
    assert (ux, uy) == pytest.approx((2.2, 0.4), abs=1e-15)


def test_two_active_rows_give_the_corner() -> None:
    # x ≥ 1 and y ≥ 1 from the origin: (1, 1).
    assert _qp((0.0, 0.0), [[1.0, 0.0], [0.0, 1.0]], [1.0, 1.0]) == (MODIFIED, 1.0, 1.0)
    # y ≤ 0 and y ≥ x − 2 (i.e. x − y ≤ 2) from (3, 1): projecting onto either line alone
    # violates the other; the corner is (2, 0).
    status, ux, uy = _qp((3.0, 1.0), [[0.0, -1.0], [-1.0, 1.0]], [0.0, -2.0])
    assert status == MODIFIED
    assert (ux, uy) == pytest.approx((2.0, 0.0), abs=1e-15)


def test_zero_rows() -> None:
    # a = 0, b ≤ 0: always satisfied, ignored.
    assert _qp((1.0, 2.0), [[0.0, 0.0]], [0.0]) == (UNCHANGED, 1.0, 2.0)
    status, ux, uy = _qp((0.0, 0.0), [[0.0, 0.0], [1.0, 0.0]], [-1.0, 1.0])
    assert (status, ux, uy) == (MODIFIED, 1.0, 0.0)
    # a = 0, b > 0: never satisfied, reported; the other rows still honoured.
    status, ux, uy = _qp((0.0, 0.0), [[0.0, 0.0], [1.0, 0.0]], [1.0, 1.0])
    assert (status, ux, uy) == (INFEASIBLE, 1.0, 0.0)
    assert _qp((0.5, 0.0), [[0.0, 0.0]], [1.0]) == (INFEASIBLE, 0.5, 0.0)


def test_parallel_rows() -> None:
    # Same direction: x ≥ 1, x ≥ 2 → (2, y_ref).
    assert _qp((0.0, 3.0), [[1.0, 0.0], [2.0, 0.0]], [1.0, 4.0]) == (MODIFIED, 2.0, 3.0)
    # A strip 1 ≤ x ≤ 3 and a reference left of it.
    assert _qp((0.0, 3.0), [[1.0, 0.0], [-1.0, 0.0]], [1.0, -3.0]) == (MODIFIED, 1.0, 3.0)
    # An empty strip x ≥ 2, x ≤ 1: the least violation, 0.5 at x = 1.5, closest to u_ref.
    assert _qp((0.0, 3.0), [[1.0, 0.0], [-1.0, 0.0]], [2.0, -1.0]) == (INFEASIBLE, 1.5, 3.0)
    # Normalised violations: 2x ≥ 4 is x ≥ 2 (violation measured in ‖a‖ units).
    assert _qp((0.0, 3.0), [[2.0, 0.0], [-1.0, 0.0]], [4.0, -1.0]) == (INFEASIBLE, 1.5, 3.0)


def test_infeasible_keeps_hard_rows() -> None:
    # Hard: |x| ≤ 1 (rows 0, 1). Soft: x ≥ 3 and y ≥ 0, y ≤ −2 (empty in y, violation 1 at y = −1).
    a = [[-1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]
    b = [-1.0, -1.0, 3.0, 0.0, 2.0]
    status, ux, uy = _qp((0.0, 0.0), a, b, n_hard=2)
    # max violation min over |x| ≤ 1: soft x ≥ 3 gives ≥ 2 at x = 1; y: 1. t* = 2 at x = 1;
    # every y with |y + 1| ≤ 1 attains it: the closest to y_ref = 0 is y = 0.
    assert status == INFEASIBLE
    assert (ux, uy) == pytest.approx((1.0, 0.0), abs=1e-15)


# ---------------------------------------------------------------------------
# The QP against independent solvers
# ---------------------------------------------------------------------------


def _clarabel(r: np.ndarray, a: np.ndarray, b: np.ndarray, tol: float):
    """clarabel's (status, u, multipliers) for min ½‖u − r‖² s.t. a u ≥ b."""
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = tol
    solver = clarabel.DefaultSolver(
        sparse.csc_matrix(np.eye(2)), -r, sparse.csc_matrix(-a), -b,
        [clarabel.NonnegativeConeT(len(b))], s,
    )  # fmt: skip
    sol = solver.solve()
    return str(sol.status), np.array(sol.x), np.array(sol.z)


def _polished(r, a, b, x, z) -> np.ndarray | None:
    """clarabel's answer x refined on its active set (OSQP-style polishing): the exact
    projection of r onto {a_kᵀu = b_k, k active}, the active rows those with a positive
    multiplier z and a small slack; kept if that system is consistent, u feasible and its KKT
    multipliers (nnls) ≥ 0, None otherwise."""
    scale = 1.0 + np.abs(b) + np.linalg.norm(a, axis=1) * (1.0 + np.linalg.norm(x))
    active = (z > 1e-8) & (a @ x - b <= 1e-6 * scale)
    if not active.any():
        return r.copy()
    aa, ba = a[active], b[active]
    u = r + np.linalg.lstsq(aa, ba - aa @ r, rcond=None)[0]
    if np.any(np.abs(aa @ u - ba) > 1e-12 * scale[active]) or np.any(a @ u < b - 1e-12 * scale):
        return None
    _, resid = nnls(aa.T, u - r)
    return u if resid <= 1e-10 * (1.0 + np.linalg.norm(u - r)) else None


def _numbers(lo: float, hi: float, grid: bool):
    """Floats in [lo, hi]: on a 0.001 grid (generic data, exact degeneracies kept: zeros,
    duplicate and parallel rows, three lines through a point) or any float (denormals, 1e-300
    next to 1: adversarial conditioning)."""
    if grid:
        return st.integers(round(lo * 1000), round(hi * 1000)).map(lambda k: k / 1000)
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@st.composite
def feasible_qps(draw, grid: bool = True):
    """m rows around a feasible point (some through it: degenerate vertices), a reference."""
    x = _numbers(-2.0, 2.0, grid)
    m = draw(st.integers(1, 12))
    a = np.array(draw(st.lists(st.tuples(x, x), min_size=m, max_size=m)))
    assume(np.all(np.linalg.norm(a, axis=1) > 1e-3))
    point = np.array(draw(st.tuples(x, x)))
    slack = np.array(draw(st.lists(_numbers(0.0, 1.0, grid), min_size=m, max_size=m)))
    r = np.array(draw(st.tuples(_numbers(-3, 3, grid), _numbers(-3, 3, grid))))
    return r, a, a @ point - slack


def _scales(r: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Each row's tolerance scale in the module's terms, ‖a_k‖ S + |b_k| with
    S = ‖u_ref‖ + max_k |b_k|/‖a_k‖ (safety.RTOL)."""
    na = np.linalg.norm(a, axis=1)
    big = np.linalg.norm(r) + np.max(np.abs(b) / na, initial=0.0)
    return na * big + np.abs(b)


def _assert_kkt(r, a, b, u, active_tol: float, tol: float) -> None:
    """The KKT conditions of min ½‖u − r‖² s.t. a u ≥ b, a certificate of optimality (the
    problem is convex): u − r = Σ λ_k a_k over the active rows with λ ≥ 0 (scipy's nnls)."""
    active = a @ u - b <= active_tol * _scales(r, a, b)
    if not active.any():
        assert np.linalg.norm(u - r) == 0.0
        return
    _, resid = nnls(a[active].T, u - r)
    assert resid <= tol * (1.0 + np.linalg.norm(r)), "not a KKT point"


def _check_feasible(case, grid: bool) -> None:
    """Our answer optimal by its KKT certificate and equal to clarabel's to 1e-9 on generic
    data; on adversarial data feasible to the widened tolerance (≤ 1e-8), a KKT point to 1e-6
    and no worse than clarabel's answer when that is feasible."""
    tol = 1e-9 if grid else 1e-6
    r, a, b = case
    status, ux, uy = _qp(r, a, b)
    u = np.array([ux, uy])
    scales = _scales(r, a, b)
    assert status in (UNCHANGED, MODIFIED)
    assert np.all(a @ u >= b - (1e-11 if grid else 2e-8) * scales), "infeasible answer"
    if np.all(a @ r >= b):
        assert (status, ux, uy) == (UNCHANGED, r[0], r[1])
    if np.any(a @ r < b - 1e-9 * scales):
        assert status == MODIFIED
    _assert_kkt(r, a, b, u, 1e-9 if grid else 2e-8, tol)
    result, x, z = _clarabel(r, a, b, 1e-12)
    if result != "Solved":
        result, x, z = _clarabel(r, a, b, 1e-10)
    if result not in (("Solved",) if grid else ("Solved", "AlmostSolved")):
        return  # clarabel did not converge (MaxIterations, NumericalError): nothing to compare
    cost = float(np.sum((u - r) ** 2))
    # Optimal: no worse than the interior-point solution (on adversarial data only when that
    # is feasible: a tiny infeasibility there can buy a large cost).
    if grid or np.all(a @ x >= b):
        assert cost <= float(np.sum((x - r) ** 2)) + tol * (1.0 + cost)
    if not grid:
        return
    exact = _polished(r, a, b, x, z)
    if exact is None:  # no clean active set: compare with the raw solution, to its accuracy
        assert np.linalg.norm(u - x) <= 1e-5 * (1.0 + np.linalg.norm(r))
        return
    assert np.linalg.norm(u - exact) <= tol * (1.0 + np.linalg.norm(r))
    assert cost == pytest.approx(float(np.sum((exact - r) ** 2)), rel=tol, abs=tol)


def _box(th: float, offset: float, v_max: float, w_max: float) -> tuple[np.ndarray, np.ndarray]:
    """|v| ≤ v_max, |ω| ≤ ω_max as rows on u, written from eq. (16) here (not the module's)."""
    c, s = math.cos(th), math.sin(th)
    a = np.array([[c, s], [-c, -s], [-s / offset, c / offset], [s / offset, -c / offset]])
    return a, np.array([-v_max, -v_max, -w_max, -w_max])


def _max_violation(u, a, b) -> float:
    return float(np.max((b - a @ u) / np.linalg.norm(a, axis=1)))


@st.composite
def infeasible_qps(draw, grid: bool = True):
    """A box of hard rows (the input box of a heading), an empty pair of opposite soft rows,
    more random soft rows; a reference."""
    x = _numbers(-2.0, 2.0, grid)
    th = draw(st.floats(-math.pi, math.pi))
    ha, hb = _box(
        th, draw(_numbers(0.05, 1.0, grid)), draw(_numbers(0.1, 2.0, grid)),
        draw(_numbers(0.1, 5.0, grid)),
    )  # fmt: skip
    n = np.array(draw(st.tuples(x, x)))
    assume(np.linalg.norm(n) > 1e-2)
    gap = draw(_numbers(0.01, 2.0, grid))
    c = draw(x)
    scale2 = draw(_numbers(0.2, 3.0, grid))
    # nᵀu ≥ (c + gap/2)‖n‖ and −s nᵀu ≥ −s (c − gap/2)‖n‖: empty, by a gap.
    pair_a = np.array([n, -scale2 * n])
    pair_b = np.array([c + 0.5 * gap, -scale2 * (c - 0.5 * gap)]) * np.linalg.norm(n)
    k = draw(st.integers(0, 8))
    extra_a = np.array(draw(st.lists(st.tuples(x, x), min_size=k, max_size=k))).reshape(-1, 2)
    assume(np.all(np.linalg.norm(extra_a, axis=1) > 1e-2))
    extra_b = np.array(draw(st.lists(x, min_size=k, max_size=k)))
    soft_a = np.vstack([pair_a, extra_a])
    soft_b = np.concatenate([pair_b, extra_b])
    perm = np.array(draw(st.permutations(range(len(soft_b)))))
    r = np.array(draw(st.tuples(_numbers(-3, 3, grid), _numbers(-3, 3, grid))))
    return r, ha, hb, soft_a[perm], soft_b[perm]


def _check_infeasible(case, grid: bool) -> None:
    """Reported infeasible, the input box kept, the largest violation the LP optimum: equal
    to HiGHS's to 1e-9 on generic data; on adversarial data no worse than HiGHS's by more than
    our widened tolerance and no better than it − 1e-6 (HiGHS is then the less accurate)."""
    r, ha, hb, sa, sb = case
    a = np.vstack([ha, sa])
    b = np.concatenate([hb, sb])
    status, ux, uy = _qp(r, a, b, n_hard=len(hb))
    u = np.array([ux, uy])
    assert status == INFEASIBLE
    hscale = _scales(r, a, b)[: len(hb)]
    assert np.all(ha @ u >= hb - (1e-11 if grid else 2e-8) * hscale), "the input box is hard"
    # The LP min t s.t. (b_k − a_kᵀu)/‖a_k‖ ≤ t (soft), a_hᵀu ≥ b_h (hard), by HiGHS.
    na = np.linalg.norm(sa, axis=1)
    a_ub = np.vstack([np.column_stack([-sa / na[:, None], -np.ones(len(sb))]),
                      np.column_stack([-ha, np.zeros(len(hb))])])  # fmt: skip
    b_ub = np.concatenate([-sb / na, -hb])
    lp = linprog(
        [0.0, 0.0, 1.0], A_ub=a_ub, b_ub=b_ub, bounds=[(None, None)] * 3, method="highs-ds",
        options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    )  # fmt: skip
    assert lp.status == 0
    t_lp = _max_violation(lp.x[:2], sa, sb)  # linprog's input, its violation recomputed
    assert t_lp > 0.0
    ours = _max_violation(u, sa, sb)
    if grid:
        assert ours == pytest.approx(t_lp, rel=1e-9, abs=1e-9)
    else:  # our tolerance, widened by κ, is RTOL κ S ≤ 1e-8 S
        big = np.linalg.norm(r) + np.max(np.abs(b) / np.linalg.norm(a, axis=1))
        assert t_lp - 1e-6 * (1.0 + t_lp) <= ours <= t_lp + 2e-8 * big


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(feasible_qps(grid=True))
def test_qp_matches_clarabel_on_feasible_problems(case) -> None:
    _check_feasible(case, grid=True)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(feasible_qps(grid=False))
def test_qp_is_robust_on_adversarial_feasible_problems(case) -> None:
    _check_feasible(case, grid=False)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(infeasible_qps(grid=True))
def test_infeasible_fallback_is_the_least_violation_lp_optimum(case) -> None:
    _check_infeasible(case, grid=True)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(infeasible_qps(grid=False))
def test_infeasible_fallback_is_robust_on_adversarial_problems(case) -> None:
    _check_infeasible(case, grid=False)


# ---------------------------------------------------------------------------
# Constraint rows
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("margin", "d_pair", "rho_circle", "rho_wall"),
    [
        ("none", 0.5, 0.6, 0.1),
        (0.05, 0.55, 0.65, 0.15),  # fixed: every safety distance grows by 0.05 m
    ],
)
def test_constraint_rows_by_hand(margin, d_pair, rho_circle, rho_wall) -> None:
    # Robot 0 at the origin; robot 1 at (1, 0); a circle of radius 0.5 at (0, 2); a wall
    # y = −1 from x = −1 to 1; obstacle margin 0.1, γ = 2, no input box.
    sr = _record(d=0.5, gamma=2.0, obstacle_margin=0.1, margin=margin, k=2.0)
    q = [[0.0, 0.0], [1.0, 0.0]]
    obs = _obstacles(circles=[(0.0, 2.0, 0.5)], walls=[((-1.0, -1.0), (1.0, -1.0))])
    a, b = _rows(0, q, np.array([0.01, 0.02]), [1], obs, 0.3, FREE, sr)
    expected_a = [[-1.0, 0.0], [0.0, -4.0], [0.0, 1.0]]
    expected_b = [
        -2.0 * (1.0 - d_pair**2) / 4.0,  # (q_i − q_j)ᵀu ≥ −γ h/4
        -2.0 * (4.0 - rho_circle**2),  # 2(q − o)ᵀu ≥ −γ (‖q − o‖² − ρ²)
        -2.0 * (1.0 - rho_wall),  # nᵀu ≥ −γ (dist − ρ_w)
    ]
    np.testing.assert_allclose(a, expected_a, atol=1e-15)
    np.testing.assert_allclose(b, expected_b, rtol=1e-14)


def test_covariance_rows_by_hand() -> None:
    # As above with margin = "covariance", k = 2, σ = (0.1, 0.15): m = 0.5 against ‖p̂‖ = 1,
    # sin α = 0.5; worst-case distance r_w = 0.5, c = −γ (r_w² − D²)/(4 r_w) = −0.09 < 0, so
    # c′ = c cos α, b = ‖p̂‖ c′; the rows n(±α) ‖p̂‖ = (−cos α, ∓ sin α). Obstacles: D + 2 σ_i.
    sr = _record(d=0.4, gamma=2.0, obstacle_margin=0.1, margin="covariance", k=2.0)
    q = [[0.0, 0.0], [1.0, 0.0]]
    obs = _obstacles(circles=[(0.0, 2.0, 0.5)], walls=[((-1.0, -1.0), (1.0, -1.0))])
    a, b = _rows(0, q, np.array([0.1, 0.15]), [1], obs, 0.3, FREE, sr)
    c3 = math.sqrt(3.0) / 2.0
    expected_a = [[-c3, -0.5], [-c3, 0.5], [0.0, -4.0], [0.0, 1.0]]
    expected_b = [-0.09 * c3, -0.09 * c3, -2.0 * (4.0 - 0.8**2), -2.0 * (1.0 - 0.3)]
    np.testing.assert_allclose(a, expected_a, atol=1e-15)
    np.testing.assert_allclose(b, expected_b, rtol=1e-14)
    # Closer: robot 1 at (0.6, 0), D = 0.5, m = 0.2: sin α = 1/3, r_w = 0.4 < D, c =
    # −2 (0.16 − 0.25)/1.6 = 0.1125 ≥ 0 kept whole, b = 0.6 c = 0.0675.
    ax, ay, a2x, a2y, b1, two = robust_pair_rows(0.0, 0.0, 0.6, 0.0, 0.5, 0.2, 2.0)
    co = math.sqrt(8.0) / 3.0
    assert two
    np.testing.assert_allclose([ax, ay, a2x, a2y], [-0.6 * co, -0.2, -0.6 * co, 0.2], atol=1e-15)
    assert b1 == pytest.approx(0.0675, rel=1e-14)
    # Closer than the margin: the disc shrunk to sin α_max ‖p̂‖ (α = 60°), r_w = (1 − sin 60°) r.
    ax, ay, a2x, a2y, b1, two = robust_pair_rows(0.0, 0.0, 0.0, 0.2, 0.4, 0.5, 1.0)
    rw = (1.0 - ROBUST_SIN_MAX) * 0.2
    s3 = 0.1 * math.sqrt(3.0)
    np.testing.assert_allclose([ax, ay, a2x, a2y], [s3, -0.1, -s3, -0.1], atol=1e-15)
    assert b1 == pytest.approx(-0.2 * 0.25 * (rw * rw - 0.16) / rw, rel=1e-14)
    # m = 0 (σ = 0) and p̂ = 0: the nominal row once, as "none" writes it, bit for bit.
    for qj in ([1.0, 0.3], [0.0, 0.0]):
        rows = _rows(0, [[0.0, 0.0], qj], np.zeros(2), [1], NO_OBSTACLES, 0.0, FREE, sr)
        bare = _rows(0, [[0.0, 0.0], qj], NO_SIGMA, [1], NO_OBSTACLES, 0.0, FREE, _record(0.4, 2.0))
        np.testing.assert_array_equal(rows[0], bare[0])
        np.testing.assert_array_equal(rows[1], bare[1])


@settings(max_examples=300, deadline=None)
@given(
    r=st.floats(0.05, 3.0), phi=st.floats(-math.pi, math.pi), margin=st.floats(0.0, 1.0),
    d=st.floats(0.05, 1.0), gamma=st.floats(0.1, 5.0), ux=st.floats(-2.0, 2.0),
    uy=st.floats(-2.0, 2.0), er=st.floats(0.0, 1.0), ephi=st.floats(-math.pi, math.pi),
)  # fmt: skip
def test_robust_rows_imply_the_share_for_every_position_in_the_disc(
    r, phi, margin, d, gamma, ux, uy, er, ephi
) -> None:
    """Any u satisfying both robust rows satisfies robot i's nominal share pᵀu ≥ −γ (‖p‖² −
    D²)/4 at every true relative position p within m_e = min(m, sin α_max ‖p̂‖) of p̂."""
    px, py = r * math.cos(phi), r * math.sin(phi)
    ax, ay, a2x, a2y, b, two = robust_pair_rows(px, py, 0.0, 0.0, d, margin, gamma)
    u = np.array([ux, uy])
    assume(ax * ux + ay * uy >= b and (not two or a2x * ux + a2y * uy >= b))
    me = min(margin, ROBUST_SIN_MAX * r)
    p = np.array([px, py]) + er * me * np.array([math.cos(ephi), math.sin(ephi)])
    lhs = float(p @ u)
    rhs = -0.25 * gamma * (float(p @ p) - d * d)
    assert lhs >= rhs - 1e-12 * (1.0 + abs(rhs) + np.linalg.norm(p) * np.linalg.norm(u))


@st.composite
def robust_filter_cases(draw):
    """Robot 0 at the origin among 1–6 neighbours (believed positions, σ), margin =
    "covariance" with a random k and cap, the input box of a random heading; a reference."""
    x = _numbers(-1.0, 1.0, True)
    n = draw(st.integers(1, 6))
    q = np.array([[0.0, 0.0]] + draw(st.lists(st.tuples(x, x), min_size=n, max_size=n)))
    sigma = np.array(draw(st.lists(_numbers(0.0, 0.2, True), min_size=n + 1, max_size=n + 1)))
    sr = _record(
        d=draw(_numbers(0.1, 0.5, True)), gamma=draw(_numbers(0.2, 3.0, True)),
        margin="covariance", k=draw(_numbers(0.5, 3.0, True)),
        margin_max=draw(st.sampled_from([math.inf, 0.1, 0.3])),
    )  # fmt: skip
    ur = UnicycleRecord(0.05, draw(_numbers(0.5, 5.0, True)), draw(_numbers(0.1, 1.0, True)), False)
    th = draw(st.floats(-math.pi, math.pi))
    r = np.array(draw(st.tuples(_numbers(-1.0, 1.0, True), _numbers(-1.0, 1.0, True))))
    return q, sigma, sr, ur, th, r


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(robust_filter_cases())
def test_qp_with_robust_rows_matches_the_reference_solvers(case) -> None:
    """The QP on the rows the filter builds with margin = "covariance" (robust pair rows, two
    per neighbour, the input box): equal to clarabel's optimum to 1e-9 when feasible (KKT
    certified), the least-violation LP optimum (HiGHS) with the box kept when infeasible."""
    q, sigma, sr, ur, th, r = case
    n = q.shape[0]
    a, b = _rows(0, q, sigma, list(range(1, n)), NO_OBSTACLES, th, ur, sr)
    assume(len(b) > 4)
    assume(np.all(np.linalg.norm(a, axis=1) > 1e-3))  # no coincident beliefs (zero rows)
    lp = linprog(
        [0.0, 0.0], A_ub=-a, b_ub=-b + 1e-9, bounds=[(None, None)] * 2, method="highs-ds"
    )  # fmt: skip
    strict = linprog(
        [0.0, 0.0], A_ub=-a, b_ub=-b - 1e-6, bounds=[(None, None)] * 2, method="highs-ds"
    )  # fmt: skip
    if strict.status == 0:  # clearly feasible
        _check_feasible((r, a, b), grid=True)
    elif lp.status == 2:  # clearly infeasible
        _check_infeasible((r, a[:4], b[:4], a[4:], b[4:]), grid=True)
    else:
        assume(False)  # feasible only to within 1e-6: no clean verdict to compare with


def test_the_robot_itself_is_skipped_and_the_capacity_bound_holds() -> None:
    q = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    obs = _obstacles(circles=[(3.0, 3.0, 0.1)] * 2, walls=[((5.0, 0.0), (5.0, 1.0))] * 3)
    ur = UnicycleRecord(0.01, math.pi, 0.3, False)
    a, b = _rows(0, q, NO_SIGMA, [0, 1, 2], obs, 0.0, FREE, _record())
    assert len(b) == 2 + 2 + 3  # two neighbours (not itself), every obstacle (nothing pruned)
    a, b = _rows(0, q, NO_SIGMA, [0, 1, 2], obs, 0.0, _unbounded_speed(ur), _record())
    assert len(b) == 2 + 2 + 2 + 3  # the ω rows too
    assert constraint_capacity(3, 2, 3) == 2 * 3 + 2 + 3 + 4  # two robust rows per pair


def test_neighbours_beyond_the_radius_are_not_constraints() -> None:
    q = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.7]])
    sr = _record()._replace(radius=0.6)
    a, b = _rows(0, q, NO_SIGMA, [1, 2], NO_OBSTACLES, 0.0, FREE, sr)
    np.testing.assert_array_equal(a, [[-0.5, 0.0]])  # robot 2, 0.7 m away, left out


def _unbounded_speed(ur: UnicycleRecord) -> UnicycleRecord:
    return ur._replace(speed_max=math.inf)


def test_rows_that_cannot_be_active_in_the_input_box_are_pruned() -> None:
    ur = UnicycleRecord(offset=0.01, omega_max=math.pi, speed_max=0.3, rk4=False)
    # u_max = √(0.09 + (0.01 π)²) ≈ 0.3016. Wall 0.2 m away: b = −γ h = −0.2 > −u_max: kept;
    # 0.4 m away: pruned. A neighbour 1 m away: b/‖a‖ = −(1 − 0.25)/4 = −0.1875: kept; 2 m:
    # −(4 − 0.25)/8 = −0.47: pruned. With v_max = inf nothing is pruned.
    near = _obstacles(walls=[((0.2, -1.0), (0.2, 1.0))])
    far = _obstacles(walls=[((0.4, -1.0), (0.4, 1.0))])
    q1, q2 = [[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.0], [2.0, 0.0]]
    sr = _record(d=0.5)
    assert input_box_count(ur) == 4
    assert len(_rows(0, q1, NO_SIGMA, [1], near, 0.0, ur, sr)[1]) == 4 + 2
    assert len(_rows(0, q2, NO_SIGMA, [1], far, 0.0, ur, sr)[1]) == 4
    assert len(_rows(0, q2, NO_SIGMA, [1], far, 0.0, _unbounded_speed(ur), sr)[1]) == 2 + 2


@settings(max_examples=200, deadline=None)
@given(
    th=st.floats(-2 * math.pi, 2 * math.pi),
    offset=st.floats(0.005, 0.5),
    v_max=st.floats(0.05, 2.0),
    w_max=st.floats(0.1, 6.0),
    ux=st.floats(-3.0, 3.0),
    uy=st.floats(-3.0, 3.0),
)
def test_input_box_reproduces_offset_inputs_saturation(th, offset, v_max, w_max, ux, uy) -> None:
    ur = UnicycleRecord(offset=offset, omega_max=w_max, speed_max=v_max, rk4=False)
    a, b = _rows(0, [[0.0, 0.0]], NO_SIGMA, [], NO_OBSTACLES, th, ur, _record())
    assert len(b) == 4
    raw = offset_inputs(th, ux, uy, _unbounded_speed(ur)._replace(omega_max=math.inf))
    sat = offset_inputs(th, ux, uy, ur)
    slack = a @ np.array([ux, uy]) - b
    if np.all(slack >= 1e-9):  # inside the box: not saturated
        assert sat == raw
        assert abs(sat[0]) <= v_max and abs(sat[1]) <= w_max
    if np.any(slack <= -1e-9):  # outside: saturated
        assert sat != raw
    # The filtered command (box only) is realised exactly: Λ(θ) [v, ω] = u.
    status, fx, fy = _qp((ux, uy), a, b, n_hard=4)
    assert status in (UNCHANGED, MODIFIED)
    v, w = offset_inputs(th, fx, fy, ur)
    assert abs(v) <= v_max and abs(w) <= w_max
    back = offset_velocity(th, v, w, offset)
    assert back == pytest.approx((fx, fy), abs=1e-12 * (1 + abs(fx) + abs(fy)))
    # The box is a rectangle along (e_θ, e_⊥): the projection onto it clamps v and l ω
    # separately, i.e. it gives the very inputs offset_inputs' saturation gives u_ref.
    assert (v, w) == pytest.approx(sat, abs=1e-12 * (1 + abs(sat[0]) + abs(sat[1])))


def test_position_std() -> None:
    assert position_std(4.0, 0.0, 1.0) == 2.0
    assert position_std(2.0, 1.0, 2.0) == pytest.approx(math.sqrt(3.0), rel=1e-15)
    assert position_std(0.0, 0.0, 0.0) == 0.0


# ---------------------------------------------------------------------------
# Closed loops, single integrators and a unicycle (Euler, dt = 0.01)
# ---------------------------------------------------------------------------

DT = 0.01


def _buffers(size: int):
    return np.empty((size, 2)), np.empty(size), np.empty(size)


def _run_points(q0, goals, sr, sigma=NO_SIGMA, obs=NO_OBSTACLES, steps=2000, speed=0.5):
    """Points q̇ = u driven to their goals (u_ref of norm ≤ speed), each filtered against all
    the others and the obstacles. Returns the (steps + 1, N, 2) trajectory and statuses."""
    q = np.array(q0, float)
    n = q.shape[0]
    nbr = np.arange(n, dtype=np.int64)
    bufs = _buffers(constraint_capacity(n, obs.circle_radii.shape[0], obs.wall_starts.shape[0]))
    traj = [q.copy()]
    statuses = set()
    u = np.empty((n, 2))
    for _ in range(steps):
        for i in range(n):
            ref = np.asarray(goals[i]) - q[i]
            norm = np.linalg.norm(ref)
            ref = ref * min(1.0, speed / norm) if norm > 0 else ref
            status, u[i, 0], u[i, 1] = safety_filter_row(
                i, ref[0], ref[1], q, sigma, nbr, 0, n, obs, 0.0, FREE, sr, *bufs
            )
            statuses.add(status)
        q = q + DT * u
        traj.append(q.copy())
    return np.array(traj), statuses


@pytest.mark.parametrize(
    ("margin", "sigma", "margin_max", "stop"),
    [
        ("none", NO_SIGMA, math.inf, 0.4),
        ("covariance", np.array([0.02, 0.03]), math.inf, 0.4 + 2.0 * 0.05),
        ("covariance", np.array([0.02, 0.03]), 0.06, 0.4 + 0.06),  # k (σ_i + σ_j) capped
    ],
)
def test_head_on_pair_stops_short_at_the_distance(margin, sigma, margin_max, stop) -> None:
    sr = _record(d=0.4, gamma=1.0, margin=margin, k=2.0, margin_max=margin_max)
    # Head on: each goal is the other's start, 2 m apart, at 0.3 m/s (unfiltered at first:
    # b/‖a‖ = −γ (4 − D²)/8 < −0.3).
    traj, statuses = _run_points(
        [[-1.0, 0.0], [1.0, 0.0]], [[1.0, 0.0], [-1.0, 0.0]], sr, sigma, speed=0.3
    )
    dist = np.linalg.norm(traj[:, 0] - traj[:, 1], axis=1)
    assert statuses == {UNCHANGED, MODIFIED}
    assert dist.min() >= stop * (1.0 - 1e-12)  # convex barrier, Euler: exact
    assert dist[-1] == pytest.approx(stop, abs=1e-3)  # stopped short, at the distance
    assert np.all(traj[:, 0, 0] < traj[:, 1, 0])  # never passed through each other
    assert np.linalg.norm(traj[-1] - traj[-2]) < 1e-4 * DT  # at rest


def test_wall_stops_a_point_at_the_margin() -> None:
    obs = _obstacles(walls=[((1.0, -1.0), (1.0, 1.0))])
    sr = _record(gamma=2.0, obstacle_margin=0.1)
    traj, statuses = _run_points([[0.0, 0.0]], [[3.0, 0.3]], sr, obs=obs)
    assert MODIFIED in statuses
    assert traj[:, 0, 0].max() <= 0.9 + 1e-12
    assert traj[-1, 0, 0] == pytest.approx(0.9, abs=1e-4)
    # Along the wall it still moves towards the goal's y.
    assert np.all(np.diff(traj[:, 0, 1]) >= 0.0)
    assert 0.29 < traj[-1, 0, 1] <= 0.3


@pytest.mark.parametrize(
    ("margin", "sigma", "stop"), [("none", NO_SIGMA, 0.4), ("covariance", np.array([0.05]), 0.5)]
)
def test_circle_stops_a_point_at_its_margin(margin, sigma, stop) -> None:
    obs = _obstacles(circles=[(1.0, 0.0, 0.3)])
    sr = _record(gamma=2.0, obstacle_margin=0.1, margin=margin, k=2.0)
    traj, _ = _run_points([[0.0, 0.0]], [[2.0, 0.0]], sr, sigma, obs=obs)
    clearance = np.linalg.norm(traj[:, 0] - [1.0, 0.0], axis=1)
    assert clearance.min() >= stop * (1.0 - 1e-12)
    assert clearance[-1] == pytest.approx(stop, abs=1e-4)


def test_unsafe_start_is_recovered() -> None:
    # Start 0.2 m apart with D = 0.4, both at rest: b > 0, the filter pushes them apart (no
    # input box: feasible), the distance rises to D.
    sr = _record(d=0.4, gamma=2.0)
    traj, statuses = _run_points([[-0.1, 0.0], [0.1, 0.0]], [[-0.1, 0.0], [0.1, 0.0]], sr)
    dist = np.linalg.norm(traj[:, 0] - traj[:, 1], axis=1)
    assert MODIFIED in statuses
    assert np.all(np.diff(dist) >= -1e-15)
    assert dist[-1] == pytest.approx(0.4, abs=1e-4)


def test_squeezed_robot_reports_infeasible_and_stays_in_its_box() -> None:
    # Robot 0 between two others 0.3 m away each, D = 0.4, speed limited: no input keeps
    # both barriers; the fallback splits the violation (stays put, by symmetry).
    ur = UnicycleRecord(offset=0.01, omega_max=math.pi, speed_max=0.3, rk4=False)
    q = np.array([[0.0, 0.0], [0.3, 0.0], [-0.3, 0.0]])
    nbr = np.array([1, 2], np.int64)
    status, ux, uy = safety_filter_row(
        0, 0.2, 0.0, q, NO_SIGMA, nbr, 0, 2, NO_OBSTACLES, 0.0, ur, _record(d=0.4),
        *_buffers(constraint_capacity(2, 0, 0)),
    )  # fmt: skip
    assert status == INFEASIBLE
    assert (ux, uy) == pytest.approx((0.0, 0.0), abs=1e-15)


def test_disabled_filter_returns_the_reference() -> None:
    sr = _record()._replace(enabled=False)
    q = np.array([[0.0, 0.0], [0.01, 0.0]])
    out = safety_filter_row(
        0, 0.3, 0.1, q, NO_SIGMA, np.array([1], np.int64), 0, 1, NO_OBSTACLES, 0.0, FREE, sr,
        *_buffers(5),
    )  # fmt: skip
    assert out == (UNCHANGED, 0.3, 0.1)


def test_unicycle_driven_at_a_wall_keeps_its_offset_point_clear() -> None:
    # A unicycle heading 30° off the wall's normal, u_ref straight at the wall: filtered with
    # the input box at its steering heading, inputs by eq. (16), pose by eq. (13).
    ur = UnicycleRecord(offset=0.05, omega_max=2.0, speed_max=0.4, rk4=False)
    obs = _obstacles(walls=[((1.0, -5.0), (1.0, 5.0))])
    sr = _record(gamma=1.0, obstacle_margin=0.15)
    pose = np.array([[0.0, 0.0, math.radians(30.0)]])
    inputs = np.zeros((1, 2))
    bufs = _buffers(constraint_capacity(0, 0, 1))
    nbr = np.empty(0, np.int64)
    xs = []
    for _ in range(3000):
        q = np.array([offset_point(*pose[0], ur.offset)])
        xs.append(q[0, 0])
        status, ux, uy = safety_filter_row(
            0, 0.4, 0.0, q, NO_SIGMA, nbr, 0, 0, obs, pose[0, 2], ur, sr, *bufs
        )
        assert status in (UNCHANGED, MODIFIED, BOX_ONLY)  # turning: ω saturates at times
        inputs[0] = offset_inputs(pose[0, 2], ux, uy, ur)
        integrate_row(pose, inputs, 0, DT, False)
    # The arc of a held input departs from q + Δt u by O(Δt²): a small tolerance.
    assert max(xs) <= 0.85 + 1e-5
    assert xs[-1] == pytest.approx(0.85, abs=1e-3)


# ---------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------


def test_params_and_record() -> None:
    p = SafetyParams()
    assert (p.enabled, p.min_distance, p.margin, p.gamma, p.confidence) == (
        False, None, "none", 1.0, 2.0,
    )  # fmt: skip
    assert p.resolve_min_distance(0.41) == pytest.approx(0.205)
    assert SafetyParams(min_distance=0.3).resolve_min_distance(0.41) == 0.3
    rec = SafetyParams(enabled=True, margin="covariance", confidence=3.0).record(0.2)
    assert rec == SafetyRecord(True, 0.2, 0.0, 1.0, MARGIN_COVARIANCE, 0.0, 3.0, math.inf, math.inf)
    assert SafetyParams(margin="covariance", margin_max=0.05).record(0.2).margin_max == 0.05
    assert SafetyParams().record(0.2, radius=0.6).radius == 0.6
    assert SafetyParams(margin=0.07).record(0.2).margin_mode == MARGIN_FIXED
    assert SafetyParams(margin=0.07).record(0.2).margin_m == 0.07
    assert SafetyParams().record(0.2).margin_mode == MARGIN_NONE
    with pytest.raises(ValueError, match="min_distance"):
        SafetyParams().record(0.0)


def test_params_validate_as_a_toml_section() -> None:
    adapter = TypeAdapter(SafetyParams)
    ok = adapter.validate_python({"margin": "covariance", "min_distance": 0.3})
    assert (ok.margin, ok.min_distance) == ("covariance", 0.3)
    assert adapter.validate_python({"margin": 0.1}).margin == 0.1
    for bad in ({"margin": "big"}, {"margin": -0.1}, {"gamma": 0.0}, {"min_distance": 0.0},
                {"obstacle_margin": -1.0}, {"confidence": 0.0}):  # fmt: skip
        with pytest.raises(ValidationError):
            adapter.validate_python(bad)
