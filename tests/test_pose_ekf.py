"""The pose EKF (pose_ekf.py, state [x, y, θ, b, k, β]): the compiled kernels against a textbook
EKF written here with 6×6 NumPy matrices (prediction with F = I + Δt ∂f/∂s and G = ∂f/∂u, the
range update in Joseph form), the Mahalanobis gate, the Huber inflation of R, the covariance
staying symmetric positive semi-definite, convergence from noise-free ranges (with and without
the common bias), the turn-rate scale and bias learnt from ranges, and the GPS fix."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from avtflock.estimation.pose_ekf import (
    MIN_ANCHOR_DISTANCE,
    STATE,
    PoseEKFParams,
    pose_ekf_fix,
    pose_ekf_predict,
    pose_ekf_start,
    pose_ekf_update,
)

# --- the textbook EKF, written independently of the kernels ---------------------------------


def _f(s: np.ndarray, v: float, w: float, offset: float) -> np.ndarray:
    """ṡ = f(s, u) of the offset point, heading, bias, turn-rate scale k and bias β (module
    docstring): the true turn rate is k ω_m + β."""
    th, we = s[2], s[4] * w + s[5]
    return np.array(
        [
            v * math.cos(th) - offset * we * math.sin(th),
            v * math.sin(th) + offset * we * math.cos(th),
            we,
            0.0,
            0.0,
            0.0,
        ]
    )


def _df_ds(s: np.ndarray, v: float, w: float, offset: float) -> np.ndarray:
    th, we = s[2], s[4] * w + s[5]
    jac = np.zeros((6, 6))
    jac[0, 2] = -v * math.sin(th) - offset * we * math.cos(th)
    jac[1, 2] = v * math.cos(th) - offset * we * math.sin(th)
    dwe = np.array([-offset * math.sin(th), offset * math.cos(th), 1.0])  # ∂(q̇, θ̇)/∂ω
    jac[:3, 4] = dwe * w
    jac[:3, 5] = dwe
    return jac


def _df_du(s: np.ndarray, offset: float) -> np.ndarray:
    th, k = s[2], s[4]
    return np.array(
        [
            [math.cos(th), -offset * k * math.sin(th)],
            [math.sin(th), offset * k * math.cos(th)],
            [0.0, k],
            [0.0, 0.0],
            [0.0, 0.0],
            [0.0, 0.0],
        ]
    )


def _textbook_predict(s, p, v, w, dt, offset, pr):
    """Euler step of the mean, P ← F P Fᵀ + Δt² G Σ_u Gᵀ + Δt Q with explicit matrices."""
    f_mat = np.eye(6) + dt * _df_ds(s, v, w, offset)
    g = _df_du(s, offset)
    sigma_u = np.diag([pr.odometry_v_std**2, pr.odometry_omega_std**2])
    q = np.diag(
        [pr.position_noise, pr.position_noise, pr.heading_noise, pr.bias_noise,
         pr.omega_scale_noise if pr.omega_scale_std > 0 else 0.0,
         pr.omega_bias_noise if pr.omega_bias_std > 0 else 0.0]
    )  # fmt: skip
    s_new = s + dt * _f(s, v, w, offset)
    p_new = f_mat @ p @ f_mat.T + dt**2 * g @ sigma_u @ g.T + dt * q
    return s_new, p_new


def _innovation(s, p, anchor, z, use_bias):
    """h, H (1×6), ν and S without R: the range model h = ‖q − a‖ + b."""
    diff = s[:2] - np.asarray(anchor, dtype=float)
    d = float(np.linalg.norm(diff))
    jac = np.zeros((1, 6))
    jac[0, :2] = diff / d
    jac[0, 3] = 1.0 if use_bias else 0.0
    h = d + (s[3] if use_bias else 0.0)
    return h, jac, z - h, float((jac @ p @ jac.T)[0, 0])


def _textbook_update(s, p, anchor, z, r, use_bias=True):
    """One EKF range update with matrices (Thrun et al. 2005, Table 3.3) in Joseph form."""
    _, jac, nu, hph = _innovation(s, p, anchor, z, use_bias)
    s_mat = jac @ p @ jac.T + r
    k = p @ jac.T @ np.linalg.inv(s_mat)
    a = np.eye(6) - k @ jac
    p_new = a @ p @ a.T + k @ (r * np.eye(1)) @ k.T
    return s + (k * nu).ravel(), p_new


# --- helpers ---------------------------------------------------------------------------------


def _record(**kw):
    """The kernels' record; with a bias state unless told otherwise (the tests' textbook
    filter has one; the estimator's default is off)."""
    return PoseEKFParams(**{"bias_std": 0.2, **kw}).record()


