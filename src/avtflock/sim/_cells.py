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
    px: float,
    py: float,
    skip: int,
    radius: float,
    strict: bool,
    starts: np.ndarray,
    order: np.ndarray,
    cpos: np.ndarray,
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

    Returns their count and writes their indices and squared distances to
    out_j / out_d2[start:start + count] (no distances if ``out_d2`` is empty), sorted by index
    (so that sums over neighbours run in the same order as the dense path) — if they fit below
    ``limit``: past it nothing is written (the count is still returned, and the caller must
    walk again with more room). Cells are at least ``radius`` wide: the members are in the
    3 × 3 cells around the point's, whose positions ``cpos`` holds in cell order (contiguous).
    Every candidate is written at the next free place and kept (counted) only if it is a
    member: no branch on the distance test, which is unpredictable; so out_j / out_d2[start +
    count] may also be written (when below ``limit``), with a non-member.
    """
    r2 = radius * radius
    with_d2 = out_d2.shape[0] > 0
    count = 0
    if not (math.isfinite(px) and math.isfinite(py)):
        return 0
    cx = int(math.floor((px - x0) / cell))
    cy = int(math.floor((py - y0) / cell))
    gx0 = max(cx - 1, 0)
    gx1 = min(cx + 2, nx)
    for gy in range(max(cy - 1, 0), min(cy + 2, ny) if gx0 < gx1 else 0):
        # the row's cells gx0 … gx1 − 1 are consecutive in ``order``: one run of members
        # (unsigned positions: numba then adds no negative-index wraparound to the loads)
        s_ = np.uint64(starts[gx0 + gy * nx])
        end = np.uint64(starts[gx1 + gy * nx])
        while s_ < end:
            dx = cpos[s_, 0] - px
            dy = cpos[s_, 1] - py
            d2 = dx * dx + dy * dy
            j = order[s_]
            if start + count < limit:
                at = np.uint64(start + count)
                out_j[at] = j
                if with_d2:
                    out_d2[at] = d2
            count += ((d2 < r2) if strict else (d2 <= r2)) & (j != skip)
            s_ += np.uint64(1)
    if start + count <= limit:
        if with_d2:
            sort_by_key(out_j, out_d2, start, count)
        else:
            sort_keys(out_j, start, count)
    return count


@kernel
def no_cell_list(
    empty: np.ndarray, empty2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, float, int, int]:
    """The (starts, order, cpos, x0, y0, cell, nx, ny) of :func:`build_cells` for a dense run,
    which builds none (``empty``: a placeholder int64 array, ``empty2`` a (0, 2) float one)."""
    return empty, empty, empty2, 0.0, 0.0, 1.0, 0, 0


@kernel
def build_cells(
    pos: np.ndarray, members: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, float, int, int]:
    """Cell list of the robots flagged in ``members`` (counting sort into square cells).

    Cells are at least ``radius`` wide, so all neighbours within ``radius`` of a point are in
    its cell or the 8 around it; the grid is kept to O(N) cells by widening cells if the swarm is
    spread out. Returns (starts (n_cells + 1,), order (m,), cpos (m, 2), x0, y0, cell, nx,
    ny): the members of cell c = cx + cy·nx are ``order[starts[c]:starts[c + 1]]`` (by
    increasing index), their positions ``cpos[starts[c]:starts[c + 1]]``.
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
    cell_of = np.empty(n, dtype=np.int64)
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        c = -1
        if members[i]:
            cx = min(int((pos[i, 0] - x0) / cell), nx - 1)
            cy = min(int((pos[i, 1] - y0) / cell), ny - 1)
            c = cx + cy * nx
            counts[c + 1] += 1
        cell_of[i] = c
    starts = np.cumsum(counts)
    fill = starts[:-1].copy()
    order = np.empty(m, dtype=np.int64)
    cpos = np.empty((m, 2))
    for i in range(n):
        c = cell_of[i]
        if c >= 0:
            f = fill[c]
            order[f] = i
            cpos[f, 0] = pos[i, 0]
            cpos[f, 1] = pos[i, 1]
            fill[c] = f + 1
    return starts, order, cpos, x0, y0, cell, nx, ny


@kernel(_nrt=False)
def compact_lists(
    lists: np.ndarray, starts: np.ndarray, counts: np.ndarray, block_end: np.ndarray,
    n_blocks: int,
) -> bool:  # fmt: skip
    """Lists written block by block, block b's from ``b·E/n_blocks`` on (E = lists' size, robots
    ``b·N/n_blocks`` … in order; ``block_end[b]`` where its lists end): set ``starts`` (N + 1,
    from ``counts``) and move each block's lists down to their place. Returns False (and moves
    nothing) if some block overran its share: then its lists are incomplete."""
    n = counts.shape[0]
    span = lists.shape[0]
    for i in range(n):
        starts[i + 1] = starts[i] + counts[i]
    for block in range(n_blocks):
        if block_end[block] > (block + 1) * span // n_blocks:
            return False
    for block in range(1, n_blocks):
        src = block * span // n_blocks
        dst = starts[block * n // n_blocks]  # <= src: earlier blocks fitted
        for a in range(starts[(block + 1) * n // n_blocks] - dst):
            lists[dst + a] = lists[src + a]
    return True
