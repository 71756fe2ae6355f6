"""The engine's per-step pipeline compiled with numba: the fast path of :func:`avtflock.simulate`.

This module is a second implementation of the same equations as the reference NumPy kernels
(geometry, AVT, sensing, multilateration, flocking, unicycle), fused into one loop over a chunk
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
from numba import njit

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
S_RANGE_NOISE, S_MAX_RANGE, S_DROPOUT, S_GPS_NOISE, S_MAX_ANCHORS = range(5)
N_S = 5
# Estimator parameters.
(
    E_AVT,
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
) = range(11)
N_E = 11
NO_FEEDBACK = 2
MODE_GPS, MODE_MULTILATERATION, MODE_DEAD_RECKONING = 0, 1, 2
# Counter-based noise: the numba twin of avtflock.noise (same constants and streams).
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX_2 = np.uint64(0x94D049BB133111EB)
STREAM_RANGE_NOISE, STREAM_DROPOUT, STREAM_GPS_X, STREAM_GPS_Y = 0, 2, 3, 5


@njit(cache=True, inline="always")
def _mix64(z: np.uint64) -> np.uint64:
    """SplitMix64 finaliser (noise._mix)."""
    z = z ^ (z >> np.uint64(30))
    z = z * _MIX_1
    z = z ^ (z >> np.uint64(27))
    z = z * _MIX_2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def counter_uniform(key: np.uint64, stream: int, step: int, i: int, j: int) -> float:
    """Uniform in [0, 1) for (key, stream, step, i, j): noise.counter_uniform."""
    h = _mix64(key ^ (np.uint64(stream) * _GOLDEN))
    h = _mix64(h + np.uint64(step) * _GOLDEN)
    h = _mix64(h + np.uint64(i) * _GOLDEN)
    h = _mix64(h + np.uint64(j) * _GOLDEN)
    return float(h >> np.uint64(11)) / 9007199254740992.0


@njit(cache=True)
def counter_normal(key: np.uint64, stream: int, step: int, i: int, j: int) -> float:
    """Standard normal (Box–Muller on streams ``stream``, ``stream + 1``): noise.counter_normal."""
    u1 = counter_uniform(key, stream, step, i, j)
    u2 = counter_uniform(key, stream + 1, step, i, j)
    return math.sqrt(-2.0 * math.log1p(-u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True, inline="always")
def _bump(z: float, h: float) -> float:
    """ρ_h(z), eq. (5)."""
    if z < 0.0:
        return 0.0
    x = (z - h) / (1.0 - h)
    x = min(max(x, 0.0), 1.0)
    return 0.5 * (1.0 + math.cos(math.pi * x))


@njit(cache=True, inline="always")
def _sigma_1(z: float) -> float:
    """σ₁(z) = z/√(1+z²)."""
    return z / math.sqrt(1.0 + z * z)


@njit(cache=True, inline="always")
def _sigma_norm_sq(sq: float, eps: float) -> float:
    """‖z‖_σ from ‖z‖² (§3.2), in the cancellation-free form of geometry.sigma_norm."""
    return sq / (math.sqrt(1.0 + eps * sq) + 1.0)


@njit(cache=True, inline="always")
def _phi_alpha(z: float, fp: np.ndarray) -> float:
    """φ_α(z) = ρ_h(z/r_α) φ(z − d_α), Olfati-Saber (2006) eq. (15)-(16)."""
    a, b = fp[F_A], fp[F_B]
    c = abs(a - b) / math.sqrt(4.0 * a * b)
    phi = 0.5 * ((a + b) * _sigma_1(z - fp[F_D_ALPHA] + c) + (a - b))
    return _bump(z / fp[F_R_ALPHA], fp[F_H]) * phi


@njit(cache=True, inline="always")
def _phi_beta(z: float, fp: np.ndarray) -> float:
    """φ_β(z) = ρ_h(z/d_β)(σ₁(z − d_β) − 1), eq. (11) list."""
    return _bump(z / fp[F_D_BETA], fp[F_H]) * (_sigma_1(z - fp[F_D_BETA]) - 1.0)


@njit(cache=True)
def _obstacle_own_term(
    q: np.ndarray,
    fp: np.ndarray,
    circle_c: np.ndarray,
    circle_r: np.ndarray,
    wall_s: np.ndarray,
    wall_e: np.ndarray,
    out_grad: np.ndarray,
) -> None:
    """Σ_k φ_β(‖q̂_ik − q_i‖_σ) n̂_ik per robot into out_grad (N, 2) (eq. (6)-(8), (21))."""
    n = q.shape[0]
    eps = fp[F_EPS]
    unit = fp[F_UNIT] > 0.5
    r_obs2 = fp[F_R_OBS] * fp[F_R_OBS]
    n_circ = circle_r.shape[0]
    n_wall = wall_s.shape[0]
    for i in range(n):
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
        out_grad[i, 0] = gx
        out_grad[i, 1] = gy


@njit(cache=True)
def _multilaterate_row(
    anchors: np.ndarray, ranges: np.ndarray, usable: np.ndarray, max_cond: float
) -> tuple[bool, float, float]:
    """Least-squares multilateration of one robot, eq. (18)-(20) with NOTES.md's sign fix.

    Coordinates are shifted to the first usable anchor; solved through the SVD of X, with the
    condition-number check of multilateration.multilaterate.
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
    x = np.empty((count - 1, 2))
    y = np.empty(count - 1)
    d_ref2 = ranges[ref] * ranges[ref]
    row = 0
    for j in range(m):
        if usable[j] and j != ref:
            sx = anchors[j, 0] - anchors[ref, 0]
            sy = anchors[j, 1] - anchors[ref, 1]
            x[row, 0] = -2.0 * sx
            x[row, 1] = -2.0 * sy
            y[row] = -d_ref2 - (sx * sx + sy * sy) + ranges[j] * ranges[j]
            row += 1
    u, s, vt = np.linalg.svd(x, full_matrices=False)
    if not s[1] > 0.0 or s[0] / s[1] > max_cond:
        return False, np.nan, np.nan
    c0 = 0.0
    c1 = 0.0
    for r in range(count - 1):
        c0 += u[r, 0] * y[r]
        c1 += u[r, 1] * y[r]
    c0 /= s[0]
    c1 /= s[1]
    bx = vt[0, 0] * c0 + vt[1, 0] * c1
    by = vt[0, 1] * c0 + vt[1, 1] * c1
    return True, bx + anchors[ref, 0], by + anchors[ref, 1]


