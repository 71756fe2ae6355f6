"""``avtflock replay``: the registry's estimators on a recorded range log, scored against its truth.

:func:`replay_log` runs one estimator through the compiled replay loop
(:func:`avtflock.sim._replay.replay_events`, the engine's own kernels) on the log's own time
stamps; :func:`log_defaults` picks the parameters a log implies (printed, never read from the
truth); :func:`score` compares estimates with the truth (when the log has one);
:func:`link_residuals` summarises each link's range residuals; :func:`write_replay` writes a
run directory's tables (``metrics.json``, ``estimates.csv`` and, for several estimators,
``compare.csv`` / ``compare.md``).

What is read from the truth: only each robot's start point when the log gives no start (the
libRSF log does not: its first truth point is used, and said so) — a robot knows where it
starts, as in the simulator. Scores and residuals use the truth, nothing else does.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from avtflock.errors import InputError
from avtflock.estimation import registry
from avtflock.estimation.channels import estimator_record
from avtflock.estimation.multilateration import REFINE_CODES, MultilaterationRecord
from avtflock.io.config import load_scenario
from avtflock.io.rangelog import RangeLog
from avtflock.sim import _replay
from avtflock.sim.scenario import Scenario

#: Estimators a log can be replayed with: all but those that range to other robots'
#: estimates (a log holds no broadcast covariances).
REPLAY_KINDS: tuple[str, ...] = tuple(
    e.name for e in registry.ESTIMATORS if not e.ranges_to_estimates
)
MODE_NAMES = {_replay.MODE_GPS: "gps", _replay.MODE_MULTILATERATION: "estimate",
              _replay.MODE_DEAD_RECKONING: "dead-reckoning"}  # fmt: skip


@dataclass(frozen=True)
class Prepared:
    """A log as the replay loop's arrays (robot and peer ids mapped to indices)."""

    robots: np.ndarray  # (N,) robot ids
    peers: np.ndarray  # (P,) peer ids, ascending (so peer order = id order, as in the engine)
    ev_kind: np.ndarray
    ev_t: np.ndarray
    ev_robot: np.ndarray
    ev_row: np.ndarray
    ev_r0: np.ndarray
    ev_r1: np.ndarray
    ev_odom: np.ndarray
    range_peer: np.ndarray
    range_value: np.ndarray
    range_xy: np.ndarray
    range_robot: np.ndarray  # (R,) robot index of each (sorted) range row
    range_t: np.ndarray
    peer_robot: np.ndarray
    start_pose: np.ndarray
    n_readings: int
    notes: tuple[str, ...] = ()


