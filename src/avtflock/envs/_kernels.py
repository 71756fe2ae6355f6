"""The compiled per-step loops of :mod:`avtflock.envs.flock_v0`: every robot's observation,
and every robot's costs and termination, in one call each (a handful of robots costs
microseconds here, where the same work in NumPy is dominated by per-call overheads)."""

from __future__ import annotations

import math

import numpy as np

from avtflock._jit import kernel
from avtflock.estimation.bounds import range_crlb_row

#: Layout of the ``own`` rows written by :func:`observe`: position (2), uncertainty (1),
#: gps (1), heading (2), reference (4).
OWN_SLICES = {
    "position": slice(0, 2),
    "uncertainty": slice(2, 3),
    "gps": slice(3, 4),
    "heading": slice(4, 6),
    "reference": slice(6, 10),
}
OWN_WIDTH = 10

#: Columns of the ``costs`` rows written by :func:`outcome`.
COST_KEYS = ("lattice", "tracking", "collision", "obstacle", "estimation")
#: Termination codes written by :func:`outcome` (0: none), in priority order.
REASON_NAMES = ("", "collision", "obstacle", "isolated", "arena")


@kernel
def uncertainty(
    sigma, belief, gps, cov, has_cov, read_j, n_read, range_std, gps_std, cap
) -> None:  # fmt: skip
    """σ per robot into ``sigma`` (N,): σ_GPS with GPS; √λ_max of ``cov`` (N, 2, 2) when
    ``has_cov``; else the snapshot CRLB of the robot's ranges at its belief (anchors at their
    broadcast positions); capped at ``cap`` (also "no bound")."""
    for i in range(belief.shape[0]):
        if gps[i]:
            s = gps_std
        elif has_cov:
            a = cov[i, 0, 0]
            b = cov[i, 0, 1]
            c = cov[i, 1, 1]
            lam = 0.5 * (a + c) + math.sqrt(max(0.25 * (a - c) * (a - c) + b * b, 0.0))
            s = math.sqrt(max(lam, 0.0))
        else:
            s = range_crlb_row(belief, read_j[i], n_read[i], belief[i, 0], belief[i, 1],
                               range_std)  # fmt: skip
        sigma[i] = min(s, cap) if s == s else cap


@kernel
def observe(
    belief, gps, heading, sigma, read_j, read_v, n_read, q_ref, v_ref, centers, radii,
    starts, ends, n_range, own, nbr, nbr_mask, ranges, range_mask, obs, obs_mask,
) -> None:  # fmt: skip
    """Every robot's observation into the (N, …) output arrays (zeroed padding): ``own``
    (N, 10) per :data:`OWN_SLICES`, ``nbr`` (N, K, 2) the nearest other broadcasts within
    ``n_range`` relative to the robot's (nearest first, ties by index), ``ranges`` (N, A, 3)
    [range, anchor's broadcast − own], ``obs`` (N, M, 2) the vector to each obstacle's nearest
    surface point (circles, then walls); each with its mask."""
    n = belief.shape[0]
    k_rows = nbr.shape[1]
    dist = np.empty(n)
    order = np.empty(n, dtype=np.int64)
    nbr[:] = 0.0
    nbr_mask[:] = 0.0
    ranges[:] = 0.0
    range_mask[:] = 0.0
    obs[:] = 0.0
    obs_mask[:] = 0.0
    for i in range(n):
        bx = belief[i, 0]
        by = belief[i, 1]
        own[i, 0] = bx
        own[i, 1] = by
        own[i, 2] = sigma[i]
        own[i, 3] = 1.0 if gps[i] else 0.0
        own[i, 4] = math.cos(heading[i])
        own[i, 5] = math.sin(heading[i])
        own[i, 6] = q_ref[0] - bx
        own[i, 7] = q_ref[1] - by
        own[i, 8] = v_ref[0]
        own[i, 9] = v_ref[1]
        # neighbours: insertion sort by distance (stable: ties keep index order)
        m = 0
        for j in range(n):
            if j == i:
                continue
            dx = belief[j, 0] - bx
            dy = belief[j, 1] - by
            d = math.sqrt(dx * dx + dy * dy)
            if not d <= n_range:
                continue
            p = m
            while p > 0 and dist[p - 1] > d:
                dist[p] = dist[p - 1]
                order[p] = order[p - 1]
                p -= 1
            dist[p] = d
            order[p] = j
            m += 1
        for r in range(min(m, k_rows)):
            j = order[r]
            nbr[i, r, 0] = belief[j, 0] - bx
            nbr[i, r, 1] = belief[j, 1] - by
            nbr_mask[i, r] = 1.0
        for a in range(min(n_read[i], ranges.shape[1])):
            j = read_j[i, a]
            ranges[i, a, 0] = read_v[i, a]
            ranges[i, a, 1] = belief[j, 0] - bx
            ranges[i, a, 2] = belief[j, 1] - by
            range_mask[i, a] = 1.0
        nc = radii.shape[0]
        for c in range(nc):
            rx = bx - centers[c, 0]
            ry = by - centers[c, 1]
            d = math.sqrt(rx * rx + ry * ry)
            ux, uy = (rx / d, ry / d) if d > 0.0 else (1.0, 0.0)
            obs[i, c, 0] = centers[c, 0] + radii[c] * ux - bx
            obs[i, c, 1] = centers[c, 1] + radii[c] * uy - by
            obs_mask[i, c] = 1.0
        for w in range(starts.shape[0]):
            dx = ends[w, 0] - starts[w, 0]
            dy = ends[w, 1] - starts[w, 1]
            t = ((bx - starts[w, 0]) * dx + (by - starts[w, 1]) * dy) / max(
                dx * dx + dy * dy, 1e-300
            )
            t = min(max(t, 0.0), 1.0)
            obs[i, nc + w, 0] = starts[w, 0] + t * dx - bx
            obs[i, nc + w, 1] = starts[w, 1] + t * dy - by
            obs_mask[i, nc + w] = 1.0