@njit(cache=True, inline="always")
def _rhs(x: float, y: float, th: float, v: float, w: float) -> tuple[float, float, float]:
    """Unicycle kinematics, eq. (13)."""
    return v * math.cos(th), v * math.sin(th), w


@njit(cache=True)
def _integrate(pose: np.ndarray, inputs: np.ndarray, dt: float, rk4: bool) -> None:
    """One fixed step of eq. (13) with inputs held (Euler or RK4), in place on pose (N, 3)."""
    for i in range(pose.shape[0]):
        x, y, th = pose[i, 0], pose[i, 1], pose[i, 2]
        v, w = inputs[i, 0], inputs[i, 1]
        if not rk4:
            dx, dy, dth = _rhs(x, y, th, v, w)
            pose[i, 0] = x + dt * dx
            pose[i, 1] = y + dt * dy
            pose[i, 2] = th + dt * dth
            continue
        k1x, k1y, k1t = _rhs(x, y, th, v, w)
        k2x, k2y, k2t = _rhs(x + 0.5 * dt * k1x, y + 0.5 * dt * k1y, th + 0.5 * dt * k1t, v, w)
        k3x, k3y, k3t = _rhs(x + 0.5 * dt * k2x, y + 0.5 * dt * k2y, th + 0.5 * dt * k2t, v, w)
        k4x, k4y, k4t = _rhs(x + dt * k3x, y + dt * k3y, th + dt * k3t, v, w)
        pose[i, 0] = x + (dt / 6.0) * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        pose[i, 1] = y + (dt / 6.0) * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
        pose[i, 2] = th + (dt / 6.0) * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)


