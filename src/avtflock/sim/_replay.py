"""Replaying a recorded range log through the engine's own estimator kernels, compiled.

:func:`replay_events` walks a log's events in time order — GPS fixes, then each robot's
*epochs* (a time stamp at which it has readings and/or odometry) — and does, per epoch, what
one step of :mod:`avtflock.sim._loop` does for one GPS-denied robot, with the same kernels:

1. dead reckoning from the previous epoch with the odometry held since then
   (:func:`~avtflock.model.unicycle.integrate_row` on the pose behind the offset point,
   :func:`~avtflock.model.unicycle.offset_point`), and for a position-level estimator its
   covariance prediction (:func:`~avtflock.estimation.channels.position_predict`);
2. each range reading into its channel (:func:`~avtflock.estimation.channels.channel_step`;
   ``raw``: the channel holds its latest reading), or sequential position updates by peer
   order (:func:`~avtflock.estimation.channels.position_update`);
3. the belief: the robot's own GPS fix if it has a current one; else multilateration
   (:func:`~avtflock.estimation.multilateration.multilaterate_row`, optional
   :func:`~avtflock.estimation.multilateration.refine_row`) over every channel read within
   ``reset_after`` whose peer is usable; else the dead-reckoned point.

A peer is *usable* at time t when it is a fixed anchor (position given with the readings), or
a robot whose latest GPS fix is younger than ``gps_timeout``; its position is then that fix.
Differences from a simulation step, where every reading of a step is simultaneous: ``raw``
uses each channel's latest reading (within ``reset_after``), not only this epoch's; without
odometry the belief is held between fixes; with an unknown heading the heading is dead
reckoned from the start heading (integrating ω) when that is known, else the belief is held
(the pose EKF then predicts a robot standing still: only its noise grows). The pose EKF uses
each GPS fix once, as a measurement, however many epochs it stays current.
"""

from __future__ import annotations

import numpy as np