def prepare(log: RangeLog, start: Mapping[int, Sequence[float]] | None = None) -> Prepared:
    """The replay loop's arrays of ``log``. ``start``: robot id → (x, y[, θ]) (default: the
    log's own ``meta["start"]``, else each robot's first truth point, said in ``notes``)."""
    notes: list[str] = []
    robots = np.unique(np.concatenate([log.ranges_robot, log.odom_robot, log.gps_robot]))
    r_index = {int(r): k for k, r in enumerate(robots)}
    peers = np.unique(log.ranges_peer)
    gps_robots = set(int(r) for r in np.unique(log.gps_robot))
    peer_robot = np.array(
        [r_index[int(p)] if int(p) in gps_robots and int(p) in r_index else -1 for p in peers],
        dtype=np.int64,
    )
    # range rows sorted by (t, robot, peer): one epoch's readings are contiguous, peer-ordered
    rr = np.searchsorted(robots, log.ranges_robot).astype(np.int64)
    rp = np.searchsorted(peers, log.ranges_peer).astype(np.int64)
    order = np.lexsort((rp, rr, log.ranges_t))
    range_t, range_robot, range_peer = log.ranges_t[order], rr[order], rp[order]
    range_value = np.ascontiguousarray(log.ranges_value[order], dtype=float)
    range_xy = np.ascontiguousarray(log.ranges_peer_xy[order], dtype=float)
    orr = np.searchsorted(robots, log.odom_robot).astype(np.int64)
    # epochs: unique (t, robot) over ranges and odometry
    ep_t = np.concatenate([range_t, log.odom_t])
    ep_r = np.concatenate([range_robot, orr])
    if ep_t.size:
        o = np.lexsort((ep_r, ep_t))
        ep_t, ep_r = ep_t[o], ep_r[o]
        keep = np.ones(ep_t.size, dtype=bool)
        keep[1:] = (np.diff(ep_t) != 0) | (np.diff(ep_r) != 0)
        ep_t, ep_r = ep_t[keep], ep_r[keep]
    n_ep = ep_t.size
    # range rows of each epoch: searchsorted on the composite (t, robot) order
    keys_r = np.rec.fromarrays([range_t, range_robot])
    keys_e = np.rec.fromarrays([ep_t, ep_r])
    r0 = np.searchsorted(keys_r, keys_e, side="left").astype(np.int64)
    r1 = np.searchsorted(keys_r, keys_e, side="right").astype(np.int64)
    odom = np.full(n_ep, -1, dtype=np.int64)
    if log.odom_t.size:
        keys_o = np.rec.fromarrays([log.odom_t, orr])
        oo = np.lexsort((orr, log.odom_t))
        sorted_o = keys_o[oo]
        pos = np.searchsorted(sorted_o, keys_e, side="left")
        hit = pos < sorted_o.size
        hit[hit] = (sorted_o[pos[hit]]["f0"] == ep_t[hit]) & (sorted_o[pos[hit]]["f1"] == ep_r[hit])
        odom[hit] = oo[pos[hit]]
    gr = np.searchsorted(robots, log.gps_robot).astype(np.int64)
    # events: GPS fixes first at equal times, then epochs
    kind = np.concatenate([np.zeros(gr.size, np.int8), np.ones(n_ep, np.int8)])
    t_all = np.concatenate([log.gps_t, ep_t])
    rob = np.concatenate([gr, ep_r])
    row = np.concatenate([np.arange(gr.size), np.full(n_ep, -1)])
    e0 = np.concatenate([np.zeros(gr.size, np.int64), r0])
    e1 = np.concatenate([np.zeros(gr.size, np.int64), r1])
    eo = np.concatenate([np.full(gr.size, -1, np.int64), odom])
    o = np.lexsort((rob, kind, t_all))
    start_pose = np.full((robots.size, 3), np.nan)
    given = dict(start) if start is not None else dict(log.meta.get("start", {}) or {})
    for rid, k in r_index.items():
        value = given.get(rid, given.get(str(rid)))
        if value is not None:
            v = list(value) + [math.nan] * (3 - len(value))
            start_pose[k] = v[:3]
            continue
        rows = np.flatnonzero(log.truth_robot == rid)
        if rows.size:
            first = rows[np.argmin(log.truth_t[rows])]
            start_pose[k, :2] = log.truth_xy[first]
            notes.append(
                f"robot {rid}: start point taken from the truth's first point (heading unknown)"
            )
        else:
            gps_rows = np.flatnonzero(log.gps_robot == rid)
            if gps_rows.size:
                start_pose[k, :2] = log.gps_xy[gps_rows[np.argmin(log.gps_t[gps_rows])]]
            else:
                start_pose[k, :2] = 0.0
                notes.append(f"robot {rid}: no start given and no truth: starts at (0, 0)")
    return Prepared(
        robots=robots, peers=peers, ev_kind=kind[o], ev_t=np.ascontiguousarray(t_all[o], float),
        ev_robot=rob[o], ev_row=row[o].astype(np.int64), ev_r0=e0[o], ev_r1=e1[o], ev_odom=eo[o],
        range_peer=range_peer, range_value=range_value, range_xy=range_xy,
        range_robot=range_robot, range_t=range_t, peer_robot=peer_robot,
        start_pose=start_pose, n_readings=int(range_t.size), notes=tuple(notes),
    )  # fmt: skip


def _median_channel_interval(p: Prepared) -> float:
    """Median time between two readings of one (robot, peer) channel, s (NaN: none)."""
    if p.range_t.size < 2:
        return math.nan
    o = np.lexsort((p.range_t, p.range_peer, p.range_robot))
    t, r, q = p.range_t[o], p.range_robot[o], p.range_peer[o]
    same = (np.diff(r) == 0) & (np.diff(q) == 0)
    gaps = np.diff(t)[same]
    return float(np.median(gaps)) if gaps.size else math.nan