@njit(cache=True)
def _select_nearest(
    cand_j: np.ndarray, cand_d: np.ndarray, ncand: int, max_anchors: int, selected: np.ndarray
) -> None:
    """Mark the max_anchors nearest candidates (ties by index), as sensing.range_readings."""
    for a in range(ncand):
        if ncand <= max_anchors:
            selected[a] = True
            continue
        rank = 0
        for b in range(ncand):
            if cand_d[b] < cand_d[a] or (cand_d[b] == cand_d[a] and cand_j[b] < cand_j[a]):
                rank += 1
        selected[a] = rank < max_anchors


@njit(cache=True)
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


@njit(cache=True)
def run_chunk(
    k0: int,
    k1: int,
    n_steps: int,
    dt: float,
    pose: np.ndarray,
    predicted: np.ndarray,
    integral: np.ndarray,
    velocity: np.ndarray,
    avt_value: np.ndarray,
    avt_delta: np.ndarray,
    avt_last: np.ndarray,
    last_seen: np.ndarray,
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
    """Run steps k0 … k1−1 of :func:`avtflock.engine.simulate`, updating the state in place.

    Noise comes from the counter-based generator keyed by ``key`` (see avtflock.noise); the
    reference arrays are indexed by ``k − k0``; recorded samples are written at
    the steps listed in ``k_rec`` starting at ``row``. Returns the next row. At
    ``k == n_steps`` the step is recorded but the robots are not moved (as in the engine).
    """
    n = pose.shape[0]
    l_off = up[U_OFFSET]
    rk4 = up[U_RK4] > 0.5
    eps = fp[F_EPS]
    use_avt = ep[E_AVT] > 0.5
    unit = fp[F_UNIT] > 0.5
    pi_law = fp[F_CONTROLLER] < 0.5
    n_obs = circle_r.shape[0] + wall_s.shape[0]
    q = np.empty((n, 2))
    avail = np.empty(n, dtype=np.bool_)
    fix = np.empty((n, 2))
    measured = np.empty((n, n))
    filtered = np.empty((n, n))
    usable = np.zeros((n, n), dtype=np.bool_)
    belief = np.empty((n, 2))
    mode = np.empty(n, dtype=np.int8)
    grad = np.empty((n, 2))
    own = np.zeros((n, 2))
    command = np.empty((n, 2))
    inputs = np.empty((n, 2))
    believed_pose = np.empty((n, 3))
    cand_j = np.empty(n, dtype=np.int64)
    cand_d = np.empty(n)
    selected = np.empty(n, dtype=np.bool_)
    for k in range(k0, k1):
        c = k - k0
        t = k * dt
        for i in range(n):
            avail[i] = gps_from[i] <= t and t < gps_until[i]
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
        # Ranging of GPS-denied robots to their nearest GPS robots, then AVT or raw (§4.2).
        for i in range(n):
            ncand = 0
            if not avail[i]:
                for j in range(n):
                    if avail[j] and j != i:
                        dx = q[j, 0] - q[i, 0]
                        dy = q[j, 1] - q[i, 1]
                        true = math.sqrt(dx * dx + dy * dy)
                        if true <= sp[S_MAX_RANGE]:
                            cand_j[ncand] = j
                            cand_d[ncand] = true
                            ncand += 1
            _select_nearest(cand_j, cand_d, ncand, int(sp[S_MAX_ANCHORS]), selected)
            for j in range(n):
                measured[i, j] = np.nan
            for c_ in range(ncand):
                if selected[c_]:
                    j = cand_j[c_]
                    if sp[S_DROPOUT] == 0.0 or (
                        counter_uniform(key, STREAM_DROPOUT, k, i, j) >= sp[S_DROPOUT]
                    ):
                        z = counter_normal(key, STREAM_RANGE_NOISE, k, i, j)
                        measured[i, j] = max(0.0, cand_d[c_] + sp[S_RANGE_NOISE] * z)
            for j in range(n):
                requested = (not avail[i]) and avail[j] and i != j
                valid = not np.isnan(measured[i, j])
                if not use_avt:
                    usable[i, j] = valid
                    filtered[i, j] = measured[i, j]
                    continue
                if valid:
                    _avt_channel_step(
                        avt_value, avt_delta, avt_last, last_seen, i, j, measured[i, j], t, ep
                    )
                usable[i, j] = (
                    requested
                    and last_seen[i, j] > -np.inf
                    and t - last_seen[i, j] <= ep[E_RESET_AFTER]
                )
                filtered[i, j] = avt_value[i, j] if usable[i, j] else np.nan
        # Beliefs: GPS fix, multilateration (eq. (18)-(20)) or dead reckoning.
        for i in range(n):
            if avail[i]:
                belief[i, 0] = fix[i, 0]
                belief[i, 1] = fix[i, 1]
                mode[i] = MODE_GPS
                continue
            ok, bx, by = _multilaterate_row(fix, filtered[i], usable[i], ep[E_MAX_COND])
            if ok:
                belief[i, 0] = bx
                belief[i, 1] = by
                mode[i] = MODE_MULTILATERATION
            else:
                belief[i, 0] = predicted[i, 0]
                belief[i, 1] = predicted[i, 1]
                mode[i] = MODE_DEAD_RECKONING
        # α term: g_i = Σ_j φ_α(‖b_j − b_i‖_σ) n_ij (eq. (10), (21)), consensus for O-S (eq. (10)).
        qrx, qry = q_ref[c, 0], q_ref[c, 1]
        for i in range(n):
            gx = 0.0
            gy = 0.0
            cx = 0.0
            cy = 0.0
            for j in range(n):
                if j == i:
                    continue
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
            for i in range(n):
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
                _obstacle_own_term(belief, fp, circle_c, circle_r, wall_s, wall_e, own)
                share = fp[F_SHARE] > 0.5
                r2 = fp[F_R] * fp[F_R]
                for i in range(n):
                    bx = own[i, 0]
                    by = own[i, 1]
                    if share:
                        for j in range(n):
                            if j == i:
                                continue
                            zx = belief[j, 0] - belief[i, 0]
                            zy = belief[j, 1] - belief[i, 1]
                            if zx * zx + zy * zy < r2:
                                bx += own[j, 0]
                                by += own[j, 1]
                    command[i, 0] += fp[F_KP_B] * bx
                    command[i, 1] += fp[F_KP_B] * by
            for i in range(n):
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
        for i in range(n):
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
                for j in range(n):
                    rec_meas[row, i, j] = measured[i, j]
                    rec_filt[row, i, j] = filtered[i, j]
                rec_cmd[row, i, 0] = command[i, 0]
                rec_cmd[row, i, 1] = command[i, 1]
                rec_inputs[row, i, 0] = inputs[i, 0]
                rec_inputs[row, i, 1] = inputs[i, 1]
            rec_ref[row, 0] = qrx
            rec_ref[row, 1] = qry
            row += 1
        if k == n_steps:
            break
        # Dead reckoning with the robot's own motion model; then the true motion (eq. (13)).
        for i in range(n):
            believed_pose[i, 0] = pose[i, 0] + belief[i, 0] - q[i, 0]
            believed_pose[i, 1] = pose[i, 1] + belief[i, 1] - q[i, 1]
            believed_pose[i, 2] = pose[i, 2]
        _integrate(believed_pose, inputs, dt, rk4)
        for i in range(n):
            predicted[i, 0] = believed_pose[i, 0] + l_off * math.cos(believed_pose[i, 2])
            predicted[i, 1] = believed_pose[i, 1] + l_off * math.sin(believed_pose[i, 2])
        _integrate(pose, inputs, dt, rk4)
        if not pi_law:
            for i in range(n):
                velocity[i, 0] = command[i, 0]
                velocity[i, 1] = command[i, 1]
    return row


@njit(cache=True)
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