def _rows(s: np.ndarray, p: np.ndarray, n: int = 3, i: int = 1):
    """state (n, 6), cov (n, 36) with robot i = (s, P) and the other rows filled with junk."""
    state = np.full((n, 6), 7.0)
    cov = np.full((n, 36), -3.0)
    state[i] = s
    cov[i] = p.ravel()
    return state, cov


def _mat(row: np.ndarray) -> np.ndarray:
    return row.reshape(6, 6).copy()


def _assert_close(got: np.ndarray, want: np.ndarray, rtol: float = 1e-12) -> None:
    """Entry-wise to rtol, with an absolute floor of rtol·max|want| (cancelling entries)."""
    np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol * (1.0 + np.abs(want).max()))


def _assert_sym_psd(p: np.ndarray, tol: float = 1e-12) -> None:
    scale = max(1.0, float(np.abs(p).max()))
    np.testing.assert_allclose(p, p.T, rtol=0, atol=tol * scale)
    assert np.linalg.eigvalsh(0.5 * (p + p.T)).min() >= -tol * scale


@st.composite
def _spd(draw: st.DrawFn, lo: float = 1e-4, hi: float = 1.0) -> np.ndarray:
    """A 6×6 SPD matrix: eigenvalues in [lo, hi], a random orthogonal basis."""
    eig = np.array([draw(st.floats(lo, hi)) for _ in range(6)])
    seed = draw(st.integers(0, 2**32 - 1))
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((6, 6)))
    m = q @ np.diag(eig) @ q.T
    return 0.5 * (m + m.T)


_coord = st.floats(-10.0, 10.0)
_state = st.tuples(
    _coord,
    _coord,
    st.floats(-math.pi, math.pi),
    st.floats(-0.5, 0.5),
    st.floats(-2.0, 2.0),
    st.floats(-0.3, 0.3),
).map(np.array)
_anchor = st.tuples(_coord, _coord).map(np.array)


def test_textbook_jacobians_are_the_derivatives_of_f():
    """The oracle's own ∂f/∂s and ∂f/∂u against central differences of f."""
    s, v, w, off, eps = np.array([0.3, -1.2, 2.1, 0.05, 0.8, 0.1]), 0.7, -0.4, 0.15, 1e-6
    num_s = np.column_stack(
        [(_f(s + eps * e, v, w, off) - _f(s - eps * e, v, w, off)) / (2 * eps) for e in np.eye(6)]
    )
    np.testing.assert_allclose(_df_ds(s, v, w, off), num_s, atol=1e-9)
    num_u = np.column_stack(
        [
            (_f(s, v + eps, w, off) - _f(s, v - eps, w, off)) / (2 * eps),
            (_f(s, v, w + eps, off) - _f(s, v, w - eps, off)) / (2 * eps),
        ]
    )
    np.testing.assert_allclose(_df_du(s, off), num_u, atol=1e-9)


# --- start -----------------------------------------------------------------------------------


def test_start_sets_the_prior_and_unknown_heading_is_zero():
    pr = _record(
        initial_std=0.1, initial_heading_std=2.0, bias_std=0.3, omega_scale_std=0.5,
        omega_bias_std=0.1,
    )  # fmt: skip
    state, cov = np.full((2, 6), 5.0), np.full((2, 36), 5.0)
    pose_ekf_start(state, cov, 1, 1.5, -2.0, math.nan, pr)
    np.testing.assert_array_equal(state[1], [1.5, -2.0, 0.0, 0.0, 1.0, 0.0])
    np.testing.assert_allclose(
        _mat(cov[1]), np.diag([0.01, 0.01, 4.0, 0.09, 0.25, 0.01]), rtol=1e-15
    )
    np.testing.assert_array_equal(state[0], 5.0)
    np.testing.assert_array_equal(cov[0], 5.0)
    pose_ekf_start(state, cov, 0, 0.0, 0.0, 0.7, pr)
    assert state[0, 2] == 0.7


# --- predict ---------------------------------------------------------------------------------


