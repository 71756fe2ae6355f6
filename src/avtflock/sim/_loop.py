"""The engine's per-step pipeline compiled with numba: the fast path of :func:`avtflock.simulate`.

This module is a second implementation of the same equations as the reference NumPy kernels
(geometry, AVT, range filters, EKF, sensing, multilateration and its Gauss–Newton / Huber
refinement, flocking, unicycle), fused into one loop over a chunk
of time steps so that small swarms are not dominated by per-step Python overhead. It is kept
equal to the reference path by tests (``tests/test_compiled.py``): same noise draws, same
results to floating-point tolerance. Each block names the equation it computes.

Everything here takes plain arrays and floats (no scenario objects), so it stays a kernel.
Parameters arrive packed in float arrays; the ``F_*``, ``U_*``, ``S_*`` and ``E_*`` indices
below say where each one is.

References
----------
Seed paper eq. (1)-(22) and Algorithm 1; Olfati-Saber (2006); NOTES.md.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from avtflock._jit import kernel
from avtflock.estimation.ekf import MIN_ANCHOR_DISTANCE
from avtflock.estimation.multilateration import MAX_STEP_HALVINGS, SMALL_STEP

# Flocking parameters (FlockingParams, PIGains, OlfatiSaberGains).
(
    F_A,
    F_B,
    F_EPS,
    F_H,
    F_D,
    F_R,
    F_D_OBS,
    F_R_OBS,
    F_KP_A,
    F_KI_A,
    F_KP_B,
    F_KP_G,
    F_NAV_X,
    F_NAV_Y,
    F_INT_LIM,
    F_UNIT,
    F_SHARE,
    F_CONTROLLER,
    F_C1A,
    F_C2A,
    F_C1B,
    F_C2B,
    F_C1G,
    F_C2G,
    F_SPEED_LIM,
    F_R_ALPHA,
    F_D_ALPHA,
    F_D_BETA,
) = range(28)
N_F = 28
# Unicycle parameters.
U_OFFSET, U_OMEGA_MAX, U_SPEED_MAX, U_RK4 = range(4)
N_U = 4
# Sensor parameters.
S_RANGE_NOISE, S_MAX_RANGE, S_DROPOUT, S_GPS_NOISE, S_MAX_ANCHORS, S_ODO_V, S_ODO_W = range(7)
N_S = 7
# Estimator kinds (E_KIND), in scenario.ESTIMATOR_KINDS order.
K_RAW, K_AVT, K_MEAN, K_MEDIAN, K_KF, K_EKF, K_COOPERATIVE = range(7)
KIND_CODES = {
    "raw": K_RAW,
    "avt": K_AVT,
    "mean": K_MEAN,
    "median": K_MEDIAN,
    "kf": K_KF,
    "ekf": K_EKF,
    "cooperative": K_COOPERATIVE,
}
REFINE_CODES = {"none": 0, "gauss-newton": 1, "huber": 2}
# Estimator parameters.
(
    E_KIND,
    E_DELTA_MIN,
    E_DELTA_MAX,
    E_INC,
    E_DEC,
    E_BOOST,
    E_TOL,
    E_RESET_AFTER,
    E_MAX_COND,
    E_V_MIN,
    E_V_MAX,
    E_KF_Q,
    E_KF_R,
    E_KF_RATE_STD,
    E_EKF_Q,
    E_EKF_R,
    E_EKF_ODO_V,
    E_EKF_ODO_W,
    E_REFINE,
    E_REFINE_ITERS,
    E_HUBER,
) = range(21)
N_E = 21
NO_FEEDBACK = 2
MODE_GPS, MODE_MULTILATERATION, MODE_DEAD_RECKONING = 0, 1, 2
# Counter-based noise: the numba twin of avtflock.sensing.noise (same constants and streams).
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX_2 = np.uint64(0x94D049BB133111EB)
STREAM_RANGE_NOISE, STREAM_DROPOUT, STREAM_GPS_X, STREAM_GPS_Y, STREAM_ODOMETRY = 0, 2, 3, 5, 7


@kernel(inline="always")
def _mix64(z: np.uint64) -> np.uint64:
    """SplitMix64 finaliser (noise._mix)."""
    z = z ^ (z >> np.uint64(30))
    z = z * _MIX_1
    z = z ^ (z >> np.uint64(27))
    z = z * _MIX_2
    return z ^ (z >> np.uint64(31))


@kernel
def counter_uniform(key: np.uint64, stream: int, step: int, i: int, j: int) -> float:
    """Uniform in [0, 1) for (key, stream, step, i, j): noise.counter_uniform."""
    h = _mix64(key ^ (np.uint64(stream) * _GOLDEN))
    h = _mix64(h + np.uint64(step) * _GOLDEN)
    h = _mix64(h + np.uint64(i) * _GOLDEN)
    h = _mix64(h + np.uint64(j) * _GOLDEN)
    return float(h >> np.uint64(11)) / 9007199254740992.0


@kernel
def counter_normal(key: np.uint64, stream: int, step: int, i: int, j: int) -> float:
    """Standard normal (Box–Muller on streams ``stream``, ``stream + 1``): noise.counter_normal."""
    u1 = counter_uniform(key, stream, step, i, j)
    u2 = counter_uniform(key, stream + 1, step, i, j)
    return math.sqrt(-2.0 * math.log1p(-u1)) * math.cos(2.0 * math.pi * u2)


@kernel(inline="always")
def _bump(z: float, h: float) -> float:
    """ρ_h(z), eq. (5)."""
    if z < 0.0:
        return 0.0
    x = (z - h) / (1.0 - h)
    x = min(max(x, 0.0), 1.0)
    return 0.5 * (1.0 + math.cos(math.pi * x))


@kernel(inline="always")
def _sigma_1(z: float) -> float:
    """σ₁(z) = z/√(1+z²)."""
    return z / math.sqrt(1.0 + z * z)


@kernel(inline="always")
def _sigma_norm_sq(sq: float, eps: float) -> float:
    """‖z‖_σ from ‖z‖² (§3.2), in the cancellation-free form of geometry.sigma_norm."""
    return sq / (math.sqrt(1.0 + eps * sq) + 1.0)


@kernel(inline="always")
def _phi_alpha(z: float, fp: np.ndarray) -> float:
    """φ_α(z) = ρ_h(z/r_α) φ(z − d_α), Olfati-Saber (2006) eq. (15)-(16)."""
    a, b = fp[F_A], fp[F_B]
    c = abs(a - b) / math.sqrt(4.0 * a * b)
    phi = 0.5 * ((a + b) * _sigma_1(z - fp[F_D_ALPHA] + c) + (a - b))
    return _bump(z / fp[F_R_ALPHA], fp[F_H]) * phi


@kernel(inline="always")
def _phi_beta(z: float, fp: np.ndarray) -> float:
    """φ_β(z) = ρ_h(z/d_β)(σ₁(z − d_β) − 1), eq. (11) list."""
    return _bump(z / fp[F_D_BETA], fp[F_H]) * (_sigma_1(z - fp[F_D_BETA]) - 1.0)


@kernel
def _obstacle_own_row(
    q: np.ndarray,
    i: int,
    fp: np.ndarray,
    circle_c: np.ndarray,
    circle_r: np.ndarray,
    wall_s: np.ndarray,
    wall_e: np.ndarray,
) -> tuple[float, float]:
    """Σ_k φ_β(‖q̂_ik − q_i‖_σ) n̂_ik of robot i (eq. (6)-(8), (21))."""
    eps = fp[F_EPS]
    unit = fp[F_UNIT] > 0.5
    r_obs2 = fp[F_R_OBS] * fp[F_R_OBS]
    n_circ = circle_r.shape[0]
    n_wall = wall_s.shape[0]
    if True:
        gx = 0.0
        gy = 0.0
        for k in range(n_circ + n_wall):
            if k < n_circ:
                rx = q[i, 0] - circle_c[k, 0]
                ry = q[i, 1] - circle_c[k, 1]
                dist = math.sqrt(rx * rx + ry * ry)
                mu = circle_r[k] / max(dist, 1e-12)
                bx = mu * q[i, 0] + (1.0 - mu) * circle_c[k, 0]
                by = mu * q[i, 1] + (1.0 - mu) * circle_c[k, 1]
                zx = bx - q[i, 0]
                zy = by - q[i, 1]
                if rx * rx + ry * ry < circle_r[k] * circle_r[k]:
                    zx, zy = -zx, -zy  # inside: push out (see flocking._obstacle_terms)
            else:
                w = k - n_circ
                sx = wall_e[w, 0] - wall_s[w, 0]
                sy = wall_e[w, 1] - wall_s[w, 1]
                t = ((q[i, 0] - wall_s[w, 0]) * sx + (q[i, 1] - wall_s[w, 1]) * sy) / (
                    sx * sx + sy * sy
                )
                t = min(max(t, 0.0), 1.0)
                zx = wall_s[w, 0] + t * sx - q[i, 0]
                zy = wall_s[w, 1] + t * sy - q[i, 1]
            sq = zx * zx + zy * zy
            if not sq < r_obs2:
                continue
            f = _phi_beta(_sigma_norm_sq(sq, eps), fp)
            if unit:
                norm = max(math.sqrt(sq), 1e-12)
            else:
                norm = math.sqrt(1.0 + eps * sq)
            gx += f * zx / norm
            gy += f * zy / norm
    return gx, gy


@kernel(inline="always")
def _ml_row(
    anchors: np.ndarray, ranges: np.ndarray, ref: int, j: int
) -> tuple[float, float, float]:
    """Row j of eq. (19)-(20) in coordinates shifted to anchor ``ref`` (NOTES.md sign fix)."""
    sx = anchors[j, 0] - anchors[ref, 0]
    sy = anchors[j, 1] - anchors[ref, 1]
    y = -ranges[ref] * ranges[ref] - (sx * sx + sy * sy) + ranges[j] * ranges[j]
    return -2.0 * sx, -2.0 * sy, y


@kernel
def _multilaterate_row(
    anchors: np.ndarray, ranges: np.ndarray, usable: np.ndarray, max_cond: float
) -> tuple[bool, float, float]:
    """Least-squares multilateration of one robot, eq. (18)-(20) with NOTES.md's sign fix.

    Coordinates are shifted to the first usable anchor. X (M−1 × 2) is factored X = QR by
    Gram–Schmidt with one re-orthogonalisation ("twice is enough"), streaming over the rows
    without allocating; cond(X) = cond(R) from R's singular values in closed form, with the
    check of multilateration.multilaterate; then R b = Qᵀy. No normal equations, no inverse.
    """
    m = anchors.shape[0]
    count = 0
    ref = -1
    for j in range(m):
        if usable[j]:
            if ref < 0:
                ref = j
            count += 1
    if count < 3:
        return False, np.nan, np.nan
    # column 1: r11 = ‖x1‖, q1 = x1 / r11
    r11 = 0.0
    for j in range(m):
        if usable[j] and j != ref:
            x1, _, _ = _ml_row(anchors, ranges, ref, j)
            r11 += x1 * x1
    r11 = math.sqrt(r11)
    if not r11 > 0.0:
        return False, np.nan, np.nan
    # column 2 against q1, twice: v = x2 − (r12 + c) q1
    r12 = 0.0
    qy1 = 0.0
    for j in range(m):
        if usable[j] and j != ref:
            x1, x2, y = _ml_row(anchors, ranges, ref, j)
            r12 += x1 * x2
            qy1 += x1 * y
    r12 /= r11
    qy1 /= r11
    corr = 0.0
    for j in range(m):
        if usable[j] and j != ref:
            x1, x2, _ = _ml_row(anchors, ranges, ref, j)
            corr += (x1 / r11) * (x2 - r12 * x1 / r11)
    r12 += corr
    r22 = 0.0
    qy2 = 0.0
    for j in range(m):
        if usable[j] and j != ref:
            x1, x2, y = _ml_row(anchors, ranges, ref, j)
            v = x2 - r12 * x1 / r11
            r22 += v * v
            qy2 += v * y
    r22 = math.sqrt(r22)
    total = r11 * r11 + r12 * r12 + r22 * r22
    det = abs(r11 * r22)
    s1 = math.sqrt(0.5 * (total + math.sqrt(max(total * total - 4.0 * det * det, 0.0))))
    s2 = det / s1
    if not s2 > 0.0 or s1 / s2 > max_cond:
        return False, np.nan, np.nan
    qy2 /= r22
    by = qy2 / r22
    bx = (qy1 - r12 * by) / r11
    return True, bx + anchors[ref, 0], by + anchors[ref, 1]


@kernel(inline="always")
def _rhs(x: float, y: float, th: float, v: float, w: float) -> tuple[float, float, float]:
    """Unicycle kinematics, eq. (13)."""
    return v * math.cos(th), v * math.sin(th), w


@kernel
def _integrate_row(pose: np.ndarray, inputs: np.ndarray, i: int, dt: float, rk4: bool) -> None:
    """One fixed step of eq. (13) for robot i with inputs held (Euler or RK4), in place."""
    if True:
        x, y, th = pose[i, 0], pose[i, 1], pose[i, 2]
        v, w = inputs[i, 0], inputs[i, 1]
        if not rk4:
            dx, dy, dth = _rhs(x, y, th, v, w)
            pose[i, 0] = x + dt * dx
            pose[i, 1] = y + dt * dy
            pose[i, 2] = th + dt * dth
            return
        k1x, k1y, k1t = _rhs(x, y, th, v, w)
        k2x, k2y, k2t = _rhs(x + 0.5 * dt * k1x, y + 0.5 * dt * k1y, th + 0.5 * dt * k1t, v, w)
        k3x, k3y, k3t = _rhs(x + 0.5 * dt * k2x, y + 0.5 * dt * k2y, th + 0.5 * dt * k2t, v, w)
        k4x, k4y, k4t = _rhs(x + dt * k3x, y + dt * k3y, th + dt * k3t, v, w)
        pose[i, 0] = x + (dt / 6.0) * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        pose[i, 1] = y + (dt / 6.0) * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
        pose[i, 2] = th + (dt / 6.0) * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)


@kernel
def _select_nearest(
    cand_j: np.ndarray,
    cand_d: np.ndarray,
    ncand: int,
    max_anchors: int,
    preferred: np.ndarray,
    selected: np.ndarray,
) -> None:
    """Mark the max_anchors nearest candidates (ties by index), preferred partners (robots
    with GPS) first, as sensing.range_readings."""
    for a in range(ncand):
        if ncand <= max_anchors:
            selected[a] = True
            continue
        rank = 0
        pa = preferred[cand_j[a]]
        for b in range(ncand):
            pb = preferred[cand_j[b]]
            if (pb and not pa) or (
                pb == pa
                and (cand_d[b] < cand_d[a] or (cand_d[b] == cand_d[a] and cand_j[b] < cand_j[a]))
            ):
                rank += 1
        selected[a] = rank < max_anchors


@kernel
def _avt_channel_step(
    value: np.ndarray,
    delta: np.ndarray,
    last: np.ndarray,
    last_seen: np.ndarray,
    i: int,
    j: int,
    reading: float,
    t: float,
    ep: np.ndarray,
) -> None:
    """One reading on AVT channel (i, j): start it, or Algorithm 1 + the step/value rules."""
    seen = last_seen[i, j]
    if seen == -np.inf or t - seen > ep[E_RESET_AFTER]:
        value[i, j] = min(max(reading, ep[E_V_MIN]), ep[E_V_MAX])
        delta[i, j] = ep[E_DELTA_MIN]
        last[i, j] = NO_FEEDBACK
    else:
        err = value[i, j] - reading
        if err < -ep[E_TOL]:
            f = 1
        elif err > ep[E_TOL]:
            f = -1
        else:
            f = 0
        p = last[i, j]
        mul = 1.0
        div = 1.0
        if f == 0:
            div = ep[E_DEC]
        elif p == NO_FEEDBACK:
            pass
        elif p == 0:
            if ep[E_BOOST] > 0.5:
                mul = ep[E_INC]
        elif p == f:
            mul = ep[E_INC]
        else:
            div = ep[E_DEC]
        d = delta[i, j] * mul / div
        d = min(max(d, ep[E_DELTA_MIN]), ep[E_DELTA_MAX])
        v = value[i, j] + f * d
        value[i, j] = min(max(v, ep[E_V_MIN]), ep[E_V_MAX])
        delta[i, j] = d
        last[i, j] = f
    last_seen[i, j] = t


@kernel
def _channel_step(
    kind: int,
    value: np.ndarray,
    delta: np.ndarray,
    last: np.ndarray,
    buf: np.ndarray,
    last_seen: np.ndarray,
    i: int,
    j: int,
    reading: float,
    t: float,
    ep: np.ndarray,
) -> None:
    """One reading on range channel (i, j) with the scenario's filter; ``value[i, j]`` is the
    channel's filtered range afterwards (rangefilters / avt; the channel starts at its first
    reading and after a silence > reset_after)."""
    if kind == K_AVT:
        _avt_channel_step(value, delta, last, last_seen, i, j, reading, t, ep)
        return
    seen = last_seen[i, j]
    restart = seen == -np.inf or t - seen > ep[E_RESET_AFTER]
    if kind == K_KF:  # rangefilters.kf_reset / kf_update
        if restart:
            buf[i, j, 0] = reading
            buf[i, j, 1] = 0.0
            buf[i, j, 2] = ep[E_KF_R]
            buf[i, j, 3] = 0.0
            buf[i, j, 4] = ep[E_KF_RATE_STD] * ep[E_KF_RATE_STD]
        else:
            dt = t - seen
            q = ep[E_KF_Q]
            r, rd, p00, p01, p11 = (buf[i, j, 0], buf[i, j, 1], buf[i, j, 2], buf[i, j, 3],
                                    buf[i, j, 4])  # fmt: skip
            r_p = r + dt * rd
            p00_p = p00 + 2.0 * dt * p01 + dt * dt * p11 + q * dt**3 / 3.0
            p01_p = p01 + dt * p11 + q * dt**2 / 2.0
            p11_p = p11 + q * dt
            s = p00_p + ep[E_KF_R]
            k0 = p00_p / s
            k1 = p01_p / s
            innovation = reading - r_p
            buf[i, j, 0] = r_p + k0 * innovation
            buf[i, j, 1] = rd + k1 * innovation
            buf[i, j, 2] = (1.0 - k0) * p00_p
            buf[i, j, 3] = (1.0 - k0) * p01_p
            buf[i, j, 4] = p11_p - k1 * p01_p
        value[i, j] = buf[i, j, 0]
    else:  # moving mean / median: rangefilters.moving_reset / moving_update
        w = buf.shape[2] - 1
        if restart:
            for s_ in range(w):
                buf[i, j, s_] = np.nan
            buf[i, j, 0] = reading
            buf[i, j, w] = 1.0
        else:
            count = buf[i, j, w]
            buf[i, j, int(count % w)] = reading
            buf[i, j, w] = count + 1.0
        m = 0
        total = 0.0
        for s_ in range(w):  # the filled slots, in ring order (what the median sorts)
            x = buf[i, j, s_]
            if x == x:
                total += x
                m += 1
        if kind == K_MEAN:
            value[i, j] = total / m
        else:
            value[i, j] = _ring_median(buf, i, j, w, m)
    last_seen[i, j] = t


@kernel
def _ring_median(buf: np.ndarray, i: int, j: int, w: int, m: int) -> float:
    """Median of the m filled ring slots of channel (i, j): rangefilters.moving_median, by
    selecting the (m−1)//2-th and m//2-th smallest (O(m²), small windows)."""
    lo_rank = (m - 1) // 2
    hi_rank = m // 2
    lo = np.nan
    hi = np.nan
    for a in range(w):
        x = buf[i, j, a]
        if x != x:
            continue
        below = 0
        equal_before = 0
        for b in range(w):
            y = buf[i, j, b]
            if y != y:
                continue
            if y < x:
                below += 1
            elif y == x and b < a:
                equal_before += 1
        rank = below + equal_before  # x's position in a stable sort
        if rank == lo_rank:
            lo = x
        if rank == hi_rank:
            hi = x
    return 0.5 * (lo + hi)