def _median_epoch_interval(p: Prepared) -> float:
    """Median time between two epochs of one robot, s (NaN: none)."""
    epochs = p.ev_kind == _replay.EVENT_EPOCH
    t, r = p.ev_t[epochs], p.ev_robot[epochs]
    o = np.lexsort((t, r))
    same = np.diff(r[o]) == 0
    gaps = np.diff(t[o])[same]
    return float(np.median(gaps)) if gaps.size else math.nan


def log_defaults(log: RangeLog, p: Prepared) -> dict[str, Any]:
    """The estimator keys a log implies, from its rates, speeds and stated variances (never
    its truth):

    - ``estimator.reset_after``: 2.5 median intervals between two readings of one channel
      (at least the paper's 1 s);
    - ``sensors.range.max_range``: the log's longest range + 20 % (the range filters' search
      space);
    - with odometry: ``estimator.avt.delta_max = "auto"`` with ``max_rate`` the top speed of
      the offset point, √(v² + l²ω²) (twice it when peers are robots) — at each reading
      Δ_max = max_rate × the time since the channel's last reading, the most the range can
      have changed (:class:`~avtflock.estimation.avt.AVTFilterParams`); without a heading in
      the log, the EKF's process noise of a random walk at that speed, (v_top Δt)² per
      median interval Δt between a robot's own epochs;
    - with fixed anchors only: the pose EKF's common range-bias state (prior std 0.2 m);
    - with odometry but no heading in the log (wheel speeds, no compass): the pose EKF's
      turn-rate scale state (``estimator.pose_ekf.omega_scale_std`` = 0.5): a turn rate
      computed from wheel speeds and a printed wheel base is known to about ±50 % (the
      effective wheel base of a real base differs with slip and tyre contact; the libRSF
      log's is ~1.6× off), a prior the ranges then sharpen;
    - the stated range variance (if any): the filters' measurement variance, the AVT's
      tolerance (σ/2) and the sensor's σ.

    Keys the log cannot inform are left at the base scenario's values."""
    out: dict[str, Any] = {}
    if log.ranges_value.size:  # the range-level filters search [0, max_range + 6σ]
        out["sensors.range.max_range"] = float(np.ceil(1.2 * log.ranges_value.max()))
    gap = _median_channel_interval(p)
    fixed = bool(np.all(p.peer_robot < 0))  # only the robots move, the anchors do not
    if fixed:  # anchors around the robot: a common range delay is observable
        out["estimator.pose_ekf.bias_std"] = 0.2
    if math.isfinite(gap) and gap > 0:
        out["estimator.reset_after"] = max(1.0, 2.5 * gap)
        speeds = np.hypot(log.odom_v, log.offset * log.odom_omega)
        top = float(np.nanmax(speeds)) if np.isfinite(speeds).any() else math.nan
        if math.isfinite(top) and top > 0:
            out["estimator.avt.delta_max"] = "auto"
            out["estimator.avt.max_rate"] = top if fixed else 2.0 * top
            if log.odom_heading.size == 0 or np.isnan(log.odom_heading).all():
                out["estimator.pose_ekf.omega_scale_std"] = 0.5
                step = _median_epoch_interval(p)
                out["estimator.ekf.process_noise"] = (
                    top * top * (step if math.isfinite(step) else gap)
                )
    var = log.meta.get("range_variance")
    if var is not None and math.isfinite(float(var)) and float(var) > 0:
        sigma = math.sqrt(float(var))
        out["estimator.avt.tolerance"] = 0.5 * sigma
        out["sensors.range.noise_std"] = sigma
        out["estimator.ekf.measurement_variance"] = float(var)
        out["estimator.pose_ekf.measurement_variance"] = float(var)
        out["estimator.kf.measurement_variance"] = float(var)
    return out


@dataclass(frozen=True)
class ReplayResult:
    """One estimator on one log: a belief per epoch (GPS events dropped)."""

    estimator: str
    t: np.ndarray  # (E,) s
    robot: np.ndarray  # (E,) robot ids
    xy: np.ndarray  # (E, 2) m
    mode: np.ndarray  # (E,) MODE_*
    cov: np.ndarray  # (E, 3) position covariance [P_xx, P_xy, P_yy] (NaN: range level)
    seconds: float  # wall time of the compiled replay (after compilation)
    n_readings: int
    parameters: dict[str, Any] = field(default_factory=dict)

    @property
    def us_per_reading(self) -> float:
        return 1e6 * self.seconds / max(self.n_readings, 1)