def test_predict_hand_computed():
    """θ = 0, v = 1, ω = 0.5, l = 0.2, Δt = 0.1, P = diag(0, 0, 0.04, 0), σ_v = 0.1, σ_ω = 1,
    no process noise: mean → (0.1, 0.01, 0.05, 0); F = I + Δt·[·, ·, (−0.1, 1), ·], so
    F P Fᵀ adds 0.04·(−0.01, 0.1, 1)(−0.01, 0.1, 1)ᵀ on x, y, θ; the odometry noise adds
    Δt²·[[σ_v², 0, 0], [0, l²σ_ω², lσ_ω²], [0, lσ_ω², σ_ω²]]."""
    pr = _record(
        position_noise=1e-300, heading_noise=0.0, bias_noise=0.0, odometry_v_std=0.1,
        odometry_omega_std=1.0,
    )  # fmt: skip
    state = np.array([[0.0, 0.0, 0.0, 0.0, 1.0, 0.0]])
    cov = np.diag([0.0, 0.0, 0.04, 0.0, 0.0, 0.0]).reshape(1, 36)
    pose_ekf_predict(state, cov, 0, 1.0, 0.5, 0.1, 0.2, pr)
    np.testing.assert_allclose(state[0], [0.1, 0.01, 0.05, 0.0, 1.0, 0.0], atol=1e-16)
    col = np.array([-0.01, 0.1, 1.0])
    want = np.zeros((6, 6))
    want[:3, :3] = 0.04 * np.outer(col, col)
    want[:3, :3] += 0.01 * np.array([[0.01, 0, 0], [0, 0.04, 0.2], [0, 0.2, 1.0]])
    np.testing.assert_allclose(_mat(cov[0]), want, rtol=1e-13, atol=1e-18)


@settings(max_examples=150, deadline=None)
@given(
    s=_state,
    p=_spd(),
    v=st.floats(-2.0, 2.0),
    w=st.floats(-3.0, 3.0),
    dt=st.floats(1e-3, 0.5),
    offset=st.floats(-0.5, 0.5),
    v_std=st.floats(0.0, 0.3),
    w_std=st.floats(0.0, 1.0),
    q_p=st.floats(1e-6, 0.1),
    q_th=st.floats(0.0, 1.0),
    q_b=st.floats(0.0, 1e-2),
)
def test_predict_equals_textbook(s, p, v, w, dt, offset, v_std, w_std, q_p, q_th, q_b):
    """pose_ekf_predict (row 1 of 3, in place) == the textbook prediction with F, G, Σ_u, Q
    as explicit matrices; the other rows are untouched; P stays symmetric PSD."""
    pr = _record(
        position_noise=q_p, heading_noise=q_th, bias_noise=q_b, odometry_v_std=v_std,
        odometry_omega_std=w_std,
    )  # fmt: skip
    state, cov = _rows(s, p)
    before_s, before_c = state.copy(), cov.copy()
    pose_ekf_predict(state, cov, 1, v, w, dt, offset, pr)
    want_s, want_p = _textbook_predict(s, p, v, w, dt, offset, pr)
    _assert_close(state[1], want_s)
    _assert_close(_mat(cov[1]), want_p)
    for j in (0, 2):
        np.testing.assert_array_equal(state[j], before_s[j])
        np.testing.assert_array_equal(cov[j], before_c[j])
    _assert_sym_psd(_mat(cov[1]))


def test_predict_with_offset_couples_position_and_heading():
    """With l ≠ 0 and σ_ω > 0 the odometry noise correlates position and heading even from
    P = 0 at rest (a turn on the spot moves the offset point): P_xθ = −Δt² l sin θ σ_ω²."""
    pr = _record(odometry_v_std=0.0, odometry_omega_std=0.5, position_noise=1e-6)
    th, dt, off = 0.8, 0.1, 0.3
    state, cov = np.array([[0.0, 0.0, th, 0.0, 1.0, 0.0]]), np.zeros((1, 36))
    pose_ekf_predict(state, cov, 0, 0.0, 0.0, dt, off, pr)
    p = _mat(cov[0])
    assert p[0, 2] == pytest.approx(-(dt**2) * off * math.sin(th) * 0.25, rel=1e-12)
    assert p[1, 2] == pytest.approx(dt**2 * off * math.cos(th) * 0.25, rel=1e-12)
    assert abs(p[0, 2]) > 1e-5


# --- update ----------------------------------------------------------------------------------