@kernel
def _residual_cost(
    anchors: np.ndarray, ranges: np.ndarray, m: int, x: float, y: float, huber: bool, s: float
) -> float:
    """Σ ρ(‖x − a‖ − r) over the m anchors: multilateration.range_residual_cost."""
    total = 0.0
    for a in range(m):
        dx = x - anchors[a, 0]
        dy = y - anchors[a, 1]
        e = math.sqrt(dx * dx + dy * dy) - ranges[a]
        if huber and abs(e) > s:
            total += s * (abs(e) - 0.5 * s)
        else:
            total += 0.5 * e * e
    return total


@kernel
def _refine_row(
    anchors: np.ndarray, ranges: np.ndarray, m: int, x: float, y: float, ep: np.ndarray
) -> tuple[float, float]:
    """Gauss–Newton / Huber-IRLS refinement of one multilaterated position, with step
    halving until the cost decreases: multilateration.refine_positions."""
    huber = ep[E_REFINE] > 1.5
    s = ep[E_HUBER]
    for _ in range(int(ep[E_REFINE_ITERS])):
        a11 = 0.0
        a12 = 0.0
        a22 = 0.0
        g1 = 0.0
        g2 = 0.0
        for a in range(m):
            dx = x - anchors[a, 0]
            dy = y - anchors[a, 1]
            h = math.sqrt(dx * dx + dy * dy)
            if not h > 0.0:
                continue
            jx = dx / h
            jy = dy / h
            e = h - ranges[a]
            wgt = min(1.0, s / max(abs(e), 1e-300)) if huber else 1.0
            a11 += wgt * jx * jx
            a12 += wgt * jx * jy
            a22 += wgt * jy * jy
            g1 += wgt * jx * e
            g2 += wgt * jy * e
        det = a11 * a22 - a12 * a12
        if not det > 1e-12 * (a11 + a22) ** 2:
            continue
        sx = -(a22 * g1 - a12 * g2) / det
        sy = -(a11 * g2 - a12 * g1) / det
        if not (math.isfinite(sx) and math.isfinite(sy)):
            continue
        if math.sqrt(sx * sx + sy * sy) < SMALL_STEP:  # converged: no cost test on rounding
            x += sx
            y += sy
            continue
        cost = _residual_cost(anchors, ranges, m, x, y, huber, s)
        scale = 1.0
        for _ in range(MAX_STEP_HALVINGS + 1):
            tx = x + scale * sx
            ty = y + scale * sy
            if _residual_cost(anchors, ranges, m, tx, ty, huber, s) < cost:
                x = tx
                y = ty
                break
            scale *= 0.5
    return x, y