@kernel
def outcome(
    q, belief, q_ref, t, arena, isolation_after, d, r, d_obstacle, centers, radii, starts,
    ends, costs, reason,
) -> None:  # fmt: skip
    """Every robot's costs (N, 5) per :data:`COST_KEYS` and termination code (N,) per
    :data:`REASON_NAMES` (the first that applies: collision, obstacle, isolated, arena), from
    the true offset points ``q`` after the step (the module docstring of ``flock_v0``)."""
    n = q.shape[0]
    cx = 0.0
    cy = 0.0
    for i in range(n):
        cx += q[i, 0]
        cy += q[i, 1]
    cx = cx / n - q_ref[0]
    cy = cy / n - q_ref[1]
    tracking = math.sqrt(cx * cx + cy * cy)
    n_obs = radii.shape[0] + starts.shape[0]
    for i in range(n):
        nearest = np.inf
        dev = 0.0
        count = 0
        for j in range(n):
            if j == i:
                continue
            dx = q[j, 0] - q[i, 0]
            dy = q[j, 1] - q[i, 1]
            dij = math.sqrt(dx * dx + dy * dy)
            nearest = min(nearest, dij)
            if dij < r:
                dev += abs(dij - d) / d
                count += 1
        clearance = np.inf
        for c in range(radii.shape[0]):
            rx = q[i, 0] - centers[c, 0]
            ry = q[i, 1] - centers[c, 1]
            clearance = min(clearance, math.sqrt(rx * rx + ry * ry) - radii[c])
        for w in range(starts.shape[0]):
            dx = ends[w, 0] - starts[w, 0]
            dy = ends[w, 1] - starts[w, 1]
            s = ((q[i, 0] - starts[w, 0]) * dx + (q[i, 1] - starts[w, 1]) * dy) / max(
                dx * dx + dy * dy, 1e-300
            )
            s = min(max(s, 0.0), 1.0)
            zx = starts[w, 0] + s * dx - q[i, 0]
            zy = starts[w, 1] + s * dy - q[i, 1]
            clearance = min(clearance, math.sqrt(zx * zx + zy * zy))
        ex = belief[i, 0] - q[i, 0]
        ey = belief[i, 1] - q[i, 1]
        collide = nearest < 0.5 * d
        costs[i, 0] = dev / count if count > 0 else 1.0
        costs[i, 1] = tracking
        costs[i, 2] = 1.0 if collide else 0.0
        costs[i, 3] = max(0.0, 1.0 - clearance / d_obstacle) if n_obs > 0 else 0.0
        costs[i, 4] = math.sqrt(ex * ex + ey * ey)
        code = 0
        if collide:
            code = 1
        elif n_obs > 0 and clearance < 0.25 * d:
            code = 2
        elif n > 1 and t >= isolation_after and nearest > r:
            code = 3
        elif not (arena[0] <= q[i, 0] <= arena[1] and arena[2] <= q[i, 1] <= arena[3]):
            code = 4
        reason[i] = code
