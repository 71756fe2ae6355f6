"""The robots' initial poses: given, random with a minimum spacing, or on a jittered hexagonal
lattice, clear of the obstacles (:func:`initial_poses`, called by :mod:`avtflock.sim.engine`)."""

from __future__ import annotations

import math

import numpy as np

from avtflock.errors import InputError
from avtflock.model.obstacles import Obstacles, obstacle_clearance
from avtflock.sim.scenario import InitialConditions


class InitialPlacementError(InputError):
    """Random initial positions with the requested spacing do not fit in the box."""


#: Random sequential addition of disks in the plane jams at a covered fraction of about 0.547
#: (Feder 1980; Hinrichsen, Feder & Jøssang 1986): more robots than that cannot be placed.
RSA_JAMMING_COVERAGE = 0.547


def initial_poses(
    init: InitialConditions,
    n: int,
    rng: np.random.Generator,
    obstacles: Obstacles | None = None,
) -> np.ndarray:
    """Initial poses (N, 3): given, or uniform in the box with a minimum spacing (rejection),
    or on a jittered hexagonal lattice.

    Random placement draws N candidates at a time and keeps each one at least ``min_spacing``
    from those kept before it (up to 1000 rounds); a cell grid of side ``min_spacing`` finds
    the robots near a candidate, so a round costs O(N). A count that random sequential
    addition cannot reach (:func:`placement_capacity`) fails at once. With ``obstacles``,
    random candidates and lattice sites closer than half a spacing to an obstacle (or
    inside it) are skipped; given positions are taken as they are.
    """
    if init.kind == "lattice":
        return _lattice_poses(init, n, rng, obstacles)
    if init.kind == "given":
        pos = np.asarray(init.positions, dtype=float).reshape(n, 2)
        head = np.asarray(init.headings, dtype=float)
        head = np.zeros(n) if head.size == 0 else head.reshape(n)
        return np.column_stack([pos, head])
    capacity = placement_capacity(init)
    if n > capacity:
        raise InitialPlacementError(_placement_message(init, n, capacity))
    lo = np.array([init.x_range[0], init.y_range[0]])
    hi = np.array([init.x_range[1], init.y_range[1]])
    spacing = init.min_spacing
    # Cells at least `spacing` wide (never so small that coordinates / cell overflow): every
    # robot closer than `spacing` to a candidate is then in the 3×3 cells around it.
    cell = max(spacing, 1e-9 * float(np.max(hi - lo)))
    kept: list[np.ndarray] = []
    grid: dict[tuple[int, int], list[np.ndarray]] = {}
    for _ in range(1000):
        cand = rng.uniform(lo, hi, size=(n, 2))
        free = _clear_of(obstacles, cand, 0.5 * spacing)
        for c, ok in zip(cand, free, strict=True):
            if not ok:
                continue
            if len(kept) == n:
                break
            if spacing <= 0:
                kept.append(c)
                continue
            cx, cy = int(np.floor(c[0] / cell)), int(np.floor(c[1] / cell))
            near = [
                p
                for dx in (-1, 0, 1)
                for dy in (-1, 0, 1)
                for p in grid.get((cx + dx, cy + dy), ())
            ]
            # Robots outside the 3×3 cells are more than one cell side (>= spacing) away.
            if not near or np.min(np.linalg.norm(np.array(near) - c, axis=1)) >= spacing:
                kept.append(c)
                grid.setdefault((cx, cy), []).append(c)
        if len(kept) == n:
            head = rng.uniform(-np.pi, np.pi, size=n)
            return np.column_stack([np.array(kept).reshape(n, 2), head])
    raise InitialPlacementError(_placement_message(init, n, capacity))


def placement_capacity(init: InitialConditions) -> float:
    """About the most robots random placement can put ``min_spacing`` apart in the box:
    disks of diameter ``min_spacing`` in the box grown by half a spacing on each side cover
    at most the jamming fraction of random sequential addition (``RSA_JAMMING_COVERAGE``)."""
    s = init.min_spacing
    disk = math.pi * s * s / 4.0
    if disk <= 0:  # no spacing (or one so small that its disk underflows)
        return math.inf
    width = init.x_range[1] - init.x_range[0] + s
    height = init.y_range[1] - init.y_range[0] + s
    return RSA_JAMMING_COVERAGE * width * height / disk


def _placement_message(init: InitialConditions, n: int, capacity: float) -> str:
    (x0, x1), (y0, y1) = init.x_range, init.y_range
    area = (x1 - x0) * (y1 - y0)
    return (
        f"robots.initial: cannot place {n} robots {init.min_spacing} m apart at random in "
        f"x [{x0:g}, {x1:g}] × y [{y0:g}, {y1:g}] m ({area:.3g} m²; random placement fits "
        f"about {int(capacity)} at that spacing); enlarge robots.initial.x_range / y_range, "
        'lower robots.initial.min_spacing or use robots.initial.kind = "lattice"'
    )


def _clear_of(obstacles: Obstacles | None, q: np.ndarray, margin: float) -> np.ndarray:
    """Whether each point (K, 2) is more than ``margin`` from every obstacle (K,) bool."""
    if obstacles is None or obstacles.circle_radii.size + obstacles.wall_starts.shape[0] == 0:
        return np.ones(q.shape[0], dtype=bool)
    return np.all(obstacle_clearance(obstacles, q) > margin, axis=1)


def _lattice_poses(
    init: InitialConditions, n: int, rng: np.random.Generator, obstacles: Obstacles | None
) -> np.ndarray:
    """The n sites of a hexagonal lattice nearest ``init.center`` that are clear of the
    obstacles (by half a spacing), numbered row by row (rows of increasing y, each by
    increasing x), jittered; random headings.

    Row-by-row numbering keeps neighbours near in index, and so near in memory: a robot's
    neighbours are the robots numbered next to it and robots of the rows before and after
    it (numbered by distance from the center instead, a step of 100 000 robots took 20 % longer,
    from cache misses).
    """
    side = int(np.ceil(np.sqrt(n))) + 3
    while True:
        a, b = np.meshgrid(np.arange(-side, side + 1), np.arange(-side, side + 1))
        a, b = a.ravel(), b.ravel()
        x = (a + 0.5 * (b % 2)) * init.spacing
        y = b * init.spacing * np.sqrt(3.0) / 2.0
        order = np.lexsort((y, x, np.round(np.hypot(x, y), 9)))  # nearest the center first
        ranked = np.column_stack([x, y])[order] + np.asarray(init.center)
        clear = _clear_of(obstacles, ranked, 0.5 * init.spacing)
        ranked, row, column = ranked[clear], b[order][clear], a[order][clear]
        if ranked.shape[0] >= n:  # the grid spans ±side spacings: enough sites, or grow it
            break
        side *= 2
    pos = ranked[:n][np.lexsort((column[:n], row[:n]))]
    pos += rng.uniform(-1.0, 1.0, size=(n, 2)) * init.jitter * init.spacing
    return np.column_stack([pos, rng.uniform(-np.pi, np.pi, size=n)])