@kernel
def _ekf_update_row(
    mean: np.ndarray,
    cov: np.ndarray,
    i: int,
    ax: float,
    ay: float,
    a_cov: np.ndarray,
    j: int,
    use_a_cov: bool,
    reading: float,
    r_var: float,
) -> None:
    """One range update of robot i's EKF (ekf.ekf_range_update), in place."""
    dx = mean[i, 0] - ax
    dy = mean[i, 1] - ay
    h = math.sqrt(dx * dx + dy * dy)
    if not h > MIN_ANCHOR_DISTANCE:
        return
    hx = dx / h
    hy = dy / h
    pxx, pxy, pyy = cov[i, 0], cov[i, 1], cov[i, 2]
    ph_x = pxx * hx + pxy * hy
    ph_y = pxy * hx + pyy * hy
    anchor_var = 0.0
    if use_a_cov:
        anchor_var = hx * (a_cov[j, 0] * hx + a_cov[j, 1] * hy) + hy * (
            a_cov[j, 1] * hx + a_cov[j, 2] * hy
        )
    s = hx * ph_x + hy * ph_y + r_var + anchor_var
    kx = ph_x / s
    ky = ph_y / s
    innovation = reading - h
    mean[i, 0] += kx * innovation
    mean[i, 1] += ky * innovation
    cov[i, 0] = pxx - kx * s * kx
    cov[i, 1] = pxy - kx * s * ky
    cov[i, 2] = pyy - ky * s * ky


