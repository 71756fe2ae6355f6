"""The recorded series of a run, written by the step loop (:mod:`avtflock.sim._loop`) at the
sampled steps: one row per sample of every :class:`~avtflock.sim.results.SimulationResult`
series."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from avtflock._jit import kernel
from avtflock.estimation.channels import LEVEL_POSITION, LEVEL_RANGE, LEVEL_RAW, EstimatorRecord


class Recording(NamedTuple):
    """Sample buffers (the SimulationResult series) and the steps at which to sample."""

    k_rec: np.ndarray  # (T,) steps recorded
    q_true: np.ndarray
    theta: np.ndarray
    theta_belief: np.ndarray  # (T, N) the heading θ̂ robots steered with; (T, 0): known
    q_belief: np.ndarray
    gps: np.ndarray
    mode: np.ndarray
    range_measured: np.ndarray  # (T, N, N), or (T, N, 0): no ranges recorded
    range_filtered: np.ndarray
    command: np.ndarray
    inputs: np.ndarray
    q_ref: np.ndarray
    safety: np.ndarray  # (T, N) safety filter status (model.safety); (T, 0): filter off


@kernel(_nrt=False)
def record_sample(
    rec: Recording, row: int, st, q, belief, avail, mode, command, inputs, read_j,
    read_v, n_read, fix, th_hat, status, qrx: float, qry: float, t: float, er: EstimatorRecord,
) -> None:  # fmt: skip
    """Write one sample (row ``row``) of every series from the step loop's state ``st`` and
    this step's arrays."""
    n = q.shape[0]
    for i in range(n):
        rec.q_true[row, i, 0] = q[i, 0]
        rec.q_true[row, i, 1] = q[i, 1]
        rec.theta[row, i] = st.pose[i, 2]
        if rec.theta_belief.shape[1] == n:
            rec.theta_belief[row, i] = th_hat[i]
        rec.q_belief[row, i, 0] = belief[i, 0]
        rec.q_belief[row, i, 1] = belief[i, 1]
        rec.gps[row, i] = avail[i]
        rec.mode[row, i] = mode[i]
        rec.command[row, i, 0] = command[i, 0]
        rec.command[row, i, 1] = command[i, 1]
        rec.inputs[row, i, 0] = inputs[i, 0]
        rec.inputs[row, i, 1] = inputs[i, 1]
        if rec.safety.shape[1] == n:
            rec.safety[row, i] = status[i]
    if rec.range_measured.shape[2] == n:
        for i in range(n):
            for j in range(n):
                rec.range_measured[row, i, j] = np.nan
                rec.range_filtered[row, i, j] = np.nan
            for a in range(n_read[i]):
                j = read_j[i, a]
                rec.range_measured[row, i, j] = read_v[i, a]
                if er.level == LEVEL_RAW:
                    rec.range_filtered[row, i, j] = read_v[i, a]
                elif er.level >= LEVEL_POSITION:  # the range the estimate implies
                    ax = fix[j, 0] if avail[j] else st.predicted[j, 0]
                    ay = fix[j, 1] if avail[j] else st.predicted[j, 1]
                    rec.range_filtered[row, i, j] = math.hypot(belief[i, 0] - ax, belief[i, 1] - ay)
        if er.level == LEVEL_RANGE:
            n_chan = st.chan_value.shape[1]
            for i in range(n):
                if avail[i]:
                    continue
                r = st.chan_row[i]
                for ch in range(n_chan):
                    j = ch if st.slot_anchor.shape[1] == 0 else st.slot_anchor[r, ch]
                    if j < 0 or j == i or not avail[j]:
                        continue
                    seen = st.last_seen[r, ch]
                    if seen > -np.inf and t - seen <= er.reset_after:
                        rec.range_filtered[row, i, j] = st.chan_value[r, ch]
    rec.q_ref[row, 0] = qrx
    rec.q_ref[row, 1] = qry