def _gps_timeout(log: RangeLog) -> float:
    if "gps_timeout" in log.meta:
        return float(log.meta["gps_timeout"])
    if log.gps_t.size < 2:
        return 1.0
    gaps = []
    for r in np.unique(log.gps_robot):
        t = np.sort(log.gps_t[log.gps_robot == r])
        gaps.extend(np.diff(t).tolist())
    return 1.5 * float(np.median(gaps)) if gaps else 1.0


def replay_log(log: RangeLog, scenario: Scenario, p: Prepared | None = None) -> ReplayResult:
    """Replay ``log`` with ``scenario.estimator`` (kind and parameters; the rest of the
    scenario is not used but for the GPS noise, the position-level estimators' GPS
    covariance). The compiled loop runs twice: once to compile (or load), once timed."""
    kind = scenario.estimator.kind
    if kind not in REPLAY_KINDS:
        raise InputError(
            f"estimator.kind = {kind!r} cannot replay a log (it ranges to other robots' "
            f"broadcast estimates, which a log does not hold); one of {', '.join(REPLAY_KINDS)}"
        )
    p = p if p is not None else prepare(log)
    e = scenario.estimator
    entry = registry.get(kind)
    sections = {name: getattr(e, name) for name in registry.sections()}
    params = registry.parameter_record(sections, scenario.sensors.range)
    er = estimator_record(kind, e.reset_after)
    mr = MultilaterationRecord(
        float(e.max_condition), REFINE_CODES[e.refine], int(e.refine_iterations),
        float(e.huber_scale), bool(e.range_bias),
    )  # fmt: skip
    sec = sections.get(entry.section) if entry.section else None
    state_size = int(entry.state_size(sec)) if entry.level == "range" else 0
    prior = entry.initial_std(sec) if entry.initial_std is not None else 0.0
    gps_std = float(log.meta.get("gps_std", scenario.sensors.gps.noise_std))
    n_e = p.ev_t.size
    args = (
        p.ev_kind, p.ev_t, p.ev_robot, p.ev_row, p.ev_r0, p.ev_r1, p.ev_odom,
        p.range_peer, p.range_value, p.range_xy,
        np.ascontiguousarray(log.odom_v, float), np.ascontiguousarray(log.odom_omega, float),
        np.ascontiguousarray(log.odom_heading, float), np.ascontiguousarray(log.gps_xy, float),
        p.peer_robot, p.start_pose, float(log.offset), log.meta.get("integrator") == "rk4",
        _gps_timeout(log),
        float(gps_std) ** 2, float(prior) ** 2, er, mr, params, state_size,
    )  # fmt: skip
    out_xy = np.empty((n_e, 2))
    out_mode = np.empty(n_e, dtype=np.int8)
    out_cov = np.empty((n_e, 3))
    _replay.replay_events(*args, out_xy, out_mode, out_cov)  # compile / load, first pass
    t0 = time.perf_counter()
    _replay.replay_events(*args, out_xy, out_mode, out_cov)
    seconds = time.perf_counter() - t0
    keep = p.ev_kind == _replay.EVENT_EPOCH
    return ReplayResult(
        estimator=kind, t=p.ev_t[keep], robot=p.robots[p.ev_robot[keep]], xy=out_xy[keep],
        mode=out_mode[keep], cov=out_cov[keep], seconds=seconds, n_readings=p.n_readings,
    )  # fmt: skip


def calibrated(log: RangeLog, v_scale: float = 1.0, omega_scale: float = 1.0) -> RangeLog:
    """The log with its odometry calibrated: speeds × ``v_scale``, turn rates × ``omega_scale``
    (from :func:`avtflock.experiments.fit_sensor.fit_sensor`: fitted on the truth)."""
    notes = (*log.notes, f"odometry calibrated: v × {v_scale:g}, ω × {omega_scale:g}")
    return dataclasses.replace(
        log, odom_v=log.odom_v * v_scale, odom_omega=log.odom_omega * omega_scale, notes=notes
    )