@kernel(inline="always")
def _sort_by_key(keys: np.ndarray, values: np.ndarray, start: int, count: int) -> None:
    """Insertion sort of keys[start:start+count] (with their values) by increasing key: small
    lists, and the order in which neighbours are summed must match the dense path."""
    for a in range(start + 1, start + count):
        k = keys[a]
        v = values[a]
        b = a - 1
        while b >= start and keys[b] > k:
            keys[b + 1] = keys[b]
            values[b + 1] = values[b]
            b -= 1
        keys[b + 1] = k
        values[b + 1] = v


@kernel
def _cell_walk(
    pos: np.ndarray,
    px: float,
    py: float,
    skip: int,
    radius: float,
    strict: bool,
    starts: np.ndarray,
    order: np.ndarray,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    out_j: np.ndarray,
    out_d2: np.ndarray,
    start: int,
) -> int:
    """Cell-list members j != skip within ``radius`` of (px, py) (``<`` if strict, else ``<=``).

    Returns their count; when ``start >= 0`` also writes their indices and squared distances
    to out_j / out_d2[start:start + count], sorted by index (so that sums over neighbours run
    in the same order as the dense path).
    """
    cx = int(math.floor((px - x0) / cell))
    cy = int(math.floor((py - y0) / cell))
    r2 = radius * radius
    count = 0
    for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
        for gx in range(max(cx - 1, 0), min(cx + 2, nx)):
            c = gx + gy * nx
            for s_ in range(starts[c], starts[c + 1]):
                j = order[s_]
                if j == skip:
                    continue
                dx = pos[j, 0] - px
                dy = pos[j, 1] - py
                d2 = dx * dx + dy * dy
                if (d2 < r2) if strict else (d2 <= r2):
                    if start >= 0:
                        out_j[start + count] = j
                        out_d2[start + count] = d2
                    count += 1
    if start >= 0:
        _sort_by_key(out_j, out_d2, start, count)
    return count


@kernel
def _channel(
    slot_anchor: np.ndarray, last_seen: np.ndarray, i: int, j: int, t: float, reset_after: float
) -> int:
    """Channel index of reading (i, j): j itself (dense, one channel per pair), or a slot.

    Slot mode (``slot_anchor`` has shape (N, S)): the slot already tracking anchor j, else a
    free slot, else the slot silent the longest (a stale channel would restart anyway; evicting
    a live one is the only way the two modes can differ, with more than S channels alive).
    """
    if slot_anchor.shape[1] == 0:
        return j
    best = -1
    oldest = np.inf
    for s_ in range(slot_anchor.shape[1]):
        a = slot_anchor[i, s_]
        if a == j:
            return s_
        seen = last_seen[i, s_] if a >= 0 else -np.inf
        if seen < oldest:
            oldest = seen
            best = s_
    slot_anchor[i, best] = j
    last_seen[i, best] = -np.inf  # a new channel starts at its first reading
    return best