def test_update_hand_computed():
    """At (0, 0), b = 0, P = diag(0.01, 0.01, 1, 0.04); anchor (1, 0), z = 0.9, R = 0.01.

    H = (−1, 0, 0, 1, 0, 0), S = 0.01 + 0.04 + 0.01 = 0.06, ν = −0.1, K = (−1/6, 0, 0, 2/3, 0, 0):
    x → 1/60, b → −1/15; P⁺ = P − K S Kᵀ: P_xx = 0.01 − 1/600, P_bb = 0.04 − 0.08/3,
    P_xb = +1/150, θ and y untouched."""
    pr = _record(bias_std=0.2, measurement_variance=0.01, gate=0.0, huber=0.0)
    state = np.array([[0.0, 0.0, 0.0, 0.0, 1.0, 0.0]])
    cov = np.diag([0.01, 0.01, 1.0, 0.04, 0.0, 0.0]).reshape(1, 36)
    assert pose_ekf_update(state, cov, 0, 1.0, 0.0, 0.9, pr)
    np.testing.assert_allclose(state[0], [1 / 60, 0.0, 0.0, -1 / 15, 1.0, 0.0], atol=1e-15)
    want = np.diag([0.01 - 1 / 600, 0.01, 1.0, 0.04 - 0.08 / 3, 0.0, 0.0])
    want[0, 3] = want[3, 0] = 1 / 150
    np.testing.assert_allclose(_mat(cov[0]), want, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(
    s=_state,
    p=_spd(),
    anchor=_anchor,
    noise=st.floats(-1.0, 1.0),
    r=st.floats(1e-4, 1.0),
)
def test_update_equals_textbook(s, p, anchor, noise, r):
    """gate = huber = 0: pose_ekf_update == the textbook EKF update (h = ‖q − a‖ + b,
    H = [(q − a)/‖q − a‖, 0, 1, 0, 0], Joseph form); the other rows are untouched; the trace does
    not increase and P stays symmetric PSD."""
    assume(np.linalg.norm(s[:2] - anchor) > 1e-3)
    pr = _record(bias_std=0.2, measurement_variance=r, gate=0.0, huber=0.0)
    z = float(np.linalg.norm(s[:2] - anchor) + s[3] + noise)
    state, cov = _rows(s, p)
    before_s, before_c = state.copy(), cov.copy()
    assert pose_ekf_update(state, cov, 1, float(anchor[0]), float(anchor[1]), z, pr)
    want_s, want_p = _textbook_update(s, p, anchor, z, r)
    _assert_close(state[1], want_s, rtol=1e-10)
    _assert_close(_mat(cov[1]), want_p, rtol=1e-10)
    for j in (0, 2):
        np.testing.assert_array_equal(state[j], before_s[j])
        np.testing.assert_array_equal(cov[j], before_c[j])
    got = _mat(cov[1])
    assert np.trace(got) <= np.trace(p) + 1e-13
    _assert_sym_psd(got)


@settings(max_examples=150, deadline=None)
@given(
    s=_state,
    p3=_spd().map(lambda m: m[:3, :3]),
    p_bb=st.floats(0.0, 1.0),
    anchor=_anchor,
    noise=st.floats(-1.0, 1.0),
    r=st.floats(1e-4, 1.0),
)
def test_update_without_bias_state(s, p3, p_bb, anchor, noise, r):
    """bias_std = 0: the bias component of H is 0 (h = ‖q − a‖), the bias stays 0 and the
    update is the textbook one of the 3-state pose EKF (bias uncorrelated, as from start)."""
    assume(np.linalg.norm(s[:2] - anchor) > 1e-3)
    s = s.copy()
    s[3] = 0.0
    p = np.zeros((6, 6))
    p[:3, :3] = p3
    p[3, 3] = p_bb
    pr = _record(bias_std=0.0, measurement_variance=r, gate=0.0, huber=0.0)
    z = float(np.linalg.norm(s[:2] - anchor) + noise)
    state, cov = _rows(s, p)
    assert pose_ekf_update(state, cov, 1, float(anchor[0]), float(anchor[1]), z, pr)
    want_s, want_p = _textbook_update(s, p, anchor, z, r, use_bias=False)
    assert state[1, 3] == 0.0
    _assert_close(state[1], want_s, rtol=1e-10)
    _assert_close(_mat(cov[1]), want_p, rtol=1e-10)
    assert _mat(cov[1])[3, 3] == p_bb  # H_b = 0: the bias variance is not informed
    # a bias-state filter (bias_std > 0) on the same input would differ (H_b = 1)
    if p_bb > 1e-3:
        state2, cov2 = _rows(s, p)
        pose_ekf_update(state2, cov2, 1, float(anchor[0]), float(anchor[1]), z, _record())
        assert not np.allclose(cov2[1], cov[1])


@settings(max_examples=60, deadline=None)
@given(s=_state, p=_spd(), anchor=_anchor, noise=st.floats(-1.0, 1.0))
def test_without_bias_state_the_bias_stays_zero_even_if_correlated(s, p, anchor, noise):
    """bias_std = 0 with any covariance (cross terms with b): the bias entry stays exactly 0
    and the pose part is the textbook update with H_b = 0."""
    assume(np.linalg.norm(s[:2] - anchor) > 1e-3)
    s = s.copy()
    s[3] = 0.0
    pr = _record(bias_std=0.0, measurement_variance=0.01, gate=0.0, huber=0.0)
    z = float(np.linalg.norm(s[:2] - anchor) + noise)
    state, cov = _rows(s, p)
    pose_ekf_update(state, cov, 1, float(anchor[0]), float(anchor[1]), z, pr)
    want_s, want_p = _textbook_update(s, p, anchor, z, 0.01, use_bias=False)
    assert state[1, 3] == 0.0
    _assert_close(state[1, :3], want_s[:3], rtol=1e-10)
    _assert_close(_mat(cov[1]), want_p, rtol=1e-10)


def test_update_at_the_anchor_does_nothing():
    pr = _record()
    s, p = np.array([1.0, 2.0, 0.3, 0.1, 1.0, 0.0]), np.eye(6) * 0.1
    state, cov = _rows(s, p)
    before_s, before_c = state.copy(), cov.copy()
    assert not pose_ekf_update(state, cov, 1, 1.0, 2.0, 0.5, pr)
    assert not pose_ekf_update(state, cov, 1, 1.0 + 0.5 * MIN_ANCHOR_DISTANCE, 2.0, 0.5, pr)
    np.testing.assert_array_equal(state, before_s)
    np.testing.assert_array_equal(cov, before_c)


# --- gate ------------------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(
    s=_state,
    p=_spd(),
    anchor=_anchor,
    g=st.floats(0.5, 5.0),
    sign=st.sampled_from([-1.0, 1.0]),
    huber=st.sampled_from([0.0, 1.5]),
)
def test_gate_rejects_outside_accepts_inside(s, p, anchor, g, sign, huber):
    """ν²/S > g² (S = H P Hᵀ + R, before any Huber inflation): False, row unchanged (bit for
    bit); just inside the gate: True and the textbook update (with Huber's R if it applies)."""
    assume(np.linalg.norm(s[:2] - anchor) > 1e-2)
    r = 0.01
    pr = _record(bias_std=0.2, measurement_variance=r, gate=g, huber=huber)
    h, _, _, hph = _innovation(s, p, anchor, 0.0, True)
    sd = math.sqrt(hph + r)
    ax, ay = float(anchor[0]), float(anchor[1])

    z_out = h + sign * g * sd * (1.0 + 1e-6)
    state, cov = _rows(s, p)
    before_s, before_c = state.copy(), cov.copy()
    assert not pose_ekf_update(state, cov, 1, ax, ay, z_out, pr)
    np.testing.assert_array_equal(state, before_s)
    np.testing.assert_array_equal(cov, before_c)

    z_in = h + sign * g * sd * (1.0 - 1e-6)
    state, cov = _rows(s, p)
    assert pose_ekf_update(state, cov, 1, ax, ay, z_in, pr)
    t = abs(z_in - h) / sd
    r_eff = r * t / huber if huber > 0 and t > huber else r
    want_s, want_p = _textbook_update(s, p, anchor, z_in, r_eff)
    _assert_close(state[1], want_s, rtol=1e-9)
    _assert_close(_mat(cov[1]), want_p, rtol=1e-9)
    # without a gate the outside reading is used
    pr0 = _record(bias_std=0.2, measurement_variance=r, gate=0.0, huber=huber)
    state, cov = _rows(s, p)
    assert pose_ekf_update(state, cov, 1, ax, ay, z_out, pr0)
    assert not np.array_equal(state[1], s)


