"""The state the step loop (:mod:`avtflock.sim._loop`) works on: the parameter records, what does
not change during a run, the per-run state and one step's per-robot arrays — NamedTuples of
arrays, allocated by :mod:`avtflock.sim.engine`. ``Records`` (the parameters) is
:class:`avtflock.onboard.records.KernelRecords`: the on-board robot takes the same."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from avtflock.onboard.records import KernelRecords as Records  # noqa: F401  (re-exported)


class World(NamedTuple):
    """What does not change during a run but the obstacles: GPS schedule, noise key, reference."""

    gps_from: np.ndarray  # (N,) s
    gps_until: np.ndarray  # (N,) s
    key: np.uint64  # counter-based noise key (avtflock.sensing.noise)
    q_ref: np.ndarray  # (K, 2) reference q_d of steps ref_k0 … ref_k0 + K − 1
    v_ref: np.ndarray  # (K, 2) its velocity
    ref_k0: int  # the step of q_ref's first row


class State(NamedTuple):
    """The per-run state, updated in place (arrays over all robots; C channels per robot)."""

    pose: np.ndarray  # (N, 3) true [x, y, θ]
    predicted: np.ndarray  # (N, 2) dead-reckoned belief for the next step
    integral: np.ndarray  # (N, 2) PI integral
    velocity: np.ndarray  # (N, 2) commanded velocity (Olfati-Saber law)
    # Range channels: one row of C channels for each robot that is without GPS at some step
    # (only those range; chan_row maps a robot to its row, -1 for none; every robot in dense
    # runs), so that a large swarm keeps channels only for its GPS-denied robots.
    chan_row: np.ndarray  # (N,) int64
    chan_value: np.ndarray  # (R, C) filtered range of each channel
    last_seen: np.ndarray  # (R, C) time of each channel's last reading, s
    chan_buf: np.ndarray  # (R, C, B) state of each channel's range filter
    cov: np.ndarray  # (N, 3) EKF covariance [P_xx, P_xy, P_yy]
    pose_state: np.ndarray  # (N, 6) pose EKF [x, y, θ, b, k, β]; (0, 6) for the others
    pose_cov: np.ndarray  # (N, 36) its covariance, row-major; (0, 36)
    slot_anchor: np.ndarray  # (R, S) anchor of each channel slot (cell mode); (R, 0) dense
    # (N,) dead-reckoned heading belief θ̂ (sensors.odometry.heading = "estimated"; the pose
    # EKF steers with its own θ, pose_state[:, 2]); (0,): the heading is known
    heading: np.ndarray
    sigma: np.ndarray  # (N,) position-estimate std σ the safety filter's margin uses, m
    # (N, 3) robot-steps the safety filter modified (a barrier active) / found infeasible /
    # changed only to fit the input box (column status − 1)
    safety_count: np.ndarray


class Scratch(NamedTuple):
    """One step's per-robot arrays: what the first half of a step (sensing, beliefs, neighbour
    lists, flocking command) hands to the second (safety filter, inputs, record, motion).
    Kept between calls, so that a call may stop between the halves (``pause``) and the next
    one resume there; read by :class:`avtflock.sim.engine.Simulation` between them."""

    q: np.ndarray  # (N, 2) true offset points
    avail: np.ndarray  # (N,) bool: GPS available this step
    fix: np.ndarray  # (N, 2) GPS fixes (NaN without GPS)
    belief: np.ndarray  # (N, 2) what each robot believes and broadcasts
    mode: np.ndarray  # (N,) int8: MODE_GPS, MODE_MULTILATERATION, MODE_DEAD_RECKONING
    own: np.ndarray  # (N, 2) the controllers' shared per-robot term
    command: np.ndarray  # (N, 2) the flocking law's command u (before the safety filter)
    inputs: np.ndarray  # (N, 2) unicycle inputs [v, ω]
    heading_cs: np.ndarray  # (N, 2) cos θ, sin θ of each robot's true heading this step
    next_cs: np.ndarray  # (N, 3) θ' dead-reckoned for the next step, cos θ', sin θ' (NaN: none)
    th_hat: np.ndarray  # (N,) the heading each robot steers and dead-reckons with
    status: np.ndarray  # (N,) int8: the safety filter's status
    read_j: np.ndarray  # (N, max_anchors) int64: this step's readings' peers
    read_v: np.ndarray  # (N, max_anchors) and ranges, m
    n_read: np.ndarray  # (N,) int64: how many
    nbr_start: np.ndarray  # (N + 1,) int64: robot i's neighbours are nbr_idx[start[i]:start[i+1]]
    nbr_idx: np.ndarray  # (E,) int64, E = N (N − 1) dense, 64 N with cell lists (grown as needed)
    override: np.ndarray  # (N, 2) a command set from outside (Simulation), used where
    override_on: np.ndarray  # (N,) bool is true, in place of the flocking law's


#: Neighbour-list entries per robot allocated for cell-list runs (grown as needed).
CELL_NEIGHBOURS = 64


def make_scratch(n: int, max_anchors: int, cells: bool) -> Scratch:
    """A :class:`Scratch` for ``n`` robots reading at most ``max_anchors`` ranges a step."""
    edges = CELL_NEIGHBOURS * n if cells else n * (n - 1)
    return Scratch(
        q=np.empty((n, 2)),
        avail=np.zeros(n, dtype=np.bool_),
        fix=np.empty((n, 2)),
        belief=np.empty((n, 2)),
        mode=np.zeros(n, dtype=np.int8),
        own=np.zeros((n, 2)),
        command=np.zeros((n, 2)),
        inputs=np.zeros((n, 2)),
        heading_cs=np.zeros((n, 2)),
        next_cs=np.full((n, 3), np.nan),
        th_hat=np.empty(n),
        status=np.zeros(n, dtype=np.int8),
        read_j=np.empty((n, max_anchors), dtype=np.int64),
        read_v=np.empty((n, max_anchors)),
        n_read=np.zeros(n, dtype=np.int64),
        nbr_start=np.zeros(n + 1, dtype=np.int64),
        nbr_idx=np.empty(edges, dtype=np.int64),
        override=np.zeros((n, 2)),
        override_on=np.zeros(n, dtype=np.bool_),
    )


def channel_arrays(rows: int, c: int, slots: int, state_size: int) -> dict[str, np.ndarray]:
    """Fresh range channels: ``rows`` robots × ``c`` channels (``slots`` of them slotted)."""
    return {
        "chan_value": np.zeros((rows, c)),
        "last_seen": np.full((rows, c), -np.inf),
        "chan_buf": np.full((rows, c, state_size), np.nan),
        "slot_anchor": np.full((rows, slots), -1, dtype=np.int64),
    }


def with_channel_row(st: State, robot: int) -> State:
    """``st`` with a fresh channel row for ``robot`` (which had none: it had GPS throughout
    the run until :meth:`avtflock.Simulation.set_gps` took it away); new arrays, old rows copied."""
    rows, c = st.chan_value.shape
    new = channel_arrays(rows + 1, c, st.slot_anchor.shape[1], st.chan_buf.shape[2])
    for name, arr in new.items():
        arr[:rows] = getattr(st, name)
    chan_row = st.chan_row.copy()
    chan_row[robot] = rows
    return st._replace(chan_row=chan_row, **new)
