"""The flocking controllers avtflock offers, one entry each: ``flocking.controller`` takes
their names.

A controller is two row kernels the step loop calls for every robot, in two passes over the
swarm (so that a robot may use what its neighbours computed in the first):

- ``prepare(belief, i, obstacles, fr) -> (ox, oy)``: a robot's own term that neighbours may
  share (the PI law's obstacle term, eq. (21)'s second sum); stored as ``own[i]``.
- ``command(belief, velocity, integral, own, alpha, i, neighbours, start, stop, obstacles,
  has_obstacles, q_ref, v_ref, dt, fr) -> (ux, uy)``: the offset point's velocity command u_i,
  from robot i's own belief and its neighbours' broadcast ones (``neighbours[start:stop]``,
  increasing index). ``alpha[i]`` holds robot i's α-lattice sums (gx, gy, cx, cy) of
  :func:`~avtflock.model.flocking.alpha_row`, computed by the caller for every robot (the loop
  evaluates each pair once: :func:`~avtflock.model.flocking.alpha_sums_pairwise`).

``obstacles`` is an :class:`ObstacleArrays`; ``fr`` the
:class:`~avtflock.model.flocking.FlockingRecord` (both laws' gains). The loop dispatches on
the controller's position in :data:`CONTROLLERS`.

References
----------
Seed paper eq. (9)-(12), (21)-(22); Olfati-Saber (2006) Algorithm 2.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import literal_unroll

from avtflock._jit import kernel
from avtflock.model.flocking import (
    navigation,
    obstacle_row,
    olfati_saber_row,
    pi_alpha_command,
    shared_obstacle_row,
)


class ObstacleArrays(NamedTuple):
    """The obstacles as the kernels read them (:class:`~avtflock.model.obstacles.Obstacles`'
    arrays): circle centers (K, 2) and radii (K,), wall starts and ends (W, 2), m."""

    circle_centers: np.ndarray
    circle_radii: np.ndarray
    wall_starts: np.ndarray
    wall_ends: np.ndarray

    @classmethod
    def of(cls, obstacles) -> ObstacleArrays:
        """The contiguous arrays of an :class:`~avtflock.model.obstacles.Obstacles`."""
        o = obstacles
        return cls(
            np.ascontiguousarray(o.circle_centers), np.ascontiguousarray(o.circle_radii),
            np.ascontiguousarray(o.wall_starts), np.ascontiguousarray(o.wall_ends),
        )  # fmt: skip


@kernel(_nrt=False)
def pi_prepare(belief, i, obstacles, fr):
    """Robot i's own obstacle term (eq. (6)-(8)), shared with its neighbours."""
    o = obstacles
    return obstacle_row(belief, i, o.circle_centers, o.circle_radii, o.wall_starts, o.wall_ends, fr)


@kernel(_nrt=False)
def pi_command(
    belief, velocity, integral, own, alpha, i, neighbours, start, stop, obstacles, has_obstacles,
    qrx, qry, vrx, vry, dt, fr,
):  # fmt: skip
    """The paper's PI law, eq. (21)-(22): K_p^α g_i + K_i^α ∫g_i + K_p^β u^β_i − sat(K_p^γ
    (b_i − q_d)); updates robot i's integral."""
    ux, uy = pi_alpha_command(alpha[i, 0], alpha[i, 1], integral, i, dt, fr)
    if has_obstacles:
        bx, by = shared_obstacle_row(own, belief, i, neighbours, start, stop, fr)
        ux += fr.kp_beta * bx
        uy += fr.kp_beta * by
    nx, ny = navigation(belief[i, 0], belief[i, 1], qrx, qry, fr)
    return ux - nx, uy - ny


@kernel(_nrt=False)
def no_prepare(belief, i, obstacles, fr):
    """Nothing to share."""
    return 0.0, 0.0


@kernel(_nrt=False)
def olfati_saber_command(
    belief, velocity, integral, own, alpha, i, neighbours, start, stop, obstacles, has_obstacles,
    qrx, qry, vrx, vry, dt, fr,
):  # fmt: skip
    """Olfati-Saber's law (eq. (9)-(12)): α acceleration c₁ᵅ g_i + c₂ᵅ Σ a_ij (p_j − p_i),
    then β and γ terms, integrated into a speed-limited velocity command."""
    ax = fr.c1_alpha * alpha[i, 0] + fr.c2_alpha * alpha[i, 2]
    ay = fr.c1_alpha * alpha[i, 1] + fr.c2_alpha * alpha[i, 3]
    o = obstacles
    return olfati_saber_row(
        belief, velocity, i, ax, ay, o.circle_centers, o.circle_radii, o.wall_starts,
        o.wall_ends, qrx, qry, vrx, vry, dt, fr,
    )  # fmt: skip


class Controller(NamedTuple):
    """A flocking law: its ``flocking.controller`` name, a summary and its two kernels."""

    name: str
    summary: str
    prepare: object
    command: object


CONTROLLERS: tuple[Controller, ...] = (
    Controller("pi", "the paper's PI form, eq. (21)-(22)", pi_prepare, pi_command),
    Controller(
        "olfati-saber",
        "Olfati-Saber's double-integrator law, eq. (9)-(12)",
        no_prepare,
        olfati_saber_command,
    ),  # fmt: skip
)
#: Every controller name, in registry order.
CONTROLLER_KINDS: tuple[str, ...] = tuple(c.name for c in CONTROLLERS)
#: The code of each controller in the compiled loop.
CONTROLLER_CODES: dict[str, int] = {c.name: code for code, c in enumerate(CONTROLLERS)}
# What the loop dispatches over: (code, prepare, command).
CONTROLLER_KERNELS = tuple((code, c.prepare, c.command) for code, c in enumerate(CONTROLLERS))


@kernel(_nrt=False)
def controller_prepare(code, belief, i, obstacles, fr):
    """``prepare`` of controller ``code``."""
    ox = 0.0
    oy = 0.0
    for entry in literal_unroll(CONTROLLER_KERNELS):
        if entry[0] == code:
            ox, oy = entry[1](belief, i, obstacles, fr)
    return ox, oy


@kernel(_nrt=False)
def controller_command(
    code, belief, velocity, integral, own, alpha, i, neighbours, start, stop, obstacles,
    has_obstacles, qrx, qry, vrx, vry, dt, fr,
):  # fmt: skip
    """``command`` of controller ``code``."""
    ux = 0.0
    uy = 0.0
    for entry in literal_unroll(CONTROLLER_KERNELS):
        if entry[0] == code:
            ux, uy = entry[2](
                belief, velocity, integral, own, alpha, i, neighbours, start, stop, obstacles,
                has_obstacles, qrx, qry, vrx, vry, dt, fr,
            )  # fmt: skip
    return ux, uy
