"""Cell lists: neighbour search in O(N) per step for the step loop (looping, not physics).

Robots are sorted into square cells at least as wide as the search radius (a counting sort),
so the neighbours of a point within the radius are in its cell or the 8 around it. Neighbour
lists are sorted by robot index so that sums over neighbours run in the same order as the
dense all-pairs path (and give the same numbers).
"""

from __future__ import annotations

import math

import numpy as np

from avtflock._jit import kernel


@kernel(inline="always")
def sort_by_key(keys: np.ndarray, values: np.ndarray, start: int, count: int) -> None:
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


@kernel(inline="always")
def sort_keys(keys: np.ndarray, start: int, count: int) -> None:
    """Insertion sort of keys[start:start+count] by increasing key (:func:`sort_by_key`
    without values)."""
    for a in range(start + 1, start + count):
        k = keys[a]
        b = a - 1
        while b >= start and keys[b] > k:
            keys[b + 1] = keys[b]
            b -= 1
        keys[b + 1] = k


@kernel(_nrt=False)
def cell_walk(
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
    limit: int,
) -> int:
    """Cell-list members j != skip within ``radius`` of (px, py) (``<`` if strict, else ``<=``).

    Returns their count; when ``start >= 0`` also writes their indices and squared distances
    to out_j / out_d2[start:start + count] (no distances if ``out_d2`` is empty), sorted by
    index (so that sums over neighbours run
    in the same order as the dense path) — if they fit below ``limit``: past it nothing is
    written (the count is still returned, and the caller must walk again with more room).
    """
    cx = int(math.floor((px - x0) / cell))
    cy = int(math.floor((py - y0) / cell))
    r2 = radius * radius
    with_d2 = out_d2.shape[0] > 0
    count = 0
    gx0 = max(cx - 1, 0)
    gx1 = min(cx + 2, nx)
    for gy in range(max(cy - 1, 0), min(cy + 2, ny) if gx0 < gx1 else 0):
        # the row's cells gx0 … gx1 − 1 are consecutive in ``order``: one run of members
        # (fewer, longer loops; the same members in the same order as cell by cell)
        for s_ in range(starts[gx0 + gy * nx], starts[gx1 + gy * nx]):
            j = order[s_]
            if j == skip:
                continue
            dx = pos[j, 0] - px
            dy = pos[j, 1] - py
            d2 = dx * dx + dy * dy
            if (d2 < r2) if strict else (d2 <= r2):
                if start >= 0 and start + count < limit:
                    out_j[start + count] = j
                    if with_d2:
                        out_d2[start + count] = d2
                count += 1
    if start >= 0 and start + count <= limit:
        if with_d2:
            sort_by_key(out_j, out_d2, start, count)
        else:
            sort_keys(out_j, start, count)
    return count


@kernel
def no_cell_list(
    empty: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float, float, float, int, int]:
    """The (starts, order, x0, y0, cell, nx, ny) of :func:`build_cells` for a dense run, which
    builds none (``empty``: a placeholder int64 array)."""
    return empty, empty, 0.0, 0.0, 1.0, 0, 0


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
