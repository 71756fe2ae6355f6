"""The step loop of :func:`avtflock.simulate`, compiled with numba: chunks of steps, cell lists,
recording (:mod:`avtflock.sim._recording`) — and nothing else.

Every equation is a kernel of its own module (:mod:`avtflock.model`, :mod:`avtflock.sensing`,
:mod:`avtflock.estimation`); this module only composes them, one step after the other, over
all robots: sensing → range channels → beliefs → neighbour lists → flocking law → unicycle
inputs → record → dead reckoning and motion. The loop is compiled twice (serial for small
swarms, threaded for large ones) and fused over a chunk of steps, so that small swarms are not
dominated by per-step Python overhead. Parameters arrive as NamedTuple records (one per
model, :class:`Records`; passed one by one, as numba's parallel loops need each record to
be an argument), the state and the recording buffers as NamedTuples of arrays.

References
----------
Seed paper eq. (1)-(22) and Algorithm 1; Olfati-Saber (2006); NOTES.md.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from avtflock._jit import kernel
from avtflock.estimation.channels import (
    LEVEL_POSE,
    LEVEL_POSITION,
    LEVEL_RANGE,
    EstimatorRecord,
    channel_step,
    position_predict,
    position_update,
)
from avtflock.estimation.multilateration import (
    MultilaterationRecord,
    multilaterate_row,
    refine_row,
    refine_with_bias_row,
)
from avtflock.estimation.pose_ekf import pose_ekf_fix, pose_predict, pose_update
from avtflock.model.controllers import ObstacleArrays, controller_command, controller_prepare
from avtflock.model.flocking import FlockingRecord, alpha_sums_pairwise
from avtflock.model.safety import (
    MARGIN_COVARIANCE,
    SafetyRecord,
    constraint_capacity,
    safety_filter_row,
)
from avtflock.model.unicycle import (
    UnicycleRecord,
    integrate_row,
    integrate_row_cs,
    offset_inputs,
    offset_inputs_cs,
    offset_point,
    offset_point_cs,
)
from avtflock.sensing.ranging import (
    SELECT_BY_RANK,
    SensorRecord,
    gps_fix,
    odometry_reading,
    range_reading,
    ranging_slot,
    round_robin_select,
    select_nearest,
)
from avtflock.sim._cells import build_cells, cell_walk, compact_lists, no_cell_list, sort_by_key
from avtflock.sim._recording import Recording, record_sample
from avtflock.sim._state import Scratch, State, World
from avtflock.sim._uncertainty import position_stds

MODE_GPS, MODE_MULTILATERATION, MODE_DEAD_RECKONING = 0, 1, 2


@kernel
def _channel(
    slot_anchor: np.ndarray, last_seen: np.ndarray, i: int, j: int, t: float, reset_after: float
) -> int:
    """Channel index of a reading of anchor j on channel row i (the reading robot's
    ``chan_row``): j itself (dense, one channel per pair), or a slot.

    Slot mode (``slot_anchor`` has shape (R, S)): the slot already tracking anchor j, else a
    free slot, else the slot silent the longest (a stale channel would restart anyway; evicting
    a live one is the only way the two modes can differ, with more than S channels alive).
    """
    if slot_anchor.shape[1] == 0:
        return j
    best = -1
    oldest = np.inf
    for s_ in range(slot_anchor.shape[1]):
        a = slot_anchor[i, s_]
        if a == j:
            return s_
        seen = last_seen[i, s_] if a >= 0 else -np.inf
        if seen < oldest:
            oldest = seen
            best = s_
    slot_anchor[i, best] = j
    last_seen[i, best] = -np.inf  # a new channel starts at its first reading
    return best


def _run_chunk_impl(
    k0: int,
    k1: int,
    n_steps: int,
    dt: float,
    st: State,
    world: World,
    obs: ObstacleArrays,
    controller: int,
    fr: FlockingRecord,
    ur: UnicycleRecord,
    sr: SensorRecord,
    er: EstimatorRecord,
    mr: MultilaterationRecord,
    params: np.ndarray,
    sfr: SafetyRecord,
    rec: Recording,
    row: int,
    use_cells: bool,
    n_blocks: int,
    sc: Scratch,
    resume: bool,
    pause: bool,
) -> int:
    """Run steps k0 … k1−1 of :func:`avtflock.sim.engine.simulate`, updating ``st`` in place.

    Dense mode (``use_cells`` False, channel arrays (N, N), ``slot_anchor`` (N, 0)) visits all
    pairs; cell mode finds neighbours with cell lists (O(N) per step) and keeps each robot's
    range channels in S slots. Both visit neighbours in increasing index order and so compute
    the same sums. Reference arrays are indexed by ``k − k0``; samples are written at the steps
    in ``rec.k_rec`` from ``row`` on. Returns the next row. At ``k == n_steps`` the step is
    recorded but the robots are not moved (as in the engine). ``n_blocks``: the caller's
    thread count (one scratch row per block of robots); 1 for the serial build. With
    ``st.heading`` of shape (N,) the robots steer and dead-reckon with their heading belief
    θ̂ (``sensors.odometry.heading = "estimated"``), else with the true heading.

    Each step has two halves: sensing → beliefs → neighbour lists → flocking command, then
    [command override] → safety filter → inputs → record → motion. ``resume``: the first
    half of step k0 was run by the previous call (which paused), start at its second half;
    ``pause``: after step k1 − 1, run the first half of step k1 and stop (k1 ≤ n_steps). The
    halves' arrays are ``sc``'s; with neither flag a call runs whole steps. Returns −1 (and
    stops) if a paused call's neighbour lists outgrew ``sc.nbr_idx``.
    """
    pose = st.pose
    predicted = st.predicted
    cov = st.cov
    slot_anchor = st.slot_anchor
    last_seen = st.last_seen
    n = pose.shape[0]
    channels = er.level == LEVEL_RANGE
    pos_level = er.level == LEVEL_POSITION
    pose_level = er.level == LEVEL_POSE
    pose_state = st.pose_state
    pose_cov = st.pose_cov
    heading = st.heading
    estimated = heading.shape[0] == n
    refine = mr.refine > 0
    huber = mr.refine > 1
    gps_var = sr.gps_noise_std * sr.gps_noise_std
    n_obs = obs.circle_radii.shape[0] + obs.wall_starts.shape[0]
    max_anchors = sr.max_anchors
    reset_after = er.reset_after
    q = sc.q
    avail = sc.avail
    fix = sc.fix
    belief = sc.belief
    mode = sc.mode
    own = sc.own
    command = sc.command
    inputs = sc.inputs
    cs = sc.heading_cs  # cos θ, sin θ of the true headings: computed once per robot and step
    cs_next = sc.next_cs  # [θ', cos θ', sin θ'] of the heading each robot dead-reckoned to
    believed_pose = np.empty((n, 3))
    th_hat = sc.th_hat  # the heading each robot steers and dead-reckons with this step
    status = sc.status  # the safety filter's, per robot (model.safety)
    sigma = st.sigma
    cap_safety = (
        constraint_capacity(
            n - 1 if not use_cells else 64, obs.circle_radii.shape[0], obs.wall_starts.shape[0]
        )
        if sfr.enabled
        else 0
    )
    a_safe_t = np.empty((n_blocks, cap_safety, 2))
    b_safe_t = np.empty((n_blocks, cap_safety))
    norm_safe_t = np.empty((n_blocks, cap_safety))
    odometry = np.empty((n, 2))
    alpha = np.empty((n, 4))  # each robot's α-lattice sums (model.flocking.alpha_row)
    partner = np.empty(n, dtype=np.bool_)  # who can be ranged to: GPS robots (+ all, coop)
    cov_prior = np.empty((n, 3))
    cap = n  # candidate buffers hold every robot: no silent truncation
    # per-robot readings of this step (for the record) and usable anchors (for eq. (18)-(20))
    n_chan = st.chan_value.shape[1]
    read_j = sc.read_j
    read_v = sc.read_v
    n_read = sc.n_read
    cand_j_t = np.empty((n_blocks, cap), dtype=np.int64)
    cand_d_t = np.empty((n_blocks, cap))
    selected_t = np.empty((n_blocks, cap), dtype=np.bool_)
    n_work = max(min(max_anchors, cap), min(SELECT_BY_RANK, cap), 1)  # select_nearest scratch
    top_t = np.empty((n_blocks, n_work), dtype=np.int64)
    use_j_t = np.empty((n_blocks, n_chan), dtype=np.int64)
    use_v_t = np.empty((n_blocks, n_chan))
    anchors_t = np.empty((n_blocks, n_chan, 2))
    ones = np.ones(n_chan, dtype=np.bool_)
    nbr_start = sc.nbr_start
    nbr_count = np.zeros(n, dtype=np.int64)
    block_end = np.zeros(n_blocks, dtype=np.int64)  # where each block's neighbour lists end
    everyone = np.ones(n, dtype=np.bool_)
    no_cells = np.zeros(1, dtype=np.int64)
    nbr_idx = sc.nbr_idx
    no_d2 = np.empty(0)  # the neighbour lists keep no distances
    # Array fields read inside the loops, bound once: numba counts a reference at every read of
    # a NamedTuple's array field (two atomic operations each), per robot and step otherwise.
    gps_from = world.gps_from
    gps_until = world.gps_until
    q_ref = world.q_ref
    v_ref = world.v_ref
    chan_row = st.chan_row
    chan_value = st.chan_value
    chan_buf = st.chan_buf
    velocity = st.velocity
    integral = st.integral
    safety_count = st.safety_count
    override_on = sc.override_on
    override = sc.override
    k_rec = rec.k_rec
    # dense runs build no cell lists: the placeholders, set once (cell runs rebuild per step)
    no_cpos = np.empty((0, 2))
    g_starts, g_order, g_pos, gx0, gy0, gcell, gnx, gny = no_cell_list(no_cells, no_cpos)
    b_starts, b_order, b_pos, bx0, by0, bcell, bnx, bny = no_cell_list(no_cells, no_cpos)
    if not use_cells:  # dense: every robot's neighbours are all the others, every step
        for i in range(n):
            nbr_start[i + 1] = nbr_start[i] + n - 1
            e_ = nbr_start[i]
            for j in range(n):
                if j != i:
                    nbr_idx[e_] = j
                    e_ += 1
    for k in range(k0, k1 + 1 if pause else k1):
        c = k - world.ref_k0
        t = k * dt
        qrx, qry = q_ref[c, 0], q_ref[c, 1]
        if not (resume and k == k0):  # else the previous call ran this step's first half
            for i in prange(n):  # GPS, heading, offset point (eq. (14)), fix, the EKF's prior
                avail[i] = gps_from[i] <= t and t < gps_until[i]
                partner[i] = avail[i] or er.ranges_to_estimates
                # cos, sin of this heading known (not at ±0: sin keeps the zero's sign)
                if pose[i, 2] == cs_next[i, 0] and pose[i, 2] != 0.0:
                    cs[i, 0] = cs_next[i, 1]
                    cs[i, 1] = cs_next[i, 2]
                else:
                    cs[i, 0] = math.cos(pose[i, 2])
                    cs[i, 1] = math.sin(pose[i, 2])
                q[i, 0], q[i, 1] = offset_point_cs(pose[i, 0], pose[i, 1], cs[i, 0], cs[i, 1],
                                                   ur.offset)  # fmt: skip
                if avail[i]:
                    fix[i, 0], fix[i, 1] = gps_fix(world.key, k, i, q[i, 0], q[i, 1], sr)
                else:
                    fix[i, 0] = np.nan
                    fix[i, 1] = np.nan
                if pos_level:
                    cov_prior[i, 0] = cov[i, 0]
                    cov_prior[i, 1] = cov[i, 1]
                    cov_prior[i, 2] = cov[i, 2]
            # Ranging of GPS-denied robots to their nearest partners — GPS robots, and for the
            # cooperative EKF the others after them — each reading into its range channel — at the
            # steps of the ranging rate, all selected partners or one of them (round-robin).
            ranging_now, slot = ranging_slot(k, dt, sr)
            if use_cells:  # (dense runs visit all pairs: no cell list to build)
                g_starts, g_order, g_pos, gx0, gy0, gcell, gnx, gny = build_cells(
                    q, partner, sr.max_range
                )
            for block in prange(
                n_blocks
            ):  # a contiguous block of robots per thread, one scratch row
                cand_j = cand_j_t[block]
                cand_d = cand_d_t[block]
                selected = selected_t[block]
                top = top_t[block]
                for i in range(block * n // n_blocks, (block + 1) * n // n_blocks):
                    n_read[i] = 0
                    if avail[i] or not ranging_now:
                        continue
                    ncand = 0
                    if use_cells:
                        ncand = cell_walk(
                            q[i, 0], q[i, 1], i, sr.max_range, False, g_starts, g_order,
                            g_pos, gx0, gy0, gcell, gnx, gny, cand_j, cand_d, 0, cap,
                        )  # fmt: skip
                        for a in range(ncand):
                            cand_d[a] = math.sqrt(cand_d[a])
                    else:
                        for j in range(n):
                            if partner[j] and j != i:
                                dx = q[j, 0] - q[i, 0]
                                dy = q[j, 1] - q[i, 1]
                                true = math.sqrt(dx * dx + dy * dy)
                                if true <= sr.max_range:
                                    cand_j[ncand] = j
                                    cand_d[ncand] = true
                                    ncand += 1
                    select_nearest(cand_j, cand_d, ncand, max_anchors, avail, selected, top)
                    if sr.round_robin:
                        round_robin_select(cand_j, ncand, selected, slot)
                    for a in range(ncand):
                        if not selected[a]:
                            continue
                        j = cand_j[a]
                        reading = range_reading(world.key, k, i, j, cand_d[a], sr)
                        if reading != reading:  # dropped
                            continue
                        read_j[i, n_read[i]] = j
                        read_v[i, n_read[i]] = reading
                        n_read[i] += 1
                        if channels:
                            r = chan_row[i]
                            ch = _channel(slot_anchor, last_seen, r, j, t, reset_after)
                            channel_step(
                                chan_value, chan_buf, last_seen, r, ch, reading, t, er, params
                            )
            # Beliefs: GPS fix, multilateration (eq. (18)-(20)), EKF update or dead reckoning.
            for block in prange(n_blocks):
                use_j = use_j_t[block]
                use_v = use_v_t[block]
                anchors = anchors_t[block]
                for i in range(block * n // n_blocks, (block + 1) * n // n_blocks):
                    if avail[i]:
                        belief[i, 0] = fix[i, 0]
                        belief[i, 1] = fix[i, 1]
                        mode[i] = MODE_GPS
                        if pos_level:
                            cov[i, 0] = gps_var
                            cov[i, 1] = 0.0
                            cov[i, 2] = gps_var
                        if pose_level:
                            pose_ekf_fix(pose_state, pose_cov, i, fix[i, 0], fix[i, 1], gps_var)
                        continue
                    m = 0
                    if pose_level:  # pose EKF: sequential range updates, by anchor index
                        for a in range(n_read[i]):
                            use_j[m] = read_j[i, a]
                            use_v[m] = read_v[i, a]
                            m += 1
                        sort_by_key(use_j, use_v, 0, m)
                        used = 0
                        for a in range(m):
                            j = use_j[a]
                            if pose_update(
                                pose_state, pose_cov, i, fix[j, 0], fix[j, 1], use_v[a], params
                            ):
                                used += 1
                        belief[i, 0] = pose_state[i, 0]
                        belief[i, 1] = pose_state[i, 1]
                        mode[i] = MODE_MULTILATERATION if used > 0 else MODE_DEAD_RECKONING
                        continue
                    if pos_level:  # EKF: sequential range updates, by anchor index
                        for a in range(n_read[i]):
                            use_j[m] = read_j[i, a]
                            use_v[m] = read_v[i, a]
                            m += 1
                        sort_by_key(use_j, use_v, 0, m)
                        belief[i, 0] = predicted[i, 0]
                        belief[i, 1] = predicted[i, 1]
                        for a in range(m):
                            j = use_j[a]
                            if avail[j]:
                                ax, ay = fix[j, 0], fix[j, 1]
                            else:
                                ax, ay = predicted[j, 0], predicted[j, 1]
                            position_update(
                                belief,
                                cov,
                                i,
                                ax,
                                ay,
                                cov_prior,
                                j,
                                not avail[j],
                                use_v[a],
                                er,
                                params,
                            )
                        mode[i] = MODE_MULTILATERATION if m > 0 else MODE_DEAD_RECKONING
                        continue
                    if not channels:
                        for a in range(n_read[i]):  # raw: this step's readings
                            use_j[m] = read_j[i, a]
                            use_v[m] = read_v[i, a]
                            m += 1
                    else:  # every channel read within reset_after whose anchor still has GPS
                        r = chan_row[i]
                        for ch in range(n_chan):
                            j = ch if slot_anchor.shape[1] == 0 else slot_anchor[r, ch]
                            if j < 0 or j == i or not avail[j]:
                                continue
                            seen = last_seen[r, ch]
                            if seen > -np.inf and t - seen <= reset_after:
                                use_j[m] = j
                                use_v[m] = chan_value[r, ch]
                                m += 1
                    # increasing anchor index, as the dense reference (first usable = reference)
                    sort_by_key(use_j, use_v, 0, m)
                    for a in range(m):
                        anchors[a, 0] = fix[use_j[a], 0]
                        anchors[a, 1] = fix[use_j[a], 1]
                    ok, bx, by, _ = multilaterate_row(
                        anchors[:m], use_v[:m], ones[:m], mr.max_condition
                    )
                    if ok and refine:
                        bx, by = refine_row(
                            anchors, use_v, m, bx, by, mr.refine_iterations, huber,
                            mr.huber_scale,
                        )  # fmt: skip
                    if ok and mr.range_bias:
                        bx, by, _ = refine_with_bias_row(
                            anchors, use_v, m, bx, by, mr.refine_iterations, huber, mr.huber_scale
                        )
                    if ok:
                        belief[i, 0] = bx
                        belief[i, 1] = by
                        mode[i] = MODE_MULTILATERATION
                    else:
                        belief[i, 0] = predicted[i, 0]
                        belief[i, 1] = predicted[i, 1]
                        mode[i] = MODE_DEAD_RECKONING
            # Neighbour lists on the beliefs (what robots broadcast), each sorted by index:
            # dense mode, all others (filled before the loop); cell mode, those within r, in
            # one walk per robot, each block of robots filling its share of nbr_idx, then the
            # blocks moved together; a block that did not fit its share has every list walked
            # again at its place.
            if use_cells:
                span = nbr_idx.shape[0]
                b_starts, b_order, b_pos, bx0, by0, bcell, bnx, bny = build_cells(
                    belief, everyone, fr.r
                )
                for block in prange(n_blocks):
                    at = block * span // n_blocks
                    for i in range(block * n // n_blocks, (block + 1) * n // n_blocks):
                        nbr_count[i] = cell_walk(
                            belief[i, 0], belief[i, 1], i, fr.r, True, b_starts, b_order,
                            b_pos, bx0, by0, bcell, bnx, bny, nbr_idx, no_d2, at,
                            (block + 1) * span // n_blocks,
                        )  # fmt: skip
                        at += nbr_count[i]
                        if n_obs > 0:  # robot i's own (shared) term: its belief only
                            own[i, 0], own[i, 1] = controller_prepare(
                                controller, belief, i, obs, fr
                            )
                    block_end[block] = at
                if not compact_lists(nbr_idx, nbr_start, nbr_count, block_end, n_blocks):
                    if nbr_start[n] > nbr_idx.shape[0]:
                        nbr_idx = np.empty(2 * nbr_start[n], dtype=np.int64)
                    for i in prange(n):
                        cell_walk(
                            belief[i, 0], belief[i, 1], i, fr.r, True, b_starts, b_order,
                            b_pos, bx0, by0, bcell, bnx, bny, nbr_idx, no_d2, nbr_start[i],
                            nbr_start[i + 1],
                        )  # fmt: skip
            # Flocking law on the beliefs (model/controllers.py): each robot's shared term, then
            # its command from its neighbours' broadcasts.
            vrx, vry = v_ref[c, 0], v_ref[c, 1]
            if n_obs > 0 and not use_cells:  # (cell mode: with the neighbour lists)
                for i in prange(n):
                    own[i, 0], own[i, 1] = controller_prepare(controller, belief, i, obs, fr)
            for block in prange(n_blocks):  # α sums, each pair in a block once (bit for bit)
                lo = block * n // n_blocks
                hi = (block + 1) * n // n_blocks
                alpha_sums_pairwise(belief, velocity, nbr_idx, nbr_start, alpha, lo, hi, fr)
            for i in prange(n):
                command[i, 0], command[i, 1] = controller_command(
                    controller, belief, velocity, integral, own, alpha, i, nbr_idx, nbr_start[i],
                    nbr_start[i + 1], obs, n_obs > 0, qrx, qry, vrx, vry, dt, fr,
                )  # fmt: skip
            # The heading each robot knows: the true one, or its belief θ̂ (the pose EKF's, updated
            # this step).
            for i in range(n):
                th_hat[i] = pose[i, 2]
            if estimated:  # (a separate loop: a branch on arrays per robot costs references)
                for i in range(n):
                    th_hat[i] = pose_state[i, 2] if pose_level else heading[i]
        if pause and k == k1:  # stop between the halves; the next call resumes here
            if nbr_idx.shape[0] != sc.nbr_idx.shape[0]:
                return -1  # the lists outgrew sc.nbr_idx: the caller cannot resume
            break
        # Second half: a command set from outside, the safety filter, the inputs, motion.
        for i in range(n):
            if override_on[i]:
                command[i, 0] = override[i, 0]
                command[i, 1] = override[i, 1]
        if sfr.enabled:  # the safety filter (model/safety.py) on what each robot knows
            if sfr.margin_mode == MARGIN_COVARIANCE:
                position_stds(sigma, avail, cov, pose_cov, pos_level, pose_level, fix, read_j,
                              read_v, n_read, belief, predicted, mode, sr)  # fmt: skip
            need = 0
            for i in range(n):
                need = max(need, nbr_start[i + 1] - nbr_start[i])
            need = constraint_capacity(need, obs.circle_radii.shape[0], obs.wall_starts.shape[0])
            if need > a_safe_t.shape[1]:
                a_safe_t = np.empty((n_blocks, 2 * need, 2))
                b_safe_t = np.empty((n_blocks, 2 * need))
                norm_safe_t = np.empty((n_blocks, 2 * need))
            for block in prange(n_blocks):
                a_safe = a_safe_t[block]
                b_safe = b_safe_t[block]
                norm_safe = norm_safe_t[block]
                for i in range(block * n // n_blocks, (block + 1) * n // n_blocks):
                    s_, ux, uy = safety_filter_row(
                        i, command[i, 0], command[i, 1], belief, sigma, nbr_idx, nbr_start[i],
                        nbr_start[i + 1], obs, th_hat[i], ur, sfr, a_safe, b_safe, norm_safe,
                    )  # fmt: skip
                    status[i] = s_
                    command[i, 0] = ux
                    command[i, 1] = uy
            # counted outside the parallel loop: numba's parfors lost the increments there
            if k < n_steps:
                for i in range(n):
                    if status[i] > 0:
                        safety_count[i, status[i] - 1] += 1
        # Unicycle inputs [v, ω] = Λ⁻¹(θ̂) u (eq. (16)), saturated.
        for i in prange(n):
            if estimated:
                inputs[i, 0], inputs[i, 1] = offset_inputs(
                    th_hat[i], command[i, 0], command[i, 1], ur
                )
            else:  # θ̂ = θ
                inputs[i, 0], inputs[i, 1] = offset_inputs_cs(
                    cs[i, 0], cs[i, 1], command[i, 0], command[i, 1], ur
                )
        if row < k_rec.shape[0] and k == k_rec[row]:
            record_sample(
                rec, row, st, q, belief, avail, mode, command, inputs, read_j, read_v, n_read,
                fix, th_hat, status, qrx, qry, t, er,
            )  # fmt: skip
            row += 1
        if k == n_steps:
            break
        # Dead reckoning integrates the measured inputs (odometry: applied + noise) with the
        # robot's own motion model, from the pose behind its believed offset point at the
        # heading it steered with (θ̂ then advances with it); then the true motion (eq. (13)).
        # Each robot's own state only: one parallel loop.
        for i in prange(n):
            if estimated:
                believed_pose[i, 0], believed_pose[i, 1] = offset_point(
                    belief[i, 0], belief[i, 1], th_hat[i], -ur.offset
                )
            else:
                believed_pose[i, 0] = pose[i, 0] + belief[i, 0] - q[i, 0]
                believed_pose[i, 1] = pose[i, 1] + belief[i, 1] - q[i, 1]
            believed_pose[i, 2] = th_hat[i]
            odometry[i, 0], odometry[i, 1] = odometry_reading(
                world.key, k, i, inputs[i, 0], inputs[i, 1], sr
            )
            if estimated:
                integrate_row(believed_pose, odometry, i, dt, ur.rk4)
            else:  # its heading is θ
                integrate_row_cs(believed_pose, odometry, i, dt, ur.rk4, cs[i, 0], cs[i, 1])
            th_next = believed_pose[i, 2]
            cos_next = math.cos(th_next)
            sin_next = math.sin(th_next)
            predicted[i, 0], predicted[i, 1] = offset_point_cs(
                believed_pose[i, 0], believed_pose[i, 1], cos_next, sin_next, ur.offset
            )
            # the next step's true heading is this one when the odometry is exact: its cos and
            # sin are kept, and used if it is (the same numbers, one sincos less a step)
            cs_next[i, 0] = th_next
            cs_next[i, 1] = cos_next
            cs_next[i, 2] = sin_next
            if estimated:
                heading[i] = believed_pose[i, 2]
            if pose_level:  # the pose EKF predicts with the odometry (its own heading)
                pose_predict(
                    pose_state, pose_cov, i, odometry[i, 0], odometry[i, 1], dt, ur.offset, params
                )
                if not avail[i]:
                    predicted[i, 0] = pose_state[i, 0]
                    predicted[i, 1] = pose_state[i, 1]
            if pos_level:  # EKF covariance prediction
                position_predict(cov, i, th_hat[i], dt, ur.offset, er, params)
            integrate_row_cs(pose, inputs, i, dt, ur.rk4, cs[i, 0], cs[i, 1])
            velocity[i, 0] = command[i, 0]  # the commanded velocity (the Olfati-Saber law's state)
            velocity[i, 1] = command[i, 1]
    return row


# Two builds of one loop under different names: numba's cache is keyed by the name, so
# each would otherwise load the other's machine code (avtflock._jit).
run_chunk = kernel(_run_chunk_impl, name="run_chunk_serial")
"""Serial build of the step loop (``prange`` runs as ``range``): small swarms."""
run_chunk_parallel = kernel(_run_chunk_impl, name="run_chunk_parallel", parallel=True)
"""Multi-threaded build: the per-robot loops run on all cores (same numbers: no robot writes
another's state, and each robot's sums keep their order)."""