def truth_at(log: RangeLog, robot_ids: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The truth of each (robot, t), linearly interpolated in time; NaN outside its span."""
    out = np.full((t.size, 2), np.nan)
    for rid in np.unique(robot_ids):
        rows = np.flatnonzero(log.truth_robot == rid)
        if rows.size == 0:
            continue
        o = rows[np.argsort(log.truth_t[rows], kind="stable")]
        tt, xy = log.truth_t[o], log.truth_xy[o]
        sel = np.flatnonzero(robot_ids == rid)
        inside = (t[sel] >= tt[0]) & (t[sel] <= tt[-1])
        for c in range(2):
            out[sel[inside], c] = np.interp(t[sel][inside], tt, xy[:, c])
    return out


def error_summary(err: np.ndarray) -> dict[str, float]:
    """RMSE, median, p95 and max of position errors (m), NaNs ignored."""
    e = err[np.isfinite(err)]
    if e.size == 0:
        return {"position_rmse_m": math.nan, "median_error_m": math.nan,
                "p95_error_m": math.nan, "max_error_m": math.nan, "n": 0}  # fmt: skip
    return {
        "position_rmse_m": float(np.sqrt(np.mean(e * e))),
        "median_error_m": float(np.median(e)),
        "p95_error_m": float(np.percentile(e, 95)),
        "max_error_m": float(e.max()),
        "n": int(e.size),
    }


def score(log: RangeLog, result: ReplayResult, t_from: float = -math.inf) -> dict[str, Any]:
    """Errors of ``result`` against the truth at the estimated epochs (GPS epochs not scored)
    from ``t_from`` on: overall and per robot. Empty dict without truth."""
    if not log.has_truth:
        return {}
    truth = truth_at(log, result.robot, result.t)
    err = np.hypot(*(result.xy - truth).T)
    scored = (result.mode != _replay.MODE_GPS) & (result.t >= t_from)
    err = np.where(scored, err, np.nan)
    out = error_summary(err)
    out["robots"] = {str(int(r)): error_summary(err[result.robot == r])
                     for r in np.unique(result.robot)}  # fmt: skip
    return out


def link_residuals(log: RangeLog) -> dict[str, dict[str, Any]]:
    """Per link (robot → peer): the range residual z − ‖truth − peer‖ (peer: fixed anchor, or
    the peer robot's truth) — bias (mean), σ, MAD, outlier fraction (|r − median| > 3 ×
    1.4826 MAD) and the residuals with their times. Empty without truth."""
    if not log.has_truth:
        return {}
    anchors = log.anchors()
    me = truth_at(log, log.ranges_robot, log.ranges_t)
    peer = np.full_like(me, np.nan)
    for pid in np.unique(log.ranges_peer):
        sel = log.ranges_peer == pid
        if int(pid) in anchors:
            peer[sel] = anchors[int(pid)]
        else:
            peer[sel] = truth_at(log, log.ranges_peer[sel], log.ranges_t[sel])
    res = log.ranges_value - np.hypot(*(me - peer).T)
    out: dict[str, dict[str, Any]] = {}
    ok = np.flatnonzero(np.isfinite(res))
    order = ok[np.lexsort((log.ranges_t[ok], log.ranges_peer[ok], log.ranges_robot[ok]))]
    rob, per = log.ranges_robot[order], log.ranges_peer[order]
    cut = np.flatnonzero((np.diff(rob) != 0) | (np.diff(per) != 0)) + 1
    for sel in np.split(order, cut) if order.size else []:  # one group per link, sorted
        rid, pid = int(log.ranges_robot[sel[0]]), int(log.ranges_peer[sel[0]])
        r = res[sel]
        med = float(np.median(r))
        mad = float(np.median(np.abs(r - med)))
        out[f"{rid}->{pid}"] = {
            "bias_m": float(r.mean()),
            "sigma_m": float(r.std(ddof=1)) if r.size > 1 else math.nan,
            "mad_m": mad,
            "outlier_fraction": float(np.mean(np.abs(r - med) > 3 * 1.4826 * mad))
            if mad > 0
            else 0.0,
            "n": int(r.size),
            "t": log.ranges_t[sel],
            "residual": r,
        }
    return out


def scenario_for(log: RangeLog, p: Prepared, kind: str, base: str, sets: Mapping[str, Any],
                 use_log_defaults: bool = True) -> tuple[Scenario, dict[str, Any]]:  # fmt: skip
    """The scenario (estimator parameters) for replaying ``log`` with ``kind``: the base
    scenario, then the log's defaults (:func:`log_defaults`) for keys not in ``sets``, then
    ``sets``. Returns it and the log defaults that were applied."""
    chosen = (
        {k: v for k, v in log_defaults(log, p).items() if k not in sets} if use_log_defaults else {}
    )
    return load_scenario(base, {**chosen, **dict(sets), "estimator.kind": kind}), chosen


def _fmt(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{x:.3f}"


def compare_rows(results: Sequence[ReplayResult], scores: Mapping[str, Mapping[str, Any]]):
    """A row per estimator: estimator, position_rmse_m, p95_error_m, max_error_m, us_per_reading."""
    rows = []
    for r in results:
        s = scores.get(r.estimator, {})
        rows.append({
            "estimator": r.estimator,
            "position_rmse_m": s.get("position_rmse_m", math.nan),
            "median_error_m": s.get("median_error_m", math.nan),
            "p95_error_m": s.get("p95_error_m", math.nan),
            "max_error_m": s.get("max_error_m", math.nan),
            "us_per_reading": r.us_per_reading,
        })  # fmt: skip
    return rows


def write_replay(
    out: Path, log: RangeLog, p: Prepared, results: Sequence[ReplayResult],
    scores: Mapping[str, Mapping[str, Any]], links: Mapping[str, Mapping[str, Any]],
    chosen: Mapping[str, Mapping[str, Any]], labels: Sequence[str] = (),
) -> tuple[list[Path], dict[str, np.ndarray], list[dict[str, Any]]]:  # fmt: skip
    """Write the replay's tables into ``out`` (an empty staging directory): ``metrics.json``,
    ``estimates.csv`` and, for several estimators, ``compare.csv`` / ``compare.md``. (The
    figures are :mod:`avtflock.viz.replay_figures`', drawn from what this returns.)

    Returns the files written; per estimator, the position error of each of its epochs
    against the truth (m, shape (E,) as ``result.t``; NaN without truth), as in
    ``estimates.csv``; and the comparison rows (:func:`compare_rows`)."""
    written = []
    errors: dict[str, np.ndarray] = {}
    metrics = {
        "log": log.source,
        "readings": p.n_readings,
        "robots": [int(r) for r in p.robots],
        "peers": [int(x) for x in p.peers],
        "has_truth": bool(log.has_truth),
        "labels": list(labels),
        "notes": list(log.notes) + list(p.notes)
        + ([] if log.has_truth else ["no truth in the log: no error metrics"]),
        "estimators": {
            r.estimator: {**{k: v for k, v in scores.get(r.estimator, {}).items()},
                          "us_per_reading": r.us_per_reading,
                          "log_defaults": dict(chosen.get(r.estimator, {}))}
            for r in results
        },
        "links": {k: {f: v for f, v in d.items() if f not in ("t", "residual")}
                  for k, d in links.items()},
    }  # fmt: skip
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=True) + "\n")
    written.append(out / "metrics.json")
    with open(out / "estimates.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["estimator", "t", "robot", "x", "y", "mode", "error"])
        for r in results:
            truth = truth_at(log, r.robot, r.t) if log.has_truth else np.full((r.t.size, 2), np.nan)
            err = errors[r.estimator] = np.hypot(*(r.xy - truth).T)
            for k in range(r.t.size):
                w.writerow([r.estimator, repr(float(r.t[k])), int(r.robot[k]),
                            repr(float(r.xy[k, 0])), repr(float(r.xy[k, 1])),
                            MODE_NAMES.get(int(r.mode[k]), "?"),
                            "" if not math.isfinite(err[k]) else repr(float(err[k]))])  # fmt: skip
    written.append(out / "estimates.csv")
    rows = compare_rows(results, scores)
    if len(results) > 1:
        with open(out / "compare.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        caption = "".join(f"*{label}*\n\n" for label in labels)
        (out / "compare.md").write_text(caption + compare_markdown(rows) + "\n")
        written += [out / "compare.csv", out / "compare.md"]
    return written, errors, rows


def compare_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The comparison table as Markdown (m; µs per reading after compilation)."""
    lines = ["| estimator | RMSE (m) | median (m) | p95 (m) | max (m) | µs / reading |",
             "|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in rows:
        lines.append(
            f"| {r['estimator']} | {_fmt(r['position_rmse_m'])} | {_fmt(r['median_error_m'])} | "
            f"{_fmt(r['p95_error_m'])} | {_fmt(r['max_error_m'])} | {r['us_per_reading']:.2f} |"
        )
    return "\n".join(lines)
