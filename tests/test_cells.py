"""Cell lists (sim/_cells.py): a walk finds exactly the members a scan of all pairs finds."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from avtflock.sim._cells import build_cells, cell_walk


def _walk(pos, members, radius, strict, px, py, skip):
    starts, order, cpos, x0, y0, cell, nx, ny = build_cells(pos, members, radius)
    out_j = np.empty(pos.shape[0], dtype=np.int64)
    out_d2 = np.empty(pos.shape[0])
    count = cell_walk(px, py, skip, radius, strict, starts, order, cpos, x0, y0, cell, nx, ny,
                      out_j, out_d2, 0, pos.shape[0])  # fmt: skip
    return out_j[:count], out_d2[:count]


def _brute(pos, members, radius, strict, px, py, skip):
    d2 = (pos[:, 0] - px) ** 2 + (pos[:, 1] - py) ** 2  # same operations, same rounding
    near = d2 < radius * radius if strict else d2 <= radius * radius
    idx = np.flatnonzero(near & members & (np.arange(pos.shape[0]) != skip))
    return idx, d2[idx]


def test_a_hand_placed_case():
    # robots 1 (at exactly r, kept only when not strict), 2 (inside), 3 (just outside), 4 not a
    # member; the walk returns them by index with their squared distances
    pos = np.array([[0.0, 0.0], [0.5, 0.0], [0.3, 0.3], [0.0, 0.5000001], [0.1, 0.1]])
    members = np.array([True, True, True, True, False])
    j, d2 = _walk(pos, members, 0.5, False, 0.0, 0.0, 0)
    assert j.tolist() == [1, 2] and d2.tolist() == [0.25, 0.3 * 0.3 + 0.3 * 0.3]
    j, _ = _walk(pos, members, 0.5, True, 0.0, 0.0, 0)
    assert j.tolist() == [2]
    j, _ = _walk(pos, members, 0.5, True, 0.0, 0.0, -1)  # no skip: the query robot itself
    assert j.tolist() == [0, 2]


def test_nothing_is_found_by_a_non_finite_query_or_an_empty_list():
    pos = np.array([[0.0, 0.0], [0.1, 0.0]])
    assert _walk(pos, np.array([True, True]), 1.0, False, np.nan, 0.0, -1)[0].size == 0
    assert _walk(pos, np.array([False, False]), 1.0, False, 0.0, 0.0, -1)[0].size == 0


def test_members_past_the_limit_are_counted_not_written():
    pos = np.zeros((5, 2))
    starts, order, cpos, x0, y0, cell, nx, ny = build_cells(pos, np.ones(5, np.bool_), 1.0)
    out_j = np.full(5, -7, dtype=np.int64)
    count = cell_walk(0.0, 0.0, -1, 1.0, False, starts, order, cpos, x0, y0, cell, nx, ny,
                      out_j, np.empty(0), 0, 3)  # fmt: skip
    assert count == 5 and out_j.tolist()[3:] == [-7, -7]


@settings(max_examples=100, deadline=None)
@given(n=st.integers(1, 40), start=st.integers(0, 10), room=st.integers(0, 40),
       seed=st.integers(0, 2**32 - 1))  # fmt: skip
def test_a_walk_writes_only_between_start_and_limit(n, start, room, seed):
    # lists at an offset and with a bounded room (the loop's block shares): nothing is written
    # before start or from limit on; a list that fits is the scan's, sorted by index
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-1.0, 1.0, (n, 2))
    members = np.ones(n, np.bool_)
    starts, order, cpos, x0, y0, cell, nx, ny = build_cells(pos, members, 0.7)
    limit = start + room
    out_j = np.full(limit + 5, -7, dtype=np.int64)
    out_d2 = np.full(limit + 5, -7.0)
    count = cell_walk(pos[0, 0], pos[0, 1], 0, 0.7, True, starts, order, cpos, x0, y0, cell, nx,
                      ny, out_j, out_d2, start, limit)  # fmt: skip
    expected, d2 = _brute(pos, members, 0.7, True, pos[0, 0], pos[0, 1], 0)
    assert count == expected.size
    assert (out_j[:start] == -7).all() and (out_j[limit:] == -7).all()
    assert (out_d2[:start] == -7.0).all() and (out_d2[limit:] == -7.0).all()
    if count <= room:
        assert out_j[start : start + count].tolist() == expected.tolist()
        assert np.array_equal(out_d2[start : start + count], d2)


@settings(max_examples=200, deadline=None)
@given(
    n=st.integers(1, 60),
    spread=st.sampled_from([0.05, 1.0, 10.0, 1000.0]),
    radius=st.floats(0.01, 5.0),
    strict=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
    outside=st.booleans(),
)
def test_a_walk_finds_what_a_scan_of_all_robots_finds(n, spread, radius, strict, seed, outside):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-spread, spread, (n, 2))
    if n > 3:  # points on the search circle's boundary, and on cell edges
        pos[1] = pos[0] + [radius, 0.0]
        pos[2] = pos[0] + [0.0, -radius]
        pos[3] = np.round(pos[3] / radius) * radius
    members = rng.random(n) < 0.8
    for q in range(min(n, 8)):
        px, py = pos[q] + (rng.uniform(-3, 3, 2) * spread if outside else 0.0)
        j, d2 = _walk(pos, members, radius, strict, px, py, q)
        bj, bd2 = _brute(pos, members, radius, strict, px, py, q)
        assert j.tolist() == bj.tolist()
        assert np.array_equal(d2, bd2)