from avtflock._jit import kernel
from avtflock.estimation.channels import (
    LEVEL_POSE,
    LEVEL_POSITION,
    LEVEL_RANGE,
    LEVEL_RAW,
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
from avtflock.estimation.pose_ekf import (
    COV,
    STATE,
    pose_ekf_fix,
    pose_predict,
    pose_start,
    pose_update,
)
from avtflock.model.unicycle import integrate_row, offset_point
from avtflock.sim._cells import sort_by_key

MODE_GPS, MODE_MULTILATERATION, MODE_DEAD_RECKONING = 0, 1, 2
EVENT_GPS, EVENT_EPOCH = 0, 1


@kernel
def replay_events(
    ev_kind, ev_t, ev_robot, ev_row, ev_r0, ev_r1, ev_odom,
    range_peer, range_value, range_xy,
    odom_v, odom_omega, odom_heading,
    gps_xy,
    peer_robot,
    start_pose, offset, rk4, gps_timeout, gps_var, initial_var,
    er: EstimatorRecord, mr: MultilaterationRecord, params, state_size,
    out_xy, out_mode, out_cov,
):  # fmt: skip
    """Replay every event; the belief after each epoch goes to row e of ``out_xy`` (E, 2),
    ``out_mode`` (E,), ``out_cov`` (E, 3) (NaN rows for GPS events).

    Events ``ev_*`` (E,), sorted by time with GPS events first at equal times: kind
    (EVENT_GPS / EVENT_EPOCH), time, robot index, GPS row (GPS events), range rows
    [r0, r1) sorted by peer index and odometry row or −1 (epochs). ``range_*``: peer index,
    range, the peer position given with the reading (NaN: none). ``odom_*``: v, ω, heading
    (NaN: unknown). ``peer_robot[p]``: the robot index of peer p when it is a robot with a
    GPS table, −1 for a fixed anchor. ``start_pose`` (N, 3): where each robot starts (its
    offset point's x, y and its heading, NaN if unknown); ``offset`` the offset l, ``rk4``
    the integrator of the dead reckoning.
    """
    n = start_pose.shape[0]
    n_peer = peer_robot.shape[0]
    channels = er.level == LEVEL_RANGE
    raw = er.level == LEVEL_RAW
    pos_level = er.level == LEVEL_POSITION
    pose_level = er.level == LEVEL_POSE
    pstate = np.zeros((n if pose_level else 0, STATE))
    pcov = np.zeros((n if pose_level else 0, COV))
    refine = mr.refine > 0
    huber = mr.refine > 1
    est = np.empty((n, 2))
    cov = np.empty((n, 3))
    heading = np.empty(n)
    last_t = np.full(n, np.nan)
    odo = np.full((n, 3), np.nan)  # v, ω, heading held since the robot's last epoch
    fix_t = np.full(n, -np.inf)
    fused_t = np.full(n, np.nan)  # time of the last fix the pose EKF has used
    fix_xy = np.full((n, 2), np.nan)
    chan_value = np.zeros((n, n_peer))
    last_seen = np.full((n, n_peer), -np.inf)
    chan_buf = np.full((n, n_peer, max(state_size, 0)), np.nan)
    chan_xy = np.full((n, n_peer, 2), np.nan)
    pose = np.empty((1, 3))
    inputs = np.empty((1, 2))
    use_j = np.empty(n_peer, dtype=np.int64)
    use_v = np.empty(n_peer)
    anchors = np.empty((n_peer, 2))
    ones = np.ones(n_peer, dtype=np.bool_)
    no_anchor_cov = np.zeros((max(n_peer, 1), 3))
    for i in range(n):
        est[i, 0] = start_pose[i, 0]
        est[i, 1] = start_pose[i, 1]
        heading[i] = start_pose[i, 2]
        cov[i, 0] = initial_var
        cov[i, 1] = 0.0
        cov[i, 2] = initial_var
        if pose_level:
            pose_start(
                pstate, pcov, i, start_pose[i, 0], start_pose[i, 1], start_pose[i, 2], params
            )
    for e in range(ev_t.shape[0]):
        t = ev_t[e]
        i = ev_robot[e]
        if ev_kind[e] == EVENT_GPS:
            fix_t[i] = t
            fix_xy[i, 0] = gps_xy[ev_row[e], 0]
            fix_xy[i, 1] = gps_xy[ev_row[e], 1]
            for c in range(3):
                out_cov[e, c] = np.nan
            out_xy[e, 0] = np.nan
            out_xy[e, 1] = np.nan
            out_mode[e] = -1
            continue
        # 1. dead reckoning since the robot's last epoch, with the odometry held since then
        px, py = est[i, 0], est[i, 1]
        dt = t - last_t[i] if last_t[i] == last_t[i] else 0.0
        th = odo[i, 2] if odo[i, 2] == odo[i, 2] else heading[i]
        if dt > 0.0 and odo[i, 0] == odo[i, 0] and th == th:
            cx, cy = offset_point(px, py, th, -offset)  # the pose behind the offset point
            pose[0, 0], pose[0, 1], pose[0, 2] = cx, cy, th
            inputs[0, 0], inputs[0, 1] = odo[i, 0], odo[i, 1]
            integrate_row(pose, inputs, 0, dt, rk4)
            px, py = offset_point(pose[0, 0], pose[0, 1], pose[0, 2], offset)
            heading[i] = pose[0, 2]
        if pos_level and dt > 0.0:
            position_predict(cov, i, th if th == th else 0.0, dt, offset, er, params)
        if pose_level and dt > 0.0:  # without odometry: standing still, its noise still grows
            known = odo[i, 0] == odo[i, 0]
            pose_predict(
                pstate, pcov, i, odo[i, 0] if known else 0.0, odo[i, 1] if known else 0.0, dt,
                offset, params,
            )  # fmt: skip
        last_t[i] = t
        k = ev_odom[e]
        if k >= 0:
            odo[i, 0], odo[i, 1], odo[i, 2] = odom_v[k], odom_omega[k], odom_heading[k]
        # 2. readings into channels (or position updates, by peer order)
        m = 0
        for r in range(ev_r0[e], ev_r1[e]):
            p = range_peer[r]
            z = range_value[r]
            chan_xy[i, p, 0] = range_xy[r, 0]
            chan_xy[i, p, 1] = range_xy[r, 1]
            if raw:
                chan_value[i, p] = z
                last_seen[i, p] = t
            elif channels:
                channel_step(chan_value, chan_buf, last_seen, i, p, z, t, er, params)
            else:  # position and pose level: updates after the prediction, by peer order
                use_j[m] = p
                use_v[m] = z
                m += 1
        # 3. the belief
        if t - fix_t[i] < gps_timeout:
            est[i, 0] = fix_xy[i, 0]
            est[i, 1] = fix_xy[i, 1]
            if pos_level:
                cov[i, 0] = gps_var
                cov[i, 1] = 0.0
                cov[i, 2] = gps_var
            if pose_level and fused_t[i] != fix_t[i]:  # each fix is one measurement, once
                pose_ekf_fix(pstate, pcov, i, fix_xy[i, 0], fix_xy[i, 1], gps_var)
                fused_t[i] = fix_t[i]
            out_mode[e] = MODE_GPS
        elif pos_level or pose_level:  # sequential updates after the prediction, by peer
            if pos_level:
                est[i, 0] = px
                est[i, 1] = py
            sort_by_key(use_j, use_v, 0, m)
            used = 0
            for a in range(m):
                ok, ax, ay = _peer_position(
                    use_j[a], chan_xy, i, peer_robot, fix_t, fix_xy, t, gps_timeout
                )
                if not ok:
                    continue
                if pose_level:
                    used += pose_update(pstate, pcov, i, ax, ay, use_v[a], params)
                else:
                    position_update(
                        est, cov, i, ax, ay, no_anchor_cov, 0, False, use_v[a], er, params
                    )
                    used += 1
            if pose_level:
                est[i, 0] = pstate[i, 0]
                est[i, 1] = pstate[i, 1]
            out_mode[e] = MODE_MULTILATERATION if used > 0 else MODE_DEAD_RECKONING
        else:
            m = 0
            for p in range(n_peer):
                seen = last_seen[i, p]
                if seen > -np.inf and t - seen <= er.reset_after:
                    ok, ax, ay = _peer_position(
                        p, chan_xy, i, peer_robot, fix_t, fix_xy, t, gps_timeout
                    )
                    if ok:
                        use_j[m] = p
                        use_v[m] = chan_value[i, p]
                        anchors[m, 0] = ax
                        anchors[m, 1] = ay
                        m += 1
            ok, bx, by, _ = multilaterate_row(anchors[:m], use_v[:m], ones[:m], mr.max_condition)
            if ok and refine:
                bx, by = refine_row(
                    anchors, use_v, m, bx, by, mr.refine_iterations, huber, mr.huber_scale
                )
            if ok and mr.range_bias:
                bx, by, _ = refine_with_bias_row(
                    anchors, use_v, m, bx, by, mr.refine_iterations, huber, mr.huber_scale
                )
            if ok:
                est[i, 0] = bx
                est[i, 1] = by
                out_mode[e] = MODE_MULTILATERATION
            else:
                est[i, 0] = px
                est[i, 1] = py
                out_mode[e] = MODE_DEAD_RECKONING
        out_xy[e, 0] = est[i, 0]
        out_xy[e, 1] = est[i, 1]
        for c in range(3):
            out_cov[e, c] = cov[i, c] if pos_level else np.nan
        if pose_level:
            out_cov[e, 0], out_cov[e, 1], out_cov[e, 2] = pcov[i, 0], pcov[i, 1], pcov[i, STATE + 1]


@kernel(inline="always")
def _peer_position(p, chan_xy, i, peer_robot, fix_t, fix_xy, t, gps_timeout):
    """(usable, x, y) of peer p for robot i at time t (module docstring)."""
    j = peer_robot[p]
    if j < 0:
        x = chan_xy[i, p, 0]
        y = chan_xy[i, p, 1]
        return x == x and y == y, x, y
    if t - fix_t[j] < gps_timeout:
        return True, fix_xy[j, 0], fix_xy[j, 1]
    return False, np.nan, np.nan