# --- Huber -----------------------------------------------------------------------------------


@settings(max_examples=150, deadline=None)
@given(
    s=_state,
    p=_spd(),
    anchor=_anchor,
    k=st.floats(0.5, 4.0),
    ratio=st.floats(1.001, 50.0),
    sign=st.sampled_from([-1.0, 1.0]),
    r=st.floats(1e-4, 0.1),
)
def test_huber_inflates_r_above_k(s, p, anchor, k, ratio, sign, r):
    """|ν|/√S = t > k: the textbook update with R·t/k (S recomputed with it); the correction
    is smaller than the plain update's and the covariance shrinks less."""
    assume(np.linalg.norm(s[:2] - anchor) > 1e-2)
    pr = _record(bias_std=0.2, measurement_variance=r, gate=0.0, huber=k)
    h, _, _, hph = _innovation(s, p, anchor, 0.0, True)
    t = ratio * k
    z = h + sign * t * math.sqrt(hph + r)
    ax, ay = float(anchor[0]), float(anchor[1])
    state, cov = _rows(s, p)
    assert pose_ekf_update(state, cov, 1, ax, ay, z, pr)
    t_actual = abs(z - h) / math.sqrt(hph + r)  # t after rounding z
    want_s, want_p = _textbook_update(s, p, anchor, z, r * t_actual / k)
    _assert_close(state[1], want_s, rtol=1e-9)
    _assert_close(_mat(cov[1]), want_p, rtol=1e-9)
    plain_s, plain_p = _textbook_update(s, p, anchor, z, r)
    assert np.linalg.norm(state[1] - s) < np.linalg.norm(plain_s - s)
    assert np.trace(_mat(cov[1])) >= np.trace(plain_p) - 1e-13


