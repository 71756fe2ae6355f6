"""A straightforward dense NumPy implementation of one avtflock step: the benchmark's baseline.

This is the step written the way most published flocking code is written: every step builds
full ``(N, N)`` pair matrices (displacements, distances, σ-norms, φ_α, unit vectors), draws a
full ``(N, N)`` block of range noise, runs the Adaptive Value Tracker over an ``(N, N)``
channel matrix with ``np.where``, multilaterates by a Python loop over the GPS-denied robots
calling :func:`numpy.linalg.lstsq`, then maps the PI command through Λ⁻¹(θ) and takes an
Euler step. Nothing is preallocated, fused or restricted to neighbours.

It does the same physics per step as :func:`avtflock.simulate` (same robots, sensing
— each GPS-denied robot ranges its ``max_anchors`` nearest GPS robots in range —, AVT/raw
estimation, multilateration, dead reckoning, PI flocking law eq. (21)-(22), obstacle
β-terms, unicycle eq. (13)-(17)), with its own noise draws; with zero noise it follows the
engine's trajectory to rounding (``tests/test_benchmarks_smoke.py``). Only the paper's PI law
is implemented (the Olfati-Saber law raises ``NotImplementedError``).

Equations: seed paper eq. (1)-(22) and Algorithm 1, with the corrections of NOTES.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from avtflock.sim.engine import initial_poses, resolve_gps_schedule
from avtflock.sim.scenario import Scenario

# ---- The equations as dense NumPy code (the comparator's own, as published code has them;
# avtflock's single implementation is the compiled kernels of avtflock.model).


def sigma_norm_of_distance_sq(sq, eps):
    """σ-norm from ‖z‖² (§3.2), element-wise."""
    return sq / (np.sqrt(1.0 + eps * sq) + 1.0)


def _bump(z, h):
    fall = 0.5 * (1.0 + np.cos(np.pi * np.clip((z - h) / (1.0 - h), 0.0, 1.0)))
    return np.where(z < 0.0, 0.0, fall)


def _sigma_1(z):
    return z / np.sqrt(1.0 + z * z)


def phi_alpha(z, *, r_alpha, d_alpha, h, a, b):
    """φ_α(z) = ρ_h(z/r_α) φ(z − d_α) (Olfati-Saber 2006 eq. (16)), element-wise."""
    c = abs(a - b) / np.sqrt(4.0 * a * b)
    return _bump(z / r_alpha, h) * 0.5 * ((a + b) * _sigma_1(z - d_alpha + c) + (a - b))


def phi_beta(z, *, d_beta, h):
    """φ_β(z) = ρ_h(z/d_β)(σ₁(z − d_β) − 1), element-wise."""
    return _bump(z / d_beta, h) * (_sigma_1(z - d_beta) - 1.0)


def project_on_obstacles(obstacles, q):
    """β-agents (N, K + W, 2): closest points of circles (μ q + (1 − μ) y) and walls."""
    c = obstacles.circle_centers
    rel = q[:, None, :] - c[None, :, :]
    dist = np.linalg.norm(rel, axis=-1)
    mu = obstacles.circle_radii[None, :] / np.maximum(dist, 1e-12)
    circ = mu[..., None] * q[:, None, :] + (1.0 - mu[..., None]) * c[None, :, :]
    s, e = obstacles.wall_starts, obstacles.wall_ends
    seg = e - s
    t = np.einsum("nwk,wk->nw", q[:, None, :] - s[None], seg) / np.einsum("wk,wk->w", seg, seg)
    wall = s[None] + np.clip(t, 0.0, 1.0)[..., None] * seg[None]
    return np.concatenate([circ, wall], axis=1)


def inside_obstacles(obstacles, q):
    """(N, K + W) bool: inside a circle (walls have no inside)."""
    rel = q[:, None, :] - obstacles.circle_centers[None, :, :]
    inside = np.einsum("nkj,nkj->nk", rel, rel) < obstacles.circle_radii[None, :] ** 2
    walls = np.zeros((q.shape[0], obstacles.wall_starts.shape[0]), bool)
    return np.concatenate([inside, walls], 1)


def _rhs(pose, inputs):
    out = np.empty_like(pose)
    out[:, 0] = inputs[:, 0] * np.cos(pose[:, 2])
    out[:, 1] = inputs[:, 0] * np.sin(pose[:, 2])
    out[:, 2] = inputs[:, 1]
    return out


def integrate_pose(pose, inputs, dt, integrator):
    """One step of eq. (13), Euler or RK4, inputs held."""
    if integrator == "euler":
        return pose + dt * _rhs(pose, inputs)
    k1 = _rhs(pose, inputs)
    k2 = _rhs(pose + 0.5 * dt * k1, inputs)
    k3 = _rhs(pose + 0.5 * dt * k2, inputs)
    k4 = _rhs(pose + dt * k3, inputs)
    return pose + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


# "No previous feedback" code of an AVT channel (never equal to ±1 or 0).
_NONE = 2


@dataclass
class BaselineResult:
    """What :func:`simulate_baseline` ran and where it ended."""

    wall_time_s: float  # the stepping loop only (setup excluded)
    n_steps: int
    initial_pose: np.ndarray  # (N, 3)
    pose: np.ndarray  # (N, 3) after n_steps
    belief: np.ndarray  # (N, 2) beliefs used by the last step's controller
    q_ref: np.ndarray  # (2,) reference point at the last step


def _setup(scenario: Scenario, seed: int):
    """Initial poses and GPS schedule as the engine draws them for this seed (same streams)."""
    init_ss, events_ss = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(init_ss)
    pose = initial_poses(scenario.robots.initial, scenario.robots.count, rng, scenario.obstacles)
    return pose, resolve_gps_schedule(scenario, np.random.default_rng(events_ss))


def simulate_baseline(
    scenario: Scenario,
    seed: int = 0,
    n_steps: int | None = None,
) -> BaselineResult:
    """Run ``n_steps`` steps (default: the whole scenario) of the dense NumPy baseline."""
    if scenario.flocking.controller != "pi":
        raise NotImplementedError("the dense baseline implements the PI flocking law only")
    n = scenario.robots.count
    dt = scenario.simulation.dt
    n_steps = scenario.n_steps if n_steps is None else int(n_steps)
    f = scenario.flocking
    g = f.pi
    uni = scenario.robots
    rs = scenario.sensors.range
    est = scenario.estimator
    avt = est.avt
    obstacles = scenario.obstacles
    l_off = uni.offset
    use_avt = est.kind == "avt"
    v_min, v_max = 0.0, rs.max_range + 6.0 * rs.noise_std
    nav_lim = np.asarray(g.nav_limit, dtype=float)

    # Own noise streams (children 2-4; 0 and 1 are the engine's placement and GPS events).
    _, _, range_ss, drop_ss, gps_ss = np.random.SeedSequence(seed).spawn(5)
    rng_range = np.random.default_rng(range_ss)
    rng_drop = np.random.default_rng(drop_ss)
    rng_gps = np.random.default_rng(gps_ss)

    pose0, sched = _setup(scenario, seed)
    pose = np.array(pose0, dtype=float)
    predicted = pose[:, :2] + l_off * np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])
    integral = np.zeros((n, 2))
    value = np.zeros((n, n))
    delta = np.full((n, n), avt.delta_min)
    last = np.full((n, n), _NONE)
    last_seen = np.full((n, n), -np.inf)
    belief = predicted.copy()
    q_ref = np.zeros(2)

    start = time.perf_counter()
    for k in range(n_steps):
        t = k * dt
        q_ref, _ = scenario.reference.evaluate(t)
        avail = sched.available(t)

        # Offset points (eq. (14)) and GPS fixes.
        heading = np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])
        q = pose[:, :2] + l_off * heading
        fix = q + scenario.sensors.gps.noise_std * rng_gps.standard_normal((n, 2))

        # Ranges: full (N, N) distance matrix and noise block, GPS-denied rows to GPS columns.
        diff = q[None, :, :] - q[:, None, :]
        true = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        reading = np.maximum(0.0, true + rs.noise_std * rng_range.standard_normal((n, n)))
        u_drop = rng_drop.random((n, n))
        requested = np.logical_and(~avail[:, None], avail[None, :])
        np.fill_diagonal(requested, False)
        candidate = requested & (true <= rs.max_range)
        denied = np.flatnonzero(~avail)
        if n > rs.max_anchors and denied.size:
            # Each GPS-denied robot ranges its max_anchors nearest candidates (ties by index).
            rows = np.where(candidate[denied], true[denied], np.inf)
            order = np.argsort(rows, axis=1, kind="stable")
            keep = np.zeros_like(rows, dtype=bool)
            np.put_along_axis(keep, order[:, : rs.max_anchors], True, axis=1)
            candidate[denied] &= keep
        valid = candidate & (u_drop >= rs.dropout)
        measured = np.where(valid, reading, np.nan)

        # AVT (Algorithm 1) on every channel of the (N, N) matrix.
        if use_avt:
            restart = valid & (np.isneginf(last_seen) | (t - last_seen > est.reset_after))
            track = valid & ~restart
            err = value - reading
            fb = np.where(err < -avt.tolerance, 1, np.where(err > avt.tolerance, -1, 0))
            grow = (fb != 0) & ((last == fb) | ((last == 0) & avt.boost_after_preserve))
            shrink = (fb == 0) | (last == -fb)
            step = delta * np.where(grow, avt.increase_factor, 1.0)
            step = step / np.where(shrink, avt.decrease_factor, 1.0)
            step = np.clip(step, avt.delta_min, avt.delta_max)
            moved = np.clip(value + fb * step, v_min, v_max)
            value = np.where(restart, np.clip(reading, v_min, v_max), np.where(track, moved, value))
            delta = np.where(restart, avt.delta_min, np.where(track, step, delta))
            last = np.where(restart, _NONE, np.where(track, fb, last))
            last_seen = np.where(valid, t, last_seen)
            usable = requested & np.isfinite(last_seen) & (t - last_seen <= est.reset_after)
            filtered = np.where(usable, value, np.nan)
        else:
            usable = valid
            filtered = measured

        # Beliefs: fix, multilateration (eq. (18)-(20), sign-corrected) or dead reckoning.
        belief = np.where(avail[:, None], fix, predicted)
        for i in denied:
            idx = np.flatnonzero(usable[i])
            if idx.size < 3:
                continue
            anchors = fix[idx]
            d = filtered[i, idx]
            ref = anchors[0]
            shifted = anchors[1:] - ref
            x = -2.0 * shifted
            y = -(d[0] ** 2) - np.sum(shifted**2, axis=1) + d[1:] ** 2
            b, _, _, sv = np.linalg.lstsq(x, y, rcond=None)
            if sv[-1] > 0.0 and sv[0] / sv[-1] <= est.max_condition:
                belief[i] = b + ref

        # PI flocking law (eq. (21)-(22)) over (N, N) pair matrices of the beliefs.
        z = belief[None, :, :] - belief[:, None, :]
        sq = np.einsum("ijk,ijk->ij", z, z)
        sig = sigma_norm_of_distance_sq(sq, f.epsilon)
        phi = phi_alpha(sig, r_alpha=f.r_alpha, d_alpha=f.d_alpha, h=f.h, a=f.a, b=f.b)
        np.fill_diagonal(phi, 0.0)
        nij = z / np.sqrt(1.0 + f.epsilon * sq)[:, :, None]
        if g.repulsion == "unit":
            dist = np.sqrt(sq)
            unit = z / np.where(dist > 0.0, dist, 1.0)[:, :, None]
            nij = np.where((phi < 0.0)[:, :, None], unit, nij)
        grad = np.einsum("ij,ijk->ik", phi, nij)
        integral = integral + grad * dt
        if np.isfinite(g.integral_limit):
            norm = np.sqrt(np.sum(integral**2, axis=1))
            integral = (
                integral * np.minimum(1.0, g.integral_limit / np.maximum(norm, 1e-300))[:, None]
            )
        command = g.kp_alpha * grad + g.ki_alpha * integral
        if obstacles.count:
            qb = project_on_obstacles(obstacles, belief)
            zb = qb - belief[:, None, :]
            zb = np.where(inside_obstacles(obstacles, belief)[:, :, None], -zb, zb)
            sqb = np.einsum("ikc,ikc->ik", zb, zb)
            near = sqb < f.r_obstacle**2
            fb_beta = np.where(
                near,
                phi_beta(sigma_norm_of_distance_sq(sqb, f.epsilon), d_beta=f.d_beta, h=f.h),
                0.0,
            )
            if g.repulsion == "unit":
                nb = zb / np.maximum(np.sqrt(sqb), 1e-12)[:, :, None]
            else:
                nb = zb / np.sqrt(1.0 + f.epsilon * sqb)[:, :, None]
            own = np.einsum("ik,ikc->ic", fb_beta, nb)
            beta = own
            if g.share_obstacle_terms:
                adjacency = (sq < f.r**2).astype(float)
                np.fill_diagonal(adjacency, 0.0)
                beta = own + adjacency @ own
            command = command + g.kp_beta * beta
        command = command - np.clip(g.kp_gamma * (belief - q_ref[None, :]), -nav_lim, nav_lim)

        # Unicycle inputs [v, ω] = Λ⁻¹(θ) u (eq. (16)), saturated.
        c, s = heading[:, 0], heading[:, 1]
        v = np.clip(c * command[:, 0] + s * command[:, 1], -uni.speed_max, uni.speed_max)
        w = np.clip((c * command[:, 1] - s * command[:, 0]) / l_off, -uni.omega_max, uni.omega_max)
        inputs = np.column_stack([v, w])

        # Dead reckoning of the belief with the robot's own inputs, then the true motion.
        believed = pose.copy()
        believed[:, :2] += belief - q
        if uni.integrator == "euler":
            motion = np.column_stack([v * c, v * s, w])
            believed = believed + dt * np.column_stack(
                [v * np.cos(believed[:, 2]), v * np.sin(believed[:, 2]), w]
            )
            pose = pose + dt * motion
        else:
            believed = integrate_pose(believed, inputs, dt, uni.integrator)
            pose = integrate_pose(pose, inputs, dt, uni.integrator)
        predicted = believed[:, :2] + l_off * np.column_stack(
            [np.cos(believed[:, 2]), np.sin(believed[:, 2])]
        )
    wall = time.perf_counter() - start
    return BaselineResult(
        wall_time_s=wall,
        n_steps=n_steps,
        initial_pose=np.array(pose0, dtype=float),
        pose=pose,
        belief=belief,
        q_ref=np.asarray(q_ref, dtype=float),
    )


def run_baseline(scenario: Scenario, seed: int, n_steps: int) -> float:
    """Run ``n_steps`` steps of ``scenario`` with the dense baseline; wall time of the steps, s."""
    return simulate_baseline(scenario, seed, n_steps).wall_time_s


def dense_bytes_per_step(n: int) -> float:
    """Rough peak working set of one baseline step, bytes: ~40 float64 (N, N) arrays live."""
    return 40.0 * 8.0 * n * n