def _run_chunk_impl(
    k0: int,
    k1: int,
    n_steps: int,
    dt: float,
    pose: np.ndarray,
    predicted: np.ndarray,
    integral: np.ndarray,
    velocity: np.ndarray,
    chan_value: np.ndarray,
    avt_delta: np.ndarray,
    avt_last: np.ndarray,
    last_seen: np.ndarray,
    chan_buf: np.ndarray,
    cov: np.ndarray,
    slot_anchor: np.ndarray,
    use_cells: bool,
    n_blocks: int,
    gps_from: np.ndarray,
    gps_until: np.ndarray,
    key: np.uint64,
    q_ref: np.ndarray,
    v_ref: np.ndarray,
    fp: np.ndarray,
    up: np.ndarray,
    sp: np.ndarray,
    ep: np.ndarray,
    circle_c: np.ndarray,
    circle_r: np.ndarray,
    wall_s: np.ndarray,
    wall_e: np.ndarray,
    k_rec: np.ndarray,
    row: int,
    rec_q: np.ndarray,
    rec_theta: np.ndarray,
    rec_belief: np.ndarray,
    rec_gps: np.ndarray,
    rec_mode: np.ndarray,
    rec_meas: np.ndarray,
    rec_filt: np.ndarray,
    rec_cmd: np.ndarray,
    rec_inputs: np.ndarray,
    rec_ref: np.ndarray,
) -> int:
    """Run steps k0 … k1−1 of :func:`avtflock.sim.engine.simulate`, updating the state in place.

    Dense mode (``use_cells`` False, AVT arrays (N, N), ``slot_anchor`` (N, 0)) visits all
    pairs; cell mode finds neighbours with cell lists (O(N) per step) and keeps each robot's
    range channels in S slots (channel arrays and ``slot_anchor`` (N, S)). Both visit neighbours in
    increasing index order and so compute the same sums. Noise comes from the counter-based
    generator keyed by ``key`` (avtflock.sensing.noise); reference arrays are indexed by ``k − k0``;
    samples are written at the steps in ``k_rec`` from ``row`` on (ranges only if ``rec_meas``
    has N columns). Returns the next row. At ``k == n_steps`` the step is recorded but the
    robots are not moved (as in the engine).
    """
    n = pose.shape[0]
    l_off = up[U_OFFSET]
    rk4 = up[U_RK4] > 0.5
    eps = fp[F_EPS]
    kind = int(ep[E_KIND])
    channels = kind == K_AVT or kind == K_MEAN or kind == K_MEDIAN or kind == K_KF
    position_level = kind == K_EKF or kind == K_COOPERATIVE
    refine = ep[E_REFINE] > 0.5
    gps_var = sp[S_GPS_NOISE] * sp[S_GPS_NOISE]
    unit = fp[F_UNIT] > 0.5
    pi_law = fp[F_CONTROLLER] < 0.5
    n_obs = circle_r.shape[0] + wall_s.shape[0]
    record_ranges = rec_meas.shape[2] == n
    max_anchors = int(sp[S_MAX_ANCHORS])
    reset_after = ep[E_RESET_AFTER]
    q = np.empty((n, 2))
    avail = np.empty(n, dtype=np.bool_)
    denied = np.empty(n, dtype=np.bool_)
    fix = np.empty((n, 2))
    belief = np.empty((n, 2))
    mode = np.empty(n, dtype=np.int8)
    grad = np.empty((n, 2))
    own = np.zeros((n, 2))
    command = np.empty((n, 2))
    inputs = np.empty((n, 2))
    believed_pose = np.empty((n, 3))
    odometry = np.empty((n, 2))
    partner = np.empty(n, dtype=np.bool_)  # who can be ranged to: GPS robots (+ all, coop)
    cov_prior = np.empty((n, 3))
    cap = n  # candidate buffers hold every robot: no silent truncation
    # per-robot readings of this step (for the record) and usable anchors (for eq. (18)-(20))
    n_chan = chan_value.shape[1]
    read_j = np.empty((n, max_anchors), dtype=np.int64)
    read_v = np.empty((n, max_anchors))
    n_read = np.zeros(n, dtype=np.int64)
    # scratch rows, one per block of robots handled by one thread (n_blocks: the caller's
    # thread count; 1 for the serial build)
    cand_j_t = np.empty((n_blocks, cap), dtype=np.int64)
    cand_d_t = np.empty((n_blocks, cap))
    selected_t = np.empty((n_blocks, cap), dtype=np.bool_)
    use_j_t = np.empty((n_blocks, n_chan), dtype=np.int64)
    use_v_t = np.empty((n_blocks, n_chan))
    anchors_t = np.empty((n_blocks, n_chan, 2))
    ones = np.ones(n_chan, dtype=np.bool_)
    nbr_start = np.zeros(n + 1, dtype=np.int64)
    nbr_count = np.zeros(n, dtype=np.int64)
    everyone = np.ones(n, dtype=np.bool_)
    nbr_idx = np.empty(n * (n - 1) if not use_cells else 64 * n, dtype=np.int64)
    nbr_d2 = np.empty(nbr_idx.shape[0])  # squared distances, filled alongside (cell mode)
    for k in range(k0, k1):
        c = k - k0
        t = k * dt
        for i in range(n):
            avail[i] = gps_from[i] <= t and t < gps_until[i]
            denied[i] = not avail[i]
            partner[i] = avail[i] or kind == K_COOPERATIVE
            th = pose[i, 2]
            q[i, 0] = pose[i, 0] + l_off * math.cos(th)  # eq. (14)
            q[i, 1] = pose[i, 1] + l_off * math.sin(th)
        for i in range(n):
            if avail[i]:
                gx = counter_normal(key, STREAM_GPS_X, k, i, 0) if sp[S_GPS_NOISE] > 0 else 0.0
                gy = counter_normal(key, STREAM_GPS_Y, k, i, 0) if sp[S_GPS_NOISE] > 0 else 0.0
                fix[i, 0] = q[i, 0] + sp[S_GPS_NOISE] * gx
                fix[i, 1] = q[i, 1] + sp[S_GPS_NOISE] * gy
            else:
                fix[i, 0] = np.nan
                fix[i, 1] = np.nan
        # Ranging of GPS-denied robots to their nearest partners — GPS robots, and for the
        # cooperative EKF the others after them (sensing.range_readings) — each reading into
        # its range channel (AVT §4.2 Algorithm 1, or rangefilters), none for raw / EKF.
        _, g_starts, g_order, gx0, gy0, gcell, gnx, gny = build_cells(q, partner, sp[S_MAX_RANGE])
        for block in prange(n_blocks):  # a contiguous block of robots per thread, one scratch row
            cand_j = cand_j_t[block]
            cand_d = cand_d_t[block]
            selected = selected_t[block]
            for i in range(block * n // n_blocks, (block + 1) * n // n_blocks):
                n_read[i] = 0
                if avail[i]:
                    continue
                ncand = 0
                if use_cells:
                    ncand = _cell_walk(
                        q, q[i, 0], q[i, 1], i, sp[S_MAX_RANGE], False, g_starts, g_order,
                        gx0, gy0, gcell, gnx, gny, cand_j, cand_d, 0,
                    )  # fmt: skip
                    for a in range(ncand):
                        cand_d[a] = math.sqrt(cand_d[a])
                else:
                    for j in range(n):
                        if partner[j] and j != i:
                            dx = q[j, 0] - q[i, 0]
                            dy = q[j, 1] - q[i, 1]
                            true = math.sqrt(dx * dx + dy * dy)
                            if true <= sp[S_MAX_RANGE]:
                                cand_j[ncand] = j
                                cand_d[ncand] = true
                                ncand += 1
                _select_nearest(cand_j, cand_d, ncand, max_anchors, avail, selected)
                for a in range(ncand):
                    if not selected[a]:
                        continue
                    j = cand_j[a]
                    if sp[S_DROPOUT] > 0.0 and (
                        counter_uniform(key, STREAM_DROPOUT, k, i, j) < sp[S_DROPOUT]
                    ):
                        continue
                    z = counter_normal(key, STREAM_RANGE_NOISE, k, i, j)
                    reading = max(0.0, cand_d[a] + sp[S_RANGE_NOISE] * z)
                    read_j[i, n_read[i]] = j
                    read_v[i, n_read[i]] = reading
                    n_read[i] += 1
                    if channels:
                        ch = _channel(slot_anchor, last_seen, i, j, t, reset_after)
                        _channel_step(
                            kind, chan_value, avt_delta, avt_last, chan_buf, last_seen, i, ch,
                            reading, t, ep,
                        )  # fmt: skip
        # Beliefs: GPS fix, multilateration (eq. (18)-(20)), EKF update or dead reckoning.
        if position_level:
            for i in range(n):
                cov_prior[i, 0] = cov[i, 0]
                cov_prior[i, 1] = cov[i, 1]
                cov_prior[i, 2] = cov[i, 2]
        for block in prange(n_blocks):
            use_j = use_j_t[block]
            use_v = use_v_t[block]
            anchors = anchors_t[block]
            for i in range(block * n // n_blocks, (block + 1) * n // n_blocks):
                if avail[i]:
                    belief[i, 0] = fix[i, 0]
                    belief[i, 1] = fix[i, 1]
                    mode[i] = MODE_GPS
                    if position_level:
                        cov[i, 0] = gps_var
                        cov[i, 1] = 0.0
                        cov[i, 2] = gps_var
                    continue
                m = 0
                if position_level:  # EKF (ekf.py): sequential range updates, by anchor index
                    for a in range(n_read[i]):
                        use_j[m] = read_j[i, a]
                        use_v[m] = read_v[i, a]
                        m += 1
                    _sort_by_key(use_j, use_v, 0, m)
                    belief[i, 0] = predicted[i, 0]
                    belief[i, 1] = predicted[i, 1]
                    for a in range(m):
                        j = use_j[a]
                        if avail[j]:
                            ax, ay = fix[j, 0], fix[j, 1]
                        else:
                            ax, ay = predicted[j, 0], predicted[j, 1]
                        _ekf_update_row(
                            belief, cov, i, ax, ay, cov_prior, j, not avail[j], use_v[a],
                            ep[E_EKF_R],
                        )  # fmt: skip
                    mode[i] = MODE_MULTILATERATION if m > 0 else MODE_DEAD_RECKONING
                    continue
                if not channels:
                    for a in range(n_read[i]):  # raw: this step's readings
                        use_j[m] = read_j[i, a]
                        use_v[m] = read_v[i, a]
                        m += 1
                else:  # AVT: every channel read within reset_after whose anchor still has GPS
                    for ch in range(n_chan):
                        j = ch if slot_anchor.shape[1] == 0 else slot_anchor[i, ch]
                        if j < 0 or j == i or not avail[j]:
                            continue
                        seen = last_seen[i, ch]
                        if seen > -np.inf and t - seen <= reset_after:
                            use_j[m] = j
                            use_v[m] = chan_value[i, ch]
                            m += 1
                # increasing anchor index, as the dense reference (first usable = reference)
                _sort_by_key(use_j, use_v, 0, m)
                for a in range(m):
                    anchors[a, 0] = fix[use_j[a], 0]
                    anchors[a, 1] = fix[use_j[a], 1]
                ok, bx, by = _multilaterate_row(anchors[:m], use_v[:m], ones[:m], ep[E_MAX_COND])
                if ok and refine:
                    bx, by = _refine_row(anchors, use_v, m, bx, by, ep)
                if ok:
                    belief[i, 0] = bx
                    belief[i, 1] = by
                    mode[i] = MODE_MULTILATERATION
                else:
                    belief[i, 0] = predicted[i, 0]
                    belief[i, 1] = predicted[i, 1]
                    mode[i] = MODE_DEAD_RECKONING
        # Neighbour lists on the beliefs (what robots broadcast): all others, or within r;
        # counted, then filled (both per robot, in parallel), each list sorted by index.
        _, b_starts, b_order, bx0, by0, bcell, bnx, bny = build_cells(belief, everyone, fp[F_R])
        for i in prange(n):
            if use_cells:
                nbr_count[i] = _cell_walk(
                    belief, belief[i, 0], belief[i, 1], i, fp[F_R], True, b_starts, b_order,
                    bx0, by0, bcell, bnx, bny, nbr_idx, nbr_d2, -1,
                )  # fmt: skip
            else:
                nbr_count[i] = n - 1
        for i in range(n):
            nbr_start[i + 1] = nbr_start[i] + nbr_count[i]
        if nbr_start[n] > nbr_idx.shape[0]:
            nbr_idx = np.empty(2 * nbr_start[n], dtype=np.int64)
            nbr_d2 = np.empty(2 * nbr_start[n])
        for i in prange(n):
            if use_cells:
                _cell_walk(
                    belief, belief[i, 0], belief[i, 1], i, fp[F_R], True, b_starts, b_order,
                    bx0, by0, bcell, bnx, bny, nbr_idx, nbr_d2, nbr_start[i],
                )  # fmt: skip
            else:
                e_ = nbr_start[i]
                for j in range(n):
                    if j != i:
                        nbr_idx[e_] = j
                        e_ += 1
        # α term: g_i = Σ_j φ_α(‖b_j − b_i‖_σ) n_ij (eq. (10), (21)), consensus for O-S (eq. (10)).
        qrx, qry = q_ref[c, 0], q_ref[c, 1]
        for i in prange(n):
            gx = 0.0
            gy = 0.0
            cx = 0.0
            cy = 0.0
            for e_ in range(nbr_start[i], nbr_start[i + 1]):
                j = nbr_idx[e_]
                zx = belief[j, 0] - belief[i, 0]
                zy = belief[j, 1] - belief[i, 1]
                sq = zx * zx + zy * zy
                sn = _sigma_norm_sq(sq, eps)
                f = _phi_alpha(sn, fp)
                if unit and f < 0.0 and pi_law:
                    dist = math.sqrt(sq)
                    norm = dist if dist > 0.0 else 1.0
                else:
                    norm = math.sqrt(1.0 + eps * sq)
                gx += f * zx / norm
                gy += f * zy / norm
                if not pi_law:
                    a = _bump(sn / fp[F_R_ALPHA], fp[F_H])
                    cx += a * (velocity[j, 0] - velocity[i, 0])
                    cy += a * (velocity[j, 1] - velocity[i, 1])
            if pi_law:
                grad[i, 0] = gx
                grad[i, 1] = gy
            else:
                command[i, 0] = fp[F_C1A] * gx + fp[F_C2A] * cx
                command[i, 1] = fp[F_C1A] * gy + fp[F_C2A] * cy
        if pi_law:
            # PI law, eq. (21)-(22).
            for i in prange(n):
                ix = integral[i, 0] + grad[i, 0] * dt
                iy = integral[i, 1] + grad[i, 1] * dt
                lim = fp[F_INT_LIM]
                if math.isfinite(lim):
                    norm = math.sqrt(ix * ix + iy * iy)
                    scale = min(1.0, lim / max(norm, 1e-300))
                    ix *= scale
                    iy *= scale
                integral[i, 0] = ix
                integral[i, 1] = iy
                command[i, 0] = fp[F_KP_A] * grad[i, 0] + fp[F_KI_A] * ix
                command[i, 1] = fp[F_KP_A] * grad[i, 1] + fp[F_KI_A] * iy
            if n_obs > 0:
                for i in prange(n):
                    own[i, 0], own[i, 1] = _obstacle_own_row(
                        belief, i, fp, circle_c, circle_r, wall_s, wall_e
                    )
                share = fp[F_SHARE] > 0.5
                r2 = fp[F_R] * fp[F_R]
                for i in prange(n):
                    bx = own[i, 0]
                    by = own[i, 1]
                    if share:
                        for e_ in range(nbr_start[i], nbr_start[i + 1]):
                            j = nbr_idx[e_]
                            zx = belief[j, 0] - belief[i, 0]
                            zy = belief[j, 1] - belief[i, 1]
                            if zx * zx + zy * zy < r2:
                                bx += own[j, 0]
                                by += own[j, 1]
                    command[i, 0] += fp[F_KP_B] * bx
                    command[i, 1] += fp[F_KP_B] * by
            for i in prange(n):
                gx = fp[F_KP_G] * (belief[i, 0] - qrx)
                gy = fp[F_KP_G] * (belief[i, 1] - qry)
                command[i, 0] -= min(max(gx, -fp[F_NAV_X]), fp[F_NAV_X])
                command[i, 1] -= min(max(gy, -fp[F_NAV_Y]), fp[F_NAV_Y])
        else:
            _olfati_saber_rest(
                belief,
                velocity,
                fp,
                circle_c,
                circle_r,
                wall_s,
                wall_e,
                qrx,
                qry,
                v_ref[c, 0],
                v_ref[c, 1],
                dt,
                command,
            )
        # Unicycle inputs [v, ω] = Λ⁻¹(θ) u (eq. (16)), saturated.
        for i in prange(n):
            th = pose[i, 2]
            co = math.cos(th)
            si = math.sin(th)
            v = co * command[i, 0] + si * command[i, 1]
            w = (co * command[i, 1] - si * command[i, 0]) / l_off
            inputs[i, 0] = min(max(v, -up[U_SPEED_MAX]), up[U_SPEED_MAX])
            inputs[i, 1] = min(max(w, -up[U_OMEGA_MAX]), up[U_OMEGA_MAX])
        if row < k_rec.shape[0] and k == k_rec[row]:
            for i in range(n):
                rec_q[row, i, 0] = q[i, 0]
                rec_q[row, i, 1] = q[i, 1]
                rec_theta[row, i] = pose[i, 2]
                rec_belief[row, i, 0] = belief[i, 0]
                rec_belief[row, i, 1] = belief[i, 1]
                rec_gps[row, i] = avail[i]
                rec_mode[row, i] = mode[i]
                rec_cmd[row, i, 0] = command[i, 0]
                rec_cmd[row, i, 1] = command[i, 1]
                rec_inputs[row, i, 0] = inputs[i, 0]
                rec_inputs[row, i, 1] = inputs[i, 1]
                if record_ranges:
                    for j in range(n):
                        rec_meas[row, i, j] = np.nan
                        rec_filt[row, i, j] = np.nan
                    for a in range(n_read[i]):
                        j = read_j[i, a]
                        rec_meas[row, i, j] = read_v[i, a]
                        if kind == K_RAW:
                            rec_filt[row, i, j] = read_v[i, a]
                        elif position_level:  # the range the estimate implies
                            ax = fix[j, 0] if avail[j] else predicted[j, 0]
                            ay = fix[j, 1] if avail[j] else predicted[j, 1]
                            rec_filt[row, i, j] = math.hypot(belief[i, 0] - ax, belief[i, 1] - ay)
            if record_ranges and channels:
                for i in range(n):
                    if avail[i]:
                        continue
                    for ch in range(n_chan):
                        j = ch if slot_anchor.shape[1] == 0 else slot_anchor[i, ch]
                        if j < 0 or j == i or not avail[j]:
                            continue
                        seen = last_seen[i, ch]
                        if seen > -np.inf and t - seen <= reset_after:
                            rec_filt[row, i, j] = chan_value[i, ch]
            rec_ref[row, 0] = qrx
            rec_ref[row, 1] = qry
            row += 1
        if k == n_steps:
            break
        # Dead reckoning with the robot's own motion model; then the true motion (eq. (13)).
        # Dead reckoning integrates the measured inputs (odometry: applied + noise).
        for i in range(n):
            believed_pose[i, 0] = pose[i, 0] + belief[i, 0] - q[i, 0]
            believed_pose[i, 1] = pose[i, 1] + belief[i, 1] - q[i, 1]
            believed_pose[i, 2] = pose[i, 2]
            odometry[i, 0] = inputs[i, 0]
            odometry[i, 1] = inputs[i, 1]
            if sp[S_ODO_V] > 0.0:
                odometry[i, 0] += sp[S_ODO_V] * counter_normal(key, STREAM_ODOMETRY, k, i, 0)
            if sp[S_ODO_W] > 0.0:
                odometry[i, 1] += sp[S_ODO_W] * counter_normal(key, STREAM_ODOMETRY, k, i, 1)
        for i in prange(n):
            _integrate_row(believed_pose, odometry, i, dt, rk4)
        for i in range(n):
            predicted[i, 0] = believed_pose[i, 0] + l_off * math.cos(believed_pose[i, 2])
            predicted[i, 1] = believed_pose[i, 1] + l_off * math.sin(believed_pose[i, 2])
        if position_level:  # EKF covariance prediction, ekf.ekf_predict_covariance
            sv = ep[E_EKF_ODO_V] * ep[E_EKF_ODO_V]
            sw = (l_off * ep[E_EKF_ODO_W]) ** 2
            for i in range(n):
                co = math.cos(pose[i, 2])
                si = math.sin(pose[i, 2])
                cov[i, 0] += dt * dt * (co * co * sv + si * si * sw) + ep[E_EKF_Q] * dt
                cov[i, 1] += dt * dt * co * si * (sv - sw)
                cov[i, 2] += dt * dt * (si * si * sv + co * co * sw) + ep[E_EKF_Q] * dt
        for i in prange(n):
            _integrate_row(pose, inputs, i, dt, rk4)
        if not pi_law:
            for i in range(n):
                velocity[i, 0] = command[i, 0]
                velocity[i, 1] = command[i, 1]
    return row


# Two builds of one loop under different names: numba's cache is keyed by the name, so
# each would otherwise load the other's machine code (avtflock._jit).
run_chunk = kernel(_run_chunk_impl, name="run_chunk_serial")
"""Serial build of the step loop (``prange`` runs as ``range``): small swarms."""
run_chunk_parallel = kernel(_run_chunk_impl, name="run_chunk_parallel", parallel=True)
"""Multi-threaded build: the per-robot loops run on all cores (same numbers: no robot writes
another's state, and each robot's sums keep their order)."""


@kernel
def _olfati_saber_rest(
    belief: np.ndarray,
    velocity: np.ndarray,
    fp: np.ndarray,
    circle_c: np.ndarray,
    circle_r: np.ndarray,
    wall_s: np.ndarray,
    wall_e: np.ndarray,
    qrx: float,
    qry: float,
    vrx: float,
    vry: float,
    dt: float,
    command: np.ndarray,
) -> None:
    """Finish Olfati-Saber's law (eq. (11)-(12)) on top of the α terms already in ``command``,
    integrate it into a commanded velocity and limit the speed (as flocking.flocking_command)."""
    n = belief.shape[0]
    eps = fp[F_EPS]
    n_circ = circle_r.shape[0]
    n_wall = wall_s.shape[0]
    r_obs2 = fp[F_R_OBS] * fp[F_R_OBS]
    for i in range(n):
        ax = command[i, 0]
        ay = command[i, 1]
        px, py = velocity[i, 0], velocity[i, 1]
        for k in range(n_circ + n_wall):
            if k < n_circ:
                rx = belief[i, 0] - circle_c[k, 0]
                ry = belief[i, 1] - circle_c[k, 1]
                dist = max(math.sqrt(rx * rx + ry * ry), 1e-12)
                mu = circle_r[k] / dist
                bx = mu * belief[i, 0] + (1.0 - mu) * circle_c[k, 0]
                by = mu * belief[i, 1] + (1.0 - mu) * circle_c[k, 1]
                zx = bx - belief[i, 0]
                zy = by - belief[i, 1]
                if rx * rx + ry * ry < circle_r[k] * circle_r[k]:
                    zx, zy = -zx, -zy
                nx, ny = rx / dist, ry / dist
                pa = nx * px + ny * py
                vbx = mu * (px - pa * nx)
                vby = mu * (py - pa * ny)
            else:
                w = k - n_circ
                sx = wall_e[w, 0] - wall_s[w, 0]
                sy = wall_e[w, 1] - wall_s[w, 1]
                tt = ((belief[i, 0] - wall_s[w, 0]) * sx + (belief[i, 1] - wall_s[w, 1]) * sy) / (
                    sx * sx + sy * sy
                )
                interior = 1.0 if (tt > 0.0 and tt < 1.0) else 0.0
                tc = min(max(tt, 0.0), 1.0)
                zx = wall_s[w, 0] + tc * sx - belief[i, 0]
                zy = wall_s[w, 1] + tc * sy - belief[i, 1]
                sl = math.sqrt(sx * sx + sy * sy)
                tx, ty = sx / sl, sy / sl
                pt = interior * (px * tx + py * ty)
                vbx, vby = pt * tx, pt * ty
            sq = zx * zx + zy * zy
            if not sq < r_obs2:
                continue
            sn = _sigma_norm_sq(sq, eps)
            f = _phi_beta(sn, fp)
            norm = math.sqrt(1.0 + eps * sq)
            bik = _bump(sn / fp[F_D_BETA], fp[F_H])
            ax += fp[F_C1B] * f * zx / norm + fp[F_C2B] * bik * (vbx - px)
            ay += fp[F_C1B] * f * zy / norm + fp[F_C2B] * bik * (vby - py)
        ax -= fp[F_C1G] * (belief[i, 0] - qrx) + fp[F_C2G] * (px - vrx)
        ay -= fp[F_C1G] * (belief[i, 1] - qry) + fp[F_C2G] * (py - vry)
        vx = px + ax * dt
        vy = py + ay * dt
        speed = math.sqrt(vx * vx + vy * vy)
        scale = min(1.0, fp[F_SPEED_LIM] / max(speed, 1e-300))
        command[i, 0] = vx * scale
        command[i, 1] = vy * scale


# ---------------------------------------------------------------------------------------------
# Neighbour-list path for large swarms: cell lists instead of all pairs, range channels in slots.
# ---------------------------------------------------------------------------------------------


@kernel
def build_cells(
    pos: np.ndarray, members: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, float, int, int]:
    """Cell list of the robots flagged in ``members`` (counting sort into square cells).

    Cells are at least ``radius`` wide, so all neighbours within ``radius`` of a point are in
    its cell or the 8 around it; the grid is kept to O(N) cells by widening cells if the
    swarm is spread out. Returns (cell_of (N,), starts (n_cells + 1,), order, x0, y0, cell,
    nx, ny); robots not in ``members`` have cell_of = -1.
    """
    n = pos.shape[0]
    x0 = np.inf
    y0 = np.inf
    x1 = -np.inf
    y1 = -np.inf
    m = 0
    for i in range(n):
        if members[i]:
            m += 1
            x0 = min(x0, pos[i, 0])
            y0 = min(y0, pos[i, 1])
            x1 = max(x1, pos[i, 0])
            y1 = max(y1, pos[i, 1])
    if m == 0:
        x0 = y0 = x1 = y1 = 0.0
    cell = max(radius, 1e-9)
    ext = max(x1 - x0, y1 - y0)
    cell = max(cell, ext / math.sqrt(4.0 * max(m, 1)))
    nx = int((x1 - x0) / cell) + 1
    ny = int((y1 - y0) / cell) + 1
    cell_of = np.full(n, -1, dtype=np.int64)
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        if members[i]:
            cx = min(int((pos[i, 0] - x0) / cell), nx - 1)
            cy = min(int((pos[i, 1] - y0) / cell), ny - 1)
            c = cx + cy * nx
            cell_of[i] = c
            counts[c + 1] += 1
    starts = np.cumsum(counts)
    fill = starts[:-1].copy()
    order = np.empty(m, dtype=np.int64)
    for i in range(n):
        c = cell_of[i]
        if c >= 0:
            order[fill[c]] = i
            fill[c] += 1
    return cell_of, starts, order, x0, y0, cell, nx, ny