@settings(max_examples=100, deadline=None)
@given(
    s=_state,
    p=_spd(),
    anchor=_anchor,
    k=st.floats(0.5, 4.0),
    ratio=st.floats(0.0, 0.999),
    sign=st.sampled_from([-1.0, 1.0]),
)
def test_huber_below_k_is_the_plain_update(s, p, anchor, k, ratio, sign):
    """t ≤ k: bit-for-bit the update with huber = 0, and the textbook one with R."""
    assume(np.linalg.norm(s[:2] - anchor) > 1e-2)
    r = 0.01
    h, _, _, hph = _innovation(s, p, anchor, 0.0, True)
    z = h + sign * ratio * k * math.sqrt(hph + r)
    ax, ay = float(anchor[0]), float(anchor[1])
    state, cov = _rows(s, p)
    pose_ekf_update(state, cov, 1, ax, ay, z, _record(measurement_variance=r, huber=k, gate=0.0))
    plain, plain_cov = _rows(s, p)
    pose_ekf_update(plain, plain_cov, 1, ax, ay, z, _record(measurement_variance=r, huber=0.0))
    np.testing.assert_array_equal(state, plain)
    np.testing.assert_array_equal(cov, plain_cov)
    want_s, want_p = _textbook_update(s, p, anchor, z, r)
    _assert_close(state[1], want_s, rtol=1e-10)
    _assert_close(_mat(cov[1]), want_p, rtol=1e-10)


# --- invariants over sequences ---------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    s=_state,
    p=_spd(1e-3, 1.0),
    anchors=st.lists(_anchor, min_size=1, max_size=4),
    steps=st.integers(1, 20),
    seed=st.integers(0, 2**32 - 1),
    gate=st.sampled_from([0.0, 3.0]),
    huber=st.sampled_from([0.0, 2.0]),
    bias_std=st.sampled_from([0.0, 0.2]),
)
def test_sequence_keeps_p_symmetric_psd_and_updates_never_raise_the_trace(
    s, p, anchors, steps, seed, gate, huber, bias_std
):
    """Random odometry, then one (noisy, sometimes outlying) range per anchor, ``steps``
    times: after every predict and every update P is symmetric PSD, and no update increases
    trace P. With bias_std = 0 the bias stays 0."""
    rng = np.random.default_rng(seed)
    pr = _record(bias_std=bias_std, measurement_variance=0.01, gate=gate, huber=huber)
    if bias_std == 0.0:
        s = s.copy()
        s[3] = 0.0
    truth = s[:2] + rng.normal(0.0, 0.5, 2)
    state, cov = s[None, :].copy(), p.reshape(1, 36).copy()
    for _ in range(steps):
        v, w, dt = rng.uniform(-1, 1), rng.uniform(-2, 2), 0.05
        pose_ekf_predict(state, cov, 0, v, w, dt, 0.1, pr)
        _assert_sym_psd(_mat(cov[0]))
        for a in anchors:
            if np.linalg.norm(state[0, :2] - a) <= 1e-3:
                continue
            z = float(np.linalg.norm(truth - a) + rng.normal(0.0, 0.1))
            if rng.random() < 0.2:
                z += rng.uniform(-5.0, 5.0)  # an outlier
            tr = np.trace(_mat(cov[0]))
            pose_ekf_update(state, cov, 0, float(a[0]), float(a[1]), z, pr)
            _assert_sym_psd(_mat(cov[0]))
            assert np.trace(_mat(cov[0])) <= tr + 1e-13 * max(1.0, tr)
            if bias_std == 0.0:
                assert state[0, 3] == 0.0


def _spread_anchors(n: int, radius: float, phase: float, jitter: list[float]) -> np.ndarray:
    ang = phase + 2 * math.pi * np.arange(n) / n + np.array(jitter[:n])
    return radius * np.column_stack([np.cos(ang), np.sin(ang)])


def _iterate_static(state, cov, anchors, truth, bias, pr, rounds):
    """``rounds`` × (predict at rest, which adds process noise, then one exact range per
    anchor)."""
    for _ in range(rounds):
        pose_ekf_predict(state, cov, 0, 0.0, 0.0, 0.1, 0.1, pr)
        for a in anchors:
            z = float(np.linalg.norm(truth - a) + bias)
            pose_ekf_update(state, cov, 0, float(a[0]), float(a[1]), z, pr)


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(3, 6),
    radius=st.floats(3.0, 8.0),
    phase=st.floats(0.0, 2 * math.pi),
    jitter=st.lists(st.floats(-0.3, 0.3), min_size=6, max_size=6),
    truth=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)).map(np.array),
    start_err=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)).map(np.array),
    heading_err=st.floats(0.5, math.pi),
)
def test_noise_free_ranges_converge_to_the_true_position(
    n, radius, phase, jitter, truth, start_err, heading_err
):
    """≥ 3 anchors spread around the robot, exact ranges, a start up to 0.7 m off and a
    heading ≥ 0.5 rad wrong: the position estimate converges to the truth (1e-6 m)."""
    anchors = _spread_anchors(n, radius, phase, jitter)
    pr = _record(
        initial_std=0.5, bias_std=0.0, position_noise=1e-3, measurement_variance=1e-4,
        gate=0.0, huber=0.0,
    )  # fmt: skip
    state, cov = np.zeros((1, 6)), np.zeros((1, 36))
    start = truth + start_err
    pose_ekf_start(state, cov, 0, float(start[0]), float(start[1]), 0.3 + heading_err, pr)
    _iterate_static(state, cov, anchors, truth, 0.0, pr, 300)
    np.testing.assert_allclose(state[0, :2], truth, rtol=0, atol=1e-6)
    assert state[0, 3] == 0.0
    _assert_sym_psd(_mat(cov[0]))


@settings(max_examples=30, deadline=None)
@given(
    radius=st.floats(3.0, 8.0),
    phase=st.floats(0.0, 2 * math.pi),
    jitter=st.lists(st.floats(-0.3, 0.3), min_size=6, max_size=6),
    truth=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)).map(np.array),
    start_err=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)).map(np.array),
    bias=st.floats(-0.4, 0.4),
)
def test_noise_free_ranges_with_a_common_bias_recover_it(
    radius, phase, jitter, truth, start_err, bias
):
    """4 spread anchors, every range carrying the same bias b: position to 1e-6 m and the
    bias within 1e-3 m (the estimate starts at b = 0)."""
    anchors = _spread_anchors(4, radius, phase, jitter)
    pr = _record(
        initial_std=0.5, bias_std=0.3, position_noise=1e-3, bias_noise=1e-6,
        measurement_variance=1e-4, gate=0.0, huber=0.0,
    )  # fmt: skip
    state, cov = np.zeros((1, 6)), np.zeros((1, 36))
    start = truth + start_err
    pose_ekf_start(state, cov, 0, float(start[0]), float(start[1]), math.nan, pr)
    _iterate_static(state, cov, anchors, truth, bias, pr, 300)
    np.testing.assert_allclose(state[0, :2], truth, rtol=0, atol=1e-6)
    assert abs(state[0, 3] - bias) < 1e-3
    _assert_sym_psd(_mat(cov[0]))


@settings(max_examples=30, deadline=None)
@given(
    start=st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)).map(np.array),
    heading=st.floats(-math.pi, math.pi),
    v=st.floats(0.1, 2.0),
    offset=st.floats(0.0, 0.3),
    bias_std=st.sampled_from([0.0, 0.2]),
)
def test_straight_line_with_exact_odometry_and_ranges_keeps_the_position(
    start, heading, v, offset, bias_std
):
    """Known start and heading, exact odometry (ω = 0), exact ranges from 3 far anchors after
    every step: the estimate stays on the closed-form line q₀ + v t (cos θ, sin θ) to 1e-9
    over 200 steps, with default gate and Huber weights on, heading and bias unmoved."""
    anchors = np.array([[50.0, 0.0], [-30.0, 40.0], [-25.0, -45.0]])  # off any path
    pr = _record(bias_std=bias_std, gate=3.0, huber=2.0)
    state, cov = np.zeros((1, 6)), np.zeros((1, 36))
    pose_ekf_start(state, cov, 0, float(start[0]), float(start[1]), heading, pr)
    dt = 0.05
    direction = np.array([math.cos(heading), math.sin(heading)])
    for k in range(1, 201):
        pose_ekf_predict(state, cov, 0, v, 0.0, dt, offset, pr)
        truth = start + v * k * dt * direction
        for a in anchors:
            z = float(np.linalg.norm(truth - a))
            assert pose_ekf_update(state, cov, 0, float(a[0]), float(a[1]), z, pr)
        np.testing.assert_allclose(state[0, :2], truth, rtol=0, atol=1e-9)
    assert abs(state[0, 2] - heading) < 1e-9
    assert abs(state[0, 3]) < 1e-9
    _assert_sym_psd(_mat(cov[0]))


# --- GPS fix ---------------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(
    s=_state,
    p=_spd(),
    x=_coord,
    y=_coord,
    var=st.floats(1e-6, 1.0),
)
def test_fix_is_the_textbook_update_with_the_position_measured(s, p, x, y, var):
    """pose_ekf_fix: the textbook Kalman update with z = (x, y), H = [I₂, 0], R = var·I₂ (as
    two scalar updates, which for a diagonal R is the same); the heading and bias move by
    their correlation with the position; other rows untouched."""
    state, cov = _rows(s, p)
    before_s, before_c = state.copy(), cov.copy()
    pose_ekf_fix(state, cov, 1, x, y, var)
    h = np.zeros((2, 6))
    h[0, 0] = h[1, 1] = 1.0
    r = var * np.eye(2)
    k = p @ h.T @ np.linalg.inv(h @ p @ h.T + r)
    want_s = s + k @ (np.array([x, y]) - s[:2])
    a = np.eye(6) - k @ h
    want_p = a @ p @ a.T + k @ r @ k.T
    scale = 1.0 + float(np.abs(p).max()) + float(np.abs(s).max()) + abs(x) + abs(y)
    np.testing.assert_allclose(state[1], want_s, rtol=1e-8, atol=1e-8 * scale)
    np.testing.assert_allclose(_mat(cov[1]), want_p, rtol=1e-8, atol=1e-8 * scale)
    for j in (0, 2):
        np.testing.assert_array_equal(state[j], before_s[j])
        np.testing.assert_array_equal(cov[j], before_c[j])
    _assert_sym_psd(_mat(cov[1]))


def test_an_exact_fix_sets_the_position_and_corrects_the_heading():
    """σ_GPS = 0: the position becomes the fix (variance ~1e-12) and a heading correlated with
    the position (a robot that moved) is corrected by the fix — what a robot losing GPS needs."""
    state = np.array([[0.0, 0.0, 0.3, 0.0, 1.0, 0.0]])
    p = np.diag([0.01, 0.01, 0.5, 0.0, 0.0, 0.0])
    p[1, 2] = p[2, 1] = 0.05  # y error correlated with the heading error (moving along x)
    cov = p.reshape(1, 36).copy()
    pose_ekf_fix(state, cov, 0, 0.0, 0.1, 0.0)
    np.testing.assert_allclose(state[0, :2], [0.0, 0.1], atol=1e-9)
    assert state[0, 2] == pytest.approx(0.3 + 0.05 / 0.01 * 0.1, rel=1e-6)
    assert _mat(cov[0])[2, 2] < 0.5 - 0.05**2 / 0.01 + 1e-6


# --- turn-rate scale and bias ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("k_true", "beta_true", "kw"),
    [
        (1.4, 0.0, {"omega_scale_std": 0.5}),
        (0.7, 0.0, {"omega_scale_std": 0.5}),
        (1.0, 0.08, {"omega_bias_std": 0.1}),
        (1.3, -0.05, {"omega_scale_std": 0.5, "omega_bias_std": 0.1}),
    ],
)
def test_turn_rate_scale_and_bias_are_learnt_from_ranges(k_true, beta_true, kw):
    """A robot drives a closed curve (v = 0.5, turn rate 0.4 + 0.3 sin t) but its odometry
    reports ω_m = (ω − β) / k; exact ranges from 4 anchors after every step; start known,
    heading unknown (σ_θ = π): the filter learns k and β (to 2 %, 5 mrad/s) and the position
    ends within 2 cm — without those states the same run ends much farther off."""
    anchors = np.array([[6.0, 0.0], [0.0, 6.0], [-6.0, 0.0], [0.0, -6.0]])
    dt, steps, offset = 0.05, 2400, 0.1

    def run(extra):
        pr = _record(
            bias_std=0.0, initial_std=0.01, position_noise=1e-4, heading_noise=1e-4,
            measurement_variance=1e-4, odometry_v_std=0.01, odometry_omega_std=0.01,
            gate=0.0, huber=0.0, **extra,
        )  # fmt: skip
        pose = np.array([0.0, 0.0, 0.5])  # the true unicycle [x, y, θ] of the offset point
        state, cov = np.zeros((1, STATE)), np.zeros((1, STATE * STATE))
        pose_ekf_start(state, cov, 0, 0.0, 0.0, math.nan, pr)
        for n in range(steps):
            w = 0.4 + 0.3 * math.sin(n * dt)
            v = 0.5
            pose_ekf_predict(state, cov, 0, v, (w - beta_true) / k_true, dt, offset, pr)
            th = pose[2]
            pose += dt * np.array(
                [v * math.cos(th) - offset * w * math.sin(th),
                 v * math.sin(th) + offset * w * math.cos(th), w]
            )  # fmt: skip
            for a in anchors:
                pose_ekf_update(state, cov, 0, a[0], a[1], float(np.hypot(*(pose[:2] - a))), pr)
        return state[0], float(np.hypot(*(state[0, :2] - pose[:2])))

    s, err = run(kw)
    if "omega_scale_std" in kw:
        assert s[4] == pytest.approx(k_true, rel=0.02)
    else:
        assert s[4] == 1.0
    if "omega_bias_std" in kw:
        assert abs(s[5] - beta_true) < 5e-3
    else:
        assert s[5] == 0.0
    assert err < 0.02
    _, err_plain = run({})
    assert err_plain > 3 * err
